"""``ehafdd steady-state``: steady actuator velocity and pressure at constant pump speed."""

from __future__ import annotations

import argparse
from typing import Any

from ..errors import EhafddError
from ..model import steady_state
from ._common import add_command, add_params_option, get_params, print_json

EXAMPLES = """\
  ehafdd steady-state --speed 94.25 --leak-volts 10 --friction-volts 0 --json
  ehafdd steady-state --speed 94.25 --leak-volts 1.75 --friction-volts 2.5 --plant lumped
"""


def register(sub: Any) -> None:
    """Add the sub-command to ``sub``."""
    p = add_command(
        sub,
        "steady-state",
        "steady velocity and differential pressure at constant pump speed",
        EXAMPLES,
        description="Steady actuator velocity [m/s] and differential pressure [Pa] at a constant pump speed. "
        "--plant lumped solves the closed-form balance of eq. 6-4 at the nine named valve settings of Table 4-3.",
    )
    p.add_argument("--speed", type=float, required=True, metavar="RAD_S", help="pump speed [rad/s]")
    p.add_argument(
        "--leak-volts", type=float, default=10.0, metavar="V", help="leakage valve command [V] (10 = closed)"
    )
    p.add_argument(
        "--friction-volts", type=float, default=0.0, metavar="V", help="friction valve command [V] (0 = open)"
    )
    p.add_argument("--plant", choices=["lumped"], default="lumped", help="plant model (default: lumped)")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    add_params_option(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Execute the command."""
    params = get_params(args)
    cond = params.condition_by_valves(args.leak_volts, args.friction_volts)
    if cond is None:
        named = ", ".join(f"{c.valve_volts[0]:g}/{c.valve_volts[1]:g}" for c in params.conditions)
        raise EhafddError(
            f"--plant lumped knows only the named valve settings (leak/friction volts: {named}); "
            f"got {args.leak_volts:g}/{args.friction_volts:g}"
        )
    ss = steady_state(args.speed, cond, params.actuator)
    out = {
        "plant": args.plant,
        "speed_rad_s": args.speed,
        "leak_volts": args.leak_volts,
        "friction_volts": args.friction_volts,
        "condition": cond.number,
        **ss.to_dict(),
    }
    if args.json:
        print_json(out)
    else:
        print(f"condition {cond.number} ({cond.name}) at {args.speed:g} rad/s:")
        print(f"  velocity      {ss.velocity_m_s * 1e3:10.4f} mm/s")
        print(f"  delta p       {ss.delta_p_pa / 1e6:10.4f} MPa")
        print(f"  pump flow     {ss.pump_flow_m3_s * 6e4:10.4f} L/min")
        print(f"  leakage flow  {ss.leakage_flow_m3_s * 6e4:10.4f} L/min")
    return 0
