"""Scenarios: an input profile (pump-speed command) and a piecewise valve schedule.

A scenario is a TOML file::

    [scenario]
    name = "test1"
    description = "Table 6-5: ..."
    sample_rate_hz = 10000          # optional, default 10 kHz

    [input]
    kind = "steps"                  # steps | random-steps | sine | chirp | prbs | file
    amplitude_rad_s = 106.81
    period_s = 2.0                  # steps reverse every half period

    [[segment]]
    duration_s = 1.0
    condition = 1                   # Table 6-4 number: valve voltages of Table 4-3

    [[segment]]
    duration_s = 2.0
    leak_volts = 1.8                # or explicit valve voltages (missing one: the normal setting)
    friction_volts = 0.0
    ramp = true                     # linear ramp from the end of the previous segment

Input kinds and their keys (all speeds in rad/s, the command of the motor speed loop):

``steps``
    ``amplitude_rad_s``, ``period_s`` (sign reverses every ``period_s / 2``), optional
    ``offset_rad_s``, ``start_sign`` (+1 / -1).
``random-steps``
    ``min_rad_s``, ``max_rad_s``, ``period_s``, ``seed``: every half period the sign
    reverses and a new magnitude is drawn uniformly from [min, max].
``sine``
    ``amplitude_rad_s``, ``frequency_hz``, optional ``offset_rad_s``, ``phase_rad``.
``chirp``
    ``amplitude_rad_s``, ``frequency_hz`` (start), ``f1_hz`` (end, reached at the end of
    the scenario, linear sweep), optional ``offset_rad_s``.
``prbs``
    ``amplitude_rad_s``, ``bit_period_s``, optional ``offset_rad_s``, ``order`` (maximum
    length LFSR register length, 3..16, default 10), ``seed`` (non-zero initial register).
``file``
    ``path`` (CSV with a header holding ``t`` and ``omega_cmd``; relative paths are taken
    from the scenario file's folder), linear interpolation; the file must cover the
    scenario's duration.

Built-in scenarios (:func:`builtin_scenarios`) reproduce the thesis tests:
``test1`` (Table 6-5), ``test2-1`` .. ``test2-9`` (Section 6.2) and ``test3``
(Table 6-20, errata A18).  Errors name the file and key in one line
(:class:`~ehafdd.errors.ScenarioError`).
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..errors import ParameterError, ScenarioError
from .disturbances import UNKNOWN_CONDITION, Disturbance, disturbance_active, parse_disturbances
from .faults import SensorFault, parse_sensor_faults

__all__ = [
    "INPUT_KINDS",
    "InputProfile",
    "Segment",
    "Scenario",
    "load_scenario",
    "builtin_scenarios",
    "scenario_from_dict",
    "steps_scenario",
    "SensorFault",
]

INPUT_KINDS = ("steps", "random-steps", "sine", "chirp", "prbs", "file")

_INPUT_KEYS: dict[str, tuple[set[str], set[str]]] = {
    # kind: (required, optional)
    "steps": ({"amplitude_rad_s", "period_s"}, {"offset_rad_s", "start_sign"}),
    "random-steps": ({"min_rad_s", "max_rad_s", "period_s", "seed"}, {"start_sign"}),
    "sine": ({"amplitude_rad_s", "frequency_hz"}, {"offset_rad_s", "phase_rad"}),
    "chirp": ({"amplitude_rad_s", "frequency_hz", "f1_hz"}, {"offset_rad_s"}),
    "prbs": ({"amplitude_rad_s", "bit_period_s"}, {"offset_rad_s", "order", "seed"}),
    "file": ({"path"}, set()),
}

#: feedback taps (1-based) of maximum-length Fibonacci LFSRs.
_LFSR_TAPS = {
    3: (3, 2), 4: (4, 3), 5: (5, 3), 6: (6, 5), 7: (7, 6), 8: (8, 6, 5, 4), 9: (9, 5), 10: (10, 7),
    11: (11, 9), 12: (12, 11, 10, 4), 13: (13, 12, 11, 8), 14: (14, 13, 12, 2), 15: (15, 14),
    16: (16, 15, 13, 4),
}  # fmt: skip

NORMAL_LEAK_VOLTS = 10.0
NORMAL_FRICTION_VOLTS = 0.0


@dataclass(frozen=True)
class InputProfile:
    """The pump-speed command profile of a scenario.

    Parameters
    ----------
    kind : str
        One of :data:`INPUT_KINDS`.
    options : mapping
        The kind's keys (see the module docstring), validated.
    file_data : tuple of ndarray, optional
        ``(t, omega_cmd)`` read from the CSV of a ``file`` input.
    """

    kind: str
    options: Mapping[str, Any] = field(default_factory=dict)
    file_data: tuple[NDArray[np.float64], NDArray[np.float64]] | None = None

    def __post_init__(self) -> None:
        if not isinstance(self.options, Mapping):
            raise ScenarioError(f"InputProfile: options: must be a mapping, got {type(self.options).__name__}")
        opts = _check_input("InputProfile", {"kind": self.kind, **self.options})
        if self.kind == "file":
            fd = self.file_data
            if fd is None or len(fd) != 2:
                raise ScenarioError("InputProfile: file_data: a 'file' input needs (t, omega_cmd) arrays")
        object.__setattr__(self, "options", opts)

    def evaluate(self, t: NDArray[np.float64], t_end: float | None = None) -> NDArray[np.float64]:
        """Command omega_cmd(t) [rad/s] at the sample times ``t`` [s].

        Parameters
        ----------
        t : ndarray
            Sample times [s].
        t_end : float, optional
            The run's last sample time when ``t`` is only a chunk of it (the chirp sweeps
            to ``f1_hz`` at the end of the run); default ``t[-1]``.
        """
        o = self.options
        t = np.asarray(t, dtype=float)
        if self.kind in ("steps", "random-steps"):
            half = 0.5 * float(o["period_s"])
            # integer step index, robust to t = k / fs rounding
            idx = np.floor(t / half + 1e-9).astype(np.int64)
            sign0 = float(o.get("start_sign", 1))
            sign = np.where(idx % 2 == 0, sign0, -sign0)
            if self.kind == "steps":
                return float(o.get("offset_rad_s", 0.0)) + float(o["amplitude_rad_s"]) * sign
            n = int(idx.max()) + 1 if idx.size else 0
            rng = np.random.default_rng(int(o["seed"]))
            mags = rng.uniform(float(o["min_rad_s"]), float(o["max_rad_s"]), size=max(n, 1))
            return mags[idx] * sign
        if self.kind == "sine":
            return float(o.get("offset_rad_s", 0.0)) + float(o["amplitude_rad_s"]) * np.sin(
                2 * np.pi * float(o["frequency_hz"]) * t + float(o.get("phase_rad", 0.0))
            )
        if self.kind == "chirp":
            f0, f1 = float(o["frequency_hz"]), float(o["f1_hz"])
            t_last = t_end if t_end is not None else (float(t[-1]) if t.size else 0.0)
            t1 = float(t_last) if t_last > 0 else 1.0
            phase = 2 * np.pi * (f0 * t + 0.5 * (f1 - f0) / t1 * t * t)
            return float(o.get("offset_rad_s", 0.0)) + float(o["amplitude_rad_s"]) * np.sin(phase)
        if self.kind == "prbs":
            bits = _lfsr_bits(int(o.get("order", 10)), int(o.get("seed", 1)))
            idx = np.floor(t / float(o["bit_period_s"]) + 1e-9).astype(np.int64) % bits.size
            return float(o.get("offset_rad_s", 0.0)) + float(o["amplitude_rad_s"]) * (2.0 * bits[idx] - 1.0)
        if self.kind == "file":
            assert self.file_data is not None
            ft, fw = self.file_data
            return np.interp(t, ft, fw)
        raise ScenarioError(f"input.kind: unknown kind {self.kind!r}")  # pragma: no cover

    @property
    def max_frequency_hz(self) -> float | None:
        """Highest fundamental frequency of the profile, where defined (for filter cut-offs)."""
        o = self.options
        if self.kind in ("steps", "random-steps"):
            return 1.0 / float(o["period_s"])
        if self.kind == "sine":
            return float(o["frequency_hz"])
        if self.kind == "chirp":
            return max(float(o["frequency_hz"]), float(o["f1_hz"]))
        if self.kind == "prbs":
            return 1.0 / (2.0 * float(o["bit_period_s"]))
        return None


def _lfsr_bits(order: int, seed: int) -> NDArray[np.float64]:
    taps = _LFSR_TAPS[order]
    n = 2**order - 1
    state = seed % (2**order) or 1
    out = np.empty(n)
    for i in range(n):
        out[i] = state & 1
        fb = 0
        for tp in taps:
            fb ^= (state >> (order - tp)) & 1
        state = (state >> 1) | (fb << (order - 1))
    return out


@dataclass(frozen=True)
class Segment:
    """One piece of the valve schedule.

    Parameters
    ----------
    duration_s : float
        Length [s].
    leak_volts, friction_volts : float
        Valve commands at the end of the segment [V] (leakage valve: 10 V closed;
        friction valve: 0 V open).
    ramp : bool
        Ramp linearly from the previous segment's end values (growing fault) instead
        of switching at the segment start.
    condition : int or None
        The Table 6-4 number the segment was declared with, if any.
    """

    duration_s: float
    leak_volts: float
    friction_volts: float
    ramp: bool = False
    condition: int | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "duration_s", _num("Segment", "duration_s", self.duration_s, positive=True))
        for k in ("leak_volts", "friction_volts"):
            v = _num("Segment", k, getattr(self, k))
            if not 0.0 <= v <= 10.0:
                raise ScenarioError(f"Segment: {k}: must be in 0..10 V, got {v:g}")
            object.__setattr__(self, k, v)
        if not isinstance(self.ramp, bool):
            raise ScenarioError(f"Segment: ramp: must be true or false, got {self.ramp!r}")


@dataclass(frozen=True)
class Scenario:
    """An input profile and a valve schedule, sampled at ``sample_rate_hz``.

    Attributes
    ----------
    name, description : str
    input : InputProfile
    segments : tuple of Segment
    sample_rate_hz : float
    source : str
        File the scenario came from (or ``<builtin:name>`` / ``<dict>``).
    rig : mapping
        Optional ``[rig]`` overrides of :class:`ehafdd.plant.RigParams` fields.
    sensor_faults : tuple of SensorFault
        Injected sensor faults (``[[sensor_fault]]`` tables, :mod:`ehafdd.scenarios.faults`).
    disturbances : tuple of Disturbance
        Actuator disturbances outside the nine conditions (``[[disturbance]]`` tables,
        :mod:`ehafdd.scenarios.disturbances`); their samples are labelled condition -1.
    """

    name: str
    input: InputProfile
    segments: tuple[Segment, ...]
    sample_rate_hz: float = 1e4
    description: str = ""
    source: str = ""
    rig: Mapping[str, Any] = field(default_factory=dict)
    sensor_faults: tuple[SensorFault, ...] = ()
    disturbances: tuple[Disturbance, ...] = ()

    def __post_init__(self) -> None:
        src = self.source or "Scenario"
        object.__setattr__(self, "sensor_faults", tuple(self.sensor_faults))
        object.__setattr__(self, "disturbances", tuple(self.disturbances))
        if not all(isinstance(d, Disturbance) for d in self.disturbances):
            raise ScenarioError(f"{src}: disturbance: need a sequence of Disturbance")
        if not isinstance(self.input, InputProfile):
            raise ScenarioError(f"{src}: input: must be an InputProfile, got {type(self.input).__name__}")
        segs = tuple(self.segments) if isinstance(self.segments, Sequence) else ()
        if not segs or not all(isinstance(x, Segment) for x in segs):
            raise ScenarioError(f"{src}: segment: need a non-empty sequence of Segment")
        object.__setattr__(self, "segments", segs)
        fs = _num(src, "scenario.sample_rate_hz", self.sample_rate_hz, positive=True)
        lo, hi = SAMPLE_RATE_RANGE_HZ
        if not lo <= fs <= hi:
            raise ScenarioError(f"{src}: scenario.sample_rate_hz: must be in [{lo:g}, {hi:g}] Hz, got {fs:g}")
        object.__setattr__(self, "sample_rate_hz", fs)
        _check_timing(src, self.input, fs)

    @property
    def duration_s(self) -> float:
        """Total length [s]."""
        return float(sum(s.duration_s for s in self.segments))

    @property
    def n_samples(self) -> int:
        """Number of samples ``round(duration * fs)``."""
        return int(round(self.duration_s * self.sample_rate_hz))

    def boundaries(self) -> NDArray[np.int64]:
        """Sample index of each segment start, plus the end (length n_segments + 1)."""
        cum = np.concatenate([[0.0], np.cumsum([s.duration_s for s in self.segments])])
        return np.round(cum * self.sample_rate_hz).astype(np.int64)

    def _range(self, start: int, stop: int | None) -> tuple[int, int]:
        n = self.n_samples
        stop = n if stop is None else min(int(stop), n)
        return min(int(start), stop), stop

    def time(self, start: int = 0, stop: int | None = None) -> NDArray[np.float64]:
        """Sample times ``k / fs`` [s] for samples ``start <= k < stop`` (default: all).

        Parameters
        ----------
        start, stop : int
            Sample range (default: the whole run).
        """
        a, b = self._range(start, stop)
        return np.arange(a, b) / self.sample_rate_hz

    def omega_cmd(self, start: int = 0, stop: int | None = None) -> NDArray[np.float64]:
        """Pump-speed command per sample [rad/s] for samples ``start..stop-1`` (default: all).

        Parameters
        ----------
        start, stop : int
            Sample range (default: the whole run).
        """
        return self.input.evaluate(self.time(start, stop), t_end=(self.n_samples - 1) / self.sample_rate_hz)

    def valve_volts(self, start: int = 0, stop: int | None = None) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Leakage and friction valve commands per sample [V] for samples ``start..stop-1`` (default: all).

        Parameters
        ----------
        start, stop : int
            Sample range (default: the whole run).
        """
        a0, b0 = self._range(start, stop)
        leak = np.empty(b0 - a0)
        fric = np.empty(b0 - a0)
        b = self.boundaries()
        prev_l, prev_f = self.segments[0].leak_volts, self.segments[0].friction_volts
        for i, s in enumerate(self.segments):
            lo, hi = int(b[i]), int(b[i + 1])
            ca, cb = max(lo, a0), min(hi, b0)
            if hi > lo and cb > ca:
                if s.ramp:
                    frac = (np.arange(ca, cb) - lo + 1) / (hi - lo)
                    leak[ca - a0 : cb - a0] = prev_l + (s.leak_volts - prev_l) * frac
                    fric[ca - a0 : cb - a0] = prev_f + (s.friction_volts - prev_f) * frac
                else:
                    leak[ca - a0 : cb - a0] = s.leak_volts
                    fric[ca - a0 : cb - a0] = s.friction_volts
            if hi > lo:
                prev_l, prev_f = s.leak_volts, s.friction_volts
        return leak, fric

    def condition_labels(
        self, params: Any = None, tol: float = 1e-9, start: int = 0, stop: int | None = None
    ) -> NDArray[np.int64]:
        """True condition per sample (``start..stop-1``, default all): the Table 6-4 number
        where both valves sit at a named Table 4-3 setting, else 0; -1 where a
        ``[[disturbance]]`` acts (a condition outside the nine).

        Parameters
        ----------
        params : EHAParams, optional
            Whose Table 4-3 valve voltages name the conditions (default: thesis).
        tol : float
            Voltage tolerance [V].
        start, stop : int
            Sample range (default: the whole run).
        """
        from ..params import default_params

        p = default_params() if params is None else params
        leak, fric = self.valve_volts(start, stop)
        out = np.zeros(leak.shape[0], dtype=np.int64)
        for c in p.conditions:
            lv, fv = c.valve_volts
            out[(np.abs(leak - lv) <= tol) & (np.abs(fric - fv) <= tol)] = c.number
        if self.disturbances:
            out[disturbance_active(self.disturbances, self.time(start, stop))] = UNKNOWN_CONDITION
        return out

    def replace(self, **changes: Any) -> Scenario:
        """Copy with fields replaced."""
        return dataclasses.replace(self, **changes)


