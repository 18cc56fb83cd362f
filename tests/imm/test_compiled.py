"""The compiled IMM cycle (numba) against the torch one and against FilterPy."""
from __future__ import annotations

import numpy as np
import pytest
import torch

from sumo_dncimm.imm import calibrate_transition, imm_init, imm_step, likelihood_correction
from sumo_dncimm.imm.compiled import (
    EXP_MAX,
    EXP_MIN,
    fast_exp,
    fast_log,
    fast_tanh,
    imm_step_compiled,
    imm_step_lateral_compiled,
)
from sumo_dncimm.imm.motion import MotionModels

from test_imm import LANE, filterpy_imm, lane_change, lane_targets


def _np(models):
    return tuple(np.ascontiguousarray(t.numpy()) for t in (models.F, models.Q, models.g, models.R))


def _state_np(state):
    return tuple(np.ascontiguousarray(t.numpy()) for t in (state.x, state.P, state.log_mu))


@pytest.mark.parametrize("lateral, kernel", [(False, imm_step_compiled), (True, imm_step_compiled),
                                             (True, imm_step_lateral_compiled)])
def test_compiled_step_equals_torch_step_over_400_calibrated_steps(lateral, kernel):
    """Six-state and lateral models (the lateral ones through the general and the
    register-resident kernel), per-track calibrated transitions and likelihood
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
        x, P, lm = kernel(x, P, lm, np.ascontiguousarray(log_Pi.numpy()), np.ascontiguousarray(corr.numpy()),
                          np.ascontiguousarray(zs[k]), targets[k], F, Q, g, R)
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


def test_lateral_kernel_matches_filterpy_six_state_imm_estimator_over_500_steps():
    """The register-resident lateral kernel against FilterPy's IMMEstimator running the
    full six-state models: the same mode posterior (the longitudinal half cancels) and
    the same lateral components of every mode's mean and covariance, with per-step
    calibrated transitions and likelihood corrections folded into FilterPy's own
    transition matrix and likelihoods."""
    filterpy = pytest.importorskip("filterpy.kalman")
    m64 = MotionModels.from_settings(dtype=torch.float64)
    lat = m64.lateral()
    T = 501
    z, d_true = lane_change(T, direction=-1.0, t_cross=9.0, seed=4)
    targets = lane_targets(np.where(d_true < -LANE / 2, -LANE, 0.0))
    imm, filters = filterpy_imm(filterpy, m64, z[0])
    obs, st = list(m64.LATERAL_OBS), list(m64.LATERAL_STATE)
    x, P, lm = _state_np(imm_init(torch.from_numpy(z[:1, obs]), lat.log_mu_initial(), lat.P0_diag))
    F, Q, g, R = _np(lat)
    rng = np.random.default_rng(5)
    dev = seen_right = 0.0
    for k in range(1, T):
        delta = torch.from_numpy(3 * np.tanh(rng.normal(0, 0.5, (1, 3, 3))))
        log_Pi = calibrate_transition(m64.log_pi_base(), delta).numpy()
        imm.M = np.exp(log_Pi[0])
        imm._compute_mixing_probabilities()  # FilterPy mixes with the M of its last update
        for j, f in enumerate(filters):
            f.B = (m64.g[j].numpy() * targets[k, j]).reshape(6, 1)
        imm.predict(u=np.ones((1, 1)))
        imm.update(z[k].reshape(4, 1))
        x, P, lm = imm_step_lateral_compiled(x, P, lm, np.ascontiguousarray(log_Pi), np.zeros((1, 3)),
                                             np.ascontiguousarray(z[k:k + 1, obs]), targets[k:k + 1], F, Q, g, R)
        dev = max(dev, np.abs(np.exp(lm[0]) - imm.mu).max())
        seen_right = max(seen_right, imm.mu[2])
        for j, f in enumerate(filters):
            dev = max(dev, np.abs(x[0, j] - f.x[st, 0]).max(), np.abs(P[0, j] - f.P[np.ix_(st, st)]).max())
    assert dev < 1e-8, dev
    assert seen_right > 0.5  # it saw the lane change to the right


def test_fast_exp_log_tanh_equal_libm_to_rounding():
    """The vectorisable exp, log and tanh of the lateral kernel against numpy's, over
    their whole range and at the special values (0, subnormals, inf, NaN, the clamps)."""
    from numba import njit

    @njit
    def apply(x):
        out = np.empty((3, len(x)))
        for i in range(len(x)):
            out[0, i], out[1, i], out[2, i] = fast_exp(x[i]), fast_log(x[i]), fast_tanh(x[i])
        return out

    rng = np.random.default_rng(0)
    x = np.r_[rng.uniform(-40, 40, 20000), rng.uniform(-700, 700, 2000)]
    e, _, t = apply(x)
    assert np.abs(e / np.exp(x) - 1).max() < 4e-16
    assert np.abs(t - np.tanh(x)).max() < 4e-16
    pos = np.r_[np.exp(rng.uniform(-700, 700, 20000)), rng.uniform(0.5, 2.0, 20000), 5e-324, 1e-310, 1e-300]
    lg = apply(pos)[1]
    ref = np.log(pos)
    assert np.abs(lg - ref).max() <= 4e-16 * np.abs(ref).max()
    assert np.abs(lg - ref)[np.abs(ref) < 1].max() < 4e-16
    special = np.array([0.0, -0.0, -1.0, np.inf, -np.inf, np.nan, EXP_MIN - 1, EXP_MAX + 1])
    e, lg, t = apply(special)
    with np.errstate(all="ignore"):
        np.testing.assert_array_equal(lg[:6], np.log(special[:6]))
    np.testing.assert_array_equal(e, [1.0, 1.0, np.exp(-1.0), np.inf, 0.0, np.nan, 0.0, np.inf])
    np.testing.assert_array_equal(t[:6], np.tanh(special[:6]))


@pytest.mark.parametrize("kernel", [imm_step_compiled, imm_step_lateral_compiled])
def test_non_finite_measurement_gives_a_non_finite_posterior_in_that_row_only(kernel):
    m = MotionModels.from_settings(dtype=torch.float64).lateral()
    z = np.array([[1.8, 0.0], [2.0, 0.1]])
    x, P, lm = _state_np(imm_init(torch.from_numpy(z), m.log_mu_initial(), m.P0_diag))
    log_Pi = np.ascontiguousarray(np.broadcast_to(m.log_pi_base().numpy(), (2, 3, 3)))
    z[1, 0] = np.nan
    _, _, out = kernel(x, P, lm, log_Pi, np.zeros((2, 3)), z, np.tile([1.875, 5.625, -1.875], (2, 1)), *_np(m))
    assert np.isfinite(out[0]).all() and not np.isfinite(out[1]).any()
