"""The road frame of each carriageway, from highD's lane markings.

highD's image frame has x to the right and y downwards. Each carriageway gets its own
road frame:

* ``s`` [m] along its direction of travel, measured from the start of its SUMO edge
  (the lead-in starts it), so the same number comes out of a recording and of SUMO;
* ``d`` [m] lateral, **positive to the driver's left**, zero on the carriageway's
  outer (right-hand) edge marking, continuous across lanes;
* ``lane`` the lane index counted from the rightmost lane (0), as SUMO counts.

drivingDirection 1 is the upper carriageway moving towards -x: the driver's left is +y
and its rightmost lane is the top one. drivingDirection 2 is the lower carriageway
moving towards +x: the driver's left is -y and its rightmost lane is the bottom one.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .lanes import LaneExtents

# Section geometry and the SUMO edge that carries it.
LEAD_IN = 300.0  # [m] road before the recorded section: vehicles enter there
LEAD_OUT = 100.0  # [m] road after the recorded section: vehicles leave there
EDGE_IDS = {1: "d1", 2: "d2"}  # one SUMO edge per carriageway (ids must not contain '_')
SEGMENT_SUFFIXES = "abcdefgh"  # edges of a carriageway split where its outer lane begins / ends


@dataclass(frozen=True)
class Segment:
    """One SUMO edge of a carriageway: s in [s_from, s_to); its lane index k is the
    carriageway's lane k + lane_offset (the outer lane is missing where offset is 1)."""

    edge: str
    direction: int
    s_from: float
    s_to: float
    lane_offset: int
    n_lanes: int


@dataclass(frozen=True)
class Carriageway:
    """One direction of the road.

    ``markings`` are the image y values of its lane markings, increasing (first and
    last are its edges). ``lane_ids[k]`` is highD's laneId of lane k counted from the
    right; ``widths[k]`` its width and ``centres[k]`` its centre d.
    """

    direction: int
    markings: np.ndarray
    first_lane_id: int  # highD laneId of the top lane of this carriageway

    @property
    def n_lanes(self) -> int:
        return len(self.markings) - 1

    @property
    def edge_id(self) -> str:
        return EDGE_IDS[self.direction]

    @property
    def outer_y(self) -> float:
        """Image y of the carriageway's right-hand (outer) edge marking: d = 0 there."""
        return float(self.markings[0] if self.direction == 1 else self.markings[-1])

    @property
    def median_y(self) -> float:
        """Image y of the marking next to the median (the driver's leftmost)."""
        return float(self.markings[-1] if self.direction == 1 else self.markings[0])

    @property
    def boundaries(self) -> np.ndarray:
        """d of the lane boundaries from the right edge (0) to the left edge, increasing."""
        if self.direction == 1:
            return self.markings - self.markings[0]
        return (self.markings[-1] - self.markings)[::-1].copy()

    @property
    def widths(self) -> np.ndarray:
        return np.diff(self.boundaries)

    @property
    def centres(self) -> np.ndarray:
        b = self.boundaries
        return 0.5 * (b[1:] + b[:-1])

    @property
    def lane_ids(self) -> tuple[int, ...]:
        """highD laneIds of lanes 0 (rightmost) .. n-1."""
        top_to_bottom = list(range(self.first_lane_id, self.first_lane_id + self.n_lanes))
        return tuple(top_to_bottom if self.direction == 1 else top_to_bottom[::-1])

    def d_of_y(self, y: np.ndarray) -> np.ndarray:
        """Lateral position d of image y (positive to the driver's left)."""
        return (y - self.markings[0]) if self.direction == 1 else (self.markings[-1] - y)

    def y_of_d(self, d: np.ndarray) -> np.ndarray:
        return (d + self.markings[0]) if self.direction == 1 else (self.markings[-1] - d)

    def lane_of_laneid(self, lane_id: np.ndarray) -> np.ndarray:
        """Lane index from the right of highD laneIds on this carriageway."""
        k_top = lane_id - self.first_lane_id
        return k_top if self.direction == 1 else (self.n_lanes - 1 - k_top)

    def lane_of_d(self, d: np.ndarray) -> np.ndarray:
        """Lane index containing lateral position d (clipped to the carriageway)."""
        k = np.searchsorted(self.boundaries, d, side="right") - 1
        return np.clip(k, 0, self.n_lanes - 1)


