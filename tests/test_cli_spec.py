"""`spaceval spec check|robustness` on the shipped missions, and the bad-input catalogue (exit 2, one line)."""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

import numpy as np
import pytest

from spaceval.cli import main
from spaceval.trajectory import write_trajectory

ROOT = Path(__file__).resolve().parents[1]
PLANAR = ROOT / "missions" / "planar.yaml"
INSPECTION = ROOT / "missions" / "inspection3d.yaml"


def run(capsys, *argv: str) -> tuple[int, str, str]:
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


@pytest.mark.parametrize("mission", [PLANAR, INSPECTION])
def test_spec_check_json(capsys, mission: Path) -> None:
    code, out, err = run(capsys, "spec", "check", str(mission), "--json")
    assert code == 0, err
    data = json.loads(out)
    assert {"formula", "horizon", "regions"} <= data.keys()
    assert data["horizon"] == {"planar": 75.0, "inspection3d": 90.0}[data["mission"]]
    names = {r["name"] for r in data["regions"]}
    assert names >= {"X0"}


def test_spec_check_text_shows_full_spec(capsys) -> None:
    code, out, _ = run(capsys, "spec", "check", str(PLANAR))
    assert code == 0
    assert "in(X0) & F[20,25] in(A) & F[0,37] in(B) & (G[50,55] in(C1) | G[50,55] in(C2)) & F[75,75] in(Xf)" in out


def planar_trajectory(path: Path, *, miss_a: bool = False) -> Path:
    """Piecewise-linear waypoints through the region centres at the right times (rho = 0.25 by hand)."""
    wp = [  # t, x, y, yaw
        (0, 1.5, 0.0, 0.0), (10, 2.0, 0.5, -math.pi / 2), (20, 2.25, -0.5, -math.pi / 2),
        (25, 2.25, -0.5, -math.pi / 2), (50, 3.0, 0.5, math.pi / 2), (55, 3.0, 0.5, math.pi / 2),
        (75, 4.0, 0.0, 0.0),
    ]
    if miss_a:
        wp[2] = (20, 2.25, 0.4, -math.pi / 2)
        wp[3] = (25, 2.25, 0.4, -math.pi / 2)
    w = np.array(wp, dtype=float)
    t = np.arange(0, 75.0001, 0.1)
    cols = {n: np.interp(t, w[:, 0], w[:, i + 1]) for i, n in enumerate(["x", "y", "yaw"])}
    write_trajectory(path, t, cols)
    return path


def test_spec_robustness_on_a_satisfying_trajectory(capsys, tmp_path: Path) -> None:
    traj = planar_trajectory(tmp_path / "ok.csv")
    code, out, err = run(capsys, "spec", "robustness", str(PLANAR), "--trajectory", str(traj), "--json")
    assert code == 0, err
    data = json.loads(out)
    assert data["satisfied"] is True
    assert data["rho"] == pytest.approx(0.25, abs=1e-9)  # capped by the half-widths at the centres
    assert set(data["critical"]) >= {"formula", "time", "value"}
    code, out, _ = run(capsys, "spec", "robustness", str(PLANAR), "--trajectory", str(traj))
    assert "satisfied" in out and "decided by" in out


def test_spec_robustness_on_a_violating_trajectory_names_the_culprit(capsys, tmp_path: Path) -> None:
    traj = planar_trajectory(tmp_path / "bad.csv", miss_a=True)
    code, out, _ = run(capsys, "spec", "robustness", str(PLANAR), "--trajectory", str(traj), "--json")
    assert code == 0
    data = json.loads(out)
    assert data["satisfied"] is False
    assert data["rho"] == pytest.approx(-0.65, abs=1e-6)  # y = 0.4 vs A's upper face y <= -0.25
    assert data["critical"]["formula"] == "in(A)"
    assert data["critical"]["face"].startswith("y <=")


MISSION_OK = PLANAR.read_text()


def _bad_mission(tmp_path: Path, text: str) -> str:
    p = tmp_path / "m.yaml"
    p.write_text(text)
    return str(p)


