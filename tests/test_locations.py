"""The six highD locations as generator layouts: the envelope, drawn cross-sections, the
shipped networks (read with sumolib) and location 6's merging lane."""
from __future__ import annotations

import json

import numpy as np
import pytest

from sumo_dncimm.generator.locations import (HIGHD_MEAN_DURATION, LOCATION_LAYOUTS, LOCATIONS, draw_layout,
                                             locations_for, parse_locations)
from sumo_dncimm.generator.networks import NETWORKS_DIR, SECTION_X_MAX, SECTION_X_MIN, build_network, load_layout
from sumo_dncimm.generator.shipped import shipped_layouts
from sumo_dncimm.generator.recipes import location_recipe

# shared/spec/highd-envelope.md, typed in again here (not imported from the code under test):
# lanes (upper, lower), speed limits, lane widths, medians, tracks per recording, trucks
ENVELOPE = {
    1: ((3, 3), {33.33}, (3.60, 4.41), (5.27, 6.10), (1410, 2949), (0.08, 0.25)),
    2: ((2, 2), {-1.0}, (3.84, 4.08), (4.57, 4.69), (914, 1113), (0.18, 0.25)),
    3: ((3, 3), {36.11}, (3.56, 4.00), (1.91, 2.00), (1163, 1368), (0.27, 0.29)),
    4: ((3, 3), {-1.0}, (3.53, 4.06), (4.86, 5.04), (855, 1620), (0.18, 0.22)),
    5: ((2, 2), {-1.0}, (3.72, 4.21), (4.68, 4.92), (607, 1314), (0.16, 0.23)),
    6: ((4, 3), {-1.0, 33.33}, (3.12, 4.06), (4.75, 4.92), (714, 1467), (0.18, 0.22)),
}


def _widths(spec):
    return list(spec.upper_lane_widths) + list(spec.lower_lane_widths)


@pytest.mark.parametrize("loc_id", sorted(ENVELOPE))
def test_location_table_is_the_envelope(loc_id):
    lanes, limits, width, median, tracks, trucks = ENVELOPE[loc_id]
    loc = LOCATIONS[loc_id]
    assert loc.lanes == lanes and set(loc.speed_limits) == limits
    assert loc.lane_width == width and loc.median == median and loc.tracks == tracks and loc.trucks == trucks
    assert loc.merging_lane == (loc_id == 6)
    # the demand gives the location's tracks per recording at highD's mean length (rounded to
    # 10 veh/h), but free flow is kept below 1,200 veh/h/lane
    at_cap = 2 * 1200.0 * lanes[1] * HIGHD_MEAN_DURATION / 3600
    for d, t in zip(loc.demand, tracks):
        assert abs(2 * d * HIGHD_MEAN_DURATION / 3600 - min(t, at_cap)) <= 2 * 5 * HIGHD_MEAN_DURATION / 3600
    assert loc.demand[0] < loc.demand[1]


@pytest.mark.parametrize("loc_id", sorted(ENVELOPE))
def test_drawn_cross_sections_stay_in_the_envelope_and_divide_by_their_sublanes(loc_id):
    lanes, limits, (w_lo, w_hi), (m_lo, m_hi), _, _ = ENVELOPE[loc_id]
    seen_widths, seen_limits = [], set()
    for k in range(40):
        spec = draw_layout(LOCATIONS[loc_id], np.random.default_rng(k))
        assert (len(spec.upper_lane_widths), len(spec.lower_lane_widths)) == lanes
        for w in _widths(spec):
            assert w_lo - 1e-9 <= w <= w_hi + 1e-9
            k_sub = w / spec.lateral_resolution
            assert abs(k_sub - round(k_sub)) < 1e-6, (w, spec.lateral_resolution)
        assert m_lo <= spec.median <= m_hi
        assert spec.speed_limit in limits
        seen_widths += _widths(spec)
        seen_limits.add(spec.speed_limit)
        if loc_id == 6:
            assert spec.merge is not None and spec.upper_lane_widths[0] <= 3.5  # the narrow merging lane
    # drawn, not fixed: the widths cover a good part of the range, every limit appears
    assert max(seen_widths) - min(seen_widths) > 0.4 * (w_hi - w_lo)
    assert seen_limits == limits
    assert draw_layout(LOCATIONS[loc_id], np.random.default_rng(3)) == \
        draw_layout(LOCATIONS[loc_id], np.random.default_rng(3))


