"""Shared helpers of the CLI commands."""

from __future__ import annotations

import argparse
import math
import os
import sys
from pathlib import Path
from typing import Any

from .._atomic import check_output_path
from .._json import dumps
from .._progress import Stages
from ..errors import EhafddError
from ..params import EHAParams, default_params, load_params

EXAMPLES_FMT = argparse.RawDescriptionHelpFormatter


def add_command(sub: Any, name: str, help: str, examples: str, description: str | None = None) -> Any:
    """Add a sub-command whose --help ends with usage examples."""
    return sub.add_parser(
        name,
        help=help,
        description=description or help,
        epilog="Examples:\n" + examples.rstrip() + "\n",
        formatter_class=EXAMPLES_FMT,
    )


def add_params_option(p: argparse.ArgumentParser, help: str | None = None) -> None:
    """The common ``--params FILE`` option.

    Parameters
    ----------
    p : argparse.ArgumentParser
    help : str, optional
        Help text (default: the packaged thesis parameters are the default).
    """
    p.add_argument(
        "--params",
        metavar="FILE",
        default=None,
        help=help or "parameter TOML file (default: the packaged thesis parameters)",
    )


#: Help of ``--params`` in diagnose and monitor.
BANK_PARAMS_HELP = (
    "parameter TOML file of your actuator, used by the bank as given (default: the configuration's packaged set: "
    "the product's plant-identified leakage and friction laws, or the printed thesis values with --thesis)"
)


def get_params(args: argparse.Namespace) -> EHAParams:
    """Parameters named by ``--params`` (or the defaults)."""
    path = getattr(args, "params", None)
    return default_params() if path is None else load_params(path)


def to_json(obj: Any, indent: int | None = 2) -> str:
    """JSON text with NumPy types converted and non-finite floats as null (:func:`ehafdd._json.dumps`)."""
    return dumps(obj, indent=indent)


def print_json(obj: Any) -> None:
    """Write ``obj`` as JSON to stdout."""
    sys.stdout.write(to_json(obj) + "\n")


def check_output(
    path: str | os.PathLike[str] | None,
    option: str = "--out",
    suffixes: tuple[str, ...] | None = None,
    inputs: tuple[Any, ...] = (),
) -> Path | None:
    """Check an output path before the work starts (one line, exit 2 when it cannot be written).

    Refused: an unsupported extension, a missing folder or a file where the folder should
    be, a folder without write permission, a folder or a symbolic link as the target, and
    a target that is one of the ``inputs``.  None passes (no output asked for).

    Parameters
    ----------
    path : path-like or None
    option : str
        The option that named it.
    suffixes : tuple of str, optional
        Accepted extensions (lower case, with the dot).
    inputs : tuple
        Input files the output must not replace (``'-'`` and None are skipped).
    """
    if path is None:
        return None
    return check_output_path(path, option, suffixes, tuple(i for i in inputs if i is not None))


def stage_progress(command: str, quiet: bool = False) -> Stages:
    """The phase reporter of a command (:class:`ehafdd._progress.Stages`) on stderr.

    Used as a context manager; while entered it also says when numba compiles (a cold
    kernel cache), so that a first run never pauses without a word.

    Parameters
    ----------
    command : str
        Command name.
    quiet : bool
        Print nothing.
    """
    return Stages(command, quiet=quiet)


def add_severity_options(p: argparse.ArgumentParser) -> None:
    """``--severity/--no-severity`` and the prognosis thresholds (diagnose, monitor)."""
    p.add_argument(
        "--severity",
        action=argparse.BooleanOptionalAction,
        default=False,
        help="also estimate fault severity (leakage_pct, leakage_pct_ref, friction_force_n with their "
        "standard deviations) and report prognosis events (default: off)",
    )
    p.add_argument(
        "--leakage-threshold",
        type=float,
        default=50.0,
        metavar="PCT",
        help="prognosis threshold of leakage_pct_ref [%%] (default 50)",
    )
    p.add_argument(
        "--friction-threshold",
        type=float,
        default=1000.0,
        metavar="N",
        help="prognosis threshold of friction_force_n [N] (default 1000)",
    )


