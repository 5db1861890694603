"""The laminar + orifice leakage law of the bank: model, Jacobian, steady state, fit, file.

Independent references: central finite differences (Jacobian), the flow and force balances
(steady state), the model stepped to rest (fixed points), the rig simulator's own leakage
constants (the fit recovers them), a synthetic law with known coefficients.
"""

from __future__ import annotations

import tomllib
from importlib import resources

import numpy as np
import pandas as pd
import pytest

from ehafdd.cli import main
from ehafdd.errors import ParameterError
from ehafdd.evaluation.identified import plant_identified_params, steady_points
from ehafdd.identify import fit_orifice_leakage
from ehafdd.model import ModelConfig, jacobian, leakage_flow, steady_state, transition
from ehafdd.params import load_params, params_from_dict, params_to_toml
from ehafdd.plant import RigParams, rig_steady_state
from ehafdd.plant._kernel import leak_area

SCHEMES = [ModelConfig("euler"), ModelConfig("implicit"), ModelConfig("substep", 7)]


@pytest.fixture(scope="module")
def orifice():
    text = resources.files("ehafdd").joinpath("data/plant_identified_orifice.toml").read_text(encoding="utf-8")
    return params_from_dict(tomllib.loads(text), "plant_identified_orifice.toml")


def _random_states(rng, n):
    x = np.empty((n, 4))
    x[:, 0] = rng.uniform(-0.05, 0.05, n)
    x[:, 1] = rng.choice([-1.0, 1.0], n) * rng.uniform(1e-3, 0.04, n)
    # accelerations that put the pressure of eq. (6-3) on both sides of the 5 kPa transition
    x[:, 2] = rng.uniform(-60.0, 60.0, n)
    x[:, 3] = rng.choice([-1.0, 1.0], n) * rng.uniform(1e4, 3e6, n)
    return x


def test_law_shape():
    """sq: slope 1/sqrt(pt) at 0, the signed square root far above pt, odd."""
    pt = 5e3
    h = 1e-3
    slope = (leakage_flow(h, 0.0, 0.0, 1.0, pt) - leakage_flow(-h, 0.0, 0.0, 1.0, pt)) / (2 * h)
    assert slope == pytest.approx(1 / np.sqrt(pt), rel=1e-9)
    p = np.array([1e6, -3e6])
    np.testing.assert_allclose(leakage_flow(p, 0.0, 0.0, 1.0, pt), np.sign(p) * np.sqrt(np.abs(p)), rtol=1e-5)
    np.testing.assert_allclose(leakage_flow(p, 2e-12, 1e-6, 0.0, pt), 2e-12 * p + np.sign(p) * 1e-6, rtol=1e-15)


def test_eq_6_5_is_the_zero_orifice_case(params, rng):
    """Five coefficients (the first release's packing) and seven with Ko = 0 give the same bits."""
    x = _random_states(rng, 50)
    om = rng.uniform(-120, 120, 50)
    c7 = params.mode_array()
    assert np.all(c7[:, 5] == 0.0)
    for cfg in SCHEMES:
        for k in range(9):
            assert np.array_equal(transition(x, om, c7[k, :5], params.actuator, cfg),
                                  transition(x, om, c7[k], params.actuator, cfg))  # fmt: skip
            assert np.array_equal(jacobian(x, om, c7[k, :5], params.actuator, cfg),
                                  jacobian(x, om, c7[k], params.actuator, cfg))  # fmt: skip
    with pytest.raises(ParameterError):
        transition(x, om, c7[0, :6], params.actuator)


@pytest.mark.parametrize("config", SCHEMES, ids=lambda c: c.scheme)
def test_jacobian_matches_central_differences(orifice, rng, config):
    x = _random_states(rng, 60)
    omega = rng.uniform(-120, 120, 60)
    scale = np.array([1e-2, 1e-2, 1.0, 1e6])
    for cond in orifice.conditions:
        J = jacobian(x, omega, cond, orifice.actuator, config)
        assert np.all(J[:, :, 3] == 0.0)  # the orifice term reads P of eq. (6-3), not x4
        for j in range(4):
            h = 1e-6 * scale[j]
            dx = np.zeros(4)
            dx[j] = h
            fd = (transition(x + dx, omega, cond, orifice.actuator, config)
                  - transition(x - dx, omega, cond, orifice.actuator, config)) / (2 * h)  # fmt: skip
            np.testing.assert_allclose(J[:, :, j], fd, rtol=1e-6, atol=1e-9 * np.abs(fd).max() + 1e-12)


