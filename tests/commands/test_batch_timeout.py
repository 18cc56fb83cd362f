"""A batch run past its timeout is stopped with SIGTERM, so it ends cleanly: its run.json
says it was interrupted and how far it got, its log is whole."""
from __future__ import annotations

import json

import pytest

from sumo_dncimm.commands.batch.jobs import execute
from sumo_dncimm.cosim.log import read_log

pytestmark = [pytest.mark.slow, pytest.mark.sumo]


def test_a_run_past_its_timeout_ends_cleanly(tmp_path):
    out = tmp_path / "run"
    job = {"name": "free-long", "out": str(out), "timeout_s": 25.0, "env": {"SUMO_DNCIMM_LOG_CHUNK": "2000"},
           "argv": ["cosim", "--free", "--network", "highway2x2", "--demand", "1500", "--minutes", "30",
                    "--out", str(out)]}
    res = execute(job, 1)
    assert not res["ok"] and res["rc"] is None
    assert "timed out" in res["error"] and "stopped with SIGTERM" in res["error"], res["output"][-2000:]
    run = json.loads((out / "run.json").read_text())
    assert run["finished"] is False and run["interrupted"] == "SIGTERM" and run["closed"]
    log = read_log(out)
    assert run["summary"]["last_step_time_s"] == pytest.approx(float(log["time"].max()))
    assert len(log) == 3 * run["summary"]["vehicle_steps"] > 0
    assert run["simulated_seconds"] == pytest.approx(run["summary"]["last_step_time_s"])
