r"""Isolation of sensor faults from actuator faults: redundancy tests that name a faulty sensor.

The bank of mode filters compares the measurements with nine actuator conditions; a
faulty sensor makes it either name a wrong condition or (with the novelty test,
:mod:`ehafdd.novelty`) answer "unknown".  The tests here use the redundancy among the
logged channels and the physics of the actuator that holds in *every* condition, so they
separate "a sensor is wrong" from "the actuator is in a condition outside the nine":

``consistency`` (needs ``delta_p_pa`` and both port pressures)
    :math:`r_{dp} = \Delta P_{meas} - (P_{a,meas} - P_{b,meas})` is zero (noise only)
    for healthy transducers.  Its trailing window mean beyond the threshold names
    ``delta_p`` (unless a port test below names ``p_a`` / ``p_b``).
``floor`` (needs both port pressures)
    The check valves hold the low-pressure chamber at the charge (accumulator) pressure
    :math:`P_r` whenever the piston is driven (the make-up balance of the two chambers;
    :func:`ehafdd.plant.rig_steady_state`).  While chamber a is clearly the low side
    (:math:`P_b - P_a >` ``floor_margin_pa``) the window mean of :math:`P_{a,meas} - P_r`
    is noise only from below (``floor_p_a_low``: the check valves open before the chamber
    falls under the charge pressure); from above (``floor_p_a_high``) the low side can
    rise in some conditions (stick-slip of the seals keeps both chambers pressurised), so
    that bound is the calibrated one.  Beyond either it names ``p_a`` (and ``p_b`` alike).
    A bias, gain or drift of one port transducer shows here whenever its chamber is the
    low side.
``glitch`` (position)
    The piston's acceleration is bounded by the largest force over the mass,
    :math:`|a| \le (A\,\Delta P_{max} + F_{ext})/M`; the second difference of the encoder
    reading :math:`|x_{k+1} - 2x_k + x_{k-1}|` is bounded by :math:`|a|_{max}\,dt^2` plus
    noise.  A larger one is a glitch: ``position`` is named for ``hold_s``.
``stuck``
    A reading that repeats exactly over ``stuck_samples`` samples, while the sensor's own
    noise (and, for the encoder, the commanded motion: the pump speed command beyond
    ``stuck_min_speed_rad_s``) makes that impossible.
``noise``
    A noise estimate of each channel from its mean absolute second difference over the
    window (:math:`\hat\sigma = \sqrt{\pi/2}\,\overline{|\Delta^2 s|}/\sqrt 6` for white
    Gaussian noise on a signal that is smooth at the sample rate), against the sensor's
    nominal noise.
``dropout``
    NaN samples (the reader and :func:`ehafdd.measurements.check_run` pass them with
    ``missing='predict'``).

Thresholds are the (1 - alpha) quantiles of each statistic on development runs of the
normal and the nine named conditions (:func:`calibrate_isolation`), never below a noise
floor of ``floor_sigmas`` standard deviations of the statistic for the nominal sensors
(the simulated healthy transducers give an exactly consistent ``delta_p``, so a quantile
alone would be zero).  The model-based residuals (flow balance against the pressure
dynamics, force balance) depend on the actuator's condition, which is unknown; they are
the innovations of the bank's filters and enter through the novelty test.

References
----------
Isermann, *Fault-Diagnosis Systems*, Springer 2006, Chapter 10 (parity equations) and
Section 17.2 (sensor-fault isolation by analytical redundancy).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
import pandas as pd
from numpy.typing import NDArray

from .errors import ParameterError
from .schema import SENSOR_NAMES

__all__ = [
    "IsolationConfig",
    "IsolationResult",
    "TEST_NAMES",
    "isolation_statistics",
    "isolate_sensor_faults",
    "calibrate_isolation",
    "drop_flagged",
    "StreamingIsolation",
]

#: names of the tests (keys of :attr:`IsolationConfig.thresholds`)
TEST_NAMES = (
    "consistency",
    "floor_p_a_low",
    "floor_p_a_high",
    "floor_p_b_low",
    "floor_p_b_high",
    "glitch",
    "noise_delta_p",
    "noise_p_a",
    "noise_p_b",
    "noise_position",
)
_CHANNEL = {"delta_p": "delta_p_pa", "p_a": "p_a_pa", "p_b": "p_b_pa", "position": "position_m"}
#: the second difference of white noise has variance 6 sigma^2
_D2 = math.sqrt(6.0)
_SQRT_HALF_PI = math.sqrt(math.pi / 2.0)


def _nominal_noise() -> dict[str, float]:
    from .plant.faults import sensor_noise_std
    from .plant.sensors import SensorParams

    sp = SensorParams()
    return {s: sensor_noise_std(s, sp) for s in SENSOR_NAMES}


def _charge_pressure() -> float:
    from .plant.rig import RigParams

    return float(RigParams().accumulator_pressure)


def _max_acceleration() -> float:
    from .plant.rig import RigParams

    r = RigParams()
    # relief pressure (with its override margin) on the piston, plus the largest external
    # load the disturbance schema allows, over the mass
    return float((r.piston_area * 1.05 * r.relief_pressure + 2.0e3) / r.mass)


@dataclass(frozen=True)
class IsolationConfig:
    """Settings and thresholds of the sensor-fault tests (module docstring).

    Parameters
    ----------
    thresholds : mapping of str to float
        One bound per test of :data:`TEST_NAMES` (statistic units: Pa for ``consistency``
        and ``floor_*``, m for ``glitch``, a ratio to the nominal noise for ``noise_*``).
        Missing tests use the noise floor.
    window : int
        Trailing window of the mean and noise statistics [samples].
    stuck_samples : int
        Exactly repeated readings that make a channel "stuck" [samples].
    stuck_min_speed_rad_s : float
        The encoder is "stuck" only while the pump speed command exceeds this [rad/s]
        (a healthy encoder reads a constant value at rest).
    hold_s : float
        A glitch flag is held this long after the glitch [s] (the window tests carry
        their own memory).
    floor_margin_pa : float
        A chamber is the low side while the other is higher by this much [Pa].
    charge_pressure_pa : float or None
        Charge (accumulator) pressure P_r [Pa]; None: the rig's 40 psi.
    nominal_noise : mapping of str to float or None
        White-noise standard deviation of each sensor [Pa or m]; None: the sensor model's.
    max_acceleration_m_s2 : float or None
        Physical bound on the piston acceleration [m/s^2]; None: relief pressure (plus a
        2 kN load) on the piston over the mass.
    floor_sigmas : float
        Smallest threshold, in standard deviations of each statistic for nominal sensors.
    false_alarm : float
        Per-sample false-alarm probability the thresholds were calibrated for (all tests
        together; documentation of their origin).
    source : str
        ``"calibrated"`` or ``"floor"`` (noise floors only).
    """

    thresholds: Mapping[str, float] = field(default_factory=dict)
    window: int = 200
    stuck_samples: int = 50
    stuck_min_speed_rad_s: float = 20.0
    hold_s: float = 0.02
    floor_margin_pa: float = 1.0e5
    charge_pressure_pa: float | None = None
    nominal_noise: Mapping[str, float] | None = None
    max_acceleration_m_s2: float | None = None
    floor_sigmas: float = 6.0
    false_alarm: float = 0.001
    source: str = "floor"

    def __post_init__(self) -> None:
        th = dict(self.thresholds)
        for k, v in th.items():
            if k not in TEST_NAMES:
                from .params import suggest

                raise ParameterError(f"isolation: unknown test {k!r}{suggest(str(k), TEST_NAMES)}")
            if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v) or v <= 0:
                raise ParameterError(f"isolation: threshold {k} must be a finite number > 0, got {v!r}")
        object.__setattr__(self, "thresholds", {k: float(v) for k, v in th.items()})
        for name in ("window", "stuck_samples"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 3:
                raise ParameterError(f"isolation: {name} must be an integer >= 3, got {v!r}")
        for name in ("stuck_min_speed_rad_s", "hold_s", "floor_margin_pa", "floor_sigmas"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v) or v < 0:
                raise ParameterError(f"isolation: {name} must be a finite number >= 0, got {v!r}")
        if not 0 < self.false_alarm < 1:
            raise ParameterError(f"isolation: false_alarm must be in (0, 1), got {self.false_alarm!r}")
        if self.source not in ("calibrated", "floor"):
            raise ParameterError(f"isolation: source must be 'calibrated' or 'floor', got {self.source!r}")

    # ---------------------------------------------------------------- resolved constants

    @property
    def noise(self) -> dict[str, float]:
        """Nominal noise standard deviation per sensor [Pa or m]."""
        base = _nominal_noise()
        if self.nominal_noise is not None:
            base.update({k: float(v) for k, v in self.nominal_noise.items()})
        return base

    @property
    def charge_pa(self) -> float:
        """Charge pressure P_r [Pa]."""
        return _charge_pressure() if self.charge_pressure_pa is None else float(self.charge_pressure_pa)

    @property
    def a_max(self) -> float:
        """Acceleration bound [m/s^2]."""
        return _max_acceleration() if self.max_acceleration_m_s2 is None else float(self.max_acceleration_m_s2)

    def floors(self, dt: float) -> dict[str, float]:
        """Noise floor of each threshold for nominal sensors at sample period ``dt`` [s].

        Parameters
        ----------
        dt : float
            Sample period [s].
        """
        s = self.noise
        k, n = self.floor_sigmas, self.window
        # relative standard error of the mean-absolute sigma estimate: sqrt(pi/2 - 1) / sqrt(n)
        # = 0.756 / sqrt(n) for independent Gaussian samples, inflated (x 1.6) by the
        # correlation of neighbouring second differences
        noise_ratio = 1.0 + k * 0.756 * 1.6 / math.sqrt(n)
        return {
            "consistency": k * s["delta_p"] / math.sqrt(n),
            "floor_p_a_low": k * s["p_a"] / math.sqrt(n),
            "floor_p_a_high": k * s["p_a"] / math.sqrt(n),
            "floor_p_b_low": k * s["p_b"] / math.sqrt(n),
            "floor_p_b_high": k * s["p_b"] / math.sqrt(n),
            "glitch": self.a_max * dt * dt + k * _D2 * s["position"],
            "noise_delta_p": noise_ratio,
            "noise_p_a": noise_ratio,
            "noise_p_b": noise_ratio,
            "noise_position": noise_ratio,
        }

    def threshold(self, test: str, dt: float) -> float:
        """Bound of one test: the calibrated value, never below the noise floor.

        Parameters
        ----------
        test : str
            One of :data:`TEST_NAMES`.
        dt : float
            Sample period [s].
        """
        fl = self.floors(dt)[test]
        return max(float(self.thresholds.get(test, fl)), fl)


# ---------------------------------------------------------------- statistics


def _trailing_mean(
    x: NDArray[np.float64], ok: NDArray[np.bool_], n: int, min_count: int | None = None
) -> NDArray[np.float64]:
    s = np.concatenate([[0.0], np.cumsum(np.where(ok, x, 0.0))])
    c = np.concatenate([[0], np.cumsum(ok)])
    k = np.arange(1, x.shape[0] + 1)
    lo = np.maximum(k - n, 0)
    cnt = c[k] - c[lo]
    with np.errstate(invalid="ignore", divide="ignore"):
        out = (s[k] - s[lo]) / np.maximum(cnt, 1)
    # a mean over fewer than a quarter window (default) is not trusted
    return np.where(cnt >= (max(n // 4, 1) if min_count is None else min_count), out, np.nan)


def _second_difference(x: NDArray[np.float64]) -> NDArray[np.float64]:
    """Backward second difference x_k - 2 x_{k-1} + x_{k-2} (causal; NaN for k < 2)."""
    d = np.full(x.shape[0], np.nan)
    if x.shape[0] > 2:
        d[2:] = x[2:] - 2.0 * x[1:-1] + x[:-2]
    return d


def _noise_sigma(x: NDArray[np.float64], n: int) -> NDArray[np.float64]:
    """Trailing noise estimate sqrt(pi/2) mean|d2| / sqrt 6 over n samples (white noise on a smooth signal)."""
    d2 = _second_difference(x)
    ok = np.isfinite(d2)
    return _SQRT_HALF_PI * _trailing_mean(np.abs(d2), ok, n) / _D2


def _stuck(x: NDArray[np.float64], n: int) -> NDArray[np.bool_]:
    """True where the last n readings are exactly equal (and finite)."""
    same = np.zeros(x.shape[0], dtype=bool)
    if x.shape[0] > 1:
        same[1:] = x[1:] == x[:-1]
    run = np.zeros(x.shape[0], dtype=np.int64)
    # length of the current run of repeats
    idx = np.flatnonzero(~same)
    starts = np.zeros(x.shape[0], dtype=np.int64)
    starts[idx] = idx
    starts = np.maximum.accumulate(starts)
    run = np.arange(x.shape[0]) - starts + 1
    return (run >= n) & np.isfinite(x)  # type: ignore[no-any-return]


def _hold(flag: NDArray[np.bool_], n: int) -> NDArray[np.bool_]:
    """Extend each flagged sample over the next n samples (causal hold)."""
    if n <= 0 or not flag.any():
        return flag
    last = np.where(flag, np.arange(flag.shape[0]), -(10**12))
    last = np.maximum.accumulate(last)
    return (np.arange(flag.shape[0]) - last) <= n  # type: ignore[no-any-return]


def isolation_statistics(run: pd.DataFrame, config: IsolationConfig | None = None) -> pd.DataFrame:
    """The per-sample statistic of every test (NaN where a test does not apply).

    Parameters
    ----------
    run : pandas.DataFrame
        A log with ``t``, ``omega_cmd``, ``position_m``, ``delta_p_pa`` and optionally
        ``p_a_pa`` / ``p_b_pa`` (the reader's canonical columns).
    config : IsolationConfig, optional
        Window lengths and constants (default settings).

    Returns
    -------
    pandas.DataFrame
        Columns ``t`` and one per :data:`TEST_NAMES` entry, in the threshold's units
        (``floor_*_low`` is the negated ``floor_*_high``: the signed window mean).
    """
    cfg = IsolationConfig() if config is None else config
    n = cfg.window
    t = np.asarray(run["t"], dtype=float)
    out: dict[str, NDArray[np.float64]] = {"t": t}
    nan = np.full(t.shape[0], np.nan)
    noise = cfg.noise
    x = np.asarray(run["position_m"], dtype=float)
    dp = np.asarray(run["delta_p_pa"], dtype=float)
    have_ports = "p_a_pa" in run.columns and "p_b_pa" in run.columns
    pa = np.asarray(run["p_a_pa"], dtype=float) if have_ports else nan
    pb = np.asarray(run["p_b_pa"], dtype=float) if have_ports else nan
    if have_ports:
        r = dp - (pa - pb)
        out["consistency"] = np.abs(_trailing_mean(r, np.isfinite(r), n))
        pr = cfg.charge_pa
        for name, p, other in (("floor_p_a", pa, pb), ("floor_p_b", pb, pa)):
            low = np.isfinite(p) & np.isfinite(other) & (other - p > cfg.floor_margin_pa)
            # half a window of low-side samples: the start of each stroke (pressure build-up) is left out
            m = _trailing_mean(p - pr, low, n, min_count=n // 2)
            out[f"{name}_low"] = -m
            out[f"{name}_high"] = m
    else:
        for name in ("consistency", "floor_p_a_low", "floor_p_a_high", "floor_p_b_low", "floor_p_b_high"):
            out[name] = nan
    out["glitch"] = np.abs(_second_difference(x))
    for s, arr in (("delta_p", dp), ("p_a", pa), ("p_b", pb), ("position", x)):
        if s in ("p_a", "p_b") and not have_ports:
            out[f"noise_{s}"] = nan
            continue
        out[f"noise_{s}"] = _noise_sigma(arr, n) / noise[s]
    return pd.DataFrame(out)


@dataclass(frozen=True)
class IsolationResult:
    """Outcome of the sensor-fault tests on one log.

    Attributes
    ----------
    t : ndarray, shape (T,)
    sensor_fault : ndarray of str, shape (T,)
        Name of the sensor judged faulty (:data:`ehafdd.schema.SENSOR_NAMES`), ``""`` for none.
    flags : pandas.DataFrame
        One boolean column per sensor (its tests, held), plus ``t``.
    tests : pandas.DataFrame
        One boolean column per test of :data:`TEST_NAMES` plus ``stuck_<sensor>`` and
        ``dropout_<sensor>``, before the hold.
    statistics : pandas.DataFrame
        :func:`isolation_statistics`.
    config : IsolationConfig
    """

    t: NDArray[np.float64]
    sensor_fault: NDArray[np.str_]
    flags: pd.DataFrame
    tests: pd.DataFrame
    statistics: pd.DataFrame
    config: IsolationConfig

    @property
    def flagged_share(self) -> float:
        """Share of samples with a named sensor."""
        return float(np.mean(self.sensor_fault != "")) if self.t.size else 0.0

    def events(self) -> list[tuple[float, float, str]]:
        """``(t_on, t_off, sensor)`` of each interval with the same named sensor."""
        s = self.sensor_fault
        out = []
        k = 0
        while k < s.shape[0]:
            if s[k] == "":
                k += 1
                continue
            j = k
            while j + 1 < s.shape[0] and s[j + 1] == s[k]:
                j += 1
            out.append((float(self.t[k]), float(self.t[j]), str(s[k])))
            k = j + 1
        return out

    def to_pandas(self) -> pd.DataFrame:
        """Columns ``t``, ``sensor_fault`` and the per-sensor flags ``flag_<sensor>``."""
        df = pd.DataFrame({"t": self.t, "sensor_fault": self.sensor_fault.astype(object)})
        for s in SENSOR_NAMES:
            df[f"flag_{s}"] = self.flags[s].to_numpy()
        return df

    def plot(self, path: str | None = None) -> Any:
        """Each test's statistic over its threshold (1 = threshold), named sensors shaded.

        Parameters
        ----------
        path : str, optional
            Save the figure as PNG there (atomically).

        Returns
        -------
        matplotlib.figure.Figure
        """
        import matplotlib

        if path is not None:
            matplotlib.use("Agg", force=False)
        import matplotlib.pyplot as plt

        dt = float(np.median(np.diff(self.t))) if self.t.size > 1 else 1e-4
        fig, ax = plt.subplots(figsize=(10, 4.5), constrained_layout=True)
        for name in TEST_NAMES:
            v = self.statistics[name].to_numpy() / self.config.threshold(name, dt)
            if np.isfinite(v).any():
                ax.semilogy(self.t, np.maximum(v, 1e-3), lw=0.7, label=name)
        ax.axhline(1.0, color="k", ls="--", lw=0.8, label="threshold")
        colors = {"delta_p": "tab:red", "p_a": "tab:orange", "p_b": "tab:purple", "position": "tab:green"}
        for a, b, s in self.events():
            ax.axvspan(a, b, color=colors.get(s, "grey"), alpha=0.25)
        ax.set_xlabel("t [s]")
        ax.set_ylabel("statistic / threshold")
        ax.set_title("sensor-fault tests (shaded: named sensor)")
        ax.legend(loc="center left", bbox_to_anchor=(1.0, 0.5), fontsize=8)
        if path is not None:
            from ._atomic import save_figure

            save_figure(fig, path, dpi=120)
            plt.close(fig)
        return fig


def isolate_sensor_faults(run: pd.DataFrame, config: IsolationConfig | None = None) -> IsolationResult:
    """Name the faulty sensor per sample (``sensor_fault``), ``""`` where every test passes.

    Precedence when several sensors are flagged: a port transducer (``p_a``, ``p_b``)
    over ``delta_p`` (a port fault also spoils the differential reading formed from it),
    ``position`` last among the pressures' own tests; dropouts (NaN) and stuck readings
    name their channel first.

    Parameters
    ----------
    run : pandas.DataFrame
        A log with the reader's canonical columns (``p_a_pa``/``p_b_pa`` optional).
    config : IsolationConfig, optional
        Calibrated thresholds (:func:`calibrate_isolation`); default: the noise floors.

    Returns
    -------
    IsolationResult
    """
    cfg = IsolationConfig() if config is None else config
    for c in ("t", "position_m", "delta_p_pa"):
        if c not in run.columns:
            raise ParameterError(f"isolation: the log has no {c!r} column")
    st = isolation_statistics(run, cfg)
    t = st["t"].to_numpy()
    dt = float(np.median(np.diff(t))) if t.size > 1 else 1e-4
    tests: dict[str, NDArray[np.bool_]] = {}
    for name in TEST_NAMES:
        v = st[name].to_numpy()
        tests[name] = np.isfinite(v) & (v > cfg.threshold(name, dt))
    have_ports = "p_a_pa" in run.columns and "p_b_pa" in run.columns
    omega = np.asarray(run["omega_cmd"], dtype=float) if "omega_cmd" in run.columns else np.full(t.shape, np.inf)
    moving = pd.Series(np.abs(omega)).rolling(cfg.stuck_samples, min_periods=1).min().to_numpy()
    for s in SENSOR_NAMES:
        col = _CHANNEL[s]
        if col not in run.columns or (s in ("p_a", "p_b") and not have_ports):
            tests[f"stuck_{s}"] = np.zeros(t.shape, dtype=bool)
            tests[f"dropout_{s}"] = np.zeros(t.shape, dtype=bool)
            continue
        a = np.asarray(run[col], dtype=float)
        stk = _stuck(a, cfg.stuck_samples)
        if s == "position":
            stk &= moving > cfg.stuck_min_speed_rad_s
        tests[f"stuck_{s}"] = stk
        tests[f"dropout_{s}"] = ~np.isfinite(a)
    hold = int(round(cfg.hold_s / dt)) if dt > 0 else 0
    # the window tests carry their own memory; a glitch (one sample) is held for hold_s
    flags = {
        "position": _hold(tests["glitch"], hold)
        | tests["noise_position"]
        | tests["stuck_position"]
        | tests["dropout_position"],
        "p_a": tests["floor_p_a_low"]
        | tests["floor_p_a_high"]
        | tests["noise_p_a"]
        | tests["stuck_p_a"]
        | tests["dropout_p_a"],
        "p_b": tests["floor_p_b_low"]
        | tests["floor_p_b_high"]
        | tests["noise_p_b"]
        | tests["stuck_p_b"]
        | tests["dropout_p_b"],
        "delta_p": tests["consistency"] | tests["noise_delta_p"] | tests["stuck_delta_p"] | tests["dropout_delta_p"],
    }
    named = np.full(t.shape[0], "", dtype="<U8")
    # lowest precedence first; later assignments win
    named[flags["delta_p"]] = "delta_p"
    named[flags["position"]] = "position"
    named[flags["p_b"]] = "p_b"
    named[flags["p_a"]] = "p_a"
    for s in ("delta_p", "position", "p_b", "p_a"):  # a dead or frozen channel names itself
        named[tests[f"dropout_{s}"] | tests[f"stuck_{s}"]] = s
    return IsolationResult(
        t=t,
        sensor_fault=named,
        flags=pd.DataFrame({"t": t, **flags}),
        tests=pd.DataFrame({"t": t, **tests}),
        statistics=st,
        config=cfg,
    )


def drop_flagged(run: pd.DataFrame, result: IsolationResult) -> pd.DataFrame:
    """The log with the flagged sensors' samples removed, for a diagnosis with ``missing='predict'``.

    A flagged ``delta_p`` is replaced by ``p_a - p_b`` where both port readings are
    healthy (the redundant reading); otherwise the samples of a flagged pressure (a port
    fault spoils ``delta_p``) or a flagged position become NaN, and the filters predict
    through them.

    Parameters
    ----------
    run : pandas.DataFrame
        The log the isolation ran on.
    result : IsolationResult
        :func:`isolate_sensor_faults` of ``run``.

    Returns
    -------
    pandas.DataFrame
        A copy with ``delta_p_pa`` / ``position_m`` replaced or NaN where flagged.
    """
    if len(run) != result.t.shape[0]:
        raise ParameterError("drop_flagged: the isolation result is of another log")
    out = run.copy()
    f = result.flags
    dp = out["delta_p_pa"].to_numpy(dtype=float).copy()
    have_ports = "p_a_pa" in out.columns and "p_b_pa" in out.columns
    port_bad = f["p_a"].to_numpy() | f["p_b"].to_numpy()
    dp_bad = f["delta_p"].to_numpy()
    if have_ports:
        sub = dp_bad & ~port_bad
        diff = out["p_a_pa"].to_numpy(dtype=float) - out["p_b_pa"].to_numpy(dtype=float)
        dp[sub] = diff[sub]
        dp[port_bad] = np.nan
        ok = np.isfinite(diff)
        dp[sub & ~ok] = np.nan
    else:
        dp[dp_bad | port_bad] = np.nan
    out["delta_p_pa"] = dp
    x = out["position_m"].to_numpy(dtype=float).copy()
    x[f["position"].to_numpy()] = np.nan
    out["position_m"] = x
    return out


def calibrate_isolation(
    runs: Sequence[pd.DataFrame],
    false_alarm: float = 0.001,
    config: IsolationConfig | None = None,
    masks: Sequence[NDArray[np.bool_]] | None = None,
) -> IsolationConfig:
    """Thresholds from development runs of healthy sensors (normal and the nine conditions).

    Each test gets the ``1 - false_alarm / len(TEST_NAMES)`` quantile of its statistic
    (Bonferroni: the tests together keep about ``false_alarm`` per sample), never below
    its noise floor.

    Parameters
    ----------
    runs : sequence of pandas.DataFrame
        Logs with healthy sensors (development seeds only).
    false_alarm : float
        Per-sample false-alarm probability of all tests together.
    config : IsolationConfig, optional
        Windows and constants to calibrate (default settings).
    masks : sequence of ndarray of bool, optional
        Samples of each run to pool (default: all, the start-up included).

    Returns
    -------
    IsolationConfig
        ``config`` with the thresholds and ``source='calibrated'``.
    """
    cfg = IsolationConfig() if config is None else config
    if not runs:
        raise ParameterError("calibrate_isolation: no runs to calibrate on")
    if not 0 < false_alarm < 1:
        raise ParameterError(f"calibrate_isolation: false_alarm must be in (0, 1), got {false_alarm!r}")
    pooled: dict[str, list[NDArray[np.float64]]] = {k: [] for k in TEST_NAMES}
    for i, r in enumerate(runs):
        st = isolation_statistics(r, cfg)
        keep = np.ones(len(st), dtype=bool)
        if masks is not None:
            keep &= np.asarray(masks[i], dtype=bool)
        for k in TEST_NAMES:
            v = st[k].to_numpy()[keep]
            pooled[k].append(v[np.isfinite(v)])
    q = 1.0 - float(false_alarm) / len(TEST_NAMES)
    th: dict[str, float] = {}
    for k, parts in pooled.items():
        a = np.concatenate(parts)
        if a.size:
            val = float(np.quantile(a, q))
            if val > 0:
                th[k] = val
    return replace(cfg, thresholds=th, false_alarm=float(false_alarm), source="calibrated")


class StreamingIsolation:
    """The sensor-fault tests chunk by chunk, equal to :func:`isolate_sensor_faults` on the whole log.

    Every statistic looks back at most ``max(window, stuck_samples, hold) + 2`` samples,
    so the tests run on the chunk with that many previous raw samples in front and the
    result of the chunk's own rows is kept.

    Parameters
    ----------
    config : IsolationConfig, optional
        Calibrated thresholds (default: the noise floors).
    """

    def __init__(self, config: IsolationConfig | None = None):
        self.config = IsolationConfig() if config is None else config
        self._tail: pd.DataFrame | None = None
        self._dt: float | None = None

    def _keep(self, dt: float) -> int:
        c = self.config
        hold = int(round(c.hold_s / dt)) if dt > 0 else 0
        return max(c.window, c.stuck_samples, hold) + 2

    def process(self, chunk: pd.DataFrame) -> IsolationResult:
        """Tests of the next chunk (rows in the order of the log).

        Parameters
        ----------
        chunk : pandas.DataFrame
            The next rows of the log (same columns every time).

        Returns
        -------
        IsolationResult
            For the chunk's rows only.
        """
        if len(chunk) == 0:
            raise ParameterError("isolation: empty chunk")
        cols = [c for c in ("t", "omega_cmd", "position_m", "delta_p_pa", "p_a_pa", "p_b_pa") if c in chunk.columns]
        part = chunk[cols].reset_index(drop=True)
        full = part if self._tail is None else pd.concat([self._tail, part], ignore_index=True)
        if self._dt is None and len(full) > 1:
            self._dt = float(np.median(np.diff(full["t"].to_numpy())))
        res = isolate_sensor_faults(full, self.config)
        k = len(full) - len(part)
        keep = self._keep(self._dt or 1e-4)
        self._tail = full.iloc[max(len(full) - keep, 0) :].reset_index(drop=True)
        return IsolationResult(
            t=res.t[k:],
            sensor_fault=res.sensor_fault[k:],
            flags=res.flags.iloc[k:].reset_index(drop=True),
            tests=res.tests.iloc[k:].reset_index(drop=True),
            statistics=res.statistics.iloc[k:].reset_index(drop=True),
            config=self.config,
        )
