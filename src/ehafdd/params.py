"""Parameter library: EHA constants, the nine conditions and the filter settings.

All values live in one TOML file (the packaged default is ``data/thesis.toml``,
holding Tables 6-1..6-4 and the Section 6 filter settings).  :func:`load_params`
parses such a file into frozen dataclasses and validates it once, at the
boundary; a bad file raises :class:`~ehafdd.errors.ParameterError` whose message
names the file and the offending key.

Symbol table
------------
==========  ================================  ===================
symbol      field                             unit
==========  ================================  ===================
Dp          ``pump_displacement``             m^3/rad
A           ``piston_area``                   m^2
V0          ``chamber_volume``                m^3
M           ``mass``                          kg
beta        ``bulk_modulus``                  Pa
T           ``sample_time``                   s
Lt          ``LeakageLevel.coefficient``      m^3/(s Pa)
QL0         ``LeakageLevel.offset``           m^3/s
a1, a2, a3  ``FrictionLevel.a1/a2/a3``        N s^2/m^2, N s/m, N
==========  ================================  ===================
"""

from __future__ import annotations

import dataclasses
import functools
import math
import tomllib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import NDArray

from .errors import ParameterError

__all__ = [
    "ActuatorParams",
    "LeakageLevel",
    "FrictionLevel",
    "Condition",
    "FilterSettings",
    "EHAParams",
    "load_params",
    "default_params",
    "params_from_dict",
    "params_to_toml",
    "MODE_COLUMNS",
    "ModeCoefficients",
    "unpack_mode",
    "mode_vector",
    "ORIFICE_TRANSITION_PA",
    "ACTUATOR_COLUMNS",
    "actuator_vector",
    "RIG_CONSTANT_NAMES",
    "CALIBRATED_RIG_STROKE_M",
    "suggest",
]

#: Column order of :meth:`EHAParams.mode_array`: the one packing of the mode coefficients
#: (:class:`ModeCoefficients`); the model, the reference filters, the lumped plant and the
#: numba kernels all read the packed vector through this order.  ``Ko`` and ``pt`` are the
#: orifice term of the leakage law (:class:`LeakageLevel`); ``Ko = 0`` is eq. (6-5) exactly.
MODE_COLUMNS = ("a1", "a2", "a3", "Lt", "QL0", "Ko", "pt")
#: Laminar-transition pressure of the orifice term when a level gives none [Pa] (that of the
#: rig simulator's orifices, ``RigParams.orifice_transition_pa``).
ORIFICE_TRANSITION_PA = 5.0e3
#: Order of the actuator constants packed by :func:`actuator_vector` (the kernels' ``act`` array).
ACTUATOR_COLUMNS = ("pump_displacement", "piston_area", "mass", "chamber_volume", "bulk_modulus", "sample_time")


class ModeCoefficients(NamedTuple):
    """The five coefficients of one mode, in the packing order :data:`MODE_COLUMNS`.

    Attributes
    ----------
    a1, a2, a3 : float or ndarray
        Friction coefficients of eq. (6-2) [N s^2/m^2, N s/m, N] (Table 6-3).
    Lt : float or ndarray
        Leakage coefficient [m^3/(s Pa)] (Table 6-2).
    QL0 : float or ndarray
        Leakage offset flow [m^3/s] (Table 6-2).
    Ko : float or ndarray
        Orifice leakage coefficient [m^3/(s Pa^0.5)] (0 for eq. 6-5).
    pt : float or ndarray
        Laminar-transition pressure of the orifice term [Pa] (> 0).
    """

    a1: Any
    a2: Any
    a3: Any
    Lt: Any
    QL0: Any
    Ko: Any
    pt: Any


def mode_vector(coefficients: Any) -> NDArray[np.float64]:
    """Packed mode coefficients (..., 7) in the order :data:`MODE_COLUMNS`.

    A vector of the first five columns ``[a1, a2, a3, Lt, QL0]`` (the first release's
    packing, eq. 6-5) is completed with ``Ko = 0`` and ``pt =`` :data:`ORIFICE_TRANSITION_PA`.

    Parameters
    ----------
    coefficients : array_like, shape (..., 5) or (..., 7)

    Raises
    ------
    ParameterError
        If the last axis has neither 5 nor 7 entries, or a transition pressure is not positive.
    """
    c = np.asarray(coefficients, dtype=float)
    n = len(MODE_COLUMNS)
    if c.ndim == 0 or c.shape[-1] not in (5, n):
        raise ParameterError(
            f"condition coefficients must have {n} entries ({', '.join(MODE_COLUMNS)}) or the first 5, "
            f"got shape {c.shape}"
        )
    if c.shape[-1] == 5:
        pad = np.broadcast_to(np.array([0.0, ORIFICE_TRANSITION_PA]), c.shape[:-1] + (2,))
        c = np.concatenate([c, pad], axis=-1)
    if not np.all(c[..., 6] > 0.0):
        raise ParameterError(f"condition coefficients: the transition pressure pt must be > 0, got {c[..., 6]}")
    return c


def unpack_mode(coefficients: Any) -> ModeCoefficients:
    """Split packed coefficients (..., 7) into named fields (the inverse of :meth:`Condition.coefficients`).

    Parameters
    ----------
    coefficients : array_like, shape (..., 7) or (..., 5)
        Packed in the order :data:`MODE_COLUMNS` (five entries: eq. 6-5, see :func:`mode_vector`).

    Raises
    ------
    ParameterError
        If the last axis has neither 5 nor 7 entries.
    """
    c = mode_vector(coefficients)
    return ModeCoefficients(*(c[..., i] for i in range(len(MODE_COLUMNS))))


#: Names of the rig simulator's constants (the fields of :class:`ehafdd.plant.RigParams`, in
#: its order), so that a parameter file's ``[rig]`` table is checked where the file is read.
RIG_CONSTANT_NAMES = (
    "pump_displacement", "piston_area", "chamber_volume", "mass", "bulk_modulus", "oil_density",
    "discharge_coefficient", "orifice_transition_pa", "motor_max_speed", "motor_bandwidth_hz", "motor_damping",
    "pump_crossport_laminar", "pump_crossport_orifice", "case_drain", "accumulator_pressure",
    "check_valve_conductance", "check_valve_smoothing_pa", "relief_pressure", "relief_conductance",
    "relief_smoothing_pa", "leak_valve_gain", "leak_valve_crack_volts", "leak_valve_width_volts",
    "leak_valve_exponent", "friction_valve_area", "friction_valve_close_volts", "friction_valve_exponent",
    "friction_valve_min_fraction", "friction_valve_smoothing", "friction_valve_laminar", "aux_piston_area",
    "seal_viscous", "seal_coulomb", "seal_static", "stribeck_velocity", "coulomb_velocity",
    "air_fraction", "air_reference_pressure", "air_polytropic_index", "aux_chamber_volume", "aux_bulk_modulus",
    "stroke", "end_stop_stiffness", "end_stop_damping",
)  # fmt: skip
#: Total piston stroke of the calibrated rig [m] (the default of ``RigParams.stroke``): end
#: stops at +-0.675 m about mid-stroke, 95 % of the V0 / A = 0.7105 m the Table 6-1 chamber
#: volume allows.  The thesis states no stroke; this is the simulator's.
CALIBRATED_RIG_STROKE_M = 1.35


