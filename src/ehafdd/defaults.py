r"""The diagnosis configuration: what ``diagnose``, ``monitor`` and the library run by default.

One frozen :class:`DiagnosisConfig` says everything that decides a diagnosis besides the
log: the strategy, the bank (interacting IMM or independent filters), the measurements
(filtered or not, causal or zero-phase), where the measurement-noise covariance R comes
from, the bank's parameter set and the decision rule.  Two named instances:

:data:`PRODUCT`
    the configuration chosen on the diagnosis benchmark's development seeds
    (``ehafdd evaluate``): IMM-SVSF-VBL, independent bank, filtered causal measurements,
    R by eq. (6-8) on the first second of the log itself (each channel detrended), the
    bank's leakage and friction laws identified on the plant over 15-150 rad/s (the
    packaged file ``plant_identified.toml``), a 150 ms confirmation of every change with a
    fixed lag of 150 ms (a confirmed change is dated back to where its candidate began;
    every output row is final, and a stream writes it, 150 ms after its sample), nothing
    named while the trailing-mean pump speed is below 5 rad/s (undetermined at
    standstill, where no condition can be told from another), and the leakage / friction
    level columns.  ``ehafdd diagnose`` and ``ehafdd monitor``
    run it unless told otherwise; the benchmark's product configuration
    (``ehafdd.evaluation.PRODUCT_CONFIG``) and :data:`ehafdd.decision.PRODUCT_RULE` are
    views of it.
:data:`THESIS`
    what ``ehafdd reproduce`` runs: the printed parameter set, the interacting IMM,
    zero-phase filtered measurements, R by eq. (6-8) on the thesis segment 1.1-1.9 s of
    the Test 1 run (channel means removed) and the plain argmax of the smoothed
    probabilities (``--thesis``).

Sources of R (:attr:`DiagnosisConfig.r_source`): ``'data'`` (eq. 6-8 on the log: the
first ``r_window_s`` seconds, or the absolute ``r_segment_s``; estimated once, before
the diagnosis starts, and never again, so that a fault later in the log cannot inflate
it), ``'thesis'`` (the values of the parameter file, printed in Section 6.1), or the
path of a file: a calibration log (eq. 6-8 on it, same window) or a TOML / JSON file
holding R.

The decision rule (:class:`DecisionRule`) is defined here so that the configuration can
hold it; :mod:`ehafdd.decision` applies it.

References
----------
Thesis eq. (6-8) and Section 6.1 (R on a constant-speed segment of Test 1), Section
6.1.1 (moving-average probabilities, decisions by their maximum), Table 6-4.
"""

from __future__ import annotations

import dataclasses
import functools
import json
import math
import tomllib
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
from numpy.typing import NDArray

from .errors import EhafddError, ParameterError
from .measurements import DEFAULT_CUTOFF_HZ, command_is_steady, estimate_measurement_noise, steady_noise_window
from .params import EHAParams, default_params, params_from_dict
from .reference import R_SEGMENT_S

__all__ = [
    "DecisionRule",
    "DiagnosisConfig",
    "PRODUCT",
    "THESIS",
    "CONFIGS",
    "BANKS",
    "BANK_PARAMS",
    "PLANT_IDENTIFIED_FILE",
    "PLANT_IDENTIFIED_ORIFICE_FILE",
    "bank_parameters",
    "noise_from_data",
    "noise_from_file",
    "with_noise",
    "r_window_warnings",
    "resolve_noise",
    "needs_log_file",
    "r_window",
    "R_SEARCH_S",
]

#: A start-up-skipping R window (:attr:`DiagnosisConfig.r_settle_s` > 0) must start within this long
#: after the first sample of the log [s].
R_SEARCH_S = 10.0

