"""Steady state of the rig simulator at constant pump speed and valve settings."""

from __future__ import annotations

from dataclasses import asdict, dataclass

from scipy.optimize import brentq

from ._kernel import (
    check_flow,
    crossport_flow,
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
        Case drain out of chamber a minus make-up flow into it.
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


def _pb_floor(dp: float, p, rig: RigParams) -> float:  # noqa: ANN001
    """Low-side pressure where case drain and make-up flows of both chambers balance."""
    cep, pr = rig.case_drain, rig.accumulator_pressure

    def g(pb: float) -> float:
        pa = pb + dp
        return -cep * (pa - pr) - cep * (pb - pr) + check_flow(pa, p) + check_flow(pb, p)

    lo, hi = pr - abs(dp) - 1e7, pr + abs(dp) + 1e7
    return brentq(g, lo, hi, xtol=1e-9, rtol=1e-15, maxiter=500)


def rig_steady_state(
    speed_rad_s: float,
    leak_volts: float = 10.0,
    friction_volts: float = 0.0,
    rig: RigParams | None = None,
) -> RigSteadyState:
    """Steady velocity and pressures of the rig at a constant pump-speed command.

    Solves the force balance A dP = F_f(v), the make-up balance of the two chambers
    (which fixes the low side at the 40 psi floor) and the flow balance of chamber a,
    ``Dp omega = A v + Q_xp + Q_L + Q_rv + (case drain - make-up)``, by nested bracketing
    (both residuals are monotone), to round-off.

    Parameters
    ----------
    speed_rad_s : float
        Pump-speed command [rad/s] (clipped to +-3000 RPM like the drive).
    leak_volts, friction_volts : float
        Valve commands [V] (leakage 10 V = closed; friction 0 V = open).
    rig : RigParams, optional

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
        dp = ff / A
        pb = _pb_floor(dp, p, rig)
        pa = pb + dp
        qx = crossport_flow(dp, p)
        ql = leak_flow(dp, leak_volts, p)
        qr = relief_flow(dp, p)
        qcd = cep * (pa - pr) - check_flow(pa, p)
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
