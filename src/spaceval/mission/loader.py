"""Load and validate a mission file.

Format (see ``missions/planar.yaml`` for a commented example)::

    name: planar
    dimensions: [x, y, yaw]          # pose dimensions the mission plans over (planar: x, y, yaw)
    horizon: 75                      # t_f [s]
    dt: 1.5                          # knot spacing of the planner [s]; horizon/dt must be whole
    regions:
      A: {center: [2.25, -0.5, -pi/2], widths: [0.5, 0.5, pi/4], dims: [x, y, yaw], label: ..., color: ...}
    formula: F[20,25] in(A) & ...    # the task φ
    initial: X0                      # η(0) ∈ X0 (part of the specification: counts in ρ)
    final: Xf                        # η(t_f) ∈ Xf
    workspace: {x: [0, 5], y: [-1, 1]}
    obstacles: [Obj]                 # regions avoided at every time: G[0,t_f] ¬in(Obj)
    platforms: {space: atmos, underwater: bluerov2_heavy}
    planner: {...}                   # see PlannerOptions
    controllers:                     # optional, per run: the controller flown (default: the built-in NMPC)
      underwater: {entry: my_lab.control:make, params: {kp: 2.0}}   # a registered name, module:factory or file.py:factory
      space: {Q: [...12], R: [...6]}  # shorthand: the built-in NMPC's weights (NMPCSettings Q, R, P, P_scale)
    environment:                     # optional: the underwater current's heading and profile (CurrentSpec)
      current: {heading: cross-track, variation: 0.1, periods_s: [30, 120]}

The full specification that the planner satisfies and that ρ is reported for is
``in(X0) ∧ φ ∧ F[t_f,t_f] in(Xf) ∧ G[0,t_f] ¬in(O) ...`` (:attr:`Mission.spec`).
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass, field
from pathlib import Path

from spaceval.errors import SpacevalError
from spaceval.mission.environment import HEADING_MODES, CurrentSpec
from spaceval.platforms.loader import Platform, load_platform
from spaceval.spec.attitude import AttitudeNear, Pointing
from spaceval.spec.formula import (
    ANGLE_DIMS,
    POSE_DIMS,
    STATE_DIMS,
    Always,
    And,
    Eventually,
    Formula,
    InRegion,
    Interval,
    Not,
    Region,
    horizon,
    regions_used,
    widen_for_knots,
)
from spaceval.spec.parser import parse
from spaceval.yamlio import Fields, YamlDoc, load_yaml, parse_yaml

_TOP_FIELDS = {"name", "description", "dimensions", "horizon", "dt", "regions", "formula", "initial", "final",
               "workspace", "obstacles", "platforms", "planner", "wrap_angles", "controllers", "environment"}
#: runs whose NMPC a mission may configure, and the NMPCSettings fields it may set (the weights)
CONTROLLER_ROLES = ("underwater", "space")
_CONTROLLER_FIELDS = {"Q": 12, "R": 6, "P": 12, "P_scale": None}
#: the planner's MILP grows by about this much memory per knot before the solver's own copies (measured with
#: tracemalloc on both shipped missions: 10–20 kB per knot)
BYTES_PER_KNOT = 20e3
MAX_KNOTS = 5000  # ≈ 100 MB of model, several times that in the solver; the missions have 51 and 61 knots
MAX_HORIZON = 3600.0  # [s]: the runs simulate the whole horizon at the plant rate
MAX_WHOLE = 2**31 - 1  # integer options go to the solvers as C ints
_REGION_FIELDS = {"center", "widths", "dims", "label", "color", "point", "attitude"}
# an Euler-angle box on roll or yaw must keep |pitch| ≤ π/2 − this [rad]: at pitch ±π/2 (the ZYX singularity)
# roll and yaw are not separately defined, and near it a small rotation moves them by ~1/cos(pitch) as much
EULER_PITCH_MARGIN = 0.1
_PLANNER_FIELDS = {"c1", "c2", "input_weights", "mode", "input_set", "envelope_shape", "rate_limit",
                   "time_limit", "mip_gap", "solver", "rest_at_start", "rest_at_end", "threads", "alpha_cap",
                   "fuel_mip_gap", "fuel_node_limit", "fuel_time_limit", "sound_between_knots",
                   "rotation_weight"}


@dataclass(frozen=True)
class PlannerOptions:
    """Options of the robust MILP planner (paper eq. 14; weights from the authors' planner)."""

    c1: float = 1e4  # weight of ρ (c1 ≫ α, c1 ≫ c2)
    c2: float = 0.1  # weight of the fuel term J(u)
    input_weights: tuple[float, ...] = (1.0, 1.0, 1.0, 10.0, 10.0, 10.0)  # w_j in J = Σ_k Σ_j w_j |u_kj|
    # 'lexicographic' (default: max ρ, then max α at that ρ — the α* of eq. 13 —, then min fuel at both) or
    # 'weighted' (the single objective of eq. 14, which trades α for fuel)
    mode: str = "lexicographic"
    input_set: str = "envelope"  # 'envelope' (inscribed polytope of the thruster envelope) or 'box'
    envelope_shape: str = "cube"  # inscribed shape when input_set = envelope
    rate_limit: float = math.pi / 8  # |angular rate| bound [rad/s]
    time_limit: float = 120.0  # [s]
    mip_gap: float = 1e-6
    solver: str = "highs"
    rest_at_start: bool = True  # velocities zero at t = 0
    rest_at_end: bool = True  # velocities zero at t = t_f
    threads: int = 0  # 0: solver default
    # Upper bound on α: None (none), a number, or "underwater" = the largest α the mission's underwater
    # platform can reject at every attitude the mission can reach (so that the time scaling of eq. 15 is
    # never empty; see docs/mapping.md), keeping α* ≤ 0.95 × what it can reject at the plan's own attitudes (a
    # margin, so the time scaling stays moderate); {"underwater": f} sets that fraction f ∈ (0, 1]
    alpha_cap: float | str | dict | None = None
    # lexicographic mode: the last stage (min fuel at ρ*, α*) stops at this relative gap or node count — a
    # node limit, unlike a time limit, gives the same plan on every machine — with the time [s] as a safety
    # net; ρ* and α* are proven optimal before it starts
    fuel_mip_gap: float = 0.01
    fuel_node_limit: int = 2000
    # plan for widen_for_knots(spec): G windows widened to whole knot steps, so that the straight-line plan
    # between knots satisfies the mission's specification with the same ρ (convex predicates)
    sound_between_knots: bool = True
    fuel_time_limit: float = 60.0
    # weight of the rotation term Σ_k Δt ‖θ̇_k‖₁ [rad] added to the fuel term J (bounds the plan's total rotation,
    # which J alone does not: a constant-rate turn costs torque only to start and stop); 0: none
    rotation_weight: float = 0.0


@dataclass(frozen=True)
class Mission:
    name: str
    file: str
    dims: tuple[str, ...]
    horizon: float
    dt: float
    regions: dict[str, Region]
    formula_text: str
    formula: Formula
    initial: str | None
    final: str | None
    workspace: dict[str, tuple[float, float]]
    obstacles: tuple[str, ...]
    #: the platforms, resolved once when the mission is loaded (a shipped name or a file relative to the mission's
    #: folder): plan, map, plants, controllers, estimators, judge and campaigns all use these objects
    space: Platform = field(compare=False)
    underwater: Platform = field(compare=False)
    planner: PlannerOptions = field(default_factory=PlannerOptions)
    description: str = ""
    #: the controller per run role (``"underwater"``, ``"space"``): ``{"entry": str, "params": dict, "base_dir":
    #: the mission's folder}`` (the shorthand of NMPC weights becomes the ``nmpc`` entry's params); a role that is
    #: absent flies the built-in NMPC with its defaults (docs/controllers.md)
    controllers: dict[str, dict[str, object]] = field(default_factory=dict)
    #: the underwater current's heading and profile (``environment: current:``; docs/validation.md)
    current: CurrentSpec = field(default_factory=CurrentSpec)

    @property
    def planar(self) -> bool:
        return "z" not in self.dims

    def platform(self, role: str) -> Platform:
        """The mission's ``"space"`` or ``"underwater"`` platform."""
        if role not in ("space", "underwater"):
            raise SpacevalError(f"a platform role is 'space' or 'underwater', not {role!r}")
        return self.space if role == "space" else self.underwater

    @property
    def n_knots(self) -> int:
        return int(round(self.horizon / self.dt)) + 1

    def planning_spec(self, options: PlannerOptions | None = None) -> Formula:
        """The specification the knot planner satisfies: :attr:`spec`, with ``G`` windows widened to whole knot
        steps when ``sound_between_knots`` (see :func:`~spaceval.spec.formula.widen_for_knots`)."""
        o = options or self.planner
        return widen_for_knots(self.spec, self.dt) if o.sound_between_knots else self.spec

    @property
    def spec(self) -> Formula:
        """The full specification: initial region, task, final region and obstacle avoidance."""
        parts: list[Formula] = []
        if self.initial:
            parts.append(InRegion(self.initial))
        parts.append(self.formula)
        if self.final:
            parts.append(Eventually(Interval(self.horizon, self.horizon), InRegion(self.final)))
        for o in self.obstacles:
            parts.append(Always(Interval(0.0, self.horizon), Not(InRegion(o))))
        if len(parts) == 1:
            return parts[0]
        flat: list[Formula] = []
        for p in parts:
            flat.extend(p.args if isinstance(p, And) else (p,))
        return And(tuple(flat))


def load_mission(path: str | Path) -> Mission:
    """Load a mission YAML file; every problem is a :class:`SpacevalError` naming file, line and field."""
    return _build(load_yaml(path))


def parse_mission(text: str, file: str = "<string>") -> Mission:
    return _build(parse_yaml(text, file))


def _build(doc: YamlDoc) -> Mission:
    if not isinstance(doc.data, dict):
        raise SpacevalError("a mission file must be a YAML mapping (name, regions, formula, ...)", where=doc.file)
    top = Fields(doc)
    top.reject_unknown(_TOP_FIELDS)
    name = top.string("name")
    dims = tuple(top.string_list("dimensions"))
    for i, d in enumerate(dims):
        if d not in POSE_DIMS:
            raise top.error(("dimensions", i), f"unknown pose dimension '{d}' (known: {', '.join(POSE_DIMS)})")
    if len(set(dims)) != len(dims):
        raise top.error("dimensions", "dimensions are repeated")
    if not {"x", "y"} <= set(dims):
        raise top.error("dimensions", "a mission plans at least over x and y")
    t_f = top.number("horizon", positive=True)
    if t_f > MAX_HORIZON:
        raise top.error("horizon", f"horizon {t_f:g} s is longer than the supported {MAX_HORIZON:g} s (the runs "
                                   "simulate the whole horizon)")
    dt = top.number("dt", positive=True)
    steps = t_f / dt
    if not math.isfinite(steps) or steps + 1 > MAX_KNOTS:
        gb = (steps + 1) * BYTES_PER_KNOT / 1e9 if math.isfinite(steps) else math.inf
        knots = f"{steps + 1:.0f}" if steps < 1e12 else f"{steps + 1:.3g}"
        raise top.error("dt", f"horizon {t_f:g} s / dt {dt:g} s gives {knots} knots, more than the "
                              f"planner's limit of {MAX_KNOTS}: its MILP alone would need about {gb:.3g} GB "
                              f"({BYTES_PER_KNOT / 1e3:.0f} kB per knot); choose a larger dt")
    if abs(steps - round(steps)) > 1e-9 * max(1.0, steps):
        raise top.error("dt", f"horizon {t_f:g} s is not a whole number of knot steps of {dt:g} s")

    regions = _regions(top, dims)
    formula_text = top.string("formula")
    where = top.doc.where(("formula",))
    wrapped = ANGLE_DIMS if top.boolean("wrap_angles", default=True) else ()
    formula = parse(formula_text, dims=STATE_DIMS, source=where, regions=regions, wrapped=wrapped)
    for r in regions_used(formula):
        if r not in regions:
            raise top.error("formula", f"unknown region '{r}' in in({r}) (defined: {', '.join(regions) or 'none'})")
    hrz = horizon(formula)
    if hrz > t_f + 1e-9:
        warnings.warn(f"{where}: the formula looks {hrz:g} s ahead, past the mission horizon {t_f:g} s",
                      stacklevel=2)

    initial = _region_ref(top, "initial", regions)
    final = _region_ref(top, "final", regions)
    obstacles = tuple(top.string_list("obstacles", default=[]))
    for i, o in enumerate(obstacles):
        if o not in regions:
            raise top.error(("obstacles", i), f"unknown region '{o}' (defined: {', '.join(regions)})")

    workspace: dict[str, tuple[float, float]] = {}
    if top.has("workspace"):
        ws = top.sub("workspace")
        for d in ws.node:
            if d not in dims:
                raise ws.error(d, f"unknown dimension '{d}' (the mission's dimensions: {', '.join(dims)})")
            lo, hi = ws.vector(d, 2)
            if not lo < hi:
                raise ws.error(d, f"workspace bounds must have lower < upper, got [{lo:g}, {hi:g}]")
            workspace[d] = (lo, hi)

    plat = top.sub("platforms")
    plat.reject_unknown({"space", "underwater"})
    base = None if doc.file.startswith("<") else Path(doc.file).resolve().parent
    space = _platform(plat, "space", planar="z" not in dims, base_dir=base)
    underwater = _platform(plat, "underwater", planar="z" not in dims, base_dir=base)

    planner = _planner(top)
    controllers = _controllers(top)
    current = _current(top)
    return Mission(
        name=name, file=doc.file, dims=dims, horizon=t_f, dt=dt, regions=regions, formula_text=formula_text,
        formula=formula, initial=initial, final=final, workspace=workspace, obstacles=obstacles,
        space=space, underwater=underwater, planner=planner,
        description=str(top.raw("description", "")), controllers=controllers, current=current,
    )


def _current(top: Fields) -> CurrentSpec:
    """The optional ``environment: current:`` block (:class:`CurrentSpec`), checked at its lines."""
    if not top.has("environment"):
        return CurrentSpec()
    env = top.sub("environment")
    env.reject_unknown({"current"})
    if not env.has("current"):
        return CurrentSpec()
    c = env.sub("current")
    c.reject_unknown({"heading", "variation", "periods_s", "search_headings"})
    kw: dict[str, object] = {}
    if c.has("heading"):
        h = c.raw("heading")
        if isinstance(h, str):
            if h.strip().lower() not in HEADING_MODES:
                raise c.error("heading", f"expected degrees or one of {', '.join(HEADING_MODES)}, got {h!r}")
            kw["heading"] = h.strip().lower()
        else:
            kw["heading"] = c.number("heading")
    if c.has("variation"):
        kw["variation"] = c.number("variation", nonneg=True)
    if c.has("periods_s"):
        lo, hi = c.vector("periods_s", 2)
        kw["periods_s"] = (lo, hi)
    if c.has("search_headings"):
        kw["search_headings"] = _whole(c, "search_headings", 8)
    try:
        return CurrentSpec(**kw)  # type: ignore[arg-type]
    except SpacevalError as exc:
        raise c.error(exc.where or "current", exc.message) from None


def _controllers(top: Fields) -> dict[str, dict[str, object]]:
    """The optional ``controllers`` block: per run role ``{entry, params}`` or the shorthand of the built-in NMPC's
    weights (Q (12) ≥ 0, R (6) > 0, P (12) ≥ 0, P_scale > 0). The built-in's weights are checked here, so that a
    bad value is an error at its line, not inside a run; a plugin's entry is resolved by ``spec check`` and before
    any run (its parameters are plain data: numbers, strings, lists, mappings)."""
    if not top.has("controllers"):
        return {}
    c = top.sub("controllers")
    c.reject_unknown(set(CONTROLLER_ROLES))
    base = None if top.doc.file.startswith("<") else str(Path(top.doc.file).resolve().parent)
    out: dict[str, dict[str, object]] = {}
    for role in CONTROLLER_ROLES:
        if not c.has(role):
            continue
        r = c.sub(role)
        if r.has("entry") or r.has("params"):
            r.reject_unknown({"entry", "params"})
            entry = r.string("entry", "nmpc").strip()
            if not entry:
                raise r.error("entry", "the controller entry is empty (a registered name, module:factory or "
                                       "file.py:factory)")
            params: dict[str, object] = {}
            if r.has("params"):
                p = r.sub("params")
                params = _nmpc_weights(p, strict=False) if entry == "nmpc" else _plain_params(p)
            out[role] = {"entry": entry, "params": params, "base_dir": base}
            continue
        r.reject_unknown(set(_CONTROLLER_FIELDS) | {"entry", "params"})
        out[role] = {"entry": "nmpc", "params": _nmpc_weights(r, strict=True), "base_dir": base}
    return out


def _nmpc_weights(r: Fields, strict: bool) -> dict[str, object]:
    """The built-in NMPC's weights of a ``controllers`` entry, checked (other NMPCSettings fields pass through
    unless ``strict``: the controller checks them when it is built)."""
    vals: dict[str, object] = {}
    for key, n in _CONTROLLER_FIELDS.items():
        if not r.has(key):
            continue
        if n is None:
            vals[key] = r.number(key, positive=True, maximum=1e6)
            continue
        v = r.vector(key, n)
        if key == "R" and any(not x > 0 for x in v):
            raise r.error(key, "input weights R must be positive")
        if any(x < 0 or not math.isfinite(x) for x in v):
            raise r.error(key, f"weights {key} must be finite and non-negative")
        vals[key] = tuple(v)
    if not strict:
        for key in r.node:
            if key not in vals:
                vals[key] = _plain_value(r, key, r.raw(key))
    return vals


def _plain_params(p: Fields) -> dict[str, object]:
    return {str(k): _plain_value(p, k, p.raw(k)) for k in p.node}


def _plain_value(f: Fields, key: object, v: object) -> object:
    """A parameter value as plain data; non-finite numbers are refused at their line."""
    if isinstance(v, bool) or v is None or isinstance(v, str):
        return v
    if isinstance(v, (int, float)):
        if not math.isfinite(float(v)):
            raise f.error(key, f"parameter {key} is {v}: not a finite number")
        return v
    if isinstance(v, list):
        return [_plain_value(f, key, x) for x in v]
    if isinstance(v, dict):
        return {str(k): _plain_value(f, key, x) for k, x in v.items()}
    raise f.error(key, f"parameter {key} is not plain data (numbers, strings, lists, mappings)")


def _platform(plat: Fields, role: str, planar: bool, base_dir: Path | None) -> Platform:
    """The platform of ``role`` (space or underwater): a shipped name or a file (relative to the mission's folder
    ``base_dir``), loaded and checked now: it must load, be of that kind, and a 3-D mission needs a 3-D space
    platform (plan and validate would fail on it later)."""
    name = plat.string(role)
    try:
        p = load_platform(name, base_dir=base_dir)
    except SpacevalError as exc:
        raise plat.error(role, exc.message if exc.where is None else f"invalid platform file: {exc}") from None
    if p.kind != role:
        raise plat.error(role, f"platform '{name}' is {'an' if p.kind == 'underwater' else 'a'} {p.kind} platform, not "
                              f"{'an' if role == 'underwater' else 'a'} {role} one")
    if role == "space" and p.planar and not planar:
        raise plat.error(role, f"platform '{name}' is planar but the mission plans in 3-D (dimensions include z)")
    return p


def _color(r: Fields, key: str) -> str:
    c = r.raw(key, "")
    if c == "":
        return ""
    from matplotlib.colors import is_color_like

    if not isinstance(c, str) or not is_color_like(c):
        raise r.error(key, f"not a colour Matplotlib knows: {c!r} (e.g. tab:red, lightgray, '#1f77b4')")
    return c


def _regions(top: Fields, dims: tuple[str, ...]) -> dict[str, Region]:
    regs = top.sub("regions")
    wrap_default = top.boolean("wrap_angles", default=True)
    out: dict[str, Region] = {}
    for rname in regs.node:
        if not rname.isidentifier():
            raise regs.error(rname, f"region name '{rname}' must be a name (letters, digits, _)")
        r = regs.sub(rname)
        r.reject_unknown(_REGION_FIELDS)
        attitude = _attitude_conditions(r)
        rdims = tuple(r.string_list("dims", default=[] if attitude and not r.has("center") else list(dims)))
        if not rdims and not attitude:
            raise r.error("dims", "a region constrains at least one dimension")
        if len(set(rdims)) != len(rdims):
            raise r.error("dims", "dimensions are repeated")
        for i, d in enumerate(rdims):
            if d not in dims:
                raise r.error(("dims", i), f"unknown dimension '{d}' (the mission's dimensions: {', '.join(dims)})")
        center = r.vector("center", len(rdims)) if rdims or r.has("center") else []
        widths = r.vector("widths", len(rdims)) if rdims or r.has("widths") else []
        for i, w in enumerate(widths):
            if not w > 0:
                raise r.error(("widths", i), f"region width must be positive, got {w:g}")
        out[rname] = Region(
            name=rname, dims=rdims, center=tuple(center), widths=tuple(widths),
            label=str(r.raw("label", "")), color=_color(r, "color"),
            # pitch ∈ [−π/2, π/2] is not a circular coordinate (roll and yaw are)
            wrap=tuple(wrap_default and d in ANGLE_DIMS and d != "pitch" for d in rdims),
            attitude=attitude,
        )
        _check_euler_box(r, out[rname], dims)
    if not out:
        raise top.error("regions", "at least one region is needed")
    return out


def _attitude_conditions(r: Fields) -> tuple:
    """The region's ``point:`` and ``attitude:`` conditions as predicates of :mod:`spaceval.spec.attitude`."""
    out = []
    if r.has("point"):
        p = r.sub("point")
        p.reject_unknown({"axis", "dir", "at", "angle"})
        if p.has("dir") == p.has("at"):
            raise p.error((), "a pointing condition needs exactly one of dir (a world direction) or at (a world "
                          "point)")
        at = p.has("at")
        axis = p.vector("axis", 3, [1.0, 0.0, 0.0])
        target = p.vector("at" if at else "dir", 3)
        angle = p.number("angle", positive=True)
        try:
            out.append(Pointing.make(axis, target, angle, at))
        except SpacevalError as exc:
            raise p.error("angle" if "angle" in exc.message else ("axis" if "axis" in exc.message else
                          ("at" if at else "dir")), exc.message) from None
    if r.has("attitude"):
        a = r.sub("attitude")
        a.reject_unknown({"q", "angle"})
        q = a.vector("q", 4)
        angle = a.number("angle", positive=True)
        try:
            out.append(AttitudeNear.make(q, angle))
        except SpacevalError as exc:
            raise a.error("angle" if "angle" in exc.message else "q", exc.message) from None
    return tuple(out)


def _check_euler_box(r: Fields, region: Region, dims: tuple[str, ...]) -> None:
    """Refuse an Euler-angle box where the mission could put it at its singularity (see
    :data:`EULER_PITCH_MARGIN`): in a mission that moves pitch, a box on roll or yaw must bound pitch away from
    ±π/2; a planar (yaw-only) mission never leaves pitch = 0."""
    if "pitch" not in dims:
        return
    bad = [d for d in ("roll", "yaw") if d in region.dims]
    if not bad:
        return
    lim = math.pi / 2 - EULER_PITCH_MARGIN
    hint = ("roll and yaw are not defined at pitch ±π/2 (the ZYX Euler singularity); bound pitch to "
            f"|pitch| ≤ π/2 − {EULER_PITCH_MARGIN:g}, or state the attitude on SO(3) instead: "
            "point: {axis: [1, 0, 0], dir: [dx, dy, dz], angle: θ} or attitude: {q: [qw, qx, qy, qz], angle: θ}")
    if "pitch" not in region.dims:
        raise r.error("dims", f"region '{region.name}' boxes {', '.join(bad)} without bounding pitch: {hint}")
    i = region.dims.index("pitch")
    lo, hi = region.lower[i], region.upper[i]
    if lo < -lim or hi > lim:
        raise r.error("center", f"region '{region.name}' boxes {', '.join(bad)} at pitch ∈ [{lo:.4g}, {hi:.4g}] "
                      f"rad, which reaches the singularity band |pitch| > {lim:.4g}: {hint}")


def _region_ref(top: Fields, key: str, regions: dict[str, Region]) -> str | None:
    if not top.has(key):
        return None
    name = top.string(key)
    if name not in regions:
        raise top.error(key, f"unknown region '{name}' (defined: {', '.join(regions)})")
    return name


def _whole(p: Fields, key: str, default: int) -> int:
    v = p.raw(key, default)
    if not isinstance(v, int) or isinstance(v, bool) or not 0 <= v <= MAX_WHOLE:
        raise p.error(key, f"expected a whole number in [0, {MAX_WHOLE}]")
    return v


def _planner(top: Fields) -> PlannerOptions:
    if not top.has("planner"):
        return PlannerOptions()
    p = top.sub("planner")
    p.reject_unknown(_PLANNER_FIELDS)
    d = PlannerOptions()
    mode = p.string("mode", d.mode)
    if mode not in ("weighted", "lexicographic"):
        raise p.error("mode", f"unknown mode '{mode}' (use weighted or lexicographic)")
    input_set = p.string("input_set", d.input_set)
    if input_set not in ("envelope", "box"):
        raise p.error("input_set", f"unknown input set '{input_set}' (use envelope or box)")
    shape = p.string("envelope_shape", d.envelope_shape)
    if shape not in ("cube", "octahedron", "icosahedron"):
        raise p.error("envelope_shape", f"unknown shape '{shape}' (use cube, octahedron or icosahedron)")
    solver = p.string("solver", d.solver)
    if solver not in ("highs", "gurobi", "scip"):
        raise p.error("solver", f"unknown solver '{solver}' (use highs, gurobi or scip)")
    weights = tuple(p.vector("input_weights", 6, list(d.input_weights)))
    if any(w < 0 for w in weights):
        raise p.error("input_weights", "weights must be non-negative")
    threads = _whole(p, "threads", d.threads)
    cap = p.raw("alpha_cap", None)
    if isinstance(cap, dict):  # {underwater: f}: f × what the underwater robot can reject (docs/planner.md)
        c = p.sub("alpha_cap")
        c.reject_unknown({"underwater"})
        cap = {"underwater": c.number("underwater", positive=True, maximum=1.0)}
    elif cap is not None and cap != "underwater":
        cap = p.number("alpha_cap", positive=True)
    return PlannerOptions(
        alpha_cap=cap,
        fuel_mip_gap=p.number("fuel_mip_gap", d.fuel_mip_gap, nonneg=True, maximum=1.0),
        fuel_time_limit=p.number("fuel_time_limit", d.fuel_time_limit, positive=True, maximum=1e6),
        fuel_node_limit=_whole(p, "fuel_node_limit", d.fuel_node_limit),
        sound_between_knots=p.boolean("sound_between_knots", d.sound_between_knots),
        rotation_weight=p.number("rotation_weight", d.rotation_weight, nonneg=True),
        c1=p.number("c1", d.c1, positive=True, maximum=1e8), c2=p.number("c2", d.c2, nonneg=True, maximum=1e8),
        input_weights=weights,
        mode=mode, input_set=input_set, envelope_shape=shape,
        rate_limit=p.number("rate_limit", d.rate_limit, positive=True),
        time_limit=p.number("time_limit", d.time_limit, positive=True, maximum=1e6),
        mip_gap=p.number("mip_gap", d.mip_gap, nonneg=True, maximum=1.0), solver=solver,
        rest_at_start=p.boolean("rest_at_start", d.rest_at_start), rest_at_end=p.boolean("rest_at_end", d.rest_at_end),
        threads=threads,
    )
