r"""Sliding innovation filter (SIF), NumPy reference.

The SIF of Gadsden and Al-Shabi (2020), the successor of the SVSF: a switching gain driven
by the innovation alone, with no memory term and no smoothing of the previous a posteriori
error.  For the (linearised) model x_{k+1} = f(x_k, u_k), z = H x:

.. math::

    \hat x_{k+1|k} = f(\hat x_{k|k}, u_k), \qquad P_{k+1|k} = F P_{k|k} F^T + Q,

    \tilde z_{k+1|k} = z_{k+1} - H\hat x_{k+1|k},

    K_{k+1} = H^+\,\overline{\mathrm{sat}}\!\left(|\tilde z_{k+1|k}| / \delta\right), \qquad
    \overline{\mathrm{sat}}(a)_{ii} = \min(1, a_i),

    \hat x_{k+1|k+1} = \hat x_{k+1|k} + K_{k+1}\tilde z_{k+1|k},

    P_{k+1|k+1} = (I - K H) P_{k+1|k} (I - K H)^T + K R K^T.

This is the plain SIF of the paper (not the extended or adaptive variants): the gain
saturates at the pseudo-inverse (a full correction of that channel) when the innovation
leaves the sliding boundary layer of width :math:`\delta_i`, and is proportional to the
innovation inside it.  The covariance is the Joseph form with the gain actually used
(valid for any gain; the SIF gain is not the Kalman gain, so the short form (I - KH)P
would be wrong).  P is not used by the gain: it is propagated for the likelihood of the
IMM, which uses the a priori innovation and S = H P_{k+1|k} H^T + R like the EKF and the
SVSF.

Measurement model: H = I4 of eq. (6-7) (all four states, velocity and acceleration
differentiated from the position), as for the SVSF.  The gain H^+ sat(.) corrects only the
states that H reaches: with the EKF's H = [x1; x4] of eq. (6-6) the velocity and the
acceleration would never be corrected (H^+ = H^T), so the SIF needs a full-rank square H.
For H = I4 the gain is diagonal and equals the SVSF gain with fixed boundary layer
:math:`\bar A_i / \max(|E_i|, \psi_i)` at memory gamma = 0 and psi = delta (the fast path
uses this identity).

Missing channels (NaN): zero innovation, so a zero gain column; S, the Joseph form and
the likelihood use the masked H, R of :func:`~ehafdd.filters.base.mask_missing`.

References
----------
Gadsden, S. A. and Al-Shabi, M. (2020), The sliding innovation filter, IEEE Access 8,
96129-96138, doi:10.1109/ACCESS.2020.2995345.  Thesis eqs. (6-4)/(6-5) (mode model),
(6-7) (measurement), (2-44) (Joseph form).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..model import H_SVSF
from ._linalg import joseph_update, scaled_cholesky, symmetrize
from .base import (
    EHAModeModel,
    FilterState,
    StepInfo,
    boundary_widths,
    gaussian_log_likelihood,
    mask_missing,
    measurement_model_arrays,
)

__all__ = ["SlidingInnovationFilter", "sif_gain", "sif_update"]


def sif_gain(innovation: NDArray, delta: NDArray, H_pinv: NDArray) -> NDArray[np.float64]:
    r"""SIF gain :math:`K = H^+\,\overline{\mathrm{sat}}(|\tilde z| / \delta)` (Gadsden and Al-Shabi 2020).

    Parameters
    ----------
    innovation : ndarray, shape (m,)
        A priori innovation z - H x_pred.
    delta : ndarray, shape (m,)
        Sliding boundary layer widths (measurement units).
    H_pinv : ndarray, shape (n, m)
        Pseudo-inverse of H.
    """
    return H_pinv @ np.diag(np.minimum(1.0, np.abs(innovation) / delta))


def sif_update(
    x_pred: NDArray, P_pred: NDArray, z: NDArray, H: NDArray, R: NDArray, delta: NDArray, H_pinv: NDArray | None = None
) -> tuple[FilterState, StepInfo]:
    """SIF measurement update (gain, state, Joseph covariance) and the Gaussian likelihood of the innovation.

    Works for any linear measurement z = H x (NaN entries of ``z`` are missing channels).

    Parameters
    ----------
    x_pred, P_pred : ndarray
        A priori state (n,) and covariance (n, n).
    z : ndarray, shape (m,)
    H : ndarray, shape (m, n)
    R : ndarray, shape (m, m)
    delta : ndarray, shape (m,)
        Boundary layer widths.
    H_pinv : ndarray, optional
        Pseudo-inverse of H (computed when omitted).
    """
    Hp = np.linalg.pinv(H) if H_pinv is None else H_pinv
    obs, zf, Hm, Rm = mask_missing(np.asarray(z, dtype=float), H, R)
    e = np.where(obs, zf - H @ x_pred, 0.0)
    K = sif_gain(e, delta, Hp)
    x = x_pred + K @ e
    P = joseph_update(P_pred, K, Hm, Rm)
    S = symmetrize(Hm @ P_pred @ Hm.T + Rm)
    ch = scaled_cholesky(S, "innovation covariance S")
    w = ch.whiten(e)
    maha = float(w @ w)
    ll = gaussian_log_likelihood(maha, ch.logdet(), e.shape[0])
    state = FilterState(x=x, P=P, e_post=np.where(obs, zf - H @ x, 0.0))
    return state, StepInfo(x_pred, P_pred, e, S, K, ll, maha)


@dataclass(frozen=True)
class SlidingInnovationFilter:
    """SIF mode filter of one EHA condition (eq. 6-4 model, H = I4 of eq. 6-7 by default).

    Parameters
    ----------
    model : EHAModeModel
    process_noise_cov : array_like, shape (4, 4)
        Q (for P, which the likelihood needs).
    measurement_noise_cov : array_like, shape (m, m)
        R.
    delta : array_like, shape (m,)
        Sliding boundary layer widths (SI units of each channel).
    measurement_matrix : array_like, shape (m, 4)
        Full row rank; defaults to I4.

    References
    ----------
    Gadsden and Al-Shabi (2020), The sliding innovation filter, IEEE Access 8, 96129-96138;
    thesis eqs. (6-4) (model), (6-7) (measurement), (2-44) (Joseph form).
    """

    model: EHAModeModel
    process_noise_cov: NDArray[np.float64]
    measurement_noise_cov: NDArray[np.float64]
    delta: NDArray[np.float64]
    measurement_matrix: NDArray[np.float64] = field(default_factory=lambda: np.array(H_SVSF))
    H: NDArray = field(init=False, repr=False)
    H_pinv: NDArray = field(init=False, repr=False)
    Q: NDArray = field(init=False, repr=False)
    R: NDArray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        H, Q, R = measurement_model_arrays(
            self.measurement_matrix, self.process_noise_cov, self.measurement_noise_cov, full_rank=True
        )
        delta = boundary_widths("delta", self.delta, H.shape[0])
        object.__setattr__(self, "H", H)
        object.__setattr__(self, "H_pinv", np.linalg.pinv(H))
        object.__setattr__(self, "delta", delta)
        object.__setattr__(self, "Q", Q)
        object.__setattr__(self, "R", R)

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
        """A priori step: x = f(x, u), P = F P F^T + Q (F at the a posteriori state).

        Parameters
        ----------
        state : FilterState
            A posteriori state of the previous sample.
        u : float
            Pump speed of the previous sample [rad/s].
        """
        F = self.model.F(state.x, u)
        x = self.model.f(state.x, u)
        return x, symmetrize(F @ state.P @ F.T + self.Q)

    def update(
        self, state: FilterState, x_pred: NDArray, P_pred: NDArray, z: ArrayLike
    ) -> tuple[FilterState, StepInfo]:
        """A posteriori step (module docstring).

        Parameters
        ----------
        state : FilterState
            Previous a posteriori state (its a posteriori error enters the memory term, if any).
        x_pred, P_pred : ndarray
            A priori state and covariance of this sample.
        z : array_like, shape (m,)
            Measurement (NaN = missing channel).
        """
        return sif_update(x_pred, P_pred, np.asarray(z, dtype=float), self.H, self.R, self.delta, self.H_pinv)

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
