"""Command-line entry point ``spaceval``.

Each subcommand lives in its own module of this package and exposes ``register(subparsers)``,
which adds its parser and sets ``func`` (called with the parsed namespace, returns an exit code).
"""

from __future__ import annotations

import argparse
import importlib
import sys
import warnings

from spaceval import __version__
from spaceval.errors import SpacevalError

# Subcommand modules, in the order of the pipeline. Add one line per new command module.
COMMAND_MODULES = [
    "spaceval.cli.spec_cmd",
    "spaceval.cli.platform_cmd",
    "spaceval.cli.envelope_cmd",
]


class _Parser(argparse.ArgumentParser):
    """argparse exits with 2 on usage errors already; keep its one-line message format."""


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(
        prog="spaceval",
        description="Validate a spacecraft's mission planner and controller on an underwater robot.",
    )
    parser.add_argument("--version", action="version", version=f"spaceval {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    sub.required = True
    for name in COMMAND_MODULES:
        importlib.import_module(name).register(sub)
    return parser


def _format_warning(message, category, filename, lineno, line=None) -> str:  # noqa: ANN001
    return f"spaceval: warning: {message}\n"


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    warnings.formatwarning = _format_warning
    try:
        return int(args.func(args) or 0)
    except SpacevalError as exc:
        print(f"spaceval: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("spaceval: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
