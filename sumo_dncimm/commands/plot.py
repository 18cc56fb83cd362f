"""``sumo-dncimm plot KIND ...``: one parser per figure kind, and ``plot all``.

``plot all DIR`` renders every figure it can from a demo output folder (or any folder
laid out like one): ``DIR/run`` (a co-simulation run), ``DIR/work`` (imported
recordings), ``DIR/offline-metrics.json`` (an offline evaluation) and any
``sweep.csv`` below DIR; the ablation needs the four variant model files (``--models``,
default: the shipped ones). It writes ``DIR/figures/`` with an ``index.md`` /
``index.html`` that lists every figure with its caption and selection rule.
"""
from __future__ import annotations

import argparse
import json
from pathlib import Path

from .. import settings
from ..common.errors import InputError
from ..plots.common import FigureFile
from ..plots.confusion import plot_confusion
from ..plots.sweep import plot_sweep
from ..progress import say
from ..reports.report import Report
from .figures import (
    ablation_figure,
    calibration_figure,
    data_source,
    default_variant_paths,
    modes_figure,
    open_source,
    run_model_path,
    run_source,
    variant_models,
)

KINDS = ("modes", "ablation", "calibration", "confusion", "sweep", "all")
PROG = "sumo-dncimm plot"


def _horizon(text: str) -> int:
    try:
        h = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"'{text}' is not a whole number of seconds") from None
    if h not in settings.HORIZONS_S:
        raise argparse.ArgumentTypeError(f"horizon must be one of {', '.join(map(str, settings.HORIZONS_S))} s")
    return h


def kind_parser(kind: str) -> argparse.ArgumentParser:
    """The argument parser of one figure kind."""
    horizon = dict(type=_horizon, default=settings.HEADLINE_HORIZON_S, metavar="S",
                   help=f"which horizon's IMM (default {settings.HEADLINE_HORIZON_S}, the headline)")
    out = dict(type=Path, metavar="DIR", help="output folder (default: RUN/figures for a run, else ./figures)")
    source = ("SOURCE: a co-simulation run folder (its prediction log) or recordings (DATA: raw highD "
              "or an import folder) with --model")
    p = argparse.ArgumentParser(prog=f"{PROG} {kind}")
    if kind == "modes":
        p.description = "P(LK), P(LCL), P(LCR) against time for representative LK, LCL and LCR vehicles. " + source
        p.add_argument("source", type=Path, metavar="SOURCE")
        p.add_argument("--model", type=Path, metavar="MODEL")
        p.add_argument("--recordings", metavar="LIST", help="DATA: which recordings (default: the model's test split)")
        p.add_argument("--recording", type=Path, metavar="WORK/XX",
                       help="a replay run: the replayed recording's folder, if it moved since the run")
        p.add_argument("--horizon", **horizon)
    elif kind == "calibration":
        p.description = ("Context, calibration signals, base vs calibrated LK->LCx transition and posterior of "
                         "one lane change, on one time axis. " + source)
        p.add_argument("source", type=Path, metavar="SOURCE")
        p.add_argument("--model", type=Path, metavar="MODEL",
                       help="the model (a run: default the one it used)")
        p.add_argument("--recordings", metavar="LIST", help="DATA: which recordings (default: the model's test split)")
        p.add_argument("--recording", type=Path, metavar="WORK/XX",
                       help="a replay run: the replayed recording's folder, if it moved since the run")
        p.add_argument("--class", dest="cls", choices=("LCL", "LCR"), default="LCR")
        p.add_argument("--horizon", **horizon)
    elif kind == "ablation":
        p.description = ("Posterior of the true class of one lane change under DNC-IMM, Likelihood-only, "
                         "Transition-only and No Neural IMM, at each horizon and over time.")
        p.add_argument("data", type=Path, metavar="DATA")
        p.add_argument("--models", type=Path, nargs="+", metavar="MODEL",
                       help="model files or folders (an 'ablate' output); variants are read from the files "
                       "(default: the shipped models)")
        p.add_argument("--recordings", metavar="LIST", help="default: the full model's test split")
        p.add_argument("--class", dest="cls", choices=("LCL", "LCR"), default="LCR")
        p.add_argument("--horizon", **horizon)
    elif kind == "confusion":
        p.description = "Confusion matrices per horizon from a metrics JSON."
        p.add_argument("metrics", type=Path, metavar="METRICS_JSON")
    elif kind == "sweep":
        p.description = "Macro F1, robust prediction time and false alarms per hour against density."
        p.add_argument("sweep", type=Path, metavar="SWEEP_DIR", help="a sweep folder (or its sweep.csv)")
    elif kind == "all":
        p.description = __doc__.split("\n\n", 1)[1].strip()
        p.add_argument("dir", type=Path, metavar="DIR", help="a demo output folder (sumo-dncimm demo --out DIR)")
        p.add_argument("--models", type=Path, nargs="+", metavar="MODEL",
                       help="variant model files or folders for the ablation (default: the shipped models)")
        p.add_argument("--horizon", **horizon)
    p.add_argument("--out", **out)
    return p


def _default_out(path: Path, out: Path | None) -> Path:
    if out is not None:
        return out
    path = Path(path)
    if path.is_dir() and (path / "run.json").exists():
        return path / "figures"
    if path.is_file():
        return path.parent / "figures"
    return Path("figures")


