"""ETFE and bandwidth (Section 5.3.2.3) against known transfer functions."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from scipy import signal

from ehafdd.identify.frequency import bandwidth_hz, etfe, frequency_response, linearity
from ehafdd.identify.runs import RAD_S_PER_VOLT


@pytest.mark.parametrize("fc", [19.0, 40.0])
def test_etfe_of_butterworth_matches_its_bandwidth(rng, fc):
    fs = 1000.0
    sys = signal.dlti(*signal.butter(2, fc, fs=fs), dt=1 / fs)  # -3 dB at fc by design
    u = rng.normal(size=120_000)
    _, y = signal.dlsim(sys, u)
    y = y.ravel() + 0.01 * rng.normal(size=u.size)
    G = etfe(u, y, fs, nperseg=2048)
    assert G.bandwidth_hz() == pytest.approx(fc, rel=0.03)
    w, h = signal.freqz(sys.num, sys.den, worN=G.freq_hz, fs=fs)
    band = (G.freq_hz > 0.5) & (G.freq_hz < 2 * fc)
    np.testing.assert_allclose(G.magnitude_db[band], 20 * np.log10(np.abs(h[band])), atol=0.5)


def test_bandwidth_of_analytic_first_order():
    f = np.linspace(0.1, 200, 4000)
    mag = 3.0 / np.sqrt(1 + (f / 25.0) ** 2)
    assert bandwidth_hz(f, mag, (0.1, 1.0)) == pytest.approx(25.0, rel=0.01)


def _run(u_v, y, dt=1e-4):
    t = np.arange(u_v.size) * dt
    return pd.DataFrame({"t": t, "omega_cmd": u_v * RAD_S_PER_VOLT, "velocity_m_s": y, "position_m": 0 * t})


def test_frequency_response_decimates_and_recovers_gain(rng):
    dt = 1e-4
    b, a = signal.butter(1, 20.0, fs=1 / dt)
    u = 5 + np.repeat(rng.choice([-2.0, 2.0], 20_000), 10)  # 1 ms bits, 20 s
    y = 0.011 * signal.lfilter(b, a, u - 5.0)
    G = frequency_response(_run(u, y), fs_hz=1000.0)
    assert G.low_frequency_gain() == pytest.approx(0.011, rel=0.03)
    assert G.bandwidth_hz() == pytest.approx(20.0, rel=0.05)


def test_linearity_flags_a_saturating_system(rng):
    dt = 1e-4
    b, a = signal.butter(2, 20.0, fs=1 / dt)
    t = np.arange(0, 20, dt)
    chirp = signal.chirp(t, 0.1, t[-1], 60.0)
    lin, sat = {}, {}
    for amp in (1.0, 3.0):
        u = 5 + amp * chirp
        lin[f"{amp}"] = _run(u, 0.01 * signal.lfilter(b, a, u - 5))
        # velocity saturation at 15 mm/s: the larger amplitude is clipped
        sat[f"{amp}"] = _run(u, np.clip(0.01 * signal.lfilter(b, a, u - 5), -0.015, 0.015))
    assert linearity(lin).linear
    assert not linearity(sat).linear


@pytest.mark.parametrize("number", [1, 2])
def test_lumped_etfe_matches_linearised_model_bandwidth(params, number):
    """ETFE of the lumped plant vs the analytic linearisation of eq. (6-4) about 5 V.

    Linearising the x3 row about the steady velocity v gives
    v'' + c v' + k v = (A beta / (M V0)) Dp omega with
    c = a2/M + beta Lt/V0 + 2 a1 |v|/M and k = ((A^2 + a2 Lt) + 2 Lt a1 |v|) beta / (M V0).
    """
    from ehafdd.identify.experiments import chirp_scenarios, run_scenarios
    from ehafdd.model import steady_state

    a = params.actuator
    c = params.condition(number)
    run = run_scenarios(chirp_scenarios(params, number, 5.0, 0.3, duration_s=40), params, "lumped", lumped_noise=False)[
        0
    ]
    bw = frequency_response(run).bandwidth_hz()
    v = steady_state(5.0 * RAD_S_PER_VOLT, c, a).velocity_m_s
    f, Lt, b = c.friction, c.leakage.coefficient, a.bulk_modulus
    M, V0, A = a.mass, a.chamber_volume, a.piston_area
    cc = f.a2 / M + b * Lt / V0 + 2 * f.a1 * abs(v) / M
    k = (A * A + f.a2 * Lt + 2 * Lt * f.a1 * abs(v)) * b / (M * V0)
    w, h = signal.freqs([k], [1.0, cc, k], worN=2 * np.pi * np.logspace(-1, 3, 20000))
    ref = w[np.argmax(np.abs(h) < np.abs(h[0]) / np.sqrt(2))] / (2 * np.pi)
    assert bw == pytest.approx(ref, rel=0.06)
