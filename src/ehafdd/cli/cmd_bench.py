"""``ehafdd bench``: speed of every strategy (reference vs fast path vs filterpy) on the same 10 kHz data."""

from __future__ import annotations

import argparse
from typing import Any

from ..errors import EhafddError
from ._common import add_command, add_params_option, get_params, print_json, stage_progress

EXAMPLES = """\
  ehafdd bench
  ehafdd bench --seconds 9 --repeats 7 --json > bench.json
  ehafdd bench --strategies imm-svsf-vbl --no-filterpy
  ehafdd bench --cold-compile          # also compile the kernels from scratch in a fresh interpreter
  ehafdd bench --long-log 3600 --long-log-strategy imm-ekf   # one hour of data, peak RSS and throughput
"""


def register(sub: Any) -> None:
    """Add the sub-command to ``sub``."""
    from ..strategies import strategy_names

    p = add_command(
        sub,
        "bench",
        "time the IMM strategies (NumPy reference, numba fast path, filterpy IMM) on 10 kHz data",
        EXAMPLES,
        description="Microseconds per 10 kHz sample and real-time factor (simulated / wall seconds) of every "
        "registered strategy's nine-mode bank for the NumPy reference (on a short slice, scaled per step) and the "
        "numba fast path (the kernel row: the interacting bank, which the speed floors refer to), and of an IMM of "
        "nine filterpy EKFs on the same filter model, Q, R, Pi and mu0 (when filterpy is installed); then the "
        "product kernel row (the kernel of the bank the default diagnosis runs, on its measurements), the default "
        "diagnosis end to end (the pipeline row) and the pipeline with severity, whose ratios to the product kernel "
        "row decide what may be on by default (within 20 %). All on the same simulated test1 data in this one "
        "thread, interleaved round by round; printed with their ratios. Numba compile time (first call vs steady; "
        "kernels are cached on disk) is reported separately.",
    )
    p.add_argument("--seconds", type=float, default=2.0, metavar="S",
                   help="simulated seconds of 10 kHz data for the fast path (default 2)")  # fmt: skip
    p.add_argument("--repeats", type=int, default=5, metavar="N", help="best of N runs (default 5)")
    p.add_argument("--reference-steps", type=int, default=300, metavar="N",
                   help="samples timed for the NumPy reference (default 300)")  # fmt: skip
    p.add_argument("--filterpy-steps", type=int, default=1000, metavar="N",
                   help="samples timed for the filterpy IMM (default 1000)")  # fmt: skip
    p.add_argument("--strategies", nargs="+", default=None, metavar="NAME",
                   help=f"subset of {' '.join(strategy_names())} (default all)")  # fmt: skip
    p.add_argument("--no-filterpy", action="store_true", help="skip the filterpy baseline")
    p.add_argument("--cold-compile", action="store_true",
                   help="also measure numba compile time with an empty cache in a fresh interpreter")  # fmt: skip
    p.add_argument("--long-log", type=float, default=None, metavar="S",
                   help="also diagnose S seconds of tiled 10 kHz data chunk by chunk (peak RSS, throughput)")  # fmt: skip
    p.add_argument("--long-log-strategy", default="imm-svsf-vbl", metavar="NAME",
                   help="strategy of --long-log (default imm-svsf-vbl)")  # fmt: skip
    p.add_argument("--seed", type=int, default=0, metavar="N", help="sensor-noise seed (default 0)")
    p.add_argument("--quiet", action="store_true", help="no progress messages")
    p.add_argument("--json", action="store_true", help="print the results as JSON")
    add_params_option(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Execute the command."""
    from ..bench import BENCH_STRATEGIES, cold_compile_time, filterpy_available, long_log_benchmark, run_benchmark

    params = get_params(args)
    if not args.seconds > 0:
        raise EhafddError(f"--seconds must be > 0, got {args.seconds}")
    if args.repeats < 1:
        raise EhafddError(f"--repeats must be >= 1, got {args.repeats}")
    strategies = tuple(args.strategies) if args.strategies else BENCH_STRATEGIES
    use_fp = False if args.no_filterpy else filterpy_available()
    cold = None
    long = None
    # every phase of the benchmark is a stage: on a terminal announced as it starts, otherwise one
    # line per finished phase with its duration (and a notice when numba compiles)
    with stage_progress("bench", quiet=args.quiet) as stage:
        res = run_benchmark(
            seconds=args.seconds, strategies=strategies, repeats=args.repeats, reference_steps=args.reference_steps,
            filterpy_steps=args.filterpy_steps, filterpy=use_fp, seed=args.seed, params=params,
            progress=stage.start,
        )  # fmt: skip
        out: dict[str, Any] = res.to_dict()
        if args.cold_compile:
            stage.start("compiling the kernels with an empty numba cache (fresh interpreter)")
            cold = cold_compile_time(strategies)
            out["cold_compile_time_s"] = cold
        if args.long_log is not None:
            stage.start(f"long log: {args.long_log:g} s of tiled 10 kHz data, {args.long_log_strategy}")
            bar = None
            if stage.tty and not args.quiet:
                from tqdm import tqdm

                bar = tqdm(total=int(round(args.long_log * 1e4)), unit="sample", unit_scale=True, desc="long log",
                           leave=False)  # fmt: skip
            try:
                long = long_log_benchmark(args.long_log, strategy=args.long_log_strategy, params=params,
                                          on_chunk=bar.update if bar is not None else None)  # fmt: skip
            finally:
                if bar is not None:
                    bar.close()
            out["long_log"] = long.to_dict()
    if args.json:
        print_json(out)
        return 0
    print(res.table())
    if cold is not None:
        print("numba compile from an empty cache: " + ", ".join(f"{k} {v:.1f} s" for k, v in cold.items()))
    if not args.no_filterpy and not use_fp:
        print("(pip install filterpy for the filterpy baseline)")
    if long is not None:
        print(
            f"long log: {long.simulated_s:g} s ({long.samples} samples) {long.strategy} in {long.wall_s:.1f} s "
            f"({long.realtime_factor:.1f}x real time, {long.throughput_samples_per_s / 1e6:.2f} M samples/s), "
            f"peak RSS {long.peak_rss_mb:.0f} MiB, {long.output_rows} decimated rows (1/{long.decimate})"
        )
    return 0
