r"""Trend and prognosis: when will a growing fault cross a threshold, with a prediction interval.

A severity series (for example ``leakage_pct_ref`` of :mod:`ehafdd.severity`, decimated to one
point per ``interval_s``) is tracked online by a local trend model, a Wiener process with drift
whose drift may itself wander (integrated random walk):

.. math::

    y(t) = \ell(t) + e, \qquad d\ell = b\,dt + \sigma_\ell\,dW_1,
    \qquad db = c\,dt + \sigma_b\,dW_2 ,

with :math:`c = 0` for the ``linear`` model and :math:`c` a third state for the
``quadratic`` (accelerating) model.  The states are estimated by a Kalman filter (Joseph form,
symmetrised covariance).  The remaining time to the threshold :math:`y^*` is predicted by
drawing states from the posterior and, for each draw, the first passage of the Wiener process
with the drawn drift (inverse-Gaussian law, ``numpy.random.Generator.wald``) over the remaining
distance, with the drift evaluated ``horizon`` ahead for the quadratic model; the median and the
central ``confidence`` interval of the draws are reported.  A draw whose drift is not positive
never crosses; when more than half the draws never cross, no crossing is predicted.

The trend models run on the series normalised by the threshold, or, for a force made by a flow
pushed through a throttling orifice (the friction fault of the thesis's rig), in the *orifice
coordinate* :math:`z = 2 - \sqrt{(y^* - b)/(y - b)}`, an affine function of the orifice's open
area (eq. 5-9: the pressure drop grows as the inverse square of the area), in which a valve that
closes steadily gives a straight line instead of a blow-up.  A leakage percentage is tracked
in the *leak-orifice coordinate* (:class:`LeakageOrificeLaw`): the open area of a sharp-edged
orifice between the chambers that loses that share of the pump flow at the reference
operating point, computed from the parameter file's model, normalised to 1 at the threshold.

A valve or a worn gap rarely opens linearly in time: a needle valve closing at a steady rate
opens its area as a power of its travel (about the cube for the rig's valve; a laminar gap
passes a flow that grows as the cube of its width).  The ``power`` model therefore tracks
:math:`u = z^{1/p}` with the linear (Wiener with drift) model, for each exponent :math:`p`
of ``power_exponents``, and the exponents are weighted by their evidence like the other models
(Bayesian averaging over the unknown exponent): a power law :math:`z = k (t - t_0)^p` from an
onset :math:`t_0` is a straight line in :math:`u`.  The power filters start once the level
exceeds ``start_level`` (before, :math:`z^{1/p}` of a noisy zero carries no trend).

Scores (standard prognostics metrics, Saxena et al. 2008/2010):

alpha-lambda
    at :math:`t_\lambda = t_P + \lambda (t_{EoL} - t_P)` the predicted remaining time lies within
    :math:`\pm\alpha` of the true one (:math:`t_P`: first prognosis after detection,
    :math:`t_{EoL}`: the true threshold crossing);
relative accuracy
    :math:`1 - |r^* - \hat r| / r^*` at :math:`t_\lambda`;
PHM08 score
    :math:`\sum_i e^{-d_i/13} - 1` for early (:math:`d_i < 0`) and :math:`e^{d_i/10} - 1` for late
    predictions, :math:`d_i = \hat r_i - r_i^*` in minutes, over the predictions after :math:`t_P`.

References
----------
A. Saxena et al., "Metrics for offline evaluation of prognostic performance", Int. J. PHM 1 (2010);
A. Saxena, K. Goebel, D. Simon, N. Eklund, "Damage propagation modeling for aircraft engine
run-to-failure simulation", PHM 2008 (the asymmetric score).  The severity series comes from
thesis Table 6-20's leakage percentage.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import pandas as pd
from numpy.typing import ArrayLike, NDArray

from ._atomic import save_figure
from .errors import EhafddError, ParameterError

__all__ = [
    "PrognosisSettings",
    "LeakageOrificeLaw",
    "Prognosis",
    "DegradationTracker",
    "PrognosisTrack",
    "track_prognosis",
    "PrognosisScore",
    "score_prognosis",
    "phm08_score",
    "format_prognosis",
]


MODELS = ("linear", "quadratic", "exponential", "power")
#: Models run when none are named.
DEFAULT_MODELS = ("linear", "quadratic", "exponential")
#: Coordinates in which the trend models run (see :class:`PrognosisSettings`).
TRANSFORMS = ("identity", "orifice", "leak-orifice")
#: Floor of the excess over the baseline in the orifice coordinate (fraction of the threshold's).
_ORIFICE_FLOOR = 1e-2


@dataclass(frozen=True)
class LeakageOrificeLaw:
    r"""Leakage percentage at a reference operating point <-> open area of an orifice leak.

    The actuator of the parameter file (eq. 6-4 in steady state, normal leakage law eq. 5-10,
    friction law eq. 6-2) runs at the pump speed :math:`\omega_r`.  A leakage percentage
    :math:`y` means the piston runs at :math:`v = v_n (1 - y/100)`; the friction then holds
    :math:`\Delta P = F_f(v)/A` and the flow balance leaves the excess flow
    :math:`Q_x = D_p\omega_r - A v - L_{t,n}\Delta P - Q_{L0,n}` to the leak.  Through a
    sharp-edged orifice (eq. 5-9), :math:`Q_x = C_d A_o \sqrt{2/\rho}\sqrt{\Delta P}`, so

    .. math:: K(y) = Q_x / \sqrt{\Delta P} \;\propto\; A_o

    is the open area up to the constant :math:`C_d\sqrt{2/\rho}`, whatever that constant is.
    It assumes: the extra leak is one orifice between the chambers (not a laminar path, whose
    flow would go as :math:`\Delta P`), the friction is the parameter file's normal law, and
    the percentage is defined at the reference speed (``leakage_pct_ref``).  :math:`K` grows
    monotonically with :math:`y` for :math:`0 \le y \le 100`.

    Parameters
    ----------
    pump_displacement : float
        :math:`D_p` [m^3/rad].
    piston_area : float
        :math:`A` [m^2].
    normal_leakage : float
        :math:`L_{t,n}` [m^3/(s Pa)].
    normal_offset : float
        :math:`Q_{L0,n}` [m^3/s].
    friction : tuple of float
        :math:`(a_1, a_2, a_3)` of eq. (6-2), the normal friction law.
    speed_rad_s : float
        Reference pump speed :math:`\omega_r` [rad/s].
    normal_velocity : float
        :math:`v_n`, the steady velocity of the normal actuator at :math:`\omega_r` [m/s]
        (:func:`ehafdd.severity.steady_velocity`).

    References
    ----------
    Thesis eqs. (5-9), (5-10), (6-2), (6-4); Table 6-20 (the leakage percentage).
    """

    pump_displacement: float
    piston_area: float
    normal_leakage: float
    normal_offset: float
    friction: tuple[float, float, float]
    speed_rad_s: float
    normal_velocity: float

    def __post_init__(self) -> None:
        object.__setattr__(self, "friction", tuple(float(c) for c in self.friction))
        vals = (
            self.pump_displacement,
            self.piston_area,
            self.normal_leakage,
            self.normal_offset,
            self.speed_rad_s,
            self.normal_velocity,
            *self.friction,
        )
        if len(self.friction) != 3 or not all(np.isfinite(v) for v in vals):
            raise ParameterError(f"LeakageOrificeLaw needs finite constants and (a1, a2, a3), got {self!r}")
        if not (self.pump_displacement > 0 and self.piston_area > 0 and self.normal_velocity > 0):
            raise ParameterError("LeakageOrificeLaw: displacement, area and normal velocity must be > 0")
        if not (self.friction[2] > 0 and self.normal_leakage >= 0):
            raise ParameterError("LeakageOrificeLaw: the Coulomb friction a3 must be > 0 and the leakage >= 0")
        if not self.area(0.0)[1] > 0 or not self.area(100.0)[1] > 0:
            raise ParameterError("LeakageOrificeLaw: the open area does not grow with the leakage percentage")

    def area(self, pct: float) -> tuple[float, float]:
        """:math:`K(y)` [m^3/(s sqrt(Pa))] and its derivative :math:`dK/dy`.

        Parameters
        ----------
        pct : float
            Leakage percentage at the reference speed (clipped to 0..100).
        """
        a1, a2, a3 = self.friction
        A, vn = self.piston_area, self.normal_velocity
        y = min(max(float(pct), 0.0), 100.0)
        v = vn * (1.0 - y / 100.0)
        dp = (a1 * v * v + a2 * v + a3) / A
        ddp = (2.0 * a1 * v + a2) / A
        q = self.pump_displacement * self.speed_rad_s - A * v - self.normal_leakage * dp - self.normal_offset
        dq = -A - self.normal_leakage * ddp
        r = float(np.sqrt(dp))
        k = q / r
        dk_dv = dq / r - 0.5 * q * ddp / (dp * r)
        return k, -dk_dv * vn / 100.0

    def percentage(self, k: float) -> float:
        """Inverse of :meth:`area`: the percentage whose open area is ``k`` (0 / 100 beyond the range).

        Parameters
        ----------
        k : float
            :math:`K` [m^3/(s sqrt(Pa))].
        """
        lo, hi = 0.0, 100.0
        if k <= self.area(lo)[0]:
            return lo
        if k >= self.area(hi)[0]:
            return hi
        y = 50.0
        for _ in range(100):  # Newton inside a shrinking bracket (K is increasing in y)
            f, d = self.area(y)
            if abs(f - k) <= 1e-15 * abs(k) or hi - lo < 1e-13:
                break
            if f > k:
                hi = y
            else:
                lo = y
            step = y - (f - k) / d if d > 0 else 0.5 * (lo + hi)
            y = step if lo < step < hi else 0.5 * (lo + hi)
        return y


@dataclass(frozen=True)
class PrognosisSettings:
    """Settings of the degradation tracker.

    The series is tracked normalised by the threshold (y / threshold), so the noise settings
    are fractions of the threshold and one set serves leakage percentages and friction forces.

    Parameters
    ----------
    threshold : float
        Severity at which the actuator must come out (same unit as the series, e.g. %); > 0.
    detection_level : float
        Prognoses are issued only once the tracked level exceeds this.
    models : tuple of {'linear', 'quadratic', 'exponential', 'power'}
        Degradation models run side by side and weighted by their recent predictive
        likelihood (one model: no weighting); ``power`` stands for one filter per exponent
        of ``power_exponents``.
    interval_s : float
        Spacing of the decimated severity series [s].
    level_noise : float
        Diffusion of the normalised level [1/sqrt(s)] (the Wiener term of the first passage).
    slope_noise : float
        Diffusion of the normalised drift [1/(s sqrt(s))].
    curvature_noise : float
        Diffusion of the drift's rate (quadratic model) [1/(s^2 sqrt(s))].
    log_level_noise, log_slope_noise : float
        The same two for the exponential model, in log units.
    measurement_floor : float
        Floor on the measurement standard deviation (fraction of the threshold).
    evidence_memory_s : float
        Time constant of the forgetting of each model's log evidence [s].
    n_draws : int
        Monte Carlo draws for the remaining-time distribution.
    confidence : float
        Central probability of the reported interval.
    seed : int
        Seed of the draws (results are reproducible).
    transform : {'identity', 'orifice'}
        Coordinate of the trend models.  ``identity``: the series normalised by the
        threshold, ``z = y / y*``.  ``orifice``: for a severity that is a force produced by
        a flow pushed through a throttling orifice (the friction circuit of the thesis's rig,
        eq. 5-9), ``z = 2 - sqrt((y* - b) / (y - b))`` with ``b`` the ``baseline``: the
        excess force over the baseline grows as the inverse square of the orifice's open
        area, so ``z`` is an affine function of the open area (z = 1 at the threshold) and a
        valve closing steadily makes it grow linearly in time, where ``y`` itself blows up.
        ``leak-orifice``: for a leakage percentage, ``z = K(y) / K(y*)`` with ``K`` the open
        area of an orifice leak that loses that share of the pump flow (``leak_law``).
    baseline : float
        ``b`` of the orifice coordinate: the severity of the unfaulted actuator (below the
        threshold).
    leak_law : LeakageOrificeLaw, optional
        The map of the ``leak-orifice`` coordinate (required by it).
    power_exponents : tuple of float
        Exponents p >= 1 of the ``power`` model (one linear filter on z^(1/p) each).
    start_level : float
        The ``power`` filters start with the first point above this level (series unit).

    References
    ----------
    Thesis eq. (5-9) (orifice flow, for the orifice coordinates).
    """

    threshold: float = 50.0
    detection_level: float = 5.0
    models: tuple[str, ...] = DEFAULT_MODELS
    interval_s: float = 0.5
    level_noise: float = 2e-3
    slope_noise: float = 2e-4
    curvature_noise: float = 2e-4
    log_level_noise: float = 5e-3
    log_slope_noise: float = 5e-3
    measurement_floor: float = 5e-3
    evidence_memory_s: float = 10.0
    n_draws: int = 3000
    confidence: float = 0.9
    seed: int = 0
    transform: str = "identity"
    baseline: float = 0.0
    leak_law: LeakageOrificeLaw | None = None
    power_exponents: tuple[float, ...] = (1.0, 2.0, 3.0, 4.0)
    start_level: float = 0.0

    def __post_init__(self) -> None:
        models = tuple(self.models) if not isinstance(self.models, str) else (self.models,)
        object.__setattr__(self, "models", models)
        bad = [m for m in models if m not in MODELS]
        if bad or not models:
            raise ParameterError(
                f"PrognosisSettings.models must be a non-empty subset of {MODELS}, got {self.models!r}"
            )
        for name in ("threshold", "detection_level", "interval_s", "evidence_memory_s"):
            v = getattr(self, name)
            if not np.isfinite(v):
                raise ParameterError(f"PrognosisSettings.{name} must be finite, got {v!r}")
        for name in ("threshold", "interval_s", "measurement_floor", "evidence_memory_s"):
            if not getattr(self, name) > 0:
                raise ParameterError(f"PrognosisSettings.{name} must be > 0, got {getattr(self, name)!r}")
        for name in ("level_noise", "slope_noise", "curvature_noise", "log_level_noise", "log_slope_noise"):
            v = getattr(self, name)
            if not (np.isfinite(v) and v >= 0):
                raise ParameterError(f"PrognosisSettings.{name} must be finite and >= 0, got {v!r}")
        if not 0.0 < self.confidence < 1.0:
            raise ParameterError(f"PrognosisSettings.confidence must be in (0, 1), got {self.confidence!r}")
        if int(self.n_draws) < 100:
            raise ParameterError(f"PrognosisSettings.n_draws must be >= 100, got {self.n_draws!r}")
        if self.transform not in TRANSFORMS:
            raise ParameterError(f"PrognosisSettings.transform must be one of {TRANSFORMS}, got {self.transform!r}")
        if not np.isfinite(self.baseline):
            raise ParameterError(f"PrognosisSettings.baseline must be finite, got {self.baseline!r}")
        if self.transform == "leak-orifice" and not isinstance(self.leak_law, LeakageOrificeLaw):
            raise ParameterError("PrognosisSettings.transform 'leak-orifice' needs a LeakageOrificeLaw as leak_law")
        if self.transform == "leak-orifice" and not 0.0 < self.threshold <= 100.0:
            raise ParameterError(
                f"PrognosisSettings.threshold must be a percentage in (0, 100], got {self.threshold!r}"
            )
        exps = tuple(float(p) for p in self.power_exponents)
        object.__setattr__(self, "power_exponents", exps)
        if not exps or not all(np.isfinite(p) and 1.0 <= p <= 10.0 for p in exps):
            raise ParameterError(f"PrognosisSettings.power_exponents must be in [1, 10], got {self.power_exponents!r}")
        if not np.isfinite(self.start_level):
            raise ParameterError(f"PrognosisSettings.start_level must be finite, got {self.start_level!r}")
        if self.transform == "orifice" and not self.baseline < self.threshold:
            raise ParameterError(
                f"PrognosisSettings.baseline ({self.baseline!r}) must be below the threshold ({self.threshold!r})"
            )

    def to_tracked(self, y: float, sd: float) -> tuple[float, float]:
        """The tracked coordinate z of a severity ``y`` and the standard deviation of z.

        Parameters
        ----------
        y : float
            Severity (series unit).
        sd : float
            Its standard deviation.
        """
        thr = self.threshold
        if self.transform == "identity":
            return y / thr, sd / thr
        if self.transform == "leak-orifice":
            law = self._law()
            k_thr = law.area(thr)[0]
            k, dk = law.area(y)
            return k / k_thr, dk * sd / k_thr
        span = thr - self.baseline
        ex = max(y - self.baseline, _ORIFICE_FLOOR * span)
        u = float(np.sqrt(span / ex))
        return 2.0 - u, 0.5 * u * sd / ex

    def from_tracked(self, z: float) -> tuple[float, float]:
        """The severity of a tracked value z and the derivative dy/dz (inverse of :meth:`to_tracked`).

        Parameters
        ----------
        z : float
            Tracked value.
        """
        thr = self.threshold
        if self.transform == "identity":
            return z * thr, thr
        if self.transform == "leak-orifice":
            law = self._law()
            k_thr = law.area(thr)[0]
            y = law.percentage(z * k_thr)
            return y, k_thr / law.area(y)[1]
        span = thr - self.baseline
        u = max(2.0 - z, float(np.sqrt(1.0 / 1e6)))  # z >= 2 is an infinitely closed orifice: cap
        return self.baseline + span / (u * u), 2.0 * span / u**3

    def _law(self) -> LeakageOrificeLaw:
        if self.leak_law is None:  # guarded in __post_init__
            raise ParameterError("PrognosisSettings.leak_law is not set")
        return self.leak_law

    def replace(self, **changes: Any) -> PrognosisSettings:
        """Copy with fields replaced."""
        return dataclasses.replace(self, **changes)


@dataclass(frozen=True)
class Prognosis:
    """One prediction of the threshold crossing.

    Attributes
    ----------
    time_s : float
        When the prediction was made.
    level, level_sd : float
        Tracked severity and its standard deviation.
    slope : float
        Tracked drift [unit/s].
    remaining_s, remaining_lo_s, remaining_hi_s : float
        Median remaining time to the threshold and its interval (inf: no crossing predicted).
    threshold : float
    """

    time_s: float
    level: float
    level_sd: float
    slope: float
    remaining_s: float
    remaining_lo_s: float
    remaining_hi_s: float
    threshold: float

    @property
    def crossing(self) -> bool:
        """True when a crossing is predicted."""
        return bool(np.isfinite(self.remaining_s))

    def message(self, unit: str = "%", quantity: str = "leakage") -> str:
        """One-line event text, e.g. ``leakage 42 % +- 3, crossing 60 % in 7.5 min [5.9, 9.8]``."""
        return format_prognosis(self, unit=unit, quantity=quantity)


def format_prognosis(p: Prognosis, unit: str = "%", quantity: str = "leakage") -> str:
    """Human-readable line for a :class:`Prognosis`.

    Parameters
    ----------
    p : Prognosis
    unit : str
        Unit of the severity (``%`` or ``N``).
    quantity : str
        Name of the severity.
    """
    sep = " " if unit and unit != "%" else " "
    head = f"{quantity} {p.level:.0f}{sep}{unit} +- {p.level_sd:.0f}"
    if p.remaining_s == 0.0:
        return f"{head}, threshold {p.threshold:g}{sep}{unit} reached"
    if not p.crossing:
        return f"{head}, no crossing of {p.threshold:g}{sep}{unit} predicted"

    def fmt(s: float) -> str:
        return "inf" if not np.isfinite(s) else f"{s / 60.0:.1f}"

    return (
        f"{head}, crossing {p.threshold:g}{sep}{unit} in {fmt(p.remaining_s)} min "
        f"[{fmt(p.remaining_lo_s)}, {fmt(p.remaining_hi_s)}]"
    )


class _TrendFilter:
    """Kalman filter of one degradation model on the tracked series z (threshold at z = 1)."""

    def __init__(self, model: str, s: PrognosisSettings, exponent: float = 1.0) -> None:
        self.model = model
        self.s = s
        self.log = model == "exponential"
        self.power = float(exponent) if model == "power" else 1.0
        self.n = 3 if model == "quadratic" else 2
        self.x = np.zeros(self.n)
        self.P = np.diag([1.0, 1e-2, 1e-4][: self.n])
        self.started = False
        # the power filters start above start_level (in the tracked coordinate)
        self.z_start = s.to_tracked(s.start_level, 0.0)[0] if model == "power" else -np.inf

    def _transition(self, dt: float) -> tuple[NDArray, NDArray]:
        s = self.s
        lvl, slo = (s.log_level_noise, s.log_slope_noise) if self.log else (s.level_noise, s.slope_noise)
        iw = np.array([[dt**3 / 3, dt**2 / 2], [dt**2 / 2, dt]])
        if self.n == 2:
            F = np.array([[1.0, dt], [0.0, 1.0]])
            Q = slo**2 * iw
        else:
            F = np.array([[1.0, dt, 0.5 * dt * dt], [0.0, 1.0, dt], [0.0, 0.0, 1.0]])
            Q = s.curvature_noise**2 * np.array(
                [[dt**5 / 20, dt**4 / 8, dt**3 / 6], [dt**4 / 8, dt**3 / 3, dt**2 / 2], [dt**3 / 6, dt**2 / 2, dt]]
            )
            Q[:2, :2] += slo**2 * iw
        Q[0, 0] += lvl**2 * dt
        return F, Q

    def _observe(self, z: float, sd: float) -> tuple[float, float, float]:
        """Internal measurement, its variance and log|dz_internal/dz| (for the likelihood)."""
        floor = self.s.measurement_floor
        if self.log:
            zz = max(z, floor)
            return float(np.log(zz)), (max(sd, floor) / zz) ** 2, -float(np.log(zz))
        if self.power != 1.0:
            zz = max(z, floor)
            u = float(zz ** (1.0 / self.power))
            du = u / (self.power * zz)  # du/dz
            return u, (du * max(sd, floor)) ** 2, float(np.log(du))
        return z, max(sd, floor) ** 2, 0.0

    def update(self, dt: float | None, z: float, sd: float) -> float | None:
        """Add a point; returns its one-step predictive log-likelihood in z units (None: not started)."""
        if not self.started and not z >= self.z_start:
            return None
        y, r, log_jac = self._observe(z, sd)
        if not self.started:
            self.x[0] = y
            self.P[0, 0] = r
            self.started = True
            return 0.0
        F, Q = self._transition(float(dt or 0.0))
        x = F @ self.x
        P = F @ self.P @ F.T + Q
        S = float(P[0, 0]) + r
        innov = y - x[0]
        ll = -0.5 * (innov * innov / S + np.log(2.0 * np.pi * S)) + log_jac
        K = P[:, 0] / S
        x = x + K * innov
        IKH = np.eye(self.n)
        IKH[:, 0] -= K
        P = IKH @ P @ IKH.T + r * np.outer(K, K)  # Joseph form
        self.x = x
        self.P = 0.5 * (P + P.T)
        return float(ll)

    @property
    def level(self) -> tuple[float, float, float]:
        """(level, sd, slope) in normalised units."""
        lv, sd, sl = float(self.x[0]), float(np.sqrt(max(self.P[0, 0], 0.0))), float(self.x[1])
        if not self.started:
            return np.nan, np.nan, np.nan
        if self.log:
            e = float(np.exp(lv))
            return e, e * sd, e * sl
        if self.power != 1.0:
            u = max(lv, 0.0)
            dz = self.power * u ** (self.power - 1.0)
            return u**self.power, dz * sd, dz * sl
        return lv, sd, sl

    def draw_remaining(self, n: int, rng: np.random.Generator) -> NDArray[np.float64]:
        """Samples of the remaining time to the threshold (z = 1) [s]; inf = never."""
        if n <= 0:
            return np.empty(0)
        thr = 0.0 if self.log else 1.0
        try:
            L = np.linalg.cholesky(self.P + 1e-18 * np.eye(self.n))
        except np.linalg.LinAlgError:
            w, V = np.linalg.eigh(self.P)
            L = V * np.sqrt(np.maximum(w, 0.0))
        draws = self.x[None, :] + rng.standard_normal((n, self.n)) @ L.T
        d = thr - draws[:, 0]
        b = draws[:, 1].copy()
        if self.n == 3:
            c = draws[:, 2]
            with np.errstate(invalid="ignore", divide="ignore"):
                disc = b * b + 2.0 * c * d
                quad = np.where(disc >= 0, (-b + np.sqrt(np.maximum(disc, 0.0))) / np.where(c == 0, 1.0, c), np.inf)
                lin = np.where(b > 0, d / np.where(b == 0, 1.0, b), np.inf)
                tau_det = np.where(np.abs(c) > 1e-15, quad, lin)
            tau_det = np.where((tau_det > 0) & np.isfinite(tau_det), tau_det, np.inf)
            with np.errstate(divide="ignore", invalid="ignore"):
                b = np.where(np.isfinite(tau_det), d / tau_det, -1.0)  # equivalent mean drift
        tau = np.full(n, np.inf)
        pos = (b > 0) & (d > 0)
        lvl = self.s.log_level_noise if self.log else self.s.level_noise
        sig2 = max(lvl**2, 1e-12)
        if pos.any():
            tau[pos] = rng.wald(d[pos] / b[pos], d[pos] ** 2 / sig2)
        tau[d <= 0] = 0.0
        return tau


class DegradationTracker:
    """Online tracker of a severity series with threshold-crossing prediction.

    Runs one Kalman filter per degradation model and weights them by their recent predictive
    likelihood (log evidence forgotten with time constant ``evidence_memory_s``), as an IMM
    weights its mode filters; the remaining-time distribution is the weighted mixture.

    Parameters
    ----------
    settings : PrognosisSettings, optional

    Examples
    --------
    >>> from ehafdd.prognosis import DegradationTracker, PrognosisSettings
    >>> tr = DegradationTracker(PrognosisSettings(threshold=50.0, models=("linear",)))
    >>> for k in range(120):
    ...     tr.update(float(k), 10.0 + 0.1 * k, 0.5)
    >>> p = tr.predict()
    >>> bool(abs(p.remaining_s - (50.0 - 21.9) / 0.1) < 30.0)
    True
    """

    def __init__(self, settings: PrognosisSettings | None = None) -> None:
        self.settings = PrognosisSettings() if settings is None else settings
        s = self.settings
        self.filters = [
            _TrendFilter(m, s, p) for m in s.models for p in (s.power_exponents if m == "power" else (1.0,))
        ]
        self.log_evidence = np.zeros(len(self.filters))
        self.t: float | None = None
        self.n_updates = 0
        self.detected = False
        self._rng = np.random.default_rng(self.settings.seed)

    @property
    def weights(self) -> NDArray[np.float64]:
        """Current model weights (sum to 1), in the order of ``settings.models`` (``power``: one
        per exponent); a filter that has not started has weight 0."""
        on = np.array([f.started for f in self.filters])
        if not on.any():
            return np.full(len(self.filters), 1.0 / len(self.filters))
        le = np.where(on, self.log_evidence, -np.inf)
        w = np.exp(le - np.max(le))
        return w / w.sum()

    @property
    def level(self) -> float:
        """Tracked severity in the series' unit (weighted over the models; NaN before data)."""
        if self.t is None:
            return float("nan")
        lv = np.array([f.level[0] for f in self.filters])
        w = self.weights
        if not np.isfinite(lv[w > 0]).all():
            return float("nan")
        return self.settings.from_tracked(float(w[w > 0] @ lv[w > 0]))[0]

    def update(self, t: float, y: float, sd: float = 0.0) -> None:
        """Add one point of the severity series (NaN points are skipped).

        Parameters
        ----------
        t : float
            Time [s].
        y : float
            Severity.
        sd : float
            Its standard deviation.
        """
        if not (np.isfinite(t) and np.isfinite(y)):
            return
        z, zsd = self.settings.to_tracked(float(y), float(sd) if np.isfinite(sd) else 0.0)
        if self.t is not None:
            dt = float(t) - self.t
            if dt < 0:
                raise EhafddError(f"prognosis: time must increase, got {t} after {self.t}")
        else:
            dt = None
        out = [f.update(dt, z, zsd) for f in self.filters]
        if dt is not None and all(ll is not None for ll in out):
            forget = float(np.exp(-dt / self.settings.evidence_memory_s))
            self.log_evidence = forget * self.log_evidence + np.array(out, dtype=float)
        self.t = float(t)
        self.n_updates += 1
        self.detected = self.detected or self.level > self.settings.detection_level

    def predict(self) -> Prognosis:
        """Predict the threshold crossing from the current state."""
        s = self.settings
        thr = s.threshold
        if self.t is None:
            return Prognosis(np.nan, np.nan, np.nan, np.nan, np.nan, np.nan, np.nan, thr)
        w = self.weights
        lv = np.array([f.level for f in self.filters])
        if not np.isfinite(lv[w > 0]).all():
            return Prognosis(self.t, np.nan, np.nan, np.nan, np.nan, np.nan, np.nan, thr)
        lv = np.where(w[:, None] > 0, lv, 0.0)
        level, dydz = s.from_tracked(float(w @ lv[:, 0]))
        level_sd = float(np.sqrt(w @ (lv[:, 1] ** 2 + (lv[:, 0] - w @ lv[:, 0]) ** 2))) * dydz
        slope = float(w @ lv[:, 2]) * dydz
        counts = np.floor(w * s.n_draws).astype(int)
        counts[np.argmax(w)] += int(s.n_draws) - counts.sum()
        tau = np.concatenate([f.draw_remaining(int(c), self._rng) for f, c in zip(self.filters, counts, strict=True)])
        lo_q, hi_q = 0.5 - s.confidence / 2, 0.5 + s.confidence / 2
        # inverted-CDF quantiles (the smallest draw whose empirical CDF reaches q): no
        # interpolation, so never-crossing draws (inf) stay inf
        n = tau.size
        ks = [min(max(int(np.ceil(q * n)) - 1, 0), n - 1) for q in (0.5, lo_q, hi_q)]
        part = np.partition(tau, ks)
        med, lo, hi = (float(part[k]) for k in ks)
        return Prognosis(self.t, level, level_sd, slope, med, lo, hi, thr)


