"""The fault family: fixed seeds, generated cases, scoring rules; the combined check and its settings file."""

from __future__ import annotations

import numpy as np
import pytest

from ehafdd.errors import ParameterError
from ehafdd.evaluation.faults import (
    ABRUPT_DEADLINE_S,
    DEV_SEEDS,
    DRIFT_DEADLINE_S,
    FAULT_FAMILY,
    TEST_SEEDS,
    _steady_mask,
    case_scenario,
    fault_cases,
    nine_condition_scenario,
)
from ehafdd.isolation import IsolationConfig
from ehafdd.novelty import (
    DetectorSettings,
    NoveltyConfig,
    check_diagnosis,
    detector_settings_to_toml,
    load_detector_settings,
)
from ehafdd.scenarios import scenario_from_dict


def test_seed_sets_are_fixed_and_disjoint():
    assert DEV_SEEDS == tuple(range(10)) and TEST_SEEDS == (1000, 1001, 1002, 1003, 1004, 1005)
    assert not set(DEV_SEEDS) & set(TEST_SEEDS)


def test_cases_are_deterministic_in_range_and_parse():
    a, b = fault_cases([1000, 1001]), fault_cases([1000, 1001])
    assert a == b and len(a) == 2 * len(FAULT_FAMILY)
    for c in a:
        sc = scenario_from_dict(case_scenario(c))
        assert sc.duration_s == pytest.approx(c.duration_s)
        assert 1 <= c.condition <= 9 and 1.0 <= c.onset_s <= 1.6
        v = c.entry.get("value")
        if c.name.startswith("delta_p bias"):
            assert 1e5 <= abs(v) <= 5e5
        if c.name.startswith("delta_p drift"):
            assert 5e4 <= abs(v) <= 5e5
            # due 1 s after the offset reaches 0.1 MPa
            assert c.deadline_s == pytest.approx(1e5 / abs(v) + DRIFT_DEADLINE_S)
            assert c.duration_s > c.onset_s + c.deadline_s
        elif c.name.startswith("delta_p gain"):
            assert 0.1 <= abs(v - 1.0) <= 0.2
        elif "glitch" in c.name:
            assert 5e-5 <= abs(v) <= 2e-4
        elif "noise" in c.name:
            assert 3.0 <= v <= 10.0
        elif "dropout" in c.name:
            assert 0.01 <= c.entry["duration_s"] <= 0.05
        if not c.name.startswith("delta_p drift"):
            assert c.deadline_s == ABRUPT_DEADLINE_S
        if c.sensor == "":
            assert sc.disturbances and not sc.sensor_faults
        else:
            assert sc.sensor_faults[0].sensor == c.sensor
    with pytest.raises(ParameterError, match="did you mean"):
        fault_cases([1000], ["delta_p bias 0.1-0.5 MPA"])


def test_nine_condition_runs_hold_every_condition_once():
    sc = scenario_from_dict(nine_condition_scenario(1000))
    assert sorted(s.condition for s in sc.segments) == list(range(1, 10))


def test_steady_mask_leaves_out_the_settling_time():
    fs = 1e4
    t = np.arange(30000) / fs
    omega = np.where(t < 1.0, 100.0, -100.0)
    cond = np.where(t < 2.0, 1, 2)
    m = _steady_mask(t, omega, cond, fs)
    assert not m[(t < 0.3)].any() and m[(t >= 0.3) & (t < 1.0)].all()
    assert not m[(t >= 1.0) & (t < 1.3)].any() and not m[(t >= 2.0) & (t < 2.3)].any()
    assert m[t >= 2.3].all()


def test_settings_round_trip_through_toml(tmp_path):
    st = DetectorSettings(
        "imm-ekf",
        True,
        NoveltyConfig(threshold=tuple(float(i + 1) for i in range(9)), window=150, false_alarm=0.002),
        IsolationConfig(thresholds={"glitch": 2e-5, "consistency": 3e4}, false_alarm=0.001, source="calibrated"),
    )
    path = tmp_path / "d.toml"
    path.write_text(detector_settings_to_toml([st], "made by a test"))
    back = load_detector_settings("imm-ekf", True, path)
    assert back.novelty == st.novelty
    assert back.isolation.thresholds == st.isolation.thresholds and back.isolation.source == "calibrated"
    assert load_detector_settings("imm-ekf", False, path).novelty is None
    path.write_text("[isolation\n")
    with pytest.raises(ParameterError, match="invalid TOML"):
        load_detector_settings("imm-ekf", True, path)


def test_packaged_settings_load():
    st = load_detector_settings("imm-svsf-vbl", True)
    assert st.isolation.source == "calibrated" and st.isolation.thresholds
    assert st.novelty is not None and len(st.novelty.threshold) == 9


