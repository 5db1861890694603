r"""Interacting multiple model (IMM) estimation and the non-interacting filter bank.

Equations (thesis numbering; 2-47..2-51 are the standard IMM, errata A6 for 2-49):

* mixing probabilities, eq. (2-47)/(3-1):
  :math:`\bar c_j = \sum_i p_{ij}\mu_i`, :math:`\mu_{i|j} = p_{ij}\mu_i/\bar c_j`
* mixed initial conditions, eq. (2-48)/(3-2):
  :math:`\hat x_{0j} = \sum_i \mu_{i|j}\hat x_i`,
  :math:`P_{0j} = \sum_i \mu_{i|j}\{P_i + (\hat x_i - \hat x_{0j})(\cdot)^T\}`
* mode-matched filtering (EKF, SVSF-FBL or SVSF-VBL, :mod:`ehafdd.filters`)
* likelihood of the a priori innovation, eq. (2-49)/(3-25) corrected:
  :math:`\Lambda_j = \mathcal N(E_j; 0, S_j)`, :math:`S_j = H P_{j,k+1|k} H^T + R`
* mode probabilities, eq. (2-50)/(3-26), evaluated in log space:
  :math:`\log\mu_j = \log\bar c_j + \log\Lambda_j - \mathrm{logsumexp}_l(\log\bar c_l + \log\Lambda_l)`
* combination, eq. (2-51)/(3-27).

``interacting=False`` runs the *non-interacting bank*: every mode filter runs on its own
(no state mixing), and only the mode probabilities use the Markov prior
:math:`\bar c = \Pi^T\mu` (GUIDE pitfall 3: with the thesis Q, mixing restarts every
filter from nearly the same state).

Two implementations of the same algorithm: the readable NumPy reference (this module
plus :mod:`ehafdd.filters.kalman` / :mod:`ehafdd.filters.svsf`) and the numba kernels
of :mod:`ehafdd.filters._fast` (``fast=True``, the default), held to 1e-9 by the tests.
The time convention is x_{k|k-1} = f(x_{k-1|k-1}, u_{k-1}); the input before the first
sample is taken equal to the first sample's input.
"""

from __future__ import annotations

import dataclasses
import os
import warnings
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np
import pandas as pd
from numpy.typing import ArrayLike, NDArray

from ._atomic import save_figure
from .decision import (
    Decider,
    bank_separability_table,
    condition_levels,
    confirm_samples,
    decide_samples,
    lag_samples,
)
from .defaults import PRODUCT, DecisionRule, DiagnosisConfig, bank_parameters, resolve_noise
from .errors import DataError, EhafddWarning, IllConditionedWarning, NonPositiveDefiniteWarning, ParameterError
from .filters import EHAModeModel, FilterState
from .filters._linalg import symmetrize
from .measurements import DEFAULT_CUTOFF_HZ, CausalMeasurements, Measurements, measurements_from_run
from .model import ModelConfig
from .params import EHAParams, actuator_vector, default_params
from .schema import DECISION_UNKNOWN, LOST_LIKELIHOOD_LIMIT, STATE_NAMES
from .strategies import Strategy, get_strategy, strategy_names

__all__ = [
    "STRATEGIES",
    "SMOOTHING_WINDOW",
    "validate_transition_matrix",
    "mixing_probabilities",
    "mix_estimates",
    "update_mode_probabilities",
    "combine_estimates",
    "IMMState",
    "imm_step",
    "imm_step_full",
    "BankSpec",
    "build_bank",
    "IMMRunner",
    "DiagnosisResult",
    "diagnose",
    "diagnose_with",
    "moving_average",
    "decide",
    "smooth_stream",
    "likelihood_status",
    "DEFAULT_HYSTERESIS",
    "FINAL_WINDOW_S",
]

#: Names of the registered strategies (:mod:`ehafdd.strategies`), kept for compatibility.
STRATEGIES = strategy_names()
#: Treatment of NaN measurements (GUIDE section 7).
MISSING = ("error", "predict")
#: Moving-average length of the smoothed mode probabilities (Section 6.1.1).
SMOOTHING_WINDOW = 200
#: Default probability margin of the decision rule (:func:`decide`) of diagnose, monitor and the library.
DEFAULT_HYSTERESIS = 0.1
#: Default window of :attr:`DiagnosisResult.final_mode` [s].
FINAL_WINDOW_S = 0.5
_DEFAULT_CONFIG = ModelConfig()


def _deprecated(old: str, new: str) -> None:
    warnings.warn(f"{old} is deprecated; use {new}", DeprecationWarning, stacklevel=3)


# --------------------------------------------------------------------------- IMM equations


def validate_transition_matrix(Pi: ArrayLike, n: int | None = None) -> NDArray[np.float64]:
    """Check that ``Pi`` is a square row-stochastic matrix (Pi[i, j] = P(j at k+1 | i at k)).

    Raises
    ------
    ParameterError
    """
    M = np.array(Pi, dtype=float)
    if M.ndim != 2 or M.shape[0] != M.shape[1] or (n is not None and M.shape[0] != n):
        raise ParameterError(f"transition matrix must be {n or 'n'} x {n or 'n'}, got shape {M.shape}")
    if not np.all(np.isfinite(M)) or np.any(M < 0):
        raise ParameterError("transition matrix entries must be finite and >= 0")
    if not np.allclose(M.sum(axis=1), 1.0, rtol=0.0, atol=1e-9):
        raise ParameterError("transition matrix must be row-stochastic (rows sum to 1)")
    return M


def mixing_probabilities(mu: NDArray, Pi: NDArray) -> tuple[NDArray, NDArray]:
    r"""Predicted mode probabilities and mixing weights, eq. (2-47)/(3-1).

    Returns
    -------
    cbar : ndarray, shape (n,)
        :math:`\bar c_j = \sum_i p_{ij}\mu_i`.
    W : ndarray, shape (n, n)
        :math:`W_{ij} = \mu_{i|j} = p_{ij}\mu_i/\bar c_j` (column j sums to 1; a column with
        :math:`\bar c_j = 0` is the unit vector e_j, i.e. no mixing).
    """
    cbar = Pi.T @ mu
    W = Pi * mu[:, None]
    with np.errstate(invalid="ignore", divide="ignore"):
        W = np.where(cbar[None, :] > 0, W / np.where(cbar > 0, cbar, 1.0)[None, :], np.eye(len(mu)))
    return cbar, W


def mix_estimates(xs: NDArray, Ps: NDArray, W: NDArray) -> tuple[NDArray, NDArray]:
    """Mixed initial conditions of every mode filter, eq. (2-48)/(3-2).

    Parameters
    ----------
    xs : ndarray, shape (n, 4)
    Ps : ndarray, shape (n, 4, 4)
    W : ndarray, shape (n, n)
        Mixing weights from :func:`mixing_probabilities`.
    """
    x0 = W.T @ xs
    P0 = np.empty_like(Ps)
    for j in range(xs.shape[0]):
        dx = xs - x0[j]
        P0[j] = symmetrize(np.einsum("i,iab->ab", W[:, j], Ps + dx[:, :, None] * dx[:, None, :]))
    return x0, P0


def update_mode_probabilities(cbar: NDArray, log_likelihood: NDArray) -> NDArray:
    """Mode probabilities of eq. (2-50)/(3-26) in log space (log-sum-exp).

    Modes with zero prior probability or a NaN likelihood get probability 0; if no mode
    has a usable likelihood the prior ``cbar`` is returned unchanged.
    """
    ok = (cbar > 0) & ~np.isnan(log_likelihood)
    a = np.full(cbar.shape, -np.inf)
    a[ok] = np.log(cbar[ok]) + log_likelihood[ok]
    mx = np.max(a)
    if not np.isfinite(mx):
        return cbar.copy()
    # normalise by the sum of exp(a - max a) (as the kernels do) rather than exp(a - logsumexp(a)):
    # with |log-likelihoods| ~ 1e4 the latter leaves the sum 1 +- 1e-12 (absolute rounding of a - lse)
    w = np.exp(a - mx)
    return w / w.sum()


def combine_estimates(xs: NDArray, Ps: NDArray, mu: NDArray) -> tuple[NDArray, NDArray]:
    """Combined estimate and covariance, eq. (2-51)/(3-27)."""
    x = mu @ xs
    dx = xs - x
    P = np.einsum("j,jab->ab", mu, Ps + dx[:, :, None] * dx[:, None, :])
    return x, symmetrize(P)


@dataclass(frozen=True)
class IMMState:
    """State of the bank between samples (NumPy reference).

    Attributes
    ----------
    filters : tuple of FilterState
        Mode-conditioned a posteriori states.
    mu : ndarray, shape (n,)
        Mode probabilities.
    u_prev : float
        Input of the previous sample.
    """

    filters: tuple[FilterState, ...]
    mu: NDArray[np.float64]
    u_prev: float


def imm_step(
    bank: Sequence[Any], Pi: NDArray, state: IMMState, u: float, z: NDArray, interacting: bool = True
) -> tuple[IMMState, NDArray, NDArray]:
    """One IMM cycle (eqs. 3-1..3-27 with the errata), NumPy reference.

    Same as :func:`imm_step_full` without the covariance and NIS outputs.
    """
    new, x, ll, _, _ = imm_step_full(bank, Pi, state, u, z, interacting)
    return new, x, ll


def imm_step_full(
    bank: Sequence[Any], Pi: NDArray, state: IMMState, u: float, z: NDArray, interacting: bool = True
) -> tuple[IMMState, NDArray, NDArray, NDArray, NDArray]:
    """One IMM cycle (eqs. 3-1..3-27 with the errata) with consistency outputs, NumPy reference.

    Parameters
    ----------
    bank : sequence of mode filters
    Pi : ndarray, shape (n, n)
    state : IMMState
    u : float
        Input of the current sample (stored for the next prediction).
    z : ndarray, shape (m,)
        Measurement of the current sample.
    interacting : bool
        False: independent filters, Markov prior on the probabilities only.

    Returns
    -------
    new_state, x, log_likelihoods, P, nis
        Combined estimate x (4,), the per-mode log-likelihoods (n,), the combined
        covariance P (4, 4) of eq. (2-51)/(3-27) (spread of the means included) and the
        normalised innovation squared :math:`E_j^T S_j^{-1} E_j` of each mode-matched
        filter (n,) (the a priori innovation of eq. 3-5; masked channels add 0).
    """
    xs = np.stack([s.x for s in state.filters])
    Ps = np.stack([s.P for s in state.filters])
    cbar, W = mixing_probabilities(state.mu, Pi)
    if interacting:
        x0, P0 = mix_estimates(xs, Ps, W)
    else:
        x0, P0 = xs, Ps
    new_states = []
    ll = np.empty(len(bank))
    nis = np.empty(len(bank))
    for j, filt in enumerate(bank):
        s0 = FilterState(x0[j], P0[j], state.filters[j].e_post)
        post, info = filt.step(s0, state.u_prev, z)
        new_states.append(post)
        ll[j] = info.log_likelihood
        nis[j] = info.nis
    mu = update_mode_probabilities(cbar, ll)
    x, P = combine_estimates(np.stack([s.x for s in new_states]), np.stack([s.P for s in new_states]), mu)
    return IMMState(tuple(new_states), mu, float(u)), x, ll, P, nis


