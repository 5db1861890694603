r"""The diagnosis benchmark: generated scenarios x strategies x banks x decision rules.

One *task* is one generated scenario (:mod:`ehafdd.evaluation.families`): it is
simulated once on the rig, diagnosed by every filter configuration
(:class:`BankConfig`: strategy, interacting or independent bank, filtered or not, the
source of R), scored under every decision rule (:class:`ehafdd.decision.DecisionRule`),
and the oracle of :mod:`ehafdd.evaluation.oracle` is run on the same measurements for
every oracle window.  Tasks are independent and deterministic, so they run serially or
through any ``mapper(func, items)`` (the CLI passes the Dask mapper of
:func:`ehafdd.sweep.map_tasks`); the result is the same either way.

Sources of R (measurement-noise covariance of the filters):

``thesis``
    the printed values of Section 6 (the library's default in the first release);
``test1``
    eq. (6-8) on the Test 1 segment 1.1-1.9 s of a Test 1 run simulated with the same
    noise seed (what ``reproduce`` does; a user's actuator does not run Test 1, so this
    is the benchmark's "as reproduced" setting, not a product option);
``data``
    eq. (6-8) on the run itself: the first ``r_window_s`` seconds of the log (the
    scenario's normal lead-in), each channel detrended by a least-squares line
    (:func:`ehafdd.signals.measurement_noise_cov` with ``detrend=True``) so that a ramp
    or a slow input is not counted as noise; position keeps the encoder rule 1e-12 m^2.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pandas as pd

from .._atomic import atomic_open, save_figure
from ..decision import PRODUCT_RULE, THESIS_RULE, DecisionRule, bank_separability_table, condition_levels, decide_all
from ..defaults import PRODUCT, DiagnosisConfig
from ..errors import ParameterError
from ..strategies import strategy_names
from .families import DEV_SEEDS, INPUT_KINDS, TEST_SEEDS, FamilySpec, ScenarioSpec, generate_scenario, scenario_specs
from .oracle import DEFAULT_WINDOW_S, oracle_probabilities, replay_conditions, window_log_likelihoods
from .scoring import RunScore, score_run, summarize

__all__ = [
    "SCHEMA",
    "R_SOURCES",
    "BANKS",
    "BankConfig",
    "BenchmarkConfig",
    "BenchmarkResult",
    "default_configs",
    "evaluate_scenario",
    "run_benchmark",
    "seed_set",
    "RULES",
    "named_rules",
    "rescore",
    "eq68_noise",
    "thesis_tests",
    "PRODUCT_CONFIG",
    "bank_config",
]

SCHEMA = "ehafdd.evaluate/1"
R_SOURCES = ("thesis", "test1", "data")
BANKS = ("interacting", "independent")
BANK_PARAMS = ("given", "plant-identified", "plant-identified-orifice")


@dataclass(frozen=True)
class BankConfig:
    """One filter configuration of the benchmark.

    Parameters
    ----------
    strategy : str
        A registered strategy (:func:`ehafdd.strategies.strategy_names`).
    bank : {'interacting', 'independent'}
    filtered : bool
    r_source : {'thesis', 'test1', 'data'}
    bank_params : {'given', 'plant-identified', 'plant-identified-orifice'}
        The parameter set passed to the benchmark, or the same with leakage and friction
        re-fitted on the plant over 15-150 rad/s (:mod:`ehafdd.evaluation.identified`).
    causal : bool
        Causal measurements (as ``monitor`` streams them) instead of the zero-phase offline
        ones of the thesis and ``reproduce`` (default).
    """

    strategy: str
    bank: str = "interacting"
    filtered: bool = True
    r_source: str = "test1"
    bank_params: str = "given"
    causal: bool = False

    def __post_init__(self) -> None:
        if self.strategy not in strategy_names():
            raise ParameterError(f"strategy must be one of {', '.join(strategy_names())}, got {self.strategy!r}")
        if self.bank not in BANKS:
            raise ParameterError(f"bank must be one of {', '.join(BANKS)}, got {self.bank!r}")
        if self.r_source not in R_SOURCES:
            raise ParameterError(f"r_source must be one of {', '.join(R_SOURCES)}, got {self.r_source!r}")
        if self.bank_params not in BANK_PARAMS:
            raise ParameterError(f"bank_params must be one of {', '.join(BANK_PARAMS)}, got {self.bank_params!r}")

    @property
    def name(self) -> str:
        """``strategy/bank/filtered|unfiltered/R source``."""
        meas = "filtered" if self.filtered else "unfiltered"
        extra = ("" if self.bank_params == "given" else f"/{self.bank_params}") + ("/causal" if self.causal else "")
        return f"{self.strategy}/{self.bank}/{meas}/R={self.r_source}{extra}"


def bank_config(config: DiagnosisConfig) -> BankConfig:
    """The benchmark's view of a :class:`ehafdd.defaults.DiagnosisConfig` (its filter part; the rule is separate).

    Parameters
    ----------
    config : DiagnosisConfig
        With ``r_source`` 'thesis' or 'data' (a head window: the benchmark's ``r_window_s``;
        an absolute segment: the Test 1 segment, ``'test1'``).
    """
    if config.r_source == "thesis":
        rs = "thesis"
    elif config.r_source == "data":
        rs = "data" if config.r_segment_s is None else "test1"
    else:
        raise ParameterError(f"benchmark: R from a file ({config.r_source}) is not a benchmark source")
    bp = "given" if config.bank_params == "thesis" else config.bank_params
    return BankConfig(config.strategy, config.bank, config.filtered, rs, bp, causal=config.causal)


#: The product configuration (:data:`ehafdd.defaults.PRODUCT`, where its values are set): the one
#: that scored best on the development seeds, with :data:`ehafdd.decision.PRODUCT_RULE`.
PRODUCT_CONFIG = bank_config(PRODUCT)


def default_configs(filtered: bool = True, r_source: str = "test1") -> tuple[BankConfig, ...]:
    """Every registered strategy (:func:`ehafdd.strategies.strategy_names`) with both banks."""
    return tuple(BankConfig(s, b, filtered, r_source) for s in strategy_names() for b in BANKS)


@dataclass(frozen=True)
class BenchmarkConfig:
    """What the benchmark runs.

    Parameters
    ----------
    configs : tuple of BankConfig
    rules : tuple of (name, DecisionRule)
        Every configuration is scored under every rule.
    oracle_windows_s : tuple of float
        Oracle windows (empty: no oracle).
    settle_s : float
        Steady normal running starts this long after the run start and every change.
    hold_s : float
        Isolation counts once the decision holds this long.
    r_window_s : float
        Window of R estimated from the data (``r_source = 'data'``).
    save_dir : str, optional
        Folder where every task also writes its probabilities (``<scenario>.npz``: ``t``,
        ``labels``, ``omega``, and ``p__<config>`` per configuration, every
        ``save_decimation``-th sample, float32) for :func:`rescore`.
    save_decimation : int
    gate_source : {'model', 'rig'}
        Separability table of gated rules: the bank's model eq. (6-4) with the unfiltered
        printed R (what a product knows), or the rig (the physical limit).
    family : FamilySpec
    """

    configs: tuple[BankConfig, ...] = field(default_factory=default_configs)
    rules: tuple[tuple[str, DecisionRule], ...] = (("argmax", THESIS_RULE),)
    oracle_windows_s: tuple[float, ...] = (DEFAULT_WINDOW_S,)
    settle_s: float = 0.5
    hold_s: float = 0.05
    r_window_s: float = 1.0
    gate_source: str = "model"
    save_dir: str | None = None
    save_decimation: int = 5
    family: FamilySpec = FamilySpec()

    def __post_init__(self) -> None:
        if not self.configs and not self.oracle_windows_s:
            raise ParameterError("benchmark: nothing to run (no configurations and no oracle)")
        if not self.rules:
            raise ParameterError("benchmark: need at least one decision rule")
        if self.gate_source not in ("model", "rig"):
            raise ParameterError(f"benchmark: gate_source must be 'model' or 'rig', got {self.gate_source!r}")
        names = [n for n, _ in self.rules]
        if len(set(names)) != len(names):
            raise ParameterError("benchmark: decision rule names must be unique")

    def to_dict(self) -> dict[str, Any]:
        """Plain dict for the JSON output."""
        return {
            "configs": [dataclasses.asdict(c) for c in self.configs],
            "rules": {n: r.to_dict() for n, r in self.rules},
            "oracle_windows_s": list(self.oracle_windows_s),
            "settle_s": self.settle_s,
            "hold_s": self.hold_s,
            "r_window_s": self.r_window_s,
            "gate_source": self.gate_source,
            "family": dataclasses.asdict(self.family),
        }


#: Decision rules by name (``ehafdd evaluate run --rules``).
RULES: dict[str, DecisionRule] = {"argmax": THESIS_RULE, "product": PRODUCT_RULE}
_RULE_KEYS = (
    "threshold",
    "hysteresis",
    "confirm_s",
    "gate_distance",
    "gate_window_s",
    "min_speed_rad_s",
    "evidence_nat_s",
    "lag_s",
)


def named_rules(specs: Sequence[str]) -> tuple[tuple[str, DecisionRule], ...]:
    """Rules from names of :data:`RULES` or ``threshold=T,hysteresis=H,confirm_s=C`` specs."""
    out = []
    for sp in specs:
        if sp in RULES:
            out.append((sp, RULES[sp]))
            continue
        kw: dict[str, float] = {}
        for part in sp.split(","):
            k, sep, v = part.partition("=")
            if not sep or k.strip() not in _RULE_KEYS:
                raise ParameterError(
                    f"decision rule {sp!r}: a name ({', '.join(RULES)}) or key=value pairs of "
                    f"{', '.join(_RULE_KEYS)} joined by commas"
                )
            try:
                kw[k.strip()] = float(v)
            except ValueError:
                raise ParameterError(f"decision rule {sp!r}: {k.strip()} must be a number") from None
        out.append((sp, DecisionRule(**kw)))
    return tuple(out)


def seed_set(name_or_seeds: str | Sequence[int]) -> tuple[int, ...]:
    """``'dev'`` / ``'test'`` or explicit seeds."""
    if isinstance(name_or_seeds, str):
        if name_or_seeds == "dev":
            return DEV_SEEDS
        if name_or_seeds == "test":
            return TEST_SEEDS
        raise ParameterError(f"seed set must be 'dev', 'test' or a list of integers, got {name_or_seeds!r}")
    return tuple(int(s) for s in name_or_seeds)


#: Test 1 segment of eq. (6-8) used by ``reproduce`` [s] (Section 6.1).
TEST1_R_SEGMENT_S = (1.1, 1.9)


def _noise_params(params: Any, run: pd.DataFrame | None, cfg: BankConfig, bench: BenchmarkConfig, seed: int,
                  cache: dict) -> Any:  # fmt: skip
    if cfg.r_source == "thesis":
        return params
    key = (cfg.r_source, cfg.filtered, cfg.causal)
    if key not in cache:
        if cfg.r_source == "test1":
            from ..plant import simulate

            t1 = simulate("test1", plant="rig", seed=seed).to_pandas(true_state=False)
            cache[key] = eq68_noise(t1, cfg.filtered, TEST1_R_SEGMENT_S, detrend=False)
        else:
            assert run is not None
            t0 = float(run["t"].iloc[0])
            cache[key] = eq68_noise(run, cfg.filtered, (t0, t0 + bench.r_window_s), detrend=True, causal=cfg.causal)
    R = dict(params.filters.measurement_noise_cov)
    meas = "filtered" if cfg.filtered else "unfiltered"
    for kind in ("ekf", "svsf"):
        R[f"{kind}_{meas}"] = cache[key][kind]
    return dataclasses.replace(params, filters=dataclasses.replace(params.filters, measurement_noise_cov=R))


def eq68_noise(
    run: pd.DataFrame,
    filtered: bool,
    segment_s: tuple[float, float],
    detrend: bool,
    position_var: float = 1e-12,
    causal: bool = False,
) -> dict[str, Any]:
    """R of eq. (6-8) on a segment of a run: ``{"ekf": (2, 2), "svsf": (4, 4)}``, diagonal.

    :func:`ehafdd.measurements.estimate_measurement_noise` on the measurement channels the
    bank sees (zero-phase, or causal with ``causal``; filtered or not); ``detrend`` removes
    a least-squares line per channel instead of the mean; the position entry is the
    encoder rule ``position_var`` (as ``reproduce``).

    Parameters
    ----------
    run : DataFrame
    filtered : bool
    segment_s : (float, float)
        Absolute window [s].
    detrend : bool
    position_var : float
        Position entry [m^2].
    causal : bool

    References
    ----------
    Thesis eq. (6-8), Section 6.1.
    """
    from ..measurements import estimate_measurement_noise

    r = estimate_measurement_noise(run, filtered, segment_s=segment_s, detrend=detrend, position_var=position_var,
                                   causal=causal)  # fmt: skip
    return {"ekf": r["ekf"], "svsf": r["svsf"]}


def _gate_table(params: Any, source: str, window_s: float) -> Any:
    """Separability table of the gate: from the rig (physical limit) or the bank's model eq. (6-4)."""
    if source == "rig":
        from .oracle import separability_map

        return separability_map(np.arange(5.0, 161.0, 5.0), window_s=window_s).table()
    return bank_separability_table(params, window_s)


