"""Tests of the streaming monitor (ehafdd.monitor, ``ehafdd monitor``).

Oracles: the batch causal diagnosis ``ehafdd.imm.diagnose(..., causal=True)`` (one call
on the whole run) and ``ehafdd.metrics.argmax_decisions`` for the hysteresis decisions;
the data come from the lumped plant (eq. 6-4) with a known condition switch.
"""

from __future__ import annotations

import io
import json
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from ehafdd.cli import main
from ehafdd.decision import decide_samples, new_state
from ehafdd.errors import DataError
from ehafdd.imm import diagnose
from ehafdd.metrics import argmax_decisions
from ehafdd.model import simulate_lumped
from ehafdd.monitor import ConditionMonitor, run_monitor

#: The first release's defaults (printed R and parameters, IMM, unfiltered, hysteresis 0.1, no hold): the
#: tests of the stream's mechanics below compare against library calls with those settings.
FIRST_RELEASE = ["--r-source", "thesis", "--bank-params", "thesis", "--bank", "interacting", "--no-filtered",
                 "--hysteresis", "0.1", "--hold", "0", "--lag", "0", "--no-levels"]  # fmt: skip

N = 6000
SWITCH = 3000


@pytest.fixture(scope="module")
def run_df(params) -> pd.DataFrame:
    """Lumped-plant run: +-94.25 rad/s steps every 0.1 s, Normal then Major leakage at 0.3 s."""
    t = np.arange(N) * params.actuator.sample_time
    om = np.where((np.arange(N) // 1000) % 2 == 0, 94.25, -94.25)
    cond = np.where(np.arange(N) < SWITCH, 1, 3)
    x = simulate_lumped(om, params.mode_array()[cond - 1], params.actuator)
    rng = np.random.default_rng(7)
    return pd.DataFrame(
        {
            "t": t,
            "omega_cmd": om,
            "position_m": x[:, 0] + 1e-6 * rng.standard_normal(N),
            "delta_p_pa": x[:, 3] + 2e4 * rng.standard_normal(N),
            "condition": cond,
        }
    )


@pytest.fixture(scope="module")
def csv_path(run_df, tmp_path_factory):
    p = tmp_path_factory.mktemp("mon") / "run.csv"
    run_df.to_csv(p, index=False, float_format="%.17g")
    return p


def _partition(n: int, seed: int) -> list[int]:
    rng = np.random.default_rng(seed)
    sizes = []
    while sum(sizes) < n:
        sizes.append(int(rng.choice([1, 2, 3, 64, 997, 2500])))
    sizes[-1] -= sum(sizes) - n
    return [s for s in sizes if s > 0]


def _events_from_decisions(t, dec, smooth, modes):
    prev = np.r_[-1, dec[:-1]]
    idx = np.flatnonzero(dec != prev)
    col = {m: j for j, m in enumerate(modes)}
    return [(float(t[k]), int(k), None if prev[k] < 0 else int(prev[k]), int(dec[k]),
             float(smooth[k, col[dec[k]]])) for k in idx]  # fmt: skip


@pytest.mark.parametrize("strategy", ["imm-ekf", "imm-svsf-fbl", "imm-svsf-vbl"])
def test_chunked_stream_equals_one_batch_run(run_df, strategy, params):
    h = 0.1
    batch = diagnose(run_df, strategy, params=params, causal=True)
    mon = ConditionMonitor(strategy, params=params, hysteresis=h, decimate=1)
    events, frames, a = [], [], 0
    for size in _partition(N, seed=len(strategy)):
        ev, fr = mon.process(run_df.iloc[a : a + size])
        events += ev
        frames.append(fr)
        a += size
    out = pd.concat(frames, ignore_index=True)
    modes = list(batch.mode_numbers)
    mu = out[[f"mu_{c}" for c in modes]].to_numpy()
    sm = out[[f"mu_smooth_{c}" for c in modes]].to_numpy()
    np.testing.assert_allclose(mu, batch.mode_probabilities, rtol=0, atol=1e-12)
    np.testing.assert_allclose(sm, batch.smoothed_probabilities, rtol=0, atol=1e-12)
    dec = argmax_decisions(batch.smoothed_probabilities, hysteresis=h)
    np.testing.assert_array_equal(out["decision"], dec)
    want = _events_from_decisions(batch.t, dec, batch.smoothed_probabilities, modes)
    got = [(e.t, e.sample, e.from_condition, e.to_condition, e.probability) for e in events]
    assert [g[:4] for g in got] == [w[:4] for w in want]
    np.testing.assert_allclose([g[4] for g in got], [w[4] for w in want], atol=1e-12)


def test_monitor_detects_the_leakage_switch(run_df, params):
    mon = ConditionMonitor("imm-ekf", params=params, hysteresis=0.1, decimate=50)
    seen = []
    summary = run_monitor(iter_log_chunks_df(run_df, 1000), mon, on_event=seen.append)
    assert summary.samples == N and summary.final_condition == 3
    after = [e for e in seen if e.sample >= SWITCH]
    assert after and after[-1].to_condition == 3 and after[0].sample < SWITCH + 2000


def iter_log_chunks_df(df, n):
    for a in range(0, len(df), n):
        yield df.iloc[a : a + n]


def _cli(argv, capsys):
    rc = main(argv)
    cap = capsys.readouterr()
    return rc, cap.out, cap.err


def test_cli_out_and_json_events_match_batch(csv_path, run_df, tmp_path, capsys, params):
    out = tmp_path / "probs.parquet"
    rc, stdout, _ = _cli(["monitor", str(csv_path), "--strategy", "imm-svsf-vbl", *FIRST_RELEASE, "--chunk", "700",
                          "--decimate", "10", "--out", str(out), "--json"], capsys)  # fmt: skip
    assert rc == 0
    lines = [json.loads(s) for s in stdout.splitlines()]
    assert lines[-1]["summary"]["samples"] == N and lines[-1]["summary"]["output_rows"] == N // 10
    batch = diagnose(run_df, "imm-svsf-vbl", params=params, causal=True)
    dec = argmax_decisions(batch.smoothed_probabilities, hysteresis=0.1)
    want = _events_from_decisions(batch.t, dec, batch.smoothed_probabilities, list(batch.mode_numbers))
    assert [(e["sample"], e["from_condition"], e["to_condition"]) for e in lines[:-1]] == [w[1:4] for w in want]
    df = pd.read_parquet(out)
    np.testing.assert_allclose(df["t"], run_df.t[::10], rtol=0, atol=0)
    np.testing.assert_allclose(df[[f"mu_{c}" for c in range(1, 10)]], batch.mode_probabilities[::10], atol=1e-12)
    est = ["est_position_m", "est_velocity_m_s", "est_acceleration_m_s2", "est_delta_p_pa"]
    np.testing.assert_allclose(df[est], batch.state[::10], rtol=1e-12, atol=1e-12)
    np.testing.assert_array_equal(df["condition"], run_df.condition[::10])
    assert [p.name for p in tmp_path.iterdir()] == ["probs.parquet"]


def test_cli_stdin_and_events_file(csv_path, monkeypatch, capsys, tmp_path):
    events = tmp_path / "events.csv"
    for _ in range(2):  # the second run appends
        monkeypatch.setattr(sys, "stdin", io.StringIO(csv_path.read_text()))
        rc, stdout, err = _cli(["monitor", "-", "--strategy", "imm-ekf", "--chunk", "1500", "--events", str(events)],
                               capsys)  # fmt: skip
        assert rc == 0
        assert stdout.splitlines()[0].startswith("t=0.0000 s  - -> ")
        assert "6000 samples" in err
    ev = pd.read_csv(events)
    n = len(stdout.splitlines())
    assert len(ev) == 2 * n and list(ev.columns) == ["t", "sample", "from_condition", "to_condition", "probability"]
    assert ev["sample"].iloc[0] == 0 and np.isnan(ev.from_condition.iloc[0]) and ev["sample"].iloc[n] == 0


def test_cli_follow_growing_file(run_df, tmp_path, capsys, params):
    path = tmp_path / "live.csv"
    text = run_df.to_csv(index=False, float_format="%.17g")
    pieces = [text[i : i + 40_000] for i in range(0, len(text), 40_000)]  # cuts lines in the middle
    path.write_text("")

    def writer():
        for piece in pieces:
            with open(path, "a") as fh:
                fh.write(piece)
            time.sleep(0.05)

    th = threading.Thread(target=writer)
    th.start()
    out = tmp_path / "live.parquet"
    rc, stdout, _ = _cli(["monitor", str(path), "--follow", "--idle-timeout", "0.8", "--strategy", "imm-ekf", *FIRST_RELEASE,
                          "--chunk", "800", "--decimate", "1", "--out", str(out), "--json"], capsys)  # fmt: skip
    th.join()
    assert rc == 0
    assert json.loads(stdout.splitlines()[-1])["summary"]["samples"] == N
    batch = diagnose(run_df, "imm-ekf", params=params, causal=True)
    df = pd.read_parquet(out)
    np.testing.assert_allclose(df[[f"mu_{c}" for c in range(1, 10)]], batch.mode_probabilities, atol=1e-12)


BAD = {
    "nan": ("position_m", 10, np.nan, "NaN"),
    "inf": ("delta_p_pa", 11, np.inf, "infinite"),
    "dup-time": ("t", 12, 11e-4, "duplicated time"),
    "backwards": ("t", 12, 5e-4, "backwards"),
    "irregular": ("t", 12, 12.5e-4, "irregular sampling"),
    "pressure": ("delta_p_pa", 13, 4e7, "sensor full scale"),
    "jump": ("position_m", 14, 0.9, "stroke limit"),
    "label": ("condition", 15, -2, "1..9"),  # 0 and -1 are the unscored labels
}


@pytest.mark.parametrize("case", sorted(BAD))
def test_cli_bad_input_exit_2_one_line_no_output(case, run_df, tmp_path, capsys):
    col, row, val, needle = BAD[case]
    d = run_df.iloc[:500].astype({"condition": float}).copy()
    d.loc[row, col] = val
    path = tmp_path / "bad.csv"
    d.to_csv(path, index=False, float_format="%.17g")
    out = tmp_path / "o.parquet"
    for extra in (["--check"], ["--strategy", "imm-ekf", "--chunk", "7", "--out", str(out)]):
        rc, _, err = _cli(["monitor", str(path), *extra], capsys)
        assert rc == 2
        lines = err.strip().splitlines()
        assert len(lines) == 1, err
        assert lines[0].startswith(f"ehafdd monitor: error: {path}: ") and needle in lines[0]
        assert f"row {row}" in lines[0]
        assert not out.exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bad.csv"]


def test_cli_file_level_and_option_errors(tmp_path, capsys, csv_path):
    cases = {
        "empty.csv": b"",
        "short.csv": b"t,omega_cmd,position_m,delta_p_pa\n0,0,0,0\n0.0001,0,0,0\n",
        "junk.parquet": b"PAR1garbage",
        "wrong.mat": b"MATLAB 5.0 MAT-file garbage" + b"\x00" * 50,
    }
    for name, content in cases.items():
        p = tmp_path / name
        p.write_bytes(content)
        rc, _, err = _cli(["monitor", str(p), "--check"], capsys)
        assert rc == 2 and len(err.strip().splitlines()) == 1 and name in err, err
    for argv in (
        ["monitor", str(csv_path), "--r-window", "0"],
        ["monitor", str(csv_path), "--strategy", "imm-ekf", "--chunk", "0"],
        ["monitor", str(csv_path), "--strategy", "imm-ekf", "--hysteresis", "1.5"],
        ["monitor", str(csv_path), "--strategy", "imm-ekf", "--units", "position_m=parsec"],
        ["monitor", str(csv_path), "--strategy", "imm-ekf", "--columns", "pos=x"],
        ["monitor", "-", "--follow", "--strategy", "imm-ekf"],
        ["monitor", str(csv_path), "--strategy", "imm-ekf", "--out", str(csv_path)],
        ["monitor", str(csv_path), "--strategy", "imm-ekf", "--out", str(tmp_path / "no" / "dir.parquet")],
    ):
        rc, _, err = _cli(argv, capsys)
        assert rc == 2 and len(err.strip().splitlines()) == 1, (argv, err)


def _holed(run_df, seed=11):
    d = run_df.copy()
    r = np.random.default_rng(seed)
    d.loc[r.random(N) < 0.03, "position_m"] = np.nan
    d.loc[r.random(N) < 0.03, "delta_p_pa"] = np.nan
    d.loc[2000:2004, ["position_m", "delta_p_pa"]] = np.nan  # prediction-only steps
    d.loc[0, "position_m"] = np.nan  # a gap at the very first sample
    return d


@pytest.mark.parametrize("strategy", ["imm-ekf", "imm-svsf-fbl", "imm-svsf-vbl"])
@pytest.mark.parametrize("filtered", [False, True])
def test_chunked_monitoring_with_nan_equals_one_batch_run(run_df, strategy, filtered, params):
    d = _holed(run_df)
    with pytest.raises(DataError, match="missing"):
        ConditionMonitor(strategy, params=params).process(d.iloc[:10])
    batch = diagnose(d, strategy, params=params, causal=True, filtered=filtered, missing="predict")
    mon = ConditionMonitor(strategy, params=params, filtered=filtered, decimate=1, missing="predict")
    frames, a = [], 0
    for size in _partition(N, seed=3 + len(strategy)):
        frames.append(mon.process(d.iloc[a : a + size])[1])
        a += size
    out = pd.concat(frames, ignore_index=True)
    modes = list(batch.mode_numbers)
    mu = out[[f"mu_{c}" for c in modes]].to_numpy()
    assert np.all(np.isfinite(mu)) and np.all(np.isfinite(out["est_position_m"]))
    np.testing.assert_allclose(mu, batch.mode_probabilities, rtol=0, atol=1e-12)
    np.testing.assert_allclose(out["est_position_m"], batch.state[:, 0], rtol=0, atol=1e-12)
    counts = mon.missing_counts()
    assert counts == batch.missing
    assert counts["position_m"] == int(d["position_m"].isna().sum())
    assert counts["predict_only"] >= 5


def test_cli_missing_predict_reports_counts(run_df, tmp_path, capsys, params):
    d = _holed(run_df).iloc[:3000]
    path = tmp_path / "gap.csv"
    d.to_csv(path, index=False, float_format="%.17g")
    rc, stdout, _ = _cli(["monitor", str(path), "--check", "--missing", "predict", "--json"], capsys)
    assert rc == 0 and json.loads(stdout)["missing"]["position_m"] == int(d["position_m"].isna().sum())
    out = tmp_path / "o.parquet"
    rc, _, err = _cli(["monitor", str(path), "--strategy", "imm-ekf", *FIRST_RELEASE, "--out", str(out), "--quiet"],
                      capsys)  # fmt: skip
    assert rc == 2 and "missing='predict'" in err and len(err.strip().splitlines()) == 1 and not out.exists()
    rc, stdout, _ = _cli(["monitor", str(path), "--strategy", "imm-ekf", *FIRST_RELEASE, "--missing", "predict", "--chunk", "777",
                          "--decimate", "1", "--out", str(out), "--json"], capsys)  # fmt: skip
    assert rc == 0
    summary = json.loads(stdout.strip().splitlines()[-1])["summary"]
    both = int((d["position_m"].isna() & d["delta_p_pa"].isna()).sum())
    assert summary["missing"] == {"position_m": int(d["position_m"].isna().sum()),
                                  "delta_p_pa": int(d["delta_p_pa"].isna().sum()), "predict_only": both}  # fmt: skip
    table = pd.read_parquet(out)
    batch = diagnose(d, "imm-ekf", params=params, causal=True, missing="predict")
    np.testing.assert_allclose(table[[f"mu_{c}" for c in range(1, 10)]].to_numpy(), batch.mode_probabilities,
                               atol=1e-12)  # fmt: skip


def test_sigkill_during_monitor_leaves_no_output(run_df, tmp_path):
    out = tmp_path / "killed.parquet"
    cmd = [sys.executable, "-m", "ehafdd", "monitor", "-", "--strategy", "imm-ekf", *FIRST_RELEASE, "--chunk", "5000",
           "--decimate", "1", "--row-group", "2000", "--out", str(out), "--quiet"]  # fmt: skip
    proc = subprocess.Popen(cmd, stdin=subprocess.PIPE, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    assert proc.stdin is not None
    # 12 000 samples (six 2000-row groups) of a plausible stream, then keep the pipe open
    block = run_df.iloc[:4000]
    proc.stdin.write(block.to_csv(index=False).encode())
    dt = 4000 * 1e-4
    for k in range(1, 3):
        proc.stdin.write(block.assign(t=block.t + k * dt).to_csv(index=False, header=False).encode())
    proc.stdin.flush()

    def temp() -> Path:  # the temporary name is unpredictable; it carries the writer's pid
        found = list(tmp_path.glob(f".killed.parquet.{proc.pid}.*tmp"))
        return found[0] if found else tmp_path / "absent"

    deadline = time.monotonic() + 60
    while not (temp().exists() and temp().stat().st_size > 0) and time.monotonic() < deadline and proc.poll() is None:
        time.sleep(0.05)
    tmp = temp()
    assert tmp.exists(), proc.stderr.read().decode() if proc.poll() is not None else "no temporary file"
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait(timeout=10)
    proc.stdin.close()
    proc.stderr.close()
    assert not out.exists()
    # a later run to the same path completes and clears the dead run's temporary
    d = run_df.iloc[:500]
    rc = run_monitor(iter_log_chunks_df(d, 100), ConditionMonitor("imm-ekf", decimate=100), out=out)
    assert rc.output_rows == 5 and out.exists() and not tmp.exists()


def _first_release_schmitt(p, h, hold):
    """The first release's trigger of ``diagnose``/``monitor`` (the former ``imm._schmitt``), as it was:
    the reference that the one trigger of ``ehafdd.decision`` must reproduce sample for sample."""
    out = np.empty(p.shape[0], dtype=np.int64)
    d, cand, count = -1, -1, 0
    for k in range(p.shape[0]):
        c = int(np.argmax(p[k]))
        if d < 0:
            d = c
        elif c != d and p[k, c] - p[k, d] > h:
            if c == cand:
                count += 1
            else:
                cand, count = c, 1
            if count > hold:
                d, cand, count = c, -1, 0
        else:
            cand, count = -1, 0
        out[k] = d
    return out


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**16), h=st.sampled_from([0.0, 0.05, 0.3]), hold=st.sampled_from([0, 1, 5, 40]))
def test_decision_rule_hysteresis_and_hold(seed, h, hold):
    rng = np.random.default_rng(seed)
    T, n = 400, 4
    # slowly varying random probabilities with ties and switches
    logits = np.cumsum(rng.normal(0, 0.4, (T, n)), axis=0)
    p = np.exp(logits - logits.max(axis=1, keepdims=True))
    p /= p.sum(axis=1, keepdims=True)
    whole = decide_samples(p, 0.0, h, hold)
    np.testing.assert_array_equal(whole, _first_release_schmitt(p, h, hold))
    # chunked with carried state == whole
    state, parts, a = new_state(), [], 0
    for size in _partition(T, seed):
        parts.append(decide_samples(p[a : a + size], 0.0, h, hold, state=state))
        a += size
    np.testing.assert_array_equal(np.concatenate(parts), whole)
    if hold == 0:  # the rule of ehafdd.metrics
        np.testing.assert_array_equal(whole + 1, argmax_decisions(p, hysteresis=h))
    # every change to c at sample k: c won by more than h over the old decision for hold + 1 samples
    for k in np.flatnonzero(whole[1:] != whole[:-1]) + 1:
        c, d = whole[k], whole[k - 1]
        win = p[k - hold : k + 1]
        assert k - hold >= 1 and np.all(win.argmax(axis=1) == c) and np.all(win[:, c] - win[:, d] > h)


def test_cli_hold_option(csv_path, run_df, capsys, params):
    rc, stdout, _ = _cli(["monitor", str(csv_path), "--strategy", "imm-svsf-vbl", *FIRST_RELEASE, "--hold", "0.005", "--json"],
                         capsys)  # fmt: skip
    assert rc == 0
    events = [json.loads(s) for s in stdout.splitlines()[:-1]]
    sm = diagnose(run_df, "imm-svsf-vbl", params=params, causal=True).smoothed_probabilities
    for e in events[1:]:
        k, c, d = e["sample"], e["to_condition"] - 1, e["from_condition"] - 1
        win = sm[k - 50 : k + 1]  # 0.005 s = 50 samples: 51 winning samples
        assert np.all(win.argmax(axis=1) == c) and np.all(win[:, c] - win[:, d] > 0.1)


def test_follow_sigterm_finalises_output(run_df, tmp_path):
    live = tmp_path / "live.csv"
    live.write_text(run_df.iloc[:3000].to_csv(index=False, float_format="%.17g"))
    out = tmp_path / "live.parquet"
    cmd = [sys.executable, "-m", "ehafdd", "monitor", str(live), "--follow", "--strategy", "imm-ekf", *FIRST_RELEASE,
           "--chunk", "1000", "--decimate", "100", "--out", str(out), "--json", "--quiet"]  # fmt: skip
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    assert proc.stdout is not None
    first = json.loads(proc.stdout.readline())  # the first decision: the stream is being processed
    assert first["sample"] == 0
    with open(live, "a") as fh:  # more data arrives, then the operator stops the run
        fh.write(run_df.iloc[3000:4000].to_csv(index=False, header=False, float_format="%.17g"))
    time.sleep(1.0)
    proc.send_signal(signal.SIGTERM)
    stdout, stderr = proc.communicate(timeout=30)
    assert proc.returncode == 0, stderr
    summary = json.loads(stdout.splitlines()[-1])["summary"]
    assert summary["stopped"] == "interrupt" and summary["samples"] == 4000
    df = pd.read_parquet(out)
    assert len(df) == 40 and summary["output_rows"] == 40
    np.testing.assert_array_equal(df.t, run_df.t[:4000:100])


@pytest.mark.parametrize("what", ["truncate", "replace", "remove"])
def test_follow_detects_truncation_and_rotation(run_df, tmp_path, what):
    from ehafdd.io import iter_csv_follow

    path = tmp_path / "live.csv"
    path.write_text(run_df.iloc[:200].to_csv(index=False, float_format="%.17g"))

    def tamper():
        time.sleep(0.4)
        if what == "truncate":
            with open(path, "w") as fh:
                fh.write("t,omega_cmd\n")
        elif what == "replace":
            new = tmp_path / "new.csv"
            new.write_text(run_df.iloc[:10].to_csv(index=False))
            os.replace(new, path)
        else:
            path.unlink()

    th = threading.Thread(target=tamper)
    th.start()
    rows = 0
    with pytest.raises(DataError) as ei:
        for chunk in iter_csv_follow(path, 100, poll_s=0.02, flush_s=0.05, idle_timeout_s=5):
            rows += len(chunk)
    th.join()
    msg = str(ei.value)
    assert "\n" not in msg and str(path) in msg
    assert {"truncate": "shrank", "replace": "replaced", "remove": "removed"}[what] in msg
    assert rows == 200  # everything before the change was delivered
