"""The notebook-style example runs end to end and its numbers hang together (it is also the API's smoke test)."""

from __future__ import annotations

import runpy

import matplotlib
import numpy as np
import pytest

from .conftest import ROOT

EXAMPLE = ROOT / "examples" / "notebook_validation.py"


@pytest.fixture(scope="module")
def ns():
    matplotlib.use("Agg")  # the test, not the library, picks the backend
    import matplotlib.pyplot as plt

    out = runpy.run_path(str(EXAMPLE), run_name="__main__")
    yield out
    plt.close("all")


def test_example_plans_maps_flies_and_judges(ns) -> None:
    res, cert, mapping, v = ns["res"], ns["cert"], ns["mapping"], ns["verdict"]
    assert cert.certified and res.rho > 0 and res.mode == "lexicographic"
    assert ns["rho_check"] == pytest.approx(res.rho, abs=1e-6)
    assert mapping.summary()["certified"]
    # the verdict is consistent with its own parts and with summary.json's keys
    d = v.as_dict()
    assert d["verdict"] == v.verdict == ("PASS" if v.satisfied and v.disturbance.within_bounds else "FAIL")
    assert d["delta"] == v.delta and d["robustness"] == v.robustness
    assert {"delta", "robustness", "robustness_knots", "satisfied", "disturbance_within_bounds",
            "first_exceedance_s", "verdict", "reason", "space_equivalent_disturbance"} <= set(d)
    # the log covers the mission from t = 0 at the plant rate
    log = ns["log"]
    assert log.plant.t[0] == pytest.approx(0.0) and log.plant.t[-1] >= mapping.scaling.t_f_underwater - 0.011


def test_example_current_along_y_changes_only_the_current(ns) -> None:
    sc, sc_y, log, log_y = ns["sc"], ns["sc_y"], ns["log"], ns["log_y"]
    assert sc_y.plant.current.velocity_w[1] == pytest.approx(sc.plant.current.velocity_w[0])
    assert sc_y.plant.current.velocity_w[0] == 0.0
    assert sc_y.plant.tether == sc.plant.tether and sc_y.plant.mismatch == sc.plant.mismatch
    assert sc_y.knots is sc.knots and sc_y.seed == sc.seed
    # the true external force follows the current: mostly x in the first run, mostly y in the second
    fx, fy = (np.abs(log.plant["d_true"][:, i]).mean() for i in (0, 1))
    gx, gy = (np.abs(log_y.plant["d_true"][:, i]).mean() for i in (0, 1))
    assert gy > fy and fx > gx
    # and so does the estimate the verdict checks (peak ratio on Fy grows)
    v, v_y = ns["verdict"], ns["verdict_y"]
    assert v_y.disturbance.peak_ratio["Fy"] > v.disturbance.peak_ratio["Fy"]


def test_example_draws_figures_without_saving(ns) -> None:
    from matplotlib.figure import Figure

    assert isinstance(ns["fig"], Figure) and len(ns["fig"].axes) == 2
    lines = ns["ax_xy"].get_lines()
    assert len(lines) == 3  # both runs and the plan
    df = ns["log_y"].to_pandas("estimate/underwater")
    assert list(df.columns[:6]) == [f"d_hat.{a}" for a in ("Fx", "Fy", "Fz", "tx", "ty", "tz")]
    np.testing.assert_array_equal(df["d_hat.Fy"].to_numpy(), ns["log_y"].estimates["underwater"]["d_hat"][:, 1])
