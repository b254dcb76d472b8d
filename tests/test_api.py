"""The public API: every exported name resolves, importing the library picks no Matplotlib backend, and the
stages compose on values (a scenario is changed with dataclasses.replace and checks itself)."""

from __future__ import annotations

import dataclasses
import os
import pickle
import subprocess
import sys

import numpy as np
import pytest

import spaceval
from spaceval.errors import SpacevalError


def test_every_public_name_resolves() -> None:
    for name in spaceval.__all__:
        assert getattr(spaceval, name) is not None, name
    with pytest.raises(AttributeError):
        spaceval.no_such_name  # noqa: B018


def test_importing_the_library_switches_no_backend_and_stays_off_pyplot() -> None:
    code = (
        "import matplotlib; before = matplotlib.get_backend()\n"
        "import sys, spaceval.report.writer, spaceval.report.figures, spaceval.validation.pipeline, spaceval.cli\n"
        "import spaceval.geometry.plot, spaceval.planning.plan_io\n"
        "assert 'matplotlib.pyplot' not in sys.modules, 'pyplot imported'\n"
        "assert matplotlib.get_backend() == before, (before, matplotlib.get_backend())\n"
        "print('ok')\n"
    )
    env = {**os.environ, "MPLBACKEND": "svg"}
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=120)
    assert out.returncode == 0 and out.stdout.strip() == "ok", out.stderr


def test_scenarios_are_values_that_check_themselves() -> None:
    from spaceval import map_plan, plan, underwater_scenario
    from spaceval.mission import parse_mission

    from .conftest import ROOT

    text = (ROOT / "missions" / "planar.yaml").read_text()
    # a short mission keeps this fast: visit A, end in Xf
    text = text.replace("formula: F[20,25] in(A) & F[0,37] in(B) & (G[50,55] in(C1) | G[50,55] in(C2))",
                        "formula: F[10,15] in(A)").replace("horizon: 75 ", "horizon: 30 ")
    m = parse_mission(text, "short.yaml")
    res = plan(m)
    mp = map_plan(m, res)
    sc = underwater_scenario(m, mp, res.alpha, 0.5)
    assert sc.platform.name == "bluerov2_heavy" and sc.space_platform.name == "atmos"
    assert sc.plan_rho == pytest.approx(res.rho) and sc.plan_pose.shape == res.pose().shape
    with pytest.raises(dataclasses.FrozenInstanceError):
        sc.seed = 3  # type: ignore[misc]
    assert dataclasses.replace(sc, seed=3).seed == 3 and sc.seed == 0
    back = pickle.loads(pickle.dumps(sc))  # campaigns ship scenarios to workers
    assert back.plant == sc.plant and np.array_equal(back.knots.quat, sc.knots.quat) and back.formula == sc.formula
    with pytest.raises(SpacevalError, match="controller_velocity"):
        dataclasses.replace(sc, controller_velocity="psychic")
    with pytest.raises(SpacevalError, match="pre-roll"):
        dataclasses.replace(sc, preroll_s=-1.0)
    with pytest.raises(SpacevalError, match="disturbance scale"):
        underwater_scenario(m, mp, res.alpha, -0.5)
    # the plant options pass through to the disturbance builder: a current along y sized on D̄_Fy
    sc_y = underwater_scenario(m, mp, res.alpha, 0.5, current_direction_w=(0.0, 1.0, 0.0))
    v = sc_y.plant.current.velocity_w
    assert v[0] == 0.0 and v[1] > 0.0 and dict(sc_y.plant.notes)["current_target_drag_n"] == pytest.approx(
        0.5 * res.alpha * sc.platform.D_bar[1])
