"""Component ablation for one lane change (the paper's qualitative ablation figure):
the posterior of the true class under DNC-IMM, Likelihood-only, Transition-only and No
Neural IMM, (a) at the scored sample of each horizon (h s before the crossing, that
horizon's IMM) and (b-d) over the time before the crossing, one panel per horizon."""
from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.lines import Line2D

from .. import settings
from ..common.errors import InputError
from ..model.dncimm import VARIANT_NAMES, VARIANTS
from .cases import Case, choose_lane_change
from .common import VARIANT_COLOURS, VARIANT_STYLES, FigureFile, new_figure, save, threshold_and_crossing
from .sources import Posteriors, Source

BEFORE_S = 6.0  # [s] shown before the crossing
AFTER_S = 1.0  # [s] shown after it


def _true_class_posterior(item: Posteriors, rows: np.ndarray, hi: int, cls: str) -> np.ndarray:
    return np.exp(item.log_mu[rows, hi, settings.MODES.index(cls)].astype(np.float64))


def ablation_case(source: Source, cls: str = "LCR", h: int = settings.HEADLINE_HORIZON_S) -> tuple[Case, str]:
    """The lane change the figure shows (chosen with the full model's posteriors by the
    rule of :mod:`.cases` at horizon ``h``, among lane changes scored at all three
    horizons; the other direction when no ``cls`` qualifies) and the class asked for."""
    case = choose_lane_change(source, cls, h, scored_at=settings.HORIZONS_S)
    if case is None:  # e.g. no LCR in a small test set: the other direction, said in the caption
        case = choose_lane_change(source, "LCL" if cls == "LCR" else "LCR", h, scored_at=settings.HORIZONS_S)
    if case is None:
        raise InputError("no lane change scored at all three horizons", column="DATA",
                         expected="recordings with lane changes that have 4 s in the lane being left")
    return case, cls


def plot_ablation(runs: dict[str, Posteriors], case: Case, out: Path, label: str, models: dict[str, dict],
                  asked: str | None = None, h: int = settings.HEADLINE_HORIZON_S,
                  name: str | None = None) -> FigureFile:
    """Draw the ablation figure for ``case`` (from :func:`ablation_case`): ``runs`` holds
    each variant's posteriors (the case's track at least, ``"full"`` among them),
    ``models`` each variant's ``{"file", "sha256"}``, ``label`` what was run on what."""
    cls = case.cls
    asked = asked or cls
    fig = _draw(runs, case, cls, label)
    missing = [VARIANT_NAMES[v] for v in VARIANTS if v not in runs]
    caption = (f"Component ablation for one {cls} lane change ({case.describe()}; {label}). "
               f"(a) posterior of the true class {cls} at the scored sample of each horizon (h s before "
               "the crossing, that horizon's IMM) with the predicted class above each bar; (b-d) the same "
               "posterior over time for the 3, 2 and 1 s horizon IMMs; dotted: 0.5 threshold, dashed: the "
               f"crossing. Case chosen with the full DNC-IMM by rule: {case.rule}, among lane changes "
               "scored at all three horizons."
               + (f" No {asked} lane change qualified, so an {cls} is shown." if asked != cls else "")
               + (f" Not available: {', '.join(missing)}." if missing else ""))
    selection = {"case": case.to_dict(), "asked_class": asked, "horizon_s": h,
                 "models": {v: models[v] for v in runs}}
    return save(fig, out, name or f"ablation-{cls}", "ablation", caption, selection)


