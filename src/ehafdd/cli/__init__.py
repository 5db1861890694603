"""Command-line interface of ehafdd: a thin layer over the library functions.

Each sub-command lives in its own module ``ehafdd/cli/cmd_<name>.py`` exposing
``register(subparsers)``; modules are discovered automatically, so adding a command
never touches this file.  User mistakes (:class:`~ehafdd.errors.EhafddError`, bad
options) print one line on stderr and exit with status 2, without a traceback.
"""

from __future__ import annotations

import argparse
import importlib
import pkgutil
import sys
from collections.abc import Sequence

from .._version import __version__
from ..errors import EhafddError

__all__ = ["main", "build_parser"]


class _Parser(argparse.ArgumentParser):
    """ArgumentParser whose errors are a single line on stderr (exit 2)."""

    def error(self, message: str) -> None:  # type: ignore[override]
        sys.stderr.write(f"{self.prog}: error: {message} (see --help)\n")
        raise SystemExit(2)


def build_parser() -> argparse.ArgumentParser:
    """The top-level parser with every discovered sub-command."""
    parser = _Parser(
        prog="ehafdd",
        description="Fault detection and diagnosis of electro-hydrostatic actuators (IMM-EKF / IMM-SVSF).",
        epilog="Examples:\n  ehafdd steady-state --speed 94.25 --leak-volts 10 --friction-volts 0 --json\n"
        "  ehafdd <command> --help",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("--version", action="version", version=f"ehafdd {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    from . import __path__ as cli_path

    for mod in sorted(pkgutil.iter_modules(cli_path), key=lambda m: m.name):
        if mod.name.startswith("cmd_"):
            module = importlib.import_module(f"{__name__}.{mod.name}")
            module.register(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``ehafdd`` console script."""
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    try:
        rc = args.func(args)
    except EhafddError as exc:
        sys.stderr.write(f"ehafdd {args.command}: error: {exc}\n")
        return 2
    except KeyboardInterrupt:
        sys.stderr.write("ehafdd: interrupted\n")
        return 130
    except BrokenPipeError:
        return 0
    return int(rc or 0)


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
