"""Confusion matrices per horizon, from a metrics JSON (``evaluate --out``, a run's
``metrics.json`` or a variant's ``.metrics.json`` of ``ablate``)."""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from .. import settings
from ..common.errors import InputError
from ..evaluation.metrics import Metrics
from .common import FigureFile, new_figure, save, short_hash


def read_metrics(path: Path) -> dict:
    """A metrics JSON with per-horizon confusion matrices, checked."""
    path = Path(path)
    if not path.exists():
        raise InputError("not found", file=path, expected="a metrics JSON (evaluate --out, or a run's metrics.json)")
    try:
        metrics = json.loads(path.read_text())
    except json.JSONDecodeError as exc:
        raise InputError(f"not valid JSON ({exc.msg})", file=path, row=exc.lineno,
                         expected="a metrics JSON written by sumo-dncimm") from None
    horizons = metrics.get("horizons") if isinstance(metrics, dict) else None
    if not isinstance(horizons, dict) or not horizons:
        raise InputError("no per-horizon metrics", file=path, column="horizons",
                         expected="a metrics JSON written by sumo-dncimm evaluate / cosim")
    for h, m in horizons.items():
        cm = np.asarray(m.get("confusion", []))
        if cm.shape != (3, 3):
            raise InputError(f"horizon {h}: confusion matrix of shape {cm.shape}", file=path,
                             column=f"horizons.{h}.confusion", expected="a 3x3 matrix (rows true LK/LCL/LCR)")
    return metrics


def describe_metrics(metrics: dict, path: Path | None = None) -> str:
    """'DNC-IMM full a1b2c3d4e5f6, recordings 02' and the like, for titles."""
    model = metrics.get("model", {})
    run = metrics.get("run", {})
    parts = [f"model {model.get('variant', '?')} {short_hash(model.get('sha256'))}"]
    if run.get("network"):
        parts.append(f"free traffic on {run['network']} at {run.get('demand', 0):g} veh/h")
    elif metrics.get("recordings"):
        parts.append("recording" + ("s " if len(metrics["recordings"]) > 1 else " ") + ", ".join(metrics["recordings"]))
    if path is not None:
        parts.append(Path(path).name)
    return "; ".join(parts)


def plot_confusion(metrics: Metrics | dict | Path, out: Path, name: str = "confusion", label: str | None = None
                   ) -> FigureFile:
    """One matrix per horizon: counts, coloured by the row share (recall)."""
    path = None
    if isinstance(metrics, Metrics):
        metrics = metrics.to_dict()
    elif not isinstance(metrics, dict):
        path = Path(metrics)
        metrics = read_metrics(path)
    label = label or describe_metrics(metrics, path)
    horizons = sorted(metrics["horizons"], key=float)
    fig = new_figure(4.0 * len(horizons) + 1.0, 5.0)
    axes = np.atleast_1d(fig.subplots(1, len(horizons)))
    image = None
    for ax, h in zip(axes, horizons):
        m = metrics["horizons"][h]
        cm = np.asarray(m["confusion"], np.float64)
        share = np.divide(cm, cm.sum(axis=1, keepdims=True), out=np.zeros_like(cm),
                          where=cm.sum(axis=1, keepdims=True) > 0)
        image = ax.imshow(share, cmap="Blues", vmin=0, vmax=1)
        for i in range(3):
            for j in range(3):
                ax.text(j, i, f"{int(cm[i, j])}\n({100 * share[i, j]:.0f}%)", ha="center", va="center",
                        fontsize=9, color="white" if share[i, j] > 0.55 else "0.1")
        ax.set_xticks(range(3), settings.MODES)
        ax.set_yticks(range(3), settings.MODES)
        ax.set_xlabel("predicted class")
        ax.set_title(f"{h} s before the crossing ({h} s IMM)\nmacro F1 {m['macro_f1']:.3f}", fontsize=10)
    axes[0].set_ylabel("true class")
    fig.colorbar(image, ax=list(axes), shrink=0.8, label="share of the true class (recall) [-]")
    fig.suptitle(f"Confusion matrices per horizon: {label}", fontsize=11)
    support = metrics["horizons"][horizons[0]].get("support", {})
    caption = (f"Confusion matrices of the scored samples per horizon ({label}); rows: true class, columns: "
               "predicted class; numbers: sample counts and the share of the true class. Samples: "
               + ", ".join(f"{k} {v}" for k, v in support.items()) + f" at {horizons[0]} s.")
    return save(fig, out, name, "confusion", caption, {"metrics": str(path) if path else None})
