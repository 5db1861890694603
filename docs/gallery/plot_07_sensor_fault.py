"""
A sensor fault
==============

*The pressure transducer drifts or sticks: will the monitor blame the actuator?*

A bank of nine actuator conditions always names one of them. The novelty test of
:mod:`ehafdd.novelty` checks whether the most probable mode filter still explains the
data: the window mean of its normalised innovation squared (NIS) is compared with a
threshold calibrated on fault-free development runs. Above it, the decision becomes -1,
"unknown condition", instead of the nearest mode.

Sensor faults are injected by the simulator from ``[[sensor_fault]]`` entries of a
scenario; here a 0.5 MPa bias of the differential-pressure transducer from 1.5 s on.
"""

# %%
# Calibrate the thresholds on development seeds
# ---------------------------------------------
# Nine-condition step runs on seeds 0 and 1; one threshold per mode, at a false-alarm
# probability of 0.5 % per sample.
import matplotlib.pyplot as plt

from ehafdd.imm import diagnose
from ehafdd.novelty import calibrate_on_seeds, detect_novelty
from ehafdd.plant import simulate

config = calibrate_on_seeds([0, 1], strategy="imm-ekf", false_alarm=0.005)
print("thresholds per mode:", [round(v, 1) for v in config.threshold])

# %%
# A run with a pressure-sensor bias
# ---------------------------------
scenario = {
    "scenario": {"name": "delta-p-bias"},
    "input": {"kind": "steps", "amplitude_rad_s": 106.81, "period_s": 1.0},
    "segment": [{"duration_s": 3.0, "condition": 1}],
    "sensor_fault": [{"sensor": "delta_p", "kind": "bias", "start_s": 1.5, "value": 5.0e5}],
}
run = simulate(scenario, seed=21).to_pandas(true_state=False)
d = diagnose(run, "imm-ekf", consistency=True)  # consistency=True keeps the per-mode NIS
nov = detect_novelty(d, config)
before, after = run["t"] < 1.5, run["t"] >= 1.5
print(f"unknown share before the fault {nov.unknown[before.to_numpy()].mean():.3f}, "
      f"after {nov.unknown[after.to_numpy()].mean():.3f}")  # fmt: skip
print("unknown intervals (s):", [(round(a, 3), round(b, 3)) for a, b in nov.events()])

# %%
# What the test sees
# ------------------
# The bias is flagged at once and stays flagged most of the time after it. The short flags
# before the fault fall on the first milliseconds after each pump reversal: the thresholds
# were calibrated on steady samples (from 0.3 s after each reversal), and the transients
# after a reversal fit the bank less well than that.
fig = nov.plot()
fig.set_size_inches(8, 4)
plt.show()
