"""Parameter library: packaged values against the thesis text, validation, round trip."""

from __future__ import annotations

import tomllib
from importlib import resources

import numpy as np
import pytest

from ehafdd.errors import ParameterError
from ehafdd.params import load_params, params_from_dict, params_to_toml


def _raw() -> dict:
    return tomllib.loads(resources.files("ehafdd").joinpath("data/thesis.toml").read_text())


def test_table_6_1_to_6_3_values(params):
    # Table 6-1 (text; Dp unit printed as m^3/s is m^3/rad, errata A12)
    a = params.actuator
    assert (a.pump_displacement, a.piston_area, a.chamber_volume, a.mass) == (5.57e-7, 1.52e-3, 1.08e-3, 7.38)
    assert a.sample_time == 1e-4
    assert 2.07e8 <= a.bulk_modulus <= 2.1e8
    # Table 6-2 and 6-3 by condition number (Table 6-4)
    assert params.condition(3).leakage.coefficient == 6.01e-11
    assert params.condition(2).leakage.offset == 1.38e-5
    assert params.condition(5).friction.a1 == 4.46e6
    assert params.condition(4).friction.a2 == -7.44e3
    assert params.condition(9).friction.a3 == 551.0


def test_table_6_2_agrees_with_table_5_2_to_rounding(params):
    # Table 5-2 (4 significant digits) rounds to Table 6-2 (3 digits)
    t52 = {"normal": (4.784e-12, 2.413e-6), "minor": (2.523e-11, 1.382e-5), "major": (6.006e-11, 1.465e-5)}
    for name, (lt, q0) in t52.items():
        lv = params.leakage[name]
        assert lv.coefficient == pytest.approx(lt, rel=5e-3)
        assert lv.offset == pytest.approx(q0, rel=5e-3)


def test_nine_conditions_table_6_4_and_4_3(params):
    names = [c.name for c in params.conditions]
    assert names[0] == "Normal" and names[8] == "Major Leakage and Major Friction"
    assert [c.number for c in params.conditions] == list(range(1, 10))
    # Table 4-3 valve settings
    expected = [(10, 0), (2, 0), (1.75, 0), (10, 2.3), (10, 2.5), (2, 2.3), (2, 2.5), (1.75, 2.3), (1.75, 2.5)]
    assert [c.valve_volts for c in params.conditions] == expected
    assert params.condition_by_valves(1.75, 2.3).number == 8
    assert params.condition_by_valves(1.8, 0.0) is None


def test_filter_settings_section_6(params):
    f = params.filters
    np.testing.assert_allclose(f.initial_mode_probabilities, [0.9] + [0.0125] * 8)
    assert f.transition_matrix[0, 0] == 0.98 and f.transition_matrix[0, 1] == pytest.approx(0.0025)
    np.testing.assert_allclose(f.transition_matrix.sum(axis=1), 1.0, rtol=0, atol=1e-15)
    np.testing.assert_array_equal(np.diag(f.process_noise_cov), [1e-12, 1e-10, 1e-9, 1e6])
    np.testing.assert_array_equal(f.psi_fbl, 1000 * f.psi_max)  # "1000 times psi_max"
    assert f.measurement_cov("ekf", True).shape == (2, 2)
    np.testing.assert_array_equal(np.diag(f.measurement_cov("svsf", False)), [1e-12, 7.0198e-5, 7.0039e-4, 2.7254e9])
    assert not f.process_noise_cov.flags.writeable


def test_mode_array_columns(params):
    m = params.mode_array()
    assert m.shape == (9, 7)
    # MinL + MajF; no orifice term in the thesis set (eq. 6-5), default transition pressure
    np.testing.assert_array_equal(m[6], [4.46e6, 1.86e4, 551.0, 2.52e-11, 1.38e-5, 0.0, 5.0e3])


def test_round_trip(params, tmp_path):
    path = tmp_path / "p.toml"
    path.write_text(params_to_toml(params))
    back = load_params(path)
    assert back.actuator == params.actuator
    assert back.conditions == params.conditions
    for name in ("initial_mode_probabilities", "transition_matrix", "process_noise_cov", "psi_max", "psi_fbl"):
        np.testing.assert_array_equal(getattr(back.filters, name), getattr(params.filters, name))
    for k, R in params.filters.measurement_noise_cov.items():
        np.testing.assert_array_equal(back.filters.measurement_noise_cov[k], R)


@pytest.mark.parametrize(
    ("mutate", "key"),
    [
        (lambda d: d["actuator"].__setitem__("chamber_volume_m3", -1.0), "actuator.chamber_volume_m3"),
        (lambda d: d["actuator"].pop("mass_kg"), "actuator.mass_kg"),
        (lambda d: d["actuator"].__setitem__("piston_area_m2", "big"), "actuator.piston_area_m2"),
        (lambda d: d["filters"].__setitem__("transition_matrix", [[0.5] * 9] * 9), "filters.transition_matrix"),
        (lambda d: d["filters"].__setitem__("stay_probability", 1.5), "filters.stay_probability"),
        (lambda d: d["filters"].__setitem__("process_noise_diag", [1.0, -1.0, 1.0, 1.0]), "filters.process_noise_diag"),
        (lambda d: d["filters"].__setitem__("process_noise_diag", [1.0, 1.0]), "filters.process_noise_diag"),
        (
            lambda d: d["filters"].__setitem__(
                "process_noise_cov", [[1, 2, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]]
            ),
            "filters.process_noise_cov",
        ),
        (
            lambda d: d["filters"].__setitem__(
                "process_noise_cov", [[1, 2, 0, 0], [2, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]]
            ),
            "filters.process_noise_cov",
        ),
        (
            lambda d: d["filters"].__setitem__("initial_mode_probabilities", [0.5] * 9),
            "filters.initial_mode_probabilities",
        ),
        (lambda d: d["condition"][2].__setitem__("leakage", "huge"), "condition[2].leakage"),
        (lambda d: d["condition"][4].__setitem__("number", 7), "condition[4].number"),
        (lambda d: d["filters"].__setitem__("svsf_memory", 1.0), "filters.svsf_memory"),
        (lambda d: d["filters"]["measurement_noise_diag"].pop("svsf_filtered"), "svsf_filtered"),
    ],
)
def test_bad_values_name_the_key(mutate, key):
    d = _raw()
    mutate(d)
    with pytest.raises(ParameterError) as exc:
        params_from_dict(d, "bad.toml")
    msg = str(exc.value)
    assert key in msg and "bad.toml" in msg and "\n" not in msg


def test_bad_files(tmp_path):
    with pytest.raises(ParameterError, match="no such parameter file"):
        load_params(tmp_path / "missing.toml")
    p = tmp_path / "broken.toml"
    p.write_text("[actuator\nmass = 1")
    with pytest.raises(ParameterError, match="not valid TOML"):
        load_params(p)


def test_full_transition_matrix_accepted(tmp_path):
    d = _raw()
    pi = np.full((9, 9), 0.01)
    np.fill_diagonal(pi, 0.92)
    d["filters"]["transition_matrix"] = pi.tolist()
    p = params_from_dict(d)
    np.testing.assert_array_equal(p.filters.transition_matrix, pi)


def test_friction_force_eq_6_2(params):
    f = params.friction["major"]
    v = 0.02
    assert f.force(v) == pytest.approx(1.86e4 * v + 4.46e6 * v * v + 551.0)
    assert f.force(-v) == pytest.approx(-f.force(v))
