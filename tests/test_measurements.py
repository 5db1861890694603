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


# --------------------------------------------------------------------------- missing samples


def _expected_nan_batch(n, gaps):
    """NaN pattern of central differences (np.gradient, edge_order=2) of a signal with NaN at ``gaps``."""
    v = np.zeros(n, bool)
    for m in gaps:
        for k in (m - 1, m + 1):
            if 0 < k < n - 1:
                v[k] = True
        if m <= 2:
            v[0] = True  # one-sided 3-point stencil at the start
        if m >= n - 3:
            v[n - 1] = True
    a = np.zeros(n, bool)
    for m in np.flatnonzero(v):
        for k in (m - 1, m + 1):
            if 0 < k < n - 1:
                a[k] = True
        if m <= 2:
            a[0] = True
        if m >= n - 3:
            a[n - 1] = True
    return v, a


@pytest.mark.parametrize("filtered", [False, True])
def test_missing_samples_batch_rule(rng, filtered):
    run = _sine_run(rng)
    n = len(run)
    gaps_x = [5000, 5001, 12000]
    gaps_p = [8000]
    holed = run.copy()
    holed.loc[gaps_x, "position_m"] = np.nan
    holed.loc[gaps_p, "delta_p_pa"] = np.nan
    with pytest.raises(DataError, match="position_m"):
        measurements_from_run(holed, filtered=filtered)
    m = measurements_from_run(holed, filtered=filtered, missing="predict")
    ref = measurements_from_run(run, filtered=filtered)
    v_nan, a_nan = _expected_nan_batch(n, gaps_x)
    xm = np.zeros(n, bool)
    xm[gaps_x] = True
    pm = np.zeros(n, bool)
    pm[gaps_p] = True
    np.testing.assert_array_equal(np.isnan(m.z_svsf[:, 0]), xm)
    np.testing.assert_array_equal(np.isnan(m.z_svsf[:, 1]), v_nan)
    np.testing.assert_array_equal(np.isnan(m.z_svsf[:, 2]), a_nan)  # acceleration of the filtered position
    np.testing.assert_array_equal(np.isnan(m.z_svsf[:, 3]), pm)  # a dP gap touches no position channel
    np.testing.assert_array_equal(np.isnan(m.z_ekf), np.isnan(m.z_svsf[:, [0, 3]]))
    # samples outside the operators' reach are untouched: exactly for raw channels, and to
    # 1e-9 of the channel range beyond 2000 samples (the Butterworth's impulse response)
    ok = ~np.isnan(m.z_svsf)
    if not filtered:
        np.testing.assert_array_equal(m.z_svsf[ok[:, 0], 0], ref.z_svsf[ok[:, 0], 0])
        np.testing.assert_array_equal(m.z_svsf[ok[:, 1], 1], ref.z_svsf[ok[:, 1], 1])
        np.testing.assert_array_equal(m.z_svsf[ok[:, 3], 3], ref.z_svsf[ok[:, 3], 3])
    far = np.ones(n, bool)
    for g in gaps_x + gaps_p:
        far[max(g - 2000, 0) : g + 2000] = False
    scale = np.ptp(ref.z_svsf, axis=0)
    assert np.all(np.abs(m.z_svsf[far] - ref.z_svsf[far]) <= 1e-9 * scale)
    # near a gap the filled signal stays close to the real one (the gap is 2 samples)
    near = ok.all(axis=1)
    assert np.all(np.abs(m.z_svsf[near, 0] - ref.z_svsf[near, 0]) < 2e-6)


