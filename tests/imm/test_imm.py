"""IMM estimation core: FilterPy cross-check, batching, numerical and physical properties."""
from __future__ import annotations

import io
import math

import numpy as np
import pytest
import torch

from sumo_dncimm import settings
from sumo_dncimm.imm import (
    GaussianState,
    IMMState,
    MotionModels,
    calibrate_likelihood,
    calibrate_transition,
    default_P0_diag,
    imm_init,
    imm_step,
    kalman_predict,
    kalman_update,
    likelihood_correction,
)
from sumo_dncimm.imm.motion import continuous_model, discretise

LANE = 3.5  # [m] lane width of the synthetic scenes
SIGMA_OBS = np.array([settings.SIGMA_S, settings.SIGMA_D, settings.SIGMA_VS, settings.SIGMA_VD])


def lane_change(T: int, direction: float = 1.0, t_cross: float = 10.0, seed: int = 0, dt: float = settings.DT):
    """Measurements ``[T,4]`` of a vehicle at ~30 m/s that changes lane (``direction``
    +1 left, -1 right, 0 none) with a logistic lateral profile crossing the marking
    (d = direction * LANE / 2) at ``t_cross``, plus the true lateral position."""
    rng = np.random.default_rng(seed)
    t = np.arange(T) * dt
    d = direction * LANE / (1.0 + np.exp(-(t - t_cross) / 0.8))
    vd = np.gradient(d, dt)
    vs = 30.0 + 0.5 * np.sin(t / 3.0)
    s = 100.0 + np.cumsum(vs) * dt
    z = np.stack([s, d, vs, vd], axis=1) + rng.normal(size=(T, 4)) * SIGMA_OBS
    return z, d


def lane_targets(lane_centre: np.ndarray) -> np.ndarray:
    """``[..., 3]`` targets (own, left, right lane centre) for an own-lane centre."""
    return np.stack([lane_centre, lane_centre + LANE, lane_centre - LANE], axis=-1)


def filterpy_imm(filterpy, models: MotionModels, z0: np.ndarray):
    """FilterPy's IMMEstimator with our three mode models (float64), started at ``z0``
    [4] with zero accelerations; returns (imm, its three KalmanFilters)."""
    x0 = np.concatenate([z0, [0.0, 0.0]]).reshape(6, 1)
    filters = []
    for j in range(3):
        f = filterpy.KalmanFilter(dim_x=6, dim_z=4, dim_u=1)
        f.F, f.Q = models.F[j].numpy().copy(), models.Q[j].numpy().copy()
        f.H, f.R = models.H.numpy().copy(), models.R.numpy().copy()
        f.x, f.P = x0.copy(), np.diag(models.P0_diag.numpy())
        filters.append(f)
    return filterpy.IMMEstimator(filters, models.mu0.numpy().copy(), models.pi_base.numpy().copy()), filters


def run(z, targets, models, mask=None, log_Pi=None, corr=None, dtype=torch.float64):
    """Run imm_step over ``z [T,B,4]``; returns the list of results."""
    z = torch.as_tensor(z, dtype=dtype)
    targets = torch.as_tensor(targets, dtype=dtype)
    if log_Pi is None:
        log_Pi = calibrate_transition(models.log_pi_base())
    state = imm_init(z[0], models.log_mu_initial(), models.P0_diag)
    out = []
    for k in range(1, z.shape[0]):
        res = imm_step(
            state, z[k], None if mask is None else mask[k], targets[k], models,
            log_Pi if log_Pi.dim() == 2 else log_Pi[k], None if corr is None else corr[k],
        )
        state = res.state
        out.append(res)
    return out


@pytest.fixture(scope="module", autouse=True)
def _one_thread():
    """Tiny batches gain nothing from threads, and on a 2-vCPU machine MKL's wake-up of an
    idle thread can stall a 3x36x36 GEMM for ~10 ms; restored after this module."""
    n = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(n)


@pytest.fixture(scope="module")
def m64() -> MotionModels:
    return MotionModels.from_settings(dtype=torch.float64)


