"""The bank's step compiled: calibration network and IMM cycle of every vehicle and horizon.

Per step, for ``n`` vehicles and ``H`` horizons (rows vehicle-major, ``B = n H``), the
same computation as :meth:`IntentionBank._calibrate` and :func:`~sumo_dncimm.imm.imm_step`
in torch, in seven calls (four numba kernels, three matrix products)::

    g   = clip((base - mean) / std, -c, c)                       [n,183]  (numba)
    pre = g @ W_base                                             [n,128]  (torch.mm)
    h1  = relu(pre[:, None] + pre_h)                             [B,128]  (numba)
    h2  = relu(h1 @ W2^T + b2)                                   [B,64]   (torch.mm + numba)
    o   = h2 @ [W_tr; W_like]^T                                  [B,12]   (torch.mm)
    heads, calibration, entry of new rows, IMM cycle             [B]      (numba, one call:
                                                                           calibrate, the lateral
                                                                           kernel, its posterior)

The three matrix products are torch's (:class:`~sumo_dncimm.model.products.LinearProduct`:
``torch.mm``, or oneDNN's linear for big ones where it gives the same bits), in the bank's
dtype (its threads are the ones the predictor sets; numpy's BLAS starts threads of its own, which spin against other
processes on a shared machine: 8 ms instead of 0.3 for one product here); everything
element-wise is fused into numba kernels, so the per-step cost no longer grows with the
~300 small torch operations of the torch path. The IMM state is float64 (see
:mod:`sumo_dncimm.imm.compiled`). ``cache=True`` keeps the compiled code across processes.
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit

from ..imm.compiled import exp_rows, fast_exp, fast_tanh, imm_row, imm_row_lateral, lateral_posterior, scratch


@njit(cache=True, error_model="numpy")
def normalise(base, mean, inv_std, clip):
    """``clip((base - mean) * inv_std, -clip, clip)`` [n, F] (NaN stays NaN, as torch.clamp)."""
    n, f = base.shape
    out = np.empty_like(base)
    for i in range(n):
        for k in range(f):
            v = (base[i, k] - mean[k]) * inv_std[k]
            if v > clip:
                v = clip
            elif v < -clip:
                v = -clip
            out[i, k] = v
    return out


@njit(cache=True, error_model="numpy")
def expand_relu(pre, pre_h):
    """``relu(pre[:, None, :] + pre_h[None])`` reshaped to ``[n H, hidden]``."""
    n, k = pre.shape
    H = pre_h.shape[0]
    out = np.empty((n * H, k), pre.dtype)
    for i in range(n):
        for h in range(H):
            for c in range(k):
                v = pre[i, c] + pre_h[h, c]
                out[i * H + h, c] = v if v > 0 or v != v else 0.0
    return out


@njit(cache=True, error_model="numpy")
def bias_relu(a, b):
    """``relu(a + b)`` in place (``a [B,k]``, ``b [k]``); NaN stays NaN."""
    B, k = a.shape
    for i in range(B):
        for c in range(k):
            v = a[i, c] + b[c]
            a[i, c] = v if v > 0 or v != v else 0.0
    return a


@njit(cache=True, error_model="numpy", fastmath={"contract"})
def calibrate(heads, head_bias, src, neural, use_delta, use_r, head_scale, beta, alpha, clip, log_pi_base):
    """The calibration of every row (DNCIMM.calibration_from_signals), in flat loops that
    the compiler vectorises (:func:`~sumo_dncimm.imm.compiled.fast_exp`, no libm call)::

        Delta, r = head_scale tanh(heads + bias)            ([B,M,M], [B,M]; 0 where not used)
        Pi = softmax_row(log Pi_base + beta Delta)          [B,M,M]
        c = clip(alpha (r - mean r), -clip, clip)           [B,M]

    Rows with ``src < 0`` (entering vehicles: no calibration on their first frame) get
    Delta = r = 0. Returns ``(Pi, c, Delta, r - mean r)``, float64.
    """
    B = src.shape[0]
    M = log_pi_base.shape[0]
    K = M * M
    delta = np.zeros((B, K))
    r_c = np.zeros((B, M))
    corr = np.zeros((B, M))
    Pi = np.empty((B, K))
    if neural and use_delta:
        for b in range(B):
            for k in range(K):
                delta[b, k] = head_scale * fast_tanh(heads[b, k] + head_bias[k])
    if neural and use_r:
        for b in range(B):
            for k in range(M):
                r_c[b, k] = head_scale * fast_tanh(heads[b, K + k] + head_bias[K + k])
    for b in range(B):
        if src[b] < 0:
            for k in range(K):
                delta[b, k] = 0.0
            for k in range(M):
                r_c[b, k] = 0.0
    # a = log Pi_base + beta Delta; no shift by the row's maximum is needed while
    # |beta| head_scale is far below exp's range (pi_base > 0, |Delta| <= head_scale)
    lpb = log_pi_base.ravel()
    if abs(beta) * head_scale < 300.0:
        for b in range(B):
            for k in range(K):
                Pi[b, k] = fast_exp(lpb[k] + beta * delta[b, k])
    else:
        for b in range(B):
            for i in range(M):
                amax = -np.inf
                for j in range(M):
                    a = lpb[i * M + j] + beta * delta[b, i * M + j]
                    Pi[b, i * M + j] = a
                    amax = a if a > amax else amax
                for j in range(M):
                    Pi[b, i * M + j] = math.exp(Pi[b, i * M + j] - amax)
    for b in range(B):
        for i in range(M):
            tot = 0.0
            for j in range(M):
                tot += Pi[b, i * M + j]
            inv = 1.0 / tot
            for j in range(M):
                Pi[b, i * M + j] *= inv
    if neural and use_r:
        for b in range(B):
            mean_r = 0.0
            for j in range(M):
                mean_r += r_c[b, j]
            mean_r /= M
            for j in range(M):
                r_c[b, j] -= mean_r
                c = alpha * r_c[b, j]
                corr[b, j] = clip if c > clip else -clip if c < -clip else c
    return Pi.reshape(B, M, M), corr, delta.reshape(B, M, M), r_c


@njit(cache=True, error_model="numpy")
def bank_step(src, x, P, log_mu, heads, head_bias, neural, use_delta, use_r, head_scale,
              beta, alpha, clip, log_pi_base, zv, obs, tv, H, F, Q, g, R, log_mu0, P0_diag):
    """Calibration and IMM cycle of every row, new rows started.

    Args:
        src: ``[B]`` int64, the row of the previous state each row continues, -1: a new
            row (x = [z, 0], P = diag(P0_diag), log_mu = log_mu0, no calibration).
        x, P, log_mu: the previous state ``[B0,M,n]``, ``[B0,M,n,n]``, ``[B0,M]`` float64.
        heads: ``[B, M*M + M]`` the heads' pre-activations without bias (``h2 @ W^T``;
            ignored when not ``neural``), head_bias ``[M*M + M]``.
        neural / use_delta / use_r: the variant's switches; head_scale: the 3 of 3 tanh.
        beta, alpha, clip: the calibration constants; log_pi_base ``[M,M]``.
        zv ``[N,4]`` each vehicle's measurement, ``obs [m]`` the components the filter
            measures, tv ``[N,M]`` the lateral targets, H horizons (row b is vehicle b // H);
            F, Q, g, R the motion models; log_mu0 ``[M]``, P0_diag ``[n]``.
    Returns:
        ``(x, P, log_mu, delta [B,M,M], r_centred [B,M], all_finite)``.

    The lateral IMM (3 modes, 3 states, 2 measured: what the bank runs) goes through the
    register-resident :func:`~sumo_dncimm.imm.compiled.imm_row_lateral`, any other
    through :func:`~sumo_dncimm.imm.compiled.imm_row`.
    """
    B = src.shape[0]
    M = log_pi_base.shape[0]
    n = F.shape[1]
    m = obs.shape[0]
    lateral = M == 3 and n == 3 and m == 2
    Pi, corr, delta, r_c = calibrate(heads, head_bias, src, neural, use_delta, use_r, head_scale, beta, alpha,
                                     clip, log_pi_base)
    z = np.empty(m)
    ox = np.empty((B, M, n))
    oP = np.empty((B, M, n, n))
    olm = np.empty((B, M))
    q = np.ones((B, M))  # the lateral posterior's terms (entering rows: log_mu0 through them)
    e = np.zeros((B, M))
    mu = exp_rows(log_mu) if lateral else log_mu
    w, x0, P0, xp, Pp, FP, Y, v1, v2, xr, dx = scratch(M, n, m)
    finite = True
    for b in range(B):
        s = src[b]
        v = b // H
        for k in range(m):
            z[k] = zv[v, obs[k]]
        if s < 0:  # an entering vehicle: the first measurement, the entry probabilities
            for j in range(M):
                for k in range(n):
                    ox[b, j, k] = z[k] if k < m else 0.0
                    for l in range(n):
                        oP[b, j, k, l] = P0_diag[k] if k == l else 0.0
                olm[b, j] = log_mu0[j]
                e[b, j] = log_mu0[j]
        elif lateral:
            imm_row_lateral(x, P, mu, s, Pi, corr, z[0], z[1], tv[v, 0], tv[v, 1], tv[v, 2],
                            F, Q, g, R, ox, oP, q, e, b)
        else:
            imm_row(x[s], P[s], log_mu[s], Pi[b], corr[b], z, tv[v], F, Q, g, R,
                    ox[b], oP[b], olm[b], w, x0, P0, xp, Pp, FP, Y, v1, v2, xr, dx)
    if lateral:
        lateral_posterior(q, e, olm)
    for b in range(B):
        for j in range(M):
            if not math.isfinite(olm[b, j]):
                finite = False
    return ox, oP, olm, delta, r_c, finite
