r"""Decisions from mode probabilities: condition, undetermined, per-dimension levels.

Pure functions over time-first probability arrays ``p`` of shape ``(T, n)`` (column ``j``
is the probability of the bank's ``j``-th mode, whose Table 6-4 number is
``mode_numbers[j]``).  Output codes (the diagnosis output contract):

``decision``
    1..9 = the Table 6-4 condition, 0 = undetermined (no condition is probable enough to
    be named: the measurements cannot separate the candidates now, e.g. at a stall),
    -1 = unknown (reserved for novelty detection; never produced here).
``leakage_level``, ``friction_level``
    0 normal, 1 minor, 2 major, -1 undetermined, decided from the marginal probabilities
    of the 3 x 3 grid of Table 6-4: :math:`P(\text{leakage} = l) = \sum_f p_{(l, f)}`.
    Friction cannot be observed while the actuator stalls, leakage often still can, so
    "major leakage, friction undetermined" is a valid answer.

Separability gate (:func:`separability_gate`): where the measurements cannot separate
the decided condition from another one at the current pump speed (a
:class:`SeparabilityTable` of steady-state distances per window, :func:`window_distance`),
the condition is undetermined, and a level is undetermined where the confusable
conditions differ in that dimension.  The table comes from the rig (the benchmark's
physical limit) or from the bank's own model (:func:`model_separability_table`, what a
product knows).

Decision rule (:class:`DecisionRule`), applied sample by sample, causally:

1. *candidate*: the most probable class if its probability is at least ``threshold``,
   else undetermined;
2. *hysteresis*: while a class is decided, another class becomes the candidate only if
   its probability exceeds the decided class's by more than ``hysteresis``;
3. *confirmation*: a candidate different from the current decision becomes the
   decision only after it has been the candidate for ``confirm_s`` without
   interruption (a debounce).  This adds exactly ``confirm_s`` to every detection and
   isolation delay and suppresses every excursion shorter than ``confirm_s``: the
   stated price of fewer false alarms and fewer decision changes.
4. *fixed lag* (``lag_s``, 0 = off): a change adopted by the confirmation is dated back
   to the first sample of its uninterrupted candidate run, by at most ``lag_s``.  The
   decision of the sample at time t then depends on the probabilities up to t + ``lag_s``
   only and is final at t + ``lag_s``: a stream outputs every row ``lag_s`` late
   (:class:`Decider` holds the last ``lag_s`` of decisions back, :meth:`Decider.flush`
   releases them at the end of the stream).  With ``lag_s = confirm_s`` the change is
   dated back to where its candidate began, and the confirmation's cost on the decision
   column disappears while every excursion it suppresses stays suppressed: the same
   changes, the same false-alarm count, each ``confirm_s`` earlier on the timeline, for a
   latency of ``lag_s`` on every row.

With ``threshold = 0``, ``hysteresis = 0`` and ``confirm_s = 0`` the rule is the plain
argmax of the first release (``DiagnosisResult.decision``).  The rule acts on the
probabilities it is given (the diagnosis uses the 200-sample moving average of
Section 6.1.1).

References
----------
Thesis Section 6.1.1 (moving-average mode probabilities, decisions by their maximum),
Table 6-4 (the 3 x 3 grid of conditions).  Hysteresis and confirmation delays are the
standard debouncing of alarm logic (e.g. ISA-18.2 alarm on-delay).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numba
import numpy as np
from numpy.typing import ArrayLike, NDArray

from .defaults import PRODUCT, THESIS, DecisionRule
from .errors import ParameterError

__all__ = [
    "LEVEL_NAMES",
    "UNDETERMINED",
    "UNKNOWN",
    "LEVEL_UNDETERMINED",
    "DecisionRule",
    "THESIS_RULE",
    "PRODUCT_RULE",
    "condition_levels",
    "marginal_probabilities",
    "decide",
    "decide_samples",
    "confirm_samples",
    "lag_samples",
    "flush_state",
    "bank_separability_table",
    "decide_condition",
    "decide_levels",
    "count_changes",
    "window_distance",
    "SeparabilityTable",
    "model_separability_table",
    "separability_gate",
    "trailing_mean_abs",
    "decide_all",
    "new_state",
    "Decider",
]

#: Level names in code order (0 normal, 1 minor, 2 major).
LEVEL_NAMES = ("normal", "minor", "major")
#: ``decision`` code of an undetermined sample.
UNDETERMINED = 0
#: ``decision`` code of an unknown condition (novelty; not produced by this module).
UNKNOWN = -1
#: ``leakage_level`` / ``friction_level`` code of an undetermined sample.
LEVEL_UNDETERMINED = -1


#: The first release's rule: plain argmax (no undetermined, no hysteresis, no delay); the rule of
#: :data:`ehafdd.defaults.THESIS`.
THESIS_RULE = THESIS.rule
#: The product rule, chosen on the diagnosis benchmark's development seeds
#: (``ehafdd evaluate calibrate``): the rule of :data:`ehafdd.defaults.PRODUCT`.
PRODUCT_RULE = PRODUCT.rule


def _level_index(name: str) -> int:
    try:
        return LEVEL_NAMES.index(str(name).lower())
    except ValueError:
        raise ParameterError(f"level name must be one of {', '.join(LEVEL_NAMES)}, got {name!r}") from None


def condition_levels(params: Any, mode_numbers: Sequence[int]) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
    """Leakage and friction level codes (0/1/2) of each mode of a bank.

    Parameters
    ----------
    params : EHAParams
        The parameter set whose conditions name the levels (Table 6-4).
    mode_numbers : sequence of int
        Condition numbers of the bank's columns.

    Returns
    -------
    leak, fric : ndarray of int, shape (n,)
    """
    leak = np.array([_level_index(params.condition(int(c)).leakage.name) for c in mode_numbers], dtype=np.int64)
    fric = np.array([_level_index(params.condition(int(c)).friction.name) for c in mode_numbers], dtype=np.int64)
    return leak, fric


def _probs(p: ArrayLike) -> NDArray[np.float64]:
    a = np.ascontiguousarray(np.asarray(p, dtype=float))
    if a.ndim != 2 or a.shape[1] < 1:
        raise ParameterError(f"probabilities must be a (T, n) array, got shape {a.shape}")
    return a


def marginal_probabilities(
    p: ArrayLike, leak: ArrayLike, fric: ArrayLike
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    r"""Marginal probabilities of the leakage and friction levels.

    :math:`P(L = l) = \sum_{j: leak_j = l} p_j` and likewise for friction.

    Returns
    -------
    p_leak, p_fric : ndarray, shape (T, 3)
        Columns normal, minor, major.
    """
    a = _probs(p)
    li = np.asarray(leak, dtype=np.int64)
    fi = np.asarray(fric, dtype=np.int64)
    if li.shape != (a.shape[1],) or fi.shape != (a.shape[1],):
        raise ParameterError(f"level codes must have {a.shape[1]} entries")
    pl = np.zeros((a.shape[0], 3))
    pf = np.zeros((a.shape[0], 3))
    for j in range(a.shape[1]):
        pl[:, li[j]] += a[:, j]
        pf[:, fi[j]] += a[:, j]
    return pl, pf


@numba.njit(cache=True)
def _decide(p, ok, threshold, hysteresis, confirm, evidence, dt, lag, out, off, state):  # pragma: no cover - compiled
    """Class index per sample (-1 = undetermined) by the rule of the module docstring.

    ``state`` = [decided, candidate, run length, evidence] carried between calls (-2 = nothing yet).
    Sample k is written to ``out[off + k]``; an adopted change is also written back over
    the first ``min(run - 1, lag)`` earlier samples of its candidate run (fixed lag: the
    ``off`` samples before the chunk are the held-back ones of the previous calls).
    """
    T, n = p.shape
    cur = int(state[0])
    cand = int(state[1])
    run = int(state[2])
    ev = state[3]
    for k in range(T):
        best = 0
        for j in range(1, n):
            if p[k, j] > p[k, best]:
                best = j
        c = best if (p[k, best] >= threshold and ok[k]) else -1
        if cur >= 0 and c >= 0 and c != cur and p[k, c] - p[k, cur] <= hysteresis:
            c = cur
        if cur == -2:
            cur = c
            cand = c
            run = 0
            ev = 0.0
        elif c == cur:
            cand = cur
            run = 0
            ev = 0.0
        else:
            if c == cand:
                run += 1
            else:
                cand = c
                run = 1
                ev = 0.0
            if evidence > 0.0 and c >= 0 and cur >= 0:
                ev += dt * (np.log(p[k, c] + 1e-300) - np.log(p[k, cur] + 1e-300))
                adopt = ev >= evidence and run > confirm
            else:
                adopt = run > confirm
            if adopt:
                cur = c
                back = min(run - 1, lag)
                for i in range(off + k - back, off + k):
                    out[i] = c
                run = 0
                ev = 0.0
        out[off + k] = cur
    state[0] = cur
    state[1] = cand
    state[2] = run
    state[3] = ev


def new_state(lag: int = 0) -> NDArray[np.float64]:
    """Initial state of a causal decision (nothing decided yet), for chunked use of :func:`decide`.

    Parameters
    ----------
    lag : int
        Fixed lag in samples (:func:`lag_samples`); the state also holds the last ``lag``
        decisions, not yet final, until the next call or :func:`flush_state`.
    """
    if isinstance(lag, bool) or int(lag) != lag or int(lag) < 0:
        raise ParameterError(f"lag must be an integer number of samples >= 0, got {lag!r}")
    st = np.zeros(_STATE + int(lag))
    st[:4] = (-2.0, -2.0, 0.0, 0.0)
    st[4] = float(lag)
    return st


#: Layout of a decision state: decided, candidate, run length, evidence, lag, held count, then the held decisions.
_STATE = 6


def flush_state(state: NDArray[np.float64]) -> NDArray[np.int64]:
    """The held-back decisions of a fixed-lag state (end of stream): they are final now.

    At the end of a stream no later sample can date a change back, so the decisions
    still held are the final ones; the state then holds none.

    Parameters
    ----------
    state : ndarray
        From :func:`new_state`, as passed to :func:`decide_samples`.

    Returns
    -------
    ndarray of int, shape (held,)
    """
    _check_state(state, int(state[4]) if state.shape[0] >= _STATE else -1)
    h = int(state[5])
    out = state[_STATE : _STATE + h].astype(np.int64)
    state[5] = 0.0
    return out


def _check_state(st: NDArray[np.float64], lag: int) -> None:
    if not (isinstance(st, np.ndarray) and st.dtype == np.float64 and st.ndim == 1 and lag >= 0
            and st.shape[0] == _STATE + lag and int(st[4]) == lag):  # fmt: skip
        raise ParameterError(f"decision state must come from new_state({lag}) (the same lag in samples)")


def decide_samples(
    p: ArrayLike,
    threshold: float = 0.0,
    hysteresis: float = 0.0,
    confirm: int = 0,
    evidence_nat_s: float = 0.0,
    sample_time: float = 1.0,
    determinable: ArrayLike | None = None,
    state: NDArray[np.float64] | None = None,
    lag: int = 0,
) -> NDArray[np.int64]:
    """The decision rule with the confirmation in samples: the one Schmitt trigger of the package.

    :func:`decide` (a :class:`DecisionRule` in seconds), :func:`ehafdd.imm.decide` (the
    first release's hysteresis and hold) and :func:`ehafdd.metrics.argmax_decisions`
    (argmax with a margin) are this function.  A challenger c of the decided class d
    becomes the candidate only when ``p_c - p_d > hysteresis``; it becomes the decision
    when it has been the candidate for ``confirm + 1`` consecutive samples.

    With a fixed ``lag`` of L samples an adopted change is dated back to the first
    sample of its uninterrupted candidate run, by at most L samples: the decision of
    sample k then depends on the probabilities up to k + L only, and is final L
    samples after k.  With ``lag = confirm`` (and no evidence confirmation) a change
    is dated back exactly to where its candidate began, and an excursion shorter than
    the confirmation still changes nothing.

    Parameters
    ----------
    p : array_like, shape (T, n)
        Class probabilities.
    threshold : float
        Minimum probability of the most probable class to name it.
    hysteresis : float
        Margin, 0 <= h < 1.
    confirm : int
        Extra samples a candidate must hold (0: adopted at once).
    evidence_nat_s : float
        Evidence confirmation of :class:`DecisionRule` (0 = off).
    sample_time : float
        Sample period [s] (the evidence integral's dt).
    determinable : array_like of bool, shape (T,), optional
        False where no class may be named.
    state : ndarray, optional
        From :func:`new_state` with the same ``lag``, updated in place (chunked use).
    lag : int
        Fixed lag in samples (0: causal, each decision final at once).

    Returns
    -------
    ndarray of int, shape (T,) or fewer
        Column index, -1 where undetermined.  Without ``state`` every sample's decision
        (the stream ends with the chunk).  With ``state`` the decisions that became
        final: those of the samples held from the previous calls and of this chunk, less
        the last ``lag`` samples of the stream so far, which the state holds until the
        next call or :func:`flush_state`.  Concatenated over the chunks of a stream and
        the final flush they equal one call on the whole stream.
    """
    a = _probs(p)
    if not sample_time > 0:
        raise ParameterError(f"sample_time must be > 0, got {sample_time!r}")
    if isinstance(confirm, bool) or int(confirm) != confirm or int(confirm) < 0:
        raise ParameterError(f"confirm must be an integer number of samples >= 0, got {confirm!r}")
    if isinstance(lag, bool) or int(lag) != lag or int(lag) < 0:
        raise ParameterError(f"lag must be an integer number of samples >= 0, got {lag!r}")
    lag = int(lag)
    T = a.shape[0]
    ok = np.ones(T, dtype=np.bool_) if determinable is None else np.asarray(determinable, dtype=np.bool_)
    if ok.shape != (T,):
        raise ParameterError(f"determinable must have shape ({T},), got {ok.shape}")
    batch = state is None
    st = new_state(lag) if state is None else state
    _check_state(st, lag)
    h = int(st[5])
    out = np.empty(h + T, dtype=np.int64)
    out[:h] = st[_STATE : _STATE + h]
    _decide(a, ok, float(threshold), float(hysteresis), int(confirm), float(evidence_nat_s), float(sample_time),
            lag, out, h, st[:4])  # fmt: skip
    if batch:
        return out
    keep = min(lag, h + T)
    done = h + T - keep
    st[_STATE : _STATE + keep] = out[done:]
    st[5] = float(keep)
    return out[:done]


def _samples(seconds: float, sample_time: float) -> int:
    """``round(seconds / sample_time)``, the sample period checked."""
    if not sample_time > 0:
        raise ParameterError(f"sample_time must be > 0, got {sample_time!r}")
    return int(round(float(seconds) / float(sample_time)))


def confirm_samples(rule: DecisionRule, sample_time: float) -> int:
    """``confirm_s`` of ``rule`` in samples: ``round(confirm_s / sample_time)``.

    Parameters
    ----------
    rule : DecisionRule
    sample_time : float
    """
    return _samples(rule.confirm_s, sample_time)


def lag_samples(rule: DecisionRule, sample_time: float) -> int:
    """``lag_s`` of ``rule`` in samples: ``round(lag_s / sample_time)``.

    Parameters
    ----------
    rule : DecisionRule
    sample_time : float
    """
    return _samples(rule.lag_s, sample_time)


def decide(
    p: ArrayLike,
    rule: DecisionRule,
    sample_time: float,
    determinable: ArrayLike | None = None,
    state: NDArray[np.float64] | None = None,
) -> NDArray[np.int64]:
    """Column index of the decided class per sample, -1 where undetermined.

    Parameters
    ----------
    p : array_like, shape (T, n)
        Class probabilities (rows sum to 1).
    rule : DecisionRule
    sample_time : float
        Sample period [s] (converts ``confirm_s`` to samples: ``round(confirm_s / dt)``).
    determinable : array_like of bool, shape (T,), optional
        False where no class may be named (the candidate is undetermined), e.g. from
        :func:`separability_gate`.
    state : ndarray, optional
        From :func:`new_state` (with ``lag_samples(rule, sample_time)``), updated in
        place: pass the same array for the next chunk of a run, and the decisions
        returned (then, with a fixed lag, fewer than the chunk's: :func:`decide_samples`),
        followed by :func:`flush_state` at the end, equal those of one call on the whole run.

    Returns
    -------
    ndarray of int, shape (T,) or fewer (with ``state`` and a fixed lag)
    """
    # a candidate first seen at sample k0 that holds is adopted at k0 + confirm
    return decide_samples(p, rule.threshold, rule.hysteresis, confirm_samples(rule, sample_time), rule.evidence_nat_s,
                          sample_time, determinable, state, lag_samples(rule, sample_time))  # fmt: skip


def decide_condition(
    p: ArrayLike,
    mode_numbers: Sequence[int],
    rule: DecisionRule,
    sample_time: float,
    determinable: ArrayLike | None = None,
) -> NDArray[np.int64]:
    """``decision`` column: Table 6-4 number per sample, 0 where undetermined."""
    idx = decide(p, rule, sample_time, determinable)
    nums = np.asarray(list(mode_numbers), dtype=np.int64)
    if nums.shape[0] != np.asarray(p).shape[1]:
        raise ParameterError(f"mode_numbers has {nums.shape[0]} entries, probabilities {np.asarray(p).shape[1]}")
    return np.where(idx >= 0, nums[np.maximum(idx, 0)], UNDETERMINED)


def decide_levels(
    p: ArrayLike,
    leak: ArrayLike,
    fric: ArrayLike,
    rule: DecisionRule,
    sample_time: float,
    determinable: tuple[ArrayLike, ArrayLike] | None = None,
) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
    """``leakage_level`` and ``friction_level`` columns (0/1/2, -1 undetermined)."""
    pl, pf = marginal_probabilities(p, leak, fric)
    dl, df = (None, None) if determinable is None else determinable
    return decide(pl, rule, sample_time, dl), decide(pf, rule, sample_time, df)


def count_changes(decisions: ArrayLike) -> int:
    """Number of samples whose decision differs from the previous sample's."""
    d = np.asarray(decisions)
    return int(np.count_nonzero(d[1:] != d[:-1])) if d.size > 1 else 0


def window_distance(
    dv: ArrayLike, ddp: ArrayLike, window_n: int, var_x: float, var_dp: float, sample_time: float
) -> NDArray[np.float64]:
    r"""Mahalanobis distance between two steady states over a window of N samples.

    .. math::

        d^2 = N\,\frac{\Delta(\Delta P)^2}{\sigma_{\Delta P}^2}
              + \frac{\Delta v^2\,dt^2\,N(N^2 - 1)}{12\,\sigma_x^2}

    Pressure: N independent samples of variance :math:`\sigma_{\Delta P}^2`; velocity: the
    least-squares slope of N position samples of variance :math:`\sigma_x^2`, whose
    variance is :math:`12\sigma_x^2 / (dt^2 N (N^2 - 1))`.

    Parameters
    ----------
    dv, ddp : array_like
        Velocity [m/s] and differential-pressure [Pa] differences.
    window_n : int
    var_x, var_dp : float
        Per-sample noise variances of position [m^2] and differential pressure [Pa^2].
    sample_time : float
    """
    n = float(window_n)
    d2 = n * np.asarray(ddp, dtype=float) ** 2 / var_dp + np.asarray(dv, dtype=float) ** 2 * sample_time**2 * n * (
        n * n - 1.0
    ) / (12.0 * var_x)
    return np.sqrt(d2)


@dataclass(frozen=True)
class SeparabilityTable:
    """Pairwise steady-state distances of a bank's modes over pump speed.

    Attributes
    ----------
    speeds_rad_s : ndarray, shape (S,)
        Increasing grid of pump-speed magnitudes.
    distance : ndarray, shape (S, n, n)
        Symmetric, zero diagonal.
    mode_numbers : tuple of int
    window_s : float
    """

    speeds_rad_s: NDArray[np.float64]
    distance: NDArray[np.float64]
    mode_numbers: tuple[int, ...]
    window_s: float

    def confusable(self, threshold: float) -> NDArray[np.bool_]:
        """(S, n, n): pairs closer than ``threshold`` (the diagonal is True)."""
        return self.distance < threshold


def model_separability_table(
    params: Any,
    var_x: float,
    var_dp: float,
    window_s: float = 0.1,
    speeds_rad_s: ArrayLike | None = None,
    mode_numbers: Sequence[int] | None = None,
) -> SeparabilityTable:
    """Separability of the bank's modes from the steady states of eq. (6-4) (:func:`ehafdd.model.steady_state`).

    Parameters
    ----------
    params : EHAParams
    var_x, var_dp : float
        Per-sample noise variances (e.g. from the unfiltered R: ``var_x = R_vel 2 dt^2``, ``var_dp = R_dP``).
    window_s : float
    speeds_rad_s : array_like, optional
        Default 0, 5, ..., 160 rad/s.
    mode_numbers : sequence of int, optional
    """
    from .model import steady_state

    w = np.arange(0.0, 161.0, 5.0) if speeds_rad_s is None else np.asarray(speeds_rad_s, dtype=float)
    modes = tuple(range(1, params.n_modes + 1)) if mode_numbers is None else tuple(int(c) for c in mode_numbers)
    dt = float(params.actuator.sample_time)
    v = np.zeros((w.size, len(modes)))
    dp = np.zeros((w.size, len(modes)))
    for j, c in enumerate(modes):
        for i, s in enumerate(w):
            ss = steady_state(float(s), params.condition(c), params.actuator)
            v[i, j], dp[i, j] = ss.velocity_m_s, ss.delta_p_pa
    n = max(int(round(window_s / dt)), 1)
    d = window_distance(v[:, :, None] - v[:, None, :], dp[:, :, None] - dp[:, None, :], n, var_x, var_dp, dt)
    return SeparabilityTable(w, d, modes, float(window_s))


def bank_separability_table(params: Any, window_s: float) -> SeparabilityTable:
    """The separability table a product knows: :func:`model_separability_table` of the bank's own model.

    Noise variances from the parameter file's unfiltered SVSF R: position
    ``var_x = R_vel 2 dt^2`` (the variance a velocity of backward differences implies),
    ``var_dp = R_dP``.

    Parameters
    ----------
    params : EHAParams
    window_s : float
    """
    R = np.asarray(params.filters.measurement_cov("svsf", False))
    dt = float(params.actuator.sample_time)
    return model_separability_table(params, var_x=float(R[1, 1]) * 2 * dt * dt, var_dp=float(R[3, 3]),
                                    window_s=window_s)  # fmt: skip


def trailing_mean_abs(x: ArrayLike, window_n: int) -> NDArray[np.float64]:
    """Causal trailing mean of ``|x|`` over up to ``window_n`` samples."""
    a = np.abs(np.asarray(x, dtype=float))
    cs = np.concatenate([[0.0], np.cumsum(a)])
    k = np.arange(1, a.shape[0] + 1)
    lo = np.maximum(k - int(window_n), 0)
    return (cs[k] - cs[lo]) / (k - lo)


def separability_gate(
    p: ArrayLike,
    speed_rad_s: ArrayLike,
    table: SeparabilityTable,
    leak: ArrayLike,
    fric: ArrayLike,
    threshold: float,
) -> tuple[NDArray[np.bool_], NDArray[np.bool_], NDArray[np.bool_]]:
    """Where the most probable mode can be told from every other mode at the current speed.

    At each sample the modes confusable with the most probable one at the current speed
    (distance below ``threshold`` in ``table``; speed = nearest grid point of
    ``|speed_rad_s|``) form its group.

    Returns
    -------
    condition_ok : ndarray of bool, shape (T,)
        The group has one member (the condition may be named).
    leak_ok, fric_ok : ndarray of bool, shape (T,)
        Every member of the group has the same leakage / friction level (that level may
        be named).
    """
    a = _probs(p)
    w = np.abs(np.asarray(speed_rad_s, dtype=float))
    if w.shape != (a.shape[0],):
        raise ParameterError(f"speed must have shape ({a.shape[0]},), got {w.shape}")
    grid = table.speeds_rad_s
    idx = np.clip(np.searchsorted(grid, w), 0, grid.size - 1)
    lower = np.clip(idx - 1, 0, grid.size - 1)
    idx = np.where(np.abs(grid[lower] - w) < np.abs(grid[idx] - w), lower, idx)
    conf = table.confusable(threshold)  # (S, n, n)
    best = np.argmax(a, axis=1)
    group = conf[idx, best, :]  # (T, n)
    li = np.asarray(leak)
    fi = np.asarray(fric)
    leak_ok = np.all(~group | (li[None, :] == li[best][:, None]), axis=1)
    fric_ok = np.all(~group | (fi[None, :] == fi[best][:, None]), axis=1)
    return group.sum(axis=1) <= 1, leak_ok, fric_ok


def decide_all(
    p: ArrayLike,
    omega_cmd: ArrayLike,
    mode_numbers: Sequence[int],
    leak: ArrayLike,
    fric: ArrayLike,
    rule: DecisionRule,
    sample_time: float,
    table: SeparabilityTable | None = None,
) -> tuple[NDArray[np.int64], NDArray[np.int64], NDArray[np.int64]]:
    """``decision``, ``leakage_level``, ``friction_level`` of a run (the whole rule).

    Parameters
    ----------
    p : array_like, shape (T, n)
        Mode probabilities (the diagnosis passes the moving average).
    omega_cmd : array_like, shape (T,)
        Pump-speed command (the gate's speed is its trailing mean magnitude over
        ``rule.gate_window_s``).
    mode_numbers, leak, fric
        Condition numbers and level codes of the columns (:func:`condition_levels`).
    rule : DecisionRule
    sample_time : float
    table : SeparabilityTable, optional
        Needed when ``rule.gate_distance > 0``.
    """
    d = Decider(mode_numbers, leak, fric, rule, sample_time, table)
    head = d.process(p, omega_cmd)
    if d.lag == 0:
        return head
    tail = d.flush()
    return (np.concatenate([head[0], tail[0]]), np.concatenate([head[1], tail[1]]),
            np.concatenate([head[2], tail[2]]))  # fmt: skip


class Decider:
    """Chunked form of :func:`decide_all` (state carried between chunks, as in streaming).

    Processing a run in chunks of any size gives the decisions of one
    :func:`decide_all` call on the whole run.  With a fixed lag (``rule.lag_s > 0``)
    :meth:`process` returns the decisions that became final, which lag the input by
    ``lag_samples(rule, sample_time)`` samples (the decisions of the held samples first,
    then those of the chunk less its last samples), and :meth:`flush` returns the rest
    at the end of the stream: the concatenation equals the batch decisions.

    Parameters
    ----------
    mode_numbers, leak, fric, rule, sample_time, table
        As :func:`decide_all`.
    levels : bool
        Also decide the levels (False: :meth:`process` returns None for them).
    """

    def __init__(
        self,
        mode_numbers: Sequence[int],
        leak: ArrayLike,
        fric: ArrayLike,
        rule: DecisionRule,
        sample_time: float,
        table: SeparabilityTable | None = None,
        levels: bool = True,
    ) -> None:
        if rule.gate_distance > 0 and table is None:
            raise ParameterError("decision rule with a separability gate needs a separability table")
        self.mode_numbers = tuple(int(c) for c in mode_numbers)
        self.leak = np.asarray(leak, dtype=np.int64)
        self.fric = np.asarray(fric, dtype=np.int64)
        self.rule = rule
        self.sample_time = float(sample_time)
        self.table = table
        self.levels = bool(levels)
        #: Fixed lag in samples: the decisions returned lag the input by this many samples.
        self.lag = lag_samples(rule, self.sample_time)
        self._n = max(int(round(rule.gate_window_s / self.sample_time)), 1)
        self._hist = np.zeros(0)
        self._states = (new_state(self.lag), new_state(self.lag), new_state(self.lag))

    @property
    def held(self) -> int:
        """Samples processed whose decisions are not final yet (at most :attr:`lag`)."""
        return int(self._states[0][5])

    def _codes(self, idx: NDArray[np.int64]) -> NDArray[np.int64]:
        nums = np.asarray(self.mode_numbers, dtype=np.int64)
        return np.where(idx >= 0, nums[np.maximum(idx, 0)], UNDETERMINED)

    def process(
        self, p: ArrayLike, omega_cmd: ArrayLike
    ) -> tuple[NDArray[np.int64], NDArray[np.int64], NDArray[np.int64]]:
        """``decision``, ``leakage_level``, ``friction_level`` that became final with the next chunk.

        Parameters
        ----------
        p : array_like, shape (T, n)
            The chunk's probabilities.
        omega_cmd : array_like, shape (T,)
            The chunk's pump-speed command.

        Returns
        -------
        decision, leakage_level, friction_level : ndarray of int, shape (T',)
            ``T' = T`` without a fixed lag; with one, the decisions of the samples held
            before and of this chunk, less the last :attr:`lag` samples of the stream.
        """
        a = _probs(p)
        om = np.asarray(omega_cmd, dtype=float)
        if om.shape != (a.shape[0],):
            raise ParameterError(f"omega must have shape ({a.shape[0]},), got {om.shape}")
        ok = None
        lok: tuple[Any, Any] = (None, None)
        if self.rule.gate_distance > 0 or self.rule.min_speed_rad_s > 0:
            full = np.concatenate([self._hist, om])
            speed = trailing_mean_abs(full, self._n)[self._hist.shape[0] :]
            self._hist = full[-(self._n - 1) :] if self._n > 1 else np.zeros(0)
            fast = speed >= self.rule.min_speed_rad_s
            if self.rule.gate_distance > 0:
                assert self.table is not None
                ok, lo, fo = separability_gate(a, speed, self.table, self.leak, self.fric, self.rule.gate_distance)
                ok, lok = ok & fast, (lo & fast, fo & fast)
            else:
                ok, lok = fast, (fast, fast)
        dec = self._codes(decide(a, self.rule, self.sample_time, ok, self._states[0]))
        if not self.levels:
            return dec, None, None  # type: ignore[return-value]
        pl, pf = marginal_probabilities(a, self.leak, self.fric)
        dl = decide(pl, self.rule, self.sample_time, lok[0], self._states[1])
        df = decide(pf, self.rule, self.sample_time, lok[1], self._states[2])
        return dec, dl, df

    def flush(self) -> tuple[NDArray[np.int64], NDArray[np.int64], NDArray[np.int64]]:
        """The decisions still held (end of stream: they are final now); empty without a fixed lag.

        Returns
        -------
        decision, leakage_level, friction_level : ndarray of int, shape (held,)
            Levels None unless the decider decides them.
        """
        dec = self._codes(flush_state(self._states[0]))
        if not self.levels:
            flush_state(self._states[1])
            flush_state(self._states[2])
            return dec, None, None  # type: ignore[return-value]
        return dec, flush_state(self._states[1]), flush_state(self._states[2])