def _bank_base(params: Any, bank_params: str) -> Any:
    """The bank's parameters: ``params`` as given, or re-fitted on the plant (either leakage law)."""
    if bank_params == "given":
        return params
    from .identified import plant_identified_params

    return plant_identified_params(params, leakage_law="orifice" if bank_params.endswith("-orifice") else "linear")


def _cached_table(tables: dict, params: Any, source: str, rule: DecisionRule, config: str) -> Any:
    """Gate table of ``rule`` for configuration ``config`` (the bank's own parameters for the model table)."""
    if rule.gate_distance <= 0:
        return None
    kind = next((b for b in BANK_PARAMS[1:] if f"/{b}/" in f"{config}/"), "given")
    key = (kind, rule.gate_window_s)
    if key not in tables:
        base = _bank_base(params, kind) if source == "model" else params
        tables[key] = _gate_table(base, source, rule.gate_window_s)
    return tables[key]


def _levels_true(labels: np.ndarray, params: Any) -> tuple[np.ndarray, np.ndarray]:
    leak = np.full(labels.shape, -9, dtype=np.int64)
    fric = np.full(labels.shape, -9, dtype=np.int64)
    lv, fv = condition_levels(params, range(1, 10))
    ok = (labels >= 1) & (labels <= 9)
    leak[ok] = lv[labels[ok] - 1]
    fric[ok] = fv[labels[ok] - 1]
    return leak, fric


