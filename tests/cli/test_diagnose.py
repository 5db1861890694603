"""``ehafdd diagnose``: output table, JSON summary and errors."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest

from ehafdd.cli import main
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


@pytest.mark.parametrize("fmt", ["parquet", "csv"])
def test_diagnose_json_and_output(run_df, tmp_path, capsys, fmt):
    src = tmp_path / f"run.{fmt}"
    run_df.to_parquet(src) if fmt == "parquet" else run_df.to_csv(src, index=False)
    out = tmp_path / "probs.parquet"
    rc = main(["diagnose", str(src), "--strategy", "imm-ekf", "--out", str(out), "--json"])
    assert rc == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["strategy"] == "imm-ekf" and summary["filtered"] is False
    assert summary["n_samples"] == len(run_df)
    table = pd.read_parquet(out)
    assert len(table) == len(run_df)
    smooth = table[[f"mu_smooth_{i}" for i in range(1, 10)]].to_numpy()
    raw = table[[f"mu_{i}" for i in range(1, 10)]].to_numpy()
    np.testing.assert_allclose(raw.sum(axis=1), 1.0, atol=1e-12)
    assert summary["final_mode"] == int(np.argmax(smooth[-1]) + 1)
    truth = run_df["condition"].to_numpy()
    assert summary["accuracy"] == pytest.approx(np.mean(np.argmax(smooth, axis=1) + 1 == truth))
    conf = summary["confusion"]
    assert len(conf) == 9 and all(len(r) == 9 for r in conf)
    for col in range(9):
        column = [conf[row][col] for row in range(9)]
        if col < 4:
            assert column == pytest.approx(list(raw[truth == col + 1].mean(axis=0)))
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
