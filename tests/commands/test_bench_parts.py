"""``sumo-dncimm bench`` without timing anything: which parts run, what the tables say,
and the CPU-bound process of ``--contended`` ends with its block."""
from __future__ import annotations

import os
import time
from pathlib import Path

import pytest

from sumo_dncimm.commands import bench


def test_contended_and_vehicles_select_their_parts_only(monkeypatch, tmp_path):
    ran = []
    for name, fn in (("io", "bench_io"), ("contended", "bench_contended"), ("scale", "bench_scale"),
                     ("sumo", "bench_sumo"), ("bank", "bench_bank")):
        monkeypatch.setattr(bench, fn, lambda *a, _n=name, **k: ran.append((_n, a)) or {})
    monkeypatch.setattr(bench, "format_bench", lambda r: "")
    bench.run_bench(tmp_path, quick=True, only=("contended",))
    assert [n for n, _ in ran] == ["contended"]
    ran.clear()
    bench.run_bench(tmp_path, quick=True, only=("scale",), vehicles=1234)
    assert ran == [("scale", (1234, 10))]


def test_the_tables_show_the_ratios_measured():
    r = {"machine": "m",
         "io": {"vehicles": 300, "getters_us": 1.0, "subscriptions_us": 1.5, "subscription_step_us": 0.9},
         "contended": [{"threads": "auto", "torch_threads": 1, "vehicles": 300, "hook_ms": 4.0,
                        "hook_contended_ms": 5.0, "ratio": 1.25, "step_ms": 4.5, "step_contended_ms": 5.6,
                        "step_ratio": 1.24, "cpu_ms": 4.4, "cpu_contended_ms": 4.5, "cpu_ratio": 1.02, "repeats": 3}],
         "scale": {"vehicles": 10000, "steps": 50, "ratio": 7.5,
                   "alone": {"ms_per_step": 20.0, "steps_per_s": 50.0, "real_time_factor": 2.0, "peak_rss_mb": 300,
                             "hook_ms": 0.0},
                   "hook": {"ms_per_step": 150.0, "steps_per_s": 6.7, "real_time_factor": 0.27, "peak_rss_mb": 900,
                            "hook_ms": 130.0}}}
    md = bench.format_bench(r)
    assert "(x1.50)" in md and "| **1.25** |" in md and "| 4.40 | 4.50 | 1.02 |" in md
    assert "| SUMO + hook | 150.0 | 6.7 | 0.27x | 900 |" in md and "| ratio | 7.50 |" in md


def test_the_spinner_burns_one_core_and_ends_with_its_block():
    with bench.Spinner() as spin:
        pid = spin.proc.pid
        assert os.sched_getaffinity(pid) == {spin.core}
        time.sleep(0.3)
        with open(f"/proc/{pid}/stat") as f:
            utime = int(f.read().split()[13])  # clock ticks in user mode: it computes
        assert utime > 0
    assert spin.proc.poll() is not None  # ended


def test_the_sumo_table_gives_the_hooks_fixed_cost_and_the_predictor_line():
    row = {"sublane": False, "repeats": 3, "parameters": "all", "sumo_ms": 0.01, "sumo_hook_ms": 0.16,
           "ratio": 16.0, "ratio_min": 15.0, "ratio_max": 17.0, "hook_ms": 0.15, "hook_us_per_vehicle": 150.0,
           "libsumo_ms": 0.004, "floor_ratio": 1.4}
    r = {"machine": "m", "sumo": [{**row, "vehicles": 1}, {**row, "vehicles": 300, "hook_ms": 1.2, "libsumo_ms": 0.6,
                                                                 "floor_ratio": 2.71}],
         "predictor": [{"vehicles": 1, "step_us": 61.0, "us_per_vehicle": 61.0},
                       {"vehicles": 26, "step_us": 140.0, "us_per_vehicle": 5.4}]}
    md = bench.format_bench(r)
    assert "fixed cost per step (its time at 1 vehicle): 0.150 ms (plain)." in md
    assert ("| ratio | range | hook [ms/step] | hook [us/vehicle-step] | of it libsumo's getters, setters [ms/step] "
            "| (SUMO + those) / SUMO |\n|---|---|---|---|---|---|---|---|---|---|\n") in md
    assert "| 0.150 | 150.0 | 0.004 | 1.40 |" in md and "| 1.200 | 150.0 | 0.600 | 2.71 |" in md
    assert "61 us at 1 vehicles, 140 us at 26 vehicles" in md


