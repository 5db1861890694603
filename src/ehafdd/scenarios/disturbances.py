"""Actuator disturbances outside the nine conditions (the ``[[disturbance]]`` tables).

A scenario may list disturbances that act on the simulated rig itself (not on its
sensors)::

    [[disturbance]]
    kind = "load"           # load | external_leak | air
    start_s = 2.0
    duration_s = 1.5        # optional: to the end of the run without it
    value = 800.0           # meaning per kind, below
    ramp_s = 0.5            # load only, optional: rise time from zero (0 = a step)

    [[disturbance]]
    kind = "external_leak"
    start_s = 5.0
    value = 2.0e-12         # conductance
    chamber = "a"           # a | b
    law = "laminar"         # laminar [m^3/(s Pa)] | orifice [m^3/(s Pa^0.5)]

``value`` per kind: ``load`` an external force on the piston [N], positive in the +x
(extending) direction, held constant (or ramped up over ``ramp_s``) while active;
``external_leak`` the conductance of a leak from one chamber to the accumulator (tank)
circuit, ``Q = G (P_c - P_r)`` (laminar) or ``Q = K sgn(P_c - P_r) sqrt|P_c - P_r|``
(orifice, with the rig's laminar transition); ``air`` the entrained-air volume fraction at
atmospheric pressure that the chamber-modulus law uses instead of the rig's own (the rig's
calibrated value is about 0.25 %; more air softens the oil).

None of these is one of the nine leakage/friction conditions of the bank (the bank's
leakage is the cross-port valve between the chambers), so the simulated log labels every
sample with an active disturbance condition -1: not scored as right or wrong.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..errors import ScenarioError
from ._entries import TimedEntry, check_times, entry_tables

__all__ = [
    "DISTURBANCE_KINDS",
    "Disturbance",
    "parse_disturbances",
    "disturbance_rows",
    "disturbance_active",
    "UNKNOWN_CONDITION",
]

#: disturbance kinds of the ``kind`` key
DISTURBANCE_KINDS = ("load", "external_leak", "air")
#: condition label of samples with an active disturbance (not one of the nine; unscored)
UNKNOWN_CONDITION = -1
_KEYS = {"kind", "start_s", "duration_s", "value", "ramp_s", "chamber", "law"}
_LAWS = ("laminar", "orifice")
#: the largest sensible sizes (beyond them a value is a unit slip, not a disturbance)
_MAX = {"load": 1.0e5, "external_leak_laminar": 1.0e-9, "external_leak_orifice": 1.0e-6, "air": 0.5}


@dataclass(frozen=True)
class Disturbance(TimedEntry):
    """One actuator disturbance outside the nine conditions.

    Parameters
    ----------
    kind : str
        One of :data:`DISTURBANCE_KINDS`.
    start_s : float
        Onset [s] (>= 0).
    value : float
        Size: force [N] (``load``), conductance (``external_leak``: m^3/(s Pa) laminar,
        m^3/(s Pa^0.5) orifice), air volume fraction (``air``, in [0, 0.5]).
    duration_s : float or None
        Length [s] (None: to the end of the run).
    ramp_s : float
        ``load`` only: rise time of a linear ramp from zero to ``value`` [s] (0: a step).
    chamber : str
        ``external_leak`` only: ``a`` or ``b``.
    law : str
        ``external_leak`` only: ``laminar`` or ``orifice``.
    """

    kind: str
    start_s: float
    value: float
    duration_s: float | None = None
    ramp_s: float = 0.0
    chamber: str = "a"
    law: str = "laminar"

    def __post_init__(self) -> None:
        where = f"disturbance({self.kind})"
        if self.kind not in DISTURBANCE_KINDS:
            from ..params import suggest

            raise ScenarioError(
                f"disturbance: kind: unknown kind {self.kind!r}{suggest(str(self.kind), DISTURBANCE_KINDS)}"
                f" (allowed: {', '.join(DISTURBANCE_KINDS)})"
            )
        check_times(self, where, ("start_s", "value", "duration_s", "ramp_s"), optional=("duration_s",))
        if self.ramp_s < 0:
            raise ScenarioError(f"{where}: ramp_s: must be >= 0, got {self.ramp_s:g}")
        if self.ramp_s > 0 and self.kind != "load":
            raise ScenarioError(f"{where}: ramp_s: applies to kind 'load' only")
        if self.chamber not in ("a", "b"):
            raise ScenarioError(f"{where}: chamber: must be 'a' or 'b', got {self.chamber!r}")
        if self.law not in _LAWS:
            raise ScenarioError(f"{where}: law: must be 'laminar' or 'orifice', got {self.law!r}")
        key = f"external_leak_{self.law}" if self.kind == "external_leak" else self.kind
        lim = _MAX[key]
        lo = -lim if self.kind == "load" else 0.0
        if not lo <= self.value <= lim:
            raise ScenarioError(f"{where}: value: must be in [{lo:g}, {lim:g}], got {self.value:g}")


def parse_disturbances(src: str, data: Any) -> tuple[Disturbance, ...]:
    """Validate the ``disturbance`` array of a scenario mapping (errors name file and entry).

    Parameters
    ----------
    src : str
        Source name for error messages.
    data : list of mapping or None
        The parsed ``[[disturbance]]`` tables.

    Returns
    -------
    tuple of Disturbance
    """
    out = []
    for where, d in entry_tables(src, "disturbance", data, _KEYS, ("kind", "start_s", "value")):
        kind = d["kind"]
        if kind != "external_leak":
            for k in ("chamber", "law"):
                if k in d:
                    raise ScenarioError(f"{where}.{k}: applies to kind 'external_leak' only")
        try:
            out.append(
                Disturbance(
                    kind=kind,
                    start_s=d["start_s"],
                    value=d["value"],
                    duration_s=d.get("duration_s"),
                    ramp_s=d.get("ramp_s", 0.0),
                    chamber=d.get("chamber", "a"),
                    law=d.get("law", "laminar"),
                )  # fmt: skip
            )
        except ScenarioError as e:
            raise ScenarioError(f"{where}: {e}") from None
    return tuple(out)


def _mask(d: Disturbance, t: NDArray[np.float64]) -> NDArray[np.bool_]:
    return (t >= d.start_s - 1e-12) & (t < d.end_s - 1e-12)  # type: ignore[no-any-return]


def disturbance_active(disturbances: Sequence[Disturbance], t: NDArray[np.float64]) -> NDArray[np.bool_]:
    """True at the samples where any disturbance acts.

    Parameters
    ----------
    disturbances : sequence of Disturbance
    t : ndarray, shape (T,)
        Sample times [s].

    Returns
    -------
    ndarray of bool, shape (T,)
    """
    act = np.zeros(t.shape[0], dtype=bool)
    for d in disturbances:
        act |= _mask(d, t)
    return act


def disturbance_rows(disturbances: Sequence[Disturbance], t: NDArray[np.float64]) -> NDArray[np.float64]:
    """Per-sample disturbance inputs of the rig kernel, shape (T, 6).

    Columns (``ehafdd.plant._kernel.DIST_COLUMNS``): external force [N]; laminar and
    orifice leak conductances of chamber a; the same of chamber b; the air fraction
    (-1: the rig's own).  Forces and conductances of overlapping disturbances add; for
    ``air`` the one listed last wins.

    Parameters
    ----------
    disturbances : sequence of Disturbance
    t : ndarray, shape (T,)
        Sample times [s].

    Returns
    -------
    ndarray, shape (T, 6)
    """
    rows = np.zeros((t.shape[0], 6))
    rows[:, 5] = -1.0
    for d in disturbances:
        m = _mask(d, t)
        if not m.any():
            continue
        if d.kind == "load":
            if d.ramp_s > 0:
                frac = np.clip((t[m] - d.start_s) / d.ramp_s, 0.0, 1.0)
                rows[m, 0] += d.value * frac
            else:
                rows[m, 0] += d.value
        elif d.kind == "external_leak":
            col = (1 if d.chamber == "a" else 3) + (0 if d.law == "laminar" else 1)
            rows[m, col] += d.value
        else:
            rows[m, 5] = d.value
    return rows
