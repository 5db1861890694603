"""Fixtures of the filter tests: lumped-plant data generated from eq. (6-4) with seeded noise."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from ehafdd.model import simulate_lumped
from ehafdd.params import EHAParams


def lumped_run(p: EHAParams, seconds: float, seed: int = 0, switch_s: float = 1.0, amplitude: float = 106.81):
    """Test-1-like run of the filter model: +-amplitude steps reversing every second, conditions
    1..9 switching every ``switch_s`` (Table 6-5), 1 um position quantisation, dP noise with the
    unfiltered R of Section 6."""
    T = p.actuator.sample_time
    n = int(round(seconds / T))
    t = np.arange(n) * T
    sec = np.floor(t + 1e-9).astype(int)
    omega = np.where(sec % 2 == 0, amplitude, -amplitude)
    cond = np.minimum(np.floor(t / switch_s + 1e-9).astype(int), 8) + 1
    x = simulate_lumped(omega, p.mode_array()[cond - 1], p.actuator)
    rng = np.random.default_rng(seed)
    r_dp = p.filters.measurement_cov("ekf", False)[1, 1]
    return pd.DataFrame(
        {
            "t": t,
            "omega_cmd": omega,
            "position_m": np.round(x[:, 0] / 1e-6) * 1e-6,
            "delta_p_pa": x[:, 3] + rng.normal(0.0, np.sqrt(r_dp), n),
            "condition": cond,
        }
    ), x


@pytest.fixture(scope="session")
def short_run(params):
    """0.3 s of Test-1-like data switching condition every 0.05 s (conditions 1..6)."""
    return lumped_run(params, 0.3, seed=1, switch_s=0.05)


@pytest.fixture(scope="session")
def orifice_params():
    """The packaged plant-identified bank with the laminar + orifice leakage law."""
    import tomllib
    from importlib import resources

    from ehafdd.params import params_from_dict

    text = resources.files("ehafdd").joinpath("data/plant_identified_orifice.toml").read_text(encoding="utf-8")
    return params_from_dict(tomllib.loads(text), "plant_identified_orifice.toml")


@pytest.fixture(scope="session")
def orifice_short_run(orifice_params):
    """0.3 s of Test-1-like data of the orifice-law model, condition switching every 0.05 s."""
    return lumped_run(orifice_params, 0.3, seed=1, switch_s=0.05)
