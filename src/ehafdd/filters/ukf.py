r"""Unscented Kalman filter (UKF), NumPy reference.

Additive-noise UKF with the scaled sigma points of van der Merwe (the
``MerweScaledSigmaPoints`` of filterpy), n = 4 states:

.. math::

    \lambda = \alpha^2 (n + \kappa) - n, \qquad c = \sqrt{n + \lambda},

    \chi_0 = \hat x, \quad \chi_i = \hat x + c\,L e_i, \quad \chi_{n+i} = \hat x - c\,L e_i
    \quad (i = 1..n,\ L L^T = P),

    W^m_0 = \frac{\lambda}{n+\lambda}, \quad W^c_0 = W^m_0 + 1 - \alpha^2 + \beta, \quad
    W^m_i = W^c_i = \frac{1}{2(n+\lambda)}.

Prediction (the mode model f of eq. 6-4 / 6-5): :math:`\mathcal Y_s = f(\chi_s, u)`,
:math:`\hat x_{k+1|k} = \sum_s W^m_s \mathcal Y_s`,
:math:`P_{k+1|k} = \sum_s W^c_s (\mathcal Y_s - \hat x_{k+1|k})(\cdot)^T + Q`.

Update: the sigma points are redrawn from :math:`(\hat x_{k+1|k}, P_{k+1|k})` (so that Q
enters the innovation covariance), passed through h(x) = H x,
:math:`\hat z = \sum_s W^m_s h(\chi_s)`, :math:`S = \sum_s W^c_s (h(\chi_s) - \hat z)(\cdot)^T + R`,
:math:`P_{xz} = \sum_s W^c_s (\chi_s - \hat x)(h(\chi_s) - \hat z)^T`,
:math:`K = P_{xz} S^{-1}`, :math:`\hat x_{k+1|k+1} = \hat x_{k+1|k} + K(z - \hat z)`.  The
measurement models of this package are linear, for which the unscented transform is
exact: :math:`\hat z = H\hat x`, :math:`S = HPH^T + R`, :math:`P_{xz} = PH^T`, so the update
is the Kalman update and the covariance is the Joseph form of eq. (2-44) with that gain
(the numba fast path uses this identity).  The UKF differs from the EKF in the
prediction only: no Jacobian, the sign and quadratic terms of eq. (6-5) averaged over
the spread of the state.

The sigma points sample the model where the linearisation does not: from a wide P (the
thesis P0 = 10 I puts them at x2 = +-6 m/s) an explicit discretisation can be unstable
there (the ``euler`` and ``substep`` schemes when T c > 2, :mod:`ehafdd.model`); use the
default ``implicit`` scheme.

Missing channels follow :func:`~ehafdd.filters.base.mask_missing` (zero row of H, R_ii =
1/(2 pi)): zero gain column, zero contribution to the likelihood.

References
----------
Julier, S. J. and Uhlmann, J. K. (2004), Unscented filtering and nonlinear estimation,
Proc. IEEE 92(3).  van der Merwe, R. (2004), Sigma-point Kalman filters for probabilistic
inference in dynamic state-space models, PhD thesis, OGI (scaled sigma points).
Thesis eqs. (6-4), (6-5) (mode model), (6-6) (measurement), (2-44) (Joseph form).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..errors import ParameterError
from ..model import H_EKF
from ._linalg import joseph_update, scaled_cholesky, symmetrize
from .base import (
    EHAModeModel,
    FilterState,
    StepInfo,
    gaussian_log_likelihood,
    mask_missing,
    measurement_model_arrays,
)

__all__ = ["UnscentedKalmanFilter", "SigmaWeights", "sigma_weights", "sigma_points", "unscented_moments"]


@dataclass(frozen=True)
class SigmaWeights:
    """Spread and weights of the scaled sigma points.

    Attributes
    ----------
    spread : float
        c = sqrt(n + lambda).
    mean : ndarray, shape (2n+1,)
        W^m.
    cov : ndarray, shape (2n+1,)
        W^c.
    """

    spread: float
    mean: NDArray[np.float64]
    cov: NDArray[np.float64]

    def kernel_vector(self) -> NDArray[np.float64]:
        """(c, W^m_0, W^c_0, W_i) as the numba kernel takes them."""
        return np.array([self.spread, self.mean[0], self.cov[0], self.mean[1]])


def sigma_weights(n: int, alpha: float, beta: float, kappa: float) -> SigmaWeights:
    """Scaled sigma-point weights (van der Merwe): see the module docstring.

    Parameters
    ----------
    n : int
        State dimension.
    alpha, beta, kappa : float
        Spread (0 < alpha <= 1 usually), prior-knowledge (2 for a Gaussian) and secondary
        scaling parameters.

    Raises
    ------
    ParameterError
        n + lambda <= 0 (no real spread).
    """
    lam = alpha * alpha * (n + kappa) - n
    if not n + lam > 0:
        raise ParameterError(f"alpha^2 (n + kappa) must be > 0, got alpha={alpha}, kappa={kappa}")
    wi = 1.0 / (2.0 * (n + lam))
    wm = np.full(2 * n + 1, wi)
    wc = np.full(2 * n + 1, wi)
    wm[0] = lam / (n + lam)
    wc[0] = lam / (n + lam) + 1.0 - alpha * alpha + beta
    return SigmaWeights(float(np.sqrt(n + lam)), wm, wc)


def sigma_points(x: NDArray, P: NDArray, spread: float) -> NDArray[np.float64]:
    """Sigma points (2n+1, n): x, x + c L e_i, x - c L e_i with L the lower Cholesky factor of P.

    Parameters
    ----------
    x : ndarray, shape (n,)
        Mean.
    P : ndarray, shape (n, n)
        Covariance (symmetric positive definite).
    spread : float
        c = sqrt(n + lambda) of the scaled unscented transform.

    Notes
    -----
    The factor comes from the equilibrated Cholesky of :mod:`ehafdd.filters._linalg`
    (repaired and warned on a non-positive-definite P, as in the fast path).
    """
    ch = scaled_cholesky(symmetrize(P), "sigma-point covariance P")
    L = ch.d[:, None] * ch.L  # P = D C D, C = L_C L_C^T  ->  P = (D L_C)(D L_C)^T
    off = spread * L.T  # row i = column i of c L
    return np.vstack([x[None, :], x[None, :] + off, x[None, :] - off])


def unscented_moments(Y: NDArray, weights: SigmaWeights) -> tuple[NDArray, NDArray]:
    """Weighted mean and covariance of transformed sigma points Y (2n+1, d).

    Parameters
    ----------
    Y : ndarray, shape (2n+1, d)
        Transformed sigma points.
    weights : SigmaWeights
        Mean and covariance weights.

    Summed point by point in the order s = 0..2n (the order of the fast path), so that the
    two agree to rounding in the large-spread start-up transient too.
    """
    mean = weights.mean[0] * Y[0]
    for s in range(1, Y.shape[0]):
        mean = mean + weights.mean[s] * Y[s]
    d = Y - mean
    cov = weights.cov[0] * np.outer(d[0], d[0])
    for s in range(1, Y.shape[0]):
        cov = cov + weights.cov[s] * np.outer(d[s], d[s])
    return mean, symmetrize(cov)


@dataclass(frozen=True)
class UnscentedKalmanFilter:
    """UKF of one EHA mode: eq. (6-4) model, linear measurement H (eq. 6-6 by default).

    Parameters
    ----------
    model : EHAModeModel
    process_noise_cov : array_like, shape (4, 4)
        Q (additive).
    measurement_noise_cov : array_like, shape (m, m)
        R.
    measurement_matrix : array_like, shape (m, 4)
        Defaults to :data:`ehafdd.model.H_EKF` (position and dP).
    alpha, beta, kappa : float
        Sigma-point parameters (module docstring); the defaults (1, 2, 0) put the points
        at +-2 standard deviations with positive weights.

    References
    ----------
    Julier and Uhlmann (1997); van der Merwe (2004), sigma-point Kalman filters; thesis
    eqs. (6-4) (model), (6-6) (measurement), (2-44) (Joseph form).
    """

    model: EHAModeModel
    process_noise_cov: NDArray[np.float64]
    measurement_noise_cov: NDArray[np.float64]
    measurement_matrix: NDArray[np.float64] = field(default_factory=lambda: np.array(H_EKF))
    alpha: float = 1.0
    beta: float = 2.0
    kappa: float = 0.0
    H: NDArray = field(init=False, repr=False)
    Q: NDArray = field(init=False, repr=False)
    R: NDArray = field(init=False, repr=False)
    weights: SigmaWeights = field(init=False, repr=False)

    def __post_init__(self) -> None:
        H, Q, R = measurement_model_arrays(
            self.measurement_matrix, self.process_noise_cov, self.measurement_noise_cov, full_rank=False
        )
        object.__setattr__(self, "H", H)
        object.__setattr__(self, "Q", Q)
        object.__setattr__(self, "R", R)
        object.__setattr__(self, "weights", sigma_weights(4, float(self.alpha), float(self.beta), float(self.kappa)))

    @property
    def measurement_dim(self) -> int:
        """m, the number of measured channels."""
        return int(self.H.shape[0])

    def initial_state(self, x0: ArrayLike, P0: ArrayLike) -> FilterState:
        """x_{0|0}, P_{0|0}, E_{z,0|0} = 0.

        Parameters
        ----------
        x0 : array_like, shape (4,)
            Initial state estimate x_{0|0}.
        P0 : array_like, shape (4, 4)
            Initial covariance P_{0|0}.
        """
        return FilterState(np.array(x0, dtype=float), np.array(P0, dtype=float), np.zeros(self.measurement_dim))

    def predict(self, state: FilterState, u: float) -> tuple[NDArray, NDArray]:
        """Unscented prediction through f (module docstring).

        Parameters
        ----------
        state : FilterState
            A posteriori state of the previous sample.
        u : float
            Pump speed of the previous sample [rad/s].
        """
        chi = sigma_points(state.x, state.P, self.weights.spread)
        Y = np.stack([self.model.f(c, u) for c in chi])
        x, P = unscented_moments(Y, self.weights)
        return x, symmetrize(P + self.Q)

    def update(
        self, state: FilterState, x_pred: NDArray, P_pred: NDArray, z: ArrayLike
    ) -> tuple[FilterState, StepInfo]:
        """Unscented update with redrawn sigma points, Joseph covariance (module docstring).

        Parameters
        ----------
        state : FilterState
            Previous a posteriori state (its a posteriori error enters the memory term, if any).
        x_pred, P_pred : ndarray
            A priori state and covariance of this sample.
        z : array_like, shape (m,)
            Measurement (NaN = missing channel).
        """
        obs, zf, Hm, Rm = mask_missing(np.asarray(z, dtype=float), self.H, self.R)
        w = self.weights
        chi = sigma_points(x_pred, P_pred, w.spread)
        Zs = chi @ Hm.T
        z_hat, HPH = unscented_moments(Zs, w)
        S = symmetrize(HPH + Rm)
        Pxz = ((chi - x_pred) * w.cov[:, None]).T @ (Zs - z_hat)
        ch = scaled_cholesky(S, "innovation covariance S")
        K = Pxz @ ch.inverse()
        e = np.where(obs, zf - z_hat, 0.0)
        x = x_pred + K @ e
        P = joseph_update(P_pred, K, Hm, Rm)
        wh = ch.whiten(e)
        maha = float(wh @ wh)
        ll = gaussian_log_likelihood(maha, ch.logdet(), e.shape[0])
        new = FilterState(x=x, P=P, e_post=np.where(obs, zf - self.H @ x, 0.0))
        return new, StepInfo(x_pred, P_pred, e, S, K, ll, maha)

    def step(self, state: FilterState, u: float, z: ArrayLike) -> tuple[FilterState, StepInfo]:
        """Predict with the previous input ``u`` then update with ``z``.

        Parameters
        ----------
        state : FilterState
            A posteriori state of the previous sample.
        u : float
            Pump speed of the previous sample [rad/s].
        z : array_like, shape (m,)
            Measurement of this sample (NaN = missing channel).
        """
        x_pred, P_pred = self.predict(state, u)
        return self.update(state, x_pred, P_pred, z)
