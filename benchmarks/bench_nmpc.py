"""Closed-loop NMPC benchmark (same function as ``spaceval bench nmpc``): solve times and tracking ratio."""

from __future__ import annotations

import json
import sys

from spaceval.cli.bench_cmd import run_nmpc_benchmark


def main() -> None:
    res = run_nmpc_benchmark(compiled="--no-compile" not in sys.argv,
                             reference="builtin" if "--builtin" in sys.argv else "auto")
    print(json.dumps(res, indent=2))


if __name__ == "__main__":
    main()
