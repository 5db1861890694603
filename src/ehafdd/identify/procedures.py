"""Every Chapter 5 procedure as one library function: design, run (or read), fit, result.

Each ``identify_*`` function takes the parameter set (the actuator and its levels) and either
``runs`` (logs read with :func:`ehafdd.io.read_log`, canonical columns) or nothing, in which
case it simulates its own experiment design (:mod:`ehafdd.identify.experiments`) on
``plant='rig'`` (the rig derived from ``params``, or ``rig``) or ``plant='lumped'``.  The
result is an :class:`IdentificationResult` with ``to_dict()``, ``to_pandas()``,
``plot(ax=None)`` and, for the fits that are parameters of the filter model, ``apply(params)``
returning the parameter set with the fitted values (validated, never clamped), ready for
:func:`ehafdd.params.save_params`.  The command line (``ehafdd identify``) and the Chapter 5
tables (:func:`ehafdd.identify.chapter5.chapter5_tables`) call these functions.

Examples
--------
>>> from ehafdd.params import default_params
>>> res = identify_leakage(default_params(), plant="lumped")                 # doctest: +SKIP
>>> new = res.apply(default_params())                                        # doctest: +SKIP
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from .._atomic import atomic_write_text
from .._atomic import save_figure as _save_figure
from ..errors import DataError, ParameterError
from ..params import EHAParams, default_params
from .bulk_modulus import estimate_bulk_modulus
from .experiments import (
    TABLE_5_8_BANDWIDTH_HZ,
    TABLE_5_9_OPERATING_POINT_V,
    bulk_modulus_scenarios,
    chirp_scenarios,
    dead_zone_scenarios,
    friction_scenarios,
    leakage_scenarios,
    prbs_scenarios,
    run_scenarios,
    steady_gain_scenarios,
    step_scenarios,
    validation_steps_scenarios,
)
from .frequency import frequency_response, linearity
from .parametric import (
    PRBS_DESIGN,
    VALIDATION_DESIGN,
    fit_oe,
    impulse_from_step,
    order_test,
    physical_model_rmse,
    prbs_design,
    preprocess,
    rmse,
)
from .runs import GAIN_SETTLE_S, RAD_S_PER_VOLT, STATIC_SETTLE_S, steady_windows, velocity_of
from .static import dead_zone, fit_friction, fit_leakage, steady_gain

__all__ = [
    "IdentificationResult",
    "PROCEDURES",
    "group_runs_by_level",
    "identify",
    "identify_leakage",
    "identify_friction",
    "identify_bulk_modulus",
    "identify_dead_zone",
    "identify_steady_gain",
    "identify_frequency_response",
    "identify_linearity",
    "identify_order",
    "identify_prbs",
    "identify_oe",
    "save_params",
    "save_figure",
]


@dataclass(frozen=True)
class IdentificationResult:
    """Outcome of one identification procedure.

    Attributes
    ----------
    procedure : str
        One of :data:`PROCEDURES`.
    summary : mapping
        JSON-ready numbers (what :meth:`to_dict` returns besides ``procedure``).
    fits : mapping
        The fit objects: ``{level: LeakageFit}``, ``{level: FrictionFit}``, or one entry
        (``BulkModulusResult``, ``DeadZoneResult``, ``SteadyGainResult``, ``FrequencyResponse``,
        ``LinearityResult``, ``OrderTest``, ``PrbsDesign``, ``OEModel``).
    runs : tuple of DataFrame
        The runs used (simulated or read), for plots and checks.
    condition : int or None
        Table 6-4 condition of the experiment, where it has one.
    _plotter : callable, optional
        Draws the procedure's figure (set by the procedure function; not compared).
    """

    procedure: str
    summary: Mapping[str, Any]
    fits: Mapping[str, Any] = field(repr=False)
    runs: tuple[pd.DataFrame, ...] = field(default=(), repr=False, compare=False)
    condition: int | None = None
    _plotter: Callable[..., Any] | None = field(default=None, repr=False, compare=False)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready summary: ``procedure``, ``condition`` (where one) and the numbers."""
        out: dict[str, Any] = {"procedure": self.procedure}
        if self.condition is not None:
            out["condition"] = self.condition
        out.update(self.summary)
        return out

    def to_pandas(self) -> pd.DataFrame:
        """The fitted values as a table (one row per level for leakage and friction)."""
        if self.procedure in ("leakage", "friction"):
            return pd.DataFrame([{**f.to_dict()} for f in self.fits.values()])
        flat = {k: v for k, v in self.to_dict().items() if np.isscalar(v) or v is None}
        return pd.DataFrame([flat])

    def plot(self, ax: Any = None) -> Any:
        """Draw the procedure's figure on ``ax`` (a new figure when None); returns the axes
        (the first of several for multi-panel procedures; ``.figure`` gives the figure).

        Parameters
        ----------
        ax : matplotlib Axes, optional
            Where to draw (single-panel procedures).
        """
        if self._plotter is None:  # pragma: no cover - every procedure sets one
            raise DataError(f"{self.procedure}: nothing to plot")
        return self._plotter(self, ax)

    def apply(self, params: EHAParams) -> EHAParams:
        """``params`` with the fitted values (leakage: Lt, QL0 per level; friction: a1..a3 per
        level; bulk-modulus: beta).

        Parameters
        ----------
        params : EHAParams
            The parameter set to update (usually the one the procedure ran with).

        Raises
        ------
        ParameterError
            For another procedure, or when a fitted value lies outside its physical range
            (:data:`ehafdd.params.RANGES`; e.g. a negative QL0): it is reported, never clamped.
        """
        try:
            if self.procedure == "leakage":
                for name, f in self.fits.items():
                    params = params.with_leakage(name, coefficient=f.coefficient, offset=f.offset)
                return params
            if self.procedure == "friction":
                for name, f in self.fits.items():
                    params = params.with_friction(name, a1=f.a1, a2=f.a2, a3=f.a3)
                return params
            if self.procedure == "bulk-modulus":
                return params.with_bulk_modulus(self.fits["bulk_modulus"].bulk_modulus_pa)
        except ParameterError as exc:
            raise ParameterError(
                f"identify {self.procedure}: a fitted value is outside its physical range and is not applied "
                f"({exc}); check the data (steady segments, level grouping) rather than clamp it"
            ) from None
        raise ParameterError(
            f"identify {self.procedure}: gives no parameter of the filter model (apply works for leakage, "
            "friction, bulk-modulus)"
        )


