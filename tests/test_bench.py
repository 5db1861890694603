"""Benchmark harness (ehafdd.bench, ehafdd bench): schema, the filterpy baseline, long-log streaming.

No timing assertions: only that the benchmarks run and report positive numbers.  The
filterpy IMM is an independent implementation of the same IMM (oracle): with the exact
Gaussian likelihood it must reproduce ehafdd's mode probabilities.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pandas as pd
import pytest

from ehafdd.bench import (
    FilterpyIMM,
    bench_measurements,
    filterpy_available,
    long_log_benchmark,
    machine_info,
    peak_rss_mb,
    run_benchmark,
    tiled_run_chunks,
)
from ehafdd.cli import main
from ehafdd.errors import ParameterError
from ehafdd.imm import BankSpec, IMMRunner
from ehafdd.strategies import strategy_names

needs_filterpy = pytest.mark.skipif(not filterpy_available(), reason="filterpy not installed (dev dependency)")

STRATEGY_KEYS = {"reference_us_per_step", "fast_us_per_step", "realtime_factor"}


def test_bench_measurements_cover_all_conditions():
    m = bench_measurements(0.09)
    assert m.omega.shape == (900,)
    assert m.z("ekf").shape == (900, 2) and m.z("svsf").shape == (900, 4)
    with pytest.raises(ParameterError, match="seconds"):
        bench_measurements(0.0)


@needs_filterpy
def test_run_benchmark_schema_and_positive_numbers():
    res = run_benchmark(seconds=0.05, repeats=1, reference_steps=8, filterpy_steps=8)
    d = res.to_dict()
    assert set(d["strategies"]) == set(strategy_names())  # every registered strategy (UKF, SIF too)
    for v in d["strategies"].values():
        assert STRATEGY_KEYS <= set(v)
        for k in ("reference_us_per_step", "fast_us_per_step", "realtime_factor", "speedup_vs_reference"):
            assert v[k] > 0 and math.isfinite(v[k])
        # definition: real-time factor = sample time / wall time per step
        assert v["realtime_factor"] == pytest.approx(1e-4 / (v["fast_us_per_step"] * 1e-6))
        assert v["compile_time_s"] >= 0
        # the fast path and the reference agree on the slice timed
        assert v["max_abs_diff_vs_reference"] < 1e-8
        # the severity row and the pipeline with severity, measured in the same rounds
        for k in ("severity_us_per_step", "pipeline_severity_us_per_step", "pipeline_severity_over_kernel"):
            assert v[k] > 0 and math.isfinite(v[k])
        assert v["pipeline_severity_over_kernel"] == pytest.approx(
            v["pipeline_severity_us_per_step"] / v["fast_us_per_step"]
        )
        # the rule's ratios are to the product kernel row (the bank the pipeline runs)
        for k in ("product_kernel_us_per_step", "product_kernel_cpu_us_per_step", "pipeline_over_product_kernel"):
            assert v[k] > 0 and math.isfinite(v[k])
        assert v["pipeline_over_product_kernel"] == pytest.approx(
            v["pipeline_us_per_step"] / v["product_kernel_us_per_step"]
        )
        assert v["pipeline_severity_over_product_kernel_cpu"] == pytest.approx(
            v["pipeline_severity_cpu_us_per_step"] / v["product_kernel_cpu_us_per_step"]
        )
        assert v["pipeline_isolation_over_product_kernel_cpu"] == pytest.approx(
            v["pipeline_isolation_cpu_us_per_step"] / v["product_kernel_cpu_us_per_step"]
        )
    # novelty thresholds are packaged for the product strategy: its row is timed
    nov = d["strategies"]["imm-svsf-vbl"]["pipeline_novelty_over_product_kernel_cpu"]
    assert nov > 0 and math.isfinite(nov)
    assert d["filterpy_us_per_step"] > 0
    assert d["speedup_vs_filterpy"] == pytest.approx(
        d["filterpy_us_per_step"] / d["strategies"]["imm-ekf"]["fast_us_per_step"]
    )
    assert d["filterpy_exact_max_abs_diff"] < 1e-6
    json.dumps(d)  # JSON-serialisable as it is
    table = res.table()
    assert "imm-svsf-vbl" in table and "filterpy" in table and "pipe+sev" in table and "prod.kern" in table
    assert "pipe+nov" in table and "pipe+iso" in table
    df = res.to_pandas()
    assert list(df["strategy"]) == list(strategy_names())


def test_run_benchmark_rejects_unknown_strategy():
    with pytest.raises(ParameterError, match="strategy"):
        run_benchmark(seconds=0.05, strategies=("imm-nope",), repeats=1)


@needs_filterpy
@pytest.mark.parametrize("seed", [0, 3])
def test_filterpy_imm_with_exact_likelihood_matches_ehafdd(seed):
    """filterpy's IMMEstimator over nine EKFs (independent code) = ehafdd IMM-EKF, to 1e-8.

    Data from the lumped plant (the filter model itself) so that the comparison does not
    hinge on the rig's calibration: on rig data that start at rest, sgn(x2) of eq. (6-4)
    switches the model on rounding-level differences of the velocity estimate, and some
    seeds bifurcate (two correct implementations lock onto different modes; docs/performance.md).
    """
    meas = bench_measurements(0.2, seed=seed, plant="lumped")
    spec = BankSpec("imm-ekf")
    n = 400
    om, z = meas.omega[:n], meas.z("ekf")[:n]
    mu_fp, x_fp = FilterpyIMM(spec, exact_likelihood=True).run(om, z)
    mu, x = IMMRunner(spec).process_measurements(om, z)
    np.testing.assert_allclose(mu_fp, mu, atol=1e-8, rtol=0)
    np.testing.assert_allclose(x_fp[:, 0], x[:, 0], atol=1e-12, rtol=1e-7)
    np.testing.assert_allclose(x_fp[:, 3], x[:, 3], atol=1e-3, rtol=1e-7)


@needs_filterpy
def test_filterpy_likelihood_drops_position_channel():
    """The pitfall behind the stock-filterpy mismatch: allow_singular cuts S's small eigenvalue.

    With S = diag(R_x, R_dP) of the thesis (1e-12 m^2, 2.7254e9 Pa^2) scipy's
    pseudo-determinant treats the position direction as singular, so a position
    innovation of 100 standard deviations does not change the likelihood.
    """
    from filterpy.stats import logpdf

    S = np.diag([1e-12, 2.7254e9])
    near = logpdf(np.array([0.0, 1e4]), cov=S)
    far = logpdf(np.array([1e-4, 1e4]), cov=S)  # 100 sigma off in position
    assert far == pytest.approx(near, abs=1e-9)
    exact = -0.5 * (1e-4**2 / 1e-12)  # what the exact density loses
    assert exact < -1e3


@needs_filterpy
def test_filterpy_baseline_only_for_ekf():
    with pytest.raises(ParameterError, match="EKF"):
        FilterpyIMM(BankSpec("imm-svsf-vbl"))


@needs_filterpy
def test_cli_bench_json(capsys):
    rc = main(["bench", "--json", "--seconds", "0.03", "--repeats", "1", "--reference-steps", "5",
               "--filterpy-steps", "5", "--quiet"])  # fmt: skip
    assert rc == 0
    d = json.loads(capsys.readouterr().out)
    assert set(d) >= {"strategies", "filterpy_us_per_step", "speedup_vs_filterpy"}
    assert all(STRATEGY_KEYS <= set(v) for v in d["strategies"].values())
    assert d["speedup_vs_filterpy"] > 0


def test_run_benchmark_without_filterpy():
    res = run_benchmark(seconds=0.03, strategies=("imm-svsf-vbl",), repeats=1, reference_steps=5, filterpy=False)
    d = res.to_dict()
    assert d["filterpy_us_per_step"] is None and d["speedup_vs_filterpy"] is None
    assert d["strategies"]["imm-svsf-vbl"]["fast_us_per_step"] > 0
    assert "no filterpy baseline" in res.table()


def test_cli_bench_long_log(capsys):
    rc = main(["bench", "--json", "--seconds", "0.03", "--repeats", "1", "--reference-steps", "5",
               "--strategies", "imm-ekf", "--no-filterpy", "--long-log", "0.5", "--long-log-strategy", "imm-ekf",
               "--quiet"])  # fmt: skip
    assert rc == 0
    d = json.loads(capsys.readouterr().out)
    assert d["long_log"]["samples"] == 5000 and d["long_log"]["peak_rss_mb"] > 0


def test_cli_bench_text_and_errors(capsys):
    rc = main(["bench", "--seconds", "0.03", "--repeats", "1", "--reference-steps", "5", "--strategies",
               "imm-ekf", "--no-filterpy", "--quiet"])  # fmt: skip
    assert rc == 0
    out = capsys.readouterr().out
    assert "imm-ekf" in out and "us/step" in out
    assert main(["bench", "--seconds", "-1"]) == 2
    assert "--seconds" in capsys.readouterr().err


def _base(n: int = 2000) -> pd.DataFrame:
    k = np.arange(n)
    return pd.DataFrame(
        {
            "t": k * 1e-4,
            "omega_cmd": np.where((k // 500) % 2 == 0, 100.0, -100.0),
            "position_m": 1e-3 * np.sin(k / 300.0) + 2e-6 * k,
            "delta_p_pa": 1e5 * np.cos(k / 200.0),
            "condition": 1 + (k // 250) % 9,
        }
    )


def test_tiled_chunks_continuous_and_chunk_independent():
    base = _base()
    a = pd.concat(list(tiled_run_chunks(base, 0.7, chunk_rows=1234)), ignore_index=True)
    b = pd.concat(list(tiled_run_chunks(base, 0.7, chunk_rows=7000)), ignore_index=True)
    pd.testing.assert_frame_equal(a, b)
    assert len(a) == 7000
    np.testing.assert_allclose(np.diff(a["t"]), 1e-4, rtol=1e-9)
    # position continuous at the joins: the step there equals the last step of the base
    x = a["position_m"].to_numpy()
    step_join = x[2000] - x[1999]
    assert step_join == pytest.approx(base["position_m"].iloc[-1] - base["position_m"].iloc[-2], rel=1e-9)
    # the rest repeats the base
    np.testing.assert_array_equal(a["delta_p_pa"].to_numpy()[2000:4000], base["delta_p_pa"].to_numpy())


def test_long_log_generate_and_parquet_agree(tmp_path):
    """The same tiled log through memory and through Parquet + ehafdd.io gives the same decisions."""
    out_g = tmp_path / "g.parquet"
    out_p = tmp_path / "p.parquet"
    kw = dict(strategy="imm-ekf", chunk_rows=7_000, decimate=50, base_s=9.0)
    g = long_log_benchmark(2.0, source="generate", out=out_g, **kw)
    p = long_log_benchmark(2.0, source="parquet", out=out_p, workdir=tmp_path, **kw)
    assert g.samples == p.samples == 20_000
    assert g.output_rows == p.output_rows == 400
    assert g.peak_rss_mb > 0 and g.throughput_samples_per_s > 0 and g.realtime_factor > 0
    dg, dp = pd.read_parquet(out_g), pd.read_parquet(out_p)
    pd.testing.assert_frame_equal(dg, dp, check_exact=False, rtol=1e-9, atol=1e-12)
    assert (g.final_condition, g.events) == (p.final_condition, p.events)
    assert not list(tmp_path.glob("ehafdd-longlog-*"))  # the temporary input is removed


def test_long_log_bad_source():
    with pytest.raises(ParameterError, match="source"):
        long_log_benchmark(1.0, source="csv")


def test_machine_info_and_rss():
    info = machine_info()
    assert info["cpu_count"] >= 1 and info["numba"]
    assert peak_rss_mb() > 10


@pytest.mark.slow
def test_cold_compile_time():
    from ehafdd.bench import cold_compile_time

    t = cold_compile_time(("imm-ekf",))
    assert t["imm-ekf"] > 0


@pytest.mark.filterwarnings("ignore:R by eq. 6-8")  # a 0.3 s run: every condition in the R window
@pytest.mark.parametrize("strategy", ["imm-ekf", "imm-svsf-vbl"])
def test_product_kernel_is_the_bank_the_pipeline_runs(strategy):
    # the product kernel row times the bank of the pipeline row: on its inputs the kernel gives the
    # mode probabilities of the product diagnosis of the same run (to the bit), and it is the
    # configuration's bank kind, not the interacting kernel row's
    from ehafdd.bench import bench_run, product_kernel_inputs
    from ehafdd.defaults import PRODUCT
    from ehafdd.imm import diagnose_with

    run = bench_run(0.3)
    spec, interacting, om, z = product_kernel_inputs(strategy, run)
    cfg = PRODUCT.replace(strategy=strategy)
    assert interacting == cfg.interacting and spec.filtered == cfg.filtered
    mu = IMMRunner(spec, interacting=interacting).process_measurements(om, z)[0]
    ref = diagnose_with(run, cfg).mode_probabilities
    np.testing.assert_array_equal(mu, ref)
