"""Where a lane exists along the road (highd_import.lanes): the rule on hand-made rows,
the queries, road.json, the importer's network, and a generated location-6 recording."""
from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest

from highd_import.lanes import MARGIN, MIN_TRACKS, OPEN_END, LaneExtents, lane_extents
from highd_import.roadframe import RoadGeometry

# A 4+3 road like location 6: upper laneIds 2 (outer, the merging lane), 3, 4, 5; lower 7, 8, 9.
UPPER = [10.0, 13.25, 17.0, 20.75, 24.5]
LOWER = [29.3, 33.0, 36.7, 40.4]
X_MIN, X_MAX = 0.0, 420.0


def _road() -> RoadGeometry:
    return RoadGeometry.from_markings(UPPER, LOWER, X_MIN, X_MAX)


def _rows(tracks: list[tuple[int, int, float, float]]) -> pd.DataFrame:
    """Rows of (id, laneId, centre x from, centre x to, both included), about one per metre,
    4.5 m long vehicles."""
    out = []
    for tid, lane, a, b in tracks:
        x = np.linspace(a, b, int(abs(b - a)) + 1)
        out.append(pd.DataFrame({"id": tid, "laneId": lane, "x": x - 2.25, "width": 4.5}))
    return pd.concat(out, ignore_index=True)


def _merging(n: int, x_end: float) -> list[tuple[int, int, float, float]]:
    """n upper-carriageway vehicles (towards -x) on laneId 2 from the section's start down
    to near x_end, then on laneId 3; and through traffic on the other lanes."""
    rows = []
    for k in range(n):
        leave = x_end + 5.0 + 3.0 * k  # the last one leaves 5 m before x_end
        rows += [(k + 1, 2, 419.0, leave), (k + 1, 3, leave, 1.0)]
    rows += [(100 + k, lane, 419.0, 1.0) for k, lane in enumerate((3, 4, 5))]
    rows += [(200 + k, lane, 1.0, 419.0) for k, lane in enumerate((7, 8, 9))]
    return rows


def test_a_merging_lane_ends_beyond_the_last_centre_seen_on_it():
    road = _road()
    ext = lane_extents(road, _rows(_merging(MIN_TRACKS, 180.0)))
    s_end = float(road.s_of_x(1, 185.0 - MARGIN))  # last centre at x 185, then MARGIN further on
    assert ext.lane_end_s(1, 0) == pytest.approx(s_end)
    assert np.isneginf(ext.lane_begin_s(1, 0))  # seen from the section's start: open upstream
    # every other lane runs the whole road
    for d, lanes in ((1, (1, 2, 3)), (2, (0, 1, 2))):
        for k in lanes:
            assert np.isposinf(ext.lane_end_s(d, k)) and np.isneginf(ext.lane_begin_s(d, k))
    # vectorised queries: a vehicle on the merging lane, and its right lane seen from lane 1
    s = road.s_of_x(1, np.array([400.0, 300.0, 176.0, 174.0, 100.0]))
    np.testing.assert_array_equal(road.with_lanes(ext).lane_exists(1, 0, s), [True, True, True, False, False])
    np.testing.assert_array_equal(ext.lane_exists(np.array([1, 1, 2, 1]), np.array([1, -1, 0, 4]), s[:4]),
                                  [True, False, True, False])  # lane -1 / 4: no such lane
    left = ext.lane_end_s(1, np.zeros(5, int)) - s
    assert left[0] > left[1] > left[2] > 0 > left[3]  # distance left on the own lane


def test_too_few_tracks_or_centres_near_both_ends_keep_the_lane_full_length():
    road = _road()
    assert lane_extents(road, _rows(_merging(MIN_TRACKS - 1, 180.0))).is_full()
    # a lightly used outer lane whose vehicles reach both ends of the section
    through = [(k + 1, 2, 419.0 - k, OPEN_END - 1.0) for k in range(MIN_TRACKS)]
    assert lane_extents(road, _rows(through + _merging(0, 180.0))).is_full()


def test_a_lane_that_begins_inside_the_section_has_a_closed_upstream_end():
    road = _road()
    # lower carriageway (towards +x): its outer lane (laneId 9) used only from x 150 on
    rows = [(k + 1, 9, 150.0 + 2 * k, 419.0) for k in range(MIN_TRACKS)] + \
        [(100 + k, lane, 419.0, 1.0) for k, lane in enumerate((2, 3, 4, 5))] + [(200, 7, 1.0, 419.0)]
    ext = lane_extents(road, _rows(rows))
    assert ext.lane_begin_s(2, 0) == pytest.approx(float(road.s_of_x(2, 150.0 - MARGIN)))
    assert np.isposinf(ext.lane_end_s(2, 0))
    assert ext.partial(1) is None and ext.partial(2) is not None


