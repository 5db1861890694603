"""Compiled (numba) fast path of the IMM / filter bank, one njit call per run or chunk.

The same algorithm as the NumPy reference (:mod:`ehafdd.filters.kalman`,
:mod:`ehafdd.filters.svsf`, :mod:`ehafdd.filters.ukf`, :mod:`ehafdd.filters.sif`,
:mod:`ehafdd.imm`) with the 4x4 / 2x2 linear algebra written out by hand on
preallocated buffers: no ``np.linalg`` and no allocation inside the time loop.  The model
step and Jacobian are the functions of :mod:`ehafdd.model` compiled as they are
(``numba.njit(step_components)``), so eq. (6-4) has one implementation.

One kernel family
-----------------
Every strategy runs through one driver: :func:`_run_bank` allocates the buffers and
converts the state to the layout below, and the time loop :func:`_bank_steps`, per
sample, masks missing channels, mixes (eqs. 2-47/2-48), predicts every mode, updates
every mode, turns the innovations into log-likelihoods, normalises the mode
probabilities (log-sum-exp) and combines.  The time loop is compiled without numba's
reference counting (it allocates nothing): with it, each array handed to an inlined
helper costs an atomic increment and decrement per sample, which was a fifth of the
kernels' time.  Two switches select the pieces:

``predictor``
    0 = linearised prediction x = f(x0, u), P = F P0 F^T + Q (EKF, SVSF, SIF), any
    discretisation of :mod:`ehafdd.model` (``scheme`` 0 euler, 1 implicit, 2 ``nsub``
    forward-Euler sub-steps; the sub-stepped scheme has the same Jacobian structure, so
    it shares the code); 1 = unscented prediction (UKF: 2n+1 sigma points through f).
``updater``
    0 = Kalman update with H of eq. (6-6) (EKF, UKF: the measurement is linear, so the
    unscented transform of the update is exact and equals the Kalman update);
    1 = the switching-gain update with H = I4 of eq. (6-7): SVSF (FBL / VBL) and the
    sliding innovation filter (the FBL gain with no memory term, gamma = 0).

Modes are the innermost, unit-stride dimension (arrays (component, mode)); every per-mode
computation is straight-line scalar code inside ``for j in range(n)`` loops, so that the
long dependency chains of independent modes overlap in the CPU.  Symmetric 4x4 matrices
are packed upper-triangle, index (00, 01, 02, 03, 11, 12, 13, 22, 23, 33) (:data:`_IU`).
The repeated algebra (packed loads, S^-1 from an LDL^T, general x symmetric products,
Joseph forms) lives in small ``inline='always'`` helpers that numba inlines at the IR
level, so the compiled loops are those of hand-written code.

State arrays (modified in place, so a chunked run carries its state):

``X`` (n, 4) mode means, ``P`` (n, 4, 4) mode covariances, ``E`` (n, m) a posteriori
errors (SVSF memory), ``mu`` (n,) mode probabilities, ``om_prev`` (1,) the input of the
previous sample, ``stats`` (3,) int64 counters: repaired non-PD factorisations,
ill-conditioned factorisations, steps with non-finite likelihoods.

Each bank kernel has an ``*_orifice`` twin for banks whose leakage law has the orifice
term (:class:`ehafdd.params.LeakageLevel`): the same loops with that branch of the model
(:func:`_model_args`), compiled only when such a bank runs, so that the eq. (6-5) kernels
are the code they always were.  The plain kernels refuse a bank with an orifice term.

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

__all__ = [
    "run_imm_ekf",
    "run_imm_svsf",
    "run_imm_ukf",
    "run_imm_sif",
    "run_imm_ekf_orifice",
    "run_imm_svsf_orifice",
    "run_imm_ukf_orifice",
    "run_imm_sif_orifice",
    "PIVOT_FLOOR",
    "COND_WARN",
]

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

#: Predictor codes of :func:`_run_bank`.
PRED_LINEARISED = 0
PRED_UNSCENTED = 1
#: Updater codes of :func:`_run_bank`.
UPD_KALMAN_H2 = 0
UPD_SWITCHING_H4 = 1

_IU = ((0, 0), (0, 1), (0, 2), (0, 3), (1, 1), (1, 2), (1, 3), (2, 2), (2, 3), (3, 3))

_inline = nb.njit(cache=True, inline="always", fastmath=FASTMATH, error_model="numpy")
_step_inl = _inline(step_components)
_jac_inl = _inline(jacobian_components)


# --------------------------------------------------------------------------- shared algebra


@_inline
def _mask_channel(zi):
    """(z_i or 0, 1 if observed else 0, 0 if observed else 1/(2 pi)) for a measurement that may be NaN."""
    if zi == zi:
        return zi, 1.0, 0.0
    return 0.0, 0.0, MISSING_R


@_inline
def _load10(A, j):
    """The packed symmetric matrix of mode j, column j of a (10, n) array."""
    return A[0, j], A[1, j], A[2, j], A[3, j], A[4, j], A[5, j], A[6, j], A[7, j], A[8, j], A[9, j]


@_inline
def _store10(A, j, v):
    """Column j of a (10, n) array from a packed 10-tuple."""
    A[0, j] = v[0]
    A[1, j] = v[1]
    A[2, j] = v[2]
    A[3, j] = v[3]
    A[4, j] = v[4]
    A[5, j] = v[5]
    A[6, j] = v[6]
    A[7, j] = v[7]
    A[8, j] = v[8]
    A[9, j] = v[9]


@_inline
def _ldl_s(s00, s01, s02, s03, s11, s12, s13, s22, s23, s33):
    """Square-root-free Cholesky S = L D L^T of a packed SPD 4x4 (L unit lower), unrolled.

    Returns (i0, i1, i2, i3, m10, m20, m21, m30, m31, m32, det, bad, weak) with i = 1/D,
    m the strictly lower part of L^-1 and det = prod D.  The pivots are tested in scaled
    form, D_jj / S_jj, which is the squared pivot of the Cholesky factor of the
    equilibrated matrix diag(S)^-1/2 S diag(S)^-1/2 (LDL^T is exactly invariant under that
    diagonal scaling, so no square roots are needed); a pivot below PIVOT_FLOOR is raised
    to it (``bad``), one below COND_WARN is ``weak``.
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


