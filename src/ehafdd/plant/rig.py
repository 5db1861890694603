r"""Rig constants (:class:`RigParams`), the valve laws, and the rig steady state.

Physics of the rig simulator (continuous time; see ``docs/calibration.md``)
--------------------------------------------------------------------------
State :math:`y = [x, v, P_a, P_b, \omega_m, \dot\omega_m]`.

Motor speed loop (Siemens drive with its PI loop, Section 4.2; about 20 Hz bandwidth,
Section 5.3.2) as a second-order lag of the clipped command
(:math:`\pm 10` V = :math:`\pm 3000` RPM):

.. math:: \ddot\omega_m = \omega_n^2(\omega_c - \omega_m) - 2\zeta\omega_n\dot\omega_m

Gear pump (eqs. 5-1, 5-2) with displacement :math:`D_p`, cross-port leakage (laminar
:math:`\xi\Delta P` plus a gap-orifice part :math:`K_g\,\mathrm{sq}(\Delta P)`) and case
drain :math:`C_{ep}(P_i - P_r)` of each port into the accumulator circuit at
:math:`P_r` = 40 psi; the check valves feed make-up flow
:math:`K_{cv}\,\mathrm{pos}(P_r - P_i)` back, which keeps each side at or above the floor.
Chambers (one consistent volume definition, errata B4):

.. math::

    \dot P_a = \frac{\beta}{V_0 + A x}\big(D_p\omega_m - Q_{xp} - Q_{cd,a} + Q_{cv,a} - A v - Q_L - Q_{rv}\big)

    \dot P_b = \frac{\beta}{V_0 - A x}\big(-D_p\omega_m + Q_{xp} - Q_{cd,b} + Q_{cv,b} + A v + Q_L + Q_{rv}\big)

Leakage needle valve between the chambers (HydraForce SP08-25, 10 V closed), orifice law
(eq. 5-9) with a laminar transition:
:math:`Q_L = C_d A_L(V)\sqrt{2/\rho}\,\mathrm{sq}(\Delta P)`,
:math:`A_L(V) = a_L\,[w_L \ln(1 + e^{(V_{c,L} - V)/w_L})]^{p_L}`.
Relief valve (bidirectional, 500 psi = 3.447 MPa differential):
:math:`Q_{rv} = K_{rv}[\mathrm{pos}(\Delta P - P_{rel}) - \mathrm{pos}(-\Delta P - P_{rel})]`.

Chamber modulus with entrained air (:func:`ehafdd.plant._kernel.effective_bulk_modulus`):
:math:`1/\beta(P) = (1/\beta_l + r/(n P_{abs}))/(1 + r)`,
:math:`r = \alpha (P_{ref}/P_{abs})^{1/n}`.

Piston: :math:`M\dot v = A\Delta P - F_f + F_{stop}` (end stops: spring-damper beyond
:math:`\pm` stroke/2), with seal friction
:math:`c_s v + F_c\tanh(v/v_s) + (F_s - F_c)e^{-(v/v_{st})^2}\tanh(v/v_s)` plus the
friction cylinder: the auxiliary cylinder (area :math:`A_x`) pushes its fluid
:math:`Q_x = A_x v` through the friction valve (orifice :math:`K_o = C_d A_F(V)\sqrt{2/\rho}`
in parallel with a laminar path :math:`K_l`), an incompressible closed circuit, so
:math:`\Delta P_x` solves :math:`K_l \Delta P_x + K_o\sqrt{\Delta P_x} = |Q_x|` in closed form
and the force is :math:`A_x \Delta P_x\,\mathrm{sgn}(v)`; with a compressible friction
circuit (``aux_bulk_modulus`` > 0) :math:`\Delta P_x` is a state,
:math:`\dot{\Delta P_x} = (2\beta_x/V_x)(A_x v - Q_{valve}(\Delta P_x))`, and the force lags
the velocity;
:math:`A_F(V) = A_{F0}\,[\mathrm{pos}(1 - (V/V_{c,F})^{p_F}) + g_{min}]`.

Here :math:`\mathrm{sq}(p) = p/(p^2 + p_t^2)^{1/4}` (square root law with a laminar region
below :math:`p_t`) and :math:`\mathrm{pos}(u) = (u + \sqrt{u^2 + w^2})/2` (smooth ramp).

Nothing of eq. (6-4) is used: offsets and dead-zones of the lumped model emerge from the
square-root laws, the floor, the Coulomb friction and the motor loop.
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..errors import ParameterError
from ..params import (
    CALIBRATED_RIG_STROKE_M,
    RIG_CONSTANT_NAMES,
    ActuatorParams,
    EHAParams,
    default_params,
    suggest,
)
from ._kernel import crossport_flow, friction_area, friction_force, leak_area, leak_flow

__all__ = [
    "RigParams",
    "GEOMETRY_FIELDS",
    "CALIBRATED_MODEL_BULK_MODULUS_PA",
    "rig_from_params",
    "check_rig_matches",
    "load_rig_params",
    "rig_params_from_dict",
    "rig_params_to_toml",
    "PSI",
    "RPM",
]

PSI = 6894.757293168  # Pa
RPM = 2.0 * math.pi / 60.0  # rad/s


@dataclass(frozen=True)
class RigParams:
    """Constants of the rig simulator (SI units).  Defaults are the calibrated values.

    Geometry and mass are those of Tables 5-1/6-1.  The static constants (pump leakage,
    both valve laws, seal friction with its Stribeck peak) are fitted to Tables 4-1, 4-2,
    5-2 and 5-3 in relative terms, major friction on Table 4-2 (chosen by the Table 5-5
    gains); the chamber modulus is that of the oil in solid tubing (1.5e9 Pa) softened by
    entrained air, whose amount (0.246 % at atmospheric pressure) is fitted so that the
    thesis' own Section 5.2.4 procedure applied to the rig returns its 2.07e8 Pa; the
    friction-circuit compliance and the 25 Hz motor loop are fitted to the Table 5-8
    bandwidths.  The stroke (1.35 m) is the largest the chamber volume V0 allows with the
    5 % dead volume the chamber model keeps; the thesis does not state it
    (:mod:`ehafdd.calibration`, ``docs/calibration.md``).

    Parameters
    ----------
    pump_displacement : float
        Dp [m^3/rad] (Table 6-1).
    piston_area : float
        A [m^2].
    chamber_volume : float
        V0 [m^3], each chamber at mid stroke (pipe included).
    mass : float
        M [kg].
    bulk_modulus : float
        Per-chamber effective bulk modulus [Pa] (oil, hoses and entrained air together).
    oil_density : float
        rho [kg/m^3].
    discharge_coefficient : float
        Cd of both throttling valves.
    orifice_transition_pa : float
        p_t of the square-root law (laminar below) [Pa].
    motor_max_speed : float
        Speed at +-10 V command [rad/s] (3000 RPM).
    motor_bandwidth_hz, motor_damping : float
        Natural frequency [Hz] and damping ratio of the speed loop.
    pump_crossport_laminar : float
        xi [m^3/(s Pa)].
    pump_crossport_orifice : float
        K_g [m^3/(s Pa^0.5)].
    case_drain : float
        C_ep [m^3/(s Pa)] of each port.
    accumulator_pressure : float
        P_r [Pa] (40 psi).
    check_valve_conductance, check_valve_smoothing_pa : float
        K_cv [m^3/(s Pa)] and width of the smooth ramp [Pa].
    relief_pressure : float
        Differential cracking pressure [Pa] (500 psi).
    relief_conductance, relief_smoothing_pa : float
        K_rv [m^3/(s Pa)] and width [Pa].
    leak_valve_gain, leak_valve_crack_volts, leak_valve_width_volts, leak_valve_exponent : float
        a_L [m^2/V^p], V_c,L [V], w_L [V], p_L of the needle-valve area law.
    friction_valve_area, friction_valve_close_volts, friction_valve_exponent : float
        A_F0 [m^2], V_c,F [V], p_F of the friction-valve area law.
    friction_valve_min_fraction, friction_valve_smoothing : float
        g_min (area left when "closed") and width of the smooth closing.
    friction_valve_laminar : float
        K_l [m^3/(s Pa)] laminar path across the friction valve.
    aux_piston_area : float
        A_x of the friction cylinder [m^2].
    seal_viscous : float
        c_s [N s/m].
    seal_coulomb, seal_static : float
        F_c, F_s [N] (Stribeck peak; F_s = F_c disables it).
    stribeck_velocity, coulomb_velocity : float
        v_st and the tanh smoothing v_s [m/s].
    air_fraction : float
        Free (entrained) air per unit liquid volume at ``air_reference_pressure``; 0 = none.
        The chamber modulus is then pressure dependent (:func:`effective_bulk_modulus`).
    air_reference_pressure : float
        Absolute pressure at which ``air_fraction`` is given [Pa].
    air_polytropic_index : float
        Polytropic index n of the air (1 isothermal, 1.4 adiabatic).
    aux_chamber_volume : float
        Oil volume of each side of the friction (auxiliary) cylinder circuit [m^3].
    aux_bulk_modulus : float
        Effective bulk modulus of the friction circuit [Pa]; 0 = incompressible (the friction
        force follows the velocity algebraically).
    stroke : float
        Total piston stroke [m] (end stops at +-stroke/2 about mid-stroke); 0 = no end stops.
    end_stop_stiffness, end_stop_damping : float
        Contact stiffness [N/m] and damping [N s/m] of the end stops.
    """

    pump_displacement: float = 5.57e-7
    piston_area: float = 1.52e-3
    chamber_volume: float = 1.08e-3
    mass: float = 7.38
    bulk_modulus: float = 1500000000.0
    oil_density: float = 870.0
    discharge_coefficient: float = 0.7
    orifice_transition_pa: float = 5.0e3
    motor_max_speed: float = 3000.0 * RPM
    motor_bandwidth_hz: float = 25.0
    motor_damping: float = 0.7
    pump_crossport_laminar: float = 1.581e-12
    pump_crossport_orifice: float = 4.729e-9
    case_drain: float = 1.0e-12
    accumulator_pressure: float = 40.0 * PSI
    check_valve_conductance: float = 1.0e-8
    check_valve_smoothing_pa: float = 200.0
    relief_pressure: float = 500.0 * PSI
    relief_conductance: float = 1.0e-8
    relief_smoothing_pa: float = 2.0e3
    leak_valve_gain: float = 8.857e-07
    leak_valve_crack_volts: float = 3.026
    leak_valve_width_volts: float = 0.06752
    leak_valve_exponent: float = 3.089
    friction_valve_area: float = 9.364e-06
    friction_valve_close_volts: float = 2.701
    friction_valve_exponent: float = 1.0
    friction_valve_min_fraction: float = 0.02
    friction_valve_smoothing: float = 0.02
    friction_valve_laminar: float = 1.554e-11
    aux_piston_area: float = 1.52e-3
    seal_viscous: float = 3925.0
    seal_coulomb: float = 397.3
    seal_static: float = 531.2
    stribeck_velocity: float = 0.003734
    coulomb_velocity: float = 1.0e-4
    air_fraction: float = 0.00246
    air_reference_pressure: float = 101325.0
    air_polytropic_index: float = 1.4
    aux_chamber_volume: float = 1.08e-3
    aux_bulk_modulus: float = 150000000.0
    stroke: float = CALIBRATED_RIG_STROKE_M
    end_stop_stiffness: float = 1.0e8
    end_stop_damping: float = 1.0e5

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
                raise ParameterError(f"rig.{f.name}: must be a finite number, got {v!r}")
            if v < 0:
                raise ParameterError(f"rig.{f.name}: must be >= 0, got {v!r}")
        for name in ("piston_area", "chamber_volume", "mass", "bulk_modulus", "oil_density",
                     "discharge_coefficient", "motor_max_speed", "motor_bandwidth_hz", "motor_damping",
                     "coulomb_velocity", "stribeck_velocity", "leak_valve_width_volts",
                     "friction_valve_close_volts", "friction_valve_smoothing", "orifice_transition_pa",
                     "check_valve_smoothing_pa", "relief_smoothing_pa", "relief_pressure",
                     "air_reference_pressure", "air_polytropic_index", "aux_chamber_volume"):  # fmt: skip
            if getattr(self, name) <= 0:
                raise ParameterError(f"rig.{name}: must be > 0, got {getattr(self, name)!r}")

    # ---------------------------------------------------------------- packing

    def vector(self) -> NDArray[np.float64]:
        """The fields as a float64 vector in declaration order (for the compiled kernel)."""
        return np.array([float(getattr(self, f.name)) for f in dataclasses.fields(self)])

    def replace(self, **changes: Any) -> RigParams:
        """Copy with fields replaced."""
        return dataclasses.replace(self, **changes)

    def to_dict(self) -> dict[str, float]:
        """Plain dict of the fields."""
        return dataclasses.asdict(self)

    # ---------------------------------------------------------------- valve laws

    def leak_area_m2(self, volts: NDArray[np.float64] | float) -> NDArray[np.float64]:
        """Open area A_L(V) of the leakage needle valve [m^2]."""
        return np.vectorize(lambda u: leak_area(float(u), self.vector()))(np.asarray(volts, dtype=float))

    def friction_area_m2(self, volts: NDArray[np.float64] | float) -> NDArray[np.float64]:
        """Open area A_F(V) of the friction throttling valve [m^2]."""
        return np.vectorize(lambda u: friction_area(float(u), self.vector()))(np.asarray(volts, dtype=float))

    def friction_force(self, velocity: NDArray[np.float64] | float, friction_volts: float) -> NDArray[np.float64]:
        """Total friction force F_f(v) on the piston [N] (seals plus friction cylinder)."""
        p = self.vector()
        return np.vectorize(lambda u: friction_force(float(u), float(friction_volts), p))(
            np.asarray(velocity, dtype=float)
        )

    def leak_valve_flow(self, delta_p_pa: NDArray[np.float64] | float, leak_volts: float) -> NDArray[np.float64]:
        """Flow through the leakage needle valve from chamber a to b [m^3/s]."""
        p = self.vector()
        return np.vectorize(lambda u: leak_flow(float(u), float(leak_volts), p))(np.asarray(delta_p_pa, dtype=float))

    def pump_leakage_flow(self, delta_p_pa: NDArray[np.float64] | float) -> NDArray[np.float64]:
        """Pump cross-port leakage from port a to b [m^3/s] (case drain excluded)."""
        p = self.vector()
        return np.vectorize(lambda u: crossport_flow(float(u), p))(np.asarray(delta_p_pa, dtype=float))


FIELD_NAMES = tuple(f.name for f in dataclasses.fields(RigParams))
#: index of each field in :meth:`RigParams.vector`
IDX = {n: i for i, n in enumerate(FIELD_NAMES)}
if FIELD_NAMES != RIG_CONSTANT_NAMES:  # pragma: no cover - a structural change must update both
    raise ImportError("ehafdd.plant.rig: RigParams fields changed; update ehafdd.params.RIG_CONSTANT_NAMES")

#: RigParams fields that describe the actuator itself, with the ActuatorParams field they come
#: from: the rig never holds its own copy of the geometry (see :func:`rig_from_params`).
GEOMETRY_FIELDS = {
    "pump_displacement": "pump_displacement",
    "piston_area": "piston_area",
    "chamber_volume": "chamber_volume",
    "mass": "mass",
}
#: The filter-model (eq. 6-4) bulk modulus that the default per-chamber rig modulus
#: ``RigParams().bulk_modulus`` was calibrated against (Section 5.2.4 estimate) [Pa].
CALIBRATED_MODEL_BULK_MODULUS_PA = 2.07e8


def rig_from_params(
    params: EHAParams | ActuatorParams | None = None,
    base: RigParams | None = None,
    overrides: Mapping[str, Any] | None = None,
    source: str = "<rig>",
) -> RigParams:
    r"""The rig simulator's constants for the actuator described by ``params`` (the one derivation).

    The plant and the filters read one actuator description: the rig takes its geometry
    (:data:`GEOMETRY_FIELDS`: Dp, A, V0, M) from ``params.actuator``; its extra constants
    (valve laws, pump leakage, seals, the per-chamber effective bulk modulus, ...) come from
    ``base`` (default: the calibrated :class:`RigParams`), then from the ``[rig]`` table of
    the parameter file (``params.rig``), then from ``overrides``.

    The rig's chamber stiffness (per-chamber liquid modulus with entrained air) is a different
    quantity from the filter model's equivalent bulk modulus (the rig has the Coulomb pressure
    swing at reversals that eq. 5-20 lacks).  Unless the ``[rig]`` table or ``overrides`` set
    them, the rig's chamber compliance scales with the actuator's modulus: with
    :math:`k = \beta / \beta_{cal}`,

    .. math:: \beta_{l} \to k\,\beta_{l}, \qquad \alpha_{air} \to \alpha_{air} / k

    which scales the effective chamber modulus by k (exactly without air, to O(alpha) with
    it); :math:`\beta_{cal}` = :data:`CALIBRATED_MODEL_BULK_MODULUS_PA` is the model value the
    calibrated rig corresponds to (for it k = 1 and nothing changes).  Measured: the Section
    5.2.4 EKF run on the rig returns 1.43e8 Pa for a model beta of 1.5e8 (-4.4 %), 2.06e8 for
    2.07e8 (-0.3 %) and 3.02e8 for 3.0e8 (+0.6 %) (mean of three noise seeds).  Where a model
    value must be reproduced exactly, fit ``[rig] bulk_modulus`` with
    :func:`ehafdd.calibration.transients.fit_bulk_modulus`.

    Parameters
    ----------
    params : EHAParams or ActuatorParams, optional
        The actuator (default: the thesis parameters).
    base : RigParams, optional
        Rig constants to start from (default ``RigParams()``, the calibrated values); its
        geometry is replaced by the actuator's.
    overrides : mapping of str to float, optional
        Further rig constants (e.g. a scenario's ``[rig]`` table); geometry fields are
        refused unless they equal the actuator's.
    source : str
        Name used in error messages.

    Returns
    -------
    RigParams

    Raises
    ------
    ParameterError
        Unknown field (with a did-you-mean), a value out of range, or a geometry override
        that contradicts the actuator.

    Examples
    --------
    >>> from ehafdd.params import default_params
    >>> rig_from_params(default_params()) == RigParams()
    True
    >>> p = default_params()
    >>> big = p.replace(actuator=p.actuator.replace(piston_area=2e-3))
    >>> rig_from_params(big).piston_area
    0.002
    """
    pars = default_params() if params is None else params
    act = pars if isinstance(pars, ActuatorParams) else pars.actuator
    file_rig: Mapping[str, Any] = {} if isinstance(pars, ActuatorParams) else pars.rig
    rig = RigParams() if base is None else base
    changes: dict[str, float] = {f: float(getattr(act, a)) for f, a in GEOMETRY_FIELDS.items()}
    if act.bulk_modulus != CALIBRATED_MODEL_BULK_MODULUS_PA:
        # scale the chamber compliance (liquid and entrained air) by the model's ratio
        ratio = act.bulk_modulus / CALIBRATED_MODEL_BULK_MODULUS_PA
        changes["bulk_modulus"] = rig.bulk_modulus * ratio
        if rig.air_fraction > 0:
            changes["air_fraction"] = rig.air_fraction / ratio
    for where, table in (("params [rig]", file_rig), (source, overrides or {})):
        for k, v in table.items():
            if k not in IDX:
                raise ParameterError(f"{where}: rig.{k}: unknown key{suggest(k, FIELD_NAMES)}")
            if isinstance(v, bool) or not isinstance(v, int | float):
                raise ParameterError(f"{where}: rig.{k}: must be a number, got {v!r}")
            if k in GEOMETRY_FIELDS and float(v) != changes[k]:
                raise ParameterError(
                    f"{where}: rig.{k} = {float(v)!r} contradicts actuator.{GEOMETRY_FIELDS[k]} = {changes[k]!r}; "
                    "the rig takes its geometry from the actuator: change the actuator instead"
                )
            changes[k] = float(v)
    try:
        return dataclasses.replace(rig, **changes)
    except ParameterError as exc:
        raise ParameterError(f"{source}: {exc}") from None


def check_rig_matches(rig: RigParams, params: EHAParams | ActuatorParams) -> None:
    """Refuse a rig whose geometry differs from the actuator's (one actuator description).

    Parameters
    ----------
    rig : RigParams
    params : EHAParams or ActuatorParams

    Raises
    ------
    ParameterError
        Naming every differing field and both values, with the fix.
    """
    act = params if isinstance(params, ActuatorParams) else params.actuator
    bad = [
        f"rig.{f} = {getattr(rig, f)!r} vs actuator.{a} = {getattr(act, a)!r}"
        for f, a in GEOMETRY_FIELDS.items()
        if float(getattr(rig, f)) != float(getattr(act, a))
    ]
    if bad:
        raise ParameterError(
            "the rig and the parameters describe different actuators ("
            + "; ".join(bad)
            + "): build the rig with ehafdd.plant.rig_from_params(params, ...) or pass matching parameters"
        )


def rig_params_from_dict(data: Mapping[str, Any], source: str = "<dict>", base: RigParams | None = None) -> RigParams:
    """RigParams from a ``[rig]`` mapping; unknown keys are rejected (message names the key).

    Parameters
    ----------
    data : mapping of str to float
        Fields of :class:`RigParams` to change.
    source : str
        Name used in error messages.
    base : RigParams, optional
        The constants to change (default ``RigParams()``).
    """
    base = RigParams() if base is None else base
    changes: dict[str, float] = {}
    for k, v in data.items():
        if k not in IDX:
            raise ParameterError(f"{source}: rig.{k}: unknown key{suggest(k, FIELD_NAMES)}")
        if isinstance(v, bool) or not isinstance(v, int | float):
            raise ParameterError(f"{source}: rig.{k}: must be a number, got {v!r}")
        changes[k] = float(v)
    try:
        return dataclasses.replace(base, **changes)
    except ParameterError as exc:
        raise ParameterError(f"{source}: {exc}") from None


def load_rig_params(path: str | Path | None = None, params: EHAParams | None = None) -> RigParams:
    """Rig constants for ``params`` with the ``[rig]`` table of a TOML file applied.

    Parameters
    ----------
    path : str or Path, optional
        TOML file with an optional ``[rig]`` table (None: no table).
    params : EHAParams, optional
        The actuator whose geometry the rig takes (:func:`rig_from_params`); default the
        thesis parameters.
    """
    if path is None:
        return rig_from_params(params)
    p = Path(path)
    try:
        data = tomllib.loads(p.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise ParameterError(f"{p}: file not found") from None
    except tomllib.TOMLDecodeError as exc:
        raise ParameterError(f"{p}: invalid TOML: {exc}") from None
    rig = data.get("rig", {})
    if not isinstance(rig, Mapping):
        raise ParameterError(f"{p}: rig: must be a table")
    return rig_from_params(params, overrides=rig, source=str(p))


def rig_params_to_toml(params: RigParams) -> str:
    """A ``[rig]`` TOML table holding every field (round-trips through :func:`load_rig_params`)."""
    lines = ["[rig]"]
    for k, v in params.to_dict().items():
        lines.append(f"{k} = {v!r}")
    return "\n".join(lines) + "\n"
