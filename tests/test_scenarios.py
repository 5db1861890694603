"""Scenario files: built-in thesis tests, input kinds, valve schedules and validation errors."""

from __future__ import annotations

import numpy as np
import pytest

from ehafdd.errors import ScenarioError
from ehafdd.scenarios import builtin_scenarios, load_scenario, scenario_from_dict


def test_builtin_names():
    names = builtin_scenarios()
    assert names == ["test1"] + [f"test2-{i}" for i in range(1, 10)] + ["test3"]


def test_test1_is_table_6_5():
    sc = load_scenario("test1")
    assert sc.duration_s == 9.0 and sc.n_samples == 90000
    w = sc.omega_cmd()
    cond = sc.condition_labels()
    leak, fric = sc.valve_volts()
    # Table 4-3 valve settings of conditions 1..9
    table_4_3 = [(10, 0), (2, 0), (1.75, 0), (10, 2.3), (10, 2.5), (2, 2.3), (2, 2.5), (1.75, 2.3), (1.75, 2.5)]
    for k in range(9):
        sl = slice(k * 10000, (k + 1) * 10000)
        assert np.all(cond[sl] == k + 1)
        assert np.all(w[sl] == (106.81 if k % 2 == 0 else -106.81))  # reverses every second
        assert np.all(leak[sl] == table_4_3[k][0]) and np.all(fric[sl] == table_4_3[k][1])


@pytest.mark.parametrize("n", range(1, 10))
def test_test2_random_amplitude_single_condition(n):
    sc = load_scenario(f"test2-{n}")
    assert sc.duration_s == 10.0
    assert np.all(sc.condition_labels() == n)
    w = sc.omega_cmd()
    steps = w.reshape(10, 10000)
    assert np.all(steps == steps[:, :1])  # constant within each second
    amp = steps[:, 0]
    assert np.all((np.abs(amp) >= 77.88) & (np.abs(amp) <= 124.6))
    assert np.all(np.sign(amp) == np.array([1, -1] * 5))
    assert len(set(np.abs(amp).round(6))) == 10  # random amplitudes
    # the same input in all nine conditions; the 6th and 7th seconds are the smallest steps
    assert np.array_equal(w, load_scenario("test2-1").omega_cmd())
    assert set(np.argsort(np.abs(amp))[:2]) == {5, 6}


def test_test3_is_table_6_20_with_errata_a18():
    sc = load_scenario("test3")
    assert sc.duration_s == 26.0
    levels = [10, 2.2, 2.15, 2.1, 2.05, 2, 1.95, 1.9, 1.85, 1.8, 1.75, 1.7, 1.65]
    leak, fric = sc.valve_volts()
    cond = sc.condition_labels()
    w = sc.omega_cmd()
    for i, lv in enumerate(levels):
        sl = slice(i * 20000, (i + 1) * 20000)
        assert np.all(leak[sl] == lv) and np.all(fric[sl] == 0.0)
        assert np.all(w[sl][:10000] == 109.9) and np.all(w[sl][10000:] == -109.9)
    at = {lv: int(cond[i * 20000]) for i, lv in enumerate(levels)}
    assert at[10] == 1 and at[2] == 2 and at[1.75] == 3  # Table 4-3, not the 1.8 V row label
    assert at[1.8] == 0 and at[2.2] == 0


def _sc(**over):
    data = {
        "input": {"kind": "steps", "amplitude_rad_s": 50.0, "period_s": 0.2},
        "segment": [{"duration_s": 0.1, "condition": 1}, {"duration_s": 0.1, "leak_volts": 1.8, "ramp": True}],
    }
    data.update(over)
    return scenario_from_dict(data)


def test_ramp_is_linear_from_previous_segment():
    sc = _sc()
    leak, fric = sc.valve_volts()
    assert np.all(leak[:1000] == 10.0)
    np.testing.assert_allclose(leak[1000:], 10.0 + (1.8 - 10.0) * np.arange(1, 1001) / 1000)
    assert leak[-1] == pytest.approx(1.8)
    assert np.all(fric == 0.0)
    assert np.all(sc.condition_labels()[1000:-1] == 0)


