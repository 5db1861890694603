"""Experiments driver: R estimation, scoring conventions, quick end-to-end runs."""

from __future__ import annotations

import json
import os
import re
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from ehafdd import experiments as ex
from ehafdd import metrics as mt


def _synthetic_run(rng: np.random.Generator, sigma_x: float, sigma_p: float, T: int = 30000) -> pd.DataFrame:
    dt = 1e-4
    t = np.arange(T) * dt
    v0 = 0.02  # constant velocity: the noise-free derivative is constant
    x = v0 * t + sigma_x * rng.normal(size=T)
    dp = 1.0e6 + sigma_p * rng.normal(size=T)
    return pd.DataFrame(
        {"t": t, "omega_cmd": np.full(T, 100.0), "position_m": x, "delta_p_pa": dp, "condition": np.ones(T, int)}
    )


def test_r_estimate_matches_white_noise_theory(rng: np.random.Generator) -> None:
    sx, sp, dt = 1e-6, 5e4, 1e-4
    run = _synthetic_run(rng, sx, sp)
    r = ex.estimate_measurement_noise(run, filtered=False, segment_s=(1.1, 1.9))
    d = r["svsf_diag"]
    # central difference of white noise: var = 2 sx^2 / (2 dt)^2 = sx^2 / (2 dt^2)
    assert d[1] == pytest.approx(sx**2 / (2 * dt**2), rel=0.06)
    assert d[3] == pytest.approx(sp**2, rel=0.06)
    assert d[0] == 1e-12  # encoder rule, not the variance of the ramp
    np.testing.assert_array_equal(r["ekf"], np.diag([d[0], d[3]]))
    np.testing.assert_array_equal(r["svsf"], np.diag(d))
    # filtering removes most of the white-noise power (55 Hz of 5 kHz: about 1 %)
    rf = ex.estimate_measurement_noise(run, filtered=True, segment_s=(1.1, 1.9))["svsf_diag"]
    assert rf[3] < 0.03 * d[3] and rf[1] < 0.03 * d[1]


def test_params_with_noise_replaces_r(params) -> None:  # noqa: ANN001
    noise = {"filtered": {"ekf": np.diag([1.0, 2.0]), "svsf": np.diag([1.0, 2.0, 3.0, 4.0])}}
    p2 = ex.params_with_noise(params, noise)
    np.testing.assert_array_equal(p2.filters.measurement_cov("ekf", True), np.diag([1.0, 2.0]))
    np.testing.assert_array_equal(p2.filters.measurement_cov("svsf", True), np.diag([1.0, 2.0, 3.0, 4.0]))
    # the unfiltered R and the original object are untouched
    np.testing.assert_array_equal(
        p2.filters.measurement_cov("ekf", False), params.filters.measurement_cov("ekf", False)
    )
    assert params.filters.measurement_cov("ekf", True)[1, 1] == pytest.approx(1.7343e7)


def test_config_validation() -> None:
    with pytest.raises(ex.ExperimentError, match="tests"):
        ex.ReproduceConfig(tests=("test4",))
    with pytest.raises(ex.ExperimentError, match="strategies"):
        ex.ReproduceConfig(strategies=("imm-nope",))  # imm-ukf is registered since the second release
    with pytest.raises(ex.ExperimentError, match="seeds"):
        ex.ReproduceConfig(seeds=0)
    assert ex.ReproduceConfig(quick=True).time_scale == 0.25
    assert ex.ReproduceConfig().time_scale == 1.0


def _scored(labels: np.ndarray, P: np.ndarray, dt: float = 0.01) -> ex._Scored:
    T = labels.size
    x = np.zeros((T, 4))
    return ex._Scored(P, P, x, x + 1.0, labels, np.arange(T) * dt, x, 0.5)


