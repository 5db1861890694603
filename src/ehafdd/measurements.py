r"""Filter measurements from a run: z for the EKF (eq. 6-6) and the SVSF (eq. 6-7).

A *run* is a table with the columns written by ``ehafdd simulate``:
``t`` [s], ``omega_cmd`` [rad/s], ``position_m`` [m] and ``delta_p_pa`` [Pa].

* EKF: :math:`z = [x_1, \Delta P]` (eq. 6-6).
* SVSF: :math:`z = [x_1, \dot x_1, \ddot x_1, \Delta P]` (eq. 6-7, H = I4); velocity and
  acceleration come from differentiating the measured position
  (:func:`ehafdd.signals.differentiate`).

Unfiltered and filtered measurements
------------------------------------
``filtered=False`` uses the raw position and pressure and the velocity differentiated
from the raw position.  As in the thesis (Section 6.1: the same R_acc = 7.0039e-4 for
both cases, and "the unfiltered acceleration ... had peak amplitude of 200 m/s^2" is
unusable) the SVSF acceleration channel is *always* the acceleration of the filtered
position.  ``filtered=True`` low-passes position and pressure with the zero-phase
12th-order Butterworth of Section 5.3.3 (:func:`ehafdd.signals.butter_lowpass`) and
differentiates the filtered position.

Cut-off: default :data:`DEFAULT_CUTOFF_HZ` = 55 Hz = 1.1 x 50 Hz (the thesis rule
"10 % above the input frequency content", with 50 Hz taken above the highest closed-loop
bandwidth of Table 5-8, 40 Hz, so that no dynamics the filters model are removed).  It
is an argument everywhere.

Missing samples (``missing='predict'``)
---------------------------------------
A NaN in ``position_m`` or ``delta_p_pa`` is a missing sample.  Rule (chosen so that a
gap never corrupts samples outside the reach of the operators that see it):

* a raw channel is NaN exactly where its input is NaN;
* a *differentiated* channel is NaN wherever its difference stencil touches a missing
  input: central differences (batch) of x at m give NaN velocity at m-1 and m+1 (the
  one-sided edge stencils at the ends) and NaN acceleration at m-2, m, m+2; backward
  differences (streaming) give NaN velocity at m, m+1 and acceleration at m..m+2;
* a *filtered* channel: the Butterworth (an IIR filter) cannot run across NaN, so it
  runs on the gap-filled signal -- linear interpolation between the neighbouring finite
  samples in batch (:func:`fill_missing`), the last finite sample held in streaming
  (causal, carried across chunks; a causal filter starts at the channel's first finite
  sample and is NaN before it) -- and its output is masked (NaN) again at the missing
  samples, then differentiated with the stencil rule above.  Samples next to a
  gap therefore see the filled values through the filter's impulse response (for a few
  missing samples the effect is below the channel's noise; the filters treat the
  masked samples as absent, :func:`ehafdd.filters.base.mask_missing`).

Pressure and position gaps are independent: a dP gap never touches the position,
velocity or acceleration channels and vice versa.

Streaming
---------
:class:`CausalMeasurements` builds the same channels chunk by chunk with causal
operators only: backward differences (:func:`ehafdd.signals.differentiate` with
``scheme='backward'``) and a causal ``sosfilt`` whose internal state ``zi`` is carried
between chunks, so processing a run in chunks of any size gives exactly the output of
one call on the whole run.  The causal Butterworth delays the filtered channels by its
group delay (about 10 ms at 55 Hz for order 12), which the zero-phase batch filter
does not.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import pandas as pd
from numpy.typing import ArrayLike, NDArray
from scipy import signal as _sig

from .channels import JITTER_TOL, RATE_TOL, ChannelLimits, check_channels
from .errors import DataError, ParameterError, SignalError
from .reference import POSITION_NOISE_VAR_M2
from .signals import butter_lowpass, butter_sos, differentiate, measurement_noise_cov

__all__ = [
    "DEFAULT_CUTOFF_HZ",
    "REQUIRED_COLUMNS",
    "Measurements",
    "build_measurements",
    "measurements_from_run",
    "CausalMeasurements",
    "check_run",
    "MEASURED_COLUMNS",
    "fill_missing",
    "CHANNELS",
    "MeasurementModel",
    "MEASUREMENT_MODELS",
    "measurement_model",
    "estimate_measurement_noise",
    "noise_window_mask",
    "command_is_steady",
    "steady_noise_window",
]

#: Default low-pass cut-off [Hz]: 1.1 x 50 Hz (above the 40 Hz highest bandwidth of Table 5-8).
DEFAULT_CUTOFF_HZ = 55.0
#: Columns a run must have.
REQUIRED_COLUMNS = ("t", "omega_cmd", "position_m", "delta_p_pa")
#: Measured channels that may hold NaN (missing samples) with ``missing='predict'``.
MEASURED_COLUMNS = ("position_m", "delta_p_pa")
#: Every channel a measurement model can use, in state order (x1..x4 of eq. 6-4).
CHANNELS = ("position_m", "velocity_m_s", "acceleration_m_s2", "delta_p_pa")


@dataclass(frozen=True)
class MeasurementModel:
    """A linear measurement model z = H x over a subset of :data:`CHANNELS`.

    Parameters
    ----------
    key : str
        Name of the model: selects :meth:`Measurements.z` and the R of the parameter file
        (``filters.measurement_noise_diag.<key>_filtered`` / ``<key>_unfiltered``).
    channels : tuple of str
        Measured channels, a subset of :data:`CHANNELS` in state order; row i of H picks
        the state of ``channels[i]``.
    label : str
        Human-readable description (with the thesis equation).

    References
    ----------
    Thesis eq. (6-6) (z = [x1, dP]) and eq. (6-7) (z = x, H = I4).
    """

    key: str
    channels: tuple[str, ...]
    label: str = ""

    def __post_init__(self) -> None:
        if not self.key or not self.key.isidentifier():
            raise ParameterError(f"measurement model key must be an identifier, got {self.key!r}")
        bad = [c for c in self.channels if c not in CHANNELS]
        if bad or not self.channels:
            raise ParameterError(f"measurement channels must be among {', '.join(CHANNELS)}, got {self.channels!r}")
        idx = [CHANNELS.index(c) for c in self.channels]
        if idx != sorted(set(idx)):
            raise ParameterError(f"measurement channels must be distinct and in state order, got {self.channels!r}")

    @property
    def dim(self) -> int:
        """Number of measured channels m (also the NIS degrees of freedom)."""
        return len(self.channels)

    @property
    def indices(self) -> tuple[int, ...]:
        """Column of each channel in :data:`CHANNELS` (= the state it measures)."""
        return tuple(CHANNELS.index(c) for c in self.channels)

    @property
    def matrix(self) -> NDArray[np.float64]:
        """H, shape (m, 4): row i is the unit vector of state ``indices[i]``."""
        H = np.zeros((self.dim, len(CHANNELS)))
        H[np.arange(self.dim), list(self.indices)] = 1.0
        H.setflags(write=False)
        return H

    def noise_key(self, filtered: bool) -> str:
        """Key of this model's R in the parameter file (``<key>_filtered`` or ``<key>_unfiltered``)."""
        return f"{self.key}_{'filtered' if filtered else 'unfiltered'}"


