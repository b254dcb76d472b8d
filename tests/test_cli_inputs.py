"""Hostile input, one test per family: each is refused where it enters with one line naming file, line and
field (exit code 2), never a traceback, a hang or a silent wrong result."""

from __future__ import annotations

import json
import math
import shutil
import zipfile
from pathlib import Path

import numpy as np
import pytest

from spaceval.cli import main
from spaceval.errors import SpacevalError
from spaceval.mission import load_mission, parse_mission
from spaceval.planning.plan_io import read_plan, write_plan
from spaceval.planning.planner import plan
from spaceval.sim.runner import RunLog, Stream
from spaceval.validation.scenario import drop_preroll
from spaceval.yamlio import MAX_NODES, parse_yaml

from .conftest import ROOT

PLANAR = ROOT / "missions" / "planar.yaml"
BASE = PLANAR.read_text(encoding="utf-8")


def _fails(capsys, argv: list[str]) -> str:
    """Run the CLI expecting exit code 2; returns its stderr, checked to be one error line (+ notes)."""
    try:
        code = main(argv)
    except SystemExit as exc:  # argparse usage errors
        code = exc.code
    err = capsys.readouterr().err
    assert code == 2, err
    assert "Traceback" not in err
    lines = [ln for ln in err.splitlines() if not ln.startswith(("spaceval: note:", "spaceval: warning:"))]
    assert len(lines) == 1 and lines[0].startswith("spaceval: error: "), err
    return lines[0]


# --- command-line numbers --------------------------------------------------------------------------------


@pytest.mark.parametrize("argv, option", [
    (["validate", str(PLANAR), "-o", "X", "--disturbance-scale", "nan"], "--disturbance-scale"),
    (["validate", str(PLANAR), "-o", "X", "--disturbance-scale", "inf"], "--disturbance-scale"),
    (["validate", str(PLANAR), "-o", "X", "--disturbance-scale", "1e6"], "--disturbance-scale"),
    (["validate", str(PLANAR), "-o", "X", "--disturbance-scale", "-0.1"], "--disturbance-scale"),
    (["validate", str(PLANAR), "-o", "X", "--seed", "-1"], "--seed"),
    (["validate", str(PLANAR), "-o", "X", "--seed", "1.5"], "--seed"),
    (["validate", str(PLANAR), "-o", "X", "--seed", "9" * 40], "--seed"),
    (["plan", str(PLANAR), "-o", "X", "--time-limit", "0"], "--time-limit"),
    (["plan", str(PLANAR), "-o", "X", "--time-limit", "nan"], "--time-limit"),
    (["envelope", "atmos", "--omega-max", "-1"], "--omega-max"),
    (["envelope", "atmos", "--omega-max", "inf"], "--omega-max"),
    (["bench", "nmpc", "--duration", "nan"], "--duration"),
    (["bench", "nmpc", "--duration", "-1"], "--duration"),
    (["bench", "nmpc", "--solver", "bogus"], "--solver"),
    (["judge", "run.csv", "--plan", "P", "-o", "X", "--start", "inf"], "--start"),
    (["export", "P", "-o", "X", "--t0", "nan"], "--t0"),
    (["spec", "robustness", str(PLANAR), "-t", "x.csv", "--time-scale", "0"], "--time-scale"),
])
def test_cli_numbers_are_checked_before_any_work(capsys, tmp_path: Path, monkeypatch, argv, option) -> None:
    monkeypatch.chdir(tmp_path)
    line = _fails(capsys, argv)
    assert f"argument {option}" in line
    assert not (tmp_path / "X").exists()


# --- YAML: size, aliases, recursion, depth, numbers ------------------------------------------------------


def _laughs(levels: int = 9) -> str:
    out = 'a: &a ["lol", "lol", "lol", "lol", "lol", "lol", "lol", "lol", "lol"]\n'
    for i in range(levels):
        p, q = chr(97 + i), chr(98 + i)
        out += f"{q}: &{q} [{', '.join([f'*{p}'] * 9)}]\n"
    return out


