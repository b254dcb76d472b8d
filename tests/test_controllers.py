"""Controllers as plugins: the built-in NMPC through the plugin path, user controllers, protocol errors, and the
example PD controller checked against its own gains."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest

from spaceval.cli import main
from spaceval.errors import SpacevalError
from spaceval.mission import load_mission
from spaceval.sim.config import WrenchProfileConfig
from spaceval.validation.controllers import ControllerError, ControllerSpec, Wrench, registered, resolve
from spaceval.validation.pipeline import ValidateOptions, prepare
from spaceval.validation.scenario import Knots, fly, space_scenario, underwater_scenario

from .conftest import ROOT

PLANAR = ROOT / "missions" / "planar.yaml"
PD = str(ROOT / "examples" / "controllers" / "pd.py") + ":make"
SLUGGISH = str(ROOT / "examples" / "controllers" / "sluggish.py") + ":make"


@pytest.fixture(scope="module")
def prepared():
    return prepare(load_mission(PLANAR), ValidateOptions(nonlinear_certificate=False))


def _uw(prepared, **kw):
    return underwater_scenario(prepared.mission, prepared.mapping, prepared.plan.alpha, 0.5,
                               plan_pose=prepared.plan.pose(), compiled=False, **kw)


def _sp(prepared, **kw):
    return space_scenario(prepared.mission, prepared.plan, prepared.plan.alpha, 0.5, compiled=False, **kw)


class Passthrough:
    """A user controller that wraps the built-in NMPC unchanged."""

    def __init__(self, inner):
        self.inner = inner
        self.steps = 0

    def reset(self):
        self.inner.reset()

    def step(self, t, x, d_hat):
        self.steps += 1
        return self.inner.step(t, x, d_hat)


@pytest.mark.parametrize("role", ["underwater", "space"])
def test_a_wrapper_of_the_builtin_nmpc_reproduces_the_builtin_run_bit_for_bit(prepared, role) -> None:
    sc = _uw(prepared) if role == "underwater" else _sp(prepared)
    sc = dataclasses.replace(sc, knots=_shorter(sc.knots, 20.0))
    ref = fly(sc)
    made = []

    def factory(ctx):
        made.append(Passthrough(ctx.default_controller()))
        return made[-1]

    log = fly(sc, controller=factory)
    assert made and made[0].steps > 300  # it did fly (a dry step plus 20 Hz over 25 s)
    for stream in ("plant", "control"):
        for key in ("x_true", "u_cmd") if stream == "plant" else ("u", "u_space", "d_hat"):
            a, b = ref.streams[stream][key], log.streams[stream][key]
            assert a.shape == b.shape and np.max(np.abs(a - b)) <= 1e-12, (stream, key)
    assert log.meta["controller_provenance"]["entry"].endswith("factory")
    assert ref.meta["controller_provenance"]["entry"] == "nmpc"


def _shorter(knots: Knots, t_end: float) -> Knots:
    keep = knots.t <= t_end + 1e-9
    return Knots(knots.t[keep], knots.pos[keep], knots.vel_W[keep], knots.quat[keep], knots.omega_B[keep])


class _Bad:
    def __init__(self, kind, after=0.0):
        self.kind, self.after = kind, after

    def reset(self):
        pass

    def step(self, t, x, d_hat):
        u = np.zeros(6)
        if t < self.after:
            return Wrench(u)
        if self.kind == "array":
            return u
        if self.kind == "nan":
            u[2] = np.nan
            return Wrench(u)
        if self.kind == "shape":
            return Wrench(np.zeros(5))
        raise ZeroDivisionError("gain / 0")


class _NoReset:
    def step(self, t, x, d_hat):
        return Wrench(np.zeros(6))


@pytest.mark.parametrize("kind, after, fragment", [
    ("array", 0.0, "step() returned a ndarray, not an object with a wrench u"),
    ("nan", 0.0, "u[2] is nan (not finite)"),
    ("shape", 0.0, "u has shape (5,), expected (6,)"),
    ("raise", 0.0, "step() raised ZeroDivisionError: gain / 0"),
    ("nan", 2.0, "u[2] is nan (not finite)"),
    ("raise", 2.0, "step() raised ZeroDivisionError: gain / 0"),
])
def test_a_controller_that_breaks_its_protocol_ends_the_run_with_one_line(prepared, kind, after, fragment) -> None:
    sc = dataclasses.replace(_sp(prepared), knots=_shorter(_sp(prepared).knots, 6.0), preroll_s=0.0)
    with pytest.raises(ControllerError) as e:
        fly(sc, controller=lambda ctx: _Bad(kind, after))
    msg = str(e.value)
    assert "\n" not in msg and fragment in msg and "controller '" in msg
    assert f"at t = {after:.2f} s" in msg  # the dry call (t = 0) or the step that failed mid-run


def test_a_controller_without_reset_is_refused_before_the_run(prepared) -> None:
    sc = _sp(prepared)
    with pytest.raises(ControllerError, match=r"returned a _NoReset without reset\(\)"):
        fly(sc, controller=lambda ctx: _NoReset())


def test_entries_resolve_by_name_module_and_file_with_provenance(tmp_path: Path, monkeypatch) -> None:
    f, prov = resolve(ControllerSpec("nmpc"))
    assert prov["target"] == "spaceval.validation.controllers:nmpc" and prov["version"].startswith("spaceval")
    f, prov = resolve(ControllerSpec("examples/controllers/pd.py:make", {"zeta": 0.8}, str(ROOT)))
    assert callable(f) and prov["params"] == {"zeta": 0.8} and len(prov["sha256"]) == 64
    with pytest.raises(SpacevalError, match="unknown controller 'pd'"):
        resolve(ControllerSpec("pd"))
    with pytest.raises(SpacevalError, match="cannot import module 'no_such_lab.ctrl'"):
        resolve(ControllerSpec("no_such_lab.ctrl:make"))
    bad = tmp_path / "broken.py"
    bad.write_text("raise RuntimeError('boom at import')\n")
    with pytest.raises(SpacevalError, match="importing .*broken.py failed: RuntimeError: boom at import"):
        resolve(ControllerSpec(f"{bad}:make"))
    # an installed package's entry point is a registered name
    import importlib.metadata as md

    ep = md.EntryPoint("mylab", "spaceval.validation.controllers:nmpc", "spaceval.controllers")
    from spaceval.validation import controllers as ctl

    monkeypatch.setattr(md, "entry_points", lambda group=None: [ep] if group == "spaceval.controllers" else [])
    ctl._registered.cache_clear()  # the entry points are read once per process
    monkeypatch.setattr(ctl, "_registered", ctl._registered.__wrapped__)
    assert registered()["mylab"] == "spaceval.validation.controllers:nmpc"
    assert resolve(ControllerSpec("mylab"))[1]["target"] == "spaceval.validation.controllers:nmpc"


def test_the_pd_controller_settles_at_the_error_its_gains_predict(prepared) -> None:
    """A constant world force F that the PD does not cancel (cancel_disturbance false) leaves x − x_ref =
    F / (m ω_p²) on the spacecraft model (ATMOS on a floor without its field), and nothing on the other axes."""
    sc = _sp(prepared, nominal_plant=True, preroll_s=0.0, controller_velocity="measured")
    k = sc.knots
    hold = Knots(np.array([0.0, 40.0]), np.repeat(k.pos[:1], 2, 0), np.zeros((2, 3)), np.repeat(k.quat[:1], 2, 0),
                 np.zeros((2, 3)))
    F = 0.3  # N, well inside ATMOS's 1.42 N
    sc = dataclasses.replace(sc, knots=hold, plant=dataclasses.replace(
        sc.plant, wrench=WrenchProfileConfig(profile="constant", amplitude=(F, 0.0, 0.0, 0.0, 0.0, 0.0))))
    omega = 0.8
    spec = ControllerSpec(PD, {"omega_pos": omega, "cancel_disturbance": False, "feedforward": False})
    log = fly(sc, controller=spec)
    x = log.plant["x_true"]
    t = log.plant.t
    late = t > 30.0
    m = sc.space_platform.rigid_body.mass
    expected = F / (m * omega**2)
    err = x[late, 0] - hold.pos[0, 0]
    assert abs(float(np.mean(err)) - expected) < 0.03 * expected, (float(np.mean(err)), expected)
    assert float(np.ptp(err)) < 0.02 * expected  # settled
    assert np.max(np.abs(x[late, 1] - hold.pos[0, 1])) < 1e-3 * expected + 1e-6
    # with the estimate cancelled, the same force leaves (almost) no error
    log2 = fly(sc, controller=ControllerSpec(PD, {"omega_pos": omega, "feedforward": False}))
    err2 = log2.plant["x_true"][late, 0] - hold.pos[0, 0]
    assert abs(float(np.mean(err2))) < 0.1 * expected


def test_cli_flies_plugin_controllers_and_records_them(tmp_path: Path, capsys) -> None:
    out = tmp_path / "run"
    rc = main(["validate", str(PLANAR), "-o", str(out), "--seed", "0", "--no-compile", "--json", "--quiet",
               "--controller", f"underwater={PD}", "--controller-params", "underwater={zeta: 0.95}",
               "--controller", f"space={SLUGGISH}"])
    assert rc == 0
    s = json.loads((out / "summary.json").read_text())
    uw, sp = s["underwater"], s["space"]
    assert uw["controller"]["entry"] == PD and uw["controller"]["params"] == {"zeta": 0.95}
    assert sp["controller"]["entry"] == SLUGGISH and sp["verdict"] == "FAIL"
    assert uw["verdict"] == "PASS"
    assert s["platforms"]["underwater"]["name"] == "bluerov2_heavy" and len(s["platforms"]["underwater"]["sha256"]) == 64
    assert uw["platforms"]["robot"]["sha256"] == s["platforms"]["underwater"]["sha256"]
    html = (out / "index.html").read_text()
    assert "pd.py:make" in html and s["platforms"]["underwater"]["sha256"][:12] in html
    capsys.readouterr()
    for bad, fragment in ((["--controller", "sideways=nmpc"], "expected SIDE=ENTRY"),
                          (["--controller", "underwater=nope_mod:make"], "cannot import module 'nope_mod'"),
                          (["--controller-params", "underwater=[1, 2]"], "must be a mapping")):
        rc = main(["validate", str(PLANAR), "-o", str(tmp_path / "bad"), *bad])
        err = capsys.readouterr().err
        assert rc == 2 and fragment in err and "Traceback" not in err
        assert not (tmp_path / "bad").exists()
