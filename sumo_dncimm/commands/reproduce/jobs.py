"""The jobs of a reproduction, each run as its own process:
``sumo-dncimm reproduce DATA --out DIR --job NAME``.

A job reads the plan from ``DIR/reproduce.json``, does one unit of work, writes its
outputs atomically (a temporary name, renamed when complete) and last of all its record
``DIR/jobs/NAME/done.json`` (wall and CPU time, peak resident memory, command, host):
a job with a record is finished and never run again; one without is run from scratch.
Its stderr also goes to ``DIR/jobs/NAME/log.txt`` as it runs, where ``reproduce``
reads its progress.

* ``import-XX``: read and validate recording XX of DATA and import it into ``DIR/work/XX``
  (:func:`highd_import.importer.write_recording`, the ``import`` command's);
* ``windows-XX``: the training samples and windows of one training or validation
  recording, saved as a part (:mod:`sumo_dncimm.training.store`): one recording's table
  in memory at a time;
* ``train-VARIANT``: :func:`sumo_dncimm.commands.train.train_model` on the parts, their
  feature rows read from disk per batch;
* ``eval-VARIANT-XX``: the model over every track of test recording XX, as
  co-simulation runs it (:func:`sumo_dncimm.evaluation.offline.run_recording`): its
  posteriors and that recording's metrics;
* ``report``: every model scored on all test recordings together, tables, figures,
  report (:mod:`.report`).
"""
from __future__ import annotations

import os
import platform
import resource
import shutil
import socket
import sys
import time
from dataclasses import asdict
from pathlib import Path

import numpy as np

from ... import settings
from ...common.errors import InputError
from ...common.files import write_json
from ...progress import Progress, say
from .plan import DONE, Layout, read_plan

# Each job imports what it needs when it runs: torch and matplotlib alone are ~300 MB
# resident, which the import and windows jobs, the largest in memory, never use.

LOG = "log.txt"


def peak_rss_mb() -> float:
    """Peak resident memory of this process so far [MB] (Linux reports KiB)."""
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    return peak / 1024.0 if sys.platform != "darwin" else peak / 2**20


class _Tee:
    """stderr that also goes, line by line, to the job's log."""

    def __init__(self, stream, path: Path):
        self.stream, self.file = stream, open(path, "a", buffering=1, encoding="utf-8")

    def write(self, text: str) -> int:
        self.file.write(text)
        return self.stream.write(text)

    def flush(self) -> None:
        self.file.flush()
        self.stream.flush()

    def isatty(self) -> bool:
        return False


def _replace_dir(tmp: Path, target: Path) -> None:
    if target.exists():
        shutil.rmtree(target)
    os.replace(tmp, target)


def _scratch(target: Path) -> Path:
    tmp = target.with_name(f".{target.name}.partial")
    shutil.rmtree(tmp, ignore_errors=True)
    tmp.parent.mkdir(parents=True, exist_ok=True)
    return tmp


# --- the jobs -------------------------------------------------------------------------------------
def import_job(plan: dict, layout: Layout, rid: str) -> dict:
    from highd_import.importer import write_recording
    from highd_import.prepare import PREPARE_COLUMNS
    from highd_import.reader import read_recording

    # every check of `import` (file, line and column); only the columns the import reads kept
    rec = read_recording(Path(plan["data"]), rid, PREPARE_COLUMNS)
    tmp = _scratch(layout.work / rid)
    summary = write_recording(rec, tmp)
    _replace_dir(tmp, layout.work / rid)
    say(summary.line())
    return {"summary": asdict(summary)}


def windows_job(plan: dict, layout: Layout, rid: str) -> dict:
    from ...sources.recording import load_imported
    from ...training.dataset import WINDOW_COLUMNS, build_windows
    from ...training.samples import samples_of
    from ...training.store import write_part

    opts = plan["options"]
    rec = load_imported(layout.work / rid, list(WINDOW_COLUMNS))
    samples = samples_of([rec], opts["lk_ratio"], opts["seed"])
    ws = None
    if len(samples):
        try:
            ws = build_windows([rec], samples)
        except ValueError:  # every window would start before its track
            ws = None
    write_part(ws, layout.windows / rid, {"recording": rid})
    n = len(ws) if ws is not None else 0
    say(f"{rid}: {n} samples, {0 if ws is None else len(ws.base)} feature rows")
    return {"samples": n, "rows": 0 if ws is None else int(len(ws.base)),
            "by_class": {m: int((ws.label == i).sum()) if ws is not None else 0
                         for i, m in enumerate(settings.MODES)}}


