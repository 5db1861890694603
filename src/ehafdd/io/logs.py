"""Log ingestion: CSV, Parquet and MATLAB readers with validation at the boundary.

A log from a test rig is turned into a :class:`pandas.DataFrame` with the
canonical columns (SI units) that the rest of ehafdd uses:

==============  ==========  ==================================================
column          unit        meaning
==============  ==========  ==================================================
``t``           s           sample time
``omega_cmd``   rad/s       pump (motor) speed command, the model input u
``position_m``  m           actuator position x1 (linear encoder)
``delta_p_pa``  Pa          differential pressure x4 = p_a - p_b
``p_a_pa``      Pa          chamber A pressure (optional, kept when given)
``p_b_pa``      Pa          chamber B pressure (optional, kept when given)
``condition``   --          true condition 1..9 (Table 6-4), optional
==============  ==========  ==================================================

Either ``delta_p_pa`` or both chamber pressures must be present; ``delta_p_pa`` is
then computed as ``p_a_pa - p_b_pa``.

Every problem with the input raises :class:`~ehafdd.errors.DataError` with one line
of the shape ``<file>: column '<canonical>' (source '<name>'): <problem> at row <i>``
where ``i`` is the 0-based data row (header excluded) of the source file.  The
checks, in order (see ``docs/data-formats.md``):

1. the file is readable in its format (empty file, no data rows, ragged or
   undecodable CSV, truncated / corrupt Parquet, MATLAB file without vectors,
   MATLAB v7.3 without h5py);
2. required columns present, no duplicate column names or mappings, known units;
3. numeric values only; no NaN or inf (with ``missing='predict'`` NaN is kept in
   the measurement channels and counted, for per-channel masking);
4. time strictly increasing (no duplicated or backward time stamps);
5. regular sampling (every step within ``jitter_tol`` of the median step) at the
   model's sample time T (median step within ``rate_tol`` of T), unless
   ``resample`` is given, which linearly interpolates onto a uniform grid;
6. physical ranges: pressures within the +-2500 psi sensors (1 % FS margin),
   differential pressure within twice that, speed command within 3000 RPM (5 %
   margin), position span and sample-to-sample jumps within the stroke limit;
   condition labels integers 1..n_modes;
7. long enough for the 12th-order zero-phase Butterworth filter of
   :func:`ehafdd.signals.butter_lowpass` (more samples than its padding).

Stroke limit
------------
The thesis gives no stroke.  The chamber volumes of the filter model are
``V0 +- A x`` (eqs. 5-3/5-4, 6-4), which stay positive only while
``|x| < V0 / A = 1.08e-3 / 1.52e-3 = 0.711 m``; the default stroke limit is that
bound, ``V0 / A``, from the parameter file.  A log whose position spans more, or
jumps by more between two samples, is in the wrong unit (typically mm read as m)
or corrupt.  ``LogLimits(stroke_m=...)`` sets a tighter value for a known rig.
"""

from __future__ import annotations

import csv
import io as _stdio
import math
import os
import re
import tomllib
from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass, field, replace
from typing import IO, Any

import numpy as np
import pandas as pd
from numpy.typing import NDArray

from ..errors import DataError

__all__ = [
    "CANONICAL_COLUMNS",
    "UNITS",
    "PSI_PA",
    "VOLT_RAD_S",
    "LogLimits",
    "LogSchema",
    "parse_columns",
    "load_schema",
    "parse_resample",
    "read_log",
    "iter_log_chunks",
    "iter_csv_follow",
    "detect_format",
    "min_filter_samples",
]

#: Canonical column names, in output order.
CANONICAL_COLUMNS = ("t", "omega_cmd", "position_m", "delta_p_pa", "p_a_pa", "p_b_pa", "condition")
_MEASUREMENT_COLUMNS = ("position_m", "delta_p_pa", "p_a_pa", "p_b_pa")

#: One pound-force per square inch in pascal (exact: 0.45359237 kg * 9.80665 m/s^2 / 0.0254^2 m^2).
PSI_PA = 0.45359237 * 9.80665 / 0.0254**2
#: Motor command scale of the rig: +-10 V = +-3000 RPM (GUIDE section 3), in rad/s per volt.
VOLT_RAD_S = 3000.0 * 2.0 * math.pi / 60.0 / 10.0

_QUANTITY = {
    "t": "time",
    "omega_cmd": "speed",
    "position_m": "length",
    "delta_p_pa": "pressure",
    "p_a_pa": "pressure",
    "p_b_pa": "pressure",
    "condition": "label",
}

#: Accepted units per quantity (case-insensitive) and their factor to SI.
#: ``mpa`` is megapascal (a millipascal is not a hydraulic unit); ``v`` is the motor
#: command voltage on the +-10 V = +-3000 RPM scale.
UNITS: dict[str, dict[str, float]] = {
    "time": {"s": 1.0, "ms": 1e-3, "us": 1e-6, "µs": 1e-6},
    "length": {"m": 1.0, "cm": 1e-2, "mm": 1e-3, "um": 1e-6, "µm": 1e-6, "micron": 1e-6, "in": 0.0254},
    "pressure": {"pa": 1.0, "kpa": 1e3, "mpa": 1e6, "bar": 1e5, "psi": PSI_PA},
    "speed": {
        "rad/s": 1.0,
        "rad_s": 1.0,
        "rads": 1.0,
        "rpm": 2.0 * math.pi / 60.0,
        "v": VOLT_RAD_S,
        "volt": VOLT_RAD_S,
        "volts": VOLT_RAD_S,
    },
    "label": {"": 1.0, "-": 1.0},
}

# Source names recognised without a mapping (lower case, unit suffix stripped).
_ALIASES = {
    "t": ("t", "time", "t_s", "time_s", "timestamp"),
    "omega_cmd": ("omega_cmd", "omega", "omega_cmd_rad_s", "pump_speed", "speed", "motor_cmd", "u"),
    "position_m": ("position_m", "position", "x", "pos"),
    "delta_p_pa": ("delta_p_pa", "delta_p", "dp", "dp_pa"),
    "p_a_pa": ("p_a_pa", "p_a", "pa_pa"),
    "p_b_pa": ("p_b_pa", "p_b", "pb_pa"),
    "condition": ("condition", "cond", "label", "true_condition"),
}
# Unit implied by a canonical name itself.
_DEFAULT_UNIT = {
    "t": "s",
    "omega_cmd": "rad/s",
    "position_m": "m",
    "delta_p_pa": "pa",
    "p_a_pa": "pa",
    "p_b_pa": "pa",
    "condition": "",
}
_HEADER_UNIT = re.compile(r"^\s*(?P<base>.*?)\s*[\[(]\s*(?P<unit>[^\])]*?)\s*[\])]\s*$")


# --------------------------------------------------------------------------- options


@dataclass(frozen=True)
class LogLimits:
    """Physical plausibility limits of a log (checked after unit conversion).

    Parameters
    ----------
    pressure_range_pa : float
        Full scale of each chamber pressure sensor [Pa]; default 2500 psi (Section 4.1).
    pressure_margin : float
        Relative margin on the full scale (default 1 %, the sensors' error band).
    speed_limit_rad_s : float
        Largest plausible speed command [rad/s]; default 3000 RPM (the +-10 V scale) + 5 %.
    stroke_m : float or None
        Stroke limit [m] for the position span and sample-to-sample jumps; None means
        ``V0 / A`` of the parameter file (see the module docstring).
    n_conditions : int
        Condition labels must be integers in ``1..n_conditions``.
    """

    pressure_range_pa: float = 2500.0 * PSI_PA
    pressure_margin: float = 0.01
    speed_limit_rad_s: float = 1.05 * 3000.0 * 2.0 * math.pi / 60.0
    stroke_m: float | None = None
    n_conditions: int = 9


