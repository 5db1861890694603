"""Write docs/cli.md, the command-line reference, from the argparse parsers of ``ehafdd``.

Usage::

    python docs/tools/cli_reference.py > docs/cli.md

Every command and sub-command with its full ``--help`` text (usage, options, examples), at a fixed
width of 100 columns so that the page does not depend on the terminal. ``tests/test_docs.py`` checks
that every option of every command is on the page.
"""

from __future__ import annotations

import argparse
import os
from collections.abc import Iterator

os.environ["COLUMNS"] = "100"

from ehafdd.cli import build_parser  # noqa: E402

HEADER = """# Command-line reference

Generated from the parsers of the `ehafdd` command (`python docs/tools/cli_reference.py > docs/cli.md`);
the same text is printed by `ehafdd COMMAND --help`. Every command reports a user mistake as one line
on stderr and exits with status 2; exit statuses, output columns and `--json` keys are listed in
[outputs.md](outputs.md). `ehafdd` without a command prints the list of commands and exits with
status 2; Ctrl-C ends any command with status 130.
"""


def walk(parser: argparse.ArgumentParser, name: str = "ehafdd") -> Iterator[tuple[str, argparse.ArgumentParser]]:
    """Yield ``(command line, parser)`` for the parser and every sub-command, depth first."""
    yield name, parser
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for sub_name, sub in action.choices.items():
                yield from walk(sub, f"{name} {sub_name}")


def options(parser: argparse.ArgumentParser) -> set[str]:
    """Long option strings of one parser (``--help`` left out)."""
    return {
        s for a in parser._actions for s in a.option_strings if s.startswith("--") and s not in ("--help", "--version")
    }


def render() -> str:
    """The Markdown page."""
    parts = [HEADER]
    for name, parser in walk(build_parser()):
        if name == "ehafdd":
            title = "`ehafdd`"
        else:
            title = f"`{name}`"
        parts += [f"## {title}", "", "```text", parser.format_help().rstrip(), "```", ""]
    return "\n".join(parts)


if __name__ == "__main__":
    print(render(), end="")