#: The measurement models of the thesis, by key.
MEASUREMENT_MODELS: dict[str, MeasurementModel] = {
    m.key: m
    for m in (
        MeasurementModel("ekf", ("position_m", "delta_p_pa"), "z = [x1, dP] (eq. 6-6)"),
        MeasurementModel("svsf", CHANNELS, "z = [x1, dx1/dt, d2x1/dt2, dP], H = I4 (eq. 6-7)"),
    )
}


def measurement_model(key: str) -> MeasurementModel:
    """The measurement model named ``key`` (``'ekf'`` or ``'svsf'``).

    Parameters
    ----------
    key : str

    Raises
    ------
    ParameterError
        Unknown key (the message lists the known ones).
    """
    try:
        return MEASUREMENT_MODELS[key]
    except (KeyError, TypeError):
        raise ParameterError(f"measurement model must be one of {', '.join(MEASUREMENT_MODELS)}, got {key!r}") from None


@dataclass(frozen=True)
class Measurements:
    """Inputs and measurements for the mode filters, time-first.

    Attributes
    ----------
    t : ndarray, shape (T,)
        Sample times [s].
    omega : ndarray, shape (T,)
        Pump speed command [rad/s] (the model input u_k of eq. 6-5).
    z_ekf : ndarray, shape (T, 2)
        [position m, dP Pa] (eq. 6-6).
    z_svsf : ndarray, shape (T, 4)
        [position m, velocity m/s, acceleration m/s^2, dP Pa] (eq. 6-7).
    filtered : bool
    cutoff_hz : float
    """

    t: NDArray[np.float64]
    omega: NDArray[np.float64]
    z_ekf: NDArray[np.float64]
    z_svsf: NDArray[np.float64]
    filtered: bool
    cutoff_hz: float

    def z(self, kind: str) -> NDArray[np.float64]:
        """Measurements (T, m) of the measurement model ``kind`` (:data:`MEASUREMENT_MODELS`).

        ``z_svsf`` holds every channel of :data:`CHANNELS`; a model measuring a subset
        gets those columns (``z_ekf`` for ``'ekf'``).
        """
        if kind == "ekf":
            return self.z_ekf
        if kind == "svsf":
            return self.z_svsf
        if kind not in MEASUREMENT_MODELS:
            raise ValueError(f"kind must be one of {', '.join(MEASUREMENT_MODELS)}, got {kind!r}")
        return np.ascontiguousarray(self.z_svsf[:, list(MEASUREMENT_MODELS[kind].indices)])

    def to_pandas(self) -> pd.DataFrame:
        """Table with columns t, omega, position, velocity, acceleration, delta_p."""
        return pd.DataFrame(
            {
                "t": self.t,
                "omega": self.omega,
                "position_m": self.z_svsf[:, 0],
                "velocity_m_s": self.z_svsf[:, 1],
                "acceleration_m_s2": self.z_svsf[:, 2],
                "delta_p_pa": self.z_svsf[:, 3],
            }
        )


