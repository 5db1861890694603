"""Signal tools on analytic signals."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import signal

from ehafdd.errors import SignalError
from ehafdd.signals import (
    butter_lowpass,
    butter_sos,
    derivatives,
    differentiate,
    lowpass_padlen,
    measurement_noise_cov,
    thesis_cutoff_hz,
)

DT = 1e-4


def test_central_derivatives_of_sine_second_order():
    f = 5.0
    t = np.arange(0, 0.4, DT)
    x = 0.01 * np.sin(2 * np.pi * f * t)
    d = derivatives(x, DT)
    w = 2 * np.pi * f
    v_true = 0.01 * w * np.cos(w * t)
    a_true = -0.01 * w * w * np.sin(w * t)
    # central difference error ~ (w dt)^2 / 6 relative
    assert np.max(np.abs(d.velocity - v_true)) < 0.01 * w * ((w * DT) ** 2) * 2
    # interior: second-order (error ~ (w dt)^2 / 3 relative); the 2 edge samples are one-sided
    inner = slice(2, -2)
    assert np.max(np.abs(d.acceleration[inner] - a_true[inner])) < 0.01 * w * w * (w * DT) ** 2
    assert np.max(np.abs(d.acceleration - a_true)) < 0.01 * w * w * 5e-3


def test_error_order_halving_dt():
    w = 2 * np.pi * 50
    errs = []
    for dt in (1e-3, 5e-4):
        t = np.arange(0, 0.1, dt)
        v = differentiate(np.sin(w * t), dt)
        errs.append(np.max(np.abs(v[2:-2] - w * np.cos(w * t[2:-2]))))
    assert errs[0] / errs[1] == pytest.approx(4.0, rel=0.05)


def test_backward_difference_of_ramp_exact():
    t = np.arange(100) * DT
    v = differentiate(3.0 * t + 1.0, DT, scheme="backward")
    np.testing.assert_allclose(v, 3.0, rtol=1e-9)


def test_differentiate_validation():
    with pytest.raises(SignalError, match="at least 3"):
        differentiate([1.0, 2.0], DT)
    with pytest.raises(SignalError, match="NaN"):
        differentiate([1.0, np.nan, 2.0, 3.0], DT)
    with pytest.raises(SignalError, match="scheme"):
        differentiate(np.arange(5.0), DT, scheme="forward")


def test_butter_lowpass_zero_phase_and_gain():
    fs = 1e4
    t = np.arange(0, 2.0, 1 / fs)
    low = np.sin(2 * np.pi * 5 * t)
    high = 0.5 * np.sin(2 * np.pi * 800 * t)
    y = butter_lowpass(low + high, cutoff_hz=55.0, fs_hz=fs)
    core = slice(2000, -2000)
    # zero phase: the passband sine comes through with no delay and unit gain
    np.testing.assert_allclose(y[core], low[core], atol=2e-3)
    # forward-backward magnitude at the cut-off is |H|^2 = 1/2
    sos = butter_sos(55.0, fs, 12)
    _, h = signal.sosfreqz(sos, worN=[55.0], fs=fs)
    assert abs(h[0]) ** 2 == pytest.approx(0.5, rel=1e-6)


def test_butter_lowpass_2d_and_short_signal():
    x = np.random.default_rng(0).standard_normal((5000, 3))
    y = butter_lowpass(x, 100.0)
    assert y.shape == x.shape
    pl = lowpass_padlen(butter_sos(100.0, 1e4, 12))
    # our padding equals scipy's own default: outputs identical to plain sosfiltfilt
    np.testing.assert_array_equal(y, signal.sosfiltfilt(butter_sos(100.0, 1e4, 12), x, axis=0))
    with pytest.raises(SignalError, match="too short"):
        butter_lowpass(np.ones(pl), 100.0)
    butter_lowpass(np.ones(pl + 1), 100.0)  # just long enough
    with pytest.raises(SignalError, match="cut-off"):
        butter_lowpass(np.ones(1000), 6000.0)


def test_thesis_cutoff_rule():
    assert thesis_cutoff_hz(50.0) == pytest.approx(55.0)
    with pytest.raises(SignalError):
        thesis_cutoff_hz(0.0)


def test_measurement_noise_cov_eq_6_8():
    rng = np.random.default_rng(3)
    n = 8000
    t = np.arange(20000) * DT
    sig = np.array([[2.0, 0.3], [0.3, 0.5]])
    z = rng.multivariate_normal([1.0, -4.0], sig, size=20000)
    R = measurement_noise_cov(z, t, 1.1, 1.9)
    assert R.shape == (2, 2)
    seg = z[(t >= 1.1) & (t < 1.9)]
    assert seg.shape[0] == n
    e = seg - seg.mean(axis=0)
    np.testing.assert_allclose(R, e.T @ e / n, rtol=1e-12)  # 1/z_m normalisation (ddof = 0)
    np.testing.assert_allclose(R, sig, rtol=0.06, atol=0.03)
    # detrend removes a ramp exactly
    ramp = 0.5 * t[:, None] + rng.normal(0, 1e-3, (20000, 1))
    assert measurement_noise_cov(ramp, t, 1.1, 1.9, detrend=True)[0, 0] == pytest.approx(1e-6, rel=0.05)
    with pytest.raises(SignalError, match="need the time vector"):
        measurement_noise_cov(z, start=1.0)
