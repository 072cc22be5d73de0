"""graph.py: shared vertices, joins and chains on synthetic networks and real files."""

from __future__ import annotations

import importlib.util
import re

import numpy as np
import pytest
from conftest import corpus_dir, corpus_manifest

from wireframe_fair import BSplineCurve, CurveRecord, NurbsData, Wireframe
from wireframe_fair.model.graph import build_graph, chains, default_merge_tol, merge_points


def line(p, q):
    return NurbsData(1, [0, 0, 1, 1], np.array([p, q], float))


def wf(geoms, unit="mm", unit_mm=1.0):
    recs = tuple(CurveRecord(f"c{i}", i + 1, "line" if g.degree == 1 else "bspline", g)
                 for i, g in enumerate(geoms))
    return Wireframe(recs, unit=unit, unit_mm=unit_mm)


def test_square_of_four_lines_has_four_corners_at_90():
    P = [(0, 0, 0), (1, 0, 0), (1, 1, 0), (0, 1, 0)]
    g = build_graph(wf([line(P[i], P[(i + 1) % 4]) for i in range(4)]))
    assert g.n_vertices == 4 and np.all(g.valence == 2)
    assert len(g.joins) == 4
    for j in g.joins:
        assert not j.smooth and j.is_pair
        assert j.angle_deg == pytest.approx(90.0, abs=1e-12)
    assert g.kinds == ("line",) * 4
    assert g.free_ends == ()
    assert [c.closed for c in chains(g)] == [False] * 4      # no smooth joins: 4 chains


def smooth_chain():
    """Three cubic pieces of one interpolating spline: G1 (even C2) at the joins."""
    th = np.linspace(0, 3, 31)
    whole = BSplineCurve.interpolate(np.c_[np.cos(th), np.sin(th), 0.2 * th])
    g = NurbsData.from_bspline(whole)
    cuts = [0.0, 0.3, 0.7, 1.0]
    return [NurbsData(3, g.knots, g.poles, None, (a, b)) for a, b in zip(cuts[:-1], cuts[1:])]


def test_smooth_chain_of_three_has_two_smooth_joins():
    pieces = smooth_chain()
    # reverse the middle piece: the sense of a curve must not matter
    mid = pieces[1]
    a, b = mid.domain
    rev = NurbsData(3, -mid.knots[::-1], mid.poles[::-1], None, (-b, -a))
    g = build_graph(wf([pieces[0], rev, pieces[2]]))
    smooth = [j for j in g.joins if j.smooth]
    assert len(smooth) == 2 and len(g.joins) == 2
    assert max(j.angle_deg for j in smooth) < 1e-6
    assert len(g.free_ends) == 2 and g.n_vertices == 4
    (ch,) = chains(g)
    assert ch.curves == (0, 1, 2) and ch.reversed == (False, True, False) and not ch.closed


def test_cusp_is_180_degrees():
    g = build_graph(wf([line((0, 0, 0), (1, 0, 0)), line((1, 0, 0), (0, 0, 0.0) + np.array([0, 1e-9, 0]))]),
                    merge_tol=1e-6)
    (j,) = [j for j in g.joins if j.vertex == g.curve_ends[0, 1]]
    assert j.angle_deg == pytest.approx(180.0, abs=1e-5) and not j.smooth


def test_valence_four_cross_pairs_the_straight_continuations():
    o = (0, 0, 0)
    arms = [line(o, (1, 0, 0)), line((0, 1, 0), o), line(o, (-1, 0.01, 0)), line((0, -1, 0), o)]
    g = build_graph(wf(arms))
    v = g.curve_ends[0, 0]
    assert g.valence[v] == 4
    at_v = [j for j in g.joins if j.vertex == v]
    assert len(at_v) == 2 and all(j.smooth for j in at_v)
    pairs = {frozenset(c for c, _ in j.ends) for j in at_v}
    assert pairs == {frozenset({0, 2}), frozenset({1, 3})}
    ang = sorted(j.angle_deg for j in at_v)
    assert ang[0] == pytest.approx(0.0, abs=1e-12)
    assert ang[1] == pytest.approx(np.degrees(np.arctan2(0.01, 1)), rel=1e-9)


def test_t_junction_leaves_a_corner_set():
    o = (0, 0, 0)
    g = build_graph(wf([line((-1, 0, 0), o), line(o, (1, 0, 0)), line(o, (0, 1, 0))]))
    at = [j for j in g.joins if j.vertex == g.curve_ends[1, 0]]
    smooth = [j for j in at if j.smooth]
    corner = [j for j in at if j.corner_set]
    assert len(smooth) == 1 and {c for c, _ in smooth[0].ends} == {0, 1}
    assert len(corner) == 1 and corner[0].ends == ((2, 0),)
    assert corner[0].angle_deg == pytest.approx(90.0)