@pytest.mark.parametrize("filtered", [False, True])
def test_missing_samples_causal_chunks_equal_batch_and_stencil(rng, filtered):
    run = _sine_run(rng, n=4000)
    x = run["position_m"].to_numpy().copy()
    dp = run["delta_p_pa"].to_numpy().copy()
    om = run["omega_cmd"].to_numpy()
    x[[0, 1000, 1001, 2999, 3000]] = np.nan
    dp[[500, 3999]] = np.nan
    one = CausalMeasurements(1e-4, filtered).process(om, x, dp)
    cm = CausalMeasurements(1e-4, filtered)
    edges = [0, 1, 7, 1000, 1001, 1002, 2999, 3000, 3500, 4000]
    parts = [cm.process(om[a:b], x[a:b], dp[a:b]) for a, b in zip(edges[:-1], edges[1:], strict=True)]
    np.testing.assert_array_equal(np.concatenate([p.z_svsf for p in parts]), one.z_svsf)
    xm = np.isnan(x)
    v = xm | np.concatenate([[False], xm[:-1]])  # backward differences: k and k+1
    a = v | np.concatenate([[False], v[:-1]])
    np.testing.assert_array_equal(np.isnan(one.z_svsf[:, 0]), xm)
    np.testing.assert_array_equal(np.isnan(one.z_svsf[:, 1]), v)
    np.testing.assert_array_equal(np.isnan(one.z_svsf[:, 2]), a)
    np.testing.assert_array_equal(np.isnan(one.z_svsf[:, 3]), np.isnan(dp))
    # a position gap does not touch dP (before its own first gap dP equals the complete run's)
    full = CausalMeasurements(1e-4, filtered).process(om, run["position_m"].to_numpy(), run["delta_p_pa"].to_numpy())
    np.testing.assert_array_equal(one.z_svsf[:500, 3], full.z_svsf[:500, 3])
    if not filtered:
        ok = ~v
        np.testing.assert_array_equal(one.z_svsf[ok, :2], full.z_svsf[ok, :2])


def test_missing_all_nan_channel_rejected(rng):
    run = _sine_run(rng, n=200)
    run["delta_p_pa"] = np.nan
    with pytest.raises(DataError, match="delta_p_pa"):
        measurements_from_run(run, missing="predict")
    run = _sine_run(rng, n=200)
    run.loc[3, "position_m"] = np.inf
    with pytest.raises(DataError, match="NaN or inf"):
        measurements_from_run(run, missing="predict")


def test_check_run_uses_the_stroke_of_the_given_actuator():
    """The position limit follows the actuator passed in (its ``[rig] stroke``), not the thesis rig's."""
    import dataclasses

    import pandas as pd
    import pytest

    from ehafdd.errors import DataError
    from ehafdd.measurements import check_run
    from ehafdd.params import default_params

    t = np.arange(20) * 1e-4
    run = pd.DataFrame({"t": t, "omega_cmd": np.zeros(20), "position_m": np.full(20, 0.6), "delta_p_pa": np.zeros(20)})
    check_run(run, 1e-4)  # thesis actuator: +-0.68 m
    short = dataclasses.replace(default_params(), rig={"stroke": 1.0})  # +-0.505 m
    with pytest.raises(DataError, match="stroke"):
        check_run(run, 1e-4, params=short)


def _check_outcome(fn, run, sample_time, missing, params=None):
    try:
        return "ok", fn(run, sample_time, missing, params)
    except DataError as exc:
        return "error", str(exc)


_hyp = pytest.importorskip("hypothesis")


