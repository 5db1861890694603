"""The Chapter 6 experiments: Tests 1-3 on the rig simulator, scored against the thesis.

:func:`reproduce` simulates each test with the rig plant (:func:`ehafdd.plant.simulate`),
builds unfiltered and filtered measurements, runs the three IMM strategies
(:func:`ehafdd.imm.diagnose`) and scores them with :mod:`ehafdd.metrics`, over
``seeds`` Monte Carlo runs (different sensor-noise / plant seeds).  The result holds
the typed summary (:class:`~ehafdd.experiments.results.ReproductionSummary`, serialised to
``summary.json``) and decimated time series for the plots of :mod:`ehafdd.report`.

Tests
-----
Test 1 (Section 6.1)
    Scenario ``test1``: +-106.81 rad/s steps reversing every second, conditions 1..9 for
    1 s each (Table 6-5).  Confusion matrices (Tables 6-6..6-8, 6-10..6-12), RMSE
    (Tables 6-9, 6-13), delays after each of the eight changes.
Test 2 (Section 6.2)
    Scenarios ``test2-1`` .. ``test2-9``: random-amplitude steps, each condition run on
    its own for 10 s (a condition beyond the nine of a parameter file gets the same input); column j of the confusion matrix is the mean mode probability of
    the run in condition j (Tables 6-14..6-19).  Isolation delay from the run start.
Test 3 (Section 6.3)
    Scenario ``test3``: growing leakage, the 13 valve levels of Table 6-20, 2 s each at
    +-109.9 rad/s.  The thesis ran all three strategies on *filtered* data and reports
    only figures (mean mode probability per level, Figures 6-45, 6-47, 6-49); we do the
    same and also run unfiltered data (cheap).  Score: mean mode probability per level
    (13 x 9) and the level at which each leakage mode peaks (the thesis: at 10, 2 and
    1.75 V).

Measurement noise R
-------------------
By default R is estimated by eq. (6-8) (:func:`ehafdd.signals.measurement_noise_cov`)
on the thesis segment, 1.1 s .. 1.9 s of the Test-1 run of the same seed (a constant-
speed stretch in minor leakage), separately for unfiltered and filtered measurements,
diagonal only as in the thesis.  The position entry keeps the encoder rule
R_p = (1 um)^2 = 1e-12 m^2 of the thesis (the position ramps over the segment, so its
sample variance is not noise).  ``use_thesis_r=True`` uses the printed R values of
Section 6.1 instead.  Both are reported (``meta.measurement_noise``).

Scoring conventions
-------------------
* Confusion matrices: mean of the *raw* mode probabilities per true condition (the
  200-sample moving average changes the means only within 20 ms of each change).
* Decisions, accuracy and delays: argmax of the 200-sample moving-average
  probabilities (what the thesis plots), delays held for 50 ms.
* RMSE ``rmse``: combined IMM estimate against the SVSF measurement vector
  z = [x, v, a, dP] of the same measurement kind (the only reference the rig had, and
  so what Tables 6-9/6-13 can be); ``rmse_true``: against the simulator's true states.
* False-alarm rate: samples of steady normal running (after ``settle_s`` from the run
  start or a change) whose decision is not Normal.

Summary schema (``summary.json``)
---------------------------------
``{"schema": "ehafdd.reproduce/1", "meta": {...},
"test1": {"unfiltered"|"filtered": {strategy: entry}},
"test2": {...same...}, "test3": {"filtered"|"unfiltered": {strategy: test3-entry}}}``
where an entry holds ``confusion`` (9x9, MC mean), ``confusion_std``,
``correct_mode_probability`` (9), ``mean_correct_probability`` (+ ``_std``),
Test-2 entries also hold ``correct_mode_probability_by_step`` (9 x steps: mean correct-mode
probability per input step of each single-condition run) and ``step_speed_rad_s``;
``correct_mode_probability_steady`` / ``mean_correct_probability_steady`` (the same
leaving out ``steady_window_s`` after every change and input reversal),
``accuracy`` (+ ``_std``), ``accuracy_hysteresis``, ``rmse`` / ``rmse_std`` /
``rmse_true`` ({state: value}), ``detection_delay_s`` and ``isolation_delay_s`` (per
change, MC mean), ``switches``, ``false_alarm_rate``, ``dx`` (DX-benchmark metrics),
``runtime_s``, ``consistency`` (NEES of the combined estimate against the simulator's
true states and NIS of the true-mode filter: ``nees_mean``, ``nees_median``,
``nees_in_band``, ``nis_mean``, ``nis_median``, ``nis_in_band``, each with ``_std`` over
seeds, ``nees_dof``, ``nis_dof``, ``nees_band_95``, ``nis_band_95``) and ``thesis`` (the thesis
table name, confusion matrix, diagonal, mean and RMSE where printed).  A Test-3 entry
holds ``mode_probability_mean_by_segment`` (13x9), ``decision_switches_per_s_by_segment``
(13, argmax changes of the smoothed probabilities per second; ``raw_...`` of the raw ones), ``leak_volts``,
``segment_edges_s``, ``peak_leak_volts`` and ``thesis.peak_leak_volts``.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pandas as pd
from numpy.typing import NDArray
from tqdm.auto import tqdm

from .. import metrics as mt
from .. import reference as ref
from .._version import __version__
from ..degradation import WITHHELD, severity_test3
from ..errors import EhafddError
from ..imm import diagnose
from ..measurements import estimate_measurement_noise as _measurement_noise
from ..measurements import measurements_from_run
from ..params import EHAParams, default_params
from ..plant import simulate
from ..scenarios import Scenario, builtin_scenarios, load_scenario
from ..strategies import get_strategy, strategy_names, thesis_strategies
from .results import (
    SCHEMA,
    ConditionChange,
    ConsistencyScores,
    DXScores,
    MeasurementNoise,
    ReproductionSummary,
    RunMeta,
    SummaryError,
    Test3Scores,
    TestScores,
    ThesisValues,
    jsonable,
)

__all__ = [
    "STRATEGIES",
    "MEASUREMENTS",
    "TESTS",
    "ReproduceConfig",
    "Trace",
    "ReproductionResult",
    "ReproductionSummary",
    "RunMeta",
    "TestScores",
    "Test3Scores",
    "ThesisValues",
    "ConsistencyScores",
    "DXScores",
    "ConditionChange",
    "MeasurementNoise",
    "SummaryError",
    "SCHEMA",
    "jsonable",
    "estimate_measurement_noise",
    "params_with_noise",
    "quick_scenario",
    "reproduce",
    "test2_scenario",
]

STRATEGIES = thesis_strategies()
MEASUREMENTS = ("unfiltered", "filtered")
TESTS = ("test1", "test2", "test3")

#: Thesis segment of eq. (6-8) (:data:`ehafdd.reference.R_SEGMENT_S`).
R_SEGMENT_S = ref.R_SEGMENT_S
#: Leakage-mode peaks stated for Test 3 (:data:`ehafdd.reference.TEST3_PEAK_LEAK_VOLTS`).
TEST3_THESIS_PEAKS_V = ref.TEST3_PEAK_LEAK_VOLTS


class ExperimentError(EhafddError, ValueError):
    """An experiment option is invalid."""


@dataclass(frozen=True)
class ReproduceConfig:
    """Options of :func:`reproduce`.

    Parameters
    ----------
    tests : tuple of str
        Subset of :data:`TESTS`.
    seeds : int
        Number of Monte Carlo runs (seeds ``seed0 .. seed0 + seeds - 1``).
    seed0 : int
        First seed.
    quick : bool
        Short version for CI: segments scaled by ``quick_scale`` (input period too).
    quick_scale : float
        Time scale of the quick version.
    use_thesis_r : bool
        Use the printed R of Section 6.1 instead of eq. (6-8) on the data.
    params : EHAParams or None
        Filter-bank parameters (default: the packaged thesis parameters).
    strategies : tuple of str
    measurements : tuple of str
    hold_s : float
        Persistence of a decision for the delay metrics [s].
    settle_s : float
        Transient excluded from the steady normal-running false-alarm rate [s].
    hysteresis : float
        Probability margin of the hysteresis decision accuracy.
    steady_window_s : float
        Window after each condition change or input reversal left out of the
        "steady" correct-mode probability [s].
    trace_step : int
        Decimation of the time series kept for plots (first seed only).
    fast : bool
        Use the compiled IMM fast path.
    interacting : bool
        Interacting bank (IMM, the thesis) or independent mode filters with a Markov
        prior on the mode probabilities only (GUIDE section 4 pitfall).
    consistency : bool
        Score NEES / NIS (``consistency`` block of each Test 1/2 entry).
    severity : bool
        Test 3 with severity: the estimated leakage percentage per valve level beside the
        velocity-based one (:func:`ehafdd.degradation.severity_test3`), summary key
        ``test3_severity``.

    References
    ----------
    Chapter 6 of the thesis: Tests 1-3, R by eq. (6-8), the printed R of Section 6.1.
    """

    tests: tuple[str, ...] = TESTS
    seeds: int = 1
    seed0: int = 0
    quick: bool = False
    quick_scale: float = 0.25
    use_thesis_r: bool = False
    params: EHAParams | None = None
    strategies: tuple[str, ...] = STRATEGIES
    measurements: tuple[str, ...] = MEASUREMENTS
    hold_s: float = 0.05
    settle_s: float = 0.1
    hysteresis: float = 0.1
    trace_step: int = 10
    steady_window_s: float = 0.2
    fast: bool = True
    interacting: bool = True
    consistency: bool = True
    severity: bool = True

    def __post_init__(self) -> None:
        bad = [t for t in self.tests if t not in TESTS]
        if bad or not self.tests:
            raise ExperimentError(f"tests: unknown {bad} (choose from {', '.join(TESTS)})")
        bad = [s for s in self.strategies if s not in strategy_names()]
        if bad or not self.strategies:
            raise ExperimentError(f"strategies: unknown {bad} (choose from {', '.join(strategy_names())})")
        bad = [m for m in self.measurements if m not in MEASUREMENTS]
        if bad or not self.measurements:
            raise ExperimentError(f"measurements: unknown {bad} (choose from {', '.join(MEASUREMENTS)})")
        if self.seeds < 1:
            raise ExperimentError(f"seeds must be >= 1, got {self.seeds}")
        if not 0 < self.quick_scale <= 1:
            raise ExperimentError(f"quick_scale must be in (0, 1], got {self.quick_scale}")
        if self.trace_step < 1:
            raise ExperimentError(f"trace_step must be >= 1, got {self.trace_step}")

    @property
    def time_scale(self) -> float:
        """Factor applied to every scenario duration (1 for the full run)."""
        return self.quick_scale if self.quick else 1.0


@dataclass(frozen=True)
class Trace:
    """Decimated time series of one strategy on one run (for plots).

    Attributes
    ----------
    test, measurement, strategy, label : str
    t : ndarray, shape (T,)  [s]
    true_condition : ndarray of int, shape (T,)
        0 where the valves sit between named conditions (Test 3).
    probabilities : ndarray, shape (T, n)
        200-sample moving-average mode probabilities.
    state : ndarray, shape (T, 4)
        Combined IMM estimate [x, v, a, dP].
    measured : ndarray, shape (T, 4)
        SVSF measurement vector of the same kind [x, v, a, dP].
    truth : ndarray, shape (T, 4) or None
        Simulator truth.
    """

    test: str
    measurement: str
    strategy: str
    label: str
    t: NDArray[np.float64]
    true_condition: NDArray[np.int64]
    probabilities: NDArray[np.float64]
    state: NDArray[np.float64]
    measured: NDArray[np.float64]
    truth: NDArray[np.float64] | None = None

    def to_pandas(self) -> pd.DataFrame:
        """Columns t, condition, p1..pn, x1..x4 (estimate), z1..z4, and truth if known."""
        d: dict[str, Any] = {"t": self.t, "condition": self.true_condition}
        for i in range(self.probabilities.shape[1]):
            d[f"p{i + 1}"] = self.probabilities[:, i]
        for i, n in enumerate(mt.STATE_NAMES):
            d[f"est_{n}"] = self.state[:, i]
            d[f"meas_{n}"] = self.measured[:, i]
            if self.truth is not None:
                d[f"true_{n}"] = self.truth[:, i]
        return pd.DataFrame(d)


@dataclass(frozen=True)
class ReproductionResult:
    """Output of :func:`reproduce`.

    Parameters
    ----------
    summary : ReproductionSummary
        Typed summary (schema in the module docstring); a mapping in the ``summary.json``
        layout is read with :meth:`ReproductionSummary.from_dict`.
    traces : tuple of Trace
        Time series of the first seed for the plots.
    config : ReproduceConfig
        The options of the run.
    """

    summary: ReproductionSummary
    traces: tuple[Trace, ...] = field(default_factory=tuple)
    config: ReproduceConfig = field(default_factory=ReproduceConfig)

    def __post_init__(self) -> None:
        if not isinstance(self.summary, ReproductionSummary):
            object.__setattr__(self, "summary", ReproductionSummary.from_dict(self.summary))

    def to_dict(self) -> dict[str, Any]:
        """The ``summary.json`` content (JSON-ready: lists, None for non-finite numbers).

        Returns
        -------
        dict
        """
        return jsonable(self.summary.to_dict())


# --------------------------------------------------------------------------- building blocks


def quick_scenario(scenario: Any, scale: float) -> Any:
    """``scenario`` with every segment and the input period shortened by ``scale``.

    Parameters
    ----------
    scenario : Scenario
        The full-length scenario.
    scale : float
        Time scale in (0, 1] (1 returns ``scenario`` itself).

    Returns
    -------
    Scenario
    """
    if scale == 1.0:
        return scenario
    segs = tuple(dataclasses.replace(s, duration_s=s.duration_s * scale) for s in scenario.segments)
    opts = dict(scenario.input.options)
    if "period_s" in opts:
        opts["period_s"] = float(opts["period_s"]) * scale
    inp = dataclasses.replace(scenario.input, options=opts)
    return scenario.replace(segments=segs, input=inp)


def estimate_measurement_noise(
    run: pd.DataFrame,
    filtered: bool,
    segment_s: tuple[float, float] = R_SEGMENT_S,
    position_var: float = ref.POSITION_NOISE_VAR_M2,
) -> dict[str, NDArray[np.float64]]:
    """R of eq. (6-8) for the EKF (2x2) and SVSF (4x4) on a segment of a run.

    The thesis form of :func:`ehafdd.measurements.estimate_measurement_noise` (zero-phase
    measurements, channel means removed, the thesis segment by default).  Diagonal only (the thesis's R are diagonal); the position variance is the encoder
    rule ``position_var`` (resolution squared), not the sample variance of a ramp.

    Parameters
    ----------
    run : DataFrame
        A simulated or logged run (canonical columns).
    filtered : bool
        Measurements of the filtered (Butterworth) kind instead of the unfiltered one.
    segment_s : (float, float)
        Start and end of the constant-speed segment [s] (thesis: 1.1 .. 1.9 s of Test 1).
    position_var : float
        Position entry [m^2] (thesis: (1 um)^2).

    Returns
    -------
    dict
        ``{"ekf": (2, 2), "svsf": (4, 4), "svsf_diag": (4,)}``.

    References
    ----------
    Eq. (6-8) and Section 6.1 of the thesis (segment of Figure 6-3, R values).
    """
    return _measurement_noise(run, filtered, segment_s=segment_s, detrend=False, position_var=position_var)


def params_with_noise(params: EHAParams, noise: dict[str, dict[str, NDArray[np.float64]]]) -> EHAParams:
    """Copy of ``params`` whose R matrices are ``noise[measurement][kind]``.

    Parameters
    ----------
    params : EHAParams
        Parameter set.
    noise : dict
        ``{measurement: {"ekf": (2, 2), "svsf": (4, 4)}}`` (:func:`estimate_measurement_noise`).

    Returns
    -------
    EHAParams
    """
    r = dict(params.filters.measurement_noise_cov)
    for meas, by_kind in noise.items():
        for kind in ("ekf", "svsf"):
            r[f"{kind}_{meas}"] = np.asarray(by_kind[kind], dtype=float)
    return params.replace(filters=dataclasses.replace(params.filters, measurement_noise_cov=r))


def _thesis_noise(params: EHAParams) -> dict[str, dict[str, NDArray[np.float64]]]:
    out = {}
    for meas in MEASUREMENTS:
        f = meas == "filtered"
        sv = np.asarray(params.filters.measurement_cov("svsf", f))
        out[meas] = {"ekf": np.asarray(params.filters.measurement_cov("ekf", f)), "svsf": sv, "svsf_diag": np.diag(sv)}
    return out


def _simulate(scenario: str | Scenario, cfg: ReproduceConfig, seed: int, params: EHAParams) -> pd.DataFrame:
    """One rig run; its true-condition labels are the conditions of the bank's ``params``."""
    sc = quick_scenario(load_scenario(scenario), cfg.time_scale)
    df = simulate(sc, plant="rig", seed=seed, params=params).to_pandas()  # the actuator (and [rig] table) of params
    df["condition"] = sc.condition_labels(params)
    return df


def test2_scenario(condition: int, params: EHAParams) -> Scenario:
    """The Test-2 scenario of one condition: the built-in ``test2-<n>`` for the nine of
    Table 6-4, the same input with the condition's valve voltages beyond them.

    Parameters
    ----------
    condition : int
        Condition number of ``params``.
    params : EHAParams
        Parameter set whose conditions the bank diagnoses.

    Returns
    -------
    Scenario

    References
    ----------
    Section 6.2 of the thesis (Test 2: random-amplitude steps, one condition for 10 s).
    """
    name = f"test2-{condition}"
    if name in builtin_scenarios():
        return load_scenario(name)
    c = params.condition(condition)
    base = load_scenario("test2-1")
    segs = tuple(
        dataclasses.replace(
            sg, leak_volts=c.leakage.valve_volts, friction_volts=c.friction.valve_volts, condition=condition
        )
        for sg in base.segments
    )
    return base.replace(name=name, segments=segs, description=f"{base.description} (condition {condition})")


def _labels_of(run: pd.DataFrame) -> NDArray[np.int64]:
    return np.asarray(run["condition"].to_numpy(), dtype=np.int64)


def _truth_of(run: pd.DataFrame) -> NDArray[np.float64] | None:
    cols = ["position_true_m", "velocity_m_s", "acceleration_m_s2", "delta_p_true_pa"]
    alt = ["position_m", "velocity_m_s", "acceleration_m_s2", "delta_p_pa"]
    if all(c in run.columns for c in cols):
        return run[cols].to_numpy(dtype=float)
    if all(c in run.columns for c in alt):
        return run[alt].to_numpy(dtype=float)
    return None


@dataclass(frozen=True)
class _Scored:
    """Per-run metrics of one strategy (one seed)."""

    probabilities: NDArray[np.float64]  # raw (T, n)
    smoothed: NDArray[np.float64]
    state: NDArray[np.float64]
    measured: NDArray[np.float64]
    labels: NDArray[np.int64]
    t: NDArray[np.float64]
    truth: NDArray[np.float64] | None
    runtime_s: float
    omega: NDArray[np.float64] | None = None
    nees: NDArray[np.float64] | None = None  # (T,) of the combined estimate vs the truth
    nis: NDArray[np.float64] | None = None  # (T,) of the true-mode filter (NaN where label 0)
    nis_dof: int = 4


def _nees_safe(error: NDArray[np.float64], cov: NDArray[np.float64]) -> NDArray[np.float64]:
    """NEES (:func:`ehafdd.metrics.nees`); samples whose P is not positive definite give NaN."""
    return mt.nees(error, cov, not_pd="nan")


def _consistency_of(res: Any, truth: NDArray[np.float64] | None, labels: NDArray[np.int64]) -> dict[str, Any]:
    """NEES of the combined estimate against the truth and NIS of the true-mode filter, per sample."""
    nees = None if truth is None else _nees_safe(res.state - truth, res.covariance)
    modes = np.asarray(res.mode_numbers, dtype=np.int64)
    lut = np.full(int(modes.max()) + 1, -1, dtype=np.int64)
    lut[modes] = np.arange(modes.size)
    lab = np.asarray(labels, dtype=np.int64)
    inside = (lab >= 0) & (lab < lut.size)
    cols = np.where(inside, lut[np.clip(lab, 0, lut.size - 1)], -1)
    nis = np.full(labels.shape[0], np.nan)
    ok = cols >= 0
    nis[ok] = res.nis[np.flatnonzero(ok), cols[ok]]
    return {"nees": nees, "nis": nis, "nis_dof": get_strategy(res.strategy).nis_dof}


def _consistency_scores(runs: Sequence[_Scored]) -> dict[str, Any]:
    """Mean and share inside the single-sample 95 % chi-square band of NEES (4 dof) and NIS."""
    out: dict[str, Any] = {}
    if all(r.nees is not None for r in runs):
        c = mt.consistency(np.concatenate([r.nees for r in runs]), 4)  # type: ignore[misc]
        out.update(nees_mean=c.mean, nees_median=float(np.nanmedian(np.concatenate([r.nees for r in runs]))),
                   nees_in_band=c.fraction_inside)  # type: ignore[misc]  # fmt: skip
    if all(r.nis is not None for r in runs):
        v = np.concatenate([r.nis for r in runs])  # type: ignore[misc]
        c = mt.consistency(v, runs[0].nis_dof)
        out.update(nis_mean=c.mean, nis_median=float(np.nanmedian(v)), nis_in_band=c.fraction_inside)
        out["nis_dof"] = runs[0].nis_dof
    return out


def _steady_after_events(s: _Scored, window_s: float) -> NDArray[np.bool_]:
    """True except within ``window_s`` after the run start, a condition change or an input reversal."""
    ev = [0, *mt.change_points(s.labels)]
    if s.omega is not None:
        sg = np.sign(s.omega)
        ev += list(np.flatnonzero(sg[1:] != sg[:-1]) + 1)
    keep = np.ones(s.t.size, dtype=bool)
    for k in ev:
        keep[(s.t >= s.t[k]) & (s.t < s.t[k] + window_s)] = False
    return keep


def _diagnose(run: pd.DataFrame, strategy: str, params: EHAParams, filtered: bool, cfg: ReproduceConfig) -> _Scored:
    t0 = time.perf_counter()
    # Labels are scored here, not by diagnose (which rejects the 0 of Test 3's unnamed valve levels).
    bare = run.drop(columns=["condition"], errors="ignore")
    res = diagnose(
        bare, strategy, params=params, filtered=filtered, fast=cfg.fast, interacting=cfg.interacting,
        consistency=cfg.consistency, causal=False,  # the thesis's offline (zero-phase) measurements
    )  # fmt: skip
    dt = time.perf_counter() - t0
    meas = measurements_from_run(run, filtered=filtered)
    cons = _consistency_of(res, _truth_of(run), _labels_of(run)) if cfg.consistency else {}
    return _Scored(
        probabilities=np.asarray(res.mode_probabilities, dtype=float),
        smoothed=np.asarray(res.smoothed_probabilities, dtype=float),
        state=np.asarray(res.state, dtype=float),
        measured=meas.z_svsf,
        labels=_labels_of(run),
        t=run["t"].to_numpy(dtype=float),
        truth=_truth_of(run),
        runtime_s=dt,
        omega=run["omega_cmd"].to_numpy(dtype=float),
        **cons,
    )


def _trace(s: _Scored, test: str, meas: str, strat: str, label: str, step: int) -> Trace:
    sl = slice(None, None, step)
    return Trace(
        test=test,
        measurement=meas,
        strategy=strat,
        label=label,
        t=s.t[sl].copy(),
        true_condition=s.labels[sl].copy(),
        probabilities=s.smoothed[sl].copy(),
        state=s.state[sl].copy(),
        measured=s.measured[sl].copy(),
        truth=None if s.truth is None else s.truth[sl].copy(),
    )


def _score_runs(runs: Sequence[_Scored], cfg: ReproduceConfig, include_start: bool) -> dict[str, Any]:
    """Metrics of one seed over one or several runs (Test 2: nine single-condition runs)."""
    P = np.concatenate([r.probabilities for r in runs])
    S = np.concatenate([r.smoothed for r in runs])
    lab = np.concatenate([r.labels for r in runs])
    n = P.shape[1]
    keep = lab >= 1
    cm = mt.confusion_matrix(P[keep], lab[keep], n)
    steady = np.concatenate([_steady_after_events(r, cfg.steady_window_s) for r in runs]) & keep
    cm_steady = mt.confusion_matrix(P[steady], lab[steady], n)
    dec = mt.argmax_decisions(S)
    dec_h = mt.argmax_decisions(S, cfg.hysteresis)
    acc = mt.accuracy(dec[keep], lab[keep])
    acc_h = mt.accuracy(dec_h[keep], lab[keep])
    rmse = mt.rmse(np.concatenate([r.state for r in runs]), np.concatenate([r.measured for r in runs]))
    truths = [r.truth for r in runs]
    rmse_true = (
        mt.rmse(np.concatenate([r.state for r in runs]), np.concatenate(truths))  # type: ignore[arg-type]
        if all(x is not None for x in truths)
        else np.full(4, np.nan)
    )
    det: list[float] = []
    iso: list[float] = []
    switches: list[dict[str, Any]] = []
    fa_num = 0.0
    fa_den = 0
    dx_parts = []
    for r in runs:
        ok = r.labels >= 1
        if not ok.all():
            continue
        for d in mt.switch_delays(r.smoothed, r.labels, r.t, cfg.hold_s, include_start=include_start):
            det.append(d.detection_delay_s)
            iso.append(d.isolation_delay_s)
            switches.append({"time_s": d.time_s, "from": d.previous, "to": d.condition})
        dr = mt.argmax_decisions(r.smoothed)
        fa = mt.false_alarm_rate(dr, r.labels, r.t, settle_s=cfg.settle_s)
        nn = int(np.sum((r.labels == 1) & mt.steady_mask(r.labels, r.t, cfg.settle_s)))
        if nn:
            fa_num += fa * nn
            fa_den += nn
        dx_parts.append(mt.dx_metrics(r.smoothed, r.labels, r.t))
    dx = _combine_dx(dx_parts, runs)
    by_step = [_correct_by_step(r) for r in runs] if include_start else []
    out: dict[str, Any] = {
        "confusion": cm,
        "accuracy": acc,
        "accuracy_hysteresis": acc_h,
        "rmse": rmse,
        "rmse_true": rmse_true,
        "detection_delay_s": np.asarray(det, dtype=float),
        "isolation_delay_s": np.asarray(iso, dtype=float),
        "switches": switches,
        "false_alarm_rate": fa_num / fa_den if fa_den else float("nan"),
        "dx": dx,
        "runtime_s": float(sum(r.runtime_s for r in runs)),
        "mean_correct_probability": mt.mean_correct_probability(cm),
        "correct_mode_probability_steady": np.diagonal(cm_steady).copy(),
        "mean_correct_probability_steady": mt.mean_correct_probability(cm_steady),
        "consistency": _consistency_scores(runs),
    }
    if by_step and len({len(b[0]) for b in by_step}) == 1:
        out["correct_mode_probability_by_step"] = np.array([b[0] for b in by_step])
        out["step_speed_rad_s"] = np.array(by_step[0][1])
    return out


def _correct_by_step(r: _Scored) -> tuple[list[float], list[float]]:
    """Mean correct-mode probability and mean |omega| per input step of a single-condition run."""
    if r.omega is None:
        return [], []
    sg = np.sign(r.omega)
    cuts = np.concatenate([[0], np.flatnonzero(sg[1:] != sg[:-1]) + 1, [r.t.size]])
    c = int(r.labels[0]) - 1
    probs = [float(r.probabilities[a:b, c].mean()) for a, b in zip(cuts[:-1], cuts[1:], strict=True) if b > a]
    speed = [float(np.abs(r.omega[a:b]).mean()) for a, b in zip(cuts[:-1], cuts[1:], strict=True) if b > a]
    return probs, speed


def _combine_dx(parts: Sequence[mt.DXMetrics], runs: Sequence[_Scored]) -> dict[str, Any]:
    """Sample-weighted DX metrics over several runs (Test 2)."""
    if not parts:
        return {}
    if len(parts) == 1:
        return parts[0].to_dict()
    nf = np.array([np.sum(r.labels != 1) for r in runs], dtype=float)
    nh = np.array([np.sum(r.labels == 1) for r in runs], dtype=float)

    def wavg(vals: Iterable[float], w: NDArray[np.float64]) -> float:
        v = np.asarray(list(vals), dtype=float)
        ok = np.isfinite(v) & (w > 0)
        return float(np.sum(v[ok] * w[ok]) / np.sum(w[ok])) if ok.any() else float("nan")

    # isolation accuracy is averaged over detected faulty samples: weight by them
    ndet = np.array(
        [
            p.true_detection_rate * f if np.isfinite(p.true_detection_rate) else 0.0
            for p, f in zip(parts, nf, strict=True)
        ]
    )
    delays = tuple(d for p in parts for d in p.detection_delays_s)
    comb = mt.DXMetrics(
        true_detection_rate=wavg((p.true_detection_rate for p in parts), nf),
        false_alarm_rate=wavg((p.false_alarm_rate for p in parts), nh),
        isolation_accuracy=wavg((p.isolation_accuracy for p in parts), ndet),
        detection_delays_s=delays,
    )
    return comb.to_dict()


def _aggregate(per_seed: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """Monte Carlo mean (and std) of the per-seed metrics."""
    first = per_seed[0]
    out: dict[str, Any] = {}
    for key in (
        "confusion",
        "accuracy",
        "accuracy_hysteresis",
        "mean_correct_probability",
        "correct_mode_probability_steady",
        "mean_correct_probability_steady",
        "false_alarm_rate",
        "detection_delay_s",
        "isolation_delay_s",
        "runtime_s",
        "correct_mode_probability_by_step",
    ):
        if not all(key in p for p in per_seed):
            continue
        st = mt.monte_carlo([p[key] for p in per_seed])
        out[key] = st.mean
        if key in ("confusion", "accuracy", "mean_correct_probability", "detection_delay_s", "isolation_delay_s"):
            out[f"{key}_std"] = st.std
    out["correct_mode_probability"] = np.diagonal(out["confusion"]).copy()
    out["correct_mode_probability_std"] = np.diagonal(out["confusion_std"]).copy()
    for key in ("rmse", "rmse_true"):
        st = mt.monte_carlo([p[key] for p in per_seed])
        out[key] = dict(zip(mt.STATE_NAMES, st.mean.tolist(), strict=True))
        if key == "rmse":
            out["rmse_std"] = dict(zip(mt.STATE_NAMES, st.std.tolist(), strict=True))
    out["consistency"] = _aggregate_consistency(per_seed)
    out["switches"] = first["switches"]
    if "step_speed_rad_s" in first:
        out["step_speed_rad_s"] = first["step_speed_rad_s"]
    dxk = [k for k in first["dx"] if k != "detection_delays_s"]
    out["dx"] = {k: float(mt.monte_carlo([p["dx"].get(k, np.nan) for p in per_seed]).mean) for k in dxk}
    if first["dx"]:
        out["dx"]["detection_delays_s"] = mt.monte_carlo([p["dx"]["detection_delays_s"] for p in per_seed]).mean
    out["seeds"] = len(per_seed)
    return out


def _aggregate_consistency(per_seed: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """Monte Carlo mean and std of the per-seed consistency scores (+ the 95 % bands)."""
    blocks = [p.get("consistency", {}) for p in per_seed]
    keys = [k for k in blocks[0] if all(k in b for b in blocks) and not k.endswith("_dof")]
    out: dict[str, Any] = {}
    if "nis_dof" in blocks[0]:
        out["nis_dof"] = int(blocks[0]["nis_dof"])
        out["nis_band_95"] = list(mt.chi2_interval(out["nis_dof"]))
    for k in keys:
        v = np.array([b[k] for b in blocks], dtype=float)
        out[k] = float(np.mean(v))
        out[f"{k}_std"] = float(np.std(v, ddof=1)) if v.size > 1 else 0.0
    if keys:
        out["nees_dof"] = 4
        out["nees_band_95"] = list(mt.chi2_interval(4))
    return out


def _thesis_block(test: str, meas: str, strat: str, n_modes: int = 9) -> dict[str, Any]:
    """Thesis values of one entry; the confusion matrix only for a bank of the nine conditions."""
    blk: dict[str, Any] = {}
    c = ref.thesis_confusion(test, meas, strat)
    if c is not None and c[1].shape == (n_modes, n_modes):
        blk["table"] = c[0]
        blk["confusion"] = c[1]
        blk["correct_mode_probability"] = np.diagonal(c[1]).copy()
        blk["mean_correct_probability"] = float(np.mean(np.diagonal(c[1])))
    r = ref.thesis_rmse(test, meas, strat)
    if r is not None:
        blk["rmse_table"] = r[0]
        blk["rmse"] = r[1]
    return blk


def _severity_entry(tables: Sequence[pd.DataFrame]) -> dict[str, Any]:
    """Test 3 severity over the seeds: per level the seed mean and spread (``test3_severity``)."""
    cols = ("velocity_mm_s", "velocity_pct", "estimated_pct", "estimated_p05", "estimated_p95", "estimated_pct_ref")
    stack = {c: np.array([tb[c].to_numpy(dtype=float) for tb in tables]) for c in cols}
    diff = stack["estimated_pct"] - stack["velocity_pct"]
    levels = []
    for i, volts in enumerate(tables[0]["leak_volts"]):
        row: dict[str, Any] = {"leak_volts": float(volts)}
        for c in cols:
            row[c] = float(stack[c][:, i].mean())
        row["estimated_pct_std"] = float(stack["estimated_pct"][:, i].std())
        row["difference_pct"] = float(diff[:, i].mean())
        row["thesis_pct"] = WITHHELD
        levels.append(row)
    return {
        "seeds": len(tables),
        "speed_rad_s": 109.9,
        "definition": "100 (1 - v / v_10V); estimate: mean of leakage_pct over each level",
        "levels": levels,
        "max_abs_difference_pct": float(np.max(np.abs(diff))),
    }


def _test3_edges(scenario: Any) -> tuple[NDArray[np.float64], list[float]]:
    """Segment edges [s] and leakage-valve levels [V] of the Test-3 scenario."""
    edges = np.concatenate([[0.0], np.cumsum([s.duration_s for s in scenario.segments])])
    return edges, [float(s.leak_volts) for s in scenario.segments]


def _test3_seed(s: _Scored, edges: NDArray[np.float64]) -> dict[str, Any]:
    """Per-seed Test-3 metrics (kept instead of the full time series)."""
    dec = mt.argmax_decisions(s.smoothed)
    dec_raw = mt.argmax_decisions(s.probabilities)
    rates, rates_raw = [], []
    for a, b in zip(edges[:-1], edges[1:], strict=True):
        sel = (s.t >= a) & (s.t < b)
        rates.append(mt.switch_rate(dec[sel], s.t[sel]))
        rates_raw.append(mt.switch_rate(dec_raw[sel], s.t[sel]))
    return {
        "means": mt.segment_means(s.probabilities, s.t, edges),
        "rates": np.asarray(rates),
        "rates_raw": np.asarray(rates_raw),
        "rmse": mt.rmse(s.state, s.measured),
        "runtime_s": s.runtime_s,
        "samples": int(s.t.size),
    }


def _test3_entry(per_seed: Sequence[dict[str, Any]], scenario: Any) -> dict[str, Any]:
    edges, volts = _test3_edges(scenario)
    means = mt.monte_carlo([p["means"] for p in per_seed])
    names = ("Normal", "Minor Leakage", "Major Leakage")
    peaks = {nm: volts[int(np.nanargmax(means.mean[:, i]))] for i, nm in enumerate(names)}
    rm = mt.monte_carlo([p["rmse"] for p in per_seed]).mean
    return {
        "mode_probability_mean_by_segment": means.mean,
        "mode_probability_mean_by_segment_std": means.std,
        "leak_volts": volts,
        "segment_edges_s": edges,
        "peak_leak_volts": peaks,
        "decision_switches_per_s_by_segment": mt.monte_carlo([p["rates"] for p in per_seed]).mean,
        "raw_decision_switches_per_s_by_segment": mt.monte_carlo([p["rates_raw"] for p in per_seed]).mean,
        "rmse": dict(zip(mt.STATE_NAMES, rm.tolist(), strict=True)),
        "runtime_s": float(np.mean([p["runtime_s"] for p in per_seed])),
        "samples": per_seed[0]["samples"],
        "seeds": len(per_seed),
        "thesis": {"figures": "Figures 6-44..6-49", "peak_leak_volts": dict(TEST3_THESIS_PEAKS_V)},
    }


# --------------------------------------------------------------------------- driver


def _progress(total: int, enabled: bool, desc: str) -> Any:
    return tqdm(total=total, disable=not enabled, desc=desc, unit="run", leave=False)


def reproduce(
    config: ReproduceConfig | None = None,
    progress: bool = False,
    log: Callable[[str], None] | None = None,
) -> ReproductionResult:
    """Run the Chapter 6 experiments and score them against the thesis.

    Parameters
    ----------
    config : ReproduceConfig, optional
        Defaults: all tests, one seed, full length, R by eq. (6-8).
    progress : bool
        Show a tqdm progress bar (stderr).
    log : callable, optional
        Receives one line per finished stage (one test of one seed).

    Returns
    -------
    ReproductionResult
        Typed summary, traces of the first seed and the options.

    References
    ----------
    Chapter 6 of the thesis: Tests 1-3 (Sections 6.1-6.3), R by eq. (6-8).
    """
    cfg = config or ReproduceConfig()
    params = cfg.params or default_params()
    t_start = time.perf_counter()
    seeds = list(range(cfg.seed0, cfg.seed0 + cfg.seeds))
    n_strat = len(cfg.strategies)
    n_meas = len(cfg.measurements)
    conditions = [c.number for c in params.conditions]
    total = 0
    if "test1" in cfg.tests:
        total += n_strat * n_meas * len(seeds)
    if "test2" in cfg.tests:
        total += len(conditions) * n_strat * n_meas * len(seeds)
    if "test3" in cfg.tests:
        total += n_strat * n_meas * len(seeds)
    # every scenario is resolved before the first run, so that a bad one fails before any work
    scen2 = {c: test2_scenario(c, params) for c in conditions} if "test2" in cfg.tests else {}
    scen3 = quick_scenario(load_scenario("test3"), cfg.time_scale)
    bar = _progress(total, progress, "reproduce")
    traces: list[Trace] = []
    # per (test, meas, strat): list over seeds of per-seed metric dicts
    scored: dict[tuple[str, str, str], list[Any]] = {}
    noise_by_seed: dict[int, dict[str, dict[str, NDArray[np.float64]]]] = {}
    severity3: list[pd.DataFrame] = []

    def stage(seed: int, test: str, runs: int) -> None:
        if log:
            log(f"seed {seed} {test}: {runs} runs done ({time.perf_counter() - t_start:.1f} s)")

    try:
        for seed in seeds:
            run1 = _simulate("test1", cfg, seed, params)
            if cfg.use_thesis_r:
                noise = _thesis_noise(params)
            else:
                seg = (R_SEGMENT_S[0] * cfg.time_scale, R_SEGMENT_S[1] * cfg.time_scale)
                noise = {m: estimate_measurement_noise(run1, m == "filtered", seg) for m in MEASUREMENTS}
            noise_by_seed[seed] = noise
            p_seed = params_with_noise(params, noise)
            first = seed == seeds[0]
            if "test1" in cfg.tests:
                for meas in cfg.measurements:
                    for strat in cfg.strategies:
                        bar.set_postfix_str(f"seed {seed} test1 {meas} {strat}")
                        s = _diagnose(run1, strat, p_seed, meas == "filtered", cfg)
                        scored.setdefault(("test1", meas, strat), []).append(_score_runs([s], cfg, False))
                        if first:
                            traces.append(_trace(s, "test1", meas, strat, "Table 6-5 sequence", cfg.trace_step))
                        bar.update(1)
                stage(seed, "test1", n_meas * n_strat)
            if "test2" in cfg.tests:
                runs2 = {c: _simulate(sc, cfg, seed, params) for c, sc in scen2.items()}
                for meas in cfg.measurements:
                    for strat in cfg.strategies:
                        per_cond = []
                        for c, run in runs2.items():
                            bar.set_postfix_str(f"seed {seed} test2-{c} {meas} {strat}")
                            s = _diagnose(run, strat, p_seed, meas == "filtered", cfg)
                            per_cond.append(s)
                            if first:
                                traces.append(_trace(s, "test2", meas, strat, f"condition {c} alone", cfg.trace_step))
                            bar.update(1)
                        scored.setdefault(("test2", meas, strat), []).append(_score_runs(per_cond, cfg, True))
                stage(seed, "test2", n_meas * n_strat * len(runs2))
            if "test3" in cfg.tests:
                run3 = _simulate("test3", cfg, seed, params)
                edges3, _ = _test3_edges(scen3)
                if cfg.severity:
                    severity3.append(severity_test3(seed, params, run=run3, scenario=scen3).table)
                for meas in cfg.measurements:
                    for strat in cfg.strategies:
                        bar.set_postfix_str(f"seed {seed} test3 {meas} {strat}")
                        s = _diagnose(run3, strat, p_seed, meas == "filtered", cfg)
                        scored.setdefault(("test3", meas, strat), []).append(_test3_seed(s, edges3))
                        if first:
                            traces.append(_trace(s, "test3", meas, strat, "Table 6-20 growing leakage", cfg.trace_step))
                        bar.update(1)
                stage(seed, "test3", n_meas * n_strat)
    finally:
        bar.close()

    tests: dict[str, dict[str, dict[str, TestScores | Test3Scores]]] = {}
    for (test, meas, strat), vals in scored.items():
        entry: TestScores | Test3Scores
        if test == "test3":
            entry = Test3Scores.from_dict(_test3_entry(vals, scen3))
        else:
            entry = TestScores.from_dict(
                {**_aggregate(vals), "thesis": _thesis_block(test, meas, strat, params.n_modes)}
            )
        tests.setdefault(test, {}).setdefault(meas, {})[strat] = entry
    n0 = noise_by_seed[seeds[0]]
    meta = RunMeta(
        ehafdd_version=__version__,
        tests=tuple(cfg.tests),
        seeds=cfg.seeds,
        seed0=cfg.seed0,
        quick=cfg.quick,
        time_scale=cfg.time_scale,
        plant="rig",
        params=params.source or params.name,
        r_source="thesis Section 6.1"
        if cfg.use_thesis_r
        else f"eq. 6-8 on test1 {R_SEGMENT_S[0]}-{R_SEGMENT_S[1]} s (x time scale), per seed",
        measurement_noise={m: MeasurementNoise(svsf_diag=np.asarray(n0[m]["svsf_diag"])) for m in MEASUREMENTS},
        hold_s=cfg.hold_s,
        settle_s=cfg.settle_s,
        hysteresis=cfg.hysteresis,
        steady_window_s=cfg.steady_window_s,
        fast=cfg.fast,
        bank="interacting (IMM)" if cfg.interacting else "non-interacting",
        wall_time_s=time.perf_counter() - t_start,
        extra={"condition_short": [c.short for c in params.conditions]},
    )
    extra = {"test3_severity": _severity_entry(severity3)} if severity3 else {}
    summary = ReproductionSummary(meta=meta, tests=tests, schema=SCHEMA, extra=extra)
    return ReproductionResult(summary=summary, traces=tuple(traces), config=cfg)