@pytest.mark.parametrize("loc_id", sorted(ENVELOPE))
def test_recipes_draw_trucks_and_demand_within_the_location(loc_id):
    *_, (t_lo, t_hi), (tr_lo, tr_hi) = ENVELOPE[loc_id]
    recipes = [location_recipe(loc_id, i, 11, "mixed", None, "highd") for i in range(1, 200)]
    shares = [r["truckShare"] for r in recipes]
    assert tr_lo <= min(shares) and max(shares) <= tr_hi
    free = [r for r in recipes if not r["congested"]]
    expected_tracks = [2 * r["demand"] * HIGHD_MEAN_DURATION / 3600 for r in free]
    assert t_lo - 20 <= min(expected_tracks) and max(expected_tracks) <= t_hi + 20
    assert all(389 / 60 <= r["minutes"] <= 1251 / 60 for r in recipes)
    congested = np.mean([r["congested"] for r in recipes])
    assert congested == pytest.approx(LOCATIONS[loc_id].congested_share, abs=0.1)
    assert all(location_recipe(loc_id, i, 11, "congested", None, 2.0)["congested"] for i in range(1, 5))
    assert not any(location_recipe(loc_id, i, 11, "free", None, 2.0)["congested"] for i in range(1, 5))


def test_location_selection():
    assert parse_locations("1-6") == [1, 2, 3, 4, 5, 6]
    assert parse_locations("6") == [6] and parse_locations("1,3,6") == [1, 3, 6]
    assert parse_locations("mixed") == "mixed"
    for bad in ("0", "7", "1-9", "x", "3-1"):
        with pytest.raises(ValueError):
            parse_locations(bad)
    mixed = locations_for(600, "mixed", 0)
    assert np.mean(np.array(mixed) == 1) == pytest.approx(37 / 60, abs=0.06)  # highD's share of location 1
    assert locations_for(6, [2, 6], 0) in ([2, 6] * 3, [6, 2] * 3)
    # highd: recording k where highD's recording k is (shared/spec/highd-envelope.md, typed in again)
    assert parse_locations("highd") == "highd"
    real = {**{k: 2 for k in (1, 2, 3)}, **{k: 3 for k in (4, 5, 6)}, **{k: 4 for k in range(7, 11)},
            **{k: 1 for k in (*range(11, 15), *range(25, 58))}, **{k: 5 for k in range(15, 25)},
            **{k: 6 for k in (58, 59, 60)}}
    assert locations_for(60, "highd", 3) == [real[k] for k in range(1, 61)]
    assert locations_for(6, "highd", 0) == [2, 2, 2, 3, 3, 3]
    with pytest.raises(ValueError, match="at most 60"):
        locations_for(61, "highd", 0)


def _lanes_at(net, direction_edges, x):
    """(lane centre image y, width) of every lane of the carriageway's edge covering image x."""
    for edge in direction_edges:
        (x0, _), (x1, _) = edge.getLanes()[0].getShape()[0], edge.getLanes()[0].getShape()[-1]
        if min(x0, x1) <= x <= max(x0, x1):
            return sorted((-lane.getShape()[0][1], lane.getWidth()) for lane in edge.getLanes())
    raise AssertionError(f"no edge at x={x}")


@pytest.mark.parametrize("name", sorted(LOCATION_LAYOUTS) + ["highway3x3-bottleneck"])
def test_shipped_networks_have_their_lanes_where_the_layout_says(name):
    import sumolib

    layout = load_layout(name)
    net = sumolib.net.readNet(layout["netPath"])
    for key, markings in (("upper", layout["upperLaneMarkings"]), ("lower", layout["lowerLaneMarkings"])):
        cw = "d1" if key == "upper" else "d2"
        edges = [net.getEdge(e) for e in layout["edges"][key].split()]
        extents = layout.get("laneExtents", {}).get(cw)
        for x in np.arange(SECTION_X_MIN + 1.5, SECTION_X_MAX, 7.0):  # off the edge ends
            lanes = _lanes_at(net, edges, x)
            centres = [0.5 * (a + b) for a, b in zip(markings[:-1], markings[1:])]
            widths = list(np.diff(markings))
            if cw == "d1":  # lane k from the right is the k-th from the top
                present = [k for k in range(len(centres)) if extents is None or
                           min(extents[k]) <= x <= max(extents[k])]
            else:
                present = list(range(len(centres)))
            expected = sorted((centres[k], widths[k]) for k in present)
            np.testing.assert_allclose(lanes, expected, atol=2e-3)