def suggest(name: str, known: Sequence[str]) -> str:
    """``" (did you mean 'x'?)"`` for the closest of ``known`` to ``name``, else the allowed names.

    Parameters
    ----------
    name : str
        The unknown name.
    known : sequence of str
        The allowed names.

    Examples
    --------
    >>> suggest("svsf_memroy", ["svsf_memory", "psi_max"])
    " (did you mean 'svsf_memory'?)"
    """
    import difflib

    close = difflib.get_close_matches(name, list(known), n=1, cutoff=0.6)
    if close:
        return f" (did you mean {close[0]!r}?)"
    return f" (allowed: {', '.join(known)})"


class _FieldError(ParameterError):
    """A ParameterError raised by a constructor check, with the field it concerns."""

    def __init__(self, owner: str, field_name: str, message: str):
        super().__init__(f"{owner}.{field_name}: {message}")
        self.field_name = field_name
        self.message = message


class FrozenMap(Mapping[str, Any]):
    """A read-only, hashable, picklable mapping (the named levels of :class:`EHAParams`).

    Parameters
    ----------
    items : mapping
        The entries, in order.
    """

    __slots__ = ("_d",)
    _d: dict[str, Any]

    def __init__(self, items: Mapping[str, Any] | None = None):
        object.__setattr__(self, "_d", dict(items or {}))

    def __getitem__(self, key: str) -> Any:
        return self._d[key]

    def __iter__(self) -> Any:
        return iter(self._d)

    def __len__(self) -> int:
        return len(self._d)

    def __setattr__(self, name: str, value: Any) -> None:
        raise AttributeError("FrozenMap is read-only")

    def __hash__(self) -> int:
        return hash(tuple((k, _hashable(v)) for k, v in self._d.items()))

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Mapping) or list(self.keys()) != list(other.keys()):
            return False
        return all(_equal(self[k], other[k]) for k in self._d)

    def __repr__(self) -> str:
        return f"FrozenMap({self._d!r})"

    def __getstate__(self) -> dict[str, Any]:
        return self._d

    def __setstate__(self, state: dict[str, Any]) -> None:
        object.__setattr__(self, "_d", dict(state))


def _hashable(v: Any) -> Any:
    if isinstance(v, np.ndarray):
        return (v.shape, v.tobytes())
    if isinstance(v, float) and math.isnan(v):
        return "nan"  # hash(nan) is per object; NaN marks "not given" here and compares equal
    return v


def _equal(a: Any, b: Any) -> bool:
    """Equality for parameter fields: arrays elementwise, NaN (a value not given) equal to NaN."""
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        return bool(np.shape(a) == np.shape(b) and np.array_equal(a, b, equal_nan=True))
    if isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b):
        return True
    return bool(a == b)


class _Params:
    """Shared behaviour of the frozen parameter classes: ``replace``, equality and hashing
    that work with array fields, and the validation helpers used by ``__post_init__``."""

    def replace(self, **changes: Any) -> Any:
        """Copy with fields replaced (``dataclasses.replace``; the copy is validated again).

        Parameters
        ----------
        **changes
            Field names and their new values.
        """
        names = {f.name for f in dataclasses.fields(self)}  # type: ignore[arg-type]
        for k in changes:
            if k not in names:
                raise ParameterError(f"{type(self).__name__}.replace: unknown field {k!r}{suggest(k, sorted(names))}")
        return dataclasses.replace(self, **changes)  # type: ignore[type-var]

    def _key(self) -> tuple[Any, ...]:
        return tuple(
            _hashable(getattr(self, f.name))
            for f in dataclasses.fields(self)  # type: ignore[arg-type]
            if f.compare
        )

    def __eq__(self, other: object) -> bool:
        if type(other) is not type(self):
            return NotImplemented
        return all(
            _equal(getattr(self, f.name), getattr(other, f.name))
            for f in dataclasses.fields(self)  # type: ignore[arg-type]
            if f.compare
        )

    def __hash__(self) -> int:
        return hash((type(self).__name__, self._key()))

    # ------------------------------------------------------------ validation helpers

    def _set(self, name: str, value: Any) -> None:
        object.__setattr__(self, name, value)

    def _number(self, name: str, lo: float, hi: float, unit: str, *, allow_nan: bool = False) -> float:
        v = getattr(self, name)
        owner = type(self).__name__
        if isinstance(v, bool) or not isinstance(v, int | float | np.integer | np.floating):
            raise _FieldError(owner, name, f"must be a number in [{lo:g}, {hi:g}] {unit}, got {v!r}")
        f = float(v)
        if allow_nan and math.isnan(f):
            self._set(name, f)
            return f
        if not (lo <= f <= hi):
            raise _FieldError(owner, name, f"must be in [{lo:g}, {hi:g}] {unit}, got {f!r}")
        self._set(name, f)
        return f

    def _array(self, name: str, shape: tuple[int, ...]) -> NDArray[np.float64]:
        v = getattr(self, name)
        owner = type(self).__name__
        try:
            arr = np.array(v, dtype=float)
        except (TypeError, ValueError):
            raise _FieldError(owner, name, f"must be an array of numbers of shape {shape}") from None
        if arr.shape != shape:
            raise _FieldError(owner, name, f"must have shape {shape}, got {arr.shape}")
        if not np.all(np.isfinite(arr)):
            raise _FieldError(owner, name, "entries must be finite")
        arr.setflags(write=False)
        self._set(name, arr)
        return arr


#: Physical ranges of the scalar parameters: ``(lo, hi, unit)`` by TOML key (``*`` = any level).
#: Values outside are refused where a file is read and where a class is constructed; they span
#: every electro-hydrostatic actuator from bench size to aircraft size, and refuse what no
#: actuator has (a 1e308 kg mass, a 1e300 m^3/(s Pa) leakage).
RANGES: dict[str, tuple[float, float, str]] = {
    "actuator.pump_displacement_m3_per_rad": (1e-9, 1e-3, "m^3/rad"),
    "actuator.piston_area_m2": (1e-6, 1.0, "m^2"),
    "actuator.chamber_volume_m3": (1e-8, 1.0, "m^3"),
    "actuator.mass_kg": (1e-3, 1e5, "kg"),
    "actuator.bulk_modulus_pa": (1e5, 1e11, "Pa"),
    "actuator.sample_time_s": (1e-7, 0.1, "s"),
    "leakage.*.coefficient_m3_per_s_pa": (0.0, 1e-8, "m^3/(s Pa)"),
    "leakage.*.offset_m3_per_s": (0.0, 1e-2, "m^3/s"),
    "leakage.*.valve_volts": (0.0, 10.0, "V"),
    "leakage.*.orifice_coefficient_m3_per_s_sqrt_pa": (0.0, 1e-4, "m^3/(s Pa^0.5)"),
    "leakage.*.orifice_transition_pa": (1.0, 1e6, "Pa"),
    "friction.*.a1_n_s2_per_m2": (0.0, 1e10, "N s^2/m^2"),
    "friction.*.a2_n_s_per_m": (-1e7, 1e7, "N s/m"),
    "friction.*.a3_n": (0.0, 1e6, "N"),
    "friction.*.valve_volts": (0.0, 10.0, "V"),
    "filters.svsf_memory": (0.0, 1.0, "1 (exclusive upper bound)"),
}
#: The four filter states x = [position, velocity, acceleration, dP] (eq. 6-4): the largest
#: magnitude of an initial state, standard deviation (square root of a Q, P0 or R diagonal
#: entry) and SVSF boundary-layer width that a real actuator can need.
STATE_NAMES = ("position", "velocity", "acceleration", "delta_p")
STATE_UNITS = ("m", "m/s", "m/s^2", "Pa")
STATE_MAX = (10.0, 100.0, 1e6, 1e9)
PSI_MAX = (1e5, 1e6, 1e10, 1e13)
#: channel of each measurement-noise covariance: EKF z = [x1, x4] (eq. 6-6), SVSF z = x (eq. 6-7)
MEASUREMENT_CHANNELS = {"ekf": (0, 3), "svsf": (0, 1, 2, 3)}
MEASUREMENT_KEYS = ("ekf_unfiltered", "ekf_filtered", "svsf_unfiltered", "svsf_filtered")