@pytest.mark.parametrize("text, fragment, line", [
    (_laughs(), f"more than {MAX_NODES} values", 1),
    ("a: &a [*a]\n", "recursive", 1),
    ("x: 1\na: " + "[" * 5000 + "]" * 5000 + "\n", "nested more than 64 levels", 2),
    ("n: " + "9" * 5000 + "\n", "invalid value", 1),
    ("n: !!python/object/apply:os.system [echo]\n", "unsupported YAML tag", 1),
    ("? [a, b]\n: 1\n", "mapping keys must be plain scalars", 1),
])
def test_yaml_bombs_are_refused_quickly(text: str, fragment: str, line: int | None) -> None:
    with pytest.raises(SpacevalError) as info:
        parse_yaml(text, file="bomb.yaml")
    msg = str(info.value)
    assert msg.startswith("bomb.yaml")
    assert fragment in msg
    if line is not None:
        assert msg.startswith(f"bomb.yaml:{line}")


def test_yaml_aliases_are_limited() -> None:
    text = "a: &a 1\nrefs: [" + ", ".join(["*a"] * 101) + "]\n"
    with pytest.raises(SpacevalError, match="more than 100 aliases"):
        parse_yaml(text, file="m.yaml")
    assert parse_yaml("a: &a 1\nb: *a\n").data == {"a": 1, "b": 1}  # a few aliases are fine


@pytest.mark.parametrize("horizon, fragment", [
    ("9" * 400, "too large"),
    ('"' + "-" * 10_000 + '1"', "at most 200 characters"),
    ('"1e200*1e200"', "finite"),
])
def test_numbers_that_do_not_fit(horizon: str, fragment: str) -> None:
    with pytest.raises(SpacevalError, match=fragment) as info:
        parse_mission(BASE.replace("horizon: 75 ", f"horizon: {horizon} "), file="m.yaml")
    assert str(info.value).startswith("m.yaml:9: field horizon")
    text = BASE.replace("  envelope_shape: cube", "  envelope_shape: cube\n  threads: " + "9" * 30)
    with pytest.raises(SpacevalError, match=r"field planner.threads: expected a whole number in \[0, 2147483647\]"):
        parse_mission(text, file="m.yaml")


def test_oversized_files_are_refused(tmp_path: Path) -> None:
    p = tmp_path / "big.yaml"
    p.write_text(BASE + "#" + "x" * 2_000_000 + "\n", encoding="utf-8")
    with pytest.raises(SpacevalError, match="larger than the limit"):
        load_mission(p)


def test_horizon_times_knots_is_limited_with_a_memory_estimate() -> None:
    with pytest.raises(SpacevalError) as info:
        parse_mission(BASE.replace("dt: 1.5 ", "dt: 0.0001 "), file="m.yaml")
    msg = str(info.value)
    assert msg.startswith("m.yaml:10: field dt") and "750001 knots" in msg and "15 GB" in msg
    with pytest.raises(SpacevalError, match="7.5e\\+301 knots"):
        parse_mission(BASE.replace("dt: 1.5 ", "dt: 1e-300 "), file="m.yaml")
    with pytest.raises(SpacevalError, match="field horizon: horizon 1e\\+06 s is longer"):
        parse_mission(BASE.replace("horizon: 75 ", "horizon: 1000000 "), file="m.yaml")


# --- encodings ----------------------------------------------------------------------------------------------


