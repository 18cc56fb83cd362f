"""Interacting Multiple Model filter (Mazor et al. 1998), batched and in log space.

One IMM cycle for ``B`` independent tracks with ``M`` modes (all modes in one tensor
dimension; no Python loop over modes or tracks)::

    mixing        log mu_bar_j = logsumexp_i (log Pi_ij + log mu_i)          (= log (Pi^T mu)_j)
                  w_ij = exp(log Pi_ij + log mu_i - log mu_bar_j)             (sum_i w_ij = 1)
                  x0_j = sum_i w_ij x_i
                  P0_j = sum_i w_ij (P_i + (x_i - x0_j)(x_i - x0_j)^T)
    predict       x_j- = F_j x0_j + g_j d*_j,   P_j- = F_j P0_j F_j^T + Q_j
    update        (x_j, P_j, log L_j) = Kalman update of (x_j-, P_j-) with z     (kalman.py)
    posterior     log mu_j = log_softmax_j (log mu_bar_j + log L_j + c_j)      (c: calibration)
    combination   x = sum_j mu_j x_j,   P = sum_j mu_j (P_j + (x_j - x)(x_j - x)^T)

Calibration (DNC-IMM): ``log Pi = log_softmax_row(log Pi_base + beta Delta)`` and
``c = clip(alpha (r - mean r), -clip, clip)`` (:func:`calibrate_transition`,
:func:`likelihood_correction`).

Layout. The API is batch-first (``x [B,M,6]``, ``P [B,M,6,6]``), but :func:`imm_step`
computes in a batch-last layout (``[M,6,B]``, ``[M,6,6,B]``) so that every small-matrix
product is either an element-wise operation vectorised over the batch or one GEMM per
mode (the covariance prediction ``vec(F P F^T) = (F kron F) vec(P)``). The tensors it
returns are batch-first *views* of batch-last storage (so their strides are not the
default ones); passing them back into the next step costs no copy.
"""
from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import Tensor

from .. import settings
from .kalman import update_batch_last
from .motion import MotionModels, default_P0_diag


@dataclass(frozen=True)
class IMMState:
    """Per-mode estimates of ``B`` tracks: ``x [B,M,6]``, ``P [B,M,6,6]``, ``log_mu [B,M]``."""

    x: Tensor
    P: Tensor
    log_mu: Tensor

    @property
    def batch_size(self) -> int:
        return self.x.shape[0]

    def index(self, idx) -> "IMMState":
        """The tracks ``idx`` (an index, slice, bool mask or long tensor over B)."""
        return IMMState(self.x[idx], self.P[idx], self.log_mu[idx])

    @staticmethod
    def cat(states: "list[IMMState]") -> "IMMState":
        """The tracks of several states, in order (e.g. the live ones and the new ones)."""
        return IMMState(
            torch.cat([s.x for s in states]), torch.cat([s.P for s in states]), torch.cat([s.log_mu for s in states])
        )


@dataclass(frozen=True)
class IMMStepResult:
    """Output of :func:`imm_step`.

    Fields:
        state: the new :class:`IMMState` (per-mode posteriors, ``log_mu`` as below).
        log_mu_pred: ``[B,M]`` predicted mode log-probabilities ``log (Pi^T mu_{t-1})``.
        log_lik: ``[B,M]`` raw mode log-likelihoods ``log N(z; H x_j-, S_j)`` (0 where no measurement).
        log_mu: ``[B,M]`` posterior ``log_softmax(log_mu_pred + log_lik + correction)``.
        x: ``[B,6]``, P: ``[B,6,6]`` combined (moment-matched) estimate (None when not asked for).
        x_pred: ``[B,M,6]``, P_pred: ``[B,M,6,6]`` per-mode predictions (before the update).
    """

    state: IMMState
    log_mu_pred: Tensor
    log_lik: Tensor
    log_mu: Tensor
    x: Tensor | None
    P: Tensor | None
    x_pred: Tensor
    P_pred: Tensor


