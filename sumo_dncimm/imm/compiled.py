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

The bank runs the lateral IMM (3 modes, state [d, v_d, a_d], measurement [d, v_d]); for
it :func:`imm_row_lateral` is the same cycle with every quantity a scalar local and
without libm calls (they split straight-line code and spill every live register): the
exps and logs run before and after it in flat loops that the compiler vectorises
(:func:`fast_exp`, :func:`fast_log`, :func:`lateral_posterior`). About 0.15 us per track
on the 2-core Xeon VM, against about 1 us for :func:`imm_row`'s small-array loops.

``cache=True``: the machine code is written next to this file's ``__pycache__`` on the
first call and loaded by every later process, so a run does not pay the compilation
(some seconds) again.
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit, types
from numba.extending import intrinsic

LOG_2PI = math.log(2.0 * math.pi)
FMA = {"contract"}  # fastmath flag: a * b + c may fuse (rounds once); NaN and inf rules unchanged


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


# --- the lateral IMM (M = 3 modes, n = 3 states [d, v_d, a_d], m = 2 measured [d, v_d]),
# register-resident: every quantity of a track is a scalar local (no small-array loads
# and stores), so a track's cycle is straight-line code. The same equations as imm_row.

@intrinsic
def _bits_to_float(typingctx, i):
    """The int64 ``i``'s bits as a float64 (a bitcast: vectorisable, unlike ldexp)."""
    sig = types.float64(types.int64)

    def codegen(context, builder, signature, args):
        return builder.bitcast(args[0], context.get_value_type(types.float64))
    return sig, codegen


_LOG2E = 1.4426950408889634
_LN2_HI = 6.93147180369123816490e-01  # ln 2 in two parts (Cody-Waite): k ln2 exact for |k| < 2^11
_LN2_LO = 1.90821492927058770002e-10
EXP_MIN = -708.0  # below: 0 (the subnormal range is not needed here)
EXP_MAX = 709.0  # above: inf


@njit(inline="always", error_model="numpy", fastmath=FMA)
def fast_exp(x):
    """exp(x) to ~1 ulp (max relative error 2.2e-16 measured over [-30, 30]) without a
    libm call, so that loops of it vectorise: x = k ln2 + r, |r| <= ln2 / 2, exp(r) by its
    Taylor series to r^13 / 13! (< 2e-16 relative), times 2^k built from its bits.
    0 below EXP_MIN, inf above EXP_MAX, NaN for NaN."""
    xc = min(max(x, EXP_MIN), EXP_MAX)
    k = math.floor(xc * _LOG2E + 0.5)
    r = (xc - k * _LN2_HI) - k * _LN2_LO
    p = 1.0 / 6227020800.0
    p = p * r + 1.0 / 479001600.0
    p = p * r + 1.0 / 39916800.0
    p = p * r + 1.0 / 3628800.0
    p = p * r + 1.0 / 362880.0
    p = p * r + 1.0 / 40320.0
    p = p * r + 1.0 / 5040.0
    p = p * r + 1.0 / 720.0
    p = p * r + 1.0 / 120.0
    p = p * r + 1.0 / 24.0
    p = p * r + 1.0 / 6.0
    p = p * r + 0.5
    p = p * r + 1.0
    p = p * r + 1.0
    y = p * _bits_to_float((np.int64(k) + 1023) << 52)
    y = 0.0 if x < EXP_MIN else y
    y = math.inf if x > EXP_MAX else y
    return y if x == x else x


@njit(inline="always", error_model="numpy", fastmath=FMA)
def fast_tanh(v):
    """tanh(v) = (1 - e) / (1 + e) with e = exp(-2|v|), sign restored: absolute error
    ~2e-16 (what matters where it is used: 3 tanh(.) is added to log-probabilities)."""
    e = fast_exp(-2.0 * abs(v))
    t = (1.0 - e) / (1.0 + e)
    return t if v >= 0 else -t if v < 0 else v  # NaN stays NaN