def severity_thresholds(args: argparse.Namespace) -> dict[str, float]:
    """The prognosis thresholds of :func:`add_severity_options`, validated."""
    out = {"leakage": float(args.leakage_threshold), "friction": float(args.friction_threshold)}
    for k, v in out.items():
        if not (math.isfinite(v) and v > 0):
            raise EhafddError(f"--{k}-threshold must be finite and > 0, got {v:g}")
    if out["leakage"] > 100:
        raise EhafddError(f"--leakage-threshold is a percentage (0..100], got {out['leakage']:g}")
    return out


def add_config_options(p: argparse.ArgumentParser, zero_phase: bool = True, levels: bool = True) -> None:
    """The diagnosis configuration options of ``diagnose`` and ``monitor`` (:mod:`ehafdd.defaults`).

    Every option defaults to the value of the configuration (the product one, or the
    thesis one with ``--thesis``); each boolean has its opposite flag.

    Parameters
    ----------
    p : argparse.ArgumentParser
    zero_phase : bool
        Offer ``--zero-phase/--no-zero-phase`` (not for a stream).
    levels : bool
        Offer ``--levels/--no-levels``.
    """
    from ..defaults import BANK_PARAMS, PRODUCT, THESIS
    from ..strategies import strategy_names

    seg = THESIS.r_segment_s or (0.0, THESIS.r_window_s)

    g = p.add_argument_group(
        "configuration",
        f"defaults: the product configuration, {PRODUCT.describe()}; --thesis: {THESIS.describe()}. "
        "Each option below replaces one value of the chosen configuration.",
    )
    g.add_argument("--thesis", action="store_true",
                   help="the thesis settings that 'ehafdd reproduce' uses (printed parameters, interacting bank, "
                   "R by eq. 6-8 on 1.1-1.9 s of the log, argmax decision) instead of the product defaults")  # fmt: skip
    g.add_argument("--strategy", default=None, choices=strategy_names(),
                   help=f"FDD strategy (default {PRODUCT.strategy}; --thesis: {THESIS.strategy})")  # fmt: skip
    g.add_argument("--bank", default=None, choices=("interacting", "independent"),
                   help=f"interacting IMM (mixing) or independent mode filters (default {PRODUCT.bank}; --thesis: "
                   f"{THESIS.bank})")  # fmt: skip
    g.add_argument("--non-interacting", action="store_true",
                   help="deprecated alias of --bank independent")  # fmt: skip
    g.add_argument("--filtered", action=argparse.BooleanOptionalAction, default=None,
                   help="low-pass the measurements (Butterworth) and use the filtered R (default: on)")  # fmt: skip
    if zero_phase:
        g.add_argument("--zero-phase", action=argparse.BooleanOptionalAction, default=None,
                       help="offline measurements of the thesis: zero-phase Butterworth and central differences "
                       "(default: causal, as 'ehafdd monitor' streams them; --thesis: zero-phase)")  # fmt: skip
    g.add_argument("--bank-params", default=None, choices=BANK_PARAMS,
                   help=f"packaged parameter set of the bank (default {PRODUCT.bank_params}: leakage (laminar + "
                   "orifice law) and friction identified on the rig over 15-150 rad/s; plant-identified: the same "
                   f"with the leakage law of eq. 6-5; --thesis: {THESIS.bank_params}, the printed values); "
                   "--params FILE replaces it")  # fmt: skip
    g.add_argument("--r-source", default=None, metavar="data|thesis|FILE",
                   help="measurement-noise covariance R: 'data' = eq. 6-8 on the first --r-window seconds of the "
                   "log, detrended, estimated once before the diagnosis (the default; a warning when that window "
                   "does not look like steady normal running); 'thesis' = the R of the parameter file (printed in "
                   "the thesis); FILE = a calibration log (eq. 6-8 on it) or a TOML/JSON file with ekf_filtered, "
                   "svsf_filtered, ... matrices or diagonals. --thesis: eq. 6-8 on 1.1-1.9 s of the log")  # fmt: skip
    g.add_argument("--r-window", default=None, metavar="S|A:B",
                   help=f"window of R by eq. 6-8: S seconds at the start of the log (or of the calibration log; "
                   f"default {PRODUCT.r_window_s:g}), or A:B seconds of its time column (--thesis: "
                   f"{seg[0]:g}:{seg[1]:g}, means removed instead of a line)")  # fmt: skip
    g.add_argument("--r-settle", type=float, default=None, metavar="S",
                   help="start-up skip of the data R window: eq. 6-8 on the first steady stretch of the pump-speed "
                   "command, from S seconds after the log's start and after any step (at most --r-window seconds, "
                   f"at least half; the plain head when none within the first 10 s); default {PRODUCT.r_settle_s:g} "
                   "(0 = the first --r-window seconds exactly; an explicit --r-window S sets 0)")  # fmt: skip
    g.add_argument("--hysteresis", type=float, default=None, metavar="H",
                   help="probability margin a new condition needs over the decided one (default "
                   f"{PRODUCT.rule.hysteresis:g})")  # fmt: skip
    g.add_argument("--hold", type=float, default=None, metavar="S",
                   help="a new condition must stay the candidate for S seconds before the decision changes "
                   f"(default {PRODUCT.rule.confirm_s:g}; --thesis: {THESIS.rule.confirm_s:g})")  # fmt: skip
    g.add_argument("--lag", type=float, default=None, metavar="S",
                   help="fixed lag of the decisions: a confirmed change is dated back to where its candidate began, "
                   "by up to S seconds, so each row's decision is final (and written) S seconds after its sample "
                   f"(default {PRODUCT.rule.lag_s:g}: the confirmation, following --hold, when the configuration's "
                   f"rule has a lag; --thesis: {THESIS.rule.lag_s:g}; 0 = causal)")  # fmt: skip
    g.add_argument("--min-speed", type=float, default=None, metavar="RAD_S",
                   help="nothing is named (decision and levels undetermined, 0 / -1) while the trailing-mean pump "
                   f"speed is below RAD_S (default {PRODUCT.rule.min_speed_rad_s:g}; --thesis: "
                   f"{THESIS.rule.min_speed_rad_s:g}; 0 = off)")  # fmt: skip
    if levels:
        g.add_argument("--levels", action=argparse.BooleanOptionalAction, default=None,
                       help="also write leakage_level and friction_level (0 normal, 1 minor, 2 major, -1 "
                       "undetermined) decided from the marginal probabilities over the leakage x friction grid "
                       "by the same rule (default: on; --thesis: off)")  # fmt: skip
    g.add_argument("--cutoff", type=float, default=None, metavar="HZ",
                   help=f"low-pass cut-off (default {PRODUCT.cutoff_hz:g} Hz)")  # fmt: skip


