r"""Scores of one diagnosed run, as additive counts, and their aggregation.

Scoring rules (the benchmark's contract):

* samples whose true label is 0 (unnamed valve settings) or -1 (outside the nine
  conditions) are not scored;
* ``accuracy``: share of scored samples whose decision is the true condition
  (decision 0 = undetermined counts as wrong); ``accuracy_determined``: the same over
  the samples with a decision other than 0; ``coverage``: share of scored samples with
  a decision other than 0;
* an *alarm* is a decision naming a fault (2..9) or -1 (unknown); decision 0 is not an
  alarm;
* DX-benchmark definitions (the diagnostic competition's): ``tdr`` (true detection
  rate) = share of faulty samples (label 2..9) with an alarm; ``far`` (false-alarm rate)
  = share of *steady normal running* samples (label 1, at least ``settle_s`` after the
  run start and after every label change) with an alarm; ``fia`` (fault isolation
  accuracy) = mean probability given to the true condition over the correctly detected
  samples (faulty with an alarm);
* ``detection delay``: per fault onset (label 1 -> 2..9), first alarm at or after the
  onset minus the onset, searched up to the next label change (never: +inf);
  ``isolation delay``: per label change to a scored label, time until the decision
  equals the new label and keeps it for ``hold_s`` (never: +inf); medians count "never"
  as +inf;
* ``brier``: multi-class Brier score :math:`\frac1N\sum_k\sum_j (p_{kj} - y_{kj})^2`
  (0 perfect, 2 worst); reliability: every (sample, class) pair binned by its
  probability, observed frequency of the class per bin; ``ece``: count-weighted mean
  |frequency - mean probability| over the bins;
* delays are measured on the output timeline (the decision column against the time
  stamps).  A fixed-lag rule (``DecisionRule.lag_s``) writes each row ``lag_s`` after its
  sample, so what a user waits for is the delay plus the lag: ``decision_latency_s`` (the
  lag), ``detection_latency_median_s`` and ``isolation_latency_median_s`` (each delay plus
  the lag of its run) report it beside the timeline delays;
* ``change_ratio``: number of decision changes / number of true label changes;
* per dimension (``leakage_level``, ``friction_level``): the same accuracy / coverage
  rules on the 3-level codes (-1 undetermined counts as wrong).

Counts are summed over runs, so every aggregate (per input kind, per condition, overall)
is pooled over samples.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..metrics import first_held

__all__ = ["RunScore", "score_run", "summarize", "N_BINS"]

N_BINS = 10
_N = 9


@dataclass(frozen=True)
class RunScore:
    """Additive scores of one run under one configuration (arrays indexed by condition - 1).

    Parameters
    ----------
    scenario, kind : str
        Scenario name and input kind.
    seed : int
    config : str
        ``<configuration>|<rule>``.
    duration_s : float
    n, correct, determined, correct_determined, alarms : ndarray of int, shape (9,)
        Scored samples per true condition; of them correct, with a decision other than
        0, correct among those, with an alarm.
    fia_sum, brier_sum : ndarray, shape (9,)
        Sums of the true class's probability over the alarms, and of the Brier terms.
    steady_normal, steady_normal_alarms : int
        Samples of steady normal running, and the alarms among them.
    level_n, level_correct, level_determined : ndarray of int, shape (2, 3)
        Leakage / friction x true level: scored, correct, determined samples.
    rel_p, rel_y, rel_n : ndarray, shape (N_BINS,)
        Reliability bins: summed probability, summed outcome, count.
    true_changes, decision_changes : int
    detection_delays, isolation_delays : tuple of (condition, delay [s])
        On the output timeline (+inf: never).
    extra : dict
    latency_s : float
        Fixed lag of the decisions [s]: each row is output this long after its sample.
    """

    scenario: str
    kind: str
    seed: int
    config: str
    duration_s: float
    n: NDArray[np.int64]
    correct: NDArray[np.int64]
    determined: NDArray[np.int64]
    correct_determined: NDArray[np.int64]
    alarms: NDArray[np.int64]
    fia_sum: NDArray[np.float64]
    brier_sum: NDArray[np.float64]
    steady_normal: int
    steady_normal_alarms: int
    level_n: NDArray[np.int64]  # (2, 3): leakage, friction x true level
    level_correct: NDArray[np.int64]
    level_determined: NDArray[np.int64]
    rel_p: NDArray[np.float64]
    rel_y: NDArray[np.float64]
    rel_n: NDArray[np.int64]
    true_changes: int
    decision_changes: int
    detection_delays: tuple[tuple[int, float], ...] = ()
    isolation_delays: tuple[tuple[int, float], ...] = ()
    extra: dict[str, Any] = field(default_factory=dict)
    latency_s: float = 0.0


def _segments(labels: NDArray[np.int64]) -> list[tuple[int, int, int]]:
    ch = np.flatnonzero(labels[1:] != labels[:-1]) + 1
    starts = np.concatenate([[0], ch])
    ends = np.concatenate([ch, [labels.shape[0]]])
    return [(int(a), int(b), int(labels[a])) for a, b in zip(starts, ends, strict=True)]


def score_run(
    *,
    scenario: str,
    kind: str,
    seed: int,
    config: str,
    t: NDArray[np.float64],
    labels: NDArray[np.int64],
    probabilities: NDArray[np.float64],
    mode_numbers: Sequence[int],
    decisions: NDArray[np.int64],
    level_true: tuple[NDArray[np.int64], NDArray[np.int64]],
    level_decisions: tuple[NDArray[np.int64], NDArray[np.int64]],
    settle_s: float = 0.5,
    hold_s: float = 0.05,
    extra: dict[str, Any] | None = None,
    latency_s: float = 0.0,
) -> RunScore:
    """Counts of one run (module docstring).

    Parameters
    ----------
    t : ndarray, shape (T,)
    labels : ndarray of int, shape (T,)
        True condition (0 / -1 not scored).
    probabilities : ndarray, shape (T, n)
        The probabilities the decisions were taken from (Brier, reliability, FIA).
    mode_numbers : sequence of int
        Condition of each probability column.
    decisions : ndarray of int, shape (T,)
        1..9, 0 undetermined, -1 unknown.
    level_true : (leak, fric) arrays of shape (T,)
        True level codes (0/1/2; anything else is not scored).
    level_decisions : (leak, fric) arrays of shape (T,)
        Decided level codes (-1 undetermined).
    latency_s : float
        Fixed lag of the decisions [s] (``DecisionRule.lag_s``): the time after a sample at
        which its decision is output.
    """
    lab = np.asarray(labels, dtype=np.int64)
    dec = np.asarray(decisions, dtype=np.int64)
    p = np.asarray(probabilities, dtype=float)
    T = lab.shape[0]
    dt = float(np.median(np.diff(t))) if T > 1 else 1.0
    nums = list(mode_numbers)
    col = {c: j for j, c in enumerate(nums)}
    scored = (lab >= 1) & (lab <= _N)
    alarm = (dec >= 2) | (dec == -1)
    n = np.zeros(_N, np.int64)
    correct = np.zeros(_N, np.int64)
    determined = np.zeros(_N, np.int64)
    cdet = np.zeros(_N, np.int64)
    alarms = np.zeros(_N, np.int64)
    fia = np.zeros(_N)
    brier = np.zeros(_N)
    # probability of the true class per sample (0 when the class is not in the bank)
    ptrue = np.zeros(T)
    onehot = np.zeros_like(p)
    for c in range(1, _N + 1):
        sel = lab == c
        if not sel.any():
            continue
        j = col.get(c)
        if j is not None:
            ptrue[sel] = p[sel, j]
            onehot[sel, j] = 1.0
        n[c - 1] = int(sel.sum())
        correct[c - 1] = int(np.count_nonzero(dec[sel] == c))
        det = dec[sel] != 0
        determined[c - 1] = int(det.sum())
        cdet[c - 1] = int(np.count_nonzero(dec[sel][det] == c))
        alarms[c - 1] = int(np.count_nonzero(alarm[sel]))
        if c >= 2:
            fia[c - 1] = float(ptrue[sel][alarm[sel]].sum())
        brier[c - 1] = float(((p[sel] - onehot[sel]) ** 2).sum())
    # steady normal running
    since = np.zeros(T)
    segs = _segments(lab) if T else []
    for a, b, _ in segs:
        since[a:b] = (np.arange(a, b) - a) * dt
    steady = (lab == 1) & (since >= settle_s)
    # per-dimension levels
    ln = np.zeros((2, 3), np.int64)
    lc = np.zeros((2, 3), np.int64)
    ld = np.zeros((2, 3), np.int64)
    for d, (truth, got) in enumerate(zip(level_true, level_decisions, strict=True)):
        tr = np.asarray(truth)
        gd = np.asarray(got)
        for lv in range(3):
            sel = scored & (tr == lv)
            ln[d, lv] = int(sel.sum())
            lc[d, lv] = int(np.count_nonzero(gd[sel] == lv))
            ld[d, lv] = int(np.count_nonzero(gd[sel] >= 0))
    # reliability over (sample, class) pairs of scored samples
    ps = p[scored].ravel()
    ys = onehot[scored].ravel()
    bins = np.minimum((ps * N_BINS).astype(np.int64), N_BINS - 1)
    rel_p = np.bincount(bins, weights=ps, minlength=N_BINS).astype(float)
    rel_y = np.bincount(bins, weights=ys, minlength=N_BINS).astype(float)
    rel_n = np.bincount(bins, minlength=N_BINS).astype(np.int64)
    # delays
    hold = max(int(round(hold_s / dt)), 1)
    det_delays: list[tuple[int, float]] = []
    iso_delays: list[tuple[int, float]] = []
    for i in range(1, len(segs)):
        a, b_, c = segs[i]
        prev = segs[i - 1][2]
        if not 1 <= c <= _N:
            continue
        k = first_held(dec[a:b_] == c, hold)
        iso_delays.append((c, k * dt if k >= 0 else float("inf")))
        if prev == 1 and c >= 2:
            hits = np.flatnonzero(alarm[a:b_])
            det_delays.append((c, hits[0] * dt if hits.size else float("inf")))
    return RunScore(
        scenario=scenario, kind=kind, seed=int(seed), config=config, duration_s=T * dt,
        n=n, correct=correct, determined=determined, correct_determined=cdet, alarms=alarms, fia_sum=fia,
        brier_sum=brier, steady_normal=int(steady.sum()), steady_normal_alarms=int(np.count_nonzero(alarm[steady])),
        level_n=ln, level_correct=lc, level_determined=ld, rel_p=rel_p, rel_y=rel_y, rel_n=rel_n,
        true_changes=max(len(segs) - 1, 0), decision_changes=int(np.count_nonzero(dec[1:] != dec[:-1])),
        detection_delays=tuple(det_delays), isolation_delays=tuple(iso_delays), extra=dict(extra or {}),
        latency_s=float(latency_s),
    )  # fmt: skip


def _ratio(a: float, b: float) -> float:
    return float(a) / float(b) if b > 0 else float("nan")


def _median(vals: Sequence[float]) -> float:
    return float(np.median(np.asarray(vals, dtype=float))) if len(vals) else float("nan")


def summarize(scores: Sequence[RunScore]) -> dict[str, Any]:
    """Pooled metrics of a set of runs (one configuration).

    Returns
    -------
    dict
        ``accuracy, accuracy_determined, coverage, worst_condition, worst_condition_accuracy,
        tdr, far, fia, brier, ece, detection_delay_median_s, isolation_delay_median_s,
        decision_latency_s, detection_latency_median_s, isolation_latency_median_s,
        isolated_share, change_ratio, leakage_accuracy, leakage_coverage, friction_accuracy,
        friction_coverage, n_samples, n_runs`` and ``per_condition`` (accuracy, tdr, fia,
        isolation delay median per condition number).
    """
    if not scores:
        return {}

    def tot(name: str) -> Any:
        return sum(getattr(s, name) for s in scores)

    n, correct, det, cdet = tot("n"), tot("correct"), tot("determined"), tot("correct_determined")
    alarms, fia = tot("alarms"), tot("fia_sum")
    per_acc = np.where(n > 0, correct / np.maximum(n, 1), np.nan)
    present = np.flatnonzero(n > 0)
    worst = int(present[np.argmin(per_acc[present])]) + 1 if present.size else 0
    iso = [d for s in scores for d in s.isolation_delays]
    dd = [d for s in scores for d in s.detection_delays]
    iso_late = [v + s.latency_s for s in scores for _, v in s.isolation_delays]
    dd_late = [v + s.latency_s for s in scores for _, v in s.detection_delays]
    rel_p, rel_y, rel_n = tot("rel_p"), tot("rel_y"), tot("rel_n")
    ece = float(np.sum(np.abs(rel_y - rel_p)) / max(int(rel_n.sum()), 1))
    ln, lc, ld = tot("level_n"), tot("level_correct"), tot("level_determined")
    per_condition = {}
    for c in range(1, _N + 1):
        if n[c - 1] == 0:
            continue
        di = [v for cc, v in iso if cc == c]
        per_condition[c] = {
            "accuracy": float(per_acc[c - 1]),
            "accuracy_determined": _ratio(cdet[c - 1], det[c - 1]),
            "coverage": _ratio(det[c - 1], n[c - 1]),
            "alarm_rate": _ratio(alarms[c - 1], n[c - 1]),
            "fia": _ratio(fia[c - 1], alarms[c - 1]) if c >= 2 else float("nan"),
            "isolation_delay_median_s": _median(di),
            "n_samples": int(n[c - 1]),
        }
    faulty = slice(1, _N)
    return {
        "accuracy": _ratio(correct.sum(), n.sum()),
        "accuracy_determined": _ratio(cdet.sum(), det.sum()),
        "coverage": _ratio(det.sum(), n.sum()),
        "worst_condition": worst,
        "worst_condition_accuracy": float(per_acc[worst - 1]) if worst else float("nan"),
        "tdr": _ratio(alarms[faulty].sum(), n[faulty].sum()),
        "far": _ratio(tot("steady_normal_alarms"), tot("steady_normal")),
        "fia": _ratio(fia[faulty].sum(), alarms[faulty].sum()),
        "brier": _ratio(tot("brier_sum").sum(), n.sum()),
        "ece": ece,
        "detection_delay_median_s": _median([v for _, v in dd]),
        "isolation_delay_median_s": _median([v for _, v in iso]),
        "decision_latency_s": max(s.latency_s for s in scores),
        "detection_latency_median_s": _median(dd_late),
        "isolation_latency_median_s": _median(iso_late),
        "isolated_share": _ratio(sum(np.isfinite(v) for _, v in iso), len(iso)),
        "change_ratio": _ratio(tot("decision_changes"), tot("true_changes")),
        "leakage_accuracy": _ratio(lc[0].sum(), ln[0].sum()),
        "leakage_coverage": _ratio(ld[0].sum(), ln[0].sum()),
        "friction_accuracy": _ratio(lc[1].sum(), ln[1].sum()),
        "friction_coverage": _ratio(ld[1].sum(), ln[1].sum()),
        "n_samples": int(n.sum()),
        "n_runs": len(scores),
        "reliability": {
            "mean_p": (rel_p / np.maximum(rel_n, 1)).tolist(),
            "freq": (rel_y / np.maximum(rel_n, 1)).tolist(),
            "count": rel_n.tolist(),
        },  # fmt: skip
        "per_condition": per_condition,
    }
