"""Fixed-lag decisions (``DecisionRule.lag_s``) against independent references.

Oracles:
- a post-hoc back-dating of the causal decisions, written out here: with lag = confirmation
  and no evidence confirmation, every change of the causal decision at sample k is dated
  back to sample k - confirm (the first sample of its candidate run, which the confirmation
  makes exactly ``confirm + 1`` samples long);
- causality with a fixed lag: the decision of sample k must not change when the
  probabilities after k + lag are replaced;
- chunked (streaming) = batch for any chunking, with the final flush.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from ehafdd.decision import (
    Decider,
    DecisionRule,
    condition_levels,
    decide,
    decide_all,
    decide_samples,
    flush_state,
    new_state,
)
from ehafdd.errors import ParameterError


def _probs(rng: np.random.Generator, T: int, n: int, scale: float = 0.4) -> np.ndarray:
    logits = np.cumsum(rng.normal(0, scale, (T, n)), axis=0)
    p = np.exp(logits - logits.max(axis=1, keepdims=True))
    return p / p.sum(axis=1, keepdims=True)


def _backdate_reference(dec: np.ndarray, n: int) -> np.ndarray:
    """Every change of ``dec`` at k also holds on [k - n, k) (the lead's prototype rule)."""
    out = dec.copy()
    for k in np.flatnonzero(dec[1:] != dec[:-1]) + 1:
        out[max(0, k - n) : k] = dec[k]
    return out


def _chunks(T: int, seed: int) -> list[int]:
    rng = np.random.default_rng(seed)
    sizes: list[int] = []
    while sum(sizes) < T:
        sizes.append(int(rng.choice([1, 2, 3, 7, 64, 333])))
    sizes[-1] -= sum(sizes) - T
    return [s for s in sizes if s > 0]


def test_hand_example():
    p = np.array([[0.9, 0.1], [0.9, 0.1], [0.2, 0.8], [0.2, 0.8], [0.2, 0.8], [0.9, 0.1], [0.45, 0.55]])
    # causal: class 1 is the candidate from k=2, adopted at k=4 (confirm 2); the excursion at k=5 is ignored
    assert decide(p, DecisionRule(confirm_s=2.0), 1.0).tolist() == [0, 0, 0, 0, 1, 1, 1]
    # fixed lag 2: the change is dated back to k=2, where its candidate began
    assert decide(p, DecisionRule(confirm_s=2.0, lag_s=2.0), 1.0).tolist() == [0, 0, 1, 1, 1, 1, 1]
    # fixed lag 1: dated back by one sample only
    assert decide(p, DecisionRule(confirm_s=2.0, lag_s=1.0), 1.0).tolist() == [0, 0, 0, 1, 1, 1, 1]
    # a lag longer than the candidate run changes nothing more
    assert decide(p, DecisionRule(confirm_s=2.0, lag_s=5.0), 1.0).tolist() == [0, 0, 1, 1, 1, 1, 1]


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**16), confirm=st.sampled_from([0, 1, 4, 25]), th=st.sampled_from([0.0, 0.6]),
       h=st.sampled_from([0.0, 0.1]))  # fmt: skip
def test_lag_equal_to_confirmation_is_the_backdated_causal_rule(seed, confirm, th, h):
    rng = np.random.default_rng(seed)
    p = _probs(rng, 500, 4)
    ok = rng.random(500) > 0.05
    causal = decide_samples(p, th, h, confirm, determinable=ok)
    lagged = decide_samples(p, th, h, confirm, determinable=ok, lag=confirm)
    np.testing.assert_array_equal(lagged, _backdate_reference(causal, confirm))
    # the same changes, only earlier: false-alarm and change counts are those of the causal rule
    assert np.count_nonzero(np.diff(lagged)) == np.count_nonzero(np.diff(causal))


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**16), confirm=st.sampled_from([0, 3, 20]), lag=st.sampled_from([0, 1, 3, 20, 50]),
       ev=st.sampled_from([0.0, 2.0]))  # fmt: skip
def test_decision_of_sample_k_uses_data_up_to_k_plus_lag_only(seed, confirm, lag, ev):
    rng = np.random.default_rng(seed)
    T = 400
    p = _probs(rng, T, 3)
    k = int(rng.integers(0, T - lag - 1))
    q = p.copy()
    q[k + lag + 1 :] = _probs(rng, T - k - lag - 1, 3, scale=2.0)  # another future
    a = decide_samples(p, 0.0, 0.0, confirm, ev, 0.01, lag=lag)
    b = decide_samples(q, 0.0, 0.0, confirm, ev, 0.01, lag=lag)
    np.testing.assert_array_equal(a[: k + 1], b[: k + 1])


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**16), confirm=st.sampled_from([0, 3, 20]), lag=st.sampled_from([0, 1, 3, 20, 200]),
       ev=st.sampled_from([0.0, 2.0]))  # fmt: skip
