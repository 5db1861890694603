"""Typed results of the Chapter 6 reproduction, serialised to the ``ehafdd.reproduce/1`` schema.

:class:`ReproductionSummary` is what :func:`ehafdd.experiments.reproduce` returns as
``ReproductionResult.summary`` and what ``summary.json`` holds: run settings
(:class:`RunMeta`) and, per test, measurement kind and strategy, one :class:`TestScores`
(Tests 1 and 2) or :class:`Test3Scores` (Test 3).  ``to_dict()`` gives the JSON-ready form
(NumPy arrays kept; :func:`jsonable` turns them into lists and non-finite floats into
``null``), ``from_dict()`` reads it back: a missing key is ``None`` (the entry does not have
it), a ``null`` is NaN (the value was not finite).  Keys this version does not know are kept
in ``extra`` and written back unchanged, so that later versions may add keys (the schema
grows, it never renames).

The key names and their meaning are listed in the :mod:`ehafdd.experiments` docstring.

Examples
--------
>>> s = ReproductionSummary.from_dict({"schema": SCHEMA, "meta": {"seeds": 1},
...     "test1": {"unfiltered": {"imm-ekf": {"accuracy": 0.5, "rmse": {"position_m": None}}}}})
>>> e = s.entry("test1", "unfiltered", "imm-ekf")
>>> e.accuracy, e.rmse, e.confusion is None
(0.5, {'position_m': nan}, True)
>>> jsonable(s.to_dict())["test1"]["unfiltered"]["imm-ekf"]
{'accuracy': 0.5, 'rmse': {'position_m': None}}
"""

from __future__ import annotations

import dataclasses
import json
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, ClassVar, TypeVar

import numpy as np
from numpy.typing import NDArray

from ..errors import EhafddError

__all__ = [
    "SCHEMA",
    "TESTS",
    "ConditionChange",
    "ConsistencyScores",
    "DXScores",
    "ThesisValues",
    "TestScores",
    "Test3Scores",
    "MeasurementNoise",
    "RunMeta",
    "ReproductionSummary",
    "jsonable",
]

#: Schema name and version of ``summary.json``.
SCHEMA = "ehafdd.reproduce/1"
#: The Chapter 6 tests, in report order.
TESTS = ("test1", "test2", "test3")

_R = TypeVar("_R", bound="_Record")


class SummaryError(EhafddError, ValueError):
    """A summary does not follow the ``ehafdd.reproduce/1`` schema."""


def jsonable(obj: Any) -> Any:
    """``obj`` with NumPy types converted and non-finite floats as None (JSON null).

    Parameters
    ----------
    obj : Any
        Nested dicts, lists, tuples, arrays and scalars.

    Returns
    -------
    Any
        The same structure with plain Python types only.

    Examples
    --------
    >>> jsonable({"a": np.float64("nan"), "b": np.arange(2), "c": (np.int32(3), True)})
    {'a': None, 'b': [0, 1], 'c': [3, True]}
    """
    from .._json import jsonable as _one_encoder  # the one JSON encoder of ehafdd

    return _one_encoder(obj)


# --------------------------------------------------------------------------- field kinds


def _f(kind: str, key: str | None = None, record: type | None = None) -> Any:
    """An optional field of a record: ``kind`` says how it is read from / written to JSON."""
    return field(default=None, metadata={"kind": kind, "key": key, "record": record})


def _float(v: Any) -> float:
    return float("nan") if v is None else float(v)


def _load(meta: Mapping[str, Any], v: Any) -> Any:
    kind = meta["kind"]
    if kind == "float":
        return _float(v)
    if kind == "int":
        return int(v)
    if kind == "bool":
        return bool(v)
    if kind == "str":
        return str(v)
    if kind == "array":
        return np.asarray(np.nan if v is None else v, dtype=float)
    if kind == "floats":
        return tuple(_float(x) for x in v)
    if kind == "strs":
        return tuple(str(x) for x in v)
    if kind == "values":
        return {str(k): _float(x) for k, x in v.items()}
    if kind == "record":
        return meta["record"].from_dict(v)
    if kind == "records":
        return tuple(meta["record"].from_dict(x) for x in v)
    if kind == "record_map":
        return {str(k): meta["record"].from_dict(x) for k, x in v.items()}
    raise AssertionError(kind)  # pragma: no cover