def test_check_marks_named_sensors_unknown_unless_dropped():
    from ehafdd.plant import simulate

    d = {
        "input": {"kind": "steps", "amplitude_rad_s": 100.0, "period_s": 2.0},
        "segment": [{"duration_s": 1.0, "condition": 1}],
        "sensor_fault": [{"sensor": "delta_p", "kind": "stuck", "start_s": 0.5}],
    }
    df = simulate(d, seed=3).to_pandas(true_state=False)
    keep = check_diagnosis(df, "imm-ekf", isolation=IsolationConfig(), drop=False)
    named = keep.sensor_fault != ""
    assert named.sum() > 4000 and (keep.decision[named] == -1).all()
    dropped = check_diagnosis(df, "imm-ekf", isolation=IsolationConfig(), drop=True)
    assert (dropped.sensor_fault == keep.sensor_fault).all()
    assert (dropped.decision[named] >= 0).all()
    out = dropped.to_pandas()
    assert out["sensor_fault"].iloc[-1] == "delta_p" and out["sensor_fault"].iloc[0] == ""
    with pytest.raises(ParameterError, match="needs the sensor-fault tests"):
        check_diagnosis(df, "imm-ekf", drop=True)


def test_score_one_row_with_the_packaged_settings():
    from ehafdd.evaluation.faults import score_faults

    st = load_detector_settings("imm-svsf-vbl", True)
    sc = score_faults(st, [1000], ["delta_p gain 10-20 %"], nine=False)
    row = sc.table.iloc[0]
    assert row["runs"] == 1 and row["flagged"] == 1.0 and row["named_correctly"] == 1.0
    assert sc.cases.iloc[0]["first_named"] == "delta_p"
    assert 0.0 <= sc.cases.iloc[0]["delay_s"] <= 0.2


def test_product_settings_are_keyed_to_the_product_configuration(tmp_path):
    from ehafdd.defaults import PRODUCT
    from ehafdd.novelty import PRODUCT_SETTINGS_FILE, config_key

    st = load_detector_settings(PRODUCT.strategy, PRODUCT.filtered, config=PRODUCT)
    # the packaged product file was calibrated for exactly this configuration (recalibrate when it changes:
    # ehafdd evaluate faults --product --novelty-margin 2 --novelty-settle 0.3 --write-settings FILE)
    assert st.novelty is not None and len(st.novelty.threshold) == 9 and st.novelty.settle == 3000
    assert st.source == f"<packaged {PRODUCT_SETTINGS_FILE}>"
    # the decision rule and the levels do not enter the key; the bank, measurements and R do
    from ehafdd.defaults import DecisionRule

    assert load_detector_settings(PRODUCT.strategy, True, config=PRODUCT.replace(rule=DecisionRule())).novelty
    for other in (PRODUCT.replace(bank="interacting"), PRODUCT.replace(r_source="thesis"),
                  PRODUCT.replace(bank_params="thesis"), PRODUCT.replace(r_window_s=0.5)):  # fmt: skip
        assert load_detector_settings(PRODUCT.strategy, True, config=other).novelty is None
    # round trip of a file written for a configuration; the diagnose-defaults file is not one
    nc = NoveltyConfig(threshold=tuple(float(i + 1) for i in range(9)), settle=3000, step_rad_s=2.0)
    path = tmp_path / "p.toml"
    path.write_text(detector_settings_to_toml([DetectorSettings(PRODUCT.strategy, True, nc, IsolationConfig())],
                                              "a test", config=PRODUCT))  # fmt: skip
    back = load_detector_settings(PRODUCT.strategy, True, path, config=PRODUCT)
    assert back.novelty == nc
    assert load_detector_settings(PRODUCT.strategy, True, path).novelty is None  # made for a configuration
    import tomllib

    assert tomllib.loads(path.read_text())["config"] == config_key(PRODUCT)
    assert load_detector_settings(PRODUCT.strategy, True, config=None).novelty is not None  # the diagnose defaults
    # the packaged bank enters by its values: a re-identified bank no longer matches
    import hashlib

    from ehafdd.defaults import bank_parameters
    from ehafdd.params import params_to_toml

    text = params_to_toml(bank_parameters(PRODUCT))
    assert config_key(PRODUCT)["bank_params_digest"] == hashlib.sha256(text.encode()).hexdigest()[:16]
    assert (
        config_key(PRODUCT.replace(bank_params="thesis"))["bank_params_digest"]
        != config_key(PRODUCT)["bank_params_digest"]
    )


def test_steady_mask_of_a_smooth_command_leaves_out_only_steps_and_changes():
    fs = 1e4
    t = np.arange(20000) / fs
    omega = 100.0 * np.sin(2 * np.pi * t)  # under 0.07 rad/s per sample: no step
    cond = np.where(t < 1.5, 1, 4)
    m = _steady_mask(t, omega, cond, fs)
    assert not m[t < 0.3].any() and m[(t >= 0.3) & (t < 1.5)].all()
    assert not m[(t >= 1.5) & (t < 1.8)].any() and m[t >= 1.8].all()


def test_a_case_does_not_depend_on_the_other_rows_chosen():
    full = {(c.name, c.seed): c for c in fault_cases([1000, 1001])}
    for c in fault_cases([1001, 1000], ["load 300-1000 N", "delta_p stuck"]):
        assert c == full[(c.name, c.seed)]
