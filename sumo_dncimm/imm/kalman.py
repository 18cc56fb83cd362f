"""Linear Kalman filter: Gaussian state, prediction, and the update for ``H = [I_m | 0]``.

Batched over any leading dimensions, differentiable (no in-place ops), float32/float64.

Update. Split the state into its measured part ``z`` (the first ``m`` components) and
the rest ``a``. With ``S = P_zz + R = L L^T`` (Cholesky), forward substitution gives::

    V = L^-1 R,   W = L^-1 P_za,   u = L^-1 nu,   nu = z_meas - x_z

and then, exactly (K = P H^T S^-1 the gain)::

    x+_z = z_meas - V^T u                        (= x_z + K_z nu)
    x+_a = x_a + W^T u                           (= x_a + K_a nu)
    P+_zz = R - V^T V                            (= P_zz - P_zz S^-1 P_zz)
    P+_za = V^T W                                (= P_za - P_zz S^-1 P_za)
    P+_aa = P_aa - W^T W                         (= P_aa - P_az S^-1 P_za)
    log N(nu; 0, S) = -1/2 |u|^2 - sum_k log L_kk - m/2 log(2 pi)

This is the Joseph-form result ``(I - K H) P (I - K H)^T + K R K^T`` for the optimal
gain, written so that the measured block is ``R`` minus a small term when the prior is
much wider than the measurement (``V^T V ~ R S^-1 R``), where the textbook
``P - K S K^T`` (and ``(I - K H) P``) cancel catastrophically and lose positive
definiteness in float32. Every block is symmetric by construction (``P+`` is
bit-symmetric when ``P`` is), and ``P - P+ = K S K^T`` is PSD (in exact arithmetic).
No inverse is formed.

The 4x4 Cholesky factorisation and the forward substitution are written out as
element-wise operations vectorised over the batch (:func:`update_batch_last`): on CPU,
``torch.linalg.cholesky_ex`` and ``solve_triangular`` make one LAPACK call per 4x4
system; for 3 modes x B tracks they alone took 0.10 / 2.5 ms at B = 120 / 3000 (one
thread, the development machine), against 0.12 / 1.9 ms for the whole unrolled update.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import torch
from torch import Tensor


@dataclass(frozen=True)
class GaussianState:
    """``N(x, P)`` for a batch: ``x [..., n]``, ``P [..., n, n]``."""

    x: Tensor
    P: Tensor

    @property
    def batch_shape(self) -> torch.Size:
        return self.x.shape[:-1]


def kalman_predict(
    state: GaussianState, F: Tensor, Q: Tensor, offset: Tensor | None = None
) -> GaussianState:
    """Prediction ``x' = F x + offset``, ``P' = sym(F P F^T + Q)``, ``sym(A) = (A + A^T) / 2``.

    Args:
        state: ``x [..., n]``, ``P [..., n, n]``.
        F: ``[..., n, n]`` broadcastable against the state's batch.
        Q: ``[..., n, n]`` broadcastable.
        offset: ``[..., n]`` broadcastable, the affine term (e.g. ``g_j d*_j``), or None.
    """
    x = (F @ state.x.unsqueeze(-1)).squeeze(-1)
    if offset is not None:
        x = x + offset
    P = F @ state.P @ F.transpose(-1, -2) + Q
    return GaussianState(x, 0.5 * (P + P.transpose(-1, -2)))


@dataclass(frozen=True)
class UpdateConstants:
    """Constants of :func:`update_batch_last` for one ``R [m,m]`` and state size ``n``.

    Fields: ``neg_R [m,m,1]``; ``R_aug [m, n+m+1, 1]`` (``[R | 0]``); ``R_pad [n,n,1]``
    (R in the measured block, 0 elsewhere); ``measured [n,n,1]`` bool (row or column
    measured); ``eye_aug [m, n+m+1, 1]`` (``[I | 0]``: the augmented rows of a track
    without measurement); ``log_norm = -m/2 log(2 pi)``; ``zero``.
    """

    neg_R: Tensor
    R_aug: Tensor
    R_pad: Tensor
    measured: Tensor
    eye_aug: Tensor
    log_norm: Tensor
    zero: Tensor

    @classmethod
    def build(cls, R: Tensor, n: int) -> "UpdateConstants":
        m = R.shape[-1]
        kw = dict(dtype=R.dtype, device=R.device)
        R_pad = torch.zeros(n, n, **kw)
        R_pad[:m, :m] = R
        R_aug = torch.zeros(m, n + m + 1, **kw)
        R_aug[:, :m] = R
        idx = torch.arange(n, device=R.device)
        measured = (idx[:, None] < m) | (idx[None, :] < m)
        return cls(
            neg_R=(-R).unsqueeze(-1),
            R_aug=R_aug.unsqueeze(-1),
            R_pad=R_pad.unsqueeze(-1),
            measured=measured.unsqueeze(-1),
            eye_aug=torch.eye(m, n + m + 1, **kw).unsqueeze(-1),
            log_norm=torch.tensor(-0.5 * m * math.log(2.0 * math.pi), **kw),
            zero=torch.zeros((), **kw),
        )


def update_batch_last(
    x: Tensor,
    P: Tensor,
    z: Tensor,
    R: Tensor,
    mask: Tensor | None = None,
    consts: UpdateConstants | None = None,
) -> tuple[Tensor, Tensor, Tensor]:
    """Kalman update for ``H = [I_m | 0]`` on batch-last tensors (the kernel of :func:`kalman_update`).

    Args:
        x: ``[L, n, N]`` predicted means (L: e.g. the modes; N: the batch, last).
        P: ``[L, n, n, N]`` predicted covariances, symmetric.
        z: ``[m, N]`` or ``[L, m, N]`` measurements (anything, NaN too, where masked).
        R: ``[m, m]`` measurement noise, symmetric positive definite.
        mask: ``[N]`` bool, False where there is no measurement; None = all measured.
        consts: ``UpdateConstants.build(R, n)`` (built on the fly when None).

    Returns:
        ``x+ [L, n, N]``, ``P+ [L, n, n, N]``, ``log N(z; x[:m], S) [L, N]``; where the mask
        is False, ``x+ = x`` and ``P+ = P`` exactly and the log-likelihood is 0.

    The Cholesky elimination runs on the augmented rows ``A = [S | -R | P_za | nu]``
    ``[L, m, n+m+1, N]``; its row ``k`` is::

        y_k = a_k / sqrt(a_k[k]),   then   a_r <- a_r - y_k[r] y_k   for the rows r > k

    so that the rows ``y_k`` form ``[L^T | -V | W | u]`` (module docstring). Their outer
    products accumulate ``G = [-V | W | u]^T [-V | W | u]``, and ``x+ = [z; x_a] + G[:n, n]``,
    ``P+ = [[R, 0], [0, P_aa]] - G[:n, :n]``. A track without measurement gets the rows
    ``[I | 0]`` (so ``G = 0``) and keeps its prediction.
    """
    m = R.shape[-1]
    L_, n, N = x.shape
    if consts is None:
        consts = UpdateConstants.build(R, n)
    x_z = x.narrow(1, 0, m)
    if mask is not None:
        z = torch.where(mask, z, x_z)  # a missing measurement is replaced by the prediction
    Pz = P.narrow(1, 0, m)
    rows = torch.cat(
        [Pz.narrow(2, 0, m), consts.neg_R.expand(L_, m, m, N), Pz.narrow(2, m, n - m), (z - x_z).unsqueeze(2)], dim=2
    ) + consts.R_aug  # [L, m, C, N]: [S | -R | P_za | nu], C = n + m + 1
    if mask is not None:
        rows = torch.where(mask, rows, consts.eye_aug)
    invs = []
    G = None  # [L, n+1, n+1, N]: G = sum_k yw_k^T yw_k, yw_k = y_k[m:] = [-V | W | u][k]
    for k in range(m):  # the m pivots (a loop over measured components, not over data)
        row = rows.narrow(1, 0, 1)  # [L, 1, C, N]
        inv = torch.rsqrt(row.narrow(2, k, 1))  # [L, 1, 1, N]: 1 / L_kk
        y = row * inv
        yw = y.narrow(2, m, n + 1)
        G = yw.transpose(1, 2) * yw if G is None else torch.addcmul(G, yw.transpose(1, 2), yw)
        invs.append(inv)
        if k + 1 < m:
            rows = torch.addcmul(rows.narrow(1, 1, m - k - 1), y.narrow(2, k + 1, m - k - 1).transpose(1, 2), y, value=-1.0)
    Gx = G.select(1, n)  # [L, n+1, N]: [-u^T V | u^T W | u^T u]
    x_upd = torch.cat([z.expand(L_, m, N), x.narrow(1, m, n - m)], dim=1) + Gx.narrow(1, 0, n)
    sel = consts.measured if mask is None else consts.measured & mask
    P_upd = torch.where(sel, consts.R_pad, P) - G.narrow(1, 0, n).narrow(2, 0, n)
    # log N = -sum_k log L_kk - u^T u / 2 - m/2 log(2 pi)
    log_lik = torch.add(consts.log_norm, torch.cat(invs, dim=1).log().sum((1, 2))) - 0.5 * Gx.select(1, n)
    if mask is not None:
        log_lik = torch.where(mask, log_lik, consts.zero)
    return x_upd, P_upd, log_lik


def kalman_update(
    pred: GaussianState, z: Tensor, R: Tensor, mask: Tensor | None = None
) -> tuple[GaussianState, Tensor]:
    """Update with ``z = H x + v``, ``H = [I_m | 0]``, ``v ~ N(0, R)``.

    ::

        nu = z - x[:m],   S = P[:m, :m] + R = L L^T,   K = P[:, :m] S^-1
        x+ = x + K nu,    P+ = (I - K H) P (I - K H)^T + K R K^T,   log_lik = log N(nu; 0, S)

    (computed through the Cholesky factor only; see the module docstring.)

    Args:
        pred: ``x [..., n]``, ``P [..., n, n]`` (symmetric, as :func:`kalman_predict` returns
            it; ``P+`` is then bit-symmetric), ``n > m``.
        z: ``[..., m]``, broadcastable against ``x[..., :m]``.
        R: ``[m, m]``.
        mask: bool, broadcastable to the batch shape; False = no measurement (then the
            state is the prediction and the log-likelihood is 0). None = all measured.

    Returns:
        ``(GaussianState(x+ [..., n], P+ [..., n, n]), log_lik [...])``, over the broadcast batch.
    """
    n, m = pred.x.shape[-1], R.shape[-1]
    shapes = [pred.x.shape[:-1], pred.P.shape[:-2], z.shape[:-1]]
    if mask is not None:
        shapes.append(mask.shape)
    batch = torch.broadcast_shapes(*shapes)
    N = math.prod(batch)
    x = pred.x.expand(*batch, n).reshape(N, n).T.unsqueeze(0)  # [1, n, N]
    P = pred.P.expand(*batch, n, n).reshape(N, n, n).permute(1, 2, 0).unsqueeze(0)
    zb = z.expand(*batch, m).reshape(N, m).T
    mb = None if mask is None else mask.expand(batch).reshape(N)
    x_upd, P_upd, ll = update_batch_last(x, P, zb, R, mb)
    return (
        GaussianState(x_upd[0].T.reshape(*batch, n), P_upd[0].permute(2, 0, 1).reshape(*batch, n, n)),
        ll[0].reshape(batch),
    )
