"""``ehafdd diagnose``: per-sample mode probabilities of one FDD strategy on a logged run."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from ..errors import EhafddError
from ..schema import DIAGNOSE_SCHEMA, EXIT_UNTRUSTWORTHY
from ..strategies import get_strategy
from ._common import (
    BANK_PARAMS_HELP,
    add_command,
    add_config_options,
    add_params_option,
    add_severity_options,
    announce_config,
    check_output,
    config_from_args,
    config_params,
    config_record,
    print_json,
    resolve_noise,
    severity_thresholds,
)

OUT_SUFFIXES = (".parquet", ".pq", ".csv")

#: Longest log ``diagnose`` accepts by default (samples; 100 s at 10 kHz), so that its peak RSS stays
#: under 1 GB (measured: about 0.25 GB + 0.61 kB per sample); longer logs go to ``ehafdd monitor``.
MAX_SAMPLES = 1_000_000
#: The same with ``--consistency`` (about 1.1 kB per sample).
MAX_SAMPLES_CONSISTENCY = 600_000

#: What the novelty test costs (measured by ``ehafdd bench``; the reason it is off by default).
NOVELTY_COST = (
    "with its product calibration it rarely fires where the sensor checks do not, see docs/sensor-faults.md; "
    "it costs about 10 %% more time"
)

EXAMPLES = """\
  ehafdd diagnose run.parquet --out probs.parquet --json          # the product configuration
  ehafdd diagnose run.parquet --thesis --out probs.parquet        # the settings of 'ehafdd reproduce'
  ehafdd diagnose run.parquet --strategy imm-ekf --bank interacting --out probs.parquet
  ehafdd diagnose run.parquet --r-source calibration.parquet --out probs.parquet   # R from a calibration log
  ehafdd diagnose run.parquet --r-source thesis --no-filtered --hold 0 --out probs.csv
  ehafdd diagnose run.parquet --consistency --json --out probs.parquet
  ehafdd diagnose run.parquet --novelty --sensor-check --json --out probs.parquet   # unknown conditions, sensors
  ehafdd diagnose rig.csv --columns t=time,position_m=x_enc[mm] --units delta_p_pa=bar \\
      --resample 10khz --missing predict --out probs.parquet