@intrinsic
def _float_to_bits(typingctx, x):
    """The float64 ``x``'s bits as an int64 (a bitcast)."""
    sig = types.int64(types.float64)

    def codegen(context, builder, signature, args):
        return builder.bitcast(args[0], context.get_value_type(types.int64))
    return sig, codegen


_SQRT2 = 1.4142135623730951
_TINY = 2.2250738585072014e-308  # the smallest normal float64
_TWO54 = 18014398509481984.0  # 2^54: scales a subnormal into the normal range


@njit(inline="always", error_model="numpy")
def fast_log(x):
    """log(x) to ~1 ulp (max absolute error 2.2e-16 near 1, relative 3.5e-16 over
    [1e-304, 1e304] measured) without a libm call: x = 2^k m, m in [sqrt(1/2), sqrt(2)),
    log m = 2 atanh(f), f = (m - 1) / (m + 1), |f| < 0.172, by its series to f^21.
    -inf at 0, NaN below 0 and for NaN, inf at inf."""
    tiny = x < _TINY
    xs = x * _TWO54 if tiny else x
    bits = _float_to_bits(xs)
    e = (bits >> 52) - 1023 - (54 if tiny else 0)
    m = _bits_to_float((bits & 0x000FFFFFFFFFFFFF) | 0x3FF0000000000000)
    big = m > _SQRT2
    m = m * 0.5 if big else m
    k = float(e + 1) if big else float(e)
    f = (m - 1.0) / (m + 1.0)
    s = f * f
    p = 1.0 / 21.0
    p = p * s + 1.0 / 19.0
    p = p * s + 1.0 / 17.0
    p = p * s + 1.0 / 15.0
    p = p * s + 1.0 / 13.0
    p = p * s + 1.0 / 11.0
    p = p * s + 1.0 / 9.0
    p = p * s + 1.0 / 7.0
    p = p * s + 1.0 / 5.0
    p = p * s + 1.0 / 3.0
    p = p * s + 1.0
    y = k * _LN2_HI + (2.0 * f * p + k * _LN2_LO)
    y = -math.inf if x == 0.0 else y
    y = x if x == math.inf else y
    return y if x >= 0.0 else math.nan


@njit(inline="always", error_model="numpy", fastmath=FMA)
def _mix_mode(w0, w1, w2, a1, a2, a3, b1, b2, b3, P0, P1, P2):
    """Mixed mean (relative to mode 0's) and covariance of one mode: weights w_i of the
    previous modes, their means relative to mode 0's (mode 0: 0; mode 1: a; mode 2: b),
    their covariances as 6-tuples (00, 01, 02, 11, 12, 22)."""
    m0 = w1 * a1 + w2 * b1
    m1 = w1 * a2 + w2 * b2
    m2 = w1 * a3 + w2 * b3
    d0a, d0b, d0c = -m0, -m1, -m2  # x_i - x0_j of each previous mode i
    d1a, d1b, d1c = a1 - m0, a2 - m1, a3 - m2
    d2a, d2b, d2c = b1 - m0, b2 - m1, b3 - m2
    p00 = w0 * (P0[0] + d0a * d0a) + w1 * (P1[0] + d1a * d1a) + w2 * (P2[0] + d2a * d2a)
    p01 = w0 * (P0[1] + d0a * d0b) + w1 * (P1[1] + d1a * d1b) + w2 * (P2[1] + d2a * d2b)
    p02 = w0 * (P0[2] + d0a * d0c) + w1 * (P1[2] + d1a * d1c) + w2 * (P2[2] + d2a * d2c)
    p11 = w0 * (P0[3] + d0b * d0b) + w1 * (P1[3] + d1b * d1b) + w2 * (P2[3] + d2b * d2b)
    p12 = w0 * (P0[4] + d0b * d0c) + w1 * (P1[4] + d1b * d1c) + w2 * (P2[4] + d2b * d2c)
    p22 = w0 * (P0[5] + d0c * d0c) + w1 * (P1[5] + d1c * d1c) + w2 * (P2[5] + d2c * d2c)
    return m0, m1, m2, (p00, p01, p02, p11, p12, p22)