@_hyp.settings(max_examples=150, deadline=None)
@_hyp.given(
    n=_hyp.strategies.integers(2, 40),
    jitter=_hyp.strategies.sampled_from([0.0, 1e-9, 0.05, 0.12, 0.13, 0.2, 0.26, 0.6, -1.2]),
    rate=_hyp.strategies.sampled_from([1.0, 1.004, 0.996, 1.006, 1.02, 0.98]),
    bad_col=_hyp.strategies.sampled_from(["", "t", "omega_cmd", "position_m", "delta_p_pa"]),
    bad_val=_hyp.strategies.sampled_from([np.nan, np.inf, -np.inf, 1e3, 2.0, 1e9]),
    bad_row=_hyp.strategies.integers(0, 39),
    all_nan=_hyp.strategies.booleans(),
    missing=_hyp.strategies.sampled_from(["error", "predict"]),
    sample_time=_hyp.strategies.sampled_from([1e-4, None]),
)
def test_check_run_fast_path_agrees_with_the_numpy_checks(
    n, jitter, rate, bad_col, bad_val, bad_row, all_nan, missing, sample_time
):
    """check_run's one-pass acceptance never changes an outcome: the same arrays, or the same error."""
    from ehafdd import measurements as M

    rng = np.random.default_rng(n)
    dt = 1e-4 * rate
    steps = np.full(n - 1, dt)
    if n > 2:
        steps[(n - 1) // 2] *= 1.0 + jitter  # one irregular step (the median stays dt)
    t = np.concatenate([[0.5], 0.5 + np.cumsum(steps)])
    run = pd.DataFrame({"t": t, "omega_cmd": rng.uniform(-100, 100, n), "position_m": rng.uniform(-0.1, 0.1, n),
                        "delta_p_pa": rng.uniform(-1e6, 1e6, n)})  # fmt: skip
    if bad_col:
        run.loc[bad_row % n, bad_col] = bad_val
        if all_nan and bad_col in ("position_m", "delta_p_pa"):
            run[bad_col] = np.nan
    fast = _check_outcome(M.check_run, run, sample_time, missing)
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(M, "_accept_run", lambda *a: None)
        ref = _check_outcome(M.check_run, run, sample_time, missing)
    assert fast[0] == ref[0]
    if fast[0] == "error":
        assert fast[1] == ref[1]
    else:
        for a, b in zip(fast[1], ref[1], strict=True):
            np.testing.assert_array_equal(a, b)


def test_check_run_fast_path_accepts_a_regular_run(rng):
    """The one-pass acceptance takes a regular run (so the agreement test above exercises it)."""
    from ehafdd.measurements import _accept_run

    run = _sine_run(rng, n=500)
    got = _accept_run(run, 1e-4, "error", None)
    assert got is not None and len(got) == 4
    run.loc[7, "position_m"] = np.nan
    assert _accept_run(run, 1e-4, "error", None) is None
    assert _accept_run(run, 1e-4, "predict", None) is not None


@pytest.mark.parametrize("filtered", [False, True])
@pytest.mark.parametrize(
    "channels",
    [None, ("position_m", "delta_p_pa"), ("position_m", "velocity_m_s", "delta_p_pa"),
     ("position_m", "velocity_m_s", "acceleration_m_s2", "delta_p_pa")],
)  # fmt: skip
def test_causal_fast_pass_equals_the_numpy_path(rng, filtered, channels):
    """The compiled pass over chunks without missing samples gives the NumPy path's bits, state carried."""
    from ehafdd import measurements as M

    run = _sine_run(rng, n=6000)
    x = run["position_m"].to_numpy().copy()
    x[2500:2510] = np.nan  # one chunk with missing samples goes through the NumPy path
    dp = run["delta_p_pa"].to_numpy()
    om = run["omega_cmd"].to_numpy()
    cuts = [0, 1, 7, 1000, 2400, 2600, 4999, 6000]
    fast = CausalMeasurements(1e-4, filtered, channels=channels)
    ref = CausalMeasurements(1e-4, filtered, channels=channels)
    with pytest.MonkeyPatch.context() as mp:
        for a, b in zip(cuts[:-1], cuts[1:], strict=True):
            got = fast.process(om[a:b], x[a:b], dp[a:b])
            mp.setattr(M.CausalMeasurements, "_process_fast", lambda *args: None)
            want = ref.process(om[a:b], x[a:b], dp[a:b])
            mp.undo()
            np.testing.assert_array_equal(got.z_ekf, want.z_ekf)
            np.testing.assert_array_equal(got.z_svsf, want.z_svsf)
            np.testing.assert_array_equal(got.t, want.t)
    np.testing.assert_array_equal(fast._last, ref._last)
