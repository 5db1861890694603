"""One long 10 kHz log diagnosed in bounded memory: peak RSS and throughput.

Usage::

    python benchmarks/bench_long_log.py                      # one hour, imm-svsf-vbl, on-the-fly chunks
    python benchmarks/bench_long_log.py --strategy imm-ekf --source parquet --duration 3600
    python benchmarks/bench_long_log.py --duration 60 --json

The log is 18 s of the rig simulator (test1 twice: the nine conditions, an integer
number of input periods) repeated end to end with continuous time and position
(:func:`ehafdd.bench.tiled_run_chunks`), generated chunk by chunk (``--source
generate``) or first written to Parquet in 1 M-row groups and streamed back with
:func:`ehafdd.io.iter_log_chunks` (``--source parquet``).  It is diagnosed by the
streaming pipeline of ``ehafdd monitor`` with every ``--decimate``-th sample written to
Parquet.  Peak RSS is ``resource.getrusage(RUSAGE_SELF).ru_maxrss`` of this process
(it includes the interpreter, numba, pandas and pyarrow).
"""

from __future__ import annotations

import os

os.environ.setdefault("NUMBA_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse  # noqa: E402
import json  # noqa: E402
import sys  # noqa: E402


def main(argv: list[str] | None = None) -> int:
    from ehafdd.bench import long_log_benchmark, machine_info

    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--duration", type=float, default=3600.0, help="simulated seconds (default 3600)")
    ap.add_argument("--strategy", default="imm-svsf-vbl")
    ap.add_argument("--source", choices=["generate", "parquet"], default="generate")
    ap.add_argument("--chunk-rows", type=int, default=100_000)
    ap.add_argument("--decimate", type=int, default=100)
    ap.add_argument("--out", default=None, help="keep the decimated Parquet here")
    ap.add_argument("--workdir", default=None, help="folder for the temporary input Parquet")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)
    bar = None
    if sys.stderr.isatty():
        from tqdm import tqdm

        bar = tqdm(total=int(round(args.duration * 1e4)), unit="sample", unit_scale=True, desc=args.strategy)
    try:
        res = long_log_benchmark(
            args.duration, strategy=args.strategy, source=args.source, chunk_rows=args.chunk_rows,
            decimate=args.decimate, out=args.out, workdir=args.workdir,
            on_chunk=bar.update if bar is not None else None,
        )  # fmt: skip
    finally:
        if bar is not None:
            bar.close()
    d = res.to_dict()
    d["machine"] = machine_info()
    if args.json:
        print(json.dumps(d, indent=2))
    else:
        print(
            f"{res.strategy} ({res.source}): {res.simulated_s:g} s = {res.samples} samples in {res.wall_s:.1f} s "
            f"(CPU {res.cpu_s:.1f} s) -> "
            f"{res.realtime_factor:.1f}x real time, {res.throughput_samples_per_s / 1e6:.3f} M samples/s; "
            f"peak RSS {res.peak_rss_mb:.0f} MiB (before the run {res.rss_before_mb:.0f} MiB); "
            f"{res.output_rows} decimated rows (1/{res.decimate}); final condition {res.final_condition}, "
            f"{res.events} decision changes"
            + (f"; input Parquet written in {res.parquet_write_s:.1f} s" if res.source == "parquet" else "")
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
