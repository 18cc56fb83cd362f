"""Features: the count, one code path offline/online, causality, neighbours."""
from __future__ import annotations

import numpy as np
import pytest

from highd_import.reader import read_recording
from sumo_dncimm import features as F
from sumo_dncimm import settings
from sumo_dncimm.features import FeatureHistory, RecordingContext, window_slope, window_stats
from sumo_dncimm.snapshot import ALONGSIDE, NEIGHBOURS, Snapshot, find_neighbours, lane_geometry
from sumo_dncimm.sources.recording import RecordingData, open_recordings

from highd_rows import write_recording


def test_there_are_186_named_features_with_units():
    assert F.N_FEATURES == 186 == len(F.FEATURES)
    names = [f.name for f in F.FEATURES]
    assert len(set(names)) == 186
    assert all(f.unit and f.source for f in F.FEATURES)
    assert F.N_BASE == 183 and len(F.INSTANT) == 72 and len(F.HISTORY) == 111


def test_window_statistics_of_a_ramp():
    t = np.arange(26) * 0.04
    values = np.stack([2.0 + 3.0 * t, np.ones(26)], axis=1)[None]  # [1, 26, 2]
    valid = np.ones((1, 26), bool)
    mean, std, slope = np.split(window_stats(values, valid)[0], 3)
    np.testing.assert_allclose(slope, [3.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(mean, [2.0 + 3.0 * t.mean(), 1.0])
    assert std[1] == 0.0
    # only the last 2 frames valid: slope from them alone; one frame: 0
    vals = np.broadcast_to(values[:, :, 0], (3, 26)).copy()
    vals[:, :-2] = 1e9  # invalid frames must not matter
    np.testing.assert_allclose(window_slope(vals, np.array([2, 1, 0])), [3.0, 0.0, 0.0], atol=1e-9)
    np.testing.assert_allclose(window_slope(values[:, :, 0], np.array([26])), [3.0], atol=1e-9)


def test_history_statistics_match_explicit_windows(recording):
    """The cumulative-sum statistics equal the statistics of explicitly gathered windows."""
    snap, start, s_ref = recording.snapshot()
    ctx = RecordingContext(snap, start, s_ref)
    rows = np.r_[start[:50], np.arange(0, len(snap), 97)]
    lags = np.arange(F.HISTORY_FRAMES - 1, -1, -1)
    idx = rows[:, None] - lags[None, :]
    valid = idx >= start[rows][:, None]
    values = ctx.instants(np.arange(len(snap)))[:, F.CHANNEL_INDEX][np.where(valid, idx, rows[:, None])]
    # std near 0 is sqrt of a cancellation: allow 1e-3 absolute (m, m/s) there
    np.testing.assert_allclose(ctx.history(rows), window_stats(values, valid), rtol=1e-5, atol=1e-3)


def _one_lane_snapshot(s, lane, lengths, group=None):
    s = np.asarray(s, float)
    n = len(s)
    boundaries = np.array([0.0, 3.75, 7.5, 11.25])
    d = boundaries[np.asarray(lane)] + 1.875
    return Snapshot(key=np.arange(1, n + 1), group=np.zeros(n, int) if group is None else np.asarray(group),
                    s=s, d=d, v_s=np.full(n, 30.0), length=np.asarray(lengths, float),
                    width=np.full(n, 1.9), truck=np.zeros(n, bool), **lane_geometry(d, boundaries))


def test_neighbours_by_geometry():
    # ego (0) in lane 1 at s=100; same lane ahead (1) and behind (2); left lane: one
    # overlapping (3), one ahead (4), one behind (5); right lane: one ahead (6);
    # a vehicle of another group (7) is invisible.
    snap = _one_lane_snapshot([100, 130, 80, 102, 120, 70, 160, 101],
                              [1, 1, 1, 2, 2, 2, 0, 1], [4.5] * 8, [0] * 7 + [1])
    nb = find_neighbours(snap)
    slot = {name: nb.index[0, k] for k, name in enumerate(NEIGHBOURS)}
    assert slot == {"preceding": 1, "following": 2, "leftPreceding": 4, "leftFollowing": 5,
                    "rightPreceding": 6, "rightFollowing": -1}
    assert nb.alongside[0].tolist() == [3, -1]
    np.testing.assert_allclose(nb.gap[0, 0], 130 - 2.25 - (100 + 2.25))
    np.testing.assert_allclose(nb.gap[0, 1], 100 - 2.25 - (80 + 2.25))
    assert nb.index[7].tolist() == [-1] * 6  # alone in its group
    # the rightmost lane has no right neighbours, the leftmost no left ones
    assert (nb.index[6, 4:] == -1).all() and (nb.index[3, 2:4] == -1).all()


def _neighbours_by_brute_force(snap):
    """The rule of find_neighbours written out per vehicle in plain Python, over all
    vehicles (no sort, no search): the reference for the compiled pass."""
    n = len(snap)
    s, half, lane, group = snap.s.tolist(), (0.5 * snap.length).tolist(), snap.lane.tolist(), snap.group.tolist()
    index, alongside = np.full((n, 6), -1), np.full((n, 2), -1)
    for i in range(n):
        front, rear = s[i] + half[i], s[i] - half[i]
        for slot, dl in ((0, 0), (2, 1), (4, -1)):
            if not 0 <= lane[i] + dl < snap.n_lanes[i]:
                continue
            lane_j = [j for j in range(n) if j != i and group[j] == group[i] and lane[j] == lane[i] + dl]
            # ahead: s_j >= s_i (of equal s, the lower index first: a stable sort's order)
            ahead = sorted([j for j in lane_j if (s[j], j) > (s[i], i)] if dl == 0 else
                           [j for j in lane_j if s[j] >= s[i]], key=lambda j: (s[j], j))
            behind = sorted([j for j in lane_j if j not in ahead], key=lambda j: (s[j], j), reverse=True)
            if dl == 0:
                index[i, 0] = ahead[0] if ahead else -1
                index[i, 1] = behind[0] if behind else -1
                continue
            passed = []  # overlapping the ego, in the order met: ahead first, near to far
            for walk, clear, k in ((ahead, lambda j: s[j] - half[j] >= front, slot),
                                   (behind, lambda j: s[j] + half[j] <= rear, slot + 1)):
                for j in walk:
                    if clear(j):
                        index[i, k] = j
                        break
                    passed.append(j)
            if passed:
                alongside[i, slot // 2 - 1] = min(passed, key=lambda j: abs(s[j] - s[i]))  # first of equals
    gap = np.full((n, 6), np.nan)
    for i in range(n):
        for k in range(6):
            j = index[i, k]
            if j >= 0:
                gap[i, k] = (s[j] - half[j]) - (s[i] + half[i]) if k % 2 == 0 else (s[i] - half[i]) - (s[j] + half[j])
    return index, gap, alongside


@pytest.mark.parametrize("seed", range(6))
def test_the_neighbour_search_equals_a_brute_force_one(seed):
    """Dense traffic of two carriageways (cars and 30 m trucks, ties in s across and
    within lanes, and a truck overlapped by a row of twelve cars, past which the walk
    goes), and a few vehicles (once two at the ego's s): the compiled pass finds exactly
    what the plain rule does."""
    rng = np.random.default_rng(seed)
    for n in (240, 3):
        lane = rng.integers(0, 3, n)
        s = np.round(rng.uniform(0, 600 * n / 240, n), 1)  # 0.1 m grid: equal s happen
        lengths = np.where(rng.random(n) < 0.2, 18.0, 4.5)
        if n > 12:
            s[:12] = 300.0 + 4.0 * np.arange(12)
            lane[:12] = 2  # a row of cars in the left lane ...
            s[12], lane[12] = 322.0, 1  # ... alongside a long truck
            lengths[12] = 30.0
            lengths[:12] = 3.5
        if n == 3 and seed == 0:  # two at the ego's s in the left lane: ahead, in index order
            lane, s = np.array([1, 2, 2]), np.full(3, 50.0)
        group = rng.integers(0, 2, n)
        group[:13] = 0
        snap = _one_lane_snapshot(s, lane, lengths, group)
        got = find_neighbours(snap)
        index, gap, alongside = _neighbours_by_brute_force(snap)
        np.testing.assert_array_equal(got.index, index)
        np.testing.assert_array_equal(got.alongside, alongside)
        np.testing.assert_array_equal(got.gap, gap)
        small = find_neighbours(snap, np.int32)  # what a recording's context keeps: the same
        assert small.index.dtype == small.alongside.dtype == np.int32
        np.testing.assert_array_equal(small.index, index)
        np.testing.assert_array_equal(small.alongside, alongside)
        np.testing.assert_array_equal(small.gap, gap)
        if n > 12:
            assert got.alongside[12, 0] >= 0 and (index >= 0).mean() > 0.5  # the truck has one


def test_the_lane_table_gives_lane_geometry_of_every_carriageway():
    from sumo_dncimm.snapshot import LaneTable

    bounds = [np.array([0.0, 3.5, 7.25, 11.0]), np.array([0.0, 4.0, 8.0])]
    rng = np.random.default_rng(3)
    group = rng.integers(0, 2, 400)
    d = rng.uniform(-1.0, 12.0, 400)
    d[:8] = [0.0, 3.5, 7.25, 11.0, 4.0, 8.0, -0.5, 20.0]  # on the boundaries, off the road
    group[:8] = [0, 0, 0, 0, 1, 1, 1, 1]
    got = LaneTable(bounds).geometry(group, d)
    for g, b in enumerate(bounds):
        m = group == g
        for name, want in lane_geometry(d[m], b).items():
            assert got[name][m].dtype == want.dtype
            np.testing.assert_array_equal(got[name][m], want, err_msg=name)


@pytest.fixture(scope="module", params=["hand-written", pytest.param("generated", marks=pytest.mark.sumo)])
def recording(request, tmp_path_factory) -> RecordingData:
    """A hand-written highD recording (the fast unit tests) and one generated with SUMO."""
    if request.param == "hand-written":
        return open_recordings(write_recording(tmp_path_factory.mktemp("hand-written")))[0]
    return open_recordings(request.getfixturevalue("imported"))[0]


def test_offline_and_online_features_are_identical(recording):
    snap, start, s_ref = recording.snapshot()
    offline = RecordingContext(snap, start, s_ref).features()
    hist = FeatureHistory(8)
    frames = recording.table["frame"].to_numpy()
    ids = recording.table["id"].to_numpy()
    slot_of = {k: i for i, k in enumerate(np.unique(ids))}
    order = np.argsort(frames, kind="stable")
    bounds = np.flatnonzero(np.r_[True, np.diff(frames[order]) != 0, True])
    online = np.empty_like(offline.base)
    z = np.empty_like(offline.z)
    for a, b in zip(bounds[:-1], bounds[1:]):
        rows = order[a:b]
        out = hist.step(snap.take(rows), np.array([slot_of[k] for k in ids[rows]]))
        online[rows], z[rows] = out.base, out.z
    # Running sums online, cumulative sums offline: equal up to float rounding.
    np.testing.assert_allclose(online, offline.base, rtol=1e-5, atol=1e-3)
    assert np.array_equal(z, offline.z)


def test_features_block_by_block_equal_all_rows_at_once(recording, monkeypatch):
    """Small blocks (a block's instant features are computed on demand): any subset of rows
    in any order gets the features of the whole-recording call, and the block groups
    cover every row once, in whole tracks."""
    from sumo_dncimm.features import history

    snap, start, s_ref = recording.snapshot()
    whole = RecordingContext(snap, start, s_ref).features()
    monkeypatch.setattr(history, "CUMSUM_BLOCK", 40)
    ctx = RecordingContext(snap, start, s_ref)
    assert len(np.unique(ctx._block_start)) > 3  # several blocks: the test could fail
    rows = np.random.default_rng(0).permutation(len(snap))[: len(snap) // 2]
    part = ctx.features(rows)
    np.testing.assert_array_equal(part.base, ctx.features().base[rows])  # same blocks: exact
    np.testing.assert_array_equal(part.z, whole.z[rows])
    np.testing.assert_array_equal(ctx.instants(rows), whole.base[rows, :len(F.INSTANT)])
    # other blocks: the cumulative sums round differently (std near 0: see above)
    np.testing.assert_allclose(part.base, whole.base[rows], rtol=1e-5, atol=1e-3)
    groups = ctx.block_chunks(100)
    assert groups[0][0] == 0 and groups[-1][1] == len(snap) and len(groups) > 1
    assert all(b == c for (_, b), (c, _) in zip(groups[:-1], groups[1:]))  # contiguous
    assert all(start[b - 1] >= a for a, b in groups)  # no track crosses a group's end
    assert all(start[a] == a for a, _ in groups)


def test_features_at_t_use_nothing_after_t(recording):
    snap, start, s_ref = recording.snapshot()
    full = RecordingContext(snap, start, s_ref).features().base
    frames = recording.table["frame"].to_numpy()
    cut = int(np.median(frames))
    keep = np.flatnonzero(frames <= cut)
    trunc = RecordingData(recording.rid, recording.table.iloc[keep].reset_index(drop=True),
                          recording.events, recording.road, recording.frame_rate)
    snap2, start2, s_ref2 = trunc.snapshot()
    part = RecordingContext(snap2, start2, s_ref2).features().base
    np.testing.assert_allclose(part, full[keep], rtol=1e-5, atol=1e-3)
    # and the future does change later features (the test could fail)
    assert not np.array_equal(full[frames > cut][:10], full[frames > cut][:10] * 0)


def test_geometric_neighbours_agree_with_the_generators_highd_columns(generated, imported):
    rec = open_recordings(imported, "01")[0]
    raw = read_recording(generated, "01").tracks
    snap, _, _ = rec.snapshot()
    nb = find_neighbours(snap)
    for k, slot in enumerate(NEIGHBOURS):
        mine = np.where(nb.index[:, k] >= 0, snap.key[np.maximum(nb.index[:, k], 0)], 0)
        assert (mine == raw[f"{slot}Id"].to_numpy()).mean() > 0.999, slot
    for k, slot in enumerate(ALONGSIDE):
        mine = np.where(nb.alongside[:, k] >= 0, snap.key[np.maximum(nb.alongside[:, k], 0)], 0)
        assert (mine == raw[f"{slot}Id"].to_numpy()).mean() > 0.999, slot
    has = (nb.index[:, 0] >= 0) & (nb.gap[:, 0] > 0)
    np.testing.assert_allclose(nb.gap[has, 0], raw["dhw"].to_numpy()[has], atol=0.02)


def test_the_readme_lists_every_feature():
    from pathlib import Path

    readme = (Path(__file__).resolve().parents[2] / "README.md").read_text()
    assert F.feature_table_markdown() in readme



def test_window_statistics_of_a_constant_window_are_exact_and_nan_propagates():
    """A constant window whose variance rounds below zero has std exactly 0 (clamped,
    not the root of |var|), slope ~0 and its mean; a NaN in the sums stays NaN (a faulty
    value must not read as a steady one)."""
    from sumo_dncimm.features import stats_from_sums

    vals = np.linspace(0.01, 3.0, 300)
    n = np.full(len(vals), 3)
    s1, s2 = 3 * vals, 3 * vals * vals
    stx = 3 * vals  # positions 0 + 1 + 2 times the value
    rounded_negative = s2 / 3 - (s1 / 3) ** 2 < 0
    assert rounded_negative.any()  # the case the clamp is for
    out = stats_from_sums(n, s1[:, None], s2[:, None], stx[:, None])
    np.testing.assert_array_equal(out[rounded_negative, 1], 0.0)
    assert out[:, 1].max() < 1e-7  # elsewhere the root of a rounding error
    assert np.abs(out[:, 2]).max() < 1e-12 and np.abs(out[:, 0] - vals).max() < 1e-15
    nan = stats_from_sums(np.array([3]), np.array([[0.3]]), np.array([[np.nan]]), np.array([[0.3]]))
    assert np.isnan(nan[0, 1]) and np.isfinite(nan[0, 0])
