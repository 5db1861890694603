"""Filter model eq. (6-4): Jacobian vs finite differences, steady state vs closed form, stability."""

from __future__ import annotations

import numpy as np
import pytest

from ehafdd.model import (
    H_EKF,
    H_SVSF,
    ModelConfig,
    jacobian,
    measure_ekf,
    pressure_from_motion,
    simulate_lumped,
    steady_state,
    transition,
)

SCHEMES = [ModelConfig("euler"), ModelConfig("implicit"), ModelConfig("substep", 7)]


def _random_states(rng, n):
    x = np.empty((n, 4))
    x[:, 0] = rng.uniform(-0.05, 0.05, n)
    # velocity of both signs, bounded away from the sgn kink at 0
    x[:, 1] = rng.choice([-1.0, 1.0], n) * rng.uniform(1e-3, 0.04, n)
    x[:, 2] = rng.uniform(-2.0, 2.0, n)
    x[:, 3] = rng.choice([-1.0, 1.0], n) * rng.uniform(1e4, 3e6, n)
    return x


@pytest.mark.parametrize("config", SCHEMES, ids=lambda c: c.scheme)
@pytest.mark.parametrize("number", range(1, 10))
def test_jacobian_matches_central_differences(params, rng, number, config):
    cond = params.condition(number)
    x = _random_states(rng, 40)
    omega = rng.uniform(-120, 120, 40)
    J = jacobian(x, omega, cond, params.actuator, config)
    scale = np.array([1e-2, 1e-2, 1.0, 1e6])
    for j in range(4):
        h = 1e-6 * scale[j]
        dx = np.zeros(4)
        dx[j] = h
        fp = transition(x + dx, omega, cond, params.actuator, config)
        fm = transition(x - dx, omega, cond, params.actuator, config)
        fd = (fp - fm) / (2 * h)
        np.testing.assert_allclose(J[:, :, j], fd, rtol=1e-6, atol=1e-9 * np.abs(fd).max() + 1e-12)


def test_printed_jacobian_entries_and_phi33_erratum(params):
    """Euler scheme reproduces the printed phi entries; phi33 needs the 1/(M V0) factor."""
    a = params.actuator
    c = params.condition(5)
    a1, a2 = c.friction.a1, c.friction.a2
    Lt = c.leakage.coefficient
    T, M, V0, A, beta = a.sample_time, a.mass, a.chamber_volume, a.piston_area, a.bulk_modulus
    x2, x3 = 0.02, 0.7
    J = jacobian([0.0, x2, x3, 1e6], 100.0, c, a, ModelConfig("euler"))
    phi32 = -T * beta * (A**2 + a2 * Lt) / (M * V0) - T * (2 * a1 * V0 * x3 + 2 * a1 * beta * Lt * x2) / (M * V0)
    phi33 = 1 - T * 2 * a1 * x2 / M - T * (a2 * V0 + beta * Lt * M) / (M * V0)
    phi33_printed = 1 - T * 2 * a1 * x2 / M - T * (a2 * V0 + beta * Lt * M)
    assert J[2, 1] == pytest.approx(phi32, rel=1e-12)
    assert J[2, 2] == pytest.approx(phi33, rel=1e-12)
    # the printed form drops a2/M + beta Lt/V0 by the factor M V0 (~8e-3): 0.25 instead of 0.002 here
    assert abs((1 - J[2, 2]) - (1 - phi33_printed)) > 0.2
    assert J[0, 1] == T and J[1, 2] == T and J[3, 2] == pytest.approx(M / A)
    assert J[3, 1] == pytest.approx(a2 / A + 2 * a1 * x2 / A)
    assert np.all(J[:, 3] == 0)  # x4 enters f only through sgn(x4)


@pytest.mark.parametrize("number", range(1, 10))
@pytest.mark.parametrize("omega", [94.25, -106.81])
def test_steady_state_closed_form_balances(params, number, omega):
    cond = params.condition(number)
    a = params.actuator
    ss = steady_state(omega, cond, a)
    v, dp = ss.velocity_m_s, ss.delta_p_pa
    # flow balance Dp*omega = A v + Lt dP + sgn(dP) QL0 and force balance dP A = F_f(v)
    lhs = a.pump_displacement * omega
    rhs = a.piston_area * v + cond.leakage.coefficient * dp + np.sign(dp) * cond.leakage.offset
    assert rhs == pytest.approx(lhs, rel=1e-12)
    assert dp * a.piston_area == pytest.approx(float(cond.friction.force(v)), rel=1e-12)
    assert np.sign(v) == np.sign(omega)


def test_lumped_model_converges_to_closed_form(params):
    """All nine modes stepped together (batch) for 8 s; the slowest (major friction) mode has a
    time constant ~0.5 s (overdamped: k/c = 6e4 / 3.3e4 rad/s), so 8 s is > 14 time constants."""
    coeffs = params.mode_array()
    x = np.zeros((9, 4))
    for _ in range(80000):
        x = transition(x, 94.25, coeffs, params.actuator)
    for i, cond in enumerate(params.conditions):
        ss = steady_state(94.25, cond, params.actuator)
        assert x[i, 1] == pytest.approx(ss.velocity_m_s, rel=1e-6)
        assert x[i, 3] == pytest.approx(ss.delta_p_pa, rel=1e-5)
        assert abs(x[i, 2]) < 1e-5


