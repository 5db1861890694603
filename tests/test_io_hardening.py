"""Hardening of the input and output paths: classes of hostile or impossible input get a one-line
refusal (exit 2 in the CLI), possible-but-faulty readings pass, outputs are written safely.

Property tests (hypothesis) cover classes of inputs; every example is bounded to keep the suite fast.
"""

from __future__ import annotations

import io
import itertools
import json
import math
import os
import subprocess
import sys
import textwrap
import threading

import numpy as np
import pandas as pd
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from ehafdd._atomic import AtomicWriter, atomic_open, atomic_write_text, check_output_path, remove_stale_temps
from ehafdd._json import dumps, jsonable
from ehafdd._progress import Stages
from ehafdd.channels import PRESSURE_FULL_SCALE_PA, ChannelLimits, check_channels
from ehafdd.cli import main
from ehafdd.errors import DataError, OutputError, ScenarioError
from ehafdd.io import ReadOptions, iter_log_chunks, min_diagnosis_samples, parse_resample, read_log
from ehafdd.measurements import check_run

SETTINGS = settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.too_slow,
                                                                            HealthCheck.function_scoped_fixture])  # fmt: skip
_counter = itertools.count()
STROKE = ChannelLimits().stroke()
SPEED = ChannelLimits().speed_limit_rad_s
PMAX = PRESSURE_FULL_SCALE_PA * 1.01


def valid_log(n: int = 300, seed: int = 0) -> pd.DataFrame:
    rng = np.random.default_rng(seed)
    t = np.arange(n) * 1e-4
    return pd.DataFrame(
        {
            "t": t,
            "omega_cmd": rng.uniform(-300, 300, n),
            "position_m": 0.01 * np.sin(np.arange(n) / 50.0),
            "p_a_pa": rng.uniform(0, 1.5e7, n),
            "p_b_pa": rng.uniform(0, 1.5e7, n),
        }
    )


def one_line(msg: str, *needles: str) -> None:
    assert "\n" not in msg.strip(), msg
    for s in needles:
        assert s in msg, (s, msg)


def cli(argv, capsys):
    rc = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return rc, out, err


# --------------------------------------------------------------------------- the channel rule

BEYOND = {
    "position_m": lambda v, rng: rng.choice([STROKE * v, -STROKE * v, 1e200, 1e6]),
    "omega_cmd": lambda v, rng: rng.choice([SPEED * v, -SPEED * v, 1e308]),
    "p_a_pa": lambda v, rng: rng.choice([PMAX * v, -PMAX * v]),
    "p_b_pa": lambda v, rng: rng.choice([PMAX * v, 1e300]),
}


@SETTINGS
@given(
    channel=st.sampled_from(sorted(BEYOND)),
    factor=st.floats(1.001, 1e6),
    row=st.integers(0, 299),
    seed=st.integers(0, 1000),
    fmt=st.sampled_from(["csv", "parquet"]),
)
def test_impossible_readings_refused_naming_file_column_row(tmp_path, channel, factor, row, seed, fmt):
    d = valid_log(seed=seed)
    rng = np.random.default_rng(seed)
    d.loc[row, channel] = float(BEYOND[channel](factor, rng))
    p = tmp_path / f"f{next(_counter)}.{fmt}"
    d.to_csv(p, index=False, float_format="%.17g") if fmt == "csv" else d.to_parquet(p)
    with pytest.raises(DataError) as ei:
        read_log(p, min_samples=0)
    msg = str(ei.value)
    one_line(msg, str(p), f"'{channel}'")
    # the first bad row: the injected one, or an earlier jump/span breach it causes (position only)
    if channel != "position_m" or abs(d.loc[row, channel]) > 1e3:
        assert f"row {row}" in msg, msg
    # the library path (a DataFrame straight into the diagnosis) applies the same rule; it sees only
    # the differential pressure, so a chamber reading is checked through dP = p_a - p_b there
    df = d.assign(delta_p_pa=d.p_a_pa - d.p_b_pa)
    if channel in ("position_m", "omega_cmd") or abs(df.delta_p_pa[row]) > 2 * PMAX:
        with pytest.raises(DataError, match=channel if channel in ("position_m", "omega_cmd") else "delta_p_pa"):
            check_run(df, 1e-4)


