"""The hook loads its compiled kernels when it is made (cosim/warmup.py): in a fresh
process, its steps in a real SUMO load no compiled code, and the stand-in road of the
warm-up touches nothing of the run (no call on the connection)."""
from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

NET = Path(__file__).resolve().parents[2] / "networks" / "highway2x2" / "highway2x2.net.xml"

SCRIPT = r"""
import json, sys
import libsumo
from numba.core.dispatcher import Dispatcher
from sumo_dncimm.cosim.hook import DNCIMMListener

def loaded():
    # every compiled kernel of the package and the overloads it has loaded so far
    out = {}
    for name, mod in list(sys.modules.items()):
        if name.startswith("sumo_dncimm"):
            for attr, obj in vars(mod).items():
                if isinstance(obj, Dispatcher):
                    out[f"{name}.{attr}"] = len(obj.overloads)
    return out

libsumo.start(["sumo", "-n", sys.argv[1], "-r", sys.argv[2], "--step-length", "0.04", "--no-step-log", "true",
               "--no-warnings", "true"])
for _ in range(20):
    libsumo.simulationStep()
hook = DNCIMMListener(None)
before = loaded()
libsumo.addStepListener(hook)
for _ in range(10):
    libsumo.simulationStep()
after = loaded()
print("RESULT " + json.dumps({"before": before, "after": after, "steps": hook.steps,
                              "vehicles": hook.vehicle_steps}))
hook.close()
libsumo.close()
"""


def test_the_hooks_steps_load_no_compiled_code(tmp_path):
    routes = tmp_path / "r.rou.xml"
    routes.write_text("""<routes>
  <vType id="car" maxSpeedLat="0.8"/>
  <route id="r2" edges="d2"/>
  <flow id="f" type="car" route="r2" begin="0" end="10" vehsPerHour="3600" departLane="free" departSpeed="max"/>
</routes>""")
    proc = subprocess.run([sys.executable, "-c", SCRIPT, str(NET), str(routes)], capture_output=True, text=True,
                          timeout=300)
    line = next((x for x in proc.stdout.splitlines() if x.startswith("RESULT ")), None)
    assert line, proc.stderr[-3000:]
    r = json.loads(line[7:])
    assert r["steps"] == 10 and r["vehicles"] > 0
    loaded_in_steps = {k: v - r["before"].get(k, 0) for k, v in r["after"].items() if v != r["before"].get(k, 0)}
    assert not loaded_in_steps  # each would be a load (0.05-0.3 s) inside a SUMO step
    assert sum(r["before"].values()) >= 8  # the kernels of read, features, bank, decision, writer


def test_the_warm_up_leaves_the_run_alone():
    """The hook made on a SUMO with cars: none of them carries a parameter, the hook has
    seen nobody, and its first step is its first (keys from 1, every car entering)."""
    from fake_sumo import Car, FakeSumo
    from sumo_dncimm.cosim.hook import DNCIMMListener

    sumo = FakeSumo()
    sumo.cars.update({f"c{k}": Car(s=100.0 + 40 * k, d=1.875 + 3.75 * (k % 2), speed=30.0) for k in range(4)})
    hook = DNCIMMListener(None, conn=sumo, colour=True)
    assert all(not car.params for car in sumo.cars.values())
    assert hook.steps == 0 and hook.world.cached_vehicles == 0 and len(hook.predictor.slots) == 0
    assert len(hook.predictor.bank) == 0
    out = hook.update()
    assert out.keys.tolist() == [1, 2, 3, 4]
    assert all(car.params["dncimm.intention"] == "LK" for car in sumo.cars.values())
