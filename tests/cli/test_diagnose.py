"""``ehafdd diagnose``: output table, JSON summary and errors."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest

from ehafdd.cli import main
from ehafdd.defaults import PRODUCT
from ehafdd.model import simulate_lumped
from ehafdd.params import default_params


@pytest.fixture(scope="module")
def run_df():
    """0.4 s lumped run (eq. 6-4) through conditions 1..4 (0.1 s each), +-106.81 rad/s."""
    p = default_params()
    n = 4000
    t = np.arange(n) * 1e-4
    omega = np.where(np.floor(t / 0.2 + 1e-9) % 2 == 0, 106.81, -106.81)
    cond = np.floor(t / 0.1 + 1e-9).astype(int) + 1
    x = simulate_lumped(omega, p.mode_array()[cond - 1], p.actuator)
    rng = np.random.default_rng(3)
    return pd.DataFrame({"t": t, "omega_cmd": omega, "position_m": np.round(x[:, 0] / 1e-6) * 1e-6,
                         "delta_p_pa": x[:, 3] + rng.normal(0, 5.2e4, n), "condition": cond})  # fmt: skip


def _confirmed_argmax(p, confirm, lag=0):
    """Reference of the product rule written out: the argmax must hold confirm + 1 samples to replace the decision;
    with a fixed lag the change is dated back to where its candidate began, by at most ``lag`` samples."""
    out = np.empty(p.shape[0], dtype=np.int64)
    d, cand, run = -1, -1, 0
    for k, c in enumerate(np.argmax(p, axis=1)):
        if d < 0 or c == d:
            d = c if d < 0 else d
            cand, run = -1, 0
        else:
            run = run + 1 if c == cand else 1
            cand = c
            if run > confirm:
                out[k - min(run - 1, lag) : k] = c
                d, cand, run = c, -1, 0
        out[k] = d
    return out


@pytest.mark.parametrize("fmt", ["parquet", "csv"])
def test_diagnose_json_and_output(run_df, tmp_path, capsys, fmt):
    src = tmp_path / f"run.{fmt}"
    run_df.to_parquet(src) if fmt == "parquet" else run_df.to_csv(src, index=False)
    out = tmp_path / "probs.parquet"
    rc = main(["diagnose", str(src), "--strategy", "imm-ekf", "--out", str(out), "--json"])
    assert rc == 0
    summary = json.loads(capsys.readouterr().out)
    # the product configuration with another strategy: filtered, independent bank, R from the log
    assert summary["strategy"] == "imm-ekf" and summary["filtered"] is True and summary["interacting"] is False
    assert summary["config"]["name"] == "custom" and summary["config"]["r_source"] == "data"
    assert summary["n_samples"] == len(run_df)
    table = pd.read_parquet(out)
    assert len(table) == len(run_df)
    smooth = table[[f"mu_smooth_{i}" for i in range(1, 10)]].to_numpy()
    raw = table[[f"mu_{i}" for i in range(1, 10)]].to_numpy()
    np.testing.assert_allclose(raw.sum(axis=1), 1.0, atol=1e-12)
    assert summary["schema"] == "ehafdd.diagnose/2" and summary["status"] == "ok"
    dec = table["decision"].to_numpy()
    last = dec[table["t"].to_numpy() >= table["t"].iloc[-1] - summary["final_window_s"]]
    values, counts = np.unique(last, return_counts=True)  # the most frequent decision of the last 0.5 s
    assert summary["final_mode"] in values[counts == counts.max()]
    assert smooth.shape == raw.shape
    truth = run_df["condition"].to_numpy()
    # decisions: the product rule (argmax confirmed for confirm_s, dated back by lag_s) on the smoothed probabilities
    confirm, lag = round(PRODUCT.rule.confirm_s / 1e-4), round(PRODUCT.rule.lag_s / 1e-4)
    np.testing.assert_array_equal(dec, _confirmed_argmax(smooth, confirm, lag) + 1)
    assert {"leakage_level", "friction_level"} <= set(table.columns)
    assert summary["accuracy"] == pytest.approx(np.mean(dec == truth))
    assert summary["coverage"] == 1.0 and summary["unknown_share"] == 0.0
    conf = summary["confusion"]
    assert len(conf) == 9 and all(len(r) == 9 for r in conf)
    for col in range(9):
        column = [conf[row][col] for row in range(9)]
        if col < 4:
            assert column == pytest.approx(list(smooth[truth == col + 1].mean(axis=0)))
        else:
            assert all(v is None for v in column)  # absent conditions are null
    assert not list(tmp_path.glob(".*.tmp"))


def test_diagnose_svsf_filtered_text_output(run_df, tmp_path, capsys):
    src = tmp_path / "run.parquet"
    run_df.drop(columns="condition").to_parquet(src)
    out = tmp_path / "p.csv"
    rc = main(["diagnose", str(src), "--strategy", "imm-svsf-vbl", "--filtered", "--out", str(out)])
    assert rc == 0
    assert "final mode" in capsys.readouterr().out
    assert {"t", "mu_1", "est_velocity_m_s"} <= set(pd.read_csv(out).columns)


def test_diagnose_errors(run_df, tmp_path, capsys):
    src = tmp_path / "bad.parquet"
    run_df.drop(columns="position_m").to_parquet(src)
    out = tmp_path / "o.parquet"
    assert main(["diagnose", str(src), "--strategy", "imm-ekf", "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert "position_m" in err and "\n" not in err
    assert not out.exists()
    assert main(["diagnose", str(tmp_path / "none.csv"), "--strategy", "imm-ekf", "--out", str(out)]) == 2
    bad = run_df.assign(condition=run_df["condition"] + 10)
    bad.to_parquet(src)
    assert main(["diagnose", str(src), "--strategy", "imm-ekf", "--out", str(out)]) == 2
    assert "condition" in capsys.readouterr().err


def test_diagnose_reads_through_read_log(run_df, tmp_path, capsys):
    """Column mapping, header units and --resample go through ehafdd.io.read_log."""
    rig = pd.DataFrame(
        {
            "time [ms]": run_df["t"] * 1e3,
            "cmd [rpm]": run_df["omega_cmd"] * 60 / (2 * np.pi),
            "x_enc [mm]": run_df["position_m"] * 1e3,
            "dP [bar]": run_df["delta_p_pa"] / 1e5,
            "label": run_df["condition"],
        }
    )
    src = tmp_path / "rig.csv"
    rig.to_csv(src, index=False)
    out_a = tmp_path / "a.parquet"
    rc = main(["diagnose", str(src), "--strategy", "imm-ekf", "--columns", "omega_cmd=cmd,position_m=x_enc,"
               "delta_p_pa=dP,condition=label", "--out", str(out_a), "--json"])  # fmt: skip
    assert rc == 0
    sa = json.loads(capsys.readouterr().out)
    base = tmp_path / "run.parquet"
    run_df.to_parquet(base)
    out_b = tmp_path / "b.parquet"
    assert main(["diagnose", str(base), "--strategy", "imm-ekf", "--out", str(out_b), "--json"]) == 0
    sb = json.loads(capsys.readouterr().out)
    # same run in other units and names: same probabilities (up to the unit round trip)
    a = pd.read_parquet(out_a)[[f"mu_{i}" for i in range(1, 10)]].to_numpy()
    b = pd.read_parquet(out_b)[[f"mu_{i}" for i in range(1, 10)]].to_numpy()
    assert np.abs(a - b).max() < 1e-6
    assert sa["accuracy"] == pytest.approx(sb["accuracy"], abs=1e-3)


@pytest.mark.parametrize(
    ("mutate", "needle"),
    [
        (lambda d: d.assign(delta_p_pa=d["delta_p_pa"] * 100), "delta_p_pa"),  # wrong unit (out of range)
        (lambda d: d.assign(t=d["t"].where(d.index != 50, d["t"][49])), "'t'"),  # duplicated time stamp
        (lambda d: d.assign(position_m=d["position_m"].where(d.index != 7)), "missing='predict'"),  # NaN
        (lambda d: d.iloc[:20], "too short"),
    ],
)
def test_diagnose_bad_input_is_one_line_exit_2(run_df, tmp_path, capsys, mutate, needle):
    src = tmp_path / "bad.csv"
    mutate(run_df).to_csv(src, index=False)
    out = tmp_path / "o.parquet"
    assert main(["diagnose", str(src), "--strategy", "imm-ekf", "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert needle in err and "\n" not in err and "Traceback" not in err
    assert not out.exists()


@pytest.mark.parametrize("strategy", ["imm-ekf", "imm-svsf-vbl"])
def test_diagnose_missing_predict_reports_counts(run_df, tmp_path, capsys, strategy):
    holed = run_df.copy()
    holed.loc[[100, 2000, 2001], "position_m"] = np.nan
    holed.loc[[2000, 3000], "delta_p_pa"] = np.nan
    src = tmp_path / "holes.csv"
    holed.to_csv(src, index=False)
    out = tmp_path / "o.parquet"
    rc = main(["diagnose", str(src), "--strategy", strategy, "--missing", "predict", "--out", str(out), "--json"])
    assert rc == 0
    s = json.loads(capsys.readouterr().out)
    assert s["missing_in_log"] == {"position_m": 3, "delta_p_pa": 2}
    assert s["missing"]["position_m"] == 3 and s["missing"]["delta_p_pa"] == 2
    # sample 2000: x and dP missing; for the SVSF also v (x[2001] is missing) and a (v[1999] is)
    assert s["missing"]["predict_only"] == 1
    mu = pd.read_parquet(out)[[f"mu_{i}" for i in range(1, 10)]].to_numpy()
    assert np.all(np.isfinite(mu))
    np.testing.assert_allclose(mu.sum(axis=1), 1.0, atol=1e-12)
    # text mode names the counts
    assert main(["diagnose", str(src), "--strategy", strategy, "--missing", "predict", "--out", str(out)]) == 0
    assert "masked samples" in capsys.readouterr().out


def test_diagnose_consistency_columns_and_true_mode_nis(run_df, tmp_path, capsys):
    from scipy import stats

    src = tmp_path / "run.parquet"
    run_df.to_parquet(src)
    out = tmp_path / "probs.parquet"
    rc = main(["diagnose", str(src), "--strategy", "imm-svsf-vbl", "--consistency", "--json", "--out", str(out)])
    assert rc == 0
    s = json.loads(capsys.readouterr().out)["true_mode_nis"]
    table = pd.read_parquet(out)
    for name in ("position_m", "velocity_m_s", "acceleration_m_s2", "delta_p_pa"):
        assert (table[f"var_{name}"] > 0).all()
    nis = table[[f"nis_{i}" for i in range(1, 10)]].to_numpy()
    cond = run_df["condition"].to_numpy()
    true = nis[np.arange(len(cond)), cond - 1]
    lo, hi = stats.chi2.ppf([0.025, 0.975], 4)
    assert s["dof"] == 4 and s["band_95"] == pytest.approx([lo, hi])
    assert s["mean"] == pytest.approx(true.mean())
    assert s["in_band_95"] == pytest.approx(np.mean((true >= lo) & (true <= hi)))
    # without the flag: no extra columns, same probabilities
    rc = main(["diagnose", str(src), "--strategy", "imm-svsf-vbl", "--out", str(tmp_path / "p2.parquet"), "--quiet"])
    assert rc == 0
    plain = pd.read_parquet(tmp_path / "p2.parquet")
    assert not any(c.startswith(("nis_", "var_")) for c in plain.columns)
    np.testing.assert_array_equal(plain["mu_3"].to_numpy(), table["mu_3"].to_numpy())


@pytest.mark.parametrize("fmt", ["parquet", "csv"])
def test_diagnose_refuses_long_logs_before_reading(run_df, tmp_path, capsys, fmt):
    src = tmp_path / f"run.{fmt}"
    run_df.to_parquet(src) if fmt == "parquet" else run_df.to_csv(src, index=False)
    out = tmp_path / "p.parquet"
    rc = main(["diagnose", str(src), "--strategy", "imm-ekf", "--out", str(out), "--max-samples", "1000"])
    err = capsys.readouterr().err
    assert rc == 2 and not out.exists()
    assert f"{len(run_df)} samples" in err and "ehafdd monitor" in err and len(err.strip().splitlines()) == 1


def test_diagnose_checks_out_before_work(run_df, tmp_path, capsys):
    src = tmp_path / "run.parquet"
    run_df.to_parquet(src)
    assert main(["diagnose", str(src), "--strategy", "imm-ekf", "--out", str(src)]) == 2
    assert "is the input log" in capsys.readouterr().err
    (tmp_path / "afile").write_text("x")
    assert main(["diagnose", str(src), "--strategy", "imm-ekf", "--out", str(tmp_path / "afile" / "p.csv")]) == 2
    assert "afile is a file, not a folder" in capsys.readouterr().err
    assert pd.read_parquet(src).shape == run_df.shape  # the input is untouched


def test_sensor_check_names_a_biased_pressure_sensor(tmp_path):
    """``--sensor-check``: a 0.3 MPa delta_p bias from 1.5 s is named in ``sensor_fault`` and the decision
    is unknown (-1) there; before it nothing is named; with ``--missing predict`` the flagged samples
    are dropped and the decision stays a condition."""
    from ehafdd.plant import simulate

    sc = {"input": {"kind": "steps", "amplitude_rad_s": 106.81, "period_s": 1.0},
          "segment": [{"duration_s": 3.0, "condition": 1}],
          "sensor_fault": [{"sensor": "delta_p", "kind": "bias", "start_s": 1.5, "value": 3e5}]}  # fmt: skip
    run = simulate(sc, seed=0).to_pandas(true_state=False)
    src = tmp_path / "run.parquet"
    run.drop(columns=[c for c in run.columns if c.startswith("true_")]).to_parquet(src)
    out = tmp_path / "p.parquet"
    assert main(["diagnose", str(src), "--sensor-check", "--out", str(out), "--json", "--quiet"]) == 0
    tab = pd.read_parquet(out)
    t = tab["t"].to_numpy()
    late = t > 1.7
    assert (tab["sensor_fault"].to_numpy()[late] == "delta_p").mean() > 0.95
    assert (tab["decision"].to_numpy()[late] == -1).mean() > 0.95
    assert (tab["sensor_fault"].to_numpy()[t < 1.4] == "").all()
    out2 = tmp_path / "q.parquet"
    assert main(["diagnose", str(src), "--sensor-check", "--missing", "predict", "--out", str(out2), "--quiet"]) == 0
    tab2 = pd.read_parquet(out2)
    assert (tab2["sensor_fault"].to_numpy()[t > 1.7] == "delta_p").mean() > 0.95
    assert (tab2["decision"].to_numpy() >= 1).all()
