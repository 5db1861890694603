"""Run a scenario on the rig simulator (or on the lumped filter model) with the sensor model."""

from __future__ import annotations

import contextlib
import dataclasses
import math
import os
from collections.abc import Iterable, Iterator, Mapping
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any, Literal

import numpy as np
from numpy.typing import NDArray

from ..errors import ParameterError, ScenarioError
from ..params import EHAParams, default_params, unpack_mode
from ..scenarios import Scenario, load_scenario, scenario_from_dict
from ._kernel import N_DIST, N_OUT, N_STATE, integrate
from .rig import RigParams, check_rig_matches, rig_from_params, rig_params_from_dict
from .sensors import SensorParams, SensorStream

__all__ = [
    "SimulationResult",
    "simulate",
    "iter_simulate",
    "write_run",
    "concat_results",
    "check_scenario_ranges",
    "COLUMNS",
    "TRUE_COLUMNS",
    "UNITS",
]

#: the canonical run columns (contract of :func:`ehafdd.plant.simulate`), in order
COLUMNS = (
    "t", "omega_cmd", "position_m", "p_a_pa", "p_b_pa", "delta_p_pa", "velocity_m_s", "acceleration_m_s2",
    "leak_volts", "friction_volts", "condition",
)  # fmt: skip
#: extra true-state columns
TRUE_COLUMNS = (
    "position_true_m", "p_a_true_pa", "p_b_true_pa", "delta_p_true_pa", "omega_motor_rad_s",
    "leak_flow_m3_s", "relief_flow_m3_s", "friction_force_n", "end_stop",
)  # fmt: skip
UNITS = {
    "t": "s", "omega_cmd": "rad/s", "position_m": "m", "p_a_pa": "Pa", "p_b_pa": "Pa", "delta_p_pa": "Pa",
    "velocity_m_s": "m/s", "acceleration_m_s2": "m/s^2", "leak_volts": "V", "friction_volts": "V",
    "condition": "1", "position_true_m": "m", "p_a_true_pa": "Pa", "p_b_true_pa": "Pa",
    "delta_p_true_pa": "Pa", "omega_motor_rad_s": "rad/s", "leak_flow_m3_s": "m^3/s",
    "relief_flow_m3_s": "m^3/s", "friction_force_n": "N", "end_stop": "1",
}  # fmt: skip
DESCRIPTIONS = {
    "t": "time", "omega_cmd": "pump-speed command", "position_m": "measured position (encoder)",
    "p_a_pa": "measured pressure, port a", "p_b_pa": "measured pressure, port b",
    "delta_p_pa": "measured differential pressure p_a - p_b", "velocity_m_s": "true piston velocity",
    "acceleration_m_s2": "true piston acceleration", "leak_volts": "leakage valve command (10 V closed)",
    "friction_volts": "friction valve command (0 V open)",
    "condition": "Table 6-4 condition where both valves sit at a Table 4-3 setting, else 0",
    "end_stop": "piston at an end stop (rig)",
    "true_sensor_fault": "sensor with an injected fault (\"\" for none)",
}  # fmt: skip