# --------------------------------------------------------------------------- banks


@dataclass(frozen=True)
class BankSpec:
    """Everything that defines a filter bank for one strategy.

    Parameters
    ----------
    strategy : str
        A registered strategy name (:func:`ehafdd.strategies.strategy_names`; e.g.
        ``'imm-ekf'``, ``'imm-svsf-fbl'``, ``'imm-svsf-vbl'``).
    params : EHAParams
    filtered : bool
        Selects the filtered or unfiltered R of Section 6.
    model_config : ModelConfig
        Discretisation of eq. (6-4) (default ``implicit``).
    saturation : {'element', 'all'}
        VBL saturation rule (:mod:`ehafdd.filters.svsf`); read by the strategies whose
        :attr:`~ehafdd.strategies.Strategy.defaults` name it.
    psi_shape : {'matrix', 'gain'}
        VBL width definition (likewise).
    measurement_noise_cov : ndarray, optional
        Overrides the R of the parameter file (e.g. R estimated by eq. 6-8 on the data).
    modes : sequence of int, optional
        Condition numbers in the bank (default all).
    """

    strategy: str
    params: EHAParams = field(default_factory=default_params)
    filtered: bool = False
    model_config: ModelConfig = _DEFAULT_CONFIG
    saturation: Literal["element", "all"] = "element"
    psi_shape: Literal["matrix", "gain"] = "matrix"
    measurement_noise_cov: NDArray[np.float64] | None = None
    modes: tuple[int, ...] | None = None

    def __post_init__(self) -> None:
        strat = get_strategy(self.strategy)
        object.__setattr__(self, "strategy", strat.name)
        if not isinstance(self.params, EHAParams):
            raise ParameterError(f"params must be EHAParams, got {type(self.params).__name__}")
        if not isinstance(self.model_config, ModelConfig):
            raise ParameterError(f"model_config must be a ModelConfig, got {type(self.model_config).__name__}")
        object.__setattr__(self, "filtered", bool(self.filtered))
        strat.options(saturation=self.saturation, psi_shape=self.psi_shape)  # validates both
        m = strat.measurement_dim
        if self.measurement_noise_cov is not None:
            R = np.array(self.measurement_noise_cov, dtype=float)
            if R.shape != (m, m):
                raise ParameterError(f"measurement_noise_cov must be ({m}, {m}) for {self.strategy}, got {R.shape}")
            if not np.all(np.isfinite(R)) or not np.allclose(R, R.T) or np.linalg.eigvalsh(R).min() <= 0:
                raise ParameterError("measurement_noise_cov must be finite, symmetric and positive definite")
            R.setflags(write=False)
            object.__setattr__(self, "measurement_noise_cov", R)
        if self.modes is not None:
            ms = tuple(int(i) for i in self.modes)
            for i in ms:
                self.params.condition(i)
            object.__setattr__(self, "modes", ms)

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, BankSpec):
            return NotImplemented
        a, b = self.measurement_noise_cov, other.measurement_noise_cov
        same_r = (a is None and b is None) or (a is not None and b is not None and np.array_equal(a, b))
        return (
            same_r
            and (self.strategy, self.filtered, self.model_config, self.saturation, self.psi_shape, self.modes)
            == (other.strategy, other.filtered, other.model_config, other.saturation, other.psi_shape, other.modes)
            and (self.params is other.params or self.params == other.params)
        )

    def __hash__(self) -> int:
        r = None if self.measurement_noise_cov is None else self.measurement_noise_cov.tobytes()
        return hash((self.strategy, self.filtered, self.model_config, self.saturation, self.psi_shape, self.modes, r))

    @property
    def strategy_record(self) -> Strategy:
        """The registry record of :attr:`strategy` (:mod:`ehafdd.strategies`)."""
        return get_strategy(self.strategy)

    @property
    def kind(self) -> str:
        """Key of the strategy's measurement model (``'ekf'`` or ``'svsf'``; selects z and R)."""
        return self.strategy_record.measurement_kind

    @property
    def measurement_dim(self) -> int:
        """Number of measured channels m of the strategy's measurement model."""
        return self.strategy_record.measurement_dim

    @property
    def options(self) -> dict[str, Any]:
        """The strategy options in force (those the strategy reads, e.g. ``saturation``)."""
        return self.strategy_record.options(saturation=self.saturation, psi_shape=self.psi_shape)

    @property
    def mode_numbers(self) -> tuple[int, ...]:
        """Condition numbers (1-based) of the modes."""
        return self.modes if self.modes is not None else tuple(range(1, self.params.n_modes + 1))

    @property
    def R(self) -> NDArray[np.float64]:  # noqa: N802
        """Deprecated alias of :attr:`measurement_cov`."""
        _deprecated("BankSpec.R", "measurement_cov")
        return self.measurement_cov

    @property
    def measurement_cov(self) -> NDArray[np.float64]:
        """Measurement-noise covariance R in use (the override, else the parameter file's)."""
        if self.measurement_noise_cov is not None:
            return self.measurement_noise_cov
        return self.strategy_record.measurement_noise_cov(self.params.filters, self.filtered)

    @property
    def coefficients(self) -> NDArray[np.float64]:
        """(n, 7) mode coefficients (:data:`~ehafdd.params.MODE_COLUMNS`)."""
        all_c = self.params.mode_array()
        return np.ascontiguousarray(all_c[[i - 1 for i in self.mode_numbers]])

    @property
    def transition_matrix(self) -> NDArray[np.float64]:
        """Pi restricted to the bank's modes and re-normalised (validated)."""
        Pi = np.array(self.params.filters.transition_matrix)
        idx = [i - 1 for i in self.mode_numbers]
        Pi = Pi[np.ix_(idx, idx)]
        Pi = Pi / Pi.sum(axis=1, keepdims=True)
        return validate_transition_matrix(Pi)

    @property
    def initial_mode_probabilities(self) -> NDArray[np.float64]:
        """mu_0 restricted to the bank's modes and re-normalised."""
        mu = np.array(self.params.filters.initial_mode_probabilities)[[i - 1 for i in self.mode_numbers]]
        if mu.sum() <= 0:
            raise ParameterError("initial mode probabilities of the selected modes sum to 0")
        return mu / mu.sum()


def build_bank(spec: BankSpec) -> list[Any]:
    """The reference mode filters of ``spec`` (one per mode, built by the strategy's record)."""
    p = spec.params
    Q = np.array(p.filters.process_noise_cov)
    strat = spec.strategy_record
    options = spec.options
    R = spec.measurement_cov
    return [
        strat.build_reference(EHAModeModel.of(c, p.actuator, spec.model_config), Q, R, p.filters, options)
        for c in spec.coefficients
    ]


# --------------------------------------------------------------------------- decisions


def moving_average(x: NDArray, window: int, history: NDArray | None = None) -> NDArray:
    """Trailing moving average along axis 0 over up to ``window`` samples (Section 6.1.1).

    ``history`` holds the (up to window - 1) samples before ``x`` so that chunked and
    batch evaluation agree; early samples average over what is available.  Running sums
    in a numba kernel (:func:`ehafdd.filters._fast.moving_average`, O(1) per sample,
    re-summed every ``window`` samples).

    Parameters
    ----------
    x : ndarray, shape (T, ...)
    window : int
        Samples averaged (>= 1).
    history : ndarray, shape (h, ...), optional
        The samples before ``x`` (h <= window - 1 are used).
    """
    from .filters import _fast

    if int(window) < 1:
        raise ParameterError(f"window must be >= 1, got {window}")
    xx = np.asarray(x, dtype=float)
    squeeze = xx.ndim == 1
    x2 = np.ascontiguousarray(xx.reshape(xx.shape[0], -1))
    h = np.zeros((0, x2.shape[1])) if history is None else np.asarray(history, dtype=float)
    h2 = np.ascontiguousarray(h.reshape(h.shape[0], x2.shape[1]))
    out = np.empty_like(x2)
    _fast.moving_average(h2, x2, int(window), out)
    return out[:, 0] if squeeze else out.reshape(xx.shape)


