"""Run data for the identification procedures: canonical columns, lumped-plant runs,
steady-window extraction and the volts <-> pump-speed scale.

Every procedure of :mod:`ehafdd.identify` takes a run as a :class:`pandas.DataFrame`
with the canonical columns of :mod:`ehafdd.plant` / :mod:`ehafdd.io`
(``t, omega_cmd, position_m, delta_p_pa`` and, optionally, ``velocity_m_s``,
``leak_volts``, ``friction_volts``, ``condition``), so it works the same on simulated
runs and on real logs.  Velocity is taken from ``velocity_m_s`` when present, else
differentiated from ``position_m``.

Motor command scale (Section 4.1, GUIDE section 3): +-10 V = +-3000 RPM, i.e.
:data:`RAD_S_PER_VOLT` = 3000 * 2 pi / 60 / 10 = 31.416 rad/s per volt.
"""

from __future__ import annotations

from collections.abc import Sequence

import numba
import numpy as np
import pandas as pd
from numpy.typing import ArrayLike, NDArray
from scipy import signal as _sig

from ..errors import DataError
from ..model import ModelConfig, step_components
from ..params import MODE_COLUMNS, ActuatorParams, Condition, mode_vector
from ..signals import differentiate

__all__ = [
    "RAD_S_PER_VOLT",
    "STATIC_SETTLE_S",
    "GAIN_SETTLE_S",
    "volts_to_rad_s",
    "rad_s_to_volts",
    "require_columns",
    "velocity_of",
    "lumped_run",
    "steady_windows",
    "run_segments",
]

#: Settling time left out at the start of each constant segment of the static tests (leakage,
#: friction: 3 s segments; Sections 5.2.1, 5.2.2) [s] -- the one default of the library and the CLI.
STATIC_SETTLE_S = 1.5
#: The same for the 3 s constant-input runs of the steady-state gain test (Section 5.3.2.2) [s].
GAIN_SETTLE_S = 2.0

#: Motor command scale: +-10 V = +-3000 RPM [rad/s per V].
RAD_S_PER_VOLT = 3000.0 * 2.0 * np.pi / 60.0 / 10.0


def volts_to_rad_s(volts: ArrayLike) -> NDArray[np.float64]:
    """Motor command [V] -> pump speed [rad/s] (+-10 V = +-3000 RPM)."""
    return np.asarray(volts, dtype=float) * RAD_S_PER_VOLT


def rad_s_to_volts(omega_cmd: ArrayLike) -> NDArray[np.float64]:
    """Pump-speed command [rad/s] -> motor command [V]."""
    return np.asarray(omega_cmd, dtype=float) / RAD_S_PER_VOLT


def require_columns(df: pd.DataFrame, columns: Sequence[str], what: str = "run") -> None:
    """Raise :class:`~ehafdd.errors.DataError` naming the first missing column."""
    if not isinstance(df, pd.DataFrame):
        raise DataError(f"{what}: expected a pandas DataFrame, got {type(df).__name__}")
    for c in columns:
        if c not in df.columns:
            raise DataError(f"{what}: missing column '{c}' (have: {', '.join(map(str, df.columns))})")
        v = df[c].to_numpy()
        if v.dtype.kind in "fc" and not np.all(np.isfinite(v)):
            bad = int(np.argmax(~np.isfinite(v)))
            raise DataError(f"{what}: column '{c}' has NaN/inf (first at row {bad})")
    if len(df) < 3:
        raise DataError(f"{what}: needs at least 3 rows, got {len(df)}")


def sample_time(df: pd.DataFrame) -> float:
    """Sample period of a run from its ``t`` column (must be uniform within 1 %)."""
    t = df["t"].to_numpy(dtype=float)
    d = np.diff(t)
    dt = float(np.median(d))
    if dt <= 0 or np.max(np.abs(d - dt)) > 0.01 * dt + 1e-12:
        raise DataError("run: column 't' must be uniformly sampled and increasing")
    return dt


def velocity_of(df: pd.DataFrame, smooth_s: float | None = None) -> NDArray[np.float64]:
    """Actuator velocity of a run [m/s].

    Parameters
    ----------
    df : DataFrame
        A run; ``velocity_m_s`` is used if present and ``smooth_s`` is None.
    smooth_s : float, optional
        If given, the velocity is the first derivative of a local quadratic fitted to
        ``position_m`` over a window of this length (``scipy.signal.savgol_filter`` with
        ``deriv=1``): robust against encoder quantization.
    """
    if smooth_s is None and "velocity_m_s" in df.columns:
        return df["velocity_m_s"].to_numpy(dtype=float)
    require_columns(df, ["t", "position_m"])
    dt = sample_time(df)
    x = df["position_m"].to_numpy(dtype=float)
    if smooth_s is None:
        return differentiate(x, dt)
    n = max(5, int(round(smooth_s / dt)) | 1)
    if n >= x.shape[0]:
        raise DataError(f"run: smoothing window {smooth_s:g} s is longer than the run")
    return _sig.savgol_filter(x, n, 2, deriv=1, delta=dt)


