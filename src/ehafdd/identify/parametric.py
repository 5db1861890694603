r"""Parametric identification (Sections 5.3.2.5, 5.3.3, 5.3.4, 5.4): system order by
Hankel-matrix SVD and ARX loss, PRBS design, outlier removal and pre-processing,
third-order output-error models and validation RMSE.

Models are in the backward-shift operator :math:`q^{-1}` at the identification period
``dt`` (the thesis never states its period, errata B1; default 1 ms: the 10 kHz rig data
are decimated by 10 because a 3rd-order model at 0.1 ms has all poles within 1e-3 of z = 1).

ARX, eq. of Figure 5-14
    :math:`A(q)y_k = B(q)u_{k-n_k} + e_k`, fitted by linear least squares
    (``numpy.linalg.lstsq``); loss = variance of the one-step prediction error.
OE, Figure 5-16
    :math:`y_k = \frac{B(q)}{F(q)}u_{k-n_k} + e_k` with
    :math:`B = b_0 + \dots + b_{n_b-1}q^{-n_b+1}`, :math:`F = 1 + f_1q^{-1} + \dots + f_{n_f}q^{-n_f}`;
    the simulation error is minimised with ``scipy.optimize.least_squares`` (simulated with
    ``scipy.signal.lfilter``), started from the ARX estimate (unstable ARX roots reflected
    into the unit circle).  Table 5-12's structure is nb = 1, nf = 3, nk = 0
    (:math:`b_0 z^3 / (z^3 + f_1 z^2 + f_2 z + f_3)`).
Hankel SVD (5.3.2.5)
    Singular values of the Hankel matrix :math:`H_{ij} = h_{i+j+1}` of the impulse response
    (the derivative of the velocity step response per volt); the number of dominant values
    is the order.
Outliers (5.3.3)
    A sample whose differences to both neighbours exceed ``k`` standard deviations of the
    first difference (in opposite directions) is replaced by the mean of its neighbours.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pandas as pd
from numpy.typing import ArrayLike, NDArray
from scipy import linalg, optimize
from scipy import signal as _sig

from .._atomic import save_figure
from ..errors import DataError, IdentifiabilityWarning, SignalError
from ..params import ActuatorParams, Condition
from ..signals import butter_lowpass
from .frequency import bandwidth_hz, decimate_to
from .runs import RAD_S_PER_VOLT, lumped_run, require_columns, sample_time, velocity_of

__all__ = [
    "PRBS_DESIGN",
    "VALIDATION_DESIGN",
    "PrbsDesign",
    "prbs_design",
    "prbs_signal",
    "remove_outliers",
    "IdData",
    "preprocess",
    "ArxModel",
    "fit_arx",
    "OrderTest",
    "order_test",
    "hankel_singular_values",
    "OEModel",
    "fit_oe",
    "rmse",
    "physical_model_rmse",
    "validation_steps",
]

#: Table 5-11: input amplitude [V], mean [V], maximum (switching) frequency [Hz].
PRBS_DESIGN: dict[int, tuple[float, float, float]] = {
    1: (3.5, 5.0, 60.0),
    2: (3.5, 5.5, 75.0),
    3: (3.0, 6.0, 90.0),
    4: (2.5, 3.0, 90.0),
    5: (2.0, 2.5, 90.0),
    6: (2.5, 4.5, 90.0),
    7: (2.5, 4.5, 90.0),
    8: (3.0, 6.0, 90.0),
    9: (2.5, 5.5, 120.0),
}
#: Table 5-14: validation PRBS amplitude [V], mean [V], maximum frequency [Hz].
VALIDATION_DESIGN: dict[int, tuple[float, float, float]] = {
    1: (3.5, 5.0, 20.0),
    2: (3.5, 5.5, 25.0),
    3: (3.0, 6.0, 30.0),
    4: (2.5, 3.0, 30.0),
    5: (2.0, 2.5, 30.0),
    6: (2.5, 4.5, 30.0),
    7: (2.5, 4.5, 30.0),
    8: (3.0, 6.0, 30.0),
    9: (2.5, 5.5, 40.0),
}


# --------------------------------------------------------------------------- PRBS


@dataclass(frozen=True)
class PrbsDesign:
    """A maximum-length PRBS input design (Section 5.3.3).

    Attributes
    ----------
    mean_v, amplitude_v : float
        Signal is mean +- amplitude [V].
    clock_hz : float
        Bit rate (the thesis's "maximum frequency": the switching-rate upper bound).
    n_bits : int
        Register length; the sequence repeats every 2**n_bits - 1 bits.
    n_periods : int
    """

    mean_v: float
    amplitude_v: float
    clock_hz: float
    n_bits: int = 10
    n_periods: int = 1

    @property
    def length(self) -> int:
        """Bits per period, 2**n_bits - 1."""
        return 2**self.n_bits - 1

    @property
    def period_s(self) -> float:
        """Duration of one period [s]."""
        return self.length / self.clock_hz

    @property
    def band_hz(self) -> float:
        """Approximate flat-spectrum band: the power spectrum is within 3 dB up to 0.44 clock."""
        return 0.443 * self.clock_hz

    def bits(self, seed: int = 1) -> NDArray[np.int8]:
        """One period of the maximum-length sequence (``scipy.signal.max_len_seq``)."""
        state = np.array([(seed >> i) & 1 for i in range(self.n_bits)], dtype=np.int8)
        if not state.any():
            state[0] = 1
        return _sig.max_len_seq(self.n_bits, state=state)[0]

    def volts(self, dt: float, seed: int = 1) -> NDArray[np.float64]:
        """Sampled input [V] at period ``dt`` (bits held for 1/clock_hz)."""
        b = np.tile(self.bits(seed), self.n_periods).astype(float) * 2.0 - 1.0
        n = int(round(self.n_periods * self.period_s / dt))
        idx = np.minimum((np.arange(n) * dt * self.clock_hz).astype(np.int64), b.size - 1)
        return self.mean_v + self.amplitude_v * b[idx]

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready summary."""
        return {
            "mean_v": self.mean_v,
            "amplitude_v": self.amplitude_v,
            "clock_hz": self.clock_hz,
            "n_bits": self.n_bits,
            "length_bits": self.length,
            "period_s": self.period_s,
            "n_periods": self.n_periods,
            "flat_band_hz": self.band_hz,
        }


def prbs_design(condition: int, validation: bool = False, n_bits: int = 10, n_periods: int = 1) -> PrbsDesign:
    """Table 5-11 (identification) or Table 5-14 (validation) PRBS for ``condition`` 1..9."""
    tab = VALIDATION_DESIGN if validation else PRBS_DESIGN
    if condition not in tab:
        raise DataError(f"condition must be 1..9, got {condition}")
    amp, mean, fmax = tab[condition]
    return PrbsDesign(mean_v=mean, amplitude_v=amp, clock_hz=fmax, n_bits=n_bits, n_periods=n_periods)


def prbs_signal(design: PrbsDesign, dt: float = 1e-4, seed: int = 1) -> NDArray[np.float64]:
    """Pump-speed command [rad/s] of ``design`` sampled at ``dt``."""
    return design.volts(dt, seed) * RAD_S_PER_VOLT


# --------------------------------------------------------------------------- pre-processing


def remove_outliers(x: ArrayLike, k: float = 4.0) -> tuple[NDArray[np.float64], NDArray[np.int64]]:
    """Replace isolated spikes by the mean of their neighbours (Section 5.3.3).

    Parameters
    ----------
    x : array_like, shape (T,)
    k : float
        Threshold in standard deviations of the first difference (robust: 1.4826 MAD).

    Returns
    -------
    cleaned : ndarray, shape (T,)
    index : ndarray
        Indices of the replaced samples.
    """
    a = np.asarray(x, dtype=float).copy()
    if a.ndim != 1 or a.size < 3:
        raise SignalError("outlier removal needs a 1-D signal of at least 3 samples")
    d = np.diff(a)
    sd = 1.4826 * np.median(np.abs(d - np.median(d)))
    if sd == 0:
        sd = float(np.std(d))
    if sd == 0:
        return a, np.array([], dtype=np.int64)
    left = a[1:-1] - a[:-2]
    right = a[1:-1] - a[2:]
    spike = (np.abs(left) > k * sd) & (np.abs(right) > k * sd) & (np.sign(left) == np.sign(right))
    idx = np.flatnonzero(spike) + 1
    a[idx] = 0.5 * (a[idx - 1] + a[idx + 1])
    return a, idx.astype(np.int64)


@dataclass(frozen=True)
class IdData:
    """Pre-processed input/output data for parametric identification.

    Attributes
    ----------
    u : ndarray
        Input [V], mean removed.
    y : ndarray
        Velocity [m/s], mean removed.
    dt : float
        Sample period [s].
    u_mean, y_mean : float
        Removed means (Section 5.3.3: offset from the dead-zone).
    n_outliers : int
    """

    u: NDArray[np.float64] = field(repr=False)
    y: NDArray[np.float64] = field(repr=False)
    dt: float
    u_mean: float
    y_mean: float
    n_outliers: int = 0


def preprocess(
    run: pd.DataFrame,
    cutoff_hz: float | None = None,
    dt_id: float = 1e-3,
    outlier_k: float = 4.0,
    smooth_s: float | None = None,
    trim_s: float = 0.2,
) -> IdData:
    """Section 5.3.3: outlier removal, 12th-order zero-phase Butterworth, mean removal, decimation.

    Parameters
    ----------
    run : DataFrame
        ``t, omega_cmd`` and velocity or position.
    cutoff_hz : float, optional
        Low-pass cut-off (the thesis: 10 % above the highest input frequency); None skips it.
    dt_id : float
        Identification sample period (decimation target).
    outlier_k : float
    smooth_s : float, optional
        Savitzky-Golay velocity window (quantized positions).
    trim_s : float
        Samples at both ends dropped (filter edge effects).
    """
    require_columns(run, ["t", "omega_cmd"])
    dt = sample_time(run)
    v, idx = remove_outliers(velocity_of(run, smooth_s), outlier_k)
    if cutoff_hz is not None:
        v = butter_lowpass(v, cutoff_hz, 1.0 / dt)
    u = run["omega_cmd"].to_numpy(dtype=float) / RAD_S_PER_VOLT
    ud = decimate_to(u, 1.0 / dt, 1.0 / dt_id)
    yd = decimate_to(v, 1.0 / dt, 1.0 / dt_id)
    n = int(round(trim_s / dt_id))
    if ud.size <= 2 * n + 10:
        raise DataError("run too short for identification after trimming")
    ud, yd = ud[n : ud.size - n], yd[n : yd.size - n]
    return IdData(
        u=ud - ud.mean(),
        y=yd - yd.mean(),
        dt=dt_id,
        u_mean=float(ud.mean()),
        y_mean=float(yd.mean()),
        n_outliers=int(idx.size),
    )


# --------------------------------------------------------------------------- ARX and order


@dataclass(frozen=True)
class ArxModel:
    """ARX model A(q) y = B(q) u(k - nk) + e.

    Attributes
    ----------
    a : ndarray
        [1, a1, ..., a_na].
    b : ndarray
        [b0, ..., b_{nb-1}] (applied from delay nk).
    nk : int
    dt : float
    loss : float
        One-step prediction-error variance on the estimation data.
    """

    a: NDArray[np.float64]
    b: NDArray[np.float64]
    nk: int
    dt: float
    loss: float

    def predict(self, u: ArrayLike, y: ArrayLike) -> NDArray[np.float64]:
        """One-step-ahead prediction."""
        X, _ = _arx_regressors(np.asarray(u, float), np.asarray(y, float), len(self.a) - 1, len(self.b), self.nk)
        return X @ np.concatenate([-self.a[1:], self.b])


def _arx_regressors(u: NDArray, y: NDArray, na: int, nb: int, nk: int) -> tuple[NDArray, NDArray]:
    start = max(na, nb + nk - 1)
    n = y.size
    cols = [y[start - i : n - i] for i in range(1, na + 1)]
    cols += [u[start - nk - j : n - nk - j] for j in range(nb)]
    return np.column_stack(cols), y[start:]


def fit_arx(u: ArrayLike, y: ArrayLike, na: int, nb: int, nk: int = 1, dt: float = 1.0) -> ArxModel:
    """Least-squares ARX fit (Figure 5-14 structure)."""
    u = np.asarray(u, dtype=float)
    y = np.asarray(y, dtype=float)
    if na < 0 or nb < 1 or nk < 0:
        raise DataError(f"ARX orders must satisfy na >= 0, nb >= 1, nk >= 0; got {na}, {nb}, {nk}")
    X, target = _arx_regressors(u, y, na, nb, nk)
    theta, *_ = np.linalg.lstsq(X, target, rcond=None)
    e = target - X @ theta
    return ArxModel(a=np.concatenate([[1.0], -theta[:na]]), b=theta[na:], nk=nk, dt=dt, loss=float(np.mean(e * e)))


def hankel_singular_values(impulse: ArrayLike, n_rows: int = 20) -> NDArray[np.float64]:
    """Singular values of the Hankel matrix H_ij = h_{i+j+1} (``scipy.linalg.hankel``, ``svdvals``)."""
    h = np.asarray(impulse, dtype=float)
    if h.size < 2 * n_rows + 1:
        raise SignalError(f"impulse response of {h.size} samples too short for a {n_rows}-row Hankel matrix")
    H = linalg.hankel(h[1 : n_rows + 1], h[n_rows : 2 * n_rows])
    return linalg.svdvals(H)


@dataclass(frozen=True)
class OrderTest:
    """System-order test of Section 5.3.2.5.

    Attributes
    ----------
    singular_values : ndarray
        Hankel singular values of the impulse response (Figure 5-10), normalised by the largest.
    arx_loss : DataFrame
        ``order, loss, validation_loss`` for ARX models na = nb = order (Figure 5-11).
    hankel_order : int
        Number of singular values above ``sv_tol``.
    arx_order : int
        Smallest order n whose successor improves the validation loss by less than the factor
        ``drop_ratio`` (loss(n) / loss(n+1) < drop_ratio): the last significant drop.
    """

    singular_values: NDArray[np.float64]
    arx_loss: pd.DataFrame
    hankel_order: int
    arx_order: int

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready summary."""
        return {
            "singular_values": [float(s) for s in self.singular_values[:10]],
            "hankel_order": self.hankel_order,
            "arx_loss": self.arx_loss.to_dict(orient="records"),
            "arx_order": self.arx_order,
        }

    def plot(self, path: str | None = None) -> Any:
        """Figures 5-10 and 5-11 analogue."""
        import matplotlib.pyplot as plt

        fig, ax = plt.subplots(1, 2, figsize=(10, 4))
        k = min(10, self.singular_values.size)
        ax[0].semilogy(np.arange(1, k + 1), self.singular_values[:k], "o-")
        ax[0].set_xlabel("singular value index")
        ax[0].set_ylabel("normalised singular value")
        ax[1].semilogy(self.arx_loss["order"], self.arx_loss["validation_loss"], "o-", label="validation")
        ax[1].semilogy(self.arx_loss["order"], self.arx_loss["loss"], "s--", label="estimation")
        ax[1].set_xlabel("ARX order")
        ax[1].set_ylabel("prediction-error variance")
        ax[1].legend()
        fig.tight_layout()
        if path:
            save_figure(fig, path, dpi=110)
        return fig


def order_test(
    data: IdData,
    impulse: ArrayLike,
    orders: range = range(1, 11),
    nk: int = 1,
    sv_tol: float = 0.01,
    drop_ratio: float = 1.5,
    n_rows: int = 20,
) -> OrderTest:
    """Hankel SVD of ``impulse`` and ARX orders 1..10 on ``data`` (first half fits, second validates).

    Use data that still carry their measurement noise (no low-pass, decimation only): on
    heavily smoothed data the ARX loss keeps falling with the order (it fits the filter) and
    shows no plateau.

    Parameters
    ----------
    data : IdData
    impulse : array_like
        Impulse response samples at ``data.dt``.
    orders : range
    nk : int
    sv_tol : float
        Normalised singular values above this count toward the Hankel order.
    drop_ratio : float
        Loss-improvement factor below which an extra order is insignificant.
    n_rows : int
    """
    sv = hankel_singular_values(impulse, n_rows)
    sv = sv / sv[0]
    half = data.u.size // 2
    rows = []
    for n in orders:
        m = fit_arx(data.u[:half], data.y[:half], n, n, nk, data.dt)
        X, target = _arx_regressors(data.u[half:], data.y[half:], n, n, nk)
        e = target - X @ np.concatenate([-m.a[1:], m.b])
        rows.append({"order": n, "loss": m.loss, "validation_loss": float(np.mean(e * e))})
    tab = pd.DataFrame(rows)
    vl = tab["validation_loss"].to_numpy()
    small = np.flatnonzero(vl[:-1] / np.maximum(vl[1:], 1e-300) < drop_ratio)
    arx_order = int(tab["order"].iloc[small[0]]) if small.size else int(tab["order"].iloc[-1])
    return OrderTest(singular_values=sv, arx_loss=tab, hankel_order=int((sv > sv_tol).sum()), arx_order=arx_order)


def impulse_from_step(
    run: pd.DataFrame,
    step_v: float,
    dt_id: float = 1e-3,
    smooth_s: float | None = None,
    t_step: float = 0.0,
    duration_s: float = 0.3,
) -> NDArray[np.float64]:
    """Impulse response per volt: the difference of the velocity step response (Section 5.3.2.5)."""
    require_columns(run, ["t", "omega_cmd"])
    dt = sample_time(run)
    v = decimate_to(velocity_of(run, smooth_s), 1.0 / dt, 1.0 / dt_id)
    k0 = int(round(t_step / dt_id))
    seg = v[k0 : k0 + int(round(duration_s / dt_id)) + 1] - v[max(k0 - 1, 0)]
    return np.diff(seg, prepend=0.0) / step_v


# --------------------------------------------------------------------------- OE


def _reflect_unstable(f: NDArray) -> NDArray:
    r = np.roots(f)
    if r.size and np.any(np.abs(r) >= 1):
        r = np.where(np.abs(r) >= 1, 0.99 / np.conj(r) * np.abs(r) / np.maximum(np.abs(r), 1e-12), r)
        return np.real(np.poly(r))
    return f


@dataclass(frozen=True)
class OEModel:
    """Output-error model y = B(q)/F(q) u(k - nk) (Figure 5-16).

    Attributes
    ----------
    b : ndarray
        [b0, ..., b_{nb-1}].
    f : ndarray
        [1, f1, ..., f_nf].
    nk : int
    dt : float
    rmse : float
        Simulation RMSE on the estimation data [m/s].
    u_mean, y_mean : float
        Operating point removed before estimation.
    """

    b: NDArray[np.float64]
    f: NDArray[np.float64]
    nk: int
    dt: float
    rmse: float = float("nan")
    u_mean: float = 0.0
    y_mean: float = 0.0

    @property
    def numerator(self) -> NDArray[np.float64]:
        """B with nk leading zeros, in q^-1 (``lfilter`` convention)."""
        return np.concatenate([np.zeros(self.nk), self.b])

    def simulate(self, u: ArrayLike) -> NDArray[np.float64]:
        """Simulated output for input ``u`` (zero initial conditions)."""
        return _sig.lfilter(self.numerator, self.f, np.asarray(u, dtype=float))

    @property
    def poles(self) -> NDArray[np.complex128]:
        """Roots of F in z."""
        return np.asarray(np.roots(self.f), dtype=complex)

    @property
    def stable(self) -> bool:
        """All poles strictly inside the unit circle."""
        return bool(np.all(np.abs(self.poles) < 1.0))

    @property
    def dc_gain(self) -> float:
        """B(1)/F(1) [m/s/V]."""
        return float(np.sum(self.b) / np.sum(self.f))

    def dlti(self) -> _sig.dlti:
        """``scipy.signal.dlti`` in z (numerator and denominator padded to equal length)."""
        num = self.numerator
        n = max(num.size, self.f.size)
        return _sig.dlti(np.pad(num, (0, n - num.size)), np.pad(self.f, (0, n - self.f.size)), dt=self.dt)

    def bandwidth_hz(self) -> float:
        """-3 dB bandwidth of the model's frequency response."""
        w, h = _sig.freqz(self.numerator, self.f, worN=4096, fs=1.0 / self.dt)
        return bandwidth_hz(w, np.abs(h), (w[1], min(2.0, w[-1] / 10)))

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready summary."""
        return {
            "b": [float(x) for x in self.b],
            "f": [float(x) for x in self.f],
            "nk": self.nk,
            "dt_s": self.dt,
            "poles": [[float(p.real), float(p.imag)] for p in self.poles],
            "stable": self.stable,
            "dc_gain_m_s_per_v": self.dc_gain,
            "bandwidth_hz": self.bandwidth_hz(),
            "rmse_m_s": self.rmse,
            "transfer_function": self.tf_string(),
        }

    def tf_string(self) -> str:
        """The model written in z like Table 5-12."""
        nf = self.f.size - 1
        num = " + ".join(f"{c:.4g} z^{nf - self.nk - i}" for i, c in enumerate(self.b))
        den = f"z^{nf}" + "".join(
            f" {'+' if c >= 0 else '-'} {abs(c):.4g} z^{nf - i}" for i, c in enumerate(self.f[1:], start=1)
        )
        return f"({num}) / ({den})".replace(" z^0", "")


def fit_oe(
    u: ArrayLike, y: ArrayLike, nb: int = 1, nf: int = 3, nk: int = 0, dt: float = 1e-3, max_nfev: int = 400
) -> OEModel:
    """Output-error model by nonlinear least squares on the simulation error.

    Parameters
    ----------
    u, y : array_like, shape (T,)
        Input and output (operating-point means removed).
    nb, nf, nk : int
        Orders and delay (Table 5-12: nb = 1, nf = 3, nk = 0).
    dt : float
    max_nfev : int

    Warns
    -----
    IdentifiabilityWarning
        If the optimum is unstable.
    """
    u = np.asarray(u, dtype=float)
    y = np.asarray(y, dtype=float)
    if u.shape != y.shape or u.ndim != 1:
        raise DataError(f"u and y must be 1-D of equal length, got {u.shape}, {y.shape}")
    if nb < 1 or nf < 1 or nk < 0:
        raise DataError(f"OE orders must satisfy nb >= 1, nf >= 1, nk >= 0; got {nb}, {nf}, {nk}")
    arx = fit_arx(u, y, nf, nb, nk, dt)
    f0 = _reflect_unstable(arx.a)
    # rescale b so that the DC gain of the start matches the ARX DC gain
    b0 = arx.b.copy()
    scale = np.std(y) + 1e-300

    def resid(theta: NDArray) -> NDArray:
        bb = theta[:nb] * scale
        ff = np.concatenate([[1.0], theta[nb:]])
        return (y - _sig.lfilter(np.concatenate([np.zeros(nk), bb]), ff, u)) / scale

    theta0 = np.concatenate([b0 / scale, f0[1:]])
    with np.errstate(all="ignore"):
        sol = optimize.least_squares(resid, theta0, method="lm", max_nfev=max_nfev * (theta0.size + 1))
    theta = sol.x
    if not np.all(np.isfinite(theta)):
        raise DataError("OE fit diverged")
    model = OEModel(b=theta[:nb] * scale, f=np.concatenate([[1.0], theta[nb:]]), nk=nk, dt=dt)
    e = y - model.simulate(u)
    model = OEModel(b=model.b, f=model.f, nk=nk, dt=dt, rmse=float(np.sqrt(np.mean(e * e))))
    if not model.stable:
        warnings.warn(f"OE model has unstable poles {model.poles}", IdentifiabilityWarning, stacklevel=2)
    return model


def rmse(a: ArrayLike, b: ArrayLike) -> float:
    """Root-mean-square difference."""
    d = np.asarray(a, dtype=float) - np.asarray(b, dtype=float)
    return float(np.sqrt(np.mean(d * d)))


# --------------------------------------------------------------------------- physical-model validation


def validation_steps(
    duration_s: float = 10.0, dt: float = 1e-4, seed: int = 0, low_rad_s: float = 77.88, high_rad_s: float = 124.6
) -> NDArray[np.float64]:
    """Section 5.4.1 input: steps of random |amplitude| in [77.88, 124.6] rad/s, sign switching every second."""
    rng = np.random.default_rng(seed)
    n_s = int(np.ceil(duration_s))
    amps = rng.uniform(low_rad_s, high_rad_s, n_s) * np.where(np.arange(n_s) % 2 == 0, 1.0, -1.0)
    t = np.arange(int(round(duration_s / dt))) * dt
    return amps[np.minimum(t.astype(np.int64), n_s - 1)]


def physical_model_rmse(
    run: pd.DataFrame,
    condition: Condition,
    actuator: ActuatorParams,
    cutoff_hz: float | None = 50.0,
    smooth_s: float | None = None,
) -> tuple[float, pd.DataFrame]:
    """Table 5-13: RMSE between measured velocity and the physical model (eq. 6-4) driven by the same input.

    Returns
    -------
    rmse : float
        [m/s]
    frame : DataFrame
        ``t, velocity_m_s`` (measured, low-passed at ``cutoff_hz``) and ``model_velocity_m_s``.
    """
    require_columns(run, ["t", "omega_cmd"])
    dt = sample_time(run)
    if abs(dt - actuator.sample_time) > 1e-9:
        raise DataError(f"run sample time {dt:g} s differs from the model's {actuator.sample_time:g} s")
    v = velocity_of(run, smooth_s)
    if cutoff_hz is not None:
        v = butter_lowpass(v, cutoff_hz, 1.0 / dt)
    sim = lumped_run(run["omega_cmd"].to_numpy(dtype=float), condition, actuator)
    vm = sim["velocity_m_s"].to_numpy()
    frame = pd.DataFrame({"t": run["t"].to_numpy(), "velocity_m_s": v, "model_velocity_m_s": vm})
    return rmse(v, vm), frame