@dataclass(frozen=True)
class LogSchema:
    """Where the canonical columns are in a file and in which units.

    Parameters
    ----------
    columns : mapping of canonical name to source name
        Columns not named here are looked for under their canonical name or a common
        alias (``time``, ``position``, ``p_a`` ...).
    units : mapping of canonical name to unit
        Overrides the unit written in the header (``x_enc [mm]``) or implied by the name.
    delimiter : str or None
        CSV delimiter; None sniffs ``,``, ``;`` or tab from the header line.
    """

    columns: Mapping[str, str] = field(default_factory=dict)
    units: Mapping[str, str] = field(default_factory=dict)
    delimiter: str | None = None


def _check_canonical(name: str, what: str, source: str) -> None:
    if name not in CANONICAL_COLUMNS:
        raise DataError(
            f"{source}: unknown canonical column '{name}' in {what} (known: {', '.join(CANONICAL_COLUMNS)})"
        )


def parse_columns(spec: str, source: str = "--columns") -> dict[str, str]:
    """Parse ``'t=time,position_m=x_enc'`` into a mapping canonical -> source name.

    A source name may carry its unit as ``position_m=x_enc[mm]``; use
    :func:`_split_unit` on the values to separate it (``read_log`` does).
    """
    out: dict[str, str] = {}
    if not spec.strip():
        return out
    for item in spec.split(","):
        if "=" not in item:
            raise DataError(f"{source}: expected CANONICAL=SOURCE, got '{item.strip()}'")
        key, val = (s.strip() for s in item.split("=", 1))
        _check_canonical(key, source, source)
        if not val:
            raise DataError(f"{source}: empty source name for column '{key}'")
        if key in out:
            raise DataError(f"{source}: column '{key}' mapped twice")
        out[key] = val
    return out


def load_schema(path: str | os.PathLike[str]) -> LogSchema:
    """Read a TOML schema file with ``[columns]``, ``[units]`` and optional ``delimiter``.

    Examples
    --------
    A schema for a rig log with an encoder in millimetres and pressures in psi::

        delimiter = ";"
        [columns]
        t = "time"
        position_m = "x_enc"
        p_a_pa = "pA"
        p_b_pa = "pB"
        omega_cmd = "motor_cmd"
        [units]
        position_m = "mm"
        p_a_pa = "psi"
        p_b_pa = "psi"
        omega_cmd = "V"
    """
    src = str(path)
    try:
        with open(path, "rb") as fh:
            data = tomllib.load(fh)
    except FileNotFoundError:
        raise DataError(f"{src}: schema file not found") from None
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise DataError(f"{src}: not a valid TOML schema: {exc}") from None
    unknown = set(data) - {"columns", "units", "delimiter"}
    if unknown:
        raise DataError(f"{src}: unknown key '{sorted(unknown)[0]}' (allowed: columns, units, delimiter)")
    cols = data.get("columns", {})
    units = data.get("units", {})
    for sect, tab in (("columns", cols), ("units", units)):
        if not isinstance(tab, dict):
            raise DataError(f"{src}: [{sect}] must be a table")
        for k, v in tab.items():
            _check_canonical(k, f"[{sect}]", src)
            if not isinstance(v, str):
                raise DataError(f"{src}: {sect}.{k} must be a string, got {v!r}")
    seen: dict[str, str] = {}
    for k, v in cols.items():
        if v in seen:
            raise DataError(f"{src}: columns.{k} and columns.{seen[v]} both map source column '{v}'")
        seen[v] = k
    delim = data.get("delimiter")
    if delim is not None and (not isinstance(delim, str) or len(delim) != 1):
        raise DataError(f"{src}: delimiter must be one character, got {delim!r}")
    return LogSchema(columns=dict(cols), units=dict(units), delimiter=delim)


def _as_schema(columns: Any, units: Mapping[str, str] | None, delimiter: str | None) -> LogSchema:
    if columns is None:
        schema = LogSchema()
    elif isinstance(columns, LogSchema):
        schema = columns
    elif isinstance(columns, Mapping):
        m = {str(k): str(v) for k, v in columns.items()}
        for k in m:
            _check_canonical(k, "columns", "columns")
        schema = LogSchema(columns=m)
    elif isinstance(columns, str | os.PathLike):
        s = str(columns)
        if s.lower().endswith(".toml") or (os.path.isfile(s) and "=" not in s):
            schema = load_schema(s)
        else:
            schema = LogSchema(columns=parse_columns(s))
    else:
        raise DataError(f"columns must be None, a mapping, a 'a=b,...' string or a TOML path, got {columns!r}")
    if units:
        for k in units:
            _check_canonical(k, "units", "units")
        schema = replace(schema, units={**schema.units, **dict(units)})
    if delimiter is not None:
        schema = replace(schema, delimiter=delimiter)
    # Values like 'x_enc[mm]' in a mapping carry a unit.
    cols: dict[str, str] = {}
    un = dict(schema.units)
    for k, v in schema.columns.items():
        base, unit = _split_unit(v)
        cols[k] = v
        if unit is not None and k not in un:
            un[k] = unit
    seen: dict[str, str] = {}
    for k, v in cols.items():
        if v in seen:
            raise DataError(f"columns: '{k}' and '{seen[v]}' both map source column '{v}'")
        seen[v] = k
    return replace(schema, columns=cols, units=un)


def parse_resample(spec: Any) -> float | None:
    """Target sample rate [Hz] from ``None``, a number of Hz or a string like ``'10khz'``."""
    if spec is None or spec is False:
        return None
    if isinstance(spec, int | float):
        hz = float(spec)
    else:
        s = str(spec).strip().lower().replace(" ", "")
        m = re.fullmatch(r"([0-9.eE+-]+)(hz|khz|mhz)?", s)
        if not m:
            raise DataError(f"--resample: expected a rate like '10khz' or '10000', got {spec!r}")
        try:
            hz = float(m.group(1)) * {"hz": 1.0, "khz": 1e3, "mhz": 1e6, None: 1.0}[m.group(2)]
        except ValueError:
            raise DataError(f"--resample: expected a rate like '10khz' or '10000', got {spec!r}") from None
    if not (math.isfinite(hz) and hz > 0):
        raise DataError(f"--resample: rate must be a positive number of Hz, got {spec!r}")
    return hz


def min_filter_samples(order: int = 12, fs_hz: float = 1e4) -> int:
    """Fewest samples the zero-phase Butterworth of :func:`ehafdd.signals.butter_lowpass` accepts.

    ``sosfiltfilt`` needs more samples than its padding ``lowpass_padlen(sos)``; the
    padding depends only on the order (the number of sections), not on the cut-off.
    """
    from ..signals import butter_sos, lowpass_padlen

    return lowpass_padlen(butter_sos(fs_hz / 10.0, fs_hz, order)) + 1


# --------------------------------------------------------------------------- helpers


def _split_unit(name: str) -> tuple[str, str | None]:
    m = _HEADER_UNIT.match(name)
    if m:
        return m.group("base"), m.group("unit")
    return name.strip(), None


