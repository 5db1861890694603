r"""The physical limit: an oracle that knows the plant, and a separability map.

Oracle (window likelihoods with the rig simulator itself)
---------------------------------------------------------
The oracle knows everything a diagnosis can never know exactly: the rig model and its
constants, the sensor model and its noise levels.  It does not know the condition
history.  For every condition c of Table 6-4 it *replays* the true pump-speed command
through the rig simulator with the valves held at c's Table 4-3 setting from the run
start, noise-free, which gives the trajectory :math:`x_c(t), \Delta P_c(t)` the
actuator would follow in condition c (after a change the actuator's transient decays
within tens of milliseconds, so the replay is the right reference shortly after it).
On the trailing window of N samples ending at k it scores the measured run
:math:`(x_m, \Delta P_m)`:

.. math::

    \ell_c(k) = -\frac{1}{2\sigma_{\Delta P}^2}\sum_{i} (\Delta P_{m,i} - \Delta P_{c,i})^2
                -\frac{1}{2\sigma_x^2}\min_{b}\sum_{i} (x_{m,i} - x_{c,i} - b)^2

(i over the window; the position offset b between the replay and the run is a nuisance
parameter, the minimum is the centred sum of squares), with the sensor model's noise:
:math:`\sigma_{\Delta P}^2 = 2\sigma_p^2` (two transducers), :math:`\sigma_x^2 =
\sigma_{x,white}^2 + q^2/12` (white noise plus encoder quantisation).  The oracle's
probabilities are :math:`\mathrm{softmax}_c\,\ell_c(k)` (uniform prior), its
decisions those of the same decision rule as every strategy.  It is causal, uses the
raw (unfiltered) measurements, and is exact up to the transients after a change and the
Gaussian treatment of the quantisation: a practical upper bound of what any method can
reach with a window of that length.  The window (default 100 ms) trades delay for
separability; the benchmark reports the oracle for several windows.

Separability map
----------------
For a pair of conditions (i, j) at a constant pump speed, the steady states of the rig
(:func:`ehafdd.plant.rig_steady_state`) differ by :math:`\Delta v, \Delta(\Delta P)`.
Over a window of N samples (period dt) the Mahalanobis distance between the two
hypotheses' measurement windows is

.. math::

    d^2 = N\frac{\Delta(\Delta P)^2}{\sigma_{\Delta P}^2}
          + \frac{\Delta v^2\,dt^2\,N(N^2 - 1)}{12\,\sigma_x^2}

(pressure: N independent samples; velocity: the least-squares slope of the position
window, variance :math:`12\sigma_x^2/(dt^2 N(N^2-1))`).  Two equally likely hypotheses
at distance d are confused with probability :math:`\Phi(-d/2)`; the map marks
:math:`d < 2 z_{0.95} = 3.29` (more than 5 % confusion) as *not separable* in one
window.  Transients carry extra information the steady states do not, so the map is a
conservative statement about steady running.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any

import numpy as np
import pandas as pd
from numpy.typing import NDArray
from scipy import stats

from .._atomic import save_figure
from ..decision import SeparabilityTable, window_distance
from ..errors import ParameterError

__all__ = [
    "DEFAULT_WINDOW_S",
    "SEPARABLE_DISTANCE",
    "noise_variances",
    "replay_conditions",
    "window_log_likelihoods",
    "oracle_probabilities",
    "SeparabilityMap",
    "separability_map",
]

#: Default oracle window [s].
DEFAULT_WINDOW_S = 0.1
#: Distance below which two conditions count as not separable (5 % pairwise confusion).
SEPARABLE_DISTANCE = float(2.0 * stats.norm.ppf(0.95))


def noise_variances(sensors: Any = None) -> tuple[float, float]:
    """(sigma_x^2 [m^2], sigma_dP^2 [Pa^2]) of the sensor model (module docstring)."""
    from ..plant import SensorParams

    s = SensorParams() if sensors is None else sensors
    var_x = s.position_noise_std_m**2 + s.encoder_resolution_m**2 / 12.0
    var_dp = 2.0 * s.pressure_noise_std_pa**2
    if var_x <= 0 or var_dp <= 0:
        raise ParameterError("oracle: the sensor model has no noise (variances must be > 0)")
    return float(var_x), float(var_dp)


def replay_conditions(scenario: Any, rig: Any = None, conditions: tuple[int, ...] = tuple(range(1, 10))) -> dict:
    """Noise-free rig trajectories of the scenario's command with the valves held at each condition.

    Returns
    -------
    dict
        ``{c: (position_m (T,), delta_p_pa (T,))}``.
    """
    from ..params import default_params
    from ..plant import simulate

    p = default_params()
    out = {}
    for c in conditions:
        lv, fv = p.condition(c).valve_volts
        segs = tuple(dataclasses.replace(s, leak_volts=lv, friction_volts=fv, ramp=False, condition=c)
                     for s in scenario.segments)  # fmt: skip
        r = simulate(scenario.replace(segments=segs), plant="rig", noise=False, rig=rig)
        out[c] = (r.position_true_m, r.delta_p_true_pa)
    return out


def _window_sum(y: NDArray[np.float64], n: int) -> NDArray[np.float64]:
    cs = np.concatenate([[0.0], np.cumsum(y)])
    k = np.arange(1, y.shape[0] + 1)
    lo = np.maximum(k - n, 0)
    return cs[k] - cs[lo]


def window_log_likelihoods(
    position_m: NDArray[np.float64],
    delta_p_pa: NDArray[np.float64],
    replays: dict,
    window_s: float = DEFAULT_WINDOW_S,
    sample_time: float = 1e-4,
    sensors: Any = None,
) -> tuple[NDArray[np.float64], tuple[int, ...]]:
    """Causal window log-likelihood of every replayed condition (module docstring).

    Returns
    -------
    ll : ndarray, shape (T, n)
    conditions : tuple of int
        Condition of each column.
    """
    if not window_s > 0:
        raise ParameterError(f"oracle window must be > 0 s, got {window_s!r}")
    n = max(int(round(window_s / sample_time)), 1)
    var_x, var_dp = noise_variances(sensors)
    conds = tuple(sorted(replays))
    T = position_m.shape[0]
    k = np.arange(1, T + 1)
    cnt = np.minimum(k, n).astype(float)
    ll = np.empty((T, len(conds)))
    for j, c in enumerate(conds):
        xc, pc = replays[c]
        r = position_m - xc
        r = r - r[0]  # conditioning of the running sums (the offset is a nuisance anyway)
        s1 = _window_sum(r, n)
        s2 = _window_sum(r * r, n)
        ssx = np.maximum(s2 - s1 * s1 / cnt, 0.0)
        e = delta_p_pa - pc
        ssp = _window_sum(e * e, n)
        ll[:, j] = -0.5 * ssx / var_x - 0.5 * ssp / var_dp
    return ll, conds


def oracle_probabilities(ll: NDArray[np.float64]) -> NDArray[np.float64]:
    """Softmax over conditions (uniform prior), log-sum-exp stabilised."""
    a = ll - ll.max(axis=1, keepdims=True)
    w = np.exp(a)
    return w / w.sum(axis=1, keepdims=True)


@dataclass(frozen=True)
class SeparabilityMap:
    """Steady-state distance between every pair of conditions over pump speed.

    Attributes
    ----------
    speeds_rad_s : ndarray, shape (S,)
    pairs : tuple of (int, int)
    distance : ndarray, shape (S, n_pairs)
        Mahalanobis distance d per window (module docstring).
    window_s : float
    velocity_m_s, delta_p_pa : ndarray, shape (S, 9)
        Steady states used.
    """

    speeds_rad_s: NDArray[np.float64]
    pairs: tuple[tuple[int, int], ...]
    distance: NDArray[np.float64]
    window_s: float
    velocity_m_s: NDArray[np.float64]
    delta_p_pa: NDArray[np.float64]

    def separable(self, threshold: float = SEPARABLE_DISTANCE) -> NDArray[np.bool_]:
        """d >= threshold per (speed, pair)."""
        return self.distance >= threshold

    def min_separable_speed(self, threshold: float = SEPARABLE_DISTANCE) -> dict[tuple[int, int], float]:
        """Lowest speed of the grid from which on the pair stays separable (NaN: never)."""
        ok = self.separable(threshold)
        out = {}
        for j, pr in enumerate(self.pairs):
            bad = np.flatnonzero(~ok[:, j])
            if bad.size == 0:
                out[pr] = float(self.speeds_rad_s[0])
            elif bad[-1] == ok.shape[0] - 1:
                out[pr] = float("nan")
            else:
                out[pr] = float(self.speeds_rad_s[bad[-1] + 1])
        return out

    def table(self) -> SeparabilityTable:
        """The (S, 9, 9) distance table of :mod:`ehafdd.decision` (speed 0 added as fully confusable)."""
        n = 9
        d = np.zeros((self.speeds_rad_s.size, n, n))
        for j, (a, b) in enumerate(self.pairs):
            d[:, a - 1, b - 1] = d[:, b - 1, a - 1] = self.distance[:, j]
        w = self.speeds_rad_s
        if w[0] > 0:
            w = np.concatenate([[0.0], w])
            d = np.concatenate([np.zeros((1, n, n)), d])
        return SeparabilityTable(w, d, tuple(range(1, n + 1)), self.window_s)

    def to_pandas(self) -> pd.DataFrame:
        """Long table: speed_rad_s, condition_a, condition_b, distance, separable."""
        rows = []
        ok = self.separable()
        for j, (a, b) in enumerate(self.pairs):
            for i, w in enumerate(self.speeds_rad_s):
                rows.append({"speed_rad_s": float(w), "condition_a": a, "condition_b": b,
                             "distance": float(self.distance[i, j]), "separable": bool(ok[i, j])})  # fmt: skip
        return pd.DataFrame(rows)

    def plot(self, path: str | None = None, names: dict[int, str] | None = None) -> Any:
        """Heat map log10(d) over speed x pair with the separability contour; returns the figure."""
        import matplotlib

        if path is not None:
            matplotlib.use("Agg", force=False)
        import matplotlib.pyplot as plt

        nm = names or {}
        labels = [f"{nm.get(a, a)} vs {nm.get(b, b)}" for a, b in self.pairs]
        fig, ax = plt.subplots(figsize=(9, 0.22 * len(self.pairs) + 2.0))
        d = np.log10(np.maximum(self.distance, 1e-3)).T
        im = ax.pcolormesh(self.speeds_rad_s, np.arange(len(self.pairs)), d, shading="nearest", cmap="viridis",
                           vmin=-1, vmax=3)  # fmt: skip
        bad = ~self.separable().T
        ys, xs = np.nonzero(bad)
        ax.scatter(self.speeds_rad_s[xs], ys, marker="x", s=10, color="red", lw=0.8,
                   label=f"not separable (d < {SEPARABLE_DISTANCE:.2f})")  # fmt: skip
        ax.set_yticks(np.arange(len(self.pairs)))
        ax.set_yticklabels(labels, fontsize=6)
        ax.set_xlabel("pump speed [rad/s]")
        ax.set_title(f"steady-state separability per {self.window_s * 1e3:g} ms window (log10 of distance d)",
                     fontsize=9)  # fmt: skip
        fig.colorbar(im, ax=ax, label="log10 d")
        ax.legend(loc="upper right", fontsize=7)
        fig.tight_layout()
        if path is not None:
            save_figure(fig, path, dpi=110)
        return fig


def separability_map(
    speeds_rad_s: Any = None,
    window_s: float = DEFAULT_WINDOW_S,
    rig: Any = None,
    sensors: Any = None,
    sample_time: float = 1e-4,
) -> SeparabilityMap:
    """Pairwise steady-state separability of the nine conditions (module docstring).

    Parameters
    ----------
    speeds_rad_s : array_like, optional
        Pump speeds (default 5, 10, ..., 150 rad/s).
    window_s : float
        Window length [s].
    rig : RigParams, optional
    sensors : SensorParams, optional

    Examples
    --------
    >>> m = separability_map([100.0], window_s=0.1)
    >>> bool(m.separable()[0, m.pairs.index((1, 2))])   # Normal vs Minor Leakage at 100 rad/s
    True
    """
    from ..params import default_params
    from ..plant import rig_steady_state

    w = np.arange(5.0, 151.0, 5.0) if speeds_rad_s is None else np.asarray(speeds_rad_s, dtype=float)
    if w.ndim != 1 or w.size == 0 or not np.all(w > 0):
        raise ParameterError("separability map: speeds must be a non-empty list of positive speeds")
    if not window_s > 0:
        raise ParameterError(f"separability map: window must be > 0 s, got {window_s!r}")
    p = default_params()
    var_x, var_dp = noise_variances(sensors)
    v = np.zeros((w.size, 9))
    dp = np.zeros((w.size, 9))
    for c in p.conditions:
        lv, fv = c.valve_volts
        for i, s in enumerate(w):
            ss = rig_steady_state(float(s), lv, fv, rig=rig)
            v[i, c.number - 1] = ss.velocity_m_s
            dp[i, c.number - 1] = ss.delta_p_pa
    n = max(int(round(window_s / sample_time)), 1)
    pairs = tuple((a, b) for a in range(1, 10) for b in range(a + 1, 10))
    d = np.zeros((w.size, len(pairs)))
    for j, (a, b) in enumerate(pairs):
        d[:, j] = window_distance(v[:, a - 1] - v[:, b - 1], dp[:, a - 1] - dp[:, b - 1], n, var_x, var_dp,
                                  sample_time)  # fmt: skip
    return SeparabilityMap(w, pairs, d, float(window_s), v, dp)
