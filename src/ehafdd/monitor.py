"""Streaming condition monitoring: validated chunks -> IMM bank -> condition changes + decimated output.

The pipeline of ``ehafdd monitor``, usable from Python:

1. chunks of a log (:func:`ehafdd.io.iter_log_chunks`, :func:`ehafdd.io.iter_csv_follow`),
   validated, canonical columns, SI units;
2. :meth:`ehafdd.imm.IMMRunner.process`: causal measurements (backward differences and a
   causal Butterworth with carried state), the mode-filter bank (numba fast path), the
   200-sample smoothing and the decision rule (:func:`ehafdd.imm.decide`: a Schmitt
   trigger of ``hysteresis`` on the probability margin with an optional hold), all
   carrying their state from chunk to chunk, so the result is the batch run
   ``ehafdd.imm.diagnose(run, ...)`` with the same settings whatever the chunk size;
3. every change of the decision is a :class:`ChangeEvent` (time, from, to, smoothed
   probability of the new condition); a sample whose filters lost their likelihood is
   decided -1;
4. the diagnosis table (:data:`ehafdd.schema.DIAGNOSIS_COLUMNS`) at every
   ``decimate``-th sample of the whole stream to a Parquet file written row group by
   row group to a temporary file and renamed into place only when the stream ended
   normally (:class:`ProbabilityWriter`).

With a fixed-lag decision rule (``DecisionRule.lag_s``) every row and event is output
``lag_s`` after its sample, once its decision is final: a written row is never
rewritten, and at the end of the stream :meth:`ConditionMonitor.flush` outputs the rows
still held (:func:`run_monitor` calls it).

Memory is bounded by the chunk size: the carried state is the bank (n modes x 4 x 4),
the filter state of the measurements, the last ``smoothing_window - 1`` probabilities,
the decision trigger (with the rows held for a fixed lag) and at most one row group of
decimated output.
"""

from __future__ import annotations

import contextlib
import itertools
import os
from collections.abc import Callable, Iterable, Iterator, Mapping
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
from numpy.typing import NDArray

from ._atomic import AtomicWriter, remove_stale_temps, temp_path_for
from .defaults import DecisionRule, DiagnosisConfig, bank_parameters, r_window, resolve_noise
from .degradation import PrognosisEvent, SeverityMonitor
from .errors import DataError, EhafddError
from .imm import DEFAULT_HYSTERESIS, MISSING, SMOOTHING_WINDOW, BankSpec, IMMRunner, likelihood_status
from .schema import DIAGNOSE_SCHEMA, MONITOR_SCHEMA
from .severity import SEVERITY_COLUMNS
from .strategies import get_strategy

__all__ = [
    "ChangeEvent",
    "CheckEvent",
    "ConditionMonitor",
    "prepare_monitor",
    "read_head",
    "read_head_until",
    "MonitorSummary",
    "ProbabilityWriter",
    "run_monitor",
    "MONITOR_SCHEMA",
]


@dataclass(frozen=True)
class ChangeEvent:
    """A change of the decided condition.

    Attributes
    ----------
    t : float
        Time of the sample from which the new decision holds [s]: the sample at which the
        change was decided, or with a fixed lag (``DecisionRule.lag_s``) the first sample
        of its candidate run (the event is reported up to ``lag_s`` later).
    sample : int
        Its 0-based index in the stream.
    from_condition : int or None
        Previous decided condition (Table 6-4 number); None for the first decision.
    to_condition : int
        New decided condition (-1: unknown, e.g. the filters lost their likelihood).
    probability : float
        Smoothed probability of the new condition at that sample (NaN for -1).
    """

    t: float
    sample: int
    from_condition: int | None
    to_condition: int
    probability: float

    def to_dict(self) -> dict[str, Any]:
        """Plain dict (JSON-ready: a NaN probability becomes None)."""
        d = asdict(self)
        if d["probability"] != d["probability"]:
            d["probability"] = None
        return d


@dataclass(frozen=True)
class CheckEvent:
    """Start or end of a verdict of the checks: "unknown condition" (novelty) or a named sensor.

    Attributes
    ----------
    t : float
        Time of the first sample of the new state [s] (for an end: the first sample
        without the verdict).
    sample : int
        Its 0-based index in the stream.
    kind : {'unknown', 'sensor'}
        The novelty test (no condition of the bank fits) or the sensor-fault tests.
    state : {'start', 'end'}
    sensor : str
        The named sensor (``kind='sensor'``), ``""`` otherwise.
    test : str
        What the sensor-fault tests saw at the start (``inconsistent with p_a - p_b``,
        ``stuck``, ``noise``, ``glitch``, ``dropout``, ``off the charge pressure``);
        ``""`` for the novelty test and for ends.
    since : float
        For an end: the time the verdict started [s] (NaN for a start).
    """

    t: float
    sample: int
    kind: str
    state: str
    sensor: str = ""
    test: str = ""
    since: float = float("nan")

    def message(self) -> str:
        """One line for the console, e.g. ``unknown condition from t=1.2345 s``."""
        what = "unknown condition" if self.kind == "unknown" else f"sensor {self.sensor}"
        if self.state == "start":
            return f"{what}{': ' + self.test if self.test else ''} from t={self.t:.4f} s"
        return f"{what}: ended at t={self.t:.4f} s (from t={self.since:.4f} s)"

    def to_dict(self) -> dict[str, Any]:
        """Plain dict (JSON-ready: a NaN ``since`` becomes None), with ``event`` = ``'check'``."""
        d = {"event": "check", **asdict(self)}
        if d["since"] != d["since"]:
            d["since"] = None
        return d


