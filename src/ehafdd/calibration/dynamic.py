"""Dynamic calibration of the rig simulator: bandwidths (Table 5-8), entrained air (Section 5.2.4).

The static constants (:mod:`ehafdd.calibration.static`) fix the steady states; three constants
shape the transients and do not move any steady state:

* ``air_fraction`` -- entrained air in the main circuit (the thesis' rig has solid tubing, so
  the low effective modulus it identified is air): fitted so that the thesis' own Section 5.2.4
  procedure (the eq. 5-20 EKF on the 124.6 rad/s, 10 Hz sine) applied to the rig returns the
  thesis' 2.07e8 Pa (:func:`fit_air_fraction`);
* ``aux_bulk_modulus`` -- compliance of the friction (auxiliary) cylinder circuit, which makes
  the throttled friction force lag the velocity: fitted to the Table 5-8 bandwidths
  (:func:`fit_aux_bulk_modulus`);
* the motor speed loop (20 Hz, "dampened after 20 Hz", Section 5.3.2), held.

:func:`table_5_8_residuals` runs the Section 5.3.2.3 experiment (chirp 0.1-60 Hz at the
Table 5-7 mean and amplitude, ETFE from motor voltage to velocity, -3 dB bandwidth) through
the identification procedures of :mod:`ehafdd.identify`.

References
----------
Thesis Sections 5.2.4 and 5.3.2.3, Tables 5-7, 5-8 and 5-13.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

from .._atomic import save_figure
from ..errors import ParameterError
from ..identify.experiments import chirp_scenarios
from ..identify.frequency import frequency_response
from ..params import EHAParams, default_params
from ..plant import RigParams, simulate
from ..scenarios import scenario_from_dict
from .transients import THESIS_BULK_MODULUS_PA, bulk_modulus_experiment, validation_rmse

__all__ = [
    "TABLE_5_8_HZ",
    "CHIRP_START_MARGIN_M",
    "table_5_8_residuals",
    "table_5_13_residuals",
    "fit_air_fraction",
    "fit_aux_bulk_modulus",
    "markdown_table_5_8",
    "figure_table_5_8",
]

#: Table 5-8: bandwidth [Hz] of conditions 1..9 (ETFE of the rig, -3 dB)
TABLE_5_8_HZ = {1: 19.0, 2: 25.0, 3: 30.0, 4: 28.0, 5: 31.0, 6: 29.0, 7: 30.0, 8: 32.0, 9: 40.0}
#: the chirp runs start this far inside the retracted end stop [m] (a 20 s chirp at a
#: 5 V mean travels about 1.1 m one way)
CHIRP_START_MARGIN_M = 0.02


def table_5_8_residuals(
    rig: RigParams | None = None,
    params: EHAParams | None = None,
    conditions: Sequence[int] = range(1, 10),
    seed: int = 0,
) -> list[dict[str, Any]]:
    """Table 5-8 on the rig: -3 dB bandwidth of the ETFE from motor voltage to velocity.

    The Section 5.3.2.3 chirp (0.1-60 Hz, 20 s, Table 5-7 mean and amplitude;
    :func:`ehafdd.identify.experiments.chirp_scenarios`) is simulated with calibrated
    sensor noise and analysed by :func:`ehafdd.identify.frequency.frequency_response`.  With
    end stops the run starts at the retracted end (the mean input drives the piston one way).

    Returns
    -------
    list of dict
        condition, bandwidth_hz, table_hz, rel_error, travel_m (largest displacement from the
        start), end_stop (whether the run touched a stop).
    """
    rig = RigParams() if rig is None else rig
    params = default_params() if params is None else params
    x0 = -0.5 * rig.stroke + CHIRP_START_MARGIN_M if rig.stroke > 0 else 0.0
    rows = []
    for n in conditions:
        sc = scenario_from_dict(chirp_scenarios(params, int(n))[0], source=f"<chirp-{n}>", params=params)
        run = simulate(sc, seed=seed, rig=rig, params=params, initial_position_m=x0)
        bw = frequency_response(run.to_pandas()).bandwidth_hz()
        tab = TABLE_5_8_HZ[int(n)]
        rows.append(
            {
                "condition": int(n),
                "bandwidth_hz": float(bw),
                "table_hz": tab,
                "rel_error": float(bw / tab - 1.0),
                "travel_m": float(abs(run.position_true_m - x0).max()),
                "end_stop": bool(run.end_stop.any()),
            }
        )
    return rows


def table_5_13_residuals(
    rig: RigParams | None = None, params: EHAParams | None = None, seeds: Sequence[int] = (0, 1, 2)
) -> list[dict[str, float]]:
    """Table 5-13 on the rig: velocity RMSE of eq. (6-4) against the rig on the Section 5.4.1
    input (:func:`ehafdd.calibration.transients.validation_rmse`, mean over ``seeds``)."""
    return validation_rmse(rig, params, seeds=seeds)


def fit_air_fraction(
    rig: RigParams | None = None,
    params: EHAParams | None = None,
    target_pa: float = THESIS_BULK_MODULUS_PA,
    bracket: tuple[float, float] = (2e-4, 2e-2),
    seeds: Sequence[int] = (0, 1, 2),
    rtol: float = 0.02,
) -> float:
    """Entrained-air fraction for which the Section 5.2.4 EKF on the rig returns ``target_pa``.

    Bisection on log(air_fraction): more air, a softer rig, less motion at 10 Hz and a lower
    estimate.  The liquid (oil and solid tubing) modulus ``rig.bulk_modulus`` is held.

    Raises
    ------
    ParameterError
        When the target is not bracketed.
    """
    rig = RigParams() if rig is None else rig
    lo, hi = math.log(bracket[0]), math.log(bracket[1])

    def f(z: float) -> float:
        return bulk_modulus_experiment(rig.replace(air_fraction=math.exp(z)), params, seeds) - target_pa

    f_lo, f_hi = f(lo), f(hi)
    if f_lo * f_hi > 0:
        raise ParameterError(f"fit_air_fraction: target {target_pa:g} Pa not bracketed by {bracket}")
    while hi - lo > rtol:
        mid = 0.5 * (lo + hi)
        f_mid = f(mid)
        if f_mid * f_lo > 0:
            lo, f_lo = mid, f_mid
        else:
            hi = mid
    return float(math.exp(0.5 * (lo + hi)))


def fit_aux_bulk_modulus(
    rig: RigParams | None = None,
    params: EHAParams | None = None,
    candidates: Sequence[float] = (5e7, 1e8, 1.5e8, 2e8, 3e8, 5e8),
) -> tuple[float, list[tuple[float, float]]]:
    """Friction-circuit modulus that minimises the largest relative Table 5-8 error.

    A grid search (each point runs the nine chirps, about 30 s); returns the best value and
    the (modulus, max ``|relative error|``) pairs.
    """
    rig = RigParams() if rig is None else rig
    scores = []
    for b in candidates:
        rows = table_5_8_residuals(rig.replace(aux_bulk_modulus=float(b)), params)
        scores.append((float(b), max(abs(r["rel_error"]) for r in rows)))
    best = min(scores, key=lambda t: t[1])[0]
    return best, scores


def markdown_table_5_8(rig: RigParams | None = None, params: EHAParams | None = None) -> str:
    """Table 5-8 on the rig as Markdown (:func:`table_5_8_residuals`)."""
    lines = [
        "#### Table 5-8 on the rig (chirp 0.1-60 Hz at the Table 5-7 point, ETFE, seed 0)",
        "",
        "| condition | bandwidth rig [Hz] | Table 5-8 [Hz] | rel. error | travel [m] | end stop |",
        "|---|---:|---:|---:|---:|:---:|",
    ]
    for r in table_5_8_residuals(rig, params):
        lines.append(
            f"| {r['condition']} | {r['bandwidth_hz']:.1f} | {r['table_hz']:g} | {100 * r['rel_error']:+.0f} % | "
            f"{r['travel_m']:.3f} | {'yes' if r['end_stop'] else 'no'} |"
        )
    return "\n".join(lines) + "\n"


def figure_table_5_8(path: str, rig: RigParams | None = None, params: EHAParams | None = None) -> str:
    """Bar chart of the Table 5-8 bandwidths, rig vs thesis, with the relative error (PNG)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    rows = table_5_8_residuals(rig, params)
    n = np.array([r["condition"] for r in rows])
    fig, ax = plt.subplots(2, 1, figsize=(6.5, 5.5), constrained_layout=True, height_ratios=[2, 1], sharex=True)
    ax[0].bar(n - 0.2, [r["table_hz"] for r in rows], 0.4, label="Table 5-8")
    ax[0].bar(n + 0.2, [r["bandwidth_hz"] for r in rows], 0.4, label="rig (ETFE of the simulated chirp)")
    ax[0].set_ylabel("bandwidth [Hz]")
    ax[0].legend(fontsize=8, loc="upper left")
    ax[0].grid(alpha=0.3, axis="y")
    ax[1].axhspan(-25, 25, color="C2", alpha=0.12, lw=0)
    ax[1].axhline(0.0, color="0.4", lw=0.8)
    ax[1].plot(n, [100 * r["rel_error"] for r in rows], "o", color="C1")
    ax[1].set_xticks(n)
    ax[1].set_xlim(0.4, 9.6)
    ax[1].set_xlabel("condition (Table 4-3)")
    ax[1].set_ylabel("rel. error [%] (band 25 %)")
    ax[1].grid(alpha=0.3)
    save_figure(fig, path, dpi=110)
    plt.close(fig)
    return path
