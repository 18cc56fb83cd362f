"""The recording generator: files in highD's exact format, conventions, consistency.

One small mixed set (a 3+3 and a 2+2 recording) is generated once per session.
"""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from highd_import.columns import (NEIGHBOUR_ID_COLUMNS, RECORDING_META_COLUMNS, RECORDING_META_FILE,
                                  TRACKS_COLUMNS, TRACKS_FILE, TRACKS_META_COLUMNS, TRACKS_META_FILE)
from sumo_dncimm.common.provenance import file_sha256, source_digest
from sumo_dncimm.generator import (GENERATOR_FILE, TRUTH_COLUMNS, TRUTH_DIR, TRUTH_FILE, format_stats, generate,
                                   layouts_for)
from sumo_dncimm.generator.networks import LAYOUTS, NETWORKS_DIR, load_layout

pytestmark = pytest.mark.sumo  # the generator drives SUMO

SEED = 7
# Exact positions (no sensor noise): the geometry tests check the true state.
ARGS = dict(recordings=2, minutes=1.0, lanes="mixed", demand={"2": 2000.0, "3": 2500.0}, seed=SEED,
            position_noise=0.0)
SECTION = 420.0  # [m]
FRAME_RATE = 25  # [Hz]
RIDS = ("01", "02")


@pytest.fixture(scope="session")
def generated(tmp_path_factory):
    out = tmp_path_factory.mktemp("generated")
    stats = generate(out, **ARGS)
    return out, stats


def _load(out: Path, rid: str):
    rec = pd.read_csv(out / RECORDING_META_FILE.format(rid=rid))
    meta = pd.read_csv(out / TRACKS_META_FILE.format(rid=rid))
    tracks = pd.read_csv(out / TRACKS_FILE.format(rid=rid))
    truth = pd.read_csv(out / TRUTH_DIR / TRUTH_FILE.format(rid=rid))
    return rec, meta, tracks, truth


def _markings(rec: pd.DataFrame):
    up = [float(v) for v in rec.loc[0, "upperLaneMarkings"].split(";")]
    lo = [float(v) for v in rec.loc[0, "lowerLaneMarkings"].split(";")]
    return up, lo


def _lane_from_centre(tracks: pd.DataFrame, up, lo) -> np.ndarray:
    """highD laneId from the centre and the markings: 1 above the road, median n+2."""
    edges = np.array(up + lo)
    cy = (tracks["y"] + 0.5 * tracks["height"]).to_numpy()
    assert not np.isin(cy, edges).any(), "a centre lies exactly on a marking"
    k = np.searchsorted(edges, cy)  # 0 above, 1..n upper lanes, n+1 median, ...
    return k + 1


@pytest.mark.parametrize("rid", RIDS)
def test_files_exist_with_exact_columns(generated, rid):
    out, _ = generated
    for name, cols in ((RECORDING_META_FILE, RECORDING_META_COLUMNS),
                       (TRACKS_META_FILE, TRACKS_META_COLUMNS), (TRACKS_FILE, TRACKS_COLUMNS)):
        path = out / name.format(rid=rid)
        assert path.exists()
        assert path.read_text().splitlines()[0] == ",".join(cols)
    truth = out / TRUTH_DIR / TRUTH_FILE.format(rid=rid)
    assert truth.read_text().splitlines()[0] == ",".join(TRUTH_COLUMNS)
    assert not list(out.glob(".*.partial*")) and not list(out.glob(".sumo-run-*"))


def test_mixed_set_has_both_layouts(generated):
    out, stats = generated
    assert sorted(s.layout for s in stats) == ["highway2x2", "highway3x3"]
    assert [s.layout for s in stats] == layouts_for(2, "mixed", SEED)
    text = format_stats(stats)
    assert "01" in text and "all:" in text
    for s in stats:
        assert s.tracks > 20 and s.cars > s.trucks > 0
        assert s.car_speed > s.truck_speed > 15.0


