"""Platform data files (YAML) → :class:`Platform`.

A platform is data, not code: ``spaceval/platforms/data/NAME.yaml`` (shipped: ``atmos``, ``cubesat``,
``bluerov2_heavy``) or any YAML file with the same schema, given by its path. Every validation error is a
:class:`~spaceval.errors.SpacevalError` naming file, line and field.

Schema (SI units, FLU body frame; see the shipped files for commented examples)::

    name: str                      # optional, defaults to the file stem
    kind: space | underwater
    planar: bool                   # optional (false); planar platforms act in (Fx, Fy, τz) only
    description: str               # optional
    sources: [str, ...]            # optional, references for the numbers
    rigid_body: {mass: kg, inertia: [Jxx, Jyy, Jzz] or 3×3 (kg·m²)}
    thrusters:                     # one mapping per thruster
      - {name: str (optional), position: [x, y, z] (m), direction: unit [x, y, z], min: N, max: N}
    limits:
      U: [Ū (6)] | {lower: [6], upper: [6]}   # box of body wrenches [F_B (N), τ_B (N·m)]
      D: [D̄ (6)] | {lower: [6], upper: [6]}   # disturbance box [F_d (N, W), τ_d (N·m, B)]
    hydro:                         # underwater only
      {added_mass: [6] or 6×6, linear_damping: [6], quadratic_damping: [6], displaced_volume: m³,
       water_density: kg/m³, gravity: m/s² (optional, 9.81), r_g: [3] m, r_b: [3] m}
    orbit: {altitude: m, mu: m³/s² (optional), earth_radius: m (optional)}   # space, optional
    px4: {thrust_scale: [3] N, torque_scale: [3] N·m}   # optional: the wrench of a setpoint of 1 per FRD axis
    ardusub:                       # optional: ArduSub's RC override normalisation (spaceval.platforms.ardusub)
      {channels: {AXIS: RC channel}, pwm: {min, neutral, max} µs,
       motors: [{output, sense: ±1, mix: {AXIS: factor}}] per thruster, mixer_groups: [[AXIS, ...], ...],
       full_stick: {AXIS: [6] N, N·m} (checked against the rest),
       thruster_curve: {deadband: µs, forward: [[µs, N], ...], reverse: [[µs, N], ...]}}
"""

from __future__ import annotations

import contextlib
import contextvars
import dataclasses
import hashlib
import logging
from collections.abc import Iterator
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

import numpy as np

from spaceval.conventions import WRENCH_AXES
from spaceval.errors import SpacevalError
from spaceval.models.params import STANDARD_GRAVITY, HydroParams, OrbitParams, RigidBodyParams
from spaceval.yamlio import Fields, YamlDoc, parse_yaml, read_text, to_number

WRENCH_LABELS: tuple[str, ...] = WRENCH_AXES
KINDS = ("space", "underwater")
#: ArduSub's six motion axes, in the order of :mod:`spaceval.platforms.ardusub`'s arrays
ARDUSUB_AXES = ("forward", "lateral", "throttle", "roll", "pitch", "yaw")
UNIT_TOL = 1e-6  # allowed | ||direction|| − 1 |


@dataclass(frozen=True)
class Thrusters:
    """Thruster layout in the body frame (FLU).

    ``positions`` (m×3) [m] and unit thrust ``directions`` (m×3); per-thruster force limits ``min`` and
    ``max`` (m,) [N] (one-directional thrusters: min = 0; two-directional: min < 0).
    """

    positions: np.ndarray
    directions: np.ndarray
    min: np.ndarray
    max: np.ndarray
    names: tuple[str, ...] = ()

    @property
    def count(self) -> int:
        """Number of thrusters m."""
        return int(self.positions.shape[0])

    def allocation_matrix(self) -> np.ndarray:
        """G (6×m): body wrench [F_B (N); τ_B (N·m)] = G μ for thrust magnitudes μ [N]."""
        torques = np.cross(self.positions, self.directions)
        return np.vstack([self.directions.T, torques.T])


