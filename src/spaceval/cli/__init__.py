"""Command-line entry point ``spaceval``.

Each subcommand lives in its own module of this package and exposes ``register(subparsers)``,
which adds its parser and sets ``func`` (called with the parsed namespace, returns an exit code).
"""

from __future__ import annotations

import argparse
import contextlib
import importlib
import io
import os
import signal
import sys
import threading
import warnings
from typing import NoReturn

from spaceval import __version__
from spaceval.cli.output import start_command
from spaceval.errors import SpacevalError

# Subcommand modules, in the order of the pipeline. Add one line per new command module.
COMMAND_MODULES = [
    "spaceval.cli.spec_cmd",
    "spaceval.cli.plan_cmd",
    "spaceval.cli.map_cmd",
    "spaceval.cli.validate_cmd",
    "spaceval.cli.campaign_cmd",
    "spaceval.cli.judge_cmd",
    "spaceval.cli.fly_cmd",
    "spaceval.cli.sil_cmd",
    "spaceval.cli.export_cmd",
    "spaceval.cli.platform_cmd",
    "spaceval.cli.envelope_cmd",
    "spaceval.cli.bench_cmd",
]


class _Parser(argparse.ArgumentParser):
    """argparse exits with 2 on usage errors; print them as one line (with a pointer to ``--help``)."""

    def error(self, message: str) -> NoReturn:
        self.exit(2, f"spaceval: error: {self.prog}: {message} (see `{self.prog} --help`)\n")


class Terminated(BaseException):
    """SIGTERM, turned into an exception so that outputs are cleaned up as for Ctrl-C."""


def _on_sigterm(signum: int, frame: object) -> None:
    raise Terminated()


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
    start_command(from_import=argv is None)  # the wall time a command prints is the command's own
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:  # a usage error is returned (2) like every other error; --help/--version exit
        if exc.code in (0, None):
            raise
        return 2
    if threading.current_thread() is threading.main_thread():
        previous = signal.signal(signal.SIGTERM, _on_sigterm)
    else:  # pragma: no cover - main() called from a worker thread
        previous = None
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            if getattr(args, "silent_result", False) and getattr(args, "quiet", False):
                with contextlib.redirect_stdout(io.StringIO()):  # a result-only command, --quiet: its exit code
                    code = int(args.func(args) or 0)
            else:
                code = int(args.func(args) or 0)
        except SpacevalError as exc:
            code = 2
            _flush_warnings(caught)
            print(f"spaceval: error: {exc}", file=sys.stderr)
            _print_notes(exc)
            return code
        except KeyboardInterrupt as exc:
            print("spaceval: interrupted", file=sys.stderr)
            _print_notes(exc)
            return 130
        except Terminated as exc:
            print("spaceval: terminated", file=sys.stderr)
            _print_notes(exc)
            return 143
        except MemoryError as exc:
            print("spaceval: error: out of memory (the problem is too large for this machine)", file=sys.stderr)
            _print_notes(exc)
            return 2
        except BrokenPipeError:  # output piped into e.g. `head`: stop quietly
            os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
            return 0
        finally:
            if previous is not None:
                signal.signal(signal.SIGTERM, previous)
    _flush_warnings(caught)
    return code


def _print_notes(exc: BaseException) -> None:
    for note in getattr(exc, "__notes__", ()):
        print(f"spaceval: note: {note}", file=sys.stderr)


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
