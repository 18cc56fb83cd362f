"""A snapshot of the world: per vehicle its road-frame state, lane and neighbours.

Two sources fill it the same way: a recording (offline, every frame of a recording at
once) and libsumo (co-simulation, one step at a time). Everything here is batched over
vehicles; a snapshot may span many frames, which ``group`` keeps apart (vehicles only
see neighbours of the same group: same frame, same carriageway).
"""
from __future__ import annotations

from dataclasses import dataclass, fields

import numpy as np
from numba import njit

# Neighbour slots, in this order everywhere (features, logs, plots).
NEIGHBOURS = ("preceding", "following", "leftPreceding", "leftFollowing",
              "rightPreceding", "rightFollowing")
ALONGSIDE = ("leftAlongside", "rightAlongside")

# What the per-step path takes of a vehicle (vehicle_faults): a state that breaks a rule
# leaves the vehicle out of the step. The bounds are those the highD reader accepts
# (highd_import/plausibility.py), so no valid recording loses a row.
SPEED_MIN = -5.0  # [m/s] along the travel direction (highD: at most 5 m/s against it)
SPEED_MAX = 90.0  # [m/s] (highD's xVelocity bound)
LATERAL_MARGIN = 5.0  # [m] the centre may lie this far beyond the carriageway's outer lane boundaries
POSITION_MAX = 1e6  # [m] |s| beyond this is no road (refuses SUMO's invalid value -2^30)
# Fault codes, index = code; 0 = sane. The sources add those only they can tell (a SUMO
# vehicle without a lane, on an edge whose lanes cannot be read); vehicle_faults the rest.
FAULT_NAMES = ("ok", "no lane", "unknown edge", "non-finite state", "implausible position",
               "off the carriageway", "implausible speed")
(FAULT_OK, FAULT_NO_LANE, FAULT_UNKNOWN_EDGE, FAULT_NON_FINITE, FAULT_POSITION, FAULT_OFF_CARRIAGEWAY,
 FAULT_SPEED) = range(len(FAULT_NAMES))


@dataclass
class Snapshot:
    """Road-frame state of N vehicles (arrays of shape [N]).

    ``s`` [m] along the carriageway, ``d`` [m] lateral (positive left, 0 on the
    carriageway's outer edge), ``v_s`` [m/s] speed along the carriageway. Lane geometry
    comes from the source: ``lane`` index from the right (0), ``n_lanes``,
    ``lane_right`` [m] d of the own lane's right boundary, ``lane_width`` [m],
    ``left_width`` / ``right_width`` [m] of the neighbour lanes (0 where there is none
    *at the vehicle's position*: a merging lane that has ended is no lane), and
    ``lane_end`` [m] how far along s the own lane goes on (inf: beyond the road).
    """

    key: np.ndarray  # int64 vehicle key (highD id, or the source's key for a SUMO id)
    group: np.ndarray  # int64: vehicles see neighbours only within their group
    s: np.ndarray
    d: np.ndarray
    v_s: np.ndarray
    lane: np.ndarray  # int
    n_lanes: np.ndarray  # int
    lane_right: np.ndarray
    lane_width: np.ndarray
    left_width: np.ndarray
    right_width: np.ndarray
    lane_end: np.ndarray
    length: np.ndarray
    width: np.ndarray
    truck: np.ndarray  # bool

    def __len__(self) -> int:
        return len(self.key)

    def take(self, index: np.ndarray) -> "Snapshot":
        return Snapshot(**{f.name: getattr(self, f.name)[index] for f in fields(self)})

    @property
    def has_left(self) -> np.ndarray:
        return self.left_width > 0

    @property
    def has_right(self) -> np.ndarray:
        return self.right_width > 0

    @property
    def lane_centre(self) -> np.ndarray:
        return self.lane_right + 0.5 * self.lane_width

    def lateral_targets(self) -> np.ndarray:
        """[N, 3] lateral targets d* of the modes LK, LCL, LCR (lane centres).

        Where a neighbour lane does not exist, its target is a virtual lane of the own
        lane's width beyond the road edge: the filter stays well posed and the network
        learns (lane-validity loss) that such a change is impossible.
        """
        c = self.lane_centre
        w_left = np.where(self.has_left, self.left_width, self.lane_width)
        w_right = np.where(self.has_right, self.right_width, self.lane_width)
        return np.stack([c, c + 0.5 * (self.lane_width + w_left),
                         c - 0.5 * (self.lane_width + w_right)], axis=1)


