"""IMM and the non-interacting bank: filterpy oracle, invariants, streaming, results."""

from __future__ import annotations

import collections
import warnings

import numpy as np
import pandas as pd
import pytest
from filterpy.kalman import IMMEstimator
from filterpy.kalman import KalmanFilter as FpKF
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from ehafdd.errors import DataError, ParameterError
from ehafdd.filters import EHAModeModel, ExtendedKalmanFilter, FilterState
from ehafdd.imm import (
    BankSpec,
    DiagnosisResult,
    IMMRunner,
    IMMState,
    diagnose,
    imm_step,
    moving_average,
    update_mode_probabilities,
    validate_transition_matrix,
)
from ehafdd.measurements import measurements_from_run
from ehafdd.metrics import argmax_decisions
from ehafdd.model import H_EKF, simulate_lumped


def _run(p, seconds, switch_s=1.0, seed=0, pos_std=None, dp_std=None):
    """Test-1-like lumped run (eq. 6-4): +-106.81 rad/s reversing every second, Table 6-5 order."""
    T = p.actuator.sample_time
    n = int(round(seconds / T))
    t = np.arange(n) * T
    sec = np.floor(t + 1e-9).astype(int)
    omega = np.where(sec % 2 == 0, 106.81, -106.81)
    cond = np.minimum(np.floor(t / switch_s + 1e-9).astype(int), 8) + 1
    x = simulate_lumped(omega, p.mode_array()[cond - 1], p.actuator)
    rng = np.random.default_rng(seed)
    dp_std = np.sqrt(p.filters.measurement_cov("ekf", False)[1, 1]) if dp_std is None else dp_std
    pos = np.round(x[:, 0] / 1e-6) * 1e-6 if pos_std is None else x[:, 0] + rng.normal(0, pos_std, n)
    return pd.DataFrame({"t": t, "omega_cmd": omega, "position_m": pos,
                         "delta_p_pa": x[:, 3] + rng.normal(0.0, dp_std, n), "condition": cond})  # fmt: skip


# --------------------------------------------------------------------------- equations


def test_transition_matrix_validation():
    validate_transition_matrix(np.full((3, 3), 1 / 3))
    for bad in (np.ones((2, 3)) / 3, np.array([[0.5, 0.6], [0.5, 0.5]]), np.array([[1.5, -0.5], [0.5, 0.5]])):
        with pytest.raises(ParameterError):
            validate_transition_matrix(bad)


def test_mode_probabilities_log_space():
    cbar = np.array([0.5, 0.3, 0.2])
    ll = np.array([-1.0, -2.0, -0.5])
    direct = cbar * np.exp(ll) / np.sum(cbar * np.exp(ll))  # eq. (2-50)
    np.testing.assert_allclose(update_mode_probabilities(cbar, ll), direct, rtol=1e-14)
    # likelihoods far below the float range: exp() would give 0/0
    mu = update_mode_probabilities(cbar, ll - 1e5)
    np.testing.assert_allclose(mu, direct, rtol=1e-10)
    mu = update_mode_probabilities(cbar, np.array([-1e6, -1e6 - 1.0, np.nan]))
    assert mu[2] == 0 and mu.sum() == pytest.approx(1.0) and mu[0] / mu[1] == pytest.approx(0.5 / 0.3 * np.e)
    # large log-likelihoods: the probabilities still sum to 1 to rounding (exp(a - logsumexp(a))
    # left 1 - 2.5e-12 here, found by test_invariants_on_random_models)
    mu = update_mode_probabilities(cbar, np.array([-12345.6, -12346.1, -12350.0]))
    assert abs(mu.sum() - 1.0) < 4e-16
    assert mu[0] / mu[1] == pytest.approx(0.5 / 0.3 * np.exp(0.5), rel=1e-11)


# --------------------------------------------------------------------------- filterpy oracle


