"""The 72 instant features of every vehicle of a snapshot, compiled.

Per vehicle: its kinematics and lane geometry (22), the six neighbours (7 each: exists,
gap, dv, dd, dv_d, thw, ttc) and the two alongside vehicles (4 each). See
:mod:`.schema` for the names, units and bounds.

:func:`instant_row` is the one definition of them, a numba function inlined into each
caller: offline over a recording's rows (:func:`instant_features`, one call for all
rows) and online inside the step of :class:`~.history.FeatureHistory` (the same
function in the same fused kernel that moves the history on). Every minimum and maximum
propagates NaN as numpy's do (``_minimum`` / ``_maximum``), so the numbers are those of
the array code this replaced (tested against it, and against values worked out by hand).
"""
from __future__ import annotations

import numpy as np
from numba import njit

from .. import settings
from ..snapshot import NEIGHBOURS, Neighbours, Snapshot
from .kinematics import Kinematics
from .schema import GAP_MIN, INSTANT, LATERAL_SPEED_MIN, SPEED_MIN, THW_MAX, TLC_MAX

N_INSTANT = len(INSTANT)
NEIGHBOUR_RANGE = float(settings.NEIGHBOUR_RANGE)  # [m]
TTC_MAX = float(settings.TTC_MAX)  # [s]
# instant_row takes the even slots for those ahead (the ego closes in) and the odd ones for those behind
assert [slot.endswith("receding") for slot in NEIGHBOURS] == [True, False] * 3
# the kernels' constants, one tuple (numba freezes globals at compile time; passing them keeps
# a changed setting effective and the cache valid)
CONSTANTS = (NEIGHBOUR_RANGE, TTC_MAX, float(TLC_MAX), float(THW_MAX), float(GAP_MIN), float(SPEED_MIN),
             float(LATERAL_SPEED_MIN))


@njit(inline="always")
def _minimum(a, b):
    """np.minimum of two floats: NaN if either is."""
    return a if (a <= b or a != a) else b


@njit(inline="always")
def _maximum(a, b):
    """np.maximum of two floats: NaN if either is."""
    return a if (a >= b or a != a) else b


@njit(inline="always", error_model="numpy")
def instant_row(i, d, v_s, width, length, lane_right, lane_width, left_width, right_width, lane_end, lane,
                n_lanes, truck, nb_index, nb_gap, nb_alongside, v_d, a_s, a_d, consts, out, r):
    """The 72 instant features of vehicle ``i`` into ``out[r, :72]`` (any float dtype).

    Arrays [N] are the snapshot's fields (neighbour indices into the same arrays) and the
    kinematics ``v_d, a_s, a_d``; ``consts`` is :data:`CONSTANTS`. The same operations in
    the same order as the array code it replaced::

        dist_left  = lane_right + lane_width - (d + w/2),  dist_right = d - w/2 - lane_right
        tlc_left   = max(dist_left, 0) / v_d   if v_d >  LATERAL_SPEED_MIN else TLC_MAX  (<= TLC_MAX)
        tlc_right  = max(dist_right, 0) / -v_d if v_d < -LATERAL_SPEED_MIN else TLC_MAX
        per neighbour j: gap = clip(gap_j, GAP_MIN, range), dv = v_j - v, dd = d_j - d,
            dv_d = v_d,j - v_d, thw = max(gap, 0) / max(v (leader) or v_j (follower), SPEED_MIN),
            ttc = max(gap, 0) / closing where closing > 0.01 m/s (<= TTC_MAX)
    """
    rng, ttc_max, tlc_max, thw_max, gap_min, speed_min, lat_min = consts
    vs, vd, di = v_s[i], v_d[i], d[i]
    half_w = 0.5 * width[i]
    lw = lane_width[i]
    dist_left = lane_right[i] + lw - (di + half_w)
    dist_right = (di - half_w) - lane_right[i]
    tlc_left = _maximum(dist_left, 0.0) / vd if vd > lat_min else tlc_max
    tlc_right = _maximum(dist_right, 0.0) / -vd if vd < -lat_min else tlc_max
    lane_end_gap = _minimum(_maximum(lane_end[i], 0.0), rng)
    out[r, 0] = vs
    out[r, 1] = vd
    out[r, 2] = a_s[i]
    out[r, 3] = a_d[i]
    out[r, 4] = di
    out[r, 5] = di - (lane_right[i] + 0.5 * lw)
    out[r, 6] = dist_left
    out[r, 7] = dist_right
    out[r, 8] = lw
    out[r, 9] = left_width[i]
    out[r, 10] = right_width[i]
    out[r, 11] = lane_end_gap
    out[r, 12] = _minimum(tlc_left, tlc_max)
    out[r, 13] = _minimum(tlc_right, tlc_max)
    out[r, 14] = lane[i]
    out[r, 15] = 1.0 if lane_end_gap < rng else 0.0
    out[r, 16] = n_lanes[i]
    out[r, 17] = 1.0 if left_width[i] > 0 else 0.0
    out[r, 18] = 1.0 if right_width[i] > 0 else 0.0
    out[r, 19] = length[i]
    out[r, 20] = width[i]
    out[r, 21] = 1.0 if truck[i] else 0.0
    col = 22
    for k in range(6):
        j = nb_index[i, k]
        lead = k % 2 == 0  # preceding slots: the ego closes in; following slots: they close in
        if j >= 0:
            gap = _minimum(_maximum(nb_gap[i, k], gap_min), rng)
            v_nb = v_s[j]
            dv = v_nb - vs
            closing = -dv if lead else dv
            denom = _maximum(vs if lead else v_nb, speed_min)
            gap_pos = _maximum(gap, 0.0)
            ttc = gap_pos / closing if closing > 1e-2 else ttc_max
            out[r, col] = 1.0
            out[r, col + 1] = gap
            out[r, col + 2] = dv
            out[r, col + 3] = d[j] - di
            out[r, col + 4] = v_d[j] - vd
            out[r, col + 5] = _minimum(gap_pos / denom, thw_max)
            out[r, col + 6] = _minimum(ttc, ttc_max)
        else:
            out[r, col] = 0.0
            out[r, col + 1] = rng
            out[r, col + 2] = 0.0
            out[r, col + 3] = 0.0
            out[r, col + 4] = 0.0
            out[r, col + 5] = thw_max
            out[r, col + 6] = ttc_max
        col += 7
    for k in range(2):
        j = nb_alongside[i, k]
        if j >= 0:
            out[r, col] = 1.0
            out[r, col + 1] = v_s[j] - vs
            out[r, col + 2] = d[j] - di
            out[r, col + 3] = v_d[j] - vd
        else:
            out[r, col] = 0.0
            out[r, col + 1] = 0.0
            out[r, col + 2] = 0.0
            out[r, col + 3] = 0.0
        col += 4


