"""`ehafdd diagnose --levels` writes the schema's level columns from the decision module."""

from __future__ import annotations

import numpy as np
import pandas as pd

from ehafdd.cli import main


def test_diagnose_levels_columns(tmp_path):
    from ehafdd.plant import simulate
    from ehafdd.scenarios import steps_scenario

    run = simulate(steps_scenario([1, 3], segment_s=0.4, amplitude_rad_s=100.0), seed=2).to_pandas(true_state=False)
    src = tmp_path / "run.csv"
    run.to_csv(src, index=False)
    out = tmp_path / "out.parquet"
    assert (
        main(["diagnose", str(src), "--strategy", "imm-ekf", "--levels", "--hold", "0", "--out", str(out), "--quiet"])
        == 0
    )
    df = pd.read_parquet(out)
    assert df["leakage_level"].dtype == np.int8 and df["friction_level"].dtype == np.int8
    assert set(np.unique(df["leakage_level"])) <= {-1, 0, 1, 2}
    # the leakage level follows the marginal of the leakage grid: where one condition dominates, its level
    major = df["mu_smooth_3"] + df["mu_smooth_8"] + df["mu_smooth_9"]
    sel = major > 0.99
    assert (df.loc[sel, "leakage_level"] == 2).all()
