"""The SUMO adapter without SUMO: what the hook writes onto the vehicles is what it logs."""
from __future__ import annotations

import json

import numpy as np

from fake_sumo import LANE_WIDTH, Car, FakeSumo
from sumo_dncimm import settings
from sumo_dncimm.common.config import DEFAULT, Config
from sumo_dncimm.cosim.hook import DNCIMMListener
from sumo_dncimm.cosim.log import read_log
from sumo_dncimm.cosim.vehicles import INTENTION_COLOURS


def test_the_vehicle_parameters_are_the_logged_posteriors(tmp_path):
    sumo = FakeSumo()
    sumo.cars["keeps"] = Car(s=120.0, d=1.5 * LANE_WIDTH)
    sumo.cars["goes_left"] = Car(s=100.0, d=0.5 * LANE_WIDTH, speed=32.0)
    sumo.cars["goes_right"] = Car(s=60.0, d=2.5 * LANE_WIDTH, speed=34.0, length=12.0, vclass="truck")
    sumo.lateral.update(goes_left=0.9, goes_right=-0.9)
    hook = DNCIMMListener(None, out=tmp_path / "run", conn=sumo, colour=True, threads=None)
    for k in range(60):
        if k == 20:  # a vehicle entering ahead of the others
            sumo.cars["late"] = Car(s=200.0, d=0.5 * LANE_WIDTH, speed=28.0)
        sumo.step(hook)
    hook.close()
    log = read_log(tmp_path / "run")
    last = log[log["frame"] == log["frame"].max()].set_index(["vehicle", "horizon"])
    for vid, car in sumo.cars.items():
        for h in settings.HORIZONS_S:
            row = last.loc[(vid, h)]
            for m in settings.MODES:
                assert car.params[f"dncimm.h{h}.p{m}"] == f"{row[f'p{m}']:.3f}", (vid, h, m)
            assert car.params[f"dncimm.h{h}.intention"] == row["intention"]
        head = last.loc[(vid, settings.HEADLINE_HORIZON_S)]
        for m in settings.MODES:
            assert car.params[f"dncimm.p{m}"] == f"{head[f'p{m}']:.3f}", (vid, m)
        assert car.params["dncimm.intention"] == head["intention"]
        assert car.colour == INTENTION_COLOURS[settings.MODES.index(head["intention"])]
    # the model sees the manoeuvres the right way round (the log is the model's output)
    h2 = last.xs(settings.HEADLINE_HORIZON_S, level="horizon")
    assert h2.loc["goes_left", "pLCL"] > h2.loc["goes_left", "pLCR"]
    assert h2.loc["goes_right", "pLCR"] > h2.loc["goes_right", "pLCL"]
    assert len(log) == 3 * hook.vehicle_steps and np.isfinite(log[["pLK", "pLCL", "pLCR"]].to_numpy()).all()


def test_run_json_records_the_whole_configuration(tmp_path):
    """run.json holds every setting of this process and the one the model was trained with
    (the shipped model predates stored settings: its training options and our defaults)."""
    sumo = FakeSumo()
    sumo.cars["a"] = Car(s=50.0, d=1.5 * LANE_WIDTH)
    hook = DNCIMMListener(None, out=tmp_path / "run", conn=sumo, threads=None)
    sumo.step(hook)
    hook.close()
    run = json.loads((tmp_path / "run" / "run.json").read_text())
    assert run["config"] == DEFAULT.to_dict() and Config.from_dict(run["config"]) == DEFAULT
    trained = Config.from_dict(run["model"]["settings"])
    assert trained.training.epochs == 20 and trained.training.lk_ratio == 0.5 and trained.imm == DEFAULT.imm
    assert run["finished"] and run["summary"]["steps"] == 1


