"""Regenerate the lumped-plant Test 1 results of docs/filters.md (table, diagonals, R, figure).

Usage::

    python docs/tools/filters_lumped_table.py [--figure docs/figures/filters_test1_vbl_lumped.png]

Data: ``ehafdd.plant.simulate('test1', plant='lumped', seed=0)``; every strategy of the thesis on
unfiltered and filtered measurements, interacting IMM and non-interacting bank, offline
(zero-phase) measurements as in ``reproduce``, thesis R, default scheme and VBL options. Printed:
mean probability of the true condition over all samples and, in brackets, the accuracy of the
plain argmax of the smoothed probabilities (no hysteresis); the per-condition diagonals of the
unfiltered IMM runs; R by eq. (6-8) on 1.1-1.9 s with a linear detrend per channel.
"""

from __future__ import annotations

import argparse

import numpy as np

from ehafdd.imm import diagnose
from ehafdd.measurements import measurements_from_run
from ehafdd.plant import simulate
from ehafdd.reference import R_SEGMENT_S
from ehafdd.signals import measurement_noise_cov

STRATEGIES = ("imm-ekf", "imm-svsf-fbl", "imm-svsf-vbl")
LABELS = {"imm-ekf": "IMM-EKF", "imm-svsf-fbl": "IMM-SVSF-FBL", "imm-svsf-vbl": "IMM-SVSF-VBL"}


def run_case(df, strategy: str, filtered: bool, interacting: bool):
    """One diagnosis of the lumped Test 1 run: (mean true-condition probability, accuracy, diagonal)."""
    res = diagnose(df, strategy, filtered=filtered, interacting=interacting, causal=False, hysteresis=0.0)
    diag = np.diag(res.confusion())
    return float(res.mean_correct_probability()), float(res.accuracy()), diag, res


