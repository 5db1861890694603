"""Sensor-fault entries of a scenario (the ``[[sensor_fault]]`` tables).

A scenario may list sensor faults that the simulator injects into the measured channels
after the sensor model (noise, quantisation)::

    [[sensor_fault]]
    sensor = "delta_p"      # delta_p | p_a | p_b | position
    kind = "bias"           # bias | drift | gain | stuck | dropout | noise | glitch
    start_s = 1.5
    value = 2.0e5           # see below
    duration_s = 0.5        # optional: the fault clears after this long (default: to the end)

``value`` per kind: ``bias`` an offset [Pa or m]; ``drift`` a rate [Pa/s or m/s] from the
onset; ``gain`` a factor on the reading; ``stuck`` the held value [Pa or m] (omitted: the
last reading before the onset); ``dropout`` ignored (the samples become NaN); ``noise`` a
factor (>= 1) on the sensor's noise standard deviation; ``glitch`` (position only) a spike
[m] added to the reading on the onset sample (or for ``duration_s`` when given).
The run's ``true_sensor_fault`` column names the faulty sensor while a fault is active
(``""`` otherwise).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from ..errors import ScenarioError
from ._entries import TimedEntry, check_times, entry_tables

__all__ = ["SENSOR_NAMES", "SENSOR_FAULT_KINDS", "SensorFault", "parse_sensor_faults"]

#: sensor names of the ``sensor`` key and of the ``true_sensor_fault`` / ``sensor_fault`` columns
SENSOR_NAMES = ("delta_p", "p_a", "p_b", "position")
#: fault kinds of the ``kind`` key
SENSOR_FAULT_KINDS = ("bias", "drift", "gain", "stuck", "dropout", "noise", "glitch")
_KEYS = {"sensor", "kind", "start_s", "value", "duration_s"}


@dataclass(frozen=True)
class SensorFault(TimedEntry):
    """One injected sensor fault.

    Parameters
    ----------
    sensor : str
        One of :data:`SENSOR_NAMES`.
    kind : str
        One of :data:`SENSOR_FAULT_KINDS`.
    start_s : float
        Onset time [s] (>= 0).
    value : float or None
        Size (meaning per kind, see the module docstring); None only for ``stuck`` (hold
        the last reading) and ``dropout``.
    duration_s : float or None
        Length [s] (None: to the end of the run).
    """

    sensor: str
    kind: str
    start_s: float
    value: float | None = None
    duration_s: float | None = None

    def __post_init__(self) -> None:
        where = f"sensor_fault({self.sensor}, {self.kind})"
        if self.sensor not in SENSOR_NAMES:
            raise ScenarioError(f"{where}: sensor must be one of {', '.join(SENSOR_NAMES)}, got {self.sensor!r}")
        if self.kind not in SENSOR_FAULT_KINDS:
            raise ScenarioError(f"{where}: kind must be one of {', '.join(SENSOR_FAULT_KINDS)}, got {self.kind!r}")
        if self.kind == "glitch" and self.sensor != "position":
            raise ScenarioError(f"{where}: kind 'glitch' applies to the position encoder only")
        check_times(self, where, ("start_s", "value", "duration_s"), optional=("value", "duration_s"))
        if self.value is None and self.kind not in ("stuck", "dropout"):
            raise ScenarioError(f"{where}: value: required for kind {self.kind!r}")
        if self.kind == "noise" and self.value is not None and self.value < 1:
            raise ScenarioError(f"{where}: value: the noise factor must be >= 1, got {self.value:g}")


def parse_sensor_faults(src: str, data: Any) -> tuple[SensorFault, ...]:
    """Validate the ``sensor_fault`` array of a scenario mapping (errors name file and entry).

    Parameters
    ----------
    src : str
        Source name for error messages.
    data : list of mapping or None
        The parsed ``[[sensor_fault]]`` tables.

    Returns
    -------
    tuple of SensorFault
    """
    out = []
    for where, d in entry_tables(src, "sensor_fault", data, _KEYS, ("sensor", "kind", "start_s")):
        try:
            out.append(
                SensorFault(
                    sensor=d["sensor"],
                    kind=d["kind"],
                    start_s=d["start_s"],
                    value=d.get("value"),
                    duration_s=d.get("duration_s"),
                )  # fmt: skip
            )
        except ScenarioError as e:
            raise ScenarioError(f"{where}: {e}") from None
    return tuple(out)
