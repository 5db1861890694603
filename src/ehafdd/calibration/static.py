"""Static calibration of the rig simulator against the thesis steady-state tables.

Targets (thesis text values), all in relative terms:

* Table 5-2, normal row: pump/normal leakage line Q = 4.784e-12 dP + 2.413e-6 over the
  dP range of the friction-valve sweep (0.36 .. 2.1 MPa, Table 4-2)  -> pump leakage
  (laminar cross-port xi and gap-orifice K_g; case drain fixed).
* Table 4-1: steady velocity at 94.25 rad/s for 17 leakage-valve voltages -> needle
  valve area law (a_L, V_c, w, p), relative errors (5 % scale) down to 1.7 V and mm/s at
  1.65 V, where the actuator nearly stalls and the seal friction's Stribeck peak matters.
* Table 5-3 normal and minor friction parabolas (speeds 15.58 .. 109 rad/s of Figure 5-2)
  and Table 4-2 -> friction-valve area law (A_F0, V_c, p), laminar path and seal friction
  (c_s, F_c, breakaway F_s, Stribeck velocity).  Major friction follows Table 4-2 by
  default: the two tables disagree by a factor 2 at 2.5 V, and the Table 5-5 gains
  (:func:`table_5_5_residuals`) decide for Table 4-2 (``docs/calibration.md``).

``ehafdd calibrate --fit`` refits (prints a ``[rig]`` table), ``--tables`` prints the
residual tables, ``--figures DIR`` writes the figures; the dynamic constants are fitted
by :mod:`ehafdd.calibration.dynamic` (``--fit-dynamic``).

References
----------
Thesis Tables 4-1, 4-2, 5-2, 5-3, 5-5, 5-6; eqs. 5-9, 5-10, 5-12.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy import optimize

from .._atomic import save_figure
from ..errors import IdentifiabilityWarning
from ..plant._kernel import friction_force, leak_flow
from ..plant.rig import RigParams
from ..plant.steady import rig_steady_state
from ..reference import FRICTION_SPEED_RANGE_RAD_S, SPEED_900_RPM_RAD_S, TABLE_4_1, TABLE_4_2, TABLE_5_2, TABLE_5_3

__all__ = [
    "TABLE_4_1",
    "TABLE_4_2",
    "TABLE_5_2",
    "TABLE_5_3",
    "FRICTION_SPEEDS_RAD_S",
    "table_4_1_residuals",
    "table_4_2_residuals",
    "table_5_3_residuals",
    "leakage_line_fit",
    "table_5_5_residuals",
    "TABLE_5_5_GAINS",
    "TABLE_5_6_REGIONS",
    "CONDITION_VALVES",
    "fit_pump_leakage",
    "fit_leak_valve",
    "fit_friction_valve",
    "fit_joint",
    "fit_relative",
    "fit_all",
    "round_sig",
    "STATIC_FITTED_FIELDS",
    "rounded",
    "markdown_tables",
    "figures",
]

SPEED_900_RPM = SPEED_900_RPM_RAD_S
#: pump speeds of the friction experiment, 150 .. 1050 RPM (Section 5.2.2)
FRICTION_SPEEDS_RAD_S = tuple(np.linspace(*FRICTION_SPEED_RANGE_RAD_S, 8))
#: dP range of the Table 5-2 leakage experiment (friction valve swept 0 .. 2.7 V, Table 4-2)
LEAKAGE_DP_RANGE_PA = (0.36e6, 2.1e6)
#: friction-valve voltages of Table 4-2 used in the fit (the rest is reported only)
TABLE_4_2_FITTED_MAX_VOLTS = 2.3


#: Table 5-5: steady-state gain [m/s/V] of conditions 1..9 (biases [withheld], not used)
TABLE_5_5_GAINS = {1: 0.0109, 2: 0.0098, 3: 0.0094, 4: 0.0102, 5: 0.0095, 6: 0.0077, 7: 0.0075, 8: 0.0073, 9: 0.0066}
#: Table 5-6: piece-wise linear region [V] of conditions 1..9 (the Table 5-5 fitting range)
TABLE_5_6_REGIONS = {
    1: (1.0, 9.0), 2: (3.0, 9.0), 3: (4.0, 9.0), 4: (1.0, 5.0), 5: (1.0, 4.0),
    6: (3.0, 8.0), 7: (3.0, 7.0), 8: (4.0, 9.0), 9: (4.0, 8.0),
}  # fmt: skip
#: Table 4-3: (leakage valve V, friction valve V) of conditions 1..9
CONDITION_VALVES = {
    1: (10.0, 0.0), 2: (2.0, 0.0), 3: (1.75, 0.0), 4: (10.0, 2.3), 5: (10.0, 2.5),
    6: (2.0, 2.3), 7: (2.0, 2.5), 8: (1.75, 2.3), 9: (1.75, 2.5),
}  # fmt: skip
#: motor command scale: +-10 V = +-3000 RPM (Section 4.2) [rad/s per V]
RAD_S_PER_VOLT = 3000.0 * 2.0 * math.pi / 60.0 / 10.0
#: a steady point counts as relief-saturated when the relief valve passes more than this
#: share of the pump flow
RELIEF_SATURATION_SHARE = 1e-3


# --------------------------------------------------------------------------- residual tables


def table_4_1_residuals(rig: RigParams | None = None) -> list[dict[str, float]]:
    """Rig steady velocity at 94.25 rad/s vs Table 4-1, per leakage-valve voltage."""
    rig = RigParams() if rig is None else rig
    rows = []
    v_nc = rig_steady_state(SPEED_900_RPM, 10.0, 0.0, rig).velocity_m_s
    for volts, v_tab in TABLE_4_1:
        ss = rig_steady_state(SPEED_900_RPM, volts, 0.0, rig)
        rows.append(
            {
                "leak_volts": float(volts),
                "velocity_table_m_s": v_tab,
                "velocity_rig_m_s": ss.velocity_m_s,
                "error_m_s": ss.velocity_m_s - v_tab,
                "leak_percent_table": 100 * (1 - v_tab / 0.0317),
                "leak_percent_rig": 100 * (1 - ss.velocity_m_s / v_nc),
                "delta_p_rig_pa": ss.delta_p_pa,
            }
        )
    return rows


def table_4_2_residuals(rig: RigParams | None = None, major_friction: str = "table_4_2") -> list[dict[str, float]]:
    """Rig steady differential pressure at 94.25 rad/s vs Table 4-2, per friction-valve voltage
    (``fitted`` marks the voltages the ``major_friction`` choice fits)."""
    rig = RigParams() if rig is None else rig
    rows = []
    for volts, dp_tab in TABLE_4_2:
        ss = rig_steady_state(SPEED_900_RPM, 10.0, volts, rig)
        rows.append(
            {
                "friction_volts": float(volts),
                "delta_p_table_pa": dp_tab,
                "delta_p_rig_pa": ss.delta_p_pa,
                "rel_error": ss.delta_p_pa / dp_tab - 1.0,
                "velocity_rig_m_s": ss.velocity_m_s,
                "fitted": float(major_friction == "table_4_2" or volts <= TABLE_4_2_FITTED_MAX_VOLTS),
            }
        )
    return rows


def _parabola(a1: float, a2: float, a3: float, v: NDArray[np.float64]) -> NDArray[np.float64]:
    return a2 * v + (a1 * v * v + a3) * np.sign(v)


def table_5_3_residuals(rig: RigParams | None = None) -> list[dict[str, Any]]:
    """Rig steady dP over the friction-experiment speeds vs the Table 5-3 parabola at the
    rig's own steady velocity (the comparison of Figure 5-2)."""
    rig = RigParams() if rig is None else rig
    rows = []
    for name, volts, a1, a2, a3 in TABLE_5_3:
        for w in FRICTION_SPEEDS_RAD_S:
            ss = rig_steady_state(w, 10.0, volts, rig)
            dp_tab = float(_parabola(a1, a2, a3, np.array(ss.velocity_m_s))) / rig.piston_area
            rows.append(
                {
                    "friction": name,
                    "friction_volts": volts,
                    "speed_rad_s": float(w),
                    "velocity_rig_m_s": ss.velocity_m_s,
                    "delta_p_rig_pa": ss.delta_p_pa,
                    "delta_p_table_5_3_pa": dp_tab,
                    "rel_error": ss.delta_p_pa / dp_tab - 1.0,
                }
            )
    return rows


