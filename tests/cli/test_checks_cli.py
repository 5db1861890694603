"""``diagnose`` and ``monitor`` with ``--novelty`` and ``--sensor-check``: faults reported, nothing before the
onset, the flags off give today's output, monitor equals diagnose."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest

from ehafdd.cli import main


@pytest.fixture(scope="module")
def faulty_log(tmp_path_factory):
    """3 s of condition 1, steps of 100 rad/s every 1.2 s; a 0.3 MPa delta_p bias from 2.0 s."""
    from ehafdd.plant import simulate

    sc = {"input": {"kind": "steps", "amplitude_rad_s": 100.0, "period_s": 2.4},
          "segment": [{"duration_s": 3.0, "condition": 1}],
          "sensor_fault": [{"sensor": "delta_p", "kind": "bias", "start_s": 2.0, "value": 3e5}]}  # fmt: skip
    run = simulate(sc, seed=5).to_pandas(true_state=False)
    path = tmp_path_factory.mktemp("checks") / "run.parquet"
    run.drop(columns=[c for c in run.columns if c.startswith("true_")]).to_parquet(path)
    return path


def test_no_novelty_is_todays_output(faulty_log, tmp_path):
    a, b = tmp_path / "a.parquet", tmp_path / "b.parquet"
    assert main(["diagnose", str(faulty_log), "--out", str(a), "--quiet"]) == 0
    assert main(["diagnose", str(faulty_log), "--no-novelty", "--no-sensor-check", "--out", str(b), "--quiet"]) == 0
    pd.testing.assert_frame_equal(pd.read_parquet(a), pd.read_parquet(b))


def test_diagnose_reports_the_fault_and_nothing_before_it(faulty_log, tmp_path, capsys):
    out = tmp_path / "c.parquet"
    plain = tmp_path / "p.parquet"
    assert main(["diagnose", str(faulty_log), "--out", str(plain), "--quiet"]) == 0
    capsys.readouterr()
    code = main(["diagnose", str(faulty_log), "--novelty", "--sensor-check", "--out", str(out), "--json", "--quiet"])
    assert code == 0
    summ = json.loads(capsys.readouterr().out)
    tab, ref = pd.read_parquet(out), pd.read_parquet(plain)
    t = tab["t"].to_numpy()
    before, late = t < 2.0, t > 2.05
    # the fault: the sensor named, decision and levels unknown / undetermined
    assert (tab["sensor_fault"].to_numpy()[late] == "delta_p").mean() > 0.95
    assert (tab["decision"].to_numpy()[late] == -1).mean() > 0.95
    assert (tab["leakage_level"].to_numpy()[late] == -1).mean() > 0.95
    # nothing before the onset: no sensor named, no unknown, the decisions of the plain run
    assert (tab["sensor_fault"].to_numpy()[before] == "").all()
    np.testing.assert_array_equal(tab["decision"].to_numpy()[before], ref["decision"].to_numpy()[before])
    assert [c for c in tab.columns if c.startswith(("nis_", "var_"))] == []
    assert set(summ["novelty"]) >= {"unknown_samples", "unknown_share", "events", "window_samples", "false_alarm"}
    assert all(ev["t_on"] >= 2.0 for ev in summ["novelty"]["events"])
    assert summ["sensor_faults"]["events"][0]["sensor"] == "delta_p"
    assert 0.3 < summ["unknown_share"] < 0.4  # scored samples with decision -1: the third after the onset


def test_novelty_refuses_an_uncalibrated_configuration(faulty_log, tmp_path, capsys):
    code = main(["diagnose", str(faulty_log), "--novelty", "--bank", "interacting", "--out",
                 str(tmp_path / "x.parquet"), "--quiet"])  # fmt: skip
    assert code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "no novelty thresholds are calibrated for this configuration" in err[0]


@pytest.mark.parametrize("missing", ["error", "predict"])
def test_monitor_checks_equal_diagnose_and_print_events(faulty_log, tmp_path, capsys, missing):
    d, m = tmp_path / f"d{missing}.parquet", tmp_path / f"m{missing}.parquet"
    flags = ["--novelty", "--sensor-check", "--missing", missing]
    assert main(["diagnose", str(faulty_log), *flags, "--out", str(d), "--quiet"]) == 0
    capsys.readouterr()
    assert main(["monitor", str(faulty_log), *flags, "--chunk", "3001", "--decimate", "1", "--out", str(m),
                 "--json", "--quiet"]) == 0  # fmt: skip
    lines = [json.loads(x) for x in capsys.readouterr().out.splitlines()]
    pd.testing.assert_frame_equal(pd.read_parquet(m), pd.read_parquet(d))
    checks = [x for x in lines if x.get("event") == "check"]
    starts = [x for x in checks if x["state"] == "start" and x["kind"] == "sensor"]
    assert starts and starts[0]["sensor"] == "delta_p" and 2.0 <= starts[0]["t"] < 2.05
    assert starts[0]["test"] == "inconsistent with p_a - p_b"
    summ = lines[-1]["summary"]
    assert summ["sensor_faults"]["samples"]["delta_p"] > 9000 and summ["sensor_faults"]["dropped"] == (
        missing == "predict"
    )
    assert summ["novelty"]["unknown_samples"] >= 0


def test_monitor_text_events(faulty_log, capsys):
    assert main(["monitor", str(faulty_log), "--sensor-check", "--quiet"]) == 0
    out = capsys.readouterr().out
    assert "sensor delta_p: inconsistent with p_a - p_b from t=2.0" in out
    assert "sensor delta_p: ended at" not in out  # the fault lasts to the end