def _draw(runs: dict[str, Posteriors], case: Case, cls: str, label: str):
    item = runs["full"]
    rows = item.track_rows(case.vehicle)
    frames = item.rec.table["frame"].to_numpy()[rows]
    fps = item.rec.frame_rate
    t = (frames - case.cross_frame) / fps
    window = (t >= -BEFORE_S) & (t <= AFTER_S)
    cross_row = rows[np.searchsorted(frames, case.cross_frame)]
    horizons = sorted(settings.HORIZONS_S, reverse=True)  # 3, 2, 1 s: earliest first, as time runs
    fig = new_figure(12.5, 7.2)
    grid = fig.add_gridspec(2, 3, height_ratios=[1, 1])
    ax_bar = fig.add_subplot(grid[0, :])
    time_axes = [fig.add_subplot(grid[1, k]) for k in range(3)]
    for ax in time_axes[1:]:
        ax.sharey(time_axes[0])
        ax.tick_params(labelleft=False)
    variants = list(runs)
    width = 0.8 / len(variants)
    for k, v in enumerate(variants):
        post = runs[v]
        xs, ys, preds = [], [], []
        for j, h in enumerate(horizons):
            hi = settings.HORIZONS_S.index(h)
            row = cross_row - int(round(h * fps))
            xs.append(j + (k - (len(variants) - 1) / 2) * width)
            ys.append(float(_true_class_posterior(post, np.array([row]), hi, cls)[0]))
            preds.append(settings.MODES[int(np.argmax(post.log_mu[row, hi]))])
        bars = ax_bar.bar(xs, ys, width * 0.92, color=VARIANT_COLOURS[v], label=VARIANT_NAMES[v],
                          alpha=0.9 if v == "full" else 0.75)
        for b, p in zip(bars, preds):
            ax_bar.text(b.get_x() + b.get_width() / 2, b.get_height() + 0.015, p, ha="center",
                        va="bottom", fontsize=7.5, color="0.1" if p == cls else "#c0392b",
                        fontweight="bold" if p == cls else "normal")
        for ax, h in zip(time_axes, horizons):
            hi = settings.HORIZONS_S.index(h)
            ax.plot(t[window], _true_class_posterior(post, rows[window], hi, cls), color=VARIANT_COLOURS[v],
                    ls=VARIANT_STYLES[v], lw=1.9 if v == "full" else 1.4)
    ax_bar.set_xticks(range(len(horizons)), [f"{h} s before the crossing\n({h} s IMM)" for h in horizons])
    ax_bar.set_ylim(0, 1.1)
    ax_bar.set_ylabel(f"P({cls}) at the sample [-]")
    ax_bar.axhline(0.5, color="0.35", lw=0.9, ls=":")
    ax_bar.set_title("(a) posterior of the true class at each horizon's scored sample "
                     "(text: predicted class, red = wrong)", fontsize=10)
    # No legend here: it would hide the class labels of bars near 1; the figure legend maps colours.
    ax_bar.grid(axis="y", alpha=0.25)
    for k, (ax, h) in enumerate(zip(time_axes, horizons)):
        threshold_and_crossing(ax)
        ax.axvline(-h, color="0.55", lw=0.9, ls="-.", zorder=1)
        ax.set_title(f"({'bcd'[k]}) {h} s horizon IMM", fontsize=10)
        ax.set_xlabel("time relative to the lane crossing [s]")
        ax.set_ylim(-0.02, 1.02)
        ax.grid(alpha=0.25)
    time_axes[0].set_ylabel(f"P({cls}) [-]")
    handles = [Line2D([], [], color=VARIANT_COLOURS[v], ls=VARIANT_STYLES[v], lw=1.6, label=VARIANT_NAMES[v])
               for v in variants]
    handles += [Line2D([], [], color="0.55", ls="-.", lw=0.9, label="scored sample (h s before)"),
                Line2D([], [], color="0.15", ls="--", lw=1.1, label="lane crossing")]
    fig.legend(handles=handles, loc="outside lower center", ncol=len(handles), fontsize=8.5, frameon=False)
    fig.suptitle(f"Component ablation: {cls} of recording {case.rid}, vehicle {case.vehicle_label} "
                 f"(crossing at frame {case.cross_frame}); {label}", fontsize=11)
    return fig