def table_5_5_residuals(rig: RigParams | None = None, step_v: float = 0.5) -> list[dict[str, Any]]:
    """Steady-state gains of the rig by the Table 5-5 procedure, per condition.

    Section 5.3.2.2: the actuator runs at constant motor voltages and the gain is the slope
    of the steady velocity against the voltage over the piece-wise linear region of Table
    5-6 (here every ``step_v`` volts, noise-free steady states).  Where the relief valve
    opens inside that region (errata: Table 5-6 and the saturation "above 4 V" disagree)
    the saturated points are shown and the gain is also fitted over the unsaturated part.

    Returns
    -------
    list of dict
        condition, region, gain_table, gain_region (all points of the region),
        gain_unsaturated (relief closed; nan if fewer than 2 points), saturated_from_v
        (lowest saturated voltage in the region; nan if none), and the relative errors.
    """
    rig = RigParams() if rig is None else rig
    rows = []
    for n, (lv, fv) in CONDITION_VALVES.items():
        lo, hi = TABLE_5_6_REGIONS[n]
        volts = np.arange(lo, hi + 1e-9, step_v)
        ss = [rig_steady_state(u * RAD_S_PER_VOLT, lv, fv, rig) for u in volts]
        v = np.array([s.velocity_m_s for s in ss])
        sat = np.array([s.relief_flow_m3_s > RELIEF_SATURATION_SHARE * s.pump_flow_m3_s for s in ss])
        g_all = float(np.polyfit(volts, v, 1)[0])
        g_uns = float(np.polyfit(volts[~sat], v[~sat], 1)[0]) if (~sat).sum() >= 2 else float("nan")
        g_tab = TABLE_5_5_GAINS[n]
        rows.append(
            {
                "condition": n,
                "region_v": (lo, hi),
                "gain_table": g_tab,
                "gain_region": g_all,
                "gain_unsaturated": g_uns,
                "saturated_from_v": float(volts[sat].min()) if sat.any() else float("nan"),
                "rel_error_region": g_all / g_tab - 1.0,
                "rel_error_unsaturated": g_uns / g_tab - 1.0,
                "max_delta_p_pa": float(max(s.delta_p_pa for s in ss)),
            }
        )
    return rows


