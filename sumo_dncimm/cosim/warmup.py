"""The hook's step once on a stand-in road before the first real step, so that the
compiled kernels are loaded when the hook is made and not inside SUMO's first step.

numba loads each kernel's machine code from its cache on the kernel's first call in a
process (and imports its own registries then): about 0.6-0.9 s in the first step of a
run (measured: the highD-size replay's first step 572 ms, the next ones 0.3-1 ms), a
stall a real-time coupling notices and a replay's hook time pays. Here the same code
path (the source's read, the predictor's step, the parameter writer) runs on a road of
its own with one car, through objects of its own: nothing of the run's state is touched.
"""
from __future__ import annotations

from ..predictor import OnlinePredictor
from ..sources.sumo import SumoWorld
from .vehicles import VehicleWriter


class _Road:
    """The few libsumo calls of a step, on one 3-lane edge ``w`` with one car."""

    def __init__(self):
        self.vehicle, self.edge, self.lane = _Vehicles(), _Edges(), _Lanes()


class _Vehicles:
    def getIDList(self):
        return ("warm-up",)

    def getLaneID(self, vid):
        return "w_1"

    def getLateralLanePosition(self, vid):
        return 0.1

    def getLanePosition(self, vid):
        return 100.0

    def getSpeed(self, vid):
        return 30.0

    def getRoute(self, vid):
        return ("w",)

    def getLength(self, vid):
        return 4.5

    def getWidth(self, vid):
        return 1.8

    def getMinGap(self, vid):
        return 2.5

    def getVehicleClass(self, vid):
        return "passenger"

    def setParameter(self, vid, key, value):
        pass

    def setColor(self, vid, colour):
        pass


class _Edges:
    def getLaneNumber(self, edge):
        return 3

    def getParameter(self, edge, key):
        return ""


class _Lanes:
    def getWidth(self, lane):
        return 3.75

    def getLength(self, lane):
        return 1000.0


def warm_up(model, horizons, headline: int, parameters: str, colour: bool, threads: int) -> None:
    """Two steps of one car through a source, predictor and writer of their own."""
    road = _Road()
    world = SumoWorld(road)
    predictor = OnlinePredictor(model, horizons, threads)
    writer = VehicleWriter(road, horizons, headline, parameters, colour)
    for k in range(2):
        ids, snap, nb, faults = world.read(k * 0.04)
        res = predictor.step(snap, nb, faults)
        writer.write(ids, res.slots, res.entering, res.output, res.fault)
