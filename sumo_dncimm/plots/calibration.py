"""Calibration case analysis (the paper's calibration figure): four panels on one time
axis for one lane change toward x (LCL or LCR):

(a) the front gap in the adjacent lane toward the change and the lateral velocity toward it,
(b) the transition correction Delta(LK->LCx) and the centred likelihood score r'(LCx),
(c) the base and the calibrated LK->LCx transition probability,
    Pi_t = softmax_row(log Pi_base + beta * Delta_t),
(d) the mode posterior.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.lines import Line2D

from .. import settings
from ..common.errors import InputError
from ..features import INSTANT
from .cases import Case, choose_lane_change
from .common import MODE_COLOURS, FigureFile, horizon_text, new_figure, save, short_hash
from .modes import case_window
from .sources import Source

BEFORE_S = 6.0  # [s] shown before the crossing
AFTER_S = 2.0  # [s] shown after it
_INSTANT_INDEX = {f.name: i for i, f in enumerate(INSTANT)}


def calibrated_transition(log_pi_base: np.ndarray, delta: np.ndarray, beta: float) -> np.ndarray:
    """[T,3,3] softmax_row(log Pi_base + beta Delta_t) (the paper's Eq. 6), in float64."""
    z = log_pi_base[None].astype(np.float64) + beta * delta.astype(np.float64)
    z -= z.max(axis=-1, keepdims=True)
    e = np.exp(z)
    return e / e.sum(axis=-1, keepdims=True)


def calibration_case(source: Source, cls: str = "LCR", h: int = settings.HEADLINE_HORIZON_S) -> tuple[Case, str]:
    """The lane change the figure shows for ``cls`` at horizon ``h`` (the rule of
    :mod:`.cases`; the other direction when no ``cls`` qualifies) and the class asked
    for. Reads the posteriors of the source's lane-change tracks."""
    if cls not in ("LCL", "LCR"):
        raise InputError(f"unknown class {cls!r}", column="--class", expected="LCL or LCR")
    if not source.has_features:
        raise InputError("a free run's log holds no neighbour gaps for panel (a)", column="SOURCE",
                         expected="a replay run folder, or recordings (DATA) with --model")
    if source.model is None:
        raise InputError("the model file is needed for the base transition matrix", column="--model",
                         expected="--model MODEL.pt (the run's own model file is not where metrics.json says)")
    case = choose_lane_change(source, cls, h)
    if case is None:
        case = choose_lane_change(source, "LCL" if cls == "LCR" else "LCR", h)
    if case is None:
        raise InputError("no scored lane change to show", column="SOURCE",
                         expected=f"recordings with lane changes of at least {h + 1} s in the lane being left")
    return case, cls


def plot_calibration(source: Source, out: Path, case: Case, asked: str | None = None,
                     h: int = settings.HEADLINE_HORIZON_S, name: str | None = None) -> FigureFile:
    """Draw the figure for ``case`` (from :func:`calibration_case`) of ``source`` at horizon
    ``h``; the case's track needs its calibration signals."""
    cls = case.cls
    asked = asked or cls
    item = source.items[case.item]
    if item.missing(case.vehicle, signals=True):
        raise InputError("the prediction log holds no calibration signals", column="delta_*",
                         expected="a log written by this version of 'sumo-dncimm cosim'")
    hi = settings.HORIZONS_S.index(h)
    x = settings.MODES.index(cls)
    rows, t = case_window(source, case, BEFORE_S, AFTER_S)
    inst = item.context().instants(rows)
    side = "left" if cls == "LCL" else "right"
    gap = inst[:, _INSTANT_INDEX[f"{side}Preceding.gap"]].astype(np.float64)
    sign = 1.0 if cls == "LCL" else -1.0  # d is positive to the left
    v_toward = sign * inst[:, _INSTANT_INDEX["v_d"]].astype(np.float64)
    delta = item.delta[rows, hi]
    r = item.r_centred[rows, hi]
    model = source.model
    log_pi_base = model.log_pi_base
    beta = float(model.beta)
    pi = calibrated_transition(log_pi_base, delta, beta)
    p = np.exp(item.log_mu[rows, hi].astype(np.float64))

    fig = new_figure(9.5, 10.0)
    axes = fig.subplots(4, 1, sharex=True)
    ax = axes[0]
    # A gap of NEIGHBOUR_RANGE means "no vehicle in range": not drawn, so no fake ramps to it.
    ax.plot(t, np.where(gap >= settings.NEIGHBOUR_RANGE - 1e-3, np.nan, gap), color="#2c7fb8", lw=1.6)
    if not (gap < settings.NEIGHBOUR_RANGE - 1e-3).any():
        ax.text(0.02, 0.5, f"no vehicle ahead in the {side} lane within {settings.NEIGHBOUR_RANGE:g} m",
                transform=ax.transAxes, color="#2c7fb8", va="center", fontsize=9)
    ax.set_ylabel(f"{side} front gap [m]", color="#2c7fb8")
    ax.tick_params(axis="y", colors="#2c7fb8")
    ax.set_ylim(min(0.0, float(np.nanmin(gap)) if len(gap) else 0.0), settings.NEIGHBOUR_RANGE * 1.05)
    twin = ax.twinx()
    twin.plot(t, v_toward, color="#d95f02", lw=1.6)
    twin.axhline(0, color="#d95f02", lw=0.6, alpha=0.5)
    twin.set_ylabel(f"lateral velocity\ntoward the {side} [m/s]", color="#d95f02")
    twin.tick_params(axis="y", colors="#d95f02")
    ax.set_title(f"(a) context: {side}-lane front gap (not drawn: no vehicle within "
                 f"{settings.NEIGHBOUR_RANGE:g} m) and lateral velocity toward the change", fontsize=10)
    ax = axes[1]
    ax.plot(t, delta[:, 0, x], color="#7b3294", lw=1.6, label=f"\u0394(LK\u2192{cls})")
    ax.plot(t, r[:, x], color="#008837", lw=1.6, label=f"r\u2032({cls})")
    ax.axhline(0, color="0.5", lw=0.6)
    ax.set_ylabel("correction [-]")
    if model.variant not in ("full", "transition-only", "likelihood-only"):
        ax.text(0.5, 0.5, "no neural corrections in this variant", transform=ax.transAxes, ha="center")
    ax.legend(loc="upper left", fontsize=8.5)
    ax.set_title(f"(b) calibration signals (\u0394 bounded to \u00b13, r\u2032 centred over the modes; "
                 f"\u03b2 = {beta:g}, \u03b1 = {float(model.alpha):g})", fontsize=10)
    ax = axes[2]
    ax.semilogy(t, np.full(len(t), np.exp(log_pi_base[0, x])), color="0.4", ls="--", lw=1.4,
                label=f"base \u03a0(LK\u2192{cls})")
    ax.semilogy(t, pi[:, 0, x], color="#7b3294", lw=1.8, label=f"calibrated \u03a0(LK\u2192{cls})")
    ax.set_ylabel("per-step probability [-]")
    low = min(float(np.exp(log_pi_base[0, x])), float(np.nanmin(pi[:, 0, x])) if len(pi) else 1.0)
    ax.set_ylim(low / 2.0, 1.0)
    ax.legend(loc="upper left", fontsize=8.5)
    ax.set_title(f"(c) LK\u2192{cls} transition probability per {settings.DT * 1000:g} ms step", fontsize=10)
    ax = axes[3]
    for j, m in enumerate(settings.MODES):
        ax.plot(t, p[:, j], color=MODE_COLOURS[m], lw=1.8 if m == cls else 1.3, label=f"P({m})")
    ax.axhline(0.5, color="0.35", lw=0.9, ls=":")
    ax.set_ylim(-0.02, 1.02)
    ax.set_ylabel("mode probability [-]")
    ax.legend(loc="center left", fontsize=8.5)
    ax.set_title("(d) IMM mode posterior", fontsize=10)
    ax.set_xlabel("time relative to the lane crossing [s]")
    for ax in axes:
        ax.axvline(0.0, color="0.15", lw=1.1, ls="--", zorder=1)
        ax.grid(alpha=0.25)
    fig.legend(handles=[Line2D([], [], color="0.15", ls="--", lw=1.1, label="lane crossing"),
                        Line2D([], [], color="0.35", ls=":", lw=0.9, label="0.5 threshold")],
               loc="outside lower center", ncol=2, fontsize=8.5, frameon=False)
    fig.suptitle(f"Calibration case analysis, {horizon_text(h)}: {cls} of recording {case.rid}, "
                 f"vehicle {case.vehicle_label}\n{source.label}; model {model.variant} "
                 f"{short_hash(source.info.get('file_sha256'))}", fontsize=11)
    caption = (f"Calibration signals of the {h} s horizon IMM for one {cls} lane change ({case.describe()}; "
               f"{source.label}). (a) {side}-lane front gap and lateral velocity toward the change; "
               f"(b) \u0394(LK\u2192{cls}) and r\u2032({cls}); (c) base and calibrated LK\u2192{cls} "
               "transition probability, softmax_row(log \u03a0_base + \u03b2\u0394); (d) mode posterior. "
               f"Dashed: the crossing. Chosen by rule: {case.rule}."
               + (f" No {asked} lane change qualified, so an {cls} is shown." if asked != cls else ""))
    selection = {"case": case.to_dict(), "asked_class": asked, "horizon_s": h,
                 "model": {"file": str(source.model_path), "sha256": source.info.get("file_sha256"),
                           "variant": model.variant, "beta": beta}}
    return save(fig, out, name or f"calibration-{cls}-h{h}", "calibration", caption, selection)