@njit(cache=True, error_model="numpy")
def _instant_range(a, b, d, v_s, width, length, lane_right, lane_width, left_width, right_width, lane_end, lane,
                   n_lanes, truck, nb_index, nb_gap, nb_alongside, v_d, a_s, a_d, consts, out):
    for i in range(a, b):
        instant_row(i, d, v_s, width, length, lane_right, lane_width, left_width, right_width, lane_end, lane,
                    n_lanes, truck, nb_index, nb_gap, nb_alongside, v_d, a_s, a_d, consts, out, i - a)


def snapshot_arrays(snap: Snapshot) -> tuple:
    """The snapshot's fields :func:`instant_row` reads, in its order (floats as float64:
    a float32 width or length converts exactly, as ``astype`` did)."""
    f = lambda a: np.ascontiguousarray(a, np.float64)  # noqa: E731
    return (f(snap.d), f(snap.v_s), f(snap.width), f(snap.length), f(snap.lane_right), f(snap.lane_width),
            f(snap.left_width), f(snap.right_width), f(snap.lane_end), np.ascontiguousarray(snap.lane),
            np.ascontiguousarray(snap.n_lanes), np.ascontiguousarray(snap.truck))


def neighbour_arrays(nb: Neighbours) -> tuple:
    """Neighbour indices as int64, or int32 where they are (no copy: a recording's are)."""
    idx = lambda a: np.ascontiguousarray(a, np.int32 if a.dtype == np.int32 else np.int64)  # noqa: E731
    return idx(nb.index), np.ascontiguousarray(nb.gap, np.float64), idx(nb.alongside)


def instant_inputs(snap: Snapshot, kin: Kinematics, nb: Neighbours) -> tuple:
    """The arrays :func:`instant_features` reads, converted once: pass them as ``inputs``
    to many calls on the same snapshot (blocks of a recording)."""
    f = lambda x: np.ascontiguousarray(x, np.float64)  # noqa: E731
    return (*snapshot_arrays(snap), *neighbour_arrays(nb), f(kin.v_d), f(kin.a_s), f(kin.a_d))


def instant_features(snap: Snapshot, kin: Kinematics, nb: Neighbours, rows=None,
                     out: np.ndarray | None = None, inputs: tuple | None = None) -> np.ndarray:
    """The 72 instant features [N, 72] (float64, or ``out``'s dtype) of the snapshot's
    vehicles ``rows`` (a slice; default all; neighbours may be any vehicle of the snapshot),
    in one compiled call; ``inputs``: :func:`instant_inputs` of the same arguments."""
    a, b, _ = (rows if rows is not None else slice(None)).indices(len(snap))
    if out is None:
        out = np.empty((max(b - a, 0), N_INSTANT), np.float64)
    _instant_range(a, b, *(inputs if inputs is not None else instant_inputs(snap, kin, nb)), CONSTANTS, out)
    return out