def evaluate_scenario(spec: ScenarioSpec, bench: BenchmarkConfig, params: Any = None) -> list[RunScore]:
    """Simulate, diagnose and score one generated scenario under every configuration and rule.

    Returns
    -------
    list of RunScore
        One per (configuration, rule) and per (oracle window, rule); ``config`` names it
        as ``<BankConfig.name>|<rule>`` or ``oracle/<window ms>ms|<rule>``.
    """
    from ..imm import diagnose
    from ..params import default_params
    from ..plant import simulate

    p = default_params() if params is None else params
    sc = generate_scenario(spec)
    sim = simulate(sc, plant="rig", seed=spec.noise_seed, params=p)
    run = sim.to_pandas(true_state=False)
    bare = run.drop(columns=["condition"])
    labels = run["condition"].to_numpy(dtype=np.int64)
    t = run["t"].to_numpy(dtype=float)
    dt = float(p.actuator.sample_time)
    lev_true = _levels_true(labels, p)
    extra = {"max_abs_position_m": float(np.max(np.abs(sim.position_true_m))),
             "speed_rms_rad_s": float(np.sqrt(np.mean(sim.omega_cmd**2)))}  # fmt: skip
    out: list[RunScore] = []
    cache: dict = {}

    omega = run["omega_cmd"].to_numpy(dtype=float)
    tables: dict[tuple[str, float], Any] = {}

    def table_for(rule: DecisionRule, name: str) -> Any:
        return _cached_table(tables, p, bench.gate_source, rule, name)

    saved: dict[str, np.ndarray] = {}

    def add(name: str, probs: np.ndarray, modes: Sequence[int], wall: float) -> None:
        if bench.save_dir is not None:
            saved[f"p__{name}"] = probs[:: bench.save_decimation].astype(np.float32)
            saved[f"m__{name}"] = np.asarray(modes, dtype=np.int64)
        lv, fv = condition_levels(p, modes)
        for rname, rule in bench.rules:
            dec, dl, df = decide_all(probs, omega, modes, lv, fv, rule, dt, table_for(rule, name))
            levels = (dl, df)
            out.append(score_run(
                scenario=spec.name, kind=spec.kind, seed=spec.seed, config=f"{name}|{rname}", t=t, labels=labels,
                probabilities=probs, mode_numbers=modes, decisions=dec, level_true=lev_true,
                level_decisions=levels, settle_s=bench.settle_s, hold_s=bench.hold_s,
                extra={**extra, "wall_s": wall}, latency_s=rule.lag_s,
            ))  # fmt: skip

    ident: dict[str, Any] = {}
    for cfg in bench.configs:
        t0 = time.perf_counter()
        if cfg.bank_params not in ident:
            ident[cfg.bank_params] = _bank_base(p, cfg.bank_params)
        base = ident[cfg.bank_params]
        pc = _noise_params(base, run, cfg, bench, spec.noise_seed, cache)
        res = diagnose(bare, cfg.strategy, params=pc, filtered=cfg.filtered, interacting=cfg.bank == "interacting",
                       causal=cfg.causal)  # fmt: skip
        add(cfg.name, res.smoothed_probabilities, res.mode_numbers, time.perf_counter() - t0)
    if bench.oracle_windows_s:
        t0 = time.perf_counter()
        replays = replay_conditions(sc)
        wall = time.perf_counter() - t0
        for w in bench.oracle_windows_s:
            t1 = time.perf_counter()
            ll, conds = window_log_likelihoods(sim.position_m, sim.delta_p_pa, replays, w, dt, sim.sensors)
            add(f"oracle/{w * 1e3:g}ms", oracle_probabilities(ll), conds, wall + time.perf_counter() - t1)
    if bench.save_dir is not None:
        from pathlib import Path

        k = bench.save_decimation
        arrays: dict[str, Any] = {"t": t[::k], "labels": labels[::k], "omega": omega[::k], "kind": spec.kind,
                                  "seed": spec.seed, **saved}  # fmt: skip
        with atomic_open(Path(bench.save_dir) / f"{spec.name}.npz") as fh:
            np.savez_compressed(fh, **arrays)
    return out