def imm_init(
    z: Tensor, log_mu0: Tensor | None = None, P0_diag: Tensor | None = None
) -> IMMState:
    """All modes start at ``x = [z, 0, 0]``, ``P = diag(P0_diag)``, ``log_mu = log_mu0``.

    Args:
        z: ``[B,4]`` first measurement ``[s, d, v_s, v_d]``.
        log_mu0: ``[M]`` or ``[B,M]`` initial mode log-probabilities; None: ``log MU_INITIAL``.
        P0_diag: ``[6]`` or ``[B,6]`` initial variances; None: from settings
            (:func:`sumo_dncimm.imm.motion.default_P0_diag`).
    Pass ``models.log_mu_initial()`` and ``models.P0_diag`` to use a loaded model's values.
    """
    B = z.shape[0]
    kw = dict(dtype=z.dtype, device=z.device)
    if log_mu0 is None:
        log_mu0 = torch.log_softmax(torch.log(torch.tensor(settings.MU_INITIAL, **kw)), -1)
    if P0_diag is None:
        P0_diag = default_P0_diag(**kw)
    log_mu0 = log_mu0.to(**kw)
    P0_diag = P0_diag.to(**kw)
    M = log_mu0.shape[-1]
    n = P0_diag.shape[-1]
    x = torch.cat([z, z.new_zeros(B, n - z.shape[-1])], dim=-1)
    P = torch.diag_embed(P0_diag.expand(B, n))
    # stored batch-last (as imm_step stores its output), returned as batch-first views
    x_bl = x.T.unsqueeze(0).expand(M, n, B).contiguous()
    P_bl = P.permute(1, 2, 0).unsqueeze(0).expand(M, n, n, B).contiguous()
    lm_bl = log_mu0.expand(B, M).T.contiguous()
    return IMMState(x_bl.permute(2, 0, 1), P_bl.permute(3, 0, 1, 2), lm_bl.T)


def calibrate_transition(
    log_pi_base: Tensor, delta: Tensor | None = None, beta: float | None = None
) -> Tensor:
    """``log Pi = log_softmax_row(log Pi_base + beta Delta)``.

    Args:
        log_pi_base: ``[M,M]``.
        delta: ``[B,M,M]`` or None (then the base, renormalised: ``[M,M]``).
        beta: None = ``settings.BETA_TRANS``.
    Returns:
        ``[B,M,M]`` (or ``[M,M]``), each row a log-probability vector over the new mode.
    """
    if delta is None:
        return torch.log_softmax(log_pi_base, dim=-1)
    beta = settings.BETA_TRANS if beta is None else beta
    return torch.log_softmax(log_pi_base + beta * delta, dim=-1)


def likelihood_correction(r: Tensor, alpha: float | None = None, clip: float | None = None) -> Tensor:
    """``clip(alpha r', -clip, clip)`` with ``r' = r - mean_j r_j``; ``r [B,M]`` -> ``[B,M]``.

    ``alpha`` / ``clip`` None: ``settings.ALPHA_LIKE`` / ``settings.LIKELIHOOD_CLIP``.
    """
    alpha = settings.ALPHA_LIKE if alpha is None else alpha
    clip = settings.LIKELIHOOD_CLIP if clip is None else clip
    rc = r - r.mean(dim=-1, keepdim=True)
    return torch.clamp(alpha * rc, -clip, clip)


def calibrate_likelihood(
    log_lik: Tensor, r: Tensor | None = None, alpha: float | None = None, clip: float | None = None
) -> Tensor:
    """``log L~_j = log L_j + clip(alpha r'_j, -clip, clip)``; ``[B,M]`` -> ``[B,M]`` (r None: unchanged)."""
    if r is None:
        return log_lik
    return log_lik + likelihood_correction(r, alpha, clip)


