"""The parameter writer's compiled change detection (cosim/vehicles.py: _changes) against
the array code it replaced (tests/numpy_reference.py): the same setParameter and setColor
calls, in the same order, step after step."""
from __future__ import annotations

import numpy as np
import pytest

import numpy_reference as ref
from sumo_dncimm.cosim.vehicles import VehicleWriter
from sumo_dncimm.model.bank import BankOutput


class _Recorder:
    """A connection whose vehicle domain notes every call."""

    def __init__(self):
        self.calls = []
        self.vehicle = self

    def setParameter(self, vid, key, text):
        self.calls.append(("p", vid, key, text))

    def setColor(self, vid, colour):
        self.calls.append(("c", vid, colour))


def _output(rng, n: int, H: int, declared: bool) -> BankOutput:
    p = rng.dirichlet([1.0, 0.4, 0.4], size=(n, H)).astype(np.float32)
    p[rng.random((n, H)) < 0.3] = np.float32([0.9995, 0.0004, 0.0001])  # codes that round at the edge
    log_mu = np.log(p)
    dec = rng.integers(0, 3, (n, H)).astype(np.int8) if declared else None
    return BankOutput(np.arange(n), log_mu, np.zeros((n, H, 3, 3), np.float32), np.zeros((n, H, 3), np.float32), dec)


@pytest.mark.parametrize("parameters,colour", [("all", False), ("headline", True), ("none", True), ("all", True)])
def test_the_writer_sends_what_the_array_code_sent(parameters, colour):
    rng = np.random.default_rng(1)
    H, horizons = 3, (1, 2, 3)
    new_conn, old_conn = _Recorder(), _Recorder()
    new = VehicleWriter(new_conn, horizons, 1, parameters, colour)
    old = ref.VehicleWriter(old_conn, horizons, 1, parameters, colour)
    ids_all = [f"veh{k}" for k in range(40)]
    slot_of = {}
    for t in range(60):
        present = np.flatnonzero(rng.random(40) < 0.6)
        ids = [ids_all[k] for k in present.tolist()]
        entering = np.array([k not in slot_of for k in present.tolist()])
        slot_of = {k: slot_of.get(k, None) for k in present.tolist()}
        free = sorted(set(range(40)) - {s for s in slot_of.values() if s is not None})
        for k in slot_of:
            if slot_of[k] is None:
                slot_of[k] = free.pop(0)
        slots = np.array([slot_of[k] for k in present.tolist()], np.int64)
        fault = np.where(rng.random(len(ids)) < 0.1, 3, 0).astype(np.int8) if t % 5 == 4 else None
        out = _output(rng, len(ids), H, declared=fault is None)  # (the array code lost declared on faults)
        new.write(ids, slots, entering, out, fault)
        old.write(ids, slots, entering, out, fault)
        assert new_conn.calls == old_conn.calls, t
        assert (len(new_conn.calls) > 0) == (parameters != "none" or colour) or t > 0
        new_conn.calls.clear()
        old_conn.calls.clear()


def test_vehicles_beside_one_left_out_keep_the_decision_rules_intention():
    conn = _Recorder()
    w = VehicleWriter(conn, (1, 2, 3), 1, "headline")
    rng = np.random.default_rng(0)
    out = _output(rng, 2, 3, declared=True)
    out.declared[1] = 2
    out.log_mu[1, :] = np.log([0.98, 0.01, 0.01])  # the argmax says LK, the rule LCR
    w.write(["a", "b"], np.array([0, 1]), np.array([True, True]), out, np.array([3, 0], np.int8))
    assert ("p", "b", "dncimm.intention", "LCR") in conn.calls


def test_the_log_names_every_row_with_its_vehicle_as_vehicles_come_and_go(tmp_path):
    """The log stores each key's id once per chunk, looking only at keys new since the last
    step: every row still carries its vehicle's id, across chunk boundaries."""
    from sumo_dncimm.cosim.log import PredictionLog, read_log

    rng = np.random.default_rng(5)
    log = PredictionLog(tmp_path, chunk_rows=50)
    H, want = 3, []
    present = list(range(6))
    nxt = 6
    for t in range(40):
        if t % 3:  # the same vehicles, or some leave and new ones come
            present = [k for k in present if rng.random() > 0.2] + list(range(nxt, nxt + rng.integers(0, 3)))
            nxt = max(present + [nxt - 1]) + 1
        keys = np.array(present, np.int64)
        ids = [f"v{k}" for k in present]
        n = len(ids)
        probs = np.full((n, H, 3), 1 / 3, np.float32)
        log.append(t * 0.04, t, ids, probs, np.zeros(n, np.int8), np.zeros(n), np.zeros((n, H, 3, 3)),
                   np.zeros((n, H, 3)), keys=keys)
        want += [i for i in ids for _ in range(H)]
    log.close()
    got = read_log(tmp_path)
    assert got["vehicle"].astype(str).tolist() == want and log.rows_written == len(want) > 150
