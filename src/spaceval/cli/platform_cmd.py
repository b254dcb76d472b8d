"""``spaceval platform show NAME [--json]`` and ``spaceval platform list``: platform data and derived numbers."""

from __future__ import annotations

import argparse
import re
from pathlib import Path
from typing import Any

import numpy as np

from spaceval.cli.output import QUIET_RESULT_HELP, print_json, print_rows
from spaceval.geometry import box_scale, unproducible_axes
from spaceval.platforms import WRENCH_LABELS, Platform, list_platforms, load_platform
from spaceval.platforms.loader import ARDUSUB_AXES


def wrench_range(p: Platform) -> dict[str, list[float]]:
    """Per wrench component, the [min, max] the thrusters can produce alone on that axis [N, N·m]."""
    lo, hi = p.axis_reach
    return {lab: [float(lo[i]), float(hi[i])] for i, lab in enumerate(WRENCH_LABELS)}


_KEY = re.compile(r"\[([A-Za-z0-9_.+-]+)\]")


def cited_sources(p: Platform, block: str, key: str) -> list[str]:
    """The sources the platform file cites for ``block.key`` (e.g. ``ardusub.thruster_curve``): the citation keys
    (``[T200]``) in the comment lines just above the key and on its line, each resolved to its entry in the file's
    ``sources`` list or, failing that, to its definition among the file's comments (a comment line ``#  [KEY] text``
    and the more deeply indented comment lines after it) — the shipped files' convention (docs/platforms.md).
    Keys that resolve to nothing are returned as they are; no keys: an empty list."""
    if not p.file or not Path(p.file).is_file():
        return []
    lines = Path(p.file).read_text(encoding="utf-8").splitlines()
    start = next((i for i, line in enumerate(lines) if re.match(rf"{re.escape(block)}\s*:", line)), None)
    at = None if start is None else next((i for i in range(start + 1, len(lines))
                                          if re.match(rf"\s+{re.escape(key)}\s*:", lines[i])), None)
    if at is None:
        return []
    said = [lines[at].partition("#")[2]]
    i = at - 1
    while i > start and lines[i].lstrip().startswith("#"):
        said.append(lines[i])
        i -= 1
    keys = list(dict.fromkeys(k for text in said for k in _KEY.findall(text)))
    out = []
    for k in keys:
        entry = next((e for e in p.sources if e.lstrip().startswith(f"[{k}]")), None)
        out.append(entry or _comment_definition(lines, k) or f"[{k}]")
    return out


def _comment_definition(lines: list[str], key: str) -> str | None:
    for i, line in enumerate(lines):
        m = re.match(rf"#(\s+)\[{re.escape(key)}\]\s+(.*)", line)
        if m is None:
            continue
        text, indent = [m.group(2).strip()], len(m.group(1))
        for nxt in lines[i + 1:]:
            c = re.match(r"#(\s+)(\S.*)", nxt)
            if c is None or len(c.group(1)) <= indent or _KEY.match(c.group(2)):
                break
            text.append(c.group(2).strip())
        return f"[{key}] " + " ".join(text)
    return None


def ardusub_summary(p: Platform) -> dict[str, Any] | None:
    """The platform's ``ardusub`` block (None without one): RC channel and full-stick body wrench [N, N·m, FLU] per
    axis, the PWM range [µs], the mixer (groups, per thruster its servo output, sense and mix) and the thruster
    curve ([µs from neutral, N] per side, its deadband, its full output and the sources the file cites for it)."""
    m = p.ardusub
    if m is None:
        return None
    return {
        "axes": {ax: {"channel": m.channels[j], "full_stick": m.full_stick[:, j].tolist()}
                 for j, ax in enumerate(ARDUSUB_AXES)},
        "pwm": {"min": m.pwm_min, "neutral": m.pwm_neutral, "max": m.pwm_max},
        "mixer_groups": [[ARDUSUB_AXES[j] for j in g] for g in m.groups],
        "motors": [{"thruster": p.thrusters.names[i], "output": m.outputs[i], "sense": int(m.sense[i]),
                    "mix": {ax: float(m.mix[i, j]) for j, ax in enumerate(ARDUSUB_AXES) if m.mix[i, j] != 0}}
                   for i in range(p.thrusters.count)],
        "thruster_curve": {"deadband_us": m.deadband_us, "forward": m.forward.tolist(), "reverse": m.reverse.tolist(),
                           "full_output": [float(m.forward[-1, 1]), float(m.reverse[-1, 1])],
                           "sources": cited_sources(p, "ardusub", "thruster_curve")},
    }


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
    if p.ardusub is not None:
        d["ardusub"] = ardusub_summary(p)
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
    if "ardusub" in d:
        _print_ardusub(d["ardusub"])


def _print_ardusub(a: dict[str, Any]) -> None:
    pw, tc = a["pwm"], a["thruster_curve"]
    print()
    print(f"ArduSub (RC_CHANNELS_OVERRIDE in MANUAL; docs/platforms.md): PWM {pw['min']:g} / {pw['neutral']:g} / "
          f"{pw['max']:g} µs (min / neutral / max)")
    print(f"{'axis':<9} {'RC ch':>5}   full-stick wrench alone {'[Fx, Fy, Fz, τx, τy, τz]':<30} [N, N·m, FLU]")
    for ax, v in a["axes"].items():
        print(f"{ax:<9} {v['channel']:>5}   {_vec(v['full_stick'], '{:8.3f}')}")
    print("mixer groups: " + "; ".join(", ".join(g) for g in a["mixer_groups"]) + " (each scaled by its largest mix)")
    print(f"{'thruster':<8}  {'output':>6}  {'sense':>5}  mix")
    for mo in a["motors"]:
        mix = ", ".join(f"{ax} {v:+g}" for ax, v in mo["mix"].items())
        print(f"{mo['thruster']:<8}  {mo['output']:>6}  {mo['sense']:>+5d}  {mix}")
    print(f"thruster curve: no thrust within ±{tc['deadband_us']:g} µs of neutral, {len(tc['forward'])} / "
          f"{len(tc['reverse'])} points to {tc['full_output'][0]:g} N forward / {tc['full_output'][1]:g} N reverse "
          "at full output")
    for src in tc["sources"] or ["not stated in the platform file"]:
        print(f"  source: {src}")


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
                                      "the thrusters can produce; for a platform with an ardusub block, its RC "
                                      "channels, PWM range, full-stick wrench per axis, mixer and thruster curve with "
                                      "the sources the file cites for it.")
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
