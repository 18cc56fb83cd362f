"""Kinematics the two sources do not report alike, derived from positions.

SUMO reports no lateral speed for vehicles moved by moveToXY, and a tracker's positions
carry noise of a few centimetres per frame (highD: typically below 10 cm). A slope of d
over a few frames turns 3 cm of noise into ~0.24 m/s of lateral-speed noise, so for both
sources the lateral speed and acceleration come from a **Kalman filter on d**, one per
vehicle, with a constant-acceleration model driven by white jerk::

    x = [d, v_d, a_d],   x_k = F x_{k-1} + w_k,   z_k = d_k + e_k,
    F = [[1, dt, dt^2/2], [0, 1, dt], [0, 0, 1]],
    Q = q [[dt^5/20, dt^4/8, dt^3/6], [dt^4/8, dt^3/3, dt^2/2], [dt^3/6, dt^2/2, dt]],
    q = KIN_SIGMA_JERK^2 x 1 s,   e ~ N(0, KIN_SIGMA_POSITION^2),
    x_0 = [d_0, 0, 0],  P_0 = diag(KIN_SIGMA_POSITION^2, KIN_SIGMA_VD0^2, KIN_SIGMA_AD0^2).

F, Q, R and P_0 are the same for every vehicle, so the covariance and the gain K_k
depend only on the vehicle's age k: :func:`lateral_gains` computes them once (they
converge within a few seconds), and each vehicle's update is elementwise::

    x_k = F x_{k-1} + K_k (d_k - [F x_{k-1}]_d).

The longitudinal acceleration a_s is the least-squares slope of v_s (reported by both
sources) over the last ``KIN_FRAMES`` frames.

:func:`lateral_row` and :func:`speed_slope` (numba, inlined into each caller) are the one
definition both sources use: offline (:func:`derive_kinematics_rows`, one compiled pass
over a recording's rows), online inside the fused step of
:class:`~.history.FeatureHistory`; the same scalar operations in the same order make them
equal bit for bit. To derive them differently,
change this module: both sources follow.
"""
from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from numba import njit

from .. import settings
from .windows import slope_weights

KIN_FRAMES = 5  # [frames] window of the slope that gives a_s (0.16 s)
GAIN_TOLERANCE = 1e-14  # [-] the gain table ends where the gain has converged to this
GAIN_AGES_MAX = 5000  # [frames] bound of the gain table (converges far sooner)


@dataclass
class Kinematics:
    """Derived per-vehicle kinematics [N] each: lateral speed, accelerations."""

    v_d: np.ndarray
    a_s: np.ndarray
    a_d: np.ndarray


@lru_cache(maxsize=8)
def lateral_gains(dt: float = settings.DT, sigma_position: float | None = None,
                  sigma_jerk: float | None = None, sigma_vd0: float | None = None,
                  sigma_ad0: float | None = None) -> np.ndarray:
    """Kalman gains ``K [A, 3]`` of the lateral filter by age (row k: the gain of a
    vehicle's k-th frame after its first; row 0 is unused: the first frame initialises).
    The last row is the converged gain, used for every older vehicle. Constants left
    None are read from ``settings`` (KIN_SIGMA_*)."""
    s = settings
    sp = s.KIN_SIGMA_POSITION if sigma_position is None else sigma_position
    sj = s.KIN_SIGMA_JERK if sigma_jerk is None else sigma_jerk
    sv = s.KIN_SIGMA_VD0 if sigma_vd0 is None else sigma_vd0
    sa = s.KIN_SIGMA_AD0 if sigma_ad0 is None else sigma_ad0
    F = np.array([[1.0, dt, 0.5 * dt * dt], [0.0, 1.0, dt], [0.0, 0.0, 1.0]])
    Q = sj * sj * np.array([[dt ** 5 / 20, dt ** 4 / 8, dt ** 3 / 6],
                            [dt ** 4 / 8, dt ** 3 / 3, dt ** 2 / 2],
                            [dt ** 3 / 6, dt ** 2 / 2, dt]])
    R = max(sp, 1e-6) ** 2  # a noise-free sensor still needs a well-posed update
    P = np.diag([R, sv * sv, sa * sa])
    gains = [np.zeros(3)]
    for _ in range(GAIN_AGES_MAX):
        P = F @ P @ F.T + Q
        K = P[:, 0] / (P[0, 0] + R)
        P = P - np.outer(K, P[0, :])
        P = 0.5 * (P + P.T)
        gains.append(K)
        if np.abs(K - gains[-2]).max() <= GAIN_TOLERANCE * np.abs(K).max():
            break
    table = np.array(gains)
    table.setflags(write=False)
    return table


