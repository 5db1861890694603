"""Data in and out (GUIDE section 7): validated log readers and the streaming monitor.

* :mod:`ehafdd.io.logs` -- :func:`read_log`, :func:`iter_log_chunks`,
  :func:`iter_csv_follow` for CSV, Parquet and MATLAB logs, column mapping, unit
  conversion and validation (every problem a one-line
  :class:`~ehafdd.errors.DataError`).
* :mod:`ehafdd.io.stream` -- :class:`~ehafdd.io.stream.ConditionMonitor`,
  :func:`~ehafdd.io.stream.run_monitor` and the atomic Parquet
  :class:`~ehafdd.io.stream.ProbabilityWriter` behind ``ehafdd monitor`` (imported on
  first use: it loads numba).
"""

from __future__ import annotations

from typing import Any

from .logs import (
    CANONICAL_COLUMNS,
    PSI_PA,
    UNITS,
    VOLT_RAD_S,
    LogLimits,
    LogSchema,
    detect_format,
    iter_csv_follow,
    iter_log_chunks,
    load_schema,
    min_filter_samples,
    parse_columns,
    parse_resample,
    read_log,
)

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
    "ChangeEvent",
    "ConditionMonitor",
    "MonitorSummary",
    "ProbabilityWriter",
    "run_monitor",
]

_STREAM = {"ChangeEvent", "ConditionMonitor", "MonitorSummary", "ProbabilityWriter", "run_monitor"}


def __getattr__(name: str) -> Any:
    if name in _STREAM:
        from . import stream

        return getattr(stream, name)
    raise AttributeError(f"module 'ehafdd.io' has no attribute {name!r}")
