r"""Benchmarks: speed of the FDD strategies as a measured property (GUIDE section 8).

Three measurements, all on the same 10 kHz data:

:func:`run_benchmark`
    Microseconds per sample and real-time factor of every strategy (nine modes) for
    the NumPy reference and the numba fast path of :mod:`ehafdd.imm` (the *kernel
    row*), the default diagnosis pipeline end to end (the *pipeline row*, see below),
    and an IMM of nine ``filterpy`` EKFs built on the same filter model (eq. 6-4, the
    functions :func:`ehafdd.model.transition` / :func:`ehafdd.model.jacobian`) with the
    same Q, R, Pi, mu0, x0 and P0 (only when ``filterpy`` is importable).
:func:`long_log_benchmark`
    One long log (an hour of 10 kHz data is 36 M samples) diagnosed chunk by chunk
    through the streaming pipeline of ``ehafdd monitor``
    (:class:`ehafdd.monitor.ConditionMonitor`, :func:`ehafdd.monitor.run_monitor`)
    with decimated Parquet output; reports peak RSS and throughput.
:func:`cold_compile_time`
    numba compile time of the fast path in a fresh interpreter with an empty cache.

Definitions
-----------
* ``us_per_step``: wall time of one IMM cycle (mixing, nine mode filters, mode
  probabilities, combination) in microseconds, the best of ``repeats`` runs
  (:func:`time.perf_counter`), excluding set-up (bank construction, measurement
  building).  The reference and filterpy run on a shorter slice of the same data and
  are scaled per step.
* ``realtime_factor = simulated seconds / wall seconds = T_s / (us_per_step 1e-6)``,
  with the sample time ``T_s = 1e-4`` s: 100 x real time is 1 us per sample.
* ``compile_time_s``: first call of the kernel in this process (numba compiles, or
  loads its on-disk cache, ``cache=True``) minus a steady call of the same length.
* ``pipeline_us_per_step``: the same data as a run table (``t, omega_cmd, position_m,
  delta_p_pa, condition``) through ``ehafdd monitor``'s default pipeline without the file
  I/O: the product configuration (:data:`ehafdd.defaults.PRODUCT` with the row's
  strategy, :func:`ehafdd.monitor.prepare_monitor`; chunks of 10 000 rows, every 100th
  row kept), i.e. chunk validation, filtered causal measurements, the product's bank,
  smoothing, the decision rule with its confirmation, the level decisions,
  lost-likelihood location, change events and the decimated diagnosis table, with
  every feature that is on by default.
* ``fast_us_per_step`` (the *kernel row*) is the interacting bank on unfiltered
  measurements (the thesis's IMM; the speed floors refer to it);
  ``product_kernel_us_per_step`` (the *product kernel row*) is the kernel of the bank the
  pipeline runs (:func:`product_kernel_inputs`: the product's bank kind, parameters, R and
  causal measurements, built beforehand), so that the pipeline's ratio to it holds only
  the glue around the kernel (validation, measurements, smoothing, decisions, the table).
  ``pipeline_over_product_kernel`` = pipeline / product-kernel time; the rule: **a feature
  may be on by default only while this ratio stays within** :data:`PIPELINE_BUDGET`
  **(1.2, i.e. 20 %)**, read in CPU time (``pipeline_over_product_kernel_cpu``; on a shared
  machine wall time also counts other processes; the table flags a row over it).
  ``pipeline_over_kernel`` is the ratio to the interacting kernel row (it also holds the
  difference between the two banks).
* ``pipeline_novelty_*`` / ``pipeline_isolation_*``: the pipeline with ``--novelty`` /
  ``--sensor-check`` (the packaged settings), under the same rule.
* ``severity_us_per_step`` (the *severity row*): the streaming severity estimator and
  prognosis (:class:`ehafdd.degradation.SeverityMonitor`) alone on the same data, in the
  same rounds; ``pipeline_severity_us_per_step``: the pipeline with ``--severity``, and
  ``pipeline_severity_over_product_kernel`` its ratio to the product kernel, to which the
  same rule applies (``pipeline_severity_over_kernel``: to the interacting kernel row).

The data are the built-in scenario ``test1`` (Table 6-5: +-106.81 rad/s steps,
conditions 1..9) on the rig simulator, with the nine segments shortened to
``seconds / 9`` each so that every condition is present whatever ``seconds``.
Everything runs in this one thread: the kernels are serial (no ``prange``) and the
4 x 4 NumPy algebra of the reference does not use BLAS threads.
"""

from __future__ import annotations

import dataclasses
import os
import platform
import resource
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
from numpy.typing import NDArray

from ._atomic import AtomicWriter
from .errors import EhafddError, ParameterError
from .schema import BENCH_SCHEMA
from .strategies import get_strategy, strategy_names

__all__ = [
    "BENCH_STRATEGIES",
    "PIPELINE_BUDGET",
    "StrategyTiming",
    "BenchResult",
    "bench_measurements",
    "Timing",
    "time_fast",
    "time_reference",
    "time_pipeline",
    "time_severity",
    "time_pipeline_severity",
    "product_kernel_inputs",
    "novelty_available",
    "bench_run",
    "FilterpyIMM",
    "time_filterpy",
    "run_benchmark",
    "cold_compile_time",
    "peak_rss_mb",
    "machine_info",
    "code_version",
    "LongLogResult",
    "tiled_run_chunks",
    "write_tiled_parquet",
    "long_log_benchmark",
]

#: Strategies timed by :func:`run_benchmark`: every registered strategy (:mod:`ehafdd.strategies`).
BENCH_STRATEGIES = strategy_names()
#: The strategy the filterpy baseline reproduces (an IMM of filterpy EKFs).
FILTERPY_STRATEGY = "imm-ekf"
#: Largest pipeline / kernel time ratio that a feature on by default may cost (20 %).
PIPELINE_BUDGET = 1.2
#: Chunk rows and decimation of the timed default pipeline (the ``ehafdd monitor`` defaults).
PIPELINE_CHUNK = 10_000
PIPELINE_DECIMATE = 100


# --------------------------------------------------------------------------- helpers


def peak_rss_mb() -> float:
    """Peak resident set size of this process so far [MiB] (``ru_maxrss``; kB on Linux)."""
    r = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    return float(r) / (1024.0 * 1024.0) if sys.platform == "darwin" else float(r) / 1024.0


def machine_info() -> dict[str, Any]:
    """CPU, interpreter and library versions, and the load average (the numbers depend on them)."""
    import numba

    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as fh:
            for line in fh:
                if line.startswith("model name"):
                    cpu = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    info: dict[str, Any] = {
        "cpu": cpu,
        "cpu_count": os.cpu_count(),
        "python": platform.python_version(),
        "numpy": np.__version__,
        "numba": numba.__version__,
        "numba_num_threads": int(numba.get_num_threads()),
        "platform": platform.platform(),
    }
    try:
        info["load_average_1min"] = os.getloadavg()[0]
    except OSError:
        pass
    info.update(code_version())
    return info


