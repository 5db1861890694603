"""``ehafdd identify <procedure>``: the Chapter 5 identification and calibration procedures.

Parsing and printing only: each procedure is one function of :mod:`ehafdd.identify`
(:data:`ehafdd.identify.PROCEDURES`) that reads the given logs (``ehafdd.io.read_log``) or
simulates its experiment with ``--simulate --plant rig|lumped``; ``--json`` prints one JSON
object, ``--plot FILE.png`` saves the figure; leakage, friction and bulk-modulus can
``--write`` a parameter TOML with the fitted values (refused, not clamped, when a fitted
value is outside its physical range).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

import pandas as pd

from .._atomic import write_csv
from ..errors import EhafddError
from ..params import EHAParams
from ._common import add_command, add_params_option, check_output, get_params, print_json

EXAMPLES = """\
  ehafdd identify leakage --simulate --plant rig --json --write params.toml
  ehafdd identify friction --simulate --plant lumped --params params.toml --write params.toml
  ehafdd identify bulk-modulus --simulate --plant lumped --initial-beta 0 --plot beta.png
  ehafdd identify dead-zone --condition 3 --simulate --json
  ehafdd identify steady-gain --condition 1 --simulate --json
  ehafdd identify frequency-response --condition 1 --simulate --plot etfe.png
  ehafdd identify linearity --condition 1 --test mean --simulate
  ehafdd identify order --condition 1 --simulate --plot order.png
  ehafdd identify prbs --condition 1 --json
  ehafdd identify oe --condition 1 --simulate --json
  ehafdd identify leakage run1.parquet run2.parquet --level major
  ehafdd identify tables --simulate --plant rig --conditions 1-9 --csv-dir ch5
