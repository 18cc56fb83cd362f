"""libsumo's C functions behind its Python wrappers, for the per-vehicle calls of a step.

Every libsumo call such as ``libsumo.vehicle.getSpeed(vid)`` is a Python staticmethod
whose whole body is ``return _libsumo.vehicle_getSpeed(vid)``. Called once per vehicle
and value every step, that Python frame is about a third of the call's cost (measured:
300 vehicles, four getters, 316 us -> 230 us of CPU per step with the C functions through
``map``). :func:`native` returns the C function where ``domain.name`` is libsumo's own
wrapper, and the attribute itself otherwise (TraCI, a test's fake, a wrapper that
overrides the method): the same call, the same result.
"""
from __future__ import annotations

import sys


def native(domain, name: str):
    """``domain.name`` (e.g. ``conn.vehicle``, ``"getSpeed"``), or the libsumo C function
    it wraps when it is libsumo's own staticmethod."""
    fn = getattr(domain, name)
    module = sys.modules.get(getattr(fn, "__module__", None) or "")
    lib = getattr(module, "_libsumo", None)
    qualname = getattr(fn, "__qualname__", "")
    if lib is None or not getattr(module, "__name__", "").startswith("libsumo") or "." not in qualname:
        return fn
    cls, _, meth = qualname.rpartition(".")
    target = getattr(lib, f"{cls}_{meth}", None)
    return target if target is not None and meth == name else fn