@dataclass(frozen=True)
class SimulationResult:
    """A simulated run sampled at ``sample_rate_hz`` (arrays of shape (T,)).

    Attributes
    ----------
    t, omega_cmd, position_m, p_a_pa, p_b_pa, delta_p_pa : ndarray
        Time [s], command [rad/s] and the measured channels (noisy, quantised).
    velocity_m_s, acceleration_m_s2 : ndarray
        True piston velocity and acceleration.
    leak_volts, friction_volts : ndarray
        Valve commands [V].
    condition : ndarray of int
        Table 6-4 number where the valves sit at a named setting, else 0.
    position_true_m, p_a_true_pa, p_b_true_pa, delta_p_true_pa, omega_motor_rad_s : ndarray
        True states.
    leak_flow_m3_s, relief_flow_m3_s, friction_force_n : ndarray
        Rig: needle-valve and relief flows (a -> b) and total friction force.  Lumped plant:
        the model's whole leakage Lt dP + sgn(dP) QL0 (eq. 5-10), zero relief flow, and
        the eq. (6-2) friction.
    end_stop : ndarray of bool
        True while the piston is at an end stop (rig with a stroke; always False otherwise).
    scenario : str
    plant : str
    seed : int
    sample_rate_hz : float
    rig : RigParams or None
    sensors : SensorParams
    true_sensor_fault : ndarray of str, optional
        Name of the sensor with an injected fault per sample ("" for none); set when the
        scenario has ``[[sensor_fault]]`` tables (:mod:`ehafdd.plant.faults`), else None.
    """

    t: NDArray[np.float64]
    omega_cmd: NDArray[np.float64]
    position_m: NDArray[np.float64]
    p_a_pa: NDArray[np.float64]
    p_b_pa: NDArray[np.float64]
    delta_p_pa: NDArray[np.float64]
    velocity_m_s: NDArray[np.float64]
    acceleration_m_s2: NDArray[np.float64]
    leak_volts: NDArray[np.float64]
    friction_volts: NDArray[np.float64]
    condition: NDArray[np.int64]
    position_true_m: NDArray[np.float64]
    p_a_true_pa: NDArray[np.float64]
    p_b_true_pa: NDArray[np.float64]
    delta_p_true_pa: NDArray[np.float64]
    omega_motor_rad_s: NDArray[np.float64]
    leak_flow_m3_s: NDArray[np.float64]
    relief_flow_m3_s: NDArray[np.float64]
    friction_force_n: NDArray[np.float64]
    end_stop: NDArray[np.bool_]
    scenario: str = ""
    plant: str = "rig"
    seed: int = 0
    sample_rate_hz: float = 1e4
    rig: RigParams | None = None
    sensors: SensorParams = field(default_factory=SensorParams)
    true_sensor_fault: NDArray[np.str_] | None = None

    @property
    def n_samples(self) -> int:
        """Number of samples."""
        return int(self.t.shape[0])

    def to_pandas(self, true_state: bool = True) -> Any:
        """The run as a DataFrame: :data:`COLUMNS` (and :data:`TRUE_COLUMNS` when ``true_state``),
        plus ``true_sensor_fault`` when the scenario injects sensor faults."""
        import pandas as pd

        cols = COLUMNS + (TRUE_COLUMNS if true_state else ())
        df = pd.DataFrame({c: getattr(self, c) for c in cols})
        df.attrs["units"] = {c: UNITS[c] for c in cols}
        if self.true_sensor_fault is not None:
            df["true_sensor_fault"] = self.true_sensor_fault.astype(object)
            df.attrs["units"]["true_sensor_fault"] = "1"
        df.attrs["scenario"] = self.scenario
        df.attrs["plant"] = self.plant
        df.attrs["seed"] = self.seed
        return df

    def metadata(self) -> dict[str, str]:
        """Run metadata as strings (written into Parquet schema metadata)."""
        import json

        meta = {
            "ehafdd.units": json.dumps(UNITS),
            "ehafdd.descriptions": json.dumps(DESCRIPTIONS),
            "ehafdd.scenario": self.scenario,
            "ehafdd.plant": self.plant,
            "ehafdd.seed": str(self.seed),
            "ehafdd.sample_rate_hz": repr(self.sample_rate_hz),
            "ehafdd.sensors": json.dumps({f.name: getattr(self.sensors, f.name) for f in fields(self.sensors)}),
        }
        if self.rig is not None:
            meta["ehafdd.rig"] = json.dumps(self.rig.to_dict())
        return meta

    def plot(self, path: str | None = None, title: str | None = None) -> Any:
        """Position, velocity, differential pressure and valve voltages vs time.

        Returns the matplotlib Figure (saved as PNG to ``path`` when given).
        """
        import matplotlib

        if path is not None:
            matplotlib.use("Agg", force=False)
        import matplotlib.pyplot as plt

        fig, ax = plt.subplots(4, 1, sharex=True, figsize=(10, 9), constrained_layout=True)
        t = self.t
        step = max(1, self.n_samples // 20000)
        sl = slice(None, None, step)
        ax[0].plot(t[sl], self.position_m[sl] * 1e3, lw=0.8, label="measured")
        ax[0].plot(t[sl], self.position_true_m[sl] * 1e3, lw=0.8, ls="--", label="true")
        ax[0].set_ylabel("position [mm]")
        ax[0].legend(loc="upper right", fontsize=8)
        ax[1].plot(t[sl], self.velocity_m_s[sl] * 1e3, lw=0.8, label="velocity (left axis)")
        ax1b = ax[1].twinx()
        ax1b.plot(t[sl], self.omega_cmd[sl], lw=0.6, color="0.6", label="command speed (right axis)")
        ax1b.set_ylabel("omega_cmd [rad/s]", color="0.4")
        ax[1].set_ylabel("velocity [mm/s]")
        h0, l0 = ax[1].get_legend_handles_labels()
        h1, l1 = ax1b.get_legend_handles_labels()
        ax1b.legend(h0 + h1, l0 + l1, loc="upper right", fontsize=8)
        ax[2].plot(t[sl], self.delta_p_pa[sl] / 1e6, lw=0.5, alpha=0.7, label="measured")
        ax[2].plot(t[sl], self.delta_p_true_pa[sl] / 1e6, lw=0.9, label="true")
        ax[2].set_ylabel("delta p [MPa]")
        ax[2].legend(loc="upper right", fontsize=8)
        ax[3].plot(t[sl], self.leak_volts[sl], label="leakage valve")
        ax[3].plot(t[sl], self.friction_volts[sl], label="friction valve")
        ax3b = ax[3].twinx()
        ax3b.step(t[sl], self.condition[sl], where="post", color="k", lw=0.8, alpha=0.5)
        ax3b.set_ylabel("condition")
        ax3b.set_ylim(-0.5, 9.5)
        ax[3].set_ylabel("valve [V]")
        ax[3].set_xlabel("t [s]")
        ax[3].legend(loc="center right", fontsize=8)
        fig.suptitle(title or f"{self.scenario} ({self.plant} plant, seed {self.seed})")
        if path is not None:
            from .._atomic import save_figure

            save_figure(fig, path, dpi=120)
            plt.close(fig)
        return fig


def _as_scenario(scenario: Any, params: EHAParams | None) -> Scenario:
    if isinstance(scenario, Mapping):
        return scenario_from_dict(scenario, params=params)
    if isinstance(scenario, Scenario):
        return scenario
    return load_scenario(scenario, params=params)


def _resolve_rig(scenario: Scenario, rig: RigParams | None, params: EHAParams | None) -> RigParams:
    """The rig of a run: derived from ``params`` (one actuator description), or the given one after
    checking that it describes the same actuator; the scenario's ``[rig]`` table applies last."""
    if rig is None:
        base = rig_from_params(params)
    else:
        if params is not None:
            check_rig_matches(rig, params)
        base = rig
    if scenario.rig:
        base = rig_params_from_dict(scenario.rig, source=scenario.source, base=base)
    return base


#: Longest scenario accepted [s] (a day); a longer one is a typing error, and would not fit a disk.
MAX_DURATION_S = 86_400.0
#: Samples per chunk of the streaming simulation (memory ~ 350 B per sample of a chunk).
CHUNK_SAMPLES = 100_000
_INTEGRATE_CHUNK = 10_000  # samples per call of the rig integrator (progress granularity)


def check_scenario_ranges(sc: Scenario, params: EHAParams | None = None) -> None:
    """Refuse a scenario whose run no working rig could produce, before simulating it.

    Checked: the sample rate (at most :data:`~ehafdd.channels.MAX_SAMPLE_RATE_HZ`), the
    duration (at most :data:`MAX_DURATION_S`) and the speed command of every sample (the
    channel rule of :mod:`ehafdd.channels`: within the motor's range), evaluated chunk by
    chunk in bounded memory.

    Parameters
    ----------
    sc : Scenario
    params : EHAParams, optional

    Raises
    ------
    ScenarioError
    """
    from ..channels import MAX_SAMPLE_RATE_HZ, ChannelLimits, first_violation

    fs = sc.sample_rate_hz
    if not (math.isfinite(fs) and 0 < fs <= MAX_SAMPLE_RATE_HZ):
        raise ScenarioError(f"{sc.source}: scenario.sample_rate_hz: {fs:g} Hz is outside 0..{MAX_SAMPLE_RATE_HZ:g} Hz")
    if not (math.isfinite(sc.duration_s) and sc.duration_s <= MAX_DURATION_S):
        raise ScenarioError(
            f"{sc.source}: total duration {sc.duration_s:g} s is longer than the {MAX_DURATION_S:g} s limit"
        )
    lim = ChannelLimits()
    n = sc.n_samples
    for lo in range(0, n, 10 * CHUNK_SAMPLES):
        om = sc.omega_cmd(lo, lo + 10 * CHUNK_SAMPLES)
        hit = first_violation("omega_cmd", om, lim, 1.0)
        if hit is not None:
            k, what = hit
            raise ScenarioError(f"{sc.source}: input: speed command {what} at t = {(lo + k) / fs:.6g} s")


def iter_simulate(
    scenario: Scenario | str | Mapping[str, Any],
    plant: Literal["rig", "lumped"] = "rig",
    seed: int = 0,
    params: EHAParams | None = None,
    progress: bool = False,
    *,
    rig: RigParams | None = None,
    sensors: SensorParams | None = None,
    noise: bool = True,
    n_substeps: int = 2,
    initial_position_m: float = 0.0,
    chunk_samples: int = CHUNK_SAMPLES,
) -> Iterator[SimulationResult]:
    """Simulate a scenario chunk by chunk, in memory bounded by ``chunk_samples``.

    The concatenation of the chunks is exactly :func:`simulate` of the same arguments
    (the integrator state, the sensor-noise streams and the dropouts are carried from
    chunk to chunk).

    Parameters
    ----------
    scenario : Scenario, str, Path or mapping
        As in :func:`simulate`.
    plant : {'rig', 'lumped'}
        As in :func:`simulate`.
    seed : int
        Sensor-noise seed.
    params : EHAParams, optional
        As in :func:`simulate`.
    progress : bool
        Show a tqdm progress bar on stderr.
    rig : RigParams, optional
        As in :func:`simulate`.
    sensors : SensorParams, optional
        Sensor model.
    noise : bool
        False gives ideal sensors.
    n_substeps : int
        ROS2 steps per sample.
    initial_position_m : float
        Initial piston position relative to mid-stroke [m].
    chunk_samples : int
        Samples per yielded chunk (the last may be shorter).

    Yields
    ------
    SimulationResult
        One chunk each (``t`` continues across chunks).
    """
    sc = _as_scenario(scenario, params)
    pars = default_params() if params is None else params
    if plant not in ("rig", "lumped"):
        raise ParameterError(f"plant must be 'rig' or 'lumped', got {plant!r}")
    if int(n_substeps) < 1:
        raise ParameterError(f"n_substeps must be >= 1, got {n_substeps}")
    if int(chunk_samples) < 1:
        raise ParameterError(f"chunk_samples must be >= 1, got {chunk_samples}")
    check_scenario_ranges(sc, pars)
    sens = (SensorParams() if sensors is None else sensors) if noise else SensorParams.ideal()
    n = sc.n_samples
    dt = 1.0 / sc.sample_rate_hz
    rigp = _resolve_rig(sc, rig, params)
    stream = SensorStream(sens, seed, n)
    injector = None
    if sc.sensor_faults:
        from .faults import SensorFaultInjector

        injector = SensorFaultInjector(sc.sensor_faults, sens, seed, dt)
    if plant == "lumped":
        _check_lumped_segments(sc, pars)
        if sc.disturbances:
            raise ScenarioError(
                f"{sc.source or sc.name}: disturbance: the lumped plant has no disturbance inputs; use plant='rig'"
            )
    no_dist = np.empty((0, N_DIST))
    y = np.zeros(N_STATE)
    y[0] = float(initial_position_m)
    y[2] = y[3] = rigp.accumulator_pressure
    pvec = rigp.vector()
    x0 = np.array([float(initial_position_m), 0.0, 0.0, 0.0])
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=n, unit="sample", unit_scale=True, desc="simulate", leave=False)
    try:
        for lo in range(0, n, int(chunk_samples)):
            hi = min(n, lo + int(chunk_samples))
            t = sc.time(lo, hi)
            omega = sc.omega_cmd(lo, hi)
            leak, fric = sc.valve_volts(lo, hi)
            cond = sc.condition_labels(pars, start=lo, stop=hi)
            if plant == "rig":
                out = np.empty((hi - lo, N_OUT))
                dist = no_dist
                if sc.disturbances:
                    from ..scenarios.disturbances import disturbance_rows

                    dist = disturbance_rows(sc.disturbances, t)
                for a in range(0, hi - lo, _INTEGRATE_CHUNK):
                    b = min(hi - lo, a + _INTEGRATE_CHUNK)
                    da = dist[a:b] if dist.shape[0] else no_dist
                    integrate(y, omega[a:b], leak[a:b], fric[a:b], pvec, dt, int(n_substeps), out[a:b], da)
                    if bar is not None:
                        bar.update(b - a)
                if not np.all(np.isfinite(out)):
                    bad = lo + int(np.argmax(~np.isfinite(out).all(axis=1)))
                    raise ParameterError(f"rig simulation diverged at sample {bad}; check the [rig] constants")
                x, v, acc, pa, pb, wm, ql, qr, ff = (out[:, i].copy() for i in range(9))
                stop = out[:, 9] > 0.5
                dp = pa - pb
                rig_used: RigParams | None = rigp
            else:
                nxt = sc.omega_cmd(hi, hi + 1) if hi < n else omega[:0]
                ncond = sc.condition_labels(pars, start=hi, stop=hi + 1) if hi < n else cond[:0]
                x, v, acc, pa, pb, dp, wm, ql, qr, ff, x0 = _run_lumped(
                    np.concatenate([omega, nxt]), np.concatenate([cond, ncond]), pars, rigp, x0, hi - lo
                )
                stop = np.zeros(x.shape, dtype=bool)
                rig_used = None
                if bar is not None:
                    bar.update(hi - lo)
            xm, pam, pbm = stream.apply(t, x, pa, pb)
            dpm, fault_label = pam - pbm, None
            if injector is not None:
                xm, pam, pbm, dpm, fault_label = injector.apply(t, xm, pam, pbm)
            yield SimulationResult(
                t=t, omega_cmd=omega, position_m=xm, p_a_pa=pam, p_b_pa=pbm, delta_p_pa=dpm,
                velocity_m_s=v, acceleration_m_s2=acc, leak_volts=leak, friction_volts=fric, condition=cond,
                position_true_m=x, p_a_true_pa=pa, p_b_true_pa=pb, delta_p_true_pa=dp, omega_motor_rad_s=wm,
                leak_flow_m3_s=ql, relief_flow_m3_s=qr, friction_force_n=ff, end_stop=stop,
                scenario=sc.name, plant=plant, seed=int(seed), sample_rate_hz=sc.sample_rate_hz, rig=rig_used,
                sensors=sens, true_sensor_fault=fault_label,
            )  # fmt: skip
    finally:
        if bar is not None:
            bar.close()