# --------------------------------------------------------------------------- parsing


def _num(src: str, key: str, v: Any, positive: bool = False, nonneg: bool = False) -> float:
    if isinstance(v, bool) or not isinstance(v, int | float):
        raise ScenarioError(f"{src}: {key}: must be a number, got {v!r}")
    f = float(v)
    if not math.isfinite(f):
        raise ScenarioError(f"{src}: {key}: must be finite, got {v!r}")
    if positive and f <= 0:
        raise ScenarioError(f"{src}: {key}: must be > 0, got {v!r}")
    if nonneg and f < 0:
        raise ScenarioError(f"{src}: {key}: must be >= 0, got {v!r}")
    return f


def _check_keys(src: str, where: str, got: Mapping[str, Any], allowed: set[str]) -> None:
    from ..params import suggest

    for k in got:
        if k not in allowed:
            hint = suggest(str(k), sorted(allowed))
            if "did you mean" in hint:
                hint += f" (allowed: {', '.join(sorted(allowed))})"
            raise ScenarioError(f"{src}: {where}{k}: unknown key{hint}")


#: Largest speed command magnitude a scenario may ask for [rad/s] (the drive clips at 3000 RPM,
#: 314 rad/s; beyond 1e4 rad/s a value is a typo, not a command).
MAX_SPEED_RAD_S = 1e4
#: Allowed scenario sample rates [Hz].
SAMPLE_RATE_RANGE_HZ = (1.0, 1e6)


