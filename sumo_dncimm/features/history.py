"""The 1 s history of every vehicle, and the features of a row: instant + history statistics.

The *history* features (111) are the mean, standard deviation and temporal gradient
(least-squares slope) over the last 1 s of 37 channels of the instant features. Windows
reach back only to frames at or before t (never after) and never before the vehicle's
first frame. The statistics come from the window's sufficient sums through one function,
:func:`~.windows.stats_from_sums`: offline the sums are differences of per-track
cumulative sums over a recording's rows (:class:`RecordingContext`), online they are
running sums that add the newest frame and drop the oldest (:class:`FeatureHistory`),
O(channels) per vehicle and step. Both give the same numbers up to float rounding (~1e-9).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from numba import njit

from .. import settings
from ..snapshot import Neighbours, Snapshot, find_neighbours
from .instant import CONSTANTS as INSTANT_CONSTANTS
from .instant import instant_features, instant_inputs, instant_row, neighbour_arrays, snapshot_arrays
from .kinematics import KIN_FRAMES, derive_kinematics_rows, lateral_gains, lateral_row, speed_slope
from .schema import CHANNEL_INDEX, HISTORY, HISTORY_FRAMES, INSTANT, N_BASE
from .windows import slope_weights, stats_from_sums, window_row_stats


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


class RecordingContext:
    """Everything per row of a recording that features of any row may need.

    Built once per recording from a recording-wide snapshot (rows sorted by track then
    frame, ``group`` = frame x carriageway): derived kinematics and neighbours of every
    row. ``features(rows)`` gives the :class:`RowFeatures` of any subset of rows. Rows
    are handled in blocks of whole tracks (about CUMSUM_BLOCK rows): a block's instant
    features (float32) are computed when a row of it is asked for, and its 1 s
    statistics from cumulative sums over the block. Nothing of the size of the
    recording times the 72 instant features is kept, so memory grows with the rows by
    the snapshot, kinematics and neighbours only (a 2M-row recording evaluates within
    2 GB); ask for rows block by block (:meth:`block_chunks`) to compute each block once.
    """

    def __init__(self, snap: Snapshot, track_start: np.ndarray, s_ref: np.ndarray):
        self.snap, self.track_start, self.s_ref = snap, track_start, s_ref
        self.kin = derive_kinematics_rows(snap.d, snap.v_s, track_start)
        # int32 indices: the same neighbours, 150 MB less at 4.7M rows (a recording's rows fit)
        self.nb = find_neighbours(snap, np.int32 if len(snap) < 2**31 else np.int64)
        self._inputs = instant_inputs(snap, self.kin, self.nb)  # converted once, read per block
        self._block_start = _blocks(track_start)
        self._starts = np.unique(self._block_start)
        self._cached: tuple[int, np.ndarray] | None = None  # the last block's instants

    def __len__(self) -> int:
        return len(self.snap)

    def _block_end(self, a: int) -> int:
        k = int(np.searchsorted(self._starts, a))
        return int(self._starts[k + 1]) if k + 1 < len(self._starts) else len(self._block_start)

    def _block_instants(self, a: int) -> np.ndarray:
        """[rows of the block, 72] float32 instant features of the block starting at row ``a``."""
        if self._cached is None or self._cached[0] != a:
            e = self._block_end(a)
            out = np.empty((e - a, len(INSTANT)), np.float32)  # one compiled pass, into float32
            self._cached = (a, instant_features(self.snap, self.kin, self.nb, slice(a, e), out, self._inputs))
        return self._cached[1]

    def _by_block(self, rows: np.ndarray):
        """(block start, positions in ``rows``) for each block the rows touch, in row order."""
        blocks = self._block_start[rows]
        order = np.argsort(blocks, kind="stable")
        cuts = np.flatnonzero(np.r_[True, np.diff(blocks[order]) != 0, True])
        for i, j in zip(cuts[:-1], cuts[1:]):
            yield int(blocks[order[i]]), order[i:j]

    def instants(self, rows: np.ndarray) -> np.ndarray:
        """[len(rows), 72] float32 instant features of ``rows``."""
        rows = np.asarray(rows, np.int64)
        out = np.empty((len(rows), len(INSTANT)), np.float32)
        for a, pick in self._by_block(rows):
            out[pick] = self._block_instants(a)[rows[pick] - a]
        return out

    def history(self, rows: np.ndarray) -> np.ndarray:
        """[len(rows), 111] statistics of each row's last HISTORY_FRAMES frames."""
        rows = np.asarray(rows, np.int64)
        out = np.empty((len(rows), len(HISTORY)))
        for a, pick in self._by_block(rows):
            out[pick] = self._block_history(a, rows[pick])
        return out

    def block_chunks(self, max_rows: int) -> list[tuple[int, int]]:
        """Consecutive whole blocks in groups of at most ``max_rows`` rows (or one block):
        (first row, end row) of each group, in row order. Groups hold whole tracks; asking
        for one group's rows at a time computes every block's instant features once."""
        ends = np.r_[self._starts[1:], len(self._block_start)]
        groups, a = [], 0
        while a < len(self._starts):
            b = a + 1
            while b < len(self._starts) and ends[b] - self._starts[a] <= max_rows:
                b += 1
            groups.append((int(self._starts[a]), int(ends[b - 1])))
            a = b
        return groups

    def _block_history(self, a: int, rows: np.ndarray) -> np.ndarray:
        """Statistics of ``rows``, all in the block starting at row ``a``.

        Window sums are differences of cumulative sums over the block. Values are taken
        relative to the track's first frame (a constant channel sums to exactly 0, as
        online) and blocks are short, so the sums stay small and so does their rounding.
        """
        e = self._block_end(a)
        start = self.track_start[a:e] - a  # block-local first row of each row's track
        x = self._block_instants(a)[:, CHANNEL_INDEX].astype(np.float64)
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
        for a, pick in self._by_block(rows):
            base[pick, :len(INSTANT)] = self._block_instants(a)[rows[pick] - a]
            base[pick, len(INSTANT):] = self._block_history(a, rows[pick])
        sub = self.snap.take(rows)
        z = np.stack([sub.s - self.s_ref[rows], sub.d, sub.v_s, self.kin.v_d[rows]], axis=1)
        lanes_valid = np.stack([np.ones(len(rows), bool), sub.has_left, sub.has_right], axis=1)
        return RowFeatures(base, z, sub.lateral_targets(), lanes_valid)