def config_from_args(args: argparse.Namespace, stream: bool = False) -> tuple[Any, list[str]]:
    """The :class:`ehafdd.defaults.DiagnosisConfig` of :func:`add_config_options` and the options that changed it.

    Parameters
    ----------
    args : argparse.Namespace
    stream : bool
        A stream (``monitor``): measurements are causal whatever the configuration says.
    """
    from ..defaults import PRODUCT, THESIS, DecisionRule

    base = THESIS if args.thesis else PRODUCT
    ch: dict[str, Any] = {}
    given: list[str] = []
    if args.strategy is not None:
        ch["strategy"] = args.strategy
        given.append(f"--strategy {args.strategy}")
    if args.non_interacting:
        if args.bank == "interacting":
            raise EhafddError("--non-interacting contradicts --bank interacting (use --bank alone)")
        args.bank = "independent"
    if args.bank is not None:
        ch["bank"] = args.bank
        given.append(f"--bank {args.bank}")
    if args.filtered is not None:
        ch["filtered"] = bool(args.filtered)
        given.append("--filtered" if args.filtered else "--no-filtered")
    zp = getattr(args, "zero_phase", None)
    if zp is not None:
        ch["zero_phase"] = bool(zp)
        given.append("--zero-phase" if zp else "--no-zero-phase")
    elif stream and base.zero_phase:
        ch["zero_phase"] = False
        given.append("causal measurements (a stream)")
    if args.bank_params is not None:
        if getattr(args, "params", None) is not None:
            raise EhafddError("--bank-params names a packaged set; --params FILE gives your own: use one")
        ch["bank_params"] = args.bank_params
        given.append(f"--bank-params {args.bank_params}")
    if args.r_source is not None:
        rs = str(args.r_source)
        if rs not in ("data", "thesis"):
            check_input_file(rs, "--r-source")
        ch["r_source"] = rs
        given.append(f"--r-source {rs}")
    if args.r_window is not None:
        ch.update(_r_window(str(args.r_window)))
        ch["r_settle_s"] = 0.0  # an explicit window is used exactly
        given.append(f"--r-window {args.r_window}")
    if getattr(args, "r_settle", None) is not None:
        if not (math.isfinite(args.r_settle) and args.r_settle >= 0):
            raise EhafddError(f"--r-settle must be a finite number of seconds >= 0, got {args.r_settle}")
        ch["r_settle_s"] = float(args.r_settle)
        given.append(f"--r-settle {args.r_settle:g}")
    if args.cutoff is not None:
        if not (math.isfinite(args.cutoff) and args.cutoff > 0):
            raise EhafddError(f"--cutoff must be finite and > 0 Hz, got {args.cutoff}")
        ch["cutoff_hz"] = float(args.cutoff)
        given.append(f"--cutoff {args.cutoff:g}")
    lv = getattr(args, "levels", None)
    if lv is not None:
        ch["levels"] = bool(lv)
        given.append("--levels" if lv else "--no-levels")
    rule = base.rule
    if args.hysteresis is not None:
        if not (math.isfinite(args.hysteresis) and 0.0 <= args.hysteresis < 1.0):
            raise EhafddError(f"--hysteresis must be in [0, 1), got {args.hysteresis}")
        rule = DecisionRule(**{**rule.to_dict(), "hysteresis": float(args.hysteresis)})
        given.append(f"--hysteresis {args.hysteresis:g}")
    if args.hold is not None:
        if not (math.isfinite(args.hold) and args.hold >= 0):
            raise EhafddError(f"--hold must be >= 0 seconds, got {args.hold}")
        tied = rule.lag_s > 0 and rule.lag_s == rule.confirm_s  # a lag equal to the confirmation follows it
        rule = DecisionRule(**{**rule.to_dict(), "confirm_s": float(args.hold),
                               **({"lag_s": float(args.hold)} if tied else {})})  # fmt: skip
        given.append(f"--hold {args.hold:g}")
    if getattr(args, "lag", None) is not None:
        if not (math.isfinite(args.lag) and args.lag >= 0):
            raise EhafddError(f"--lag must be a finite number of seconds >= 0, got {args.lag}")
        rule = DecisionRule(**{**rule.to_dict(), "lag_s": float(args.lag)})
        given.append(f"--lag {args.lag:g}")
    if args.min_speed is not None:
        if not (math.isfinite(args.min_speed) and args.min_speed >= 0):
            raise EhafddError(f"--min-speed must be a finite speed >= 0 rad/s, got {args.min_speed}")
        rule = DecisionRule(**{**rule.to_dict(), "min_speed_rad_s": float(args.min_speed)})
        given.append(f"--min-speed {args.min_speed:g}")
    if rule != base.rule:
        ch["rule"] = rule
    config = base.replace(**ch)
    return config, ([f"{base.name} with " + ", ".join(given)] if config.name == "custom" else [])


