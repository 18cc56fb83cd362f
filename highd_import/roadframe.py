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

# Section geometry and the SUMO edge that carries it.
LEAD_IN = 300.0  # [m] road before the recorded section: vehicles enter there
LEAD_OUT = 100.0  # [m] road after the recorded section: vehicles leave there
EDGE_IDS = {1: "d1", 2: "d2"}  # one SUMO edge per carriageway (ids must not contain '_')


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
        def cw(c: Carriageway) -> dict:
            return {"direction": c.direction, "edge": c.edge_id, "markings_y": c.markings.tolist(),
                    "lane_ids": list(c.lane_ids), "lane_widths": c.widths.tolist(),
                    "lane_centres_d": c.centres.tolist(), "boundaries_d": c.boundaries.tolist(),
                    "edge_start_x": self.edge_start_x(c.direction),
                    "travel": "-x" if c.direction == 1 else "+x"}
        return {"x_min": self.x_min, "x_max": self.x_max, "lead_in": self.lead_in,
                "lead_out": self.lead_out, "edge_length": self.edge_length,
                "carriageways": [cw(self.upper), cw(self.lower)]}

    @classmethod
    def from_dict(cls, data: dict) -> "RoadGeometry":
        cws = {c["direction"]: c for c in data["carriageways"]}
        return cls.from_markings(cws[1]["markings_y"], cws[2]["markings_y"], data["x_min"],
                                 data["x_max"], data["lead_in"], data["lead_out"])
