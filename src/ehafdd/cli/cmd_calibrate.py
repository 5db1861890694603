"""``ehafdd calibrate``: regenerate the rig-simulator constants and their residuals against the thesis tables."""

from __future__ import annotations

import argparse
from typing import Any

from ._common import add_command

EXAMPLES = """\
  ehafdd calibrate --fit                      # refit the static constants; prints a [rig] TOML table
  ehafdd calibrate --tables                   # residual tables (Tables 4-1, 4-2, 5-2, 5-3)
  ehafdd calibrate --figures docs/figures     # fit-vs-table figures
  ehafdd calibrate --dynamic                  # Table 5-13, reversal timing, Section 5.2.4
  ehafdd calibrate --fit-dynamic              # entrained air (Section 5.2.4), friction-circuit compliance (Table 5-8)
  ehafdd calibrate --rig my_rig.toml --tables # residuals of another [rig] table
  ehafdd calibrate --fit --major-friction table_5_3   # major friction on Table 5-3 instead of Table 4-2
  ehafdd calibrate --bank-params src/ehafdd/data/plant_identified.toml   # regenerate the product bank
  ehafdd calibrate --bank-params src/ehafdd/data/plant_identified_orifice.toml --leakage-law orifice
"""


def register(sub: Any) -> None:
    """Add the sub-command to ``sub``."""
    p = add_command(
        sub,
        "calibrate",
        "regenerate the rig-simulator constants from the thesis tables",
        EXAMPLES,
        description="Fit the rig simulator's constants to the thesis tables and print them as a [rig] TOML "
        "table, or print/plot the residuals of a rig against the tables. Without an option: --fit. "
        "Options combine in the order fit, fit-dynamic, tables, figures, dynamic (later ones use the refitted rig).",
    )
    p.add_argument("--fit", action="store_true", help="refit the static constants (prints a [rig] table)")
    p.add_argument(
        "--fit-dynamic",
        action="store_true",
        help="per-chamber bulk modulus for which the Section 5.2.4 EKF gives 2.07e8",
    )
    p.add_argument(
        "--major-friction",
        choices=["table_4_2", "table_5_3"],
        default="table_4_2",
        help="table that major friction (2.5 V) follows in --fit (default table_4_2, chosen by the Table 5-5 gains)",
    )
    p.add_argument("--tables", action="store_true", help="print the residual tables (Markdown)")
    p.add_argument("--figures", metavar="DIR", default=None, help="write the calibration figures (PNG) into DIR")
    p.add_argument(
        "--dynamic", action="store_true", help="print the dynamic checks (Table 5-8, Table 5-13, reversal, 5.2.4)"
    )
    p.add_argument("--rig", metavar="FILE", default=None, help="start from the [rig] table of FILE (default: built-in)")
    p.add_argument(
        "--bank-params",
        metavar="FILE",
        default=None,
        help="write the product's bank parameter set: the packaged thesis parameters with every leakage and "
        "friction level identified on the rig's steady states at 15-150 rad/s (the packaged "
        "plant_identified.toml is this file for the built-in rig)",
    )
    p.add_argument(
        "--leakage-law",
        choices=["linear", "orifice"],
        default="linear",
        help="leakage law of --bank-params: eq. 5-10, a line with an offset (default), or laminar + orifice, "
        "Lt dP + Ko sq(dP), the law of the plant's leakage paths (plant_identified_orifice.toml)",
    )
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Execute ``ehafdd calibrate``."""
    from ..calibration import (
        figure_table_5_8,
        figures,
        fit_air_fraction,
        fit_all,
        fit_aux_bulk_modulus,
        markdown_table_5_8,
        markdown_tables,
        round_sig,
        rounded,
    )
    from ..calibration.transients import markdown_dynamic_tables
    from ..plant import load_rig_params, rig_params_to_toml

    if args.bank_params is not None:
        from ..evaluation.identified import plant_identified_params
        from ..identify import save_params
        from ._common import check_output

        check_output(args.bank_params, "--bank-params", (".toml",))
        ident = plant_identified_params(
            rig=None if args.rig is None else load_rig_params(args.rig), leakage_law=args.leakage_law
        )
        print(save_params(ident, args.bank_params))
        if not (args.fit or args.fit_dynamic or args.tables or args.figures or args.dynamic):
            return 0
    rig = load_rig_params(args.rig)
    if not (args.fit or args.fit_dynamic or args.tables or args.figures or args.dynamic):
        args.fit = True
    if args.fit:
        rig = rounded(fit_all(rig, major_friction=args.major_friction))
        print(rig_params_to_toml(rig))
    if args.fit_dynamic:
        air = round_sig(fit_air_fraction(rig), 3)
        rig = rig.replace(air_fraction=air)
        aux, scores = fit_aux_bulk_modulus(rig)
        rig = rig.replace(aux_bulk_modulus=aux)
        print(f"[rig]\nair_fraction = {air!r}  # Section 5.2.4 EKF on the rig returns 2.07e8 Pa")
        print(f"aux_bulk_modulus = {aux!r}  # Table 5-8: " + ", ".join(f"{b:.3g} Pa -> max {e:.0%}" for b, e in scores))
    if args.tables:
        print(markdown_tables(rig))
    if args.figures:
        import os

        for path in figures(args.figures, rig):
            print(path)
        print(figure_table_5_8(os.path.join(args.figures, "calibration_table_5_8.png"), rig))
    if args.dynamic:
        print(markdown_table_5_8(rig))
        print(markdown_dynamic_tables(rig))
    return 0
