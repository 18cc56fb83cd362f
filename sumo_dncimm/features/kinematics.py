"""Kinematics the two sources do not report alike, derived from positions.

SUMO reports no lateral speed for vehicles moved by moveToXY and highD's are noisy, so
for both sources the lateral speed v_d is the least-squares slope of d over the last
``KIN_FRAMES`` frames and a_s, a_d the slopes of v_s and v_d over the same window.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .windows import lag_windows, window_slope

KIN_FRAMES = 5  # [frames] window of the derived speeds/accelerations (0.16 s)


@dataclass
class Kinematics:
    """Derived per-vehicle kinematics [N] each: lateral speed, accelerations."""

    v_d: np.ndarray
    a_s: np.ndarray
    a_d: np.ndarray


def derive_kinematics_rows(d: np.ndarray, v_s: np.ndarray, track_start: np.ndarray) -> Kinematics:
    """Derived kinematics for all rows of a recording (sorted by track, then frame)."""
    rows = np.arange(len(track_start))
    idx, valid = lag_windows(track_start, rows, KIN_FRAMES)
    n = valid.sum(axis=1)
    v_d, a_s = window_slope(np.stack([d[idx], v_s[idx]], axis=2), n).T  # as online: one call
    a_d = window_slope(v_d[idx], n)
    return Kinematics(v_d, a_s, a_d)
