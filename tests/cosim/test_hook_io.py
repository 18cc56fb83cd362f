"""The hook's SUMO I/O without SUMO: which parameters it writes, caches that forget the
vehicles that left, and never more torch threads than the process has cores."""
from __future__ import annotations

import os

import numpy as np
import pytest
import torch

from fake_sumo import LANE_WIDTH, Car, FakeSumo
from sumo_dncimm import settings
from sumo_dncimm.cosim import hook as hook_module
from sumo_dncimm.cosim.hook import DNCIMMListener, hook_threads
from sumo_dncimm.cosim.vehicles import INTENTION_COLOURS, parameter_keys
from sumo_dncimm.sources import sumo as sumo_source

HEADLINE_KEYS = {"dncimm.pLK", "dncimm.pLCL", "dncimm.pLCR", "dncimm.intention"}


@pytest.fixture(autouse=True)
def _restore_threads():
    before = torch.get_num_threads()
    yield
    torch.set_num_threads(before)


def _run(parameters, colour=False, steps=30):
    sumo = FakeSumo()
    sumo.cars["a"] = Car(s=120.0, d=1.5 * LANE_WIDTH)
    sumo.cars["b"] = Car(s=100.0, d=0.5 * LANE_WIDTH, speed=32.0)
    sumo.lateral["b"] = 0.9
    hook = DNCIMMListener(None, conn=sumo, parameters=parameters, colour=colour, threads=1)
    for _ in range(steps):
        sumo.step(hook)
    hook.close()
    return sumo, hook


@pytest.mark.parametrize("parameters", ["all", True])
def test_all_writes_every_horizon_and_the_headline(parameters):
    sumo, hook = _run(parameters)
    ids, out = hook.latest
    want = set(parameter_keys(settings.HORIZONS_S))
    assert len(want) == 4 * len(settings.HORIZONS_S) + 4
    for i, vid in enumerate(ids):
        params = sumo.cars[vid].params
        assert set(params) == want
        for h, horizon in enumerate(settings.HORIZONS_S):
            assert params[f"dncimm.h{horizon}.pLCL"] == f"{out.probs[i, h, 1]:.3f}"
        assert params["dncimm.pLCL"] == params[f"dncimm.h{settings.HEADLINE_HORIZON_S}.pLCL"]


def test_headline_writes_the_headline_four_only():
    sumo, hook = _run("headline")
    ids, out = hook.latest
    head = settings.HORIZONS_S.index(settings.HEADLINE_HORIZON_S)
    for i, vid in enumerate(ids):
        params = sumo.cars[vid].params
        assert set(params) == HEADLINE_KEYS
        for m, mode in enumerate(settings.MODES):
            assert params[f"dncimm.p{mode}"] == f"{out.probs[i, head, m]:.3f}"
        assert params["dncimm.intention"] == settings.MODES[int(out.intention[i, head])]


@pytest.mark.parametrize("parameters", ["none", False])
def test_none_writes_nothing_but_colours_still_follow_the_headline(parameters):
    sumo, hook = _run(parameters, colour=True)
    ids, out = hook.latest
    head = settings.HORIZONS_S.index(settings.HEADLINE_HORIZON_S)
    for i, vid in enumerate(ids):
        assert sumo.cars[vid].params == {}
        assert sumo.cars[vid].colour == INTENTION_COLOURS[int(out.intention[i, head])]


def test_an_unknown_parameters_choice_is_refused():
    with pytest.raises(ValueError, match="parameters must be one of"):
        DNCIMMListener(None, conn=FakeSumo(), parameters="some")


def test_a_vehicle_that_leaves_is_forgotten_and_the_caches_stay_small():
    """Cars pass one after another (at most ~8 at once) for several forgetting periods:
    every per-vehicle table stays the size of the vehicles present, not of all that came."""
    sumo = FakeSumo()
    hook = DNCIMMListener(None, conn=sumo, threads=1)
    world = hook.world
    steps = 3 * sumo_source.FORGET_EVERY + 1
    seen_keys: dict[str, int] = {}
    for k in range(steps):
        if k % 5 == 0:  # a new car every 0.2 s, gone after 40 steps (removed on purpose)
            sumo.cars[f"c{k}"] = Car(s=10.0, d=1.5 * LANE_WIDTH)
        for vid in [v for v in sumo.cars if int(v[1:]) <= k - 40]:
            hook.expect_removal([vid])
            sumo.remove(vid)
        sumo.step(hook)
        ids, out = hook.latest
        seen_keys.update(zip(ids, out.keys.tolist()))
    came = steps // 5 + 1
    assert came > 150 and len(sumo.cars) <= 8
    assert world.cached_vehicles <= len(sumo.cars) + sumo_source.FORGET_EVERY // 5 + 1
    assert "c0" not in world._static  # left long ago: forgotten
    assert len(world._per_row) <= 64 and len(world._seen) == len(world._per_row)
    assert len(hook.writer._last_codes) <= 16 and len(hook.predictor.slots) == len(sumo.cars)
    assert not hook._expected
    assert len(set(seen_keys.values())) == len(seen_keys) == came  # keys stay unique: rows are reused, keys not
    assert hook.faults.rows == []  # removals announced: no fault


def test_the_hook_never_runs_more_threads_than_its_cores(monkeypatch):
    monkeypatch.setattr(os, "sched_getaffinity", lambda pid: {0}, raising=False)
    monkeypatch.delenv("OMP_NUM_THREADS", raising=False)
    for asked in (4, None, "auto", 1):
        torch.set_num_threads(2)
        hook = DNCIMMListener(None, conn=FakeSumo(), threads=asked)
        assert hook.threads == 1 and torch.get_num_threads() == 1, asked
    monkeypatch.setattr(os, "sched_getaffinity", lambda pid: {0, 1, 2}, raising=False)
    assert hook_threads(8) == 3 and hook_threads(2) == 2 and hook_threads("auto") == hook_module.AUTO_THREADS
    monkeypatch.setenv("OMP_NUM_THREADS", "2")
    assert hook_threads(8) == 2
    with pytest.raises(ValueError):
        hook_threads(0)
