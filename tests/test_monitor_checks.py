"""The monitor with the novelty test and the sensor-fault tests: streaming equals batch, start/end events."""

from __future__ import annotations

import warnings

import numpy as np
import pandas as pd
import pytest

from ehafdd.defaults import PRODUCT
from ehafdd.errors import EhafddError, EhafddWarning
from ehafdd.imm import diagnose_with
from ehafdd.isolation import drop_flagged, isolate_sensor_faults
from ehafdd.monitor import CheckEvent, ConditionMonitor, prepare_monitor, run_monitor
from ehafdd.novelty import NoveltyConfig, apply_checks, detect_novelty, load_detector_settings


@pytest.fixture(scope="module")
def faulty_run():
    from ehafdd.plant import simulate

    sc = {"input": {"kind": "steps", "amplitude_rad_s": 100.0, "period_s": 2.4},
          "segment": [{"duration_s": 2.2, "condition": 1}],
          "disturbance": [{"kind": "load", "start_s": 1.35, "value": 900.0, "duration_s": 0.3}],
          "sensor_fault": [{"sensor": "delta_p", "kind": "bias", "start_s": 1.8, "value": 3e5}]}  # fmt: skip
    run = simulate(sc, seed=5).to_pandas(true_state=False)
    return run.drop(columns=[c for c in run.columns if c.startswith("true_")])


def _novelty() -> NoveltyConfig:
    # fixed thresholds (the test is about the plumbing, not the calibration): a little above the
    # steady level of this run's best filter, settle 0.3 s after the start and each command step
    return NoveltyConfig(threshold=0.05, window=200, false_alarm=0.002, settle=3000)


def _batch(run: pd.DataFrame, drop: bool) -> tuple[pd.DataFrame, np.ndarray]:
    iso_cfg = load_detector_settings("imm-svsf-vbl", True).isolation
    iso = isolate_sensor_faults(run, iso_cfg)
    log = drop_flagged(run, iso) if drop else run
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", EhafddWarning)
        d = diagnose_with(log, PRODUCT, consistency=True, missing="predict" if drop else "error")
    nov = detect_novelty(d, _novelty(), log["omega_cmd"].to_numpy())
    out = apply_checks(d, nov.unknown, iso.sensor_fault, dropped=drop)
    import dataclasses

    df = dataclasses.replace(out, nis=None, covariance=None).to_pandas()
    df["sensor_fault"] = pd.array(iso.sensor_fault.astype(str), dtype="string")
    return df, nov.unknown


def _chunks(run: pd.DataFrame, sizes: list[int]):
    lo = 0
    for n in sizes:
        if lo >= len(run):
            return
        yield run.iloc[lo : lo + n].reset_index(drop=True)
        lo += n
    if lo < len(run):
        yield run.iloc[lo:].reset_index(drop=True)


@pytest.mark.parametrize("drop", [False, True])
def test_monitor_with_checks_equals_batch_for_any_chunking(faulty_run, drop):
    want, unknown = _batch(faulty_run, drop)
    assert unknown[(faulty_run["t"] > 1.36) & (faulty_run["t"] < 1.6)].any()  # the load is seen
    iso_cfg = load_detector_settings("imm-svsf-vbl", True).isolation
    for sizes in ([997, 1, 5000, 3], [22000]):
        mon, chunks, _ = prepare_monitor(PRODUCT, _chunks(faulty_run, sizes), novelty=_novelty(), isolation=iso_cfg,
                                         drop_flagged=drop, missing="predict" if drop else "error")  # fmt: skip
        frames, events = [], []
        for ch in chunks:
            _, table = mon.process(ch)
            frames.append(table)
            events += mon.check_events
        _, table = mon.flush()  # the rows held for the fixed lag of the decisions
        frames.append(table)
        events += mon.check_events
        got = pd.concat(frames, ignore_index=True)
        pd.testing.assert_frame_equal(got, want, check_exact=True)
        starts = [e.t for e in events if e.kind == "unknown" and e.state == "start"]
        k = np.flatnonzero(np.diff(np.concatenate([[0], unknown.astype(int)])) == 1)
        assert starts == [float(faulty_run["t"].iloc[i]) for i in k]
        sens = [e for e in events if e.kind == "sensor"]
        assert sens[0].state == "start" and sens[0].sensor == "delta_p" and 1.8 <= sens[0].t < 1.85
        assert sens[0].test == "inconsistent with p_a - p_b"
        summ = mon.check_summary()
        assert summ["novelty"]["unknown_samples"] == int(unknown.sum())
        assert summ["sensor_faults"]["samples"]["delta_p"] == int((want["sensor_fault"] == "delta_p").sum())


def test_run_monitor_reports_check_events_and_counts(faulty_run):
    mon = ConditionMonitor(PRODUCT.strategy, novelty=_novelty(), decimate=100)
    seen: list[CheckEvent] = []
    summary = run_monitor(_chunks(faulty_run, [4000] * 6), mon, on_check=seen.append)
    d = summary.to_dict()
    assert d["novelty"]["events"] == sum(e.state == "start" for e in seen) > 0
    assert "sensor_faults" not in d and "checks" not in d
    ends = [e for e in seen if e.state == "end"]
    assert all(e.since < e.t for e in ends)
    assert seen[0].message().startswith("unknown condition from t=")
    assert ends[0].to_dict()["event"] == "check" and "ended at" in ends[0].message()


def test_drop_needs_the_tests_and_missing_predict():
    with pytest.raises(EhafddError, match="missing='predict'"):
        ConditionMonitor("imm-ekf", drop_flagged=True)