#: Kinds of bank.
BANKS = ("interacting", "independent")
#: Packaged bank parameter sets: the printed thesis values, or the same with the leakage and
#: friction laws identified on the plant over 15-150 rad/s.
BANK_PARAMS = ("thesis", "plant-identified", "plant-identified-orifice")
#: Packaged file of the plant-identified bank with the leakage law of eq. 6-5 (``ehafdd calibrate
#: --bank-params FILE`` rewrites it).
PLANT_IDENTIFIED_FILE = "plant_identified.toml"
#: Packaged file of the plant-identified bank with the laminar + orifice leakage law (the product
#: bank; ``ehafdd calibrate --bank-params FILE --leakage-law orifice`` rewrites it).
PLANT_IDENTIFIED_ORIFICE_FILE = "plant_identified_orifice.toml"
_PACKAGED_FILES = {"plant-identified": PLANT_IDENTIFIED_FILE, "plant-identified-orifice": PLANT_IDENTIFIED_ORIFICE_FILE}


@dataclass(frozen=True)
class DecisionRule:
    """Parameters of the causal decision rule (:mod:`ehafdd.decision`).

    Parameters
    ----------
    threshold : float
        Minimum probability of the most probable class to name it (0 = always name one).
    hysteresis : float
        Lead over the decided class a challenger needs to become the candidate.
    confirm_s : float
        Time a new candidate must persist before it becomes the decision [s].
    gate_distance : float
        Separability gate (:func:`ehafdd.decision.separability_gate`): modes closer than
        this distance at the current speed are confusable (0 = no gate; 3.29 = 5 %
        pairwise confusion).
    gate_window_s : float
        Window of the gate's distances and of its trailing mean pump speed [s].
    min_speed_rad_s : float
        Below this trailing mean pump speed (same window) nothing is named: decision and
        levels undetermined (0 = off).  Near zero speed the conditions differ too little
        to be told apart (the separability map), whatever a bank's model says.
    evidence_nat_s : float
        Evidence confirmation (0 = off): a challenger c replaces the decided class d once
        :math:`\\int \\ln(p_c / p_d)\\,dt` since it became the candidate reaches this value
        [nat s] (and ``confirm_s`` has passed): a CUSUM on the log-probability ratio, fast
        when the new class is clearly more probable, slow when the two are close.
    lag_s : float
        Fixed lag [s] (0 = causal): a confirmed change is dated back to the first sample
        of its uninterrupted candidate run, by at most ``lag_s``, so the decision of the
        sample at time t is final at t + ``lag_s`` (the latency of every output row).
        ``lag_s = confirm_s`` dates every confirmed change back to where its candidate
        began; a larger lag only matters with the evidence confirmation.

    References
    ----------
    Fixed-lag decisions: the decision of a sample uses the data up to a fixed time after
    it, as fixed-lag smoothing does for a state estimate (Anderson and Moore, *Optimal
    Filtering*, 1979, Ch. 7).
    """

    threshold: float = 0.0
    hysteresis: float = 0.0
    confirm_s: float = 0.0
    gate_distance: float = 0.0
    gate_window_s: float = 0.1
    min_speed_rad_s: float = 0.0
    evidence_nat_s: float = 0.0
    lag_s: float = 0.0

    def __post_init__(self) -> None:
        for name, lo, hi in (("threshold", 0.0, 1.0), ("hysteresis", 0.0, 1.0), ("confirm_s", 0.0, np.inf),
                             ("gate_distance", 0.0, np.inf), ("gate_window_s", 1e-9, np.inf),
                             ("min_speed_rad_s", 0.0, np.inf), ("evidence_nat_s", 0.0, np.inf),
                             ("lag_s", 0.0, np.inf)):  # fmt: skip
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int | float) or not (lo <= float(v) <= hi):
                raise ParameterError(f"decision rule: {name} must be a number in [{lo}, {hi}], got {v!r}")

    def to_dict(self) -> dict[str, float]:
        """Plain dict."""
        return {"threshold": float(self.threshold), "hysteresis": float(self.hysteresis),
                "confirm_s": float(self.confirm_s), "gate_distance": float(self.gate_distance),
                "gate_window_s": float(self.gate_window_s), "min_speed_rad_s": float(self.min_speed_rad_s),
                "evidence_nat_s": float(self.evidence_nat_s), "lag_s": float(self.lag_s)}  # fmt: skip

    def describe(self) -> str:
        """Short text: ``argmax``, or the active parts (``hysteresis 0.1, 200 ms confirmation``)."""
        parts = []
        if self.threshold > 0:
            parts.append(f"threshold {self.threshold:g}")
        if self.hysteresis > 0:
            parts.append(f"hysteresis {self.hysteresis:g}")
        if self.confirm_s > 0:
            parts.append(f"{self.confirm_s * 1e3:g} ms confirmation")
        if self.gate_distance > 0:
            parts.append(f"separability gate {self.gate_distance:g}")
        if self.min_speed_rad_s > 0:
            parts.append(f"undetermined below {self.min_speed_rad_s:g} rad/s")
        if self.evidence_nat_s > 0:
            parts.append(f"evidence {self.evidence_nat_s:g} nat s")
        if self.lag_s > 0:
            parts.append(f"fixed lag {self.lag_s * 1e3:g} ms")
        return "argmax" if not parts else ", ".join(parts)


