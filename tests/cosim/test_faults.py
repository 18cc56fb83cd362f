"""One bad vehicle never harms the others or the run (no SUMO: the hook on a stand-in).

A vehicle with a non-finite or implausible state, no lane or an unknown edge is left out
of the step (bank, feature history and everyone's neighbour search), shown as
``dncimm.intention = "unknown"`` with probabilities "nan", logged once in faults.csv, and
picked up again with a fresh state when it is sane. Track ends that are not arrivals at
the route's end are logged too. The same through real SUMO: tests/cosim/test_faults_sumo.py.
"""
from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
import torch

from fake_sumo import EDGE_LENGTH, INVALID, LANE_WIDTH, Car, FakeSumo, _Vehicle
from sumo_dncimm import settings
from sumo_dncimm.cosim.hook import DNCIMMListener
from sumo_dncimm.cosim.log import read_log
from sumo_dncimm.features import RowFeatures, N_BASE
from sumo_dncimm.model.bank import IntentionBank
from sumo_dncimm.model.modelfile import load_model
from sumo_dncimm.pretrained import pretrained_path
from sumo_dncimm.snapshot import Snapshot, lane_geometry

MODES = settings.MODES
P_KEYS = [f"dncimm.p{m}" for m in MODES] + [f"dncimm.h{h}.p{m}" for h in settings.HORIZONS_S for m in MODES]
I_KEYS = ["dncimm.intention"] + [f"dncimm.h{h}.intention" for h in settings.HORIZONS_S]


class _PoisonedVehicle(_Vehicle):
    """Reads as the stand-in does, except ``world.poison``: vid -> (quantity, value)."""

    def getLateralLanePosition(self, v):
        q = self.w.poison.get(v)
        return q[1] if q and q[0] == "d" else super().getLateralLanePosition(v)

    def getSpeed(self, v):
        q = self.w.poison.get(v)
        return q[1] if q and q[0] == "speed" else super().getSpeed(v)

    def getLanePosition(self, v):
        q = self.w.poison.get(v)
        return q[1] if q and q[0] == "s" else super().getLanePosition(v)


class PoisonedSumo(FakeSumo):
    def __init__(self):
        super().__init__()
        self.poison: dict[str, tuple[str, float]] = {}
        self.vehicle = _PoisonedVehicle(self)


