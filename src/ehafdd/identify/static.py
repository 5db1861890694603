r"""Static identification: leakage (Section 5.2.1), friction (5.2.2), dead-zone (5.3.2.1)
and steady-state gain (5.3.2.2).

Leakage, eq. (5-10)
    At steady state the pump flow not spent on piston motion leaks:
    :math:`Q_L = D_p\omega_p - A\dot x = L_t(P_1 - P_2) + Q_{L0}`.  A straight line through
    the steady points (|dP|, |Q_L|) gives the slope :math:`L_t` and the intercept
    :math:`Q_{L0}` (``scipy.stats.linregress``).  The points are produced by running at
    constant pump speed (94.25 rad/s) and changing dP with the friction valve.
Friction, eq. (5-13)
    At steady state :math:`(P_1 - P_2)A = a_2\dot x + (a_1\dot x^2 + a_3)\,\mathrm{sgn}(\dot x)`;
    linear least squares on the regressors :math:`[\dot x,\ \dot x|\dot x|,\ \mathrm{sgn}\,\dot x]`
    over steady points at 15.58 ... 109 rad/s.
Dead-zone (Table 5-4 procedure)
    Under a 0.5 Hz, 124.6 rad/s sine the piston stops around each input zero crossing; the
    width of the input range (in volts) over which the velocity stays below a threshold,
    averaged over the crossings of a run; mean and standard deviation over runs.
Steady-state gain (Table 5-5 procedure)
    Constant inputs 0.5 ... 9 V; the steady velocity against the input is a line
    :math:`v = g\,(V - V_0)` over the linear region: ``gain_m_s_per_v`` = g and
    ``offset_v`` = :math:`V_0` (the input at which the line reaches zero velocity).
    The piece-wise linear region (Table 5-6) is the longest run of consecutive input
    levels whose incremental slope stays within ``slope_tol`` of the median slope.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pandas as pd
from numpy.typing import NDArray
from scipy import stats

from .. import reference as ref
from ..errors import DataError, IdentifiabilityWarning
from ..model import leakage_flow
from ..params import ORIFICE_TRANSITION_PA, ActuatorParams
from .runs import RAD_S_PER_VOLT, require_columns, velocity_of

__all__ = [
    "LeakageFit",
    "FrictionFit",
    "DeadZoneResult",
    "SteadyGainResult",
    "fit_leakage",
    "OrificeLeakageFit",
    "fit_orifice_leakage",
    "fit_friction",
    "dead_zone",
    "dead_zone_width",
    "steady_gain",
    "LEAKAGE_SPEED_RAD_S",
    "FRICTION_SPEEDS_RAD_S",
    "STEADY_GAIN_VOLTS",
]

#: Pump speed of the leakage test, Section 5.2.1 (900 RPM).
LEAKAGE_SPEED_RAD_S = ref.SPEED_900_RPM_RAD_S
#: Pump speeds of the friction test, Section 5.2.2 (150 ... 1050 RPM).
FRICTION_SPEEDS_RAD_S = tuple(float(x) for x in np.linspace(*ref.FRICTION_SPEED_RANGE_RAD_S, 10))
#: Constant inputs of the steady-state gain test, Section 5.3.2.2 [V].
STEADY_GAIN_VOLTS = (0.5, 1.0, 1.5, 2.0, 2.5, 3.0, 3.5, 4.0, 4.5, 5.0, 5.5, 6.0, 6.5, 7.0, 7.5, 8.0, 8.5, 9.0)


def _warn(msg: str) -> None:
    import warnings

    warnings.warn(msg, IdentifiabilityWarning, stacklevel=3)


@dataclass(frozen=True)
class LeakageFit:
    """Least-squares leakage line of eq. (5-10).

    Attributes
    ----------
    coefficient : float
        Lt [m^3/(s Pa)].
    offset : float
        QL0 [m^3/s].
    coefficient_stderr, offset_stderr : float
        Standard errors of the two.
    r2 : float
        Coefficient of determination.
    points : DataFrame
        The steady points used (``delta_p_pa``, ``leakage_m3_s``, ...).
    level : str
        Leakage level name (if known).
    """

    coefficient: float
    offset: float
    coefficient_stderr: float
    offset_stderr: float
    r2: float
    points: pd.DataFrame = field(repr=False)
    level: str = ""

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready summary."""
        return {
            "level": self.level,
            "coefficient_m3_per_s_pa": self.coefficient,
            "offset_m3_per_s": self.offset,
            "coefficient_stderr": self.coefficient_stderr,
            "offset_stderr": self.offset_stderr,
            "r2": self.r2,
            "n_points": len(self.points),
        }

    def to_pandas(self) -> pd.DataFrame:
        """The steady points with the fitted leakage."""
        out = self.points.copy()
        out["fit_m3_s"] = self.coefficient * out["delta_p_abs_pa"] + self.offset
        return out


