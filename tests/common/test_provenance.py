"""Provenance: the digests that tell one copy of the data or the code from another."""
from __future__ import annotations

import hashlib

from sumo_dncimm.common.provenance import data_digest, file_sha256, git_state, source_digest


def test_data_digest_is_pinned_and_ignores_order():
    prints = {"02": "dab8e848554964ae", "01": "76040d90d977259e"}
    # by hand: sha256 of "01=76040d90d977259e|02=dab8e848554964ae", first 16 hex digits
    assert data_digest(prints) == "d49a7b653c76c831"
    assert data_digest(dict(reversed(list(prints.items())))) == "d49a7b653c76c831"
    assert data_digest({**prints, "02": "dab8e848554964af"}) != "d49a7b653c76c831"
    assert data_digest({"01": prints["01"]}) != "d49a7b653c76c831"


def test_source_digest_follows_the_code_not_the_folder(tmp_path):
    a = tmp_path / "a"
    (a / "sub").mkdir(parents=True)
    (a / "x.py").write_text("X = 1\n")
    (a / "sub" / "y.py").write_text("Y = 2\n")
    (a / "notes.txt").write_text("not code")
    first = source_digest([a])
    assert len(first) == 16 and source_digest([a]) == first
    (a / "notes.txt").write_text("other words")  # only .py files count
    assert source_digest([a]) == first
    (a / "sub" / "y.py").write_text("Y = 3\n")  # one byte of code changed
    assert source_digest([a]) != first
    (a / "sub" / "y.py").write_text("Y = 2\n")
    assert source_digest([a]) == first
    (a / "sub" / "y.py").rename(a / "sub" / "z.py")  # a renamed module is other code
    assert source_digest([a]) != first


def test_file_sha256_reads_in_blocks(tmp_path):
    p = tmp_path / "big.bin"
    data = bytes(range(256)) * 9000  # over two 1 MiB blocks
    p.write_bytes(data)
    assert file_sha256(p) == hashlib.sha256(data).hexdigest()


def test_git_state_of_this_checkout_or_none():
    state = git_state()
    assert state is None or (len(state["commit"]) == 40 and isinstance(state["dirty"], bool))


def test_data_record_tells_copies_apart_by_their_rows(tmp_path):
    """Two copies whose tracks differ only in a position (as noise would make them) share
    the meta fingerprint the model files use, but not the data digest."""
    import shutil

    from highd_rows import write_recording

    from sumo_dncimm.sources.recording import data_record

    a = write_recording(tmp_path / "a")
    b = tmp_path / "b"
    shutil.copytree(a, b)
    tracks = b / "01_tracks.csv"
    lines = tracks.read_text().splitlines()
    cells = lines[1].split(",")
    cells[3] = f"{float(cells[3]) + 0.03:.2f}"  # one y 3 cm off
    tracks.write_text("\n".join([lines[0], ",".join(cells), *lines[2:]]) + "\n")
    ra, rb = data_record(a, ["01"]), data_record(b, ["01"])
    assert ra["fingerprints"] == rb["fingerprints"]
    assert ra["tracks_sha256"]["01"] == file_sha256(a / "01_tracks.csv") != rb["tracks_sha256"]["01"]
    assert ra["digest"] == data_digest(ra["tracks_sha256"]) != rb["digest"]
    assert data_record(a, ["01"]) == ra  # the same bytes, the same record
