"""Compiled (numba) fast path of the IMM / filter bank, one njit call per run or chunk.

The same algorithm as the NumPy reference (:mod:`ehafdd.filters.kalman`,
:mod:`ehafdd.filters.svsf`, :mod:`ehafdd.imm`) with the 4x4 / 2x2 linear algebra
written out by hand on preallocated buffers: no ``np.linalg`` and no allocation inside
the time loop.  The model step and Jacobian are the functions of :mod:`ehafdd.model`
compiled as they are (``numba.njit(step_components)``), so eq. (6-4) has one
implementation.

State arrays (modified in place, so a chunked run carries its state):

``X`` (n, 4) mode means, ``P`` (n, 4, 4) mode covariances, ``E`` (n, 4) a posteriori
errors (SVSF memory), ``mu`` (n,) mode probabilities, ``om_prev`` (1,) the input of the
previous sample, ``stats`` (3,) int64 counters: repaired non-PD factorisations,
ill-conditioned factorisations, steps with non-finite likelihoods.

Kernel options (integers): ``interacting`` 1 = IMM mixing, 0 = independent bank with a
Markov prior on the mode probabilities only; ``boundary`` 0 = FBL, 1 = VBL;
``saturation`` 0 = element-wise, 1 = all-or-nothing; ``psi_shape`` 0 = diagonal of the
psi matrix, 1 = from the diagonal of P S^-1.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from ..model import jacobian_components, step_components

__all__ = ["run_imm_ekf", "run_imm_svsf", "PIVOT_FLOOR", "COND_WARN"]

PIVOT_FLOOR = 1e-15
#: Mixing weights below this are skipped (their terms are < 1e-200 relative).
W_FLOOR = 1e-200
#: Mode probabilities below this are set to 0 after normalisation.
MU_FLOOR = 1e-250
COND_WARN = 1e-13
_LOG_2PI = math.log(2.0 * math.pi)
#: LLVM fast-math flags: fused multiply-add and reciprocal division only (no NaN/inf assumptions).
FASTMATH = {"contract", "arcp", "nsz"}

#: Innovation variance of a missing channel (adds exactly 0 to log N, see filters.base.mask_missing).
MISSING_R = 1.0 / (2.0 * math.pi)

_step = nb.njit(cache=True, fastmath=FASTMATH, error_model="numpy")(step_components)


@nb.njit(cache=True, inline="always", fastmath=FASTMATH, error_model="numpy")
def _mask_channel(zi):
    """(z_i or 0, 1 if observed else 0, 0 if observed else 1/(2 pi)) for a measurement that may be NaN."""
    if zi == zi:
        return zi, 1.0, 0.0
    return 0.0, 0.0, MISSING_R


_jac = nb.njit(cache=True, fastmath=FASTMATH, error_model="numpy")(jacobian_components)


@nb.njit(cache=True, inline="always", fastmath=FASTMATH, error_model="numpy")
def _ldl_inv4(S, L, Dinv, Li, Si, stats, want_inverse):
    """Square-root-free Cholesky S = L D L^T of a 4x4 SPD matrix (L unit lower), unrolled.

    Fills Dinv = 1/D, Li = L^-1 (unit lower) and, if ``want_inverse``, Si = S^-1 =
    L^-T D^-1 L^-1; returns det(S) = prod D.  The pivots are tested in scaled form,
    D_jj / S_jj, which is the squared pivot of the Cholesky factor of the equilibrated
    matrix diag(S)^-1/2 S diag(S)^-1/2 (LDL^T is exactly invariant under that diagonal
    scaling, so no square roots are needed).  ``L`` is unused (kept for the signature).
    """
    S00 = S[0, 0]
    S11 = S[1, 1]
    S22 = S[2, 2]
    S33 = S[3, 3]
    if not (S00 > 0.0 and S11 > 0.0 and S22 > 0.0 and S33 > 0.0):
        stats[0] += 1
        S00 = max(S00, 1e-300)
        S11 = max(S11, 1e-300)
        S22 = max(S22, 1e-300)
        S33 = max(S33, 1e-300)
    bad = False  # a scaled pivot D_jj / S_jj below PIVOT_FLOOR (tested without divisions)
    weak = False  # ... or below COND_WARN
    D0 = S00
    i0 = 1.0 / D0
    L10 = S[1, 0] * i0
    L20 = S[2, 0] * i0
    L30 = S[3, 0] * i0
    D1 = S11 - L10 * L10 * D0
    if D1 < COND_WARN * S11:
        weak = True
        if D1 < PIVOT_FLOOR * S11:
            bad = True
            D1 = PIVOT_FLOOR * S11
    i1 = 1.0 / D1
    L21 = (S[2, 1] - L20 * L10 * D0) * i1
    L31 = (S[3, 1] - L30 * L10 * D0) * i1
    D2 = S22 - L20 * L20 * D0 - L21 * L21 * D1
    if D2 < COND_WARN * S22:
        weak = True
        if D2 < PIVOT_FLOOR * S22:
            bad = True
            D2 = PIVOT_FLOOR * S22
    i2 = 1.0 / D2
    L32 = (S[3, 2] - L30 * L20 * D0 - L31 * L21 * D1) * i2
    D3 = S33 - L30 * L30 * D0 - L31 * L31 * D1 - L32 * L32 * D2
    if D3 < COND_WARN * S33:
        weak = True
        if D3 < PIVOT_FLOOR * S33:
            bad = True
            D3 = PIVOT_FLOOR * S33
    i3 = 1.0 / D3
    if bad:
        stats[0] += 1
    elif weak:
        stats[1] += 1
    Dinv[0] = i0
    Dinv[1] = i1
    Dinv[2] = i2
    Dinv[3] = i3
    m10 = -L10
    m21 = -L21
    m20 = -L20 - L21 * m10
    m32 = -L32
    m31 = -L31 - L32 * m21
    m30 = -L30 - L31 * m10 - L32 * m20
    Li[1, 0] = m10
    Li[2, 0] = m20
    Li[2, 1] = m21
    Li[3, 0] = m30
    Li[3, 1] = m31
    Li[3, 2] = m32
    if want_inverse:
        # Si = Li^T diag(1/D) Li
        a30 = m30 * i3
        a31 = m31 * i3
        a32 = m32 * i3
        a20 = m20 * i2
        a21 = m21 * i2
        Si[3, 3] = i3
        Si[2, 3] = a32
        Si[1, 3] = a31
        Si[0, 3] = a30
        Si[2, 2] = i2 + m32 * a32
        Si[1, 2] = a21 + m31 * a32
        Si[0, 2] = a20 + m30 * a32
        Si[1, 1] = i1 + m21 * a21 + m31 * a31
        Si[0, 1] = m10 * i1 + m20 * a21 + m30 * a31
        Si[0, 0] = i0 + m10 * m10 * i1 + m20 * a20 + m30 * a30
        Si[3, 2] = Si[2, 3]
        Si[3, 1] = Si[1, 3]
        Si[3, 0] = Si[0, 3]
        Si[2, 1] = Si[1, 2]
        Si[2, 0] = Si[0, 2]
        Si[1, 0] = Si[0, 1]
    return D0 * D1 * D2 * D3


@nb.njit(cache=True, inline="always", fastmath=FASTMATH, error_model="numpy")
def _maha4(e, Dinv, Li):
    """e^T S^-1 e = sum_i (L^-1 e)_i^2 / D_i."""
    w0 = e[0]
    w1 = Li[1, 0] * e[0] + e[1]
    w2 = Li[2, 0] * e[0] + Li[2, 1] * e[1] + e[2]
    w3 = Li[3, 0] * e[0] + Li[3, 1] * e[1] + Li[3, 2] * e[2] + e[3]
    return w0 * w0 * Dinv[0] + w1 * w1 * Dinv[1] + w2 * w2 * Dinv[2] + w3 * w3 * Dinv[3]


@nb.njit(cache=True, inline="always", fastmath=FASTMATH, error_model="numpy")
def _mix(n, Pi, mu, X, P, cbar, W, X0, P0, interacting):
    """Eqs. (2-47)/(2-48) (3-1, 3-2): predicted probabilities cbar and mixed initial conditions."""
    for j in range(n):
        s = 0.0
        for i in range(n):
            s += Pi[i, j] * mu[i]
        cbar[j] = s
    if interacting == 0:
        for j in range(n):
            for a in range(4):
                X0[j, a] = X[j, a]
                for b in range(4):
                    P0[j, a, b] = P[j, a, b]
        return
    for j in range(n):
        cj = cbar[j]
        if not cj > 0.0:
            for a in range(4):
                X0[j, a] = X[j, a]
                for b in range(4):
                    P0[j, a, b] = P[j, a, b]
            continue
        icj = 1.0 / cj
        for i in range(n):
            W[i] = Pi[i, j] * mu[i] * icj
        s0 = 0.0
        s1 = 0.0
        s2 = 0.0
        s3 = 0.0
        for i in range(n):
            w = W[i]
            s0 += w * X[i, 0]
            s1 += w * X[i, 1]
            s2 += w * X[i, 2]
            s3 += w * X[i, 3]
        X0[j, 0] = s0
        X0[j, 1] = s1
        X0[j, 2] = s2
        X0[j, 3] = s3
        q00 = 0.0
        q01 = 0.0
        q02 = 0.0
        q03 = 0.0
        q11 = 0.0
        q12 = 0.0
        q13 = 0.0
        q22 = 0.0
        q23 = 0.0
        q33 = 0.0
        for i in range(n):
            w = W[i]
            if w < W_FLOOR:
                continue  # below 1e-200 the term cannot matter; skipping avoids subnormal arithmetic
            d0 = X[i, 0] - s0
            d1 = X[i, 1] - s1
            d2 = X[i, 2] - s2
            d3 = X[i, 3] - s3
            q00 += w * (P[i, 0, 0] + d0 * d0)
            q01 += w * (P[i, 0, 1] + d0 * d1)
            q02 += w * (P[i, 0, 2] + d0 * d2)
            q03 += w * (P[i, 0, 3] + d0 * d3)
            q11 += w * (P[i, 1, 1] + d1 * d1)
            q12 += w * (P[i, 1, 2] + d1 * d2)
            q13 += w * (P[i, 1, 3] + d1 * d3)
            q22 += w * (P[i, 2, 2] + d2 * d2)
            q23 += w * (P[i, 2, 3] + d2 * d3)
            q33 += w * (P[i, 3, 3] + d3 * d3)
        P0[j, 0, 0] = q00
        P0[j, 0, 1] = q01
        P0[j, 0, 2] = q02
        P0[j, 0, 3] = q03
        P0[j, 1, 1] = q11
        P0[j, 1, 2] = q12
        P0[j, 1, 3] = q13
        P0[j, 2, 2] = q22
        P0[j, 2, 3] = q23
        P0[j, 3, 3] = q33
        P0[j, 1, 0] = q01
        P0[j, 2, 0] = q02
        P0[j, 3, 0] = q03
        P0[j, 2, 1] = q12
        P0[j, 3, 1] = q13
        P0[j, 3, 2] = q23


@nb.njit(cache=True, inline="always", fastmath=FASTMATH, error_model="numpy")
def _predict(j, u, coeffs, act, scheme, nsub, Q, X0, P0, xp, Pp):
    """Eqs. (3-3), (3-4), (3-6): x_pred = f(x0, u), P_pred = F P0 F^T + Q (F has a zero 4th column)."""
    x1 = X0[j, 0]
    x2 = X0[j, 1]
    x3 = X0[j, 2]
    x4 = X0[j, 3]
    a1 = coeffs[j, 0]
    a2 = coeffs[j, 1]
    a3 = coeffs[j, 2]
    Lt = coeffs[j, 3]
    QL0 = coeffs[j, 4]
    Dp = act[0]
    A = act[1]
    M = act[2]
    V0 = act[3]
    beta = act[4]
    T = act[5]
    y1, y2, y3, y4 = _step(x1, x2, x3, x4, u, a1, a2, a3, Lt, QL0, Dp, A, M, V0, beta, T, scheme, nsub)
    J = _jac(x1, x2, x3, x4, u, a1, a2, a3, Lt, QL0, Dp, A, M, V0, beta, T, scheme, nsub)
    xp[0] = y1
    xp[1] = y2
    xp[2] = y3
    xp[3] = y4
    # F rows: [J0 J1 J2 0], [J3 J4 J5 0], [J6 J7 J8 0], [0 J9 J10 0]
    F00 = J[0]
    F01 = J[1]
    F02 = J[2]
    F10 = J[3]
    F11 = J[4]
    F12 = J[5]
    F20 = J[6]
    F21 = J[7]
    F22 = J[8]
    F31 = J[9]
    F32 = J[10]
    # G = F P0 restricted to the first three columns of F (column 4 of F is zero)
    G = Pp  # scratch: F P0 is stored in Pp, then overwritten by the result below
    for c in range(4):
        p0 = P0[j, 0, c]
        p1 = P0[j, 1, c]
        p2 = P0[j, 2, c]
        G00 = F00 * p0 + F01 * p1 + F02 * p2
        G10 = F10 * p0 + F11 * p1 + F12 * p2
        G20 = F20 * p0 + F21 * p1 + F22 * p2
        G30 = F31 * p1 + F32 * p2
        # stash FP0 column c in Pp[:, c]
        G[0, c] = G00
        G[1, c] = G10
        G[2, c] = G20
        G[3, c] = G30
    # Pp = (F P0) F^T + Q, upper triangle then mirror; rows of F as (f0, f1, f2) on columns 0..2
    r00 = G[0, 0] * F00 + G[0, 1] * F01 + G[0, 2] * F02
    r01 = G[0, 0] * F10 + G[0, 1] * F11 + G[0, 2] * F12
    r02 = G[0, 0] * F20 + G[0, 1] * F21 + G[0, 2] * F22
    r03 = G[0, 1] * F31 + G[0, 2] * F32
    r11 = G[1, 0] * F10 + G[1, 1] * F11 + G[1, 2] * F12
    r12 = G[1, 0] * F20 + G[1, 1] * F21 + G[1, 2] * F22
    r13 = G[1, 1] * F31 + G[1, 2] * F32
    r22 = G[2, 0] * F20 + G[2, 1] * F21 + G[2, 2] * F22
    r23 = G[2, 1] * F31 + G[2, 2] * F32
    r33 = G[3, 1] * F31 + G[3, 2] * F32
    Pp[0, 0] = r00 + Q[0, 0]
    Pp[0, 1] = r01 + Q[0, 1]
    Pp[0, 2] = r02 + Q[0, 2]
    Pp[0, 3] = r03 + Q[0, 3]
    Pp[1, 1] = r11 + Q[1, 1]
    Pp[1, 2] = r12 + Q[1, 2]
    Pp[1, 3] = r13 + Q[1, 3]
    Pp[2, 2] = r22 + Q[2, 2]
    Pp[2, 3] = r23 + Q[2, 3]
    Pp[3, 3] = r33 + Q[3, 3]
    Pp[1, 0] = Pp[0, 1]
    Pp[2, 0] = Pp[0, 2]
    Pp[3, 0] = Pp[0, 3]
    Pp[2, 1] = Pp[1, 2]
    Pp[3, 1] = Pp[1, 3]
    Pp[3, 2] = Pp[2, 3]


@nb.njit(cache=True, inline="always", fastmath=FASTMATH, error_model="numpy")
def _joseph_full4(Pp, K, R, Pn, AP, KR):
    """Pn = (I - K) Pp (I - K)^T + K R K^T for H = I4 (eq. 2-44), any 4x4 gain."""
    for a in range(4):
        for b in range(4):
            s = Pp[a, b]
            t = 0.0
            for c in range(4):
                s -= K[a, c] * Pp[c, b]
                t += K[a, c] * R[c, b]
            AP[a, b] = s
            KR[a, b] = t
    for a in range(4):
        for b in range(a, 4):
            s = AP[a, b]
            for c in range(4):
                s += KR[a, c] * K[b, c] - AP[a, c] * K[b, c]
            Pn[a, b] = s
            Pn[b, a] = s


@nb.njit(cache=True, inline="always", fastmath=FASTMATH, error_model="numpy")
def _joseph_diag4(Pp, k, R, Pn):
    """Joseph form for a diagonal gain diag(k) and H = I4: (1-k_a)(1-k_b)P_ab + k_a k_b R_ab."""
    for a in range(4):
        for b in range(a, 4):
            v = (1.0 - k[a]) * (1.0 - k[b]) * Pp[a, b] + k[a] * k[b] * R[a, b]
            Pn[a, b] = v
            Pn[b, a] = v


@nb.njit(cache=True, inline="always", fastmath=FASTMATH, error_model="numpy")
def _probabilities(n, cbar, ll, mu, stats):
    """Eq. (2-50)/(3-26) normalised as a log-sum-exp: mu_j = cbar_j exp(ll_j - max ll) / sum.

    Keeps cbar (and counts the sample) if no mode has a usable likelihood.
    """
    mx = -np.inf
    for j in range(n):
        if cbar[j] > 0.0 and ll[j] > mx:
            mx = ll[j]
    if not (mx > -np.inf and mx < np.inf):
        stats[2] += 1
        for j in range(n):
            mu[j] = cbar[j]
        return
    s = 0.0
    for j in range(n):
        v = 0.0
        if cbar[j] > 0.0 and ll[j] == ll[j]:
            v = cbar[j] * math.exp(ll[j] - mx)
        mu[j] = v
        s += v
    inv = 1.0 / s
    for j in range(n):
        v = mu[j] * inv
        mu[j] = v if v >= MU_FLOOR else 0.0  # flush below 1e-250 (no subnormals downstream)


@nb.njit(cache=True, inline="always", fastmath=FASTMATH, error_model="numpy")
def _combine(k, n, mu, X, mu_out, x_out):
    """Eq. (2-51)/(3-27) (state only) and the outputs of sample k."""
    s0 = 0.0
    s1 = 0.0
    s2 = 0.0
    s3 = 0.0
    for j in range(n):
        w = mu[j]
        s0 += w * X[j, 0]
        s1 += w * X[j, 1]
        s2 += w * X[j, 2]
        s3 += w * X[j, 3]
        mu_out[k, j] = w
    x_out[k, 0] = s0
    x_out[k, 1] = s1
    x_out[k, 2] = s2
    x_out[k, 3] = s3


@nb.njit(cache=True, inline="always", fastmath=FASTMATH, error_model="numpy")
def _combine_cov_aos(k, n, mu, X, P, x_out, P_out):
    """Combined covariance of sample k, eq. (2-51)/(3-27): sum_j mu_j {P_j + (x_j - x)(x_j - x)^T}."""
    for a in range(4):
        for b in range(a, 4):
            s = 0.0
            for j in range(n):
                s += mu[j] * (P[j, a, b] + (X[j, a] - x_out[k, a]) * (X[j, b] - x_out[k, b]))
            P_out[k, a, b] = s
            P_out[k, b, a] = s


@nb.njit(cache=True, inline="always", fastmath=FASTMATH, error_model="numpy")
def _combine_cov_soa(k, n, mu, Xs, Ps, x_out, P_out):
    """As :func:`_combine_cov_aos` on the structure-of-arrays state (upper triangle ``_IU``)."""
    for q in range(10):
        a = _IU[q][0]
        b = _IU[q][1]
        s = 0.0
        for j in range(n):
            s += mu[j] * (Ps[q, j] + (Xs[a, j] - x_out[k, a]) * (Xs[b, j] - x_out[k, b]))
        P_out[k, a, b] = s
        P_out[k, b, a] = s


@nb.njit(cache=True, fastmath=FASTMATH, error_model="numpy")
def _run_imm_ekf_aos(z, omega, coeffs, act, scheme, nsub, Q, R, Pi, interacting,
                X, P, E, mu, om_prev, stats, mu_out, x_out, nis_out, P_out):  # fmt: skip
    """IMM (or independent bank) of EKFs, H = eq. (6-6), over a (T, 2) measurement array."""
    T = z.shape[0]
    n = coeffs.shape[0]
    want_nis = nis_out.shape[0] > 0
    want_cov = P_out.shape[0] > 0
    cbar = np.empty(n)
    ll = np.empty(n)
    W = np.empty(n)
    X0 = np.empty((n, 4))
    P0 = np.empty((n, 4, 4))
    xp = np.empty(4)
    Pp = np.empty((4, 4))
    AP = np.empty((4, 4))
    k0 = np.empty(4)
    k1 = np.empty(4)
    R00 = R[0, 0]
    R01 = R[0, 1]
    R11 = R[1, 1]
    c_log2pi = 2.0 * _LOG_2PI
    for k in range(T):
        u = om_prev[0]
        z0, h0, c0 = _mask_channel(z[k, 0])
        z1, h1, c1 = _mask_channel(z[k, 1])
        h01 = h0 * h1
        _mix(n, Pi, mu, X, P, cbar, W, X0, P0, interacting)
        for j in range(n):
            _predict(j, u, coeffs, act, scheme, nsub, Q, X0, P0, xp, Pp)
            e0 = (z0 - xp[0]) * h0
            e1 = (z1 - xp[3]) * h1
            S00 = (Pp[0, 0] + R00) * h0 + c0
            S01 = (Pp[0, 3] + R01) * h01
            S11 = (Pp[3, 3] + R11) * h1 + c1
            # equilibrated 2x2 Cholesky: C = [[1, c], [c, 1]], L = [[1, 0], [c, l]]
            if not (S00 > 0.0 and S11 > 0.0):
                stats[0] += 1
                S00 = max(S00, 1e-300)
                S11 = max(S11, 1e-300)
            d0 = 1.0 / math.sqrt(S00)
            d1 = 1.0 / math.sqrt(S11)
            c = S01 * d0 * d1
            piv = 1.0 - c * c
            if piv < PIVOT_FLOOR:
                stats[0] += 1
                piv = PIVOT_FLOOR
            elif piv < COND_WARN:
                stats[1] += 1
            il = 1.0 / math.sqrt(piv)
            y0 = e0 * d0
            w1 = (e1 * d1 - c * y0) * il
            maha = y0 * y0 + w1 * w1
            ll[j] = -0.5 * (maha + math.log(S00 * S11 * piv) + c_log2pi)
            if want_nis:
                nis_out[k, j] = maha
            # S^-1 = D C^-1 D, C^-1 = [[1 + c^2/piv, -c/piv], [-c/piv, 1/piv]]
            ip = il * il
            Si00 = (1.0 + c * c * ip) * d0 * d0 * h0
            Si01 = -c * ip * d0 * d1 * h01
            Si11 = ip * d1 * d1 * h1
            for a in range(4):
                ph0 = Pp[a, 0]
                ph1 = Pp[a, 3]
                k0[a] = ph0 * Si00 + ph1 * Si01
                k1[a] = ph0 * Si01 + ph1 * Si11
                X[j, a] = xp[a] + k0[a] * e0 + k1[a] * e1
            # Joseph form, H selects states 0 and 3 (eq. 2-44)
            for a in range(4):
                for b in range(4):
                    AP[a, b] = Pp[a, b] - k0[a] * Pp[0, b] - k1[a] * Pp[3, b]
            for a in range(4):
                kr0 = k0[a] * R00 + k1[a] * R01
                kr1 = k0[a] * R01 + k1[a] * R11
                for b in range(a, 4):
                    v = AP[a, b] - AP[a, 0] * k0[b] - AP[a, 3] * k1[b] + kr0 * k0[b] + kr1 * k1[b]
                    P[j, a, b] = v
                    P[j, b, a] = v
            E[j, 0] = (z0 - X[j, 0]) * h0
            E[j, 1] = (z1 - X[j, 3]) * h1
        _probabilities(n, cbar, ll, mu, stats)
        _combine(k, n, mu, X, mu_out, x_out)
        if want_cov:
            _combine_cov_aos(k, n, mu, X, P, x_out, P_out)
        om_prev[0] = omega[k]


@nb.njit(cache=True, fastmath=FASTMATH, error_model="numpy")
def _run_imm_svsf_aos(z, omega, coeffs, act, scheme, nsub, Q, R, Pi, interacting, boundary, psi, gamma,
                 saturation, psi_shape, X, P, E, mu, om_prev, stats, mu_out, x_out, nis_out, P_out):  # fmt: skip
    """IMM (or independent bank) of SVSFs (H = I4, eq. 6-7) over a (T, 4) measurement array.

    Each sample is processed in phases over all modes (predict, factorise, update) so that the
    latency chains of different modes overlap in the CPU.
    """
    T = z.shape[0]
    n = coeffs.shape[0]
    want_nis = nis_out.shape[0] > 0
    want_cov = P_out.shape[0] > 0
    cbar = np.empty(n)
    ll = np.empty(n)
    W = np.empty(n)
    X0 = np.empty((n, 4))
    P0 = np.empty((n, 4, 4))
    XP = np.empty((n, 4))
    PP = np.empty((n, 4, 4))
    EE = np.empty((n, 4))
    DI = np.empty((n, 4))
    LI = np.zeros((n, 4, 4))
    SI = np.empty((n, 4, 4))
    S = np.empty((4, 4))
    L = np.zeros((4, 4))
    L2 = np.zeros((4, 4))
    Li2 = np.zeros((4, 4))
    Pinv = np.empty((4, 4))
    Pw = np.empty((4, 4))
    zk = np.empty(4)
    hk = np.empty(4)
    ck = np.empty(4)
    Dinv2 = np.empty(4)
    ab = np.empty(4)
    wid = np.empty(4)
    kd = np.empty(4)
    K = np.empty((4, 4))
    AP = np.empty((4, 4))
    KR = np.empty((4, 4))
    c_log2pi = 4.0 * _LOG_2PI
    want_si = boundary != 0
    for k in range(T):
        u = om_prev[0]
        _mix(n, Pi, mu, X, P, cbar, W, X0, P0, interacting)
        for j in range(n):  # eqs. (3-10)/(3-12): a priori step
            _predict(j, u, coeffs, act, scheme, nsub, Q, X0, P0, XP[j], PP[j])
        for a in range(4):  # missing channels (NaN): see mask_missing / the SoA kernel
            zk[a], hk[a], ck[a] = _mask_channel(z[k, a])
        for j in range(n):  # eqs. (3-11)/(3-12), likelihood (3-25 corrected)
            Pp = PP[j]
            for a in range(4):
                EE[j, a] = (zk[a] - XP[j, a]) * hk[a]
                for b in range(4):
                    S[a, b] = (Pp[a, b] + R[a, b]) * hk[a] * hk[b]
                S[a, a] += ck[a]
            det = _ldl_inv4(S, L, DI[j], LI[j], SI[j], stats, want_si)
            if want_si:
                for a in range(4):
                    for b in range(4):
                        SI[j, a, b] *= hk[a] * hk[b]
            maha = _maha4(EE[j], DI[j], LI[j])
            if det > 1e-300 and det < 1e300:
                logdet = math.log(det)
            else:
                logdet = 0.0
                for a in range(4):
                    logdet -= math.log(DI[j, a])
            ll[j] = -0.5 * (maha + logdet + c_log2pi)
            if want_nis:
                nis_out[k, j] = maha
        for j in range(n):  # gains (eqs. 3-13 / 3-20, 3-21 corrected), update, Joseph covariance
            Pp = PP[j]
            Si = SI[j]
            for a in range(4):
                ab[a] = (abs(EE[j, a]) + gamma * abs(E[j, a])) * hk[a]
            diag_gain = True
            if boundary == 0:
                for a in range(4):
                    den = abs(EE[j, a])
                    if psi[a] > den:
                        den = psi[a]
                    kd[a] = ab[a] / den
            else:
                if psi_shape == 0:
                    # diagonal of psi = S P^-1 diag(Abar): Abar_i (1 + [R P^-1]_ii)
                    for a in range(4):
                        for b in range(4):
                            Pw[a, b] = Pp[a, b] * hk[a] * hk[b]
                        Pw[a, a] += 1.0 - hk[a]
                    _ldl_inv4(Pw, L2, Dinv2, Li2, Pinv, stats, True)
                    for a in range(4):
                        s = 0.0
                        for c in range(4):
                            s += R[a, c] * Pinv[c, a]
                        wid[a] = ab[a] * (1.0 + s)
                else:
                    for a in range(4):
                        g = 0.0
                        for c in range(4):
                            g += Pp[a, c] * Si[c, a]
                        wid[a] = ab[a] / g if g > 0.0 else np.inf
                n_out = 0  # a missing channel (Abar_i = 0) is inside the layer
                for a in range(4):
                    if hk[a] != 0.0 and wid[a] >= psi[a]:
                        n_out += 1
                if saturation == 1 and n_out > 0:
                    n_out = 4
                if n_out == 4:
                    for a in range(4):
                        den = abs(EE[j, a])
                        if psi[a] > den:
                            den = psi[a]
                        kd[a] = ab[a] / den
                else:
                    diag_gain = False
                    for a in range(4):
                        if hk[a] != 0.0 and saturation == 0 and wid[a] >= psi[a]:
                            for b in range(4):
                                K[a, b] = 0.0
                            den = abs(EE[j, a])
                            if psi[a] > den:
                                den = psi[a]
                            K[a, a] = ab[a] / den
                        else:
                            for b in range(4):
                                s = 0.0
                                for c in range(4):
                                    s += Pp[a, c] * Si[c, b]
                                K[a, b] = s
            if diag_gain:
                for a in range(4):
                    X[j, a] = XP[j, a] + kd[a] * EE[j, a]
                _joseph_diag4(Pp, kd, R, P[j])
            else:
                for a in range(4):
                    s = XP[j, a]
                    for b in range(4):
                        s += K[a, b] * EE[j, b]
                    X[j, a] = s
                _joseph_full4(Pp, K, R, P[j], AP, KR)
            for a in range(4):
                E[j, a] = (zk[a] - X[j, a]) * hk[a]
        _probabilities(n, cbar, ll, mu, stats)
        _combine(k, n, mu, X, mu_out, x_out)
        if want_cov:
            _combine_cov_aos(k, n, mu, X, P, x_out, P_out)
        om_prev[0] = omega[k]


# --------------------------------------------------------------------------- SoA (vectorised) kernels
#
# Modes are the innermost, unit-stride dimension (arrays (component, mode)); every per-mode
# computation is straight-line scalar code inside ``for j in range(n)`` loops, so that the long
# dependency chains of independent modes overlap in the CPU (LLVM does not SIMD-vectorise these
# large bodies; checked in the assembly).  Symmetric 4x4 matrices are packed upper-triangle, index
# (00, 01, 02, 03, 11, 12, 13, 22, 23, 33).  Used for the ``euler`` and ``implicit`` schemes;
# ``substep`` (an inner loop per mode) runs the AoS kernels above.

_step_inl = nb.njit(cache=True, inline="always", fastmath=FASTMATH, error_model="numpy")(step_components)
_jac_inl = nb.njit(cache=True, inline="always", fastmath=FASTMATH, error_model="numpy")(jacobian_components)
_IU = ((0, 0), (0, 1), (0, 2), (0, 3), (1, 1), (1, 2), (1, 3), (2, 2), (2, 3), (3, 3))


@nb.njit(cache=True, inline="always", fastmath=FASTMATH, error_model="numpy")
def _ldl_s(s00, s01, s02, s03, s11, s12, s13, s22, s23, s33):
    """Scalar LDL^T of a packed SPD 4x4 (see :func:`_ldl_inv4`).

    Returns (i0, i1, i2, i3, m10, m20, m21, m30, m31, m32, det, bad, weak) with
    i = 1/D and m the strictly lower part of L^-1.
    """
    i0 = 1.0 / s00
    L10 = s01 * i0
    L20 = s02 * i0
    L30 = s03 * i0
    D1 = s11 - L10 * L10 * s00
    weak = D1 < COND_WARN * s11
    bad = D1 < PIVOT_FLOOR * s11
    D1 = PIVOT_FLOOR * s11 if D1 < PIVOT_FLOOR * s11 else D1
    i1 = 1.0 / D1
    L21 = (s12 - L20 * L10 * s00) * i1
    L31 = (s13 - L30 * L10 * s00) * i1
    D2 = s22 - L20 * L20 * s00 - L21 * L21 * D1
    weak = weak | (D2 < COND_WARN * s22)
    bad = bad | (D2 < PIVOT_FLOOR * s22)
    D2 = PIVOT_FLOOR * s22 if D2 < PIVOT_FLOOR * s22 else D2
    i2 = 1.0 / D2
    L32 = (s23 - L30 * L20 * s00 - L31 * L21 * D1) * i2
    D3 = s33 - L30 * L30 * s00 - L31 * L31 * D1 - L32 * L32 * D2
    weak = weak | (D3 < COND_WARN * s33)
    bad = bad | (D3 < PIVOT_FLOOR * s33)
    D3 = PIVOT_FLOOR * s33 if D3 < PIVOT_FLOOR * s33 else D3
    i3 = 1.0 / D3
    m10 = -L10
    m21 = -L21
    m20 = -L20 - L21 * m10
    m32 = -L32
    m31 = -L31 - L32 * m21
    m30 = -L30 - L31 * m10 - L32 * m20
    return i0, i1, i2, i3, m10, m20, m21, m30, m31, m32, s00 * D1 * D2 * D3, bad, weak


@nb.njit(cache=True, inline="always", fastmath=FASTMATH, error_model="numpy")
def _inv_s(i0, i1, i2, i3, m10, m20, m21, m30, m31, m32):
    """Packed S^-1 = L^-T D^-1 L^-1 from :func:`_ldl_s` output."""
    a30 = m30 * i3
    a31 = m31 * i3
    a32 = m32 * i3
    a20 = m20 * i2
    a21 = m21 * i2
    v33 = i3
    v23 = a32
    v13 = a31
    v03 = a30
    v22 = i2 + m32 * a32
    v12 = a21 + m31 * a32
    v02 = a20 + m30 * a32
    v11 = i1 + m21 * a21 + m31 * a31
    v01 = m10 * i1 + m20 * a21 + m30 * a31
    v00 = i0 + m10 * m10 * i1 + m20 * a20 + m30 * a30
    return v00, v01, v02, v03, v11, v12, v13, v22, v23, v33


@nb.njit(cache=True, inline="always", fastmath=FASTMATH, error_model="numpy")
def _mix_soa(n, Pi, mu, Xs, Ps, cbar, icb, Wm, X0, P0, interacting):
    """Eqs. (2-47)/(2-48) over modes j (vectorised): cbar, weights Wm (n, n), mixed X0 (4, n), P0 (10, n).

    Weights below W_FLOOR are set to zero (their terms are < 1e-200 relative; avoids subnormals).
    """
    for j in range(n):
        cbar[j] = 0.0
    for i in range(n):
        m = mu[i]
        for j in range(n):
            cbar[j] += Pi[i, j] * m
    if interacting == 0:
        for a in range(4):
            for j in range(n):
                X0[a, j] = Xs[a, j]
        for q in range(10):
            for j in range(n):
                P0[q, j] = Ps[q, j]
        return
    for j in range(n):
        c = cbar[j]
        icb[j] = 1.0 / c if c > 0.0 else 0.0
    for i in range(n):
        m = mu[i]
        for j in range(n):
            w = Pi[i, j] * m * icb[j]
            Wm[i, j] = w if w >= W_FLOOR else 0.0
    for j in range(n):
        s0 = 0.0
        s1 = 0.0
        s2 = 0.0
        s3 = 0.0
        for i in range(n):
            w = Wm[i, j]
            s0 += w * Xs[0, i]
            s1 += w * Xs[1, i]
            s2 += w * Xs[2, i]
            s3 += w * Xs[3, i]
        X0[0, j] = s0
        X0[1, j] = s1
        X0[2, j] = s2
        X0[3, j] = s3
        # Only the x1..x3 block of P0 is mixed: the prediction F P0 F^T never reads row / column 4
        # (column 4 of F, eq. 6-4, is zero: x4 enters f only through sign(x4), eq. 6-5), so the
        # entries 03, 13, 23, 33 of P0 are left unset (exactly what the reference's products
        # with the zero column give).  Saves 40 % of the mixing flops.
        q00 = 0.0
        q01 = 0.0
        q02 = 0.0
        q11 = 0.0
        q12 = 0.0
        q22 = 0.0
        for i in range(n):
            w = Wm[i, j]
            d0 = Xs[0, i] - s0
            d1 = Xs[1, i] - s1
            d2 = Xs[2, i] - s2
            q00 += w * (Ps[0, i] + d0 * d0)
            q01 += w * (Ps[1, i] + d0 * d1)
            q02 += w * (Ps[2, i] + d0 * d2)
            q11 += w * (Ps[4, i] + d1 * d1)
            q12 += w * (Ps[5, i] + d1 * d2)
            q22 += w * (Ps[7, i] + d2 * d2)
        P0[0, j] = q00
        P0[1, j] = q01
        P0[2, j] = q02
        P0[4, j] = q11
        P0[5, j] = q12
        P0[7, j] = q22
    for j in range(n):  # a mode with zero prior probability keeps its own estimate
        if not cbar[j] > 0.0:
            for a in range(4):
                X0[a, j] = Xs[a, j]
            for q in range(10):
                P0[q, j] = Ps[q, j]


@nb.njit(cache=True, inline="always", fastmath=FASTMATH, error_model="numpy")
def _predict_soa(n, u, C, act, scheme_code, Q, X0, P0, XP, PP):
    """Eqs. (3-3), (3-4), (3-6) for all modes: XP (4, n), packed PP (10, n)."""
    Dp = act[0]
    A = act[1]
    M = act[2]
    V0 = act[3]
    beta = act[4]
    T = act[5]
    q00 = Q[0, 0]
    q01 = Q[0, 1]
    q02 = Q[0, 2]
    q03 = Q[0, 3]
    q11 = Q[1, 1]
    q12 = Q[1, 2]
    q13 = Q[1, 3]
    q22 = Q[2, 2]
    q23 = Q[2, 3]
    q33 = Q[3, 3]
    for j in range(n):
        x1 = X0[0, j]
        x2 = X0[1, j]
        x3 = X0[2, j]
        x4 = X0[3, j]
        a1 = C[0, j]
        a2 = C[1, j]
        a3 = C[2, j]
        Lt = C[3, j]
        QL0 = C[4, j]
        if scheme_code == 1:
            y1, y2, y3, y4 = _step_inl(x1, x2, x3, x4, u, a1, a2, a3, Lt, QL0, Dp, A, M, V0, beta, T, 1, 1)
            J = _jac_inl(x1, x2, x3, x4, u, a1, a2, a3, Lt, QL0, Dp, A, M, V0, beta, T, 1, 1)
        else:
            y1, y2, y3, y4 = _step_inl(x1, x2, x3, x4, u, a1, a2, a3, Lt, QL0, Dp, A, M, V0, beta, T, 0, 1)
            J = _jac_inl(x1, x2, x3, x4, u, a1, a2, a3, Lt, QL0, Dp, A, M, V0, beta, T, 0, 1)
        XP[0, j] = y1
        XP[1, j] = y2
        XP[2, j] = y3
        XP[3, j] = y4
        F00 = J[0]
        F01 = J[1]
        F02 = J[2]
        F10 = J[3]
        F11 = J[4]
        F12 = J[5]
        F20 = J[6]
        F21 = J[7]
        F22 = J[8]
        F31 = J[9]
        F32 = J[10]
        p00 = P0[0, j]
        p01 = P0[1, j]
        p02 = P0[2, j]
        p11 = P0[4, j]
        p12 = P0[5, j]
        p22 = P0[7, j]
        # G = F P0 (column 4 of F is zero, so only the x1..x3 block of P0 is read; _mix_soa
        # mixes only that block); row r of G, columns 0..2 (column 3 only feeds F's zero column)
        g00 = F00 * p00 + F01 * p01 + F02 * p02
        g01 = F00 * p01 + F01 * p11 + F02 * p12
        g02 = F00 * p02 + F01 * p12 + F02 * p22
        g10 = F10 * p00 + F11 * p01 + F12 * p02
        g11 = F10 * p01 + F11 * p11 + F12 * p12
        g12 = F10 * p02 + F11 * p12 + F12 * p22
        g20 = F20 * p00 + F21 * p01 + F22 * p02
        g21 = F20 * p01 + F21 * p11 + F22 * p12
        g22 = F20 * p02 + F21 * p12 + F22 * p22
        g31 = F31 * p11 + F32 * p12
        g32 = F31 * p12 + F32 * p22
        PP[0, j] = g00 * F00 + g01 * F01 + g02 * F02 + q00
        PP[1, j] = g00 * F10 + g01 * F11 + g02 * F12 + q01
        PP[2, j] = g00 * F20 + g01 * F21 + g02 * F22 + q02
        PP[3, j] = g01 * F31 + g02 * F32 + q03
        PP[4, j] = g10 * F10 + g11 * F11 + g12 * F12 + q11
        PP[5, j] = g10 * F20 + g11 * F21 + g12 * F22 + q12
        PP[6, j] = g11 * F31 + g12 * F32 + q13
        PP[7, j] = g20 * F20 + g21 * F21 + g22 * F22 + q22
        PP[8, j] = g21 * F31 + g22 * F32 + q23
        PP[9, j] = g31 * F31 + g32 * F32 + q33


@nb.njit(cache=True, inline="always", fastmath=FASTMATH, error_model="numpy")
def _finish_step(k, n, cbar, ll, mu, Xs, mu_out, x_out, stats):
    """Eq. (2-50) in log-sum-exp form and eq. (2-51) (state) for sample k."""
    mx = -np.inf
    for j in range(n):
        if cbar[j] > 0.0 and ll[j] > mx:
            mx = ll[j]
    if not (mx > -np.inf and mx < np.inf):
        stats[2] += 1
        for j in range(n):
            mu[j] = cbar[j]
    else:
        s = 0.0
        for j in range(n):
            v = 0.0
            if cbar[j] > 0.0 and ll[j] == ll[j]:
                v = cbar[j] * math.exp(ll[j] - mx)
            mu[j] = v
            s += v
        inv = 1.0 / s
        for j in range(n):
            v = mu[j] * inv
            mu[j] = v if v >= MU_FLOOR else 0.0
    for a in range(4):
        s = 0.0
        for j in range(n):
            s += mu[j] * Xs[a, j]
        x_out[k, a] = s
    for j in range(n):
        mu_out[k, j] = mu[j]


@nb.njit(cache=True, inline="always")
def _to_soa(X, P, n):
    Xs = np.empty((4, n))
    Ps = np.empty((10, n))
    for j in range(n):
        for a in range(4):
            Xs[a, j] = X[j, a]
        for q in range(10):
            Ps[q, j] = P[j, _IU[q][0], _IU[q][1]]
    return Xs, Ps


@nb.njit(cache=True, inline="always")
def _from_soa(Xs, Ps, X, P, n):
    for j in range(n):
        for a in range(4):
            X[j, a] = Xs[a, j]
        for q in range(10):
            a = _IU[q][0]
            b = _IU[q][1]
            P[j, a, b] = Ps[q, j]
            P[j, b, a] = Ps[q, j]


@nb.njit(cache=True, fastmath=FASTMATH, error_model="numpy")
def run_imm_ekf(z, omega, coeffs, act, scheme, nsub, Q, R, Pi, interacting,
                X, P, E, mu, om_prev, stats, mu_out, x_out, nis_out, P_out):  # fmt: skip
    """IMM (or independent bank) of EKFs, H = eq. (6-6), over a (T, 2) measurement array."""
    if scheme == 2:
        _run_imm_ekf_aos(z, omega, coeffs, act, scheme, nsub, Q, R, Pi, interacting,
                         X, P, E, mu, om_prev, stats, mu_out, x_out, nis_out, P_out)  # fmt: skip
        return
    T = z.shape[0]
    n = coeffs.shape[0]
    want_nis = nis_out.shape[0] > 0
    want_cov = P_out.shape[0] > 0
    Xs, Ps = _to_soa(X, P, n)
    C = np.ascontiguousarray(coeffs.T)
    cbar = np.empty(n)
    icb = np.empty(n)
    Wm = np.empty((n, n))
    ll = np.empty(n)
    X0 = np.empty((4, n))
    P0 = np.zeros((10, n))  # entries 03, 13, 23, 33 are never mixed nor read (_mix_soa)
    XP = np.empty((4, n))
    PP = np.empty((10, n))
    nbad = np.zeros(n, dtype=np.int64)
    nweak = np.zeros(n, dtype=np.int64)
    dets = np.empty(n)
    R00 = R[0, 0]
    R01 = R[0, 1]
    R11 = R[1, 1]
    c_log2pi = 2.0 * _LOG_2PI
    for k in range(T):
        u = om_prev[0]
        # missing channels (NaN): H row, innovation and gain column 0, S_ii = 1/(2 pi) (mask_missing)
        z0, h0, c0 = _mask_channel(z[k, 0])
        z1, h1, c1 = _mask_channel(z[k, 1])
        h01 = h0 * h1
        _mix_soa(n, Pi, mu, Xs, Ps, cbar, icb, Wm, X0, P0, interacting)
        _predict_soa(n, u, C, act, scheme, Q, X0, P0, XP, PP)
        for j in range(n):
            p00 = PP[0, j]
            p01 = PP[1, j]
            p02 = PP[2, j]
            p03 = PP[3, j]
            p11 = PP[4, j]
            p12 = PP[5, j]
            p13 = PP[6, j]
            p22 = PP[7, j]
            p23 = PP[8, j]
            p33 = PP[9, j]
            e0 = (z0 - XP[0, j]) * h0
            e1 = (z1 - XP[3, j]) * h1
            S00 = (p00 + R00) * h0 + c0
            S01 = (p03 + R01) * h01
            S11 = (p33 + R11) * h1 + c1
            # LDL^T of the 2x2 S (scaled pivot test as in _ldl_s)
            i0 = 1.0 / S00
            l10 = S01 * i0
            D1 = S11 - l10 * S01
            nweak[j] += D1 < COND_WARN * S11
            nbad[j] += D1 < PIVOT_FLOOR * S11
            D1 = PIVOT_FLOOR * S11 if D1 < PIVOT_FLOOR * S11 else D1
            i1 = 1.0 / D1
            w1 = e1 - l10 * e0
            ll[j] = e0 * e0 * i0 + w1 * w1 * i1  # Mahalanobis term; log det added below
            dets[j] = S00 * D1
            # S^-1 = [[i0 + l10^2 i1, -l10 i1], [-l10 i1, i1]], zero on missing channels
            si00 = (i0 + l10 * l10 * i1) * h0
            si01 = -l10 * i1 * h01
            si11 = i1 * h1
            # K = P H^T S^-1, H^T picks columns 0 and 3 of P
            k00 = p00 * si00 + p03 * si01
            k01 = p00 * si01 + p03 * si11
            k10 = p01 * si00 + p13 * si01
            k11 = p01 * si01 + p13 * si11
            k20 = p02 * si00 + p23 * si01
            k21 = p02 * si01 + p23 * si11
            k30 = p03 * si00 + p33 * si01
            k31 = p03 * si01 + p33 * si11
            Xs[0, j] = XP[0, j] + k00 * e0 + k01 * e1
            Xs[1, j] = XP[1, j] + k10 * e0 + k11 * e1
            Xs[2, j] = XP[2, j] + k20 * e0 + k21 * e1
            Xs[3, j] = XP[3, j] + k30 * e0 + k31 * e1
            # Joseph: A = I - K H, AP = A P (rows), Pn = AP A^T + K R K^T
            # AP[a, b] = P[a, b] - K[a,0] P[0, b] - K[a,1] P[3, b]
            a00 = p00 - k00 * p00 - k01 * p03
            a01 = p01 - k00 * p01 - k01 * p13
            a02 = p02 - k00 * p02 - k01 * p23
            a03 = p03 - k00 * p03 - k01 * p33
            a10 = p01 - k10 * p00 - k11 * p03
            a11 = p11 - k10 * p01 - k11 * p13
            a12 = p12 - k10 * p02 - k11 * p23
            a13 = p13 - k10 * p03 - k11 * p33
            a20 = p02 - k20 * p00 - k21 * p03
            a21 = p12 - k20 * p01 - k21 * p13
            a22 = p22 - k20 * p02 - k21 * p23
            a23 = p23 - k20 * p03 - k21 * p33
            a30 = p03 - k30 * p00 - k31 * p03
            a31 = p13 - k30 * p01 - k31 * p13
            a32 = p23 - k30 * p02 - k31 * p23
            a33 = p33 - k30 * p03 - k31 * p33
            r0 = k00 * R00 + k01 * R01
            r1 = k00 * R01 + k01 * R11
            s0 = k10 * R00 + k11 * R01
            s1 = k10 * R01 + k11 * R11
            t0 = k20 * R00 + k21 * R01
            t1 = k20 * R01 + k21 * R11
            v0 = k30 * R00 + k31 * R01
            v1 = k30 * R01 + k31 * R11
            # (AP) A^T [a, b] = AP[a, b] - AP[a, 0] K[b, 0] - AP[a, 3] K[b, 1]
            Ps[0, j] = a00 - a00 * k00 - a03 * k01 + r0 * k00 + r1 * k01
            Ps[1, j] = a01 - a00 * k10 - a03 * k11 + r0 * k10 + r1 * k11
            Ps[2, j] = a02 - a00 * k20 - a03 * k21 + r0 * k20 + r1 * k21
            Ps[3, j] = a03 - a00 * k30 - a03 * k31 + r0 * k30 + r1 * k31
            Ps[4, j] = a11 - a10 * k10 - a13 * k11 + s0 * k10 + s1 * k11
            Ps[5, j] = a12 - a10 * k20 - a13 * k21 + s0 * k20 + s1 * k21
            Ps[6, j] = a13 - a10 * k30 - a13 * k31 + s0 * k30 + s1 * k31
            Ps[7, j] = a22 - a20 * k20 - a23 * k21 + t0 * k20 + t1 * k21
            Ps[8, j] = a23 - a20 * k30 - a23 * k31 + t0 * k30 + t1 * k31
            Ps[9, j] = a33 - a30 * k30 - a33 * k31 + v0 * k30 + v1 * k31
            _ = a21 + a31 + a32  # lower part of AP is not needed for the upper triangle
        if want_nis:
            for j in range(n):
                nis_out[k, j] = ll[j]
        for j in range(n):  # log det S (libm call, kept out of the vectorised loop)
            ll[j] = -0.5 * (ll[j] + math.log(dets[j]) + c_log2pi)
        _finish_step(k, n, cbar, ll, mu, Xs, mu_out, x_out, stats)
        if want_cov:
            _combine_cov_soa(k, n, mu, Xs, Ps, x_out, P_out)
        om_prev[0] = omega[k]
    _from_soa(Xs, Ps, X, P, n)
    if T > 0:
        zl0, hl0, _c0 = _mask_channel(z[T - 1, 0])
        zl1, hl1, _c1 = _mask_channel(z[T - 1, 1])
        for j in range(n):
            E[j, 0] = (zl0 - X[j, 0]) * hl0
            E[j, 1] = (zl1 - X[j, 3]) * hl1
    for j in range(n):
        stats[0] += nbad[j]
        stats[1] += nweak[j]


@nb.njit(cache=True, fastmath=FASTMATH, error_model="numpy")
def run_imm_svsf(z, omega, coeffs, act, scheme, nsub, Q, R, Pi, interacting, boundary, psi, gamma,
                 saturation, psi_shape, X, P, E, mu, om_prev, stats, mu_out, x_out, nis_out, P_out):  # fmt: skip
    """IMM (or independent bank) of SVSFs (H = I4, eq. 6-7) over a (T, 4) measurement array."""
    if scheme == 2:
        _run_imm_svsf_aos(z, omega, coeffs, act, scheme, nsub, Q, R, Pi, interacting, boundary, psi, gamma,
                          saturation, psi_shape, X, P, E, mu, om_prev, stats, mu_out, x_out, nis_out, P_out)  # fmt: skip
        return
    T = z.shape[0]
    n = coeffs.shape[0]
    want_nis = nis_out.shape[0] > 0
    want_cov = P_out.shape[0] > 0
    Xs, Ps = _to_soa(X, P, n)
    Es = np.empty((4, n))
    for j in range(n):
        for a in range(4):
            Es[a, j] = E[j, a]
    C = np.ascontiguousarray(coeffs.T)
    cbar = np.empty(n)
    icb = np.empty(n)
    Wm = np.empty((n, n))
    ll = np.empty(n)
    X0 = np.empty((4, n))
    P0 = np.zeros((10, n))  # entries 03, 13, 23, 33 are never mixed nor read (_mix_soa)
    XP = np.empty((4, n))
    PP = np.empty((10, n))
    nbad = np.zeros(n, dtype=np.int64)
    nweak = np.zeros(n, dtype=np.int64)
    r00 = R[0, 0]
    r01 = R[0, 1]
    r02 = R[0, 2]
    r03 = R[0, 3]
    r11 = R[1, 1]
    r12 = R[1, 2]
    r13 = R[1, 3]
    r22 = R[2, 2]
    r23 = R[2, 3]
    r33 = R[3, 3]
    ps0 = psi[0]
    ps1 = psi[1]
    ps2 = psi[2]
    ps3 = psi[3]
    c_log2pi = 4.0 * _LOG_2PI
    vbl = boundary != 0
    for k in range(T):
        u = om_prev[0]
        # missing channels (NaN): zero innovation, Abar, gain row and column; S_ii = 1/(2 pi)
        z0, h0, c0 = _mask_channel(z[k, 0])
        z1, h1, c1 = _mask_channel(z[k, 1])
        z2, h2, c2 = _mask_channel(z[k, 2])
        z3, h3, c3 = _mask_channel(z[k, 3])
        h01 = h0 * h1
        h02 = h0 * h2
        h03 = h0 * h3
        h12 = h1 * h2
        h13 = h1 * h3
        h23 = h2 * h3
        g0 = 1.0 - h0  # unit diagonal of the padded P block for the VBL widths
        g1 = 1.0 - h1
        g2 = 1.0 - h2
        g3 = 1.0 - h3
        m0 = h0 == 0.0
        m1 = h1 == 0.0
        m2 = h2 == 0.0
        m3 = h3 == 0.0
        _mix_soa(n, Pi, mu, Xs, Ps, cbar, icb, Wm, X0, P0, interacting)
        _predict_soa(n, u, C, act, scheme, Q, X0, P0, XP, PP)
        for j in range(n):
            p00 = PP[0, j]
            p01 = PP[1, j]
            p02 = PP[2, j]
            p03 = PP[3, j]
            p11 = PP[4, j]
            p12 = PP[5, j]
            p13 = PP[6, j]
            p22 = PP[7, j]
            p23 = PP[8, j]
            p33 = PP[9, j]
            e0 = (z0 - XP[0, j]) * h0
            e1 = (z1 - XP[1, j]) * h1
            e2 = (z2 - XP[2, j]) * h2
            e3 = (z3 - XP[3, j]) * h3
            i0, i1, i2, i3, m10, m20, m21, m30, m31, m32, det, bad, weak = _ldl_s(
                (p00 + r00) * h0 + c0, (p01 + r01) * h01, (p02 + r02) * h02, (p03 + r03) * h03,
                (p11 + r11) * h1 + c1, (p12 + r12) * h12, (p13 + r13) * h13,
                (p22 + r22) * h2 + c2, (p23 + r23) * h23, (p33 + r33) * h3 + c3,
            )  # fmt: skip
            nbad[j] += bad
            nweak[j] += weak
            w1 = m10 * e0 + e1
            w2 = m20 * e0 + m21 * e1 + e2
            w3 = m30 * e0 + m31 * e1 + m32 * e2 + e3
            maha = e0 * e0 * i0 + w1 * w1 * i1 + w2 * w2 * i2 + w3 * w3 * i3
            ll[j] = maha  # log det added below (scalar libm call)
            PP[0, j] = det  # reuse: det of S is needed for the likelihood only
            b0 = (abs(e0) + gamma * abs(Es[0, j])) * h0
            b1 = (abs(e1) + gamma * abs(Es[1, j])) * h1
            b2 = (abs(e2) + gamma * abs(Es[2, j])) * h2
            b3 = (abs(e3) + gamma * abs(Es[3, j])) * h3
            # saturated (SVSF) diagonal gain Abar_i / max(|E_i|, psi_i), eq. (2-43) corrected
            d0 = b0 / (abs(e0) if abs(e0) > ps0 else ps0)
            d1 = b1 / (abs(e1) if abs(e1) > ps1 else ps1)
            d2 = b2 / (abs(e2) if abs(e2) > ps2 else ps2)
            d3 = b3 / (abs(e3) if abs(e3) > ps3 else ps3)
            if not vbl:
                x0n = XP[0, j] + d0 * e0
                x1n = XP[1, j] + d1 * e1
                x2n = XP[2, j] + d2 * e2
                x3n = XP[3, j] + d3 * e3
                Ps[0, j] = (1.0 - d0) * (1.0 - d0) * p00 + d0 * d0 * r00
                Ps[1, j] = (1.0 - d0) * (1.0 - d1) * p01 + d0 * d1 * r01
                Ps[2, j] = (1.0 - d0) * (1.0 - d2) * p02 + d0 * d2 * r02
                Ps[3, j] = (1.0 - d0) * (1.0 - d3) * p03 + d0 * d3 * r03
                Ps[4, j] = (1.0 - d1) * (1.0 - d1) * p11 + d1 * d1 * r11
                Ps[5, j] = (1.0 - d1) * (1.0 - d2) * p12 + d1 * d2 * r12
                Ps[6, j] = (1.0 - d1) * (1.0 - d3) * p13 + d1 * d3 * r13
                Ps[7, j] = (1.0 - d2) * (1.0 - d2) * p22 + d2 * d2 * r22
                Ps[8, j] = (1.0 - d2) * (1.0 - d3) * p23 + d2 * d3 * r23
                Ps[9, j] = (1.0 - d3) * (1.0 - d3) * p33 + d3 * d3 * r33
            else:
                s00, s01, s02, s03, s11, s12, s13, s22, s23, s33 = _inv_s(i0, i1, i2, i3, m10, m20, m21, m30, m31, m32)
                # P H_m^T S_m^-1 = P (S_m^-1 with the missing rows / columns zeroed)
                s00 *= h0
                s01 *= h01
                s02 *= h02
                s03 *= h03
                s11 *= h1
                s12 *= h12
                s13 *= h13
                s22 *= h2
                s23 *= h23
                s33 *= h3
                # Kalman gain K = P S^-1 (full 4x4, P and S^-1 symmetric)
                k00 = p00 * s00 + p01 * s01 + p02 * s02 + p03 * s03
                k01 = p00 * s01 + p01 * s11 + p02 * s12 + p03 * s13
                k02 = p00 * s02 + p01 * s12 + p02 * s22 + p03 * s23
                k03 = p00 * s03 + p01 * s13 + p02 * s23 + p03 * s33
                k10 = p01 * s00 + p11 * s01 + p12 * s02 + p13 * s03
                k11 = p01 * s01 + p11 * s11 + p12 * s12 + p13 * s13
                k12 = p01 * s02 + p11 * s12 + p12 * s22 + p13 * s23
                k13 = p01 * s03 + p11 * s13 + p12 * s23 + p13 * s33
                k20 = p02 * s00 + p12 * s01 + p22 * s02 + p23 * s03
                k21 = p02 * s01 + p12 * s11 + p22 * s12 + p23 * s13
                k22 = p02 * s02 + p12 * s12 + p22 * s22 + p23 * s23
                k23 = p02 * s03 + p12 * s13 + p22 * s23 + p23 * s33
                k30 = p03 * s00 + p13 * s01 + p23 * s02 + p33 * s03
                k31 = p03 * s01 + p13 * s11 + p23 * s12 + p33 * s13
                k32 = p03 * s02 + p13 * s12 + p23 * s22 + p33 * s23
                k33 = p03 * s03 + p13 * s13 + p23 * s23 + p33 * s33
                # VBL widths (eq. 2-46 corrected)
                if psi_shape == 0:
                    j0, j1, j2, j3, n10, n20, n21, n30, n31, n32, _d, bad2, weak2 = _ldl_s(
                        p00 * h0 + g0, p01 * h01, p02 * h02, p03 * h03, p11 * h1 + g1,
                        p12 * h12, p13 * h13, p22 * h2 + g2, p23 * h23, p33 * h3 + g3,
                    )  # fmt: skip
                    nbad[j] += bad2
                    nweak[j] += weak2
                    q00, q01, q02, q03, q11, q12, q13, q22, q23, q33 = _inv_s(
                        j0, j1, j2, j3, n10, n20, n21, n30, n31, n32
                    )
                    # Abar_i (1 + [R P^-1]_ii)
                    w0 = b0 * (1.0 + r00 * q00 + r01 * q01 + r02 * q02 + r03 * q03)
                    wd1 = b1 * (1.0 + r01 * q01 + r11 * q11 + r12 * q12 + r13 * q13)
                    wd2 = b2 * (1.0 + r02 * q02 + r12 * q12 + r22 * q22 + r23 * q23)
                    wd3 = b3 * (1.0 + r03 * q03 + r13 * q13 + r23 * q23 + r33 * q33)
                else:
                    w0 = b0 / k00 if k00 > 0.0 else np.inf
                    wd1 = b1 / k11 if k11 > 0.0 else np.inf
                    wd2 = b2 / k22 if k22 > 0.0 else np.inf
                    wd3 = b3 / k33 if k33 > 0.0 else np.inf
                o0 = (w0 >= ps0) & (not m0)
                o1 = (wd1 >= ps1) & (not m1)
                o2 = (wd2 >= ps2) & (not m2)
                o3 = (wd3 >= ps3) & (not m3)
                if saturation == 1:
                    anyo = o0 | o1 | o2 | o3
                    o0 = anyo
                    o1 = anyo
                    o2 = anyo
                    o3 = anyo
                # gain actually used: Kalman rows inside the layer, saturated SVSF rows outside
                k00 = d0 if o0 else k00
                k01 = 0.0 if o0 else k01
                k02 = 0.0 if o0 else k02
                k03 = 0.0 if o0 else k03
                k10 = 0.0 if o1 else k10
                k11 = d1 if o1 else k11
                k12 = 0.0 if o1 else k12
                k13 = 0.0 if o1 else k13
                k20 = 0.0 if o2 else k20
                k21 = 0.0 if o2 else k21
                k22 = d2 if o2 else k22
                k23 = 0.0 if o2 else k23
                k30 = 0.0 if o3 else k30
                k31 = 0.0 if o3 else k31
                k32 = 0.0 if o3 else k32
                k33 = d3 if o3 else k33
                x0n = XP[0, j] + k00 * e0 + k01 * e1 + k02 * e2 + k03 * e3
                x1n = XP[1, j] + k10 * e0 + k11 * e1 + k12 * e2 + k13 * e3
                x2n = XP[2, j] + k20 * e0 + k21 * e1 + k22 * e2 + k23 * e3
                x3n = XP[3, j] + k30 * e0 + k31 * e1 + k32 * e2 + k33 * e3
                # Joseph form with H = I: A = I - K; AP = A P; Pn = AP A^T + K R K^T
                A00 = 1.0 - k00
                A11 = 1.0 - k11
                A22 = 1.0 - k22
                A33 = 1.0 - k33
                ap00 = A00 * p00 - k01 * p01 - k02 * p02 - k03 * p03
                ap01 = A00 * p01 - k01 * p11 - k02 * p12 - k03 * p13
                ap02 = A00 * p02 - k01 * p12 - k02 * p22 - k03 * p23
                ap03 = A00 * p03 - k01 * p13 - k02 * p23 - k03 * p33
                ap10 = -k10 * p00 + A11 * p01 - k12 * p02 - k13 * p03
                ap11 = -k10 * p01 + A11 * p11 - k12 * p12 - k13 * p13
                ap12 = -k10 * p02 + A11 * p12 - k12 * p22 - k13 * p23
                ap13 = -k10 * p03 + A11 * p13 - k12 * p23 - k13 * p33
                ap20 = -k20 * p00 - k21 * p01 + A22 * p02 - k23 * p03
                ap21 = -k20 * p01 - k21 * p11 + A22 * p12 - k23 * p13
                ap22 = -k20 * p02 - k21 * p12 + A22 * p22 - k23 * p23
                ap23 = -k20 * p03 - k21 * p13 + A22 * p23 - k23 * p33
                ap30 = -k30 * p00 - k31 * p01 - k32 * p02 + A33 * p03
                ap31 = -k30 * p01 - k31 * p11 - k32 * p12 + A33 * p13
                ap32 = -k30 * p02 - k31 * p12 - k32 * p22 + A33 * p23
                ap33 = -k30 * p03 - k31 * p13 - k32 * p23 + A33 * p33
                # KR = K R (rows of K times symmetric R)
                kr00 = k00 * r00 + k01 * r01 + k02 * r02 + k03 * r03
                kr01 = k00 * r01 + k01 * r11 + k02 * r12 + k03 * r13
                kr02 = k00 * r02 + k01 * r12 + k02 * r22 + k03 * r23
                kr03 = k00 * r03 + k01 * r13 + k02 * r23 + k03 * r33
                kr10 = k10 * r00 + k11 * r01 + k12 * r02 + k13 * r03
                kr11 = k10 * r01 + k11 * r11 + k12 * r12 + k13 * r13
                kr12 = k10 * r02 + k11 * r12 + k12 * r22 + k13 * r23
                kr13 = k10 * r03 + k11 * r13 + k12 * r23 + k13 * r33
                kr20 = k20 * r00 + k21 * r01 + k22 * r02 + k23 * r03
                kr21 = k20 * r01 + k21 * r11 + k22 * r12 + k23 * r13
                kr22 = k20 * r02 + k21 * r12 + k22 * r22 + k23 * r23
                kr23 = k20 * r03 + k21 * r13 + k22 * r23 + k23 * r33
                kr30 = k30 * r00 + k31 * r01 + k32 * r02 + k33 * r03
                kr31 = k30 * r01 + k31 * r11 + k32 * r12 + k33 * r13
                kr32 = k30 * r02 + k31 * r12 + k32 * r22 + k33 * r23
                kr33 = k30 * r03 + k31 * r13 + k32 * r23 + k33 * r33
                # Pn[a, b] = sum_c AP[a, c] A[b, c] + sum_c KR[a, c] K[b, c], A = I - K
                Ps[0, j] = (ap00 * A00 - ap01 * k01 - ap02 * k02 - ap03 * k03
                            + kr00 * k00 + kr01 * k01 + kr02 * k02 + kr03 * k03)  # fmt: skip
                Ps[1, j] = (-ap00 * k10 + ap01 * A11 - ap02 * k12 - ap03 * k13
                            + kr00 * k10 + kr01 * k11 + kr02 * k12 + kr03 * k13)  # fmt: skip
                Ps[2, j] = (-ap00 * k20 - ap01 * k21 + ap02 * A22 - ap03 * k23
                            + kr00 * k20 + kr01 * k21 + kr02 * k22 + kr03 * k23)  # fmt: skip
                Ps[3, j] = (-ap00 * k30 - ap01 * k31 - ap02 * k32 + ap03 * A33
                            + kr00 * k30 + kr01 * k31 + kr02 * k32 + kr03 * k33)  # fmt: skip
                Ps[4, j] = (-ap10 * k10 + ap11 * A11 - ap12 * k12 - ap13 * k13
                            + kr10 * k10 + kr11 * k11 + kr12 * k12 + kr13 * k13)  # fmt: skip
                Ps[5, j] = (-ap10 * k20 - ap11 * k21 + ap12 * A22 - ap13 * k23
                            + kr10 * k20 + kr11 * k21 + kr12 * k22 + kr13 * k23)  # fmt: skip
                Ps[6, j] = (-ap10 * k30 - ap11 * k31 - ap12 * k32 + ap13 * A33
                            + kr10 * k30 + kr11 * k31 + kr12 * k32 + kr13 * k33)  # fmt: skip
                Ps[7, j] = (-ap20 * k20 - ap21 * k21 + ap22 * A22 - ap23 * k23
                            + kr20 * k20 + kr21 * k21 + kr22 * k22 + kr23 * k23)  # fmt: skip
                Ps[8, j] = (-ap20 * k30 - ap21 * k31 - ap22 * k32 + ap23 * A33
                            + kr20 * k30 + kr21 * k31 + kr22 * k32 + kr23 * k33)  # fmt: skip
                Ps[9, j] = (-ap30 * k30 - ap31 * k31 - ap32 * k32 + ap33 * A33
                            + kr30 * k30 + kr31 * k31 + kr32 * k32 + kr33 * k33)  # fmt: skip
            Xs[0, j] = x0n
            Xs[1, j] = x1n
            Xs[2, j] = x2n
            Xs[3, j] = x3n
            Es[0, j] = (z0 - x0n) * h0
            Es[1, j] = (z1 - x1n) * h1
            Es[2, j] = (z2 - x2n) * h2
            Es[3, j] = (z3 - x3n) * h3
        if want_nis:
            for j in range(n):
                nis_out[k, j] = ll[j]
        for j in range(n):  # log det S (libm call, kept out of the vectorised loop)
            det = PP[0, j]
            ll[j] = -0.5 * (ll[j] + math.log(det) + c_log2pi)
        _finish_step(k, n, cbar, ll, mu, Xs, mu_out, x_out, stats)
        if want_cov:
            _combine_cov_soa(k, n, mu, Xs, Ps, x_out, P_out)
        om_prev[0] = omega[k]
    _from_soa(Xs, Ps, X, P, n)
    for j in range(n):
        for a in range(4):
            E[j, a] = Es[a, j]
        stats[0] += nbad[j]
        stats[1] += nweak[j]


@nb.njit(cache=True, error_model="numpy")
def moving_average(history, x, window, out):
    """Trailing moving average of ``x`` (T, n) continuing ``history`` (H, n), running sums.

    ``out[k]`` is the mean of the last ``min(H + k + 1, window)`` rows of the concatenation
    ``[history; x]`` ending at ``x[k]``.  O(1) per sample: the window sum is updated by
    adding the new row and subtracting the one that leaves; every ``window`` samples it is
    recomputed from scratch so that rounding does not accumulate over long runs.
    """
    H = history.shape[0]
    T = x.shape[0]
    n = x.shape[1]
    s = np.zeros(n)
    lo = H - window + 1 if H - window + 1 > 0 else 0
    for i in range(lo, H):
        for c in range(n):
            s[c] += history[i, c]
    for k in range(T):
        i = H + k  # index in the concatenation
        j = i - window  # row leaving the window
        if k % window == window - 1:
            # exact re-summation of rows i - window + 1 .. i
            a = i - window + 1 if i - window + 1 > 0 else 0
            for c in range(n):
                s[c] = 0.0
            for r in range(a, i + 1):
                for c in range(n):
                    s[c] += history[r, c] if r < H else x[r - H, c]
        else:
            for c in range(n):
                s[c] += x[k, c]
                if j >= 0:
                    s[c] -= history[j, c] if j < H else x[j - H, c]
        cnt = i + 1 if i + 1 < window else window
        inv = 1.0 / cnt
        for c in range(n):
            out[k, c] = s[c] * inv
