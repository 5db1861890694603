"""Augmented-state EKF for the bulk modulus (Section 5.2.4)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from ehafdd.identify.bulk_modulus import augmented_jacobian, augmented_transition, estimate_bulk_modulus
from ehafdd.identify.runs import lumped_run
from ehafdd.model import ModelConfig


def _sine_run(params, beta, cond=1, seed=2, duration=2.5):
    act = dataclasses.replace(params.actuator, bulk_modulus=beta)
    t = np.arange(0, duration, act.sample_time)
    om = 124.6 * np.sin(2 * np.pi * 10.0 * t)
    # eq. 5-22 is the forward-Euler row: generate with the same discretisation; 1 um noise (R = 1e-12)
    return lumped_run(om, params.condition(cond), act, config=ModelConfig("euler"), position_noise_m=1e-6, seed=seed)


@pytest.mark.parametrize("x", [[0.01, 0.03, 2.0, 2.0e8], [-0.02, -0.01, -5.0, 1.0e8]])
def test_jacobian_matches_finite_differences(params, x):
    c = params.condition(5)
    x = np.array(x)
    u = 5e-5
    J = augmented_jacobian(x, u, c, params.actuator)
    h = np.abs(x) * 1e-6 + 1e-12
    fd = np.column_stack(
        [
            (
                augmented_transition(x + h[i] * np.eye(4)[i], u, c, params.actuator)
                - augmented_transition(x - h[i] * np.eye(4)[i], u, c, params.actuator)
            )
            / (2 * h[i])
            for i in range(4)
        ]
    )
    np.testing.assert_allclose(J, fd, rtol=1e-5, atol=1e-9)
    # errata A10: first row is [1, T, 0, 0], phi21 = 0
    T = params.actuator.sample_time
    np.testing.assert_array_equal(J[0], [1.0, T, 0.0, 0.0])
    assert J[1, 0] == 0.0


def test_transition_matches_filter_model_euler_row(params):
    # with x4 = beta of the parameter file, eq. 5-22 is the x3 row of eq. 6-4 (Euler) with u of eq. 5-19
    from ehafdd.model import transition

    c = params.condition(7)
    a = params.actuator
    x = np.array([0.01, 0.02, 1.5, 3e5])
    om = 80.0
    ref = transition(x, om, c, a, ModelConfig("euler"))
    u = a.pump_displacement * om - np.sign(x[3]) * c.leakage.offset
    got = augmented_transition([x[0], x[1], x[2], a.bulk_modulus], u, c, a)
    np.testing.assert_allclose(got[:3], ref[:3], rtol=1e-12)


@pytest.mark.parametrize("beta0", [0.0, 1e8, 5e8])
def test_converges_within_5_percent_inside_2_s(params, beta0):
    beta = 2.07e8
    run = _sine_run(params, beta)
    res = estimate_bulk_modulus(run, params.condition(1), params.actuator, initial_beta=beta0)
    assert res.time_within(beta, 0.05) < 2.0
    assert res.bulk_modulus_pa == pytest.approx(beta, rel=0.05)
    # locally observable (rank 4) almost everywhere; rank drops only where u and the motion vanish
    assert np.mean(res.observability_rank == 4) > 0.9


def test_estimate_follows_the_true_beta_not_the_parameter_file(params):
    beta = 1.4e8
    run = _sine_run(params, beta, cond=5)
    res = estimate_bulk_modulus(run, params.condition(5), params.actuator, initial_beta=3e8)
    assert res.time_within(beta, 0.05) < 2.0
    assert res.bulk_modulus_pa == pytest.approx(beta, rel=0.05)


def test_warns_when_the_piston_does_not_move(params):
    from ehafdd.errors import IdentifiabilityWarning

    run = _sine_run(params, 2.07e8, duration=0.5)
    run["position_m"] = 1e-6 * np.round(np.sin(np.arange(len(run)) * 1e-3))  # a piston held still
    with pytest.warns(IdentifiabilityWarning, match="poorly determined"):
        estimate_bulk_modulus(run, params.condition(1), params.actuator)
