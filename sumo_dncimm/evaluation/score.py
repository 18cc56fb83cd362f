"""Score posteriors against a recording's lane-crossing labels.

The same scoring serves offline evaluation and co-simulation: both produce posteriors
per (row, horizon) and this module reads them at the sample times.

Metrics per horizon: per-class and macro F1, precision, recall, support, confusion
matrix, expected calibration error of the posterior at the samples, the robust
prediction time of each lane change (that horizon's IMM), false alarms per hour of
lane keeping, and the lane changes' recall by their lateral speed at the sample (context
or motion: :func:`.metrics.recall_by_lateral_speed`). Across horizons: the mean macro F1 and the 2-3 s average.
"""
from __future__ import annotations

from dataclasses import asdict

import numpy as np
import pandas as pd

from .. import settings
from ..common.config import DecisionConfig
from ..model.decision import decide_rows, decision_rule, rule_args
from ..sources.recording import RecordingData
from ..training.samples import lane_keeping_rows, recording_samples
from .metrics import (HorizonMetrics, LeadTime, Metrics, f1_scores, false_alarms_per_hour, recall_by_lateral_speed,
                      reversed_after_crossing, robust_prediction_time)
ECE_BINS = 10


def _crossing_windows(rec: RecordingData, offsets: np.ndarray, lane_column: str) -> tuple[np.ndarray, np.ndarray]:
    """Rows at c + offsets of every event's crossing row c and their validity: inside the
    event's track and in its ``lane_column`` lane, the run stopping at the first row that
    is not (so another crossing of the track ends it)."""
    ids, lane_id = rec.table["id"].to_numpy(), rec.table["laneId"].to_numpy()
    ev = rec.events
    cross_row, _ = rec.tracks.row_of(ev["id"].to_numpy(), ev["crossFrame"].to_numpy())
    k, _ = rec.tracks.track_of(ev["id"].to_numpy())
    rows = cross_row[:, None] + offsets[None, :]
    ok = (rows >= rec.tracks.first[k][:, None]) & (rows <= rec.tracks.last[k][:, None])
    rows_c = np.where(ok, rows, 0)
    ok &= (ids[rows_c] == ev["id"].to_numpy()[:, None]) & \
        (lane_id[rows_c] == ev[lane_column].to_numpy()[:, None])
    ok = np.cumprod(ok, axis=1).astype(bool)
    return rows_c, ok


def event_windows(rec: RecordingData, max_frames: int) -> tuple[np.ndarray, np.ndarray]:
    """Rows at c-1, c-2, ... c-max_frames of every event (nearest first) and their validity
    (same track and still in the lane being left)."""
    return _crossing_windows(rec, -np.arange(1, max_frames + 1), "fromLane")


def settle_windows(rec: RecordingData) -> tuple[np.ndarray, np.ndarray]:
    """Rows at c, c+1, ... of every event up to SETTLE_AFTER_S and their validity (same
    track and still in the new lane: another crossing of the track ends the window)."""
    return _crossing_windows(rec, np.arange(int(round(settings.SETTLE_AFTER_S * rec.frame_rate))), "toLane")


def expected_calibration_error(probs: np.ndarray, labels: np.ndarray, bins: int = ECE_BINS) -> float:
    """Confidence-binned |accuracy - confidence|, weighted by bin size."""
    if len(labels) == 0:
        return float("nan")
    conf = probs.max(axis=1)
    correct = probs.argmax(axis=1) == labels
    edges = np.linspace(0, 1, bins + 1)
    which = np.clip(np.digitize(conf, edges[1:-1]), 0, bins - 1)
    ece = 0.0
    for b in range(bins):
        m = which == b
        if m.any():
            ece += m.mean() * abs(correct[m].mean() - conf[m].mean())
    return float(ece)


def score(recs: list[RecordingData], log_mu: list[np.ndarray], samples: pd.DataFrame | None = None,
          horizons=settings.HORIZONS_S, decision: bool = True, rule: DecisionConfig | None = None) -> Metrics:
    """Metrics of posteriors ``log_mu[k] [N_k, H, 3]`` of recordings ``recs``.

    ``samples`` (default: the labelling rules on each recording) lists the scored
    (recording, row, horizon, label). The decision is the posterior's argmax; with
    ``decision`` the same metrics of the decision rule behind ``dncimm.intention``
    (:mod:`sumo_dncimm.model.decision`; ``rule``: its parameters, None the default) come in
    ``Metrics.decision``, with the rule's parameters in its ``rule``.
    """
    if samples is None:
        samples = pd.concat([recording_samples(r) for r in recs], ignore_index=True)
    argmax = [lm.argmax(axis=-1) for lm in log_mu]
    metrics = score_decisions(recs, log_mu, argmax, samples, horizons)
    if decision:
        rule = decision_rule() if rule is None else rule
        decided = [decide_rows(np.exp(lm), r.track_start(), **rule_args(rule)) for r, lm in zip(recs, log_mu)]
        metrics.decision = score_decisions(recs, log_mu, decided, samples, horizons)
        metrics.decision.rule = asdict(rule)
    return metrics