@dataclass(frozen=True)
class PrognosisTrack:
    """Prognoses over a run.

    Attributes
    ----------
    time_s, level, level_sd, remaining_s, remaining_lo_s, remaining_hi_s : ndarray
        One row per decimated point.
    detected : ndarray of bool
        Whether the level had exceeded ``detection_level`` (prognoses are issued from then on).
    settings : PrognosisSettings
    """

    time_s: NDArray[np.float64]
    level: NDArray[np.float64]
    level_sd: NDArray[np.float64]
    remaining_s: NDArray[np.float64]
    remaining_lo_s: NDArray[np.float64]
    remaining_hi_s: NDArray[np.float64]
    detected: NDArray[np.bool_]
    settings: PrognosisSettings

    def to_pandas(self) -> pd.DataFrame:
        """One row per point: time, level, its sd, remaining time and interval, detected."""
        return pd.DataFrame(
            {
                "t": self.time_s,
                "level": self.level,
                "level_sd": self.level_sd,
                "remaining_s": self.remaining_s,
                "remaining_lo_s": self.remaining_lo_s,
                "remaining_hi_s": self.remaining_hi_s,
                "detected": self.detected,
            }
        )

    @property
    def first_prognosis_s(self) -> float:
        """Time of the first finite prognosis after detection (t_P), NaN if none."""
        m = self.detected & np.isfinite(self.remaining_s)
        return float(self.time_s[np.argmax(m)]) if m.any() else np.nan

    def plot(self, ax: Any = None, true_eol_s: float | None = None, path: str | None = None) -> Any:
        """Predicted crossing time vs time (with interval) and the true one; returns the axes."""
        import matplotlib.pyplot as plt

        if ax is None:
            fig, ax = plt.subplots(figsize=(8, 4), layout="constrained")
        else:
            fig = ax.figure
        t = self.time_s
        m = self.detected & np.isfinite(self.remaining_s) & (self.remaining_s > 0)  # not once reached
        ax.plot(t[m] / 60, (t[m] + self.remaining_s[m]) / 60, color="C0", label="predicted crossing")
        hi = np.where(np.isfinite(self.remaining_hi_s), self.remaining_hi_s, np.nan)
        ax.fill_between(
            t[m] / 60,
            (t[m] + self.remaining_lo_s[m]) / 60,
            (t[m] + hi[m]) / 60,
            color="C0",
            alpha=0.2,
            lw=0,
            label=f"{self.settings.confidence:.0%} interval",
        )
        if true_eol_s is not None and np.isfinite(true_eol_s):
            ax.axhline(true_eol_s / 60, color="k", ls="--", lw=1, label="true crossing")
        ax.set_xlabel("time [min]")
        ax.set_ylabel("crossing time [min]")
        ax.grid(alpha=0.3)
        ax.legend(loc="best", fontsize=8)
        if path is not None:
            save_figure(fig, path, dpi=120)
        return ax


