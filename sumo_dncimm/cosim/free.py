"""Free traffic: SUMO's own drivers on a shipped highway at a chosen demand, hook on.

The drivers are the generator's (one vType each: sizes, desired speeds, car following
and sublane lane-change behaviour drawn per vehicle; the lateral model of
``generator/drivers.py`` with its abandoned-manoeuvre controller), so free mode and the
generated recordings are the same traffic. After a warm-up the hook is attached; ground truth
comes from the lane crossings observed in the run (the lane of the vehicle centre
changes), and SUMO's own lane-change wish (``getLaneChangeState``) is logged and
scored beside the model's.

The recorded section of the network (image x in ``sectionX``, 420 m) is measured as a
detector would: every step the vehicles whose centre is in it, with their speeds
(``section.parquet``, column ``in_section``), giving the section's density, space-mean
speed and flow. On a network with a downstream bottleneck (``highway3x3-bottleneck``:
the outer lane zips into its neighbour 150 m after the section) only the rows up to the
section's downstream end are scored (lead-in and section, also in ``section.parquet``):
at the zipper SUMO moves vehicles across a lane without a manoeuvre.
"""
from __future__ import annotations

import json
import time
from pathlib import Path
from typing import NamedTuple

import numpy as np
import pandas as pd
import traci
from traci.constants import VAR_POSITION, VAR_SPEED

from highd_import.events import crossings, lane_change_class
from highd_import.roadframe import RoadGeometry

from .. import settings
from ..common.errors import InputError
from ..common.sumo_home import sumo_binary
from ..generator.demand import draw_fleet_and_write_routes
from ..generator.drivers import SYNTHETIC_MODELS, AbandonController, LateralOptions, lateral_rng
from ..generator.simulate import lane_centre_distance
from ..generator.networks import NETWORKS_DIR, load_layout
from ..progress import Progress
from ..sources.recording import RecordingData
from . import signals
from .hook import DNCIMMListener
from .log import read_log

WARMUP_S = 120.0  # [s] SUMO alone before the hook starts: the road fills
LATERAL_RESOLUTION = 0.25  # [m] sublane width of a layout that names none
SECTION_FILE = "section.parquet"


def resolve_network(name: str | Path) -> tuple[str, dict]:
    """A shipped network by name (``highway3x3``) or path (``networks/highway3x3``)."""
    path = Path(name)
    folder = path if (path / "layout.json").exists() else NETWORKS_DIR / path.name
    if not (folder / "layout.json").exists():
        shipped = sorted(p.name for p in NETWORKS_DIR.iterdir() if (p / "layout.json").exists())
        raise InputError(f"unknown network '{name}'", column="--network",
                         expected="one of " + ", ".join(shipped))
    return folder.name, load_layout(folder.name, folder.parent)


def free_command(layout: dict, routes: Path, seed: int, end: float, sublane: bool, gui: bool,
                 out: Path, fcd: bool) -> list[str]:
    cmd = [sumo_binary("sumo-gui" if gui else "sumo"), "-n", layout["netPath"], "-r", str(routes),
           "--step-length", f"{settings.DT}", "--seed", str(seed), "--end", f"{end:.2f}",
           "--collision.action", "warn", "--time-to-teleport", "-1", "--no-step-log", "true",
           "--duration-log.disable", "true", "--no-warnings", "true"]
    if sublane:
        cmd += ["--lateral-resolution", f"{layout.get('lateralResolution', LATERAL_RESOLUTION)}"]
    if gui:
        cmd += ["--start", "true", "--quit-on-end", "true", "--delay", "0"]
    if fcd:
        cmd += ["--fcd-output", str(out / "fcd.xml"),
                "--fcd-output.params", "dncimm.pLK,dncimm.pLCL,dncimm.pLCR,dncimm.intention"]
    return cmd