def check_run(
    run: pd.DataFrame, sample_time: float | None = None, missing: str = "error", params: Any = None
) -> tuple[NDArray, ...]:
    """Validate a run table and return (t, omega, position, dP) as float arrays.

    Parameters
    ----------
    run : pandas.DataFrame
        Columns :data:`REQUIRED_COLUMNS`.
    sample_time : float, optional
        Expected sample period [s]; refused if the run's differs by more than the tolerance.
    missing : {'error', 'predict'}
        How NaN measurements are treated (below).
    params : EHAParams, optional
        Sets the channel limits of that actuator (its stroke, :func:`ehafdd.channels.stroke_limit`);
        without it, the thesis actuator's.

    ``missing='predict'`` accepts NaN in ``position_m`` and ``delta_p_pa`` (missing
    samples, masked by the filters); inf, and NaN in ``t`` / ``omega_cmd``, still raise.

    Raises
    ------
    DataError
        Missing column, non-finite value (naming the first bad row), non-increasing or
        irregular time, or a sample period different from ``sample_time``.
    """
    fast = _accept_run(run, sample_time, missing, params)
    if fast is not None:
        return fast
    if missing not in ("error", "predict"):
        raise DataError(f"missing must be 'error' or 'predict', got {missing!r}")
    mask_nan = missing == "predict"
    if not isinstance(run, pd.DataFrame):
        raise DataError(f"run must be a pandas DataFrame, got {type(run).__name__}")
    absent = [c for c in REQUIRED_COLUMNS if c not in run.columns]
    if absent:
        raise DataError(f"run is missing column(s) {', '.join(absent)} (need {', '.join(REQUIRED_COLUMNS)})")
    out = []
    for c in REQUIRED_COLUMNS:
        try:
            a = run[c].to_numpy(dtype=float)
        except (TypeError, ValueError):
            raise DataError(f"column {c!r} is not numeric") from None
        bad = np.isinf(a) if (mask_nan and c in MEASURED_COLUMNS) else ~np.isfinite(a)
        if bad.any():
            raise DataError(f"column {c!r} has NaN or inf (first at row {int(np.argmax(bad))})")
        if c in MEASURED_COLUMNS and not np.isfinite(a).any():
            raise DataError(f"column {c!r} has no finite value")
        out.append(a)
    t = out[0]
    if t.shape[0] < 3:
        raise DataError(f"run has {t.shape[0]} samples; need at least 3")
    # one channel rule and one sampling tolerance with the log readers (ehafdd.channels)
    check_channels(dict(zip(REQUIRED_COLUMNS, out, strict=True)), params=params,
                   allow_nan=frozenset(MEASURED_COLUMNS) if mask_nan else frozenset())  # fmt: skip
    dt = np.diff(t)
    if np.any(dt <= 0):
        raise DataError(f"column 't' is not strictly increasing (first at row {int(np.argmax(dt <= 0)) + 1})")
    step = float(np.median(dt))
    hint = f"; resample it (--resample {1 / sample_time:g})" if sample_time else ""
    irregular = np.abs(dt - step) > JITTER_TOL * step
    if irregular.any():
        raise DataError(f"column 't' is irregularly sampled (first at row {int(np.argmax(irregular)) + 1}){hint}")
    if sample_time is not None and abs(step - sample_time) > RATE_TOL * sample_time:
        raise DataError(
            f"column 't': sample period {step:.6g} s differs from the model sample time {sample_time:.6g} s{hint}"
        )
    return tuple(out)


def _accept_run_py(
    t: NDArray, om: NDArray, x: NDArray, dp: NDArray, bounds: NDArray, mask_nan: bool, sample_time: float
) -> bool:  # pragma: no cover - compiled by numba (the NumPy checks of check_run are the reference)
    """One pass over a chunk: True only where every check of :func:`check_run` passes.

    Conservative: finite time and speed; finite position and dP (or NaN with
    ``mask_nan``, at least one finite sample each, never inf); every ``|value|`` within
    ``bounds`` (speed, position, dP); the sample steps within half the jitter tolerance of
    their smallest and, with ``sample_time > 0``, within half the rate tolerance of it.  The
    median step lies between the smallest and the largest, so the median-based checks pass
    too (with a factor of two to spare for rounding).
    """
    n = t.shape[0]
    if n < 3:
        return False
    nx = 0
    nd = 0
    lo = np.inf
    hi = -np.inf
    for i in range(n):
        ti = t[i]
        wi = om[i]
        xi = x[i]
        pi = dp[i]
        if not (np.isfinite(ti) and np.isfinite(wi)) or abs(wi) > bounds[0]:
            return False
        if np.isfinite(xi):
            nx += 1
            if abs(xi) > bounds[1]:
                return False
        elif not (mask_nan and np.isnan(xi)):
            return False
        if np.isfinite(pi):
            nd += 1
            if abs(pi) > bounds[2]:
                return False
        elif not (mask_nan and np.isnan(pi)):
            return False
        if i > 0:
            d = ti - t[i - 1]
            if d < lo:
                lo = d
            if d > hi:
                hi = d
    if nx == 0 or nd == 0 or not lo > 0.0:
        return False
    if hi - lo > 0.5 * _JITTER * lo:
        return False
    if sample_time > 0.0 and (abs(lo - sample_time) > 0.5 * _RATE * sample_time
                              or abs(hi - sample_time) > 0.5 * _RATE * sample_time):  # fmt: skip
        return False
    return True


_JITTER = float(JITTER_TOL)
_RATE = float(RATE_TOL)
_ACCEPT: Any = None
#: Channel bounds of the fast check by parameter set (the set is kept alive with them).
_BOUNDS: dict[int, tuple[Any, NDArray[np.float64]]] = {}


