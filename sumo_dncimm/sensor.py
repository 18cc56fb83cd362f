"""Sensor model: the error a drone recording adds to the true vehicle positions.

One model, used wherever recordings are made or perturbed (the generator's
``--position-noise``, robustness runs on any recording, the co-simulation hook):
independent, zero-mean Gaussian errors on x and y of every row,

    x_obs = x + e_x,   y_obs = y + e_y,   e_x, e_y ~ N(0, sd^2), independent per axis and frame.

Only positions are perturbed. highD's velocity and acceleration columns, its laneId,
neighbour ids and dhw/thw/ttc come from its smoothed trajectories, so a generator
writes them from the true motion; near a crossing laneId and the noisy centre can
then disagree for a few frames, as they can in highD.

Default: highD reports a positioning error "typically below 10 cm". For a 2-D Gaussian
error with ``sd`` per axis the radial error exceeds r with probability
exp(-r^2 / (2 sd^2)); below 10 cm in 99 % of frames gives sd = 0.1 / sqrt(2 ln 100)
= 0.033 m (95 %: 0.041 m). ``POSITION_NOISE_SD`` = 0.03 m is that figure, rounded down.
"""
from __future__ import annotations

import math

import numpy as np

POSITION_NOISE_SD = 0.03  # [m] per axis and frame: radial error below 10 cm in 99 % of frames


def check_noise_sd(sd) -> float:
    """``sd`` as a float if it is a finite number >= 0, else ``ValueError`` naming what was expected."""
    try:
        value = float(sd)
    except (TypeError, ValueError):
        raise ValueError(f"position noise must be a number of metres >= 0, got {sd!r}") from None
    if isinstance(sd, bool) or not math.isfinite(value) or value < 0:
        raise ValueError(f"position noise must be a number of metres >= 0, got {sd!r}")
    return value


def add_position_noise(x: np.ndarray, y: np.ndarray, sd: float,
                       rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """Return ``(x + e_x, y + e_y)`` with e ~ N(0, sd^2) drawn independently per element.

    x, y: positions [m] of any (equal) shape; new arrays are returned, the inputs are
    not changed. ``sd`` [m] per axis; 0 returns float copies and draws nothing. The
    draws are all of e_x (in C order), then all of e_y, so a given ``rng`` state gives
    the same errors whatever else the caller does.
    """
    x = np.asarray(x, dtype=float)
    y = np.asarray(y, dtype=float)
    if x.shape != y.shape:
        raise ValueError(f"x and y must have the same shape, got {x.shape} and {y.shape}")
    sd = check_noise_sd(sd)
    if sd == 0.0:
        return x.copy(), y.copy()
    return x + rng.normal(0.0, sd, x.shape), y + rng.normal(0.0, sd, y.shape)
