"""Tests of ehafdd.io: readers, mapping, unit conversion, validation classes, resampling, atomic writes.

Expected values are the synthetic arrays written into the files (independent of the
reader) and exact unit definitions (1 psi = 6894.757293168 Pa, 1 RPM = 2 pi / 60 rad/s,
10 V = 3000 RPM).
"""

from __future__ import annotations

import math
import os
import signal
import subprocess
import sys
import textwrap
import time

import numpy as np
import pandas as pd
import pytest
import scipy.io

from ehafdd._atomic import atomic_path, atomic_write_text
from ehafdd.errors import DataError
from ehafdd.io import (
    LogLimits,
    iter_log_chunks,
    load_schema,
    min_filter_samples,
    parse_columns,
    parse_resample,
    read_log,
)

T = 1e-4
N = 400


def make_log(n: int = N, seed: int = 0) -> pd.DataFrame:
    """A plausible canonical log (SI units)."""
    rng = np.random.default_rng(seed)
    t = np.arange(n) * T
    return pd.DataFrame(
        {
            "t": t,
            "omega_cmd": np.where(t < n * T / 2, 94.25, -94.25),
            "position_m": 0.01 * np.sin(20 * t) + 1e-6 * rng.standard_normal(n),
            "p_a_pa": 2e6 + 1e5 * np.cos(30 * t),
            "p_b_pa": 1e6 + 5e4 * rng.standard_normal(n),
            "condition": np.where(t < n * T / 3, 1, 3),
        }
    )


def write_v73(path, data: dict[str, np.ndarray], struct: str | None = None) -> None:
    """A MATLAB v7.3 file as MATLAB writes it: 512-byte user block with the MAT header, then HDF5."""
    h5py = pytest.importorskip("h5py")
    hdr = b"MATLAB 7.3 MAT-file, Platform: GLNXA64, Created on: Mon Dec 14 2026 HDF5 schema 1.00 ."
    hdr = hdr.ljust(116, b" ") + b"\x00" * 8 + b"\x00\x02" + b"IM"
    with h5py.File(path, "w", userblock_size=512) as f:
        grp = f.create_group(struct) if struct else f
        for k, v in data.items():
            grp[k] = np.asarray(v)[None, :]  # MATLAB column vector (n,1) is stored as (1,n)
    with open(path, "r+b") as fh:
        fh.write(hdr)


def one_line_error(exc_info, *needles: str) -> str:
    msg = str(exc_info.value)
    assert "\n" not in msg
    for s in needles:
        assert s in msg, (s, msg)
    return msg


# --------------------------------------------------------------------------- readers


@pytest.mark.parametrize("fmt", ["csv", "parquet", "mat", "mat-struct", "mat73", "mat73-struct"])
def test_every_format_round_trips(tmp_path, fmt):
    log = make_log()
    if fmt == "csv":
        path = tmp_path / "log.csv"
        log.to_csv(path, index=False, float_format="%.17g")
    elif fmt == "parquet":
        path = tmp_path / "log.parquet"
        log.to_parquet(path, row_group_size=64)
    elif fmt == "mat":
        path = tmp_path / "log.mat"
        scipy.io.savemat(path, {c: log[c].to_numpy() for c in log})
    elif fmt == "mat-struct":
        path = tmp_path / "log.mat"
        scipy.io.savemat(path, {"rig": {c: log[c].to_numpy()[:, None] for c in log}})
    else:
        path = tmp_path / "log.mat"
        write_v73(path, {c: log[c].to_numpy() for c in log}, struct="rig" if "struct" in fmt else None)
    df = read_log(path)
    assert list(df.columns) == ["t", "omega_cmd", "position_m", "delta_p_pa", "p_a_pa", "p_b_pa", "condition"]
    for c in log:
        np.testing.assert_array_equal(df[c].to_numpy(), log[c].to_numpy(), err_msg=c)
    np.testing.assert_array_equal(df.delta_p_pa, log.p_a_pa - log.p_b_pa)
    assert df.condition.dtype == np.int64
    # chunked reading gives the same frame for any chunk size
    for rows in (5, 1000):
        pd.testing.assert_frame_equal(pd.concat(iter_log_chunks(path, rows), ignore_index=True), df)


