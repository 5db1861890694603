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

_step = nb.njit(cache=True, fastmath=FASTMATH)(step_components)
_jac = nb.njit(cache=True, fastmath=FASTMATH)(jacobian_components)


@nb.njit(cache=True, inline="always", fastmath=FASTMATH)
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


@nb.njit(cache=True, inline="always", fastmath=FASTMATH)
def _maha4(e, Dinv, Li):
    """e^T S^-1 e = sum_i (L^-1 e)_i^2 / D_i."""
    w0 = e[0]
    w1 = Li[1, 0] * e[0] + e[1]
    w2 = Li[2, 0] * e[0] + Li[2, 1] * e[1] + e[2]
    w3 = Li[3, 0] * e[0] + Li[3, 1] * e[1] + Li[3, 2] * e[2] + e[3]
    return w0 * w0 * Dinv[0] + w1 * w1 * Dinv[1] + w2 * w2 * Dinv[2] + w3 * w3 * Dinv[3]


@nb.njit(cache=True, inline="always", fastmath=FASTMATH)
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


@nb.njit(cache=True, inline="always", fastmath=FASTMATH)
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


@nb.njit(cache=True, inline="always", fastmath=FASTMATH)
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


@nb.njit(cache=True, inline="always", fastmath=FASTMATH)
def _joseph_diag4(Pp, k, R, Pn):
    """Joseph form for a diagonal gain diag(k) and H = I4: (1-k_a)(1-k_b)P_ab + k_a k_b R_ab."""
    for a in range(4):
        for b in range(a, 4):
            v = (1.0 - k[a]) * (1.0 - k[b]) * Pp[a, b] + k[a] * k[b] * R[a, b]
            Pn[a, b] = v
            Pn[b, a] = v


@nb.njit(cache=True, inline="always", fastmath=FASTMATH)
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


@nb.njit(cache=True, inline="always", fastmath=FASTMATH)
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


@nb.njit(cache=True, fastmath=FASTMATH)
def run_imm_ekf(z, omega, coeffs, act, scheme, nsub, Q, R, Pi, interacting,
                X, P, E, mu, om_prev, stats, mu_out, x_out):  # fmt: skip
    """IMM (or independent bank) of EKFs, H = eq. (6-6), over a (T, 2) measurement array."""
    T = z.shape[0]
    n = coeffs.shape[0]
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
        z0 = z[k, 0]
        z1 = z[k, 1]
        _mix(n, Pi, mu, X, P, cbar, W, X0, P0, interacting)
        for j in range(n):
            _predict(j, u, coeffs, act, scheme, nsub, Q, X0, P0, xp, Pp)
            e0 = z0 - xp[0]
            e1 = z1 - xp[3]
            S00 = Pp[0, 0] + R00
            S01 = Pp[0, 3] + R01
            S11 = Pp[3, 3] + R11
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
            # S^-1 = D C^-1 D, C^-1 = [[1 + c^2/piv, -c/piv], [-c/piv, 1/piv]]
            ip = il * il
            Si00 = (1.0 + c * c * ip) * d0 * d0
            Si01 = -c * ip * d0 * d1
            Si11 = ip * d1 * d1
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
            E[j, 0] = z0 - X[j, 0]
            E[j, 1] = z1 - X[j, 3]
        _probabilities(n, cbar, ll, mu, stats)
        _combine(k, n, mu, X, mu_out, x_out)
        om_prev[0] = omega[k]


@nb.njit(cache=True, fastmath=FASTMATH)
def run_imm_svsf(z, omega, coeffs, act, scheme, nsub, Q, R, Pi, interacting, boundary, psi, gamma,
                 saturation, psi_shape, X, P, E, mu, om_prev, stats, mu_out, x_out):  # fmt: skip
    """IMM (or independent bank) of SVSFs (H = I4, eq. 6-7) over a (T, 4) measurement array.

    Each sample is processed in phases over all modes (predict, factorise, update) so that the
    latency chains of different modes overlap in the CPU.
    """
    T = z.shape[0]
    n = coeffs.shape[0]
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
        for j in range(n):  # eqs. (3-11)/(3-12), likelihood (3-25 corrected)
            Pp = PP[j]
            for a in range(4):
                EE[j, a] = z[k, a] - XP[j, a]
                for b in range(4):
                    S[a, b] = Pp[a, b] + R[a, b]
            det = _ldl_inv4(S, L, DI[j], LI[j], SI[j], stats, want_si)
            maha = _maha4(EE[j], DI[j], LI[j])
            if det > 1e-300 and det < 1e300:
                logdet = math.log(det)
            else:
                logdet = 0.0
                for a in range(4):
                    logdet -= math.log(DI[j, a])
            ll[j] = -0.5 * (maha + logdet + c_log2pi)
        for j in range(n):  # gains (eqs. 3-13 / 3-20, 3-21 corrected), update, Joseph covariance
            Pp = PP[j]
            Si = SI[j]
            for a in range(4):
                ab[a] = abs(EE[j, a]) + gamma * abs(E[j, a])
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
                    _ldl_inv4(Pp, L2, Dinv2, Li2, Pinv, stats, True)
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
                n_out = 0
                for a in range(4):
                    if wid[a] >= psi[a]:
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
                        if saturation == 0 and wid[a] >= psi[a]:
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
                E[j, a] = z[k, a] - X[j, a]
        _probabilities(n, cbar, ll, mu, stats)
        _combine(k, n, mu, X, mu_out, x_out)
        om_prev[0] = omega[k]
