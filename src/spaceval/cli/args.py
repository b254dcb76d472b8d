"""argparse ``type=`` functions that validate numbers where they enter: finite, in range, fitting their use.

A rejected value gives argparse's one-line usage error (exit code 2), e.g.
``spaceval: error: argument --seed: must be a whole number in [0, 4294967295], got '-1'``.
"""

from __future__ import annotations

import argparse
import math
from collections.abc import Callable
from pathlib import Path

#: seeds go to numpy's SeedSequence (non-negative) and are offset per run; keep them in uint32
SEED_MAX = 2**32 - 1
#: largest disturbance scale S (disturbances at S·α*·D): beyond a few times α*·D no plant or estimator
#: in this package is meaningful, and 1e6 only makes the EKF reset for minutes before the run diverges
DISTURBANCE_SCALE_MAX = 10.0


def real(lo: float | None = None, hi: float | None = None, *, lo_open: bool = False,
         name: str = "") -> Callable[[str], float]:
    """A finite float in [lo, hi] (``lo_open``: (lo, hi])."""

    def parse(text: str) -> float:
        try:
            v = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"not a number: '{text}'") from None
        if not math.isfinite(v):
            raise argparse.ArgumentTypeError(f"must be a finite number, got '{text}'")
        if lo is not None and (v < lo or (lo_open and v == lo)):
            raise argparse.ArgumentTypeError(f"must be {'>' if lo_open else '≥'} {lo:g}, got '{text}'")
        if hi is not None and v > hi:
            raise argparse.ArgumentTypeError(f"must be ≤ {hi:g}, got '{text}'")
        return v

    parse.__name__ = name or "number"
    return parse


def whole(lo: int = 0, hi: int = 2**31 - 1, name: str = "") -> Callable[[str], int]:
    """A whole number in [lo, hi] (decimal digits only: no floats, no huge integers)."""

    def parse(text: str) -> int:
        s = text.strip()
        body = s[1:] if s[:1] in "+-" else s
        if not body.isdigit() or len(body) > 20:
            raise argparse.ArgumentTypeError(f"must be a whole number in [{lo}, {hi}], got '{text}'")
        v = int(s)
        if not lo <= v <= hi:
            raise argparse.ArgumentTypeError(f"must be a whole number in [{lo}, {hi}], got '{text}'")
        return v

    parse.__name__ = name or "whole number"
    return parse


seed = whole(0, SEED_MAX, "seed")


def add_controller_args(p: argparse.ArgumentParser) -> None:
    """``--controller SIDE=ENTRY`` and ``--controller-params SIDE=MAPPING`` (both repeatable)."""
    p.add_argument("--controller", action="append", default=[], metavar="SIDE=ENTRY",
                   help="fly this controller on SIDE (underwater or space) instead of the mission's: a registered "
                        "name (nmpc, or an installed package's spaceval.controllers entry point), "
                        "package.module:factory or path/to/file.py:factory (docs/controllers.md); repeatable")
    p.add_argument("--controller-params", action="append", default=[], metavar="SIDE=MAPPING",
                   help="parameters of SIDE's controller as a YAML/JSON mapping, e.g. "
                        "'underwater={omega_pos: 1.0}' (replace the mission's params for that side)")


def controllers_from_args(args: argparse.Namespace, mission: object) -> dict[str, object]:
    """The ``ControllerSpec`` per side that ``--controller`` / ``--controller-params`` ask for (sides not named
    keep the mission's controller); a malformed option is a :class:`~spaceval.errors.SpacevalError`."""
    from spaceval.errors import SpacevalError
    from spaceval.validation.controllers import ControllerSpec, finite_params, parse_controller_option
    from spaceval.validation.scenario import controller_spec
    from spaceval.yamlio import parse_yaml

    out: dict[str, ControllerSpec] = {}
    for text in args.controller:
        side, spec = parse_controller_option(text, base_dir=str(Path.cwd()))  # a relative file: from here
        if side in out:
            raise SpacevalError(f"--controller names the {side} controller twice", where="--controller")
        out[side] = spec
    for text in args.controller_params:
        side, sep, body = text.partition("=")
        side = side.strip()
        if not sep or side not in ("underwater", "space"):
            raise SpacevalError(f"--controller-params '{text}': expected SIDE=MAPPING with SIDE underwater or space",
                                where="--controller-params")
        params = parse_yaml(body, file="--controller-params").data
        if not isinstance(params, dict):
            raise SpacevalError(f"--controller-params '{text}': the parameters must be a mapping, e.g. "
                                f"{side}={{omega_pos: 1.0}}", where="--controller-params")
        finite_params(params, "--controller-params")
        base = out.get(side) or controller_spec(mission, side)  # type: ignore[arg-type]
        out[side] = ControllerSpec(base.entry, params, base.base_dir)
    return out