def _norm(name: str) -> str:
    return re.sub(r"[\s\-]+", "_", name.strip().lower())


def _unit_factor(canon: str, unit: str, source: str) -> float:
    qty = _QUANTITY[canon]
    table = UNITS[qty]
    u = unit.strip().lower().replace(" ", "")
    u = {"rad/sec": "rad/s", "1/s": "rad/s", "mbar": "x"}.get(u, u)
    if u not in table:
        allowed = ", ".join(k for k in table if k) or "none"
        raise DataError(f"{source}: column '{canon}': unknown {qty} unit '{unit}' (allowed: {allowed})")
    return table[u]


def _fmt_row(i: int) -> str:
    return f"row {i}"


def detect_format(path: str | os.PathLike[str]) -> str:
    """``'csv'``, ``'parquet'`` or ``'mat'`` from the extension, else from the file's magic bytes."""
    p = str(path).lower()
    for ext, fmt in (
        (".parquet", "parquet"),
        (".pq", "parquet"),
        (".mat", "mat"),
        (".csv", "csv"),
        (".tsv", "csv"),
        (".txt", "csv"),
    ):
        if p.endswith(ext):
            return fmt
    try:
        with open(path, "rb") as fh:
            head = fh.read(128)
    except OSError:
        return "csv"
    if head[:4] == b"PAR1":
        return "parquet"
    if head[:6] == b"MATLAB" or head[:8] == b"\x89HDF\r\n\x1a\n":
        return "mat"
    return "csv"


# --------------------------------------------------------------------------- raw readers
# Each yields (raw DataFrame chunk with source column names, row offset of the chunk).


@dataclass
class _Source:
    name: str  # for messages
    headers: list[str]  # source column names as in the file
    chunks: Callable[[list[str]], Iterator[pd.DataFrame]]  # raw chunks of the wanted columns
    lengths: dict[str, int] | None = None  # per-column lengths where they can differ (MAT)


def _open_text(path: Any, name: str) -> IO[str]:
    if hasattr(path, "read"):
        return path  # type: ignore[no-any-return]
    try:
        return open(path, encoding="utf-8-sig", newline="")
    except FileNotFoundError:
        raise DataError(f"{name}: file not found") from None
    except IsADirectoryError:
        raise DataError(f"{name}: is a directory, not a log file") from None
    except OSError as exc:
        raise DataError(f"{name}: cannot open: {exc.strerror}") from None


def _read_header(fh: IO[str], name: str, delimiter: str | None) -> tuple[list[str], str, int]:
    """Skip leading '#' comment lines and parse the header; return (names, delimiter, n_skipped)."""
    skipped = 0
    try:
        while True:
            line = fh.readline()
            if line == "":
                if skipped == 0:
                    raise DataError(f"{name}: file is empty")
                raise DataError(f"{name}: no header line (only comments)")
            if line.lstrip().startswith("#") or not line.strip():
                skipped += 1
                continue
            break
    except UnicodeDecodeError as exc:
        raise DataError(f"{name}: not a UTF-8 text (CSV) file: cannot decode byte {exc.start}") from None
    if "\x00" in line:
        raise DataError(f"{name}: not a text (CSV) file: NUL byte in the header line")
    if delimiter is None:
        counts = {d: line.count(d) for d in (",", ";", "\t")}
        delimiter = max(counts, key=lambda d: counts[d]) if max(counts.values()) > 0 else ","
    names = next(csv.reader([line.rstrip("\r\n")], delimiter=delimiter))
    names = [n.strip() for n in names]
    if names:
        names[0] = names[0].lstrip("\ufeff")  # byte-order mark of a stream (files are opened as utf-8-sig)
    if any(n == "" for n in names):
        raise DataError(f"{name}: empty column name at header position {names.index('')}")
    return names, delimiter, skipped


def _csv_source(path: Any, name: str, schema: LogSchema, chunk_rows: int) -> tuple[_Source, IO[str]]:
    fh = _open_text(path, name)
    try:
        names, delim, skipped = _read_header(fh, name, schema.delimiter)
    except BaseException:
        if not hasattr(path, "read"):
            fh.close()
        raise

    def gen(wanted: list[str]) -> Iterator[pd.DataFrame]:
        try:
            reader = pd.read_csv(
                fh,
                sep=delim,
                header=None,
                names=names,
                chunksize=chunk_rows,
                skip_blank_lines=True,
                comment=None,
                engine="c",
                low_memory=False,
                on_bad_lines="error",
                skipinitialspace=True,
            )
            yield from reader
        except pd.errors.EmptyDataError:
            return
        except pd.errors.ParserError as exc:
            msg = str(exc).strip().splitlines()[-1]
            m = re.search(r"Expected (\d+) fields in line (\d+), saw (\d+)", msg)
            if m:
                line = int(m.group(2)) + 1 + skipped
                raise DataError(
                    f"{name}: malformed CSV: line {line} has {m.group(3)} fields, the header has {m.group(1)}"
                ) from None
            raise DataError(f"{name}: malformed CSV: {msg}") from None
        except UnicodeDecodeError as exc:
            raise DataError(f"{name}: not a UTF-8 text (CSV) file: cannot decode byte {exc.start}") from None
        except (ValueError, OverflowError) as exc:
            raise DataError(f"{name}: malformed CSV: {str(exc).strip().splitlines()[0]}") from None

    return _Source(name=name, headers=names, chunks=gen), fh


def _parquet_source(path: Any, name: str, chunk_rows: int) -> _Source:
    import pyarrow as pa
    import pyarrow.parquet as pq

    try:
        # pre_buffer=False: with Arrow's default pre-buffering, iter_batches keeps the buffered
        # ranges of every row group read so far (memory grows with the file: ~0.6 GB per hour of 10 kHz data)
        pf = pq.ParquetFile(path, page_checksum_verification=True, pre_buffer=False)
        names = list(pf.schema_arrow.names)
    except FileNotFoundError:
        raise DataError(f"{name}: file not found") from None
    except (pa.ArrowException, OSError, ValueError, IndexError, KeyError, TypeError) as exc:
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise DataError(f"{name}: not a valid Parquet file (truncated or corrupt): {first}") from None

    def gen(wanted: list[str]) -> Iterator[pd.DataFrame]:
        row0 = 0
        try:
            for batch in pf.iter_batches(batch_size=chunk_rows, columns=wanted, use_threads=False):
                df = batch.to_pandas()
                row0 += len(df)
                yield df
        except (pa.ArrowException, OSError, ValueError, IndexError, KeyError, TypeError) as exc:
            first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
            raise DataError(f"{name}: corrupt Parquet data after row {row0} (truncated file?): {first}") from None
        finally:
            pf.close()

    return _Source(name=name, headers=names, chunks=gen)


def _mat_vectors(data: Mapping[str, Any], name: str) -> dict[str, NDArray[Any]]:
    """Named 1-D numeric vectors of a loaded MAT file (top level, or fields of one struct)."""
    top = {k: v for k, v in data.items() if not k.startswith("__")}
    vecs: dict[str, NDArray[Any]] = {}
    structs = {k: v for k, v in top.items() if isinstance(v, dict)}
    arrays = {k: v for k, v in top.items() if not isinstance(v, dict)}
    if not any(_is_vector(v) for v in arrays.values()) and len(structs) == 1:
        ((sname, s),) = structs.items()
        arrays = dict(s)
    for k, v in arrays.items():
        a = np.asarray(v)
        if _is_vector(a):
            vecs[k] = a.reshape(-1)
        elif a.dtype.kind in "biuf" and a.ndim == 2 and min(a.shape) > 1:
            raise DataError(
                f"{name}: variable '{k}' is a {a.shape[0]}x{a.shape[1]} matrix; store one vector per signal "
                "(or a struct of vectors)"
            )
    if not vecs:
        raise DataError(f"{name}: no numeric vectors found in the MAT file (MATLAB tables are not readable)")
    return vecs


