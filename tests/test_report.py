"""The JSON report, bounds checking, plots and the HTML page, from real curves:
noisy interpolating splines before and their least-squares smoothing after."""

from __future__ import annotations

import json
import math
import re
from pathlib import Path

import numpy as np
import pytest
from matplotlib.image import imread

from wireframe_fair.curves import distance as D
from wireframe_fair.curves.bspline import BSplineCurve
from wireframe_fair.curves.nurbs import NurbsData
from wireframe_fair.errors import InvalidInput, UnreadableInput, WriteFailed
from wireframe_fair.quality import metrics as M
from wireframe_fair.report import record as R
from wireframe_fair.report.html import format_value, render_html, summary_checks, write_html
from wireframe_fair.report.plots import page_paths, plot_all, plot_curvature_chains

DOCS = Path(__file__).resolve().parents[1] / "docs" / "report.md"
NAMES = ["arc <script>alert(1)</script>", "Kotflügel-Kante", "arc & 3"]


def exact_circle(r):
    w = np.sqrt(0.5)
    P = np.array([[r, 0], [r, r], [0, r], [-r, r], [-r, 0], [-r, -r], [0, -r], [r, -r], [r, 0]], float)
    return NurbsData(2, [0, 0, 0, 1, 1, 2, 2, 3, 3, 4, 4, 4], np.c_[P, np.zeros(9)],
                     [1, w, 1, w, 1, w, 1, w, 1])


def noisy_pair(t0, t1, seed, n=120):
    rng = np.random.default_rng(seed)
    T = np.linspace(t0, t1, n)
    pts = np.c_[3 * np.cos(T), np.sin(T), 0.3 * T] + rng.normal(scale=0.004, size=(n, 3))
    return BSplineCurve.interpolate(pts), BSplineCurve.least_squares(pts, n_control=9)


def build_inputs():
    curves, ends = [], []
    for i, (name, (t0, t1)) in enumerate(zip(NAMES, [(0, 1), (1, 2), (2, 3)])):
        before, after = noisy_pair(t0, t1, seed=i)
        curves.append(dict(name=name, kind="bspline", entity_id=100 + i,
                           before=NurbsData.from_bspline(before), after=after,
                           deviation=D.max_deviation(after, before),
                           fixed_point_error=1e-13 * (i + 1), control_points=after.n_control,
                           faired=True))
        ends.append((before, after))
    circle = exact_circle(2.0)
    curves.append(dict(name="hole", kind="circle", entity_id=200, before=circle, after=circle,
                       deviation=0.0, fixed_point_error=0.0, control_points=9, faired=False))
    joins = []
    for a, b in zip(range(2), range(1, 3)):
        (ba, aa), (bb, ab) = ends[a], ends[b]
        ang = lambda x, y: M.tangent_angle_deg(x.tangent(1.0)[0], y.tangent(0.0)[0])
        joins.append(dict(vertex=tuple(aa(1.0)[0]), curves=[NAMES[a], NAMES[b]], kind="g1",
                          angle_in_deg=ang(ba, bb), angle_out_deg=ang(aa, ab),
                          position_error=float(np.linalg.norm(aa(1.0)[0] - ab(0.0)[0]))))
    joins.append(dict(vertex=(3.0, 0.0, 0.0), curves=[NAMES[0], "hole"], kind="corner",
                      angle_in_deg=90.0, angle_out_deg=90.5, position_error=0.0))
    run = dict(flow="curve_diffusion", flow_name="curve diffusion flow", options={"length": "keep"},
               time=0.25, steps=40, steady=True, message="steady state reached", unit="mm",
               input=Path("in/part.stp"), output=Path("out/part.stp"), tolerance=0.05)
    timings = dict(read_seconds=0.4, fair_seconds=1.5, write_seconds=0.1)
    return curves, joins, run, timings


@pytest.fixture(scope="module")
def inputs():
    return build_inputs()


@pytest.fixture(scope="module")
def rep(inputs):
    return R.make_report(*inputs)


# --------------------------------------------------------------------------- content


def test_report_has_every_documented_key_and_docs_document_them(rep):
    assert rep["schema"] == R.SCHEMA
    assert set(rep) == {"schema", "run", "curves", "joins", "summary"}
    assert set(R.RUN_KEYS) <= set(rep["run"])
    for c in rep["curves"]:
        assert tuple(c) == R.CURVE_KEYS
    for j in rep["joins"]:
        assert tuple(j) == R.JOIN_KEYS
    assert tuple(rep["summary"]) == R.SUMMARY_KEYS
    doc = DOCS.read_text(encoding="utf-8")
    documented = set(re.findall(r"^\| `([a-z_0-9]+)`", doc, flags=re.M))
    missing = (set(R.CURVE_KEYS) | set(R.JOIN_KEYS) | set(R.SUMMARY_KEYS) | set(R.RUN_KEYS)) - documented
    assert not missing, f"docs/report.md does not document {sorted(missing)}"