@njit(inline="always", error_model="numpy", fastmath=FMA)
def _predict_update(F, Q, g, R, j, target, z0, z1, x0, x1, x2, P, out_x, out_P, b):
    """Prediction of mode j from the mixed (x0, x1, x2, P) and the update with z = (z0, z1)
    (the Cholesky form of imm_row, written out for m = 2); x+ and P+ into out_x[b, j],
    out_P[b, j]. Returns (|u|^2, sqrt(det S))."""
    # x- = F x0 + g d*
    xp0 = F[j, 0, 0] * x0 + F[j, 0, 1] * x1 + F[j, 0, 2] * x2 + g[j, 0] * target
    xp1 = F[j, 1, 0] * x0 + F[j, 1, 1] * x1 + F[j, 1, 2] * x2 + g[j, 1] * target
    xp2 = F[j, 2, 0] * x0 + F[j, 2, 1] * x1 + F[j, 2, 2] * x2 + g[j, 2] * target
    p00, p01, p02, p11, p12, p22 = P
    # FP = F P0 (rows k of F times the symmetric P0)
    a00 = F[j, 0, 0] * p00 + F[j, 0, 1] * p01 + F[j, 0, 2] * p02
    a01 = F[j, 0, 0] * p01 + F[j, 0, 1] * p11 + F[j, 0, 2] * p12
    a02 = F[j, 0, 0] * p02 + F[j, 0, 1] * p12 + F[j, 0, 2] * p22
    a10 = F[j, 1, 0] * p00 + F[j, 1, 1] * p01 + F[j, 1, 2] * p02
    a11 = F[j, 1, 0] * p01 + F[j, 1, 1] * p11 + F[j, 1, 2] * p12
    a12 = F[j, 1, 0] * p02 + F[j, 1, 1] * p12 + F[j, 1, 2] * p22
    a20 = F[j, 2, 0] * p00 + F[j, 2, 1] * p01 + F[j, 2, 2] * p02
    a21 = F[j, 2, 0] * p01 + F[j, 2, 1] * p11 + F[j, 2, 2] * p12
    a22 = F[j, 2, 0] * p02 + F[j, 2, 1] * p12 + F[j, 2, 2] * p22
    # P- = FP F^T + Q, lower triangle
    q00 = a00 * F[j, 0, 0] + a01 * F[j, 0, 1] + a02 * F[j, 0, 2] + Q[j, 0, 0]
    q10 = a10 * F[j, 0, 0] + a11 * F[j, 0, 1] + a12 * F[j, 0, 2] + Q[j, 1, 0]
    q11 = a10 * F[j, 1, 0] + a11 * F[j, 1, 1] + a12 * F[j, 1, 2] + Q[j, 1, 1]
    q20 = a20 * F[j, 0, 0] + a21 * F[j, 0, 1] + a22 * F[j, 0, 2] + Q[j, 2, 0]
    q21 = a20 * F[j, 1, 0] + a21 * F[j, 1, 1] + a22 * F[j, 1, 2] + Q[j, 2, 1]
    q22 = a20 * F[j, 2, 0] + a21 * F[j, 2, 1] + a22 * F[j, 2, 2] + Q[j, 2, 2]
    # S = P-_zz + R = L L^T; rows of [L^T | V | W | u] by elimination, as imm_row
    r00, r10, r11 = R[0, 0], R[1, 0], R[1, 1]
    s00 = q00 + r00
    l00 = math.sqrt(s00)
    i0 = 1.0 / l00
    l10 = (q10 + r10) * i0
    v00, v01 = r00 * i0, r10 * i0  # V row 0 = R row 0 / L00
    w0 = q20 * i0  # W row 0 = P-_za row 0 / L00
    u0 = (z0 - xp0) * i0
    piv = (q11 + r11) - l10 * l10
    l11 = math.sqrt(piv)
    i1 = 1.0 / l11
    v10 = (r10 - l10 * v00) * i1
    v11 = (r11 - l10 * v01) * i1
    w1 = (q21 - l10 * w0) * i1
    u1 = ((z1 - xp1) - l10 * u0) * i1
    out_x[b, j, 0] = z0 - (v00 * u0 + v10 * u1)
    out_x[b, j, 1] = z1 - (v01 * u0 + v11 * u1)
    out_x[b, j, 2] = xp2 + (w0 * u0 + w1 * u1)
    e00 = r00 - (v00 * v00 + v10 * v10)
    e10 = r10 - (v01 * v00 + v11 * v10)
    e11 = r11 - (v01 * v01 + v11 * v11)
    e20 = w0 * v00 + w1 * v10
    e21 = w0 * v01 + w1 * v11
    e22 = q22 - (w0 * w0 + w1 * w1)
    out_P[b, j, 0, 0] = e00
    out_P[b, j, 1, 0] = e10
    out_P[b, j, 0, 1] = e10
    out_P[b, j, 1, 1] = e11
    out_P[b, j, 2, 0] = e20
    out_P[b, j, 0, 2] = e20
    out_P[b, j, 2, 1] = e21
    out_P[b, j, 1, 2] = e21
    out_P[b, j, 2, 2] = e22
    return u0 * u0 + u1 * u1, l00 * l11