@dataclass(frozen=True)
class PlatformId:
    """Which platform a run used, exactly: its ``name``, the resolved absolute ``file`` it was read from, the
    SHA-256 of that file's bytes, and whether it is one of the shipped files."""

    name: str
    file: str
    sha256: str
    shipped: bool = False

    def as_dict(self) -> dict[str, object]:
        return {"name": self.name, "file": self.file, "sha256": self.sha256, "shipped": self.shipped}


@dataclass(frozen=True, eq=False)
class ArduSubMap:
    """A platform's ArduSub normalisation (the file's ``ardusub`` block; docs/platforms.md), axes in the order
    :data:`ARDUSUB_AXES`: the RC ``channels`` (1-based), the PWM range ``pwm_min < pwm_neutral < pwm_max`` [µs]
    (symmetric), per platform thruster its servo ``outputs``, ``sense`` (+1: a PWM above neutral pushes along
    its direction) and ``mix`` (m×6: the factor of each axis' stick in its output), the mixer ``groups`` (axis
    indices scaled together), ``full_stick`` (6×6: column j the FLU body wrench [N, N·m] of full positive stick
    on axis j alone, as the file states it and the loader checks it), and the thruster curve: no thrust within
    ``deadband_us`` of neutral, then ``forward`` / ``reverse`` (k×2: µs from neutral, thrust [N] ≥ 0) along
    the thruster's strong and weak side."""

    channels: tuple[int, ...]
    pwm_min: float
    pwm_neutral: float
    pwm_max: float
    full_stick: np.ndarray
    groups: tuple[tuple[int, ...], ...]
    outputs: tuple[int, ...]
    sense: np.ndarray
    mix: np.ndarray
    deadband_us: float
    forward: np.ndarray
    reverse: np.ndarray

    @property
    def span_us(self) -> float:
        """µs from neutral to full stick (and to a thruster's full output)."""
        return self.pwm_max - self.pwm_neutral


