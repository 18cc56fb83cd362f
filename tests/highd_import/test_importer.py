"""highd_import: hand-written highD rows, every validation error, SUMO artifacts."""
from __future__ import annotations

import subprocess
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from highd_rows import LOWER, UPPER, write_recording

from highd_import import read_recording
from highd_import.events import find_lane_changes
from highd_import.importer import import_recordings
from highd_import.roadtable import road_table
from sumo_dncimm.cli import main
from sumo_dncimm.common.errors import InputError
from sumo_dncimm.common.selection import parse_selection
from sumo_dncimm.common.sumo_home import sumo_binary


@pytest.fixture()
def data(tmp_path) -> Path:
    return write_recording(tmp_path / "data")


def test_left_change_raises_laneid_on_direction_1_and_lowers_it_on_direction_2(data):
    rec = read_recording(data, "01")
    events = find_lane_changes(rec.tracks, rec.tracks_meta).set_index("id")
    # Track 1 drives on the lower carriageway (+x) from laneId 8 to 7: its left.
    assert (events.loc[1, "fromLane"], events.loc[1, "toLane"], events.loc[1, "cls"]) == (8, 7, "LCL")
    # Track 2 drives on the upper carriageway (-x) from laneId 2 to 3: its left too.
    assert (events.loc[2, "fromLane"], events.loc[2, "toLane"], events.loc[2, "cls"]) == (2, 3, "LCL")
    assert set(events.index) == {1, 2}


def test_right_change_is_lcr_on_both_directions(data):
    tracks = pd.read_csv(data / "01_tracks.csv")
    # Play the two left changes backwards in laneId: a right change each.
    for tid, (a, b) in {1: (8, 7), 2: (2, 3)}.items():
        m = tracks["id"] == tid
        tracks.loc[m, "laneId"] = tracks.loc[m, "laneId"].map({a: b, b: a})
    tracks.to_csv(data / "01_tracks.csv", index=False)
    rec = read_recording(data, "01")
    events = find_lane_changes(rec.tracks, rec.tracks_meta)
    assert list(events["cls"]) == ["LCR", "LCR"]


def test_road_frame_signs_and_lanes(data):
    rec = read_recording(data, "01")
    rec.road = rec.road.with_section(0.0, 420.0)
    t = road_table(rec)
    for tid in (1, 2, 3, 4):
        g = t[t["id"] == tid]
        assert (np.diff(g["s"]) > 0).all(), "s grows along the direction of travel"
        assert (g["v_s"] > 0).all()
    for tid in (1, 2):  # both change left: d grows, lane index from the right goes 0 -> 1
        g = t[t["id"] == tid]
        assert g["d"].iloc[-1] - g["d"].iloc[0] > 3.0
        assert g["lane"].iloc[0] == 0 and g["lane"].iloc[-1] == 1
        assert (g["v_d"].max() > 0.5) and (g["v_d"].min() > -0.05)
    # d is measured from the carriageway's outer edge: lane centres are where they should be.
    up, lo = rec.road.upper, rec.road.lower
    np.testing.assert_allclose(up.widths, np.diff(UPPER))
    np.testing.assert_allclose(lo.widths, np.diff(LOWER)[::-1])
    g = t[t["id"] == 3]  # lower carriageway, laneId 7 = middle lane
    np.testing.assert_allclose(g["d"], lo.centres[1], atol=1e-3)
    assert up.lane_ids == (2, 3, 4) and lo.lane_ids == (8, 7, 6)
    # neighbour lanes: a vehicle in the rightmost lane has none to its right
    assert lo.lane_of_d(np.array([0.1, lo.boundaries[-1] - 0.1])).tolist() == [0, 2]


