"""Replay: an imported highD-format recording driven through SUMO, with the hook on.

Each track enters at its first frame (from the route file ``import`` wrote: its own
vType, its highD id, its first recorded position and speed) and from then on is placed
exactly on its recorded trajectory every step (``moveToXY`` with keepRoute=2, heading
along the lane, the recorded speed set with ``setSpeed``); it is removed after its last
frame. SUMO's own control of these vehicles is off (speed mode 0, lane-change mode 0).
After the run the log is scored against the recording's ``events.csv``.
"""
from __future__ import annotations

import time
from pathlib import Path

import numpy as np
import traci

from .. import settings
from ..common.errors import InputError
from ..common.sumo_home import sumo_binary
from ..progress import Progress
from ..sources.recording import RecordingData, load_imported
from . import signals
from .hook import DNCIMMListener
from .log import logged_posteriors, read_log

FCD_PARAMS = ("dncimm.pLK", "dncimm.pLCL", "dncimm.pLCR", "dncimm.intention")


def _connection(gui: bool):
    """traci for sumo-gui, else libsumo (imported when a run asks for it: it loads SUMO)."""
    if gui:
        return traci
    import libsumo

    return libsumo


class ReplayPlan:
    """Per frame: which vehicles to move where, and which to remove after the step."""

    def __init__(self, rec: RecordingData):
        t = rec.table
        ids = t["id"].to_numpy()
        frames = t["frame"].to_numpy()
        direction = t["direction"].to_numpy()
        half = 0.5 * t["length"].to_numpy().astype(np.float64)
        forward = direction == 2
        # SUMO places the front bumper; highD gives the centre. SUMO y = -image y.
        self.x = np.where(forward, t["x"].to_numpy() + half, t["x"].to_numpy() - half)
        self.y = -t["y"].to_numpy()
        self.angle = np.where(forward, 90.0, 270.0)
        self.speed = np.maximum(t["v_s"].to_numpy(), 0.0)
        # edge hint: the edge under the front bumper (a carriageway may be a chain of edges)
        self.edge = rec.road.edge_at(direction, t["s"].to_numpy() + half)
        self.vid = ids.astype(str)
        order = np.argsort(frames, kind="stable")
        self.frame_sorted = frames[order]
        self.order = order
        self.first = rec.tracks.is_first()
        self.last = rec.tracks.is_last()
        self.frames = int(frames.max())
        self.bounds = np.searchsorted(self.frame_sorted, np.arange(1, self.frames + 2))

    def rows(self, frame: int) -> np.ndarray:
        return self.order[self.bounds[frame - 1]:self.bounds[frame]]


def sumo_command(rec: RecordingData, gui: bool, out: Path, fcd: bool, extra: list[str] | None) -> list[str]:
    cfg = rec.folder / f"{rec.rid}.sumocfg"
    if not cfg.exists():
        raise InputError("no SUMO configuration", file=cfg, expected="a folder written by 'sumo-dncimm import'")
    cmd = [sumo_binary("sumo-gui" if gui else "sumo"), "-c", str(cfg), "--no-step-log", "true",
           "--duration-log.disable", "true"]
    if gui:
        cmd += ["--start", "true", "--quit-on-end", "true", "--delay", "0"]
    if fcd:
        cmd += ["--fcd-output", str(out / "fcd.xml"), "--fcd-output.params", ",".join(FCD_PARAMS)]
    return cmd + (extra or [])


def replay(folder: str | Path, model=None, out: str | Path = "run", log_format: str = "parquet",
           gui: bool = False, fcd: bool = False, neighbours: str = "geometry",
           sumo_args: list[str] | None = None, progress: bool = True, position_noise: float = 0.0,
           parameters: str = "all", decision=None) -> dict:
    """Replay the imported recording in ``folder`` with the hook; returns the run summary
    (timings, faults) with the metrics under ``metrics``."""
    folder, out = Path(folder), Path(out)
    rec = load_imported(folder)
    plan = ReplayPlan(rec)
    out.mkdir(parents=True, exist_ok=True)
    conn = _connection(gui)
    cmd = sumo_command(rec, gui, out, fcd, sumo_args)
    conn.start(cmd)
    hook = DNCIMMListener(model, out, conn, neighbours=neighbours, log_format=log_format,
                          colour=gui, position_noise=position_noise, parameters=parameters, decision=decision,
                          meta={"mode": "replay", "recording": rec.rid, "source": str(folder.resolve()),
                                "command": cmd})
    conn.addStepListener(hook)
    v = conn.vehicle
    exc_type = conn.TraCIException if hasattr(conn, "TraCIException") else Exception
    bar = Progress(plan.frames, f"replay {rec.rid}", "frames") if progress else None
    t0 = time.perf_counter()
    sumo_seconds = 0.0
    ended = None  # what stopped the run early, if anything
    try:
        for frame in range(1, plan.frames + 1):
            rows = plan.rows(frame)
            move = rows[~plan.first[rows]]
            now = (frame - 1) * settings.DT
            for vid, edge, x, y, angle, speed in zip(plan.vid[move].tolist(), plan.edge[move].tolist(),
                                                     plan.x[move].tolist(), plan.y[move].tolist(),
                                                     plan.angle[move].tolist(), plan.speed[move].tolist()):
                try:
                    v.moveToXY(vid, edge, -1, x, y, angle, 2)
                    v.setSpeed(vid, speed)
                except exc_type as err:  # e.g. removed by SUMO: logged, the run goes on
                    hook.faults.add(now, vid, "moveToXY refused", str(err))
            ts = time.perf_counter()
            conn.simulationStep()  # the hook runs at the end of it
            sumo_seconds += time.perf_counter() - ts
            for vid in conn.simulation.getDepartedIDList():
                v.setSpeedMode(vid, 0)
                v.setLaneChangeMode(vid, 0)
            ending = plan.vid[rows[plan.last[rows]]].tolist()
            hook.expect_removal(ending)  # the track ends here: not a fault (others SUMO ends are)
            for vid in ending:
                try:
                    v.remove(vid)
                except exc_type as err:
                    hook.faults.add(frame * settings.DT, vid, "remove failed", str(err))
            if bar:
                bar.update()
    except BaseException as exc:  # a signal (see signals.stop_on_signals), Ctrl-C, an error
        ended = signals.ended_by(exc)
        raise
    finally:
        wall = time.perf_counter() - t0
        if bar:
            bar.close()
        # The time simulated is that of the last step the hook ran (= the log's last time):
        # a stopped run says how far it got.
        simulated = hook.record.last_time or 0.0
        rtf = simulated / wall if wall > 0 else None
        hook.add_meta(wall_seconds=wall, simulated_seconds=simulated, real_time_factor=rtf,
                      frames=plan.frames, frames_run=hook.steps, step_seconds_incl_hook=sumo_seconds)
        summary = hook.close(interrupted=ended)
        try:
            conn.close()
        except Exception:
            pass
    summary.update(wall_seconds=wall, real_time_factor=rtf)
    return summary


def replay_log_posteriors(rec: RecordingData, run: Path, horizons=settings.HORIZONS_S) -> np.ndarray:
    """log_mu [N_rows, H, 3] of the recording's rows from a replay's prediction log."""
    log = read_log(run, ["frame", "vehicle", "horizon", "pLK", "pLCL", "pLCR"])
    return logged_posteriors(log, rec.tracks, horizons, fill=np.log(1 / 3))[0]
