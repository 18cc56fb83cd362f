"""``generate``: highD-format recordings from SUMO free simulation.

Each recording is simulated in a worker process of its own (libsumo runs one
simulation per process) and written there; the figures returned are read back
from the written files.
"""
from __future__ import annotations

import datetime as _dt
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Callable, Mapping

import numpy as np

from highd_import.columns import (RECORDING_META_COLUMNS, RECORDING_META_FILE, TRACKS_COLUMNS,
                                  TRACKS_FILE, TRACKS_META_COLUMNS, TRACKS_META_FILE)

from ..common.files import partial_path, write_text
from ..common.provenance import generated_record
from ..sensor import POSITION_NOISE_SD, add_position_noise, check_noise_sd
from .demand import TRUCK_SHARE
from .drivers import SYNTHETIC_MODELS, LateralOptions
from .locations import parse_locations
from .networks import LANES_TO_LAYOUT
from .recipes import plan_recordings, recipe_layout, recipe_name
from .simulate import STEP_LENGTH, run_simulation, worker_env
from .stats import RecordingStats, recording_stats
from .synthetic import synthesise
from .tracks import POS_DECIMALS, build_tables
from .writer import write_rows, write_table

FRAME_RATE = 25  # [Hz]
TRUTH_DIR = "sumo_truth"
TRUTH_FILE = "{rid}_laneChanges.csv"
GENERATOR_FILE = "{rid}_generator.json"  # what wrote the recording (common/provenance.py)
TRUTH_COLUMNS = ("id", "frame", "fromLane", "toLane", "direction")
MAX_RECORDINGS = 99  # two-digit recording ids
MAX_DEMAND = 7000.0  # [veh/h per carriageway] beyond any highway's capacity
FIRST_DAY = _dt.date(2017, 8, 1)  # recording dates are drawn in the year from here
DAY_RANGE = 365  # [days]
START_HOURS = (7, 18)  # [h] recordings start between these hours
WORKER_POLL = 0.05  # [s] between checks on running workers
WEEKDAYS = ("Mon", "Tue", "Wed", "Thu", "Fri", "Sat", "Sun")  # locale-independent


# Streams of one recording, all from SeedSequence([seed, index, tag]): demand and SUMO
# ([seed, index]), recordingMeta (tag 1), sensor noise (2), the drivers' lateral
# behaviour (3, see drivers.lateral_rng) and the synthetic model's post-processing (4).
NOISE_STREAM, LATERAL_STREAM, SYNTHETIC_STREAM = 2, 3, 4


def _recording_seeds(seed: int, index: int) -> tuple[np.random.Generator, int]:
    ss = np.random.SeedSequence([seed, index])
    sumo_seed = int(ss.generate_state(1, dtype=np.uint32)[0] % 2_000_000_000)
    return np.random.default_rng(ss), sumo_seed


def layouts_for(recordings: int, lanes: str, seed: int) -> list[str]:
    """Layout name per recording: fixed, or for ``mixed`` alternating 3+3 and 2+2
    from a first one drawn from the seed."""
    if lanes != "mixed":
        return [LANES_TO_LAYOUT[lanes]] * recordings
    first = int(np.random.default_rng(np.random.SeedSequence([seed, 10**9])).integers(2))
    order = [LANES_TO_LAYOUT["3"], LANES_TO_LAYOUT["2"]]
    return [order[(first + i) % 2] for i in range(recordings)]


def _meta_time(rng: np.random.Generator) -> tuple[str, str, str]:
    day = FIRST_DAY + _dt.timedelta(days=int(rng.integers(DAY_RANGE)))
    if day.weekday() >= 5:  # highD was recorded on working days
        day += _dt.timedelta(days=7 - day.weekday())
    minute = int(rng.integers(START_HOURS[0] * 60, START_HOURS[1] * 60))
    return f"{day.month:02d}.{day.year}", WEEKDAYS[day.weekday()], f"{minute // 60:02d}:{minute % 60:02d}"


def _fmt(v: float, decimals: int = 2) -> str:
    return f"{round(float(v), decimals) + 0.0:.{decimals}f}"


