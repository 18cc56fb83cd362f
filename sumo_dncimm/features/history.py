"""The 186 context features g_t of the calibration network, batched.

One code path for both sources. Per vehicle and frame:

1. kinematics the sources do not report alike are *derived from positions*: lateral
   speed v_d is the least-squares slope of d over the last ``KIN_FRAMES`` frames,
   a_s and a_d the slopes of v_s and v_d (same window);
2. the *instant* features (72): target-vehicle kinematics and lane geometry (22),
   the six neighbours (7 each) and the two alongside vehicles (4 each);
3. the *history* features (111): mean, standard deviation and temporal gradient
   (least-squares slope) over the last 1 s of 37 channels;
4. the prediction-horizon indicator (3, one-hot), added by the model per horizon.

Windows reach back only to frames at or before t (never after) and never before the
vehicle's first frame. The 1 s statistics come from the window's sufficient sums
(count, sum, sum of squares, time-weighted sum) through one function,
:func:`stats_from_sums`: offline the sums are differences of per-track cumulative sums
over a recording's rows (:class:`RecordingContext`), online they are running sums that
add the newest frame and drop the oldest (:class:`FeatureHistory`), O(channels) per
vehicle and step. Both give the same numbers up to float rounding (~1e-9).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .. import settings
from ..snapshot import ALONGSIDE, NEIGHBOURS, Neighbours, Snapshot, find_neighbours

FEATURE_SCHEMA_VERSION = 1
KIN_FRAMES = 5  # [frames] window of the derived speeds/accelerations (0.16 s)
HISTORY_FRAMES = int(round(settings.HISTORY_S * settings.FRAME_RATE)) + 1  # t-25 .. t
TLC_MAX = 10.0  # [s] time to line crossing reported when not moving toward the line
THW_MAX = 10.0  # [s] time headway reported for no neighbour
GAP_MIN = -10.0  # [m] overlapping bounding boxes (real data) give small negative gaps
LATERAL_SPEED_MIN = 0.05  # [m/s] below this a vehicle is not moving toward a marking
SPEED_MIN = 1.0  # [m/s] speeds below this do not divide gaps (standstill)


@dataclass(frozen=True)
class Feature:
    name: str
    unit: str
    source: str


def _schema() -> tuple[list[Feature], list[Feature], list[Feature]]:
    target = [
        Feature("v_s", "m/s", "speed along the carriageway"),
        Feature("v_d", "m/s", "lateral speed, + to the left (slope of d over 0.16 s)"),
        Feature("a_s", "m/s^2", "longitudinal acceleration (slope of v_s over 0.16 s)"),
        Feature("a_d", "m/s^2", "lateral acceleration (slope of v_d over 0.16 s)"),
        Feature("d", "m", "lateral position from the carriageway's right edge"),
        Feature("d_offset", "m", "lateral offset from the own lane centre, + left"),
        Feature("dist_left", "m", "vehicle's left side to the lane's left marking"),
        Feature("dist_right", "m", "vehicle's right side to the lane's right marking"),
        Feature("lane_width", "m", "width of the own lane"),
        Feature("left_lane_width", "m", "width of the left neighbour lane (0: none)"),
        Feature("right_lane_width", "m", "width of the right neighbour lane (0: none)"),
        Feature("heading", "rad", "atan2(v_d, v_s), + to the left"),
        Feature("tlc_left", "s", f"time to cross the left marking at v_d (<= {TLC_MAX:g})"),
        Feature("tlc_right", "s", f"time to cross the right marking at v_d (<= {TLC_MAX:g})"),
        Feature("lane_index", "-", "own lane counted from the right (0)"),
        Feature("lane_from_left", "-", "own lane counted from the left (0)"),
        Feature("n_lanes", "-", "lanes of the carriageway"),
        Feature("has_left_lane", "0/1", "a lane exists to the left"),
        Feature("has_right_lane", "0/1", "a lane exists to the right"),
        Feature("length", "m", "vehicle length"),
        Feature("width", "m", "vehicle width"),
        Feature("truck", "0/1", "vehicle class is truck"),
    ]
    nb = []
    for slot in NEIGHBOURS:
        lead = slot.endswith("receding")
        nb += [
            Feature(f"{slot}.exists", "0/1", f"a {slot} vehicle exists"),
            Feature(f"{slot}.gap", "m", f"net bumper gap (<= {settings.NEIGHBOUR_RANGE:g}, "
                    f"{settings.NEIGHBOUR_RANGE:g} if none)"),
            Feature(f"{slot}.dv", "m/s", "its speed minus the ego's (0 if none)"),
            Feature(f"{slot}.dd", "m", "its d minus the ego's (0 if none)"),
            Feature(f"{slot}.dv_d", "m/s", "its lateral speed minus the ego's (0 if none)"),
            Feature(f"{slot}.thw", "s", ("gap / ego speed" if lead else "gap / its speed") +
                    f" (<= {THW_MAX:g})"),
            Feature(f"{slot}.ttc", "s", f"gap / closing speed (<= {settings.TTC_MAX:g}, "
                    f"{settings.TTC_MAX:g} if not closing)"),
        ]
    for slot in ALONGSIDE:
        nb += [
            Feature(f"{slot}.exists", "0/1", f"a vehicle overlaps the ego in the {slot[:-9]} lane"),
            Feature(f"{slot}.dv", "m/s", "its speed minus the ego's (0 if none)"),
            Feature(f"{slot}.dd", "m", "its d minus the ego's (0 if none)"),
            Feature(f"{slot}.dv_d", "m/s", "its lateral speed minus the ego's (0 if none)"),
        ]
    by_name = {f.name: f for f in target + nb}
    channels = [by_name[n] for n in ("v_s", "v_d", "a_s", "a_d", "d", "d_offset", "dist_left",
                                     "dist_right", "heading")]
    for slot in NEIGHBOURS:
        channels += [by_name[f"{slot}.{k}"] for k in ("exists", "gap", "dv", "ttc")]
    for slot in ALONGSIDE:
        channels += [by_name[f"{slot}.{k}"] for k in ("exists", "dv")]
    return target, nb, channels


_TARGET, _NEIGHBOUR, _CHANNELS = _schema()
INSTANT = _TARGET + _NEIGHBOUR


def _stat_unit(stat: str, unit: str) -> str:
    if stat != "slope":
        return unit
    return "1/s" if unit in ("-", "0/1") else f"{unit}/s"


HISTORY = [Feature(f"hist.{stat}.{c.name}", _stat_unit(stat, c.unit),
                   f"{stat} over the last {settings.HISTORY_S:g} s of {c.name}")
           for stat in ("mean", "std", "slope") for c in _CHANNELS]
HORIZON = [Feature(f"horizon_{h}s", "0/1", f"prediction horizon is {h} s")
           for h in settings.HORIZONS_S]
FEATURES: list[Feature] = INSTANT + HISTORY + HORIZON
N_FEATURES = len(FEATURES)
N_BASE = N_FEATURES - len(HORIZON)  # everything but the horizon indicator
CHANNEL_INDEX = [INSTANT.index(c) for c in _CHANNELS]
assert N_FEATURES == 186, N_FEATURES



def feature_table_markdown() -> str:
    """The README's table of all features."""
    lines = ["| # | name | unit | source |", "|---|---|---|---|"]
    lines += [f"| {i} | `{f.name}` | {f.unit} | {f.source} |" for i, f in enumerate(FEATURES)]
    return "\n".join(lines)