def test_mapping_and_units_from_header(tmp_path):
    log = make_log()
    raw = pd.DataFrame(
        {
            "time [ms]": log.t * 1e3,
            "motor_cmd [V]": log.omega_cmd / (3000 * 2 * math.pi / 60 / 10),
            "x_enc (mm)": log.position_m * 1e3,
            "dP [psi]": (log.p_a_pa - log.p_b_pa) / 6894.757293168361,
        }
    )
    path = tmp_path / "rig.csv"
    raw.to_csv(path, index=False, float_format="%.17g", sep=";")
    df = read_log(path, columns="t=time,omega_cmd=motor_cmd,position_m=x_enc,delta_p_pa=dP")
    np.testing.assert_allclose(df.t, log.t, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(df.omega_cmd, log.omega_cmd, rtol=1e-12)
    np.testing.assert_allclose(df.position_m, log.position_m, rtol=1e-12)
    np.testing.assert_allclose(df.delta_p_pa, log.p_a_pa - log.p_b_pa, rtol=1e-12)
    assert df.attrs["columns"]["position_m"] == "x_enc (mm)"
    assert df.attrs["ignored_columns"] == []
    raw["spare"] = 1.0
    raw.to_csv(path, index=False, float_format="%.17g", sep=";")
    df2 = read_log(path, columns="t=time,omega_cmd=motor_cmd,position_m=x_enc,delta_p_pa=dP")
    assert df2.attrs["ignored_columns"] == ["spare"]
    pd.testing.assert_frame_equal(df2, df)


def test_units_argument_rpm_bar_um(tmp_path):
    log = make_log()
    raw = pd.DataFrame(
        {
            "t": log.t,
            "speed": log.omega_cmd * 60 / (2 * math.pi),
            "pos": log.position_m * 1e6,
            "pA": log.p_a_pa / 1e5,
            "pB": log.p_b_pa / 1e3,
        }
    )
    path = tmp_path / "u.parquet"
    raw.to_parquet(path)
    df = read_log(
        path,
        columns={"p_a_pa": "pA", "p_b_pa": "pB"},
        units={"omega_cmd": "RPM", "position_m": "um", "p_a_pa": "bar", "p_b_pa": "kPa"},
    )
    np.testing.assert_allclose(df.omega_cmd, log.omega_cmd, rtol=1e-12)
    np.testing.assert_allclose(df.position_m, log.position_m, rtol=1e-12)
    np.testing.assert_allclose(df.delta_p_pa, log.p_a_pa - log.p_b_pa, rtol=1e-12)


def test_toml_schema(tmp_path):
    log = make_log()
    raw = pd.DataFrame({"zeit": log.t, "u": log.omega_cmd, "x": log.position_m * 1e3, "dp": log.p_a_pa / 1e6})
    path = tmp_path / "s.csv"
    raw.to_csv(path, index=False, float_format="%.17g", sep="\t")
    schema = tmp_path / "schema.toml"
    schema.write_text(
        textwrap.dedent(
            """\
            delimiter = "\\t"
            [columns]
            t = "zeit"
            omega_cmd = "u"
            position_m = "x"
            delta_p_pa = "dp"
            [units]
            position_m = "mm"
            delta_p_pa = "MPa"
            """
        )
    )
    assert load_schema(schema).columns["t"] == "zeit"
    df = read_log(path, columns=str(schema))
    np.testing.assert_allclose(df.position_m, log.position_m, rtol=1e-12)
    np.testing.assert_allclose(df.delta_p_pa, log.p_a_pa, rtol=1e-12)


def test_schema_and_column_spec_errors(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text("[columns]\nposition = 'x'\n")
    with pytest.raises(DataError) as ei:
        load_schema(bad)
    one_line_error(ei, "bad.toml", "position")
    with pytest.raises(DataError):
        parse_columns("t=time,t=zeit")
    with pytest.raises(DataError):
        parse_columns("t:time")
    assert parse_resample("10kHz") == 1e4 and parse_resample(5000) == 5000.0 and parse_resample(None) is None
    with pytest.raises(DataError):
        parse_resample("fast")


# --------------------------------------------------------------------------- validation classes


def _csv(tmp_path, df: pd.DataFrame, name: str = "log.csv"):
    path = tmp_path / name
    df.to_csv(path, index=False, float_format="%.17g")
    return path


def _bad_cases():
    """(id, mutation of the canonical log, expected substrings of the message)."""

    def setv(col, row, val):
        def f(d):
            d.loc[row, col] = val
            return d

        return f

    return [
        ("nan", setv("position_m", 7, np.nan), ["'position_m'", "NaN", "row 7"]),
        ("inf", setv("p_a_pa", 9, np.inf), ["'p_a_pa'", "infinite", "row 9"]),
        ("nan-time", setv("t", 3, np.nan), ["'t'", "NaN", "row 3"]),
        ("nan-cmd", setv("omega_cmd", 4, np.nan), ["'omega_cmd'", "NaN", "row 4"]),
        ("dup-time", lambda d: d.assign(t=np.r_[d.t[:11], d.t[10], d.t[12:]]), ["'t'", "duplicated", "row 11"]),
        ("backwards", lambda d: d.assign(t=np.r_[d.t[:11], d.t[9], d.t[12:]]), ["'t'", "backwards", "row 11"]),
        ("gap", lambda d: d.drop(index=[50, 51]).reset_index(drop=True), ["'t'", "irregular", "row 50"]),
        ("rate", lambda d: d.assign(t=d.t * 2), ["'t'", "sample rate 5000 Hz", "--resample"]),
        ("time-in-ms", lambda d: d.assign(t=d.t * 1e3), ["'t'", "sample rate 10 Hz", "--units t=ms"]),
        ("pressure", setv("p_b_pa", 20, 2600 * 6894.76), ["'p_b_pa'", "2500 psi", "row 20"]),
        ("speed-rpm-as-rad", lambda d: d.assign(omega_cmd=d.omega_cmd * 60 / (2 * np.pi)), ["'omega_cmd'", "row 0"]),
        ("mm-as-m", lambda d: d.assign(position_m=d.position_m * 1e3), ["'position_m'", "stroke"]),
        ("beyond-stroke", setv("position_m", 33, 1e200), ["'position_m'", "stroke", "row 33"]),
        ("offset", lambda d: d.assign(position_m=d.position_m + 1e6), ["'position_m'", "stroke", "row 0"]),
        ("label", setv("condition", 40, 10), ["'condition'", "1..9", "row 40"]),
        ("label-frac", lambda d: setv("condition", 41, 2.5)(d.astype({"condition": float})), ["'condition'", "row 41"]),
        ("short", lambda d: d.iloc[:20], ["too short", "20 samples"]),
        ("missing-col", lambda d: d.drop(columns=["position_m"]), ["missing column 'position_m'"]),
        ("missing-pb", lambda d: d.drop(columns=["p_b_pa"]), ["missing column 'p_b_pa'"]),
    ]


@pytest.mark.parametrize("case", _bad_cases(), ids=[c[0] for c in _bad_cases()])
def test_validation_classes_csv_and_parquet(tmp_path, case):
    _, mutate, needles = case
    d = mutate(make_log())
    csv_path = _csv(tmp_path, d)
    with pytest.raises(DataError) as ei:
        read_log(csv_path)
    one_line_error(ei, str(csv_path), *needles)
    pq_path = tmp_path / "log.parquet"
    d.to_parquet(pq_path, row_group_size=16)
    with pytest.raises(DataError) as ei:
        read_log(pq_path)
    one_line_error(ei, str(pq_path), *needles)
    # streamed in small chunks, the same row is reported
    with pytest.raises(DataError) as ei2:
        for _ in iter_log_chunks(pq_path, chunk_rows=16):
            pass
    assert str(ei2.value) == str(ei.value)


def test_file_level_errors(tmp_path):
    cases = {
        "empty.csv": (b"", "file is empty"),
        "header.csv": (b"t,omega_cmd,position_m,delta_p_pa\n", "no data rows"),
        "dupcol.csv": (b"t,omega_cmd,position_m,position_m,delta_p_pa\n0,1,2,3,4\n", "duplicate column 'position_m'"),
        "ragged.csv": (b"t,omega_cmd,position_m,delta_p_pa\n0,1,0,4\n0.0001,1,0,4,9\n", "line 3 has 5 fields"),
        "text.csv": (b"t,omega_cmd,position_m,delta_p_pa\n0,1,abc,4\n", "non-numeric value 'abc' at row 0"),
        "binary.csv": (b"\xff\xfe\x00\x01garbage", "not a UTF-8"),
        "empty.parquet": (b"", "not a valid Parquet"),
        "junk.parquet": (b"PAR1" + b"\x00" * 100, "not a valid Parquet"),
        "empty.mat": (b"", "file is empty"),
        "junk.mat": (b"MATLAB 5.0 MAT-file" + b"\x00" * 200, "MATLAB"),
    }
    for name, (content, needle) in cases.items():
        p = tmp_path / name
        p.write_bytes(content)
        with pytest.raises(DataError) as ei:
            read_log(p)
        one_line_error(ei, name, needle)
    with pytest.raises(DataError) as ei:
        read_log(tmp_path / "absent.csv")
    one_line_error(ei, "absent.csv", "not found")


def test_truncated_parquet(tmp_path):
    log = make_log(2000)
    p = tmp_path / "full.parquet"
    log.to_parquet(p, row_group_size=100)
    data = p.read_bytes()
    for cut in (len(data) // 3, len(data) - 8, len(data) - 1):
        q = tmp_path / f"cut{cut}.parquet"
        q.write_bytes(data[:cut])
        with pytest.raises(DataError) as ei:
            read_log(q)
        one_line_error(ei, q.name, "Parquet")


def test_mat_matrix_and_length_mismatch(tmp_path):
    log = make_log()
    p = tmp_path / "m.mat"
    scipy.io.savemat(p, {"data": log.to_numpy()})
    with pytest.raises(DataError) as ei:
        read_log(p)
    one_line_error(ei, "'data'", "matrix")
    q = tmp_path / "n.mat"
    scipy.io.savemat(q, {**{c: log[c].to_numpy() for c in log}, "position_m": log.position_m.to_numpy()[:-5]})
    with pytest.raises(DataError) as ei:
        read_log(q)
    one_line_error(ei, "'position_m'", "395 samples", "400")


def test_mat73_without_h5py_is_a_clear_refusal(tmp_path, monkeypatch):
    log = make_log()
    p = tmp_path / "v73.mat"
    write_v73(p, {c: log[c].to_numpy() for c in log})
    monkeypatch.setitem(sys.modules, "h5py", None)  # import h5py -> ImportError
    with pytest.raises(DataError) as ei:
        read_log(p)
    one_line_error(ei, "v7.3", "h5py")


def test_conflicting_units_and_unknown_unit(tmp_path):
    log = make_log()
    raw = log.rename(columns={"position_m": "x [mm]"})
    raw["x [mm]"] *= 1e3
    p = _csv(tmp_path, raw)
    with pytest.raises(DataError) as ei:
        read_log(p, units={"position_m": "m"})
    one_line_error(ei, "'position_m'", "header says 'mm'")
    with pytest.raises(DataError) as ei:
        read_log(p, units={"position_m": "furlong"})
    one_line_error(ei, "furlong")
    with pytest.raises(DataError) as ei:
        read_log(p, units={"position_m": "psi"})
    one_line_error(ei, "unknown length unit 'psi'")


def test_ambiguous_auto_mapping(tmp_path):
    log = make_log().rename(columns={"position_m": "x"})
    log["position"] = log["x"]
    p = _csv(tmp_path, log)
    with pytest.raises(DataError) as ei:
        read_log(p)
    one_line_error(ei, "'position_m'", "several candidate columns")
    assert read_log(p, columns="position_m=x").position_m.size == N


def test_missing_predict_keeps_and_counts_nan(tmp_path):
    log = make_log()
    log.loc[[5, 6, 100], "position_m"] = np.nan
    log.loc[[7], "p_a_pa"] = np.nan
    p = _csv(tmp_path, log)
    df = read_log(p, missing="predict")
    assert len(df) == N  # nothing dropped
    assert df.attrs["missing"] == {"position_m": 3, "p_a_pa": 1}
    assert np.isnan(df.position_m[[5, 6, 100]]).all() and np.isnan(df.delta_p_pa[7])
    assert np.isfinite(df.delta_p_pa.drop(index=7)).all()
    log.loc[3, "omega_cmd"] = np.nan  # the input is never maskable
    with pytest.raises(DataError) as ei:
        read_log(_csv(tmp_path, log, "b.csv"), missing="predict")
    one_line_error(ei, "'omega_cmd'", "row 3")


def test_resample_is_linear_interpolation(tmp_path):
    # irregular time stamps, signals linear in t: interpolation must be exact
    rng = np.random.default_rng(3)
    t = np.cumsum(rng.uniform(0.5e-4, 1.5e-4, 3000))
    d = pd.DataFrame(
        {
            "t": t,
            "omega_cmd": 50 + 100 * t,
            "position_m": 0.002 - 0.01 * t,
            "delta_p_pa": 1e6 * t,
            "condition": np.where(t < t[1500], 2, 5),
        }
    )
    p = _csv(tmp_path, d)
    with pytest.raises(DataError):
        read_log(p)
    df = read_log(p, resample="10khz")
    k = np.arange(len(df))
    np.testing.assert_allclose(df.t, t[0] + k * 1e-4, rtol=0, atol=1e-12)
    assert df.t.iloc[-1] <= t[-1] and t[-1] - df.t.iloc[-1] < 1e-4
    np.testing.assert_allclose(df.omega_cmd, 50 + 100 * df.t, rtol=1e-12)
    np.testing.assert_allclose(df.position_m, 0.002 - 0.01 * df.t, rtol=1e-10, atol=1e-15)
    np.testing.assert_allclose(df.delta_p_pa, 1e6 * df.t, rtol=1e-10)
    # labels: previous sample (zero-order hold)
    np.testing.assert_array_equal(df.condition, np.where(df.t < t[1500], 2, 5))
    for rows in (97, 5000):
        pd.testing.assert_frame_equal(pd.concat(iter_log_chunks(p, rows, resample=1e4), ignore_index=True), df)


def test_limits_are_configurable(tmp_path):
    log = make_log()
    p = _csv(tmp_path, log)
    with pytest.raises(DataError) as ei:
        read_log(p, limits=LogLimits(stroke_m=0.005))
    one_line_error(ei, "0.005 m stroke")
    assert len(read_log(p, min_samples=0)) == N
    assert min_filter_samples(12) == 40  # 6 sections: 3 * (2 * 6 + 1) = 39 padding, +1


def test_stdin_like_stream():
    import io

    text = "t,omega_cmd,position_m,delta_p_pa\n" + "".join(f"{k * 1e-4!r},10,0.001,1000\n" for k in range(60))
    df = read_log(io.StringIO(text))
    assert len(df) == 60 and df.attrs["source"] == "<stream>"


# --------------------------------------------------------------------------- atomic writes


def test_atomic_path_success_and_failure(tmp_path):
    target = tmp_path / "out.txt"
    target.write_text("old")
    with pytest.raises(RuntimeError), atomic_path(target) as tmp:
        tmp.write_text("partial")
        raise RuntimeError("boom")
    assert target.read_text() == "old"
    atomic_write_text(target, "new")
    assert target.read_text() == "new"
    assert [p.name for p in tmp_path.iterdir()] == ["out.txt"]


def test_sigkill_mid_write_leaves_no_partial_output(tmp_path):
    target = tmp_path / "big.bin"
    script = textwrap.dedent(
        f"""
        import sys, time
        from ehafdd._atomic import atomic_path
        with atomic_path({str(target)!r}) as tmp:
            with open(tmp, "wb") as fh:
                for i in range(10000):
                    fh.write(b"x" * 4096)
                    fh.flush()
                    if i == 10:
                        print("writing", flush=True)
                    time.sleep(0.001)
        """
    )
    proc = subprocess.Popen([sys.executable, "-c", script], stdout=subprocess.PIPE)
    assert proc.stdout is not None
    assert proc.stdout.readline().strip() == b"writing"
    (tmp,) = tmp_path.glob(f".big.bin.{proc.pid}.*.tmp")  # unpredictable name, with the writer's pid
    assert tmp.stat().st_size > 0
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait(timeout=10)
    assert proc.returncode == -signal.SIGKILL
    assert not target.exists()  # no partial output under the real name
    # the leftover temporary of the dead writer is removed by the next write
    atomic_write_text(target, "done")
    assert target.read_text() == "done" and not tmp.exists()
    time.sleep(0)


def test_datetime_time_column_and_bom(tmp_path):
    log = make_log()
    start = pd.Timestamp("2026-12-14T10:00:00", tz="Europe/Berlin")
    ts = start + pd.to_timedelta(np.arange(N) * 100_000, unit="ns")  # exact 100 us steps
    iso = log.assign(t=ts.strftime("%Y-%m-%dT%H:%M:%S.%f%z"))
    p = tmp_path / "iso.csv"
    p.write_text(iso.to_csv(index=False, float_format="%.17g"), encoding="utf-8-sig")  # with a BOM
    for df in (read_log(p), pd.concat(iter_log_chunks(p, 33), ignore_index=True)):
        np.testing.assert_allclose(df.t, np.arange(N) * 1e-4, rtol=0, atol=1e-12)
        np.testing.assert_array_equal(df.position_m, log.position_m)
    q = tmp_path / "ts.parquet"
    log.assign(t=ts).to_parquet(q)
    np.testing.assert_allclose(read_log(q).t, np.arange(N) * 1e-4, rtol=0, atol=1e-12)
    iso.loc[9, "t"] = "yesterday"
    iso.to_csv(p, index=False)
    with pytest.raises(DataError) as ei:
        read_log(p)
    one_line_error(ei, "'t'", "ISO 8601", "'yesterday'", "row 9")


def test_parquet_column_types(tmp_path):
    log = make_log()
    import pyarrow as pa
    import pyarrow.parquet as pq

    base = pa.Table.from_pandas(log, preserve_index=False)
    i_pos = base.schema.get_field_index("position_m")
    i_cond = base.schema.get_field_index("condition")
    ok = {
        "f32": base.set_column(i_pos, "position_m", pa.array(log.position_m.astype("float32"))),
        "str": base.set_column(i_pos, "position_m", pa.array(log.position_m.map(repr))),
        "dict": base.set_column(i_cond, "condition", pa.array(log.condition.astype(str)).dictionary_encode()),
        "timedelta": base.set_column(0, "t", pa.array(pd.to_timedelta(np.arange(N) * 100_000, unit="ns"))),
    }
    for name, tbl in ok.items():
        pq.write_table(tbl, tmp_path / f"{name}.parquet")
        df = read_log(tmp_path / f"{name}.parquet")
        np.testing.assert_allclose(df.position_m, log.position_m, rtol=1e-6 if name == "f32" else 0)
        np.testing.assert_array_equal(df.condition, log.condition)
        np.testing.assert_allclose(df.t, np.arange(N) * 1e-4, atol=1e-12)
    bad = {
        "bool": (base.set_column(i_cond, "condition", pa.array(log.condition > 1)), "boolean"),
        "datetime": (base.set_column(i_pos, "position_m", pa.array(pd.to_datetime(log.t, unit="s"))), "date-time"),
        "list": (base.set_column(i_pos, "position_m", pa.array([[v] for v in log.position_m])), "non-numeric"),
        "intnull": (base.set_column(i_cond, "condition", pa.array([None, *log.condition[1:]], pa.int64())), "NaN"),
        "empty": (base.slice(0, 0), "no data rows"),
    }
    for name, (tbl, needle) in bad.items():
        pq.write_table(tbl, tmp_path / f"{name}.parquet")
        with pytest.raises(DataError) as ei:
            read_log(tmp_path / f"{name}.parquet")
        one_line_error(ei, f"{name}.parquet", needle)