def code_version() -> dict[str, Any]:
    """Git commit of the source tree and whether the numerical core (filters, imm, model) has local changes.

    Empty when the package is not in a git checkout.
    """
    here = Path(__file__).resolve().parent
    try:
        head = subprocess.run(["git", "-C", str(here), "rev-parse", "--short", "HEAD"], capture_output=True,
                              text=True, timeout=5, check=True).stdout.strip()  # fmt: skip
        dirty = subprocess.run(["git", "-C", str(here), "status", "--porcelain", "--", "filters", "imm.py", "model.py"],
                               capture_output=True, text=True, timeout=5, check=True).stdout.strip()  # fmt: skip
    except (OSError, subprocess.SubprocessError):
        return {}
    return {"git_commit": head, "core_modified": bool(dirty)}


def bench_run(seconds: float = 2.0, seed: int = 0, plant: str = "rig", params: Any = None) -> pd.DataFrame:
    """The run table of ``test1`` compressed to ``seconds`` (all nine conditions present).

    Parameters
    ----------
    seconds : float
        Simulated seconds.
    seed : int
        Sensor-noise seed.
    plant : {'rig', 'lumped'}
    params : EHAParams, optional
    """
    from .plant import simulate
    from .scenarios import load_scenario

    if not seconds > 0:
        raise ParameterError(f"seconds must be > 0, got {seconds}")
    sc = load_scenario("test1", params=params)
    seg = tuple(dataclasses.replace(s, duration_s=float(seconds) / len(sc.segments)) for s in sc.segments)
    sc = sc.replace(segments=seg, name=f"test1-{seconds:g}s")
    if sc.n_samples < 50:
        raise ParameterError(f"seconds={seconds:g} gives only {sc.n_samples} samples (need >= 50)")
    run = simulate(sc, plant=plant, seed=seed, params=params).to_pandas(true_state=False)  # type: ignore[arg-type]
    out = run[["t", "omega_cmd", "position_m", "delta_p_pa", "condition"]].copy()
    out.attrs = {}  # a log read from a file carries no Scenario object (pandas deep-copies attrs on slicing)
    return out


def bench_measurements(
    seconds: float = 2.0, seed: int = 0, plant: str = "rig", params: Any = None, filtered: bool = False
) -> Any:
    """Filter measurements of ``test1`` compressed to ``seconds`` (all nine conditions present).

    Returns
    -------
    ehafdd.measurements.Measurements
    """
    from .measurements import measurements_from_run

    return measurements_from_run(bench_run(seconds, seed, plant, params), filtered=filtered)


@dataclass(frozen=True)
class Timing:
    """One timed run: wall time (:func:`time.perf_counter`), CPU time of this process
    (:func:`time.process_time`, insensitive to other processes on a shared machine) and
    the mode probabilities it produced."""

    wall_s: float
    cpu_s: float
    mu: NDArray[np.float64]


def _timed(run: Callable[[], NDArray]) -> Timing:
    w0 = time.perf_counter()
    c0 = time.process_time()
    mu = run()
    return Timing(time.perf_counter() - w0, time.process_time() - c0, mu)


def time_fast(spec: Any, omega: NDArray, z: NDArray, interacting: bool = True) -> Timing:
    """One run of the numba fast path over ``omega``/``z`` on a fresh bank (construction not timed)."""
    from .imm import IMMRunner

    r = IMMRunner(spec, fast=True, interacting=interacting)
    return _timed(lambda: r.process_measurements(omega, z)[0])


def time_pipeline(
    strategy: str, run: pd.DataFrame, params: Any = None, chunk_rows: int = PIPELINE_CHUNK,
    decimate: int = PIPELINE_DECIMATE, severity: bool = False, novelty: bool = False, sensor_check: bool = False,
) -> Timing:  # fmt: skip
    """One run of the default diagnosis pipeline (the product configuration, :func:`ehafdd.monitor.prepare_monitor`).

    :data:`ehafdd.defaults.PRODUCT` with ``strategy``: its bank (independent or
    interacting), filtered causal measurements, R by eq. (6-8) on the first second of
    the run, the decision rule with its confirmation and the level decisions.  The run is
    cut into ``chunk_rows``-row chunks beforehand (not timed); the monitor's
    construction and the one-off R estimate are not timed either.  The returned ``mu``
    is the decision column of the kept rows (float).

    Parameters
    ----------
    strategy : str
    run : pandas.DataFrame
        Run table (``t, omega_cmd, position_m, delta_p_pa``, optional ``condition``).
    params : EHAParams, optional
    chunk_rows : int
        Rows per chunk (the ``ehafdd monitor`` default).
    decimate : int
        Keep every ``decimate``-th row (the ``ehafdd monitor`` default).
    severity : bool
        Severity on as well (``ehafdd monitor --severity``).
    novelty, sensor_check : bool
        The novelty test / the sensor-fault tests on as well, with the packaged settings
        (``ehafdd monitor --novelty --sensor-check``; the novelty thresholds hold for the
        product strategy only).

    References
    ----------
    Thesis eq. (6-8) (R of the product configuration), Section 6.1.1 (the smoothing).
    """
    from .defaults import PRODUCT
    from .monitor import prepare_monitor
    from .novelty import load_detector_settings

    chunks = [run.iloc[a : a + chunk_rows] for a in range(0, len(run), chunk_rows)]
    cfg = PRODUCT.replace(strategy=strategy)
    checks: dict[str, Any] = {}
    if novelty:
        checks["novelty"] = load_detector_settings(cfg.strategy, cfg.filtered, config=cfg).novelty
    if sensor_check:
        checks["isolation"] = load_detector_settings(PRODUCT.strategy, True).isolation
    # set-up, not timed: the product bank and R by eq. 6-8 on the first r_window_s of the run (estimated once)
    mon, _, _ = prepare_monitor(cfg, iter(chunks), params=params, decimate=decimate, severity=severity, **checks)

    def go() -> NDArray:
        frames = [mon.process(c)[1] for c in chunks]
        return np.concatenate([f["decision"].to_numpy(dtype=float) for f in frames])

    return _timed(go)


def novelty_available(strategy: str) -> bool:
    """Whether novelty thresholds are packaged for the product configuration with ``strategy``.

    Parameters
    ----------
    strategy : str
    """
    from .defaults import PRODUCT
    from .novelty import load_detector_settings

    cfg = PRODUCT.replace(strategy=strategy)
    return load_detector_settings(cfg.strategy, cfg.filtered, config=cfg).novelty is not None


def product_kernel_inputs(
    strategy: str, run: pd.DataFrame, params: Any = None
) -> tuple[Any, bool, NDArray[np.float64], NDArray[np.float64]]:
    """The bank of the product pipeline and its measurements of ``run``: what the product kernel row times.

    :data:`ehafdd.defaults.PRODUCT` with ``strategy``, set up as :func:`time_pipeline` sets
    it up (:func:`ehafdd.monitor.prepare_monitor`: the bank's parameters, R by eq. (6-8) on
    the first second of the run, the bank kind), and the causal measurements of the whole
    run that the pipeline builds chunk by chunk, built here at once beforehand.  The kernel
    on them gives the pipeline's mode probabilities (to the bit: neither the measurements
    nor the kernel depend on the chunking).

    Parameters
    ----------
    strategy : str
    run : pandas.DataFrame
        Run table (``t, omega_cmd, position_m, delta_p_pa``).
    params : EHAParams, optional
        The bank's parameters (default: the product configuration's).

    Returns
    -------
    spec : ehafdd.imm.BankSpec
    interacting : bool
        The product's bank kind (False: independent filters).
    omega : ndarray, shape (T,)
    z : ndarray, shape (T, m)

    References
    ----------
    Thesis eq. (6-8) (R of the product configuration).
    """
    from .defaults import PRODUCT
    from .measurements import CausalMeasurements, check_run
    from .monitor import prepare_monitor

    mon, _, _ = prepare_monitor(PRODUCT.replace(strategy=strategy), iter([run]), params=params)
    r = mon.runner
    sp = r.spec
    dt = float(sp.params.actuator.sample_time)
    t, om, x, dp = check_run(run, dt, "error", sp.params)
    meas = CausalMeasurements(dt, sp.filtered, r.cutoff_hz, channels=r.strategy.measurement.channels).process(
        om, x, dp, t=t
    )
    return sp, r.interacting, np.ascontiguousarray(meas.omega), np.ascontiguousarray(meas.z(sp.kind))