def vehicle_faults(snap: Snapshot, source: np.ndarray | None = None) -> np.ndarray:
    """[N] int8 fault code of every vehicle (0 = sane; names in FAULT_NAMES), in one
    compiled pass (:func:`_faults`).

    In the order checked, the first that applies is reported: the source's own code
    (``source`` [N], 0 where it has none); a non-finite s, d, v_s, length or width;
    |s| > POSITION_MAX; the centre more than LATERAL_MARGIN beyond the carriageway (the
    snapshot's lane fields: a vehicle beyond the edge is in the outer lane, so
    ``lane_right - d`` or ``d - (lane_right + lane_width)`` is its distance beyond the
    carriageway); v_s outside [SPEED_MIN, SPEED_MAX]. Comparisons with NaN are False,
    so every rule is written so that NaN fails it.
    """
    f = lambda a: np.ascontiguousarray(a, np.float64)  # noqa: E731
    codes = np.empty(len(snap), np.int8)
    src = _NO_SOURCE if source is None else np.ascontiguousarray(source, np.int8)
    _faults(f(snap.s), f(snap.d), f(snap.v_s), f(snap.lane_right), f(snap.lane_width), f(snap.length),
            f(snap.width), src, source is not None, codes)
    return codes


_NO_SOURCE = np.zeros(0, np.int8)


@njit(cache=True, error_model="numpy")
def _faults(s, d, v, right, lane_width, length, width, source, has_source, codes):
    for i in range(s.shape[0]):
        beyond = right[i] - d[i]
        other = d[i] - (right[i] + lane_width[i])
        if other > beyond or other != other:  # np.maximum: NaN if either is
            beyond = other
        code = FAULT_OK
        if not (v[i] >= SPEED_MIN and v[i] <= SPEED_MAX):
            code = FAULT_SPEED
        if not beyond <= LATERAL_MARGIN:
            code = FAULT_OFF_CARRIAGEWAY
        if not abs(s[i]) <= POSITION_MAX:
            code = FAULT_POSITION
        if not (np.isfinite(s[i]) and np.isfinite(d[i]) and np.isfinite(v[i]) and np.isfinite(length[i])
                and np.isfinite(width[i])):
            code = FAULT_NON_FINITE
        if has_source and source[i] != FAULT_OK:
            code = source[i]
        codes[i] = code


def fault_detail(snap: Snapshot, i: int, code: int) -> str:
    """A line for faults.csv: vehicle ``i``'s values that broke the rule ``code``."""
    s, d, v = float(snap.s[i]), float(snap.d[i]), float(snap.v_s[i])
    if code == FAULT_NON_FINITE:
        return (f"s={s:g}, d={d:g}, v_s={v:g}, length={float(snap.length[i]):g}, "
                f"width={float(snap.width[i]):g}")
    if code == FAULT_POSITION:
        return f"s={s:.10g} m (|s| at most {POSITION_MAX:g} m)"
    if code == FAULT_OFF_CARRIAGEWAY:
        right = float(snap.lane_right[i])
        beyond = max(right - d, d - right - float(snap.lane_width[i]))
        return f"d={d:.2f} m: {beyond:.2f} m beyond the carriageway (at most {LATERAL_MARGIN:g} m)"
    if code == FAULT_SPEED:
        return f"speed {v:.10g} m/s (expected {SPEED_MIN:g} to {SPEED_MAX:g} m/s)"
    return ""


def lane_geometry(d: np.ndarray, boundaries: np.ndarray) -> dict:
    """Lane of lateral position ``d`` on a carriageway with lane ``boundaries`` (d, increasing).

    The lane is the one containing the vehicle centre, as highD's laneId is. Returns the
    per-vehicle fields of :class:`Snapshot` that describe the lane.
    """
    n = len(boundaries) - 1
    widths = np.diff(boundaries)
    lane = np.clip(np.searchsorted(boundaries, d, side="right") - 1, 0, n - 1)
    padded = np.r_[0.0, widths, 0.0]  # neighbour widths, 0 beyond the edges
    return {"lane": lane.astype(np.int16), "n_lanes": np.full(len(d), n, np.int16),
            "lane_right": boundaries[lane], "lane_width": widths[lane],
            "left_width": padded[lane + 2], "right_width": padded[lane],
            "lane_end": np.full(len(d), np.inf)}


