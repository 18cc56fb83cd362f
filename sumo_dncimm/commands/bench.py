"""``sumo-dncimm bench``: speed and memory, measured in one run, printed as a table.

What it measures (every ratio from timings taken in this same run):

* SUMO step time alone vs with the DNC-IMM hook (parameters written, Parquet log on)
  at about 50 / 150 / 300 vehicles, with SUMO's sublane model and without, and at 300
  plain with ``parameters="headline"``;
* reading SUMO: the hook's four per-vehicle values by single getters vs subscriptions
  (``getAllSubscriptionResults``), and what subscriptions add to SUMO's own step;
* contended (``--contended``): the hook's time per step at 300 vehicles with a CPU-bound
  process on the other core / without, for the hook's default threads and for two;
* scale (``--vehicles N``, default 10,000): a long 2x4-lane highway, SUMO's plain
  model, SUMO alone and with the hook: steps per second, real-time factor, peak memory;
* the bank (three calibrated IMMs per vehicle, network included) per vehicle-step at
  100 and 1000 vehicles, and the whole per-step pipeline (features + bank);
* the same IMM run as a per-vehicle loop of FilterPy's IMMEstimator, timed in blocks that
  alternate with the bank's (ratio: the median of the blocks');
* import, offline evaluation and replay with the hook of a highD-size recording:
  wall time, peak resident memory, replay speed as a multiple of real time;
* training: seconds for the given epochs on 100k samples (windows of generated data,
  tiled to 100k).
"""
from __future__ import annotations

import json
import os
import platform
import subprocess
import sys
import tempfile
import time
from contextlib import contextmanager
from pathlib import Path

import numpy as np
import pandas as pd
import torch
from traci.constants import VAR_LANE_ID, VAR_LANEPOSITION, VAR_LANEPOSITION_LAT, VAR_SPEED

from .. import settings
from ..common.files import write_json, write_text
from ..common.sumo_home import sumo_binary
from ..cosim.hook import DNCIMMListener
from ..features import FeatureHistory
from ..generator import generate
from ..generator.networks import load_layout
from ..imm import MotionModels
from ..model.bank import IntentionBank
from ..model.dncimm import DNCIMM
from ..model.modelfile import load_model
from ..predictor import OnlinePredictor
from ..pretrained import pretrained_path
from ..progress import say
from ..snapshot import Snapshot, lane_geometry
from ..sources.recording import open_recordings
from ..training.dataset import WindowSet, build_windows
from ..training.samples import recording_samples
from ..training.train import TrainConfig, train, train_threads

# highD's size by duration and tracks (17 min, ~1,800 tracks); our vehicles stay ~14 s in
# view, so that is ~650k rows. The 26-min one has highD's ~1M rows (and ~2,750 tracks).
HIGHD_SIZE = dict(recordings=1, minutes=17.0, lanes="3", demand={"3": 3100.0, "2": 2000.0}, seed=17)
HIGHD_ROWS = dict(recordings=1, minutes=26.0, lanes="3", demand={"3": 3100.0, "2": 2000.0}, seed=26)
BENCH_NETWORK = "highway3x3"


def machine() -> str:
    try:
        model = next(line.split(":", 1)[1].strip() for line in open("/proc/cpuinfo")
                     if line.startswith("model name"))
    except (OSError, StopIteration):
        model = platform.processor() or platform.machine()
    mem = os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES") / 2**30
    return f"{model}, {os.cpu_count()} cores, {mem:.0f} GiB, Python {platform.python_version()}, torch {torch.__version__}"


# --- SUMO alone vs SUMO + hook -------------------------------------------------------
def _placed_routes(path: Path, n: int, seed: int) -> Path:
    """n vehicles inserted at t=0, spread over both carriageways of the bench network."""
    layout = load_layout(BENCH_NETWORK)
    length = layout["leadIn"] + layout["sectionX"][1] - layout["sectionX"][0] + layout["leadOut"]
    rng = np.random.default_rng(seed)
    lanes = len(layout["laneWidths"]["d1"])
    per = int(np.ceil(n / (2 * lanes)))
    spacing = (length - 400.0) / per
    lines = ["<routes>",
             '  <vType id="car" maxSpeedLat="0.9" lcAccelLat="0.4" speedFactor="normc(1.05,0.12,0.75,1.4)" '
             'latAlignment="center" carFollowModel="IDM"/>',
             '  <vType id="truck" vClass="truck" length="14" maxSpeed="24.5" maxSpeedLat="0.7" '
             'lcAccelLat="0.3" carFollowModel="IDM"/>',
             '  <route id="r1" edges="d1"/><route id="r2" edges="d2"/>']
    k = 0
    for edge, route in (("d1", "r1"), ("d2", "r2")):
        for lane in range(lanes):
            # Front to back: each vehicle enters behind those already there, at the highest
            # speed that is safe behind its leader ("max"), so all enter at t=0.
            for i in reversed(range(per)):
                if k >= n:
                    break
                pos = 20.0 + i * spacing + rng.uniform(0, 0.3 * spacing)
                vt = "truck" if (lane == 0 and rng.random() < 0.4) else "car"
                lines.append(f'  <vehicle id="v{k}" type="{vt}" route="{route}" depart="0" departLane="{lane}" '
                             f'departPos="{pos:.1f}" departSpeed="max"/>')
                k += 1
    lines.append("</routes>")
    return write_text(path, "\n".join(lines))