def _recording_meta_row(rid: str, layout: dict, meta: dict, frames: int,
                        rng: np.random.Generator) -> list[str]:
    month, weekday, start = _meta_time(rng)
    n = len(meta["id"])
    trucks = int(np.count_nonzero(meta["class"] == "Truck"))
    return [
        str(int(rid)), str(FRAME_RATE), str(layout["locationId"]),
        _fmt(layout["speedLimit"]), month, weekday, start,
        _fmt(frames / FRAME_RATE),
        _fmt(np.sum(meta["traveledDistance"])),
        _fmt(np.sum(meta["numFrames"]) / FRAME_RATE),
        str(n), str(n - trucks), str(trucks),
        ";".join(f"{y:.2f}" for y in layout["upperLaneMarkings"]),
        ";".join(f"{y:.2f}" for y in layout["lowerLaneMarkings"]),
    ]


def apply_sensor(tracks: dict, sd: float, rng: np.random.Generator) -> None:
    """Replace the tracks' x, y by the sensor's (rounded as written); every other column
    (velocities, laneId, neighbours, gaps) stays from the true state."""
    x, y = add_position_noise(tracks["x"], tracks["y"], sd, rng)
    tracks["x"] = np.round(x, POS_DECIMALS) + 0.0
    tracks["y"] = np.round(y, POS_DECIMALS) + 0.0


def generate_recording(out_dir: str | Path, index: int, layout_name: str, minutes: float,
                       demand: float, seed: int, stats: bool = True,
                       position_noise: float = POSITION_NOISE_SD,
                       recipe: dict | None = None,
                       lateral: LateralOptions | None = None) -> RecordingStats | dict:
    """Simulate and write recording number ``index`` (1-based) into ``out_dir``.

    Runs libsumo in the calling process: call it in a fresh process (``generate``
    does) unless nothing else in this process uses libsumo. With ``stats=False``
    returns only the wall time and the count of nudged rows.
    ``position_noise`` [m]: sd of the sensor's position error (:mod:`sumo_dncimm.sensor`).
    ``recipe`` (see :mod:`.recipes`) overrides layout, minutes and demand: a highD
    location with a drawn cross-section, congestion, truck and ramp shares.
    ``lateral``: the drivers' lateral model (default: ``sublane`` with its defaults).
    """
    t0 = time.perf_counter()
    worker_env()
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    rid = f"{index:02d}"
    recipe = recipe or {"layout": layout_name, "minutes": minutes, "demand": demand}
    rng, sumo_seed = _recording_seeds(seed, index)
    meta_rng = np.random.default_rng(np.random.SeedSequence([seed, index, 1]))
    options = (lateral if lateral is not None else LateralOptions()).checked()
    synthetic = None
    with recipe_layout(recipe, out) as layout:
        run = run_simulation(layout, float(recipe["minutes"]), float(recipe["demand"]), rng, sumo_seed,
                             workdir=out, truck_share=float(recipe.get("truckShare", TRUCK_SHARE)),
                             ramp_share=float(recipe.get("rampShare", 0.0)), lateral=options,
                             lateral_seed=[seed, index, LATERAL_STREAM])
        if options.model in SYNTHETIC_MODELS:
            synthetic = synthesise(run, layout, np.random.default_rng(
                np.random.SeedSequence([seed, index, SYNTHETIC_STREAM])), options.abandon_rate)
        tables = build_tables(run, layout, speed_from_positions=options.model != "sumo")
    apply_sensor(tables.tracks, position_noise,
                 np.random.default_rng(np.random.SeedSequence([seed, index, NOISE_STREAM])))
    write_table(out / TRACKS_FILE.format(rid=rid), TRACKS_COLUMNS, tables.tracks)
    write_table(out / TRACKS_META_FILE.format(rid=rid), TRACKS_META_COLUMNS, tables.tracks_meta)
    (out / TRUTH_DIR).mkdir(exist_ok=True)
    write_table(out / TRUTH_DIR / TRUTH_FILE.format(rid=rid), TRUTH_COLUMNS, tables.truth)
    # recordingMeta last of the highD files: its presence marks a complete recording (the
    # generator record after it hashes it too).
    write_rows(out / RECORDING_META_FILE.format(rid=rid), RECORDING_META_COLUMNS,
               [_recording_meta_row(rid, layout, tables.tracks_meta, tables.frames, meta_rng)])
    _write_generator_record(out, rid, {"index": int(index), "seed": int(seed), "recipe": recipe,
                                       "position_noise": float(position_noise), "lateral": options.as_dict()})
    seconds = time.perf_counter() - t0
    info = {"seconds": seconds, "nudged_rows": tables.nudged_rows,
            "overlap_rows": tables.overlap_rows, "drawn": len(run.fleet),
            "departed": run.departed, "mean_depart_delay": run.mean_depart_delay,
            "collisions": run.collisions, "congested": bool(recipe.get("congested", False)),
            "abandons_sent": run.abandons_sent + (synthetic.excursions if synthetic else 0),
            "clipped_lane_changes": synthetic.clipped if synthetic else 0,
            "mobil_asked": len(run.mobil_commands)}
    if not stats:
        return info
    return recording_stats(out, rid, recipe_name(recipe), **info)


