"""Shared output helpers for the subcommands: JSON (machine) and aligned text (human)."""

from __future__ import annotations

from typing import Any

from spaceval.jsonio import to_json


def print_json(obj: Any) -> None:
    print(to_json(obj))


def print_rows(rows: list[tuple[str, str]]) -> None:
    """Print ``(label, value)`` rows as an aligned two-column table."""
    if not rows:
        return
    w = max(len(k) for k, _ in rows)
    for k, v in rows:
        print(f"{k:<{w}}  {v}")