def _rng(key: str) -> tuple[float, float, str]:
    return RANGES[key]


@dataclass(frozen=True, eq=False)
class ActuatorParams(_Params):
    """Physical constants of the actuator (Table 6-1, Section 5.2.4).

    Every field is validated at construction against :data:`RANGES`.

    Parameters
    ----------
    pump_displacement : float
        Gear-pump volumetric displacement Dp [m^3/rad].
    piston_area : float
        Effective piston area A [m^2].
    chamber_volume : float
        Nominal volume of each chamber V0 [m^3].
    mass : float
        Actuating mass M [kg].
    bulk_modulus : float
        Effective bulk modulus beta [Pa] of the filter model eq. (6-4).
    sample_time : float
        Sampling period T of the discrete model [s].
    """

    pump_displacement: float
    piston_area: float
    chamber_volume: float
    mass: float
    bulk_modulus: float
    sample_time: float

    def __post_init__(self) -> None:
        for f, key in ACTUATOR_KEYS.items():
            self._number(f, *_rng(f"actuator.{key}"))


#: ActuatorParams field -> TOML key of the ``[actuator]`` table
ACTUATOR_KEYS = {
    "pump_displacement": "pump_displacement_m3_per_rad",
    "piston_area": "piston_area_m2",
    "chamber_volume": "chamber_volume_m3",
    "mass": "mass_kg",
    "bulk_modulus": "bulk_modulus_pa",
    "sample_time": "sample_time_s",
}
LEAKAGE_KEYS = {
    "coefficient": "coefficient_m3_per_s_pa",
    "offset": "offset_m3_per_s",
    "valve_volts": "valve_volts",
    "orifice_coefficient": "orifice_coefficient_m3_per_s_sqrt_pa",
    "orifice_transition": "orifice_transition_pa",
}
#: Keys a parameter file may leave out, with the value they then take (``valve_volts``: no rig
#: setting; the orifice term: eq. 6-5).
OPTIONAL_LEVEL_KEYS: dict[str, float] = {
    "valve_volts": float("nan"),
    "orifice_coefficient_m3_per_s_sqrt_pa": 0.0,
    "orifice_transition_pa": ORIFICE_TRANSITION_PA,
}
FRICTION_KEYS = {"a1": "a1_n_s2_per_m2", "a2": "a2_n_s_per_m", "a3": "a3_n", "valve_volts": "valve_volts"}


def _name(obj: _Params, field_name: str) -> str:
    v = getattr(obj, field_name)
    if not isinstance(v, str) or not v:
        raise _FieldError(type(obj).__name__, field_name, f"must be a non-empty string, got {v!r}")
    return v


@dataclass(frozen=True, eq=False)
class LeakageLevel(_Params):
    r"""One leakage level: :math:`Q_L = L_t\Delta P + \mathrm{sgn}(\Delta P) Q_{L0} + K_o\,\mathrm{sq}(\Delta P)`.

    With ``orifice_coefficient`` = 0 (the default) this is eq. (5-10) with Table 6-2, the law
    of eq. (6-5).  A positive ``orifice_coefficient`` adds the turbulent orifice flow of a
    leakage path, :math:`K_o\,\mathrm{sq}(\Delta P)` with
    :math:`\mathrm{sq}(p) = p / (p^2 + p_t^2)^{1/4}`: the signed square root
    :math:`\mathrm{sgn}(p)\sqrt{|p|}` above the transition pressure :math:`p_t`, laminar
    (linear, slope :math:`1/\sqrt{p_t}`) below it, so the filter Jacobian stays finite at
    :math:`\Delta P = 0` (eq. 5-9 with a laminar region; see :mod:`ehafdd.model`).

    Parameters
    ----------
    name : str
        Level name (``normal``, ``minor``, ``major``).
    coefficient : float
        Overall (laminar) leakage coefficient Lt [m^3/(s Pa)].
    offset : float
        Leakage offset flow QL0 [m^3/s].
    valve_volts : float
        Leakage throttling-valve command that produces this level on the rig
        (Table 4-3) [V], 0..10; NaN when the level has no rig setting.
    orifice_coefficient : float
        Orifice coefficient Ko [m^3/(s Pa^0.5)] (``Cd A sqrt(2/rho)`` of the leakage
        orifices); 0 = eq. (6-5).
    orifice_transition : float
        Laminar-transition pressure p_t of the orifice term [Pa].

    References
    ----------
    Thesis eq. (5-9) (orifice flow), eq. (5-10) and Table 6-2 (the linear law), eq. (6-5).
    """

    name: str
    coefficient: float
    offset: float
    valve_volts: float = float("nan")
    orifice_coefficient: float = 0.0
    orifice_transition: float = ORIFICE_TRANSITION_PA

    def __post_init__(self) -> None:
        _name(self, "name")
        for f, key in LEAKAGE_KEYS.items():
            self._number(f, *_rng(f"leakage.*.{key}"), allow_nan=f == "valve_volts")


@dataclass(frozen=True, eq=False)
class FrictionLevel(_Params):
    """One friction level (Table 6-3): F_f = a2 v + (a1 v^2 + a3) sgn(v) (eq. 6-2).

    Parameters
    ----------
    name : str
        Level name.
    a1 : float
        Quadratic coefficient [N s^2/m^2].
    a2 : float
        Viscous coefficient [N s/m] (negative for minor friction in the thesis).
    a3 : float
        Coulomb force [N].
    valve_volts : float
        Friction throttling-valve command of Table 4-3 [V], 0..10; NaN when none.
    """

    name: str
    a1: float
    a2: float
    a3: float
    valve_volts: float = float("nan")

    def __post_init__(self) -> None:
        _name(self, "name")
        for f, key in FRICTION_KEYS.items():
            self._number(f, *_rng(f"friction.*.{key}"), allow_nan=f == "valve_volts")

    def force(self, velocity: NDArray[np.float64] | float) -> NDArray[np.float64]:
        """Friction force of eq. (6-2) [N] at ``velocity`` [m/s].

        Parameters
        ----------
        velocity : float or ndarray
            Piston velocity [m/s].
        """
        v = np.asarray(velocity, dtype=float)
        return self.a2 * v + (self.a1 * v * v + self.a3) * np.sign(v)