@dataclass(frozen=True)
class DiagnosisConfig:
    """Everything that decides a diagnosis besides the log (module docstring).

    Parameters
    ----------
    name : str
        ``'product'``, ``'thesis'``, or ``'custom'`` once a field was changed from one of them.
    strategy : str
        A registered strategy (:func:`ehafdd.strategies.strategy_names`).
    bank : {'interacting', 'independent'}
        IMM mixing, or independent mode filters with the Markov prior on the
        probabilities only.
    filtered : bool
        Low-pass the measurements (and use the filtered R).
    zero_phase : bool
        Offline zero-phase measurements of the thesis (zero-phase Butterworth, central
        differences) instead of the causal ones a stream can compute.
    cutoff_hz : float
        Low-pass cut-off [Hz].
    r_source : str
        ``'data'``, ``'thesis'`` or the path of a calibration log or an R file.
    r_window_s : float
        Head window of eq. (6-8) [s] (``r_source`` data or a calibration log, when
        ``r_segment_s`` is None).
    r_segment_s : (float, float) or None
        Absolute window of eq. (6-8) instead of the head (the thesis segment 1.1-1.9 s).
    r_detrend : bool
        Remove a least-squares line per channel (else the channel mean).
    r_settle_s : float
        Start-up skip of the head window (0 = the first ``r_window_s`` seconds exactly): the
        window is the first steady stretch of the pump-speed command from ``r_settle_s``
        after its start (the log's start counts as a step: a log may start from rest), at
        most ``r_window_s`` and at least half of it long, starting within the first
        :data:`R_SEARCH_S` seconds (:func:`ehafdd.measurements.steady_noise_window`); the
        plain head when no stretch qualifies.
    bank_params : {'thesis', 'plant-identified', 'plant-identified-orifice'}
        Packaged parameter set of the bank (``--params FILE`` replaces it).
    rule : DecisionRule
    levels : bool
        Also decide the leakage and friction levels (``leakage_level``, ``friction_level``).

    References
    ----------
    Thesis eq. (6-8) and Section 6.1 (R on a segment of a run), Section 6.1.1 (decisions).
    """

    name: str
    strategy: str
    bank: str = "interacting"
    filtered: bool = True
    zero_phase: bool = False
    cutoff_hz: float = DEFAULT_CUTOFF_HZ
    r_source: str = "data"
    r_window_s: float = 1.0
    r_segment_s: tuple[float, float] | None = None
    r_detrend: bool = True
    r_settle_s: float = 0.0
    bank_params: str = "thesis"
    rule: DecisionRule = field(default_factory=DecisionRule)
    levels: bool = False

    def __post_init__(self) -> None:
        if self.bank not in BANKS:
            raise ParameterError(f"bank must be one of {', '.join(BANKS)}, got {self.bank!r}")
        if self.bank_params not in BANK_PARAMS:
            raise ParameterError(f"bank_params must be one of {', '.join(BANK_PARAMS)}, got {self.bank_params!r}")
        if not isinstance(self.rule, DecisionRule):
            raise ParameterError(f"rule must be a DecisionRule, got {type(self.rule).__name__}")
        if not isinstance(self.r_source, str) or not self.r_source:
            raise ParameterError(f"r_source must be 'data', 'thesis' or a file path, got {self.r_source!r}")
        if not (math.isfinite(self.r_window_s) and self.r_window_s > 0):
            raise ParameterError(f"r_window_s must be a finite number of seconds > 0, got {self.r_window_s!r}")
        if not (math.isfinite(self.r_settle_s) and self.r_settle_s >= 0):
            raise ParameterError(f"r_settle_s must be a finite number of seconds >= 0, got {self.r_settle_s!r}")
        if not (math.isfinite(self.cutoff_hz) and self.cutoff_hz > 0):
            raise ParameterError(f"cutoff_hz must be finite and > 0, got {self.cutoff_hz!r}")
        if self.r_segment_s is not None:
            a, b = (float(v) for v in self.r_segment_s)
            if not (math.isfinite(a) and math.isfinite(b) and b > a):
                raise ParameterError(f"r_segment_s must be (start, stop) with stop > start, got {self.r_segment_s!r}")
            object.__setattr__(self, "r_segment_s", (a, b))

    @property
    def interacting(self) -> bool:
        """True for the IMM (mixing) bank."""
        return self.bank == "interacting"

    @property
    def causal(self) -> bool:
        """Causal (streamable) measurements."""
        return not self.zero_phase

    @property
    def decision_latency_s(self) -> float:
        """Time after a sample at which its decision is final and output [s]: the rule's fixed lag (0: at once)."""
        return float(self.rule.lag_s)

    def replace(self, **changes: Any) -> DiagnosisConfig:
        """Copy with ``changes``; the name becomes ``'custom'`` when a value changed (unless ``name`` is given).

        Parameters
        ----------
        **changes
            Field values (as :func:`dataclasses.replace`).
        """
        new = dataclasses.replace(self, **changes)
        if "name" not in changes and new != self:
            new = dataclasses.replace(new, name="custom")
        return new

    def r_description(self) -> str:
        """Where R comes from, in words."""
        if self.r_source == "thesis":
            return "R of the parameter file (thesis Section 6.1)"
        if self.r_segment_s is not None:
            where = f"{self.r_segment_s[0]:g}-{self.r_segment_s[1]:g} s"
        elif self.r_settle_s > 0:
            where = (f"the first steady {self.r_window_s:g} s (from {self.r_settle_s:g} s after the start and after "
                     f"any pump-speed step, within the first {R_SEARCH_S:g} s)")  # fmt: skip
        else:
            where = f"the first {self.r_window_s:g} s"
        how = ", detrended" if self.r_detrend else ""
        src = "the log" if self.r_source == "data" else Path(self.r_source).name
        if self.r_source != "data" and Path(self.r_source).suffix.lower() in (".toml", ".json"):
            return f"R from {src}"
        return f"R by eq. 6-8 on {where} of {src}{how}"

    def describe(self) -> str:
        """One line: ``product (imm-svsf-vbl, independent bank, R by eq. 6-8 on the first 1 s of the log, ...)``.

        References
        ----------
        Thesis eq. (6-8) (the data estimate of R).
        """
        meas = ("filtered" if self.filtered else "unfiltered") + (" zero-phase" if self.zero_phase else " causal")
        parts = [self.strategy, f"{self.bank} bank", f"{meas} measurements", self.r_description(),
                 f"{self.bank_params} bank parameters", f"decision {self.rule.describe()}"]  # fmt: skip
        if self.levels:
            parts.append("levels")
        if self.rule.lag_s > 0:
            parts.append(f"each row final {self.rule.lag_s * 1e3:g} ms after its sample")
        return f"{self.name} ({', '.join(parts)})"

    def to_dict(self) -> dict[str, Any]:
        """Plain dict (the ``config`` key of ``--json``)."""
        return {
            "name": self.name,
            "strategy": self.strategy,
            "bank": self.bank,
            "filtered": self.filtered,
            "zero_phase": self.zero_phase,
            "cutoff_hz": float(self.cutoff_hz),
            "r_source": self.r_source,
            "r_window_s": float(self.r_window_s),
            "r_segment_s": None if self.r_segment_s is None else list(self.r_segment_s),
            "r_detrend": self.r_detrend,
            "r_settle_s": float(self.r_settle_s),
            "bank_params": self.bank_params,
            "rule": self.rule.to_dict(),
            "levels": self.levels,
            "decision_latency_s": self.decision_latency_s,
        }