def test_encodings(tmp_path: Path, capsys) -> None:
    bom = tmp_path / "bom.yaml"
    bom.write_bytes(b"\xef\xbb\xbf" + BASE.encode())
    assert load_mission(bom).spec == load_mission(PLANAR).spec
    latin = tmp_path / "latin1.yaml"
    latin.write_bytes(BASE.encode().replace(b"Visit", b"Visit caf\xe9"))
    with pytest.raises(SpacevalError, match=r"latin1.yaml:6: not UTF-8 text: byte 0xe9"):
        load_mission(latin)
    rows = "t,x,y,yaw\n" + "".join(f"{t},{1.5 + 0.03 * t},0,0\n" for t in range(0, 76, 3))
    (tmp_path / "plain.csv").write_text(rows)
    (tmp_path / "bom.csv").write_bytes(b"\xef\xbb\xbf" + rows.encode())
    (tmp_path / "bad.csv").write_bytes(rows.encode().replace(b"\n3,", b"\n\xff,", 1))
    rho = []
    for name in ("plain", "bom"):
        assert main(["spec", "robustness", str(PLANAR), "-t", str(tmp_path / f"{name}.csv"), "--json"]) == 0
        rho.append(json.loads(capsys.readouterr().out)["rho"])
    assert rho[0] == rho[1] and math.isfinite(rho[0])
    line = _fails(capsys, ["spec", "robustness", str(PLANAR), "-t", str(tmp_path / "bad.csv")])
    assert "bad.csv:3: not UTF-8 text" in line


# --- spec check catches what plan/validate would reject later ----------------------------------------------


@pytest.mark.parametrize("edit, fragment", [
    (("space: atmos", "space: atmoss"), "27: field platforms.space: unknown platform 'atmoss'"),
    (("space: atmos", "space: bluerov2_heavy"), "field platforms.space: platform 'bluerov2_heavy' is an underwater"),
    (("underwater: bluerov2_heavy", "underwater: missing.yaml"),
     "missing.yaml: platform file not found (relative to"),
    (("color: tab:red", "color: notacolour"), "14: field regions.A.color: not a colour"),
    (("name: planar\n", "name: planar\nboundary: {x: [0, 5]}\n"), "6: field boundary: unknown field"),
    (("workspace: {x: [0, 5], y: [-1, 1]}", "workspace: {x: [0, 5]}"), "the workspace must bound every position"),
])
def test_spec_check_rejects_what_plan_would(tmp_path: Path, capsys, edit, fragment) -> None:
    p = tmp_path / "m.yaml"
    assert edit[0] in BASE
    p.write_text(BASE.replace(edit[0], edit[1], 1), encoding="utf-8")
    line = _fails(capsys, ["spec", "check", str(p)])
    assert f"{p}:" in line and fragment in line


def test_a_3d_mission_needs_a_3d_space_platform(capsys, tmp_path: Path) -> None:
    text = (ROOT / "missions" / "inspection3d.yaml").read_text(encoding="utf-8").replace("space: cubesat",
                                                                                         "space: atmos")
    p = tmp_path / "m.yaml"
    p.write_text(text, encoding="utf-8")
    assert "planar but the mission plans in 3-D" in _fails(capsys, ["spec", "check", str(p)])


def test_missing_required_field_points_at_its_mapping(tmp_path: Path) -> None:
    with pytest.raises(SpacevalError) as info:
        parse_mission(BASE.replace("name: planar\n", ""), file="m.yaml")
    assert str(info.value) == "m.yaml: field name: missing required field"  # top level: no line to point at
    with pytest.raises(SpacevalError) as info:
        parse_mission(BASE.replace("widths: [0.5, 0.5, pi/4], label: B", "label: B"), file="m.yaml")
    line_b = next(i for i, s in enumerate(BASE.splitlines(), 1) if s.startswith("  B:"))
    assert str(info.value) == f"m.yaml:{line_b}: field regions.B.widths: missing required field"


# --- envelope --plot, plan directories, output locations -----------------------------------------------------