@dataclass(frozen=True, eq=False)
class Platform:
    """A robot platform: rigid body, thrusters, wrench limits U, disturbance box D (SI, FLU).

    ``U`` and ``D`` are boxes ``(lower, upper)`` of 6-vectors ordered [Fx, Fy, Fz, τx, τy, τz]
    (N, N·m); ``G`` is the 6×m allocation matrix ``[directions; positions × directions]``.
    ``hydro`` is set for underwater platforms, ``orbit`` (optionally) for space ones. ``planar``
    platforms act only on the wrench components ``wrench_axes`` = (Fx, Fy, τz). ``file`` is the resolved
    absolute path of the data file and ``sha256`` the digest of its bytes (:attr:`identity`); the input set the
    robot can really produce is U ∩ the thrusters' wrench zonotope (:func:`spaceval.geometry.input_polytope`).
    Platforms compare by identity (they hold arrays); compare ``identity`` for "the same file".
    """

    name: str
    kind: str
    rigid_body: RigidBodyParams
    thrusters: Thrusters
    G: np.ndarray
    U: tuple[np.ndarray, np.ndarray]
    D: tuple[np.ndarray, np.ndarray]
    planar: bool = False
    hydro: HydroParams | None = None
    orbit: OrbitParams | None = None
    description: str = ""
    sources: tuple[str, ...] = ()
    file: str = ""
    sha256: str = ""
    #: PX4's normalisation ``(thrust_scale (3) [N], torque_scale (3) [N·m])``: a thrust (torque) setpoint of 1 on
    #: an FRD body axis is this force (torque); None: derived from the thrusters (:attr:`setpoint_scales`)
    px4: tuple[np.ndarray, np.ndarray] | None = None
    #: ArduSub's RC override normalisation (the file's ``ardusub`` block), None without one
    ardusub: ArduSubMap | None = None

    @property
    def axis_reach(self) -> tuple[np.ndarray, np.ndarray]:
        """``(lowest (6), highest (6))`` wrench the thrusters produce on each axis alone [N, N·m]: per component
        ``j``, the sums over thrusters of ``min`` / ``max`` of ``G_jk μ_k`` over ``μ_k ∈ [min_k, max_k]``."""
        lo, hi = self.thrusters.min, self.thrusters.max
        a, b = self.G * lo, self.G * hi
        return np.minimum(a, b).sum(axis=1), np.maximum(a, b).sum(axis=1)

    @property
    def setpoint_scales(self) -> tuple[np.ndarray, np.ndarray]:
        """``(thrust (3), torque (3))`` [N, N·m] per FRD axis that PX4's normalised setpoints are multiples of:
        the file's ``px4`` block, else what the thrusters reach alone on each axis (the smaller of the two
        directions; 1 on an axis they cannot act on)."""
        if self.px4 is not None:
            return self.px4
        lo, hi = self.axis_reach
        reach = np.minimum(-lo, hi)
        reach = np.where(reach > 1e-9, reach, 1.0)
        return reach[0:3], reach[3:6]

    @property
    def identity(self) -> PlatformId:
        """Name, resolved file and content hash (what summaries, mappings, plans and campaign rows record)."""
        shipped = bool(self.file) and Path(self.file).parent == data_dir().resolve()
        return PlatformId(self.name, self.file, self.sha256, shipped)

    @property
    def wrench_axes(self) -> tuple[int, ...]:
        """Indices into [Fx, Fy, Fz, τx, τy, τz] the platform controls: (0, 1, 5) if planar, else all six."""
        return (0, 1, 5) if self.planar else (0, 1, 2, 3, 4, 5)

    @property
    def force_axes(self) -> tuple[int, ...]:
        """Force components used for the force envelope: (0, 1) if planar, else (0, 1, 2)."""
        return (0, 1) if self.planar else (0, 1, 2)

    @property
    def torque_axes(self) -> tuple[int, ...]:
        """Wrench indices of the torque envelope: (5,) (τz) if planar, else (3, 4, 5)."""
        return (5,) if self.planar else (3, 4, 5)

    @property
    def U_bar(self) -> np.ndarray:
        """Half-widths of U (6,) [N, N·m] (for the symmetric boxes of the paper)."""
        return 0.5 * (self.U[1] - self.U[0])

    @property
    def D_bar(self) -> np.ndarray:
        """Half-widths of D (6,) [N, N·m]."""
        return 0.5 * (self.D[1] - self.D[0])


def data_dir() -> Path:
    """Folder of the shipped platform files."""
    return Path(str(resources.files("spaceval.platforms") / "data"))


def list_platforms() -> list[str]:
    """Names of the shipped platforms (the YAML file stems), sorted."""
    return sorted(p.stem for p in data_dir().glob("*.yaml"))


def resolve_platform_file(name_or_path: str | Path, base_dir: str | Path | None = None) -> Path:
    """The YAML file of a shipped platform name, or of a path (absolute, or relative to ``base_dir`` — a
    mission file's folder — when given, else to the working directory), resolved to an absolute path.

    A string is a path if it ends in ``.yaml``/``.yml`` or contains a path separator; otherwise it is a shipped
    name. Raises :class:`SpacevalError` for a missing file or an unknown name (listing the known ones).
    """
    s = str(name_or_path)
    if s.endswith((".yaml", ".yml")) or "/" in s or "\\" in s or isinstance(name_or_path, Path):
        p = Path(s).expanduser()
        if not p.is_absolute() and base_dir is not None:
            p = Path(base_dir) / p
        if not p.is_file():
            rel = f" (relative to {base_dir})" if base_dir is not None and not Path(s).is_absolute() else ""
            raise SpacevalError(f"platform file not found{rel}", where=str(p))
        return p.resolve()
    cand = data_dir() / f"{s}.yaml"
    if not cand.is_file():
        known = ", ".join(list_platforms())
        raise SpacevalError(f"unknown platform '{s}' (known: {known}; or give a path to a YAML file, e.g. "
                            f"./{s}.yaml)")
    return cand.resolve()