def _is_vector(v: Any) -> bool:
    a = np.asarray(v) if not isinstance(v, dict) else None
    return a is not None and a.dtype.kind in "biuf" and a.ndim in (1, 2) and (a.ndim == 1 or min(a.shape) == 1)


def _load_mat(path: Any, name: str) -> dict[str, NDArray[Any]]:
    import scipy.io

    try:
        with open(path, "rb") as fh:
            head = fh.read(128)
    except FileNotFoundError:
        raise DataError(f"{name}: file not found") from None
    except OSError as exc:
        raise DataError(f"{name}: cannot open: {exc.strerror}") from None
    if len(head) == 0:
        raise DataError(f"{name}: file is empty")
    is_v73 = len(head) >= 128 and head[124:126] in (b"\x00\x02", b"\x02\x00")
    if is_v73 or head[:8] == b"\x89HDF\r\n\x1a\n":
        return _load_mat_h5(path, name)
    try:
        data = scipy.io.loadmat(path, simplify_cells=True)
    except NotImplementedError:
        return _load_mat_h5(path, name)
    except Exception as exc:  # scipy raises ValueError, TypeError, MatReadError, OSError... on corrupt files
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise DataError(f"{name}: not a readable MATLAB file (truncated or corrupt): {first}") from None
    return _mat_vectors(data, name)


def _load_mat_h5(path: Any, name: str) -> dict[str, NDArray[Any]]:
    try:
        import h5py
    except ImportError:
        raise DataError(
            f"{name}: MATLAB v7.3 (HDF5) file; install h5py to read it or save with -v7 in MATLAB"
        ) from None

    def is_char(obj: Any) -> bool:
        cls = obj.attrs.get("MATLAB_class", b"")
        return (cls.decode() if isinstance(cls, bytes) else str(cls)) in ("char", "cell", "function_handle")

    try:
        with h5py.File(path, "r") as f:
            data: dict[str, Any] = {}
            for k, obj in f.items():
                if k.startswith("#"):
                    continue
                if isinstance(obj, h5py.Dataset):
                    if not is_char(obj):
                        data[k] = np.asarray(obj[()])
                elif isinstance(obj, h5py.Group):
                    data[k] = {
                        kk: np.asarray(vv[()])
                        for kk, vv in obj.items()
                        if isinstance(vv, h5py.Dataset) and not is_char(vv)
                    }
    except Exception as exc:  # the HDF5 library raises OSError, RuntimeError, KeyError... on corrupt files
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise DataError(f"{name}: not a readable MATLAB v7.3 (HDF5) file (truncated or corrupt): {first}") from None
    return _mat_vectors(data, name)


def _mat_source(path: Any, name: str, chunk_rows: int) -> _Source:
    vecs = _load_mat(path, name)
    names = list(vecs)

    def gen(wanted: list[str]) -> Iterator[pd.DataFrame]:
        n = len(vecs[wanted[0]])
        for i in range(0, n, chunk_rows):
            yield pd.DataFrame({k: vecs[k][i : i + chunk_rows] for k in wanted}, copy=False)

    return _Source(name=name, headers=names, chunks=gen, lengths={k: len(v) for k, v in vecs.items()})


# --------------------------------------------------------------------------- mapping


@dataclass(frozen=True)
class _Mapping:
    source_of: dict[str, str]  # canonical -> source header
    factor: dict[str, float]  # canonical -> SI factor


def _resolve(headers: list[str], schema: LogSchema, name: str) -> _Mapping:
    # Duplicate names in the file.
    seen: dict[str, int] = {}
    for i, h in enumerate(headers):
        if h in seen:
            raise DataError(f"{name}: duplicate column '{h}' (header positions {seen[h]} and {i})")
        seen[h] = i
    by_full = {h: h for h in headers}
    by_base: dict[str, list[str]] = {}
    for h in headers:
        base, _ = _split_unit(h)
        by_base.setdefault(_norm(base), []).append(h)
    src_of: dict[str, str] = {}
    for canon, want in schema.columns.items():
        if want in by_full:
            src_of[canon] = want
            continue
        base, _ = _split_unit(want)
        hits = by_base.get(_norm(base), [])
        if len(hits) == 1:
            src_of[canon] = hits[0]
        elif len(hits) > 1:
            raise DataError(f"{name}: column '{canon}': source '{want}' matches several columns {hits}")
        else:
            raise DataError(
                f"{name}: column '{canon}': mapped source column '{want}' not in the file "
                f"(columns: {', '.join(headers[:12])}{' ...' if len(headers) > 12 else ''})"
            )
    for canon in CANONICAL_COLUMNS:
        if canon in src_of:
            continue
        cands: list[str] = []
        for alias in _ALIASES[canon]:
            cands += [h for h in by_base.get(alias, []) if h not in cands]
        cands = [h for h in cands if h not in src_of.values()]
        if len(cands) > 1:
            raise DataError(f"{name}: column '{canon}': several candidate columns {cands}; choose one with --columns")
        if cands:
            src_of[canon] = cands[0]
    used: dict[str, str] = {}
    for canon, h in src_of.items():
        if h in used:
            raise DataError(f"{name}: source column '{h}' mapped to both '{used[h]}' and '{canon}'")
        used[h] = canon
    missing = [c for c in ("t", "omega_cmd", "position_m") if c not in src_of]
    if "delta_p_pa" not in src_of:
        pa, pb = "p_a_pa" in src_of, "p_b_pa" in src_of
        if not (pa and pb):
            missing.append("delta_p_pa" if not (pa or pb) else ("p_b_pa" if pa else "p_a_pa"))
    if missing:
        raise DataError(
            f"{name}: missing column '{missing[0]}'"
            + (f" (and {', '.join(missing[1:])})" if len(missing) > 1 else "")
            + f"; columns in the file: {', '.join(headers[:12])}{' ...' if len(headers) > 12 else ''}"
            + " (map them with --columns canonical=source)"
        )
    factor: dict[str, float] = {}
    for canon, h in src_of.items():
        _, hdr_unit = _split_unit(h)
        explicit = schema.units.get(canon)
        if explicit is not None and hdr_unit is not None and explicit.strip().lower() != hdr_unit.strip().lower():
            f1 = _unit_factor(canon, explicit, name)
            f2 = _unit_factor(canon, hdr_unit, name)
            if f1 != f2:
                raise DataError(
                    f"{name}: column '{canon}' (source '{h}'): unit given as '{explicit}' but the header says "
                    f"'{hdr_unit}'"
                )
        unit = explicit if explicit is not None else hdr_unit
        if unit is None:
            unit = _DEFAULT_UNIT[canon]
        factor[canon] = _unit_factor(canon, unit, name)
    return _Mapping(source_of=src_of, factor=factor)


# --------------------------------------------------------------------------- validation


