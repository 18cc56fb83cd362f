"""One free SUMO simulation (libsumo) on a layout, read into numpy arrays.

libsumo runs one simulation per process: call :func:`run_simulation` in a worker
process of its own (``generate`` does).

What is recorded per vehicle and step, for vehicles whose centre is within
``WINDOW_MARGIN`` of the section (the margin provides the step before a vehicle
enters, for differences): SUMO's lane index, its lateral offset from the lane
centre, the front-bumper x, speed, lateral speed and acceleration.
"""
from __future__ import annotations

import os
import tempfile
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from traci.constants import (VAR_ACCELERATION, VAR_LANE_INDEX, VAR_LANEPOSITION_LAT,
                             VAR_POSITION, VAR_ROAD_ID, VAR_SPEED, VAR_SPEED_LAT)

from ..common.sumo_home import sumo_home

from .demand import TRUCK_SHARE, Fleet, draw_fleet_and_write_routes
from .drivers import AbandonController, LateralOptions, lateral_rng, sumo_lateral_args
from .mobil import MobilController
from .networks import SECTION_X_MAX, SECTION_X_MIN

STEP_LENGTH = 0.04  # [s] one step = one highD frame (25 Hz)
WARMUP = 120.0  # [s] simulated before frame 1: the slowest trucks pass the section and traffic settles
WINDOW_MARGIN = 5.0  # [m] beyond the section, > one step of travel at any speed
MAX_DEPART_DELAY = 60.0  # [s] a vehicle that cannot enter within this is dropped

# Read batched through subscriptions.
SUBSCRIBED = (VAR_POSITION, VAR_LANE_INDEX, VAR_LANEPOSITION_LAT, VAR_SPEED,
              VAR_SPEED_LAT, VAR_ACCELERATION, VAR_ROAD_ID)


def lane_offsets(layout: dict) -> dict[str, int]:
    """Per SUMO edge: the carriageway lane of its lane index 0 (a carriageway split into
    several edges, where its outer lane begins or ends, numbers its lanes per edge)."""
    return {edge: int(seg["laneOffset"]) for edge, seg in layout.get("segments", {}).items()}


@dataclass
class RawRun:
    """Recorded vehicle-steps (flat arrays, one entry per vehicle and frame)."""

    fleet: Fleet
    frame: np.ndarray  # 0 = the last warm-up step (history only), 1.. recorded frames
    vehicle: np.ndarray  # index into the fleet arrays (= int(SUMO id))
    x_front: np.ndarray  # [m] image x of the front-bumper centre
    lane: np.ndarray  # lane of the carriageway from the right, 0 = outer lane (SUMO's index + edge offset)
    pos_lat: np.ndarray  # [m] lateral offset of the vehicle from its lane centre, + = left
    speed: np.ndarray  # [m/s] along the lane
    speed_lat: np.ndarray  # [m/s] lateral speed of the last step, + = left
    accel: np.ndarray  # [m/s^2] along the lane
    lane_changes: np.ndarray  # SUMO's --lanechange-output: (vehicle, frame of the first step in the new lane, from, to)
    frames: int  # number of recorded frames
    departed: int = 0  # vehicles SUMO inserted
    collisions: int = 0  # vehicle-steps in a collision (SUMO's count; should be 0)
    mean_depart_delay: float = 0.0  # [s] insertion delay behind the drawn departure
    abandons_sent: int = 0  # abandoned manoeuvres the sublane controller commanded
    abandon_commands: np.ndarray | None = None  # (frame, vehicle, target offset [m]) of each command
    mobil_commands: np.ndarray | None = None  # (frame, vehicle, SUMO lane index asked for) of each
    # lane change the MOBIL controller asked for (``mobil`` drivers; empty otherwise)


