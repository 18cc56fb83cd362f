"""The compiled per-step kernels against the numpy code they replaced (tests/numpy_reference.py):
instant features, kinematics, the fused online feature step, the decision rule, the
fault codes and the slots."""
from __future__ import annotations

import numpy as np
import pytest

import numpy_reference as ref
from sumo_dncimm import settings
from sumo_dncimm.features import FeatureHistory, Kinematics, instant_features, window_stats
from sumo_dncimm.features.kinematics import KIN_FRAMES, derive_kinematics_rows, kinematics_step
from sumo_dncimm.features.schema import CHANNEL_INDEX, HISTORY_FRAMES, INSTANT
from sumo_dncimm.model.decision import DecisionState, decide_rows, decide_slots, decision_step
from sumo_dncimm.predictor import Slots
from sumo_dncimm.snapshot import Snapshot, find_neighbours, lane_geometry, vehicle_faults

BOUNDS = np.array([0.0, 3.5, 7.25, 11.0])


def _snapshot(rng, n: int, float32: bool = False) -> Snapshot:
    """Dense traffic on two carriageways: cars and trucks, some lateral offsets toward the
    markings and beyond, lanes that end ahead (finite lane_end, some already passed)."""
    lane = rng.integers(0, 3, n)
    d = BOUNDS[lane] + 0.5 * np.diff(BOUNDS)[lane] + rng.normal(0, 0.6, n)
    geo = lane_geometry(d, BOUNDS)
    geo["lane_end"] = np.where(rng.random(n) < 0.3, rng.uniform(-20, 400, n), np.inf)
    length = np.where(rng.random(n) < 0.2, 16.0, 4.5) + rng.uniform(-0.3, 0.3, n)
    width = np.where(length > 10, 2.5, 1.8) + rng.uniform(-0.1, 0.1, n)
    if float32:  # as a recording's table may hold them
        length, width = length.astype(np.float32), width.astype(np.float32)
    v = rng.normal(28, 6, n)
    v[: max(n // 10, 1)] = rng.uniform(0, 1.5, max(n // 10, 1))  # below SPEED_MIN: thw divides by it
    return Snapshot(key=rng.permutation(10 * n)[:n].astype(np.int64), group=rng.integers(0, 2, n),
                    s=rng.uniform(0, 20 * n, n), d=d, v_s=v, length=length, width=width, truck=length > 10, **geo)


@pytest.mark.parametrize("seed", range(4))
def test_instant_features_equal_the_array_code(seed):
    rng = np.random.default_rng(seed)
    for n in (1, 7, 300):
        snap = _snapshot(rng, n, float32=seed % 2 == 1)
        # lateral speeds on both sides of LATERAL_SPEED_MIN, exactly at it, and zero
        v_d = rng.normal(0, 0.4, n)
        v_d[::5] = 0.05
        v_d[1::7] = 0.0
        kin = Kinematics(v_d, rng.normal(0, 1, n), rng.normal(0, 0.3, n))
        nb = find_neighbours(snap)
        want = ref.instant_features(snap, kin, nb)
        np.testing.assert_array_equal(instant_features(snap, kin, nb), want)
        a, b = n // 3, n - n // 4  # a range of rows, neighbours anywhere in the snapshot
        np.testing.assert_array_equal(instant_features(snap, kin, nb, slice(a, b)), want[a:b])
        out = instant_features(snap, kin, nb, out=np.empty((n, len(INSTANT)), np.float32))
        np.testing.assert_array_equal(out, want.astype(np.float32))


def test_kinematics_equal_the_array_code():
    rng = np.random.default_rng(5)
    lengths = [1, 2, 3, 5, 9, 200]
    d = np.concatenate([3.0 + rng.normal(0, 0.05, k).cumsum() for k in lengths])
    v_s = np.concatenate([30 + rng.normal(0, 0.3, k).cumsum() for k in lengths])
    start = np.repeat(np.r_[0, np.cumsum(lengths)[:-1]], lengths)
    got, want = derive_kinematics_rows(d, v_s, start), ref.derive_kinematics_rows(d, v_s, start)
    np.testing.assert_array_equal(got.v_d, want.v_d)  # the filter: the same operations, bit for bit
    np.testing.assert_array_equal(got.a_d, want.a_d)
    np.testing.assert_allclose(got.a_s, want.a_s, rtol=1e-12, atol=1e-12)  # a sum in another order (einsum)
    x, window, age = rng.normal(0, 1, (40, 3)), rng.normal(30, 1, (40, KIN_FRAMES)), rng.integers(0, 9, 40)
    age[:3] = 0
    (xg, kg), (xw, kw) = kinematics_step(x, d[:40], window, age), ref.kinematics_step(x, d[:40], window, age)
    np.testing.assert_array_equal(xg, xw)
    np.testing.assert_allclose(kg.a_s, kw.a_s, rtol=1e-12, atol=1e-12)


class _ReferenceHistory:
    """The online step as the array code did it, with the window statistics from explicit
    windows (ref.window_stats) instead of running sums."""

    def __init__(self):
        self.lat, self.speeds, self.age, self.s_ref, self.channels = {}, {}, {}, {}, {}

    def step(self, snap: Snapshot):
        n = len(snap)
        keys = snap.key.tolist()
        for k, s in zip(keys, snap.s):
            if k not in self.age:
                self.lat[k], self.speeds[k], self.age[k], self.s_ref[k], self.channels[k] = \
                    np.zeros(3), np.zeros(KIN_FRAMES), 0, s, []
        age = np.array([self.age[k] for k in keys])
        speeds = ref.push_speed(np.array([self.speeds[k] for k in keys]), snap.v_s)
        lat, kin = ref.kinematics_step(np.array([self.lat[k] for k in keys]), snap.d, speeds, age)
        inst = ref.instant_features(snap, kin, find_neighbours(snap)).astype(np.float32)
        values = np.zeros((n, HISTORY_FRAMES, len(CHANNEL_INDEX)))
        valid = np.zeros((n, HISTORY_FRAMES), bool)
        for i, k in enumerate(keys):  # the test's own loop: a plain per-vehicle window
            self.lat[k], self.speeds[k], self.age[k] = lat[i], speeds[i], age[i] + 1
            self.channels[k] = (self.channels[k] + [inst[i, CHANNEL_INDEX].astype(np.float64)])[-HISTORY_FRAMES:]
            m = len(self.channels[k])
            values[i, HISTORY_FRAMES - m:] = self.channels[k]
            valid[i, HISTORY_FRAMES - m:] = True
        z = np.stack([snap.s - np.array([self.s_ref[k] for k in keys]), snap.d, snap.v_s, kin.v_d], axis=1)
        return inst, window_stats(values, valid), z


def test_the_fused_online_step_equals_the_array_code():
    """Vehicles coming and going (slots reused) over 80 frames: instant features as the
    array code gives them, the window statistics as explicit windows give them (running
    sums: up to float rounding), the observation, targets and lane validity."""
    rng = np.random.default_rng(11)
    pool = _snapshot(rng, 60)
    present = rng.random(60) < 0.5
    hist, reference, slots = FeatureHistory(4), _ReferenceHistory(), Slots()
    for t in range(80):
        pool.s = pool.s + pool.v_s * settings.DT
        pool.d = pool.d + rng.normal(0, 0.02, 60)
        flip = rng.random(60) < 0.03
        present ^= flip
        gone = flip & ~present  # a vehicle that leaves and comes back is a new one
        for k in pool.key[gone].tolist():
            for table in (reference.lat, reference.speeds, reference.age, reference.s_ref, reference.channels):
                table.pop(k, None)
        snap = pool.take(np.flatnonzero(present))
        geo = lane_geometry(snap.d, BOUNDS)
        for f in ("lane", "lane_right", "lane_width", "left_width", "right_width"):
            setattr(snap, f, geo[f])
        sl, entering, _ = slots.assign(snap.key)
        got = hist.step(snap, sl, fresh=entering)
        inst, stats, z = reference.step(snap)
        a_s = 2  # a sum of five products in another order (einsum): within rounding
        np.testing.assert_array_equal(np.delete(got.base[:, :len(INSTANT)], a_s, 1), np.delete(inst, a_s, 1))
        np.testing.assert_allclose(got.base[:, a_s], inst[:, a_s], rtol=1e-6, atol=1e-12)
        np.testing.assert_allclose(got.base[:, len(INSTANT):], stats.astype(np.float32), rtol=1e-5, atol=1e-4)
        np.testing.assert_array_equal(got.z, z)
        np.testing.assert_array_equal(got.targets, snap.lateral_targets())
        np.testing.assert_array_equal(got.lanes_valid, np.stack([np.ones(len(snap), bool), snap.has_left,
                                                                 snap.has_right], axis=1))
    assert hist.capacity <= 64


def _posteriors(rng, n: int, H: int) -> np.ndarray:
    """float32 posteriors with ties, values exactly at the thresholds and a few NaN rows."""
    p = rng.dirichlet([1.0, 0.5, 0.5], size=(n, H)).astype(np.float32)
    p[rng.random((n, H)) < 0.05] = np.float32([0.55, 0.4, 0.05])[[1, 0, 2]]  # LCL exactly at P_ON
    p[rng.random((n, H)) < 0.05] = np.float32([0.6, 0.2, 0.2])  # LCL exactly at P_OFF, LCL = LCR
    p[rng.random((n, H)) < 0.03] = np.float32([0.4, 0.4, 0.2])  # LK = LCL
    p[rng.random((n, H)) < 0.02] = np.nan
    return p


@pytest.mark.parametrize("confirm,p_on,p_off,warmup", [(None, None, None, None), (2, 0.5, 0.3, 3), (1, 0.7, 0.1, 0)])
def test_the_decision_rule_equals_the_array_code(confirm, p_on, p_off, warmup):
    rng = np.random.default_rng(2)
    lengths = [1, 4, 30, 60, 9]
    H = 3
    probs = _posteriors(rng, sum(lengths), H)
    start = np.repeat(np.r_[0, np.cumsum(lengths)[:-1]], lengths)
    args = (confirm, p_on, p_off, warmup)
    np.testing.assert_array_equal(decide_rows(probs, start, *args), ref.decide_rows(probs, start, *args))
    # batches of states: decision_step, and in place in the slots' rows
    state = DecisionState(rng.integers(0, 3, 50).astype(np.int8), rng.integers(0, 3, 50).astype(np.int8),
                          rng.integers(0, 4, 50).astype(np.int32), rng.integers(0, 40, 50).astype(np.int32))
    for t in range(30):
        p = _posteriors(rng, 50, 1)[:, 0]
        first = rng.random(50) < 0.1
        got, want = decision_step(state, p, first, *args), ref.decision_step(state, p, first, *args)
        for f in ("declared", "pending", "count", "age"):
            np.testing.assert_array_equal(getattr(got, f), getattr(want, f))
        state = got
    table = DecisionState.empty(8 * H)
    slots = np.array([5, 0, 3, 7])
    mirror = DecisionState.empty(8 * H)
    for t in range(40):
        p = _posteriors(rng, 4, H)
        entering = np.full(4, t == 0)
        out = decide_slots(table, slots, entering, p, *args)
        rows = (slots[:, None] * H + np.arange(H)).ravel()
        new = ref.decision_step(mirror.take(rows), p.reshape(-1, 3), np.repeat(entering, H), *args)
        mirror.put(rows, new)
        np.testing.assert_array_equal(out, new.declared.reshape(4, H))
        np.testing.assert_array_equal(table.count, mirror.count)


def test_fault_codes_equal_the_array_code():
    rng = np.random.default_rng(4)
    n = 400
    snap = _snapshot(rng, n)
    bad = rng.integers(0, 24, n)  # 1-8: broken as listed, the rest sane
    for field, code, value in (("s", 1, np.nan), ("s", 2, 2e6), ("s", 3, -np.inf), ("d", 4, np.nan),
                               ("d", 5, -8.0), ("d", 6, 30.0), ("v_s", 7, 95.0), ("v_s", 8, np.nan)):
        getattr(snap, field)[bad == code] = value
    snap.length[rng.random(n) < 0.02] = np.inf
    snap.width[rng.random(n) < 0.02] = np.nan
    snap.v_s[rng.random(n) < 0.02] = -6.0
    source = np.where(rng.random(n) < 0.05, rng.integers(1, 3, n), 0).astype(np.int8)
    np.testing.assert_array_equal(vehicle_faults(snap), ref.vehicle_faults(snap))
    np.testing.assert_array_equal(vehicle_faults(snap, source), ref.vehicle_faults(snap, source))
    sane = snap.take(np.flatnonzero(ref.vehicle_faults(snap, source) == 0))
    assert len(sane) > 100 and not vehicle_faults(sane).any()


def test_slots_follow_the_dict_rule():
    """The same vehicles enter and are released as with the per-key dict; a present vehicle
    keeps its slot; slots are unique and as few as the most vehicles present at once."""
    rng = np.random.default_rng(8)
    new, old = Slots(), ref.Slots()
    keys = np.arange(30)
    most = 0
    mine: dict[int, int] = {}
    for t in range(300):
        if t % 7 == 3:  # the same keys again, in the same order
            pass
        else:
            keep = keys[rng.random(len(keys)) < 0.93]
            keys = rng.permutation(np.r_[keep, rng.integers(1000 + 10 * t, 1010 + 10 * t, rng.integers(0, 3))])
            keys = np.unique(keys) if t % 2 else keys[np.sort(np.unique(keys, return_index=True)[1])]
        slots, entering, released = new.assign(keys)
        o_slots, o_entering, o_released = old.assign(keys)
        np.testing.assert_array_equal(entering, o_entering)
        assert sorted(released.tolist()) == sorted(mine[k] for k in mine if k not in set(keys.tolist()))
        assert len(released) == len(o_released)
        for k, s, e in zip(keys.tolist(), slots.tolist(), entering.tolist()):
            assert e or mine[k] == s
        mine = dict(zip(keys.tolist(), slots.tolist()))
        assert len(set(slots.tolist())) == len(keys) and len(new) == len(keys)
        most = max(most, len(keys))
        assert slots.max() < most


def test_lane_geometry_equals_the_array_code():
    """Two carriageways of 3 and 2 lanes, one with a merging lane that begins and ends
    (its neighbours' widths 0 outside, lane_end), positions beyond the edges, NaN."""
    from sumo_dncimm.snapshot import LaneTable

    rng = np.random.default_rng(9)
    bounds = [BOUNDS, np.array([0.0, 3.75, 7.5])]
    for extents in (None, [(np.array([100.0, -np.inf, -np.inf]), np.array([400.0, np.inf, np.inf])), None]):
        table = LaneTable(bounds, extents)
        n = 500
        group = rng.integers(0, 2, n)
        d = rng.uniform(-3, 14, n)
        d[::50] = np.nan
        d[1::7] = np.r_[BOUNDS, 3.75][rng.integers(0, 5, len(d[1::7]))]  # on a marking: the lane left of it
        s = rng.uniform(0, 500, n)
        s[2::5] = rng.choice([100.0, 400.0], len(s[2::5]))  # where the merging lane begins and ends
        for args in ((group, d, s), (group, d)):
            got, want = table.geometry(*args), ref.lane_table_geometry(table, *args)
            assert got.keys() == want.keys()
            for k in want:
                assert got[k].dtype == want[k].dtype, k
                np.testing.assert_array_equal(got[k], want[k], err_msg=k)
    # an unknown lane (group -1): the placeholders of group 0 at d = s = 0
    got = table.geometry(np.array([-1, 1]), np.array([5.0, 5.0]), np.array([7.0, 7.0]))
    want = ref.lane_table_geometry(table, np.array([0, 1]), np.array([0.0, 5.0]), np.array([0.0, 7.0]))
    for k in want:
        np.testing.assert_array_equal(got[k], want[k], err_msg=k)


def test_the_banks_small_kernels_equal_numpy():
    from sumo_dncimm.model.bank import _outputs32, same_keys

    rng = np.random.default_rng(6)
    a = rng.integers(0, 50, 30)
    for b in (a.copy(), a[:-1], np.r_[a[:-1], a[-1] + 1], np.r_[a[0] + 1, a[1:]], np.r_[a[:5], a[5] - 1, a[6:]],
              a[::-1].copy(), a[:0]):
        assert same_keys(a, b) == np.array_equal(a, b)
    assert same_keys(a[:0], a[:0])
    N, H = 7, 3
    lm, delta, r = rng.normal(0, 3, (N * H, 3)), rng.normal(0, 1, (N * H, 3, 3)), rng.normal(0, 1, (N * H, 3))
    lm[0, 0] = np.nan
    got = _outputs32(lm, delta, r, N, H)
    for g, w in zip(got, (lm.reshape(N, H, 3), delta.reshape(N, H, 3, 3), r.reshape(N, H, 3))):
        assert g.dtype == np.float32
        np.testing.assert_array_equal(g, w.astype(np.float32))