#: The product default of ``diagnose``, ``monitor`` and the library (module docstring).  The
#: values are those the diagnosis benchmark chose on its development seeds.
PRODUCT = DiagnosisConfig(
    name="product",
    strategy="imm-svsf-vbl",
    bank="independent",
    filtered=True,
    zero_phase=False,
    r_source="data",
    r_window_s=1.0,
    r_segment_s=None,
    r_detrend=True,
    bank_params="plant-identified-orifice",
    rule=DecisionRule(confirm_s=0.15, min_speed_rad_s=5.0, lag_s=0.15),
    levels=True,
)

#: The settings of ``ehafdd reproduce`` (``--thesis``): printed parameters, IMM, zero-phase filtered
#: measurements, R by eq. (6-8) on 1.1-1.9 s (the Test 1 segment, means removed), argmax decisions.
THESIS = DiagnosisConfig(
    name="thesis",
    strategy="imm-svsf-vbl",
    bank="interacting",
    filtered=True,
    zero_phase=True,
    r_source="data",
    r_window_s=1.0,
    r_segment_s=R_SEGMENT_S,
    r_detrend=False,
    bank_params="thesis",
    rule=DecisionRule(),
    levels=False,
)

#: Named configurations.
CONFIGS = {"product": PRODUCT, "thesis": THESIS}


