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
