"""Faults outside the nine: a generated family of sensor faults and actuator disturbances, scored.

Each case is one simulated run: a random one of the nine conditions, a step command of
random size and period, and one fault or disturbance of random size (the ranges of
:data:`FAULT_FAMILY`) from a random onset.  The detectors are calibrated on development
seeds of the nine conditions (:func:`calibrate_detectors`) and scored on test seeds
(:func:`score_faults`):

* a case is *flagged* when a sample after the onset has decision -1 ("unknown") or names
  a sensor before the deadline: 200 ms for abrupt faults, 1 s after a drift's offset
  reaches 0.1 MPa;
* it is *named correctly* when the first sensor named after the onset is the faulty one
  (a disturbance: no sensor named before the deadline);
* the *false-unknown rate* is the share of steady samples (0.3 s after each reversal) of
  nine-condition runs with decision -1 or a named sensor;
* the nine-condition accuracy is scored with the detectors on and off.

Development and test seeds are fixed here, before any tuning: :data:`DEV_SEEDS`,
:data:`TEST_SEEDS`.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pandas as pd

from ..errors import ParameterError

__all__ = [
    "DEV_SEEDS",
    "TEST_SEEDS",
    "FAULT_FAMILY",
    "FaultCase",
    "fault_cases",
    "case_scenario",
    "nine_condition_scenario",
    "calibrate_detectors",
    "FaultScore",
    "score_faults",
    "benchmark_runs",
]

#: development seeds (calibration only; ten, since per-mode quantiles of three seeds did not
#: hold their rate on held-out development seeds)
DEV_SEEDS = tuple(range(10))
#: test seeds (reported, never tuned on)
TEST_SEEDS = (1000, 1001, 1002, 1003, 1004, 1005)
#: the detection deadline of abrupt faults after the onset [s]
ABRUPT_DEADLINE_S = 0.2
#: a drift is due 1 s after its offset reaches this [Pa]
DRIFT_LEVEL_PA = 1.0e5
DRIFT_DEADLINE_S = 1.0
#: samples this long after a reversal or condition change are "steady" [s]
SETTLE_S = 0.3
#: a sample-to-sample change of the pump-speed command larger than this is a step [rad/s]
STEP_RAD_S = 1.0
_SEGMENT_S = 1.0


def _sign(rng: np.random.Generator) -> float:
    return 1.0 if rng.random() < 0.5 else -1.0


def _u(rng: np.random.Generator, lo: float, hi: float) -> float:
    return float(rng.uniform(lo, hi))


def _sf(sensor: str, kind: str, value: float | None = None, **kw: Any) -> dict[str, Any]:
    d: dict[str, Any] = {"table": "sensor_fault", "sensor": sensor, "kind": kind, **kw}
    if value is not None:
        d["value"] = value
    return d


#: name -> (true sensor or "" for a disturbance, drift?, generator of the fault table)
FAULT_FAMILY: dict[str, tuple[str, bool, Callable[[np.random.Generator], dict[str, Any]]]] = {
    "delta_p bias 0.1-0.5 MPa": ("delta_p", False, lambda g: _sf("delta_p", "bias", _sign(g) * _u(g, 1e5, 5e5))),
    "delta_p drift 0.05-0.5 MPa/s": ("delta_p", True, lambda g: _sf("delta_p", "drift", _sign(g) * _u(g, 5e4, 5e5))),
    "delta_p gain 10-20 %": ("delta_p", False, lambda g: _sf("delta_p", "gain", 1.0 + _sign(g) * _u(g, 0.1, 0.2))),
    "delta_p stuck": ("delta_p", False, lambda g: _sf("delta_p", "stuck")),
    "delta_p dropout 10-50 ms": ("delta_p", False, lambda g: _sf("delta_p", "dropout", duration_s=_u(g, 0.01, 0.05))),
    "delta_p noise x3-x10": ("delta_p", False, lambda g: _sf("delta_p", "noise", _u(g, 3.0, 10.0))),
    "p_a bias 0.1-0.5 MPa": ("p_a", False, lambda g: _sf("p_a", "bias", _sign(g) * _u(g, 1e5, 5e5))),
    "p_b gain 10-20 %": ("p_b", False, lambda g: _sf("p_b", "gain", 1.0 + _sign(g) * _u(g, 0.1, 0.2))),
    "position glitch 50-200 um": ("position", False, lambda g: _sf("position", "glitch", _sign(g) * _u(g, 5e-5, 2e-4))),
    "position stuck": ("position", False, lambda g: _sf("position", "stuck")),
    "position dropout 10-50 ms": (
        "position",
        False,
        lambda g: _sf("position", "dropout", duration_s=_u(g, 0.01, 0.05)),
    ),
    "position noise x3-x10": ("position", False, lambda g: _sf("position", "noise", _u(g, 3.0, 10.0))),
    "load 300-1000 N": (
        "",
        False,
        lambda g: {"table": "disturbance", "kind": "load", "value": _sign(g) * _u(g, 300, 1e3)},
    ),
    "external leak a/b": (
        "",
        False,
        lambda g: {
            "table": "disturbance",
            "kind": "external_leak",
            "value": _u(g, 3e-12, 1.5e-11),
            "chamber": "a" if g.random() < 0.5 else "b",
        },
    ),
    "entrained air 1-5 %": ("", False, lambda g: {"table": "disturbance", "kind": "air", "value": _u(g, 0.01, 0.05)}),
}


@dataclass(frozen=True)
class FaultCase:
    """One generated run of the family.

    Parameters
    ----------
    name : str
        Row of :data:`FAULT_FAMILY`.
    seed : int
        Case seed (sizes, condition, command, sensor noise).
    sensor : str
        True faulty sensor, ``""`` for a disturbance.
    entry : dict
        The ``[[sensor_fault]]`` or ``[[disturbance]]`` table (with ``start_s``).
    condition : int
        The actuator condition of the run.
    amplitude_rad_s, period_s, start_sign : float
        The step command.
    deadline_s : float
        Detection deadline after the onset [s].
    duration_s : float
        Run length [s].
    """

    name: str
    seed: int
    sensor: str
    entry: dict[str, Any]
    condition: int
    amplitude_rad_s: float
    period_s: float
    start_sign: int
    deadline_s: float
    duration_s: float

    @property
    def onset_s(self) -> float:
        """Fault onset [s]."""
        return float(self.entry["start_s"])


def fault_cases(seeds: Sequence[int], names: Sequence[str] | None = None) -> list[FaultCase]:
    """The cases of the family for the given seeds (one case per row and seed).

    Parameters
    ----------
    seeds : sequence of int
        Case seeds (:data:`TEST_SEEDS` to report).
    names : sequence of str, optional
        Rows of :data:`FAULT_FAMILY` (default all).

    Returns
    -------
    list of FaultCase
    """
    rows = list(FAULT_FAMILY) if names is None else list(names)
    for r in rows:
        if r not in FAULT_FAMILY:
            from ..params import suggest

            raise ParameterError(f"unknown fault {r!r}{suggest(r, list(FAULT_FAMILY))}")
    out = []
    index = {name: i for i, name in enumerate(FAULT_FAMILY)}
    for name in rows:
        i = index[name]  # the row's place in the family: a case does not depend on which other rows are chosen
        sensor, drift, gen = FAULT_FAMILY[name]
        for seed in seeds:
            g = np.random.default_rng([int(seed) & 0xFFFFFFFF, 0xFA017, i])
            cond = int(g.integers(1, 10))
            amp = _u(g, 60.0, 150.0)
            period = _u(g, 1.2, 2.4)
            sign = 1 if g.random() < 0.5 else -1
            onset = _u(g, 1.0, 1.6)
            entry = gen(g)
            entry["start_s"] = round(onset, 4)
            if drift:
                deadline = DRIFT_LEVEL_PA / abs(float(entry["value"])) + DRIFT_DEADLINE_S
            else:
                deadline = ABRUPT_DEADLINE_S
            dur = round(onset + max(deadline, 0.5) + 0.2, 3)
            out.append(FaultCase(name, int(seed), sensor, entry, cond, amp, period, sign, deadline, dur))
    return out


def case_scenario(case: FaultCase) -> dict[str, Any]:
    """Scenario mapping of a case (for :func:`ehafdd.scenarios.scenario_from_dict`).

    Parameters
    ----------
    case : FaultCase
    """
    entry = dict(case.entry)
    table = entry.pop("table")
    return {
        "scenario": {"name": f"{case.name}-s{case.seed}"},
        "input": {
            "kind": "steps",
            "amplitude_rad_s": case.amplitude_rad_s,
            "period_s": case.period_s,
            "start_sign": case.start_sign,
        },
        "segment": [{"duration_s": case.duration_s, "condition": case.condition}],
        table: [entry],
    }


def nine_condition_scenario(seed: int, segment_s: float = _SEGMENT_S) -> dict[str, Any]:
    """The nine conditions in a seeded random order, one segment each, the command reversing
    at each segment start with a seeded random size (60-150 rad/s).

    Parameters
    ----------
    seed : int
    segment_s : float
        Segment length [s].
    """
    g = np.random.default_rng([int(seed) & 0xFFFFFFFF, 0x9C0D])
    order = [int(c) for c in g.permutation(np.arange(1, 10))]
    return {
        "scenario": {"name": f"nine-s{seed}"},
        "input": {
            "kind": "random-steps",
            "min_rad_s": 60.0,
            "max_rad_s": 150.0,
            "period_s": 2.0 * segment_s,
            "seed": int(seed) % (2**31),
        },
        "segment": [{"duration_s": segment_s, "condition": c} for c in order],
    }


def _steady_mask(t: np.ndarray, omega: np.ndarray, cond: np.ndarray, fs: float) -> np.ndarray:
    """Samples at least SETTLE_S after the last command step (a change > STEP_RAD_S) or condition change."""
    change = np.zeros(t.shape[0], dtype=bool)
    change[0] = True
    change[1:] = (np.abs(np.diff(omega)) > STEP_RAD_S) | (np.diff(cond) != 0)
    last = np.maximum.accumulate(np.where(change, np.arange(t.shape[0]), 0))
    return (np.arange(t.shape[0]) - last) >= int(round(SETTLE_S * fs))  # type: ignore[no-any-return]


def benchmark_runs(seeds: Sequence[int]) -> Iterator[tuple[str, pd.DataFrame]]:
    """The diagnosis benchmark's generated scenarios of ``seeds`` (every input kind), simulated.

    Parameters
    ----------
    seeds : sequence of int
        Benchmark seeds (:data:`ehafdd.evaluation.families.DEV_SEEDS` to calibrate,
        :data:`ehafdd.evaluation.families.TEST_SEEDS` to report).

    Yields
    ------
    name : str
        ``<seed>/<input kind>``.
    run : pandas.DataFrame
        The log with its ``condition`` labels.
    """
    from ..params import default_params
    from ..plant import simulate
    from .families import generate_scenario, scenario_specs

    p = default_params()
    for spec in scenario_specs(tuple(int(s) for s in seeds)):
        sim = simulate(generate_scenario(spec), plant="rig", seed=spec.noise_seed, params=p)
        yield f"{spec.seed}/{spec.kind}", sim.to_pandas(true_state=False)


def _simulate(mapping: dict[str, Any], seed: int) -> pd.DataFrame:
    from ..plant import simulate

    return simulate(mapping, seed=int(seed)).to_pandas(true_state=False)  # type: ignore[no-any-return]


def calibrate_detectors(
    strategy: str,
    filtered: bool = True,
    seeds: Sequence[int] = DEV_SEEDS,
    novelty_false_alarm: float = 0.002,
    isolation_false_alarm: float = 0.001,
    window: int = 200,
    progress: Callable[[str], None] | None = None,
    diagnose_kw: Mapping[str, Any] | None = None,
    config: Any = None,
    novelty_margin: float = 1.0,
    novelty_settle_s: float = 0.0,
    benchmark_seeds: Sequence[int] = (),
) -> Any:
    """Novelty and isolation thresholds from nine-condition runs of development seeds.

    Parameters
    ----------
    strategy : str
        Registered strategy.
    filtered : bool
        Measurement path of the diagnosis.
    seeds : sequence of int
        Development seeds (:data:`DEV_SEEDS`).
    novelty_false_alarm, isolation_false_alarm : float
        Per-sample false-alarm probabilities of the two detectors (steady samples).
    window : int
        Window of both detectors [samples].
    progress : callable, optional
        Called with a line per run.
    diagnose_kw : mapping, optional
        Further arguments of :func:`ehafdd.imm.diagnose` (the bank, parameters, R, rule of
        the configuration the thresholds are for).
    config : DiagnosisConfig, optional
        Calibrate for this configuration (:func:`ehafdd.imm.diagnose_with`, e.g.
        :data:`ehafdd.defaults.PRODUCT`: its bank, parameters, R from each run's first
        second, measurement path); ``strategy`` and ``filtered`` must be its own.
    novelty_margin : float
        Factor >= 1 on the per-mode quantiles.  A quantile of ten runs holds its rate on
        held-out runs only while the bank's misfit in the named conditions looks alike
        from run to run; where a run can hold a misfit larger than every development
        run's, the margin keeps such runs from being called unknown (chosen by a
        leave-one-seed-out check on the development seeds, ``docs/sensor-faults.md``).
    novelty_settle_s : float
        No novelty verdict this long after the start and after each command step
        (:attr:`ehafdd.novelty.NoveltyConfig.settle`) [s]; the thresholds are quantiles
        over the steady samples, which leave out the same time.
    benchmark_seeds : sequence of int
        Also calibrate the novelty thresholds on the steady samples of the diagnosis
        benchmark's scenarios of these (development) seeds (:func:`benchmark_runs`): every
        input kind and speed range, where the bank's misfit in the named conditions is
        larger than on the step runs of the family (the isolation thresholds stay those
        of the nine-condition runs).

    Returns
    -------
    ehafdd.novelty.DetectorSettings
    """
    from ..imm import diagnose
    from ..isolation import IsolationConfig, calibrate_isolation
    from ..novelty import (
        DetectorSettings,
        NoveltyConfig,
        best_filter_nis,
        calibrate_mode_thresholds,
        windowed_mean,
    )

    _check_config(config, strategy, filtered)
    runs, stats, modes, masks = [], [], [], []
    n_modes = 9
    for seed in seeds:
        df = _simulate(nine_condition_scenario(seed), seed)
        if config is not None:
            d = _diagnose_config(df, config, consistency="nis", **dict(diagnose_kw or {}))
        else:
            d = diagnose(df, strategy, filtered=filtered, consistency="nis", **dict(diagnose_kw or {}))
        assert d.nis is not None
        n_modes = d.nis.shape[1]
        fs = 1.0 / float(np.median(np.diff(df["t"].to_numpy())))
        steady = _steady_mask(df["t"].to_numpy(), df["omega_cmd"].to_numpy(), df["condition"].to_numpy(), fs)
        runs.append(df)
        stats.append(windowed_mean(best_filter_nis(d.nis, d.smoothed_probabilities), window))
        modes.append(np.argmax(d.smoothed_probabilities, axis=1))
        masks.append(steady)
        if progress is not None:
            progress(f"calibration run seed {seed}: {len(df)} samples")
    for name, df in benchmark_runs(benchmark_seeds):
        if config is not None:
            d = _diagnose_config(df, config, consistency="nis", **dict(diagnose_kw or {}))
        else:
            d = diagnose(df, strategy, filtered=filtered, consistency="nis", **dict(diagnose_kw or {}))
        assert d.nis is not None
        t, cond = df["t"].to_numpy(), df["condition"].to_numpy()
        fs = 1.0 / float(np.median(np.diff(t)))
        stats.append(windowed_mean(best_filter_nis(d.nis, d.smoothed_probabilities), window))
        modes.append(np.argmax(d.smoothed_probabilities, axis=1))
        masks.append(_steady_mask(t, df["omega_cmd"].to_numpy(), cond, fs) & (cond >= 1))
        if progress is not None:
            progress(f"calibration run benchmark {name}: {len(df)} samples")
    if not (math.isfinite(novelty_margin) and novelty_margin >= 1.0):
        raise ParameterError(f"novelty_margin must be a finite number >= 1, got {novelty_margin!r}")
    thr = tuple(float(novelty_margin) * v for v in
                calibrate_mode_thresholds(stats, modes, n_modes, novelty_false_alarm, masks))  # fmt: skip
    fs0 = 1.0 / float(np.median(np.diff(runs[0]["t"].to_numpy()))) if runs else 1e4
    settle = int(round(float(novelty_settle_s) * fs0))
    ncfg = NoveltyConfig(threshold=thr, window=window, false_alarm=novelty_false_alarm, source="calibrated",
                         settle=settle)  # fmt: skip
    icfg = calibrate_isolation(runs, isolation_false_alarm, IsolationConfig(window=window))
    return DetectorSettings(
        strategy=strategy,
        filtered=filtered,
        novelty=ncfg,
        isolation=icfg,
        source=f"calibrated on development seeds {list(seeds)}"
        + (f" and diagnosis-benchmark seeds {list(benchmark_seeds)}" if benchmark_seeds else "")
        + ("" if novelty_margin == 1.0 else f", novelty margin {novelty_margin:g}")
        + ("" if config is None else f", for the configuration {config.describe()}"),
    )


def _check_config(config: Any, strategy: str, filtered: bool) -> None:
    if config is not None and (config.strategy != strategy or config.filtered != filtered):
        raise ParameterError(
            f"the configuration runs {config.strategy} ({'filtered' if config.filtered else 'unfiltered'}), "
            f"not {strategy} ({'filtered' if filtered else 'unfiltered'})"
        )


def _diagnose_config(df: pd.DataFrame, config: Any, **options: Any) -> Any:
    """:func:`ehafdd.imm.diagnose_with` without its R-window warnings (scored runs start from rest)."""
    import warnings

    from ..errors import EhafddWarning
    from ..imm import diagnose_with

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", EhafddWarning)
        return diagnose_with(df, config, **options)


@dataclass(frozen=True)
class FaultScore:
    """Scores of the family on test seeds.

    Attributes
    ----------
    cases : pandas.DataFrame
        One row per case: fault, seed, condition, size, flagged, delay_s, named_correctly,
        first_named.
    table : pandas.DataFrame
        One row per fault: runs, flagged probability, median delay, named-correctly
        probability, and the targets.
    nine : pandas.DataFrame
        One row per nine-condition test run: steady samples, false-unknown share (with the
        detectors on; ``false_unknown_on_correct``: of samples the bank decided right without
        them), accuracy with the detectors on and off.
    settings : Any
        The detector settings scored.
    strategy : str
    filtered : bool
    bench : pandas.DataFrame
        One row per diagnosis-benchmark scenario (``benchmark_seeds`` of
        :func:`score_faults`): scored and steady samples, the nine-condition accuracy with
        the detectors off and on, the false-unknown share of its steady samples, and the
        shares of scored samples with the novelty test's unknown and with a named sensor.
    """

    cases: pd.DataFrame
    table: pd.DataFrame
    nine: pd.DataFrame
    settings: Any
    strategy: str
    filtered: bool
    bench: pd.DataFrame = field(default_factory=pd.DataFrame)

    def bench_summary(self) -> dict[str, Any]:
        """Pooled benchmark numbers (empty without benchmark runs): accuracy off / on and its drop, shares."""
        b = self.bench
        if b.empty:
            return {}
        n, st = b["scored_samples"].to_numpy(), b["steady_samples"].to_numpy()
        off = float((b["accuracy_off"] * n).sum() / max(n.sum(), 1))
        on = float((b["accuracy_on"] * n).sum() / max(n.sum(), 1))
        return {
            "benchmark_runs": len(b),
            "benchmark_accuracy_detectors_off": off,
            "benchmark_accuracy_detectors_on": on,
            "benchmark_accuracy_drop_points": 100.0 * (off - on),
            "benchmark_false_unknown_rate": float((b["false_unknown"] * st).sum() / max(st.sum(), 1)),
            "benchmark_novelty_share": float((b["novelty_share"] * n).sum() / max(n.sum(), 1)),
            "benchmark_sensor_share": float((b["sensor_share"] * n).sum() / max(n.sum(), 1)),
        }

    def summary(self) -> dict[str, Any]:
        """The headline numbers (false-unknown rate, accuracy on / off, per-fault rows)."""
        if self.nine.empty:
            return {
                "strategy": self.strategy,
                "filtered": self.filtered,
                **self.bench_summary(),
                "faults": self.table.to_dict(orient="records"),
            }
        steady = self.nine["steady_samples"].sum()
        fu = float((self.nine["false_unknown"] * self.nine["steady_samples"]).sum() / max(steady, 1))
        fuc = float((self.nine["false_unknown_on_correct"] * self.nine["steady_samples"]).sum() / max(steady, 1))
        acc_on = float((self.nine["accuracy_on"] * self.nine["steady_samples"]).sum() / max(steady, 1))
        acc_off = float((self.nine["accuracy_off"] * self.nine["steady_samples"]).sum() / max(steady, 1))
        return {
            "strategy": self.strategy,
            "filtered": self.filtered,
            "false_unknown_rate": fu,
            "false_unknown_on_correct_rate": fuc,
            "accuracy_detectors_off": acc_off,
            "accuracy_detectors_on": acc_on,
            "accuracy_drop_points": 100.0 * (acc_off - acc_on),
            **self.bench_summary(),
            "faults": self.table.to_dict(orient="records"),
        }

    def to_pandas(self) -> pd.DataFrame:
        """The per-fault table."""
        return self.table.copy()

    def plot(self, path: str | None = None) -> Any:
        """Flagged and named-correctly probability per fault beside the targets.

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

        tb = self.table
        y = np.arange(len(tb))
        fig, ax = plt.subplots(figsize=(9, 0.35 * len(tb) + 1.5), constrained_layout=True)
        ax.barh(y - 0.2, tb["flagged"], height=0.4, label="flagged in time")
        ax.barh(y + 0.2, tb["named_correctly"], height=0.4, label="named correctly")
        ax.axvline(0.95, color="tab:blue", ls="--", lw=0.8, label="target flagged 0.95")
        ax.axvline(0.90, color="tab:orange", ls="--", lw=0.8, label="target named 0.90")
        ax.set_yticks(y, tb["fault"])
        ax.invert_yaxis()
        ax.set_xlim(0, 1.02)
        ax.set_xlabel("share of test runs")
        ax.set_title(f"faults outside the nine: {self.strategy}, {'filtered' if self.filtered else 'unfiltered'}")
        ax.legend(loc="center left", bbox_to_anchor=(1.0, 0.5), fontsize=8)
        if path is not None:
            from .._atomic import save_figure

            save_figure(fig, path, dpi=120)
            plt.close(fig)
        return fig


