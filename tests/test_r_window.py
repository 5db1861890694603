"""The start-up skip of the data R window (``DiagnosisConfig.r_settle_s``, ``steady_noise_window``).

Oracles: a sample-by-sample reference of the stretch rule written out here; the known
white-noise variances of a synthetic run that starts from rest (analytic); a stream read
only up to the decided window equals the batch estimate on the whole log.
"""

from __future__ import annotations

import json
import warnings

import numpy as np
import pandas as pd
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from ehafdd.cli import main
from ehafdd.defaults import PRODUCT, bank_parameters, noise_from_data, r_window, resolve_noise
from ehafdd.errors import EhafddWarning
from ehafdd.measurements import command_is_steady, estimate_measurement_noise, steady_noise_window


def _reference(t, om, w, settle, search, shortest):
    """The rule of ``steady_noise_window`` on the whole log, sample by sample."""
    n = t.size
    i0 = 0
    while i0 < n:
        a = t[i0] + settle
        if a > t[0] + search:
            return None
        e = i0 + 1
        while e < n and command_is_steady(om[i0 : e + 1]):
            e += 1
        b = min(a + w, t[e]) if e < n else a + w
        if b - a >= shortest and (e < n or t[-1] >= b):
            return (a, b)
        if e >= n:
            return None
        i0 = e
    return None


def _steps(seed: int, n: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    om = np.empty(n)
    k = 0
    while k < n:
        m = int(rng.integers(50, 3000))
        om[k : k + m] = rng.choice([0.0, 3.0, 40.0, 100.0, -106.81]) + rng.normal(0.0, 1.0, min(m, n - k))
        k += m
    return om


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 2**16))
def test_window_rule_against_the_reference_and_prefixes(seed):
    dt, n = 1e-3, 6000
    t = np.arange(n) * dt
    om = _steps(seed, n)
    got, final = steady_noise_window(t, om, 0.8, 0.1, search_s=3.0)
    ref = _reference(t, om, 0.8, 0.1, 3.0, 0.4)
    assert (got is None and ref is None) or got == pytest.approx(ref, abs=1e-12)
    if got is not None:
        sel = (t >= got[0]) & (t < got[1])
        assert command_is_steady(om[sel]) and got[1] - got[0] >= 0.4 - 1e-12
    # a prefix that decides the window gives the whole log's
    for m in (1, 50, 700, 1500, 2999, 4100):
        w, fin = steady_noise_window(t[:m], om[:m], 0.8, 0.1, search_s=3.0)
        if fin:
            assert w == got
            if got is not None:
                assert t[m - 1] >= got[1]


def test_window_rule_cases():
    t = np.arange(90_000) * 1e-4
    test1 = np.where((t // 1.0) % 2 == 0, 106.81, -106.81)  # a step every second, as Test 1
    assert steady_noise_window(t, test1, 1.0, 0.2) == ((0.2, 1.0), True)
    assert steady_noise_window(t, np.full(t.size, 50.0), 1.0, 0.2) == ((0.2, 1.2), True)
    sine = 110.0 * np.sin(2 * np.pi * 0.45 * t)  # never steady for 0.5 s
    assert steady_noise_window(t, sine, 1.0, 0.2) == (None, False)  # a 9 s log: shorter than the search
    long_t = np.arange(120_000) * 1e-4
    assert steady_noise_window(long_t, 110.0 * np.sin(2 * np.pi * 0.45 * long_t), 1.0, 0.2) == (None, True)


def _from_rest(n=15_000, dt=1e-4, sx=2e-6, sp=5e4, seed=3):
    """Starts from rest: velocity and pressure rise with a 20 ms time constant, then hold; white sensor noise."""
    rng = np.random.default_rng(seed)
    t = np.arange(n) * dt
    rise = 1.0 - np.exp(-t / 0.02)
    v = 0.02 * rise  # 20 mm/s
    x = np.cumsum(v) * dt + rng.normal(0.0, sx, n)
    dp = 2.0e6 * rise + rng.normal(0.0, sp, n)
    return pd.DataFrame({"t": t, "omega_cmd": np.full(n, 100.0), "position_m": x, "delta_p_pa": dp}), sx, sp


def test_settled_window_gives_the_sensor_noise_where_the_head_does_not():
    run, sx, sp = _from_rest()
    cfg = PRODUCT.replace(filtered=False, r_settle_s=0.2)
    assert r_window(cfg, run) == ((0.2, 1.2), True)
    d = noise_from_data(cfg, run, 1e-4)["svsf_diag"]
    tol = 5 * np.sqrt(2.0 / 10_000)
    assert abs(d[3] / sp**2 - 1) < tol
    assert abs(d[1] / (2 * sx**2 / 1e-8) - 1) < 2 * tol  # backward differences: lag-1 correlation -1/2
    head = noise_from_data(cfg.replace(r_settle_s=0.0), run, 1e-4)["svsf_diag"]
    assert head[3] > 10 * sp**2  # the start from rest counted as noise
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", EhafddWarning)
        _, notes = resolve_noise(cfg, bank_parameters(cfg), run)
        _, head_notes = resolve_noise(cfg.replace(r_settle_s=0.0), bank_parameters(cfg), run)
    assert not any("pressure variance" in w for w in notes) and any("pressure variance" in w for w in head_notes)
    # same samples as an explicit segment
    seg = estimate_measurement_noise(run, False, segment_s=(0.2, 1.2), detrend=True, causal=True, sample_time=1e-4)
    np.testing.assert_array_equal(seg["svsf"], noise_from_data(cfg, run, 1e-4)["svsf"])


def test_cli_states_the_window_and_monitor_equals_diagnose(tmp_path, capsys):
    run, _, _ = _from_rest(n=8000)
    src = tmp_path / "run.csv"
    run.to_csv(src, index=False)
    a, b = tmp_path / "a.parquet", tmp_path / "b.parquet"
    opts = ["--r-window", "0.3", "--r-settle", "0.05", "--strategy", "imm-ekf"]
    assert main(["diagnose", str(src), "--out", str(a), "--json", *opts]) == 0
    js = json.loads(capsys.readouterr().out)["config"]
    assert js["r_settle_s"] == 0.05 and "from 0.05 s after the start" in js["description"]
    assert main(["monitor", str(src), "--chunk", "333", "--decimate", "1", "--out", str(b), "--json", *opts]) == 0
    summary = json.loads(capsys.readouterr().out.splitlines()[-1])["summary"]
    assert summary["config"]["r_diag"] == js["r_diag"]
    pd.testing.assert_frame_equal(pd.read_parquet(b), pd.read_parquet(a), check_exact=True)
    # an explicit --r-window S alone is the head exactly
    assert main(["diagnose", str(src), "--out", str(a), "--json", "--r-window", "0.3", "--strategy", "imm-ekf"]) == 0
    js = json.loads(capsys.readouterr().out)["config"]
    assert js["r_settle_s"] == 0.0 and "the first 0.3 s of the log" in js["description"]