@dataclass
class _StreamState:
    """What the validator carries from one chunk to the next."""

    rows: int = 0  # source rows seen so far
    last_t: float | None = None
    last_x: float | None = None
    dt_ref: float | None = None
    x_min: float = math.inf
    x_max: float = -math.inf
    missing: dict[str, int] = field(default_factory=dict)
    epoch_ns: int | None = None  # first time stamp of a date-time 't' column [ns since 1970]
    # resampling: grid t0 + k / fs, next k, last source sample kept for interpolation
    rs_t0: float | None = None
    rs_k0: int = 0
    rs_tail: pd.DataFrame | None = None
    out_rows: int = 0


class _Validator:
    def __init__(
        self,
        name: str,
        mapping: _Mapping,
        *,
        missing: str,
        sample_time_s: float,
        rate_tol: float,
        jitter_tol: float,
        limits: LogLimits,
        stroke_m: float,
        resample_hz: float | None,
    ):
        self.name = name
        self.map = mapping
        self.missing = missing
        self.T = sample_time_s
        self.rate_tol = rate_tol
        self.jitter_tol = jitter_tol
        self.limits = limits
        self.stroke = stroke_m
        self.resample_hz = resample_hz
        self.st = _StreamState()

    def col(self, canon: str) -> str:
        return f"column '{canon}' (source '{self.map.source_of[canon]}')"

    def fail(self, canon: str | None, msg: str) -> DataError:
        where = f"{self.col(canon)}: " if canon else ""
        return DataError(f"{self.name}: {where}{msg}")

    # -- numeric conversion
    def _numeric(self, raw: pd.DataFrame, canon: str, row0: int) -> NDArray[np.float64]:
        s = raw[self.map.source_of[canon]]
        if canon == "t":
            secs = self._datetime_seconds(s, row0)
            if secs is not None:
                return secs
        if pd.api.types.is_bool_dtype(s.dtype):
            raise self.fail(canon, f"boolean values, expected numbers, at {_fmt_row(row0)}")
        if isinstance(s.dtype, pd.DatetimeTZDtype) or pd.api.types.is_datetime64_any_dtype(s.dtype):
            raise self.fail(canon, f"date-time values, expected numbers, at {_fmt_row(row0)}")
        if pd.api.types.is_timedelta64_dtype(s.dtype):
            if canon != "t":
                raise self.fail(canon, f"time-span values, expected numbers, at {_fmt_row(row0)}")
            secs = s.to_numpy(dtype="timedelta64[ns]").astype("int64").astype(float) / 1e9
            secs[s.isna().to_numpy()] = np.nan
            return secs
        if pd.api.types.is_numeric_dtype(s.dtype):
            a = s.to_numpy(dtype=float, na_value=np.nan)
        else:
            num = pd.to_numeric(s, errors="coerce")
            bad = num.isna() & s.notna()
            if bad.any():
                i = int(np.argmax(bad.to_numpy()))
                val = str(s.iloc[i])
                val = val if len(val) <= 20 else val[:20] + "..."
                raise self.fail(canon, f"non-numeric value {val!r} at {_fmt_row(row0 + i)}")
            a = num.to_numpy(dtype=float, na_value=np.nan)
        return a * self.map.factor[canon]

    def _datetime_seconds(self, s: pd.Series, row0: int) -> NDArray[np.float64] | None:
        """Seconds since the stream's first time stamp if ``t`` holds date-times, else None."""
        if pd.api.types.is_numeric_dtype(s.dtype) or pd.api.types.is_bool_dtype(s.dtype):
            return None
        if isinstance(s.dtype, pd.DatetimeTZDtype) or pd.api.types.is_datetime64_any_dtype(s.dtype):
            ts = pd.to_datetime(s, utc=True)
        else:
            first = s.dropna()
            if first.empty or pd.notna(pd.to_numeric(first.iloc[:1], errors="coerce")).all():
                return None
            try:
                ts = pd.to_datetime(s, utc=True, format="ISO8601", errors="coerce")
            except (ValueError, TypeError, OverflowError):
                return None
            if ts.isna().all():
                return None
            bad = ts.isna() & s.notna()
            if bad.any():
                i = int(np.argmax(bad.to_numpy()))
                raise self.fail("t", f"not an ISO 8601 date-time: {str(s.iloc[i])[:30]!r} at {_fmt_row(row0 + i)}")
        isnat = ts.isna().to_numpy()
        ns = ts.to_numpy(dtype="datetime64[ns]").astype("int64")
        if self.st.epoch_ns is None:
            ok = np.flatnonzero(~isnat)
            if ok.size == 0:
                return np.full(len(s), np.nan)
            self.st.epoch_ns = int(ns[ok[0]])
        out = (ns - np.int64(self.st.epoch_ns)).astype(float) / 1e9  # exact integer difference first
        out[isnat] = np.nan
        return out

    @staticmethod
    def _count(mask: NDArray[np.bool_], row0: int) -> str:
        k = int(mask.sum())
        return "" if k == 1 else f" ({k} in rows {row0}..{row0 + len(mask) - 1})"

    def _finite(self, a: NDArray[np.float64], canon: str, row0: int) -> None:
        fin = np.isfinite(a)
        if fin.all():
            return
        nan = np.isnan(a)
        inf = ~fin & ~nan
        if inf.any():
            i = int(np.argmax(inf))
            raise self.fail(canon, f"infinite value at {_fmt_row(row0 + i)}{self._count(inf, row0)}")
        if self.missing == "predict" and canon in _MEASUREMENT_COLUMNS:
            self.st.missing[canon] = self.st.missing.get(canon, 0) + int(nan.sum())
            return
        i = int(np.argmax(nan))
        hint = "; use missing='predict' (--missing predict) to mask them" if canon in _MEASUREMENT_COLUMNS else ""
        raise self.fail(canon, f"NaN / empty value at {_fmt_row(row0 + i)}{self._count(nan, row0)}{hint}")

    def process(self, raw: pd.DataFrame) -> pd.DataFrame:
        st = self.st
        row0 = st.rows
        n = len(raw)
        out: dict[str, NDArray[Any]] = {}
        for canon in CANONICAL_COLUMNS:
            if canon in self.map.source_of:
                a = self._numeric(raw, canon, row0)
                self._finite(a, canon, row0)
                out[canon] = a
        if "delta_p_pa" not in out:
            out["delta_p_pa"] = out["p_a_pa"] - out["p_b_pa"]
        self._check_time(out["t"], row0)
        self._check_ranges(out, row0)
        if "condition" in out:
            c = out["condition"]
            bad = (c != np.round(c)) | (c < 1) | (c > self.limits.n_conditions)
            if bad.any():
                i = int(np.argmax(bad))
                raise self.fail(
                    "condition",
                    f"label {c[i]:g} is not an integer 1..{self.limits.n_conditions} at {_fmt_row(row0 + i)}",
                )
            out["condition"] = c.astype(np.int64)
        st.rows += n
        cols = [c for c in CANONICAL_COLUMNS if c in out]
        df = pd.DataFrame({c: out[c] for c in cols})
        if self.resample_hz is not None:
            df = self._resample(df)
        st.out_rows += len(df)
        return df

    def _check_time(self, t: NDArray[np.float64], row0: int) -> None:
        st = self.st
        if len(t) == 0:
            return
        full = t if st.last_t is None else np.concatenate(([st.last_t], t))
        off = row0 if st.last_t is None else row0 - 1  # row of full[0]
        d = np.diff(full)
        if d.size:
            nonpos = d <= 0
            if nonpos.any():
                i = int(np.argmax(nonpos))
                what = "duplicated time stamp" if d[i] == 0 else "time goes backwards"
                raise self.fail("t", f"{what} ({full[i]:.9g} s then {full[i + 1]:.9g} s) at {_fmt_row(off + i + 1)}")
        st.last_t = float(t[-1])
        if self.resample_hz is not None or d.size == 0:
            return
        if st.dt_ref is None:
            st.dt_ref = float(np.median(d))
            rate = 1.0 / st.dt_ref
            if abs(st.dt_ref - self.T) > self.rate_tol * self.T:
                raise self.fail(
                    "t",
                    f"sample rate {rate:.6g} Hz (median step {st.dt_ref:.6g} s) is far from the model's "
                    f"{1 / self.T:.6g} Hz (T = {self.T:g} s); resample with --resample {1 / self.T:g}"
                    + self._time_unit_hint(st.dt_ref),
                )
        dev = np.abs(d - st.dt_ref) > self.jitter_tol * st.dt_ref
        if dev.any():
            i = int(np.argmax(dev))
            raise self.fail(
                "t",
                f"irregular sampling: step {d[i]:.6g} s vs median {st.dt_ref:.6g} s at {_fmt_row(off + i + 1)}; "
                f"resample with --resample {1 / self.T:g}",
            )

    def _time_unit_hint(self, dt: float) -> str:
        for unit, f in (("ms", 1e-3), ("us", 1e-6)):
            if abs(dt * f - self.T) <= self.rate_tol * self.T:
                return f" (or is t in {unit}? then give --units t={unit})"
        return ""

    def _check_ranges(self, out: Mapping[str, NDArray[np.float64]], row0: int) -> None:
        lim = self.limits
        pmax = lim.pressure_range_pa * (1 + lim.pressure_margin)
        checks = [("p_a_pa", pmax, "the +-2500 psi sensor range"), ("p_b_pa", pmax, "the +-2500 psi sensor range")]
        if "delta_p_pa" in self.map.source_of:
            checks.append(("delta_p_pa", 2 * pmax, "twice the +-2500 psi sensor range"))
        checks.append(("omega_cmd", lim.speed_limit_rad_s, f"{lim.speed_limit_rad_s:.4g} rad/s (3000 RPM + 5 %)"))
        for canon, bound, what in checks:
            if canon not in out:
                continue
            a = out[canon]
            with np.errstate(invalid="ignore"):
                bad = np.abs(a) > bound
            if bad.any():
                i = int(np.argmax(bad))
                unit = "Pa" if canon != "omega_cmd" else "rad/s"
                raise self.fail(canon, f"value {a[i]:.6g} {unit} outside {what} (wrong unit?) at {_fmt_row(row0 + i)}")
        x = out["position_m"]
        st = self.st
        full = x if st.last_x is None else np.concatenate(([st.last_x], x))
        off = row0 if st.last_x is None else row0 - 1
        if full.size > 1:
            # jumps between consecutive valid samples (NaNs are skipped)
            ok = np.flatnonzero(~np.isnan(full))
            if ok.size > 1:
                jumps = np.abs(np.diff(full[ok]))
                bad = jumps > self.stroke
                if bad.any():
                    j = int(np.argmax(bad))
                    raise self.fail(
                        "position_m",
                        f"position jumps by {jumps[j]:.6g} m, more than the {self.stroke:.4g} m stroke limit "
                        f"(wrong unit?), at {_fmt_row(off + int(ok[j + 1]))}",
                    )
        valid = ~np.isnan(x)
        if valid.any():
            run_max = np.maximum.accumulate(np.where(valid, x, -np.inf))
            run_min = np.minimum.accumulate(np.where(valid, x, np.inf))
            run_max = np.maximum(run_max, st.x_max)
            run_min = np.minimum(run_min, st.x_min)
            with np.errstate(invalid="ignore"):
                over = (run_max - run_min) > self.stroke
            if over.any():
                i = int(np.argmax(over))
                raise self.fail(
                    "position_m",
                    f"position spans {run_max[i] - run_min[i]:.6g} m, more than the {self.stroke:.4g} m stroke "
                    f"limit (wrong unit?), at {_fmt_row(row0 + i)}",
                )
            st.x_max, st.x_min = float(run_max[-1]), float(run_min[-1])
            st.last_x = float(x[np.flatnonzero(valid)[-1]])

    def _resample(self, df: pd.DataFrame) -> pd.DataFrame:
        """Linear interpolation onto ``t0 + k / fs`` (labels: previous sample), carried across chunks."""
        st = self.st
        step = 1.0 / float(self.resample_hz)  # type: ignore[arg-type]
        if st.rs_tail is not None:
            df = pd.concat([st.rs_tail, df], ignore_index=True)
        if len(df) == 0:
            return df
        t = df["t"].to_numpy()
        if st.rs_t0 is None:
            st.rs_t0 = float(t[0])
        t0, k0 = st.rs_t0, st.rs_k0
        # grid points t0 + k*step with k >= k0 and t <= t[-1]
        k1 = int(math.floor((t[-1] - t0) / step + 1e-9))
        ks = np.arange(k0, k1 + 1)
        tg = t0 + ks * step
        tg = tg[tg <= t[-1] + 1e-12 * max(1.0, abs(t[-1]))]
        res: dict[str, NDArray[Any]] = {"t": tg}
        for c in df.columns:
            if c == "t":
                continue
            y = df[c].to_numpy()
            if c == "condition":
                idx = np.clip(np.searchsorted(t, tg, side="right") - 1, 0, len(t) - 1)
                res[c] = y[idx]
            else:
                res[c] = _interp_nan(tg, t, y.astype(float))
        st.rs_k0 = k0 + len(tg)
        st.rs_tail = df.iloc[[-1]].reset_index(drop=True)
        return pd.DataFrame(res)[list(df.columns)]

    def finish(self, min_samples: int) -> None:
        st = self.st
        if st.rows == 0:
            raise DataError(f"{self.name}: no data rows")
        if min_samples and st.out_rows < min_samples:
            raise DataError(
                f"{self.name}: column 't': signal too short for the 12th-order zero-phase Butterworth filter: "
                f"{st.out_rows} samples, need at least {min_samples}"
            )


