"""Where a figure's posteriors come from: a co-simulation run's prediction log, or a
model run offline over recordings.

Either way a :class:`Source` holds, per recording, the recording (rows, labels) and the
posteriors ``log_mu [N, H, 3]`` of its rows, with the calibration signals when known.
Rows that were not computed hold NaN: offline, figures run the model only over the
tracks they need (:func:`run_tracks`), which is exact because each vehicle's IMM depends
only on its own measurements and features.
"""
from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from .. import settings
from ..common.errors import InputError
from ..features import RecordingContext
from ..sources.recording import RecordingData, load_imported, open_recordings

H = len(settings.HORIZONS_S)
POSTERIOR_COLUMNS = ["frame", "vehicle", "horizon", "pLK", "pLCL", "pLCR"]  # what figures read of a log


@dataclass
class Posteriors:
    """One recording and the posteriors of its rows (NaN where not computed)."""

    rec: RecordingData
    log_mu: np.ndarray  # [N, H, 3]
    delta: np.ndarray | None = None  # [N, H, 3, 3]
    r_centred: np.ndarray | None = None  # [N, H, 3]
    vehicle_names: np.ndarray | None = None  # track id -> name shown (free runs: SUMO ids)
    _ctx: RecordingContext | None = field(default=None, repr=False)

    def context(self) -> RecordingContext:
        """Features of the recording (built once, on first use)."""
        if self._ctx is None:
            self._ctx = RecordingContext(*self.rec.snapshot())
        return self._ctx

    def vehicle_label(self, track_id: int) -> str:
        if self.vehicle_names is not None:
            return str(self.vehicle_names[int(track_id) - 1])
        return str(int(track_id))

    def track_rows(self, track_id: int) -> np.ndarray:
        return self.rec.tracks.rows_of(track_id)


@dataclass
class Source:
    """Posteriors of one or more recordings, and what produced them."""

    kind: str  # "replay" | "free" | "offline"
    label: str  # for titles: what was run on what
    items: list[Posteriors]
    model_path: Path | None = None
    model: object | None = None  # the DNC-IMM, when loaded
    info: dict = field(default_factory=dict)
    model_sha256: str | None = None

    @property
    def has_features(self) -> bool:
        """Recording features (gaps) exist: not for free runs, whose log holds no neighbours."""
        return self.kind != "free"


# --- offline ------------------------------------------------------------------------------
def run_tracks(model, item: Posteriors, track_ids, keep_signals: bool = True,
               horizons=settings.HORIZONS_S) -> None:
    """Run ``model`` over the given tracks of ``item.rec`` and fill their rows in ``item``
    (the offline evaluation's bank and features, over a subset of tracks)."""
    from ..evaluation.offline import RecordingRun
    from ..evaluation.offline import run_tracks as step_tracks

    rec = item.rec
    if len(np.asarray(list(track_ids))) == 0:
        return
    if keep_signals and item.delta is None:
        item.delta = np.full((len(rec.table), H, 3, 3), np.nan, np.float32)
        item.r_centred = np.full((len(rec.table), H, 3), np.nan, np.float32)
    run = RecordingRun(rec, item.log_mu, item.delta if keep_signals else None,
                       item.r_centred if keep_signals else None)
    step_tracks(model, rec, item.context(), run, track_ids, horizons)


def empty_posteriors(rec: RecordingData) -> Posteriors:
    return Posteriors(rec, np.full((len(rec.table), H, 3), np.nan, np.float32))


def lane_change_tracks(rec: RecordingData) -> np.ndarray:
    return np.unique(rec.events["id"].to_numpy()) if len(rec.events) else np.empty(0, np.int64)


def load_model_file(path: Path):
    from ..model.dncimm import DNCIMM
    from ..model.modelfile import load_model

    model, info = load_model(path)
    if not isinstance(model, DNCIMM):
        raise InputError("a direct classifier has no IMM posterior or calibration to draw", file=path,
                         expected="a DNC-IMM model file (variant full, likelihood-only, transition-only "
                         "or no-neural)")
    return model, info


