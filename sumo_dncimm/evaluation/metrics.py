"""Classification metrics of intention predictions.

* per-class F1 and macro F1 (the paper's Eq. 14-15), support and confusion matrix;
* robust prediction time of a lane change: the unbroken run of correct predictions
  counted back from the crossing (the frame before it), in seconds;
* false alarms per hour of lane keeping: onsets of an LCL/LCR prediction on frames
  labelled lane keeping, per hour of such frames.
"""
from __future__ import annotations

import numpy as np

from .. import settings

N_CLASSES = len(settings.MODES)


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