def _smooth_stream_py(history: NDArray, x: NDArray, offset: int, window: int, out: NDArray) -> None:  # pragma: no cover
    """Trailing moving average of ``x`` as one pass over the whole stream from sample 0 would give it.

    ``history`` holds the ``min(offset, 2 window - 1)`` rows before ``x``, whose first row is
    stream sample ``offset``.  The running window sum is rebuilt as a single pass from the
    start has it at sample ``offset - 1`` (exact re-summation at the last sample with
    index = window - 1 modulo window, then the running updates), so the output does not
    depend on how the stream is cut into calls: same operations in the same order as
    :func:`ehafdd.filters._fast.moving_average` called once on the whole stream.
    """
    H = history.shape[0]
    T = x.shape[0]
    n = x.shape[1]
    base = offset - H  # stream index of history[0]
    s = np.zeros(n)
    if offset > 0:
        r = (offset // window) * window - 1  # last re-summation before offset (-1: none yet)
        start = 0
        if r >= 0:
            for idx in range(r - window + 1, r + 1):
                for c in range(n):
                    s[c] += history[idx - base, c]
            start = r + 1
        for idx in range(start, offset):
            j = idx - window
            for c in range(n):
                s[c] += history[idx - base, c]
                if j >= 0:
                    s[c] -= history[j - base, c]
    for k in range(T):
        i = offset + k
        j = i - window
        if i % window == window - 1:
            a = i - window + 1
            for c in range(n):
                s[c] = 0.0
            for idx in range(a, i + 1):
                for c in range(n):
                    s[c] += history[idx - base, c] if idx < offset else x[idx - offset, c]
        else:
            for c in range(n):
                s[c] += x[k, c]
                if j >= 0:
                    s[c] -= history[j - base, c] if j < offset else x[j - offset, c]
        cnt = i + 1 if i + 1 < window else window
        inv = 1.0 / cnt
        for c in range(n):
            out[k, c] = s[c] * inv


_SMOOTH: Any = None


def smooth_stream(x: ArrayLike, window: int, offset: int = 0, history: ArrayLike | None = None) -> NDArray:
    """Trailing ``window``-sample moving average of a stream, continued from ``offset`` (Section 6.1.1).

    Gives, for any cut of the stream into calls, exactly (to the bit) what one call on the
    whole stream gives; with ``offset=0`` it is :func:`moving_average` of ``x``.

    Parameters
    ----------
    x : array_like, shape (T, n)
        The next rows of the stream.
    window : int
    offset : int
        Stream index of ``x[0]``.
    history : array_like, shape (min(offset, 2 window - 1), n), optional
        The rows just before ``x`` (required when ``offset > 0``).
    """
    global _SMOOTH
    if _SMOOTH is None:
        import numba

        _SMOOTH = numba.njit(cache=True, error_model="numpy")(_smooth_stream_py)
    w = int(window)
    if w < 1:
        raise ParameterError(f"window must be >= 1, got {window}")
    xx = np.ascontiguousarray(np.asarray(x, dtype=float))
    need = min(int(offset), 2 * w - 1)
    h = np.zeros((0, xx.shape[1])) if history is None else np.ascontiguousarray(np.asarray(history, dtype=float))
    if h.shape != (need, xx.shape[1]):
        raise ParameterError(f"history must have shape ({need}, {xx.shape[1]}) at offset {offset}, got {h.shape}")
    out = np.empty_like(xx)
    _SMOOTH(h, xx, int(offset), w, out)
    return out


def _check_decision_rule(hysteresis: float, hold: int) -> tuple[float, int]:
    h = float(hysteresis)
    if not 0.0 <= h < 1.0:
        raise ParameterError(f"hysteresis must be in [0, 1), got {hysteresis}")
    if isinstance(hold, bool) or int(hold) != hold or int(hold) < 0:
        raise ParameterError(f"hold must be an integer number of samples >= 0, got {hold!r}")
    return h, int(hold)


def decide(
    smoothed: ArrayLike,
    mode_numbers: Sequence[int],
    hysteresis: float = DEFAULT_HYSTERESIS,
    hold: int = 0,
    likelihood_lost: ArrayLike | None = None,
    state: NDArray[np.float64] | None = None,
) -> NDArray[np.int64]:
    """The decided condition of every sample by the first release's rule (hysteresis and hold).

    :func:`ehafdd.decision.decide_samples` (the package's one Schmitt trigger) with no
    threshold.  The decision moves from the current condition d to the most probable one c of the
    smoothed probabilities only when ``mu_c - mu_d > hysteresis`` for ``hold + 1``
    consecutive samples (a Schmitt trigger on the probability margin, which suppresses
    chattering near ties); the first sample takes the argmax.  Samples whose filters lost
    their likelihood are :data:`ehafdd.schema.DECISION_UNKNOWN` (-1); the trigger itself
    runs on underneath.

    Parameters
    ----------
    smoothed : array_like, shape (T, n)
        Smoothed mode probabilities (Section 6.1.1).
    mode_numbers : sequence of int
        Condition number of each column.
    hysteresis : float
        Probability margin, 0 <= h < 1.
    hold : int
        Extra samples the new condition must keep winning by the margin.
    likelihood_lost : array_like of bool, shape (T,), optional
    state : ndarray, optional
        Trigger state carried between chunks (:func:`ehafdd.decision.new_state`, updated
        in place); ``None`` starts afresh.

    Returns
    -------
    ndarray of int64, shape (T,)
    """
    h, hold = _check_decision_rule(hysteresis, hold)
    p = np.ascontiguousarray(np.asarray(smoothed, dtype=float))
    modes = np.asarray(mode_numbers, dtype=np.int64)
    if p.ndim != 2 or p.shape[1] != modes.shape[0]:
        raise ParameterError(f"smoothed must have shape (T, {modes.shape[0]}), got {p.shape}")
    dec = modes[decide_samples(p, 0.0, h, hold, state=state)] if p.shape[0] else np.empty(0, dtype=np.int64)
    if likelihood_lost is not None:
        dec[np.asarray(likelihood_lost, dtype=bool)] = DECISION_UNKNOWN
    return dec


def likelihood_status(n_lost: int, n_samples: int, limit: float = LOST_LIKELIHOOD_LIMIT) -> tuple[str, str]:
    """``('ok', '')``, or ``('untrustworthy', reason)`` when more than ``limit`` of the samples lost their likelihood.

    Parameters
    ----------
    n_lost : int
        Samples on which no mode filter had a usable likelihood.
    n_samples : int
    limit : float
        Largest share that still gives a verdict (:data:`ehafdd.schema.LOST_LIKELIHOOD_LIMIT`, 1 %).
    """
    share = n_lost / n_samples if n_samples else 0.0
    if share > limit:
        return (
            "untrustworthy",
            f"{n_lost} of {n_samples} samples ({share:.1%}) had no usable likelihood (limit {limit:.0%}); "
            "the measurements are impossible for the filter model (check units, offsets and ranges); "
            "their decision is -1",
        )
    return "ok", ""


def _lost(cbar: NDArray, log_likelihood: NDArray) -> bool:
    """No mode with a prior has a usable likelihood (the rule of :func:`update_mode_probabilities`)."""
    ok = (cbar > 0) & ~np.isnan(log_likelihood)
    with np.errstate(divide="ignore", invalid="ignore"):
        a = np.log(cbar[ok]) + log_likelihood[ok]
    return bool(a.size == 0 or not np.isfinite(np.max(a)))


# --------------------------------------------------------------------------- runner


class IMMRunner:
    """Stateful IMM / bank over chunks: the state is carried, so chunks equal one batch run.

    This is the one streaming API: :meth:`process` takes the next chunk of a run and
    returns its :class:`DiagnosisResult` (causal measurements, mode probabilities,
    smoothing, decisions and labels all continuing from the previous chunk), and with
    its defaults the concatenated chunks equal ``diagnose(run, ...)`` with the same
    defaults, to the last bit.  :class:`ehafdd.monitor.ConditionMonitor` adds change
    events and decimated output on top of it.

    Parameters
    ----------
    spec : BankSpec
    fast : bool
        Use the numba kernels (default) or the NumPy reference.
    interacting : bool
        IMM (True) or the non-interacting bank.
    cutoff_hz : float
        Low-pass cut-off of the causal measurements used by :meth:`process`.
    smoothing_window : int
        Samples of the trailing moving average of the probabilities (200, Section 6.1.1).
    missing : {'error', 'predict'}
        NaN in the measurements: rejected, or a missing channel for that step
        (per-channel masking, :func:`ehafdd.filters.base.mask_missing`; every channel
        missing = a prediction-only step).  Counted in :attr:`n_missing` (per channel)
        and :attr:`n_predict_only`.
    consistency : bool or 'nis'
        Also return the combined covariance and the per-mode NIS from :meth:`process`
        (``DiagnosisResult.covariance`` / ``.nis``); see :meth:`process_measurements_full`.
        ``'nis'``: the per-mode NIS only (a by-product of the likelihood; the combined
        covariance, the costly part, is skipped: what the novelty test needs).
        Off by default (the kernels then skip that work).
    hysteresis : float
        Probability margin of the decision rule (:func:`decide`), default 0.1.
    hold : int
        Extra samples a new condition must win before the decision changes (default 0).
    rule : DecisionRule, optional
        The whole decision rule (:mod:`ehafdd.decision`: threshold, hysteresis,
        confirmation, separability gate, minimum speed, evidence); replaces
        ``hysteresis`` and ``hold`` (default: the rule they describe).
    levels : bool
        Also decide the leakage and friction levels (``leakage_level`` /
        ``friction_level`` of the result) by the same rule.

    Examples
    --------
    >>> runner = IMMRunner(BankSpec("imm-ekf"))
    >>> runner.n_modes
    9
    """

    def __init__(
        self,
        spec: BankSpec,
        fast: bool = True,
        interacting: bool = True,
        cutoff_hz: float = DEFAULT_CUTOFF_HZ,
        smoothing_window: int = SMOOTHING_WINDOW,
        missing: Literal["error", "predict"] = "error",
        consistency: bool | str = False,
        hysteresis: float = DEFAULT_HYSTERESIS,
        hold: int = 0,
        rule: DecisionRule | None = None,
        levels: bool = False,
    ):
        if not isinstance(spec, BankSpec):
            raise ParameterError(f"spec must be a BankSpec, got {type(spec).__name__}")
        if consistency not in (True, False, "nis"):
            raise ParameterError(f"consistency must be True, False or 'nis', got {consistency!r}")
        self.consistency = bool(consistency)
        self._want: bool | str = "nis" if consistency == "nis" else self.consistency
        if missing not in MISSING:
            raise ParameterError(f"missing must be one of {', '.join(MISSING)}, got {missing!r}")
        self.missing = missing
        self.spec = spec
        self.fast = bool(fast)
        self.interacting = bool(interacting)
        self.smoothing_window = int(smoothing_window)
        if self.smoothing_window < 1:
            raise ParameterError(f"smoothing_window must be >= 1, got {smoothing_window}")
        dt = float(spec.params.actuator.sample_time)
        if rule is None:
            h, hd = _check_decision_rule(hysteresis, hold)
            rule = DecisionRule(hysteresis=h, confirm_s=hd * dt)
        elif not isinstance(rule, DecisionRule):
            raise ParameterError(f"rule must be a DecisionRule, got {type(rule).__name__}")
        #: The decision rule (:mod:`ehafdd.decision`).
        self.rule = rule
        self.hysteresis, self.hold = _check_decision_rule(rule.hysteresis, confirm_samples(rule, dt))
        self.levels = bool(levels)
        f = spec.params.filters
        n = len(spec.mode_numbers)
        self.strategy = spec.strategy_record
        self.n_modes = n
        #: Number of measured channels m (2 for the EKF's z of eq. 6-6, 4 for eq. 6-7).
        self.measurement_dim = self.strategy.measurement_dim
        #: Mode-conditioned a posteriori states x_{j,k|k}, shape (n, 4).
        self.mode_states = np.tile(np.array(f.initial_state, dtype=float), (n, 1))
        #: Mode-conditioned a posteriori covariances P_{j,k|k}, shape (n, 4, 4).
        self.mode_covariances = np.tile(np.array(f.initial_cov, dtype=float), (n, 1, 1))
        #: A posteriori measurement errors E_post of each mode filter (first m columns), shape (n, 4).
        self.mode_residuals = np.zeros((n, 4))
        #: Mode probabilities mu_k, shape (n,).
        self.mu = spec.initial_mode_probabilities.copy()
        #: Input of the previous sample (shape (1,); None before the first sample).
        self.previous_input: NDArray | None = None
        #: Counters: [repaired factorisations, ill-conditioned factorisations, samples without likelihood].
        self.stats = np.zeros(3, dtype=np.int64)
        self._history = np.zeros((0, n))
        n_modes = len(spec.mode_numbers)
        if self.levels:
            try:
                lv, fv = condition_levels(spec.params, spec.mode_numbers)
            except ParameterError as exc:
                raise ParameterError(f"level decisions need the levels of the 3 x 3 grid: {exc}") from None
        else:
            lv = fv = np.zeros(n_modes, dtype=np.int64)
        table = bank_separability_table(spec.params, rule.gate_window_s) if rule.gate_distance > 0 else None
        self._decider = Decider(spec.mode_numbers, lv, fv, rule, dt, table, levels=self.levels)
        #: Fixed lag of the decisions in samples (``rule.lag_s``): :meth:`process` returns the
        #: rows of the stream this many samples late, :meth:`flush` the rest at its end.
        self.lag = self._decider.lag
        self._held_lost = np.zeros(0, dtype=bool)
        self._pending: dict[str, Any] | None = None
        self._smoothed = 0  # samples smoothed so far (the stream index of the next one)
        self._last_decision: int | None = None
        self._empty_nis = np.empty((0, n))
        self._empty_cov = np.empty((0, 4, 4))
        self._bank = build_bank(spec) if not self.fast else None
        self._Pi = spec.transition_matrix
        self._R = np.ascontiguousarray(spec.measurement_cov)
        self._Q = np.ascontiguousarray(np.array(f.process_noise_cov))
        a = spec.params.actuator
        self._act = actuator_vector(a)
        self._coeffs = spec.coefficients
        self._orifice = bool(np.any(self._coeffs[:, 5] != 0.0))  # leakage with an orifice term: its kernel
        self._kernel_args = self.strategy.fast_arguments(f, spec.options)
        self._modes = np.asarray(spec.mode_numbers, dtype=np.int64)
        self._causal = CausalMeasurements(
            a.sample_time, spec.filtered, cutoff_hz, channels=self.strategy.measurement.channels
        )
        self.cutoff_hz = float(cutoff_hz)
        self.n_samples = 0
        #: Missing (masked) samples per measurement channel so far.
        self.n_missing = np.zeros(self.measurement_dim, dtype=np.int64)
        #: Steps with every channel missing (prediction only) so far.
        self.n_predict_only = 0

    # -- deprecated short names (first release); the thesis symbols stay in the docstrings
    @property
    def X(self) -> NDArray:  # noqa: N802
        """Deprecated alias of :attr:`mode_states`."""
        _deprecated("IMMRunner.X", "mode_states")
        return self.mode_states

    @property
    def P(self) -> NDArray:  # noqa: N802
        """Deprecated alias of :attr:`mode_covariances`."""
        _deprecated("IMMRunner.P", "mode_covariances")
        return self.mode_covariances

    @property
    def E(self) -> NDArray:  # noqa: N802
        """Deprecated alias of :attr:`mode_residuals`."""
        _deprecated("IMMRunner.E", "mode_residuals")
        return self.mode_residuals

    @property
    def m(self) -> int:
        """Deprecated alias of :attr:`measurement_dim`."""
        _deprecated("IMMRunner.m", "measurement_dim")
        return self.measurement_dim

    @property
    def n_lost(self) -> int:
        """Samples so far on which no mode filter had a usable likelihood."""
        return int(self.stats[2])

    # -- core
    def process_measurements(self, omega: ArrayLike, z: ArrayLike) -> tuple[NDArray, NDArray]:
        """Run the bank on inputs ``omega`` (T,) and measurements ``z`` (T, m).

        Returns
        -------
        mu : ndarray, shape (T, n)
            Mode probabilities after each sample.
        x : ndarray, shape (T, 4)
            Combined state estimates (eq. 3-27).
        """
        mu, x, _, _, _ = self._process(omega, z, False)
        return mu, x

    def process_measurements_full(self, omega: ArrayLike, z: ArrayLike) -> tuple[NDArray, NDArray, NDArray, NDArray]:
        r"""As :meth:`process_measurements`, also returning the consistency quantities.

        Returns
        -------
        mu : ndarray, shape (T, n)
        x : ndarray, shape (T, 4)
        P : ndarray, shape (T, 4, 4)
            Combined a posteriori covariance :math:`P_{k|k}` of eq. (2-51)/(3-27):
            :math:`\sum_j \mu_j\{P_j + (\hat x_j - \hat x)(\hat x_j - \hat x)^T\}`.
        nis : ndarray, shape (T, n)
            Normalised innovation squared :math:`E_j^T S_j^{-1} E_j` of each mode-matched
            filter, with the a priori innovation E_j (eq. 3-5) and
            :math:`S_j = H P_{j,k|k-1} H^T + R` of the likelihood (eq. 2-49 corrected).
            For the filter of the true mode it is chi-square with m dof (2 for the EKF,
            4 for the SVSF) when that filter is consistent; a missing channel adds 0
            (one dof fewer).
        """
        mu, x, P, nis, _ = self._process(omega, z, True)
        return mu, x, P, nis

    def _process(
        self, omega: ArrayLike, z: ArrayLike, want: bool | str
    ) -> tuple[NDArray, NDArray, NDArray, NDArray, NDArray[np.bool_]]:
        om = np.ascontiguousarray(np.asarray(omega, dtype=float))
        zz = np.ascontiguousarray(np.asarray(z, dtype=float))
        T = om.shape[0]
        m = self.measurement_dim
        if zz.shape != (T, m):
            raise ParameterError(f"z must have shape ({T}, {m}) for {self.spec.strategy}, got {zz.shape}")
        if not np.all(np.isfinite(om)):
            raise ParameterError("inputs must be finite")
        # one pass when every measurement is finite (the usual case); the masks only otherwise
        nan = None if np.isfinite(zz).all() else np.isnan(zz)
        if nan is not None and (np.any(np.isinf(zz)) or (self.missing == "error" and nan.any())):
            raise ParameterError(
                "measurements must be finite"
                + ("" if self.missing == "predict" else " (use missing='predict' to mask NaN channels)")
            )
        mu_out = np.empty((T, self.n_modes))
        x_out = np.empty((T, 4))
        nis_out = np.empty((T, self.n_modes)) if want else self._empty_nis
        P_out = np.empty((T, 4, 4)) if want is True else self._empty_cov  # want == 'nis': the NIS only
        lost = np.zeros(T, dtype=bool)
        if T == 0:
            return mu_out, x_out, np.empty((0, 4, 4)), np.empty((0, self.n_modes)), lost
        if self.previous_input is None:
            self.previous_input = np.array([om[0]])
        before = self.stats.copy()
        if self.fast:
            self._run_fast(om, zz, mu_out, x_out, nis_out, P_out, lost)
        else:
            self._run_reference(om, zz, mu_out, x_out, nis_out, P_out, lost)
        self.n_samples += T
        if nan is not None and nan.any():
            self.n_missing += nan.sum(axis=0)
            self.n_predict_only += int(nan.all(axis=1).sum())
        self._warn(before)
        return mu_out, x_out, P_out, nis_out, lost

    def _snapshot(self) -> tuple[NDArray, ...]:
        assert self.previous_input is not None
        return (self.mode_states.copy(), self.mode_covariances.copy(), self.mode_residuals.copy(), self.mu.copy(),
                self.previous_input.copy(), self.stats.copy())  # fmt: skip

    def _restore(self, snap: tuple[NDArray, ...]) -> None:
        assert self.previous_input is not None
        for dst, src in zip(
            (self.mode_states, self.mode_covariances, self.mode_residuals, self.mu, self.previous_input, self.stats),
            snap,
            strict=True,
        ):
            dst[...] = src

    def _kernel(self, om: NDArray, zz: NDArray, outs: tuple[NDArray, ...]) -> int:
        """One kernel call (state updated in place); returns the samples without a likelihood."""
        sp = self.spec
        before = int(self.stats[2])
        args = (zz, om, self._coeffs, self._act, sp.model_config.code, int(sp.model_config.n_substeps),
                self._Q, self._R, self._Pi, int(self.interacting))  # fmt: skip
        state = (self.mode_states, self.mode_covariances, self.mode_residuals, self.mu, self.previous_input,
                 self.stats, *outs)  # fmt: skip
        self.strategy.kernel(self._orifice)(*args, *self._kernel_args, *state)
        return int(self.stats[2]) - before

    def _run_fast(
        self, om: NDArray, zz: NDArray, mu_out: NDArray, x_out: NDArray, nis_out: NDArray, P_out: NDArray,
        lost: NDArray[np.bool_],
    ) -> None:  # fmt: skip
        """The kernel over the chunk; where it counts samples without a likelihood, find them.

        The kernel only counts such samples; they are located by re-running halves of the
        chunk from the saved state (kernel results do not depend on the chunking, so the
        outputs are unchanged): a half without any is done, a half made only of them is
        marked whole, so both a few scattered samples and a run lost from some sample on
        cost O(log T) extra kernel calls.
        """
        snap = self._snapshot()
        n = self._kernel(om, zz, (mu_out, x_out, nis_out, P_out))
        if n == 0:
            return
        if n == om.shape[0]:
            lost[:] = True
            return
        self._restore(snap)
        self._locate(om, zz, (mu_out, x_out, nis_out, P_out), lost, 0, om.shape[0])

    def _locate(
        self, om: NDArray, zz: NDArray, outs: tuple[NDArray, ...], lost: NDArray[np.bool_], a: int, b: int
    ) -> None:
        snap = self._snapshot()
        n = self._kernel(om[a:b], zz[a:b], tuple(o[a:b] for o in outs))
        if n == 0:
            return
        if n == b - a:
            lost[a:b] = True
            return
        self._restore(snap)
        mid = (a + b) // 2
        self._locate(om, zz, outs, lost, a, mid)
        self._locate(om, zz, outs, lost, mid, b)

    def _run_reference(
        self, om: NDArray, zz: NDArray, mu_out: NDArray, x_out: NDArray, nis_out: NDArray, P_out: NDArray,
        lost: NDArray[np.bool_],
    ) -> None:  # fmt: skip
        assert self._bank is not None and self.previous_input is not None
        m = self.measurement_dim
        st = IMMState(
            tuple(
                FilterState(self.mode_states[j].copy(), self.mode_covariances[j].copy(),
                            self.mode_residuals[j, :m].copy())
                for j in range(self.n_modes)
            ),
            self.mu.copy(),
            float(self.previous_input[0]),
        )  # fmt: skip
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            for k in range(om.shape[0]):
                cbar = self._Pi.T @ st.mu
                st, x, ll, P, nis = imm_step_full(self._bank, self._Pi, st, om[k], zz[k], self.interacting)
                mu_out[k] = st.mu
                x_out[k] = x
                if nis_out.shape[0]:
                    nis_out[k] = nis
                if P_out.shape[0]:
                    P_out[k] = P
                if _lost(cbar, ll):
                    self.stats[2] += 1
                    lost[k] = True
        for w in caught:
            if issubclass(w.category, NonPositiveDefiniteWarning):
                self.stats[0] += 1
            elif issubclass(w.category, IllConditionedWarning):
                self.stats[1] += 1
            else:
                warnings.warn_explicit(w.message, w.category, w.filename, w.lineno)
        for j, s in enumerate(st.filters):
            self.mode_states[j] = s.x
            self.mode_covariances[j] = s.P
            self.mode_residuals[j, :m] = s.e_post
        self.mu[:] = st.mu
        self.previous_input[0] = st.u_prev

    def missing_counts(self) -> dict[str, int]:
        """Masked samples per measurement channel and the prediction-only steps so far."""
        names = self.strategy.measurement.channels
        out = {nm: int(c) for nm, c in zip(names, self.n_missing, strict=True)}
        out["predict_only"] = int(self.n_predict_only)
        return out

    def _warn(self, before: NDArray) -> None:
        d = self.stats - before
        if d[0]:
            warnings.warn(
                f"{self.spec.strategy}: {int(d[0])} covariance factorisation(s) were not positive definite "
                "and were repaired",
                NonPositiveDefiniteWarning,
                stacklevel=3,
            )
        if d[1]:
            warnings.warn(
                f"{self.spec.strategy}: {int(d[1])} ill-conditioned covariance factorisation(s)",
                IllConditionedWarning,
                stacklevel=3,
            )
        if d[2]:
            warnings.warn(
                f"{self.spec.strategy}: {int(d[2])} sample(s) without a usable likelihood (prior kept; decision -1)",
                NonPositiveDefiniteWarning,
                stacklevel=3,
            )

    def smooth(self, mu: NDArray) -> NDArray:
        """Trailing moving average continuing the previous chunks (:func:`smooth_stream`: chunking-exact)."""
        out = smooth_stream(mu, self.smoothing_window, self._smoothed, self._history)
        keep = 2 * self.smoothing_window - 1
        self._smoothed += mu.shape[0]
        if mu.shape[0] >= keep:
            self._history = np.array(mu[-keep:])
        else:
            self._history = np.concatenate([self._history, mu], axis=0)[-keep:]
        return out

    def decide(
        self, smoothed: NDArray, likelihood_lost: NDArray | None = None, omega: NDArray | None = None,
        final: bool = False,
    ) -> NDArray[np.int64]:  # fmt: skip
        """Decisions continuing the previous chunks (:meth:`decide_all` without the levels).

        Parameters
        ----------
        smoothed : ndarray, shape (T, n)
        likelihood_lost : ndarray of bool, shape (T,), optional
        omega : ndarray, shape (T,), optional
            Pump-speed command (a rule with a gate or a minimum speed needs it).
        final : bool
            The stream ends with this chunk (:meth:`decide_all`).
        """
        return self.decide_all(smoothed, likelihood_lost, omega, final)[0]

    def decide_all(
        self, smoothed: NDArray, likelihood_lost: NDArray | None = None, omega: NDArray | None = None,
        final: bool = False,
    ) -> tuple[NDArray[np.int64], NDArray[np.int8] | None, NDArray[np.int8] | None]:  # fmt: skip
        """``decision``, ``leakage_level``, ``friction_level`` by the rule (:class:`ehafdd.decision.Decider`).

        The decision of diagnose, monitor and the library: the rule on the smoothed
        probabilities, continuing the previous chunks; -1 (unknown, and level -1) where
        the likelihood was lost.  Levels are None unless the runner decides them.  With a
        fixed lag (:attr:`lag` samples) the decisions returned are those that became
        final: of the samples held from the previous calls, then of this chunk less the
        last :attr:`lag` samples of the stream (all of them with ``final``).

        Parameters
        ----------
        smoothed : ndarray, shape (T, n)
        likelihood_lost : ndarray of bool, shape (T,), optional
        omega : ndarray, shape (T,), optional
            Pump-speed command (needed by a rule with a gate or a minimum speed).
        final : bool
            The stream ends with this chunk: the held decisions are returned too.
        """
        p = np.ascontiguousarray(np.asarray(smoothed, dtype=float))
        if omega is None:
            if self.rule.gate_distance > 0 or self.rule.min_speed_rad_s > 0:
                raise ParameterError("a decision rule with a gate or a minimum speed needs the pump speed")
            omega = np.zeros(p.shape[0])
        dec, dl, df = self._decider.process(p, omega)
        lost = np.zeros(p.shape[0], dtype=bool) if likelihood_lost is None else np.asarray(likelihood_lost, bool)
        if self.lag:
            if final:
                tail = self._decider.flush()
                dec = np.concatenate([dec, tail[0]])
                dl, df = (None, None) if dl is None else (np.concatenate([dl, tail[1]]), np.concatenate([df, tail[2]]))
            lost = np.concatenate([self._held_lost, lost])
            self._held_lost = lost[dec.shape[0] :]
            lost = lost[: dec.shape[0]]
        if lost.any():
            dec[lost] = DECISION_UNKNOWN
        levels: list[NDArray[np.int8] | None] = []
        for a in (dl, df):
            if a is None:
                levels.append(None)
                continue
            a8 = a.astype(np.int8)
            if lost.any():
                a8[lost] = -1
            levels.append(a8)
        return dec, levels[0], levels[1]

    @property
    def decision(self) -> int | None:
        """The decision of the last row output (None before the first; -1 if its likelihood was lost).

        Without a fixed lag the last sample processed; with one, :attr:`lag` samples earlier until :meth:`flush`.
        """
        return self._last_decision

    def process(self, chunk: pd.DataFrame) -> DiagnosisResult:
        """Diagnose the next chunk of a run (causal measurements, every state carried).

        Parameters
        ----------
        chunk : pandas.DataFrame
            The run columns ``t, omega_cmd, position_m, delta_p_pa`` and optionally
            ``condition`` (true labels: condition numbers, 0 or -1 for samples that are
            not scored), as read by :func:`ehafdd.io.iter_log_chunks`.

        Returns
        -------
        DiagnosisResult
            Of the chunk's samples (labels carried); the decisions continue those of the
            previous chunks.  With a fixed lag (``rule.lag_s``, :attr:`lag` samples) the
            rows whose decisions became final: those held from the previous chunks, then
            this chunk's less the last :attr:`lag` samples of the stream; :meth:`flush`
            gives the rest at the end.
        """
        if not isinstance(chunk, pd.DataFrame):
            raise DataError(f"chunk must be a pandas DataFrame, got {type(chunk).__name__}")
        if len(chunk) == 0:
            raise DataError("empty chunk")
        labels = _labels(chunk, self.spec.mode_numbers)
        t, om, x, dp = _run_columns(chunk, self.spec.params.actuator.sample_time, self.missing, self.n_samples,
                                     self.spec.params)  # fmt: skip
        meas = self._causal.process(om, x, dp, t=t)
        return self._result(meas, labels, True)

    def _result(self, meas: Measurements, labels: NDArray[np.int64] | None, causal: bool) -> DiagnosisResult:
        mu, x, P, nis, lost = self._process(meas.omega, meas.z(self.spec.kind), self._want)
        smooth = self.smooth(mu)
        dec, dl, df = self.decide_all(smooth, lost, meas.omega)
        rows = {"t": meas.t, "mu": mu, "smooth": smooth, "x": x, "P": P, "nis": nis, "lost": lost, "labels": labels}
        if self.lag:
            rows = self._hold_rows(rows, dec.shape[0])
        return self._rows_result(rows, dec, dl, df, causal)

    def _hold_rows(self, rows: dict[str, Any], done: int) -> dict[str, Any]:
        """The first ``done`` of the held and the new rows; the rest are held (fixed lag)."""
        if self._pending is not None:
            rows = {k: None if v is None else np.concatenate([self._pending[k], v]) for k, v in rows.items()}
        self._pending = {k: None if v is None else v[done:] for k, v in rows.items()}
        return {k: None if v is None else v[:done] for k, v in rows.items()}

    def _rows_result(self, rows: dict[str, Any], dec: NDArray[np.int64], dl: Any, df: Any,
                     causal: bool) -> DiagnosisResult:  # fmt: skip
        if dec.shape[0]:
            self._last_decision = int(dec[-1])
        return DiagnosisResult(
            t=rows["t"],
            mode_probabilities=rows["mu"],
            smoothed_probabilities=rows["smooth"],
            state=rows["x"],
            strategy=self.spec.strategy,
            filtered=self.spec.filtered,
            interacting=self.interacting,
            mode_numbers=self.spec.mode_numbers,
            mode_names=tuple(self.spec.params.condition(i).short for i in self.spec.mode_numbers),
            condition=rows["labels"],
            missing=self.missing_counts(),
            covariance=rows["P"] if self._want is True else None,
            nis=rows["nis"] if self.consistency else None,
            decision=dec,
            likelihood_lost=rows["lost"],
            hysteresis=self.hysteresis,
            hold=self.hold,
            smoothing_window=self.smoothing_window,
            causal=causal,
            rule=self.rule,
            leakage_level=dl,
            friction_level=df,
        )

    def flush(self) -> DiagnosisResult:
        """The rows still held at the end of the stream (fixed lag), now final; no rows without a lag.

        After the last :meth:`process` call: the concatenated results of every
        :meth:`process` call and this one equal the batch :func:`diagnose`.

        Returns
        -------
        DiagnosisResult
        """
        n = self.n_modes
        empty = {"t": np.zeros(0), "mu": np.zeros((0, n)), "smooth": np.zeros((0, n)), "x": np.zeros((0, 4)),
                 "P": np.zeros((0, 4, 4)), "nis": np.zeros((0, n)), "lost": np.zeros(0, dtype=bool),
                 "labels": None}  # fmt: skip
        rows = self._pending if self._pending is not None else empty
        self._pending = None
        dec, dl, df = self._decider.flush()
        lost = self._held_lost
        self._held_lost = np.zeros(0, dtype=bool)
        if lost.any():
            dec[lost] = DECISION_UNKNOWN
        levels = []
        for a in (dl, df):
            a8 = None if a is None else a.astype(np.int8)
            if a8 is not None and lost.any():
                a8[lost] = -1
            levels.append(a8)
        return self._rows_result(rows, dec, levels[0], levels[1], True)


def _run_columns(
    run: pd.DataFrame, sample_time: float, missing: str, offset: int = 0, params: Any = None
) -> tuple[NDArray, ...]:
    """(t, omega, position, dP) of a run or chunk, validated (:func:`ehafdd.measurements.check_run` from 3 rows)."""
    from .measurements import REQUIRED_COLUMNS, check_run

    if len(run) >= 3:
        return check_run(run, sample_time, missing, params)
    absent = [c for c in REQUIRED_COLUMNS if c not in run.columns]
    if absent:
        raise DataError(f"chunk is missing column(s) {', '.join(absent)} (need {', '.join(REQUIRED_COLUMNS)})")
    out = tuple(run[c].to_numpy(dtype=float) for c in REQUIRED_COLUMNS)
    for c, a in zip(REQUIRED_COLUMNS, out, strict=True):
        bad = np.isinf(a) if (missing == "predict" and c in ("position_m", "delta_p_pa")) else ~np.isfinite(a)
        if bad.any():
            raise DataError(f"column {c!r} has NaN or inf (stream sample {offset + int(np.argmax(bad))})")
    return out


def _labels(run: pd.DataFrame, mode_numbers: Sequence[int]) -> NDArray[np.int64] | None:
    """The ``condition`` column as int64 (condition numbers, or 0 / -1 for unscored samples), or None."""
    if "condition" not in run.columns:
        return None
    raw = run["condition"].to_numpy()
    if raw.dtype.kind in "iu" and raw.size:  # the usual case: every label within a range of allowed ones
        lo, hi = int(raw.min()), int(raw.max())
        labels_ok = {*mode_numbers, 0, -1}
        if hi - lo < 64 and all(v in labels_ok for v in range(lo, hi + 1)):
            return raw.astype(np.int64, copy=False)
    if raw.dtype.kind in "iu":  # a lookup table, O(n)
        lut = np.zeros(max(mode_numbers) + 2, dtype=bool)
        lut[[m + 1 for m in mode_numbers]] = True
        lut[0] = lut[1] = True  # -1 and 0
        inside = (raw >= -1) & (raw <= max(mode_numbers))
        bad = ~inside
        bad[inside] = ~lut[raw[inside] + 1]
        if not bad.any():
            return raw.astype(np.int64, copy=False)
    cond = pd.to_numeric(run["condition"], errors="coerce").to_numpy(dtype=float)
    allowed = np.array([*mode_numbers, 0, -1], dtype=float)
    bad = ~np.isfinite(cond) | ~np.isin(cond, allowed)
    if bad.any():
        raise DataError(
            f"column 'condition' must hold condition numbers {min(mode_numbers)}..{max(mode_numbers)}, or 0 / -1 "
            f"for samples that are not scored (first bad at row {int(np.argmax(bad))}: {run['condition'].iloc[int(np.argmax(bad))]!r})"
        )
    return cond.astype(np.int64)


# --------------------------------------------------------------------------- results


#: Column indexes of the diagnosis tables built so far, by column names (a handful of layouts).
_COLUMNS: dict[tuple[str, ...], pd.Index] = {}


def _frame(data: dict[str, Any], n: int) -> pd.DataFrame:
    """``pd.DataFrame(data)`` for 1-D columns of length ``n``, built with less per-call overhead.

    The monitor builds one small table per chunk, where the constructor's per-column checks
    and the column index cost more than the data: the column index is built once per layout
    and the columns go to pandas' array constructor (same frame: values, dtypes, names, index).
    """
    names = tuple(data)
    cols = _COLUMNS.get(names)
    if cols is None:
        if len(_COLUMNS) >= 64:
            _COLUMNS.clear()
        cols = _COLUMNS[names] = pd.Index(list(names))
    make = getattr(pd.DataFrame, "_from_arrays", None)
    if make is None:  # pragma: no cover - a pandas without the array constructor
        return pd.DataFrame(data)
    arrays = [v if isinstance(v, pd.api.extensions.ExtensionArray) else np.asarray(v) for v in data.values()]
    return make(arrays, columns=cols, index=pd.RangeIndex(n))  # type: ignore[no-any-return]


def _array_equal(a: Any, b: Any) -> bool:
    if a is None or b is None:
        return a is b
    a, b = np.asarray(a), np.asarray(b)
    if a.shape != b.shape:
        return False
    if a.dtype.kind == "f" or b.dtype.kind == "f":
        return bool(np.array_equal(a, b, equal_nan=True))
    return bool(np.array_equal(a, b))


@dataclass(frozen=True, eq=False)
class DiagnosisResult:
    """Mode probabilities, combined estimates and decisions of one run (or one chunk of it).

    One probability source: every summary (:attr:`decision`, :meth:`confusion`,
    :meth:`accuracy`, :meth:`mean_correct_probability`, :attr:`final_mode`) reads the
    smoothed probabilities (the trailing moving average of Section 6.1.1); the raw ones
    are kept in :attr:`mode_probabilities` (``confusion(probabilities='raw')``).

    Attributes
    ----------
    t : ndarray, shape (T,)
    mode_probabilities : ndarray, shape (T, n)
        mu_k after each sample (eq. 3-26).
    smoothed_probabilities : ndarray, shape (T, n)
        Trailing ``smoothing_window``-sample moving average (Section 6.1.1).
    state : ndarray, shape (T, 4)
        Combined estimate (eq. 3-27): position m, velocity m/s, acceleration m/s^2, dP Pa.
    strategy : str
    filtered : bool
    interacting : bool
    mode_numbers : tuple of int
        Condition number (Table 6-4) of each column.
    mode_names : tuple of str
    condition : ndarray of int, shape (T,), optional
        True condition labels (when the input had them); 0 and -1 mark samples that are
        not scored (unnamed valve settings, disturbances outside the bank).
    missing : dict, optional
        With ``missing='predict'``: masked samples per filter channel
        (``{'position_m': ..., 'delta_p_pa': ..., 'predict_only': ...}``).
    covariance : ndarray, shape (T, 4, 4), optional
        Combined covariance :math:`P_{k|k}` (eq. 2-51/3-27 incl. the spread of the mode
        means); only with ``consistency=True``.
    nis : ndarray, shape (T, n), optional
        Normalised innovation squared of each mode-matched filter (a priori innovation,
        S of the likelihood; chi-square with m dof when consistent); only with
        ``consistency=True``.
    decision : ndarray of int64, shape (T,), optional
        Decided condition per sample (:func:`decide`: Schmitt trigger with
        ``hysteresis`` and ``hold`` on the smoothed probabilities; -1 where the
        likelihood was lost).  Computed from the start of the result when not given.
    likelihood_lost : ndarray of bool, shape (T,), optional
        Samples on which no mode filter had a usable likelihood (default: none).
    hysteresis : float
    hold : int
        Decision rule (:func:`decide`).
    smoothing_window : int
    final_window_s : float
        Window of :attr:`final_mode` [s].
    causal : bool
        Causal measurements (as streamed; the default) or zero-phase ones (offline).
    rule : DecisionRule, optional
        The decision rule that made :attr:`decision` (None: the one ``hysteresis`` and
        ``hold`` describe).
    leakage_level, friction_level : ndarray of int8, shape (T,), optional
        Level decisions (0 normal, 1 minor, 2 major, -1 undetermined) from the marginal
        probabilities over the leakage x friction grid, by the same rule.

    Notes
    -----
    Equality compares every field by value (arrays element-wise, NaN equal to NaN).
    Instances are not hashable: they hold large arrays, and hashing them would cost a
    pass over the data for a value that is never a dictionary key.
    """

    t: NDArray[np.float64]
    mode_probabilities: NDArray[np.float64]
    smoothed_probabilities: NDArray[np.float64]
    state: NDArray[np.float64]
    strategy: str
    filtered: bool
    interacting: bool
    mode_numbers: tuple[int, ...]
    mode_names: tuple[str, ...]
    condition: NDArray[np.int64] | None = None
    missing: dict[str, int] | None = None
    covariance: NDArray[np.float64] | None = None
    nis: NDArray[np.float64] | None = None
    decision: NDArray[np.int64] = None  # type: ignore[assignment]
    likelihood_lost: NDArray[np.bool_] = None  # type: ignore[assignment]
    hysteresis: float = DEFAULT_HYSTERESIS
    hold: int = 0
    smoothing_window: int = SMOOTHING_WINDOW
    final_window_s: float = FINAL_WINDOW_S
    causal: bool = True
    rule: DecisionRule | None = None
    leakage_level: NDArray[np.int8] | None = None
    friction_level: NDArray[np.int8] | None = None

    __hash__ = None  # type: ignore[assignment]

    def __post_init__(self) -> None:
        t = np.asarray(self.t, dtype=float)
        T = t.shape[0] if t.ndim == 1 else -1
        if T < 0:
            raise ParameterError(f"t must be 1-D, got shape {t.shape}")
        n = len(self.mode_numbers)
        if n == 0 or len(self.mode_names) != n:
            raise ParameterError(
                f"mode_numbers ({n}) and mode_names ({len(self.mode_names)}) must be non-empty and match"
            )
        object.__setattr__(self, "mode_numbers", tuple(int(i) for i in self.mode_numbers))
        object.__setattr__(self, "mode_names", tuple(str(s) for s in self.mode_names))
        for name, shape in (
            ("mode_probabilities", (T, n)),
            ("smoothed_probabilities", (T, n)),
            ("state", (T, 4)),
            ("covariance", (T, 4, 4)),
            ("nis", (T, n)),
        ):
            v = getattr(self, name)
            if v is None:
                continue
            if np.shape(v) != shape:
                raise ParameterError(f"{name} must have shape {shape}, got {np.shape(v)}")
        h, hold = _check_decision_rule(self.hysteresis, self.hold)
        object.__setattr__(self, "hysteresis", h)
        object.__setattr__(self, "hold", hold)
        if int(self.smoothing_window) < 1:
            raise ParameterError(f"smoothing_window must be >= 1, got {self.smoothing_window}")
        if not float(self.final_window_s) >= 0:
            raise ParameterError(f"final_window_s must be >= 0, got {self.final_window_s}")
        lost = np.zeros(T, dtype=bool) if self.likelihood_lost is None else np.asarray(self.likelihood_lost, dtype=bool)
        if lost.shape != (T,):
            raise ParameterError(f"likelihood_lost must have shape ({T},), got {lost.shape}")
        object.__setattr__(self, "likelihood_lost", lost)
        for name in ("leakage_level", "friction_level"):
            v = getattr(self, name)
            if v is not None:
                a = np.asarray(v)
                if a.shape != (T,):
                    raise ParameterError(f"{name} must have shape ({T},), got {a.shape}")
                object.__setattr__(self, name, a.astype(np.int8, copy=False))
        if self.rule is not None and not isinstance(self.rule, DecisionRule):
            raise ParameterError(f"rule must be a DecisionRule, got {type(self.rule).__name__}")
        if self.decision is None:
            r = self.rule
            if r is None:
                dec = decide(self.smoothed_probabilities, self.mode_numbers, h, hold, lost)
            else:
                if r.gate_distance > 0 or r.min_speed_rad_s > 0:
                    raise ParameterError("decision: a rule with a gate or a minimum speed needs the pump speed; "
                                         "pass the decisions")  # fmt: skip
                dt = float(np.median(np.diff(t))) if T > 1 else 1.0
                idx = decide_samples(self.smoothed_probabilities, r.threshold, r.hysteresis, confirm_samples(r, dt),
                                     r.evidence_nat_s, dt, lag=lag_samples(r, dt))  # fmt: skip
                nums = np.asarray(self.mode_numbers, dtype=np.int64)
                dec = np.where(idx >= 0, nums[np.maximum(idx, 0)], 0)
                dec[lost] = DECISION_UNKNOWN
        else:
            dec = np.asarray(self.decision)
            if dec.shape != (T,):
                raise ParameterError(f"decision must have shape ({T},), got {dec.shape}")
            dec = dec.astype(np.int64, copy=False)
        object.__setattr__(self, "decision", dec)
        if self.condition is not None:
            c = np.asarray(self.condition)
            if c.shape != (T,):
                raise ParameterError(f"condition must have {T} entries, got shape {c.shape}")
            object.__setattr__(self, "condition", c.astype(np.int64, copy=False))

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, DiagnosisResult):
            return NotImplemented
        for f in dataclasses.fields(self):
            a, b = getattr(self, f.name), getattr(other, f.name)
            if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
                if not _array_equal(a, b):
                    return False
            elif a != b:
                return False
        return True

    @property
    def n_samples(self) -> int:
        """T."""
        return int(self.t.shape[0])

    @property
    def n_lost(self) -> int:
        """Samples without a usable likelihood (their decision is -1)."""
        return int(np.count_nonzero(self.likelihood_lost))

    @property
    def status(self) -> str:
        """``'ok'``, or ``'untrustworthy'`` when more than 1 % of the samples lost their likelihood."""
        return likelihood_status(self.n_lost, self.n_samples)[0]

    @property
    def reason(self) -> str:
        """Why :attr:`status` is not ``'ok'`` (empty when it is)."""
        return likelihood_status(self.n_lost, self.n_samples)[1]

    @property
    def final_mode(self) -> int:
        """The decision held at the end of the run.

        Rule: the most frequent :attr:`decision` over the samples within
        ``final_window_s`` (0.5 s) of the last one (ties: the one decided last), so a flip
        in the last few tens of milliseconds does not decide the verdict; -1 when the
        likelihood was lost over most of that window.
        """
        if self.n_samples == 0:
            raise ParameterError("empty result: no final mode")
        t = np.asarray(self.t, dtype=float)
        sel = self.decision[t >= t[-1] - float(self.final_window_s)]
        values, counts = np.unique(sel, return_counts=True)
        best = values[counts == counts.max()]
        if best.size == 1:
            return int(best[0])
        last = {int(v): int(np.flatnonzero(sel == v)[-1]) for v in best}
        return max(last, key=last.__getitem__)

    def _probabilities(self, probabilities: str) -> NDArray[np.float64]:
        if probabilities == "smoothed":
            return self.smoothed_probabilities
        if probabilities == "raw":
            return self.mode_probabilities
        raise ParameterError(f"probabilities must be 'smoothed' or 'raw', got {probabilities!r}")

    def _need_labels(self) -> NDArray[np.int64]:
        if self.condition is None:
            raise ParameterError("no true condition labels (input had no 'condition' column)")
        return self.condition

    def scored(self) -> NDArray[np.bool_]:
        """Samples whose true label is a condition of the bank (labels 0 and -1 are not scored)."""
        return np.isin(self._need_labels(), self.mode_numbers)

    def with_condition(self, condition: ArrayLike) -> DiagnosisResult:
        """Copy with true labels attached."""
        return dataclasses.replace(self, condition=np.asarray(condition).astype(np.int64))

    def rows(self, index: Any) -> DiagnosisResult:
        """The result restricted to some samples (a slice or an index array; decisions kept as they are).

        Parameters
        ----------
        index : slice or array_like of int or bool
        """

        def sel(a: Any) -> Any:
            return None if a is None else a[index]

        return dataclasses.replace(
            self,
            t=self.t[index],
            mode_probabilities=self.mode_probabilities[index],
            smoothed_probabilities=self.smoothed_probabilities[index],
            state=self.state[index],
            condition=sel(self.condition),
            covariance=sel(self.covariance),
            nis=sel(self.nis),
            decision=self.decision[index],
            likelihood_lost=self.likelihood_lost[index],
            leakage_level=sel(self.leakage_level),
            friction_level=sel(self.friction_level),
        )

    def confusion(self, probabilities: str = "smoothed") -> NDArray[np.float64]:
        """Mean probability of each model (rows) per true condition (columns); NaN columns are absent.

        Thesis table convention (Tables 6-6..6-19; errata A15): rows = model, columns = true
        condition; every present column sums to 1.

        Parameters
        ----------
        probabilities : {'smoothed', 'raw'}
            The smoothed probabilities (the source of every summary) or the raw ones.
        """
        cond = self._need_labels()
        mu = self._probabilities(probabilities)
        n = len(self.mode_numbers)
        out = np.full((n, n), np.nan)
        for col, c in enumerate(self.mode_numbers):
            sel = cond == c
            if sel.any():
                out[:, col] = mu[sel].mean(axis=0)
        return out

    def accuracy(self) -> float:
        """Share of scored samples whose :attr:`decision` is the true condition (0 and -1 count as wrong)."""
        ok = self.scored()
        return float(np.mean(self.decision[ok] == self.condition[ok])) if ok.any() else float("nan")  # type: ignore[index]

    def accuracy_determined(self) -> float:
        """Accuracy over the scored samples with a determined decision (>= 1); NaN if there are none."""
        ok = self.scored() & (self.decision >= 1)
        return float(np.mean(self.decision[ok] == self.condition[ok])) if ok.any() else float("nan")  # type: ignore[index]

    def coverage(self) -> float:
        """Share of the scored samples with a determined decision (>= 1)."""
        ok = self.scored()
        return float(np.mean(self.decision[ok] >= 1)) if ok.any() else float("nan")

    def unknown_share(self) -> float:
        """Share of the scored samples decided -1 (unknown or lost likelihood)."""
        ok = self.scored()
        return float(np.mean(self.decision[ok] == DECISION_UNKNOWN)) if ok.any() else float("nan")

    def mean_correct_probability(self, probabilities: str = "smoothed") -> float:
        """Mean probability given to the true condition over the scored samples."""
        ok = self.scored()
        if not ok.any():
            return float("nan")
        mu = self._probabilities(probabilities)
        idx = {c: i for i, c in enumerate(self.mode_numbers)}
        cols = np.array([idx[int(c)] for c in self.condition[ok]])  # type: ignore[index]
        return float(mu[np.flatnonzero(ok), cols].mean())

    def to_pandas(self, extra: Mapping[str, ArrayLike] | None = None) -> pd.DataFrame:
        """The diagnosis table of :data:`ehafdd.schema.DIAGNOSIS_COLUMNS` (names, order and dtypes).

        Columns t, mu_<i>, mu_smooth_<i> (i = condition number), est_<state>, with the
        consistency outputs ``var_<state>`` (diagonal of the combined covariance) and
        ``nis_<i>`` (NIS of mode i's filter), then decision, likelihood_lost, with
        labels condition, and with level decisions leakage_level and friction_level.

        Parameters
        ----------
        extra : mapping of str to array_like, optional
            Further columns (one value per sample) appended after those, in their order
            (the monitor's severity columns): the table is built once, which costs far
            less than inserting columns into it afterwards.
        """
        data: dict[str, Any] = {"t": self.t}
        for c, col in zip(self.mode_numbers, self.mode_probabilities.T, strict=True):
            data[f"mu_{c}"] = col
        for c, col in zip(self.mode_numbers, self.smoothed_probabilities.T, strict=True):
            data[f"mu_smooth_{c}"] = col
        for name, col in zip(STATE_NAMES, self.state.T, strict=True):
            data[f"est_{name}"] = col
        if self.covariance is not None:
            for i, name in enumerate(STATE_NAMES):
                data[f"var_{name}"] = self.covariance[:, i, i]
        if self.nis is not None:
            for c, col in zip(self.mode_numbers, self.nis.T, strict=True):
                data[f"nis_{c}"] = col
        data["decision"] = self.decision.astype(np.int64, copy=False)
        data["likelihood_lost"] = self.likelihood_lost
        if self.condition is not None:
            data["condition"] = self.condition
        if self.leakage_level is not None and self.friction_level is not None:
            data["leakage_level"] = self.leakage_level
            data["friction_level"] = self.friction_level
        if extra:
            clash = sorted(set(extra) & set(data))
            if clash:
                raise ParameterError(f"extra columns {', '.join(clash)} clash with the diagnosis columns")
            data.update(extra)
        return _frame(data, self.n_samples)

    def true_mode_nis(self) -> NDArray[np.float64]:
        """NIS of the filter of the true condition per sample (NaN where not scored; needs consistency and labels)."""
        if self.nis is None:
            raise ParameterError("no NIS (run diagnose with consistency=True)")
        ok = self.scored()
        idx = {c: i for i, c in enumerate(self.mode_numbers)}
        out = np.full(self.n_samples, np.nan)
        rows = np.flatnonzero(ok)
        out[rows] = self.nis[rows, [idx[int(c)] for c in self.condition[rows]]]  # type: ignore[index]
        return out

    def plot(self, ax: Any = None, smoothed: bool = True, path: str | None = None) -> Any:
        """Mode probabilities against time, the true condition shaded when known.

        Parameters
        ----------
        ax : matplotlib Axes or sequence of n Axes, optional
            One Axes: every mode's probability overlaid (legend by condition).  A sequence
            of ``n`` Axes (or None: a new figure of n stacked Axes): one mode per Axes.
        smoothed : bool
            Plot the smoothed (default) or the raw probabilities.
        path : str, optional
            Save the figure there (PNG, 110 dpi).

        Returns
        -------
        matplotlib Axes or ndarray of Axes
            What was drawn on: ``ax`` itself, or the new stacked Axes.
        """
        import matplotlib.pyplot as plt

        if isinstance(ax, str | os.PathLike):  # first-release call plot(path)
            ax, path = None, os.fspath(ax)
        n = len(self.mode_numbers)
        mu = self.smoothed_probabilities if smoothed else self.mode_probabilities
        title = (
            f"{self.strategy} ({'filtered' if self.filtered else 'unfiltered'}, "
            f"{'interacting' if self.interacting else 'non-interacting'})"
        )
        if ax is not None and hasattr(ax, "plot"):
            for i, c in enumerate(self.mode_numbers):
                ax.plot(self.t, mu[:, i], lw=0.8, label=f"{c} {self.mode_names[i]}")
            if self.condition is not None:
                ax2 = ax.twinx()
                ax2.step(self.t, self.condition, where="post", color="k", lw=0.6, alpha=0.5)
                ax2.set_ylabel("true condition")
            ax.set_ylim(-0.02, 1.02)
            ax.set_xlabel("t [s]")
            ax.set_ylabel("probability")
            ax.set_title(title, fontsize=9)
            ax.legend(fontsize=6, ncol=3)
            if path is not None:
                save_figure(ax.figure, path, dpi=110)
            return ax
        if ax is None:
            fig, grid = plt.subplots(n, 1, figsize=(9, 1.2 * n + 1), sharex=True, squeeze=False)
            axes = grid[:, 0]
            fig.suptitle(title)
        else:
            axes = np.asarray(ax, dtype=object).ravel()
            if axes.shape[0] != n:
                raise ParameterError(f"ax must be one Axes or {n} Axes, got {axes.shape[0]}")
            fig = axes[0].figure
        for i, a in enumerate(axes):
            c = self.mode_numbers[i]
            if self.condition is not None:
                a.fill_between(self.t, 0, 1, where=self.condition == c, color="0.85", step="mid", label="true")
            a.plot(self.t, mu[:, i], lw=0.8)
            a.set_ylim(-0.02, 1.02)
            a.set_ylabel(f"{c} {self.mode_names[i]}", rotation=0, ha="right", fontsize=8)
        axes[-1].set_xlabel("t [s]")
        if ax is None:
            fig.tight_layout()
        if path is not None:
            save_figure(fig, path, dpi=110)
        return axes


