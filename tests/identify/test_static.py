"""Static fits on lumped-plant data generated with known coefficients (Sections 5.2.1, 5.2.2, 5.3.2)."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from scipy import signal, stats

from ehafdd.identify.experiments import (
    dead_zone_scenarios,
    friction_scenarios,
    leakage_scenarios,
    run_scenarios,
    steady_gain_scenarios,
)
from ehafdd.identify.runs import RAD_S_PER_VOLT, steady_windows
from ehafdd.identify.static import STEADY_GAIN_VOLTS, dead_zone, fit_friction, fit_leakage, steady_gain
from ehafdd.model import steady_state


@pytest.mark.parametrize("level", ["normal", "minor", "major"])
def test_leakage_fit_recovers_table_6_2(params, level):
    lv = params.leakage[level]
    runs = run_scenarios(leakage_scenarios(params, lv.valve_volts), params, "lumped", seed=3)
    pts = steady_windows(runs[0], settle_s=1.5)
    fit = fit_leakage(pts, params.actuator, level)
    # generated with Lt, QL0 of the parameter file; sensor noise (1 um, 52 kPa) only
    assert fit.coefficient == pytest.approx(lv.coefficient, rel=0.02)
    assert fit.offset == pytest.approx(lv.offset, rel=0.02)
    assert fit.r2 > 0.99


@pytest.mark.parametrize("level", ["normal", "minor", "major"])
def test_friction_fit_recovers_table_6_3(params, level):
    fr = params.friction[level]
    runs = run_scenarios(friction_scenarios(params, fr.valve_volts, segment_s=2.5), params, "lumped", seed=4)
    pts = pd.concat([steady_windows(r, settle_s=1.5) for r in runs], ignore_index=True)
    fit = fit_friction(pts, params.actuator, level)
    # the coefficients are fitted from 10 noisy points; Coulomb a3 and a1 are the well-determined ones
    assert fit.a1 == pytest.approx(fr.a1, rel=0.05)
    assert fit.a3 == pytest.approx(fr.a3, rel=0.02)
    assert fit.a2 == pytest.approx(fr.a2, abs=0.05 * abs(fr.a2) + 150.0)


def test_minor_friction_stick_slip_point_is_not_steady(params):
    # a2 < 0: at 15.58 rad/s the lumped model limit-cycles; the point must be rejected
    fr = params.friction["minor"]
    runs = run_scenarios(friction_scenarios(params, fr.valve_volts, speeds=(15.58, 57.1)), params, "lumped")
    flags = [bool(steady_windows(r, settle_s=1.5)["steady"].iloc[0]) for r in runs]
    assert flags == [False, True]


def test_steady_points_match_closed_form(params):
    cond = params.condition(5)
    runs = run_scenarios(
        friction_scenarios(params, cond.friction.valve_volts, speeds=(40.0, 100.0), segment_s=4.0),
        params,
        "lumped",
        lumped_noise=False,
    )
    for r, w in zip(runs, (40.0, 100.0), strict=True):
        p = steady_windows(r, settle_s=3.0).iloc[0]
        ss = steady_state(w, cond, params.actuator)
        assert p["velocity_m_s"] == pytest.approx(ss.velocity_m_s, rel=1e-3)
        assert p["delta_p_pa"] == pytest.approx(ss.delta_p_pa, rel=1e-3)


@pytest.mark.parametrize("number", [1, 3, 5])
def test_steady_gain_matches_closed_form_line(params, number):
    cond = params.condition(number)
    # major friction has a slow mode (docs/model.md): 4 s segments, last 1 s averaged
    runs = run_scenarios(steady_gain_scenarios(params, number, segment_s=4.0), params, "lumped", seed=1)
    pts = pd.concat([steady_windows(r, settle_s=3.0) for r in runs], ignore_index=True)
    res = steady_gain(pts, region_v=(3.0, 9.0))
    # independent: closed-form steady velocity of eq. 6-4 at the same inputs, same line fit
    V = np.array([v for v in STEADY_GAIN_VOLTS if v >= 3.0])
    vs = [steady_state(v * RAD_S_PER_VOLT, cond, params.actuator).velocity_m_s for v in V]
    ref = stats.linregress(V, vs)
    assert res.gain_m_s_per_v == pytest.approx(ref.slope, rel=0.01)
    assert res.offset_v == pytest.approx(-ref.intercept / ref.slope, abs=0.05)


def test_steady_gain_normal_is_dp_over_a(params):
    # small-leakage limit: v = Dp omega / A, i.e. gain = Dp * 31.416 / A
    runs = run_scenarios(steady_gain_scenarios(params, 1), params, "lumped", seed=1)
    pts = pd.concat([steady_windows(r, settle_s=1.0) for r in runs], ignore_index=True)
    res = steady_gain(pts)
    a = params.actuator
    assert res.gain_m_s_per_v == pytest.approx(a.pump_displacement * RAD_S_PER_VOLT / a.piston_area, rel=0.03)
    assert res.linear_region_v[1] == pytest.approx(9.0)


def _deadzone_run(u0_v: float, gain: float, seed: int, lag_hz: float | None = None) -> pd.DataFrame:
    """Synthetic plant: velocity = gain * deadzone(V, u0), optionally through a first-order lag."""
    dt = 1e-4
    t = np.arange(0, 4.5, dt)
    V = 124.6 * np.sin(2 * np.pi * 0.5 * t) / RAD_S_PER_VOLT
    dz = np.sign(V) * np.maximum(np.abs(V) - u0_v, 0.0)
    v = gain * dz
    if lag_hz is not None:
        b, a = signal.butter(1, lag_hz, fs=1 / dt)
        v = signal.lfilter(b, a, v)
    x = np.cumsum(v) * dt + np.random.default_rng(seed).normal(0, 2e-7, t.size)
    return pd.DataFrame({"t": t, "omega_cmd": V * RAD_S_PER_VOLT, "position_m": x, "delta_p_pa": 0.0 * t})


def test_dead_zone_recovers_synthetic_width():
    u0, g, tol = 0.6, 0.011, 5e-4
    res = dead_zone([_deadzone_run(u0, g, s) for s in range(4)], velocity_tol_m_s=tol)
    # width = 2 u0 plus the threshold's widening 2 tol / g
    assert res.dead_zone_v == pytest.approx(2 * u0 + 2 * tol / g, abs=0.03)
    assert res.dead_zone_std_v < 0.02


def test_dead_zone_with_lag_stays_close():
    # a 20 Hz lag delays entry and exit differently: the apparent width shrinks by a few %
    u0, g, tol = 0.6, 0.011, 5e-4
    res = dead_zone([_deadzone_run(u0, g, 0, lag_hz=20.0)], velocity_tol_m_s=tol)
    assert res.dead_zone_v == pytest.approx(2 * u0 + 2 * tol / g, rel=0.1)


def test_dead_zone_lumped_normal_between_static_bounds(params):
    c = params.condition(1)
    a = params.actuator
    runs = run_scenarios(dead_zone_scenarios(params, 1) * 2, params, "lumped", seed=0)
    res = dead_zone(runs, velocity_tol_m_s=5e-4)
    k = a.pump_displacement * RAD_S_PER_VOLT
    lo = 2 * c.leakage.offset / k  # leakage offset alone holds the piston
    hi = 2 * (c.leakage.offset + c.leakage.coefficient * c.friction.a3 / a.piston_area) / k + 2 * 5e-4 / 0.0113
    assert lo < res.dead_zone_v < hi