def _size(case: FaultCase) -> float:
    v = case.entry.get("value", case.entry.get("duration_s", math.nan))
    return float(v) if v is not None else math.nan


def score_faults(
    settings: Any,
    seeds: Sequence[int] = TEST_SEEDS,
    names: Sequence[str] | None = None,
    drop: bool = True,
    progress: Callable[[str], None] | None = None,
    diagnose_kw: Mapping[str, Any] | None = None,
    ports: bool = True,
    nine: bool = True,
    config: Any = None,
    benchmark_seeds: Sequence[int] = (),
) -> FaultScore:
    """Score the detectors on the fault family and on nine-condition runs (test seeds).

    Parameters
    ----------
    settings : DetectorSettings
        From :func:`calibrate_detectors` (development seeds) or the packaged file.
    seeds : sequence of int
        Test seeds.
    names : sequence of str, optional
        Rows of :data:`FAULT_FAMILY` (default all).
    drop : bool
        Diagnose on without flagged sensors (``--missing predict``).
    progress : callable, optional
        Called with a line per run.
    diagnose_kw : mapping, optional
        Further arguments of :func:`ehafdd.imm.diagnose` (as given to :func:`calibrate_detectors`).
    ports : bool
        The logs carry the port pressures ``p_a_pa`` / ``p_b_pa`` beside ``delta_p_pa``
        (False: they are removed, as from a log of the differential reading alone).
    nine : bool
        Also score the nine-condition runs (false unknowns, accuracy).
    config : DiagnosisConfig, optional
        Diagnose with this configuration (as given to :func:`calibrate_detectors`).
    benchmark_seeds : sequence of int
        Also score the diagnosis benchmark's scenarios of these (test) seeds
        (:func:`benchmark_runs`): the nine-condition accuracy with the detectors on and off
        (:attr:`FaultScore.bench`).

    Returns
    -------
    FaultScore
    """
    from ..novelty import check_diagnosis

    kw = dict(diagnose_kw or {})
    strategy, filtered = settings.strategy, settings.filtered
    _check_config(config, strategy, filtered)
    path_kw: dict[str, Any] = {"config": config} if config is not None else {"filtered": filtered}
    rows = []
    drop_cols = [] if ports else ["p_a_pa", "p_b_pa"]
    for case in fault_cases(seeds, names):
        df = _simulate(case_scenario(case), case.seed).drop(columns=drop_cols)
        chk = check_diagnosis(
            df, strategy, novelty=settings.novelty, isolation=settings.isolation, drop=drop,
            missing="predict", **path_kw, **kw,
        )  # fmt: skip
        t = df["t"].to_numpy()
        on = t >= case.onset_s - 1e-9
        due = on & (t < case.onset_s + case.deadline_s)
        flagged = chk.unknown | (chk.sensor_fault != "")
        hit = np.flatnonzero(flagged & due)
        named = chk.sensor_fault[due]
        named = named[named != ""]
        first = str(named[0]) if named.size else ""
        correct = (first == case.sensor) if case.sensor else (named.size == 0)
        rows.append(
            {
                "fault": case.name,
                "seed": case.seed,
                "condition": case.condition,
                "size": _size(case),
                "flagged": bool(hit.size),
                "delay_s": float(t[hit[0]] - case.onset_s) if hit.size else math.nan,
                "named_correctly": bool(correct),
                "first_named": first,
                "false_before_onset": float(np.mean(flagged[(t < case.onset_s) & (t > SETTLE_S)])),
            }  # fmt: skip
        )
        if progress is not None:
            progress(f"{case.name} seed {case.seed}: flagged {bool(hit.size)}, named {first or '-'}")
    cases = pd.DataFrame(rows)
    table_rows = []
    for name, g in cases.groupby("fault", sort=False):
        sensor, drift, _ = FAULT_FAMILY[str(name)]
        table_rows.append(
            {
                "fault": name,
                "runs": len(g),
                "flagged": float(g["flagged"].mean()),
                "median_delay_s": float(g["delay_s"].median()) if g["flagged"].any() else math.nan,
                "named_correctly": float(g["named_correctly"].mean()),
                "deadline": "1 s after 0.1 MPa" if drift else f"{ABRUPT_DEADLINE_S:g} s",
                "target_flagged": 0.95,
                "target_named": 0.90 if sensor else math.nan,
            }  # fmt: skip
        )
    table = pd.DataFrame(table_rows)
    nine_rows = []
    from ..imm import diagnose

    for seed in seeds if nine else ():
        df = _simulate(nine_condition_scenario(seed), seed).drop(columns=drop_cols)
        chk = check_diagnosis(
            df, strategy, novelty=settings.novelty, isolation=settings.isolation, drop=drop, **path_kw, **kw
        )
        off = (
            _diagnose_config(df, config, **kw)
            if config is not None
            else diagnose(df, strategy, filtered=filtered, **kw)
        )
        t, cond = df["t"].to_numpy(), df["condition"].to_numpy()
        fs = 1.0 / float(np.median(np.diff(t)))
        steady = _steady_mask(t, df["omega_cmd"].to_numpy(), cond, fs) & (cond >= 1)
        flagged = chk.unknown | (chk.sensor_fault != "")
        nine_rows.append(
            {
                "seed": int(seed),
                "steady_samples": int(steady.sum()),
                "false_unknown": float(flagged[steady].mean()),
                "false_unknown_on_correct": float((flagged & (off.decision == cond))[steady].mean()),
                "novelty_share": float(chk.novelty.unknown[steady].mean()) if chk.novelty is not None else 0.0,
                "sensor_share": float((chk.sensor_fault[steady] != "").mean()),
                "accuracy_on": float(np.mean(chk.decision[steady] == cond[steady])),
                "accuracy_off": float(np.mean(off.decision[steady] == cond[steady])),
            }  # fmt: skip
        )
        if progress is not None:
            progress(f"nine conditions seed {seed}: false unknown {nine_rows[-1]['false_unknown']:.4f}")
    bench_rows = []
    for name, df in benchmark_runs(benchmark_seeds):
        df = df.drop(columns=drop_cols)
        chk = check_diagnosis(
            df, strategy, novelty=settings.novelty, isolation=settings.isolation, drop=drop, **path_kw, **kw
        )
        off = (
            _diagnose_config(df, config, **kw)
            if config is not None
            else diagnose(df, strategy, filtered=filtered, **kw)
        )
        t, cond = df["t"].to_numpy(), df["condition"].to_numpy()
        fs = 1.0 / float(np.median(np.diff(t)))
        scored = off.scored()
        steady = _steady_mask(t, df["omega_cmd"].to_numpy(), cond, fs) & scored
        flagged = chk.unknown | (chk.sensor_fault != "")
        nov_u = chk.novelty.unknown if chk.novelty is not None else np.zeros(t.shape[0], dtype=bool)
        bench_rows.append(
            {
                "scenario": name,
                "scored_samples": int(scored.sum()),
                "steady_samples": int(steady.sum()),
                "accuracy_off": float(np.mean(off.decision[scored] == cond[scored])) if scored.any() else math.nan,
                "accuracy_on": float(np.mean(chk.decision[scored] == cond[scored])) if scored.any() else math.nan,
                "false_unknown": float(flagged[steady].mean()) if steady.any() else 0.0,
                "novelty_share": float(nov_u[scored].mean()) if scored.any() else 0.0,
                "sensor_share": float((chk.sensor_fault[scored] != "").mean()) if scored.any() else 0.0,
            }  # fmt: skip
        )
        if progress is not None:
            r = bench_rows[-1]
            progress(f"benchmark {name}: accuracy off {r['accuracy_off']:.4f} on {r['accuracy_on']:.4f}")
    return FaultScore(
        cases=cases, table=table, nine=pd.DataFrame(nine_rows), settings=settings, strategy=strategy,
        filtered=filtered, bench=pd.DataFrame(bench_rows),
    )  # fmt: skip