def test_envelope_plot_of_a_degenerate_layout(tmp_path: Path, capsys) -> None:
    import yaml

    d = yaml.safe_load((ROOT / "src/spaceval/platforms/data/atmos.yaml").read_text(encoding="utf-8"))
    for t in d["thrusters"]:
        t["direction"], t["position"] = [1.0, 0.0, 0.0], [0.0, 0.0, 0.0]
    p = tmp_path / "degenerate.yaml"
    p.write_text(yaml.safe_dump(d), encoding="utf-8")
    line = _fails(capsys, ["envelope", str(p), "--plot", str(tmp_path / "fig.png")])
    assert "degenerate" in line and "span 1 of its 2 axes" in line
    assert sorted(x.name for x in tmp_path.iterdir()) == ["degenerate.yaml"]


def test_single_files_are_never_overwritten(tmp_path: Path, capsys) -> None:
    """`envelope --plot FILE` and `sil --record FILE` write a new file or nothing: an existing one is refused before
    any work, its bytes kept; a new figure appears complete, with no temporary file beside it."""
    fig = tmp_path / "fig.png"
    fig.write_bytes(b"my figure")
    line = _fails(capsys, ["envelope", "atmos", "--plot", str(fig)])
    assert line == (f"spaceval: error: {fig}: exists already: spaceval never replaces an existing file (not even one "
                    "it wrote earlier); remove it or choose another name")
    assert fig.read_bytes() == b"my figure"
    assert "is a directory" in _fails(capsys, ["envelope", "atmos", "--plot", str(tmp_path)])
    new = tmp_path / "new.svg"
    assert main(["envelope", "atmos", "--plot", str(new)]) == 0
    assert new.read_text().lstrip().startswith("<?xml")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["fig.png", "new.svg"]
    rec = tmp_path / "truth.npz"
    rec.write_bytes(b"earlier run")
    line = _fails(capsys, ["sil", str(PLANAR), "--plan", str(tmp_path / "noplan"), "--serve", "px4:rov", "--record",
                           str(rec)])
    assert f"{rec}: exists already" in line and rec.read_bytes() == b"earlier run"


LINE = """
name: line
dimensions: [x, y, yaw]
horizon: 10
dt: 1.0
regions:
  X0: {dims: [x], center: [0.0], widths: [0.5]}
  Xf: {dims: [x], center: [1.0], widths: [0.5]}
formula: G[0,10] in(X0) | F[5,10] in(Xf)
initial: X0
final: Xf
workspace: {x: [-2, 3], y: [-1, 1]}
platforms: {space: atmos, underwater: bluerov2_heavy}
planner: {input_set: box, mode: lexicographic}
"""


def _damage(d: Path, how: str) -> None:
    npz = d / "plan.npz"
    if how == "no summary":
        (d / "summary.json").unlink()
    elif how == "garbage summary":
        (d / "summary.json").write_bytes(b"\x00{not json")
    elif how == "truncated npz":
        npz.write_bytes(npz.read_bytes()[:1000])
    elif how == "not an npz":
        npz.write_text("hello")
    else:
        with np.load(npz, allow_pickle=False) as z:
            arr = {k: z[k] for k in z.files}
        if how == "missing array":
            del arr["X"]
        elif how == "wrong shape":
            arr["X"] = arr["X"][:-3]
        elif how == "nan":
            arr["U"] = arr["U"] * np.nan
        np.savez(npz, **arr)


@pytest.fixture(scope="module")
def line_plan(tmp_path_factory) -> Path:
    base = tmp_path_factory.mktemp("line")
    mfile = base / "line.yaml"
    mfile.write_text(LINE, encoding="utf-8")
    m = load_mission(mfile)
    d = base / "plan"
    d.mkdir()
    write_plan(plan(m), d, m)
    assert read_plan(d).t.size == 11
    return d


@pytest.mark.parametrize("how", ["no summary", "garbage summary", "truncated npz", "not an npz", "missing array",
                                 "wrong shape", "nan"])
def test_map_on_damaged_plan_directories(line_plan: Path, tmp_path: Path, capsys, how: str) -> None:
    d = tmp_path / "plan"
    shutil.copytree(line_plan, d)
    _damage(d, how)
    before = {p.name: p.read_bytes() for p in d.iterdir()}
    line = _fails(capsys, ["map", str(d)])
    assert str(d) in line and ("damaged plan file" in line or "summary.json" in line)
    assert {p.name: p.read_bytes() for p in d.iterdir()} == before


