r"""Continuous fault severity: how large is the leakage and the friction, with its uncertainty.

The IMM bank answers *which* of the nine conditions fits; this module answers *how large*
the fault is, between and beyond the named settings, in the same pass over the data.  It
runs two scalar parameter filters on 10 ms blocks of the raw measurements (position, differential
pressure, pump-speed command):

Leakage
    The flow balance of the actuator in (quasi) steady state, the x3 row of eq. (6-4) with
    :math:`\dot x_3 = 0`, is :math:`D_p\omega = A v + Q_L(\Delta P)`.  The parameter file's
    normal leakage :math:`Q_{L,n}(\Delta P) = L_{t,n}\Delta P + \mathrm{sgn}(\Delta P) Q_{L0,n}`
    (eq. 5-10, Table 6-2) is the baseline; the *excess* leakage conductance
    :math:`g` [m^3/(s Pa)] is the state of a random-walk Kalman filter with the measurement

    .. math::  y_k = D_p\bar\omega_k - A\bar v_k - Q_{L,n}(\overline{\Delta P}_k)
               = g\,\overline{\Delta P}_k + e_k ,

    where :math:`\bar v_k` is the least-squares slope of the position over block k.
Friction
    The force balance :math:`A\Delta P - M a = F_f(v)` (eq. 6-2) gives the friction force at
    the block's speed.  The friction law is the parameter file's normal level plus an excess
    quadratic and viscous term, :math:`F_f(v) = F_{f,n}(v) + (\delta a_1 v^2 + \delta a_2 |v|)
    \,\mathrm{sgn}(v)` (the form of eq. 6-2, its Coulomb term held at the normal level), and
    :math:`(\delta a_1, \delta a_2)` is the state of a two-state random-walk Kalman filter with
    the measurement :math:`|F| - F_{f,n}(|v|)`.  Over the spread of speeds of a duty cycle the
    two terms separate; the force is reported at 20 mm/s.  Friction blocks start
    ``friction_settle_s`` after a command step (a friction made by fluid pushed through a
    throttle settles with the compressibility of its circuit).

Only blocks the steady-state balances describe are used: pump speed above
``min_speed_rad_s``, no command step within ``settle_s``, no missing sample; friction needs
:math:`|v|` above ``min_velocity_m_s`` (while the actuator is stalled its friction level is not
observable and ``friction_force_n`` is NaN).  A run of ``change_blocks`` innovations beyond
``change_sigma`` standard deviations (an abrupt change) re-opens the filter's covariance so
that it re-converges within a second or two instead of the random walk's slow time constant.

Engineering outputs (the thesis's Table 6-20 definition of the leakage percentage):

``leakage_pct``
    :math:`100\,(1 - v/v_{normal})` at the current pump speed, where both velocities are
    steady states of the model with the estimated friction, :math:`v` with the estimated
    leakage and :math:`v_{normal}` with the normal leakage (equal to Table 6-20's
    :math:`1 - v/v_{normal}` when the friction is normal); NaN while
    :math:`|\omega|` < ``min_speed_rad_s``.  ``leakage_pct_ref``: the same at the reference speed
    94.25 rad/s (Table 4-1), defined at any pump speed once estimated.
``friction_force_n``
    The friction force of the estimated law at 20 mm/s [N].

The ``*_sd`` columns are one standard deviation, propagated from the filters' variances.

References
----------
Thesis eqs. (5-10), (6-2), (6-4); Tables 4-1, 6-2, 6-3, 6-20 (definition of the leakage
percentage).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numba
import numpy as np
import pandas as pd
from numpy.typing import ArrayLike, NDArray

from ._atomic import save_figure
from .errors import EhafddError, ParameterError
from .params import EHAParams, default_params

__all__ = [
    "SEVERITY_COLUMNS",
    "SeveritySettings",
    "SeverityModel",
    "SeverityEstimator",
    "SeverityResult",
    "estimate_severity",
    "steady_velocity",
    "level_changes",
    "REOPEN_LEAKAGE",
    "REOPEN_FRICTION",
]

#: Output columns of the severity estimate (a contract: checks read these names).
SEVERITY_COLUMNS = (
    "leakage_pct",
    "leakage_pct_sd",
    "leakage_pct_ref",
    "leakage_pct_ref_sd",
    "friction_force_n",
    "friction_force_sd_n",
)

#: Bit of the ``reopen`` mask that re-opens the leakage filter.
REOPEN_LEAKAGE = 1
#: Bit of the ``reopen`` mask that re-opens the friction filter.
REOPEN_FRICTION = 2

#: Reference pump speed of Table 4-1 (900 RPM) [rad/s].
REFERENCE_SPEED_RAD_S = 94.25
#: Velocity at which the friction force is reported [m/s].
FRICTION_REFERENCE_VELOCITY_M_S = 0.02


@dataclass(frozen=True)
class SeveritySettings:
    """Tuning of the severity filters (defaults chosen on development seeds).

    Parameters
    ----------
    block_s : float
        Block length over which position slope and mean pressure are formed [s].
    min_speed_rad_s : float
        Below this pump speed blocks are not used and ``leakage_pct`` is NaN [rad/s].
    min_velocity_m_s : float
        Friction is estimated only above this piston speed [m/s].
    settle_s : float
        Blocks starting less than this after a command step are not used [s].
    friction_settle_s : float
        The friction filter also leaves out blocks starting less than this after a command
        step [s]: a friction that comes from fluid pushed through a throttle (the rig's
        friction circuit) builds up with the compressibility of that circuit, slower the
        more the throttle is closed, so the force is steady later than the flow.
    step_threshold_rad_s : float
        A change of the pump-speed command between two samples larger than this is a step.
    leakage_random_walk : float
        Random-walk intensity of the excess leakage conductance [m^3/(s Pa) per sqrt(s)].
    friction_random_walk : float
        Random-walk intensity of the excess quadratic friction coefficient da1
        [N s^2/m^2 per sqrt(s)]; the excess viscous coefficient da2 walks with this times
        ``friction_speed_scale_m_s`` (so both terms move the force alike at that speed).
    model_error_fraction : float
        Floor of the flow-balance error as a fraction of the pump flow (model mismatch).
    friction_model_error_n : float
        Floor of the force-balance error [N].
    change_sigma, change_blocks : float, int
        Re-open the covariance after ``change_blocks`` consecutive used blocks with an
        innovation beyond ``change_sigma`` standard deviations.
    leakage_prior_sd : float
        Standard deviation of the excess conductance at start and after a re-opening.
    friction_prior_sd : float
        Standard deviation of da1 at start and the amount re-added at a re-opening
        [N s^2/m^2] (da2: times ``friction_prior_speed_m_s``).
    friction_speed_scale_m_s : float
        Speed that scales the da2 walk from the da1 walk [m/s] (a typical operating speed).
    friction_prior_speed_m_s : float
        Speed that scales the da2 prior from the da1 prior [m/s]: below the operating
        speeds, so that a new excess seen at one speed only is extrapolated mostly as the
        v^2 (orifice) term until speeds apart separate the two.
    reference_speed_rad_s : float
        Pump speed of ``leakage_pct_ref`` [rad/s].
    friction_reference_velocity_m_s : float
        Speed of ``friction_force_n`` [m/s].
    """

    block_s: float = 0.01
    min_speed_rad_s: float = 15.0
    min_velocity_m_s: float = 2e-3
    settle_s: float = 0.15
    friction_settle_s: float = 0.5
    step_threshold_rad_s: float = 1.0
    leakage_random_walk: float = 2e-12
    friction_random_walk: float = 1e4
    model_error_fraction: float = 0.01
    friction_model_error_n: float = 10.0
    change_sigma: float = 4.0
    change_blocks: int = 5
    leakage_prior_sd: float = 2e-10
    friction_prior_sd: float = 3e6
    friction_speed_scale_m_s: float = 0.03
    friction_prior_speed_m_s: float = 0.01
    reference_speed_rad_s: float = REFERENCE_SPEED_RAD_S
    friction_reference_velocity_m_s: float = FRICTION_REFERENCE_VELOCITY_M_S

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            if not np.isfinite(v):
                raise ParameterError(f"SeveritySettings.{f.name} must be finite, got {v!r}")
        positive: tuple[str, ...] = (
            "block_s",
            "min_speed_rad_s",
            "min_velocity_m_s",
            "step_threshold_rad_s",
            "change_sigma",
        )
        positive += ("leakage_prior_sd", "friction_prior_sd", "reference_speed_rad_s")
        positive += (
            "friction_reference_velocity_m_s",
            "friction_speed_scale_m_s",
            "friction_prior_speed_m_s",
        )
        for name in positive:
            if getattr(self, name) <= 0:
                raise ParameterError(f"SeveritySettings.{name} must be > 0, got {getattr(self, name)!r}")
        for name in (
            "settle_s",
            "friction_settle_s",
            "leakage_random_walk",
            "friction_random_walk",
            "model_error_fraction",
        ):
            if getattr(self, name) < 0:
                raise ParameterError(f"SeveritySettings.{name} must be >= 0, got {getattr(self, name)!r}")
        if self.friction_model_error_n < 0:
            raise ParameterError(
                f"SeveritySettings.friction_model_error_n must be >= 0, got {self.friction_model_error_n}"
            )
        if int(self.change_blocks) < 1 or int(self.change_blocks) != self.change_blocks:
            raise ParameterError(f"SeveritySettings.change_blocks must be an integer >= 1, got {self.change_blocks!r}")

    def replace(self, **changes: Any) -> SeveritySettings:
        """Copy with fields replaced."""
        return dataclasses.replace(self, **changes)


def _level_value(level: Any, *names: str) -> float:
    for n in names:
        if hasattr(level, n):
            return float(getattr(level, n))
    raise ParameterError(f"parameter level {level!r} has none of {names}")


@dataclass(frozen=True)
class SeverityModel:
    """The actuator constants and named levels the severity filters use.

    Built from a parameter set by :meth:`from_params`; the friction family is the named
    levels ordered normal, minor, major (eq. 6-2 coefficients).

    Parameters
    ----------
    pump_displacement_m3_per_rad, piston_area_m2, mass_kg : float
        Dp, A, M (Table 6-1).
    normal_leakage_m3_per_s_pa, normal_offset_m3_per_s : float
        Lt and QL0 of the normal leakage level (Table 6-2).
    friction_family : ndarray, shape (n_levels, 3)
        Rows (a1, a2, a3) of the named friction levels in order of severity (Table 6-3).
    """

    pump_displacement_m3_per_rad: float
    piston_area_m2: float
    mass_kg: float
    normal_leakage_m3_per_s_pa: float
    normal_offset_m3_per_s: float
    friction_family: NDArray[np.float64] = field(repr=False)

    def __post_init__(self) -> None:
        fam = np.array(self.friction_family, dtype=float)
        if fam.ndim != 2 or fam.shape[1] != 3 or fam.shape[0] < 2 or not np.all(np.isfinite(fam)):
            raise ParameterError("friction_family must be a finite (n_levels >= 2, 3) array of (a1, a2, a3)")
        fam.setflags(write=False)
        object.__setattr__(self, "friction_family", fam)
        for name in ("pump_displacement_m3_per_rad", "piston_area_m2", "mass_kg"):
            v = getattr(self, name)
            if not (np.isfinite(v) and v > 0):
                raise ParameterError(f"SeverityModel.{name} must be finite and > 0, got {v!r}")

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, SeverityModel):
            return NotImplemented
        return all(np.array_equal(getattr(self, f.name), getattr(other, f.name)) for f in dataclasses.fields(self))

    def __hash__(self) -> int:
        return hash(tuple(np.asarray(getattr(self, f.name)).tobytes() for f in dataclasses.fields(self)))

    @classmethod
    def from_params(cls, params: EHAParams | None = None) -> SeverityModel:
        """Model of a parameter set (default: the packaged thesis parameters)."""
        p = default_params() if params is None else params
        act = p.actuator
        leak: Mapping[str, Any] = p.leakage
        fric: Mapping[str, Any] = p.friction
        if "normal" not in leak:
            raise ParameterError("the parameter set has no 'normal' leakage level")
        order = [n for n in ("normal", "minor", "major") if n in fric]
        order += [n for n in fric if n not in order]
        family = np.array(
            [
                [
                    _level_value(fric[n], "a1", "a1_n_s2_per_m2"),
                    _level_value(fric[n], "a2", "a2_n_s_per_m"),
                    _level_value(fric[n], "a3", "a3_n"),
                ]
                for n in order
            ]
        )
        return cls(
            pump_displacement_m3_per_rad=_level_value(act, "pump_displacement", "pump_displacement_m3_per_rad"),
            piston_area_m2=_level_value(act, "piston_area", "piston_area_m2"),
            mass_kg=_level_value(act, "mass", "mass_kg"),
            normal_leakage_m3_per_s_pa=_level_value(leak["normal"], "coefficient", "coefficient_m3_per_s_pa"),
            normal_offset_m3_per_s=_level_value(leak["normal"], "offset", "offset_m3_per_s"),
            friction_family=family,
        )

    def friction_coefficients(self, index: ArrayLike) -> NDArray[np.float64]:
        """(a1, a2, a3) at severity index ``index`` (piecewise linear, extrapolated), shape (..., 3)."""
        s = np.asarray(index, dtype=float)
        fam = self.friction_family
        n = fam.shape[0]
        seg = np.clip(np.floor(s), 0, n - 2).astype(np.int64)
        w = (s - seg)[..., None]
        return fam[seg] * (1.0 - w) + fam[seg + 1] * w

    def friction_force(self, velocity: ArrayLike, index: ArrayLike) -> NDArray[np.float64]:
        """Friction force of eq. (6-2) with the coefficients at ``index`` [N]."""
        v = np.asarray(velocity, dtype=float)
        c = self.friction_coefficients(index)
        return c[..., 1] * v + (c[..., 0] * v * v + c[..., 2]) * np.sign(v)

    def normal_friction(self, velocity: ArrayLike) -> NDArray[np.float64]:
        """Friction force of the normal level (the first of the family) at ``velocity`` [N] (eq. 6-2).

        Parameters
        ----------
        velocity : array_like
            Piston speed [m/s].

        References
        ----------
        Thesis eq. (6-2), Table 6-3.
        """
        return self.friction_force(velocity, 0.0)

    def excess_coefficients(self, da1: ArrayLike, da2: ArrayLike) -> NDArray[np.float64]:
        """(a1, a2, a3) of the normal level plus the excess (da1, da2), shape (..., 3).

        Parameters
        ----------
        da1, da2 : array_like
            Excess quadratic [N s^2/m^2] and viscous [N s/m] coefficients of eq. (6-2).

        References
        ----------
        Thesis eq. (6-2), Table 6-3.
        """
        a1 = np.asarray(da1, dtype=float)
        a2 = np.asarray(da2, dtype=float)
        n = self.friction_family[0]
        return np.stack(
            np.broadcast_arrays(n[0] + a1, n[1] + a2, np.full(np.broadcast(a1, a2).shape, n[2])),
            axis=-1,
        )

    def equivalent_index(self, force: ArrayLike, velocity: float) -> NDArray[np.float64]:
        """Position of a friction force at ``velocity`` along the named levels (0 normal, 1 minor, ...).

        Piecewise linear in the levels' forces at that velocity, extrapolated beyond the
        ends; NaN if those forces do not increase with the level.

        Parameters
        ----------
        force : array_like
            Friction force at ``velocity`` [N].
        velocity : float
            Piston speed [m/s].
        """
        f = np.asarray(force, dtype=float)
        lv = np.array([float(self.friction_force(velocity, float(i))) for i in range(self.friction_family.shape[0])])
        if not np.all(np.diff(lv) > 0):
            return np.full(f.shape, np.nan)
        seg = np.clip(np.searchsorted(lv, f) - 1, 0, lv.size - 2)
        return seg + (f - lv[seg]) / (lv[seg + 1] - lv[seg])

    def friction_slope(self, velocity: ArrayLike, index: ArrayLike) -> NDArray[np.float64]:
        """d F / d index at ``velocity`` (constant on each segment of the family)."""
        v = np.abs(np.asarray(velocity, dtype=float))
        s = np.asarray(index, dtype=float)
        fam = self.friction_family
        seg = np.clip(np.floor(s), 0, fam.shape[0] - 2).astype(np.int64)
        d = fam[seg + 1] - fam[seg]
        return d[..., 1] * v + d[..., 0] * v * v + d[..., 2]


def steady_velocity(
    omega: ArrayLike,
    leakage_m3_per_s_pa: ArrayLike,
    offset_m3_per_s: ArrayLike,
    friction: ArrayLike,
    pump_displacement: float,
    piston_area: float,
) -> NDArray[np.float64]:
    r"""Steady-state piston velocity of eq. (6-4) for arrays of operating points.

    Solves :math:`D_p|\omega| = A v + L_t \Delta P + Q_{L0}`,
    :math:`A\Delta P = a_2 v + a_1 v^2 + a_3` for :math:`v \ge 0` (odd in :math:`\omega`), the
    closed-form quadratic of :func:`ehafdd.model.steady_state`; 0 where the pump flow cannot
    overcome the leakage at the Coulomb pressure (stall).

    Parameters
    ----------
    omega : array_like
        Pump speed [rad/s].
    leakage_m3_per_s_pa, offset_m3_per_s : array_like
        Lt and QL0 (eq. 5-10).
    friction : array_like, shape (..., 3)
        (a1, a2, a3) of eq. (6-2).
    pump_displacement, piston_area : float
        Dp [m^3/rad] and A [m^2].

    Returns
    -------
    ndarray
        Velocity [m/s], same sign as ``omega``.

    References
    ----------
    Thesis eqs. (5-10), (6-2), (6-4).
    """
    w = np.asarray(omega, dtype=float)
    Lt = np.asarray(leakage_m3_per_s_pa, dtype=float)
    QL0 = np.asarray(offset_m3_per_s, dtype=float)
    c = np.asarray(friction, dtype=float)
    a1, a2, a3 = c[..., 0], c[..., 1], c[..., 2]
    A = piston_area
    q = pump_displacement * np.abs(w)
    qa = Lt * a1 / A
    qb = A + Lt * a2 / A
    qc = Lt * a3 / A + QL0 - q
    with np.errstate(invalid="ignore", divide="ignore"):
        disc = np.maximum(qb * qb - 4.0 * qa * qc, 0.0)
        root = np.where(
            np.abs(qa) > 1e-300,
            (-qb + np.sqrt(disc)) / (2.0 * np.where(qa == 0, 1.0, qa)),
            -qc / qb,
        )
        # numerically stable form for small qa: v = -2 qc / (qb + sqrt(disc))
        stable = -2.0 * qc / (qb + np.sqrt(disc))
        v = np.where(np.abs(qa * qc) < 1e-6 * qb * qb, stable, root)
    v = np.where(qc >= 0.0, 0.0, np.maximum(v, 0.0))
    return np.sign(w) * v


@dataclass(frozen=True)
class _FilterState:
    mean: float
    var: float
    run: int = 0


@dataclass(frozen=True)
class _FrictionState:
    """Excess coefficients (da1, da2) of eq. (6-2), their covariance entries and the change run."""

    a1: float
    a2: float
    p11: float
    p12: float
    p22: float
    run: int = 0


@dataclass
class _Carry:
    """Streaming state carried from one chunk to the next."""

    leak: _FilterState
    fric: _FrictionState
    tail_t: NDArray[np.float64]
    tail_omega: NDArray[np.float64]
    tail_x: NDArray[np.float64]
    tail_dp: NDArray[np.float64]
    tail_reopen: NDArray[np.int8] = field(default_factory=lambda: np.zeros(0, dtype=np.int8))
    last_omega: float = np.nan
    last_step_t: float = -np.inf
    last_t: float = -np.inf
    prev_v: float = np.nan
    prev_t: float = np.nan
    out: NDArray[np.float64] = field(default_factory=lambda: np.full(len(SEVERITY_COLUMNS), np.nan))
    block_n: int | None = None
    hold_g: float = np.nan
    hold_s: float = np.nan
    n_used_leak: int = 0
    n_used_fric: int = 0


@dataclass(frozen=True)
class SeverityResult:
    """Severity estimates per sample.

    Attributes
    ----------
    time_s : ndarray, shape (T,)
    columns : mapping of str to ndarray, shape (T,)
        :data:`SEVERITY_COLUMNS`; each block's estimate is held until the next block ends.
    excess_leakage_m3_per_s_pa, friction_index : ndarray, shape (T,)
        The filter states (excess conductance g, friction severity index s).
    used_blocks : dict
        Number of blocks that updated each filter.
    """

    time_s: NDArray[np.float64]
    columns: Mapping[str, NDArray[np.float64]]
    excess_leakage_m3_per_s_pa: NDArray[np.float64]
    friction_index: NDArray[np.float64]
    used_blocks: Mapping[str, int]

    def to_pandas(self) -> pd.DataFrame:
        """Time series with ``t`` and :data:`SEVERITY_COLUMNS`."""
        d = {"t": self.time_s, **{k: self.columns[k] for k in SEVERITY_COLUMNS}}
        return pd.DataFrame(d)

    def level_means(self, edges_s: ArrayLike, skip_s: float = 0.0) -> pd.DataFrame:
        """Mean and band (5-95 % of the held estimate) of each column over intervals.

        Parameters
        ----------
        edges_s : array_like
            Interval edges [s] (n + 1 values for n intervals).
        skip_s : float
            Leave out the first ``skip_s`` of each interval (re-convergence).
        """
        e = np.asarray(edges_s, dtype=float)
        rows = []
        for a, b in zip(e[:-1], e[1:], strict=True):
            m = (self.time_s >= a + skip_s) & (self.time_s < b)
            row: dict[str, float] = {"start_s": float(a), "end_s": float(b)}
            for k in ("leakage_pct", "leakage_pct_ref", "friction_force_n"):
                y = self.columns[k][m]
                y = y[np.isfinite(y)]
                row[k] = float(np.mean(y)) if y.size else np.nan
                row[k + "_p05"] = float(np.percentile(y, 5)) if y.size else np.nan
                row[k + "_p95"] = float(np.percentile(y, 95)) if y.size else np.nan
            rows.append(row)
        return pd.DataFrame(rows)

    def plot(self, ax: Any = None, path: str | None = None) -> Any:
        """Leakage percentage and friction force with their 1-sigma bands; returns the axes."""
        import matplotlib.pyplot as plt

        if ax is None:
            fig, ax = plt.subplots(2, 1, sharex=True, figsize=(9, 5.5), layout="constrained")
        else:
            fig = np.atleast_1d(ax)[0].figure
        axes = np.atleast_1d(ax)
        t = self.time_s
        c = self.columns
        a0 = axes[0]
        for key, lab, col in (
            ("leakage_pct_ref", "at 94.25 rad/s", "C0"),
            ("leakage_pct", "at the current speed", "C1"),
        ):
            sd = c[key + "_sd"] if key + "_sd" in c else c["leakage_pct_sd"]
            a0.plot(t, c[key], color=col, lw=1.0, label=f"leakage % {lab}")
            a0.fill_between(t, c[key] - sd, c[key] + sd, color=col, alpha=0.2, lw=0)
        a0.set_ylabel("leakage [% of pump flow]")
        a0.legend(loc="upper left", fontsize=8)
        a0.grid(alpha=0.3)
        if len(axes) > 1:
            a1 = axes[1]
            a1.plot(
                t,
                c["friction_force_n"],
                color="C2",
                lw=1.0,
                label="friction force at 20 mm/s",
            )
            sd = c["friction_force_sd_n"]
            a1.fill_between(
                t,
                c["friction_force_n"] - sd,
                c["friction_force_n"] + sd,
                color="C2",
                alpha=0.2,
                lw=0,
            )
            a1.set_ylabel("force [N]")
            a1.set_xlabel("time [s]")
            a1.legend(loc="upper left", fontsize=8)
            a1.grid(alpha=0.3)
        if path is not None:
            save_figure(fig, path, dpi=120)
        return ax


class SeverityEstimator:
    """Streaming severity estimator: feed chunks of raw measurements, get per-sample columns.

    Chunked processing gives exactly the batch result (blocks that straddle a chunk boundary
    are completed with the next chunk).

    Parameters
    ----------
    params : EHAParams, optional
        Parameter set whose actuator constants and named levels define the model.
    settings : SeveritySettings, optional

    Examples
    --------
    >>> import numpy as np
    >>> from ehafdd.severity import SeverityEstimator
    >>> est = SeverityEstimator()
    >>> t = np.arange(20000) * 1e-4
    >>> omega = np.full(t.size, 94.25)
    >>> v = 0.0339                     # normal-condition steady velocity at 94.25 rad/s
    >>> res = est.update(t, omega, v * t, np.full(t.size, 4.0e5))
    >>> bool(abs(res.columns["leakage_pct"][-1]) < 3.0)
    True
    """

    def __init__(self, params: EHAParams | None = None, settings: SeveritySettings | None = None) -> None:
        self.model = SeverityModel.from_params(params)
        self.settings = SeveritySettings() if settings is None else settings
        s = self.settings
        self._carry = _Carry(
            leak=_FilterState(0.0, s.leakage_prior_sd**2),
            fric=_FrictionState(
                0.0,
                0.0,
                s.friction_prior_sd**2,
                0.0,
                (s.friction_prior_sd * s.friction_prior_speed_m_s) ** 2,
            ),
            tail_t=np.empty(0),
            tail_omega=np.empty(0),
            tail_x=np.empty(0),
            tail_dp=np.empty(0),
        )

    # ------------------------------------------------------------------ blocks
    def _blocks(
        self, t: NDArray, omega: NDArray, x: NDArray, dp: NDArray
    ) -> tuple[NDArray[np.int64], dict[str, NDArray[np.float64]]]:
        """Split into complete blocks; returns the end index of each block and its statistics."""
        c = self._carry
        s = self.settings
        if c.block_n is None and t.size > 1:  # fixed by the first chunk, so chunking cannot change it
            dt0 = float(np.median(np.diff(t[:1001])))
            c.block_n = max(2, int(round(s.block_s / dt0))) if dt0 > 0 else 2
        if c.block_n is None:
            return np.empty(0, dtype=np.int64), {}
        n = c.block_n
        nb = t.size // n
        t0, t1, om_mean, om_range, om_first, om_last, v, dp_mean = _block_stats(t, omega, x, dp, n)
        # the start of the log counts as a command step (the actuator's state before it is unknown)
        if not np.isfinite(c.last_step_t) and t.size:
            c.last_step_t = float(t[0])
        # a command step inside a block, or between a block and the previous one, dates the block's end
        prev_last = np.concatenate([[c.last_omega], om_last[:-1]]) if nb else np.empty(0)
        step = (om_range > s.step_threshold_rad_s) | (np.abs(om_first - prev_last) > s.step_threshold_rad_s)
        step_t = np.where(step, t1, -np.inf)
        last_step = np.maximum.accumulate(np.concatenate([[c.last_step_t], step_t]))
        finite = np.isfinite(om_mean) & np.isfinite(v) & np.isfinite(dp_mean)
        stats = {
            "t0": t0,
            "t1": t1,
            "omega": om_mean,
            "omega_range": om_range,
            "v": v,
            "dp": dp_mean,
            "settled": ((t0 - last_step[:-1]) >= s.settle_s) & ~step,
            "fric_settled": ((t0 - last_step[:-1]) >= s.friction_settle_s) & ~step,
            "finite": finite,
        }
        if nb:
            c.last_omega = float(om_last[-1]) if np.isfinite(om_last[-1]) else c.last_omega
            c.last_step_t = float(last_step[-1])
        ends = (np.arange(nb) + 1) * n - 1
        return ends, stats

    def update(
        self,
        t: ArrayLike,
        omega: ArrayLike,
        position_m: ArrayLike,
        delta_p_pa: ArrayLike,
        reopen: ArrayLike | None = None,
    ) -> SeverityResult:
        """Process one chunk of samples.

        Parameters
        ----------
        t : array_like
            Sample times [s], increasing.
        omega : array_like
            Pump-speed command [rad/s].
        position_m : array_like
            Measured piston position [m] (NaN = missing).
        delta_p_pa : array_like
            Measured differential pressure [Pa] (NaN = missing).
        reopen : array_like of int, optional
            Per sample, which filters to re-open there (bit mask: :data:`REOPEN_LEAKAGE`,
            :data:`REOPEN_FRICTION`), e.g. where the diagnosis confirmed a change of the
            leakage or friction level (:func:`level_changes`).  The re-opening acts on the
            block that contains the sample, so the result does not depend on the chunking.

        Returns
        -------
        SeverityResult
            Per-sample estimates for this chunk (each block's estimate is held from the
            sample that ends the block until the next block ends).
        """
        arrays = [np.asarray(a, dtype=float).ravel() for a in (t, omega, position_m, delta_p_pa)]
        sizes = {a.size for a in arrays}
        if len(sizes) != 1:
            raise EhafddError(f"t, omega, position_m and delta_p_pa must have one length, got {sorted(sizes)}")
        c = self._carry
        n_new = arrays[0].size
        if reopen is None:
            flags = np.zeros(n_new, dtype=np.int8)
        else:
            flags = np.asarray(reopen).ravel().astype(np.int8)
            if flags.size != n_new:
                raise EhafddError(f"reopen must have one entry per sample ({n_new}), got {flags.size}")
        tt, om, xx, pp = (
            np.concatenate([old, new])
            for old, new in zip((c.tail_t, c.tail_omega, c.tail_x, c.tail_dp), arrays, strict=True)
        )
        rr = np.concatenate([c.tail_reopen, flags])
        n_tail = c.tail_t.size
        ends, st = self._blocks(tt, om, xx, pp)
        nb = ends.size
        if nb:
            n_blk = int(c.block_n or 1)
            st["reopen"] = np.bitwise_or.reduce(rr[: nb * n_blk].reshape(nb, n_blk), axis=1).astype(np.float64)
        block_out = np.full((nb, len(SEVERITY_COLUMNS)), np.nan)
        g_out = np.full(nb, np.nan)
        s_out = np.full(nb, np.nan)
        if nb:
            self._filter_blocks(st, block_out, g_out, s_out)
        # hold each block's estimate from its last sample until the next block ends
        starts = ends - n_tail  # index (in this chunk) of the sample that ends each block
        counts = np.diff(np.concatenate([[0], starts, [n_new]]))
        out = np.repeat(np.vstack([c.out[None, :], block_out]), counts, axis=0)
        g_samp = np.repeat(np.concatenate([[c.hold_g], g_out]), counts)
        s_samp = np.repeat(np.concatenate([[c.hold_s], s_out]), counts)
        if nb:
            c.out = block_out[-1].copy()
            c.hold_g = float(g_out[-1])
            c.hold_s = float(s_out[-1])
        used = ends[-1] + 1 if nb else 0
        c.tail_t, c.tail_omega, c.tail_x, c.tail_dp = (
            tt[used:],
            om[used:],
            xx[used:],
            pp[used:],
        )
        c.tail_reopen = rr[used:]
        cols = {k: out[:, i] for i, k in enumerate(SEVERITY_COLUMNS)}
        return SeverityResult(
            time_s=arrays[0],
            columns=cols,
            excess_leakage_m3_per_s_pa=g_samp,
            friction_index=s_samp,
            used_blocks={"leakage": c.n_used_leak, "friction": c.n_used_fric},
        )

    def notify_change(self, which: int = REOPEN_LEAKAGE | REOPEN_FRICTION) -> None:
        """Re-open filter covariances now (between chunks).

        For a re-opening at a given sample, independent of the chunking, pass ``reopen`` to
        :meth:`update` instead.

        Parameters
        ----------
        which : int
            Bit mask of :data:`REOPEN_LEAKAGE` and :data:`REOPEN_FRICTION` (default both).
        """
        s = self.settings
        c = self._carry
        if which & REOPEN_LEAKAGE:
            c.leak = _FilterState(c.leak.mean, max(c.leak.var, s.leakage_prior_sd**2))
        if which & REOPEN_FRICTION:
            f = c.fric
            p0 = s.friction_prior_sd**2
            c.fric = _FrictionState(
                f.a1,
                f.a2,
                f.p11 + p0,
                f.p12,
                f.p22 + p0 * s.friction_prior_speed_m_s**2,
                f.run,
            )

    # ------------------------------------------------------------------ filters
    def _filter_blocks(self, st: Mapping[str, NDArray], out: NDArray, g_out: NDArray, s_out: NDArray) -> None:
        md = self.model
        s = self.settings
        c = self._carry
        A, Dp, M = md.piston_area_m2, md.pump_displacement_m3_per_rad, md.mass_kg
        Ltn, QL0n = md.normal_leakage_m3_per_s_pa, md.normal_offset_m3_per_s
        nb = st["t0"].size
        if nb == 0:
            return
        omega, v, dp = st["omega"], st["v"], st["dp"]
        block_dt = st["t1"] - st["t0"]
        # measurement noise of the block quantities (from the data's own spread is not available per
        # block; use the stated floors plus the quantisation-limited slope noise)
        ok = (
            st["finite"]
            & st["settled"]
            & (np.abs(omega) >= s.min_speed_rad_s)
            & (st["omega_range"] <= s.step_threshold_rad_s)
        )
        leak_y = Dp * omega - A * v - (Ltn * dp + np.sign(dp) * QL0n)
        leak_r = (s.model_error_fraction * Dp * np.abs(omega)) ** 2 + (A * 1e-4) ** 2
        # acceleration from neighbouring block velocities (carried)
        v_prev = np.concatenate([[c.prev_v], v[:-1]])
        t_mid = 0.5 * (st["t0"] + st["t1"])
        t_prev = np.concatenate([[c.prev_t], t_mid[:-1]])
        with np.errstate(invalid="ignore"):
            acc = np.where(np.isfinite(v_prev), (v - v_prev) / (t_mid - t_prev), 0.0)
        force = A * dp - M * acc
        fric_ok = ok & st["fric_settled"] & (np.abs(v) >= s.min_velocity_m_s) & (np.sign(force) == np.sign(v))
        fric_r = s.friction_model_error_n**2 + (0.02 * np.abs(force)) ** 2
        vabs = np.abs(v)
        fric_y = np.abs(force) - md.normal_friction(vabs)
        q_leak = s.leakage_random_walk**2 * np.maximum(np.nan_to_num(block_dt), 0.0)
        q_fric = s.friction_random_walk**2 * np.maximum(np.nan_to_num(block_dt), 0.0)
        f0 = c.fric
        init = np.array(
            [
                c.leak.mean,
                c.leak.var,
                c.leak.run,
                f0.a1,
                f0.a2,
                f0.p11,
                f0.p12,
                f0.p22,
                f0.run,
            ],
            dtype=float,
        )
        tuning = np.array(
            [
                s.change_sigma,
                s.change_blocks,
                s.leakage_prior_sd**2,
                s.friction_prior_sd**2,
                s.friction_speed_scale_m_s,
                s.friction_prior_speed_m_s,
            ],
            dtype=float,
        )
        reopen = st["reopen"] if "reopen" in st else np.zeros(nb)
        gs, gvs, ss, svs, final, used = _recursion(
            reopen,
            ok,
            leak_y,
            leak_r,
            dp,
            fric_ok,
            vabs,
            fric_y,
            fric_r,
            q_leak,
            q_fric,
            init,
            tuning,
        )
        gm, gv, grun = final[0], final[1], final[2]
        # per block: has the filter been updated at least once by then?
        leak_seen = (c.n_used_leak + np.cumsum(ok)) > 0
        fric_seen = (c.n_used_fric + np.cumsum(fric_ok)) > 0
        c.n_used_leak += int(used[0])
        c.n_used_fric += int(used[1])
        c.leak = _FilterState(float(gm), float(gv), int(grun))
        c.fric = _FrictionState(
            float(final[3]), float(final[4]), float(final[5]), float(final[6]), float(final[7]), int(final[8])
        )
        c.prev_v = float(v[-1]) if np.isfinite(v[-1]) else c.prev_v
        c.prev_t = float(t_mid[-1])
        # engineering outputs, vectorised over blocks
        fric_coef = md.excess_coefficients(ss[:, 0], ss[:, 1])

        def pct(speed: NDArray) -> tuple[NDArray, NDArray]:
            vn = steady_velocity(speed, Ltn, QL0n, fric_coef, Dp, A)
            vl = steady_velocity(speed, Ltn + gs, QL0n, fric_coef, Dp, A)
            eps = 1e-13
            vl2 = steady_velocity(speed, Ltn + gs + eps, QL0n, fric_coef, Dp, A)
            with np.errstate(invalid="ignore", divide="ignore"):
                p = 100.0 * (1.0 - vl / vn)
                dpdg = -100.0 * (vl2 - vl) / eps / vn
            p = np.where(np.abs(vn) > 1e-4, p, np.nan)
            return p, np.abs(dpdg) * np.sqrt(gvs)

        p_cur, sd_cur = pct(omega)
        p_cur = np.where(np.abs(omega) >= s.min_speed_rad_s, p_cur, np.nan)
        p_ref, sd_ref = pct(np.full(nb, s.reference_speed_rad_s))
        vr = s.friction_reference_velocity_m_s
        f_ref = md.normal_friction(vr) + ss[:, 0] * vr * vr + ss[:, 1] * vr
        f_sd = np.sqrt(np.maximum(vr**4 * svs[:, 0] + 2.0 * vr**3 * svs[:, 1] + vr**2 * svs[:, 2], 0.0))
        stalled = np.abs(v) < s.min_velocity_m_s
        f_ref_all = np.where(fric_seen, f_ref, np.nan)
        f_ref = f_ref_all
        f_ref = np.where(stalled, np.nan, f_ref)
        f_sd = np.where(np.isfinite(f_ref), f_sd, np.nan)
        p_cur = np.where(leak_seen, p_cur, np.nan)
        p_ref = np.where(leak_seen, p_ref, np.nan)
        cols = (
            np.clip(p_cur, 0.0, 100.0),
            np.where(np.isfinite(p_cur), sd_cur, np.nan),
            np.clip(p_ref, 0.0, 100.0),
            np.where(np.isfinite(p_ref), sd_ref, np.nan),
            f_ref,
            f_sd,
        )
        out[:] = np.column_stack(cols)
        g_out[:] = gs
        s_out[:] = md.equivalent_index(f_ref_all, vr)


def _block_stats_py(
    t: NDArray, omega: NDArray, x: NDArray, dp: NDArray, n: int
) -> tuple[NDArray, NDArray, NDArray, NDArray, NDArray, NDArray, NDArray, NDArray]:
    """Per-block statistics: times, pump-speed mean/range/first/last, position slope, mean pressure.

    Sequential sums in a fixed order, so a block's numbers do not depend on how the samples
    were chunked; the position slope is the least-squares slope over the block's samples.
    NaN anywhere in a block makes its statistics NaN (the block is then not used).
    """
    nb = t.shape[0] // n
    t0 = np.empty(nb)
    t1 = np.empty(nb)
    om_mean = np.empty(nb)
    om_range = np.empty(nb)
    om_first = np.empty(nb)
    om_last = np.empty(nb)
    v = np.empty(nb)
    dp_mean = np.empty(nb)
    half = 0.5 * (n - 1)
    kk = 0.0
    for i in range(n):
        kk += (i - half) * (i - half)
    for b in range(nb):
        j0 = b * n
        so = 0.0
        sx = 0.0
        sp = 0.0
        lo = omega[j0]
        hi = omega[j0]
        for i in range(n):
            w = omega[j0 + i]
            so += w
            if w < lo:
                lo = w
            if w > hi:
                hi = w
            sx += (i - half) * x[j0 + i]
            sp += dp[j0 + i]
        t0[b] = t[j0]
        t1[b] = t[j0 + n - 1]
        om_mean[b] = so / n
        om_range[b] = hi - lo if (so == so) else np.nan
        om_first[b] = omega[j0]
        om_last[b] = omega[j0 + n - 1]
        v[b] = sx / (kk * (t[j0 + n - 1] - t[j0]) / (n - 1))
        dp_mean[b] = sp / n
    return t0, t1, om_mean, om_range, om_first, om_last, v, dp_mean


def _recursion_py(
    reopen: NDArray,
    ok: NDArray,
    leak_y: NDArray,
    leak_r: NDArray,
    dp: NDArray,
    fric_ok: NDArray,
    vabs: NDArray,
    fric_y: NDArray,
    fric_r: NDArray,
    q_leak: NDArray,
    q_fric: NDArray,
    init: NDArray,
    tuning: NDArray,
) -> tuple[NDArray, NDArray, NDArray, NDArray, NDArray, NDArray]:
    """The random-walk Kalman filters over the blocks (Joseph-form covariance updates).

    Leakage: the scalar excess conductance g.  Friction: the two excess coefficients
    (da1, da2) of eq. (6-2) with the measurement ``fric_y = |F| - F_normal(|v|) =
    da1 v^2 + da2 |v|``; their random walk is ``q_fric`` for da1 and ``q_fric vs^2`` for
    da2 (``vs`` = ``tuning[4]``, the speed scale), their prior ``diag(p, p vs^2)``.
    Plain scalar arithmetic so that numba compiles this very function for the fast path.
    ``reopen[k]`` (bit mask 1 leakage, 2 friction) re-opens a filter's variance before
    block k (leakage: to at least its prior; friction: the prior is added).
    """
    nb = ok.shape[0]
    gs = np.empty(nb)
    gvs = np.empty(nb)
    ss = np.empty((nb, 2))
    svs = np.empty((nb, 3))
    gm, gv, grun = init[0], init[1], init[2]
    a1, a2, p11, p12, p22, srun = init[3], init[4], init[5], init[6], init[7], init[8]
    change2, change_blocks, g_prior, s_prior, vs2 = (
        tuning[0] ** 2,
        tuning[1],
        tuning[2],
        tuning[3],
        tuning[4] ** 2,
    )
    vp2 = tuning[5] ** 2
    used_l = 0
    used_f = 0
    for k in range(nb):
        flag = int(reopen[k])
        if flag & 1:
            gv = max(gv, g_prior)
            grun = 0.0
        if flag & 2:
            p11 += s_prior
            p22 += s_prior * vp2
            srun = 0.0
        gv += q_leak[k]
        p11 += q_fric[k]
        p22 += q_fric[k] * vs2
        if ok[k]:
            h = dp[k]
            innov = leak_y[k] - h * gm
            S = h * h * gv + leak_r[k]
            if innov * innov > change2 * S:
                grun += 1.0
                if grun >= change_blocks:
                    gv = max(gv, g_prior)
                    grun = 0.0
                    S = h * h * gv + leak_r[k]
            else:
                grun = 0.0
            K = gv * h / S
            gm += K * innov
            gv = (1.0 - K * h) ** 2 * gv + K * K * leak_r[k]
            used_l += 1
        if fric_ok[k]:
            va = vabs[k]
            r = fric_r[k]
            h1 = va * va
            h2 = va
            innov = fric_y[k] - (h1 * a1 + h2 * a2)
            ph1 = p11 * h1 + p12 * h2
            ph2 = p12 * h1 + p22 * h2
            S = h1 * ph1 + h2 * ph2 + r
            if innov * innov > change2 * S:
                srun += 1.0
                if srun >= change_blocks:
                    p11 += s_prior
                    p22 += s_prior * vp2
                    srun = 0.0
                    ph1 = p11 * h1 + p12 * h2
                    ph2 = p12 * h1 + p22 * h2
                    S = h1 * ph1 + h2 * ph2 + r
            else:
                srun = 0.0
            k1 = ph1 / S
            k2 = ph2 / S
            a1 += k1 * innov
            a2 += k2 * innov
            # Joseph form: P <- (I - K h') P (I - K h')' + r K K'
            i11 = 1.0 - k1 * h1
            i12 = -k1 * h2
            i21 = -k2 * h1
            i22 = 1.0 - k2 * h2
            m11 = i11 * p11 + i12 * p12
            m12 = i11 * p12 + i12 * p22
            m21 = i21 * p11 + i22 * p12
            m22 = i21 * p12 + i22 * p22
            n11 = m11 * i11 + m12 * i12 + r * k1 * k1
            n12 = m11 * i21 + m12 * i22 + r * k1 * k2
            n21 = m21 * i11 + m22 * i12 + r * k2 * k1
            n22 = m21 * i21 + m22 * i22 + r * k2 * k2
            p11 = n11
            p12 = 0.5 * (n12 + n21)
            p22 = n22
            used_f += 1
        gs[k] = gm
        gvs[k] = gv
        ss[k, 0] = a1
        ss[k, 1] = a2
        svs[k, 0] = p11
        svs[k, 1] = p12
        svs[k, 2] = p22
    final = np.array([gm, gv, grun, a1, a2, p11, p12, p22, srun])
    used = np.array([used_l, used_f])
    return gs, gvs, ss, svs, final, used


#: The fast path: numba compiles the very same functions.
_recursion = numba.njit(cache=True)(_recursion_py)
_block_stats = numba.njit(cache=True)(_block_stats_py)


def level_changes(
    decision: ArrayLike, params: EHAParams | None = None, previous: int | None = None
) -> tuple[NDArray[np.int8], int | None]:
    """Where a decision sequence changes its leakage or friction level: the ``reopen`` mask.

    Decisions that are not a condition of the parameter set (undetermined, lost likelihood)
    are skipped: the last valid decision is held across them.  A change between two valid
    decisions sets :data:`REOPEN_LEAKAGE` when their leakage valve settings differ and
    :data:`REOPEN_FRICTION` when their friction valve settings differ.

    Parameters
    ----------
    decision : array_like of int
        Decided condition number per sample.
    params : EHAParams, optional
        Parameter set whose conditions define the levels (default: the packaged one).
    previous : int, optional
        Last valid decision before this sequence (streaming: the value returned for the
        previous chunk).

    Returns
    -------
    mask : ndarray of int8
        Per-sample bit mask for :meth:`SeverityEstimator.update`.
    last : int or None
        Last valid decision (pass as ``previous`` with the next chunk).
    """
    p = default_params() if params is None else params
    d = np.ascontiguousarray(np.asarray(decision).ravel().astype(np.int64))
    lo, valid, leak_v, fric_v = _level_table(p)
    prev_code = -1 if previous is None else int(previous)
    mask = np.zeros(d.size, dtype=np.int8)
    held = int(_level_scan(d, lo, valid, leak_v, fric_v, prev_code, mask))
    k = held - lo
    last = held if d.size and 0 <= k < valid.size and valid[k] else (None if previous is None else int(previous))
    return mask, last


#: Condition tables of :func:`level_changes` by parameter set (the set is kept alive with them).
_LEVEL_TABLES: dict[int, tuple[Any, tuple[int, NDArray[np.bool_], NDArray[np.float64], NDArray[np.float64]]]] = {}


def _level_table(p: EHAParams) -> tuple[int, NDArray[np.bool_], NDArray[np.float64], NDArray[np.float64]]:
    """Lookup tables over condition numbers lo..hi: valid, leakage and friction valve settings."""
    hit = _LEVEL_TABLES.get(id(p))
    if hit is not None and hit[0] is p:
        return hit[1]
    numbers = [int(c.number) for c in p.conditions]
    lo, hi = min(numbers), max(numbers)
    valid = np.zeros(hi - lo + 1, dtype=np.bool_)
    leak_v = np.zeros(hi - lo + 1)
    fric_v = np.zeros(hi - lo + 1)
    for n in numbers:
        v = p.condition(n).valve_volts
        valid[n - lo] = True
        leak_v[n - lo] = float(v[0])
        fric_v[n - lo] = float(v[1])
    if len(_LEVEL_TABLES) >= 16:
        _LEVEL_TABLES.clear()
    out = (lo, valid, leak_v, fric_v)
    _LEVEL_TABLES[id(p)] = (p, out)
    return out


def _level_scan_py(
    d: NDArray, lo: int, valid: NDArray, leak_v: NDArray, fric_v: NDArray, prev_code: int, mask: NDArray
) -> int:  # pragma: no cover - compiled by numba
    """One pass of :func:`level_changes`: holds the last valid decision, marks the level changes in ``mask``.

    Returns the decision held after the last sample (``prev_code`` when none was valid).
    """
    held = prev_code
    n_tab = valid.shape[0]
    for k in range(d.shape[0]):
        v = d[k] - lo
        if 0 <= v < n_tab and valid[v]:
            b = held - lo
            if d[k] != held and 0 <= b < n_tab and valid[b]:
                m = 0
                if leak_v[b] != leak_v[v]:
                    m |= REOPEN_LEAKAGE
                if fric_v[b] != fric_v[v]:
                    m |= REOPEN_FRICTION
                mask[k] = m
            held = d[k]
    return held


_level_scan = numba.njit(cache=True)(_level_scan_py)


def estimate_severity(
    run: pd.DataFrame,
    params: EHAParams | None = None,
    settings: SeveritySettings | None = None,
    chunk_size: int | None = None,
) -> SeverityResult:
    """Severity estimates over a whole run (the batch form of :class:`SeverityEstimator`).

    Parameters
    ----------
    run : DataFrame
        A log with columns ``t``, ``omega_cmd``, ``position_m``, ``delta_p_pa``.
    params : EHAParams, optional
        Parameter set (default: the packaged thesis parameters).
    settings : SeveritySettings, optional
    chunk_size : int, optional
        Process in chunks of this many samples (same result; bounded working memory).

    Returns
    -------
    SeverityResult

    References
    ----------
    Thesis eqs. (5-10), (6-2), (6-4); Table 6-20 (leakage percentage).
    """
    for col in ("t", "omega_cmd", "position_m", "delta_p_pa"):
        if col not in run.columns:
            raise EhafddError(f"severity needs column {col!r}; the log has {', '.join(map(str, run.columns))}")
    est = SeverityEstimator(params, settings)
    arr = [run[c].to_numpy(dtype=float) for c in ("t", "omega_cmd", "position_m", "delta_p_pa")]
    n = arr[0].size
    step = n if chunk_size is None else int(chunk_size)
    if step < 1:
        raise EhafddError(f"chunk_size must be >= 1, got {chunk_size}")
    parts = [est.update(*(a[i : i + step] for a in arr)) for i in range(0, max(n, 1), step)] if n else []
    if not parts:
        empty = np.empty(0)
        return SeverityResult(
            empty,
            {k: empty for k in SEVERITY_COLUMNS},
            empty,
            empty,
            {"leakage": 0, "friction": 0},
        )
    if len(parts) == 1:
        return parts[0]
    cols = {k: np.concatenate([p.columns[k] for p in parts]) for k in SEVERITY_COLUMNS}
    return SeverityResult(
        time_s=np.concatenate([p.time_s for p in parts]),
        columns=cols,
        excess_leakage_m3_per_s_pa=np.concatenate([p.excess_leakage_m3_per_s_pa for p in parts]),
        friction_index=np.concatenate([p.friction_index for p in parts]),
        used_blocks=dict(parts[-1].used_blocks),
    )
