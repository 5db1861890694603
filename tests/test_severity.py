"""Severity estimation: closed-form steady states, synthetic exact data, streaming, Test 3 on the rig."""

from __future__ import annotations

import dataclasses

import numpy as np
import pandas as pd
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from ehafdd.errors import EhafddError, ParameterError
from ehafdd.model import steady_state
from ehafdd.severity import (
    SEVERITY_COLUMNS,
    SeverityEstimator,
    SeverityModel,
    SeveritySettings,
    estimate_severity,
    steady_velocity,
)


def _condition(params, leakage: float, offset: float | None = None, friction=None):
    """A copy of condition 1 with a leakage coefficient (and optionally friction coefficients)."""
    c = params.condition(1)
    leak = dataclasses.replace(c.leakage, coefficient=leakage, offset=c.leakage.offset if offset is None else offset)
    fr = (
        c.friction
        if friction is None
        else dataclasses.replace(c.friction, a1=friction[0], a2=friction[1], a3=friction[2])
    )
    return dataclasses.replace(c, leakage=leak, friction=fr)


def test_steady_velocity_matches_model_steady_state(params):
    """The vectorised quadratic equals model.steady_state (scalar closed form) for all nine conditions."""
    act = params.actuator
    for c in params.conditions:
        for w in (-140.0, -60.0, -20.0, 5.0, 20.0, 42.0, 94.25, 150.0):
            ref = steady_state(w, c, act).velocity_m_s
            got = steady_velocity(
                w,
                c.leakage.coefficient,
                c.leakage.offset,
                np.array([c.friction.a1, c.friction.a2, c.friction.a3]),
                act.pump_displacement,
                act.piston_area,
            )
            assert float(got) == pytest.approx(ref, rel=1e-9, abs=1e-12), (c.number, w)


def _steady_log(params, cond, omegas, seconds=2.0, fs=1e4):
    """Noise-free log sitting at the eq. (6-4) steady state of ``cond`` at each pump speed in turn."""
    t_all, w_all, x_all, p_all = [], [], [], []
    x0, t0 = 0.0, 0.0
    n = int(seconds * fs)
    for w in omegas:
        ss = steady_state(w, cond, params.actuator)
        t = t0 + np.arange(n) / fs
        t_all.append(t)
        w_all.append(np.full(n, w))
        x_all.append(x0 + ss.velocity_m_s * (t - t0))
        p_all.append(np.full(n, ss.delta_p_pa))
        x0 = x_all[-1][-1] + ss.velocity_m_s / fs
        t0 = t[-1] + 1 / fs
    return pd.DataFrame(
        {
            "t": np.concatenate(t_all),
            "omega_cmd": np.concatenate(w_all),
            "position_m": np.concatenate(x_all),
            "delta_p_pa": np.concatenate(p_all),
        }
    )


@pytest.mark.parametrize("excess", [0.0, 2.0e-11, 6.0e-11, 1.2e-10])
def test_leakage_percentage_on_exact_steady_data(params, excess):
    """Recovered excess conductance and leakage % equal the closed form 1 - v / v_normal (Table 6-20)."""
    base = params.condition(1)
    cond = _condition(params, base.leakage.coefficient + excess)
    run = _steady_log(params, cond, [94.25, 60.0, 120.0])
    res = estimate_severity(run, params)
    g = res.excess_leakage_m3_per_s_pa[-1]
    assert g == pytest.approx(excess, abs=2e-13 + 0.01 * excess)
    for w, sl in ((94.25, slice(15000, 20000)), (120.0, slice(55000, 60000))):
        v = steady_state(w, cond, params.actuator).velocity_m_s
        vn = steady_state(w, base, params.actuator).velocity_m_s
        expect = 100.0 * (1.0 - v / vn)
        assert np.nanmedian(res.columns["leakage_pct"][sl]) == pytest.approx(expect, abs=0.3), w
    v_ref = steady_state(94.25, cond, params.actuator).velocity_m_s
    vn_ref = steady_state(94.25, base, params.actuator).velocity_m_s
    assert res.columns["leakage_pct_ref"][-1] == pytest.approx(100 * (1 - v_ref / vn_ref), abs=0.3)


