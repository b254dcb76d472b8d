"""Closed-loop NMPC benchmark (same function as ``spaceval bench nmpc``): solve times and tracking ratio."""

from __future__ import annotations

import argparse
import json

from spaceval.cli.bench_cmd import run_nmpc_benchmark


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--no-compile", action="store_true", help="CasADi's VM instead of compiled code")
    ap.add_argument("--builtin", action="store_true", help="the built-in reference instead of the planner's plan")
    args = ap.parse_args()
    res = run_nmpc_benchmark(compiled=not args.no_compile, reference="builtin" if args.builtin else "auto")
    print(json.dumps(res, indent=2))


if __name__ == "__main__":
    main()
