"""The underwater plan for the robot's own stack: a ROS 2 bag (``nav_msgs/Path`` + a timed trajectory) or CSV.

Bag topics (frame ``map`` for the world, ``base_link`` for the body; ENU/FLU unless NED/FRD is asked for):

===================  ==========================================  =========================================
topic                type                                        content
===================  ==========================================  =========================================
``/plan/path``       ``nav_msgs/msg/Path``                       one message: a pose per knot, each stamped
                                                                 at its knot time
``/plan/trajectory`` ``trajectory_msgs/msg/MultiDOFJointTrajectory``  one message, one point per knot:
                                                                 ``transforms`` = pose, ``velocities`` = body
                                                                 twist [v_B, ω_B], ``time_from_start`` = knot
                                                                 time
``/plan/wrench``     ``geometry_msgs/msg/WrenchStamped``         one per knot at its time: the feed-forward
                                                                 body wrench held from that knot to the next
                                                                 (zero at the last)
===================  ==========================================  =========================================

Stamps are ``t0 + knot time`` (``t0`` default 0). CSV columns: ``t``, ``x y z qw qx qy qz``, body twist
``vx vy vz wx wy wz``, world velocity ``vWx vWy vWz``, wrench ``Fx Fy Fz tx ty tz`` (one row per knot).

Nothing is ever overwritten: an existing CSV file (or anything else at its path) and an existing file or
non-empty directory at a bag's path are refused before any work. The output is written into a hidden
temporary sibling (``.NAME.tmp-<pid>-<random>``) and put in place only when complete, without replacing
anything: a CSV file by a hard link (which fails if the name was taken meanwhile), a bag directory by a rename
(which fails onto a non-empty directory). An interrupted export leaves nothing behind.
"""

from __future__ import annotations

import contextlib
import errno
import math
import os
import secrets
import shutil
import zipfile
from collections.abc import Iterator
from pathlib import Path

import numpy as np

from spaceval.atomic import fsync_file
from spaceval.errors import SpacevalError
from spaceval.models.quaternion import rotate
from spaceval.npzio import open_npz
from spaceval.recordings.bag import MessageFactory, write_messages
from spaceval.recordings.series import body_to_flu, pose_to_enu
from spaceval.trajectory import write_trajectory

FORMATS = ("ros2-bag", "csv")


def plan_arrays(plan_dir: str | Path, frame: str = "enu") -> dict[str, np.ndarray]:
    """Knot times ``t``, poses ``pose`` (n, 7), body twists ``twist`` (n, 6), world velocities ``v_W`` (n, 3)
    and feed-forward wrenches ``wrench`` (n, 6) of the underwater plan in ``plan_dir`` (``underwater_plan.npz``,
    or ``plan/underwater_plan.npz`` of a validate run), in ``frame`` (``enu``: ENU/FLU, ``ned``: NED/FRD)."""
    d = Path(plan_dir)
    if not d.is_dir():
        raise SpacevalError("plan directory not found", where=str(d))
    f = d / "underwater_plan.npz"
    if not f.exists() and (d / "plan" / "underwater_plan.npz").exists():
        f = d / "plan" / "underwater_plan.npz"
    if not f.exists():
        raise SpacevalError("no underwater_plan.npz: run `spaceval map` on the plan directory first", where=str(d))
    try:
        with open_npz(f) as z:
            missing = [k for k in ("t", "states", "inputs") if k not in z.files]
            if missing:
                raise SpacevalError(f"damaged: no array {', '.join(repr(k) for k in missing)}", where=str(f))
            t, s, u = (np.asarray(z[k], float) for k in ("t", "states", "inputs"))
    except (OSError, ValueError, EOFError, zipfile.BadZipFile) as exc:
        raise SpacevalError(f"cannot read ({exc})", where=str(f)) from None
    n = t.shape[0] if t.ndim == 1 else -1
    if n < 1 or s.shape != (n, 13) or u.shape != (n, 6):
        raise SpacevalError(f"damaged: t {t.shape}, states {s.shape}, inputs {u.shape} (expected (n,), (n, 13), "
                            "(n, 6))", where=str(f))
    if not (np.isfinite(t).all() and np.isfinite(s).all() and np.isfinite(u).all()):
        raise SpacevalError("damaged: non-finite values", where=str(f))
    pose, twist, wrench = s[:, 0:7], s[:, 7:13], u
    if frame == "ned":
        pose, twist, wrench = pose_to_enu(pose), body_to_flu(twist), body_to_flu(wrench)
    elif frame != "enu":
        raise SpacevalError(f"unknown frame '{frame}' (expected enu or ned)")
    v_W = np.asarray(rotate(pose[:, 3:7], twist[:, 0:3]))
    return {"t": t, "pose": pose, "twist": twist, "v_W": v_W, "wrench": wrench}


def _cannot_write(exc: OSError, out: Path) -> SpacevalError:
    return SpacevalError(f"cannot write ({exc.strerror or exc})", where=str(out))