@functools.lru_cache(maxsize=4)
def _packaged(name: str) -> EHAParams:
    if name == "thesis":
        return default_params()
    file = _PACKAGED_FILES[name]
    text = resources.files("ehafdd").joinpath(f"data/{file}").read_text(encoding="utf-8")
    return params_from_dict(tomllib.loads(text), file)


def bank_parameters(config: DiagnosisConfig) -> EHAParams:
    """The packaged parameter set named by ``config.bank_params``.

    ``'plant-identified'`` is the file written by ``ehafdd calibrate --bank-params``
    (leakage eq. 5-10 and friction eq. 5-13 fitted on the rig simulator's steady states
    at 15-150 rad/s); ``'plant-identified-orifice'`` (the product bank) the same fit with
    the laminar + orifice leakage law instead of eq. 6-5 (``--leakage-law orifice``); a
    user's own actuator comes with its own file instead (``--params FILE``).

    Parameters
    ----------
    config : DiagnosisConfig

    References
    ----------
    Thesis eq. (5-10), eq. (5-13) (the identified laws), Tables 6-1..6-3 (printed values).
    """
    return _packaged(config.bank_params)


def with_noise(params: EHAParams, noise: dict[str, NDArray[np.float64]], filtered: bool) -> EHAParams:
    """``params`` whose R of the given measurement kind (filtered or not) is ``noise``.

    Parameters
    ----------
    params : EHAParams
    noise : dict
        ``{"ekf": (2, 2), "svsf": (4, 4)}`` (:func:`ehafdd.measurements.estimate_measurement_noise`).
    filtered : bool
    """
    r = dict(params.filters.measurement_noise_cov)
    meas = "filtered" if filtered else "unfiltered"
    for kind in ("ekf", "svsf"):
        r[f"{kind}_{meas}"] = np.asarray(noise[kind], dtype=float)
    return params.replace(filters=dataclasses.replace(params.filters, measurement_noise_cov=r))


def noise_from_data(
    config: DiagnosisConfig, run: pd.DataFrame, sample_time: float | None = None
) -> dict[str, NDArray[np.float64]]:
    """R of eq. (6-8) on the window of ``config`` of ``run`` (the measurements the bank will see).

    Parameters
    ----------
    config : DiagnosisConfig
    run : DataFrame
        The log, or at least its rows up to the end of the window (the estimate depends
        only on them for causal measurements, so a stream and a batch run agree).
    sample_time : float, optional
        Sample period of the causal differences [s] (the parameter file's).

    References
    ----------
    Thesis eq. (6-8), Section 6.1.
    """
    return estimate_measurement_noise(run, config.filtered, segment_s=r_window(config, run)[0],
                                      detrend=config.r_detrend, causal=config.causal, window_s=config.r_window_s,
                                      cutoff_hz=config.cutoff_hz, sample_time=sample_time)  # fmt: skip