#: What the sensor-fault tests saw, by test-name prefix (the ``test`` of a :class:`CheckEvent`).
_TEST_WORDS = (("dropout_", "dropout"), ("stuck_", "stuck"), ("consistency", "inconsistent with p_a - p_b"),
               ("floor_", "off the charge pressure"), ("glitch", "glitch"), ("noise_", "noise"))  # fmt: skip


class _Checks:
    """The sensor-fault and novelty tests of a stream, with their start/end events (carried state).

    The sensor-fault tests run on the input chunks (before the bank); their verdicts and the
    pump-speed command wait in a queue for the bank's output rows, which come out in order
    (with a fixed lag, later than their input).
    """

    def __init__(self, novelty: Any, isolation: Any, drop: bool, keep_consistency: bool):
        from .isolation import StreamingIsolation
        from .novelty import StreamingNovelty

        self.novelty = None if novelty is None else StreamingNovelty(novelty)
        self.isolation = None if isolation is None else StreamingIsolation(isolation)
        self.drop = bool(drop)
        self.keep_consistency = keep_consistency
        self._om = np.empty(0)
        self._names = np.empty(0, dtype="<U8")
        self._words = np.empty(0, dtype=object)
        self.unknown_on: float | None = None
        self.sensor_on: tuple[str, float] | None = None
        self.unknown_samples = 0
        self.sensor_samples: dict[str, int] = {}
        self.n_unknown_events = 0
        self.n_sensor_events = 0

    def before(self, chunk: pd.DataFrame) -> pd.DataFrame:
        """Run the sensor-fault tests on the chunk; queue their verdicts; the chunk to diagnose (``drop``)."""
        om = chunk["omega_cmd"].to_numpy(dtype=float)
        self._om = np.concatenate([self._om, om])
        if self.isolation is None:
            return chunk
        from .isolation import drop_flagged

        iso = self.isolation.process(chunk)
        names = np.asarray(iso.sensor_fault)
        self._names = np.concatenate([self._names, names])
        self._words = np.concatenate([self._words, _test_words(iso.tests, names)])
        return drop_flagged(chunk, iso) if self.drop else chunk

    def after(self, res: Any, first_sample: int) -> tuple[Any, NDArray[np.str_] | None, list[CheckEvent]]:
        """The output rows ``res`` with the verdicts applied, the named sensors, and the events."""
        import dataclasses

        from .novelty import apply_checks

        m = int(np.asarray(res.decision).shape[0])
        om, self._om = self._om[:m], self._om[m:]
        names = words = None
        if self.isolation is not None:
            names, self._names = self._names[:m], self._names[m:]
            words, self._words = self._words[:m], self._words[m:]
        unknown = None
        if self.novelty is not None:
            unknown = self.novelty.unknown(res.nis, res.smoothed_probabilities, om)
        out = apply_checks(res, unknown, names, dropped=self.drop)
        if not self.keep_consistency:
            out = dataclasses.replace(out, nis=None, covariance=None)
        t = np.asarray(res.t, dtype=float)
        events: list[CheckEvent] = []
        if unknown is not None:
            self.unknown_samples += int(unknown.sum())
            prev = self.unknown_on is not None
            for k in np.flatnonzero(unknown != np.concatenate(([prev], unknown[:-1]))):
                if unknown[k]:
                    self.unknown_on = float(t[k])
                    self.n_unknown_events += 1
                    events.append(CheckEvent(float(t[k]), first_sample + int(k), "unknown", "start"))
                else:
                    assert self.unknown_on is not None
                    events.append(CheckEvent(float(t[k]), first_sample + int(k), "unknown", "end",
                                             since=self.unknown_on))  # fmt: skip
                    self.unknown_on = None
        if names is not None and words is not None:
            for name, c in zip(*np.unique(names[names != ""], return_counts=True), strict=True):
                self.sensor_samples[str(name)] = self.sensor_samples.get(str(name), 0) + int(c)
            cur = "" if self.sensor_on is None else self.sensor_on[0]
            prev_names = np.concatenate(([cur], names[:-1]))
            for k in np.flatnonzero(names != prev_names):
                if self.sensor_on is not None:
                    events.append(CheckEvent(float(t[k]), first_sample + int(k), "sensor", "end",
                                             sensor=self.sensor_on[0], since=self.sensor_on[1]))  # fmt: skip
                    self.sensor_on = None
                if names[k] != "":
                    self.sensor_on = (str(names[k]), float(t[k]))
                    self.n_sensor_events += 1
                    events.append(CheckEvent(float(t[k]), first_sample + int(k), "sensor", "start",
                                             sensor=str(names[k]), test=str(words[k])))  # fmt: skip
        return out, names, events

    def summary(self, n_samples: int) -> dict[str, Any]:
        """Counts of the checks that are on (the ``novelty`` / ``sensor_faults`` keys of the summary)."""
        out: dict[str, Any] = {}
        if self.novelty is not None:
            out["novelty"] = {"unknown_samples": self.unknown_samples,
                              "unknown_share": self.unknown_samples / n_samples if n_samples else 0.0,
                              "events": self.n_unknown_events}  # fmt: skip
        if self.isolation is not None:
            total = sum(self.sensor_samples.values())
            out["sensor_faults"] = {"samples": dict(self.sensor_samples),
                                    "flagged_share": total / n_samples if n_samples else 0.0,
                                    "events": self.n_sensor_events, "dropped": self.drop}  # fmt: skip
        return out