def _check_input(src: str, d: Any) -> dict[str, Any]:
    """Validate an ``[input]`` table (kind, required/optional keys, types, ranges); the options."""
    if not isinstance(d, Mapping):
        raise ScenarioError(f"{src}: input: missing table [input]")
    kind = d.get("kind")
    if kind is None:
        raise ScenarioError(f"{src}: input.kind: missing (one of {', '.join(INPUT_KINDS)})")
    if kind not in INPUT_KINDS:
        raise ScenarioError(f"{src}: input.kind: must be one of {', '.join(INPUT_KINDS)}, got {kind!r}")
    req, opt = _INPUT_KEYS[kind]
    _check_keys(src, "input.", d, req | opt | {"kind"})
    for k in sorted(req):
        if k not in d:
            raise ScenarioError(
                f"{src}: input.{k}: missing (kind = {kind!r} needs {', '.join(sorted(req))}; "
                f"optional {', '.join(sorted(opt)) or 'none'})"
            )
    o: dict[str, Any] = {}
    for k, v in d.items():
        if k == "kind":
            continue
        if k == "path":
            if not isinstance(v, str):
                raise ScenarioError(f"{src}: input.path: must be a string")
            o[k] = v
        elif k in ("seed", "order", "start_sign"):
            if isinstance(v, bool) or not isinstance(v, int | np.integer):
                raise ScenarioError(f"{src}: input.{k}: must be an integer, got {v!r}")
            o[k] = int(v)
        else:
            pos = k in ("period_s", "frequency_hz", "bit_period_s", "f1_hz")
            o[k] = _num(src, f"input.{k}", v, positive=pos, nonneg=k in ("amplitude_rad_s", "min_rad_s"))
            if k.endswith("_rad_s") and abs(o[k]) > MAX_SPEED_RAD_S:
                raise ScenarioError(
                    f"{src}: input.{k}: must be within +-{MAX_SPEED_RAD_S:g} rad/s (the drive saturates at "
                    f"314 rad/s), got {o[k]:g}"
                )
    if kind == "random-steps" and o["max_rad_s"] < o["min_rad_s"]:
        raise ScenarioError(f"{src}: input.max_rad_s: must be >= min_rad_s ({o['min_rad_s']:g})")
    if "start_sign" in o and o["start_sign"] not in (1, -1):
        raise ScenarioError(f"{src}: input.start_sign: must be 1 or -1, got {o['start_sign']}")
    if kind == "prbs":
        order = o.get("order", 10)
        if order not in _LFSR_TAPS:
            raise ScenarioError(f"{src}: input.order: must be 3..16, got {order}")
        if o.get("seed", 1) % (2**order) == 0:
            raise ScenarioError(f"{src}: input.seed: must be non-zero modulo 2**order")
    return o


