"""Every number of the thesis that the code uses, each with its table, section or equation.

One module for all of them, at the bottom of the layers (it imports nothing from ehafdd), so
that a value typed from the thesis exists once: the rig calibration, the identification
tables, the Chapter 6 report and the tests read it from here [1]_.  The filter-bank parameters
themselves (Tables 6-1..6-4 and the Section 6.1 settings) are a parameter file,
``data/thesis.toml`` (:func:`ehafdd.params.default_params`); the Chapter 6 confusion matrices
and RMSE tables are data, ``report_assets/thesis_chapter6.json``, loaded by
:func:`chapter6`.

All values are the thesis text, in SI units unless the name says otherwise; none is rounded
further.  Values the thesis withholds (Table 6-20's velocities and leakage percentages) are
not here.

References
----------
.. [1] The source thesis, "Electro-hydrostatic Actuator Fault Detection and Diagnosis":
   Chapter 4 (test rig, Tables 4-1..4-3), Chapter 5 (identification, Tables 5-2..5-15,
   eqs. 5-10, 5-20..5-27), Chapter 6 (Tests 1-3, Tables 6-5..6-20, eq. 6-8).

Examples
--------
>>> from ehafdd import reference
>>> reference.BULK_MODULUS_PA
207000000.0
>>> reference.thesis_confusion("test1", "unfiltered", "imm-ekf")[0]
'Table 6-6'
"""

from __future__ import annotations

import functools
import json
from importlib import resources
from typing import Any

import numpy as np
from numpy.typing import NDArray

__all__ = [
    "SPEED_900_RPM_RAD_S",
    "TABLE_4_1",
    "TABLE_4_2",
    "TABLE_5_2",
    "TABLE_5_3",
    "TABLE_5_5",
    "TABLE_5_6",
    "TABLE_5_8",
    "TABLE_5_13",
    "TABLE_5_15",
    "FRICTION_SPEED_RANGE_RAD_S",
    "BULK_MODULUS_PA",
    "BULK_MODULUS_TEST_AMPLITUDE_RAD_S",
    "BULK_MODULUS_TEST_FREQUENCY_HZ",
    "BULK_MODULUS_PROCESS_NOISE_DIAG",
    "BULK_MODULUS_MEASUREMENT_NOISE_VAR",
    "VALIDATION_STEP_RANGE_RAD_S",
    "R_SEGMENT_S",
    "POSITION_NOISE_VAR_M2",
    "R_VELOCITY_UNFILTERED",
    "R_DELTA_P_UNFILTERED",
    "TEST3_PEAK_LEAK_VOLTS",
    "chapter6",
    "thesis_confusion",
    "thesis_rmse",
]

# --------------------------------------------------------------------------- Chapter 4: the rig

#: Pump speed of Tables 4-1 and 4-2: 900 RPM [rad/s].
SPEED_900_RPM_RAD_S = 94.25
#: Table 4-1: leakage valve [V] -> actuator velocity [m/s] at 900 RPM (friction valve 0 V).
TABLE_4_1: tuple[tuple[float, float], ...] = (
    (10, 0.0317), (7, 0.0317), (4, 0.0316), (3, 0.0316), (2.5, 0.0313), (2.2, 0.0261), (2.15, 0.0245),
    (2.1, 0.0228), (2.05, 0.0215), (2, 0.0201), (1.95, 0.0185), (1.9, 0.0163), (1.85, 0.0145), (1.8, 0.0122),
    (1.75, 0.0100), (1.7, 0.0078), (1.65, 0.0011),
)  # fmt: skip
#: Table 4-2: friction valve [V] -> differential pressure [Pa] at 900 RPM (leakage valve 10 V).
TABLE_4_2: tuple[tuple[float, float], ...] = (
    (0, 0.3601e6), (1, 0.3798e6), (1.5, 0.4061e6), (1.9, 0.5417e6), (2.1, 0.6635e6), (2.3, 0.841e6),
    (2.4, 1.0487e6), (2.45, 1.1804e6), (2.5, 1.2525e6), (2.55, 1.4672e6), (2.6, 1.6152e6), (2.65, 1.8511e6),
    (2.7, 2.0938e6),
)  # fmt: skip

