"""``ehafdd evaluate``: the diagnosis benchmark on generated duty cycles, and the separability map."""

from __future__ import annotations

import argparse
import sys
from typing import Any

from .._atomic import atomic_write_text, write_csv
from ..errors import EhafddError
from ..strategies import strategy_names
from ._common import add_command, add_params_option, get_params, print_json

EXAMPLES = """\
  ehafdd evaluate run --seeds dev --out runs/eval-dev              # 3 seeds x 7 input kinds, every strategy/bank
  ehafdd evaluate run --seeds test --out runs/eval-test --scheduler local --workers 2
  ehafdd evaluate run --seeds 0 --kinds sine prbs --strategies imm-ekf --banks independent --json
  ehafdd evaluate run --seeds 0 1 --oracle-windows 0.05 0.1 0.2 --no-filters   # the oracle alone
  ehafdd evaluate separability --window 0.1 --plot separability.png --json
  ehafdd evaluate faults --strategy imm-svsf-vbl --out runs/faults   # sensor faults and disturbances
"""


def register(sub: Any) -> None:
    """Add the sub-command to ``sub``."""
    p = add_command(
        sub,
        "evaluate",
        "diagnosis benchmark on generated duty cycles (and its physical limit)",
        EXAMPLES,
        description="Generate scenarios of seven input kinds (steps, random steps, sine, chirp, PRBS, ramps, "
        "low-speed dwell; 15-150 rad/s; condition segments 0.3-20 s), simulate them on the rig, diagnose them "
        "with every strategy and bank, and score accuracy, coverage, worst condition, detection/false-alarm "
        "rates, fault isolation accuracy, delays and calibration, per input kind and condition, beside an "
        "oracle that knows the plant. Development seeds ('dev') are for choosing settings, test seeds ('test') "
        "for reporting.",
    )
    s = p.add_subparsers(dest="evaluate_command", metavar="ACTION")
    r = s.add_parser("run", help="run the benchmark", description="run the benchmark",
                     formatter_class=argparse.RawDescriptionHelpFormatter, epilog="Examples:\n" + EXAMPLES)  # fmt: skip
    r.add_argument("--seeds", nargs="+", default=["dev"], metavar="SEED",
                   help="'dev' (default), 'test' or benchmark seeds (each: one scenario per input kind)")  # fmt: skip
    r.add_argument("--kinds", nargs="+", default=None, metavar="KIND", help="input kinds (default all seven)")
    r.add_argument("--strategies", nargs="+", default=None, metavar="NAME", choices=strategy_names(),
                   help=f"{' '.join(strategy_names())} (default all)")  # fmt: skip
    r.add_argument("--banks", nargs="+", default=None, choices=("interacting", "independent"),
                   help="filter banks (default both)")  # fmt: skip
    r.add_argument("--r-source", nargs="+", default=["test1"], choices=("thesis", "test1", "data"),
                   help="R of the filters: printed thesis values, eq. 6-8 on a Test 1 run of the same seed "
                   "(default, as reproduce), or eq. 6-8 on the first --r-window seconds of each run")  # fmt: skip
    r.add_argument("--bank-params", nargs="+", default=["given"], choices=("given", "plant-identified", "plant-identified-orifice"),
                   help="bank parameters: the given file (default) and/or leakage and friction re-fitted on the "
                   "plant's steady states over 15-150 rad/s (leakage law of eq. 6-5, or laminar + orifice)")  # fmt: skip
    r.add_argument("--r-window", type=float, default=1.0, metavar="S", help="window of --r-source data [s]")
    g = r.add_mutually_exclusive_group()
    g.add_argument("--filtered", dest="filtered", action="store_const", const="filtered", default="filtered",
                   help="filtered measurements (default)")  # fmt: skip
    g.add_argument("--no-filtered", dest="filtered", action="store_const", const="unfiltered",
                   help="unfiltered measurements")  # fmt: skip
    g.add_argument("--both", dest="filtered", action="store_const", const="both", help="filtered and unfiltered")
    r.add_argument("--no-filters", action="store_true", help="run no filter bank (oracle only)")
    r.add_argument("--causal", action="store_true",
                   help="causal measurements as streamed by monitor (default: zero-phase offline, as reproduce)")  # fmt: skip
    r.add_argument("--rules", nargs="+", default=["argmax"], metavar="NAME",
                   help="decision rules to score: argmax (first release), product (the calibrated default)")  # fmt: skip
    r.add_argument("--oracle-windows", nargs="+", type=float, default=[0.1], metavar="S",
                   help="oracle windows [s] (default 0.1; the first is the reference of the ratios)")  # fmt: skip
    r.add_argument("--no-oracle", action="store_true", help="skip the oracle")
    r.add_argument("--gate-source", default="model", choices=("model", "rig"),
                   help="separability table of gated rules: the bank's model (default) or the rig")  # fmt: skip
    r.add_argument("--save-probabilities", metavar="DIR", default=None,
                   help="also save every run's probabilities (decimated x5, npz) for re-scoring")  # fmt: skip
    r.add_argument("--scheduler", default="serial", metavar="ADDR",
                   help="'serial' (default), 'local' (Dask LocalCluster) or a Dask scheduler address")  # fmt: skip
    r.add_argument("--workers", type=int, default=None, metavar="N", help="local cluster workers")
    r.add_argument("--out", metavar="DIR", default=None,
                   help="write summary.json, by_kind.csv, by_condition.csv, by_scenario.csv, benchmark.png")  # fmt: skip
    r.add_argument("--json", action="store_true", help="print the summary JSON")
    r.add_argument("--quiet", action="store_true", help="no progress bar, no table")
    add_params_option(r)
    r.set_defaults(func=run)
    c = s.add_parser("calibrate", help="choose the decision rule on saved development probabilities",
                     description="re-score the probabilities saved by 'evaluate run --seeds dev --save-probabilities "
                     "DIR' over the rule grid and choose by the fixed objective (docs/evaluation.md)")  # fmt: skip
    c.add_argument("probabilities", metavar="DIR", help="--save-probabilities folder of a development run")
    c.add_argument("--config", required=True, metavar="NAME",
                   help="bank configuration, e.g. imm-svsf-vbl/interacting/filtered/R=data")  # fmt: skip
    c.add_argument("--oracle", default="oracle/100ms", metavar="NAME", help="saved oracle configuration")
    c.add_argument("--gate-source", default="model", choices=("model", "rig"))
    c.add_argument("--grid", default="delay", choices=("delay", "evidence", "both", "lag"),
                   help="rule grid: fixed confirmation delays (default), evidence (CUSUM) confirmation, both, or "
                   "confirmations with and without a fixed lag")  # fmt: skip
    c.add_argument("--csv", metavar="FILE", default=None, help="metrics of every rule")
    c.add_argument("--json", action="store_true", help="print the choice as JSON")
    c.set_defaults(func=calibrate)
    m = s.add_parser("separability", help="steady-state separability map (speed x pair of conditions)",
                     description="steady-state separability map of the rig under the sensor noise")  # fmt: skip
    m.add_argument("--window", type=float, default=0.1, metavar="S", help="window [s] (default 0.1)")
    m.add_argument("--speeds", nargs="+", type=float, default=None, metavar="W",
                   help="pump speeds [rad/s] (default 5..150 step 5)")  # fmt: skip
    m.add_argument("--plot", metavar="PNG", default=None, help="heat map")
    m.add_argument("--csv", metavar="FILE", default=None, help="long table of distances")
    m.add_argument("--json", action="store_true", help="print the lowest separable speed of every pair as JSON")
    m.set_defaults(func=separability)
    f = s.add_parser("faults", help="sensor faults and disturbances outside the nine: detection table",
                     description="calibrate the novelty and sensor-fault tests on development seeds of the nine "
                     "conditions, then score them on test seeds of the generated fault family (docs/sensor-faults.md)")  # fmt: skip
    f.add_argument("--strategy", default="imm-svsf-vbl", metavar="NAME", help="strategy (default imm-svsf-vbl)")
    fg = f.add_mutually_exclusive_group()
    fg.add_argument("--filtered", dest="filtered", action="store_true", default=True,
                    help="filtered measurements (default)")  # fmt: skip
    fg.add_argument("--no-filtered", dest="filtered", action="store_false", help="unfiltered measurements")
    f.add_argument(
        "--dev-seeds", nargs="+", type=int, default=None, metavar="S", help="calibration seeds (default 0-9)"
    )
    f.add_argument("--test-seeds", nargs="+", type=int, default=None, metavar="S",
                   help="scoring seeds (default 1000-1005)")  # fmt: skip
    f.add_argument("--faults", nargs="+", default=None, metavar="NAME", help="rows of the family (default all)")
    f.add_argument("--product", action="store_true",
                   help="calibrate and score for the product configuration of diagnose and monitor (its strategy, "
                   "independent bank, plant-identified parameters, R by eq. 6-8 on each run's first second, causal "
                   "filtered measurements) instead of the imm.diagnose defaults of --strategy; the novelty "
                   "thresholds are then also calibrated on the diagnosis benchmark's development scenarios (seeds "
                   "0-2, every input kind) and scored on its test scenarios (seeds 1000-1002)")  # fmt: skip
    f.add_argument("--novelty-margin", type=float, default=1.0, metavar="F",
                   help="factor >= 1 on the calibrated per-mode novelty quantiles (default 1; the packaged product "
                   "settings use 4, chosen by a leave-one-seed-out check on the development seeds)")  # fmt: skip
    f.add_argument("--novelty-settle", type=float, default=0.0, metavar="S",
                   help="no novelty verdict S seconds after the start and after each command step (default 0; the "
                   "packaged product settings use 0.3, the settling time the scoring leaves out)")  # fmt: skip
    f.add_argument("--no-drop", action="store_true", help="do not diagnose on without the flagged sensors")
    f.add_argument("--packaged", action="store_true",
                   help="score the packaged detector settings instead of calibrating")  # fmt: skip
    f.add_argument("--write-settings", metavar="TOML", default=None,
                   help="write the calibrated settings (the layout of the packaged fault_detectors.toml)")  # fmt: skip
    f.add_argument("--calibrate-only", action="store_true", help="calibrate (and write), score nothing")
    f.add_argument("--out", metavar="DIR", default=None, help="write summary.json, faults.csv, cases.csv, faults.png")
    f.add_argument("--json", action="store_true", help="print the summary JSON")
    f.add_argument("--quiet", action="store_true", help="no progress lines")
    f.set_defaults(func=faults)
    p.set_defaults(func=lambda a: (p.print_help(), 2)[1])