def _sumo_args(net: str, routes: Path, lc_file: Path, seed: int, lateral_args: list[str],
               end: float) -> list[str]:
    return [
        "sumo", "-n", net, "-r", str(routes),
        "--step-length", f"{STEP_LENGTH}",
        *lateral_args,
        "--seed", str(seed),
        "--end", f"{end:.2f}",
        "--lanechange-output", str(lc_file),
        # A collision or jam teleport would cut a track in two: neither is wanted.
        "--collision.action", "warn", "--time-to-teleport", "-1",
        "--max-depart-delay", f"{MAX_DEPART_DELAY}",
        "--no-step-log", "true", "--no-warnings", "true",
        "--duration-log.disable", "true",
    ]


def _read_lane_changes(lc_file: Path, warmup_steps: int, offsets: dict[str, int]) -> np.ndarray:
    """SUMO's own log of lane changes as (vehicle, frame, from, to), lanes of the carriageway.

    SUMO logs a change with the time at the start of the step that made it; the
    vehicle is first seen in the new lane in the state after that step, one frame
    later.
    """
    out = []
    for _, el in ET.iterparse(lc_file):
        if el.tag == "change":
            step = int(round(float(el.get("time")) / STEP_LENGTH)) + 1
            frm_edge, frm = el.get("from").rsplit("_", 1)
            to_edge, to = el.get("to").rsplit("_", 1)
            frm = int(frm) + offsets.get(frm_edge, 0)
            to = int(to) + offsets.get(to_edge, 0)
            out.append((int(el.get("id")), step - warmup_steps, frm, to))
            el.clear()
    return np.array(out, dtype=np.int64).reshape(-1, 4)


def lane_centre_distance(layout: dict) -> float:
    """[m] the narrowest distance between adjacent lane centres of the layout."""
    widths = [np.asarray(w, dtype=float) for w in layout["laneWidths"].values()]
    return float(min(np.min(0.5 * (w[1:] + w[:-1])) if len(w) > 1 else w[0] for w in widths))


