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

:func:`kinematics_step` is the one function both sources call: offline
(:func:`derive_kinematics_rows`) for all rows of one age at a time, online
(:class:`~.history.FeatureHistory`) for the vehicles of one step; the same elementwise
operations in the same order make them equal bit for bit. To derive them differently,
change this module: both sources follow.
"""
from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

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


def lateral_step(x: np.ndarray, d: np.ndarray, age: np.ndarray, dt: float = settings.DT) -> np.ndarray:
    """One update of the lateral filter for N vehicles.

    x [N, 3] each vehicle's previous estimate [d, v_d, a_d] (anything where age == 0),
    d [N] the measured lateral position now, age [N] frames since the vehicle's first
    (0 = this is its first frame). Returns the new estimates [N, 3].
    """
    K = lateral_gains(dt)
    k = K[np.minimum(age, len(K) - 1)]
    # F x written out: elementwise, so any batch gives the same numbers (no BLAS blocking)
    p_d = x[:, 0] + dt * x[:, 1] + (0.5 * dt * dt) * x[:, 2]
    p_v = x[:, 1] + dt * x[:, 2]
    p_a = x[:, 2]
    innov = d - p_d
    out = np.empty((len(d), 3))
    out[:, 0] = p_d + k[:, 0] * innov
    out[:, 1] = p_v + k[:, 1] * innov
    out[:, 2] = p_a + k[:, 2] * innov
    first = age == 0
    if first.any():
        out[first] = 0.0
        out[first, 0] = d[first]
    return out


def kinematics_step(x: np.ndarray, d: np.ndarray, v_s_window: np.ndarray, age: np.ndarray,
                    dt: float = settings.DT) -> tuple[np.ndarray, Kinematics]:
    """The kinematics of N vehicles at one frame (the one code path of both sources).

    x [N, 3] the lateral filter's previous estimates, d [N] lateral positions now,
    v_s_window [N, KIN_FRAMES] the speeds of the last frames (oldest first, now last;
    the last ``min(age + 1, KIN_FRAMES)`` are the vehicle's own), age [N] frames since
    the vehicle's first. Returns (the new filter estimates [N, 3], the kinematics).
    """
    x_new = lateral_step(x, d, age, dt)
    n_valid = np.minimum(age + 1, KIN_FRAMES)
    a_s = np.einsum("nt,nt->n", slope_weights(KIN_FRAMES, dt)[n_valid], v_s_window)
    return x_new, Kinematics(x_new[:, 1].copy(), a_s, x_new[:, 2].copy())


def push_speed(window: np.ndarray, v_s: np.ndarray) -> np.ndarray:
    """Online: speed windows [N, KIN_FRAMES] one frame on (the oldest dropped, now's appended)."""
    out = np.empty_like(window)
    out[:, :-1] = window[:, 1:]
    out[:, -1] = v_s
    return out


def derive_kinematics_rows(d: np.ndarray, v_s: np.ndarray, track_start: np.ndarray) -> Kinematics:
    """Offline: the kinematics of every row of a recording (sorted by track, then frame;
    ``track_start`` [N] the first row of each row's track), through :func:`kinematics_step`
    for the rows of one age at a time (every track's k-th frame together)."""
    n = len(track_start)
    out = Kinematics(np.empty(n), np.empty(n), np.empty(n))
    if n == 0:
        return out
    age = np.arange(n) - track_start
    order = np.argsort(age, kind="stable")
    bounds = np.searchsorted(age[order], np.arange(int(age.max()) + 2))
    x = np.zeros((n, 3))
    lags = np.arange(KIN_FRAMES - 1, -1, -1)
    for k in range(int(age.max()) + 1):
        rows = order[bounds[k]:bounds[k + 1]]
        prev = x[rows - 1] if k > 0 else x[rows]
        idx = np.maximum(rows[:, None] - lags[None, :], track_start[rows][:, None])
        x[rows], kin = kinematics_step(prev, d[rows], v_s[idx], age[rows])
        out.v_d[rows], out.a_s[rows], out.a_d[rows] = kin.v_d, kin.a_s, kin.a_d
    return out
