"""Writing STEP: verified round trips of names, colours, layers, unit, schema and exact
geometry; failed verification leaves nothing behind; corpus files round-trip."""

from __future__ import annotations

import os

import numpy as np
import pytest

from conftest import corpus_dir
from wireframe_fair import BSplineCurve, CurveRecord, NurbsData, Wireframe
from wireframe_fair.errors import WriteFailed
from wireframe_fair.quality.validation import compare, properties
from wireframe_fair.step import read_step, write_step
from wireframe_fair.step.precheck import precheck
from wireframe_fair.tolerances import TOL


def _curves(seed=7, n=4):
    rng = np.random.default_rng(seed)
    out = []
    names = ["Kurve ä €", "crème brûlée", "кривая", "plain"]
    for i in range(n):
        c = BSplineCurve.clamped(rng.normal(size=(6 + i, 3)) * 10, 3)
        out.append(CurveRecord(names[i % 4], None, "bspline", NurbsData.from_bspline(c),
                               color=(1.0, 0.5, 0.25) if i % 2 == 0 else None,
                               layer=["Ebene 1", None, "Ebene 2", "Ebene 1"][i % 4],
                               part="Teil ö"))
    # an exact rational quarter circle (weights 1, 1/sqrt2, 1)
    w = np.array([1, np.sqrt(0.5), 1])
    arc = NurbsData(2, [0, 0, 0, 1, 1, 1], [[5, 0, 0], [5, 5, 0], [0, 5, 0]], w)
    out.append(CurveRecord("arc", None, "circle", arc, (0.0, 0.0, 1.0), "Ebene 2", "Teil ö"))
    return tuple(out)


def _wf(unit="mm", unit_mm=1.0, schema="AUTOMOTIVE_DESIGN"):
    return Wireframe(_curves(), unit=unit, unit_mm=unit_mm, schema=schema)


def _max_sample_distance(a: Wireframe, b: Wireframe, scale=1.0) -> float:
    worst = 0.0
    for x, y in zip(a.curves, b.curves):
        u = np.linspace(*x.geometry.domain, 101)
        v = np.linspace(*y.geometry.domain, 101)
        worst = max(worst, np.linalg.norm(x.geometry(u) * scale - y.geometry(v), axis=1).max())
    return worst / a.diagonal()


def test_round_trip_names_colours_layers_geometry(tmp_path):
    wf = _wf()
    out = tmp_path / "out.step"
    rep = write_step(wf, out)
    assert rep.verified and rep.names_ok and rep.attributes_ok and rep.curves == 5
    assert rep.max_difference <= TOL.verify
    got = read_step(out)
    assert [c.name for c in got.curves] == [c.name for c in wf.curves]
    assert [c.layer for c in got.curves] == [c.layer for c in wf.curves]
    for a, b in zip(wf.curves, got.curves):
        assert (a.color is None and b.color is None) or np.allclose(a.color, b.color, atol=1e-6)
        assert b.part == "Teil ö"
        assert b.geometry.degree == a.geometry.degree
        # written with 16 significant digits (REAL_FORMAT; OCCT's own 12 decimals failed
        # this by 1e-4 relative at 1/3-like poles near 10)
        assert np.allclose(b.geometry.knots, a.geometry.knots, rtol=1e-15, atol=1e-16)
        assert np.allclose(b.geometry.poles, a.geometry.poles, rtol=1e-15, atol=1e-16)
    assert got.curves[-1].geometry.is_rational
    assert _max_sample_distance(wf, got) < 1e-9
    assert compare(properties(wf), properties(got), 1e-12)["ok"]
    assert sorted(os.listdir(tmp_path)) == ["out.step"]  # no temporary file left


def test_g1_joins_on_short_legs_far_from_the_origin_survive_writing(tmp_path):
    """Twenty pairs of cubics meeting G1 at 1000-9000 mm from the origin, each tangent
    carried by 0.01 mm legs: with OCCT's default reals (13 significant digits above
    1000: up to 5e-10 mm off) a written join reads back up to ~3e-6 deg off; with 16
    digits (5e-13 mm) below 1e-7 deg. The fairing's G1 bound is 1e-6 deg."""
    from wireframe_fair.model.graph import pair_angle_deg

    rng = np.random.default_rng(3)
    recs, before = [], []
    for k in range(20):
        x0 = rng.uniform(1000.0, 9000.0, 3)
        d = rng.normal(size=3)
        d /= np.linalg.norm(d)
        a = NurbsData(3, [0, 0, 0, 0, 1, 1, 1, 1], np.array([x0 - 7 * d + (0, 3, 1), x0 - 3 * d + (1, 0, 0),
                                                            x0 - 1e-2 * d, x0]))
        b = NurbsData(3, [0, 0, 0, 0, 1, 1, 1, 1], np.array([x0, x0 + 1e-2 * d, x0 + 3 * d + (0, 1, 0),
                                                            x0 + 6 * d + (1, 2, 0)]))
        recs += [CurveRecord(f"a{k}", None, "bspline", a), CurveRecord(f"b{k}", None, "bspline", b)]
        before.append(pair_angle_deg(-a.end_directions[1], b.end_directions[0]))
    out = tmp_path / "g1.step"
    write_step(Wireframe(tuple(recs), unit="mm", unit_mm=1.0), out)
    got = [c.geometry for c in read_step(out).curves]
    after = [pair_angle_deg(-got[2 * k].end_directions[1], got[2 * k + 1].end_directions[0]) for k in range(20)]
    assert max(before) < 1e-7 and max(after) < 1e-7