def test_recording_meta(generated):
    out, stats = generated
    for rid, st in zip(RIDS, stats):
        rec, meta, tracks, _ = _load(out, rid)
        layout = load_layout(st.layout)
        r = rec.loc[0]
        assert int(r["id"]) == int(rid) and r["frameRate"] == FRAME_RATE
        assert r["speedLimit"] == layout["speedLimit"]
        assert r["duration"] == pytest.approx(ARGS["minutes"] * 60.0)
        assert r["numVehicles"] == len(meta) == r["numCars"] + r["numTrucks"]
        assert r["numTrucks"] == (meta["class"] == "Truck").sum()
        assert r["totalDrivenDistance"] == pytest.approx(meta["traveledDistance"].sum(), abs=0.01)
        assert r["totalDrivenTime"] == pytest.approx(len(tracks) / FRAME_RATE, abs=0.01)
        assert len(str(r["month"]).split(".")) == 2 and r["weekDay"] in ("Mon", "Tue", "Wed", "Thu", "Fri")
        assert len(r["startTime"]) == 5 and r["startTime"][2] == ":"
        up, lo = _markings(rec)
        assert up == layout["upperLaneMarkings"] and lo == layout["lowerLaneMarkings"]
        assert up == sorted(up) and lo == sorted(lo) and up[-1] < lo[0]


def test_determinism_and_seed(generated, tmp_path):
    out, _ = generated
    same = generate(tmp_path / "same", **{**ARGS, "recordings": 1})
    assert same[0].layout == layouts_for(1, "mixed", SEED)[0]
    for name in (RECORDING_META_FILE, TRACKS_META_FILE, TRACKS_FILE):
        f = name.format(rid="01")
        assert (tmp_path / "same" / f).read_bytes() == (out / f).read_bytes(), f
    t = TRUTH_DIR + "/" + TRUTH_FILE.format(rid="01")
    assert (tmp_path / "same" / t).read_bytes() == (out / t).read_bytes()
    generate(tmp_path / "other", **{**ARGS, "recordings": 1, "seed": SEED + 1,
                                    "lanes": "3" if same[0].layout == "highway3x3" else "2"})
    f = TRACKS_FILE.format(rid="01")
    assert (tmp_path / "other" / f).read_bytes() != (out / f).read_bytes()
    # what wrote each copy: the same record for the same job, the files' own hashes
    record = _generator_record(out, "01")
    assert _generator_record(tmp_path / "same", "01") == record
    assert record["generator_sha256"] == source_digest() and record["job"]["seed"] == SEED
    assert set(record["files"]) == {RECORDING_META_FILE.format(rid="01"), TRACKS_META_FILE.format(rid="01"), f, t}
    for name, sha in record["files"].items():
        assert file_sha256(out / name) == sha, name
    other = _generator_record(tmp_path / "other", "01")
    assert other["files"][f] != record["files"][f]
    assert other["job"]["seed"] == SEED + 1


def _generator_record(folder: Path, rid: str) -> dict:
    return json.loads((folder / TRUTH_DIR / GENERATOR_FILE.format(rid=rid)).read_text())


def test_first_id_writes_the_same_recording_into_another_folder(generated, tmp_path):
    """Recording 02 of a seed is the same file whether a run of two wrote it or a run of
    one from ``first_id=2`` (so a second run can add recordings to a folder)."""
    out, _ = generated
    added = generate(tmp_path / "added", **{**ARGS, "recordings": 1, "first_id": 2})
    assert [s.recording for s in added] == ["02"]
    assert not (tmp_path / "added" / TRACKS_FILE.format(rid="01")).exists()
    for name in (RECORDING_META_FILE, TRACKS_META_FILE, TRACKS_FILE):
        f = name.format(rid="02")
        assert (tmp_path / "added" / f).read_bytes() == (out / f).read_bytes(), f
    with pytest.raises(ValueError, match="first_id"):
        generate(tmp_path / "bad", **{**ARGS, "recordings": 5, "first_id": 96})