def _interp_nan(tg: NDArray[np.float64], t: NDArray[np.float64], y: NDArray[np.float64]) -> NDArray[np.float64]:
    """``np.interp`` that yields NaN wherever a neighbouring source sample is NaN."""
    out = np.interp(tg, t, np.nan_to_num(y))
    if np.isnan(y).any():
        i = np.clip(np.searchsorted(t, tg, side="right") - 1, 0, len(t) - 1)
        j = np.clip(i + 1, 0, len(t) - 1)
        exact = t[i] == tg
        bad = np.isnan(y[i]) | (np.isnan(y[j]) & ~exact)
        out[bad] = np.nan
    return out


@dataclass(frozen=True)
class _Options:
    schema: LogSchema
    missing: str
    T: float
    rate_tol: float
    jitter_tol: float
    limits: LogLimits
    stroke: float
    resample_hz: float | None
    min_samples: int

    @staticmethod
    def make(
        columns: Any,
        units: Mapping[str, str] | None,
        delimiter: str | None,
        resample: Any,
        missing: str,
        sample_time_s: float | None,
        rate_tol: float,
        jitter_tol: float,
        limits: LogLimits | None,
        min_samples: int | None,
        params: Any,
    ) -> _Options:
        if missing not in ("error", "predict"):
            raise DataError(f"missing must be 'error' or 'predict', got {missing!r}")
        schema = _as_schema(columns, units, delimiter)
        if params is None:
            from ..params import default_params

            params = default_params()
        act = params.actuator
        T = float(act.sample_time if sample_time_s is None else sample_time_s)
        if not (math.isfinite(T) and T > 0):
            raise DataError(f"sample_time_s must be a positive number, got {sample_time_s!r}")
        lim = limits or LogLimits(n_conditions=params.n_modes)
        stroke = lim.stroke_m if lim.stroke_m is not None else act.chamber_volume / act.piston_area
        hz = parse_resample(resample)
        if min_samples is None:
            min_samples = min_filter_samples(12, 1.0 / T)
        return _Options(schema, missing, T, rate_tol, jitter_tol, lim, float(stroke), hz, int(min_samples))

    def validator(self, name: str, mapping: _Mapping) -> _Validator:
        return _Validator(
            name,
            mapping,
            missing=self.missing,
            sample_time_s=self.T,
            rate_tol=self.rate_tol,
            jitter_tol=self.jitter_tol,
            limits=self.limits,
            stroke_m=self.stroke,
            resample_hz=self.resample_hz,
        )