@pytest.mark.parametrize(
    ("edit", "fragments"),
    [
        (lambda s: s.replace("F[20,25] in(A)", "F[20,25] in(Q)"), ["unknown region 'Q'", "field formula"]),
        (lambda s: s.replace("F[20,25] in(A)", "F[20,25] speed >= 1"), ["unknown dimension 'speed'"]),
        (lambda s: s.replace("F[20,25]", "F[25,20]"), ["lower bound > upper bound", "column 2"]),
        (lambda s: s.replace("F[20,25]", "F[-2,25]"), ["negative bound"]),
        (lambda s: s.replace("(G[50,55]", "((G[50,55]"), ["never closed"]),
        (lambda s: s.replace("formula: F[20,25]", "formula: ''\nx_: F[20,25]"), ["unknown field"]),
        (lambda s: s.replace("formula: F[20,25] in(A) & F[0,37] in(B) & (G[50,55] in(C1) | G[50,55] in(C2))",
                             "formula: '   '"), ["expected a non-empty string", "field formula"]),
        (lambda s: s.replace("widths: [0.5, 0.5, pi/4], label: A", "widths: [0.5, -0.5, pi/4], label: A"),
         ["field regions.A.widths[1]", "width must be positive"]),
        (lambda s: s.replace("widths: [0.5, 0.5, pi/4], label: A", "widths: [0.5, 0, pi/4], label: A"),
         ["width must be positive"]),
        (lambda s: s.replace("horizon: 75", "horizon: [75]"), ["field horizon", "expected a number"]),
        (lambda s: s.replace("horizon: 75", "horizon: seventy"), ["field horizon"]),
        (lambda s: s.replace("dt: 1.5", "dt: 1.7"), ["not a whole number of knot steps"]),
        (lambda s: s.replace("horizon: 75          # t_f [s] (paper)\n", ""), ["field horizon", "missing required field"]),
        (lambda s: s.replace("regions:\n", "regions:\n  bad: [1, 2\n"), ["YAML syntax error"]),
        (lambda s: s.replace("initial: X0", "initial: X9"), ["unknown region 'X9'", "field initial"]),
        (lambda s: s.replace("space: atmos", "space: 3"), ["field platforms.space"]),
        (lambda s: s.replace("dimensions: [x, y, yaw]", "dimensions: [x, y, heading]"), ["unknown pose dimension"]),
        (lambda s: s.replace("mode: weighted", "") + "  mode: sometimes\n", ["unknown mode 'sometimes'"]),
    ],
)
def test_bad_mission_gives_exit_2_and_one_line(capsys, tmp_path: Path, edit, fragments) -> None:
    text = edit(MISSION_OK)
    assert text != MISSION_OK
    code, out, err = run(capsys, "spec", "check", _bad_mission(tmp_path, text))
    assert code == 2
    assert out == ""
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("spaceval: error: "), err
    assert "Traceback" not in err
    for frag in fragments:
        assert frag in err, err
    assert "m.yaml" in err


def test_yaml_error_names_its_line(capsys, tmp_path: Path) -> None:
    text = MISSION_OK.replace("regions:\n", "regions:\n  bad: [1, 2\n")
    line = text.splitlines().index("  bad: [1, 2") + 1
    code, _, err = run(capsys, "spec", "check", _bad_mission(tmp_path, text))
    assert code == 2
    assert f"line {line})" in err or f"m.yaml:{line}:" in err, err


def test_field_error_names_its_line(capsys, tmp_path: Path) -> None:
    text = MISSION_OK.replace("widths: [0.5, 0.5, pi/4], label: A", "widths: [0.5, -0.5, pi/4], label: A")
    line = next(i for i, s in enumerate(text.splitlines(), 1) if "-0.5, pi/4], label: A" in s)
    code, _, err = run(capsys, "spec", "check", _bad_mission(tmp_path, text))
    assert code == 2 and f"m.yaml:{line}:" in err


def test_interval_past_horizon_is_a_warning(capsys, tmp_path: Path) -> None:
    text = MISSION_OK.replace("F[0,37] in(B)", "F[0,80] in(B)")
    code, _, err = run(capsys, "spec", "check", _bad_mission(tmp_path, text))
    assert code == 0
    assert "warning" in err and "past the mission horizon" in err


def test_missing_mission_file(capsys, tmp_path: Path) -> None:
    code, _, err = run(capsys, "spec", "check", str(tmp_path / "nope.yaml"))
    assert code == 2 and "file not found" in err


