"""Actuator disturbances outside the nine: schema, labels and physics against the steady solver."""

from __future__ import annotations

import numpy as np
import pytest

from ehafdd.errors import ScenarioError
from ehafdd.plant import RigParams, simulate
from ehafdd.plant._kernel import check_flow, crossport_flow, effective_bulk_modulus, leak_flow, relief_flow
from ehafdd.plant.steady import rig_steady_state
from ehafdd.scenarios import scenario_from_dict
from ehafdd.scenarios.disturbances import Disturbance, disturbance_rows

SPEED = 94.25


def _scn(dist: list[dict], duration: float = 1.5, speed: float = SPEED, period: float = 1e3) -> dict:
    d: dict = {
        "input": {"kind": "steps", "amplitude_rad_s": speed, "period_s": period},
        "segment": [{"duration_s": duration, "condition": 1}],
    }
    if dist:
        d["disturbance"] = dist
    return d


def _sim(dist: list[dict], **kw):
    return simulate(scenario_from_dict(_scn(dist, **kw)), noise=False)


@pytest.fixture(scope="module")
def clean():
    return _sim([])


# ------------------------------------------------------------------ schema


@pytest.mark.parametrize(
    ("entry", "msg"),
    [
        ({"kind": "lod", "start_s": 0, "value": 1.0}, "did you mean 'load'"),
        ({"kind": "load", "start_s": 0, "value": 1.0, "duraton_s": 1}, "did you mean 'duration_s'"),
        ({"kind": "load", "start_s": 0}, "missing key 'value'"),
        ({"kind": "load", "start_s": -1, "value": 1.0}, "start_s: must be >= 0"),
        ({"kind": "load", "start_s": 0, "value": 1.0, "chamber": "a"}, "external_leak' only"),
        ({"kind": "air", "start_s": 0, "value": 0.01, "ramp_s": 0.1}, "kind 'load' only"),
        ({"kind": "external_leak", "start_s": 0, "value": -1e-12}, "value: must be in"),
        ({"kind": "external_leak", "start_s": 0, "value": 1e-12, "chamber": "c"}, "chamber: must be"),
        ({"kind": "external_leak", "start_s": 0, "value": 1e-12, "law": "turbulent"}, "law: must be"),
        ({"kind": "air", "start_s": 0, "value": 0.9}, "value: must be in [0, 0.5]"),
        ({"kind": "load", "start_s": 0, "value": float("nan")}, "finite"),
        ({"kind": "load", "start_s": 0, "value": 1.0, "duration_s": 0}, "duration_s: must be > 0"),
    ],
)
def test_schema_refuses_bad_entries(entry, msg):
    with pytest.raises(ScenarioError, match=None) as e:
        scenario_from_dict(_scn([entry]), source="f.toml")
    assert msg in str(e.value) and "f.toml: disturbance[0]" in str(e.value)


def test_lumped_plant_refuses_disturbances():
    sc = scenario_from_dict(_scn([{"kind": "load", "start_s": 0.1, "value": 100.0}], duration=0.2))
    with pytest.raises(ScenarioError, match="lumped plant"):
        simulate(sc, plant="lumped")


def test_rows_ramp_overlap_and_air():
    ds = [
        Disturbance("load", 0.1, 100.0, duration_s=0.3, ramp_s=0.1),
        Disturbance("load", 0.2, 50.0),
        Disturbance("external_leak", 0.0, 2e-12, chamber="b", law="orifice"),
        Disturbance("air", 0.3, 0.02, duration_s=0.1),
    ]
    t = np.array([0.0, 0.15, 0.25, 0.35, 0.45])
    r = disturbance_rows(ds, t)
    np.testing.assert_allclose(r[:, 0], [0.0, 50.0, 150.0, 150.0, 50.0])
    np.testing.assert_allclose(r[:, 4], 2e-12)
    np.testing.assert_allclose(r[:, [1, 2, 3]], 0.0)
    np.testing.assert_allclose(r[:, 5], [-1, -1, -1, 0.02, -1])


# ------------------------------------------------------------------ labels and causality


def test_labels_minus_one_and_run_unchanged_before_onset(clean):
    r = _sim([{"kind": "load", "start_s": 0.5, "value": -600.0, "duration_s": 0.5}])
    on = (r.t >= 0.5 - 1e-12) & (r.t < 1.0 - 1e-12)
    assert set(r.condition[on]) == {-1} and set(r.condition[~on]) == {1}
    before = r.t < 0.5 - 1e-12
    for name in ("position_true_m", "p_a_true_pa", "p_b_true_pa", "velocity_m_s"):
        np.testing.assert_array_equal(getattr(r, name)[before], getattr(clean, name)[before])
    assert not np.array_equal(r.p_a_true_pa[on], clean.p_a_true_pa[on])


# ------------------------------------------------------------------ physics


