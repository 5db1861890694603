"""Print the Markdown result tables of docs/experiments.md from ``ehafdd reproduce`` summaries.

Usage::

    python docs/tools/results_tables.py RUN/summary.json [--thesis-r RUN2/summary.json]
                                        [--independent RUN3/summary.json]

Works on any summary: a Test 1 only run, a subset of strategies or measurement kinds, a
parameter file with other conditions. Tests, measurement kinds and strategies that the summary
does not hold are left out. ``--thesis-r`` and ``--independent`` add the columns of the
``--use-thesis-r`` and ``--bank independent`` variants to the overview table.
"""

from __future__ import annotations

import argparse
import json
import math
from typing import Any

ABBREVIATIONS = {
    "imm-ekf": "EKF",
    "imm-svsf-fbl": "FBL",
    "imm-svsf-vbl": "VBL",
    "imm-ukf": "UKF",
    "imm-sif": "SIF",
}
SHORT_NAMES = ["NC", "MinL", "MajL", "MinF", "MajF", "MinL+MinF", "MinL+MajF", "MajL+MinF", "MajL+MajF"]
MEASUREMENTS = ("unfiltered", "filtered")


def _pc(x: Any) -> str:
    """Percent with one decimal, a dash for a missing value."""
    if x is None or (isinstance(x, float) and math.isnan(x)):
        return "—"
    return f"{100 * float(x):.1f}"


def _ab(strategy: str) -> str:
    return ABBREVIATIONS.get(strategy, strategy)


def _strategies(block: dict[str, Any]) -> list[str]:
    return [k for k, v in block.items() if isinstance(v, dict) and "mean_correct_probability" in v]


def _sets(summary: dict[str, Any]) -> list[tuple[str, str]]:
    return [
        (test, meas)
        for test in ("test1", "test2")
        if isinstance(summary.get(test), dict)
        for meas in MEASUREMENTS
        if isinstance(summary[test].get(meas), dict)
    ]


def _thesis(entry: dict[str, Any]) -> dict[str, Any]:
    return entry.get("thesis") or {}


def overview(summary: dict[str, Any], variants: dict[str, dict[str, Any]]) -> str:
    """Mean correct-mode probability of every set, with the variants' columns."""
    lines = []
    sets = _sets(summary)
    if not sets:
        return ""
    strategies = _strategies(summary[sets[0][0]][sets[0][1]])
    names = " / ".join(_ab(k) for k in strategies)
    head = f"| set | thesis {names} | default: {names} |"
    for label in variants:
        head += f" {label}: {names} |"
    lines += [head, "|---|---|---|" + "---|" * len(variants)]
    for test, meas in sets:
        d = summary[test][meas]
        thesis = " / ".join(_pc(_thesis(d[k]).get("mean_correct_probability")) for k in strategies)
        row = f"| {test} {meas} | {thesis} | "
        row += " / ".join(
            f"{_pc(d[k]['mean_correct_probability'])} ± {_pc(d[k].get('mean_correct_probability_std'))}"
            for k in strategies
        )
        row += " |"
        for v in variants.values():
            dv = (v.get(test) or {}).get(meas) or {}
            row += " " + " / ".join(
                f"{_pc(dv[k]['mean_correct_probability'])} ± {_pc(dv[k].get('mean_correct_probability_std'))}"
                if k in dv
                else "—"
                for k in strategies
            )
            row += " |"
        lines.append(row)
    return "\n".join(lines) + "\n"


def diagonals(summary: dict[str, Any], test: str, meas: str) -> str:
    """Confusion-matrix diagonal per condition beside the thesis, plus mean, steady and accuracy."""
    d = summary[test][meas]
    strategies = _strategies(d)
    n = summary.get("meta", {}).get("seeds", "?")
    tables = ", ".join(f"{_ab(k)} {_thesis(d[k]).get('table')}" for k in strategies if _thesis(d[k]).get("table"))
    out = [f"**{test}, {meas}** (ours ± std over {n} seeds / thesis; {tables})", ""]
    out.append("| condition | " + " | ".join(f"{_ab(k)} ours | {_ab(k)} thesis" for k in strategies) + " |")
    out.append("|---|" + "---|---|" * len(strategies))
    n_cond = len(d[strategies[0]]["correct_mode_probability"])
    for i in range(n_cond):
        row = [SHORT_NAMES[i] if n_cond == 9 else str(i + 1)]
        for k in strategies:
            e = d[k]
            th = _thesis(e).get("correct_mode_probability") or []
            row += [
                f"{_pc(e['correct_mode_probability'][i])} ± {_pc((e.get('correct_mode_probability_std') or [None] * n_cond)[i])}",
                _pc(th[i]) if i < len(th) else "—",
            ]
        out.append("| " + " | ".join(row) + " |")
    row = ["**mean**"]
    for k in strategies:
        e = d[k]
        row += [
            f"**{_pc(e['mean_correct_probability'])}** ± {_pc(e.get('mean_correct_probability_std'))}",
            _pc(_thesis(e).get("mean_correct_probability")),
        ]
    out.append("| " + " | ".join(row) + " |")
    out.append(
        "| steady | " + " | ".join(f"{_pc(d[k].get('mean_correct_probability_steady'))} | " for k in strategies) + "|"
    )
    out.append(
        "| accuracy | "
        + " | ".join(f"{_pc(d[k].get('accuracy'))} ± {_pc(d[k].get('accuracy_std'))} | " for k in strategies)
        + "|"
    )
    return "\n".join(out) + "\n"