def _check_timing(src: str, inp: InputProfile, fs: float) -> None:
    """Periods of at least one sample per half period / bit, frequencies below Nyquist."""
    o = inp.options
    for k, n_min in (("period_s", 2.0), ("bit_period_s", 1.0)):
        if k in o and o[k] * fs < n_min - 1e-9:
            raise ScenarioError(
                f"{src}: input.{k}: must be >= {n_min / fs:g} s ({n_min:g} sample(s) at {fs:g} Hz), got {o[k]:g}"
            )
    for k in ("frequency_hz", "f1_hz"):
        if k in o and o[k] > fs / 2:
            raise ScenarioError(f"{src}: input.{k}: must be <= {fs / 2:g} Hz (Nyquist at {fs:g} Hz), got {o[k]:g}")


def _parse_input(src: str, d: Any, base: Path | None) -> InputProfile:
    o = _check_input(src, d)
    kind = d["kind"]
    file_data = None
    if kind == "file":
        p = Path(o["path"])
        if not p.is_absolute() and base is not None:
            p = base / p
        file_data = _read_input_csv(src, p)
        o["path"] = str(p)
    return InputProfile(kind=kind, options=o, file_data=file_data)


def _read_input_csv(src: str, path: Path) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    import pandas as pd

    try:
        df = pd.read_csv(path)
    except FileNotFoundError:
        raise ScenarioError(f"{src}: input.path: file not found: {path}") from None
    except Exception as exc:  # noqa: BLE001 - any parse failure is a user error here
        raise ScenarioError(f"{src}: input.path: cannot read {path}: {exc}") from None
    for col in ("t", "omega_cmd"):
        if col not in df.columns:
            raise ScenarioError(f"{src}: input.path: {path} lacks column '{col}'")
    t = df["t"].to_numpy(dtype=float)
    w = df["omega_cmd"].to_numpy(dtype=float)
    if t.size < 2 or not np.all(np.isfinite(t)) or not np.all(np.isfinite(w)):
        raise ScenarioError(f"{src}: input.path: {path}: need >= 2 finite rows of t, omega_cmd")
    if np.any(np.diff(t) <= 0):
        row = int(np.argmax(np.diff(t) <= 0)) + 2
        raise ScenarioError(f"{src}: input.path: {path}: column 't' not increasing at row {row}")
    return t, w


