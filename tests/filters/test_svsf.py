"""SVSF gains against their defining formulas (eqs. 2-43, 2-46 with errata A3/A4) and the KF."""

from __future__ import annotations

import numpy as np
import pytest

from ehafdd.filters import SVSF, EHAModeModel, FilterState, kalman_update, svsf_fbl_gain, svsf_vbl_widths
from ehafdd.model import H_SVSF
from ehafdd.params import default_params


def _setup(rng, psi, boundary="vbl", saturation="element", psi_shape="matrix", gamma=0.1):
    p = default_params()
    model = EHAModeModel.of(p.condition(2), p.actuator)
    Q = np.array(p.filters.process_noise_cov)
    R = np.array(p.filters.measurement_cov("svsf", False))
    f = SVSF(model, Q, R, boundary, np.asarray(psi, float), gamma, saturation, psi_shape)
    scales = np.array([1e-5, 1e-3, 1e-1, 1e4])
    A = rng.normal(size=(4, 4))
    P = (A @ A.T + 0.5 * np.eye(4)) * np.outer(scales, scales)
    x = np.array([0.01, 0.02, 0.1, 8e5])
    st = FilterState(x, P, rng.normal(size=4) * scales)
    return f, st, R


def test_unsaturated_vbl_correction_equals_kalman(rng):
    f, st, R = _setup(rng, psi=[1e30] * 4)
    x_pred, P_pred = f.predict(st, 100.0)
    z = x_pred + rng.normal(size=4) * np.sqrt(np.diag(P_pred + R))
    post, info = f.update(st, x_pred, P_pred, z)
    kpost, kinfo = kalman_update(x_pred, P_pred, z, np.eye(4), R)
    np.testing.assert_allclose(post.x, kpost.x, rtol=1e-12, atol=0)
    np.testing.assert_allclose(post.P, kpost.P, rtol=1e-10, atol=1e-30)
    assert info.log_likelihood == pytest.approx(kinfo.log_likelihood, rel=1e-12)


def test_fbl_gain_is_printed_formula_and_guards_zero_innovation():
    e = np.array([2e-6, -5.0, 0.0, 3e9])
    abar = np.abs(e) + 0.1 * np.array([1e-6, 1.0, 2.0, 1e8])
    psi = np.array([3.5e-6, 1.0, 1e3, 5e9])
    K = svsf_fbl_gain(e, abar, psi, np.eye(4))
    sat = np.clip(e / psi, -1, 1)
    for i in (0, 1, 3):  # eq. (2-43): Abar o sat(E/psi) diag(E)^-1
        assert K[i, i] == pytest.approx(abar[i] * sat[i] / e[i], rel=1e-14)
    assert K[2, 2] == pytest.approx(abar[2] / psi[2], rel=1e-14)  # limit e -> 0 inside the layer
    assert np.count_nonzero(K - np.diag(np.diag(K))) == 0


def test_vbl_widths_against_matrix_inverse(rng):
    scales = np.array([1e-6, 1e-4, 1e-2, 1e4])
    A = rng.normal(size=(4, 4))
    P = (A @ A.T + 0.3 * np.eye(4)) * np.outer(scales, scales)
    R = np.diag([1e-12, 7e-5, 7e-4, 2.7e9])
    S = P + R
    abar = np.array([1e-6, 1e-3, 0.5, 4e4])
    psi_mat = np.linalg.inv(np.diag(1 / abar) @ P @ np.linalg.inv(S))  # eq. (2-46), errata A4
    np.testing.assert_allclose(svsf_vbl_widths(abar, P, S, R, "matrix"), np.diag(psi_mat), rtol=1e-8)
    np.testing.assert_allclose(svsf_vbl_widths(abar, P, S, R, "gain"), abar / np.diag(P @ np.linalg.inv(S)), rtol=1e-8)


@pytest.mark.parametrize("saturation", ["element", "all"])
def test_vbl_saturation_rules(rng, saturation):
    # psi_max tiny on channel 3 only: that channel saturates
    f, st, R = _setup(rng, psi=[1e30, 1e30, 1e-30, 1e30], saturation=saturation)
    x_pred, P_pred = f.predict(st, 100.0)
    z = x_pred + rng.normal(size=4) * np.sqrt(np.diag(P_pred + R))
    post, info = f.update(st, x_pred, P_pred, z)
    K = info.gain
    K_kf = P_pred @ np.linalg.inv(P_pred + R)
    e = info.innovation
    abar = np.abs(e) + f.memory * np.abs(st.e_post)
    assert K[2, 2] == pytest.approx(abar[2] / max(abs(e[2]), 1e-30), rel=1e-12)
    assert np.all(K[2, [0, 1, 3]] == 0.0)
    others = [0, 1, 3]
    if saturation == "element":
        np.testing.assert_allclose(K[others], K_kf[others], rtol=1e-8, atol=1e-14 * np.abs(K_kf).max())
    else:
        np.testing.assert_allclose(K[others][:, others], np.diag(abar[others] / f.psi[others]), rtol=1e-12)
    # Joseph form with the gain actually used (eq. 2-44)
    A = np.eye(4) - K
    J = A @ P_pred @ A.T + K @ R @ K.T
    d = np.sqrt(np.diag(J))
    np.testing.assert_allclose(post.P / np.outer(d, d), J / np.outer(d, d), atol=1e-9)
    assert np.linalg.eigvalsh(post.P / np.outer(d, d)).min() > 0


def test_posterior_error_is_stored(rng):
    f, st, R = _setup(rng, psi=[3.5e-3, 1e4, 1e6, 5e9], boundary="fbl")
    post, _ = f.step(st, 50.0, np.array([0.011, 0.021, 0.0, 8.1e5]))
    np.testing.assert_allclose(post.e_post, np.array([0.011, 0.021, 0.0, 8.1e5]) - H_SVSF @ post.x)


def test_bad_options_rejected():
    p = default_params()
    model = EHAModeModel.of(p.condition(1), p.actuator)
    from ehafdd.errors import ParameterError

    for kw in ({"boundary": "x"}, {"saturation": "y"}, {"psi_shape": "z"}, {"memory": 1.0}):
        args = {"boundary": "vbl", **kw}
        with pytest.raises(ParameterError):
            SVSF(model, np.eye(4), np.eye(4), psi=np.ones(4), **args)
