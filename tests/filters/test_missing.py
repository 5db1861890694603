"""Missing samples (NaN channels of z, ``--missing predict``): masking trick, fast path, IMM."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.stats import multivariate_normal

from ehafdd.errors import ParameterError
from ehafdd.filters import SVSF, EHAModeModel, FilterState, kalman_update, mask_missing
from ehafdd.imm import BankSpec, IMMRunner, mix_estimates, mixing_probabilities
from ehafdd.measurements import measurements_from_run
from ehafdd.model import H_EKF, ModelConfig
from ehafdd.params import default_params

SCALES = np.array([1e-5, 1e-3, 1e-1, 1e4])


def _logpdf(z, mean, cov):
    """scipy's Gaussian log-density, evaluated in units of each channel's standard deviation
    (scipy treats SI-unit covariances spanning 1e-10..1e8 as singular)."""
    d = np.sqrt(np.diag(cov))
    return multivariate_normal(mean=mean / d, cov=cov / np.outer(d, d)).logpdf(z / d) - np.sum(np.log(d))


def _prior(rng):
    A = rng.normal(size=(4, 4))
    P = (A @ A.T + 0.5 * np.eye(4)) * np.outer(SCALES, SCALES)
    x = np.array([0.01, 0.02, 0.1, 8e5])
    return x, P


def test_mask_missing_shapes():
    H = np.eye(4)
    R = np.arange(16.0).reshape(4, 4)
    obs, zf, Hm, Rm = mask_missing(np.array([1.0, np.nan, 3.0, np.nan]), H, R)
    assert obs.tolist() == [True, False, True, False]
    assert zf.tolist() == [1.0, 0.0, 3.0, 0.0]
    assert np.all(Hm[[1, 3]] == 0) and np.array_equal(Hm[[0, 2]], H[[0, 2]])
    assert Rm[1, 1] == pytest.approx(1 / (2 * np.pi)) and Rm[1, 0] == 0 and Rm[0, 1] == 0
    assert Rm[0, 2] == R[0, 2]


@pytest.mark.parametrize("missing", [0, 1])
def test_ekf_trick_equals_reduced_dimension_update(rng, missing):
    x_pred, P_pred = _prior(rng)
    H = np.array(H_EKF, dtype=float)
    R = np.array([[1e-12, 3e-10], [3e-10, 2.7e9]])
    z = H @ x_pred + rng.normal(size=2) * np.sqrt(np.diag(H @ P_pred @ H.T + R))
    zm = z.copy()
    zm[missing] = np.nan
    o = [1 - missing]
    post, info = kalman_update(x_pred, P_pred, zm, H, R)
    red, rinfo = kalman_update(x_pred, P_pred, z[o], H[o], R[np.ix_(o, o)])
    np.testing.assert_allclose(post.x, red.x, rtol=1e-12)
    np.testing.assert_allclose(post.P, red.P, rtol=1e-10, atol=1e-300)
    assert info.log_likelihood == pytest.approx(rinfo.log_likelihood, rel=1e-12)
    # ... which is the Gaussian density of the observed channel alone (independent oracle)
    S_o = (H @ P_pred @ H.T + R)[np.ix_(o, o)]
    assert info.log_likelihood == pytest.approx(_logpdf(z[o], H[o] @ x_pred, S_o), rel=1e-10)
    assert np.all(info.gain[:, missing] == 0)
    assert post.e_post[missing] == 0


def _svsf(boundary, psi, saturation="element", psi_shape="matrix", H=None, R=None):
    p = default_params()
    model = EHAModeModel.of(p.condition(2), p.actuator)
    Q = np.array(p.filters.process_noise_cov)
    R = np.array(p.filters.measurement_cov("svsf", False)) if R is None else R
    H = np.eye(4) if H is None else H
    return SVSF(model, Q, R, boundary, np.asarray(psi, float), 0.1, saturation, psi_shape, H)


SVSF_CASES = [
    ("fbl", "element", "matrix"),
    ("vbl", "element", "matrix"),
    ("vbl", "element", "gain"),
    ("vbl", "all", "matrix"),
    ("vbl", "all", "gain"),
]


def _inv(S):
    d = np.sqrt(np.diag(S))
    return np.linalg.inv(S / np.outer(d, d)) / np.outer(d, d)


def _reduced_update(x_pred, P, z, e_post, obs, psi, R, gamma, boundary, saturation, psi_shape):
    """The SVSF update written directly in the observed channels only (H_o = I[obs])."""
    Ho = np.eye(4)[obs]
    Ro = R[np.ix_(obs, obs)]
    e = z[obs] - x_pred[obs]
    abar = np.abs(e) + gamma * np.abs(e_post[obs])
    HPHt = P[np.ix_(obs, obs)]
    S = HPHt + Ro
    K_sat = np.zeros((4, len(obs)))
    K_sat[obs, np.arange(len(obs))] = abar / np.maximum(np.abs(e), psi[obs])
    if boundary == "fbl":
        K = K_sat
    else:
        K = P[:, obs] @ _inv(S)  # Kalman gain of the observed channels, all four state rows
        if psi_shape == "matrix":
            w = abar * (1.0 + np.diag(Ro @ _inv(HPHt)))
        else:
            g = np.diag(HPHt @ _inv(S))
            w = np.where(g > 0, abar / np.where(g > 0, g, 1.0), np.inf)
        out = w >= psi[obs]
        if saturation == "all":
            K = K_sat if out.any() else K
        else:
            K[obs[out]] = K_sat[obs[out]]
    x = x_pred + K @ e
    A = np.eye(4) - K @ Ho
    Pn = A @ P @ A.T + K @ Ro @ K.T
    return x, Pn, _logpdf(z[obs], x_pred[obs], S), K


@pytest.mark.parametrize(("boundary", "saturation", "psi_shape"), SVSF_CASES)
@pytest.mark.parametrize("missing", [[1], [0, 2], [3], [1, 2, 3]])
def test_svsf_trick_equals_reduced_dimension_update(rng, boundary, saturation, psi_shape, missing):
    R_full = np.array(default_params().filters.measurement_cov("svsf", False))
    x_pred, P_pred = _prior(rng)
    e_post = rng.normal(size=4) * SCALES
    z = x_pred + rng.normal(size=4) * np.sqrt(np.diag(P_pred + R_full))
    obs = np.setdiff1d(np.arange(4), missing)
    for psi in ([1e30] * 4, [1e-30] * 4, np.sqrt(np.diag(P_pred)) * [0.3, 3.0, 30.0, 0.03]):
        psi = np.asarray(psi, float)
        full = _svsf(boundary, psi, saturation, psi_shape)
        zm = z.copy()
        zm[missing] = np.nan
        post, info = full.update(FilterState(x_pred, P_pred, e_post), x_pred, P_pred, zm)
        x, P, ll, K = _reduced_update(x_pred, P_pred, z, e_post, obs, psi, R_full, 0.1, boundary, saturation,
                                      psi_shape)  # fmt: skip
        np.testing.assert_allclose(post.x, x, rtol=1e-11, atol=1e-300)
        d = np.sqrt(np.diag(P))
        np.testing.assert_allclose(post.P / np.outer(d, d), P / np.outer(d, d), atol=1e-10)
        assert info.log_likelihood == pytest.approx(ll, rel=1e-11)
        np.testing.assert_allclose(info.gain[:, obs], K, rtol=1e-9, atol=1e-300)
        assert np.all(info.gain[:, missing] == 0)  # nothing is corrected from a missing channel
        assert np.all(post.e_post[missing] == 0)
        if boundary == "fbl":
            # FBL: a missing channel's state is not corrected (diagonal gain, Abar_i = 0)
            fbl_red = _svsf("fbl", psi[obs], H=np.eye(4)[obs], R=R_full[np.ix_(obs, obs)])
            rpost, _ = fbl_red.update(FilterState(x_pred, P_pred, e_post[obs]), x_pred, P_pred, z[obs])
            np.testing.assert_allclose(post.x, rpost.x, rtol=1e-12)
            np.testing.assert_array_equal(post.x[missing], x_pred[missing])


@pytest.mark.parametrize("boundary", ["fbl", "vbl"])
def test_all_missing_is_prediction_only(rng, boundary):
    x_pred, P_pred = _prior(rng)
    f = _svsf(boundary, [1e-3] * 4)
    post, info = f.update(FilterState(x_pred, P_pred, rng.normal(size=4)), x_pred, P_pred, np.full(4, np.nan))
    np.testing.assert_array_equal(post.x, x_pred)
    np.testing.assert_allclose(post.P, P_pred, rtol=1e-15)
    assert info.log_likelihood == pytest.approx(0.0, abs=1e-12)
    kpost, kinfo = kalman_update(x_pred, P_pred, np.full(2, np.nan), np.array(H_EKF, float), np.eye(2))
    np.testing.assert_array_equal(kpost.x, x_pred)
    assert kinfo.log_likelihood == pytest.approx(0.0, abs=1e-12)


# --------------------------------------------------------------------------- IMM: fast vs reference

N = 600
FAST_CASES = [
    ("imm-ekf", True, {}),
    ("imm-ekf", False, {}),
    ("imm-svsf-fbl", True, {}),
    ("imm-svsf-fbl", False, {}),
    ("imm-svsf-vbl", True, {}),
    ("imm-svsf-vbl", False, {}),
    ("imm-svsf-vbl", False, {"saturation": "all", "modes": (1, 2, 4, 5)}),
    ("imm-svsf-vbl", True, {"psi_shape": "gain", "modes": (1, 2, 4, 5)}),
    ("imm-ekf", True, {"model_config": ModelConfig("euler"), "modes": (1, 2, 4, 5)}),
    ("imm-ekf", True, {"model_config": ModelConfig("substep", 4), "modes": (1, 2, 4, 5)}),
    ("imm-svsf-vbl", True, {"model_config": ModelConfig("substep", 4), "modes": (1, 2, 4, 5)}),
]


def _dropouts(z, seed, rate=0.05):
    zm = z.copy()
    r = np.random.default_rng(seed)
    zm[r.random(z.shape) < rate] = np.nan
    zm[300:304] = np.nan  # a block of prediction-only steps
    zm[400:410, 0] = np.nan  # a position gap
    return zm


@pytest.mark.parametrize(("strategy", "interacting", "options"), FAST_CASES)
def test_fast_equals_reference_with_masking(params, short_run, strategy, interacting, options):
    run, _ = short_run
    meas = measurements_from_run(run.iloc[: N + 200])
    spec = BankSpec(strategy, params, **options)
    z = _dropouts(meas.z(spec.kind)[:N], seed=0)
    om = meas.omega[:N]
    ref = IMMRunner(spec, fast=False, interacting=interacting, missing="predict")
    fast = IMMRunner(spec, fast=True, interacting=interacting, missing="predict")
    mu_r, x_r = ref.process_measurements(om, z)
    mu_f, x_f = fast.process_measurements(om, z)
    assert np.abs(mu_r - mu_f).max() < 1e-9
    scale = np.abs(x_r).max(axis=0)
    assert (np.abs(x_r - x_f) / scale).max() < 1e-9
    assert np.ptp(mu_r[:, 1]) > 0.05
    assert np.array_equal(ref.stats, fast.stats)
    np.testing.assert_array_equal(ref.n_missing, np.isnan(z).sum(axis=0))
    assert ref.n_predict_only == fast.n_predict_only == int(np.isnan(z).all(axis=1).sum()) >= 4
    np.testing.assert_allclose(
        fast.mode_residuals, ref.mode_residuals, rtol=1e-6, atol=1e-9 * np.abs(ref.mode_residuals).max()
    )


def test_nan_rejected_unless_predict(params):
    r = IMMRunner(BankSpec("imm-ekf", params))
    with pytest.raises(ParameterError, match="missing='predict'"):
        r.process_measurements(np.zeros(3), np.array([[0.0, 0.0], [np.nan, 0.0], [0.0, 0.0]]))
    r = IMMRunner(BankSpec("imm-ekf", params), missing="predict")
    with pytest.raises(ParameterError, match="finite"):
        r.process_measurements(np.zeros(2), np.array([[0.0, np.inf], [0.0, 0.0]]))
    with pytest.raises(ParameterError, match="missing"):
        IMMRunner(BankSpec("imm-ekf", params), missing="drop")  # type: ignore[arg-type]


@pytest.mark.parametrize("strategy", ["imm-ekf", "imm-svsf-vbl"])
@pytest.mark.parametrize("interacting", [True, False])
def test_all_missing_steps_equal_pure_prediction(params, short_run, strategy, interacting):
    """Steps with every channel NaN: mu = Pi^T mu, x_j = f_j(mixed x_j), P_j = F P F^T + Q."""
    run, _ = short_run
    meas = measurements_from_run(run)
    spec = BankSpec(strategy, params)
    z, om = meas.z(spec.kind), meas.omega
    r = IMMRunner(spec, fast=True, interacting=interacting, missing="predict")
    r.process_measurements(om[:200], z[:200])
    X, P, mu, u = r.mode_states.copy(), r.mode_covariances.copy(), r.mu.copy(), float(om[199])
    gap = np.full((5, z.shape[1]), np.nan)
    mu_out, _ = r.process_measurements(om[200:205], gap)
    models = [EHAModeModel.of(c, params.actuator) for c in spec.coefficients]
    Q = np.array(params.filters.process_noise_cov)
    Pi = spec.transition_matrix
    for k in range(5):
        cbar, W = mixing_probabilities(mu, Pi)
        x0, P0 = mix_estimates(X, P, W) if interacting else (X, P)
        X = np.stack([m.f(x0[j], u) for j, m in enumerate(models)])
        P = np.stack([m.F(x0[j], u) @ P0[j] @ m.F(x0[j], u).T + Q for j, m in enumerate(models)])
        mu = cbar
        u = float(om[200 + k])
        np.testing.assert_allclose(mu_out[k], mu, rtol=1e-12, atol=1e-300)
    np.testing.assert_allclose(r.mode_states, X, rtol=1e-10, atol=1e-14)
    d = np.sqrt(np.einsum("nii->ni", P))
    np.testing.assert_allclose(
        r.mode_covariances / (d[:, :, None] * d[:, None, :]), P / (d[:, :, None] * d[:, None, :]), atol=1e-10
    )
    assert r.n_predict_only == 5


@pytest.mark.parametrize("strategy", ["imm-ekf", "imm-svsf-fbl", "imm-svsf-vbl"])
def test_five_percent_dropouts_stay_finite_spd_and_close(params, short_run, strategy):
    run, _ = short_run
    for filtered in (False, True):
        spec = BankSpec(strategy, params, filtered=filtered)
        full = IMMRunner(spec, missing="predict")
        drop = IMMRunner(spec, missing="predict")
        dropped = run.copy()
        r = np.random.default_rng(7)
        for c in ("position_m", "delta_p_pa"):
            dropped.loc[r.random(len(run)) < 0.05, c] = np.nan
        m_full = measurements_from_run(run, filtered=filtered)
        m_drop = measurements_from_run(dropped, filtered=filtered, missing="predict")
        mu_a, x_a = full.process_measurements(m_full.omega, m_full.z(spec.kind))
        mu_b, x_b = drop.process_measurements(m_drop.omega, m_drop.z(spec.kind))
        assert np.all(np.isfinite(mu_b)) and np.all(np.isfinite(x_b))
        cov = drop.mode_covariances
        sd = np.sqrt(np.einsum("nii->ni", cov))
        assert np.all(np.linalg.eigvalsh(cov / sd[:, :, None] / sd[:, None, :]) > 0)
        # the smoothed decision agrees with the full run on most samples, and the mean
        # probability of the true condition changes by little
        sm_a = full.smooth(mu_a)
        sm_b = drop.smooth(mu_b)
        agree = np.mean(np.argmax(sm_a, axis=1) == np.argmax(sm_b, axis=1))
        assert agree > 0.85, (filtered, agree)  # (filtered IMM-EKF is bistable, docs/filters.md)
        cond = run["condition"].to_numpy() - 1
        pa = mu_a[np.arange(len(cond)), cond].mean()
        pb = mu_b[np.arange(len(cond)), cond].mean()
        assert abs(pa - pb) < 0.05, (filtered, pa, pb)
        # position estimate within 50 um (< 1 % of the ~7 mm travel) of the full run's
        assert np.abs(x_a[:, 0] - x_b[:, 0]).max() < 5e-5