# --- window functions: the one code path of every statistic -------------------------
_SLOPE_WEIGHTS: dict[int, np.ndarray] = {}


def _slope_weights(T: int, dt: float) -> np.ndarray:
    """[T+1, T] least-squares slope weights for windows whose last n frames are valid."""
    key = (T, dt)
    w = _SLOPE_WEIGHTS.get(key)
    if w is None:
        w = np.zeros((T + 1, T))
        for n in range(2, T + 1):
            t = np.arange(n) * dt
            tc = t - t.mean()
            w[n, T - n:] = tc / (tc * tc).sum()
        _SLOPE_WEIGHTS[key] = w
    return w


def window_slope(values: np.ndarray, n_valid: np.ndarray, dt: float = settings.DT) -> np.ndarray:
    """Least-squares slope over time of each row's window.

    values [N, T] or [N, T, C] (oldest first, last = now) of which the last ``n_valid``
    [N] frames are valid (the others may hold anything finite); the slope is
    sum_k w_k x_k with weights that depend on n only (0 for n < 2).
    """
    w = _slope_weights(values.shape[1], dt)[n_valid]
    if values.ndim == 3:  # [N, T, C]: several channels at once
        return np.einsum("nt,ntc->nc", w, values)
    return np.einsum("nt,nt->n", w, values)


