"""``sumo-dncimm evaluate``: run a model over test recordings and score it."""
from __future__ import annotations

import time
from pathlib import Path

from ..common.errors import InputError
from ..common.files import write_json
from ..model.modelfile import load_model
from ..progress import Progress
from ..sources.recording import fingerprint, open_recordings, recording_ids
from ..evaluation.score import format_report, score
from ..evaluation.offline import run_recording

VARIANT_NAMES = {"full": "DNC-IMM", "likelihood-only": "Likelihood-only",
                 "transition-only": "Transition-only", "no-neural": "No Neural IMM",
                 "direct": "Direct classifier"}


def test_recordings(data: Path, info: dict, recordings: str | None) -> str:
    """Explicit selection, else every recording of DATA the model has not seen.

    "Seen" means a training or validation recording of the same id *and* the same meta
    data (fingerprint): another data set that reuses the ids 01, 02, ... is not seen.
    """
    if recordings:
        return recordings
    ids = recording_ids(data)
    split = info.get("split", {})
    used = set(split.get("train", [])) | set(split.get("val", []))
    prints = info.get("fingerprints")
    if prints is None:  # a model without fingerprints: go by id
        test = [r for r in split.get("test", []) if r in ids] or [r for r in ids if r not in used]
    else:
        test = [r for r in ids if r not in used or prints.get(r) != fingerprint(data, r)]
    if not test:
        raise InputError("every recording here was used to train this model", file=data,
                         column="--recordings", expected="recordings the model has not seen")
    return ",".join(test)


def evaluate_model(data: Path, model_path: Path, out: Path | None, recordings: str | None = None,
                   model=None, info=None, quiet: bool = False, report: bool = True) -> dict:
    """Score the model on the recordings; with ``out`` write the metrics JSON and (unless
    ``report`` is False) report.md / report.html with figures beside it."""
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
    metrics = score(recs, [run.log_mu for run in runs])
    variant = info.get("variant", "full")
    metrics["model"] = {"file": str(model_path) if model_path else None, "variant": variant,
                        "sha256": info.get("file_sha256")}
    metrics["seconds"] = time.perf_counter() - t0
    if out is not None:
        write_json(out, metrics)
    if not quiet:
        print(format_report(f"{VARIANT_NAMES.get(variant, variant)} (this run)", metrics))
    if out is not None and report:
        from ..reports.builders import evaluation_report

        evaluation_report(out, metrics, recs, [run.log_mu for run in runs], model, model_path, info, data,
                          VARIANT_NAMES.get(variant, variant))
    return metrics
