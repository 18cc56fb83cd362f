"""Labelled samples and recording splits, by the project's labelling rules.

* LC samples: 1, 2 and 3 s (25, 50, 75 frames) before each crossing, each with a full
  1 s history inside the track, all of it (and everything up to the crossing) in the
  lane the vehicle leaves.
* LK samples for scoring (the published protocol): from tracks that keep their lane, or
  from changing tracks at least 5 s before their first crossing; never within 5 s before
  any crossing; each with 1 s of history. Per recording and horizon there are
  ``lk_ratio`` x (LCL + LCR) of them (default 0.5: the three classes are about equal),
  spread over distinct tracks (:func:`recording_samples`).
* LK samples for training (:func:`training_samples`): lane keeping is a class of its own
  that a live simulation meets on almost every frame, so they are drawn across *all*
  lane-keeping frames (:func:`lane_keeping_rows`: not within 5 s before a crossing nor
  1 s after one, so that settling into the new lane counts as keeping it; wander and
  abandoned manoeuvres included), stratified so that every
  part of every track is covered in proportion to its length, ``TRAIN_LK_RATIO`` per LC
  sample.
* Splits are by recording, never by sample.
"""
from __future__ import annotations

import zlib

import numpy as np
import pandas as pd

from .. import settings
from ..sources.recording import RecordingData

LABELS = {m: i for i, m in enumerate(settings.MODES)}  # LK 0, LCL 1, LCR 2
SAMPLE_COLUMNS = ("recording", "id", "frame", "row", "horizon", "label", "crossFrame")


def _frames_per_s(rec: RecordingData) -> int:
    return int(rec.frame_rate)


def lc_samples(rec: RecordingData, horizons=settings.HORIZONS_S) -> pd.DataFrame:
    """LC samples of one recording: one per (event, horizon) that satisfies the rules."""
    t = rec.table
    fps = _frames_per_s(rec)
    hist = int(round(settings.HISTORY_S * fps))
    out = []
    ev = rec.events
    if len(ev) == 0:
        return pd.DataFrame(columns=list(SAMPLE_COLUMNS))
    cross_row, _ = rec.tracks.row_of(ev["id"].to_numpy(), ev["crossFrame"].to_numpy())
    k, _ = rec.tracks.track_of(ev["id"].to_numpy())
    ev_first_frame = rec.tracks.first_frame[k]
    # Length of the run of the from-lane just before each crossing (the row itself counted).
    same_lane_run = np.arange(len(t)) - rec.tracks.run_start(t["laneId"].to_numpy())
    label = ev["cls"].map(LABELS).to_numpy()
    for hi, h in enumerate(horizons):
        lead = int(round(h * fps))
        row = cross_row - lead
        frame = ev["crossFrame"].to_numpy() - lead
        ok = frame - hist >= ev_first_frame  # full 1 s of history inside the track
        # From the start of the history to the crossing, the vehicle is in the lane it leaves.
        ok &= same_lane_run[cross_row - 1] >= lead + hist - 1
        out.append(pd.DataFrame({"recording": rec.rid, "id": ev["id"].to_numpy()[ok],
                                 "frame": frame[ok], "row": row[ok], "horizon": hi,
                                 "label": label[ok], "crossFrame": ev["crossFrame"].to_numpy()[ok]}))
    return pd.concat(out, ignore_index=True)[list(SAMPLE_COLUMNS)]


def lane_keeping_rows(rec: RecordingData, settle_after_s: float | None = None) -> np.ndarray:
    """[N] rows that count as lane keeping (for false alarms and training): not within
    LK_MARGIN_S before a crossing of the track, nor within ``settle_after_s`` (default
    SETTLE_AFTER_S, the scoring's) after one."""
    n = len(rec.table)
    lk = np.ones(n, bool)
    if len(rec.events) == 0:
        return lk
    before = int(round(settings.LK_MARGIN_S * rec.frame_rate))
    after = int(round((settings.SETTLE_AFTER_S if settle_after_s is None else settle_after_s) * rec.frame_rate))
    tracks = rec.tracks
    k, _ = tracks.track_of(rec.events["id"].to_numpy())
    fr, ff, lr = tracks.first[k], tracks.first_frame[k], tracks.last[k]
    cross = rec.events["crossFrame"].to_numpy()
    # Mark per event the rows of its track in [c - before, c + after) with a difference array.
    lo = np.clip(fr + (cross - before - ff), fr, lr + 1)
    hi = np.clip(fr + (cross + after - ff), fr, lr + 1)
    diff = np.zeros(n + 1, np.int64)
    np.add.at(diff, lo, 1)
    np.add.at(diff, hi, -1)
    return np.cumsum(diff[:-1]) == 0


def stratified_rows(candidates: np.ndarray, n: int, rng: np.random.Generator) -> np.ndarray:
    """``n`` of the sorted row indices ``candidates``, one drawn at random from each of
    ``n`` equal consecutive strata (all of them when there are fewer): rows sorted by
    track then frame, so every track and every part of it is covered in proportion."""
    if n >= len(candidates):
        return candidates.copy()
    edges = np.linspace(0, len(candidates), n + 1)
    lo = np.ceil(edges[:-1]).astype(np.int64)
    hi = np.maximum(np.ceil(edges[1:]).astype(np.int64), lo + 1)
    return candidates[lo + (rng.random(n) * (hi - lo)).astype(np.int64)]