@_inline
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


@_inline
def _chol_s(s00, s01, s02, s03, s11, s12, s13, s22, s23, s33):
    """Lower Cholesky factor of a packed SPD 4x4, pivots tested and floored as in :func:`_ldl_s`.

    Returns ((l00, l10, l11, l20, l21, l22, l30, l31, l32, l33), bad, weak); a floored pivot
    D_jj = PIVOT_FLOOR S_jj is what the equilibrated reference factor
    (:func:`ehafdd.filters._linalg.scaled_cholesky`) gives.
    """
    bad = not (s00 > 0.0 and s11 > 0.0 and s22 > 0.0 and s33 > 0.0)
    s00 = max(s00, 1e-300)
    s11 = max(s11, 1e-300)
    s22 = max(s22, 1e-300)
    s33 = max(s33, 1e-300)
    l00 = math.sqrt(s00)
    l10 = s01 / l00
    l20 = s02 / l00
    l30 = s03 / l00
    D1 = s11 - l10 * l10
    weak = D1 < COND_WARN * s11
    bad = bad | (D1 < PIVOT_FLOOR * s11)
    l11 = math.sqrt(PIVOT_FLOOR * s11 if D1 < PIVOT_FLOOR * s11 else D1)
    l21 = (s12 - l20 * l10) / l11
    l31 = (s13 - l30 * l10) / l11
    D2 = s22 - l20 * l20 - l21 * l21
    weak = weak | (D2 < COND_WARN * s22)
    bad = bad | (D2 < PIVOT_FLOOR * s22)
    l22 = math.sqrt(PIVOT_FLOOR * s22 if D2 < PIVOT_FLOOR * s22 else D2)
    l32 = (s23 - l30 * l20 - l31 * l21) / l22
    D3 = s33 - l30 * l30 - l31 * l31 - l32 * l32
    weak = weak | (D3 < COND_WARN * s33)
    bad = bad | (D3 < PIVOT_FLOOR * s33)
    l33 = math.sqrt(PIVOT_FLOOR * s33 if D3 < PIVOT_FLOOR * s33 else D3)
    return (l00, l10, l11, l20, l21, l22, l30, l31, l32, l33), bad, weak


@_inline
def _row_sym(r, s):
    """Row vector r (4-tuple) times a packed symmetric matrix S (10-tuple)."""
    s00, s01, s02, s03, s11, s12, s13, s22, s23, s33 = s
    return (
        r[0] * s00 + r[1] * s01 + r[2] * s02 + r[3] * s03,
        r[0] * s01 + r[1] * s11 + r[2] * s12 + r[3] * s13,
        r[0] * s02 + r[1] * s12 + r[2] * s22 + r[3] * s23,
        r[0] * s03 + r[1] * s13 + r[2] * s23 + r[3] * s33,
    )


@_inline
def _mul_sym(a, s):
    """A S for a general 4x4 A (four row 4-tuples) and a packed symmetric S: four row 4-tuples."""
    return _row_sym(a[0], s), _row_sym(a[1], s), _row_sym(a[2], s), _row_sym(a[3], s)


@_inline
def _dot8(x, y, u, v):
    """x . y + u . v for 4-tuples, summed left to right."""
    return x[0] * y[0] + x[1] * y[1] + x[2] * y[2] + x[3] * y[3] + u[0] * v[0] + u[1] * v[1] + u[2] * v[2] + u[3] * v[3]


@_inline
def _unit_minus(r, i):
    """Row i of I - K from row i of K."""
    return (
        (1.0 - r[0]) if i == 0 else -r[0],
        (1.0 - r[1]) if i == 1 else -r[1],
        (1.0 - r[2]) if i == 2 else -r[2],
        (1.0 - r[3]) if i == 3 else -r[3],
    )


@_inline
def _axpy4(x, r, e0, e1, e2, e3):
    """x + r . e, summed left to right (one row of the state update x + K E)."""
    return x + r[0] * e0 + r[1] * e1 + r[2] * e2 + r[3] * e3


@_inline
def _joseph_s(k, p, r):
    """Joseph form (eq. 2-44) for H = I4 and any 4x4 gain K (four rows): packed (I-K) P (I-K)^T + K R K^T."""
    a = (_unit_minus(k[0], 0), _unit_minus(k[1], 1), _unit_minus(k[2], 2), _unit_minus(k[3], 3))
    ap = _mul_sym(a, p)
    kr = _mul_sym(k, r)
    # Pn[a, b] = sum_c AP[a, c] A[b, c] + sum_c KR[a, c] K[b, c], upper triangle
    return (
        _dot8(ap[0], a[0], kr[0], k[0]), _dot8(ap[0], a[1], kr[0], k[1]),
        _dot8(ap[0], a[2], kr[0], k[2]), _dot8(ap[0], a[3], kr[0], k[3]),
        _dot8(ap[1], a[1], kr[1], k[1]), _dot8(ap[1], a[2], kr[1], k[2]), _dot8(ap[1], a[3], kr[1], k[3]),
        _dot8(ap[2], a[2], kr[2], k[2]), _dot8(ap[2], a[3], kr[2], k[3]),
        _dot8(ap[3], a[3], kr[3], k[3]),
    )  # fmt: skip


