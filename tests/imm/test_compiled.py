"""The compiled IMM cycle (numba) against the torch one and against FilterPy."""
from __future__ import annotations

import numpy as np
import pytest
import torch

from sumo_dncimm.imm import calibrate_transition, imm_init, imm_step, likelihood_correction
from sumo_dncimm.imm.compiled import imm_step_compiled
from sumo_dncimm.imm.motion import MotionModels

from test_imm import LANE, filterpy_imm, lane_change, lane_targets


def _np(models):
    return tuple(np.ascontiguousarray(t.numpy()) for t in (models.F, models.Q, models.g, models.R))


def _state_np(state):
    return tuple(np.ascontiguousarray(t.numpy()) for t in (state.x, state.P, state.log_mu))


@pytest.mark.parametrize("lateral", [False, True])
def test_compiled_step_equals_torch_step_over_400_calibrated_steps(lateral):
    """Six-state and lateral models, per-track calibrated transitions and likelihood
    corrections, lane changes both ways: x, P and the posterior agree to float64 rounding."""
    models = MotionModels.from_settings(dtype=torch.float64)
    obs = [0, 1, 2, 3]
    if lateral:
        models, obs = models.lateral(), list(models.LATERAL_OBS)
    B, T = 6, 401
    zs = np.stack([lane_change(T, direction=float(b % 3 - 1), t_cross=5.0 + b, seed=b)[0] for b in range(B)], 1)
    zs = zs[:, :, obs]
    targets = lane_targets(np.zeros((T, B)))
    gen = torch.Generator().manual_seed(0)
    z0 = torch.from_numpy(zs[0])
    st = imm_init(z0, models.log_mu_initial(), models.P0_diag)
    x, P, lm = _state_np(st)
    F, Q, g, R = _np(models)
    worst_mu = worst_x = worst_P = 0.0
    for k in range(1, T):
        delta = 3 * torch.tanh(torch.randn(B, 3, 3, generator=gen, dtype=torch.float64))
        corr = likelihood_correction(3 * torch.tanh(torch.randn(B, 3, generator=gen, dtype=torch.float64)))
        log_Pi = calibrate_transition(models.log_pi_base(), delta)
        zt, tt = torch.from_numpy(zs[k]), torch.from_numpy(targets[k])
        st = imm_step(st, zt, None, tt, models, log_Pi, corr, combine=False).state
        x, P, lm = imm_step_compiled(x, P, lm, np.ascontiguousarray(log_Pi.numpy()), np.ascontiguousarray(corr.numpy()),
                                     zs[k], targets[k], F, Q, g, R)
        worst_mu = max(worst_mu, np.abs(np.exp(lm) - st.log_mu.exp().numpy()).max())
        worst_x = max(worst_x, np.abs(x - st.x.numpy()).max())
        worst_P = max(worst_P, np.abs(P - st.P.numpy()).max())
    assert worst_mu < 1e-9 and worst_x < 1e-7 and worst_P < 1e-9, (worst_mu, worst_x, worst_P)
    # and the posterior moved (the test is not vacuous)
    assert np.exp(lm).min() < 0.5


def test_compiled_step_matches_filterpy_imm_estimator_over_500_steps():
    filterpy = pytest.importorskip("filterpy.kalman")
    m64 = MotionModels.from_settings(dtype=torch.float64)
    T = 501
    z, d_true = lane_change(T, direction=1.0, t_cross=10.0, seed=1)
    targets = lane_targets(np.where(d_true > LANE / 2, LANE, 0.0))
    imm, filters = filterpy_imm(filterpy, m64, z[0])
    x, P, lm = _state_np(imm_init(torch.from_numpy(z[:1]), m64.log_mu_initial(), m64.P0_diag))
    F, Q, g, R = _np(m64)
    log_Pi = np.ascontiguousarray(np.broadcast_to(m64.log_pi_base().numpy(), (1, 3, 3)))
    dev = seen_left = 0.0
    for k in range(1, T):
        for j, f in enumerate(filters):
            f.B = (m64.g[j].numpy() * targets[k, j]).reshape(6, 1)
        imm.predict(u=np.ones((1, 1)))
        imm.update(z[k].reshape(4, 1))
        x, P, lm = imm_step_compiled(x, P, lm, log_Pi, np.zeros((1, 3)), z[k:k + 1], targets[k:k + 1], F, Q, g, R)
        dev = max(dev, np.abs(np.exp(lm[0]) - imm.mu).max())
        seen_left = max(seen_left, imm.mu[1])
        for j, f in enumerate(filters):  # the per-mode posteriors too
            dev = max(dev, np.abs(x[0, j] - f.x[:, 0]).max(), np.abs(P[0, j] - f.P).max())
    assert dev < 1e-8, dev
    assert seen_left > 0.5  # it saw the lane change to the left


def test_non_finite_measurement_gives_a_non_finite_posterior_in_that_row_only():
    m = MotionModels.from_settings(dtype=torch.float64).lateral()
    z = np.array([[1.8, 0.0], [2.0, 0.1]])
    x, P, lm = _state_np(imm_init(torch.from_numpy(z), m.log_mu_initial(), m.P0_diag))
    log_Pi = np.ascontiguousarray(np.broadcast_to(m.log_pi_base().numpy(), (2, 3, 3)))
    z[1, 0] = np.nan
    _, _, out = imm_step_compiled(x, P, lm, log_Pi, np.zeros((2, 3)), z, np.tile([1.875, 5.625, -1.875], (2, 1)),
                                  *_np(m))
    assert np.isfinite(out[0]).all() and not np.isfinite(out[1]).any()
