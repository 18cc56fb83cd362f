"""Mode probabilities over time for representative LK, LCL and LCR vehicles (the
paper's mode-probability figure): P(LK), P(LCL), P(LCR) of one horizon's IMM against
the time to the lane crossing, the crossing dashed, the 0.5 threshold dotted."""
from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.lines import Line2D
from matplotlib.patches import Patch

from .. import settings
from .cases import Case, choose_lane_change, choose_lane_keeping
from .common import MODE_COLOURS, FigureFile, horizon_text, new_figure, save, threshold_and_crossing
from .sources import Source

BEFORE_S = 8.0  # [s] shown before a crossing
AFTER_S = 3.0  # [s] shown after it
LK_SHOWN_S = 30.0  # [s] at most this much of a lane keeper's track


def case_window(source: Source, case: Case, before: float = BEFORE_S, after: float = AFTER_S
                ) -> tuple[np.ndarray, np.ndarray]:
    """(rows of the track in the window, their time [s]: to the crossing, or since the
    lane keeper appeared)."""
    item = source.items[case.item]
    rows = item.track_rows(case.vehicle)
    frames = item.rec.table["frame"].to_numpy()[rows]
    fps = item.rec.frame_rate
    if case.cls == "LK":
        t = (frames - frames[0]) / fps
        keep = t <= LK_SHOWN_S
    else:
        t = (frames - case.cross_frame) / fps
        keep = (t >= -before) & (t <= after)
    return rows[keep], t[keep]


def _panel(ax, source: Source, case: Case | None, cls: str, hi: int) -> None:
    if case is None:
        ax.text(0.5, 0.5, f"no {cls} vehicle\nin this source", ha="center", va="center",
                transform=ax.transAxes, color="0.4")
        ax.set_title(cls)
        ax.set_xlabel("time relative to the lane crossing [s]")
        return
    item = source.items[case.item]
    rows, t = case_window(source, case)
    p = np.exp(item.log_mu[rows, hi].astype(np.float64))
    for j, m in enumerate(settings.MODES):
        ax.plot(t, p[:, j], color=MODE_COLOURS[m], lw=1.8 if m == cls else 1.3, label=f"P({m})")
    threshold_and_crossing(ax, crossing=case.cls != "LK")
    if case.cls == "LK":
        ax.set_xlabel("time since the vehicle appeared [s]")
        ax.set_title(f"LK: recording {case.rid}, vehicle {case.vehicle_label}\n"
                     f"no crossing; mean P(LK) {case.mean_p_lk:.2f}", fontsize=10)
    else:
        if case.lead_time_s and case.lead_time_s > 0:
            ax.axvspan(-case.lead_time_s, 0, color=MODE_COLOURS[cls], alpha=0.12, lw=0)
        ax.set_xlabel("time relative to the lane crossing [s]")
        ax.set_title(f"{cls}: recording {case.rid}, vehicle {case.vehicle_label}\n"
                     f"lead time {case.lead_time_s:.2f} s", fontsize=10)
    ax.set_ylim(-0.02, 1.02)
    ax.grid(alpha=0.25)


def choose_cases(source: Source, h: int) -> dict[str, Case | None]:
    """The LK, LCL and LCR cases of the figure (rules in :mod:`.cases`; they read the
    posteriors of every track)."""
    return {"LK": choose_lane_keeping(source, h), "LCL": choose_lane_change(source, "LCL", h),
            "LCR": choose_lane_change(source, "LCR", h)}


def plot_modes(source: Source, out: Path, h: int = settings.HEADLINE_HORIZON_S,
               name: str | None = None) -> FigureFile:
    """Draw the figure for ``source`` at horizon ``h``; returns the written files."""
    hi = settings.HORIZONS_S.index(h)
    cases = choose_cases(source, h)
    fig = new_figure(13.5, 4.2)
    axes = fig.subplots(1, 3, sharey=True)
    for ax, cls in zip(axes, settings.MODES):
        _panel(ax, source, cases[cls], cls, hi)
    axes[0].set_ylabel("mode probability [-]")
    handles = [Line2D([], [], color=MODE_COLOURS[m], lw=1.6, label=f"P({m})") for m in settings.MODES]
    handles += [Patch(color="0.5", alpha=0.25, lw=0, label="lead time (correct up to the crossing)"),
                Line2D([], [], color="0.15", ls="--", lw=1.1, label="lane crossing"),
                Line2D([], [], color="0.35", ls=":", lw=0.9, label="0.5 threshold")]
    fig.legend(handles=handles, loc="outside lower center", ncol=len(handles), fontsize=9, frameon=False)
    fig.suptitle(f"IMM mode probabilities, {horizon_text(h)}: {source.label}", fontsize=11)
    caption = (f"Mode probabilities of the {h} s horizon IMM for representative LK, LCL and LCR "
               f"vehicles ({source.label}). Dashed vertical line: lane crossing; dotted: the 0.5 "
               "decision threshold; shaded: the lead time (correct up to the crossing). Chosen by rule: "
               + "; ".join(f"{c}: {cases[c].rule} ({cases[c].describe()})" if cases[c] else f"{c}: none"
                           for c in settings.MODES) + ".")
    selection = {"horizon_s": h, "source": source.label,
                 "cases": {c: (cases[c].to_dict() if cases[c] else None) for c in settings.MODES}}
    return save(fig, out, name or f"modes-h{h}", "modes", caption, selection)