def test_location6_merging_lane_ends_inside_the_section_where_the_layout_says():
    import sumolib

    layout = load_layout("location6")
    merge = layout["mergingLane"]
    # highD location 6: the merging lane runs from about x 414 m to 180 m in the image
    assert (merge["xStart"], merge["xEnd"]) == (414.0, 180.0)
    assert SECTION_X_MIN < merge["xEnd"] < merge["xStart"] <= SECTION_X_MAX
    net = sumolib.net.readNet(layout["netPath"])
    up = layout["upperLaneMarkings"]
    band = 0.5 * (up[0] + up[1])  # image y of the merging lane's centre
    on_band = [(lane, edge) for edge in net.getEdges() for lane in edge.getLanes()
               if abs(-lane.getShape()[0][1] - band) < 1e-3]
    xs = {edge.getID(): sorted(p[0] for p in lane.getShape()) for lane, edge in on_band}
    # only the ramp (upstream of the section) and the merging lane itself lie on the band
    assert set(xs) == {merge["edge"], "r1"}
    assert xs[merge["edge"]] == pytest.approx([merge["xEnd"], merge["xStart"]])
    assert xs["r1"][0] == pytest.approx(merge["xStart"])
    lane = net.getEdge(merge["edge"]).getLanes()[0]
    assert lane.getOutgoing() == []  # SUMO's drivers must leave it before it ends
    assert [c.getEdge().getID() for c in lane.getIncoming()] == ["r1"]  # fed by the on-ramp only
    ramp = layout["ramps"]["upper"].split()
    assert ramp[0] == "r1" and ramp[1] == merge["edge"]
    assert layout["laneExtents"]["d1"][0] == [merge["xStart"], merge["xEnd"]]
    # every edge tells a reader of the running network its place in the carriageway
    for e in layout["edges"]["upper"].split() + ["r1"]:
        params = net.getEdge(e).getParams()
        assert params["dncimm.carriageway"] == "1"
        seg = layout["segments"][e]
        assert float(params["dncimm.s0"]) == pytest.approx(abs(seg["x"][0] - (SECTION_X_MAX + layout["leadIn"])))
        assert int(params["dncimm.laneOffset"]) == seg["laneOffset"]


def test_bottleneck_drops_the_outer_lane_into_a_zipper_after_the_section():
    import sumolib

    layout = load_layout("highway3x3-bottleneck")
    net = sumolib.net.readNet(layout["netPath"])
    b = layout["bottleneck"]
    for key, drop_x in (("upper", SECTION_X_MIN - b["distance"]), ("lower", SECTION_X_MAX + b["distance"])):
        edges = [net.getEdge(e) for e in layout["edges"][key].split()]
        counts = [len(e.getLanes()) for e in edges]
        assert counts == [3, 3, 2]
        assert edges[2].getFromNode().getType() == "zipper"
        assert edges[2].getFromNode().getCoord()[0] == pytest.approx(drop_x)
        assert edges[1].getSpeed() == pytest.approx(b["speed"]) and edges[0].getSpeed() > b["speed"]
        # the section itself has all its lanes at full speed
        assert edges[1].getFromNode().getCoord()[0] not in (pytest.approx(SECTION_X_MIN), pytest.approx(SECTION_X_MAX))


@pytest.mark.parametrize("name", sorted(shipped_layouts()))
def test_every_shipped_network_is_reproducible(name, tmp_path):
    folder = build_network(shipped_layouts()[name], tmp_path / name)
    shipped = sorted(p.name for p in (NETWORKS_DIR / name).iterdir())
    assert shipped == sorted(p.name for p in folder.iterdir())
    for file in shipped:
        assert (folder / file).read_bytes() == (NETWORKS_DIR / name / file).read_bytes(), file
    assert json.loads((folder / "layout.json").read_text())["name"] == name