# --------------------------------------------------------------------------- Chapter 5: identification

#: Table 5-2: (level, leakage valve [V], Lt [m^3/(s Pa)], QL0 [m^3/s]) of eq. (5-10).
TABLE_5_2: tuple[tuple[str, float, float, float], ...] = (
    ("normal", 10.0, 4.784e-12, 2.413e-6),
    ("minor", 2.0, 2.523e-11, 1.382e-5),
    ("major", 1.75, 6.006e-11, 1.465e-5),
)
#: Table 5-3: (level, friction valve [V], a1 [N s^2/m^2], a2 [N s/m], a3 [N]) of
#: F = a2 v + (a1 v^2 + a3) sgn(v) (eq. 6-2).
TABLE_5_3: tuple[tuple[str, float, float, float, float], ...] = (
    ("normal", 0.0, 6.589e4, 2.144e3, 436.0),
    ("minor", 2.3, 1.162e6, -7.440e3, 500.0),
    ("major", 2.5, 4.462e6, 1.863e4, 551.0),
)
#: Section 5.2.2: pump speeds of the friction experiment, 150 .. 1050 RPM [rad/s].
FRICTION_SPEED_RANGE_RAD_S = (15.58, 109.0)
#: Table 5-5: steady-state gain [m/s/V] per condition (Table 6-4 number).
TABLE_5_5: dict[int, float] = {1: 0.0109, 2: 0.0098, 3: 0.0094, 4: 0.0102, 5: 0.0095, 6: 0.0077, 7: 0.0075,
                               8: 0.0073, 9: 0.0066}  # fmt: skip
#: Table 5-6: piecewise-linear input region [V] per condition.
TABLE_5_6: dict[int, tuple[int, int]] = {1: (1, 9), 2: (3, 9), 3: (4, 9), 4: (1, 5), 5: (1, 4), 6: (3, 8), 7: (3, 7),
                                         8: (4, 9), 9: (4, 8)}  # fmt: skip
#: Table 5-8: bandwidth [Hz] per condition.
TABLE_5_8: dict[int, int] = {1: 19, 2: 25, 3: 30, 4: 28, 5: 31, 6: 29, 7: 30, 8: 32, 9: 40}
#: Table 5-13: velocity RMSE [m/s] of the physical model per condition (row 8 as printed).
TABLE_5_13: dict[int, float] = {1: 0.0015, 2: 0.0011, 3: 0.0012, 4: 0.0023, 5: 0.0024, 6: 0.0013, 7: 0.0022,
                                8: 7.7194e-4, 9: 9.18e-4}  # fmt: skip
#: Table 5-15: velocity RMSE [m/s] of the parametric (OE) models per condition.
TABLE_5_15: dict[int, float] = {1: 0.0023, 2: 0.0021, 3: 0.0025, 4: 0.0016, 5: 0.0014, 6: 0.0011, 7: 0.0013,
                                8: 0.0016, 9: 0.0012}  # fmt: skip
#: Section 5.2.4: effective bulk modulus estimated on the rig with the eq. (5-20) EKF [Pa].
BULK_MODULUS_PA = 2.07e8
#: Section 5.2.4 test input: a 124.6 rad/s (1200 RPM), 10 Hz sine.
BULK_MODULUS_TEST_AMPLITUDE_RAD_S = 124.6
BULK_MODULUS_TEST_FREQUENCY_HZ = 10.0
#: Q of eq. (5-26) (Section 5.2.4 EKF).
BULK_MODULUS_PROCESS_NOISE_DIAG = (1e-12, 1e-8, 1e-6, 1e-12)
#: R of eq. (5-27) [m^2].
BULK_MODULUS_MEASUREMENT_NOISE_VAR = 1e-12
#: Section 5.4.1 validation input: random ``|step|`` range [rad/s].
VALIDATION_STEP_RANGE_RAD_S = (77.88, 124.6)