def _seeds(vals: list[str]) -> Any:
    if len(vals) == 1 and vals[0] in ("dev", "test"):
        return vals[0]
    try:
        return tuple(int(v) for v in vals)
    except ValueError:
        raise EhafddError(f"--seeds: 'dev', 'test' or integers, got {' '.join(vals)}") from None


def run(args: argparse.Namespace) -> int:
    """Execute ``evaluate run``."""
    from pathlib import Path

    from ..evaluation import BankConfig, BenchmarkConfig, run_benchmark
    from ..evaluation.benchmark import named_rules

    params = get_params(args)
    out = Path(args.out) if args.out else None
    if out is not None and out.exists() and not out.is_dir():
        raise EhafddError(f"--out: not a folder: {out}")
    strategies = args.strategies or list(strategy_names())
    banks = args.banks or ["interacting", "independent"]
    meas = {"filtered": [True], "unfiltered": [False], "both": [True, False]}[args.filtered]
    configs = () if args.no_filters else tuple(
        BankConfig(s, b, f, rs, bp, args.causal) for s in strategies for b in banks for f in meas for rs in args.r_source
        for bp in args.bank_params
    )  # fmt: skip
    bench = BenchmarkConfig(configs=configs, rules=named_rules(args.rules),
                            oracle_windows_s=() if args.no_oracle else tuple(args.oracle_windows),
                            r_window_s=float(args.r_window), gate_source=args.gate_source,
                            save_dir=args.save_probabilities)  # fmt: skip
    if args.save_probabilities:
        Path(args.save_probabilities).mkdir(parents=True, exist_ok=True)
    seeds = _seeds(args.seeds)
    bar = None
    if not args.quiet and sys.stderr.isatty():
        from tqdm import tqdm

        bar = tqdm(unit="scenario", desc="evaluate", leave=False)

    def prog(done: int, total: int) -> None:
        if bar is not None:
            bar.total = total
            bar.update(1)

    from ..sweep import map_tasks

    def mapper(func: Any, items: Any) -> Any:
        return map_tasks(func, items, scheduler=args.scheduler, n_workers=args.workers, progress=prog)

    try:
        res = run_benchmark(seeds, bench, kinds=args.kinds, params=params, mapper=mapper)
    finally:
        if bar is not None:
            bar.close()
    summary = res.to_dict()
    if out is not None:
        from ._common import to_json

        out.mkdir(parents=True, exist_ok=True)
        atomic_write_text(out / "summary.json", to_json(summary) + "\n")
        for by in ("kind", "condition", "scenario"):
            write_csv(res.to_pandas(by), out / f"by_{by}.csv")
        import matplotlib.pyplot as plt

        plt.close(res.plot(str(out / "benchmark.png")))
    if args.json:
        print_json(summary)
    elif not args.quiet:
        df = res.to_pandas("kind")
        cols = [c for c in ("config", "kind", "accuracy", "coverage", "worst_condition_accuracy", "far", "fia",
                            "isolation_delay_median_s", "isolation_latency_median_s", "change_ratio", "brier",
                            "oracle_ratio") if c in df]  # fmt: skip
        print(df[df["kind"] == "all"][cols].to_string(index=False, float_format=lambda x: f"{x:.3f}"))
        if out is not None:
            print(f"wrote {out}/summary.json, by_kind.csv, by_condition.csv, by_scenario.csv, benchmark.png")
    return 0


