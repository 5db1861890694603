"""
Test 3 and fault severity
=========================

*The bank says "major leakage": how large is the leakage, and is it growing?*

The nine conditions name a fault; the severity estimator sizes it. It fits the leakage flow
and friction force that the measured pressures and velocity imply (eqs. 5-10 and 6-4) and
reports the leakage as a percentage: ``leakage_pct`` (the velocity lost to the leak at the
current speed) and ``leakage_pct_ref`` (the same at the reference speed of 94.25 rad/s).

Test 3 of the thesis closes the leakage valve in 13 steps from 10 V to 1.65 V. Its table of
leakage percentages is withheld in the thesis, so the estimate is compared here with the
percentage computed from the velocity each level leaves (what a user with an encoder would
compute by hand). The command line runs the same with ``ehafdd severity test3 --seed 0``.
"""

# %%
import matplotlib.pyplot as plt

from ehafdd.degradation import severity_test3

result = severity_test3(seed=0)
table = result.table
print(
    table[["leak_volts", "velocity_mm_s", "velocity_pct", "estimated_pct", "difference_pct"]]
    .round(2)
    .to_string(index=False)
)

# %%
# Estimated against velocity-based leakage per valve level
# --------------------------------------------------------
ax = result.plot()
ax.figure.set_size_inches(8, 4.5)

# %%
# The estimate sample by sample
# -----------------------------
# The per-sample estimates are in ``result.severity``; their ``to_pandas()`` gives the
# columns that ``diagnose --severity`` adds to its table.
sev = result.severity.to_pandas()
fig, ax = plt.subplots(figsize=(8, 3))
ax.plot(sev["t"], sev["leakage_pct"], lw=0.6, label="leakage_pct")
ax.plot(sev["t"], sev["leakage_pct_ref"], lw=0.6, label="leakage_pct_ref (94.25 rad/s)")
ax.set_xlabel("time [s]")
ax.set_ylabel("leakage [%]")
ax.legend()
fig.tight_layout()
plt.show()