def test_summary_values_are_the_maxima_over_curves_and_joins(rep, inputs):
    curves, joins, _, timings = inputs
    s = rep["summary"]
    assert s["curves"] == 4 and s["faired_curves"] == 3
    assert s["g1_joins"] == 2 and s["corner_joins"] == 1 and s["joins"] == 3
    assert s["max_g1_angle_deg"] == max(j["angle_out_deg"] for j in joins if j["kind"] == "g1")
    assert s["max_fixed_point_error"] == max(c["fixed_point_error"] for c in curves)
    assert s["max_deviation"] == max(c["deviation"] for c in curves)
    assert s["max_length_change_rel"] == max(abs(c["length_change_rel"]) for c in rep["curves"])
    assert s["max_position_error"] == max(j["position_error"] for j in joins)
    assert s["max_corner_angle_change_deg"] == pytest.approx(0.5)
    assert s["fair_to_io_ratio"] == pytest.approx(1.5 / 0.5)
    assert s["total_seconds"] == pytest.approx(2.0)
    assert s["unit"] == "mm" and s["curves_less_fair"] == 0


def test_curve_entries_measure_the_geometry(rep, inputs):
    curves = inputs[0]
    for c, e in zip(curves, rep["curves"]):
        assert e["length_in"] == pytest.approx(M.length(c["before"]), rel=1e-12)
        assert e["length_change_rel"] == pytest.approx(e["length_out"] / e["length_in"] - 1, abs=1e-14)
        assert e["entity_id"] == c["entity_id"] and e["name"] == c["name"]
    noisy = rep["curves"][0]
    # smoothing the noise: far fewer curvature extrema, far less curvature variation
    assert noisy["curvature_extrema_in"] > 100 and noisy["curvature_extrema_out"] <= 8
    assert noisy["curvature_variation_out"] < 1e-4 * noisy["curvature_variation_in"]
    assert noisy["bending_energy_out"] < noisy["bending_energy_in"]
    hole = rep["curves"][3]
    assert hole["bending_energy_in"] == pytest.approx(2 * np.pi / 2.0, rel=1e-12)
    assert hole["curvature_extrema_in"] == hole["curvature_extrema_out"] == 0
    assert hole["less_fair"] is False and hole["length_change_rel"] == 0.0


def test_less_fair_curves_are_counted(inputs):
    curves, joins, run, timings = inputs
    swapped = [dict(c, before=c["after"], after=c["before"]) for c in curves]
    rep = R.make_report(swapped, joins, run, timings)
    assert rep["summary"]["curves_less_fair"] == 3
    assert [c["less_fair"] for c in rep["curves"]] == [True, True, True, False]
    from wireframe_fair.quality.fairness_bound import REASONS
    reasons = [c["less_fair_reason"] for c in rep["curves"]]
    assert all(r in REASONS for r in reasons[:3]) and reasons[3] is None, reasons


def test_a_curve_written_as_read_is_never_less_fair(inputs):
    """Not faired, or kept: the run wrote the input, and what the written file changes
    is its last digit (on a micro-span enough to move int (dk/ds)^2 ds by a factor)."""
    curves, joins, run, timings = inputs
    swapped = [dict(c, before=c["after"], after=c["before"]) for c in curves]
    swapped[0] = dict(swapped[0], faired=False)
    swapped[1] = dict(swapped[1], kept=True)
    rep = R.make_report(swapped, joins, run, timings)
    assert [c["less_fair"] for c in rep["curves"]] == [False, False, True, False]
    assert rep["curves"][0]["less_fair_reason"] is None and rep["summary"]["curves_less_fair"] == 1