class _FpMode(FpKF):
    """filterpy KalmanFilter running eq. (6-4) in *scaled* units y = D^-1 x, z_s = E^-1 z.

    filterpy's likelihood (scipy, ``allow_singular=True``) drops directions of S whose
    eigenvalues are below ~2e-10 of the largest; in SI units the thesis S spans 1e-12..1e9,
    so the oracle runs in units where S is well conditioned.  IMM is covariant under such
    a change of units: the mode probabilities are identical (all likelihoods change by the
    same factor det E) and x = D y.
    """

    def __init__(self, model, Q, R, x0, P0, D, E):
        super().__init__(dim_x=4, dim_z=2)
        self.model, self.D = model, D
        self.Q = Q / np.outer(D, D)
        self.R = R / np.outer(E, E)
        self.H = (H_EKF * D[None, :]) / E[:, None]
        self.x, self.P = x0 / D, P0 / np.outer(D, D)

    def predict(self, u=None, B=None, F=None, Q=None):
        x = self.D * self.x
        F = self.model.F(x, u) * self.D[None, :] / self.D[:, None]
        self.x = self.model.f(x, u) / self.D
        self.P = F @ self.P @ F.T + self.Q
        self.x_prior, self.P_prior = self.x.copy(), self.P.copy()


def test_imm_of_ekfs_matches_filterpy(params):
    Q = np.array(params.filters.process_noise_cov)
    R = np.array(params.filters.measurement_cov("ekf", False))
    D = np.array([1e-3, 1e-2, 1.0, 1e5])
    E = np.array([1e-6, 5e4])
    modes = [1, 2, 4]
    run = _run(params, 0.08, switch_s=10.0)
    x_true = simulate_lumped(run["omega_cmd"].to_numpy(), params.condition(2).coefficients(), params.actuator)
    rng = np.random.default_rng(6)
    run["position_m"] = np.round(x_true[:, 0] / 1e-6) * 1e-6
    run["delta_p_pa"] = x_true[:, 3] + rng.normal(0, np.sqrt(R[1, 1]), len(run))
    om = run["omega_cmd"].to_numpy()
    z = run[["position_m", "delta_p_pa"]].to_numpy()
    Pi = np.array([[0.98, 0.01, 0.01], [0.01, 0.98, 0.01], [0.01, 0.01, 0.98]])
    mu0 = np.array([0.8, 0.1, 0.1])
    x0 = np.zeros(4)
    P0 = np.array(params.filters.initial_cov)
    models = [EHAModeModel.of(params.condition(i), params.actuator) for i in modes]
    bank = [ExtendedKalmanFilter(m, Q, R) for m in models]
    fp = IMMEstimator([_FpMode(m, Q, R, x0, P0, D, E) for m in models], mu0.copy(), Pi)
    state = IMMState(tuple(FilterState(x0.copy(), P0.copy(), np.zeros(2)) for _ in modes), mu0.copy(), om[0])
    log_det_e = np.log(np.prod(E))
    sc = np.array([1e-2, 1e-2, 1.0, 1e6])
    mus = []
    for k in range(len(om)):
        fp.predict(u=state.u_prev)
        fp.update(z[k] / E)
        state, x, ll = imm_step(bank, Pi, state, om[k], z[k])
        # filterpy's likelihoods are true densities here and none of them was clamped
        for f, l_j in zip(fp.filters, ll, strict=True):
            assert f.log_likelihood == pytest.approx(l_j + log_det_e, rel=1e-9, abs=1e-7)
        np.testing.assert_allclose(state.mu, fp.mu, rtol=0, atol=1e-8)
        np.testing.assert_allclose(x / sc, fp.x * D / sc, rtol=0, atol=1e-8)
        for s, f in zip(state.filters, fp.filters, strict=True):
            Pf = f.P * np.outer(D, D)
            d = np.sqrt(np.outer(np.diag(Pf), np.diag(Pf)))
            np.testing.assert_allclose(s.P / d, Pf / d, rtol=0, atol=1e-8)
        mus.append(state.mu)
    mus = np.array(mus)
    assert np.ptp(mus[:, 1]) > 0.3  # the probabilities did move
    assert mus[-1].argmax() == 1  # and the true mode won