def time_severity(run: pd.DataFrame, params: Any = None, chunk_rows: int = PIPELINE_CHUNK) -> Timing:
    """One run of the streaming severity estimator and prognosis alone over ``run``.

    :class:`ehafdd.degradation.SeverityMonitor` fed ``chunk_rows``-row chunks (cut and
    converted to arrays beforehand, not timed), with a decision column of the run's
    condition labels so that the level-change re-openings are exercised.  ``mu`` is the
    ``leakage_pct_ref`` column.

    Parameters
    ----------
    run : pandas.DataFrame
        Run table (``t, omega_cmd, position_m, delta_p_pa``, optional ``condition``).
    params : EHAParams, optional
    chunk_rows : int
        Rows per chunk (the ``ehafdd monitor`` default).
    """
    from .degradation import SeverityMonitor

    cols = [run[c].to_numpy(dtype=float) for c in ("t", "omega_cmd", "position_m", "delta_p_pa")]
    dec = run["condition"].to_numpy() if "condition" in run.columns else np.ones(len(run), dtype=np.int64)
    chunks = [([c[a : a + chunk_rows] for c in cols], dec[a : a + chunk_rows]) for a in range(0, len(run), chunk_rows)]
    mon = SeverityMonitor(params)

    def go() -> NDArray:
        return np.concatenate(
            [mon.update(c[0], c[1], c[2], c[3], decision=d)[0].columns["leakage_pct_ref"] for c, d in chunks]
        )

    return _timed(go)


def time_pipeline_severity(
    strategy: str, run: pd.DataFrame, params: Any = None, chunk_rows: int = PIPELINE_CHUNK,
    decimate: int = PIPELINE_DECIMATE,
) -> Timing:  # fmt: skip
    """The default pipeline of :func:`time_pipeline` with severity on (``ehafdd monitor --severity``).

    Parameters
    ----------
    strategy : str
    run : pandas.DataFrame
        Run table (``t, omega_cmd, position_m, delta_p_pa``, optional ``condition``).
    params : EHAParams, optional
    chunk_rows : int
        Rows per chunk (the ``ehafdd monitor`` default).
    decimate : int
        Keep every ``decimate``-th row (the ``ehafdd monitor`` default).
    """
    return time_pipeline(strategy, run, params, chunk_rows, decimate, severity=True)


def time_reference(spec: Any, omega: NDArray, z: NDArray, interacting: bool = True) -> Timing:
    """One run of the NumPy reference over ``omega``/``z`` (use a short slice: ~1-5 ms per sample)."""
    from .imm import IMMRunner

    r = IMMRunner(spec, fast=False, interacting=interacting)
    return _timed(lambda: r.process_measurements(omega, z)[0])


class FilterpyIMM:
    """An IMM of filterpy EKFs on the ehafdd filter model (the benchmark's baseline).

    ``filterpy.kalman.IMMEstimator`` over one ``filterpy.kalman.ExtendedKalmanFilter``
    per mode whose ``predict_x`` is :func:`ehafdd.model.transition` and whose ``F`` is
    :func:`ehafdd.model.jacobian` at the prior state, with H of eq. (6-6) and the Q, R,
    Pi, mu0, x0, P0 of ``spec``.  Same time convention as :class:`ehafdd.imm.IMMRunner`:
    the prediction into sample k uses the input of sample k - 1 (the first sample's
    input before the first sample).

    Parameters
    ----------
    spec : ehafdd.imm.BankSpec
        Must be ``imm-ekf``.
    exact_likelihood : bool
        False (the timed baseline): filterpy's own likelihood,
        ``scipy.stats.multivariate_normal.logpdf(allow_singular=True)``, which treats S as
        singular when its eigenvalues span more than ~1/(1e6 eps): with the thesis R
        (1e-12 m^2 on position, 2.7e9 Pa^2 on dP) it drops the position direction, so
        its mode probabilities differ from the exact IMM.  True: the exact Gaussian
        log-density of the innovation (Cholesky of S), for checking that the baseline
        is the same IMM as :mod:`ehafdd.imm`.

    Raises
    ------
    EhafddError
        If filterpy is not installed.
    """

    def __init__(self, spec: Any, exact_likelihood: bool = False):
        try:
            from filterpy.kalman import ExtendedKalmanFilter, IMMEstimator
        except ImportError:
            raise EhafddError("filterpy is not installed (pip install filterpy)") from None
        from .model import H_EKF, jacobian, transition

        if spec.strategy != FILTERPY_STRATEGY:
            raise ParameterError(
                f"the filterpy baseline is an IMM of EKFs ({FILTERPY_STRATEGY}); got {spec.strategy!r}"
            )
        p = spec.params
        act = p.actuator
        cfg = spec.model_config
        f = p.filters
        H = np.array(H_EKF)

        class _ModeEKF(ExtendedKalmanFilter):  # type: ignore[misc]
            def __init__(self, coeffs: NDArray) -> None:
                super().__init__(dim_x=4, dim_z=2)
                self.coeffs = coeffs
                self.x = np.array(f.initial_state, dtype=float).reshape(4, 1)
                self.P = np.array(f.initial_cov, dtype=float)
                self.Q = np.array(f.process_noise_cov, dtype=float)
                self.R = np.array(spec.measurement_cov, dtype=float)

            def predict_x(self, u: float = 0.0) -> None:
                x = self.x[:, 0]
                self.F = jacobian(x, u, self.coeffs, act, cfg)
                self.x = transition(x, u, self.coeffs, act, cfg).reshape(4, 1)

            def update(self, z: NDArray) -> None:  # type: ignore[override]
                super().update(z, HJacobian=lambda _x: H, Hx=lambda x: H @ x)

        class _ExactModeEKF(_ModeEKF):
            @property
            def log_likelihood(self) -> float:
                L = np.linalg.cholesky(self.S)
                w = np.linalg.solve(L, self.y[:, 0])
                return float(-0.5 * (w @ w) - np.log(np.diag(L)).sum() - 0.5 * len(w) * np.log(2.0 * np.pi))

            @property
            def likelihood(self) -> float:
                return max(float(np.exp(self.log_likelihood)), sys.float_info.min)

        cls = _ExactModeEKF if exact_likelihood else _ModeEKF
        self.filters = [cls(c) for c in spec.coefficients]
        self.imm = IMMEstimator(self.filters, spec.initial_mode_probabilities.copy(), spec.transition_matrix.copy())
        self.u_prev: float | None = None

    def run(self, omega: NDArray, z: NDArray) -> tuple[NDArray, NDArray]:
        """Process inputs (T,) and measurements (T, 2); returns mode probabilities (T, n) and x (T, 4)."""
        T = len(omega)
        mu = np.empty((T, len(self.filters)))
        xs = np.empty((T, 4))
        imm = self.imm
        import warnings

        with warnings.catch_warnings():
            # scipy.linalg.inv of the ill-conditioned S warns (LinAlgWarning) at every step
            warnings.simplefilter("ignore", RuntimeWarning)
            for k in range(T):
                u = float(omega[k]) if self.u_prev is None else self.u_prev
                imm.predict(u)
                imm.update(z[k].reshape(2, 1))
                mu[k] = imm.mu
                xs[k] = imm.x[:, 0]
                self.u_prev = float(omega[k])
        return mu, xs