def test_same_sense_and_nulls_instead_of_nan(inputs):
    curves, joins, run, timings = inputs
    cusp = dict(joins[0], angle_out_deg=179.0)
    unknown = dict(joins[1], angle_out_deg=float("nan"))
    c0 = dict(curves[0], deviation=float("nan"))
    rep = R.make_report([c0], [cusp, unknown], dict(run, unit=None),
                        dict(read_seconds=0, fair_seconds=1.0, write_seconds=0))
    assert [j["same_sense"] for j in rep["joins"]] == [False, None]
    assert rep["joins"][1]["angle_out_deg"] is None
    assert rep["curves"][0]["max_deviation"] is None
    s = rep["summary"]
    assert s["fair_to_io_ratio"] is None and s["max_deviation"] is None
    assert s["max_g1_angle_deg"] == 179.0  # the null angle is left out of the maximum
    json.dumps(rep, allow_nan=False)
    untimed = R.make_report([], [], run, dict(read_seconds=0.5, fair_seconds=None, write_seconds=0.1))
    assert untimed["summary"]["fair_seconds"] is None and untimed["summary"]["total_seconds"] is None
    assert untimed["summary"]["fair_to_io_ratio"] is None and untimed["summary"]["curves"] == 0


def test_bad_inputs_name_what_is_missing(inputs):
    curves, joins, run, timings = inputs
    bad = {k: v for k, v in curves[1].items() if k != "after"}
    with pytest.raises(ValueError, match=r"curve 0 .*Kotfl.*\['after'\]"):
        R.make_report([bad], [], run, timings)
    with pytest.raises(ValueError, match="kind must be 'g1' or 'corner', got 'smooth'"):
        R.make_report([], [dict(joins[0], kind="smooth")], run, timings)
    with pytest.raises(ValueError, match="timings lacks keys"):
        R.make_report([], [], run, {"read_seconds": 1})


# --------------------------------------------------------------------------- files


def test_json_round_trip_and_atomic_write(rep, tmp_path):
    path = R.write_report(rep, tmp_path / "report.json")
    text = path.read_text(encoding="utf-8")
    assert "NaN" not in text and "Kotflügel" in text
    assert R.load_report(path) == rep
    assert json.loads(text, parse_constant=lambda c: pytest.fail(f"non-JSON constant {c}")) == rep
    R.write_report(rep, path)  # replacing an existing report leaves no temporary file
    assert sorted(p.name for p in tmp_path.iterdir()) == ["report.json"]
    with pytest.raises(WriteFailed, match="cannot write"):
        R.write_report(rep, tmp_path / "missing-dir" / "r.json")
    bad = dict(rep, summary=dict(rep["summary"], max_deviation=math.nan))
    with pytest.raises(WriteFailed, match="not valid JSON"):
        R.write_report(bad, tmp_path / "bad.json")
    assert not (tmp_path / "bad.json").exists()


def test_load_report_rejects_missing_garbage_and_other_schemas(tmp_path):
    with pytest.raises(UnreadableInput, match="cannot read"):
        R.load_report(tmp_path / "nope.json")
    (tmp_path / "g.json").write_text("{not json", encoding="utf-8")
    with pytest.raises(UnreadableInput, match="not a JSON report"):
        R.load_report(tmp_path / "g.json")
    (tmp_path / "o.json").write_text('{"schema": "other/2"}', encoding="utf-8")
    with pytest.raises(InvalidInput, match="other/2"):
        R.load_report(tmp_path / "o.json")


# --------------------------------------------------------------------------- bounds


def test_check_bounds_passes_in_bounds_and_names_violations(rep):
    s = rep["summary"]
    ok = {"summary": {"curves": {"eq": 4}, "max_deviation": {"max": s["max_deviation"] * 1.01},
                      "max_g1_angle_deg": {"max": s["max_g1_angle_deg"] + 1e-9, "min": 0.0}},
          "curves": {"max_deviation": {"max": 0.05}},
          "joins": {"angle_out_deg": {"max": 91.0}, "position_error": {"max": 1.0, "kind": "g1"}}}
    assert R.check_bounds(rep, ok) == []
    bad = {"summary": {"curves": {"eq": 12}, "max_deviation": {"max": s["max_deviation"] / 2},
                       "max_deviaton": {"max": 1.0}},
           "curves": {"curvature_extrema_out": {"max": 0}},
           "joins": {"angle_out_deg": {"max": 1e-6, "kind": "corner"}}}
    v = R.check_bounds(rep, bad)
    assert "summary.curves = 4 differs from eq 12" in v
    assert f"summary.max_deviation = {s['max_deviation']!r} exceeds max {s['max_deviation'] / 2!r}" in v
    assert any("no field 'max_deviaton'" in x for x in v)
    bumpy = [c for c in rep["curves"] if c["curvature_extrema_out"] > 0]
    assert sum("curvature_extrema_out" in x for x in v) == len(bumpy) > 0
    assert any("join 2" in x and "(corner) angle_out_deg = 90.5 exceeds max 1e-06" in x for x in v)
    assert len(v) == 3 + len(bumpy) + 1
    with pytest.raises(ValueError, match="unknown bound 'below'"):
        R.check_bounds(rep, {"summary": {"curves": {"below": 3}}})


