"""Streaming = batch: chunked diagnosis equals the batch one, for every strategy and every CLI option.

Also the lost-likelihood contract: such samples are decision -1, located exactly by the
fast path (checked against the NumPy reference, which flags them sample by sample), and
over 1 % of them makes ``diagnose`` / ``monitor`` exit with status 3 after writing.
"""

from __future__ import annotations

import json
import warnings

import numpy as np
import pandas as pd
import pytest

from ehafdd.cli import main
from ehafdd.errors import NonPositiveDefiniteWarning
from ehafdd.imm import BankSpec, IMMRunner, diagnose, likelihood_status
from ehafdd.model import simulate_lumped
from ehafdd.monitor import ConditionMonitor, run_monitor
from ehafdd.params import default_params
from ehafdd.schema import DECISION_UNKNOWN, check_frame
from ehafdd.strategies import strategy_names

N = 3000
#: Irregular chunk sizes (a 1-sample chunk, a chunk shorter than the smoothing window, ...).
SIZES = (1, 2, 37, 199, 400, 1000)


def _run(n: int = N, seed: int = 0, nan_share: float = 0.0) -> pd.DataFrame:
    """Lumped-model run (eq. 6-4): +-106.81 rad/s steps, conditions 1, 4, 7, 3 in turn, noisy sensors."""
    p = default_params()
    T = p.actuator.sample_time
    k = np.arange(n)
    omega = np.where((k // 1000) % 2 == 0, 106.81, -106.81)
    cond = np.array([1, 4, 7, 3])[np.minimum(k * 4 // n, 3)]
    x = simulate_lumped(omega, p.mode_array()[cond - 1], p.actuator)
    rng = np.random.default_rng(seed)
    pos = np.round(x[:, 0] / 1e-6) * 1e-6
    dp = x[:, 3] + rng.normal(0.0, 5e4, n)
    if nan_share:
        pos[rng.random(n) < nan_share] = np.nan
        dp[rng.random(n) < nan_share] = np.nan
    return pd.DataFrame({"t": k * T, "omega_cmd": omega, "position_m": pos, "delta_p_pa": dp, "condition": cond})


def _chunks(df: pd.DataFrame):
    a, i = 0, 0
    while a < len(df):
        b = min(len(df), a + SIZES[i % len(SIZES)])
        yield df.iloc[a:b].reset_index(drop=True)
        a, i = b, i + 1


#: Every diagnosis option the CLI exposes (diagnose and monitor), one at a time and combined.
OPTIONS = [
    {},
    {"filtered": True},
    {"filtered": True, "cutoff_hz": 30.0},
    {"interacting": False},
    {"saturation": "all"},
    {"psi_shape": "gain"},
    {"missing": "predict"},
    {"consistency": True},
    {"hysteresis": 0.0},
    {"hysteresis": 0.3, "hold": 25},
    {"filtered": True, "interacting": False, "consistency": True, "missing": "predict", "hold": 5},
]


@pytest.mark.parametrize("options", OPTIONS, ids=lambda o: ",".join(f"{k}={v}" for k, v in o.items()) or "defaults")
@pytest.mark.parametrize("strategy", strategy_names())
def test_chunked_equals_batch(strategy, options):
    run = _run(nan_share=0.01 if options.get("missing") == "predict" else 0.0)
    batch = diagnose(run, strategy, **options)
    want = batch.to_pandas()
    check_frame(want, batch.mode_numbers, consistency=bool(options.get("consistency")), labels=True)
    mon = ConditionMonitor(strategy, **options)  # decimate=1 by default
    frames, events = [], []
    for chunk in _chunks(run):
        ev, frame = mon.process(chunk)
        frames.append(frame)
        events += ev
    got = pd.concat(frames, ignore_index=True)
    pd.testing.assert_frame_equal(got, want, check_exact=True)
    # the events are the changes of the batch decision column
    dec = want["decision"].to_numpy()
    changes = np.flatnonzero(np.diff(dec)) + 1
    assert [e.sample for e in events] == [0, *changes.tolist()]
    assert [e.to_condition for e in events] == dec[[0, *changes.tolist()]].tolist()
    assert mon.decision == dec[-1]


@pytest.mark.parametrize("strategy", strategy_names())
def test_runner_process_equals_batch_and_decimation(strategy):
    run = _run(seed=2)
    batch = diagnose(run, strategy)
    runner = IMMRunner(BankSpec(strategy))
    parts = [runner.process(c) for c in _chunks(run)]
    for name in ("mode_probabilities", "smoothed_probabilities", "state", "decision", "condition", "likelihood_lost"):
        np.testing.assert_array_equal(np.concatenate([getattr(p, name) for p in parts]), getattr(batch, name))
    mon = ConditionMonitor(strategy, decimate=7)
    got = pd.concat([mon.process(c)[1] for c in _chunks(run)], ignore_index=True)
    pd.testing.assert_frame_equal(got, batch.to_pandas().iloc[::7].reset_index(drop=True), check_exact=True)


@pytest.mark.parametrize("strategy", strategy_names())
def test_reference_path_chunked_equals_batch(strategy):
    run = _run(n=240, seed=3)
    batch = diagnose(run, strategy, fast=False)
    mon = ConditionMonitor(strategy, fast=False)
    got = pd.concat([mon.process(c)[1] for c in _chunks(run)], ignore_index=True)
    pd.testing.assert_frame_equal(got, batch.to_pandas(), check_exact=True)


def test_zero_phase_is_the_offline_option():
    run = _run()
    causal = diagnose(run, "imm-svsf-vbl", filtered=True)
    offline = diagnose(run, "imm-svsf-vbl", filtered=True, causal=False)
    assert causal.causal and not offline.causal
    assert not np.array_equal(causal.mode_probabilities, offline.mode_probabilities)


@pytest.mark.parametrize("strategy", strategy_names())
def test_cli_monitor_equals_cli_diagnose(strategy, tmp_path, capsys):
    src = tmp_path / "run.csv"
    _run(seed=4).to_csv(src, index=False)
    opts = ["--filtered", "--hysteresis", "0.2", "--hold", "0.001"]
    if strategy == "imm-svsf-vbl":
        opts += ["--saturation", "all", "--psi-shape", "gain"]
    a, b = tmp_path / "a.parquet", tmp_path / "b.parquet"
    assert main(["diagnose", str(src), "--strategy", strategy, "--out", str(a), *opts]) == 0
    assert main(["monitor", str(src), "--strategy", strategy, "--chunk", "333", "--decimate", "1", "--out", str(b),
                 "--quiet", *opts]) == 0  # fmt: skip
    capsys.readouterr()
    pd.testing.assert_frame_equal(pd.read_parquet(b), pd.read_parquet(a), check_exact=True)


def test_cli_product_monitor_equals_cli_product_diagnose(tmp_path, capsys):
    """The product defaults (R from the first --r-window seconds, 200 ms confirmation, levels) stream exactly:
    monitor reads the R window first, then diagnoses from the start; equal to diagnose on the whole log."""
    src = tmp_path / "run.csv"
    _run(n=6000, seed=5).to_csv(src, index=False)
    a, b = tmp_path / "a.parquet", tmp_path / "b.parquet"
    opts = ["--r-window", "0.25"]  # a window inside this short log; chunks of 333 end mid-window
    assert main(["diagnose", str(src), "--out", str(a), "--json", *opts]) == 0
    js = json.loads(capsys.readouterr().out)
    assert js["config"]["bank_params"] == "plant-identified-orifice" and js["config"]["r_source"] == "data"
    assert main(["monitor", str(src), "--chunk", "333", "--decimate", "1", "--out", str(b), "--json", *opts]) == 0
    summary = json.loads(capsys.readouterr().out.splitlines()[-1])["summary"]
    assert summary["config"]["r_diag"] == js["config"]["r_diag"]
    got, want = pd.read_parquet(b), pd.read_parquet(a)
    assert {"leakage_level", "friction_level"} <= set(want.columns)
    pd.testing.assert_frame_equal(got, want, check_exact=True)


# --------------------------------------------------------------------------- lost likelihood


@pytest.fixture
def past_the_boundary(monkeypatch):
    """Let impossible readings reach the estimator: the channel rule of ``ehafdd.channels`` refuses
    them at every entry point (readers and ``check_run``); these tests exercise the estimator's own
    guard behind it."""
    import ehafdd.measurements as m

    monkeypatch.setattr(m, "check_channels", lambda *a, **k: None)


def _broken(run: pd.DataFrame, start: int, value: float = 1e200) -> pd.DataFrame:
    out = run.copy()
    out.loc[start:, "position_m"] = value
    return out


@pytest.mark.parametrize("strategy", strategy_names())
def test_lost_likelihood_located_exactly(strategy, past_the_boundary):
    """The fast path's flags equal the reference's per-sample flags; decisions there are -1."""
    run = _broken(_run(n=400, seed=5), 250)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        fast = diagnose(run, strategy)
        ref = diagnose(run, strategy, fast=False)
    said = [str(w.message) for w in caught if issubclass(w.category, NonPositiveDefiniteWarning)]
    assert sum("150 sample(s) without a usable likelihood" in m for m in said) == 2
    np.testing.assert_array_equal(fast.likelihood_lost, ref.likelihood_lost)
    assert fast.likelihood_lost[250:].all() and not fast.likelihood_lost[:250].any()
    assert (fast.decision[fast.likelihood_lost] == DECISION_UNKNOWN).all()
    assert (fast.decision[:250] >= 1).all()
    assert fast.status == "untrustworthy" and "no usable likelihood" in fast.reason
    # chunked: the same flags whatever the chunking
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        mon = ConditionMonitor(strategy)
        got = pd.concat([mon.process(c)[1] for c in _chunks(run)], ignore_index=True)
    pd.testing.assert_frame_equal(got, fast.to_pandas(), check_exact=True)


def test_lost_likelihood_scattered_samples_fast_equals_reference(past_the_boundary):
    run = _run(n=600, seed=6)
    run.loc[[100, 101, 350], "delta_p_pa"] = 1e200  # single absurd samples the filters may recover from
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        fast = diagnose(run, "imm-ekf")
        ref = diagnose(run, "imm-ekf", fast=False)
    np.testing.assert_array_equal(fast.likelihood_lost, ref.likelihood_lost)
    assert fast.likelihood_lost[100]
    np.testing.assert_array_equal(fast.decision, ref.decision)


def test_likelihood_status_rule():
    assert likelihood_status(0, 1000) == ("ok", "")
    assert likelihood_status(10, 1000)[0] == "ok"  # exactly 1 %: still a verdict
    status, reason = likelihood_status(11, 1000)
    assert status == "untrustworthy" and "11 of 1000" in reason


def _patched_reader(monkeypatch, df):
    import ehafdd.cli.cmd_diagnose as cd

    monkeypatch.setattr(cd, "_read_run", lambda args, params, config: df)


def test_diagnose_exit_3_never_a_clean_verdict(tmp_path, capsys, monkeypatch, past_the_boundary):
    """Impossible positions that reach the estimator (reader checks bypassed) give no verdict, exit 3.

    (A constant offset of the position is invisible to the filter model, in which nothing
    depends on x1: refusing positions beyond the stroke is the reader's job.)
    """
    run = _run(n=2000, seed=7).drop(columns="condition")
    _patched_reader(monkeypatch, _broken(run, 0))
    out = tmp_path / "p.parquet"
    src = tmp_path / "in.csv"
    src.write_text("t\n0\n")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        rc = main(["diagnose", str(src), "--strategy", "imm-ekf", "--r-source", "thesis", "--out", str(out), "--json",
                   "--quiet"])  # fmt: skip
    cap = capsys.readouterr()
    summary = json.loads(cap.out)
    table = pd.read_parquet(out)
    assert rc == 3 and summary["status"] == "untrustworthy"
    assert summary["likelihood_lost"]["share"] == 1.0 and (table["decision"] == -1).all()
    assert table["likelihood_lost"].all() and summary["final_mode"] == -1
    assert len(cap.err.strip().splitlines()) == 1 and "no usable likelihood" in cap.err


def test_monitor_exit_3_and_output_written(tmp_path, capsys):
    src = tmp_path / "in.parquet"
    _broken(_run(n=2000, seed=8).drop(columns="condition"), 500).to_parquet(src)
    out = tmp_path / "o.parquet"
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        rc = main(["monitor", str(src), "--strategy", "imm-svsf-vbl", "--out", str(out), "--json", "--quiet"])
    cap = capsys.readouterr()
    if rc == 2:  # the reader refuses positions beyond the stroke: also not a clean verdict
        assert "position" in cap.err and not out.exists()
        return
    assert rc == 3 and out.exists()
    last = json.loads(cap.out.strip().splitlines()[-1])
    assert last["schema"] == "ehafdd.monitor/2" and last["summary"]["status"] == "untrustworthy"
    assert last["summary"]["likelihood_lost"] == 1500 and last["summary"]["final_condition"] == -1
    assert "no usable likelihood" in cap.err


def test_run_monitor_summary_counts_lost(past_the_boundary):
    run = _broken(_run(n=800, seed=9), 700)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        s = run_monitor(_chunks(run), ConditionMonitor("imm-ekf"))
    assert s.likelihood_lost == 100 and s.status == "untrustworthy"