@dataclass(frozen=True)
class FrictionFit:
    """Parabolic friction fit of eq. (5-13).

    Attributes
    ----------
    a1, a2, a3 : float
        [N s^2/m^2], [N s/m], [N].
    stderr : ndarray, shape (3,)
        Standard errors of (a1, a2, a3).
    r2 : float
    points : DataFrame
    level : str
    """

    a1: float
    a2: float
    a3: float
    stderr: NDArray[np.float64]
    r2: float
    points: pd.DataFrame = field(repr=False)
    level: str = ""

    def force(self, velocity: NDArray[np.float64] | float) -> NDArray[np.float64]:
        """Friction force of eq. (5-12) [N]."""
        v = np.asarray(velocity, dtype=float)
        return self.a2 * v + (self.a1 * v * v + self.a3) * np.sign(v)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready summary."""
        return {
            "level": self.level,
            "a1_n_s2_per_m2": self.a1,
            "a2_n_s_per_m": self.a2,
            "a3_n": self.a3,
            "stderr": [float(s) for s in self.stderr],
            "r2": self.r2,
            "n_points": len(self.points),
        }


def _leak_points(points: pd.DataFrame, actuator: ActuatorParams) -> pd.DataFrame:
    if "omega_cmd" not in points.columns and "omega_rad_s" in points.columns:  # first-release name
        points = points.rename(columns={"omega_rad_s": "omega_cmd"})
    require_columns(points, ["omega_cmd", "velocity_m_s", "delta_p_pa"], "steady points")
    p = points.copy()
    q = actuator.pump_displacement * p["omega_cmd"] - actuator.piston_area * p["velocity_m_s"]
    sgn = np.sign(p["omega_cmd"].to_numpy())
    p["leakage_m3_s"] = q
    # odd symmetry: fold negative-speed points onto the positive branch
    p["leakage_abs_m3_s"] = q * sgn
    p["delta_p_abs_pa"] = p["delta_p_pa"] * sgn
    return p


def fit_leakage(points: pd.DataFrame, actuator: ActuatorParams, level: str = "") -> LeakageFit:
    """Fit Lt and QL0 of eq. (5-10) to steady points.

    Parameters
    ----------
    points : DataFrame
        From :func:`~ehafdd.identify.runs.steady_windows`: ``omega_cmd``, ``velocity_m_s``,
        ``delta_p_pa`` per steady segment (same leakage level, different dP).
    actuator : ActuatorParams
        Supplies Dp and A.
    level : str
        Name stored with the result.

    Raises
    ------
    DataError
        With fewer than 3 points or no spread in dP.
    """
    p = _leak_points(points[points["steady"]] if "steady" in points.columns else points, actuator)
    if len(p) < 3:
        raise DataError(f"leakage fit needs at least 3 steady points, got {len(p)}")
    dp = p["delta_p_abs_pa"].to_numpy()
    if np.ptp(dp) <= 1e-3 * max(np.abs(dp).max(), 1.0):
        raise DataError("leakage fit: all steady points have the same dP; vary the friction valve")
    res = stats.linregress(dp, p["leakage_abs_m3_s"].to_numpy())
    if res.slope < 0 or res.intercept < 0:
        _warn(f"leakage fit: negative Lt or QL0 (Lt={res.slope:.3g}, QL0={res.intercept:.3g}); check the data")
    return LeakageFit(
        coefficient=float(res.slope),
        offset=float(res.intercept),
        coefficient_stderr=float(res.stderr),
        offset_stderr=float(res.intercept_stderr),
        r2=float(res.rvalue**2),
        points=p,
        level=level,
    )


@dataclass(frozen=True)
class OrificeLeakageFit:
    r"""Least-squares laminar + orifice leakage law :math:`Q_L = L_t\Delta P + K_o\,\mathrm{sq}(\Delta P)`.

    Attributes
    ----------
    coefficient : float
        Laminar coefficient Lt [m^3/(s Pa)].
    orifice_coefficient : float
        Orifice coefficient Ko [m^3/(s Pa^0.5)].
    transition_pa : float
        Laminar-transition pressure of ``sq`` used in the fit [Pa].
    coefficient_stderr, orifice_stderr : float
        Standard errors of the two coefficients.
    r2 : float
        Coefficient of determination.
    points : DataFrame
        The steady points used.
    level : str
        Leakage level name (if known).
    """

    coefficient: float
    orifice_coefficient: float
    transition_pa: float
    coefficient_stderr: float
    orifice_stderr: float
    r2: float
    points: pd.DataFrame = field(repr=False)
    level: str = ""

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready summary."""
        return {
            "level": self.level,
            "coefficient_m3_per_s_pa": self.coefficient,
            "orifice_coefficient_m3_per_s_sqrt_pa": self.orifice_coefficient,
            "orifice_transition_pa": self.transition_pa,
            "coefficient_stderr": self.coefficient_stderr,
            "orifice_stderr": self.orifice_stderr,
            "r2": self.r2,
            "n_points": len(self.points),
        }

    def to_pandas(self) -> pd.DataFrame:
        """The steady points with the fitted leakage."""
        out = self.points.copy()
        dp = out["delta_p_abs_pa"].to_numpy()
        out["fit_m3_s"] = leakage_flow(dp, self.coefficient, 0.0, self.orifice_coefficient, self.transition_pa)
        return out


