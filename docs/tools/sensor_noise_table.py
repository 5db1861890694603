"""Print the eq. (6-8) sensor table of docs/calibration.md section 7.

Usage::

    python docs/tools/sensor_noise_table.py [SEED ...]     # default seeds 0 1 2

Simulates Test 1 on the rig simulator (unfiltered sensors) for each seed and applies eq. (6-8)
(`ehafdd.signals.measurement_noise_cov`, the sum of errata A13) on the thesis segment 1.1-1.9 s
to the position (as printed, and with its linear trend removed), the central-difference velocity,
the twice-differenced acceleration and the differential pressure.
"""

from __future__ import annotations

import sys

import numpy as np

from ehafdd.params import default_params
from ehafdd.plant import simulate
from ehafdd.reference import POSITION_NOISE_VAR_M2, R_DELTA_P_UNFILTERED, R_SEGMENT_S, R_VELOCITY_UNFILTERED
from ehafdd.signals import differentiate, measurement_noise_cov

ROWS = (
    ("position, as eq. 6-8 (ramp included)", "m^2"),
    ("position, linear trend removed", "m^2"),
    ("velocity (central differences)", "m^2/s^2"),
    ("acceleration (differences twice)", "m^2/s^4"),
    ("dP", "Pa^2"),
)


def sensor_noise(seed: int, run=None) -> list[float]:
    """The five eq. (6-8) variances of the table for one seed, in the order of ``ROWS``.

    ``run`` may be the ``SimulationResult`` of ``simulate("test1", seed=seed)`` (computed if not given).
    """
    df = (run if run is not None else simulate("test1", seed=seed)).to_pandas()
    t = df["t"].to_numpy()
    x = df["position_m"].to_numpy()
    dt = float(t[1] - t[0])
    v = differentiate(x, dt)
    a = differentiate(v, dt)
    z = np.column_stack([x, v, a, df["delta_p_pa"].to_numpy()])
    start, stop = R_SEGMENT_S
    raw = np.diag(measurement_noise_cov(z, t, start, stop))
    detrended = np.diag(measurement_noise_cov(z, t, start, stop, detrend=True))
    return [float(raw[0]), float(detrended[0]), float(raw[1]), float(raw[2]), float(raw[3])]


def markdown(seeds: list[int]) -> str:
    """The Markdown table for the given seeds."""
    thesis = [
        f"{POSITION_NOISE_VAR_M2:g} (set to resolution^2)",
        "-",
        f"{R_VELOCITY_UNFILTERED:.5g}",
        f"{default_params().filters.measurement_noise_cov['svsf_filtered'][2, 2]:.5g} (filtered only)",
        f"{R_DELTA_P_UNFILTERED:.5g}",
    ]
    values = [sensor_noise(s) for s in seeds]
    out = ["| channel | thesis | " + " | ".join(f"seed {s}" for s in seeds) + " |", "|---|---:|" + "---:|" * len(seeds)]
    for i, (name, unit) in enumerate(ROWS):
        cells = [f"{v[i]:.3e} {unit}" if j == 0 else f"{v[i]:.3e}" for j, v in enumerate(values)]
        out.append(f"| {name} | {thesis[i]} | " + " | ".join(cells) + " |")
    return "\n".join(out)


if __name__ == "__main__":
    print(markdown([int(s) for s in sys.argv[1:]] or [0, 1, 2]))
