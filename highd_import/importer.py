"""Import highD recordings: validated tables, labels and SUMO artifacts per recording.

``import_recordings(DATA, WORK)`` writes, for every selected recording XX, a folder
``WORK/XX/`` with

* ``XX.nod.xml``, ``XX.edg.xml``, ``XX.net.xml``: the rebuilt highway;
* ``XX.rou.xml``, ``XX.sumocfg``: one vType and vehicle per track, replay settings;
* ``events.csv``: the lane-change labels (``id,crossFrame,fromLane,toLane,cls``);
* ``tracks.parquet``: the road-frame table (:mod:`highd_import.roadtable`);
* ``road.json``, ``recording.json``: the road geometry (with where each lane exists,
  :mod:`highd_import.lanes`) and the recording's meta data.

Every recording is read and validated before anything of it is written, and all of
them are written to a staging folder first: a failure leaves ``WORK`` as it was.
"""
from __future__ import annotations

import json
import os
import shutil
import sys
import tempfile
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Callable

import numpy as np
import pandas as pd

from sumo_dncimm.common.errors import InputError
from sumo_dncimm.common.files import atomic_write
from sumo_dncimm.common.selection import discover_recordings, parse_selection

from .lanecheck import lane_agreement
from .prepare import PREPARE_COLUMNS, prepare
from .reader import Recording, read_recording
from .sumo_network import build_network
from .sumo_routes import write_routes, write_sumocfg


@dataclass
class RecordingSummary:
    """One line per imported recording."""

    recording: str
    tracks: int
    cars: int
    trucks: int
    lcl: int
    lcr: int
    lanes: str  # upper+lower, e.g. "3+3"
    duration_s: float
    rows: int

    def line(self) -> str:
        return (f"{self.recording}: {self.tracks} tracks ({self.cars} cars, {self.trucks} trucks), "
                f"lanes {self.lanes}, {self.lcl} LCL / {self.lcr} LCR, "
                f"{self.duration_s / 60:.1f} min, {self.rows} rows")


def summarise(rec: Recording, events: pd.DataFrame, rows: int) -> RecordingSummary:
    cls = rec.tracks_meta["class"]
    return RecordingSummary(
        recording=rec.rid, tracks=len(rec.tracks_meta), cars=int((cls == "Car").sum()),
        trucks=int((cls == "Truck").sum()), lcl=int((events["cls"] == "LCL").sum()),
        lcr=int((events["cls"] == "LCR").sum()),
        lanes=f"{rec.road.upper.n_lanes}+{rec.road.lower.n_lanes}",
        duration_s=float(rec.meta["duration"]), rows=rows)


def _meta_json(rec: Recording) -> dict:
    meta = {k: (v.tolist() if isinstance(v, np.ndarray) else v) for k, v in rec.meta.items()}
    return {"recording": rec.rid, "source": str(rec.folder.resolve()), "meta": meta}


def write_recording(rec: Recording, folder: Path) -> RecordingSummary:
    """Write every artifact of one validated recording into ``folder`` (created)."""
    folder.mkdir(parents=True, exist_ok=True)
    road, table, events = prepare(rec)
    name = rec.rid
    net = build_network(road, folder, name, rec.meta["speedLimit"])
    routes = write_routes(table, rec.tracks_meta, road, rec.meta["speedLimit"],
                          rec.frame_rate, folder / f"{name}.rou.xml")
    end = (int(rec.tracks["frame"].max())) / rec.frame_rate
    write_sumocfg(folder / f"{name}.sumocfg", net.name, routes.name, end)
    events.to_csv(folder / "events.csv", index=False)
    table.to_parquet(folder / "tracks.parquet", index=False)
    rec.tracks_meta.reset_index(drop=True).to_csv(folder / "tracksMeta.csv", index=False)
    (folder / "road.json").write_text(json.dumps(road.to_dict(), indent=1))
    summary = summarise(rec, events, len(table))
    agreement = lane_agreement(road, table, events, rec.frame_rate)
    info = _meta_json(rec)
    info["summary"] = asdict(summary)
    info["lane_agreement"] = agreement.to_dict()
    warning = agreement.warning()
    if warning:
        print(f"warning: recording {rec.rid}: {warning}", file=sys.stderr)
    (folder / "recording.json").write_text(json.dumps(info, indent=1))
    return summary


def import_recordings(data: str | Path, out: str | Path, recordings: str | None = None,
                      progress: Callable[[str], None] | None = None) -> list[RecordingSummary]:
    """Import the selected recordings of ``data`` into ``out/XX/``; return their summaries."""
    data, out = Path(data), Path(out)
    chosen = parse_selection(recordings, discover_recordings(data))
    if out.exists() and not out.is_dir():
        raise InputError("exists and is not a folder", file=out, expected="an output folder")
    created = not out.exists()
    out.mkdir(parents=True, exist_ok=True)
    staging = Path(tempfile.mkdtemp(prefix=".import-", dir=out))
    summaries = []
    done = False
    try:
        for rid in chosen:
            rec = read_recording(data, rid, PREPARE_COLUMNS)  # every column validated, these kept
            summaries.append(write_recording(rec, staging / rid))
            if progress:
                progress(summaries[-1].line())
        # Everything validated and written: move into place, replacing older imports.
        for rid in chosen:
            target = out / rid
            if target.exists():
                shutil.rmtree(target)
            os.replace(staging / rid, target)
        with atomic_write(out / "summary.csv") as tmp:
            pd.DataFrame([asdict(s) for s in summaries]).to_csv(tmp, index=False)
        done = True
    finally:
        shutil.rmtree(staging, ignore_errors=True)
        if not done and created:  # a failed import leaves no trace of the folder it made
            shutil.rmtree(out, ignore_errors=True)
    return summaries
