"""IMM estimation core of DNC-IMM: batched, differentiable, log-space (torch).

- :mod:`.motion`: per-mode motion models (exact discretisation), base transition.
- :mod:`.kalman`: Gaussian state, Kalman predict / update (``H = [I | 0]``).
- :mod:`.imm`: the IMM cycle with the neural calibration hooks.
- :mod:`.timing`: timings of :func:`imm_step`.
"""
from .imm import (
    IMMState,
    IMMStepResult,
    calibrate_likelihood,
    calibrate_transition,
    imm_init,
    imm_step,
    likelihood_correction,
)
from .kalman import GaussianState, kalman_predict, kalman_update, update_batch_last
from .motion import MotionModels, default_P0_diag

__all__ = [
    "GaussianState",
    "IMMState",
    "IMMStepResult",
    "MotionModels",
    "calibrate_likelihood",
    "calibrate_transition",
    "default_P0_diag",
    "imm_init",
    "imm_step",
    "kalman_predict",
    "kalman_update",
    "likelihood_correction",
    "update_batch_last",
]
