"""``spaceval platform show NAME [--json]`` and ``spaceval platform list``: platform data and derived numbers."""

from __future__ import annotations

import argparse
from typing import Any

import numpy as np

from spaceval.cli.output import QUIET_RESULT_HELP, print_json, print_rows
from spaceval.geometry import box_scale, unproducible_axes
from spaceval.platforms import WRENCH_LABELS, Platform, list_platforms, load_platform


def wrench_range(p: Platform) -> dict[str, list[float]]:
    """Per wrench component, the [min, max] the thrusters can produce alone on that axis [N, N·m]."""
    lo, hi = p.axis_reach
    return {lab: [float(lo[i]), float(hi[i])] for i, lab in enumerate(WRENCH_LABELS)}


def platform_summary(p: Platform) -> dict[str, Any]:
    """Plain-data description of a platform with derived quantities (SI units)."""
    t = p.thrusters
    d: dict[str, Any] = {
        "name": p.name,
        "kind": p.kind,
        "planar": p.planar,
        "file": p.file,
        "sha256": p.sha256,
        "description": p.description,
        "mass": p.rigid_body.mass,
        "inertia": p.rigid_body.inertia,
        "thrusters": [
            {"name": n, "position": t.positions[i], "direction": t.directions[i], "min": t.min[i], "max": t.max[i]}
            for i, n in enumerate(t.names)
        ],
        "U": {"lower": p.U[0], "upper": p.U[1]},
        "D": {"lower": p.D[0], "upper": p.D[1]},
        "wrench_labels": list(WRENCH_LABELS),
        "controlled_axes": [WRENCH_LABELS[i] for i in p.wrench_axes],
        "allocation_matrix": p.G,
        "allocation_rank": int(np.linalg.matrix_rank(p.G)),
        "wrench_range": wrench_range(p),
        "U_scale_achievable": box_scale(p),
        "U_unproducible": [{"axis": a, "limit": lim, "thrusters": r} for a, lim, r in unproducible_axes(p)],
        "sources": list(p.sources),
    }
    if p.hydro is not None:
        h = p.hydro
        d["hydro"] = {
            "added_mass": h.added_mass,
            "linear_damping": h.linear_damping,
            "quadratic_damping": h.quadratic_damping,
            "weight": h.weight,
            "buoyancy": h.buoyancy,
            "r_g": h.r_g,
            "r_b": h.r_b,
        }
    if p.orbit is not None:
        d["orbit"] = {"altitude": p.orbit.altitude, "mu": p.orbit.mu, "mean_motion": p.orbit.mean_motion}
    return d


def _vec(v: Any, fmt: str = "{:8.4g}") -> str:
    return "[" + ", ".join(fmt.format(float(x)) for x in np.asarray(v).reshape(-1)) + "]"


def _print_human(d: dict[str, Any]) -> None:
    rows = [
        ("platform", d["name"]),
        ("kind", d["kind"] + (" (planar)" if d["planar"] else "")),
        ("file", d["file"]),
        ("sha256", d["sha256"]),
        ("mass", f"{d['mass']:g} kg"),
        ("inertia diag", _vec(np.diag(d["inertia"])) + " kg·m²"),
        ("thrusters", str(len(d["thrusters"]))),
        ("allocation rank", str(d["allocation_rank"])),
        ("controlled axes", ", ".join(d["controlled_axes"])),
        ("U upper", _vec(d["U"]["upper"]) + "  [N, N·m]"),
        ("U lower", _vec(d["U"]["lower"])),
        ("D upper", _vec(d["D"]["upper"])),
        ("D lower", _vec(d["D"]["lower"])),
        ("U scale achievable", f"{d['U_scale_achievable']:.4g}  (largest s with s·U inside the thrusters' "
                               "envelope; >= 1: every wrench of U producible, forces and torques together)"),
        ("input set used", "U ∩ thruster envelope (docs/platforms.md)"),
    ]
    for bad in d["U_unproducible"]:
        rows.append(("warning", f"U reaches {bad['limit']:g} on {bad['axis']}, the thrusters alone "
                                f"{bad['thrusters']:.4g}: the envelope cuts U there"))
    if "hydro" in d:
        h = d["hydro"]
        rows += [
            ("weight / buoyancy", f"{h['weight']:.4g} N / {h['buoyancy']:.4g} N"),
            ("added mass diag", _vec(np.diag(h["added_mass"]))),
            ("linear damping", _vec(h["linear_damping"])),
            ("quadratic damping", _vec(h["quadratic_damping"])),
            ("r_g / r_b", _vec(h["r_g"]) + " / " + _vec(h["r_b"]) + " m"),
        ]
    if "orbit" in d:
        o = d["orbit"]
        rows += [("orbit", f"altitude {o['altitude'] / 1e3:g} km, n = {o['mean_motion']:.6g} rad/s")]
    print_rows(rows)
    print()
    print(f"{'thruster':<8}  {'position [m]':<28}  {'direction':<28}  {'min [N]':>8}  {'max [N]':>8}")
    for t in d["thrusters"]:
        print(
            f"{t['name']:<8}  {_vec(t['position'], '{:7.3f}'):<28}  {_vec(t['direction'], '{:7.3f}'):<28}"
            f"  {t['min']:8.4g}  {t['max']:8.4g}"
        )
    print()
    print(f"{'axis':<6}  {'min':>10}  {'max':>10}   (thrusters alone, per axis)")
    for lab, (lo, hi) in d["wrench_range"].items():
        print(f"{lab:<6}  {lo:10.4g}  {hi:10.4g}")


def _show(args: argparse.Namespace) -> int:
    p = load_platform(args.name)
    d = platform_summary(p)
    if args.json:
        print_json(d)
    else:
        _print_human(d)
    return 0


def _list(args: argparse.Namespace) -> int:
    names = list_platforms()
    if args.json:
        print_json(names)
    else:
        for n in names:
            print(n)
    return 0


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add ``platform show`` and ``platform list``."""
    p = subparsers.add_parser("platform", help="show a platform's parameters and derived quantities",
                              description="Inspect the robots spaceval knows: the shipped platforms and your own "
                                          "platform files (docs/platforms.md).")
    sub = p.add_subparsers(dest="platform_command", metavar="ACTION")
    sub.required = True
    show = sub.add_parser("show", help="parameters and derived quantities of one platform",
                          description="Print a platform's parameters (mass, inertia, thrusters, hydrodynamics or "
                                      "orbit, the input box U and the disturbance box D), its file and SHA-256, and "
                                      "derived quantities: the allocation rank (the matrix with --json), the controlled axes, "
                                      "each axis's wrench range from the thrusters alone and the largest scale of U "
                                      "the thrusters can produce.")
    show.add_argument("name", help=f"platform name ({', '.join(list_platforms())}) or path to a YAML file")
    show.add_argument("--json", action="store_true", help="machine-readable output")
    show.set_defaults(func=_show)
    show.add_argument("--quiet", action="store_true", help=QUIET_RESULT_HELP)
    show.set_defaults(silent_result=True)
    lst = sub.add_parser("list", help="names of the shipped platforms",
                         description="Print the names of the platforms shipped with spaceval (usable wherever a "
                                     "platform is named, e.g. in a mission's platforms: block).")
    lst.add_argument("--json", action="store_true", help="machine-readable output")
    lst.set_defaults(func=_list)
    lst.add_argument("--quiet", action="store_true", help=QUIET_RESULT_HELP)
    lst.set_defaults(silent_result=True)