def _axes(ax: Any, figsize: tuple[float, float] = (7, 4)) -> Any:
    if ax is not None:
        return ax
    import matplotlib.pyplot as plt

    _, ax = plt.subplots(figsize=figsize)
    return ax


def _simulate(
    scenarios: Sequence[dict[str, Any]], params: EHAParams, plant: str, rig: Any, seed: int, progress: bool
) -> list[pd.DataFrame]:
    return run_scenarios(scenarios, params, plant, seed=seed, progress=progress, rig=rig)


def _source(
    runs: Sequence[pd.DataFrame] | None, design: Callable[[], Sequence[dict[str, Any]]], params: EHAParams, **sim: Any
) -> list[pd.DataFrame]:
    """The given runs, or the design simulated."""
    if runs is not None:
        out = list(runs)
        if not out:
            raise DataError("no runs given")
        return out
    return _simulate(design(), params, **sim)


def group_runs_by_level(
    runs: Sequence[pd.DataFrame], params: EHAParams, kind: str, level: str | None = None
) -> dict[str, list[pd.DataFrame]]:
    """Group runs by leakage or friction level: ``level`` for all, else by each run's valve column
    (``leak_volts`` / ``friction_volts`` at a named setting) or its ``condition`` column.

    Parameters
    ----------
    runs : sequence of DataFrame
    params : EHAParams
        Its named levels and their valve voltages.
    kind : {'leakage', 'friction'}
    level : str, optional
        The level of every run (logs without valve columns).
    """
    levels = params.leakage if kind == "leakage" else params.friction
    col = "leak_volts" if kind == "leakage" else "friction_volts"
    if level is not None:
        if level not in levels:
            raise DataError(f"level: unknown {kind} level {level!r} (known: {', '.join(levels)})")
        return {level: list(runs)}
    out: dict[str, list[pd.DataFrame]] = {}
    for r in runs:
        if col in r.columns:
            v = float(np.median(r[col].to_numpy()))
            match = [n for n, lv in levels.items() if abs(lv.valve_volts - v) < 1e-6]
            if not match:
                raise DataError(f"{col} = {v:g} V matches no {kind} level; give the level")
        elif "condition" in r.columns:
            c = params.condition(int(np.median(r["condition"].to_numpy())))
            match = [c.leakage.name if kind == "leakage" else c.friction.name]
        else:
            raise DataError(f"run has neither '{col}' nor 'condition' column; give the level")
        out.setdefault(match[0], []).append(r)
    return out