def load_platform(name_or_path: str | Path, base_dir: str | Path | None = None) -> Platform:
    """Load a platform by shipped name (``atmos``, ``cubesat``, ``bluerov2_heavy``) or YAML path (relative paths
    from ``base_dir`` when given: :func:`resolve_platform_file`). The platform records its resolved file and the
    SHA-256 of the bytes it was built from (:attr:`Platform.identity`).

    Raises :class:`SpacevalError` naming file, line and field on any invalid content.
    """
    path = resolve_platform_file(name_or_path, base_dir)
    text = read_text(path)
    raw = path.read_bytes()
    if raw.decode("utf-8-sig", errors="replace") != text:
        raise SpacevalError("the file changed while it was read", where=str(path))
    p = platform_from_doc(parse_yaml(text, file=str(path)), default_name=path.stem)
    return dataclasses.replace(p, sha256=hashlib.sha256(raw).hexdigest())


def file_sha256(path: str | Path) -> str:
    """SHA-256 of a file's bytes (hex); '' if it cannot be read."""
    try:
        return hashlib.sha256(Path(path).read_bytes()).hexdigest()
    except OSError:
        return ""


#: inside :func:`accept_platform_changes`: the list that records platform files accepted although they changed
_ACCEPTED: contextvars.ContextVar[list[str] | None] = contextvars.ContextVar("accepted_platform_changes",
                                                                              default=None)


@contextlib.contextmanager
def accept_platform_changes() -> Iterator[list[str]]:
    """Within this block :func:`check_platform_unchanged` accepts a platform file whose content changed since the
    plan or mapping was made (``--accept-changed``): it logs a warning and appends the file to the yielded list
    instead of refusing. Another platform name is refused all the same; what the plan's numbers depend on is
    re-checked by recomputation (certification, mapping) by the caller."""
    accepted: list[str] = []
    token = _ACCEPTED.set(accepted)
    try:
        yield accepted
    finally:
        _ACCEPTED.reset(token)


def check_platform_unchanged(recorded: dict | PlatformId | None, platform: Platform, what: str,
                             where: str | None = None) -> None:
    """Refuse (:class:`SpacevalError`) when ``recorded`` — the platform identity a plan, mapping or run recorded
    — is not ``platform``'s: another name, or the same file whose content changed since (SHA-256; accepted and
    recorded inside :func:`accept_platform_changes`). An old record without a hash is checked by name only."""
    if recorded is None:
        return
    rec = recorded.as_dict() if isinstance(recorded, PlatformId) else dict(recorded)
    ident = platform.identity
    if rec.get("name") not in (None, ident.name):
        raise SpacevalError(f"the {what} was made for platform '{rec.get('name')}', the mission's is "
                            f"'{ident.name}' ({ident.file}): plan (map) it again", where=where)
    sha = rec.get("sha256")
    if sha and ident.sha256 and sha != ident.sha256:
        accepted = _ACCEPTED.get()
        if accepted is not None:
            logging.getLogger(__name__).warning(
                "%s: platform file %s changed since the %s was made (SHA-256 %s… then, %s… now): accepted "
                "(--accept-changed)", where or what, ident.file, what, str(sha)[:12], ident.sha256[:12])
            if str(ident.file) not in accepted:
                accepted.append(str(ident.file))
            return
        raise SpacevalError(f"platform file {ident.file} changed since the {what} was made (SHA-256 "
                            f"{str(sha)[:12]}… then, {ident.sha256[:12]}… now): plan (map) it again, or restore the "
                            "file", where=where)


