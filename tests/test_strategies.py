"""The strategy registry: records, lookup, and that consumers read it (not string literals)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from ehafdd import strategies as st
from ehafdd.errors import ParameterError
from ehafdd.filters import SVSF, ExtendedKalmanFilter
from ehafdd.imm import BankSpec, IMMRunner, build_bank, diagnose
from ehafdd.measurements import CHANNELS, MEASUREMENT_MODELS, MeasurementModel, measurement_model
from ehafdd.model import H_EKF, H_SVSF
from ehafdd.params import MODE_COLUMNS, actuator_vector, default_params, unpack_mode


def test_names_unique_and_in_table_order():
    names = st.strategy_names()
    assert names == ("imm-ekf", "imm-svsf-fbl", "imm-svsf-vbl", "imm-ukf", "imm-sif")
    assert len(set(names)) == len(names)
    assert st.thesis_strategies() == names[:3]
    assert tuple(s.name for s in st.all_strategies()) == names


@pytest.mark.parametrize("name", ["imm-ekf", "imm-svsf-fbl", "imm-svsf-vbl", "imm-ukf", "imm-sif"])
def test_record_is_consistent(name):
    s = st.get_strategy(name)
    assert st.get_strategy(s) is s
    assert s.nis_dof == s.measurement.dim == s.measurement_dim
    from ehafdd.filters import _fast

    assert callable(getattr(_fast, s.fast_kernel))
    assert s.kernel() is getattr(_fast, s.fast_kernel)
    assert hash(s) == hash(dataclasses.replace(s))
    assert s == dataclasses.replace(s)
    assert set(s.defaults) <= set(st.OPTION_CHOICES)


def test_measurement_models_match_the_model_equations():
    # H of eq. (6-6) and (6-7) as written in ehafdd.model
    np.testing.assert_array_equal(measurement_model("ekf").matrix, H_EKF)
    np.testing.assert_array_equal(measurement_model("svsf").matrix, H_SVSF)
    assert st.get_strategy("imm-ekf").measurement_kind == "ekf"
    assert st.get_strategy("imm-svsf-vbl").measurement_kind == "svsf"
    for key, m in MEASUREMENT_MODELS.items():
        assert m.key == key and set(m.channels) <= set(CHANNELS)
    with pytest.raises(ParameterError):
        MeasurementModel("bad", ("delta_p_pa", "position_m"))
    with pytest.raises(ParameterError):
        MeasurementModel("bad", ("position",))
    with pytest.raises(ParameterError, match="ekf, svsf"):
        measurement_model("ukf")


def test_unknown_name_suggests_the_closest():
    with pytest.raises(ParameterError, match="did you mean 'imm-svsf-vbl'"):
        st.get_strategy("imm-svsf-vlb")
    with pytest.raises(ParameterError, match="choose from imm-ekf, imm-svsf-fbl, imm-svsf-vbl"):
        st.get_strategy("kalman")
    with pytest.raises(ParameterError):
        BankSpec("IMM-EKF ")


def test_options_validated_and_defaults():
    vbl = st.get_strategy("imm-svsf-vbl")
    assert vbl.options() == {"saturation": "element", "psi_shape": "matrix"}
    assert vbl.options(saturation="all")["saturation"] == "all"
    assert st.get_strategy("imm-ekf").options(saturation="all") == {}
    with pytest.raises(ParameterError, match="saturation must be one of"):
        vbl.options(saturation="some")
    with pytest.raises(ParameterError, match="unknown strategy option"):
        vbl.options(gamma=0.2)
    with pytest.raises(ParameterError, match="psi_shape"):
        BankSpec("imm-svsf-vbl", psi_shape="diag")


def test_reference_builders_give_the_filter_of_the_thesis():
    p = default_params()
    ekf = build_bank(BankSpec("imm-ekf", p))
    assert len(ekf) == p.n_modes and all(isinstance(f, ExtendedKalmanFilter) for f in ekf)
    np.testing.assert_array_equal(ekf[0].H, H_EKF)
    fbl = build_bank(BankSpec("imm-svsf-fbl", p))
    vbl = build_bank(BankSpec("imm-svsf-vbl", p, saturation="all"))
    assert all(isinstance(f, SVSF) and f.boundary == "fbl" for f in fbl)
    assert all(isinstance(f, SVSF) and f.boundary == "vbl" and f.saturation == "all" for f in vbl)
    np.testing.assert_array_equal(fbl[0].psi, p.filters.psi_fbl)
    np.testing.assert_array_equal(vbl[0].psi, p.filters.psi_max)
    assert vbl[0].memory == p.filters.svsf_memory


def test_mode_packing_has_one_definition():
    p = default_params()
    for c in p.conditions:
        mc = unpack_mode(c.coefficients())
        # fields straight from the parameter records (Tables 6-2, 6-3)
        assert (mc.a1, mc.a2, mc.a3) == (c.friction.a1, c.friction.a2, c.friction.a3)
        assert (mc.Lt, mc.QL0) == (c.leakage.coefficient, c.leakage.offset)
    assert mc._fields == MODE_COLUMNS
    arr = unpack_mode(p.mode_array())
    np.testing.assert_array_equal(arr.Lt, [c.leakage.coefficient for c in p.conditions])
    a = p.actuator
    np.testing.assert_array_equal(
        actuator_vector(a),
        [a.pump_displacement, a.piston_area, a.mass, a.chamber_volume, a.bulk_modulus, a.sample_time],
    )
    assert (mc.Ko, mc.pt) == (c.leakage.orifice_coefficient, c.leakage.orifice_transition)
    with pytest.raises(ParameterError, match="7 entries"):
        unpack_mode([1.0, 2.0])


@pytest.fixture(scope="module")
def short_run():
    """0.2 s of +-106.81 rad/s steps on the filter model, conditions 1..4 (eq. 6-4)."""
    import pandas as pd

    from ehafdd.model import simulate_lumped

    p = default_params()
    n = 2000
    t = np.arange(n) * p.actuator.sample_time
    omega = np.where(np.arange(n) < n // 2, 106.81, -106.81)
    cond = 1 + np.arange(n) * 4 // n
    x = simulate_lumped(omega, p.mode_array()[cond - 1], p.actuator)
    rng = np.random.default_rng(3)
    run = pd.DataFrame({"t": t, "omega_cmd": omega, "position_m": np.round(x[:, 0] / 1e-6) * 1e-6,
                        "delta_p_pa": x[:, 3] + rng.normal(0.0, 5e4, n), "condition": cond})  # fmt: skip
    return run, x


def test_a_new_registry_entry_reaches_the_consumers(monkeypatch, short_run):
    """A strategy added to the registry alone is accepted by BankSpec, the runner, diagnose and the CLI."""
    ekf = st.get_strategy("imm-ekf")
    twin = dataclasses.replace(ekf, name="imm-ekf-twin", label="IMM-EKF (twin)", in_thesis=False)
    monkeypatch.setattr(st, "_REGISTRY", (*st._REGISTRY, twin))
    monkeypatch.setattr(st, "_BY_NAME", {**st._BY_NAME, twin.name: twin})
    run, _ = short_run
    a = diagnose(run, "imm-ekf")
    b = diagnose(run, "imm-ekf-twin")
    np.testing.assert_array_equal(a.mode_probabilities, b.mode_probabilities)
    assert b.strategy == "imm-ekf-twin"
    assert IMMRunner(BankSpec("imm-ekf-twin")).measurement_dim == 2
    from ehafdd.cli import build_parser

    ns = build_parser().parse_args(["diagnose", "x.csv", "--strategy", "imm-ekf-twin", "--out", "y.csv"])
    assert ns.strategy == "imm-ekf-twin"