def from_data(data: Path, model_path: Path, recordings: str | None = None, model=None, info=None
              ) -> Source:
    """Recordings of ``data`` (raw highD or imported) and a model; nothing run yet
    (figures call :func:`run_tracks` for what they need). Default recordings: the
    model's test split."""
    from ..commands.evaluate import test_recordings

    if model is None:
        model, info = load_model_file(Path(model_path))
    selection = test_recordings(Path(data), info, recordings)
    recs = open_recordings(data, selection)
    label = f"offline, recording{'s' if len(recs) > 1 else ''} {', '.join(r.rid for r in recs)}"
    return Source("offline", label, [empty_posteriors(r) for r in recs], Path(model_path) if model_path else None,
                  model, info or {}, (info or {}).get("file_sha256"))


# --- co-simulation runs --------------------------------------------------------------------
def _replay_posteriors(rec: RecordingData, log: pd.DataFrame) -> Posteriors:
    """Log rows -> recording rows (vehicle id = track id, frame = recording frame)."""
    from ..cosim.log import logged_posteriors

    return Posteriors(rec, *logged_posteriors(log, rec.tracks))


def _free_posteriors(run: Path) -> Posteriors:
    from ..cosim.free import run_as_recording

    free = run_as_recording(run)  # no neighbour features in a free log: no calibration figure
    return Posteriors(free.rec, free.log_mu, vehicle_names=free.vehicle_names)


def is_run(path: Path) -> bool:
    return (Path(path) / "run.json").exists()


def read_run_json(run: Path) -> dict:
    path = Path(run) / "run.json"
    if not path.exists():
        raise InputError("not a co-simulation run folder", file=path,
                         expected="a folder written by 'sumo-dncimm cosim' (with run.json)")
    try:
        return json.loads(path.read_text())
    except json.JSONDecodeError as exc:
        raise InputError(f"not valid JSON ({exc.msg})", file=path, row=exc.lineno,
                         expected="run.json as written by 'sumo-dncimm cosim'") from None


def run_model_path(run: Path) -> Path | None:
    """The model file a run used (from its metrics.json), when still there."""
    m = Path(run) / "metrics.json"
    if m.exists():
        f = json.loads(m.read_text()).get("model", {}).get("file")
        if f and Path(f).exists():
            return Path(f)
    return None


def from_run(run: Path, model_path: Path | None = None, recording: Path | None = None) -> Source:
    """The posteriors a co-simulation run logged. For replays the recording comes from
    run.json (``recording`` overrides it, e.g. after moving the folders). The model file
    (needed for the base transition matrix) is ``model_path`` or the one the run used."""
    from ..cosim.log import read_log

    run = Path(run)
    meta = read_run_json(run)
    mode = meta.get("mode")
    if mode == "replay":
        folder = Path(recording) if recording else Path(meta.get("source", ""))
        if not (folder / "tracks.parquet").exists():
            raise InputError("the replayed recording is not where the run says", file=folder,
                             expected="the imported recording folder (give it with --recording)")
        rec = load_imported(folder)
        from ..cosim.log import DELTA_COLUMNS, R_COLUMNS

        item = _replay_posteriors(rec, read_log(run, POSTERIOR_COLUMNS + DELTA_COLUMNS + R_COLUMNS))
        label = f"replay of recording {rec.rid} in SUMO ({run.name})"
    elif mode == "free":
        item = _free_posteriors(run)
        label = (f"free SUMO traffic, {meta.get('network', '?')} at {meta.get('demand_veh_per_h', 0):g} "
                 f"veh/h ({run.name})")
    else:
        raise InputError(f"unknown run mode {mode!r}", file=run / "run.json", column="mode",
                         expected="replay or free")
    sha = meta.get("model", {}).get("file_sha256")
    path = Path(model_path) if model_path else run_model_path(run)
    model = info = None
    if path is not None:
        model, info = load_model_file(path)
        if sha and info.get("file_sha256") != sha:
            from ..progress import say

            say(f"warning: {path} is not the model this run used (sha256 {sha[:12]}...): "
                "the base transition matrix shown may differ")
    return Source(mode, label, [item], path, model, info or {}, sha)


def open_source(path: Path, model_path: Path | None = None, recordings: str | None = None,
                recording: Path | None = None) -> Source:
    """A run folder (has run.json; ``recording`` overrides where a replay's recording
    is) or DATA (with ``model_path``)."""
    path = Path(path)
    if not path.exists():
        raise InputError("not found", file=path, expected="a co-simulation run folder or recordings (DATA)")
    if is_run(path):
        return from_run(path, model_path, recording)
    if model_path is None:
        raise InputError("recordings need a model to run", file=path, column="--model",
                         expected="--model MODEL.pt (or give a co-simulation run folder)")
    return from_data(path, model_path, recordings)