def run_simulation(layout: dict, minutes: float, demand: float, rng: np.random.Generator,
                   sumo_seed: int, workdir: Path | None = None, truck_share: float = TRUCK_SHARE,
                   ramp_share: float = 0.0, lateral: LateralOptions | None = None,
                   lateral_seed: list[int] | None = None) -> RawRun:
    """Simulate ``WARMUP`` + ``minutes`` on the layout's network and return the
    vehicle-steps near the section. ``rng`` draws the demand; ``sumo_seed`` seeds SUMO.
    ``ramp_share`` of the upper carriageway's vehicles enter by its on-ramp (layouts
    with a merging lane). ``lateral`` is the drivers' lateral model (default SUMO's own,
    ``sumo``), whose draws and controller use streams seeded by ``lateral_seed``."""
    sumo_home()
    import libsumo  # imported here: one simulation per process

    frames = int(round(minutes * 60.0 / STEP_LENGTH))
    warmup_steps = int(round(WARMUP / STEP_LENGTH))
    sim_end = (warmup_steps + frames) * STEP_LENGTH
    with tempfile.TemporaryDirectory(prefix=".sumo-run-", dir=workdir) as tmp:
        routes = Path(tmp) / "routes.rou.xml"
        lc_file = Path(tmp) / "lanechanges.xml"
        ramps = layout.get("ramps", {})
        ramp = (ramps["upper"], ramp_share) if ramp_share > 0 and "upper" in ramps else None
        options = lateral if lateral is not None else LateralOptions("sumo")
        fleet = draw_fleet_and_write_routes(
            rng, demand, sim_end, routes, truck_share=truck_share,
            routes={1: layout["edges"]["upper"], 2: layout["edges"]["lower"]}, ramp=ramp,
            lateral=options, lateral_seed=lateral_seed, lane_width=lane_centre_distance(layout))
        offsets = lane_offsets(layout)
        controller = AbandonController(options.abandon_rate if options.model == "sublane" else 0.0,
                                       lateral_rng(list(lateral_seed or [0]) + [1]), STEP_LENGTH)
        mobil = MobilController(lateral_rng(list(lateral_seed or [0]) + [2]), STEP_LENGTH) \
            if options.model == "mobil" else None
        half_len = 0.5 * fleet.length
        sign = np.where(fleet.direction == 2, 1.0, -1.0)  # image x of travel
        lo, hi = SECTION_X_MIN - WINDOW_MARGIN, SECTION_X_MAX + WINDOW_MARGIN
        chunks: list[tuple] = []
        departed, collisions, delay = 0, 0, 0.0
        libsumo.start(_sumo_args(layout["netPath"], routes, lc_file, sumo_seed,
                                 sumo_lateral_args(options.model, float(layout["lateralResolution"])),
                                 sim_end + STEP_LENGTH))
        try:
            vehicle_api = libsumo.vehicle
            for step in range(1, warmup_steps + frames + 1):
                libsumo.simulationStep()
                controller.step(libsumo)
                new = libsumo.simulation.getDepartedIDList()
                for vid in new:
                    vehicle_api.subscribe(vid, SUBSCRIBED)
                if mobil is not None:
                    mobil.depart(libsumo, new)
                    mobil.arrive(libsumo.simulation.getArrivedIDList())
                    mobil.step(libsumo)
                if new:
                    departed += len(new)
                    delay += step * STEP_LENGTH * len(new) - float(
                        np.sum(fleet.depart[np.fromiter(map(int, new), dtype=np.int64)]))
                collisions += libsumo.simulation.getCollidingVehiclesNumber()
                frame = step - warmup_steps
                if frame < 0:
                    continue
                res = vehicle_api.getAllSubscriptionResults()
                if not res:
                    continue
                idx = np.fromiter(map(int, res.keys()), dtype=np.int64, count=len(res))
                vals = list(res.values())
                x_front = np.fromiter((v[VAR_POSITION][0] for v in vals), dtype=float, count=len(vals))
                xc = x_front - sign[idx] * half_len[idx]
                keep = np.nonzero((xc >= lo) & (xc <= hi))[0]
                if len(keep) == 0:
                    continue
                sel = [vals[k] for k in keep]
                chunks.append((
                    np.full(len(keep), frame, dtype=np.int64), idx[keep], x_front[keep],
                    np.fromiter((v[VAR_LANE_INDEX] + offsets.get(v[VAR_ROAD_ID], 0) for v in sel)
                                if offsets else (v[VAR_LANE_INDEX] for v in sel),
                                dtype=np.int64, count=len(sel)),
                    np.fromiter((v[VAR_LANEPOSITION_LAT] for v in sel), dtype=float, count=len(sel)),
                    np.fromiter((v[VAR_SPEED] for v in sel), dtype=float, count=len(sel)),
                    np.fromiter((v[VAR_SPEED_LAT] for v in sel), dtype=float, count=len(sel)),
                    np.fromiter((v[VAR_ACCELERATION] for v in sel), dtype=float, count=len(sel)),
                ))
        finally:
            libsumo.close()
        lane_changes = _read_lane_changes(lc_file, warmup_steps, offsets)
    cols = [np.concatenate(c) if chunks else np.zeros(0) for c in zip(*chunks)] if chunks else \
        [np.zeros(0, dtype=np.int64)] * 2 + [np.zeros(0)] + [np.zeros(0, dtype=np.int64)] + [np.zeros(0)] * 4
    return RawRun(fleet, *cols, lane_changes=lane_changes, frames=frames, departed=departed,
                  collisions=collisions, mean_depart_delay=delay / max(departed, 1),
                  abandons_sent=controller.sent,
                  mobil_commands=_by_frame(mobil.commands if mobil is not None else [], warmup_steps),
                  abandon_commands=_by_frame(controller.commands, warmup_steps))


def _by_frame(commands, warmup_steps: int) -> np.ndarray:
    """[K, 3] (frame, vehicle, value) of a controller's (step, vehicle id, value) commands."""
    return np.array([(step - warmup_steps, int(v), value) for step, v, value in commands]).reshape(-1, 3)


def worker_env() -> None:
    """Environment for a worker process: SUMO_HOME set, one BLAS thread."""
    sumo_home()
    os.environ.setdefault("OMP_NUM_THREADS", "1")