def score_decisions(recs: list[RecordingData], log_mu: list[np.ndarray], pred: list[np.ndarray],
                    samples: pd.DataFrame, horizons=settings.HORIZONS_S) -> Metrics:
    """Metrics of the decided classes ``pred[k] [N_k, H]`` (ECE from the posteriors
    ``log_mu[k]``) at the ``samples`` and over every frame."""
    index = {r.rid: k for k, r in enumerate(recs)}
    per_horizon: dict[int, HorizonMetrics] = {}
    max_frames = int(round(10.0 * settings.FRAME_RATE))  # look back at most 10 s
    have_v_d = all("v_d" in r.table for r in recs)  # a free run's log has none
    for hi, h in enumerate(horizons):
        s = samples[samples["horizon"] == settings.HORIZONS_S.index(h)]
        y_true, probs, y_pred, v_d = [], [], [], []
        for rid, g in s.groupby("recording"):
            rows = g["row"].to_numpy()
            probs.append(np.exp(log_mu[index[rid]][rows, hi]))
            y_pred.append(pred[index[rid]][rows, hi])
            y_true.append(g["label"].to_numpy())
            if have_v_d:
                v_d.append(recs[index[rid]].table["v_d"].to_numpy()[rows])
        y_true = np.concatenate(y_true) if y_true else np.empty(0, np.int64)
        probs = np.concatenate(probs) if probs else np.empty((0, 3))
        y_pred = np.concatenate(y_pred).astype(np.int64) if y_pred else np.empty(0, np.int64)
        v_d = (np.concatenate(v_d) if v_d else np.empty(0)) if have_v_d else None
        m = f1_scores(y_true.astype(np.int64), y_pred)
        m["ece"] = expected_calibration_error(probs, y_true)
        # + to the left: toward the target is +v_d for LCL (1), -v_d for LCR (2)
        m["recall_by_lateral_speed"] = [] if v_d is None else \
            recall_by_lateral_speed(y_true, y_pred, np.where(y_true == 2, -v_d, v_d))
        # robust prediction time and false alarms use every frame of this horizon's IMM
        rpt, reversed_, alarms, hours = [], [], 0, 0.0
        for k, rec in enumerate(recs):
            p = pred[k][:, hi]
            if len(rec.events):
                rows, ok = event_windows(rec, max_frames)
                labels = rec.events["cls"].map({"LCL": 1, "LCR": 2}).to_numpy()
                rpt.append(robust_prediction_time(p[rows], ok, labels, 1.0 / rec.frame_rate))
                rows, ok = settle_windows(rec)
                reversed_.append(reversed_after_crossing(p[rows], ok, labels))
            _, a, hr = false_alarms_per_hour(p, lane_keeping_rows(rec), rec.table["id"].to_numpy(),
                                             1.0 / rec.frame_rate)
            alarms += a
            hours += hr
        rpt = np.concatenate(rpt) if rpt else np.empty(0)
        reversed_ = np.concatenate(reversed_) if reversed_ else np.empty(0, bool)
        lead = LeadTime(float(rpt.mean()) if len(rpt) else float("nan"),
                        float(np.median(rpt)) if len(rpt) else float("nan"), int(len(rpt)))
        per_horizon[h] = HorizonMetrics(**m, robust_prediction_time_s=lead,
                                        false_alarms_per_hour=alarms / hours if hours > 0 else float("nan"),
                                        false_alarms=int(alarms), lane_keeping_hours=hours,
                                        reversed_after_crossing=float(reversed_.mean()) if len(reversed_)
                                        else float("nan"))
    f1s = {h: per_horizon[h].macro_f1 for h in horizons}
    return Metrics(per_horizon, [r.rid for r in recs], float(np.mean(list(f1s.values()))), int(len(samples)),
                   float((f1s[2] + f1s[3]) / 2) if 2 in f1s and 3 in f1s else None)
