"""Metrics against hand-computed small examples."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import stats

from ehafdd import metrics as m


def test_confusion_matrix_hand_example() -> None:
    # 3 modes; condition 1 for samples 0-1, condition 3 for samples 2-4; condition 2 absent.
    p = np.array(
        [
            [0.8, 0.1, 0.1],
            [0.6, 0.2, 0.2],
            [0.1, 0.1, 0.8],
            [0.2, 0.2, 0.6],
            [0.0, 0.4, 0.6],
        ]
    )
    c = np.array([1, 1, 3, 3, 3])
    cm = m.confusion_matrix(p, c)
    # Column 1: mean of rows 0-1 = [0.7, 0.15, 0.15]; column 3: mean of rows 2-4 = [0.1, 0.7/3, 2/3].
    np.testing.assert_allclose(cm[:, 0], [0.7, 0.15, 0.15])
    assert np.all(np.isnan(cm[:, 1]))
    np.testing.assert_allclose(cm[:, 2], [0.1, 0.7 / 3, 2.0 / 3.0])
    np.testing.assert_allclose(m.correct_mode_probability(cm), [0.7, np.nan, 2 / 3])
    assert m.mean_correct_probability(cm) == pytest.approx((0.7 + 2 / 3) / 2)


def test_confusion_columns_sum_to_one_for_probabilities(rng: np.random.Generator) -> None:
    p = rng.dirichlet(np.ones(9), size=500)
    c = rng.integers(1, 10, size=500)
    cm = m.confusion_matrix(p, c)
    np.testing.assert_allclose(np.nansum(cm, axis=0)[np.isfinite(cm[0])], 1.0)


def test_confusion_rejects_bad_labels() -> None:
    p = np.full((3, 2), 0.5)
    with pytest.raises(m.MetricsError, match="1-based"):
        m.confusion_matrix(p, [0, 1, 1])
    with pytest.raises(m.MetricsError, match="exceeds"):
        m.confusion_matrix(p, [1, 3, 1])
    with pytest.raises(m.MetricsError, match="shape"):
        m.confusion_matrix(p, [1, 1])


def test_rmse_hand_example() -> None:
    est = np.array([[1.0, 0.0], [2.0, 0.0], [3.0, 4.0]])
    tru = np.array([[1.0, 3.0], [1.0, 0.0], [4.0, 0.0]])
    # column 0 errors 0, 1, -1 -> sqrt(2/3); column 1 errors -3, 0, 4 -> sqrt(25/3)
    np.testing.assert_allclose(m.rmse(est, tru), [np.sqrt(2 / 3), np.sqrt(25 / 3)])
    np.testing.assert_allclose(m.rmse(est, tru, mask=[False, True, True]), [1.0, np.sqrt(8.0)])
    with pytest.raises(m.MetricsError):
        m.rmse(est, tru[:2])


def _onehot(labels: list[int], n: int) -> np.ndarray:
    p = np.full((len(labels), n), 0.1 / (n - 1))
    p[np.arange(len(labels)), np.asarray(labels) - 1] = 0.9
    return p


def test_switch_delays_hand_example() -> None:
    # dt = 0.01 s, hold 0.03 s = 3 samples.  Truth: 1 for k<5, 2 for 5<=k<15.
    # Decisions: 1 until k=6, 3 at k=7..8 (a wrong mode), 2 at k=9..10, 3 at k=11, 2 from k=12.
    dec = [1] * 7 + [3, 3] + [2, 2] + [3] + [2, 2, 2]
    truth = [1] * 5 + [2] * 10
    t = np.arange(15) * 0.01
    (d,) = m.switch_delays(_onehot(dec, 3), truth, t, hold_s=0.03)
    assert (d.previous, d.condition) == (1, 2)
    # detection: first k >= 5 from which "not 1" holds for 3 samples is k = 7 -> 0.02 s
    assert d.detection_delay_s == pytest.approx(0.02)
    # isolation: "== 2" for 3 samples first at k = 12 -> 0.07 s (k = 9..10 lasts only 2 samples)
    assert d.isolation_delay_s == pytest.approx(0.07)
    assert d.time_s == pytest.approx(0.05)


def test_switch_delays_never_and_start() -> None:
    truth = [2] * 4 + [3] * 4
    dec = [2] * 4 + [2, 2, 3, 3]  # mode 3 is held only 2 samples before the end
    t = np.arange(8) * 0.1
    ds = m.switch_delays(_onehot(dec, 3), truth, t, hold_s=0.3, include_start=True)
    assert len(ds) == 2
    assert ds[0].previous == 0 and np.isnan(ds[0].detection_delay_s)
    assert ds[0].isolation_delay_s == pytest.approx(0.0)
    assert np.isnan(ds[1].isolation_delay_s) and np.isnan(ds[1].detection_delay_s)


def test_argmax_hysteresis_hand_example() -> None:
    p = np.array(
        [
            [0.6, 0.4],
            [0.45, 0.55],  # margin 0.10: below h = 0.2, keep 1
            [0.35, 0.65],  # margin 0.30 > 0.2: switch to 2
            [0.55, 0.45],  # margin 0.10: keep 2
            [0.7, 0.3],  # margin 0.40: switch to 1
        ]
    )
    np.testing.assert_array_equal(m.argmax_decisions(p), [1, 2, 2, 1, 1])
    np.testing.assert_array_equal(m.argmax_decisions(p, hysteresis=0.2), [1, 1, 2, 2, 1])
    assert m.accuracy([1, 1, 2, 2, 1], [1, 2, 2, 2, 2]) == pytest.approx(0.6)
    with pytest.raises(m.MetricsError):
        m.argmax_decisions(p, hysteresis=1.5)


def test_false_alarm_rate_with_settling() -> None:
    t = np.arange(10) * 0.1
    truth = np.array([1] * 6 + [2] * 4)
    dec = np.array([2, 2, 1, 1, 2, 1, 2, 2, 2, 2])
    # all normal samples 0..5: alarms at 0, 1, 4 -> 3/6
    assert m.false_alarm_rate(dec, truth) == pytest.approx(0.5)
    # settle 0.2 s drops samples 0, 1 -> alarms {4} of {2,3,4,5} = 1/4
    assert m.false_alarm_rate(dec, truth, t, settle_s=0.2) == pytest.approx(0.25)
    assert np.isnan(m.false_alarm_rate(dec[6:], truth[6:]))


def test_segment_means() -> None:
    t = np.arange(6) * 0.5
    p = np.array([[1, 0], [0, 1], [1, 0], [1, 0], [0, 1], [0, 1]], dtype=float)
    s = m.segment_means(p, t, [0.0, 1.0, 2.0, 3.0, 4.0])
    np.testing.assert_allclose(s[:3], [[0.5, 0.5], [1.0, 0.0], [0.0, 1.0]])
    assert np.all(np.isnan(s[3]))


def test_nees_against_direct_inverse(rng: np.random.Generator) -> None:
    T, n = 50, 3
    A = rng.normal(size=(T, n, n))
    P = A @ np.transpose(A, (0, 2, 1)) + 0.5 * np.eye(n)
    e = rng.normal(size=(T, n))
    direct = np.einsum("ti,tij,tj->t", e, np.linalg.inv(P), e)
    np.testing.assert_allclose(m.nees(e, P), direct, rtol=1e-10)
    np.testing.assert_allclose(m.nis(e, P), direct, rtol=1e-10)
    bad = P.copy()
    bad[7] = -np.eye(n)
    with pytest.raises(m.MetricsError, match="sample 7"):
        m.nees(e, bad)
    q = m.nees(e, bad, not_pd="nan")
    assert np.isnan(q[7]) and np.allclose(np.delete(q, 7), np.delete(direct, 7), rtol=1e-10)


def test_nees_consistent_gaussian_is_chi2(rng: np.random.Generator) -> None:
    T, n = 20000, 2
    P = np.tile(np.diag([4.0, 0.25]), (T, 1, 1))
    e = rng.normal(size=(T, n)) * np.array([2.0, 0.5])
    s = m.consistency(m.nees(e, P), dof=n)
    assert s.mean == pytest.approx(2.0, rel=0.03)
    assert s.fraction_inside == pytest.approx(0.95, abs=0.01)


def test_chi2_interval_matches_scipy() -> None:
    lo, hi = m.chi2_interval(4, n_runs=10, alpha=0.05)
    assert lo == pytest.approx(stats.chi2.ppf(0.025, 40) / 10)
    assert hi == pytest.approx(stats.chi2.ppf(0.975, 40) / 10)
    # known table value: chi2(1) 97.5 % quantile = 5.0239
    assert m.chi2_interval(1)[1] == pytest.approx(5.0239, abs=1e-4)


def test_dx_metrics_hand_example() -> None:
    # dt = 1 s; truth normal 0..3, fault 2 for 4..7, normal 8..9.
    truth = np.array([1, 1, 1, 1, 2, 2, 2, 2, 1, 1])
    dec = [1, 3, 1, 1, 1, 1, 2, 2, 2, 1]
    p = _onehot(dec, 3)
    t = np.arange(10.0)
    r = m.dx_metrics(p, truth, t)
    assert r.true_detection_rate == pytest.approx(2 / 4)  # samples 6, 7 flagged
    assert r.false_alarm_rate == pytest.approx(2 / 6)  # samples 1 and 8 of 6 fault-free
    # isolation: mean P(true=2) over faulty flagged samples 6, 7 -> 0.9
    assert r.isolation_accuracy == pytest.approx(0.9)
    assert r.detection_delays_s == (2.0,)
    assert r.mean_detection_delay_s == 2.0


def test_dx_metrics_onset_at_start_and_missed() -> None:
    truth = np.array([3, 3, 1, 1, 2, 2])
    dec = [1, 3, 1, 1, 1, 1]
    r = m.dx_metrics(_onehot(dec, 3), truth, np.arange(6) * 0.5)
    assert r.detection_delays_s[0] == pytest.approx(0.5)
    assert np.isnan(r.detection_delays_s[1])
    assert r.false_alarm_rate == 0.0


def test_monte_carlo_mean_std_ignores_nan() -> None:
    runs = [np.array([1.0, 2.0, np.nan]), np.array([3.0, 2.0, 5.0]), np.array([5.0, 2.0, np.nan])]
    s = m.monte_carlo(runs)
    np.testing.assert_allclose(s.mean, [3.0, 2.0, 5.0])
    np.testing.assert_allclose(s.std, [2.0, 0.0, 0.0])  # sample std of 1, 3, 5 is 2
    np.testing.assert_array_equal(s.n, [3, 3, 1])
    one = m.monte_carlo([np.eye(2)])
    np.testing.assert_array_equal(one.std, np.zeros((2, 2)))
    with pytest.raises(m.MetricsError):
        m.monte_carlo([])


def test_switch_rate_hand_example() -> None:
    # 10 samples at 0.1 s (1 s of data), decisions change 3 times
    assert m.switch_rate([1, 1, 2, 2, 2, 1, 1, 3, 3, 3], np.arange(10) * 0.1) == pytest.approx(3.0)
    assert m.switch_rate([4] * 10, np.arange(10) * 0.1) == 0.0