def _test_words(tests: pd.DataFrame, names: NDArray[np.str_]) -> NDArray[np.object_]:
    """What the tests of each row's named sensor saw (words of :data:`_TEST_WORDS`; ``""`` where none is named)."""
    words = np.full(names.shape[0], "", dtype=object)
    named = names != ""
    if not named.any():
        return words
    words[named] = "held after a test fired"
    for prefix, word in reversed(_TEST_WORDS):  # the first entry wins: assigned last
        for s in ("delta_p", "p_a", "p_b", "position"):
            cols = [c for c in tests.columns if c.startswith(prefix) and _test_sensor(c) in (s, "")]
            if not cols:
                continue
            fired = np.any(tests[cols].to_numpy(dtype=bool), axis=1)
            words[named & (names == s) & fired] = word
    return words


def _test_sensor(test: str) -> str:
    for s in ("delta_p", "p_a", "p_b", "position"):
        if test.endswith("_" + s) or f"_{s}_" in test:
            return s
    return {"consistency": "delta_p", "glitch": "position"}.get(test, "")


class ConditionMonitor:
    """Stateful chunk-by-chunk diagnosis with change detection (on :meth:`ehafdd.imm.IMMRunner.process`).

    With its defaults the concatenated decimated frames of :meth:`process` equal
    ``ehafdd.imm.diagnose(run, strategy).to_pandas()`` with the same settings, whatever
    the chunking (``decimate=1`` keeps every sample).

    Parameters
    ----------
    strategy : str
        A registered strategy (:func:`ehafdd.strategies.strategy_names`).
    params : EHAParams, optional
    filtered : bool
        Causal low-pass of the measurements (and the filtered R).
    cutoff_hz : float, optional
        Low-pass cut-off (default :data:`ehafdd.measurements.DEFAULT_CUTOFF_HZ`).
    hysteresis : float
        Probability margin of the decision's Schmitt trigger, 0 <= h < 1 (default 0.1,
        as :func:`ehafdd.imm.diagnose`).
    decimate : int
        Keep every ``decimate``-th sample of the stream in the frames of :meth:`process`
        (default 1: every sample; ``ehafdd monitor`` writes every 100th).
    hold : int
        The new condition must win by the margin for ``hold + 1`` consecutive samples
        before the decision changes (0: at once).
    interacting : bool
        IMM (True) or the non-interacting bank.
    fast : bool
        numba kernels (default) or the NumPy reference.
    missing : {'error', 'predict'}
        NaN position / dP: rejected, or masked per channel (derived channels over their
        difference stencil, :mod:`ehafdd.measurements`; all channels missing = a
        prediction-only step).  Counts in :meth:`missing_counts`.
    saturation, psi_shape : str, optional
        Strategy options (:class:`ehafdd.imm.BankSpec`); default the strategy's defaults.
    consistency : bool
        Also output ``var_<state>`` and ``nis_<i>``.
    smoothing_window : int
        Samples of the probability smoothing (200).
    severity : bool
        Also estimate fault severity (:class:`ehafdd.degradation.SeverityMonitor`): the
        ``leakage_pct``, ``leakage_pct_sd``, ``leakage_pct_ref``, ``leakage_pct_ref_sd``,
        ``friction_force_n`` and ``friction_force_sd_n`` columns, and prognosis events in
        :attr:`prognosis_events` after each chunk.
    thresholds : mapping, optional
        Prognosis thresholds ``{"leakage": %, "friction": N}`` (with ``severity``).
    rule : DecisionRule, optional
        The decision rule (:mod:`ehafdd.decision`), replacing ``hysteresis`` and ``hold``.
    levels : bool
        Also decide ``leakage_level`` and ``friction_level``.
    novelty : NoveltyConfig, optional
        The windowed-NIS novelty test (:class:`ehafdd.novelty.StreamingNovelty`): decision
        -1 and levels -1 where no condition of the bank fits, :class:`CheckEvent` starts and
        ends in :attr:`check_events`.  The per-mode NIS is computed for it; the ``var_`` /
        ``nis_`` columns appear only with ``consistency``.
    isolation : IsolationConfig, optional
        The sensor-fault tests (:class:`ehafdd.isolation.StreamingIsolation`): a
        ``sensor_fault`` column, decision -1 where a sensor is named (unless
        ``drop_flagged``), events in :attr:`check_events`.
    drop_flagged : bool
        Drop the flagged sensors' samples before the bank (:func:`ehafdd.isolation.drop_flagged`;
        needs ``isolation`` and ``missing='predict'``).

    See Also
    --------
    prepare_monitor : a monitor for a :class:`ehafdd.defaults.DiagnosisConfig` (the product default).
    """

    def __init__(
        self,
        strategy: str,
        params: Any = None,
        filtered: bool = False,
        cutoff_hz: float | None = None,
        hysteresis: float = DEFAULT_HYSTERESIS,
        decimate: int = 1,
        hold: int = 0,
        interacting: bool = True,
        fast: bool = True,
        missing: str = "error",
        saturation: str | None = None,
        psi_shape: str | None = None,
        consistency: bool = False,
        smoothing_window: int = SMOOTHING_WINDOW,
        severity: bool = False,
        thresholds: Mapping[str, float] | None = None,
        rule: DecisionRule | None = None,
        levels: bool = False,
        novelty: Any = None,
        isolation: Any = None,
        drop_flagged: bool = False,
    ):
        from .measurements import DEFAULT_CUTOFF_HZ
        from .params import default_params

        if not 0.0 <= hysteresis < 1.0:
            raise EhafddError(f"--hysteresis must be in [0, 1), got {hysteresis}")
        if decimate < 1:
            raise EhafddError(f"--decimate must be >= 1, got {decimate}")
        if hold < 0:
            raise EhafddError(f"--hold must be >= 0, got {hold}")
        if missing not in MISSING:
            raise EhafddError(f"--missing must be one of {', '.join(MISSING)}, got {missing!r}")
        if drop_flagged and (isolation is None or missing != "predict"):
            raise EhafddError("dropping flagged sensors needs the sensor-fault tests and missing='predict'")
        self.missing = missing
        self._checks = None if novelty is None and isolation is None else _Checks(novelty, isolation, drop_flagged,
                                                                                  consistency)  # fmt: skip
        #: Check events (novelty, named sensors) of the rows output by the last :meth:`process` / :meth:`flush`.
        self.check_events: list[CheckEvent] = []
        want: bool | str = True if consistency else ("nis" if novelty is not None else False)
        p = default_params() if params is None else params
        cut = DEFAULT_CUTOFF_HZ if cutoff_hz is None else float(cutoff_hz)
        opts = get_strategy(strategy).options(saturation=saturation, psi_shape=psi_shape)
        self.spec = BankSpec(strategy, p, filtered, **opts)
        self.runner = IMMRunner(self.spec, fast=fast, interacting=interacting, cutoff_hz=cut, missing=missing,  # type: ignore[arg-type]
                                consistency=want, hysteresis=hysteresis, hold=hold,
                                smoothing_window=smoothing_window, rule=rule, levels=levels)  # fmt: skip
        self.strategy = self.spec.strategy
        self.hysteresis = self.runner.hysteresis
        self.decimate = int(decimate)
        self.modes = np.asarray(self.spec.mode_numbers)
        self.hold = self.runner.hold
        self.rule = self.runner.rule
        self.n_samples = 0
        #: Rows output so far (with a fixed lag, ``lag`` fewer than :attr:`n_samples` until :meth:`flush`).
        self.n_output = 0
        #: Fixed lag of the decisions in samples (``rule.lag_s``): every output row is final this many samples late.
        self.lag = self.runner.lag
        #: Severity inputs (t, omega, position, dP) of the rows not output yet (under a fixed lag).
        self._held_rows: tuple[np.ndarray, ...] | None = None
        self._d0: int | None = None  # decision of the last row output
        self.severity = SeverityMonitor(p, thresholds=thresholds) if severity else None
        #: Prognosis events of the last processed chunk (with ``severity``).
        self.prognosis_events: list[PrognosisEvent] = []

    def missing_counts(self) -> dict[str, int]:
        """Masked samples per filter channel and prediction-only steps so far."""
        return self.runner.missing_counts()

    @property
    def n_lost(self) -> int:
        """Samples so far without a usable likelihood (decision -1)."""
        return self.runner.n_lost

    @property
    def decision(self) -> int | None:
        """Currently decided condition number (None before the first sample; -1: unknown or lost likelihood)."""
        return self.runner.decision if self._checks is None else self._d0

    def check_summary(self) -> dict[str, Any]:
        """Counts of the checks that are on: ``novelty`` and ``sensor_faults`` objects (empty when off)."""
        return {} if self._checks is None else self._checks.summary(self.n_output)

    def process(self, chunk: pd.DataFrame) -> tuple[list[ChangeEvent], pd.DataFrame]:
        """Diagnose the next validated chunk.

        Parameters
        ----------
        chunk : pandas.DataFrame
            Canonical columns ``t, omega_cmd, position_m, delta_p_pa`` (optional
            ``condition``), e.g. from :func:`ehafdd.io.iter_log_chunks`.

        Returns
        -------
        events : list of ChangeEvent
        decimated : pandas.DataFrame
            The diagnosis table (:data:`ehafdd.schema.DIAGNOSIS_COLUMNS`) at the kept
            samples (every ``decimate``-th of the stream).
        """
        n = len(chunk)
        if n == 0:
            raise DataError("empty chunk")
        if self.missing == "error" and all(c in chunk.columns for c in ("position_m", "delta_p_pa")):
            x = chunk["position_m"].to_numpy(dtype=float)
            dp = chunk["delta_p_pa"].to_numpy(dtype=float)
            bad = np.isnan(x) | np.isnan(dp) if np.isnan(x.min()) or np.isnan(dp.min()) else None  # min: NaN if any
            if bad is not None:
                raise DataError(
                    f"{int(bad.sum())} missing measurement(s), first at stream sample "
                    f"{self.n_samples + int(np.argmax(bad))}; use missing='predict' (--missing predict) to mask them"
                )
        self.n_samples += n
        if self._checks is not None:
            chunk = self._checks.before(chunk)  # the sensor-fault tests on the raw rows; flagged samples dropped
        res = self.runner.process(chunk)
        rows = None
        if self.severity is not None:  # its inputs as arrays: the held rows of res come first
            rows = tuple(chunk[c].to_numpy(dtype=float) for c in _SEVERITY_INPUTS)
            if self.lag and self._held_rows is not None:
                rows = tuple(np.concatenate([h, a]) for h, a in zip(self._held_rows, rows, strict=True))
        return self._output(res, rows)

    def flush(self) -> tuple[list[ChangeEvent], pd.DataFrame]:
        """Events and rows still held at the end of the stream (fixed lag; none without one).

        Returns
        -------
        events : list of ChangeEvent
        decimated : pandas.DataFrame
            As :meth:`process`; after it, every row of the stream has been output.
        """
        return self._output(self.runner.flush(), self._held_rows)

    def _output(self, res: Any, rows: tuple[np.ndarray, ...] | None) -> tuple[list[ChangeEvent], pd.DataFrame]:
        """Events and decimated rows of the rows that became final (``res``; ``rows``: the severity inputs
        (t, omega, position, dP) of their input rows first, with severity on)."""
        names = None
        if self._checks is not None:
            res, names, self.check_events = self._checks.after(res, self.n_output)
        dec = res.decision
        prev = np.concatenate(([DECISION_NONE if self._d0 is None else self._d0], dec[:-1]))
        if dec.shape[0]:
            self._d0 = int(dec[-1])
        col = {int(c): j for j, c in enumerate(self.modes)}
        t = res.t
        events = []
        for k in np.flatnonzero(dec != prev):
            j = col.get(int(dec[k]))
            events.append(
                ChangeEvent(
                    t=float(t[k]),
                    sample=self.n_output + int(k),
                    from_condition=None if prev[k] == DECISION_NONE else int(prev[k]),
                    to_condition=int(dec[k]),
                    probability=float("nan") if j is None else float(res.smoothed_probabilities[k, j]),
                )
            )
        m = dec.shape[0]
        first = (-self.n_output) % self.decimate
        self.n_output += m
        keep = slice(first, None, self.decimate) if self.decimate > 1 else slice(None)
        extra: dict[str, Any] = {}
        if names is not None:
            extra["sensor_fault"] = pd.array(names[keep].astype(str), dtype="string")
        if self.severity is not None:
            if rows is None:
                rows = tuple(np.zeros(0) for _ in _SEVERITY_INPUTS)
            if self.lag:
                self._held_rows = tuple(a[m:] for a in rows)
                rows = tuple(a[:m] for a in rows)
            if m == 0:
                self.prognosis_events = []
                extra.update({name: np.zeros(0) for name in SEVERITY_COLUMNS})
            else:
                sev, self.prognosis_events = self.severity.update(rows[0], rows[1], rows[2], rows[3], decision=dec)
                extra.update({name: values[keep] for name, values in sev.columns.items()})
        # one construction of the table: inserting the severity columns afterwards cost more than the rest
        table = res.rows(keep).to_pandas(extra or None)
        return events, table


