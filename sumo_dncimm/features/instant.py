"""The 72 instant features of every vehicle of a snapshot, batched.

Per vehicle: its kinematics and lane geometry (22), the six neighbours (7 each: exists,
gap, dv, dd, dv_d, thw, ttc) and the two alongside vehicles (4 each). See
:mod:`.schema` for the names, units and bounds.
"""
from __future__ import annotations

import numpy as np

from .. import settings
from ..snapshot import NEIGHBOURS, Neighbours, Snapshot
from .kinematics import Kinematics
from .schema import GAP_MIN, INSTANT, LATERAL_SPEED_MIN, SPEED_MIN, THW_MAX, TLC_MAX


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
    rng = settings.NEIGHBOUR_RANGE
    lane_end_gap = np.clip(snap.lane_end, 0.0, rng)
    cols = [v_s, v_d, kin.a_s, kin.a_d, snap.d, snap.d - snap.lane_centre, dist_left, dist_right,
            snap.lane_width, snap.left_width, snap.right_width, lane_end_gap,
            np.minimum(tlc_left, TLC_MAX), np.minimum(tlc_right, TLC_MAX),
            snap.lane, lane_end_gap < rng, snap.n_lanes,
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
