"""The IMM cycle of :func:`sumo_dncimm.imm.imm_step`, compiled (numba), one row at a time.

The same equations as :mod:`.imm` and :mod:`.kalman` (mixing in log space, prediction,
the Cholesky-form update for ``H = [I_m | 0]``, the calibrated posterior), written as
scalar loops over the few modes and state components of one track, so that a whole
step of every track is one call with no per-operation overhead. Not differentiable:
training keeps the torch path; this one is for running filters (the bank, online and
offline). Always float64 (``x``, ``P``, ``log_mu``): it costs no more than float32 in
scalar code and keeps the posterior exact.

Shapes (``B`` tracks, ``M`` modes, ``n`` states, ``m`` measured components)::

    x [B,M,n], P [B,M,n,n], log_mu [B,M]     per-mode state at t-1 (batch-first, contiguous)
    log_Pi [B,M,M]                            log Pi[i,j] = log P(j at t | i at t-1)
    corr [B,M]                                likelihood correction c_j (0: none)
    z [B,m], targets [B,M]                    measurement [first m states], lateral targets d*_j
    F [M,n,n], Q [M,n,n], g [M,n], R [m,m]    the motion models (MotionModels, float64)

``cache=True``: the machine code is written next to this file's ``__pycache__`` on the
first call and loaded by every later process, so a run does not pay the compilation
(some seconds) again.
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit

LOG_2PI = math.log(2.0 * math.pi)


@njit(cache=True, error_model="numpy")
def imm_row(x, P, log_mu, Pi, corr, z, target, F, Q, g, R,
            out_x, out_P, out_lm, w, x0, P0, xp, Pp, FP, Y, lmbar, s, xr, dx):
    """One IMM cycle of one track, written into ``out_x [M,n]``, ``out_P [M,n,n]``,
    ``out_lm [M]``; ``Pi [M,M]`` the (calibrated) transition probabilities. The rest are
    scratch arrays: ``w [M,M]``, ``x0 [M,n]``, ``P0 [M,n,n]``, ``xp [n]``, ``Pp [n,n]``,
    ``FP [n,n]``, ``Y [m, m+n+1]``, ``lmbar [M]``, ``s [M]``, ``xr [M,n]``, ``dx [M,n]``.

    Mixing: mu_bar_j = sum_i Pi_ij mu_i, w_ij = Pi_ij mu_i / mu_bar_j (in probabilities:
    mu_bar_j >= min Pi_ij / M is far from underflow; a mode's mu_i that underflows
    contributes nothing); x0_j = x_1 + sum_i w_ij (x_i - x_1) (relative to mode 1's mean,
    as imm_step does), P0_j = sum_i w_ij (P_i + dx dx^T). Prediction x- = F x0 + g d*,
    P- = F P0 F^T + Q (lower triangle, mirrored). Update with S = P-_zz + R = L L^T:
    V = L^-1 R, W = L^-1 P-_za, u = L^-1 nu, x+ = [z - V^T u, x-_a + W^T u],
    P+ = [[R - V^T V, V^T W], [., P-_aa - W^T W]], log L = -|u|^2/2 - log det L - m/2 log 2 pi.
    Posterior log mu_j = log_softmax_j(log mu_bar_j + log L_j + c_j), in log space.
    """
    M, n = x.shape
    m = z.shape[0]
    for i in range(M):
        s[i] = math.exp(log_mu[i])  # s: mu_{t-1} for now
    for j in range(M):
        tot = 0.0
        for i in range(M):
            e = Pi[i, j] * s[i]
            w[i, j] = e
            tot += e
        lmbar[j] = math.log(tot)
        for i in range(M):
            w[i, j] /= tot
    for i in range(M):  # means relative to mode 0's (see imm_step: keeps modes that agree equal)
        for k in range(n):
            xr[i, k] = x[i, k] - x[0, k]
    for j in range(M):
        for k in range(n):
            acc = 0.0
            for i in range(M):
                acc += w[i, j] * xr[i, k]
            x0[j, k] = acc
        for i in range(M):
            for k in range(n):
                dx[i, k] = xr[i, k] - x0[j, k]
        for k in range(n):
            for l in range(k + 1):
                acc = 0.0
                for i in range(M):
                    acc += w[i, j] * (P[i, k, l] + dx[i, k] * dx[i, l])
                P0[j, k, l] = acc
                P0[j, l, k] = acc
        for k in range(n):
            x0[j, k] += x[0, k]
    for j in range(M):
        # --- prediction
        for k in range(n):
            acc = g[j, k] * target[j]
            for l in range(n):
                acc += F[j, k, l] * x0[j, l]
            xp[k] = acc
        for k in range(n):
            for l in range(n):
                acc = 0.0
                for q in range(n):
                    acc += F[j, k, q] * P0[j, q, l]
                FP[k, l] = acc
        for k in range(n):
            for l in range(k + 1):
                acc = 0.0
                for q in range(n):
                    acc += FP[k, q] * F[j, l, q]
                Pp[k, l] = acc
        for k in range(n):  # symmetric by construction: the lower triangle, mirrored
            for l in range(k + 1):
                v = Pp[k, l] + Q[j, k, l]
                Pp[k, l] = v
                Pp[l, k] = v
        # --- update: Cholesky elimination on the rows [S | R | P_za | nu] (m rows)
        C = 2 * m + (n - m) + 1
        for r in range(m):
            for c in range(m):
                Y[r, c] = Pp[r, c] + R[r, c]
                Y[r, m + c] = R[r, c]
            for c in range(n - m):
                Y[r, 2 * m + c] = Pp[r, m + c]
            Y[r, C - 1] = z[r] - xp[r]
        det = 1.0
        for r in range(m):
            # row r of [L^T | V | W | u]: subtract the earlier rows, then divide by L_rr
            for q in range(r):
                f = Y[q, r]
                for c in range(r, C):
                    Y[r, c] -= f * Y[q, c]
            det *= Y[r, r]
            inv = 1.0 / math.sqrt(Y[r, r])
            for c in range(r, C):
                Y[r, c] *= inv
            for c in range(r):
                Y[r, c] = 0.0
        uu = 0.0
        for r in range(m):
            uu += Y[r, C - 1] * Y[r, C - 1]
        # x+ = [z - V^T u, x_a + W^T u]
        for k in range(m):
            acc = 0.0
            for r in range(m):
                acc += Y[r, m + k] * Y[r, C - 1]
            out_x[j, k] = z[k] - acc
        for k in range(n - m):
            acc = 0.0
            for r in range(m):
                acc += Y[r, 2 * m + k] * Y[r, C - 1]
            out_x[j, m + k] = xp[m + k] + acc
        # P+ blocks
        for k in range(n):
            for l in range(k + 1):
                acc = 0.0
                for r in range(m):
                    acc += Y[r, m + k] * Y[r, m + l]  # [V | W] columns: k, l in 0..n-1
                if k < m:  # zz block
                    v = R[k, l] - acc
                elif l < m:  # az block: (V^T W)^T
                    v = acc
                else:  # aa block
                    v = Pp[k, l] - acc
                out_P[j, k, l] = v
                out_P[j, l, k] = v
        s[j] = lmbar[j] + (-0.5 * uu - 0.5 * math.log(det) - 0.5 * m * LOG_2PI) + corr[j]
    smax = -np.inf
    for j in range(M):
        if s[j] > smax:
            smax = s[j]
    tot = 0.0
    for j in range(M):
        tot += math.exp(s[j] - smax)
    lse = math.log(tot) + smax
    for j in range(M):
        out_lm[j] = s[j] - lse


@njit(cache=True, error_model="numpy")
def scratch(M, n, m):
    """Scratch arrays of :func:`imm_row` for M modes, n states, m measured components."""
    return (np.empty((M, M)), np.empty((M, n)), np.empty((M, n, n)), np.empty(n), np.empty((n, n)),
            np.empty((n, n)), np.empty((m, 2 * m + (n - m) + 1)), np.empty(M), np.empty(M),
            np.empty((M, n)), np.empty((M, n)))


@njit(cache=True, error_model="numpy")
def imm_step_compiled(x, P, log_mu, log_Pi, corr, z, targets, F, Q, g, R):
    """One IMM cycle of every track (shapes in the module docstring); returns the new
    ``(x [B,M,n], P [B,M,n,n], log_mu [B,M])``, float64. Equals ``imm_step(...).state``
    with ``mask=None``."""
    B, M, n = x.shape
    m = z.shape[1]
    ox = np.empty((B, M, n))
    oP = np.empty((B, M, n, n))
    olm = np.empty((B, M))
    w, x0, P0, xp, Pp, FP, Y, v1, v2, xr, dx = scratch(M, n, m)
    Pi = np.exp(log_Pi)
    for b in range(B):
        imm_row(x[b], P[b], log_mu[b], Pi[b], corr[b], z[b], targets[b], F, Q, g, R,
                ox[b], oP[b], olm[b], w, x0, P0, xp, Pp, FP, Y, v1, v2, xr, dx)
    return ox, oP, olm