@pytest.mark.parametrize(
    ("csv", "fragment"),
    [
        ("t,x,y\n0,1,0\n1,1,0\n", "missing column 'yaw'"),
        ("x,y,yaw\n0,1,0\n", "no 't' column"),
        ("t,x,y,yaw\n0,1,0,0\n0,1,0,0\n", "time is not increasing"),
        ("t,x,y,yaw\n0,1,0,0\n1,nan,0,0\n", "NaN"),
        ("t,x,y,yaw\n0,1,0,0\n1,abc,0,0\n", "'abc' is not a number"),
        ("t,x,y,yaw\n0,1,0\n", "expected 4 values, got 3"),
        ("", "empty"),
    ],
)
def test_bad_trajectory_csv(capsys, tmp_path: Path, csv: str, fragment: str) -> None:
    p = tmp_path / "traj.csv"
    p.write_text(csv)
    code, out, err = run(capsys, "spec", "robustness", str(PLANAR), "--trajectory", str(p))
    assert code == 2 and out == ""
    assert fragment in err and "traj.csv" in err, err
    assert len(err.strip().splitlines()) == 1


def test_short_trajectory_warns(capsys, tmp_path: Path) -> None:
    p = tmp_path / "short.csv"
    write_trajectory(p, np.array([0.0, 1.0]), {"x": np.array([1.5, 1.5]), "y": np.zeros(2), "yaw": np.zeros(2)})
    code, out, _ = run(capsys, "spec", "robustness", str(PLANAR), "--trajectory", str(p), "--json")
    assert code == 0 and "warning" in json.loads(out)


def test_help_on_every_subcommand(capsys) -> None:
    for argv in (["--help"], ["spec", "--help"], ["spec", "check", "--help"], ["spec", "robustness", "--help"]):
        with pytest.raises(SystemExit) as ei:
            main(argv)
        assert ei.value.code == 0
        assert "usage" in capsys.readouterr().out


# --- formulas: hygiene at the column; recordings: clock origin, --at, point windows, the boundary -----------


@pytest.mark.parametrize(
    ("edit", "fragments"),
    [
        (lambda s: s.replace("F[20,25] in(A)", "F[20,25] in(Q)"), ["unknown region 'Q'", "column 13"]),
        (lambda s: s.replace("F[20,25] in(A)", "F[20,25] yaw >= 1"), ["comparison on the angle 'yaw'", "column 10"]),
        (lambda s: s.replace("F[20,25] in(A)", "F[20,25] 1e999*x >= 0"), ["'1e999' is not finite"]),
        (lambda s: s.replace("formula: F[20,25] in(A)", "formula: F[20,25] " + "!" * 64 + "in(A)"),
         ["nested too deeply"]),
        (lambda s: s.replace("formula: F[20,25] in(A)", "formula: " + "(" * 1000 + "in(A)" + ")" * 1000),
         ["nested too deeply"]),
    ],
)
def test_formula_hygiene_in_a_mission(capsys, tmp_path: Path, edit, fragments) -> None:
    code, out, err = run(capsys, "spec", "check", _bad_mission(tmp_path, edit(MISSION_OK)))
    assert code == 2 and out == "" and "Traceback" not in err
    assert len(err.strip().splitlines()) == 1 and "field formula" in err
    for frag in fragments:
        assert frag in err, err


def test_angle_comparison_is_accepted_when_angles_are_not_wrapped(capsys, tmp_path: Path) -> None:
    text = MISSION_OK.replace("F[20,25] in(A)", "F[20,25] yaw >= 1") + "wrap_angles: false\n"
    code, out, err = run(capsys, "spec", "check", _bad_mission(tmp_path, text), "--json")
    assert code == 0, err
    assert "F[20,25] (yaw >= 1)" in json.loads(out)["task"]


def _write_csv(path: Path, stamps: list[str], cols: dict[str, np.ndarray]) -> Path:
    rows = [",".join([s, *(repr(float(v[i])) for v in cols.values())]) for i, s in enumerate(stamps)]
    path.write_text("t," + ",".join(cols) + "\n" + "\n".join(rows) + "\n")
    return path


def _uneven_planar(tmp_path: Path, sec0: int, name: str) -> Path:
    """The hand-made planar trajectory on an uneven ~120 Hz clock with no sample at 75 s, stamped from sec0."""
    rng = np.random.default_rng(7)
    ns = np.concatenate([[0], np.cumsum(rng.integers(6_000_000, 11_000_000, 9000))])
    ns = ns[ns <= 75_500_000_000]
    ns = ns[np.abs(ns - 75_000_000_000) > 1_000_000]  # nothing within 1 ms of t_f
    t = ns * 1e-9
    wp = np.array([(0, 1.5, 0.0, 0.0), (10, 2.0, 0.5, -math.pi / 2), (20, 2.25, -0.5, -math.pi / 2),
                   (25, 2.25, -0.5, -math.pi / 2), (50, 3.0, 0.5, math.pi / 2), (55, 3.0, 0.5, math.pi / 2),
                   (75, 4.0, 0.0, 0.0), (76, 4.0, 0.0, 0.0)])
    cols = {n: np.interp(t, wp[:, 0], wp[:, i + 1]) for i, n in enumerate(["x", "y", "yaw"])}
    stamps = [f"{sec0 + n // 10**9}.{n % 10**9:09d}" for n in ns.tolist()]
    return _write_csv(tmp_path / name, stamps, cols)