def test_reader_follows_the_official_highd_conventions(data):
    """What RWTH's highD tools do (read_csv.py): group rows by id, bbox = (x, y, width,
    height) with x, y the upper-left corner, markings parsed as ';'-separated floats."""
    df = pd.read_csv(data / "01_tracks.csv")
    official = {int(tid): rows for tid, rows in df.groupby("id")}
    meta = pd.read_csv(data / "01_recordingMeta.csv")
    upper = np.array([float(v) for v in meta["upperLaneMarkings"][0].split(";")])
    lower = np.array([float(v) for v in meta["lowerLaneMarkings"][0].split(";")])

    rec = read_recording(data, "01")
    np.testing.assert_array_equal(rec.road.upper.markings, upper)
    np.testing.assert_array_equal(rec.road.lower.markings, lower)
    rec.road = rec.road.with_section(0.0, 420.0)
    t = road_table(rec)
    for tid, rows in official.items():
        mine = rec.tracks[rec.tracks["id"] == tid]
        np.testing.assert_array_equal(mine["frame"].to_numpy(), rows["frame"].to_numpy())
        bbox = np.c_[rows["x"], rows["y"], rows["width"], rows["height"]]
        np.testing.assert_allclose(np.c_[mine["x"], mine["y"], mine["width"], mine["height"]], bbox)
        centre_x = rows["x"].to_numpy() + rows["width"].to_numpy() / 2
        centre_y = rows["y"].to_numpy() + rows["height"].to_numpy() / 2
        g = t[t["id"] == tid]
        np.testing.assert_allclose(g["x"], centre_x)
        np.testing.assert_allclose(g["y"], centre_y)


def test_selection_parsing():
    avail = ["01", "02", "03", "05", "09"]
    assert parse_selection("01-03,9", avail) == ["01", "02", "03", "09"]
    assert parse_selection(None, avail) == avail
    with pytest.raises(InputError, match="recording 04 is not there"):
        parse_selection("01-05", avail)
    with pytest.raises(InputError):
        parse_selection("x", avail)


# --- validation: every error names file, line, column; exit 2; no output ------------------
def _edit_csv(path: Path, fn) -> None:
    df = pd.read_csv(path, dtype=str, keep_default_na=False)
    df = fn(df)
    df.to_csv(path, index=False)


def _set(column, row, value):
    def fn(df):
        df.loc[row, column] = value
        return df
    return fn


def _drop_row(row):
    return lambda df: df.drop(index=row).reset_index(drop=True)


def _dup_row(row):
    return lambda df: pd.concat([df.iloc[: row + 1], df.iloc[[row]], df.iloc[row + 1:]]).reset_index(drop=True)


def _row_of(data, tid, frame):
    df = pd.read_csv(data / "01_tracks.csv")
    return int(np.flatnonzero((df["id"] == tid).to_numpy() & (df["frame"] == frame).to_numpy())[0])