def training_samples(rec: RecordingData, lk_ratio: float = settings.TRAIN_LK_RATIO,
                     seed: int = settings.SEED) -> pd.DataFrame:
    """LC samples and ``lk_ratio`` x (LCL + LCR) LK samples per horizon drawn across all
    lane-keeping frames with 1 s of history (see the module docstring)."""
    lc = lc_samples(rec)
    hist = int(round(settings.HISTORY_S * _frames_per_s(rec)))
    frames = rec.table["frame"].to_numpy()
    cand = np.flatnonzero(lane_keeping_rows(rec, settings.TRAIN_SETTLE_AFTER_S) &
                          (frames - hist >= frames[rec.track_start()]))
    ids = rec.table["id"].to_numpy()
    out = [lc]
    for hi in range(len(settings.HORIZONS_S)):
        n = int(round(lk_ratio * (lc["horizon"] == hi).sum()))
        if n == 0 or len(cand) == 0:
            continue
        rng = np.random.default_rng([seed, zlib.crc32(str(rec.rid).encode()), hi, 1])
        picked = stratified_rows(cand, n, rng)
        out.append(pd.DataFrame({"recording": rec.rid, "id": ids[picked], "frame": frames[picked],
                                 "row": picked, "horizon": hi, "label": LABELS["LK"], "crossFrame": -1}))
    out = [f for f in out if len(f)]
    if not out:
        return pd.DataFrame(columns=list(SAMPLE_COLUMNS))
    return pd.concat(out, ignore_index=True)[list(SAMPLE_COLUMNS)].sort_values(
        ["horizon", "row"], kind="stable").reset_index(drop=True)


def lk_candidates(rec: RecordingData) -> np.ndarray:
    """Rows eligible as LK samples (boolean [N])."""
    t = rec.table
    fps = _frames_per_s(rec)
    hist = int(round(settings.HISTORY_S * fps))
    margin = int(round(settings.LK_MARGIN_S * fps))
    ids = t["id"].to_numpy()
    frames = t["frame"].to_numpy()
    start = rec.track_start()
    ok = frames - hist >= frames[start]
    first_cross = rec.events.groupby("id")["crossFrame"].min()
    limit = first_cross.reindex(ids).to_numpy()  # NaN for lane keepers
    changing = ~np.isnan(limit)
    ok &= ~changing | (frames <= np.where(changing, limit, 0) - margin)
    return ok


def lk_samples(rec: RecordingData, counts: dict[int, int], seed: int,
               horizons=settings.HORIZONS_S) -> pd.DataFrame:
    """``counts[h_index]`` LK samples per horizon, spread over distinct tracks first."""
    t = rec.table
    cand = np.flatnonzero(lk_candidates(rec))
    ids = t["id"].to_numpy()
    out = []
    for hi, _ in enumerate(horizons):
        n = counts.get(hi, 0)
        if n == 0 or len(cand) == 0:
            continue
        rng = np.random.default_rng([seed, zlib.crc32(str(rec.rid).encode()), hi])
        perm = rng.permutation(cand)
        # One row per track first (a random one), then more rows if needed.
        _, first_of_track = np.unique(ids[perm], return_index=True)
        first_of_track = first_of_track[rng.permutation(len(first_of_track))]
        rest = np.setdiff1d(np.arange(len(perm)), first_of_track, assume_unique=True)
        picked = perm[np.r_[first_of_track, rest][:n]]
        out.append(pd.DataFrame({"recording": rec.rid, "id": ids[picked],
                                 "frame": t["frame"].to_numpy()[picked], "row": picked,
                                 "horizon": hi, "label": LABELS["LK"], "crossFrame": -1}))
    if not out:
        return pd.DataFrame(columns=list(SAMPLE_COLUMNS))
    return pd.concat(out, ignore_index=True)[list(SAMPLE_COLUMNS)]


def recording_samples(rec: RecordingData, lk_ratio: float = settings.LK_RATIO,
                      seed: int = settings.SEED) -> pd.DataFrame:
    """LC and LK samples of one recording, by horizon."""
    lc = lc_samples(rec)
    counts = {hi: int(round(lk_ratio * (lc["horizon"] == hi).sum()))
              for hi in range(len(settings.HORIZONS_S))}
    lk = lk_samples(rec, counts, seed)
    frames = [f for f in (lc, lk) if len(f)]
    if not frames:
        return pd.DataFrame(columns=list(SAMPLE_COLUMNS))
    return pd.concat(frames, ignore_index=True).sort_values(["horizon", "row"], kind="stable") \
        .reset_index(drop=True)


def samples_of(recs, lk_ratio: float, seed: int) -> pd.DataFrame:
    """The training samples of several recordings, one table."""
    frames = [training_samples(r, lk_ratio, seed) for r in recs]
    frames = [f for f in frames if len(f)]
    return pd.concat(frames, ignore_index=True) if frames else pd.DataFrame()