def _r_window(text: str) -> dict[str, Any]:
    """``--r-window S`` (head) or ``A:B`` (absolute segment) as configuration fields."""
    bad = f"--r-window must be S (seconds > 0) or A:B (seconds, B > A), got {text!r}"
    try:
        if ":" in text:
            a, b = (float(v) for v in text.split(":", 1))
        else:
            a, b = 0.0, float(text)
    except ValueError:
        raise EhafddError(bad) from None
    if not (math.isfinite(a) and math.isfinite(b) and b > a and (":" in text or b > 0)):
        raise EhafddError(bad)
    if ":" in text:
        return {"r_segment_s": (a, b)}
    return {"r_window_s": b, "r_segment_s": None}


def check_input_file(path: str, option: str) -> None:
    """An input file named by an option must exist and be a file (one line, exit 2 otherwise).

    Parameters
    ----------
    path : str
    option : str
    """
    p = Path(path)
    if not p.exists():
        raise EhafddError(f"{option} {path}: no such file (expected 'data', 'thesis' or a file)")
    if not p.is_file():
        raise EhafddError(f"{option} {path}: not a file")


def config_params(args: argparse.Namespace, config: Any) -> EHAParams:
    """The bank's parameter set: ``--params FILE`` (the user's actuator) or the configuration's packaged one.

    Parameters
    ----------
    args : argparse.Namespace
    config : DiagnosisConfig
    """
    from ..defaults import bank_parameters

    path = getattr(args, "params", None)
    return bank_parameters(config) if path is None else load_params(path)


