"""The reports' HTML content, without a browser (tests/test_report_browser.py opens the same reports in one).

Two kinds of input: summaries written here (old ones without the ``inputs``/``claim``/``critical`` keys, a FAIL
with its deciding sub-formula, a PASS with δ > ρ*, the paper's missions and an edited copy), so that each rule of
docs/report.md is checked on exactly the case it is about; and real reports — a short planar mission validated
(both runs), the same run recorded and judged, a run with the deliberately sluggish controller (φ violated), a
short 3-D mission (BlueROV2 and the CubeSat in Basilisk) and a 4-run campaign — whose directories the browser
test reuses (:func:`report_dir`, computed once per session).
"""

from __future__ import annotations

import copy
import hashlib
import html as html_mod
import re
from html.parser import HTMLParser
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from spaceval.report.html import PAPER, paper_mission, render_report
from spaceval.report.interactive import MAX_POINTS, _spans, decimate, region_boxes, region_label_positions
from spaceval.report.labels import Box2D, overlapping, place_labels
from spaceval.report.page import table

from .conftest import ROOT, validate_with_preroll

SMALL = ROOT / "tests" / "data" / "judge_small.yaml"
CAMPAIGN_SMALL = ROOT / "tests" / "data" / "campaign_small.yaml"
PLANAR = ROOT / "missions" / "planar.yaml"
INSPECTION = ROOT / "missions" / "inspection3d.yaml"
SLUGGISH = str(ROOT / "examples" / "controllers" / "sluggish.py") + ":make"
PREROLL = 2.0

# a short 3-D mission: BlueROV2 underwater, the CubeSat in Basilisk, a pointing cone (≈ 25 s to validate)
SMALL3D = """\
name: report_small3d
dimensions: [x, y, z, roll, pitch, yaw]
horizon: 9
dt: 1.5
regions:
  X0: {dims: [x, y, z], center: [2, 0, 0], widths: [0.5, 0.5, 0.5], color: tab:green}
  A:  {dims: [x, y, z], center: [2.3, 0.2, 0.25], widths: [0.5, 0.5, 0.5], point: {axis: [1, 0, 0], dir: [1, 0, 0], angle: pi/8}, color: tab:red}
  Xf: {dims: [x, y, z], center: [2.2, 0, 0], widths: [0.5, 0.5, 0.5], color: tab:olive}
formula: F[3,6] in(A)
initial: X0
final: Xf
workspace: {x: [0, 5], y: [-2, 2], z: [-1.25, 1.25]}
platforms: {space: cubesat, underwater: bluerov2_heavy}
planner: {mode: lexicographic}
"""


# --- the real reports (shared with the browser test) ------------------------------------------------------------

_DIRS: dict[str, Any] = {}


def _validate_small(base: Path) -> dict[str, Any]:
    """The short planar mission validated with figures (both runs), and the underwater run's whole log (with its
    pre-roll: a recording starts before the mission) for the judge."""
    from spaceval.validation.pipeline import ValidateOptions

    out = base / "validate_small"
    opts = ValidateOptions(nonlinear_certificate=False, logs=False, preroll_s=PREROLL)
    summary, full = validate_with_preroll(SMALL, out, opts)
    uw = [log for log in full if "estimate/underwater" in log.streams]  # the underwater flights (dual EKF)
    return {"dir": out, "summary": summary, "log": uw[-1]}


