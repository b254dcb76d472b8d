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


def test_platform_show_the_ardusub_block_json(capsys: pytest.CaptureFixture[str]) -> None:
    """RC channels (ArduSub's RCMAP), PWM range, the full-stick wrench per axis (by hand: two T200 at 51.44 N and two
    at 39.91 N, the horizontal four at 45° and 8.5 cm below the CG), the mixer and the thruster curve's source."""
    assert main(["platform", "show", "bluerov2_heavy", "--json"]) == 0
    a = json.loads(capsys.readouterr().out)["ardusub"]
    assert {ax: v["channel"] for ax, v in a["axes"].items()} == {"forward": 5, "lateral": 6, "throttle": 3, "roll": 2,
                                                                 "pitch": 1, "yaw": 4}
    assert a["pwm"] == {"min": 1100, "neutral": 1500, "max": 1900}
    both = 2 * 51.44 + 2 * 39.91
    s45 = 0.5 ** 0.5
    assert a["axes"]["forward"]["full_stick"] == pytest.approx([s45 * both, 0, 0, 0, -0.085 * s45 * both, 0], abs=2e-3)
    assert a["axes"]["throttle"]["full_stick"] == pytest.approx([0, 0, both, 0, 0, 0], abs=1e-3)
    assert a["axes"]["yaw"]["full_stick"][5] == pytest.approx(-(0.156 + 0.111) * s45 * both, abs=2e-3)
    assert a["mixer_groups"] == [["forward", "lateral", "yaw"], ["throttle", "roll", "pitch"]]
    assert len(a["motors"]) == 8 and a["motors"][5] == {"thruster": "T6", "output": 6, "sense": 1,
                                                        "mix": {"throttle": -1, "roll": -1, "pitch": -1}}
    tc = a["thruster_curve"]
    assert tc["deadband_us"] == 28 and tc["full_output"] == [51.44, 39.91] and tc["forward"][0] == [32, 0.40]
    (src,) = tc["sources"]
    assert src.startswith('[T200] Blue Robotics, "T200 Public Performance Data 10-20V (September 2019)", sheet 16 V')
    assert src.endswith("thrust from ±32 µs)")  # the definition's continuation lines, joined


def test_platform_show_the_ardusub_block_human(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["platform", "show", "bluerov2_heavy"]) == 0
    out = capsys.readouterr().out
    assert "PWM 1100 / 1500 / 1900 µs" in out
    assert "forward       5   [ 129.188,    0.000,    0.000,    0.000,  -10.981,    0.000]" in out
    assert "T6             6     +1  throttle -1, roll -1, pitch -1" in out
    assert "51.44 N forward / 39.91 N reverse" in out and "source: [T200] Blue Robotics" in out
    assert main(["platform", "show", "atmos"]) == 0
    assert "ArduSub" not in capsys.readouterr().out
    assert main(["platform", "show", "atmos", "--json"]) == 0
    assert "ardusub" not in json.loads(capsys.readouterr().out)


def test_the_thruster_curves_source_from_a_users_file(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    """A key the file's sources list defines is taken from there; a curve whose comments cite nothing is said so."""
    shipped = (data_dir() / "bluerov2_heavy.yaml").read_text()
    cited = "  # T200 at 16 V [T200]:"
    assert shipped.count(cited) == 1 and shipped.count("sources:\n") == 1
    f = tmp_path / "rov.yaml"
    f.write_text(shipped.replace(cited, "  # our tank test [tank]:").replace(
        "sources:\n", 'sources:\n  - "[tank] bollard test of our T200s, 2024-05-02"\n'))
    assert main(["platform", "show", str(f), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["ardusub"]["thruster_curve"]["sources"] == [
        "[tank] bollard test of our T200s, 2024-05-02"]
    f.write_text(shipped.replace(cited, "  # measured:"))
    assert main(["platform", "show", str(f)]) == 0
    assert "source: not stated in the platform file" in capsys.readouterr().out
