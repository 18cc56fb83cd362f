"""Classification metrics of intention predictions.

* per-class F1 and macro F1 (the paper's Eq. 14-15), support and confusion matrix;
* robust prediction time of a lane change: the unbroken run of correct predictions
  counted back from the crossing (the frame before it), in seconds;
* false alarms per hour of lane keeping: onsets of an LCL/LCR prediction on frames
  labelled lane keeping, per hour of such frames;
* lane-change recall by the lateral speed toward the target lane at the sample time
  (the recording's own velocity, not our filter's): a lane change recalled while the
  vehicle does not yet move sideways was predicted from its context, one recalled while it
  moves was detected in its motion. The two fail differently on drivers a model never saw.
"""
from __future__ import annotations

from dataclasses import asdict, dataclass, field, fields

import numpy as np

from .. import settings

N_CLASSES = len(settings.MODES)
LATERAL_SPEED_EDGES = (0.1, 0.3)  # [m/s] below 0.1: no visible move yet; 0.1-0.3 starting; above: moving


def confusion(y_true: np.ndarray, y_pred: np.ndarray, n: int = N_CLASSES) -> np.ndarray:
    """[n, n] counts; row = true class, column = predicted class."""
    return np.bincount(np.asarray(y_true) * n + np.asarray(y_pred), minlength=n * n).reshape(n, n)


def f1_scores(y_true: np.ndarray, y_pred: np.ndarray) -> dict:
    """Per-class F1, macro F1, support and confusion of one horizon.

    A class with neither true nor predicted samples has F1 0 (and counts in the macro
    mean: the metric must not look better by leaving a class out).
    """
    cm = confusion(y_true, y_pred)
    tp = np.diag(cm).astype(np.float64)
    precision = np.divide(tp, cm.sum(axis=0), out=np.zeros(N_CLASSES), where=cm.sum(axis=0) > 0)
    recall = np.divide(tp, cm.sum(axis=1), out=np.zeros(N_CLASSES), where=cm.sum(axis=1) > 0)
    denom = precision + recall
    f1 = np.divide(2 * precision * recall, denom, out=np.zeros(N_CLASSES), where=denom > 0)
    return {
        "macro_f1": float(f1.mean()),
        "f1": {m: float(v) for m, v in zip(settings.MODES, f1)},
        "precision": {m: float(v) for m, v in zip(settings.MODES, precision)},
        "recall": {m: float(v) for m, v in zip(settings.MODES, recall)},
        "support": {m: int(v) for m, v in zip(settings.MODES, cm.sum(axis=1))},
        "confusion": cm.tolist(),
    }


def robust_prediction_time(pred_before_crossing: np.ndarray, valid: np.ndarray, label: np.ndarray,
                           dt: float = settings.DT) -> np.ndarray:
    """[E] seconds of unbroken correct prediction before each crossing.

    pred_before_crossing [E, T]: predicted class at frames c-1, c-2, ... c-T (nearest first);
    valid [E, T]: the frame exists in the track (and is in the lane being left);
    label [E]: true class of each event. The run stops at the first wrong or missing frame.
    """
    correct = (pred_before_crossing == label[:, None]) & valid
    broken = ~correct
    first_broken = np.where(broken.any(axis=1), broken.argmax(axis=1), correct.shape[1])
    return first_broken * dt


def false_alarms_per_hour(pred: np.ndarray, is_lk: np.ndarray, track: np.ndarray,
                          dt: float = settings.DT) -> tuple[float, int, float]:
    """(alarms per hour, alarms, hours) of LCL/LCR onsets on lane-keeping frames.

    pred [N] predicted class per row, is_lk [N] row is labelled lane keeping, track [N]
    track id; rows sorted by track then frame. An onset is an LK-labelled row predicted
    as a lane change whose previous row (same track) was not predicted as one.
    """
    lc = pred != 0
    prev_lc = np.r_[False, lc[:-1] & (track[1:] == track[:-1])]
    onsets = int((lc & ~prev_lc & is_lk).sum())
    hours = float(is_lk.sum()) * dt / 3600.0
    return (onsets / hours if hours > 0 else float("nan")), onsets, hours


def reversed_after_crossing(pred_after_crossing: np.ndarray, valid: np.ndarray, label: np.ndarray) -> np.ndarray:
    """[E] bool: the opposite lane change is predicted on some frame after each crossing.

    pred_after_crossing [E, T]: predicted class at frames c, c+1, ... c+T-1 (the crossing's
    row first); valid [E, T]: the frame exists in the track; label [E]: the true class
    (1 LCL, 2 LCR). Settling into the new lane brakes the lateral motion, which an IMM's
    mode toward the old lane explains well: an alarm in the direction just left.
    """
    return ((pred_after_crossing == (3 - label)[:, None]) & valid).any(axis=1)