@pytest.mark.parametrize("rid", RIDS)
def test_frames_geometry_and_directions(generated, rid):
    out, _ = generated
    rec, meta, tracks, _ = _load(out, rid)
    up, lo = _markings(rec)
    n, m = len(up) - 1, len(lo) - 1
    assert tracks["frame"].min() >= 1 and tracks["frame"].max() <= rec.loc[0, "duration"] * FRAME_RATE
    assert tracks["frame"].min() == 1  # vehicles are on the road when recording starts
    cx = tracks["x"] + 0.5 * tracks["width"]
    assert cx.between(0.0, SECTION).all()
    assert np.allclose(tracks["frontSightDistance"] + tracks["backSightDistance"], SECTION, atol=2e-3)
    direction = tracks["id"].map(meta.set_index("id")["drivingDirection"])
    upper = direction == 1
    assert (tracks.loc[upper, "xVelocity"] < 0).all() and (tracks.loc[~upper, "xVelocity"] > 0).all()
    # frontSightDistance is measured along the direction of travel
    assert np.allclose(tracks.loc[upper, "frontSightDistance"], cx[upper], atol=2e-3)
    assert np.allclose(tracks.loc[~upper, "frontSightDistance"], SECTION - cx[~upper], atol=2e-3)
    lane = tracks["laneId"]
    assert lane[upper].isin(range(2, n + 2)).all()
    assert lane[~upper].isin(range(n + 3, n + m + 3)).all()
    expected = {3: {2, 3, 4, 6, 7, 8}, 2: {2, 3, 5, 6}}[n]
    assert set(lane.unique()) <= expected
    # laneId is the lane of the centre between the markings
    assert np.array_equal(_lane_from_centre(tracks, up, lo), lane.to_numpy())
    # positions move with the velocities: along the road with the mean of the last
    # two speeds (SUMO's update with held accelerations), across with the lateral speed
    same = tracks["id"].diff() == 0
    vx = tracks["xVelocity"]
    assert np.allclose(tracks["x"].diff()[same], (0.5 * (vx + vx.shift()) / FRAME_RATE)[same], atol=2e-3)
    assert np.allclose(tracks["y"].diff()[same], (tracks["yVelocity"] / FRAME_RATE)[same], atol=3e-3)
    assert np.allclose((vx.diff() * FRAME_RATE)[same], tracks["xAcceleration"][same], atol=0.03)
    vy = tracks["yVelocity"]
    assert np.allclose((vy.diff() * FRAME_RATE)[same], tracks["yAcceleration"][same], atol=0.03)


@pytest.mark.parametrize("rid", RIDS)
def test_lane_changes_match_sumo_truth_and_sides(generated, rid):
    out, _ = generated
    _, meta, tracks, truth = _load(out, rid)
    same = tracks["id"].diff() == 0
    changed = tracks[same & (tracks["laneId"].diff() != 0)]
    assert set(zip(changed["id"], changed["frame"])) == set(zip(truth["id"], truth["frame"]))
    assert len(changed) == len(truth)
    # a left change raises laneId on direction 1 and lowers it on direction 2
    before = tracks.set_index(["id", "frame"])["laneId"]
    t = truth.assign(
        lane_before=[before[(i, f - 1)] for i, f in zip(truth["id"], truth["frame"])],
        lane_after=[before[(i, f)] for i, f in zip(truth["id"], truth["frame"])],
        drivingDirection=truth["id"].map(meta.set_index("id")["drivingDirection"]))
    step = np.sign(t["lane_after"] - t["lane_before"])
    left = t["direction"] == "left"
    assert (left == (t["toLane"] > t["fromLane"])).all()
    d1 = t["drivingDirection"] == 1
    assert (step[d1 & left] == 1).all() and (step[d1 & ~left] == -1).all()
    assert (step[~d1 & left] == -1).all() and (step[~d1 & ~left] == 1).all()
    assert (abs(t["lane_after"] - t["lane_before"]) == 1).all()


def test_some_lane_changes_happen(generated):
    out, stats = generated
    assert sum(len(_load(out, rid)[3]) for rid in RIDS) > 0
    assert sum(s.lane_changes for s in stats) == sum(len(_load(out, rid)[3]) for rid in RIDS)