def test_read_only_output_location(capsys) -> None:
    line = _fails(capsys, ["plan", str(PLANAR), "-o", "/proc/spaceval/out", "--quiet"])
    assert "cannot create the output directory" in line


# --- solver status ------------------------------------------------------------------------------------------


def test_a_time_limited_milp_is_not_called_unsatisfiable() -> None:
    """The 3-D mission's MILP stopped after 0.5 s has a plan with ρ < 0 but has proven nothing: the
    diagnosis gives status and gap and does not claim the mission is unsatisfiable (with time it reaches ρ > 0)."""
    m = load_mission(ROOT / "missions" / "inspection3d.yaml")
    r = plan(m, time_limit=0.5, diagnose=True)
    assert r.status == "time_limit"
    if r.rho >= 0:  # a fast machine: nothing to diagnose
        return
    assert "unsatisfiable" not in r.diagnosis
    assert "none is ruled out" in r.diagnosis and "status time_limit" in r.diagnosis and "gap" in r.diagnosis


# --- one clock per log --------------------------------------------------------------------------------------


def test_every_time_in_a_log_is_mission_time() -> None:
    t = np.arange(0.0, 10.0, 0.01)
    plant = Stream(t, {"t_meas": t - 0.005, "x_true": np.zeros((t.size, 13))}, 100.0)
    ctrl = Stream(t[::5], {"u": np.zeros((t[::5].size, 6))}, 20.0)
    log = drop_preroll(RunLog({"seed": 0}, {"plant": plant, "control": ctrl}), 5.0)
    p = log.streams["plant"]
    assert p.t[0] == pytest.approx(0.0, abs=1e-9) and log.streams["control"].t[0] == pytest.approx(0.0, abs=1e-9)
    assert np.allclose(p.t - p["t_meas"], 0.005)  # the measurement's own time on the same clock
    assert log.meta["preroll_s"] == 5.0


def test_npz_zip_reader_is_not_fooled(tmp_path: Path) -> None:
    """A zip that is not an NPZ of a plan (e.g. another program's archive) is a damaged plan, not a crash."""
    p = tmp_path / "plan.npz"
    with zipfile.ZipFile(p, "w") as z:
        z.writestr("readme.txt", "hello")
    with pytest.raises(SpacevalError, match="damaged plan file"):
        read_plan(p)


def test_a_diverging_simulation_stops_at_once() -> None:
    """A plant state past any plausible range (here: started 2000 km away, as a run blown away by
    disturbances far beyond the thrusters ends up) stops the run with an error at that time instead of
    simulating garbage for minutes; non-finite commands are refused by the runner already."""
    from spaceval.models.quaternion import quat_from_euler
    from spaceval.sim import disturbance_plant_config, make_plant, run
    from tests.sim_doubles import LowPassEstimator, PDController

    plant = make_plant(disturbance_plant_config("atmos", alpha=1.31, scale=1.0, seed=0))
    x0 = np.concatenate([[2e6, 0.0, 0.0], quat_from_euler(np.zeros(3)), np.zeros(6)])
    with pytest.raises(SpacevalError, match=r"the simulation diverged at t = 0\.00 s"):
        run(plant, PDController(x0, planar=True), {"space": LowPassEstimator()}, duration=60.0, x0=x0, seed=0)
    ctrl = PDController(x0, planar=True, bias=np.full(6, np.nan))
    with pytest.raises(SpacevalError, match="not finite"):
        run(plant, ctrl, {"space": LowPassEstimator()}, duration=60.0, x0=x0 * 0 + np.r_[[1.5, 0, 0, 1], [0] * 9],
            seed=0)


# --- per-run controller weights (mission `controllers` block) ---------------------------------------------


