"""Command-line entry point ``spaceval``.

Each subcommand lives in its own module of this package and exposes ``register(subparsers)``,
which adds its parser and sets ``func`` (called with the parsed namespace, returns an exit code).
"""

from __future__ import annotations

import argparse
import importlib
import os
import sys
import warnings

from spaceval import __version__
from spaceval.errors import SpacevalError

# Subcommand modules, in the order of the pipeline. Add one line per new command module.
COMMAND_MODULES = [
    "spaceval.cli.spec_cmd",
    "spaceval.cli.plan_cmd",
    "spaceval.cli.map_cmd",
    "spaceval.cli.validate_cmd",
    "spaceval.cli.judge_cmd",
    "spaceval.cli.export_cmd",
    "spaceval.cli.platform_cmd",
    "spaceval.cli.envelope_cmd",
    "spaceval.cli.bench_cmd",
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


def main(argv: list[str] | None = None) -> int:
    """Run the CLI; returns the exit code (0 success, 2 bad input or solver failure, 130 interrupted).

    Warnings raised while a command runs (e.g. an interval past the mission horizon) are printed as
    ``spaceval: warning: ...`` lines on stderr.
    """
    parser = build_parser()
    args = parser.parse_args(argv)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            code = int(args.func(args) or 0)
        except SpacevalError as exc:
            code = 2
            _flush_warnings(caught)
            print(f"spaceval: error: {exc}", file=sys.stderr)
            return code
        except KeyboardInterrupt:
            print("spaceval: interrupted", file=sys.stderr)
            return 130
        except BrokenPipeError:  # output piped into e.g. `head`: stop quietly
            os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
            return 0
    _flush_warnings(caught)
    return code


def _flush_warnings(caught: list[warnings.WarningMessage]) -> None:
    seen = set()
    for w in caught:
        if issubclass(w.category, (DeprecationWarning, PendingDeprecationWarning)):
            continue
        text = str(w.message)
        if text not in seen:
            seen.add(text)
            print(f"spaceval: warning: {text}", file=sys.stderr)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