def _sumo_run(n: int, sublane: bool, steps: int, with_hook: bool, work: Path, threads="auto",
              parameters: str = "all", net: str | None = None, routes: Path | None = None) -> dict:
    """Seconds per step of ``steps`` steps (after a short settling) in a fresh SUMO."""
    import libsumo  # loads SUMO: only when this part of the bench runs

    if net is None:
        net = load_layout(BENCH_NETWORK)["netPath"]
    if routes is None:
        routes = _placed_routes(work / f"bench-{n}.rou.xml", n, seed=n)
    cmd = ["sumo", "-n", net, "-r", str(routes), "--step-length", f"{settings.DT}",
           "--no-step-log", "true", "--no-warnings", "true", "--seed", "1",
           "--collision.action", "warn", "--time-to-teleport", "-1", "--duration-log.disable", "true"]
    if sublane:
        cmd += ["--lateral-resolution", "0.25"]
    libsumo.start(cmd)
    hook = None
    try:
        for _ in range(10):
            libsumo.simulationStep()
        if with_hook:
            hook = DNCIMMListener(None, out=work / f"run-{n}-{sublane}", threads=threads, parameters=parameters)
            libsumo.addStepListener(hook)
            for _ in range(25):  # every vehicle through its first 1 s of history
                libsumo.simulationStep()
        vehicles = 0
        hook_s0, hook_k0 = (hook.seconds, hook.steps) if hook else (0.0, 0)
        parts0 = dict(hook.record.parts) if hook else {}
        t0, c0 = time.perf_counter(), time.process_time()
        for _ in range(steps):
            libsumo.simulationStep()
            vehicles += libsumo.vehicle.getIDCount()
        seconds = (time.perf_counter() - t0) / steps
        cpu = (time.process_time() - c0) / steps  # all threads of this process: spinning shows here
        hook_s = (hook.seconds - hook_s0) / max(hook.steps - hook_k0, 1) if hook else 0.0  # the timed steps
        parts = {k: (v - parts0[k]) / max(hook.steps - hook_k0, 1) for k, v in hook.record.parts.items()} \
            if hook else {}
    finally:
        if hook is not None:
            hook.close()  # also unregisters it
        libsumo.close()
    return {"step_s": seconds, "cpu_s": cpu, "vehicles": vehicles / steps, "hook_step_s": hook_s,
            "threads": hook.threads if hook else None, "parts_step_s": parts}


def bench_sumo(counts=(50, 150, 300), steps: int = 250, repeats: int = 3, headline_at: int | None = 300) -> list[dict]:
    """SUMO alone and SUMO + hook, alternately ``repeats`` times each (a shared machine's
    noise hits both alike); the medians give the ratio, the range of the ratios over the
    pairs of runs shows the noise."""
    rows = []
    with tempfile.TemporaryDirectory(prefix="dncimm-bench-") as tmp:
        work = Path(tmp)
        runs = [(sublane, n, "all") for sublane in (True, False) for n in counts]
        if headline_at is not None:
            runs.append((False, headline_at, "headline"))
        for sublane, n, parameters in runs:
            pairs = [(_sumo_run(n, sublane, steps, False, work),
                      _sumo_run(n, sublane, steps, True, work, parameters=parameters))
                     for _ in range(repeats)]
            alone = float(np.median([a["step_s"] for a, _ in pairs]))
            hooked = float(np.median([h["step_s"] for _, h in pairs]))
            hook_s = float(np.median([h["hook_step_s"] for _, h in pairs]))
            vehicles = float(np.median([h["vehicles"] for _, h in pairs]))
            each = [h["step_s"] / a["step_s"] for a, h in pairs]
            # what a hook whose model cost nothing would add: libsumo's getters and setters
            calls = float(np.median([h["parts_step_s"]["libsumo_calls"] for _, h in pairs]))
            rows.append({"sublane": sublane, "vehicles": round(vehicles), "repeats": repeats,
                         "parameters": parameters,
                         "sumo_ms": alone * 1e3, "sumo_hook_ms": hooked * 1e3, "ratio": hooked / alone,
                         "ratio_min": min(each), "ratio_max": max(each),
                         "hook_ms": hook_s * 1e3, "hook_us_per_vehicle": hook_s * 1e6 / max(vehicles, 1),
                         "libsumo_ms": calls * 1e3, "floor_ratio": (alone + calls) / alone,
                         "parts_ms": {k: float(np.median([h["parts_step_s"][k] for _, h in pairs])) * 1e3
                                      for k in pairs[0][1]["parts_step_s"]}})
            say(f"  SUMO {'sublane' if sublane else 'plain'} {rows[-1]['vehicles']} vehicles "
                f"(parameters {parameters}): "
                f"{rows[-1]['sumo_ms']:.2f} ms alone, {rows[-1]['sumo_hook_ms']:.2f} ms with the hook "
                f"(x{rows[-1]['ratio']:.2f}; pairs x{min(each):.2f}-{max(each):.2f}); libsumo's getters and "
                f"setters alone {calls * 1e3:.2f} ms (x{rows[-1]['floor_ratio']:.2f})")
    return rows


