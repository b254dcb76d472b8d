"""``spaceval envelope NAME [--shape S] [--omega-max W] [--plot FILE] [--json]``: control envelopes."""

from __future__ import annotations

import argparse
from typing import Any

from spaceval.cli.args import real
from spaceval.cli.output import QUIET_RESULT_HELP, print_json, print_rows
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
    from spaceval.recordings.export import check_new_output, new_file

    if args.plot:
        check_new_output(args.plot)  # a new file: an existing one is never overwritten
    p = load_platform(args.name)
    envs = compute_envelopes(p, shape=args.shape, omega_max=args.omega_max)
    plot = None
    if args.plot:
        from matplotlib.figure import Figure

        from spaceval.geometry.plot import draw_envelopes

        for e in (envs.force, envs.torque):
            rank = e.hrep.rank
            if rank < e.zonotope.dim:
                raise SpacevalError(
                    f"cannot plot: the {e.kind} envelope of '{envs.platform}' is degenerate (the thrusters span "
                    f"{rank} of its {e.zonotope.dim} axes {', '.join(e.labels)}; inscribed radius "
                    f"{e.radius:g})", where=p.file or args.name)
        try:
            with new_file(args.plot) as tmp:  # the figure appears complete or not at all, over nothing
                draw_envelopes(envs, Figure(figsize=(11, 5))).savefig(tmp, dpi=120)
            plot = str(args.plot)
        except ValueError as exc:  # e.g. an unknown image format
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
    p = subparsers.add_parser("envelope", help="force/torque envelopes: zonotope, inscribed ball and shape",
                              description="Compute a platform's control envelopes from its thrusters: the force and "
                                          "torque zonotopes (the wrenches the thrusters can produce), the largest "
                                          "inscribed ball and the inscribed cube, octahedron or icosahedron used as "
                                          "the planner's input set U_spL (--shape); with --omega-max the torque "
                                          "radius is shrunk by the gyroscopic term max |ω×Jω| over |ω| ≤ "
                                          "--omega-max. --plot writes a figure (a new file: an "
                                          "existing one is refused). docs/platforms.md.")
    p.add_argument("name", help="platform name or path to a platform YAML file")
    p.add_argument("--shape", choices=SHAPES, default="cube", help="inscribed polytope (default: cube)")
    p.add_argument("--omega-max", type=real(0.0, 1e3), default=None, metavar="RAD_S",
                   help="shrink the torque radius by max |ω×Jω| over |ω| <= RAD_S")
    p.add_argument("--plot", metavar="FILE", help="save a figure (.png, .pdf, .svg) to this new file")
    p.add_argument("--json", action="store_true", help="machine-readable output")
    p.set_defaults(func=_run)
    p.add_argument("--quiet", action="store_true", help=QUIET_RESULT_HELP)
    p.set_defaults(silent_result=True)