@pytest.mark.parametrize("rid", RIDS)
def test_neighbours_present_and_consistent(generated, rid):
    out, _ = generated
    _, meta, tracks, _ = _load(out, rid)
    present = set(zip(tracks["id"], tracks["frame"]))
    lane_at = tracks.set_index(["id", "frame"])["laneId"]
    direction = tracks["id"].map(meta.set_index("id")["drivingDirection"]).to_numpy()
    left_step = np.where(direction == 1, 1, -1)
    for col in NEIGHBOUR_ID_COLUMNS:
        has = tracks[col] != 0
        ids = tracks.loc[has, col].to_numpy()
        frames = tracks.loc[has, "frame"].to_numpy()
        assert all((i, f) in present for i, f in zip(ids, frames)), col
        other_lane = lane_at.loc[list(zip(ids, frames))].to_numpy()
        own = tracks.loc[has, "laneId"].to_numpy()
        offset = {"preceding": 0, "following": 0, "left": 1, "right": -1}[
            next(k for k in ("left", "right", "preceding", "following") if col.startswith(k))]
        assert np.array_equal(other_lane, own + offset * left_step[has.to_numpy()]), col
    # A precedes B  =>  B follows A (same lane, same frame)
    p = tracks[tracks["precedingId"] != 0]
    follower_of = tracks.set_index(["id", "frame"])["followingId"]
    assert (follower_of.loc[list(zip(p["precedingId"], p["frame"]))].to_numpy() == p["id"].to_numpy()).all()
    f = tracks[tracks["followingId"] != 0]
    leader_of = tracks.set_index(["id", "frame"])["precedingId"]
    assert (leader_of.loc[list(zip(f["followingId"], f["frame"]))].to_numpy() == f["id"].to_numpy()).all()
    # geometry: preceding ahead, alongside overlapping, side preceding/following not overlapping
    cx = (tracks["x"] + 0.5 * tracks["width"]).to_numpy()
    s = np.where(direction == 2, cx, -cx)
    half = 0.5 * tracks["width"].to_numpy()
    row = pd.Series(np.arange(len(tracks)), index=pd.MultiIndex.from_arrays([tracks["id"], tracks["frame"]]))
    for col, rel in (("precedingId", "ahead"), ("leftPrecedingId", "clear_ahead"),
                     ("rightPrecedingId", "clear_ahead"), ("leftFollowingId", "clear_behind"),
                     ("rightFollowingId", "clear_behind"), ("leftAlongsideId", "overlap"),
                     ("rightAlongsideId", "overlap")):
        has = np.flatnonzero(tracks[col].to_numpy() != 0)
        o = row.loc[list(zip(tracks[col].to_numpy()[has], tracks["frame"].to_numpy()[has]))].to_numpy()
        if rel == "ahead":
            assert (s[o] > s[has]).all()
        elif rel == "clear_ahead":
            assert (s[o] - half[o] > s[has] + half[has]).all(), col
        elif rel == "clear_behind":
            assert (s[o] + half[o] < s[has] - half[has]).all(), col
        else:
            assert (np.abs(s[o] - s[has]) <= half[o] + half[has] + 1e-9).all(), col


@pytest.mark.parametrize("rid", RIDS)
def test_dhw_thw_ttc(generated, rid):
    out, _ = generated
    _, meta, tracks, _ = _load(out, rid)
    has = tracks["precedingId"] != 0
    none = tracks[~has]
    assert (none[["dhw", "thw", "ttc", "precedingXVelocity"]] == 0).all().all()
    p = tracks[has]
    idx = tracks.set_index(["id", "frame"])
    key = list(zip(p["precedingId"], p["frame"]))
    lead = idx.loc[key]
    direction = p["id"].map(meta.set_index("id")["drivingDirection"]).to_numpy()
    # net gap from the ego's front bumper to the leader's rear along the travel direction
    gap = np.where(direction == 2, lead["x"].to_numpy() - (p["x"] + p["width"]).to_numpy(),
                   p["x"].to_numpy() - (lead["x"] + lead["width"]).to_numpy())
    assert np.allclose(p["dhw"], np.maximum(gap, 0.0), atol=2e-3)
    assert (p["dhw"] >= 0).all()
    assert np.allclose(p["precedingXVelocity"], lead["xVelocity"].to_numpy())
    v = p["xVelocity"].abs().to_numpy()
    assert np.allclose(p["thw"], p["dhw"] / v, rtol=1e-3, atol=2e-3)
    closing = v - p["precedingXVelocity"].abs().to_numpy()
    ok = np.abs(closing) > 0.05
    assert np.allclose(p["ttc"][ok], p["dhw"][ok] / closing[ok], rtol=1e-3, atol=2e-3)
    nonzero = p["ttc"].to_numpy() != 0
    assert np.array_equal(p["ttc"].to_numpy()[nonzero] < 0, closing[nonzero] < 0)  # < 0: gap opens