def calibrate(args: argparse.Namespace) -> int:
    """Execute ``evaluate calibrate``."""
    from ..evaluation.calibrate import EVIDENCE_GRID, FIXED_LAG_GRID, RULE_GRID, choose_rule

    grid: Any = {"delay": RULE_GRID, "evidence": EVIDENCE_GRID, "lag": FIXED_LAG_GRID}.get(args.grid)
    if args.grid == "both":
        grid = [RULE_GRID, EVIDENCE_GRID]
    ch = choose_rule(args.probabilities, args.config, grid=grid, oracle_config=args.oracle or None,
                     gate_source=args.gate_source)  # fmt: skip
    tab = ch.to_pandas()
    if args.csv:
        write_csv(tab, args.csv)
    row = tab[(tab["config"] == ch.config) & (tab["rule"] == ch.name)].iloc[0].to_dict()
    orow = tab[(tab["config"] == args.oracle) & (tab["rule"] == ch.name)]
    out = {"schema": "ehafdd.evaluate-calibrate/1", "config": ch.config, "rule": ch.rule.to_dict(), "name": ch.name,
           "admissible": ch.admissible, "metrics": row,
           "oracle_metrics": orow.iloc[0].to_dict() if len(orow) else None}  # fmt: skip
    if args.json:
        print_json(out)
    else:
        cols = ["rule", "accuracy", "coverage", "far", "change_ratio", "isolation_delay_median_s",
                "isolation_latency_median_s"]  # fmt: skip
        own = tab[tab["config"] == ch.config].sort_values("accuracy", ascending=False)
        print(own[cols].head(15).to_string(index=False, float_format=lambda x: f"{x:.3f}"))
        print(f"chosen ({'admissible' if ch.admissible else 'NO rule meets FAR <= 1 % and changes <= 2x'}): {ch.name}")
    return 0