def diagnose(
    run_df: pd.DataFrame,
    strategy: str,
    params: EHAParams | None = None,
    filtered: bool = False,
    fast: bool = True,
    interacting: bool = True,
    causal: bool = True,
    cutoff_hz: float = DEFAULT_CUTOFF_HZ,
    model_config: ModelConfig = _DEFAULT_CONFIG,
    saturation: Literal["element", "all"] = "element",
    psi_shape: Literal["matrix", "gain"] = "matrix",
    measurement_noise_cov: ArrayLike | None = None,
    smoothing_window: int = SMOOTHING_WINDOW,
    chunk_size: int = 200_000,
    progress: bool = False,
    missing: Literal["error", "predict"] = "error",
    consistency: bool | str = False,
    hysteresis: float = DEFAULT_HYSTERESIS,
    hold: int = 0,
    final_window_s: float = FINAL_WINDOW_S,
    rule: DecisionRule | None = None,
    levels: bool = False,
) -> DiagnosisResult:
    """Run one FDD strategy on a whole run table.

    With its defaults this is exactly the streaming result: the same as feeding the
    run to :meth:`IMMRunner.process` (or :class:`ehafdd.monitor.ConditionMonitor`) in
    chunks of any size with the same settings.  ``causal=False`` is the offline option
    of the thesis (zero-phase Butterworth and central differences, used by
    ``reproduce``), which no stream can reproduce.

    Parameters
    ----------
    run_df : pandas.DataFrame
        Columns ``t, omega_cmd, position_m, delta_p_pa`` (optional ``condition``: true
        labels, condition numbers or 0 / -1 for samples that are not scored).
    strategy : str
        A registered strategy (:func:`ehafdd.strategies.strategy_names`).
    params : EHAParams, optional
        Defaults to the thesis parameters.
    filtered : bool
        Low-pass the measurements (and use the filtered R).
    fast : bool
        numba kernels (True) or the NumPy reference.
    interacting : bool
        IMM or the non-interacting bank.
    causal : bool
        Causal measurements (default: backward differences and a causal Butterworth, as
        in streaming) or, with False, the offline zero-phase ones (Section 5.3.3).
    cutoff_hz, model_config, saturation, psi_shape, measurement_noise_cov
        See :class:`BankSpec` and :mod:`ehafdd.measurements`.
    smoothing_window : int
    chunk_size : int
        Samples per kernel call (progress-bar granularity; results do not depend on it).
    progress : bool
        tqdm bar on stderr.
    missing : {'error', 'predict'}
        NaN in ``position_m`` / ``delta_p_pa``: rejected, or masked per channel
        (:mod:`ehafdd.measurements` for the derived channels, :class:`IMMRunner`).
        The counts are in ``DiagnosisResult.missing``.
    consistency : bool or 'nis'
        Also return the combined covariance (T, 4, 4) and the per-mode NIS (T, n)
        (``DiagnosisResult.covariance`` / ``.nis``, :meth:`IMMRunner.process_measurements_full`);
        ``'nis'``: the per-mode NIS only (no covariance, at a fraction of the cost).
    hysteresis, hold : float, int
        Decision rule of the first release (:func:`decide`), when ``rule`` is not given.
    final_window_s : float
        Window of ``DiagnosisResult.final_mode`` [s].
    rule : DecisionRule, optional
        The decision rule (:mod:`ehafdd.decision`; e.g. ``ehafdd.defaults.PRODUCT.rule``).
    levels : bool
        Also decide ``leakage_level`` and ``friction_level``.

    Returns
    -------
    DiagnosisResult
    """
    p = default_params() if params is None else params
    spec = BankSpec(
        strategy, p, filtered, model_config, saturation, psi_shape,
        None if measurement_noise_cov is None else np.asarray(measurement_noise_cov, dtype=float),
    )  # fmt: skip
    runner = IMMRunner(spec, fast=fast, interacting=interacting, cutoff_hz=cutoff_hz,
                       smoothing_window=smoothing_window, missing=missing, consistency=consistency,
                       hysteresis=hysteresis, hold=hold, rule=rule, levels=levels)  # fmt: skip
    if not isinstance(run_df, pd.DataFrame):
        raise DataError(f"run must be a pandas DataFrame, got {type(run_df).__name__}")
    labels = _labels(run_df, spec.mode_numbers)
    if causal:
        from .measurements import check_run

        t, om, x, dp = check_run(run_df, p.actuator.sample_time, missing, p)
        meas = runner._causal.process(om, x, dp, t=t)
    else:
        meas = measurements_from_run(
            run_df, filtered=filtered, cutoff_hz=cutoff_hz, sample_time=p.actuator.sample_time, missing=missing
        )
    z = meas.z(spec.kind)
    T = z.shape[0]
    mus, xs, niss, Ps, losts = [], [], [], [], []
    from tqdm import tqdm

    with tqdm(total=T, disable=not progress, unit="sample", desc=spec.strategy, leave=False) as bar:
        for a in range(0, T, max(int(chunk_size), 1)):
            b = min(T, a + int(chunk_size))
            mu, x, P, nis, lost = runner._process(meas.omega[a:b], z[a:b], runner._want)
            mus.append(mu)
            xs.append(x)
            niss.append(nis)
            Ps.append(P)
            losts.append(lost)
            bar.update(b - a)
    mu = np.concatenate(mus)
    smoothed = runner.smooth(mu)
    lost_all = np.concatenate(losts)
    dec, dl, df = runner.decide_all(smoothed, lost_all, meas.omega, final=True)
    return DiagnosisResult(
        t=meas.t,
        mode_probabilities=mu,
        smoothed_probabilities=smoothed,
        state=np.concatenate(xs),
        strategy=spec.strategy,
        filtered=bool(filtered),
        interacting=bool(interacting),
        mode_numbers=spec.mode_numbers,
        mode_names=tuple(p.condition(i).short for i in spec.mode_numbers),
        condition=labels,
        missing=runner.missing_counts(),
        covariance=np.concatenate(Ps) if runner._want is True else None,
        nis=np.concatenate(niss) if consistency else None,
        decision=dec,
        likelihood_lost=lost_all,
        hysteresis=runner.hysteresis,
        hold=runner.hold,
        smoothing_window=runner.smoothing_window,
        final_window_s=final_window_s,
        causal=bool(causal),
        rule=runner.rule,
        leakage_level=dl,
        friction_level=df,
    )


