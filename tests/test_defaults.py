"""The diagnosis configuration (ehafdd.defaults): product and thesis defaults, R sources, packaged bank."""

from __future__ import annotations

import json
import warnings

import numpy as np
import pandas as pd
import pytest

from ehafdd import decision, evaluation
from ehafdd.cli import main
from ehafdd.defaults import (
    PRODUCT,
    THESIS,
    DecisionRule,
    DiagnosisConfig,
    bank_parameters,
    noise_from_file,
    r_window_warnings,
    resolve_noise,
)
from ehafdd.errors import EhafddError, EhafddWarning, ParameterError
from ehafdd.evaluation.benchmark import bank_config
from ehafdd.measurements import estimate_measurement_noise
from ehafdd.params import load_params


def test_benchmark_and_decision_views_are_built_from_product():
    assert decision.PRODUCT_RULE is PRODUCT.rule and decision.THESIS_RULE is THESIS.rule
    assert decision.DecisionRule is DecisionRule
    cfg = evaluation.benchmark.PRODUCT_CONFIG
    assert cfg == bank_config(PRODUCT)
    assert (cfg.strategy, cfg.bank, cfg.filtered, cfg.r_source, cfg.bank_params, cfg.causal) == (
        PRODUCT.strategy, PRODUCT.bank, PRODUCT.filtered, "data", PRODUCT.bank_params, PRODUCT.causal,
    )  # fmt: skip
    # the thesis configuration is the benchmark's "as reproduced" source
    t = bank_config(THESIS)
    assert (t.bank, t.r_source, t.bank_params, t.causal) == ("interacting", "test1", "given", False)


def test_config_validation_and_replace():
    with pytest.raises(ParameterError, match="bank"):
        DiagnosisConfig("x", "imm-ekf", bank="mixed")
    with pytest.raises(ParameterError, match="r_segment_s"):
        DiagnosisConfig("x", "imm-ekf", r_segment_s=(2.0, 1.0))
    with pytest.raises(ParameterError, match="r_window_s"):
        DiagnosisConfig("x", "imm-ekf", r_window_s=float("nan"))
    same = PRODUCT.replace(strategy=PRODUCT.strategy)
    assert same.name == "product" and same == PRODUCT
    other = PRODUCT.replace(filtered=False)
    assert other.name == "custom" and not other.filtered
    d = PRODUCT.to_dict()
    assert d["rule"]["confirm_s"] == PRODUCT.rule.confirm_s and d["bank"] == PRODUCT.bank
    assert "independent bank" in PRODUCT.describe() and "1 s" in PRODUCT.describe()


def test_packaged_bank_regenerates_from_the_plant(tmp_path, capsys):
    """The shipped eq. 6-5 plant-identified bank is what `ehafdd calibrate --bank-params` writes (rtol 1e-9).

    (The product's orifice-law bank has the same test in tests/test_leakage_law.py.)
    """
    import dataclasses

    out = tmp_path / "bank.toml"
    assert main(["calibrate", "--bank-params", str(out)]) == 0
    capsys.readouterr()
    new = load_params(out)
    shipped = bank_parameters(dataclasses.replace(PRODUCT, bank_params="plant-identified"))
    for name, lvl in shipped.leakage.items():
        np.testing.assert_allclose([new.leakage[name].coefficient, new.leakage[name].offset],
                                   [lvl.coefficient, lvl.offset], rtol=1e-9)  # fmt: skip
    for name, lvl in shipped.friction.items():
        f = new.friction[name]
        np.testing.assert_allclose([f.a1, f.a2, f.a3], [lvl.a1, lvl.a2, lvl.a3], rtol=1e-9)
    assert new == shipped
    # only the laws differ from the printed parameter set
    thesis = bank_parameters(THESIS)
    assert shipped.actuator == thesis.actuator and shipped.filters == thesis.filters


def _noisy_run(n=12_000, dt=1e-4, sx=2e-6, sp=5e4, seed=1):
    rng = np.random.default_rng(seed)
    t = np.arange(n) * dt
    v = 0.01  # 10 mm/s ramp
    x = v * t + rng.normal(0.0, sx, n)
    dp = 1.0e6 + rng.normal(0.0, sp, n)
    return pd.DataFrame({"t": t, "omega_cmd": np.full(n, 100.0), "position_m": x, "delta_p_pa": dp}), sx, sp


def test_data_r_matches_the_known_noise():
    """Unfiltered causal channels of a ramp plus white noise: R_dP = sp^2, R_vel = 2 sx^2 / dt^2 (backward differences)."""
    run, sx, sp = _noisy_run()
    r = estimate_measurement_noise(run, filtered=False, causal=True, detrend=True, window_s=1.0, sample_time=1e-4)
    d = r["svsf_diag"]
    n = 10_000 - 2  # the first second, less the start-up samples
    tol = 5 * np.sqrt(2.0 / n)  # 5 standard errors of a variance estimate
    assert d[0] == 1e-12  # the encoder rule
    assert abs(d[3] / sp**2 - 1) < tol
    # successive backward differences are correlated (lag-1 coefficient -1/2), a looser bound
    assert abs(d[1] / (2 * sx**2 / 1e-8) - 1) < 2 * tol
    np.testing.assert_array_equal(r["ekf"], np.diag([d[0], d[3]]))
    # a mean instead of a line counts the ramp as noise in no channel but the position (which is fixed)
    flat = estimate_measurement_noise(run, filtered=False, causal=True, detrend=False, window_s=1.0, sample_time=1e-4)
    assert abs(flat["svsf_diag"][3] / d[3] - 1) < 1e-3