def test_orifice_term_changes_the_model(orifice, rng):
    x = _random_states(rng, 20)
    c = orifice.mode_array()[2]
    none = c.copy()
    none[5] = 0.0
    f1 = transition(x, 94.25, c, orifice.actuator)
    f0 = transition(x, 94.25, none, orifice.actuator)
    # only the acceleration row feels the leakage
    assert np.array_equal(f1[:, [0, 1, 3]], f0[:, [0, 1, 3]]) and np.all(f1[:, 2] != f0[:, 2])


@pytest.mark.parametrize("omega", [94.25, -150.0, 30.0, 15.0])
def test_steady_state_balances(orifice, omega):
    a = orifice.actuator
    for cond in orifice.conditions:
        ss = steady_state(omega, cond, a)
        lk = cond.leakage
        leak = float(leakage_flow(ss.delta_p_pa, lk.coefficient, lk.offset, lk.orifice_coefficient,
                                  lk.orifice_transition))  # fmt: skip
        assert ss.leakage_flow_m3_s == pytest.approx(leak, rel=1e-12)
        # flow balance Dp omega = A v + Q_L(dP)
        assert a.piston_area * ss.velocity_m_s + leak == pytest.approx(a.pump_displacement * omega, rel=1e-9)
        if ss.stalled:
            assert ss.velocity_m_s == 0.0 and abs(ss.delta_p_pa) <= cond.friction.a3 / a.piston_area
        else:
            assert ss.delta_p_pa * a.piston_area == pytest.approx(float(cond.friction.force(ss.velocity_m_s)), rel=1e-9)


def test_model_settles_to_its_steady_state(orifice):
    """All nine modes stepped together for 8 s (> 14 time constants, test_model) at constant speed."""
    coeffs = orifice.mode_array()
    omega = 94.25
    x = np.zeros((9, 4))
    for _ in range(80000):
        x = transition(x, omega, coeffs, orifice.actuator)
    for i, cond in enumerate(orifice.conditions):
        ss = steady_state(omega, cond, orifice.actuator)
        assert x[i, 1] == pytest.approx(ss.velocity_m_s, rel=1e-6)
        assert x[i, 3] == pytest.approx(ss.delta_p_pa, rel=1e-5)


def test_fit_recovers_a_known_law(params):
    """Steady points made from a known laminar + orifice law: the fit returns its coefficients."""
    a = params.actuator
    Lt, Ko, pt = 3e-12, 2.5e-8, 5e3
    dp = np.linspace(2e4, 2e6, 15)
    v = np.linspace(0.002, 0.04, 15)
    q = Lt * dp + Ko * dp / (dp * dp + pt * pt) ** 0.25
    omega = (q + a.piston_area * v) / a.pump_displacement
    fit = fit_orifice_leakage(pd.DataFrame({"omega_cmd": omega, "velocity_m_s": v, "delta_p_pa": dp}), a, pt)
    assert fit.coefficient == pytest.approx(Lt, rel=1e-9)
    assert fit.orifice_coefficient == pytest.approx(Ko, rel=1e-9)
    assert fit.r2 == pytest.approx(1.0, abs=1e-12)
    np.testing.assert_allclose(fit.to_pandas()["fit_m3_s"], q, rtol=1e-9)


def test_fit_on_the_rig_recovers_its_leakage_constants(params):
    """The rig leaks through the pump (laminar + orifice), the case drain (laminar) and the needle
    valve (orifice, Cd A_L(V) sqrt(2/rho)): the fitted Lt and Ko are those sums."""
    rig = RigParams()
    pv = rig.vector()
    fric_volts = sorted({lvl.valve_volts for lvl in params.friction.values()})
    for name, lvl in params.leakage.items():
        pts = pd.concat([steady_points(lvl.valve_volts, fv) for fv in fric_volts], ignore_index=True)
        fit = fit_orifice_leakage(pts, params.actuator, rig.orifice_transition_pa)
        ko = rig.pump_crossport_orifice + rig.discharge_coefficient * leak_area(lvl.valve_volts, pv) * np.sqrt(
            2 / rig.oil_density
        )
        assert fit.orifice_coefficient == pytest.approx(ko, rel=1e-3), name
        assert fit.coefficient == pytest.approx(rig.pump_crossport_laminar + rig.case_drain, rel=5e-3), name


