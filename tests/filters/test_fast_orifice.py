"""The numba fast path against the NumPy reference with the laminar + orifice leakage law.

Every strategy (EKF, FBL, VBL, UKF, SIF), interacting and independent banks, on data of
the orifice-law model itself; the tolerances are those of the eq. (6-5) comparisons
(``test_fast.py``, ``test_fast_ukf_sif.py``).
"""

from __future__ import annotations

import numpy as np
import pytest

from ehafdd.imm import BankSpec, IMMRunner
from ehafdd.measurements import measurements_from_run
from ehafdd.model import ModelConfig

N = 600

CASES = [
    ("imm-ekf", True, {}),
    ("imm-ekf", False, {}),
    ("imm-svsf-fbl", True, {}),
    ("imm-svsf-vbl", True, {}),
    ("imm-svsf-vbl", False, {}),
    ("imm-ukf", True, {}),
    ("imm-sif", False, {}),
    ("imm-ekf", True, {"model_config": ModelConfig("euler"), "modes": (1, 2, 4, 5)}),
    ("imm-svsf-vbl", True, {"model_config": ModelConfig("substep", 4), "modes": (1, 2, 4, 5)}),
]


@pytest.mark.parametrize(("strategy", "interacting", "options"), CASES)
def test_fast_equals_reference_orifice_law(orifice_params, orifice_short_run, strategy, interacting, options):
    run, _ = orifice_short_run
    assert orifice_params.leakage_law == "orifice"
    meas = measurements_from_run(run.iloc[: N + 200])
    spec = BankSpec(strategy, orifice_params, **options)
    assert np.all(spec.coefficients[:, 5] > 0)  # every mode carries the orifice term
    z = meas.z(spec.kind)[:N]
    om = meas.omega[:N]
    ref = IMMRunner(spec, fast=False, interacting=interacting)
    fast = IMMRunner(spec, fast=True, interacting=interacting)
    mu_r, x_r = ref.process_measurements(om, z)
    mu_f, x_f = fast.process_measurements(om, z)
    # the UKF start-up transient cancels about eight digits (test_fast_ukf_sif._tolerance)
    tol = 1e-8 if strategy == "imm-ukf" else 1e-9
    assert np.abs(mu_r - mu_f).max() < tol
    scale = np.abs(x_r).max(axis=0)
    assert (np.abs(x_r - x_f) / scale).max() < tol
    assert np.ptp(mu_r[:, 1]) > 0.05  # the comparison is not trivial
    assert np.array_equal(ref.stats, fast.stats)


def test_plain_kernel_refuses_an_orifice_bank(orifice_params, orifice_short_run):
    """The eq. (6-5) kernels would drop the orifice term: they refuse such a bank instead."""
    run, _ = orifice_short_run
    meas = measurements_from_run(run.iloc[:300])
    spec = BankSpec("imm-ekf", orifice_params)
    r = IMMRunner(spec, fast=True)
    r._orifice = False  # route to the plain kernel on purpose
    with pytest.raises(ValueError, match="orifice"):
        r.process_measurements(meas.omega[:100], meas.z(spec.kind)[:100])
