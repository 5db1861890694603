"""
Reading the probabilities plot
==============================

*The plot shows nine wiggly curves: which one do I believe, and when has the decision
changed?*

Every mode filter of the bank yields a likelihood at every sample; the IMM turns them into
mode probabilities ``mu_<i>`` that sum to one. Three things stand between those raw
probabilities and the ``decision`` column:

* a trailing moving average over 200 samples (20 ms), ``mu_smooth_<i>``, which is the
  one source of every decision, confusion matrix and accuracy;
* the decision rule: the condition with the largest smoothed probability, changed only when
  another one wins by the hysteresis margin (default 0.1);
* an optional hold time: the new condition must keep winning for that long.
"""

# %%
import matplotlib.pyplot as plt
import numpy as np

from ehafdd.imm import diagnose
from ehafdd.plant import simulate

scenario = {
    "scenario": {"name": "normal-then-minor-friction"},
    "input": {"kind": "steps", "amplitude_rad_s": 106.81, "period_s": 1.0},
    "segment": [{"duration_s": 1.5, "condition": 1}, {"duration_s": 1.5, "condition": 4}],
}
run = simulate(scenario, seed=3).to_pandas(true_state=False)
res = diagnose(run, "imm-ekf")
held = diagnose(run, "imm-ekf", hold=500)  # a change must win for 500 samples = 50 ms

# %%
# Raw and smoothed probability of the two conditions involved, and the decisions
# -----------------------------------------------------------------------------------
# The raw probabilities (thin) flick between modes at every reversal of the pump; the
# smoothed ones (thick) are what the decision reads. With a hold time, short excursions
# no longer change the decision.
t = res.t
names = dict(zip(res.mode_numbers, res.mode_names, strict=True))
fig, (ax1, ax2) = plt.subplots(2, 1, sharex=True, figsize=(8, 6))
for cond, color in ((1, "tab:blue"), (4, "tab:red")):
    j = res.mode_numbers.index(cond)
    ax1.plot(t, res.mode_probabilities[:, j], color=color, lw=0.5, alpha=0.5)
    ax1.plot(t, res.smoothed_probabilities[:, j], color=color, lw=1.8, label=f"{cond}: {names[cond]}")
ax1.set_ylabel("probability")
ax1.legend(loc="center left")
ax2.step(t, run["condition"], where="post", color="k", lw=2, label="true condition")
ax2.step(t, res.decision, where="post", color="tab:orange", label="decision (hysteresis 0.1)")
ax2.step(t, held.decision, where="post", color="tab:green", ls="--", label="decision, hold 50 ms")
ax2.set_yticks(range(1, 10))
ax2.set_ylabel("condition")
ax2.set_xlabel("time [s]")
ax2.legend(loc="upper left", fontsize="small")
fig.tight_layout()
plt.show()

# %%
# How often and how fast
# ----------------------
# Friction faults are the slow ones for this bank: a friction change alters the pressure
# needed to move the load, which the bank sees only over the next pump reversals.
for name, r in (("no hold", res), ("hold 50 ms", held)):
    changes = np.flatnonzero(np.diff(r.decision) != 0) + 1
    first = changes[(r.decision[changes] == 4) & (t[changes] >= 1.5)]
    delay = t[first[0]] - 1.5 if first.size else float("nan")
    print(f"{name:10s}: {changes.size:3d} decision changes, accuracy {r.accuracy():.3f}, "
          f"first decision 4 after the fault: {delay * 1e3:.0f} ms")  # fmt: skip