"""

PROCEDURES = (
    "leakage",
    "friction",
    "bulk-modulus",
    "dead-zone",
    "steady-gain",
    "frequency-response",
    "linearity",
    "order",
    "prbs",
    "oe",
    "tables",
)
HELPS = {
    "leakage": "least-squares Lt and QL0 per leakage level (Section 5.2.1, eq. 5-10)",
    "friction": "parabolic a1, a2, a3 per friction level (Section 5.2.2, eq. 5-13)",
    "bulk-modulus": "augmented-state EKF estimate of beta (Section 5.2.4)",
    "dead-zone": "zero-velocity input width, 0.5 Hz sine (Table 5-4 procedure)",
    "steady-gain": "steady-state gain and offset, constant inputs 0.5..9 V (Table 5-5)",
    "frequency-response": "ETFE with Hamming window and -3 dB bandwidth (Table 5-8)",
    "linearity": "input mean / amplitude linearity tests (Section 5.3.2.4)",
    "order": "Hankel SVD and ARX orders 1..10 (Section 5.3.2.5)",
    "prbs": "PRBS input design (Section 5.3.3, Tables 5-11, 5-14)",
    "oe": "third-order output-error model and validation RMSE (Tables 5-12, 5-13, 5-15)",
    "tables": "every procedure on a simulated plant next to thesis Tables 5-2..5-15",
}
#: procedures whose fit is a parameter of the filter model (``--write``)
WRITABLE = ("leakage", "friction", "bulk-modulus")


def register(sub: Any) -> None:
    """Add the ``identify`` group to ``sub``."""
    grp = add_command(
        sub,
        "identify",
        "Chapter 5 identification: leakage, friction, bulk modulus, dead-zone, gains, ETFE, ARX/OE",
        EXAMPLES,
    )
    isub = grp.add_subparsers(dest="procedure", metavar="PROCEDURE", parser_class=type(grp))
    for name in PROCEDURES:
        p = isub.add_parser(
            name,
            help=HELPS[name],
            description=HELPS[name],
            epilog="Examples:\n" + "\n".join(ln for ln in EXAMPLES.splitlines() if f"identify {name} " in ln) + "\n",
            formatter_class=argparse.RawDescriptionHelpFormatter,
        )
        if name != "prbs":
            p.add_argument("data", nargs="*", metavar="LOG", help="run logs (parquet/csv/mat, canonical columns)")
            p.add_argument("--simulate", action="store_true", help="generate the experiment instead of reading logs")
            p.add_argument(
                "--plant", choices=["rig", "lumped"], default="rig", help="plant for --simulate (default rig)"
            )
            p.add_argument("--seed", type=int, default=0, help="simulation seed")
        if name == "tables":
            p.add_argument("--conditions", default="1-9", help="conditions, e.g. 1-9 or 1,3,5 (default 1-9)")
            p.add_argument("--csv-dir", default=None, metavar="DIR", help="also write one CSV per table")
        if name not in ("leakage", "friction", "prbs", "tables"):
            p.add_argument("--condition", type=int, default=1, metavar="N", help="Table 6-4 condition 1..9 (default 1)")
        if name in ("leakage", "friction"):
            p.add_argument("--level", default=None, help="level name of the logged data (default: from valve columns)")
            p.add_argument("--trials", type=int, default=1, help="repeated simulated runs per level")
            p.add_argument(
                "--segment-s",
                type=float,
                default=None,
                metavar="S",
                help="logs without valve columns: the protocol's constant-setting duration",
            )
        if name in WRITABLE:
            p.add_argument(
                "--write", metavar="TOML", default=None, help="write a parameter file with the fitted values"
            )
        if name == "bulk-modulus":
            p.add_argument("--initial-beta", type=float, default=1e8, metavar="PA", help="beta_0|0 (default 1e8)")
        if name == "dead-zone":
            p.add_argument("--runs", type=int, default=10, help="repeated runs (default 10)")
            p.add_argument("--velocity-tol", type=float, default=5e-4, metavar="M_S", help="stopped threshold")
        if name == "linearity":
            p.add_argument("--test", choices=["mean", "amplitude"], default="mean")
        if name == "oe":
            p.add_argument("--nb", type=int, default=1)
            p.add_argument("--nf", type=int, default=3)
            p.add_argument("--nk", type=int, default=0)
        if name == "prbs":
            p.add_argument("--condition", type=int, default=1, metavar="N")
            p.add_argument("--validation", action="store_true", help="Table 5-14 instead of Table 5-11")
            p.add_argument("--bits", type=int, default=10, help="LFSR length (default 10)")
        p.add_argument("--json", action="store_true", help="print one JSON object")
        p.add_argument("--plot", metavar="PNG", default=None, help="save a figure")
        p.add_argument("--quiet", action="store_true", help="no progress bar")
        add_params_option(p)
        p.set_defaults(func=run)
    grp.set_defaults(func=lambda a: (grp.print_help(), 2)[1])


def _runs(args: argparse.Namespace) -> list[pd.DataFrame] | None:
    """The logs to read, or None to simulate (exactly one of the two must be asked for)."""
    from ..io import read_log

    if args.data and args.simulate:
        raise EhafddError("give either log files or --simulate, not both")
    if args.data:
        return [read_log(p) for p in args.data]
    if not args.simulate:
        raise EhafddError("no data: give log files or --simulate")
    return None


def _options(args: argparse.Namespace, proc: str) -> dict[str, Any]:
    """Keyword arguments of the library function from the parsed flags."""
    if proc == "prbs":
        return {"validation": args.validation, "n_bits": args.bits}
    kw: dict[str, Any] = {
        "plant": args.plant,
        "seed": args.seed,
        "progress": not args.quiet and sys.stderr.isatty(),
    }
    if proc in ("leakage", "friction"):
        kw.update(level=args.level, trials=args.trials, segment_s=args.segment_s)
    else:
        kw["condition"] = args.condition
    if proc == "bulk-modulus":
        kw["initial_beta"] = args.initial_beta
    if proc == "dead-zone":
        kw.update(n_runs=args.runs, velocity_tol_m_s=args.velocity_tol)
    if proc == "linearity":
        kw["test"] = args.test
        if args.data:
            kw["labels"] = [Path(p).stem for p in args.data]
    if proc == "oe":
        kw.update(nb=args.nb, nf=args.nf, nk=args.nk)
    return kw


def _written(params: EHAParams, res: Any, path: str) -> None:
    from ..identify import save_params

    new = res.apply(params)
    tag = " (re-identified by ehafdd identify)"
    name = params.name if params.name.endswith(tag) else (params.name + tag).strip()
    save_params(new.replace(name=name), path)


def run(args: argparse.Namespace) -> int:
    """Execute ``ehafdd identify <procedure>``."""
    from ..identify import PROCEDURES as LIBRARY
    from ..identify import save_figure

    check_output(getattr(args, "write", None), "--write", (".toml",))
    check_output(getattr(args, "plot", None), "--plot")
    params = get_params(args)
    proc = args.procedure
    if proc == "tables":
        return _tables(args, params)
    if proc == "prbs":
        res = LIBRARY[proc](args.condition, **_options(args, proc))
    else:
        res = LIBRARY[proc](params, _runs(args), **_options(args, proc))
    out = res.to_dict()
    # keys of the first release's output, kept readable
    if proc == "leakage":
        out["thesis_table_5_2"] = out["reference"]
    elif proc == "friction":
        out["thesis_table_5_3"] = {
            n: {"a1": d["a1_n_s2_per_m2"], "a2": d["a2_n_s_per_m"], "a3": d["a3_n"]}
            for n, d in out["reference"].items()
        }
    elif proc == "bulk-modulus":
        from ..reference import BULK_MODULUS_PA

        out["thesis_pa"] = BULK_MODULUS_PA
    if getattr(args, "write", None):
        _written(params, res, args.write)
        out["written"] = args.write
    if args.plot:
        save_figure(res.plot(), args.plot)
        out["plot"] = args.plot
    if args.json:
        print_json(out)
    else:
        _print_human(out)
    return 0


def _parse_conditions(text: str, n: int) -> list[int]:
    out: list[int] = []
    try:
        for part in text.split(","):
            if "-" in part:
                a, b = part.split("-")
                out += list(range(int(a), int(b) + 1))
            elif part.strip():
                out.append(int(part))
    except ValueError:
        raise EhafddError(f"--conditions: expected e.g. 1-9 or 1,3,5, got {text!r}") from None
    bad = [c for c in out if not 1 <= c <= n]
    if bad or not out:
        raise EhafddError(f"--conditions: conditions must be 1..{n}, got {text!r}")
    return out


def _tables(args: argparse.Namespace, params: EHAParams) -> int:
    from ..identify.chapter5 import chapter5_tables

    if args.data:
        raise EhafddError("tables runs simulated experiments only; use --simulate (the other procedures read logs)")
    if not args.simulate:
        raise EhafddError("tables needs --simulate")
    conds = _parse_conditions(args.conditions, params.n_modes)
    tabs = chapter5_tables(
        params, args.plant, seed=args.seed, conditions=conds, progress=not args.quiet and sys.stderr.isatty()
    )
    if args.csv_dir:
        d = Path(args.csv_dir)
        d.mkdir(parents=True, exist_ok=True)
        for k, v in tabs.items():
            write_csv(v, d / f"{k}.csv")
    if args.json:
        print_json(
            {"procedure": "tables", "plant": args.plant, **{k: v.to_dict(orient="records") for k, v in tabs.items()}}
        )
        return 0
    with pd.option_context("display.width", 200, "display.max_columns", 40):
        for k, v in tabs.items():
            print(f"== {k}")
            print(v.drop(columns=[c for c in ("oe_model",) if c in v.columns]).to_string(index=False))
    return 0


def _print_human(out: dict[str, Any]) -> None:
    from ._common import to_json

    proc = out.get("procedure")
    if proc in ("leakage", "friction"):
        for name, d in out["levels"].items():
            if proc == "leakage":
                print(
                    f"{name:8s} Lt = {d['coefficient_m3_per_s_pa']:.4g} m^3/(s Pa)   "
                    f"QL0 = {d['offset_m3_per_s']:.4g} m^3/s   (r2 {d['r2']:.4f}, {d['n_points']} points)"
                )
            else:
                print(
                    f"{name:8s} a1 = {d['a1_n_s2_per_m2']:.4g}   a2 = {d['a2_n_s_per_m']:.4g}   "
                    f"a3 = {d['a3_n']:.4g}   (r2 {d['r2']:.4f}, {d['n_points']} points)"
                )
        if "written" in out:
            print(f"wrote {out['written']}")
        return
    print(to_json(out))