def check_new_output(out: str | Path, kind: str = "file") -> Path:
    """Raise unless ``out`` may be created: ``kind`` ``file`` (or ``csv``): nothing at its path; ``ros2-bag``
    (a bag directory): nothing, or an empty directory. Nothing is ever overwritten."""
    if not str(out).strip():
        raise SpacevalError("the output path is empty: give the path to create", where="-o")
    out = Path(out)
    if kind in ("file", "csv"):
        if out.is_dir():
            raise SpacevalError("is a directory: give the name of the file to create", where=str(out))
        if out.exists() or out.is_symlink():
            raise SpacevalError("exists already: spaceval never replaces an existing file (not even one it wrote "
                                "earlier); remove it or choose another name", where=str(out))
    elif out.is_symlink() or (out.exists() and not out.is_dir()):
        raise SpacevalError("exists already (a file): it is never overwritten; choose a new directory name for "
                            "the bag", where=str(out))
    elif out.is_dir() and any(out.iterdir()):
        raise SpacevalError("exists and is not empty: a bag is never written over an existing directory; choose "
                            "a new directory name", where=str(out))
    return out


def _tmp_name(out: Path, suffix: str = "") -> Path:
    return out.parent / f".{out.name}.tmp-{os.getpid()}-{secrets.token_hex(4)}{suffix}"


@contextlib.contextmanager
def new_file(out: str | Path) -> Iterator[Path]:
    """Yield a temporary path beside ``out``; when the block ends normally the file is flushed to disk and
    linked to ``out``, which must not exist (a file that appeared meanwhile is not replaced: the export fails).
    On any failure the temporary file is removed and ``out`` untouched."""
    out = Path(out)
    tmp = _tmp_name(out, out.suffix)
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
        yield tmp
        fsync_file(tmp)
        try:
            os.link(tmp, out)  # atomic, and never onto an existing name
        except FileExistsError:
            raise SpacevalError("appeared while the export was written: not overwritten", where=str(out)) from None
        except OSError as exc:
            if exc.errno not in (errno.EPERM, errno.ENOTSUP, errno.EOPNOTSUPP, errno.EXDEV, errno.EMLINK):
                raise
            check_new_output(out)  # a file system without hard links: check, then rename
            os.rename(tmp, out)
    except OSError as exc:
        raise _cannot_write(exc, out) from None
    finally:
        with contextlib.suppress(FileNotFoundError):
            tmp.unlink()


def export_plan(plan_dir: str | Path, out: str | Path, fmt: str = "ros2-bag", storage: str = "mcap",
                frame: str = "enu", t0: float = 0.0) -> Path:
    """Write the underwater plan of ``plan_dir`` to ``out`` (a new bag directory, or a new CSV file; see the
    module docstring: nothing is overwritten, the output appears complete or not at all)."""
    if fmt not in FORMATS:
        raise SpacevalError(f"unknown export format '{fmt}' (expected one of {', '.join(FORMATS)})")
    if not (math.isfinite(t0) and t0 >= 0):
        raise SpacevalError(f"--t0 must be a finite number ≥ 0, got {t0:g}")
    out = check_new_output(out, fmt)  # before any work
    a = plan_arrays(plan_dir, frame)
    if fmt == "csv":
        cols = {}
        for arr, idx in ((a["pose"], ("x", "y", "z", "qw", "qx", "qy", "qz")),
                         (a["twist"], ("vx", "vy", "vz", "wx", "wy", "wz")),
                         (a["v_W"], ("vWx", "vWy", "vWz")),
                         (a["wrench"], ("Fx", "Fy", "Fz", "tx", "ty", "tz"))):
            for i, c in enumerate(idx):
                cols[c] = arr[:, i]
        with new_file(out) as tmp:
            write_trajectory(tmp, a["t"] + t0, cols)
        return out
    f = MessageFactory()
    T = f.T
    world, body = ("map_ned", "base_link_frd") if frame == "ned" else ("map", "base_link")
    ns = [int(round((t0 + t) * 1e9)) for t in a["t"]]
    poses = [f.pose_stamped(n, world, p) for n, p in zip(ns, a["pose"], strict=True)]
    path_msg = T["nav_msgs/msg/Path"](header=f.header(ns[0], world), poses=poses)
    points = []
    for n, p, tw in zip(ns, a["pose"], a["twist"], strict=True):
        tr = T["geometry_msgs/msg/Transform"](translation=f.vector3(p[0:3]), rotation=f.quaternion(p[3:7]))
        points.append(T["trajectory_msgs/msg/MultiDOFJointTrajectoryPoint"](
            transforms=[tr], velocities=[f.twist(tw)], accelerations=[],
            time_from_start=f.duration(n - ns[0])))
    traj = T["trajectory_msgs/msg/MultiDOFJointTrajectory"](header=f.header(ns[0], world), joint_names=[body],
                                                             points=points)
    msgs = [("/plan/path", "nav_msgs/msg/Path", ns[0], path_msg),
            ("/plan/trajectory", "trajectory_msgs/msg/MultiDOFJointTrajectory", ns[0], traj)]
    msgs += [("/plan/wrench", "geometry_msgs/msg/WrenchStamped", n, f.wrench_stamped(n, body, w))
             for n, w in zip(ns, a["wrench"], strict=True)]
    tmp = _tmp_name(out)
    try:
        tmp.mkdir(parents=True)
        write_messages(tmp / out.name, storage, msgs, f)
        try:
            os.rename(tmp / out.name, out)  # onto nothing or an empty directory; never onto a file or contents
        except (FileExistsError, NotADirectoryError, IsADirectoryError):
            raise SpacevalError("appeared while the export was written: not overwritten", where=str(out)) from None
        except OSError as exc:
            if exc.errno == errno.ENOTEMPTY:
                raise SpacevalError("appeared while the export was written: not overwritten",
                                    where=str(out)) from None
            raise
    except OSError as exc:
        raise _cannot_write(exc, out) from None
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return out
