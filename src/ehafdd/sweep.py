r"""Monte Carlo and parameter sweeps as Dask tasks (GUIDE section 8, scale-out).

A sweep is the Cartesian product of

* ``strategies`` (``imm-ekf``, ``imm-svsf-fbl``, ``imm-svsf-vbl``),
* Monte Carlo ``seeds`` (the sensor-noise seed of :func:`ehafdd.plant.simulate`),
* ``noise_scales``: a factor on both sensor white-noise levels (position and each
  pressure transducer, :class:`ehafdd.plant.SensorParams`); the filters keep the
  R of the parameter file, so a scale other than 1 is a noise mismatch,
* fault sizes: valve voltages ``leak_volts`` x ``friction_volts`` (Table 4-3: the
  leakage valve is closed at 10 V, the friction valve open at 0 V),
* ``p_stay``: the diagonal of the Markov transition matrix Pi (off-diagonal entries
  ``(1 - p_stay) / (n - 1)``; the thesis uses 0.98).

Each *case* simulates one run on the rig (``normal_s`` fault-free seconds, then the
fault held for ``fault_s`` seconds, fixed-amplitude steps as Test 1), diagnoses it and
returns one row of metrics (:func:`run_case`).  The cases are independent,
deterministic functions of their parameters, so they run as Dask tasks on a
``dask.distributed.LocalCluster`` by default or on any scheduler by address, and
the table is the same, bit for bit, as a serial run (tested).

Labels and metrics
------------------
The true condition of the fault segment is the Table 6-4 condition of its valve
voltages where they are a Table 4-3 setting; a voltage between settings is labelled
with the nearest setting of each valve (in volts), which the column
``label_exact`` flags.  Per case (decisions = argmax of the 200-sample smoothed mode
probabilities, :mod:`ehafdd.metrics`):

``accuracy``
    share of all samples whose decision equals the label;
``fault_accuracy``
    the same over the fault segment only;
``mean_correct_probability``
    mean of the confusion-matrix diagonal (Tables 6-6..6-19 convention,
    :func:`ehafdd.metrics.mean_correct_probability`) over the conditions present;
``detection_rate``, ``false_alarm_rate``, ``detection_delay_s``
    DX-benchmark definitions of :func:`ehafdd.metrics.dx_metrics` (alarm = the decision
    is not *normal*; the delay is from the fault onset; NaN without a fault);
``fault_alarm_rate``
    share of the fault segment's samples with an alarm, whatever the label (the
    detection rate of a fault, the false-alarm rate of a "fault" at the normal setting):
    the label-free measure of sensitivity to the fault size;
``isolation_delay_s``
    time from the onset until the decision is the label and stays so for 50 ms
    (:func:`ehafdd.metrics.switch_delays`; NaN if never).
"""

from __future__ import annotations

import dataclasses
import functools
import itertools
import math
import os
import time
import tomllib
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from ._atomic import atomic_path, save_figure
from .errors import EhafddError, ParameterError
from .params import EHAParams

__all__ = [
    "METRIC_COLUMNS",
    "SweepCase",
    "SweepGrid",
    "load_grid",
    "grid_from_dict",
    "sweep_params",
    "label_condition",
    "case_scenario",
    "case_run",
    "run_case",
    "run_sweep",
    "map_tasks",
    "write_table",
    "plot_sweep",
]

#: The metric columns of a sweep table (beside the case parameters).
METRIC_COLUMNS = (
    "label",
    "label_exact",
    "accuracy",
    "fault_accuracy",
    "mean_correct_probability",
    "detection_rate",
    "false_alarm_rate",
    "fault_alarm_rate",
    "detection_delay_s",
    "isolation_delay_s",
    "final_decision",
)
_DASK_MISSING = "dask is not installed: pip install 'ehafdd[dask]' (or run with --scheduler serial)"


