"""Envelope and allocation cost: zonotope facet enumeration (vs brute-force vertices), radii, allocation µs.

Prints, per platform: force/torque inscribed radii, facet counts, time of the exact facet enumeration
(including the 24-thruster CubeSat, where brute force would need 2^24 vertices), brute-force hull time
where feasible, and the per-call cost of thruster allocation for feasible and saturated wrenches.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import median_time, report  # noqa: E402
from spaceval.control.allocation import ThrusterAllocator  # noqa: E402
from spaceval.geometry import Zonotope, bruteforce_hrep, compute_envelopes, inscribed_radius  # noqa: E402
from spaceval.platforms import load_platform  # noqa: E402


def per_call_us(fn, args: list) -> float:  # noqa: ANN001
    fn(args[0])
    t0 = time.perf_counter()
    for a in args:
        fn(a)
    return (time.perf_counter() - t0) / len(args) * 1e6


def main() -> None:
    rng = np.random.default_rng(0)
    for name in ("atmos", "cubesat", "bluerov2_heavy"):
        p = load_platform(name)
        envs = compute_envelopes(p, shape="icosahedron")
        t_env = median_time(lambda p=p: compute_envelopes(p, shape="icosahedron"), repeat=7)
        rows = [
            ("force radius", f"{envs.force.radius:.6g} N  ({envs.force.n_facets} facets, axes {','.join(envs.force.labels)})"),
            ("torque radius", f"{envs.torque.radius:.6g} N·m  ({envs.torque.n_facets} facets)"),
            ("envelopes (exact enumeration)", f"{t_env * 1e3:.2f} ms"),
        ]
        for env in (envs.force, envs.torque):
            Z = env.zonotope
            t_hrep = median_time(lambda Z=Z: Zonotope(Z.center, Z.generators).hrep, repeat=7)
            rows.append((f"{env.kind} facet enumeration", f"{t_hrep * 1e3:.2f} ms ({Z.generators.shape[1]} generators)"))
            if Z.dim >= 2 and Z.generators.shape[1] <= 16:
                t0 = time.perf_counter()
                bf = bruteforce_hrep(Z)
                dt = time.perf_counter() - t0
                rows.append((f"{env.kind} brute force 2^{Z.generators.shape[1]}",
                             f"{dt * 1e3:.2f} ms, radius {inscribed_radius(bf.H, bf.b):.6g}"))
        t0 = time.perf_counter()
        al = ThrusterAllocator.from_platform(p)
        rows.append(("allocator set-up", f"{(time.perf_counter() - t0) * 1e3:.2f} ms ({al.Hz.shape[0]} wrench facets)"))
        lo, hi = p.thrusters.min, p.thrusters.max
        feas = [p.G @ rng.uniform(lo, hi) for _ in range(2000)]
        # a smooth plant-loop sequence (warm start helps): a slowly rotating feasible wrench
        t = np.linspace(0, 20, 2000)
        ref = p.G @ (0.5 * (lo + hi))
        amp = 0.5 * np.abs(p.G) @ (0.5 * (hi - lo))
        smooth = [ref + 0.4 * amp * np.sin(0.7 * tk + np.arange(6)) for tk in t]
        sat = [w * 4.0 for w in feas[:500]]
        sat = [w for w in sat if not al.is_feasible(w)]
        rows.append(("allocate feasible (random)", f"{per_call_us(al.allocate, feas):.1f} µs/call"))
        rows.append(("allocate feasible (smooth)", f"{per_call_us(al.allocate, smooth):.1f} µs/call"))
        rows.append(("allocate saturated", f"{per_call_us(al.allocate, sat):.1f} µs/call ({len(sat)} wrenches)"))
        report(f"envelope / allocation: {name}", rows)


if __name__ == "__main__":
    main()