def test_orifice_bank_follows_the_rig_closer(params, orifice):
    """Steady states of the nine conditions at 15-150 rad/s: the orifice bank against the rig,
    and the eq. (6-5) bank identified on the same points."""
    linear = plant_identified_params(params)
    ev = {"linear": [], "orifice": []}
    ep = {"linear": [], "orifice": []}
    for k, cond in enumerate(params.conditions):
        lv, fv = cond.valve_volts
        for w in (15.0, 20.0, 30.0, 40.0, 60.0, 80.0, 100.0, 125.0, 150.0):
            r = rig_steady_state(w, lv, fv)
            for name, p in (("linear", linear), ("orifice", orifice)):
                s = steady_state(w, p.conditions[k], p.actuator)
                ev[name].append(s.velocity_m_s - r.velocity_m_s)
                ep[name].append(s.delta_p_pa - r.delta_p_pa)
    rms = {n: (np.sqrt(np.mean(np.square(ev[n]))), np.sqrt(np.mean(np.square(ep[n])))) for n in ev}
    # measured: velocity 0.60 -> 0.31 mm/s, pressure 27.4 -> 14.8 kPa
    assert rms["orifice"][0] < 0.6 * rms["linear"][0]
    assert rms["orifice"][1] < 0.6 * rms["linear"][1]


def test_packaged_orifice_bank_regenerates(orifice, tmp_path, capsys):
    """The shipped file is what `ehafdd calibrate --bank-params F --leakage-law orifice` writes."""
    out = tmp_path / "bank.toml"
    assert main(["calibrate", "--bank-params", str(out), "--leakage-law", "orifice"]) == 0
    capsys.readouterr()
    new = load_params(out)
    for name, lvl in orifice.leakage.items():
        n = new.leakage[name]
        np.testing.assert_allclose([n.coefficient, n.orifice_coefficient], [lvl.coefficient, lvl.orifice_coefficient],
                                   rtol=1e-9)  # fmt: skip
        assert n.offset == 0.0 and n.orifice_transition == RigParams().orifice_transition_pa
    for name, lvl in orifice.friction.items():
        f = new.friction[name]
        np.testing.assert_allclose([f.a1, f.a2, f.a3], [lvl.a1, lvl.a2, lvl.a3], rtol=1e-9)
    assert new.leakage_law == "orifice" and new.name.endswith("+plant-identified-orifice")


def test_parameter_file_fields(params, orifice, tmp_path):
    assert params.leakage_law == "linear"
    # eq. (6-5) files are written without the orifice keys (unchanged), orifice files with them
    assert "orifice" not in params_to_toml(params)
    text = params_to_toml(orifice)
    assert text.count("orifice_coefficient_m3_per_s_sqrt_pa") == 3
    path = tmp_path / "o.toml"
    path.write_text(text)
    back = load_params(path)
    assert back.conditions == orifice.conditions
    np.testing.assert_array_equal(back.mode_array(), orifice.mode_array())
    with pytest.raises(ParameterError, match="orifice_coefficient"):
        path.write_text(
            text.replace("orifice_coefficient_m3_per_s_sqrt_pa = ", "orifice_coefficient_m3_per_s_sqrt_pa = -", 1)
        )
        load_params(path)
    with pytest.raises(ParameterError, match="orifice_transition"):
        params.leakage["minor"].replace(orifice_transition=0.0)
    p2 = params.with_leakage("minor", orifice_coefficient=1e-8)
    assert p2.leakage_law == "orifice" and p2.condition(6).coefficients()[5] == 1e-8
    with pytest.raises(ParameterError):
        plant_identified_params(params, leakage_law="cubic")


def test_docs_steady_state_table_is_current():
    """The leakage-law table of docs/model.md is what docs/tools/leakage_law_map.py prints."""
    import importlib.util
    import pathlib

    root = pathlib.Path(__file__).resolve().parents[1]
    spec = importlib.util.spec_from_file_location("leakage_law_map", root / "docs" / "tools" / "leakage_law_map.py")
    assert spec is not None and spec.loader is not None
    tool = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(tool)
    conds, m = tool.steady_map()
    page = (root / "docs" / "model.md").read_text(encoding="utf-8")
    assert tool.markdown(conds, m) in page
