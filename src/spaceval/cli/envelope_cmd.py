"""``spaceval envelope NAME [--shape S] [--omega-max W] [--plot FILE] [--json]``: control envelopes."""

from __future__ import annotations

import argparse
from typing import Any

from spaceval.cli.output import print_json, print_rows
from spaceval.errors import SpacevalError
from spaceval.geometry import SHAPES, Envelope, Envelopes, compute_envelopes
from spaceval.platforms import load_platform


def envelope_summary(envs: Envelopes, plot: str | None = None) -> dict[str, Any]:
    """Plain data: radii [N, N·m], inscribed polytopes {H, b}, zonotope facet counts."""

    def one(e: Envelope) -> dict[str, Any]:
        return {
            "axes": list(e.labels),
            "radius": e.radius,
            "radius_zonotope": e.radius_zonotope,
            "margin": e.margin,
            "chebyshev_center": e.chebyshev_center,
            "chebyshev_radius": e.chebyshev_radius,
            "zonotope_facets": e.n_facets,
            "zonotope": {"H": e.hrep.H, "b": e.hrep.b},
            "polytope": e.inscribed.as_dict(),
            "shape_vertices": e.shape_vertices,
        }

    f, t = envs.force, envs.torque
    return {
        "platform": envs.platform,
        "shape": f.shape,
        "force_radius": f.radius,
        "torque_radius": t.radius,
        "force_polytope": f.inscribed.as_dict(),
        "torque_polytope": t.inscribed.as_dict(),
        "force_zonotope_facets": f.n_facets,
        "torque_zonotope_facets": t.n_facets,
        "gyroscopic_margin": t.margin,
        "force": one(f),
        "torque": one(t),
        "plot": plot,
    }


def _run(args: argparse.Namespace) -> int:
    p = load_platform(args.name)
    if args.omega_max is not None and args.omega_max < 0:
        raise SpacevalError(f"--omega-max must be non-negative, got {args.omega_max:g}")
    envs = compute_envelopes(p, shape=args.shape, omega_max=args.omega_max)
    plot = None
    if args.plot:
        from matplotlib.figure import Figure

        from spaceval.geometry.plot import draw_envelopes

        try:
            draw_envelopes(envs, Figure(figsize=(11, 5))).savefig(args.plot, dpi=120)
            plot = str(args.plot)
        except (OSError, ValueError) as exc:
            raise SpacevalError(f"cannot write the figure ({exc})", where=args.plot) from None
    d = envelope_summary(envs, plot)
    if args.json:
        print_json(d)
        return 0
    rows = [
        ("platform", envs.platform),
        ("shape", args.shape),
        ("force axes", ", ".join(envs.force.labels)),
        ("force radius", f"{envs.force.radius:.6g} N"),
        ("force zonotope facets", str(envs.force.n_facets)),
        ("force shape facets", str(envs.force.inscribed.n_facets)),
        ("torque axes", ", ".join(envs.torque.labels)),
        ("torque radius", f"{envs.torque.radius:.6g} N·m"),
        ("  zonotope radius", f"{envs.torque.radius_zonotope:.6g} N·m"),
        ("  gyroscopic margin", f"{envs.torque.margin:.6g} N·m"),
        ("torque zonotope facets", str(envs.torque.n_facets)),
        ("torque shape facets", str(envs.torque.inscribed.n_facets)),
    ]
    if plot:
        rows.append(("figure", plot))
    print_rows(rows)
    return 0


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add ``envelope``."""
    p = subparsers.add_parser("envelope", help="force/torque envelopes: zonotope, inscribed ball and shape")
    p.add_argument("name", help="platform name or path to a platform YAML file")
    p.add_argument("--shape", choices=SHAPES, default="cube", help="inscribed polytope (default: cube)")
    p.add_argument("--omega-max", type=float, default=None, metavar="RAD_S",
                   help="shrink the torque radius by max |ω×Jω| over |ω| <= RAD_S")
    p.add_argument("--plot", metavar="FILE", help="save a figure (.png, .pdf, .svg)")
    p.add_argument("--json", action="store_true", help="machine-readable output")
    p.set_defaults(func=_run)