@pytest.fixture(scope="module")
def m32() -> MotionModels:
    return MotionModels.from_settings(dtype=torch.float32)


# --- FilterPy cross-check -------------------------------------------------------------

def test_matches_filterpy_imm_estimator_over_500_steps(m64):
    filterpy = pytest.importorskip("filterpy.kalman")
    T = 501
    z, d_true = lane_change(T, direction=1.0, t_cross=10.0, seed=1)
    # the own lane changes when the vehicle crosses the marking: per-step targets
    own = np.where(d_true > LANE / 2, LANE, 0.0)
    targets = lane_targets(own)  # [T,3]

    imm, filters = filterpy_imm(filterpy, m64, z[0])

    results = run(z[:, None], targets[:, None], m64)
    dev_mu = dev_x = dev_P = 0.0
    for k, res in enumerate(results, start=1):
        for j, f in enumerate(filters):
            f.B = (m64.g[j].numpy() * targets[k, j]).reshape(6, 1)
        imm.predict(u=np.ones((1, 1)))
        imm.update(z[k].reshape(4, 1))
        dev_mu = max(dev_mu, np.abs(res.log_mu[0].exp().numpy() - imm.mu).max())
        dev_x = max(dev_x, np.abs(res.x[0].numpy() - imm.x[:, 0]).max())
        dev_P = max(dev_P, np.abs(res.P[0].numpy() - imm.P).max())
    assert len(results) == 500
    assert dev_mu < 1e-8 and dev_x < 1e-8 and dev_P < 1e-8, (dev_mu, dev_x, dev_P)


# --- batching -------------------------------------------------------------------------

def _random_problem(B, T, dtype, seed=0, with_mask=True):
    g = torch.Generator().manual_seed(seed)
    zs, tg = [], []
    for b in range(B):
        z, _ = lane_change(T, direction=float(b % 3 - 1), t_cross=0.6 * T * settings.DT, seed=seed + b)
        zs.append(z)
        tg.append(lane_targets(np.full(T, LANE * (b % 2))))
    z = torch.tensor(np.stack(zs, 1), dtype=dtype)  # [T,B,4]
    z[:, :, 1] += LANE * (torch.arange(B) % 2).to(dtype)
    targets = torch.tensor(np.stack(tg, 1), dtype=dtype)  # [T,B,3]
    mask = (torch.rand(T, B, generator=g) > 0.2) if with_mask else None
    if mask is not None:
        mask[0] = True  # the track starts with a measurement
        z[~mask] = float("nan")  # a missing measurement may hold anything
    delta = 3 * torch.tanh(torch.randn(T, B, 3, 3, generator=g, dtype=dtype))
    r = 3 * torch.tanh(torch.randn(T, B, 3, generator=g, dtype=dtype))
    return z, targets, mask, delta, r


