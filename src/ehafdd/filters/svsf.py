r"""Smooth variable structure filter (SVSF), fixed (FBL) and varying (VBL) boundary layer.

NumPy reference, H = I4 measurement of eq. (6-7) (any invertible H works; H^+ is its
pseudo-inverse).  Symbols: E = z - H x_{k+1|k} (a priori error, eq. 2-37),
E_post = z_k - H x_{k|k} (a posteriori error of the previous step, eq. 3-16),
gamma the memory (convergence rate, errata B7), psi the boundary-layer widths.

Gain (eq. 2-43 as intended, errata A3):

.. math::

    \bar A = |E| + \gamma |E_{post}|, \qquad
    K = H^+ \,\mathrm{diag}\!\left(\bar A \circ \mathrm{sat}(E/\psi)\right)\mathrm{diag}(E)^{-1},
    \qquad \hat x_{k+1|k+1} = \hat x_{k+1|k} + K E

Per channel, :math:`\bar A_i\,\mathrm{sat}(E_i/\psi_i)/E_i = \bar A_i/\max(|E_i|, \psi_i)`, which
is how the gain is evaluated: it is finite for E_i = 0 (the zero-innovation guard) and
equals the printed expression everywhere else.

VBL (eq. 2-46 with the outer inverse, errata A4):
:math:`\psi = (\mathrm{diag}(\bar A)^{-1} H P_{k+1|k} H^T S^{-1})^{-1}`, a full m x m
matrix; its channel widths are taken either as

* ``psi_shape='matrix'`` (default, the common reading, errata B5): the diagonal of that
  matrix, :math:`\psi_i = \bar A_i\,[S (H P H^T)^{-1}]_{ii}`;
* ``psi_shape='gain'``: from the diagonal of :math:`HPH^TS^{-1}` (the Kalman gain for
  H = I), :math:`\psi_i = \bar A_i / [HPH^TS^{-1}]_{ii}`.

Channel i is *inside* the layer when :math:`\psi_i < \psi_{max,i}`; there the gain is
the Kalman gain (row i of :math:`H^+ P H^T S^{-1}`), which is the exact VBL solution of
eq. (2-42) (Gadsden): with every channel inside, the SVSF correction equals the Kalman
correction.  A saturated channel uses the SVSF gain with :math:`\psi_i = \psi_{max,i}`.
``saturation='element'`` (default) decides per channel (eq. 2-46 compares
:math:`|\psi|` with :math:`\psi_{max}` element-wise and Section 6 tunes psi_max per
channel); ``saturation='all'`` switches every channel to the saturated SVSF gain as soon
as one channel saturates (the all-or-nothing combined SVSF-KF of the literature).

Covariance: Joseph form of eq. (2-44) with the gain actually used (errata A5).

Missing channels (NaN in z, ``--missing predict``): E_i = 0, Abar_i = 0 and E_post,i = 0,
S, the Kalman gain and the likelihood use the masked H, R of
:func:`~ehafdd.filters.base.mask_missing`; the VBL widths use the observed block of
H P H^T.  The gain *column* of a missing channel is always 0 (nothing is corrected from
it).  Its state row: FBL and saturated VBL rows are Abar_i / max(|E_i|, psi_i) = 0; in the
VBL a missing channel has width Abar_i (...) = 0, so it is inside the layer and its row is
the Kalman row of the masked Kalman gain (the state is corrected from the observed
channels, as the Kalman filter would); it never triggers ``saturation='all'``.  With every
observed channel inside, the masked VBL equals the masked Kalman filter.
The likelihood uses the a priori error and S = H P H^T + R like the EKF.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..errors import ParameterError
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

__all__ = ["SVSF", "svsf_fbl_gain", "svsf_vbl_widths", "svsf_vbl_gain", "BOUNDARY", "SATURATION", "PSI_SHAPE"]

BOUNDARY = ("fbl", "vbl")
SATURATION = ("element", "all")
PSI_SHAPE = ("matrix", "gain")


def svsf_fbl_gain(e_pred: NDArray, abar: NDArray, psi: NDArray, H_pinv: NDArray) -> NDArray:
    r"""SVSF gain with boundary layer ``psi`` (eq. 2-43 as intended, errata A3).

    :math:`K = H^+\mathrm{diag}(\bar A_i / \max(|E_i|, \psi_i))`, i.e.
    :math:`H^+\mathrm{diag}(\bar A\circ\mathrm{sat}(E/\psi))\mathrm{diag}(E)^{-1}` with the
    E_i = 0 limit.
    """
    return H_pinv @ np.diag(abar / np.maximum(np.abs(e_pred), psi))


def svsf_vbl_widths(abar: NDArray, HPHt: NDArray, S: NDArray, R: NDArray, psi_shape: str) -> NDArray:
    """Channel widths of the VBL (eq. 2-46 corrected, errata A4); see the module docstring.

    ``'matrix'``: psi_i = Abar_i [S (HPH^T)^-1]_ii = Abar_i (1 + [R (HPH^T)^-1]_ii);
    ``'gain'``: psi_i = Abar_i / [HPH^T S^-1]_ii (infinite where that entry is <= 0).
    """
    if psi_shape == "matrix":
        Pinv = scaled_cholesky(symmetrize(HPHt), "a priori covariance H P H^T").inverse()
        return abar * (1.0 + np.einsum("ij,ji->i", R, Pinv))
    Sinv = scaled_cholesky(S, "innovation covariance S").inverse()
    g = np.einsum("ij,ji->i", HPHt, Sinv)
    with np.errstate(divide="ignore"):
        return np.where(g > 0, abar / np.where(g > 0, g, 1.0), np.inf)


def svsf_vbl_gain(
    e_pred: NDArray,
    abar: NDArray,
    psi: NDArray,
    psi_max: NDArray,
    K_kf: NDArray,
    H: NDArray,
    H_pinv: NDArray,
    saturation: str,
    observed: NDArray | None = None,
) -> NDArray:
    """VBL gain: Kalman rows inside the layer, saturated SVSF rows outside (eq. 2-46).

    Rows are taken in channel space (H K); for H = I4 they are the rows of K.
    ``observed`` (bool, (m,)) marks the measured channels: a missing channel has
    E_i = Abar_i = 0, hence width 0, and is always inside the layer (its row is the Kalman
    row of the masked gain; with ``'all'`` saturated, the SVSF row, which is 0).
    """
    K_sat = svsf_fbl_gain(e_pred, abar, psi_max, H_pinv)
    out = psi >= psi_max
    if observed is not None:
        out = out & observed  # a missing channel (Abar_i = 0, psi_i = 0) is inside the layer
    if saturation == "all":
        return K_sat if out.any() else K_kf
    if not out.any():
        return K_kf
    G = np.where(out[:, None], H @ K_sat, H @ K_kf)
    return H_pinv @ G


@dataclass(frozen=True)
class SVSF:
    """SVSF mode filter with fixed or varying boundary layer.

    Parameters
    ----------
    model : EHAModeModel
    process_noise_cov : array_like, shape (4, 4)
        Q (used for P, which the VBL and the likelihood need).
    measurement_noise_cov : array_like, shape (m, m)
        R.
    boundary : {'fbl', 'vbl'}
    psi : array_like, shape (m,)
        FBL width (``psi_fbl``) or VBL saturation limit (``psi_max``).
    memory : float
        gamma in [0, 1).
    saturation : {'element', 'all'}
        VBL saturation rule (module docstring).
    psi_shape : {'matrix', 'gain'}
        VBL width definition (module docstring).
    measurement_matrix : array_like, shape (m, 4)
        Defaults to I4 (eq. 6-7).
    """

    model: EHAModeModel
    process_noise_cov: NDArray[np.float64]
    measurement_noise_cov: NDArray[np.float64]
    boundary: Literal["fbl", "vbl"]
    psi: NDArray[np.float64]
    memory: float = 0.1
    saturation: Literal["element", "all"] = "element"
    psi_shape: Literal["matrix", "gain"] = "matrix"
    measurement_matrix: NDArray[np.float64] = field(default_factory=lambda: np.array(H_SVSF))
    H: NDArray = field(init=False, repr=False)
    H_pinv: NDArray = field(init=False, repr=False)
    Q: NDArray = field(init=False, repr=False)
    R: NDArray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        if self.boundary not in BOUNDARY:
            raise ParameterError(f"boundary must be one of {BOUNDARY}, got {self.boundary!r}")
        if self.saturation not in SATURATION:
            raise ParameterError(f"saturation must be one of {SATURATION}, got {self.saturation!r}")
        if self.psi_shape not in PSI_SHAPE:
            raise ParameterError(f"psi_shape must be one of {PSI_SHAPE}, got {self.psi_shape!r}")
        if not 0.0 <= float(self.memory) < 1.0:
            raise ParameterError(f"memory (gamma) must be in [0, 1), got {self.memory}")
        H, Q, R = measurement_model_arrays(
            self.measurement_matrix, self.process_noise_cov, self.measurement_noise_cov, full_rank=True
        )
        psi = boundary_widths("psi", self.psi, H.shape[0])
        object.__setattr__(self, "H", H)
        object.__setattr__(self, "H_pinv", np.linalg.pinv(H))
        object.__setattr__(self, "psi", psi)
        object.__setattr__(self, "R", R)
        object.__setattr__(self, "Q", Q)

    @property
    def measurement_dim(self) -> int:
        """m."""
        return int(self.H.shape[0])

    def initial_state(self, x0: ArrayLike, P0: ArrayLike) -> FilterState:
        """x_{0|0}, P_{0|0}, E_{z,0|0} = 0."""
        return FilterState(np.array(x0, dtype=float), np.array(P0, dtype=float), np.zeros(self.measurement_dim))

    def predict(self, state: FilterState, u: float) -> tuple[NDArray, NDArray]:
        """A priori step, eqs. (3-10)/(3-12) ((3-17)/(3-19) for the VBL)."""
        F = self.model.F(state.x, u)
        x = self.model.f(state.x, u)
        P = symmetrize(F @ state.P @ F.T + self.Q)
        return x, P

    def update(self, state: FilterState, x_pred: NDArray, P_pred: NDArray, z: ArrayLike):
        """A posteriori step: eqs. (3-11)..(3-16) (FBL) or (3-18)..(3-24) (VBL), corrected."""
        H, R = self.H, self.R
        obs, zf, Hm, Rm = mask_missing(np.asarray(z, dtype=float), H, R)
        full = bool(obs.all())
        e = np.where(obs, zf - H @ x_pred, 0.0)  # eq. (3-11); 0 on missing channels
        HPHt = symmetrize(Hm @ P_pred @ Hm.T)
        S = symmetrize(HPHt + Rm)  # eq. (3-12) (observed block; 1/(2 pi) on missing channels)
        ch = scaled_cholesky(S, "innovation covariance S")
        abar = np.where(obs, np.abs(e) + self.memory * np.abs(state.e_post), 0.0)
        if self.boundary == "fbl":
            K = svsf_fbl_gain(e, abar, self.psi, self.H_pinv)  # eq. (3-13) corrected
        else:
            K_kf = P_pred @ Hm.T @ ch.inverse()
            # widths of the observed block: (H P H^T)_oo inverted as diag-padded block matrix
            HPHt_w = HPHt if full else HPHt + np.diag((~obs).astype(float))
            psi = svsf_vbl_widths(abar, HPHt_w, S, R, self.psi_shape)  # eq. (3-20) corrected
            K = svsf_vbl_gain(
                e, abar, psi, self.psi, K_kf, H, self.H_pinv, self.saturation, None if full else obs
            )  # eq. (3-21)
        x = x_pred + K @ e  # eq. (3-14)/(3-22)
        P = joseph_update(P_pred, K, Hm, Rm)  # eq. (2-44) instead of (3-15)/(3-23)
        w = ch.whiten(e)
        maha = float(w @ w)
        ll = gaussian_log_likelihood(maha, ch.logdet(), e.shape[0])
        new = FilterState(x=x, P=P, e_post=np.where(obs, zf - H @ x, 0.0))  # eq. (3-16)/(3-24)
        return new, StepInfo(x_pred, P_pred, e, S, K, ll, maha)

    def step(self, state: FilterState, u: float, z: ArrayLike) -> tuple[FilterState, StepInfo]:
        """Predict with the previous input then update."""
        x_pred, P_pred = self.predict(state, u)
        return self.update(state, x_pred, P_pred, z)