@SETTINGS
@given(
    kind=st.sampled_from(["bias", "stuck", "glitch", "drift"]),
    channel=st.sampled_from(["position_m", "p_a_pa", "p_b_pa"]),
    start=st.integers(0, 250),
    size=st.floats(0.0, 0.95),
    seed=st.integers(0, 1000),
)
def test_faulty_but_possible_readings_pass_unchanged(tmp_path, kind, channel, start, size, seed):
    """A bias, a stuck value, a glitch or a drift inside the full scale reaches the diagnosis."""
    d = valid_log(seed=seed)
    fs = 0.3 * STROKE if channel == "position_m" else PRESSURE_FULL_SCALE_PA
    a = d[channel].to_numpy().copy()
    if kind == "bias":
        a[start:] = np.clip(a[start:] + size * fs, -fs, fs)
    elif kind == "stuck":
        a[start:] = a[start]
    elif kind == "glitch":
        a[start] = size * fs
    else:
        a[start:] = np.clip(a[start:] + size * fs * np.linspace(0, 1, len(a) - start), -fs, fs)
    d[channel] = a
    p = tmp_path / f"g{next(_counter)}.csv"
    d.to_csv(p, index=False, float_format="%.17g")
    df = read_log(p, min_samples=0)
    np.testing.assert_array_equal(df[channel].to_numpy(), a)
    check_run(df, 1e-4)  # and the library accepts it too


def test_check_channels_message_and_limits():
    with pytest.raises(DataError) as ei:
        check_channels({"position_m": np.array([0.0, 1e200])}, source="run.csv")
    one_line(str(ei.value), "run.csv", "'position_m'", "row 1", "stroke")
    check_channels({"position_m": np.array([0.0, 0.05])}, ChannelLimits(stroke_m=0.1))
    with pytest.raises(DataError, match="stroke"):
        check_channels({"position_m": np.array([0.0, 0.2])}, ChannelLimits(stroke_m=0.1))
    with pytest.raises(DataError, match="limits.stroke_m"):
        ChannelLimits(stroke_m=float("nan"))


# --------------------------------------------------------------------------- bounded reading

_RSS_SCRIPT = textwrap.dedent(
    """
    import resource, sys, time, json
    from ehafdd.errors import DataError
    from ehafdd.io import read_log
    out = {}
    for p in sys.argv[1:]:
        t0 = time.process_time()  # CPU time: the bound is on the work done, not on the machine's load
        try:
            read_log(p)
            msg = "read"
        except DataError as exc:
            msg = str(exc)
        out[p] = [msg, time.process_time() - t0]
    # VmHWM: the high-water mark of this process image (ru_maxrss would carry the parent's over exec)
    hwm = [ln for ln in open("/proc/self/status") if ln.startswith("VmHWM")]
    out["maxrss_mb"] = int(hwm[0].split()[1]) / 1024 if hwm else resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(json.dumps(out))
    """
)