@njit(inline="always", error_model="numpy", fastmath=FMA)
def _sym6(P, s, i):
    """The 6 distinct entries (00, 01, 02, 11, 12, 22) of the symmetric P[s, i] [3,3]."""
    return P[s, i, 0, 0], P[s, i, 0, 1], P[s, i, 0, 2], P[s, i, 1, 1], P[s, i, 1, 2], P[s, i, 2, 2]


@njit(cache=True, error_model="numpy", fastmath=FMA)
def imm_row_lateral(x, P, mu, s, Pi, corr, z0, z1, t0, t1, t2, F, Q, g, R, out_x, out_P, out_q, out_e, b):
    """:func:`imm_row` for the lateral IMM (3 modes, state [d, v_d, a_d], measurement
    [d, v_d]) without its transcendental functions: row ``s`` of ``x [., 3,3]``,
    ``P [., 3,3,3]`` and of the mode probabilities ``mu [., 3]`` (= exp log_mu), row ``b``
    of ``Pi [., 3,3]`` and ``corr [., 3]``, targets t0..t2; x+ and P+ into row ``b`` of
    ``out_x``, ``out_P``, and the posterior's terms, log mu_j = log_softmax_j(log q_j + e_j),
    into ``out_q`` (q_j = mu_bar_j / sqrt(det S_j)) and ``out_e`` (-|u_j|^2 / 2 - log 2 pi
    + c_j) (:func:`lateral_posterior` takes them on). Every intermediate is a scalar
    (indices, not views: no reference counting per row) and no libm call splits the
    straight-line code (each would spill every live register). The same mixing (relative
    to mode 0's mean), prediction and Cholesky-form update as imm_row."""
    mu0, mu1, mu2 = mu[s, 0], mu[s, 1], mu[s, 2]
    x00, x01, x02 = x[s, 0, 0], x[s, 0, 1], x[s, 0, 2]
    a1, a2, a3 = x[s, 1, 0] - x00, x[s, 1, 1] - x01, x[s, 1, 2] - x02
    b1, b2, b3 = x[s, 2, 0] - x00, x[s, 2, 1] - x01, x[s, 2, 2] - x02
    P0, P1, P2 = _sym6(P, s, 0), _sym6(P, s, 1), _sym6(P, s, 2)
    for j in range(3):  # unrolled by the compiler (constant trip count)
        e0, e1, e2 = Pi[b, 0, j] * mu0, Pi[b, 1, j] * mu1, Pi[b, 2, j] * mu2
        tot = e0 + e1 + e2
        inv = 1.0 / tot
        m0, m1, m2, Pm = _mix_mode(e0 * inv, e1 * inv, e2 * inv, a1, a2, a3, b1, b2, b3, P0, P1, P2)
        target = t0 if j == 0 else t1 if j == 1 else t2
        uu, sdet = _predict_update(F, Q, g, R, j, target, z0, z1, m0 + x00, m1 + x01, m2 + x02, Pm,
                                   out_x, out_P, b)
        out_q[b, j] = tot / sdet
        out_e[b, j] = -0.5 * uu - LOG_2PI + corr[b, j]


