"""``sumo-dncimm evaluate``: run a model over test recordings and score it."""
from __future__ import annotations

import time
from pathlib import Path

from ..common.errors import InputError
from ..common.files import write_json
from ..evaluation.metrics import Metrics
from ..evaluation.offline import run_recording
from ..evaluation.score import score
from ..model.dncimm import DNCIMM, VARIANT_NAMES
from ..model.modelfile import load_model
from ..plots.common import FigureFile
from ..plots.confusion import plot_confusion
from ..progress import Progress
from ..reports.builders import FIGURES, evaluation_report
from ..reports.tables import format_report
from ..sources.recording import data_record, open_recordings
from ..training.split import test_recordings
from .figures import attempt, calibration_figure, modes_figure, offline_source


def evaluate_model(data: Path, model_path: Path, out: Path | None, recordings: str | None = None,
                   model=None, info=None, quiet: bool = False, report: bool = True, decision=None) -> Metrics:
    """Score the model on the recordings; with ``out`` write the metrics JSON and (unless
    ``report`` is False) report.md / report.html with figures beside it. ``decision``: the
    decision rule scored beside the argmax (None: the default)."""
    if out is not None and Path(out).is_dir():
        raise InputError("is a folder", file=out, column="--out",
                         expected="the path of the metrics file to write (.json)")
    if model is None:
        model, info = load_model(model_path)
    selection = test_recordings(data, info, recordings)
    recs = open_recordings(data, selection)
    t0 = time.perf_counter()
    bar = Progress(sum(r.table["id"].nunique() for r in recs), "evaluate", "tracks")
    runs = [run_recording(model, r, progress=bar.update) for r in recs]
    bar.close()
    metrics = score(recs, [run.log_mu for run in runs], rule=decision)
    variant = info.get("variant", "full")
    metrics.model = {"file": str(model_path) if model_path else None, "variant": variant,
                     "sha256": info.get("file_sha256")}
    metrics.data = data_record(data, [r.rid for r in recs])
    metrics.seconds = time.perf_counter() - t0
    if out is not None:
        write_json(out, metrics.to_dict())
    if not quiet:
        print(format_report(f"{VARIANT_NAMES.get(variant, variant)} (this run)", metrics))
    if out is not None and report:
        figures = evaluation_figures(Path(out).parent / FIGURES, metrics, recs, [run.log_mu for run in runs],
                                     model, model_path, info)
        evaluation_report(out, metrics, [r.rid for r in recs], model_path, info, data,
                          VARIANT_NAMES.get(variant, variant), figures)
    return metrics


def evaluation_figures(figs: Path, metrics: Metrics, recs, log_mus, model, model_path, info: dict
                       ) -> list[FigureFile | str]:
    """Confusion matrices, and for a DNC-IMM (not the direct classifier) the mode
    probabilities and the calibration case, from the evaluation's posteriors."""
    out = [attempt("confusion", plot_confusion, metrics, figs, "confusion")]
    if isinstance(model, DNCIMM):
        source = offline_source(recs, model, model_path, info, log_mus, label="offline evaluation")
        out.append(attempt("mode probability", modes_figure, source, model, figs))
        out.append(attempt("calibration", calibration_figure, source, model, figs))
    return out
