"""Severity on Test 3 and prognosis on the growth family: the two studies of fault size and life.

:func:`severity_test3`
    Simulates Test 3 (growing leakage, 13 valve levels at +-109.9 rad/s, Table 6-20) on the
    rig, estimates the leakage percentage online (:mod:`ehafdd.severity`) and puts its mean
    and band over each 2 s level beside the velocity-based percentage of the same run,
    :math:`100 (1 - \\bar v / \\bar v_{10\\,V})` (Table 6-20's definition, with the normal
    velocity taken from the 10 V level).  The thesis's measured Table 6-20 percentages are
    withheld in the source and shown as ``[withheld]``.
:func:`evaluate_growth`
    Runs the growth family (:mod:`ehafdd.scenarios.growth`) through the rig, the severity
    estimator and the degradation tracker (:mod:`ehafdd.prognosis`), and scores the predicted
    threshold crossings (alpha-lambda, relative accuracy, PHM08) against the true crossing of
    the rig's own severity (steady states of the rig at the valve voltage of each instant).

References
----------
Thesis Section 6.3, Table 6-20 (Test 3 and the leakage percentage).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pandas as pd
from numpy.typing import NDArray

from ._atomic import save_figure
from .errors import EhafddError
from .params import EHAParams
from .plant import rig_steady_state, simulate
from .plant.rig import RigParams
from .prognosis import (
    LeakageOrificeLaw,
    PrognosisScore,
    PrognosisSettings,
    PrognosisTrack,
    score_prognosis,
    track_prognosis,
)
from .scenarios import load_scenario
from .scenarios.growth import GrowthCase, growth_scenario
from .severity import SeverityResult, SeveritySettings, estimate_severity

__all__ = [
    "WITHHELD",
    "GROWTH_THRESHOLDS",
    "SeverityTest3",
    "severity_test3",
    "GrowthRun",
    "GrowthEvaluation",
    "evaluate_growth",
    "true_severity",
    "DEFAULT_THRESHOLDS",
    "PrognosisEvent",
    "SeverityMonitor",
    "default_prognosis_settings",
    "leakage_orifice_law",
    "LEAKAGE_PROGNOSIS",
]

#: How a value the thesis withholds is shown.
WITHHELD = "[withheld]"

#: Prognosis thresholds and detection levels of the growth family: leakage in % of pump flow at
#: 94.25 rad/s (``leakage_pct_ref``), friction as the force at 20 mm/s (``friction_force_n``).
#: The friction threshold lies between the calibrated rig's minor (about 850 N) and major
#: (about 1290 N) friction levels at 20 mm/s.
GROWTH_THRESHOLDS: Mapping[str, Mapping[str, float]] = {
    "leakage": {"threshold": 50.0, "detection_level": 10.0},
    "friction": {"threshold": 1000.0, "detection_level": 700.0},
}

_SEVERITY_COLUMN = {"leakage": "leakage_pct_ref", "friction": "friction_force_n"}


#: Trend settings of the leakage prognosis (chosen on the development seed of the growth
#: family): the power model in the leak-orifice coordinate (see :func:`default_prognosis_settings`).
LEAKAGE_PROGNOSIS: Mapping[str, Any] = {
    "transform": "leak-orifice",
    "models": ("power",),
    "power_exponents": (1.0, 2.0, 3.0, 4.0),
    "start_level_fraction": 0.04,
    # stiff lines in z^(1/p): the exponents are told apart by how straight the growth is in
    # each coordinate over minutes, not by the last few seconds alone
    "level_noise": 1e-3,
    "slope_noise": 1e-5,
    "evidence_memory_s": 300.0,
}


def leakage_orifice_law(params: EHAParams | None = None, speed_rad_s: float | None = None) -> LeakageOrificeLaw:
    """The leak-orifice map of a parameter set at the reference speed of ``leakage_pct_ref``.

    Parameters
    ----------
    params : EHAParams, optional
        Parameter set (actuator, normal leakage and normal friction; default: thesis).
    speed_rad_s : float, optional
        Reference pump speed (default: that of ``leakage_pct_ref``, 94.25 rad/s).

    References
    ----------
    Thesis eqs. (5-9), (5-10), (6-2), (6-4).
    """
    from .severity import REFERENCE_SPEED_RAD_S, SeverityModel, steady_velocity

    md = SeverityModel.from_params(params)
    w = float(REFERENCE_SPEED_RAD_S if speed_rad_s is None else speed_rad_s)
    fr = np.asarray(md.friction_family[0], dtype=float)
    vn = float(
        steady_velocity(
            w,
            md.normal_leakage_m3_per_s_pa,
            md.normal_offset_m3_per_s,
            fr,
            md.pump_displacement_m3_per_rad,
            md.piston_area_m2,
        )
    )
    return LeakageOrificeLaw(
        pump_displacement=md.pump_displacement_m3_per_rad,
        piston_area=md.piston_area_m2,
        normal_leakage=md.normal_leakage_m3_per_s_pa,
        normal_offset=md.normal_offset_m3_per_s,
        friction=(float(fr[0]), float(fr[1]), float(fr[2])),
        speed_rad_s=w,
        normal_velocity=vn,
    )


def default_prognosis_settings(
    fault: str, threshold: float | None = None, params: EHAParams | None = None
) -> PrognosisSettings:
    """The degradation tracker's settings for a fault.

    Leakage (``leakage_pct_ref``, %) is tracked as it is.  Friction (``friction_force_n``) is
    tracked in the orifice coordinate (:class:`ehafdd.prognosis.PrognosisSettings`): the
    rig's friction fault is fluid pushed through a throttling valve (thesis Section 4.3.2),
    whose force excess grows as the inverse square of the valve's open area, with the
    normal level's force at 20 mm/s (the parameter file's normal friction law, eq. 6-2) as
    the baseline.  The detection level keeps its place relative to the threshold as in
    :data:`GROWTH_THRESHOLDS` (leakage: the same fraction of the threshold; friction: the
    same fraction of the way from the baseline to the threshold).

    Parameters
    ----------
    fault : {'leakage', 'friction'}
    threshold : float, optional
        Default: :data:`GROWTH_THRESHOLDS`.
    params : EHAParams, optional
        Parameter set of the friction baseline.

    References
    ----------
    Thesis Section 4.3.2 (the friction circuit's throttling valve), eqs. (5-9), (6-2).
    """
    g = GROWTH_THRESHOLDS[fault]
    thr = float(g["threshold"] if threshold is None else threshold)
    det = g["detection_level"] * thr / g["threshold"]
    if fault == "leakage":
        lp = LEAKAGE_PROGNOSIS
        return PrognosisSettings(
            threshold=thr,
            detection_level=det,
            transform=str(lp["transform"]),
            leak_law=leakage_orifice_law(params),
            models=tuple(lp["models"]),
            power_exponents=tuple(lp["power_exponents"]),
            start_level=float(lp["start_level_fraction"]) * thr,
            level_noise=float(lp["level_noise"]),
            slope_noise=float(lp["slope_noise"]),
            evidence_memory_s=float(lp["evidence_memory_s"]),
        )
    from .severity import FRICTION_REFERENCE_VELOCITY_M_S, SeverityModel

    base = float(SeverityModel.from_params(params).normal_friction(FRICTION_REFERENCE_VELOCITY_M_S))
    if not thr > base:
        raise EhafddError(
            f"friction threshold {thr:g} N must exceed the normal friction force at 20 mm/s ({base:.0f} N)"
        )
    # the same fraction of the way from the baseline to the threshold as the family's levels
    det = base + (g["detection_level"] - base) * (thr - base) / (g["threshold"] - base)
    return PrognosisSettings(threshold=thr, detection_level=det, transform="orifice", baseline=base)


_SEVERITY_SD_COLUMN = {"leakage": "leakage_pct_ref_sd", "friction": "friction_force_sd_n"}


@dataclass(frozen=True)
class SeverityTest3:
    """Leakage percentage per Test 3 valve level.

    Attributes
    ----------
    table : DataFrame
        One row per level: ``leak_volts``, ``velocity_mm_s`` (mean ``|v|`` of the settled halves),
        ``velocity_pct`` (100 (1 - v / v at 10 V)), ``estimated_pct`` (mean of ``leakage_pct``
        over the level), ``estimated_p05``/``estimated_p95`` (band of the settled part),
        ``estimated_pct_ref``
        (at 94.25 rad/s), ``difference_pct`` (estimate minus velocity-based), ``thesis_pct``
        (``[withheld]``).
    severity : SeverityResult
        The per-sample estimates.
    seed : int
    """

    table: pd.DataFrame
    severity: SeverityResult = field(repr=False)
    seed: int = 0

    def to_pandas(self) -> pd.DataFrame:
        """The per-level table."""
        return self.table.copy()

    def to_dict(self) -> dict[str, Any]:
        """JSON-friendly summary (levels and the worst absolute difference)."""
        return {
            "seed": self.seed,
            "levels": self.table.to_dict(orient="records"),
            "max_abs_difference_pct": float(np.nanmax(np.abs(self.table["difference_pct"]))),
        }

    def plot(self, ax: Any = None, path: str | None = None) -> Any:
        """Estimated and velocity-based leakage % per valve level; returns the axes."""
        import matplotlib.pyplot as plt

        if ax is None:
            fig, ax = plt.subplots(figsize=(8, 4), layout="constrained")
        else:
            fig = ax.figure
        tb = self.table
        x = np.arange(len(tb))
        ax.bar(x - 0.2, tb["velocity_pct"], width=0.4, color="0.6", label="velocity-based (same run)")
        err = np.vstack([tb["estimated_pct"] - tb["estimated_p05"], tb["estimated_p95"] - tb["estimated_pct"]])
        err = np.clip(np.nan_to_num(err), 0.0, None)
        ax.bar(x + 0.2, tb["estimated_pct"], width=0.4, color="C0", yerr=err, capsize=2, label="estimated (5-95 %)")
        ax.set_xticks(x, [f"{v:g}" for v in tb["leak_volts"]])
        ax.set_xlabel("leakage valve [V]")
        ax.set_ylabel("leakage [% of pump flow]")
        ax.set_title(f"Test 3 leakage percentage at 109.9 rad/s (seed {self.seed}; thesis values withheld)")
        ax.legend(loc="upper left", fontsize=8)
        ax.grid(alpha=0.3, axis="y")
        if path is not None:
            save_figure(fig, path, dpi=120)
        return ax


def severity_test3(
    seed: int = 0,
    params: EHAParams | None = None,
    rig: RigParams | None = None,
    settings: SeveritySettings | None = None,
    run: pd.DataFrame | None = None,
    band_skip_s: float = 0.5,
    scenario: Any = None,
) -> SeverityTest3:
    """Test 3 with severity: estimated vs velocity-based leakage percentage per valve level.

    Parameters
    ----------
    seed : int
        Sensor-noise seed of the simulation.
    params : EHAParams, optional
        Parameter set of the severity model (default: thesis).
    rig : RigParams, optional
        Rig constants (default: the calibrated rig).
    settings : SeveritySettings, optional
    run : DataFrame, optional
        An already simulated Test 3 run (with the true ``velocity_m_s`` and ``leak_volts``
        columns); simulated when omitted.
    band_skip_s : float
        The band (5-95 % of the estimate) leaves out the first ``band_skip_s`` of each level,
        where the estimate re-converges after the step; the mean covers the whole level.
    scenario : Scenario, optional
        The Test 3 scenario of ``run`` (default: the built-in ``test3``; ``reproduce --quick``
        passes its shortened one).  The settled part of each half level is its last quarter
        of the level's duration.

    Returns
    -------
    SeverityTest3

    References
    ----------
    Thesis Table 6-20 (levels, times and the definition of the leakage percentage).
    """
    sc = load_scenario("test3") if scenario is None else scenario
    if run is None:
        run = simulate(sc, plant="rig", seed=seed, params=params, rig=rig).to_pandas()
    for col in ("velocity_m_s", "leak_volts"):
        if col not in run.columns:
            raise EhafddError(f"severity_test3 needs the simulated column {col!r}")
    sev = estimate_severity(run, params, settings)
    t = run["t"].to_numpy()
    v = np.abs(run["velocity_m_s"].to_numpy())
    lv = run["leak_volts"].to_numpy()
    edges = np.concatenate([[0.0], np.cumsum([s.duration_s for s in sc.segments])])

    def settled_velocity(a: float, b: float) -> float:
        mid = 0.5 * (a + b)
        q = 0.25 * (b - a)
        m = ((t >= mid - q) & (t < mid)) | ((t >= b - q) & (t < b))
        return float(v[m].mean())

    v10 = settled_velocity(edges[0], edges[1])
    means = sev.level_means(edges)
    settled = sev.level_means(edges, skip_s=min(band_skip_s, 0.25 * float(np.min(np.diff(edges)))))
    rows = []
    for i, (a, b) in enumerate(zip(edges[:-1], edges[1:], strict=True)):
        vi = settled_velocity(a, b)
        ref = 100.0 * (1.0 - vi / v10)
        est = float(means["leakage_pct"][i])
        rows.append(
            {
                "leak_volts": float(lv[np.searchsorted(t, a)]),
                "start_s": float(a),
                "velocity_mm_s": 1e3 * vi,
                "velocity_pct": ref,
                "estimated_pct": est,
                "estimated_p05": float(settled["leakage_pct_p05"][i]),
                "estimated_p95": float(settled["leakage_pct_p95"][i]),
                "estimated_pct_ref": float(means["leakage_pct_ref"][i]),
                "difference_pct": est - ref,
                "thesis_pct": WITHHELD,
            }
        )
    return SeverityTest3(table=pd.DataFrame(rows), severity=sev, seed=int(seed))


def true_severity(
    case: GrowthCase, t: NDArray[np.float64], rig: RigParams | None = None, n_grid: int = 300
) -> NDArray[np.float64]:
    """The rig's own severity along a growth case at times ``t``.

    Leakage: 100 (1 - v / v_normal) of the rig's steady states at 94.25 rad/s (the
    ``leakage_pct_ref`` definition); friction: the rig's friction force at 20 mm/s [N].

    Parameters
    ----------
    case : GrowthCase
    t : ndarray
        Times [s].
    rig : RigParams, optional
    n_grid : int
        Voltage grid points for the interpolation of the leakage percentage.
    """
    from .scenarios.growth import VALVE_RANGE_V, valve_profile

    r = RigParams() if rig is None else rig
    volts = valve_profile(case, t)
    if case.fault == "friction":
        return np.array([float(r.friction_force(0.02, float(x))) for x in volts])
    lo, hi = sorted(VALVE_RANGE_V["leakage"])
    grid = np.linspace(lo, hi, n_grid)
    v_n = rig_steady_state(94.25, 10.0, 0.0, rig=r).velocity_m_s
    pct = np.array([100.0 * (1.0 - rig_steady_state(94.25, float(g), 0.0, rig=r).velocity_m_s / v_n) for g in grid])
    return np.interp(volts, grid, pct)


@dataclass(frozen=True)
class GrowthRun:
    """One growth case: decimated severity, its truth, the prognosis track and its score.

    Attributes
    ----------
    case : GrowthCase
    time_s, severity, severity_sd, truth : ndarray
        Decimated series (severity in % or N, see :data:`GROWTH_THRESHOLDS`).
    track : PrognosisTrack
    score : PrognosisScore
    """

    case: GrowthCase
    time_s: NDArray[np.float64]
    severity: NDArray[np.float64]
    severity_sd: NDArray[np.float64]
    truth: NDArray[np.float64]
    track: PrognosisTrack = field(repr=False)
    score: PrognosisScore

    @property
    def true_eol_s(self) -> float:
        """First time the true severity reaches the threshold (NaN if never)."""
        thr = self.track.settings.threshold
        hit = self.truth >= thr
        return float(self.time_s[np.argmax(hit)]) if hit.any() else np.nan

    def severity_error(self) -> float:
        """Median absolute error of the severity estimate while it is defined."""
        e = np.abs(self.severity - self.truth)
        return float(np.nanmedian(e)) if np.isfinite(e).any() else np.nan

    def plot(self, ax: Any = None, path: str | None = None) -> Any:
        """Severity vs truth (top) and predicted crossing (bottom); returns the axes."""
        import matplotlib.pyplot as plt

        if ax is None:
            fig, ax = plt.subplots(2, 1, figsize=(8, 6), layout="constrained")
        else:
            fig = np.atleast_1d(ax)[0].figure
        a0, a1 = np.atleast_1d(ax)[:2]
        t = self.time_s / 60.0
        a0.plot(t, self.truth, color="k", lw=1, label="rig (true)")
        a0.plot(t, self.severity, color="C0", lw=1, label="estimated")
        a0.axhline(self.track.settings.threshold, color="C3", ls=":", lw=1, label="threshold")
        a0.set_ylabel("leakage [%]" if self.case.fault == "leakage" else "friction at 20 mm/s [N]")
        a0.set_title(self.case.name)
        a0.legend(loc="upper left", fontsize=8)
        # show the growth, not the minutes of normal running before it
        thr = self.track.settings.threshold
        lo = float(np.nanmin(self.truth)) if np.isfinite(self.truth).any() else 0.0
        grown = np.flatnonzero(self.truth > lo + 0.01 * (thr - lo))
        if grown.size and t.size:
            start, end = float(t[grown[0]]), float(t[-1])
            a0.set_xlim(max(float(t[0]), start - 0.25 * (end - start)), end)
        a0.grid(alpha=0.3)
        self.track.plot(ax=a1, true_eol_s=self.true_eol_s)
        if path is not None:
            save_figure(fig, path, dpi=120)
        return ax


@dataclass(frozen=True)
class GrowthEvaluation:
    """Scores of the growth family.

    Attributes
    ----------
    runs : tuple of GrowthRun
    """

    runs: tuple[GrowthRun, ...]

    def to_pandas(self) -> pd.DataFrame:
        """One row per case: scores, times and severity error."""
        rows = []
        for r in self.runs:
            d = r.score.to_dict()
            d.update(
                name=r.case.name,
                fault=r.case.fault,
                profile=r.case.profile,
                duration_s=r.case.duration_s,
                seed=r.case.seed,
                severity_error=r.severity_error(),
            )
            rows.append(d)
        return pd.DataFrame(rows)

    def summary(self) -> dict[str, Any]:
        """Alpha-lambda share, mean relative accuracy and total PHM08, overall and per fault."""
        df = self.to_pandas()

        def agg(d: pd.DataFrame) -> dict[str, Any]:
            ra = d["relative_accuracy"].replace([np.inf, -np.inf], np.nan)
            return {
                "n": int(len(d)),
                "alpha_lambda_share": float(d["alpha_lambda"].mean()) if len(d) else np.nan,
                "relative_accuracy_mean": float(ra.mean()) if len(d) else np.nan,
                "phm08_total": float(d["phm08"].sum()) if len(d) else np.nan,
                "phm08_mean": float(d["phm08"].mean()) if len(d) else np.nan,
            }

        out: dict[str, Any] = {"all": agg(df)}
        for f, d in df.groupby("fault"):
            out[str(f)] = agg(d)
        return out


def evaluate_growth(
    cases: Iterable[GrowthCase],
    params: EHAParams | None = None,
    rig: RigParams | None = None,
    severity_settings: SeveritySettings | None = None,
    prognosis_settings: Mapping[str, PrognosisSettings] | None = None,
    decimate_s: float = 0.01,
    alpha: float = 0.2,
    lam: float = 0.5,
    progress: Callable[[GrowthCase], None] | None = None,
) -> GrowthEvaluation:
    """Simulate, estimate and predict every growth case, and score the prognoses.

    Parameters
    ----------
    cases : iterable of GrowthCase
    params : EHAParams, optional
        Parameter set of the severity model.
    rig : RigParams, optional
        Rig of the simulation and of the truth.
    severity_settings : SeveritySettings, optional
    prognosis_settings : mapping of fault to PrognosisSettings, optional
        Default: :data:`GROWTH_THRESHOLDS` with the tracker's default noise settings.
    decimate_s : float
        Spacing of the stored severity series [s].
    alpha, lam : float
        Alpha-lambda parameters.
    progress : callable, optional
        Called with each case before it runs.

    Returns
    -------
    GrowthEvaluation
    """
    runs = []
    for case in cases:
        if progress is not None:
            progress(case)
        ps = None if prognosis_settings is None else prognosis_settings.get(case.fault)
        if ps is None:
            ps = default_prognosis_settings(case.fault, params=params)
        sim = simulate(growth_scenario(case, params=params), plant="rig", seed=case.seed, params=params, rig=rig)
        df = sim.to_pandas(true_state=False)
        del sim
        sev = estimate_severity(df, params, severity_settings, chunk_size=500_000)
        step = max(1, int(round(decimate_s * float(sim_rate(df)))))
        t = df["t"].to_numpy()[::step]
        del df
        y = sev.columns[_SEVERITY_COLUMN[case.fault]][::step]
        sd = sev.columns[_SEVERITY_SD_COLUMN[case.fault]][::step]
        del sev
        truth = true_severity(case, t, rig)
        track = track_prognosis(t, y, sd, ps)
        hit = truth >= ps.threshold
        t_eol = float(t[np.argmax(hit)]) if hit.any() else np.nan
        score = score_prognosis(track, t_eol, alpha=alpha, lam=lam)
        runs.append(GrowthRun(case, t, y, sd, truth, track, score))
    return GrowthEvaluation(tuple(runs))


def sim_rate(df: pd.DataFrame) -> float:
    """Sample rate of a log [Hz] from its median time step.

    Parameters
    ----------
    df : DataFrame
        A log with a ``t`` column.
    """
    t = df["t"].to_numpy()
    return 1.0 / float(np.median(np.diff(t[: min(t.size, 10001)])))


#: Product defaults of the prognosis thresholds (user-settable): leakage % at 94.25 rad/s and
#: friction force at 20 mm/s [N]; same as the growth family's.
DEFAULT_THRESHOLDS: Mapping[str, float] = {k: v["threshold"] for k, v in GROWTH_THRESHOLDS.items()}


@dataclass(frozen=True)
class PrognosisEvent:
    """A prognosis worth reporting (first prediction, a changed prediction, threshold reached).

    Attributes
    ----------
    time_s : float
    quantity : {'leakage', 'friction'}
    level, level_sd, remaining_s, remaining_lo_s, remaining_hi_s, threshold : float
    message : str
        One line, e.g. ``leakage 42 % +- 3, crossing 50 % in 7.5 min [5.9, 9.8]``.
    """

    time_s: float
    quantity: str
    level: float
    level_sd: float
    remaining_s: float
    remaining_lo_s: float
    remaining_hi_s: float
    threshold: float
    message: str

    def to_dict(self) -> dict[str, Any]:
        """JSON-friendly record (``kind`` = ``prognosis``)."""
        return {"kind": "prognosis", **dataclasses.asdict(self)}


class SeverityMonitor:
    """Streaming severity plus prognosis: feed chunks, get severity columns and prognosis events.

    Parameters
    ----------
    params : EHAParams, optional
    severity_settings : SeveritySettings, optional
    thresholds : mapping, optional
        ``{"leakage": %, "friction": N}`` (default :data:`DEFAULT_THRESHOLDS`).
    report_every_s : float
        A prognosis is reported again at most this often unless it changes by more than
        ``change_fraction`` [s].
    change_fraction : float
        Relative change of the predicted remaining time that is reported at once.
    """

    def __init__(
        self,
        params: EHAParams | None = None,
        severity_settings: SeveritySettings | None = None,
        thresholds: Mapping[str, float] | None = None,
        report_every_s: float = 60.0,
        change_fraction: float = 0.25,
    ) -> None:
        from .prognosis import DegradationTracker
        from .severity import SeverityEstimator

        thr = dict(DEFAULT_THRESHOLDS)
        thr.update(thresholds or {})
        for k, v in thr.items():
            if k not in GROWTH_THRESHOLDS:
                raise EhafddError(f"thresholds: unknown quantity {k!r} (leakage, friction)")
            if not (np.isfinite(v) and v > 0):
                raise EhafddError(f"thresholds: {k} must be finite and > 0, got {v!r}")
        if not (np.isfinite(report_every_s) and report_every_s > 0):
            raise EhafddError(f"report_every_s must be > 0, got {report_every_s!r}")
        self.estimator = SeverityEstimator(params, severity_settings)
        self.params = params
        self._last_decision: int | None = None
        self.thresholds = thr
        self.trackers = {k: DegradationTracker(default_prognosis_settings(k, thr[k], params)) for k in thr}
        self.report_every_s = float(report_every_s)
        self.change_fraction = float(change_fraction)
        self._next_t = {k: -np.inf for k in thr}
        self._detected = {k: False for k in thr}
        self._last: dict[str, PrognosisEvent | None] = {k: None for k in thr}
        self.events: list[PrognosisEvent] = []

    def update(
        self, t: Any, omega: Any, position_m: Any, delta_p_pa: Any, decision: Any = None
    ) -> tuple[SeverityResult, list[PrognosisEvent]]:
        """Process one chunk; returns its severity columns and the new prognosis events.

        Parameters
        ----------
        t, omega, position_m, delta_p_pa : array_like
            As :meth:`ehafdd.severity.SeverityEstimator.update`.
        decision : array_like of int, optional
            The diagnosis decision per sample: where it changes the leakage (friction) level,
            the leakage (friction) filter re-opens its variance, so the severity follows a
            confirmed change at once (:func:`ehafdd.severity.level_changes`; the same
            whatever the chunking).
        """
        from .prognosis import format_prognosis
        from .severity import level_changes

        reopen = None
        if decision is not None:
            reopen, self._last_decision = level_changes(decision, self.params, self._last_decision)
        res = self.estimator.update(t, omega, position_m, delta_p_pa, reopen=reopen)
        new: list[PrognosisEvent] = []
        tt = res.time_s
        if tt.size == 0:
            return res, new
        interval = next(iter(self.trackers.values())).settings.interval_s
        for q, tr in self.trackers.items():
            y = res.columns[_SEVERITY_COLUMN[q]]
            sd = res.columns[_SEVERITY_SD_COLUMN[q]]
            start = -np.inf if tr.t is None else tr.t
            grid = np.arange(np.floor(tt[0] / interval) * interval, tt[-1] + 1e-12, interval)
            grid = grid[grid > start]
            idx = np.clip(np.searchsorted(tt, grid, side="right") - 1, 0, tt.size - 1)
            for i, tg in zip(idx, grid, strict=True):
                if tt[i] > tg or (tr.t is not None and tt[i] <= tr.t):
                    continue
                tr.update(float(tt[i]), float(y[i]), float(sd[i]))
                if not np.isfinite(tr.level):
                    continue
                self._detected[q] = tr.detected
                if not self._detected[q]:
                    continue
                p = tr.predict()
                last = self._last[q]
                changed = last is None or (
                    np.isfinite(p.remaining_s) != np.isfinite(last.remaining_s)
                    or (
                        np.isfinite(p.remaining_s)
                        and abs(p.remaining_s - last.remaining_s)
                        > self.change_fraction * max(last.remaining_s - (p.time_s - last.time_s), 1.0)
                    )
                    or (p.remaining_s == 0.0) != (last.remaining_s == 0.0)
                )
                if changed or p.time_s >= self._next_t[q]:
                    unit = "%" if q == "leakage" else "N"
                    ev = PrognosisEvent(
                        p.time_s,
                        q,
                        p.level,
                        p.level_sd,
                        p.remaining_s,
                        p.remaining_lo_s,
                        p.remaining_hi_s,
                        p.threshold,
                        format_prognosis(p, unit=unit, quantity=q),
                    )
                    new.append(ev)
                    self._last[q] = ev
                    self._next_t[q] = p.time_s + self.report_every_s
        self.events.extend(new)
        return res, new
