"""KF and EKF against filterpy (independent implementation, Joseph-form update in both)."""

from __future__ import annotations

import numpy as np
import pytest
from filterpy.kalman import ExtendedKalmanFilter as FpEKF
from filterpy.kalman import KalmanFilter as FpKF

from ehafdd.filters import EHAModeModel, ExtendedKalmanFilter, KalmanFilter
from ehafdd.model import H_EKF
from ehafdd.params import default_params


def _dense_loglik(e, S):
    """log N(e; 0, S) by LU (slogdet / solve): independent of the filters' Cholesky path.

    (filterpy's own ``log_likelihood`` uses scipy with ``allow_singular=True``, which treats
    S as rank-deficient once its eigenvalues span more than ~1e10, as they do in SI units:
    it then returns a pseudo-density, so it is not used as the reference here.)
    """
    sign, ld = np.linalg.slogdet(S)
    assert sign == 1
    return -0.5 * (e @ np.linalg.solve(S, e) + ld + len(e) * np.log(2 * np.pi))


def _close_cov(A, B, tol):
    d = np.sqrt(np.outer(np.diag(B), np.diag(B)))
    np.testing.assert_allclose(A / d, B / d, rtol=0, atol=tol)


def test_kalman_filter_matches_filterpy(rng):
    T = 1e-3
    F = np.array([[1, T, 0.5 * T * T, 0], [0, 1, T, 0], [0, 0, 0.98, 0], [0, 0.3, 0.01, 0.5]])
    B = np.array([0.0, 0.0, T, 0.2])
    H = np.array([[1.0, 0, 0, 0], [0, 0, 0, 1.0]])
    Q = np.diag([1e-10, 1e-8, 1e-4, 1e2])
    R = np.array([[1e-8, 1e-5], [1e-5, 1e4]])
    kf = KalmanFilter(F, H, Q, R, B)
    fp = FpKF(dim_x=4, dim_z=2)
    fp.F, fp.H, fp.Q, fp.R, fp.B = F, H, Q, R, B[:, None]
    x0 = np.zeros(4)
    P0 = np.diag([1e-4, 1e-2, 1.0, 1e6])
    fp.x, fp.P = x0.copy(), P0.copy()
    st = kf.initial_state(x0, P0)
    xt = np.zeros(4)
    for k in range(300):
        u = np.sin(0.05 * k)
        xt = F @ xt + B * u + rng.multivariate_normal(np.zeros(4), Q)
        z = H @ xt + rng.multivariate_normal(np.zeros(2), R)
        st, info = kf.step(st, u, z)
        fp.predict(u=np.array([u]))
        fp.update(z)
        np.testing.assert_allclose(st.x, fp.x, rtol=1e-8, atol=1e-8 * np.abs(fp.x).max())
        _close_cov(st.P, fp.P, 1e-8)
        assert info.log_likelihood == pytest.approx(_dense_loglik(fp.y, fp.S), rel=1e-8)


class _FilterpyEHA(FpEKF):
    """filterpy EKF with the eq. (6-4) transition (F evaluated at x_{k|k}, as in eq. 3-4)."""

    def __init__(self, model):
        super().__init__(dim_x=4, dim_z=2)
        self.model = model

    def predict(self, u=0):
        self.F = self.model.F(self.x, u)
        super().predict(u)

    def predict_x(self, u=0):
        self.x = self.model.f(self.x, u)


@pytest.mark.filterwarnings("ignore::scipy.linalg.LinAlgWarning")  # filterpy inverts S (rcond ~1e-21)
@pytest.mark.parametrize("condition", [1, 5, 9])
def test_ekf_matches_filterpy_on_lumped_data(short_run, condition):
    p = default_params()
    run, _ = short_run
    om = run["omega_cmd"].to_numpy()
    z = run[["position_m", "delta_p_pa"]].to_numpy()
    model = EHAModeModel.of(p.condition(condition), p.actuator)
    Q = np.array(p.filters.process_noise_cov)
    R = np.array(p.filters.measurement_cov("ekf", False))
    ekf = ExtendedKalmanFilter(model, Q, R)
    fp = _FilterpyEHA(model)
    fp.Q, fp.R = Q, R
    x0 = np.array(p.filters.initial_state)
    P0 = np.array(p.filters.initial_cov)
    fp.x, fp.P = x0.copy(), P0.copy()
    st = ekf.initial_state(x0, P0)
    u_prev = om[0]
    scale = np.array([1e-2, 1e-2, 1.0, 1e6])
    for k in range(1000):
        st, info = ekf.step(st, u_prev, z[k])
        fp.predict(u_prev)
        fp.update(z[k], HJacobian=lambda x: H_EKF, Hx=lambda x: H_EKF @ x)
        u_prev = om[k]
        np.testing.assert_allclose(st.x / scale, fp.x / scale, rtol=0, atol=1e-8)
        _close_cov(st.P, fp.P, 1e-8)
        assert info.log_likelihood == pytest.approx(_dense_loglik(fp.y, fp.S), rel=1e-8, abs=1e-8)