def r_window(config: DiagnosisConfig, run: pd.DataFrame) -> tuple[tuple[float, float] | None, bool]:
    """The absolute window of eq. (6-8) that ``config`` names on ``run``, and whether the rows given decide it.

    ``config.r_segment_s`` when set; else with ``r_settle_s > 0`` the steady window of
    :func:`ehafdd.measurements.steady_noise_window` (the plain head when none qualifies);
    else None (the first ``r_window_s`` seconds).  ``final`` is False while more rows of
    the same log could still move the window (a stream reads on until it is True).

    Parameters
    ----------
    config : DiagnosisConfig
    run : DataFrame
        The log, or its first rows (``t`` and ``omega_cmd``).

    References
    ----------
    Thesis eq. (6-8), Section 6.1.
    """
    t = run["t"].to_numpy(dtype=float)
    if config.r_segment_s is not None:
        return config.r_segment_s, bool(t.size and t[-1] >= config.r_segment_s[1])
    if config.r_settle_s <= 0:
        return None, bool(t.size and t[-1] >= t[0] + config.r_window_s)
    win, final = steady_noise_window(t, run["omega_cmd"].to_numpy(dtype=float), config.r_window_s,
                                     config.r_settle_s, R_SEARCH_S)  # fmt: skip
    if win is None and final and t.size:
        win = (float(t[0]), float(t[0]) + config.r_window_s)  # the plain head
    return win, final


def _matrix(v: Any, n: int, where: str) -> NDArray[np.float64]:
    a = np.asarray(v, dtype=float)
    if a.shape == (n,):
        a = np.diag(a)
    if a.shape != (n, n) or not np.all(np.isfinite(a)):
        raise ParameterError(f"{where}: must be {n} finite values (the diagonal) or a {n}x{n} matrix")
    if not (np.allclose(a, a.T) and np.all(np.linalg.eigvalsh(0.5 * (a + a.T)) > 0)):
        raise ParameterError(f"{where}: must be symmetric positive definite")
    return a


def noise_from_file(path: str, filtered: bool) -> dict[str, NDArray[np.float64]] | None:
    """R from a TOML or JSON file, or None when ``path`` is not one (a calibration log).

    The file holds ``ekf_filtered``, ``svsf_filtered`` (and/or the ``_unfiltered`` pair),
    each a 2x2 / 4x4 matrix or its diagonal, at the top level or in a
    ``measurement_noise_cov`` or ``measurement_noise_diag`` table, itself at the top level
    or under ``filters`` (a parameter file qualifies).

    Parameters
    ----------
    path : str
    filtered : bool
        Which pair is read.
    """
    p = Path(path)
    suffix = p.suffix.lower()
    if suffix not in (".toml", ".json"):
        return None
    try:
        text = p.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise EhafddError(f"--r-source {path}: no such file") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise EhafddError(f"--r-source {path}: cannot read ({exc.__class__.__name__})") from None
    try:
        data = tomllib.loads(text) if suffix == ".toml" else json.loads(text)
    except (tomllib.TOMLDecodeError, json.JSONDecodeError) as exc:
        raise EhafddError(f"--r-source {path}: not valid {suffix[1:].upper()} ({exc})") from None
    if not isinstance(data, dict):
        raise EhafddError(f"--r-source {path}: expected a table of R matrices")
    table: Any = data
    if isinstance(table.get("filters"), dict):
        table = table["filters"]
    for key in ("measurement_noise_cov", "measurement_noise_diag"):
        if isinstance(table.get(key), dict):
            table = table[key]
            break
    meas = "filtered" if filtered else "unfiltered"
    out = {}
    for kind, n in (("ekf", 2), ("svsf", 4)):
        key = f"{kind}_{meas}"
        if not isinstance(table, dict) or key not in table:
            raise EhafddError(f"--r-source {path}: no '{key}' (R of the {meas} measurements)")
        out[kind] = _matrix(table[key], n, f"--r-source {path}: {key}")
    return out


