"""STL robustness speed: the planar mission's full specification on a 100,000-sample signal.

Prints the median time of spaceval's vectorised robustness series and of rtamt's discrete-time offline
monitor on the same signal, and their ratio (goal: spaceval ≥ 20× faster). The two results are checked
to agree before anything is printed. Also the median of the recorded-signal (interpolated) semantics on the
same signal, whose window ends fall between samples here, against the sample semantics.
"""

from __future__ import annotations

import argparse
import logging
import sys
import time
import warnings
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import median_time, report  # noqa: E402
from spaceval.mission import load_mission  # noqa: E402
from spaceval.spec import Signal, robustness  # noqa: E402
from spaceval.spec.formula import And, Eventually, Formula, InRegion, Not, Or  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]


def region_to_rtamt(r) -> str:
    faces = []
    for d, lo, hi in zip(r.dims, r.lower, r.upper, strict=True):
        faces.append(f"({hi!r} - {d} >= 0)")
        faces.append(f"({d} - {lo!r} >= 0)")
    return "(" + " and ".join(faces) + ")"


def to_rtamt(f: Formula, regions, period: float) -> str:
    from spaceval.spec.formula import Always

    def steps(v: float) -> int:
        return int(round(v / period))

    if isinstance(f, InRegion):
        return region_to_rtamt(regions[f.region])
    if isinstance(f, Not):
        return f"(not {to_rtamt(f.arg, regions, period)})"
    if isinstance(f, And):
        return "(" + " and ".join(to_rtamt(a, regions, period) for a in f.args) + ")"
    if isinstance(f, Or):
        return "(" + " or ".join(to_rtamt(a, regions, period) for a in f.args) + ")"
    if isinstance(f, (Eventually, Always)):
        op = "eventually" if isinstance(f, Eventually) else "always"
        return f"({op}[{steps(f.interval.lo)},{steps(f.interval.hi)}] {to_rtamt(f.arg, regions, period)})"
    raise TypeError(f)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--samples", type=int, default=100_000)
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--rtamt-repeat", type=int, default=1)
    args = ap.parse_args()

    m = load_mission(ROOT / "missions" / "planar.yaml")
    n = args.samples
    t = np.linspace(0.0, m.horizon, n)
    period = t[1] - t[0]
    rng = np.random.default_rng(0)
    # a slow random walk around the mission's regions; yaw kept within [-1.5, 1.5] rad so wrapping is moot
    sig = {
        "x": 2.75 + np.cumsum(rng.normal(0, 0.01, n)),
        "y": np.cumsum(rng.normal(0, 0.01, n)),
        "yaw": np.clip(np.cumsum(rng.normal(0, 0.01, n)), -1.5, 1.5),
    }
    phi = m.spec
    signal = Signal(t, sig)
    ours = robustness(phi, signal, m.regions)
    t_ours = median_time(lambda: robustness(phi, Signal(t, sig), m.regions), repeat=args.repeat)
    t_rec = median_time(lambda: robustness(phi, Signal(t, sig, interpolate=True), m.regions), repeat=args.repeat)
    rows = [("signal", f"{n} samples, period {period * 1e3:.3f} ms"), ("formula", str(phi)),
            ("spaceval median", f"{t_ours * 1e3:.2f} ms"),
            ("spaceval recording (interpolated)", f"{t_rec * 1e3:.2f} ms  ({t_rec / t_ours:.1f}x the sample semantics)")]
    try:
        import rtamt
    except ImportError:
        rows.append(("rtamt", "not installed: ratio not measured"))
        report("STL robustness series", rows)
        return
    logging.getLogger().setLevel(logging.ERROR)
    for r in m.regions.values():
        if any(r.wrap):
            # without wrap, region margins are plain linear faces: check the signal keeps them equivalent
            assert np.all(np.abs(sig["yaw"] - r.center[r.dims.index("yaw")]) <= np.pi)
    spec = rtamt.StlDiscreteTimeSpecification()
    for d in sig:
        spec.declare_var(d, "float")
    spec.declare_var("out", "float")
    spec.spec = "out = " + to_rtamt(phi, m.regions, period)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        spec.parse()
    data = {"time": list(range(n)), **{k: v.tolist() for k, v in sig.items()}}

    def run_rtamt():
        return spec.evaluate(data)

    t0 = time.perf_counter()
    theirs = np.array([v for _, v in run_rtamt()])
    t_rt = time.perf_counter() - t0  # rtamt takes about a minute here: one timed run
    # rtamt counts intervals in samples here; ours in seconds with the same sampling: identical windows
    ok = np.isclose(ours, theirs, atol=1e-9) | (np.isinf(ours) & (ours == theirs))
    if not ok.all():
        raise SystemExit(f"results disagree at {np.count_nonzero(~ok)} samples")
    if args.rtamt_repeat > 1:
        t_rt = median_time(run_rtamt, repeat=args.rtamt_repeat, warmup=0)
    rows += [("rtamt time", f"{t_rt * 1e3:.1f} ms"), ("ratio rtamt/spaceval", f"{t_rt / t_ours:.1f}x  (goal >= 20x)"),
             ("results agree", "yes (1e-9)")]
    report("STL robustness series", rows)


if __name__ == "__main__":
    main()
