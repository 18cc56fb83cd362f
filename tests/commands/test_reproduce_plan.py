"""reproduce's plan: the splits as defined (paper, mozaffari, location, explicit), on all
of highD's 60 recordings and on fewer; every bad --split, a recording the split names
but DATA lacks, and a changed plan against an existing DIR stop with one line, exit
code 2 and nothing in DIR. Fast: hand-written recordings, nothing imported."""
from __future__ import annotations

import json
from pathlib import Path

import pytest

from highd_import.columns import RECORDING_META_FILE
from sumo_dncimm.cli import main
from sumo_dncimm.commands.reproduce.plan import compare_plan, make_plan, parse_split
from sumo_dncimm.common.errors import InputError

from highd_rows import write_recording

# highD's recording -> location (shared/spec/highd-envelope.md), typed in again
HIGHD = {**{k: 2 for k in (1, 2, 3)}, **{k: 3 for k in (4, 5, 6)}, **{k: 4 for k in range(7, 11)},
         **{k: 1 for k in (*range(11, 15), *range(25, 58))}, **{k: 5 for k in range(15, 25)},
         **{k: 6 for k in (58, 59, 60)}}
IDS = [f"{k:02d}" for k in range(1, 61)]
LOCS = {f"{k:02d}": v for k, v in HIGHD.items()}


def rng_ids(*ranges) -> list[str]:
    return [f"{k:02d}" for lo, hi in ranges for k in range(lo, hi + 1)]


def test_paper_split_is_43_5_12_seeded_and_disjoint():
    a = parse_split("paper", IDS, LOCS, seed=0)
    assert (len(a.train), len(a.val), len(a.test)) == (43, 5, 12)
    assert sorted(a.train + a.val + a.test) == IDS
    assert parse_split("paper", IDS, LOCS, seed=0) == a  # the seed decides
    assert parse_split("paper", IDS, LOCS, seed=1).test != a.test
    small = parse_split("paper", IDS[:6], LOCS, seed=0)  # the same proportions of fewer, one each at least
    assert (len(small.train), len(small.val), len(small.test)) == (4, 1, 1)
    with pytest.raises(InputError, match="at least 3 recordings"):
        parse_split("paper", IDS[:2], LOCS, seed=0)


def test_mozaffari_split():
    m = parse_split("mozaffari", IDS, LOCS, 0)
    assert (m.train, m.val, m.test) == (rng_ids((1, 50)), rng_ids((51, 55)), rng_ids((56, 60)))
    sub = parse_split("mozaffari", rng_ids((1, 10), (52, 52), (59, 60)), LOCS, 0)
    assert (sub.train, sub.val, sub.test) == (rng_ids((1, 10)), ["52"], ["59", "60"])
    with pytest.raises(InputError) as err:
        parse_split("mozaffari", IDS[:6], LOCS, 0)
    assert "leaves the validation set empty" in str(err.value) and "--split" in str(err.value)


def test_location_split():
    loc = parse_split("location", IDS, LOCS, 0)
    assert loc.train == [r for r in IDS if HIGHD[int(r)] in (1, 4, 5)] and len(loc.train) == 51
    assert loc.val == ["01", "02", "03"]
    assert loc.test == ["04", "05", "06", "58", "59", "60"]
    custom = parse_split("location:1,2,4/5/3,6", IDS, LOCS, 0)
    assert custom.val == rng_ids((15, 24)) and len(custom.train) == 44
    for bad, words in (("location:1/2", r"2 part\(s\)"), ("location:1/1/6", "location 1 is in both"),
                       ("location:1/x/6", "'x'")):
        with pytest.raises(InputError, match=words):
            parse_split(bad, IDS, LOCS, 0)
    with pytest.raises(InputError, match="leaves the training set empty"):  # 01-06: locations 2 and 3 only
        parse_split("location", IDS[:6], LOCS, 0)


def test_explicit_split():
    e = parse_split("recordings:01-43/44-48/49-60", IDS, LOCS, 0)
    assert (e.train, e.val, e.test) == (rng_ids((1, 43)), rng_ids((44, 48)), rng_ids((49, 60)))
    with pytest.raises(InputError, match="recording 61 is not there"):
        parse_split("recordings:01-43/44-48/49-61", IDS, LOCS, 0)
    with pytest.raises(InputError, match="validation set empty"):
        parse_split("recordings:01-43//49-60", IDS, LOCS, 0)
    with pytest.raises(InputError, match="48 in both"):
        parse_split("recordings:01-48/48/49-60", IDS, LOCS, 0)
    with pytest.raises(InputError, match="unknown split 'random'"):
        parse_split("random", IDS, LOCS, 0)


