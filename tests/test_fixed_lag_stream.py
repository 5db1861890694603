"""Fixed-lag decisions in the stream: the runner, the monitor and its writer hold rows back and equal the batch.

Oracle: the batch causal diagnosis ``ehafdd.imm.diagnose`` with the same rule (one call on
the whole run), whose decisions ``tests/evaluation/test_fixed_lag.py`` checks against the
back-dated causal rule.  The stream outputs each row ``lag`` samples late, never rewrites a
row, and flushes the rest at the end of the stream.
"""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest

from ehafdd.cli import main
from ehafdd.defaults import DecisionRule
from ehafdd.imm import BankSpec, IMMRunner, diagnose
from ehafdd.model import simulate_lumped
from ehafdd.monitor import ConditionMonitor, run_monitor
from ehafdd.params import default_params

N = 3000
SIZES = (1, 2, 37, 199, 400, 1000, 3)
#: 5 ms confirmation and lag (50 samples): several changes in the short run below.
RULE = DecisionRule(confirm_s=0.005, lag_s=0.005, min_speed_rad_s=5.0)


def _run(n: int = N, seed: int = 0, nan_share: float = 0.0) -> pd.DataFrame:
    """Lumped-model run (eq. 6-4): +-106.81 rad/s steps with a stop, conditions 1, 4, 7, 3 in turn."""
    p = default_params()
    k = np.arange(n)
    omega = np.where((k // 1000) % 2 == 0, 106.81, -106.81)
    omega[(k > 1200) & (k < 1400)] = 0.0
    cond = np.array([1, 4, 7, 3])[np.minimum(k * 4 // n, 3)]
    x = simulate_lumped(omega, p.mode_array()[cond - 1], p.actuator)
    rng = np.random.default_rng(seed)
    pos = np.round(x[:, 0] / 1e-6) * 1e-6
    dp = x[:, 3] + rng.normal(0.0, 5e4, n)
    if nan_share:
        pos[rng.random(n) < nan_share] = np.nan
    return pd.DataFrame({"t": k * p.actuator.sample_time, "omega_cmd": omega, "position_m": pos, "delta_p_pa": dp,
                         "condition": cond})  # fmt: skip


def _chunks(df: pd.DataFrame):
    a, i = 0, 0
    while a < len(df):
        b = min(len(df), a + SIZES[i % len(SIZES)])
        yield df.iloc[a:b].reset_index(drop=True)
        a, i = b, i + 1


@pytest.mark.parametrize("options", [{}, {"missing": "predict", "consistency": True}, {"interacting": False}])
def test_runner_and_monitor_with_lag_equal_batch(options):
    run = _run(nan_share=0.01 if options.get("missing") else 0.0)
    batch = diagnose(run, "imm-ekf", rule=RULE, levels=True, **options)
    causal = diagnose(run, "imm-ekf", rule=DecisionRule(confirm_s=0.005, min_speed_rad_s=5.0), levels=True,
                      **options)  # fmt: skip
    assert not np.array_equal(batch.decision, causal.decision)  # the lag moves the changes
    runner = IMMRunner(BankSpec("imm-ekf"), rule=RULE, levels=True, **options)
    assert runner.lag == 50
    parts, seen = [], 0
    for c in _chunks(run):
        parts.append(runner.process(c))
        seen += len(c)
        assert sum(p.n_samples for p in parts) == seen - min(50, seen)
    parts.append(runner.flush())
    for name in ("t", "mode_probabilities", "smoothed_probabilities", "state", "decision", "condition",
                 "likelihood_lost", "leakage_level", "friction_level"):  # fmt: skip
        np.testing.assert_array_equal(np.concatenate([getattr(p, name) for p in parts]), getattr(batch, name))
    want = batch.to_pandas()
    for decimate in (1, 7):
        mon = ConditionMonitor("imm-ekf", rule=RULE, levels=True, decimate=decimate, **options)
        frames, events = [], []
        for c in _chunks(run):
            ev, fr = mon.process(c)
            frames.append(fr)
            events += ev
        ev, fr = mon.flush()
        frames.append(fr)
        events += ev
        got = pd.concat(frames, ignore_index=True)
        pd.testing.assert_frame_equal(got, want.iloc[::decimate].reset_index(drop=True), check_exact=True)
        dec = want["decision"].to_numpy()
        changes = [0, *(np.flatnonzero(np.diff(dec)) + 1).tolist()]
        assert [e.sample for e in events] == changes
        assert [e.t for e in events] == want["t"].to_numpy()[changes].tolist()
        assert mon.decision == dec[-1] and mon.n_output == N


@pytest.mark.filterwarnings("ignore::ehafdd.errors.NonPositiveDefiniteWarning")
def test_lost_likelihood_with_lag_is_aligned(monkeypatch):
    import ehafdd.measurements as m

    monkeypatch.setattr(m, "check_channels", lambda *a, **k: None)
    run = _run(n=800, seed=5)
    run.loc[500:, "position_m"] = 1e200
    batch = diagnose(run, "imm-ekf", rule=RULE)
    assert batch.likelihood_lost.any() and (batch.decision[batch.likelihood_lost] == -1).all()
    mon = ConditionMonitor("imm-ekf", rule=RULE)
    frames = [mon.process(c)[1] for c in _chunks(run)]
    frames.append(mon.flush()[1])
    pd.testing.assert_frame_equal(pd.concat(frames, ignore_index=True), batch.to_pandas(), check_exact=True)


def test_severity_with_lag_does_not_depend_on_the_chunking():
    run = _run(seed=3)

    def frames(chunks):
        mon = ConditionMonitor("imm-ekf", rule=RULE, severity=True)
        out = [mon.process(c)[1] for c in chunks]
        out.append(mon.flush()[1])
        return pd.concat(out, ignore_index=True)

    one = frames([run])
    many = frames(_chunks(run))
    assert len(one) == N and "leakage_pct" in one
    pd.testing.assert_frame_equal(many, one, check_exact=True)


def test_run_monitor_writes_every_row_once_and_flushes(tmp_path):
    run = _run(seed=1)
    out = tmp_path / "o.parquet"
    seen = []
    summary = run_monitor(_chunks(run), ConditionMonitor("imm-ekf", rule=RULE, decimate=3), out=out,
                          on_event=seen.append)  # fmt: skip
    want = diagnose(run, "imm-ekf", rule=RULE).to_pandas().iloc[::3].reset_index(drop=True)
    pd.testing.assert_frame_equal(pd.read_parquet(out), want, check_exact=True)
    assert summary.output_rows == len(want) and summary.events == len(seen)
    assert summary.final_condition == want["decision"].iloc[-1]


def test_cli_lag_is_stated_and_monitor_equals_diagnose(tmp_path, capsys):
    src = tmp_path / "run.csv"
    _run(n=6000, seed=5).to_csv(src, index=False)
    a, b = tmp_path / "a.parquet", tmp_path / "b.parquet"
    opts = ["--r-window", "0.25", "--hold", "0.01", "--lag", "0.01"]
    assert main(["diagnose", str(src), "--out", str(a), "--json", *opts]) == 0
    cap = capsys.readouterr()
    js = json.loads(cap.out)
    assert js["config"]["decision_latency_s"] == 0.01 and js["config"]["rule"]["lag_s"] == 0.01
    assert "fixed lag 10 ms" in js["config"]["description"]
    assert main(["monitor", str(src), "--chunk", "333", "--decimate", "1", "--out", str(b), "--json", *opts]) == 0
    summary = json.loads(capsys.readouterr().out.splitlines()[-1])["summary"]
    assert summary["config"]["decision_latency_s"] == 0.01
    pd.testing.assert_frame_equal(pd.read_parquet(b), pd.read_parquet(a), check_exact=True)
    assert main(["diagnose", str(src), "--out", str(tmp_path / "c.parquet"), "--lag=-1"]) == 2
    assert "--lag" in capsys.readouterr().err


def test_follow_sigterm_flushes_the_held_rows(tmp_path):
    import signal
    import subprocess
    import sys
    import time

    run = _run(n=4000, seed=2)
    live = tmp_path / "live.csv"
    live.write_text(run.iloc[:3000].to_csv(index=False, float_format="%.17g"))
    out = tmp_path / "live.parquet"
    cmd = [sys.executable, "-m", "ehafdd", "monitor", str(live), "--follow", "--strategy", "imm-ekf", "--r-source",
           "thesis", "--hold", "0.02", "--lag", "0.02", "--chunk", "1000", "--decimate", "100", "--out", str(out),
           "--json", "--quiet"]  # fmt: skip
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    assert proc.stdout is not None
    assert json.loads(proc.stdout.readline())["sample"] == 0  # the stream is being processed
    with open(live, "a") as fh:
        fh.write(run.iloc[3000:].to_csv(index=False, header=False, float_format="%.17g"))
    time.sleep(1.0)
    proc.send_signal(signal.SIGTERM)
    stdout, stderr = proc.communicate(timeout=30)
    assert proc.returncode == 0, stderr
    summary = json.loads(stdout.splitlines()[-1])["summary"]
    assert summary["stopped"] == "interrupt" and summary["samples"] == 4000
    df = pd.read_parquet(out)  # the last 0.02 s held for the lag are written too
    assert len(df) == 40 and summary["output_rows"] == 40
    np.testing.assert_array_equal(df.t, run.t[:4000:100])