def test_batch_equals_loop_over_single_vehicles(m64):
    B, T = 6, 40
    z, targets, mask, delta, r = _random_problem(B, T, torch.float64)
    log_Pi = calibrate_transition(m64.log_pi_base(), delta)  # [T,B,3,3]
    corr = likelihood_correction(r)
    batched = run(z, targets, m64, mask, log_Pi, corr)
    for b in range(B):
        single = run(z[:, b : b + 1], targets[:, b : b + 1], m64, mask[:, b : b + 1],
                     log_Pi[:, b : b + 1], corr[:, b : b + 1])
        for rb, rs in zip(batched, single):
            for name in ("log_mu", "log_mu_pred", "log_lik", "x", "P"):
                torch.testing.assert_close(getattr(rb, name)[b : b + 1], getattr(rs, name), rtol=1e-12, atol=1e-12)
            torch.testing.assert_close(rb.state.P[b : b + 1], rs.state.P, rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("B", [0, 1, 5])
def test_any_batch_size_and_shapes(B, m32):
    z = torch.zeros(B, 4)
    st = imm_init(z, m32.log_mu_initial(), m32.P0_diag)
    assert st.x.shape == (B, 3, 6) and st.P.shape == (B, 3, 6, 6) and st.log_mu.shape == (B, 3)
    targets = torch.zeros(B, 3)
    res = imm_step(st, z, torch.ones(B, dtype=torch.bool), targets, m32, m32.log_pi_base())
    assert res.x.shape == (B, 6) and res.P.shape == (B, 6, 6)
    assert res.log_mu.shape == res.log_mu_pred.shape == res.log_lik.shape == (B, 3)
    assert res.state.x.shape == (B, 3, 6) and res.state.P.shape == (B, 3, 6, 6)
    assert res.x.dtype == torch.float32
    # the returned state feeds the next step, and a user-indexed (copied) state works too
    res2 = imm_step(res.state.index(slice(None)), z, None, targets, m32, m32.log_pi_base())
    res3 = imm_step(IMMState(res.state.x.clone(), res.state.P.clone(), res.state.log_mu.clone()),
                    z, None, targets, m32, m32.log_pi_base())
    torch.testing.assert_close(res2.log_mu, res3.log_mu)


def test_imm_init_defaults_from_settings(m64):
    z = torch.tensor([[10.0, 0.2, 30.0, 0.0]], dtype=torch.float64)
    st = imm_init(z)
    torch.testing.assert_close(st.log_mu[0].exp(), torch.tensor(settings.MU_INITIAL, dtype=torch.float64))
    torch.testing.assert_close(st.x[0, 1], torch.tensor([10.0, 0.2, 30.0, 0.0, 0.0, 0.0], dtype=torch.float64))
    torch.testing.assert_close(torch.diagonal(st.P[0, 2]), m64.P0_diag)
    assert torch.equal(default_P0_diag(torch.float64), m64.P0_diag)


def test_state_cat_index_and_no_combine(m64):
    z = torch.tensor([[10.0, 0.2, 30.0, 0.0], [50.0, 3.6, 28.0, 0.1], [90.0, -3.4, 31.0, 0.0]], dtype=torch.float64)
    st = imm_init(z, m64.log_mu_initial(), m64.P0_diag)
    targets = torch.tensor([[0.0, 3.5, -3.5], [3.5, 7.0, 0.0], [-3.5, 0.0, -7.0]], dtype=torch.float64)
    res = imm_step(st, z + 0.1, None, targets, m64, m64.log_pi_base())
    parts = IMMState.cat([res.state.index(slice(0, 1)), res.state.index(torch.tensor([1, 2]))])
    for a, b in zip((parts.x, parts.P, parts.log_mu), (res.state.x, res.state.P, res.state.log_mu)):
        assert torch.equal(a, b)
    nc = imm_step(res.state, z + 0.2, None, targets, m64, m64.log_pi_base(), combine=False)
    wc = imm_step(parts, z + 0.2, None, targets, m64, m64.log_pi_base())
    assert nc.x is None and nc.P is None
    assert torch.equal(nc.log_mu, wc.log_mu) and torch.equal(nc.state.P, wc.state.P)


# --- calibration ------------------------------------------------------------------------

@pytest.mark.parametrize("dtype", [torch.float32, torch.float64])
def test_calibrated_transition_rows_sum_to_one(dtype):
    models = MotionModels.from_settings(dtype=dtype)
    delta = 3 * torch.tanh(torch.randn(50, 3, 3, dtype=dtype) * 3)
    lp = calibrate_transition(models.log_pi_base(), delta, beta=settings.BETA_TRANS)
    assert lp.shape == (50, 3, 3)
    torch.testing.assert_close(lp.exp().sum(-1), torch.ones(50, 3, dtype=dtype))
    base = calibrate_transition(models.log_pi_base())
    torch.testing.assert_close(base.exp(), models.pi_base)
    # Delta = 0 is the base
    torch.testing.assert_close(calibrate_transition(models.log_pi_base(), torch.zeros(2, 3, 3, dtype=dtype)),
                               base.expand(2, 3, 3))


def test_calibrated_likelihood_is_centred_and_clipped():
    ll = torch.randn(4, 3, dtype=torch.float64)
    r = torch.tensor([[3.0, -3.0, 0.0], [1.0, 1.0, 1.0], [0.3, 0.0, -0.3], [10.0, 0.0, 0.0]], dtype=torch.float64)
    out = calibrate_likelihood(ll, r, alpha=1.0, clip=2.0)
    c = out - ll
    torch.testing.assert_close(c[0], torch.tensor([2.0, -2.0, 0.0], dtype=torch.float64))
    torch.testing.assert_close(c[1], torch.zeros(3, dtype=torch.float64))  # a shared constant cancels
    torch.testing.assert_close(c[2], torch.tensor([0.3, 0.0, -0.3], dtype=torch.float64))
    assert c.abs().max() <= 2.0
    assert calibrate_likelihood(ll, None) is ll
    torch.testing.assert_close(c, likelihood_correction(r, 1.0, 2.0))


# --- posterior properties -----------------------------------------------------------------

@pytest.mark.parametrize("dtype", [torch.float32, torch.float64])
def test_posteriors_sum_to_one(dtype):
    models = MotionModels.from_settings(dtype=dtype)
    z, targets, mask, delta, r = _random_problem(5, 30, dtype, seed=3)
    out = run(z, targets, models, mask, calibrate_transition(models.log_pi_base(), delta),
              likelihood_correction(r), dtype=dtype)
    tol = 1e-5 if dtype == torch.float32 else 1e-12
    for res in out:
        assert torch.allclose(res.log_mu.exp().sum(-1), torch.ones(5, dtype=dtype), atol=tol)
        assert torch.allclose(res.log_mu_pred.exp().sum(-1), torch.ones(5, dtype=dtype), atol=tol)


def test_missing_measurement_keeps_prediction(m64):
    B, T = 4, 12
    z, targets, _, delta, r = _random_problem(B, T, torch.float64, seed=5, with_mask=False)
    mask = torch.ones(T, B, dtype=torch.bool)
    mask[6, :2] = False
    z[6, :2] = float("nan")
    log_Pi = calibrate_transition(m64.log_pi_base(), delta)
    corr = likelihood_correction(r)
    out = run(z, targets, m64, mask, log_Pi, corr)
    res = out[5]  # step k = 6
    miss, seen = slice(0, 2), slice(2, 4)
    # a missing measurement: likelihood 0, posterior = prediction, state = prediction, exactly
    assert torch.equal(res.log_lik[miss], torch.zeros(2, 3, dtype=torch.float64))
    assert torch.equal(res.state.x[miss], res.x_pred[miss])
    assert torch.equal(res.state.P[miss], res.P_pred[miss])
    expected = torch.log_softmax(res.log_mu_pred[miss] + corr[6, miss], -1)
    torch.testing.assert_close(res.log_mu[miss], expected, rtol=0, atol=1e-14)
    # without a likelihood correction the posterior is the predicted mode probability
    st = out[4].state
    res0 = imm_step(st, z[6], mask[6], targets[6], m64, log_Pi[6], None)
    torch.testing.assert_close(res0.log_mu[miss], res0.log_mu_pred[miss], rtol=0, atol=1e-14)
    assert torch.isfinite(res0.log_mu).all() and torch.isfinite(res0.x).all()
    assert not torch.equal(res.state.x[seen], res.x_pred[seen])


def test_predicted_mode_probability_is_pi_transpose_mu(m64):
    z, targets, _, delta, r = _random_problem(3, 5, torch.float64, seed=2, with_mask=False)
    log_Pi = calibrate_transition(m64.log_pi_base(), delta)
    out = run(z, targets, m64, None, log_Pi, None)
    mu_prev = out[2].log_mu.exp()
    Pi = log_Pi[4].exp()  # used at step k = 4 (out[3])
    torch.testing.assert_close(out[3].log_mu_pred.exp(), torch.einsum("bij,bi->bj", Pi, mu_prev))


@pytest.mark.parametrize("dtype", [torch.float32, torch.float64])
def test_no_nan_for_huge_residuals_and_near_singular_covariances(dtype):
    models = MotionModels.from_settings(dtype=dtype)
    B = 4
    z = torch.tensor([[100.0, 0.1, 30.0, 0.0]] * B, dtype=dtype)
    st = imm_init(z, models.log_mu_initial(), models.P0_diag)
    # near-singular covariances: rank one plus 1e-12, and all but zero
    v = torch.tensor([1.0, 0.5, 2.0, 0.1, 0.3, 0.2], dtype=dtype)
    P_bad = torch.stack([
        torch.outer(v, v) + 1e-12 * torch.eye(6, dtype=dtype),
        1e-12 * torch.eye(6, dtype=dtype),
        torch.outer(v, v) * 1e4,
        torch.diag(torch.tensor([1e-12, 1e-12, 1e-12, 1e-12, 1e3, 1e3], dtype=dtype)),
    ])
    st = IMMState(st.x, P_bad[:, None].expand(B, 3, 6, 6).clone(), st.log_mu)
    targets = torch.tensor([[0.0, LANE, -LANE]] * B, dtype=dtype)
    zs = [z, z + 1e6, z - 1e6, z + torch.tensor([0.0, 1e6, 0.0, -1e6], dtype=dtype), z, z]
    for zk in zs:
        res = imm_step(st, zk, None, targets, models, models.log_pi_base(),
                       likelihood_correction(torch.randn(B, 3, dtype=dtype)))
        st = res.state
        for t in (res.log_mu, res.log_mu_pred, res.x, res.P, st.x, st.P):
            assert torch.isfinite(t).all()
        assert torch.isfinite(res.log_lik).all()
        torch.testing.assert_close(res.log_mu.exp().sum(-1), torch.ones(B, dtype=dtype))


def test_float32_follows_float64_on_a_long_drive(m64, m32):
    """Two minutes at 30 m/s (s up to ~4 km, where a float32 ulp is ~0.2-0.5 mm)."""
    T = 3000
    z, d = lane_change(T, direction=1.0, t_cross=60.0, seed=3)
    targets = lane_targets(np.where(d > LANE / 2, LANE, 0.0))
    mu64 = torch.stack([r.log_mu[0].exp() for r in run(z[:, None], targets[:, None], m64)])
    out32 = run(z[:, None], targets[:, None], m32, dtype=torch.float32)
    mu32 = torch.stack([r.log_mu[0].exp() for r in out32]).double()
    assert (mu32 - mu64).abs().max() < 1e-4
    # the modes share the longitudinal model, and keep the same position estimate
    assert torch.equal(out32[-1].state.x[0, :, 0], out32[-1].state.x[0, :1, 0].expand(3))


def test_gradcheck_through_imm_step_wrt_delta_r_and_z(m64):
    B = 2
    z, targets, _, _, _ = _random_problem(B, 8, torch.float64, seed=4, with_mask=False)
    state = imm_init(z[0], m64.log_mu_initial(), m64.P0_diag)
    for k in range(1, 5):  # a warmed-up state
        state = imm_step(state, z[k], None, targets[k], m64, m64.log_pi_base()).state
    g = torch.Generator().manual_seed(0)
    delta = (0.5 * torch.randn(B, 3, 3, generator=g, dtype=torch.float64)).requires_grad_()
    r = (0.3 * torch.randn(B, 3, generator=g, dtype=torch.float64)).requires_grad_()  # inside the clip
    zk = z[5].clone().requires_grad_()
    mask = torch.tensor([True, True])

    def f(delta, r, zk):
        lp = calibrate_transition(m64.log_pi_base(), delta)
        res = imm_step(state, zk, mask, targets[5], m64, lp, likelihood_correction(r))
        res2 = imm_step(res.state, zk + 0.01, mask, targets[5], m64, lp, likelihood_correction(r))
        return res2.log_mu, res2.x, res.P

    assert torch.autograd.gradcheck(f, (delta, r, zk), eps=1e-5, atol=1e-6)


def test_gradients_are_finite_with_missing_measurements(m64):
    z, targets, mask, delta, r = _random_problem(3, 10, torch.float64, seed=6)
    delta.requires_grad_()
    r.requires_grad_()
    out = run(z, targets, m64, mask, calibrate_transition(m64.log_pi_base(), delta), likelihood_correction(r))
    loss = -out[-1].log_mu[:, 1].sum()
    loss.backward()
    assert torch.isfinite(delta.grad).all() and torch.isfinite(r.grad).all()
    assert delta.grad.abs().sum() > 0


# --- Kalman filter ----------------------------------------------------------------------

def _random_spd(n, batch, dtype, gen, scale=1.0):
    A = torch.randn(*batch, n, n + 2, generator=gen, dtype=dtype)
    return scale * (A @ A.mT) / n + 1e-3 * torch.eye(n, dtype=dtype)


@pytest.mark.parametrize("dtype", [torch.float32, torch.float64])
def test_kalman_update_matches_joseph_form_and_never_increases_covariance(dtype, m64):
    gen = torch.Generator().manual_seed(1)
    batch = (7, 3)
    P = _random_spd(6, batch, torch.float64, gen)
    x = torch.randn(*batch, 6, generator=gen, dtype=torch.float64)
    z = torch.randn(*batch[:1], 1, 4, generator=gen, dtype=torch.float64)  # broadcast over the 3
    R = m64.R
    post, ll = kalman_update(GaussianState(x.to(dtype), P.to(dtype)), z.to(dtype), R.to(dtype))
    # reference (float64, explicit inverse, Joseph form)
    H = m64.H
    S = H @ P @ H.T + R
    K = P @ H.T @ torch.linalg.inv(S)
    nu = z - x[..., :4]
    x_ref = x + (K @ nu.unsqueeze(-1)).squeeze(-1)
    A = torch.eye(6, dtype=torch.float64) - K @ H
    P_ref = A @ P @ A.mT + K @ R @ K.mT
    ll_ref = torch.distributions.MultivariateNormal(torch.zeros(4, dtype=torch.float64), S).log_prob(nu)
    tol = dict(rtol=1e-4, atol=1e-4) if dtype == torch.float32 else dict(rtol=1e-10, atol=1e-10)
    torch.testing.assert_close(post.x.double(), x_ref, **tol)
    torch.testing.assert_close(post.P.double(), P_ref, **tol)
    torch.testing.assert_close(ll.double(), ll_ref, **tol)
    assert torch.equal(post.P, post.P.mT)  # symmetric by construction
    # the update never increases the covariance: P_pred - P_upd is PSD
    eig = torch.linalg.eigvalsh((P.to(dtype) - post.P).double())
    assert eig.min() > -1e-6 * (1 if dtype == torch.float32 else 1e-6)


def test_kalman_update_mask_and_predict():
    gen = torch.Generator().manual_seed(2)
    P = _random_spd(6, (5,), torch.float64, gen)
    x = torch.randn(5, 6, generator=gen, dtype=torch.float64)
    z = torch.randn(5, 4, generator=gen, dtype=torch.float64)
    mask = torch.tensor([True, False, True, False, True])
    z[~mask] = float("nan")
    R = torch.eye(4, dtype=torch.float64) * 0.01
    post, ll = kalman_update(GaussianState(x, P), z, R, mask)
    assert torch.equal(post.x[~mask], x[~mask]) and torch.equal(post.P[~mask], P[~mask])
    assert torch.equal(ll[~mask], torch.zeros(2, dtype=torch.float64))
    assert torch.isfinite(post.x).all() and (ll[mask] != 0).all()
    models = MotionModels.from_settings(dtype=torch.float64)
    pred = kalman_predict(GaussianState(x[:, None].expand(5, 3, 6), P[:, None].expand(5, 3, 6, 6)),
                          models.F, models.Q, models.g * 2.0)
    assert pred.x.shape == (5, 3, 6) and pred.P.shape == (5, 3, 6, 6)
    torch.testing.assert_close(pred.x[2, 1], models.F[1] @ x[2] + 2.0 * models.g[1])
    torch.testing.assert_close(pred.P[2, 1], models.F[1] @ P[2] @ models.F[1].T + models.Q[1])


def test_imm_step_is_mixing_then_kalman_predict_and_update(m64):
    """imm_step's fused kernels against the cycle written with the public Kalman functions."""
    z, targets, _, delta, r = _random_problem(3, 6, torch.float64, seed=8, with_mask=False)
    out = run(z, targets, m64)
    st, k = out[2].state, 4
    log_Pi = m64.log_pi_base()
    res = imm_step(st, z[k], None, targets[k], m64, log_Pi)
    mu = st.log_mu.exp()
    cbar = mu @ log_Pi.exp()
    w = log_Pi.exp()[None] * mu[:, :, None] / cbar[:, None, :]  # [B,i,j]
    x0 = torch.einsum("bij,bik->bjk", w, st.x)
    dx = st.x[:, :, None] - x0[:, None]
    P0 = torch.einsum("bij,bijkl->bjkl", w, st.P[:, :, None] + dx[..., :, None] * dx[..., None, :])
    pred = kalman_predict(GaussianState(x0, P0), m64.F, m64.Q, m64.g * targets[k][..., None])
    post, ll = kalman_update(pred, z[k][:, None], m64.R)
    torch.testing.assert_close(res.x_pred, pred.x)
    torch.testing.assert_close(res.P_pred, pred.P)
    torch.testing.assert_close(res.state.x, post.x)
    torch.testing.assert_close(res.state.P, post.P)
    torch.testing.assert_close(res.log_lik, ll)
    torch.testing.assert_close(res.log_mu_pred, cbar.log())


# --- physics ----------------------------------------------------------------------------

@pytest.mark.parametrize("direction,mode", [(1.0, 1), (-1.0, 2)])
def test_posterior_moves_toward_the_lane_change_direction(direction, mode, m64):
    T = 330  # 13.2 s, crossing the marking at 10 s
    z, _ = lane_change(T, direction=direction, t_cross=10.0, seed=11)
    targets = lane_targets(np.zeros(T))
    out = run(z[:, None], targets[:, None], m64)
    mu = torch.stack([r.log_mu[0].exp() for r in out])  # [T-1,3]; out[k-1] is step k
    k_cross = int(10.0 / settings.DT)
    before = mu[k_cross - 200 : k_cross - 125].mean(0)  # 8 s .. 5 s before: still lane keeping
    near = mu[k_cross - 25 : k_cross].mean(0)  # the last second before the crossing
    other = 3 - mode
    assert before[0] > 0.7
    assert near[mode] > 0.6 and near[mode] > before[mode] + 0.4
    assert near[mode] > 5 * near[other]
    # a straight drive: lane keeping is the most probable mode on average and almost always
    z0, _ = lane_change(T, direction=0.0, seed=12)
    mu0 = torch.stack([r.log_mu[0].exp() for r in run(z0[:, None], targets[:, None], m64)])[25:]
    assert mu0.mean(0)[0] > 0.8
    assert (mu0.argmax(-1) == 0).float().mean() > 0.98


# --- motion models -------------------------------------------------------------------------

def test_motion_models_discretisation(m64):
    dt = settings.DT
    assert m64.F.shape == (3, 6, 6) and m64.Q.shape == (3, 6, 6) and m64.g.shape == (3, 6)
    assert torch.equal(m64.H, torch.eye(4, 6, dtype=torch.float64))
    # the longitudinal model is shared, the LC modes equal each other
    torch.testing.assert_close(m64.F[1], m64.F[2])
    assert not torch.allclose(m64.F[0], m64.F[1])
    # x' = F x + g d*: at rest on the target the lateral state stays there
    x = torch.tensor([0.0, 1.7, 30.0, 0.0, 0.0, 0.0], dtype=torch.float64)
    for j in range(3):
        xn = m64.F[j] @ x + m64.g[j] * 1.7
        torch.testing.assert_close(xn[[1, 3, 5]], x[[1, 3, 5]], rtol=0, atol=1e-14)
    torch.testing.assert_close(m64.F[0, 0, 2], torch.tensor(dt, dtype=torch.float64))
    # Q is symmetric PSD and equals the integral of e^{At} Qc e^{A^T t} (midpoint rule)
    A, b, Qc = continuous_model(settings.OMEGA_LC, settings.DAMPING_LATERAL, settings.TAU_LATERAL,
                                settings.TAU_LONGITUDINAL, settings.SIGMA_JERK_LONGITUDINAL,
                                settings.SIGMA_JERK_LATERAL_LC)
    n = 2000
    ts = (torch.arange(n, dtype=torch.float64) + 0.5) * dt / n
    E = torch.linalg.matrix_exp(A[None] * ts[:, None, None])
    Q_num = (E @ Qc @ E.mT).sum(0) * dt / n
    torch.testing.assert_close(m64.Q[1], Q_num, rtol=1e-6, atol=1e-12)
    assert torch.linalg.eigvalsh(m64.Q).min() > -1e-15
    F, g, _ = discretise(A, b, Qc, dt)
    torch.testing.assert_close(F, torch.linalg.matrix_exp(A * dt))
    # g = int_0^dt e^{As} b ds
    gs = (E @ b).sum(0) * dt / n
    torch.testing.assert_close(g, gs, rtol=1e-6, atol=1e-12)


def test_base_transition_and_initial_probabilities(m64):
    torch.testing.assert_close(m64.pi_base.sum(-1), torch.ones(3, dtype=torch.float64))
    assert m64.pi_base[0, 1] == settings.PI_BASE_LK_TO_LC
    assert m64.pi_base[1, 0] == settings.PI_BASE_LC_TO_LK
    assert m64.pi_base[1, 2] == settings.PI_BASE_LC_TO_LC
    torch.testing.assert_close(m64.log_pi_base().exp(), m64.pi_base)
    torch.testing.assert_close(m64.log_mu_initial().exp(), torch.tensor(settings.MU_INITIAL, dtype=torch.float64))


def test_motion_models_round_trip_through_torch_save(m64):
    buf = io.BytesIO()
    torch.save({"imm": m64.to_dict(), "other": torch.zeros(2)}, buf)
    buf.seek(0)
    loaded = torch.load(buf, weights_only=True)
    back = MotionModels.from_dict(loaded["imm"])
    for k, v in m64.to_dict().items():
        assert torch.equal(getattr(back, k), v), k
    m32 = back.to(torch.float32)
    assert m32.F.dtype == m32.kron_half.dtype == m32.update_consts.R_pad.dtype == torch.float32
    torch.testing.assert_close(m32.kron_half.double(), m64.kron_half, rtol=1e-6, atol=1e-7)
    with pytest.raises(KeyError):
        MotionModels.from_dict({"F": m64.F})
    with pytest.raises(ValueError):
        imm_step(imm_init(torch.zeros(1, 4)), torch.zeros(1, 4), None, torch.zeros(1, 3), m64, m64.log_pi_base())


def test_from_constants_overrides(m64):
    m = MotionModels.from_constants(omega_lc=1.0, dtype=torch.float64)
    assert not torch.allclose(m.F[1], m64.F[1])
    torch.testing.assert_close(m.F[0], m64.F[0])
    with pytest.raises(ValueError):
        MotionModels.from_constants(pi_lk_to_lc=0.6)


def test_bench_returns_timings():
    from sumo_dncimm.imm.timing import time_imm_step

    r = time_imm_step(30, repeats=3)
    assert set(r) == {"B", "us_per_step", "us_per_track", "us_per_vehicle", "cpu_us_per_step"}
    assert r["us_per_step"] > 0 and math.isclose(r["us_per_vehicle"], 3 * r["us_per_track"])