@dataclass(frozen=True)
class SweepCase:
    """One point of the grid.

    Attributes
    ----------
    index : int
        Position in :meth:`SweepGrid.cases` (the row order of the table).
    strategy : str
    seed : int
        Sensor-noise seed.
    noise_scale : float
        Factor on the sensor white-noise standard deviations.
    leak_volts, friction_volts : float
        Valve voltages of the fault segment [V].
    p_stay : float
        Diagonal of Pi.
    """

    index: int
    strategy: str
    seed: int
    noise_scale: float
    leak_volts: float
    friction_volts: float
    p_stay: float


def _floats(key: str, v: Any, positive: bool = False) -> tuple[float, ...]:
    vals = v if isinstance(v, list | tuple) else [v]
    out = []
    for x in vals:
        if isinstance(x, bool) or not isinstance(x, int | float) or not math.isfinite(x):
            raise ParameterError(f"sweep.{key}: must be a number or a list of numbers, got {x!r}")
        if positive and not x > 0:
            raise ParameterError(f"sweep.{key}: values must be > 0, got {x!r}")
        out.append(float(x))
    if not out:
        raise ParameterError(f"sweep.{key}: must not be empty")
    return tuple(out)


@dataclass(frozen=True)
class SweepGrid:
    """A parameter grid (Cartesian product) and the run layout shared by its cases.

    Parameters
    ----------
    strategies : tuple of str
    seeds : tuple of int
    noise_scales : tuple of float
    leak_volts, friction_volts : tuple of float
        Fault sizes: every pair is one fault.
    p_stay : tuple of float
        Diagonals of Pi, each in (0, 1).
    normal_s, fault_s : float
        Fault-free lead-in and fault duration of each run [s].
    amplitude_rad_s, period_s : float
        Pump-speed steps (reversing every half period; Test 1 values by default).
    filtered : bool
        Filtered measurements (and R) instead of unfiltered.
    """

    strategies: tuple[str, ...] = ("imm-ekf",)
    seeds: tuple[int, ...] = (0,)
    noise_scales: tuple[float, ...] = (1.0,)
    leak_volts: tuple[float, ...] = (2.0,)
    friction_volts: tuple[float, ...] = (0.0,)
    p_stay: tuple[float, ...] = (0.98,)
    normal_s: float = 1.0
    fault_s: float = 1.0
    amplitude_rad_s: float = 106.81
    period_s: float = 2.0
    filtered: bool = False

    def __post_init__(self) -> None:
        from .imm import STRATEGIES

        strategies = (self.strategies,) if isinstance(self.strategies, str) else self.strategies
        if not isinstance(strategies, Sequence) or not strategies:
            raise ParameterError(
                f"sweep.strategies: must be a non-empty sequence of names among {', '.join(STRATEGIES)}, "
                f"got {self.strategies!r}"
            )
        for s in strategies:
            if s not in STRATEGIES:
                raise ParameterError(f"sweep.strategies: must be among {', '.join(STRATEGIES)}, got {s!r}")
        object.__setattr__(self, "strategies", tuple(strategies))
        seeds = self.seeds
        if isinstance(seeds, int | np.integer) or not isinstance(seeds, Sequence | range) or not seeds:
            raise ParameterError(
                f"sweep.seeds: must be a non-empty sequence of integers, e.g. range(3) for three seeds or (3,) "
                f"for seed 3; got {seeds!r}"
            )
        for x in seeds:
            if isinstance(x, bool) or not isinstance(x, int | np.integer) or x < 0:
                raise ParameterError(f"sweep.seeds: seeds must be integers >= 0, got {x!r}")
        object.__setattr__(self, "seeds", tuple(int(x) for x in seeds))
        for name in ("noise_scales", "leak_volts", "friction_volts", "p_stay"):
            v = getattr(self, name)
            if isinstance(v, int | float) and not isinstance(v, bool):
                v = (v,)
            if not isinstance(v, Sequence) or not v:
                raise ParameterError(f"sweep.{name}: must be a non-empty sequence of numbers, got {v!r}")
            object.__setattr__(self, name, _floats(name, list(v)))
        for name in ("normal_s", "fault_s", "amplitude_rad_s", "period_s"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
                raise ParameterError(f"sweep.{name}: must be a finite number > 0, got {v!r}")
        if not isinstance(self.filtered, bool):
            raise ParameterError(f"sweep.filtered: must be True or False, got {self.filtered!r}")
        if any(not x > 0 for x in self.noise_scales):
            raise ParameterError("sweep.noise_scales: values must be > 0")
        if any(not 0 < x < 1 for x in self.p_stay):
            raise ParameterError("sweep.p_stay: values must be in (0, 1)")
        if any(not 0 <= x <= 10 for x in self.leak_volts + self.friction_volts):
            raise ParameterError("sweep.leak_volts / friction_volts: valve voltages must be in [0, 10] V")
        for name in ("normal_s", "fault_s", "amplitude_rad_s", "period_s"):
            if not getattr(self, name) > 0:
                raise ParameterError(f"sweep.{name}: must be > 0, got {getattr(self, name)!r}")

    def cases(self) -> list[SweepCase]:
        """All cases, strategy-major, in a fixed order."""
        prod = itertools.product(
            self.strategies, self.p_stay, self.noise_scales, self.leak_volts, self.friction_volts, self.seeds
        )
        return [
            SweepCase(i, s, int(seed), float(ns), float(lv), float(fv), float(ps))
            for i, (s, ps, ns, lv, fv, seed) in enumerate(prod)
        ]

    def to_dict(self) -> dict[str, Any]:
        """Plain dict (the ``[sweep]`` table of a grid file)."""
        return {f.name: (list(v) if isinstance(v := getattr(self, f.name), tuple) else v)
                for f in dataclasses.fields(self)}  # fmt: skip


_GRID_KEYS = {f.name for f in dataclasses.fields(SweepGrid)}


def grid_from_dict(data: Mapping[str, Any], source: str = "<dict>") -> SweepGrid:
    """A :class:`SweepGrid` from the ``[sweep]`` table of a grid file.

    ``seeds`` is a list of seeds or an integer N (seeds 0 .. N-1); the other list keys
    take a number or a list of numbers; ``strategies`` a string or a list.
    """
    d = data.get("sweep", data)
    if not isinstance(d, Mapping):
        raise ParameterError(f"{source}: [sweep] must be a table")
    unknown = set(d) - _GRID_KEYS
    if unknown:
        raise ParameterError(
            f"{source}: sweep.{sorted(unknown)[0]}: unknown key (allowed: {', '.join(sorted(_GRID_KEYS))})"
        )
    kw: dict[str, Any] = {}
    try:
        if "strategies" in d:
            s = d["strategies"]
            kw["strategies"] = (s,) if isinstance(s, str) else tuple(str(x) for x in s)
        if "seeds" in d:
            s = d["seeds"]
            if isinstance(s, int) and not isinstance(s, bool):
                if s < 1:
                    raise ParameterError(f"{source}: sweep.seeds: must be >= 1, got {s}")
                kw["seeds"] = tuple(range(s))
            elif isinstance(s, list) and all(isinstance(x, int) and not isinstance(x, bool) for x in s):
                kw["seeds"] = tuple(s)
            else:
                raise ParameterError(f"{source}: sweep.seeds: must be an integer or a list of integers, got {s!r}")
        for key in ("noise_scales", "leak_volts", "friction_volts", "p_stay"):
            if key in d:
                kw[key] = _floats(key, d[key])
        for key in ("normal_s", "fault_s", "amplitude_rad_s", "period_s"):
            if key in d:
                kw[key] = _floats(key, d[key], positive=True)[0]
        if "filtered" in d:
            if not isinstance(d["filtered"], bool):
                raise ParameterError(f"{source}: sweep.filtered: must be true or false")
            kw["filtered"] = d["filtered"]
        return SweepGrid(**kw)
    except ParameterError as exc:
        msg = str(exc)
        raise ParameterError(msg if msg.startswith(source) else f"{source}: {msg}") from None


def load_grid(path: str | os.PathLike[str]) -> SweepGrid:
    """Read a grid TOML file (a ``[sweep]`` table; see :func:`grid_from_dict`).

    Examples
    --------
    A file::

        [sweep]
        strategies = ["imm-ekf", "imm-svsf-vbl"]
        seeds = 8
        leak_volts = [10.0, 2.5, 2.0, 1.75]
        friction_volts = [0.0]
        noise_scales = [0.5, 1.0, 2.0]
        p_stay = [0.98]
        normal_s = 1.0
        fault_s = 1.0
    """
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except OSError as exc:
        raise ParameterError(f"{p}: cannot read grid file: {exc.strerror or exc}") from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ParameterError(f"{p}: invalid TOML: {exc}") from None
    return grid_from_dict(data, source=str(p))


def sweep_params(params: EHAParams, p_stay: float) -> EHAParams:
    """``params`` with Pi = ``p_stay`` on the diagonal and ``(1 - p_stay) / (n - 1)`` elsewhere."""
    n = params.n_modes
    Pi = np.full((n, n), (1.0 - p_stay) / (n - 1))
    np.fill_diagonal(Pi, p_stay)
    Pi.setflags(write=False)
    return params.replace(filters=params.filters.replace(transition_matrix=Pi))


def label_condition(params: EHAParams, leak_volts: float, friction_volts: float) -> tuple[int, bool]:
    """Condition number for valve voltages: exact Table 4-3 setting, else the nearest setting per valve.

    Returns
    -------
    condition : int
    exact : bool
        Whether both voltages are Table 4-3 settings.
    """
    conds = params.conditions
    leaks = sorted({c.valve_volts[0] for c in conds})
    frics = sorted({c.valve_volts[1] for c in conds})
    lv = min(leaks, key=lambda v: (abs(v - leak_volts), v))
    fv = min(frics, key=lambda v: (abs(v - friction_volts), v))
    exact = abs(lv - leak_volts) <= 1e-9 and abs(fv - friction_volts) <= 1e-9
    for c in conds:
        if abs(c.valve_volts[0] - lv) <= 1e-12 and abs(c.valve_volts[1] - fv) <= 1e-12:
            return int(c.number), exact
    raise ParameterError(f"no condition with valve voltages ({lv:g} V, {fv:g} V) in the parameter file")


def case_scenario(grid: SweepGrid, case: SweepCase, params: EHAParams) -> Any:
    """The run of a case: ``normal_s`` at the normal setting, then the fault for ``fault_s``."""
    from .scenarios import scenario_from_dict

    normal = params.condition(1).valve_volts
    data = {
        "scenario": {"name": f"sweep-{case.index}"},
        "input": {"kind": "steps", "amplitude_rad_s": grid.amplitude_rad_s, "period_s": grid.period_s},
        "segment": [
            {"duration_s": grid.normal_s, "leak_volts": normal[0], "friction_volts": normal[1]},
            {"duration_s": grid.fault_s, "leak_volts": case.leak_volts, "friction_volts": case.friction_volts},
        ],
    }
    return scenario_from_dict(data, source=f"<sweep case {case.index}>", params=params)


def case_run(case: SweepCase, grid: SweepGrid, params: EHAParams, rig: Any = None) -> pd.DataFrame:
    """The simulated run of a case (rig plant, sensor noise scaled by ``noise_scale``, seed ``seed``).

    Parameters
    ----------
    case : SweepCase
    grid : SweepGrid
    params : EHAParams
        The actuator and its conditions; the rig derives from it unless ``rig`` is given.
    rig : RigParams, optional
        Rig constants (must describe the same actuator as ``params``).
    """
    from .plant import SensorParams, simulate

    sc = case_scenario(grid, case, params)
    s0 = SensorParams()
    sens = dataclasses.replace(
        s0,
        position_noise_std_m=s0.position_noise_std_m * case.noise_scale,
        pressure_noise_std_pa=s0.pressure_noise_std_pa * case.noise_scale,
    )
    return simulate(sc, plant="rig", seed=case.seed, params=params, sensors=sens, rig=rig).to_pandas(true_state=False)


def run_case(case: SweepCase, grid: SweepGrid, params: EHAParams | None = None, rig: Any = None) -> dict[str, Any]:
    """Simulate, diagnose and score one case; one row of the sweep table.

    Parameters
    ----------
    case : SweepCase
    grid : SweepGrid
    params : EHAParams, optional
        The actuator, conditions and filter settings (default: thesis values).
    rig : RigParams, optional
        Rig constants (default: derived from ``params``).

    Returns
    -------
    dict
        The case fields, :data:`METRIC_COLUMNS` and ``wall_s`` (time of this case).
    """
    from .imm import diagnose
    from .metrics import confusion_matrix, dx_metrics, mean_correct_probability, switch_delays
    from .params import default_params

    t0 = time.perf_counter()
    base = default_params() if params is None else params
    p = sweep_params(base, case.p_stay)
    run = case_run(case, grid, p, rig)
    label, exact = label_condition(p, case.leak_volts, case.friction_volts)
    n0 = int(round(grid.normal_s / p.actuator.sample_time))
    truth = np.full(len(run), label, dtype=np.int64)
    truth[:n0] = 1
    res = diagnose(run.drop(columns=["condition"]), case.strategy, params=p, filtered=grid.filtered)
    sm = res.smoothed_probabilities
    dec = res.decision
    t = res.t
    ok = dec == truth
    dx = dx_metrics(sm, truth, t)
    iso = float("nan")
    if label != 1:
        sd = switch_delays(sm, truth, t)
        iso = sd[0].isolation_delay_s if sd else float("nan")
    row: dict[str, Any] = dataclasses.asdict(case)
    row.update(
        label=label,
        label_exact=exact,
        accuracy=float(ok.mean()),
        fault_accuracy=float(ok[n0:].mean()),
        mean_correct_probability=mean_correct_probability(confusion_matrix(res.mode_probabilities, truth)),
        detection_rate=dx.true_detection_rate,
        false_alarm_rate=dx.false_alarm_rate,
        fault_alarm_rate=float(np.mean(dec[n0:] != 1)),
        detection_delay_s=dx.mean_detection_delay_s,
        isolation_delay_s=iso,
        final_decision=int(dec[-1]),
        wall_s=time.perf_counter() - t0,
    )
    return row


def _table(rows: Sequence[Mapping[str, Any]]) -> pd.DataFrame:
    df = pd.DataFrame(list(rows)).sort_values("index", kind="stable").reset_index(drop=True)
    for c in ("index", "seed", "label", "final_decision"):
        df[c] = df[c].astype(np.int64)
    df["label_exact"] = df["label_exact"].astype(bool)
    return df


def run_sweep(
    grid: SweepGrid,
    params: EHAParams | None = None,
    scheduler: str | None = "local",
    n_workers: int | None = None,
    processes: bool = True,
    progress: Callable[[int, int], None] | None = None,
    connect_timeout_s: float = 10.0,
    rig: Any = None,
) -> pd.DataFrame:
    """Run every case of ``grid``; one row per case, in :meth:`SweepGrid.cases` order.

    Parameters
    ----------
    grid : SweepGrid
    params : EHAParams, optional
    scheduler : str or None
        ``'serial'`` (or None): in this process, one case after another.  ``'local'``:
        a new ``dask.distributed.LocalCluster`` of ``n_workers`` single-threaded
        workers (closed at the end).  Anything else: the address of a running Dask
        scheduler (``tcp://host:8786``), whose workers need ehafdd installed.
    n_workers : int, optional
        Workers of the local cluster (default: the CPU count).
    processes : bool
        Local cluster workers as processes (default) or threads of this process.
    progress : callable, optional
        Called as ``progress(done, total)`` after each finished case.
    connect_timeout_s : float
        How long to try to reach a scheduler given by address.
    rig : RigParams, optional
        Rig constants of the simulated actuator (default: derived from ``params`` by
        :func:`ehafdd.plant.rig_from_params`; a rig of another geometry is refused).

    Returns
    -------
    pandas.DataFrame
        Columns: the :class:`SweepCase` fields, :data:`METRIC_COLUMNS`, ``wall_s``.

    Raises
    ------
    EhafddError
        Dask missing (for a non-serial scheduler), or a scheduler that cannot be reached.
    """
    from .params import default_params

    p = default_params() if params is None else params
    if rig is not None:
        from .plant import check_rig_matches

        check_rig_matches(rig, p)
    # one scheduling implementation: map_tasks (serial or Dask, results in case order)
    rows = map_tasks(
        functools.partial(run_case, grid=grid, params=p, rig=rig), grid.cases(), scheduler=scheduler,
        n_workers=n_workers, processes=processes, progress=progress, connect_timeout_s=connect_timeout_s,
    )  # fmt: skip
    return _table(rows)


def map_tasks(
    func: Callable[[Any], Any],
    items: Sequence[Any],
    scheduler: str | None = "local",
    n_workers: int | None = None,
    processes: bool = True,
    progress: Callable[[int, int], None] | None = None,
    connect_timeout_s: float = 10.0,
) -> list[Any]:
    """``[func(x) for x in items]`` serially or as Dask tasks, results in ``items`` order.

    The generic form of :func:`run_sweep`'s scheduling for other independent,
    deterministic tasks (the diagnosis benchmark, :mod:`ehafdd.evaluation`); the
    scheduler options are those of :func:`run_sweep`.  ``func`` must be picklable for a
    process-based cluster.

    Raises
    ------
    EhafddError
        Dask missing (for a non-serial scheduler), or a scheduler that cannot be reached.
    """
    total = len(items)
    if scheduler in (None, "serial"):
        out = []
        for i, x in enumerate(items):
            out.append(func(x))
            if progress is not None:
                progress(i + 1, total)
        return out
    try:
        from dask.distributed import Client, LocalCluster, as_completed
    except ImportError:
        raise EhafddError(_DASK_MISSING) from None
    cluster = None
    results: dict[int, Any] = {}
    try:
        if scheduler == "local":
            nw = int(n_workers) if n_workers else max(os.cpu_count() or 1, 1)
            if nw < 1:
                raise ParameterError(f"n_workers must be >= 1, got {n_workers}")
            cluster = LocalCluster(
                n_workers=nw, threads_per_worker=1, processes=processes, dashboard_address=None, silence_logs=40
            )
            client = Client(cluster)
        else:
            try:
                client = Client(scheduler, timeout=f"{float(connect_timeout_s)}s")
            except (OSError, TimeoutError, ValueError) as exc:
                raise EhafddError(f"--scheduler {scheduler}: cannot connect: {exc}") from None
        try:
            futures = client.map(func, list(items), pure=False)
            index = {f.key: i for i, f in enumerate(futures)}
            for done, fut in enumerate(as_completed(futures), start=1):
                results[index[fut.key]] = fut.result()
                if progress is not None:
                    progress(done, total)
        finally:
            client.close()
    finally:
        if cluster is not None:
            cluster.close()
    return [results[i] for i in range(total)]


def write_table(df: pd.DataFrame, path: str | os.PathLike[str], grid: SweepGrid | None = None) -> Path:
    """Write the sweep table to Parquet (or CSV by extension) atomically; the grid goes in the metadata."""
    import json

    import pyarrow as pa
    import pyarrow.parquet as pq

    out = Path(path)
    suffix = out.suffix.lower()
    if suffix not in (".parquet", ".csv"):
        raise EhafddError(f"--out: unsupported extension {out.suffix!r} (use .parquet or .csv)")
    if not out.parent.exists():
        raise EhafddError(f"--out: folder does not exist: {out.parent}")
    with atomic_path(out) as tmp:
        if suffix == ".csv":
            df.to_csv(tmp, index=False)
        else:
            table = pa.Table.from_pandas(df, preserve_index=False)
            if grid is not None:
                meta = dict(table.schema.metadata or {})
                meta[b"ehafdd.sweep_grid"] = json.dumps(grid.to_dict()).encode()
                table = table.replace_schema_metadata(meta)
            pq.write_table(table, tmp)
    return out


def plot_sweep(df: pd.DataFrame, path: str | os.PathLike[str] | None = None) -> Any:
    """Accuracy vs fault size (leakage and friction valve voltage) and vs noise scale.

    One line per strategy (and ``p_stay`` where several), mean over seeds with +-1
    standard deviation bars; panels whose parameter has a single value are omitted.
    Returns the figure.
    """
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    panels = [
        (x, lab)
        for x, lab in (
            ("leak_volts", "leakage valve [V] (10 V = closed)"),
            ("friction_volts", "friction valve [V] (0 V = open)"),
            ("noise_scale", "sensor noise scale [x calibrated]"),
            ("p_stay", "Pi diagonal p_stay"),
        )
        if df[x].nunique() > 1
    ] or [("leak_volts", "leakage valve [V]")]
    varying = [c for c in ("leak_volts", "friction_volts", "noise_scale", "p_stay") if df[c].nunique() > 1]
    fig, axes = plt.subplots(2, len(panels), figsize=(4.8 * len(panels), 7.2), squeeze=False, sharex="col")
    rows = (("fault_accuracy", "accuracy over the fault segment"),
            ("fault_alarm_rate", "alarm rate over the fault segment"))  # fmt: skip
    styles = ("-", "--", ":", "-.")
    strategies = sorted(df["strategy"].unique())
    for r, (metric, ylab) in enumerate(rows):
        for ax, (x, lab) in zip(axes[r], panels, strict=True):
            others = [c for c in varying if c != x]
            combos = sorted(df.groupby(others).groups) if others else [()]
            cmap = plt.get_cmap("viridis")
            for key, g in df.groupby(["strategy", *others], sort=True):
                kt = key if isinstance(key, tuple) else (key,)
                ci = combos.index(kt[1:] if len(kt) > 2 else (kt[1] if len(kt) == 2 else ()))
                color = cmap(0.0 if len(combos) == 1 else 0.9 * ci / (len(combos) - 1))
                ls = styles[strategies.index(kt[0]) % len(styles)]
                name = kt[0] + "".join(f", {o}={v:g}" for o, v in zip(others, kt[1:], strict=True))
                st = g.groupby(x).agg(mean=(metric, "mean"), std=(metric, "std"), exact=("label_exact", "all"))
                st = st.reset_index()
                ax.errorbar(st[x], st["mean"], yerr=st["std"].fillna(0.0), marker="o", ms=4, capsize=3, ls=ls,
                            color=color, label=name)  # fmt: skip
                if metric == "fault_accuracy" and not st["exact"].all():
                    off = st[~st["exact"]]
                    ax.plot(off[x], off["mean"], "o", ms=8, color=color, mfc="white", mec=color, zorder=3)
            if r == 1:
                ax.set_xlabel(lab)
            ax.set_ylabel(ylab)
            ax.set_ylim(-0.03, 1.03)
            ax.grid(alpha=0.3)
            if x == "leak_volts" and r == 0:
                ax.invert_xaxis()
    for ax in axes[1]:
        ax.legend(fontsize=6)
    axes[0, 0].set_title("hollow: between Table 4-3 settings (nearest-setting label)", fontsize=8)
    n_seeds = df["seed"].nunique()
    fig.suptitle(f"ehafdd sweep: {len(df)} runs, {n_seeds} seed(s) per point (mean +- std)", fontsize=9)
    fig.tight_layout()
    if path is not None:
        save_figure(fig, path, dpi=110)
    return fig
