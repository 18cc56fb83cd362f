"""A corpus of malformed highD recordings: each one stops `import` and `evaluate` with exit
code 2, exactly one line on stderr naming the file, the line and (where there is one) the
column, and nothing in --out.

Every variant is built from the small hand-written recording of ``highd_rows`` (3+3 road;
tracks 1 and 3 on the lower carriageway, 2 and 4 on the upper one). Its files' lines:
``01_tracks.csv``: track 1 on lines 2-251 (frame f on line f + 1), track 2 on 252-501
(frames 5-254), track 3 on 502-701 (frames 10-209), track 4 on 702-1001 (frames 1-300);
``01_tracksMeta.csv``: track k on line k + 1; ``01_recordingMeta.csv``: line 2.
No SUMO is needed: every case fails before the network is built.
"""
from __future__ import annotations

import gzip
import shutil
from pathlib import Path

import numpy as np
import pytest

from highd_import.columns import RECORDING_META_COLUMNS, TRACKS_COLUMNS, TRACKS_META_COLUMNS
from highd_import.reader import read_recording
from sumo_dncimm.cli import main
from sumo_dncimm.pretrained import pretrained_path

from highd_rows import write_recording

T, M, R = "01_tracks.csv", "01_tracksMeta.csv", "01_recordingMeta.csv"
HEADERS = {T: TRACKS_COLUMNS, M: TRACKS_META_COLUMNS, R: RECORDING_META_COLUMNS}


# --- edits on the bytes of one file ------------------------------------------------------------
def _lines(folder: Path, name: str) -> list[bytes]:
    return (folder / name).read_bytes().split(b"\n")


def _write(folder: Path, name: str, lines: list[bytes]) -> None:
    (folder / name).write_bytes(b"\n".join(lines))


def cell(name: str, line: int, column: str, value: str | bytes):
    """Set one cell (``line`` as an editor counts it, header = 1)."""
    def edit(folder: Path) -> None:
        lines = _lines(folder, name)
        fields = lines[line - 1].split(b",")
        k = HEADERS[name].index(column)
        fields[k] = value if isinstance(value, bytes) else value.encode()
        lines[line - 1] = b",".join(fields)
        _write(folder, name, lines)
    return edit


def cells(*edits):
    def edit(folder: Path) -> None:
        for e in edits:
            e(folder)
    return edit


def line_bytes(name: str, line: int, fn):
    def edit(folder: Path) -> None:
        lines = _lines(folder, name)
        lines[line - 1] = fn(lines[line - 1])
        _write(folder, name, lines)
    return edit


def whole(name: str, fn):
    def edit(folder: Path) -> None:
        (folder / name).write_bytes(fn((folder / name).read_bytes()))
    return edit


def insert_line(name: str, line: int, text: bytes):
    def edit(folder: Path) -> None:
        lines = _lines(folder, name)
        lines.insert(line - 1, text)
        _write(folder, name, lines)
    return edit


def _repeat_last_row_of_track_4(folder: Path) -> None:
    """Append frame 301 to track 4 (tracksMeta still says it ends at frame 300)."""
    lines = _lines(folder, T)
    fields = lines[1000].split(b",")  # line 1001: track 4, frame 300
    fields[0] = b"301"
    lines.insert(1001, b",".join(fields))
    _write(folder, T, lines)