@pytest.fixture
def data(tmp_path) -> Path:
    """Six hand-written recordings at highD's locations of 01-06 (2, 2, 2, 3, 3, 3)."""
    folder = tmp_path / "data"
    for k in range(1, 7):
        write_recording(folder, f"{k:02d}")
        meta = folder / RECORDING_META_FILE.format(rid=f"{k:02d}")
        lines = meta.read_text().splitlines()
        fields = lines[1].split(",")
        fields[2] = str(HIGHD[k])  # locationId
        meta.write_text(lines[0] + "\n" + ",".join(fields) + "\n")
    return folder


def test_plan_reads_locations_and_fingerprints(data):
    plan = make_plan(data, "recordings:01-04/05/06", None, 3, 0, 0.5)
    assert plan["locations"] == {"01": 2, "02": 2, "03": 2, "04": 3, "05": 3, "06": 3}
    assert set(plan["recordings"]) == set(IDS[:6]) and plan["unused"] == []
    with pytest.raises(InputError, match="leaves the training set empty"):
        make_plan(data, "location", None, 3, 0, 0.5)
    sub = make_plan(data, "recordings:01-02/03/04", "01-04", 3, 0, 0.5)
    assert list(sub["recordings"]) == ["01", "02", "03", "04"]


@pytest.mark.parametrize("args, words", [
    (["--split", "recordings:01-04/05/07"], "recording 07 is not there"),
    (["--split", "recordings:01-04//05-06"], "leaves the validation set empty"),
    (["--split", "mozaffari"], "leaves the validation set empty"),
    (["--split", "location:2/3/6"], "leaves the test set empty"),
    (["--split", "bogus"], "unknown split 'bogus'"),
    (["--recordings", "01-09"], "recording 07 is not there"),
    (["--workers", "2", "--scheduler", "tcp://127.0.0.1:1"], "either --workers or --scheduler"),
])
def test_bad_input_stops_before_dir(data, tmp_path, capsys, args, words):
    out = tmp_path / "out"
    assert main(["reproduce", str(data), "--out", str(out), *args]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and words in err[0] and err[0].startswith("sumo-dncimm: error: ")
    assert not out.exists()


def test_missing_file_and_changed_plan(data, tmp_path, capsys):
    (data / "03_tracks.csv").rename(tmp_path / "kept.csv")
    out = tmp_path / "out"
    assert main(["reproduce", str(data), "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "03_tracks.csv: missing" in err[0] and not out.exists()
    (tmp_path / "kept.csv").rename(data / "03_tracks.csv")
    # a folder that holds another reproduction: refused, left as it was
    out.mkdir()
    plan = make_plan(data, "paper", None, 20, 0, 0.5)
    (out / "reproduce.json").write_text(json.dumps(plan))
    before = sorted(p.name for p in out.iterdir())
    for args, words in ((["--split", "recordings:01-04/05/06"], "split 'paper'"),
                        (["--epochs", "3"], "options epochs 20 -> 3"),
                        (["--recordings", "01-05"], "no longer used")):
        assert main(["reproduce", str(data), "--out", str(out), *args]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and words in err[0] and "reproduce.json" in err[0], err
    assert sorted(p.name for p in out.iterdir()) == before
    with pytest.raises(InputError, match="other inputs"):
        compare_plan(plan, {**plan, "data": "/elsewhere"}, out / "reproduce.json")
    # a folder with other things in it is not taken over
    other = tmp_path / "other"
    other.mkdir()
    (other / "notes.txt").write_text("mine")
    assert main(["reproduce", str(data), "--out", str(other)]) == 2
    assert "is not empty and holds no reproduction" in capsys.readouterr().err
    assert [p.name for p in other.iterdir()] == ["notes.txt"]


def test_the_plan_names_every_variant_and_the_direct_classifier():
    from sumo_dncimm.commands.reproduce.plan import MODELS
    from sumo_dncimm.model.dncimm import VARIANTS

    assert MODELS == VARIANTS + ("direct",)  # spelled out in the plan (it does not import torch)


def test_the_import_and_windows_jobs_load_neither_torch_nor_matplotlib():
    """~300 MB resident in each of the jobs that hold a recording's rows: they import
    only what they use (the modules of import_job and windows_job, as the CLI loads them)."""
    import subprocess
    import sys

    code = ("import sys; from sumo_dncimm import cli; from sumo_dncimm.commands.reproduce.jobs import run_job; "
            "from highd_import.importer import write_recording; from highd_import.reader import read_recording; "
            "from sumo_dncimm.sources.recording import load_imported; "
            "from sumo_dncimm.training.dataset import build_windows; "
            "from sumo_dncimm.training.samples import samples_of; from sumo_dncimm.training.store import write_part; "
            "print(sorted(m for m in ('torch', 'matplotlib') if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[]", out
