r"""Frequency-domain initial tests: ETFE and bandwidth (Section 5.3.2.3, Table 5-8) and the
input mean / amplitude linearity tests (Section 5.3.2.4).

ETFE
    :math:`\hat G(e^{j\omega}) = \hat\Phi_{uy}(\omega) / \hat\Phi_{uu}(\omega)`: Welch
    cross- and auto-spectra with a Hamming window (``scipy.signal.csd`` / ``welch``); the
    Hamming-windowed averaging plays the role of the thesis's 128-size Hamming smoothing.
    Input: motor command in volts (omega_cmd / 31.416); output: actuator velocity.
    Signals are first decimated (``scipy.signal.decimate``, zero-phase FIR) to ``fs_hz``.
Bandwidth
    The frequency at which ``|G|`` first falls 3 dB below its low-frequency level (median of
    ``|G|`` over ``ref_band_hz``), log-interpolated between bins.
Linearity
    ETFEs of chirps at several means (fixed amplitude) or several amplitudes (fixed mean);
    the system is taken as linear over the set when the bandwidths agree within
    ``rel_tol`` and the low-frequency gains within ``rel_tol``.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pandas as pd
from numpy.typing import ArrayLike, NDArray
from scipy import signal as _sig

from .._atomic import save_figure
from ..errors import DataError, SignalError
from .runs import RAD_S_PER_VOLT, require_columns, sample_time, velocity_of

__all__ = [
    "FrequencyResponse",
    "etfe",
    "bandwidth_hz",
    "frequency_response",
    "LinearityResult",
    "linearity",
    "chirp_input",
    "decimate_to",
    "CHIRP_DESIGN",
]

#: Table 5-7 chirp mean and amplitude [V] per condition (condition 9 is missing in the
#: thesis, errata A17: the centre and half-width of its Table 5-6 region, 6 +- 2 V, is used).
CHIRP_DESIGN: dict[int, tuple[float, float]] = {
    1: (5.0, 4.0),
    2: (6.0, 3.0),
    3: (6.5, 2.5),
    4: (3.0, 2.0),
    5: (2.5, 1.5),
    6: (5.5, 2.5),
    7: (5.0, 2.0),
    8: (6.5, 2.5),
    9: (6.0, 2.0),
}


def decimate_to(x: ArrayLike, fs_in_hz: float, fs_hz: float) -> NDArray[np.float64]:
    """Zero-phase decimation of ``x`` from ``fs_in_hz`` to ``fs_hz`` (integer ratio)."""
    q = fs_in_hz / fs_hz
    qi = int(round(q))
    if qi < 1 or abs(q - qi) > 1e-6 * q:
        raise SignalError(f"decimation needs an integer ratio; {fs_in_hz:g} Hz -> {fs_hz:g} Hz is {q:g}")
    a = np.asarray(x, dtype=float)
    if qi == 1:
        return a.copy()
    out = a
    # decimate in stages of at most 10 (scipy's advice for FIR decimation)
    while qi > 1:
        step = 10 if qi % 10 == 0 else qi
        out = _sig.decimate(out, step, ftype="fir", zero_phase=True)
        qi //= step
    return out


@dataclass(frozen=True)
class FrequencyResponse:
    """An empirical transfer-function estimate.

    Attributes
    ----------
    freq_hz : ndarray, shape (F,)
    response : ndarray, shape (F,), complex
        G(e^{j 2 pi f / fs}).
    coherence : ndarray, shape (F,)
        Magnitude-squared coherence.
    fs_hz : float
    label : str
    """

    freq_hz: NDArray[np.float64]
    response: NDArray[np.complex128]
    coherence: NDArray[np.float64]
    fs_hz: float
    label: str = ""

    @property
    def magnitude_db(self) -> NDArray[np.float64]:
        """20 log10 ``|G|``."""
        return 20.0 * np.log10(np.abs(self.response) + 1e-300)

    def bandwidth_hz(self, ref_band_hz: tuple[float, float] = (0.2, 2.0)) -> float:
        """-3 dB bandwidth (see :func:`bandwidth_hz`)."""
        return bandwidth_hz(self.freq_hz, np.abs(self.response), ref_band_hz)

    def low_frequency_gain(self, ref_band_hz: tuple[float, float] = (0.2, 2.0)) -> float:
        """Median ``|G|`` over ``ref_band_hz``."""
        return _ref_gain(self.freq_hz, np.abs(self.response), ref_band_hz)

    def to_pandas(self) -> pd.DataFrame:
        """freq_hz, magnitude_db, phase_deg, coherence."""
        return pd.DataFrame(
            {
                "freq_hz": self.freq_hz,
                "magnitude_db": self.magnitude_db,
                "phase_deg": np.degrees(np.unwrap(np.angle(self.response))),
                "coherence": self.coherence,
            }
        )

    def plot(self, ax: Any = None, f_max_hz: float | None = None, min_coherence: float = 0.5, **kw: Any) -> Any:
        """Bode magnitude on ``ax`` (created if None), bins with coherence >= ``min_coherence`` only."""
        import matplotlib.pyplot as plt

        if ax is None:
            _, ax = plt.subplots(figsize=(7, 4))
        m = (self.freq_hz > 0) & (self.coherence >= min_coherence)
        if f_max_hz is not None:
            m &= self.freq_hz <= f_max_hz
        ax.semilogx(self.freq_hz[m], self.magnitude_db[m], label=self.label or None, **kw)
        ax.set_xlabel("frequency [Hz]")
        ax.set_ylabel("|G| [dB]")
        ax.grid(True, which="both", alpha=0.3)
        return ax


def _ref_gain(freq: NDArray, mag: NDArray, band: tuple[float, float]) -> float:
    m = (freq >= band[0]) & (freq <= band[1])
    if not m.any():
        m = freq > 0
        m[np.flatnonzero(m)[3:]] = False
    if not m.any():
        raise SignalError("frequency response has no bins in the reference band")
    return float(np.median(mag[m]))


def bandwidth_hz(freq_hz: ArrayLike, magnitude: ArrayLike, ref_band_hz: tuple[float, float] = (0.2, 2.0)) -> float:
    """Frequency where ``|G|`` first drops 3 dB below its low-frequency level [Hz].

    Parameters
    ----------
    freq_hz, magnitude : array_like, shape (F,)
        Increasing frequencies and ``|G|`` (linear).
    ref_band_hz : (float, float)
        Band whose median ``|G|`` is the low-frequency level.

    Returns
    -------
    float
        Log-interpolated crossing; ``nan`` if ``|G|`` never drops 3 dB.
    """
    f = np.asarray(freq_hz, dtype=float)
    mag = np.asarray(magnitude, dtype=float)
    g0 = _ref_gain(f, mag, ref_band_hz)
    level = g0 / np.sqrt(2.0)
    above = f > ref_band_hz[1]
    idx = np.flatnonzero(above & (mag < level))
    if idx.size == 0:
        return float("nan")
    i = int(idx[0])
    if i == 0 or f[i - 1] <= 0:
        return float(f[i])
    # interpolate in log-magnitude against log-frequency
    y0, y1 = np.log(mag[i - 1]), np.log(mag[i])
    x0, x1 = np.log(f[i - 1]), np.log(f[i])
    yl = np.log(level)
    if y1 == y0:
        return float(f[i])
    return float(np.exp(x0 + (yl - y0) * (x1 - x0) / (y1 - y0)))


def etfe(
    u: ArrayLike, y: ArrayLike, fs_hz: float, nperseg: int = 2048, noverlap: int | None = None, label: str = ""
) -> FrequencyResponse:
    """Empirical transfer-function estimate from input ``u`` to output ``y``.

    Parameters
    ----------
    u, y : array_like, shape (T,)
    fs_hz : float
    nperseg : int
        Hamming-window length (frequency resolution fs / nperseg).
    noverlap : int, optional
        Default nperseg // 2.
    label : str

    Examples
    --------
    >>> rng = np.random.default_rng(0)
    >>> u = rng.normal(size=20000)
    >>> y = 0.5 * u
    >>> G = etfe(u, y, 1000.0, 256)
    >>> bool(np.allclose(np.abs(G.response), 0.5))
    True
    """
    u = np.asarray(u, dtype=float)
    y = np.asarray(y, dtype=float)
    if u.shape != y.shape or u.ndim != 1:
        raise SignalError(f"u and y must be 1-D of equal length, got {u.shape} and {y.shape}")
    if u.size < nperseg:
        raise SignalError(f"signal of {u.size} samples is shorter than the window ({nperseg})")
    kw = dict(fs=fs_hz, window="hamming", nperseg=nperseg, noverlap=noverlap, detrend="constant")
    f, Puy = _sig.csd(u, y, **kw)
    _, Puu = _sig.welch(u, **kw)
    _, Cuy = _sig.coherence(u, y, **kw)
    with np.errstate(divide="ignore", invalid="ignore"):
        G = np.where(Puu > 0, Puy / Puu, np.nan)
    return FrequencyResponse(freq_hz=f, response=G, coherence=Cuy, fs_hz=fs_hz, label=label)


def frequency_response(
    run: pd.DataFrame, fs_hz: float = 1000.0, nperseg: int = 2048, smooth_s: float | None = None, label: str = ""
) -> FrequencyResponse:
    """ETFE from motor command [V] to actuator velocity [m/s] of a run (chirp, PRBS, ...).

    Parameters
    ----------
    run : DataFrame
        ``t, omega_cmd`` and ``velocity_m_s`` or ``position_m``.
    fs_hz : float
        Analysis rate after decimation.
    nperseg : int
        Hamming window length at ``fs_hz``.
    smooth_s : float, optional
        Savitzky-Golay velocity window (for quantized positions); default: logged velocity.
    """
    require_columns(run, ["t", "omega_cmd"])
    fs_in = 1.0 / sample_time(run)
    u = decimate_to(run["omega_cmd"].to_numpy(dtype=float) / RAD_S_PER_VOLT, fs_in, fs_hz)
    y = decimate_to(velocity_of(run, smooth_s), fs_in, fs_hz)
    return etfe(u, y, fs_hz, nperseg, label=label)


def chirp_input(
    mean_v: float,
    amplitude_v: float,
    f0_hz: float = 0.1,
    f1_hz: float = 60.0,
    duration_s: float = 20.0,
    dt: float = 1e-4,
) -> NDArray[np.float64]:
    """Linear chirp pump-speed command [rad/s] of Section 5.3.2.3 (``scipy.signal.chirp``)."""
    if duration_s <= 0 or amplitude_v < 0:
        raise SignalError("chirp: duration must be > 0 and amplitude >= 0")
    t = np.arange(int(round(duration_s / dt))) * dt
    v = mean_v + amplitude_v * _sig.chirp(t, f0_hz, duration_s, f1_hz, method="linear", phi=-90.0)
    return v * RAD_S_PER_VOLT


@dataclass(frozen=True)
class LinearityResult:
    """Input mean / amplitude linearity test (Section 5.3.2.4).

    Attributes
    ----------
    table : DataFrame
        One row per test signal: ``label, bandwidth_hz, gain_m_s_per_v``.
    responses : tuple of FrequencyResponse
    bandwidth_spread : float
        (max - min) / median of the bandwidths.
    gain_spread : float
    linear : bool
        Both spreads within ``rel_tol``.
    rel_tol : float
    """

    table: pd.DataFrame
    responses: tuple[FrequencyResponse, ...] = field(repr=False)
    bandwidth_spread: float
    gain_spread: float
    linear: bool
    rel_tol: float

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready summary."""
        return {
            "tests": self.table.to_dict(orient="records"),
            "bandwidth_spread": self.bandwidth_spread,
            "gain_spread": self.gain_spread,
            "linear": self.linear,
            "rel_tol": self.rel_tol,
        }

    def plot(self, path: str | None = None, f_max_hz: float = 100.0) -> Any:
        """Figures 5-8 / 5-9 analogue: overlaid ETFE magnitudes."""
        import matplotlib.pyplot as plt

        fig, ax = plt.subplots(figsize=(7, 4))
        for r in self.responses:
            r.plot(ax, f_max_hz=f_max_hz)
        ax.legend(fontsize=8)
        fig.tight_layout()
        if path:
            save_figure(fig, path, dpi=110)
        return fig


