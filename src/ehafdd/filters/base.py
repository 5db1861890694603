"""Common pieces of the mode filters: state containers and the eq. (6-4) mode model.

Every mode filter is a small immutable object with pure methods

* ``initial_state(x0, P0) -> FilterState``
* ``predict(state, u) -> (x_pred, P_pred)``          (a priori step, eqs. 2-26/2-28, 3-3/3-6)
* ``update(state, x_pred, P_pred, z) -> (FilterState, StepInfo)``   (a posteriori step)
* ``step(state, u, z)`` = predict then update.

Time convention: ``u`` is the input of the previous sample (x_{k|k-1} = f(x_{k-1|k-1},
u_{k-1})) and ``z`` the measurement of the current one.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..errors import ParameterError
from ..model import ModelConfig, jacobian_components, step_components
from ..params import ActuatorParams, Condition, actuator_vector, mode_vector, unpack_mode

__all__ = [
    "FilterState",
    "StepInfo",
    "EHAModeModel",
    "gaussian_log_likelihood",
    "mask_missing",
    "MISSING_R",
    "measurement_model_arrays",
    "boundary_widths",
]

_LOG_2PI = float(np.log(2.0 * np.pi))
_DEFAULT_CONFIG = ModelConfig()
#: Innovation variance given to a missing channel: with e_i = 0 it adds
#: -(log(1/(2 pi)) + log(2 pi)) / 2 = 0 to log N, i.e. nothing.
MISSING_R = 1.0 / (2.0 * np.pi)


@dataclass(frozen=True)
class FilterState:
    """A posteriori state of one mode filter.

    Attributes
    ----------
    x : ndarray, shape (n,)
        x_{k|k}.
    P : ndarray, shape (n, n)
        P_{k|k}.
    e_post : ndarray, shape (m,)
        A posteriori measurement error E_{z,k|k} = z_k - H x_{k|k} (eq. 3-16); used by
        the SVSF memory term, zeros before the first update.
    """

    x: NDArray[np.float64]
    P: NDArray[np.float64]
    e_post: NDArray[np.float64]


@dataclass(frozen=True)
class StepInfo:
    """Diagnostics of one update.

    Attributes
    ----------
    x_pred, P_pred : ndarray
        A priori state and covariance.
    innovation : ndarray, shape (m,)
        E_{z,k|k-1} = z_k - H x_{k|k-1} (eq. 3-5).
    S : ndarray, shape (m, m)
        H P_pred H^T + R (eq. 3-6).
    gain : ndarray, shape (n, m)
        The gain actually used.
    log_likelihood : float
        log N(E; 0, S) (eq. 2-49 corrected, errata A6).
    nis : float
        E^T S^-1 E.
    """

    x_pred: NDArray[np.float64]
    P_pred: NDArray[np.float64]
    innovation: NDArray[np.float64]
    S: NDArray[np.float64]
    gain: NDArray[np.float64]
    log_likelihood: float
    nis: float


def measurement_model_arrays(
    measurement_matrix: ArrayLike, process_noise_cov: ArrayLike, measurement_noise_cov: ArrayLike, full_rank: bool
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """H (m, 4), Q (4, 4) and R (m, m) of a mode filter as float arrays, checked once at construction.

    Parameters
    ----------
    measurement_matrix : array_like, shape (m, 4)
        H.
    process_noise_cov : array_like, shape (4, 4)
        Q.
    measurement_noise_cov : array_like, shape (m, m)
        R.
    full_rank : bool
        Require full row rank of H (the switching-gain filters use its pseudo-inverse).

    Raises
    ------
    ParameterError
    """
    H = np.array(measurement_matrix, dtype=float)
    if H.ndim != 2 or H.shape[1] != 4 or (full_rank and np.linalg.matrix_rank(H) != H.shape[0]):
        what = "a full-rank (m, 4) matrix" if full_rank else "an (m, 4) matrix (4 columns)"
        raise ParameterError(f"measurement_matrix must be {what}, got shape {H.shape}")
    m = H.shape[0]
    Q = np.array(process_noise_cov, dtype=float)
    R = np.array(measurement_noise_cov, dtype=float)
    if Q.shape != (4, 4) or R.shape != (m, m):
        raise ParameterError(f"Q must be (4, 4) and R ({m}, {m}), got {Q.shape} and {R.shape}")
    return H, Q, R


def boundary_widths(name: str, widths: ArrayLike, m: int) -> NDArray[np.float64]:
    """``widths`` as m positive floats (a switching-gain filter's boundary layer), else ParameterError.

    Parameters
    ----------
    name : str
        The argument's name (for the message).
    widths : array_like, shape (m,)
    m : int
        Number of measured channels.
    """
    w = np.array(widths, dtype=float)
    if w.shape != (m,) or not np.all(w > 0):
        raise ParameterError(f"{name} must be {m} positive widths, got {w}")
    return w


def gaussian_log_likelihood(maha: float, logdet: float, m: int) -> float:
    r"""log N(e; 0, S) from e^T S^-1 e and log det S (eq. 2-49 corrected, errata A6).

    .. math:: \log\Lambda = -\tfrac12\left(e^T S^{-1} e + \log\det S + m\log 2\pi\right)
    """
    return -0.5 * (maha + logdet + m * _LOG_2PI)


def mask_missing(
    z: NDArray[np.float64], H: NDArray[np.float64], R: NDArray[np.float64]
) -> tuple[NDArray[np.bool_], NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    r"""Per-channel masking of missing (NaN) measurements, the exact likelihood trick.

    For a missing channel i the row i of H is set to 0, z_i to 0 (so E_i = 0), and row /
    column i of R to 0 except :math:`R_{ii} = 1/(2\pi)`.  Then S = H P H^T + R is block
    diagonal with the observed block unchanged and :math:`S_{ii} = 1/(2\pi)`, so

    * the gain K = P H^T S^-1 has a zero column i (channel i corrects nothing);
    * :math:`\log N(E; 0, S) = \log N(E_o; 0, S_{oo})`: channel i adds
      :math:`-\tfrac12(0 + \log(1/2\pi) + \log 2\pi) = 0`;
    * the Joseph form with this H and R equals the reduced-dimension one.

    Returns
    -------
    observed : ndarray of bool, shape (m,)
    z_filled : ndarray, shape (m,)
        z with 0 at missing channels.
    H_masked, R_masked : ndarray
    """
    z = np.asarray(z, dtype=float)
    obs = ~np.isnan(z)
    if obs.all():
        return obs, z, H, R
    zf = np.where(obs, z, 0.0)
    Hm = H * obs[:, None]
    Rm = R * np.outer(obs, obs) + np.diag(np.where(obs, 0.0, MISSING_R))
    return obs, zf, Hm, Rm


@dataclass(frozen=True)
class EHAModeModel:
    """The filter model of one condition: f and its Jacobian (eqs. 6-4, 6-5).

    Parameters
    ----------
    coefficients : array_like, shape (7,)
        ``[a1, a2, a3, Lt, QL0, Ko, pt]`` of the mode (:data:`~ehafdd.params.MODE_COLUMNS`;
        the first five alone mean eq. 6-5).
    actuator : ActuatorParams
    config : ModelConfig
        Discretisation (default ``implicit``, see :mod:`ehafdd.model`).
    """

    coefficients: NDArray[np.float64]
    actuator: ActuatorParams
    config: ModelConfig = _DEFAULT_CONFIG

    @classmethod
    def of(
        cls, condition: Condition | ArrayLike, actuator: ActuatorParams, config: ModelConfig = _DEFAULT_CONFIG
    ) -> EHAModeModel:
        """Build from a :class:`~ehafdd.params.Condition` or coefficient vector."""
        c = condition.coefficients() if isinstance(condition, Condition) else mode_vector(condition)
        return cls(coefficients=np.array(c, dtype=float), actuator=actuator, config=config)

    def _args(self) -> tuple:
        """Scalar arguments of the ``*_components`` kernels: coefficients, actuator, scheme."""
        return (
            *(float(v) for v in unpack_mode(self.coefficients)),
            *(float(v) for v in actuator_vector(self.actuator)),
            self.config.code, int(self.config.n_substeps),
        )  # fmt: skip

    def f(self, x: NDArray, u: float) -> NDArray[np.float64]:
        """x_{k+1} = f(x_k, u_k), eq. (6-4)."""
        return np.array(step_components(float(x[0]), float(x[1]), float(x[2]), float(x[3]), float(u), *self._args()))

    def F(self, x: NDArray, u: float) -> NDArray[np.float64]:
        """Jacobian df/dx at (x_k, u_k) (eq. 2-27; derived from f, errata A11)."""
        j = jacobian_components(float(x[0]), float(x[1]), float(x[2]), float(x[3]), float(u), *self._args())
        F = np.zeros((4, 4))
        F[0, :3] = j[0:3]
        F[1, :3] = j[3:6]
        F[2, :3] = j[6:9]
        F[3, 1] = j[9]
        F[3, 2] = j[10]
        return F