def stats_from_sums(n: np.ndarray, s1: np.ndarray, s2: np.ndarray, stx: np.ndarray,
                    dt: float = settings.DT) -> np.ndarray:
    """Mean, standard deviation and least-squares slope of windows from their sums.

    n [N] frames in each window (positions t = 0..n-1, oldest first), s1 = sum x,
    s2 = sum x^2, stx = sum t x, each [N, C]. Returns [N, 3C]: all means, all standard
    deviations, all slopes (per second). A window of one frame has slope 0.
    """
    n = n.astype(np.float64)[:, None]
    C = s1.shape[1]
    out = np.empty((len(n), 3 * C))
    mean = np.divide(s1, n, out=out[:, :C])
    var = s2 / n - mean * mean
    np.sqrt(np.maximum(var, 0.0, out=var), out=out[:, C:2 * C])
    # per-window constants [N, 1]: sum t and sum (t - mean t)^2 of t = 0..n-1
    st = n * (n - 1) / 2
    den = (n - 1) * n * (2 * n - 1) / 6 - st * st / n
    inv = np.where(den > 0, 1.0 / np.where(den > 0, den, 1.0), 0.0) / dt
    np.multiply(stx - st * mean, inv, out=out[:, 2 * C:])
    return out


def window_stats(values: np.ndarray, valid: np.ndarray, dt: float = settings.DT) -> np.ndarray:
    """Reference: the statistics of explicit windows (values [N,T,C] oldest first, the
    valid frames being the last ones of each row). Used by tests, not per step."""
    n = valid.sum(axis=1)
    t = np.arange(values.shape[1])[None, :] - (values.shape[1] - n)[:, None]  # 0 at the oldest valid
    x = np.where(valid[:, :, None], values.astype(np.float64), 0.0)
    return stats_from_sums(n, x.sum(1), (x * x).sum(1), (np.where(valid, t, 0)[:, :, None] * x).sum(1), dt)


# --- instant features --------------------------------------------------------------
@dataclass
class Kinematics:
    """Derived per-vehicle kinematics [N] each: lateral speed, accelerations."""

    v_d: np.ndarray
    a_s: np.ndarray
    a_d: np.ndarray