def _channel_bounds(params: Any) -> NDArray[np.float64]:
    """``|value|`` bounds of speed, position and dP (:class:`ehafdd.channels.ChannelLimits`), inf if none."""
    hit = _BOUNDS.get(id(params))
    if hit is not None and hit[0] is params:
        return hit[1]
    lim = ChannelLimits()
    stroke = lim.stroke(params)
    b = [lim.bound(c, stroke) for c in ("omega_cmd", "position_m", "delta_p_pa")]
    out = np.array([np.inf if v is None else float(v[0]) for v in b])
    if len(_BOUNDS) >= 16:
        _BOUNDS.clear()
    _BOUNDS[id(params)] = (params, out)
    return out


def _accept_run(run: Any, sample_time: float | None, missing: str, params: Any) -> tuple[NDArray, ...] | None:
    """The arrays of :func:`check_run` when one compiled pass shows every check passes; else None.

    None sends the run through the NumPy checks, which raise the error (or accept a run
    this conservative pass did not): a run accepted here is one they accept too, with the
    same arrays, so the result never depends on which path ran.
    """
    global _ACCEPT
    if missing not in ("error", "predict") or not isinstance(run, pd.DataFrame):
        return None
    if sample_time is not None and not (np.isfinite(sample_time) and sample_time > 0):
        return None
    try:
        cols = tuple(run[c].to_numpy(dtype=float) for c in REQUIRED_COLUMNS)
    except (KeyError, TypeError, ValueError):
        return None
    if any(a.ndim != 1 or a.shape != cols[0].shape for a in cols):
        return None
    if _ACCEPT is None:
        import numba

        _ACCEPT = numba.njit(cache=True)(_accept_run_py)
    st = 0.0 if sample_time is None else float(sample_time)
    if not _ACCEPT(*cols, _channel_bounds(params), missing == "predict", st):
        return None
    return cols


def build_measurements(
    t: ArrayLike,
    omega: ArrayLike,
    position: ArrayLike,
    delta_p: ArrayLike,
    filtered: bool = False,
    cutoff_hz: float = DEFAULT_CUTOFF_HZ,
    order: int = 12,
) -> Measurements:
    """Batch (zero-phase) measurements of eqs. (6-6)/(6-7).

    Parameters
    ----------
    t, omega, position, delta_p : array_like, shape (T,)
        Uniformly sampled time [s], pump speed [rad/s], position [m], dP [Pa].
    filtered : bool
        Low-pass position and pressure (zero-phase Butterworth) before use.
    cutoff_hz : float
        Butterworth cut-off [Hz].
    order : int
        Butterworth order (12 in the thesis).

    Returns
    -------
    Measurements

    Raises
    ------
    SignalError
        If the run is too short for the zero-phase filter.
    """
    t = np.asarray(t, dtype=float)
    om = np.asarray(omega, dtype=float)
    x_in = np.asarray(position, dtype=float)
    dp_in = np.asarray(delta_p, dtype=float)
    dt = float(np.median(np.diff(t)))
    fs = 1.0 / dt
    # missing samples (NaN): filter / differentiate the linearly interpolated signal, then
    # mask every output sample whose stencil touches a missing input (module docstring)
    x, mx = fill_missing(x_in, "position_m")
    dp, mp = fill_missing(dp_in, "delta_p_pa")
    x_f = butter_lowpass(x, cutoff_hz, fs, order)
    v_f = differentiate(x_f, dt)
    a_f = differentiate(v_f, dt)
    if filtered:
        xp, v, p = x_f, v_f, butter_lowpass(dp, cutoff_hz, fs, order)
    else:
        xp, v, p = x, differentiate(x, dt), dp
    if mx.any() or mp.any():
        nx = np.where(mx, np.nan, 0.0)
        n1 = np.gradient(nx, axis=0, edge_order=2)  # NaN exactly where the central stencil touches one
        xp = np.where(mx, np.nan, xp)
        v = v + n1
        a_f = a_f + np.gradient(n1, axis=0, edge_order=2)
        p = np.where(mp, np.nan, p)
    z_svsf = np.column_stack([xp, v, a_f, p])
    return Measurements(
        t=t,
        omega=om,
        z_ekf=np.column_stack([xp, p]),
        z_svsf=z_svsf,
        filtered=bool(filtered),
        cutoff_hz=float(cutoff_hz),
    )


def measurements_from_run(
    run: pd.DataFrame,
    filtered: bool = False,
    cutoff_hz: float = DEFAULT_CUTOFF_HZ,
    sample_time: float | None = None,
    missing: str = "error",
) -> Measurements:
    """:func:`build_measurements` on a run table (columns :data:`REQUIRED_COLUMNS`).

    ``missing='predict'`` keeps NaN position / dP samples (see the module docstring).

    Raises
    ------
    DataError
        See :func:`check_run`.
    """
    t, om, x, dp = check_run(run, sample_time, missing)
    try:
        return build_measurements(t, om, x, dp, filtered=filtered, cutoff_hz=cutoff_hz)
    except SignalError as exc:
        raise DataError(f"run: {exc}") from None


