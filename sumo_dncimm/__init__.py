"""sumo-dncimm: early lane-change intention recognition (DNC-IMM) inside SUMO.

``from sumo_dncimm import DNCIMMListener`` gives the step hook for your own SUMO script.
"""
from .common.version import __version__  # noqa: F401 (the package's version)


def __getattr__(name):  # lazy: importing the package stays cheap (no torch, no libsumo)
    if name == "DNCIMMListener":
        from .cosim.hook import DNCIMMListener

        return DNCIMMListener
    raise AttributeError(name)
