"""CLI: ``spaceval platform show`` and ``spaceval envelope``; exit codes and one-line errors."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from spaceval.cli import main
from spaceval.platforms.loader import data_dir


def test_platform_show_json(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["platform", "show", "bluerov2_heavy", "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert d["mass"] == 13.5 and len(d["inertia"]) == 3
    assert len(d["thrusters"]) == 8 and set(d["thrusters"][0]) >= {"position", "direction", "min", "max"}
    assert d["U"]["upper"] == [21, 21, 30, 20, 11, 17] and d["D"]["upper"] == [10, 10, 10, 5, 5, 5]
    assert d["allocation_rank"] == 6
    assert d["wrench_range"]["Fz"][1] == pytest.approx(2 * 51.5 + 2 * 40.2)


def test_platform_show_human(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["platform", "show", "cubesat"]) == 0
    out = capsys.readouterr().out
    assert "cubesat" in out and "700 km" in out and "PPPx" in out


def test_envelope_json_and_plot(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    fig = tmp_path / "env.png"
    assert main(["envelope", "atmos", "--shape", "octahedron", "--plot", str(fig), "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert d["force_radius"] == pytest.approx(1.4334)
    assert set(d["force_polytope"]) == {"H", "b"} and set(d["torque_polytope"]) == {"H", "b"}
    assert d["force_zonotope_facets"] == 4
    assert fig.stat().st_size > 1000
    assert main(["envelope", "cubesat", "--shape", "icosahedron"]) == 0
    out = capsys.readouterr().out
    assert "2.15 N" in out


def test_unknown_platform_exit_2(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["platform", "show", "nope"]) == 2
    err = capsys.readouterr().err
    assert "unknown platform 'nope'" in err and "atmos" in err and "Traceback" not in err
    assert len(err.strip().splitlines()) == 1
    assert main(["envelope", "nope"]) == 2


def test_malformed_file_exit_2(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    src = (data_dir() / "cubesat.yaml").read_text().replace("mass: 16.8 ", "mass: 0 ", 1)
    f = tmp_path / "bad.yaml"
    f.write_text(src)
    assert main(["envelope", str(f)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "field rigid_body.mass" in err and "bad.yaml:" in err
