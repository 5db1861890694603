"""The numba fast path against the NumPy reference on the same data (1e-9)."""

from __future__ import annotations

import numpy as np
import pytest

from ehafdd.imm import BankSpec, IMMRunner
from ehafdd.measurements import measurements_from_run
from ehafdd.model import ModelConfig

N = 600  # includes the switch from condition 1 to 2 at sample 500

CASES = [
    ("imm-ekf", True, {}),
    ("imm-ekf", False, {}),
    ("imm-svsf-fbl", True, {}),
    ("imm-svsf-fbl", False, {}),
    ("imm-svsf-vbl", True, {}),
    ("imm-svsf-vbl", False, {}),
    ("imm-svsf-vbl", True, {"saturation": "all", "modes": (1, 2, 4, 5)}),
    ("imm-svsf-vbl", True, {"psi_shape": "gain", "modes": (1, 2, 4, 5)}),
    ("imm-ekf", True, {"model_config": ModelConfig("euler"), "modes": (1, 2, 4, 5)}),
    ("imm-svsf-vbl", True, {"model_config": ModelConfig("substep", 4), "modes": (1, 2, 4, 5)}),
]


@pytest.mark.parametrize(("strategy", "interacting", "options"), CASES)
def test_fast_equals_reference(params, short_run, strategy, interacting, options):
    run, _ = short_run
    meas = measurements_from_run(run.iloc[: N + 200])
    spec = BankSpec(strategy, params, **options)
    z = meas.z(spec.kind)[:N]
    om = meas.omega[:N]
    ref = IMMRunner(spec, fast=False, interacting=interacting)
    fast = IMMRunner(spec, fast=True, interacting=interacting)
    mu_r, x_r = ref.process_measurements(om, z)
    mu_f, x_f = fast.process_measurements(om, z)
    # The all-or-nothing rule switches every channel's gain at once when one width crosses
    # psi_max: near the threshold during the start-up transient (P0 = 10 I) it amplifies
    # last-bit differences (measured 1.7e-9); the element-wise default and the other cases
    # stay below 1e-9.
    tol = 1e-8 if options.get("saturation") == "all" else 1e-9
    assert np.abs(mu_r - mu_f).max() < tol
    scale = np.abs(x_r).max(axis=0)
    assert (np.abs(x_r - x_f) / scale).max() < tol
    # mode probabilities moved (the comparison is not trivial)
    assert np.ptp(mu_r[:, 1]) > 0.05
    d = np.sqrt(np.einsum("nii->ni", ref.mode_covariances))
    np.testing.assert_allclose(fast.mode_covariances / (d[:, :, None] * d[:, None, :]), ref.mode_covariances / (d[:, :, None] * d[:, None, :]),
                               atol=tol)  # fmt: skip
    assert np.array_equal(ref.stats, fast.stats)


def test_chunks_equal_one_batch(params, short_run):
    run, _ = short_run
    meas = measurements_from_run(run)
    spec = BankSpec("imm-svsf-vbl", params)
    z, om = meas.z("svsf"), meas.omega
    one = IMMRunner(spec)
    mu1, x1 = one.process_measurements(om, z)
    s1 = one.smooth(mu1)
    many = IMMRunner(spec)
    parts = [many.process_measurements(om[a : a + 377], z[a : a + 377]) for a in range(0, len(om), 377)]
    mu2 = np.concatenate([p[0] for p in parts])
    x2 = np.concatenate([p[1] for p in parts])
    assert np.array_equal(mu1, mu2) and np.array_equal(x1, x2)
    many2 = IMMRunner(spec)
    s2 = np.concatenate([many2.smooth(mu1[a : a + 150]) for a in range(0, len(mu1), 150)])
    np.testing.assert_allclose(s1, s2, rtol=0, atol=1e-12)


@pytest.mark.parametrize(("strategy", "interacting", "options"), CASES)
def test_consistency_outputs_fast_equal_reference(params, short_run, strategy, interacting, options):
    """Combined covariance and per-mode NIS: kernels against the NumPy reference (1e-9)."""
    run, _ = short_run
    meas = measurements_from_run(run.iloc[: N + 200])
    spec = BankSpec(strategy, params, **options)
    z = meas.z(spec.kind)[:N]
    om = meas.omega[:N]
    ref = IMMRunner(spec, fast=False, interacting=interacting)
    fast = IMMRunner(spec, fast=True, interacting=interacting)
    plain = IMMRunner(spec, fast=True, interacting=interacting)
    mu_r, x_r, P_r, nis_r = ref.process_measurements_full(om, z)
    mu_f, x_f, P_f, nis_f = fast.process_measurements_full(om, z)
    mu_p, x_p = plain.process_measurements(om, z)
    # the optional outputs do not change the estimates
    assert np.array_equal(mu_f, mu_p) and np.array_equal(x_f, x_p)
    assert P_f.shape == (N, 4, 4) and nis_f.shape == (N, spec.coefficients.shape[0])
    tol = 1e-8 if options.get("saturation") == "all" else 1e-9
    # Entries in correlation units (P_ab / sqrt(P_aa P_bb)).  At the first sample (P0 = 10 I,
    # acceleration-pressure cross term of the VBL update with cancellation) the measured
    # difference is 1.8e-9; afterwards below 1e-9.
    d = np.sqrt(np.einsum("tii->ti", P_r))
    cf, cr = P_f / (d[:, :, None] * d[:, None, :]), P_r / (d[:, :, None] * d[:, None, :])
    np.testing.assert_allclose(cf[0], cr[0], atol=max(tol, 2e-9))
    np.testing.assert_allclose(cf[1:], cr[1:], atol=tol)
    # NIS is quadratic in the innovation: a relative difference tol of E gives 2 tol
    np.testing.assert_allclose(nis_f, nis_r, rtol=2 * tol, atol=tol)
    # last sample: eq. (2-51)/(3-27) written out from the carried mode states
    x = fast.mu @ fast.mode_states
    dx = fast.mode_states - x
    P = np.einsum("j,jab->ab", fast.mu, fast.mode_covariances + dx[:, :, None] * dx[:, None, :])
    np.testing.assert_allclose(P_f[-1], P, rtol=1e-12, atol=1e-12 * np.abs(P).max())
    np.testing.assert_allclose(x_f[-1], x, rtol=1e-12)
    assert np.all(nis_f >= 0) and np.all(np.linalg.eigvalsh(P_f) > -1e-9 * np.abs(P_f).max())