def test_test2_scoring_combines_single_condition_runs() -> None:
    # two single-condition runs (conditions 1 and 3) of a 3-mode bank
    pa = np.tile([0.7, 0.2, 0.1], (10, 1))
    pb = np.tile([0.1, 0.3, 0.6], (10, 1))
    cfg = ex.ReproduceConfig(hold_s=0.02, settle_s=0.05)
    out = ex._score_runs([_scored(np.ones(10, int), pa), _scored(np.full(10, 3), pb)], cfg, include_start=True)
    cm = out["confusion"]
    np.testing.assert_allclose(cm[:, 0], [0.7, 0.2, 0.1])
    assert np.all(np.isnan(cm[:, 1]))
    np.testing.assert_allclose(cm[:, 2], [0.1, 0.3, 0.6])
    assert out["mean_correct_probability"] == pytest.approx(0.65)
    assert out["accuracy"] == 1.0
    np.testing.assert_allclose(out["isolation_delay_s"], [0.0, 0.0])  # right from the start
    np.testing.assert_allclose(out["rmse"], np.ones(4))  # estimate 0 vs measurement 1
    assert out["false_alarm_rate"] == 0.0
    assert out["dx"]["true_detection_rate"] == 1.0 and out["dx"]["false_alarm_rate"] == 0.0


def test_aggregate_over_seeds_is_mean_and_std() -> None:
    cfg = ex.ReproduceConfig()
    lab = np.repeat([1, 2], 10)
    p1 = np.where(lab[:, None] == [1, 2], 0.8, 0.2)
    p2 = np.where(lab[:, None] == [1, 2], 0.6, 0.4)
    s = [ex._score_runs([_scored(lab, p)], cfg, False) for p in (p1, p2)]
    agg = ex._aggregate(s)
    np.testing.assert_allclose(np.diagonal(agg["confusion"]), [0.7, 0.7])
    np.testing.assert_allclose(np.diagonal(agg["confusion_std"]), [np.std([0.8, 0.6], ddof=1)] * 2)
    assert agg["seeds"] == 2
    assert set(agg["rmse"]) == set(mt.STATE_NAMES)