def test_a_ctrl_c_inside_a_compiled_call_ends_the_step_as_ctrl_c(tmp_path, monkeypatch):
    """A KeyboardInterrupt that lands while numba calls back into Python (its unpickling
    of constants) surfaces as a SystemError with the interrupt as its context: the hook
    raises it as KeyboardInterrupt and the run record says SIGINT. Other errors stay."""
    import pytest

    from sumo_dncimm.cosim import signals

    def disguised():
        try:
            raise KeyboardInterrupt
        except KeyboardInterrupt:
            raise SystemError("CPUDispatcher(<function _changes>) returned a result with an exception set")

    sumo = FakeSumo()
    sumo.cars["a"] = Car(s=120.0, d=1.5 * LANE_WIDTH)
    hook = DNCIMMListener(None, out=tmp_path / "run", conn=sumo, threads=None)
    sumo.step(hook)
    monkeypatch.setattr(hook.writer, "write", lambda *a, **k: disguised())
    with pytest.raises(KeyboardInterrupt) as info:
        sumo.step(hook)
    assert isinstance(info.value.__cause__, SystemError)
    hook.close()
    assert json.loads((tmp_path / "run" / "run.json").read_text())["interrupted"] == "SIGINT"
    # a SystemError of its own is no Ctrl-C
    assert not signals.ctrl_c_behind(SystemError("x")) and signals.ended_by(SystemError("x")) == "SystemError"


def test_run_json_splits_the_hook_time_by_part_and_times_the_libsumo_calls(tmp_path, monkeypatch):
    """hook_seconds_by_part: the parts add up to the hook's time, and libsumo_calls is the
    time inside the per-vehicle getters and setters (here made 1 ms each), within read + write."""
    import time

    sumo = FakeSumo()
    for k in range(3):
        sumo.cars[f"c{k}"] = Car(s=50.0 + 30 * k, d=1.5 * LANE_WIDTH)
    slow = 1e-3

    def slow_speed(vid, fast=sumo.vehicle.getSpeed):
        time.sleep(slow)
        return fast(vid)

    def slow_set(vid, key, value, fast=sumo.vehicle.setParameter):
        time.sleep(slow)
        return fast(vid, key, value)

    monkeypatch.setattr(sumo.vehicle, "getSpeed", slow_speed)
    monkeypatch.setattr(sumo.vehicle, "setParameter", slow_set)
    hook = DNCIMMListener(None, out=tmp_path / "run", conn=sumo, threads=None)
    steps = 5
    for _ in range(steps):
        sumo.step(hook)
    summary = hook.close()
    parts = summary["hook_seconds_by_part"]
    assert set(parts) == {"read", "predict", "faults", "write", "log", "libsumo_calls"}
    assert abs(sum(v for k, v in parts.items() if k != "libsumo_calls") - summary["hook_seconds"]) < 1e-3
    # every step reads 3 speeds; the first writes all 16 parameters of each vehicle
    assert parts["libsumo_calls"] >= (steps * 3 + 16 * 3) * slow
    assert parts["libsumo_calls"] <= parts["read"] + parts["write"] + 1e-6
    assert parts["read"] >= steps * 3 * slow and parts["write"] >= 16 * 3 * slow
    run = json.loads((tmp_path / "run" / "run.json").read_text())
    assert run["summary"]["hook_seconds_by_part"]["libsumo_calls"] == round(parts["libsumo_calls"], 6)


def test_the_parts_line_gives_each_part_as_a_share_of_the_hooks_time():
    from sumo_dncimm.cosim.record import parts_line

    summary = {"hook_seconds": 2.0, "hook_seconds_by_part": {"read": 0.5, "predict": 1.0, "faults": 0.02,
                                                              "write": 0.3, "log": 0.18, "libsumo_calls": 0.6}}
    assert parts_line(summary) == ("of the hook's time: read 25%, predict 50%, faults 1%, write 15%, log 9%; "
                                   "inside libsumo's calls 30%")
    assert parts_line({"hook_seconds": 0.0, "hook_seconds_by_part": summary["hook_seconds_by_part"]}) == ""
    assert parts_line({"hook_seconds": 1.0}) == ""