def test_hostile_files_refused_quickly_in_small_memory(tmp_path):
    """/dev/zero, a 2 GB sparse file, a valid CSV with a 1 GB NUL tail, a 200 MB line without newline."""
    sparse = tmp_path / "sparse.csv"
    with open(sparse, "wb") as fh:
        fh.truncate(2 * 10**9)
    tail = tmp_path / "tail.csv"
    valid_log(500).to_csv(tail, index=False)
    with open(tail, "r+b") as fh:
        fh.truncate(os.path.getsize(tail) + 10**9)
    longline = tmp_path / "long"
    with open(longline, "wb") as fh:
        fh.write(b"t,omega_cmd,position_m,delta_p_pa\n")
        fh.write(b"1" * (50 * 2**20))
    files = [str(sparse), str(tail), str(longline)]
    if os.path.exists("/dev/zero"):
        files.append("/dev/zero")
    r = subprocess.run([sys.executable, "-c", _RSS_SCRIPT, *files], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    res = json.loads(r.stdout)
    for f in files:
        msg, secs = res[f]
        one_line(msg, f)
        assert ("NUL byte" in msg) or ("longer than" in msg), msg
        assert secs < 5.0, (f, secs)  # CPU seconds; reading the whole 2 GB file would take far longer
    assert res["maxrss_mb"] < 400, res


@SETTINGS
@given(junk=st.binary(min_size=0, max_size=3000), prefix=st.sampled_from([b"", b"t,omega_cmd,position_m,delta_p_pa\n"]))
def test_binary_junk_gets_a_data_error(tmp_path, junk, prefix):
    p = tmp_path / f"j{next(_counter)}"
    p.write_bytes(prefix + junk)
    try:
        read_log(p, min_samples=0)
    except DataError as exc:
        one_line(str(exc), str(p))


def test_fifo_without_extension_keeps_its_header(tmp_path):
    fifo = tmp_path / "live"
    os.mkfifo(fifo)
    d = valid_log(200)
    text = d.to_csv(index=False, float_format="%.17g")

    def writer():
        with open(fifo, "w") as fh:
            fh.write(text)

    th = threading.Thread(target=writer)
    th.start()
    df = read_log(fifo, min_samples=0)
    th.join(5)
    assert len(df) == 200
    np.testing.assert_array_equal(df.position_m.to_numpy(), d.position_m.to_numpy())


@pytest.mark.parametrize("mu", ["\u00b5", "\u03bc"])
def test_micro_sign_and_greek_mu_are_micro(tmp_path, mu):
    d = valid_log(100)
    raw = d.assign(t=d.t * 1e6, position_m=d.position_m * 1e6)
    raw.columns = [f"t [{mu}s]", "omega_cmd", f"position_m [{mu}m]", "p_a_pa", "p_b_pa"]
    p = tmp_path / "mu.csv"
    raw.to_csv(p, index=False, float_format="%.17g", encoding="utf-8")
    df = read_log(p, min_samples=0)
    np.testing.assert_allclose(df.position_m, d.position_m, rtol=1e-12)
    np.testing.assert_allclose(df.t, d.t, rtol=1e-12, atol=1e-15)


@SETTINGS
@given(delim=st.sampled_from([",", ";", "\t"]), header_too=st.booleans(), n=st.integers(50, 300))
def test_trailing_delimiter_on_every_row(tmp_path, delim, header_too, n):
    d = valid_log(n)
    head = delim.join(d.columns) + (delim if header_too else "")
    rows = [delim.join(f"{v:.17g}" for v in r) + delim for r in d.to_numpy()]
    p = tmp_path / f"tr{next(_counter)}.csv"
    p.write_text(head + "\n" + "\n".join(rows) + "\n")
    df = read_log(p, min_samples=0)
    np.testing.assert_array_equal(df.t.to_numpy(), d.t.to_numpy())
    # a real extra value is not dropped silently
    rows[7] = rows[7] + "5"
    p.write_text(head + "\n" + "\n".join(rows) + "\n")
    with pytest.raises(DataError) as ei:
        read_log(p, min_samples=0)
    one_line(str(ei.value), "malformed CSV", "line 9")


@SETTINGS
@given(
    spec=st.one_of(
        st.sampled_from(["1e300", "1e12", "10mhz", "5000", "9khz", "inf", "-1", "0", "nan", "1e-300"]),
        st.floats(allow_nan=True, allow_infinity=True),
    )
)
def test_resample_other_than_the_model_rate_is_refused_before_allocating(spec):
    try:
        hz = parse_resample(spec, model_rate_hz=1e4)
    except DataError as exc:
        one_line(str(exc), "--resample")
        return
    assert hz is not None and abs(hz - 1e4) <= 100


def test_resample_cli_refusals_are_fast(tmp_path, capsys):
    p = tmp_path / "r.csv"
    valid_log(500).to_csv(p, index=False)
    for spec in ("1e300", "1e12", "10mhz"):
        rc, _, err = cli(["monitor", p, "--check", "--resample", spec], capsys)
        assert rc == 2 and "--resample" in err and len(err.strip().splitlines()) == 1


def test_resample_refuses_a_gap_that_would_explode(tmp_path):
    d = valid_log(100)
    d.loc[50:, "t"] += 1e5  # a 1e5 s gap: 1e9 grid points
    p = tmp_path / "gap.csv"
    d.to_csv(p, index=False, float_format="%.17g")
    with pytest.raises(DataError, match="would make"):
        read_log(p, resample="10khz", min_samples=0)


def test_reader_options_object_and_unknown_option():
    text = valid_log(100).to_csv(index=False)
    opts = ReadOptions(min_samples=0, missing="predict")
    a = read_log(io.StringIO(text), opts)
    b = pd.concat(iter_log_chunks(io.StringIO(text), 7, opts), ignore_index=True)
    pd.testing.assert_frame_equal(a, b)
    with pytest.raises(TypeError, match="unknown read option 'colums'"):
        read_log(io.StringIO(text), colums="t=time")


# --------------------------------------------------------------------------- CLI refusals


def test_short_log_with_filtered_refused_with_the_minimum(tmp_path, capsys):
    p = tmp_path / "short.csv"
    valid_log(50).to_csv(p, index=False)
    need = min_diagnosis_samples(1e-4, 200, cutoff_hz=55.0)
    rc, _, err = cli(["diagnose", p, "--strategy", "imm-ekf", "--filtered", "--out", tmp_path / "o.parquet"], capsys)
    assert rc == 2
    one_line(err, "too short", "50 samples", f"at least {need}")
    rc, _, err = cli(["diagnose", p, "--strategy", "imm-ekf", "--no-filtered", "--out", tmp_path / "o.parquet"],
                     capsys)  # fmt: skip
    assert rc == 2 and "at least 200" in err


def test_numbers_that_are_not_numbers(tmp_path, capsys):
    for argv in (["steady-state", "--speed", "nan"], ["steady-state", "--speed", "inf", "--plant", "lumped"],
                 ["steady-state", "--speed", "1e9"]):  # fmt: skip
        rc, _, err = cli(argv, capsys)
        assert rc == 2 and len(err.strip().splitlines()) == 1 and "--speed" in err
    p = tmp_path / "f.csv"
    valid_log(300).to_csv(p, index=False)
    rc, _, err = cli(["monitor", p, "--follow", "--idle-timeout", "nan", "--strategy", "imm-ekf"], capsys)
    assert rc == 2 and "--idle-timeout" in err


@pytest.mark.parametrize(
    "inp, needle",
    [
        ({"kind": "steps", "amplitude_rad_s": 1e308, "period_s": 2.0}, "amplitude_rad_s"),
        ({"kind": "steps", "amplitude_rad_s": 100.0, "period_s": 1e-300}, "period_s"),
        ({"kind": "sine", "amplitude_rad_s": 100.0, "frequency_hz": 1e9}, "Nyquist"),
        ({"kind": "sine", "amplitude_rad_s": 300.0, "frequency_hz": 1.0, "offset_rad_s": 100.0}, "motor"),
    ],
)
def test_simulate_refuses_scenarios_it_could_not_diagnose(tmp_path, capsys, inp, needle):
    sc = tmp_path / "sc.toml"
    items = "\n".join(f"{k} = {v!r}" if isinstance(v, str) else f"{k} = {v}" for k, v in inp.items())
    sc.write_text(f"[input]\n{items.replace(chr(39), chr(34))}\n[[segment]]\nduration_s = 0.5\ncondition = 1\n")
    out = tmp_path / "o.parquet"
    rc, _, err = cli(["simulate", "--scenario", sc, "--out", out], capsys)
    assert rc == 2 and needle in err and len(err.strip().splitlines()) == 1, err
    assert not out.exists()


def test_simulate_refuses_absurd_rates_and_durations(tmp_path, capsys):
    for meta, seg, needle in (("sample_rate_hz = 1e9", "duration_s = 0.001", "sample_rate_hz"),
                              ("", "duration_s = 1e6", "duration")):  # fmt: skip
        sc = tmp_path / "sc.toml"
        sc.write_text(f"[scenario]\n{meta}\n[input]\nkind = \"steps\"\namplitude_rad_s = 100.0\nperiod_s = 2.0\n"
                      f"[[segment]]\n{seg}\ncondition = 1\n")  # fmt: skip
        rc, _, err = cli(["simulate", "--scenario", sc, "--out", tmp_path / "o.parquet"], capsys)
        assert rc == 2 and needle in err, err


# --------------------------------------------------------------------------- safe writes


def test_output_path_checked_before_the_work(tmp_path, capsys):
    afile = tmp_path / "afile"
    afile.write_text("x")
    log = tmp_path / "run.parquet"
    valid_log(500).assign(delta_p_pa=0.0).to_parquet(log)
    cases = [
        ["simulate", "--scenario", "test1", "--out", afile / "o.parquet"],
        ["simulate", "--scenario", "test1", "--out", tmp_path / "o.parquet", "--plot", afile / "p.png"],
        ["diagnose", log, "--strategy", "imm-ekf", "--out", afile / "o.parquet"],
        ["diagnose", log, "--strategy", "imm-ekf", "--out", log],
        ["monitor", log, "--strategy", "imm-ekf", "--out", afile / "o.parquet"],
        ["identify", "leakage", "--simulate", "--write", afile / "p.toml"],
    ]
    for argv in cases:
        rc, _, err = cli(argv, capsys)
        assert rc == 2, (argv, err)
        assert len(err.strip().splitlines()) == 1, err
        assert ("is a file, not a folder" in err) or ("is the input" in err), err
    assert not (tmp_path / "o.parquet").exists()
    assert pd.read_parquet(log).shape == (500, 6)


def test_links_refused_as_outputs_and_never_followed(tmp_path):
    victim = tmp_path / "victim.txt"
    victim.write_text("precious")
    link = tmp_path / "out.txt"
    link.symlink_to(victim)
    with pytest.raises(OutputError, match="symbolic link"):
        check_output_path(link)
    # the writer itself never opens the target: it replaces the link, the victim is untouched
    atomic_write_text(link, "new")
    assert victim.read_text() == "precious" and not link.is_symlink() and link.read_text() == "new"
    # a link planted under the old predictable temporary name is not followed either
    target = tmp_path / "run.parquet"
    planted = tmp_path / f".run.parquet.{os.getpid()}.tmp"
    planted.symlink_to(victim)
    atomic_write_text(target, "data")
    assert victim.read_text() == "precious" and target.read_text() == "data"


def test_temporary_names_are_unpredictable_and_stale_ones_cleaned(tmp_path):
    target = tmp_path / "o.bin"
    w1, w2 = AtomicWriter(target), AtomicWriter(target)
    assert w1.tmp != w2.tmp and w1.tmp.exists() and w2.tmp.exists()
    w1.abort()
    w2.abort()
    dead = 2**22 + 12345  # beyond pid_max on most systems: no such process
    stale_new = tmp_path / f".o.bin.{dead}.0123456789abcdef.tmp"
    stale_old = tmp_path / f".o.bin.{dead}.tmp"
    live = tmp_path / f".o.bin.{os.getppid()}.0123456789abcdef.tmp"
    for p in (stale_new, stale_old, live):
        p.write_bytes(b"x" * 100)
    removed = remove_stale_temps(target)
    assert sorted(removed) == sorted([stale_new, stale_old]) and live.exists()
    with pytest.raises(RuntimeError), atomic_open(target) as fh:
        fh.write(b"partial")
        raise RuntimeError("boom")
    assert not target.exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == [live.name]


_JSON_VALUES = st.recursive(
    st.one_of(
        st.floats(allow_nan=True, allow_infinity=True),
        st.integers(-(2**62), 2**62),
        st.booleans(),
        st.none(),
        st.text(max_size=5),
        st.floats(allow_nan=True, allow_infinity=True).map(np.float64),
        st.integers(-1000, 1000).map(np.int64),
        st.booleans().map(np.bool_),
        st.lists(st.floats(allow_nan=True, allow_infinity=True), max_size=4).map(np.array),
    ),
    lambda inner: st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=3), inner, max_size=4),
    max_leaves=20,
)