def test_consistency_of_samples_from_a_consistent_filter(rng: np.random.Generator) -> None:
    """Gaussian errors drawn with the filter's own P: NEES ~ chi2(4), NIS ~ chi2(2) (BLK 5.4)."""
    T = 20000
    A = rng.normal(size=(T, 4, 4))
    P = A @ np.transpose(A, (0, 2, 1)) + 0.1 * np.eye(4)
    err = np.einsum("tab,tb->ta", np.linalg.cholesky(P), rng.normal(size=(T, 4)))
    truth = rng.normal(size=(T, 4))
    nis_true = rng.chisquare(2, size=T)
    labels = np.repeat([1, 3], T // 2)
    nis = np.full((T, 3), 1e6)  # the filters of the other modes are far off
    nis[labels == 1, 0] = nis_true[labels == 1]
    nis[labels == 3, 2] = nis_true[labels == 3]

    class Res:  # the fields of DiagnosisResult that _consistency_of reads
        state = truth + err
        covariance = P
        mode_numbers = (1, 2, 3)
        strategy = "imm-ekf"

    Res.nis = nis
    c = ex._consistency_of(Res, truth, labels)
    np.testing.assert_allclose(c["nis"], nis_true)
    assert c["nis_dof"] == 2
    s0 = _scored(labels, np.full((T, 3), 1 / 3))
    sc = ex._consistency_scores([ex._Scored(**{**s0.__dict__, **c})])
    # chi-square(k): mean k (std of the mean sqrt(2k/T) ~ 0.02), 95 % inside the 95 % band
    assert sc["nees_mean"] == pytest.approx(4.0, abs=0.1) and sc["nis_mean"] == pytest.approx(2.0, abs=0.1)
    assert sc["nees_in_band"] == pytest.approx(0.95, abs=0.01) and sc["nis_in_band"] == pytest.approx(0.95, abs=0.01)
    assert sc["nees_median"] == pytest.approx(3.357, abs=0.1)  # chi2(4) median
    # a non-positive-definite covariance gives NaN for that sample only
    P2 = P.copy()
    P2[5] = -np.eye(4)
    n2 = ex._nees_safe(err, P2)
    assert np.isnan(n2[5]) and np.isfinite(np.delete(n2, 5)).all()
    agg = ex._aggregate_consistency([{"consistency": sc}, {"consistency": {**sc, "nees_mean": sc["nees_mean"] + 2}}])
    assert agg["nees_mean"] == pytest.approx(sc["nees_mean"] + 1) and agg["nees_mean_std"] == pytest.approx(np.sqrt(2))
    assert agg["nis_dof"] == 2 and agg["nis_band_95"] == pytest.approx(list(mt.chi2_interval(2)))


def _have_pipeline() -> bool:
    try:
        from ehafdd.imm import diagnose  # noqa: F401
        from ehafdd.plant import simulate  # noqa: F401
    except ImportError:
        return False
    return True


needs_pipeline = pytest.mark.skipif(not _have_pipeline(), reason="plant / imm not available")


@needs_pipeline
def test_quick_scenario_scales_durations() -> None:
    from ehafdd.scenarios import load_scenario

    sc = load_scenario("test1")
    q = ex.quick_scenario(sc, 0.25)
    assert q.duration_s == pytest.approx(0.25 * sc.duration_s)
    assert q.input.options["period_s"] == pytest.approx(0.5)
    np.testing.assert_array_equal(np.unique(q.condition_labels()), np.arange(1, 10))


@needs_pipeline
def test_quick_reproduce_test1_end_to_end(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from ehafdd.cli import main

    out = tmp_path / "q"
    rc = main(["reproduce", "test1", "--quick", "--out", str(out), "--strategies", "imm-svsf-vbl"])
    assert rc == 0
    text = (out / "summary.json").read_text()
    s = json.loads(text)
    # stderr is not a terminal here: one line per finished stage instead of a progress bar
    cap = capsys.readouterr()
    assert "reproduce: seed 0 test1: 2 runs done" in cap.err and "writing the report" in cap.err
    # the printed run time is the summary's wall time (experiments and report)
    printed = float(re.search(r"files to .* in ([0-9.]+) s;", cap.out).group(1))  # type: ignore[union-attr]
    assert printed == round(s["meta"]["wall_time_s"], 1)
    # the written summary reads back and writes out byte for byte
    assert ex.ReproductionSummary.read(out / "summary.json").to_json() == text
    e = s["test1"]["filtered"]["imm-svsf-vbl"]
    cm = np.array(e["confusion"], dtype=float)
    assert cm.shape == (9, 9)
    np.testing.assert_allclose(cm.sum(axis=0), 1.0, atol=1e-9)  # probabilities: columns sum to one
    assert 0.0 <= e["accuracy"] <= 1.0
    assert len(e["detection_delay_s"]) == 8 and len(e["isolation_delay_s"]) == 8
    assert e["thesis"]["table"] == "Table 6-11"
    assert set(e["rmse"]) == set(mt.STATE_NAMES)
    assert (out / "report.html").exists() and (out / "tables.md").exists()
    assert s["meta"]["quick"] is True
    c = e["consistency"]
    assert c["nis_dof"] == 4 and c["nees_dof"] == 4
    for k in ("nees_mean", "nees_in_band", "nis_mean", "nis_in_band"):
        assert np.isfinite(c[k]) and c[k] >= 0
    assert c["nees_in_band"] <= 1 and c["nis_in_band"] <= 1


@pytest.mark.slow
@needs_pipeline
def test_full_reproduction(tmp_path: Path) -> None:
    out = Path(os.environ.get("EHAFDD_FULL_OUT", tmp_path / "full"))
    res = ex.reproduce(ex.ReproduceConfig())
    from ehafdd.report import write_outputs

    write_outputs(res, out)
    s = res.to_dict()
    for test in ("test1", "test2"):
        for meas in ("unfiltered", "filtered"):
            for strat in ex.STRATEGIES:
                cm = np.asarray(s[test][meas][strat]["confusion"], dtype=float)
                np.testing.assert_allclose(cm.sum(axis=0), 1.0, atol=1e-9)
    assert np.asarray(s["test3"]["filtered"]["imm-svsf-vbl"]["mode_probability_mean_by_segment"]).shape == (13, 9)


def test_steady_correct_probability_leaves_out_reversals() -> None:
    # 20 samples at 10 ms, condition 1 throughout, input reversing at sample 10; the correct
    # mode has 0.2 for 50 ms after the start and after the reversal, 1.0 elsewhere.
    T = 20
    lab = np.ones(T, int)
    p1 = np.where((np.arange(T) % 10) < 5, 0.2, 1.0)
    P = np.column_stack([p1, 1 - p1])
    omega = np.where(np.arange(T) < 10, 100.0, -100.0)
    x = np.zeros((T, 4))
    s = ex._Scored(P, P, x, x, lab, np.arange(T) * 0.01, x, 0.1, omega)
    out = ex._score_runs([s], ex.ReproduceConfig(steady_window_s=0.05), include_start=False)
    assert out["mean_correct_probability"] == pytest.approx(0.6)
    assert out["mean_correct_probability_steady"] == pytest.approx(1.0)


def test_correct_mode_probability_by_step() -> None:
    # condition 2 for 6 samples; steps +50, +50, -80, -80, -80, +60 rad/s
    T = 6
    P = np.zeros((T, 3))
    P[:, 1] = [0.2, 0.4, 0.9, 0.6, 0.9, 1.0]
    P[:, 0] = 1 - P[:, 1]
    omega = np.array([50.0, 50.0, -80.0, -80.0, -80.0, 60.0])
    x = np.zeros((T, 4))
    s = ex._Scored(P, P, x, x, np.full(T, 2), np.arange(T) * 0.1, x, 0.1, omega)
    probs, speed = ex._correct_by_step(s)
    np.testing.assert_allclose(probs, [0.3, 0.8, 1.0])
    np.testing.assert_allclose(speed, [50.0, 80.0, 60.0])


def test_cli_rejects_out_that_is_a_file(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from ehafdd.cli import main

    f = tmp_path / "file.txt"
    f.write_text("x")
    assert main(["reproduce", "test1", "--quick", "--out", str(f)]) == 2
    err = capsys.readouterr().err
    assert "--out" in err and err.count("\n") == 1
    assert main(["reproduce", "test1", "--quick", "--out", str(tmp_path / "o"), "--strategies", "imm-nope"]) == 2
    assert "strategies" in capsys.readouterr().err


@needs_pipeline
def test_quick_test3_growing_leakage_entry() -> None:
    cfg = ex.ReproduceConfig(tests=("test3",), quick=True, strategies=("imm-ekf",), measurements=("filtered",))
    res = ex.reproduce(cfg)
    e = res.to_dict()["test3"]["filtered"]["imm-ekf"]
    seg = np.asarray(e["mode_probability_mean_by_segment"], dtype=float)
    assert seg.shape == (13, 9)
    np.testing.assert_allclose(seg.sum(axis=1), 1.0, atol=1e-9)
    assert e["leak_volts"][0] == 10.0 and e["leak_volts"][-1] == 1.65
    assert set(e["peak_leak_volts"]) == {"Normal", "Minor Leakage", "Major Leakage"}
    assert np.asarray(e["segment_edges_s"], dtype=float)[-1] == pytest.approx(26.0 * 0.25)
    assert [tr.test for tr in res.traces] == ["test3"]


@needs_pipeline
def test_quick_reproduce_without_consistency(tmp_path: Path) -> None:
    from ehafdd.cli import main

    out = tmp_path / "nc"
    argv = [
        "reproduce",
        "test1",
        "--quick",
        "--out",
        str(out),
        "--quiet",
        "--strategies",
        "imm-ekf",
        "--no-consistency",
    ]
    assert main(argv) == 0
    s = json.loads((out / "summary.json").read_text())
    assert s["test1"]["unfiltered"]["imm-ekf"]["consistency"] == {}
    assert not (out / "tables" / "consistency.csv").exists()


def _ten_condition_params(tmp_path: Path) -> Path:
    """The packaged parameters plus a tenth condition (a leakage level between minor and major)."""
    from importlib import resources

    text = resources.files("ehafdd").joinpath("data/thesis.toml").read_text("utf-8")
    extra = (
        "[leakage.medium]\ncoefficient_m3_per_s_pa = 4.0e-11\noffset_m3_per_s = 1.42e-5\nvalve_volts = 1.9\n\n"
        '[[condition]]\nnumber = 10\nname = "Medium Leakage"\nshort = "MedL"\nleakage = "medium"\n'
        'friction = "normal"\n\n'
    )
    text = text.replace("# Filter and IMM settings of Section 6.", extra + "# Filter and IMM settings of Section 6.")
    text = text.replace(
        "initial_mode_probabilities = [0.9, 0.0125, 0.0125, 0.0125, 0.0125, 0.0125, 0.0125, 0.0125, 0.0125]",
        "initial_mode_probabilities = [0.9, 0.0125, 0.0125, 0.0125, 0.0125, 0.0125, 0.0125, 0.0125, 0.0, 0.0125]",
    )
    p = tmp_path / "ten.toml"
    p.write_text(text)
    return p


@needs_pipeline
def test_reproduce_with_ten_conditions_writes_a_complete_report(tmp_path: Path) -> None:
    # a parameter file with a tenth condition: Test 2 runs it on the Test-2 input, the report grows a
    # row and a column, and the thesis comparison (nine conditions) is left out instead of crashing
    from ehafdd.params import load_params
    from ehafdd.report import write_outputs

    params = load_params(_ten_condition_params(tmp_path))
    assert params.n_modes == 10
    sc = ex.test2_scenario(10, params)
    assert sc.segments[0].condition == 10 and sc.segments[0].leak_volts == 1.9
    assert ex.test2_scenario(3, params).name == "test2-3"  # the nine keep their built-in scenario
    cfg = ex.ReproduceConfig(tests=("test2",), quick=True, quick_scale=0.05, params=params,
                             strategies=("imm-ekf",), measurements=("unfiltered",))  # fmt: skip
    res = ex.reproduce(cfg)
    e2 = res.summary.entry("test2", "unfiltered", "imm-ekf")
    assert isinstance(e2, ex.TestScores) and e2.confusion is not None and e2.confusion.shape == (10, 10)
    assert np.isfinite(e2.confusion[:, 9]).all()  # the tenth condition was run
    assert e2.thesis is not None and e2.thesis.confusion is None  # no 9x9 thesis matrix beside a 10x10 one
    files = write_outputs(res, tmp_path / "out")
    names = {p.name for p in files}
    assert "summary.json" in names and "report.html" in names and "test2_unfiltered_imm-ekf_confusion.png" in names
    diag = (tmp_path / "out" / "tables" / "diagonal_test2_unfiltered_imm-ekf.csv").read_text().splitlines()
    assert len(diag) == 11 and diag[10].startswith("10,MedL,")
    back = ex.ReproductionSummary.read(tmp_path / "out" / "summary.json")
    assert back.meta.extra["condition_short"][-1] == "MedL"


def test_reproduce_simulates_the_actuator_of_its_parameters():
    """``reproduce --params`` runs the rig of that parameter file (its ``[rig]`` table), and the default
    parameters give the default rig bit for bit."""
    import dataclasses

    from ehafdd.params import default_params
    from ehafdd.plant import RigParams, simulate

    p = default_params()
    cfg = ex.ReproduceConfig(quick=True)
    base = ex._simulate("test1", cfg, 0, p)
    direct = simulate(ex.quick_scenario(ex.load_scenario("test1"), cfg.time_scale), plant="rig", seed=0).to_pandas()
    np.testing.assert_array_equal(base["delta_p_pa"].to_numpy(), direct["delta_p_pa"].to_numpy())
    stiffer = dataclasses.replace(p, rig={"seal_viscous": 2.0 * RigParams().seal_viscous})
    other = ex._simulate("test1", cfg, 0, stiffer)
    assert not np.allclose(other["delta_p_pa"].to_numpy(), base["delta_p_pa"].to_numpy())