# --------------------------------------------------------------------------- invariants


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(
    seed=st.integers(0, 2**31 - 1),
    n_modes=st.integers(2, 4),
    stay=st.floats(0.5, 0.999),
    r_scale=st.floats(-2.0, 2.0),
    strategy=st.sampled_from(["imm-ekf", "imm-svsf-fbl", "imm-svsf-vbl"]),
    interacting=st.booleans(),
)
def test_invariants_on_random_models(params, seed, n_modes, stay, r_scale, strategy, interacting):
    rng = np.random.default_rng(seed)
    coeffs = params.mode_array()[rng.choice(9, n_modes, replace=False), :5] * rng.uniform(0.7, 1.3, (n_modes, 5))
    leak = {f"l{i}": {"coefficient_m3_per_s_pa": c[3], "offset_m3_per_s": c[4]} for i, c in enumerate(coeffs)}
    fric = {f"f{i}": {"a1_n_s2_per_m2": c[0], "a2_n_s_per_m": c[1], "a3_n": abs(c[2])} for i, c in enumerate(coeffs)}
    Pi = rng.dirichlet(np.ones(n_modes), n_modes) * (1 - stay) + np.eye(n_modes) * stay
    mu0 = rng.dirichlet(np.ones(n_modes))
    mu0 = mu0 / mu0.sum()
    f = params.filters
    from ehafdd.params import params_from_dict

    d = {
        "actuator": {"pump_displacement_m3_per_rad": 5.57e-7, "piston_area_m2": 1.52e-3, "chamber_volume_m3": 1.08e-3,
                     "mass_kg": 7.38, "bulk_modulus_pa": 2.07e8, "sample_time_s": 1e-4},
        "leakage": leak,
        "friction": fric,
        "condition": [{"number": i + 1, "leakage": f"l{i}", "friction": f"f{i}"} for i in range(n_modes)],
        "filters": {
            "initial_mode_probabilities": (mu0 / mu0.sum()).tolist(),
            "transition_matrix": (Pi / Pi.sum(axis=1, keepdims=True)).tolist(),
            "process_noise_diag": np.diag(f.process_noise_cov).tolist(),
            "initial_state": [0.0] * 4,
            "initial_cov_diag": [10.0] * 4,
            "psi_max": f.psi_max.tolist(),
            "psi_fbl": f.psi_fbl.tolist(),
            "svsf_memory": 0.2,
            "measurement_noise_diag": {k: (np.diag(v) * 10.0**r_scale).tolist()
                                       for k, v in f.measurement_noise_cov.items()},
        },
    }  # fmt: skip
    p = params_from_dict(d)
    run = _run(params, 0.01, seed=seed)  # data of the thesis modes: the random bank is mismatched
    om = run["omega_cmd"].to_numpy()[:60]
    z_ekf = run[["position_m", "delta_p_pa"]].to_numpy()[:60]
    v = np.gradient(run["position_m"].to_numpy(), 1e-4)[:60]
    z_svsf = np.column_stack([z_ekf[:, 0], v, np.gradient(v, 1e-4), z_ekf[:, 1]])
    runner = IMMRunner(BankSpec(strategy, p), fast=False, interacting=interacting)
    mu, x = runner.process_measurements(om, z_ekf if strategy == "imm-ekf" else z_svsf)
    np.testing.assert_allclose(mu.sum(axis=1), 1.0, rtol=0, atol=1e-12)
    assert np.all(mu >= 0) and np.all(np.isfinite(x))
    for P in runner.mode_covariances:
        assert np.array_equal(P, P.T)
        dd = np.sqrt(np.diag(P))
        assert np.linalg.eigvalsh(P / np.outer(dd, dd)).min() > 0


def test_non_interacting_bank_runs_independent_filters(params):
    run = _run(params, 0.05)
    meas = measurements_from_run(run)
    om, z = meas.omega, meas.z("ekf")
    bank = IMMRunner(BankSpec("imm-ekf", params), interacting=False)
    mu, _ = bank.process_measurements(om, z)
    for j in (0, 4, 8):
        single = IMMRunner(BankSpec("imm-ekf", params, modes=(j + 1,)), interacting=False)
        single.process_measurements(om, z)
        np.testing.assert_array_equal(single.mode_states[0], bank.mode_states[j])
        np.testing.assert_array_equal(single.mode_covariances[0], bank.mode_covariances[j])
    imm = IMMRunner(BankSpec("imm-ekf", params), interacting=True)
    imm.process_measurements(om, z)
    assert not np.allclose(imm.mode_states, bank.mode_states)  # mixing does change the mode states


@pytest.fixture(scope="module")
def ten_seconds(params):
    """10 s of lumped-plant data through all nine conditions."""
    return _run(params, 10.0, switch_s=10 / 9)