def test_friction_excess_law_recovered(params):
    """A law of eq. (6-2) with excess quadratic and viscous terms over the normal level, seen at
    two speeds, is recovered exactly at 20 mm/s (the estimator's own law: no shape error)."""
    n = params.friction["normal"]
    law = (n.a1 + 2.0e6, n.a2 + 5.0e3, n.a3)
    cond = _condition(params, params.condition(1).leakage.coefficient, friction=law)
    run = _steady_log(params, cond, [94.25, -60.0, 120.0, -94.25], seconds=3.0)
    res = estimate_severity(run, params)
    v = 0.02
    expect = law[1] * v + law[0] * v * v + law[2]
    assert res.columns["friction_force_n"][-1] == pytest.approx(expect, rel=0.005)
    # the one-sigma band is honest: the error is within three of them
    assert abs(res.columns["friction_force_n"][-1] - expect) < 3 * res.columns["friction_force_sd_n"][-1] + 1.0


def test_friction_between_named_levels(params):
    """A friction law halfway between minor and major (index 1.5) is recovered at 20 mm/s
    (within 2 %: its Coulomb term differs from the normal level's, which the excess law
    cannot represent; seen over the speeds a random-step duty cycle covers)."""
    fmin, fmaj = params.friction["minor"], params.friction["major"]
    mid = tuple(0.5 * (getattr(fmin, k) + getattr(fmaj, k)) for k in ("a1", "a2", "a3"))
    cond = _condition(params, params.condition(1).leakage.coefficient, friction=mid)
    run = _steady_log(params, cond, [94.25, -60.0, 120.0, -94.25], seconds=3.0)
    res = estimate_severity(run, params)
    v = 0.02
    expect = mid[1] * v + mid[0] * v * v + mid[2]  # eq. (6-2) by hand
    assert res.columns["friction_force_n"][-1] == pytest.approx(expect, rel=0.02)
    assert res.friction_index[-1] == pytest.approx(1.5, abs=0.05)


def test_stalled_and_slow_give_nan(params):
    """Below the stated speed threshold leakage_pct is NaN; a stalled piston has no friction estimate."""
    n = 20000
    t = np.arange(n) * 1e-4
    run = pd.DataFrame({"t": t, "omega_cmd": np.full(n, 5.0), "position_m": np.zeros(n), "delta_p_pa": np.full(n, 1e5)})
    res = estimate_severity(run, params)
    assert np.isnan(res.columns["leakage_pct"]).all()
    assert np.isnan(res.columns["friction_force_n"]).all()


@settings(max_examples=15, deadline=None)
@given(chunk=st.integers(min_value=7, max_value=30000))
def test_chunked_equals_batch(params, chunk):
    """Streaming in chunks of any size gives exactly the batch result."""
    cond = _condition(params, params.condition(1).leakage.coefficient + 4e-11)
    run = _steady_log(params, cond, [94.25, -70.0, 110.0], seconds=1.5)
    rng = np.random.default_rng(0)
    run["position_m"] += rng.normal(0, 1e-6, len(run))
    run["delta_p_pa"] += rng.normal(0, 5e4, len(run))
    a = estimate_severity(run, params)
    b = estimate_severity(run, params, chunk_size=chunk)
    for k in SEVERITY_COLUMNS:
        np.testing.assert_array_equal(a.columns[k], b.columns[k])


def test_reference_and_compiled_recursion_agree(params):
    """The numba recursion is the very Python function compiled: same numbers."""
    from ehafdd import severity as sv

    cond = _condition(params, params.condition(1).leakage.coefficient + 4e-11)
    run = _steady_log(params, cond, [94.25, -70.0], seconds=1.0)
    run["delta_p_pa"] += np.random.default_rng(1).normal(0, 5e4, len(run))
    fast = estimate_severity(run, params)
    orig = sv._recursion
    try:
        sv._recursion = sv._recursion_py
        ref = estimate_severity(run, params)
    finally:
        sv._recursion = orig
    for k in SEVERITY_COLUMNS:
        np.testing.assert_allclose(fast.columns[k], ref.columns[k], rtol=1e-12, atol=1e-12)