@pytest.mark.parametrize("block, fragment", [
    ("controllers: {pool: {R: [1, 1, 1, 1, 1, 1]}}", "controllers.pool: unknown field"),
    ("controllers: {underwater: {N: 10}}", "controllers.underwater.N: unknown field"),
    ("controllers: {underwater: {R: [1, 1, 1]}}", "expected 6 numbers"),
    ("controllers: {underwater: {R: [1, 1, 1, 0, 1, 1]}}", "must be positive"),
    ("controllers: {space: {Q: [1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, -1]}}", "finite and non-negative"),
    ("controllers: {space: {P_scale: 0}}", "must be positive"),
])
def test_controller_weights_are_checked_at_their_line(block: str, fragment: str) -> None:
    text = BASE.rstrip("\n") + "\n" + block + "\n"
    line = text.count("\n")  # the block is the file's last line
    with pytest.raises(SpacevalError, match=fragment) as exc:
        parse_mission(text, file="m.yaml")
    assert f"m.yaml:{line}" in str(exc.value)


def test_controller_weights_reach_only_their_run() -> None:
    import dataclasses

    from spaceval.control.nmpc import NMPCSettings
    from spaceval.validation.scenario import controller_spec, nmpc_overrides, nmpc_settings

    m = parse_mission(BASE.rstrip("\n") + "\ncontrollers: {underwater: {R: [0.05, 0.05, 0.05, 0.5, 0.5, 0.5]}}\n",
                      file="m.yaml")
    # the shorthand is the built-in NMPC's parameters, for the underwater run only
    uw, sp = controller_spec(m, "underwater"), controller_spec(m, "space")
    assert uw.entry == "nmpc" and sp.entry == "nmpc" and dict(sp.params) == {}
    built = nmpc_overrides(nmpc_settings(m, "underwater"), dict(uw.params))
    assert tuple(built.R) == (0.05, 0.05, 0.05, 0.5, 0.5, 0.5) and tuple(built.Q) == tuple(NMPCSettings().Q)
    assert dataclasses.asdict(nmpc_overrides(nmpc_settings(m, "space"), dict(sp.params))) == \
        dataclasses.asdict(NMPCSettings())  # the space run keeps the defaults
    given = NMPCSettings(N=10)
    assert nmpc_settings(m, "underwater", given) is given  # explicit settings are used as they are
    assert parse_mission(BASE, file="m.yaml").controllers == {}


def test_cli_logging_follows_the_current_stderr() -> None:
    """The CLI's log handlers write to the stderr of the moment, not to the one they were made with (that one
    may be closed since: a captured stream in an earlier test printed "--- Logging error ---" instead)."""
    import contextlib
    import io
    import logging

    from spaceval.cli.output import configure_logging

    first = io.StringIO()
    with contextlib.redirect_stderr(first):
        configure_logging(verbose=False)
    first.close()
    second = io.StringIO()
    with contextlib.redirect_stderr(second):
        logging.getLogger("spaceval.control.nmpc").warning("a warning after the first stream closed")
    assert "spaceval: WARNING: a warning after the first stream closed" in second.getvalue()


@pytest.mark.parametrize("arg", [["--dashboard", "abc"], ["--dashboard", ":99999"], ["--scheduler", "notanaddress"],
                                 ["--scheduler", "tcp://:8786"], ["--wait-workers", "5"], ["--wait-workers", "0"],
                                 ["--wait-workers", "nan"]])
def test_campaign_addresses_are_checked_before_any_work(tmp_path: Path, capsys, arg: list[str]) -> None:
    """Dask's own errors for these came as tracebacks after the plan was made."""
    code = main(["campaign", str(ROOT / "missions" / "planar.yaml"), "--runs", "1", "-o", str(tmp_path / "c"), *arg])
    err = capsys.readouterr().err
    assert code == 2 and "Traceback" not in err and len(err.strip().splitlines()) == 1 and arg[0] in err, err
    assert not (tmp_path / "c").exists()