def _parse_segments(src: str, segs: Any, params: Any) -> tuple[Segment, ...]:
    if not isinstance(segs, list) or not segs:
        raise ScenarioError(f"{src}: segment: need at least one [[segment]]")
    from ..params import default_params

    p = default_params() if params is None else params
    out = []
    allowed = {"duration_s", "condition", "leak_volts", "friction_volts", "ramp"}
    for i, s in enumerate(segs):
        where = f"segment[{i}]."
        if not isinstance(s, Mapping):
            raise ScenarioError(f"{src}: segment[{i}]: must be a table")
        _check_keys(src, where, s, allowed)
        if "duration_s" not in s:
            raise ScenarioError(f"{src}: {where}duration_s: missing")
        dur = _num(src, where + "duration_s", s["duration_s"], positive=True)
        cond = s.get("condition")
        if cond is not None:
            if isinstance(cond, bool) or not isinstance(cond, int):
                raise ScenarioError(f"{src}: {where}condition: must be an integer 1..{p.n_modes}, got {cond!r}")
            if "leak_volts" in s or "friction_volts" in s:
                raise ScenarioError(f"{src}: {where}condition: give either condition or leak_volts/friction_volts")
            try:
                lv, fv = p.condition(cond).valve_volts
            except ParameterError:
                raise ScenarioError(f"{src}: {where}condition: must be 1..{p.n_modes}, got {cond}") from None
        else:
            lv = _num(src, where + "leak_volts", s.get("leak_volts", NORMAL_LEAK_VOLTS))
            fv = _num(src, where + "friction_volts", s.get("friction_volts", NORMAL_FRICTION_VOLTS))
            for k, v in (("leak_volts", lv), ("friction_volts", fv)):
                if not 0.0 <= v <= 10.0:
                    raise ScenarioError(f"{src}: {where}{k}: must be in 0..10 V, got {v:g}")
        ramp = s.get("ramp", False)
        if not isinstance(ramp, bool):
            raise ScenarioError(f"{src}: {where}ramp: must be true or false, got {ramp!r}")
        if ramp and i == 0:
            raise ScenarioError(f"{src}: {where}ramp: the first segment has no previous segment to ramp from")
        out.append(Segment(duration_s=dur, leak_volts=lv, friction_volts=fv, ramp=ramp, condition=cond))
    return tuple(out)