@dataclass(frozen=True, eq=False)
class Condition(_Params):
    """An operating condition of Table 6-4: a (leakage, friction) pair.

    Parameters
    ----------
    number : int
        Table 6-4 number, 1..9.
    name, short : str
        Long and short names.
    leakage : LeakageLevel
    friction : FrictionLevel
    """

    number: int
    name: str
    short: str
    leakage: LeakageLevel
    friction: FrictionLevel

    def __post_init__(self) -> None:
        n = self.number
        if isinstance(n, bool) or not isinstance(n, int | np.integer) or n < 1:
            raise _FieldError("Condition", "number", f"must be an integer >= 1, got {n!r}")
        self._set("number", int(n))
        _name(self, "name")
        _name(self, "short")
        if not isinstance(self.leakage, LeakageLevel):
            raise _FieldError("Condition", "leakage", f"must be a LeakageLevel, got {type(self.leakage).__name__}")
        if not isinstance(self.friction, FrictionLevel):
            raise _FieldError("Condition", "friction", f"must be a FrictionLevel, got {type(self.friction).__name__}")

    @property
    def valve_volts(self) -> tuple[float, float]:
        """(leakage valve, friction valve) commands of Table 4-3 [V]."""
        return (self.leakage.valve_volts, self.friction.valve_volts)

    def coefficients(self) -> NDArray[np.float64]:
        """``[a1, a2, a3, Lt, QL0, Ko, pt]`` of this condition, packed in the order :data:`MODE_COLUMNS`."""
        lk = self.leakage
        named = ModeCoefficients(
            a1=self.friction.a1, a2=self.friction.a2, a3=self.friction.a3,
            Lt=lk.coefficient, QL0=lk.offset, Ko=lk.orifice_coefficient, pt=lk.orifice_transition,
        )  # fmt: skip
        return np.array([getattr(named, c) for c in MODE_COLUMNS], dtype=float)


def actuator_vector(actuator: ActuatorParams) -> NDArray[np.float64]:
    """The actuator constants packed in the order :data:`ACTUATOR_COLUMNS` (shape (6,)).

    Parameters
    ----------
    actuator : ActuatorParams
    """
    return np.array([float(getattr(actuator, c)) for c in ACTUATOR_COLUMNS])


def _ro(a: Any) -> NDArray[np.float64]:
    arr = np.array(a, dtype=float)
    arr.setflags(write=False)
    return arr


def _check_cov(owner: str, name: str, m: NDArray[np.float64], channels: Sequence[int], definite: bool) -> None:
    """Symmetric, positive (semi-)definite, each variance within the channel's physical bound."""
    if not np.allclose(m, m.T, rtol=1e-12, atol=0.0):
        raise _FieldError(owner, name, "must be symmetric")
    w = np.linalg.eigvalsh(m)
    if definite and w.min() <= 0:
        raise _FieldError(owner, name, "must be positive definite")
    if w.min() < -1e-12 * max(abs(w.max()), 1e-300):
        raise _FieldError(owner, name, "must be positive semi-definite")
    for i, ch in enumerate(channels):
        hi = STATE_MAX[ch] ** 2
        if m[i, i] > hi:
            raise _FieldError(
                owner,
                name,
                f"variance of {STATE_NAMES[ch]} (entry {i}) must be <= {hi:g} {STATE_UNITS[ch]}^2, got {m[i, i]:g}",
            )


@dataclass(frozen=True, eq=False)
class FilterSettings(_Params):
    """Filter and IMM settings (Section 6 defaults), validated at construction.

    Parameters
    ----------
    initial_mode_probabilities : ndarray, shape (n_modes,)
        mu_0, non-negative, summing to 1.
    transition_matrix : ndarray, shape (n_modes, n_modes)
        Markov mode-transition matrix Pi, row-stochastic (Pi[i, j] = P(j at k+1 | i at k)).
    process_noise_cov : ndarray, shape (4, 4)
        Q, symmetric positive semi-definite, variances within :data:`STATE_MAX` squared.
    initial_state : ndarray, shape (4,)
        x_{0|0}, each entry within +-:data:`STATE_MAX`.
    initial_cov : ndarray, shape (4, 4)
        P_{0|0}, symmetric positive definite, variances within :data:`STATE_MAX` squared.
    psi_max : ndarray, shape (4,)
        VBL boundary-layer saturation widths, in (0, :data:`PSI_MAX`].
    psi_fbl : ndarray, shape (4,)
        Fixed boundary-layer widths, in (0, :data:`PSI_MAX`].
    svsf_memory : float
        SVSF convergence-rate (memory) gamma, 0 <= gamma < 1.
    measurement_noise_cov : mapping of str to ndarray
        R matrices: ``ekf_unfiltered``, ``ekf_filtered`` (2x2) and ``svsf_unfiltered``,
        ``svsf_filtered`` (4x4), symmetric positive definite.
    """

    initial_mode_probabilities: NDArray[np.float64]
    transition_matrix: NDArray[np.float64]
    process_noise_cov: NDArray[np.float64]
    initial_state: NDArray[np.float64]
    initial_cov: NDArray[np.float64]
    psi_max: NDArray[np.float64]
    psi_fbl: NDArray[np.float64]
    svsf_memory: float
    measurement_noise_cov: Mapping[str, NDArray[np.float64]] = field(default_factory=dict)

    def __post_init__(self) -> None:
        o = "FilterSettings"
        mu0 = (
            np.asarray(self.initial_mode_probabilities, dtype=float)
            if np.ndim(self.initial_mode_probabilities) == 1
            else None
        )
        if mu0 is None or mu0.size < 1:
            raise _FieldError(o, "initial_mode_probabilities", "must be a non-empty 1-D array")
        n = mu0.size
        mu0 = self._array("initial_mode_probabilities", (n,))
        if np.any(mu0 < 0) or abs(mu0.sum() - 1.0) > 1e-9:
            raise _FieldError(o, "initial_mode_probabilities", f"must be >= 0 and sum to 1, sums to {mu0.sum():.12g}")
        pi = self._array("transition_matrix", (n, n))
        if np.any(pi < 0) or not np.allclose(pi.sum(axis=1), 1.0, rtol=0, atol=1e-9):
            raise _FieldError(o, "transition_matrix", "must be row-stochastic (non-negative rows summing to 1)")
        _check_cov(o, "process_noise_cov", self._array("process_noise_cov", (4, 4)), range(4), definite=False)
        _check_cov(o, "initial_cov", self._array("initial_cov", (4, 4)), range(4), definite=True)
        x0 = self._array("initial_state", (4,))
        for i, v in enumerate(x0):
            if abs(v) > STATE_MAX[i]:
                raise _FieldError(
                    o,
                    "initial_state",
                    f"{STATE_NAMES[i]} must be within +-{STATE_MAX[i]:g} {STATE_UNITS[i]}, got {v:g}",
                )
        for name in ("psi_max", "psi_fbl"):
            psi = self._array(name, (4,))
            for i, v in enumerate(psi):
                if not 0.0 < v <= PSI_MAX[i]:
                    raise _FieldError(
                        o, name, f"{STATE_NAMES[i]} width must be in (0, {PSI_MAX[i]:g}] {STATE_UNITS[i]}, got {v:g}"
                    )
        g = self._number("svsf_memory", 0.0, 1.0, "")
        if g >= 1.0:
            raise _FieldError(o, "svsf_memory", f"must be in [0, 1), got {g!r}")
        rs = self.measurement_noise_cov
        if not isinstance(rs, Mapping):
            raise _FieldError(o, "measurement_noise_cov", "must be a mapping of name to matrix")
        out: dict[str, NDArray[np.float64]] = {}
        for key, m in rs.items():
            if key not in MEASUREMENT_KEYS:
                raise _FieldError(
                    o, "measurement_noise_cov", f"unknown key {key!r}{suggest(str(key), MEASUREMENT_KEYS)}"
                )
            ch = MEASUREMENT_CHANNELS[key.split("_")[0]]
            try:
                arr = np.array(m, dtype=float)
            except (TypeError, ValueError):
                raise _FieldError(o, f"measurement_noise_cov.{key}", "must be a matrix of numbers") from None
            if arr.shape != (len(ch), len(ch)) or not np.all(np.isfinite(arr)):
                raise _FieldError(
                    o, f"measurement_noise_cov.{key}", f"must be a finite {len(ch)}x{len(ch)} matrix, got {arr.shape}"
                )
            _check_cov(o, f"measurement_noise_cov.{key}", arr, ch, definite=True)
            arr.setflags(write=False)
            out[key] = arr
        self._set("measurement_noise_cov", FrozenMap(out))

    @property
    def n_modes(self) -> int:
        """Number of modes the settings are for."""
        return int(self.initial_mode_probabilities.shape[0])

    def measurement_cov(self, kind: str, filtered: bool) -> NDArray[np.float64]:
        """R for ``kind`` (``'ekf'`` or ``'svsf'``) on filtered or unfiltered data.

        Parameters
        ----------
        kind : {'ekf', 'svsf'}
        filtered : bool
        """
        key = f"{kind}_{'filtered' if filtered else 'unfiltered'}"
        try:
            return self.measurement_noise_cov[key]
        except KeyError:
            raise ParameterError(f"filters.measurement_noise: no R for '{key}'") from None


