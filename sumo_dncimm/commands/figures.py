"""The figures of the commands: where their posteriors come from, and drawing them.

A figure only reads posteriors (:mod:`sumo_dncimm.plots`). Here the commands build the
:class:`~sumo_dncimm.plots.sources.Source` of a figure (a co-simulation run's prediction
log, or recordings and a model) and compute what it needs before it is drawn: offline,
the model runs over just the tracks a figure reads (:func:`compute_tracks`), which is
exact because each vehicle's IMM depends only on its own measurements and features.
"""
from __future__ import annotations

import json
import traceback
from pathlib import Path

import numpy as np

from .. import settings
from ..common.errors import InputError
from ..cosim.free import run_as_recording
from ..cosim.log import DELTA_COLUMNS, R_COLUMNS, logged_posteriors, read_log
from ..evaluation.offline import RecordingRun, run_tracks
from ..model.dncimm import DNCIMM, VARIANTS
from ..model.modelfile import load_model, read_payload
from ..plots.ablation import ablation_case, plot_ablation
from ..plots.calibration import calibration_case, plot_calibration
from ..plots.common import FigureFile
from ..plots.modes import plot_modes
from ..plots.sources import ModelFacts, Posteriors, Source, lane_change_tracks
from ..pretrained import MODEL_FILE
from ..progress import say
from ..sources.recording import RecordingData, load_imported, open_recordings
from ..training.split import test_recordings

POSTERIOR_COLUMNS = ["frame", "vehicle", "horizon", "pLK", "pLCL", "pLCR"]  # what figures read of a log


# --- models ---------------------------------------------------------------------------------
def load_dncimm(path: Path) -> tuple[DNCIMM, dict]:
    """A DNC-IMM model file (a direct classifier has no IMM posterior to draw)."""
    model, info = load_model(path)
    if not isinstance(model, DNCIMM):
        raise InputError("a direct classifier has no IMM posterior or calibration to draw", file=path,
                         expected="a DNC-IMM model file (variant full, likelihood-only, transition-only "
                         "or no-neural)")
    return model, info


def model_facts(model: DNCIMM) -> ModelFacts:
    return ModelFacts(model.variant, float(model.alpha), float(model.beta),
                      model.models.log_pi_base().detach().cpu().numpy())


def variant_models(paths) -> dict[str, tuple[Path, DNCIMM, dict]]:
    """``{variant: (path, model, info)}`` from model files or folders of them (e.g. the
    output of ``sumo-dncimm ablate`` or the shipped ``pretrained/`` folder); the variant
    is read from each file, so names and order do not matter."""
    files: list[Path] = []
    for p in paths:
        p = Path(p)
        if p.is_dir():
            files += sorted(p.glob("*.pt"))
        elif p.exists():
            files.append(p)
        else:
            raise InputError("not found", file=p, expected="a model file or a folder of model files")
    found: dict[str, tuple[Path, DNCIMM, dict]] = {}
    for f in files:
        payload = read_payload(f)
        variant = payload.get("variant")
        if payload.get("kind") != "dncimm" or variant not in VARIANTS:
            continue  # e.g. the direct classifier of an ablation folder
        if variant in found:
            raise InputError(f"two models of variant {variant!r}: {found[variant][0]} and {f}", file=f,
                             expected="one model file per variant")
        found[variant] = (f, *load_dncimm(f))
    if "full" not in found:
        raise InputError("no full DNC-IMM among the models", file=", ".join(map(str, paths)) or "--models",
                         expected="model files of the variants, including 'full' (e.g. an 'ablate' output folder)")
    return found


def default_variant_paths() -> list[Path]:
    """The shipped model and variant files, those present."""
    folder = MODEL_FILE.parent
    names = [MODEL_FILE.name] + [f"variant-{v}.pt" for v in VARIANTS if v != "full"]
    return [folder / n for n in names if (folder / n).exists()]


