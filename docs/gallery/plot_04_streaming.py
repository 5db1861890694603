"""
Streaming a growing file
========================

*My data-acquisition program appends to a CSV file while the actuator runs: can I diagnose
it as it grows?*

:func:`ehafdd.io.iter_csv_follow` tails a growing CSV file and yields chunks of complete
lines; a :class:`ehafdd.monitor.ConditionMonitor` carries the filter state from chunk to
chunk and reports every change of the decided condition as it happens. The command line
does the same with ``ehafdd monitor growing.csv --follow --strategy imm-ekf``. The result
equals the batch diagnosis of the whole file, sample for sample.
"""

# %%
# A writer appends one chunk every 50 ms in a background thread (standing in for the
# acquisition program); the reader stops after one second without new lines.
import tempfile
import threading
import time
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np

from ehafdd.imm import diagnose
from ehafdd.io import iter_csv_follow
from ehafdd.monitor import ConditionMonitor
from ehafdd.plant import simulate

scenario = {
    "scenario": {"name": "normal-then-major-leakage"},
    "input": {"kind": "steps", "amplitude_rad_s": 106.81, "period_s": 1.0},
    "segment": [{"duration_s": 1.5, "condition": 1}, {"duration_s": 1.5, "condition": 3}],
}
run = simulate(scenario, seed=5).to_pandas(true_state=False)[["t", "omega_cmd", "position_m", "delta_p_pa"]]
path = Path(tempfile.mkdtemp()) / "growing.csv"
run.iloc[:0].to_csv(path, index=False)  # the header first


def acquire() -> None:
    for lo in range(0, len(run), 2500):
        with path.open("a") as f:
            run.iloc[lo : lo + 2500].to_csv(f, header=False, index=False)
        time.sleep(0.05)


writer = threading.Thread(target=acquire)
writer.start()

# %%
# Read while it grows
# -------------------
monitor = ConditionMonitor("imm-ekf")
parts, events, sizes = [], [], []
for chunk in iter_csv_follow(path, chunk_rows=4000, poll_s=0.02, idle_timeout_s=1.0):
    new_events, frame = monitor.process(chunk)
    parts.append(frame)
    sizes.append(len(chunk))
    for e in new_events:
        print(f"t = {e.t:.3f} s: condition {e.from_condition} -> {e.to_condition} (p = {e.probability:.2f})")
    events += new_events
writer.join()
streamed = np.concatenate([p["decision"].to_numpy() for p in parts])
print(f"{len(sizes)} chunks of {min(sizes)}..{max(sizes)} samples, {streamed.size} samples in all")

# %%
# The same as the batch diagnosis
# -------------------------------
batch = diagnose(run, "imm-ekf")
print(f"same decisions as the batch diagnosis: {np.array_equal(streamed, batch.decision)}")

mu = np.concatenate([p[[f"mu_smooth_{c}" for c in (1, 3)]].to_numpy() for p in parts])
t = run["t"].to_numpy()
fig, ax = plt.subplots(figsize=(8, 3.5))
ax.plot(t, mu[:, 0], label="normal (1), streamed")
ax.plot(t, mu[:, 1], label="major leakage (3), streamed")
ax.plot(t, batch.smoothed_probabilities[:, 2], "k:", lw=1, label="major leakage, batch")
edges = np.cumsum(sizes)[:-1]
ax.vlines(t[edges], 0, 1, colors="0.85", lw=0.6, zorder=0, label="chunk boundaries")
for e in events:
    ax.axvline(e.t, color="tab:red", lw=1)
ax.set_xlabel("time [s]")
ax.set_ylabel("smoothed probability")
ax.legend(loc="center left", fontsize="small")
fig.tight_layout()
plt.show()