def fill_missing(y: NDArray, name: str = "signal") -> tuple[NDArray, NDArray]:
    """Linear interpolation over NaN samples (constant beyond the ends) and the NaN mask.

    Used only to run the Butterworth filter and the differences across a gap; the
    interpolated samples are masked again afterwards.

    Raises
    ------
    DataError
        If every sample is NaN.
    """
    miss = np.isnan(y)
    if not miss.any():
        return y, miss
    ok = ~miss
    if not ok.any():
        raise DataError(f"column {name!r} has no finite value")
    k = np.arange(y.shape[0])
    return np.interp(k, k[ok], y[ok]), miss


def _hold_last(y: NDArray, miss: NDArray, start: float) -> NDArray:
    """Replace NaN by the last finite earlier sample (``start`` before the first one)."""
    idx = np.where(miss, -1, np.arange(y.shape[0]))
    np.maximum.accumulate(idx, out=idx)
    return np.where(idx < 0, start, y[np.maximum(idx, 0)])


class CausalMeasurements:
    """Streaming measurements: causal low-pass and backward differences, state carried.

    Parameters
    ----------
    sample_time : float
        Sample period [s].
    filtered : bool
        Use the filtered position/pressure (as :func:`build_measurements`).
    cutoff_hz : float
    order : int
    channels : sequence of str, optional
        The channels of :data:`CHANNELS` the caller reads (default all).  Work that only
        unread channels need is skipped (the causal filter of dP when ``filtered`` is
        False; that of the position when neither ``filtered`` nor the acceleration is
        asked for, the differences when no derived channel is read) and those channels are
        NaN (``z_svsf`` a read-only NaN view when only position and dP are read); the read
        ones are unchanged.

    Notes
    -----
    The filter states start at the steady state of the first sample
    (``sosfilt_zi`` scaled by it), and the backward differences of the first sample
    are zero, so a run that starts at rest gives no start-up transient.

    Examples
    --------
    >>> cm = CausalMeasurements(1e-4)
    >>> x = np.linspace(0, 1e-3, 100)
    >>> a = cm.process(np.zeros(100), x, np.zeros(100))
    >>> a.z_ekf.shape, a.z_svsf.shape
    ((100, 2), (100, 4))
    """

    def __init__(
        self,
        sample_time: float,
        filtered: bool = False,
        cutoff_hz: float = DEFAULT_CUTOFF_HZ,
        order: int = 12,
        channels: tuple[str, ...] | None = None,
    ):
        if not sample_time > 0:
            raise SignalError(f"sample_time must be > 0, got {sample_time}")
        chans = CHANNELS if channels is None else tuple(channels)
        bad = [c for c in chans if c not in CHANNELS]
        if bad:
            raise SignalError(f"channels must be among {', '.join(CHANNELS)}, got {bad}")
        self.channels = chans
        self._need_xf = bool(filtered) or "acceleration_m_s2" in chans
        self._need_dpf = bool(filtered)
        self._need_v = bool(filtered) or "velocity_m_s" in chans or "acceleration_m_s2" in chans
        self.sample_time = float(sample_time)
        self.filtered = bool(filtered)
        self.cutoff_hz = float(cutoff_hz)
        self._sos = butter_sos(cutoff_hz, 1.0 / sample_time, order)
        self._zi: list[NDArray | None] = [None, None]  # sosfilt states (n_sections, 2): position, dP
        self._last: NDArray | None = None  # last [x_raw, x_f, v_raw, v_f] (NaN where missing)
        self._hold = np.zeros(2)  # last finite [x, dP] (causal fill of the filter input)
        self.n_samples = 0

    def _filter(self, c: int, y: NDArray, miss: NDArray) -> NDArray:
        """Causal Butterworth of channel ``c`` (0 position, 1 dP), NaN at missing samples.

        The filter starts (steady state) at the channel's first finite sample; until then
        the output is NaN.  A missing sample is filled with the last finite one for the
        filter only (carried across chunks), so any chunking gives the same output.
        """
        n = y.shape[0]
        zi = self._zi[c]
        if zi is None:
            if miss.all():
                return np.full(n, np.nan)
            f = int(np.argmax(~miss))
            self._zi[c] = _sig.sosfilt_zi(self._sos) * y[f]
            self._hold[c] = y[f]
            out = np.full(n, np.nan)
            out[f:] = self._filter(c, y[f:], miss[f:])
            return out
        yy = y
        if miss.any():
            yy = _hold_last(y, miss, self._hold[c])
            out_ok = ~miss
            if out_ok.any():
                self._hold[c] = y[out_ok][-1]
        else:
            self._hold[c] = y[-1]
        out, self._zi[c] = _sig.sosfilt(self._sos, yy, zi=zi)
        if miss.any():
            out[miss] = np.nan
        return out

    def process(
        self, omega: ArrayLike, position: ArrayLike, delta_p: ArrayLike, t: ArrayLike | None = None
    ) -> Measurements:
        """Measurements of the next chunk (shape (n,) inputs)."""
        om = np.asarray(omega, dtype=float)
        x = np.asarray(position, dtype=float)
        dp = np.asarray(delta_p, dtype=float)
        n = x.shape[0]
        if om.shape != (n,) or dp.shape != (n,):
            raise SignalError(
                f"omega, position and delta_p must have the same length, got {om.shape}, {x.shape}, {dp.shape}"
            )
        tt: NDArray[np.float64] = (
            (self.n_samples + np.arange(n, dtype=np.float64)) * self.sample_time
            if t is None
            else np.asarray(t, dtype=np.float64)
        )
        if n == 0:
            e = np.empty((0, 2))
            return Measurements(tt, om, e, np.empty((0, 4)), self.filtered, self.cutoff_hz)
        if self._last is None:
            self._last = np.array([x[0], x[0], 0.0, 0.0])  # NaN where the first sample is missing
        fast = self._process_fast(om, x, dp, tt)
        if fast is not None:
            return fast
        mx = np.isnan(x)
        mp = np.isnan(dp)
        x_raw = x
        dp_raw = dp
        x_f = self._filter(0, x, mx) if self._need_xf else np.full(n, np.nan)
        dp_f = self._filter(1, dp, mp) if self._need_dpf else np.full(n, np.nan)
        last = self._last
        assert last is not None
        h = self.sample_time
        # missing samples: the filtered position is NaN where its input was missing, so the
        # backward differences are NaN over their stencil (v: k, k+1; a: k..k+2)
        if self._need_v:
            xr_prev = np.concatenate([[last[0]], x_raw[:-1]])
            v_raw = (x_raw - xr_prev) / h
        else:
            v_raw = np.broadcast_to(np.nan, (n,))
        if self._need_xf:
            xf_prev = np.concatenate([[last[1]], x_f[:-1]])
            v_f = (x_f - xf_prev) / h
            vf_prev = np.concatenate([[last[3]], v_f[:-1]])
            a_f = (v_f - vf_prev) / h
        else:
            v_f = a_f = x_f
        self._last = np.array([x_raw[-1], x_f[-1], v_raw[-1], v_f[-1]])
        x, dp = x_raw, dp_raw
        self.n_samples += n
        if self.filtered:
            xp, v, p = x_f, v_f, dp_f
        else:
            xp, v, p = x, v_raw, dp
        return Measurements(
            t=tt,
            omega=om,
            z_ekf=np.column_stack([xp, p]),
            z_svsf=np.column_stack([xp, v, a_f, p]) if self._need_v else np.broadcast_to(np.nan, (n, 4)),
            filtered=self.filtered,
            cutoff_hz=self.cutoff_hz,
        )

    def _process_fast(self, om: NDArray, x: NDArray, dp: NDArray, tt: NDArray) -> Measurements | None:
        """:meth:`process` of a chunk without missing samples in one compiled pass (None: use the NumPy path).

        The same operations in the same order as the NumPy path (the second-order sections
        of :func:`scipy.signal.sosfilt`, then the backward differences), so the same bits;
        tested against it.
        """
        global _CAUSAL
        if _CAUSAL is None:
            import numba

            _CAUSAL = numba.njit(cache=True)(_causal_pass_py)
        n = x.shape[0]
        if np.isnan(x).any() or np.isnan(dp).any():
            return None
        for c, y, need in ((0, x, self._need_xf), (1, dp, self._need_dpf)):
            if need and self._zi[c] is None:  # the filter starts at the steady state of the first sample
                self._zi[c] = _sig.sosfilt_zi(self._sos) * y[0]
        assert self._last is not None
        z_ekf = np.empty((n, 2))
        z_svsf = np.empty((n, 4)) if self._need_v else np.empty((0, 4))
        empty = np.empty((0, 2))
        _CAUSAL(x, dp, self._sos, self._zi[0] if self._need_xf else empty, self._zi[1] if self._need_dpf else empty,
                self._last, self.sample_time, self._need_xf, self._need_dpf, self._need_v, self.filtered, z_ekf,
                z_svsf)  # fmt: skip
        if self._need_xf:
            self._hold[0] = x[-1]
        if self._need_dpf:
            self._hold[1] = dp[-1]
        self.n_samples += n
        return Measurements(
            t=tt,
            omega=om,
            z_ekf=z_ekf,
            z_svsf=z_svsf if self._need_v else np.broadcast_to(np.nan, (n, 4)),
            filtered=self.filtered,
            cutoff_hz=self.cutoff_hz,
        )


