"""Print the Markdown result tables of docs/experiments.md section 4 from a summary.json."""

import json
import sys

import numpy as np

S = ["imm-ekf", "imm-svsf-fbl", "imm-svsf-vbl"]
AB = {"imm-ekf": "EKF", "imm-svsf-fbl": "FBL", "imm-svsf-vbl": "VBL"}
C = ["NC", "MinL", "MajL", "MinF", "MajF", "MinL+MinF", "MinL+MajF", "MajL+MinF", "MajL+MajF"]
s = json.load(open(sys.argv[1]))
n = s["meta"]["seeds"]


def pc(x):
    return "—" if x is None or (isinstance(x, float) and np.isnan(x)) else f"{100 * x:.1f}"


for test in ("test1", "test2"):
    for meas in ("unfiltered", "filtered"):
        d = s[test][meas]
        tabs = ", ".join(f"{AB[k]} {d[k]['thesis']['table']}" for k in S if k in d)
        print(f"**{test}, {meas}** (ours ± std over {n} seeds / thesis; {tabs})\n")
        print("| condition | " + " | ".join(f"{AB[k]} ours | {AB[k]} thesis" for k in S) + " |")
        print("|---|" + "---|---|" * len(S))
        for i, c in enumerate(C):
            row = [c]
            for k in S:
                e = d[k]
                row += [
                    f"{pc(e['correct_mode_probability'][i])} ± {pc(e['correct_mode_probability_std'][i])}",
                    pc(e["thesis"]["correct_mode_probability"][i]),
                ]
            print("| " + " | ".join(row) + " |")
        row = ["**mean**"]
        for k in S:
            e = d[k]
            row += [
                f"**{pc(e['mean_correct_probability'])}** ± {pc(e['mean_correct_probability_std'])}",
                pc(e["thesis"]["mean_correct_probability"]),
            ]
        print("| " + " | ".join(row) + " |")
        row = ["steady"] + sum([[pc(d[k]["mean_correct_probability_steady"]), ""] for k in S], [])
        print("| " + " | ".join(row) + " |")
        row = ["accuracy"] + sum([[f"{pc(d[k]['accuracy'])} ± {pc(d[k]['accuracy_std'])}", ""] for k in S], [])
        print("| " + " | ".join(row) + " |\n")
print("**test3** (level at which each leakage mode's mean probability peaks; thesis: 10 V, 2 V, 1.75 V)\n")
print("| measurement | strategy | Normal | Minor Leakage | Major Leakage |\n|---|---|---|---|---|")
for meas in ("filtered", "unfiltered"):
    for k in S:
        p = s["test3"][meas][k]["peak_leak_volts"]
        print(
            f"| {meas} | {AB[k]} | "
            + " | ".join(f"{p[m]:g} V" for m in ("Normal", "Minor Leakage", "Major Leakage"))
            + " |"
        )
print()
# extras
for test in ("test1", "test2"):
    for meas in ("unfiltered", "filtered"):
        for k in S:
            e = s[test][meas][k]
            r = e["rmse"]
            th = e["thesis"].get("rmse") or {}
            iso = np.nanmean(np.array(e["isolation_delay_s"], float))
            det = np.nanmean(np.array(e["detection_delay_s"], float))
            print(
                f"{test} {meas} {AB[k]}: rmse x {r['position_m']:.3g} v {r['velocity_m_s']:.3g} a {r['acceleration_m_s2']:.3g} dP {r['pressure_pa']:.3g}"
                f" | thesis {th} | iso {iso:.3f} det {det:.3f} FA {e['false_alarm_rate']:.3f} dx TDR {e['dx']['true_detection_rate']:.2f} dxFA {e['dx']['false_alarm_rate']:.2f}"
            )
for meas in ("filtered", "unfiltered"):
    for k in S:
        e = s["test3"][meas][k]
        lv = np.array(e["leak_volts"])
        sw = np.array(e["decision_switches_per_s_by_segment"], float)
        mod = np.isin(lv, [10.0, 2.0, 1.75])
        m = np.array(e["mode_probability_mean_by_segment"])
        print(
            f"test3 {meas} {AB[k]}: switches modelled {sw[mod].mean():.1f}/s between {sw[~mod].mean():.1f}/s; last level top modes",
            [(C[j], round(float(m[-1][j]), 2)) for j in np.argsort(m[-1])[::-1][:3]],
        )
print("meta", s["meta"]["wall_time_s"], s["meta"]["measurement_noise"])
