"""sumo-dncimm: early lane-change intention recognition (DNC-IMM) inside SUMO.

``from sumo_dncimm import DNCIMMListener`` gives the step hook for your own SUMO script,
``stop_on_signals`` a clean end of it on SIGTERM / SIGINT.
"""
import os as _os

# Torch's OpenMP threads spin while they wait for work; with another process on the other
# core two training threads then ran 10-20x slower than one (a batch 1.9-4.4 s against
# 0.25 s, measured here). PASSIVE makes them sleep instead (0.16-0.20 s with two threads).
# Read when torch loads, so it only takes effect where this package is imported first (the
# command line, reproduce's and batch's workers); a value you set yourself is kept.
_os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")

from .common.version import __version__  # noqa: E402,F401 (the package's version)


def __getattr__(name):  # lazy: importing the package stays cheap (no torch, no libsumo)
    if name == "DNCIMMListener":
        from .cosim.hook import DNCIMMListener

        return DNCIMMListener
    if name == "stop_on_signals":
        from .cosim.signals import stop_on_signals

        return stop_on_signals
    if name == "decision_rule":  # the hook's decision=: another operating point of dncimm.intention
        from .model.decision import decision_rule

        return decision_rule
    raise AttributeError(name)