@pytest.mark.parametrize("rid", RIDS)
def test_tracks_meta_agrees_with_tracks(generated, rid):
    out, _ = generated
    _, meta, tracks, _ = _load(out, rid)
    g = tracks.groupby("id")
    m = meta.set_index("id")
    assert list(m.index) == sorted(tracks["id"].unique()) == list(range(1, len(m) + 1))
    assert (g["frame"].min() == m["initialFrame"]).all() and (g["frame"].max() == m["finalFrame"]).all()
    assert (m["numFrames"] == m["finalFrame"] - m["initialFrame"] + 1).all()
    assert (g.size() == m["numFrames"]).all()  # no gaps
    assert (g["width"].nunique() == 1).all() and (g["width"].first() == m["width"]).all()
    assert (g["height"].first() == m["height"]).all()
    assert m["class"].isin(["Car", "Truck"]).all()
    assert (m.loc[m["class"] == "Truck", "width"] > m.loc[m["class"] == "Car", "width"].max()).all()
    speed = tracks["xVelocity"].abs().groupby(tracks["id"])
    assert np.allclose(speed.min(), m["minXVelocity"]) and np.allclose(speed.max(), m["maxXVelocity"])
    assert np.allclose(speed.mean(), m["meanXVelocity"], atol=1e-3)
    assert (m["minXVelocity"] > 0).all()
    for col, meta_col in (("dhw", "minDHW"), ("thw", "minTHW"), ("ttc", "minTTC")):
        pos = tracks[col].where(tracks[col] > 0).groupby(tracks["id"]).min().fillna(-1.0)
        assert np.allclose(pos, m[meta_col]), meta_col
    changes = tracks.groupby("id")["laneId"].apply(lambda s: int((s.diff().fillna(0) != 0).sum()))
    assert (changes == m["numLaneChanges"]).all()
    cx = tracks["x"] + 0.5 * tracks["width"]
    travelled = (cx.groupby(tracks["id"]).max() - cx.groupby(tracks["id"]).min())
    assert np.allclose(m["traveledDistance"], travelled, rtol=0.01, atol=0.05)


@pytest.mark.parametrize("name", ["highway2x2", "highway3x3"])  # one edge per carriageway
def test_networks_match_layout(name):
    import sumolib

    layout = load_layout(name)
    net = sumolib.net.readNet(str(NETWORKS_DIR / name / layout["netFile"]))
    up, lo = layout["upperLaneMarkings"], layout["lowerLaneMarkings"]
    for edge_id, markings in (("d1", up), ("d2", lo)):
        edge = net.getEdge(edge_id)
        lanes = edge.getLanes()
        assert "_" not in edge_id
        assert len(lanes) == len(layout["laneWidths"][edge_id]) == len(markings) - 1
        assert [round(l.getWidth(), 3) for l in lanes] == layout["laneWidths"][edge_id]
        assert edge.getLength() == pytest.approx(layout["leadIn"] + SECTION + layout["leadOut"])
        for lane in lanes:
            (x0, y0), (x1, y1) = lane.getShape()[0], lane.getShape()[-1]
            assert y0 == y1  # straight, along x
            # lane index 0 is the outer lane; its centre lies midway between its markings
            i = lane.getIndex()
            k = i if edge_id == "d1" else len(markings) - 2 - i
            assert -y0 == pytest.approx(0.5 * (markings[k] + markings[k + 1]), abs=1e-4)
            assert (x1 < x0) if edge_id == "d1" else (x1 > x0)
    for w in layout["laneWidths"]["d1"] + layout["laneWidths"]["d2"]:
        assert 3.6 <= w <= 4.0
        assert (w / layout["lateralResolution"]) == pytest.approx(round(w / layout["lateralResolution"]))
    assert 2.0 <= lo[0] - up[-1] <= 6.0
    assert json.loads((NETWORKS_DIR / name / "layout.json").read_text())["edges"] == {"upper": "d1", "lower": "d2"}


def test_bad_arguments_are_refused(tmp_path):
    for kwargs in ({"recordings": 0}, {"lanes": "4"}, {"demand": -1.0}, {"minutes": 0.0}, {"seed": -3},
                   {"demand": {"4": 100.0}}, {"lanes": "2", "demand": {"3": 2000.0}}):
        with pytest.raises(ValueError):
            generate(tmp_path, **kwargs)
    assert not list(tmp_path.iterdir())


def test_command_line_refuses_bad_demand(tmp_path, capsys):
    from sumo_dncimm.generator.__main__ import main

    assert main([str(tmp_path / "out"), "--demand", "-5"]) == 2
    assert "demand" in capsys.readouterr().err
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("name", sorted(LAYOUTS))
def test_shipped_networks_are_reproducible(name, tmp_path):
    from sumo_dncimm.generator.networks import build_network

    folder = build_network(LAYOUTS[name], tmp_path / name)
    for path in sorted((NETWORKS_DIR / name).iterdir()):
        assert (folder / path.name).read_bytes() == path.read_bytes(), path.name