def diagnose_with(
    run_df: pd.DataFrame,
    config: DiagnosisConfig = PRODUCT,
    params: EHAParams | None = None,
    r_log: pd.DataFrame | None = None,
    **options: Any,
) -> DiagnosisResult:
    """:func:`diagnose` with a :class:`ehafdd.defaults.DiagnosisConfig`: what ``ehafdd diagnose`` runs.

    The bank's parameters are ``params`` (your actuator) or the configuration's packaged
    set; R is the configuration's (:func:`ehafdd.defaults.resolve_noise`: by default
    eq. 6-8 on the first second of ``run_df``), and every reason not to trust a data R is
    issued as an :class:`ehafdd.errors.EhafddWarning`.  ``diagnose_with(run)`` is the
    product configuration; ``diagnose_with(run, ehafdd.defaults.THESIS)`` gives the
    numbers of ``ehafdd reproduce`` for the same run.

    Parameters
    ----------
    run_df : pandas.DataFrame
        The log (columns as :func:`diagnose`).
    config : DiagnosisConfig
        Default :data:`ehafdd.defaults.PRODUCT`.
    params : EHAParams, optional
    r_log : pandas.DataFrame, optional
        Calibration log, when ``config.r_source`` names one.
    **options
        Further :func:`diagnose` options that the configuration does not set (``fast``,
        ``missing``, ``consistency``, ``saturation``, ``psi_shape``, ``progress``, ...).

    Returns
    -------
    DiagnosisResult

    References
    ----------
    Thesis eq. (6-8) and Section 6.1 (R), Section 6.1.1 (decisions).
    """
    taken = {"strategy", "filtered", "interacting", "causal", "cutoff_hz", "rule", "levels", "hysteresis", "hold"}
    clash = sorted(taken & set(options))
    if clash:
        raise ParameterError(f"diagnose_with: {', '.join(clash)} come from the configuration; use config.replace()")
    p = bank_parameters(config) if params is None else params
    pr, notes = resolve_noise(config, p, run_df, r_log)
    for note in notes:
        warnings.warn(f"R by eq. 6-8: {note}", EhafddWarning, stacklevel=2)
    return diagnose(run_df, config.strategy, params=pr, filtered=config.filtered, interacting=config.interacting,
                    causal=config.causal, cutoff_hz=config.cutoff_hz, rule=config.rule, levels=config.levels,
                    **options)  # fmt: skip
