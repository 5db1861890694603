"""Regenerate the leakage-law steady-state table and figure of docs/model.md.

Usage::

    python docs/tools/leakage_law_map.py [--figure docs/figures/model_leakage_law.png]

Steady states (velocity, dP) of the nine conditions at 15-150 rad/s: the rig simulator
(``rig_steady_state``) against the bank's model (``model.steady_state``) with the two
plant-identified parameter sets, eq. (6-5) (``plant_identified.toml``) and the laminar +
orifice law (``plant_identified_orifice.toml``), both fitted on the same steady points.
Printed: the RMS and largest error of each condition over the speeds, and the points named
in the text (20 and 100 rad/s).
"""

from __future__ import annotations

import argparse
import tomllib
from importlib import resources

import numpy as np

from ehafdd.model import steady_state
from ehafdd.params import params_from_dict
from ehafdd.plant import rig_steady_state

SPEEDS = (15.0, 20.0, 30.0, 40.0, 60.0, 80.0, 100.0, 125.0, 150.0)


def packaged(name: str):
    """A packaged parameter file."""
    text = resources.files("ehafdd").joinpath(f"data/{name}").read_text(encoding="utf-8")
    return params_from_dict(tomllib.loads(text), name)


def steady_map():
    """(conditions, array (9 conditions, len(SPEEDS), 3 sources [rig, linear, orifice], 2 [v mm/s, dP MPa]))."""
    lin, orf = packaged("plant_identified.toml"), packaged("plant_identified_orifice.toml")
    out = np.empty((9, len(SPEEDS), 3, 2))
    for i, c in enumerate(lin.conditions):
        lv, fv = c.valve_volts
        for k, w in enumerate(SPEEDS):
            r = rig_steady_state(w, lv, fv)
            out[i, k, 0] = (r.velocity_m_s * 1e3, r.delta_p_pa / 1e6)
            for s, p in ((1, lin), (2, orf)):
                ss = steady_state(w, p.conditions[i], p.actuator)
                out[i, k, s] = (ss.velocity_m_s * 1e3, ss.delta_p_pa / 1e6)
    return lin.conditions, out


def markdown(conds, m) -> str:
    """The table of docs/model.md."""
    err = m[:, :, 1:, :] - m[:, :, :1, :]
    rms = np.sqrt(np.mean(err**2, axis=1))  # (9, 2 laws, 2 quantities)
    k20, k100 = SPEEDS.index(20.0), SPEEDS.index(100.0)
    lines = [
        "| condition | RMS dv [mm/s] eq. 6-5 / orifice | RMS dP [kPa] eq. 6-5 / orifice "
        "| dP at 20 rad/s [MPa] rig / eq. 6-5 / orifice | v at 100 rad/s [mm/s] rig / eq. 6-5 / orifice |",
        "|---|---|---|---|---|",
    ]
    for i, c in enumerate(conds):
        lines.append(
            f"| {c.number} {c.short} | {rms[i, 0, 0]:.2f} / {rms[i, 1, 0]:.2f} | {rms[i, 0, 1] * 1e3:.1f} / "
            f"{rms[i, 1, 1] * 1e3:.1f} | {m[i, k20, 0, 1]:.3f} / {m[i, k20, 1, 1]:.3f} / {m[i, k20, 2, 1]:.3f} | "
            f"{m[i, k100, 0, 0]:.2f} / {m[i, k100, 1, 0]:.2f} / {m[i, k100, 2, 0]:.2f} |"
        )
    tot = np.sqrt(np.mean(err**2, axis=(0, 1)))
    lines.append(
        f"| all nine | {tot[0, 0]:.2f} / {tot[1, 0]:.2f} | {tot[0, 1] * 1e3:.1f} / {tot[1, 1] * 1e3:.1f} | | |"
    )
    return "\n".join(lines)


def figure(conds, m, path: str) -> None:
    """Velocity and dP against pump speed, rig and both laws, one column per condition."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axs = plt.subplots(2, 9, figsize=(22, 5.6), sharex=True)
    styles = (("k-o", "rig"), ("C0--s", "bank, eq. 6-5"), ("C3-.^", "bank, laminar + orifice"))
    for i, c in enumerate(conds):
        for q, lab in enumerate(("v [mm/s]", "dP [MPa]")):
            ax = axs[q, i]
            for s, (st, name) in enumerate(styles):
                ax.plot(SPEEDS, m[i, :, s, q], st, ms=3, label=name)
            if q == 0:
                ax.set_title(f"{c.number} {c.short}", fontsize=9)
            else:
                ax.set_xlabel("pump speed [rad/s]")
            if i == 0:
                ax.set_ylabel(lab)
            ax.grid(alpha=0.3)
    axs[0, 0].legend(fontsize=7)
    fig.suptitle("Steady states: rig simulator against the bank's model with the two plant-identified leakage laws")
    fig.tight_layout()
    fig.savefig(path, dpi=90)


def main(argv: list[str] | None = None) -> None:
    """Print the table of docs/model.md and optionally save the figure."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--figure", default=None, help="PNG path of the figure")
    args = ap.parse_args(argv)
    conds, m = steady_map()
    print(markdown(conds, m))
    if args.figure:
        figure(conds, m, args.figure)


if __name__ == "__main__":
    main()
