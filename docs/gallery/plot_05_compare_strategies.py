"""
Comparing the strategies
========================

*Which filter bank should I use: IMM-EKF, IMM-SVSF (fixed or varying boundary layer),
IMM-UKF or IMM-SIF?*

All five strategies share the filter model, the nine conditions and the decision rule; they
differ in the mode filters of the bank. This example runs each of them on the same
simulated log with three conditions and compares the share of correct decisions and the
probability each gives the true condition. One short log is one sample, not a ranking: the
diagnosis benchmark (``ehafdd evaluate``) compares them over many duty cycles and seeds.
"""

# %%
import matplotlib.pyplot as plt
import numpy as np

from ehafdd.imm import diagnose
from ehafdd.plant import simulate
from ehafdd.strategies import all_strategies

scenario = {
    "scenario": {"name": "three-conditions"},
    "input": {"kind": "steps", "amplitude_rad_s": 106.81, "period_s": 1.0},
    "segment": [
        {"duration_s": 1.0, "condition": 1},
        {"duration_s": 1.5, "condition": 2},
        {"duration_s": 1.5, "condition": 5},
    ],
}
run = simulate(scenario, seed=11).to_pandas(true_state=False)
truth = run["condition"].to_numpy()

results = {}
for strategy in all_strategies():
    res = diagnose(run, strategy.name)
    results[strategy] = res
    print(f"{strategy.label:14s} accuracy {res.accuracy():.3f}  "
          f"mean probability of the true condition {res.mean_correct_probability():.3f}")  # fmt: skip

# %%
# Probability of the true condition over time
# -------------------------------------------
# Minor leakage (from 1 s) is recognised by every bank between the pump reversals; major
# friction (from 2.5 s) by none of them within its 1.5 s: the major-friction mode of the filter
# model settles slowly (see :doc:`/errata`), and the longer tests of the thesis are needed to
# separate it.
fig, (ax1, ax2) = plt.subplots(2, 1, figsize=(8, 6), gridspec_kw={"height_ratios": [2, 1]})
t = run["t"].to_numpy()
for strategy, res in results.items():
    col = np.searchsorted(res.mode_numbers, truth)
    p_true = res.smoothed_probabilities[np.arange(len(t)), col]
    ax1.plot(t, p_true, color=strategy.color, lw=1, label=strategy.label)
for edge in (1.0, 2.5):
    ax1.axvline(edge, color="k", ls=":")
ax1.set_ylabel("smoothed probability\nof the true condition")
ax1.set_xlabel("time [s]")
ax1.legend(fontsize="small", ncol=5, loc="lower center", bbox_to_anchor=(0.5, 1.0), frameon=False)
names = [s.label for s in results]
ax2.barh(names, [r.accuracy() for r in results.values()], color=[s.color for s in results])
ax2.set_xlim(0, 1)
ax2.set_xlabel("share of correct decisions")
fig.tight_layout()
plt.show()