@pytest.mark.parametrize("strategy", ["imm-ekf", "imm-svsf-fbl", "imm-svsf-vbl"])
@pytest.mark.parametrize("filtered", [False, True])
def test_ten_seconds_of_thesis_settings_no_warning_and_spd(params, ten_seconds, strategy, filtered):
    run = ten_seconds
    meas = measurements_from_run(run, filtered=filtered)
    spec = BankSpec(strategy, params, filtered=filtered)
    z = meas.z(spec.kind)
    runner = IMMRunner(spec)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        for a in range(0, len(z), 2500):
            mu, x = runner.process_measurements(meas.omega[a : a + 2500], z[a : a + 2500])
            assert np.all(np.isfinite(mu)) and np.all(np.isfinite(x))
            for P in runner.mode_covariances:
                assert np.array_equal(P, P.T)
                dd = np.sqrt(np.diag(P))
                assert np.linalg.eigvalsh(P / np.outer(dd, dd)).min() > 1e-14
    assert runner.stats.tolist() == [0, 0, 0]  # every factorisation of every step was PD and conditioned


# --------------------------------------------------------------------------- results and streaming


def test_moving_average_matches_convolution(rng):
    x = rng.uniform(size=(1000, 3))
    w = 200
    ref = np.stack([np.convolve(x[:, i], np.ones(w))[: len(x)] for i in range(3)], axis=1)
    ref /= np.minimum(np.arange(1, len(x) + 1), w)[:, None]
    np.testing.assert_allclose(moving_average(x, w), ref, rtol=1e-12)


def _cumsum_moving_average(x, window, history=None):
    """The previous cumsum implementation of imm.moving_average (kept here as the reference)."""
    h = np.zeros((0,) + x.shape[1:]) if history is None else history
    full = np.concatenate([h, x], axis=0)
    c = np.concatenate([np.zeros((1,) + x.shape[1:]), np.cumsum(full, axis=0)], axis=0)
    idx = np.arange(h.shape[0], full.shape[0]) + 1
    lo = np.maximum(idx - window, 0)
    return (c[idx] - c[lo]) / (idx - lo)[:, None]


@pytest.mark.parametrize("window", [1, 2, 7, 200])
def test_running_sum_moving_average_equals_cumsum_and_direct(rng, window):
    # mode-probability-like rows (Dirichlet), long enough for many exact re-summations
    x = rng.dirichlet(np.ones(9), size=5000)
    new = moving_average(x, window)
    np.testing.assert_allclose(new, _cumsum_moving_average(x, window), rtol=0, atol=1e-12)
    for k in (0, 1, window - 1, window, window + 1, 2 * window + 3, 4999):
        if k < len(x):
            np.testing.assert_allclose(new[k], x[max(0, k - window + 1) : k + 1].mean(axis=0), rtol=0, atol=1e-14)
    # continuing a history (streaming): equals the batch result on the concatenation
    hist = x[:1000][-(window - 1) :] if window > 1 else x[:0]
    np.testing.assert_allclose(moving_average(x[1000:], window, hist), new[1000:], rtol=0, atol=1e-13)
    np.testing.assert_allclose(moving_average(x[1000:], window, hist), _cumsum_moving_average(x[1000:], window, hist),
                               rtol=0, atol=1e-12)  # fmt: skip


