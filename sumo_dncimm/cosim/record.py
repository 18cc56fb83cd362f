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
    """Trouble during a run (teleport, collision, removal, refused move): logged, not fatal."""

    def __init__(self):
        self.rows: list[tuple[float, str, str, str]] = []
        self.counts: dict[str, int] = {}

    def add(self, time_s: float, vehicle: str, kind: str, detail: str = "") -> None:
        self.rows.append((time_s, vehicle, kind, detail))
        self.counts[kind] = self.counts.get(kind, 0) + 1

    def write(self, path: Path) -> None:
        with atomic_write(path) as tmp:
            pd.DataFrame(self.rows, columns=["time", "vehicle", "kind", "detail"]).to_csv(tmp, index=False)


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
        self.vehicle_steps = 0
        self.seconds = 0.0

    def count(self, vehicles: int, seconds: float) -> None:
        """One step of ``vehicles`` vehicles that took the hook ``seconds``."""
        self.steps += 1
        self.vehicle_steps += vehicles
        self.seconds += seconds

    def summary(self) -> dict:
        per = self.seconds / self.vehicle_steps * 1e6 if self.vehicle_steps else float("nan")
        return {"steps": self.steps, "vehicle_steps": self.vehicle_steps,
                "hook_seconds": self.seconds, "hook_us_per_vehicle_step": per,
                "faults": dict(self.faults.counts)}

    def write(self, finished: bool, sumo_version: str | None, interface: str) -> None:
        """run.json (at the end after faults.csv: a finished run.json means all is written);
        ``sumo_version`` None keeps the last known."""
        if self.out is None:
            return
        self.meta["sumo_version"] = sumo_version or self.meta.get("sumo_version", "unknown")
        if finished:
            self.faults.write(self.out / "faults.csv")
        write_json(self.out / "run.json", {
            **self.meta, "finished": finished, "model": self.model, "settings": self.settings,
            "config": self.config,
            "versions": {"sumo_dncimm": __version__, "torch": torch.__version__,
                         "python": platform.python_version(), "interface": interface},
            "summary": self.summary(),
        }, default=str)
