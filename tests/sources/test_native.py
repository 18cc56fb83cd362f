"""libsumo's C functions behind its wrappers (common/native.py): found only where the
method is libsumo's own, and a step read and written through them is the same as
through the wrappers, in a real SUMO."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import traci

from sumo_dncimm.common.native import native
from sumo_dncimm.cosim.vehicles import VehicleWriter
from sumo_dncimm.model.bank import BankOutput
from sumo_dncimm.sources.sumo import SumoWorld

NET = Path(__file__).resolve().parents[2] / "networks" / "highway2x2" / "highway2x2.net.xml"
STEP_CALLS = ("getIDList", "getLaneID", "getLateralLanePosition", "getLanePosition", "getSpeed", "setParameter")


class _Wrapped:
    """A vehicle domain that forwards everything but overrides one getter (as a user's
    or a test's wrapper does): that one must stay the override."""

    def __init__(self, domain):
        self._domain = domain

    def getSpeed(self, vid):
        return -1.0

    def __getattr__(self, name):
        return getattr(self._domain, name)


class _Python:
    """libsumo with every vehicle call through a Python method (native finds none)."""

    __name__ = "libsumo (through Python)"

    def __init__(self, module):
        self._module = module
        self.vehicle = type("V", (), {n: staticmethod(lambda *a, _n=n: getattr(module.vehicle, _n)(*a))
                                      for n in STEP_CALLS + ("getRoute", "getLength", "getWidth",
                                                             "getVehicleClass", "getMinGap", "getParameter")})

    def __getattr__(self, name):
        return getattr(self._module, name)


def test_native_only_for_libsumos_own_methods():
    import libsumo
    from libsumo import libsumo as wrappers

    for name in STEP_CALLS:
        assert native(libsumo.vehicle, name) is getattr(wrappers._libsumo, f"vehicle_{name}"), name
    assert native(libsumo.lane, "getWidth") is wrappers._libsumo.lane_getWidth
    wrapped = _Wrapped(libsumo.vehicle)
    assert native(wrapped, "getSpeed") == wrapped.getSpeed  # the override, not libsumo's
    assert native(wrapped, "getLaneID") is wrappers._libsumo.vehicle_getLaneID  # forwarded: libsumo's own
    assert native(traci.vehicle, "getSpeed") == traci.vehicle.getSpeed  # TraCI: its method

    class Fake:
        def getSpeed(self, vid):
            return 1.0

    fake = Fake()
    assert native(fake, "getSpeed") == fake.getSpeed


def _routes(path: Path) -> Path:
    path.write_text("""<routes>
  <vType id="car" maxSpeedLat="0.8" speedFactor="normc(1.1,0.1,0.8,1.3)"/>
  <vType id="slow" vClass="truck" maxSpeed="22" length="12"/>
  <route id="r2" edges="d2"/><route id="r1" edges="d1"/>
  <flow id="fast" type="car" route="r2" begin="0" end="40" vehsPerHour="2400" departLane="free" departSpeed="max"/>
  <flow id="trucks" type="slow" route="r2" begin="0" end="40" vehsPerHour="600" departLane="0" departSpeed="max"/>
  <flow id="up" type="car" route="r1" begin="0" end="40" vehsPerHour="1200" departLane="free" departSpeed="max"/>
</routes>""")
    return path


def test_a_step_through_the_c_functions_equals_one_through_the_wrappers(tmp_path):
    import libsumo

    libsumo.start(["sumo", "-n", str(NET), "-r", str(_routes(tmp_path / "r.rou.xml")), "--step-length", "0.04",
                   "--no-step-log", "true", "--no-warnings", "true"])
    try:
        slow = _Python(libsumo)
        assert native(slow.vehicle, "getSpeed") is not libsumo.libsumo._libsumo.vehicle_getSpeed
        fast_world, slow_world = SumoWorld(libsumo), SumoWorld(slow)
        writer = VehicleWriter(libsumo, (1, 2, 3), 1)
        rng = np.random.default_rng(0)
        seen = 0
        for step in range(300):
            libsumo.simulationStep()
            ids_f, snap_f, _, f_f = fast_world.read(step * 0.04)
            ids_s, snap_s, _, f_s = slow_world.read(step * 0.04)
            assert ids_f == ids_s and fast_world.lane_ids == slow_world.lane_ids
            np.testing.assert_array_equal(f_f, f_s)
            for name in snap_s.__dataclass_fields__:
                np.testing.assert_array_equal(getattr(snap_f, name), getattr(snap_s, name), err_msg=name)
            seen += len(ids_f)
            if ids_f and step % 50 == 0:  # parameters through the C function land on the vehicles
                n = len(ids_f)
                p = rng.dirichlet([1.0, 1.0, 1.0], (n, 3)).astype(np.float32)
                out = BankOutput(snap_f.key, np.log(p), np.zeros((n, 3, 3, 3), np.float32),
                                 np.zeros((n, 3, 3), np.float32))
                writer.write(ids_f, np.arange(n), np.ones(n, bool), out)
                for i in (0, n - 1):
                    assert libsumo.vehicle.getParameter(ids_f[i], "dncimm.h1.pLCL") == f"{p[i, 0, 1]:.3f}"
                    assert libsumo.vehicle.getParameter(ids_f[i], "dncimm.intention") == \
                        ("LK", "LCL", "LCR")[int(p[i, 1].argmax())]
        assert seen > 2000 and snap_f.truck.any()
    finally:
        libsumo.close()