def test_road_json_carries_the_extents_and_the_edges():
    road = _road()
    road = road.with_lanes(lane_extents(road, _rows(_merging(MIN_TRACKS, 180.0))))
    data = json.loads(json.dumps(road.to_dict()))
    upper = data["carriageways"][0]
    end = float(road.lane_end_s(1, 0))
    assert upper["lane_extents_s"][0] == [None, pytest.approx(end, abs=1e-3)]
    assert upper["lane_extents_s"][1:] == [[None, None]] * 3
    assert [e["edge"] for e in upper["edges"]] == ["d1a", "d1b"]
    assert upper["edges"][1]["lane_offset"] == 1 and upper["edges"][1]["lanes"] == 3
    back = RoadGeometry.from_dict(data)
    s = np.linspace(0, road.edge_length, 50)
    np.testing.assert_array_equal(back.lane_exists(1, 0, s), road.lane_exists(1, 0, s))
    assert RoadGeometry.from_dict({**data, "carriageways": [
        {k: v for k, v in c.items() if k != "lane_extents_s"} for c in data["carriageways"]]}).lane_extents.is_full()
    # edges along the road
    assert list(road.edge_at(np.array([1, 1, 2]), np.array([end - 1.0, end + 1.0, 5.0]))) == ["d1a", "d1b", "d2"]


def test_full_extents_answer_like_a_road_without_extents():
    ext = LaneExtents.full((3, 2))
    assert ext.is_full() and ext.partial(1) is None
    assert ext.lane_exists(2, 1, 1e9) and not ext.lane_exists(2, 2, 0.0)
    assert np.isnan(ext.lane_end_s(2, 2))


def test_importer_builds_the_lane_only_where_it_exists(tmp_path):
    import sumolib

    from highd_import.sumo_network import build_network

    road = _road()
    road = road.with_lanes(lane_extents(road, _rows(_merging(MIN_TRACKS, 180.0))))
    net = sumolib.net.readNet(str(build_network(road, tmp_path, "m", -1)))
    x_end = float(road.x_of_s(1, road.lane_end_s(1, 0)))
    a, b = net.getEdge("d1a"), net.getEdge("d1b")
    assert len(a.getLanes()) == 4 and len(b.getLanes()) == 3
    assert b.getFromNode().getCoord()[0] == pytest.approx(x_end)
    assert a.getLanes()[0].getOutgoing() == []  # the merging lane ends
    # the other lanes continue, each into the same lane of the carriageway
    for k in (1, 2, 3):
        (conn,) = a.getLanes()[k].getOutgoing()
        assert conn.getToLane().getIndex() == k - 1
        assert -conn.getToLane().getShape()[0][1] == pytest.approx(-a.getLanes()[k].getShape()[0][1])
    assert float(b.getParams()["dncimm.s0"]) == pytest.approx(float(road.lane_end_s(1, 0)))
    assert b.getParams()["dncimm.laneOffset"] == "1"


# --- a generated location-6 recording, imported --------------------------------------
@pytest.fixture(scope="module")
def location6(tmp_path_factory):
    from highd_import.importer import import_recordings
    from sumo_dncimm.generator import generate

    data = tmp_path_factory.mktemp("loc6")
    stats = generate(data, recordings=1, minutes=2.0, locations="6", demand=None, seed=4, workers=1)
    work = tmp_path_factory.mktemp("loc6work")
    import_recordings(data, work)
    return data, work, stats[0]