@_inline
def _joseph_diag_s(d0, d1, d2, d3, p, r):
    """Joseph form for a diagonal gain diag(d) and H = I4: (1-d_a)(1-d_b) P_ab + d_a d_b R_ab, packed."""
    return (
        (1.0 - d0) * (1.0 - d0) * p[0] + d0 * d0 * r[0],
        (1.0 - d0) * (1.0 - d1) * p[1] + d0 * d1 * r[1],
        (1.0 - d0) * (1.0 - d2) * p[2] + d0 * d2 * r[2],
        (1.0 - d0) * (1.0 - d3) * p[3] + d0 * d3 * r[3],
        (1.0 - d1) * (1.0 - d1) * p[4] + d1 * d1 * r[4],
        (1.0 - d1) * (1.0 - d2) * p[5] + d1 * d2 * r[5],
        (1.0 - d1) * (1.0 - d3) * p[6] + d1 * d3 * r[6],
        (1.0 - d2) * (1.0 - d2) * p[7] + d2 * d2 * r[7],
        (1.0 - d2) * (1.0 - d3) * p[8] + d2 * d3 * r[8],
        (1.0 - d3) * (1.0 - d3) * p[9] + d3 * d3 * r[9],
    )  # fmt: skip


@_inline
def _sat_gain(b, e, width):
    """Switching gain of one channel, b / max(|e|, width): SVSF eq. (2-43) corrected; b = |e| gives the SIF's sat(|e| / width)."""
    return b / (abs(e) if abs(e) > width else width)


@_inline
def _gain_row(out, d, i, row):
    """Row i of the VBL gain: the saturated diagonal entry d outside the layer, the Kalman row inside."""
    if out:
        return (d if i == 0 else 0.0), (d if i == 1 else 0.0), (d if i == 2 else 0.0), (d if i == 3 else 0.0)
    return row


# --------------------------------------------------------------------------- IMM steps