def test_recording_at_epoch_scale_equals_the_zero_based_one(capsys, tmp_path: Path) -> None:
    results = []
    for sec0, name in ((0, "zero.csv"), (1_700_000_000, "epoch.csv")):
        traj = _uneven_planar(tmp_path, sec0, name)
        code, out, err = run(capsys, "spec", "robustness", str(PLANAR), "-t", str(traj), "--json")
        assert code == 0, err
        results.append(json.loads(out))
    a, b = results
    assert a["rho"] == b["rho"] and a["satisfaction"] == b["satisfaction"] == "satisfied"
    assert a["rho"] == pytest.approx(0.25, abs=1e-3)  # F[75,75] in(Xf) is interpolated between samples
    assert a["critical"]["offset"] == b["critical"]["offset"] and a["critical"]["formula"] == b["critical"]["formula"]
    assert a["at"] == 0.0 and b["at"] == 1_700_000_000.0 and a["semantics"] == "interpolated"
    # the sample semantics see no sample at 75 s: F[75,75] is empty
    code, out, _ = run(capsys, "spec", "robustness", str(PLANAR), "-t", str(tmp_path / "epoch.csv"), "--json",
                       "--sampled")
    data = json.loads(out)
    assert data["rho"] == "-inf" and data["critical"]["face"] == "empty time window"


def test_at_sets_and_states_the_evaluation_time(capsys, tmp_path: Path) -> None:
    traj = _write_csv(tmp_path / "t.csv", ["1700000000", "1700000001", "1700000002.5"],
                      {"x": np.array([1.5, 1.75, 2.0]), "y": np.zeros(3), "yaw": np.zeros(3)})
    code, out, err = run(capsys, "spec", "robustness", str(PLANAR), "-t", str(traj), "--json", "--at",
                         "1700000000.5")
    assert code == 0, err
    data = json.loads(out)
    assert data["at"] == 1700000000.5 and data["at_offset"] == 0.5
    code, out, _ = run(capsys, "spec", "robustness", str(PLANAR), "-t", str(traj))
    assert "at         t = 1700000000 s (the first sample)" in out
    for at, frag in (("1800000000", "outside the signal"), ("soon", "is not a time"), ("nan", "not finite")):
        code, out, err = run(capsys, "spec", "robustness", str(PLANAR), "-t", str(traj), "--at", at)
        assert code == 2 and out == "" and f"--at {at}" in err and frag in err, err
    code, _, err = run(capsys, "spec", "robustness", str(PLANAR), "-t", str(traj), "--at", "1700000000.5",
                       "--sampled")
    assert code == 2 and "no sample at" in err


def test_boundary_is_neither_satisfied_nor_violated(capsys, tmp_path: Path) -> None:
    # x = 1.75 is exactly on X0's face x <= 1.75: rho = 0 for in(X0)
    traj = _write_csv(tmp_path / "b.csv", ["0", "1"], {"x": np.array([1.75, 1.75]), "y": np.zeros(2),
                                                       "yaw": np.zeros(2)})
    text = MISSION_OK.replace("formula: F[20,25] in(A) & F[0,37] in(B) & (G[50,55] in(C1) | G[50,55] in(C2))",
                              "formula: in(X0)")
    mission = _bad_mission(tmp_path, text)
    code, out, err = run(capsys, "spec", "robustness", mission, "-t", str(traj), "--task-only", "--json")
    assert code == 0, err
    data = json.loads(out)
    assert data["rho"] == 0.0 and data["satisfaction"] == "boundary" and data["satisfied"] is False
    code, out, _ = run(capsys, "spec", "robustness", mission, "-t", str(traj), "--task-only")
    assert "BOUNDARY" in out


# --- trajectories with the attitude as quaternions, multi-rate logs, φ_uw by --time-scale ---------------------------


