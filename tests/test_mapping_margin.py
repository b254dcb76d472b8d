"""``alpha_cap: underwater`` keeps a margin, and the mapping warns when the underwater plan is > 3× as long.

The case built for it: the planar mission flown by a BlueROV2 whose world-frame disturbance box is D̄_F = 15 N
(instead of 10 N). Its every-attitude α bound, (21 N)/(15 N·√2) = 0.990, is below the planar α* = 1.318, so the
mission must cap α; at the bound (no margin) the robot has no surge authority left at yaw 45°, which the plan
flies through, and the time scaling stretches the plan to hours.
"""

from __future__ import annotations

import math
import re
import warnings
from pathlib import Path

import numpy as np
import pytest

from spaceval.cli import main
from spaceval.errors import SpacevalError
from spaceval.mapping.io import SLOWDOWN_WARN, map_knots, map_plan
from spaceval.mission import load_mission
from spaceval.planning import plan, write_plan
from spaceval.planning.planner import (
    UNDERWATER_CAP_FRACTION,
    alpha_cap_value,
    resolve_options,
    underwater_alpha_at,
)

from .conftest import ROOT

PLANAR = ROOT / "missions" / "planar.yaml"
ROV = ROOT / "src" / "spaceval" / "platforms" / "data" / "bluerov2_heavy.yaml"


def _big_d_mission(d: Path, cap: str = "underwater") -> Path:
    rov = ROV.read_text()
    old = "  D: [10.0, 10.0, 10.0, 5.0, 5.0, 5.0]"
    assert old in rov
    (d / "rov_bigd.yaml").write_text(rov.replace(old, "  D: [15.0, 15.0, 10.0, 5.0, 5.0, 5.0]")
                                     .replace("name: bluerov2_heavy", "name: rov_bigd"))
    text = PLANAR.read_text().replace("underwater: bluerov2_heavy}", "underwater: rov_bigd.yaml}")
    text = text.replace("name: planar", "name: planar_bigd") + f"  alpha_cap: {cap}\n"
    p = d / "planar_bigd.yaml"
    p.write_text(text)
    return p


@pytest.fixture(scope="module")
def bigd(tmp_path_factory):
    d = tmp_path_factory.mktemp("bigd")
    m = load_mission(_big_d_mission(d))
    return d, m, plan(m)


@pytest.fixture(scope="module")
def no_margin(bigd):
    d, m, _ = bigd
    return plan(m, alpha_cap={"underwater": 1.0})


def test_the_bound_every_attitude_is_the_rotated_surge_face(bigd) -> None:
    _, m, _ = bigd
    # planar: the surge face (21 N) against the 15 N box seen at yaw 45°: 15·√2; level, so no hold on it
    assert alpha_cap_value(m, m.planner) == pytest.approx(21 / (15 * math.sqrt(2)), rel=1e-5)


def test_the_cap_with_margin_maps_to_a_moderate_duration(bigd) -> None:
    d, m, res = bigd
    every = alpha_cap_value(m, m.planner)
    info = res.extra["alpha_cap"]
    assert info["fraction"] == UNDERWATER_CAP_FRACTION == 0.95
    # the plan at the bound flew an attitude where the robot had no margin: re-planned under the margin
    assert info["replanned"] and info["first_plan"]["margin"] < 0.01
    assert res.alpha == pytest.approx(UNDERWATER_CAP_FRACTION * every, rel=1e-6)
    assert res.rho == pytest.approx(0.25, abs=1e-6)
    # the margin, checked independently on the returned plan's own knot attitudes
    at = underwater_alpha_at(m, res.pose())
    assert res.alpha <= UNDERWATER_CAP_FRACTION * at.min() * (1 + 1e-9)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no slowdown warning
        mp = map_plan(m, res)
    s = mp.scaling
    assert math.isfinite(s.t_f_underwater) and s.t_f_underwater < SLOWDOWN_WARN * s.t_f_space
    assert mp.summary()["certified"] and mp.warnings == []


def test_without_margin_the_plan_stretches_and_map_warns(bigd, no_margin, tmp_path: Path, capsys) -> None:
    d, m, _ = bigd
    res = no_margin
    assert res.alpha == pytest.approx(alpha_cap_value(m, m.planner), rel=1e-6)  # f = 1: the bound itself
    assert res.extra["alpha_cap"]["replanned"] is False
    with pytest.warns(UserWarning, match=r"× the space plan's 75 s") as rec:
        mp = map_plan(m, res)
    s = mp.scaling
    assert s.t_f_underwater > SLOWDOWN_WARN * s.t_f_space
    text = str(rec[0].message)
    assert f"{s.t_f_underwater:.4g} s" in text and "rov_bigd" in text and "alpha_cap" in text
    assert mp.summary()["warnings"] == [text]
    # the α it names does map this plan within 3× (and the warning's bisection is not far below it)
    good = float(re.search(r"within 3× at α ≤ ([0-9]+\.[0-9]+)", text).group(1))
    assert 0 < good < res.alpha
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        ok = map_knots(m, res.pose(), res.velocity(), res.dt, good, res.rho)
    assert ok.scaling.t_f_underwater <= SLOWDOWN_WARN * 75
    with pytest.warns(UserWarning):
        map_knots(m, res.pose(), res.velocity(), res.dt, good + 0.01, res.rho)
    # the CLI prints it as a warning line and still writes the mapping (exit 0); the plan is written with a mission
    # file that asks for it (alpha_cap: {underwater: 1.0}): map re-verifies the plan against its mission
    m1 = load_mission(_big_d_mission(tmp_path, "{underwater: 1.0}"))
    out = tmp_path / "plan"
    write_plan(res, out, m1)
    capsys.readouterr()
    assert main(["map", str(out)]) == 0
    err = capsys.readouterr().err
    assert err.count("spaceval: warning: the underwater plan takes") == 1
    assert (out / "mapping.json").is_file()


def test_bad_alpha_cap_values_are_refused(tmp_path: Path, capsys) -> None:
    m = load_mission(PLANAR)
    for bad in ({"underwater": 1.5}, {"underwater": 0}, {"underwater": "half"}, {"surface": 0.5}, "underwatr",
                -1.0, math.nan):
        with pytest.raises(SpacevalError, match="alpha_cap"):
            resolve_options(m, alpha_cap=bad)
    assert resolve_options(m, alpha_cap={"underwater": 0.8}).alpha_cap == {"underwater": 0.8}
    # in a mission file: one line naming the file, the line and the field, exit 2
    p = tmp_path / "bad.yaml"
    p.write_text(PLANAR.read_text() + "  alpha_cap: {underwater: 1.5}\n")
    assert main(["spec", "check", str(p)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and f"{p}:" in err and "planner.alpha_cap" in err


def test_the_shipped_3d_mission_keeps_its_plan_under_the_margin() -> None:
    """inspection3d is capped with `alpha_cap: underwater`; its plan keeps 6.6 % of margin at its own knot
    attitudes, so the margin changes nothing: α* is the every-attitude bound and it maps 90 → 94.5 s, silently."""
    m = load_mission(ROOT / "missions" / "inspection3d.yaml")
    res = plan(m)
    info = res.extra["alpha_cap"]
    assert not info["replanned"] and info["margin"] > 1 - UNDERWATER_CAP_FRACTION
    assert res.alpha == pytest.approx(alpha_cap_value(m, m.planner), abs=1e-6)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        mp = map_plan(m, res)
    assert mp.scaling.t_f_underwater == pytest.approx(94.52, abs=0.01)
    assert np.isfinite(mp.scaling.t_f_underwater) and mp.warnings == []
