r"""Filter model of the thesis: eq. (6-4)/(6-5) at T = 1e-4 s, its Jacobian and the
measurement models (eqs. 6-6, 6-7).

State :math:`x = [x_1, x_2, x_3, x_4]` = position [m], velocity [m/s],
acceleration [m/s^2], differential pressure [Pa]; input :math:`\omega_p` = pump
speed [rad/s].  The continuous acceleration dynamics behind eq. (6-4) are

.. math::

    \dot x_3 = -c(x_2)\,x_3 + d(x_2, u), \qquad
    c = \frac{a_2}{M} + \frac{\beta L_t}{V_0} + \frac{2 a_1 |x_2|}{M},

    d = \frac{-(A^2 + a_2 L_t)\beta x_2 - \beta L_t (a_1 x_2^2 + a_3)\,\mathrm{sgn}(x_2)
        + A \beta u}{M V_0}, \qquad u = D_p \omega_p - \mathrm{sgn}(x_4) Q_{L0}\ \ (6\text{-}5)

and the pressure row is algebraic,
:math:`x_{4,k+1} = \frac{M}{A}x_{3,k} + \frac{a_2}{A}x_{2,k} + \frac{a_1 x_{2,k}^2 + a_3}{A}\mathrm{sgn}(x_{2,k})`
(eq. 6-3 evaluated at step k: a one-sample lag, errata B8).  Because x4 enters f only
through sgn(x4) in u, the fourth column of the Jacobian is zero: x4 carries no
dynamics of its own, so with H = [1 0 0 0; 0 0 0 1] the pressure measurement informs
x2/x3 only through the x4 row, one step later.

Three discretisations of the x3 row are offered (``scheme``):

``"euler"``
    Literal forward Euler of eq. (6-4): :math:`x_{3,k+1} = (1 - Tc)x_{3,k} + T d`.
    Unstable when :math:`Tc > 2`: under major friction (a1 = 4.46e6) that happens
    for ``|x2|`` above about 15 mm/s, and the coefficient is about -2.6 at 28 mm/s.
``"implicit"`` (default)
    Linearly implicit in x3: :math:`x_{3,k+1} = (x_{3,k} + T d)/(1 + T c)`;
    same cost as Euler, unconditionally stable for the stiff acceleration mode,
    same fixed points as eq. (6-4).
``"substep"``
    ``n_substeps`` forward-Euler sub-steps of length T/n for (x1, x2, x3) with u
    held; n times dearer.

x1 and x2 rows are those printed in eq. (6-4) for ``euler`` and ``implicit``.
The Jacobian is derived from f (not copied from the text); the printed phi33 lacks
the 1/(M V0) factor on its last term (errata A11): correct is
:math:`\varphi_{33} = 1 - T\,2a_1 x_2\,\mathrm{sgn}(x_2)/M - T(a_2/M + \beta L_t/V_0)`.

Leakage law.  Eq. (6-5) carries the thesis's linear law with an offset,
:math:`Q_L = L_t \Delta P + \mathrm{sgn}(\Delta P) Q_{L0}`.  A level may add an orifice
term :math:`K_o\,\mathrm{sq}(\Delta P)`, :math:`\mathrm{sq}(p) = p/(p^2 + p_t^2)^{1/4}`
(the square-root law of a leakage orifice, eq. 5-9, with a laminar region below
:math:`p_t` so the Jacobian stays finite).  It is evaluated, like the linear term in
eq. (6-4), at the pressure of eq. (6-3) from the motion state, so the fourth column of
the Jacobian stays zero; ``Ko = 0`` runs eq. (6-4) operation for operation
(:class:`~ehafdd.params.LeakageLevel`, :func:`leakage_flow`).

The ``*_components`` functions work element-wise on floats or NumPy arrays and use
only arithmetic and ``np.sign``/``np.abs`` so that the numba fast path compiles the
very same code (one implementation per equation).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.optimize import brentq

from .errors import ParameterError
from .params import MODE_COLUMNS, ActuatorParams, Condition, actuator_vector, mode_vector, unpack_mode

__all__ = [
    "SCHEMES",
    "ModelConfig",
    "step_components",
    "jacobian_components",
    "leakage_flow",
    "transition",
    "jacobian",
    "pressure_from_motion",
    "H_EKF",
    "H_SVSF",
    "measure_ekf",
    "measure_svsf",
    "steady_state",
    "SteadyState",
    "simulate_lumped",
]

Scheme = Literal["euler", "implicit", "substep"]
#: Integer codes of the discretisation schemes (used by compiled kernels).
SCHEMES: dict[str, int] = {"euler": 0, "implicit": 1, "substep": 2}

#: Measurement matrix of the EKF, eq. (6-6): position and differential pressure.
H_EKF = np.array([[1.0, 0.0, 0.0, 0.0], [0.0, 0.0, 0.0, 1.0]])
H_EKF.setflags(write=False)
#: Measurement matrix of the SVSF, eq. (6-7): all four states.
H_SVSF = np.eye(4)
H_SVSF.setflags(write=False)


@dataclass(frozen=True)
class ModelConfig:
    """Discretisation choice of the filter model.

    Parameters
    ----------
    scheme : {'implicit', 'euler', 'substep'}
        See the module docstring; ``implicit`` is the default used by all results.
    n_substeps : int
        Sub-steps per sample for ``substep``.
    """

    scheme: Scheme = "implicit"
    n_substeps: int = 10

    def __post_init__(self) -> None:
        if self.scheme not in SCHEMES:
            raise ParameterError(f"scheme must be one of {', '.join(SCHEMES)}, got {self.scheme!r}")
        if int(self.n_substeps) < 1:
            raise ParameterError(f"n_substeps must be >= 1, got {self.n_substeps}")

    @property
    def code(self) -> int:
        """Integer scheme code (:data:`SCHEMES`)."""
        return SCHEMES[self.scheme]


def step_components(x1, x2, x3, x4, omega, a1, a2, a3, Lt, QL0, Ko, pt, Dp, A, M, V0, beta, T, scheme, n_sub):  # noqa: ANN001, ANN201
    """One step of eq. (6-4) on components (floats or broadcastable arrays).

    With ``Ko`` = 0 this is eq. (6-4) with the leakage law of eq. (6-5), operation for
    operation.  With ``Ko`` > 0 the leakage carries the orifice term ``Ko sq(P)``
    (:func:`leakage_flow`), evaluated, like the law's linear term in eq. (6-4), at the
    pressure of eq. (6-3) from the motion state, ``P = (M x3 + F_f(x2)) / A``: the x3 row
    gains ``-A beta Ko sq(P) / (M V0)`` (explicit in the implicit scheme: its stiffness
    ``beta Ko sq'(P) / V0`` is below 200 1/s for the largest leak, T times that below 0.02).

    Parameters
    ----------
    x1, x2, x3, x4 : float or ndarray
        State components at step k.
    omega : float or ndarray
        Pump speed omega_p,k [rad/s].
    a1, a2, a3, Lt, QL0 : float or ndarray
        Condition coefficients (Tables 6-2, 6-3).
    Ko, pt : float or ndarray
        Orifice leakage coefficient [m^3/(s Pa^0.5)] (0: eq. 6-5) and its laminar-transition
        pressure [Pa] (:class:`~ehafdd.params.LeakageLevel`).
    Dp, A, M, V0, beta, T : float
        Actuator constants (Table 6-1) and sample time.
    scheme : int
        0 = euler, 1 = implicit, 2 = substep (:data:`SCHEMES`).
    n_sub : int
        Sub-steps for scheme 2.

    Returns
    -------
    tuple
        (x1, x2, x3, x4) at step k+1.

    References
    ----------
    Thesis eqs. (6-3), (6-4), (6-5); eq. (5-9) (orifice flow).
    """
    u = Dp * omega - np.sign(x4) * QL0  # eq. (6-5)
    MV0 = M * V0
    s2 = np.sign(x2)
    orifice = np.any(Ko != 0.0)
    # x4 row (algebraic, from the state at k)
    x4n = (M * x3 + a2 * x2 + (a1 * x2 * x2 + a3) * s2) / A
    if scheme == 2:
        h = T / n_sub
        y1 = x1
        y2 = x2
        y3 = x3
        for _ in range(n_sub):
            sy = np.sign(y2)
            c = a2 / M + beta * Lt / V0 + 2.0 * a1 * np.abs(y2) / M
            d = (-(A * A + a2 * Lt) * beta * y2 - beta * Lt * (a1 * y2 * y2 + a3) * sy + A * beta * u) / MV0
            if orifice:
                py = (M * y3 + a2 * y2 + (a1 * y2 * y2 + a3) * sy) / A
                d = d - A * beta * Ko * (py / np.sqrt(np.sqrt(py * py + pt * pt))) / MV0
            y1n = y1 + h * y2
            y2n = y2 + h * y3
            y3 = y3 + h * (d - c * y3)
            y1 = y1n
            y2 = y2n
        return y1, y2, y3, x4n
    c = a2 / M + beta * Lt / V0 + 2.0 * a1 * np.abs(x2) / M
    d = (-(A * A + a2 * Lt) * beta * x2 - beta * Lt * (a1 * x2 * x2 + a3) * s2 + A * beta * u) / MV0
    if orifice:  # a separate return, so that the eq. (6-5) path below compiles as it always did
        do = d - A * beta * Ko * (x4n / np.sqrt(np.sqrt(x4n * x4n + pt * pt))) / MV0
        if scheme == 1:
            return x1 + T * x2, x2 + T * x3, (x3 + T * do) / (1.0 + T * c), x4n
        return x1 + T * x2, x2 + T * x3, (1.0 - T * c) * x3 + T * do, x4n
    if scheme == 1:
        x3n = (x3 + T * d) / (1.0 + T * c)
    else:
        x3n = (1.0 - T * c) * x3 + T * d
    return x1 + T * x2, x2 + T * x3, x3n, x4n


def jacobian_components(x1, x2, x3, x4, omega, a1, a2, a3, Lt, QL0, Ko, pt, Dp, A, M, V0, beta, T, scheme, n_sub):  # noqa: ANN001, ANN201
    """Jacobian of :func:`step_components` with respect to the state.

    Derived from f (sgn treated as locally constant, i.e. the derivative away from
    x2 = 0 and x4 = 0).  Column 4 is zero; row 4 is (0, dx4/dx2, M/A, 0).  The orifice
    term depends on x2 and x3 through P of eq. (6-3), with
    ``sq'(P) = (P^2/2 + pt^2) / (P^2 + pt^2)^(5/4)``, so it adds to the x3 row only.

    Parameters
    ----------
    x1, x2, x3, x4 : float or ndarray
        State components at step k.
    omega : float or ndarray
        Pump speed omega_p,k [rad/s].
    a1, a2, a3, Lt, QL0 : float or ndarray
        Condition coefficients (Tables 6-2, 6-3).
    Ko, pt : float or ndarray
        Orifice leakage coefficient (0: eq. 6-5) and its transition pressure.
    Dp, A, M, V0, beta, T : float
        Actuator constants (Table 6-1) and sample time.
    scheme : int
        0 = euler, 1 = implicit, 2 = substep (:data:`SCHEMES`).
    n_sub : int
        Sub-steps for scheme 2.

    Returns
    -------
    tuple
        (J11, J12, J13, J21, J22, J23, J31, J32, J33, J42, J43): the 3x3 motion block
        and the two non-zero entries of the pressure row.

    References
    ----------
    Thesis eq. (6-4) and the Jacobian of Section 6 (phi33 corrected, errata A11).
    """
    u = Dp * omega - np.sign(x4) * QL0
    MV0 = M * V0
    s2 = np.sign(x2)
    orifice = np.any(Ko != 0.0)
    J42 = (a2 + 2.0 * a1 * x2 * s2) / A
    J43 = M / A + 0.0 * x2
    zero = 0.0 * x2
    if scheme == 2:
        h = T / n_sub
        # running Jacobian of (y1, y2, y3) w.r.t. (x1, x2, x3)
        m11, m12, m13 = 1.0 + zero, zero, zero
        m21, m22, m23 = zero, 1.0 + zero, zero
        m31, m32, m33 = zero, zero, 1.0 + zero
        y2 = x2
        y3 = x3
        for _ in range(n_sub):
            sy = np.sign(y2)
            c = a2 / M + beta * Lt / V0 + 2.0 * a1 * np.abs(y2) / M
            dc = 2.0 * a1 * sy / M
            d = (-(A * A + a2 * Lt) * beta * y2 - beta * Lt * (a1 * y2 * y2 + a3) * sy + A * beta * u) / MV0
            dd = (-(A * A + a2 * Lt) * beta - 2.0 * beta * Lt * a1 * y2 * sy) / MV0
            # local step Jacobian L = [[1, h, 0], [0, 1, h], [0, l32, l33]]
            if orifice:
                py = (M * y3 + a2 * y2 + (a1 * y2 * y2 + a3) * sy) / A
                r = py * py + pt * pt
                q = np.sqrt(np.sqrt(r))
                g = A * beta * Ko * ((0.5 * py * py + pt * pt) / (r * q)) / MV0
                d = d - A * beta * Ko * (py / q) / MV0
                l32 = h * (dd - dc * y3 - g * (a2 + 2.0 * a1 * y2 * sy) / A)
                l33 = 1.0 - h * c - h * g * M / A
            else:
                l32 = h * (dd - dc * y3)
                l33 = 1.0 - h * c
            n11 = m11 + h * m21
            n12 = m12 + h * m22
            n13 = m13 + h * m23
            n21 = m21 + h * m31
            n22 = m22 + h * m32
            n23 = m23 + h * m33
            n31 = l32 * m21 + l33 * m31
            n32 = l32 * m22 + l33 * m32
            n33 = l32 * m23 + l33 * m33
            m11, m12, m13, m21, m22, m23, m31, m32, m33 = n11, n12, n13, n21, n22, n23, n31, n32, n33
            y2n = y2 + h * y3
            y3 = y3 + h * (d - c * y3)
            y2 = y2n
        return m11, m12, m13, m21, m22, m23, m31, m32, m33, J42, J43
    c = a2 / M + beta * Lt / V0 + 2.0 * a1 * np.abs(x2) / M
    dc = 2.0 * a1 * s2 / M
    d = (-(A * A + a2 * Lt) * beta * x2 - beta * Lt * (a1 * x2 * x2 + a3) * s2 + A * beta * u) / MV0
    dd = (-(A * A + a2 * Lt) * beta - 2.0 * beta * Lt * a1 * x2 * s2) / MV0
    if orifice:  # a separate return, so that the eq. (6-5) path below compiles as it always did
        # P = x4n of eq. (6-3); d(orifice term)/dP = -g, dP/dx2 = J42, dP/dx3 = M/A
        x4n = (M * x3 + a2 * x2 + (a1 * x2 * x2 + a3) * s2) / A
        r = x4n * x4n + pt * pt
        q = np.sqrt(np.sqrt(r))
        g = A * beta * Ko * ((0.5 * x4n * x4n + pt * pt) / (r * q)) / MV0
        do = d - A * beta * Ko * (x4n / q) / MV0
        if scheme == 1:
            den = 1.0 + T * c
            K32 = T * (dd - g * J42) / den - (x3 + T * do) * T * dc / (den * den)
            K33 = (1.0 - T * g * M / A) / den
        else:
            K32 = T * (dd - dc * x3 - g * J42)
            K33 = 1.0 - T * c - T * g * M / A
        one = 1.0 + zero
        return one, T + zero, zero, zero, one, T + zero, zero, K32, K33, J42, J43
    if scheme == 1:
        den = 1.0 + T * c
        J32 = T * dd / den - (x3 + T * d) * T * dc / (den * den)
        J33 = 1.0 / den
    else:
        # printed phi32 and corrected phi33 of Section 6
        J32 = T * (dd - dc * x3)
        J33 = 1.0 - T * c
    one = 1.0 + zero
    return one, T + zero, zero, zero, one, T + zero, zero, J32, J33, J42, J43


def leakage_flow(delta_p, Lt, QL0, Ko, pt):  # noqa: ANN001, ANN201
    r"""Leakage flow of a level, :math:`Q_L = L_t\Delta P + \mathrm{sgn}(\Delta P) Q_{L0} + K_o\,\mathrm{sq}(\Delta P)` [m^3/s].

    ``sq(p) = p / (p^2 + pt^2)^(1/4)``: the signed square root of an orifice (eq. 5-9)
    above the transition pressure ``pt``, linear below it.  ``Ko`` = 0 is eq. (5-10).
    The same law as the x3 row of :func:`step_components` (a test checks the model's fixed
    points against it).

    Parameters
    ----------
    delta_p : float or ndarray
        P1 - P2 [Pa].
    Lt, QL0, Ko, pt : float or ndarray
        Laminar coefficient, offset, orifice coefficient and transition pressure
        (:class:`~ehafdd.params.LeakageLevel`).

    References
    ----------
    Thesis eqs. (5-9), (5-10).
    """
    dp = np.asarray(delta_p, dtype=float)
    return Lt * dp + np.sign(dp) * QL0 + Ko * (dp / np.sqrt(np.sqrt(dp * dp + pt * pt)))


def _split(coeffs: ArrayLike) -> tuple[NDArray, ...]:
    return tuple(unpack_mode(coeffs))


def _coeffs_of(condition: Condition | ArrayLike) -> NDArray:
    if isinstance(condition, Condition):
        return condition.coefficients()
    return mode_vector(condition)


def _act_args(act: ActuatorParams) -> tuple[float, float, float, float, float, float]:
    Dp, A, M, V0, beta, T = (float(v) for v in actuator_vector(act))
    return (Dp, A, M, V0, beta, T)


def _call_components(
    fn: Callable[..., tuple],
    x: ArrayLike,
    omega: ArrayLike,
    condition: Condition | ArrayLike,
    actuator: ActuatorParams,
    config: ModelConfig,
) -> tuple:
    """Validate the batch arguments once and call a ``*_components`` kernel on them."""
    x = np.asarray(x, dtype=float)
    if x.shape[-1] != 4:
        raise ParameterError(f"state must have 4 components, got shape {x.shape}")
    a1, a2, a3, Lt, QL0, Ko, pt = _split(_coeffs_of(condition))
    return fn(
        x[..., 0],
        x[..., 1],
        x[..., 2],
        x[..., 3],
        np.asarray(omega, dtype=float),
        a1,
        a2,
        a3,
        Lt,
        QL0,
        Ko,
        pt,
        *_act_args(actuator),
        config.code,
        int(config.n_substeps),
    )


def transition(
    x: ArrayLike,
    omega: ArrayLike,
    condition: Condition | ArrayLike,
    actuator: ActuatorParams,
    config: ModelConfig = ModelConfig(),
) -> NDArray[np.float64]:
    """State transition f(x_k, omega_k) of eq. (6-4), vectorised over a batch.

    Parameters
    ----------
    x : array_like, shape (..., 4)
        States at step k.
    omega : array_like, shape (...)
        Pump speeds [rad/s], broadcast against ``x[..., 0]``.
    condition : Condition or array_like, shape (..., 5)
        The mode: a :class:`~ehafdd.params.Condition` or coefficients ``[a1, a2, a3, Lt, QL0, Ko, pt]``
        (:data:`~ehafdd.params.MODE_COLUMNS`; the first five alone mean eq. 6-5).
    actuator : ActuatorParams
    config : ModelConfig

    Returns
    -------
    ndarray, shape (..., 4)
        States at step k+1.

    Examples
    --------
    >>> from ehafdd.params import default_params
    >>> p = default_params()
    >>> transition([0.0, 0.01, 0.0, 0.0], 0.0, p.condition(1), p.actuator)[:2]
    array([1.e-06, 1.e-02])
    """
    out = _call_components(step_components, x, omega, condition, actuator, config)
    return np.stack(np.broadcast_arrays(*out), axis=-1)


def jacobian(
    x: ArrayLike,
    omega: ArrayLike,
    condition: Condition | ArrayLike,
    actuator: ActuatorParams,
    config: ModelConfig = ModelConfig(),
) -> NDArray[np.float64]:
    """Jacobian phi = df/dx of :func:`transition`, shape (..., 4, 4).

    The entries for ``scheme='euler'`` are those printed in Section 6 with phi33
    corrected (errata A11).
    """
    comps = _call_components(jacobian_components, x, omega, condition, actuator, config)
    comps = np.broadcast_arrays(*comps)
    J = np.zeros(comps[0].shape + (4, 4))
    for k, (i, j) in enumerate([(0, 0), (0, 1), (0, 2), (1, 0), (1, 1), (1, 2), (2, 0), (2, 1), (2, 2)]):
        J[..., i, j] = comps[k]
    J[..., 3, 1] = comps[9]
    J[..., 3, 2] = comps[10]
    return J


def pressure_from_motion(
    velocity: ArrayLike, acceleration: ArrayLike, condition: Condition | ArrayLike, actuator: ActuatorParams
) -> NDArray[np.float64]:
    """Differential pressure of eq. (6-3): (M a + F_f(v)) / A [Pa]."""
    a1, a2, a3 = _split(_coeffs_of(condition))[:3]
    v = np.asarray(velocity, dtype=float)
    acc = np.asarray(acceleration, dtype=float)
    A, M = actuator.piston_area, actuator.mass
    return (M * acc + a2 * v + (a1 * v * v + a3) * np.sign(v)) / A


def measure_ekf(x: ArrayLike) -> NDArray[np.float64]:
    """EKF measurement h(x) = H_EKF x (eq. 6-6): position and dP, shape (..., 2)."""
    return np.asarray(x, dtype=float) @ H_EKF.T


def measure_svsf(x: ArrayLike) -> NDArray[np.float64]:
    """SVSF measurement h(x) = x (eq. 6-7), shape (..., 4)."""
    return np.asarray(x, dtype=float) @ H_SVSF.T


@dataclass(frozen=True)
class SteadyState:
    """Steady operating point of the lumped model at constant pump speed.

    Attributes
    ----------
    velocity_m_s : float
    delta_p_pa : float
    pump_flow_m3_s : float
        Dp * omega.
    leakage_flow_m3_s : float
        Q_L(dP) of the level's law (:func:`leakage_flow`).
    stalled : bool
        True when the pump flow cannot overcome leakage offset plus Coulomb friction.
    """

    velocity_m_s: float
    delta_p_pa: float
    pump_flow_m3_s: float
    leakage_flow_m3_s: float
    stalled: bool

    def to_dict(self) -> dict[str, float | bool]:
        """Plain dict for JSON output."""
        return {
            "velocity_m_s": self.velocity_m_s,
            "delta_p_pa": self.delta_p_pa,
            "pump_flow_m3_s": self.pump_flow_m3_s,
            "leakage_flow_m3_s": self.leakage_flow_m3_s,
            "stalled": self.stalled,
        }


def steady_state(omega: float, condition: Condition, actuator: ActuatorParams) -> SteadyState:
    r"""Steady state of eq. (6-4) at constant pump speed.

    With x3 = 0 the x3 row of eq. (6-4) gives the flow balance
    :math:`D_p\omega = A v + Q_L(\Delta P)` with the force balance
    :math:`\Delta P A = a_2 v + (a_1 v^2 + a_3)\,\mathrm{sgn}(v)`, where :math:`Q_L` is the
    level's leakage law (:func:`leakage_flow`).  For the law of eq. (6-5)
    (:math:`Q_L = L_t \Delta P + \mathrm{sgn}(\Delta P) Q_{L0}`) and :math:`\omega > 0` this is
    the quadratic
    :math:`(L_t a_1/A) v^2 + (A + L_t a_2/A) v + L_t a_3/A + Q_{L0} - D_p\omega = 0`
    (closed form; odd symmetry for :math:`\omega < 0`); with an orifice term it is solved by
    bracketing (Brent).  If the flow balance has no positive root the piston stalls
    (v = 0) and the pressure settles where leakage carries the pump flow (at most the
    static-friction pressure a3 / A).

    Parameters
    ----------
    omega : float
        Pump speed [rad/s].
    condition : Condition
    actuator : ActuatorParams

    References
    ----------
    Thesis eqs. (6-2), (6-4), (6-5).
    """
    A = actuator.piston_area
    q = actuator.pump_displacement * abs(omega)
    a1, a2, a3 = condition.friction.a1, condition.friction.a2, condition.friction.a3
    lk = condition.leakage
    Lt, QL0, Ko, pt = lk.coefficient, lk.offset, lk.orifice_coefficient, lk.orifice_transition
    if Ko == 0.0:
        qa = Lt * a1 / A
        qb = A + Lt * a2 / A
        qc = Lt * a3 / A + QL0 - q
        if qc >= 0.0 or q == 0.0:
            v = 0.0
            dp = max(0.0, (q - QL0) / Lt) if Lt > 0 else 0.0
            # the piston holds while |dP| A <= a3 (static friction)
            dp = min(dp, a3 / A)
            stalled = True
        else:
            if qa > 0:
                v = (-qb + np.sqrt(qb * qb - 4.0 * qa * qc)) / (2.0 * qa)
            else:
                v = -qc / qb
            dp = (a2 * v + a1 * v * v + a3) / A
            stalled = False
    else:
        v, dp, stalled = _steady_bracketed(q, a1, a2, a3, A, Lt, QL0, Ko, pt)
    sgn = 1.0 if omega >= 0 else -1.0
    leak = float(leakage_flow(dp, Lt, QL0, Ko, pt)) if dp > 0 else 0.0
    return SteadyState(
        velocity_m_s=float(sgn * v),
        delta_p_pa=float(sgn * dp),
        pump_flow_m3_s=float(sgn * q),
        leakage_flow_m3_s=float(sgn * leak),
        stalled=stalled,
    )


def _steady_bracketed(
    q: float, a1: float, a2: float, a3: float, A: float, Lt: float, QL0: float, Ko: float, pt: float
) -> tuple[float, float, bool]:
    """(v, dP, stalled) of the flow and force balances for a pump flow q >= 0 (any leakage law)."""

    def leak(p: float) -> float:
        return float(leakage_flow(p, Lt, QL0, Ko, pt))

    p_static = a3 / A
    if q == 0.0:
        return 0.0, 0.0, True
    if leak(p_static) >= q:  # no positive velocity: the leak carries the pump flow below a3 / A
        if QL0 >= q:
            return 0.0, 0.0, True
        return 0.0, float(brentq(lambda p: leak(p) - q, 0.0, p_static, xtol=1e-9, rtol=1e-14)), True

    def resid(v: float) -> float:
        return q - A * v - leak((a2 * v + a1 * v * v + a3) / A)

    v = float(brentq(resid, 0.0, q / A, xtol=1e-15, rtol=1e-14))
    return v, (a2 * v + a1 * v * v + a3) / A, False


def simulate_lumped(
    omega: ArrayLike,
    condition: Condition | ArrayLike,
    actuator: ActuatorParams,
    x0: ArrayLike | None = None,
    config: ModelConfig = ModelConfig(),
) -> NDArray[np.float64]:
    """Run eq. (6-4) open loop over an input sequence (the ``lumped`` plant).

    Parameters
    ----------
    omega : array_like, shape (T,)
        Pump speed per sample [rad/s].
    condition : Condition or array_like, shape (7,) or (T, 7)
        Mode (a per-sample array allows condition switches); five columns mean eq. (6-5).
    actuator : ActuatorParams
    x0 : array_like, shape (4,), optional
        Initial state (zeros by default).
    config : ModelConfig

    Returns
    -------
    ndarray, shape (T, 4)
        ``x[k]`` is the state at sample k; ``x[0] = x0``.
    """
    om = np.asarray(omega, dtype=float)
    if om.ndim != 1:
        raise ParameterError(f"omega must be 1-D, got shape {om.shape}")
    coeffs = np.broadcast_to(_coeffs_of(condition), (om.shape[0], len(MODE_COLUMNS)))
    out = np.empty((om.shape[0], 4))
    x = np.zeros(4) if x0 is None else np.asarray(x0, dtype=float).copy()
    args = _act_args(actuator)
    code, nsub = config.code, int(config.n_substeps)
    for k in range(om.shape[0]):
        out[k] = x
        x = np.array(step_components(x[0], x[1], x[2], x[3], om[k], *unpack_mode(coeffs[k]), *args, code, nsub))
    return out