_step_jit = numba.njit(cache=True)(step_components)


@numba.njit(cache=True)
def _lumped_loop(om, coeffs, x0, Dp, A, M, V0, beta, T, code, nsub):  # noqa: ANN001, ANN202
    n = om.shape[0]
    out = np.empty((n, 4))
    x1, x2, x3, x4 = x0[0], x0[1], x0[2], x0[3]
    for k in range(n):
        out[k, 0] = x1
        out[k, 1] = x2
        out[k, 2] = x3
        out[k, 3] = x4
        c = coeffs[k]
        x1, x2, x3, x4 = _step_jit(
            x1, x2, x3, x4, om[k], c[0], c[1], c[2], c[3], c[4], c[5], c[6], Dp, A, M, V0, beta, T, code, nsub
        )
    return out


def lumped_run(
    omega_cmd: ArrayLike,
    condition: Condition | ArrayLike,
    actuator: ActuatorParams,
    *,
    seed: int | None = 0,
    position_noise_m: float = 0.0,
    pressure_noise_pa: float = 0.0,
    quantization_m: float = 0.0,
    config: ModelConfig | None = None,
    extra: dict[str, ArrayLike] | None = None,
) -> pd.DataFrame:
    """Run the lumped plant (eq. 6-4, the filter model) and return a canonical run.

    The same step function as :func:`ehafdd.model.simulate_lumped`, compiled with numba.

    Parameters
    ----------
    omega_cmd : array_like, shape (T,)
        Pump-speed command [rad/s] per sample (sample time ``actuator.sample_time``).
    condition : Condition or array_like, shape (7,) or (T, 7)
        Coefficients in the order of :data:`~ehafdd.params.MODE_COLUMNS` (per sample allows
        switches; the first five alone mean eq. 6-5).
    actuator : ActuatorParams
    seed : int, optional
        Seed of the measurement noise.
    position_noise_m, pressure_noise_pa : float
        White measurement-noise standard deviations.
    quantization_m : float
        Encoder resolution (0 = none).
    config : ModelConfig, optional
        Discretisation (default: ``ModelConfig()``, the implicit scheme).
    extra : dict, optional
        Further columns to attach (e.g. ``leak_volts``).

    Returns
    -------
    DataFrame
        Columns ``t, omega_cmd, position_m, delta_p_pa``, ``velocity_m_s`` (the true velocity,
        as in :class:`ehafdd.plant.SimulationResult`), ``velocity_diff_m_s`` (differentiated
        from the measured position) and, deprecated, ``velocity_true_m_s`` (= ``velocity_m_s``).
    """
    om = np.ascontiguousarray(np.asarray(omega_cmd, dtype=float))
    if om.ndim != 1 or om.shape[0] < 3:
        raise DataError(f"omega must be a 1-D array of at least 3 samples, got shape {om.shape}")
    c = condition.coefficients() if isinstance(condition, Condition) else mode_vector(condition)
    coeffs = np.ascontiguousarray(np.broadcast_to(c, (om.shape[0], len(MODE_COLUMNS))))
    a = actuator
    config = ModelConfig() if config is None else config
    x = _lumped_loop(
        om,
        coeffs,
        np.zeros(4),
        a.pump_displacement,
        a.piston_area,
        a.mass,
        a.chamber_volume,
        a.bulk_modulus,
        a.sample_time,
        config.code,
        int(config.n_substeps),
    )
    rng = np.random.default_rng(seed)
    pos = x[:, 0] + (rng.normal(0.0, position_noise_m, om.shape[0]) if position_noise_m > 0 else 0.0)
    if quantization_m > 0:
        pos = np.round(pos / quantization_m) * quantization_m
    dp = x[:, 3] + (rng.normal(0.0, pressure_noise_pa, om.shape[0]) if pressure_noise_pa > 0 else 0.0)
    t = np.arange(om.shape[0]) * a.sample_time
    df = pd.DataFrame(
        {
            "t": t,
            "omega_cmd": om,
            "position_m": pos,
            "delta_p_pa": dp,
            "velocity_m_s": x[:, 1],
            "velocity_diff_m_s": differentiate(pos, a.sample_time),
            "velocity_true_m_s": x[:, 1],
        }
    )
    for k, v in (extra or {}).items():
        df[k] = np.broadcast_to(np.asarray(v), (om.shape[0],))
    return df


