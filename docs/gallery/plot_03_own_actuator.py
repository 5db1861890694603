"""
Your own actuator, end to end
=============================

*My actuator is not the one of the thesis: how do I get a parameter file for it and
diagnose it?*

One parameter set describes an actuator for the filters and for the simulator. The path is:
describe what you know (geometry, bulk modulus), identify the leakage and friction
coefficients from steady runs (Chapter 5 procedures), save the parameter file, then
diagnose with it (``ehafdd diagnose LOG --params my_actuator.toml`` on the command line).
Here the "actuator" is simulated on the lumped filter model, whose truth is known, so the
identified values can be checked.
"""

# %%
# 1. Describe the actuator
# ------------------------
import tempfile
from pathlib import Path

import matplotlib.pyplot as plt

from ehafdd.identify import identify_friction, identify_leakage, save_params
from ehafdd.imm import diagnose
from ehafdd.params import default_params, load_params
from ehafdd.plant import simulate

thesis = default_params()
mine = thesis.replace(
    name="my actuator",
    actuator=thesis.actuator.replace(piston_area=1.8e-3, chamber_volume=1.25e-3, mass=9.5, bulk_modulus=2.6e8),
)
mine = mine.with_leakage("minor", coefficient=3.1e-11, offset=1.2e-5)
mine = mine.with_leakage("major", coefficient=7.4e-11, offset=1.7e-5)
mine = mine.with_friction("major", a1=5.2e6, a2=2.1e4, a3=620.0)

# %%
# 2. Identify leakage and friction
# --------------------------------
# Each procedure designs its experiment (constant pump speeds per valve setting), simulates
# or reads it (``runs=[...]`` takes your own logs), and fits: a straight line of leakage
# flow against pressure (eq. 5-10), a parabola of friction force against velocity
# (eq. 5-13).
leak = identify_leakage(mine, plant="lumped", seed=2)
fric = identify_friction(mine, plant="lumped", seed=3)
for name, f in leak.fits.items():
    print(f"leakage {name:6s} Lt {f.coefficient:.4g} (true {mine.leakage[name].coefficient:.4g})")
for name, f in fric.fits.items():
    print(
        f"friction {name:6s} a1 {f.a1:.4g} (true {mine.friction[name].a1:.4g}), a3 {f.a3:.4g} (true {mine.friction[name].a3:.4g})"
    )

fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(10, 4))
leak.plot(ax=ax1)
fric.plot(ax=ax2)
fig.tight_layout()

# %%
# 3. Save the parameter file and load it back
# -------------------------------------------
# ``apply`` puts the fits into a parameter set; a fitted value outside its physical range is
# refused, never clamped. The file is TOML in the layout of the packaged thesis parameters.
identified = fric.apply(leak.apply(mine.replace(name="my actuator, identified")))
path = save_params(identified, Path(tempfile.mkdtemp()) / "my_actuator.toml")
loaded = load_params(path)
print(path.read_text().splitlines()[0:6])

# %%
# 4. Diagnose a run of this actuator with its own parameters
# ----------------------------------------------------------
scenario = {
    "scenario": {"name": "normal-then-major-leakage"},
    "input": {"kind": "steps", "amplitude_rad_s": 106.81, "period_s": 1.0},
    "segment": [{"duration_s": 1.5, "condition": 1}, {"duration_s": 1.5, "condition": 3}],
}
run = simulate(scenario, plant="lumped", params=mine, seed=4).to_pandas(true_state=False)
res = diagnose(run, "imm-ekf", params=loaded)
print(f"accuracy {res.accuracy():.3f}, final condition {res.final_mode}")
ax = res.plot(ax=plt.figure(figsize=(8, 3)).gca())
ax.set_title("IMM-EKF with the identified parameter file")
plt.show()
