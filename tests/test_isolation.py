"""Sensor-fault isolation: statistics against analytic values, calibration, naming, dropping."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest

from ehafdd.errors import ParameterError
from ehafdd.isolation import (
    TEST_NAMES,
    IsolationConfig,
    _noise_sigma,
    _stuck,
    _trailing_mean,
    calibrate_isolation,
    drop_flagged,
    isolate_sensor_faults,
)
from ehafdd.plant import RigParams, simulate


def _steps(conditions, segment_s, faults=()):
    d = {
        "input": {"kind": "steps", "amplitude_rad_s": 106.81, "period_s": 2.0 * segment_s},
        "segment": [{"duration_s": segment_s, "condition": int(c)} for c in conditions],
    }
    if faults:
        d["sensor_fault"] = list(faults)
    return d


@pytest.fixture(scope="module")
def calibrated():
    """Thresholds from one development run of the nine conditions (seed 0)."""
    dev = simulate(_steps(range(1, 10), 0.5), seed=0).to_pandas(true_state=False)
    return calibrate_isolation([dev], false_alarm=0.001)


# ------------------------------------------------------------------ statistics


def test_trailing_mean_equals_a_loop():
    rng = np.random.default_rng(1)
    x = rng.normal(size=300)
    ok = rng.random(300) > 0.2
    n = 20
    got = _trailing_mean(x, ok, n)
    for k in range(300):
        sel = ok[max(0, k - n + 1) : k + 1]
        vals = x[max(0, k - n + 1) : k + 1][sel]
        want = vals.mean() if sel.sum() >= n // 4 else np.nan
        assert got[k] == pytest.approx(want, nan_ok=True, rel=1e-12, abs=1e-12)


def test_noise_estimate_is_unbiased_for_white_noise_on_a_smooth_signal():
    """sqrt(pi/2) E|d2| / sqrt 6 = sigma for white Gaussian noise (d2 ~ N(0, 6 sigma^2))."""
    rng = np.random.default_rng(2)
    t = np.arange(200_000) * 1e-4
    sigma = 3.7e4
    x = 5e5 * np.sin(2 * np.pi * 1.0 * t) + rng.normal(scale=sigma, size=t.size)
    est = _noise_sigma(x, 200)
    assert np.nanmean(est) == pytest.approx(sigma, rel=0.01)
    # spread of the window estimate inside the floor's assumption (0.756 * 1.6 / sqrt(200))
    assert np.nanstd(est) / sigma < 0.756 * 1.6 / math.sqrt(200)


def test_stuck_counts_exact_repeats():
    x = np.array([1.0, 2.0, 2.0, 2.0, 2.0, 3.0, 3.0, np.nan, np.nan])
    np.testing.assert_array_equal(_stuck(x, 3), [False, False, False, True, True, False, False, False, False])


def test_glitch_floor_is_the_physical_acceleration_bound_plus_noise():
    cfg = IsolationConfig()
    r = RigParams()
    a_max = (r.piston_area * 1.05 * r.relief_pressure + 2e3) / r.mass
    assert cfg.a_max == pytest.approx(a_max)
    sx = math.hypot(1.15e-6, 1e-6 / math.sqrt(12))
    assert cfg.floors(1e-4)["glitch"] == pytest.approx(a_max * 1e-8 + 6 * math.sqrt(6) * sx, rel=0.01)
    assert cfg.floors(1e-4)["glitch"] < 50e-6  # a 50 um glitch is above the bound


def test_config_validation():
    with pytest.raises(ParameterError, match="did you mean 'glitch'"):
        IsolationConfig(thresholds={"glich": 1.0})
    with pytest.raises(ParameterError, match="> 0"):
        IsolationConfig(thresholds={"glitch": -1.0})
    with pytest.raises(ParameterError, match="window"):
        IsolationConfig(window=1)


# ------------------------------------------------------------------ calibration and naming


def test_calibrated_false_alarms_on_another_seed(calibrated):
    assert calibrated.source == "calibrated" and set(calibrated.thresholds) <= set(TEST_NAMES)
    test = simulate(_steps(range(1, 10), 0.5), seed=1).to_pandas(true_state=False)
    res = isolate_sensor_faults(test, calibrated)
    assert res.flagged_share < 0.005
    assert res.to_pandas().columns.tolist()[:2] == ["t", "sensor_fault"]


@pytest.mark.parametrize(
    ("fault", "truth"),
    [
        ({"sensor": "delta_p", "kind": "bias", "value": 1e5}, "delta_p"),
        ({"sensor": "delta_p", "kind": "bias", "value": -1e5}, "delta_p"),
        ({"sensor": "delta_p", "kind": "gain", "value": 1.1}, "delta_p"),
        ({"sensor": "delta_p", "kind": "stuck"}, "delta_p"),
        ({"sensor": "delta_p", "kind": "noise", "value": 3.0}, "delta_p"),
        ({"sensor": "delta_p", "kind": "dropout", "duration_s": 0.01}, "delta_p"),
        ({"sensor": "p_a", "kind": "noise", "value": 3.0}, "p_a"),
        ({"sensor": "p_b", "kind": "stuck"}, "p_b"),
        ({"sensor": "position", "kind": "glitch", "value": 5e-5}, "position"),
        ({"sensor": "position", "kind": "glitch", "value": -5e-5}, "position"),
        ({"sensor": "position", "kind": "stuck"}, "position"),
        ({"sensor": "position", "kind": "noise", "value": 3.0}, "position"),
    ],
)
def test_faults_named_within_200_ms(calibrated, fault, truth):
    onset = 0.7
    r = simulate(_steps([1], 1.2, [{**fault, "start_s": onset}]), seed=5).to_pandas(true_state=False)
    res = isolate_sensor_faults(r, calibrated)
    t = res.t
    before = t < onset - 1e-12
    assert (res.sensor_fault[before] == "").all()
    win = (t >= onset - 1e-12) & (t < onset + 0.2)
    named = res.sensor_fault[win]
    assert (named != "").any(), "not flagged within 200 ms"
    assert named[named != ""][0] == truth


def test_low_side_port_bias_named_by_the_floor_test(calibrated):
    """p_a reads 0.1 MPa low while chamber a is the low side (the command is negative)."""
    d = _steps([1], 1.2, [{"sensor": "p_a", "kind": "bias", "value": -1e5, "start_s": 0.7}])
    d["input"]["start_sign"] = -1
    r = simulate(d, seed=6).to_pandas(true_state=False)
    res = isolate_sensor_faults(r, calibrated)
    win = (res.t >= 0.7) & (res.t < 0.9)
    assert (res.sensor_fault[win] == "p_a").any()
    assert (res.sensor_fault[res.t < 0.7] == "").all()


def test_drop_flagged_replaces_delta_p_by_the_port_difference(calibrated):
    r = simulate(_steps([1], 1.0, [{"sensor": "delta_p", "kind": "bias", "value": 3e5, "start_s": 0.5}]), seed=7)
    df = r.to_pandas(true_state=False)
    res = isolate_sensor_faults(df, calibrated)
    out = drop_flagged(df, res)
    port = res.flags["p_a"].to_numpy() | res.flags["p_b"].to_numpy()
    assert port.sum() < 0.01 * len(df)
    bad = res.flags["delta_p"].to_numpy() & ~port
    assert bad.sum() > 0.9 * 5000
    np.testing.assert_array_equal(out["delta_p_pa"][bad], (df["p_a_pa"] - df["p_b_pa"])[bad])
    keep = ~res.flags["delta_p"].to_numpy() & ~port
    np.testing.assert_array_equal(out["delta_p_pa"][keep], df["delta_p_pa"][keep])
    # a flagged position becomes missing, for the filters to predict through
    g = simulate(_steps([1], 1.0, [{"sensor": "position", "kind": "glitch", "value": 1e-4, "start_s": 0.5}]), seed=7)
    gdf = g.to_pandas(true_state=False)
    gres = isolate_sensor_faults(gdf, calibrated)
    gout = drop_flagged(gdf, gres)
    assert np.isnan(gout["position_m"][gres.flags["position"].to_numpy()]).all()
    assert gres.flags["position"].sum() < 0.05 * len(gdf)


def test_diagnosis_goes_on_without_the_flagged_sensor(calibrated):
    """A +0.5 MPa delta_p bias in the normal condition reads as minor friction; with the
    reading replaced by p_a - p_b the diagnosis matches the clean run."""
    from ehafdd.imm import diagnose

    f = [{"sensor": "delta_p", "kind": "bias", "value": 5e5, "start_s": 0.3}]
    clean = simulate(_steps([1], 1.5), seed=8).to_pandas(true_state=False)
    bad = simulate(_steps([1], 1.5, f), seed=8).to_pandas(true_state=False)
    res = isolate_sensor_faults(bad, calibrated)
    fixed = drop_flagged(bad, res)
    d_clean = diagnose(clean, "imm-svsf-vbl", missing="predict")
    d_bad = diagnose(bad, "imm-svsf-vbl", missing="predict")
    d_fix = diagnose(fixed, "imm-svsf-vbl", missing="predict")
    late = np.asarray(d_clean.t) > 0.8
    agree_fix = np.mean(d_fix.decision[late] == d_clean.decision[late])
    agree_bad = np.mean(d_bad.decision[late] == d_clean.decision[late])
    assert agree_fix > 0.95 and agree_bad < 0.5


def test_needs_the_encoder_and_differential_columns():
    with pytest.raises(ParameterError, match="position_m"):
        isolate_sensor_faults(pd.DataFrame({"t": [0.0, 1e-4], "delta_p_pa": [0.0, 0.0]}))


def test_streaming_equals_batch(calibrated):
    from ehafdd.isolation import StreamingIsolation

    f = [
        {"sensor": "position", "kind": "glitch", "value": 8e-5, "start_s": 0.31},
        {"sensor": "p_b", "kind": "stuck", "start_s": 0.6, "duration_s": 0.1},
        {"sensor": "delta_p", "kind": "bias", "value": 2e5, "start_s": 0.8},
    ]
    df = simulate(_steps([1], 1.0, f), seed=9).to_pandas(true_state=False)
    batch = isolate_sensor_faults(df, calibrated)
    s = StreamingIsolation(calibrated)
    parts, lo = [], 0
    for size in (7, 300, 1, 2500, 4000, 10_000):
        if lo >= len(df):
            break
        parts.append(s.process(df.iloc[lo : lo + size]).sensor_fault)
        lo += size
    got = np.concatenate(parts)
    np.testing.assert_array_equal(got, batch.sensor_fault)
    assert set(got) == {"", "position", "p_b", "delta_p"}