def r_window_warnings(config: DiagnosisConfig, run: pd.DataFrame, noise: dict[str, NDArray[np.float64]],
                      params: EHAParams) -> list[str]:  # fmt: skip
    """Reasons not to trust an R estimated on the window of ``run`` (empty when none).

    Checked: a labelled window that is not all Normal (condition 1); a pump-speed command
    that is not steady (its range over the window above 10 % of its mean magnitude, at
    least 5 rad/s); an estimated pressure or velocity variance more than 10 times the
    parameter file's (a transient or a fault rather than sensor noise).

    Parameters
    ----------
    config : DiagnosisConfig
    run : DataFrame
    noise : dict
        The estimate (:func:`noise_from_data`).
    params : EHAParams
        The bank's parameters (their R is the yardstick).
    """
    t = run["t"].to_numpy(dtype=float)
    win = r_window(config, run)[0]
    if win is None:
        win = (float(t[0]), float(t[0]) + config.r_window_s) if t.size else (0.0, 0.0)
    sel = (t >= win[0]) & (t < win[1])
    out: list[str] = []
    if "condition" in run.columns:
        c = run["condition"].to_numpy()[sel]
        other = sorted({int(v) for v in np.unique(c)} - {1})
        if other:
            out.append(f"the R window holds condition(s) {', '.join(map(str, other))}, not only normal running")
    om = run["omega_cmd"].to_numpy(dtype=float)[sel]
    if not command_is_steady(om):
        out.append(f"the pump-speed command is not steady in the R window (range {float(np.ptp(om)):.1f} rad/s)")
    ref = np.diag(params.filters.measurement_cov("svsf", config.filtered))
    est = np.diag(noise["svsf"])
    for i, what in ((1, "velocity"), (3, "pressure")):
        if est[i] > 10.0 * ref[i]:
            hint = "" if config.r_settle_s > 0 or config.r_segment_s is not None else "; --r-settle skips a start-up"
            out.append(f"the {what} variance in the R window is {est[i] / ref[i]:.0f} x the parameter file's "
                       f"(a transient or a fault, not sensor noise?{hint})")  # fmt: skip
    return out


def needs_log_file(config: DiagnosisConfig) -> bool:
    """True when ``config.r_source`` names a calibration log (not ``data``, ``thesis`` or a TOML/JSON R file).

    Parameters
    ----------
    config : DiagnosisConfig
    """
    return config.r_source not in ("data", "thesis") and Path(config.r_source).suffix.lower() not in (".toml", ".json")


def resolve_noise(
    config: DiagnosisConfig, params: EHAParams, run: pd.DataFrame | None = None, r_log: pd.DataFrame | None = None
) -> tuple[EHAParams, list[str]]:
    """``params`` with the R that ``config`` names, and the reasons not to trust it (empty: none).

    Parameters
    ----------
    config : DiagnosisConfig
    params : EHAParams
        The bank's parameters (:func:`bank_parameters` or the user's own).
    run : DataFrame, optional
        The log, or its rows up to the end of the R window (``r_source='data'``).
    r_log : DataFrame, optional
        The calibration log that ``r_source`` names (read by the caller,
        :func:`needs_log_file`).

    References
    ----------
    Thesis eq. (6-8), Section 6.1.
    """
    if config.r_source == "thesis":
        return params, []
    if config.r_source == "data":
        src, where = run, "the log"
    else:
        noise = noise_from_file(config.r_source, config.filtered)
        if noise is not None:
            return with_noise(params, noise, config.filtered), []
        src, where = r_log, f"r_source {config.r_source}"
    if src is None:
        raise ParameterError(f"R by eq. 6-8: no data given for {where}")
    try:
        noise = noise_from_data(config, src, params.actuator.sample_time)
    except EhafddError as exc:
        raise EhafddError(f"{where}: {exc} (use R source 'thesis' or a calibration log)") from None
    return with_noise(params, noise, config.filtered), r_window_warnings(config, src, noise, params)