def scenario_from_dict(
    data: Mapping[str, Any], source: str = "<dict>", base: Path | None = None, params: Any = None
) -> Scenario:
    """Build a :class:`Scenario` from a parsed TOML mapping (validated).

    Parameters
    ----------
    data : mapping
        Tables ``scenario`` (optional), ``input``, ``segment`` (array), ``rig`` (optional) and
        ``sensor_fault`` (optional array, :mod:`ehafdd.scenarios.faults`) and ``disturbance``
        (optional array, :mod:`ehafdd.scenarios.disturbances`).
    source : str
        Name used in error messages.
    base : Path, optional
        Folder for relative ``input.path``.
    params : EHAParams, optional
        Parameter set whose Table 4-3 valve voltages resolve ``condition`` (defaults: thesis).
    """
    _check_keys(source, "", data, {"scenario", "input", "segment", "rig", "sensor_fault", "disturbance"})
    meta = data.get("scenario", {})
    if not isinstance(meta, Mapping):
        raise ScenarioError(f"{source}: scenario: must be a table")
    _check_keys(source, "scenario.", meta, {"name", "description", "sample_rate_hz"})
    name = meta.get("name", Path(source).stem if source and not source.startswith("<") else "scenario")
    if not isinstance(name, str):
        raise ScenarioError(f"{source}: scenario.name: must be a string")
    desc = meta.get("description", "")
    if not isinstance(desc, str):
        raise ScenarioError(f"{source}: scenario.description: must be a string")
    fs = _num(source, "scenario.sample_rate_hz", meta.get("sample_rate_hz", 1e4), positive=True)
    if not SAMPLE_RATE_RANGE_HZ[0] <= fs <= SAMPLE_RATE_RANGE_HZ[1]:
        lo, hi = SAMPLE_RATE_RANGE_HZ
        raise ScenarioError(f"{source}: scenario.sample_rate_hz: must be in [{lo:g}, {hi:g}] Hz, got {fs:g}")
    inp = _parse_input(source, data.get("input"), base)
    segs = _parse_segments(source, data.get("segment"), params)
    rig = data.get("rig", {})
    if not isinstance(rig, Mapping):
        raise ScenarioError(f"{source}: rig: must be a table")
    for k, v in rig.items():
        from ..params import RIG_CONSTANT_NAMES, suggest

        if k not in RIG_CONSTANT_NAMES:
            raise ScenarioError(f"{source}: rig.{k}: unknown key{suggest(k, RIG_CONSTANT_NAMES)}")
        _num(source, f"rig.{k}", v, nonneg=True)
    sc = Scenario(
        name=name,
        input=inp,
        segments=segs,
        sample_rate_hz=fs,
        description=desc,
        source=source,
        rig=dict(rig),
        sensor_faults=parse_sensor_faults(source, data.get("sensor_fault")),
        disturbances=parse_disturbances(source, data.get("disturbance")),
    )
    if sc.n_samples < 3:
        raise ScenarioError(f"{source}: segment: total duration {sc.duration_s:g} s gives fewer than 3 samples")
    _check_time_scales(source, inp, fs)
    if inp.kind == "file":
        ft = inp.file_data[0]  # type: ignore[index]
        if ft[0] > 0 or ft[-1] < (sc.n_samples - 1) / fs:
            raise ScenarioError(
                f"{source}: input.path: file covers {ft[0]:g}..{ft[-1]:g} s, scenario needs 0..{sc.duration_s:g} s"
            )
    return sc