def _matrix3(f: Fields, key: str) -> np.ndarray:
    raw = f.raw(key)
    if isinstance(raw, list) and raw and all(isinstance(r, list) for r in raw):
        if len(raw) != 3:
            raise f.error(key, f"expected 3 rows, got {len(raw)}")
        rows = []
        for i in range(3):
            row = raw[i]
            if len(row) != 3:
                raise f.error((key, i), f"expected 3 numbers, got {len(row)}")
            rows.append(_numbers(f, (key, i), row))
        return np.array(rows)
    return np.diag(f.vector(key, 3))


def _numbers(f: Fields, path: tuple, values: list) -> list[float]:
    out = []
    for j, v in enumerate(values):
        try:
            out.append(to_number(v))
        except ValueError as exc:
            raise f.error((*path, j), str(exc)) from None
    return out


def _box(f: Fields, key: str, n: int = 6) -> tuple[np.ndarray, np.ndarray]:
    raw = f.raw(key)
    if isinstance(raw, list):
        half = np.array(f.vector(key, n))
        if np.any(half < 0):
            i = int(np.argmax(half < 0))
            raise f.error((key, i), f"half-width must be non-negative, got {half[i]:g}")
        return -half, half
    if isinstance(raw, dict):
        sub = f.sub(key)
        sub.reject_unknown({"lower", "upper"})
        lo = np.array(sub.vector("lower", n))
        hi = np.array(sub.vector("upper", n))
        bad = np.nonzero(lo > hi)[0]
        if bad.size:
            i = int(bad[0])
            raise sub.error(("lower", i), f"lower bound {lo[i]:g} exceeds upper bound {hi[i]:g}")
        return lo, hi
    raise f.error(key, "expected a list of 6 half-widths or a mapping {lower, upper}")


def _rigid_body(f: Fields) -> RigidBodyParams:
    rb = f.sub("rigid_body")
    rb.reject_unknown({"mass", "inertia"})
    mass = rb.number("mass", positive=True)
    J = _matrix3(rb, "inertia")
    if not np.allclose(J, J.T, atol=1e-12):
        raise rb.error("inertia", "inertia must be symmetric")
    if np.linalg.eigvalsh(J).min() <= 0:
        raise rb.error("inertia", "inertia must be positive definite (all principal moments > 0)")
    return RigidBodyParams(mass=mass, inertia=J)


def _thrusters(f: Fields, planar: bool) -> Thrusters:
    raw = f.raw("thrusters")
    if not isinstance(raw, list) or not raw:
        raise f.error("thrusters", "expected a non-empty list of thrusters")
    pos, dirs, lo, hi, names = [], [], [], [], []
    for i in range(len(raw)):
        t = Fields(f.doc, (*f.path, "thrusters", i))
        t.reject_unknown({"name", "position", "direction", "min", "max"})
        names.append(t.string("name", f"T{i + 1}"))
        p = np.array(t.vector("position", 3))
        d = np.array(t.vector("direction", 3))
        nd = float(np.linalg.norm(d))
        if abs(nd - 1.0) > UNIT_TOL:
            raise t.error("direction", f"direction must be a unit vector, its norm is {nd:.6g}")
        if planar and abs(d[2]) > UNIT_TOL:
            raise t.error("direction", "a planar platform's thrusters must push in the x-y plane (z = 0)")
        mn = t.number("min")
        mx = t.number("max")
        if mn > mx:
            raise t.error("min", f"min {mn:g} N exceeds max {mx:g} N")
        if mn > 0 or mx < 0:
            raise t.error("min", f"limits [{mn:g}, {mx:g}] N must contain 0 (a thruster can be off)")
        pos.append(p)
        dirs.append(d / nd)
        lo.append(mn)
        hi.append(mx)
    return Thrusters(
        positions=np.array(pos),
        directions=np.array(dirs),
        min=np.array(lo),
        max=np.array(hi),
        names=tuple(names),
    )