@dataclass(frozen=True, eq=False)
class EHAParams(_Params):
    """Everything the filters need: actuator constants, conditions and filter settings.

    Validated at construction: conditions numbered 1..n in order, their levels among the
    named ones, filter settings sized for n modes, valve voltages of the named levels
    distinct (each rig setting names one level), no two conditions on the same valve pair,
    ``[rig]`` constants known by name.  Equal parameter sets compare equal and hash equal
    (``source`` is not compared).

    Attributes
    ----------
    actuator : ActuatorParams
    conditions : tuple of Condition
        In Table 6-4 order (``conditions[i].number == i + 1``).
    filters : FilterSettings
    leakage, friction : mapping of str to level
        The named levels.
    name : str
    source : str
        Path of the file it came from.
    rig : mapping of str to float
        The file's ``[rig]`` table: constants of the rig simulator beside the actuator's
        (valve laws, pump leakage, per-chamber effective bulk modulus, ...), applied by
        :func:`ehafdd.plant.rig_from_params`; empty means the calibrated rig.
    """

    actuator: ActuatorParams
    conditions: tuple[Condition, ...]
    filters: FilterSettings
    leakage: Mapping[str, LeakageLevel]
    friction: Mapping[str, FrictionLevel]
    name: str = ""
    source: str = field(default="", compare=False)
    rig: Mapping[str, float] = field(default_factory=dict)

    def __post_init__(self) -> None:
        o = "EHAParams"
        for fname, cls in (("actuator", ActuatorParams), ("filters", FilterSettings)):
            if not isinstance(getattr(self, fname), cls):
                raise _FieldError(o, fname, f"must be a {cls.__name__}, got {type(getattr(self, fname)).__name__}")
        for fname, cls2 in (("leakage", LeakageLevel), ("friction", FrictionLevel)):
            tab = getattr(self, fname)
            if not isinstance(tab, Mapping) or not tab:
                raise _FieldError(o, fname, "must be a non-empty mapping of level name to level")
            for k, lv in tab.items():
                if not isinstance(lv, cls2) or lv.name != k:
                    raise _FieldError(o, f"{fname}.{k}", f"must be a {cls2.__name__} named {k!r}")
            volts = [lv.valve_volts for lv in tab.values() if not math.isnan(lv.valve_volts)]
            for v in volts:
                if volts.count(v) > 1:
                    same = [k for k, lv in tab.items() if lv.valve_volts == v]
                    raise _FieldError(
                        o,
                        fname,
                        f"levels {', '.join(same)} share valve_volts = {v:g} V; each rig setting names one level",
                    )
            self._set(fname, FrozenMap(tab))
        conds = tuple(self.conditions) if isinstance(self.conditions, Sequence) else None
        if not conds:
            raise _FieldError(o, "conditions", "must be a non-empty sequence of Condition")
        pairs: dict[tuple[float, float], int] = {}
        for i, c in enumerate(conds):
            if not isinstance(c, Condition):
                raise _FieldError(o, f"conditions[{i}]", f"must be a Condition, got {type(c).__name__}")
            if c.number != i + 1:
                raise _FieldError(o, f"conditions[{i}].number", f"conditions must be numbered 1..n; expected {i + 1}")
            if self.leakage.get(c.leakage.name) != c.leakage:
                raise _FieldError(
                    o, f"conditions[{i}].leakage", f"level {c.leakage.name!r} is not among the leakage levels"
                )
            if self.friction.get(c.friction.name) != c.friction:
                raise _FieldError(
                    o, f"conditions[{i}].friction", f"level {c.friction.name!r} is not among the friction levels"
                )
            vv = c.valve_volts
            if not any(math.isnan(x) for x in vv):
                if vv in pairs:
                    raise _FieldError(
                        o,
                        f"conditions[{i}]",
                        f"same valve settings {vv} as condition {pairs[vv]}: labels would be ambiguous",
                    )
                pairs[vv] = c.number
        self._set("conditions", conds)
        if self.filters.n_modes != len(conds):
            raise _FieldError(
                o,
                "filters",
                f"settings are for {self.filters.n_modes} modes, the parameters have {len(conds)} conditions",
            )
        rig = self.rig
        if not isinstance(rig, Mapping):
            raise _FieldError(o, "rig", "must be a mapping of rig-constant name to value")
        for k, v in rig.items():
            if k not in RIG_CONSTANT_NAMES:
                raise _FieldError(o, f"rig.{k}", "unknown key" + suggest(str(k), RIG_CONSTANT_NAMES))
            if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v) or v < 0:
                raise _FieldError(o, f"rig.{k}", f"must be a finite number >= 0, got {v!r}")
            if k in ACTUATOR_KEYS and float(v) != getattr(self.actuator, k):
                raise _FieldError(
                    o,
                    f"rig.{k}",
                    f"{v!r} contradicts the actuator's {getattr(self.actuator, k)!r}: the rig takes its geometry "
                    "from the actuator (one actuator description); set it there",
                )
        self._set("rig", FrozenMap({k: float(v) for k, v in rig.items()}))
        if not isinstance(self.name, str):
            raise _FieldError(o, "name", f"must be a string, got {self.name!r}")

    @property
    def n_modes(self) -> int:
        """Number of conditions (modes of the IMM bank)."""
        return len(self.conditions)

    def condition(self, number: int) -> Condition:
        """Condition by its Table 6-4 number (1-based).

        Parameters
        ----------
        number : int
        """
        if not 1 <= number <= self.n_modes:
            raise ParameterError(f"condition must be 1..{self.n_modes}, got {number}")
        return self.conditions[number - 1]

    def condition_by_valves(self, leak_volts: float, friction_volts: float, tol: float = 1e-9) -> Condition | None:
        """The named condition whose Table 4-3 valve settings equal the given ones, or None.

        Parameters
        ----------
        leak_volts, friction_volts : float
            Valve commands [V].
        tol : float
            Tolerance [V].
        """
        for c in self.conditions:
            lv, fv = c.valve_volts
            if abs(lv - leak_volts) <= tol and abs(fv - friction_volts) <= tol:
                return c
        return None

    def mode_array(self) -> NDArray[np.float64]:
        """Coefficients of all modes, shape (n_modes, 7), columns :data:`MODE_COLUMNS`."""
        return np.stack([c.coefficients() for c in self.conditions])

    @property
    def leakage_law(self) -> str:
        """``'linear'`` (eq. 6-5: no level has an orifice term) or ``'orifice'`` (at least one has)."""
        return "orifice" if any(lv.orifice_coefficient != 0.0 for lv in self.leakage.values()) else "linear"

    def _with_level(self, kind: str, level: str, changes: Mapping[str, float]) -> EHAParams:
        table: Mapping[str, Any] = self.leakage if kind == "leakage" else self.friction
        if level not in table:
            raise ParameterError(f"unknown {kind} level {level!r}{suggest(level, list(table))}")
        new = table[level].replace(**{k: v for k, v in changes.items() if v is not None})
        levels = {k: (new if k == level else v) for k, v in table.items()}
        conds = tuple(c.replace(**{kind: new}) if getattr(c, kind).name == level else c for c in self.conditions)
        return self.replace(**{kind: levels, "conditions": conds})

    def with_leakage(
        self,
        level: str,
        coefficient: float | None = None,
        offset: float | None = None,
        orifice_coefficient: float | None = None,
    ) -> EHAParams:
        """Copy with one leakage level's coefficients replaced (every condition using it follows).

        Parameters
        ----------
        level : str
            Name of the leakage level (``normal``, ``minor``, ``major``).
        coefficient : float, optional
            Lt [m^3/(s Pa)]; None keeps the present value.
        offset : float, optional
            QL0 [m^3/s]; None keeps the present value.
        orifice_coefficient : float, optional
            Ko [m^3/(s Pa^0.5)] of the orifice term (:class:`LeakageLevel`); None keeps it.

        Raises
        ------
        ParameterError
            Unknown level, or a value outside :data:`RANGES` (never clamped).
        """
        changes = {"coefficient": coefficient, "offset": offset, "orifice_coefficient": orifice_coefficient}
        return self._with_level("leakage", level, changes)  # type: ignore[arg-type]

    def with_friction(
        self, level: str, a1: float | None = None, a2: float | None = None, a3: float | None = None
    ) -> EHAParams:
        """Copy with one friction level's eq. (6-2) coefficients replaced (every condition using it follows).

        Parameters
        ----------
        level : str
            Name of the friction level.
        a1, a2, a3 : float, optional
            [N s^2/m^2], [N s/m], [N]; None keeps the present value.

        Raises
        ------
        ParameterError
            Unknown level, or a value outside :data:`RANGES` (never clamped).
        """
        return self._with_level("friction", level, {"a1": a1, "a2": a2, "a3": a3})  # type: ignore[dict-item]

    def with_bulk_modulus(self, bulk_modulus_pa: float) -> EHAParams:
        """Copy with the filter model's bulk modulus replaced (Section 5.2.4 estimate).

        Parameters
        ----------
        bulk_modulus_pa : float
            beta [Pa].
        """
        return self.replace(actuator=self.actuator.replace(bulk_modulus=bulk_modulus_pa))


