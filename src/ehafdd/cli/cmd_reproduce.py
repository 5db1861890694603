"""``ehafdd reproduce``: Chapter 6 Tests 1-3 on the rig simulator, with a report beside the thesis."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from ..errors import EhafddError
from ._common import add_command, add_params_option, get_params, print_json, stage_progress

EXAMPLES = """\
  ehafdd reproduce all --out runs/full
  ehafdd reproduce test1 --out runs/t1 --quick
  ehafdd reproduce test2 --out runs/t2 --seeds 5 --use-thesis-r
  ehafdd reproduce all --out runs/mine --params my_actuator.toml --json
"""


def register(sub: Any) -> None:
    """Add the sub-command to ``sub``."""
    p = add_command(
        sub,
        "reproduce",
        "reproduce the thesis experiments (Chapter 6) and write a report",
        EXAMPLES,
        description="Simulate Tests 1-3 of Chapter 6 on the rig simulator, run IMM-EKF, IMM-SVSF (FBL) and "
        "IMM-SVSF (VBL) on unfiltered and filtered measurements, and write DIR/summary.json, CSV and Markdown "
        "tables, PNG plots and a self-contained DIR/report.html with every number beside the thesis value.",
    )
    p.add_argument("test", choices=["test1", "test2", "test3", "all"], help="which test (all = Tests 1-3)")
    p.add_argument("--out", required=True, metavar="DIR", help="output folder (created if missing)")
    p.add_argument(
        "--seeds",
        type=int,
        default=None,
        metavar="N",
        help="Monte Carlo runs, seeds S..S+N-1 (default 3; 1 with --quick)",
    )
    p.add_argument("--seed0", type=int, default=0, metavar="S", help="first seed (default 0)")
    p.add_argument("--quick", action="store_true", help="short version for CI (segments x 0.25, under a minute)")
    p.add_argument(
        "--use-thesis-r",
        action="store_true",
        help="use the printed R of Section 6.1 instead of eq. 6-8 on the simulated data",
    )
    p.add_argument(
        "--strategies",
        default="imm-ekf,imm-svsf-fbl,imm-svsf-vbl",
        metavar="LIST",
        help="comma-separated subset of imm-ekf, imm-svsf-fbl, imm-svsf-vbl",
    )
    p.add_argument(
        "--bank",
        choices=["imm", "independent"],
        default="imm",
        help="interacting IMM (thesis, default) or independent mode filters with a Markov prior",
    )
    p.add_argument("--reference", action="store_true", help="use the NumPy reference IMM instead of the fast path")
    p.add_argument("--no-consistency", action="store_true",
                   help="skip the NEES/NIS scoring (the combined covariance and NIS outputs; ~20 %% faster)")  # fmt: skip
    p.add_argument("--quiet", action="store_true", help="no progress bar and no phase lines")
    p.add_argument("--json", action="store_true", help="print the summary JSON on stdout")
    add_params_option(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Execute the command."""
    # imported here, as in every command, so that `ehafdd --help` stays fast
    from ..experiments import ReproduceConfig, ReproductionSummary, Test3Scores, TestScores, jsonable, reproduce
    from ..report import findings, write_outputs

    tests = ("test1", "test2", "test3") if args.test == "all" else (args.test,)
    strategies = tuple(s.strip() for s in args.strategies.split(",") if s.strip())
    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise EhafddError(f"--out {out}: exists and is not a folder")
    if not out.exists() and out.parent.exists() and not out.parent.is_dir():
        raise EhafddError(f"--out {out}: {out.parent} is not a folder")
    cfg = ReproduceConfig(
        tests=tests,
        seeds=args.seeds if args.seeds is not None else (1 if args.quick else 3),
        seed0=args.seed0,
        quick=args.quick,
        use_thesis_r=args.use_thesis_r,
        params=get_params(args) if args.params else None,
        strategies=strategies,
        fast=not args.reference,
        interacting=args.bank == "imm",
        consistency=not args.no_consistency,
    )
    with stage_progress("reproduce", quiet=args.quiet) as stage:
        n_seeds = cfg.seeds
        stage.start(f"running {', '.join(tests)} ({n_seeds} seed{'s' if n_seeds != 1 else ''}, "
                    f"{len(strategies)} strategies)")  # fmt: skip
        # on a terminal a progress bar; otherwise one line per finished test of each seed
        bar = stage.tty and not args.quiet
        result = reproduce(cfg, progress=bar, log=None if stage.tty else stage.note)
        stage.start(f"writing the report to {out}")
        files = write_outputs(result, out)
    summary = ReproductionSummary.read(out / "summary.json")  # what was written, wall time included
    if args.json:
        print_json(jsonable(summary.to_dict()))
        return 0
    print(f"wrote {len(files)} files to {out} in {summary.meta.wall_time_s:.1f} s; open {out / 'report.html'}")
    for line in findings(summary):
        print(f"  {line}")
    for test, meas, strat, e in summary.entries():
        if isinstance(e, TestScores) and e.mean_correct_probability is not None:
            th = e.thesis.mean_correct_probability if e.thesis is not None else None
            ths = f"thesis {100 * th:5.1f}%" if th is not None else ""
            print(
                f"  {test} {meas:10s} {strat:13s} mean correct-mode probability "
                f"{100 * float(e.mean_correct_probability):5.1f}%  {ths}"
            )
        elif isinstance(e, Test3Scores) and e.peak_leak_volts is not None:
            pk = ", ".join(f"{k} {v:g} V" for k, v in e.peak_leak_volts.items())
            print(f"  {test} {meas:10s} {strat:13s} leakage-mode peaks: {pk}")
    return 0