def run_segments(
    df: pd.DataFrame,
    keys: Sequence[str] = ("omega_cmd", "leak_volts", "friction_volts"),
    segment_s: float | None = None,
) -> NDArray:
    """Segment labels (T,): a new segment starts wherever any of ``keys`` (those present) changes
    and, with ``segment_s``, also every ``segment_s`` seconds from the start (for logs that do not
    record the valve commands but follow a fixed-duration protocol)."""
    present = [k for k in keys if k in df.columns]
    if not present and segment_s is None:
        raise DataError("run: none of the segment columns " + ", ".join(keys) + " present")
    change = np.zeros(len(df) - 1, dtype=bool)
    if present:
        vals = df[present].to_numpy(dtype=float)
        change |= np.any(vals[1:] != vals[:-1], axis=1)
    if segment_s is not None:
        if segment_s <= 0:
            raise DataError(f"segment_s must be > 0, got {segment_s}")
        t = df["t"].to_numpy(dtype=float)
        block = np.floor((t - t[0]) / segment_s + 1e-9)
        change |= block[1:] != block[:-1]
    return np.concatenate([[0], np.cumsum(change)])


def steady_windows(
    df: pd.DataFrame,
    settle_s: float = STATIC_SETTLE_S,
    min_window_s: float = 0.5,
    keys: Sequence[str] = ("omega_cmd", "leak_volts", "friction_volts"),
    ripple_window_s: float = 0.01,
    ripple_rel: float = 0.05,
    ripple_abs_pa: float = 2e4,
    segment_s: float | None = None,
) -> pd.DataFrame:
    """Steady operating points of a run made of constant-input segments.

    Each segment in which the input (and valve commands, if logged) is constant is
    trimmed by ``settle_s`` at its start; on the rest, velocity is the least-squares
    slope of position against time (robust to encoder quantization) and the
    differential pressure is the mean.  Sections 5.2.1, 5.2.2, 5.3.2.2.

    A point is marked ``steady`` when the standard deviation of its pressure, moving-averaged
    over ``ripple_window_s`` (which removes sensor noise), is below
    ``ripple_rel * |dP| + ripple_abs_pa``: this rejects limit cycles, e.g. the stick-slip of
    the minor-friction lumped model (a2 < 0) at 15.58 rad/s.  ``segment_s`` adds fixed-length
    segment boundaries (see :func:`run_segments`).

    Returns
    -------
    DataFrame
        One row per segment long enough: ``omega_cmd`` (mean command [rad/s]), ``volts, velocity_m_s,
        delta_p_pa, delta_p_std_pa, delta_p_ripple_pa, steady, t_start, t_stop``, the valve columns
        when present and, deprecated, ``omega_rad_s`` (= ``omega_cmd``).
    """
    require_columns(df, ["t", "omega_cmd", "position_m", "delta_p_pa"])
    seg = run_segments(df, keys, segment_s)
    t = df["t"].to_numpy(dtype=float)
    x = df["position_m"].to_numpy(dtype=float)
    dp = df["delta_p_pa"].to_numpy(dtype=float)
    om = df["omega_cmd"].to_numpy(dtype=float)
    rows = []
    bounds = np.flatnonzero(np.diff(seg)) + 1
    starts = np.concatenate([[0], bounds])
    stops = np.concatenate([bounds, [len(df)]])
    for s0, s1 in zip(starts, stops, strict=True):
        t0 = t[s0] + settle_s
        m = slice(int(np.searchsorted(t, t0)), s1)
        tt = t[m]
        if tt.size < 3 or tt[-1] - tt[0] < min_window_s:
            continue
        slope = np.polyfit(tt - tt[0], x[m], 1)[0]
        nav = max(1, int(round(ripple_window_s / (tt[1] - tt[0]))))
        dpm = dp[m]
        ripple = float(np.std(np.convolve(dpm, np.ones(nav) / nav, mode="valid"))) if dpm.size > nav else 0.0
        row = {
            "omega_cmd": float(np.mean(om[m])),
            "omega_rad_s": float(np.mean(om[m])),
            "volts": float(np.mean(om[m]) / RAD_S_PER_VOLT),
            "velocity_m_s": float(slope),
            "delta_p_pa": float(np.mean(dp[m])),
            "delta_p_std_pa": float(np.std(dp[m])),
            "delta_p_ripple_pa": ripple,
            "steady": bool(ripple <= ripple_rel * abs(float(np.mean(dpm))) + ripple_abs_pa),
            "t_start": float(tt[0]),
            "t_stop": float(tt[-1]),
        }
        for k in ("leak_volts", "friction_volts", "condition"):
            if k in df.columns:
                row[k] = df[k].to_numpy()[s0]
        rows.append(row)
    if not rows:
        raise DataError(f"run: no constant-input segment longer than settle {settle_s:g} s + window {min_window_s:g} s")
    return pd.DataFrame(rows)