def free(network: str, demand: float, minutes: float, model=None, out: str | Path = "run",
         seed: int = settings.SEED, sublane: bool = True, log_format: str = "parquet",
         gui: bool = False, fcd: bool = False, warmup: float = WARMUP_S, progress: bool = True,
         lateral: LateralOptions | None = None, position_noise: float = 0.0, parameters: str = "all",
         decision=None) -> dict:
    """Run free traffic with the hook; returns the run summary (see :func:`score_free`).

    The drivers are the generator's (``generator.drivers``): ``lateral`` defaults to the
    ``sublane`` model, abandoned manoeuvres sent by the same controller (not with
    ``sublane=False``: SUMO's plain model has no lateral positions to move).
    """
    lateral = (lateral or LateralOptions()).checked()
    if lateral.model in SYNTHETIC_MODELS:
        raise InputError(f"the {lateral.model} lateral model rewrites recordings after the run", column="lateral",
                         expected="sublane or sumo in co-simulation")
    name, layout = resolve_network(network)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(np.random.SeedSequence([seed, 1]))
    end = warmup + minutes * 60.0
    routes = out / "routes.rou.xml"
    ramps = layout.get("ramps", {})
    fleet = draw_fleet_and_write_routes(
        rng, demand, end, routes, routes={1: layout["edges"]["upper"], 2: layout["edges"]["lower"]},
        ramp=(ramps["upper"], RAMP_SHARE) if "upper" in ramps else None,
        lateral=lateral, lateral_seed=[seed, 1, 3], lane_width=lane_centre_distance(layout))
    controller = AbandonController(lateral.abandon_rate if sublane and lateral.model == "sublane" else 0.0,
                                   lateral_rng([seed, 1, 3, 1]), settings.DT)
    if gui:
        conn = traci
    else:
        import libsumo as conn  # imported when a run asks for it: it loads SUMO
    cmd = free_command(layout, routes, seed, end + settings.DT, sublane, gui, out, fcd)
    conn.start(cmd)
    warm_steps = int(round(warmup / settings.DT))
    steps = int(round(minutes * 60.0 / settings.DT))
    t0 = time.perf_counter()
    ended = None  # what stopped the run early, if anything
    try:
        for _ in range(warm_steps):
            conn.simulationStep()
            controller.step(conn)
        hook = DNCIMMListener(model, out, conn, log_format=log_format, colour=gui, sumo_intention=True,
                              position_noise=position_noise, parameters=parameters, decision=decision,
                              meta={"mode": "free", "network": name, "demand_veh_per_h": demand,
                                    "minutes": minutes, "seed": seed, "sublane": sublane,
                                    "lateral": lateral.as_dict(),
                                    "warmup_s": warmup, "vehicles_drawn": len(fleet), "command": cmd,
                                    "score_section_only": "bottleneck" in layout})
        conn.addStepListener(hook)
        section = SectionDetector(conn, layout, fleet)
        bar = Progress(steps, f"free {name} {demand:g} veh/h", "steps") if progress else None
        for _ in range(steps):
            conn.simulationStep()
            section.step()
            controller.step(conn)
            if bar:
                bar.update()
        if bar:
            bar.close()
    except BaseException as exc:  # a signal (see signals.stop_on_signals), Ctrl-C, an error
        ended = signals.ended_by(exc)
        raise
    finally:
        wall = time.perf_counter() - t0
        if "hook" in locals():
            simulated = hook.record.last_time or 0.0  # the last step the hook ran (the log's last time)
            hook.add_meta(wall_seconds=wall, simulated_seconds=simulated,
                          real_time_factor=simulated / wall if wall > 0 else None)
        summary = hook.close(interrupted=ended) if "hook" in locals() else {}
        try:
            conn.close()
        except Exception:
            pass
    road_km = 2 * layout_length_km(layout)
    lanes = sum(len(w) for w in layout["laneWidths"].values())
    mean_vehicles = summary.get("vehicle_steps", 0) / max(summary.get("steps", 1), 1)
    summary.update(wall_seconds=wall, network=name, demand=demand, mean_vehicles=mean_vehicles,
                   density_veh_per_km_lane=mean_vehicles / (road_km * lanes / 2))
    if "section" in locals():
        summary.update(section.write(out / SECTION_FILE, score_section_only="bottleneck" in layout))
    return summary


RAMP_SHARE = 0.12  # [-] of the upper carriageway's vehicles entering by an on-ramp (location 6)


class SectionDetector:
    """Every step (subscriptions: one batched read per step) the vehicles whose centre is
    upstream of the section's downstream end: frame, vehicle, speed, carriageway and
    whether the centre is in the section."""

    def __init__(self, conn, layout: dict, fleet):
        self.conn, self.vars = conn, (VAR_POSITION, VAR_SPEED)
        self.x0, self.x1 = layout["sectionX"]
        self.half = 0.5 * fleet.length
        self.sign = np.where(fleet.direction == 2, 1.0, -1.0)
        self.direction = fleet.direction
        self.lanes = sum(len(w) for w in layout["laneWidths"].values())
        self.rows: list[tuple[np.ndarray, ...]] = []
        self.steps = 0
        for vid in conn.vehicle.getIDList():
            conn.vehicle.subscribe(vid, self.vars)

    def step(self) -> None:
        v = self.conn.vehicle
        for vid in self.conn.simulation.getDepartedIDList():
            v.subscribe(vid, self.vars)
        self.steps += 1
        res = v.getAllSubscriptionResults()
        if not res:
            return
        idx = np.fromiter(map(int, res.keys()), np.int64, len(res))
        vals = list(res.values())
        pos, speed = self.vars
        xc = np.fromiter((r[pos][0] for r in vals), float, len(vals)) - self.sign[idx] * self.half[idx]
        upstream = np.where(self.sign[idx] > 0, xc <= self.x1, xc >= self.x0)  # not yet past the section
        inside = upstream & (xc >= self.x0) & (xc <= self.x1)
        frame = int(round(self.conn.simulation.getTime() / settings.DT))
        sp = np.fromiter((r[speed] for r in vals), float, len(vals))
        self.rows.append((np.full(int(upstream.sum()), frame, np.int64), idx[upstream], sp[upstream],
                          inside[upstream]))

    def write(self, path: Path, score_section_only: bool) -> dict:
        """Write the rows; return the section's density [veh/km/lane], space-mean speed [m/s]
        and flow [veh/h/lane] over the run."""
        cols = [np.concatenate(c) for c in zip(*self.rows)] if self.rows else \
            [np.zeros(0, np.int64)] * 2 + [np.zeros(0), np.zeros(0, bool)]
        frame, vehicle, speed, inside = cols
        pd.DataFrame({"frame": frame, "vehicle": vehicle.astype(str), "speed": speed,
                      "direction": self.direction[vehicle.astype(np.int64)].astype(np.int8),
                      "in_section": inside}).to_parquet(path, index=False)
        km_lanes = (self.x1 - self.x0) / 1000.0 * self.lanes
        speed = speed[inside]
        density = len(speed) / max(self.steps, 1) / km_lanes
        mean_speed = float(np.mean(speed)) if len(speed) else float("nan")
        return {"section_density_veh_per_km_lane": density, "section_speed_m_s": mean_speed,
                "section_flow_veh_per_h_lane": density * mean_speed * 3.6,
                "section_min_speed_m_s": float(np.min(speed)) if len(speed) else float("nan"),
                "section_slow_share": float(np.mean(speed < 5.0)) if len(speed) else float("nan"),
                "score_section_only": bool(score_section_only)}


