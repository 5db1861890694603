"""Microseconds per 10 kHz sample and real-time factor of every strategy: reference, fast path, filterpy.

Usage::

    python benchmarks/bench_strategies.py                    # 9 s of test1, best of 7
    python benchmarks/bench_strategies.py --seconds 2 --repeats 5 --json results.json
    python benchmarks/bench_strategies.py --cold-compile     # plus numba compile time with an empty cache

The same measurement as ``ehafdd bench`` (:func:`ehafdd.bench.run_benchmark`) with
larger defaults, run single-threaded (``NUMBA_NUM_THREADS=1`` and one BLAS thread are
set before anything is imported).  Timings on a shared machine vary with its load:
the load average and the git commit are stored with the results.
"""

from __future__ import annotations

import os

os.environ.setdefault("NUMBA_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("MKL_NUM_THREADS", "1")

import argparse  # noqa: E402
import json  # noqa: E402
import sys  # noqa: E402


def main(argv: list[str] | None = None) -> int:
    from ehafdd.bench import cold_compile_time, run_benchmark

    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--seconds", type=float, default=9.0, help="simulated seconds for the fast path (default 9)")
    ap.add_argument("--repeats", type=int, default=7)
    ap.add_argument("--reference-steps", type=int, default=500)
    ap.add_argument("--filterpy-steps", type=int, default=2000)
    ap.add_argument("--no-filterpy", action="store_true")
    ap.add_argument("--cold-compile", action="store_true")
    ap.add_argument("--json", metavar="FILE", default=None, help="also write the results to FILE")
    args = ap.parse_args(argv)
    res = run_benchmark(
        seconds=args.seconds, repeats=args.repeats, reference_steps=args.reference_steps,
        filterpy_steps=args.filterpy_steps, filterpy=False if args.no_filterpy else None,
        progress=lambda m: print("  " + m, file=sys.stderr),
    )  # fmt: skip
    d = res.to_dict()
    print(res.table())
    if args.cold_compile:
        cold = cold_compile_time()
        d["cold_compile_time_s"] = cold
        print("numba compile from an empty cache: " + ", ".join(f"{k} {v:.1f} s" for k, v in cold.items()))
    if args.json:
        with open(args.json, "w", encoding="utf-8") as fh:
            json.dump(d, fh, indent=2)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