def _hydro(f: Fields, mass: float) -> HydroParams:
    h = f.sub("hydro")
    h.reject_unknown(
        {
            "added_mass",
            "linear_damping",
            "quadratic_damping",
            "displaced_volume",
            "water_density",
            "gravity",
            "r_g",
            "r_b",
        }
    )
    raw_ma = h.raw("added_mass")
    if isinstance(raw_ma, list) and raw_ma and all(isinstance(r, list) for r in raw_ma):
        if len(raw_ma) != 6 or any(len(r) != 6 for r in raw_ma):
            raise h.error("added_mass", "expected a 6-vector or a 6×6 matrix")
        MA = np.array([_numbers(h, ("added_mass", i), r) for i, r in enumerate(raw_ma)])
    else:
        MA = np.diag(h.vector("added_mass", 6))
    if not np.allclose(MA, MA.T) or np.linalg.eigvalsh(0.5 * (MA + MA.T)).min() < -1e-12:
        raise h.error("added_mass", "added mass must be symmetric positive semidefinite")
    lin = np.array(h.vector("linear_damping", 6))
    quad = np.array(h.vector("quadratic_damping", 6))
    for key, arr in (("linear_damping", lin), ("quadratic_damping", quad)):
        if np.any(arr < 0):
            i = int(np.argmax(arr < 0))
            raise h.error((key, i), f"damping coefficients must be non-negative, got {arr[i]:g}")
    vol = h.number("displaced_volume", positive=True)
    rho = h.number("water_density", positive=True)
    g = h.number("gravity", STANDARD_GRAVITY, positive=True)
    r_g = np.array(h.vector("r_g", 3))
    r_b = np.array(h.vector("r_b", 3))
    return HydroParams(
        added_mass=MA,
        linear_damping=lin,
        quadratic_damping=quad,
        weight=mass * g,
        buoyancy=rho * g * vol,
        r_g=r_g,
        r_b=r_b,
    )


def _orbit(f: Fields) -> OrbitParams:
    o = f.sub("orbit")
    o.reject_unknown({"altitude", "mu", "earth_radius"})
    defaults = OrbitParams()
    return OrbitParams(
        altitude=o.number("altitude", nonneg=True),
        mu=o.number("mu", defaults.mu, positive=True),
        earth_radius=o.number("earth_radius", defaults.earth_radius, positive=True),
    )


def _curve(f: Fields, key: str, deadband: float, span: float) -> np.ndarray:
    """A thruster curve side: pairs [µs from neutral, N], µs strictly increasing in (deadband, span] and ending at
    span, thrust ≥ 0 and non-decreasing, positive at full output."""
    raw = f.raw(key)
    if not isinstance(raw, list) or not raw:
        raise f.error(key, "expected a list of [µs from neutral, thrust N] pairs")
    rows = []
    for i, pair in enumerate(raw):
        if not isinstance(pair, list) or len(pair) != 2:
            raise f.error((key, i), "expected a pair [µs from neutral, thrust N]")
        rows.append(_numbers(f, (key, i), pair))
    c = np.array(rows)
    for i in range(len(c)):
        us, n = c[i]
        lo = deadband if i == 0 else c[i - 1, 0]
        if not us > lo:
            raise f.error((key, i, 0), f"{us:g} µs must exceed {'the deadband' if i == 0 else 'the point before'} "
                                       f"({lo:g} µs)")
        if us > span:
            raise f.error((key, i, 0), f"{us:g} µs is beyond full output ({span:g} µs from neutral)")
        if n < 0 or (i > 0 and n < c[i - 1, 1]):
            raise f.error((key, i, 1), f"thrust {n:g} N must be non-negative and not below the point before")
    if c[-1, 0] != span:
        raise f.error(key, f"the curve must end at full output ({span:g} µs from neutral), it ends at "
                           f"{c[-1, 0]:g} µs")
    if not c[-1, 1] > 0:
        raise f.error((key, len(c) - 1, 1), "the thrust at full output must be positive")
    return c


