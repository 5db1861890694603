"""``ehafdd simulate``: run a scenario on the rig simulator (or the lumped model) and write the run."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from ..errors import EhafddError
from ._common import add_command, add_params_option, check_output, get_params, print_json, stage_progress

EXAMPLES = """\
  ehafdd simulate --scenario test1 --out run.parquet --plot run.png
  ehafdd simulate --scenario test2-3 --plant lumped --seed 4 --out run.csv
  ehafdd simulate --scenario my_scenario.toml --rig my_rig.toml --out run.parquet --json
"""


def register(sub: Any) -> None:
    """Add the sub-command to ``sub``."""
    from ..scenarios import builtin_scenarios

    p = add_command(
        sub,
        "simulate",
        "simulate a scenario on the rig simulator and write the run (Parquet/CSV)",
        EXAMPLES,
        description="Simulate a scenario (built-in: " + ", ".join(builtin_scenarios()) + ", or a TOML file) and "
        "write the sampled run with columns t, omega_cmd, position_m, p_a_pa, p_b_pa, delta_p_pa (measured), "
        "velocity_m_s, acceleration_m_s2 (true), leak_volts, friction_volts, condition, plus true-state columns. "
        "Units are stored in the Parquet schema metadata (key ehafdd.units).",
    )
    p.add_argument("--scenario", required=True, metavar="NAME|FILE", help="built-in scenario name or TOML file")
    p.add_argument("--plant", choices=["rig", "lumped"], default="rig", help="plant (default: rig)")
    p.add_argument("--seed", type=int, default=0, metavar="N", help="sensor-noise seed (default 0)")
    p.add_argument("--out", required=True, metavar="FILE", help="output file, .parquet or .csv")
    p.add_argument("--plot", metavar="PNG", default=None, help="also save a plot of the run")
    p.add_argument(
        "--rig",
        metavar="FILE",
        default=None,
        help="TOML file with a [rig] table of rig constants (default: the [rig] table of --params, if any)",
    )
    p.add_argument("--no-noise", action="store_true", help="ideal sensors (readings = true states)")
    p.add_argument("--no-true-state", action="store_true", help="write only the canonical columns")
    p.add_argument("--substeps", type=int, default=2, metavar="N", help="integrator steps per sample (default 2)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.add_argument("--json", action="store_true", help="print a JSON summary of the run")
    add_params_option(p)
    p.set_defaults(func=run)


def _check_disk(out: Path, n_samples: int, columns: int) -> None:
    """Refuse a run whose file would not fit the folder's free space (estimated before simulating)."""
    import shutil

    per_sample = columns * (8 if out.suffix.lower() == ".parquet" else 14)
    need = n_samples * per_sample
    try:
        free = shutil.disk_usage(out.parent if str(out.parent) else ".").free
    except OSError:
        return
    if need > free:
        raise EhafddError(
            f"--out {out}: the run needs about {need / 1e9:.3g} GB ({n_samples} samples), "
            f"the folder has {free / 1e9:.3g} GB free"
        )


def run(args: argparse.Namespace) -> int:
    """Execute the command."""
    from ..plant import load_rig_params
    from ..plant.simulation import COLUMNS, TRUE_COLUMNS, check_scenario_ranges, iter_simulate, write_run
    from ..scenarios import load_scenario

    out = check_output(args.out, "--out", (".parquet", ".csv"))
    check_output(args.plot, "--plot", inputs=(args.out,))
    assert out is not None
    params = get_params(args)
    if args.substeps < 1:
        raise EhafddError(f"--substeps must be >= 1, got {args.substeps}")
    sc = load_scenario(args.scenario, params=params)
    rig_file = args.rig or getattr(args, "params", None)
    rig = load_rig_params(rig_file, params=params) if rig_file else None
    check_scenario_ranges(sc, params)
    n_cols = len(COLUMNS) + (0 if args.no_true_state else len(TRUE_COLUMNS))
    _check_disk(out, sc.n_samples, n_cols)
    show = not args.quiet and sys.stderr.isatty()
    chunks = iter_simulate(
        sc, plant=args.plant, seed=args.seed, params=params, progress=show, rig=rig,
        noise=not args.no_noise, n_substeps=args.substeps,
    )  # fmt: skip
    keep = max(1, sc.n_samples // 20000) if args.plot else 0
    with stage_progress("simulate", quiet=args.quiet) as stage:
        stage.start(f"simulating {sc.duration_s:g} s ({sc.n_samples} samples) to {out}")
        out, kept, n = write_run(chunks, out, true_state=not args.no_true_state, keep_every=keep)
        if args.plot and kept is not None:
            stage.start(f"plotting to {args.plot}")
            kept.plot(args.plot)
        stage.done()
    fs = sc.sample_rate_hz
    if args.json:
        print_json(
            {
                "out": str(out),
                "plot": args.plot,
                "scenario": sc.name,
                "plant": args.plant,
                "seed": args.seed,
                "n_samples": n,
                "duration_s": sc.duration_s,
                "sample_rate_hz": fs,
            }
        )
    elif not args.quiet:
        print(f"wrote {out} ({n} samples, {sc.duration_s:g} s, {args.plant} plant, seed {args.seed})")
    return 0