def test_steady_state_vs_tables_4_1_and_4_2(params):
    """Errata B2: normal, minor leakage and minor friction within 4 % of Tables 4-1/4-2;
    major leakage velocity ~26 % high; major friction dP ~2x Table 4-2."""
    a = params.actuator
    ss = {n: steady_state(94.25, params.condition(n), a) for n in (1, 2, 3, 4, 5)}
    assert ss[1].velocity_m_s == pytest.approx(0.0317, rel=0.04)  # Table 4-1, 10 V
    assert ss[1].delta_p_pa == pytest.approx(0.3601e6, rel=0.05)  # Table 4-2, 0 V
    assert ss[2].velocity_m_s == pytest.approx(0.0201, rel=0.04)  # Table 4-1, 2 V
    assert ss[4].delta_p_pa == pytest.approx(0.841e6, rel=0.05)  # Table 4-2, 2.3 V
    assert ss[3].velocity_m_s / 0.0100 == pytest.approx(1.26, abs=0.02)  # 12.6 vs 10.0 mm/s
    assert ss[5].delta_p_pa / 1.2525e6 == pytest.approx(2.0, abs=0.05)  # 2.51 vs 1.25 MPa


def test_literal_euler_unstable_under_major_friction(params):
    """GUIDE pitfall: x3 coefficient 1 - T c < -1 above ~15 mm/s; about -2.6 at 28 mm/s."""
    a = params.actuator
    f = params.friction["major"]
    lt = params.leakage["normal"].coefficient
    c = lambda v: f.a2 / a.mass + a.bulk_modulus * lt / a.chamber_volume + 2 * f.a1 * v / a.mass  # noqa: E731
    assert 1 - a.sample_time * c(0.028) == pytest.approx(-2.6, abs=0.1)
    v_crit = (2 / a.sample_time - f.a2 / a.mass - a.bulk_modulus * lt / a.chamber_volume) * a.mass / (2 * f.a1)
    assert v_crit == pytest.approx(0.015, abs=0.002)
    omega = np.full(5000, 94.25)
    with np.errstate(all="ignore"):
        x_euler = simulate_lumped(omega, params.condition(5), a, config=ModelConfig("euler"))
    assert not np.all(np.isfinite(x_euler[-1])) or np.abs(x_euler[-1, 2]) > 1e3
    x_imp = simulate_lumped(omega, params.condition(5), a, config=ModelConfig("implicit"))
    x_sub = simulate_lumped(omega, params.condition(5), a, config=ModelConfig("substep", 10))
    assert np.all(np.isfinite(x_imp)) and np.all(np.isfinite(x_sub))
    # the two stable schemes agree on the trajectory to within a small fraction of the motion
    np.testing.assert_allclose(x_imp[:, 1], x_sub[:, 1], atol=2e-4)


def test_one_step_schemes_are_first_order_accurate(params):
    """Against a fine sub-stepped reference (T/64), Euler and implicit differ by O(T c) ~ 3 %
    of the peak velocity on a step transient, and halving T halves the error."""
    omega = np.where(np.arange(4000) < 2000, 30.0, -30.0)
    cond = params.condition(1)
    ref = simulate_lumped(omega, cond, params.actuator, config=ModelConfig("substep", 64))
    peak = np.abs(ref[:, 1]).max()
    for scheme in ("euler", "implicit"):
        x = simulate_lumped(omega, cond, params.actuator, config=ModelConfig(scheme))
        assert np.abs(x[:, 1] - ref[:, 1]).max() < 0.05 * peak
        x2 = simulate_lumped(omega, cond, params.actuator, config=ModelConfig("substep", 2))
    err1 = np.abs(
        simulate_lumped(omega, cond, params.actuator, config=ModelConfig("substep", 1))[:, 1] - ref[:, 1]
    ).max()
    err2 = np.abs(x2[:, 1] - ref[:, 1]).max()
    assert err1 / err2 == pytest.approx(2.0, rel=0.15)


def test_batch_broadcasting(params, rng):
    x = _random_states(rng, 6).reshape(2, 3, 4)
    coeffs = params.mode_array()[:3]  # (3, 7) broadcasts against (2, 3)
    out = transition(x, 50.0, coeffs, params.actuator)
    assert out.shape == (2, 3, 4)
    for i in range(2):
        for j in range(3):
            np.testing.assert_array_equal(out[i, j], transition(x[i, j], 50.0, coeffs[j], params.actuator))


def test_measurement_models(params):
    x = np.array([[1.0, 2.0, 3.0, 4.0]])
    np.testing.assert_array_equal(measure_ekf(x), [[1.0, 4.0]])
    assert H_EKF.shape == (2, 4) and np.array_equal(H_SVSF, np.eye(4))
    # eq. 6-3 pressure
    c = params.condition(1)
    p = pressure_from_motion(0.01, 0.5, c, params.actuator)
    a = params.actuator
    assert p == pytest.approx((a.mass * 0.5 + 2.14e3 * 0.01 + 6.59e4 * 1e-4 + 436) / a.piston_area)