@pytest.mark.parametrize("unit,unit_mm,needle", [
    ("inch", 25.4, "CONVERSION_BASED_UNIT('INCH'"), ("m", 1000.0, "SI_UNIT($,.METRE.)"),
    ("mm", 1.0, "SI_UNIT(.MILLI.,.METRE.)")])
def test_unit_is_kept(tmp_path, unit, unit_mm, needle):
    wf = _wf(unit, unit_mm)
    out = tmp_path / f"{unit}.step"
    assert write_step(wf, out).unit == unit
    assert needle in out.read_text(encoding="utf-8").replace(" ", "")
    got = read_step(out)
    assert (got.unit, got.unit_mm) == (unit, unit_mm)
    assert _max_sample_distance(wf, got) < 1e-9  # same numbers: coordinates in file unit


def test_unit_conversion_on_request(tmp_path):
    wf = _wf("inch", 25.4)
    out = tmp_path / "mm.step"
    assert write_step(wf, out, unit="mm").unit == "mm"
    got = read_step(out)
    assert got.unit == "mm"
    assert _max_sample_distance(wf, got, scale=25.4) < 1e-9 * 25.4


@pytest.mark.parametrize("schema,file_schema", [
    (None, "AUTOMOTIVE_DESIGN"), ("AP214", "AUTOMOTIVE_DESIGN"),
    ("AP242", "AP242_MANAGED_MODEL_BASED_3D_ENGINEERING"), ("AP203", "CONFIG_CONTROL_DESIGN")])
def test_schema(tmp_path, schema, file_schema):
    out = tmp_path / "s.step"
    write_step(_wf(), out, schema=schema)
    assert precheck(out).schema.upper().startswith(file_schema)
    assert read_step(out).schema.upper().startswith(file_schema)


def test_schema_as_read_by_default(tmp_path):
    out = tmp_path / "s.step"
    write_step(_wf(schema="AP242_MANAGED_MODEL_BASED_3D_ENGINEERING_MIM_LF"), out)
    assert precheck(out).schema.startswith("AP242")


def test_failed_verification_leaves_nothing_and_keeps_existing_output(tmp_path):
    good = tmp_path / "out.step"
    write_step(_wf(), good)
    before = good.read_bytes()
    curves = list(_curves())
    g = curves[0].geometry
    bad_poles = g.poles.copy()
    bad_poles[2, 1] = np.nan  # the OCCT writer writes 'NAN' and reports success
    curves[0] = curves[0].with_geometry(NurbsData(g.degree, g.knots, bad_poles))
    with pytest.raises(WriteFailed, match="verification of the written file failed"):
        write_step(Wireframe(tuple(curves)), good)
    assert good.read_bytes() == before
    assert sorted(os.listdir(tmp_path)) == ["out.step"]
    # a degenerate (zero-length) curve fails the re-read check the same way
    pt = np.zeros((4, 3))
    zero = CurveRecord("dot", None, "bspline", NurbsData(3, [0, 0, 0, 0, 1, 1, 1, 1], pt))
    with pytest.raises(WriteFailed, match="degenerate length"):
        write_step(Wireframe((_curves()[0], zero)), tmp_path / "new.step")
    assert sorted(os.listdir(tmp_path)) == ["out.step"]


def test_input_file_is_never_touched(tmp_path):
    src = tmp_path / "in.step"
    write_step(_wf(), src)
    before = src.read_bytes()
    wf = read_step(src)
    write_step(wf, tmp_path / "copy.step")
    assert src.read_bytes() == before


@pytest.mark.corpus
@pytest.mark.parametrize("name", ["pythonocc/splinecage.stp", "gmsh/U_Joint_2.stp",
                                  "occt/t4mec.stp", "analysissitus/as1-oc-214.stp",
                                  "occt/trj6_k1-ec-214.stp", "occt/tr9_asd-db.stp"])