def time_filterpy(spec: Any, omega: NDArray, z: NDArray) -> Timing:
    """One run of :class:`FilterpyIMM` over ``omega``/``z`` (~1-5 ms per sample; construction not timed)."""
    f = FilterpyIMM(spec)
    return _timed(lambda: f.run(omega, z)[0])


def filterpy_available() -> bool:
    """Whether ``filterpy`` can be imported."""
    try:
        import filterpy.kalman  # noqa: F401
    except ImportError:
        return False
    return True


# --------------------------------------------------------------------------- results


@dataclass(frozen=True)
class StrategyTiming:
    """Timing of one strategy (nine-mode bank).

    Attributes
    ----------
    strategy : str
    reference_us_per_step, fast_us_per_step : float
        Wall time per sample [us] of the NumPy reference and of the numba fast path.
    realtime_factor : float
        Of the fast path: simulated / wall seconds = ``sample_time / fast time per step``.
    reference_realtime_factor : float
    speedup_vs_reference : float
        ``reference_us_per_step / fast_us_per_step``.
    compile_time_s : float
        First call in this process minus a steady call (numba compile or cache load).
    reference_steps, fast_steps : int
        Samples timed.
    max_abs_diff_vs_reference : float
        max ``|mu_fast - mu_reference|`` over the reference slice (the two must agree).
    fast_cpu_us_per_step, reference_cpu_us_per_step : float
        The same timings in CPU time of this process (:func:`time.process_time`).
    pipeline_us_per_step : float
        The default pipeline end to end (module docstring) [us per sample].
    pipeline_realtime_factor : float
    pipeline_over_kernel : float
        ``pipeline_us_per_step / fast_us_per_step`` (to the interacting kernel row, so it
        also holds the difference between the banks).
    pipeline_cpu_us_per_step : float
    pipeline_over_kernel_cpu : float
        The same ratio in CPU time of this process (less sensitive to other load on the machine).
    severity_us_per_step, severity_cpu_us_per_step : float
        The severity row: the streaming severity estimator and prognosis alone
        (:func:`time_severity`, the same data, the same rounds) [us per sample].
    pipeline_severity_us_per_step, pipeline_severity_cpu_us_per_step : float
        The pipeline with severity on (:func:`time_pipeline_severity`) [us per sample].
    pipeline_severity_over_kernel, pipeline_severity_over_kernel_cpu : float
        Pipeline-with-severity / kernel time (wall, CPU), to the interacting kernel row.
    product_kernel_us_per_step, product_kernel_cpu_us_per_step : float
        The product kernel row: the kernel of the bank the pipeline runs, on its measurements
        (:func:`product_kernel_inputs`) [us per sample, wall and CPU].
    product_kernel_realtime_factor : float
    pipeline_over_product_kernel, pipeline_over_product_kernel_cpu : float
        Pipeline / product-kernel time (wall, CPU): the glue around the kernel.  A default
        feature must keep it <= :data:`PIPELINE_BUDGET`.
    pipeline_severity_over_product_kernel, pipeline_severity_over_product_kernel_cpu : float
        Pipeline-with-severity / product-kernel time (wall, CPU): severity may be on by default
        only while this stays <= :data:`PIPELINE_BUDGET`.
    pipeline_novelty_us_per_step, pipeline_novelty_cpu_us_per_step : float
        The pipeline with the novelty test on (``--novelty``; NaN where no thresholds are
        packaged for the strategy) [us per sample].
    pipeline_novelty_over_product_kernel, pipeline_novelty_over_product_kernel_cpu : float
        Its ratio to the product kernel (wall, CPU), under the same rule.
    pipeline_isolation_us_per_step, pipeline_isolation_cpu_us_per_step : float
        The pipeline with the sensor-fault tests on (``--sensor-check``) [us per sample].
    pipeline_isolation_over_product_kernel, pipeline_isolation_over_product_kernel_cpu : float
        Its ratio to the product kernel (wall, CPU), under the same rule.
    """

    strategy: str
    reference_us_per_step: float
    fast_us_per_step: float
    realtime_factor: float
    reference_realtime_factor: float
    speedup_vs_reference: float
    compile_time_s: float
    reference_steps: int
    fast_steps: int
    max_abs_diff_vs_reference: float
    fast_cpu_us_per_step: float = float("nan")
    reference_cpu_us_per_step: float = float("nan")
    pipeline_us_per_step: float = float("nan")
    pipeline_realtime_factor: float = float("nan")
    pipeline_over_kernel: float = float("nan")
    pipeline_cpu_us_per_step: float = float("nan")
    pipeline_over_kernel_cpu: float = float("nan")
    severity_us_per_step: float = float("nan")
    severity_cpu_us_per_step: float = float("nan")
    pipeline_severity_us_per_step: float = float("nan")
    pipeline_severity_cpu_us_per_step: float = float("nan")
    pipeline_severity_over_kernel: float = float("nan")
    pipeline_severity_over_kernel_cpu: float = float("nan")
    product_kernel_us_per_step: float = float("nan")
    product_kernel_cpu_us_per_step: float = float("nan")
    product_kernel_realtime_factor: float = float("nan")
    pipeline_over_product_kernel: float = float("nan")
    pipeline_over_product_kernel_cpu: float = float("nan")
    pipeline_severity_over_product_kernel: float = float("nan")
    pipeline_severity_over_product_kernel_cpu: float = float("nan")
    pipeline_novelty_us_per_step: float = float("nan")
    pipeline_novelty_cpu_us_per_step: float = float("nan")
    pipeline_novelty_over_product_kernel: float = float("nan")
    pipeline_novelty_over_product_kernel_cpu: float = float("nan")
    pipeline_isolation_us_per_step: float = float("nan")
    pipeline_isolation_cpu_us_per_step: float = float("nan")
    pipeline_isolation_over_product_kernel: float = float("nan")
    pipeline_isolation_over_product_kernel_cpu: float = float("nan")