def train_job(plan: dict, layout: Layout, variant: str, threads: int) -> dict:
    from ...training.store import load_parts
    from ...training.train import kept_epochs
    from ..train import train_model

    opts, split = plan["options"], plan["split"]
    sets = []
    for part in ("train", "val"):
        ws = load_parts([layout.windows / r for r in split[part]])
        if ws is None:
            which = "training" if part == "train" else "validation"
            raise InputError(f"the {which} recordings ({','.join(split[part])}) hold no lane changes to learn from",
                             file=layout.work, expected="recordings with lane changes (longer or denser recordings)")
        sets.append(ws)
    say(f"samples: {len(sets[0])} train, {len(sets[1])} validation; feature rows {len(sets[0].base)} + "
        f"{len(sets[1].base)} read from {layout.windows}")
    settings.TRAIN_THREADS = threads  # the trainer's torch threads (one per job: see the README)
    path, result, _ = train_model(layout.work, layout.model(variant), variant, opts["epochs"], opts["seed"],
                                  split={k: split[k] for k in ("train", "val", "test")}, sets=tuple(sets),
                                  lk_ratio=opts["lk_ratio"])
    return {"model": str(path), "best_epoch": result.best_epoch, "kept": kept_epochs(result),
            "train_seconds": result.seconds,
            "samples": {"train": len(sets[0]), "val": len(sets[1])}, "epochs": len(result.history)}


def eval_job(plan: dict, layout: Layout, variant: str, rid: str) -> dict:
    from ...evaluation.offline import run_recording
    from ...evaluation.score import score
    from ...model.modelfile import load_model
    from ...sources.recording import load_imported

    model, info = load_model(layout.model(variant))
    rec = load_imported(layout.work / rid)
    bar = Progress(len(rec.tracks.ids), f"evaluate {variant} {rid}", "tracks")
    run = run_recording(model, rec, progress=bar.update)
    bar.close()
    metrics = score([rec], [run.log_mu])
    metrics.model = {"file": str(layout.model(variant)), "variant": variant, "sha256": info.get("file_sha256")}
    target = layout.eval_dir(variant, rid)
    tmp = _scratch(target)
    tmp.mkdir()
    np.save(tmp / "log_mu.npy", run.log_mu)
    write_json(tmp / "metrics.json", metrics.to_dict())
    _replace_dir(tmp, target)
    h = metrics.horizons
    say(f"{variant} on {rid}: macro F1 " + " / ".join(f"{h[k].macro_f1:.3f}" for k in sorted(h)) + " (1/2/3 s)")
    return {"rows": len(rec.table), "macro_f1": {str(k): h[k].macro_f1 for k in h}}


def run_job(out: Path, name: str, threads: int = 1) -> int:
    """Run job ``name`` of the reproduction in ``out`` (see the module docstring)."""
    layout = Layout(out)
    plan = read_plan(layout.plan)
    folder = layout.job_dir(name)
    folder.mkdir(parents=True, exist_ok=True)
    sys.stderr = _Tee(sys.stderr, folder / LOG)
    started, t0, c0 = time.time(), time.perf_counter(), time.process_time()
    kind, _, rest = name.partition("-")
    if kind == "import":
        result = import_job(plan, layout, rest)
    elif kind == "windows":
        result = windows_job(plan, layout, rest)
    elif kind == "train":
        result = train_job(plan, layout, rest, threads)
    elif kind == "eval":
        variant, _, rid = rest.rpartition("-")
        result = eval_job(plan, layout, variant, rid)
    elif name == "report":
        from .report import write_report

        result = write_report(plan, layout)
    else:
        raise InputError(f"unknown job '{name}'", column="--job", expected="a job of the plan")
    record = {"job": name, "stage": {"eval": "evaluate"}.get(kind, kind), "wall_s": time.perf_counter() - t0,
              "cpu_s": time.process_time() - c0, "peak_rss_mb": peak_rss_mb(), "threads": threads,
              "started": time.strftime("%Y-%m-%dT%H:%M:%S", time.localtime(started)),
              "finished": time.strftime("%Y-%m-%dT%H:%M:%S"), "host": socket.gethostname(), "pid": os.getpid(),
              "python": platform.python_version(), "command": list(sys.argv), "result": result}
    write_json(folder / DONE, record)  # last: the job is finished
    say(f"{name}: done in {record['wall_s']:.1f} s, peak {record['peak_rss_mb']:.0f} MB resident")
    return 0