def _write_generator_record(out: Path, rid: str, job: dict) -> None:
    """``sumo_truth/XX_generator.json``: what wrote recording ``rid`` (the job, the generator's
    code digest, the git checkout) and the sha256 of its files, so that a copy of the data can be
    told apart from another made by other code (:mod:`sumo_dncimm.common.provenance`)."""
    files = {name.format(rid=rid): out / name.format(rid=rid)
             for name in (RECORDING_META_FILE, TRACKS_META_FILE, TRACKS_FILE)}
    files[f"{TRUTH_DIR}/{TRUTH_FILE.format(rid=rid)}"] = out / TRUTH_DIR / TRUTH_FILE.format(rid=rid)
    record = generated_record(job, files)
    write_text(out / TRUTH_DIR / GENERATOR_FILE.format(rid=rid), json.dumps(record, indent=1, sort_keys=True) + "\n")


def _worker_command(job: dict) -> list[str]:
    """The worker's command line: the job as one JSON argument (generate_recording's keywords)."""
    return [sys.executable, "-m", "sumo_dncimm.generator.worker", json.dumps(job, sort_keys=True)]


def _worker_env() -> dict[str, str]:
    env = dict(os.environ)
    # The worker must import this package even when it is not installed.
    root = str(Path(__file__).resolve().parents[2])
    env["PYTHONPATH"] = root + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else "")
    env.setdefault("OMP_NUM_THREADS", "1")
    return env


def _remove_partial(out: Path, rids: list[str]) -> None:
    """Remove what failed workers left: their recordings' files and run folders."""
    for rid in rids:
        for name in (RECORDING_META_FILE, TRACKS_META_FILE, TRACKS_FILE):
            for path in (out / name.format(rid=rid), partial_path(out / name.format(rid=rid))):
                path.unlink(missing_ok=True)
        (out / TRUTH_DIR / TRUTH_FILE.format(rid=rid)).unlink(missing_ok=True)
        (out / TRUTH_DIR / GENERATOR_FILE.format(rid=rid)).unlink(missing_ok=True)
    for tmp in out.glob(".sumo-run-*"):
        shutil.rmtree(tmp, ignore_errors=True)