def leakage_line_fit(rig: RigParams | None = None, leak_volts: float = 10.0, n: int = 12) -> tuple[float, float]:
    """(Lt, QL0) of a least-squares line through the rig's leakage flow Dp w - A v versus dP
    at 94.25 rad/s while the friction valve is swept (the Table 5-2 experiment, eq. 5-10)."""
    rig = RigParams() if rig is None else rig
    dps, qs = [], []
    for fv in np.linspace(0.0, 2.45, n):
        ss = rig_steady_state(SPEED_900_RPM, leak_volts, float(fv), rig)
        dps.append(ss.delta_p_pa)
        qs.append(ss.pump_flow_m3_s - ss.piston_flow_m3_s)
    lt, q0 = np.polyfit(np.array(dps), np.array(qs), 1)
    return float(lt), float(q0)


# --------------------------------------------------------------------------- fits


def fit_pump_leakage(rig: RigParams) -> RigParams:
    """Pump cross-port leakage (xi, K_g) so that the normal-condition loss
    xi dP + K_g sqrt(dP) + C_ep dP matches the Table 5-2 normal line over the experiment's
    dP range (linear least squares; the case drain C_ep is held).

    Both conductances are losses and cannot be negative: when the unconstrained solution
    has a negative one, the non-negative least-squares solution is used instead (the
    constrained optimum, not a clamp of the unconstrained one) and an
    :class:`~ehafdd.errors.IdentifiabilityWarning` names the values.

    Parameters
    ----------
    rig : RigParams
        The rig whose case drain and orifice transition are held.

    References
    ----------
    Table 5-2 (normal leakage line Lt, QL0) and eq. (5-10).
    """
    _, _, lt, q0 = TABLE_5_2[0]
    dp = np.linspace(*LEAKAGE_DP_RANGE_PA, 50)
    target = lt * dp + q0 - rig.case_drain * dp
    sq = dp / (dp * dp + rig.orifice_transition_pa**2) ** 0.25
    X = np.column_stack([dp, sq])
    (xi, kg), *_ = np.linalg.lstsq(X, target, rcond=None)
    if xi < 0.0 or kg < 0.0:
        # columns scaled to unit norm so that NNLS works on comparable magnitudes
        scale = np.linalg.norm(X, axis=0)
        sol, _ = optimize.nnls(X / scale, target)
        warnings.warn(
            f"pump cross-port leakage fit: the least-squares conductances (xi = {xi:.4g} m^3/(s Pa), "
            f"K_g = {kg:.4g}) include a negative one; using the non-negative fit xi = {sol[0] / scale[0]:.4g}, "
            f"K_g = {sol[1] / scale[1]:.4g} (check the case drain against Table 5-2)",
            IdentifiabilityWarning,
            stacklevel=2,
        )
        xi, kg = sol / scale
    return rig.replace(pump_crossport_laminar=float(xi), pump_crossport_orifice=float(kg))


def fit_leak_valve(rig: RigParams, verbose: bool = False) -> RigParams:
    """Needle-valve area law (a_L, V_c, w, p) to the 17 velocities of Table 4-1."""
    from scipy.optimize import least_squares

    volts = np.array([r[0] for r in TABLE_4_1], dtype=float)
    v_tab = np.array([r[1] for r in TABLE_4_1])

    def make(z: NDArray[np.float64]) -> RigParams:
        return rig.replace(
            leak_valve_gain=float(math.exp(z[0])),
            leak_valve_crack_volts=float(z[1]),
            leak_valve_width_volts=float(math.exp(z[2])),
            leak_valve_exponent=float(z[3]),
        )

    def res(z: NDArray[np.float64]) -> NDArray[np.float64]:
        r = make(z)
        v = np.array([rig_steady_state(SPEED_900_RPM, u, 0.0, r).velocity_m_s for u in volts])
        return (v - v_tab) / 1e-3  # in mm/s

    z0 = np.array(
        [math.log(rig.leak_valve_gain), rig.leak_valve_crack_volts, math.log(rig.leak_valve_width_volts),
         rig.leak_valve_exponent]
    )  # fmt: skip
    sol = least_squares(res, z0, bounds=([-30, 1.8, math.log(0.01), 0.5], [0, 4.0, math.log(1.0), 8.0]), x_scale=1.0)
    if verbose:
        print(f"leak valve fit: rms {np.sqrt(np.mean(sol.fun**2)):.3f} mm/s, max {np.abs(sol.fun).max():.3f} mm/s")
    return make(sol.x)


