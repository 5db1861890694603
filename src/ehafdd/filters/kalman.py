r"""Kalman filter (KF) and extended Kalman filter (EKF), NumPy reference.

Equations (thesis numbering, with errata A1/A2 applied):

* prediction, eqs. (2-20)/(2-26), (3-3): :math:`\hat x_{k+1|k} = f(\hat x_{k|k}, u_k)`
* Jacobian, eq. (2-27)/(3-4): :math:`F = \partial f/\partial x` at :math:`\hat x_{k|k}`
* a priori covariance, eqs. (2-21)/(2-28), (3-6): :math:`P_{k+1|k} = F P_{k|k} F^T + Q`
* innovation and its covariance, eqs. (3-5)/(3-6): :math:`E = z - H\hat x_{k+1|k}`,
  :math:`S = H P_{k+1|k} H^T + R`
* gain, eqs. (2-22)/(2-29)/(3-7) corrected (errata A1): :math:`K = P_{k+1|k} H^T S^{-1}`
* state update, eqs. (2-23)/(2-30)/(3-8) (errata A2): :math:`\hat x_{k+1|k+1} = \hat x_{k+1|k} + K E`
* covariance: Joseph form of eq. (2-44) instead of eqs. (2-24)/(2-31)/(3-9),
  :math:`P^+ = (I-KH)P(I-KH)^T + K R K^T` (equal for the optimal gain, PSD by construction).

S is factorised by an equilibrated Cholesky (:mod:`ehafdd.filters._linalg`); no matrix
is inverted explicitly except S^-1 (from its factor) for the gain.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..errors import ParameterError
from ..model import H_EKF
from ._linalg import ScaledCholesky, joseph_update, scaled_cholesky, symmetrize
from .base import EHAModeModel, FilterState, StepInfo, gaussian_log_likelihood, mask_missing

__all__ = ["KalmanFilter", "ExtendedKalmanFilter", "kalman_gain", "kalman_update"]


def _mat(a: ArrayLike, name: str, shape: tuple[int, ...] | None = None) -> NDArray[np.float64]:
    m = np.array(a, dtype=float)
    if shape is not None and m.shape != shape:
        raise ParameterError(f"{name} must have shape {shape}, got {m.shape}")
    m.setflags(write=False)
    return m


def kalman_gain(P_pred: NDArray, H: NDArray, R: NDArray) -> tuple[NDArray, NDArray, ScaledCholesky]:
    """Kalman gain K = P H^T S^-1 with S = H P H^T + R (eq. 3-7 corrected, errata A1).

    Returns
    -------
    K, S, chol
        Gain, innovation covariance and its :class:`~ehafdd.filters._linalg.ScaledCholesky`.
    """
    S = symmetrize(H @ P_pred @ H.T + R)
    ch = scaled_cholesky(S, "innovation covariance S")
    K = P_pred @ H.T @ ch.inverse()
    return K, S, ch


def kalman_update(x_pred: NDArray, P_pred: NDArray, z: NDArray, H: NDArray, R: NDArray) -> tuple[FilterState, StepInfo]:
    """Measurement update of the KF/EKF (eqs. 3-5..3-8, Joseph covariance).

    A NaN entry of ``z`` is a missing channel (GUIDE section 7, ``--missing predict``):
    :func:`~ehafdd.filters.base.mask_missing` zeroes its row of H and its innovation and
    sets its row/column of R to 1/(2 pi) on the diagonal, so it gets zero gain and adds
    exactly 0 to log N (the likelihood is the Gaussian density of the observed channels;
    equal to the reduced-dimension update, tested).  All channels missing = prediction.
    """
    obs, zf, Hm, Rm = mask_missing(z, H, R)
    e = np.where(obs, zf - H @ x_pred, 0.0)
    K, S, ch = kalman_gain(P_pred, Hm, Rm)
    x = x_pred + K @ e
    P = joseph_update(P_pred, K, Hm, Rm)
    w = ch.whiten(e)
    maha = float(w @ w)
    ll = gaussian_log_likelihood(maha, ch.logdet(), e.shape[0])
    state = FilterState(x=x, P=P, e_post=np.where(obs, zf - H @ x, 0.0))
    return state, StepInfo(x_pred, P_pred, e, S, K, ll, maha)


class _KalmanBase(ABC):
    """Shared update/step of the Kalman-type mode filters; subclasses define the prediction."""

    H: NDArray
    Q: NDArray
    R: NDArray

    @property
    def measurement_dim(self) -> int:
        """m, the number of measured channels."""
        return int(self.H.shape[0])

    def initial_state(self, x0: ArrayLike, P0: ArrayLike) -> FilterState:
        """Filter state x_{0|0}, P_{0|0}."""
        return FilterState(np.array(x0, dtype=float), np.array(P0, dtype=float), np.zeros(self.measurement_dim))

    @abstractmethod
    def predict(self, state: FilterState, u: float) -> tuple[NDArray, NDArray]:
        """A priori step: (x_{k|k-1}, P_{k|k-1})."""

    def update(self, state: FilterState, x_pred: NDArray, P_pred: NDArray, z: ArrayLike):
        """A posteriori step (eqs. 3-5..3-9, Joseph form)."""
        return kalman_update(x_pred, P_pred, np.asarray(z, dtype=float), self.H, self.R)

    def step(self, state: FilterState, u: float, z: ArrayLike) -> tuple[FilterState, StepInfo]:
        """Predict with the previous input ``u`` then update with ``z``."""
        x_pred, P_pred = self.predict(state, u)
        return self.update(state, x_pred, P_pred, z)


@dataclass(frozen=True)
class KalmanFilter(_KalmanBase):
    """Linear Kalman filter, x_{k+1} = F x_k + B u_k, z = H x (eqs. 2-18..2-24).

    Parameters
    ----------
    transition_matrix : array_like, shape (n, n)
        F (A_sys).
    measurement_matrix : array_like, shape (m, n)
        H (C_sys).
    process_noise_cov : array_like, shape (n, n)
        Q.
    measurement_noise_cov : array_like, shape (m, m)
        R.
    input_matrix : array_like, shape (n,), optional
        B for a scalar input (zeros when omitted).
    """

    transition_matrix: NDArray[np.float64]
    measurement_matrix: NDArray[np.float64]
    process_noise_cov: NDArray[np.float64]
    measurement_noise_cov: NDArray[np.float64]
    input_matrix: NDArray[np.float64] | None = None
    H: NDArray = field(init=False, repr=False)
    Q: NDArray = field(init=False, repr=False)
    R: NDArray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        F = _mat(self.transition_matrix, "transition_matrix")
        n = F.shape[0]
        if F.shape != (n, n):
            raise ParameterError(f"transition_matrix must be square, got {F.shape}")
        H = _mat(self.measurement_matrix, "measurement_matrix")
        if H.ndim != 2 or H.shape[1] != n:
            raise ParameterError(f"measurement_matrix must have {n} columns, got shape {H.shape}")
        m = H.shape[0]
        object.__setattr__(self, "transition_matrix", F)
        object.__setattr__(self, "H", H)
        object.__setattr__(self, "Q", _mat(self.process_noise_cov, "process_noise_cov", (n, n)))
        object.__setattr__(self, "R", _mat(self.measurement_noise_cov, "measurement_noise_cov", (m, m)))
        B = np.zeros(n) if self.input_matrix is None else _mat(self.input_matrix, "input_matrix", (n,))
        object.__setattr__(self, "input_matrix", B)

    def predict(self, state: FilterState, u: float = 0.0) -> tuple[NDArray, NDArray]:
        """A priori step, eqs. (2-20)/(2-21)."""
        F = self.transition_matrix
        assert self.input_matrix is not None
        x = F @ state.x + self.input_matrix * u
        P = symmetrize(F @ state.P @ F.T + self.Q)
        return x, P


@dataclass(frozen=True)
class ExtendedKalmanFilter(_KalmanBase):
    """EKF of one EHA mode: eq. (6-4) model, H of eq. (6-6) by default.

    Parameters
    ----------
    model : EHAModeModel
    process_noise_cov : array_like, shape (4, 4)
    measurement_noise_cov : array_like, shape (m, m)
    measurement_matrix : array_like, shape (m, 4)
        Defaults to :data:`ehafdd.model.H_EKF` (position and dP).
    """

    model: EHAModeModel
    process_noise_cov: NDArray[np.float64]
    measurement_noise_cov: NDArray[np.float64]
    measurement_matrix: NDArray[np.float64] = field(default_factory=lambda: np.array(H_EKF))
    H: NDArray = field(init=False, repr=False)
    Q: NDArray = field(init=False, repr=False)
    R: NDArray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        H = _mat(self.measurement_matrix, "measurement_matrix")
        if H.ndim != 2 or H.shape[1] != 4:
            raise ParameterError(f"measurement_matrix must have 4 columns, got shape {H.shape}")
        m = H.shape[0]
        object.__setattr__(self, "H", H)
        object.__setattr__(self, "Q", _mat(self.process_noise_cov, "process_noise_cov", (4, 4)))
        object.__setattr__(self, "R", _mat(self.measurement_noise_cov, "measurement_noise_cov", (m, m)))

    def predict(self, state: FilterState, u: float) -> tuple[NDArray, NDArray]:
        """A priori step, eqs. (3-3), (3-4), (3-6); F at the (mixed) a posteriori state."""
        F = self.model.F(state.x, u)
        x = self.model.f(state.x, u)
        P = symmetrize(F @ state.P @ F.T + self.Q)
        return x, P