CUMSUM_BLOCK = 1 << 14  # [rows] a block of whole tracks starts at the first track after this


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
    running sums, its lateral filter's estimate and its last KIN_FRAMES speeds (:mod:`.kinematics`).
    ``step`` returns the same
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
        self.lat = np.zeros((0, 3))  # the lateral filter's estimate [d, v_d, a_d]
        self.speeds = np.zeros((0, KIN_FRAMES))  # v_s of the last frames, oldest first
        self.age = np.zeros(0, np.int64)  # frames seen, including the current one
        self.s_ref = np.zeros(0)
        self._grow(capacity)

    _ARRAYS = ("ring", "head", "n", "s1", "s2", "stx", "x_ref", "lat", "speeds", "age", "s_ref")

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
        for name in ("s1", "s2", "stx", "lat", "speeds", "ring"):  # no value of the last vehicle
            getattr(self, name)[slots] = 0.0  # survives, not even a NaN under a zero weight

    def step(self, snap: Snapshot, slots: np.ndarray, neighbours: Neighbours | None = None,
             fresh: np.ndarray | None = None) -> RowFeatures:
        """The features of the snapshot's vehicles in their ``slots`` [N] after moving each
        one's history on by this frame, in one compiled call (:func:`_feature_step`).
        ``fresh`` [N] bool: slots a new vehicle takes over now (their history is forgotten
        first, as :meth:`reset` does); a slot of age 0 starts afresh either way."""
        slots = np.ascontiguousarray(slots, np.int64)
        n = len(slots)
        self._grow(int(slots.max()) + 1 if n else 0)
        if fresh is None:
            fresh = np.zeros(n, bool)
        nb = neighbours if neighbours is not None else find_neighbours(snap)
        base = np.empty((n, N_BASE), np.float32)
        z, targets, lanes_valid = np.empty((n, 4)), np.empty((n, 3)), np.empty((n, 3), bool)
        _feature_step(np.ascontiguousarray(snap.s, np.float64), *snapshot_arrays(snap), *neighbour_arrays(nb),
                      slots, np.ascontiguousarray(fresh, np.bool_), self.ring, self.head, self.n, self.s1, self.s2,
                      self.stx, self.x_ref, self.lat, self.speeds, self.age, self.s_ref, self._gains, self._slope_w,
                      _CHANNELS, INSTANT_CONSTANTS, float(settings.DT), base, z, targets, lanes_valid)
        return RowFeatures(base, z, targets, lanes_valid)

    @property
    def _gains(self) -> np.ndarray:
        return lateral_gains(settings.DT)

    @property
    def _slope_w(self) -> np.ndarray:
        return slope_weights(KIN_FRAMES, settings.DT)


_CHANNELS = np.asarray(CHANNEL_INDEX, np.int64)
N_INST = len(INSTANT)