def _planar_with_quaternions(tmp_path: Path, name: str, *, scale: float = 1.0) -> tuple[Path, Path]:
    """The hand-made planar trajectory twice: with a yaw column, and with qw..qz instead (and z, roll, pitch 0);
    ``scale`` stretches its time axis."""
    yaw_file = planar_trajectory(tmp_path / f"{name}_yaw.csv")
    from spaceval.trajectory import read_trajectory

    sig = read_trajectory(yaw_file)
    yaw = sig["yaw"]
    cols = {"x": sig["x"], "y": sig["y"], "z": np.zeros(len(sig)), "qw": np.cos(yaw / 2), "qx": np.zeros(len(sig)),
            "qy": np.zeros(len(sig)), "qz": np.sin(yaw / 2)}
    q_file = tmp_path / f"{name}_quat.csv"
    write_trajectory(q_file, sig.t * scale, cols)
    if scale != 1.0:
        write_trajectory(yaw_file, sig.t * scale, {"x": sig["x"], "y": sig["y"], "yaw": yaw})
    return yaw_file, q_file


def test_quaternion_columns_give_the_yaw_trajectorys_rho(capsys, tmp_path: Path) -> None:
    yaw_file, q_file = _planar_with_quaternions(tmp_path, "p")
    res = []
    for f in (yaw_file, q_file):
        code, out, err = run(capsys, "spec", "robustness", str(PLANAR), "-t", str(f), "--json")
        assert code == 0, err
        res.append(json.loads(out))
    a, b = res
    assert a["derived"] == [] and b["derived"] == ["roll", "pitch", "yaw"]
    assert b["rho"] == pytest.approx(a["rho"], abs=1e-12) and b["critical"]["formula"] == a["critical"]["formula"]
    # a miss on the yaw alone is seen through the quaternion: A is a yaw box around -π/2
    sig_rows = q_file.read_text().splitlines()
    header = sig_rows[0].split(",")
    iqw, iqz, it = header.index("qw"), header.index("qz"), header.index("t")
    turned = [sig_rows[0]]
    for row in sig_rows[1:]:
        c = row.split(",")
        if 20.0 <= float(c[it]) <= 25.0:  # face +x instead of -y while in A
            c[iqw], c[iqz] = "1.0", "0.0"
        turned.append(",".join(c))
    bad = tmp_path / "turned.csv"
    bad.write_text("\n".join(turned) + "\n")
    code, out, err = run(capsys, "spec", "robustness", str(PLANAR), "-t", str(bad), "--json")
    assert code == 0, err
    data = json.loads(out)
    assert data["satisfaction"] == "violated" and data["critical"]["face"].startswith("yaw")


def test_a_multi_rate_log_uses_its_pose_rows(capsys, tmp_path: Path) -> None:
    """Rows of another group (empty pose cells) carry no pose sample; half-filled pose rows are refused."""
    _, q_file = _planar_with_quaternions(tmp_path, "m")
    rows = q_file.read_text().splitlines()
    header = rows[0] + ",Fx"
    lines = [header]
    for k, row in enumerate(rows[1:]):
        lines.append(row + ",")
        if k % 5 == 0:  # a command row between two pose rows: only t and Fx filled
            t = float(row.split(",")[0]) + 0.03
            lines.append(",".join([repr(t)] + [""] * (len(header.split(",")) - 2) + ["2.5"]))
    mixed = tmp_path / "mixed.csv"
    mixed.write_text("\n".join(lines) + "\n")
    code, out, err = run(capsys, "spec", "robustness", str(PLANAR), "-t", str(q_file), "--json")
    ref = json.loads(out)
    code, out, err = run(capsys, "spec", "robustness", str(PLANAR), "-t", str(mixed), "--json")
    assert code == 0, err
    data = json.loads(out)
    assert data["samples"] == ref["samples"] == len(rows) - 1 and data["rho"] == ref["rho"]
    cells = lines[3].split(",")  # a pose row (file line 4) with its y cell empty
    cells[2] = ""
    half = [*lines[:3], ",".join(cells), *lines[4:]]
    (tmp_path / "half.csv").write_text("\n".join(half) + "\n")
    code, out, err = run(capsys, "spec", "robustness", str(PLANAR), "-t", str(tmp_path / "half.csv"))
    assert code == 2 and out == "" and "half.csv:4" in err and "is empty on a row where" in err, err