def test_thesis_form_is_the_experiments_estimator():
    from ehafdd.experiments import estimate_measurement_noise as thesis_form

    run, _, _ = _noisy_run()
    a = thesis_form(run, True, (0.2, 0.9))
    b = estimate_measurement_noise(run, True, segment_s=(0.2, 0.9))
    for k in ("ekf", "svsf", "svsf_diag"):
        np.testing.assert_array_equal(a[k], b[k])


def test_r_window_warnings():
    run, _, _ = _noisy_run()
    p = bank_parameters(PRODUCT)
    cfg = PRODUCT.replace(filtered=False)
    noise = {"svsf": np.diag([1e-12, 1e-5, 1e-4, 2.7e9])}  # close to the file's unfiltered R
    assert r_window_warnings(cfg, run, noise, p) == []
    stepped = run.assign(omega_cmd=np.where(run["t"] < 0.5, 50.0, 120.0))
    assert any("not steady" in w for w in r_window_warnings(cfg, stepped, noise, p))
    labelled = run.assign(condition=np.where(run["t"] < 0.5, 1, 3))
    assert any("condition(s) 3" in w for w in r_window_warnings(cfg, labelled, noise, p))
    loud = {"svsf": np.diag([1e-12, 1e-5, 1e-4, 1e12])}
    assert any("pressure variance" in w for w in r_window_warnings(cfg, run, loud, p))


def test_r_from_files(tmp_path):
    toml = tmp_path / "r.toml"
    toml.write_text("ekf_filtered = [1e-12, 2e7]\nsvsf_filtered = [1e-12, 3e-8, 7e-4, 2e7]\n", encoding="utf-8")
    r = noise_from_file(str(toml), True)
    assert r is not None
    np.testing.assert_array_equal(r["svsf"], np.diag([1e-12, 3e-8, 7e-4, 2e7]))
    js = tmp_path / "r.json"
    js.write_text(json.dumps({"measurement_noise_cov": {"ekf_unfiltered": [[1e-12, 0], [0, 3e9]],
                                                        "svsf_unfiltered": [1e-12, 1e-4, 1e-3, 3e9]}}))  # fmt: skip
    assert noise_from_file(str(js), False)["ekf"][1, 1] == 3e9  # type: ignore[index]
    with pytest.raises(EhafddError, match="no 'ekf_unfiltered'"):
        noise_from_file(str(toml), False)
    bad = tmp_path / "bad.toml"
    bad.write_text("ekf_filtered = [1e-12, -1]\nsvsf_filtered = [1, 1, 1, 1]\n", encoding="utf-8")
    with pytest.raises(ParameterError, match="positive definite"):
        noise_from_file(str(bad), True)
    # the packaged parameter file itself holds R
    from importlib import resources

    pkg = resources.files("ehafdd").joinpath("data/thesis.toml")
    thesis = noise_from_file(str(pkg), True)
    np.testing.assert_array_equal(thesis["svsf"], bank_parameters(THESIS).filters.measurement_cov("svsf", True))  # type: ignore[index]
    assert noise_from_file(str(tmp_path / "log.csv"), True) is None  # a calibration log, not an R file
    p, notes = resolve_noise(PRODUCT.replace(r_source=str(toml)), bank_parameters(PRODUCT))
    np.testing.assert_array_equal(p.filters.measurement_cov("svsf", True), r["svsf"])
    assert notes == []


def test_cli_config_flags_and_errors(tmp_path, capsys):
    run, _, _ = _noisy_run(n=4000)
    src = tmp_path / "run.parquet"
    run.to_parquet(src)
    out = tmp_path / "o.parquet"
    rc = main(["diagnose", str(src), "--out", str(out), "--json", "--non-interacting", "--no-filtered",
               "--r-window", "0.05:0.35", "--strategy", "imm-ekf", "--no-levels"])  # fmt: skip
    cap = capsys.readouterr()
    assert rc == 0
    js = json.loads(cap.out)
    c = js["config"]
    assert (c["name"], c["bank"], c["filtered"], c["r_segment_s"], c["levels"]) == (
        "custom", "independent", False, [0.05, 0.35], False,
    )  # fmt: skip
    assert js["interacting"] is False and js["filtered"] is False
    assert cap.err.splitlines()[0].startswith("config: custom (imm-ekf, independent bank")
    assert "product with --strategy imm-ekf" in cap.err.splitlines()[0]
    assert "leakage_level" not in pd.read_parquet(out).columns
    for bad, msg in ((["--r-window", "0"], "--r-window"), (["--r-window", "2:1"], "--r-window"),
                     (["--r-source", str(tmp_path / "nope.csv")], "no such file"),
                     (["--bank", "interacting", "--non-interacting"], "contradicts")):  # fmt: skip
        assert main(["diagnose", str(src), "--out", str(out), *bad]) == 2
        assert msg in capsys.readouterr().err


