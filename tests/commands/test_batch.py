"""Batch runs: the same small batch serially and on a 2-worker Dask LocalCluster gives
identical metrics; a failing run is retried once, reported, and the rest completes;
a bad spec stops with one line and exit code 2."""
from __future__ import annotations

import shutil
import sys
import time
from pathlib import Path

import pandas as pd
import pytest

from sumo_dncimm.cli import main
from sumo_dncimm.commands.batch.spec import load_spec
from sumo_dncimm.pretrained import pretrained_path

pytestmark = [pytest.mark.slow, pytest.mark.sumo]

SPEC = """
[batch]
name = "test-batch"
timeout_minutes = 5

[models]
shipped = "shipped"
broken = "broken.pt"

[[free]]
network = "highway2x2"
demands = [1200, 1800]
minutes = 0.2
models = ["shipped"]

[[free]]
network = "highway2x2"
demand = 1500
minutes = 0.2
models = ["broken"]
"""
METRICS = ["density_veh_per_km_lane", "mean_vehicles", "lane_changes_scored", "mean_macro_f1",
           "macro_f1_1s", "macro_f1_2s", "macro_f1_3s", "robust_time_2s", "false_alarms_per_h_2s",
           "sumo_wish_macro_f1_2s", "model_sha256"]


@pytest.fixture(scope="module")
def spec(tmp_path_factory) -> Path:
    folder = tmp_path_factory.mktemp("batch")
    # a valid model when the spec is read (it is validated then), broken before the runs
    # start (see _broken_after_loading): every attempt of its run fails
    shutil.copy(pretrained_path(), folder / "broken.pt")
    (folder / "spec.toml").write_text(SPEC)
    return folder / "spec.toml"


def _check(result, out: Path) -> pd.DataFrame:
    table = pd.read_csv(out / "batch.csv")
    status = dict(zip(table["job"], table["status"]))
    attempts = dict(zip(table["job"], table["attempts"]))
    broken = "free-highway2x2-1500vph-0.2min-seed0-broken"
    assert status == {"free-highway2x2-1200vph-0.2min-seed0-shipped": "ok",
                      "free-highway2x2-1800vph-0.2min-seed0-shipped": "ok", broken: "failed"}
    assert attempts[broken] == 2 and result.failed == [broken]
    for k in (1, 2):
        log = (out / "logs" / f"{broken}.attempt{k}.log").read_text()
        assert "not a sumo-dncimm model file" in log
    report = (out / "report.md").read_text()
    assert "## Failures and retries" in report and broken in report
    assert "(paper, real highD)" in report.split("Reference only")[1]
    assert (out / "report.html").exists() and (out / "batch.md").exists()
    assert (out / "report-figures" / "density-1.png").exists()  # two demands of one network: a sweep
    for job in status:
        if status[job] == "ok":
            assert (out / "runs" / job / "metrics.json").exists() and (out / "runs" / job / "report.md").exists()
    return table


def _broken_after_loading(spec: Path, out: Path):
    """The spec, read and checked, with its 'broken' model file damaged afterwards."""
    shutil.copy(pretrained_path(), spec.parent / "broken.pt")
    loaded = load_spec(spec, out)
    (spec.parent / "broken.pt").write_bytes(b"this is not a model file")
    return loaded


def test_serial_and_dask_give_identical_metrics_and_a_failure_is_retried_once(spec, capsys):
    from distributed import LocalCluster

    from sumo_dncimm.commands.batch import run_batch

    t0 = time.perf_counter()
    serial = run_batch(_broken_after_loading(spec, spec.parent / "serial"), workers=1)
    t_serial = time.perf_counter() - t0
    a = _check(serial, spec.parent / "serial")
    t0 = time.perf_counter()
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=":0") as cluster:
        t_cluster = time.perf_counter() - t0
        t0 = time.perf_counter()
        parallel = run_batch(_broken_after_loading(spec, spec.parent / "dask"), scheduler=cluster.scheduler_address)
        t_dask = time.perf_counter() - t0
    b = _check(parallel, spec.parent / "dask")
    pd.testing.assert_frame_equal(a[METRICS], b[METRICS])
    assert "Dask scheduler" in parallel.executor and "local, 1 process" in serial.executor
    with capsys.disabled():  # the timings, for the record
        print(f"\nbatch of 3 runs (2 ok + 1 failing twice): serial {t_serial:.1f} s, "
              f"2 Dask workers {t_dask:.1f} s (+{t_cluster:.1f} s cluster start)", file=sys.stderr)


def test_cli_batch_exit_code_and_bad_specs(spec, tmp_path, capsys):
    bad = tmp_path / "bad.toml"
    cases = [  # spec text, what the one-line error says, whether it names the spec (else the missing file)
        ("[batch\nout = 1", "not valid TOML", True),
        ("[[free]]\nnetwork = 'highway2x2'\ndemands = [1000]\nspeed = 3", "unknown key 'speed'", True),
        ("[[free]]\nnetwork = 'nowhere'\ndemands = [1000]", "unknown network 'nowhere'", True),
        ("[[free]]\ndemands = [-5]", "-5 in demands", True),
        ("[[free]]\ndemands = [1000]\nmodels = ['other']", "unknown model 'other'", True),
        ("[free]\ndemands = [1000]", "[[free]] (double brackets", True),
        ("[batch]\nname = 'x'", "no runs", True),
        ("[models]\nm = 'missing.pt'\n[[free]]\ndemands = [1000]", "missing.pt, column '[models] m'", False),
        ("[[replay]]\ndata = 'no-such-folder'", "no-such-folder, column '[[replay]] #1 data'", False),
        ("[models]\nm = 'garbage.pt'\n[[free]]\ndemands = [1000]", "not a sumo-dncimm model file", False),
    ]
    (tmp_path / "garbage.pt").write_bytes(b"this is not a model file")
    for text, message, names_spec in cases:
        bad.write_text(text)
        assert main(["batch", str(bad)]) == 2, text
        err = capsys.readouterr().err.strip()
        assert message in err and len(err.splitlines()) == 1, (text, err)
        assert (str(bad) in err) == names_spec, (text, err)
    assert main(["batch", str(tmp_path / "none.toml")]) == 2
    assert "none.toml: not found" in capsys.readouterr().err
    assert main(["batch", str(spec), "--workers", "2", "--scheduler", "tcp://127.0.0.1:1"]) == 2
    assert "not both" in capsys.readouterr().err
