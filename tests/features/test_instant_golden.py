"""The instant features and lane targets against values worked out by hand.

One carriageway with lanes of unequal width (right 3.5 m, middle 4.0 m, left 3.0 m, as
highD's are not all equal), an ego in the middle lane and a vehicle in each neighbour
slot. Every expected number below is computed by hand from the positions in the comment,
not by the code under test, so a bug in the code both sources share shows here.
"""
from __future__ import annotations

import numpy as np
import pytest

from sumo_dncimm import settings
from sumo_dncimm.features import INSTANT, Kinematics, instant_features
from sumo_dncimm.snapshot import Snapshot, find_neighbours, lane_geometry

BOUNDS = np.array([0.0, 3.5, 7.5, 10.5])  # d of the markings: lanes 3.5, 4.0 and 3.0 m wide
#            ego   pre   fol   lpre  lfol  rpre  rfol  lalong
S = np.array([100., 130., 75., 140., 80., 115., 50., 101.])  # centre along the road [m]
D = np.array([5.2, 5.6, 5.4, 9.0, 8.8, 1.75, 1.6, 9.2])  # centre from the right edge [m]
V = np.array([30., 28., 33., 31., 35., 25., 29., 30.5])  # speed [m/s]
L = np.array([5., 4., 4., 12., 4., 4., 4., 4.])  # length [m]
W = np.array([2.0, 1.8, 1.8, 2.5, 1.8, 1.8, 1.8, 1.8])  # width [m]
VD = np.array([0.4, 0.0, -0.1, 0.0, 0.2, 0.0, 0.0, 0.1])  # lateral speed [m/s]


@pytest.fixture(scope="module")
def features() -> dict:
    n = len(S)
    snap = Snapshot(key=np.arange(1, n + 1), group=np.zeros(n, np.int64), s=S, d=D, v_s=V, length=L, width=W,
                    truck=L > 10, **lane_geometry(D, BOUNDS))
    kin = Kinematics(VD, np.r_[0.5, np.zeros(n - 1)], np.r_[0.1, np.zeros(n - 1)])
    out = instant_features(snap, kin, find_neighbours(snap))
    return {"snap": snap, "rows": [{f.name: v for f, v in zip(INSTANT, row)} for row in out]}


def test_the_egos_own_features(features):
    f = features["rows"][0]
    expect = {"v_s": 30.0, "v_d": 0.4, "a_s": 0.5, "a_d": 0.1, "d": 5.2,
              "d_offset": 5.2 - 5.5,  # the middle lane's centre is 3.5 + 4.0 / 2
              "dist_left": 7.5 - (5.2 + 1.0),  # left marking minus the ego's left side
              "dist_right": (5.2 - 1.0) - 3.5,  # the ego's right side minus the right marking
              "lane_width": 4.0, "left_lane_width": 3.0, "right_lane_width": 3.5,
              "lane_end_gap": 150.0,  # the lane runs on: NEIGHBOUR_RANGE
              "tlc_left": 1.3 / 0.4, "tlc_right": 10.0,  # moving left: no right crossing in sight
              "lane_index": 1, "lane_ends": 0, "n_lanes": 3, "has_left_lane": 1, "has_right_lane": 1,
              "length": 5.0, "width": 2.0, "truck": 0}
    for name, value in expect.items():
        assert f[name] == pytest.approx(value, abs=1e-12), name


# slot: (gap = leader's rear - follower's front, dv = its speed - ego's, dd, dv_d, thw, ttc)
SLOTS = {
    "preceding": (128.0 - 102.5, -2.0, 0.4, -0.4, 25.5 / 30.0, 25.5 / 2.0),  # the ego closes in at 2 m/s
    "following": (97.5 - 77.0, 3.0, 0.2, -0.5, 20.5 / 33.0, 20.5 / 3.0),  # it closes in at 3 m/s
    "leftPreceding": (134.0 - 102.5, 1.0, 3.8, -0.4, 31.5 / 30.0, 20.0),  # pulling away: TTC_MAX
    "leftFollowing": (97.5 - 82.0, 5.0, 3.6, -0.2, 15.5 / 35.0, 15.5 / 5.0),
    "rightPreceding": (113.0 - 102.5, -5.0, -3.45, -0.4, 10.5 / 30.0, 10.5 / 5.0),
    "rightFollowing": (97.5 - 52.0, -1.0, -3.6, -0.4, 45.5 / 29.0, 20.0),  # falling back: TTC_MAX
}