def _causal_pass_py(
    x: NDArray, dp: NDArray, sos: NDArray, zx: NDArray, zd: NDArray, last: NDArray, h: float, need_xf: bool,
    need_dpf: bool, need_v: bool, filtered: bool, z_ekf: NDArray, z_svsf: NDArray,
) -> None:  # pragma: no cover - compiled by numba; the NumPy path of CausalMeasurements.process is the reference  # fmt: skip
    """The causal measurements of a chunk without missing samples (:meth:`CausalMeasurements._process_fast`).

    Per sample: the low-pass of position (``zx``) and dP (``zd``) as cascaded second-order
    sections in transposed direct form II (the recursion of :func:`scipy.signal.sosfilt`,
    states updated in place), the backward differences of the raw and the filtered
    position, and the rows of ``z_ekf`` / ``z_svsf``; ``last`` ([x_raw, x_f, v_raw, v_f]
    of the previous sample) is carried in place.
    """
    n = x.shape[0]
    ns = sos.shape[0]
    l0 = last[0]
    l1 = last[1]
    l3 = last[3]
    xf = np.nan
    vr = np.nan
    vf = np.nan
    for i in range(n):
        xi = x[i]
        pi = dp[i]
        xf = np.nan
        pf = np.nan
        if need_xf:
            c = xi
            for s in range(ns):
                y = sos[s, 0] * c + zx[s, 0]
                zx[s, 0] = sos[s, 1] * c - sos[s, 4] * y + zx[s, 1]
                zx[s, 1] = sos[s, 2] * c - sos[s, 5] * y
                c = y
            xf = c
        if need_dpf:
            c = pi
            for s in range(ns):
                y = sos[s, 0] * c + zd[s, 0]
                zd[s, 0] = sos[s, 1] * c - sos[s, 4] * y + zd[s, 1]
                zd[s, 1] = sos[s, 2] * c - sos[s, 5] * y
                c = y
            pf = c
        vr = np.nan
        if need_v:
            vr = (xi - l0) / h
            l0 = xi
        vf = np.nan
        af = np.nan
        if need_xf:
            vf = (xf - l1) / h
            af = (vf - l3) / h
            l1 = xf
            l3 = vf
        if filtered:
            xp = xf
            v = vf
            p = pf
        else:
            xp = xi
            v = vr
            p = pi
        z_ekf[i, 0] = xp
        z_ekf[i, 1] = p
        if need_v:
            z_svsf[i, 0] = xp
            z_svsf[i, 1] = v
            z_svsf[i, 2] = af
            z_svsf[i, 3] = p
    last[0] = x[n - 1]
    last[1] = xf
    last[2] = vr
    last[3] = vf


