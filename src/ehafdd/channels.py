"""Channel validity: what no working sensor of the rig can produce, and the sampling tolerance.

One rule, used by the log readers (:mod:`ehafdd.io`) and by the library entry points
(:func:`ehafdd.measurements.check_run`): a sample is refused only when no working
sensor could have produced it --

* a non-finite value (inf always; NaN unless the caller masks missing samples);
* a chamber pressure beyond the +-2500 psi full scale of the transducers (Section 4.1)
  by more than their 1 % error band, a differential pressure beyond twice that;
* a speed command beyond the motor's range, 3000 RPM (the +-10 V command scale) + 5 %;
* a position farther from mid-stroke than the stroke limit: half the actuator's stroke
  plus the position sensor's 1 % error band (:func:`stroke_limit`), where the stroke is
  known -- the parameter file's ``[rig] stroke``, or the calibrated rig's 1.35 m for the
  Table 6-1 geometry (+-0.682 m) -- and never more than ``V0 / A``.  Without a known
  stroke that bound is the limit: the filter model's chamber volumes ``V0 +- A x``
  (eqs. 5-3/5-4, 6-4) stay positive only while ``|x| < V0 / A`` (0.711 m with the thesis
  parameters).  :class:`ChannelLimits` ``stroke_m`` sets a limit directly.

Readings that are wrong but possible -- a bias, a drift, a stuck value, a glitch inside
the full scale -- pass: they are for the diagnosis to see, not for the reader to hide.

The sampling tolerance :data:`RATE_TOL` / :data:`JITTER_TOL` is the one both the readers
and :func:`~ehafdd.measurements.check_run` apply: the filters are discretised at the
model's T, and a log whose median step differs from T by more than ``RATE_TOL`` (or
whose steps scatter by more than ``JITTER_TOL`` of the median step) is refused with a
hint to resample.  The values are set by what the filters tolerate, measured on Test 1
(IMM-EKF and IMM-SVSF-VBL, six noise seeds; the run simulated at a true step T(1 + e)
but diagnosed at T, or sampled at k T + u_k, u_k uniform in +-J T): the mean accuracy of
IMM-SVSF-VBL was 0.871 at e = 0, 0.869 at 0.1 %, 0.873 at 1 % and 0.858 at 3 %, and 0.92
-0.95 for J up to 25 % (steps off by up to 50 %), all within the seed-to-seed spread (standard
error of a six-seed mean about 0.035); IMM-EKF did not move.  ``RATE_TOL = 0.01`` keeps a
factor three below the largest rate error tried without loss, and below the 3.5 % gap
between the closest steady velocities of two conditions at the Test 1 speed (eq. 6-4),
which a rate error shifts one-for-one; ``JITTER_TOL = 0.25`` accepts steps within 25 % of
the median (half the tried range) and still refuses a dropped sample (a step of 2 T).  The
table is in ``docs/data-formats.md``.

References
----------
Thesis Section 4.1 (transducers, 2500 psi), eqs. (5-3), (5-4) and (6-4) (chamber volumes).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .errors import DataError
from .params import CALIBRATED_RIG_STROKE_M, default_params

__all__ = [
    "PSI_PA",
    "VOLT_RAD_S",
    "PRESSURE_FULL_SCALE_PA",
    "RATE_TOL",
    "JITTER_TOL",
    "MAX_SAMPLE_RATE_HZ",
    "ChannelLimits",
    "POSITION_MARGIN",
    "stroke_limit",
    "first_violation",
    "check_channels",
    "check_sampling",
]

#: One pound-force per square inch in pascal (exact: 0.45359237 kg * 9.80665 m/s^2 / 0.0254^2 m^2).
PSI_PA = 0.45359237 * 9.80665 / 0.0254**2
#: Motor command scale of the rig: +-10 V = +-3000 RPM, in rad/s per volt.
VOLT_RAD_S = 3000.0 * 2.0 * math.pi / 60.0 / 10.0
#: Full scale of each chamber pressure transducer [Pa] (2500 psi, Section 4.1).
PRESSURE_FULL_SCALE_PA = 2500.0 * PSI_PA
#: Relative tolerance of a log's median sampling step against the model's T.
RATE_TOL = 0.01
#: Relative tolerance of every sampling step against the median step.
JITTER_TOL = 0.25
#: Highest sample rate accepted anywhere (simulation, resampling) [Hz]: 1 MHz, a hundred
#: times the rig's 10 kHz; beyond it a request is a typing error, not a test rig.
MAX_SAMPLE_RATE_HZ = 1e6

_UNITS = {"omega_cmd": "rad/s", "position_m": "m", "delta_p_pa": "Pa", "p_a_pa": "Pa", "p_b_pa": "Pa"}


@dataclass(frozen=True)
class ChannelLimits:
    """Physical limits of the rig's channels (checked after unit conversion, SI units).

    Parameters
    ----------
    pressure_range_pa : float
        Full scale of each chamber pressure sensor [Pa]; default 2500 psi (Section 4.1).
    pressure_margin : float
        Relative margin on the full scale (default 1 %, the sensors' error band).
    speed_limit_rad_s : float
        Largest speed command a working drive accepts [rad/s]; default 3000 RPM + 5 %.
    stroke_m : float or None
        Stroke limit [m]: largest ``|position|`` from mid-stroke.  None means
        :func:`stroke_limit` of the parameters (half the known stroke plus 1 %, else
        ``V0 / A``).
    n_conditions : int
        Condition labels must be integers in ``1..n_conditions``.
    """

    pressure_range_pa: float = PRESSURE_FULL_SCALE_PA
    pressure_margin: float = 0.01
    speed_limit_rad_s: float = 1.05 * 3000.0 * 2.0 * math.pi / 60.0
    stroke_m: float | None = None
    n_conditions: int = 9

    def __post_init__(self) -> None:
        for name in ("pressure_range_pa", "pressure_margin", "speed_limit_rad_s", "stroke_m"):
            v = getattr(self, name)
            if v is None and name == "stroke_m":
                continue
            if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v) or v < 0:
                raise DataError(f"limits.{name}: must be a finite number >= 0, got {v!r}")
            if name != "pressure_margin" and v == 0:
                raise DataError(f"limits.{name}: must be > 0, got {v!r}")

    def stroke(self, params: Any = None) -> float:
        """The stroke limit [m]: ``stroke_m``, else :func:`stroke_limit` of ``params`` (default: thesis).

        Parameters
        ----------
        params : EHAParams, optional
            Parameters giving the stroke (``[rig] stroke``) and ``V0 / A``.
        """
        if self.stroke_m is not None:
            return float(self.stroke_m)
        return stroke_limit(params)

    def bound(self, canon: str, stroke_m: float) -> tuple[float, str] | None:
        """Largest admissible ``|value|`` of channel ``canon`` and its description (None: unbounded).

        Parameters
        ----------
        canon : str
            Canonical channel name.
        stroke_m : float
            Stroke limit [m] (:meth:`stroke`).
        """
        pmax = self.pressure_range_pa * (1 + self.pressure_margin)
        fs_psi = self.pressure_range_pa / PSI_PA
        if canon in ("p_a_pa", "p_b_pa"):
            return pmax, f"the +-{fs_psi:.4g} psi sensor full scale"
        if canon == "delta_p_pa":
            return 2 * pmax, f"twice the +-{fs_psi:.4g} psi sensor full scale"
        if canon == "omega_cmd":
            return self.speed_limit_rad_s, f"the motor's {self.speed_limit_rad_s:.4g} rad/s range"
        if canon == "position_m":
            return stroke_m, f"the {stroke_m:.4g} m stroke limit from mid-stroke"
        return None


#: Error band of the position sensor, relative to the half stroke: a reading at an end stop
#: (the simulator's contact spring gives way by about 0.05 mm at the relief pressure) plus
#: the sensor's error stays inside it.
POSITION_MARGIN = 0.01


def stroke_limit(params: Any = None) -> float:
    """Largest ``|position|`` from mid-stroke [m] a working position sensor can read.

    Half the actuator's stroke times ``1 + POSITION_MARGIN`` where the stroke is known:
    the parameter file's ``[rig] stroke``, else the calibrated rig's
    :data:`~ehafdd.params.CALIBRATED_RIG_STROKE_M` when the actuator has the Table 6-1
    chamber volume and piston area (the rig was built for that geometry).  Never more
    than ``V0 / A``, where the chamber volumes ``V0 -+ A x`` of eqs. (5-3)/(5-4) reach
    zero; that is also the limit when the stroke is unknown (another geometry, or a
    ``[rig] stroke`` of 0, meaning no end stops).

    Parameters
    ----------
    params : EHAParams, optional
        Default: the thesis parameters.

    References
    ----------
    Eqs. (5-3), (5-4) (chamber volumes) and Table 6-1 (V0, A).

    Examples
    --------
    >>> round(stroke_limit(), 4)  # the calibrated rig: 1.35 m / 2 + 1 %
    0.6818
    """
    thesis = default_params()
    p = thesis if params is None else params
    act = p.actuator
    v0a = float(act.chamber_volume / act.piston_area)
    full = p.rig.get("stroke")
    if full is None and (act.chamber_volume, act.piston_area) == (
        thesis.actuator.chamber_volume,
        thesis.actuator.piston_area,
    ):
        full = CALIBRATED_RIG_STROKE_M
    if not full:
        return v0a
    return min(0.5 * float(full) * (1.0 + POSITION_MARGIN), v0a)


def first_violation(
    canon: str, values: NDArray[np.float64], limits: ChannelLimits, stroke_m: float, allow_nan: bool = False
) -> tuple[int, str] | None:
    """First sample of channel ``canon`` no working sensor can produce, as (index, problem).

    Parameters
    ----------
    canon : str
        Canonical channel name (``omega_cmd``, ``position_m``, ``delta_p_pa``, ``p_a_pa``, ``p_b_pa``).
    values : ndarray
        Values in SI units.
    limits : ChannelLimits
    stroke_m : float
        Stroke limit [m] (:meth:`ChannelLimits.stroke`).
    allow_nan : bool
        NaN marks a missing sample (masked by the filters) instead of an error.

    Returns
    -------
    (int, str) or None
        Index of the first bad sample and a description without file or column name.
    """
    a = np.asarray(values, dtype=float)
    fin = np.isfinite(a)
    if not fin.all():
        inf = np.isinf(a)
        if inf.any():
            return int(np.argmax(inf)), "infinite value"
        if not allow_nan:
            return int(np.argmax(~fin)), "NaN / empty value"
    b = limits.bound(canon, stroke_m)
    if b is None:
        return None
    bound, what = b
    with np.errstate(invalid="ignore"):
        bad = np.abs(a) > bound
    if bad.any():
        i = int(np.argmax(bad))
        return i, f"value {a[i]:.6g} {_UNITS.get(canon, '')} beyond {what} (no working sensor reads this; wrong unit?)"
    return None


def check_channels(
    columns: Mapping[str, NDArray[np.float64]],
    limits: ChannelLimits | None = None,
    params: Any = None,
    allow_nan: frozenset[str] = frozenset(),
    row0: int = 0,
    source: str = "run",
) -> None:
    """Raise :class:`~ehafdd.errors.DataError` at the first impossible sample of any channel.

    Parameters
    ----------
    columns : mapping of canonical name to ndarray
        Channels in SI units; names without a rule (``t``) are skipped.
    limits : ChannelLimits, optional
    params : EHAParams, optional
        For the default stroke limit ``V0 / A``.
    allow_nan : frozenset of str
        Channels in which NaN means a missing sample.
    row0 : int
        Row number of the first value (for the message).
    source : str
        What the message names (a file name, or ``run``).
    """
    lim = limits or ChannelLimits()
    stroke = lim.stroke(params)
    for canon, a in columns.items():
        if canon not in _UNITS:
            continue
        hit = first_violation(canon, a, lim, stroke, allow_nan=canon in allow_nan)
        if hit is not None:
            i, what = hit
            raise DataError(f"{source}: column '{canon}': {what} at row {row0 + i}")


def check_sampling(median_step_s: float, sample_time_s: float) -> bool:
    """True when ``median_step_s`` is within :data:`RATE_TOL` of the model's ``sample_time_s``.

    Parameters
    ----------
    median_step_s : float
        Median sampling step of a log [s].
    sample_time_s : float
        The model's T [s].
    """
    return abs(median_step_s - sample_time_s) <= RATE_TOL * sample_time_s