def _ardusub(f: Fields, thr: Thrusters) -> ArduSubMap:
    """The ``ardusub`` block (see :class:`ArduSubMap`)."""
    a = f.sub("ardusub")
    a.reject_unknown({"channels", "pwm", "full_stick", "mixer_groups", "motors", "thruster_curve"})
    axes = set(ARDUSUB_AXES)
    ch = a.sub("channels")
    ch.reject_unknown(axes)
    channels = []
    for ax in ARDUSUB_AXES:
        v = ch.number(ax)
        if v != int(v) or not 1 <= v <= 18:
            raise ch.error(ax, f"an RC channel is a whole number in [1, 18] (RC_CHANNELS_OVERRIDE), got {v:g}")
        if int(v) in channels:
            raise ch.error(ax, f"RC channel {int(v)} is already {ARDUSUB_AXES[channels.index(int(v))]}'s")
        channels.append(int(v))
    pw = a.sub("pwm")
    pw.reject_unknown({"min", "neutral", "max"})
    lo, mid, hi = (pw.number(k, positive=True) for k in ("min", "neutral", "max"))
    if not lo < mid < hi:
        raise pw.error("neutral", f"expected min < neutral < max, got {lo:g}, {mid:g}, {hi:g} µs")
    if abs((hi - mid) - (mid - lo)) > 1e-9:
        raise pw.error("max", f"the range must be symmetric about neutral (ArduSub's outputs are neutral ± the "
                              f"same span): {mid - lo:g} µs below, {hi - mid:g} µs above")
    fs = a.sub("full_stick")
    fs.reject_unknown(axes)
    M = np.array([fs.vector(ax, 6) for ax in ARDUSUB_AXES]).T
    if np.linalg.cond(M) > 1e8:
        raise a.error("full_stick", "the six axes' full-stick wrenches are not independent (the matrix is "
                                    "singular): a wrench could not be turned into sticks")
    groups_raw = a.raw("mixer_groups", [])
    if not isinstance(groups_raw, list):
        raise a.error("mixer_groups", "expected a list of lists of axis names")
    groups, seen = [], set()
    for i, g in enumerate(groups_raw):
        if not isinstance(g, list) or not g or not all(isinstance(n, str) for n in g):
            raise a.error(("mixer_groups", i), "expected a non-empty list of axis names")
        for j, n in enumerate(g):
            if n not in axes:
                raise a.error(("mixer_groups", i, j), f"unknown axis '{n}' (axes: {', '.join(ARDUSUB_AXES)})")
            if n in seen:
                raise a.error(("mixer_groups", i, j), f"axis '{n}' is in two groups")
            seen.add(n)
        groups.append(tuple(ARDUSUB_AXES.index(n) for n in g))
    mo = a.raw("motors")
    if not isinstance(mo, list) or len(mo) != thr.count:
        raise a.error("motors", f"expected one entry {{output, sense, mix}} per thruster ({thr.count})")
    outputs, sense, mix = [], [], []
    for i in range(len(mo)):
        m = Fields(a.doc, (*a.path, "motors", i))
        m.reject_unknown({"output", "sense", "mix"})
        o = m.number("output")
        if o != int(o) or not 1 <= o <= 32:
            raise m.error("output", f"a servo output is a whole number in [1, 32], got {o:g}")
        if int(o) in outputs:
            raise m.error("output", f"servo output {int(o)} drives thruster {outputs.index(int(o)) + 1} already")
        s_ = m.number("sense")
        if s_ not in (1.0, -1.0):
            raise m.error("sense", f"expected 1 or -1, got {s_:g}")
        outputs.append(int(o))
        sense.append(s_)
        mx = m.sub("mix")
        mx.reject_unknown(axes)
        row = []
        for ax in ARDUSUB_AXES:
            v = mx.number(ax, 0.0)
            if not -1.0 <= v <= 1.0:
                raise mx.error(ax, f"a mix factor is in [-1, 1], got {v:g}")
            row.append(v)
        mix.append(row)
    F = np.array(mix)
    if np.linalg.matrix_rank(F) < 6:
        raise a.error("motors", "the motors' mixes do not act on all six axes independently (rank "
                                f"{np.linalg.matrix_rank(F)} < 6)")
    tc = a.sub("thruster_curve")
    tc.reject_unknown({"deadband", "forward", "reverse"})
    span = hi - mid
    db = tc.number("deadband", nonneg=True)
    if not db < span:
        raise tc.error("deadband", f"the deadband ({db:g} µs) must be below full output ({span:g} µs)")
    amap = ArduSubMap(tuple(channels), lo, mid, hi, M, tuple(groups), tuple(outputs), np.array(sense), F, db,
                      _curve(tc, "forward", db, span), _curve(tc, "reverse", db, span))
    from spaceval.platforms.ardusub import mixer_full_stick

    got = mixer_full_stick(amap, thr.allocation_matrix())
    tol = 1e-3 * max(1.0, float(np.abs(got).max()))
    for j, ax in enumerate(ARDUSUB_AXES):
        if np.max(np.abs(got[:, j] - M[:, j])) > tol:
            raise fs.error(ax, f"full stick on {ax} gives {np.round(got[:, j], 3).tolist()} through the motors, the "
                               f"curve and the thrusters, not {M[:, j].tolist()}")
    return amap


