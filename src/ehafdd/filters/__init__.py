"""Mode filters of the FDD strategies: KF, EKF and SVSF (FBL / VBL).

NumPy reference implementations (one function per thesis equation) live in
:mod:`~ehafdd.filters.kalman` and :mod:`~ehafdd.filters.svsf`; the compiled fast path of
the whole bank is :mod:`~ehafdd.filters._fast` (imported lazily by :mod:`ehafdd.imm`,
so ``import ehafdd.filters`` never triggers a numba compile).
"""

from __future__ import annotations

from ._linalg import ScaledCholesky, joseph_update, scaled_cholesky, symmetrize
from .base import MISSING_R, EHAModeModel, FilterState, StepInfo, gaussian_log_likelihood, mask_missing
from .kalman import ExtendedKalmanFilter, KalmanFilter, kalman_gain, kalman_update
from .svsf import SVSF, svsf_fbl_gain, svsf_vbl_gain, svsf_vbl_widths

__all__ = [
    "EHAModeModel",
    "FilterState",
    "StepInfo",
    "gaussian_log_likelihood",
    "mask_missing",
    "MISSING_R",
    "KalmanFilter",
    "ExtendedKalmanFilter",
    "kalman_gain",
    "kalman_update",
    "SVSF",
    "svsf_fbl_gain",
    "svsf_vbl_gain",
    "svsf_vbl_widths",
    "ScaledCholesky",
    "scaled_cholesky",
    "symmetrize",
    "joseph_update",
]
