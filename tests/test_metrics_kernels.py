"""The metrics' fast paths: the prepared evaluation (curve_jet) equals the curves' own
evaluation bit for bit, and the loop kernels (metrics_kernels), plain and compiled,
give the numpy path's values -- on curves whose measures are known exactly."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import quad

from wireframe_fair import jit
from wireframe_fair.curves import evaluation
from wireframe_fair.curves.bspline import BSplineCurve, cross
from wireframe_fair.curves.quadrature import span_pieces
from wireframe_fair.curves.jet import Jet, cached_pieces, sample_size_bound
from wireframe_fair.curves.nurbs import NurbsData, insert_knots
from wireframe_fair.quality import metrics as M
from wireframe_fair.quality import metrics_kernels as K


def parabola(a=1.5, spans=3):
    """``x(u) = (u, u^2, 0)`` on ``[0, a]``: the quadratic Bezier raised to a cubic, its
    span split into ``spans`` (both exact)."""
    Q = np.array([[0, 0, 0], [a / 3, 0, 0], [2 * a / 3, a * a / 3, 0], [a, a * a, 0]], float)
    c = NurbsData(3, np.array([0, 0, 0, 0, a, a, a, a], float), Q)
    return insert_knots(c, spans) if spans > 1 else c


def parabola_measures(a=1.5):
    """Length, ``int k^2 ds`` and ``int (dk/ds)^2 ds`` of ``(u, u^2)`` on ``[0, a]`` from
    ``k = 2 / (1 + 4u^2)^(3/2)``, ``dk/ds = -24 u / (1 + 4u^2)^3``, ``ds = sqrt(1 + 4u^2) du``."""
    L = a * np.sqrt(1 + 4 * a * a) / 2 + np.arcsinh(2 * a) / 4
    E = 4 * a * (8 * a * a + 3) / (3 * (1 + 4 * a * a) ** 1.5)  # 4 int (1 + 4u^2)^(-5/2) du
    V = quad(lambda u: 576 * u * u * (1 + 4 * u * u) ** -5.5, 0, a, epsabs=0, epsrel=1e-13)[0]
    return L, E, V


def helix(a=2.0, b=0.5, turns=1.5, n=200, degree=5):
    T = np.linspace(0.0, 2 * np.pi * turns, n)
    return BSplineCurve.interpolate(np.c_[a * np.cos(T), a * np.sin(T), b * T], degree=degree)


def wobbly(seed, n=14, degree=3, closed=False):
    rng = np.random.default_rng(seed)
    th = np.linspace(0, 2 * np.pi, n, endpoint=not closed)
    P = np.c_[3 * np.cos(th), 2 * np.sin(th), 0.3 * th] + rng.normal(scale=0.2, size=(n, 3))
    return BSplineCurve.periodic(P, degree) if closed else BSplineCurve.clamped(P, degree)


def curves():
    t = np.array([0, 0, 0, 0, 0.3, 0.3, 0.5, 1, 1, 1, 1], float)  # a double knot
    P = np.random.default_rng(7).normal(size=(7, 3))
    return [parabola(), wobbly(1), wobbly(2, degree=5), wobbly(3, closed=True), helix(),
            NurbsData(3, t, P, None, (0.1, 0.9)), NurbsData.from_bspline(wobbly(4, degree=4))]


def test_the_parabola_measures_are_its_closed_forms():
    L, E, V = parabola_measures()
    assert M.integrals(parabola()) == pytest.approx((L, E, V), rel=1e-11)
    assert M.integrals(parabola(), compiled=True) == pytest.approx((L, E, V), rel=1e-11)


@pytest.mark.parametrize("i", range(7))
def test_jet_is_the_curves_own_evaluation_bit_for_bit(i):
    c = curves()[i]
    a, b = c.domain
    u = np.r_[np.linspace(a - 0.1, b + 0.1, 97), a, b]  # outside: clipped or wrapped
    for nder in (2, 3):
        assert np.array_equal(np.array(Jet(c)(u, nder)), evaluation.derivatives3(c, u, nder), equal_nan=True)
    w = np.sqrt(0.5)  # and a rational quarter circle, by its own quotient rule
    circle = NurbsData(2, np.array([0, 0, 0, 1, 1, 1], float), np.array([[1, 0, 0], [1, 1, 0], [0, 1, 0]], float),
                       np.array([1, w, 1]))
    assert np.array_equal(np.array(Jet(circle)(u / (b - a), 3)), evaluation.derivatives3(circle, u / (b - a)))


def test_the_row_cross_product_is_np_cross_and_pieces_are_kept_read_only():
    rng = np.random.default_rng(0)
    x, y = rng.normal(size=(50, 3)) * 1e3, rng.normal(size=(50, 3)) * 1e-3
    assert np.array_equal(cross(x, y), np.cross(x, y))
    c = wobbly(5)
    br = cached_pieces(c, 24)
    assert np.array_equal(br, span_pieces(c, 24)) and cached_pieces(c, 24) is br
    with pytest.raises(ValueError):
        br[0] = 1.0
    assert M.extrema_params(c).flags.writeable


@pytest.mark.parametrize("i", range(7))
def test_compiled_metrics_equal_the_numpy_ones(i):
    c = curves()[i]
    num, com = M.curve_metrics(c), M.curve_metrics(c, compiled=True)
    assert num.curvature_extrema == com.curvature_extrema
    assert np.allclose([com.length, com.bending_energy, com.curvature_variation],
                       [num.length, num.bending_energy, num.curvature_variation], rtol=1e-12, atol=0)


def test_plain_kernels_are_the_numpy_path():
    """The kernels as plain Python (not compiled) on a small curve: the same values."""
    c = parabola(spans=2)
    xg, wg = M.gauss_legendre(M.N_GAUSS)
    br = span_pieces(c, 1)
    budget = M.MAX_PIECES_PER_SPAN * (br.size - 1) + 1000
    got = K.adaptive(*Jet(c).kernel_args, br, xg, wg, M.RTOL, M.MAX_LEVEL, budget)
    assert np.allclose(got, M.integrals(c), rtol=1e-12, atol=0)
    u = M.extrema_params(c)
    x, k = K.points_and_curvature(*Jet(c).kernel_args, u)
    x0, k0 = evaluation.points_and_curvature(c, u)
    assert np.allclose(x, x0, rtol=1e-14, atol=1e-14) and np.allclose(k, k0, rtol=1e-12, atol=0)


def test_helix_curvature_and_closed_curve_extrema_compiled():
    a, b = 2.0, 0.5
    h = helix(a, b)
    _, k = jit.compiled(K).points_and_curvature(*Jet(h).kernel_args, M.extrema_params(h)[5:-5])
    assert np.allclose(k, a / (a * a + b * b), rtol=1e-6)
    T = np.linspace(0, 2 * np.pi, 40, endpoint=False)
    ell = BSplineCurve.interpolate(np.c_[3 * np.cos(T), np.sin(T), 0 * T], closed=True)
    assert M.curvature_extrema(ell, compiled=True) == M.curvature_extrema(ell) == 4


def test_zigzag_kernel_counts_as_count_extrema():
    rng = np.random.default_rng(3)
    walk = jit.compiled(K).zigzag
    for n in (3, 5, 40, 300):
        for _ in range(40):
            v = np.round(np.cumsum(rng.normal(size=n)), 1)  # with plateaus
            d = float(rng.uniform(0, 2))
            for cyc in (False, True):
                assert M.count_extrema(v, d, cyc, compiled=True) == M.count_extrema(v, d, cyc)
            assert K.zigzag(v, d) == walk(v, d)


def cubic_quarter_circle(r=2.0, spans=3):
    """The rational quadratic quarter circle of radius ``r`` raised to degree 3
    (homogeneous degree elevation: exact), its span split into ``spans``."""
    w = np.sqrt(0.5)
    P = r * np.array([[1, 0, 0], [1, 1, 0], [0, 1, 0]], float)
    H = np.c_[P * np.array([1, w, 1])[:, None], [1, w, 1]]
    Q = np.array([H[0], (H[0] + 2 * H[1]) / 3, (2 * H[1] + H[2]) / 3, H[2]])
    c = NurbsData(3, np.array([0, 0, 0, 0, 1, 1, 1, 1], float), Q[:, :3] / Q[:, 3:], Q[:, 3])
    return insert_knots(c, spans)


@pytest.mark.parametrize("r", [0.5, 2.0, 30.0])
def test_rational_cubic_circle_compiled_is_exact_and_the_numpy_path(r):
    c = cubic_quarter_circle(r)
    assert c.is_rational and Jet(c).kernel_args[1].shape[1] == 4
    L, E, V = M.integrals(c, compiled=True)
    assert L == pytest.approx(np.pi * r / 2, rel=1e-12) and E == pytest.approx(np.pi / (2 * r), rel=1e-12)
    assert V <= 1e-20 / r**3
    assert np.allclose((L, E, V), M.integrals(c), rtol=1e-12, atol=1e-24 / r**3)
    u = M.extrema_params(c)
    _, k = jit.compiled(K).points_and_curvature(*Jet(c).kernel_args, u)
    assert np.allclose(k, 1 / r, rtol=1e-13) and np.allclose(k, evaluation.points_and_curvature(c, u)[1], rtol=1e-13)
    assert M.curvature_extrema(c, compiled=True) == M.curvature_extrema(c) == 0


@pytest.mark.parametrize("seed", range(6))
def test_the_poles_box_bounds_every_sample_box_and_is_closed_decides_as_by_samples(seed):
    rng = np.random.default_rng(seed)
    n, k = 8, 3
    P = rng.normal(size=(n, 3)) + 10.0 ** rng.integers(0, 4)  # far from the origin too
    t = np.r_[[0.0] * k, np.sort(rng.uniform(0, 1, n - k + 1)), [1.0] * k]
    t[k], t[n] = 0.0, 1.0
    c = NurbsData(k, t, P, rng.uniform(0.2, 5.0, n) if seed % 2 else None)
    box = c.sample_box
    assert np.linalg.norm(box[1] - box[0]) <= sample_size_bound(c)
    closed = NurbsData(k, t, np.vstack([P[:-1], P[:1]]), c.weights)  # ends meet, tangents not
    for curve in (c, closed):
        size = np.linalg.norm(np.ptp(curve.sample(64), axis=0))
        a, b = curve.end_points()
        by_samples = not (size == 0 or np.linalg.norm(b - a) > 1e-9 * size) and \
            M.tangent_angle_deg(*curve.end_tangents()[::-1]) <= 1e-4
        assert M.is_closed(curve) == by_samples
    assert sample_size_bound(NurbsData(k, t, P, -np.ones(n))) == np.inf
    assert M.is_closed(NurbsData.from_bspline(wobbly(seed, closed=True)))