# --------------------------------------------------------------------------- leakage, friction


def _plot_leakage(res: IdentificationResult, ax: Any) -> Any:
    ax = _axes(ax)
    for n, f in res.fits.items():
        d = f.to_pandas().sort_values("delta_p_abs_pa")
        (line,) = ax.plot(d["delta_p_abs_pa"] / 1e6, d["leakage_abs_m3_s"] * 6e4, "o", label=n)
        ax.plot(d["delta_p_abs_pa"] / 1e6, d["fit_m3_s"] * 6e4, "-", color=line.get_color())
    ax.set_xlabel("dP [MPa]")
    ax.set_ylabel("leakage flow [L/min]")
    ax.legend()
    return ax


def _plot_friction(res: IdentificationResult, ax: Any) -> Any:
    ax = _axes(ax)
    area = res.summary["piston_area_m2"]
    for n, f in res.fits.items():
        d = f.points.sort_values("velocity_m_s")
        (line,) = ax.plot(d["velocity_m_s"] * 1e3, d["delta_p_pa"] / 1e6, "o", label=n)
        vv = np.linspace(d["velocity_m_s"].min(), d["velocity_m_s"].max(), 100)
        ax.plot(vv * 1e3, f.force(vv) / area / 1e6, "-", color=line.get_color())
    ax.set_xlabel("velocity [mm/s]")
    ax.set_ylabel("dP [MPa]")
    ax.legend()
    return ax


def _static(
    kind: str,
    params: EHAParams | None,
    runs: Sequence[pd.DataFrame] | None,
    level: str | None,
    trials: int,
    settle_s: float,
    segment_s: float | None,
    sim: dict[str, Any],
) -> IdentificationResult:
    p = default_params() if params is None else params
    levels = p.leakage if kind == "leakage" else p.friction
    design = leakage_scenarios if kind == "leakage" else friction_scenarios
    fit = fit_leakage if kind == "leakage" else fit_friction
    if int(trials) < 1:
        raise DataError(f"trials must be >= 1, got {trials}")
    if runs is not None:
        groups = group_runs_by_level(list(runs), p, kind, level)
    else:
        groups = {
            name: _simulate(design(p, lv.valve_volts) * int(trials), p, **sim)
            for name, lv in levels.items()
            if level is None or name == level
        }
    fits = {}
    used: list[pd.DataFrame] = []
    for name, rs in groups.items():
        pts = pd.concat([steady_windows(r, settle_s=settle_s, segment_s=segment_s) for r in rs], ignore_index=True)
        fits[name] = fit(pts, p.actuator, level=name)
        used += rs
    summary: dict[str, Any] = {"levels": {n: f.to_dict() for n, f in fits.items()}, "settle_s": settle_s}
    if kind == "leakage":
        summary["reference"] = {
            n: {"coefficient_m3_per_s_pa": lv.coefficient, "offset_m3_per_s": lv.offset} for n, lv in p.leakage.items()
        }
    else:
        summary["reference"] = {
            n: {"a1_n_s2_per_m2": f.a1, "a2_n_s_per_m": f.a2, "a3_n": f.a3} for n, f in p.friction.items()
        }
        summary["piston_area_m2"] = p.actuator.piston_area
    return IdentificationResult(
        kind, summary, fits, tuple(used), None, _plot_leakage if kind == "leakage" else _plot_friction
    )