class LaneTable:
    """:func:`lane_geometry` for vehicles of several carriageways at once (``bounds[g]``:
    lane boundaries of carriageway g): the same fields, by comparisons with a
    [carriageways, lanes] table instead of one call and one scatter per carriageway.

    ``extents[g]`` (optional, per carriageway): ``(begin, end)`` [lanes] the s range where
    each lane exists (``-inf`` / ``inf``: beyond the road; None: every lane everywhere).
    A neighbour lane that does not exist at the vehicle's s gets width 0 (no lane there),
    and ``lane_end`` is how far the own lane goes on: ``end[lane] - s``.
    """

    def __init__(self, bounds: list[np.ndarray], extents: list | None = None):
        self.groups = len(bounds)
        width = max(len(b) for b in bounds) - 2
        self.inner = np.full((self.groups, max(width, 0)), np.inf)  # boundaries between lanes
        self.first = np.zeros(self.groups, np.int64)  # row of each group's lane 0 below
        per_group, count = [], 0
        for g, b in enumerate(bounds):
            self.inner[g, :len(b) - 2] = b[1:-1]
            self.first[g] = count
            per_group.append(lane_geometry(0.5 * (b[:-1] + b[1:]), b))  # one row per lane
            count += len(b) - 1
        self.fields = {k: np.concatenate([geo[k] for geo in per_group]) for k in per_group[0]} \
            if per_group else {}
        # Lane extents per row of `fields`; a row's neighbours are the rows beside it
        # (within its carriageway: the widths are 0 where there is no neighbour).
        self.begin = np.full(count + 2, -np.inf)
        self.end = np.full(count + 2, np.inf)
        self.partial = False
        for g, ext in enumerate(extents or []):
            if ext is None:
                continue
            n = len(bounds[g]) - 1
            b, e = (np.asarray(x, np.float64)[:n] for x in ext)
            self.begin[1 + self.first[g]:1 + self.first[g] + n] = b
            self.end[1 + self.first[g]:1 + self.first[g] + n] = e
            self.partial |= bool(np.isfinite(b).any() or np.isfinite(e).any())

    def geometry(self, group: np.ndarray, d: np.ndarray, s: np.ndarray | None = None) -> dict:
        """Fields of :class:`Snapshot` for vehicles at ``d`` [N] (and ``s`` [N], where lanes
        begin or end along the road) on carriageways ``group`` [N], in one compiled pass
        (:func:`_lane_rows`). A vehicle of group -1 (its lane unknown to the source) gets
        the placeholders of group 0 at d = s = 0 (the source leaves it out)."""
        if len(d) == 0 or not self.fields:
            return lane_geometry(np.empty(0), np.array([0.0, 1.0]))
        n = len(d)
        f = self.fields
        out = {"lane": np.empty(n, f["lane"].dtype), "n_lanes": np.empty(n, f["n_lanes"].dtype),
               **{k: np.empty(n) for k in ("lane_right", "lane_width", "left_width", "right_width", "lane_end")}}
        has_s = s is not None
        _lane_rows(np.ascontiguousarray(group, np.int64), np.ascontiguousarray(d, np.float64),
                   np.ascontiguousarray(s if has_s else d, np.float64), has_s, self.partial, self.inner, self.first,
                   f["lane"], f["n_lanes"], f["lane_right"], f["lane_width"], f["left_width"], f["right_width"],
                   f["lane_end"], self.begin, self.end, out["lane"], out["n_lanes"], out["lane_right"],
                   out["lane_width"], out["left_width"], out["right_width"], out["lane_end"])
        return out


@njit(cache=True, error_model="numpy")
def _lane_rows(group, d, s, has_s, partial, inner, first, f_lane, f_n_lanes, f_right, f_width, f_left_width,
               f_right_width, f_end, begin, end, lane, n_lanes, lane_right, lane_width, left_width, right_width,
               lane_end):
    """Per vehicle: its lane = the number of inner boundaries at or left of d
    (lane_geometry's ``searchsorted(..., side="right") - 1``, clipped to the carriageway),
    the fields of that lane's row; where lanes begin or end (``partial``, with s) a
    neighbour lane not there at s has width 0 and ``lane_end = end - s``."""
    for i in range(d.shape[0]):
        g, di, si = group[i], d[i], s[i]
        if g < 0:
            g, di, si = 0, 0.0, 0.0
        k = 0
        for c in range(inner.shape[1]):
            if di >= inner[g, c]:
                k += 1
        row = first[g] + k
        lane[i] = f_lane[row]
        n_lanes[i] = f_n_lanes[row]
        lane_right[i] = f_right[row]
        lane_width[i] = f_width[row]
        left_width[i] = f_left_width[row]
        right_width[i] = f_right_width[row]
        lane_end[i] = f_end[row]
        if partial and has_s:
            r = row + 1  # into begin/end, padded by one row on each side
            if not (si >= begin[r + 1] and si <= end[r + 1]):
                left_width[i] = 0.0
            if not (si >= begin[r - 1] and si <= end[r - 1]):
                right_width[i] = 0.0
            lane_end[i] = end[r] - si


@dataclass
class Neighbours:
    """Indices into the snapshot of each vehicle's neighbours (-1 where absent).

    ``index[:, k]`` is the neighbour in slot ``NEIGHBOURS[k]``; ``alongside[:, k]`` the
    nearest overlapping vehicle in slot ``ALONGSIDE[k]``. ``gap[:, k]`` [m] is the net
    bumper-to-bumper gap along s (NaN where absent).
    """

    index: np.ndarray  # [N, 6] int64 (or int32, where asked for)
    gap: np.ndarray  # [N, 6] float64
    alongside: np.ndarray  # [N, 2] int64 (or int32)


