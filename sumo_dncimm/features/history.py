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
from .instant import instant_features
from .kinematics import KIN_FRAMES, derive_kinematics_rows, kinematics_step, push_speed
from .schema import CHANNEL_INDEX, HISTORY, HISTORY_FRAMES, INSTANT, N_BASE
from .windows import stats_from_sums, window_row_stats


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

    def step(self, snap: Snapshot, slots: np.ndarray, neighbours: Neighbours | None = None) -> RowFeatures:
        slots = np.asarray(slots, np.int64)
        self._grow(int(slots.max()) + 1 if len(slots) else 0)
        entering = self.age[slots] == 0
        self.s_ref[slots[entering]] = snap.s[entering]
        self.age[slots] += 1
        age = self.age[slots][:, None]
        speeds = push_speed(self.speeds[slots], snap.v_s)
        self.speeds[slots] = speeds
        self.lat[slots], kin = kinematics_step(self.lat[slots], snap.d, speeds, age[:, 0] - 1)
        nb = neighbours if neighbours is not None else find_neighbours(snap)
        inst = instant_features(snap, kin, nb).astype(np.float32)
        base = np.empty((len(snap), N_BASE), np.float32)
        base[:, :len(INSTANT)] = inst
        stats = np.empty((len(snap), len(HISTORY)))
        _push_windows(np.ascontiguousarray(inst[:, CHANNEL_INDEX], np.float64), slots, entering, self.ring,
                      self.head, self.n, self.s1, self.s2, self.stx, self.x_ref, float(settings.DT), stats)
        base[:, len(INSTANT):] = stats
        z = np.stack([snap.s - self.s_ref[slots], snap.d, snap.v_s, kin.v_d], axis=1)
        lanes_valid = np.stack([np.ones(len(snap), bool), snap.has_left, snap.has_right], axis=1)
        return RowFeatures(base, z, snap.lateral_targets(), lanes_valid)


@njit(cache=True, error_model="numpy")
def _push_windows(x, slots, entering, ring, head, n, s1, s2, stx, x_ref, dt, stats):
    """The online window step of every vehicle i in its slot ``slots[i]``, in one call:
    channel values ``x [N,C]`` relative to the vehicle's first frame (``x_ref``, set where
    ``entering``), the oldest frame dropped from the running sums when the window is full
    (``stx -= s1``: the remaining frames move one position back), the newest added
    (``stx += (n - 1) x``), the ring and counts moved on; the statistics of each window
    through :func:`~.windows.window_row_stats` (the offline path's) into ``stats [N, 3C]``,
    the means back in absolute terms. The same operations in the same order as the
    array form it replaces, so the numbers are the same."""
    N, C = x.shape
    HF = ring.shape[1]
    for i in range(N):
        sl = slots[i]
        if entering[i]:
            for c in range(C):
                x_ref[sl, c] = x[i, c]
        h = head[sl]
        full = n[sl] == HF
        n_new = min(n[sl] + 1, HF)
        for c in range(C):
            v = x[i, c] - x_ref[sl, c]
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
        window_row_stats(n_new, s1[sl], s2[sl], stx[sl], dt, stats, i)
        for c in range(C):
            stats[i, c] += x_ref[sl, c]
