"""
First diagnosis of a log
========================

*I have a log of my actuator (time, pump speed command, position, differential pressure):
which condition is it in?*

A log is any CSV, Parquet or MAT file with the columns ``t`` [s], ``omega_cmd`` [rad/s],
``position_m`` [m] and ``delta_p_pa`` [Pa] (or ``p_a_pa`` / ``p_b_pa``), sampled at 10 kHz.
Other column names and units are mapped on reading. Here the log is made by the rig
simulator, so that the example runs anywhere; with your own file, start at step 2.
"""

# %%
# 1. A log to work on
# -------------------
# Two seconds in the normal condition, then two seconds with major internal leakage
# (condition 3 of the nine conditions), written as CSV with the position in millimetres
# and the pressure in bar, as a data-acquisition program might.
import tempfile
from pathlib import Path

import matplotlib.pyplot as plt

from ehafdd.imm import diagnose
from ehafdd.io import read_log
from ehafdd.plant import simulate

scenario = {
    "scenario": {"name": "normal-then-major-leakage"},
    "input": {"kind": "steps", "amplitude_rad_s": 106.81, "period_s": 1.0},
    "segment": [{"duration_s": 2.0, "condition": 1}, {"duration_s": 2.0, "condition": 3}],
}
run = simulate(scenario, seed=0).to_pandas(true_state=False)
log = Path(tempfile.mkdtemp()) / "my_log.csv"
daq = run[["t", "omega_cmd", "position_m", "delta_p_pa", "condition"]].copy()  # "condition": the true label
daq["position_m"] *= 1e3  # mm
daq["delta_p_pa"] /= 1e5  # bar
daq.rename(columns={"t": "time", "position_m": "x_mm", "delta_p_pa": "dp_bar"}).to_csv(log, index=False)
print(log.read_text().splitlines()[:3])

# %%
# 2. Read and validate it
# -----------------------
# :func:`ehafdd.io.read_log` maps the columns, converts the units and checks the sample
# rate and the physical range of every channel; a problem is one :class:`ehafdd.EhafddError`
# naming the file, column and row. The command-line equivalent is
# ``--columns t=time,position_m=x_mm[mm],delta_p_pa=dp_bar[bar]``.
df = read_log(log, columns="t=time,position_m=x_mm[mm],delta_p_pa=dp_bar[bar]")
print(df.head(3))

# %%
# 3. Diagnose
# -----------
# ``diagnose`` runs a bank of nine mode filters (here IMM-SVSF with a varying boundary
# layer) and returns the probability of every condition at every sample. ``final_mode`` is
# the most frequent decision over the last 0.5 s.
res = diagnose(df, "imm-svsf-vbl")
labels = dict(zip(res.mode_numbers, res.mode_names, strict=True))
print(f"final condition: {res.final_mode} ({labels[res.final_mode]})")
print(f"decision 1.8 s into the log: {res.decision[int(1.8 * 10_000)]}, at 3.8 s: {res.decision[int(3.8 * 10_000)]}")

# %%
# 4. Look at it
# -------------
# One panel per condition; the shading is the true condition, which this log carries in
# its ``condition`` column because it was simulated. A log of your own needs no such column;
# when it has one, the plot shades it and the summary scores the decisions against it.
res.plot()
plt.gcf().set_size_inches(8, 9)
plt.show()
