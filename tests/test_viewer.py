"""The designer's report page and the glTF scene, from real runs: a sample case whose
curve names were patched to hostile text, fairing through ``fair_file`` (real OCCT),
the glTF reloaded with trimesh, the page opened in headless Chromium (Debian's
package, driven by playwright) -- no mocks."""

from __future__ import annotations

import os
import shutil
import tempfile
import time
from pathlib import Path

import numpy as np
import pytest

from conftest import ROOT, corpus_dir
from wireframe_fair.curves import distance, evaluation
from wireframe_fair.model.wireframe import CurveRecord
from wireframe_fair.pipeline.cases import load_case

CHROMIUM = Path("/usr/bin/chromium")
#: Hostile names patched into the sample's STEP file (no apostrophes: STEP strings).
EVIL_SCRIPT = "</script><script>window.__pwned=1</script>"
EVIL_IMG = "<img src=x onerror=window.__pwned2=1>"
SAMPLE = ROOT / "cases" / "noisy_network"
#: Seconds to draw a page above which a test fails (see the sample test).
SLOW = 60.0
FLAGS = ["--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
         "--disable-background-networking", "--disable-component-update", "--disable-sync"]


def _fair(inp: Path, out: Path, options) -> dict:
    from wireframe_fair.pipeline.fair_file import fair_file

    return fair_file(inp, out / "out.step", options, html_path=out / "report.html",
                     glb_path=out / "scene.glb", plots_dir=out / "plots")


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    """The sample case with two curve names replaced by markup, faired with page and glb."""
    d = tmp_path_factory.mktemp("viewer")
    text = (SAMPLE / "input.step").read_text(encoding="utf-8")
    assert "'scan_u0_a'" in text and "'scan_v0_b'" in text
    text = text.replace("'scan_u0_a'", f"'{EVIL_SCRIPT}'").replace("'scan_v0_b'", f"'{EVIL_IMG}'")
    (d / "input.step").write_text(text, encoding="utf-8")
    report = _fair(d / "input.step", d, load_case(SAMPLE).options)
    return d, report


# --------------------------------------------------------------------------- glTF


def test_glb_reloads_with_names_and_the_written_curves_to_double_precision(run):
    import trimesh

    from wireframe_fair.report.gltf import LO_ATTRIBUTE, node_name
    from wireframe_fair.step import read_step

    d, report = run
    scene = trimesh.load(d / "scene.glb", force="scene")
    labels = [CurveRecord.label_of(c["name"], c["entity_id"]) for c in report["curves"]]
    assert EVIL_SCRIPT in labels and EVIL_IMG in labels
    written = [c.geometry for c in read_step(d / "out.step").curves]
    inputs = [c.geometry for c in read_step(d / "input.step").curves]
    assert len(written) == len(inputs) == len(labels)
    samples = np.vstack([evaluation.derivatives3(c, evaluation.span_params(c, 200), 0)[0] for c in written])
    diag = float(np.linalg.norm(samples.max(axis=0) - samples.min(axis=0)))
    nodes = set(scene.graph.nodes_geometry)
    for state, curves in (("before", inputs), ("after", written)):
        names = sorted(n for n in nodes if n.startswith(state + "/"))
        assert names == sorted(node_name(state, i, lab) for i, lab in enumerate(labels))
        for i, curve in enumerate(curves):
            T, geom = scene.graph[node_name(state, i, labels[i])]
            path = scene.geometry[geom]
            hi = np.asarray(path.vertices, float)
            exact = hi + path.vertex_attributes[LO_ATTRIBUTE].reshape(-1, 3) + T[:3, 3]
            # every vertex on the written curve, the polyline from end to end
            assert distance.project(exact, curve).max() <= 1e-9 * diag, (state, i)
            ends = evaluation.derivatives3(curve, np.array(curve.domain), 0)[0]
            assert np.linalg.norm(exact[[0, -1]] - ends, axis=1).max() <= 1e-9 * diag
            # what a viewer sees (float32 positions) is within float32 rounding
            assert distance.project(hi + T[:3, 3], curve).max() <= 1e-6 * diag
            assert path.metadata["name"] == labels[i]
    joins = [n for n in nodes if n.startswith("joins/")]
    assert sum(len(scene.geometry[scene.graph[n][1]].vertices) for n in joins) == len(report["joins"])
    assert {"combs/before", "combs/after"} <= nodes


def test_fair_options_take_glb_as_a_toml_key_and_batch_refuses_it(tmp_path):
    from wireframe_fair.batching.api import normalize_options
    from wireframe_fair.errors import UsageError
    from wireframe_fair.pipeline.options import FairOptions

    (tmp_path / "case.toml").write_text('tolerance = 1.0\nglb = "x.glb"\n', encoding="utf-8")
    opt = FairOptions.from_toml(tmp_path / "case.toml")
    assert opt.glb == "x.glb" and opt.to_dict()["glb"] == "x.glb"
    assert "glb" not in FairOptions().to_dict()  # default runs keep their option keys
    with pytest.raises(UsageError, match="glb"):
        FairOptions(glb="")
    with pytest.raises(UsageError, match="not to a batch"):
        normalize_options("fair", opt)