def track_prognosis(
    t: ArrayLike, severity: ArrayLike, severity_sd: ArrayLike | None = None, settings: PrognosisSettings | None = None
) -> PrognosisTrack:
    """Decimate a per-sample severity series and run the tracker over it.

    Parameters
    ----------
    t : array_like
        Sample times [s].
    severity : array_like
        Severity per sample (NaN where undefined).
    severity_sd : array_like, optional
        Its standard deviation per sample.
    settings : PrognosisSettings, optional

    Returns
    -------
    PrognosisTrack
    """
    s = PrognosisSettings() if settings is None else settings
    tt = np.asarray(t, dtype=float)
    y = np.asarray(severity, dtype=float)
    sd = np.zeros_like(y) if severity_sd is None else np.asarray(severity_sd, dtype=float)
    if tt.size == 0:
        e = np.empty(0)
        return PrognosisTrack(e, e, e, e, e, e, np.empty(0, bool), s)
    edges = np.arange(tt[0], tt[-1] + s.interval_s, s.interval_s)
    idx = np.searchsorted(tt, edges[1:], side="left") - 1
    idx = idx[(idx >= 0)]
    tr = DegradationTracker(s)
    rows = []
    detected = False
    for i in idx:
        tr.update(float(tt[i]), float(y[i]), float(sd[i]))
        if tr.t is None:
            continue
        detected = tr.detected
        if detected:
            p = tr.predict()
        else:
            p = Prognosis(tr.t, tr.level, np.nan, np.nan, np.nan, np.nan, np.nan, s.threshold)
        rows.append((p.time_s, p.level, p.level_sd, p.remaining_s, p.remaining_lo_s, p.remaining_hi_s, detected))
    arr = np.array([r[:6] for r in rows], dtype=float).reshape(-1, 6)
    det = np.array([r[6] for r in rows], dtype=bool)
    return PrognosisTrack(arr[:, 0], arr[:, 1], arr[:, 2], arr[:, 3], arr[:, 4], arr[:, 5], det, s)