def recall_by_lateral_speed(y_true: np.ndarray, y_pred: np.ndarray, v_toward: np.ndarray,
                            edges=LATERAL_SPEED_EDGES) -> list[dict]:
    """Recall of the lane-change samples in bins of ``v_toward`` [m/s].

    y_true, y_pred [S] classes (LK samples are left out), v_toward [S] the lateral speed
    toward the target lane at the sample (v_d for LCL, -v_d for LCR; negative: moving
    away). Bins ``[-inf, e_0), [e_0, e_1), ..., [e_last, inf)``; each
    ``{"from", "to", "samples", "recall"}`` (bounds None where open; recall None when empty:
    JSON has no NaN, and a metrics file must read back equal).
    """
    lc = np.asarray(y_true) != 0
    v = np.asarray(v_toward, np.float64)[lc]
    hit = (np.asarray(y_pred) == np.asarray(y_true))[lc]
    which = np.searchsorted(np.asarray(edges, np.float64), v, side="right")
    bounds = [None, *edges, None]
    out = []
    for b in range(len(edges) + 1):
        m = which == b
        out.append({"from": bounds[b], "to": bounds[b + 1], "samples": int(m.sum()),
                    "recall": float(hit[m].mean()) if m.any() else None})
    return out


def speed_bin_label(lo: float | None, hi: float | None) -> str:
    """``< 0.1``, ``0.1-0.3``, ``>= 0.3`` [m/s]: a bin of :func:`recall_by_lateral_speed` by its bounds."""
    if lo is None:
        return f"< {hi:g}"
    if hi is None:
        return f">= {lo:g}"
    return f"{lo:g}-{hi:g}"


def speed_bins_text(edges=LATERAL_SPEED_EDGES) -> str:
    """``< 0.1 / 0.1-0.3 / >= 0.3``: the bins of :func:`recall_by_lateral_speed`, for headers."""
    bounds = [None, *edges, None]
    return " / ".join(speed_bin_label(a, b) for a, b in zip(bounds[:-1], bounds[1:]))


# --- typed results ---------------------------------------------------------------------------
@dataclass(frozen=True)
class LeadTime:
    """Robust prediction time of the scored lane changes [s]: mean, median, and how many."""

    mean: float
    median: float
    events: int


@dataclass(frozen=True)
class HorizonMetrics:
    """The scores of one horizon's IMM: at the samples (F1 per class and macro, precision,
    recall, support, confusion with rows = true class, ECE of the posterior) and over every
    frame (lead time of each lane change, false alarms per hour of lane keeping)."""

    macro_f1: float
    f1: dict[str, float]
    precision: dict[str, float]
    recall: dict[str, float]
    support: dict[str, int]
    confusion: list[list[int]]
    ece: float
    robust_prediction_time_s: LeadTime
    false_alarms_per_hour: float
    false_alarms: int
    lane_keeping_hours: float
    #: share of the lane changes followed, within SETTLE_AFTER_S, by a prediction of the
    #: opposite direction (NaN in files written before it was scored)
    reversed_after_crossing: float = float("nan")
    #: lane-change recall by lateral speed toward the target at the sample
    #: (:func:`recall_by_lateral_speed`; empty in files written before it was scored)
    recall_by_lateral_speed: list = field(default_factory=list)

    def to_dict(self) -> dict:
        return asdict(self)

    @classmethod
    def from_dict(cls, d: dict) -> "HorizonMetrics":
        return cls(**{**{f.name: d[f.name] for f in fields(cls) if f.name in d},
                      "robust_prediction_time_s": LeadTime(**d["robust_prediction_time_s"])})


@dataclass
class Metrics:
    """Scores of posteriors against labels, per horizon [s] (int keys), and what a command
    adds: the ``model`` (file, variant, sha256), the ``data`` scored, ``seconds``, the co-simulation ``run``
    summary, its ``consistency`` with the offline evaluation and the score of SUMO's own
    lane-change wish. ``to_dict`` gives the metrics JSON (horizons keyed "1", "2", "3")."""

    horizons: dict[int, HorizonMetrics]
    recordings: list[str]
    mean_macro_f1: float
    n_samples: int
    macro_f1_2_3s: float | None = None
    model: dict | None = None
    seconds: float | None = None
    run: dict | None = None
    consistency: dict | None = None
    sumo_own_wish: "Metrics | None" = None
    decision: "Metrics | None" = None  # the same scores of the decision rule (dncimm.intention)
    rule: dict | None = None  # of a decision's scores: the rule's parameters (DecisionConfig)
    data: dict | None = None  # what was scored: path, fingerprints, tracks files' sha256, their digest

    def to_dict(self) -> dict:
        out = {"horizons": {str(h): m.to_dict() for h, m in self.horizons.items()}, "recordings": self.recordings,
               "mean_macro_f1": self.mean_macro_f1}
        if self.macro_f1_2_3s is not None:
            out["macro_f1_2_3s"] = self.macro_f1_2_3s
        out["n_samples"] = self.n_samples
        for name in ("model", "data", "seconds", "run", "consistency", "rule"):
            if getattr(self, name) is not None:
                out[name] = getattr(self, name)
        if self.sumo_own_wish is not None:
            out["sumo_own_wish"] = self.sumo_own_wish.to_dict()
        if self.decision is not None:
            out["decision"] = self.decision.to_dict()
        return out

    @classmethod
    def from_dict(cls, d: dict) -> "Metrics":
        """The metrics of a metrics JSON (what :meth:`to_dict` wrote)."""
        wish, decision = d.get("sumo_own_wish"), d.get("decision")
        return cls({int(h): HorizonMetrics.from_dict(m) for h, m in d["horizons"].items()}, list(d["recordings"]),
                   d["mean_macro_f1"], d["n_samples"], d.get("macro_f1_2_3s"), d.get("model"), d.get("seconds"),
                   d.get("run"), d.get("consistency"), cls.from_dict(wish) if wish else None,
                   cls.from_dict(decision) if decision else None, d.get("rule"), d.get("data"))
