r"""Bank parameters identified on the plant over the speed range the benchmark uses.

The thesis identified leakage at one pump speed (94.25 rad/s, dP varied by the friction
valve, Section 5.2.1) and friction at 15.6-109 rad/s (Section 5.2.2).  A duty cycle
that dwells at 15-60 rad/s then runs the bank outside the range its leakage law was fitted
on.  :func:`plant_identified_params` fits the same laws (eq. 5-10 by
:func:`ehafdd.identify.fit_leakage`, eq. 5-13 by :func:`ehafdd.identify.fit_friction`)
to steady operating points of the plant over the whole benchmark speed range:

* leakage level l: the steady states at every speed of ``speeds_rad_s`` and every friction
  level (which spreads dP), valves at l's Table 4-3 setting;
* friction level f: the steady states at every speed with the leakage valve closed.

The steady points come from :func:`ehafdd.plant.rig_steady_state`, which is what
constant-speed runs on the rig settle to (the identification experiments of Chapter 5
without their noise).  Everything else of the parameter set is kept.

``leakage_law="orifice"`` fits the laminar + orifice law instead of eq. (5-10)
(:func:`ehafdd.identify.fit_orifice_leakage`, offset 0, the rig's orifice transition
pressure): the law of the plant's own leakage paths, which the bank then carries
(:class:`ehafdd.params.LeakageLevel`).
"""

from __future__ import annotations

import dataclasses
import warnings
from typing import Any

import numpy as np
import pandas as pd

from ..errors import IdentifiabilityWarning

__all__ = ["IDENTIFICATION_SPEEDS_RAD_S", "LEAKAGE_LAWS", "steady_points", "plant_identified_params"]

#: Leakage laws of the fit: eq. (5-10) (``linear``) or laminar + orifice (``orifice``).
LEAKAGE_LAWS = ("linear", "orifice")

#: Speeds of the identification (the benchmark's range, 15..150 rad/s).
IDENTIFICATION_SPEEDS_RAD_S = tuple(float(x) for x in np.linspace(15.0, 150.0, 10))


def steady_points(
    leak_volts: float, friction_volts: float, speeds_rad_s: Any = IDENTIFICATION_SPEEDS_RAD_S, rig: Any = None
) -> pd.DataFrame:
    """Steady points (``omega_cmd``, ``velocity_m_s``, ``delta_p_pa``) of the rig at the given valves."""
    from ..plant import rig_steady_state

    rows = []
    for w in speeds_rad_s:
        ss = rig_steady_state(float(w), leak_volts, friction_volts, rig=rig)
        rows.append({"omega_cmd": float(w), "velocity_m_s": ss.velocity_m_s, "delta_p_pa": ss.delta_p_pa})
    return pd.DataFrame(rows)


def _at_least_zero(value: float, level: str, symbol: str, unit: str) -> float:
    """``value``, or 0 with an :class:`~ehafdd.errors.IdentifiabilityWarning` when the fit is negative.

    A negative leakage coefficient or offset has no physical meaning (eq. 5-10 is a loss);
    the benchmark still needs a bank, so the value is set to its physical bound, and the
    warning names the level and the fitted value so that nothing is changed silently.
    """
    if value >= 0.0:
        return float(value)
    warnings.warn(
        f"plant-identified parameters: leakage level {level!r}: fitted {symbol} = {value:.4g} {unit} is negative "
        "(the line of eq. 5-10 does not fit the plant's steady points); set to 0",
        IdentifiabilityWarning,
        stacklevel=3,
    )
    return 0.0


def plant_identified_params(
    params: Any = None, speeds_rad_s: Any = IDENTIFICATION_SPEEDS_RAD_S, rig: Any = None, leakage_law: str = "linear"
) -> Any:
    """``params`` with every leakage and friction level re-fitted on the plant (module docstring).

    Parameters
    ----------
    params : EHAParams, optional
        Starting parameter set (default: the packaged thesis parameters).
    speeds_rad_s : sequence of float
        Pump speeds of the steady points [rad/s].
    rig : RigParams, optional
        The plant (default: the calibrated rig).
    leakage_law : {'linear', 'orifice'}
        Eq. (5-10) or the laminar + orifice law (:data:`LEAKAGE_LAWS`).

    Returns
    -------
    EHAParams
        Named ``<name>+plant-identified`` (``+plant-identified-orifice`` for the orifice law).

    References
    ----------
    Thesis eqs. (5-9), (5-10), (5-13).
    """
    from ..errors import ParameterError
    from ..identify import fit_friction, fit_leakage, fit_orifice_leakage
    from ..params import default_params
    from ..plant import RigParams

    if leakage_law not in LEAKAGE_LAWS:
        raise ParameterError(f"leakage_law must be one of {', '.join(LEAKAGE_LAWS)}, got {leakage_law!r}")
    p = default_params() if params is None else params
    act = p.actuator
    fric_volts = sorted({lvl.valve_volts for lvl in p.friction.values()})
    normal_leak = max(lvl.valve_volts for lvl in p.leakage.values())
    pt = (RigParams() if rig is None else rig).orifice_transition_pa
    leak = {}
    for name, lvl in p.leakage.items():
        pts = pd.concat([steady_points(lvl.valve_volts, fv, speeds_rad_s, rig) for fv in fric_volts], ignore_index=True)
        if leakage_law == "orifice":
            of = fit_orifice_leakage(pts, act, transition_pa=pt, level=name)
            leak[name] = dataclasses.replace(
                lvl, coefficient=_at_least_zero(of.coefficient, name, "Lt", "m^3/(s Pa)"), offset=0.0,
                orifice_coefficient=_at_least_zero(of.orifice_coefficient, name, "Ko", "m^3/(s Pa^0.5)"),
                orifice_transition=float(pt),
            )  # fmt: skip
            continue
        fit = fit_leakage(pts, act, level=name)
        leak[name] = dataclasses.replace(
            lvl, coefficient=_at_least_zero(fit.coefficient, name, "Lt", "m^3/(s Pa)"),
            offset=_at_least_zero(fit.offset, name, "QL0", "m^3/s"),
        )  # fmt: skip
    fric = {}
    for name, lvl in p.friction.items():
        ff = fit_friction(steady_points(normal_leak, lvl.valve_volts, speeds_rad_s, rig), act, level=name)
        fric[name] = dataclasses.replace(lvl, a1=ff.a1, a2=ff.a2, a3=ff.a3)
    conds = tuple(dataclasses.replace(c, leakage=leak[c.leakage.name], friction=fric[c.friction.name])
                  for c in p.conditions)  # fmt: skip
    suffix = "+plant-identified" + ("-orifice" if leakage_law == "orifice" else "")
    return dataclasses.replace(p, leakage=leak, friction=fric, conditions=conds, name=f"{p.name}{suffix}")
