"""Filter measurements from a run: eqs. (6-6)/(6-7), batch and causal."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from scipy import signal

from ehafdd.errors import DataError
from ehafdd.measurements import DEFAULT_CUTOFF_HZ, CausalMeasurements, build_measurements, measurements_from_run


def _sine_run(rng, n=20000, noise=True):
    t = np.arange(n) * 1e-4
    x = 0.01 * np.sin(2 * np.pi * 2.0 * t)
    dp = 1e6 * np.cos(2 * np.pi * 2.0 * t)
    if noise:
        x = np.round((x + rng.normal(0, 2e-7, n)) / 1e-6) * 1e-6
        dp = dp + rng.normal(0, 5e4, n)
    return pd.DataFrame({"t": t, "omega_cmd": 50 * np.sin(2 * np.pi * 2.0 * t), "position_m": x, "delta_p_pa": dp})


def test_channels_unfiltered(rng):
    run = _sine_run(rng)
    m = measurements_from_run(run)
    x = run["position_m"].to_numpy()
    np.testing.assert_array_equal(m.z_ekf[:, 0], x)
    np.testing.assert_array_equal(m.z_ekf[:, 1], run["delta_p_pa"].to_numpy())
    np.testing.assert_allclose(m.z_svsf[:, 1], np.gradient(x, 1e-4, edge_order=2))
    # the acceleration channel is the filtered one in both modes (thesis Section 6.1)
    mf = measurements_from_run(run, filtered=True)
    np.testing.assert_array_equal(m.z_svsf[:, 2], mf.z_svsf[:, 2])
    t = run["t"].to_numpy()
    a_true = -0.01 * (2 * np.pi * 2.0) ** 2 * np.sin(2 * np.pi * 2.0 * t)
    inner = slice(2000, -2000)
    assert np.sqrt(np.mean((m.z_svsf[inner, 2] - a_true[inner]) ** 2)) < 0.05 * np.abs(a_true).max()


def test_filtered_channels_reduce_noise(rng):
    run = _sine_run(rng)
    clean = _sine_run(rng, noise=False)
    m = measurements_from_run(run, filtered=True)
    inner = slice(2000, -2000)
    err_raw = run["delta_p_pa"].to_numpy() - clean["delta_p_pa"].to_numpy()
    err_f = m.z_ekf[:, 1] - clean["delta_p_pa"].to_numpy()
    assert np.std(err_f[inner]) < 0.2 * np.std(err_raw[inner])
    v_true = np.gradient(clean["position_m"].to_numpy(), 1e-4)
    assert np.std((m.z_svsf[:, 1] - v_true)[inner]) < 0.02 * np.std(
        (measurements_from_run(run).z_svsf[:, 1] - v_true)[inner]
    )
    sos = signal.butter(12, DEFAULT_CUTOFF_HZ, fs=1e4, output="sos")
    np.testing.assert_allclose(m.z_ekf[:, 1], signal.sosfiltfilt(sos, run["delta_p_pa"].to_numpy()))


@pytest.mark.parametrize("filtered", [False, True])
def test_causal_chunks_equal_causal_batch(rng, filtered):
    run = _sine_run(rng, n=5000)
    args = (run["omega_cmd"].to_numpy(), run["position_m"].to_numpy(), run["delta_p_pa"].to_numpy())
    one = CausalMeasurements(1e-4, filtered).process(*args)
    cm = CausalMeasurements(1e-4, filtered)
    parts = [cm.process(*(a[i : i + 613] for a in args)) for i in range(0, 5000, 613)]
    np.testing.assert_allclose(np.concatenate([p.z_svsf for p in parts]), one.z_svsf, rtol=1e-13, atol=1e-18)
    np.testing.assert_allclose(np.concatenate([p.z_ekf for p in parts]), one.z_ekf, rtol=1e-13, atol=1e-18)
    x = run["position_m"].to_numpy()
    if not filtered:
        np.testing.assert_allclose(one.z_svsf[1:, 1], np.diff(x) / 1e-4)  # backward difference
    else:
        sos = signal.butter(12, DEFAULT_CUTOFF_HZ, fs=1e4, output="sos")
        ref = signal.sosfilt(sos, x, zi=signal.sosfilt_zi(sos) * x[0])[0]
        np.testing.assert_allclose(one.z_ekf[:, 0], ref, rtol=1e-12, atol=1e-15)


def test_bad_runs(rng):
    run = _sine_run(rng, n=200, noise=False)
    with pytest.raises(DataError, match="delta_p_pa"):
        measurements_from_run(run.drop(columns="delta_p_pa"))
    bad = run.copy()
    bad.loc[17, "position_m"] = np.nan
    with pytest.raises(DataError, match="row 17"):
        measurements_from_run(bad)
    bad = run.copy()
    bad.loc[50, "t"] = bad.loc[49, "t"]
    with pytest.raises(DataError, match="increasing"):
        measurements_from_run(bad)
    with pytest.raises(DataError, match="sample period"):
        measurements_from_run(run, sample_time=1e-3)
    with pytest.raises(DataError, match="too short"):
        measurements_from_run(run.iloc[:20])


def test_build_measurements_shapes():
    t = np.arange(1000) * 1e-4
    m = build_measurements(t, np.zeros(1000), np.zeros(1000), np.zeros(1000), filtered=True, cutoff_hz=100.0)
    assert m.z_ekf.shape == (1000, 2) and m.z_svsf.shape == (1000, 4) and m.cutoff_hz == 100.0
    assert list(m.to_pandas().columns) == ["t", "omega", "position_m", "velocity_m_s", "acceleration_m_s2",
                                           "delta_p_pa"]  # fmt: skip
