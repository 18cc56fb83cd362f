"""The bank's step compiled: calibration network and IMM cycle of every vehicle and horizon.

Per step, for ``n`` vehicles and ``H`` horizons (rows vehicle-major, ``B = n H``), the
same computation as :meth:`IntentionBank._calibrate` and :func:`~sumo_dncimm.imm.imm_step`
in torch, in seven calls (four numba kernels, three matrix products)::

    g   = clip((base - mean) / std, -c, c)                       [n,183]  (numba)
    pre = g @ W_base                                             [n,128]  (torch.mm)
    h1  = relu(pre[:, None] + pre_h)                             [B,128]  (numba)
    h2  = relu(h1 @ W2^T + b2)                                   [B,64]   (torch.mm + numba)
    o   = h2 @ [W_tr; W_like]^T                                  [B,12]   (torch.mm)
    heads, calibration, entry of new rows, IMM cycle             [B]      (numba, one call)

The three matrix products are torch's, in the bank's dtype (its threads are the ones
the predictor sets; numpy's BLAS starts threads of its own, which spin against other
processes on a shared machine: 8 ms instead of 0.3 for one product here); everything
element-wise is fused into numba kernels, so the per-step cost no longer grows with the
~300 small torch operations of the torch path. The IMM state is float64 (see
:mod:`sumo_dncimm.imm.compiled`). ``cache=True`` keeps the compiled code across processes.
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit

from ..imm.compiled import imm_row, scratch


@njit(cache=True, error_model="numpy")
def _tanh(v):
    """tanh through one expm1 (libm's tanh costs about four exps here); exact to rounding."""
    e = math.expm1(-2.0 * abs(v))
    t = -e / (2.0 + e)
    return t if v >= 0 else -t if v < 0 else v  # NaN stays NaN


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
    """
    B = src.shape[0]
    M = log_pi_base.shape[0]
    n = F.shape[1]
    m = obs.shape[0]
    z = np.empty(m)
    target = np.empty(M)
    ox = np.empty((B, M, n))
    oP = np.empty((B, M, n, n))
    olm = np.empty((B, M))
    delta = np.zeros((B, M, M))
    r_c = np.zeros((B, M))
    Pi = np.empty((M, M))
    corr = np.zeros(M)
    w, x0, P0, xp, Pp, FP, Y, v1, v2, xr, dx = scratch(M, n, m)
    finite = True
    for b in range(B):
        s = src[b]
        for k in range(m):
            z[k] = zv[b // H, obs[k]]
        for j in range(M):
            target[j] = tv[b // H, j]
        if s < 0:  # an entering vehicle: the first measurement, the entry probabilities
            for j in range(M):
                for k in range(n):
                    ox[b, j, k] = z[k] if k < m else 0.0
                    for l in range(n):
                        oP[b, j, k, l] = P0_diag[k] if k == l else 0.0
                olm[b, j] = log_mu0[j]
        else:
            # --- calibration (DNCIMM.calibration_from_signals): Pi = softmax_row(log Pi_base + beta Delta)
            for i in range(M):
                amax = -np.inf
                for j in range(M):
                    d = head_scale * _tanh(heads[b, i * M + j] + head_bias[i * M + j]) \
                        if neural and use_delta else 0.0
                    delta[b, i, j] = d
                    a = log_pi_base[i, j] + beta * d
                    Pi[i, j] = a
                    if a > amax:
                        amax = a
                tot = 0.0
                for j in range(M):
                    e = math.exp(Pi[i, j] - amax)
                    Pi[i, j] = e
                    tot += e
                for j in range(M):
                    Pi[i, j] /= tot
            if neural and use_r:
                mean_r = 0.0
                for j in range(M):
                    r_c[b, j] = head_scale * _tanh(heads[b, M * M + j] + head_bias[M * M + j])
                    mean_r += r_c[b, j]
                mean_r /= M
                for j in range(M):
                    r_c[b, j] -= mean_r
                    c = alpha * r_c[b, j]
                    if c > clip:
                        c = clip
                    elif c < -clip:
                        c = -clip
                    corr[j] = c
            imm_row(x[s], P[s], log_mu[s], Pi, corr, z, target, F, Q, g, R,
                    ox[b], oP[b], olm[b], w, x0, P0, xp, Pp, FP, Y, v1, v2, xr, dx)
        for j in range(M):
            if not math.isfinite(olm[b, j]):
                finite = False
    return ox, oP, olm, delta, r_c, finite