def identify_leakage(
    params: EHAParams | None = None,
    runs: Sequence[pd.DataFrame] | None = None,
    *,
    level: str | None = None,
    trials: int = 1,
    settle_s: float = STATIC_SETTLE_S,
    segment_s: float | None = None,
    plant: str = "rig",
    rig: Any = None,
    seed: int = 0,
    progress: bool = False,
) -> IdentificationResult:
    """Leakage coefficients Lt, QL0 per level (Section 5.2.1, eq. 5-10).

    Design: 94.25 rad/s, friction valve stepped through 0 ... 2.5 V (3 s each) at each named
    leakage setting; fit: least-squares line through the steady points.

    Parameters
    ----------
    params : EHAParams, optional
        The actuator (Dp, A), the levels and their valve voltages (default: thesis).
    runs : sequence of DataFrame, optional
        Logs to fit instead of simulating; grouped by :func:`group_runs_by_level`.
    level : str, optional
        Level of every run (logs without valve columns), or the one level to simulate.
    trials : int
        Simulated repeats per level.
    settle_s : float
        Start of each constant segment left out (:data:`~ehafdd.identify.runs.STATIC_SETTLE_S`).
    segment_s : float, optional
        Constant-setting duration of logs without valve columns.
    plant : {'rig', 'lumped'}
    rig : RigParams, optional
        Rig constants (default: derived from ``params``).
    seed : int
        Sensor-noise seed of the first simulated run (run i uses seed + i).
    progress : bool

    Returns
    -------
    IdentificationResult
        ``fits``: ``{level: LeakageFit}``; ``apply(params)`` sets the fitted Lt, QL0.

    References
    ----------
    Thesis Section 5.2.1, eq. (5-10), Table 5-2.
    """
    return _static(
        "leakage", params, runs, level, trials, settle_s, segment_s,
        dict(plant=plant, rig=rig, seed=seed, progress=progress),
    )  # fmt: skip


def identify_friction(
    params: EHAParams | None = None,
    runs: Sequence[pd.DataFrame] | None = None,
    *,
    level: str | None = None,
    trials: int = 1,
    settle_s: float = STATIC_SETTLE_S,
    segment_s: float | None = None,
    plant: str = "rig",
    rig: Any = None,
    seed: int = 0,
    progress: bool = False,
) -> IdentificationResult:
    """Friction coefficients a1, a2, a3 per level (Section 5.2.2, eq. 5-13).

    Design: one constant-speed run per pump speed 15.58 ... 109 rad/s at each named friction
    setting (normal leakage); fit: linear least squares of A dP on [v|v|, v, sgn v].

    Parameters
    ----------
    params, runs, level, trials, settle_s, segment_s, plant, rig, seed, progress
        As :func:`identify_leakage`.

    Returns
    -------
    IdentificationResult
        ``fits``: ``{level: FrictionFit}``; ``apply(params)`` sets the fitted a1, a2, a3.

    References
    ----------
    Thesis Section 5.2.2, eqs. (5-12), (5-13), Table 5-3.
    """
    return _static(
        "friction", params, runs, level, trials, settle_s, segment_s,
        dict(plant=plant, rig=rig, seed=seed, progress=progress),
    )  # fmt: skip


# --------------------------------------------------------------------------- bulk modulus


def _plot_figure(method: str) -> Callable[[IdentificationResult, Any], Any]:
    def plot(res: IdentificationResult, ax: Any) -> Any:
        fig = getattr(next(iter(res.fits.values())), method)()
        return fig.axes[0]

    return plot


def identify_bulk_modulus(
    params: EHAParams | None = None,
    runs: Sequence[pd.DataFrame] | None = None,
    *,
    condition: int = 1,
    initial_beta: float = 1e8,
    plant: str = "rig",
    rig: Any = None,
    seed: int = 0,
    progress: bool = False,
) -> IdentificationResult:
    """Bulk modulus beta by the augmented-state EKF (Section 5.2.4, eqs. 5-20..5-27).

    Design: 124.6 rad/s, 10 Hz sine for 3 s at ``condition``; the first run is used.

    Parameters
    ----------
    params : EHAParams, optional
    runs : sequence of DataFrame, optional
    condition : int
        Table 6-4 condition (its friction and leakage coefficients enter the model).
    initial_beta : float
        beta_{0|0} [Pa].
    plant, rig, seed, progress
        As :func:`identify_leakage`.

    Returns
    -------
    IdentificationResult
        ``fits['bulk_modulus']``: BulkModulusResult; ``apply(params)`` sets beta.

    References
    ----------
    Thesis Section 5.2.4, eqs. (5-20)..(5-27).
    """
    p = default_params() if params is None else params
    cond = p.condition(condition)
    rs = _source(runs, lambda: bulk_modulus_scenarios(p, condition), p, plant=plant, rig=rig, seed=seed,
                 progress=progress)  # fmt: skip
    res = estimate_bulk_modulus(rs[0], cond, p.actuator, initial_beta=initial_beta)
    summary = {**res.to_dict(), "initial_beta_pa": float(initial_beta)}
    return IdentificationResult("bulk-modulus", summary, {"bulk_modulus": res}, tuple(rs[:1]), condition,
                                _plot_figure("plot"))  # fmt: skip


