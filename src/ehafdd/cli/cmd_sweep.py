"""``ehafdd sweep``: Monte Carlo seeds x parameter grids as Dask tasks -> tidy Parquet of metrics + plot."""

from __future__ import annotations

import argparse
import dataclasses
import sys
from typing import Any

from ..errors import EhafddError
from ._common import add_command, add_params_option, get_params, print_json

EXAMPLES = """\
  ehafdd sweep --seeds 8 --leak-volts 10 2.5 2 1.75 --out sweep.parquet --plot sweep.png
  ehafdd sweep --grid grid.toml --out sweep.parquet            # grid from a TOML [sweep] table
  ehafdd sweep --grid grid.toml --noise-scales 0.5 1 2 --strategies imm-ekf imm-svsf-vbl
  ehafdd sweep --grid grid.toml --scheduler tcp://10.0.0.5:8786 --out sweep.parquet
  ehafdd sweep --seeds 2 --scheduler serial --json             # no Dask: one case after another

grid.toml:
  [sweep]
  strategies = ["imm-ekf", "imm-svsf-vbl"]
  seeds = 8                       # or a list of seeds
  leak_volts = [10.0, 2.5, 2.0, 1.75]
  friction_volts = [0.0, 2.3, 2.5]
  noise_scales = [1.0]
  p_stay = [0.98]
  normal_s = 1.0
  fault_s = 1.0
"""


def register(sub: Any) -> None:
    """Add the sub-command to ``sub``."""
    p = add_command(
        sub,
        "sweep",
        "Monte Carlo / parameter sweeps (noise, fault size, Pi, strategy) as Dask tasks",
        EXAMPLES,
        description="Run the Cartesian product of strategies, Monte Carlo seeds, sensor-noise scales, fault "
        "sizes (leakage x friction valve voltages) and Pi diagonals: each case simulates the rig (normal, then "
        "the fault), diagnoses it and scores it (accuracy, mean correct-mode probability, detection rate and "
        "delay, false-alarm rate, isolation delay). Cases run as Dask tasks on a local cluster by default or "
        "on any scheduler (--scheduler ADDR); the table (one row per case) goes to Parquet/CSV and accuracy vs "
        "fault size / noise to a PNG. Flags override the grid file. Dask: pip install 'ehafdd[dask]'.",
    )
    p.add_argument("--grid", metavar="TOML", default=None, help="grid file with a [sweep] table")
    p.add_argument("--strategies", nargs="+", metavar="NAME", default=None,
                   help="imm-ekf imm-svsf-fbl imm-svsf-vbl (default imm-ekf)")  # fmt: skip
    p.add_argument("--seeds", type=int, metavar="N", default=None, help="Monte Carlo seeds 0..N-1")
    p.add_argument("--noise-scales", type=float, nargs="+", metavar="X", default=None,
                   help="factors on the sensor noise std (default 1)")  # fmt: skip
    p.add_argument("--leak-volts", type=float, nargs="+", metavar="V", default=None,
                   help="leakage valve voltages of the fault (10 = closed; default 2)")  # fmt: skip
    p.add_argument("--friction-volts", type=float, nargs="+", metavar="V", default=None,
                   help="friction valve voltages of the fault (0 = open; default 0)")  # fmt: skip
    p.add_argument("--p-stay", type=float, nargs="+", metavar="P", default=None,
                   help="diagonals of the transition matrix Pi (default 0.98)")  # fmt: skip
    p.add_argument("--normal-s", type=float, metavar="S", default=None, help="fault-free lead-in [s] (default 1)")
    p.add_argument("--fault-s", type=float, metavar="S", default=None, help="fault duration [s] (default 1)")
    p.add_argument("--filtered", action="store_true", default=None, help="filtered measurements and R")
    p.add_argument("--scheduler", default="local", metavar="ADDR",
                   help="'local' (new LocalCluster, default), 'serial' (no Dask) or a scheduler address")  # fmt: skip
    p.add_argument("--workers", type=int, default=None, metavar="N", help="local cluster workers (default: CPUs)")
    p.add_argument("--threads", action="store_true", help="local cluster workers as threads, not processes")
    p.add_argument("--out", metavar="FILE", default=None, help="metrics table, .parquet or .csv")
    p.add_argument("--plot", metavar="PNG", default=None, help="accuracy vs fault size / noise plot")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.add_argument("--json", action="store_true", help="print the table as JSON records")
    add_params_option(p)
    p.set_defaults(func=run)


def _grid(args: argparse.Namespace) -> Any:
    from ..sweep import SweepGrid, load_grid

    g = load_grid(args.grid) if args.grid else SweepGrid()
    over: dict[str, Any] = {}
    if args.strategies:
        over["strategies"] = tuple(args.strategies)
    if args.seeds is not None:
        if args.seeds < 1:
            raise EhafddError(f"--seeds must be >= 1, got {args.seeds}")
        over["seeds"] = tuple(range(args.seeds))
    for flag, key in (("noise_scales", "noise_scales"), ("leak_volts", "leak_volts"),
                      ("friction_volts", "friction_volts"), ("p_stay", "p_stay")):  # fmt: skip
        v = getattr(args, flag)
        if v:
            over[key] = tuple(float(x) for x in v)
    for key in ("normal_s", "fault_s"):
        if getattr(args, key) is not None:
            over[key] = float(getattr(args, key))
    if args.filtered:
        over["filtered"] = True
    return dataclasses.replace(g, **over) if over else g


def run(args: argparse.Namespace) -> int:
    """Execute the command."""
    from ..sweep import plot_sweep, run_sweep, write_table

    params = get_params(args)
    grid = _grid(args)
    if args.out:
        from pathlib import Path

        out = Path(args.out)
        if out.suffix.lower() not in (".parquet", ".csv"):
            raise EhafddError(f"--out: unsupported extension {out.suffix!r} (use .parquet or .csv)")
        if not out.parent.exists():
            raise EhafddError(f"--out: folder does not exist: {out.parent}")
    n = len(grid.cases())
    show = not args.quiet and sys.stderr.isatty()
    bar = None
    if show:
        from tqdm import tqdm

        bar = tqdm(total=n, unit="run", desc="sweep", leave=False)

    def prog(done: int, total: int) -> None:
        if bar is not None:
            bar.update(1)

    try:
        df = run_sweep(grid, params=params, scheduler=args.scheduler, n_workers=args.workers,
                       processes=not args.threads, progress=prog)  # fmt: skip
    finally:
        if bar is not None:
            bar.close()
    if args.out:
        write_table(df, args.out, grid)
    if args.plot:
        import matplotlib.pyplot as plt

        plt.close(plot_sweep(df, args.plot))
    if args.json:
        print_json({"grid": grid.to_dict(), "cases": n, "out": args.out, "plot": args.plot,
                    "rows": df.to_dict(orient="records")})  # fmt: skip
    elif not args.quiet:
        cols = ["strategy", "leak_volts", "friction_volts", "noise_scale", "p_stay"]
        summ = df.groupby(cols)[["fault_accuracy", "mean_correct_probability", "detection_delay_s"]].mean()
        print(f"{n} runs ({len(grid.seeds)} seed(s) per point); means over seeds:")
        print(summ.to_string(float_format=lambda x: f"{x:.3f}"))
        if args.out:
            print(f"wrote {args.out}")
        if args.plot:
            print(f"wrote {args.plot}")
    return 0