# --- posteriors offline -------------------------------------------------------------------
def compute_tracks(model: DNCIMM, item: Posteriors, track_ids, keep_signals: bool = True,
                   horizons=settings.HORIZONS_S) -> None:
    """Run ``model`` over the given tracks of ``item.rec`` and fill their rows in ``item``
    (the offline evaluation's bank and features, over a subset of tracks)."""
    if len(np.asarray(list(track_ids))) == 0:
        return
    n = len(item.rec.table)
    if keep_signals and item.delta is None:
        item.delta = np.full((n, len(horizons), 3, 3), np.nan, np.float32)
        item.r_centred = np.full((n, len(horizons), 3), np.nan, np.float32)
    run = RecordingRun(item.rec, item.log_mu, item.delta if keep_signals else None,
                       item.r_centred if keep_signals else None)
    run_tracks(model, item.rec, item.context(), run, track_ids, horizons)


def complete_lane_changes(source: Source, model: DNCIMM | None) -> None:
    """Offline: the posteriors of every track that changes lanes (what the LC rules read)."""
    if source.kind != "offline":
        return
    for item in source.items:
        todo = [t for t in lane_change_tracks(item.rec).tolist() if item.missing(t)]
        if todo:
            compute_tracks(model, item, todo, keep_signals=False)


def complete(source: Source, model: DNCIMM | None) -> None:
    """Offline: the posteriors of every track not computed yet (the LK rule reads all)."""
    if source.kind != "offline":
        return
    for item in source.items:
        missing = np.unique(item.rec.table["id"].to_numpy()[np.isnan(item.log_mu[:, 0, 0])])
        if len(missing):
            compute_tracks(model, item, missing, keep_signals=False)


def offline_source(recs: list[RecordingData], model: DNCIMM, model_path: Path | None, info: dict,
                   log_mus: list[np.ndarray] | None = None, label: str = "offline") -> Source:
    """Recordings and a model; with ``log_mus`` (an evaluation's posteriors of every row)
    nothing is left to compute but the calibration signals a figure asks for."""
    label = f"{label}, recording{'s' if len(recs) > 1 else ''} {', '.join(r.rid for r in recs)}"
    items = [Posteriors(r, lm) for r, lm in zip(recs, log_mus)] if log_mus is not None else \
        [Posteriors.empty(r) for r in recs]
    return Source("offline", label, items, Path(model_path) if model_path else None, model_facts(model),
                  info or {}, (info or {}).get("file_sha256"))


def data_source(data: Path, model_path: Path, recordings: str | None = None, model: DNCIMM | None = None,
                info: dict | None = None) -> tuple[Source, DNCIMM]:
    """Recordings of ``data`` (raw highD or imported; default: the model's test split) and
    the model that will compute their posteriors (nothing computed yet)."""
    if model is None:
        model, info = load_dncimm(Path(model_path))
    recs = open_recordings(data, test_recordings(Path(data), info, recordings))
    return offline_source(recs, model, model_path, info), model


# --- posteriors of a co-simulation run ------------------------------------------------------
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


def run_source(run: Path, model_path: Path | None = None, recording: Path | None = None) -> Source:
    """The posteriors a co-simulation run logged. For replays the recording comes from
    run.json (``recording`` overrides it, e.g. after moving the folders). The model file
    (for the base transition matrix) is ``model_path`` or the one the run used."""
    run = Path(run)
    meta = read_run_json(run)
    mode = meta.get("mode")
    if mode == "replay":
        folder = Path(recording) if recording else Path(meta.get("source", ""))
        if not (folder / "tracks.parquet").exists():
            raise InputError("the replayed recording is not where the run says", file=folder,
                             expected="the imported recording folder (give it with --recording)")
        rec = load_imported(folder)
        log = read_log(run, POSTERIOR_COLUMNS + DELTA_COLUMNS + R_COLUMNS)
        item = Posteriors(rec, *logged_posteriors(log, rec.tracks))
        label = f"replay of recording {rec.rid} in SUMO ({run.name})"
    elif mode == "free":
        free = run_as_recording(run)  # no neighbour features in a free log: no calibration figure
        item = Posteriors(free.rec, free.log_mu, vehicle_names=free.vehicle_names)
        label = (f"free SUMO traffic, {meta.get('network', '?')} at {meta.get('demand_veh_per_h', 0):g} "
                 f"veh/h ({run.name})")
    else:
        raise InputError(f"unknown run mode {mode!r}", file=run / "run.json", column="mode",
                         expected="replay or free")
    sha = meta.get("model", {}).get("file_sha256")
    path = Path(model_path) if model_path else run_model_path(run)
    facts, info = None, {}
    if path is not None:
        model, info = load_dncimm(path)
        facts = model_facts(model)
        if sha and info.get("file_sha256") != sha:
            say(f"warning: {path} is not the model this run used (sha256 {sha[:12]}...): "
                "the base transition matrix shown may differ")
    return Source(mode, label, [item], path, facts, info, sha)


