"""Compiled core of the rig simulator: flow and force laws, right-hand side, and a
fixed-step Rosenbrock (ROS2) integrator.

The laws are documented in :mod:`ehafdd.plant.rig`.  Every function takes the rig
constants as the float vector :meth:`RigParams.vector` (indices below), so the same
compiled code serves the simulator, the steady-state solver and the calibration.

Integrator: the two-stage Rosenbrock method ROS2 (Verwer, Spee, Blom & Hundsdorfer,
SIAM J. Sci. Comput. 20, 1999) with gamma = 1 + 1/sqrt(2),

    (I - gamma h J) k1 = f(y),  (I - gamma h J) k2 = f(y + h k1) - 2 k1,
    y+ = y + h (3 k1 + k2) / 2,

second order for any matrix J (a W-method) and L-stable, so the stiff pressure,
check-valve, relief and Coulomb (tanh) modes are damped without tiny steps.  J is a
forward-difference Jacobian formed once per output sample; inputs are held over the
sample (zero-order hold, as the rig's 10 kHz controller).

Disturbances outside the nine conditions (:data:`DIST_COLUMNS`, one row per sample, held
like the inputs) enter additively: an external force on the piston, a leak from each
chamber to the accumulator (tank) circuit, and the entrained-air fraction of the chamber
modulus law.  Without them (an empty disturbance array, the default) every term is zero
and the integration is bit-identical to the undisturbed kernel.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from ..params import RIG_CONSTANT_NAMES as FIELD_NAMES

#: The RigParams field order the compiled code was written for.  numba's on-disk cache is
#: keyed on this file, not on the values of the globals below, so a change of RigParams must
#: come with a change here (which also invalidates the cache); a mismatch fails at import.
_EXPECTED_FIELDS = (
    "pump_displacement",
    "piston_area",
    "chamber_volume",
    "mass",
    "bulk_modulus",
    "oil_density",
    "discharge_coefficient",
    "orifice_transition_pa",
    "motor_max_speed",
    "motor_bandwidth_hz",
    "motor_damping",
    "pump_crossport_laminar",
    "pump_crossport_orifice",
    "case_drain",
    "accumulator_pressure",
    "check_valve_conductance",
    "check_valve_smoothing_pa",
    "relief_pressure",
    "relief_conductance",
    "relief_smoothing_pa",
    "leak_valve_gain",
    "leak_valve_crack_volts",
    "leak_valve_width_volts",
    "leak_valve_exponent",
    "friction_valve_area",
    "friction_valve_close_volts",
    "friction_valve_exponent",
    "friction_valve_min_fraction",
    "friction_valve_smoothing",
    "friction_valve_laminar",
    "aux_piston_area",
    "seal_viscous",
    "seal_coulomb",
    "seal_static",
    "stribeck_velocity",
    "coulomb_velocity",
    "air_fraction",
    "air_reference_pressure",
    "air_polytropic_index",
    "aux_chamber_volume",
    "aux_bulk_modulus",
    "stroke",
    "end_stop_stiffness",
    "end_stop_damping",
)
if FIELD_NAMES != _EXPECTED_FIELDS:  # pragma: no cover - guards against a stale numba cache
    raise ImportError("ehafdd.plant._kernel: RigParams fields changed; update _EXPECTED_FIELDS")
IDX = {n: i for i, n in enumerate(_EXPECTED_FIELDS)}

_DP = IDX["pump_displacement"]
_A = IDX["piston_area"]
_V0 = IDX["chamber_volume"]
_M = IDX["mass"]
_BETA = IDX["bulk_modulus"]
_RHO = IDX["oil_density"]
_CD = IDX["discharge_coefficient"]
_PT = IDX["orifice_transition_pa"]
_WMAX = IDX["motor_max_speed"]
_WBW = IDX["motor_bandwidth_hz"]
_ZETA = IDX["motor_damping"]
_XI = IDX["pump_crossport_laminar"]
_KG = IDX["pump_crossport_orifice"]
_CEP = IDX["case_drain"]
_PR = IDX["accumulator_pressure"]
_KCV = IDX["check_valve_conductance"]
_WCV = IDX["check_valve_smoothing_pa"]
_PREL = IDX["relief_pressure"]
_KRV = IDX["relief_conductance"]
_WRV = IDX["relief_smoothing_pa"]
_LG = IDX["leak_valve_gain"]
_LVC = IDX["leak_valve_crack_volts"]
_LW = IDX["leak_valve_width_volts"]
_LP = IDX["leak_valve_exponent"]
_FA = IDX["friction_valve_area"]
_FVC = IDX["friction_valve_close_volts"]
_FP = IDX["friction_valve_exponent"]
_FMIN = IDX["friction_valve_min_fraction"]
_FW = IDX["friction_valve_smoothing"]
_FL = IDX["friction_valve_laminar"]
_AX = IDX["aux_piston_area"]
_CS = IDX["seal_viscous"]
_FC = IDX["seal_coulomb"]
_FS = IDX["seal_static"]
_VST = IDX["stribeck_velocity"]
_VS = IDX["coulomb_velocity"]
_AIR = IDX["air_fraction"]
_PAIR = IDX["air_reference_pressure"]
_NAIR = IDX["air_polytropic_index"]
_VX = IDX["aux_chamber_volume"]
_BX = IDX["aux_bulk_modulus"]
_STROKE = IDX["stroke"]
_KES = IDX["end_stop_stiffness"]
_CES = IDX["end_stop_damping"]

#: atmospheric pressure added to the (gauge) chamber pressures in the entrained-air law [Pa]
P_ATM = 101325.0
#: lowest absolute pressure the entrained-air law is evaluated at [Pa] (vapour-pressure floor)
P_ABS_MIN = 2.0e3

#: state y = [x, v, P_a, P_b, omega_m, domega_m, dP_x] (dP_x: friction-circuit differential
#: pressure; held at 0 and unused when the friction circuit is incompressible)
N_STATE = 7
#: columns of the kernel output
OUT_COLUMNS = ("x", "v", "acc", "p_a", "p_b", "omega_m", "q_leak", "q_relief", "f_friction", "end_stop")
N_OUT = len(OUT_COLUMNS)
#: Jacobian finite-difference scales per state
#: per-sample disturbance inputs of :func:`integrate`: external force on the piston [N]
#: (positive in +x), laminar [m^3/(s Pa)] and orifice [m^3/(s Pa^0.5)] conductances of an
#: external leak from chamber a and from chamber b to the accumulator circuit at P_r, and
#: the entrained-air fraction used instead of ``air_fraction`` (negative: the rig's own)
DIST_COLUMNS = ("force_n", "leak_a_laminar", "leak_a_orifice", "leak_b_laminar", "leak_b_orifice", "air_fraction")
N_DIST = len(DIST_COLUMNS)
#: disturbance row meaning "none"
NO_DISTURBANCE = np.array([0.0, 0.0, 0.0, 0.0, 0.0, -1.0])
_SCALE = np.array([1e-2, 1e-2, 1e5, 1e5, 10.0, 1e3, 1e5])
GAMMA = 1.0 + 1.0 / math.sqrt(2.0)


@njit(cache=True)
def pos(u: float, w: float) -> float:
    """Smooth ramp max(u, 0) of width w."""
    return 0.5 * (u + math.sqrt(u * u + w * w))


@njit(cache=True)
def sq(dp: float, pt: float) -> float:
    """Signed square-root law sgn(dp) sqrt|dp| with a laminar (linear) region below pt."""
    return dp / math.sqrt(math.sqrt(dp * dp + pt * pt))


@njit(cache=True)
def softplus(u: float, w: float) -> float:
    """w ln(1 + exp(u / w)), overflow-safe."""
    z = u / w
    if z > 30.0:
        return u
    return w * math.log1p(math.exp(z))


@njit(cache=True)
def leak_area(volts: float, p: np.ndarray) -> float:
    """Needle-valve open area A_L(V) [m^2]."""
    s = softplus(p[_LVC] - volts, p[_LW])
    return p[_LG] * s ** p[_LP]


@njit(cache=True)
def friction_area(volts: float, p: np.ndarray) -> float:
    """Friction-valve open area A_F(V) [m^2]."""
    r = max(volts, 0.0) / p[_FVC]
    return p[_FA] * (pos(1.0 - r ** p[_FP], p[_FW]) + p[_FMIN])


@njit(cache=True)
def crossport_flow(dp: float, p: np.ndarray) -> float:
    """Pump cross-port leakage a -> b [m^3/s]."""
    return p[_XI] * dp + p[_KG] * sq(dp, p[_PT])


@njit(cache=True)
def leak_flow(dp: float, volts: float, p: np.ndarray) -> float:
    """Needle-valve flow a -> b [m^3/s] (eq. 5-9 with a laminar region)."""
    return p[_CD] * leak_area(volts, p) * math.sqrt(2.0 / p[_RHO]) * sq(dp, p[_PT])


@njit(cache=True)
def relief_flow(dp: float, p: np.ndarray) -> float:
    """Relief-valve flow a -> b [m^3/s]."""
    return p[_KRV] * (pos(dp - p[_PREL], p[_WRV]) - pos(-dp - p[_PREL], p[_WRV]))


@njit(cache=True)
def check_flow(pc: float, p: np.ndarray) -> float:
    """Make-up flow from the accumulator into a chamber at pressure pc [m^3/s]."""
    return p[_KCV] * pos(p[_PR] - pc, p[_WCV])


@njit(cache=True)
def aux_valve_flow(dp: float, volts: float, p: np.ndarray) -> float:
    """Flow through the friction valve for a pressure drop dp [m^3/s] (signed):
    laminar path plus orifice with the laminar transition, K_l dp + K_o sq(dp)."""
    ko = p[_CD] * friction_area(volts, p) * math.sqrt(2.0 / p[_RHO])
    return p[_FL] * dp + ko * sq(dp, p[_PT])


@njit(cache=True)
def aux_pressure(q: float, volts: float, p: np.ndarray) -> float:
    """Steady pressure drop across the friction valve for flow q [Pa] (signed).

    Incompressible friction circuit (``aux_bulk_modulus`` = 0): solves
    K_l dp + K_o sqrt(dp) = |q| for sqrt(dp) in the cancellation-free closed form
    s = 2|q| / (K_o + sqrt(K_o^2 + 4 K_l |q|)).  Compressible circuit: the root of
    :func:`aux_valve_flow` (dp) = q, the law the dynamic state follows (Newton from the
    closed form; the flow is monotone in dp).
    """
    ko = p[_CD] * friction_area(volts, p) * math.sqrt(2.0 / p[_RHO])
    kl = p[_FL]
    aq = abs(q)
    s = 2.0 * aq / (ko + math.sqrt(ko * ko + 4.0 * kl * aq))
    dp = s * s
    if p[_BX] > 0.0 and aq > 0.0:
        pt = p[_PT]
        for _ in range(60):
            r2 = dp * dp + pt * pt
            den = math.sqrt(math.sqrt(r2))
            f = kl * dp + ko * dp / den - aq
            df = kl + ko * (1.0 / den - 0.5 * dp * dp / (den * r2))
            step = f / df
            dp -= step
            if dp < 0.0:
                dp = 0.0
            if abs(step) <= 1e-13 * (dp + pt):
                break
    return math.copysign(dp, q)


@njit(cache=True)
def seal_force(v: float, p: np.ndarray) -> float:
    """Seal friction [N]: viscous, Coulomb (tanh-smoothed) and the Stribeck peak.

    Continuous through v = 0; the largest force the seals hold near standstill (breakaway)
    is ``seal_static`` (``seal_coulomb`` when the Stribeck peak is off)."""
    th = math.tanh(v / p[_VS])
    f = p[_CS] * v + p[_FC] * th
    if p[_FS] != p[_FC]:
        r = v / p[_VST]
        f += (p[_FS] - p[_FC]) * math.exp(-r * r) * th
    return f


@njit(cache=True)
def friction_force(v: float, volts: float, p: np.ndarray) -> float:
    """Steady total friction on the piston [N]: seals + friction cylinder at velocity v."""
    ax = p[_AX]
    return seal_force(v, p) + ax * aux_pressure(ax * v, volts, p)


@njit(cache=True)
def effective_bulk_modulus(pc: float, p: np.ndarray) -> float:
    """Chamber bulk modulus at gauge pressure pc [Pa]: liquid (and hose) modulus with
    entrained air (volume ratio ``air_fraction`` at ``air_reference_pressure``, polytropic
    index n):

        r = alpha (p_ref / p_abs)^(1/n),   1/beta = (1/beta_l + r / (n p_abs)) / (1 + r).

    Equals ``bulk_modulus`` when ``air_fraction`` = 0."""
    beta = p[_BETA]
    a = p[_AIR]
    if a <= 0.0:
        return beta
    n = p[_NAIR]
    pabs = max(pc + P_ATM, P_ABS_MIN)
    r = a * (p[_PAIR] / pabs) ** (1.0 / n)
    return (1.0 + r) / (1.0 / beta + r / (n * pabs))


@njit(cache=True)
def end_stop_force(x: float, v: float, p: np.ndarray) -> float:
    """Contact force of the end stops on the piston [N] (0 inside the stroke or without stops).

    Spring-damper on the penetration beyond +-stroke/2, never pulling."""
    s = p[_STROKE]
    if s <= 0.0:
        return 0.0
    half = 0.5 * s
    if x > half:
        f = p[_KES] * (x - half) + p[_CES] * v
        return -f if f > 0.0 else 0.0
    if x < -half:
        f = p[_KES] * (-half - x) - p[_CES] * v
        return f if f > 0.0 else 0.0
    return 0.0


@njit(cache=True)
def at_end_stop(x: float, p: np.ndarray) -> bool:
    """True while the piston is beyond either end of the stroke (in contact with a stop)."""
    s = p[_STROKE]
    return s > 0.0 and abs(x) > 0.5 * s


@njit(cache=True)
def motor_command(omega_cmd: float, p: np.ndarray) -> float:
    """Command clipped to the +-10 V range of the drive [rad/s]."""
    wmax = p[_WMAX]
    return min(max(omega_cmd, -wmax), wmax)


@njit(cache=True)
def external_leak_flow(pc: float, g_lam: float, k_orf: float, p: np.ndarray) -> float:
    """External leak from a chamber at gauge pressure pc to the accumulator circuit [m^3/s]:
    laminar ``g_lam (pc - P_r)`` plus orifice ``k_orf sq(pc - P_r)``."""
    d = pc - p[_PR]
    return g_lam * d + k_orf * sq(d, p[_PT])


@njit(cache=True)
def rhs(y: np.ndarray, wc: float, vl: float, vf: float, p: np.ndarray, dy: np.ndarray, d: np.ndarray) -> None:
    """dy/dt of the rig state y = [x, v, Pa, Pb, omega_m, domega_m, dP_x] (written into dy)
    under the disturbance row d (:data:`DIST_COLUMNS`; ``p`` already holds its air fraction)."""
    x = y[0]
    v = y[1]
    pa = y[2]
    pb = y[3]
    wm = y[4]
    dwm = y[5]
    A = p[_A]
    V0 = p[_V0]
    dp = pa - pb
    wn = 2.0 * math.pi * p[_WBW]
    q_pump = p[_DP] * wm
    q_x = crossport_flow(dp, p)
    q_l = leak_flow(dp, vl, p)
    q_r = relief_flow(dp, p)
    q_cda = p[_CEP] * (pa - p[_PR])
    q_cdb = p[_CEP] * (pb - p[_PR])
    q_cva = check_flow(pa, p)
    q_cvb = check_flow(pb, p)
    va = max(V0 + A * x, 0.05 * V0)
    vb = max(V0 - A * x, 0.05 * V0)
    ax = p[_AX]
    if p[_BX] > 0.0:
        # compressible friction circuit: the force lags the velocity (Maxwell element)
        ff = seal_force(v, p) + ax * y[6]
        dy[6] = 2.0 * p[_BX] / p[_VX] * (ax * v - aux_valve_flow(y[6], vf, p))
    else:
        ff = friction_force(v, vf, p)
        dy[6] = 0.0
    dy[0] = v
    q_ea = external_leak_flow(pa, d[1], d[2], p) if d[1] != 0.0 or d[2] != 0.0 else 0.0
    q_eb = external_leak_flow(pb, d[3], d[4], p) if d[3] != 0.0 or d[4] != 0.0 else 0.0
    dy[1] = (A * dp - ff + end_stop_force(x, v, p) + d[0]) / p[_M]
    dy[2] = effective_bulk_modulus(pa, p) / va * (q_pump - q_x - q_cda + q_cva - A * v - q_l - q_r - q_ea)
    dy[3] = effective_bulk_modulus(pb, p) / vb * (-q_pump + q_x - q_cdb + q_cvb + A * v + q_l + q_r - q_eb)
    dy[4] = dwm
    dy[5] = wn * wn * (motor_command(wc, p) - wm) - 2.0 * p[_ZETA] * wn * dwm


@njit(cache=True)
def _lu(a: np.ndarray, piv: np.ndarray) -> None:
    """In-place LU with partial pivoting of a small dense matrix."""
    n = a.shape[0]
    for k in range(n):
        m = k
        big = abs(a[k, k])
        for i in range(k + 1, n):
            if abs(a[i, k]) > big:
                big = abs(a[i, k])
                m = i
        piv[k] = m
        if m != k:
            for j in range(n):
                t = a[k, j]
                a[k, j] = a[m, j]
                a[m, j] = t
        d = a[k, k]
        for i in range(k + 1, n):
            a[i, k] /= d
            f = a[i, k]
            for j in range(k + 1, n):
                a[i, j] -= f * a[k, j]


@njit(cache=True)
def _solve(lu: np.ndarray, piv: np.ndarray, b: np.ndarray) -> None:
    """Solve with the factors of :func:`_lu` (b overwritten by the solution)."""
    n = lu.shape[0]
    for k in range(n):
        m = piv[k]
        if m != k:
            t = b[k]
            b[k] = b[m]
            b[m] = t
    for i in range(n):
        s = b[i]
        for j in range(i):
            s -= lu[i, j] * b[j]
        b[i] = s
    for i in range(n - 1, -1, -1):
        s = b[i]
        for j in range(i + 1, n):
            s -= lu[i, j] * b[j]
        b[i] = s / lu[i, i]


@njit(cache=True)
def _outputs(
    y: np.ndarray, wc: float, vl: float, vf: float, p: np.ndarray, f0: np.ndarray, row: np.ndarray, d: np.ndarray
) -> None:
    rhs(y, wc, vl, vf, p, f0, d)
    dp = y[2] - y[3]
    row[0] = y[0]
    row[1] = y[1]
    row[2] = f0[1]
    row[3] = y[2]
    row[4] = y[3]
    row[5] = y[4]
    row[6] = leak_flow(dp, vl, p)
    row[7] = relief_flow(dp, p)
    if p[_BX] > 0.0:
        row[8] = seal_force(y[1], p) + p[_AX] * y[6]
    else:
        row[8] = friction_force(y[1], vf, p)
    row[9] = 1.0 if at_end_stop(y[0], p) else 0.0


@njit(cache=True)
def integrate(
    y: np.ndarray,
    omega_cmd: np.ndarray,
    leak_volts: np.ndarray,
    friction_volts: np.ndarray,
    p: np.ndarray,
    dt: float,
    n_sub: int,
    out: np.ndarray,
    dist: np.ndarray,
) -> None:
    """Integrate over the samples of the inputs; ``out[k]`` holds the outputs at sample k
    (before the step to k+1); ``y`` is advanced in place to the state after the last step.

    ``dist`` holds one :data:`DIST_COLUMNS` row per sample, or no rows for none (every
    disturbance term zero: the undisturbed rig, bit for bit)."""
    n = omega_cmd.shape[0]
    has_dist = dist.shape[0] > 0
    drow = NO_DISTURBANCE.copy()
    pk = p.copy()
    ns = N_STATE
    h = dt / n_sub
    f0 = np.empty(ns)
    f1 = np.empty(ns)
    yt = np.empty(ns)
    k1 = np.empty(ns)
    k2 = np.empty(ns)
    w = np.empty((ns, ns))
    piv = np.empty(ns, dtype=np.int64)
    for k in range(n):
        wc = omega_cmd[k]
        vl = leak_volts[k]
        vf = friction_volts[k]
        if has_dist:
            for i in range(N_DIST):
                drow[i] = dist[k, i]
            pk[_AIR] = drow[5] if drow[5] >= 0.0 else p[_AIR]
        _outputs(y, wc, vl, vf, pk, f0, out[k], drow)
        # forward-difference Jacobian at the sample start, W = I - gamma h J
        for j in range(ns):
            if j == 6 and p[_BX] <= 0.0:
                # incompressible friction circuit: dP_x is not a state (column of zeros)
                for i in range(ns):
                    w[i, j] = 0.0
                w[j, j] = 1.0
                continue
            d = 1e-7 * max(abs(y[j]), _SCALE[j])
            for i in range(ns):
                yt[i] = y[i]
            yt[j] += d
            rhs(yt, wc, vl, vf, pk, f1, drow)
            for i in range(ns):
                w[i, j] = -GAMMA * h * (f1[i] - f0[i]) / d
            w[j, j] += 1.0
        _lu(w, piv)
        for s in range(n_sub):
            if s > 0:
                rhs(y, wc, vl, vf, pk, f0, drow)
            for i in range(ns):
                k1[i] = f0[i]
            _solve(w, piv, k1)
            for i in range(ns):
                yt[i] = y[i] + h * k1[i]
            rhs(yt, wc, vl, vf, pk, f1, drow)
            for i in range(ns):
                k2[i] = f1[i] - 2.0 * k1[i]
            _solve(w, piv, k2)
            for i in range(ns):
                y[i] += h * (1.5 * k1[i] + 0.5 * k2[i])