def instant_features(snap: Snapshot, kin: Kinematics, nb: Neighbours, rows=None) -> np.ndarray:
    """The 72 instant features [N, 72] (float64) of the snapshot's vehicles ``rows``
    (default all; neighbours may be any vehicle of the snapshot)."""
    if rows is not None:
        return _instant_rows(snap, kin, nb, rows)
    n = len(snap)
    out = np.empty((n, len(INSTANT)), np.float64)
    v_s, v_d = snap.v_s, kin.v_d
    half_w = 0.5 * snap.width.astype(np.float64)
    dist_left = snap.lane_right + snap.lane_width - (snap.d + half_w)
    dist_right = (snap.d - half_w) - snap.lane_right
    toward_left = v_d > LATERAL_SPEED_MIN
    toward_right = v_d < -LATERAL_SPEED_MIN
    tlc_left = np.where(toward_left, np.maximum(dist_left, 0.0) / np.where(toward_left, v_d, 1.0), TLC_MAX)
    tlc_right = np.where(toward_right, np.maximum(dist_right, 0.0) / np.where(toward_right, -v_d, 1.0), TLC_MAX)
    cols = [v_s, v_d, kin.a_s, kin.a_d, snap.d, snap.d - snap.lane_centre, dist_left, dist_right,
            snap.lane_width, snap.left_width, snap.right_width,
            np.arctan2(v_d, np.maximum(v_s, SPEED_MIN)),
            np.minimum(tlc_left, TLC_MAX), np.minimum(tlc_right, TLC_MAX),
            snap.lane, snap.n_lanes - 1 - snap.lane, snap.n_lanes,
            snap.has_left, snap.has_right, snap.length, snap.width, snap.truck]
    for k, c in enumerate(cols):
        out[:, k] = c
    col = len(cols)
    # The six neighbour slots at once: [N, 6] arrays.
    j = nb.index
    has = j >= 0
    jj = np.where(has, j, 0)
    rng = settings.NEIGHBOUR_RANGE
    gap = np.where(has, np.minimum(np.maximum(nb.gap, GAP_MIN), rng), rng)
    v_nb = v_s[jj]
    lead = _LEAD_SLOT  # preceding slots: the ego closes in; following slots: they close in
    dv = v_nb - v_s[:, None]
    closing = np.where(lead, -dv, dv)
    denom_speed = np.maximum(np.where(lead, v_s[:, None], v_nb), SPEED_MIN)
    is_closing = has & (closing > 1e-2)
    gap_pos = np.maximum(gap, 0.0)
    ttc = np.where(is_closing, gap_pos / np.where(is_closing, closing, 1.0), settings.TTC_MAX)
    block = np.stack([has, gap, np.where(has, dv, 0.0), np.where(has, snap.d[jj] - snap.d[:, None], 0.0),
                      np.where(has, v_d[jj] - v_d[:, None], 0.0),
                      np.where(has, np.minimum(gap_pos / denom_speed, THW_MAX), THW_MAX),
                      np.minimum(ttc, settings.TTC_MAX)], axis=2)  # [N, 6, 7]
    out[:, col:col + 42] = block.reshape(n, 42)
    col += 42
    j = nb.alongside
    has = j >= 0
    jj = np.where(has, j, 0)
    block = np.stack([has, np.where(has, v_s[jj] - v_s[:, None], 0.0),
                      np.where(has, snap.d[jj] - snap.d[:, None], 0.0),
                      np.where(has, v_d[jj] - v_d[:, None], 0.0)], axis=2)  # [N, 2, 4]
    out[:, col:col + 8] = block.reshape(n, 8)
    return out


_LEAD_SLOT = np.array([slot.endswith("receding") for slot in NEIGHBOURS])


def _instant_rows(snap: Snapshot, kin: Kinematics, nb: Neighbours, rows: slice) -> np.ndarray:
    """Instant features of a contiguous range of rows: neighbours stay indices into the
    whole snapshot, so the egos' arrays are sliced and the neighbours' read whole."""
    ego = snap.take(rows)
    # Neighbour indices relative to the slice: point them at appended copies of the rows
    # they refer to, so the whole-array function applies unchanged.
    idx = np.concatenate([nb.index[rows].ravel(), nb.alongside[rows].ravel()])
    ref = np.unique(idx[idx >= 0])
    n = len(ego)
    merged = Snapshot(**{f: np.concatenate([getattr(ego, f), getattr(snap, f)[ref]])
                         for f in ego.__dataclass_fields__})
    remap = lambda a: np.where(a >= 0, n + np.searchsorted(ref, a), -1)  # noqa: E731
    sub_nb = Neighbours(np.r_[remap(nb.index[rows]), np.full((len(ref), 6), -1)],
                        np.r_[nb.gap[rows], np.full((len(ref), 6), np.nan)],
                        np.r_[remap(nb.alongside[rows]), np.full((len(ref), 2), -1)])
    sub_kin = Kinematics(*(np.r_[getattr(kin, k)[rows], getattr(kin, k)[ref]] for k in ("v_d", "a_s", "a_d")))
    return instant_features(merged, sub_kin, sub_nb)[:n]