def open_source(path: Path, model_path: Path | None = None, recordings: str | None = None,
                recording: Path | None = None) -> tuple[Source, DNCIMM | None]:
    """A run folder (has run.json; ``recording`` overrides where a replay's recording
    is) or DATA (with ``model_path``); and the model to compute with (None for a run)."""
    path = Path(path)
    if not path.exists():
        raise InputError("not found", file=path, expected="a co-simulation run folder or recordings (DATA)")
    if is_run(path):
        return run_source(path, model_path, recording), None
    if model_path is None:
        raise InputError("recordings need a model to run", file=path, column="--model",
                         expected="--model MODEL.pt (or give a co-simulation run folder)")
    return data_source(path, model_path, recordings)


# --- the figures that need posteriors -------------------------------------------------------
def modes_figure(source: Source, model: DNCIMM | None, out: Path, h: int = settings.HEADLINE_HORIZON_S,
                 name: str | None = None) -> FigureFile:
    """Mode probabilities of representative LK, LCL and LCR vehicles (every track's posteriors)."""
    complete_lane_changes(source, model)
    complete(source, model)
    return plot_modes(source, out, h, name)


def calibration_figure(source: Source, model: DNCIMM | None, out: Path, cls: str = "LCR",
                       h: int = settings.HEADLINE_HORIZON_S, name: str | None = None) -> FigureFile:
    """The calibration case analysis of one lane change (its calibration signals)."""
    complete_lane_changes(source, model)
    case, asked = calibration_case(source, cls, h)
    item = source.items[case.item]
    if source.kind == "offline" and item.missing(case.vehicle, signals=True):
        compute_tracks(model, item, [case.vehicle], keep_signals=True)  # the signals of this case only
    return plot_calibration(source, out, case, asked, h, name)


def ablation_figure(data: Path, models: dict, out: Path, cls: str = "LCR", recordings: str | None = None,
                    h: int = settings.HEADLINE_HORIZON_S, name: str | None = None,
                    source: Source | None = None) -> FigureFile:
    """One lane change under each variant of ``models`` (from :func:`variant_models`),
    chosen with the full model on ``data`` (default: its test split) or ``source``."""
    full_path, full, info = models["full"]
    if source is None:
        source, _ = data_source(Path(data), full_path, recordings, full, info)
    complete_lane_changes(source, full)
    case, asked = ablation_case(source, cls, h)
    item = source.items[case.item]
    runs: dict[str, Posteriors] = {"full": item}
    for variant in VARIANTS:
        if variant != "full" and variant in models:
            post = Posteriors(item.rec, np.full_like(item.log_mu, np.nan), _ctx=item.context())
            compute_tracks(models[variant][1], post, [case.vehicle], keep_signals=False)
            runs[variant] = post
    files = {v: {"file": str(models[v][0]), "sha256": models[v][2].get("file_sha256")} for v in runs}
    return plot_ablation(runs, case, out, source.label, files, asked, h, name)


def attempt(what: str, draw, *args, **kwargs) -> FigureFile | str:
    """Draw one figure for a report; a failure becomes a note (a string) instead, so that a
    figure that cannot be drawn (say, no lane change of a class in a short run) never
    loses the command's results, which are written by then."""
    try:
        return draw(*args, **kwargs)
    except InputError as exc:
        say(f"report: {what} figure not drawn: {exc}")
        return f"{what} figure not drawn: {exc}"
    except Exception as exc:  # a plotting bug must not lose the run's results (already on disk)
        say(f"report: {what} figure failed: {type(exc).__name__}: {exc}\n{traceback.format_exc()}")
        return f"{what} figure not drawn ({type(exc).__name__}: {exc})"
