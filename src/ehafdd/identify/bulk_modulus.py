r"""Effective bulk modulus by an augmented-state EKF (Section 5.2.4).

The state is augmented with the bulk modulus, :math:`x = [x, \dot x, \ddot x, \beta]`, and
propagated with eqs. (5-20)..(5-23):

.. math::

    x_{3,k+1} = \Big[1 - T\frac{a_2 V_0 + M L_t x_4}{M V_0}\Big]x_3
        - T\frac{A^2 + a_2 L_t}{M V_0} x_4 x_2
        - T\Big[\frac{2a_1 x_2 x_3}{M} + \frac{(a_1 x_2^2 + a_3)L_t}{M V_0}x_4\Big]\mathrm{sgn}(x_2)
        + T\frac{A u_k}{M V_0}x_4, \qquad x_{4,k+1} = x_{4,k}

with :math:`u_k = D_p\omega_k - \mathrm{sgn}(\Delta P_k) Q_{L0}` (the measured dP gives the sign)
and the measurement :math:`y = x_1` (eq. 5-24).  The Jacobian is eq. (5-25) with the
first-row correction of errata A10 (phi12 = T, phi13 = phi14 = phi21 = 0); it is checked
against finite differences in the tests.  Noise covariances default to eqs. (5-26), (5-27).
The covariance update uses the Joseph form.

Local observability is checked, as in Figure 5-3 (subplot 3), by the rank of
:math:`\mathcal O_k = [C;\ C\Phi_k;\ C\Phi_k^2;\ C\Phi_k^3]` after scaling each column by
the typical magnitude of its state (position, velocity, acceleration RMS of the estimate
and the current beta): unscaled, the beta column is ~1e-17 of the position column and any
rank test is meaningless.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, field
from typing import Any

import numba
import numpy as np
import pandas as pd
from numpy.typing import ArrayLike, NDArray

from .. import reference as ref
from .._atomic import save_figure
from ..errors import DataError, IdentifiabilityWarning
from ..params import ActuatorParams, Condition
from .runs import require_columns, sample_time

__all__ = [
    "BulkModulusResult",
    "estimate_bulk_modulus",
    "augmented_transition",
    "augmented_jacobian",
    "observability_rank",
    "BULK_MODULUS_TEST_AMPLITUDE_RAD_S",
    "BULK_MODULUS_TEST_FREQUENCY_HZ",
    "PROCESS_NOISE_DIAG",
    "MEASUREMENT_NOISE_VAR",
]

#: Test input of Section 5.2.4: a 124.6 rad/s, 10 Hz sine.
BULK_MODULUS_TEST_AMPLITUDE_RAD_S = ref.BULK_MODULUS_TEST_AMPLITUDE_RAD_S
BULK_MODULUS_TEST_FREQUENCY_HZ = ref.BULK_MODULUS_TEST_FREQUENCY_HZ
#: Q of eq. (5-26).
PROCESS_NOISE_DIAG = ref.BULK_MODULUS_PROCESS_NOISE_DIAG
#: R of eq. (5-27) [m^2].
MEASUREMENT_NOISE_VAR = ref.BULK_MODULUS_MEASUREMENT_NOISE_VAR


@numba.njit(cache=True)
def _f(x, u, a1, a2, a3, Lt, Dp, A, M, V0, T):  # noqa: ANN001, ANN202
    x1, x2, x3, b = x[0], x[1], x[2], x[3]
    s = np.sign(x2)
    MV0 = M * V0
    x3n = (
        (1.0 - T * (a2 * V0 + M * Lt * b) / MV0) * x3
        - T * (A * A + a2 * Lt) / MV0 * b * x2
        - T * (2.0 * a1 * x2 * x3 / M + (a1 * x2 * x2 + a3) * Lt / MV0 * b) * s
        + T * A * u / MV0 * b
    )
    out = np.empty(4)
    out[0] = x1 + T * x2
    out[1] = x2 + T * x3
    out[2] = x3n
    out[3] = b
    return out


@numba.njit(cache=True)
def _jac(x, u, a1, a2, a3, Lt, Dp, A, M, V0, T):  # noqa: ANN001, ANN202
    x2, x3, b = x[1], x[2], x[3]
    s = np.sign(x2)
    MV0 = M * V0
    F = np.eye(4)
    F[0, 1] = T
    F[1, 2] = T
    F[2, 1] = -T * s * (2.0 * a1 * x3 / M + 2.0 * a1 * Lt * x2 * b / MV0) - T * (A * A + a2 * Lt) / MV0 * b
    F[2, 2] = 1.0 - T * 2.0 * a1 * x2 * s / M - T * (a2 * V0 + Lt * M * b) / MV0
    F[2, 3] = (
        T * A * u / MV0 - T * x2 * (A * A + a2 * Lt) / MV0 - T * Lt / V0 * x3 - T * Lt * (a1 * x2 * x2 + a3) / MV0 * s
    )
    return F


@numba.njit(cache=True)
def _ekf(y, u, x0, P0, Q, R, a1, a2, a3, Lt, Dp, A, M, V0, T):  # noqa: ANN001, ANN202
    n = y.shape[0]
    xs = np.empty((n, 4))
    Ps = np.empty((n, 4))
    innov = np.empty(n)
    x = x0.copy()
    P = P0.copy()
    I4 = np.eye(4)
    for k in range(n):
        # update with y_k (C = [1 0 0 0])
        S = P[0, 0] + R
        K = P[:, 0] / S
        e = y[k] - x[0]
        innov[k] = e
        x = x + K * e
        IKC = I4.copy()
        IKC[:, 0] -= K
        P = IKC @ P @ IKC.T + R * np.outer(K, K)
        P = 0.5 * (P + P.T)
        xs[k] = x
        for i in range(4):
            Ps[k, i] = P[i, i]
        # predict to k+1
        F = _jac(x, u[k], a1, a2, a3, Lt, Dp, A, M, V0, T)
        x = _f(x, u[k], a1, a2, a3, Lt, Dp, A, M, V0, T)
        P = F @ P @ F.T + Q
    return xs, Ps, innov


def _cond_args(condition: Condition, actuator: ActuatorParams) -> tuple[float, ...]:
    f, lk = condition.friction, condition.leakage
    a = actuator
    return (f.a1, f.a2, f.a3, lk.coefficient, a.pump_displacement, a.piston_area, a.mass, a.chamber_volume)


def augmented_transition(
    x: ArrayLike, u: float, condition: Condition, actuator: ActuatorParams, dt: float | None = None
) -> NDArray[np.float64]:
    """f of eqs. (5-20)..(5-23) for one augmented state ``[x, v, a, beta]``; ``u`` [m^3/s] of eq. (5-19)."""
    T = actuator.sample_time if dt is None else dt
    return _f(np.asarray(x, dtype=float), float(u), *_cond_args(condition, actuator), T)  # type: ignore[call-arg]


def augmented_jacobian(
    x: ArrayLike, u: float, condition: Condition, actuator: ActuatorParams, dt: float | None = None
) -> NDArray[np.float64]:
    """Jacobian of eq. (5-25) (with errata A10) at one augmented state."""
    T = actuator.sample_time if dt is None else dt
    return _jac(np.asarray(x, dtype=float), float(u), *_cond_args(condition, actuator), T)  # type: ignore[call-arg]


def observability_rank(F: NDArray[np.float64], scales: ArrayLike, rtol: float = 1e-10) -> int:
    """Rank of the scaled local observability matrix [C; C F; C F^2; C F^3] (C = [1 0 0 0]).

    Parameters
    ----------
    F : ndarray, shape (4, 4)
        Jacobian at the current estimate.
    scales : array_like, shape (4,)
        Typical magnitudes of the states (columns are multiplied by them).
    rtol : float
        Singular values below ``rtol * s_max`` count as zero.
    """
    C = np.array([1.0, 0.0, 0.0, 0.0])
    rows = [C]
    for _ in range(3):
        rows.append(rows[-1] @ F)
    O = np.vstack(rows) * np.asarray(scales, dtype=float)[None, :]
    s = np.linalg.svd(O, compute_uv=False)
    return int((s > rtol * s[0]).sum())


@dataclass(frozen=True)
class BulkModulusResult:
    """Bulk-modulus estimate of the augmented EKF.

    Attributes
    ----------
    bulk_modulus_pa : float
        Final estimate (mean over the last 10 % of the run).
    convergence_time_s : float
        First time after which the estimate stays within ``tolerance`` of the final value.
    tolerance : float
    t : ndarray, shape (T,)
    beta : ndarray, shape (T,)
        Estimate per sample [Pa].
    beta_std : ndarray, shape (T,)
        Its posterior standard deviation.
    states : ndarray, shape (T, 3)
        Estimated position, velocity, acceleration.
    position_m : ndarray, shape (T,)
        Measured position.
    observability_rank : ndarray
        Rank per checked sample (every ``rank_every`` samples).
    rank_t : ndarray
    speed_column : str
        Column used as the pump speed.
    """

    bulk_modulus_pa: float
    convergence_time_s: float
    tolerance: float
    t: NDArray[np.float64] = field(repr=False)
    beta: NDArray[np.float64] = field(repr=False)
    beta_std: NDArray[np.float64] = field(repr=False)
    states: NDArray[np.float64] = field(repr=False)
    position_m: NDArray[np.float64] = field(repr=False)
    observability_rank: NDArray[np.int64] = field(repr=False)
    rank_t: NDArray[np.float64] = field(repr=False)
    speed_column: str = "omega_cmd"

    def time_within(self, reference: float, tol: float = 0.05) -> float:
        """First time after which the estimate stays within ``tol`` (relative) of ``reference``."""
        bad = np.abs(self.beta - reference) > tol * abs(reference)
        if not bad.any():
            return float(self.t[0])
        last = int(np.flatnonzero(bad)[-1])
        return float(self.t[last + 1]) if last + 1 < self.t.size else float("inf")

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready summary."""
        return {
            "bulk_modulus_pa": self.bulk_modulus_pa,
            "convergence_time_s": self.convergence_time_s,
            "tolerance": self.tolerance,
            "observability_rank_min": int(self.observability_rank.min()),
            "observability_rank_max": int(self.observability_rank.max()),
            "final_std_pa": float(self.beta_std[-1]),
            "observability_full_rank_fraction": float(np.mean(self.observability_rank == 4)),
            "speed_column": self.speed_column,
        }

    def to_pandas(self) -> pd.DataFrame:
        """Per-sample estimates."""
        return pd.DataFrame(
            {
                "t": self.t,
                "position_m": self.position_m,
                "position_est_m": self.states[:, 0],
                "velocity_est_m_s": self.states[:, 1],
                "acceleration_est_m_s2": self.states[:, 2],
                "beta_pa": self.beta,
                "beta_std_pa": self.beta_std,
            }
        )

    def plot(self, path: str | None = None) -> Any:
        """Figure 5-3 analogue: position, beta estimate, observability rank."""
        import matplotlib.pyplot as plt

        fig, ax = plt.subplots(3, 1, figsize=(8, 8), sharex=True)
        ax[0].plot(self.t, self.position_m * 1e3, label="measured")
        ax[0].plot(self.t, self.states[:, 0] * 1e3, "--", label="EKF")
        ax[0].set_ylabel("position [mm]")
        ax[0].legend()
        ax[1].plot(self.t, self.beta / 1e8)
        ax[1].axhline(self.bulk_modulus_pa / 1e8, color="k", lw=0.8, ls=":")
        ax[1].set_ylabel("beta [1e8 Pa]")
        ax[2].step(self.rank_t, self.observability_rank, where="post")
        ax[2].set_ylim(0, 5)
        ax[2].set_ylabel("observability rank")
        ax[2].set_xlabel("t [s]")
        fig.tight_layout()
        if path:
            save_figure(fig, path, dpi=110)
        return fig


