"""
A Monte Carlo sweep with Dask
=============================

*How small a leak can the bank see, and how much does it depend on the noise seed?*

:mod:`ehafdd.sweep` builds a grid of cases (strategy x seed x fault size x noise scale x
Markov prior), simulates and diagnoses each case as one task, and returns one row per case.
Tasks run in this process (``scheduler="serial"``), on a local Dask cluster
(``"local"``), or on a running Dask scheduler given by its address. The command line reads
the grid from a TOML file: ``ehafdd sweep --grid grid.toml --out sweep.parquet``.

This sweep is tiny (12 cases of one second each) so that it runs in seconds on two
threads; Dask is an optional dependency (``pip install 'ehafdd[dask]'``).
"""

# %%
import matplotlib.pyplot as plt

from ehafdd.sweep import SweepGrid, plot_sweep, run_sweep

grid = SweepGrid(
    strategies=("imm-ekf", "imm-svsf-vbl"),
    seeds=(0, 1),
    leak_volts=(2.5, 2.0, 1.75),
    normal_s=0.5,
    fault_s=0.5,
)
table = run_sweep(grid, scheduler="local", n_workers=2, processes=False)
print(table[["strategy", "leak_volts", "seed", "label", "fault_accuracy", "detection_delay_s"]].to_string(index=False))

# %%
# Accuracy against the leakage-valve voltage
# ------------------------------------------
# The leakage valve opens as its voltage falls (at 1.75 V the leakage is the major one of the
# nine conditions); mean over the seeds with one standard deviation.
fig = plot_sweep(table)
plt.show()