@njit(cache=True, error_model="numpy", fastmath=FMA)
def exp_rows(log_mu):
    """exp of every entry (flat, vectorised: :func:`fast_exp`)."""
    out = np.empty_like(log_mu)
    a, o = log_mu.ravel(), out.ravel()
    for i in range(a.shape[0]):
        o[i] = fast_exp(a[i])
    return out


@njit(cache=True, error_model="numpy", fastmath=FMA)
def lateral_posterior(q, e, out_lm):
    """log mu_j = log_softmax_j(log q_j + e_j) of every row of ``q``, ``e`` [B,3] into
    ``out_lm`` [B,3] (log mu_bar_j + log L_j + c_j, shifted by the row's maximum); returns
    exp(log mu) [B,3], which the next step's mixing reads. The logs and exps run in flat
    loops that the compiler vectorises (:func:`fast_log`, :func:`fast_exp`), the
    per-row reductions in scalar ones. ``e`` is overwritten."""
    B = q.shape[0]
    s, qf, ef = out_lm.ravel(), q.ravel(), e.ravel()
    for i in range(3 * B):
        s[i] = fast_log(qf[i]) + ef[i]
    smax = np.empty(B)
    for b in range(B):
        a = out_lm[b, 0] if out_lm[b, 0] > out_lm[b, 1] else out_lm[b, 1]
        smax[b] = a if a > out_lm[b, 2] else out_lm[b, 2]
        for j in range(3):
            e[b, j] = out_lm[b, j] - smax[b]
    for i in range(3 * B):
        ef[i] = fast_exp(ef[i])
    mu = np.empty((B, 3))
    tot = np.empty(B)
    for b in range(B):
        t = e[b, 0] + e[b, 1] + e[b, 2]
        inv = 1.0 / t
        for j in range(3):
            mu[b, j] = e[b, j] * inv
        tot[b] = t
    for b in range(B):
        tot[b] = fast_log(tot[b])
    for b in range(B):
        lse = tot[b] + smax[b]
        for j in range(3):
            out_lm[b, j] -= lse
    return mu


@njit(cache=True, error_model="numpy")
def imm_step_lateral_compiled(x, P, log_mu, log_Pi, corr, z, targets, F, Q, g, R):
    """:func:`imm_step_compiled` for the lateral IMM (``x [B,3,3]``, ``P [B,3,3,3]``,
    ``z [B,2]``) through :func:`imm_row_lateral` and :func:`lateral_posterior`."""
    B = x.shape[0]
    ox = np.empty_like(x)
    oP = np.empty_like(P)
    olm = np.empty_like(log_mu)
    q = np.empty_like(log_mu)
    e = np.empty_like(log_mu)
    Pi = np.exp(log_Pi)
    mu = exp_rows(log_mu)
    for b in range(B):
        imm_row_lateral(x, P, mu, b, Pi, corr, z[b, 0], z[b, 1], targets[b, 0], targets[b, 1], targets[b, 2],
                        F, Q, g, R, ox, oP, q, e, b)
    lateral_posterior(q, e, olm)
    return ox, oP, olm