def phm08_score(predicted_remaining_s: ArrayLike, true_remaining_s: ArrayLike) -> float:
    """PHM08 asymmetric score of remaining-time predictions (d in minutes; lower is better).

    Parameters
    ----------
    predicted_remaining_s, true_remaining_s : array_like
        Predicted and true remaining times [s].
    """
    d = (np.asarray(predicted_remaining_s, dtype=float) - np.asarray(true_remaining_s, dtype=float)) / 60.0
    d = d[np.isfinite(d)]
    return float(np.sum(np.where(d < 0, np.exp(-d / 13.0) - 1.0, np.exp(d / 10.0) - 1.0)))


@dataclass(frozen=True)
class PrognosisScore:
    """Prognostic scores of one run.

    Attributes
    ----------
    t_detect_s, t_p_s, t_eol_s, t_lambda_s : float
        Detection (first level above the detection level), first prognosis, true
        end of life (threshold crossing), evaluation time t_lambda.
    predicted_remaining_s, true_remaining_s : float
        At t_lambda.
    alpha_lambda : bool
        Prediction within +-alpha of the truth at t_lambda.
    relative_accuracy : float
    phm08 : float
        Over the predictions between t_P and t_EoL.
    alpha, lam : float
    """

    t_detect_s: float
    t_p_s: float
    t_eol_s: float
    t_lambda_s: float
    predicted_remaining_s: float
    true_remaining_s: float
    alpha_lambda: bool
    relative_accuracy: float
    phm08: float
    alpha: float
    lam: float

    def to_dict(self) -> dict[str, Any]:
        """Plain dictionary (JSON friendly)."""
        return dataclasses.asdict(self)