def read_head(
    chunks: Iterable[pd.DataFrame], stop_s: float | None
) -> tuple[pd.DataFrame | None, Iterator[pd.DataFrame]]:
    """Read ``chunks`` until a sample at or after ``stop_s`` (absolute time) or the end; give them back too.

    Parameters
    ----------
    chunks : iterable of DataFrame
    stop_s : float or None
        Absolute time [s]; None: the head ends at the first chunk's start plus nothing
        (no head read).

    Returns
    -------
    head : DataFrame or None
        The rows read (None when none or ``stop_s`` is None).
    chunks : iterator of DataFrame
        The same stream from its first row (the head's chunks, then the rest).
    """
    it = iter(chunks)
    if stop_s is None:
        return None, it
    got: list[pd.DataFrame] = []
    for chunk in it:
        if len(chunk) == 0:
            continue
        got.append(chunk)
        if float(chunk["t"].iloc[-1]) >= stop_s:
            break
    head = pd.concat(got, ignore_index=True) if got else None
    return head, itertools.chain(got, it)


def read_head_until(
    chunks: Iterable[pd.DataFrame], done: Callable[[pd.DataFrame], bool]
) -> tuple[pd.DataFrame | None, Iterator[pd.DataFrame]]:
    """Read ``chunks`` until ``done(rows read so far)`` or the end; give them back too.

    Parameters
    ----------
    chunks : iterable of DataFrame
    done : callable
        Called with the rows read so far after each chunk.

    Returns
    -------
    head : DataFrame or None
        The rows read (None when none).
    chunks : iterator of DataFrame
        The same stream from its first row.
    """
    it = iter(chunks)
    got: list[pd.DataFrame] = []
    head = None
    for chunk in it:
        if len(chunk) == 0:
            continue
        got.append(chunk)
        head = pd.concat(got, ignore_index=True) if len(got) > 1 else chunk
        got = [head]
        if done(head):
            break
    return head, itertools.chain(got, it)


