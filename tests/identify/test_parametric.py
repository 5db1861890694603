"""PRBS, outlier removal, ARX / Hankel order tests and OE models (Sections 5.3.2.5 - 5.4.2)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import signal

from ehafdd.identify.parametric import (
    IdData,
    PrbsDesign,
    fit_arx,
    fit_oe,
    hankel_singular_values,
    order_test,
    physical_model_rmse,
    prbs_design,
    remove_outliers,
)
from ehafdd.identify.runs import lumped_run

F_TRUE = np.real(np.poly([0.6, 0.8 + 0.3j, 0.8 - 0.3j]))  # a known stable 3rd-order denominator


@pytest.mark.parametrize("n_bits", [5, 9, 10])
def test_prbs_maximum_length_properties(n_bits):
    d = PrbsDesign(mean_v=5.0, amplitude_v=3.5, clock_hz=60.0, n_bits=n_bits)
    bits = d.bits()
    N = 2**n_bits - 1
    assert bits.size == N == d.length
    assert bits.sum() == (N + 1) // 2  # one more 1 than 0
    s = 2.0 * bits - 1.0
    r = np.array([np.dot(s, np.roll(s, k)) for k in range(N)]) / N
    assert r[0] == pytest.approx(1.0)
    np.testing.assert_allclose(r[1:], -1.0 / N, atol=1e-12)  # two-valued circular autocorrelation
    v = d.volts(1e-4)
    assert set(np.unique(v)) == {1.5, 8.5}
    assert v.size == pytest.approx(d.period_s / 1e-4, abs=1)
    # a bit lasts 1 / clock: runs of equal samples are multiples of 1e-4 * 10000 / 60 = 166.7 samples
    edges = np.flatnonzero(np.diff(v) != 0) + 1
    runs = np.diff(np.concatenate([[0], edges]))
    assert np.all(np.abs(runs / (1e4 / 60) - np.round(runs / (1e4 / 60))) < 0.02 * np.round(runs / (1e4 / 60)) + 0.01)


def test_prbs_design_tables():
    assert prbs_design(1).to_dict()["clock_hz"] == 60.0
    assert prbs_design(9, validation=True).mean_v == 5.5
    assert prbs_design(9, validation=True).clock_hz == 40.0


def test_outlier_removal_replaces_spikes_only(rng):
    x = np.sin(np.linspace(0, 20, 5000)) + 0.001 * rng.normal(size=5000)
    spiky = x.copy()
    where = np.array([100, 1234, 4000])
    spiky[where] += np.array([0.5, -0.8, 0.3])
    clean, idx = remove_outliers(spiky)
    np.testing.assert_array_equal(idx, where)
    assert np.max(np.abs(clean - x)) < 0.01
    # a clean signal is left untouched
    same, none = remove_outliers(x)
    assert none.size == 0
    np.testing.assert_array_equal(same, x)


def test_arx_recovers_arx_system(rng):
    u = rng.normal(size=20000)
    e = 0.01 * rng.normal(size=u.size)
    b = np.array([0.0, 0.2, 0.1, 0.05])
    y = signal.lfilter(b, F_TRUE, u) + signal.lfilter([1.0], F_TRUE, e)  # ARX: noise through 1/A
    m = fit_arx(u, y, 3, 3, 1)
    np.testing.assert_allclose(m.a, F_TRUE, atol=5e-3)
    np.testing.assert_allclose(m.b, b[1:], atol=5e-3)
    assert m.loss == pytest.approx(1e-4, rel=0.05)


def test_hankel_svd_of_third_order_impulse_has_rank_three():
    sys = signal.dlti([0.2, 0.1, 0.05], F_TRUE, dt=1.0)
    h = signal.dimpulse(sys, n=200)[1][0].ravel()
    sv = hankel_singular_values(h, 20)
    assert sv[2] / sv[0] > 1e-3
    assert sv[3] / sv[0] < 1e-10


def test_order_test_finds_three(rng):
    u = rng.normal(size=20000)
    b = np.array([0.0, 0.2, 0.1, 0.05])
    y = signal.lfilter(b, F_TRUE, u) + signal.lfilter([1.0], F_TRUE, 0.01 * rng.normal(size=u.size))
    h = signal.dimpulse(signal.dlti(b[1:], F_TRUE, dt=1.0), n=200)[1][0].ravel()
    res = order_test(IdData(u=u, y=y, dt=1.0, u_mean=0.0, y_mean=0.0), h, sv_tol=1e-3)
    assert res.hankel_order == 3
    assert res.arx_order == 3


@pytest.mark.parametrize("nb,nk", [(1, 0), (3, 1)])
def test_oe_recovers_known_third_order(rng, nb, nk):
    d = PrbsDesign(0.0, 1.0, 200.0, n_bits=12)
    u = d.volts(1e-3)
    b = np.array([0.02, 0.01, 0.005][:nb])
    y = signal.lfilter(np.concatenate([np.zeros(nk), b]), F_TRUE, u) + 0.01 * rng.normal(size=u.size)
    m = fit_oe(u, y, nb=nb, nf=3, nk=nk, dt=1e-3)
    np.testing.assert_allclose(m.f, F_TRUE, atol=0.01)
    np.testing.assert_allclose(m.b, b, atol=0.002)
    assert m.stable
    assert m.rmse == pytest.approx(0.01, rel=0.05)  # the white output noise
    assert m.dc_gain == pytest.approx(b.sum() / F_TRUE.sum(), rel=0.03)


def test_physical_model_rmse_is_zero_on_its_own_data(params):
    from ehafdd.identify.parametric import validation_steps

    om = validation_steps(3.0)
    run = lumped_run(om, params.condition(2), params.actuator)
    r, _ = physical_model_rmse(run, params.condition(2), params.actuator, cutoff_hz=None)
    assert r < 1e-4  # only the central-difference velocity error at the step edges
    r_wrong, _ = physical_model_rmse(run, params.condition(9), params.actuator, cutoff_hz=None)
    assert r_wrong > 1e-3