def simulate(
    scenario: Scenario | str | Mapping[str, Any],
    plant: Literal["rig", "lumped"] = "rig",
    seed: int = 0,
    params: EHAParams | None = None,
    progress: bool = False,
    *,
    rig: RigParams | None = None,
    sensors: SensorParams | None = None,
    noise: bool = True,
    n_substeps: int = 2,
    initial_position_m: float = 0.0,
) -> SimulationResult:
    """Simulate a scenario and return the sampled run.

    Parameters
    ----------
    scenario : Scenario, str, Path or mapping
        A scenario, a name/path for :func:`ehafdd.scenarios.load_scenario`, or a mapping in
        the scenario TOML layout (:func:`ehafdd.scenarios.scenario_from_dict`).
    plant : {'rig', 'lumped'}
        ``rig``: the high-fidelity continuous-time simulator (:mod:`ehafdd.plant.rig`),
        integrated by ROS2 with ``n_substeps`` steps per sample.  ``lumped``: the filter
        model eq. (6-4) itself (:func:`ehafdd.model.simulate_lumped`, default implicit
        scheme) with the coefficients of each segment's condition (oracle tests); every
        segment must sit at a named Table 4-3 setting.  Both go through the same sensor model.
    seed : int
        Seed of the sensor noise (the input profile has its own seed in the scenario).
    params : EHAParams, optional
        The actuator and its conditions (default: thesis values): the lumped plant's
        constants and coefficients, the condition labels, and -- through
        :func:`ehafdd.plant.rig_from_params` -- the rig's geometry and ``[rig]`` constants.
    progress : bool
        Show a tqdm progress bar on stderr.
    rig : RigParams, optional
        Rig constants (default: ``rig_from_params(params)``).  Given together with ``params``,
        its geometry must equal ``params.actuator``'s, else :class:`ParameterError`.  A
        scenario's ``[rig]`` table overrides fields.
    sensors : SensorParams, optional
        Sensor model (default: calibrated noise, no bias/drift/dropouts/outliers).
    noise : bool
        False gives ideal sensors (readings equal the true states).
    n_substeps : int
        ROS2 steps per 1e-4 s sample.
    initial_position_m : float
        Initial piston position relative to mid-stroke [m].

    Returns
    -------
    SimulationResult

    See Also
    --------
    iter_simulate : the same run chunk by chunk (bounded memory); :func:`write_run` streams it to a file.

    Examples
    --------
    >>> from ehafdd.scenarios import steps_scenario
    >>> run = simulate(steps_scenario([1], segment_s=0.2), seed=1)
    >>> run.to_pandas().columns[:4].tolist()
    ['t', 'omega_cmd', 'position_m', 'p_a_pa']
    """
    sc = _as_scenario(scenario, params)
    chunks = list(
        iter_simulate(
            sc,
            plant,
            seed,
            params,
            progress,
            rig=rig,
            sensors=sensors,
            noise=noise,
            n_substeps=n_substeps,
            initial_position_m=initial_position_m,
            chunk_samples=max(sc.n_samples, 1),
        )  # fmt: skip
    )
    return chunks[0] if len(chunks) == 1 else concat_results(chunks)