def test_reproduce_diagnose_thesis_and_library_agree(tmp_path, capsys):
    """One short Test 1 run: reproduce, `diagnose --thesis` and diagnose_with(THESIS) give the same numbers."""
    from ehafdd.experiments import ReproduceConfig, quick_scenario, reproduce
    from ehafdd.imm import diagnose_with
    from ehafdd.plant import simulate
    from ehafdd.scenarios import load_scenario

    cfg = ReproduceConfig(tests=("test1",), strategies=("imm-svsf-vbl",), measurements=("filtered",), quick=True,
                          consistency=False, severity=False, trace_step=1)  # fmt: skip
    rep = reproduce(cfg)
    entry = rep.summary.tests["test1"]["filtered"]["imm-svsf-vbl"]
    trace = rep.traces[0]
    sc = quick_scenario(load_scenario("test1"), cfg.time_scale)
    run = simulate(sc, plant="rig", seed=0).to_pandas(true_state=False)
    seg = (1.1 * cfg.time_scale, 1.9 * cfg.time_scale)
    thesis = THESIS.replace(r_segment_s=seg)
    with warnings.catch_warnings(record=True) as rec:  # the segment lies in minor leakage, after the quick start-up
        warnings.simplefilter("always")
        lib = diagnose_with(run, thesis)
    assert any("condition(s) 2" in str(w.message) for w in rec)
    np.testing.assert_array_equal(lib.smoothed_probabilities, trace.probabilities)
    assert lib.accuracy() == pytest.approx(entry.accuracy, abs=0, rel=1e-12)
    src = tmp_path / "t1.parquet"
    run.to_parquet(src)
    out = tmp_path / "d.parquet"
    assert main(["diagnose", str(src), "--thesis", "--r-window", f"{seg[0]!r}:{seg[1]!r}", "--json",
                 "--out", str(out)]) == 0  # fmt: skip
    js = json.loads(capsys.readouterr().out)
    assert js["accuracy"] == lib.accuracy()
    table = pd.read_parquet(out)
    np.testing.assert_array_equal(table[[f"mu_smooth_{i}" for i in range(1, 10)]].to_numpy(), trace.probabilities)


def test_library_warns_about_an_untrustworthy_r_window():
    from ehafdd.imm import diagnose_with

    run, _, _ = _noisy_run(n=3000)
    stepped = run.assign(omega_cmd=np.where(run["t"] < 0.1, 50.0, 120.0))
    with warnings.catch_warnings(record=True) as rec:
        warnings.simplefilter("always")
        res = diagnose_with(stepped, PRODUCT.replace(strategy="imm-ekf", r_window_s=0.2))
    assert any(issubclass(w.category, EhafddWarning) and "not steady" in str(w.message) for w in rec)
    assert res.leakage_level is not None and res.rule == PRODUCT.rule
    with pytest.raises(ParameterError, match="come from the configuration"):
        diagnose_with(run, PRODUCT, filtered=False)


def test_product_rule_is_undetermined_at_standstill():
    """PRODUCT names nothing while the trailing-mean pump speed (100 ms) is below its minimum speed."""
    from ehafdd.imm import diagnose_with

    run, _, _ = _noisy_run(n=8000)
    t = run["t"].to_numpy()
    still = (t >= 0.2) & (t < 0.6)
    run = run.assign(omega_cmd=np.where(still, 0.0, 100.0))
    cfg = PRODUCT.replace(strategy="imm-ekf", r_window_s=0.15)
    assert cfg.rule.min_speed_rad_s == 5.0
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", EhafddWarning)
        res = diagnose_with(run, cfg)
        off = diagnose_with(run, cfg.replace(rule=DecisionRule(confirm_s=cfg.rule.confirm_s, lag_s=cfg.rule.lag_s)))
    # the 100 ms trailing mean drops below 5 rad/s 95 ms into the standstill; "undetermined" is then confirmed
    # for confirm_s like any change, and the next condition again confirm_s after the speed is back; a fixed
    # lag dates both back by up to confirm_s
    c = cfg.rule.confirm_s - min(cfg.rule.confirm_s, cfg.rule.lag_s)
    inside = (t >= 0.2 + 0.0951 + c + 1e-4) & (t < 0.6 + c)
    assert np.all(res.decision[inside] == 0) and np.all(res.leakage_level[inside] == -1)
    assert np.all(off.decision[inside] >= 1)
    assert np.all(res.decision[t < 0.2] == off.decision[t < 0.2])