def test_check_bounds_treats_null_as_a_violation(rep):
    r = dict(rep, summary=dict(rep["summary"], fair_to_io_ratio=None))
    v = R.check_bounds(r, {"summary": {"fair_to_io_ratio": {"min": 1.0}}})
    assert v == ["summary.fair_to_io_ratio is null, cannot meet min 1.0"]


# --------------------------------------------------------------------------- plots


def _assert_real_png(path: Path):
    size = path.stat().st_size
    assert 10_000 < size <= 200_000, f"{path.name}: {size} bytes"
    img = imread(path)
    assert img.ndim == 3 and img.shape[0] > 300 and img.shape[1] > 600
    rgb = img[..., :3]
    ink = np.mean(np.any(rgb < 0.9, axis=2))  # share of non-white pixels
    assert 0.01 < ink < 0.8, f"{path.name}: {ink:.3f} of the pixels are not white"
    blue = np.mean((rgb[..., 2] > 0.55) & (rgb[..., 0] < 0.35))  # the 'after' colour
    return ink, blue


def test_plots_are_valid_nonblank_deterministic_pngs(inputs, tmp_path):
    from types import SimpleNamespace

    curves = inputs[0]
    # a graph.Chain-like value (curves, reversed) and a plain list of pairs
    chains = [SimpleNamespace(curves=(0, 1, 2), reversed=(False, False, False)), [(3, True)]]
    paths = plot_all(curves, chains, tmp_path / "plots", unit="mm")
    assert [p.name for p in paths] == ["curvature_chains.png", "combs_3d.png"]
    ink, blue = _assert_real_png(paths[0])
    assert blue > 1e-3  # the faired curvature is drawn
    _assert_real_png(paths[1])
    again = plot_all(curves, chains, tmp_path / "again", unit="mm")
    assert [p.read_bytes() for p in again] == [p.read_bytes() for p in paths]


def test_many_chains_are_paged_and_capped(inputs, tmp_path):
    curves = inputs[0]
    chains = [[(i % 4, bool(i % 2))] for i in range(9)]
    paths = plot_curvature_chains(curves, chains, tmp_path / "k.png", per_page=2, max_pages=3)
    assert paths == page_paths(tmp_path / "k.png", 3)
    assert [p.name for p in paths] == ["k.png", "k_2.png", "k_3.png"]
    for p in paths:
        _assert_real_png(p)
    with pytest.raises(ValueError, match="curve 7, but there are 4"):
        plot_curvature_chains(curves, [[(7, False)]], tmp_path / "x.png")


# --------------------------------------------------------------------------- HTML


def test_html_shows_summary_escapes_names_and_colours_failures(rep, inputs, tmp_path):
    plots = plot_all(inputs[0], None, tmp_path / "plots", unit="mm")
    path = write_html(rep, plots, tmp_path / "report.html")
    page = path.read_text(encoding="utf-8")
    assert page.startswith("<!DOCTYPE html>") and page.rstrip().endswith("</html>")
    for key, value in rep["summary"].items():
        assert f"<td class=\"t\">{key}</td>" in page
        assert format_value(value) in page
    assert "<script>" not in page and "&lt;script&gt;alert(1)&lt;/script&gt;" in page
    assert "Kotflügel-Kante" in page and "arc &amp; 3" in page
    assert page.count("data:image/png;base64,") == len(plots)
    assert "curve diffusion flow" in page and "steady state reached" in page
    checks = {k: st for k, _, _, st in summary_checks(rep)}
    assert checks["max_deviation"] == "pass" and checks["max_g1_angle_deg"] == "fail"
    strict = dict(rep, run=dict(rep["run"], tolerance=rep["summary"]["max_deviation"] / 2,
                                g1_angle_tol_deg=90.0))
    checks = {k: st for k, _, _, st in summary_checks(strict)}
    assert checks["max_deviation"] == "fail" and checks["max_g1_angle_deg"] == "pass"
    assert 'class="fail"' in render_html(strict)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["plots", "report.html"]