# --------------------------------------------------------------------------- dead-zone, steady gain


def _plot_dead_zone(res: IdentificationResult, ax: Any) -> Any:
    ax = _axes(ax)
    r = res.runs[0]
    ax.plot(r["omega_cmd"] / RAD_S_PER_VOLT, velocity_of(r, 0.02) * 1e3, lw=0.6)
    ax.set_xlabel("input [V]")
    ax.set_ylabel("velocity [mm/s]")
    ax.set_title(f"dead-zone, condition {res.condition}: {res.summary['dead_zone_v']:.3f} V")
    return ax


def identify_dead_zone(
    params: EHAParams | None = None,
    runs: Sequence[pd.DataFrame] | None = None,
    *,
    condition: int = 1,
    n_runs: int = 10,
    velocity_tol_m_s: float = 5e-4,
    plant: str = "rig",
    rig: Any = None,
    seed: int = 0,
    progress: bool = False,
) -> IdentificationResult:
    """Dead-zone width (Table 5-4 procedure): 0.5 Hz, 124.6 rad/s sine, ``n_runs`` repeats.

    Parameters
    ----------
    params, runs, plant, rig, seed, progress
        As :func:`identify_leakage`.
    condition : int
    n_runs : int
        Simulated repeats (10 in the thesis).
    velocity_tol_m_s : float
        ``|v|`` below this counts as stopped.

    Returns
    -------
    IdentificationResult
        ``fits['dead_zone']``: DeadZoneResult.

    References
    ----------
    Thesis Section 5.3.2.1, Table 5-4.
    """
    p = default_params() if params is None else params
    p.condition(condition)
    rs = _source(runs, lambda: dead_zone_scenarios(p, condition) * int(n_runs), p, plant=plant, rig=rig,
                 seed=seed, progress=progress)  # fmt: skip
    dz = dead_zone(rs, velocity_tol_m_s=velocity_tol_m_s)
    return IdentificationResult("dead-zone", dz.to_dict(), {"dead_zone": dz}, tuple(rs), condition, _plot_dead_zone)


def _plot_gain(res: IdentificationResult, ax: Any) -> Any:
    ax = _axes(ax)
    sg = res.fits["steady_gain"]
    d = sg.points
    ax.plot(d["volts"], d["velocity_m_s"] * 1e3, "o")
    lo_v, hi_v = sg.linear_region_v
    vv = np.linspace(lo_v, hi_v, 50)
    ax.plot(vv, sg.gain_m_s_per_v * (vv - sg.offset_v) * 1e3, "-")
    ax.set_xlabel("input [V]")
    ax.set_ylabel("steady velocity [mm/s]")
    return ax


def identify_steady_gain(
    params: EHAParams | None = None,
    runs: Sequence[pd.DataFrame] | None = None,
    *,
    condition: int = 1,
    settle_s: float = GAIN_SETTLE_S,
    plant: str = "rig",
    rig: Any = None,
    seed: int = 0,
    progress: bool = False,
) -> IdentificationResult:
    """Steady-state gain, offset and linear region (Tables 5-5, 5-6): constant inputs 0.5 ... 9 V.

    Parameters
    ----------
    params, runs, plant, rig, seed, progress
        As :func:`identify_leakage`.
    condition : int
    settle_s : float
        Start of each constant run left out (:data:`~ehafdd.identify.runs.GAIN_SETTLE_S`).

    Returns
    -------
    IdentificationResult
        ``fits['steady_gain']``: SteadyGainResult.

    References
    ----------
    Thesis Section 5.3.2.2, Tables 5-5 and 5-6.
    """
    p = default_params() if params is None else params
    p.condition(condition)
    rs = _source(runs, lambda: steady_gain_scenarios(p, condition), p, plant=plant, rig=rig, seed=seed,
                 progress=progress)  # fmt: skip
    sg = steady_gain(pd.concat([steady_windows(r, settle_s=settle_s) for r in rs], ignore_index=True))
    return IdentificationResult("steady-gain", sg.to_dict(), {"steady_gain": sg}, tuple(rs), condition, _plot_gain)