CASES = {
    # name: (file, edit(data) -> None, expected fragments of the message)
    "missing file": ("tracksMeta", lambda d: (d / "01_tracksMeta.csv").unlink(),
                     ["01_tracksMeta.csv", "file not found"]),
    "empty file": ("tracks", lambda d: (d / "01_tracks.csv").write_text(""),
                   ["01_tracks.csv", "empty"]),
    "header only": ("tracksMeta", lambda d: (d / "01_tracksMeta.csv").write_text(
        (d / "01_tracksMeta.csv").read_text().splitlines()[0] + "\n"), ["01_tracksMeta.csv", "no data rows"]),
    "missing column": ("tracks", lambda d: _edit_csv(d / "01_tracks.csv", lambda df: df.drop(columns=["laneId"])),
                       ["01_tracks.csv", "line 1", "column 'laneId'", "missing column"]),
    "wrong type": ("tracks", lambda d: _edit_csv(d / "01_tracks.csv", _set("x", 10, "abc")),
                   ["01_tracks.csv", "line 12", "column 'x'", "'abc'", "a finite number"]),
    "nan": ("tracks", lambda d: _edit_csv(d / "01_tracks.csv", _set("y", 5, "")),
            ["01_tracks.csv", "line 7", "column 'y'", "empty"]),
    "inf": ("tracks", lambda d: _edit_csv(d / "01_tracks.csv", _set("xVelocity", 3, "inf")),
            ["01_tracks.csv", "line 5", "column 'xVelocity'", "finite"]),
    "not an integer": ("tracks", lambda d: _edit_csv(d / "01_tracks.csv", _set("laneId", 4, "7.5")),
                       ["01_tracks.csv", "line 6", "column 'laneId'", "whole number"]),
    "duplicate id frame": ("tracks", lambda d: _edit_csv(d / "01_tracks.csv", _dup_row(20)),
                           ["01_tracks.csv", "line 23", "column 'frame'", "twice"]),
    "gap in frames": ("tracks", lambda d: _edit_csv(d / "01_tracks.csv", _drop_row(30)),
                      ["01_tracks.csv", "line 32", "column 'frame'", "jumps", "consecutive"]),
    "laneId on the median": ("tracks", lambda d: _edit_csv(d / "01_tracks.csv", _set("laneId", 40, "5")),
                             ["01_tracks.csv", "line 42", "column 'laneId'", "outside", "one of 8, 7, 6"]),
    "laneId of the other carriageway": ("tracks", lambda d: _edit_csv(d / "01_tracks.csv", _set("laneId", 40, "3")),
                                        ["01_tracks.csv", "line 42", "column 'laneId'"]),
    "numFrames": ("tracksMeta", lambda d: _edit_csv(d / "01_tracksMeta.csv", _set("numFrames", 1, "999")),
                  ["01_tracksMeta.csv", "line 3", "column 'numFrames'"]),
    "frames shifted": ("tracksMeta", lambda d: _edit_csv(d / "01_tracksMeta.csv", lambda df: df.assign(
        initialFrame=df["initialFrame"].astype(int).where(df.index != 0, 2).astype(str),
        finalFrame=df["finalFrame"].astype(int).where(df.index != 0, 251).astype(str))),
        ["01_tracksMeta.csv", "line 2", "column 'initialFrame'", "rows give 1"]),
    "drivingDirection against xVelocity": ("tracksMeta", lambda d: _edit_csv(
        d / "01_tracksMeta.csv", _set("drivingDirection", 0, "1")),
        ["01_tracksMeta.csv", "line 2", "column 'drivingDirection'", "mean xVelocity"]),
    "unknown class": ("tracksMeta", lambda d: _edit_csv(d / "01_tracksMeta.csv", _set("class", 2, "Bus")),
                      ["01_tracksMeta.csv", "line 4", "column 'class'", "Car or Truck"]),
    "track without meta": ("tracksMeta", lambda d: _edit_csv(d / "01_tracksMeta.csv", _drop_row(3)),
                           ["01_tracks.csv", "column 'id'", "not listed"]),
    "markings not numbers": ("recordingMeta", lambda d: _edit_csv(
        d / "01_recordingMeta.csv", _set("upperLaneMarkings", 0, "8.0;abc;15.5")),
        ["01_recordingMeta.csv", "line 2", "column 'upperLaneMarkings'", "not numbers"]),
    "markings decreasing": ("recordingMeta", lambda d: _edit_csv(
        d / "01_recordingMeta.csv", _set("lowerLaneMarkings", 0, "33.2;29.4;25.7;22.0")),
        ["01_recordingMeta.csv", "column 'lowerLaneMarkings'", "increasing"]),
    "markings overlap": ("recordingMeta", lambda d: _edit_csv(
        d / "01_recordingMeta.csv", _set("lowerLaneMarkings", 0, "18.0;21.7;25.4;29.2")),
        ["01_recordingMeta.csv", "column 'lowerLaneMarkings'", "below the upper"]),
    "single marking": ("recordingMeta", lambda d: _edit_csv(
        d / "01_recordingMeta.csv", _set("upperLaneMarkings", 0, "8.0")),
        ["01_recordingMeta.csv", "column 'upperLaneMarkings'", "no lane"]),
    "frame rate": ("recordingMeta", lambda d: _edit_csv(d / "01_recordingMeta.csv", _set("frameRate", 0, "30")),
                   ["01_recordingMeta.csv", "column 'frameRate'", "25"]),
}


@pytest.mark.parametrize("case", sorted(CASES))
def test_bad_input_names_file_row_column_exits_2_and_writes_nothing(case, data, tmp_path, capsys):
    _, edit, fragments = CASES[case]
    edit(data)
    work = tmp_path / "work"
    rc = main(["import", str(data), "--out", str(work)])
    err = capsys.readouterr().err
    assert rc == 2, err
    assert err.startswith("sumo-dncimm: error: ") and err.count("\n") == 1, err
    assert "Traceback" not in err
    for fragment in fragments:
        assert fragment in err, (fragment, err)
    assert not work.exists() or list(work.iterdir()) == []


def test_failed_import_keeps_the_previous_one(data, tmp_path, capsys):
    work = tmp_path / "work"
    assert main(["import", str(data), "--out", str(work)]) == 0
    before = sorted(p.name for p in (work / "01").iterdir())
    _edit_csv(data / "01_tracks.csv", _set("x", 3, "oops"))
    assert main(["import", str(data), "--out", str(work)]) == 2
    assert sorted(p.name for p in (work / "01").iterdir()) == before
    assert [p.name for p in work.iterdir() if p.name.startswith(".")] == []