@_inline
def _mix_soa(n, Pi, mu, Xs, Ps, cbar, icb, Wm, X0, P0, interacting, full):
    """Eqs. (2-47)/(2-48) over modes j (vectorised): cbar, weights Wm (n, n), mixed X0 (4, n), P0 (10, n).

    Weights below W_FLOOR are set to zero (their terms are < 1e-200 relative; avoids subnormals).
    ``full`` = 0 mixes the x1..x3 block of P0 only: the linearised prediction F P0 F^T never
    reads row / column 4 (column 4 of F, eq. 6-4, is zero: x4 enters f only through sign(x4),
    eq. 6-5), so the entries 03, 13, 23, 33 of P0 are left unset (exactly what the reference's
    products with the zero column give); saves 40 % of the mixing flops.  The unscented
    prediction (``full`` = 1) spreads sigma points along x4 too and mixes all ten entries.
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
        if full:
            q03 = 0.0
            q13 = 0.0
            q23 = 0.0
            q33 = 0.0
            for i in range(n):
                w = Wm[i, j]
                d3 = Xs[3, i] - s3
                q03 += w * (Ps[3, i] + (Xs[0, i] - s0) * d3)
                q13 += w * (Ps[6, i] + (Xs[1, i] - s1) * d3)
                q23 += w * (Ps[8, i] + (Xs[2, i] - s2) * d3)
                q33 += w * (Ps[9, i] + d3 * d3)
            P0[3, j] = q03
            P0[6, j] = q13
            P0[8, j] = q23
            P0[9, j] = q33
    for j in range(n):  # a mode with zero prior probability keeps its own estimate
        if not cbar[j] > 0.0:
            for a in range(4):
                X0[a, j] = Xs[a, j]
            for q in range(10):
                P0[q, j] = Ps[q, j]


@_inline
def _model_args(C, j, orifice):
    """Condition coefficients (a1, a2, a3, Lt, QL0, Ko, pt) of mode j (:data:`ehafdd.params.MODE_COLUMNS`).

    ``orifice`` is a constant of each inlined copy: with 0 (no mode has an orifice term,
    eq. 6-5) Ko is the literal 0, so the compiler removes the orifice branch of the model
    and the loop is the eq. (6-5) code exactly.
    """
    Ko = C[5, j] if orifice != 0 else 0.0
    return C[0, j], C[1, j], C[2, j], C[3, j], C[4, j], Ko, C[6, j]


@_inline
def _predict_soa(n, u, C, act, scheme, nsub, Q, X0, P0, XP, PP, orifice):
    """Eqs. (3-3), (3-4), (3-6) for all modes: XP (4, n), packed PP (10, n), any scheme.

    Called with constant ``scheme`` / ``nsub`` codes (the scheme switch of :func:`_run_bank`),
    so that each inlined copy holds one discretisation and its own loop over the modes; the
    sub-stepped scheme has the Jacobian structure of the others (a 3x3 motion block, two
    entries in the pressure row, a zero fourth column), so the covariance algebra is shared.
    The orifice leakage term keeps that structure too (it reads the pressure of eq. 6-3 from
    the motion state, :mod:`ehafdd.model`); ``orifice`` (constant per copy) says whether a mode
    carries it (:func:`_model_args`).
    """
    Dp, A, M, V0, beta, T = act[0], act[1], act[2], act[3], act[4], act[5]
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
        a1, a2, a3, Lt, QL0, Ko, pt = _model_args(C, j, orifice)
        x1 = X0[0, j]
        x2 = X0[1, j]
        x3 = X0[2, j]
        x4 = X0[3, j]
        y = _step_inl(x1, x2, x3, x4, u, a1, a2, a3, Lt, QL0, Ko, pt, Dp, A, M, V0, beta, T, scheme, nsub)
        J = _jac_inl(x1, x2, x3, x4, u, a1, a2, a3, Lt, QL0, Ko, pt, Dp, A, M, V0, beta, T, scheme, nsub)
        XP[0, j] = y[0]
        XP[1, j] = y[1]
        XP[2, j] = y[2]
        XP[3, j] = y[3]
        F00, F01, F02, F10, F11, F12, F20, F21, F22, F31, F32 = J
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


@_inline
def _predict_ut_soa(n, u, C, act, scheme, nsub, Q, X0, P0, XP, PP, ut, Sg, Lc, nbad, nweak, orifice):
    """Unscented prediction of every mode (additive process noise), scaled sigma points.

    chi_0 = x, chi_i = x + c L e_i, chi_{n+i} = x - c L e_i (L the lower Cholesky factor of
    P0, c = sqrt(n + lambda)); x_pred = sum_s Wm_s f(chi_s), P_pred = sum_s Wc_s
    (f(chi_s) - x_pred)(f(chi_s) - x_pred)^T + Q.  ``ut`` = (c, Wm_0, Wc_0, W_i); ``Sg`` is
    a (9, 4) and ``Lc`` a (4, 4) zero-initialised scratch array.
    """
    Dp, A, M, V0, beta, T = act[0], act[1], act[2], act[3], act[4], act[5]
    c = ut[0]
    wm0 = ut[1]
    wc0 = ut[2]
    wi = ut[3]
    for j in range(n):
        a1, a2, a3, Lt, QL0, Ko, pt = _model_args(C, j, orifice)
        x0, x1, x2, x3 = X0[0, j], X0[1, j], X0[2, j], X0[3, j]
        p00, p01, p02, p03, p11, p12, p13, p22, p23, p33 = _load10(P0, j)
        lo, bad, weak = _chol_s(p00, p01, p02, p03, p11, p12, p13, p22, p23, p33)
        nbad[j] += bad
        nweak[j] += weak
        # columns of c L (lower triangular), packed (l00, l10, l11, l20, l21, l22, l30, l31, l32, l33)
        Lc[0, 0] = c * lo[0]
        Lc[1, 0] = c * lo[1]
        Lc[2, 0] = c * lo[3]
        Lc[3, 0] = c * lo[6]
        Lc[1, 1] = c * lo[2]
        Lc[2, 1] = c * lo[4]
        Lc[3, 1] = c * lo[7]
        Lc[2, 2] = c * lo[5]
        Lc[3, 2] = c * lo[8]
        Lc[3, 3] = c * lo[9]
        for s in range(9):
            y0, y1, y2, y3 = x0, x1, x2, x3
            if s > 0:
                col = (s - 1) % 4
                sg = 1.0 if s <= 4 else -1.0
                y0 = x0 + sg * Lc[0, col]
                y1 = x1 + sg * Lc[1, col]
                y2 = x2 + sg * Lc[2, col]
                y3 = x3 + sg * Lc[3, col]
            f = _step_inl(y0, y1, y2, y3, u, a1, a2, a3, Lt, QL0, Ko, pt, Dp, A, M, V0, beta, T, scheme, nsub)
            Sg[s, 0] = f[0]
            Sg[s, 1] = f[1]
            Sg[s, 2] = f[2]
            Sg[s, 3] = f[3]
        for a in range(4):
            m = wm0 * Sg[0, a]
            for s in range(1, 9):
                m += wi * Sg[s, a]
            XP[a, j] = m
        for q in range(10):
            a = _IU[q][0]
            b = _IU[q][1]
            v = wc0 * ((Sg[0, a] - XP[a, j]) * (Sg[0, b] - XP[b, j]))
            for s in range(1, 9):
                v += wi * ((Sg[s, a] - XP[a, j]) * (Sg[s, b] - XP[b, j]))
            PP[q, j] = v + Q[a, b]


@_inline
def _update_kalman_h2(z, k, n, XP, PP, Xs, Ps, R, ll, dets, nbad, nweak):
    """EKF / UKF measurement update of every mode, H = eq. (6-6) (position and dP), Joseph form."""
    # missing channels (NaN): H row, innovation and gain column 0, S_ii = 1/(2 pi) (mask_missing)
    z0, h0, c0 = _mask_channel(z[k, 0])
    z1, h1, c1 = _mask_channel(z[k, 1])
    h01 = h0 * h1
    R00 = R[0, 0]
    R01 = R[0, 1]
    R11 = R[1, 1]
    for j in range(n):
        p00, p01, p02, p03, p11, p12, p13, p22, p23, p33 = _load10(PP, j)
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
        ll[j] = e0 * e0 * i0 + w1 * w1 * i1  # Mahalanobis term; log det added later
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
        a22 = p22 - k20 * p02 - k21 * p23
        a23 = p23 - k20 * p03 - k21 * p33
        a30 = p03 - k30 * p00 - k31 * p03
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


@_inline
def _update_switching_h4(z, k, n, XP, PP, Xs, Ps, Es, R, boundary, psi, gamma, saturation, psi_shape,
                         ll, dets, nbad, nweak):  # fmt: skip
    """SVSF (FBL / VBL) and SIF update of every mode, H = I4 (eq. 6-7), Joseph form with the gain used."""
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
    hh = (h0, h01, h02, h03, h1, h12, h13, h2, h23, h3)
    rr = (R[0, 0], R[0, 1], R[0, 2], R[0, 3], R[1, 1], R[1, 2], R[1, 3], R[2, 2], R[2, 3], R[3, 3])
    r00, r01, r02, r03, r11, r12, r13, r22, r23, r33 = rr
    ps0 = psi[0]
    ps1 = psi[1]
    ps2 = psi[2]
    ps3 = psi[3]
    vbl = boundary != 0
    for j in range(n):
        pp = _load10(PP, j)
        p00, p01, p02, p03, p11, p12, p13, p22, p23, p33 = pp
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
        ll[j] = e0 * e0 * i0 + w1 * w1 * i1 + w2 * w2 * i2 + w3 * w3 * i3  # log det added later
        dets[j] = det
        b0 = (abs(e0) + gamma * abs(Es[0, j])) * h0
        b1 = (abs(e1) + gamma * abs(Es[1, j])) * h1
        b2 = (abs(e2) + gamma * abs(Es[2, j])) * h2
        b3 = (abs(e3) + gamma * abs(Es[3, j])) * h3
        # saturated (SVSF) diagonal gain Abar_i / max(|E_i|, psi_i), eq. (2-43) corrected
        d0 = _sat_gain(b0, e0, ps0)
        d1 = _sat_gain(b1, e1, ps1)
        d2 = _sat_gain(b2, e2, ps2)
        d3 = _sat_gain(b3, e3, ps3)
        if not vbl:
            x0n = XP[0, j] + d0 * e0
            x1n = XP[1, j] + d1 * e1
            x2n = XP[2, j] + d2 * e2
            x3n = XP[3, j] + d3 * e3
            _store10(Ps, j, _joseph_diag_s(d0, d1, d2, d3, pp, rr))
        else:
            # P H_m^T S_m^-1 = P (S_m^-1 with the missing rows / columns zeroed)
            si = _inv_s(i0, i1, i2, i3, m10, m20, m21, m30, m31, m32)
            si = (si[0] * hh[0], si[1] * hh[1], si[2] * hh[2], si[3] * hh[3], si[4] * hh[4],
                  si[5] * hh[5], si[6] * hh[6], si[7] * hh[7], si[8] * hh[8], si[9] * hh[9])  # fmt: skip
            # Kalman gain K = P S^-1 (full 4x4, P and S^-1 symmetric)
            kk = _mul_sym(((p00, p01, p02, p03), (p01, p11, p12, p13), (p02, p12, p22, p23), (p03, p13, p23, p33)), si)
            # VBL widths (eq. 2-46 corrected)
            if psi_shape == 0:
                j0, j1, j2, j3, n10, n20, n21, n30, n31, n32, _d, bad2, weak2 = _ldl_s(
                    p00 * h0 + (1.0 - h0), p01 * h01, p02 * h02, p03 * h03, p11 * h1 + (1.0 - h1),
                    p12 * h12, p13 * h13, p22 * h2 + (1.0 - h2), p23 * h23, p33 * h3 + (1.0 - h3),
                )  # fmt: skip
                nbad[j] += bad2
                nweak[j] += weak2
                q00, q01, q02, q03, q11, q12, q13, q22, q23, q33 = _inv_s(j0, j1, j2, j3, n10, n20, n21, n30, n31, n32)
                # Abar_i (1 + [R P^-1]_ii)
                w0 = b0 * (1.0 + r00 * q00 + r01 * q01 + r02 * q02 + r03 * q03)
                wd1 = b1 * (1.0 + r01 * q01 + r11 * q11 + r12 * q12 + r13 * q13)
                wd2 = b2 * (1.0 + r02 * q02 + r12 * q12 + r22 * q22 + r23 * q23)
                wd3 = b3 * (1.0 + r03 * q03 + r13 * q13 + r23 * q23 + r33 * q33)
            else:
                w0 = b0 / kk[0][0] if kk[0][0] > 0.0 else np.inf
                wd1 = b1 / kk[1][1] if kk[1][1] > 0.0 else np.inf
                wd2 = b2 / kk[2][2] if kk[2][2] > 0.0 else np.inf
                wd3 = b3 / kk[3][3] if kk[3][3] > 0.0 else np.inf
            o0 = (w0 >= ps0) & (h0 != 0.0)
            o1 = (wd1 >= ps1) & (h1 != 0.0)
            o2 = (wd2 >= ps2) & (h2 != 0.0)
            o3 = (wd3 >= ps3) & (h3 != 0.0)
            if saturation == 1:
                anyo = o0 | o1 | o2 | o3
                o0 = anyo
                o1 = anyo
                o2 = anyo
                o3 = anyo
            # gain actually used: Kalman rows inside the layer, saturated SVSF rows outside
            kk = (_gain_row(o0, d0, 0, kk[0]), _gain_row(o1, d1, 1, kk[1]),
                  _gain_row(o2, d2, 2, kk[2]), _gain_row(o3, d3, 3, kk[3]))  # fmt: skip
            x0n = _axpy4(XP[0, j], kk[0], e0, e1, e2, e3)
            x1n = _axpy4(XP[1, j], kk[1], e0, e1, e2, e3)
            x2n = _axpy4(XP[2, j], kk[2], e0, e1, e2, e3)
            x3n = _axpy4(XP[3, j], kk[3], e0, e1, e2, e3)
            _store10(Ps, j, _joseph_s(kk, pp, rr))
        Xs[0, j] = x0n
        Xs[1, j] = x1n
        Xs[2, j] = x2n
        Xs[3, j] = x3n
        Es[0, j] = (z0 - x0n) * h0
        Es[1, j] = (z1 - x1n) * h1
        Es[2, j] = (z2 - x2n) * h2
        Es[3, j] = (z3 - x3n) * h3


@_inline
def _finish_step(k, n, m, cbar, ll, dets, mu, Xs, mu_out, x_out, nis_out, stats):
    """Log-likelihoods (eq. 2-49 corrected), eq. (2-50) in log-sum-exp form and eq. (2-51) (state) for sample k.

    ``ll`` holds the Mahalanobis terms and ``dets`` det S on entry.
    """
    if nis_out.shape[0] > 0:
        for j in range(n):
            nis_out[k, j] = ll[j]
    c_log2pi = m * _LOG_2PI
    for j in range(n):  # log det S (libm call, kept out of the vectorised loops)
        ll[j] = -0.5 * (ll[j] + math.log(dets[j]) + c_log2pi)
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
            mu[j] = v if v >= MU_FLOOR else 0.0  # flush below 1e-250 (no subnormals downstream)
    for a in range(4):
        s = 0.0
        for j in range(n):
            s += mu[j] * Xs[a, j]
        x_out[k, a] = s
    for j in range(n):
        mu_out[k, j] = mu[j]


@_inline
def _combine_cov_soa(k, n, mu, Xs, Ps, x_out, P_out):
    """Combined covariance of sample k, eq. (2-51)/(3-27): sum_j mu_j {P_j + (x_j - x)(x_j - x)^T}."""
    for q in range(10):
        a = _IU[q][0]
        b = _IU[q][1]
        s = 0.0
        for j in range(n):
            s += mu[j] * (Ps[q, j] + (Xs[a, j] - x_out[k, a]) * (Xs[b, j] - x_out[k, b]))
        P_out[k, a, b] = s
        P_out[k, b, a] = s


# --------------------------------------------------------------------------- the driver


@_inline
def _bank_steps(predictor, updater, orifice, z, omega, C, act, scheme, nsub, Q, R, Pi, interacting, opts,
                mu, om_prev, stats, outs, bufs, vecs, counts):  # fmt: skip
    """The time loop of the bank over a (T, m) measurement array, on preallocated buffers.

    Inlined into each step function of :func:`_steps` with constant ``predictor`` /
    ``updater`` codes, so every compiled loop holds only its own pieces (and one copy of
    the prediction per discretisation scheme).  The arguments are grouped in tuples (a call
    with more than 30 arguments compiles to a ``*args`` call, which numba cannot inline):
    ``opts`` = (boundary, psi, gamma, saturation, psi_shape, ut), ``outs`` = (mu_out, x_out,
    nis_out, P_out), ``bufs`` = (Xs, Ps, Es, X0, P0, XP, PP, Wm, Sg, Lc), ``vecs`` = (cbar,
    icb, ll, dets), ``counts`` = (nbad, nweak).
    """
    boundary, psi, gamma, saturation, psi_shape, ut = opts
    mu_out, x_out, nis_out, P_out = outs
    Xs, Ps, Es, X0, P0, XP, PP, Wm, Sg, Lc = bufs
    cbar, icb, ll, dets = vecs
    nbad, nweak = counts
    T = z.shape[0]
    m = z.shape[1]
    n = C.shape[1]
    want_cov = P_out.shape[0] > 0
    full = predictor == PRED_UNSCENTED
    for k in range(T):
        u = om_prev[0]
        _mix_soa(n, Pi, mu, Xs, Ps, cbar, icb, Wm, X0, P0, interacting, full)
        if predictor == PRED_LINEARISED:
            if orifice != 0:  # one copy, any scheme (the orifice kernels, compiled on first use)
                _predict_soa(n, u, C, act, scheme, nsub, Q, X0, P0, XP, PP, 1)
            elif scheme == 1:
                _predict_soa(n, u, C, act, 1, 1, Q, X0, P0, XP, PP, 0)
            elif scheme == 0:
                _predict_soa(n, u, C, act, 0, 1, Q, X0, P0, XP, PP, 0)
            else:
                _predict_soa(n, u, C, act, 2, nsub, Q, X0, P0, XP, PP, 0)
        else:
            _predict_ut_soa(n, u, C, act, scheme, nsub, Q, X0, P0, XP, PP, ut, Sg, Lc, nbad, nweak, orifice)
        if updater == UPD_KALMAN_H2:
            _update_kalman_h2(z, k, n, XP, PP, Xs, Ps, R, ll, dets, nbad, nweak)
        else:
            _update_switching_h4(z, k, n, XP, PP, Xs, Ps, Es, R, boundary, psi, gamma, saturation, psi_shape,
                                 ll, dets, nbad, nweak)  # fmt: skip
        _finish_step(k, n, m, cbar, ll, dets, mu, Xs, mu_out, x_out, nis_out, stats)
        if want_cov:
            _combine_cov_soa(k, n, mu, Xs, Ps, x_out, P_out)
        om_prev[0] = omega[k]


#: The compiled time loops are built without numba's reference counting (``_nrt=False``):
#: they allocate nothing (every buffer comes from :func:`_run_bank`), and with reference
#: counting on, every array handed to an inlined helper costs an atomic increment and
#: decrement per sample (about 25 calls per sample; the loops ran 1.12-1.23x slower).
_steps = nb.njit(cache=True, fastmath=FASTMATH, error_model="numpy", _nrt=False)


@_steps
def _steps_linearised_kalman(
    z, omega, C, act, scheme, nsub, Q, R, Pi, interacting, opts, mu, om_prev, stats, outs, bufs, vecs, counts
):
    """EKF bank: linearised prediction, Kalman update with H of eq. (6-6)."""
    _bank_steps(PRED_LINEARISED, UPD_KALMAN_H2, 0, z, omega, C, act, scheme, nsub, Q, R, Pi, interacting, opts, mu, om_prev, stats,
                outs, bufs, vecs, counts)  # fmt: skip


@_steps
def _steps_linearised_kalman_orifice(
    z, omega, C, act, scheme, nsub, Q, R, Pi, interacting, opts, mu, om_prev, stats, outs, bufs, vecs, counts
):
    """As :func:`_steps_linearised_kalman`, for banks with the orifice leakage term (:func:`_model_args`)."""
    _bank_steps(PRED_LINEARISED, UPD_KALMAN_H2, 1, z, omega, C, act, scheme, nsub, Q, R, Pi, interacting, opts, mu, om_prev, stats,
                outs, bufs, vecs, counts)  # fmt: skip


@_steps
def _steps_linearised_switching(
    z, omega, C, act, scheme, nsub, Q, R, Pi, interacting, opts, mu, om_prev, stats, outs, bufs, vecs, counts
):
    """SVSF / SIF bank: linearised prediction, switching-gain update with H = I4 (eq. 6-7)."""
    _bank_steps(PRED_LINEARISED, UPD_SWITCHING_H4, 0, z, omega, C, act, scheme, nsub, Q, R, Pi, interacting, opts, mu, om_prev, stats,
                outs, bufs, vecs, counts)  # fmt: skip


@_steps
def _steps_linearised_switching_orifice(
    z, omega, C, act, scheme, nsub, Q, R, Pi, interacting, opts, mu, om_prev, stats, outs, bufs, vecs, counts
):
    """As :func:`_steps_linearised_switching`, for banks with the orifice leakage term (:func:`_model_args`)."""
    _bank_steps(PRED_LINEARISED, UPD_SWITCHING_H4, 1, z, omega, C, act, scheme, nsub, Q, R, Pi, interacting, opts, mu, om_prev, stats,
                outs, bufs, vecs, counts)  # fmt: skip


@_steps
def _steps_unscented_kalman(
    z, omega, C, act, scheme, nsub, Q, R, Pi, interacting, opts, mu, om_prev, stats, outs, bufs, vecs, counts
):
    """UKF bank: unscented prediction, Kalman update with H of eq. (6-6)."""
    _bank_steps(PRED_UNSCENTED, UPD_KALMAN_H2, 0, z, omega, C, act, scheme, nsub, Q, R, Pi, interacting, opts, mu, om_prev, stats,
                outs, bufs, vecs, counts)  # fmt: skip


@_steps
def _steps_unscented_kalman_orifice(
    z, omega, C, act, scheme, nsub, Q, R, Pi, interacting, opts, mu, om_prev, stats, outs, bufs, vecs, counts
):
    """As :func:`_steps_unscented_kalman`, for banks with the orifice leakage term (:func:`_model_args`)."""
    _bank_steps(PRED_UNSCENTED, UPD_KALMAN_H2, 1, z, omega, C, act, scheme, nsub, Q, R, Pi, interacting, opts, mu, om_prev, stats,
                outs, bufs, vecs, counts)  # fmt: skip


@_inline
def _run_bank(steps, updater, orifice, z, omega, coeffs, act, scheme, nsub, Q, R, Pi, interacting,
              boundary, psi, gamma, saturation, psi_shape, ut,
              X, P, E, mu, om_prev, stats, mu_out, x_out, nis_out, P_out):  # fmt: skip
    """The bank over a (T, m) measurement array: buffers, the time loop ``steps``, the state written back.

    ``steps`` is the compiled loop of the predictor / updater pair (:func:`_bank_steps`),
    ``updater`` its update code (what the a posteriori errors carry between chunks).
    """
    T = z.shape[0]
    m = z.shape[1]
    n = coeffs.shape[0]
    if coeffs.shape[1] != 7:
        raise ValueError("mode coefficients must have the 7 columns of ehafdd.params.MODE_COLUMNS")
    if orifice == 0:
        for j in range(n):
            if coeffs[j, 5] != 0.0:
                raise ValueError("a mode has an orifice leakage term: use the *_orifice kernel")
    Xs = np.empty((4, n))
    Ps = np.empty((10, n))
    Es = np.empty((m, n))
    for j in range(n):
        for a in range(4):
            Xs[a, j] = X[j, a]
        for q in range(10):
            Ps[q, j] = P[j, _IU[q][0], _IU[q][1]]
        for a in range(m):
            Es[a, j] = E[j, a]
    C = np.ascontiguousarray(coeffs.T)
    cbar = np.empty(n)
    icb = np.empty(n)
    Wm = np.empty((n, n))
    ll = np.empty(n)
    dets = np.empty(n)
    X0 = np.empty((4, n))
    P0 = np.zeros((10, n))  # with full = 0, entries 03, 13, 23, 33 are never mixed nor read (_mix_soa)
    XP = np.empty((4, n))
    PP = np.empty((10, n))
    Sg = np.empty((9, 4))
    Lc = np.zeros((4, 4))
    nbad = np.zeros(n, dtype=np.int64)
    nweak = np.zeros(n, dtype=np.int64)
    steps(z, omega, C, act, scheme, nsub, Q, R, Pi, interacting, (boundary, psi, gamma, saturation, psi_shape, ut),
          mu, om_prev, stats, (mu_out, x_out, nis_out, P_out), (Xs, Ps, Es, X0, P0, XP, PP, Wm, Sg, Lc),
          (cbar, icb, ll, dets), (nbad, nweak))  # fmt: skip
    for j in range(n):
        for a in range(4):
            X[j, a] = Xs[a, j]
        for q in range(10):
            a = _IU[q][0]
            b = _IU[q][1]
            P[j, a, b] = Ps[q, j]
            P[j, b, a] = Ps[q, j]
        stats[0] += nbad[j]
        stats[1] += nweak[j]
    if updater == UPD_KALMAN_H2:
        # the Kalman update needs no memory: the a posteriori errors of the last sample only
        if T > 0:
            zl0, hl0, _c0 = _mask_channel(z[T - 1, 0])
            zl1, hl1, _c1 = _mask_channel(z[T - 1, 1])
            for j in range(n):
                E[j, 0] = (zl0 - X[j, 0]) * hl0
                E[j, 1] = (zl1 - X[j, 3]) * hl1
    else:
        for j in range(n):
            for a in range(m):
                E[j, a] = Es[a, j]


@nb.njit(cache=True, fastmath=FASTMATH, error_model="numpy")
def run_imm_ekf(z, omega, coeffs, act, scheme, nsub, Q, R, Pi, interacting,
                X, P, E, mu, om_prev, stats, mu_out, x_out, nis_out, P_out):  # fmt: skip
    """IMM (or independent bank) of EKFs, H = eq. (6-6), over a (T, 2) measurement array."""
    _run_bank(_steps_linearised_kalman, UPD_KALMAN_H2, 0, z, omega, coeffs, act, scheme, nsub, Q, R, Pi,
              interacting, 0, np.ones(4), 0.0, 0, 0, np.zeros(4),
              X, P, E, mu, om_prev, stats, mu_out, x_out, nis_out, P_out)  # fmt: skip


@nb.njit(cache=True, fastmath=FASTMATH, error_model="numpy")
def run_imm_svsf(z, omega, coeffs, act, scheme, nsub, Q, R, Pi, interacting, boundary, psi, gamma,
                 saturation, psi_shape, X, P, E, mu, om_prev, stats, mu_out, x_out, nis_out, P_out):  # fmt: skip
    """IMM (or independent bank) of SVSFs (H = I4, eq. 6-7) over a (T, 4) measurement array."""
    _run_bank(_steps_linearised_switching, UPD_SWITCHING_H4, 0, z, omega, coeffs, act, scheme, nsub, Q, R, Pi,
              interacting, boundary, psi, gamma, saturation, psi_shape, np.zeros(4),
              X, P, E, mu, om_prev, stats, mu_out, x_out, nis_out, P_out)  # fmt: skip


@nb.njit(cache=True, fastmath=FASTMATH, error_model="numpy")
def run_imm_ukf(z, omega, coeffs, act, scheme, nsub, Q, R, Pi, interacting, ut,
                X, P, E, mu, om_prev, stats, mu_out, x_out, nis_out, P_out):  # fmt: skip
    """IMM (or independent bank) of UKFs, H = eq. (6-6), over a (T, 2) measurement array.

    ``ut`` = (sqrt(n + lambda), Wm_0, Wc_0, W_i) of the scaled sigma points
    (:func:`ehafdd.filters.ukf.sigma_weights`).
    """
    _run_bank(_steps_unscented_kalman, UPD_KALMAN_H2, 0, z, omega, coeffs, act, scheme, nsub, Q, R, Pi,
              interacting, 0, np.ones(4), 0.0, 0, 0, ut, X, P, E, mu, om_prev, stats, mu_out, x_out, nis_out, P_out)  # fmt: skip


@nb.njit(cache=True, fastmath=FASTMATH, error_model="numpy")
def run_imm_sif(z, omega, coeffs, act, scheme, nsub, Q, R, Pi, interacting, delta,
                X, P, E, mu, om_prev, stats, mu_out, x_out, nis_out, P_out):  # fmt: skip
    """IMM (or independent bank) of sliding innovation filters (H = I4) over a (T, 4) measurement array.

    The SIF gain sat(|E_i| / delta_i) is the switching gain b_i / max(|E_i|, delta_i) with
    b_i = |E_i| (no memory term), so the SIF runs the switching update with gamma = 0 and
    the fixed widths ``delta``.
    """
    _run_bank(_steps_linearised_switching, UPD_SWITCHING_H4, 0, z, omega, coeffs, act, scheme, nsub, Q, R, Pi,
              interacting, 0, delta, 0.0, 0, 0, np.zeros(4),
              X, P, E, mu, om_prev, stats, mu_out, x_out, nis_out, P_out)  # fmt: skip


@nb.njit(cache=True, fastmath=FASTMATH, error_model="numpy")
def run_imm_ekf_orifice(z, omega, coeffs, act, scheme, nsub, Q, R, Pi, interacting,
                X, P, E, mu, om_prev, stats, mu_out, x_out, nis_out, P_out):  # fmt: skip
    """As :func:`run_imm_ekf`, for banks with the orifice leakage term (compiled on first use)."""
    _run_bank(_steps_linearised_kalman_orifice, UPD_KALMAN_H2, 1, z, omega, coeffs, act, scheme, nsub, Q, R, Pi,
              interacting, 0, np.ones(4), 0.0, 0, 0, np.zeros(4),
              X, P, E, mu, om_prev, stats, mu_out, x_out, nis_out, P_out)  # fmt: skip


@nb.njit(cache=True, fastmath=FASTMATH, error_model="numpy")
def run_imm_svsf_orifice(z, omega, coeffs, act, scheme, nsub, Q, R, Pi, interacting, boundary, psi, gamma,
                 saturation, psi_shape, X, P, E, mu, om_prev, stats, mu_out, x_out, nis_out, P_out):  # fmt: skip
    """As :func:`run_imm_svsf`, for banks with the orifice leakage term (compiled on first use)."""
    _run_bank(_steps_linearised_switching_orifice, UPD_SWITCHING_H4, 1, z, omega, coeffs, act, scheme, nsub, Q, R, Pi,
              interacting, boundary, psi, gamma, saturation, psi_shape, np.zeros(4),
              X, P, E, mu, om_prev, stats, mu_out, x_out, nis_out, P_out)  # fmt: skip


@nb.njit(cache=True, fastmath=FASTMATH, error_model="numpy")
def run_imm_ukf_orifice(z, omega, coeffs, act, scheme, nsub, Q, R, Pi, interacting, ut,
                X, P, E, mu, om_prev, stats, mu_out, x_out, nis_out, P_out):  # fmt: skip
    """As :func:`run_imm_ukf`, for banks with the orifice leakage term (compiled on first use)."""
    _run_bank(_steps_unscented_kalman_orifice, UPD_KALMAN_H2, 1, z, omega, coeffs, act, scheme, nsub, Q, R, Pi,
              interacting, 0, np.ones(4), 0.0, 0, 0, ut, X, P, E, mu, om_prev, stats, mu_out, x_out, nis_out, P_out)  # fmt: skip


@nb.njit(cache=True, fastmath=FASTMATH, error_model="numpy")
def run_imm_sif_orifice(z, omega, coeffs, act, scheme, nsub, Q, R, Pi, interacting, delta,
                X, P, E, mu, om_prev, stats, mu_out, x_out, nis_out, P_out):  # fmt: skip
    """As :func:`run_imm_sif`, for banks with the orifice leakage term (compiled on first use)."""
    _run_bank(_steps_linearised_switching_orifice, UPD_SWITCHING_H4, 1, z, omega, coeffs, act, scheme, nsub, Q, R, Pi,
              interacting, 0, delta, 0.0, 0, 0, np.zeros(4),
              X, P, E, mu, om_prev, stats, mu_out, x_out, nis_out, P_out)  # fmt: skip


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