def prepare_monitor(
    config: DiagnosisConfig,
    chunks: Iterable[pd.DataFrame],
    params: Any = None,
    r_log: pd.DataFrame | None = None,
    **options: Any,
) -> tuple[ConditionMonitor, Iterator[pd.DataFrame], list[str]]:
    """A :class:`ConditionMonitor` running ``config`` on a stream (the library form of ``ehafdd monitor``).

    With ``config.r_source == 'data'`` the stream is read up to the end of the R window
    first (the first ``r_window_s`` seconds, up to ``r_segment_s``, or with ``r_settle_s``
    until the steady window is decided: :func:`ehafdd.defaults.r_window`), R is estimated on
    those rows by eq. (6-8) once (:func:`ehafdd.defaults.resolve_noise`), and the stream
    is then diagnosed from its first row: the result equals
    :func:`ehafdd.imm.diagnose` with the same configuration on the whole log.  A stream
    is causal: zero-phase measurements are refused.

    Parameters
    ----------
    config : DiagnosisConfig
        E.g. :data:`ehafdd.defaults.PRODUCT`.
    chunks : iterable of DataFrame
        Validated canonical chunks.
    params : EHAParams, optional
        The bank's parameters (default: :func:`ehafdd.defaults.bank_parameters`).
    r_log : DataFrame, optional
        The calibration log named by ``config.r_source``.
    **options
        Further :class:`ConditionMonitor` options (``decimate``, ``missing``, ``fast``,
        ``severity``, ...).

    Returns
    -------
    monitor : ConditionMonitor
    chunks : iterator of DataFrame
        The stream to feed it (:func:`run_monitor`), from its first row.
    warnings : list of str
        Reasons not to trust a data R (:func:`ehafdd.defaults.r_window_warnings`).

    References
    ----------
    Thesis eq. (6-8), Section 6.1 (R on a segment of the run).
    """
    if config.zero_phase:
        raise EhafddError("a stream has causal measurements only: use a configuration with zero_phase=False")
    p = bank_parameters(config) if params is None else params
    drop_cfg = options.get("isolation") if options.get("drop_flagged") else None

    def dropped(rows: pd.DataFrame) -> pd.DataFrame:
        """The rows as the bank sees them (flagged sensors dropped, as the batch diagnose does before R)."""
        if drop_cfg is None:
            return rows
        from .isolation import drop_flagged, isolate_sensor_faults

        return drop_flagged(rows, isolate_sensor_faults(rows, drop_cfg))

    head = None
    it: Iterator[pd.DataFrame] = iter(chunks)
    if config.r_source == "data" and config.r_segment_s is None and config.r_settle_s > 0:
        head, it = read_head_until(it, lambda rows: r_window(config, dropped(rows))[1])
        if head is None:
            raise DataError("no data rows in the stream")
    elif config.r_source == "data":
        stop = None if config.r_segment_s is None else config.r_segment_s[1]
        if stop is None:
            first = next(it, None)
            if first is None:
                raise DataError("no data rows in the stream")
            it = itertools.chain([first], it)
            stop = float(first["t"].iloc[0]) + config.r_window_s
        head, it = read_head(it, stop)
    pr, warnings = resolve_noise(config, p, None if head is None else dropped(head), r_log)
    mon = ConditionMonitor(config.strategy, params=pr, filtered=config.filtered, cutoff_hz=config.cutoff_hz,
                           interacting=config.interacting, rule=config.rule, levels=config.levels,
                           **options)  # fmt: skip
    return mon, it, warnings


