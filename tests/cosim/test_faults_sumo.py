"""Faults in a real SUMO run with the hook in a user's own script: an off-road vehicle,
removals, arrivals, teleports, NaN in a vehicle's state, and SUMO's own neighbour search
with removals. Every other vehicle's posteriors stay finite and sum to 1, every step."""
from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from sumo_dncimm import settings

NET = Path(__file__).resolve().parents[2] / "networks" / "highway2x2" / "highway2x2.net.xml"
EDGE_LENGTH = 2320.0  # [m] of d1 and d2 in highway2x2


def _routes(path: Path, depart_pos: float = 0.0, end: float = 60.0) -> Path:
    path.write_text(f"""<routes>
  <vType id="car" maxSpeedLat="0.8" lcAccelLat="0.4" speedFactor="1.2"/>
  <vType id="slow" vClass="truck" maxSpeed="22" length="12"/>
  <route id="r2" edges="d2"/><route id="r1" edges="d1"/>
  <flow id="fast" type="car" route="r2" begin="0" end="{end}" vehsPerHour="1800" departLane="free" departSpeed="max" departPos="{depart_pos}"/>
  <flow id="trucks" type="slow" route="r2" begin="0" end="{end}" vehsPerHour="600" departLane="0" departSpeed="max" departPos="{depart_pos}"/>
  <flow id="up" type="car" route="r1" begin="0" end="{end}" vehsPerHour="900" departLane="free" departSpeed="max" departPos="{depart_pos}"/>
</routes>""")
    return path


def _start(routes: Path, *extra: str) -> None:
    import libsumo

    libsumo.start(["sumo", "-n", str(NET), "-r", str(routes), "--step-length", "0.04", "--no-step-log", "true",
                   "--no-warnings", "true", *extra])


class _Poisoned:
    """libsumo as the hook sees it, except that the vehicles in ``poison`` report a NaN
    lateral position (a NaN in a vehicle's state, as a broken coupling might deliver)."""

    __name__ = "libsumo (poisoned)"

    def __init__(self, module):
        self._module = module
        self.poison: set[str] = set()
        self.vehicle = _PoisonedVehicle(module.vehicle, self.poison)

    def __getattr__(self, name):
        return getattr(self._module, name)


class _PoisonedVehicle:
    def __init__(self, domain, poison):
        self._domain, self._poison = domain, poison

    def getLateralLanePosition(self, vid):
        return float("nan") if vid in self._poison else self._domain.getLateralLanePosition(vid)

    def __getattr__(self, name):
        return getattr(self._domain, name)


def _check_step(hook, left_out: set[str]) -> int:
    """Every vehicle not left out: finite posteriors summing to 1; returns how many."""
    ids, out = hook.latest
    bad = np.isin(np.asarray(ids, object), list(left_out))
    p = out.probs[~bad]
    assert np.isfinite(p).all(), [v for v, q in zip(np.asarray(ids)[~bad], p) if not np.isfinite(q).all()]
    np.testing.assert_allclose(p.sum(axis=-1), 1.0, atol=1e-5)
    assert np.isnan(out.probs[bad]).all()
    return int((~bad).sum())