def _truncate_mid_line(data: bytes) -> bytes:
    cut = data.index(b"\n", len(data) // 2) + 12  # 11 characters into the next line
    return data[:cut]


# --- the corpus: name -> (edit, file, line, column, fragment) ---------------------------------
CASES = {
    # recordingMeta
    "recording id against the file names": (cell(R, 2, "id", "2"), R, 2, "id", "file is named"),
    "recording id 0": (cell(R, 2, "id", "0"), R, 2, "id", "implausible"),
    "frameRate 30": (cell(R, 2, "frameRate", "30"), R, 2, "frameRate", "25"),
    "frameRate not whole": (cell(R, 2, "frameRate", "25.5"), R, 2, "frameRate", "whole number"),
    "locationId 0": (cell(R, 2, "locationId", "0"), R, 2, "locationId", "implausible"),
    "speedLimit 0": (cell(R, 2, "speedLimit", "0"), R, 2, "speedLimit", "-1 for none"),
    "speedLimit 1e4": (cell(R, 2, "speedLimit", "1e4"), R, 2, "speedLimit", "implausible"),
    "duration 0": (cell(R, 2, "duration", "0"), R, 2, "duration", "implausible"),
    "duration -1e308": (cell(R, 2, "duration", "-1e308"), R, 2, "duration", "implausible"),
    "duration shorter than the tracks": (cell(R, 2, "duration", "5.0"), M, 2, "finalFrame",
                                         "after the end of the recording"),
    "totalDrivenDistance negative": (cell(R, 2, "totalDrivenDistance", "-1"), R, 2,
                                     "totalDrivenDistance", "implausible"),
    "totalDrivenTime 1e300": (cell(R, 2, "totalDrivenTime", "1e300"), R, 2, "totalDrivenTime",
                              "implausible"),
    "numVehicles 0": (cell(R, 2, "numVehicles", "0"), R, 2, "numVehicles", "implausible"),
    "numCars negative": (cell(R, 2, "numCars", "-3"), R, 2, "numCars", "implausible"),
    "numTrucks against tracksMeta": (cell(R, 2, "numTrucks", "2"), R, 2, "numTrucks", "tracksMeta lists 1"),
    "month 13": (cell(R, 2, "month", "13.2017"), R, 2, "month", "MM.YYYY"),
    "month as a name": (cell(R, 2, "month", "Sept"), R, 2, "month", "MM.YYYY"),
    "weekDay spelt out": (cell(R, 2, "weekDay", "Tuesday"), R, 2, "weekDay", "Mon, Tue"),
    "startTime 25:00": (cell(R, 2, "startTime", "25:00"), R, 2, "startTime", "hh:mm"),
    "startTime empty": (cell(R, 2, "startTime", ""), R, 2, "startTime", "empty"),
    "markings at 1e308": (cell(R, 2, "upperLaneMarkings", "8.0;11.8;15.5;1e308"), R, 2,
                          "upperLaneMarkings", "outside the image"),
    "markings above the image": (cell(R, 2, "upperLaneMarkings", "-4.0;-0.2;3.5;7.2"), R, 2,
                                 "upperLaneMarkings", "outside the image"),
    "lane 0.5 m wide": (cell(R, 2, "upperLaneMarkings", "8.0;8.5;15.5;19.2"), R, 2,
                        "upperLaneMarkings", "0.50 m wide"),
    "lane 12 m wide": (cell(R, 2, "lowerLaneMarkings", "22.0;34.0;37.7;41.5"), R, 2,
                       "lowerLaneMarkings", "12.00 m wide"),
    "seven lanes": (cell(R, 2, "upperLaneMarkings", "0.5;4.0;7.5;11.0;14.5;18.0;19.2;19.9"), R, 2,
                    "upperLaneMarkings", "7 lanes"),
    "median 80 m": (cell(R, 2, "lowerLaneMarkings", "100.0;103.7;107.4;111.2"), R, 2,
                    "lowerLaneMarkings", "median"),
    "two data rows": (whole(R, lambda b: b.rstrip(b"\n") + b"\n" + b.rstrip(b"\n").split(b"\n")[1] + b"\n"),
                      R, 3, None, "2 data rows"),
    "column twice in the header": (line_bytes(R, 1, lambda h: h.replace(b"locationId", b"duration")),
                                   R, 1, "duration", "appears twice"),
    "recordingMeta not UTF-8": (cell(R, 2, "weekDay", b"T\xfce"), R, 2, "weekDay", "not UTF-8"),
    "recordingMeta ragged": (line_bytes(R, 2, lambda b: b.rsplit(b",", 1)[0]), R, 2,
                             "lowerLaneMarkings", "14 fields"),

    # tracksMeta
    "length 1 km": (cell(M, 3, "width", "1000"), M, 3, "width", "implausible"),
    "width 0": (cell(M, 4, "height", "0"), M, 4, "height", "implausible"),
    "length negative": (cell(M, 2, "width", "-4.5"), M, 2, "width", "implausible"),
    "initialFrame 0": (cell(M, 2, "initialFrame", "0"), M, 2, "initialFrame", "implausible"),
    "finalFrame 1e7": (cell(M, 5, "finalFrame", "1e7"), M, 5, "finalFrame", "implausible"),
    "numFrames 0": (cell(M, 3, "numFrames", "0"), M, 3, "numFrames", "implausible"),
    "class empty": (cell(M, 3, "class", ""), M, 3, "class", "empty"),
    "class not UTF-8": (cell(M, 3, "class", b"C\xe4r"), M, 3, "class", "byte 0xe4 at byte"),
    "drivingDirection 3": (cell(M, 4, "drivingDirection", "3"), M, 4, "drivingDirection", "1 (upper"),
    "traveledDistance negative": (cell(M, 2, "traveledDistance", "-1"), M, 2, "traveledDistance",
                                  "implausible"),
    "traveledDistance 100 km": (cell(M, 2, "traveledDistance", "1e5"), M, 2, "traveledDistance",
                                "implausible"),
    "minXVelocity -50": (cell(M, 3, "minXVelocity", "-50"), M, 3, "minXVelocity", "implausible"),
    "maxXVelocity 1e4": (cell(M, 3, "maxXVelocity", "1e4"), M, 3, "maxXVelocity", "implausible"),
    "meanXVelocity below min": (cell(M, 2, "meanXVelocity", "20.0"), M, 2, "meanXVelocity",
                                "below minXVelocity"),
    "maxXVelocity below mean": (cell(M, 5, "maxXVelocity", "20.0"), M, 5, "maxXVelocity",
                                "below meanXVelocity"),
    "minDHW -20": (cell(M, 2, "minDHW", "-20"), M, 2, "minDHW", "or -1 for none"),
    "minTTC 1e9": (cell(M, 2, "minTTC", "1e9"), M, 2, "minTTC", "implausible"),
    "numLaneChanges 500": (cell(M, 2, "numLaneChanges", "500"), M, 2, "numLaneChanges", "implausible"),
    "track id twice": (cell(M, 3, "id", "1"), M, 3, "id", "appears twice"),
    "track id 1e7": (cell(M, 3, "id", "10000000"), M, 3, "id", "implausible"),
    "tracksMeta ragged": (line_bytes(M, 4, lambda b: b + b",7"), M, 4, None, "17 fields"),
    "tracksMeta blank line": (insert_line(M, 3, b""), M, 3, None, "blank line"),
    "minTHW text": (cell(M, 4, "minTHW", "abc"), M, 4, "minTHW", "'abc' is not a number"),
    "maxXVelocity inf": (cell(M, 4, "maxXVelocity", "inf"), M, 4, "maxXVelocity", "'inf'"),
    "listed track without rows": (insert_line(M, 6, b"5,4.500,1.900,1,10,10,Car,2,10.0,30.0,30.0,30.0,-1,-1,-1,0"),
                                  M, 6, "id", "has no rows"),

    # tracks: values
    "x -1e308": (cell(T, 40, "x", "-1e308"), T, 40, "x", "implausible"),
    "x 10 km": (cell(T, 600, "x", "1e4"), T, 600, "x", "implausible"),
    "y -1e308": (cell(T, 41, "y", "-1e308"), T, 41, "y", "implausible"),
    "centre off the carriageway": (cell(T, 300, "y", "100.0"), T, 300, "y", "off its carriageway"),
    "centre on the other carriageway": (cell(T, 100, "y", "9.0"), T, 100, "y", "off its carriageway"),
    "length 1 km in tracks": (cell(T, 800, "width", "1000"), T, 800, "width", "implausible"),
    "width 0 in tracks": (cell(T, 801, "height", "0"), T, 801, "height", "implausible"),
    "xVelocity -1e308": (cell(T, 120, "xVelocity", "-1e308"), T, 120, "xVelocity", "implausible"),
    "xVelocity 1e4": (cell(T, 121, "xVelocity", "1e4"), T, 121, "xVelocity", "implausible"),
    "xVelocity against the direction": (cell(T, 260, "xVelocity", "30.0"), T, 260, "xVelocity",
                                        "against drivingDirection"),
    "yVelocity 50": (cell(T, 122, "yVelocity", "50"), T, 122, "yVelocity", "implausible"),
    "xAcceleration 1e6": (cell(T, 123, "xAcceleration", "1e6"), T, 123, "xAcceleration", "implausible"),
    "yAcceleration -1e308": (cell(T, 124, "yAcceleration", "-1e308"), T, 124, "yAcceleration",
                             "implausible"),
    "frontSightDistance 1e5": (cell(T, 125, "frontSightDistance", "1e5"), T, 125,
                               "frontSightDistance", "implausible"),
    "backSightDistance -1000": (cell(T, 126, "backSightDistance", "-1000"), T, 126,
                                "backSightDistance", "implausible"),
    "dhw -100": (cell(T, 127, "dhw", "-100"), T, 127, "dhw", "implausible"),
    "dhw 1e6": (cell(T, 128, "dhw", "1e6"), T, 128, "dhw", "implausible"),
    "thw 1e30": (cell(T, 129, "thw", "1e30"), T, 129, "thw", "implausible"),
    "ttc -1e30": (cell(T, 130, "ttc", "-1e30"), T, 130, "ttc", "implausible"),
    "precedingXVelocity 1e4": (cell(T, 131, "precedingXVelocity", "1e4"), T, 131,
                               "precedingXVelocity", "implausible"),
    "ttc nan": (cell(T, 132, "ttc", "nan"), T, 132, "ttc", "'nan'"),
    "dhw 1e999": (cell(T, 133, "dhw", "1e999"), T, 133, "dhw", "'1e999'"),
    "xVelocity text": (cell(T, 134, "xVelocity", "fast"), T, 134, "xVelocity", "'fast' is not a number"),
    # tracks: ids, frames, lanes, neighbours
    "frame 1e6": (cell(T, 1001, "frame", "1000000"), T, 1001, "frame", "implausible"),
    "frame after the end": (cells(cell(R, 2, "duration", "11.0"), _repeat_last_row_of_track_4), T, 1002,
                            "frame", "after the end of the recording"),
    "frame not whole": (cell(T, 300, "frame", "53.5"), T, 300, "frame", "whole number"),
    "id 0": (cell(T, 30, "id", "0"), T, 30, "id", "implausible"),
    "laneId 0": (cell(T, 50, "laneId", "0"), T, 50, "laneId", "implausible"),
    "laneId 25": (cell(T, 51, "laneId", "25"), T, 51, "laneId", "implausible"),
    "laneId empty": (cell(T, 11, "laneId", ""), T, 11, "laneId", "empty"),
    "laneId of the other carriageway": (cell(T, 52, "laneId", "3"), T, 52, "laneId", "one of 8, 7, 6"),
    "neighbour id negative": (cell(T, 21, "followingId", "-1"), T, 21, "followingId", "implausible"),
    "neighbour unknown": (cell(T, 21, "precedingId", "99"), T, 21, "precedingId", "not a track"),
    "neighbour is the vehicle itself": (cell(T, 22, "followingId", "1"), T, 22, "followingId", "itself"),
    "neighbour on the other carriageway": (cell(T, 23, "leftFollowingId", "2"), T, 23,
                                           "leftFollowingId", "other carriageway"),
    "neighbour not in view": (cell(T, 6, "rightAlongsideId", "3"), T, 6, "rightAlongsideId",
                              "not in view at frame 5"),
    # tracks: the file itself
    "tracks not UTF-8": (cell(T, 11, "xVelocity", b"30.0\xff0"), T, 11, "xVelocity", "byte 0xff at byte"),
    "header not UTF-8": (line_bytes(T, 1, lambda h: h.replace(b"laneId", b"lane\xc3")), T, 1, None,
                         "not UTF-8"),
    "gzip-compressed": (whole(T, gzip.compress), T, 1, None, "not UTF-8"),
    "binary garbage": (whole(T, lambda b: bytes(np.random.default_rng(0).integers(0, 256, 4000, np.uint8))),
                       T, 1, None, "not UTF-8"),
    "truncated mid-line": (whole(T, _truncate_mid_line), T, 502, "y", "3 fields"),
    "line cut short": (line_bytes(T, 11, lambda b: b.rsplit(b",", 1)[0]), T, 11, "laneId", "24 fields"),
    "line with a field too many": (line_bytes(T, 12, lambda b: b + b",0"), T, 12, None, "26 fields"),
    "blank line": (insert_line(T, 20, b""), T, 20, None, "blank line"),
    "blank line before a ragged one": (cells(line_bytes(T, 30, lambda b: b + b",0"), insert_line(T, 20, b"")),
                                       T, 20, None, "blank line"),
    "whitespace line": (insert_line(T, 21, b"   "), T, 21, "id", "1 fields"),
    "lone carriage return": (line_bytes(T, 33, lambda b: b.replace(b",", b"\r", 1)), T, 33, "laneId",
                             "24 fields"),
    "column renamed": (line_bytes(T, 1, lambda h: h.replace(b"xVelocity", b"xVel")), T, 1,
                       "xVelocity", "missing column"),
}


@pytest.fixture(scope="module")
def base(tmp_path_factory) -> Path:
    return write_recording(tmp_path_factory.mktemp("base") / "data")


def _variant(base: Path, tmp_path: Path, edit) -> Path:
    data = tmp_path / "data"
    shutil.copytree(base, data)
    edit(data)
    return data


def _assert_one_line(err: str, data: Path, name: str, line: int | None, column: str | None,
                     fragment: str) -> None:
    assert err.startswith("sumo-dncimm: error: ") and err.count("\n") == 1, err
    assert "Traceback" not in err, err
    where = f"{data / name}" + (f", line {line}" if line is not None else "")
    assert where + (f", column '{column}'" if column else ":") in err, (where, column, err)
    assert fragment in err, (fragment, err)


def test_the_corpus_is_big_enough():
    assert len(CASES) >= 60


def test_the_unedited_recording_is_accepted(base):
    """Every case fails because of its edit, not because the base is bad."""
    assert len(read_recording(base, "01").tracks) == 1000


@pytest.mark.parametrize("blocks", ["default", "small"])
@pytest.mark.parametrize("case", list(CASES))
def test_import_refuses_with_one_line_exit_2_and_nothing_in_out(case, blocks, base, tmp_path, capsys, monkeypatch):
    """Every edit of the corpus: one line naming the file, line and column, exit 2, no output.
    ``small``: the reader parses in blocks and scans in chunks (highd_import.reader._BLOCK,
    _CHUNK); with blocks of 4 KB (~30 lines) and chunks of 1000 bytes every edit lies past the
    first block, and the same file, line and column are named."""
    if blocks == "small":
        import highd_import.reader as reader

        monkeypatch.setattr(reader, "_BLOCK", 4096)
        monkeypatch.setattr(reader, "_CHUNK", 1000)
    edit, name, line, column, fragment = CASES[case]
    data = _variant(base, tmp_path, edit)
    out = tmp_path / "work"
    rc = main(["import", str(data), "--out", str(out)])
    captured = capsys.readouterr()
    assert rc == 2, captured.err
    _assert_one_line(captured.err, data, name, line, column, fragment)
    assert not out.exists()


EVALUATED = ["x -1e308", "xVelocity -1e308", "xVelocity 1e4", "tracks not UTF-8", "class not UTF-8",
             "line cut short", "truncated mid-line", "laneId empty", "recording id against the file names",
             "length 1 km", "neighbour not in view", "markings at 1e308", "blank line", "ttc nan"]


@pytest.mark.parametrize("case", EVALUATED)
def test_evaluate_refuses_the_same_files_before_writing(case, base, tmp_path, capsys):
    edit, name, line, column, fragment = CASES[case]
    data = _variant(base, tmp_path, edit)
    out = tmp_path / "out"
    rc = main(["evaluate", str(data), "--model", str(pretrained_path()), "--out", str(out / "metrics.json")])
    captured = capsys.readouterr()
    assert rc == 2, captured.err
    _assert_one_line(captured.err, data, name, line, column, fragment)
    assert not out.exists()


def test_what_real_highd_holds_passes_every_range(base, tmp_path):
    """Congestion at standstill (with speed noise of either sign), an 18.75 m truck, a vehicle
    partly out of view, huge and negative TTC, valid neighbours, location 6, no speed limit,
    a few cm of position noise, the lateral jumps of generated files: all accepted."""
    data = _variant(base, tmp_path, cells(
        cell(R, 2, "locationId", "6"), cell(R, 2, "speedLimit", "-1"),
        cell(M, 5, "width", "18.75"), cell(M, 5, "minTTC", "48325.0"),
        cell(T, 702, "x", "-9.3"), cell(T, 703, "width", "18.75"),
        cell(T, 260, "xVelocity", "0.00"), cell(T, 261, "xVelocity", "0.07"),  # upper: +x is backwards
        cell(T, 262, "xVelocity", "-0.05"), cell(T, 263, "yAcceleration", "-267.1"),
        cell(T, 264, "yVelocity", "-10.2"),  # generated files: SUMO sublane steps
        cell(T, 130, "ttc", "-157059.0"), cell(T, 131, "ttc", "400853.0"), cell(T, 132, "thw", "16.4"),
        cell(T, 133, "dhw", "403.4"),
        cell(T, 21, "precedingId", "3"), cell(T, 22, "leftAlongsideId", "3"),  # track 3 in view from frame 10
        cell(T, 552, "followingId", "1"), cell(T, 253, "rightFollowingId", "4"),
        cell(T, 140, "y", str(29.4 - 0.95 + 0.04)),  # centre 4 cm off the lane centre
    ))
    rec = read_recording(data, "01")
    assert rec.tracks["precedingId"].max() == 3 and rec.tracks_meta.loc[4, "width"] == 18.75


def test_the_readme_lists_every_range_as_the_code_has_it():
    from highd_import.plausibility import ranges_markdown

    readme = (Path(__file__).resolve().parents[1] / "README.md").read_text()
    assert ranges_markdown() in readme


# --- a damaged import folder (evaluate and cosim read it) ----------------------------------------
DAMAGED = {
    "tracks.parquet": lambda p: p.write_bytes(p.read_bytes()[: len(p.read_bytes()) // 2]),
    "recording.json": lambda p: p.write_text("{"),
    "road.json": lambda p: p.write_text('{"x_min": 0}'),
    "events.csv": lambda p: p.write_bytes(b"\xff\xfe\x00garbage"),
}


@pytest.fixture(scope="module")
def imported(base, tmp_path_factory) -> Path:
    from highd_import.importer import import_recordings

    work = tmp_path_factory.mktemp("imported")
    import_recordings(base, work)
    return work


@pytest.mark.parametrize("name", list(DAMAGED))
def test_a_damaged_import_is_named_in_one_line(name, imported, tmp_path, capsys):
    work = tmp_path / "work"
    shutil.copytree(imported, work)
    DAMAGED[name](work / "01" / name)
    out = tmp_path / "out"
    rc = main(["evaluate", str(work / "01"), "--model", str(pretrained_path()), "--out", str(out / "m.json")])
    err = capsys.readouterr().err
    assert rc == 2, err
    assert err.count("\n") == 1 and f"{work / '01' / name}: not readable" in err, err
    assert not out.exists()


def test_a_full_disk_ends_with_one_line_exit_3_and_nothing_in_out(base, tmp_path, capsys, monkeypatch):
    """ENOSPC while writing is no bug and no bad input: one line naming the path, exit 3,
    and the import's staging folder is gone (the same command runs again once there is space)."""
    import errno

    import pandas as pd

    def full(self, path, *a, **k):
        raise OSError(errno.ENOSPC, "No space left on device", str(path))

    monkeypatch.setattr(pd.DataFrame, "to_parquet", full)
    out = tmp_path / "work"
    rc = main(["import", str(base), "--out", str(out)])
    err = capsys.readouterr().err
    assert rc == 3, err
    assert err.startswith("sumo-dncimm: error: no space left on the device writing ") and err.count("\n") == 1, err
    assert "tracks.parquet" in err and "Traceback" not in err
    assert not out.exists()
    # any other OSError is a bug and stays a traceback
    monkeypatch.setattr(pd.DataFrame, "to_parquet", lambda self, p, *a, **k: (_ for _ in ()).throw(
        OSError(errno.EIO, "I/O error", str(p))))
    with pytest.raises(OSError):
        main(["import", str(base), "--out", str(out)])