def rescore(save_dir: str, bench: BenchmarkConfig, params: Any = None, configs: Sequence[str] | None = None,
            seeds: Sequence[int] | None = None) -> BenchmarkResult:  # fmt: skip
    """Score saved probabilities (``BenchmarkConfig.save_dir``) under ``bench.rules``.

    The samples are the saved (decimated) ones, so delays have that resolution; used to
    choose decision rules on the development seeds without re-running the filters.
    """
    from pathlib import Path

    from ..params import default_params

    p = default_params() if params is None else params
    out: list[RunScore] = []
    seen_seeds: list[int] = []
    kinds: list[str] = []
    tables: dict[tuple[str, float], Any] = {}
    for f in sorted(Path(save_dir).glob("*.npz")):
        z = np.load(f)
        seed, kind = int(z["seed"]), str(z["kind"])
        if seeds is not None and seed not in seeds:
            continue
        seen_seeds.append(seed)
        kinds.append(kind)
        t, labels, omega = z["t"], z["labels"].astype(np.int64), z["omega"]
        dt = float(np.median(np.diff(t)))
        lev_true = _levels_true(labels, p)
        for key in z.files:
            if not key.startswith("p__"):
                continue
            name = key[3:]
            if configs is not None and name not in configs:
                continue
            probs = z[key].astype(float)
            modes = tuple(int(c) for c in z["m__" + name])
            lv, fv = condition_levels(p, modes)
            for rname, rule in bench.rules:
                tab = _cached_table(tables, p, bench.gate_source, rule, name)
                dec, dl, df = decide_all(probs, omega, modes, lv, fv, rule, dt, tab)
                out.append(score_run(
                    scenario=f.stem, kind=kind, seed=seed, config=f"{name}|{rname}", t=t, labels=labels,
                    probabilities=probs, mode_numbers=modes, decisions=dec, level_true=lev_true,
                    level_decisions=(dl, df), settle_s=bench.settle_s, hold_s=bench.hold_s, latency_s=rule.lag_s,
                ))  # fmt: skip
    return BenchmarkResult(scores=tuple(out), bench=bench, seeds=tuple(dict.fromkeys(seen_seeds)),
                           kinds=tuple(k for k in INPUT_KINDS if k in kinds))  # fmt: skip