@dataclass(frozen=True)
class BenchResult:
    """Result of :func:`run_benchmark`.

    Attributes
    ----------
    strategies : dict of str to StrategyTiming
    filterpy_us_per_step : float or None
        IMM of nine filterpy EKFs (None without filterpy).
    speedup_vs_filterpy : float or None
        ``filterpy_us_per_step / strategies['imm-ekf'].fast_us_per_step``.
    filterpy_max_abs_diff : float or None
        max ``|mu_filterpy - mu_fast|`` (IMM-EKF) over the filterpy slice (stock filterpy
        likelihood, see :class:`FilterpyIMM`).
    filterpy_exact_max_abs_diff : float or None
        The same with the exact Gaussian likelihood (``FilterpyIMM(exact_likelihood=True)``)
        over the first ``min(filterpy_steps, 300)`` samples: the baseline is the same IMM.
    filterpy_cpu_us_per_step : float or None
        filterpy time per step in CPU time of this process.
    filterpy_steps : int
    seconds : float
        Simulated seconds of data (fast path).
    sample_time_s : float
    repeats : int
    machine : dict
    """

    strategies: dict[str, StrategyTiming]
    filterpy_us_per_step: float | None
    speedup_vs_filterpy: float | None
    filterpy_max_abs_diff: float | None
    filterpy_exact_max_abs_diff: float | None
    filterpy_cpu_us_per_step: float | None
    filterpy_steps: int
    seconds: float
    sample_time_s: float
    repeats: int
    machine: dict[str, Any] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        """JSON form: ``{"strategies": {name: {...}}, "filterpy_us_per_step", "speedup_vs_filterpy", ...}``."""
        return {
            "schema": BENCH_SCHEMA,
            "pipeline_budget": PIPELINE_BUDGET,
            "strategies": {
                k: {f.name: getattr(v, f.name) for f in dataclasses.fields(v) if f.name != "strategy"}
                for k, v in self.strategies.items()
            },  # fmt: skip
            "filterpy_us_per_step": self.filterpy_us_per_step,
            "speedup_vs_filterpy": self.speedup_vs_filterpy,
            "filterpy_max_abs_diff": self.filterpy_max_abs_diff,
            "filterpy_exact_max_abs_diff": self.filterpy_exact_max_abs_diff,
            "filterpy_cpu_us_per_step": self.filterpy_cpu_us_per_step,
            "filterpy_steps": self.filterpy_steps,
            "seconds": self.seconds,
            "sample_time_s": self.sample_time_s,
            "repeats": self.repeats,
            "machine": self.machine,
        }

    def to_pandas(self) -> pd.DataFrame:
        """One row per strategy (plus ``filterpy-imm-ekf`` when measured)."""
        rows = [dataclasses.asdict(v) for v in self.strategies.values()]
        df = pd.DataFrame(rows)
        if self.filterpy_us_per_step is not None:
            df["fast_vs_filterpy"] = self.filterpy_us_per_step / df["fast_us_per_step"]
        return df

    def table(self) -> str:
        """Plain-text table of the timings and their ratios."""
        lines = [
            f"{self.seconds:g} s of 10 kHz data (test1, 9 conditions), 9 modes, best of {self.repeats}; "
            f"{self.machine.get('cpu', '?')}, 1 thread",
            f"{'strategy':<14}{'reference':>12}{'fast':>10}{'ref/fast':>10}{'RTF fast':>10}{'RTF ref':>9}"
            f"{'compile':>9}{'fast CPU':>10}",
            f"{'':<14}{'[us/step]':>12}{'[us/step]':>10}{'':>10}{'[x]':>10}{'[x]':>9}{'[s]':>9}{'[us/step]':>10}",
        ]
        for name, v in self.strategies.items():
            lines.append(
                f"{name:<14}{v.reference_us_per_step:>12.1f}{v.fast_us_per_step:>10.2f}{v.speedup_vs_reference:>10.0f}"
                f"{v.realtime_factor:>10.1f}{v.reference_realtime_factor:>9.3f}{v.compile_time_s:>9.2f}"
                f"{v.fast_cpu_us_per_step:>10.2f}"
            )
        lines += [
            "",
            f"{'strategy':<14}{'row':<10}{'[us/step]':>10}{'RTF [x]':>10}{'CPU [us]':>10}{'/kernel':>9}"
            f"{'/prod.k':>9}{'CPU/prod.k':>11}",
        ]

        def row(label: str, name: str, us: float, cpu: float, v: StrategyTiming, rule: bool) -> str:
            over = cpu / v.product_kernel_cpu_us_per_step  # the rule in CPU time (wall time counts other load)
            flag = "  OVER BUDGET" if rule and over > PIPELINE_BUDGET else ""
            return (f"{name:<14}{label:<10}{us:>10.2f}{self.sample_time_s / (us * 1e-6):>10.1f}{cpu:>10.2f}"
                    f"{us / v.fast_us_per_step:>9.2f}{us / v.product_kernel_us_per_step:>9.2f}{over:>11.2f}{flag}")  # fmt: skip

        for name, v in self.strategies.items():
            lines.append(row("kernel", name, v.fast_us_per_step, v.fast_cpu_us_per_step, v, False))
            lines.append(row("prod.kern", "", v.product_kernel_us_per_step, v.product_kernel_cpu_us_per_step, v,
                             False))  # fmt: skip
            lines.append(row("pipeline", "", v.pipeline_us_per_step, v.pipeline_cpu_us_per_step, v, True))
            if np.isfinite(v.severity_us_per_step):
                lines.append(row("severity", "", v.severity_us_per_step, v.severity_cpu_us_per_step, v, False))
                lines.append(row("pipe+sev", "", v.pipeline_severity_us_per_step, v.pipeline_severity_cpu_us_per_step,
                                 v, True))  # fmt: skip
            if np.isfinite(v.pipeline_novelty_us_per_step):
                lines.append(row("pipe+nov", "", v.pipeline_novelty_us_per_step, v.pipeline_novelty_cpu_us_per_step,
                                 v, True))  # fmt: skip
            if np.isfinite(v.pipeline_isolation_us_per_step):
                lines.append(row("pipe+iso", "", v.pipeline_isolation_us_per_step,
                                 v.pipeline_isolation_cpu_us_per_step, v, True))  # fmt: skip
        lines += [
            "kernel = the interacting bank on unfiltered measurements (the thesis IMM; the speed floors); "
            "prod.kern = the kernel of the bank the pipeline runs (the product's bank kind, parameters, R and causal "
            "measurements, built beforehand)",
            f"pipeline = the default diagnosis end to end (monitor defaults: chunks of {PIPELINE_CHUNK}, every "
            f"{PIPELINE_DECIMATE}th row kept; no file I/O); a feature may be on by default only while "
            f"pipeline/prod.kern <= {PIPELINE_BUDGET:g} in CPU time (flagged OVER BUDGET)",
        ]
        if any(np.isfinite(v.severity_us_per_step) for v in self.strategies.values()):
            lines.append(
                "severity = the streaming severity estimator and prognosis alone; pipe+sev = the pipeline with "
                "--severity (severity may be on by default only while pipe+sev/prod.kern <= "
                f"{PIPELINE_BUDGET:g})"
            )
        if any(np.isfinite(v.pipeline_isolation_us_per_step) for v in self.strategies.values()):
            lines.append("pipe+nov / pipe+iso = the pipeline with --novelty / --sensor-check (same rule)")
        lines.append("")
        if self.filterpy_us_per_step is not None:
            fp = self.filterpy_us_per_step
            lines.append(
                f"filterpy IMM of 9 EKFs: {fp:.1f} us/step (CPU {self.filterpy_cpu_us_per_step or float('nan'):.1f}; RTF {100.0 / fp * (self.sample_time_s / 1e-4):.3f}x); "
                f"ehafdd fast IMM-EKF is {self.speedup_vs_filterpy:.0f}x faster"
            )
            if self.filterpy_max_abs_diff is not None and self.filterpy_exact_max_abs_diff is not None:
                lines.append(
                    f"  max |mu_filterpy - mu_ehafdd|: {self.filterpy_max_abs_diff:.2g} with filterpy's likelihood "
                    f"(allow_singular drops the position channel), {self.filterpy_exact_max_abs_diff:.1e} with the "
                    "exact likelihood"
                )
            for name, v in self.strategies.items():
                if name != FILTERPY_STRATEGY:
                    lines.append(f"  {name} fast vs filterpy IMM-EKF: {fp / v.fast_us_per_step:.0f}x")
        else:
            lines.append("filterpy not installed: no filterpy baseline")
        return "\n".join(lines)


