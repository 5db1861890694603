"""Fitted loss coefficients outside their physical range are never changed silently.

* ``evaluation.identified.plant_identified_params``: a negative leakage Lt or QL0 fitted on
  the plant is set to 0 with an :class:`IdentifiabilityWarning` naming the level and value.
* ``calibration.static.fit_pump_leakage``: a negative least-squares conductance is replaced by
  the non-negative least-squares optimum (checked against ``scipy.optimize.lsq_linear`` with
  bounds, an independent solver), with a warning; a feasible fit is unchanged.
"""

from __future__ import annotations

import warnings

import numpy as np
import pandas as pd
import pytest
from scipy.optimize import lsq_linear

from ehafdd.calibration import static as cal
from ehafdd.errors import IdentifiabilityWarning
from ehafdd.evaluation import identified
from ehafdd.identify.static import FrictionFit, LeakageFit
from ehafdd.plant.rig import RigParams
from ehafdd.reference import TABLE_5_2


def test_negative_plant_leakage_fit_warns_naming_level_and_value(monkeypatch, params):
    fits = {"normal": (5e-12, 2e-6), "minor": (3e-11, -4.5e-7), "major": (-1e-12, 1.3e-5)}
    volts = {lvl.valve_volts: name for name, lvl in params.leakage.items()}

    def fake_points(leak_volts, friction_volts, speeds_rad_s=None, rig=None):  # noqa: ARG001
        return pd.DataFrame({"omega_cmd": [50.0], "velocity_m_s": [0.01], "delta_p_pa": [1e6], "lv": [leak_volts]})

    def fake_leak(points, actuator, level=""):  # noqa: ARG001
        lt, q0 = fits[level]
        assert volts[float(points["lv"].iloc[0])] == level
        return LeakageFit(lt, q0, 0.0, 0.0, 1.0, points, level)

    def fake_friction(points, actuator, level=""):  # noqa: ARG001
        f = params.friction[level]
        return FrictionFit(f.a1, f.a2, f.a3, np.zeros(3), 1.0, points, level)

    monkeypatch.setattr(identified, "steady_points", fake_points)
    monkeypatch.setattr("ehafdd.identify.fit_leakage", fake_leak)
    monkeypatch.setattr("ehafdd.identify.fit_friction", fake_friction)
    with pytest.warns(IdentifiabilityWarning) as rec:
        p = identified.plant_identified_params(params)
    msgs = [str(w.message) for w in rec if issubclass(w.category, IdentifiabilityWarning)]
    assert len(msgs) == 2
    assert any("'minor'" in m and "QL0" in m and "-4.5e-07" in m for m in msgs)
    assert any("'major'" in m and "Lt" in m and "-1e-12" in m for m in msgs)
    assert p.leakage["minor"].offset == 0.0 and p.leakage["minor"].coefficient == 3e-11
    assert p.leakage["major"].coefficient == 0.0 and p.leakage["major"].offset == 1.3e-5
    assert (p.leakage["normal"].coefficient, p.leakage["normal"].offset) == (5e-12, 2e-6)


def _design(rig: RigParams) -> tuple[np.ndarray, np.ndarray]:
    _, _, lt, q0 = TABLE_5_2[0]
    dp = np.linspace(*cal.LEAKAGE_DP_RANGE_PA, 50)
    sq = dp / (dp * dp + rig.orifice_transition_pa**2) ** 0.25
    return np.column_stack([dp, sq]), lt * dp + q0 - rig.case_drain * dp


def test_pump_leakage_fit_feasible_is_plain_least_squares():
    rig = RigParams()
    X, y = _design(rig)
    (xi, kg), *_ = np.linalg.lstsq(X, y, rcond=None)
    with warnings.catch_warnings():
        warnings.simplefilter("error", IdentifiabilityWarning)
        out = cal.fit_pump_leakage(rig)
    assert (out.pump_crossport_laminar, out.pump_crossport_orifice) == (float(xi), float(kg))


@pytest.mark.parametrize("drain_factor", [30.0, 100.0, 1000.0])
def test_pump_leakage_fit_infeasible_is_the_bounded_optimum(drain_factor):
    rig = RigParams().replace(case_drain=RigParams().case_drain * drain_factor)
    X, y = _design(rig)
    assert np.linalg.lstsq(X, y, rcond=None)[0].min() < 0  # the unconstrained fit is unphysical
    with pytest.warns(IdentifiabilityWarning, match="non-negative fit"):
        out = cal.fit_pump_leakage(rig)
    got = np.array([out.pump_crossport_laminar, out.pump_crossport_orifice])
    scale = np.linalg.norm(X, axis=0)
    ref = lsq_linear(X / scale, y, bounds=(0.0, np.inf), method="bvls", tol=1e-14).x / scale
    assert got.min() >= 0.0
    np.testing.assert_allclose(got, ref, rtol=1e-6, atol=1e-12 * np.abs(ref).max(initial=1e-30))
    # and it is no worse than clamping the unconstrained solution
    clamp = np.maximum(np.linalg.lstsq(X, y, rcond=None)[0], 0.0)
    assert np.linalg.norm(X @ got - y) <= np.linalg.norm(X @ clamp - y) * (1 + 1e-12)


def test_joint_parametrisation_round_trips_the_rig():
    """The one parametrisation of the joint valve/seal fits maps the rig to itself."""
    rig = RigParams()
    back = cal._joint_rig(rig, cal._joint_start(rig, min_peak_n=1.0))
    for name in ("leak_valve_gain", "leak_valve_width_volts", "friction_valve_area", "friction_valve_laminar",
                 "stribeck_velocity", "seal_static", "seal_coulomb", "leak_valve_crack_volts"):  # fmt: skip
        assert getattr(back, name) == pytest.approx(getattr(rig, name), rel=1e-14), name