def score_prognosis(track: PrognosisTrack, t_eol_s: float, alpha: float = 0.2, lam: float = 0.5) -> PrognosisScore:
    """Alpha-lambda, relative accuracy and PHM08 score of a track against the true crossing.

    Parameters
    ----------
    track : PrognosisTrack
    t_eol_s : float
        True time at which the severity crosses the threshold [s].
    alpha : float
        Accuracy cone half-width (fraction of the true remaining time).
    lam : float
        Fraction of the way from t_P to t_EoL at which to evaluate.

    Returns
    -------
    PrognosisScore

    References
    ----------
    Saxena et al. (2010), Sections 5-6 (alpha-lambda, relative accuracy); PHM08 challenge score.
    """
    t = track.time_s
    det = track.detected
    t_detect = float(t[np.argmax(det)]) if det.any() else np.nan
    t_p = track.first_prognosis_s
    nan = np.nan
    if not (np.isfinite(t_p) and np.isfinite(t_eol_s)) or t_p >= t_eol_s:
        return PrognosisScore(t_detect, t_p, float(t_eol_s), nan, nan, nan, False, nan, nan, alpha, lam)
    t_lam = t_p + lam * (t_eol_s - t_p)
    i = int(np.searchsorted(t, t_lam, side="right") - 1)
    pred = float(track.remaining_s[i])
    true = float(t_eol_s - t[i])
    ok = bool(np.isfinite(pred) and abs(pred - true) <= alpha * true)
    ra = float(1.0 - abs(true - pred) / true) if np.isfinite(pred) else -np.inf
    m = (t >= t_p) & (t < t_eol_s)
    rp = np.where(np.isfinite(track.remaining_s[m]), track.remaining_s[m], np.nan)
    phm = phm08_score(rp, t_eol_s - t[m]) if m.any() else nan
    return PrognosisScore(t_detect, t_p, float(t_eol_s), float(t[i]), pred, true, ok, ra, phm, alpha, lam)


def summarise_scores(scores: Sequence[PrognosisScore]) -> dict[str, float]:
    """Share of runs meeting alpha-lambda, mean relative accuracy and total PHM08 score.

    Parameters
    ----------
    scores : sequence of PrognosisScore
    """
    n = len(scores)
    if n == 0:
        return {"n": 0, "alpha_lambda_share": np.nan, "relative_accuracy_mean": np.nan, "phm08_total": np.nan}
    ra = np.array([s.relative_accuracy for s in scores], dtype=float)
    phm = np.array([s.phm08 for s in scores], dtype=float)
    return {
        "n": n,
        "alpha_lambda_share": float(np.mean([s.alpha_lambda for s in scores])),
        "relative_accuracy_mean": float(np.nanmean(np.where(np.isfinite(ra), ra, np.nan)))
        if np.isfinite(ra).any()
        else np.nan,
        "phm08_total": float(np.nansum(phm)),
    }
