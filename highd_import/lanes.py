"""Where each lane exists along the road: the lane-extent rule and its queries.

highD gives lane markings only as y values (``upperLaneMarkings`` /
``lowerLaneMarkings``), as if every lane ran the full length of the section. At
location 6 the upper carriageway's outer lane is a merging lane that ends inside the
section (in the image from about x 414 m to 180 m, traffic towards -x). Where a lane
exists is therefore decided from where the recording's vehicles drive on it.

**The rule** (:func:`lane_extents`), per carriageway, for its outer (rightmost) lane:

1. take the image x of every vehicle centre recorded on that lane (its laneId);
2. if fewer than ``MIN_TRACKS`` tracks were seen on it, or the centres come within
   ``OPEN_END`` of both ends of the section, the lane runs the full length;
3. otherwise it exists from ``MARGIN`` before the first centre to ``MARGIN`` beyond
   the last one (in the direction of travel); an end that lies within ``OPEN_END`` of
   the section's edge is open: the lane continues beyond the section there.

Only the outer lane is examined: merging lanes (on-ramps, lane drops) are on the right
in Germany, and a lane between two others cannot end without the lanes beside it
shifting. Lanes are counted from the right (0), as SUMO does.

The extents live in the road frame ``s`` (along the direction of travel from the start
of the carriageway's SUMO edge, :mod:`highd_import.roadframe`): ``begin`` and ``end``
per lane, ``-inf`` / ``+inf`` where the lane runs on beyond the road's ends. The
queries are vectorised over vehicles: :meth:`LaneExtents.lane_exists` and
:meth:`LaneExtents.lane_end_s`.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

MIN_TRACKS = 5  # [-] fewer tracks on the lane: no evidence to shorten it
MARGIN = 10.0  # [m] the lane exists this far beyond the farthest centre seen on it
OPEN_END = 20.0  # [m] centres this close to the section's edge: the lane goes on beyond it


@dataclass(frozen=True)
class LaneExtents:
    """Per carriageway (row 0: drivingDirection 1, row 1: direction 2) and lane from
    the right: the s [m] where the lane begins and ends (``begin[c, k] <= end[c, k]``;
    ``-inf`` / ``+inf``: beyond the road; NaN: no such lane)."""

    begin: np.ndarray  # [2, max lanes]
    end: np.ndarray  # [2, max lanes]

    @classmethod
    def full(cls, n_lanes: tuple[int, int]) -> "LaneExtents":
        """Every lane over the whole road."""
        width = max(n_lanes)
        begin = np.full((2, width), np.nan)
        end = np.full((2, width), np.nan)
        for c, n in enumerate(n_lanes):
            begin[c, :n], end[c, :n] = -np.inf, np.inf
        return cls(begin, end)

    def _lookup(self, direction, lane):
        c = np.asarray(direction) - 1
        k = np.asarray(lane)
        ok = (c >= 0) & (c <= 1) & (k >= 0) & (k < self.begin.shape[1])
        cc, kk = np.where(ok, c, 0), np.where(ok, k, 0)
        return ok, self.begin[cc, kk], self.end[cc, kk]

    def lane_exists(self, direction, lane, s) -> np.ndarray:
        """Whether lane ``lane`` (from the right) of carriageway ``direction`` (highD
        drivingDirection 1/2) exists at road-frame position ``s`` [m]. Arrays broadcast;
        a lane index outside the carriageway (e.g. -1, the right neighbour of lane 0) is
        False."""
        ok, b, e = self._lookup(direction, lane)
        s = np.asarray(s, dtype=np.float64)
        with np.errstate(invalid="ignore"):
            return ok & (s >= b) & (s <= e)

    def lane_end_s(self, direction, lane) -> np.ndarray:
        """s [m] where the lane ends in the direction of travel (``+inf``: it runs beyond
        the road's end; NaN: no such lane). ``lane_end_s(...) - s`` is the distance a
        vehicle at ``s`` has left on its lane (negative once past its end)."""
        ok, _, e = self._lookup(direction, lane)
        return np.where(ok, e, np.nan)

    def lane_begin_s(self, direction, lane) -> np.ndarray:
        """s [m] where the lane begins (``-inf``: before the road's start)."""
        ok, b, _ = self._lookup(direction, lane)
        return np.where(ok, b, np.nan)

    def is_full(self) -> bool:
        """Whether every lane runs the whole road (the network needs one edge per carriageway)."""
        known = ~np.isnan(self.begin)
        return bool(np.all(np.isneginf(self.begin[known])) and np.all(np.isposinf(self.end[known])))

    def partial(self, direction: int) -> tuple[float, float] | None:
        """(begin, end) s of the carriageway's outer lane if it does not run the full road."""
        b, e = float(self.begin[direction - 1, 0]), float(self.end[direction - 1, 0])
        return None if (np.isneginf(b) and np.isposinf(e)) else (b, e)

    def to_lists(self, direction: int, n_lanes: int) -> list[list[float | None]]:
        """[[begin, end], ...] per lane for JSON (None for an open end)."""
        def val(v):
            return None if not np.isfinite(v) else round(float(v), 3)
        c = direction - 1
        return [[val(self.begin[c, k]), val(self.end[c, k])] for k in range(n_lanes)]

    @classmethod
    def from_edges(cls, edges) -> "LaneExtents":
        """From the edges of a network's carriageways: ``(direction, s_from, s_to,
        lane_offset, n_lanes)`` each (ramps left out). A lane exists over the edges that
        carry it; where it reaches the first edge's start or the last edge's end it runs on
        beyond the road (``-inf`` / ``+inf``). (A lane is taken to exist from its first to
        its last edge: lanes that end and begin again are not built here.)"""
        edges = list(edges)
        width = max(off + n for _, _, _, off, n in edges)
        begin = np.full((2, width), np.nan)
        end = np.full((2, width), np.nan)
        for d in (1, 2):
            mine = [e for e in edges if e[0] == d]
            if not mine:
                continue
            start, stop = min(e[1] for e in mine), max(e[2] for e in mine)
            for k in range(width):
                on = [e for e in mine if e[3] <= k < e[3] + e[4]]
                if on:
                    b, e_ = min(e[1] for e in on), max(e[2] for e in on)
                    begin[d - 1, k] = -np.inf if b <= start else b
                    end[d - 1, k] = np.inf if e_ >= stop else e_
        return cls(begin, end)

    @classmethod
    def from_lists(cls, per_direction: dict[int, list]) -> "LaneExtents":
        width = max(len(v) for v in per_direction.values())
        begin = np.full((2, width), np.nan)
        end = np.full((2, width), np.nan)
        for d, lanes in per_direction.items():
            for k, (b, e) in enumerate(lanes):
                begin[d - 1, k] = -np.inf if b is None else float(b)
                end[d - 1, k] = np.inf if e is None else float(e)
        return cls(begin, end)


def observed_extent(x_centre: np.ndarray, track: np.ndarray, x_min: float, x_max: float,
                    direction: int) -> tuple[float, float] | None:
    """The rule (module docstring) for one lane from its rows' centre x and track ids:
    image x (begin, end) in the direction of travel, ``±inf`` for an open end, or None
    when the lane runs the full length."""
    if len(np.unique(track)) < MIN_TRACKS:
        return None
    lo, hi = float(np.min(x_centre)), float(np.max(x_centre))
    open_lo = lo - x_min <= OPEN_END
    open_hi = x_max - hi <= OPEN_END
    if open_lo and open_hi:
        return None
    lo = -np.inf if open_lo else max(lo - MARGIN, x_min)
    hi = np.inf if open_hi else min(hi + MARGIN, x_max)
    # in the direction of travel: direction 1 runs towards -x
    return (hi, lo) if direction == 1 else (lo, hi)


def lane_extents(road, tracks) -> LaneExtents:
    """Apply the rule to a recording: ``road`` (its :class:`~highd_import.roadframe.RoadGeometry`
    with the section's x extent) and ``tracks`` (highD's columns x, width, id, laneId).
    Returns the extents in the road frame."""
    x = tracks["x"].to_numpy() + 0.5 * tracks["width"].to_numpy()
    tid = tracks["id"].to_numpy()
    lane_id = tracks["laneId"].to_numpy()
    ext = LaneExtents.full((road.upper.n_lanes, road.lower.n_lanes))
    begin, end = ext.begin.copy(), ext.end.copy()
    for cw in (road.upper, road.lower):
        outer = cw.lane_ids[0]
        rows = lane_id == outer
        if not rows.any():
            continue
        found = observed_extent(x[rows], tid[rows], road.x_min, road.x_max, cw.direction)
        if found is None:
            continue
        s = [float(road.s_of_x(np.array([cw.direction]), np.array([v]))[0]) if np.isfinite(v) else None
             for v in found]
        # an open end in x is open in s too, upstream (-inf) or downstream (+inf)
        begin[cw.direction - 1, 0] = -np.inf if s[0] is None else s[0]
        end[cw.direction - 1, 0] = np.inf if s[1] is None else s[1]
    return LaneExtents(begin, end)
