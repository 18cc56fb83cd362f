"""Kinematics the two sources do not report alike, derived from positions.

SUMO reports no lateral speed for vehicles moved by moveToXY and highD's are noisy, so
for both sources the lateral speed v_d is the least-squares slope of d over the last
``KIN_FRAMES`` frames and a_s, a_d the slopes of v_s and v_d over the same window:

    v_d(t) = slope of d over t-4 .. t,   a_s(t) = slope of v_s over t-4 .. t,
    a_d(t) = slope of v_d over t-4 .. t  (each v_d over its own 5 frames)

so the derivation at t reaches back ``KIN_REACH`` = 9 frames. :func:`derive_kinematics`
is the one function both sources call: offline over every row of a recording
(:func:`derive_kinematics_rows` hands it each row's window), online per step
(:class:`~.history.FeatureHistory` keeps each vehicle's last ``KIN_REACH`` frames and
moves them on with :func:`push_frame`). To derive them differently, change this module:
both sources follow.
"""
from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from .. import settings
from .windows import lag_windows, slope_weights

KIN_FRAMES = 5  # [frames] window of the derived speeds/accelerations (0.16 s)
KIN_REACH = 2 * KIN_FRAMES - 1  # [frames] how far back the derivation at t looks (a_d: a slope of slopes)
ROWS_CHUNK = 1 << 16  # [rows] offline, the windows of this many rows at a time (bounded memory)


@dataclass
class Kinematics:
    """Derived per-vehicle kinematics [N] each: lateral speed, accelerations."""

    v_d: np.ndarray
    a_s: np.ndarray
    a_d: np.ndarray


def derive_kinematics(d: np.ndarray, v_s: np.ndarray, n_valid: np.ndarray) -> Kinematics:
    """v_d, a_s, a_d at the newest frame of windows of each vehicle's last frames.

    d, v_s [N, KIN_REACH]: oldest first, newest last; the last ``n_valid`` [N] frames are
    the vehicle's own (the others may hold anything finite: they get zero weight). All
    three are linear in the window, so each is one weighted sum with the weights of
    :func:`kinematics_weights` for the vehicle's number of frames.
    """
    n_valid = np.minimum(np.asarray(n_valid, np.int64), KIN_REACH)
    x = np.stack([d, v_s, d], axis=1).astype(np.float64, copy=False)  # [N, 3, W], a fresh layout
    out = np.einsum("ncw,ncw->nc", kinematics_weights()[n_valid], x)
    return Kinematics(out[:, 0].copy(), out[:, 1].copy(), out[:, 2].copy())


@lru_cache(maxsize=None)
def kinematics_weights(dt: float = settings.DT) -> np.ndarray:
    """[KIN_REACH + 1, 3, KIN_REACH] weights over a window (oldest first) with n valid frames
    of v_d (over d), a_s (over v_s) and a_d (over d): a_d is the slope of the v_d's of the
    last KIN_FRAMES frames, each the slope of d over its own KIN_FRAMES frames."""
    K, W = KIN_FRAMES, KIN_REACH
    slope = slope_weights(K, dt)  # [K+1, K]: the slope of a K-window with n valid frames
    table = np.zeros((W + 1, 3, W))
    for n in range(W + 1):
        last = slope[min(n, K)]
        table[n, 0, W - K:] = last
        table[n, 1, W - K:] = last
        v_d_of = np.zeros((K, W))  # row j: the v_d of frame W-K+j over d
        for j in range(K):
            v_d_of[j, j:j + K] = slope[int(np.clip(n - (K - 1 - j), 0, K))]
        table[n, 2] = last @ v_d_of
    table.setflags(write=False)
    return table


def push_frame(window: np.ndarray, d: np.ndarray, v_s: np.ndarray) -> np.ndarray:
    """Online: windows [N, KIN_REACH, 2] of (d, v_s) one frame on (the oldest dropped,
    now's appended), for :func:`derive_kinematics`."""
    out = np.empty_like(window)
    out[:, :-1] = window[:, 1:]
    out[:, -1, 0] = d
    out[:, -1, 1] = v_s
    return out


def derive_kinematics_rows(d: np.ndarray, v_s: np.ndarray, track_start: np.ndarray) -> Kinematics:
    """Offline: the kinematics of every row of a recording (sorted by track, then frame;
    ``track_start`` [N] the first row of each row's track), through :func:`derive_kinematics`."""
    n = len(track_start)
    out = Kinematics(np.empty(n), np.empty(n), np.empty(n))
    for a in range(0, n, ROWS_CHUNK):
        rows = np.arange(a, min(a + ROWS_CHUNK, n))
        idx, valid = lag_windows(track_start, rows, KIN_REACH)
        k = derive_kinematics(d[idx], v_s[idx], valid.sum(axis=1))
        out.v_d[rows], out.a_s[rows], out.a_d[rows] = k.v_d, k.a_s, k.a_d
    return out