def fit_orifice_leakage(
    points: pd.DataFrame, actuator: ActuatorParams, transition_pa: float = ORIFICE_TRANSITION_PA, level: str = ""
) -> OrificeLeakageFit:
    r"""Fit Lt and Ko of the laminar + orifice leakage law to steady points.

    The leaked flow of each steady point, :math:`Q_L = D_p\omega - A\dot x` (as in
    :func:`fit_leakage`), is regressed on :math:`[\Delta P,\ \mathrm{sq}(\Delta P)]` through
    the origin (linear least squares; ``sq`` of :func:`ehafdd.model.leakage_flow` with the
    given transition pressure).  The law is that of a laminar path in parallel with an
    orifice (eq. 5-9); it has no offset, so it also holds at the low pressures of a stalled
    piston, where the line of eq. (5-10) puts no pressure at all.

    Parameters
    ----------
    points : DataFrame
        ``omega_cmd``, ``velocity_m_s``, ``delta_p_pa`` per steady segment (one leakage level,
        dP spread by friction level and pump speed).
    actuator : ActuatorParams
        Supplies Dp and A.
    transition_pa : float
        Laminar-transition pressure of ``sq`` [Pa] (> 0).
    level : str
        Name stored with the result.

    Raises
    ------
    DataError
        With fewer than 3 points or no spread in dP.

    References
    ----------
    Thesis eq. (5-9) (orifice flow), eq. (5-10) (the leakage test).
    """
    p = _leak_points(points[points["steady"]] if "steady" in points.columns else points, actuator)
    if len(p) < 3:
        raise DataError(f"leakage fit needs at least 3 steady points, got {len(p)}")
    if not transition_pa > 0.0:
        raise DataError(f"leakage fit: the transition pressure must be > 0, got {transition_pa!r}")
    dp = p["delta_p_abs_pa"].to_numpy()
    if np.ptp(dp) <= 1e-3 * max(np.abs(dp).max(), 1.0):
        raise DataError("leakage fit: all steady points have the same dP; vary the friction valve or the speed")
    q = p["leakage_abs_m3_s"].to_numpy()
    X = np.column_stack([dp, leakage_flow(dp, 0.0, 0.0, 1.0, transition_pa)])
    coef, *_ = np.linalg.lstsq(X, q, rcond=None)
    resid = q - X @ coef
    dof = max(len(q) - 2, 1)
    cov = float(resid @ resid) / dof * np.linalg.inv(X.T @ X)
    tss = float(np.sum((q - q.mean()) ** 2))
    if coef[0] < 0 or coef[1] < 0:
        _warn(f"leakage fit: negative Lt or Ko (Lt={coef[0]:.3g}, Ko={coef[1]:.3g}); check the data")
    return OrificeLeakageFit(
        coefficient=float(coef[0]),
        orifice_coefficient=float(coef[1]),
        transition_pa=float(transition_pa),
        coefficient_stderr=float(np.sqrt(cov[0, 0])),
        orifice_stderr=float(np.sqrt(cov[1, 1])),
        r2=float(1.0 - float(resid @ resid) / tss) if tss > 0 else 1.0,
        points=p,
        level=level,
    )


