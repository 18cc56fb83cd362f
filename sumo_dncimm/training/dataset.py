"""Training windows: the rows the unrolled IMM needs for every sample.

A sample at row r of a track gets the window of frames r-T+1 .. r (T =
TRAIN_WINDOW_S x 25 + 1): the IMM starts at the window's first frame as a vehicle
entering the simulation would, runs calibrated over the next T-1 frames and the loss
reads its posterior at r. Each frame's features are computed with its own 1 s history
(as online), so one recording's rows are computed once and windows index into them.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd
from numba import njit

from .. import settings
from ..features import RecordingContext, horizon_onehot
from ..sources.recording import RecordingData


# The road-table columns that samples (training.samples) and windows read: a recording
# loaded with these alone holds half of its table (4.7M rows: ~210 MB instead of ~400 MB).
WINDOW_COLUMNS = ("id", "frame", "direction", "laneId", "s", "d", "v_s", "length", "width", "truck")


def window_frames(window_s: float = settings.TRAIN_WINDOW_S, fps: int = settings.FRAME_RATE) -> int:
    return int(round(window_s * fps)) + 1


@dataclass
class WindowSet:
    """Unique rows (``base [U,183]`` float32, ``z [U,4]``, ``targets [U,3]``, ``lanes_valid [U,3]``)
    and samples (``windows [S,T]`` indices into the rows, oldest first; ``horizon [S]``;
    ``label [S]``; ``samples`` the sample table)."""

    base: np.ndarray
    z: np.ndarray
    targets: np.ndarray
    lanes_valid: np.ndarray
    windows: np.ndarray
    horizon: np.ndarray
    label: np.ndarray
    samples: pd.DataFrame
    weights: np.ndarray | None = None  # [S] loss weight of each sample (None: all 1)

    def __len__(self) -> int:
        return len(self.label)

    def inputs(self, idx: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(z [B,T,4], g [B,T,186] raw, targets [B,T,3], lanes_valid [B,3] at the sample)."""
        w = self.windows[idx]
        onehot = horizon_onehot(self.horizon[idx])  # [B,3]
        base = self.base[w]  # [B,T,183]
        g = np.concatenate([base, np.broadcast_to(onehot[:, None, :], base.shape[:2] + (3,))], axis=2)
        return self.z[w], g, self.targets[w], self.lanes_valid[w[:, -1]]

    def normalised_inputs(self, idx: np.ndarray, mean: np.ndarray, std: np.ndarray, clip: float):
        """(z [B,T,4], g~ [B (T-1), 186], targets [B,T,3], lanes_valid [B,3]): as :meth:`inputs`,
        with the features of the calibrated steps 1..T-1 already normalised and clipped,
        ``clip((g - mean) / std, -clip, clip)`` in float32 (bit for bit what
        :meth:`~sumo_dncimm.model.calibration.Normalised.normalise` gives), in one compiled
        pass over the gathered rows instead of a concatenation and three torch passes."""
        w = self.windows[idx]
        rows = self.base[w[:, 1:]]  # [B,T-1,183]
        g = _normalise_window_rows(rows, horizon_onehot(self.horizon[idx]), np.asarray(mean, np.float32),
                                   np.asarray(std, np.float32), np.float32(clip))
        return self.z[w], g, self.targets[w], self.lanes_valid[w[:, -1]]

    def sample_features(self) -> np.ndarray:
        """g [S, 186] at the sample rows (for the direct classifier)."""
        return np.concatenate([self.base[self.windows[:, -1]], horizon_onehot(self.horizon)], axis=1)


@njit(cache=True, error_model="numpy")
def _normalise_window_rows(rows, onehot, mean, std, clip):
    """``clip((g - mean) / std)`` [B (T-1), 186] of g = rows [B,T-1,183] beside the sample's
    horizon one-hot [B,3], float32 throughout (sub, then div, as torch); NaN stays NaN."""
    B, T1, F = rows.shape
    H = onehot.shape[1]
    out = np.empty((B * T1, F + H), np.float32)
    for b in range(B):
        for t in range(T1):
            o = b * T1 + t
            for k in range(F + H):
                x = rows[b, t, k] if k < F else onehot[b, k - F]
                v = (x - mean[k]) / std[k]
                if v > clip:
                    v = clip
                elif v < -clip:
                    v = -clip
                out[o, k] = v
    return out


def build_windows(recs: list[RecordingData], samples: pd.DataFrame, T: int | None = None,
                  progress=None) -> WindowSet:
    """Windows of length T for the samples of ``recs`` (samples whose window would start
    before their track are dropped; with the default T = 1 s + 1 frame there are none)."""
    T = T or window_frames()
    parts = {k: [] for k in ("base", "z", "targets", "lanes_valid")}
    windows, kept = [], []
    offset = 0
    for rec in recs:
        s = samples[samples["recording"] == rec.rid]
        if len(s) == 0:
            continue
        snap, start, s_ref = rec.snapshot()
        rows = s["row"].to_numpy()
        ok = rows - (T - 1) >= start[rows]
        s, rows = s[ok], rows[ok]
        win = rows[:, None] - np.arange(T - 1, -1, -1)[None, :]
        needed, inverse = np.unique(win.ravel(), return_inverse=True)
        feats = RecordingContext(snap, start, s_ref).features(needed)
        parts["base"].append(feats.base)
        parts["z"].append(feats.z.astype(np.float32))
        parts["targets"].append(feats.targets.astype(np.float32))
        parts["lanes_valid"].append(feats.lanes_valid)
        windows.append(inverse.reshape(win.shape) + offset)
        kept.append(s)
        offset += len(needed)
        if progress:
            progress(rec.rid)
    if not kept:
        raise ValueError("no samples")
    table = pd.concat(kept, ignore_index=True)
    return WindowSet(*(np.concatenate(parts[k]) for k in ("base", "z", "targets", "lanes_valid")),
                     windows=np.concatenate(windows), horizon=table["horizon"].to_numpy(),
                     label=table["label"].to_numpy(), samples=table)


def concat_windows(sets: list[WindowSet]) -> WindowSet:
    """One window set of several (e.g. one per recording): rows stacked, each set's window
    indices shifted by the rows before it."""
    offsets = np.cumsum([0] + [len(ws.base) for ws in sets[:-1]])
    return WindowSet(*(np.concatenate([getattr(ws, k) for ws in sets]) for k in ("base", "z", "targets", "lanes_valid")),
                     windows=np.concatenate([ws.windows + o for ws, o in zip(sets, offsets)]),
                     horizon=np.concatenate([ws.horizon for ws in sets]),
                     label=np.concatenate([ws.label for ws in sets]),
                     samples=pd.concat([ws.samples for ws in sets], ignore_index=True))