"""


def register(sub: Any) -> None:
    """Add the sub-command to ``sub``."""
    p = add_command(
        sub,
        "diagnose",
        "mode probabilities of an IMM strategy on a logged run",
        EXAMPLES,
        description="Run an FDD strategy (IMM-EKF, IMM-SVSF-FBL, IMM-SVSF-VBL, ...) on a run or rig log (CSV, Parquet or MAT, read and "
        "validated by ehafdd.io.read_log: column mapping, units, resampling, NaN handling; canonical columns t, "
        "omega_cmd, position_m, delta_p_pa or p_a_pa/p_b_pa, optional condition) and write per-sample mode probabilities (raw and 200-sample "
        "moving average) and combined state estimates to --out (written to a temporary file, then renamed). "
        "By default it runs the product configuration (one line on stderr says which: strategy, bank, "
        "measurements, where R comes from, bank parameters, decision rule); --thesis runs the settings of "
        "'ehafdd reproduce', and each option of the configuration group replaces one value. "
        "The product defaults give exactly what 'ehafdd monitor' gives (causal measurements, R from the first "
        "second of the log, the same decision rule); --zero-phase is the offline filtering of the thesis. "
        "--json prints a summary (schema ehafdd.diagnose/2); with a 'condition' column it includes the confusion "
        "matrix of mean smoothed probabilities (rows = model, columns = true condition, null for absent "
        "conditions) and the accuracy of the decisions. Exit status 3 (after writing --out): more than 1 % of "
        "the samples had no usable likelihood, so there is no verdict. Logs longer than --max-samples are "
        "refused (use 'ehafdd monitor', which streams in bounded memory).",
    )
    p.add_argument("run", metavar="RUN", help="run or rig log (CSV, Parquet, MAT; '-' for CSV on stdin)")
    p.add_argument("--columns", default=None, metavar="SPEC",
                   help="column mapping 'canonical=source,...' (units as source[mm]) or a TOML schema file")  # fmt: skip
    p.add_argument("--units", default=None, metavar="SPEC", help="units 'position_m=mm,delta_p_pa=psi,...'")
    p.add_argument("--resample", default=None, metavar="RATE", help="resample irregular logs, e.g. 10khz")
    p.add_argument("--missing", choices=["error", "predict"], default="error",
                   help="NaN position / pressure samples: reject (default) or mask them per channel "
                   "(all channels missing = prediction-only step); the counts are reported")  # fmt: skip
    p.add_argument("--max-samples", type=int, default=None, metavar="N",
                   help=f"refuse logs longer than N samples (default {MAX_SAMPLES}, {MAX_SAMPLES_CONSISTENCY} with "
                   "--consistency, which keeps the peak memory under 1 GB: diagnose holds the run and every "
                   "sample's output in memory; use 'ehafdd monitor' for longer logs)")  # fmt: skip
    p.add_argument("--saturation", choices=["element", "all"], default="element",
                   help="VBL boundary-layer saturation rule (default element)")  # fmt: skip
    p.add_argument("--psi-shape", choices=["matrix", "gain"], default="matrix",
                   help="VBL width: diagonal of the psi matrix (default) or from diag(P S^-1)")  # fmt: skip
    p.add_argument("--reference", action="store_true", help="use the NumPy reference instead of the numba kernels")
    p.add_argument(
        "--consistency",
        action="store_true",
        help="also write var_<state> (combined covariance diagonal, eq. 3-27) and nis_<i> (NIS of each "
        "mode filter) columns; --json adds the NIS of the true mode's filter when labels are present",
    )
    p.add_argument("--out", metavar="FILE", required=True, help="output table (.parquet or .csv)")
    add_config_options(p)
    add_severity_options(p)
    p.add_argument("--sensor-check", action=argparse.BooleanOptionalAction, default=False,
                   help="sensor-fault isolation (ehafdd.isolation, packaged thresholds): a sensor_fault column naming "
                   "a faulty sensor ('' for none), decision -1 (unknown) where one is named; with --missing predict the "
                   "flagged samples are dropped (delta_p replaced by p_a - p_b where both ports are healthy) and the "
                   "diagnosis goes on with the others (default off: it costs about 35 %% more time)")  # fmt: skip
    p.add_argument("--novelty", action=argparse.BooleanOptionalAction, default=False,
                   help="the windowed-NIS novelty test (ehafdd.novelty; thresholds calibrated for the product "
                   "configuration, so options that change the bank, the measurements or R are refused with it): "
                   "decision -1 (unknown) and leakage_level / friction_level -1 (undetermined) where no condition "
                   "of the bank fits the measurements; --json gets novelty (unknown_share of all samples, events) "
                   f"(default off: {NOVELTY_COST})")  # fmt: skip
    p.add_argument("--json", action="store_true", help="print a JSON summary on stdout")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    add_params_option(p, BANK_PARAMS_HELP)
    p.set_defaults(func=run)


def _read_run(args: argparse.Namespace, params: Any, config: Any) -> pd.DataFrame:
    """Read and validate the run with :func:`ehafdd.io.read_log` (mapping, units, resampling, NaN)."""
    from ..io import min_diagnosis_samples, read_log
    from ._common import units_option as _units

    src = sys.stdin if args.run == "-" else args.run
    from ..imm import SMOOTHING_WINDOW

    cutoff = config.cutoff_hz if config.filtered else None
    need = min_diagnosis_samples(params.actuator.sample_time, SMOOTHING_WINDOW, cutoff_hz=cutoff)
    why = "a diagnosis (the 200-sample smoothing window" + (" and the low-pass transient)" if config.filtered else ")")
    return read_log(src, columns=args.columns, units=_units(args.units), resample=args.resample,
                    missing=args.missing, params=params, min_samples=need, min_samples_reason=why)  # fmt: skip


def _count_rows(path: str, limit: int) -> int | None:
    """Data rows of a log file without reading it into memory; counting stops above ``limit``.

    Parquet: the file metadata; MAT: the size over 4 float64 channels (an upper bound on
    the rows); CSV and others: newlines, read in 1 MiB blocks.  None for stdin or an
    unreadable file (the reader then reports the problem).
    """
    if path == "-":
        return None
    target = Path(path)
    suffix = target.suffix.lower()
    try:
        if suffix in (".parquet", ".pq"):
            import pyarrow.parquet as pq

            return int(pq.ParquetFile(target).metadata.num_rows)
        if suffix == ".mat":
            return int(target.stat().st_size // 32)
        if not target.is_file():
            return None
        n = 0
        with open(target, "rb") as fh:
            while block := fh.read(1 << 20):
                n += block.count(b"\n")
                if n > limit + 1:
                    break
        return max(n - 1, 0)
    except (OSError, ValueError, ImportError):
        return None
    except Exception:  # noqa: BLE001 - a corrupt Parquet footer: let the reader say what is wrong
        return None


def _check_out(args: argparse.Namespace) -> Path:
    """Validate --out before any work (:func:`ehafdd.cli._common.check_output`): known format, a writable
    folder, not a folder, a link or the input log."""
    target = check_output(args.out, "--out", OUT_SUFFIXES, inputs=(args.run,))
    assert target is not None
    return target


def _write_table(df: pd.DataFrame, path: str) -> None:
    """Write ``df`` atomically (temporary file beside ``path``, then renamed into place)."""
    from .._atomic import atomic_path

    target = Path(path)
    with atomic_path(target) as tmp:
        if target.suffix.lower() == ".csv":
            df.to_csv(tmp, index=False)
        else:
            df.to_parquet(tmp, index=False)


def summary(res: Any) -> dict[str, Any]:
    """JSON summary of a :class:`~ehafdd.imm.DiagnosisResult` (keys: :data:`ehafdd.schema.DIAGNOSE_JSON_KEYS`)."""
    status, reason = res.status, res.reason
    out: dict[str, Any] = {
        "schema": DIAGNOSE_SCHEMA,
        "strategy": res.strategy,
        "filtered": res.filtered,
        "interacting": res.interacting,
        "measurements": "causal" if res.causal else "zero-phase",
        "n_samples": res.n_samples,
        "final_mode": res.final_mode,
        "final_window_s": res.final_window_s,
        "mean_probabilities": res.mode_probabilities.mean(axis=0),
        "decision_rule": {
            "probabilities": "smoothed",
            "smoothing_window": res.smoothing_window,
            "hysteresis": res.hysteresis,
            "hold_samples": res.hold,
        },
        "likelihood_lost": {"samples": res.n_lost, "share": res.n_lost / res.n_samples if res.n_samples else 0.0},
        "status": status,
    }
    if reason:
        out["reason"] = reason
    if res.missing is not None and any(res.missing.values()):
        out["missing"] = dict(res.missing)
    if res.condition is not None:
        conf = res.confusion()
        out["confusion"] = [[None if not np.isfinite(v) else float(v) for v in row] for row in conf]
        out["accuracy"] = res.accuracy()
        acc_d = res.accuracy_determined()
        out["accuracy_determined"] = None if not np.isfinite(acc_d) else acc_d
        out["coverage"] = res.coverage()
        out["unknown_share"] = res.unknown_share()
        out["mean_correct_probability"] = res.mean_correct_probability()
        if res.nis is not None:
            from ..metrics import consistency

            dof = get_strategy(res.strategy).nis_dof
            nis = res.true_mode_nis()
            c = consistency(nis[np.isfinite(nis)], dof)
            out["true_mode_nis"] = {"dof": dof, "mean": c.mean, "in_band_95": c.fraction_inside,
                                    "band_95": list(c.interval)}  # fmt: skip
    return out


def run(args: argparse.Namespace) -> int:
    """Execute the command."""
    from ..imm import diagnose

    config, given = config_from_args(args)
    novelty = _novelty_settings(config) if args.novelty else None
    consistency: bool | str = True if args.consistency else ("nis" if novelty is not None else False)
    if args.max_samples is None:
        args.max_samples = MAX_SAMPLES_CONSISTENCY if consistency else MAX_SAMPLES
    if args.max_samples < 1:
        raise EhafddError(f"--max-samples must be >= 1, got {args.max_samples}")
    _check_out(args)
    params = config_params(args, config)
    rows = _count_rows(args.run, args.max_samples)
    if rows is not None and rows > args.max_samples:
        raise EhafddError(_too_long(args.run, rows, args.max_samples, params.actuator.sample_time))
    df = _read_run(args, params, config)  # validated: labels, finite (or NaN with --missing predict)
    if len(df) > args.max_samples:
        raise EhafddError(_too_long(args.run, len(df), args.max_samples, params.actuator.sample_time))
    iso = _sensor_check(df) if args.sensor_check else None
    if iso is not None and args.missing == "predict":
        from ..isolation import drop_flagged

        df = drop_flagged(df, iso)
    bank_params, warnings = resolve_noise(args, config, params, df)
    announce_config("diagnose", config, given, warnings, quiet=args.quiet)
    progress = not args.quiet and sys.stderr.isatty()
    res = diagnose(
        df,
        config.strategy,
        params=bank_params,
        filtered=config.filtered,
        fast=not args.reference,
        interacting=config.interacting,
        causal=config.causal,
        cutoff_hz=config.cutoff_hz,
        saturation=args.saturation,
        psi_shape=args.psi_shape,
        progress=progress,
        missing=args.missing,
        consistency=consistency,
        rule=config.rule,
        levels=config.levels,
    )
    nov = None
    if novelty is not None:
        from ..novelty import detect_novelty

        nov = detect_novelty(res, novelty, df["omega_cmd"].to_numpy(dtype=float))
    res = _checked(res, nov, iso, dropped=args.missing == "predict", consistency=args.consistency)
    table = res.to_pandas()
    sensor_summary = None
    if iso is not None:
        sensor_summary = _apply_sensor_check(table, iso, dropped=args.missing == "predict")
    thresholds = severity_thresholds(args) if args.severity else None
    sev_summary = None
    if thresholds is not None:
        sev_summary = _severity(df, params, thresholds, table)
    _write_table(table, args.out)
    out = summary(res)
    out["config"] = config_record(config, bank_params, given, warnings)
    if sev_summary is not None:
        out["severity"] = sev_summary
    if sensor_summary is not None:
        out["sensor_faults"] = sensor_summary
    if nov is not None:
        out["novelty"] = _novelty_summary(nov)
    if args.missing == "predict":
        out["missing_in_log"] = dict(df.attrs.get("missing", {}))
    if args.json:
        print_json(out)
    else:
        fm = res.final_mode
        names = "unknown" if fm not in res.mode_numbers else res.mode_names[res.mode_numbers.index(fm)]
        extra = ""
        if res.missing and any(res.missing.values()):
            m = res.missing
            per = ", ".join(f"{k} {v}" for k, v in m.items() if k != "predict_only")
            extra = f"; masked samples: {per}; prediction-only steps {m['predict_only']}"
        verdict = f"final mode {fm} ({names})" if res.status == "ok" else "no verdict"
        if nov is not None:
            extra += f"; unknown condition on {nov.unknown_share:.2%} of the samples ({len(nov.events())} interval(s))"
        if sensor_summary is not None:
            extra += f"; a sensor named on {sensor_summary['flagged_share']:.2%} of the samples"
        print(f"{config.strategy}: {res.n_samples} samples, {verdict}{extra}; wrote {args.out}")
        if sev_summary is not None:
            for q in ("leakage", "friction"):
                last = sev_summary["prognosis"][q]
                if last is not None:
                    print(f"t={last['time_s']:.2f} s  prognosis: {last['message']}")
    if res.status != "ok":
        sys.stderr.write(f"ehafdd diagnose: {res.reason}\n")
        return EXIT_UNTRUSTWORTHY
    return 0


def _sensor_settings() -> Any:
    """The packaged thresholds of the sensor-fault tests (they do not depend on the strategy)."""
    from ..novelty import load_detector_settings

    return load_detector_settings("imm-svsf-vbl", True).isolation


def _sensor_check(df: pd.DataFrame) -> Any:
    """Sensor-fault isolation of the log with the packaged thresholds."""
    from ..isolation import isolate_sensor_faults

    return isolate_sensor_faults(df, _sensor_settings())


def _novelty_settings(config: Any) -> Any:
    """The packaged novelty thresholds of ``config`` (a user error when none were calibrated for it)."""
    from ..novelty import load_detector_settings

    st = load_detector_settings(config.strategy, config.filtered, config=config)
    if st.novelty is None:
        raise EhafddError(
            f"--novelty: no novelty thresholds are calibrated for this configuration ({config.describe()}); the "
            "packaged ones are for the product configuration: drop the options that change the strategy, the bank, "
            "the measurements or R (the decision options may stay)"
        )
    return st.novelty


def _checked(res: Any, nov: Any, iso: Any, dropped: bool, consistency: bool) -> Any:
    """The diagnosis with the verdicts of the checks applied (:func:`ehafdd.novelty.apply_checks`)."""
    import dataclasses

    from ..novelty import apply_checks

    out = apply_checks(res, None if nov is None else nov.unknown, None if iso is None else iso.sensor_fault, dropped)
    if nov is not None and not consistency:  # the NIS was computed for the test only
        out = dataclasses.replace(out, nis=None, covariance=None)
    return out


def _novelty_summary(nov: Any) -> dict[str, Any]:
    """The ``novelty`` object of ``--json``."""
    cfg = nov.config
    return {"unknown_samples": int(nov.unknown.sum()), "unknown_share": nov.unknown_share,
            "events": [{"t_on": a, "t_off": b} for a, b in nov.events()], "window_samples": cfg.window,
            "false_alarm": cfg.false_alarm}  # fmt: skip


def _apply_sensor_check(table: pd.DataFrame, iso: Any, dropped: bool) -> dict[str, Any]:
    """Add ``sensor_fault`` to ``table`` (in place; the decisions were set by :func:`_checked`)."""
    names = np.asarray(iso.sensor_fault, dtype=object)
    table["sensor_fault"] = pd.array(names.astype(str), dtype="string")
    flagged = names != ""
    counts = {str(k): int(v) for k, v in zip(*np.unique(names[flagged].astype(str), return_counts=True), strict=True)}
    return {"flagged_share": float(np.mean(flagged)) if flagged.size else 0.0, "samples": counts, "dropped": dropped,
            "events": [{"t_on": float(a), "t_off": float(b), "sensor": str(c)} for a, b, c in iso.events()]}  # fmt: skip


def _severity(df: pd.DataFrame, params: Any, thresholds: dict[str, float], table: pd.DataFrame) -> dict[str, Any]:
    """Add the severity columns to ``table`` (in place) and return the ``severity`` JSON object."""
    from ..degradation import SeverityMonitor

    mon = SeverityMonitor(params, thresholds=thresholds)
    cols = [df[c].to_numpy(dtype=float) for c in ("t", "omega_cmd", "position_m", "delta_p_pa")]
    decision = table["decision"].to_numpy() if "decision" in table.columns else None
    sev, events = mon.update(cols[0], cols[1], cols[2], cols[3], decision=decision)
    for name, col in sev.columns.items():
        table[name] = col
    last: dict[str, Any] = {"leakage": None, "friction": None}
    for ev in events:
        last[ev.quantity] = ev.to_dict()
    final = {k: (float(v[-1]) if len(v) else float("nan")) for k, v in sev.columns.items()}
    return {"final": final, "thresholds": thresholds, "prognosis": last, "prognosis_events": len(events)}


def _too_long(run: str, rows: int, limit: int, sample_time: float) -> str:
    return (
        f"{run}: {rows} samples ({rows * sample_time:.0f} s) exceed --max-samples {limit} "
        f"({limit * sample_time:.0f} s): diagnose keeps the whole run and every sample's output in memory; "
        f"use 'ehafdd monitor {run} --strategy ... --out FILE.parquet' (streams in bounded memory, decimated "
        "output) or raise --max-samples"
    )