def test_an_off_road_vehicle_does_not_end_the_run(trained, tmp_path):
    """The finding: a vehicle moved 30 m or more off the road (moveToXY, keepRoute 2) has
    lane "", and reading edge "" raised out of simulationStep(). Now it is left out while
    off the road, its parameters say "unknown", and back on the road it starts afresh."""
    import libsumo

    from sumo_dncimm import DNCIMMListener

    _start(_routes(tmp_path / "r.rou.xml"))
    hook = DNCIMMListener(trained, out=tmp_path / "run")
    libsumo.addStepListener(hook)
    v = libsumo.vehicle
    try:
        for _ in range(150):
            libsumo.simulationStep()
        victim = v.getIDList()[len(v.getIDList()) // 2]
        x, y = v.getPosition(victim)
        angle = v.getAngle(victim)
        for k in range(40):
            v.moveToXY(victim, "", -1, x, y + 45.0, angle, 2)  # 45 m beside the road
            libsumo.simulationStep()
            assert v.getLaneID(victim) == ""
            _check_step(hook, {victim})
            assert v.getParameter(victim, "dncimm.intention") == "unknown"
            assert v.getParameter(victim, "dncimm.pLCL") == "nan"
        v.moveToXY(victim, "", -1, x, y, angle, 2)  # back where it left the road
        libsumo.simulationStep()
        assert v.getLaneID(victim) != ""
        _check_step(hook, set())
        assert v.getParameter(victim, "dncimm.intention") in settings.MODES
        for _ in range(20):
            libsumo.simulationStep()
            _check_step(hook, set())
    finally:
        hook.close()
        libsumo.close()
    faults = pd.read_csv(tmp_path / "run" / "faults.csv")
    assert faults[["vehicle", "kind"]].values.tolist() == [[victim, "no lane"]]
    assert len(faults) == 1  # once for the 40 steps


def test_removed_vehicles_are_logged_arrivals_are_not(trained, tmp_path):
    """The finding: vehicles removed mid-run were not in faults.csv. Vehicles driving off
    the end of their route stay out of it."""
    import libsumo

    from sumo_dncimm import DNCIMMListener

    _start(_routes(tmp_path / "r.rou.xml", depart_pos=EDGE_LENGTH - 250.0, end=20.0))
    hook = DNCIMMListener(trained, out=tmp_path / "run")
    libsumo.addStepListener(hook)
    arrived, removed = set(), []
    try:
        for k in range(500):
            libsumo.simulationStep()
            arrived.update(libsumo.simulation.getArrivedIDList())
            if k in (100, 220):
                ids = libsumo.vehicle.getIDList()
                removed.append(ids[len(ids) // 2])
                libsumo.vehicle.remove(removed[-1])
    finally:
        hook.close()
        libsumo.close()
    assert len(arrived - set(removed)) >= 10  # plenty of ordinary arrivals
    faults = pd.read_csv(tmp_path / "run" / "faults.csv")
    assert sorted(faults[["vehicle", "kind"]].values.tolist()) == sorted([vid, "removed"] for vid in removed)
    assert faults["detail"].str.contains("before the end of its route").all()


@pytest.mark.parametrize("neighbours", ["geometry", "sumo"])
def test_a_users_script_with_every_fault(neighbours, trained, tmp_path):
    """Removals, teleports, an off-road vehicle and NaN injected into vehicles' states in
    one run: every other vehicle's posteriors stay finite and sum to 1, at every step,
    and each fault is in faults.csv."""
    import libsumo

    from sumo_dncimm import DNCIMMListener

    conn = _Poisoned(libsumo)
    _start(_routes(tmp_path / "r.rou.xml"), "--time-to-teleport", "1", "--lateral-resolution", "0.8")
    hook = DNCIMMListener(trained, out=tmp_path / "run", conn=conn, neighbours=neighbours)
    libsumo.addStepListener(hook)
    v = libsumo.vehicle
    rng = np.random.default_rng(4)
    removed, off_road, blockers = [], None, []
    predicted = 0
    try:
        for k in range(700):
            left_out = set(conn.poison)
            if off_road:
                left_out.add(off_road)
            libsumo.simulationStep()
            predicted += _check_step(hook, left_out & set(v.getIDList()))
            ids = list(v.getIDList())
            conn.poison.clear()
            if k % 100 == 50:  # NaN in d, one step, one vehicle in eight
                conn.poison.update(ids[::8])
            if k in (150, 300, 450):
                removed.append(ids[int(rng.integers(len(ids)))])
                v.remove(removed[-1])
            if k == 200:  # block both lanes of the lower carriageway: a jam, then teleports
                lower = [(v.getLanePosition(x), v.getLaneIndex(x), x) for x in ids if v.getRoadID(x) == "d2"]
                for lane in (0, 1):
                    lead = max((p, x) for p, i, x in lower if i == lane and x not in removed)[1]
                    blockers.append(lead)
                    v.setSpeedMode(lead, 0)
                    v.setSpeed(lead, 0.0)
            if 250 <= k < 300:
                if off_road is None:
                    off_road = next(x for x in ids[::-1] if x not in blockers and x not in conn.poison)
                    x0, y0 = v.getPosition(off_road)
                v.moveToXY(off_road, "", -1, x0, y0 + 60.0, 90.0, 2)
            elif k == 300 and off_road in ids:
                v.remove(off_road)
                removed.append(off_road)
                off_road = None
    finally:
        hook.close()
        libsumo.close()
    assert predicted > 5_000
    faults = pd.read_csv(tmp_path / "run" / "faults.csv", dtype={"vehicle": str})
    kinds = faults.groupby("kind")["vehicle"].apply(set).to_dict()
    assert {"teleport", "removed", "no lane", "non-finite state"} <= set(kinds)
    assert set(removed) <= kinds["removed"]
    assert kinds["removed"] <= set(removed)
    assert len(faults[faults["kind"] == "no lane"]) == 1
    nan_rows = faults[faults["kind"] == "non-finite state"]
    assert nan_rows["time"].nunique() == 7 and nan_rows["detail"].str.contains("d=nan").all()  # every injection


SUMO_NEIGHBOURS_AND_REMOVALS = """
import sys
import numpy as np
import libsumo
from sumo_dncimm import DNCIMMListener
libsumo.start(["sumo", "-n", sys.argv[1], "-r", sys.argv[2], "--step-length", "0.04", "--no-step-log", "true",
               "--no-warnings", "true"] + sys.argv[4:])
hook = DNCIMMListener(sys.argv[3], neighbours="sumo")
libsumo.addStepListener(hook)
rng = np.random.default_rng(0)
removals = 0
for k in range(900):
    libsumo.simulationStep()
    ids, out = hook.latest
    assert np.isfinite(out.probs).all()
    if k > 50 and k % 25 == 0 and len(ids) > 5:
        libsumo.vehicle.remove(ids[int(rng.integers(len(ids)))])
        removals += 1
hook.close()
libsumo.close()
print("survived", removals, "removals")
"""


@pytest.mark.parametrize("sumo_args", [[], ["--lateral-resolution", "0.25"]], ids=["lanes", "sublane"])
def test_sumos_neighbour_search_with_removals_survives(sumo_args, trained, tmp_path):
    """neighbours="sumo" (getLeader / getFollower / getNeighbors on every vehicle, every
    step) while vehicles are removed between steps: reported to segfault SUMO 1.28, so it
    runs in its own process. (Not reproduced here with the 1.28.0 wheels: README.)"""
    routes = _routes(tmp_path / "r.rou.xml")
    proc = subprocess.run([sys.executable, "-c", SUMO_NEIGHBOURS_AND_REMOVALS, str(NET), str(routes),
                           str(trained), *sumo_args], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, (proc.returncode, proc.stderr[-2000:])
    assert "survived" in proc.stdout and int(proc.stdout.split()[1]) > 25