def test_merging_within_tolerance_and_not_beyond():
    tol = 1e-3
    a = line((0, 0, 0), (1, 0, 0))
    near = line((1 + 0.9 * tol, 0, 0), (1, 1, 0))
    far = line((1 + 1.1 * tol, 0, 0), (1, 1, 0))
    assert build_graph(wf([a, near]), merge_tol=tol).n_vertices == 3
    assert build_graph(wf([a, far]), merge_tol=tol).n_vertices == 4


def test_merging_is_transitive_and_deterministic():
    rng = np.random.default_rng(5)
    pts = np.array([[0.0, 0, 0], [0.8, 0, 0], [1.6, 0, 0], [5, 5, 5]])  # chain of 0.8 steps
    v, idx = merge_points(pts, 1.0)
    assert idx.tolist() == [0, 0, 0, 1]
    assert np.allclose(v[0], [0.8, 0, 0])
    perm = rng.permutation(4)
    v2, idx2 = merge_points(pts[perm], 1.0)
    assert sorted(np.bincount(idx2).tolist()) == [1, 3]
    assert np.allclose(v2[idx2[np.argsort(perm)]], v[idx])


def test_unit_aware_default_merge_tolerance():
    small = [line((0, 0, 0), (1, 0, 0)), line((1 + 2e-5, 0, 0), (1, 1, 0))]
    # 1 inch model: 0.001 mm = 3.9e-5 in > 2e-5 in gap -> merged; the relative 1e-6 x 1.4 not
    mm = wf(small, "mm", 1.0)
    inch = wf(small, "inch", 25.4)
    assert default_merge_tol(inch) == pytest.approx(1e-3 / 25.4)
    assert default_merge_tol(mm) == pytest.approx(1e-3)
    assert build_graph(inch).n_vertices == 3
    unknown = wf(small, "unknown", None)
    assert default_merge_tol(unknown) == pytest.approx(1e-6 * unknown.diagonal())
    assert build_graph(unknown).n_vertices == 4
    assert build_graph(wf([line((0, 0, 0), (1, 0, 0)), line((1 + 2e-3, 0, 0), (1, 1, 0))],
                          "mm", 1.0)).n_vertices == 4


def test_closed_loop_chain():
    th = np.linspace(0, 2 * np.pi, 13)[:-1]
    c = BSplineCurve.interpolate(np.c_[np.cos(th), np.sin(th), 0 * th], closed=True)
    full = NurbsData.from_bspline(c)
    a, b = full.domain
    m = 0.5 * (a + b)
    halves = [NurbsData(3, full.knots, full.poles, None, (a, m)),
              NurbsData(3, full.knots, full.poles, None, (m, b))]
    g = build_graph(wf(halves))
    assert g.n_vertices == 2 and all(j.smooth for j in g.joins) and len(g.joins) == 2
    (ch,) = chains(g)
    assert ch.closed and set(ch.curves) == {0, 1}


def test_sliver_below_the_merge_distance_joins_nothing():
    """A curve shorter than the merge distance has both ends in one vertex: it is a
    sliver (trj6_b1-ec-214.stp has 1.5e-4 mm ones), not a loop; it gets vertices of its
    own and the curves around it join each other."""
    tol = default_merge_tol(wf([line((0, 0, 0), (1, 0, 0))]))   # 0.001 mm
    a = line((-1, 0, 0), (0, 0, 0))
    sliver = line((0, 0, 0), (0.2 * tol, 0, 0))
    b = line((0.2 * tol, 0, 0), (1, 0, 0))
    g = build_graph(wf([a, sliver, b]))
    assert g.degenerate == (1,)
    assert g.curve_ends[0, 1] == g.curve_ends[2, 0]                 # a and b meet
    assert len(set(g.curve_ends[1])) == 2 and all(g.valence[g.curve_ends[1]] == 1)
    (join,) = [j for j in g.joins if j.is_pair]
    assert set(join.ends) == {(0, 1), (2, 0)} and join.smooth
    # a closed loop longer than the merge distance stays a loop joined to itself
    th = np.linspace(0, 2 * np.pi, 13)[:-1]
    loop = NurbsData.from_bspline(BSplineCurve.interpolate(np.c_[np.cos(th), np.sin(th), 0 * th], closed=True))
    g = build_graph(wf([loop]))
    assert g.degenerate == () and g.curve_ends[0, 0] == g.curve_ends[0, 1] and len(g.joins) == 1


def hooked(body_end, hook_dir, hook_len=1e-7):
    """A straight cubic from the origin to ``body_end`` whose last leg turns onto
    ``hook_dir`` for ``hook_len``: a micro-hook far below the 0.001 mm merge distance."""
    q = np.asarray(body_end, float)
    P = [np.zeros(3), q / 3, 2 * q / 3, q, q + hook_len * np.asarray(hook_dir, float)]
    return NurbsData(3, [0, 0, 0, 0, 0.5, 1, 1, 1, 1], np.array(P))