def linearity(
    runs: Mapping[str, pd.DataFrame] | Sequence[tuple[str, pd.DataFrame]], rel_tol: float = 0.1, **kw: Any
) -> LinearityResult:
    """Compare ETFEs of several chirp runs (different means or amplitudes).

    Parameters
    ----------
    runs : mapping label -> run, or sequence of (label, run)
    rel_tol : float
        Allowed relative spread of bandwidth and low-frequency gain.
    **kw
        Passed to :func:`frequency_response`.
    """
    items = list(runs.items()) if isinstance(runs, Mapping) else list(runs)
    if len(items) < 2:
        raise DataError("linearity test needs at least two runs")
    resp = tuple(frequency_response(r, label=str(lbl), **kw) for lbl, r in items)
    bw = np.array([r.bandwidth_hz() for r in resp])
    g = np.array([r.low_frequency_gain() for r in resp])
    table = pd.DataFrame({"label": [str(lbl) for lbl, _ in items], "bandwidth_hz": bw, "gain_m_s_per_v": g})
    bws = float(np.ptp(bw) / np.median(bw)) if np.all(np.isfinite(bw)) else float("inf")
    gs = float(np.ptp(g) / np.median(np.abs(g)))
    return LinearityResult(
        table=table,
        responses=resp,
        bandwidth_spread=bws,
        gain_spread=gs,
        linear=bool(bws <= rel_tol and gs <= rel_tol),
        rel_tol=rel_tol,
    )