_CAUSAL: Any = None


#: Samples at the start of causal measurements whose backward differences see the
#: zero-velocity start-up rule (velocity at sample 0, acceleration at samples 0 and 1):
#: left out of a noise estimate.
_CAUSAL_STARTUP = 2


def noise_window_mask(t: ArrayLike, segment_s: tuple[float, float] | None, window_s: float) -> NDArray[np.bool_]:
    """Samples of the eq. (6-8) window: ``start <= t < stop`` of ``segment_s``, or the first ``window_s`` seconds.

    Parameters
    ----------
    t : array_like, shape (T,)
        Sample times [s].
    segment_s : (float, float) or None
        Absolute bounds [s] (the thesis segment 1.1-1.9 s of Test 1); None: the head of the log.
    window_s : float
        Length of the head window [s] (with ``segment_s=None``).

    References
    ----------
    Thesis eq. (6-8), Section 6.1 (the segment of Test 1).
    """
    tt = np.asarray(t, dtype=float)
    if segment_s is None:
        t0 = float(tt[0]) if tt.size else 0.0
        return (tt >= t0) & (tt < t0 + float(window_s))
    return (tt >= float(segment_s[0])) & (tt < float(segment_s[1]))


def command_is_steady(omega: ArrayLike) -> bool:
    """The steadiness test of a pump-speed command over a window: range <= max(10 % of its mean magnitude, 5 rad/s).

    Parameters
    ----------
    omega : array_like
        Command over the window [rad/s] (empty: steady).
    """
    om = np.asarray(omega, dtype=float)
    if om.size == 0:
        return True
    return bool(float(np.ptp(om)) <= max(0.1 * float(np.mean(np.abs(om))), 5.0))


def _stretch_end(om: NDArray[np.float64], i0: int, stop: int) -> int:
    """First index after ``i0`` (up to ``stop``) at which ``om[i0:k + 1]`` fails :func:`command_is_steady`."""
    seg = om[i0:stop]
    hi = np.maximum.accumulate(seg)
    lo = np.minimum.accumulate(seg)
    mean = np.cumsum(np.abs(seg)) / np.arange(1, seg.size + 1)
    bad = (hi - lo) > np.maximum(0.1 * mean, 5.0)
    return i0 + int(np.argmax(bad)) if bad.any() else stop


def steady_noise_window(
    t: ArrayLike,
    omega: ArrayLike,
    window_s: float,
    settle_s: float,
    search_s: float = 10.0,
    min_s: float | None = None,
) -> tuple[tuple[float, float] | None, bool]:
    r"""The head window of eq. (6-8) that skips start-up transients: the first steady stretch of the command.

    The log is cut into *stretches* over which the pump-speed command passes
    :func:`command_is_steady` (a stretch ends at the first sample that would make it fail);
    the log's start counts as a step, since a log may start from rest.  The window is
    ``[a, b)`` with ``a`` = the start of the first stretch that qualifies plus
    ``settle_s`` (the actuator's transient after a step), ``b = min(a + window_s,`` end
    of the stretch``)``; a stretch qualifies when ``b - a >= min_s`` and ``a`` lies within
    the first ``search_s`` seconds of the log.  None when no stretch qualifies (the caller
    then uses the plain head, and the steadiness warning says why).

    The window depends only on the samples before its end, so a stream read up to the
    point where the window is ``final`` gives the same window as the whole log.

    Parameters
    ----------
    t : array_like, shape (T,)
        Sample times [s].
    omega : array_like, shape (T,)
        Pump-speed command [rad/s].
    window_s : float
        Longest window [s].
    settle_s : float
        Skip after the start of a stretch [s].
    search_s : float
        The window must start within this long after the first sample [s].
    min_s : float, optional
        Shortest window [s] (default ``window_s / 2``).

    Returns
    -------
    window : (float, float) or None
        Absolute bounds ``(a, b)`` [s].
    final : bool
        The samples given decide it: more samples of the same log cannot change it.

    References
    ----------
    Thesis eq. (6-8) and Section 6.1 (R on a constant-speed segment of Test 1, after the
    start-up of the run).
    """
    tt = np.asarray(t, dtype=float)
    om = np.asarray(omega, dtype=float)
    if tt.size == 0:
        return None, False
    if om.shape != tt.shape:
        raise DataError(f"omega must have the shape of t {tt.shape}, got {om.shape}")
    w, settle, search = float(window_s), float(settle_s), float(search_s)
    shortest = 0.5 * w if min_s is None else float(min_s)
    t0, t_end = float(tt[0]), float(tt[-1])
    # no window starting within the search can reach past this index
    stop = min(int(np.searchsorted(tt, t0 + search + settle + w, side="right")) + 1, tt.size)
    i0 = 0
    while i0 < stop:
        a = float(tt[i0]) + settle
        if a > t0 + search:
            return None, True
        e = _stretch_end(om, i0, stop)
        if e < stop:  # the stretch ended at t[e]: decided
            b = min(a + w, float(tt[e]))
            if b - a >= shortest:
                return (a, b), True
            i0 = e
            continue
        # steady up to the last sample looked at: the full window, once the data reach its end
        return ((a, a + w), True) if t_end >= a + w else (None, False)
    return None, t_end >= t0 + search