def fit_friction_valve(rig: RigParams, verbose: bool = False) -> RigParams:
    """Friction-valve area law, laminar path and seal friction to Table 5-3 (three parabolas
    over the friction-experiment speeds) and Table 4-2 for V <= 2.3 V (relative dP residuals)."""
    from scipy.optimize import least_squares

    t42 = [(v, dp) for v, dp in TABLE_4_2 if v <= TABLE_4_2_FITTED_MAX_VOLTS]

    def make(z: NDArray[np.float64]) -> RigParams:
        return rig.replace(
            friction_valve_area=float(math.exp(z[0])),
            friction_valve_close_volts=float(z[1]),
            friction_valve_exponent=float(z[2]),
            friction_valve_laminar=float(math.exp(z[3])),
            seal_viscous=float(z[4]),
            seal_coulomb=float(z[5]),
            seal_static=float(z[5]),
        )

    def res(z: NDArray[np.float64]) -> NDArray[np.float64]:
        r = make(z)
        out = []
        for _, volts, a1, a2, a3 in TABLE_5_3:
            for w in FRICTION_SPEEDS_RAD_S:
                ss = rig_steady_state(w, 10.0, volts, r)
                tab = float(_parabola(a1, a2, a3, np.array(ss.velocity_m_s))) / r.piston_area
                out.append(ss.delta_p_pa / tab - 1.0)
        for volts, dp in t42:
            out.append(rig_steady_state(SPEED_900_RPM, 10.0, volts, r).delta_p_pa / dp - 1.0)
        return np.array(out)

    z0 = np.array(
        [math.log(rig.friction_valve_area), rig.friction_valve_close_volts, rig.friction_valve_exponent,
         math.log(max(rig.friction_valve_laminar, 1e-14)), rig.seal_viscous, rig.seal_coulomb]
    )  # fmt: skip
    lo = [math.log(1e-7), 2.5, 1.0, math.log(1e-16), 0.0, 200.0]
    hi = [math.log(1e-4), 4.0, 6.0, math.log(1e-9), 1e4, 600.0]
    sol = least_squares(res, z0, bounds=(lo, hi), x_scale=[1, 0.1, 0.5, 1, 1000, 50])
    if verbose:
        print(f"friction fit: rms {np.sqrt(np.mean(sol.fun**2)):.4f}, max {np.abs(sol.fun).max():.4f} (relative dP)")
    return make(sol.x)


def _monotone_penalty(r: RigParams, volts: float = 1.65) -> float:
    """How far the flow residual of the steady-state balance fails to decrease with v at the
    most open leakage setting (a Stribeck dip steep enough to create several equilibria,
    i.e. stick-slip, is penalised)."""
    p = r.vector()
    A = r.piston_area
    vs = np.linspace(0.0, 0.02, 801)
    res = np.array([-A * v - leak_flow(friction_force(v, 0.0, p) / A, volts, p) for v in vs])
    return float(max(0.0, np.max(np.diff(res) / np.diff(vs)) + 0.2 * A) / A)


#: friction must not decrease with velocity above this speed (no stick-slip at operating points)
STABLE_ABOVE_M_S = 2.5e-3


def _slope_penalty(r: RigParams, v_min: float = STABLE_ABOVE_M_S) -> float:
    """Penalty (per 100 N s/m) where the 0 V friction curve slopes down above ``v_min``.

    A falling friction curve (Stribeck dip) makes an operating point dynamically unstable
    once its slope is below -2 beta L M / V0 (about -100 N s/m with the needle valve
    open): the piston then sticks and slips.  The fit allows that only below ``v_min``,
    i.e. near stall, where the rig itself hunts (Table 4-1 at 1.65 V)."""
    p = r.vector()
    vs = np.linspace(v_min, 0.04, 400)
    f = np.array([friction_force(v, 0.0, p) for v in vs])
    slope = np.diff(f) / np.diff(vs)
    return float(max(0.0, -slope.min()) / 100.0)


def _joint_rig(rig: RigParams, z: NDArray[np.float64]) -> RigParams:
    """``rig`` with the 12 jointly fitted valve and seal constants of the vector ``z``
    (logarithms for the positive scale constants; the Stribeck peak as ``z[10]`` above
    Coulomb), the parametrisation of :func:`fit_joint` and :func:`fit_relative`."""
    return rig.replace(
        leak_valve_gain=float(math.exp(z[0])),
        leak_valve_crack_volts=float(z[1]),
        leak_valve_width_volts=float(math.exp(z[2])),
        leak_valve_exponent=float(z[3]),
        friction_valve_area=float(math.exp(z[4])),
        friction_valve_close_volts=float(z[5]),
        friction_valve_exponent=float(z[6]),
        friction_valve_laminar=float(math.exp(z[7])),
        seal_viscous=float(z[8]),
        seal_coulomb=float(z[9]),
        seal_static=float(z[9] + z[10]),
        stribeck_velocity=float(math.exp(z[11])),
    )


def _joint_start(rig: RigParams, min_peak_n: float) -> NDArray[np.float64]:
    """The vector of :func:`_joint_rig` that reproduces ``rig`` (the fit's start), with a
    Stribeck peak of at least ``min_peak_n`` above Coulomb."""
    return np.array(
        [math.log(rig.leak_valve_gain), rig.leak_valve_crack_volts, math.log(rig.leak_valve_width_volts),
         rig.leak_valve_exponent, math.log(rig.friction_valve_area), rig.friction_valve_close_volts,
         rig.friction_valve_exponent, math.log(max(rig.friction_valve_laminar, 1e-14)), rig.seal_viscous,
         rig.seal_coulomb, max(rig.seal_static - rig.seal_coulomb, min_peak_n), math.log(rig.stribeck_velocity)]
    )  # fmt: skip