def test3_peaks(summary: dict[str, Any]) -> str:
    """Level at which each leakage mode's mean probability peaks (Test 3)."""
    t3 = summary.get("test3")
    if not isinstance(t3, dict):
        return ""
    out = [
        "**test3** (level at which each leakage mode's mean probability peaks; thesis: 10 V, 2 V, 1.75 V)",
        "",
        "| measurement | strategy | Normal | Minor Leakage | Major Leakage |",
        "|---|---|---|---|---|",
    ]
    for meas in ("filtered", "unfiltered"):
        block = t3.get(meas)
        if not isinstance(block, dict):
            continue
        for k, e in block.items():
            p = e.get("peak_leak_volts") if isinstance(e, dict) else None
            if not p:
                continue
            vals = " | ".join(
                f"{p[m]:g} V" if p.get(m) is not None else "—" for m in ("Normal", "Minor Leakage", "Major Leakage")
            )
            out.append(f"| {meas} | {_ab(k)} | {vals} |")
    return "\n".join(out) + "\n"


def _g(x: Any) -> str:
    """Three significant figures, exponent form from 1e4 up."""
    if x is None or (isinstance(x, float) and math.isnan(x)):
        return "—"
    x = float(x)
    return f"{x:.1e}" if abs(x) >= 1e4 else f"{x:.3g}"


def consistency(summary: dict[str, Any]) -> str:
    """NEES / NIS table (section 7 of docs/experiments.md)."""
    out = [
        "| test | meas. | strategy | NEES mean | NEES median | NEES in band | NIS dof | NIS mean | NIS median | NIS in band |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    rows = 0
    for test, meas in _sets(summary):
        for k in _strategies(summary[test][meas]):
            c = summary[test][meas][k].get("consistency")
            if not c:
                continue
            rows += 1
            out.append(
                f"| {test[-1]} | {meas} | {ABBREVIATIONS.get(k, k)} | {_g(c['nees_mean'])} ± {_g(c.get('nees_mean_std'))}"
                f" | {_g(c['nees_median'])} | {_pc(c['nees_in_band'])} ± {_pc(c.get('nees_in_band_std'))} %"
                f" | {c['nis_dof']} | {_g(c['nis_mean'])} ± {_g(c.get('nis_mean_std'))} | {_g(c['nis_median'])}"
                f" | {_pc(c['nis_in_band'])} ± {_pc(c.get('nis_in_band_std'))} % |"
            )
    return "\n".join(out) + "\n" if rows else ""


def extras(summary: dict[str, Any]) -> str:
    """One line per entry: RMSE, delays, false alarms, DX rates (the numbers quoted in the prose)."""
    out = []
    for test, meas in _sets(summary):
        for k in _strategies(summary[test][meas]):
            e = summary[test][meas][k]
            r = e.get("rmse") or {}
            th = _thesis(e).get("rmse") or {}
            iso = [x for x in e.get("isolation_delay_s") or [] if x is not None and not math.isnan(x)]
            det = [x for x in e.get("detection_delay_s") or [] if x is not None and not math.isnan(x)]
            dx = e.get("dx") or {}
            out.append(
                f"{test} {meas} {_ab(k)}: rmse x {r.get('position_m', math.nan):.3g} v {r.get('velocity_m_s', math.nan):.3g}"
                f" a {r.get('acceleration_m_s2', math.nan):.3g} dP {r.get('pressure_pa', math.nan):.3g} | thesis {th}"
                f" | iso {sum(iso) / len(iso) if iso else math.nan:.3f} det {sum(det) / len(det) if det else math.nan:.3f}"
                f" FA {e.get('false_alarm_rate', math.nan):.3f} TDR {dx.get('true_detection_rate', math.nan):.2f}"
                f" dxFA {dx.get('false_alarm_rate', math.nan):.2f}"
            )
    meta = summary.get("meta", {})
    out.append(f"meta wall_time_s {meta.get('wall_time_s')} noise {meta.get('measurement_noise')}")
    return "\n".join(out) + "\n"


def main(argv: list[str] | None = None) -> None:
    """Print every table of the summary (and the variants' overview columns)."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("summary")
    ap.add_argument("--thesis-r", help="summary.json of a --use-thesis-r run")
    ap.add_argument("--independent", help="summary.json of a --bank independent run")
    ap.add_argument("--no-extras", action="store_true", help="leave out the one-line extras")
    a = ap.parse_args(argv)
    with open(a.summary, encoding="utf-8") as f:
        summary = json.load(f)
    variants: dict[str, dict[str, Any]] = {}
    for label, path in (("printed R (`--use-thesis-r`)", a.thesis_r), ("`--bank independent`", a.independent)):
        if path:
            with open(path, encoding="utf-8") as f:
                variants[label] = json.load(f)
    parts = [overview(summary, variants)]
    parts += [diagonals(summary, t, m) for t, m in _sets(summary)]
    parts.append(test3_peaks(summary))
    parts.append(consistency(summary))
    if not a.no_extras:
        parts.append(extras(summary))
    print("\n".join(p for p in parts if p))


if __name__ == "__main__":
    main()