def _run_workers(jobs: list[dict], n_workers: int, progress) -> list[RecordingStats]:
    """Run one fresh Python process per recording, ``n_workers`` at a time.

    Plain subprocesses rather than multiprocessing: libsumo wants a process of its
    own, and this works whatever the caller is (a script read from stdin, a
    notebook, a threaded server) without re-importing the caller's main module.
    """
    env = _worker_env()
    pending = list(jobs)
    running: list[tuple[dict, subprocess.Popen]] = []
    results: list[RecordingStats] = []
    try:
        while pending or running:
            while pending and len(running) < n_workers:
                job = pending.pop(0)
                # stderr to a file: a full pipe would stall a chatty worker
                err = tempfile.TemporaryFile(mode="w+")
                proc = subprocess.Popen(_worker_command(job), env=env, stdout=subprocess.PIPE,
                                        stderr=err, text=True)
                proc.err_file = err  # type: ignore[attr-defined]
                running.append((job, proc))
            job, proc = running[0]
            for j, p in running:  # collect whichever finished first
                if p.poll() is not None:
                    job, proc = j, p
                    break
            else:
                time.sleep(WORKER_POLL)
                continue
            stdout, _ = proc.communicate()
            proc.err_file.seek(0)  # type: ignore[attr-defined]
            stderr = proc.err_file.read()  # type: ignore[attr-defined]
            proc.err_file.close()  # type: ignore[attr-defined]
            running.remove((job, proc))
            if proc.returncode != 0:
                failed = [f"{j['index']:02d}" for j in [job] + [r[0] for r in running]]
                for _, p in running:
                    p.kill()
                    p.wait()
                running.clear()
                _remove_partial(Path(job["out_dir"]), failed)
                raise RuntimeError(f"recording {job['index']:02d} failed (exit {proc.returncode}): "
                                   f"{stderr.strip()[-2000:]}")
            info = json.loads(stdout.strip().splitlines()[-1])
            st = recording_stats(Path(job["out_dir"]), f"{job['index']:02d}", recipe_name(job["recipe"]), **info)
            results.append(st)
            if progress is not None:
                progress(st.line())
    finally:
        for _, p in running:
            p.kill()
            p.wait()
    return results


def _demand_per_layout(demand) -> dict[str, float]:
    """Demand [veh/h per carriageway] by layout name, checked."""
    if isinstance(demand, Mapping):
        unknown = set(map(str, demand)) - set(LANES_TO_LAYOUT)
        if unknown or not demand:
            raise ValueError(f"demand keys must be lanes per direction {sorted(LANES_TO_LAYOUT)}, "
                             f"got {sorted(map(str, demand))}")
        values = {str(k): v for k, v in demand.items()}
    else:
        values = {lanes: demand for lanes in LANES_TO_LAYOUT}
    out = {}
    for lanes, v in values.items():
        if isinstance(v, bool) or not isinstance(v, (int, float, np.floating, np.integer)) \
                or not 0 < v <= MAX_DEMAND:
            raise ValueError(f"demand must be in (0, {MAX_DEMAND:.0f}] vehicles/h per carriageway, "
                             f"got {v!r}")
        out[LANES_TO_LAYOUT[lanes]] = float(v)
    for lanes, name in LANES_TO_LAYOUT.items():
        out.setdefault(name, float("nan"))  # a layout without a demand is refused below
    return out