def fit_joint(rig: RigParams, verbose: bool = False, stribeck: bool = False) -> RigParams:
    """Leakage valve, friction valve and seal friction fitted together: Table 4-1 velocity
    errors (weight 1 per 0.5 mm/s), Table 5-3 and Table 4-2 (<= 2.3 V) relative dP errors
    (weight 1 per 5 %), and penalties keeping the steady state unique and stable.

    With ``stribeck=True`` a Stribeck dip is fitted as well.  It improves the near-stall
    Table 4-1 points (rms 0.25 mm/s instead of 0.72) but any dip makes the near-stall
    operating point (1.65 V) a stick-slip limit cycle, so the default rig has none."""
    from scipy.optimize import least_squares

    volts41 = np.array([r[0] for r in TABLE_4_1], dtype=float)
    v41 = np.array([r[1] for r in TABLE_4_1])
    t42 = [(v, dp) for v, dp in TABLE_4_2 if v <= TABLE_4_2_FITTED_MAX_VOLTS]

    def make(z: NDArray[np.float64]) -> RigParams:
        return _joint_rig(rig, z)

    def res(z: NDArray[np.float64]) -> NDArray[np.float64]:
        r = make(z)
        out = [
            (rig_steady_state(SPEED_900_RPM, u, 0.0, r).velocity_m_s - vt) / 0.5e-3
            for u, vt in zip(volts41, v41, strict=True)
        ]
        for _, fv, a1, a2, a3 in TABLE_5_3:
            for w in FRICTION_SPEEDS_RAD_S:
                ss = rig_steady_state(w, 10.0, fv, r)
                tab = float(_parabola(a1, a2, a3, np.array(ss.velocity_m_s))) / r.piston_area
                out.append((ss.delta_p_pa / tab - 1.0) / 0.05)
        for fv, dp in t42:
            out.append((rig_steady_state(SPEED_900_RPM, 10.0, fv, r).delta_p_pa / dp - 1.0) / 0.05)
        out.append(100.0 * _monotone_penalty(r))
        out.append(_slope_penalty(r))
        return np.array(out)

    z0 = _joint_start(rig, min_peak_n=1.0)
    lo = [-30, 1.8, math.log(0.01), 0.5, math.log(1e-7), 2.5, 1.0, math.log(1e-16), 0.0, 200.0, 0.0, math.log(2e-4)]
    hi = [0, 4.0, math.log(1.0), 8.0, math.log(1e-4), 4.0, 6.0, math.log(1e-9), 1e4, 600.0, 300.0, math.log(2e-2)]
    if not stribeck:
        z0[10], hi[10] = 0.0, 1e-9
    z0 = np.clip(z0, np.array(lo) + 1e-9, np.array(hi) - 1e-9)
    sol = least_squares(res, z0, bounds=(lo, hi), x_scale=[1, 0.1, 0.5, 0.5, 1, 0.1, 0.5, 1, 1000, 50, 50, 0.5])
    if verbose:
        f = sol.fun
        e41, efr = 0.5 * f[:17], 5 * f[17:-2]
        print(
            f"joint fit: Table 4-1 rms {np.sqrt(np.mean(e41**2)):.3f} mm/s (max {np.abs(e41).max():.3f}); "
            f"friction rms {np.sqrt(np.mean(efr**2)):.2f} % (max {np.abs(efr).max():.2f} %); penalties {f[-2]:.3g}, {f[-1]:.3g}"
        )
    return make(sol.x)


#: Table 4-1 relative tolerance of the fit (every voltage >= 1.7 V) and absolute tolerance at 1.65 V
TABLE_4_1_REL_TOL = 0.05
TABLE_4_1_STALL_TOL_M_S = 1.0e-3
#: relative pressure tolerance the friction residuals are scaled by (Tables 5-3, 4-2)
FRICTION_REL_SCALE = 0.05
MAJOR_FRICTION_CHOICES = ("table_5_3", "table_4_2")


def _relative_residuals(
    r: RigParams, major_friction: str, speeds: Sequence[float] = FRICTION_SPEEDS_RAD_S
) -> NDArray[np.float64]:
    """Scaled residuals of the relative-error fit (see :func:`fit_relative`)."""
    out = []
    for u, vt in TABLE_4_1:
        v = rig_steady_state(SPEED_900_RPM, u, 0.0, r).velocity_m_s
        if u >= 1.7:
            out.append((v / vt - 1.0) / TABLE_4_1_REL_TOL)
        else:
            out.append((v - vt) / TABLE_4_1_STALL_TOL_M_S)
    for name, fv, a1, a2, a3 in TABLE_5_3:
        if name == "major" and major_friction != "table_5_3":
            continue
        for w in speeds:
            ss = rig_steady_state(w, 10.0, fv, r)
            tab = float(_parabola(a1, a2, a3, np.array(ss.velocity_m_s))) / r.piston_area
            out.append((ss.delta_p_pa / tab - 1.0) / FRICTION_REL_SCALE)
    vmax = TABLE_4_2_FITTED_MAX_VOLTS if major_friction == "table_5_3" else 10.0
    for fv, dp in TABLE_4_2:
        if fv <= vmax:
            out.append((rig_steady_state(SPEED_900_RPM, 10.0, fv, r).delta_p_pa / dp - 1.0) / FRICTION_REL_SCALE)
    out.append(100.0 * _monotone_penalty(r))
    return np.array(out)