def estimate_measurement_noise(
    run: pd.DataFrame,
    filtered: bool,
    segment_s: tuple[float, float] | None = None,
    detrend: bool = False,
    position_var: float = POSITION_NOISE_VAR_M2,
    causal: bool = False,
    window_s: float = 1.0,
    cutoff_hz: float = DEFAULT_CUTOFF_HZ,
    sample_time: float | None = None,
) -> dict[str, NDArray[np.float64]]:
    """R of eq. (6-8) for the EKF (2x2) and the SVSF (4x4) on a window of a run.

    The one implementation of the data estimate of R: ``reproduce`` (the thesis segment
    1.1-1.9 s of Test 1, channel means removed), the diagnosis benchmark and the product
    default of ``diagnose`` / ``monitor`` (the first ``window_s`` seconds of the log, each
    channel detrended by a least-squares line so that a ramp or a slow input is not taken
    for noise) call it.  The channels are those the filters see: the measurements of
    :func:`measurements_from_run` (zero-phase) or of :class:`CausalMeasurements`
    (``causal=True``; the first samples, whose backward differences start from rest, are
    left out), filtered or not.  Diagonal only, as the thesis's R; the position entry is
    the encoder rule ``position_var`` (resolution squared), not the sample variance of a
    moving piston.  Missing samples (NaN position or dP) and every sample a missing one
    reaches through a difference stencil are left out.

    Parameters
    ----------
    run : DataFrame
        Canonical columns (:data:`REQUIRED_COLUMNS`).
    filtered : bool
        Measurements of the filtered (Butterworth) kind instead of the unfiltered one.
    segment_s : (float, float), optional
        Absolute window [s] (thesis: 1.1 .. 1.9 s of Test 1); default: the first
        ``window_s`` seconds of the run.
    detrend : bool
        Remove a least-squares line per channel instead of its mean.
    position_var : float
        Position entry [m^2] (thesis: (1 um)^2).
    causal : bool
        Causal (streaming) measurements instead of the zero-phase offline ones.
    window_s : float
        Head window [s] when ``segment_s`` is None.
    cutoff_hz : float
        Low-pass cut-off of the filtered measurements [Hz].
    sample_time : float, optional
        Sample period of the causal differences [s] (default: the median step of ``t``;
        the diagnosis passes the parameter file's, as its own causal measurements use).

    Returns
    -------
    dict
        ``{"ekf": (2, 2), "svsf": (4, 4), "svsf_diag": (4,)}``.

    Raises
    ------
    DataError
        Fewer than 2 samples in the window.

    References
    ----------
    Eq. (6-8) and Section 6.1 of the thesis (segment of Figure 6-3, R values; errata A13).
    """
    gaps = any(c in run.columns and bool(run[c].isna().any()) for c in MEASURED_COLUMNS)
    miss = "predict" if gaps else "error"
    if causal:
        t, om, x, dp = check_run(run, missing=miss)
        dt = float(sample_time) if sample_time is not None else (float(np.median(np.diff(t))) if t.size > 1 else 1e-4)
        cm = CausalMeasurements(dt, filtered=filtered, cutoff_hz=cutoff_hz)
        meas = cm.process(om, x, dp, t)
    else:
        meas = measurements_from_run(run, filtered=filtered, cutoff_hz=cutoff_hz, missing=miss)
    z = meas.z_svsf
    sel = noise_window_mask(meas.t, segment_s, window_s)
    if causal:
        sel[:_CAUSAL_STARTUP] = False
    if gaps:  # missing samples (and the derived samples they touch) are left out
        sel &= np.all(np.isfinite(z), axis=1)
    if int(sel.sum()) < 2:
        where = f"{segment_s[0]:g}-{segment_s[1]:g} s" if segment_s is not None else f"the first {window_s:g} s"
        raise DataError(f"R by eq. 6-8: {int(sel.sum())} samples in {where} of the log; need at least 2")
    try:
        full = measurement_noise_cov(z[sel], detrend=detrend)
    except SignalError as exc:
        raise DataError(f"R by eq. 6-8: {exc}") from None
    d = np.diag(full).copy()
    d[0] = position_var
    return {"ekf": np.diag([d[0], d[3]]), "svsf": np.diag(d), "svsf_diag": d}