@SETTINGS
@given(obj=_JSON_VALUES)
def test_one_json_encoder_never_writes_nan(obj):
    text = dumps(obj)

    def no_constants(token):
        raise AssertionError(f"non-JSON constant {token} in {text}")

    back = json.loads(text, parse_constant=no_constants)  # strict JSON (no NaN / Infinity tokens)
    assert json.loads(dumps(back)) == back == jsonable(obj)


# --------------------------------------------------------------------------- first run


def test_stages_print_one_line_per_finished_stage_when_not_a_terminal():
    buf = io.StringIO()
    with Stages("simulate", stream=buf, tty=False) as st_:
        st_.start("simulating")
        st_.start("plotting")
    lines = buf.getvalue().splitlines()
    assert [ln.split(": done")[0] for ln in lines] == ["ehafdd simulate: simulating", "ehafdd simulate: plotting"]
    buf = io.StringIO()
    with pytest.raises(RuntimeError), Stages("x", stream=buf, tty=False) as st_:
        st_.start("failing")
        raise RuntimeError
    assert buf.getvalue() == ""  # a failed stage is not reported as done


def test_scenario_range_helpers_match_the_whole_run():
    from ehafdd.scenarios import load_scenario

    sc = load_scenario("test3")
    n = sc.n_samples
    for a, b in ((0, n), (0, 1), (n // 3, n // 3 + 777), (n - 5, n + 10)):
        np.testing.assert_array_equal(sc.omega_cmd(a, b), sc.omega_cmd()[a:b])
        np.testing.assert_array_equal(sc.valve_volts(a, b)[0], sc.valve_volts()[0][a:b])
        np.testing.assert_array_equal(sc.condition_labels(start=a, stop=b), sc.condition_labels()[a:b])


def test_sigkill_mid_simulate_leaves_only_a_temporary_that_the_next_run_removes(tmp_path):
    out = tmp_path / "run.parquet"
    script = textwrap.dedent(
        f"""
        import os, signal
        from ehafdd.plant.simulation import iter_simulate, write_run
        from ehafdd.scenarios import steps_scenario

        def chunks():
            for i, c in enumerate(iter_simulate(steps_scenario([1, 2], segment_s=0.5), chunk_samples=2000)):
                if i == 3:
                    os.kill(os.getpid(), signal.SIGKILL)
                yield c

        write_run(chunks(), {str(out)!r})
        """
    )
    r = subprocess.run([sys.executable, "-c", script], timeout=120)
    assert r.returncode == -9
    assert not out.exists() and len(list(tmp_path.glob(".run.parquet.*.tmp"))) == 1
    atomic_write_text(out, "next run")
    assert [p.name for p in tmp_path.iterdir()] == ["run.parquet"]


def test_math_sanity_of_the_limits():
    # half the calibrated rig's 1.35 m stroke plus the sensor's 1 % band, below V0 / A
    assert math.isclose(STROKE, 0.5 * 1.35 * 1.01, rel_tol=1e-12) and STROKE < 1.08e-3 / 1.52e-3
    assert math.isclose(PRESSURE_FULL_SCALE_PA, 2500 * 6894.757293168, rel_tol=1e-12)
    with pytest.raises(ScenarioError):
        from ehafdd.scenarios import scenario_from_dict

        scenario_from_dict({"input": {"kind": "prbs", "amplitude_rad_s": 50.0, "bit_period_s": 1e-9},
                            "segment": [{"duration_s": 0.1, "condition": 1}]})  # fmt: skip