def concat_results(chunks: list[SimulationResult]) -> SimulationResult:
    """One :class:`SimulationResult` from consecutive chunks of :func:`iter_simulate`.

    Parameters
    ----------
    chunks : list of SimulationResult
    """
    first = chunks[0]
    arrays: dict[str, Any] = {f.name: np.concatenate([getattr(c, f.name) for c in chunks]) for f in fields(first)
              if isinstance(getattr(first, f.name), np.ndarray)}  # fmt: skip
    return dataclasses.replace(first, **arrays)


def write_run(
    chunks: SimulationResult | Iterable[SimulationResult],
    path: str | os.PathLike[str],
    true_state: bool = True,
    keep_every: int = 0,
) -> tuple[Path, SimulationResult | None, int]:
    """Write a run (or the chunks of :func:`iter_simulate`) to Parquet or CSV atomically.

    Parquet is written row group by row group (one per chunk) with the run metadata
    (units, scenario, sensors, rig) in the schema; CSV chunk by chunk.  Memory is one chunk.

    Parameters
    ----------
    chunks : SimulationResult or iterable of SimulationResult
    path : path-like
        ``.parquet`` or ``.csv``; written through :class:`ehafdd._atomic.AtomicWriter`.
    true_state : bool
        Also write the true-state columns.
    keep_every : int
        Also return every ``keep_every``-th sample as one result (for a plot); 0: none.

    Returns
    -------
    (path, kept samples or None, number of samples written)
    """
    from .._atomic import AtomicWriter

    out = Path(path)
    suffix = out.suffix.lower()
    if suffix not in (".parquet", ".csv"):
        raise ParameterError(f"--out: unsupported extension {out.suffix!r} (use .parquet or .csv)")
    if isinstance(chunks, SimulationResult):
        chunks = [chunks]
    kept: list[SimulationResult] = []
    n_done = 0
    w = AtomicWriter(out)
    pq_writer: Any = None
    try:
        for res in chunks:
            df = res.to_pandas(true_state=true_state)
            if suffix == ".parquet":
                import pyarrow as pa
                import pyarrow.parquet as pq

                table = pa.Table.from_pandas(df, preserve_index=False)
                if pq_writer is None:
                    meta = dict(table.schema.metadata or {})
                    meta.update({k.encode(): v.encode() for k, v in res.metadata().items()})
                    pq_writer = pq.ParquetWriter(w.file, table.schema.with_metadata(meta))
                pq_writer.write_table(table.cast(pq_writer.schema))
            else:
                df.to_csv(w.file, index=False, header=n_done == 0, float_format="%.10g")
            if keep_every > 0:
                first = (-n_done) % keep_every
                idx = np.arange(first, res.n_samples, keep_every)
                kept.append(_take(res, idx))
            n_done += res.n_samples
        if pq_writer is not None:
            pq_writer.close()
            pq_writer = None
        if n_done == 0:
            raise ParameterError(f"{out}: nothing to write")
        w.commit()
    except BaseException:
        if pq_writer is not None:
            with contextlib.suppress(Exception):
                pq_writer.close()
        w.abort()
        raise
    return out, (concat_results(kept) if kept else None), n_done


