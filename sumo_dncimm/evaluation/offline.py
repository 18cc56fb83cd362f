"""Offline runs: the bank over every track of a recording, exactly as co-simulation does.

A vehicle's IMM depends only on its own measurements and features, so instead of
walking the recording frame by frame the tracks are stepped side by side, aligned on
their own first frame (step k = k-th frame of every track). The bank, the features and
the IMM are the ones co-simulation uses; only the batching differs.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from .. import settings
from ..features import RecordingContext, RowFeatures, horizon_onehot
from ..model.calibration import DirectClassifier
from ..model.dncimm import DNCIMM
from ..predictor import OnlinePredictor
from ..sources.recording import RecordingData
from ..torch_threads import one_thread

ROW_CHUNK = 1 << 17  # [rows] of whole tracks stepped together: bounds the memory of a run


@dataclass
class RecordingRun:
    """Posteriors of every row of a recording: ``log_mu [N, H, 3]`` (float32), and the
    calibration signals ``delta [N, H, 3, 3]``, ``r_centred [N, H, 3]`` when kept."""

    rec: RecordingData
    log_mu: np.ndarray
    delta: np.ndarray | None = None
    r_centred: np.ndarray | None = None
    declared: np.ndarray | None = None  # [N, H] the online decision rule's class (run_frames)

    @property
    def pred(self) -> np.ndarray:
        return self.log_mu.argmax(axis=-1)


def run_recording(model: DNCIMM | DirectClassifier, rec: RecordingData,
                  horizons=settings.HORIZONS_S, keep_signals: bool = False,
                  context: RecordingContext | None = None, progress=None) -> RecordingRun:
    """Posterior of every row for every horizon (see module docstring)."""
    ctx = context or RecordingContext(*rec.snapshot())
    H = len(horizons)
    n = len(rec.table)
    run = RecordingRun(rec, np.zeros((n, H, 3), np.float32))
    if isinstance(model, DirectClassifier):
        _run_direct(model, ctx, run.log_mu, horizons)
        return run
    if keep_signals:
        run.delta = np.zeros((n, H, 3, 3), np.float32)
        run.r_centred = np.zeros((n, H, 3), np.float32)
    run_tracks(model, rec, ctx, run, horizons=horizons, progress=progress)
    return run


def run_tracks(model: DNCIMM, rec: RecordingData, ctx: RecordingContext, run: RecordingRun,
               track_ids=None, horizons=settings.HORIZONS_S, progress=None) -> None:
    """Step the bank over the tracks ``track_ids`` (default all) of ``rec`` and fill their
    rows of ``run`` (``delta`` / ``r_centred`` too when allocated). Tracks are stepped side
    by side from their own first frame, longest first so the live ones are a prefix."""
    tracks = rec.tracks
    all_ids, all_first, all_lengths = tracks.ids, tracks.first, tracks.length
    keep = np.ones(len(all_ids), bool) if track_ids is None else \
        np.isin(all_ids, np.asarray(list(track_ids), np.int64))
    with one_thread():
        # Chunks of whole blocks of the context, so each block's features are computed once.
        for a, e in ctx.block_chunks(ROW_CHUNK):
            chunk = np.flatnonzero(keep & (all_first >= a) & (all_first < e))
            if len(chunk) == 0:
                continue
            chunk = chunk[np.argsort(-all_lengths[chunk], kind="stable")]
            ids, first, lengths = all_ids[chunk], all_first[chunk], all_lengths[chunk]
            rows_all = np.concatenate([np.arange(f, f + k) for f, k in zip(first, lengths)])
            feats = ctx.features(rows_all)
            offset = np.r_[0, np.cumsum(lengths)[:-1]]  # chunk-local first row
            predictor = OnlinePredictor(model, horizons)
            for t in range(int(lengths.max())):
                alive = np.flatnonzero(lengths > t)  # a prefix: sorted by length
                local = offset[alive] + t
                out = predictor.advance(ids[alive], RowFeatures(feats.base[local], feats.z[local],
                                                                feats.targets[local], feats.lanes_valid[local]))
                rows = rows_all[local]
                run.log_mu[rows] = out.log_mu
                if run.delta is not None:
                    run.delta[rows] = out.delta
                    run.r_centred[rows] = out.r_centred
            if progress:
                progress(len(chunk))


def run_frames(model: DNCIMM, rec: RecordingData, horizons=settings.HORIZONS_S, decision=None) -> RecordingRun:
    """The recording frame by frame through the online predictor, as co-simulation steps it
    (one snapshot per frame, neighbours by geometry, features from the running history),
    without SUMO; ``delta``, ``r_centred`` and the decision rule's ``declared`` are kept. Slower than :func:`run_recording`
    (a Python step per frame), and equal to it up to float rounding. ``decision``: the rule
    (:func:`~sumo_dncimm.model.decision.decision_rule`; None: the default)."""
    snap, _, _ = rec.snapshot()
    n = len(snap)
    run = RecordingRun(rec, np.zeros((n, len(horizons), 3), np.float32),
                       np.zeros((n, len(horizons), 3, 3), np.float32), np.zeros((n, len(horizons), 3), np.float32))
    run.declared = np.zeros((n, len(horizons)), np.int8)
    predictor = OnlinePredictor(model, horizons, decision=decision)
    frames = rec.table["frame"].to_numpy()
    order = np.argsort(frames, kind="stable")
    bounds = np.flatnonzero(np.r_[True, np.diff(frames[order]) != 0, True])
    with one_thread():
        for a, b in zip(bounds[:-1], bounds[1:]):
            rows = order[a:b]
            out = predictor.step(snap.take(rows)).output
            run.log_mu[rows], run.delta[rows], run.r_centred[rows] = out.log_mu, out.delta, out.r_centred
            run.declared[rows] = out.intention
    return run


def _run_direct(model: DirectClassifier, ctx: RecordingContext, log_mu: np.ndarray, horizons) -> None:
    with torch.inference_mode():
        for a, e in ctx.block_chunks(ROW_CHUNK):
            rows = np.arange(a, e)
            base = torch.from_numpy(ctx.features(rows).base)
            for hi, h in enumerate(horizons):
                onehot = torch.from_numpy(horizon_onehot(np.full(len(rows), settings.HORIZONS_S.index(h))))
                log_mu[rows, hi] = model(model.normalise(torch.cat([base, onehot], dim=1))).numpy()
