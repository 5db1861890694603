"""Chapter 5 identification and calibration procedures.

Every procedure takes run data (a :class:`pandas.DataFrame` with the canonical columns
``t, omega_cmd, position_m, delta_p_pa`` and optionally ``velocity_m_s``), so it works the
same on simulated runs and real logs.  See ``docs/identification.md``.

Modules
-------
runs
    Canonical columns, lumped-plant runs, steady windows, volts <-> rad/s.
static
    Leakage (eq. 5-10) and friction (eq. 5-13) fits, dead-zone, steady-state gain.
bulk_modulus
    Augmented-state EKF for beta (eqs. 5-20..5-27) with the observability check.
frequency
    ETFE, bandwidth (Table 5-8), linearity tests (5.3.2.4).
parametric
    Hankel SVD / ARX order tests, PRBS design, outlier removal, OE models, validation RMSE.
procedures
    Every procedure as one function (``identify_leakage``, ``identify_friction``, ...,
    :data:`PROCEDURES`) returning an :class:`IdentificationResult` whose ``apply(params)``
    puts the fitted values into a parameter set, and :func:`save_params` (atomic).
experiments
    The experiment designs and :func:`run_scenarios` (rig or lumped plant, the user's actuator).
chapter5
    All procedures next to the thesis tables.
"""

from __future__ import annotations

from .bulk_modulus import BulkModulusResult, estimate_bulk_modulus
from .frequency import FrequencyResponse, LinearityResult, bandwidth_hz, etfe, frequency_response, linearity
from .parametric import (
    OEModel,
    PrbsDesign,
    fit_arx,
    fit_oe,
    hankel_singular_values,
    order_test,
    physical_model_rmse,
    prbs_design,
    preprocess,
    remove_outliers,
)
from .procedures import (
    PROCEDURES,
    IdentificationResult,
    group_runs_by_level,
    identify,
    identify_bulk_modulus,
    identify_dead_zone,
    identify_frequency_response,
    identify_friction,
    identify_leakage,
    identify_linearity,
    identify_oe,
    identify_order,
    identify_prbs,
    identify_steady_gain,
    save_figure,
    save_params,
)
from .runs import GAIN_SETTLE_S, RAD_S_PER_VOLT, STATIC_SETTLE_S, lumped_run, steady_windows
from .static import (
    DeadZoneResult,
    FrictionFit,
    LeakageFit,
    OrificeLeakageFit,
    SteadyGainResult,
    dead_zone,
    fit_friction,
    fit_leakage,
    fit_orifice_leakage,
    steady_gain,
)

__all__ = [
    "PROCEDURES",
    "IdentificationResult",
    "group_runs_by_level",
    "identify",
    "identify_bulk_modulus",
    "identify_dead_zone",
    "identify_friction",
    "identify_frequency_response",
    "identify_leakage",
    "identify_linearity",
    "identify_oe",
    "identify_order",
    "identify_prbs",
    "identify_steady_gain",
    "save_figure",
    "save_params",
    "GAIN_SETTLE_S",
    "STATIC_SETTLE_S",
    "BulkModulusResult",
    "estimate_bulk_modulus",
    "FrequencyResponse",
    "LinearityResult",
    "bandwidth_hz",
    "etfe",
    "frequency_response",
    "linearity",
    "OEModel",
    "PrbsDesign",
    "fit_arx",
    "fit_oe",
    "hankel_singular_values",
    "order_test",
    "physical_model_rmse",
    "prbs_design",
    "preprocess",
    "remove_outliers",
    "RAD_S_PER_VOLT",
    "lumped_run",
    "steady_windows",
    "DeadZoneResult",
    "FrictionFit",
    "LeakageFit",
    "SteadyGainResult",
    "dead_zone",
    "fit_friction",
    "fit_leakage",
    "fit_orifice_leakage",
    "OrificeLeakageFit",
    "steady_gain",
]