def _check_time_scales(source: str, inp: InputProfile, fs: float) -> None:
    """Refuse input time scales the sampling cannot resolve (a half period or a bit shorter than
    one sample, a frequency above Nyquist): such a profile is a typing error, not a test."""
    o = inp.options
    limits = {"period_s": 2.0 / fs, "bit_period_s": 1.0 / fs}
    for k, low in limits.items():
        if k in o and float(o[k]) < low:
            raise ScenarioError(f"{source}: input.{k}: {float(o[k]):g} s is shorter than the sampling resolves "
                                f"(at least {low:g} s at {fs:g} Hz)")  # fmt: skip
    for k in ("frequency_hz", "f1_hz"):
        if k in o and float(o[k]) > fs / 2:
            raise ScenarioError(f"{source}: input.{k}: {float(o[k]):g} Hz is above the Nyquist frequency "
                                f"{fs / 2:g} Hz")  # fmt: skip


def _builtin_dir() -> Any:
    return resources.files(__name__)


def builtin_scenarios() -> list[str]:
    """Names of the scenarios shipped with the package (``test1``, ``test2-1`` .. ``test2-9``, ``test3``)."""
    names = [p.name[:-5] for p in _builtin_dir().iterdir() if p.name.endswith(".toml")]

    def key(n: str) -> tuple[str, int]:
        head, _, tail = n.partition("-")
        return (head, int(tail) if tail.isdigit() else -1)

    return sorted(names, key=key)