# --------------------------------------------------------------------------- page text


def test_page_keeps_names_as_text_and_reads_top_down(run):
    d, report = run
    page = (d / "report.html").read_text(encoding="utf-8")
    assert EVIL_SCRIPT not in page and EVIL_IMG not in page
    assert "window.__pwned" in page  # the names are there, as text
    order = [page.index(k) for k in ('id="wf-verdict"', 'id="wf-view-section"', "<h2>Joins</h2>",
                                     "<h2>Curves</h2>", 'id="wf-run"')]
    assert order == sorted(order)
    assert "https://" not in page.split('id="wf-data"')[1].split("</script>")[0]


# --------------------------------------------------------------------------- browser


@pytest.fixture(scope="module")
def browser():
    if not CHROMIUM.is_file():
        msg = f"{CHROMIUM} not found (apt-get install chromium; .ci/run installs it)"
        if os.environ.get("CI"):
            pytest.fail(msg)
        pytest.skip(msg)
    from playwright.sync_api import sync_playwright

    profile = tempfile.mkdtemp(prefix="wf-chromium-")
    with sync_playwright() as p:
        ctx = p.chromium.launch_persistent_context(
            profile, executable_path=str(CHROMIUM), headless=True, args=FLAGS,
            viewport={"width": 1400, "height": 1000})
        yield ctx
        ctx.close()
    shutil.rmtree(profile, ignore_errors=True)


class Opened:
    """A page opened from a file, with what it logged and requested."""

    def __init__(self, ctx, path: Path, timeout_s: float = 120.0):
        self.page = ctx.new_page()
        self.errors, self.requests = [], []
        self.page.on("console", lambda m: self.errors.append(m.text) if m.type == "error" else None)
        self.page.on("pageerror", lambda e: self.errors.append(str(e)))
        self.page.on("request", lambda r: self.requests.append(r.url))
        self.uri = path.resolve().as_uri()
        t0 = time.perf_counter()
        self.page.goto(self.uri, wait_until="commit", timeout=timeout_s * 1000)
        self.page.wait_for_selector("body[data-view-ready='1']", timeout=timeout_s * 1000)
        self.seconds = time.perf_counter() - t0

    def network(self):
        """Requests other than the page itself and inline data."""
        return [u for u in self.requests if u != self.uri and not u.startswith(("data:", "blob:"))]

    def view_png(self):
        from io import BytesIO

        from matplotlib.image import imread

        return imread(BytesIO(self.page.locator("#wf-view").screenshot()), format="png")[..., :3]


def _magenta(img):
    return (img[..., 0] > 0.85) & (img[..., 1] < 0.25) & (img[..., 2] > 0.85)


def test_sample_page_in_chromium(run, browser):
    d, report = run
    o = Opened(browser, d / "report.html")
    page = o.page
    # a guard against a page grown out of bounds, not the measurement (docs/report.md):
    # a shared CI machine with software WebGL takes seconds where a designer's takes < 1
    assert o.seconds < SLOW, f"page took {o.seconds:.1f} s to draw"
    # the 3-D view draws: not blank, the faired (blue) curves and the orange combs there
    img = o.view_png()
    ink = np.mean(np.any(img < 0.9, axis=2))
    blue = np.mean((img[..., 2] > 0.55) & (img[..., 0] < 0.35) & (img[..., 1] < 0.6))
    assert 0.01 < ink < 0.9 and blue > 1e-3, (ink, blue)
    # hostile names stayed text: no script of theirs ran, no element of theirs exists
    assert page.evaluate("typeof window.__pwned === 'undefined' && typeof window.__pwned2 === 'undefined'")
    assert page.evaluate("document.querySelectorAll('img[onerror], img[src=\"x\"]').length") == 0
    i = next(k for k, c in enumerate(report["curves"]) if c["name"] == EVIL_IMG)
    row = page.locator(f"tr[data-curve='{i}']")
    assert row.locator("td").first.text_content() == EVIL_IMG
    # a table row highlights its curve in the view ...
    row.click()
    assert page.evaluate("document.body.dataset.selected") == str(i)
    assert page.locator("#wf-info h3").text_content() == EVIL_IMG
    img = o.view_png()
    ys, xs = np.nonzero(_magenta(img))
    assert xs.size > 20, "the selected curve is not drawn"
    # ... and clicking the curve where it is drawn selects it back, with its curvature plot
    k = int(np.argmin((xs - np.median(xs)) ** 2 + (ys - np.median(ys)) ** 2))
    page.keyboard.press("Escape")
    assert page.evaluate("document.body.dataset.selected") == ""
    assert not _magenta(o.view_png()).any()
    box = page.locator("#wf-view").bounding_box()
    x, y = box["x"] + float(xs[k]), box["y"] + float(ys[k])
    page.mouse.move(x - 3, y)
    page.mouse.move(x, y, steps=3)  # plotly picks on hover: the info box names the curve
    page.wait_for_function("document.querySelector('#wf-info h3') !== null", timeout=60_000)
    page.mouse.down()  # a quick click: no WebGL frame need render while the button is down
    page.mouse.up()
    page.wait_for_function("document.body.dataset.selected !== ''", timeout=20_000)
    j = int(page.evaluate("document.body.dataset.selected"))
    assert j == i, f"clicked curve {i} where the view drew it, got curve {j}"
    assert "wf-sel" in (row.get_attribute("class") or "")
    prof = page.evaluate("document.getElementById('wf-profile').data.map("
                         "t => [t.name, t.x[t.x.length - 1], Math.max.apply(null, t.y)])")
    assert [p[0] for p in prof] == ["before", "after"]
    c = report["curves"][i]
    assert prof[0][1] == pytest.approx(c["length_in"], rel=1e-4)
    assert prof[1][1] == pytest.approx(c["length_out"], rel=1e-4)
    assert o.errors == [] and o.network() == []
    o.page.close()