@njit(cache=True, error_model="numpy")
def _feature_step(s, d, v_s, width, length, lane_right, lane_width, left_width, right_width, lane_end, lane,
                  n_lanes, truck, nb_index, nb_gap, nb_alongside, slots, fresh, ring, head, n, s1, s2, stx, x_ref,
                  lat, speeds, age, s_ref, K, W, channels, consts, dt, base, z, targets, lanes_valid):
    """The online step of every vehicle i in its slot ``slots[i]``, fused into one call:

    1. slots taken over (``fresh``) forgotten; the kinematics: age, speeds window, the
       lateral filter (:func:`~.kinematics.lateral_row`, :func:`~.kinematics.speed_slope`);
    2. the 72 instant features (:func:`~.instant.instant_row`, which needs every vehicle's
       kinematics: a second loop), rounded to float32 into ``base[i, :72]``;
    3. the window step (:func:`_push_window`) of its channels (the float32 values, as
       offline) into ``base[i, 72:]``;
    4. the IMM observation ``z`` [s - s_ref, d, v_s, v_d], the lane targets and validity
       (:meth:`Snapshot.lateral_targets`'s formula).
    """
    N = slots.shape[0]
    C = channels.shape[0]
    v_d, a_s, a_d = np.empty(N), np.empty(N), np.empty(N)
    T = speeds.shape[1]
    for i in range(N):
        sl = slots[i]
        if fresh[i]:
            head[sl] = 0
            n[sl] = 0
            age[sl] = 0
            s1[sl] = 0.0
            s2[sl] = 0.0
            stx[sl] = 0.0
            lat[sl] = 0.0
            speeds[sl] = 0.0
            ring[sl] = 0.0
        if age[sl] == 0:
            s_ref[sl] = s[i]
        a = age[sl]
        age[sl] = a + 1
        for t in range(T - 1):
            speeds[sl, t] = speeds[sl, t + 1]
        speeds[sl, T - 1] = v_s[i]
        lat[sl, 0], lat[sl, 1], lat[sl, 2] = lateral_row(lat[sl, 0], lat[sl, 1], lat[sl, 2], d[i], a, K, dt)
        v_d[i], a_s[i], a_d[i] = lat[sl, 1], speed_slope(W, a, speeds[sl]), lat[sl, 2]
    inst = np.empty((1, N_INST), np.float32)
    x = np.empty(C)
    stats = np.empty((1, 3 * C))
    for i in range(N):
        sl = slots[i]
        instant_row(i, d, v_s, width, length, lane_right, lane_width, left_width, right_width, lane_end, lane,
                    n_lanes, truck, nb_index, nb_gap, nb_alongside, v_d, a_s, a_d, consts, inst, 0)
        F = N_INST
        for k in range(F):
            base[i, k] = inst[0, k]
        for c in range(C):
            x[c] = inst[0, channels[c]]
        _push_window(x, sl, age[sl] == 1, ring, head, n, s1, s2, stx, x_ref, dt, stats)
        for k in range(3 * C):
            base[i, F + k] = stats[0, k]
        z[i, 0] = s[i] - s_ref[sl]
        z[i, 1] = d[i]
        z[i, 2] = v_s[i]
        z[i, 3] = v_d[i]
        lw = lane_width[i]
        c = lane_right[i] + 0.5 * lw
        has_l, has_r = left_width[i] > 0, right_width[i] > 0
        w_left = left_width[i] if has_l else lw
        w_right = right_width[i] if has_r else lw
        targets[i, 0] = c
        targets[i, 1] = c + 0.5 * (lw + w_left)
        targets[i, 2] = c - 0.5 * (lw + w_right)
        lanes_valid[i, 0] = True
        lanes_valid[i, 1] = has_l
        lanes_valid[i, 2] = has_r



@njit(inline="always", error_model="numpy")
def _push_window(x, sl, entering, ring, head, n, s1, s2, stx, x_ref, dt, stats):
    """The window step of one vehicle in slot ``sl``: channel values ``x [C]`` relative to
    the vehicle's first frame (``x_ref``, set where ``entering``), the oldest frame dropped
    from the running sums when the window is full (``stx -= s1``: the remaining frames move
    one position back), the newest added (``stx += (n - 1) x``), the ring and counts moved
    on; the window's statistics through :func:`~.windows.window_row_stats` (the offline
    path's) into ``stats[0]`` [3C], the means back in absolute terms. The same operations
    in the same order as the array form this replaced, so the numbers are the same."""
    C = x.shape[0]
    HF = ring.shape[1]
    if entering:
        for c in range(C):
            x_ref[sl, c] = x[c]
    h = head[sl]
    full = n[sl] == HF
    n_new = min(n[sl] + 1, HF)
    for c in range(C):
        v = x[c] - x_ref[sl, c]
        if full:
            old = ring[sl, h, c]
            s1[sl, c] -= old
            s2[sl, c] -= old * old
            stx[sl, c] -= s1[sl, c]
        stx[sl, c] += (n_new - 1) * v
        s1[sl, c] += v
        s2[sl, c] += v * v
        ring[sl, h, c] = v
    head[sl] = (h + 1) % HF
    n[sl] = n_new
    window_row_stats(n_new, s1[sl], s2[sl], stx[sl], dt, stats, 0)
    for c in range(C):
        stats[0, c] += x_ref[sl, c]