def test_chunked_with_lag_equals_batch(seed, confirm, lag, ev):
    rng = np.random.default_rng(seed)
    T = 600
    p = _probs(rng, T, 4)
    ok = rng.random(T) > 0.1
    whole = decide_samples(p, 0.3, 0.05, confirm, ev, 0.01, ok, lag=lag)
    state, parts, a = new_state(lag), [], 0
    for size in _chunks(T, seed):
        got = decide_samples(p[a : a + size], 0.3, 0.05, confirm, ev, 0.01, ok[a : a + size], state, lag)
        a += size
        parts.append(got)
        # what was returned is final and lags the input by exactly min(lag, a) samples
        assert sum(len(x) for x in parts) == a - min(lag, a)
    parts.append(flush_state(state))
    np.testing.assert_array_equal(np.concatenate(parts), whole)
    assert flush_state(state).size == 0


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 2**16), lag_s=st.sampled_from([0.0, 0.003, 0.005, 0.02]))
def test_decider_with_levels_and_min_speed_chunked_equals_batch(params, seed, lag_s):
    rng = np.random.default_rng(seed)
    lv, fv = condition_levels(params, range(1, 10))
    T = 1500
    p = _probs(rng, T, 9, 0.3)
    om = 40.0 * np.sin(np.arange(T) * 4e-3)
    rule = DecisionRule(threshold=0.4, confirm_s=0.005, min_speed_rad_s=10.0, lag_s=lag_s)
    ref = decide_all(p, om, range(1, 10), lv, fv, rule, 1e-3)
    d = Decider(range(1, 10), lv, fv, rule, 1e-3)
    assert d.lag == round(lag_s / 1e-3)
    parts, a = [], 0
    for size in _chunks(T, seed):
        parts.append(d.process(p[a : a + size], om[a : a + size]))
        a += size
        assert d.held == min(d.lag, a)
    parts.append(d.flush())
    for j in range(3):
        np.testing.assert_array_equal(np.concatenate([q[j] for q in parts]), ref[j])
    # the levels are back-dated by the same rule as the condition
    causal = decide_all(p, om, range(1, 10), lv, fv, DecisionRule(threshold=0.4, confirm_s=0.005,
                                                                   min_speed_rad_s=10.0), 1e-3)  # fmt: skip
    if lag_s == 0.005:
        for j in range(3):
            np.testing.assert_array_equal(ref[j], _backdate_reference(causal[j], 5))


def test_lag_validation():
    with pytest.raises(ParameterError):
        DecisionRule(lag_s=-0.1)
    with pytest.raises(ParameterError):
        decide_samples(np.ones((3, 2)) / 2, lag=-1)
    with pytest.raises(ParameterError, match="new_state"):
        decide_samples(np.ones((3, 2)) / 2, state=new_state(0), lag=2)
    assert DecisionRule(confirm_s=0.2, lag_s=0.2).describe() == "200 ms confirmation, fixed lag 200 ms"
    assert DecisionRule(lag_s=0.2).to_dict()["lag_s"] == 0.2


def test_scores_report_the_latency_beside_the_delay():
    from ehafdd.evaluation.scoring import score_run, summarize

    # one change at t = 1.0 s (sample 100, dt = 10 ms); the decision follows 20 samples later
    t = np.arange(300) * 0.01
    labels = np.where(t < 1.0, 1, 3)
    dec = np.where(t < 1.2, 1, 3)
    p = np.zeros((300, 9))
    p[np.arange(300), dec - 1] = 1.0
    lev = (np.zeros(300, np.int64), np.zeros(300, np.int64))
    s = score_run(scenario="x", kind="steps", seed=0, config="c", t=t, labels=labels, probabilities=p,
                  mode_numbers=range(1, 10), decisions=dec, level_true=lev, level_decisions=lev,
                  latency_s=0.15)  # fmt: skip
    m = summarize([s])
    assert m["isolation_delay_median_s"] == pytest.approx(0.2)
    assert m["isolation_latency_median_s"] == pytest.approx(0.35)
    assert m["detection_latency_median_s"] == pytest.approx(m["detection_delay_median_s"] + 0.15)
    assert m["decision_latency_s"] == 0.15


def test_rule_specs_and_the_fixed_lag_grid():
    from ehafdd.evaluation.benchmark import named_rules
    from ehafdd.evaluation.calibrate import FIXED_LAG_GRID, rule_grid

    ((_, r),) = named_rules(["confirm_s=0.15,lag_s=0.15,min_speed_rad_s=5"])
    assert r == DecisionRule(confirm_s=0.15, lag_s=0.15, min_speed_rad_s=5.0)
    rules = [rule for _, rule in rule_grid(FIXED_LAG_GRID)]
    assert len(rules) == 5 * 2 * 2
    assert {(x.confirm_s, x.lag_s) for x in rules} == {
        (c, lag) for c in (0.05, 0.1, 0.15, 0.2, 0.3) for lag in (0.0, c)
    }