def horizon_onehot(horizon_index: np.ndarray) -> np.ndarray:
    """[N, 3] one-hot of the horizon index (0 -> 1 s, 1 -> 2 s, 2 -> 3 s)."""
    return np.eye(len(settings.HORIZONS_S), dtype=np.float32)[np.asarray(horizon_index)]


# --- offline: every row of a recording at once --------------------------------------
@dataclass
class RowFeatures:
    """Per-row outputs for rows of a recording (or of one simulation step).

    ``base`` [N, 183] float32 (all features but the horizon indicator), ``z`` [N, 4]
    float64 the IMM observation [s, d, v_s, v_d], ``targets`` [N, 3] the lateral targets
    of LK, LCL, LCR, ``lanes_valid`` [N, 3] bool whether each mode's lane exists.
    """

    base: np.ndarray
    z: np.ndarray
    targets: np.ndarray
    lanes_valid: np.ndarray


def _lag_windows(track_start: np.ndarray, rows: np.ndarray, length: int) -> tuple[np.ndarray, np.ndarray]:
    """Row indices [len(rows), length] of each row's window (oldest first) and validity."""
    lags = np.arange(length - 1, -1, -1)
    idx = rows[:, None] - lags[None, :]
    valid = idx >= track_start[rows][:, None]
    return np.where(valid, idx, rows[:, None]), valid


def derive_kinematics_rows(d: np.ndarray, v_s: np.ndarray, track_start: np.ndarray) -> Kinematics:
    """Derived kinematics for all rows of a recording (sorted by track, then frame)."""
    rows = np.arange(len(track_start))
    idx, valid = _lag_windows(track_start, rows, KIN_FRAMES)
    n = valid.sum(axis=1)
    v_d, a_s = window_slope(np.stack([d[idx], v_s[idx]], axis=2), n).T  # as online: one call
    a_d = window_slope(v_d[idx], n)
    return Kinematics(v_d, a_s, a_d)


