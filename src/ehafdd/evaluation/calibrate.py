r"""Choosing the decision rule on the development seeds.

The rule (:class:`ehafdd.decision.DecisionRule`) is chosen by re-scoring the saved
probabilities of a development run (``ehafdd evaluate run --seeds dev
--save-probabilities DIR``) over a fixed grid, with an objective fixed before looking at
any result:

1. admissible rules: false-alarm rate in steady normal running <= 1 %, decision
   changes <= 2 x the true changes and coverage >= 0.90 (the issue's targets on those;
   the coverage bound stands for "the oracle's coverage minus 5 points" with the
   oracle's coverage near 0.95-1), pooled over the development scenarios;
2. among them the highest accuracy (undetermined counts as wrong);
3. ties (accuracy within 0.001) go to the lower median isolation latency (the delay on the
   output timeline plus the rule's fixed lag: what a user waits for).

If no rule is admissible, the change and coverage constraints alone are kept (a decision
that flaps or never speaks is useless; a false-alarm rate above target is reported as a
miss), and the most accurate of those is chosen; if even that set is empty, the rule with the smallest worst violation
``max(far / 0.01, change_ratio / 2)``.  ``RuleChoice.admissible`` says which tier chose.

Grid (:data:`RULE_GRID`): threshold {0, 0.8}, hysteresis 0, confirmation {50, 100, 200} ms,
separability gate off or at d = 3.29, minimum speed {0, 10, 20, 40} rad/s (100 ms window).
A first development pass over threshold {0, 0.5, 0.8} x hysteresis {0, 0.1, 0.3} x
confirmation {0, 20, 50, 100, 200} ms x gate showed hysteresis without effect (accuracy
within 0.01) and every confirmation below 50 ms above 2 changes per true change.

Fixed-lag grid (:data:`FIXED_LAG_GRID`, ``--grid lag``): confirmation {50, 100, 150, 200,
300} ms, each causal or with a fixed lag equal to the confirmation (a confirmed change dated
back to where its candidate began, every row output ``confirm_s`` late), minimum speed
{0, 5} rad/s.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass
from typing import Any

import pandas as pd

from ..decision import DecisionRule
from .benchmark import BenchmarkConfig, rescore

__all__ = ["RULE_GRID", "EVIDENCE_GRID", "FIXED_LAG_GRID", "RuleChoice", "rule_grid", "choose_rule", "rule_name"]

FAR_MAX = 0.01
CHANGE_RATIO_MAX = 2.0
COVERAGE_MIN = 0.90

#: Values of the grid per :class:`~ehafdd.decision.DecisionRule` field.
RULE_GRID = {
    "threshold": (0.0, 0.8),
    "hysteresis": (0.0,),
    "confirm_s": (0.05, 0.1, 0.2),
    "gate_distance": (0.0, 3.29),
    "min_speed_rad_s": (0.0, 10.0, 20.0, 40.0),
    "evidence_nat_s": (0.0,),
}


def rule_name(r: DecisionRule) -> str:
    """Compact spec string (also accepted by ``--rules``)."""
    return (f"threshold={r.threshold:g},hysteresis={r.hysteresis:g},confirm_s={r.confirm_s:g},"
            f"gate_distance={r.gate_distance:g},min_speed_rad_s={r.min_speed_rad_s:g},"
            f"evidence_nat_s={r.evidence_nat_s:g}" + (f",lag_s={r.lag_s:g}" if r.lag_s > 0 else ""))  # fmt: skip


def rule_grid(grid: Any = None) -> tuple[tuple[str, DecisionRule], ...]:
    """Every rule of the grid (a dict of value tuples, or a list of such dicts), named by :func:`rule_name`.

    A ``fixed_lag`` key (booleans) adds each rule causal (False) and with a fixed lag equal
    to its confirmation (True).

    Parameters
    ----------
    grid : dict or list of dict, optional
        Default :data:`RULE_GRID`.
    """
    if isinstance(grid, list | tuple):
        return tuple(dict.fromkeys(r for g in grid for r in rule_grid(g)))
    g = RULE_GRID if grid is None else grid
    out = []
    ms_vals = g.get("min_speed_rad_s", (0.0,))
    ev_vals = g.get("evidence_nat_s", (0.0,))
    lag_vals = g.get("fixed_lag", (False,))
    for th, hy, cf, gd, ms, ev, fl in itertools.product(g["threshold"], g["hysteresis"], g["confirm_s"],
                                                        g["gate_distance"], ms_vals, ev_vals, lag_vals):  # fmt: skip
        r = DecisionRule(threshold=th, hysteresis=hy, confirm_s=cf, gate_distance=gd, min_speed_rad_s=ms,
                         evidence_nat_s=ev, lag_s=cf if fl else 0.0)  # fmt: skip
        out.append((rule_name(r), r))
    return tuple(out)


@dataclass(frozen=True)
class RuleChoice:
    """Result of :func:`choose_rule`.

    Attributes
    ----------
    rule : DecisionRule
    name : str
    admissible : bool
        Whether the chosen rule meets the FAR and change constraints on the dev seeds.
    table : pandas.DataFrame
        Metrics of every (configuration, rule) on the development seeds.
    config : str
        Bank configuration the rule was chosen for.
    """

    rule: DecisionRule
    name: str
    admissible: bool
    table: pd.DataFrame
    config: str

    def to_pandas(self) -> pd.DataFrame:
        """The metrics table."""
        return self.table


#: Second development grid: evidence (CUSUM) confirmation instead of a fixed delay.
EVIDENCE_GRID = {
    "threshold": (0.0, 0.8),
    "hysteresis": (0.0,),
    "confirm_s": (0.01, 0.02),
    "gate_distance": (0.0,),
    "min_speed_rad_s": (0.0, 20.0),
    "evidence_nat_s": (0.02, 0.05, 0.1, 0.2),
}


#: Third development grid: fixed-lag decisions (module docstring).
FIXED_LAG_GRID = {
    "threshold": (0.0,),
    "hysteresis": (0.0,),
    "confirm_s": (0.05, 0.1, 0.15, 0.2, 0.3),
    "gate_distance": (0.0,),
    "min_speed_rad_s": (0.0, 5.0),
    "evidence_nat_s": (0.0,),
    "fixed_lag": (False, True),
}


def choose_rule(
    save_dir: str,
    config: str,
    grid: Any = None,
    params: Any = None,
    oracle_config: str | None = None,
    gate_source: str = "model",
) -> RuleChoice:
    """Re-score the saved development probabilities of ``config`` over the grid and choose (module docstring).

    Parameters
    ----------
    save_dir : str
        ``--save-probabilities`` folder of a development run.
    config : str
        Bank configuration name (``BankConfig.name``).
    oracle_config : str, optional
        Also score this saved oracle configuration under every rule (its coverage is the
        reference of the coverage target).
    """
    rules = rule_grid(grid)
    bench = BenchmarkConfig(rules=rules, gate_source=gate_source)
    configs = [config] + ([oracle_config] if oracle_config else [])
    res = rescore(save_dir, bench, params=params, configs=configs)
    rows = []
    for cname in configs:
        for rname, _ in rules:
            m = res.summary(f"{cname}|{rname}")
            if not m:
                continue
            rows.append({"config": cname, "rule": rname, **{k: v for k, v in m.items()
                                                            if k not in ("per_condition", "reliability")}})  # fmt: skip
    table = pd.DataFrame(rows)
    own = table[table["config"] == config].copy()
    if own.empty:
        from ..errors import ParameterError

        raise ParameterError(f"no saved probabilities of configuration {config!r} in {save_dir}")
    own["violation"] = [
        max(f / FAR_MAX, c / CHANGE_RATIO_MAX) for f, c in zip(own["far"], own["change_ratio"], strict=True)
    ]
    useful = (own["change_ratio"] <= CHANGE_RATIO_MAX) & (own["coverage"] >= COVERAGE_MIN)
    ok = own[(own["far"] <= FAR_MAX) & useful]
    admissible = not ok.empty
    if admissible:
        pool = ok
    elif useful.any():
        pool = own[useful]
    else:
        pool = own[own["violation"] == own["violation"].min()]
    best = pool["accuracy"].max()
    top = pool[pool["accuracy"] >= best - 1e-3].sort_values(["isolation_latency_median_s", "accuracy"],
                                                            ascending=[True, False])  # fmt: skip
    name = str(top.iloc[0]["rule"])
    rule = dict(rules)[name]
    return RuleChoice(rule=rule, name=name, admissible=admissible, table=table, config=config)