#: Input columns of the severity estimate (:meth:`ehafdd.degradation.SeverityMonitor.update`).
_SEVERITY_INPUTS = ("t", "omega_cmd", "position_m", "delta_p_pa")

#: Marker of "no decision yet" (below every decision code).
DECISION_NONE = -(2**62)


class ProbabilityWriter:
    """Parquet output appended row group by row group, finalised atomically.

    Rows are written to ``.<name>.<pid>.tmp`` beside ``path``; :meth:`commit` closes
    the file and renames it to ``path``, :meth:`abort` (or leaving a ``with`` block by
    an exception) deletes it.  A killed process leaves at most the temporary file,
    never ``path`` (removed by the next writer of the same path).

    Parameters
    ----------
    path : path-like
    row_group_rows : int
        Rows buffered before a row group is written.
    metadata : mapping of str to str, optional
        Key-value metadata stored in the Parquet schema.
    """

    def __init__(self, path: str | os.PathLike[str], row_group_rows: int = 65_536,
                 metadata: dict[str, str] | None = None):  # fmt: skip
        self.path = Path(path)
        if not self.path.parent.exists():
            raise EhafddError(f"--out {self.path}: directory {self.path.parent} does not exist")
        remove_stale_temps(self.path)
        self.tmp = temp_path_for(self.path)  # replaced by the atomic writer's own name on the first row group
        self._atomic: AtomicWriter | None = None
        self.row_group_rows = int(row_group_rows)
        self.metadata = dict(metadata or {})
        self._writer: Any = None
        self._buf: list[pd.DataFrame] = []
        self._buffered = 0
        self.rows = 0

    def write(self, df: pd.DataFrame) -> None:
        """Append rows (same columns every call).

        Parameters
        ----------
        df : pandas.DataFrame
        """
        if len(df) == 0:
            return
        self._buf.append(df)
        self._buffered += len(df)
        if self._buffered >= self.row_group_rows:
            self._flush()

    def _flush(self) -> None:
        import pyarrow as pa
        import pyarrow.parquet as pq

        if not self._buf:
            return
        table = pa.Table.from_pandas(pd.concat(self._buf, ignore_index=True), preserve_index=False)
        if self._writer is None:
            schema = table.schema.with_metadata({**(table.schema.metadata or {}),
                                                 **{k.encode(): v.encode() for k, v in self.metadata.items()}})  # fmt: skip
            self._atomic = AtomicWriter(self.path)  # exclusive, unpredictable temporary; no links followed
            self.tmp = self._atomic.tmp
            self._writer = pq.ParquetWriter(self._atomic.file, schema)
        self._writer.write_table(table.cast(self._writer.schema))
        self.rows += table.num_rows
        self._buf.clear()
        self._buffered = 0

    def commit(self, template: pd.DataFrame | None = None) -> None:
        """Write what is buffered, close and rename into place.

        Parameters
        ----------
        template : pandas.DataFrame, optional
            An empty frame with the columns: a stream without kept rows still produces a
            valid, empty file.
        """
        if self._writer is None and not self._buf and template is not None:
            self._buf.append(template.iloc[:0])
        self._flush()
        if self._writer is None:
            raise EhafddError(f"--out {self.path}: nothing to write")
        self._writer.close()
        self._writer = None
        assert self._atomic is not None
        self._atomic.commit()  # flush, fsync, rename

    def abort(self) -> None:
        """Discard the temporary file."""
        if self._writer is not None:
            with contextlib.suppress(Exception):
                self._writer.close()
            self._writer = None
        self._buf.clear()
        if self._atomic is not None:
            self._atomic.abort()

    def __enter__(self) -> ProbabilityWriter:
        return self

    def __exit__(self, exc_type: Any, exc: Any, tb: Any) -> None:
        if exc_type is not None or self._writer is not None or self._buf:
            self.abort()