@pytest.mark.slow
def test_generated_location6_merging_lane_extent_and_labels(location6):
    from highd_import.events import find_lane_changes
    from highd_import.reader import read_recording
    from sumo_dncimm.generator import TRUTH_DIR, TRUTH_FILE
    from sumo_dncimm.generator.networks import load_layout

    data, work, _ = location6
    road = RoadGeometry.from_dict(json.loads((work / "01" / "road.json").read_text()))
    merge = load_layout("location6")["mergingLane"]
    x_end = float(road.x_of_s(1, road.lane_end_s(1, 0)))
    # the imported lane ends between the network's end of it and somewhat before:
    # no centre is seen beyond the real end, and drivers leave it in the last stretch
    assert merge["xEnd"] - MARGIN <= x_end <= merge["xEnd"] + 90.0
    assert road.lane_extents.partial(2) is None
    rec = read_recording(data, "01")
    t = rec.tracks
    on_merge = t[t["laneId"] == 2]
    assert (on_merge["x"] + 0.5 * on_merge["width"]).min() >= merge["xEnd"]  # nobody beyond its end
    # leaving the merging lane is a lane change like any other: laneId 2 -> 3 on the upper
    # carriageway is a change to the left, and SUMO logged each of them
    events = find_lane_changes(rec.tracks, rec.tracks_meta)
    leave = events[(events["fromLane"] == 2) & (events["toLane"] == 3)]
    assert len(leave) >= 3 and (leave["cls"] == "LCL").all()
    truth = pd.read_csv(data / TRUTH_DIR / TRUTH_FILE.format(rid="01"))
    upper = rec.tracks_meta.index[rec.tracks_meta["drivingDirection"] == 1]
    from_merge = truth[(truth["fromLane"] == 0) & truth["id"].isin(upper)]
    assert len(from_merge) == len(leave) and (from_merge["direction"] == "left").all()
    assert sorted(zip(from_merge["id"], from_merge["frame"])) == sorted(zip(leave["id"], leave["crossFrame"]))
    written = pd.read_csv(work / "01" / "events.csv")
    assert len(written[(written["fromLane"] == 2) & (written["toLane"] == 3)]) == len(leave)


@pytest.mark.slow
def test_generated_location6_network_and_replay_in_the_carriageways_frame(location6, tmp_path):
    """The imported chain of edges in SUMO: the lane exists only where road.json says, and
    a replay (SUMO reading s and d across the edges) gives the offline posteriors."""
    import sumolib

    from sumo_dncimm.commands.cosim import cosim_replay

    _, work, _ = location6
    road = RoadGeometry.from_dict(json.loads((work / "01" / "road.json").read_text()))
    net = sumolib.net.readNet(str(work / "01" / "01.net.xml"))
    upper = [net.getEdge(e["edge"]) for e in road.to_dict()["carriageways"][0]["edges"]]
    assert [len(e.getLanes()) for e in upper] == [4, 3]
    assert upper[1].getFromNode().getCoord()[0] == pytest.approx(float(road.x_of_s(1, road.lane_end_s(1, 0))))
    metrics = cosim_replay(work / "01", out=tmp_path / "run", compare_offline=True)
    diff = metrics.consistency["posterior_abs_diff_at_samples"]
    # With the float32 torch bank this case once differed by 4.6e-3 at the samples (9e-3 on
    # 78 of 74,877 rows, 3 vehicles, none near the lane's end: not diagnosed); the default
    # float64 compiled bank gives 2e-5 at the samples, 1.3e-3 at most on any row.
    assert diff["samples"] > 0 and diff["max"] < 1e-3
    assert all(v["abs_diff"] == 0.0 for v in metrics.consistency["macro_f1"].values())
    assert metrics.run["faults"] == {}


def _sumo_extents(net_file):
    """LaneExtents as the SUMO source reads them from a running network's edge parameters."""
    import libsumo

    from sumo_dncimm.common.sumo_home import sumo_home
    from sumo_dncimm.sources.sumo import SumoWorld

    sumo_home()
    libsumo.start(["sumo", "-n", str(net_file), "--end", "1", "--no-step-log", "true"])
    try:
        return SumoWorld(libsumo).lane_extents()
    finally:
        libsumo.close()


@pytest.mark.slow
def test_the_sumo_source_reads_the_lane_extents_from_the_network(tmp_path):
    from highd_import.sumo_network import build_network
    from sumo_dncimm.generator.networks import load_layout

    # an imported network: the same extents as road.json's
    road = _road()
    road = road.with_lanes(lane_extents(road, _rows(_merging(MIN_TRACKS, 180.0))))
    got = _sumo_extents(build_network(road, tmp_path, "m", -1))
    np.testing.assert_allclose(got.begin, road.lane_extents.begin, atol=1e-3)
    np.testing.assert_allclose(got.end, road.lane_extents.end, atol=1e-3)
    # the shipped location 6: the merging lane from x 414 to 180 (its on-ramp is no lane of the road)
    layout = load_layout("location6")
    got = _sumo_extents(layout["netPath"])
    x0 = 420.0 + layout["leadIn"]  # the upper carriageway's s = 0
    assert (got.lane_begin_s(1, 0), got.lane_end_s(1, 0)) == pytest.approx((x0 - 414.0, x0 - 180.0))
    for d, lanes in ((1, (1, 2, 3)), (2, (0, 1, 2))):
        for k in lanes:
            assert np.isneginf(got.lane_begin_s(d, k)) and np.isposinf(got.lane_end_s(d, k))
    assert _sumo_extents(load_layout("highway3x3")["netPath"]) is None
