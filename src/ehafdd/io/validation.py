"""Validation of log chunks: numbers, finiteness, time base, physical ranges, resampling.

The checks, in order (see ``docs/data-formats.md``):

1. numeric values only; no NaN or inf (with ``missing='predict'`` NaN is kept in the
   measurement channels and counted, for per-channel masking);
2. time strictly increasing (no duplicated or backward time stamps);
3. regular sampling at the model's sample time T: the median step within
   :data:`~ehafdd.channels.RATE_TOL` of T and every step within
   :data:`~ehafdd.channels.JITTER_TOL` of the median step, unless a resampling rate is
   given, which linearly interpolates onto a uniform grid;
4. the channel rule of :mod:`ehafdd.channels`: refuse only what no working sensor can
   produce (beyond the sensors' full scale, the motor's range or the stroke limit from
   mid-stroke); condition labels integers 1..n_conditions, or 0 / -1 for samples that
   are not scored;
5. long enough (:func:`min_filter_samples`, :func:`min_diagnosis_samples`).

State is carried from chunk to chunk (:class:`Validator`), so a file read in chunks is
validated exactly as the whole file, and a bad row is reported with its row in the file.
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pandas as pd
from numpy.typing import NDArray

from ..channels import JITTER_TOL, MAX_SAMPLE_RATE_HZ, RATE_TOL, ChannelLimits, first_violation
from ..errors import DataError
from .schema import CANONICAL_COLUMNS, MEASUREMENT_COLUMNS, ColumnMapping

__all__ = ["parse_resample", "min_filter_samples", "min_diagnosis_samples", "Validator", "RATE_TOL", "JITTER_TOL"]


def _fmt_row(i: int) -> str:
    return f"row {i}"


def parse_resample(spec: Any, model_rate_hz: float | None = None, rate_tol: float = RATE_TOL) -> float | None:
    """Target sample rate [Hz] from ``None``, a number of Hz or a string like ``'10khz'``.

    Refused before anything is allocated: a rate that is not a positive finite number,
    above :data:`~ehafdd.channels.MAX_SAMPLE_RATE_HZ`, or (when ``model_rate_hz`` is
    given) other than the model's rate -- the filters are discretised at T, so a log
    resampled to any other rate would be refused afterwards anyway.

    Parameters
    ----------
    spec : None, float or str
        ``'10khz'``, ``'10000'``, ``'1e4 Hz'``, ``0.01mhz``.
    model_rate_hz : float, optional
        The model's rate 1/T [Hz].
    rate_tol : float
        Relative tolerance against ``model_rate_hz``.
    """
    if spec is None or spec is False:
        return None
    bad = f"--resample: expected a rate like '10khz' or '10000', got {spec!r}"
    if isinstance(spec, bool):
        raise DataError(bad)
    if isinstance(spec, int | float):
        hz = float(spec)
    else:
        s = str(spec).strip().lower().replace(" ", "")
        m = re.fullmatch(r"([0-9.eE+-]+)(hz|khz|mhz)?", s)
        if not m:
            raise DataError(bad)
        try:
            hz = float(m.group(1)) * {"hz": 1.0, "khz": 1e3, "mhz": 1e6, None: 1.0}[m.group(2)]
        except ValueError:
            raise DataError(bad) from None
    if not (math.isfinite(hz) and hz > 0):
        raise DataError(f"--resample: rate must be a positive number of Hz, got {spec!r}")
    if hz > MAX_SAMPLE_RATE_HZ:
        raise DataError(f"--resample: {hz:.6g} Hz is above the {MAX_SAMPLE_RATE_HZ:.6g} Hz limit, got {spec!r}")
    if model_rate_hz is not None and abs(hz - model_rate_hz) > rate_tol * model_rate_hz:
        raise DataError(
            f"--resample: the filters run at the model's {model_rate_hz:.6g} Hz (T = {1 / model_rate_hz:g} s); "
            f"resample to --resample {model_rate_hz:g}, got {spec!r}"
        )
    return hz


def min_filter_samples(order: int = 12, fs_hz: float = 1e4) -> int:
    """Fewest samples the zero-phase Butterworth of :func:`ehafdd.signals.butter_lowpass` accepts.

    Parameters
    ----------
    order : int
        Butterworth order.
    fs_hz : float
        Sample rate [Hz].

    ``sosfiltfilt`` needs more samples than its padding ``lowpass_padlen(sos)``; the
    padding depends only on the order (the number of sections), not on the cut-off.
    """
    from ..signals import butter_sos, lowpass_padlen

    return lowpass_padlen(butter_sos(fs_hz / 10.0, fs_hz, order)) + 1


def min_diagnosis_samples(
    sample_time_s: float, smoothing_window: int, cutoff_hz: float | None = None, order: int = 12
) -> int:
    """Fewest samples for a meaningful diagnosis of a log.

    The reported probabilities are averaged over ``smoothing_window`` samples (200 in
    Section 6), so a shorter log has no smoothed sample at all.  With the low-pass
    (``cutoff_hz`` given) the log must also outlast the filter's transient: twice the
    2 % settling time of the step response of the ``order``-th order Butterworth
    (applied forwards and backwards, zero phase), and the padding ``sosfiltfilt`` needs.

    Parameters
    ----------
    sample_time_s : float
        The model's T [s].
    smoothing_window : int
        Samples of the moving average of the mode probabilities.
    cutoff_hz : float, optional
        Butterworth cut-off [Hz] when the measurements are low-pass filtered; None: unfiltered.
    order : int
        Butterworth order (12 in the thesis).

    Examples
    --------
    >>> min_diagnosis_samples(1e-4, 200)
    200
    >>> min_diagnosis_samples(1e-4, 200, cutoff_hz=55.0) > 200
    True
    """
    n = int(smoothing_window)
    if cutoff_hz is None:
        return n
    from scipy.signal import sosfilt

    from ..signals import butter_sos

    fs = 1.0 / sample_time_s
    fc = float(cutoff_hz)
    sos = butter_sos(fc, fs, order)
    m = int(min(max(50 * fs / fc, 1000), 10_000_000))
    step = sosfilt(sos, np.ones(m))
    outside = np.flatnonzero(np.abs(step - 1.0) > 0.02)
    settle = int(outside[-1]) + 1 if outside.size else 0
    return max(n, 2 * settle, min_filter_samples(order, fs))


@dataclass
class _StreamState:
    """What the validator carries from one chunk to the next."""

    rows: int = 0  # source rows seen so far
    last_t: float | None = None
    dt_ref: float | None = None
    missing: dict[str, int] = field(default_factory=dict)
    epoch_ns: int | None = None  # first time stamp of a date-time 't' column [ns since 1970]
    # resampling: grid t0 + k / fs, next k, last source sample kept for interpolation
    rs_t0: float | None = None
    rs_k0: int = 0
    rs_tail: pd.DataFrame | None = None
    out_rows: int = 0


class Validator:
    """Chunk-by-chunk validation and conversion of one log (state carried across chunks).

    Parameters
    ----------
    name : str
        File name for messages.
    mapping : ColumnMapping
        Resolved columns and unit factors.
    missing : {'error', 'predict'}
        NaN in a measurement channel raises, or is kept and counted.
    sample_time_s : float
        The model's T [s].
    rate_tol, jitter_tol : float
        Sampling tolerances (relative).
    limits : ChannelLimits
        Channel limits.
    stroke_m : float
        Stroke limit [m].
    resample_hz : float or None
        Resampling rate, or None.
    """

    def __init__(
        self,
        name: str,
        mapping: ColumnMapping,
        *,
        missing: str,
        sample_time_s: float,
        rate_tol: float,
        jitter_tol: float,
        limits: ChannelLimits,
        stroke_m: float,
        resample_hz: float | None,
    ):
        self.name = name
        self.map = mapping
        self.missing = missing
        self.T = sample_time_s
        self.rate_tol = rate_tol
        self.jitter_tol = jitter_tol
        self.limits = limits
        self.stroke = stroke_m
        self.resample_hz = resample_hz
        self.st = _StreamState()

    def col(self, canon: str) -> str:
        """``column '<canon>' (source '<name>')`` for messages.

        Parameters
        ----------
        canon : str
            Canonical column name.
        """
        return f"column '{canon}' (source '{self.map.source_of[canon]}')"

    def fail(self, canon: str | None, msg: str) -> DataError:
        """The one-line error naming the file (and the column).

        Parameters
        ----------
        canon : str or None
            Canonical column name, or None for a file-level problem.
        msg : str
            The problem and its row.
        """
        where = f"{self.col(canon)}: " if canon else ""
        return DataError(f"{self.name}: {where}{msg}")

    # -- numeric conversion
    def _numeric(self, raw: pd.DataFrame, canon: str, row0: int) -> NDArray[np.float64]:
        s = raw[self.map.source_of[canon]]
        if canon == "t":
            secs = self._datetime_seconds(s, row0)
            if secs is not None:
                return secs
        if pd.api.types.is_bool_dtype(s.dtype):
            raise self.fail(canon, f"boolean values, expected numbers, at {_fmt_row(row0)}")
        if isinstance(s.dtype, pd.DatetimeTZDtype) or pd.api.types.is_datetime64_any_dtype(s.dtype):
            raise self.fail(canon, f"date-time values, expected numbers, at {_fmt_row(row0)}")
        if pd.api.types.is_timedelta64_dtype(s.dtype):
            if canon != "t":
                raise self.fail(canon, f"time-span values, expected numbers, at {_fmt_row(row0)}")
            secs = s.to_numpy(dtype="timedelta64[ns]").astype("int64").astype(float) / 1e9
            secs[s.isna().to_numpy()] = np.nan
            return secs
        if pd.api.types.is_numeric_dtype(s.dtype):
            a = s.to_numpy(dtype=float, na_value=np.nan)
        else:
            num = pd.to_numeric(s, errors="coerce")
            bad = num.isna() & s.notna()
            if bad.any():
                i = int(np.argmax(bad.to_numpy()))
                val = str(s.iloc[i])
                val = val if len(val) <= 20 else val[:20] + "..."
                raise self.fail(canon, f"non-numeric value {val!r} at {_fmt_row(row0 + i)}")
            a = num.to_numpy(dtype=float, na_value=np.nan)
        return a * self.map.factor[canon]

    def _datetime_seconds(self, s: pd.Series, row0: int) -> NDArray[np.float64] | None:
        """Seconds since the stream's first time stamp if ``t`` holds date-times, else None."""
        if pd.api.types.is_numeric_dtype(s.dtype) or pd.api.types.is_bool_dtype(s.dtype):
            return None
        if isinstance(s.dtype, pd.DatetimeTZDtype) or pd.api.types.is_datetime64_any_dtype(s.dtype):
            ts = pd.to_datetime(s, utc=True)
        else:
            first = s.dropna()
            if first.empty or pd.notna(pd.to_numeric(first.iloc[:1], errors="coerce")).all():
                return None
            try:
                ts = pd.to_datetime(s, utc=True, format="ISO8601", errors="coerce")
            except (ValueError, TypeError, OverflowError):
                return None
            if ts.isna().all():
                return None
            bad = ts.isna() & s.notna()
            if bad.any():
                i = int(np.argmax(bad.to_numpy()))
                raise self.fail("t", f"not an ISO 8601 date-time: {str(s.iloc[i])[:30]!r} at {_fmt_row(row0 + i)}")
        isnat = ts.isna().to_numpy()
        ns = ts.to_numpy(dtype="datetime64[ns]").astype("int64")
        if self.st.epoch_ns is None:
            ok = np.flatnonzero(~isnat)
            if ok.size == 0:
                return np.full(len(s), np.nan)
            self.st.epoch_ns = int(ns[ok[0]])
        out = (ns - np.int64(self.st.epoch_ns)).astype(float) / 1e9  # exact integer difference first
        out[isnat] = np.nan
        return out

    @staticmethod
    def _count(mask: NDArray[np.bool_], row0: int) -> str:
        k = int(mask.sum())
        return "" if k == 1 else f" ({k} in rows {row0}..{row0 + len(mask) - 1})"

    def _finite(self, a: NDArray[np.float64], canon: str, row0: int) -> None:
        fin = np.isfinite(a)
        if fin.all():
            return
        nan = np.isnan(a)
        inf = ~fin & ~nan
        if inf.any():
            i = int(np.argmax(inf))
            raise self.fail(canon, f"infinite value at {_fmt_row(row0 + i)}{self._count(inf, row0)}")
        if self.missing == "predict" and canon in MEASUREMENT_COLUMNS:
            self.st.missing[canon] = self.st.missing.get(canon, 0) + int(nan.sum())
            return
        i = int(np.argmax(nan))
        hint = "; use missing='predict' (--missing predict) to mask them" if canon in MEASUREMENT_COLUMNS else ""
        raise self.fail(canon, f"NaN / empty value at {_fmt_row(row0 + i)}{self._count(nan, row0)}{hint}")

    def process(self, raw: pd.DataFrame) -> pd.DataFrame:
        """Validate and convert one raw chunk (source column names) into canonical columns.

        Parameters
        ----------
        raw : pandas.DataFrame
            The chunk, as read from the file.
        """
        st = self.st
        row0 = st.rows
        n = len(raw)
        out: dict[str, NDArray[Any]] = {}
        for canon in CANONICAL_COLUMNS:
            if canon in self.map.source_of:
                a = self._numeric(raw, canon, row0)
                self._finite(a, canon, row0)
                out[canon] = a
        if "delta_p_pa" not in out:
            out["delta_p_pa"] = out["p_a_pa"] - out["p_b_pa"]
        self._check_time(out["t"], row0)
        self._check_ranges(out, row0)
        if "condition" in out:
            c = out["condition"]
            # 0: a valve setting that is none of the conditions; -1: a disturbance outside them
            bad = (c != np.round(c)) | (c < -1) | (c > self.limits.n_conditions)
            if bad.any():
                i = int(np.argmax(bad))
                raise self.fail(
                    "condition",
                    f"label {c[i]:g} is not an integer 1..{self.limits.n_conditions} (or 0 / -1 for unscored samples) "
                    f"at {_fmt_row(row0 + i)}",
                )
            out["condition"] = c.astype(np.int64)
        st.rows += n
        cols = [c for c in CANONICAL_COLUMNS if c in out]
        df = pd.DataFrame({c: out[c] for c in cols})
        if self.resample_hz is not None:
            df = self._resample(df)
        st.out_rows += len(df)
        return df

    def _check_time(self, t: NDArray[np.float64], row0: int) -> None:
        st = self.st
        if len(t) == 0:
            return
        full = t if st.last_t is None else np.concatenate(([st.last_t], t))
        off = row0 if st.last_t is None else row0 - 1  # row of full[0]
        d = np.diff(full)
        if d.size:
            nonpos = d <= 0
            if nonpos.any():
                i = int(np.argmax(nonpos))
                what = "duplicated time stamp" if d[i] == 0 else "time goes backwards"
                raise self.fail("t", f"{what} ({full[i]:.9g} s then {full[i + 1]:.9g} s) at {_fmt_row(off + i + 1)}")
        st.last_t = float(t[-1])
        if self.resample_hz is not None or d.size == 0:
            return
        if st.dt_ref is None:
            st.dt_ref = float(np.median(d))
            rate = 1.0 / st.dt_ref
            if abs(st.dt_ref - self.T) > self.rate_tol * self.T:
                raise self.fail(
                    "t",
                    f"sample rate {rate:.6g} Hz (median step {st.dt_ref:.6g} s) is far from the model's "
                    f"{1 / self.T:.6g} Hz (T = {self.T:g} s); resample with --resample {1 / self.T:g}"
                    + self._time_unit_hint(st.dt_ref),
                )
        dev = np.abs(d - st.dt_ref) > self.jitter_tol * st.dt_ref
        if dev.any():
            i = int(np.argmax(dev))
            raise self.fail(
                "t",
                f"irregular sampling: step {d[i]:.6g} s vs median {st.dt_ref:.6g} s at {_fmt_row(off + i + 1)}; "
                f"resample with --resample {1 / self.T:g}",
            )

    def _time_unit_hint(self, dt: float) -> str:
        for unit, f in (("ms", 1e-3), ("us", 1e-6)):
            if abs(dt * f - self.T) <= self.rate_tol * self.T:
                return f" (or is t in {unit}? then give --units t={unit})"
        return ""

    def _check_ranges(self, out: Mapping[str, NDArray[np.float64]], row0: int) -> None:
        for canon in ("omega_cmd", "position_m", "p_a_pa", "p_b_pa", "delta_p_pa"):
            if canon not in out or (canon == "delta_p_pa" and "delta_p_pa" not in self.map.source_of):
                continue
            hit = first_violation(canon, out[canon], self.limits, self.stroke, allow_nan=True)
            if hit is not None:
                i, what = hit
                raise self.fail(canon, f"{what} at {_fmt_row(row0 + i)}")
        # No separate span or jump check: with every |x| within the limit from mid-stroke, a
        # span or a jump (a glitch inside the full scale) is at most twice it, which a working
        # sensor can read; a log in the wrong unit or with an offset fails the |x| check.

    def _resample(self, df: pd.DataFrame) -> pd.DataFrame:
        """Linear interpolation onto ``t0 + k / fs`` (labels: previous sample), carried across chunks."""
        st = self.st
        step = 1.0 / float(self.resample_hz)  # type: ignore[arg-type]
        if st.rs_tail is not None:
            df = pd.concat([st.rs_tail, df], ignore_index=True)
        if len(df) == 0:
            return df
        t = df["t"].to_numpy()
        if st.rs_t0 is None:
            st.rs_t0 = float(t[0])
        t0, k0 = st.rs_t0, st.rs_k0
        # grid points t0 + k*step with k >= k0 and t <= t[-1]
        k1 = int(math.floor((t[-1] - t0) / step + 1e-9))
        if k1 - k0 > 100 * len(df) + 10_000:
            raise self.fail(
                "t",
                f"resampling to {self.resample_hz:g} Hz would make {k1 - k0} samples of {len(df)} rows "
                f"(a gap of {t[-1] - t[0]:.6g} s, or t in the wrong unit?) near {_fmt_row(st.rows - len(df))}",
            )
        ks = np.arange(k0, k1 + 1)
        tg = t0 + ks * step
        tg = tg[tg <= t[-1] + 1e-12 * max(1.0, abs(t[-1]))]
        res: dict[str, NDArray[Any]] = {"t": tg}
        for c in df.columns:
            if c == "t":
                continue
            y = df[c].to_numpy()
            if c == "condition":
                idx = np.clip(np.searchsorted(t, tg, side="right") - 1, 0, len(t) - 1)
                res[c] = y[idx]
            else:
                res[c] = _interp_nan(tg, t, y.astype(float))
        st.rs_k0 = k0 + len(tg)
        st.rs_tail = df.iloc[[-1]].reset_index(drop=True)
        return pd.DataFrame(res)[list(df.columns)]

    def finish(self, min_samples: int, why: str = "the 12th-order zero-phase Butterworth filter") -> None:
        """End-of-stream checks: data rows present, at least ``min_samples`` samples.

        Parameters
        ----------
        min_samples : int
            Fewest samples accepted (0: no check).
        why : str
            What needs that many samples (for the message).
        """
        st = self.st
        if st.rows == 0:
            raise DataError(f"{self.name}: no data rows")
        if min_samples and st.out_rows < min_samples:
            raise DataError(
                f"{self.name}: column 't': log too short for {why}: {st.out_rows} samples "
                f"({st.out_rows * self.T:.4g} s), need at least {min_samples} ({min_samples * self.T:.4g} s)"
            )


def _interp_nan(tg: NDArray[np.float64], t: NDArray[np.float64], y: NDArray[np.float64]) -> NDArray[np.float64]:
    """``np.interp`` that yields NaN wherever a neighbouring source sample is NaN."""
    out = np.interp(tg, t, np.nan_to_num(y))
    if np.isnan(y).any():
        i = np.clip(np.searchsorted(t, tg, side="right") - 1, 0, len(t) - 1)
        j = np.clip(i + 1, 0, len(t) - 1)
        exact = t[i] == tg
        bad = np.isnan(y[i]) | (np.isnan(y[j]) & ~exact)
        out[bad] = np.nan
    return out