def test_sample_page_controls_tables_sort_and_comb_scale(run, browser):
    d, report = run
    o = Opened(browser, d / "report.html")
    page = o.page
    ink = ("(() => { const t = document.getElementById('wf-view').data"  # drawn comb length
           ".find(t => t.name === 'combs after'); let L = 0;"
           " for (let i = 1; i < t.x.length; i++) { if (t.x[i] === null || t.x[i - 1] === null) continue;"
           " L += Math.hypot(t.x[i] - t.x[i - 1], t.y[i] - t.y[i - 1], t.z[i] - t.z[i - 1]); }"
           " return L; })()")
    before = page.evaluate(ink)
    page.locator("#wf-comb-scale").fill("1")  # 10 x longer teeth
    assert page.evaluate(ink) > 5 * before > 0
    page.locator("input[data-show='after']").uncheck()
    vis = page.evaluate("document.getElementById('wf-view').data.filter("
                        "t => t.name.startsWith('after')).map(t => t.visible)")
    assert vis and all(v is False for v in vis)
    header = page.locator("#wf-curves table tr").first.locator("th", has_text="max_deviation")
    header.click()
    col = ["name", "kind", "entity_id", "faired", "length_in", "length_out", "length_change_rel",
           "max_deviation"].index("max_deviation")
    vals = page.evaluate(f"Array.from(document.querySelectorAll('#wf-curves tr[data-curve]'))"
                         f".map(r => +r.children[{col}].dataset.v)")
    assert vals == sorted(vals) and len(vals) == len(report["curves"])
    header.click()
    vals = page.evaluate(f"Array.from(document.querySelectorAll('#wf-curves tr[data-curve]'))"
                         f".map(r => +r.children[{col}].dataset.v)")
    assert vals == sorted(vals, reverse=True)
    assert o.errors == [] and o.network() == []
    o.page.close()


def _near(mask, other, px=3):
    """Fraction of ``mask``'s pixels within ``px`` pixels of one of ``other``'s."""
    from scipy.ndimage import distance_transform_edt

    return float(np.mean(distance_transform_edt(~other)[mask] <= px))