class RecordingContext:
    """Everything per row of a recording that features of any row may need.

    Built once per recording from a recording-wide snapshot (rows sorted by track then
    frame, ``group`` = frame x carriageway): derived kinematics, neighbours and the
    instant features (float32). ``features(rows)`` gives the :class:`RowFeatures` of any
    subset of rows; the 1 s statistics are computed for it from cumulative sums over the
    blocks of whole tracks that hold those rows, so memory stays bounded by the block
    size (a 1M-row recording evaluates within 2 GB).
    """

    def __init__(self, snap: Snapshot, track_start: np.ndarray, s_ref: np.ndarray):
        self.snap, self.track_start, self.s_ref = snap, track_start, s_ref
        self.kin = derive_kinematics_rows(snap.d, snap.v_s, track_start)
        nb = find_neighbours(snap)
        # In slices of rows: the temporaries of all rows at once would double the memory.
        self.instants = np.empty((len(snap), len(INSTANT)), np.float32)
        for a in range(0, len(snap), INSTANT_CHUNK):
            rows = slice(a, min(a + INSTANT_CHUNK, len(snap)))
            self.instants[rows] = instant_features(snap, self.kin, nb, rows)
        self._block_start = _blocks(track_start)
        self._starts = np.unique(self._block_start)

    def __len__(self) -> int:
        return len(self.snap)

    def history(self, rows: np.ndarray) -> np.ndarray:
        """[len(rows), 111] statistics of each row's last HISTORY_FRAMES frames."""
        rows = np.asarray(rows, np.int64)
        out = np.empty((len(rows), len(HISTORY)))
        blocks = self._block_start[rows]
        for b in np.unique(blocks):
            pick = np.flatnonzero(blocks == b)
            out[pick] = self._block_history(int(b), rows[pick])
        return out

    def _block_history(self, a: int, rows: np.ndarray) -> np.ndarray:
        """Statistics of ``rows``, all in the block starting at row ``a``.

        Window sums are differences of cumulative sums over the block. Values are taken
        relative to the track's first frame (a constant channel sums to exactly 0, as
        online) and blocks are short, so the sums stay small and so does their rounding.
        """
        k = int(np.searchsorted(self._starts, a))
        e = int(self._starts[k + 1]) if k + 1 < len(self._starts) else len(self._block_start)
        start = self.track_start[a:e] - a  # block-local first row of each row's track
        x = self.instants[a:e][:, CHANNEL_INDEX].astype(np.float64)
        x_ref = x[start]
        x -= x_ref
        local = (np.arange(e - a) - start).astype(np.float64)[:, None]
        zero = np.zeros((1, x.shape[1]))
        c1 = np.concatenate([zero, np.cumsum(x, axis=0)])
        c2 = np.concatenate([zero, np.cumsum(x * x, axis=0)])
        cj = np.concatenate([zero, np.cumsum(local * x, axis=0)])
        r = rows - a
        n = np.minimum(r - start[r] + 1, HISTORY_FRAMES)
        lo = r + 1 - n  # first row of the window
        s1 = c1[r + 1] - c1[lo]
        s2 = c2[r + 1] - c2[lo]
        j0 = (lo - start[r]).astype(np.float64)[:, None]  # local index of the oldest
        stx = (cj[r + 1] - cj[lo]) - j0 * s1
        stats = stats_from_sums(n, s1, s2, stx)
        stats[:, :x.shape[1]] += x_ref[r]  # the mean back in absolute terms
        return stats

    def features(self, rows: np.ndarray | None = None) -> RowFeatures:
        rows = np.arange(len(self.snap)) if rows is None else np.asarray(rows, np.int64)
        base = np.empty((len(rows), N_BASE), np.float32)
        base[:, :len(INSTANT)] = self.instants[rows]
        base[:, len(INSTANT):] = self.history(rows)
        sub = self.snap.take(rows)
        z = np.stack([sub.s - self.s_ref[rows], sub.d, sub.v_s, self.kin.v_d[rows]], axis=1)
        lanes_valid = np.stack([np.ones(len(rows), bool), sub.has_left, sub.has_right], axis=1)
        return RowFeatures(base, z, sub.lateral_targets(), lanes_valid)


CUMSUM_BLOCK = 1 << 14  # [rows] a block of whole tracks starts at the first track after this
INSTANT_CHUNK = 1 << 16  # [rows] instant features are computed this many rows at a time


def _blocks(track_start: np.ndarray) -> np.ndarray:
    """[N] first row of each row's block; blocks hold whole tracks."""
    n = len(track_start)
    starts = np.unique(track_start)
    chosen, nxt = [], 0
    for st in starts:  # a loop over tracks, once per recording
        if st >= nxt:
            chosen.append(st)
            nxt = st + CUMSUM_BLOCK
    chosen = np.array(chosen, np.int64)
    return chosen[np.searchsorted(chosen, np.arange(n), side="right") - 1]



