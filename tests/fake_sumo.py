"""A stand-in for libsumo in unit tests: vehicles on one straight 3-lane edge, driven by
the test, read and written through the calls the hook makes. No SUMO runs."""
from __future__ import annotations

from dataclasses import dataclass, field

LANE_WIDTH = 3.75  # [m]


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
        return f"e_{self.w.lane_of(v)}"

    def getLateralLanePosition(self, v):
        return self.w.cars[v].d - (self.w.lane_of(v) + 0.5) * LANE_WIDTH

    def getLanePosition(self, v):
        return self.w.cars[v].s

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


class _Edge:
    def getLaneNumber(self, edge):
        return 3

    def getParameter(self, edge, key):  # one edge per carriageway: no chain parameters
        return ""


class _Lane:
    def getWidth(self, lane):
        return LANE_WIDTH


class FakeSumo:
    """``conn`` for :class:`~sumo_dncimm.DNCIMMListener`; ``step()`` moves every car on by
    one 40 ms step (``lateral[vid]`` [m/s] moves it sideways) and calls the hook."""

    __name__ = "fake_sumo"

    def __init__(self):
        self.cars: dict[str, Car] = {}
        self.lateral: dict[str, float] = {}
        self.time = 0.0
        self.vehicle, self.simulation, self.edge, self.lane = _Vehicle(self), _Simulation(self), _Edge(), _Lane()

    def lane_of(self, v) -> int:
        return min(max(int(self.cars[v].d // LANE_WIDTH), 0), 2)

    def getVersion(self):
        return (21, "SUMO fake")

    def step(self, hook, dt: float = 0.04) -> None:
        self.time += dt
        for v, car in self.cars.items():
            car.s += car.speed * dt
            car.d += self.lateral.get(v, 0.0) * dt
        hook.update()