def fit_relative(
    rig: RigParams,
    major_friction: str = "table_4_2",
    stribeck: bool = True,
    verbose: bool = False,
    stribeck_velocity_max: float = 2e-2,
) -> RigParams:
    """Leakage valve, friction valve and seal friction fitted in relative terms.

    Residuals: Table 4-1 velocity errors relative to the table (scaled by 5 %) at every
    voltage >= 1.7 V and in mm/s at 1.65 V (near stall, where the velocity is 1.1 mm/s);
    relative pressure errors (scaled by 5 %) of Table 5-3 (normal and minor friction over the
    eight friction-experiment speeds) and of Table 4-2, plus a penalty that keeps the steady
    state unique at the most open leakage setting.  ``major_friction`` decides which table
    major friction (2.5 V) follows: ``"table_5_3"`` (its parabola, with Table 4-2 up to
    2.3 V) or ``"table_4_2"`` (every Table 4-2 voltage; Table 5-3 major is then reported,
    not fitted).  With ``stribeck`` the Stribeck peak (breakaway force ``seal_static`` and
    ``stribeck_velocity``, at most ``stribeck_velocity_max``) is fitted too.

    References
    ----------
    Thesis Tables 4-1, 4-2 and 5-3; eqs. 5-9 and 5-12.
    """
    from scipy.optimize import least_squares

    if major_friction not in MAJOR_FRICTION_CHOICES:
        raise ValueError(f"major_friction must be one of {MAJOR_FRICTION_CHOICES}, got {major_friction!r}")

    def make(z: NDArray[np.float64]) -> RigParams:
        return _joint_rig(rig, z)

    z0 = _joint_start(rig, min_peak_n=50.0)
    lo = [-30, 1.8, math.log(0.01), 0.5, math.log(1e-7), 2.4, 1.0, math.log(1e-16), 0.0, 200.0, 0.0, math.log(2e-4)]
    hi = [0, 4.0, math.log(1.0), 8.0, math.log(1e-4), 4.0, 8.0, math.log(1e-9), 1e4, 600.0, 1500.0,
          math.log(stribeck_velocity_max)]  # fmt: skip
    if not stribeck:
        z0[10], hi[10] = 0.0, 1e-9
    z0 = np.clip(z0, np.array(lo) + 1e-9, np.array(hi) - 1e-9)
    sol = least_squares(
        lambda z: _relative_residuals(make(z), major_friction),
        z0,
        bounds=(lo, hi),
        x_scale=[1, 0.1, 0.5, 0.5, 1, 0.1, 0.5, 1, 1000, 50, 50, 0.5],
    )
    if verbose:
        f = sol.fun
        print(f"relative fit ({major_friction}): Table 4-1 max {np.abs(f[:17]).max():.2f} tol units, "
              f"friction max {FRICTION_REL_SCALE * 100 * np.abs(f[17:-1]).max():.1f} %, penalty {f[-1]:.3g}")  # fmt: skip
    return make(sol.x)


def fit_all(rig: RigParams | None = None, verbose: bool = True, major_friction: str = "table_4_2") -> RigParams:
    """The static calibration: pump leakage (linear least squares on the Table 5-2 normal
    line), then the relative-error fit of the leakage valve, the friction valve and the seal
    friction with its Stribeck peak (:func:`fit_relative`).

    ``major_friction`` chooses the table major friction follows (default Table 4-2: with it
    the Table 5-5 steady-state gains of the major-friction conditions come out right, see
    ``docs/calibration.md``).  The dynamic constants (entrained air, friction-circuit
    compliance) are fitted by :mod:`ehafdd.calibration.dynamic`.
    """
    r = RigParams() if rig is None else rig
    r = fit_pump_leakage(r)
    return fit_relative(r, major_friction=major_friction, stribeck=True, verbose=verbose)


#: the RigParams fields the static fit (:func:`fit_all`) sets
STATIC_FITTED_FIELDS = (
    "pump_crossport_laminar", "pump_crossport_orifice", "leak_valve_gain", "leak_valve_crack_volts",
    "leak_valve_width_volts", "leak_valve_exponent", "friction_valve_area", "friction_valve_close_volts",
    "friction_valve_exponent", "friction_valve_laminar", "seal_viscous", "seal_coulomb", "seal_static",
    "stribeck_velocity",
)  # fmt: skip


def round_sig(x: float, sig: int = 4) -> float:
    """``x`` rounded to ``sig`` significant digits (0 and non-finite values unchanged)."""
    if x == 0 or not math.isfinite(x):
        return x
    return float(f"{x:.{sig - 1}e}")


def rounded(rig: RigParams, fields: Sequence[str] | None = None, sig: int = 4) -> RigParams:
    """Copy with ``fields`` (default: :data:`STATIC_FITTED_FIELDS`) rounded to ``sig`` significant digits."""
    names = STATIC_FITTED_FIELDS if fields is None else fields
    return rig.replace(**{n: round_sig(getattr(rig, n), sig) for n in names})


# --------------------------------------------------------------------------- report