def _take(res: SimulationResult, idx: NDArray[np.int64]) -> SimulationResult:
    arrays: dict[str, Any] = {
        f.name: getattr(res, f.name)[idx] for f in fields(res) if isinstance(getattr(res, f.name), np.ndarray)
    }
    return dataclasses.replace(res, **arrays)


def _check_lumped_segments(sc: Scenario, pars: EHAParams) -> None:
    b = sc.boundaries()
    for i, s in enumerate(sc.segments):
        lo, hi = int(b[i]), int(b[i + 1])
        if hi > lo and np.any(sc.condition_labels(pars, start=lo, stop=hi) == 0):
            raise ScenarioError(
                f"{sc.source}: segment[{i}]: the lumped plant needs a named Table 4-3 setting; "
                f"got leak_volts {s.leak_volts:g}, friction_volts {s.friction_volts:g}{' (ramp)' if s.ramp else ''}"
            )


def _run_lumped(
    omega: NDArray[np.float64],
    cond: NDArray[np.int64],
    pars: EHAParams,
    rigp: RigParams,
    x0: NDArray[np.float64],
    m: int,
) -> tuple[NDArray[np.float64], ...]:
    """The lumped plant over ``m`` samples from state ``x0``; inputs may hold one more sample,
    whose state (the next chunk's ``x0``) is returned last."""
    from ..model import leakage_flow, simulate_lumped

    modes = pars.mode_array()
    coeffs = modes[cond - 1]
    state = simulate_lumped(omega, coeffs, pars.actuator, x0=x0)
    x_next = state[m] if state.shape[0] > m else state[-1]
    state, omega, cond = state[:m], omega[:m], cond[:m]
    x, v, acc, dp = (np.ascontiguousarray(state[:, i]) for i in range(4))
    pr = rigp.accumulator_pressure
    pa = pr + np.maximum(dp, 0.0)
    pb = pr + np.maximum(-dp, 0.0)
    mc = unpack_mode(modes[cond - 1])
    ql = leakage_flow(dp, mc.Lt, mc.QL0, mc.Ko, mc.pt)
    ff = mc.a2 * v + (mc.a1 * v * v + mc.a3) * np.sign(v)
    return x, v, acc, pa, pb, dp, omega.copy(), ql, np.zeros_like(x), ff, np.array(x_next, dtype=float)
