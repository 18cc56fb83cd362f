"""The tracks file is parsed in blocks into arrays filled as they come
(highd_import.reader._read_csv): the same frame as one read of the whole file, however
the blocks fall, and a reader asked for some columns still validates them all."""
from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

import highd_import.reader as reader
from highd_import.columns import NEIGHBOUR_ID_COLUMNS, TRACKS_COLUMNS
from highd_import.prepare import PREPARE_COLUMNS, prepare
from highd_import.reader import read_recording, read_tracks
from sumo_dncimm.common.errors import InputError

from highd_rows import write_recording

INT = ("frame", "id", "laneId") + NEIGHBOUR_ID_COLUMNS


@pytest.fixture(scope="module")
def data(tmp_path_factory):
    return write_recording(tmp_path_factory.mktemp("streamed") / "data")


def _expected(path) -> pd.DataFrame:
    """The file as pandas reads it whole: float64, the integer columns int64."""
    df = pd.read_csv(path)[list(TRACKS_COLUMNS)]
    return df.astype({c: np.int64 for c in INT}).astype({c: np.float64 for c in TRACKS_COLUMNS if c not in INT})


@pytest.mark.parametrize("block, chunk", [(1 << 20, 1 << 24), (4096, 1000), (4097, 333)])
def test_blocks_give_the_frame_of_the_whole_file(data, monkeypatch, block, chunk):
    monkeypatch.setattr(reader, "_BLOCK", block)
    monkeypatch.setattr(reader, "_CHUNK", chunk)
    path = data / "01_tracks.csv"
    got = read_tracks(path)
    assert len(got) == 1000
    pd.testing.assert_frame_equal(got, _expected(path), check_exact=True)


def test_blank_lines_at_the_end_and_crlf_are_read_as_before(data, tmp_path, monkeypatch):
    monkeypatch.setattr(reader, "_BLOCK", 4096)
    monkeypatch.setattr(reader, "_CHUNK", 1000)  # the trailing blank lines span chunks
    path = tmp_path / "01_tracks.csv"
    text = (data / "01_tracks.csv").read_bytes().rstrip(b"\n")
    path.write_bytes(text.replace(b"\n", b"\r\n") + b"\r\n" * 700)
    pd.testing.assert_frame_equal(read_tracks(path), _expected(data / "01_tracks.csv"), check_exact=True)


def test_a_bad_value_deep_in_the_file_names_its_line(data, tmp_path, monkeypatch):
    monkeypatch.setattr(reader, "_BLOCK", 4096)
    path = tmp_path / "01_tracks.csv"
    lines = (data / "01_tracks.csv").read_bytes().split(b"\n")
    fields = lines[876].split(b",")  # line 877: many blocks in
    fields[TRACKS_COLUMNS.index("dhw")] = b"abc"
    lines[876] = b",".join(fields)
    path.write_bytes(b"\n".join(lines))
    with pytest.raises(InputError) as exc:
        read_tracks(path)
    assert (exc.value.row, exc.value.column) == (877, "dhw"), str(exc.value)


def test_some_columns_kept_all_validated(data, tmp_path):
    full = read_recording(data, "01")
    some = read_recording(data, "01", PREPARE_COLUMNS)
    assert list(some.tracks.columns) == [c for c in TRACKS_COLUMNS if c in PREPARE_COLUMNS]
    pd.testing.assert_frame_equal(some.tracks, full.tracks[list(some.tracks.columns)])
    a, b = prepare(full), prepare(some)  # what the import writes: the same
    pd.testing.assert_frame_equal(a.table, b.table)
    pd.testing.assert_frame_equal(a.events, b.events)
    bad = tmp_path / "data"
    bad.mkdir()
    for f in data.iterdir():
        bad.joinpath(f.name).write_bytes(f.read_bytes())
    lines = (bad / "01_tracks.csv").read_bytes().split(b"\n")
    fields = lines[600].split(b",")
    fields[TRACKS_COLUMNS.index("ttc")] = b"nan"  # a column the import does not keep
    lines[600] = b",".join(fields)
    (bad / "01_tracks.csv").write_bytes(b"\n".join(lines))
    with pytest.raises(InputError) as exc:
        read_recording(bad, "01", PREPARE_COLUMNS)
    assert (exc.value.row, exc.value.column) == (601, "ttc"), str(exc.value)