def estimate_bulk_modulus(
    run: pd.DataFrame,
    condition: Condition,
    actuator: ActuatorParams,
    *,
    initial_beta: float = 1e8,
    initial_beta_std: float | None = None,
    process_noise_diag: ArrayLike = PROCESS_NOISE_DIAG,
    measurement_noise_var: float = MEASUREMENT_NOISE_VAR,
    tolerance: float = 0.05,
    rank_every: int = 100,
    speed_column: str | None = None,
) -> BulkModulusResult:
    """Estimate beta from a run (Section 5.2.4, eqs. 5-20..5-27).

    Parameters
    ----------
    run : DataFrame
        ``t, omega_cmd, position_m`` and, if present, ``delta_p_pa`` (sign of the leakage
        offset in u); a 124.6 rad/s, 10 Hz sine in the thesis.
    condition : Condition
        Friction and leakage coefficients of the run's condition.
    actuator : ActuatorParams
        Dp, A, M, V0 (its own ``bulk_modulus`` is not used).
    initial_beta : float
        beta_{0|0} [Pa] (the thesis tries 0 ... 5e8).
    initial_beta_std : float, optional
        Prior standard deviation of beta; default ``max(initial_beta, 1e8)``.
    process_noise_diag : array_like, shape (4,)
        Q of eq. (5-26).
    measurement_noise_var : float
        R of eq. (5-27) [m^2].
    tolerance : float
        Relative band for the convergence time.
    rank_every : int
        Observability rank is evaluated every this many samples.
    speed_column : str, optional
        Column holding the pump speed omega_p of eq. (5-19) [rad/s].  Default: the measured
        motor speed ``omega_motor_rad_s`` when the log has it (the pump turns with the motor,
        whose speed loop lags the command by ~20 Hz dynamics), else ``omega_cmd``.

    Returns
    -------
    BulkModulusResult

    Warns
    -----
    IdentifiabilityWarning
        If the piston barely moves (peak-to-peak position below 50 measurement-noise standard
        deviations) or the final standard deviation of beta exceeds half the estimate.
    """
    require_columns(run, ["t", "omega_cmd", "position_m"])
    T = sample_time(run)
    y = np.ascontiguousarray(run["position_m"].to_numpy(dtype=float))
    col = speed_column or ("omega_motor_rad_s" if "omega_motor_rad_s" in run.columns else "omega_cmd")
    require_columns(run, [col])
    om = run[col].to_numpy(dtype=float)
    sdp = np.sign(run["delta_p_pa"].to_numpy(dtype=float)) if "delta_p_pa" in run.columns else np.sign(om)
    u = np.ascontiguousarray(actuator.pump_displacement * om - sdp * condition.leakage.offset)
    Q = np.diag(np.asarray(process_noise_diag, dtype=float))
    if Q.shape != (4, 4):
        raise DataError("process_noise_diag must have 4 entries")
    sb = max(initial_beta, 1e8) if initial_beta_std is None else float(initial_beta_std)
    P0 = np.diag([measurement_noise_var, 1e-8, 1e-6, sb * sb])
    x0 = np.array([y[0], 0.0, 0.0, float(initial_beta)])
    args = _cond_args(condition, actuator)
    xs, Ps, _ = _ekf(y, u, x0, P0, Q, float(measurement_noise_var), *args, T)  # type: ignore[call-arg]
    if not np.all(np.isfinite(xs)):
        raise DataError("bulk-modulus EKF diverged (non-finite estimate); check the condition and input")
    t = run["t"].to_numpy(dtype=float)
    beta = xs[:, 3]
    n_tail = max(1, beta.size // 10)
    final = float(np.mean(beta[-n_tail:]))
    beta_sd = float(np.sqrt(max(Ps[-1, 3], 0.0)))
    stroke = float(np.ptp(y))
    if stroke < 50.0 * np.sqrt(measurement_noise_var) or beta_sd > 0.5 * abs(final):
        warnings.warn(
            f"bulk modulus poorly determined: position moves {stroke * 1e6:.3g} um peak-to-peak, "
            f"estimate {final:.3g} +- {beta_sd:.3g} Pa",
            IdentifiabilityWarning,
            stacklevel=2,
        )
    bad = np.abs(beta - final) > tolerance * abs(final)
    last_bad = int(np.flatnonzero(bad)[-1]) if bad.any() else -1
    conv = float(t[last_bad + 1]) if last_bad + 1 < t.size else float("inf")
    rms = np.sqrt(np.mean(xs[:, :3] ** 2, axis=0)) + 1e-30
    idx = np.arange(0, y.size, max(1, int(rank_every)))
    ranks = np.array(
        [
            observability_rank(
                _jac(xs[k], u[k], *args, T),  # type: ignore[call-arg]
                np.concatenate([rms, [max(abs(beta[k]), 1.0)]]),
            )
            for k in idx
        ]
    )
    return BulkModulusResult(
        bulk_modulus_pa=final,
        convergence_time_s=conv,
        tolerance=tolerance,
        t=t,
        beta=beta,
        beta_std=np.sqrt(np.maximum(Ps[:, 3], 0.0)),
        states=xs[:, :3],
        position_m=y,
        observability_rank=ranks,
        rank_t=t[idx],
        speed_column=col,
    )