def resolve_noise(args: argparse.Namespace, config: Any, params: EHAParams, run: Any) -> tuple[EHAParams, list[str]]:
    """``params`` with the R of ``config`` (:func:`ehafdd.defaults.resolve_noise`), and the warnings about it.

    Parameters
    ----------
    args : argparse.Namespace
        For the column mapping of a calibration log (``--columns``, ``--units``, ``--resample``).
    config : DiagnosisConfig
    params : EHAParams
    run : DataFrame or None
        The log, or its first rows up to the end of the R window (``r_source='data'``).
    """
    from ..defaults import resolve_noise as resolve

    return resolve(config, params, run, read_calibration_log(args, config, params))


def read_calibration_log(args: argparse.Namespace, config: Any, params: EHAParams) -> Any:
    """The calibration log named by ``--r-source FILE`` (read whole, mapped as the log); None for other sources.

    Parameters
    ----------
    args : argparse.Namespace
        ``--columns``, ``--units``, ``--resample``.
    config : DiagnosisConfig
    params : EHAParams
    """
    from ..defaults import needs_log_file

    if not needs_log_file(config):
        return None
    from ..io import read_log

    return read_log(config.r_source, columns=args.columns, units=units_option(args.units), resample=args.resample,
                    params=params, min_samples=2)  # fmt: skip


def config_record(config: Any, params: EHAParams, given: list[str], warnings: list[str]) -> dict[str, Any]:
    """The ``config`` object of ``--json`` (:data:`ehafdd.schema.DIAGNOSE_JSON_KEYS`).

    Parameters
    ----------
    config : DiagnosisConfig
    params : EHAParams
        With the R used.
    given : list of str
        How the named configuration was changed (:func:`config_from_args`).
    warnings : list of str
    """
    r = params.filters.measurement_cov("svsf", config.filtered)
    return {**config.to_dict(), "description": config_line(config, given), "params": params.source or params.name,
            "r_diag": [float(v) for v in r.diagonal()], "r_warnings": list(warnings)}  # fmt: skip


def config_line(config: Any, given: list[str]) -> str:
    """``config: product (...)`` or ``config: custom (...); product with --no-filtered``.

    Parameters
    ----------
    config : DiagnosisConfig
    given : list of str
    """
    if config.name == "custom":
        return f"config: {config.describe()}; {'; '.join(given)}"
    return f"config: {config.describe()}"


def announce_config(command: str, config: Any, given: list[str], warnings: list[str], quiet: bool = False) -> None:
    """Print the configuration line and the R warnings on stderr.

    Parameters
    ----------
    command : str
    config : DiagnosisConfig
    given : list of str
    warnings : list of str
    quiet : bool
        Only the warnings.
    """
    if not quiet:
        sys.stderr.write(config_line(config, given) + "\n")
    for w in warnings:
        sys.stderr.write(f"ehafdd {command}: warning: {w}\n")
    sys.stderr.flush()


def units_option(spec: str | None) -> dict[str, str] | None:
    """``--units 'position_m=mm,delta_p_pa=psi'`` as a mapping (None when not given).

    Parameters
    ----------
    spec : str or None
    """
    if not spec:
        return None
    out: dict[str, str] = {}
    for item in spec.split(","):
        if "=" not in item:
            raise EhafddError(f"--units: expected CANONICAL=UNIT, got '{item.strip()}'")
        k, v = (s.strip() for s in item.split("=", 1))
        out[k] = v
    return out
