"""Recordings as the plugin sees them, and the offline source of snapshots.

``DATA`` on the command line is either a folder of highD CSV files (read and
validated in memory by :mod:`highd_import`) or a work folder written by
``sumo-dncimm import`` (one ``XX/`` per recording, read from its Parquet table).
"""
from __future__ import annotations

import json
import zlib
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow as pa

from highd_import.prepare import PREPARE_COLUMNS, prepare
from highd_import.reader import read_recording, read_recording_meta
from highd_import.roadframe import RoadGeometry

from ..common.errors import InputError
from ..common.provenance import data_digest, file_sha256, meta_fingerprint
from ..common.selection import discover_recordings, parse_selection
from ..common.tracks import TrackIndex
from ..sensor import add_position_noise
from ..snapshot import LaneTable, Snapshot


@dataclass
class RecordingData:
    """One recording: road-frame rows sorted by (id, frame), labels and geometry."""

    rid: str
    table: pd.DataFrame  # highd_import.roadtable columns
    events: pd.DataFrame  # id, crossFrame, fromLane, toLane, cls
    road: RoadGeometry
    frame_rate: int
    folder: Path | None = None  # the imported folder, when there is one

    @property
    def duration_s(self) -> float:
        return float(self.table["frame"].max()) / self.frame_rate

    @cached_property
    def tracks(self) -> TrackIndex:
        """Where each track's rows are (computed once; the table is not to be changed after)."""
        return TrackIndex.of(self.table["id"].to_numpy(), self.table["frame"].to_numpy())

    def track_start(self) -> np.ndarray:
        """[N] index of the first row of each row's track."""
        return self.tracks.start_of_rows()

    def snapshot(self) -> tuple[Snapshot, np.ndarray, np.ndarray]:
        """All rows as one snapshot (group = frame x carriageway), track starts, s refs."""
        t = self.table
        direction = t["direction"].to_numpy()
        d = t["d"].to_numpy()
        cws = (self.road.upper, self.road.lower)
        ext = self.road.lane_extents
        table = LaneTable([c.boundaries for c in cws],
                          [(ext.begin[c.direction - 1], ext.end[c.direction - 1]) for c in cws])
        geo = table.geometry(np.where(direction == self.road.upper.direction, 0, 1), d, t["s"].to_numpy())
        snap = Snapshot(
            key=t["id"].to_numpy().astype(np.int64),
            group=t["frame"].to_numpy().astype(np.int64) * 4 + direction,
            s=t["s"].to_numpy(), d=d, v_s=t["v_s"].to_numpy(),
            length=t["length"].to_numpy(), width=t["width"].to_numpy(),
            truck=t["truck"].to_numpy(), **geo)
        start = self.track_start()
        return snap, start, snap.s[start]


def with_position_noise(rec: RecordingData, sd: float, seed: int = 0) -> RecordingData:
    """The recording as a sensor with position noise ``sd`` [m] per axis and frame would
    report it (:mod:`sumo_dncimm.sensor`): the vehicle centres' image x, y perturbed, s and d
    recomputed from them; velocities, lanes of the file (laneId) and labels unchanged.
    The same (recording, sd, seed) gives the same noise."""
    if sd == 0:
        return rec
    rng = np.random.default_rng([seed, zlib.crc32(str(rec.rid).encode()), int(round(sd * 1e6))])
    t = rec.table.copy()
    x, y = add_position_noise(t["x"].to_numpy(), t["y"].to_numpy(), sd, rng)
    direction = t["direction"].to_numpy()
    t["x"], t["y"] = x, y
    t["s"] = rec.road.s_of_x(direction, x)
    t["d"] = rec.road.d_of_y(direction, y)
    return RecordingData(rid=rec.rid, table=t, events=rec.events, road=rec.road,
                         frame_rate=rec.frame_rate, folder=rec.folder)


def _is_imported(folder: Path) -> bool:
    return (folder / "tracks.parquet").exists() and (folder / "road.json").exists()


def _read_imported(path: Path, read):
    """One file of an imported recording; a damaged one is named (one line, exit 2)."""
    try:
        return read(path)
    except Exception as exc:
        raise InputError(f"not readable ({type(exc).__name__}: {str(exc).splitlines()[0][:120] if str(exc) else ''})",
                         file=path, expected="the output of 'sumo-dncimm import' (import the recording again)") from None