def _traffic(sumo: FakeSumo, n: int = 16) -> None:
    """n cars on the three lanes, 18 m apart along each lane, some drifting sideways."""
    for i in range(n):
        lane = i % 3
        sumo.cars[f"c{i}"] = Car(s=60.0 + 18.0 * (i // 3) + 3.0 * lane, d=(lane + 0.5) * LANE_WIDTH,
                                 speed=28.0 + (i % 5), length=12.0 if i % 7 == 0 else 4.5,
                                 vclass="truck" if i % 7 == 0 else "passenger")
    sumo.lateral.update(c4=0.6, c8=-0.6)


def _assert_sane_rows(hook: DNCIMMListener, bad: set[str]) -> None:
    """Every vehicle not in ``bad``: finite posteriors summing to 1, parameters numbers;
    every vehicle in ``bad``: NaN posteriors, parameters "nan" / "unknown"."""
    ids, out = hook.latest
    is_bad = np.isin(np.asarray(ids, object), list(bad))
    p = out.probs
    assert np.isfinite(p[~is_bad]).all()
    np.testing.assert_allclose(p[~is_bad].sum(axis=-1), 1.0, atol=1e-5)
    assert np.isnan(p[is_bad]).all()
    for vid, car in hook.conn.cars.items():
        if vid in bad:
            assert all(car.params[k] == "nan" for k in P_KEYS), (vid, car.params)
            assert all(car.params[k] == "unknown" for k in I_KEYS), (vid, car.params)
        else:
            assert all(np.isfinite(float(car.params[k])) for k in P_KEYS), (vid, car.params)
            assert car.params["dncimm.intention"] in MODES


def test_a_nan_in_one_vehicles_d_harms_no_other_vehicle(tmp_path):
    """The finding: one NaN in d every 4 s on one vehicle in eight ended with non-finite
    posteriors on every vehicle of the carriageway (through the neighbour features), for
    the rest of the run."""
    sumo = PoisonedSumo()
    _traffic(sumo)
    hook = DNCIMMListener(None, out=tmp_path / "run", conn=sumo, threads=None)
    victims = list(sumo.cars)[::8]
    injections = 0
    for k in range(260):
        sumo.poison = {v: ("d", float("nan")) for v in victims} if k % 100 == 50 else {}
        injections += bool(sumo.poison)
        sumo.step(hook)
        _assert_sane_rows(hook, set(sumo.poison))
    hook.close()
    faults = pd.read_csv(tmp_path / "run" / "faults.csv")
    assert len(faults) == injections * len(victims)  # once per injection and vehicle
    assert set(faults["kind"]) == {"non-finite state"}
    assert set(faults["vehicle"]) == set(victims)
    assert faults["detail"].str.contains("d=nan").all()
    log = read_log(tmp_path / "run")
    assert np.isfinite(log[["pLK", "pLCL", "pLCR", "d"]].to_numpy()).all()
    # the victims are missing from the log exactly at their injection steps
    per_vehicle = log[log["horizon"] == 1].groupby("vehicle", observed=True).size()
    assert (per_vehicle[victims] == 260 - injections).all()
    assert (per_vehicle.drop(victims) == 260).all()


def test_an_excluded_vehicle_is_nobodys_neighbour(tmp_path):
    """Others see exactly what they would see if the bad vehicle were not there at all."""
    a, b = PoisonedSumo(), FakeSumo()
    _traffic(a)
    _traffic(b)
    hook_a = DNCIMMListener(None, conn=a, threads=None)
    hook_b = DNCIMMListener(None, conn=b, threads=None)
    victim = "c7"  # in the middle of the platoon, a neighbour of several
    parked = None
    for k in range(80):
        a.poison = {victim: ("d", float("inf"))} if 20 <= k < 40 else {}
        if k == 20:
            parked = b.cars.pop(victim)
        if k == 40:
            parked.s, parked.d = a.cars[victim].s, a.cars[victim].d  # back where it is in the other world
            b.cars[victim] = parked
        a.step(hook_a)
        b.step(hook_b)
        ids_a, out_a = hook_a.latest
        ids_b, out_b = hook_b.latest
        rows_b = {v: i for i, v in enumerate(ids_b)}
        for i, vid in enumerate(ids_a):
            if vid in rows_b:
                np.testing.assert_allclose(out_a.probs[i], out_b.probs[rows_b[vid]], atol=1e-6, err_msg=vid)
            else:
                assert vid == victim and 20 <= k < 40


@pytest.mark.parametrize("lane,kind", [("", "no lane"), ("ramp7_0", "unknown edge")])
def test_a_vehicle_off_the_road_is_left_out_and_comes_back_fresh(lane, kind, tmp_path):
    sumo = FakeSumo()
    _traffic(sumo)
    hook = DNCIMMListener(None, out=tmp_path / "run", conn=sumo, threads=None)
    fresh = np.exp(hook.predictor.bank.models.log_mu_initial().numpy())
    for k in range(90):
        sumo.cars["c5"].lane = lane if 30 <= k < 60 else None
        sumo.step(hook)
        _assert_sane_rows(hook, {"c5"} if 30 <= k < 60 else set())
        if k == 60:  # back: a fresh state, as a vehicle entering has
            ids, out = hook.latest
            np.testing.assert_allclose(out.probs[ids.index("c5")], np.broadcast_to(fresh, (3, 3)), atol=1e-6)
    hook.close()
    faults = pd.read_csv(tmp_path / "run" / "faults.csv")
    assert faults[["vehicle", "kind"]].values.tolist() == [["c5", kind]]  # logged once for 30 steps
    assert faults["time"].iloc[0] == pytest.approx(31 * settings.DT)
    assert repr(lane) in faults["detail"].iloc[0]


@pytest.mark.parametrize("quantity,value,kind,detail", [
    ("speed", INVALID, "implausible speed", "speed -1073741824"),
    ("speed", 250.0, "implausible speed", "speed 250"),
    ("d", 20.0, "off the carriageway", "beyond the carriageway"),
    ("s", INVALID, "implausible position", "s="),
    ("s", float("nan"), "non-finite state", "s=nan"),
])
def test_an_implausible_state_is_left_out(quantity, value, kind, detail, tmp_path):
    sumo = PoisonedSumo()
    _traffic(sumo)
    hook = DNCIMMListener(None, out=tmp_path / "run", conn=sumo, threads=None)
    for k in range(40):
        sumo.poison = {"c3": (quantity, value)} if 10 <= k < 20 else {}
        sumo.step(hook)
        _assert_sane_rows(hook, set(sumo.poison))
    hook.close()
    faults = pd.read_csv(tmp_path / "run" / "faults.csv")
    assert faults[["vehicle", "kind"]].values.tolist() == [["c3", kind]]
    assert detail in faults["detail"].iloc[0]


def test_track_ends_other_than_arrivals_are_logged(tmp_path):
    """A vehicle removed mid-run is logged with where it was; one that drives off the end
    of its route (an arrival) is not."""
    sumo = FakeSumo()
    _traffic(sumo, 9)
    sumo.cars["ends"] = Car(s=EDGE_LENGTH - 30.0, d=0.5 * LANE_WIDTH, speed=30.0)
    hook = DNCIMMListener(None, out=tmp_path / "run", conn=sumo, threads=None)
    for k in range(60):
        if k == 25:
            sumo.remove("c4")
        sumo.step(hook)
    assert "ends" not in sumo.cars  # it arrived
    hook.close()
    faults = pd.read_csv(tmp_path / "run" / "faults.csv")
    assert faults[["vehicle", "kind"]].values.tolist() == [["c4", "removed"]]
    assert faults["time"].iloc[0] == pytest.approx(26 * settings.DT)
    assert "before the end of its route" in faults["detail"].iloc[0]
    summary = hook.summary()
    assert summary["faults"] == {"removed": 1}


def test_the_bank_drops_a_state_that_went_non_finite():
    """The finding's second half: features fed straight into the bank with a NaN kept
    that vehicle non-finite for good. Now its row is NaN for that step and it starts
    afresh the next; the others never notice."""
    model, _ = load_model(pretrained_path(), kind="dncimm")
    bank = IntentionBank(model)
    rng = np.random.default_rng(0)
    keys = np.arange(1, 7)
    z0 = np.c_[np.zeros(6), np.full(6, 5.6), np.full(6, 30.0), np.zeros(6)]

    def feats(k, poison=False):
        z = z0.copy()
        z[:, 0] = 30.0 * 0.04 * k
        base = rng.normal(0, 0.1, (6, N_BASE)).astype(np.float32)
        if poison:
            z[2, 1] = np.nan
        targets = np.c_[np.full(6, 5.6), np.full(6, 9.35), np.full(6, 1.85)]
        return RowFeatures(base, z, targets, np.ones((6, 3), bool))

    fresh = np.exp(bank.models.log_mu_initial().numpy())
    for k in range(40):
        out = bank.step(keys, feats(k, poison=k == 20))
        others = np.arange(6) != 2
        assert np.isfinite(out.log_mu[others]).all()
        if k == 20:
            assert np.isnan(out.log_mu[2]).all()
        elif k == 21:
            np.testing.assert_allclose(out.probs[2], np.broadcast_to(fresh, (3, 3)), atol=1e-6)
        else:
            assert np.isfinite(out.log_mu[2]).all()
    assert torch.isfinite(bank.state.x).all() and torch.isfinite(bank.state.P).all()


def test_the_sanity_rules_by_hand():
    from sumo_dncimm.snapshot import FAULT_NAMES, vehicle_faults
    """vehicle_faults on a hand-built snapshot: one vehicle per rule, in the order the
    rules are checked (the first that applies is reported)."""
    d = np.array([1.0, 2.0, np.nan, 1.0, 1.0, -5.5, 13.5, 1.0, 1.0, -4.9])
    s = np.array([10.0, 20.0, 30.0, np.inf, 2e6, 50.0, 60.0, 70.0, 80.0, 90.0])
    v = np.array([30.0, 30.0, 30.0, 30.0, 30.0, 30.0, 30.0, -6.0, 91.0, -5.0])
    bounds = np.array([0.0, 4.0, 8.0])
    n = len(d)
    snap = Snapshot(key=np.arange(n), group=np.zeros(n, np.int64), s=s, d=d, v_s=v,
                    length=np.full(n, 4.5), width=np.full(n, 1.9), truck=np.zeros(n, bool),
                    **lane_geometry(np.nan_to_num(d), bounds))
    source = np.zeros(n, np.int8)
    source[1] = FAULT_NAMES.index("no lane")
    codes = vehicle_faults(snap, source)
    assert [FAULT_NAMES[c] for c in codes] == [
        "ok", "no lane", "non-finite state", "non-finite state", "implausible position",
        "off the carriageway", "off the carriageway", "implausible speed", "implausible speed", "ok"]


def test_a_sources_neighbours_never_point_at_a_vehicle_left_out():
    """neighbours="sumo": SUMO's own neighbour lists may name a vehicle left out; for the
    others it becomes absent (index -1, gap NaN), the rest are renumbered into the kept rows."""
    from sumo_dncimm.predictor import _restrict
    from sumo_dncimm.snapshot import Neighbours

    # vehicles 0..4; 2 is left out. 0's leader is 2, 1's leader is 3, 3's follower is 2, 4 alongside 2
    index = np.full((5, 6), -1, np.int64)
    gap = np.full((5, 6), np.nan)
    index[0, 0], gap[0, 0] = 2, 10.0
    index[1, 0], gap[1, 0] = 3, 12.0
    index[3, 1], gap[3, 1] = 2, 7.0
    index[3, 2], gap[3, 2] = 4, 20.0
    alongside = np.full((5, 2), -1, np.int64)
    alongside[4, 0] = 2
    alongside[0, 1] = 1
    keep = np.array([0, 1, 3, 4])
    nb = _restrict(Neighbours(index, gap, alongside), keep, 5)
    assert nb.index[0, 0] == -1 and np.isnan(nb.gap[0, 0])  # its leader was left out
    assert nb.index[1, 0] == 2 and nb.gap[1, 0] == 12.0  # vehicle 3 is row 2 of the kept
    assert nb.index[2, 1] == -1 and np.isnan(nb.gap[2, 1])
    assert nb.index[2, 2] == 3 and nb.gap[2, 2] == 20.0
    assert nb.alongside[3, 0] == -1 and nb.alongside[0, 1] == 1
    assert (nb.index[np.isnan(nb.gap)] == -1).all() and nb.index.shape == (4, 6)


def test_a_collision_is_logged_once_per_spell(tmp_path):
    """SUMO reports a collision every step while it lasts (collision.action warn): one row
    per pair and spell, a new row when the same pair collides again later."""
    from types import SimpleNamespace

    from fake_sumo import _Simulation

    class _Colliding(_Simulation):
        def getCollidingVehiclesNumber(self):
            return 2 * len(self.w.collisions)

        def getCollisions(self):
            return list(self.w.collisions)

    sumo = FakeSumo()
    sumo.collisions = []
    sumo.simulation = _Colliding(sumo)
    _traffic(sumo, 6)
    hook = DNCIMMListener(None, out=tmp_path / "run", conn=sumo, threads=None)
    crash = SimpleNamespace(collider="c1", victim="c4", type="collision")
    other = SimpleNamespace(collider="c2", victim="c5", type="frontal")
    for k in range(60):
        sumo.collisions = ([crash] if 10 <= k < 20 or 40 <= k < 45 else []) + ([other] if 15 <= k < 30 else [])
        sumo.step(hook)
    hook.close()
    faults = pd.read_csv(tmp_path / "run" / "faults.csv")
    assert faults[["vehicle", "kind", "detail"]].values.tolist() == [
        ["c1", "collision", "with c4 (collision)"], ["c2", "collision", "with c5 (frontal)"],
        ["c1", "collision", "with c4 (collision)"]]
    assert faults["time"].round(2).tolist() == [0.44, 0.64, 1.64]
