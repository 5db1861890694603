"""NEES / NIS of the matched EKF on lumped-plant data with the noise the filter assumes.

Data: eq. (6-4) itself (the lumped plant) with process noise w ~ N(0, Q) and measurement
noise v ~ N(0, R) of Section 6.  For a consistent filter the Monte Carlo average NEES at each
time is chi2(n M)/M and the average NIS chi2(m M)/M (Bar-Shalom, Li & Kirubarajan 2001,
Sec. 5.4); we require 90 % of the time steps inside the two-sided 95 % interval.
"""

from __future__ import annotations

import numpy as np
from scipy.stats import chi2

from ehafdd.filters import EHAModeModel, ExtendedKalmanFilter
from ehafdd.model import H_EKF, steady_state

M = 16
K = 500


def test_matched_ekf_nees_nis_within_chi2_bounds(params):
    rng = np.random.default_rng(2024)
    cond = params.condition(4)
    model = EHAModeModel.of(cond, params.actuator)
    Q = np.array(params.filters.process_noise_cov)
    R = np.array(params.filters.measurement_cov("ekf", False))
    ekf = ExtendedKalmanFilter(model, Q, R)
    omega = 106.81
    ss = steady_state(omega, cond, params.actuator)
    x_true0 = np.array([0.0, ss.velocity_m_s, 0.0, ss.delta_p_pa])
    P0 = np.diag([1e-10, 1e-8, 1e-4, 1e8])
    nees = np.empty((M, K))
    nis = np.empty((M, K))
    for r in range(M):
        x = x_true0.copy()
        st = ekf.initial_state(x + rng.multivariate_normal(np.zeros(4), P0), P0)
        for k in range(K):
            x = model.f(x, omega) + rng.multivariate_normal(np.zeros(4), Q)
            z = H_EKF @ x + rng.multivariate_normal(np.zeros(2), R)
            st, info = ekf.step(st, omega, z)
            err = x - st.x
            nees[r, k] = err @ np.linalg.solve(st.P, err)
            nis[r, k] = info.nis
    for stat, dof in ((nees.mean(axis=0), 4), (nis.mean(axis=0), 2)):
        lo, hi = chi2.ppf([0.025, 0.975], dof * M) / M
        inside = np.mean((stat > lo) & (stat < hi))
        assert inside > 0.9, f"only {inside:.2%} of steps inside [{lo:.2f}, {hi:.2f}] (dof {dof})"
        assert abs(stat.mean() / dof - 1) < 0.1