def markdown_tables(rig: RigParams | None = None) -> str:
    """Residual tables of docs/calibration.md as Markdown."""
    rig = RigParams() if rig is None else rig
    lines = ["### Table 4-1 (leakage valve, 94.25 rad/s, friction valve 0 V)", "",
             "| leak V | v table [mm/s] | v rig [mm/s] | error [mm/s] | rel. error | leak % table | leak % rig "
             "| dP rig [MPa] |",
             "|---:|---:|---:|---:|---:|---:|---:|---:|"]  # fmt: skip
    for r in table_4_1_residuals(rig):
        lines.append(
            f"| {r['leak_volts']:g} | {r['velocity_table_m_s'] * 1e3:.1f} | {r['velocity_rig_m_s'] * 1e3:.2f} | "
            f"{r['error_m_s'] * 1e3:+.2f} | {100 * r['error_m_s'] / r['velocity_table_m_s']:+.1f} % | "
            f"{r['leak_percent_table']:.1f} | {r['leak_percent_rig']:.1f} | {r['delta_p_rig_pa'] / 1e6:.3f} |"
        )
    lines += ["", "### Table 4-2 (friction valve, 94.25 rad/s, leakage valve 10 V)", "",
              "| friction V | dP table [MPa] | dP rig [MPa] | rel. error | v rig [mm/s] | fitted |",
              "|---:|---:|---:|---:|---:|:---:|"]  # fmt: skip
    for r in table_4_2_residuals(rig):
        lines.append(
            f"| {r['friction_volts']:g} | {r['delta_p_table_pa'] / 1e6:.4f} | {r['delta_p_rig_pa'] / 1e6:.4f} | "
            f"{100 * r['rel_error']:+.1f} % | {r['velocity_rig_m_s'] * 1e3:.2f} | {'yes' if r['fitted'] else 'no'} |"
        )
    lines += ["", "### Table 5-3 (friction parabolas at the rig's steady velocity, 15.58 .. 109 rad/s)", "",
              "| friction | speed [rad/s] | v rig [mm/s] | dP rig [MPa] | dP Table 5-3 [MPa] | rel. error |",
              "|---|---:|---:|---:|---:|---:|"]  # fmt: skip
    for r in table_5_3_residuals(rig):
        lines.append(
            f"| {r['friction']} | {r['speed_rad_s']:.2f} | {r['velocity_rig_m_s'] * 1e3:.2f} | "
            f"{r['delta_p_rig_pa'] / 1e6:.4f} | {r['delta_p_table_5_3_pa'] / 1e6:.4f} | {100 * r['rel_error']:+.1f} % |"
        )
    lines += [
        "",
        "### Table 5-2 (leakage lines of the rig, eq. 5-10 fitted as in Section 5.2.1)",
        "",
        "| condition | leak V | Lt table | Lt rig | QL0 table | QL0 rig |",
        "|---|---:|---:|---:|---:|---:|",
    ]
    for name, volts, lt, q0 in TABLE_5_2:
        lr, qr = leakage_line_fit(rig, volts)
        lines.append(f"| {name} | {volts:g} | {lt:.3e} | {lr:.3e} | {q0:.3e} | {qr:.3e} |")
    lines += [
        "",
        "### Table 5-5 (steady-state gain over the Table 5-6 region, 0.5 V steps)",
        "",
        "| condition | region [V] | Table 5-5 [m/s/V] | rig, region [m/s/V] | rig, unsaturated [m/s/V] | rel. error "
        "| relief opens from [V] | max dP [MPa] |",
        "|---|---|---:|---:|---:|---:|---:|---:|",
    ]
    for g in table_5_5_residuals(rig):
        lo, hi = g["region_v"]
        sat = "-" if math.isnan(g["saturated_from_v"]) else f"{g['saturated_from_v']:g}"
        lines.append(
            f"| {g['condition']} | {lo:g}-{hi:g} | {g['gain_table']:.4f} | {g['gain_region']:.5f} | "
            f"{g['gain_unsaturated']:.5f} | {100 * g['rel_error_unsaturated']:+.1f} % | {sat} | "
            f"{g['max_delta_p_pa'] / 1e6:.2f} |"
        )
    return "\n".join(lines) + "\n"