def separability(args: argparse.Namespace) -> int:
    """Execute ``evaluate separability``."""
    from ..evaluation import separability_map
    from ..params import default_params

    m = separability_map(args.speeds, window_s=args.window)
    names = {c.number: c.short for c in default_params().conditions}
    if args.plot:
        import matplotlib.pyplot as plt

        plt.close(m.plot(args.plot, names=names))
    if args.csv:
        write_csv(m.to_pandas(), args.csv)
    low = m.min_separable_speed()
    if args.json:
        print_json({"schema": "ehafdd.separability/1", "window_s": m.window_s,
                    "min_separable_speed_rad_s": {f"{names[a]} vs {names[b]}": v for (a, b), v in low.items()},
                    "plot": args.plot, "csv": args.csv})  # fmt: skip
    else:
        for (a, b), v in sorted(low.items(), key=lambda kv: -(kv[1] if kv[1] == kv[1] else 1e9)):
            print(f"{names[a]:>10} vs {names[b]:<10} separable from {v:6.1f} rad/s" if v == v else
                  f"{names[a]:>10} vs {names[b]:<10} never separable on the grid")  # fmt: skip
        if args.plot:
            print(f"wrote {args.plot}")
    return 0


def faults(args: argparse.Namespace) -> int:
    """Execute ``evaluate faults``."""
    from pathlib import Path

    from .._atomic import atomic_write_text as write_text
    from ..evaluation.faults import DEV_SEEDS, TEST_SEEDS, calibrate_detectors, score_faults
    from ..novelty import detector_settings_to_toml, load_detector_settings
    from ..strategies import get_strategy

    get_strategy(args.strategy)
    config = None
    if args.product:
        from ..defaults import PRODUCT

        if args.strategy != PRODUCT.strategy or not args.filtered:
            raise EhafddError(f"--product runs {PRODUCT.strategy} on filtered measurements; drop --strategy / "
                              "--no-filtered")  # fmt: skip
        config = PRODUCT
    out = Path(args.out) if args.out else None
    if out is not None and out.exists() and not out.is_dir():
        raise EhafddError(f"--out: not a folder: {out}")

    def say(line: str) -> None:
        if not args.quiet:
            print(line, file=sys.stderr, flush=True)

    from ..evaluation.families import DEV_SEEDS as BENCH_DEV
    from ..evaluation.families import TEST_SEEDS as BENCH_TEST

    bench_dev, bench_test = (BENCH_DEV, BENCH_TEST) if config is not None else ((), ())
    dev = tuple(args.dev_seeds) if args.dev_seeds else DEV_SEEDS
    test = tuple(args.test_seeds) if args.test_seeds else TEST_SEEDS
    if set(dev) & set(test):
        raise EhafddError(f"--dev-seeds and --test-seeds overlap: {sorted(set(dev) & set(test))}")
    if args.packaged:
        st = load_detector_settings(args.strategy, args.filtered, config=config)
        if st.novelty is None:
            raise EhafddError(f"the packaged settings hold no novelty thresholds for {args.strategy} "
                              f"({'filtered' if args.filtered else 'unfiltered'})")  # fmt: skip
    else:
        st = calibrate_detectors(args.strategy, args.filtered, dev, progress=say, config=config,
                                 novelty_margin=args.novelty_margin, novelty_settle_s=args.novelty_settle,
                                 benchmark_seeds=bench_dev)  # fmt: skip
    if args.write_settings:
        how = (
            (" --product" if config is not None else "")
            + (f" --novelty-margin {args.novelty_margin:g}" if args.novelty_margin != 1.0 else "")
            + (f" --novelty-settle {args.novelty_settle:g}" if args.novelty_settle else "")
        )
        head = (f"ehafdd evaluate faults --strategy {args.strategy}{how} --write-settings: calibrated on development "
                f"seeds {list(dev)} of the nine conditions")  # fmt: skip
        if bench_dev:
            head += f" and the diagnosis benchmark's development seeds {list(bench_dev)} (novelty)"
        if config is not None:
            head += f"\ndiagnosis: {config.describe()}"
        write_text(args.write_settings, detector_settings_to_toml([st], head, config=config))
        say(f"wrote {args.write_settings}")
    if args.calibrate_only:
        return 0
    sc = score_faults(st, test, args.faults, drop=not args.no_drop, progress=say, config=config,
                      benchmark_seeds=bench_test)  # fmt: skip
    summ = {"schema": "ehafdd.evaluate-faults/1", "dev_seeds": list(dev), "test_seeds": list(test),
            "drop": not args.no_drop, "config": None if config is None else config.to_dict(),
            **sc.summary()}  # fmt: skip
    if out is not None:
        out.mkdir(parents=True, exist_ok=True)
        from .._json import dumps

        write_text(out / "faults.csv", sc.table.to_csv(index=False))
        write_text(out / "cases.csv", sc.cases.to_csv(index=False))
        write_text(out / "nine.csv", sc.nine.to_csv(index=False))
        if not sc.bench.empty:
            write_text(out / "benchmark.csv", sc.bench.to_csv(index=False))
        import matplotlib.pyplot as plt

        plt.close(sc.plot(str(out / "faults.png")))
        write_text(out / "summary.json", dumps(summ))
    if args.json:
        print_json(summ)
    else:
        cols = ["fault", "runs", "flagged", "median_delay_s", "named_correctly", "deadline"]
        print(sc.table[cols].to_string(index=False, float_format=lambda x: f"{x:.3f}"))
        print(
            f"false unknown (steady samples of the nine conditions): {summ['false_unknown_rate']:.4%} (target <= 0.5 %)"
        )
        print(f"nine-condition accuracy, detectors off / on: {summ['accuracy_detectors_off']:.4f} / "
              f"{summ['accuracy_detectors_on']:.4f} (drop {summ['accuracy_drop_points']:.2f} points; target <= 1)")  # fmt: skip
        if "benchmark_runs" in summ:
            print(f"diagnosis benchmark ({summ['benchmark_runs']} test scenarios), accuracy detectors off / on: "
                  f"{summ['benchmark_accuracy_detectors_off']:.4f} / {summ['benchmark_accuracy_detectors_on']:.4f} "
                  f"(drop {summ['benchmark_accuracy_drop_points']:.2f} points; target <= 1); false unknown "
                  f"{summ['benchmark_false_unknown_rate']:.4%} of its steady samples")  # fmt: skip
    return 0