def generate(out_dir: str | Path, recordings: int = 1, minutes: float | str = 5.0,
             lanes: str = "mixed", demand: float | Mapping[str, float] | None = 3000.0, seed: int = 0,
             progress: Callable[[str], None] | None = None,
             workers: int | None = None, position_noise: float = POSITION_NOISE_SD,
             locations: str | list[int] | None = None, traffic: str = "free",
             lateral: LateralOptions | str | None = None, first_id: int = 1) -> list[RecordingStats]:
    """Generate ``recordings`` highD-format recordings into ``out_dir``.

    Writes ``XX_recordingMeta.csv``, ``XX_tracksMeta.csv``, ``XX_tracks.csv`` for
    XX = first_id .. first_id + N - 1 (default 01..N; recording k of a seed is the same
    file whichever run wrote it, so a second run with another ``first_id`` adds
    recordings, of other settings too, to the same folder) and SUMO's own lane changes to ``sumo_truth/XX_laneChanges.csv``
    (id, frame of the first row in the new lane, SUMO fromLane/toLane index,
    direction left/right).

    minutes: recorded minutes per recording (after a warm-up that is not recorded),
    or ``"highd"``: drawn per recording over highD's 389-1,251 s.
    lanes: ``"2"`` (2+2 road), ``"3"`` (3+3) or ``"mixed"`` (alternating, the first
    drawn from the seed). demand: vehicles per hour *per carriageway* (each
    direction gets that flow), or a mapping ``{"2": ..., "3": ...}`` by lanes per
    direction. A 2+2 road of this model is near capacity at 3000: its cars slow
    to ~24 m/s; ~2000 gives free traffic like highD's 2-lane roads.
    locations: instead of ``lanes``, highD locations (``"1-6"``, ``"6"``, ``[1, 3]``,
    ``"mixed"``: drawn in proportion to highD's recordings per location, or ``"highd"``:
    recording k at the location of highD's recording k), each
    recording with its own cross-section drawn within the location's envelope
    (:mod:`.locations`); ``demand=None`` takes each location's own demand range.
    traffic: ``"free"``, ``"congested"`` (a downstream bottleneck and a demand above
    its capacity: queues and stop-and-go through the section) or ``"mixed"``
    (per recording, with the location's share of congested highD recordings; on
    ``lanes`` layouts half of them).
    seed: the same arguments give byte-identical files. progress: called with one
    line per finished recording. workers: parallel processes (default: CPU count).
    position_noise: sd [m] of the sensor's independent Gaussian error on the written x
    and y of every row (default 0.03, see :mod:`sumo_dncimm.sensor`); velocities,
    accelerations, laneId, neighbours and gaps stay from the true motion (0: none).
    lateral: the drivers' lateral model, a :class:`.drivers.LateralOptions` or a model
    name (``"sublane"`` default, ``"synthetic"``, ``"sumo"``: SUMO's own as before; with
    ``position_noise=0`` the files of earlier versions).
    Returns the per-recording figures, computed from the written files.
    """
    if not isinstance(recordings, (int, np.integer)) or not 1 <= recordings <= MAX_RECORDINGS:
        raise ValueError(f"recordings must be a whole number in 1..{MAX_RECORDINGS}, got {recordings!r}")
    if not isinstance(first_id, (int, np.integer)) or not 1 <= first_id <= MAX_RECORDINGS - recordings + 1:
        raise ValueError(f"first_id must be a whole number in 1..{MAX_RECORDINGS - recordings + 1} "
                         f"(ids up to {MAX_RECORDINGS}), got {first_id!r}")
    if minutes != "highd" and (isinstance(minutes, str) or not minutes > 0):
        raise ValueError(f"minutes must be positive or 'highd', got {minutes!r}")
    if lanes not in ("2", "3", "mixed"):
        raise ValueError(f"lanes must be '2', '3' or 'mixed', got {lanes!r}")
    noise = check_noise_sd(position_noise)
    options = (LateralOptions(lateral) if isinstance(lateral, str) else lateral or LateralOptions()).checked()
    if not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ValueError(f"seed must be a non-negative whole number, got {seed!r}")
    if minutes != "highd" and minutes * 60.0 / STEP_LENGTH < 1:
        raise ValueError(f"minutes={minutes!r} is shorter than one frame")
    # Recordings first_id.. are planned as the tail of a run of first_id - 1 + N: recording k
    # of a seed is the same file whichever run wrote it.
    n_plan = int(first_id) - 1 + int(recordings)
    if locations is not None:
        ids = parse_locations(locations) if isinstance(locations, str) else list(locations)
        if demand is not None:
            demand = _demand_per_layout(demand)[LANES_TO_LAYOUT["3"]]  # one number for every location
            if demand != demand:
                raise ValueError("with locations, demand is one number or None (each location's own)")
        plans = plan_recordings(n_plan, int(seed), traffic, minutes, locations=ids,
                                demand_of=lambda _: demand)[first_id - 1:]
    else:
        per_layout = _demand_per_layout(3000.0 if demand is None else demand)
        names = layouts_for(n_plan, lanes, int(seed))
        missing = sorted({n for n in names if per_layout[n] != per_layout[n]})
        if missing:
            raise ValueError(f"no demand given for {missing}")
        plans = plan_recordings(n_plan, int(seed), traffic, minutes, layouts=names,
                                demand_of=per_layout.__getitem__)[first_id - 1:]
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    jobs = [{"out_dir": str(out), "index": i + first_id, "layout_name": plans[i].get("layout") or
             f"location{plans[i]['location']}", "minutes": float(plans[i]["minutes"]),
             "demand": float(plans[i]["demand"]), "seed": int(seed), "position_noise": noise,
             "recipe": plans[i], "lateral": options.as_dict()} for i in range(recordings)]
    n_workers = max(1, min(workers or os.cpu_count() or 1, len(jobs)))
    results = _run_workers(jobs, n_workers, progress)
    return sorted(results, key=lambda s: s.recording)