@njit(inline="always", error_model="numpy")
def lateral_row(x0, x1, x2, d, age, K, dt):
    """One update of the lateral filter for one vehicle: its previous estimate
    ``(x0, x1, x2)`` = [d, v_d, a_d] (anything where age == 0), the lateral position ``d``
    measured now, ``age`` frames since its first (0: this is its first frame: [d, 0, 0]),
    the gain table ``K`` (:func:`lateral_gains`). ``F x`` written out, as a scalar per
    component (any batch, offline or online, gives the same numbers)."""
    if age == 0:
        return d, 0.0, 0.0
    k = min(age, K.shape[0] - 1)
    p_d = x0 + dt * x1 + (0.5 * dt * dt) * x2
    p_v = x1 + dt * x2
    innov = d - p_d
    return p_d + K[k, 0] * innov, p_v + K[k, 1] * innov, x2 + K[k, 2] * innov


@njit(inline="always", error_model="numpy")
def speed_slope(W, age, window):
    """a_s: the least-squares slope of the speeds ``window`` [KIN_FRAMES] (oldest first,
    now last) over the vehicle's valid frames, ``sum_t W[n, t] v_t`` with n = min(age + 1,
    KIN_FRAMES) (``W`` = slope_weights; the weights of frames before its first are 0)."""
    T = window.shape[0]
    n = min(age + 1, T)
    acc = 0.0
    for t in range(T):
        acc += W[n, t] * window[t]
    return acc


@njit(cache=True, error_model="numpy")
def _kinematics_batch(x, d, window, age, K, W, dt, x_new, a_s):
    for i in range(d.shape[0]):
        x_new[i, 0], x_new[i, 1], x_new[i, 2] = lateral_row(x[i, 0], x[i, 1], x[i, 2], d[i], age[i], K, dt)
        a_s[i] = speed_slope(W, age[i], window[i])


@njit(cache=True, error_model="numpy")
def _kinematics_rows(d, v_s, track_start, K, W, dt, v_d, a_s, a_d):
    """Offline: every row in order (rows sorted by track then frame: a row's previous frame
    is the row before it), through the same row functions as the online step."""
    T = W.shape[1]
    window = np.zeros(T)
    x0 = x1 = x2 = 0.0
    for i in range(d.shape[0]):
        first = track_start[i]
        age = i - first
        x0, x1, x2 = lateral_row(x0, x1, x2, d[i], age, K, dt)
        for t in range(T):
            window[t] = v_s[max(i - (T - 1 - t), first)]
        v_d[i], a_s[i], a_d[i] = x1, speed_slope(W, age, window), x2


def kinematics_step(x: np.ndarray, d: np.ndarray, v_s_window: np.ndarray, age: np.ndarray,
                    dt: float = settings.DT) -> tuple[np.ndarray, Kinematics]:
    """The kinematics of N vehicles at one frame, through the row functions of both
    sources (:func:`lateral_row`, :func:`speed_slope`).

    x [N, 3] the lateral filter's previous estimates, d [N] lateral positions now,
    v_s_window [N, KIN_FRAMES] the speeds of the last frames (oldest first, now last;
    the last ``min(age + 1, KIN_FRAMES)`` are the vehicle's own), age [N] frames since
    the vehicle's first. Returns (the new filter estimates [N, 3], the kinematics).
    """
    f = lambda a: np.ascontiguousarray(a, np.float64)  # noqa: E731
    n = len(d)
    x_new, a_s = np.empty((n, 3)), np.empty(n)
    _kinematics_batch(f(x), f(d), f(v_s_window), np.ascontiguousarray(age, np.int64), lateral_gains(dt),
                      slope_weights(KIN_FRAMES, dt), float(dt), x_new, a_s)
    return x_new, Kinematics(x_new[:, 1].copy(), a_s, x_new[:, 2].copy())


def push_speed(window: np.ndarray, v_s: np.ndarray) -> np.ndarray:
    """Online: speed windows [N, KIN_FRAMES] one frame on (the oldest dropped, now's appended)."""
    out = np.empty_like(window)
    out[:, :-1] = window[:, 1:]
    out[:, -1] = v_s
    return out


def derive_kinematics_rows(d: np.ndarray, v_s: np.ndarray, track_start: np.ndarray,
                           dt: float = settings.DT) -> Kinematics:
    """Offline: the kinematics of every row of a recording (sorted by track, then frame;
    ``track_start`` [N] the first row of each row's track), in one compiled pass through
    the same row functions as the online step."""
    n = len(track_start)
    out = Kinematics(np.empty(n), np.empty(n), np.empty(n))
    f = lambda a: np.ascontiguousarray(a, np.float64)  # noqa: E731
    _kinematics_rows(f(d), f(v_s), np.ascontiguousarray(track_start, np.int64), lateral_gains(dt),
                     slope_weights(KIN_FRAMES, dt), float(dt), out.v_d, out.a_s, out.a_d)
    return out