@pytest.mark.parametrize(
    ("csv", "fragment"),
    [
        ("t,x,y,qw,qx,qy\n0,1,0,1,0,0\n", "missing column 'yaw' (or the attitude columns qw, qx, qy, qz)"),
        ("t,x,y,qw,qx,qy,qz\n0,1.5,0,1,0,0,0\n1,1.5,0,1.1,0,0,0\n", "not a unit quaternion (norm 1.1) at t = 1"),
        ("t,x,y,qw,qx,qy,qz\n0,1.5,0,1,0,0,nan\n", "column 'qz' is nan (NaN or infinite)"),
        ("t,x,y,qw,qx,qy,qz\n,1.5,0,1,0,0,0\n", "column 't': '' is not a number"),
    ],
)
def test_bad_quaternion_trajectory(capsys, tmp_path: Path, csv: str, fragment: str) -> None:
    p = tmp_path / "traj.csv"
    p.write_text(csv)
    code, out, err = run(capsys, "spec", "robustness", str(PLANAR), "--trajectory", str(p))
    assert code == 2 and out == "" and "Traceback" not in err
    assert fragment in err and "traj.csv" in err, err
    assert len(err.strip().splitlines()) == 1


def test_time_scale_evaluates_the_scaled_formula(capsys, tmp_path: Path) -> None:
    """φ with its intervals × s on the trajectory slowed down by s is ρ of φ on the original (both
    interpolated, windows ending on the same fractions of the segments)."""
    _, q_file = _planar_with_quaternions(tmp_path, "orig")
    _, slow = _planar_with_quaternions(tmp_path, "slow", scale=1.25)
    code, out, _ = run(capsys, "spec", "robustness", str(PLANAR), "-t", str(q_file), "--json")
    ref = json.loads(out)
    code, out, err = run(capsys, "spec", "robustness", str(PLANAR), "-t", str(slow), "--time-scale", "1.25", "--json")
    assert code == 0, err
    data = json.loads(out)
    assert data["underwater"] is True and data["time_scale"] == 1.25 and data["time_scale_source"] == "--time-scale"
    assert "F[25,31.25] in(A)" in data["formula"] and "F[93.75,93.75] in(Xf)" in data["formula"]
    assert data["rho"] == pytest.approx(ref["rho"], abs=1e-9)
    code, out, _ = run(capsys, "spec", "robustness", str(PLANAR), "-t", str(slow), "--json")
    assert json.loads(out)["rho"] < ref["rho"] - 0.1  # unscaled, the slow robot is late
    for bad in ("0", "-1", "nan"):
        code, out, err = run(capsys, "spec", "robustness", str(PLANAR), "-t", str(slow), "--time-scale", bad)
        assert code == 2 and "argument --time-scale" in err and len(err.strip().splitlines()) == 1, err


def _subparsers(parser):
    import argparse

    for a in parser._actions:
        if isinstance(a, argparse._SubParsersAction):
            helps = {c.dest: c.help for c in a._choices_actions}
            for name, sub in a.choices.items():
                yield name, helps.get(name), sub
                yield from ((f"{name} {n}", h, p) for n, h, p in _subparsers(sub))


#: commands that print progress while they work: each has --quiet
PROGRESS = {"plan", "map", "validate", "campaign", "judge", "fly", "sil", "bench", "export"}


def test_every_command_has_a_help_line_a_description_and_quiet(capsys) -> None:
    from spaceval.cli import build_parser

    seen = set()
    for name, help_line, sub in _subparsers(build_parser()):
        seen.add(name)
        assert help_line and help_line.strip(), f"`spaceval {name}` has no help line in its parent's listing"
        assert sub.description and len(sub.description) > len(help_line) / 2, f"`spaceval {name}` has no description"
        leaf = not any(isinstance(a, argparse._SubParsersAction) for a in sub._actions)
        if leaf:  # every command that runs has --quiet (a group such as `spec` only dispatches)
            assert "--quiet" in sub._option_string_actions, f"`spaceval {name}` has no --quiet"
    assert {"spec", "spec check", "spec robustness", "platform show", "platform list", "envelope", "bench"} <= seen
    assert PROGRESS <= seen
    # a result-only command with --quiet prints nothing; its exit code says how it went
    assert main(["spec", "check", str(PLANAR), "--quiet"]) == 0 and capsys.readouterr().out == ""
    assert main(["platform", "show", "atmos", "--quiet"]) == 0 and capsys.readouterr().out == ""
    with pytest.raises(SystemExit):
        main(["--help"])
    listing = capsys.readouterr().out
    for name in ("judge", "export", "platform", "envelope", "bench"):
        assert f"    {name} " in listing