def platform_from_doc(doc: YamlDoc, default_name: str = "platform") -> Platform:
    """Validate a parsed platform YAML document and build the :class:`Platform`."""
    f = Fields(doc)
    f.reject_unknown(
        {"name", "kind", "planar", "description", "sources", "rigid_body", "thrusters", "limits", "hydro", "orbit",
         "px4", "ardusub"}
    )
    name = f.string("name", default_name)
    kind = f.string("kind")
    if kind not in KINDS:
        raise f.error("kind", f"unknown kind '{kind}' (expected one of: {', '.join(KINDS)})")
    planar = f.boolean("planar", False)
    description = f.string("description", "")
    sources = tuple(f.string_list("sources", []))
    rb = _rigid_body(f)
    thr = _thrusters(f, planar)
    lim = f.sub("limits")
    lim.reject_unknown({"U", "D"})
    U = _box(lim, "U")
    D = _box(lim, "D")
    hydro = None
    if kind == "underwater":
        hydro = _hydro(f, rb.mass)
    elif f.has("hydro"):
        raise f.error("hydro", "a space platform has no hydrodynamic block")
    orbit = None
    if f.has("orbit"):
        if kind != "space":
            raise f.error("orbit", "only space platforms have an orbit block")
        orbit = _orbit(f)
    px4 = None
    if f.has("px4"):
        x = f.sub("px4")
        x.reject_unknown({"thrust_scale", "torque_scale"})
        scales = []
        for key in ("thrust_scale", "torque_scale"):
            v = np.array(x.vector(key, 3))
            if np.any(~(v > 0)) or not np.all(np.isfinite(v)):
                raise x.error(key, "setpoint scales must be positive finite numbers (N or N·m per unit setpoint)")
            scales.append(v)
        px4 = (scales[0], scales[1])
    ardusub = _ardusub(f, thr) if f.has("ardusub") else None
    G = thr.allocation_matrix()
    return Platform(
        name=name,
        kind=kind,
        rigid_body=rb,
        thrusters=thr,
        G=G,
        U=U,
        D=D,
        planar=planar,
        hydro=hydro,
        orbit=orbit,
        description=description.strip(),
        sources=sources,
        file=str(Path(doc.file).resolve()) if doc.file and not doc.file.startswith("<") else doc.file,
        px4=px4,
        ardusub=ardusub,
    )