# --------------------------------------------------------------------------- public API


def _display_name(path: Any) -> str:
    if hasattr(path, "read"):
        return getattr(path, "name", "<stream>") if isinstance(getattr(path, "name", None), str) else "<stream>"
    return str(path)


def iter_log_chunks(
    path: str | os.PathLike[str] | IO[str],
    chunk_rows: int = 100_000,
    columns: Any = None,
    units: Mapping[str, str] | None = None,
    *,
    fmt: str | None = None,
    resample: Any = None,
    missing: str = "error",
    sample_time_s: float | None = None,
    rate_tol: float = 0.01,
    jitter_tol: float = 0.05,
    limits: LogLimits | None = None,
    min_samples: int | None = None,
    delimiter: str | None = None,
    params: Any = None,
    info: dict[str, Any] | None = None,
) -> Iterator[pd.DataFrame]:
    """Validated chunks of a log, for streaming in bounded memory.

    Validation state (last time stamp, sampling step, position span, resampling
    phase) is carried across chunks, so the concatenation of the chunks equals
    :func:`read_log` of the same file and a bad row is reported with its row in the
    whole file.  Parameters are those of :func:`read_log`, plus:

    Parameters
    ----------
    path : path-like or text stream
        A text stream (e.g. ``sys.stdin``) is read as CSV.
    chunk_rows : int
        Source rows per chunk (the last chunk may be shorter; with ``resample`` the
        number of output rows differs).
    info : dict, optional
        Filled with ``missing`` (NaN count per column), ``rows`` (source rows) and
        ``format`` as the iteration proceeds.

    Yields
    ------
    pandas.DataFrame
        Canonical columns, SI units, validated.

    Raises
    ------
    DataError
        At the first bad row (already yielded chunks stay valid).  The
        too-short-signal check runs at the end of the iteration.
    """
    if chunk_rows < 1:
        raise DataError(f"chunk_rows must be >= 1, got {chunk_rows}")
    name = _display_name(path)
    opts = _Options.make(
        columns, units, delimiter, resample, missing, sample_time_s, rate_tol, jitter_tol, limits, min_samples, params
    )
    schema = opts.schema
    fmt = fmt or ("csv" if hasattr(path, "read") else detect_format(path))  # type: ignore[arg-type]
    fh: IO[str] | None = None
    if fmt == "csv":
        src, fh = _csv_source(path, name, schema, chunk_rows)
    elif fmt == "parquet":
        src = _parquet_source(path, name, chunk_rows)
    elif fmt == "mat":
        src = _mat_source(path, name, chunk_rows)
    else:
        raise DataError(f"{name}: unknown format '{fmt}' (csv, parquet or mat)")
    try:
        mapping = _resolve(src.headers, schema, name)
        if src.lengths:
            sel = {c: src.lengths[h] for c, h in mapping.source_of.items()}
            nt = sel["t"]
            for c, n in sel.items():
                if n != nt:
                    raise DataError(
                        f"{name}: column '{c}' (source '{mapping.source_of[c]}') has {n} samples but 't' has {nt}"
                    )
        val = opts.validator(name, mapping)
        if info is not None:
            info.update(
                format=fmt,
                source=name,
                missing=val.st.missing,
                columns=dict(mapping.source_of),
                ignored_columns=[h for h in src.headers if h not in mapping.source_of.values()],
            )
        wanted = [mapping.source_of[c] for c in CANONICAL_COLUMNS if c in mapping.source_of]
        for raw in src.chunks(wanted):
            if len(raw) == 0:
                continue
            df = val.process(raw)
            if info is not None:
                info["rows"] = val.st.rows
            if len(df):
                yield df
        val.finish(opts.min_samples)
    finally:
        if fh is not None and not hasattr(path, "read"):
            fh.close()


def read_log(
    path: str | os.PathLike[str] | IO[str],
    columns: Any = None,
    units: Mapping[str, str] | None = None,
    resample: Any = None,
    missing: str = "error",
    *,
    fmt: str | None = None,
    sample_time_s: float | None = None,
    rate_tol: float = 0.01,
    jitter_tol: float = 0.05,
    limits: LogLimits | None = None,
    min_samples: int | None = None,
    delimiter: str | None = None,
    params: Any = None,
    chunk_rows: int = 1_000_000,
) -> pd.DataFrame:
    """Read and validate a rig log (CSV, Parquet or MAT) into canonical columns.

    Parameters
    ----------
    path : path-like or text stream
        ``.csv`` / ``.tsv`` / ``.txt``, ``.parquet`` / ``.pq`` or ``.mat`` (v5/v7 via
        scipy, v7.3 via h5py); other extensions are recognised by their magic bytes.
    columns : None, mapping, str or path
        Where the canonical columns are: a mapping ``{'position_m': 'x_enc', ...}``,
        the CLI form ``'t=time,position_m=x_enc[mm]'`` or a TOML schema path (see
        :func:`load_schema`).  Unmapped columns are found by canonical name or alias.
    units : mapping, optional
        Unit per canonical column (``{'position_m': 'mm', 'p_a_pa': 'psi'}``); otherwise
        the header's ``name [unit]`` or the unit implied by the canonical name.
        Accepted: :data:`UNITS` (s, ms, us; m, cm, mm, um; Pa, kPa, MPa, bar, psi;
        rad/s, RPM, V on the +-10 V = +-3000 RPM scale).
    resample : None, float or str
        Linearly interpolate onto a uniform grid at this rate (``'10khz'``), starting
        at the first time stamp; condition labels take the previous sample.
    missing : {'error', 'predict'}
        NaN / empty measurement values (position, pressures) raise, or are kept as
        NaN for per-channel masking by the filters, counted in
        ``df.attrs['missing']``.  NaN in ``t``, ``omega_cmd`` or ``condition`` and
        any inf always raise.
    fmt : {'csv', 'parquet', 'mat'}, optional
        Override the format detection.
    sample_time_s : float, optional
        The model's T (default: the parameter file's, 1e-4 s).
    rate_tol, jitter_tol : float
        Relative tolerance of the median step against T, and of each step against
        the median step.
    limits : LogLimits, optional
        Physical plausibility limits.
    min_samples : int, optional
        Fewest samples accepted; default :func:`min_filter_samples` (0 disables).
    delimiter : str, optional
        CSV delimiter (sniffed when omitted).
    params : EHAParams, optional
        Parameter set (T, V0 / A for the stroke limit, number of conditions).
    chunk_rows : int
        Rows read per block (Parquet row-group batches, CSV chunks).

    Returns
    -------
    pandas.DataFrame
        Columns ``t, omega_cmd, position_m, delta_p_pa`` (+ ``p_a_pa, p_b_pa`` and
        ``condition`` when present), float64 SI (condition int64).  ``attrs`` holds
        ``source``, ``format``, ``columns`` (canonical -> source name),
        ``ignored_columns`` (source columns not used), ``missing`` (NaN count per
        column) and ``resampled_hz``.

    Raises
    ------
    DataError
        One line naming the file, the column and the first bad row.

    Examples
    --------
    >>> import io
    >>> text = "time [s],cmd [rpm],x [mm],dp [bar]\\n" + "".join(
    ...     f"{k * 1e-4:.4f},900,{0.01 * k:.3f},1.5\\n" for k in range(50))
    >>> df = read_log(io.StringIO(text), columns="omega_cmd=cmd,delta_p_pa=dp")
    >>> list(df.columns)
    ['t', 'omega_cmd', 'position_m', 'delta_p_pa']
    >>> round(float(df.omega_cmd[0]), 4), float(df.delta_p_pa[0]), float(df.position_m[49])
    (94.2478, 150000.0, 0.00049)
    """
    info: dict[str, Any] = {}
    parts = list(
        iter_log_chunks(
            path,
            chunk_rows=chunk_rows,
            columns=columns,
            units=units,
            fmt=fmt,
            resample=resample,
            missing=missing,
            sample_time_s=sample_time_s,
            rate_tol=rate_tol,
            jitter_tol=jitter_tol,
            limits=limits,
            min_samples=min_samples,
            delimiter=delimiter,
            params=params,
            info=info,
        )
    )
    df = parts[0] if len(parts) == 1 else pd.concat(parts, ignore_index=True)
    df.attrs.update(
        source=info.get("source"),
        format=info.get("format"),
        columns=info.get("columns", {}),
        ignored_columns=info.get("ignored_columns", []),
        missing={k: v for k, v in info.get("missing", {}).items() if v},
        resampled_hz=parse_resample(resample),
    )
    return df