Mapper = Callable[[Callable[..., Any], Sequence[Any]], Sequence[Any]]


def _serial(func: Callable[..., Any], items: Sequence[Any]) -> list[Any]:
    return [func(x) for x in items]


@dataclass(frozen=True)
class _Task:
    bench: BenchmarkConfig
    params: Any

    def __call__(self, spec: ScenarioSpec) -> list[RunScore]:
        return evaluate_scenario(spec, self.bench, self.params)


def run_benchmark(
    seeds: str | Sequence[int] = "dev",
    bench: BenchmarkConfig | None = None,
    kinds: Sequence[str] | None = None,
    params: Any = None,
    mapper: Mapper | None = None,
) -> BenchmarkResult:
    """Run the benchmark over the scenarios of ``seeds`` x ``kinds``.

    Parameters
    ----------
    seeds : 'dev', 'test' or sequence of int
        Benchmark seeds (each gives one scenario per input kind).
    bench : BenchmarkConfig, optional
    kinds : sequence of str, optional
        Input kinds (default all, :data:`INPUT_KINDS`).
    params : EHAParams, optional
        Filter parameters (default: thesis).
    mapper : callable, optional
        ``mapper(func, items) -> results`` (default serial, in order).

    Returns
    -------
    BenchmarkResult
    """
    b = BenchmarkConfig() if bench is None else bench
    specs = scenario_specs(seed_set(seeds), tuple(kinds) if kinds else None, b.family)
    t0 = time.perf_counter()
    parts = (mapper or _serial)(_Task(b, params), specs)
    scores = tuple(s for part in parts for s in part)
    return BenchmarkResult(scores=scores, bench=b, seeds=seed_set(seeds),
                           kinds=tuple(kinds) if kinds else INPUT_KINDS, wall_s=time.perf_counter() - t0)  # fmt: skip


