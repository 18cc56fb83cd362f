"""Per-mode linear motion models of the IMM, discretised exactly.

State ``x = [s, d, v_s, v_d, a_s, a_d]`` in the road frame (s along travel, d lateral,
positive to the driver's left); observation ``z = [s, d, v_s, v_d]``, so
``H = [I_4 | 0]``. Modes, in order: LK, LCL, LCR (``settings.MODES``).

Continuous-time models (``w`` is white noise, ``E[w(t) w(t')] = q delta(t - t')``)::

    longitudinal, all modes (Singer: constant acceleration decaying with TAU_LONGITUDINAL)
        s' = v_s          v_s' = a_s          a_s' = -a_s / tau_s + w_s
    lateral, mode j (the acceleration lags TAU_LATERAL behind a PD command to d*_j)
        d' = v_d          v_d' = a_d          a_d' = (u_j - a_d) / tau_d + w_d,j
        u_j = -k_p,j (d - d*_j) - k_d,j v_d,   k_p,j = omega_j^2,  k_d,j = 2 zeta omega_j

with ``omega_LK = OMEGA_LK`` and ``omega_LCL = omega_LCR = OMEGA_LC``, and lateral
target ``d*_j`` per vehicle: own lane centre (LK), left / right neighbour lane centre
(LCL / LCR). The white-jerk spectral densities are ``q = sigma^2 x 1 s`` from the
SIGMA_JERK_* settings (sigma is the rms jerk averaged over one second); with the decay
the stationary longitudinal acceleration has std ``sigma_s sqrt(tau_s / 2)``.

Written ``dx/dt = A_j x + b_j d*_j + G w``, the exact discretisation over ``dt`` with the
target held constant is::

    expm([[A_j, b_j], [0, 0]] dt) = [[F_j, g_j], [0, 1]]     ->   x' = F_j x + g_j d*_j
    expm([[-A_j, G q_j G^T], [0, A_j^T]] dt) = [[., E12], [0, E22]]   (Van Loan)
                                                  ->   F_j = E22^T,  Q_j = F_j E12

computed in float64 with ``torch.linalg.matrix_exp`` and then cast.

What the default constants mean (settings, section "IMM motion models"): the LK mode
pulls back to the lane centre with a 1/OMEGA_LK = 3.3 s time constant; an LC mode,
critically damped at OMEGA_LC = 0.7 rad/s, moves a vehicle 3.5 m to the next lane
centre with a peak lateral speed of 3.5 OMEGA_LC / e = 0.9 m/s about 1.4 s (1/omega)
after the start and is half-way after 2.4 s (ignoring the TAU_LATERAL lag); the lateral jerk noise of LC (1.0) is
larger than LK's (0.3). The base transition keeps a vehicle in LK with 0.98 per step
(40 ms) and makes an LC mode last 1 / 0.022 steps ~ 1.8 s on average; its stationary
distribution is (0.5, 0.25, 0.25), which only the likelihoods and the calibration move.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import torch
from torch import Tensor

from .. import settings
from .kalman import UpdateConstants

#: state components, in order
STATE = ("s", "d", "v_s", "v_d", "a_s", "a_d")
#: observed components, in order (the first ``N_OBS`` state components)
OBS = ("s", "d", "v_s", "v_d")
N_STATE = 6
N_OBS = 4
#: the modes, in order (``settings.MODES`` must agree)
MODES = ("LK", "LCL", "LCR")
N_MODES = len(MODES)

# indices into the state
_S, _D, _VS, _VD, _AS, _AD = range(6)

#: the tensors that define a model bank (what to_dict saves)
_SAVED = ("F", "Q", "g", "H", "R", "pi_base", "mu0", "P0_diag", "dt")


def continuous_model(
    omega: float,
    zeta: float,
    tau_lateral: float,
    tau_longitudinal: float,
    sigma_jerk_longitudinal: float,
    sigma_jerk_lateral: float,
) -> tuple[Tensor, Tensor, Tensor]:
    """Continuous-time ``(A [6,6], b [6], Qc [6,6])`` of one mode, float64.

    ``dx/dt = A x + b d* + w`` with ``E[w w^T] = Qc delta``; ``b d*`` is the pull to the
    lateral target ``d*``: ``b[a_d] = k_p / tau_lateral``.
    """
    kp = omega * omega
    kd = 2.0 * zeta * omega
    A = torch.zeros(6, 6, dtype=torch.float64)
    A[_S, _VS] = 1.0
    A[_D, _VD] = 1.0
    A[_VS, _AS] = 1.0
    A[_VD, _AD] = 1.0
    A[_AS, _AS] = -1.0 / tau_longitudinal
    A[_AD, _D] = -kp / tau_lateral
    A[_AD, _VD] = -kd / tau_lateral
    A[_AD, _AD] = -1.0 / tau_lateral
    b = torch.zeros(6, dtype=torch.float64)
    b[_AD] = kp / tau_lateral
    Qc = torch.zeros(6, 6, dtype=torch.float64)
    Qc[_AS, _AS] = sigma_jerk_longitudinal**2
    Qc[_AD, _AD] = sigma_jerk_lateral**2
    return A, b, Qc


def discretise(A: Tensor, b: Tensor, Qc: Tensor, dt: float) -> tuple[Tensor, Tensor, Tensor]:
    """Exact zero-order-hold discretisation ``(F [n,n], g [n], Q [n,n])``, float64.

    ``expm([[A, b], [0, 0]] dt) = [[F, g], [0, 1]]`` and, by Van Loan,
    ``expm([[-A, Qc], [0, A^T]] dt) = [[., E12], [0, E22]]``, ``F = E22^T``,
    ``Q = F E12 = int_0^dt e^{A t} Qc e^{A^T t} dt`` (symmetrised).
    """
    A, b, Qc = A.double(), b.double(), Qc.double()
    n = A.shape[-1]
    aug = torch.zeros(n + 1, n + 1, dtype=torch.float64)
    aug[:n, :n] = A
    aug[:n, n] = b
    E = torch.linalg.matrix_exp(aug * dt)
    F, g = E[:n, :n], E[:n, n]
    vl = torch.zeros(2 * n, 2 * n, dtype=torch.float64)
    vl[:n, :n] = -A
    vl[:n, n:] = Qc
    vl[n:, n:] = A.T
    V = torch.linalg.matrix_exp(vl * dt)
    F_vl = V[n:, n:].T
    Q = F_vl @ V[:n, n:]
    Q = 0.5 * (Q + Q.T)
    return F.clone(), g.clone(), Q


def base_transition(p_lk_to_lc: float, p_lc_to_lk: float, p_lc_to_lc: float) -> Tensor:
    """Base transition matrix ``Pi [3,3]``, float64, ``Pi[i,j] = P(mode j at t | mode i at t-1)``.

    ::

        LK : [1 - 2 p_lk_lc,  p_lk_lc,               p_lk_lc              ]
        LCL: [p_lc_lk,        1 - p_lc_lk - p_lc_lc, p_lc_lc              ]
        LCR: [p_lc_lk,        p_lc_lc,               1 - p_lc_lk - p_lc_lc]
    """
    a, c, e = p_lk_to_lc, p_lc_to_lk, p_lc_to_lc
    pi = torch.tensor(
        [[1.0 - 2.0 * a, a, a], [c, 1.0 - c - e, e], [c, e, 1.0 - c - e]], dtype=torch.float64
    )
    if (pi <= 0).any() or (pi >= 1).any():
        raise ValueError(f"base transition probabilities out of (0, 1): {pi.tolist()}")
    return pi


def _kron_half(F: Tensor) -> Tensor:
    """``0.5 (F kron F)`` [M,36,36]: ``vec(F P F^T) = (F kron F) vec(P)`` (row-major vec)."""
    M, n, _ = F.shape
    return 0.5 * (F[:, :, None, :, None] * F[:, None, :, None, :]).reshape(M, n * n, n * n)


@dataclass(frozen=True)
class MotionModels:
    """A bank of ``M`` linear-Gaussian motion models sharing one observation model.

    Prediction of mode ``j``: ``x' = F_j x + g_j d*_j``, ``P' = F_j P F_j^T + Q_j``;
    observation ``z = H x + v``, ``v ~ N(0, R)`` with ``H = [I_4 | 0]``.

    Fields (all tensors of one dtype and device):
        F [M,6,6], Q [M,6,6], g [M,6]: per-mode transition, process noise, target gain.
        H [4,6], R [4,4]: observation matrix (must be ``[I | 0]``) and noise.
        pi_base [M,M]: base transition, rows sum to 1, ``Pi[i,j] = P(j at t | i at t-1)``.
        mu0 [M]: mode probabilities of a newly tracked vehicle.
        P0_diag [6]: initial state variances (measured components: R's diagonal;
            accelerations: the stationary variance of a lag driven by the jerk noise).
        dt []: the step [s].

    Derived constants (not saved; recomputed by the constructor) that let
    :func:`sumo_dncimm.imm.imm_step` predict every covariance of a mode with one GEMM:
    ``kron_half [M,36,36] = 0.5 (F kron F)`` and ``Q_half [M,36,1] = 0.5 vec(Q)``, so
    ``T = kron_half vec(P) + Q_half`` and ``F P F^T + Q = T + T^T`` (symmetric by construction);
    ``update_consts``, the constants of the Kalman update for this ``R`` (kalman.py).
    """

    F: Tensor
    Q: Tensor
    g: Tensor
    H: Tensor
    R: Tensor
    pi_base: Tensor
    mu0: Tensor
    P0_diag: Tensor
    dt: Tensor
    kron_half: Tensor = field(init=False, repr=False, compare=False)
    Q_half: Tensor = field(init=False, repr=False, compare=False)
    update_consts: UpdateConstants = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        M, n, _ = self.F.shape
        m = self.H.shape[0]
        ref = self.F
        for f in _SAVED:
            t = getattr(self, f)
            if not isinstance(t, Tensor):
                raise TypeError(f"MotionModels.{f} must be a tensor")
            if t.dtype != ref.dtype or t.device != ref.device:
                raise ValueError(f"MotionModels.{f}: {t.dtype}/{t.device}, F is {ref.dtype}/{ref.device}")
        shapes = {
            "F": (M, n, n), "Q": (M, n, n), "g": (M, n), "H": (m, n), "R": (m, m),
            "pi_base": (M, M), "mu0": (M,), "P0_diag": (n,), "dt": (),
        }
        for f, shp in shapes.items():
            if tuple(getattr(self, f).shape) != shp:
                raise ValueError(f"MotionModels.{f} has shape {tuple(getattr(self, f).shape)}, expected {shp}")
        eye = torch.eye(m, n, dtype=ref.dtype, device=ref.device)
        if not torch.equal(self.H, eye):
            raise ValueError("MotionModels.H must be [I | 0]: the filter exploits that structure")
        F64 = self.F.double()
        object.__setattr__(self, "kron_half", _kron_half(F64).to(ref.dtype))
        object.__setattr__(self, "Q_half", (0.5 * self.Q.double()).reshape(M, n * n, 1).to(ref.dtype))
        object.__setattr__(self, "update_consts", UpdateConstants.build(self.R, n))

    # --- construction ------------------------------------------------------------
    @classmethod
    def from_constants(
        cls,
        *,
        dt: float | None = None,
        tau_longitudinal: float | None = None,
        sigma_jerk_longitudinal: float | None = None,
        tau_lateral: float | None = None,
        omega_lk: float | None = None,
        omega_lc: float | None = None,
        damping_lateral: float | None = None,
        sigma_jerk_lateral_lk: float | None = None,
        sigma_jerk_lateral_lc: float | None = None,
        sigma_obs: tuple[float, float, float, float] | None = None,
        pi_lk_to_lc: float | None = None,
        pi_lc_to_lk: float | None = None,
        pi_lc_to_lc: float | None = None,
        mu_initial: tuple[float, ...] | None = None,
        dtype: torch.dtype = torch.float32,
        device: torch.device | str | None = None,
    ) -> "MotionModels":
        """Build the LK / LCL / LCR bank from physical constants; each one left None is
        read from ``settings`` (at call time): DT, TAU_LONGITUDINAL, ..., MU_INITIAL."""
        if tuple(settings.MODES) != MODES:
            raise ValueError(f"settings.MODES is {settings.MODES}; the models are built for {MODES}")
        S = settings
        dt = S.DT if dt is None else dt
        tau_longitudinal = S.TAU_LONGITUDINAL if tau_longitudinal is None else tau_longitudinal
        sigma_jerk_longitudinal = S.SIGMA_JERK_LONGITUDINAL if sigma_jerk_longitudinal is None else sigma_jerk_longitudinal
        tau_lateral = S.TAU_LATERAL if tau_lateral is None else tau_lateral
        omega_lk = S.OMEGA_LK if omega_lk is None else omega_lk
        omega_lc = S.OMEGA_LC if omega_lc is None else omega_lc
        damping_lateral = S.DAMPING_LATERAL if damping_lateral is None else damping_lateral
        sigma_jerk_lateral_lk = S.SIGMA_JERK_LATERAL_LK if sigma_jerk_lateral_lk is None else sigma_jerk_lateral_lk
        sigma_jerk_lateral_lc = S.SIGMA_JERK_LATERAL_LC if sigma_jerk_lateral_lc is None else sigma_jerk_lateral_lc
        if sigma_obs is None:
            sigma_obs = (S.SIGMA_S, S.SIGMA_D, S.SIGMA_VS, S.SIGMA_VD)
        pi_lk_to_lc = S.PI_BASE_LK_TO_LC if pi_lk_to_lc is None else pi_lk_to_lc
        pi_lc_to_lk = S.PI_BASE_LC_TO_LK if pi_lc_to_lk is None else pi_lc_to_lk
        pi_lc_to_lc = S.PI_BASE_LC_TO_LC if pi_lc_to_lc is None else pi_lc_to_lc
        mu_initial = S.MU_INITIAL if mu_initial is None else mu_initial
        per_mode = (
            (omega_lk, sigma_jerk_lateral_lk),  # LK
            (omega_lc, sigma_jerk_lateral_lc),  # LCL
            (omega_lc, sigma_jerk_lateral_lc),  # LCR
        )
        Fs, gs, Qs = [], [], []
        for omega, sig_lat in per_mode:
            A, b, Qc = continuous_model(
                omega, damping_lateral, tau_lateral, tau_longitudinal, sigma_jerk_longitudinal, sig_lat
            )
            F, g, Q = discretise(A, b, Qc, dt)
            Fs.append(F), gs.append(g), Qs.append(Q)
        r = torch.tensor(sigma_obs, dtype=torch.float64) ** 2
        P0 = initial_variances(
            sigma_obs, tau_longitudinal, sigma_jerk_longitudinal, tau_lateral, sigma_jerk_lateral_lc
        )
        mu0 = torch.tensor(mu_initial, dtype=torch.float64)
        if mu0.shape != (N_MODES,) or (mu0 <= 0).any() or abs(float(mu0.sum()) - 1.0) > 1e-9:
            raise ValueError(f"mu_initial must be 3 positive probabilities summing to 1: {mu_initial}")
        t = dict(
            F=torch.stack(Fs), Q=torch.stack(Qs), g=torch.stack(gs),
            H=torch.eye(N_OBS, N_STATE, dtype=torch.float64), R=torch.diag(r),
            pi_base=base_transition(pi_lk_to_lc, pi_lc_to_lk, pi_lc_to_lc), mu0=mu0,
            P0_diag=P0, dt=torch.tensor(float(dt), dtype=torch.float64),
        )
        return cls(**{k: v.to(dtype=dtype, device=device) for k, v in t.items()})

    @classmethod
    def from_settings(
        cls, dt: float | None = None, dtype: torch.dtype = torch.float32,
        device: torch.device | str | None = None,
    ) -> "MotionModels":
        """The bank defined by ``settings`` (section "IMM motion models")."""
        return cls.from_constants(dt=dt, dtype=dtype, device=device)

    # --- conversion --------------------------------------------------------------
    def to(self, dtype: torch.dtype | None = None, device: torch.device | str | None = None) -> "MotionModels":
        """Same models in another dtype / on another device (derived constants recomputed)."""
        return MotionModels(**{f: getattr(self, f).to(dtype=dtype, device=device) for f in _SAVED})

    @property
    def dtype(self) -> torch.dtype:
        return self.F.dtype

    @property
    def device(self) -> torch.device:
        return self.F.device

    @property
    def n_modes(self) -> int:
        return self.F.shape[0]

    def to_dict(self) -> dict[str, Tensor]:
        """Plain tensors (detached, contiguous, CPU), loadable with ``torch.load(weights_only=True)``."""
        return {f: getattr(self, f).detach().cpu().contiguous().clone() for f in _SAVED}

    @classmethod
    def from_dict(
        cls, d: dict[str, Tensor], dtype: torch.dtype | None = None, device: torch.device | str | None = None
    ) -> "MotionModels":
        """Inverse of :meth:`to_dict` (extra keys are ignored; missing ones raise)."""
        missing = [f for f in _SAVED if f not in d]
        if missing:
            raise KeyError(f"MotionModels.from_dict: missing {missing}")
        dtype = dtype or d["F"].dtype
        return cls(**{f: torch.as_tensor(d[f]).to(dtype=dtype, device=device) for f in _SAVED})

    # --- the lateral half ----------------------------------------------------------
    LATERAL_STATE = (1, 3, 5)  # d, v_d, a_d in [s, d, v_s, v_d, a_s, a_d]
    LATERAL_OBS = (1, 3)  # d, v_d in [s, d, v_s, v_d]

    def longitudinal_shared(self, tol: float = 1e-9) -> bool:
        """True when the longitudinal motion is one model for all modes and decoupled from
        the lateral one (F, Q, R, P0 block-diagonal; the targets act laterally only).

        Then the longitudinal part of every mode's estimate is the same, its likelihood
        factor is common to all modes and cancels in the posterior: the mode posterior of
        the six-state IMM equals that of its lateral half (:meth:`lateral`)."""
        lat = list(self.LATERAL_STATE)
        lon = [i for i in range(self.F.shape[1]) if i not in lat]
        F, Q = self.F.double(), self.Q.double()
        cross = max(float(F[:, lat][:, :, lon].abs().max()), float(F[:, lon][:, :, lat].abs().max()),
                    float(Q[:, lat][:, :, lon].abs().max()))
        same = max(float((F[:, lon][:, :, lon] - F[:1, lon][:, :, lon]).abs().max()),
                   float((Q[:, lon][:, :, lon] - Q[:1, lon][:, :, lon]).abs().max()))
        obs_lat = list(self.LATERAL_OBS)
        obs_lon = [i for i in range(self.R.shape[0]) if i not in obs_lat]
        r_cross = float(self.R.double()[obs_lat][:, obs_lon].abs().max())
        g_lon = float(self.g.double()[:, lon].abs().max())
        scale = max(float(F.abs().max()), float(Q.abs().max()), 1.0)
        return max(cross, same, r_cross, g_lon) <= tol * scale

    def lateral(self) -> "MotionModels":
        """The lateral half: state [d, v_d, a_d], observation [d, v_d] (see
        :meth:`longitudinal_shared` for when it gives the same mode posterior)."""
        lat, obs = list(self.LATERAL_STATE), list(self.LATERAL_OBS)
        return MotionModels(F=self.F[:, lat][:, :, lat].contiguous(), Q=self.Q[:, lat][:, :, lat].contiguous(),
                            g=self.g[:, lat].contiguous(), H=torch.eye(len(obs), len(lat), dtype=self.F.dtype,
                                                                        device=self.F.device),
                            R=self.R[obs][:, obs].contiguous(), pi_base=self.pi_base, mu0=self.mu0,
                            P0_diag=self.P0_diag[lat].contiguous(), dt=self.dt)

    # --- mode probabilities ------------------------------------------------------
    def log_pi_base(self) -> Tensor:
        """``log Pi_base`` [M,M] (rows renormalised in log space)."""
        return torch.log_softmax(torch.log(self.pi_base), dim=-1)

    def log_mu_initial(self) -> Tensor:
        """``log mu_0`` [M] (renormalised in log space)."""
        return torch.log_softmax(torch.log(self.mu0), dim=-1)


def initial_variances(
    sigma_obs: tuple[float, float, float, float],
    tau_longitudinal: float,
    sigma_jerk_longitudinal: float,
    tau_lateral: float,
    sigma_jerk_lateral: float,
) -> Tensor:
    """Initial state variances ``P0_diag [6]``, float64: the measurement variances for
    ``[s, d, v_s, v_d]``, and for ``a_s``, ``a_d`` the stationary variance ``sigma^2 tau / 2``
    of a first-order lag ``tau`` driven by white jerk of density ``sigma^2``."""
    return torch.tensor(
        [s * s for s in sigma_obs]
        + [sigma_jerk_longitudinal**2 * tau_longitudinal / 2.0, sigma_jerk_lateral**2 * tau_lateral / 2.0],
        dtype=torch.float64,
    )


def default_P0_diag(dtype: torch.dtype = torch.float32, device: torch.device | str | None = None) -> Tensor:
    """``P0_diag [6]`` from settings (as in :meth:`MotionModels.from_settings`)."""
    return initial_variances(
        (settings.SIGMA_S, settings.SIGMA_D, settings.SIGMA_VS, settings.SIGMA_VD),
        settings.TAU_LONGITUDINAL, settings.SIGMA_JERK_LONGITUDINAL,
        settings.TAU_LATERAL, settings.SIGMA_JERK_LATERAL_LC,
    ).to(dtype=dtype, device=device)
