"""The kinematics derived from positions (features/kinematics.py): the lateral Kalman
filter against calculus and against its own covariance, golden gains by hand, and
offline equal to online bit for bit."""
import numpy as np

from sumo_dncimm import settings
from sumo_dncimm.features.kinematics import (KIN_FRAMES, derive_kinematics_rows, kinematics_step,
                                             lateral_gains, push_speed)

DT = settings.DT


def _steady_covariance():
    """The filter's posterior covariance after convergence, by plain iteration here."""
    dt, q, r = DT, settings.KIN_SIGMA_JERK ** 2, settings.KIN_SIGMA_POSITION ** 2
    F = np.array([[1, dt, dt * dt / 2], [0, 1, dt], [0, 0, 1]])
    Q = q * np.array([[dt**5 / 20, dt**4 / 8, dt**3 / 6], [dt**4 / 8, dt**3 / 3, dt**2 / 2],
                      [dt**3 / 6, dt**2 / 2, dt]])
    P = np.eye(3)
    for _ in range(20000):
        P = F @ P @ F.T + Q
        K = P[:, 0] / (P[0, 0] + r)
        P = (np.eye(3) - np.outer(K, [1, 0, 0])) @ P
    return P, K


def test_first_gain_by_hand():
    """Age 1: P1 = F P0 F^T + Q with P0 = diag(sp^2, sv^2, sa^2), K1 = P1[:, 0] / (P1[0, 0] + sp^2),
    written out element by element."""
    dt = DT
    sp, sv, sa, sj = (settings.KIN_SIGMA_POSITION, settings.KIN_SIGMA_VD0, settings.KIN_SIGMA_AD0,
                      settings.KIN_SIGMA_JERK)
    q = sj * sj
    p00 = sp**2 + dt**2 * sv**2 + (dt**2 / 2) ** 2 * sa**2 + q * dt**5 / 20
    p10 = dt * sv**2 + dt * (dt**2 / 2) * sa**2 + q * dt**4 / 8
    p20 = (dt**2 / 2) * sa**2 + q * dt**3 / 6
    k = np.array([p00, p10, p20]) / (p00 + sp**2)
    np.testing.assert_allclose(lateral_gains()[1], k, rtol=1e-12)


def test_gain_converges_to_the_steady_state():
    _, K = _steady_covariance()
    np.testing.assert_allclose(lateral_gains()[-1], K, rtol=1e-9)


def test_parabola_is_tracked_without_error():
    """A constant lateral acceleration has no jerk: the constant-acceleration filter's
    error decays to zero, so after a few seconds v_d and a_d are the derivatives."""
    t = np.arange(400) * DT
    d = 1.0 + 0.3 * t + 0.5 * 0.2 * t ** 2  # v_d = 0.3 + 0.2 t, a_d = 0.2
    v_s = 30.0 + 1.5 * t  # a_s = 1.5
    kin = derive_kinematics_rows(d, v_s, np.zeros(len(t), np.int64))
    late = t > 8.0
    np.testing.assert_allclose(kin.v_d[late], 0.3 + 0.2 * t[late], atol=1e-6)
    np.testing.assert_allclose(kin.a_d[late], 0.2, atol=1e-5)
    np.testing.assert_allclose(kin.a_s[KIN_FRAMES - 1:], 1.5, atol=1e-9)  # slope of a line
    assert kin.v_d[0] == 0.0 and kin.a_d[0] == 0.0 and kin.a_s[0] == 0.0


def test_noise_is_damped_as_the_covariance_says():
    """White position noise of KIN_SIGMA_POSITION on vehicles holding their lateral
    position: the lateral speed's spread is what the steady-state filter passes of white
    noise (error e' = A e - K n with A = (I - K H) F, so Sigma = A Sigma A^T + sigma^2 K K^T),
    within 10 %, and several times below a 5-frame slope's (sigma / sqrt(sum (t - t_mean)^2))."""
    rng = np.random.default_rng(0)
    n_veh, n_frames = 2000, 400
    sp = settings.KIN_SIGMA_POSITION
    d = 2.0 + rng.normal(0.0, sp, (n_veh, n_frames)).ravel()
    start = np.repeat(np.arange(n_veh) * n_frames, n_frames)
    kin = derive_kinematics_rows(d, np.full(len(d), 30.0), start)
    v = kin.v_d.reshape(n_veh, n_frames)[:, -1]
    _, K = _steady_covariance()
    F = np.array([[1, DT, DT * DT / 2], [0, 1, DT], [0, 0, 1]])
    A = (np.eye(3) - np.outer(K, [1, 0, 0])) @ F
    S = np.zeros((3, 3))
    for _ in range(20000):
        S = A @ S @ A.T + sp * sp * np.outer(K, K)
    assert abs(v.std() / np.sqrt(S[1, 1]) - 1.0) < 0.1
    slope5 = sp / np.sqrt((((np.arange(5) - 2.0) * DT) ** 2).sum())
    assert v.std() < slope5 / 3


def test_offline_equals_online_bit_for_bit():
    """Tracks of different lengths stepped offline (all rows of one age together) and
    online (one vehicle at a time through the same step) give identical numbers."""
    rng = np.random.default_rng(3)
    lengths = [1, 2, 7, 60]
    d = np.concatenate([rng.normal(3.0, 0.5, n).cumsum() * 0.01 for n in lengths])
    v_s = np.concatenate([30 + rng.normal(0, 0.2, n).cumsum() for n in lengths])
    start = np.repeat(np.r_[0, np.cumsum(lengths)[:-1]], lengths)
    offline = derive_kinematics_rows(d, v_s, start)
    row = 0
    for n in lengths:
        x = np.full((1, 3), 9.0)  # whatever a previous vehicle left
        speeds = np.full((1, KIN_FRAMES), 7.0)
        for k in range(n):
            speeds = push_speed(speeds, v_s[row:row + 1])
            x, kin = kinematics_step(x, d[row:row + 1], speeds, np.array([k]))
            assert (kin.v_d[0], kin.a_s[0], kin.a_d[0]) == \
                (offline.v_d[row], offline.a_s[row], offline.a_d[row]), (n, k)
            row += 1