# --------------------------------------------------------------------------- frequency domain


def _plot_etfe(res: IdentificationResult, ax: Any) -> Any:
    return res.fits["frequency_response"].plot(_axes(ax), f_max_hz=200)


def identify_frequency_response(
    params: EHAParams | None = None,
    runs: Sequence[pd.DataFrame] | None = None,
    *,
    condition: int = 1,
    label: str | None = None,
    plant: str = "rig",
    rig: Any = None,
    seed: int = 0,
    progress: bool = False,
) -> IdentificationResult:
    """ETFE (Hamming window) and -3 dB bandwidth (Table 5-8) of a 0.1 ... 60 Hz chirp.

    Parameters
    ----------
    params, runs, plant, rig, seed, progress
        As :func:`identify_leakage`.
    condition : int
    label : str, optional
        Legend label (default ``condition N``).

    Returns
    -------
    IdentificationResult
        ``fits['frequency_response']``: FrequencyResponse.

    References
    ----------
    Thesis Section 5.3.2.3, Tables 5-7 and 5-8.
    """
    p = default_params() if params is None else params
    p.condition(condition)
    rs = _source(runs, lambda: chirp_scenarios(p, condition), p, plant=plant, rig=rig, seed=seed, progress=progress)
    fr = frequency_response(rs[0], label=f"condition {condition}" if label is None else label)
    summary = {"bandwidth_hz": fr.bandwidth_hz(), "gain_m_s_per_v": fr.low_frequency_gain()}
    return IdentificationResult("frequency-response", summary, {"frequency_response": fr}, tuple(rs[:1]), condition,
                                _plot_etfe)  # fmt: skip


def identify_linearity(
    params: EHAParams | None = None,
    runs: Sequence[pd.DataFrame] | None = None,
    *,
    condition: int = 1,
    test: str = "mean",
    labels: Sequence[str] | None = None,
    plant: str = "rig",
    rig: Any = None,
    seed: int = 0,
    progress: bool = False,
) -> IdentificationResult:
    """Input mean / amplitude linearity test (Section 5.3.2.4): chirps to 3x the Table 5-8 bandwidth
    at means 2 ... 8 V (amplitude 1 V) or amplitudes 1 ... 3.5 V (at the Table 5-9 operating point).

    Parameters
    ----------
    params, runs, plant, rig, seed, progress
        As :func:`identify_leakage`.
    condition : int
    test : {'mean', 'amplitude'}
    labels : sequence of str, optional
        One label per given run (default: ``run 1``, ...).

    Returns
    -------
    IdentificationResult
        ``fits['linearity']``: LinearityResult.

    References
    ----------
    Thesis Section 5.3.2.4, Figures 5-8 and 5-9.
    """
    p = default_params() if params is None else params
    p.condition(condition)
    if test not in ("mean", "amplitude"):
        raise DataError(f"test: must be 'mean' or 'amplitude', got {test!r}")
    f1 = 3.0 * TABLE_5_8_BANDWIDTH_HZ[condition]
    if test == "mean":
        sets = [(f"mean {m:g} V", m, 1.0) for m in (2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0)]
    else:
        op = TABLE_5_9_OPERATING_POINT_V[condition]
        sets = [(f"amplitude {a:g} V", op, a) for a in (1.0, 1.5, 2.0, 2.5, 3.0, 3.5)]
    if runs is not None:
        rs = list(runs)
        names = list(labels) if labels is not None else [f"run {i + 1}" for i in range(len(rs))]
    else:
        rs = _simulate([chirp_scenarios(p, condition, m, a, f1_hz=f1)[0] for _, m, a in sets], p, plant, rig, seed,
                       progress)  # fmt: skip
        names = [s[0] for s in sets]
    lin = linearity(list(zip(names, rs, strict=True)))
    summary = {"test": test, **lin.to_dict()}
    return IdentificationResult("linearity", summary, {"linearity": lin}, tuple(rs), condition, _plot_figure("plot"))


# --------------------------------------------------------------------------- parametric


