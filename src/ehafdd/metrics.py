r"""Metrics of fault detection and diagnosis (Chapter 6 and beyond).

Pure functions over time-first arrays: mode probabilities ``(T, n)`` (column ``j`` is
the probability of mode ``j + 1`` in Table 6-4 numbering), true condition labels
``(T,)`` holding the 1-based condition numbers, sample times ``(T,)`` in seconds.

Thesis metrics
--------------
:func:`confusion_matrix`
    Mean mode probability per true condition, rows = model, columns = true
    condition (the stated convention of Tables 6-6..6-19; columns sum to one).
:func:`rmse`
    Root-mean-square estimation error per state (Tables 6-9 and 6-13).

Beyond the thesis
-----------------
:func:`switch_delays`
    Detection and isolation delay after each condition change.  *Isolation* delay:
    time from the change until the new true mode is the most probable and stays so
    for ``hold_s`` (50 ms by default).  *Detection* delay: time until the previous
    condition's mode stops being the most probable, for ``hold_s``.  Both are searched
    only up to the next change; NaN if never reached within the segment.
:func:`false_alarm_rate`
    Share of steady normal-running samples whose decision is not "normal".
:func:`argmax_decisions`, :func:`accuracy`
    Decisions by argmax with optional hysteresis and their agreement with the truth.
:func:`nees`, :func:`nis`, :func:`chi2_interval`
    Normalised estimation-error / innovation squared and their chi-square bounds.
:func:`dx_metrics`
    Diagnostic-competition (DX benchmark) definitions: true detection rate (share
    of faulty samples flagged), false-alarm rate (share of fault-free samples
    flagged), fault isolation accuracy (mean probability given to the true condition
    over correctly detected samples), detection delay (first alarm after each fault
    onset minus the onset; alarms before the onset count as false alarms).
:func:`monte_carlo`
    Element-wise mean and standard deviation over N runs, ignoring NaN.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numba
import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy import stats

from .decision import decide_samples
from .errors import EhafddError

__all__ = [
    "STATE_NAMES",
    "MetricsError",
    "confusion_matrix",
    "correct_mode_probability",
    "mean_correct_probability",
    "rmse",
    "change_points",
    "first_held",
    "SwitchDelay",
    "switch_delays",
    "argmax_decisions",
    "accuracy",
    "false_alarm_rate",
    "segment_means",
    "steady_mask",
    "switch_rate",
    "nees",
    "nis",
    "chi2_interval",
    "ConsistencySummary",
    "consistency",
    "DXMetrics",
    "dx_metrics",
    "MonteCarloStat",
    "monte_carlo",
]

#: Column names of the RMSE tables 6-9 and 6-13 (state order x1..x4).
STATE_NAMES = ("position_m", "velocity_m_s", "acceleration_m_s2", "pressure_pa")


class MetricsError(EhafddError, ValueError):
    """Inputs of a metric have inconsistent shapes or invalid values."""


# --------------------------------------------------------------------------- helpers


def _probs(p: ArrayLike) -> NDArray[np.float64]:
    a = np.asarray(p, dtype=float)
    if a.ndim != 2:
        raise MetricsError(f"mode probabilities must be a (T, n) array, got shape {a.shape}")
    return a


def _labels(true_condition: ArrayLike, T: int, n_modes: int | None = None) -> NDArray[np.int64]:
    c = np.asarray(true_condition)
    if c.ndim != 1 or c.shape[0] != T:
        raise MetricsError(f"true condition must have shape ({T},), got {c.shape}")
    if not np.issubdtype(c.dtype, np.integer):
        if not np.all(np.isfinite(c)) or np.any(c != np.round(c)):
            raise MetricsError("true condition labels must be integers (1-based condition numbers)")
        c = c.astype(np.int64)
    c = c.astype(np.int64)
    if T and c.min() < 1:
        raise MetricsError(f"true condition labels are 1-based; got {int(c.min())}")
    if n_modes is not None and T and c.max() > n_modes:
        raise MetricsError(f"true condition {int(c.max())} exceeds the number of modes {n_modes}")
    return c


def _times(t: ArrayLike, T: int) -> NDArray[np.float64]:
    a = np.asarray(t, dtype=float)
    if a.ndim != 1 or a.shape[0] != T:
        raise MetricsError(f"time vector must have shape ({T},), got {a.shape}")
    return a


def _dt(t: NDArray[np.float64]) -> float:
    if t.shape[0] < 2:
        raise MetricsError("need at least 2 samples to know the sample period")
    return float(np.median(np.diff(t)))


# --------------------------------------------------------------------------- thesis metrics


def confusion_matrix(
    probabilities: ArrayLike, true_condition: ArrayLike, n_conditions: int | None = None
) -> NDArray[np.float64]:
    r"""Confusion matrix of mean mode probability (Tables 6-6..6-19).

    .. math:: C_{ij} = \frac{1}{|K_j|}\sum_{k \in K_j} \mu_{i,k}, \qquad
              K_j = \{k : \text{true condition at } k = j\}

    Parameters
    ----------
    probabilities : array_like, shape (T, n)
        Mode probabilities mu (raw or smoothed).
    true_condition : array_like of int, shape (T,)
        True condition number (1-based) at each sample.
    n_conditions : int, optional
        Number of true-condition columns (default ``n``).

    Returns
    -------
    ndarray, shape (n, n_conditions)
        Rows = model, columns = true condition.  A column whose condition never
        occurs is NaN.
    """
    p = _probs(probabilities)
    T, n = p.shape
    nc = n if n_conditions is None else int(n_conditions)
    c = _labels(true_condition, T, nc)
    out = np.full((n, nc), np.nan)
    for j in range(nc):
        sel = c == j + 1
        if sel.any():
            out[:, j] = p[sel].mean(axis=0)
    return out


def correct_mode_probability(confusion: ArrayLike) -> NDArray[np.float64]:
    """Diagonal of a confusion matrix: mean probability of the correct mode per condition."""
    m = np.asarray(confusion, dtype=float)
    if m.ndim != 2:
        raise MetricsError(f"confusion matrix must be 2-D, got shape {m.shape}")
    return np.diagonal(m).copy()


def mean_correct_probability(confusion: ArrayLike) -> float:
    """Mean of the diagonal over the conditions present (NaN columns ignored)."""
    d = correct_mode_probability(confusion)
    d = d[np.isfinite(d)]
    return float(d.mean()) if d.size else float("nan")


def rmse(estimate: ArrayLike, truth: ArrayLike, mask: ArrayLike | None = None) -> NDArray[np.float64]:
    r"""Root-mean-square error per state column (Tables 6-9, 6-13).

    .. math:: \mathrm{RMSE}_i = \sqrt{\tfrac{1}{T}\sum_k (\hat x_{i,k} - x_{i,k})^2}

    Parameters
    ----------
    estimate, truth : array_like, shape (T, n)
    mask : array_like of bool, shape (T,), optional
        Samples to include (e.g. skip the initial transient).

    Returns
    -------
    ndarray, shape (n,)
    """
    e = np.asarray(estimate, dtype=float)
    x = np.asarray(truth, dtype=float)
    if e.ndim == 1:
        e = e[:, None]
    if x.ndim == 1:
        x = x[:, None]
    if e.shape != x.shape:
        raise MetricsError(f"estimate {e.shape} and truth {x.shape} differ in shape")
    d = e - x
    if mask is not None:
        m = np.asarray(mask, dtype=bool)
        if m.shape != (d.shape[0],):
            raise MetricsError(f"mask must have shape ({d.shape[0]},), got {m.shape}")
        d = d[m]
    if d.shape[0] == 0:
        raise MetricsError("no samples to compute the RMSE on")
    return np.sqrt(np.mean(d**2, axis=0))


# --------------------------------------------------------------------------- decisions and delays


def change_points(true_condition: ArrayLike) -> NDArray[np.int64]:
    """Indices ``k > 0`` where the true condition differs from the sample before."""
    c = np.asarray(true_condition)
    if c.ndim != 1:
        raise MetricsError(f"true condition must be 1-D, got shape {c.shape}")
    return np.flatnonzero(c[1:] != c[:-1]).astype(np.int64) + 1


def first_held(ok: ArrayLike, hold: int) -> int:
    """First index ``i`` with ``ok[i:i+hold]`` all True (-1 if none).

    The start of the first run of at least ``hold`` consecutive True values: the sample
    from which a decision has held for ``hold`` samples (the delays of :func:`switch_delays`
    and of the benchmark's scoring).

    Parameters
    ----------
    ok : array_like of bool, shape (T,)
        Per-sample condition.
    hold : int
        Run length in samples (<= 1: the first True).

    Returns
    -------
    int
        The index, or -1 when no run of ``hold`` fits in ``ok``.

    Examples
    --------
    >>> first_held([True, False, True, True, True], 3)
    2
    >>> first_held([True, False, True], 2)
    -1
    """
    ok = np.asarray(ok, dtype=bool)
    if hold <= 1:
        idx = np.flatnonzero(ok)
        return int(idx[0]) if idx.size else -1
    if ok.shape[0] < hold:
        return -1
    cs = np.concatenate([[0], np.cumsum(ok.astype(np.int64))])
    full = np.flatnonzero(cs[hold:] - cs[:-hold] == hold)
    return int(full[0]) if full.size else -1


@dataclass(frozen=True)
class SwitchDelay:
    """Delays after one condition change.

    Attributes
    ----------
    time_s : float
        Time of the change [s].
    previous, condition : int
        Condition before and after the change (``previous = 0`` for the run start).
    detection_delay_s : float
        Until the previous condition's mode stops being the most probable (held);
        NaN at the run start or if never within the segment.
    isolation_delay_s : float
        Until the new condition's mode is the most probable (held); NaN if never.
    """

    time_s: float
    previous: int
    condition: int
    detection_delay_s: float
    isolation_delay_s: float


def switch_delays(
    probabilities: ArrayLike,
    true_condition: ArrayLike,
    t: ArrayLike,
    hold_s: float = 0.05,
    include_start: bool = False,
) -> list[SwitchDelay]:
    """Detection and isolation delays after each condition change.

    Parameters
    ----------
    probabilities : array_like, shape (T, n)
        Mode probabilities, normally the 200-sample moving average.
    true_condition : array_like of int, shape (T,)
    t : array_like, shape (T,)
        Sample times [s].
    hold_s : float
        How long the decision must persist to count (50 ms by default); the hold
        window must fit before the next change (or the end of the run).
    include_start : bool
        Also score the run start as a change (isolation delay from ``t[0]``; used
        for Test 2 where each condition runs on its own).

    Returns
    -------
    list of SwitchDelay
        One per change, in time order.
    """
    p = _probs(probabilities)
    T, n = p.shape
    c = _labels(true_condition, T, n)
    tt = _times(t, T)
    hold = max(1, int(round(hold_s / _dt(tt)))) if T > 1 else 1
    dec = np.argmax(p, axis=1) + 1
    cps = list(change_points(c))
    starts = ([0] if include_start else []) + cps
    bounds = cps + [T]
    out: list[SwitchDelay] = []
    for s in starts:
        e = next(b for b in bounds if b > s)
        seg = dec[s:e]
        new = int(c[s])
        k_iso = first_held(seg == new, hold)
        iso = float(tt[s + k_iso] - tt[s]) if k_iso >= 0 else float("nan")
        if s == 0:
            prev, det = 0, float("nan")
        else:
            prev = int(c[s - 1])
            k_det = first_held(seg != prev, hold)
            det = float(tt[s + k_det] - tt[s]) if k_det >= 0 else float("nan")
        out.append(SwitchDelay(float(tt[s]), prev, new, det, iso))
    return out


def argmax_decisions(probabilities: ArrayLike, hysteresis: float = 0.0) -> NDArray[np.int64]:
    """Decided condition (1-based) at each sample: argmax, optionally with hysteresis.

    With ``hysteresis = h > 0`` the decision moves from the current mode ``d`` to the
    most probable mode ``c`` only when ``mu_c - mu_d > h`` (a Schmitt trigger on the
    probability margin), which suppresses chattering near ties: the package's one
    trigger, :func:`ehafdd.decision.decide_samples`.

    Parameters
    ----------
    probabilities : array_like, shape (T, n)
    hysteresis : float
        Probability margin, 0 <= h < 1.

    Returns
    -------
    ndarray of int, shape (T,)
    """
    p = _probs(probabilities)
    if not 0.0 <= hysteresis < 1.0:
        raise MetricsError(f"hysteresis must be in [0, 1), got {hysteresis}")
    if hysteresis == 0.0 or p.shape[0] == 0:
        return np.argmax(p, axis=1).astype(np.int64) + 1
    return decide_samples(np.ascontiguousarray(p), 0.0, float(hysteresis)) + 1


def accuracy(decisions: ArrayLike, true_condition: ArrayLike, mask: ArrayLike | None = None) -> float:
    """Share of samples whose decision equals the true condition."""
    d = np.asarray(decisions)
    c = np.asarray(true_condition)
    if d.shape != c.shape or d.ndim != 1:
        raise MetricsError(f"decisions {d.shape} and true condition {c.shape} must be equal 1-D shapes")
    ok = d == c
    if mask is not None:
        ok = ok[np.asarray(mask, dtype=bool)]
    return float(ok.mean()) if ok.size else float("nan")


def steady_mask(c: ArrayLike, t: ArrayLike, settle_s: float) -> NDArray[np.bool_]:
    """True except within ``settle_s`` after the run start and each condition change."""
    c = np.asarray(c)
    t = np.asarray(t, dtype=float)
    m = np.ones(c.shape[0], dtype=bool)
    if settle_s <= 0:
        return m
    for s in [0, *change_points(c)]:
        m[(t >= t[s]) & (t < t[s] + settle_s)] = False
    return m


def false_alarm_rate(
    decisions: ArrayLike,
    true_condition: ArrayLike,
    t: ArrayLike | None = None,
    normal: int = 1,
    settle_s: float = 0.0,
) -> float:
    """Share of steady normal-running samples whose decision is not ``normal``.

    Parameters
    ----------
    decisions, true_condition : array_like of int, shape (T,)
    t : array_like, shape (T,), optional
        Needed with ``settle_s``.
    normal : int
        Number of the fault-free condition (1 in Table 6-4).
    settle_s : float
        Samples within this time after the run start or a change are not "steady"
        and are excluded.

    Returns
    -------
    float
        NaN if the run has no steady normal samples.
    """
    d = np.asarray(decisions)
    c = _labels(true_condition, d.shape[0])
    m = c == normal
    if settle_s > 0:
        if t is None:
            raise MetricsError("settle_s needs the time vector t")
        m &= steady_mask(c, _times(t, c.shape[0]), settle_s)
    if not m.any():
        return float("nan")
    return float(np.mean(d[m] != normal))


def segment_means(probabilities: ArrayLike, t: ArrayLike, edges_s: ArrayLike) -> NDArray[np.float64]:
    """Mean of each column over consecutive time segments ``[edges[i], edges[i+1])``.

    Used for Test 3 (Figures 6-45, 6-47, 6-49: mean mode probability per leakage
    level).  Returns shape ``(len(edges) - 1, n)``, NaN rows for empty segments.
    """
    p = _probs(probabilities)
    tt = _times(t, p.shape[0])
    e = np.asarray(edges_s, dtype=float)
    if e.ndim != 1 or e.size < 2 or np.any(np.diff(e) <= 0):
        raise MetricsError("segment edges must be an increasing sequence of at least 2 times")
    out = np.full((e.size - 1, p.shape[1]), np.nan)
    for i in range(e.size - 1):
        sel = (tt >= e[i]) & (tt < e[i + 1])
        if sel.any():
            out[i] = p[sel].mean(axis=0)
    return out


def switch_rate(decisions: ArrayLike, t: ArrayLike) -> float:
    """Decision changes per second (a chattering measure, Section 6.3's FBL remark).

    Parameters
    ----------
    decisions : array_like of int, shape (T,)
    t : array_like, shape (T,)
        Sample times [s]; the duration is ``T * dt``.
    """
    d = np.asarray(decisions)
    tt = _times(t, d.shape[0])
    if d.shape[0] < 2:
        return float("nan")
    return float(np.count_nonzero(d[1:] != d[:-1]) / (d.shape[0] * _dt(tt)))


# --------------------------------------------------------------------------- consistency


@numba.njit(cache=True)
def _quadratic_chol(e, C, out):  # pragma: no cover - compiled
    """out[t] = e_t^T C_t^-1 e_t by an in-place Cholesky per sample; NaN where C_t is not PD."""
    T, n = e.shape
    L = np.empty((n, n))
    y = np.empty(n)
    for t in range(T):
        ok = True
        for i in range(n):
            for j in range(i + 1):
                s = C[t, i, j]
                for k in range(j):
                    s -= L[i, k] * L[j, k]
                if i == j:
                    if not s > 0.0:
                        ok = False
                        break
                    L[i, i] = np.sqrt(s)
                else:
                    L[i, j] = s / L[j, j]
            if not ok:
                break
        if not ok:
            out[t] = np.nan
            continue
        q = 0.0
        for i in range(n):
            s = e[t, i]
            for k in range(i):
                s -= L[i, k] * y[k]
            y[i] = s / L[i, i]
            q += y[i] * y[i]
        out[t] = q


def _quadratic(e: NDArray[np.float64], C: NDArray[np.float64], not_pd: str) -> NDArray[np.float64]:
    if not_pd not in ("raise", "nan"):
        raise MetricsError(f"not_pd must be 'raise' or 'nan', got {not_pd!r}")
    if e.ndim == 1:
        e = e[:, None]
    T, n = e.shape
    if C.shape != (T, n, n):
        raise MetricsError(f"covariances must have shape ({T}, {n}, {n}), got {C.shape}")
    out = np.empty(T)
    _quadratic_chol(np.ascontiguousarray(e, dtype=float), np.ascontiguousarray(C, dtype=float), out)
    if not_pd == "raise":
        bad = np.isnan(out) & np.all(np.isfinite(e), axis=1) & np.all(np.isfinite(C), axis=(1, 2))
        if bad.any():
            raise MetricsError(f"covariance not positive definite at sample {int(np.argmax(bad))}")
    return out


def nees(error: ArrayLike, covariance: ArrayLike, not_pd: str = "raise") -> NDArray[np.float64]:
    r"""Normalised estimation-error squared :math:`\epsilon_k = e_k^T P_k^{-1} e_k`.

    Computed with a Cholesky factorisation per sample (compiled).  For a consistent
    filter it is chi-square with ``n`` degrees of freedom (Bar-Shalom, Li &
    Kirubarajan 2001, Sec. 5.4).

    Parameters
    ----------
    error : array_like, shape (T, n)
        Estimate minus truth.
    covariance : array_like, shape (T, n, n)
        The filter's posterior covariance.
    not_pd : {'raise', 'nan'}
        A covariance that is not positive definite raises :class:`MetricsError`, or
        gives NaN for that sample.
    """
    return _quadratic(np.asarray(error, dtype=float), np.asarray(covariance, dtype=float), not_pd)


def nis(innovation: ArrayLike, innovation_cov: ArrayLike, not_pd: str = "raise") -> NDArray[np.float64]:
    r"""Normalised innovation squared :math:`\nu_k^T S_k^{-1} \nu_k` (chi-square, ``m`` dof); see :func:`nees`."""
    return _quadratic(np.asarray(innovation, dtype=float), np.asarray(innovation_cov, dtype=float), not_pd)


def chi2_interval(dof: int, n_runs: int = 1, alpha: float = 0.05) -> tuple[float, float]:
    """Two-sided ``1 - alpha`` interval of the mean of ``n_runs`` chi-square(dof) values.

    The sum of ``n_runs`` independent chi-square(dof) values is chi-square with
    ``n_runs * dof`` degrees of freedom; the interval is scaled by ``1 / n_runs``.
    """
    if dof < 1 or n_runs < 1 or not 0 < alpha < 1:
        raise MetricsError(f"need dof >= 1, n_runs >= 1, 0 < alpha < 1; got {dof}, {n_runs}, {alpha}")
    k = dof * n_runs
    lo, hi = stats.chi2.ppf([alpha / 2, 1 - alpha / 2], k)
    return float(lo / n_runs), float(hi / n_runs)


@dataclass(frozen=True)
class ConsistencySummary:
    """Summary of a NEES or NIS sequence.

    Attributes
    ----------
    mean : float
        Time-average (its expectation is ``dof`` for a consistent filter).
    dof : int
    fraction_inside : float
        Share of samples inside the single-run 95 % chi-square interval (about 0.95
        when consistent).
    interval : tuple of float
        That interval.
    """

    mean: float
    dof: int
    fraction_inside: float
    interval: tuple[float, float]

    def to_dict(self) -> dict[str, object]:
        """Plain-dict form for JSON."""
        return {
            "mean": self.mean,
            "dof": self.dof,
            "fraction_inside_95": self.fraction_inside,
            "interval_95": list(self.interval),
        }


def consistency(values: ArrayLike, dof: int, alpha: float = 0.05) -> ConsistencySummary:
    """Summarise a NEES/NIS sequence against its chi-square(dof) distribution."""
    v = np.asarray(values, dtype=float)
    v = v[np.isfinite(v)]
    lo, hi = chi2_interval(dof, 1, alpha)
    if v.size == 0:
        return ConsistencySummary(float("nan"), dof, float("nan"), (lo, hi))
    return ConsistencySummary(float(v.mean()), dof, float(np.mean((v >= lo) & (v <= hi))), (lo, hi))


# --------------------------------------------------------------------------- DX benchmark


@dataclass(frozen=True)
class DXMetrics:
    """Diagnostic-competition metrics (DX benchmark style).

    Attributes
    ----------
    true_detection_rate : float
        Share of faulty samples that are flagged (NaN without faulty samples).
    false_alarm_rate : float
        Share of fault-free samples that are flagged (NaN without fault-free samples).
    isolation_accuracy : float
        Mean probability given to the true condition over faulty samples that are
        flagged.
    detection_delays_s : tuple of float
        Per fault onset: first alarm at or after the onset minus the onset
        (NaN if no alarm before the fault episode ends).
    """

    true_detection_rate: float
    false_alarm_rate: float
    isolation_accuracy: float
    detection_delays_s: tuple[float, ...]

    @property
    def mean_detection_delay_s(self) -> float:
        """Mean over onsets that were detected (NaN if none)."""
        d = np.asarray(self.detection_delays_s, dtype=float)
        d = d[np.isfinite(d)]
        return float(d.mean()) if d.size else float("nan")

    def to_dict(self) -> dict[str, object]:
        """Plain-dict form for JSON."""
        return {
            "true_detection_rate": self.true_detection_rate,
            "false_alarm_rate": self.false_alarm_rate,
            "isolation_accuracy": self.isolation_accuracy,
            "detection_delays_s": list(self.detection_delays_s),
            "mean_detection_delay_s": self.mean_detection_delay_s,
        }


def dx_metrics(
    probabilities: ArrayLike,
    true_condition: ArrayLike,
    t: ArrayLike,
    normal: int = 1,
    alarm: ArrayLike | None = None,
) -> DXMetrics:
    """DX-benchmark-style detection and isolation metrics.

    Parameters
    ----------
    probabilities : array_like, shape (T, n)
        Mode probabilities (normally smoothed).
    true_condition : array_like of int, shape (T,)
    t : array_like, shape (T,)
    normal : int
        The fault-free condition number.
    alarm : array_like of bool, shape (T,), optional
        Fault flag per sample; default: the most probable mode is not ``normal``.

    Returns
    -------
    DXMetrics

    Notes
    -----
    A fault onset is the first sample of each maximal run of faulty samples (the run
    start counts when the run begins faulty).  Alarms raised before an onset count
    only in the false-alarm rate.
    """
    p = _probs(probabilities)
    T, n = p.shape
    c = _labels(true_condition, T, n)
    tt = _times(t, T)
    flag = (np.argmax(p, axis=1) + 1 != normal) if alarm is None else np.asarray(alarm, dtype=bool)
    if flag.shape != (T,):
        raise MetricsError(f"alarm must have shape ({T},), got {flag.shape}")
    faulty = c != normal
    tdr = float(flag[faulty].mean()) if faulty.any() else float("nan")
    far = float(flag[~faulty].mean()) if (~faulty).any() else float("nan")
    det = faulty & flag
    iso = float(p[det, c[det] - 1].mean()) if det.any() else float("nan")
    delays: list[float] = []
    f = faulty.astype(np.int8)
    onsets = np.flatnonzero(np.diff(np.concatenate([[0], f])) == 1)
    ends = np.flatnonzero(np.diff(np.concatenate([f, [0]])) == -1) + 1
    for s, e in zip(onsets, ends, strict=True):
        hits = np.flatnonzero(flag[s:e])
        delays.append(float(tt[s + hits[0]] - tt[s]) if hits.size else float("nan"))
    return DXMetrics(tdr, far, iso, tuple(delays))


# --------------------------------------------------------------------------- Monte Carlo


@dataclass(frozen=True)
class MonteCarloStat:
    """Element-wise mean and standard deviation over runs.

    Attributes
    ----------
    mean, std : ndarray
        NaN-ignoring mean and sample standard deviation (ddof = 1; 0 for a single run).
    n : ndarray of int
        Number of finite values per element.
    """

    mean: NDArray[np.float64]
    std: NDArray[np.float64]
    n: NDArray[np.int64]


def monte_carlo(samples: Sequence[ArrayLike]) -> MonteCarloStat:
    """Aggregate equally shaped per-run values into mean and standard deviation.

    Parameters
    ----------
    samples : sequence of array_like
        One value (scalar or array) per run; NaN entries are ignored element-wise.
    """
    if len(samples) == 0:
        raise MetricsError("Monte Carlo aggregation needs at least one run")
    a = np.stack([np.asarray(s, dtype=float) for s in samples])
    fin = np.isfinite(a)
    n = fin.sum(axis=0)
    s = np.where(fin, a, 0.0).sum(axis=0)
    with np.errstate(invalid="ignore", divide="ignore"):
        mean = np.where(n > 0, s / np.maximum(n, 1), np.nan)
        dev = np.where(fin, a - mean, 0.0)
        var = np.where(n > 1, (dev**2).sum(axis=0) / np.maximum(n - 1, 1), 0.0)
    std = np.where(n > 0, np.sqrt(var), np.nan)
    return MonteCarloStat(np.asarray(mean, dtype=float), np.asarray(std, dtype=float), np.asarray(n))
