"""Small dense linear algebra for the reference filters, with diagonal scaling.

The thesis units put 1e-12 m^2 next to 1e7..1e9 Pa^2 on one diagonal.  Every matrix
that is factorised (the innovation covariance S, and the a priori covariance P for the
VBL) is first *equilibrated* by its diagonal, C = D^-1 S D^-1 with D = sqrt(diag S),
which is the same as expressing each channel in units of its own standard deviation
(state / measurement scaling).  The Cholesky factor of C (unit diagonal, condition
number of the correlation structure only) then gives solves, inverses and
log-determinants; the scaling is undone exactly afterwards.  The numba kernels in
:mod:`ehafdd.filters._fast` use the same scheme written out by hand.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from ..errors import IllConditionedWarning, NonPositiveDefiniteWarning

__all__ = ["ScaledCholesky", "scaled_cholesky", "symmetrize", "joseph_update", "PIVOT_FLOOR", "COND_WARN"]

#: Smallest accepted squared pivot of an equilibrated Cholesky factor (below it: repaired, warned).
PIVOT_FLOOR = 1e-15
#: Squared-pivot level below which the equilibrated matrix counts as ill conditioned (cond > ~1e13).
COND_WARN = 1e-13


@dataclass(frozen=True)
class ScaledCholesky:
    """Cholesky factorisation of an equilibrated SPD matrix, S = D L L^T D.

    Attributes
    ----------
    d : ndarray, shape (m,)
        sqrt(diag S).
    L : ndarray, shape (m, m)
        Lower Cholesky factor of D^-1 S D^-1.
    L_inv : ndarray, shape (m, m)
        L^-1 (lower triangular).
    """

    d: NDArray[np.float64]
    L: NDArray[np.float64]
    L_inv: NDArray[np.float64]

    def whiten(self, e: NDArray[np.float64]) -> NDArray[np.float64]:
        """L^-1 D^-1 e, so that e^T S^-1 e = ``|whiten(e)|^2``."""
        return self.L_inv @ (e / self.d)

    def inverse(self) -> NDArray[np.float64]:
        """S^-1 = D^-1 L^-T L^-1 D^-1 (symmetric)."""
        Ci = self.L_inv.T @ self.L_inv
        return symmetrize(Ci / np.outer(self.d, self.d))

    def logdet(self) -> float:
        """log det S."""
        return float(2.0 * np.sum(np.log(self.d)) + 2.0 * np.sum(np.log(np.diag(self.L))))


def symmetrize(P: NDArray[np.float64]) -> NDArray[np.float64]:
    """(P + P^T) / 2."""
    return 0.5 * (P + P.T)


def scaled_cholesky(S: NDArray[np.float64], name: str = "S") -> ScaledCholesky:
    """Equilibrated Cholesky factorisation of a symmetric positive definite matrix.

    Mirrors the kernel in :mod:`ehafdd.filters._fast`: a pivot of the equilibrated factor
    below :data:`PIVOT_FLOOR` is raised to it (with a
    :class:`~ehafdd.errors.NonPositiveDefiniteWarning`), one below :data:`COND_WARN`
    gives an :class:`~ehafdd.errors.IllConditionedWarning`.
    """
    diag = np.diag(S)
    if not np.all(diag > 0) or not np.all(np.isfinite(S)):
        warnings.warn(f"{name} has a non-positive or non-finite diagonal", NonPositiveDefiniteWarning, stacklevel=3)
        diag = np.where(diag > 0, diag, 1e-300)
    d = np.sqrt(diag)
    C = S / np.outer(d, d)
    try:
        L = np.linalg.cholesky(C)
        min_piv = float(np.min(np.diag(L)) ** 2)
    except np.linalg.LinAlgError:
        L, min_piv = _cholesky_floored(C)
    if min_piv < PIVOT_FLOOR:
        L, min_piv = _cholesky_floored(C)
        warnings.warn(f"{name} is not positive definite (repaired)", NonPositiveDefiniteWarning, stacklevel=3)
    elif min_piv < COND_WARN:
        warnings.warn(f"{name} is ill conditioned (pivot {min_piv:.2e})", IllConditionedWarning, stacklevel=3)
    L_inv = _lower_inverse(L)
    return ScaledCholesky(d=d, L=L, L_inv=L_inv)


def _lower_inverse(L: NDArray[np.float64]) -> NDArray[np.float64]:
    """Inverse of a lower-triangular matrix by forward substitution (same order as the kernel)."""
    m = L.shape[0]
    Li = np.zeros_like(L)
    for j in range(m):
        Li[j, j] = 1.0 / L[j, j]
        for i in range(j + 1, m):
            Li[i, j] = -np.dot(L[i, j:i], Li[j:i, j]) / L[i, i]
    return Li


def _cholesky_floored(C: NDArray[np.float64]) -> tuple[NDArray[np.float64], float]:
    """Cholesky with every squared pivot raised to at least PIVOT_FLOOR (as the kernel does)."""
    m = C.shape[0]
    L = np.zeros_like(C)
    min_piv = np.inf
    for j in range(m):
        s = C[j, j] - np.dot(L[j, :j], L[j, :j])
        min_piv = min(min_piv, s)
        L[j, j] = np.sqrt(max(s, PIVOT_FLOOR))
        for i in range(j + 1, m):
            L[i, j] = (C[i, j] - np.dot(L[i, :j], L[j, :j])) / L[j, j]
    return L, float(min_piv)


def joseph_update(P: NDArray, K: NDArray, H: NDArray, R: NDArray) -> NDArray:
    """Joseph-form covariance update (eq. 2-44), valid for any gain K.

    .. math:: P^+ = (I - K H) P (I - K H)^T + K R K^T
    """
    A = np.eye(P.shape[0]) - K @ H
    return symmetrize(A @ P @ A.T + K @ R @ K.T)