def identify_order(
    params: EHAParams | None = None,
    runs: Sequence[pd.DataFrame] | None = None,
    *,
    condition: int = 1,
    plant: str = "rig",
    rig: Any = None,
    seed: int = 0,
    progress: bool = False,
) -> IdentificationResult:
    """Model order (Section 5.3.2.5): Hankel singular values of a step response and ARX losses 1..10.

    ``runs``: a step run (step at half time, amplitude of the Table 5-11 PRBS) and a PRBS run.

    Parameters
    ----------
    params, runs, plant, rig, seed, progress
        As :func:`identify_leakage`.
    condition : int

    Returns
    -------
    IdentificationResult
        ``fits['order']``: OrderTest.

    References
    ----------
    Thesis Section 5.3.2.5.
    """
    p = default_params() if params is None else params
    p.condition(condition)
    amp, _mean, _fmax = PRBS_DESIGN[condition]
    op = TABLE_5_9_OPERATING_POINT_V[condition]
    if runs is not None:
        if len(runs) != 2:
            raise DataError("order: give two runs, a step run (step at half time) and a PRBS run")
        step_run, prbs_run = runs
    else:
        sim = dict(plant=plant, rig=rig, seed=seed, progress=progress)
        step_run = _simulate(step_scenarios(p, condition, op - amp / 2, op + amp / 2), p, **sim)[0]
        prbs_run = _simulate(prbs_scenarios(p, condition), p, **sim)[0]
    t_step = 0.5 * float(step_run["t"].iloc[-1])
    h = impulse_from_step(step_run, amp, t_step=t_step, duration_s=0.45)
    # no low-pass: the ARX loss needs the measurement noise to plateau (see order_test)
    ot = order_test(preprocess(prbs_run, cutoff_hz=None), h)
    return IdentificationResult("order", ot.to_dict(), {"order": ot}, (step_run, prbs_run), condition,
                                _plot_figure("plot"))  # fmt: skip


def _plot_prbs(res: IdentificationResult, ax: Any) -> Any:
    ax = _axes(ax, (7, 3))
    d = res.fits["prbs"]
    u = d.volts(1e-4)
    ax.plot(np.arange(u.size) * 1e-4, u, lw=0.6)
    ax.set_xlim(0, min(2.0, d.period_s))
    ax.set_xlabel("t [s]")
    ax.set_ylabel("input [V]")
    return ax


def identify_prbs(condition: int = 1, *, validation: bool = False, n_bits: int = 10) -> IdentificationResult:
    """PRBS input design (Section 5.3.3, Tables 5-11 identification / 5-14 validation).

    Parameters
    ----------
    condition : int
    validation : bool
        Table 5-14 instead of Table 5-11.
    n_bits : int
        LFSR length.

    Returns
    -------
    IdentificationResult
        ``fits['prbs']``: PrbsDesign.

    References
    ----------
    Thesis Section 5.3.3, Tables 5-11 and 5-14.
    """
    d = prbs_design(condition, validation=validation, n_bits=n_bits)
    return IdentificationResult("prbs", {"validation": validation, **d.to_dict()}, {"prbs": d}, (), condition,
                                _plot_prbs)  # fmt: skip


def _plot_oe(res: IdentificationResult, ax: Any) -> Any:
    ax = _axes(ax, (8, 4))
    v = res.fits["validation"]
    t = v["t"].to_numpy()
    ax.plot(t, v["velocity_m_s"] * 1e3, lw=0.7, label="measured (mean removed)")
    ax.plot(t, v["model_velocity_m_s"] * 1e3, lw=0.7, label="OE model")
    ax.set_xlim(0, min(5.0, t[-1]))
    ax.set_xlabel("t [s]")
    ax.set_ylabel("velocity [mm/s]")
    ax.legend()
    return ax