def report_dir(factory: pytest.TempPathFactory, name: str) -> Path:
    """The directory of one real report (computed once per session): ``validate`` (the short planar mission),
    ``judge`` (its underwater run recorded and judged), ``sluggish`` (the sluggish controller at S = 1.5: φ violated), ``validate3d`` (a short 3-D
    mission) or ``campaign`` (4 runs of the campaign test mission, one full report of its worst run)."""
    if name in _DIRS:
        return _DIRS[name]["dir"]
    base = _DIRS.setdefault("@base", {"dir": factory.mktemp("reports")})["dir"]
    if name == "validate":
        _DIRS[name] = _validate_small(base)
    elif name == "judge":
        from spaceval.recordings.csvlog import read_csv, write_csv
        from spaceval.recordings.series import ConditionOptions
        from spaceval.recordings.simulated import recording_from_runlog
        from spaceval.report.recorded import judge_to_dir
        from spaceval.validation.recorded import JudgeOptions

        report_dir(factory, "validate")
        sim = _DIRS["validate"]
        csv = write_csv(recording_from_runlog(sim["log"]), base / "run.csv")
        out = base / "judge"
        s = judge_to_dir(read_csv(csv), sim["dir"], out, JudgeOptions(condition=ConditionOptions(start_s=PREROLL)))
        _DIRS[name] = {"dir": out, "summary": s}
    elif name == "sluggish":
        from spaceval.report.writer import validate
        from spaceval.validation.controllers import ControllerSpec
        from spaceval.validation.pipeline import ValidateOptions

        out = base / "sluggish"
        # the sluggish controller does not hold the robot against 1.5·α*·D: the robot misses Xf (φ violated)
        opts = ValidateOptions(nonlinear_certificate=False, logs=False, space_run=False, preroll_s=PREROLL,
                               disturbance_scale=1.5, controllers={"underwater": ControllerSpec(SLUGGISH)})
        _DIRS[name] = {"dir": out, "summary": validate(SMALL, out, opts)}
    elif name == "validate3d":
        from spaceval.report.writer import validate
        from spaceval.validation.pipeline import ValidateOptions

        mission = base / "report_small3d.yaml"
        mission.write_text(SMALL3D, encoding="utf-8")
        out = base / "validate3d"
        opts = ValidateOptions(nonlinear_certificate=False, logs=False, preroll_s=PREROLL)
        _DIRS[name] = {"dir": out, "summary": validate(mission, out, opts)}
    elif name == "campaign":
        from spaceval.campaign.driver import run_campaign
        from spaceval.campaign.sampling import CampaignOptions

        out = base / "campaign"
        s = run_campaign(CAMPAIGN_SMALL, out, 4, CampaignOptions(seed=0, preroll_s=1.0), workers=1, worst=1,
                         processes=False)
        _DIRS[name] = {"dir": out, "summary": s}
    else:
        raise KeyError(name)
    return _DIRS[name]["dir"]


def report_summary(factory: pytest.TempPathFactory, name: str) -> dict[str, Any]:
    report_dir(factory, name)
    return _DIRS[name]["summary"]


# --- helpers --------------------------------------------------------------------------------------------------


class _Tables(HTMLParser):
    """Every table's header cells (``<th>`` of its ``<thead>``) and every ``<th>``'s text."""

    def __init__(self) -> None:
        super().__init__()
        self.headers: list[list[str]] = []
        self.all_th: list[str] = []
        self._in_head = self._in_th = False
        self._text = ""

    def handle_starttag(self, tag: str, attrs: Any) -> None:
        if tag == "table":
            self.headers.append([])
        elif tag == "thead":
            self._in_head = True
        elif tag == "th":
            self._in_th, self._text = True, ""

    def handle_endtag(self, tag: str) -> None:
        if tag == "thead":
            self._in_head = False
        elif tag == "th":
            self._in_th = False
            self.all_th.append(self._text.strip())
            if self._in_head:
                self.headers[-1].append(self._text.strip())

    def handle_data(self, data: str) -> None:
        if self._in_th:
            self._text += data


def assert_tables_have_headers(text: str) -> None:
    p = _Tables()
    p.feed(text)
    assert p.headers, "no table"
    for h in p.headers:
        assert h and all(h), f"a table without a full header row: {h}"
    assert all(p.all_th), "an empty <th>"


def _text(page: str) -> str:
    """The page's visible text (tags and scripts removed, entities decoded)."""
    body = re.sub(r"<script.*?</script>", " ", page, flags=re.S)
    return html_mod.unescape(re.sub(r"<[^>]+>", " ", body))


def _links(page: str) -> list[str]:
    """The page's own links (not the strings inside plotly.js)."""
    return re.findall(r"href='([^'#][^']*)'", re.sub(r"(?s)<script.*?</script>", "", page))