def load_imported(folder: Path, columns: list[str] | None = None) -> RecordingData:
    """An imported recording; ``columns``: only these of its table (e.g. what scoring
    reads), to keep many recordings in memory at once."""
    folder = Path(folder)
    for name in ("tracks.parquet", "road.json", "events.csv", "recording.json"):
        if not (folder / name).exists():
            raise InputError("missing from an imported recording", file=folder / name,
                             expected="the output of 'sumo-dncimm import'")
    info = _read_imported(folder / "recording.json", lambda p: json.loads(p.read_text()))
    rid = _read_imported(folder / "recording.json", lambda p: str(info["recording"]))
    frame_rate = _read_imported(folder / "recording.json", lambda p: int(info["meta"]["frameRate"]))
    road = _read_imported(folder / "road.json", lambda p: RoadGeometry.from_dict(json.loads(p.read_text())))
    table = _read_imported(folder / "tracks.parquet", lambda p: pd.read_parquet(p, columns=columns))
    # pyarrow's allocator keeps what reading freed (~90 B per row) unless told to return it
    pa.default_memory_pool().release_unused()
    return RecordingData(
        rid=rid, table=table, events=_read_imported(folder / "events.csv", pd.read_csv),
        road=road, frame_rate=frame_rate, folder=folder)


def load_raw(folder: Path, rid: str) -> RecordingData:
    """Read and validate a raw highD recording and prepare it in memory, through the stage
    ``import`` writes to disk (:func:`highd_import.prepare.prepare`)."""
    rec = read_recording(folder, rid, PREPARE_COLUMNS)  # every column validated, these kept
    road, table, events = prepare(rec)
    return RecordingData(rid=rid, table=table, events=events, road=road, frame_rate=rec.frame_rate)


def available(path: Path) -> tuple[str, list[str]]:
    """('imported' | 'raw', recording ids) found at ``path``."""
    path = Path(path)
    if not path.exists():
        raise InputError("not found", file=path, expected="a folder of highD CSV files or of imported recordings")
    if _is_imported(path):
        return "single", [path.name]
    subs = sorted((p.name for p in path.iterdir() if p.is_dir() and _is_imported(p)), key=lambda n: (len(n), n)) \
        if path.is_dir() else []
    if subs:
        return "imported", subs
    return "raw", discover_recordings(path)


def open_recordings(path: str | Path, selection: str | None = None,
                    columns: list[str] | None = None) -> list[RecordingData]:
    """Load the selected recordings of ``path`` (raw highD or imported); ``columns``: of an
    imported recording's table only these (as :func:`load_imported`; a raw one is
    prepared whole)."""
    path = Path(path)
    kind, ids = available(path)
    if kind == "single":
        return [load_imported(path, columns)]
    chosen = parse_selection(selection, ids)
    if kind == "imported":
        return [load_imported(path / rid, columns) for rid in chosen]
    return [load_raw(path, rid) for rid in chosen]


def fingerprint(path: str | Path, rid: str) -> str:
    """A short hash of a recording's meta data (read from recordingMeta or the import's
    recording.json, not the tracks): tells whether two recordings of one id are the same."""
    path = Path(path)
    kind, _ = available(path)
    if kind in ("single", "imported"):
        where = path / "recording.json" if kind == "single" else path / rid / "recording.json"
        meta = _read_imported(where, lambda p: dict(json.loads(p.read_text())["meta"]))
    else:
        meta = read_recording_meta(path / f"{rid}_recordingMeta.csv")
    return meta_fingerprint(meta)


def tracks_file(path: str | Path, rid: str) -> Path:
    """The file that holds recording ``rid``'s rows: an import's ``tracks.parquet`` or
    highD's ``XX_tracks.csv``."""
    path = Path(path)
    kind, _ = available(path)
    if kind == "single":
        return path / "tracks.parquet"
    return path / rid / "tracks.parquet" if kind == "imported" else path / f"{rid}_tracks.csv"


def data_record(path: str | Path, rids: list[str]) -> dict:
    """What a score was measured on: the folder, each recording's fingerprint (its meta data,
    as model files record it), the sha256 of each recording's tracks file and the digest of
    those (equal digests: the same rows, byte for byte; two copies that differ only in position
    noise share fingerprints, not digests; :mod:`sumo_dncimm.common.provenance`)."""
    shas = {rid: file_sha256(tracks_file(path, rid)) for rid in rids}
    return {"path": str(path), "fingerprints": {rid: fingerprint(path, rid) for rid in rids},
            "tracks_sha256": shas, "digest": data_digest(shas)}


def recording_ids(path: str | Path) -> list[str]:
    return available(Path(path))[1]


