"""CAx-IF validation properties against exact values."""

from __future__ import annotations

import numpy as np
import pytest

from wireframe_fair import BSplineCurve, CurveRecord, NurbsData, Wireframe
from wireframe_fair.quality.validation import compare, properties


def _rec(geometry, name=""):
    return CurveRecord(name, None, "bspline", geometry)


def _quarter(r, center, a0):
    """Exact rational quarter circle of radius r from angle a0 (degree 2, 3 poles)."""
    c, s = np.cos, np.sin
    a1, am = a0 + np.pi / 2, a0 + np.pi / 4
    p0 = center + r * np.array([c(a0), s(a0), 0])
    p2 = center + r * np.array([c(a1), s(a1), 0])
    p1 = center + r * np.sqrt(2) * np.array([c(am), s(am), 0])
    return NurbsData(2, [0, 0, 0, 1, 1, 1], np.array([p0, p1, p2]), [1, np.sqrt(0.5), 1])


def test_exact_circle_length_and_centroid():
    center = np.array([1.0, -2.0, 3.0])
    wf = Wireframe(tuple(_rec(_quarter(2.5, center, k * np.pi / 2)) for k in range(4)))
    p = properties(wf)
    assert p["curves"] == 4
    assert p["length"] == pytest.approx(2 * np.pi * 2.5, rel=1e-12)
    assert np.allclose(p["centroid"], center, atol=1e-12)
    assert np.allclose(p["bbox"], [center - [2.5, 2.5, 0], center + [2.5, 2.5, 0]], atol=1e-12)


def test_single_quarter_arc_centroid_is_the_textbook_value():
    # centroid of a circular arc of half-angle t: distance r sin(t)/t from the centre
    r = 3.0
    p = properties(Wireframe((_rec(_quarter(r, np.zeros(3), -np.pi / 4)),)))
    assert p["length"] == pytest.approx(np.pi * r / 2, rel=1e-12)
    t = np.pi / 4
    assert np.allclose(p["centroid"], [r * np.sin(t) / t, 0, 0], atol=1e-12)


def test_box_edges():
    a, b, c = 10.0, 20.0, 30.0
    corners = np.array([[x, y, z] for x in (0, a) for y in (0, b) for z in (0, c)])
    edges = [(i, j) for i in range(8) for j in range(i + 1, 8)
             if np.count_nonzero(corners[i] != corners[j]) == 1]
    assert len(edges) == 12
    curves = tuple(_rec(NurbsData(1, [0, 0, 1, 1], corners[[i, j]])) for i, j in edges)
    p = properties(Wireframe(curves))
    assert p["length"] == pytest.approx(4 * (a + b + c), rel=1e-14)
    assert np.allclose(p["centroid"], [a / 2, b / 2, c / 2], atol=1e-12)
    assert p["diagonal"] == pytest.approx(np.sqrt(a * a + b * b + c * c), rel=1e-12)


def test_polynomial_spline_length_matches_dense_polyline():
    rng = np.random.default_rng(3)
    curve = BSplineCurve.clamped(rng.normal(size=(9, 3)), 3)
    wf = Wireframe((_rec(NurbsData.from_bspline(curve)),))
    pts = curve(np.linspace(*curve.domain, 200001))
    poly = np.linalg.norm(np.diff(pts, axis=0), axis=1).sum()
    assert properties(wf)["length"] == pytest.approx(poly, rel=1e-8)


def test_compare_measures_shift_and_detects_missing_curves():
    wf = Wireframe(tuple(_rec(_quarter(1.0, np.zeros(3), k * np.pi / 2)) for k in range(4)))
    shift = np.array([1e-3, 0, 0])
    moved = wf.with_curves(c.with_geometry(NurbsData(
        2, c.geometry.knots, c.geometry.poles + shift, c.geometry.weights))
        for c in wf.curves)
    a, b = properties(wf), properties(moved)
    d = compare(a, b, rel_tol=1e-6)
    assert not d["ok"] and d["length"] < 1e-12
    assert d["centroid"] == pytest.approx(1e-3 / a["diagonal"], rel=1e-9)
    assert compare(a, a)["ok"]
    fewer = properties(wf.with_curves(wf.curves[:3]))
    assert compare(a, fewer)["curves"] == -1 and not compare(a, fewer)["ok"]


def test_units_must_agree_and_empty_is_rejected():
    wf = Wireframe((_rec(_quarter(1.0, np.zeros(3), 0.0)),))
    inch = Wireframe(wf.curves, unit="inch", unit_mm=25.4)
    with pytest.raises(ValueError, match="different units"):
        compare(properties(wf), properties(inch))
    with pytest.raises(ValueError, match="empty"):
        properties(Wireframe(()))
