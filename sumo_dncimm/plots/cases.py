"""Which vehicles a figure shows: written rules, applied in code, never picked by hand.

* **Lane change (LCL / LCR)**: the candidates are the *scored* lane changes of that class
  (those with an LC sample at the horizon, i.e. at least h s + 1 s in the lane being
  left). Among those the horizon's IMM predicts correctly on the frame before the
  crossing, the one with the **median lead time** (lead time = robust prediction time:
  the unbroken run of correct predictions back from the crossing, as scored). Ties and
  the even-count median are broken by (lead time, recording, vehicle, crossing frame),
  taking the lower middle. When no candidate is correct, the median over all candidates
  is shown and the caption says so.
* **Lane keeping (LK)**: among vehicles that never cross a marking and are tracked for
  at least ``LK_MIN_S``, the one with the **median mean P(LK)** over its track (same
  tie-breaking). Shorter tracks count only when there is no longer one.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .. import settings
from ..evaluation.metrics import robust_prediction_time
from ..evaluation.score import event_windows
from ..training.samples import lc_samples
from .sources import Posteriors, Source

LK_MIN_S = 8.0  # [s] an LK example should show the filter settled, not just its start
LOOKBACK_S = 10.0  # [s] longest lead time counted (as the scoring does)

RULE_LC = ("among the scored {cls} lane changes that the {h} s IMM predicts correctly on the frame "
           "before the crossing, the one with the median lead time (robust prediction time)")
RULE_LC_NONE_CORRECT = ("no scored {cls} lane change is predicted correctly on the frame before the "
                        "crossing: the one with the median lead time of all of them")
RULE_LK = (f"among vehicles that never cross a marking and are tracked for at least {LK_MIN_S:g} s, "
           "the one with the median mean P(LK) over its track ({h} s IMM)")


@dataclass
class Case:
    """A chosen vehicle: class, where (item of the source, track, crossing) and why."""

    cls: str
    item: int
    rid: str
    vehicle: int
    vehicle_label: str
    rule: str
    candidates: int
    cross_frame: int | None = None
    lead_time_s: float | None = None
    mean_p_lk: float | None = None

    def describe(self) -> str:
        where = f"recording {self.rid}, vehicle {self.vehicle_label}"
        if self.cls == "LK":
            return f"{where} (mean P(LK) {self.mean_p_lk:.3f}, median of {self.candidates})"
        return f"{where}, crossing at frame {self.cross_frame} (lead time {self.lead_time_s:.2f} s, " \
               f"median of {self.candidates})"

    def to_dict(self) -> dict:
        return {"class": self.cls, "recording": self.rid, "vehicle": self.vehicle_label,
                "cross_frame": self.cross_frame, "lead_time_s": self.lead_time_s,
                "mean_p_lk": self.mean_p_lk, "rule": self.rule, "candidates": self.candidates}


def _median_index(n: int) -> int:
    return (n - 1) // 2


def lead_times(item: Posteriors, hi: int) -> np.ndarray:
    """[E] robust prediction time of every event of the recording, horizon index ``hi``
    (the scoring's definition; rows not computed count as wrong)."""
    rec = item.rec
    if len(rec.events) == 0:
        return np.empty(0)
    lm = item.log_mu[:, hi]
    pred = np.where(np.isnan(lm).any(axis=1), -1, np.nan_to_num(lm, nan=-np.inf).argmax(axis=1))
    rows, ok = event_windows(rec, int(round(LOOKBACK_S * rec.frame_rate)))
    labels = rec.events["cls"].map({"LCL": 1, "LCR": 2}).to_numpy()
    return robust_prediction_time(pred[rows], ok, labels, 1.0 / rec.frame_rate)


def scored_events(item: Posteriors, horizons) -> np.ndarray:
    """[E] bool: the event has an LC sample at every one of ``horizons``."""
    rec = item.rec
    if len(rec.events) == 0:
        return np.zeros(0, bool)
    s = lc_samples(rec)
    ok = np.ones(len(rec.events), bool)
    key = rec.events["id"].astype(np.int64) * (1 << 32) + rec.events["crossFrame"].astype(np.int64)
    for h in horizons:
        hs = s[s["horizon"] == settings.HORIZONS_S.index(h)]
        have = set((hs["id"].astype(np.int64) * (1 << 32) + hs["crossFrame"].astype(np.int64)).tolist())
        ok &= key.isin(have).to_numpy()
    return ok


def choose_lane_change(source: Source, cls: str, h: int, scored_at=None) -> Case | None:
    """The LCL/LCR case by the module's rule (``scored_at``: horizons at which the event
    must be scored, default just ``h``). None when there is no candidate."""
    hi = settings.HORIZONS_S.index(h)
    scored_at = tuple(scored_at or (h,))
    cands = []  # (lead, rid, vehicle, crossFrame, item)
    for k, item in enumerate(source.items):
        ev = item.rec.events
        if len(ev) == 0:
            continue
        lead = lead_times(item, hi)
        ok = scored_events(item, scored_at) & (ev["cls"] == cls).to_numpy()
        for e in np.flatnonzero(ok):
            cands.append((float(lead[e]), item.rec.rid, int(ev["id"].iloc[e]), int(ev["crossFrame"].iloc[e]), k))
    if not cands:
        return None
    correct = [c for c in cands if c[0] > 0]
    pool, rule = (correct, RULE_LC) if correct else (cands, RULE_LC_NONE_CORRECT)
    pool.sort(key=lambda c: (c[0], c[1], c[2], c[3]))
    lead, rid, vehicle, cross, k = pool[_median_index(len(pool))]
    return Case(cls, k, rid, vehicle, source.items[k].vehicle_label(vehicle), rule.format(cls=cls, h=h),
                len(pool), cross_frame=cross, lead_time_s=lead)


def lane_keeping_tracks(item: Posteriors) -> tuple[np.ndarray, np.ndarray]:
    """(track ids that never cross, their lengths in frames)."""
    tracks = item.rec.tracks
    keep = ~np.isin(tracks.ids, item.rec.events["id"].to_numpy())
    return tracks.ids[keep], tracks.length[keep]


def choose_lane_keeping(source: Source, h: int) -> Case | None:
    """The LK case by the module's rule; needs the posteriors of the lane keepers."""
    hi = settings.HORIZONS_S.index(h)
    cands = []
    short = []
    for k, item in enumerate(source.items):
        tracks, lengths = lane_keeping_tracks(item)
        p_lk = np.exp(item.log_mu[:, hi, 0].astype(np.float64))
        min_frames = LK_MIN_S * item.rec.frame_rate
        for t, n in zip(tracks.tolist(), lengths.tolist()):
            p = p_lk[item.track_rows(t)]
            if np.isnan(p).any():
                continue  # not computed
            (cands if n >= min_frames else short).append((float(p.mean()), item.rec.rid, int(t), k))
    pool = cands or short
    if not pool:
        return None
    pool.sort(key=lambda c: (c[0], c[1], c[2]))
    mean, rid, vehicle, k = pool[_median_index(len(pool))]
    rule = RULE_LK.format(h=h) + ("" if cands else f" (none is tracked {LK_MIN_S:g} s: all lane keepers)")
    return Case("LK", k, rid, vehicle, source.items[k].vehicle_label(vehicle), rule, len(pool),
                mean_p_lk=mean)