def test_metrics_report_and_html_stay_light():
    """matplotlib belongs to plots.py only, plotly and trimesh are imported when a page or
    glb is written; OCP belongs to the STEP layer (style rule 7)."""
    import subprocess
    import sys

    code = ("import sys, wireframe_fair.quality.metrics, wireframe_fair.report.record, "
            "wireframe_fair.report.html, wireframe_fair.report.scene, wireframe_fair.report.viewer, "
            "wireframe_fair.report.gltf; "
            "print(sorted(m for m in ('matplotlib', 'OCP', 'build123d', 'cadquery', 'plotly', "
            "'trimesh') if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"


def test_documented_bounds_example_runs(rep):
    """The expected.json example of docs/report.md is valid input to check_bounds."""
    doc = DOCS.read_text(encoding="utf-8")
    expected = json.loads(re.search(r"```json\n(.*?)```", doc, flags=re.S).group(1))
    v = R.check_bounds(rep, expected)
    assert "summary.curves = 4 differs from eq 12" in v
    assert all(isinstance(x, str) and " = " in x or "cannot meet" in x for x in v)


def test_verdict_comes_first_and_says_which_bound_fails(rep):
    from wireframe_fair.report.html import verdict

    status = {k: st for k, _, st in verdict(rep)}
    assert status["deviation"] == "pass" and status["G1"] == "fail"  # as summary_checks
    assert status["length"] == "info"  # --length keep: no band to pass or fail
    assert status["less fair"] == ("warn" if rep["summary"]["curves_less_fair"] else "pass")
    page = render_html(rep)
    assert page.index('id="wf-verdict"') < page.index("<h2>Summary</h2>") \
        < page.index("<h2>Joins</h2>") < page.index("<h2>Curves</h2>") < page.index('id="wf-run"')
    assert "FAIL: a bound is not met" in page
    change = rep["summary"]["max_length_change_rel"]
    for pct, want in ((100 * change * 2, "pass"), (100 * change / 2, "fail")):
        band = dict(rep, run=dict(rep["run"], options={"length": f"{pct}%"}))
        assert {k: st for k, _, st in verdict(band)}["length"] == want
    ok = dict(rep, run=dict(rep["run"], g1_angle_tol_deg=90.0))
    assert "FAIL" not in render_html(ok).split('id="wf-verdict"')[1].split("</section>")[0]


def test_curvature_jumps_in_both_designers_measures_at_real_joins():
    """Two arcs of radii 1 and 2 meeting tangent, bending the same way: CATIA's vector
    measure 0.5, Alias's radius measure 1/3; bending opposite ways 1.5 and 1/3; a line on
    a line 0. The same numbers come out of ``join_outcomes`` on a wireframe of them."""
    from wireframe_fair.model.graph import build_graph
    from wireframe_fair.model.wireframe import CurveRecord, Wireframe
    from wireframe_fair.pipeline.joins import join_outcomes
    from wireframe_fair.quality.metrics import curvature_jumps

    assert curvature_jumps([0, 1, 0], [0, 0.5, 0]) == pytest.approx((0.5, 1 / 3))
    assert curvature_jumps([0, 1, 0], [0, -0.5, 0]) == pytest.approx((1.5, 1 / 3))
    assert curvature_jumps([0, 0, 0], [0, 0, 0]) == (0.0, 0.0)

    def arc(r, t0, t1, centre):
        t = np.linspace(t0, t1, 40)
        return BSplineCurve.interpolate(np.c_[centre[0] + r * np.cos(t), centre[1] + r * np.sin(t), 0 * t],
                                        degree=5)
    # radius 1 about the origin from -90 to 0 degrees, then radius 2 about (-1, 0) onwards
    a, b = arc(1.0, -np.pi / 2, 0.0, (0.0, 0.0)), arc(2.0, 0.0, np.pi / 3, (-1.0, 0.0))
    wf = Wireframe([CurveRecord(f"c{i}", None, "bspline", NurbsData.from_bspline(c)) for i, c in enumerate((a, b))])
    graph = build_graph(wf)
    (j,) = [o for o in join_outcomes(graph, wf, wf, {}) if len(o.ends) == 2]
    assert j.g2_jump_in == pytest.approx(0.5, rel=1e-4) and j.radius_jump_in == pytest.approx(1 / 3, rel=1e-4)
    assert j.g2_jump_out == j.g2_jump_in


def test_a_g2_join_is_one_line_in_the_curvature_plot_and_a_jump_breaks_it():
    from wireframe_fair.report.plots import chain_profile

    s = np.linspace(0, 1, 5)
    profiles = {0: (s, np.full(5, 2.0)), 1: (s, np.full(5, 2.0)), 2: (s, np.full(5, 3.0))}
    _, k, joins = chain_profile(profiles, [(0, False), (1, False)])
    assert not np.isnan(k).any() and joins == [1.0]
    _, k, _ = chain_profile(profiles, [(0, False), (2, False)])
    assert np.isnan(k).sum() == 1