def run_benchmark(
    seconds: float = 2.0,
    strategies: Sequence[str] = BENCH_STRATEGIES,
    repeats: int = 5,
    reference_steps: int = 300,
    filterpy_steps: int = 1000,
    filterpy: bool | None = None,
    seed: int = 0,
    params: Any = None,
    progress: Callable[[str], None] | None = None,
    severity: bool = True,
    checks: bool = True,
) -> BenchResult:
    """Time every strategy's reference and fast path, and the filterpy IMM, on the same data.

    Parameters
    ----------
    seconds : float
        Simulated seconds of 10 kHz data for the fast path (the whole of it is timed).
    strategies : sequence of str
    repeats : int
        Rounds; in each, every implementation runs once (so that the machine's load
        changes affect all alike); the best round is kept.  The reference and filterpy run
        in the first ``max(1, repeats // 2)`` rounds only.
    reference_steps, filterpy_steps : int
        Length of the slice (from the start of the same data) for the reference and
        filterpy; their time is scaled per step.
    filterpy : bool, optional
        Run the filterpy baseline (default: when importable).  True without filterpy
        raises :class:`~ehafdd.errors.EhafddError`.
    seed : int
        Sensor-noise seed of the simulated data.
    params : EHAParams, optional
    progress : callable, optional
        Called with a short message before each measurement.
    severity : bool
        Also time the severity row and the pipeline with severity on, interleaved in the
        same rounds.
    checks : bool
        Also time the pipeline with the novelty test (where thresholds are packaged for the
        strategy) and with the sensor-fault tests, in the same rounds.

    Returns
    -------
    BenchResult
    """
    from .imm import BankSpec
    from .params import default_params

    p = default_params() if params is None else params
    strategies = [get_strategy(s).name for s in strategies]
    if int(repeats) < 1 or int(reference_steps) < 1 or int(filterpy_steps) < 1:
        raise ParameterError("repeats, reference_steps and filterpy_steps must be >= 1")
    use_fp = filterpy_available() if filterpy is None else bool(filterpy)
    if use_fp and not filterpy_available():
        raise EhafddError("filterpy is not installed (pip install filterpy), or run without the filterpy baseline")
    say = progress or (lambda _m: None)
    say(f"simulating {seconds:g} s of test1 on the rig")
    from .measurements import measurements_from_run

    run = bench_run(seconds, seed=seed, params=p)
    meas = measurements_from_run(run)
    dt = float(p.actuator.sample_time)
    T = meas.omega.shape[0]
    nref = min(int(reference_steps), T)
    nfp = min(int(filterpy_steps), T)
    slow_repeats = max(1, int(repeats) // 2)
    specs = {st: BankSpec(st, p) for st in strategies}
    om = np.ascontiguousarray(meas.omega)
    zs = {st: np.ascontiguousarray(meas.z(sp.kind)) for st, sp in specs.items()}
    specs_fp: Any
    fp_name = FILTERPY_STRATEGY
    if use_fp and fp_name not in specs:
        specs_fp = BankSpec(fp_name, p)
        zs[fp_name] = np.ascontiguousarray(meas.z(specs_fp.kind))
    else:
        specs_fp = specs.get(fp_name)
    fast_names = list(specs) + ([fp_name] if use_fp and fp_name not in specs else [])
    first: dict[str, Timing] = {}
    best: dict[str, list[float]] = {}  # name -> [wall, cpu]
    mus: dict[str, NDArray] = {}

    def keep(name: str, t: Timing, n: int) -> None:
        b = best.setdefault(name, [np.inf, np.inf])
        b[0] = min(b[0], t.wall_s / n)
        b[1] = min(b[1], t.cpu_s / n)
        mus[name] = t.mu

    # first calls: numba compiles or loads its cache; then steady rounds, every implementation once per
    # round, so that a change in the machine's load affects all of them alike (ratios stay meaningful)
    # the product kernel rows: the bank each pipeline runs, on its causal measurements (set-up, not timed)
    say("setting up the product banks and their measurements")
    prod = {st: product_kernel_inputs(st, run, params) for st in specs}
    has_nov = {st: checks and novelty_available(st) for st in specs}
    say(f"first calls of {len(fast_names)} fast paths (numba compiles or loads its cache)")
    for st in fast_names:
        first[st] = time_fast(specs.get(st, specs_fp), om, zs[st])
        if st in specs:
            time_fast(prod[st][0], prod[st][2], prod[st][3], interacting=prod[st][1])
            time_pipeline(st, run.iloc[: min(len(run), 3 * PIPELINE_CHUNK)], params)  # compile / load the caches
            if severity:
                time_pipeline_severity(st, run.iloc[: min(len(run), 3 * PIPELINE_CHUNK)], params)
            if checks:
                head = run.iloc[: min(len(run), 3 * PIPELINE_CHUNK)]
                time_pipeline(st, head, params, sensor_check=True)
                if has_nov[st]:
                    time_pipeline(st, head, params, novelty=True)
    for rnd in range(int(repeats)):
        say(f"round {rnd + 1}/{repeats}: fast path and pipeline {T} steps x {len(fast_names)}"
            + (f", reference {nref} steps" + (f", filterpy {nfp} steps" if use_fp else "")
               if rnd < slow_repeats else ""))  # fmt: skip
        for st in fast_names:
            keep("fast:" + st, time_fast(specs.get(st, specs_fp), om, zs[st]), T)
            if st in specs:
                keep("prod:" + st, time_fast(prod[st][0], prod[st][2], prod[st][3], interacting=prod[st][1]), T)
                keep("pipe:" + st, time_pipeline(st, run, params), T)
                if severity:
                    keep("pipesev:" + st, time_pipeline_severity(st, run, params), T)
                if checks:
                    keep("pipeiso:" + st, time_pipeline(st, run, params, sensor_check=True), T)
                    if has_nov[st]:
                        keep("pipenov:" + st, time_pipeline(st, run, params, novelty=True), T)
            if rnd < slow_repeats and st in specs:
                keep("ref:" + st, time_reference(specs[st], om[:nref], zs[st][:nref]), nref)
        if severity:
            keep("severity", time_severity(run, p), T)
        if use_fp and rnd < slow_repeats:
            assert specs_fp is not None
            keep("filterpy", time_filterpy(specs_fp, om[:nfp], zs[fp_name][:nfp]), nfp)
    out: dict[str, StrategyTiming] = {}
    for st in strategies:
        f_us = best["fast:" + st][0] * 1e6
        r_us = best["ref:" + st][0] * 1e6
        out[st] = StrategyTiming(
            strategy=st,
            reference_us_per_step=r_us,
            fast_us_per_step=f_us,
            realtime_factor=dt / (f_us * 1e-6),
            reference_realtime_factor=dt / (r_us * 1e-6),
            speedup_vs_reference=r_us / f_us,
            compile_time_s=max(first[st].wall_s - best["fast:" + st][0] * T, 0.0),
            reference_steps=nref,
            fast_steps=T,
            max_abs_diff_vs_reference=float(np.max(np.abs(mus["fast:" + st][:nref] - mus["ref:" + st]))),
            fast_cpu_us_per_step=best["fast:" + st][1] * 1e6,
            reference_cpu_us_per_step=best["ref:" + st][1] * 1e6,
            pipeline_us_per_step=best["pipe:" + st][0] * 1e6,
            pipeline_realtime_factor=dt / best["pipe:" + st][0],
            pipeline_over_kernel=best["pipe:" + st][0] / best["fast:" + st][0],
            pipeline_cpu_us_per_step=best["pipe:" + st][1] * 1e6,
            pipeline_over_kernel_cpu=best["pipe:" + st][1] / best["fast:" + st][1],
            product_kernel_us_per_step=best["prod:" + st][0] * 1e6,
            product_kernel_cpu_us_per_step=best["prod:" + st][1] * 1e6,
            product_kernel_realtime_factor=dt / best["prod:" + st][0],
            pipeline_over_product_kernel=best["pipe:" + st][0] / best["prod:" + st][0],
            pipeline_over_product_kernel_cpu=best["pipe:" + st][1] / best["prod:" + st][1],
        )
        if severity:
            ps = best["pipesev:" + st]
            out[st] = dataclasses.replace(
                out[st],
                severity_us_per_step=best["severity"][0] * 1e6,
                severity_cpu_us_per_step=best["severity"][1] * 1e6,
                pipeline_severity_us_per_step=ps[0] * 1e6,
                pipeline_severity_cpu_us_per_step=ps[1] * 1e6,
                pipeline_severity_over_kernel=ps[0] / best["fast:" + st][0],
                pipeline_severity_over_kernel_cpu=ps[1] / best["fast:" + st][1],
                pipeline_severity_over_product_kernel=ps[0] / best["prod:" + st][0],
                pipeline_severity_over_product_kernel_cpu=ps[1] / best["prod:" + st][1],
            )
        for feat in ("novelty", "isolation"):
            key = f"pipe{feat[:3]}:{st}"
            if key in best:
                b, pk = best[key], best["prod:" + st]
                fields: dict[str, Any] = {
                    f"pipeline_{feat}_us_per_step": b[0] * 1e6, f"pipeline_{feat}_cpu_us_per_step": b[1] * 1e6,
                    f"pipeline_{feat}_over_product_kernel": b[0] / pk[0],
                    f"pipeline_{feat}_over_product_kernel_cpu": b[1] / pk[1]}  # fmt: skip
                out[st] = dataclasses.replace(out[st], **fields)
    fp_us = fp_cpu = fp_speed = fp_diff = fp_exact = None
    if use_fp:
        assert specs_fp is not None
        fp_us = best["filterpy"][0] * 1e6
        fp_cpu = best["filterpy"][1] * 1e6
        fp_speed = best["filterpy"][0] / best["fast:" + fp_name][0]
        mu_ekf_fast = mus["fast:" + fp_name]
        fp_diff = float(np.max(np.abs(mus["filterpy"] - mu_ekf_fast[:nfp])))
        nex = min(nfp, 300)
        say(f"filterpy IMM with the exact likelihood, {nex} steps (agreement check)")
        mu_ex = FilterpyIMM(specs_fp, exact_likelihood=True).run(om[:nex], zs[fp_name][:nex])[0]
        fp_exact = float(np.max(np.abs(mu_ex - mu_ekf_fast[:nex])))
    return BenchResult(
        strategies=out,
        filterpy_us_per_step=fp_us,
        speedup_vs_filterpy=fp_speed,
        filterpy_max_abs_diff=fp_diff,
        filterpy_exact_max_abs_diff=fp_exact,
        filterpy_cpu_us_per_step=fp_cpu,
        filterpy_steps=nfp if use_fp else 0,
        seconds=T * dt,
        sample_time_s=dt,
        repeats=int(repeats),
        machine=machine_info(),
    )


_COLD_SNIPPET = """
import time, numpy as np
from ehafdd.imm import BankSpec, IMMRunner
out = {}
for s in %r:
    spec = BankSpec(s)
    m = spec.measurement_dim
    r = IMMRunner(spec)
    t0 = time.perf_counter()
    r.process_measurements(np.zeros(2), np.zeros((2, m)))
    out[s] = time.perf_counter() - t0
print(repr(out))
"""


def cold_compile_time(strategies: Sequence[str] = BENCH_STRATEGIES, timeout_s: float = 600.0) -> dict[str, float]:
    """numba compile time of each strategy's kernel with an empty cache, in a fresh interpreter.

    Runs a subprocess with ``NUMBA_CACHE_DIR`` set to a new temporary folder, so the
    kernels (and the model functions they call) are compiled from scratch; each value
    is the wall time of the first 2-sample call [s].  Strategies sharing a kernel
    (``imm-svsf-fbl`` / ``imm-svsf-vbl``) compile once: the second shows ~0.
    """
    with tempfile.TemporaryDirectory(prefix="ehafdd-numba-cold-") as d:
        env = dict(os.environ, NUMBA_CACHE_DIR=d, NUMBA_NUM_THREADS="1")
        proc = subprocess.run(
            [sys.executable, "-c", _COLD_SNIPPET % (tuple(strategies),)],
            env=env,
            capture_output=True,
            text=True,
            timeout=timeout_s,
            check=False,
        )
    if proc.returncode != 0:
        tail = (proc.stderr.strip().splitlines() or ["?"])[-1]
        raise EhafddError(f"cold-compile subprocess failed: {tail}")
    import ast

    return {str(k): float(v) for k, v in ast.literal_eval(proc.stdout.strip().splitlines()[-1]).items()}


# --------------------------------------------------------------------------- long logs


@dataclass(frozen=True)
class LongLogResult:
    """Result of :func:`long_log_benchmark`.

    Attributes
    ----------
    strategy : str
    source : str
        ``'generate'`` (chunks made on the fly) or ``'parquet'`` (read back with
        :func:`ehafdd.io.iter_log_chunks`).
    samples : int
    simulated_s : float
    wall_s : float
        Whole pipeline (chunk source, validation, measurements, filters, output).
    cpu_s : float
        CPU time of this process over the same span (:func:`time.process_time`; on a
        shared machine the wall time also counts other processes).
    throughput_samples_per_s : float
    realtime_factor : float
    peak_rss_mb : float
        ``ru_maxrss`` of the process at the end [MiB].
    rss_before_mb : float
        ``ru_maxrss`` before the run (interpreter, libraries, the base segment).
    output_rows : int
        Decimated rows written.
    decimate : int
    chunk_rows : int
    final_condition : int or None
    events : int
    parquet_write_s : float
        Time to write the input Parquet (``source='parquet'``; else 0).
    out : str
        Decimated output file.
    """

    strategy: str
    source: str
    samples: int
    simulated_s: float
    wall_s: float
    cpu_s: float
    throughput_samples_per_s: float
    realtime_factor: float
    peak_rss_mb: float
    rss_before_mb: float
    output_rows: int
    decimate: int
    chunk_rows: int
    final_condition: int | None
    events: int
    parquet_write_s: float
    out: str

    def to_dict(self) -> dict[str, Any]:
        """Plain dict (JSON-ready)."""
        return dataclasses.asdict(self)


def _base_segment(base_s: float, seed: int, params: Any) -> pd.DataFrame:
    """``test1`` (nine 1 s conditions) repeated to ``base_s`` seconds on the rig: one period of the tiled log."""
    from .plant import simulate
    from .scenarios import load_scenario

    sc = load_scenario("test1", params=params)
    reps = max(1, int(round(base_s / sc.duration_s)))
    sc = sc.replace(segments=sc.segments * reps, name=f"test1x{reps}")
    run = simulate(sc, plant="rig", seed=seed, params=params).to_pandas(true_state=False)
    return run[["t", "omega_cmd", "position_m", "delta_p_pa", "condition"]]


def tiled_run_chunks(
    base: pd.DataFrame, duration_s: float, chunk_rows: int = 100_000, sample_time: float = 1e-4
) -> Iterator[pd.DataFrame]:
    """Chunks of a long run made by repeating ``base`` end to end, generated on the fly.

    The time column continues (``t = k * sample_time``) and the position of each
    repetition is offset by the net displacement of the previous ones, so the
    position is continuous across the joins; pressure and the input repeat as they are
    (``base`` must span an integer number of input periods so the input is periodic).
    Only one chunk is in memory at a time.
    """
    n_total = int(round(duration_s / sample_time))
    nb = len(base)
    om = base["omega_cmd"].to_numpy(dtype=float)
    x = base["position_m"].to_numpy(dtype=float)
    dp = base["delta_p_pa"].to_numpy(dtype=float)
    cond = base["condition"].to_numpy(dtype=np.int64)
    # displacement per repetition, so that x[0] of the next repetition follows x[-1] by one step
    shift = (x[-1] - x[0]) + (x[-1] - x[-2])
    for lo in range(0, n_total, int(chunk_rows)):
        hi = min(n_total, lo + int(chunk_rows))
        k = np.arange(lo, hi)
        rep, i = np.divmod(k, nb)
        yield pd.DataFrame(
            {
                "t": k * sample_time,
                "omega_cmd": om[i],
                "position_m": x[i] + rep * shift,
                "delta_p_pa": dp[i],
                "condition": cond[i],
            }
        )


def write_tiled_parquet(
    path: str | os.PathLike[str], chunks: Iterator[pd.DataFrame], row_group_rows: int = 1_000_000
) -> int:
    """Write generated chunks to one Parquet file, ``row_group_rows`` rows per row group; returns rows.

    The file is written atomically (:class:`ehafdd._atomic.AtomicWriter`): an exception or a
    kill mid-way leaves no partial file at ``path``.

    Parameters
    ----------
    path : path-like
        Output Parquet file; its folder must exist.
    chunks : iterator of DataFrame
        The row blocks, all with the same columns.
    row_group_rows : int
        Rows per Parquet row group.
    """
    import pyarrow as pa
    import pyarrow.parquet as pq

    out = AtomicWriter(path)
    writer = None
    rows = 0
    buf: list[pd.DataFrame] = []
    nbuf = 0

    def flush() -> None:
        nonlocal writer, rows
        tab = pa.Table.from_pandas(pd.concat(buf, ignore_index=True), preserve_index=False)
        writer = writer or pq.ParquetWriter(out.file, tab.schema)
        writer.write_table(tab, row_group_size=row_group_rows)
        rows += tab.num_rows

    try:
        for ch in chunks:
            buf.append(ch)
            nbuf += len(ch)
            if nbuf >= row_group_rows:
                flush()
                buf, nbuf = [], 0
        if buf:
            flush()
        if writer is not None:  # no chunks: no file, as no writer was opened
            writer.close()
            writer = None
            out.commit()
    finally:
        if writer is not None:
            writer.close()
        if not out.done:
            out.abort()
    return rows


def long_log_benchmark(
    duration_s: float = 3600.0,
    strategy: str = "imm-svsf-vbl",
    source: str = "generate",
    chunk_rows: int = 100_000,
    decimate: int = 100,
    out: str | os.PathLike[str] | None = None,
    workdir: str | os.PathLike[str] | None = None,
    base_s: float = 18.0,
    seed: int = 0,
    params: Any = None,
    on_chunk: Callable[[int], None] | None = None,
) -> LongLogResult:
    """Diagnose a long 10 kHz log in bounded memory and measure throughput and peak RSS.

    The log is ``base_s`` seconds of ``test1`` on the rig simulator (18 s: the nine
    conditions twice, an integer number of input periods) repeated to ``duration_s``
    by :func:`tiled_run_chunks`.  ``source='generate'`` feeds the chunks straight to
    the monitor; ``source='parquet'`` first writes them to a Parquet file (row groups
    of 1 M rows) in ``workdir`` and streams it back with
    :func:`ehafdd.io.iter_log_chunks` (validation included).  The diagnosis is the
    streaming pipeline of ``ehafdd monitor`` (causal measurements, fast path, Schmitt
    decision) writing every ``decimate``-th sample to a Parquet file.

    Returns
    -------
    LongLogResult
    """
    from .monitor import ConditionMonitor, run_monitor
    from .params import default_params

    if source not in ("generate", "parquet"):
        raise ParameterError(f"source must be 'generate' or 'parquet', got {source!r}")
    if not duration_s > 0:
        raise ParameterError(f"duration_s must be > 0, got {duration_s}")
    p = default_params() if params is None else params
    dt = float(p.actuator.sample_time)
    base = _base_segment(base_s, seed, p)
    tmp = tempfile.TemporaryDirectory(prefix="ehafdd-longlog-", dir=workdir)
    try:
        d = Path(tmp.name)
        out_path = Path(out) if out is not None else d / "decimated.parquet"
        write_s = 0.0
        if source == "parquet":
            src = d / "long_log.parquet"
            t0 = time.perf_counter()
            write_tiled_parquet(src, tiled_run_chunks(base, duration_s, chunk_rows, dt))
            write_s = time.perf_counter() - t0
            from .io import iter_log_chunks

            chunks: Any = iter_log_chunks(src, chunk_rows=chunk_rows)
        else:
            chunks = tiled_run_chunks(base, duration_s, chunk_rows, dt)
        del base
        monitor = ConditionMonitor(strategy, params=p, decimate=decimate)
        rss0 = peak_rss_mb()
        t0 = time.perf_counter()
        c0 = time.process_time()
        summary = run_monitor(chunks, monitor, out=out_path, on_chunk=on_chunk)
        wall = time.perf_counter() - t0
        cpu = time.process_time() - c0
        peak = peak_rss_mb()
    finally:
        tmp.cleanup()
    n = summary.samples
    return LongLogResult(
        strategy=strategy,
        source=source,
        samples=n,
        simulated_s=n * dt,
        wall_s=wall,
        cpu_s=cpu,
        throughput_samples_per_s=n / wall,
        realtime_factor=n * dt / wall,
        peak_rss_mb=peak,
        rss_before_mb=rss0,
        output_rows=summary.output_rows,
        decimate=int(decimate),
        chunk_rows=int(chunk_rows),
        final_condition=summary.final_condition,
        events=summary.events,
        parquet_write_s=write_s,
        out=str(out_path) if out is not None else "",
    )