def _sha(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _old_summary() -> dict[str, Any]:
    """A summary as written before the ``inputs``, ``claim``, ``critical``, ``delivered``, ``reason_code`` keys."""
    run = {"delta": 0.109, "delta_detail": {"delta": 0.109, "time": 37.7, "dim": "x", "per_dim": {"x": 0.109}},
           "robustness": 0.181, "robustness_knots": 0.17, "satisfied": True, "satisfaction": "satisfied",
           "disturbance_within_bounds": True, "first_exceedance_s": None, "first_exceedance_axis": None,
           "disturbance": {"within_bounds": True, "fraction_inside": dict.fromkeys(("Fx", "Fy", "Fz", "tx", "ty", "tz"),
                                                                                  1.0),
                           "peak_ratio": {"Fx": 0.46, "Fy": 0.1, "Fz": 0.2, "tx": 0.0, "ty": 0.1, "tz": 0.01}},
           "verdict": "PASS", "plant": "bluerov_water", "platform": "bluerov2_heavy", "realtime_factor": 100.0,
           "wall_time_s": 1.0, "solver": {"steps": 10, "median_ms": 0.5, "p99_ms": 1.0, "fallbacks": 0}, "reason": ""}
    return {"mission": "nomission", "mission_file": "/nonexistent/nomission.yaml", "alpha": 1.318, "rho": 0.25,
            "t_f_space": 75.0, "t_f_underwater": 80.2, "speedup": 0.935, "disturbance_scale": 0.5, "seed": 0,
            "underwater": run, "space": None, "files": ["summary.json", "index.html"]}


# --- rules, on summaries written here ----------------------------------------------------------------------------


def test_an_old_summary_is_reported_with_not_recorded_marks() -> None:
    page = render_report(_old_summary())
    text = _text(page)
    assert "not recorded" in text
    assert "nomission" in text and "PASS" in text
    assert "Paper versus this run" not in text
    assert "<script" not in page  # no figures: no plotly.js either
    # the claim falls back to nothing it cannot know, the inputs to the summary's own keys
    assert "seed" in text and "0.5" in text
    assert_tables_have_headers(page)


def test_a_table_without_a_header_is_refused() -> None:
    with pytest.raises(ValueError, match="heading"):
        table([("a", 1)], ("", ""))
    assert "<th scope='col'>quantity</th>" in table([("a", 1)], ("quantity", "value"))


def test_the_paper_table_is_only_for_the_paper_missions_as_shipped(tmp_path: Path) -> None:
    for name in PAPER:
        shipped = ROOT / "missions" / f"{name}.yaml"
        s = _old_summary()
        s["mission"] = name
        s["inputs"] = {"mission": {"name": name, "file": str(shipped), "sha256": _sha(shipped)}}
        assert paper_mission(s)[0], name
        assert "Paper versus this run" in render_report(s)
        # an edited copy that kept the name is not the paper's mission
        edited = tmp_path / f"{name}.yaml"
        edited.write_text(shipped.read_text(encoding="utf-8") + "\n# edited\n", encoding="utf-8")
        s["inputs"]["mission"] = {"name": name, "file": str(edited), "sha256": _sha(edited)}
        ok, why = paper_mission(s)
        assert not ok and "differs" in why
        assert "Paper versus this run" not in render_report(s)
    # another mission with the shipped file's content: not in the paper
    s = _old_summary()
    s["inputs"] = {"mission": {"name": "campaign_small", "sha256": _sha(PLANAR)}}
    assert not paper_mission(s)[0]
    # an old summary without the hash: the file as it is now decides (here: the shipped one)
    s = _old_summary()
    s["mission"], s["mission_file"] = "planar", str(PLANAR)
    assert paper_mission(s)[0]
    s["mission_file"] = str(tmp_path / "gone.yaml")
    assert not paper_mission(s)[0]


def _failing() -> dict[str, Any]:
    s = _old_summary()
    uw = s["underwater"]
    uw.update(verdict="FAIL", satisfied=False, satisfaction="violated", robustness=-0.0731,
              reason_code="phi_violated", reason="φ_uw violated under the premise (ρ = -0.0731 with d̂ inside α*·D "
              "throughout): the controller failed a disturbance the claim covers; decided by in(B)",
              critical={"formula": "in(B)", "time": 35.7123, "value": -0.0731, "face": "x >= 1.75",
                        "path": ["in(X0) & F[0,39.563410603870594] in(B)", "F[0,39.563410603870594] in(B)", "in(B)"],
                        "negated": False})
    return s


def test_a_fail_names_the_deciding_sub_formula_its_time_and_face() -> None:
    page = render_report(_failing())
    m = re.search(r"<div class='critical'>(.*?)</div>", page, flags=re.S)
    assert m, "no critical box on a FAIL"
    box = _text(m.group(1))
    assert "in(B)" in box and "t = 35.71 s" in box and "x >= 1.75" in box
    assert "F[0,39.56] in(B)" in box  # the path, numbers shortened to 4 significant digits
    text = _text(page)
    assert "phi_violated" in text and "controller failed a disturbance the claim covers" in text
    # a FAIL of an old summary without the block says so
    s = _failing()
    del s["underwater"]["critical"]
    box = _text(re.search(r"<div class='critical'>(.*?)</div>", render_report(s), flags=re.S).group(1))
    assert "not recorded" in box


def test_a_pass_with_delta_above_rho_explains_why() -> None:
    s = _old_summary()
    s["underwater"].update(delta=0.297, delta_detail={"delta": 0.297, "time": 41.0, "dim": "x", "per_dim": {"x": 0.297}},
                           robustness=0.106)
    page = render_report(s)
    m = re.search(r"<div class='explain' id='explain-underwater'>(.*?)</div>", page, flags=re.S)
    assert m, "no explanation of δ > ρ* on a PASS"
    box = _text(m.group(1))
    assert "δ = 0.297 > ρ* = 0.25" in box and "executed robustness" in box and "0.106" in box
    assert "not ρ* − δ" in box and "wide" in box and "x at t = 41 s" in box
    # not for a PASS with δ < ρ*, nor for a FAIL with δ > ρ*
    assert "class='explain'" not in render_report(_old_summary())
    f = _failing()
    f["underwater"]["delta"] = 0.3
    assert "class='explain'" not in render_report(f)


def test_a_space_only_judgement_and_a_live_run_render() -> None:
    s = _old_summary()
    s["space"], s["underwater"] = s["underwater"], None
    s["space"]["platform"] = "atmos"
    s["recording"] = {"file": "/bags/run1", "format": "mcap", "topics": {"pose": {"source": "/mocap/pose",
                                                                                  "samples": 9000}},
                      "gaps": [{"role": "pose", "start_s": 1.0, "end_s": 1.2, "length_s": 0.2}], "gaps_total": 1,
                      "notes": ["sorted 3 out-of-order stamps"]}
    page = render_report(s)
    text = _text(page)
    assert "Recorded run of" in text and "on the space platform" in text and "/mocap/pose" in text
    assert "sorted 3 out-of-order stamps" in text and "Space run" in text
    assert_tables_have_headers(page)
    live = _old_summary()
    live.update(robot="px4:rov1", supervisor_events=[{"t": 12.5, "cause": "geofence", "detail": "x > 5"}],
                stopped={"t": 12.5, "cause": "geofence", "detail": "x > 5"})
    text = _text(render_report(live))
    assert "Live run" in text and "px4:rov1" in text and "geofence" in text


def test_inputs_and_claim_are_shown_from_the_summary() -> None:
    s = _old_summary()
    s["inputs"] = {"mission": {"name": "m1", "file": "/x/m1.yaml", "sha256": "ab" * 32},
                   "spec": "in(X0) & F[20.123456,25.0] in(A)", "spec_underwater": "F[21.385627353443564,26.7] in(A)",
                   "regions": {"A": {"dims": ["x", "y"], "lower": [2.0, -0.75], "upper": [2.5, -0.25]}},
                   "disturbance_scale": 0.5, "seed": 7,
                   "current": {"heading_deg": 30.0, "heading_mode": "cross-track", "mean_speed_mps": 0.115,
                               "variation": 0.1},
                   "controllers": {"underwater": {"entry": "nmpc", "file": "/c.py", "sha256": "cd" * 32}},
                   "platforms": {"underwater": {"name": "bluerov2_heavy", "file": "/p.yaml", "sha256": "ef" * 32,
                                                "shipped": True}},
                   "spaceval_version": "9.9.9"}
    s["claim"] = {"alpha": 1.318, "space": {"Fx": 0.8436, "tz": 0.01318}, "underwater": {"Fx": 13.18, "tz": 6.591}}
    s["underwater"]["delivered"] = {"requested": 0.5, "delivered": 0.4999, "per_axis": {"Fx": 0.4999, "Fy": 0.09},
                                    "peak": {"Fx": 6.59, "Fy": 1.19}, "peak_time_s": 28.4, "peak_axis": "Fx",
                                    "calibrated": True, "iterations": [{"sizing_scale": 0.5, "delivered": 0.44}],
                                    "tolerance": 0.01}
    s["current_search"] = [{"heading_deg": 0.0, "rho": 0.18, "delta": 0.11, "verdict": "PASS"},
                           {"heading_deg": 90.0, "rho": 0.12, "delta": 0.2, "verdict": "PASS"}]
    page = render_report(s)
    text = _text(page)
    for needle in ("m1", "/x/m1.yaml", "abababababab", "F[20.12,25] in(A)", "F[21.39,26.7] in(A)", "cross-track",
                   "0.115", "nmpc", "cdcdcdcdcdcd", "bluerov2_heavy", "efefefefefef", "9.9.9", "13.18", "6.591",
                   "0.8436", "0.01318", "0.4999", "28.4 s on Fx", "Adversarial heading search", "[2, -0.75]"):
        assert needle in text, needle
    assert_tables_have_headers(page)


def test_region_labels_do_not_overlap() -> None:
    from spaceval.mission import load_mission

    for path in (PLANAR, INSPECTION):
        m = load_mission(path)
        planes = [("x", "y")] if m.planar else [("x", "y"), ("x", "z"), ("y", "z")]
        for a, b in planes:
            pos = region_label_positions(m, a, b)
            named = region_boxes(m, a, b)
            sa, sb = _spans([bx for _, bx in named], m, a, b)
            assert not overlapping([pos[n] for n, _ in named], [bx.label for _, bx in named], sa, sb), (path.name, a, b)
    # boxes that share a centre (the 3-D mission's target and its top view, seen from above) get distinct places
    boxes = [Box2D("Obj", 3.75, 4.25, -0.25, 0.25), Box2D("Azb", 3.75, 4.25, -0.25, 0.25),
             Box2D("Ay", 3.75, 4.25, -1.0, -0.5)]
    pos = place_labels(boxes, (0, 6.5), (-2, 2))
    assert not overlapping(pos, [b.label for b in boxes], (0, 6.5), (-2, 2))


def test_decimation_keeps_peaks_and_bounds_the_points() -> None:
    rng = np.random.default_rng(1)
    for m in (10, MAX_POINTS, MAX_POINTS + 1, 8021, 100_000):
        y = rng.normal(size=m)
        y[m // 3], y[m // 2] = 50.0, -50.0
        k = decimate(y)
        assert len(k) <= MAX_POINTS and k[0] == 0 and k[-1] == m - 1 and np.all(np.diff(k) > 0)
        assert y[k].max() == 50.0 and y[k].min() == -50.0
    y2 = rng.normal(size=(5000, 3))
    y2[1234, 2] = -99.0
    assert 1234 in decimate(y2)


# --- rules, on real reports ---------------------------------------------------------------------------------------


def _page(factory: pytest.TempPathFactory, name: str) -> str:
    return (report_dir(factory, name) / "index.html").read_text(encoding="utf-8")


def test_validate_report_holds_the_inputs_claim_metrics_and_figures(tmp_path_factory) -> None:
    s = report_summary(tmp_path_factory, "validate")
    page = _page(tmp_path_factory, "validate")
    text = _text(page)
    assert_tables_have_headers(page)
    assert "Paper versus this run" not in text  # not one of the paper's missions
    inp = s.get("inputs") or {}
    assert "judge_small" in text
    if inp:  # the keys of the current summary, shown as written
        assert inp["mission"]["sha256"][:12] in text
        assert html_mod.unescape(inp["spec"]).split(" & ")[0] in text
        for region in inp["regions"]:
            assert region in text
    for role in ("underwater", "space"):
        assert s[role]["verdict"] in text and f"{s[role]['delta']:.4g}" in text
        assert f"{s[role]['robustness']:.4g}" in text
    # the interactive figures: plotly.js inline once, no CDN, no image the page depends on
    assert page.count("<script type='text/javascript'>") == 1
    assert not re.search(r"<script[^>]*\ssrc=", page) and "<link" not in page and "<img" not in page
    outside = re.sub(r"(?s)<script.*?</script>", "", page)  # (plotly.js itself names map-tile servers it never asks)
    assert not re.findall(r"(?:href|src)=['\"]?(?:https?:)?//", outside)
    ids = re.findall(r"data-plot='([^']+)'", page)
    assert {"paths-xy", "underwater-pose", "underwater-dhat", "underwater-dtrue", "underwater-inputs",
            "space-pose", "space-dhat", "space-inputs"} <= set(ids)
    assert "paths-3d" not in ids  # a planar mission
    assert (report_dir(tmp_path_factory, "validate") / "index.html").stat().st_size < 12e6


def test_a_failing_run_names_its_deciding_sub_formula(tmp_path_factory) -> None:
    s = report_summary(tmp_path_factory, "sluggish")
    uw = s["underwater"]
    assert uw["verdict"] == "FAIL" and uw["satisfied"] is False
    page = _page(tmp_path_factory, "sluggish")
    m = re.search(r"<div class='critical'>(.*?)</div>", page, flags=re.S)
    assert m
    box = _text(m.group(1))
    crit = uw.get("critical")
    if crit:  # the summary's block, in the box
        assert f"t = {crit['time']:.4g} s" in box and crit["formula"] in box
        assert html_mod.unescape(str(crit["face"])).replace(" ", "") in box.replace(" ", "")
    assert "Paper versus this run" not in page
    assert_tables_have_headers(page)


def test_a_3d_report_shows_the_attitude_as_an_angle_and_quaternions(tmp_path_factory) -> None:
    s = report_summary(tmp_path_factory, "validate3d")
    page = _page(tmp_path_factory, "validate3d")
    ids = re.findall(r"data-plot='([^']+)'", page)
    assert {"paths-xy", "paths-xz", "paths-3d", "underwater-pose", "space-pose"} <= set(ids)
    text = _text(page)
    for role in ("underwater", "space"):  # the attitude as an angle and quaternions, never Euler angles
        fig = page[page.index(f"id='fig-{role}-pose'"):]
        fig = fig[:fig.index("<figcaption>")]  # the figure itself (its caption explains why no Euler angles)
        labels = " ".join(re.findall(r'"(?:text|name)":\s*"([^"]*)"', fig)).lower()  # titles and trace names
        assert "rotation angle between executed and planned attitude" in labels and "attitude quaternion" in labels
        assert "qw" in labels and "pitch" not in labels and "roll" not in labels
    for role in ("underwater", "space"):
        run = s[role]
        if run["verdict"] == "PASS" and run["delta"] > s["rho"]:
            assert f"id='explain-{role}'" in page
        if run["verdict"] != "PASS":
            assert "why FAIL" in text or "why UNDECIDED" in text
    assert_tables_have_headers(page)


def test_the_judge_report_has_the_recording_and_the_figures(tmp_path_factory) -> None:
    s = report_summary(tmp_path_factory, "judge")
    page = _page(tmp_path_factory, "judge")
    text = _text(page)
    assert "Recorded run of" in text and "Recording" in text and s["underwater"]["verdict"] in text
    ids = re.findall(r"data-plot='([^']+)'", page)
    assert {"paths-xy", "underwater-pose", "underwater-dhat", "underwater-inputs"} <= set(ids)
    assert "underwater-dtrue" not in ids  # a recording has no true disturbance
    assert_tables_have_headers(page)


def test_the_campaign_report(tmp_path_factory) -> None:
    out = report_dir(tmp_path_factory, "campaign")
    s = report_summary(tmp_path_factory, "campaign")
    page = (out / "index.html").read_text(encoding="utf-8")
    text = _text(page)
    assert_tables_have_headers(page)
    assert "Confusion matrix" in text and "By disturbance scale" in text and "By injected fault" in text
    assert "campaign_small" in text and s["manifest_hash"][:12] in text
    ids = re.findall(r"data-plot='([^']+)'", page)
    assert {"campaign-confusion", "campaign-by-scale", "campaign-by-fault", "campaign-runs"} <= set(ids)
    for w in s["worst_runs"]:  # every worst run listed with its id; links only to files that exist
        assert f"rerun {w['index']} " in text
        if w.get("report"):
            assert f"href='{w['report']}'" in page and (out / w["report"]).exists()
    for href in _links(page):
        assert (out / href.rstrip("/")).exists(), href
    # the page was written atomically: no temporary file left beside it
    assert not [p for p in out.iterdir() if p.name.startswith(".index") or p.name.endswith(".tmp")]


def test_every_report_links_only_files_that_exist(tmp_path_factory) -> None:
    for name in ("validate", "judge"):
        out = report_dir(tmp_path_factory, name)
        page = (out / "index.html").read_text(encoding="utf-8")
        for href in _links(page):
            assert (out / href).exists(), (name, href)


def test_an_older_summary_on_disk_renders(tmp_path_factory) -> None:
    """A current summary with the new keys removed (as an older spaceval wrote it) still renders."""
    s = copy.deepcopy(report_summary(tmp_path_factory, "validate"))
    for k in ("inputs", "claim", "current_search"):
        s.pop(k, None)
    for role in ("underwater", "space"):
        for k in ("delivered", "reason_code", "critical"):
            s[role].pop(k, None)
    page = render_report(s)
    assert "not recorded" in _text(page)
    assert_tables_have_headers(page)