def test_input_kinds():
    t = np.arange(2000) / 1e4
    sine = _sc(input={"kind": "sine", "amplitude_rad_s": 30.0, "frequency_hz": 5.0, "offset_rad_s": 10.0})
    np.testing.assert_allclose(sine.omega_cmd(), 10 + 30 * np.sin(2 * np.pi * 5 * t))
    chirp = _sc(input={"kind": "chirp", "amplitude_rad_s": 1.0, "frequency_hz": 1.0, "f1_hz": 50.0})
    c = chirp.omega_cmd()
    zc_early = np.sum(np.diff(np.sign(c[:500])) != 0)
    zc_late = np.sum(np.diff(np.sign(c[-500:])) != 0)
    assert zc_late > 3 * max(zc_early, 1)
    prbs = _sc(input={"kind": "prbs", "amplitude_rad_s": 20.0, "bit_period_s": 0.001, "order": 5, "seed": 3})
    p = prbs.omega_cmd()
    assert set(np.unique(p)) == {-20.0, 20.0}
    bits = p[::10][:31] > 0
    assert bits.sum() == 16  # maximum-length sequence of order 5: 16 ones, 15 zeros
    assert np.array_equal(p[::10][:31], p[::10][31:62])  # period 2^5 - 1


def test_file_input(tmp_path):
    csv = tmp_path / "cmd.csv"
    csv.write_text("t,omega_cmd\n0,0\n1,100\n")
    f = tmp_path / "s.toml"
    f.write_text('[input]\nkind = "file"\npath = "cmd.csv"\n[[segment]]\nduration_s = 0.5\ncondition = 2\n')
    sc = load_scenario(str(f))
    np.testing.assert_allclose(sc.omega_cmd()[:5000:1000], [0, 10, 20, 30, 40])
    assert sc.name == "s"
    f.write_text('[input]\nkind = "file"\npath = "cmd.csv"\n[[segment]]\nduration_s = 2.0\n')
    with pytest.raises(ScenarioError, match="input.path"):
        load_scenario(str(f))


@pytest.mark.parametrize(
    ("toml", "key"),
    [
        ('[input]\nkind = "steps"\namplitude_rad_s = 1\nperiod_s = 1\n', "segment"),
        ('[input]\nkind = "step"\n[[segment]]\nduration_s = 1\n', "input.kind"),
        ('[input]\nkind = "steps"\nperiod_s = 1\n[[segment]]\nduration_s = 1\n', "input.amplitude_rad_s"),
        ('[input]\nkind = "steps"\namplitude_rad_s = 1\nperiod_s = -1\n[[segment]]\nduration_s = 1\n', "input.period_s"),
        ('[input]\nkind = "steps"\namplitude_rad_s = 1\nperiod_s = 1\nfoo = 2\n[[segment]]\nduration_s = 1\n', "input.foo"),
        ('[input]\nkind = "sine"\namplitude_rad_s = 1\nfrequency_hz = 1\n[[segment]]\ncondition = 1\n', "segment[0].duration_s"),
        ('[input]\nkind = "sine"\namplitude_rad_s = 1\nfrequency_hz = 1\n[[segment]]\nduration_s = 1\ncondition = 12\n', "segment[0].condition"),
        ('[input]\nkind = "sine"\namplitude_rad_s = 1\nfrequency_hz = 1\n[[segment]]\nduration_s = 1\ncondition = 1\nleak_volts = 2\n', "segment[0].condition"),
        ('[input]\nkind = "sine"\namplitude_rad_s = 1\nfrequency_hz = 1\n[[segment]]\nduration_s = 1\nleak_volts = 12\n', "segment[0].leak_volts"),
        ('[input]\nkind = "sine"\namplitude_rad_s = 1\nfrequency_hz = 1\n[[segment]]\nduration_s = 1\nramp = true\n', "segment[0].ramp"),
        ('[input]\nkind = "sine"\namplitude_rad_s = 1\nfrequency_hz = 1\n[[segment]]\nduration_s = 1\n[[segment]]\nduration_s = "x"\n', "segment[1].duration_s"),
        ('[input]\nkind = "random-steps"\nmin_rad_s = 90\nmax_rad_s = 80\nperiod_s = 2\nseed = 1\n[[segment]]\nduration_s = 1\n', "input.max_rad_s"),
        ('[input]\nkind = "sine"\namplitude_rad_s = 1\nfrequency_hz = 1\n[[segment]]\nduration_s = 1\n[rig]\nmass = -3\n', "rig.mass"),
        ('[inputs]\nkind = "sine"\n', "inputs"),
        ("[input\n", "invalid TOML"),
    ],
)  # fmt: skip
def test_validation_errors_are_one_line_and_name_the_key(tmp_path, toml, key):
    f = tmp_path / "bad.toml"
    f.write_text(toml)
    with pytest.raises(ScenarioError) as exc:
        load_scenario(str(f))
    msg = str(exc.value)
    assert "\n" not in msg and key in msg and "bad.toml" in msg, msg


def test_unknown_name():
    with pytest.raises(ScenarioError, match="not a built-in name"):
        load_scenario("test4")