# --------------------------------------------------------------------------- parsing


class _Reader:
    """Typed access to a nested TOML mapping with error messages naming the file and key."""

    def __init__(self, data: Mapping[str, Any], source: str):
        self.data = data
        self.source = source

    def fail(self, key: str, msg: str) -> ParameterError:
        return ParameterError(f"{self.source}: {key}: {msg}")

    def get(self, key: str, default: Any = ...) -> Any:
        node: Any = self.data
        for part in key.split("."):
            if not isinstance(node, Mapping) or part not in node:
                if default is not ...:
                    return default
                raise self.fail(key, "missing")
            node = node[part]
        return node

    def keys(self, key: str, allowed: Sequence[str], table: Any = None) -> None:
        """Refuse a key of table ``key`` that is not in ``allowed`` (with a did-you-mean)."""
        tab = self.get(key, {}) if table is None else table
        if not isinstance(tab, Mapping):
            raise self.fail(key, f"must be a table (keys: {', '.join(allowed)})")
        for k in tab:
            if k not in allowed:
                where = f"{key}.{k}" if key else str(k)
                raise self.fail(where, "unknown key" + suggest(str(k), allowed))

    def number(self, key: str, *, rng: str | None = None, default: Any = ...) -> float:
        v = self.get(key, default)
        if isinstance(v, bool) or not isinstance(v, int | float):
            raise self.fail(key, f"must be a number, got {v!r}")
        v = float(v)
        if not np.isfinite(v):
            raise self.fail(key, f"must be finite, got {v!r}")
        if rng is not None:
            lo, hi, unit = RANGES[rng]
            if not lo <= v <= hi:
                raise self.fail(key, f"must be in [{lo:g}, {hi:g}] {unit}, got {v!r}")
        return v

    def vector(self, key: str, n: int | None = None, *, nonneg: bool = False, positive: bool = False) -> NDArray:
        v = self.get(key)
        try:
            arr = np.asarray(v, dtype=float)
        except (TypeError, ValueError):
            raise self.fail(key, f"must be a list of numbers, got {v!r}") from None
        if arr.ndim != 1:
            raise self.fail(key, f"must be a 1-D list, got shape {arr.shape}")
        if n is not None and arr.shape[0] != n:
            raise self.fail(key, f"must have {n} entries, got {arr.shape[0]}")
        if not np.all(np.isfinite(arr)):
            raise self.fail(key, "entries must be finite")
        if nonneg and np.any(arr < 0):
            raise self.fail(key, "entries must be >= 0")
        if positive and np.any(arr <= 0):
            raise self.fail(key, "entries must be > 0")
        return arr

    def matrix(self, key: str, n: int) -> NDArray:
        v = self.get(key)
        try:
            arr = np.asarray(v, dtype=float)
        except (TypeError, ValueError):
            raise self.fail(key, f"must be a matrix of numbers, got {v!r}") from None
        if arr.shape != (n, n):
            raise self.fail(key, f"must have shape ({n}, {n}), got {arr.shape}")
        if not np.all(np.isfinite(arr)):
            raise self.fail(key, "entries must be finite")
        return arr

    def cov(self, diag_key: str, full_key: str, n: int) -> tuple[NDArray, str]:
        """A covariance given either as a diagonal list or as a full matrix, and the key used."""
        if self.get(full_key, None) is not None:
            if self.get(diag_key, None) is not None:
                raise self.fail(full_key, f"give either {diag_key} or {full_key}, not both")
            return self.matrix(full_key, n), full_key
        return np.diag(self.vector(diag_key, n, nonneg=True)), diag_key

    def build(self, cls: type, key_of: Mapping[str, str], **kwargs: Any) -> Any:
        """``cls(**kwargs)``, with a constructor check's field mapped back to its file key."""
        try:
            return cls(**kwargs)
        except _FieldError as exc:
            raise self.fail(key_of.get(exc.field_name, exc.field_name), exc.message) from None