def identify_oe(
    params: EHAParams | None = None,
    runs: Sequence[pd.DataFrame] | None = None,
    *,
    condition: int = 1,
    nb: int = 1,
    nf: int = 3,
    nk: int = 0,
    plant: str = "rig",
    rig: Any = None,
    seed: int = 0,
    progress: bool = False,
) -> IdentificationResult:
    """Output-error model on the Table 5-11 PRBS, its validation RMSE on the Table 5-14 PRBS
    (Table 5-15) and the physical-model RMSE on the Section 5.4.1 steps (Table 5-13).

    ``runs``: identification PRBS, validation PRBS and optionally a random-steps run.
    Simulated: the validation run uses sensor-noise seed ``seed + 1`` (independent of the
    identification run), the steps run ``seed``.

    Parameters
    ----------
    params, runs, plant, rig, seed, progress
        As :func:`identify_leakage`.
    condition : int
    nb, nf, nk : int
        OE orders and delay (third order, Table 5-12 structure, by default).

    Returns
    -------
    IdentificationResult
        ``fits['oe']``: OEModel.

    References
    ----------
    Thesis Sections 5.3.3 and 5.4, Tables 5-12, 5-13 and 5-15.
    """
    p = default_params() if params is None else params
    cond = p.condition(condition)
    if runs is not None:
        if len(runs) not in (2, 3):
            raise DataError(
                "oe: give an identification PRBS run, a validation PRBS run and optionally a random-steps run"
            )
        ident, val = runs[0], runs[1]
        steps = runs[2] if len(runs) == 3 else None
    else:
        sim = dict(plant=plant, rig=rig, progress=progress)
        ident = _simulate(prbs_scenarios(p, condition), p, seed=seed, **sim)[0]
        val = _simulate(prbs_scenarios(p, condition, validation=True, seed=5), p, seed=seed + 1, **sim)[0]
        steps = _simulate(validation_steps_scenarios(p, condition, seed=seed), p, seed=seed, **sim)[0]
    d_id = preprocess(ident, cutoff_hz=1.1 * PRBS_DESIGN[condition][2])
    model = fit_oe(d_id.u, d_id.y, nb, nf, nk, d_id.dt)
    d_val = preprocess(val, cutoff_hz=1.1 * VALIDATION_DESIGN[condition][2])
    y_sim = model.simulate(d_val.u)
    summary: dict[str, Any] = {"model": model.to_dict(), "validation_rmse_m_s": rmse(d_val.y, y_sim)}
    if steps is not None:
        summary["physical_model_rmse_m_s"] = physical_model_rmse(steps, cond, p.actuator)[0]
    used = (ident, val) if steps is None else (ident, val, steps)
    validation = pd.DataFrame(
        {"t": np.arange(d_val.y.size) * d_val.dt, "velocity_m_s": d_val.y, "model_velocity_m_s": y_sim}
    )
    return IdentificationResult("oe", summary, {"oe": model, "validation": validation}, used, condition, _plot_oe)


#: procedure name -> library function (the ``ehafdd identify`` sub-commands)
PROCEDURES: dict[str, Callable[..., IdentificationResult]] = {
    "leakage": identify_leakage,
    "friction": identify_friction,
    "bulk-modulus": identify_bulk_modulus,
    "dead-zone": identify_dead_zone,
    "steady-gain": identify_steady_gain,
    "frequency-response": identify_frequency_response,
    "linearity": identify_linearity,
    "order": identify_order,
    "prbs": identify_prbs,
    "oe": identify_oe,
}


def identify(procedure: str, *args: Any, **kwargs: Any) -> IdentificationResult:
    """Run a procedure by name (:data:`PROCEDURES`).

    Parameters
    ----------
    procedure : str
    *args, **kwargs
        Passed to the procedure's function.
    """
    if procedure not in PROCEDURES:
        from ..params import suggest

        raise DataError(f"unknown procedure {procedure!r}{suggest(procedure, list(PROCEDURES))}")
    return PROCEDURES[procedure](*args, **kwargs)


def save_params(params: EHAParams, path: str | Path) -> Path:
    """Write ``params`` as a parameter TOML atomically (read back equal by :func:`~ehafdd.params.load_params`).

    The file is written through the package's one atomic writer (:mod:`ehafdd._atomic`):
    a reader never sees a partial file and a crash leaves the old file in place.

    Parameters
    ----------
    params : EHAParams
    path : str or Path

    Returns
    -------
    Path
    """
    from ..params import params_to_toml

    out = Path(path)
    atomic_write_text(out, params_to_toml(params))
    return out


def save_figure(ax: Any, path: str | Path) -> None:
    """Save the figure of ``ax`` as PNG atomically (through :mod:`ehafdd._atomic`).

    Parameters
    ----------
    ax : matplotlib Axes
    path : str or Path
    """
    fig = ax.figure
    fig.tight_layout()
    _save_figure(fig, path, dpi=110, format="png")