def main(argv: list[str] | None = None) -> None:
    """Print the tables of docs/filters.md and optionally save the figure."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--figure", help="save the IMM-SVSF-VBL probabilities plot (unfiltered) here")
    ap.add_argument("--findings", action="store_true", help="also the VBL options, schemes and eq. 6-8 R runs")
    ap.add_argument("--dropouts", action="store_true", help="only the missing-sample table (lumped and rig)")
    ap.add_argument("--gains", action="store_true", help="only the FBL gains and VBL saturation on condition 1")
    a = ap.parse_args(argv)
    if a.dropouts:
        dropouts()
        return
    if a.gains:
        gains()
        return
    df = simulate("test1", plant="lumped", seed=0).to_pandas()
    print("| strategy | unfiltered IMM | unfiltered bank | filtered IMM | filtered bank |")
    print("|---|---|---|---|---|")
    diagonals = {}
    for s in STRATEGIES:
        cells = []
        for filtered in (False, True):
            for interacting in (True, False):
                mean, acc, diag, res = run_case(df, s, filtered, interacting)
                cells.append(f"{mean:.3f} ({acc:.3f})")
                if not filtered and interacting:
                    diagonals[s] = diag
                    if a.figure and s == "imm-svsf-vbl":
                        res.plot(path=a.figure)
        print(f"| {LABELS[s]} | " + " | ".join(cells) + " |")
    print()
    for s, d in diagonals.items():
        print(f"{LABELS[s]} unfiltered IMM diagonal: [" + " ".join(f"{x:.2f}" for x in d) + "]")
    t = df["t"].to_numpy()
    estimated = {}
    for filtered in (False, True):
        z = measurements_from_run(df, filtered=filtered).z_svsf
        r = np.diag(measurement_noise_cov(z, t, *R_SEGMENT_S, detrend=True))
        print(
            ("filtered" if filtered else "unfiltered")
            + " R (eq. 6-8, detrended) = diag("
            + ", ".join(f"{x:.3g}" for x in r)
            + ")"
        )
        estimated[filtered] = np.diag(r)
    if a.findings:
        findings(df, estimated)


def gains() -> None:
    """Median FBL gain (diagonal of K) and the share of samples outside the boundary layer, condition 1.

    The condition-1 reference filter (``ehafdd.filters.svsf.SVSF``, thesis settings, thesis R) runs
    alone on the first second of the lumped Test 1 run (condition 1), unfiltered measurements.
    """
    from ehafdd.filters.base import EHAModeModel
    from ehafdd.filters.svsf import SVSF
    from ehafdd.params import default_params

    p = default_params()
    f = p.filters
    df = simulate("test1", plant="lumped", seed=0).to_pandas()
    first = df[df["condition"] == 1]
    meas = measurements_from_run(first)
    z, u = meas.z_svsf, meas.omega
    R = np.asarray(f.measurement_cov("svsf", False))
    model = EHAModeModel.of(p.condition(1), p.actuator)
    names = ("position", "velocity", "acceleration", "pressure")
    psi = np.asarray(f.psi_fbl)
    flt = SVSF(model, np.asarray(f.process_noise_cov), R, boundary="fbl", psi=psi, memory=f.svsf_memory)
    state = flt.initial_state(f.initial_state, f.initial_cov)
    diag_k, outside = [], []
    u_prev = u[0]
    for k in range(len(z)):
        state, info = flt.step(state, u_prev, z[k])
        u_prev = u[k]
        diag_k.append(np.abs(np.diag(info.gain)))
        outside.append(np.abs(info.innovation) > psi)
    med = np.median(np.array(diag_k), axis=0)
    share = np.mean(np.array(outside), axis=0)
    print(
        "FBL, condition 1: median |K_ii| "
        + ", ".join(f"{n} {m:.2g}" for n, m in zip(names, med, strict=True))
        + "; share of samples outside the layer (|E_i| > psi_i): "
        + ", ".join(f"{n} {100 * x:.1f} %" for n, x in zip(names, share, strict=True))
    )


def dropouts(rate: float = 0.05, seed: int = 5) -> None:
    """Missing-sample table: accuracy on complete data -> with ``rate`` of position and dP dropped."""
    rng = np.random.default_rng(seed)
    print(
        "| data | "
        + " | ".join(f"{LABELS[s]} {'filt.' if f else 'unf.'}" for s in STRATEGIES for f in (False, True))
        + " |"
    )
    print("|---|" + "---|" * 6)
    for plant in ("lumped", "rig"):
        df = simulate("test1", plant=plant, seed=0).to_pandas()
        holes = df.copy()
        n = len(df)
        holes.loc[rng.random(n) < rate, "position_m"] = np.nan
        holes.loc[rng.random(n) < rate, "delta_p_pa"] = np.nan
        cells = []
        for s in STRATEGIES:
            for filtered in (False, True):
                full = diagnose(df, s, filtered=filtered, causal=False, hysteresis=0.0).accuracy()
                gaps = diagnose(holes, s, filtered=filtered, causal=False, hysteresis=0.0, missing="predict").accuracy()
                cells.append(f"{full:.3f} -> {gaps:.3f}")
        print(f"| {plant} | " + " | ".join(cells) + " |")


def findings(df, estimated) -> None:
    """The numbers of the findings list: VBL options, discretisation schemes, R by eq. (6-8)."""
    import warnings

    from ehafdd.model import ModelConfig

    for saturation in ("element", "all"):
        for shape in ("matrix", "gain"):
            res = diagnose(df, "imm-svsf-vbl", causal=False, hysteresis=0.0, saturation=saturation, psi_shape=shape)
            print(f"VBL {saturation}/{shape}: {res.mean_correct_probability():.3f}")
    for s in ("imm-ekf", "imm-svsf-vbl"):
        res = diagnose(df, s, causal=False, hysteresis=0.0, model_config=ModelConfig("substep", n_substeps=10))
        print(f"{LABELS[s]} substep x10: {res.mean_correct_probability():.3f}")
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        res = diagnose(df, "imm-ekf", causal=False, hysteresis=0.0, model_config=ModelConfig("euler"))
    est = res.to_pandas()["est_velocity_m_s"].to_numpy()
    bad = ~np.isfinite(est)
    first_bad = float(df["t"].to_numpy()[np.argmax(bad)]) if bad.any() else None
    print(
        f"IMM-EKF euler: mean {res.mean_correct_probability():.3f}, lost likelihood {res.n_lost} samples, "
        f"{len(caught)} warnings, first non-finite estimate at t = {first_bad}"
    )
    for s in STRATEGIES:
        cells = []
        for filtered in (False, True):
            r = estimated[filtered]
            if s == "imm-ekf":
                r = r[np.ix_([0, 3], [0, 3])]
            res = diagnose(df, s, filtered=filtered, causal=False, hysteresis=0.0, measurement_noise_cov=r)
            cells.append(f"{res.mean_correct_probability():.3f}")
        print(f"{LABELS[s]} with the eq. 6-8 R (unfiltered / filtered): " + " / ".join(cells))


if __name__ == "__main__":
    main()