_TABLE_METRICS = (
    "accuracy", "accuracy_determined", "coverage", "worst_condition", "worst_condition_accuracy", "tdr", "far",
    "fia", "detection_delay_median_s", "isolation_delay_median_s", "decision_latency_s", "isolation_latency_median_s",
    "isolated_share", "change_ratio", "brier",
    "ece", "leakage_accuracy", "leakage_coverage", "friction_accuracy", "friction_coverage", "n_runs", "n_samples",
)  # fmt: skip


@dataclass(frozen=True)
class BenchmarkResult:
    """Scores of a benchmark run.

    Attributes
    ----------
    scores : tuple of RunScore
        One per (scenario, configuration | rule).
    bench : BenchmarkConfig
    seeds : tuple of int
    kinds : tuple of str
    wall_s : float
    """

    scores: tuple[RunScore, ...]
    bench: BenchmarkConfig
    seeds: tuple[int, ...]
    kinds: tuple[str, ...]
    wall_s: float = 0.0

    @property
    def configs(self) -> tuple[str, ...]:
        """Configuration names (``<bank config>|<rule>``), in run order."""
        return tuple(dict.fromkeys(s.config for s in self.scores))

    def select(self, config: str, kind: str | None = None, seed: int | None = None) -> list[RunScore]:
        """Scores of one configuration (optionally one kind / seed)."""
        return [s for s in self.scores if s.config == config and (kind is None or s.kind == kind)
                and (seed is None or s.seed == seed)]  # fmt: skip

    def summary(self, config: str, kind: str | None = None) -> dict[str, Any]:
        """Pooled metrics (:func:`ehafdd.evaluation.scoring.summarize`)."""
        return summarize(self.select(config, kind))

    def seed_accuracies(self, config: str) -> list[float]:
        """Overall accuracy per benchmark seed."""
        return [summarize(self.select(config, seed=s))["accuracy"] for s in self.seeds if self.select(config, seed=s)]

    def oracle_config(self, rule: str, window_s: float | None = None) -> str | None:
        """Name of the scored oracle configuration of ``rule`` (100 ms window if run, else the first; None if absent)."""
        ws = self.bench.oracle_windows_s
        if not ws:
            return None
        if window_s is None:
            w = DEFAULT_WINDOW_S if DEFAULT_WINDOW_S in ws else ws[0]
        else:
            w = window_s
        name = f"oracle/{w * 1e3:g}ms|{rule}"
        return name if any(s.config == name for s in self.scores) else None

    def to_pandas(self, by: str = "kind") -> pd.DataFrame:
        """Metrics table.

        Parameters
        ----------
        by : {'kind', 'condition', 'scenario'}
            ``kind``: one row per configuration and input kind plus ``all``, with the
            spread of the overall accuracy over seeds and the ratio to the oracle (same
            rule, the default window when run, else the first); ``condition``: per configuration and true condition;
            ``scenario``: per configuration and scenario.
        """
        rows = []
        for cfg in self.configs:
            rule = cfg.split("|")[-1]
            ocfg = self.oracle_config(rule)
            if by == "kind":
                for kind in (*self.kinds, "all"):
                    sel = self.select(cfg, None if kind == "all" else kind)
                    if not sel:
                        continue
                    m = summarize(sel)
                    row = {"config": cfg, "kind": kind, **{k: m[k] for k in _TABLE_METRICS}}
                    om = summarize(self.select(ocfg, None if kind == "all" else kind)) if ocfg else {}
                    if om:
                        row["oracle_accuracy"] = om["accuracy"]
                        row["oracle_coverage"] = om["coverage"]
                        row["oracle_ratio"] = m["accuracy"] / om["accuracy"] if om["accuracy"] else float("nan")
                    if kind == "all":
                        acc = self.seed_accuracies(cfg)
                        row["accuracy_seed_std"] = float(np.std(acc, ddof=1)) if len(acc) > 1 else float("nan")
                    rows.append(row)
            elif by == "condition":
                m = self.summary(cfg)
                for c, pc in m["per_condition"].items():
                    rows.append({"config": cfg, "condition": int(c), **pc})
            elif by == "scenario":
                for s in self.select(cfg):
                    m = summarize([s])
                    rows.append({"config": cfg, "scenario": s.scenario, "kind": s.kind, "seed": s.seed,
                                 "duration_s": s.duration_s, **{k: m[k] for k in _TABLE_METRICS}, **s.extra})  # fmt: skip
            else:
                raise ParameterError(f"by must be 'kind', 'condition' or 'scenario', got {by!r}")
        return pd.DataFrame(rows)

    def targets(self, config: str, oracle: str | None = None) -> pd.DataFrame:
        """The issue's targets beside the measured value of ``config`` and the oracle's.

        ``oracle`` defaults to the oracle under the same rule (100 ms window when run).
        Columns: ``target``, ``goal``, ``measured``, ``oracle``, ``met``.
        """
        rule = config.split("|")[-1]
        ocfg = oracle or self.oracle_config(rule)
        m = self.summary(config)
        om = self.summary(ocfg) if ocfg else {}
        per_kind = [summarize(self.select(config, k))["accuracy"] for k in self.kinds if self.select(config, k)]
        oper_kind = [summarize(self.select(ocfg, k))["accuracy"] for k in self.kinds if ocfg and self.select(ocfg, k)]
        acc = self.seed_accuracies(config)
        sd = float(np.std(acc, ddof=1)) if len(acc) > 1 else float("nan")
        ocov = om.get("coverage", float("nan"))
        oacc = om.get("accuracy", float("nan"))
        rows = [
            ("accuracy overall", ">= 0.92", m["accuracy"], oacc, m["accuracy"] >= 0.92),
            ("accuracy, worst input kind", ">= 0.88", min(per_kind), min(oper_kind) if oper_kind else float("nan"),
             min(per_kind) >= 0.88),
            ("worst-condition accuracy", ">= 0.80", m["worst_condition_accuracy"],
             om.get("worst_condition_accuracy", float("nan")), m["worst_condition_accuracy"] >= 0.80),
            ("coverage", f">= oracle - 0.05 = {ocov - 0.05:.3f}", m["coverage"], ocov, m["coverage"] >= ocov - 0.05),
            ("false-alarm rate, steady normal", "<= 0.01", m["far"], om.get("far", float("nan")), m["far"] <= 0.01),
            ("fault isolation accuracy", ">= 0.90", m["fia"], om.get("fia", float("nan")), m["fia"] >= 0.90),
            ("median isolation delay [s]", "<= 0.100", m["isolation_delay_median_s"],
             om.get("isolation_delay_median_s", float("nan")), m["isolation_delay_median_s"] <= 0.1),
            ("median isolation latency [s] (delay + fixed lag)", "<= 0.100", m["isolation_latency_median_s"],
             om.get("isolation_latency_median_s", float("nan")), m["isolation_latency_median_s"] <= 0.1),
            ("decision changes / true changes", "<= 2", m["change_ratio"], om.get("change_ratio", float("nan")),
             m["change_ratio"] <= 2.0),
            ("std of accuracy over seeds", "<= 0.02", sd, float("nan"), sd <= 0.02),
            ("ratio to the oracle's accuracy", ">= 0.95", m["accuracy"] / oacc if oacc else float("nan"), 1.0,
             bool(oacc) and m["accuracy"] / oacc >= 0.95),
        ]  # fmt: skip
        return pd.DataFrame(rows, columns=["target", "goal", "measured", "oracle", "met"])

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready summary (schema :data:`SCHEMA`)."""
        overall = {}
        for cfg in self.configs:
            m = self.summary(cfg)
            acc = self.seed_accuracies(cfg)
            m["accuracy_seed_std"] = float(np.std(acc, ddof=1)) if len(acc) > 1 else None
            m["per_kind"] = {k: {kk: v for kk, v in summarize(self.select(cfg, k)).items()
                                 if kk not in ("per_condition", "reliability")}
                             for k in self.kinds if self.select(cfg, k)}  # fmt: skip
            overall[cfg] = m
        return {
            "schema": SCHEMA,
            "seeds": list(self.seeds),
            "kinds": list(self.kinds),
            "n_scenarios": len({s.scenario for s in self.scores}),
            "wall_s": self.wall_s,
            "benchmark": self.bench.to_dict(),
            "configs": overall,
        }

    def plot(self, path: str | None = None, configs: Sequence[str] | None = None) -> Any:
        """Accuracy per input kind (bars) and the reliability diagram; returns the figure."""
        import matplotlib

        if path is not None:
            matplotlib.use("Agg", force=False)
        import matplotlib.pyplot as plt

        cfgs = list(configs) if configs else list(self.configs)
        fig, (ax, ax2) = plt.subplots(1, 2, figsize=(13, 4.8), gridspec_kw={"width_ratios": [2.2, 1]})
        kinds = (*self.kinds, "all")
        wbar = 0.8 / max(len(cfgs), 1)
        cmap = plt.get_cmap("tab20")
        for i, cfg in enumerate(cfgs):
            accs = [summarize(self.select(cfg, None if k == "all" else k)).get("accuracy", np.nan) for k in kinds]
            ax.bar(np.arange(len(kinds)) + (i - (len(cfgs) - 1) / 2) * wbar, accs, wbar, label=cfg, color=cmap(i % 20))
            rel = self.summary(cfg)["reliability"]
            cnt = np.asarray(rel["count"])
            ok = cnt > 0
            ax2.plot(np.asarray(rel["mean_p"])[ok], np.asarray(rel["freq"])[ok], "o-", ms=3, color=cmap(i % 20))
        ax.set_xticks(np.arange(len(kinds)))
        ax.set_xticklabels(kinds, fontsize=8)
        ax.set_ylim(0, 1)
        ax.set_ylabel("accuracy")
        ax.grid(axis="y", alpha=0.3)
        ax.legend(fontsize=6, ncol=2, loc="lower left")
        ax2.plot([0, 1], [0, 1], "k--", lw=0.8)
        ax2.set_xlabel("predicted probability (bin mean)")
        ax2.set_ylabel("observed frequency")
        ax2.set_title("reliability (all classes pooled)", fontsize=9)
        fig.suptitle(f"ehafdd evaluate: {len({s.scenario for s in self.scores})} scenarios, seeds "
                     f"{', '.join(map(str, self.seeds))}", fontsize=9)  # fmt: skip
        fig.tight_layout()
        if path is not None:
            save_figure(fig, path, dpi=110)
        return fig


def thesis_tests(cfg: BankConfig, rules: Sequence[tuple[str, DecisionRule]], seed: int = 0,
                 params: Any = None, r_window_s: float = 1.0) -> pd.DataFrame:  # fmt: skip
    """Accuracy of a configuration on Test 1 and Test 2 (built-in scenarios, rig, one seed).

    Test 2 pools its nine single-condition runs (``test2-1`` .. ``test2-9``).  With
    ``r_source = 'data'`` each run's R comes from its own first ``r_window_s`` seconds.

    Returns
    -------
    pandas.DataFrame
        Rows ``test``, ``rule``, ``accuracy``, ``coverage``, ``far``.
    """
    from ..imm import diagnose
    from ..params import default_params
    from ..plant import simulate

    p = default_params() if params is None else params
    base = _bank_base(p, cfg.bank_params)
    bench = BenchmarkConfig(configs=(cfg,), rules=tuple(rules), oracle_windows_s=(), r_window_s=r_window_s)
    dt = float(p.actuator.sample_time)
    rows = []
    tables: dict = {}
    for test, names in (("test1", ["test1"]), ("test2", [f"test2-{i}" for i in range(1, 10)])):
        scores: dict[str, list[RunScore]] = {r: [] for r, _ in rules}
        for nm in names:
            run = simulate(nm, plant="rig", seed=seed).to_pandas(true_state=False)
            labels = run["condition"].to_numpy(dtype=np.int64)
            pc = _noise_params(base, run, cfg, bench, seed, {})
            res = diagnose(run.drop(columns=["condition"]), cfg.strategy, params=pc, filtered=cfg.filtered,
                           interacting=cfg.bank == "interacting", causal=cfg.causal)  # fmt: skip
            lv, fv = condition_levels(p, res.mode_numbers)
            omega = run["omega_cmd"].to_numpy(dtype=float)
            for rname, rule in rules:
                tab = _cached_table(tables, p, bench.gate_source, rule, cfg.name)
                dec, dl, df = decide_all(res.smoothed_probabilities, omega, res.mode_numbers, lv, fv, rule, dt, tab)
                scores[rname].append(score_run(
                    scenario=nm, kind=test, seed=seed, config=rname, t=res.t, labels=labels,
                    probabilities=res.smoothed_probabilities, mode_numbers=res.mode_numbers, decisions=dec,
                    level_true=_levels_true(labels, p), level_decisions=(dl, df), latency_s=rule.lag_s,
                ))  # fmt: skip
        for rname, sc in scores.items():
            m = summarize(sc)
            rows.append({"test": test, "rule": rname, "accuracy": m["accuracy"], "coverage": m["coverage"],
                         "far": m["far"]})  # fmt: skip
    return pd.DataFrame(rows)