def iter_csv_follow(
    path: str | os.PathLike[str],
    chunk_rows: int = 10_000,
    columns: Any = None,
    units: Mapping[str, str] | None = None,
    *,
    poll_s: float = 0.1,
    flush_s: float = 0.5,
    idle_timeout_s: float | None = None,
    resample: Any = None,
    missing: str = "error",
    sample_time_s: float | None = None,
    rate_tol: float = 0.01,
    jitter_tol: float = 0.05,
    limits: LogLimits | None = None,
    delimiter: str | None = None,
    params: Any = None,
    info: dict[str, Any] | None = None,
) -> Iterator[pd.DataFrame]:
    """Tail a growing CSV log (like ``tail -f``), yielding validated chunks as lines arrive.

    Only complete lines are parsed (a partly written last line waits for its
    newline).  A chunk is yielded when ``chunk_rows`` lines are buffered, or
    ``flush_s`` seconds after the first buffered line.  The iteration ends when the
    file has not grown for ``idle_timeout_s`` seconds (None: never; stop it with
    Ctrl-C); an unterminated last line is then parsed too.  Validation is that of
    :func:`iter_log_chunks` (state carried across chunks); the too-short check is
    not applied.
    """
    import time

    name = str(path)
    opts = _Options.make(
        columns, units, delimiter, resample, missing, sample_time_s, rate_tol, jitter_tol, limits, 0, params
    )
    try:
        fh = open(path, "rb")  # bytes: exact positions for the truncation check; lines decoded one by one
    except FileNotFoundError:
        raise DataError(f"{name}: file not found") from None
    except OSError as exc:
        raise DataError(f"{name}: cannot open: {exc.strerror}") from None
    try:
        last_growth = time.monotonic()
        pending = b""
        n_lines = 0

        def check_same_file() -> None:
            try:
                st = os.stat(path)
            except FileNotFoundError:
                raise DataError(f"{name}: file was removed while following") from None
            if st.st_ino != os.fstat(fh.fileno()).st_ino:
                raise DataError(f"{name}: file was replaced while following (log rotation?); restart on the new file")
            if st.st_size < fh.tell():
                raise DataError(
                    f"{name}: file shrank from {fh.tell()} to {st.st_size} bytes while following (truncated?)"
                )

        def decode(raw: bytes) -> str:
            nonlocal n_lines
            try:
                text = raw.decode("utf-8")
            except UnicodeDecodeError as exc:
                raise DataError(
                    f"{name}: not a UTF-8 text (CSV) file: cannot decode line {n_lines + 1} (byte {exc.start})"
                ) from None
            if n_lines == 0:
                text = text.lstrip("\ufeff")
            n_lines += 1
            return text.replace("\r\n", "\n")

        def read_line() -> str | None:
            """Next complete line, or None when none is available yet (or on idle timeout: '')."""
            nonlocal last_growth, pending
            while True:
                part = fh.readline()
                if part:
                    last_growth = time.monotonic()
                    pending += part
                    if pending.endswith(b"\n"):
                        line, pending = pending, b""
                        return decode(line)
                    continue
                check_same_file()
                if idle_timeout_s is not None and time.monotonic() - last_growth > idle_timeout_s:
                    if pending:
                        line, pending = pending + b"\n", b""
                        return decode(line)
                    return ""
                return None

        header_lines: list[str] = []
        while True:  # header (after comment / blank lines)
            line = read_line()
            if line is None:
                time.sleep(poll_s)
                continue
            if line == "":
                raise DataError(f"{name}: file is empty" if not header_lines else f"{name}: no header line")
            header_lines.append(line)
            if line.strip() and not line.lstrip().startswith("#"):
                break
        names, delim, _ = _read_header(_stdio.StringIO("".join(header_lines)), name, opts.schema.delimiter)
        mapping = _resolve(names, opts.schema, name)
        val = opts.validator(name, mapping)
        if info is not None:
            info.update(format="csv", source=name, missing=val.st.missing, columns=dict(mapping.source_of))
        buf: list[str] = []
        first_buffered = 0.0
        done = False
        while not done:
            line = read_line()
            now = time.monotonic()
            if line:
                if line.strip():
                    if not buf:
                        first_buffered = now
                    buf.append(line)
            elif line == "":
                done = True
            flush = buf and (len(buf) >= chunk_rows or done or (line is None and now - first_buffered >= flush_s))
            if flush:
                text = "".join(buf)
                buf.clear()
                src, _ = _csv_source(
                    _stdio.StringIO(header_lines[-1] + text),
                    name,
                    replace(opts.schema, delimiter=delim),
                    max(len(text), 1),
                )
                for raw in src.chunks([mapping.source_of[c] for c in CANONICAL_COLUMNS if c in mapping.source_of]):
                    if len(raw):
                        df = val.process(raw)
                        if info is not None:
                            info["rows"] = val.st.rows
                        if len(df):
                            yield df
            if line is None and not flush:
                time.sleep(poll_s)
        if val.st.rows == 0:
            raise DataError(f"{name}: no data rows")
    finally:
        fh.close()
