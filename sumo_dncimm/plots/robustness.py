"""Macro F1 and false alarms per hour of lane keeping against the position noise added
to the recordings (``sumo-dncimm robustness``)."""
from __future__ import annotations

from pathlib import Path

from matplotlib.lines import Line2D

from .. import settings
from ..evaluation.robustness import NoiseResult
from .common import FigureFile, new_figure, save
from .sweep import HORIZON_COLOURS, HORIZON_MARKERS


def plot_robustness(results: list[NoiseResult], out: Path, label: str, name: str = "robustness-noise") -> FigureFile:
    """(a) macro F1 and (b) false alarms per hour of lane keeping per horizon IMM against
    the noise sd; solid: the posterior's argmax, dashed: the decision rule."""
    x = [100.0 * r.noise_m for r in results]  # [cm]
    fig = new_figure(11.5, 4.4)
    ax_f1, ax_fa = fig.subplots(1, 2)
    for h in settings.HORIZONS_S:
        style = dict(color=HORIZON_COLOURS[h], marker=HORIZON_MARKERS[h], lw=1.6)
        ax_f1.plot(x, [r.metrics.horizons[h].macro_f1 for r in results], **style)
        ax_fa.plot(x, [r.metrics.horizons[h].false_alarms_per_hour for r in results], **style)
        if all(r.metrics.decision is not None for r in results):
            dashed = {**style, "ls": "--", "lw": 1.0, "mfc": "none"}
            ax_f1.plot(x, [r.metrics.decision.horizons[h].macro_f1 for r in results], **dashed)
            ax_fa.plot(x, [r.metrics.decision.horizons[h].false_alarms_per_hour for r in results], **dashed)
    ax_f1.set_ylabel("macro F1 [-]")
    ax_f1.set_ylim(0, 1.02)
    ax_f1.set_title("(a) macro F1 of the scored samples", fontsize=10)
    ax_fa.set_ylabel("false alarms per hour of lane keeping [1/h]")
    ax_fa.set_yscale("symlog", linthresh=10.0)
    ax_fa.set_title("(b) LCL/LCR onsets while keeping the lane", fontsize=10)
    for ax in (ax_f1, ax_fa):
        ax.set_xlabel("position noise added, sd per axis and frame [cm]")
        ax.grid(alpha=0.3)
    handles = [Line2D([], [], color=HORIZON_COLOURS[h], marker=HORIZON_MARKERS[h], label=f"{h} s horizon IMM")
               for h in settings.HORIZONS_S]
    handles += [Line2D([], [], color="0.3", label="solid: argmax"),
                Line2D([], [], color="0.3", ls="--", lw=1.0, label="dashed: decision rule")]
    fig.legend(handles=handles, loc="outside lower center", ncol=len(handles), fontsize=9, frameon=False)
    fig.suptitle(f"Robustness to position noise ({label})", fontsize=11)
    caption = (f"Macro F1 and false alarms per hour of lane keeping of each horizon's IMM against the "
               f"Gaussian position noise added to every frame before the features ({label}).")
    return save(fig, out, name, "robustness", caption, {"noise_m": [r.noise_m for r in results]})