@pytest.mark.parametrize("force", [-800.0, 300.0])
def test_load_steady_state_matches_the_algebraic_solver(clean, force):
    """Under a constant load F the run ends on the steady state of A dP = F_f(v) - F and the flow
    balance; dP moves by -F/A (plus the friction change), v only through the leakage slope."""
    r = _sim([{"kind": "load", "start_s": 0.0, "value": force}])
    ss = rig_steady_state(SPEED, 10.0, 0.0, load_n=force)
    v, dp = r.velocity_m_s[-1], r.delta_p_true_pa[-1]
    assert v == pytest.approx(ss.velocity_m_s, rel=1e-6)
    assert dp == pytest.approx(ss.delta_p_pa, rel=1e-6)
    rig = RigParams()
    # force balance, independent of the solver: A dP - F_f(v) + F = 0 at rest acceleration
    assert rig.piston_area * dp - r.friction_force_n[-1] + force == pytest.approx(0.0, abs=1e-3)
    # the velocity changes only through the pressure-dependent leakage: the extra pump
    # cross-port, needle-valve and case-drain flow at the new dP does not reach the piston
    dp0 = clean.delta_p_true_pa[-1]
    dq = (
        float(rig.pump_leakage_flow(dp) - rig.pump_leakage_flow(dp0))
        + float(rig.leak_valve_flow(dp, 10.0) - rig.leak_valve_flow(dp0, 10.0))
        + rig.case_drain * (dp - dp0)
    )
    assert v - clean.velocity_m_s[-1] == pytest.approx(-dq / rig.piston_area, rel=0.02)
    assert dp - dp0 == pytest.approx(-force / rig.piston_area, rel=0.05)


@pytest.mark.parametrize(
    ("chamber", "law", "g"), [("a", "laminar", 3e-12), ("a", "orifice", 2e-9), ("b", "laminar", 3e-12)]
)
def test_external_leak_reduces_velocity_by_q_over_a(clean, chamber, law, g):
    r = _sim([{"kind": "external_leak", "start_s": 0.0, "value": g, "chamber": chamber, "law": law}])
    rig = RigParams()
    pr = rig.accumulator_pressure
    pc = (r.p_a_true_pa if chamber == "a" else r.p_b_true_pa)[-1]
    q = g * (pc - pr) if law == "laminar" else g * np.sign(pc - pr) * np.sqrt(abs(pc - pr))
    dv = r.velocity_m_s[-1] - clean.velocity_m_s[-1]
    if chamber == "a":  # the high side: the lost flow does not reach the piston
        assert q > 1e-7
        assert dv == pytest.approx(-q / rig.piston_area, rel=0.02)
        lk = (g, 0.0) if law == "laminar" else (0.0, g)
        ss = rig_steady_state(SPEED, 10.0, 0.0, leak_a=lk)
        assert r.velocity_m_s[-1] == pytest.approx(ss.velocity_m_s, rel=1e-6)
        assert r.delta_p_true_pa[-1] == pytest.approx(ss.delta_p_pa, rel=1e-6)
    else:  # the low side sits at the accumulator pressure: hardly any flow, hardly any change
        assert abs(q) < 1e-3 * rig.piston_area * clean.velocity_m_s[-1]
        assert abs(dv) < 1e-3 * clean.velocity_m_s[-1]
        ss = rig_steady_state(SPEED, 10.0, 0.0, leak_b=(g, 0.0))
        assert r.velocity_m_s[-1] == pytest.approx(ss.velocity_m_s, rel=1e-6)


def test_air_fraction_sets_the_chamber_modulus_seen_in_the_pressure_build_up():
    """More entrained air: the chamber modulus inferred from the simulated pressure build-up
    (V dP_a/dt over the net inflow) follows the air law at the new fraction."""
    air = 0.02
    r = simulate(
        scenario_from_dict(_scn([{"kind": "air", "start_s": 0.0, "value": air}], duration=0.05, period=10.0)),
        noise=False,
    )
    assert set(r.condition) == {-1}
    rig = RigParams()
    p = rig.vector()
    pa, pb, v, wm = r.p_a_true_pa, r.p_b_true_pa, r.velocity_m_s, r.omega_motor_rad_s
    fs = r.sample_rate_hz
    k = np.arange(20, len(pa) - 2)
    dpa = (pa[k + 1] - pa[k - 1]) * fs / 2
    dp = pa[k] - pb[k]
    q = np.array(
        [
            rig.pump_displacement * wm[i]
            - crossport_flow(dp[j], p)
            - rig.case_drain * (pa[i] - rig.accumulator_pressure)
            + check_flow(pa[i], p)
            - rig.piston_area * v[i]
            - leak_flow(dp[j], 10.0, p)
            - relief_flow(dp[j], p)
            for j, i in enumerate(k)
        ]
    )
    vol = rig.chamber_volume + rig.piston_area * r.position_true_m[k]
    sel = q > 0.2 * np.max(q)
    beta_sim = vol[sel] * dpa[sel] / q[sel]
    pdis = p.copy()
    pdis[list(RigParams.__dataclass_fields__).index("air_fraction")] = air
    beta_law = np.array([effective_bulk_modulus(x, pdis) for x in pa[k][sel]])
    beta_rig = np.array([effective_bulk_modulus(x, p) for x in pa[k][sel]])
    assert sel.sum() > 50
    np.testing.assert_allclose(beta_sim, beta_law, rtol=0.03)
    assert np.all(beta_law < 0.5 * beta_rig)  # the disturbance is large against the rig's own air


def test_disturbed_log_round_trips_through_the_reader(tmp_path):
    from ehafdd.io import read_log
    from ehafdd.plant.simulation import write_run

    sc = scenario_from_dict(_scn([{"kind": "load", "start_s": 0.2, "value": -500.0, "duration_s": 0.1}], duration=0.4))
    path = tmp_path / "run.csv"
    write_run(simulate(sc, seed=1), path)
    df = read_log(path)
    assert set(np.unique(df["condition"])) == {-1, 1}