def test_the_highd_replay_child_leaves_nothing_in_tmp(monkeypatch, tmp_path):
    """The replay's log (some 100 MB for the 17-min recording) goes into a temporary folder
    that the child removes: a bench run must not fill the disk run by run."""
    import sumo_dncimm.cosim.replay as replay_module

    codes = []

    def child(code):
        codes.append(code)
        return {"seconds": 1.0, "rows": 1, "tracks": 1, "duration_s": 60.0, "peak_rss_mb": 1.0,
                "real_time_factor": 1.0, "hook_us_per_vehicle_step": 1.0, "hook_seconds": 0.5, "libsumo_seconds": 0.1,
                "faults": 0}

    monkeypatch.setattr(bench, "_child", child)
    (tmp_path / "x").mkdir()
    (tmp_path / "x" / "01_tracks.csv").write_text("")
    bench.bench_highd_size(tmp_path, name="x")
    seen = []

    def fake_replay(folder, model, out, progress=True):
        (Path(out) / "predictions").mkdir()
        (Path(out) / "predictions" / "part-00000.parquet").write_bytes(b"x" * 1000)
        seen.append(Path(out))
        return {"wall_seconds": 2.0, "real_time_factor": 30.0, "hook_us_per_vehicle_step": 5.0,
                "hook_seconds": 1.0, "hook_seconds_by_part": {"libsumo_calls": 0.25}, "faults": 0}

    monkeypatch.setattr(replay_module, "replay", fake_replay)
    scope: dict = {}
    exec(codes[-1], scope)
    assert scope["RESULT"]["seconds"] == 2.0 and seen and not seen[0].exists()
    assert scope["RESULT"]["libsumo_seconds"] == 0.25


def test_the_contended_parts_thread_count_lifts_omp_num_threads_inside_the_block_only(monkeypatch):
    from sumo_dncimm.cosim.hook import hook_threads

    monkeypatch.setenv("OMP_NUM_THREADS", "1")
    monkeypatch.setattr(os, "sched_getaffinity", lambda pid: {0, 1})
    assert hook_threads(2) == 1  # capped by the bench's own OMP_NUM_THREADS=1 ...
    with bench._omp_threads(2):
        assert hook_threads(2) == 2  # ... not inside the threads=2 runs
    assert os.environ["OMP_NUM_THREADS"] == "1" and hook_threads(2) == 1
    with bench._omp_threads(None):
        assert hook_threads(2) == 1
    monkeypatch.delenv("OMP_NUM_THREADS")
    with bench._omp_threads(2):
        assert os.environ["OMP_NUM_THREADS"] == "2"
    assert "OMP_NUM_THREADS" not in os.environ


def test_the_bank_and_filterpy_are_timed_in_alternating_blocks(monkeypatch):
    """Each block times FilterPy's loop, then the bank, at the machine's speed of that
    block: the ratio is the median of the blocks' ratios, which a machine slowing down
    between blocks leaves alone."""
    def fp_step():
        pass

    calls = []
    slowness = [1.0, 3.0, 1.5]  # block by block

    def fake_time(fn, repeats):
        kind = "filterpy" if fn is fp_step else "bank"
        calls.append(kind)
        slow = slowness[min((len(calls) - 1) // 2, 2)]
        return slow * (5e-3 if kind == "filterpy" else 2e-4)  # per step: 50 and 100 vehicles

    monkeypatch.setattr(bench, "_filterpy_step", lambda n: fp_step)
    monkeypatch.setattr(bench, "_time", fake_time)
    row, = bench.bench_bank((100,), filterpy=(50, 20), blocks=3)
    assert calls[:6] == ["filterpy", "bank"] * 3
    # per vehicle-step 1e-4 * slow against 2e-6 * slow: 50x in every block
    for k in ("filterpy_ratio", "filterpy_ratio_min", "filterpy_ratio_max"):
        assert row[k] == pytest.approx(50.0), k
    assert row["bank_us"] == pytest.approx(3.0)  # the median block's: 1.5 * 2 us
    md = bench.format_bench({"machine": "m", "bank": [row]})
    assert "| **50x** (50-50x) |" in md