def load_scenario(name_or_path: str | Path | Scenario | Mapping[str, Any], params: Any = None) -> Scenario:
    """Load a built-in scenario by name or a scenario TOML file.

    Parameters
    ----------
    name_or_path : str or Path or Scenario or mapping
        A name of :func:`builtin_scenarios` or a path to a ``.toml`` file (a Scenario is
        returned unchanged, a mapping goes to :func:`scenario_from_dict`).
    params : EHAParams, optional
        Resolves ``condition = n`` to Table 4-3 valve voltages (default: thesis values).

    Raises
    ------
    ScenarioError
        Unknown name, unreadable file, or invalid content (the message names the key).

    Examples
    --------
    >>> sc = load_scenario("test1")
    >>> sc.duration_s, sc.n_samples
    (9.0, 90000)
    """
    if isinstance(name_or_path, Scenario):
        return name_or_path
    if isinstance(name_or_path, Mapping):
        return scenario_from_dict(name_or_path, params=params)
    if not isinstance(name_or_path, str | Path):
        raise ScenarioError(
            f"scenario: expected a built-in name, a path, a Scenario or a mapping, got {type(name_or_path).__name__}"
        )
    s = str(name_or_path)
    builtin = _builtin_dir() / f"{s}.toml"
    if not s.endswith(".toml") and "/" not in s and len(s) < 200 and builtin.is_file():
        text = builtin.read_text(encoding="utf-8")
        src, base = f"<builtin:{s}>", None
    else:
        path = Path(s)
        try:
            exists = path.is_file()
        except (OSError, ValueError):
            exists = False
        if not exists:
            shown = s if len(s) <= 80 else s[:77] + "..."
            raise ScenarioError(
                f"scenario {shown!r}: not a built-in name ({', '.join(builtin_scenarios())}) nor an existing file"
            )
        try:
            text = path.read_text(encoding="utf-8")
        except OSError as exc:
            raise ScenarioError(f"{path}: cannot read: {exc}") from None
        src, base = str(path), path.parent
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(f"{src}: invalid TOML: {exc}") from None
    sc = scenario_from_dict(data, source=src, base=base, params=params)
    if src.startswith("<builtin:") and "name" not in data.get("scenario", {}):
        sc = sc.replace(name=s)
    return sc


def steps_scenario(
    conditions: Sequence[int] | Sequence[tuple[float, float]],
    segment_s: float = 1.0,
    amplitude_rad_s: float = 106.81,
    period_s: float = 2.0,
    name: str = "steps",
    params: Any = None,
) -> Scenario:
    """A fixed-amplitude step scenario over a list of conditions (numbers or (leak V, friction V))."""
    segs: list[dict[str, Any]] = []
    for c in conditions:
        if isinstance(c, tuple):
            segs.append({"duration_s": segment_s, "leak_volts": float(c[0]), "friction_volts": float(c[1])})
        else:
            segs.append({"duration_s": segment_s, "condition": int(c)})
    data = {
        "scenario": {"name": name},
        "input": {"kind": "steps", "amplitude_rad_s": amplitude_rad_s, "period_s": period_s},
        "segment": segs,
    }
    return scenario_from_dict(data, source=f"<{name}>", params=params)
