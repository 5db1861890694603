"""Novelty detection (windowed NIS of the most probable filter)."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from ehafdd.errors import ParameterError
from ehafdd.novelty import (
    NoveltyConfig,
    best_filter_nis,
    calibrate_mode_thresholds,
    calibrate_threshold,
    chi2_threshold,
    detect_novelty,
    windowed_mean,
)
from ehafdd.scenarios.faults import SENSOR_NAMES as SCENARIO_SENSOR_NAMES
from ehafdd.schema import DECISION_UNKNOWN, SENSOR_NAMES


def test_sensor_names_contract():
    assert SCENARIO_SENSOR_NAMES == SENSOR_NAMES


def test_windowed_mean_matches_loop():
    rng = np.random.default_rng(0)
    x = rng.standard_normal(300)
    x[[5, 50, 51]] = np.nan
    w = 17
    got = windowed_mean(x, w)
    for k in range(x.size):
        seg = x[max(0, k - w + 1) : k + 1]
        seg = seg[np.isfinite(seg)]
        assert got[k] == pytest.approx(seg.mean() if seg.size else np.nan, nan_ok=True, rel=1e-12, abs=1e-12)


def test_best_filter_nis_picks_argmax():
    nis = np.array([[1.0, 2.0, 3.0], [4.0, 5.0, 6.0]])
    p = np.array([[0.1, 0.7, 0.2], [0.5, 0.2, 0.3]])
    np.testing.assert_array_equal(best_filter_nis(nis, p), [2.0, 4.0])
    with pytest.raises(ParameterError):
        best_filter_nis(nis, p[:, :2])


def test_chi2_threshold_against_monte_carlo():
    # window mean of N chi2(m) draws: its 99 % quantile from 2e5 independent windows
    rng = np.random.default_rng(1)
    N, m, alpha = 50, 2, 0.01
    means = rng.chisquare(m, size=(200_000, N)).mean(axis=1)
    assert chi2_threshold(N, m, alpha) == pytest.approx(np.quantile(means, 1 - alpha), rel=5e-3)


def test_calibrated_threshold_gives_the_stated_false_alarm_on_fresh_data():
    rng = np.random.default_rng(2)
    dev = [windowed_mean(rng.chisquare(2, 20_000) * 3.0, 100) for _ in range(3)]  # inflated: model mismatch
    thr = calibrate_threshold(dev, 0.01, masks=[np.arange(20_000) >= 100] * 3)
    assert thr > chi2_threshold(100, 2, 0.01)  # the raw band would over-alarm here
    test = windowed_mean(rng.chisquare(2, 200_000) * 3.0, 100)[100:]
    assert 0.004 < np.mean(test > thr) < 0.02  # serially correlated windows: loose band around 1 %


def test_detect_novelty_sets_decision_unknown_and_events():
    T, n = 1000, 3
    rng = np.random.default_rng(3)
    nis = rng.chisquare(2, size=(T, n))
    nis[600:700, :] += 40.0  # no filter fits
    p = np.tile([0.8, 0.1, 0.1], (T, 1))
    res = SimpleNamespace(t=np.arange(T) * 1e-4, nis=nis, smoothed_probabilities=p, decision=np.ones(T, np.int64))
    cfg = NoveltyConfig(threshold=chi2_threshold(50, 2, 1e-4), window=50, false_alarm=1e-4, source="chi2")
    out = detect_novelty(res, cfg)
    assert out.unknown[:600].sum() == 0
    assert out.unknown[620:700].all()
    assert set(np.unique(out.decision[out.unknown])) == {DECISION_UNKNOWN}
    ev = out.events()
    assert len(ev) == 1 and 0.0600 <= ev[0][0] <= 0.0620
    assert out.unknown_share == pytest.approx(out.unknown.mean())
    assert list(out.to_pandas().columns) == ["t", "novelty_statistic", "unknown", "decision"]
    with pytest.raises(ParameterError, match="consistency=True"):
        detect_novelty(SimpleNamespace(nis=None), cfg)


def test_config_validation():
    with pytest.raises(ParameterError):
        NoveltyConfig(threshold=-1.0)
    with pytest.raises(ParameterError):
        NoveltyConfig(threshold=1.0, window=0)
    with pytest.raises(ParameterError):
        NoveltyConfig(threshold=1.0, source="guess")


def test_mode_thresholds_equalise_the_false_alarm_across_modes():
    # mode 0 fits (chi2), mode 1 is mismatched (NIS inflated x8): one pooled bound is blind in mode 0
    rng = np.random.default_rng(4)
    T, w = 40_000, 100
    modes = np.repeat([0, 1], T // 2)
    scale = np.where(modes == 0, 1.0, 8.0)
    dev = windowed_mean(rng.chisquare(2, T) * scale, w)
    keep = np.ones(T, bool)
    keep[T // 2 : T // 2 + w] = False  # windows spanning the change
    keep[:w] = False
    thr = calibrate_mode_thresholds([dev], [modes], 2, 0.01, masks=[keep])
    assert thr[0] < thr[1]
    assert thr[0] == pytest.approx(chi2_threshold(w, 2, 0.01), rel=0.05)  # the consistent mode: the raw band
    nis = np.column_stack([rng.chisquare(2, T) * scale, rng.chisquare(2, T) * scale])
    p = np.column_stack([modes == 0, modes == 1]).astype(float)
    res = SimpleNamespace(t=np.arange(T) * 1e-4, nis=nis, smoothed_probabilities=p, decision=modes + 1)
    out = detect_novelty(res, NoveltyConfig(threshold=thr, window=w, false_alarm=0.01))
    for j in (0, 1):
        sel = (modes == j) & keep
        assert 0.002 < out.unknown[sel].mean() < 0.03
    with pytest.raises(ParameterError, match="per-mode thresholds"):
        detect_novelty(res, NoveltyConfig(threshold=(1.0, 2.0, 3.0), window=w))


@pytest.mark.slow
def test_detection_table_on_a_short_run():
    # tiny end-to-end check: thresholds from one development seed, a 0.5 MPa delta_p bias on
    # another seed is flagged (its NIS jump is (5e5)^2 / R_dP ~ 90 per sample before the filter
    # adapts, far above any calibrated bound), and the table has one row per fault
    from ehafdd.novelty import calibrate_on_seeds, fault_detection_table

    cfg = calibrate_on_seeds([7], segment_s=0.5, settle_s=0.2)
    assert len(cfg.threshold) == 9
    tab = fault_detection_table(cfg, [8], {"bias": ("delta_p", "bias", 5e5)}, onset_s=0.6, run_s=1.0)
    assert list(tab["fault"]) == ["bias"]
    assert tab.loc[0, "detected"] == 1 and tab.loc[0, "median_delay_s"] < 0.2


def test_streaming_novelty_equals_the_batch_test():
    from ehafdd.novelty import NoveltyConfig, StreamingNovelty, best_filter_nis, windowed_mean

    rng = np.random.default_rng(4)
    T, n = 3000, 9
    nis = rng.chisquare(2, size=(T, n)) * np.where(np.arange(T)[:, None] > 2000, 5.0, 1.0)
    nis[100:130, 3] = np.nan
    p = rng.dirichlet(np.ones(n), size=T)
    dec = np.argmax(p, axis=1) + 1
    cfg = NoveltyConfig(threshold=tuple(2.0 + 0.5 * np.arange(n)), window=150)
    stat = windowed_mean(best_filter_nis(nis, p), 150)
    want = np.where(np.isfinite(stat) & (stat > np.asarray(cfg.threshold)[np.argmax(p, axis=1)]), -1, dec)
    s = StreamingNovelty(cfg)
    got, lo = [], 0
    for size in (1, 149, 7, 1000, 2000):
        got.append(s.process(nis[lo : lo + size], p[lo : lo + size], dec[lo : lo + size]))
        lo += size
    np.testing.assert_array_equal(np.concatenate(got), want)
    assert (want == -1).sum() > 500


def test_samples_since_step_counts_from_the_start_and_each_step():
    from ehafdd.novelty import samples_since_step

    om = np.array([10.0, 10.0, 10.05, 50.0, 50.0, 50.0, -50.0, -49.5])
    # a step is a change > 1 rad/s: at samples 3 and 6 (the 0.05 and 0.5 rad/s changes are not)
    np.testing.assert_array_equal(samples_since_step(om, 1.0), [0, 1, 2, 0, 1, 2, 0, 1])
    # the same split in two chunks, the state carried
    a = samples_since_step(om[:4], 1.0)
    b = samples_since_step(om[4:], 1.0, previous=om[3], age=int(a[-1]))
    np.testing.assert_array_equal(np.concatenate([a, b]), [0, 1, 2, 0, 1, 2, 0, 1])
    # no step in a later chunk: the count goes on
    np.testing.assert_array_equal(samples_since_step([50.0, 50.0], 1.0, previous=50.0, age=7), [8, 9])


def test_settle_silences_the_test_after_start_and_command_steps():
    rng = np.random.default_rng(5)
    T, n, w = 4000, 3, 50
    nis = rng.chisquare(2, size=(T, n)) * 10.0  # every sample far above the threshold
    p = np.tile([0.8, 0.1, 0.1], (T, 1))
    om = np.where(np.arange(T) < 2500, 100.0, -100.0)
    res = SimpleNamespace(nis=nis, smoothed_probabilities=p, decision=np.ones(T, dtype=np.int64), t=np.arange(T) * 1e-4)
    cfg = NoveltyConfig(threshold=2.0, window=w, settle=300)
    out = detect_novelty(res, cfg, om)
    k = np.arange(T)
    quiet = (k < 300) | ((k >= 2500) & (k < 2800))
    assert not out.unknown[quiet].any() and out.unknown[~quiet].all()
    with pytest.raises(ParameterError, match="omega_cmd"):
        detect_novelty(res, cfg)
    # streaming with the command, any chunking
    from ehafdd.novelty import StreamingNovelty

    s = StreamingNovelty(cfg)
    got, lo = [], 0
    for size in (1, 299, 2200, 1, 1499):
        got.append(s.unknown(nis[lo : lo + size], p[lo : lo + size], om[lo : lo + size]))
        lo += size
    np.testing.assert_array_equal(np.concatenate(got), out.unknown)
    with pytest.raises(ParameterError, match="settle"):
        NoveltyConfig(threshold=1.0, settle=-1)


def test_apply_checks_sets_decision_and_levels_unknown():
    from ehafdd.imm import diagnose
    from ehafdd.novelty import apply_checks
    from ehafdd.plant import simulate

    d = {"input": {"kind": "steps", "amplitude_rad_s": 100.0, "period_s": 2.0},
         "segment": [{"duration_s": 0.3, "condition": 1}]}  # fmt: skip
    run = simulate(d, seed=1).to_pandas(true_state=False)
    res = diagnose(run, "imm-ekf", levels=True)
    T = res.n_samples
    unknown = np.zeros(T, dtype=bool)
    unknown[1000:1100] = True
    names = np.full(T, "", dtype="<U8")
    names[2000:2050] = "delta_p"
    out = apply_checks(res, unknown, names)
    flag = unknown | (names != "")
    assert (out.decision[flag] == DECISION_UNKNOWN).all()
    assert (out.leakage_level[flag] == -1).all() and (out.friction_level[flag] == -1).all()
    np.testing.assert_array_equal(out.decision[~flag], res.decision[~flag])
    np.testing.assert_array_equal(out.mode_probabilities, res.mode_probabilities)
    # dropped sensors keep their decisions; nothing flagged gives the result itself
    kept = apply_checks(res, None, names, dropped=True)
    assert kept is res and apply_checks(res) is res


@pytest.mark.parametrize("fast", [True, False])
def test_nis_only_equals_the_full_consistency_run(fast):
    from ehafdd.imm import diagnose
    from ehafdd.plant import simulate

    d = {"input": {"kind": "steps", "amplitude_rad_s": 100.0, "period_s": 0.2},
         "segment": [{"duration_s": 0.15 if fast else 0.03, "condition": 2}]}  # fmt: skip
    run = simulate(d, seed=2).to_pandas(true_state=False)
    full = diagnose(run, "imm-svsf-vbl", consistency=True, fast=fast)
    only = diagnose(run, "imm-svsf-vbl", consistency="nis", fast=fast)
    assert only.covariance is None and full.covariance is not None
    np.testing.assert_array_equal(only.nis, full.nis)
    np.testing.assert_array_equal(only.mode_probabilities, full.mode_probabilities)
    with pytest.raises(ParameterError, match="consistency"):
        diagnose(run, "imm-svsf-vbl", consistency="yes")
