"""SpanPolynomials: a curve's spans as Taylor polynomials give de Boor's values to round-off."""

import numpy as np
import pytest

from wireframe_fair.curves.bspline import BSplineCurve
from wireframe_fair.curves.nurbs import NurbsData
from wireframe_fair.curves.pieces import CHUNK, SpanPolynomials


def _curve(k, n, seed, multiple=False):
    rng = np.random.default_rng(seed)
    inner = np.sort(rng.uniform(0.0, 1.0, n - k - 1))
    if multiple and inner.size >= 3:
        inner[1] = inner[2]            # a double knot: a span of zero width between
    t = np.r_[np.zeros(k + 1), inner, np.ones(k + 1)]
    return BSplineCurve(t, np.cumsum(rng.normal(size=(n, 3)), axis=0), k)


@pytest.mark.parametrize("k", [2, 3, 4, 5])
@pytest.mark.parametrize("multiple", [False, True])
def test_values_and_derivatives_are_de_boors_to_round_off(k, multiple):
    c = _curve(k, 40, 7 * k, multiple)
    rng = np.random.default_rng(k)
    # random parameters, every break (values from the right) and a chunk boundary's worth
    u = np.sort(np.r_[rng.uniform(0, 1, CHUNK + 17), np.unique(c.knots)])
    got = SpanPolynomials(c)(u, 2)
    want = c.derivatives(u, 2)
    for d in range(3):
        scale = np.max(np.abs(want[d]))
        assert np.max(np.abs(got[d] - want[d])) <= 1e-12 * scale, d
    assert np.array_equal(SpanPolynomials(c).points(u), np.ascontiguousarray(got[0]))


def test_nurbs_input_is_clipped_to_its_domain_and_rational_refused():
    c = _curve(3, 12, 1)
    g = NurbsData.from_bspline(c)
    u = np.array([-0.5, 0.0, 0.3, 1.0, 1.5])
    got = SpanPolynomials(g)(u, 1)
    want = g.derivatives(u, 1)
    assert np.allclose(got[0], want[0], rtol=0, atol=1e-12) and np.allclose(got[1], want[1], rtol=0, atol=1e-11)
    assert len(SpanPolynomials(_curve(2, 8, 2))(u, 2)) == 3
    w = NurbsData(3, g.knots, g.poles, np.linspace(1, 2, g.n_poles))
    with pytest.raises(ValueError):
        SpanPolynomials(w)


def test_above_the_degree_the_derivatives_vanish():
    c = BSplineCurve(np.r_[0, 0, 0.5, 1, 1.0], np.array([[0, 0, 0], [1, 2, 0], [3, 1, 1.0]]), 1)
    x, d1, d2 = SpanPolynomials(c)(np.linspace(0, 1, 9), 2)
    assert np.array_equal(d2, np.zeros((9, 3)))
    assert np.allclose(x, c(np.linspace(0, 1, 9)), rtol=0, atol=1e-15)


def test_span_index_by_counting_is_bisections():
    """Increasing parameters find their spans by counting, others by bisection: the same
    spans (breaks to the right, the last break in the last span, outside clipped)."""
    c = _curve(3, 30, 5, multiple=True)
    p = SpanPolynomials(c)
    br = np.unique(c.knots)
    u = np.sort(np.r_[np.random.default_rng(4).uniform(-0.1, 1.1, 500), br, br])
    want = np.clip(np.searchsorted(p.breaks, np.clip(u, 0, 1), side="right") - 1, 0, p.breaks.size - 2)
    assert np.array_equal(p.spans(np.clip(u, 0, 1)), want)
    perm = np.random.default_rng(5).permutation(u.size)
    assert np.array_equal(p.spans(np.clip(u, 0, 1)[perm]), want[perm])
    x, d1 = p(u, 1)
    assert np.array_equal(p(u[perm], 1)[1], d1[perm]) and np.array_equal(p.derivative(u, 1), d1)


def test_curvature_is_the_metrics_curvature_to_round_off():
    from wireframe_fair.curves import evaluation

    c = _curve(3, 60, 11)
    u = np.linspace(0, 1, 3001)
    x, k = SpanPolynomials(c).points_and_curvature(u)
    x0, k0 = evaluation.points_and_curvature(NurbsData.from_bspline(c), u)
    assert np.max(np.abs(x - x0)) <= 1e-12 * np.max(np.abs(x0))
    assert np.max(np.abs(k - k0) / k0) <= 1e-9
    line = BSplineCurve(np.r_[0, 0, 1, 1.0], np.array([[0, 0, 0], [2, 1, 0.0]]), 1)
    assert np.array_equal(SpanPolynomials(line).points_and_curvature(u)[1], np.zeros(u.size))


@pytest.mark.parametrize("k", [1, 2, 3, 5])
def test_curvature_on_pieces_is_at_the_split_spans(k):
    from wireframe_fair.curves.quadrature import split_spans

    c = _curve(k, 30, 3 * k, multiple=True)
    p = SpanPolynomials(c)
    u = split_spans(p.breaks, 24)
    x, kap = p.points_and_curvature(per_span=24)
    x0, k0 = p.points_and_curvature(u)
    assert x.shape == x0.shape and np.max(np.abs(x - x0)) <= 1e-12 * np.max(np.abs(x0))
    fin = np.isfinite(k0)
    assert np.array_equal(fin, np.isfinite(kap))
    assert np.max(np.abs(kap - k0)[fin] / np.maximum(k0[fin], 1e-300)) <= 1e-8 if k > 1 else np.all(kap[fin] == 0)