# --- sensor model ------------------------------------------------------------------
def test_position_noise_has_the_asked_sd_and_is_independent():
    from sumo_dncimm.sensor import add_position_noise

    x = np.linspace(0.0, 400.0, 200_000)
    y = np.full_like(x, 12.5)
    x0, y0 = x.copy(), y.copy()
    nx, ny = add_position_noise(x, y, 0.03, np.random.default_rng(1))
    ex, ey = nx - x, ny - y
    assert np.array_equal(x, x0) and np.array_equal(y, y0)  # inputs untouched
    for e in (ex, ey):  # sd of the sd estimate: 0.03 / sqrt(2 n) = 5e-5
        assert abs(e.std() - 0.03) < 3e-4 and abs(e.mean()) < 3e-4
    assert abs(np.corrcoef(ex, ey)[0, 1]) < 0.01
    assert abs(np.corrcoef(ex[1:], ex[:-1])[0, 1]) < 0.01  # independent per frame
    again = add_position_noise(x, y, 0.03, np.random.default_rng(1))
    assert np.array_equal(again[0], nx) and np.array_equal(again[1], ny)
    zx, zy = add_position_noise(x, y, 0.0, np.random.default_rng(1))
    assert np.array_equal(zx, x) and np.array_equal(zy, y)
    grid = add_position_noise(np.zeros((3, 4)), np.zeros((3, 4)), 0.1, np.random.default_rng(2))
    assert grid[0].shape == (3, 4)


@pytest.mark.parametrize("bad", [-0.01, float("nan"), float("inf"), "abc", None, True])
def test_position_noise_refuses_bad_sd(bad):
    from sumo_dncimm.sensor import add_position_noise, check_noise_sd

    with pytest.raises(ValueError, match="position noise"):
        check_noise_sd(bad)
    with pytest.raises(ValueError):
        add_position_noise(np.zeros(3), np.zeros(3), bad, np.random.default_rng(0))
    with pytest.raises(ValueError):
        add_position_noise(np.zeros(3), np.zeros(4), 0.03, np.random.default_rng(0))


def test_noisy_recording_differs_only_in_positions(generated, tmp_path):
    """Same seed with sensor noise: x and y move by N(0, sd^2), every other column and
    file is byte for byte the noise-free one (velocities, laneId, gaps from the truth)."""
    out, _ = generated
    sd = 0.03
    generate(tmp_path / "noisy", **{**ARGS, "recordings": 1, "position_noise": sd})
    clean = pd.read_csv(out / TRACKS_FILE.format(rid="01"))
    noisy = pd.read_csv(tmp_path / "noisy" / TRACKS_FILE.format(rid="01"))
    assert list(noisy.columns) == list(TRACKS_COLUMNS) and len(noisy) == len(clean)
    others = [c for c in TRACKS_COLUMNS if c not in ("x", "y")]
    pd.testing.assert_frame_equal(noisy[others], clean[others])
    for c in ("x", "y"):
        e = (noisy[c] - clean[c]).to_numpy()
        assert abs(e.std() - sd) < 0.03 * sd and abs(e.mean()) < 0.05 * sd, c
        assert np.allclose(noisy[c] * 1000, np.round(noisy[c] * 1000), rtol=0, atol=1e-6)  # to the mm
    assert abs(np.corrcoef(noisy["x"] - clean["x"], noisy["y"] - clean["y"])[0, 1]) < 0.05
    for name in (TRACKS_META_FILE, RECORDING_META_FILE):
        f = name.format(rid="01")
        assert (tmp_path / "noisy" / f).read_bytes() == (out / f).read_bytes(), f
    t = TRUTH_DIR + "/" + TRUTH_FILE.format(rid="01")
    assert (tmp_path / "noisy" / t).read_bytes() == (out / t).read_bytes()
    # the importer reads the noisy files and finds exactly SUMO's lane changes (from laneId)
    from highd_import import read_recording
    from highd_import.events import find_lane_changes

    rec = read_recording(tmp_path / "noisy", "01")
    events = find_lane_changes(rec.tracks, rec.tracks_meta)
    truth = pd.read_csv(tmp_path / "noisy" / t)
    assert set(zip(events["id"], events["crossFrame"])) == set(zip(truth["id"], truth["frame"]))


@pytest.mark.parametrize("bad", ["-0.5", "abc", "nan"])
def test_cli_refuses_bad_position_noise(bad, tmp_path, capsys):
    from sumo_dncimm.cli import main

    assert main(["generate", str(tmp_path / "out"), "--position-noise", bad]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "--position-noise" in err and bad in err
    assert not (tmp_path / "out").exists()
