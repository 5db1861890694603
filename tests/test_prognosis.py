"""Prognosis: first-passage law, trend models, scores by hand, messages, growth scenarios."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import stats

from ehafdd.errors import EhafddError, ParameterError, ScenarioError
from ehafdd.prognosis import (
    DegradationTracker,
    Prognosis,
    PrognosisSettings,
    PrognosisTrack,
    _TrendFilter,
    format_prognosis,
    phm08_score,
    score_prognosis,
    track_prognosis,
)
from ehafdd.scenarios.growth import GrowthCase, growth_family, growth_scenario, valve_profile


def test_first_passage_is_inverse_gaussian():
    """With a known drift b and diffusion sigma, remaining-time draws follow IG(d/b, d^2/sigma^2)."""
    s = PrognosisSettings(threshold=1.0, models=("linear",), level_noise=0.02)
    f = _TrendFilter("linear", s)
    f.x[:] = [0.4, 0.01]
    f.P[:] = np.diag([1e-16, 1e-16])
    f.started = True
    tau = f.draw_remaining(20000, np.random.default_rng(3))
    d, b, sig = 0.6, 0.01, 0.02
    mean, lam = d / b, d**2 / sig**2
    ref = stats.invgauss(mu=mean / lam, scale=lam)  # scipy's parameterisation of IG(mean, shape)
    for q in (0.05, 0.5, 0.95):
        assert np.quantile(tau, q) == pytest.approx(ref.ppf(q), rel=0.03)


def test_linear_drift_remaining_time():
    """Noise-free linear growth: remaining time (thr - y) / b within 2 %."""
    tr = DegradationTracker(PrognosisSettings(threshold=50.0, models=("linear",), level_noise=1e-4))
    for k in range(200):
        tr.update(float(k), 10.0 + 0.1 * k, 0.0)
    p = tr.predict()
    assert p.remaining_s == pytest.approx((50.0 - 29.9) / 0.1, rel=0.02)
    assert p.remaining_lo_s <= p.remaining_s <= p.remaining_hi_s
    assert p.slope == pytest.approx(0.1, rel=1e-3)


def test_quadratic_growth_remaining_time():
    """Noise-free y = 1 + c t^2 / 2: the quadratic model predicts sqrt(2 (thr - 1) / c) - t within 5 %."""
    c = 0.01
    tr = DegradationTracker(PrognosisSettings(threshold=50.0, models=("quadratic",), level_noise=1e-4))
    for k in range(60):
        t = float(k)
        tr.update(t, 1.0 + 0.5 * c * t * t, 0.0)
    p = tr.predict()
    assert p.remaining_s == pytest.approx(np.sqrt(2 * 49.0 / c) - 59.0, rel=0.05)


def test_model_weights_pick_the_generating_model():
    """On exponential growth the exponential model gets the largest weight; on a line the linear one."""
    tr = DegradationTracker(PrognosisSettings(threshold=100.0))
    rng = np.random.default_rng(0)
    for k in range(120):
        tr.update(float(k), 2.0 * np.exp(0.03 * k) * (1 + 0.002 * rng.standard_normal()), 0.01)
    w = dict(zip(tr.settings.models, tr.weights, strict=True))
    assert w["exponential"] > w["linear"]
    # the mixture predicts the crossing of y = 2 exp(0.03 t) = 100 within 10 %
    assert tr.predict().remaining_s == pytest.approx(np.log(50.0) / 0.03 - 119.0, rel=0.10)
    tr = DegradationTracker(PrognosisSettings(threshold=100.0))
    for k in range(120):
        tr.update(float(k), 10.0 + 0.2 * k + 0.05 * rng.standard_normal(), 0.05)
    assert tr.settings.models[int(np.argmax(tr.weights))] in ("linear", "quadratic")
    assert tr.weights.sum() == pytest.approx(1.0)


def test_no_growth_no_crossing():
    tr = DegradationTracker(PrognosisSettings(threshold=50.0, models=("linear",)))
    for k in range(100):
        tr.update(float(k), 10.0 - 0.05 * k, 0.1)
    assert not tr.predict().crossing


def test_threshold_already_reached():
    tr = DegradationTracker(PrognosisSettings(threshold=50.0, models=("linear",)))
    tr.update(0.0, 60.0, 0.1)
    tr.update(1.0, 61.0, 0.1)
    assert tr.predict().remaining_s == 0.0


def test_phm08_by_hand():
    """d = -13 min gives e - 1, d = +10 min gives e - 1 (PHM08 definition)."""
    assert phm08_score([0.0], [13 * 60.0]) == pytest.approx(np.e - 1)
    assert phm08_score([10 * 60.0], [0.0]) == pytest.approx(np.e - 1)
    assert phm08_score([60.0, 120.0], [60.0, 120.0]) == 0.0


def test_scores_by_hand():
    """A track that predicts exactly the truth meets alpha-lambda with relative accuracy 1."""
    t = np.arange(0.0, 100.0, 1.0)
    eol = 80.0
    det = t >= 20.0
    rem = np.where(det, eol - t, np.nan)
    s = PrognosisSettings(threshold=1.0)
    tr = PrognosisTrack(t, t, t * 0, rem, rem * 0.9, rem * 1.1, det, s)
    sc = score_prognosis(tr, eol, alpha=0.2, lam=0.5)
    assert sc.t_p_s == 20.0 and sc.t_lambda_s == 50.0
    assert sc.alpha_lambda and sc.relative_accuracy == pytest.approx(1.0) and sc.phm08 == 0.0
    late = PrognosisTrack(t, t, t * 0, rem * 1.3, rem, rem, det, s)
    sc2 = score_prognosis(late, eol)
    assert not sc2.alpha_lambda
    assert sc2.relative_accuracy == pytest.approx(0.7)


def test_track_prognosis_detects_then_predicts():
    t = np.arange(0.0, 300.0, 0.01)
    y = np.where(t < 100, 0.0, 0.2 * (t - 100))
    tr = track_prognosis(t, y, np.full(t.size, 0.1), PrognosisSettings(threshold=50.0, detection_level=5.0))
    assert 120 <= tr.first_prognosis_s <= 130
    df = tr.to_pandas()
    assert {"t", "level", "remaining_s", "detected"} <= set(df.columns)
    sc = score_prognosis(tr, 100 + 50 / 0.2)
    assert sc.alpha_lambda


def test_message_format():
    p = Prognosis(10.0, 42.0, 3.0, 0.05, 450.0, 354.0, 588.0, 60.0)
    assert format_prognosis(p) == "leakage 42 % +- 3, crossing 60 % in 7.5 min [5.9, 9.8]"
    q = Prognosis(10.0, 42.0, 3.0, -0.05, np.inf, np.inf, np.inf, 60.0)
    assert "no crossing" in q.message()


def test_settings_validation():
    with pytest.raises(ParameterError, match="models"):
        PrognosisSettings(models=("cubic",))
    with pytest.raises(ParameterError, match="confidence"):
        PrognosisSettings(confidence=1.0)
    with pytest.raises(ParameterError, match="threshold"):
        PrognosisSettings(threshold=0.0)
    tr = DegradationTracker()
    tr.update(5.0, 1.0)
    with pytest.raises(EhafddError, match="increase"):
        tr.update(4.0, 1.0)


def test_growth_scenarios_follow_their_profile():
    case = GrowthCase("leakage", "accelerating", 300.0, seed=0, lead_s=30.0)
    sc = growth_scenario(case)
    assert sc.duration_s == pytest.approx(330.0)
    t = np.array([0.0, 30.0, 180.0, 330.0])
    lv, fv = sc.valve_volts()
    idx = (t * sc.sample_rate_hz).astype(int).clip(0, sc.n_samples - 1)
    expect = valve_profile(case, t)
    np.testing.assert_allclose(lv[idx], expect, atol=0.01)
    assert np.all(fv == 0.0)
    assert valve_profile(case, np.array([180.0]))[0] == pytest.approx(10.0 - 8.35 * 0.25)
    fam = list(growth_family((0,)))
    assert len(fam) == 2 * 2 * 3 and len({c.name for c in fam}) == len(fam)
    with pytest.raises(ScenarioError, match="fault"):
        GrowthCase("air", "linear", 300.0)


def test_true_severity_end_points():
    """The growth truth equals the rig's own numbers at the profile's ends."""
    from ehafdd.degradation import true_severity
    from ehafdd.plant import rig_steady_state
    from ehafdd.plant.rig import RigParams

    rig = RigParams()
    leak = GrowthCase("leakage", "linear", 100.0, lead_s=10.0)
    t = np.array([0.0, 110.0])
    got = true_severity(leak, t, rig)
    v_n = rig_steady_state(94.25, 10.0, 0.0, rig=rig).velocity_m_s
    v_end = rig_steady_state(94.25, 1.65, 0.0, rig=rig).velocity_m_s
    assert got[0] == pytest.approx(0.0, abs=1e-6)
    assert got[1] == pytest.approx(100 * (1 - v_end / v_n), abs=0.05)
    fric = GrowthCase("friction", "accelerating", 100.0, lead_s=10.0)
    got = true_severity(fric, t, rig)
    assert got[1] == pytest.approx(float(rig.friction_force(0.02, 2.5)))


def test_orifice_coordinate_round_trip_and_threshold():
    """z = 2 - sqrt((y* - b) / (y - b)): 1 at the threshold, inverted exactly, sd by the derivative."""
    s = PrognosisSettings(threshold=1000.0, detection_level=700.0, transform="orifice", baseline=500.0)
    assert s.to_tracked(1000.0, 0.0)[0] == pytest.approx(1.0)
    for y in (520.0, 700.0, 1000.0, 2500.0):
        z, zsd = s.to_tracked(y, 10.0)
        back, dydz = s.from_tracked(z)
        assert back == pytest.approx(y, rel=1e-12)
        eps = 1e-6
        num = (s.to_tracked(y + eps, 0.0)[0] - s.to_tracked(y - eps, 0.0)[0]) / (2 * eps)
        assert zsd == pytest.approx(10.0 * num, rel=1e-5)  # delta method, checked by finite differences
        assert dydz == pytest.approx(1.0 / num, rel=1e-5)
    with pytest.raises(ParameterError, match="baseline"):
        PrognosisSettings(threshold=1000.0, transform="orifice", baseline=1200.0)
    with pytest.raises(ParameterError, match="transform"):
        PrognosisSettings(transform="cubic")


def test_orifice_coordinate_predicts_a_closing_throttle():
    """A throttle whose open area falls linearly in time: the force excess grows as 1/area^2 (a blow-up).
    In the orifice coordinate the linear model predicts the crossing (analytic) within 3 %; on the
    force itself the same model is far late."""
    b, thr, k = 500.0, 1000.0, 200.0 * 1.0**2  # excess = k / area^2, area(t) = 1 - t / 120
    t = np.arange(0.0, 100.0, 0.5)
    area = 1.0 - t / 120.0
    y = b + k / area**2
    t_cross = 120.0 * (1.0 - np.sqrt(k / (thr - b)))  # b + k / area^2 = thr
    common = dict(threshold=thr, detection_level=600.0, models=("linear",))
    ori = DegradationTracker(PrognosisSettings(**common, transform="orifice", baseline=b))
    ident = DegradationTracker(PrognosisSettings(**common))
    t_now = 0.5 * t_cross
    for tt, yy in zip(t, y, strict=True):
        if tt > t_now:
            break
        ori.update(tt, yy, 1.0)
        ident.update(tt, yy, 1.0)
    true_remaining = t_cross - ori.t
    assert ori.predict().remaining_s == pytest.approx(true_remaining, rel=0.03)
    assert ident.predict().remaining_s > 1.3 * true_remaining


# --- leakage: the leak-orifice coordinate and the power model -------------------------------------


def _law():
    from ehafdd.degradation import leakage_orifice_law

    return leakage_orifice_law()


def _pct_through_orifice(law, k):
    """Leakage % at the reference point with an extra orifice leak K sqrt(dP), solved on the velocity
    by bisection of the flow balance (an independent route to the coordinate's own Newton inverse)."""
    from scipy.optimize import brentq

    a1, a2, a3 = law.friction
    A = law.piston_area

    def balance(v):
        dp = (a1 * v * v + a2 * v + a3) / A
        return (
            law.pump_displacement * law.speed_rad_s
            - A * v
            - law.normal_leakage * dp
            - law.normal_offset
            - k * np.sqrt(dp)
        )

    v = brentq(balance, 0.0, 2.0 * law.normal_velocity, xtol=1e-15)
    return 100.0 * (1.0 - v / law.normal_velocity)


def test_leak_orifice_coordinate_round_trip_by_finite_differences():
    """z = K(y)/K(y*): 0 at no leak, 1 at the threshold, inverted, sd and dy/dz by finite differences."""
    law = _law()
    s = PrognosisSettings(threshold=50.0, transform="leak-orifice", leak_law=law)
    assert s.to_tracked(0.0, 0.0)[0] == pytest.approx(0.0, abs=1e-12)
    assert s.to_tracked(50.0, 0.0)[0] == pytest.approx(1.0, rel=1e-12)
    for y in (0.5, 5.0, 20.0, 50.0, 80.0):
        z, zsd = s.to_tracked(y, 2.0)
        back, dydz = s.from_tracked(z)
        assert back == pytest.approx(y, rel=1e-10)
        eps = 1e-5
        num = (s.to_tracked(y + eps, 0.0)[0] - s.to_tracked(y - eps, 0.0)[0]) / (2 * eps)
        assert zsd == pytest.approx(2.0 * num, rel=1e-6)
        assert dydz == pytest.approx(1.0 / num, rel=1e-6)
        # the percentage of the open area K, solved independently from the flow balance
        k = law.area(y)[0]
        assert _pct_through_orifice(law, k) == pytest.approx(y, rel=1e-9)
    with pytest.raises(ParameterError, match="leak_law"):
        PrognosisSettings(transform="leak-orifice")
    full = PrognosisSettings(threshold=100.0, transform="leak-orifice", leak_law=law)  # a stalled piston
    assert full.to_tracked(100.0, 0.0)[0] == pytest.approx(1.0)
    with pytest.raises(ParameterError, match="percentage"):
        PrognosisSettings(threshold=120.0, transform="leak-orifice", leak_law=law)
    with pytest.raises(ParameterError, match="power_exponents"):
        PrognosisSettings(power_exponents=(0.5,))


def test_leak_orifice_coordinate_is_the_rig_needle_valve_area():
    """The rig's own steady states (its needle valve, pump cross-port leakage and laminar transitions,
    none of them in the coordinate) along a linear valve ramp 2.7 -> 1.7 V (leakage 1-77 %): the
    coordinate is proportional to the valve's open area within 2 % (measured 1.6 %), and z^(1/p) with
    the valve's exponent p is a straight line in the voltage within 0.5 % of its range (measured 0.27 %)."""
    from ehafdd.plant import rig_steady_state
    from ehafdd.plant.rig import RigParams

    law = _law()
    s = PrognosisSettings(threshold=50.0, transform="leak-orifice", leak_law=law)
    r = RigParams()
    vn = rig_steady_state(94.25, 10.0, 0.0, rig=r).velocity_m_s
    volts = np.linspace(2.7, 1.7, 11)
    pct = np.array([100 * (1 - rig_steady_state(94.25, float(v), 0.0, rig=r).velocity_m_s / vn) for v in volts])
    z = np.array([s.to_tracked(p, 0.0)[0] for p in pct])
    ratio = z / r.leak_area_m2(volts)
    assert ratio.max() / ratio.min() - 1.0 < 0.02
    u = z ** (1.0 / r.leak_valve_exponent)
    fit = np.polyval(np.polyfit(volts, u, 1), volts)
    assert np.max(np.abs(u - fit)) < 0.005 * (u.max() - u.min())


def test_power_model_learns_the_exponent_and_predicts_the_crossing():
    """An orifice leak whose open area grows as ((t - t0)/T)^3 (a needle valve on a linear ramp):
    the percentage comes from the independent flow-balance solve; the power model's weights favour
    p = 3 and the predicted crossing at t0 + T is within 3 % of the remaining time."""
    law = _law()
    s = PrognosisSettings(
        threshold=50.0,
        detection_level=10.0,
        transform="leak-orifice",
        leak_law=law,
        models=("power",),
        start_level=2.0,
        level_noise=1e-4,
    )
    k_thr = law.area(50.0)[0]
    t0, T = 20.0, 60.0
    # the coordinate itself: z^(1/3) is the straight line (t - t0) / T (to the solver's precision)
    for t in (30.0, 50.0, 80.0):
        y = _pct_through_orifice(law, k_thr * ((t - t0) / T) ** 3)
        assert s.to_tracked(y, 0.0)[0] ** (1.0 / 3.0) == pytest.approx((t - t0) / T, rel=1e-9)
    tr = DegradationTracker(s)
    rng = np.random.default_rng(1)
    t_now = t0 + 0.6 * T
    for t in np.arange(0.0, t_now, 0.5):
        kk = k_thr * max((t - t0) / T, 0.0) ** 3
        tr.update(float(t), _pct_through_orifice(law, kk) + 0.05 * rng.standard_normal(), 0.05)
    w = dict(zip(s.power_exponents, tr.weights, strict=True))
    assert max(w, key=w.get) == 3.0
    assert tr.predict().remaining_s == pytest.approx(t0 + T - tr.t, rel=0.03)
    # before start_level nothing is tracked, so nothing is detected
    early = DegradationTracker(s)
    early.update(0.0, 1.0, 0.1)
    assert np.isnan(early.level) and not early.detected


def test_default_leakage_settings_tell_the_exponent_on_a_slow_growth():
    """A cubic open-area growth over 800 s (slower than the growth family), 0.3-point noise.

    With the product's leakage settings the straight line in the area (p = 1) is ruled out 3/4 of
    the way there and the remaining time is inside the alpha-lambda cone, +-20 % (measured +12 %).
    The one-step evidence of a loose, forgetful filter cannot tell the exponents apart over seconds:
    it gave p = 1 the largest weight here and predicted 40 % late."""
    from ehafdd.degradation import default_prognosis_settings

    s = default_prognosis_settings("leakage")
    law = s.leak_law
    k_thr = law.area(50.0)[0]
    t0, T = 100.0, 800.0
    tr = DegradationTracker(s)
    rng = np.random.default_rng(2)
    for t in np.arange(0.0, t0 + 0.75 * T, 0.5):
        y = _pct_through_orifice(law, k_thr * max((t - t0) / T, 0.0) ** 3) if t > t0 else 0.0
        tr.update(float(t), y + 0.3 * rng.standard_normal(), 0.3)
    w = dict(zip(s.power_exponents, tr.weights, strict=True))
    assert w[1.0] < 0.01
    assert tr.predict().remaining_s == pytest.approx(t0 + T - tr.t, rel=0.20)
