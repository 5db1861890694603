"""The position channel's limit is the actuator's stroke where it is known, V0 / A otherwise.

Independent values: the calibrated rig's stated stroke (1.35 m, end stops at +-0.675 m), the
Table 6-1 geometry V0 / A = 1.08e-3 / 1.52e-3 m, and the end-stop penetration of the rig's
contact spring at the relief pressure (force balance A P_relief / k), which the 1 % sensor
band must cover so that a simulated run at an end stop is never refused.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from ehafdd.channels import POSITION_MARGIN, ChannelLimits, check_channels, stroke_limit
from ehafdd.errors import DataError
from ehafdd.params import default_params
from ehafdd.plant.rig import RigParams

V0_A = 1.08e-3 / 1.52e-3


def _with(p, **actuator):
    return dataclasses.replace(p, actuator=dataclasses.replace(p.actuator, **actuator)) if actuator else p


def test_default_limit_is_the_calibrated_rig_stroke():
    assert RigParams().stroke == 1.35
    assert stroke_limit() == pytest.approx(0.675 * 1.01, rel=1e-12)
    assert ChannelLimits().stroke() == stroke_limit(default_params())
    assert stroke_limit() < V0_A


def test_end_stop_contact_stays_inside_the_sensor_band():
    r, a = RigParams(), default_params().actuator
    penetration = r.relief_pressure * a.piston_area / r.end_stop_stiffness  # static force balance
    assert penetration < 0.1 * POSITION_MARGIN * r.stroke / 2


@pytest.mark.parametrize(
    ("rig", "actuator", "expected"),
    [
        ({"stroke": 1.0}, {}, 0.5 * 1.0 * 1.01),  # stated in the parameter file
        ({"stroke": 0.0}, {}, V0_A),  # no end stops: only the chamber-volume bound
        ({"stroke": 5.0}, {}, V0_A),  # a stated stroke beyond V0 / A is capped
        ({}, {"chamber_volume": 2.16e-3}, 2 * V0_A),  # another geometry, stroke unknown
        ({"stroke": 1.2}, {"chamber_volume": 2.16e-3}, 0.6 * 1.01),
    ],
)
def test_limit_follows_the_parameter_file(rig, actuator, expected):
    p = dataclasses.replace(_with(default_params(), **actuator), rig=rig)
    assert stroke_limit(p) == pytest.approx(expected, rel=1e-12)


@settings(max_examples=40, deadline=None)
@given(frac=st.floats(0.0, 0.999), sign=st.sampled_from([-1.0, 1.0]), lo=st.floats(-0.999, 0.0))
def test_positions_inside_the_stroke_pass_and_beyond_it_are_refused(frac, sign, lo):
    lim = stroke_limit()
    # any reading inside the stroke, and a glitch across the whole stroke, passes
    check_channels({"position_m": np.array([0.0, sign * frac * lim, lo * lim, -sign * frac * lim])})
    with pytest.raises(DataError, match="stroke limit"):
        check_channels({"position_m": np.array([0.0, sign * lim * (1 + 1e-6 + frac)])})


@pytest.mark.parametrize("kind", ["glitch", "step"])
def test_reader_accepts_a_full_stroke_glitch_or_step(tmp_path, kind):
    """A glitch from one end to the other, or a 0.8 m step (a sensor offset fault), is a possible
    reading: it reaches the diagnosis (a separate jump or span check used to refuse both)."""
    from ehafdd.io import read_log

    n = 500
    t = np.arange(n) * 1e-4
    x = np.full(n, 0.01)
    if kind == "glitch":
        x[100], x[101] = -0.67, 0.67  # within the stroke, a 1.34 m jump
    else:
        x = np.where(np.arange(n) < 30, -0.4, 0.4)
    p = tmp_path / "g.csv"
    p.write_text(
        "t,omega_cmd,position_m,delta_p_pa\n"
        + "".join(f"{a:.17g},50.0,{b:.17g},1e5\n" for a, b in zip(t, x, strict=True))
    )
    df = read_log(p)
    np.testing.assert_array_equal(df["position_m"].to_numpy(), x)