def fit_friction(points: pd.DataFrame, actuator: ActuatorParams, level: str = "") -> FrictionFit:
    """Fit a1, a2, a3 of eq. (5-13) to steady points (velocity, dP).

    Parameters
    ----------
    points : DataFrame
        ``velocity_m_s`` and ``delta_p_pa`` per steady segment (several pump speeds,
        one friction level); stalled points (``|v|`` < 1e-5 m/s) and points not marked ``steady``
        are dropped.
    actuator : ActuatorParams
        Supplies A.
    level : str
    """
    require_columns(points, ["velocity_m_s", "delta_p_pa"], "steady points")
    keep = np.abs(points["velocity_m_s"]) > 1e-5
    if "steady" in points.columns:
        keep &= points["steady"].astype(bool)
    p = points[keep].copy()
    if len(p) < 4:
        raise DataError(f"friction fit needs at least 4 moving steady points, got {len(p)}")
    v = p["velocity_m_s"].to_numpy()
    force = p["delta_p_pa"].to_numpy() * actuator.piston_area
    X = np.column_stack([v * np.abs(v), v, np.sign(v)])
    coef, _, rank, sv = np.linalg.lstsq(X, force, rcond=None)
    if rank < 3:
        raise DataError("friction fit: the regressor is rank deficient; use at least 3 distinct speeds")
    resid = force - X @ coef
    dof = max(len(p) - 3, 1)
    s2 = float(resid @ resid) / dof
    cov = s2 * np.linalg.inv(X.T @ X)
    ss_tot = float(((force - force.mean()) ** 2).sum())
    p["force_n"] = force
    p["fit_force_n"] = X @ coef
    return FrictionFit(
        a1=float(coef[0]),
        a2=float(coef[1]),
        a3=float(coef[2]),
        stderr=np.sqrt(np.diag(cov)),
        r2=1.0 - float(resid @ resid) / ss_tot if ss_tot > 0 else 1.0,
        points=p,
        level=level,
    )


# --------------------------------------------------------------------------- dead-zone