def test_what_real_highd_contains_is_accepted(data):
    """Negative TTC, sentinels, a stopped vehicle, a 4-lane upper carriageway (location 6)."""
    tracks = pd.read_csv(data / "01_tracks.csv")
    tracks.loc[5, "ttc"] = -3.2
    tracks.loc[6, ["dhw", "thw", "ttc"]] = 0.0
    tracks.to_csv(data / "01_tracks.csv", index=False)
    meta = pd.read_csv(data / "01_recordingMeta.csv")
    meta.loc[0, "upperLaneMarkings"] = "4.3;8.0;11.8;15.5;19.2"  # an extra merging lane on top
    meta.to_csv(data / "01_recordingMeta.csv", index=False)
    # laneIds shift by one on the lower carriageway when the upper has 4 lanes
    tracks = pd.read_csv(data / "01_tracks.csv")
    tm = pd.read_csv(data / "01_tracksMeta.csv")
    lower = tracks["id"].isin(tm.loc[tm["drivingDirection"] == 2, "id"])
    tracks.loc[lower, "laneId"] += 1
    tracks.loc[~lower, "laneId"] += 1  # upper lanes are now 2..5, the old top lane is laneId 3
    tracks.to_csv(data / "01_tracks.csv", index=False)
    rec = read_recording(data, "01")
    assert rec.road.upper.n_lanes == 4 and rec.road.lower.lane_ids == (9, 8, 7)
    assert len(find_lane_changes(rec.tracks, rec.tracks_meta)) == 2


# --- SUMO artifacts -------------------------------------------------------------------
@pytest.mark.sumo
def test_import_writes_a_network_sumolib_reads_and_sumo_runs(data, tmp_path):
    import sumolib

    work = tmp_path / "work"
    summaries = import_recordings(data, work)
    assert summaries[0].line().startswith("01: 4 tracks (3 cars, 1 trucks), lanes 3+3, 2 LCL / 0 LCR")
    folder = work / "01"
    for name in ("01.net.xml", "01.rou.xml", "01.sumocfg", "events.csv", "tracks.parquet", "road.json"):
        assert (folder / name).exists(), name
    net = sumolib.net.readNet(str(folder / "01.net.xml"))
    for edge_id, markings in (("d1", UPPER), ("d2", LOWER)):
        edge = net.getEdge(edge_id)
        widths = [lane.getWidth() for lane in edge.getLanes()]  # index 0 = rightmost
        expected = np.diff(markings) if edge_id == "d1" else np.diff(markings)[::-1]
        np.testing.assert_allclose(widths, expected, atol=1e-3)
        # lane centres lie where the markings say (SUMO y = -image y)
        for k, lane in enumerate(edge.getLanes()):
            y_img = -lane.getShape()[0][1]
            lo, hi = (markings[k], markings[k + 1]) if edge_id == "d1" else \
                (markings[len(markings) - 2 - k], markings[len(markings) - 1 - k])
            assert abs(y_img - 0.5 * (lo + hi)) < 1e-3
    proc = subprocess.run([sumo_binary("sumo"), "-c", str(folder / "01.sumocfg")],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert "Error" not in proc.stderr
    bad = [ln for ln in proc.stderr.splitlines() if "Warning" in ln and "emergency braking" not in ln]
    assert bad == [], bad


def test_counts_in_recording_meta_must_match(data, tmp_path, capsys):
    _edit_csv(data / "01_recordingMeta.csv", _set("numTrucks", 0, "2"))
    assert main(["import", str(data), "--out", str(tmp_path / "w")]) == 2
    err = capsys.readouterr().err
    assert "01_recordingMeta.csv, line 2, column 'numTrucks'" in err


def test_columns_move_into_the_frame_one_at_a_time():
    """_as_frame gives the frame built from the whole dict at once (same dtypes, values,
    order) and empties the dict as it goes, so no column is held twice for long."""
    import numpy as np
    import pandas as pd

    from highd_import.reader import _as_frame

    rng = np.random.default_rng(0)
    cols = {"id": rng.integers(1, 9, 50).astype(float), "x": rng.normal(size=50), "laneId": np.full(50, 2.0)}
    want = pd.DataFrame({c: cols[c].astype(np.int64) if c in ("id", "laneId") else cols[c] for c in cols})
    got = _as_frame(dict(cols), ("id", "x", "laneId"), ("id", "laneId"))
    pd.testing.assert_frame_equal(got, want)
    left = dict(cols)
    _as_frame(left, ("id", "x", "laneId"), ("id", "laneId"))
    assert left == {}
