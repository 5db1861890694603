"""``ehafdd identify ...`` end to end on the lumped plant."""

from __future__ import annotations

import json

import pytest

from ehafdd.cli import main
from ehafdd.params import load_params


def _json(capsys, argv):
    assert main(argv) == 0
    return json.loads(capsys.readouterr().out)


def test_leakage_write_produces_loadable_params(tmp_path, capsys, params):
    out = tmp_path / "p.toml"
    res = _json(capsys, ["identify", "leakage", "--simulate", "--plant", "lumped", "--json", "--write", str(out)])
    assert set(res["levels"]) == {"normal", "minor", "major"}
    p = load_params(out)
    for name, lv in params.leakage.items():
        assert p.leakage[name].coefficient == pytest.approx(lv.coefficient, rel=0.02)
        assert p.leakage[name].offset == pytest.approx(lv.offset, rel=0.02)
    # conditions refer to the re-identified levels; friction untouched
    assert p.condition(3).leakage.coefficient == p.leakage["major"].coefficient
    assert p.friction["major"].a1 == params.friction["major"].a1


def test_friction_then_leakage_chain(tmp_path, capsys):
    out = tmp_path / "p.toml"
    assert main(["identify", "friction", "--simulate", "--plant", "lumped", "--write", str(out)]) == 0
    capsys.readouterr()
    assert (
        main(
            [
                "identify",
                "bulk-modulus",
                "--simulate",
                "--plant",
                "lumped",
                "--params",
                str(out),
                "--write",
                str(out),
                "--json",
            ]
        )
        == 0
    )
    res = json.loads(capsys.readouterr().out)
    p = load_params(out)
    assert p.actuator.bulk_modulus == pytest.approx(res["bulk_modulus_pa"])
    assert p.actuator.bulk_modulus == pytest.approx(2.07e8, rel=0.05)


def test_dead_zone_and_steady_gain_keys(capsys):
    dz = _json(
        capsys,
        ["identify", "dead-zone", "--condition", "1", "--simulate", "--plant", "lumped", "--runs", "2", "--json"],
    )
    assert {"dead_zone_v", "dead_zone_std_v"} <= set(dz)
    sg = _json(capsys, ["identify", "steady-gain", "--condition", "1", "--simulate", "--plant", "lumped", "--json"])
    assert {"gain_m_s_per_v", "offset_v"} <= set(sg)
    assert sg["gain_m_s_per_v"] == pytest.approx(0.0113, rel=0.03)


def test_prbs_json_and_plot(tmp_path, capsys):
    png = tmp_path / "prbs.png"
    res = _json(capsys, ["identify", "prbs", "--condition", "9", "--validation", "--json", "--plot", str(png)])
    assert res["clock_hz"] == 40.0 and res["length_bits"] == 1023
    assert png.stat().st_size > 1000


def test_logged_data_roundtrip(tmp_path, capsys, params):
    """A log file gives the same fit as the in-memory run (works on real logs too)."""
    from ehafdd.identify.experiments import leakage_scenarios, run_scenarios

    scs = leakage_scenarios(params, params.leakage["minor"].valve_volts, segment_s=2.5)
    run = run_scenarios(scs, params, "lumped", seed=2)[0]
    path = tmp_path / "minor.parquet"
    run.to_parquet(path, index=False)
    # read_log keeps the canonical columns only: level and protocol timing come from the command line
    res = _json(capsys, ["identify", "leakage", str(path), "--level", "minor", "--segment-s", "2.5", "--json"])
    assert list(res["levels"]) == ["minor"]
    assert res["levels"]["minor"]["coefficient_m3_per_s_pa"] == pytest.approx(2.52e-11, rel=0.02)


def test_user_errors_exit_2(capsys):
    assert main(["identify", "steady-gain", "--condition", "1"]) == 2
    assert "no data" in capsys.readouterr().err
    assert main(["identify", "dead-zone", "--condition", "12", "--simulate", "--plant", "lumped"]) == 2
    assert "condition" in capsys.readouterr().err


def test_tables_on_lumped_plant(tmp_path, capsys, params):
    assert (
        main(
            [
                "identify",
                "tables",
                "--simulate",
                "--plant",
                "lumped",
                "--conditions",
                "1",
                "--csv-dir",
                str(tmp_path),
                "--json",
            ]
        )
        == 0
    )
    res = json.loads(capsys.readouterr().out)
    assert {p.name for p in tmp_path.iterdir()} == {
        "leakage.csv",
        "friction.csv",
        "bulk_modulus.csv",
        "per_condition.csv",
    }
    for row in res["leakage"]:
        assert row["Lt_m3_per_s_pa"] == pytest.approx(params.leakage[row["level"]].coefficient, rel=0.02)
    for row in res["bulk_modulus"]:
        assert row["bulk_modulus_pa"] == pytest.approx(params.actuator.bulk_modulus, rel=0.05)
    (cond,) = res["per_condition"]
    a = params.actuator
    assert cond["gain_m_s_per_v"] == pytest.approx(a.pump_displacement * 31.4159 / a.piston_area, rel=0.03)
    # the lumped plant is the physical model: its Table 5-13 RMSE is sensor noise only
    assert cond["physical_rmse_m_s"] < 1e-3
    assert cond["oe_stable"]