def test_diagnose_result_and_confusion(params):
    run = _run(params, 0.4, switch_s=0.1)  # conditions 1..4 present, 5..9 absent
    res = diagnose(run, "imm-ekf", params)
    assert isinstance(res, DiagnosisResult)
    assert res.mode_probabilities.shape == (4000, 9) and res.state.shape == (4000, 4)
    cond = run["condition"].to_numpy()
    conf = res.confusion()  # one probability source: the smoothed probabilities
    np.testing.assert_allclose(conf[:, :4].sum(axis=0), 1.0, atol=1e-12)
    assert np.isnan(conf[:, 4:]).all()
    np.testing.assert_allclose(conf[:, 2], res.smoothed_probabilities[cond == 3].mean(axis=0))
    np.testing.assert_allclose(res.confusion("raw")[:, 2], res.mode_probabilities[cond == 3].mean(axis=0))
    # the decision rule, against the independent Schmitt trigger of ehafdd.metrics (hold 0)
    dec = argmax_decisions(res.smoothed_probabilities, hysteresis=0.1)
    np.testing.assert_array_equal(res.decision, dec)
    assert res.accuracy() == pytest.approx(np.mean(dec == cond))
    assert res.mean_correct_probability() == pytest.approx(res.smoothed_probabilities[np.arange(4000), cond - 1].mean())
    # final mode: the most frequent decision over the last 0.5 s (here the whole 0.4 s run)
    last = dec[res.t >= res.t[-1] - 0.5]
    assert res.final_mode == collections.Counter(last.tolist()).most_common(1)[0][0]
    assert res.status == "ok" and res.n_lost == 0 and res.coverage() == 1.0 and res.unknown_share() == 0.0
    df = res.to_pandas()
    assert {"t", "mu_1", "mu_smooth_9", "est_position_m", "est_delta_p_pa", "condition"} <= set(df.columns)
    np.testing.assert_allclose(df["mu_smooth_3"], moving_average(res.mode_probabilities, 200)[:, 2])


def test_plot(params, tmp_path):
    res = diagnose(_run(params, 0.2, switch_s=0.1), "imm-svsf-fbl", params)
    import matplotlib.pyplot as plt

    axes = res.plot(path=str(tmp_path / "mu.png"))
    assert (tmp_path / "mu.png").stat().st_size > 1000
    assert len(axes) == 9 and axes[0].get_ylim() == (-0.02, 1.02)
    plt.close(axes[0].figure)
    fig, ax = plt.subplots()
    assert res.plot(ax=ax) is ax and len(ax.lines) == 9
    plt.close(fig)


def test_runner_process_chunks_equals_causal_batch(params):
    run = _run(params, 0.3, switch_s=0.1).drop(columns="condition")
    batch = diagnose(run, "imm-svsf-vbl", params, causal=True)
    runner = IMMRunner(BankSpec("imm-svsf-vbl", params))
    parts = [runner.process(run.iloc[a : a + 700]) for a in range(0, len(run), 700)]
    np.testing.assert_array_equal(np.concatenate([p.mode_probabilities for p in parts]), batch.mode_probabilities)
    np.testing.assert_array_equal(np.concatenate([p.state for p in parts]), batch.state)
    np.testing.assert_allclose(np.concatenate([p.smoothed_probabilities for p in parts]),
                               batch.smoothed_probabilities, atol=1e-12)  # fmt: skip
    assert all(p.covariance is None and p.nis is None for p in parts)


def test_runner_consistency_chunks_equal_batch(params):
    run = _run(params, 0.3, switch_s=0.1).drop(columns="condition")
    batch = diagnose(run, "imm-ekf", params, causal=True, consistency=True, chunk_size=1000)
    runner = IMMRunner(BankSpec("imm-ekf", params), consistency=True)
    parts = [runner.process(run.iloc[a : a + 700]) for a in range(0, len(run), 700)]
    np.testing.assert_array_equal(np.concatenate([p.covariance for p in parts]), batch.covariance)
    np.testing.assert_array_equal(np.concatenate([p.nis for p in parts]), batch.nis)
    np.testing.assert_array_equal(np.concatenate([p.mode_probabilities for p in parts]), batch.mode_probabilities)
    df = batch.to_pandas()
    np.testing.assert_array_equal(df["var_velocity_m_s"], batch.covariance[:, 1, 1])
    np.testing.assert_array_equal(df["nis_4"], batch.nis[:, 3])


def test_bad_input(params):
    run = _run(params, 0.05)
    with pytest.raises(ParameterError):
        diagnose(run, "imm-kf", params)
    with pytest.raises(DataError):
        diagnose(run.drop(columns="delta_p_pa"), "imm-ekf", params)
    with pytest.raises(DataError):
        diagnose(run.assign(t=run["t"] * 2), "imm-ekf", params)  # 0.2 ms sampling vs T = 0.1 ms
    with pytest.raises(DataError, match="condition"):
        diagnose(run.assign(condition=12), "imm-ekf", params)
    unscored = diagnose(run.assign(condition=0), "imm-ekf", params)  # 0 / -1: labels that are not scored
    assert np.isnan(unscored.accuracy()) and not unscored.scored().any()
