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


def add_params_option(p: argparse.ArgumentParser) -> None:
    """The common ``--params FILE`` option."""
    p.add_argument(
        "--params",
        metavar="FILE",
        default=None,
        help="parameter TOML file (default: the packaged thesis parameters)",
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