@dataclass(frozen=True)
class DeadZoneResult:
    """Dead-zone widths (Table 5-4 procedure).

    Attributes
    ----------
    dead_zone_v : float
        Mean width over runs of the zero-velocity input range [V].
    dead_zone_std_v : float
        Standard deviation over runs [V] (ddof=1; 0 for one run).
    run_widths_v : ndarray
        Mean width per run [V].
    regions : DataFrame
        Every zero-velocity region: ``run, t_start, t_stop, v_min, v_max, width_v``.
    velocity_tol_m_s : float
        Threshold used.
    """

    dead_zone_v: float
    dead_zone_std_v: float
    run_widths_v: NDArray[np.float64]
    regions: pd.DataFrame = field(repr=False)
    velocity_tol_m_s: float = 0.0

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready summary."""
        return {
            "dead_zone_v": self.dead_zone_v,
            "dead_zone_std_v": self.dead_zone_std_v,
            "run_widths_v": [float(w) for w in self.run_widths_v],
            "n_regions": len(self.regions),
            "velocity_tol_m_s": self.velocity_tol_m_s,
        }


def dead_zone_width(
    run: pd.DataFrame,
    velocity_tol_m_s: float = 5e-4,
    smooth_s: float | None = 0.02,
    min_region_s: float = 0.005,
) -> pd.DataFrame:
    """Zero-velocity input range around each input reversal of one sine run [V].

    For every zero crossing of ``omega_cmd`` (not within half a crossing interval of the
    run ends), the stopped samples (``|v|`` < ``velocity_tol_m_s``) within +-half the interval to
    the neighbouring crossings are collected; the width is the range of the input voltage
    over them.  Taking all stopped samples of the window (not one contiguous run) keeps the
    width intact when the velocity chatters across the threshold inside the dead band.

    Parameters
    ----------
    run : DataFrame
        ``t, omega_cmd, position_m`` (0.5 Hz, 124.6 rad/s sine in the thesis).
    velocity_tol_m_s : float
        ``|v|`` below this counts as stopped.  A threshold widens the measured range by about
        2 tol / gain volts (0.09 V at 0.5 mm/s and the normal gain of 0.011 m/s/V).
    smooth_s : float or None
        Savitzky-Golay window for the velocity (see :func:`~ehafdd.identify.runs.velocity_of`);
        None uses ``velocity_m_s`` as logged.
    min_region_s : float
        Crossings with less stopped time than this (a moving piston) give width 0.

    Returns
    -------
    DataFrame
        ``t_cross, t_start, t_stop, v_min, v_max, width_v`` per reversal.
    """
    require_columns(run, ["t", "omega_cmd", "position_m"])
    v = velocity_of(run, smooth_s)
    t = run["t"].to_numpy(dtype=float)
    dt = t[1] - t[0]
    volts = run["omega_cmd"].to_numpy(dtype=float) / RAD_S_PER_VOLT
    stopped = np.abs(v) < velocity_tol_m_s
    s = np.sign(volts)
    cross = np.flatnonzero((s[1:] != s[:-1]) & (s[1:] != 0)) + 1
    # keep one index per reversal (a sign change through an exact zero counts once)
    cross = cross[np.concatenate([[True], np.diff(cross) > 1])] if cross.size else cross
    cols = ["t_cross", "t_start", "t_stop", "v_min", "v_max", "width_v"]
    if cross.size == 0:
        return pd.DataFrame(columns=cols)
    gaps = np.diff(cross)
    half = int(np.median(gaps) // 2) if gaps.size else cross[0]
    rows = []
    for c in cross:
        lo, hi = c - half, c + half
        if lo < 0 or hi > len(t):
            continue
        idx = np.flatnonzero(stopped[lo:hi]) + lo
        if idx.size * dt < min_region_s:
            rows.append({"t_cross": t[c], "t_start": t[c], "t_stop": t[c], "v_min": 0.0, "v_max": 0.0, "width_v": 0.0})
            continue
        seg = volts[idx]
        rows.append(
            {
                "t_cross": t[c],
                "t_start": t[idx[0]],
                "t_stop": t[idx[-1]],
                "v_min": seg.min(),
                "v_max": seg.max(),
                "width_v": float(np.ptp(seg)),
            }
        )
    return pd.DataFrame(rows, columns=cols)


def dead_zone(runs: Sequence[pd.DataFrame], **kwargs: Any) -> DeadZoneResult:
    """Dead-zone width mean and standard deviation over repeated runs (Table 5-4).

    Parameters
    ----------
    runs : sequence of DataFrame
        Repeated sine runs of one condition (10 in the thesis).
    **kwargs
        Passed to :func:`dead_zone_width`.
    """
    if len(runs) == 0:
        raise DataError("dead-zone: no runs given")
    regions = []
    widths = []
    for i, r in enumerate(runs):
        reg = dead_zone_width(r, **kwargs)
        if reg.empty:
            raise DataError(f"dead-zone: run {i} has no input reversal away from the run ends")
        reg.insert(0, "run", i)
        regions.append(reg)
        widths.append(float(reg["width_v"].mean()))
    w = np.asarray(widths)
    return DeadZoneResult(
        dead_zone_v=float(w.mean()),
        dead_zone_std_v=float(w.std(ddof=1)) if w.size > 1 else 0.0,
        run_widths_v=w,
        regions=pd.concat(regions, ignore_index=True),
        velocity_tol_m_s=float(kwargs.get("velocity_tol_m_s", 5e-4)),
    )


# --------------------------------------------------------------------------- steady gain


@dataclass(frozen=True)
class SteadyGainResult:
    """Steady-state gain line (Table 5-5) and piece-wise linear region (Table 5-6).

    Attributes
    ----------
    gain_m_s_per_v : float
        Slope g of v = g (V - V0) over the fitted region [m/s/V].
    offset_v : float
        V0 [V].
    linear_region_v : tuple of float
        (low, high) input range of the linear region [V].
    points : DataFrame
        Steady points ``volts, velocity_m_s`` (``|V|``, ``|v|`` folded to positive).
    r2 : float
    """

    gain_m_s_per_v: float
    offset_v: float
    linear_region_v: tuple[float, float]
    points: pd.DataFrame = field(repr=False)
    r2: float = float("nan")

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready summary."""
        return {
            "gain_m_s_per_v": self.gain_m_s_per_v,
            "offset_v": self.offset_v,
            "linear_region_v": list(self.linear_region_v),
            "r2": self.r2,
            "n_points": len(self.points),
        }


