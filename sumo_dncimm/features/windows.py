"""Window functions: the one code path of every statistic over a vehicle's recent frames.

Windows are oldest first with the current frame last and reach back only to frames at
or before t, never before the vehicle's first frame. A statistic of a window comes from
its sufficient sums (count, sum, sum of squares, time-weighted sum) through
:func:`stats_from_sums`; a slope of a short explicit window through :func:`window_slope`.
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit

from .. import settings

_SLOPE_WEIGHTS: dict[int, np.ndarray] = {}


def slope_weights(T: int, dt: float) -> np.ndarray:
    """[T+1, T] least-squares slope weights for windows whose last n frames are valid."""
    key = (T, dt)
    w = _SLOPE_WEIGHTS.get(key)
    if w is None:
        w = np.zeros((T + 1, T))
        for n in range(2, T + 1):
            t = np.arange(n) * dt
            tc = t - t.mean()
            w[n, T - n:] = tc / (tc * tc).sum()
        _SLOPE_WEIGHTS[key] = w
    return w


def window_slope(values: np.ndarray, n_valid: np.ndarray, dt: float = settings.DT) -> np.ndarray:
    """Least-squares slope over time of each row's window.

    values [N, T] or [N, T, C] (oldest first, last = now) of which the last ``n_valid``
    [N] frames are valid (the others may hold anything finite); the slope is
    sum_k w_k x_k with weights that depend on n only (0 for n < 2).
    """
    w = slope_weights(values.shape[1], dt)[n_valid]
    if values.ndim == 3:  # [N, T, C]: several channels at once
        return np.einsum("nt,ntc->nc", w, values)
    return np.einsum("nt,nt->n", w, values)


def stats_from_sums(n: np.ndarray, s1: np.ndarray, s2: np.ndarray, stx: np.ndarray,
                    dt: float = settings.DT) -> np.ndarray:
    """Mean, standard deviation and least-squares slope of windows from their sums.

    n [N] frames in each window (positions t = 0..n-1, oldest first), s1 = sum x,
    s2 = sum x^2, stx = sum t x, each [N, C]. Returns [N, 3C]: all means, all standard
    deviations, all slopes (per second). A window of one frame has slope 0. Each row
    goes through :func:`window_row_stats`, as the online step's does.
    """
    f = lambda a: np.ascontiguousarray(a, np.float64)  # noqa: E731
    out = np.empty((len(n), 3 * np.shape(s1)[1]))
    _stats_rows(np.ascontiguousarray(n, np.int64), f(s1), f(s2), f(stx), float(dt), out)
    return out


@njit(inline="always", error_model="numpy")
def window_row_stats(n, s1, s2, stx, dt, out, i):
    """One row of :func:`stats_from_sums` (``s1, s2, stx`` [C] of a window of n frames)
    into ``out[i]`` [3C]: mean = s1 / n, std = sqrt(max(s2 / n - mean^2, 0)),
    slope = (stx - mean sum t) / (sum (t - mean t)^2 dt) with sum t = n (n - 1) / 2 and
    sum (t - mean t)^2 = (n - 1) n (2n - 1) / 6 - (sum t)^2 / n (0 for one frame)."""
    C = s1.shape[0]
    nf = float(n)
    st = nf * (nf - 1) / 2
    den = (nf - 1) * nf * (2 * nf - 1) / 6 - st * st / nf
    inv = (1.0 / den if den > 0 else 0.0) / dt
    for c in range(C):
        mean = s1[c] / nf
        var = s2[c] / nf - mean * mean
        out[i, c] = mean
        out[i, C + c] = math.sqrt(0.0 if var < 0.0 else var)  # NaN stays NaN (as np.maximum)
        out[i, 2 * C + c] = (stx[c] - st * mean) * inv


@njit(cache=True, error_model="numpy")
def _stats_rows(n, s1, s2, stx, dt, out):
    for i in range(n.shape[0]):
        window_row_stats(n[i], s1[i], s2[i], stx[i], dt, out, i)


def window_stats(values: np.ndarray, valid: np.ndarray, dt: float = settings.DT) -> np.ndarray:
    """Reference: the statistics of explicit windows (values [N,T,C] oldest first, the
    valid frames being the last ones of each row). Used by tests, not per step."""
    n = valid.sum(axis=1)
    t = np.arange(values.shape[1])[None, :] - (values.shape[1] - n)[:, None]  # 0 at the oldest valid
    x = np.where(valid[:, :, None], values.astype(np.float64), 0.0)
    return stats_from_sums(n, x.sum(1), (x * x).sum(1), (np.where(valid, t, 0)[:, :, None] * x).sum(1), dt)


def lag_windows(track_start: np.ndarray, rows: np.ndarray, length: int) -> tuple[np.ndarray, np.ndarray]:
    """Row indices [len(rows), length] of each row's window (oldest first) and validity."""
    lags = np.arange(length - 1, -1, -1)
    idx = rows[:, None] - lags[None, :]
    valid = idx >= track_start[rows][:, None]
    return np.where(valid, idx, rows[:, None]), valid
