"""The run record of a co-simulation: ``run.json`` (what ran, with what, how it went) and
``faults.csv`` (trouble during the run: logged, not fatal)."""
from __future__ import annotations

import platform
import time
from pathlib import Path

import pandas as pd
import torch

from ..common.files import atomic_write, write_json
from ..common.version import __version__


class FaultLog:
    """Trouble during a run, logged, not fatal: a vehicle left out of a step (the reason:
    no lane, unknown edge, non-finite state, ...; once per spell), a track that ended other
    than by arriving at its route's end (removed, ended early), a teleport, a collision
    (once per pair and spell), a move the replay could not make."""

    def __init__(self):
        self.rows: list[tuple[float, str, str, str]] = []
        self.counts: dict[str, int] = {}

    def add(self, time_s: float, vehicle: str, kind: str, detail: str = "") -> None:
        self.rows.append((time_s, vehicle, kind, detail))
        self.counts[kind] = self.counts.get(kind, 0) + 1

    def write(self, path: Path) -> None:
        with atomic_write(path) as tmp:
            pd.DataFrame(self.rows, columns=["time", "vehicle", "kind", "detail"]).to_csv(tmp, index=False)


STEP_PARTS = ("read", "predict", "faults", "write", "log")
# read: SumoWorld.read (libsumo's getters, the tables, lane geometry); predict: features,
# bank, decision rule; faults: teleports, collisions, departures; write: the parameter and
# colour writes; log: the prediction log.
LIBSUMO_CALLS = "libsumo_calls"  # the time inside libsumo's per-vehicle getters and setters of
# read and write (a part of those two): what a hook whose model cost nothing would still spend


def parts_line(summary: dict) -> str:
    """The hook's time by part as shares, for the terminal: ``"of the hook's time: read 21%,
    predict 55%, ...; inside libsumo's calls 25%"`` ("" when the summary has no parts or no time)."""
    parts, total = summary.get("hook_seconds_by_part"), summary.get("hook_seconds") or 0.0
    if not parts or total <= 0:
        return ""
    shares = ", ".join(f"{k} {100 * parts[k] / total:.0f}%" for k in STEP_PARTS if k in parts)
    return f"of the hook's time: {shares}; inside libsumo's calls {100 * parts.get(LIBSUMO_CALLS, 0.0) / total:.0f}%"


class RunRecord:
    """Counts a run's steps and the hook's time, collects its faults and meta data, and
    writes ``run.json`` / ``faults.csv`` into ``out`` (nothing when ``out`` is None).

    ``model`` (file hash, variant, split and the configuration it was trained with),
    ``settings`` (the run's: horizons, neighbour search, ...) and ``config`` (the whole
    configuration of this process) are recorded as given; ``meta`` entries (mode,
    recording, command, ...) come first in run.json and may be added during the run.
    """

    def __init__(self, out: Path | None, model: dict, settings: dict, config: dict, meta: dict | None = None):
        self.out = out
        self.model, self.settings, self.config = model, settings, config
        self.meta = {"created": time.strftime("%Y-%m-%dT%H:%M:%S"), **(meta or {})}
        self.faults = FaultLog()
        self.steps = 0
        self.vehicle_steps = 0  # vehicles predicted (= logged), summed over steps
        self.excluded_vehicle_steps = 0  # vehicles left out of a step, summed over steps
        self.seconds = 0.0
        self.parts = dict.fromkeys(STEP_PARTS + (LIBSUMO_CALLS,), 0.0)  # [s] the hook's time by part, summed
        self.first_time: float | None = None  # [s] simulation time of the first step the hook ran
        self.last_time: float | None = None  # [s] and of the last (the log's last time)

    def count(self, vehicles: int, seconds: float, time_s: float | None = None, excluded: int = 0,
              parts: dict | None = None) -> None:
        """One step at simulation time ``time_s`` of ``vehicles`` predicted vehicles (and
        ``excluded`` left out) that took the hook ``seconds`` (``parts``: of them, seconds
        by STEP_PARTS)."""
        if parts:
            for k, v in parts.items():
                self.parts[k] += v
        self.steps += 1
        self.vehicle_steps += vehicles
        self.excluded_vehicle_steps += excluded
        self.seconds += seconds
        if time_s is not None:
            if self.first_time is None:
                self.first_time = time_s
            self.last_time = time_s

    def summary(self) -> dict:
        per = self.seconds / self.vehicle_steps * 1e6 if self.vehicle_steps else float("nan")
        return {"steps": self.steps, "vehicle_steps": self.vehicle_steps,
                "excluded_vehicle_steps": self.excluded_vehicle_steps,
                "first_step_time_s": self.first_time, "last_step_time_s": self.last_time,
                "hook_seconds": self.seconds, "hook_us_per_vehicle_step": per,
                "hook_seconds_by_part": {k: round(v, 6) for k, v in self.parts.items()},
                "faults": dict(self.faults.counts)}

    def write(self, finished: bool, sumo_version: str | None, interface: str,
              interrupted: str | None = None, closing: bool = False) -> None:
        """run.json (at the end after faults.csv: a closed run's run.json means all is
        written); ``sumo_version`` None keeps the last known. ``finished``: the run went
        to its end; ``interrupted``: else what ended it (a signal's name, an exception's
        type); ``closing``: this is the last write (faults.csv is written first)."""
        if self.out is None:
            return
        self.meta["sumo_version"] = sumo_version or self.meta.get("sumo_version", "unknown")
        if closing:
            self.faults.write(self.out / "faults.csv")
        write_json(self.out / "run.json", {
            **self.meta, "finished": finished, "interrupted": interrupted, "closed": closing,
            "model": self.model, "settings": self.settings, "config": self.config,
            "versions": {"sumo_dncimm": __version__, "torch": torch.__version__,
                         "python": platform.python_version(), "interface": interface},
            "summary": self.summary(),
        }, default=str)