def test_missing_samples_do_not_poison(params):
    """Blocks with NaN samples are skipped, estimates stay finite."""
    cond = _condition(params, params.condition(1).leakage.coefficient + 4e-11)
    run = _steady_log(params, cond, [94.25], seconds=2.0)
    run.loc[5000:5100, "delta_p_pa"] = np.nan
    res = estimate_severity(run, params)
    assert np.isfinite(res.columns["leakage_pct"][-1000:]).all()


def test_settings_validation():
    with pytest.raises(ParameterError, match="block_s"):
        SeveritySettings(block_s=0.0)
    with pytest.raises(ParameterError, match="change_blocks"):
        SeveritySettings(change_blocks=0)
    with pytest.raises(ParameterError, match="min_speed_rad_s"):
        SeveritySettings(min_speed_rad_s=float("nan"))
    assert SeveritySettings().replace(block_s=0.02).block_s == 0.02


def test_model_equality_and_hash(params):
    a, b = SeverityModel.from_params(params), SeverityModel.from_params(params)
    assert a == b and hash(a) == hash(b)


def test_bad_input_lengths():
    est = SeverityEstimator()
    with pytest.raises(EhafddError, match="one length"):
        est.update([0.0, 1e-4], [1.0], [0.0], [0.0])
    with pytest.raises(EhafddError, match="omega_cmd"):
        estimate_severity(pd.DataFrame({"t": [0.0]}))


def test_test3_leakage_percentage_against_velocity(params):
    """Test 3 on the rig: per valve level within 4 points of 1 - v/v(10 V) of the same run (target)."""
    from ehafdd.plant import simulate

    run = simulate("test3", plant="rig", seed=0).to_pandas()
    res = estimate_severity(run, params)
    t = run["t"].to_numpy()
    v = np.abs(run["velocity_m_s"].to_numpy())
    edges = np.arange(0.0, 26.5, 2.0)

    def vmean(a, b):
        m = (t >= a + 0.5) & (t < a + 1.0) | (t >= a + 1.5) & (t < b)
        return v[m].mean()

    v10 = vmean(0.0, 2.0)
    means = res.level_means(edges)
    for i, (a, b) in enumerate(zip(edges[:-1], edges[1:], strict=True)):
        ref = 100.0 * (1.0 - vmean(a, b) / v10)
        assert means["leakage_pct"][i] == pytest.approx(ref, abs=4.0), (a, b)
        m = (t >= a + 1.0) & (t < b)
        assert np.nanstd(res.columns["leakage_pct"][m]) <= 2.0


def test_level_changes_mask(params):
    """Leakage/friction bits where the decided level changes; undetermined decisions are held over."""
    from ehafdd.severity import REOPEN_FRICTION, REOPEN_LEAKAGE, level_changes

    mask, last = level_changes([1, 1, 2, 2, -1, 2, 5, 5, -1, 1], params)
    both = REOPEN_LEAKAGE | REOPEN_FRICTION
    assert mask.tolist() == [0, 0, REOPEN_LEAKAGE, 0, 0, 0, both, 0, 0, REOPEN_FRICTION]
    assert last == 1
    # streaming: the previous chunk's last valid decision carries over
    m2, last2 = level_changes([-1, 3, 3], params, previous=2)
    assert m2.tolist() == [0, REOPEN_LEAKAGE, 0] and last2 == 3
    m3, last3 = level_changes([-1, -1], params, previous=4)
    assert m3.tolist() == [0, 0] and last3 == 4