@dataclass(frozen=True)
class MonitorSummary:
    """What a monitoring run did.

    Attributes
    ----------
    samples : int
        Samples diagnosed.
    duration_s : float
        Time span of the data [s].
    events : int
        Condition changes reported (including the first decision).
    final_condition : int or None
    output_rows : int
        Rows written to the Parquet output (0 without one).
    stopped : str
        ``'end'`` (source exhausted) or ``'interrupt'``.
    missing : dict
        Masked samples per filter channel and ``predict_only`` steps (``--missing predict``).
    likelihood_lost : int
        Samples on which no mode filter had a usable likelihood (decided -1).
    status : str
        ``'ok'``, or ``'untrustworthy'`` when over 1 % of the samples lost their likelihood
        (``ehafdd monitor`` then exits with status 3).
    reason : str
        Why the status is not ``'ok'`` (empty when it is).
    prognosis_events : int
        Prognosis events reported (with severity on).
    severity : dict
        Last severity estimates (``leakage_pct``, ..., with severity on).
    checks : dict
        :meth:`ConditionMonitor.check_summary`: ``novelty`` (unknown_samples,
        unknown_share, events) and ``sensor_faults`` (samples per sensor, flagged_share,
        events, dropped), each with its check on.
    """

    samples: int
    duration_s: float
    events: int
    final_condition: int | None
    output_rows: int
    stopped: str
    missing: dict[str, int] = field(default_factory=dict)
    likelihood_lost: int = 0
    status: str = "ok"
    reason: str = ""
    prognosis_events: int = 0
    severity: dict[str, float] = field(default_factory=dict)
    checks: dict[str, Any] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        """Plain dict (JSON-ready); ``prognosis_events`` and ``severity`` only with severity on; the
        ``novelty`` and ``sensor_faults`` objects of :attr:`checks` only with those checks on."""
        d = asdict(self)
        if not self.severity:
            d.pop("severity")
            d.pop("prognosis_events")
        d.update(d.pop("checks"))
        return d


