"""sumo-dncimm: early lane-change intention recognition (DNC-IMM) inside SUMO.

``from sumo_dncimm import DNCIMMListener`` gives the step hook for your own SUMO script,
``stop_on_signals`` a clean end of it on SIGTERM / SIGINT.
"""
from .common.version import __version__  # noqa: F401 (the package's version)


def __getattr__(name):  # lazy: importing the package stays cheap (no torch, no libsumo)
    if name == "DNCIMMListener":
        from .cosim.hook import DNCIMMListener

        return DNCIMMListener
    if name == "stop_on_signals":
        from .cosim.signals import stop_on_signals

        return stop_on_signals
    raise AttributeError(name)