@dataclass(frozen=True)
class RoadGeometry:
    """Both carriageways of a recording plus the x extent of the section."""

    upper: Carriageway
    lower: Carriageway
    x_min: float = 0.0  # [m] image x of the section's start
    x_max: float = 420.0  # [m] image x of the section's end
    lead_in: float = LEAD_IN
    lead_out: float = LEAD_OUT
    extra: dict = field(default_factory=dict, compare=False)
    lanes: LaneExtents | None = None  # where each lane exists (None: every lane everywhere)

    @classmethod
    def from_markings(cls, upper_markings, lower_markings, x_min: float = 0.0,
                      x_max: float = 420.0, lead_in: float = LEAD_IN,
                      lead_out: float = LEAD_OUT) -> "RoadGeometry":
        upper = np.asarray(upper_markings, dtype=np.float64)
        lower = np.asarray(lower_markings, dtype=np.float64)
        n_upper = len(upper) - 1
        # laneId: 1 above the road, 2..n+1 upper lanes, n+2 median, then the lower lanes.
        return cls(Carriageway(1, upper, 2), Carriageway(2, lower, n_upper + 3),
                   float(x_min), float(x_max), float(lead_in), float(lead_out))

    def with_section(self, x_min: float, x_max: float) -> "RoadGeometry":
        return RoadGeometry(self.upper, self.lower, float(x_min), float(x_max), self.lead_in,
                            self.lead_out)

    def with_lanes(self, lanes: LaneExtents) -> "RoadGeometry":
        """The same road with lane extents (see :mod:`highd_import.lanes`)."""
        return RoadGeometry(self.upper, self.lower, self.x_min, self.x_max, self.lead_in,
                            self.lead_out, lanes=lanes)

    @property
    def lane_extents(self) -> LaneExtents:
        return self.lanes if self.lanes is not None else \
            LaneExtents.full((self.upper.n_lanes, self.lower.n_lanes))

    def lane_exists(self, direction, lane, s) -> np.ndarray:
        """Whether lane ``lane`` (from the right) of carriageway ``direction`` exists at
        road-frame ``s`` [m]; vectorised (see :meth:`LaneExtents.lane_exists`)."""
        return self.lane_extents.lane_exists(direction, lane, s)

    def lane_end_s(self, direction, lane) -> np.ndarray:
        """s [m] where the lane ends (``+inf``: it does not end on this road); vectorised."""
        return self.lane_extents.lane_end_s(direction, lane)

    def segments(self, direction: int) -> list[Segment]:
        """The SUMO edges of a carriageway in the direction of travel: one edge, or three
        where its outer lane begins and ends inside the road (two if one end is open)."""
        cw = self.carriageway(direction)
        partial = self.lane_extents.partial(direction)
        if partial is None:
            return [Segment(cw.edge_id, direction, 0.0, self.edge_length, 0, cw.n_lanes)]
        begin, end = partial
        cuts = [(0.0, 0 if np.isneginf(begin) else 1)]
        if np.isfinite(begin):
            cuts.append((begin, 0))
        if np.isfinite(end):
            cuts.append((end, 1))
        out = []
        for k, (s0, off) in enumerate(cuts):
            s1 = cuts[k + 1][0] if k + 1 < len(cuts) else self.edge_length
            out.append(Segment(f"{cw.edge_id}{SEGMENT_SUFFIXES[k]}", direction, s0, s1, off,
                               cw.n_lanes - off))
        return out

    def edge_at(self, direction: np.ndarray, s: np.ndarray) -> np.ndarray:
        """SUMO edge id at road-frame ``s`` of each row's carriageway (vectorised)."""
        direction, s = np.asarray(direction), np.asarray(s, dtype=np.float64)
        out = np.empty(np.broadcast(direction, s).shape, dtype=object)
        for d in (1, 2):
            segs = self.segments(d)
            starts = np.array([g.s_from for g in segs[1:]])
            k = np.searchsorted(starts, s, side="right")
            ids = np.array([g.edge for g in segs], dtype=object)
            out = np.where(direction == d, ids[k], out)
        return out

    def carriageway(self, direction: int) -> Carriageway:
        return self.upper if direction == 1 else self.lower

    @property
    def edge_length(self) -> float:
        return self.lead_in + (self.x_max - self.x_min) + self.lead_out

    def edge_start_x(self, direction: int) -> float:
        """Image x where the carriageway's SUMO edge starts (s = 0)."""
        return self.x_min - self.lead_in if direction == 2 else self.x_max + self.lead_in

    def s_of_x(self, direction: np.ndarray, x: np.ndarray) -> np.ndarray:
        """Longitudinal road coordinate s of image x, along each row's direction."""
        forward = np.asarray(direction) == 2
        return np.where(forward, x - self.edge_start_x(2), self.edge_start_x(1) - x)

    def x_of_s(self, direction: np.ndarray, s: np.ndarray) -> np.ndarray:
        forward = np.asarray(direction) == 2
        return np.where(forward, s + self.edge_start_x(2), self.edge_start_x(1) - s)

    def d_of_y(self, direction: np.ndarray, y: np.ndarray) -> np.ndarray:
        direction = np.asarray(direction)
        return np.where(direction == 1, self.upper.d_of_y(y), self.lower.d_of_y(y))

    def lane_id_valid(self, direction: np.ndarray, lane_id: np.ndarray) -> np.ndarray:
        up = (lane_id >= self.upper.first_lane_id) & \
             (lane_id < self.upper.first_lane_id + self.upper.n_lanes)
        lo = (lane_id >= self.lower.first_lane_id) & \
             (lane_id < self.lower.first_lane_id + self.lower.n_lanes)
        return np.where(direction == 1, up, lo)

    def lane_of_laneid(self, direction: np.ndarray, lane_id: np.ndarray) -> np.ndarray:
        return np.where(direction == 1, self.upper.lane_of_laneid(lane_id),
                        self.lower.lane_of_laneid(lane_id))

    def to_dict(self) -> dict:
        """Plain-JSON description (road.json): what the plugin needs to know of the road."""
        ext = self.lane_extents

        def cw(c: Carriageway) -> dict:
            segs = self.segments(c.direction)
            return {"direction": c.direction, "edge": c.edge_id, "markings_y": c.markings.tolist(),
                    "lane_ids": list(c.lane_ids), "lane_widths": c.widths.tolist(),
                    "lane_centres_d": c.centres.tolist(), "boundaries_d": c.boundaries.tolist(),
                    "edge_start_x": self.edge_start_x(c.direction),
                    "travel": "-x" if c.direction == 1 else "+x",
                    # where each lane (from the right) exists: [begin s, end s], null = open
                    "lane_extents_s": ext.to_lists(c.direction, c.n_lanes),
                    "edges": [{"edge": g.edge, "s": [g.s_from, g.s_to], "lane_offset": g.lane_offset,
                               "lanes": g.n_lanes} for g in segs]}
        return {"x_min": self.x_min, "x_max": self.x_max, "lead_in": self.lead_in,
                "lead_out": self.lead_out, "edge_length": self.edge_length,
                "carriageways": [cw(self.upper), cw(self.lower)]}

    @classmethod
    def from_dict(cls, data: dict) -> "RoadGeometry":
        cws = {c["direction"]: c for c in data["carriageways"]}
        road = cls.from_markings(cws[1]["markings_y"], cws[2]["markings_y"], data["x_min"],
                                 data["x_max"], data["lead_in"], data["lead_out"])
        if all("lane_extents_s" in c for c in cws.values()):
            road = road.with_lanes(LaneExtents.from_lists({d: c["lane_extents_s"] for d, c in cws.items()}))
        return road