@pytest.mark.parametrize("slot", sorted(SLOTS))
def test_every_neighbour_slot(features, slot):
    f = features["rows"][0]
    gap, dv, dd, dv_d, thw, ttc = SLOTS[slot]
    got = [f[f"{slot}.{k}"] for k in ("exists", "gap", "dv", "dd", "dv_d", "thw", "ttc")]
    assert got == pytest.approx([1.0, gap, dv, dd, dv_d, thw, ttc], abs=1e-9), slot
    assert settings.TTC_MAX == 20.0


def test_alongside_vehicles(features):
    f = features["rows"][0]
    assert [f[f"leftAlongside.{k}"] for k in ("exists", "dv", "dd", "dv_d")] == pytest.approx([1, 0.5, 4.0, -0.3])
    assert [f[f"rightAlongside.{k}"] for k in ("exists", "dv", "dd", "dv_d")] == [0, 0, 0, 0]


def test_lane_targets_on_unequal_lanes(features):
    snap = features["snap"]
    targets = snap.lateral_targets()
    # the ego (middle lane): its centre, the left lane's (7.5 + 3.0 / 2), the right lane's (3.5 / 2)
    np.testing.assert_allclose(targets[0], [5.5, 9.0, 1.75], atol=1e-12)
    # the truck in the left lane: no lane further left, so a virtual one of its own width
    np.testing.assert_allclose(targets[3], [9.0, 9.0 + 3.0, 5.5], atol=1e-12)
    # a car in the right lane: a virtual lane of its width beyond the right edge
    np.testing.assert_allclose(targets[5], [1.75, 5.5, 1.75 - 3.5], atol=1e-12)
    assert features["rows"][3]["has_left_lane"] == 0 and features["rows"][5]["has_right_lane"] == 0


def test_a_merging_lane_ends_where_its_extent_says():
    """Lane 0 (the right, 3.5 m) exists for s in [-inf, 200]: a vehicle in lane 1 at s = 150
    has a right lane (3.5 m wide), at s = 230 none; a vehicle on lane 0 at s = 170 has
    30 m of lane left (lane_ends 1), at s = 205 it is past the end (gap 0)."""
    from sumo_dncimm.snapshot import LaneTable

    table = LaneTable([BOUNDS], [(np.array([-np.inf, -np.inf, -np.inf]), np.array([200.0, np.inf, np.inf]))])
    s = np.array([150.0, 230.0, 170.0, 205.0])
    d = np.array([5.5, 5.5, 1.75, 1.75])
    geo = table.geometry(np.zeros(4, np.int64), d, s)
    assert geo["right_width"].tolist() == [3.5, 0.0, 0.0, 0.0]
    assert geo["left_width"].tolist() == [3.0, 3.0, 4.0, 4.0]
    n = len(s)
    snap = Snapshot(key=np.arange(1, n + 1), group=np.arange(n), s=s, d=d, v_s=np.full(n, 30.0),
                    length=np.full(n, 4.5), width=np.full(n, 1.8), truck=np.zeros(n, bool), **geo)
    zero = np.zeros(n)
    rows = [{f.name: v for f, v in zip(INSTANT, row)}
            for row in instant_features(snap, Kinematics(zero, zero, zero), find_neighbours(snap))]
    assert [r["lane_end_gap"] for r in rows] == [150.0, 150.0, 30.0, 0.0]
    assert [r["lane_ends"] for r in rows] == [0, 0, 1, 1]
    assert [r["has_right_lane"] for r in rows] == [1, 0, 0, 0]
    # the LCR target of the vehicle beyond the end is the virtual lane beyond the edge
    assert snap.lateral_targets()[1, 2] == pytest.approx(5.5 - 0.5 * (4.0 + 4.0))