# --- reading SUMO: getters vs subscriptions ----------------------------------------------
def bench_io(n: int = 300, steps: int = 200) -> dict:
    """The four values the hook reads per vehicle and step (lane, position, lateral
    position, speed) by single getters and through subscriptions, read alternately in
    the same SUMO; and SUMO's step with and without those subscriptions."""
    import libsumo

    variables = (VAR_LANE_ID, VAR_LANEPOSITION, VAR_LANEPOSITION_LAT, VAR_SPEED)
    with tempfile.TemporaryDirectory(prefix="dncimm-bench-") as tmp:
        routes = _placed_routes(Path(tmp) / "io.rou.xml", n, seed=n)
        libsumo.start(["sumo", "-n", load_layout(BENCH_NETWORK)["netPath"], "-r", str(routes),
                       "--step-length", f"{settings.DT}", "--no-step-log", "true", "--no-warnings", "true",
                       "--collision.action", "warn", "--time-to-teleport", "-1"])
        try:
            v = libsumo.vehicle
            libsumo.simulationStep()

            def getters():
                ids = v.getIDList()
                return ([v.getLaneID(x) for x in ids], np.array([v.getLanePosition(x) for x in ids]),
                        np.array([v.getLateralLanePosition(x) for x in ids]), np.array([v.getSpeed(x) for x in ids]))

            def subscribed():
                res = v.getAllSubscriptionResults()
                lane, pos, lat, speed = zip(*map(dict.values, res.values()))
                return list(lane), np.array(pos), np.array(lat), np.array(speed)

            def step_time():
                t0 = time.perf_counter()
                for _ in range(steps // 4):
                    libsumo.simulationStep()
                return (time.perf_counter() - t0) / (steps // 4)

            plain_step = [step_time()]
            for x in v.getIDList():
                v.subscribe(x, variables)
            libsumo.simulationStep()
            count = v.getIDCount()
            t_get, t_sub = [], []
            for _ in range(3):  # alternately, so the machine's noise hits both
                t_get.append(_time(getters, steps))
                t_sub.append(_time(subscribed, steps))
            sub_step = [step_time()]
            for x in v.getIDList():
                v.unsubscribe(x)
            plain_step.append(step_time())
        finally:
            libsumo.close()
    get_us, sub_us = np.median(t_get) / count * 1e6, np.median(t_sub) / count * 1e6
    added = (sub_step[0] - np.mean(plain_step)) / count * 1e6
    say(f"  reading 4 values of {count} vehicles: getters {get_us:.2f} us/vehicle, subscriptions {sub_us:.2f} "
        f"(+{added:.2f} us/vehicle in SUMO's step)")
    return {"vehicles": count, "getters_us": float(get_us), "subscriptions_us": float(sub_us),
            "subscription_step_us": float(added)}


# --- contended: a CPU-bound process on the other core ------------------------------------
SPIN_CODE = "import os, sys\nos.sched_setaffinity(0, {int(sys.argv[1])})\nwhile True: pass\n"


class Spinner:
    """A CPU-bound process pinned to one core (the last this process may use), for as
    long as the ``with`` block runs; ended by its own handle."""

    def __init__(self):
        cores = sorted(os.sched_getaffinity(0))
        self.core = cores[-1]
        self.shared = len(cores) == 1  # no other core: it shares ours
        self.proc = None

    def __enter__(self) -> "Spinner":
        self.proc = subprocess.Popen([sys.executable, "-c", SPIN_CODE, str(self.core)])
        time.sleep(0.3)  # running before the timing starts
        return self

    def __exit__(self, *exc) -> None:
        self.proc.kill()
        self.proc.wait()


@contextmanager
def _omp_threads(n: int | None):
    """OMP_NUM_THREADS set to ``n`` inside the block (None: left as it is), restored after."""
    if n is None:
        yield
        return
    before = os.environ.get("OMP_NUM_THREADS")
    os.environ["OMP_NUM_THREADS"] = str(n)
    try:
        yield
    finally:
        if before is None:
            os.environ.pop("OMP_NUM_THREADS", None)
        else:
            os.environ["OMP_NUM_THREADS"] = before


def bench_contended(n: int = 300, steps: int = 150, repeats: int = 3, threads=("auto", 2)) -> list[dict]:
    """The hook's time per step (and SUMO + hook's) at ``n`` plain vehicles without and
    with a CPU-bound process on the other core, alternately, per thread setting. A number
    asks for that many torch threads even where OMP_NUM_THREADS says fewer (the bench's own
    setting; the hook caps at it otherwise), still never more than the CPUs allowed."""
    rows = []
    with tempfile.TemporaryDirectory(prefix="dncimm-bench-") as tmp:
        work = Path(tmp)
        for th in threads:
            free, busy = [], []
            with _omp_threads(None if th in ("auto", None) else int(th)):
                for _ in range(repeats):
                    free.append(_sumo_run(n, False, steps, True, work, threads=th))
                    with Spinner():
                        busy.append(_sumo_run(n, False, steps, True, work, threads=th))
            hook_free = float(np.median([r["hook_step_s"] for r in free]))
            hook_busy = float(np.median([r["hook_step_s"] for r in busy]))
            step_free = float(np.median([r["step_s"] for r in free]))
            step_busy = float(np.median([r["step_s"] for r in busy]))
            cpu_free = float(np.median([r["cpu_s"] for r in free]))
            cpu_busy = float(np.median([r["cpu_s"] for r in busy]))
            rows.append({"threads": str(th), "torch_threads": free[0]["threads"], "vehicles": round(free[0]["vehicles"]),
                         "hook_ms": hook_free * 1e3, "hook_contended_ms": hook_busy * 1e3, "ratio": hook_busy / hook_free,
                         "step_ms": step_free * 1e3, "step_contended_ms": step_busy * 1e3,
                         "step_ratio": step_busy / step_free, "cpu_ms": cpu_free * 1e3,
                         "cpu_contended_ms": cpu_busy * 1e3, "cpu_ratio": cpu_busy / cpu_free,
                         "load_before": os.getloadavg()[0], "repeats": repeats})
            say(f"  threads={th} ({free[0]['threads']} torch): hook {hook_free * 1e3:.2f} ms/step alone, "
                f"{hook_busy * 1e3:.2f} contended (x{hook_busy / hook_free:.2f}); SUMO + hook x{step_busy / step_free:.2f}; "
                f"CPU time per step {cpu_free * 1e3:.2f} / {cpu_busy * 1e3:.2f} ms (x{cpu_busy / cpu_free:.2f})")
    return rows


# --- scale: a long highway, SUMO's plain model --------------------------------------------
SCALE_LANES = 4  # per carriageway
SCALE_SPACING = 30.0  # [m] between vehicles on a lane at the start


def _scale_network(work: Path, n: int) -> tuple[Path, Path]:
    """A straight 2 x SCALE_LANES-lane highway long enough for ``n`` vehicles SCALE_SPACING
    apart, and routes placing them all at t=0 (cars and 15% trucks on the outer lane)."""
    per_lane = int(np.ceil(n / (2 * SCALE_LANES)))
    length = per_lane * SCALE_SPACING + 500.0
    nod = write_text(work / "scale.nod.xml", f'<nodes><node id="a" x="0" y="0"/><node id="b" x="{length:.0f}" y="0"/></nodes>')
    lanes = "".join(f'<lane index="{k}" width="3.75"/>' for k in range(SCALE_LANES))
    edg = write_text(work / "scale.edg.xml",
                     f'<edges><edge id="up" from="a" to="b" numLanes="{SCALE_LANES}" speed="36.11">{lanes}</edge>'
                     f'<edge id="down" from="b" to="a" numLanes="{SCALE_LANES}" speed="36.11">{lanes}</edge></edges>')
    net = work / "scale.net.xml"
    subprocess.run([sumo_binary("netconvert"), "--node-files", str(nod), "--edge-files", str(edg), "-o", str(net),
                    "--no-turnarounds", "true", "--no-warnings", "true"], check=True, capture_output=True)
    rng = np.random.default_rng(n)
    lines = ["<routes>", '  <vType id="car" speedFactor="normc(1.05,0.12,0.75,1.4)" carFollowModel="IDM"/>',
             '  <vType id="truck" vClass="truck" length="14" maxSpeed="24.5" carFollowModel="IDM"/>',
             '  <route id="r1" edges="up"/><route id="r2" edges="down"/>']
    k = 0
    for route in ("r1", "r2"):
        for lane in range(SCALE_LANES):
            for i in reversed(range(per_lane)):
                if k >= n:
                    break
                vt = "truck" if (lane == 0 and rng.random() < 0.15) else "car"
                pos = 20.0 + i * SCALE_SPACING + rng.uniform(0, 0.2 * SCALE_SPACING)
                lines.append(f'  <vehicle id="v{k}" type="{vt}" route="{route}" depart="0" departLane="{lane}" '
                             f'departPos="{pos:.1f}" departSpeed="max"/>')
                k += 1
    lines.append("</routes>")
    return net, write_text(work / f"scale-{n}.rou.xml", "\n".join(lines))


def bench_scale(n: int = 10_000, steps: int = 50) -> dict:
    """SUMO alone and with the hook on ``n`` vehicles, each in its own process (peak
    memory each): ms per step, steps per second, real-time factor (simulated / wall)."""
    with tempfile.TemporaryDirectory(prefix="dncimm-bench-") as tmp:
        work = Path(tmp)
        net, routes = _scale_network(work, n)
        res = {}
        for name, hooked in (("alone", False), ("hook", True)):
            res[name] = _child(f"from pathlib import Path\nfrom sumo_dncimm.commands.bench import _sumo_run\n"
                               f"RESULT=_sumo_run({n}, False, {steps}, {hooked}, Path({str(work)!r}), "
                               f"net={str(net)!r}, routes=Path({str(routes)!r}))")
    out = {"vehicles": round(res["hook"]["vehicles"]), "steps": steps}
    for name, r in res.items():
        out[name] = {"ms_per_step": r["step_s"] * 1e3, "steps_per_s": 1.0 / r["step_s"],
                     "real_time_factor": settings.DT / r["step_s"], "peak_rss_mb": r["peak_rss_mb"],
                     "hook_ms": r["hook_step_s"] * 1e3,
                     "libsumo_ms": r["parts_step_s"].get("libsumo_calls", 0.0) * 1e3}
    out["ratio"] = res["hook"]["step_s"] / res["alone"]["step_s"]
    a, h = out["alone"], out["hook"]
    # SUMO alone plus libsumo's getters and setters of the hook's run: a model that cost nothing
    out["floor_ms_per_step"] = a["ms_per_step"] + h["libsumo_ms"]
    out["floor_real_time_factor"] = settings.DT * 1e3 / out["floor_ms_per_step"]
    say(f"  {out['vehicles']} vehicles, plain: SUMO alone {a['ms_per_step']:.1f} ms/step ({a['real_time_factor']:.2f}x "
        f"real time, {a['peak_rss_mb']:.0f} MB), with the hook {h['ms_per_step']:.1f} ms/step "
        f"({h['real_time_factor']:.2f}x real time, {h['peak_rss_mb']:.0f} MB): x{out['ratio']:.2f}; libsumo's getters "
        f"and setters alone {h['libsumo_ms']:.1f} ms/step (SUMO + those: {out['floor_real_time_factor']:.2f}x real time)")
    return out


# --- the bank, the pipeline, FilterPy --------------------------------------------------
def _frame_features(n: int, seed: int = 0):
    """A steady frame of n vehicles with realistic features (from a generated-like snapshot)."""
    rng = np.random.default_rng(seed)
    bounds = np.array([0.0, 3.75, 7.5, 11.25])
    lane = rng.integers(0, 3, n)
    d = bounds[lane] + 1.875 + rng.normal(0, 0.2, n)
    snap = Snapshot(key=np.arange(n), group=rng.integers(0, 2, n), s=rng.uniform(0, 2000, n), d=d,
                    v_s=rng.normal(30, 4, n), length=np.full(n, 4.6), width=np.full(n, 1.85),
                    truck=np.zeros(n, bool), **lane_geometry(d, bounds))
    hist = FeatureHistory(n)
    slots = np.arange(n)
    for _ in range(30):
        snap.s = snap.s + snap.v_s * settings.DT
        feats = hist.step(snap, slots)
    return snap, hist, feats


def _time(fn, repeats: int) -> float:
    for _ in range(3):
        fn()
    t0 = time.perf_counter()
    for _ in range(repeats):
        fn()
    return (time.perf_counter() - t0) / repeats


def bench_bank(counts=(100, 1000), filterpy: tuple[int, int] | None = None, blocks: int = 5) -> list[dict]:
    """The bank per vehicle-step at each count (median of ``blocks`` blocks), the IMM alone
    and the features. ``filterpy=(n, steps)``: the FilterPy loop of n vehicles too, timed in
    blocks that alternate with the bank's, so that each ratio's two timings come from the
    same minutes (a shared VM's speed drifts by more than x1.5 within minutes); the ratio is
    the median of the blocks' ratios, their range beside it."""
    model, _ = load_model(pretrained_path())
    runs = []
    for n in counts:
        snap, hist, feats = _frame_features(n)
        bank = IntentionBank(model)
        keys = np.arange(n)
        bank.step(keys, feats)
        runs.append((n, snap, hist, feats, bank, keys, max(20, 20000 // n)))
    fp_step = _filterpy_step(filterpy[0]) if filterpy else None
    t_bank = {n: [] for n in counts}
    t_fp = []
    for _ in range(blocks):
        if fp_step is not None:
            t_fp.append(_time(fp_step, filterpy[1]) / filterpy[0])
        for n, _, _, feats, bank, keys, reps in runs:
            t_bank[n].append(_time(lambda: bank.step(keys, feats), reps) / n)
    rows = []
    for n, snap, hist, feats, _, keys, reps in runs:
        base = IntentionBank(DNCIMM(variant="no-neural"))
        base.step(keys, feats)
        t_imm = _time(lambda: base.step(keys, feats), reps)
        slots = np.arange(n)
        t_feat = _time(lambda: hist.step(snap, slots), reps)
        bank_s = float(np.median(t_bank[n]))
        row = {"vehicles": n, "bank_us": bank_s * 1e6, "imm_only_us": t_imm / n * 1e6,
               "features_us": t_feat / n * 1e6, "pipeline_us": bank_s * 1e6 + t_feat / n * 1e6, "blocks": blocks}
        if t_fp:
            each = [f / b for f, b in zip(t_fp, t_bank[n])]
            row.update(filterpy_us=float(np.median(t_fp)) * 1e6, filterpy_ratio=float(np.median(each)),
                       filterpy_ratio_min=min(each), filterpy_ratio_max=max(each))
        rows.append(row)
        say(f"  bank at {n} vehicles: {row['bank_us']:.2f} us per vehicle-step (3 horizons), "
            f"features {row['features_us']:.2f} us" +
            (f"; FilterPy's loop {row['filterpy_us']:.0f} us in the same blocks: {row['filterpy_ratio']:.0f}x "
             f"(blocks {row['filterpy_ratio_min']:.0f}-{row['filterpy_ratio_max']:.0f}x)" if t_fp else ""))
    return rows


def bench_predictor(counts=(1, 26, 300), steps: int = 200) -> list[dict]:
    """``OnlinePredictor.step`` (faults, slots, neighbours, features, bank, decision rule:
    everything of the hook's step but SUMO's reads and writes) on a steady frame of n
    vehicles; the median of 5 blocks of ``steps`` steps."""
    model, _ = load_model(pretrained_path())
    rows = []
    for n in counts:
        snap, _, _ = _frame_features(n)
        predictor = OnlinePredictor(model, threads="auto")

        def step():
            snap.s = snap.s + snap.v_s * settings.DT
            predictor.step(snap)

        t = float(np.median([_time(step, steps) for _ in range(5)]))
        rows.append({"vehicles": n, "step_us": t * 1e6, "us_per_vehicle": t * 1e6 / n})
        say(f"  OnlinePredictor.step at {n} vehicles: {t * 1e6:.0f} us")
    return rows


def _filterpy_step(n: int):
    """One step of the same three IMMs per vehicle as a Python loop of FilterPy
    IMMEstimators, for n vehicles (a function to call once per step)."""
    from filterpy.kalman import IMMEstimator, KalmanFilter  # a test extra, not a dependency

    m = MotionModels.from_settings(dtype=torch.float64)
    F, Q, g, R = m.F.numpy(), m.Q.numpy(), m.g.numpy(), m.R.numpy()
    H = m.H.numpy()
    M = m.pi_base.numpy()
    targets = np.array([1.875, 5.625, -1.875])
    bank = []
    for _ in range(n * len(settings.HORIZONS_S)):
        filters = []
        for j in range(3):
            kf = KalmanFilter(dim_x=6, dim_z=4, dim_u=1)
            kf.F, kf.Q, kf.H, kf.R = F[j].copy(), Q[j].copy(), H.copy(), R.copy()
            kf.B = (g[j] * targets[j]).reshape(6, 1)
            kf.x = np.array([0.0, 1.875, 30.0, 0.0, 0.0, 0.0]).reshape(6, 1)
            kf.P = np.diag(m.P0_diag.numpy())
            filters.append(kf)
        bank.append(IMMEstimator(filters, m.mu0.numpy().copy(), M))
    u = np.ones((1, 1))
    z = np.array([[0.0], [1.875], [30.0], [0.0]])

    def step():
        z[0, 0] += 30.0 * settings.DT
        for imm in bank:
            imm.predict(u)
            imm.update(z)

    return step


# --- a highD-size recording: import, evaluate, replay; memory -----------------------------
def _child(code: str) -> dict:
    """Run ``code`` in a fresh Python; it prints one JSON line; peak RSS is added.

    The peak is the child's own (VmHWM of its address space): Linux carries ru_maxrss
    over from the parent through fork and exec, so that would report the bench's own
    size when it is larger (as after generating a recording in-process)."""
    wrapper = (code + "\nimport json, resource\n"
               "def _peak_mb():\n"
               "    try:\n"
               "        for line in open('/proc/self/status'):\n"
               "            if line.startswith('VmHWM:'):\n"
               "                return int(line.split()[1]) / 1024\n"
               "    except OSError:\n"
               "        pass\n"
               "    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024\n"
               "print('BENCH ' + json.dumps({**RESULT, 'peak_rss_mb': _peak_mb()}))\n")
    proc = subprocess.run([sys.executable, "-c", wrapper], capture_output=True, text=True)
    for line in proc.stdout.splitlines():
        if line.startswith("BENCH "):
            return json.loads(line[6:])
    raise RuntimeError(f"benchmark child failed:\n{proc.stderr[-3000:]}")


def bench_highd_size(cache: Path, spec: dict = HIGHD_SIZE, name: str = "highd-size") -> dict:
    raw = cache / name
    if not (raw / "01_tracks.csv").exists():
        say(f"  generating a {spec['minutes']:g}-min recording into {raw} (once)")
        generate(raw, **spec)
    work = cache / f"{name}-work"
    imp = _child(f"import time\nfrom highd_import.importer import import_recordings\nt=time.perf_counter()\n"
                 f"s=import_recordings({str(raw)!r}, {str(work)!r})[0]\n"
                 f"RESULT={{'seconds': time.perf_counter()-t, 'rows': s.rows, 'tracks': s.tracks, "
                 f"'duration_s': s.duration_s}}")
    say(f"  import: {imp['rows']} rows, {imp['tracks']} tracks in {imp['seconds']:.1f} s, "
        f"peak {imp['peak_rss_mb']:.0f} MB")
    ev = _child(f"import time, torch\nfrom sumo_dncimm.commands.evaluate import evaluate_model\n"
                f"from sumo_dncimm.pretrained import pretrained_path\nt=time.perf_counter()\n"
                f"evaluate_model({str(work)!r}, pretrained_path(), None, '01', quiet=True)\n"
                f"RESULT={{'seconds': time.perf_counter()-t}}")
    say(f"  evaluate: {ev['seconds']:.1f} s, peak {ev['peak_rss_mb']:.0f} MB")
    rp = _child(f"from sumo_dncimm.cosim.replay import replay\nimport tempfile\n"
                f"with tempfile.TemporaryDirectory(prefix='dncimm-bench-replay-') as d:\n"
                f"    s=replay({str(work / '01')!r}, None, d, progress=False)\n"
                f"RESULT={{'seconds': s['wall_seconds'], 'real_time_factor': s['real_time_factor'], "
                f"'hook_us_per_vehicle_step': s['hook_us_per_vehicle_step'], 'hook_seconds': s['hook_seconds'], "
                f"'libsumo_seconds': s['hook_seconds_by_part']['libsumo_calls'], 'faults': s['faults']}}")
    # The replay less the hook's own time (timed inside the run): SUMO and the replay's
    # moveToXY loop, i.e. the same replay without the hook.
    rp["without_hook_s"] = rp["seconds"] - rp["hook_seconds"]
    rp["hook_ratio"] = rp["seconds"] / rp["without_hook_s"]
    # a hook whose model cost nothing would still spend libsumo's getters and setters
    rp["floor_ratio"] = (rp["without_hook_s"] + rp["libsumo_seconds"]) / rp["without_hook_s"]
    say(f"  replay with the hook: {rp['seconds']:.1f} s = {rp['real_time_factor']:.1f}x real time, "
        f"of which the hook {rp['hook_seconds']:.1f} s (x{rp['hook_ratio']:.2f} the replay without it; "
        f"libsumo's getters and setters alone {rp['libsumo_seconds']:.1f} s, x{rp['floor_ratio']:.2f}), "
        f"peak {rp['peak_rss_mb']:.0f} MB")
    return {"import": imp, "evaluate": ev, "replay": rp}


# --- training ------------------------------------------------------------------------
def bench_training(cache: Path, samples: int = 100_000, epochs: int = settings.EPOCHS) -> dict:
    work = cache / "highd-size-work"
    recs = open_recordings(work)
    ws = build_windows(recs, pd.concat([recording_samples(r, lk_ratio=2.0) for r in recs], ignore_index=True))
    rep = np.resize(np.arange(len(ws)), samples)  # tile the real windows to the target count
    tiled = WindowSet(ws.base, ws.z, ws.targets, ws.lanes_valid, ws.windows[rep], ws.horizon[rep],
                      ws.label[rep], ws.samples.iloc[rep].reset_index(drop=True))
    t0 = time.perf_counter()
    train(tiled, ws, TrainConfig(epochs=epochs))
    seconds = time.perf_counter() - t0
    say(f"  training: {epochs} epochs on {samples} samples in {seconds:.0f} s")
    return {"samples": samples, "epochs": epochs, "seconds": seconds, "threads": train_threads()}  # what training ran on


# --- everything ----------------------------------------------------------------------
PARTS = ("sumo", "io", "contended", "scale", "bank", "highd", "train")


def run_bench(out: Path, cache: Path | None = None, quick: bool = False, skip: tuple = (),
              only: tuple = (), vehicles: int | None = None) -> dict:
    """Every part of PARTS not in ``skip`` (or only those in ``only``); ``vehicles``: the
    scale part's vehicle count (default 10,000; 300 with ``quick``)."""
    if only:
        skip = tuple(p for p in PARTS if p not in only)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    cache = Path(cache) if cache else out / "cache"
    cache.mkdir(parents=True, exist_ok=True)
    torch.set_num_threads(1)  # as in co-simulation: SUMO's process, one thread
    result = {"machine": machine(), "quick": quick}
    say(f"machine: {result['machine']}")
    if "sumo" not in skip:
        say("SUMO alone vs with the hook:")
        result["sumo"] = bench_sumo((1, 20) if quick else (1, 50, 150, 300), 40 if quick else 250,
                                    1 if quick else 3, 20 if quick else 300)
    if "io" not in skip:
        say("reading SUMO, getters vs subscriptions:")
        result["io"] = bench_io(20 if quick else 300, 20 if quick else 200)
    if "contended" not in skip:
        say("contended: a CPU-bound process on the other core:")
        result["contended"] = bench_contended(20 if quick else 300, 20 if quick else 150, 1 if quick else 3)
    if "scale" not in skip:
        n = vehicles or (300 if quick else 10_000)
        say(f"scale: {n} vehicles on a long 2x{SCALE_LANES}-lane highway, SUMO's plain model:")
        result["scale"] = bench_scale(n, 10 if quick else 50)
    if "bank" not in skip:
        say("the bank:")
        result["bank"] = bench_bank((50,) if quick else (100, 1000), filterpy=(5, 3) if quick else (50, 20),
                                    blocks=2 if quick else 5)
        result["predictor"] = bench_predictor((1,) if quick else (1, 26, 300))
    if "highd" not in skip and not quick:
        say("a highD-size recording (17 min, ~1,800 tracks):")
        result["highd_size"] = bench_highd_size(cache)
        say("a recording of highD's ~1M rows (26 min):")
        result["highd_rows"] = bench_highd_size(cache, HIGHD_ROWS, "highd-rows")
    if "train" not in skip and not quick:
        torch.set_num_threads(os.cpu_count() or 1)
        say("training:")
        result["training"] = bench_training(cache)
    write_json(out / "bench.json", result)
    md = format_bench(result)
    write_text(out / "bench.md", md)
    print(md)
    return result


def format_bench(r: dict) -> str:
    lines = [f"Machine: {r['machine']}", ""]
    if "sumo" in r:
        reps = r["sumo"][0].get("repeats", 1)
        how = (f"Medians of {reps} alternating runs of each; ratio range over the pairs of runs."
               if reps > 1 else "One run of each.")
        lines += [how, "",
                  "| SUMO model | vehicles | SUMO alone [ms/step] | SUMO + hook [ms/step] | ratio | range "
                  "| hook [ms/step] | hook [us/vehicle-step] | of it libsumo's getters, setters [ms/step] "
                  "| (SUMO + those) / SUMO |",
                  "|---|---|---|---|---|---|---|---|---|---|"]
        for row in r["sumo"]:
            model = 'sublane 0.25 m' if row['sublane'] else 'plain'
            if row.get("parameters", "all") != "all":
                model += f", parameters={row['parameters']}"
            lines.append(f"| {model} | {row['vehicles']} | "
                         f"{row['sumo_ms']:.2f} | {row['sumo_hook_ms']:.2f} | {row['ratio']:.2f} | "
                         f"{row.get('ratio_min', row['ratio']):.2f}-{row.get('ratio_max', row['ratio']):.2f} | "
                         f"{row.get('hook_ms', float('nan')):.3f} | {row['hook_us_per_vehicle']:.1f} | "
                         f"{row.get('libsumo_ms', float('nan')):.3f} | {row.get('floor_ratio', float('nan')):.2f} |")
        one = [row for row in r["sumo"] if row["vehicles"] == 1]
        if one:
            lines += ["", "The hook's fixed cost per step (its time at 1 vehicle): " +
                      ", ".join(f"{row.get('hook_ms', float('nan')):.3f} ms "
                                f"({'sublane' if row['sublane'] else 'plain'})" for row in one) + "."]
        lines.append("")
    if "predictor" in r:
        lines += ["`OnlinePredictor.step` (steady frame; everything of the hook's step but SUMO's reads and writes): " +
                  ", ".join(f"{row['step_us']:.0f} us at {row['vehicles']} vehicles" for row in r["predictor"]) + ".", ""]
    if "bank" in r:
        lines += ["The bank and FilterPy's loop timed in alternating blocks (medians; the range of the blocks' "
                  "ratios in brackets).", "",
                  "| vehicles | bank, 3 horizons [us/vehicle-step] | IMM only (no network) | features | features + bank | FilterPy loop | FilterPy / bank |",
                  "|---|---|---|---|---|---|---|"]
        for row in r["bank"]:
            if "filterpy_ratio" in row:
                fp, ratio = f"{row['filterpy_us']:.0f}", (f"**{row['filterpy_ratio']:.0f}x** "
                                                          f"({row['filterpy_ratio_min']:.0f}-{row['filterpy_ratio_max']:.0f}x)")
            else:
                fp, ratio = "", ""
            lines.append(f"| {row['vehicles']} | {row['bank_us']:.2f} | {row['imm_only_us']:.2f} | "
                         f"{row['features_us']:.2f} | {row['pipeline_us']:.2f} | {fp} | {ratio} |")
        lines.append("")
    if "io" in r:
        io = r["io"]
        lines += [f"Reading SUMO ({io['vehicles']} vehicles, lane, position, lateral position, speed): single getters "
                  f"{io['getters_us']:.2f} us/vehicle, subscriptions {io['subscriptions_us']:.2f} us/vehicle "
                  f"(x{io['subscriptions_us'] / io['getters_us']:.2f}), and subscriptions add "
                  f"{io['subscription_step_us']:.2f} us/vehicle to SUMO's step.", ""]
    if "contended" in r:
        lines += ["Contended: a CPU-bound process on the other core (plain model; medians of alternating runs). "
                  "CPU time: this process's, all its threads (threads that spin would add to it; waiting for a "
                  "core does not).", "",
                  "| threads | torch threads | vehicles | hook [ms/step] | hook, contended | ratio | SUMO + hook [ms/step] "
                  "| contended | ratio | CPU [ms/step] | CPU, contended | ratio |",
                  "|---|---|---|---|---|---|---|---|---|---|---|---|"]
        for row in r["contended"]:
            lines.append(f"| {row['threads']} | {row['torch_threads']} | {row['vehicles']} | {row['hook_ms']:.2f} | "
                         f"{row['hook_contended_ms']:.2f} | **{row['ratio']:.2f}** | {row['step_ms']:.2f} | "
                         f"{row['step_contended_ms']:.2f} | {row['step_ratio']:.2f} | {row.get('cpu_ms', float('nan')):.2f} | "
                         f"{row.get('cpu_contended_ms', float('nan')):.2f} | {row.get('cpu_ratio', float('nan')):.2f} |")
        lines.append("")
    if "scale" in r:
        sc = r["scale"]
        lines += [f"Scale: {sc['vehicles']} vehicles, a long 2x{SCALE_LANES}-lane highway, SUMO's plain model "
                  f"({sc['steps']} steps; each in its own process).", "",
                  "| | ms/step | steps/s | real-time factor | peak RSS [MB] |", "|---|---|---|---|---|"]
        for name, title in (("alone", "SUMO alone"), ("hook", "SUMO + hook")):
            x = sc[name]
            lines.append(f"| {title} | {x['ms_per_step']:.1f} | {x['steps_per_s']:.1f} | {x['real_time_factor']:.2f}x | "
                         f"{x['peak_rss_mb']:.0f} |")
        lines += [f"| ratio | {sc['ratio']:.2f} | | | |"]
        if "floor_ms_per_step" in sc:
            lines.append(f"| SUMO alone + the hook's libsumo getters and setters (a model that cost nothing) | "
                         f"{sc['floor_ms_per_step']:.1f} | {1e3 / sc['floor_ms_per_step']:.1f} | "
                         f"{sc['floor_real_time_factor']:.2f}x | |")
        lines.append("")
    for key, title in (("highd_size", "highD-size recording (17 min)"), ("highd_rows", "1M-row recording (26 min)")):
        if key not in r:
            continue
        h = r[key]
        lines += [f"| {title} | wall [s] | peak RSS [MB] | note |", "|---|---|---|---|",
                  f"| import | {h['import']['seconds']:.1f} | {h['import']['peak_rss_mb']:.0f} | "
                  f"{h['import']['rows']} rows, {h['import']['tracks']} tracks, {h['import']['duration_s'] / 60:.0f} min |",
                  f"| evaluate (offline) | {h['evaluate']['seconds']:.1f} | {h['evaluate']['peak_rss_mb']:.0f} | shipped model, 3 horizons, every frame |",
                  f"| replay with the hook | {h['replay']['seconds']:.1f} | {h['replay']['peak_rss_mb']:.0f} | "
                  f"{h['replay']['real_time_factor']:.1f}x real time, hook {h['replay']['hook_us_per_vehicle_step']:.0f} us/vehicle-step, "
                  f"{h['replay']['hook_seconds']:.1f} s: x{h['replay']['hook_ratio']:.2f} the replay without it; "
                  f"libsumo's getters and setters {h['replay'].get('libsumo_seconds', float('nan')):.1f} s: "
                  f"x{h['replay'].get('floor_ratio', float('nan')):.2f} |",
                  ""]
    if "training" in r:
        t = r["training"]
        lines.append(f"Training: {t['epochs']} epochs on {t['samples']} samples in {t['seconds']:.0f} s "
                     f"({t['seconds'] / 60:.1f} min, {t['threads']} threads).")
    return "\n".join(lines) + "\n"