def test_corpus_round_trip(tmp_path, name):
    src = corpus_dir() / name
    wf = read_step(src)
    out = tmp_path / "rt.step"
    rep = write_step(wf, out)
    assert rep.curves == len(wf.curves) and rep.max_difference <= TOL.verify
    got = read_step(out)
    assert (got.unit, got.unit_mm) == (wf.unit, wf.unit_mm)
    assert len(got.curves) == len(wf.curves)
    d = compare(properties(wf), properties(got), 1e-9)
    assert d["ok"], d
    names_in = sorted(c.name for c in wf.curves)
    assert sorted(c.name for c in got.curves) == names_in


def test_without_verification_the_text_is_still_checked(tmp_path):
    curves = list(_curves())
    g = curves[1].geometry
    poles = g.poles.copy()
    poles[0, 0] = np.inf
    curves[1] = curves[1].with_geometry(NurbsData(g.degree, g.knots, poles))
    with pytest.raises(WriteFailed, match="non-finite real"):
        write_step(Wireframe(tuple(curves)), tmp_path / "x.step", verify=False)
    assert os.listdir(tmp_path) == []
    rep = write_step(_wf(), tmp_path / "y.step", verify=False)
    assert not rep.verified and np.isnan(rep.max_difference)


def test_from_shapes_build123d_and_cadquery(tmp_path):
    import build123d as bd
    import cadquery as cq
    from wireframe_fair.step import from_shapes
    box = from_shapes(bd.Box(10, 20, 30))
    assert len(box) == 12  # each edge shared by two faces is one curve
    assert properties(box)["length"] == pytest.approx(4 * 60, rel=1e-12)
    cyl = from_shapes(cq.Workplane().circle(5).extrude(3))
    kinds = sorted(c.kind for c in cyl.curves)
    assert kinds == ["circle", "circle", "line"]
    circles = [c for c in cyl.curves if c.kind == "circle"]
    assert all(c.geometry.is_rational for c in circles)
    for c in circles:  # exact rational circle: every sample at radius 5
        r = np.linalg.norm(c.geometry.sample(257)[:, :2], axis=1)
        assert np.allclose(r, 5.0, rtol=0, atol=1e-12)
    named = from_shapes([bd.Edge.make_line((0, 0, 0), (1, 0, 0))], names=["Achse ä"])
    write_step(named, tmp_path / "n.step")
    assert [c.name for c in read_step(tmp_path / "n.step").curves] == ["Achse ä"]


def test_the_library_prints_nothing(tmp_path, capfd):
    """OCCT's console printers are removed: nothing on stdout/stderr (file descriptors)."""
    out = tmp_path / "quiet.step"
    write_step(_wf(), out)
    read_step(out)
    captured = capfd.readouterr()
    assert captured.out == "" and captured.err == ""


def test_edge_orientation_is_respected():
    import build123d as bd
    from OCP.TopoDS import TopoDS
    from wireframe_fair.step import from_shapes
    arc = bd.Edge.make_three_point_arc((0, 0, 0), (1, 1, 0), (2, 0, 0))
    rev = TopoDS.Edge_s(arc.wrapped.Reversed())
    fwd_curve = from_shapes(arc).curves[0].geometry
    rev_curve = from_shapes(rev).curves[0].geometry
    assert np.allclose(fwd_curve.end_points(), [[0, 0, 0], [2, 0, 0]], atol=1e-12)
    assert np.allclose(rev_curve.end_points(), [[2, 0, 0], [0, 0, 0]], atol=1e-12)
    u = np.linspace(0, 1, 11)
    a0, a1 = fwd_curve.domain
    b0, b1 = rev_curve.domain
    assert np.allclose(fwd_curve(a0 + u * (a1 - a0)), rev_curve(b1 - u * (b1 - b0)), atol=1e-12)


def test_curve_order_is_kept_with_interleaved_parts(tmp_path):
    parts = ["A", "B", "A", None, "B"]
    curves = tuple(c.__class__(f"c{i}", None, c.kind, c.geometry, c.color, c.layer, parts[i])
                   for i, c in enumerate(_curves()))
    out = tmp_path / "order.step"
    write_step(Wireframe(curves), out)
    got = read_step(out)
    assert [c.name for c in got.curves] == [f"c{i}" for i in range(5)]
    assert [c.part for c in got.curves] == ["A", "B", "A", "wireframe", "B"]


@pytest.mark.parametrize("umask", [0o022, 0o027])
def test_outputs_get_the_mode_a_new_file_gets(tmp_path, umask):
    """Written whole via a temporary file (created 0600), the outputs still end with
    ``0666 & ~umask`` like any file a program creates, so a team can read them."""
    from wireframe_fair.report.record import write_text_atomic

    old = os.umask(umask)
    try:
        write_step(_wf(), tmp_path / "out.step")
        write_text_atomic("{}", tmp_path / "report.json")
    finally:
        os.umask(old)
    for name in ("out.step", "report.json"):
        assert (tmp_path / name).stat().st_mode & 0o777 == 0o666 & ~umask, name
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out.step", "report.json"]