# --------------------------------------------------------------------------- Chapter 6: Tests 1-3

#: Segment of eq. (6-8): 1.1 s .. 1.9 s of Test 1 (Figure 6-3).
R_SEGMENT_S = (1.1, 1.9)
#: Section 6.1: position entry of every R, the encoder rule (1 um)^2 [m^2].
POSITION_NOISE_VAR_M2 = 1e-12
#: Section 6.1, eq. (6-8) on unfiltered data: R_vel [m^2/s^2] and R_dP [Pa^2].
R_VELOCITY_UNFILTERED = 7.0198e-5
R_DELTA_P_UNFILTERED = 2.7254e9
#: Section 6.3 (Figures 6-45, 6-47, 6-49): leakage valve level [V] at which each leakage mode
#: peaks: Normal at 10 V, Minor Leakage at 2 V, Major Leakage at 1.75 V (Table 4-3 voltages).
TEST3_PEAK_LEAK_VOLTS: dict[str, float] = {"Normal": 10.0, "Minor Leakage": 2.0, "Major Leakage": 1.75}


@functools.lru_cache(maxsize=1)
def _chapter6_text() -> str:
    return resources.files("ehafdd").joinpath("report_assets/thesis_chapter6.json").read_text("utf-8")


def chapter6() -> dict[str, Any]:
    """The Chapter 6 reference numbers of the thesis, a fresh copy on each call.

    Returns
    -------
    dict
        ``conditions`` (Table 6-4 names), ``confusion`` (``{test: {measurement: {strategy:
        {"table", "matrix"}}}}``, fractions, rows = model, columns = true condition),
        ``rmse_columns``, ``rmse`` (Tables 6-9, 6-13), ``measurement_noise`` (Section 6.1,
        eq. 6-8) and ``test3`` (Table 6-20 leakage valve levels).

    References
    ----------
    Tables 6-6..6-19 (confusion), 6-9 and 6-13 (RMSE), Section 6.1 (R), Table 6-20.
    """
    return json.loads(_chapter6_text())


def thesis_confusion(test: str, measurement: str, strategy: str) -> tuple[str, NDArray[np.float64]] | None:
    """The thesis confusion matrix of one test, measurement kind and strategy.

    Parameters
    ----------
    test : {'test1', 'test2'}
        Chapter 6 test.
    measurement : {'unfiltered', 'filtered'}
        Measurement kind.
    strategy : str
        Strategy name (``imm-ekf``, ``imm-svsf-fbl``, ``imm-svsf-vbl``).

    Returns
    -------
    (str, ndarray of shape (9, 9)) or None
        Table name and matrix (rows = model, columns = true condition), or None if the thesis
        prints none.

    References
    ----------
    Tables 6-6..6-8, 6-10..6-12 (Test 1), 6-14..6-19 (Test 2; printed transposed, stored in
    the stated convention).
    """
    e = chapter6()["confusion"].get(test, {}).get(measurement, {}).get(strategy)
    if e is None:
        return None
    return e["table"], np.asarray(e["matrix"], dtype=float)


def thesis_rmse(test: str, measurement: str, strategy: str) -> tuple[str, dict[str, float]] | None:
    """The thesis RMSE per state of one test, measurement kind and strategy.

    Parameters
    ----------
    test : {'test1', 'test2'}
        Chapter 6 test.
    measurement : {'unfiltered', 'filtered'}
        Measurement kind.
    strategy : str
        Strategy name.

    Returns
    -------
    (str, dict) or None
        Table name and ``{state: RMSE}`` (``position_m``, ``velocity_m_s``,
        ``acceleration_m_s2``, ``pressure_pa``), or None if the thesis prints none.

    References
    ----------
    Tables 6-9 (unfiltered) and 6-13 (filtered), Test 1 only.
    """
    ref = chapter6()
    e = ref["rmse"].get(test, {}).get(measurement)
    if e is None or strategy not in e["values"]:
        return None
    return e["table"], dict(zip(ref["rmse_columns"], e["values"][strategy], strict=True))