def test_a_micro_hook_makes_a_join_a_corner_not_a_smooth_one():
    """Two edges whose exact end tangents agree only through micro-hooks (t4mec.stp:
    91 degrees within 4e-7 mm of the end) meet at the corner of their bodies; without the
    hooks the same tangents make a smooth join. An arc turning as fast near its end is no
    hook, and neither is an exactly straight end."""
    from wireframe_fair.model.graph import hooked_directions

    tol = 1e-3
    a = hooked((1, 0, 0), (0, 1, 0))                        # along x, hooks onto +y
    end = a.end_points()[1]
    b = NurbsData(1, [0, 0, 1, 1], np.array([end, end + (0, 1, 0)]))  # leaves along +y
    h = hooked_directions(a, tol)
    assert h is not None and np.allclose(h[1], (1, 0, 0), atol=1e-4)   # the body's direction
    assert np.allclose(h[0], (1, 0, 0))                                 # start: no hook
    (join,) = build_graph(wf([a, b]), merge_tol=tol).joins
    assert not join.smooth and join.hooked and join.angle_deg == pytest.approx(90.0, abs=0.1)
    # the exact tangents alone (a straight end, no hook) meet smoothly
    straight = NurbsData(1, [0, 0, 1, 1], np.array([end - (0, 1, 0), end]))
    (join,) = build_graph(wf([straight, b]), merge_tol=tol).joins
    assert join.smooth and not join.hooked
    assert hooked_directions(straight, tol) is None
    # an arc of radius 10 merge distances turns 5.7 deg within the first: not a hook
    th = np.linspace(0, np.pi / 2, 40)
    arc = NurbsData.from_bspline(BSplineCurve.interpolate(10 * tol * np.c_[np.cos(th), np.sin(th), 0 * th],
                                                          degree=5))
    assert hooked_directions(arc, tol) is None


# ------------------------------------------------------------------- corpus


def _read(path):
    if importlib.util.find_spec("wireframe_fair.step.read") is None:
        pytest.skip("wireframe_fair.step.read_step not available yet")
    from wireframe_fair.step import read_step
    return read_step(path)


def _manifest_v(name):
    row = next(r for r in corpus_manifest() if r["file"] == name)
    return int(re.search(r"V=(\d+)", row["notes"]).group(1)), int(row["edges"])


@pytest.mark.corpus
def test_splinecage_network():
    path = corpus_dir() / "pythonocc/splinecage.stp"
    w = _read(path)
    g = build_graph(w)
    v, edges = _manifest_v("pythonocc/splinecage.stp")
    assert g.n_curves == edges == 22
    # MANIFEST's V=28 counts OCCT's topological vertices (duplicated per patch); the
    # geometric vertex count is the same for merge distances over 11 decades
    counts = {build_graph(w, merge_tol=t).n_vertices for t in (1e-12, 1e-9, 1e-6, 1e-3, 1e-1)}
    assert counts == {g.n_vertices} and 2 <= g.n_vertices < v
    assert int(g.valence.sum()) == 2 * 22
    assert int(np.sum(g.valence == 1)) == len(g.free_ends)
    assert sum(len(c.curves) for c in chains(g)) == 22


@pytest.mark.corpus
def test_pure_wireframe_of_trimmed_lines():
    path = corpus_dir() / "occt/tr9_asd-db.stp"
    w = _read(path)
    g = build_graph(w)
    v, edges = _manifest_v("occt/tr9_asd-db.stp")
    assert g.n_curves == edges == 12
    assert g.n_vertices <= v == 24               # geometric_curve_set: merged ends
    assert set(g.kinds) == {"line"}
    for j in g.joins:
        assert 0.0 <= j.angle_deg <= 180.0


def _rational_quarter_arc(r=6.0, z=2.0):
    """The exact quarter circle as a rational quadratic (how CAD writes a fillet arc)."""
    w = np.sqrt(0.5)
    P = np.array([[r, 0, z], [r, r, z], [0, r, z]], float)
    return NurbsData(2, np.r_[0, 0, 0, 1, 1, 1.0], P, np.array([1, w, 1]), (0.0, 1.0))


def test_exact_shape_finds_lines_and_arcs_written_as_bsplines():
    """A degree-1 and a (collinear) cubic B-spline are lines, a rational quadratic
    quarter circle is a circle; a cubic approximation of a circle (error ~1e-5 of the
    radius) and a free-form S-curve are neither."""
    from wireframe_fair.model.graph import exact_shape

    line1 = NurbsData(1, np.r_[0, 0, 1, 1.0], np.array([[0, 0, 0], [3, 4, 5.0]]), None, (0.0, 1.0))
    cubic_line = NurbsData.from_bspline(BSplineCurve.clamped(
        np.outer(np.linspace(0, 1, 6) ** 1.5, [1.0, 2.0, -0.5])))
    assert exact_shape(line1) == "line" and exact_shape(cubic_line) == "line"
    assert exact_shape(_rational_quarter_arc()) == "circle"
    approx = BSplineCurve.circle(radius=6.0, n_control=12)
    assert exact_shape(NurbsData.from_bspline(approx)) is None
    s = np.linspace(0, 1, 8)
    S = NurbsData.from_bspline(BSplineCurve.clamped(np.c_[s, np.sin(2 * np.pi * s), 0.1 * s]))
    assert exact_shape(S) is None