def _dump(kind: str, v: Any) -> Any:
    if kind in ("float", "int", "bool", "str", "array"):
        return v
    if kind in ("floats", "strs"):
        return list(v)
    if kind == "values":
        return dict(v)
    if kind == "record":
        return v.to_dict()
    if kind == "records":
        return [x.to_dict() for x in v]
    if kind == "record_map":
        return {k: x.to_dict() for k, x in v.items()}
    raise AssertionError(kind)  # pragma: no cover


class _Record:
    """Mixin: ``to_dict`` / ``from_dict`` over the dataclass fields (``None`` = absent)."""

    extra: Mapping[str, Any]

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dict in the ``ehafdd.reproduce/1`` layout (absent fields left out).

        Returns
        -------
        dict
            Plain dict; NumPy arrays are kept (see :func:`jsonable`).
        """
        out: dict[str, Any] = {}
        for f in dataclasses.fields(self):  # type: ignore[arg-type]
            if f.name == "extra":
                continue
            v = getattr(self, f.name)
            if v is not None:
                out[f.metadata.get("key") or f.name] = _dump(f.metadata["kind"], v)
        out.update(self.extra)
        return out

    @classmethod
    def from_dict(cls: type[_R], data: Mapping[str, Any]) -> _R:
        """Read the record from its ``to_dict`` / JSON form.

        Parameters
        ----------
        data : mapping
            One block of ``summary.json`` (or of ``to_dict()``).

        Returns
        -------
        record
            Missing keys are None; unknown keys are kept in ``extra``.
        """
        if not isinstance(data, Mapping):
            raise SummaryError(f"{cls.__name__}: expected a mapping, got {type(data).__name__}")
        kw: dict[str, Any] = {}
        known = set()
        for f in dataclasses.fields(cls):  # type: ignore[arg-type]
            if f.name == "extra":
                continue
            key = f.metadata.get("key") or f.name
            known.add(key)
            if key in data:
                try:
                    kw[f.name] = _load(f.metadata, data[key])
                except (TypeError, ValueError, AttributeError) as exc:
                    raise SummaryError(f"{cls.__name__}.{key}: {exc}") from None
        kw["extra"] = {k: v for k, v in data.items() if k not in known}
        return cls(**kw)


# --------------------------------------------------------------------------- entry blocks


@dataclass(frozen=True, eq=False)
class ConditionChange(_Record):
    """One change of the true condition (a row of ``switches``).

    Parameters
    ----------
    time_s : float
        Time of the change [s].
    previous : int
        Condition before (0 = the run start); JSON key ``from``.
    condition : int
        Condition after; JSON key ``to``.
    extra : mapping
        Keys unknown to this version.
    """

    time_s: float | None = _f("float")
    previous: int | None = _f("int", key="from")
    condition: int | None = _f("int", key="to")
    extra: Mapping[str, Any] = field(default_factory=dict)


@dataclass(frozen=True, eq=False)
class DXScores(_Record):
    """DX-benchmark metrics (:class:`ehafdd.metrics.DXMetrics`), Monte Carlo mean.

    Parameters
    ----------
    true_detection_rate : float
        Share of faulty samples flagged as faulty.
    false_alarm_rate : float
        Share of normal samples flagged as faulty.
    isolation_accuracy : float
        Share of detected faulty samples given the right condition.
    mean_detection_delay_s : float
        Mean delay to the first detection after a fault starts [s].
    detection_delays_s : ndarray
        Each detection delay [s].
    extra : mapping
        Keys unknown to this version.
    """

    true_detection_rate: float | None = _f("float")
    false_alarm_rate: float | None = _f("float")
    isolation_accuracy: float | None = _f("float")
    mean_detection_delay_s: float | None = _f("float")
    detection_delays_s: NDArray[np.float64] | None = _f("array")
    extra: Mapping[str, Any] = field(default_factory=dict)


@dataclass(frozen=True, eq=False)
class ConsistencyScores(_Record):
    """NEES of the combined estimate and NIS of the true-mode filter (mean and std over seeds).

    Parameters
    ----------
    nis_dof : int
        Degrees of freedom of the NIS (the measurement dimension).
    nis_band_95 : tuple of float
        Single-sample 95 % chi-square interval of the NIS.
    nees_mean, nees_mean_std : float
        Mean NEES and its std over seeds.
    nees_median, nees_median_std : float
        Median NEES and its std over seeds.
    nees_in_band, nees_in_band_std : float
        Share of samples inside the 95 % band, and its std.
    nis_mean, nis_mean_std : float
        Mean NIS and its std over seeds.
    nis_median, nis_median_std : float
        Median NIS and its std over seeds.
    nis_in_band, nis_in_band_std : float
        Share of samples inside the 95 % band, and its std.
    nees_dof : int
        Degrees of freedom of the NEES (4 states).
    nees_band_95 : tuple of float
        Single-sample 95 % chi-square interval of the NEES.
    extra : mapping
        Keys unknown to this version.

    References
    ----------
    NEES/NIS as in Bar-Shalom, Li and Kirubarajan, *Estimation with Applications to Tracking
    and Navigation* (2001), Section 5.4; the combined covariance is eq. (3-27) of the thesis.
    """

    nis_dof: int | None = _f("int")
    nis_band_95: tuple[float, ...] | None = _f("floats")
    nees_mean: float | None = _f("float")
    nees_mean_std: float | None = _f("float")
    nees_median: float | None = _f("float")
    nees_median_std: float | None = _f("float")
    nees_in_band: float | None = _f("float")
    nees_in_band_std: float | None = _f("float")
    nis_mean: float | None = _f("float")
    nis_mean_std: float | None = _f("float")
    nis_median: float | None = _f("float")
    nis_median_std: float | None = _f("float")
    nis_in_band: float | None = _f("float")
    nis_in_band_std: float | None = _f("float")
    nees_dof: int | None = _f("int")
    nees_band_95: tuple[float, ...] | None = _f("floats")
    extra: Mapping[str, Any] = field(default_factory=dict)


@dataclass(frozen=True, eq=False)
class ThesisValues(_Record):
    """The thesis values an entry is compared with (where the thesis prints them).

    Parameters
    ----------
    table : str
        Confusion-matrix table (e.g. ``"Table 6-6"``).
    confusion : ndarray, shape (9, 9)
        Thesis confusion matrix (rows = model, columns = true condition).
    correct_mode_probability : ndarray, shape (9,)
        Its diagonal.
    mean_correct_probability : float
        Mean of the diagonal.
    rmse_table : str
        RMSE table (Tables 6-9, 6-13).
    rmse : dict
        ``{state: RMSE}``.
    figures : str
        Test 3: the figures the thesis shows instead of tables.
    peak_leak_volts : dict
        Test 3: leakage level [V] at which each leakage mode peaks.
    extra : mapping
        Keys unknown to this version.

    References
    ----------
    Tables 6-6..6-19 (confusion), 6-9 and 6-13 (RMSE), Figures 6-44..6-49 (Test 3), via
    :mod:`ehafdd.reference`.
    """

    table: str | None = _f("str")
    confusion: NDArray[np.float64] | None = _f("array")
    correct_mode_probability: NDArray[np.float64] | None = _f("array")
    mean_correct_probability: float | None = _f("float")
    rmse_table: str | None = _f("str")
    rmse: dict[str, float] | None = _f("values")
    figures: str | None = _f("str")
    peak_leak_volts: dict[str, float] | None = _f("values")
    extra: Mapping[str, Any] = field(default_factory=dict)


@dataclass(frozen=True, eq=False)
class TestScores(_Record):
    """Scores of one strategy on Test 1 or Test 2 with one measurement kind (MC mean over seeds).

    Parameters
    ----------
    confusion, confusion_std : ndarray, shape (n, n)
        Mean raw mode probability per model (row) and true condition (column), and its std.
    accuracy, accuracy_std : float
        Argmax decision accuracy of the smoothed probabilities, and its std.
    accuracy_hysteresis : float
        The same with a hysteresis margin.
    mean_correct_probability, mean_correct_probability_std : float
        Mean of the confusion diagonal, and its std.
    correct_mode_probability_steady : ndarray, shape (n,)
        Diagonal leaving out a window after every change and input reversal.
    mean_correct_probability_steady : float
        Its mean.
    false_alarm_rate : float
        Share of steady normal-running samples whose decision is not Normal.
    detection_delay_s, detection_delay_s_std : ndarray
        Detection delay per condition change [s] (NaN: not reached), and its std.
    isolation_delay_s, isolation_delay_s_std : ndarray
        Isolation delay per condition change [s], and its std.
    runtime_s : float
        Diagnosis run time of the entry [s] (timing, not compared between runs).
    correct_mode_probability_by_step : ndarray, shape (n, steps)
        Test 2: mean correct-mode probability per input step of each single-condition run.
    correct_mode_probability, correct_mode_probability_std : ndarray, shape (n,)
        Confusion diagonal, and its std.
    rmse, rmse_std : dict
        RMSE of the combined estimate against the measurements per state, and its std.
    rmse_true : dict
        RMSE against the simulator's true states.
    consistency : ConsistencyScores
        NEES / NIS scores.
    switches : tuple of ConditionChange
        The condition changes the delays refer to.
    step_speed_rad_s : ndarray
        Test 2: mean ``|command speed|`` of each input step [rad/s].
    dx : DXScores
        DX-benchmark metrics.
    seeds : int
        Number of Monte Carlo runs.
    thesis : ThesisValues
        Thesis values of the same entry.
    extra : mapping
        Keys unknown to this version.

    References
    ----------
    Sections 6.1 (Test 1) and 6.2 (Test 2) of the thesis; Tables 6-6..6-19.
    """

    __test__: ClassVar[bool] = False  # not a pytest test class

    confusion: NDArray[np.float64] | None = _f("array")
    confusion_std: NDArray[np.float64] | None = _f("array")
    accuracy: float | None = _f("float")
    accuracy_std: float | None = _f("float")
    accuracy_hysteresis: float | None = _f("float")
    mean_correct_probability: float | None = _f("float")
    mean_correct_probability_std: float | None = _f("float")
    correct_mode_probability_steady: NDArray[np.float64] | None = _f("array")
    mean_correct_probability_steady: float | None = _f("float")
    false_alarm_rate: float | None = _f("float")
    detection_delay_s: NDArray[np.float64] | None = _f("array")
    detection_delay_s_std: NDArray[np.float64] | None = _f("array")
    isolation_delay_s: NDArray[np.float64] | None = _f("array")
    isolation_delay_s_std: NDArray[np.float64] | None = _f("array")
    runtime_s: float | None = _f("float")
    correct_mode_probability_by_step: NDArray[np.float64] | None = _f("array")
    correct_mode_probability: NDArray[np.float64] | None = _f("array")
    correct_mode_probability_std: NDArray[np.float64] | None = _f("array")
    rmse: dict[str, float] | None = _f("values")
    rmse_std: dict[str, float] | None = _f("values")
    rmse_true: dict[str, float] | None = _f("values")
    consistency: ConsistencyScores | None = _f("record", record=ConsistencyScores)
    switches: tuple[ConditionChange, ...] | None = _f("records", record=ConditionChange)
    step_speed_rad_s: NDArray[np.float64] | None = _f("array")
    dx: DXScores | None = _f("record", record=DXScores)
    seeds: int | None = _f("int")
    thesis: ThesisValues | None = _f("record", record=ThesisValues)
    extra: Mapping[str, Any] = field(default_factory=dict)


@dataclass(frozen=True, eq=False)
class Test3Scores(_Record):
    """Scores of one strategy on Test 3 (growing leakage) with one measurement kind.

    Parameters
    ----------
    mode_probability_mean_by_segment, mode_probability_mean_by_segment_std : ndarray, shape (13, n)
        Mean mode probability per leakage level (MC mean), and its std.
    leak_volts : tuple of float
        Leakage valve level of each segment [V] (Table 6-20).
    segment_edges_s : ndarray, shape (14,)
        Segment edges [s].
    peak_leak_volts : dict
        Level [V] at which each leakage mode's mean probability peaks.
    decision_switches_per_s_by_segment : ndarray, shape (13,)
        Argmax changes of the smoothed probabilities per second.
    raw_decision_switches_per_s_by_segment : ndarray, shape (13,)
        The same for the raw probabilities.
    rmse : dict
        RMSE against the measurements per state.
    runtime_s : float
        Diagnosis run time [s] (timing).
    samples : int
        Samples per run.
    seeds : int
        Number of Monte Carlo runs.
    thesis : ThesisValues
        The thesis figures and peaks.
    extra : mapping
        Keys unknown to this version.

    References
    ----------
    Section 6.3 of the thesis: Table 6-20, Figures 6-44..6-49.
    """

    __test__: ClassVar[bool] = False  # not a pytest test class

    mode_probability_mean_by_segment: NDArray[np.float64] | None = _f("array")
    mode_probability_mean_by_segment_std: NDArray[np.float64] | None = _f("array")
    leak_volts: tuple[float, ...] | None = _f("floats")
    segment_edges_s: NDArray[np.float64] | None = _f("array")
    peak_leak_volts: dict[str, float] | None = _f("values")
    decision_switches_per_s_by_segment: NDArray[np.float64] | None = _f("array")
    raw_decision_switches_per_s_by_segment: NDArray[np.float64] | None = _f("array")
    rmse: dict[str, float] | None = _f("values")
    runtime_s: float | None = _f("float")
    samples: int | None = _f("int")
    seeds: int | None = _f("int")
    thesis: ThesisValues | None = _f("record", record=ThesisValues)
    extra: Mapping[str, Any] = field(default_factory=dict)


@dataclass(frozen=True, eq=False)
class MeasurementNoise(_Record):
    """R used for one measurement kind (first seed).

    Parameters
    ----------
    svsf_diag : ndarray, shape (4,)
        Diagonal of the SVSF R [x, v, a, dP] (the EKF uses entries 0 and 3).
    extra : mapping
        Keys unknown to this version.

    References
    ----------
    Eq. (6-8) of the thesis and the printed R of Section 6.1.
    """

    svsf_diag: NDArray[np.float64] | None = _f("array")
    extra: Mapping[str, Any] = field(default_factory=dict)


@dataclass(frozen=True, eq=False)
class RunMeta(_Record):
    """Settings of a reproduction run (``meta`` of ``summary.json``).

    Parameters
    ----------
    ehafdd_version : str
        Package version that produced the run.
    tests : tuple of str
        Tests run.
    seeds : int
        Monte Carlo runs.
    seed0 : int
        First seed.
    quick : bool
        Quick (time-scaled) version.
    time_scale : float
        Factor applied to every scenario duration.
    plant : str
        Plant simulated (``rig``).
    params : str
        Parameter file (source or name).
    r_source : str
        Where R came from (eq. 6-8 on the data, or the printed Section 6.1 values).
    measurement_noise : dict of MeasurementNoise
        R per measurement kind.
    hold_s : float
        Decision persistence of the delay metrics [s].
    settle_s : float
        Transient left out of the false-alarm rate [s].
    hysteresis : float
        Probability margin of the hysteresis accuracy.
    steady_window_s : float
        Window left out of the steady correct-mode probability [s].
    fast : bool
        Compiled IMM fast path used.
    bank : str
        Interacting (IMM) or non-interacting bank.
    wall_time_s : float
        Wall time of the run [s] (experiments and report).
    extra : mapping
        Keys unknown to this version.

    References
    ----------
    R by eq. (6-8) of the thesis on the segment of Figure 6-3, or the printed Section 6.1 values.
    """

    ehafdd_version: str | None = _f("str")
    tests: tuple[str, ...] | None = _f("strs")
    seeds: int | None = _f("int")
    seed0: int | None = _f("int")
    quick: bool | None = _f("bool")
    time_scale: float | None = _f("float")
    plant: str | None = _f("str")
    params: str | None = _f("str")
    r_source: str | None = _f("str")
    measurement_noise: dict[str, MeasurementNoise] | None = _f("record_map", record=MeasurementNoise)
    hold_s: float | None = _f("float")
    settle_s: float | None = _f("float")
    hysteresis: float | None = _f("float")
    steady_window_s: float | None = _f("float")
    fast: bool | None = _f("bool")
    bank: str | None = _f("str")
    wall_time_s: float | None = _f("float")
    extra: Mapping[str, Any] = field(default_factory=dict)


Entry = TestScores | Test3Scores


@dataclass(frozen=True, eq=False)
class ReproductionSummary:
    """The whole summary: run settings and every scored entry.

    Parameters
    ----------
    meta : RunMeta
        Run settings.
    tests : dict
        ``{test: {measurement: {strategy: TestScores | Test3Scores}}}`` in run order.
    schema : str
        Schema name and version (:data:`SCHEMA`).
    extra : mapping
        Top-level keys unknown to this version.
    """

    meta: RunMeta = field(default_factory=RunMeta)
    tests: Mapping[str, Mapping[str, Mapping[str, Entry]]] = field(default_factory=dict)
    schema: str = SCHEMA
    extra: Mapping[str, Any] = field(default_factory=dict)

    def entries(self, test: str | None = None) -> Iterator[tuple[str, str, str, Entry]]:
        """Every scored entry as ``(test, measurement, strategy, entry)``, in report order.

        Parameters
        ----------
        test : str, optional
            Only this test.

        Yields
        ------
        tuple
            ``(test, measurement, strategy, entry)``.
        """
        for t in TESTS:
            if test is not None and t != test:
                continue
            for meas, by_strat in self.tests.get(t, {}).items():
                for strat, entry in by_strat.items():
                    yield t, meas, strat, entry

    def entry(self, test: str, measurement: str, strategy: str) -> Entry | None:
        """One entry, or None if the run did not score it.

        Parameters
        ----------
        test : str
            ``test1``, ``test2`` or ``test3``.
        measurement : str
            ``unfiltered`` or ``filtered``.
        strategy : str
            Strategy name.

        Returns
        -------
        TestScores or Test3Scores or None
        """
        return self.tests.get(test, {}).get(measurement, {}).get(strategy)

    def to_dict(self) -> dict[str, Any]:
        """The ``summary.json`` layout: ``schema``, ``meta``, then the tests run.

        Returns
        -------
        dict
            JSON-ready after :func:`jsonable`.
        """
        out: dict[str, Any] = {"schema": self.schema, "meta": self.meta.to_dict()}
        for test in TESTS:
            if test in self.tests:
                out[test] = {m: {s: e.to_dict() for s, e in by.items()} for m, by in self.tests[test].items()}
        out.update(self.extra)
        return out

    def to_json(self) -> str:
        """``summary.json`` text (indent 1, non-finite numbers as null).

        Returns
        -------
        str
        """
        return json.dumps(jsonable(self.to_dict()), indent=1) + "\n"

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> ReproductionSummary:
        """Read a summary (``to_dict()`` output or parsed ``summary.json``).

        Parameters
        ----------
        data : mapping
            The summary.

        Returns
        -------
        ReproductionSummary

        Raises
        ------
        SummaryError
            If the schema is not ``ehafdd.reproduce/1`` or a block has the wrong type.
        """
        if not isinstance(data, Mapping):
            raise SummaryError(f"summary: expected a mapping, got {type(data).__name__}")
        schema = data.get("schema", SCHEMA)
        if schema != SCHEMA:
            raise SummaryError(f"summary: schema {schema!r} is not {SCHEMA!r}")
        tests: dict[str, dict[str, dict[str, Entry]]] = {}
        for test in TESTS:
            if test not in data:
                continue
            rec: type[TestScores] | type[Test3Scores] = Test3Scores if test == "test3" else TestScores
            by_meas = data[test]
            if not isinstance(by_meas, Mapping) or not all(isinstance(v, Mapping) for v in by_meas.values()):
                raise SummaryError(f"summary: {test} must map measurement -> strategy -> entry")
            tests[test] = {m: {s: rec.from_dict(e) for s, e in by.items()} for m, by in by_meas.items()}
        extra = {k: v for k, v in data.items() if k not in ("schema", "meta", *TESTS)}
        return cls(meta=RunMeta.from_dict(data.get("meta", {})), tests=tests, schema=SCHEMA, extra=extra)

    @classmethod
    def read(cls, path: str | Path) -> ReproductionSummary:
        """Read ``summary.json``.

        Parameters
        ----------
        path : path-like
            The file.

        Returns
        -------
        ReproductionSummary
        """
        p = Path(path)
        try:
            data = json.loads(p.read_text("utf-8"))
        except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
            raise SummaryError(f"{p}: cannot read the summary: {exc}") from None
        return cls.from_dict(data)

    def replace(self, **changes: Any) -> ReproductionSummary:
        """Copy with some fields replaced.

        Parameters
        ----------
        **changes
            Field values (``meta``, ``tests``, ``schema``, ``extra``).

        Returns
        -------
        ReproductionSummary
        """
        return dataclasses.replace(self, **changes)
