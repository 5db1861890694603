"""Novelty detection: flag "unknown condition" instead of forcing the nearest mode.

The test watches the innovations of the most probable mode filter.  When the bank holds
the true condition, that filter's normalised innovation squared
:math:`\\epsilon_k = \\nu_k^T S_k^{-1} \\nu_k` is chi-square with m degrees of freedom
(m measured channels), and the mean over a window of N samples,

.. math:: \\bar\\epsilon_k = \\frac{1}{N} \\sum_{i=k-N+1}^{k} \\epsilon_i,

lies below :math:`\\chi^2_{Nm}(1-\\alpha) / N` with probability :math:`1-\\alpha` if
the innovations are white (the raw chi-square band, :func:`chi2_threshold`).  A
condition outside the bank, or a faulty sensor, leaves every filter's innovations too
large, and the window mean crosses the band.

The raw band is not honest on real data: the lumped model of the bank does not describe
the rig exactly (mismatch inflates the NIS of the best filter in some conditions) and
low-pass filtered measurements have coloured innovations.  :func:`calibrate_threshold`
therefore sets the threshold as the empirical (1 - alpha) quantile of the window mean on
development runs of the named conditions (steady samples), which is what
:class:`NoveltyConfig` expects for a stated false-alarm probability.

References
----------
Bar-Shalom, Li and Kirubarajan, *Estimation with Applications to Tracking and
Navigation*, Wiley 2001, Section 5.4.2 (time-average NIS test).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ._atomic import save_figure
from .errors import ParameterError
from .schema import DECISION_UNKNOWN

__all__ = [
    "NoveltyConfig",
    "NoveltyResult",
    "best_filter_nis",
    "windowed_mean",
    "chi2_threshold",
    "calibrate_threshold",
    "calibrate_mode_thresholds",
    "detect_novelty",
    "DEFAULT_FAULTS",
    "calibrate_on_seeds",
    "fault_detection_table",
    "CheckedDiagnosis",
    "check_diagnosis",
    "DetectorSettings",
    "load_detector_settings",
    "detector_settings_to_toml",
    "StreamingNovelty",
    "PRODUCT_SETTINGS_FILE",
    "config_key",
    "apply_checks",
    "samples_since_step",
]


@dataclass(frozen=True)
class NoveltyConfig:
    """Settings of the windowed-NIS novelty test.

    Parameters
    ----------
    threshold : float or tuple of float
        Upper bound of the window-mean NIS; above it the sample is "unknown".  A tuple
        holds one bound per mode of the bank (in bank order), applied while that mode is
        the most probable (:func:`calibrate_mode_thresholds`).
    window : int
        Window length N [samples].
    false_alarm : float
        The false-alarm probability the threshold was set for (documentation of the
        threshold's origin; :func:`calibrate_threshold` / :func:`chi2_threshold`).
    source : str
        ``"calibrated"`` (empirical quantile on development runs) or ``"chi2"`` (raw band).
    settle : int
        No verdict for this many samples after the start of the run and after each
        command step (0: always a verdict).  The thresholds are quantiles over steady
        operation; right after a step of the pump-speed command the lumped model of the
        bank lags the plant's transient, and the filters start from their initial state.
    step_rad_s : float
        A change of the pump-speed command from one sample to the next larger than this is
        a step [rad/s] (a 150 rad/s, 1 Hz sine changes by under 0.1 rad/s per sample at
        10 kHz).
    """

    threshold: float | tuple[float, ...]
    window: int = 200
    false_alarm: float = 0.005
    source: str = "calibrated"
    settle: int = 0
    step_rad_s: float = 1.0

    def __post_init__(self) -> None:
        thr = np.atleast_1d(np.asarray(self.threshold, dtype=float))
        if thr.ndim != 1 or thr.size == 0 or not np.all(np.isfinite(thr) & (thr > 0)):
            raise ParameterError(f"novelty threshold must be finite number(s) > 0, got {self.threshold!r}")
        if isinstance(self.threshold, list | tuple | np.ndarray):
            object.__setattr__(self, "threshold", tuple(float(v) for v in thr))
        if isinstance(self.window, bool) or not isinstance(self.window, int) or self.window < 1:
            raise ParameterError(f"novelty window must be an integer >= 1, got {self.window!r}")
        if not 0 < self.false_alarm < 1:
            raise ParameterError(f"novelty false_alarm must be in (0, 1), got {self.false_alarm!r}")
        if self.source not in ("calibrated", "chi2"):
            raise ParameterError(f"novelty source must be 'calibrated' or 'chi2', got {self.source!r}")
        if isinstance(self.settle, bool) or not isinstance(self.settle, int) or self.settle < 0:
            raise ParameterError(f"novelty settle must be an integer >= 0, got {self.settle!r}")
        if isinstance(self.step_rad_s, bool) or not (np.isfinite(self.step_rad_s) and self.step_rad_s > 0):
            raise ParameterError(f"novelty step_rad_s must be a finite number > 0, got {self.step_rad_s!r}")


def samples_since_step(
    omega_cmd: ArrayLike, step_rad_s: float, previous: float | None = None, age: int | None = None
) -> NDArray[np.int64]:
    """Samples since the last step of the pump-speed command (0 on a step sample and on the first sample of a run).

    Parameters
    ----------
    omega_cmd : array_like, shape (T,)
        Pump-speed command [rad/s].
    step_rad_s : float
        A sample-to-sample change larger than this is a step [rad/s].
    previous : float, optional
        The command of the sample before (a stream's previous chunk); None: the run starts here.
    age : int, optional
        The count of that previous sample (with ``previous``).

    Returns
    -------
    ndarray of int64, shape (T,)
    """
    om = np.asarray(omega_cmd, dtype=float)
    n = om.shape[0]
    if previous is None:
        jump = np.concatenate([[np.inf], np.abs(np.diff(om))]) if n else np.empty(0)
    else:
        jump = np.abs(np.diff(np.concatenate([[float(previous)], om])))
    idx = np.arange(n)
    last = np.maximum.accumulate(np.where(jump > step_rad_s, idx, -1)) if n else np.empty(0, dtype=np.int64)
    before = (0 if age is None else int(age) + 1) + idx
    return np.where(last >= 0, idx - last, before).astype(np.int64)  # type: ignore[no-any-return]


def best_filter_nis(nis: ArrayLike, probabilities: ArrayLike) -> NDArray[np.float64]:
    """NIS of the most probable mode filter per sample.

    Parameters
    ----------
    nis : array_like, shape (T, n)
        Per-mode NIS (``DiagnosisResult.nis``).
    probabilities : array_like, shape (T, n)
        Mode probabilities used to pick the filter (e.g. the smoothed ones).

    Returns
    -------
    ndarray, shape (T,)
    """
    e = np.asarray(nis, dtype=float)
    p = np.asarray(probabilities, dtype=float)
    if e.ndim != 2 or e.shape != p.shape:
        raise ParameterError(f"nis and probabilities must have the same (T, n) shape, got {e.shape} and {p.shape}")
    j = np.argmax(np.where(np.isfinite(p), p, -np.inf), axis=1)
    return e[np.arange(e.shape[0]), j]


def windowed_mean(x: ArrayLike, window: int) -> NDArray[np.float64]:
    """Causal moving mean over ``window`` samples, NaN samples left out (NaN before any).

    Sample k averages the finite values of ``x[max(0, k-N+1) : k+1]``.

    Parameters
    ----------
    x : array_like, shape (T,)
        Values (NaN: left out).
    window : int
        Window length N [samples].

    Returns
    -------
    ndarray, shape (T,)
    """
    a = np.asarray(x, dtype=float)
    ok = np.isfinite(a)
    s = np.concatenate([[0.0], np.cumsum(np.where(ok, a, 0.0))])
    c = np.concatenate([[0], np.cumsum(ok)])
    k = np.arange(1, a.shape[0] + 1)
    lo = np.maximum(k - int(window), 0)
    n = c[k] - c[lo]
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(n > 0, (s[k] - s[lo]) / np.maximum(n, 1), np.nan)


def chi2_threshold(window: int, dof: int, false_alarm: float) -> float:
    """Raw chi-square bound of the window-mean NIS: ``chi2.ppf(1 - alpha, N m) / N``.

    Parameters
    ----------
    window : int
        Window length N [samples].
    dof : int
        Measurement dimension m (degrees of freedom of one NIS sample).
    false_alarm : float
        Probability alpha that a consistent filter's window mean exceeds the bound.

    Returns
    -------
    float
    """
    from scipy.stats import chi2

    return float(chi2.ppf(1.0 - float(false_alarm), int(window) * int(dof)) / int(window))


def calibrate_threshold(
    statistics: Sequence[ArrayLike], false_alarm: float = 0.005, masks: Sequence[ArrayLike] | None = None
) -> float:
    """Empirical (1 - alpha) quantile of window-mean NIS values pooled over development runs.

    Parameters
    ----------
    statistics : sequence of array_like
        Window means (:func:`windowed_mean` of :func:`best_filter_nis`) of runs of the
        named conditions.
    false_alarm : float
        Target false-alarm probability alpha per sample.
    masks : sequence of array_like of bool, optional
        Samples to pool per run (e.g. steady samples with a true condition label).
    """
    parts = []
    for i, s in enumerate(statistics):
        a = np.asarray(s, dtype=float)
        if masks is not None:
            a = a[np.asarray(masks[i], dtype=bool)]
        parts.append(a[np.isfinite(a)])
    pooled = np.concatenate(parts) if parts else np.empty(0)
    if pooled.size == 0:
        raise ParameterError("calibrate_threshold: no finite samples to calibrate on")
    return float(np.quantile(pooled, 1.0 - float(false_alarm)))


def calibrate_mode_thresholds(
    statistics: Sequence[ArrayLike],
    modes: Sequence[ArrayLike],
    n_modes: int,
    false_alarm: float = 0.005,
    masks: Sequence[ArrayLike] | None = None,
    min_samples: int = 1000,
) -> tuple[float, ...]:
    """Per-mode empirical thresholds: the (1 - alpha) quantile of the window mean while each
    mode is the most probable one.

    Model mismatch differs between conditions (the bank's filter of one condition may fit
    the rig closely, another's poorly), so one pooled quantile is set by the worst-fitting
    mode and is blind in the others; per-mode quantiles keep the same false-alarm
    probability in every condition.

    Parameters
    ----------
    statistics : sequence of array_like
        Window means of development runs (:func:`windowed_mean` of :func:`best_filter_nis`).
    modes : sequence of array_like of int
        Bank index (0 .. n_modes - 1) of the most probable filter per sample, per run.
    n_modes : int
        Number of modes of the bank.
    false_alarm : float
        Target false-alarm probability alpha per sample.
    masks : sequence of array_like of bool, optional
        Samples to pool per run (e.g. steady samples whose most probable mode is the true one).
    min_samples : int
        A mode with fewer pooled samples gets the pooled quantile of all modes.

    Returns
    -------
    tuple of float, length n_modes
    """
    st, md = [], []
    for i, s in enumerate(statistics):
        a = np.asarray(s, dtype=float)
        m = np.asarray(modes[i], dtype=np.int64)
        keep = np.isfinite(a) if masks is None else np.isfinite(a) & np.asarray(masks[i], dtype=bool)
        st.append(a[keep])
        md.append(m[keep])
    a = np.concatenate(st) if st else np.empty(0)
    m = np.concatenate(md) if md else np.empty(0, dtype=np.int64)
    if a.size == 0:
        raise ParameterError("calibrate_mode_thresholds: no finite samples to calibrate on")
    pooled = float(np.quantile(a, 1.0 - float(false_alarm)))
    out = []
    for j in range(int(n_modes)):
        aj = a[m == j]
        out.append(float(np.quantile(aj, 1.0 - float(false_alarm))) if aj.size >= min_samples else pooled)
    return tuple(out)


@dataclass(frozen=True)
class NoveltyResult:
    """Outcome of the novelty test on one diagnosis.

    Attributes
    ----------
    t : ndarray, shape (T,)
    statistic : ndarray, shape (T,)
        Window-mean NIS of the most probable filter.
    unknown : ndarray of bool, shape (T,)
        Samples flagged "unknown condition".
    decision : ndarray of int64, shape (T,)
        The diagnosis decision with ``-1`` where flagged.
    config : NoveltyConfig
    """

    t: NDArray[np.float64]
    statistic: NDArray[np.float64]
    unknown: NDArray[np.bool_]
    decision: NDArray[np.int64]
    config: NoveltyConfig

    @property
    def unknown_share(self) -> float:
        """Share of samples flagged unknown."""
        return float(np.mean(self.unknown)) if self.unknown.size else 0.0

    def events(self) -> list[tuple[float, float]]:
        """Intervals ``(t_on, t_off)`` [s] of consecutive unknown samples (t_off: last flagged sample)."""
        u = self.unknown.astype(np.int8)
        d = np.diff(np.concatenate([[0], u, [0]]))
        on, off = np.flatnonzero(d == 1), np.flatnonzero(d == -1) - 1
        return [(float(self.t[a]), float(self.t[b])) for a, b in zip(on, off, strict=True)]

    def to_pandas(self) -> Any:
        """Columns t, novelty_statistic, unknown, decision."""
        import pandas as pd

        return pd.DataFrame(
            {"t": self.t, "novelty_statistic": self.statistic, "unknown": self.unknown, "decision": self.decision}
        )

    def plot(self, path: str | None = None) -> Any:
        """Window-mean NIS against the threshold, unknown samples shaded.

        Parameters
        ----------
        path : str, optional
            Save the figure as PNG there.

        Returns
        -------
        matplotlib.figure.Figure
        """
        import matplotlib

        if path is not None:
            matplotlib.use("Agg", force=False)
        import matplotlib.pyplot as plt

        fig, ax = plt.subplots(figsize=(10, 4), constrained_layout=True)
        ax.semilogy(self.t, self.statistic, lw=0.8, label="window-mean NIS (most probable filter)")
        for i, v in enumerate(np.atleast_1d(np.asarray(self.config.threshold, dtype=float))):
            ax.axhline(v, color="r", ls="--", lw=0.6, label=f"threshold ({self.config.source})" if i == 0 else None)
        for a, b in self.events():
            ax.axvspan(a, b, color="orange", alpha=0.3)
        ax.set_xlabel("t [s]")
        ax.set_ylabel("NIS")
        ax.legend(loc="upper right", fontsize=8)
        if path is not None:
            save_figure(fig, path, dpi=120)
            plt.close(fig)
        return fig


def detect_novelty(result: Any, config: NoveltyConfig, omega_cmd: ArrayLike | None = None) -> NoveltyResult:
    """Flag samples where no filter of the bank fits (decision -1).

    Parameters
    ----------
    result : DiagnosisResult
        A diagnosis run with ``consistency=True`` (it carries the per-mode NIS).
    config : NoveltyConfig
    omega_cmd : array_like, shape (T,), optional
        The run's pump-speed command [rad/s]; needed when ``config.settle`` > 0.

    Returns
    -------
    NoveltyResult
    """
    nis = getattr(result, "nis", None)
    if nis is None:
        raise ParameterError("novelty detection needs the per-mode NIS: run the diagnosis with consistency=True")
    p = np.asarray(result.smoothed_probabilities, dtype=float)
    stat = windowed_mean(best_filter_nis(nis, p), config.window)
    if isinstance(config.threshold, tuple):
        thr_modes = np.asarray(config.threshold)
        if thr_modes.size != p.shape[1]:
            raise ParameterError(f"novelty: {thr_modes.size} per-mode thresholds for a bank of {p.shape[1]} modes")
        thr = thr_modes[np.argmax(np.where(np.isfinite(p), p, -np.inf), axis=1)]
    else:
        thr = np.full(stat.shape, float(config.threshold))
    unknown = np.isfinite(stat) & (stat > thr)
    if config.settle > 0:
        if omega_cmd is None:
            raise ParameterError("novelty: settle > 0 needs the pump-speed command (omega_cmd)")
        om = np.asarray(omega_cmd, dtype=float)
        if om.shape != stat.shape:
            raise ParameterError(f"novelty: omega_cmd has {om.shape[0]} samples, the diagnosis {stat.shape[0]}")
        unknown &= samples_since_step(om, config.step_rad_s) >= config.settle
    dec = np.where(unknown, DECISION_UNKNOWN, np.asarray(result.decision)).astype(np.int64)
    return NoveltyResult(
        t=np.asarray(result.t, dtype=float), statistic=stat, unknown=unknown, decision=dec, config=config
    )


#: the fault set of :func:`fault_detection_table` (name: sensor, kind, value)
DEFAULT_FAULTS: dict[str, tuple[str, str, float | None]] = {
    "delta_p bias 0.1 MPa": ("delta_p", "bias", 1e5),
    "delta_p bias 0.5 MPa": ("delta_p", "bias", 5e5),
    "delta_p drift 0.5 MPa/s": ("delta_p", "drift", 5e5),
    "delta_p gain 1.1": ("delta_p", "gain", 1.1),
    "delta_p gain 1.2": ("delta_p", "gain", 1.2),
    "delta_p stuck": ("delta_p", "stuck", None),
    "delta_p noise x3": ("delta_p", "noise", 3.0),
    "delta_p noise x10": ("delta_p", "noise", 10.0),
    "position glitch 50 um": ("position", "glitch", 5e-5),
    "position bias 50 um": ("position", "bias", 5e-5),
}


def _steps(conditions: Sequence[int], segment_s: float, faults: Sequence[dict[str, Any]] = ()) -> dict[str, Any]:
    d: dict[str, Any] = {
        "input": {"kind": "steps", "amplitude_rad_s": 106.81, "period_s": 2.0 * segment_s},
        "segment": [{"duration_s": segment_s, "condition": int(c)} for c in conditions],
    }
    if faults:
        d["sensor_fault"] = list(faults)
    return d


def calibrate_on_seeds(
    seeds: Sequence[int],
    strategy: str = "imm-ekf",
    false_alarm: float = 0.005,
    window: int = 200,
    segment_s: float = 1.0,
    settle_s: float = 0.3,
) -> NoveltyConfig:
    """Per-mode thresholds from simulated development runs of the nine conditions.

    Each run steps through conditions 1..9 (``segment_s`` each, the command reversing at
    every segment start); samples later than ``settle_s`` after a segment start are pooled.

    Parameters
    ----------
    seeds : sequence of int
        Development seeds (keep them apart from the seeds you report on).
    strategy : str
        Registered strategy.
    false_alarm : float
        Target false-alarm probability per steady sample.
    window : int
        Window length [samples].
    segment_s, settle_s : float
        Segment length and settling time [s].

    Returns
    -------
    NoveltyConfig
    """
    from .imm import diagnose
    from .plant import simulate

    stats, modes, masks = [], [], []
    n = 9
    for seed in seeds:
        r = simulate(_steps(range(1, 10), segment_s), seed=int(seed))
        d = diagnose(r.to_pandas(true_state=False), strategy, consistency=True)
        n = d.smoothed_probabilities.shape[1]
        assert d.nis is not None  # consistency=True
        stats.append(windowed_mean(best_filter_nis(d.nis, d.smoothed_probabilities), window))
        modes.append(np.argmax(d.smoothed_probabilities, axis=1))
        masks.append((r.t % segment_s) >= settle_s)
    thr = calibrate_mode_thresholds(stats, modes, n, false_alarm, masks)
    return NoveltyConfig(threshold=thr, window=window, false_alarm=false_alarm, source="calibrated")


def fault_detection_table(
    config: NoveltyConfig,
    seeds: Sequence[int],
    faults: Mapping[str, tuple[str, str, float | None]] | None = None,
    strategy: str = "imm-ekf",
    onset_s: float = 1.3,
    run_s: float = 2.0,
    abrupt_limit_s: float = 0.2,
    drift_limit_s: float = 1.0,
) -> Any:
    """Detection probability and delay of each sensor fault (normal condition, test seeds).

    Parameters
    ----------
    config : NoveltyConfig
        Calibrated detector (:func:`calibrate_on_seeds` on other seeds).
    seeds : sequence of int
        Test seeds.
    faults : mapping, optional
        Name -> (sensor, kind, value); default :data:`DEFAULT_FAULTS`.
    strategy : str
        Registered strategy.
    onset_s, run_s : float
        Fault onset and run length [s] (condition 1 throughout).
    abrupt_limit_s, drift_limit_s : float
        Detection deadline after the onset for abrupt faults and for drifts [s].

    Returns
    -------
    pandas.DataFrame
        One row per fault: ``fault, detected, runs, probability, median_delay_s,
        unknown_before_onset``.
    """
    import pandas as pd

    from .imm import diagnose
    from .plant import simulate

    rows = []
    for name, (sensor, kind, value) in (DEFAULT_FAULTS if faults is None else faults).items():
        hits, delays, pre = 0, [], []
        for seed in seeds:
            f: dict[str, Any] = {"sensor": sensor, "kind": kind, "start_s": onset_s}
            if value is not None:
                f["value"] = value
            r = simulate(_steps([1], run_s, [f]), seed=int(seed))
            d = diagnose(r.to_pandas(true_state=False), strategy, consistency=True)
            nv = detect_novelty(d, config)
            k0 = int(round(onset_s * r.sample_rate_hz))
            lim = int(round((drift_limit_s if kind == "drift" else abrupt_limit_s) * r.sample_rate_hz))
            idx = np.flatnonzero(nv.unknown[k0 : k0 + lim])
            pre.append(float(nv.unknown[config.window : k0].mean()))
            if idx.size:
                hits += 1
                delays.append(idx[0] / r.sample_rate_hz)
        rows.append(
            {
                "fault": name,
                "detected": hits,
                "runs": len(seeds),
                "probability": hits / max(len(seeds), 1),
                "median_delay_s": float(np.median(delays)) if delays else float("nan"),
                "unknown_before_onset": float(np.mean(pre)) if pre else float("nan"),
            }  # fmt: skip
        )
    return pd.DataFrame(rows)


# --------------------------------------------------------------------------- the combined check


@dataclass(frozen=True)
class DetectorSettings:
    """Calibrated detectors for one strategy and measurement path (packaged or user-made).

    Parameters
    ----------
    strategy : str
        Strategy the novelty thresholds belong to.
    filtered : bool
        Measurement path (low-passed or not) the novelty thresholds belong to.
    novelty : NoveltyConfig or None
        Per-mode novelty thresholds (None: not calibrated for this strategy and path).
    isolation : IsolationConfig
        Sensor-fault test thresholds (they do not depend on the strategy).
    source : str
        Where the settings came from (documentation).
    """

    strategy: str
    filtered: bool
    novelty: NoveltyConfig | None
    isolation: Any
    source: str = ""


_SETTINGS_FILE = "fault_detectors.toml"
#: The packaged settings of the product configuration (:data:`ehafdd.defaults.PRODUCT`).
PRODUCT_SETTINGS_FILE = "fault_detectors_product.toml"


def _toml_value(v: Any) -> str:
    import json

    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str):
        return json.dumps(v)  # a TOML basic string
    if isinstance(v, list | tuple):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    return repr(float(v))


def _completed(made_for: dict[str, Any], config: Any) -> dict[str, Any]:
    """A file's ``[config]`` table with the fields it predates at their default values.

    A configuration field added after a calibration defaults to the behaviour before it,
    so the calibration holds for configurations that leave it at its default.
    """
    base = config_key(type(config)(name="default", strategy=config.strategy))
    return {**base, **made_for}


def config_key(config: Any) -> dict[str, Any]:
    """The fields of a diagnosis configuration that the novelty thresholds depend on.

    The window-mean NIS of the most probable filter depends on the bank (strategy,
    mixing, parameter set, named and by a digest of its values), the measurement
    path (filtering, causal or zero-phase, cut-off) and R (its source and window); not on
    the decision rule or the level columns, which act after the probabilities.

    Parameters
    ----------
    config : DiagnosisConfig

    Returns
    -------
    dict
        The ``[config]`` table of a settings file.
    """
    # every field but the name and what acts after the probabilities (the rule, its latency, the
    # levels): a field added to the configuration later enters the key; left at its default it
    # matches files calibrated before it (_completed), set otherwise it does not
    out = {k: (list(v) if isinstance(v, tuple) else v) for k, v in config.to_dict().items()
           if k not in ("name", "rule", "levels", "decision_latency_s") and v is not None}  # fmt: skip
    # the packaged parameter set by content, not only by name: a re-identified bank changes the NIS
    out["bank_params_digest"] = _bank_params_digest(config)
    return out


def _bank_params_digest(config: Any) -> str:
    """First 16 hex digits of the SHA-256 of the configuration's packaged bank parameters (their TOML text)."""
    import hashlib

    from .defaults import bank_parameters
    from .params import params_to_toml

    try:
        text = params_to_toml(bank_parameters(config))
    except Exception:  # noqa: BLE001 - a parameter set the package cannot build has no digest
        return ""
    return hashlib.sha256(text.encode("utf-8")).hexdigest()[:16]


def load_detector_settings(strategy: str, filtered: bool, path: Any = None, config: Any = None) -> DetectorSettings:
    """The calibrated novelty and isolation settings for a strategy (packaged file by default).

    The packaged files are written by ``ehafdd evaluate faults --write-settings`` from
    development seeds only: ``ehafdd/data/fault_detectors.toml`` for
    :func:`ehafdd.imm.diagnose` with its defaults (interacting bank, thesis parameters, R of
    the parameter file), ``ehafdd/data/fault_detectors_product.toml`` for the product
    configuration (:data:`ehafdd.defaults.PRODUCT`).

    Parameters
    ----------
    strategy : str
        Registered strategy name.
    filtered : bool
        Whether the diagnosis low-passes the measurements.
    path : str or Path, optional
        A settings file of the same layout instead of the packaged one.
    config : DiagnosisConfig, optional
        The configuration the diagnosis runs (``ehafdd diagnose``, ``ehafdd monitor``): the
        novelty thresholds are taken only when the file's ``[config]`` table was
        calibrated for the same bank (:func:`config_key`); the packaged file is then the
        product one.

    Returns
    -------
    DetectorSettings
        ``novelty`` is None when the file holds no thresholds for this strategy, path and
        configuration.
    """
    import tomllib
    from importlib import resources
    from pathlib import Path

    from .isolation import IsolationConfig

    if path is None:
        name = _SETTINGS_FILE if config is None else PRODUCT_SETTINGS_FILE
        text = resources.files("ehafdd").joinpath("data", name).read_text(encoding="utf-8")
        src = f"<packaged {name}>"
    else:
        try:
            text = Path(path).read_text(encoding="utf-8")
        except OSError as exc:
            raise ParameterError(f"{path}: cannot read the detector settings: {exc.strerror}") from None
        src = str(path)
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ParameterError(f"{src}: invalid TOML: {exc}") from None
    iso = data.get("isolation", {})
    try:
        icfg = IsolationConfig(
            thresholds=dict(iso.get("thresholds", {})),
            window=int(iso.get("window", 200)),
            false_alarm=float(iso.get("false_alarm", 0.001)),
            source="calibrated" if iso.get("thresholds") else "floor",
        )
    except (TypeError, ValueError) as exc:
        raise ParameterError(f"{src}: isolation: {exc}") from None
    path_key = "filtered" if filtered else "unfiltered"
    nov = data.get("novelty", {}).get(str(strategy), {}).get(path_key)
    made_for = data.get("config")
    if config is not None and (not isinstance(made_for, dict) or _completed(made_for, config) != config_key(config)):
        nov = None  # thresholds of another bank, measurement path or R
    elif config is None and made_for is not None:
        nov = None  # thresholds of a configuration, not of the diagnose defaults
    ncfg = None
    if nov is not None:
        try:
            ncfg = NoveltyConfig(
                threshold=tuple(float(v) for v in nov["threshold"]),
                window=int(nov.get("window", 200)),
                false_alarm=float(nov.get("false_alarm", 0.005)),
                source="calibrated",
                settle=int(nov.get("settle", 0)),
                step_rad_s=float(nov.get("step_rad_s", 1.0)),
            )
        except (KeyError, TypeError, ValueError) as exc:
            raise ParameterError(f"{src}: novelty.{strategy}.{path_key}: {exc}") from None
    return DetectorSettings(strategy=str(strategy), filtered=bool(filtered), novelty=ncfg, isolation=icfg, source=src)


def detector_settings_to_toml(settings: Sequence[DetectorSettings], header: str = "", config: Any = None) -> str:
    """TOML text of detector settings (the layout :func:`load_detector_settings` reads).

    Parameters
    ----------
    settings : sequence of DetectorSettings
        One entry per strategy and path; the isolation thresholds of the first are written.
    header : str
        Comment lines to put first (provenance: seeds, date, command).
    config : DiagnosisConfig, optional
        The configuration the novelty thresholds were calibrated for (written as the
        ``[config]`` table, :func:`config_key`).

    Returns
    -------
    str
    """
    if not settings:
        raise ParameterError("detector_settings_to_toml: nothing to write")
    lines = [f"# {h}" for h in header.splitlines()] if header else []
    if config is not None:
        lines.append("[config]")
        for k, v in config_key(config).items():
            lines.append(f"{k} = {_toml_value(v)}")
        lines.append("")
    iso = settings[0].isolation
    lines += [
        "[isolation]",
        f"window = {iso.window}",
        f"false_alarm = {iso.false_alarm!r}",
        "",
        "[isolation.thresholds]",
    ]
    lines += [f"{k} = {v!r}" for k, v in sorted(iso.thresholds.items())]
    for st in settings:
        if st.novelty is None:
            continue
        thr = st.novelty.threshold if isinstance(st.novelty.threshold, tuple) else (st.novelty.threshold,)
        lines += [
            "",
            f'[novelty."{st.strategy}".{"filtered" if st.filtered else "unfiltered"}]',
            f"window = {st.novelty.window}",
            f"false_alarm = {st.novelty.false_alarm!r}",
        ]
        if st.novelty.settle:
            lines += [f"settle = {st.novelty.settle}", f"step_rad_s = {float(st.novelty.step_rad_s)!r}"]
        lines += [
            "threshold = [" + ", ".join(repr(float(v)) for v in thr) + "]",
        ]
    return "\n".join(lines) + "\n"


@dataclass(frozen=True)
class CheckedDiagnosis:
    """A diagnosis with the sensor-fault tests and the novelty test applied.

    Attributes
    ----------
    diagnosis : DiagnosisResult
        The bank's diagnosis (of the log with flagged sensors dropped, when ``dropped``).
    novelty : NoveltyResult or None
        The novelty test (None when off).
    isolation : IsolationResult or None
        The sensor-fault tests (None when off).
    decision : ndarray of int64, shape (T,)
        The diagnosis decision, -1 where no condition fits (novelty) and, unless the
        flagged sensors were dropped, where a sensor is named.
    sensor_fault : ndarray of str, shape (T,)
        Name of the sensor judged faulty, ``""`` for none.
    dropped : bool
        Whether the flagged sensors' samples were dropped before the diagnosis.
    """

    diagnosis: Any
    novelty: NoveltyResult | None
    isolation: Any
    decision: NDArray[np.int64]
    sensor_fault: NDArray[np.str_]
    dropped: bool

    @property
    def unknown(self) -> NDArray[np.bool_]:
        """Samples with decision -1."""
        return np.asarray(self.decision == DECISION_UNKNOWN)

    @property
    def unknown_share(self) -> float:
        """Share of samples with decision -1."""
        return float(np.mean(self.unknown)) if self.decision.size else 0.0

    def to_pandas(self) -> Any:
        """The diagnosis table with the checks applied (:func:`apply_checks`) and a ``sensor_fault`` column."""
        unknown = None if self.novelty is None else self.novelty.unknown
        df = apply_checks(self.diagnosis, unknown, self.sensor_fault, self.dropped).to_pandas()
        df["sensor_fault"] = self.sensor_fault.astype(object)
        return df

    def plot(self, path: str | None = None) -> Any:
        """The sensor-fault tests (:meth:`ehafdd.isolation.IsolationResult.plot`), or the novelty statistic.

        Parameters
        ----------
        path : str, optional
            Save the figure as PNG there.

        Returns
        -------
        matplotlib.figure.Figure
        """
        if self.isolation is not None:
            return self.isolation.plot(path)
        if self.novelty is not None:
            return self.novelty.plot(path)
        raise ParameterError("nothing to plot: novelty and isolation were both off")


def apply_checks(
    result: Any, unknown: ArrayLike | None = None, sensor_fault: ArrayLike | None = None, dropped: bool = False
) -> Any:
    """The diagnosis with the checks' verdicts in its decision and level columns.

    Where the novelty test fires (``unknown``), and where a sensor is named unless its
    samples were dropped before the diagnosis, the decision becomes -1 ("unknown": no
    condition of the bank fits these measurements) and ``leakage_level`` /
    ``friction_level`` become -1 (undetermined: they are marginals of the same bank's
    probabilities, so they are no more trustworthy than its decision).  The
    probabilities and estimates are left as the bank computed them.

    Parameters
    ----------
    result : DiagnosisResult
        The bank's diagnosis (a whole run or one chunk).
    unknown : array_like of bool, shape (T,), optional
        Samples the novelty test flagged.
    sensor_fault : array_like of str, shape (T,), optional
        Named sensor per sample (``""``: none).
    dropped : bool
        The named sensors' samples were dropped before the diagnosis (their decisions stand).

    Returns
    -------
    DiagnosisResult
    """
    import dataclasses

    n = int(np.asarray(result.decision).shape[0])
    flag = np.zeros(n, dtype=bool)
    if unknown is not None:
        flag |= np.asarray(unknown, dtype=bool)
    if sensor_fault is not None and not dropped:
        flag |= np.asarray(sensor_fault) != ""
    if not flag.any():
        return result
    dec = np.asarray(result.decision, dtype=np.int64).copy()
    dec[flag] = DECISION_UNKNOWN
    changes: dict[str, Any] = {"decision": dec}
    for name in ("leakage_level", "friction_level"):
        lv = getattr(result, name, None)
        if lv is not None:
            lv = np.asarray(lv).copy()
            lv[flag] = -1
            changes[name] = lv
    return dataclasses.replace(result, **changes)


def check_diagnosis(
    run_df: Any,
    strategy: str,
    novelty: NoveltyConfig | None = None,
    isolation: Any = None,
    drop: bool = False,
    config: Any = None,
    **diagnose_kw: Any,
) -> CheckedDiagnosis:
    """Diagnose a log with the sensor-fault tests and the novelty test.

    Order: the sensor-fault tests on the raw log (:func:`ehafdd.isolation.isolate_sensor_faults`);
    with ``drop`` the flagged samples are replaced or removed
    (:func:`ehafdd.isolation.drop_flagged`, the diagnosis then runs with
    ``missing='predict'``); the bank's diagnosis (with the per-mode NIS when the novelty
    test is on); the novelty test on it.

    Parameters
    ----------
    run_df : pandas.DataFrame
        The log (reader columns; ``p_a_pa`` / ``p_b_pa`` optional).
    strategy : str
        Registered strategy.
    novelty : NoveltyConfig, optional
        Calibrated novelty thresholds (None: no novelty test).
    isolation : IsolationConfig, optional
        Calibrated sensor-fault tests (None: none).
    drop : bool
        Diagnose on without the flagged sensors (needs ``isolation``).
    config : DiagnosisConfig, optional
        Run :func:`ehafdd.imm.diagnose_with` with this configuration (e.g.
        :data:`ehafdd.defaults.PRODUCT`; ``strategy`` must be its strategy) instead of
        :func:`ehafdd.imm.diagnose` with ``diagnose_kw``.
    **diagnose_kw
        Further arguments of :func:`ehafdd.imm.diagnose` (``filtered``, ``missing``, ...),
        or of :func:`ehafdd.imm.diagnose_with` with ``config``.

    Returns
    -------
    CheckedDiagnosis
    """
    from .imm import diagnose, diagnose_with
    from .isolation import drop_flagged, isolate_sensor_faults

    if config is not None and config.strategy != strategy:
        raise ParameterError(f"check_diagnosis: strategy {strategy!r} is not the configuration's {config.strategy!r}")
    iso = isolate_sensor_faults(run_df, isolation) if isolation is not None else None
    log = run_df
    if drop:
        if iso is None:
            raise ParameterError("drop=True needs the sensor-fault tests (isolation)")
        log = drop_flagged(run_df, iso)
        diagnose_kw["missing"] = "predict"
    if novelty is not None and not diagnose_kw.get("consistency"):
        diagnose_kw["consistency"] = "nis"  # the per-mode NIS without the combined covariance
    if config is not None:
        import warnings

        from .errors import EhafddWarning

        with warnings.catch_warnings():  # the R-window notes are the caller's business
            warnings.simplefilter("ignore", EhafddWarning)
            d = diagnose_with(log, config, **diagnose_kw)
    else:
        d = diagnose(log, strategy, **diagnose_kw)
    nov = detect_novelty(d, novelty, log["omega_cmd"].to_numpy(dtype=float)) if novelty is not None else None
    n = int(np.asarray(d.decision).shape[0])
    names = np.full(n, "", dtype="<U8")
    if iso is not None:
        if iso.sensor_fault.shape[0] != n:  # pragma: no cover - the diagnosis keeps every sample
            raise ParameterError("isolation and diagnosis disagree on the number of samples")
        names = iso.sensor_fault
    checked = apply_checks(d, None if nov is None else nov.unknown, names, dropped=drop)
    dec = np.asarray(checked.decision, dtype=np.int64)
    return CheckedDiagnosis(diagnosis=d, novelty=nov, isolation=iso, decision=dec, sensor_fault=names, dropped=drop)


class StreamingNovelty:
    """The novelty test chunk by chunk, equal to :func:`detect_novelty` on the whole run.

    The window mean looks back ``window - 1`` samples; they are carried from chunk to chunk.

    Parameters
    ----------
    config : NoveltyConfig
        Calibrated thresholds.
    """

    def __init__(self, config: NoveltyConfig):
        self.config = config
        self._tail = np.empty(0)
        self._omega: float | None = None
        self._age: int | None = None

    def process(
        self, nis: ArrayLike, probabilities: ArrayLike, decision: ArrayLike, omega_cmd: ArrayLike | None = None
    ) -> NDArray[np.int64]:
        """Decisions of the next chunk with -1 where no condition fits.

        Parameters
        ----------
        nis : array_like, shape (T, n)
            Per-mode NIS of the chunk.
        probabilities : array_like, shape (T, n)
            Smoothed mode probabilities of the chunk.
        decision : array_like, shape (T,)
            The chunk's decisions.
        omega_cmd : array_like, shape (T,), optional
            The chunk's pump-speed command (needed when ``config.settle`` > 0).

        Returns
        -------
        ndarray of int64, shape (T,)
        """
        unknown = self.unknown(nis, probabilities, omega_cmd)
        return np.where(unknown, DECISION_UNKNOWN, np.asarray(decision)).astype(np.int64)

    def unknown(
        self, nis: ArrayLike, probabilities: ArrayLike, omega_cmd: ArrayLike | None = None
    ) -> NDArray[np.bool_]:
        """Samples of the next chunk where no condition fits (:attr:`NoveltyResult.unknown`).

        Parameters
        ----------
        nis : array_like, shape (T, n)
            Per-mode NIS of the chunk.
        probabilities : array_like, shape (T, n)
            Smoothed mode probabilities of the chunk.
        omega_cmd : array_like, shape (T,), optional
            The chunk's pump-speed command (needed when ``config.settle`` > 0).

        Returns
        -------
        ndarray of bool, shape (T,)
        """
        p = np.asarray(probabilities, dtype=float)
        best = best_filter_nis(nis, p)
        full = np.concatenate([self._tail, best])
        stat = windowed_mean(full, self.config.window)[self._tail.shape[0] :]
        keep = max(self.config.window - 1, 0)
        self._tail = full[full.shape[0] - keep :] if keep else np.empty(0)
        j = np.argmax(np.where(np.isfinite(p), p, -np.inf), axis=1)
        if isinstance(self.config.threshold, tuple):
            thr = np.asarray(self.config.threshold)[j]
        else:
            thr = np.full(stat.shape, float(self.config.threshold))
        unknown = np.isfinite(stat) & (stat > thr)
        if self.config.settle > 0:
            if omega_cmd is None:
                raise ParameterError("novelty: settle > 0 needs the pump-speed command (omega_cmd)")
            om = np.asarray(omega_cmd, dtype=float)
            age = samples_since_step(om, self.config.step_rad_s, self._omega, self._age)
            if om.shape[0]:
                self._omega, self._age = float(om[-1]), int(age[-1])
            unknown &= age >= self.config.settle
        return np.asarray(unknown)