def imm_step(
    state: IMMState,
    z: Tensor,
    mask: Tensor | None,
    targets: Tensor,
    models: MotionModels,
    log_Pi: Tensor,
    lik_correction: Tensor | None = None,
    combine: bool = True,
) -> IMMStepResult:
    """One IMM cycle (see the module docstring for the equations).

    Args:
        state: ``x [B,M,6]``, ``P [B,M,6,6]``, ``log_mu [B,M]`` at ``t-1``.
        z: ``[B,4]`` measurement ``[s, d, v_s, v_d]`` at ``t`` (any value where masked, NaN too).
        mask: ``[B]`` bool, False where there is no measurement; None = all measured.
        targets: ``[B,M]`` lateral target ``d*_j`` of each mode [m].
        models: the motion models, in the dtype/device of ``z``.
        log_Pi: ``[M,M]`` or ``[B,M,M]`` log transition, ``log Pi[i,j] = log P(j at t | i at t-1)``.
        lik_correction: ``[B,M]`` added to the log-likelihoods in the posterior, or None.
        combine: compute the combined estimate ``x``, ``P`` (else they are None; the
            per-mode state and the posterior do not depend on it).

    Returns:
        :class:`IMMStepResult`.
    """
    if models.dtype != z.dtype or models.device != z.device:
        raise ValueError(
            f"models are {models.dtype}/{models.device}, z is {z.dtype}/{z.device}: use models.to(...) once"
        )
    B, M, n = state.x.shape
    # --- batch-last views: x [M,n,B], P [M,n,n,B], log_mu [M,B] ------------------------
    # (.contiguous() is free for the views this function returns; it matters because
    # element-wise results inherit their inputs' memory layout)
    x = state.x.permute(1, 2, 0).contiguous()
    P = state.P.permute(1, 2, 3, 0).contiguous()
    log_mu = state.log_mu.transpose(0, 1).contiguous()
    lp = log_Pi.unsqueeze(-1) if log_Pi.dim() == 2 else log_Pi.permute(1, 2, 0).contiguous()  # [M,M,1|B]
    zt = z.transpose(0, 1).contiguous()  # [4,B]

    # --- mixing (log-sum-exp over the previous mode i, max-shifted) ---------------------
    a = lp + log_mu.unsqueeze(1)  # [i,j,B]: log Pi_ij + log mu_i
    a_max = a.amax(0)  # [j,B]
    e = torch.exp(a - a_max)
    e_sum = e.sum(0)
    log_mu_pred = torch.log(e_sum) + a_max  # [j,B]: log sum_i Pi_ij mu_i
    w = (e / e_sum).unsqueeze(2)  # [i,j,1,B]: mixing weights, sum_i w_ij = 1
    # means relative to mode 0's: in float32 a position s of km has an ulp of ~0.2 mm, and
    # sum_i w_ij x_i would give modes that agree on s different values (differing
    # likelihoods) where x_ref + sum_i w_ij (x_i - x_ref) keeps them equal
    x_ref = x.narrow(0, 0, 1)  # [1,n,B]
    xr = (x - x_ref).unsqueeze(1)  # [i,1,n,B]
    x0r = (w * xr).sum(0)  # [j,n,B]
    dx = xr - x0r  # [i,j,n,B]: x_i - x0_j
    x0 = x0r + x_ref
    P0 = torch.addcmul(w.unsqueeze(2) * P.unsqueeze(1), (w * dx).unsqueeze(3), dx.unsqueeze(2)).sum(0)

    # --- prediction: one GEMM per mode for all tracks ------------------------------------
    offset = models.g.unsqueeze(-1) * targets.transpose(0, 1).contiguous().unsqueeze(1)  # [M,n,B]
    x_pred = torch.baddbmm(offset, models.F, x0)
    T = torch.baddbmm(models.Q_half, models.kron_half, P0.reshape(M, n * n, B)).view(M, n, n, B)
    P_pred = T + T.transpose(1, 2)

    # --- update (all modes at once) ----------------------------------------------------
    x_upd, P_upd, log_lik = update_batch_last(x_pred, P_pred, zt, models.R, mask, models.update_consts)

    # --- posterior ---------------------------------------------------------------------
    s = log_mu_pred + log_lik
    if lik_correction is not None:
        s = s + lik_correction.transpose(0, 1).contiguous()
    log_mu_post = torch.log_softmax(s, dim=0)  # [M,B]

    # --- combination -------------------------------------------------------------------
    xc = Pc = None
    if combine:
        mu = torch.exp(log_mu_post).unsqueeze(1)  # [M,1,B]
        xc = (mu * x_upd).sum(0)  # [n,B]
        dxc = x_upd - xc  # [M,n,B]
        Pc = (mu.unsqueeze(1) * torch.addcmul(P_upd, dxc.unsqueeze(2), dxc.unsqueeze(1))).sum(0)

    # --- back to batch-first views -----------------------------------------------------
    log_mu_post_b = log_mu_post.transpose(0, 1)
    return IMMStepResult(
        state=IMMState(x_upd.permute(2, 0, 1), P_upd.permute(3, 0, 1, 2), log_mu_post_b),
        log_mu_pred=log_mu_pred.transpose(0, 1),
        log_lik=log_lik.transpose(0, 1),
        log_mu=log_mu_post_b,
        x=None if xc is None else xc.transpose(0, 1),
        P=None if Pc is None else Pc.permute(2, 0, 1),
        x_pred=x_pred.permute(2, 0, 1),
        P_pred=P_pred.permute(3, 0, 1, 2),
    )