@settings(max_examples=15, deadline=None)
@given(chunk=st.integers(min_value=7, max_value=30000), at=st.integers(min_value=0, max_value=29999))
def test_chunked_equals_batch_with_reopen(params, chunk, at):
    """A re-opening at a given sample gives the same result whatever the chunking."""
    cond = _condition(params, params.condition(1).leakage.coefficient + 4e-11)
    run = _steady_log(params, cond, [94.25, -70.0, 110.0], seconds=1.0)
    rng = np.random.default_rng(2)
    run["position_m"] += rng.normal(0, 1e-6, len(run))
    run["delta_p_pa"] += rng.normal(0, 5e4, len(run))
    reopen = np.zeros(len(run), dtype=np.int8)
    reopen[at] = 3
    arr = [run[c].to_numpy() for c in ("t", "omega_cmd", "position_m", "delta_p_pa")]
    a = SeverityEstimator(params).update(*arr, reopen=reopen)
    est = SeverityEstimator(params)
    parts = [
        est.update(*(x[i : i + chunk] for x in arr), reopen=reopen[i : i + chunk]) for i in range(0, len(run), chunk)
    ]
    for k in SEVERITY_COLUMNS:
        np.testing.assert_array_equal(a.columns[k], np.concatenate([p.columns[k] for p in parts]))


def test_reopen_speeds_up_a_step(params):
    """After a step of the leakage, a re-opening at the step converges at once; without it the
    filter waits for its change detector (five 10 ms blocks of large innovations): 40 ms after
    the step the error is much smaller with the re-opening."""
    lo = _condition(params, params.condition(1).leakage.coefficient + 2e-11)
    hi = _condition(params, params.condition(1).leakage.coefficient + 8e-11)
    a = _steady_log(params, lo, [94.25], seconds=3.0)
    b = _steady_log(params, hi, [94.25], seconds=1.0)
    b["t"] += a["t"].iloc[-1] + 1e-4
    b["position_m"] += a["position_m"].iloc[-1]
    run = pd.concat([a, b], ignore_index=True)
    rng = np.random.default_rng(3)
    run["delta_p_pa"] += rng.normal(0, 5e4, len(run))
    arr = [run[c].to_numpy() for c in ("t", "omega_cmd", "position_m", "delta_p_pa")]
    k = len(a)
    reopen = np.zeros(len(run), dtype=np.int8)
    reopen[k + 50] = 1  # the diagnosis confirms the change 5 ms later
    with_ = SeverityEstimator(params).update(*arr, reopen=reopen).excess_leakage_m3_per_s_pa
    without = SeverityEstimator(params).update(*arr).excess_leakage_m3_per_s_pa
    j = k + 400  # 40 ms after the step
    assert abs(with_[j] - 8e-11) < 0.2 * abs(without[j] - 8e-11)
    assert abs(with_[-1] - 8e-11) < 2e-12


def _level_changes_by_definition(decision, params, previous):
    """level_changes as its docstring states it, sample by sample (the test's reference)."""
    from ehafdd.severity import REOPEN_FRICTION, REOPEN_LEAKAGE

    volts = {c.number: params.condition(c.number).valve_volts for c in params.conditions}
    held = previous
    mask = []
    for d in (int(v) for v in decision):
        m = 0
        if d in volts:
            if held in volts and held != d:
                a, b = volts[held], volts[d]
                m = (REOPEN_LEAKAGE if a[0] != b[0] else 0) | (REOPEN_FRICTION if a[1] != b[1] else 0)
            held = d
        mask.append(m)
    last = held if held in volts else previous
    return np.array(mask, dtype=np.int8), last


def test_level_changes_follows_its_definition():
    from ehafdd.params import default_params
    from ehafdd.severity import level_changes

    p = default_params()
    rng = np.random.default_rng(3)
    codes = [-1, 0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, -(2**62)]
    seen_change = 0
    for _ in range(400):
        d = np.repeat(rng.choice(codes, size=int(rng.integers(0, 25))), int(rng.integers(1, 4)))
        prev = [None, 1, 5, 9][int(rng.integers(0, 4))]
        mask, last = level_changes(d, p, prev)
        ref_mask, ref_last = _level_changes_by_definition(d, p, prev)
        np.testing.assert_array_equal(mask, ref_mask)
        assert mask.dtype == np.int8 and last == ref_last
        seen_change += int(mask.any())
    assert seen_change > 100
