"""Checks shared by the timed entries of a scenario (``[[sensor_fault]]``, ``[[disturbance]]``).

Both kinds of entry are arrays of TOML tables with an onset ``start_s``, an optional
``duration_s`` and a ``value``; this module holds the one validation of those tables and
of their times, so that both parsers report errors the same way.
"""

from __future__ import annotations

import math
from collections.abc import Collection, Iterator, Mapping
from typing import Any

from ..errors import ScenarioError

__all__ = ["TimedEntry", "check_times", "entry_tables"]


class TimedEntry:
    """Mixin for a frozen dataclass with ``start_s`` and ``duration_s`` fields."""

    start_s: float
    duration_s: float | None

    @property
    def end_s(self) -> float:
        """End time [s] (inf without a duration)."""
        return math.inf if self.duration_s is None else self.start_s + self.duration_s


def check_times(entry: Any, where: str, names: Collection[str], optional: Collection[str]) -> None:
    """Coerce the numeric fields of a frozen entry to float and check its times.

    Parameters
    ----------
    entry : dataclass instance
        The entry (its fields are set with ``object.__setattr__``).
    where : str
        Prefix of the error messages.
    names : collection of str
        Fields that must be finite numbers.
    optional : collection of str
        Those of ``names`` that may be None.

    Raises
    ------
    ScenarioError
        A field that is not a finite number, ``start_s < 0`` or ``duration_s <= 0``.
    """
    for name in names:
        v = getattr(entry, name)
        if v is None and name in optional:
            continue
        if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
            raise ScenarioError(f"{where}: {name}: must be a finite number, got {v!r}")
        object.__setattr__(entry, name, float(v))
    if entry.start_s < 0:
        raise ScenarioError(f"{where}: start_s: must be >= 0, got {entry.start_s:g}")
    if entry.duration_s is not None and entry.duration_s <= 0:
        raise ScenarioError(f"{where}: duration_s: must be > 0, got {entry.duration_s:g}")


def entry_tables(
    src: str, key: str, data: Any, keys: Collection[str], required: Collection[str]
) -> Iterator[tuple[str, Mapping[str, Any]]]:
    """The tables of a ``[[key]]`` array, each with its place for error messages.

    Parameters
    ----------
    src : str
        Source name for error messages.
    key : str
        The array's name (``sensor_fault``, ``disturbance``).
    data : list of mapping or None
        The parsed array (None: no entries).
    keys : collection of str
        The allowed keys of a table.
    required : collection of str
        The keys every table must have.

    Yields
    ------
    where : str
        ``"<src>: <key>[<i>]"``.
    table : mapping
        The table, its keys checked.
    """
    if data is None:
        return
    if not isinstance(data, list | tuple):
        raise ScenarioError(f"{src}: {key}: must be an array of tables ([[{key}]])")
    from ..params import suggest

    allowed = sorted(keys)
    for i, d in enumerate(data):
        where = f"{src}: {key}[{i}]"
        if not isinstance(d, Mapping):
            raise ScenarioError(f"{where}: must be a table")
        for k in d:
            if k not in keys:
                raise ScenarioError(f"{where}.{k}: unknown key{suggest(str(k), allowed)}")
        for k in required:
            if k not in d:
                raise ScenarioError(f"{where}: missing key {k!r}")
        yield where, d