def plot_command(kind: str, argv: list[str]) -> list[FigureFile]:
    """Parse ``argv`` for ``kind`` and draw; returns the figures written."""
    if kind not in KINDS:
        raise InputError(f"unknown figure kind '{kind}'", column="KIND", expected="one of " + ", ".join(KINDS))
    args = kind_parser(kind).parse_args(argv)
    if kind == "all":
        return plot_all(args.dir, args.models, args.out, args.horizon)
    if kind == "modes":
        source, model = open_source(args.source, args.model, args.recordings, args.recording)
        figs = [modes_figure(source, model, _default_out(args.source, args.out), args.horizon)]
    elif kind == "calibration":
        source, model = open_source(args.source, args.model, args.recordings, args.recording)
        figs = [calibration_figure(source, model, _default_out(args.source, args.out), args.cls, args.horizon)]
    elif kind == "ablation":
        models = variant_models(args.models or default_variant_paths())
        figs = [ablation_figure(args.data, models, args.out or Path("figures"), args.cls, args.recordings,
                                args.horizon)]
    elif kind == "confusion":
        figs = [plot_confusion(args.metrics, _default_out(args.metrics, args.out))]
    else:
        sweep = Path(args.sweep)
        out = args.out or (sweep / "figures" if sweep.is_dir() else _default_out(sweep, None))
        figs = [plot_sweep(sweep, out)]
    return figs


# --- plot all ---------------------------------------------------------------------------------
def _demo_layout(folder: Path) -> dict:
    folder = Path(folder)
    if not folder.is_dir():
        raise InputError("not a folder", file=folder, expected="a demo output folder (sumo-dncimm demo --out DIR)")
    run = folder / "run" if (folder / "run" / "run.json").exists() else (folder if (folder / "run.json").exists() else None)
    work = folder / "work" if (folder / "work").is_dir() else None
    offline = folder / "offline-metrics.json"
    sweeps = sorted(set(folder.glob("sweep.csv")) | set(folder.glob("*/sweep.csv")))
    if run is None and work is None and not offline.exists() and not sweeps:
        raise InputError("nothing to plot here", file=folder,
                         expected="a demo output folder: run/ (run.json), work/, offline-metrics.json or a sweep")
    return {"run": run, "work": work, "offline": offline if offline.exists() else None, "sweeps": sweeps}


def plot_all(folder: Path, models=None, out: Path | None = None, h: int = settings.HEADLINE_HORIZON_S
             ) -> list[FigureFile]:
    """Every figure that the folder's contents allow (see the module docstring)."""
    folder = Path(folder)
    lay = _demo_layout(folder)
    out = Path(out) if out else folder / "figures"
    figs: list[FigureFile] = []
    skipped: list[str] = []
    variants = None
    try:
        variants = variant_models(models or default_variant_paths())
    except InputError as exc:
        if models:
            raise  # the user named them: a bad file is their mistake to hear about
        skipped.append(f"ablation: {exc}")
    full_path = variants["full"][0] if variants else (run_model_path(lay["run"]) if lay["run"] else None)
    recordings = None
    if lay["offline"]:
        recordings = ",".join(json.loads(lay["offline"].read_text()).get("recordings", [])) or None
        figs.append(plot_confusion(lay["offline"], out, "confusion-offline"))
    from_run = None
    if lay["run"]:
        from_run = run_source(lay["run"], full_path if variants else None)
        figs.append(modes_figure(from_run, None, out, h))
        if (lay["run"] / "metrics.json").exists():
            figs.append(plot_confusion(lay["run"] / "metrics.json", out, "confusion-run"))
    offline, model = None, None
    if lay["work"] and full_path:
        offline, model = data_source(lay["work"], full_path, recordings,
                                     *(variants["full"][1:] if variants else (None, None)))
        if from_run is None:
            figs.append(modes_figure(offline, model, out, h))
    if from_run is not None and from_run.kind == "replay" and from_run.model is not None:
        figs.append(calibration_figure(from_run, None, out, "LCR", h))
    elif offline is not None:
        figs.append(calibration_figure(offline, model, out, "LCR", h))
    else:
        skipped.append("calibration: needs a replay run or imported recordings (work/) and a model")
    if variants and lay["work"]:
        figs.append(ablation_figure(lay["work"], variants, out, "LCR", recordings, h, source=offline))
    elif variants:
        skipped.append("ablation: needs imported recordings (work/)")
    for k, csv in enumerate(lay["sweeps"]):
        figs.append(plot_sweep(csv, out, "sweep-density" if k == 0 else f"sweep-density-{csv.parent.name}"))
    write_index(out, figs, f"Figures of {folder.resolve()}", skipped)
    for s in skipped:
        say(f"skipped {s}")
    return figs


def write_index(out: Path, figs: list[FigureFile], title: str, notes: list[str] = ()) -> Path:
    """``index.md`` and ``index.html`` listing the figures with their captions."""
    rep = Report(title)
    for f in figs:
        rep.figure(f, out)
    if notes:
        rep.section("Not drawn")
        rep.bullets(list(notes))
    return rep.write(out, "index")
