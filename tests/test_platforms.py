"""Platform loader: shipped files, derived quantities, validation errors naming file, line and field."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest

from spaceval.errors import SpacevalError
from spaceval.platforms import list_platforms, load_platform
from spaceval.platforms.loader import data_dir


def test_shipped_platforms_load() -> None:
    assert {"atmos", "cubesat", "bluerov2_heavy"} <= set(list_platforms())
    for name in list_platforms():
        p = load_platform(name)
        assert p.G.shape == (6, p.thrusters.count)
        assert np.allclose(np.linalg.norm(p.thrusters.directions, axis=1), 1.0)
        assert np.all(p.thrusters.min <= p.thrusters.max)


def test_paper_boxes_and_parameters() -> None:
    space_U = [1.42, 1.42, 1.42, 0.24, 0.24, 0.24]
    space_D = [0.64, 0.64, 0.64, 0.01, 0.01, 0.01]
    for name in ("atmos", "cubesat"):
        p = load_platform(name)
        assert np.allclose(p.U_bar, space_U) and np.allclose(p.D_bar, space_D)
        assert p.kind == "space" and p.hydro is None
    atm = load_platform("atmos")
    assert atm.planar and atm.thrusters.count == 8 and np.allclose(atm.thrusters.min, 0)
    assert np.linalg.matrix_rank(atm.G) == 3
    cs = load_platform("cubesat")
    assert cs.thrusters.count == 24 and cs.orbit is not None and cs.orbit.altitude == 700e3
    assert cs.rigid_body.mass == atm.rigid_body.mass
    rov = load_platform("bluerov2_heavy")
    assert np.allclose(rov.U_bar, [21, 21, 30, 20, 11, 17]) and np.allclose(rov.D_bar, [10, 10, 10, 5, 5, 5])
    assert rov.hydro is not None and rov.orbit is None
    assert rov.hydro.weight == pytest.approx(13.5 * 9.82)
    assert rov.hydro.buoyancy == pytest.approx(1000 * 9.82 * 0.0134)
    assert rov.hydro.r_b[2] == pytest.approx(0.01)  # CB above CG: +z in FLU
    assert np.all(rov.thrusters.positions[:4, 2] < 0)  # horizontal thrusters below the CG
    assert np.allclose(rov.thrusters.min, -40.2) and np.allclose(rov.thrusters.max, 51.5)
    assert np.linalg.matrix_rank(rov.G) == 6


def test_allocation_matrix_is_dirs_and_moments() -> None:
    p = load_platform("bluerov2_heavy")
    t = p.thrusters
    for i in range(t.count):
        assert np.allclose(p.G[:3, i], t.directions[i])
        assert np.allclose(p.G[3:, i], np.cross(t.positions[i], t.directions[i]))


def test_load_by_path(tmp_path: Path) -> None:
    src = (data_dir() / "atmos.yaml").read_text()
    f = tmp_path / "mybot.yaml"
    f.write_text(src.replace("name: atmos", "name: mybot"))
    assert load_platform(f).name == "mybot"
    assert load_platform(str(f)).thrusters.count == 8


def test_unknown_name_lists_known() -> None:
    with pytest.raises(SpacevalError, match=r"unknown platform 'nope'.*atmos.*bluerov2_heavy.*cubesat"):
        load_platform("nope")


def _line_of(text: str, needle: str) -> int:
    for i, line in enumerate(text.splitlines(), 1):
        if needle in line:
            return i
    raise AssertionError(needle)


CASES = [
    # (replace old, with new, expected field, marker text on the expected line)
    ("mass: 16.8 ", "mass: -1.0 ", "rigid_body.mass", "mass: -1.0"),
    ("mass: 16.8 ", "mass: heavy ", "rigid_body.mass", "mass: heavy"),
    ("inertia: [0.1454, 0.1366, 0.1594]", "inertia: [0.1454, -0.1366, 0.1594]", "rigid_body.inertia", "inertia:"),
    ("direction: [-1.0, 0.0, 0.0], min: 0.0, max: 0.7167}     # [A]\n  - {name: C1y",
     "direction: [-1.0, 0.5, 0.0], min: 0.0, max: 0.7167}     # [A]\n  - {name: C1y",
     "thrusters[0].direction", "name: C1x"),
    ("name: C2x, position: [-0.15, 0.15, 0.0], direction: [1.0, 0.0, 0.0], min: 0.0, max: 0.7167}",
     "name: C2x, position: [-0.15, 0.15, 0.0], direction: [1.0, 0.0, 0.0], min: 0.9, max: 0.7167}",
     "thrusters[2].min", "name: C2x"),
    ("name: C3x, position: [-0.15, -0.15, 0.0],", "name: C3x, position: [-0.15, -0.15],",
     "thrusters[4].position", "name: C3x"),
    ("kind: space", "kind: orbital", "kind", "kind: orbital"),
    ("  U: [1.42, 1.42, 1.42, 0.24, 0.24, 0.24]", "  U: [1.42, 1.42, 1.42, 0.24, 0.24]", "limits.U", "U: [1.42"),
    ("  D: [0.64,", "  Dx: [0.64,", "limits.Dx", "Dx: [0.64"),
]


@pytest.mark.parametrize(("old", "new", "field", "marker"), CASES)
def test_bad_files_name_field_and_line(tmp_path: Path, old: str, new: str, field: str, marker: str) -> None:
    src = (data_dir() / "atmos.yaml").read_text()
    assert old in src
    bad = src.replace(old, new, 1)
    f = tmp_path / "bad.yaml"
    f.write_text(bad)
    with pytest.raises(SpacevalError) as exc:
        load_platform(f)
    msg = str(exc.value)
    m = re.match(r"(.+):(\d+): field (\S+): ", msg)
    assert m, msg
    assert m.group(1) == str(f)
    assert m.group(3) == field, msg
    assert int(m.group(2)) == _line_of(bad, marker), msg


def test_missing_block_and_underwater_needs_hydro(tmp_path: Path) -> None:
    src = (data_dir() / "bluerov2_heavy.yaml").read_text()
    start = src.index("hydro:")
    end = src.index("# Thrusters (T200)")
    f = tmp_path / "rov.yaml"
    f.write_text(src[:start] + src[end:])
    with pytest.raises(SpacevalError, match=r"field hydro: missing required field"):
        load_platform(f)
    g = tmp_path / "syntax.yaml"
    g.write_text("kind: [space\n")
    with pytest.raises(SpacevalError, match=r"syntax.yaml:\d+"):
        load_platform(g)
