"""Equilibrated Cholesky and Joseph form against dense NumPy references."""

from __future__ import annotations

import numpy as np
import pytest

from ehafdd.errors import NonPositiveDefiniteWarning
from ehafdd.filters import joseph_update, scaled_cholesky


def _thesis_scaled_spd(rng):
    """An SPD matrix with thesis-like scales (1e-12 ... 1e9 on the diagonal) and strong correlations."""
    scales = np.array([1e-6, 1e-4, 3e-2, 5e4])
    A = rng.normal(size=(4, 4))
    C = A @ A.T + 0.1 * np.eye(4)
    return C * np.outer(scales, scales)


def test_inverse_and_logdet_match_numpy(rng):
    for _ in range(20):
        S = _thesis_scaled_spd(rng)
        ch = scaled_cholesky(S)
        Si = ch.inverse()
        # S Si = I in the equilibrated sense (entries relative to their scale)
        d = np.sqrt(np.diag(S))
        np.testing.assert_allclose((S @ Si) * d[None, :] / d[:, None], np.eye(4), atol=1e-10)
        sign, ld = np.linalg.slogdet(S)
        assert sign == 1
        assert ch.logdet() == pytest.approx(ld, rel=1e-12, abs=1e-10)
        e = rng.normal(size=4) * d
        w = ch.whiten(e)
        assert w @ w == pytest.approx(e @ np.linalg.solve(S, e), rel=1e-10)


def test_singular_matrix_is_repaired_with_warning():
    S = np.array([[1e-12, 1e-12], [1e-12, 1e-12]])
    with pytest.warns(NonPositiveDefiniteWarning):
        ch = scaled_cholesky(S)
    assert np.all(np.isfinite(ch.inverse()))


def test_joseph_equals_simple_form_for_optimal_gain(rng):
    P = _thesis_scaled_spd(rng)
    H = np.array([[1.0, 0, 0, 0], [0, 0, 0, 1.0]])
    R = np.diag([1e-12, 2.7e9])
    K = P @ H.T @ np.linalg.inv(H @ P @ H.T + R)
    J = joseph_update(P, K, H, R)
    simple = (np.eye(4) - K @ H) @ P
    d = np.sqrt(np.diag(P))
    np.testing.assert_allclose(J / np.outer(d, d), simple / np.outer(d, d), atol=1e-9)
    assert np.array_equal(J, J.T)
