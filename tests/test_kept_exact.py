"""A curve the fit cannot match is kept exactly as read, not fatal (issue 15).

The issue's curve: "curve #773: the 1 fixed points cannot be met with up to 4000 spans",
a closed degree-6 B-spline with 55 poles and one vertex. Made here: two C0 knots
(multiplicity 6) with the span between them of zero length (its seven poles coincide),
as a closed curve assembled from pieces has at its seam. The fit saw two breaks at one
arc length and gave the fitted curve a knot of multiplicity 2 x 3 there, for which no
fit exists at any count; breaks at one arc length are now one (docs/fitting.md).
Measured on the written file.
"""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from wireframe_fair.curves.nurbs import NurbsData
from wireframe_fair.fitting.fit import fit_curve, fit_wireframe
from wireframe_fair.model.wireframe import CurveRecord, Wireframe


def closed_degree6(zero_span: bool = True) -> NurbsData:
    """Clamped, closed (last pole = first), degree 6, 55 poles, two C0 knots with a
    zero-length span between them when ``zero_span``."""
    k, n = 6, 55
    inner = list(np.linspace(0, 1, n - k - 1 - 2 * k + 3)[1:-1])
    j = len(inner) // 2
    u1, u2 = inner[j], 0.5 * (inner[j] + inner[j + 1])
    t = np.array([0.0] * (k + 1) + inner[:j] + [u1] * k + [u2] * k + inner[j + 1:] + [1.0] * (k + 1))
    n = t.size - k - 1
    th = np.linspace(0, 2 * np.pi, n)
    r = 40 + 8 * np.cos(th) + 3 * np.sin(2 * th)
    P = np.c_[2.0 * r * np.cos(th), 0.3 * r * np.sin(th), 5 * np.sin(th)]
    P[-1] = P[0]
    if zero_span:
        span = int(np.searchsorted(t, u1, side="right")) - 1
        P[span - k: span + 1] = P[span - k]
    return NurbsData(k, t, P)


def _distance(a: NurbsData, b: NurbsData, m: int = 20000, dense: int = 400000) -> float:
    """``max dist(a(u), b)`` over ``m`` points of ``a``, against the polyline of ``dense``
    points of ``b``, both uniform in arc length (a parameter-uniform sampling of this
    curve is 2e-3 apart next to its kink, where its parametric speed is 4761)."""
    from scipy.spatial import cKDTree

    from wireframe_fair.curves.arclength import ArcLength

    def uniform(g, k):  # with the knots: a chord across the kink cuts its corner
        arc = ArcLength(g)
        return g(np.unique(np.concatenate([arc.u_of_s(np.linspace(0.0, arc.length, k)),
                                           g.breakpoints()])))

    p, q = uniform(a, m), uniform(b, dense)
    _, i = cKDTree(q).query(p)
    best = np.linalg.norm(p - q[i], axis=1)
    for j in (np.maximum(i - 1, 0), np.minimum(i + 1, len(q) - 1)):
        seg = q[j] - q[i]
        ss = np.maximum(np.einsum("qc,qc->q", seg, seg), 1e-300)
        t = np.clip(np.einsum("qc,qc->q", p - q[i], seg) / ss, 0, 1)
        best = np.minimum(best, np.linalg.norm(p - q[i] - t[:, None] * seg, axis=1))
    return float(best.max())


def _wireframe(*geoms) -> Wireframe:
    return Wireframe(tuple(CurveRecord(f"c{i}", None, "bspline", g) for i, g in enumerate(geoms)),
                     unit="mm")


def test_the_closed_degree6_curve_is_fitted():
    g = closed_degree6()
    assert g.degree == 6 and g.n_poles == 55 and np.allclose(g.end_points()[0], g.end_points()[1], rtol=0, atol=1e-12)
    tol = 1e-6 * _wireframe(g).diagonal()
    r = fit_curve(g, tolerance=tol)
    assert r.within_tolerance and not r.kept_exact
    f = NurbsData.from_bspline(r.curve)
    assert _distance(f, g) <= tol and _distance(g, f) <= tol


def _cli(*args):
    return subprocess.run([sys.executable, "-m", "wireframe_fair.cli", *map(str, args)],
                          capture_output=True, text=True, timeout=900)


def test_convert_fits_it_on_the_written_file(tmp_path):
    from wireframe_fair.step import read_step, write_step

    src, out = tmp_path / "closed6.step", tmp_path / "out.step"
    write_step(_wireframe(closed_degree6()), src)
    p = _cli("convert", src, out, "--json")
    assert p.returncode == 0, p.stderr
    s = json.loads(p.stdout)
    assert s["kept_exact"] == 0 and s["curves"][0]["within_tolerance"]
    a, b = read_step(src).curves[0].geometry, read_step(out).curves[0].geometry
    assert b.degree == 3 and _distance(b, a) <= s["tolerance"] * (1 + 1e-6)


def test_a_curve_no_fit_matches_is_kept_exact_unless_strict(tmp_path):
    """With 8 control points a curve cannot interpolate every 20th of its 200 samples:
    ``convert`` keeps it exactly as read (degree, knots, poles, weights) and says why;
    ``--strict`` makes it exit 6 and write nothing."""
    from wireframe_fair.step import read_step, write_step

    src, out = tmp_path / "in.step", tmp_path / "out.step"
    line = NurbsData(1, [0, 0, 1, 1], np.array([[0.0, 0, 0], [100.0, 0, 0]]))
    write_step(_wireframe(closed_degree6(False), line), src)
    p = _cli("convert", src, out, "--control", 8, "--fix-every", 20, "--json")
    assert p.returncode == 0, p.stderr
    s = json.loads(p.stdout)
    assert s["kept_exact"] == 1
    kept = [c for c in s["curves"] if c["kept_exact"]]
    assert "does not fit" in kept[0]["reason"] or "cannot be met" in kept[0]["reason"]
    a, b = read_step(src).curves[0].geometry, read_step(out).curves[0].geometry
    assert b.degree == a.degree == 6 and np.array_equal(b.knots, a.knots)
    assert np.allclose(b.poles, a.poles, rtol=0, atol=1e-12 * 200)
    p = _cli("convert", src, tmp_path / "strict.step", "--control", 8, "--fix-every", 20, "--strict")
    assert p.returncode == 6 and "(--strict)" in p.stderr and "c0" in p.stderr
    assert not (tmp_path / "strict.step").exists()


def test_fit_wireframe_reports_kept_curves():
    wf = _wireframe(closed_degree6(False))
    out, fits = fit_wireframe(wf, n_control=8, fixed_every=20)
    assert fits[0].kept_exact and fits[0].curve is None and out.curves[0] is wf.curves[0]
    with pytest.raises(Exception, match="--strict"):
        fit_wireframe(wf, n_control=8, fixed_every=20, strict=True)