def test_selected_curve_is_drawn_over_itself_as_the_camera_moves(run, browser):
    """The selection is drawn on a 2-D canvas over the WebGL view (restyling one trace
    redraws the whole part): its pixels must lie on the selected curve as WebGL draws
    it, at the first camera and after an orbit and a zoom."""
    d, report = run
    o = Opened(browser, d / "report.html")
    page = o.page
    i = next(k for k, c in enumerate(report["curves"]) if c["faired"])
    # only the selected curve's own trace is drawn by WebGL: before, combs, joins hidden
    for box in ("before", "combsAfter", "joins"):
        page.locator(f"input[data-show='{box}']").uncheck()
    page.locator(f"tr[data-curve='{i}']").click()
    assert page.evaluate("window.wfTimings.highlightPath") == "overlay"
    status = page.evaluate(
        f"JSON.parse(document.getElementById('wf-data').textContent).curves[{i}].status")
    others = [t for t in page.evaluate("document.getElementById('wf-view').data.map(t => t.name)")
              if t.startswith("after: ") and t != f"after: {status}"]
    page.evaluate("(names) => { const gd = document.getElementById('wf-view');"
                  " const idx = gd.data.map((t, k) => names.includes(t.name) ? k : -1).filter(k => k >= 0);"
                  " if (idx.length) Plotly.restyle(gd, {visible: false}, idx);"
                  " return Plotly.relayout(gd, {'scene.xaxis.visible': false, 'scene.yaxis.visible': false,"
                  " 'scene.zaxis.visible': false, showlegend: false}); }", others)
    where = []
    cameras = [None, {"eye": {"x": -1.6, "y": 0.4, "z": 0.9}},
               {"eye": {"x": 0.5, "y": -0.7, "z": 0.6}}]
    for cam in cameras:
        if cam is not None:
            page.evaluate("(c) => Plotly.relayout('wf-view', {'scene.camera': c})", cam)
        page.wait_for_timeout(500)
        sel = _magenta(o.view_png())
        page.evaluate("document.getElementById('wf-highlight').style.visibility = 'hidden'")
        img = o.view_png()
        page.evaluate("document.getElementById('wf-highlight').style.visibility = ''")
        ink = np.any(img < 0.8, axis=2)
        assert sel.sum() > 20 and ink.sum() > 20, (cam, status)
        assert _near(sel, ink) > 0.95, (cam, _near(sel, ink))
        where.append(sel)
    # the camera moves did move the drawn selection
    assert _near(where[1], where[0], 1) < 0.5 and _near(where[2], where[1], 1) < 0.5
    assert o.errors == [] and o.network() == []
    o.page.close()


@pytest.mark.corpus
def test_corpus_pages_in_chromium(browser, tmp_path):
    """A faired corpus part, and the inspect page of a part with ~400 free-form curves
    (the largest parts are measured in docs/report.md)."""
    from wireframe_fair.cli import main

    corpus = corpus_dir()
    report = _fair(corpus / "analysissitus" / "ubend2.stp", tmp_path, {})
    o = Opened(browser, tmp_path / "report.html")
    assert o.errors == [] and o.network() == []
    assert o.page.evaluate("document.querySelectorAll('#wf-curves tr[data-curve]').length") == \
        report["summary"]["curves"]
    o.page.close()
    page = tmp_path / "inspect.html"
    assert main(["inspect", str(corpus / "occt" / "trj4_s1-tu-214.stp"), "--html", str(page)]) == 0
    o = Opened(browser, page)
    assert o.seconds < SLOW, f"{page.name} took {o.seconds:.1f} s"
    img = o.view_png()
    assert np.mean(np.any(img < 0.9, axis=2)) > 0.01
    n = o.page.evaluate("JSON.parse(document.getElementById('wf-data').textContent).curves.length")
    assert n == o.page.evaluate("document.querySelectorAll('tr[data-curve]').length") > 300
    o.page.locator("tr[data-curve='5']").click()
    assert o.page.evaluate("document.getElementById('wf-profile').data.length") == 1
    assert o.errors == [] and o.network() == []
    o.page.close()


def test_polylines_follow_the_turning_of_the_curve():
    """A straight B-spline is 2 points; an exact circle gets a point per 3 degrees, all
    on the circle; the points gather where a curve bends."""
    from wireframe_fair.curves.bspline import BSplineCurve
    from wireframe_fair.curves.nurbs import NurbsData
    from wireframe_fair.report.scene import TURN_DEG, polyline_params

    line = BSplineCurve.interpolate(np.c_[np.linspace(0, 10, 9), np.zeros(9), np.zeros(9)])
    assert polyline_params(line, 10.0).size == 2
    w = np.sqrt(0.5)
    P = np.array([[1, 0], [1, 1], [0, 1], [-1, 1], [-1, 0], [-1, -1], [0, -1], [1, -1], [1, 0]], float)
    circle = NurbsData(2, [0, 0, 0, 1, 1, 2, 2, 3, 3, 4, 4, 4], np.c_[P, np.zeros(9)],
                       [1, w, 1, w, 1, w, 1, w, 1])
    u = polyline_params(circle, 2.0)
    assert u.size >= 360 / TURN_DEG
    pts = evaluation.derivatives3(circle, u, 0)[0]
    assert np.abs(np.linalg.norm(pts, axis=1) - 1).max() < 1e-12
    turn = np.degrees(np.abs(np.diff(np.unwrap(np.arctan2(pts[:, 1], pts[:, 0])))))
    assert turn.max() <= 1.5 * TURN_DEG
    t = np.linspace(0, 1, 40)  # a hook: straight, then a tight bend at the end
    hook = BSplineCurve.interpolate(np.c_[10 * t, np.where(t > 0.9, (t - 0.9) ** 2 * 100, 0), 0 * t])
    u = polyline_params(hook, 10.0)
    x = evaluation.derivatives3(hook, u, 0)[0][:, 0]
    assert np.sum(x > 9) > np.sum(x < 5)