_TOP_KEYS = ("meta", "actuator", "leakage", "friction", "condition", "filters", "rig")
_FILTER_KEYS = (
    "initial_mode_probabilities", "stay_probability", "transition_matrix", "process_noise_diag",
    "process_noise_cov", "initial_state", "initial_cov_diag", "initial_cov", "psi_max", "psi_fbl",
    "svsf_memory", "measurement_noise_diag", "measurement_noise_cov",
)  # fmt: skip


def params_from_dict(data: Mapping[str, Any], source: str = "<dict>") -> EHAParams:
    """Build and validate :class:`EHAParams` from a parsed TOML mapping.

    Every key is checked: unknown tables and keys are refused with a did-you-mean, every
    scalar must lie in its physical range (:data:`RANGES`), matrices must be symmetric
    positive (semi-)definite with variances in range, valve voltages within 0..10 V and
    distinct.

    Parameters
    ----------
    data : mapping
        Same layout as the packaged ``data/thesis.toml``.
    source : str
        Name used in error messages.

    Raises
    ------
    ParameterError
        Naming the file and the offending key, with the allowed values.
    """
    r = _Reader(data, source)
    r.keys("", _TOP_KEYS, table=data)
    r.keys("meta", ("name", "description"))
    r.keys("actuator", tuple(ACTUATOR_KEYS.values()))
    act = r.build(
        ActuatorParams,
        {f: f"actuator.{k}" for f, k in ACTUATOR_KEYS.items()},
        **{f: r.number(f"actuator.{k}", rng=f"actuator.{k}") for f, k in ACTUATOR_KEYS.items()},
    )
    leak_tab = r.get("leakage")
    fric_tab = r.get("friction")
    if not isinstance(leak_tab, Mapping) or not leak_tab:
        raise r.fail("leakage", "must be a table of named levels")
    if not isinstance(fric_tab, Mapping) or not fric_tab:
        raise r.fail("friction", "must be a table of named levels")
    levels: dict[str, dict[str, Any]] = {"leakage": {}, "friction": {}}
    for kind, tab, keys, cls in (
        ("leakage", leak_tab, LEAKAGE_KEYS, LeakageLevel),
        ("friction", fric_tab, FRICTION_KEYS, FrictionLevel),
    ):
        for name in tab:
            r.keys(f"{kind}.{name}", tuple(keys.values()))
            vals = {
                f: (
                    r.number(f"{kind}.{name}.{k}", rng=f"{kind}.*.{k}")
                    if k in tab[name] or k not in OPTIONAL_LEVEL_KEYS
                    else OPTIONAL_LEVEL_KEYS[k]
                )
                for f, k in keys.items()
            }
            levels[kind][name] = r.build(cls, {f: f"{kind}.{name}.{k}" for f, k in keys.items()}, name=name, **vals)
    leakage, friction = levels["leakage"], levels["friction"]
    for kind, lv_map in (("leakage", leakage), ("friction", friction)):
        seen: dict[float, str] = {}
        for name, lv in lv_map.items():
            v = lv.valve_volts
            if not math.isnan(v):
                if v in seen:
                    raise r.fail(
                        f"{kind}.{name}.valve_volts",
                        f"{v:g} V is also the setting of level {seen[v]!r}; each rig setting names one level",
                    )
                seen[v] = name
    cond_list = r.get("condition")
    if not isinstance(cond_list, Sequence) or isinstance(cond_list, str) or not cond_list:
        raise r.fail("condition", "must be a non-empty array of tables ([[condition]])")
    conditions = []
    for i, c in enumerate(cond_list):
        key = f"condition[{i}]"
        if not isinstance(c, Mapping):
            raise r.fail(key, "must be a table")
        r.keys(key, ("number", "name", "short", "leakage", "friction"), table=c)
        num = c.get("number")
        if num != i + 1 or isinstance(num, bool):
            raise r.fail(f"{key}.number", f"conditions must be numbered 1..n in order; expected {i + 1}, got {num!r}")
        lk, fk = c.get("leakage"), c.get("friction")
        if lk not in leakage:
            raise r.fail(f"{key}.leakage", f"unknown leakage level {lk!r} (known: {', '.join(leakage)})")
        if fk not in friction:
            raise r.fail(f"{key}.friction", f"unknown friction level {fk!r} (known: {', '.join(friction)})")
        conditions.append(
            r.build(
                Condition,
                {"name": f"{key}.name", "short": f"{key}.short"},
                number=int(num),
                name=str(c.get("name", f"condition {num}")),
                short=str(c.get("short", c.get("name", str(num)))),
                leakage=leakage[lk],
                friction=friction[fk],
            )
        )
    seen_pairs: dict[tuple[float, float], int] = {}
    for i, c in enumerate(conditions):
        vv = c.valve_volts
        if not any(math.isnan(x) for x in vv):
            if vv in seen_pairs:
                raise r.fail(
                    f"condition[{i}]",
                    f"same valve settings {vv[0]:g} V / {vv[1]:g} V as condition {seen_pairs[vv]}: labels would be ambiguous",
                )
            seen_pairs[vv] = c.number
    n = len(conditions)
    r.keys("filters", _FILTER_KEYS)
    mu0 = r.vector("filters.initial_mode_probabilities", n, nonneg=True)
    if abs(mu0.sum() - 1.0) > 1e-9:
        raise r.fail("filters.initial_mode_probabilities", f"must sum to 1, sums to {mu0.sum():.12g}")
    if r.get("filters.transition_matrix", None) is not None:
        pi = r.matrix("filters.transition_matrix", n)
        tkey = "filters.transition_matrix"
    else:
        p = r.number("filters.stay_probability")
        if not 0.0 <= p <= 1.0:
            raise r.fail("filters.stay_probability", f"must be in [0, 1], got {p}")
        off = (1.0 - p) / (n - 1) if n > 1 else 0.0
        pi = np.full((n, n), off)
        np.fill_diagonal(pi, p if n > 1 else 1.0)
        tkey = "filters.stay_probability"
    if np.any(pi < 0) or not np.allclose(pi.sum(axis=1), 1.0, rtol=0, atol=1e-9):
        raise r.fail(tkey, "transition matrix must be row-stochastic (non-negative rows summing to 1)")
    Q, qkey = r.cov("filters.process_noise_diag", "filters.process_noise_cov", 4)
    P0, pkey = r.cov("filters.initial_cov_diag", "filters.initial_cov", 4)
    x0 = r.vector("filters.initial_state", 4)
    psi_max = r.vector("filters.psi_max", 4, positive=True)
    psi_fbl = r.vector("filters.psi_fbl", 4, positive=True)
    gamma = r.number("filters.svsf_memory", default=0.1)
    if not 0.0 <= gamma < 1.0:
        raise r.fail("filters.svsf_memory", f"must be in [0, 1), got {gamma}")
    Rs: dict[str, NDArray] = {}
    rkeys: dict[str, str] = {}
    meas = r.get("filters.measurement_noise_diag", {})
    meas_full = r.get("filters.measurement_noise_cov", {})
    r.keys("filters.measurement_noise_diag", MEASUREMENT_KEYS)
    r.keys("filters.measurement_noise_cov", MEASUREMENT_KEYS)
    for key in MEASUREMENT_KEYS:
        m = len(MEASUREMENT_CHANNELS[key.split("_")[0]])
        if key not in meas and key not in meas_full:
            raise r.fail(f"filters.measurement_noise_diag.{key}", "missing")
        R, rkeys[key] = r.cov(f"filters.measurement_noise_diag.{key}", f"filters.measurement_noise_cov.{key}", m)
        Rs[key] = R
    field_keys = {
        "initial_mode_probabilities": "filters.initial_mode_probabilities",
        "transition_matrix": tkey,
        "process_noise_cov": qkey,
        "initial_cov": pkey,
        "initial_state": "filters.initial_state",
        "psi_max": "filters.psi_max",
        "psi_fbl": "filters.psi_fbl",
        "svsf_memory": "filters.svsf_memory",
        **{f"measurement_noise_cov.{k}": v for k, v in rkeys.items()},
    }
    filt = r.build(
        FilterSettings,
        field_keys,
        initial_mode_probabilities=mu0,
        transition_matrix=pi,
        process_noise_cov=Q,
        initial_state=x0,
        initial_cov=P0,
        psi_max=psi_max,
        psi_fbl=psi_fbl,
        svsf_memory=gamma,
        measurement_noise_cov=Rs,
    )
    meta_name = r.get("meta.name", "")
    if not isinstance(meta_name, str):
        raise r.fail("meta.name", f"must be a string, got {meta_name!r}")
    return r.build(
        EHAParams,
        {},
        actuator=act,
        conditions=tuple(conditions),
        filters=filt,
        leakage=leakage,
        friction=friction,
        name=meta_name,
        source=source,
        rig=_rig_table(r, act),
    )


