"""``ehafdd severity``: Test 3 leakage percentage and the growth-family prognosis scores."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from .._atomic import write_csv
from ..errors import EhafddError
from ._common import add_command, add_params_option, get_params, print_json

EXAMPLES = """\
  ehafdd severity test3 --seed 0
  ehafdd severity test3 --seed 0 --plot severity_test3.png --json
  ehafdd severity growth --seeds dev --durations 300 --out runs/growth
  ehafdd severity growth --seeds test --out runs/growth-test --json
"""


def register(sub: Any) -> None:
    """Add the sub-command to ``sub``."""
    p = add_command(
        sub,
        "severity",
        "fault severity on Test 3 and prognosis scores on the growth family",
        EXAMPLES,
        description="test3: simulate Test 3 (Table 6-20) on the rig and print the estimated leakage percentage "
        "per valve level beside the velocity-based percentage of the same run. growth: simulate the growth "
        "family (leakage valve 10 -> 1.65 V or friction valve 0 -> 2.5 V over 5-20 min, linear and accelerating), "
        "track the severity, predict the threshold crossing and print alpha-lambda (alpha 0.2, lambda 0.5), "
        "relative accuracy and PHM08 scores.",
    )
    p.add_argument("study", choices=["test3", "growth"], help="which study")
    p.add_argument("--seed", type=int, default=0, help="test3: sensor-noise seed (default 0)")
    p.add_argument(
        "--seeds",
        choices=["dev", "test"],
        default="test",
        help="growth: development or test seeds of the family (default: test)",
    )
    p.add_argument(
        "--durations",
        default=None,
        metavar="S,S",
        help="growth: comma-separated growth durations [s] (default: 300,600,1200)",
    )
    p.add_argument(
        "--faults", default="leakage,friction", metavar="LIST", help="growth: leakage, friction or both (default)"
    )
    p.add_argument("--out", metavar="DIR", default=None, help="growth: folder for scores.csv and one PNG per case")
    p.add_argument("--plot", metavar="PNG", default=None, help="test3: bar chart of the table")
    p.add_argument("--json", action="store_true", help="print the result as JSON")
    add_params_option(p)
    p.set_defaults(func=run)


def _durations(text: str | None) -> tuple[float, ...]:
    from ..scenarios.growth import GROWTH_DURATIONS_S

    if text is None:
        return GROWTH_DURATIONS_S
    try:
        vals = tuple(float(x) for x in text.split(",") if x.strip())
    except ValueError:
        raise EhafddError(f"--durations: expected comma-separated seconds, got {text!r}") from None
    if not vals or any(not (1.0 <= v <= 7200.0) for v in vals):
        raise EhafddError(f"--durations: each must be within 1..7200 s, got {text!r}")
    return vals


def run(args: argparse.Namespace) -> int:
    """Run the command."""
    from ..degradation import evaluate_growth, severity_test3

    params = get_params(args)
    if args.study == "test3":
        res = severity_test3(seed=args.seed, params=params)
        if args.plot:
            res.plot(path=args.plot)
        if args.json:
            print_json({"schema": "ehafdd.severity-test3/1", **res.to_dict()})
        else:
            tb = res.to_pandas()
            cols = ["leak_volts", "velocity_mm_s", "velocity_pct", "estimated_pct", "estimated_p05", "estimated_p95"]
            print(tb[cols + ["difference_pct", "thesis_pct"]].round(2).to_string(index=False))
            print(f"largest |estimate - velocity-based| = {res.to_dict()['max_abs_difference_pct']:.2f} points")
        return 0
    from ..scenarios.growth import DEV_SEEDS, TEST_SEEDS, growth_family

    faults = [f.strip() for f in args.faults.split(",") if f.strip()]
    bad = [f for f in faults if f not in ("leakage", "friction")]
    if bad or not faults:
        raise EhafddError(f"--faults: must be leakage, friction or both, got {args.faults!r}")
    seeds = DEV_SEEDS if args.seeds == "dev" else TEST_SEEDS
    cases = [c for c in growth_family(seeds, _durations(args.durations)) if c.fault in faults]
    out = Path(args.out) if args.out else None
    if out is not None:
        if out.exists() and not out.is_dir():
            raise EhafddError(f"--out: {out} exists and is not a folder")
        out.mkdir(parents=True, exist_ok=True)
    n = len(cases)
    done = [0]

    def progress(case: Any) -> None:
        done[0] += 1
        print(f"[{done[0]}/{n}] {case.name}", file=sys.stderr, flush=True)

    ev = evaluate_growth(cases, params=params, progress=progress)
    df = ev.to_pandas()
    if out is not None:
        write_csv(df, out / "scores.csv")
        for r in ev.runs:
            r.plot(path=str(out / f"{r.case.name}.png"))
    if args.json:
        print_json(
            {"schema": "ehafdd.severity-growth/1", "summary": ev.summary(), "cases": df.to_dict(orient="records")}
        )
    else:
        cols = ["name", "t_p_s", "t_eol_s", "predicted_remaining_s", "true_remaining_s", "alpha_lambda"]
        print(df[cols + ["relative_accuracy", "phm08", "severity_error"]].round(2).to_string(index=False))
        for k, v in ev.summary().items():
            print(
                f"{k}: alpha-lambda met on {v['alpha_lambda_share']:.0%} of {v['n']}, "
                f"mean RA {v['relative_accuracy_mean']:.2f}, PHM08 total {v['phm08_total']:.2f}"
            )
    return 0
