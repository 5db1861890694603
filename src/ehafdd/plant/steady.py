"""Steady state of the rig simulator at constant pump speed and valve settings."""

from __future__ import annotations

from dataclasses import asdict, dataclass

from scipy.optimize import brentq

from ._kernel import (
    check_flow,
    crossport_flow,
    external_leak_flow,
    friction_force,
    leak_flow,
    motor_command,
    relief_flow,
)
from .rig import RigParams

__all__ = ["RigSteadyState", "rig_steady_state"]


@dataclass(frozen=True)
class RigSteadyState:
    """Steady operating point of the rig (every flow in m^3/s, from port a to port b).

    Attributes
    ----------
    speed_rad_s, motor_speed_rad_s : float
        Commanded and actual (clipped to +-3000 RPM) pump speed.
    leak_volts, friction_volts : float
    velocity_m_s, delta_p_pa, p_a_pa, p_b_pa : float
    pump_flow_m3_s : float
        Ideal pump flow Dp omega_m.
    piston_flow_m3_s : float
        A v.
    crossport_flow_m3_s, leak_valve_flow_m3_s, relief_flow_m3_s : float
    case_drain_net_m3_s : float
        Case drain out of chamber a minus make-up flow into it (plus its external leak, if any).
    friction_force_n : float
    mass_balance_residual : float
        (pump flow - piston flow - all leak flows of chamber a) / pump flow.
    """

    speed_rad_s: float
    motor_speed_rad_s: float
    leak_volts: float
    friction_volts: float
    velocity_m_s: float
    delta_p_pa: float
    p_a_pa: float
    p_b_pa: float
    pump_flow_m3_s: float
    piston_flow_m3_s: float
    crossport_flow_m3_s: float
    leak_valve_flow_m3_s: float
    relief_flow_m3_s: float
    case_drain_net_m3_s: float
    friction_force_n: float
    mass_balance_residual: float

    def to_dict(self) -> dict[str, float]:
        """Plain dict for JSON output."""
        return asdict(self)


def _pb_floor(
    dp: float,
    p,  # noqa: ANN001
    rig: RigParams,
    leak_a: tuple[float, float] = (0.0, 0.0),
    leak_b: tuple[float, float] = (0.0, 0.0),
) -> float:
    """Low-side pressure where case drain, external leaks and make-up flows of both chambers balance."""
    cep, pr = rig.case_drain, rig.accumulator_pressure

    def g(pb: float) -> float:
        pa = pb + dp
        r = -cep * (pa - pr) - cep * (pb - pr) + check_flow(pa, p) + check_flow(pb, p)
        if leak_a[0] or leak_a[1]:
            r -= external_leak_flow(pa, leak_a[0], leak_a[1], p)
        if leak_b[0] or leak_b[1]:
            r -= external_leak_flow(pb, leak_b[0], leak_b[1], p)
        return r

    lo, hi = pr - abs(dp) - 1e7, pr + abs(dp) + 1e7
    return brentq(g, lo, hi, xtol=1e-9, rtol=1e-15, maxiter=500)


def rig_steady_state(
    speed_rad_s: float,
    leak_volts: float = 10.0,
    friction_volts: float = 0.0,
    rig: RigParams | None = None,
    *,
    load_n: float = 0.0,
    leak_a: tuple[float, float] = (0.0, 0.0),
    leak_b: tuple[float, float] = (0.0, 0.0),
) -> RigSteadyState:
    """Steady velocity and pressures of the rig at a constant pump-speed command.

    Solves the force balance A dP = F_f(v) - F_load, the make-up balance of the two
    chambers (which fixes the low side at the 40 psi floor) and the flow balance of
    chamber a, ``Dp omega = A v + Q_xp + Q_L + Q_rv + (case drain - make-up) + Q_ext,a``,
    by nested bracketing (both residuals are monotone), to round-off.  ``load_n`` and the
    external leaks are the steady forms of the ``[[disturbance]]`` inputs of the simulator
    (:mod:`ehafdd.scenarios.disturbances`); all zero: the undisturbed rig.

    Parameters
    ----------
    speed_rad_s : float
        Pump-speed command [rad/s] (clipped to +-3000 RPM like the drive).
    leak_volts, friction_volts : float
        Valve commands [V] (leakage 10 V = closed; friction 0 V = open).
    rig : RigParams, optional
        Rig constants (default: the calibrated rig).
    load_n : float
        External force on the piston [N], positive in +x.
    leak_a, leak_b : tuple of float
        (laminar [m^3/(s Pa)], orifice [m^3/(s Pa^0.5)]) conductances of an external leak
        from chamber a / b to the accumulator circuit.

    Examples
    --------
    >>> ss = rig_steady_state(94.25, 10.0, 0.0)
    >>> round(ss.velocity_m_s * 1e3)  # Table 4-1: 31.7 mm/s
    32
    """
    rig = RigParams() if rig is None else rig
    p = rig.vector()
    wm = motor_command(float(speed_rad_s), p)
    A = rig.piston_area
    q_pump = rig.pump_displacement * wm
    pr, cep = rig.accumulator_pressure, rig.case_drain

    def parts(v: float) -> tuple[float, ...]:
        ff = friction_force(v, friction_volts, p)
        dp = (ff - load_n) / A if load_n else ff / A
        pb = _pb_floor(dp, p, rig, leak_a, leak_b)
        pa = pb + dp
        qx = crossport_flow(dp, p)
        ql = leak_flow(dp, leak_volts, p)
        qr = relief_flow(dp, p)
        qcd = cep * (pa - pr) - check_flow(pa, p)
        if leak_a[0] or leak_a[1]:
            qcd += external_leak_flow(pa, leak_a[0], leak_a[1], p)
        return ff, dp, pa, pb, qx, ql, qr, qcd

    def resid(v: float) -> float:
        _, _, _, _, qx, ql, qr, qcd = parts(v)
        return q_pump - A * v - qx - ql - qr - qcd

    vmax = 1.5 * abs(q_pump) / A + 1e-6
    v = brentq(resid, -vmax, vmax, xtol=1e-16, rtol=1e-15, maxiter=500)
    ff, dp, pa, pb, qx, ql, qr, qcd = parts(v)
    res = q_pump - A * v - qx - ql - qr - qcd
    return RigSteadyState(
        speed_rad_s=float(speed_rad_s),
        motor_speed_rad_s=float(wm),
        leak_volts=float(leak_volts),
        friction_volts=float(friction_volts),
        velocity_m_s=float(v),
        delta_p_pa=float(dp),
        p_a_pa=float(pa),
        p_b_pa=float(pb),
        pump_flow_m3_s=float(q_pump),
        piston_flow_m3_s=float(A * v),
        crossport_flow_m3_s=float(qx),
        leak_valve_flow_m3_s=float(ql),
        relief_flow_m3_s=float(qr),
        case_drain_net_m3_s=float(qcd),
        friction_force_n=float(ff),
        mass_balance_residual=float(res / q_pump) if q_pump != 0 else float(res),
    )