def run_monitor(
    chunks: Iterable[pd.DataFrame],
    monitor: ConditionMonitor,
    out: str | os.PathLike[str] | None = None,
    on_event: Callable[[ChangeEvent], None] | None = None,
    on_chunk: Callable[[int], None] | None = None,
    finalize_on_interrupt: bool = False,
    row_group_rows: int = 65_536,
    on_result: Callable[[pd.DataFrame, pd.DataFrame, list[ChangeEvent]], None] | None = None,
    on_prognosis: Callable[[PrognosisEvent], None] | None = None,
    on_check: Callable[[CheckEvent], None] | None = None,
) -> MonitorSummary:
    """Feed ``chunks`` through ``monitor``; report events; write decimated output atomically.

    Parameters
    ----------
    chunks : iterable of pandas.DataFrame
        Validated canonical chunks (e.g. :func:`ehafdd.io.iter_log_chunks`).
    monitor : ConditionMonitor
    out : path-like, optional
        Parquet file of the decimated probabilities; it appears only when the stream
        ends normally (or on Ctrl-C with ``finalize_on_interrupt``, the normal stop
        of ``--follow``).
    on_event : callable, optional
        Called with each :class:`ChangeEvent` as soon as its chunk is processed.
    on_chunk : callable, optional
        Called with the number of samples of each processed chunk (progress bars).
    finalize_on_interrupt : bool
        Treat KeyboardInterrupt as the end of the stream.
    row_group_rows : int
        Rows per Parquet row group of ``out``.
    on_result : callable, optional
        Called once per processed chunk with ``(chunk, decimated, events)`` (the live
        page's :meth:`ehafdd.live.LivePublisher.publish`); it must not block.
    on_prognosis : callable, optional
        Called with each prognosis event (monitor built with ``severity=True``).
    on_check : callable, optional
        Called with each :class:`CheckEvent` (monitor built with ``novelty`` or ``isolation``).

    Raises
    ------
    DataError
        From the chunk source; the output file is then not created.
    """
    writer = None
    if out is not None:
        writer = ProbabilityWriter(
            out,
            row_group_rows=row_group_rows,
            metadata={
                "ehafdd.strategy": monitor.strategy,
                "ehafdd.decimate": str(monitor.decimate),
                "ehafdd.schema": DIAGNOSE_SCHEMA,
            },  # fmt: skip
        )
    n_events = 0
    n_prognosis = 0
    last_severity: dict[str, float] = {}
    t_first = t_last = None
    template = None
    stopped = "end"

    def emit(events: list[ChangeEvent], dec: pd.DataFrame) -> None:
        nonlocal n_events, n_prognosis, last_severity, template
        if template is None:
            template = dec.iloc[:0]
        for ev in events:
            n_events += 1
            if on_event is not None:
                on_event(ev)
        if on_check is not None:
            for ce in monitor.check_events:
                on_check(ce)
        for pe in monitor.prognosis_events:
            n_prognosis += 1
            if on_prognosis is not None:
                on_prognosis(pe)
        if monitor.severity is not None and len(dec):
            last_severity = {k: float(dec[k].iloc[-1]) for k in SEVERITY_COLUMNS if k in dec.columns}
        if writer is not None:
            writer.write(dec)

    try:
        try:
            for chunk in chunks:
                if len(chunk) == 0:
                    continue
                events, dec = monitor.process(chunk)
                if t_first is None:
                    t_first = float(chunk["t"].iloc[0])
                t_last = float(chunk["t"].iloc[-1])
                emit(events, dec)
                if on_result is not None:
                    on_result(chunk, dec, events)
                if on_chunk is not None:
                    on_chunk(len(chunk))
        except KeyboardInterrupt:
            if not finalize_on_interrupt:
                raise
            stopped = "interrupt"
        if monitor.n_samples == 0:
            raise DataError("no data rows in the stream")
        if monitor.lag:  # the end of the stream: the rows held for the fixed lag are final now
            emit(*monitor.flush())
        if writer is not None:
            writer.commit(template)
    except BaseException:
        if writer is not None:
            writer.abort()
        raise
    status, reason = likelihood_status(monitor.n_lost, monitor.n_samples)
    return MonitorSummary(
        samples=monitor.n_samples,
        duration_s=0.0 if t_first is None or t_last is None else t_last - t_first,
        events=n_events,
        final_condition=monitor.decision,
        output_rows=0 if writer is None else writer.rows,
        stopped=stopped,
        missing=monitor.missing_counts() if monitor.missing == "predict" else {},
        likelihood_lost=monitor.n_lost,
        status=status,
        reason=reason,
        prognosis_events=n_prognosis,
        severity=last_severity,
        checks=monitor.check_summary(),
    )
