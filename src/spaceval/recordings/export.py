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
"""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np

from spaceval.errors import SpacevalError
from spaceval.models.quaternion import rotate
from spaceval.recordings.bag import MessageFactory, write_messages
from spaceval.recordings.series import body_to_flu, pose_to_enu
from spaceval.trajectory import write_trajectory

FORMATS = ("ros2-bag", "csv")


def plan_arrays(plan_dir: str | Path, frame: str = "enu") -> dict[str, np.ndarray]:
    """Knot times ``t``, poses ``pose`` (n, 7), body twists ``twist`` (n, 6), world velocities ``v_W`` (n, 3)
    and feed-forward wrenches ``wrench`` (n, 6) of the underwater plan in ``plan_dir`` (``underwater_plan.npz``,
    or ``plan/underwater_plan.npz`` of a validate run), in ``frame`` (``enu``: ENU/FLU, ``ned``: NED/FRD)."""
    d = Path(plan_dir)
    f = d / "underwater_plan.npz"
    if not f.exists() and (d / "plan" / "underwater_plan.npz").exists():
        f = d / "plan" / "underwater_plan.npz"
    if not f.exists():
        raise SpacevalError("no underwater_plan.npz: run `spaceval map` on the plan directory first", where=str(d))
    with np.load(f, allow_pickle=False) as z:
        t, s, u = z["t"], z["states"], z["inputs"]
    pose, twist, wrench = s[:, 0:7], s[:, 7:13], u
    if frame == "ned":
        pose, twist, wrench = pose_to_enu(pose), body_to_flu(twist), body_to_flu(wrench)
    elif frame != "enu":
        raise SpacevalError(f"unknown frame '{frame}' (expected enu or ned)")
    v_W = np.asarray(rotate(pose[:, 3:7], twist[:, 0:3]))
    return {"t": t, "pose": pose, "twist": twist, "v_W": v_W, "wrench": wrench}


def export_plan(plan_dir: str | Path, out: str | Path, fmt: str = "ros2-bag", storage: str = "mcap",
                frame: str = "enu", t0: float = 0.0) -> Path:
    """Write the underwater plan of ``plan_dir`` to ``out`` (a new bag directory, or a CSV file)."""
    if fmt not in FORMATS:
        raise SpacevalError(f"unknown export format '{fmt}' (expected one of {', '.join(FORMATS)})")
    if t0 < 0:
        raise SpacevalError(f"--t0 must be ≥ 0, got {t0:g}")
    a = plan_arrays(plan_dir, frame)
    out = Path(out)
    if fmt == "csv":
        cols = {}
        for name, arr, idx in (("pose", a["pose"], ("x", "y", "z", "qw", "qx", "qy", "qz")),
                               ("twist", a["twist"], ("vx", "vy", "vz", "wx", "wy", "wz")),
                               ("v_W", a["v_W"], ("vWx", "vWy", "vWz")),
                               ("wrench", a["wrench"], ("Fx", "Fy", "Fz", "tx", "ty", "tz"))):
            del name
            for i, c in enumerate(idx):
                cols[c] = arr[:, i]
        tmp = out.with_name(f".{out.name}.tmp")
        write_trajectory(tmp, a["t"] + t0, cols)
        tmp.replace(out)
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
    if out.exists():
        raise SpacevalError("exists already; bags are never overwritten", where=str(out))
    tmp = out.with_name(f".{out.name}.tmp")
    try:
        tmp.mkdir(parents=True)
    except FileExistsError:
        raise SpacevalError(f"{tmp.name} exists: another export is running or was interrupted",
                            where=str(out)) from None
    try:
        write_messages(tmp / out.name, storage, msgs, f)
        (tmp / out.name).rename(out)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return out