def linear_region(
    volts: NDArray[np.float64], velocity: NDArray[np.float64], slope_tol: float = 0.25, min_slope_frac: float = 0.3
) -> tuple[int, int]:
    """Indices (i0, i1) bounding the piece-wise linear region of steady points (Table 5-6).

    The incremental slopes between consecutive input levels are computed; increments whose
    slope is below ``min_slope_frac`` of the largest one are excluded (dead-zone and
    saturation, e.g. at the relief valve); the region is the longest run of consecutive
    increments whose slopes are all within ``slope_tol`` (relative) of that run's median
    (ties: the steeper run).
    """
    order = np.argsort(volts)
    V, v = volts[order], velocity[order]
    s = np.diff(v) / np.diff(V)
    if s.size == 0 or np.max(s) <= 0:
        raise DataError("steady gain: the actuator never moves at these inputs")
    usable = s >= min_slope_frac * np.max(s)
    best: tuple[int, int] | None = None
    best_key = (-1, -np.inf)
    for i in range(s.size):
        if not usable[i]:
            continue
        for j in range(i, s.size):
            if not usable[j]:
                break
            seg = s[i : j + 1]
            med = np.median(seg)
            if np.any(np.abs(seg - med) > slope_tol * med):
                break
            key = (j - i, float(med))
            if key > best_key:
                best_key, best = key, (i, j)
    if best is None:
        raise DataError("steady gain: no linear region found")
    return int(order[best[0]]), int(order[best[1] + 1])


def steady_gain(
    points: pd.DataFrame, region_v: tuple[float, float] | None = None, slope_tol: float = 0.25
) -> SteadyGainResult:
    """Steady-state gain and offset from steady points at constant inputs (Table 5-5).

    Parameters
    ----------
    points : DataFrame
        ``volts`` and ``velocity_m_s`` per steady segment (e.g. 0.5 ... 9 V, either sign).
    region_v : (float, float), optional
        Input range to fit; default: the detected piece-wise linear region.
    slope_tol : float
        Relative slope tolerance of the linear-region detection (:func:`linear_region`).
    """
    require_columns(points, ["volts", "velocity_m_s"], "steady points")
    V = np.abs(points["volts"].to_numpy(dtype=float))
    v = points["velocity_m_s"].to_numpy(dtype=float) * np.sign(points["volts"].to_numpy(dtype=float))
    if region_v is None:
        i0, i1 = linear_region(V, v, slope_tol)
        region = (float(V[i0]), float(V[i1]))
    else:
        region = (float(region_v[0]), float(region_v[1]))
    m = (V >= region[0] - 1e-9) & (V <= region[1] + 1e-9)
    if m.sum() < 2 or np.ptp(V[m]) == 0:
        raise DataError(f"steady gain: fewer than 2 distinct inputs in {region[0]:g}..{region[1]:g} V")
    res = stats.linregress(V[m], v[m])
    pts = pd.DataFrame({"volts": V, "velocity_m_s": v, "in_region": m})
    return SteadyGainResult(
        gain_m_s_per_v=float(res.slope),
        offset_v=float(-res.intercept / res.slope),
        linear_region_v=region,
        points=pts,
        r2=float(res.rvalue**2),
    )