def figures(folder: str, rig: RigParams | None = None) -> list[str]:
    """Fit-vs-table figures (PNG) into ``folder``, each with its relative error; returns the paths.

    ``calibration_table_4_1.png`` (velocity vs leakage valve), ``calibration_table_4_2.png``
    (dP vs friction valve, with the Table 5-3 points), ``calibration_table_5_3.png`` (dP vs
    velocity, three friction levels) and ``calibration_table_5_5.png`` (steady-state gains).
    """
    import os

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rig = RigParams() if rig is None else rig
    os.makedirs(folder, exist_ok=True)
    paths = []

    def save(fig: Any, name: str) -> None:
        path = os.path.join(folder, name)
        save_figure(fig, path, dpi=110)
        plt.close(fig)
        paths.append(path)

    def tol_band(a: Any, tol: float, x0: float, x1: float) -> None:
        a.axhspan(-100 * tol, 100 * tol, color="C2", alpha=0.12, lw=0)
        a.axhline(0.0, color="0.4", lw=0.8)
        a.set_xlim(x0, x1)

    # Table 4-1
    volts = np.linspace(1.6, 10.0, 300)
    v = [rig_steady_state(SPEED_900_RPM, u, 0.0, rig).velocity_m_s * 1e3 for u in volts]
    r41 = table_4_1_residuals(rig)
    tv = np.array([r["leak_volts"] for r in r41])
    rel = np.array([100 * r["error_m_s"] / r["velocity_table_m_s"] for r in r41])
    fig, ax = plt.subplots(2, 2, figsize=(11, 6), constrained_layout=True, height_ratios=[2.2, 1], sharex="col")
    for k, xlim in enumerate([(0, 10.2), (1.6, 2.6)]):
        a = ax[0, k]
        a.plot(volts, v, label="rig simulator")
        a.plot(tv, [r["velocity_table_m_s"] * 1e3 for r in r41], "o", label="Table 4-1")
        a.set_ylabel("steady velocity at 94.25 rad/s [mm/s]")
        a.grid(alpha=0.3)
        b = ax[1, k]
        tol_band(b, TABLE_4_1_REL_TOL, *xlim)
        m = tv >= 1.7
        b.plot(tv[m], rel[m], "o", color="C1")
        b.set_ylim(-12, 12)
        b.set_ylabel("rel. error [%] (band 5 %)")
        b.set_xlabel("leakage valve command [V]")
        b.grid(alpha=0.3)
    stall = r41[-1]
    ax[0, 1].annotate(
        f"1.65 V: {stall['velocity_rig_m_s'] * 1e3:.2f} vs {stall['velocity_table_m_s'] * 1e3:.1f} mm/s",
        (1.65, stall["velocity_rig_m_s"] * 1e3), xytext=(1.9, 3.0), arrowprops={"arrowstyle": "->"},
    )  # fmt: skip
    ax[0, 0].legend()
    save(fig, "calibration_table_4_1.png")
    # Table 4-2
    fvs = np.linspace(0.0, 2.75, 200)
    dp = [rig_steady_state(SPEED_900_RPM, 10.0, float(u), rig).delta_p_pa / 1e6 for u in fvs]
    r42 = table_4_2_residuals(rig)
    fig, ax = plt.subplots(2, 1, figsize=(6.5, 6), constrained_layout=True, height_ratios=[2.2, 1], sharex=True)
    a = ax[0]
    a.plot(fvs, dp, label="rig simulator")
    a.plot([r["friction_volts"] for r in r42], [r["delta_p_table_pa"] / 1e6 for r in r42], "o", label="Table 4-2")
    for _, fv, a1, a2, a3 in TABLE_5_3:
        s0 = rig_steady_state(SPEED_900_RPM, 10.0, fv, rig)
        a.plot(fv, float(_parabola(a1, a2, a3, np.array(s0.velocity_m_s))) / rig.piston_area / 1e6, "s",
               color="C3", label="Table 5-3 at the rig velocity" if fv == 0 else None)  # fmt: skip
    a.axhline(rig.relief_pressure / 1e6, ls="--", color="0.5", label="relief 3.447 MPa")
    a.set_ylabel("steady dP at 94.25 rad/s [MPa]")
    a.legend(fontsize=8)
    a.grid(alpha=0.3)
    b = ax[1]
    tol_band(b, 0.15, -0.05, 2.8)
    b.plot([r["friction_volts"] for r in r42], [100 * r["rel_error"] for r in r42], "o", color="C1")
    b.set_ylabel("rel. error [%] (band 15 %)")
    b.set_xlabel("friction valve command [V]")
    b.grid(alpha=0.3)
    save(fig, "calibration_table_4_2.png")
    # Table 5-3
    r53 = table_5_3_residuals(rig)
    fig, ax = plt.subplots(2, 1, figsize=(6.5, 6.5), constrained_layout=True, height_ratios=[2.2, 1])
    a = ax[0]
    for i, (name, fv, a1, a2, a3) in enumerate(TABLE_5_3):
        sss = [rig_steady_state(float(w), 10.0, fv, rig) for w in np.linspace(5, 115, 40)]
        vv = np.array([s.velocity_m_s for s in sss])
        a.plot(vv * 1e3, [s.delta_p_pa / 1e6 for s in sss], color=f"C{i}", label=f"rig, {name} ({fv:g} V)")
        vg = np.linspace(0.002, vv.max(), 50)
        a.plot(vg * 1e3, _parabola(a1, a2, a3, vg) / rig.piston_area / 1e6, "--", color=f"C{i}",
               label=f"Table 5-3 {name}")  # fmt: skip
        b = ax[1]
        rr = [r for r in r53 if r["friction"] == name]
        b.plot([r["speed_rad_s"] for r in rr], [100 * r["rel_error"] for r in rr], "o-", color=f"C{i}", label=name)
    a.axhline(rig.relief_pressure / 1e6, ls=":", color="0.5")
    a.set_xlabel("steady velocity [mm/s]")
    a.set_ylabel("steady dP [MPa]")
    a.legend(fontsize=8)
    a.grid(alpha=0.3)
    b = ax[1]
    tol_band(b, 0.10, 10, 115)
    b.axvline(42.0, color="0.5", ls=":")
    b.set_xlabel("pump speed [rad/s] (band 10 % from 42 rad/s up)")
    b.set_ylabel("rel. error [%]")
    b.legend(fontsize=8)
    b.grid(alpha=0.3)
    save(fig, "calibration_table_5_3.png")
    # Table 5-5
    r55 = table_5_5_residuals(rig)
    n = np.array([r["condition"] for r in r55])
    fig, ax = plt.subplots(2, 1, figsize=(6.5, 5.5), constrained_layout=True, height_ratios=[2, 1], sharex=True)
    a = ax[0]
    a.bar(n - 0.2, [1e3 * r["gain_table"] for r in r55], 0.4, label="Table 5-5")
    a.bar(n + 0.2, [1e3 * r["gain_unsaturated"] for r in r55], 0.4, label="rig (Table 5-6 region, relief closed)")
    a.set_ylabel("steady-state gain [mm/s/V]")
    a.legend(fontsize=8, loc="lower left")
    a.grid(alpha=0.3, axis="y")
    b = ax[1]
    tol_band(b, 0.10, 0.4, 9.6)
    b.plot(n, [100 * r["rel_error_unsaturated"] for r in r55], "o", color="C1")
    b.set_xticks(n)
    b.set_xlabel("condition (Table 4-3)")
    b.set_ylabel("rel. error [%] (band 10 %)")
    b.grid(alpha=0.3)
    save(fig, "calibration_table_5_5.png")
    return paths