# --- online: one step at a time ----------------------------------------------------
class FeatureHistory:
    """Per-vehicle state of the last 1 s, for the step-by-step path.

    Vehicles live in slots that the caller assigns; :meth:`reset` frees a slot for a new
    vehicle. Per slot it keeps a ring of the last HISTORY_FRAMES channel values and their
    running sums, and the last KIN_FRAMES positions and speeds. ``step`` returns the same
    :class:`RowFeatures` as :class:`RecordingContext` for the same rows.
    """

    def __init__(self, capacity: int = 256):
        self.capacity = 0
        C = len(CHANNEL_INDEX)
        self.ring = np.zeros((0, HISTORY_FRAMES, C))
        self.head = np.zeros(0, np.int64)  # ring position the next frame is written to
        self.n = np.zeros(0, np.int64)  # frames in the window (<= HISTORY_FRAMES)
        self.s1 = np.zeros((0, C))
        self.s2 = np.zeros((0, C))
        self.stx = np.zeros((0, C))
        self.x_ref = np.zeros((0, C))  # channel values at the vehicle's first frame
        self.kin = np.zeros((0, KIN_FRAMES, 3))  # d, v_s, v_d of the last frames, oldest first
        self.age = np.zeros(0, np.int64)  # frames seen, including the current one
        self.s_ref = np.zeros(0)
        self._grow(capacity)

    _ARRAYS = ("ring", "head", "n", "s1", "s2", "stx", "x_ref", "kin", "age", "s_ref")

    def _grow(self, capacity: int) -> None:
        if capacity <= self.capacity:
            return
        capacity = max(capacity, 2 * self.capacity)
        for name in self._ARRAYS:
            old = getattr(self, name)
            new = np.zeros((capacity,) + old.shape[1:], old.dtype)
            new[:self.capacity] = old
            setattr(self, name, new)
        self.capacity = capacity

    def reset(self, slots: np.ndarray) -> None:
        """Forget the slots' history: a new vehicle takes them over."""
        slots = np.asarray(slots, np.int64)
        slots = slots[slots < self.capacity]
        for name in ("head", "n", "age"):
            getattr(self, name)[slots] = 0
        for name in ("s1", "s2", "stx"):
            getattr(self, name)[slots] = 0.0

    def step(self, snap: Snapshot, slots: np.ndarray, neighbours: Neighbours | None = None) -> RowFeatures:
        slots = np.asarray(slots, np.int64)
        self._grow(int(slots.max()) + 1 if len(slots) else 0)
        entering = self.age[slots] == 0
        self.s_ref[slots[entering]] = snap.s[entering]
        self.age[slots] += 1
        age = self.age[slots][:, None]
        # Derived kinematics from the last KIN_FRAMES frames (oldest first, now last).
        kin = np.empty((len(slots),) + self.kin.shape[1:])
        kin[:, :-1] = self.kin[slots, 1:]  # one frame older
        kn = np.minimum(age[:, 0], KIN_FRAMES)
        kin[:, -1, 0] = snap.d
        kin[:, -1, 1] = snap.v_s
        v_d, a_s = window_slope(kin[:, :, :2], kn).T
        kin[:, -1, 2] = v_d
        a_d = window_slope(kin[:, :, 2], kn)
        self.kin[slots] = kin
        nb = neighbours if neighbours is not None else find_neighbours(snap)
        inst = instant_features(snap, Kinematics(v_d, a_s, a_d), nb).astype(np.float32)
        # Running sums of the history window: drop the oldest frame when full, add the newest.
        x = inst[:, CHANNEL_INDEX].astype(np.float64)
        self.x_ref[slots[entering]] = x[entering]
        x -= self.x_ref[slots]  # relative to the first frame, as offline
        n, head = self.n[slots], self.head[slots]
        s1, s2, stx = self.s1[slots], self.s2[slots], self.stx[slots]
        full = n == HISTORY_FRAMES
        if full.any():
            old = self.ring[slots[full], head[full]]
            s1[full] -= old
            s2[full] -= old * old
            stx[full] -= s1[full]  # the remaining frames move one position back
        n_new = np.minimum(n + 1, HISTORY_FRAMES)
        stx += (n_new - 1)[:, None] * x
        s1 += x
        s2 += x * x
        self.ring[slots, head] = x
        self.head[slots] = (head + 1) % HISTORY_FRAMES
        self.n[slots], self.s1[slots], self.s2[slots], self.stx[slots] = n_new, s1, s2, stx
        base = np.empty((len(snap), N_BASE), np.float32)
        base[:, :len(INSTANT)] = inst
        stats = stats_from_sums(n_new, s1, s2, stx)
        stats[:, :x.shape[1]] += self.x_ref[slots]  # the mean back in absolute terms
        base[:, len(INSTANT):] = stats
        z = np.stack([snap.s - self.s_ref[slots], snap.d, snap.v_s, v_d], axis=1)
        lanes_valid = np.stack([np.ones(len(snap), bool), snap.has_left, snap.has_right], axis=1)
        return RowFeatures(base, z, snap.lateral_targets(), lanes_valid)
