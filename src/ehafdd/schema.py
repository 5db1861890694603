r"""The output contract: every diagnosis column, every ``--json`` key and every exit status.

Programs that read ehafdd's outputs (checks, dashboards, the docs) read these names.
The contract only grows: a later feature adds columns or keys (and says from which
schema version), it never renames or removes one, and a column's dtype never changes.
Each ``--json`` summary carries a ``schema`` key naming its version
(:data:`DIAGNOSE_SCHEMA`, :data:`MONITOR_SCHEMA`, :data:`BENCH_SCHEMA`).

The tables are plain data (:class:`Column`, :class:`JsonKey`, :class:`ExitStatus`
records); :func:`render_markdown` turns them into the reference page of the docs, and
:func:`expand_columns` / :func:`check_frame` turn the column table into the concrete
column list of one run (``mu_<i>`` becomes ``mu_1`` .. ``mu_9`` for the nine conditions
of the parameter file) and check a table against it.

Codes
-----
``decision`` (int64): ``1..n`` the condition number of the parameter file (Table 6-4
for the thesis parameters), :data:`DECISION_UNDETERMINED` = 0 (the measurements cannot
separate the candidates now, e.g. near zero speed: not an alarm),
:data:`DECISION_UNKNOWN` = -1 (no condition of the bank fits, or the filters lost their
likelihood on that sample).  ``leakage_level`` / ``friction_level`` (int8):
:data:`LEVEL_CODES` (0 normal, 1 minor, 2 major, -1 undetermined).
``sensor_fault`` (string): the name of a sensor judged faulty (:data:`SENSOR_NAMES`),
``""`` for none.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from .errors import EhafddError

__all__ = [
    "DIAGNOSE_SCHEMA",
    "MONITOR_SCHEMA",
    "BENCH_SCHEMA",
    "DECISION_UNDETERMINED",
    "DECISION_UNKNOWN",
    "LEVEL_CODES",
    "SENSOR_NAMES",
    "STATE_NAMES",
    "LOST_LIKELIHOOD_LIMIT",
    "EXIT_OK",
    "EXIT_USAGE",
    "EXIT_UNTRUSTWORTHY",
    "Column",
    "JsonKey",
    "ExitStatus",
    "DIAGNOSIS_COLUMNS",
    "DIAGNOSE_JSON_KEYS",
    "MONITOR_JSON_KEYS",
    "MONITOR_EVENT_KEYS",
    "MONITOR_PROGNOSIS_KEYS",
    "MONITOR_CHECK_KEYS",
    "BENCH_JSON_KEYS",
    "EXIT_STATUSES",
    "SIMULATION_COLUMNS",
    "SIMULATION_METADATA_KEYS",
    "expand_columns",
    "check_frame",
    "render_markdown",
]

#: Version of the ``ehafdd diagnose --json`` summary (and of the diagnosis table).
DIAGNOSE_SCHEMA = "ehafdd.diagnose/2"
#: Version of the ``ehafdd monitor --json`` summary line.
MONITOR_SCHEMA = "ehafdd.monitor/2"
#: Version of the ``ehafdd bench --json`` output.
BENCH_SCHEMA = "ehafdd.bench/2"

#: ``decision`` of a sample whose candidates cannot be separated now (not an alarm).
DECISION_UNDETERMINED = 0
#: ``decision`` of a sample no condition fits, or whose filters lost their likelihood.
DECISION_UNKNOWN = -1
#: ``leakage_level`` / ``friction_level`` codes (int8).
LEVEL_CODES = {"normal": 0, "minor": 1, "major": 2, "undetermined": -1}
#: Values of ``sensor_fault`` other than ``""``.
SENSOR_NAMES = ("delta_p", "p_a", "p_b", "position")
#: The four states of eq. (6-4), in order, as named in the ``est_``/``var_`` columns.
STATE_NAMES = ("position_m", "velocity_m_s", "acceleration_m_s2", "delta_p_pa")
#: Share of samples without a usable likelihood above which a run ends with :data:`EXIT_UNTRUSTWORTHY`.
LOST_LIKELIHOOD_LIMIT = 0.01

#: Exit status of a run that finished and whose result can be used.
EXIT_OK = 0
#: Exit status of a user error (bad file, option or data): one line on stderr, no output.
EXIT_USAGE = 2
#: Exit status of a run whose output was written but is not trustworthy (one line on stderr says why).
EXIT_UNTRUSTWORTHY = 3

_DTYPES = ("float64", "int64", "int8", "bool", "string")


@dataclass(frozen=True)
class Column:
    """One column of a diagnosis table.

    Parameters
    ----------
    name : str
        Column name; ``<i>`` stands for each condition number of the bank,
        ``<state>`` for each of :data:`STATE_NAMES`.
    dtype : str
        One of ``float64``, ``int64``, ``int8``, ``bool``, ``string``.
    unit : str
        SI unit (``1`` for probabilities and codes, ``""`` for text).
    description : str
    present : str
        When the column is written (``always`` or the option / condition that adds it).
    since : str
        Schema version that introduced it.
    """

    name: str
    dtype: str
    unit: str
    description: str
    present: str = "always"
    since: str = "ehafdd.diagnose/1"

    def __post_init__(self) -> None:
        if self.dtype not in _DTYPES:
            raise EhafddError(f"column {self.name}: dtype must be one of {', '.join(_DTYPES)}, got {self.dtype!r}")

    @property
    def per_mode(self) -> bool:
        """One column per condition of the bank (``<i>`` in the name)."""
        return "<i>" in self.name

    @property
    def per_state(self) -> bool:
        """One column per state (``<state>`` in the name)."""
        return "<state>" in self.name


@dataclass(frozen=True)
class JsonKey:
    """One key of a ``--json`` object (``a.b`` names key ``b`` inside object ``a``).

    Parameters
    ----------
    name : str
    type : str
        JSON type (``string``, ``integer``, ``number``, ``boolean``, ``array``, ``object``,
        ``... or null``).
    description : str
    present : str
    since : str
    """

    name: str
    type: str
    description: str
    present: str = "always"
    since: str = ""


@dataclass(frozen=True)
class ExitStatus:
    """One exit status of the ``ehafdd`` commands.

    Parameters
    ----------
    code : int
    meaning : str
    output : str
        What is written in that case.
    """

    code: int
    meaning: str
    output: str


_D1 = "ehafdd.diagnose/1"
_D2 = DIAGNOSE_SCHEMA

#: Columns of the diagnosis table (``diagnose --out``, ``monitor --out``, ``DiagnosisResult.to_pandas``).
DIAGNOSIS_COLUMNS: tuple[Column, ...] = (
    Column("t", "float64", "s", "sample time"),
    Column("mu_<i>", "float64", "1", "mode probability of condition i after the sample (eq. 3-26)"),
    Column(
        "mu_smooth_<i>",
        "float64",
        "1",
        "trailing moving average of mu_<i> over the smoothing window (200 samples, Section 6.1.1): "
        "the one probability source of decision, confusion, accuracy and final_mode",
    ),
    Column("est_<state>", "float64", "SI", "combined state estimate (eq. 3-27); units in the name"),
    Column("var_<state>", "float64", "SI^2", "diagonal of the combined covariance (eq. 3-27)", "with --consistency"),
    Column("nis_<i>", "float64", "1", "normalised innovation squared of mode i's filter", "with --consistency"),
    Column(
        "decision",
        "int64",
        "1",
        "decided condition: 1..n condition number, 0 undetermined, -1 unknown or lost likelihood "
        "(the decision rule of the configuration on the smoothed probabilities: threshold, hysteresis, "
        "confirmation --hold); with --novelty also -1 where no condition of the bank fits, with --sensor-check "
        "where a sensor is named (unless its samples were dropped: --missing predict); leakage_level and "
        "friction_level are then -1 too",
    ),
    Column(
        "likelihood_lost",
        "bool",
        "",
        "no mode filter had a usable likelihood on this sample (its decision is -1)",
        since=_D2,
    ),
    Column("condition", "int64", "1", "true condition label carried from the input", "when the input has labels"),
    Column(
        "leakage_level",
        "int8",
        "1",
        "decided leakage level from the marginal probabilities over the leakage x friction grid "
        "(0 normal, 1 minor, 2 major, -1 undetermined)",
        "with --levels (on in the product configuration)",
        _D2,
    ),
    Column(
        "friction_level",
        "int8",
        "1",
        "decided friction level, as leakage_level (undetermined while the actuator stalls)",
        "with --levels (on in the product configuration)",
        _D2,
    ),
    Column(
        "sensor_fault",
        "string",
        "",
        "name of a sensor judged faulty (delta_p, p_a, p_b, position), empty string for none",
        "with --sensor-check (diagnose, monitor)",
        _D2,
    ),
    Column(
        "leakage_pct",
        "float64",
        "%",
        "share of the pump flow lost at the current operating point, 1 - v/v_normal (Table 6-20)",
        "with --severity",
        _D2,
    ),
    Column("leakage_pct_sd", "float64", "%", "standard deviation of leakage_pct", "with --severity", _D2),
    Column(
        "leakage_pct_ref",
        "float64",
        "%",
        "leakage_pct at the reference pump speed 94.25 rad/s",
        "with --severity",
        _D2,
    ),
    Column("leakage_pct_ref_sd", "float64", "%", "standard deviation of leakage_pct_ref", "with --severity", _D2),
    Column("friction_force_n", "float64", "N", "friction force at 20 mm/s", "with --severity", _D2),
    Column("friction_force_sd_n", "float64", "N", "standard deviation of friction_force_n", "with --severity", _D2),
)

_M2 = MONITOR_SCHEMA

#: Keys of the ``ehafdd diagnose --json`` summary.
DIAGNOSE_JSON_KEYS: tuple[JsonKey, ...] = (
    JsonKey("schema", "string", f"version of this contract, {DIAGNOSE_SCHEMA!r}", since=_D2),
    JsonKey("strategy", "string", "strategy name (ehafdd.strategies)", since=_D1),
    JsonKey("filtered", "boolean", "low-passed measurements and the filtered R", since=_D1),
    JsonKey("interacting", "boolean", "IMM mixing (false: independent filters)", since=_D1),
    JsonKey("measurements", "string", "'causal' (as streamed) or 'zero-phase' (offline)", since=_D2),
    JsonKey("n_samples", "integer", "samples diagnosed", since=_D1),
    JsonKey(
        "final_mode",
        "integer",
        "the decision held at the end: the most frequent decision over the last final_window_s seconds "
        "(-1 when the likelihood was lost there)",
        since=_D1,
    ),
    JsonKey("final_window_s", "number", "length of the window of final_mode [s]", since=_D2),
    JsonKey("mean_probabilities", "array", "mean raw mode probability per condition (mu_<i>)", since=_D1),
    JsonKey("decision_rule", "object", "probabilities, smoothing_window, hysteresis, hold_samples", since=_D2),
    JsonKey(
        "config",
        "object",
        "the diagnosis configuration (ehafdd.defaults.DiagnosisConfig.to_dict: name 'product', 'thesis' or 'custom', "
        "strategy, bank, filtered, zero_phase, cutoff_hz, r_source, r_window_s, r_segment_s, r_detrend, r_settle_s, "
        "bank_params, "
        "rule (with lag_s, the fixed lag), levels, decision_latency_s: the time after a sample at which its "
        "decision is final and written, 0 for a causal rule) plus description (the line printed on stderr), params "
        "(the bank's parameter set), r_diag (diagonal of the SVSF R used) and r_warnings (reasons not to trust a "
        "data R)",
        since=_D2,
    ),
    JsonKey("likelihood_lost", "object", "samples (int) and share (0..1) without a usable likelihood", since=_D2),
    JsonKey(
        "status",
        "string",
        "'ok', or 'untrustworthy' when over 1 % of the samples lost their likelihood (exit 3)",
        since=_D2,
    ),
    JsonKey("reason", "string", "why the status is not 'ok'", "when status is not 'ok'", _D2),
    JsonKey("missing", "object", "masked samples per filter channel and predict_only steps", "with --missing predict"),
    JsonKey("missing_in_log", "object", "NaN cells per log column", "with --missing predict"),
    JsonKey(
        "confusion",
        "array",
        "mean smoothed probability of each model (rows) per true condition (columns), null for absent ones",
        "with labels",
        _D1,
    ),
    JsonKey(
        "accuracy",
        "number",
        "share of scored samples whose decision is the true condition (undetermined counts as wrong)",
        "with labels",
        _D1,
    ),
    JsonKey("accuracy_determined", "number or null", "accuracy over samples with decision >= 1", "with labels", _D2),
    JsonKey("coverage", "number", "share of scored samples with decision >= 1", "with labels", _D2),
    JsonKey("unknown_share", "number", "share of scored samples with decision -1", "with labels", _D2),
    JsonKey("mean_correct_probability", "number", "mean smoothed probability of the true condition", "with labels"),
    JsonKey(
        "true_mode_nis",
        "object",
        "dof, mean, in_band_95, band_95 of the true mode filter's NIS",
        "with --consistency and labels",
    ),
    JsonKey(
        "severity",
        "object",
        "final (last value of each severity column), thresholds (leakage %, friction N), prognosis (the last "
        "prognosis event per quantity, keys as the monitor's prognosis lines, or null), prognosis_events",
        "with --severity",
        _D2,
    ),
    JsonKey(
        "sensor_faults",
        "object",
        "flagged_share (share of samples with a named sensor), samples (count per sensor name), dropped (the "
        "flagged samples were dropped: --missing predict), events (t_on, t_off, sensor of each interval)",
        "with --sensor-check",
        _D2,
    ),
    JsonKey(
        "novelty",
        "object",
        "unknown_samples and unknown_share (of all samples) flagged by the novelty test, events (t_on, t_off of "
        "each interval), window_samples, false_alarm; the top-level unknown_share (scored samples, with labels) "
        "then counts them too",
        "with --novelty",
        _D2,
    ),
)

#: Keys of the last ``ehafdd monitor --json`` line (the summary).
MONITOR_JSON_KEYS: tuple[JsonKey, ...] = (
    JsonKey("schema", "string", f"version of this contract, {MONITOR_SCHEMA!r}", since=_M2),
    JsonKey("summary.samples", "integer", "samples diagnosed"),
    JsonKey("summary.duration_s", "number", "time span of the data [s]"),
    JsonKey("summary.events", "integer", "condition changes reported (the first decision included)"),
    JsonKey("summary.final_condition", "integer or null", "decision at the last sample"),
    JsonKey("summary.output_rows", "integer", "rows written to --out"),
    JsonKey("summary.stopped", "string", "'end' or 'interrupt'"),
    JsonKey("summary.missing", "object", "masked samples per channel and predict_only", "with --missing predict"),
    JsonKey("summary.likelihood_lost", "integer", "samples without a usable likelihood", since=_M2),
    JsonKey("summary.status", "string", "'ok' or 'untrustworthy' (exit 3)", since=_M2),
    JsonKey("summary.reason", "string", "why the status is not 'ok'", "when status is not 'ok'", _M2),
    JsonKey("summary.wall_s", "number", "wall time of the run [s]"),
    JsonKey("summary.config", "object", "the diagnosis configuration, keys as diagnose's config", since=_M2),
    JsonKey("summary.prognosis_events", "integer", "prognosis lines reported", "with --severity", _M2),
    JsonKey("summary.severity", "object", "last value of each severity column", "with --severity", _M2),
    JsonKey(
        "summary.novelty",
        "object",
        "unknown_samples, unknown_share (of all samples) and events (intervals started) of the novelty test",
        "with --novelty",
        _M2,
    ),
    JsonKey(
        "summary.sensor_faults",
        "object",
        "samples (count per named sensor), flagged_share, events (intervals started), dropped (--missing predict)",
        "with --sensor-check",
        _M2,
    ),
)

#: Keys of each ``ehafdd monitor --json`` check line (with ``--novelty`` or ``--sensor-check``).
MONITOR_CHECK_KEYS: tuple[JsonKey, ...] = (
    JsonKey("event", "string", "'check'", since=_M2),
    JsonKey("t", "number", "time of the first sample of the new state [s]", since=_M2),
    JsonKey("sample", "integer", "0-based index of that sample in the stream", since=_M2),
    JsonKey("kind", "string", "'unknown' (novelty test) or 'sensor' (sensor-fault tests)", since=_M2),
    JsonKey("state", "string", "'start' or 'end'", since=_M2),
    JsonKey("sensor", "string", "the named sensor (kind 'sensor'), else ''", since=_M2),
    JsonKey(
        "test",
        "string",
        "what the tests saw at a sensor start: 'inconsistent with p_a - p_b', 'off the charge pressure', 'glitch', "
        "'noise', 'stuck', 'dropout' (else '')",
        since=_M2,
    ),
    JsonKey("since", "number or null", "for an end: when the state started [s]", since=_M2),
)

#: Keys of each ``ehafdd monitor --json`` prognosis line (with ``--severity``).
MONITOR_PROGNOSIS_KEYS: tuple[JsonKey, ...] = (
    JsonKey("kind", "string", "'prognosis'", since=_M2),
    JsonKey("time_s", "number", "time of the prediction [s]", since=_M2),
    JsonKey("quantity", "string", "'leakage' (leakage_pct_ref, %) or 'friction' (friction_force_n, N)", since=_M2),
    JsonKey("level", "number", "tracked severity", since=_M2),
    JsonKey("level_sd", "number", "its standard deviation", since=_M2),
    JsonKey("remaining_s", "number or null", "median time to the threshold (null: no crossing predicted)", since=_M2),
    JsonKey("remaining_lo_s", "number or null", "lower end of the 90 % interval", since=_M2),
    JsonKey("remaining_hi_s", "number or null", "upper end of the 90 % interval (null: unbounded)", since=_M2),
    JsonKey("threshold", "number", "the threshold (--leakage-threshold / --friction-threshold)", since=_M2),
    JsonKey("message", "string", "one line, e.g. 'leakage 42 % +- 3, crossing 50 % in 7.5 min [5.9, 9.8]'", since=_M2),
)

#: Keys of each ``ehafdd monitor --json`` event line.
MONITOR_EVENT_KEYS: tuple[JsonKey, ...] = (
    JsonKey("t", "number", "time of the sample at which the change was decided [s]"),
    JsonKey("sample", "integer", "0-based index of that sample in the stream"),
    JsonKey("from_condition", "integer or null", "previous decision (null for the first)"),
    JsonKey("to_condition", "integer", "new decision (-1: unknown or lost likelihood)"),
    JsonKey("probability", "number or null", "smoothed probability of the new condition (null for -1)"),
)

_B2 = BENCH_SCHEMA

#: Keys of ``ehafdd bench --json``.
BENCH_JSON_KEYS: tuple[JsonKey, ...] = (
    JsonKey("schema", "string", f"version of this contract, {BENCH_SCHEMA!r}", since=_B2),
    JsonKey("strategies", "object", "per strategy: the kernel row and the pipeline row (below)"),
    JsonKey("strategies.<name>.fast_us_per_step", "number", "kernel row: numba fast path [us/sample]"),
    JsonKey("strategies.<name>.realtime_factor", "number", "kernel row: simulated / wall seconds"),
    JsonKey("strategies.<name>.reference_us_per_step", "number", "NumPy reference [us/sample]"),
    JsonKey(
        "strategies.<name>.pipeline_us_per_step",
        "number",
        "pipeline row: the default diagnosis end to end (measurements, filters, decisions, every default feature)",
        since=_B2,
    ),
    JsonKey("strategies.<name>.pipeline_realtime_factor", "number", "pipeline row: real-time factor", since=_B2),
    JsonKey(
        "strategies.<name>.pipeline_over_kernel",
        "number",
        "pipeline / kernel time (the interacting kernel row, so it also holds the difference between the banks)",
        since=_B2,
    ),
    JsonKey(
        "strategies.<name>.pipeline_over_kernel_cpu",
        "number",
        "the same ratio in CPU time of the process (robust to other load)",
        since=_B2,
    ),
    JsonKey(
        "strategies.<name>.severity_us_per_step",
        "number",
        "severity row: the streaming severity estimator and prognosis alone [us/sample]",
        since=_B2,
    ),
    JsonKey(
        "strategies.<name>.pipeline_severity_over_kernel",
        "number",
        "the pipeline with --severity / kernel time (the interacting kernel row)",
        since=_B2,
    ),
    JsonKey(
        "strategies.<name>.pipeline_severity_over_kernel_cpu",
        "number",
        "the same ratio in CPU time of the process",
        since=_B2,
    ),
    JsonKey(
        "strategies.<name>.product_kernel_us_per_step",
        "number",
        "product kernel row: the kernel of the bank the pipeline runs, on its measurements [us/sample]",
        since=_B2,
    ),
    JsonKey(
        "strategies.<name>.pipeline_over_product_kernel",
        "number",
        "pipeline / product kernel time (the glue around the kernel); a feature may be on by default only while "
        "this stays <= 1.2",
        since=_B2,
    ),
    JsonKey(
        "strategies.<name>.pipeline_over_product_kernel_cpu",
        "number",
        "the same ratio in CPU time of the process",
        since=_B2,
    ),
    JsonKey(
        "strategies.<name>.pipeline_severity_over_product_kernel",
        "number",
        "the pipeline with --severity / product kernel time; severity may be on by default only while this stays "
        "<= 1.2",
        since=_B2,
    ),
    JsonKey(
        "strategies.<name>.pipeline_severity_over_product_kernel_cpu",
        "number",
        "the same ratio in CPU time of the process",
        since=_B2,
    ),
    JsonKey(
        "strategies.<name>.pipeline_novelty_over_product_kernel_cpu",
        "number",
        "the pipeline with --novelty / product kernel, CPU time (NaN where no thresholds are packaged)",
        since=_B2,
    ),
    JsonKey(
        "strategies.<name>.pipeline_isolation_over_product_kernel_cpu",
        "number",
        "the pipeline with --sensor-check / product kernel, CPU time",
        since=_B2,
    ),
    JsonKey("pipeline_budget", "number", "the 1.2 limit of pipeline_over_product_kernel(_cpu)", since=_B2),
    JsonKey("filterpy_us_per_step", "number or null", "IMM of nine filterpy EKFs [us/sample]"),
    JsonKey("speedup_vs_filterpy", "number or null", "filterpy / fast IMM-EKF time"),
    JsonKey("seconds", "number", "simulated seconds timed"),
    JsonKey("machine", "object", "CPU, versions, load average, git commit"),
)

#: Exit statuses of every command.
EXIT_STATUSES: tuple[ExitStatus, ...] = (
    ExitStatus(EXIT_OK, "success", "the outputs asked for"),
    ExitStatus(1, "internal error (a bug: please report the traceback)", "a traceback on stderr"),
    ExitStatus(
        EXIT_USAGE,
        "user error: bad file, option or data; also `ehafdd` without a command",
        "one line on stderr; no output file (without a command: the list of commands on stdout)",
    ),
    ExitStatus(
        EXIT_UNTRUSTWORTHY,
        f"diagnose / monitor: more than {LOST_LIKELIHOOD_LIMIT:.0%} of the samples had no usable likelihood "
        "(impossible or corrupt input); the result is not a verdict",
        "the outputs (those samples have decision -1) and one line on stderr saying why",
    ),
    ExitStatus(
        130,
        "interrupted (Ctrl-C), any command; monitor --follow finalises its output first",
        "'ehafdd: interrupted' on stderr; partial output removed",
    ),
)

_S1 = "0.1.0"
_S2 = "0.2 (unreleased)"
_TRUE = "unless --no-true-state (to_pandas(true_state=False))"

#: Columns of a simulated run (``simulate --out``, ``SimulationResult.to_pandas()``), in order: the
#: measured channels and labels first, then the true states the simulator knows and a log does not.
SIMULATION_COLUMNS: tuple[Column, ...] = (
    Column("t", "float64", "s", "sample time", since=_S1),
    Column("omega_cmd", "float64", "rad/s", "pump-speed command (the model input of eq. 6-5)", since=_S1),
    Column("position_m", "float64", "m", "measured position (encoder noise and 1 um quantisation)", since=_S1),
    Column("p_a_pa", "float64", "Pa", "measured pressure, port a (transducer noise, clipped at full scale)", since=_S1),
    Column("p_b_pa", "float64", "Pa", "measured pressure, port b", since=_S1),
    Column("delta_p_pa", "float64", "Pa", "measured differential pressure p_a - p_b", since=_S1),
    Column("velocity_m_s", "float64", "m/s", "true piston velocity", since=_S1),
    Column("acceleration_m_s2", "float64", "m/s^2", "true piston acceleration", since=_S1),
    Column("leak_volts", "float64", "V", "leakage valve command (10 V closed)", since=_S1),
    Column("friction_volts", "float64", "V", "friction valve command (0 V open)", since=_S1),
    Column(
        "condition",
        "int64",
        "1",
        "condition number where both valves sit at a named setting (Table 4-3), else 0 (not scored)",
        since=_S1,
    ),
    Column("position_true_m", "float64", "m", "true position", _TRUE, _S1),
    Column("p_a_true_pa", "float64", "Pa", "true pressure, port a", _TRUE, _S1),
    Column("p_b_true_pa", "float64", "Pa", "true pressure, port b", _TRUE, _S1),
    Column("delta_p_true_pa", "float64", "Pa", "true differential pressure", _TRUE, _S1),
    Column(
        "omega_motor_rad_s",
        "float64",
        "rad/s",
        "motor speed (output of the speed loop)",
        _TRUE,
        _S1,
    ),
    Column(
        "leak_flow_m3_s",
        "float64",
        "m^3/s",
        "needle-valve leakage flow a -> b (lumped plant: the model's whole leakage, eq. 5-10)",
        _TRUE,
        _S1,
    ),
    Column(
        "relief_flow_m3_s",
        "float64",
        "m^3/s",
        "relief-valve flow a -> b (lumped plant: 0)",
        _TRUE,
        _S1,
    ),
    Column("friction_force_n", "float64", "N", "total friction force on the piston", _TRUE, _S1),
    Column("end_stop", "bool", "", "piston at an end stop (rig)", _TRUE, _S2),
    Column(
        "true_sensor_fault",
        "string",
        "",
        "sensor with an injected fault at this sample (delta_p, p_a, p_b, position), empty for none",
        "when the scenario injects sensor faults",
        _S2,
    ),
)

#: Keys of the Parquet schema metadata that ``simulate`` writes (every value is a string; those
#: marked JSON hold a JSON document).
SIMULATION_METADATA_KEYS: tuple[JsonKey, ...] = (
    JsonKey("ehafdd.units", "string (JSON object)", "unit of every column, as in the table above", since=_S1),
    JsonKey("ehafdd.descriptions", "string (JSON object)", "one-line description of the main columns", since=_S1),
    JsonKey("ehafdd.scenario", "string", "scenario name", since=_S1),
    JsonKey("ehafdd.plant", "string", "'rig' or 'lumped'", since=_S1),
    JsonKey("ehafdd.seed", "string (integer)", "seed of the plant and sensor noise", since=_S1),
    JsonKey("ehafdd.sample_rate_hz", "string (number)", "sample rate [Hz]", since=_S1),
    JsonKey(
        "ehafdd.sensors", "string (JSON object)", "sensor model settings (noise, quantisation, options)", since=_S1
    ),
    JsonKey("ehafdd.rig", "string (JSON object)", "every rig-simulator constant used", "rig runs", _S1),
)


def expand_columns(
    mode_numbers: Sequence[int],
    consistency: bool = False,
    labels: bool = False,
    extra: Iterable[str] = (),
) -> list[tuple[str, str]]:
    """Concrete ``(name, dtype)`` list of one diagnosis table, in column order.

    Parameters
    ----------
    mode_numbers : sequence of int
        Condition numbers of the bank (``<i>``).
    consistency : bool
        Include the ``var_<state>`` / ``nis_<i>`` columns.
    labels : bool
        Include ``condition``.
    extra : iterable of str
        Names of the optional columns of later features to include (e.g. ``leakage_level``).

    Raises
    ------
    EhafddError
        An ``extra`` name that is not in :data:`DIAGNOSIS_COLUMNS`.
    """
    extra = set(extra)
    known = {c.name for c in DIAGNOSIS_COLUMNS}
    bad = sorted(extra - known)
    if bad:
        raise EhafddError(f"unknown column(s) {', '.join(bad)} (known: {', '.join(sorted(known))})")
    out: list[tuple[str, str]] = []
    for c in DIAGNOSIS_COLUMNS:
        if c.present != "always":
            if c.name in ("var_<state>", "nis_<i>"):
                if not consistency:
                    continue
            elif c.name == "condition":
                if not labels:
                    continue
            elif c.name not in extra:
                continue
        if c.per_mode:
            out += [(c.name.replace("<i>", str(int(i))), c.dtype) for i in mode_numbers]
        elif c.per_state:
            out += [(c.name.replace("<state>", s), c.dtype) for s in STATE_NAMES]
        else:
            out.append((c.name, c.dtype))
    return out


def _dtype_ok(series: Any, dtype: str) -> bool:
    kind = np.asarray(series).dtype
    if dtype == "string":
        return kind == np.dtype(object) or str(series.dtype) in ("string", "str")
    return str(kind) == dtype


def check_frame(
    df: Any,
    mode_numbers: Sequence[int],
    consistency: bool = False,
    labels: bool = False,
    extra: Iterable[str] = (),
) -> None:
    """Check that a diagnosis table has exactly the contract's columns, in order, with their dtypes.

    Parameters
    ----------
    df : pandas.DataFrame
    mode_numbers, consistency, labels, extra
        As :func:`expand_columns`.

    Raises
    ------
    EhafddError
        Naming the first difference.
    """
    want = expand_columns(mode_numbers, consistency, labels, extra)
    names = [n for n, _ in want]
    if list(df.columns) != names:
        missing = [n for n in names if n not in df.columns]
        unexpected = [n for n in df.columns if n not in names]
        raise EhafddError(
            f"diagnosis table columns differ from the schema: missing {missing}, unexpected {unexpected}"
            + ("" if missing or unexpected else " (order differs)")
        )
    for n, dt in want:
        if not _dtype_ok(df[n], dt):
            raise EhafddError(f"column {n!r} has dtype {df[n].dtype}, the schema says {dt}")


def _md_table(header: Sequence[str], rows: Iterable[Sequence[Any]]) -> str:
    def cell(v: Any) -> str:
        return str(v).replace("|", "\\|").replace("\n", " ")

    lines = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    lines += ["| " + " | ".join(cell(v) for v in r) + " |" for r in rows]
    return "\n".join(lines)


def render_markdown() -> str:
    """The contract as a Markdown page (columns, ``--json`` keys, exit statuses)."""
    parts = [
        "# Output reference",
        "",
        "Generated from `ehafdd.schema`. Later versions add columns and keys; none is renamed or removed.",
        "",
        f"## Diagnosis table (`diagnose --out`, `monitor --out`; `{DIAGNOSE_SCHEMA}`)",
        "",
        "`<i>` stands for each condition number of the parameter file, `<state>` for each of "
        + ", ".join(f"`{s}`" for s in STATE_NAMES)
        + f". `decision`: 1..n condition, {DECISION_UNDETERMINED} undetermined, {DECISION_UNKNOWN} unknown or "
        "lost likelihood; levels: " + ", ".join(f"{v} {k}" for k, v in LEVEL_CODES.items()) + ".",
        "",
        _md_table(
            ("column", "dtype", "unit", "present", "since", "meaning"),
            ((f"`{c.name}`", c.dtype, c.unit, c.present, c.since, c.description) for c in DIAGNOSIS_COLUMNS),
        ),
    ]
    for title, keys in (
        (f"`diagnose --json` (`{DIAGNOSE_SCHEMA}`)", DIAGNOSE_JSON_KEYS),
        (f"`monitor --json`: the summary line (`{MONITOR_SCHEMA}`)", MONITOR_JSON_KEYS),
        ("`monitor --json`: one line per condition change", MONITOR_EVENT_KEYS),
        ("`monitor --json --severity`: one line per prognosis", MONITOR_PROGNOSIS_KEYS),
        (
            "`monitor --json --novelty / --sensor-check`: one line per start or end of a check's verdict",
            MONITOR_CHECK_KEYS,
        ),
        (f"`bench --json` (`{BENCH_SCHEMA}`)", BENCH_JSON_KEYS),
    ):
        parts += [
            "",
            f"## {title}",
            "",
            _md_table(
                ("key", "type", "present", "since", "meaning"),
                ((f"`{k.name}`", k.type, k.present, k.since or "1", k.description) for k in keys),
            ),
        ]
    parts += [
        "",
        "## Simulated run (`simulate --out`, `SimulationResult.to_pandas()`)",
        "",
        "A simulated run is a log with labels and the true states; `diagnose` and `monitor` read it like any "
        "other log (they use the measured columns and the labels).",
        "",
        _md_table(
            ("column", "dtype", "unit", "present", "since", "meaning"),
            ((f"`{c.name}`", c.dtype, c.unit, c.present, c.since, c.description) for c in SIMULATION_COLUMNS),
        ),
        "",
        "## Parquet metadata of `simulate`",
        "",
        _md_table(
            ("key", "type", "present", "since", "meaning"),
            ((f"`{k.name}`", k.type, k.present, k.since, k.description) for k in SIMULATION_METADATA_KEYS),
        ),
    ]
    parts += [
        "",
        "## Exit status",
        "",
        _md_table(("status", "meaning", "what is written"), ((e.code, e.meaning, e.output) for e in EXIT_STATUSES)),
        "",
    ]
    return "\n".join(parts)
