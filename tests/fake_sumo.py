"""A stand-in for libsumo in unit tests: vehicles on one straight 3-lane edge, driven by
the test, read and written through the calls the hook makes. No SUMO runs.

Faults as SUMO shows them: a car with ``lane=""`` is off the road (SUMO's invalid value
for its positions), one with another lane id is on an edge this network does not have
(reading that edge raises, as libsumo does), ``FakeSumo.remove`` takes a car out as
``vehicle.remove`` does between steps; a car driving past the edge's end arrives."""
from __future__ import annotations

from dataclasses import dataclass, field

LANE_WIDTH = 3.75  # [m]
EDGE_LENGTH = 2000.0  # [m]
INVALID = -1073741824.0  # what SUMO reports for the position of a vehicle off the road


class FakeTraCIException(Exception):
    pass


@dataclass
class Car:
    s: float  # [m] front bumper along the edge (what getLanePosition reports)
    d: float  # [m] centre from the edge's right side
    speed: float = 30.0  # [m/s]
    length: float = 4.5
    width: float = 1.9
    vclass: str = "passenger"
    params: dict = field(default_factory=dict)
    colour: tuple | None = None
    lane: str | None = None  # None: the lane its d is in; "" off the road; else that lane id


class _Vehicle:
    def __init__(self, world: "FakeSumo"):
        self.w = world

    def getIDList(self):
        return list(self.w.cars)

    def getLength(self, v):
        return self.w.cars[v].length

    def getWidth(self, v):
        return self.w.cars[v].width

    def getVehicleClass(self, v):
        return self.w.cars[v].vclass

    def getMinGap(self, v):
        return 2.5

    def getLaneID(self, v):
        car = self.w.cars[v]
        return f"e_{self.w.lane_of(v)}" if car.lane is None else car.lane

    def getLateralLanePosition(self, v):
        if self.w.cars[v].lane == "":
            return INVALID
        return self.w.cars[v].d - (self.w.lane_of(v) + 0.5) * LANE_WIDTH

    def getLanePosition(self, v):
        return INVALID if self.w.cars[v].lane == "" else self.w.cars[v].s

    def getRoute(self, v):
        return ("e",)

    def getSpeed(self, v):
        return self.w.cars[v].speed

    def setParameter(self, v, key, value):
        self.w.cars[v].params[key] = value

    def getParameter(self, v, key):
        return self.w.cars[v].params.get(key, "")

    def setColor(self, v, colour):
        self.w.cars[v].colour = tuple(colour)


class _Simulation:
    def __init__(self, world: "FakeSumo"):
        self.w = world

    def getTime(self):
        return self.w.time

    def getStartingTeleportIDList(self):
        return []

    def getCollidingVehiclesNumber(self):
        return 0

    def getArrivedIDList(self):
        return tuple(self.w.arrived)


class _Edge:
    def getLaneNumber(self, edge):
        if edge != "e":
            raise FakeTraCIException(f"Edge '{edge}' is not known")
        return 3

    def getParameter(self, edge, key):  # one edge per carriageway: no chain parameters
        return ""


class _Lane:
    def getWidth(self, lane):
        if not lane.startswith("e_"):
            raise FakeTraCIException(f"Lane '{lane}' is not known")
        return LANE_WIDTH

    def getLength(self, lane):
        if not lane.startswith("e_"):
            raise FakeTraCIException(f"Lane '{lane}' is not known")
        return EDGE_LENGTH


class FakeSumo:
    """``conn`` for :class:`~sumo_dncimm.DNCIMMListener`; ``step()`` moves every car on by
    one 40 ms step (``lateral[vid]`` [m/s] moves it sideways) and calls the hook."""

    __name__ = "fake_sumo"
    TraCIException = FakeTraCIException

    def __init__(self):
        self.cars: dict[str, Car] = {}
        self.lateral: dict[str, float] = {}
        self.arrived: list[str] = []  # this step's
        self.time = 0.0
        self.vehicle, self.simulation, self.edge, self.lane = _Vehicle(self), _Simulation(self), _Edge(), _Lane()

    def lane_of(self, v) -> int:
        return min(max(int(self.cars[v].d // LANE_WIDTH), 0), 2)

    def getVersion(self):
        return (21, "SUMO fake")

    def remove(self, vid: str) -> None:
        """``vehicle.remove`` between steps: gone now, and (as in SUMO) listed as arrived
        only until the next step begins, so the hook never sees it there."""
        del self.cars[vid]
        self.arrived.append(vid)

    def step(self, hook, dt: float = 0.04) -> None:
        self.time += dt
        self.arrived = []
        for v, car in list(self.cars.items()):
            car.s += car.speed * dt
            car.d += self.lateral.get(v, 0.0) * dt
            if car.s > EDGE_LENGTH:  # drove off the end of its route
                del self.cars[v]
                self.arrived.append(v)
        hook.update()