def _rig_table(r: _Reader, act: ActuatorParams) -> dict[str, float]:
    """The ``[rig]`` table: known rig-constant names, finite numbers, geometry equal to the actuator's."""
    tab = r.get("rig", {})
    if not isinstance(tab, Mapping):
        raise r.fail("rig", "must be a table of rig-simulator constants")
    out: dict[str, float] = {}
    for k in tab:
        if k not in RIG_CONSTANT_NAMES:
            raise r.fail(f"rig.{k}", "unknown key" + suggest(k, RIG_CONSTANT_NAMES))
        v = r.number(f"rig.{k}")
        if v < 0:
            raise r.fail(f"rig.{k}", f"must be >= 0, got {v!r}")
        if k in ACTUATOR_KEYS and v != getattr(act, k):
            raise r.fail(
                f"rig.{k}",
                f"{v!r} contradicts the actuator's {getattr(act, k)!r}: the rig takes its geometry from "
                "[actuator] (one actuator description); set it there",
            )
        out[k] = v
    return out


def load_params(path: str | Path | None = None) -> EHAParams:
    """Load and validate a parameter TOML file.

    Parameters
    ----------
    path : str or Path, optional
        File to read; ``None`` loads the packaged thesis parameters.

    Returns
    -------
    EHAParams

    Raises
    ------
    ParameterError
        If the file is missing, not valid TOML, or any value is invalid.

    Examples
    --------
    >>> p = load_params()
    >>> p.n_modes, p.condition(3).name
    (9, 'Major Leakage')
    """
    if path is None:
        text = resources.files("ehafdd").joinpath("data/thesis.toml").read_text(encoding="utf-8")
        source = "thesis.toml"
    else:
        p = Path(path)
        source = str(p)
        try:
            text = p.read_text(encoding="utf-8")
        except FileNotFoundError:
            raise ParameterError(f"{source}: no such parameter file") from None
        except (OSError, UnicodeDecodeError) as exc:
            raise ParameterError(f"{source}: cannot read ({exc.__class__.__name__}: {exc})") from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ParameterError(f"{source}: not valid TOML ({exc})") from None
    return params_from_dict(data, source)


@functools.lru_cache(maxsize=1)
def default_params() -> EHAParams:
    """The packaged thesis parameters (cached; the object is immutable)."""
    return load_params(None)


def _fmt(v: Any) -> str:
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int | np.integer):
        return str(int(v))
    if isinstance(v, float | np.floating):
        return repr(float(v))
    if isinstance(v, np.ndarray):
        v = v.tolist()
    if isinstance(v, list | tuple):
        return "[" + ", ".join(_fmt(x) for x in v) + "]"
    raise TypeError(type(v))


def params_to_toml(params: EHAParams) -> str:
    """Serialise ``params`` to TOML text that :func:`load_params` reads back identically."""
    a = params.actuator
    f = params.filters
    out = [
        "[meta]",
        f"name = {_fmt(params.name)}",
        "",
        "[actuator]",
        f"pump_displacement_m3_per_rad = {_fmt(a.pump_displacement)}",
        f"piston_area_m2 = {_fmt(a.piston_area)}",
        f"chamber_volume_m3 = {_fmt(a.chamber_volume)}",
        f"mass_kg = {_fmt(a.mass)}",
        f"bulk_modulus_pa = {_fmt(a.bulk_modulus)}",
        f"sample_time_s = {_fmt(a.sample_time)}",
        "",
    ]
    for name, lv in params.leakage.items():
        out += [
            f"[leakage.{name}]",
            f"coefficient_m3_per_s_pa = {_fmt(lv.coefficient)}",
            f"offset_m3_per_s = {_fmt(lv.offset)}",
        ]
        if np.isfinite(lv.valve_volts):
            out.append(f"valve_volts = {_fmt(lv.valve_volts)}")
        if lv.orifice_coefficient != 0.0:  # eq. (6-5) files stay as they were
            out += [
                f"orifice_coefficient_m3_per_s_sqrt_pa = {_fmt(lv.orifice_coefficient)}",
                f"orifice_transition_pa = {_fmt(lv.orifice_transition)}",
            ]
        out.append("")
    for name, fr in params.friction.items():
        out += [
            f"[friction.{name}]",
            f"a1_n_s2_per_m2 = {_fmt(fr.a1)}",
            f"a2_n_s_per_m = {_fmt(fr.a2)}",
            f"a3_n = {_fmt(fr.a3)}",
        ]
        if np.isfinite(fr.valve_volts):
            out.append(f"valve_volts = {_fmt(fr.valve_volts)}")
        out.append("")
    for c in params.conditions:
        out += [
            "[[condition]]",
            f"number = {c.number}",
            f"name = {_fmt(c.name)}",
            f"short = {_fmt(c.short)}",
            f"leakage = {_fmt(c.leakage.name)}",
            f"friction = {_fmt(c.friction.name)}",
            "",
        ]
    out += [
        "[filters]",
        f"initial_mode_probabilities = {_fmt(f.initial_mode_probabilities)}",
        f"transition_matrix = {_fmt(f.transition_matrix)}",
        f"process_noise_cov = {_fmt(f.process_noise_cov)}",
        f"initial_state = {_fmt(f.initial_state)}",
        f"initial_cov = {_fmt(f.initial_cov)}",
        f"psi_max = {_fmt(f.psi_max)}",
        f"psi_fbl = {_fmt(f.psi_fbl)}",
        f"svsf_memory = {_fmt(f.svsf_memory)}",
        "",
        "[filters.measurement_noise_cov]",
    ]
    for key, R in f.measurement_noise_cov.items():
        out.append(f"{key} = {_fmt(R)}")
    if params.rig:
        out += ["", "[rig]"] + [f"{k} = {_fmt(float(v))}" for k, v in params.rig.items()]
    return "\n".join(out) + "\n"