def find_neighbours(snap: Snapshot, index_dtype=np.int64) -> Neighbours:
    """The six neighbours and two alongside vehicles of every vehicle, by geometry.

    Same lane: preceding/following = nearest vehicle ahead/behind by centre. In each
    adjacent lane a vehicle is *alongside* when its longitudinal extent overlaps the
    ego's, and preceding/following are the nearest non-overlapping ones ahead/behind.
    One sort of all vehicles by (group, lane, s), then one compiled pass
    (:func:`_neighbour_pass`) for every vehicle; the offline (a whole recording) and the
    online path (one step) both come here. ``index_dtype`` np.int32 (fewer than 2^31
    vehicles): the same indices in half the memory (a whole recording: 4 B x 8 per row).
    """
    n = len(snap)
    if np.iinfo(index_dtype).max < n:
        raise ValueError(f"{n} vehicles do not fit {np.dtype(index_dtype).name} indices")
    index = np.full((n, 6), -1, index_dtype)
    gap = np.full((n, 6), np.nan)
    alongside = np.full((n, 2), -1, index_dtype)
    if n == 0:
        return Neighbours(index, gap, alongside)
    lane = np.ascontiguousarray(snap.lane)  # any integer type: the pass widens what it reads
    # A key that orders by group, then lane; s orders within it (computed in place: a whole
    # recording's temporaries are 38 MB each at 4.7M rows).
    lane_key = snap.group.astype(np.int64)
    lane_key *= 64
    lane_key += lane
    lane_key += 1
    s = np.ascontiguousarray(snap.s, np.float64)
    order = np.lexsort((s, lane_key))
    half = snap.length.astype(np.float64)
    half *= 0.5
    _neighbour_pass(order, lane_key, lane, np.ascontiguousarray(snap.n_lanes), s, half, index, gap, alongside)
    return Neighbours(index, gap, alongside)


@njit(cache=True, error_model="numpy")
def _neighbour_pass(order, lane_key, lane, n_lanes, s, half, index, gap, alongside):
    """Fills ``index``, ``gap``, ``alongside`` (shapes of :class:`Neighbours`) for the
    vehicles sorted by ``order`` (by lane_key, then s; a stable sort).

    In a neighbour lane, the walk starts at the first vehicle with s >= the ego's (on
    equal s the neighbour counts as ahead) and goes ahead, then behind: vehicles whose
    extent overlaps the ego's are passed (the nearest by centre, of equals the first met,
    is alongside); the first that does not is the preceding/following one.
    """
    n = len(order)
    skey = lane_key[order]
    ss = s[order]
    shalf = half[order]
    pos = np.empty(n, np.int64)
    for p in range(n):
        pos[order[p]] = p
    for i in range(n):
        p, key, si = pos[i], lane_key[i], s[i]
        front, rear = si + half[i], si - half[i]
        if p + 1 < n and skey[p + 1] == key:
            index[i, 0] = order[p + 1]
        if p >= 1 and skey[p - 1] == key:
            index[i, 1] = order[p - 1]
        for side in range(2):
            dl = 1 if side == 0 else -1
            if lane[i] + dl < 0 or lane[i] + dl >= n_lanes[i]:
                continue
            target = key + dl
            lo, hi = 0, n  # first position with (skey, ss) >= (target, si)
            while lo < hi:
                m = (lo + hi) >> 1
                if skey[m] < target or (skey[m] == target and ss[m] < si):
                    lo = m + 1
                else:
                    hi = m
            best, best_dist = -1, np.inf
            j = lo
            while j < n and skey[j] == target:
                if ss[j] - shalf[j] < front:
                    dist = abs(ss[j] - si)
                    if dist < best_dist:
                        best, best_dist = order[j], dist
                    j += 1
                else:
                    index[i, 2 + 2 * side] = order[j]
                    break
            j = lo - 1
            while j >= 0 and skey[j] == target:
                if ss[j] + shalf[j] > rear:
                    dist = abs(ss[j] - si)
                    if dist < best_dist:
                        best, best_dist = order[j], dist
                    j -= 1
                else:
                    index[i, 3 + 2 * side] = order[j]
                    break
            alongside[i, side] = best
    # Net gaps along s: leaders' rear minus ego front, ego rear minus followers' front.
    for i in range(n):
        for k in range(6):
            j = index[i, k]
            if j >= 0:
                if k % 2 == 0:
                    gap[i, k] = (s[j] - half[j]) - (s[i] + half[i])
                else:
                    gap[i, k] = (s[i] - half[i]) - (s[j] + half[j])
