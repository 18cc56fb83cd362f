"""A snapshot of the world: per vehicle its road-frame state, lane and neighbours.

Two sources fill it the same way: a recording (offline, every frame of a recording at
once) and libsumo (co-simulation, one step at a time). Everything here is batched over
vehicles; a snapshot may span many frames, which ``group`` keeps apart (vehicles only
see neighbours of the same group: same frame, same carriageway).
"""
from __future__ import annotations

from dataclasses import dataclass, fields

import numpy as np

# Neighbour slots, in this order everywhere (features, logs, plots).
NEIGHBOURS = ("preceding", "following", "leftPreceding", "leftFollowing",
              "rightPreceding", "rightFollowing")
ALONGSIDE = ("leftAlongside", "rightAlongside")
_OVERLAP_SEARCH = 64  # [-] bound of the walk past overlapping vehicles (never reached in traffic)
WALK_WINDOW = 4  # [positions] looked at for all egos at once before walking on
PAIRWISE_MAX = 80  # [vehicles] up to this many, neighbour lanes are searched with N x N arrays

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
    """[N] int8 fault code of every vehicle (0 = sane; names in FAULT_NAMES).

    In the order checked, the first that applies is reported: the source's own code
    (``source`` [N], 0 where it has none); a non-finite s, d, v_s, length or width;
    |s| > POSITION_MAX; the centre more than LATERAL_MARGIN beyond the carriageway (the
    snapshot's lane fields: a vehicle beyond the edge is in the outer lane, so
    ``lane_right - d`` or ``d - (lane_right + lane_width)`` is its distance beyond the
    carriageway); v_s outside [SPEED_MIN, SPEED_MAX]. Comparisons with NaN are False,
    so every rule is written so that NaN fails it.
    """
    s, d, v = snap.s, snap.d, snap.v_s
    right = snap.lane_right
    # The range rules alone refuse a NaN or infinite s, d or v_s (every comparison with
    # NaN is False): one pass for the common case, the reasons only when one fails.
    position = np.abs(s) <= POSITION_MAX
    lateral = np.maximum(right - d, d - (right + snap.lane_width)) <= LATERAL_MARGIN
    speed = (v >= SPEED_MIN) & (v <= SPEED_MAX)
    sane = position & lateral & speed & np.isfinite(snap.length + snap.width)
    if source is not None:
        sane &= source == FAULT_OK
    codes = np.zeros(len(snap), np.int8)
    if sane.all():
        return codes
    finite = np.isfinite(s) & np.isfinite(d) & np.isfinite(v) & np.isfinite(snap.length) & np.isfinite(snap.width)
    codes[~speed] = FAULT_SPEED  # the lowest first: the first rule that applies wins
    codes[~lateral] = FAULT_OFF_CARRIAGEWAY
    codes[~position] = FAULT_POSITION
    codes[~finite] = FAULT_NON_FINITE
    if source is not None:
        codes = np.where(source != FAULT_OK, source, codes).astype(np.int8)
    return codes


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
        begin or end along the road) on carriageways ``group`` [N]."""
        if len(d) == 0 or not self.fields:
            return lane_geometry(np.empty(0), np.array([0.0, 1.0]))
        # lane = number of inner boundaries at or left of d: lane_geometry's
        # searchsorted(..., side="right") - 1, clipped to the carriageway
        lane = (d[:, None] >= self.inner[group]).sum(axis=1)
        row = self.first[group] + lane
        out = {k: v[row] for k, v in self.fields.items()}
        if self.partial and s is not None:
            r = row + 1  # into begin/end, padded by one row on each side
            for side, nb in (("left_width", r + 1), ("right_width", r - 1)):
                there = (s >= self.begin[nb]) & (s <= self.end[nb])
                out[side] = np.where(there, out[side], 0.0)
            out["lane_end"] = self.end[r] - s
        return out


@dataclass
class Neighbours:
    """Indices into the snapshot of each vehicle's neighbours (-1 where absent).

    ``index[:, k]`` is the neighbour in slot ``NEIGHBOURS[k]``; ``alongside[:, k]`` the
    nearest overlapping vehicle in slot ``ALONGSIDE[k]``. ``gap[:, k]`` [m] is the net
    bumper-to-bumper gap along s (NaN where absent).
    """

    index: np.ndarray  # [N, 6] int64
    gap: np.ndarray  # [N, 6] float64
    alongside: np.ndarray  # [N, 2] int64


def find_neighbours(snap: Snapshot) -> Neighbours:
    """The six neighbours and two alongside vehicles of every vehicle, by geometry.

    Same lane: preceding/following = nearest vehicle ahead/behind by centre. In each
    adjacent lane a vehicle is *alongside* when its longitudinal extent overlaps the
    ego's, and preceding/following are the nearest non-overlapping ones ahead/behind.
    One sort of all vehicles by (group, lane, s); no per-vehicle Python loop.
    """
    n = len(snap)
    index = np.full((n, 6), -1, np.int64)
    gap = np.full((n, 6), np.nan)
    alongside = np.full((n, 2), -1, np.int64)
    if n == 0:
        return Neighbours(index, gap, alongside)
    lane = snap.lane.astype(np.int64)
    # A key that orders by group, then lane; s orders within it.
    lane_key = snap.group.astype(np.int64) * 64 + lane + 1
    order = np.lexsort((snap.s, lane_key))
    skey, ss = lane_key[order], snap.s[order]
    half = 0.5 * snap.length.astype(np.float64)
    shalf = half[order]
    front, rear = snap.s + half, snap.s - half

    # Same lane: neighbours in the sorted order.
    pos = np.empty(n, np.int64)
    pos[order] = np.arange(n)
    ahead = pos + 1
    ok = ahead < n
    ok[ok] = skey[ahead[ok]] == lane_key[ok]
    index[ok, 0] = order[ahead[ok]]
    behind = pos - 1
    ok = behind >= 0
    ok[ok] = skey[behind[ok]] == lane_key[ok]
    index[ok, 1] = order[behind[ok]]

    if n <= PAIRWISE_MAX:
        _adjacent_pairwise(snap, lane, lane_key, pos, front, rear, half, index, alongside)
    else:
        _adjacent_walk(snap, lane, lane_key, order, skey, ss, shalf, front, rear, index, alongside)

    # Net gaps along s: leaders' rear minus ego front, ego rear minus followers' front.
    for k in range(6):
        j = index[:, k]
        has = j >= 0
        if k in (0, 2, 4):
            gap[has, k] = rear[j[has]] - front[has]
        else:
            gap[has, k] = rear[has] - front[j[has]]
    return Neighbours(index, gap, alongside)


def _adjacent_pairwise(snap, lane, lane_key, rank, front, rear, half, index, alongside) -> None:
    """Neighbour lanes with N x N comparisons: for few vehicles far fewer numpy calls
    than the walk, with the same result (the walk's order is the rank order)."""
    n = len(lane)
    s = snap.s
    rank_j = np.broadcast_to(rank[None, :], (n, n))
    big = n + 1
    ahead_all = s[None, :] >= s[:, None]
    dist = np.abs(s[None, :] - s[:, None])
    for slot_pre, slot_fol, slot_along, dl in ((2, 3, 0, +1), (4, 5, 1, -1)):
        valid_lane = (lane + dl >= 0) & (lane + dl < snap.n_lanes)
        in_target = (lane_key[None, :] == (lane_key + dl)[:, None]) & valid_lane[:, None]
        ahead = in_target & ahead_all
        behind = in_target & ~ahead_all
        ovl_ahead = ahead & ((s - half)[None, :] < front[:, None])
        first_clear = np.where(ahead & ~ovl_ahead, rank_j, big).min(axis=1)
        ovl_behind = behind & ((s + half)[None, :] > rear[:, None])
        last_clear = np.where(behind & ~ovl_behind, rank_j, -1).max(axis=1)
        pre = (rank_j == first_clear[:, None]) & in_target
        fol = (rank_j == last_clear[:, None]) & in_target
        index[:, slot_pre] = np.where(pre.any(axis=1), pre.argmax(axis=1), -1)
        index[:, slot_fol] = np.where(fol.any(axis=1), fol.argmax(axis=1), -1)
        cand = (ovl_ahead & (rank_j < first_clear[:, None])) | (ovl_behind & (rank_j > last_clear[:, None]))
        d = np.where(cand, dist, np.inf)
        # Nearest; of equals the walk's first: ahead before behind, then in walking order.
        tie = cand & (d == d.min(axis=1)[:, None])
        tie_ahead = tie & ahead_all
        walk_order = np.where(tie_ahead.any(axis=1)[:, None], np.where(tie_ahead, rank_j, big),
                              np.where(tie, 2 * big - rank_j, 3 * big))
        best = walk_order.argmin(axis=1)
        alongside[:, slot_along] = np.where(tie.any(axis=1), best, -1)


def _adjacent_walk(snap, lane, lane_key, order, skey, ss, shalf, front, rear, index, alongside) -> None:
    """Neighbour lanes by walking the (group, lane, s) order outwards from each ego.

    The first WALK_WINDOW positions on either side are looked at for all egos at once
    (in traffic the walk ends there: a vehicle overlaps at most one or two others per
    lane); the few egos whose walk goes on past them are walked one position at a time.
    """
    n = len(lane)
    K = min(WALK_WINDOW, n)
    steps = np.arange(K)
    rows = np.arange(n)
    for slot_pre, slot_fol, slot_along, dl in ((2, 3, 0, +1), (4, 5, 1, -1)):
        target = lane_key + dl
        valid_lane = (lane + dl >= 0) & (lane + dl < snap.n_lanes)
        start = _insertion_points(skey, ss, target, snap.s)
        # Ahead: positions start, start+1, ...; behind: start-1, start-2, ...
        found, cands, dists, goes_on = [], [], [], np.zeros(n, bool)
        for pos, clear_of in ((start[:, None] + steps, front), (start[:, None] - 1 - steps, rear)):
            inside = (pos >= 0) & (pos < n)
            pc = np.minimum(np.maximum(pos, 0), n - 1)
            valid = valid_lane[:, None] & inside & (skey[pc] == target[:, None])
            if clear_of is front:
                overlap = (ss[pc] - shalf[pc]) < front[:, None]
            else:
                overlap = (ss[pc] + shalf[pc]) > rear[:, None]
            clear = valid & ~overlap
            has = clear.any(axis=1)
            first = np.where(has, clear.argmax(axis=1), K)
            found.append(np.where(has, order[pc[rows, np.minimum(first, K - 1)]], -1))
            cand = valid & overlap & (steps[None, :] < first[:, None])
            cands.append(order[pc])
            dists.append(np.where(cand, np.abs(ss[pc] - snap.s[:, None]), np.inf))
            goes_on |= ~has & valid[:, -1]  # all K overlapping: the walk would go on
        dist = np.concatenate(dists, axis=1)
        best = dist.argmin(axis=1)  # first of equals: ahead before behind, near before far
        along = np.where(np.isfinite(dist[rows, best]), np.concatenate(cands, axis=1)[rows, best], -1)
        pre, fol = found
        if goes_on.any():
            pre[goes_on], fol[goes_on], along[goes_on] = _walk_lane(
                snap, order, skey, ss, shalf, front, rear, target, valid_lane & goes_on, start)
        index[:, slot_pre], index[:, slot_fol], alongside[:, slot_along] = pre, fol, along


def _walk_lane(snap, order, skey, ss, shalf, front, rear, target, searching, start):
    """The walk, one position at a time, for the egos ``searching``: (preceding,
    following, alongside) of those egos."""
    n = len(skey)
    pre = np.full(n, -1, np.int64)
    fol = np.full(n, -1, np.int64)
    along = np.full(n, -1, np.int64)
    along_dist = np.full(n, np.inf)
    # Ahead: the first vehicle at or after `start` not overlapping the ego is the
    # preceding one; overlapping ones on the way are alongside.
    for step in range(_OVERLAP_SEARCH):
        ego, j = _live(start + step, searching & (pre < 0), skey, target)
        if len(ego) == 0:
            break
        overlap = (ss[j] - shalf[j]) < front[ego]
        pre[ego[~overlap]] = order[j[~overlap]]
        _keep_nearest(along, along_dist, ego[overlap], order[j[overlap]],
                      np.abs(ss[j[overlap]] - snap.s[ego[overlap]]))
    for step in range(1, _OVERLAP_SEARCH + 1):
        ego, j = _live(start - step, searching & (fol < 0), skey, target)
        if len(ego) == 0:
            break
        overlap = (ss[j] + shalf[j]) > rear[ego]
        fol[ego[~overlap]] = order[j[~overlap]]
        _keep_nearest(along, along_dist, ego[overlap], order[j[overlap]],
                      np.abs(ss[j[overlap]] - snap.s[ego[overlap]]))
    return pre[searching], fol[searching], along[searching]


def _insertion_points(keys: np.ndarray, s: np.ndarray, q_keys: np.ndarray, q_s: np.ndarray) -> np.ndarray:
    """For each query (q_key, q_s), the position in the (key, s)-sorted vehicles of the
    first vehicle with key == q_key and s >= q_s (or of the next key's block).

    (key, s) pairs become one increasing number, key * span + s - s_min with span wider
    than all s, so one binary search does it; on equal s the query comes first.
    """
    if len(keys) == 0:
        return np.zeros(len(q_keys), np.int64)
    lo = min(s.min(), q_s.min())
    span = max(s.max(), q_s.max()) - lo + 1.0
    return np.searchsorted(keys * span + (s - lo), q_keys * span + (q_s - lo), side="left")


def _live(j: np.ndarray, want: np.ndarray, skey: np.ndarray, target: np.ndarray):
    """Egos still searching whose candidate position j is inside the target lane's block."""
    ok = want & (j >= 0) & (j < len(skey))
    ok[ok] = skey[j[ok]] == target[ok]
    ego = np.flatnonzero(ok)
    return ego, j[ego]


def _keep_nearest(best, best_dist, ego, cand, dist) -> None:
    """Keep, per ego, the candidate at the smallest distance (egos are unique per call)."""
    better = dist < best_dist[ego]
    best[ego[better]] = cand[better]
    best_dist[ego[better]] = dist[better]