def _section_rows(run: Path):
    """(frame:vehicle) keys of the rows up to the section's end, if this run scores only those."""
    meta = run / "run.json"
    if not (run / SECTION_FILE).exists() or not meta.exists():
        return None
    info = json.loads(meta.read_text())
    if not info.get("score_section_only"):
        return None
    sec = pd.read_parquet(run / SECTION_FILE, columns=["frame", "vehicle"])
    return set((sec["frame"].astype(str) + ":" + sec["vehicle"].astype(str)).tolist())


def layout_length_km(layout: dict) -> float:
    x0, x1 = layout["sectionX"]
    return (layout["leadIn"] + (x1 - x0) + layout["leadOut"]) / 1000.0


class FreeRunLog(NamedTuple):
    """A free run's log as a recording: ``rec`` (tracks = vehicles numbered 1.. in the
    sorted order of their SUMO ids ``vehicle_names``, laneId = lane from the right), the
    posteriors ``log_mu [N, H, 3]`` of its rows and SUMO's own wish ``[N]`` (0 LK, 1 LCL, 2 LCR)."""

    rec: RecordingData
    log_mu: np.ndarray
    wish: np.ndarray
    vehicle_names: np.ndarray


def run_as_recording(run: Path, horizons=settings.HORIZONS_S) -> FreeRunLog:
    """The free run's log as a recording (see :class:`FreeRunLog`)."""
    log = read_log(run)
    section = _section_rows(run)
    if section is not None:  # score only the road up to the section's end (not the bottleneck)
        key = log["frame"].astype(np.int64).astype(str) + ":" + log["vehicle"].astype(str)
        log = log[key.isin(section)]
    if len(log) == 0:
        raise InputError("the run logged no vehicles", file=run, expected="a longer or busier run")
    log = log.sort_values(["vehicle", "frame", "horizon"], kind="stable")
    codes, uniques = pd.factorize(log["vehicle"], sort=True)
    log["id"] = codes + 1
    H = len(horizons)
    first_h = log[log["horizon"] == horizons[0]].reset_index(drop=True)
    table = pd.DataFrame({"id": first_h["id"].to_numpy(np.int64), "frame": first_h["frame"].to_numpy(np.int64),
                          "laneId": first_h["lane"].to_numpy(np.int64), "d": first_h["d"].to_numpy()})
    p = log[["pLK", "pLCL", "pLCR"]].to_numpy(np.float64).reshape(len(table), H, 3)
    log_mu = np.log(np.maximum(p, 1e-30)).astype(np.float32)
    wish = first_h["sumo_intention"].map({"LK": 0, "LCL": 1, "LCR": 2}).to_numpy() \
        if "sumo_intention" in first_h else np.zeros(len(table), np.int64)
    events = crossings(table["id"].to_numpy(), table["frame"].to_numpy(), table["laneId"].to_numpy())
    # lane index counts from the right: up is left, as laneId on direction 1
    events["cls"] = lane_change_class(np.ones(len(events)), events["fromLane"].to_numpy(),
                                      events["toLane"].to_numpy())
    road = RoadGeometry.from_markings([0.0, 1.0], [2.0, 3.0])  # unused by scoring
    rec = RecordingData(rid=run.name, table=table, events=events, road=road, frame_rate=settings.FRAME_RATE,
                        folder=run)
    return FreeRunLog(rec, log_mu, wish, np.asarray(uniques))
