"""fit.py: constrained B-spline fits, measured against exact curves."""

from __future__ import annotations

import time

import numpy as np
import pytest

from wireframe_fair import BSplineCurve, NurbsData, UsageError, Wireframe, CurveRecord
from wireframe_fair.curves.arclength import deviation
from wireframe_fair.fitting.fit import clamp_to_domain, fit_curve, fit_wireframe

W = np.sqrt(0.5)


def rational_circle(r=1.0, center=(0.0, 0.0, 0.0)):
    """Exact full circle: rational quadratic with 9 poles (NURBS Book ex. 7.2)."""
    P = np.array([[1, 0, 0], [1, 1, 0], [0, 1, 0], [-1, 1, 0], [-1, 0, 0], [-1, -1, 0],
                  [0, -1, 0], [1, -1, 0], [1, 0, 0]], float) * r + np.asarray(center)
    t = np.array([0, 0, 0, .25, .25, .5, .5, .75, .75, 1, 1, 1])
    return NurbsData(2, t, P, np.array([1, W, 1, W, 1, W, 1, W, 1]))


def rational_ellipse_arc(a=3.0, b=1.0):
    """Exact quarter ellipse (x/a)^2 + (y/b)^2 = 1 in the plane z = 0.5."""
    P = np.array([[a, 0, .5], [a, b, .5], [0, b, .5]])
    return NurbsData(2, np.array([0, 0, 0, 1, 1, 1.]), P, np.array([1, W, 1]))


def smooth_spline(n=100):
    """Cubic interpolant of a (2, 3) torus knot with ``n`` poles."""
    th = np.linspace(0, 4 * np.pi, n)
    pts = np.c_[np.cos(th) * (2 + np.cos(1.5 * th)), np.sin(th) * (2 + np.cos(1.5 * th)),
                np.sin(1.5 * th)]
    return NurbsData.from_bspline(BSplineCurve.interpolate(pts))


def size(g):
    return float(np.linalg.norm(np.ptp(g.sample(400), axis=0)))


# ------------------------------------------------------------------- interpolation


def test_ends_and_interior_fixed_points_exact():
    g = smooth_spline(40)
    L = size(g)
    r = fit_curve(g, tolerance=1e-4 * L, fixed_every=25)
    assert r.fixed_params.size >= 9                       # 7 interior + 2 ends
    assert r.fixed_error <= 1e-12 * L
    got = r.curve(r.fixed_params)
    assert np.max(np.linalg.norm(got - r.fixed_points, axis=1)) <= 1e-12 * L
    assert np.array_equal(r.curve.control[0], g.end_points()[0])
    assert np.array_equal(r.curve.control[-1], g.end_points()[1])
    # targets lie on the input curve
    assert deviation(NurbsData(1, [0, 0, 1, 1], r.fixed_points[:2]), g) < np.inf
    assert r.within_tolerance and r.max_deviation <= 1e-4 * L


def test_fixed_params_and_projected_points():
    g = rational_circle(2.0)
    u = np.array([0.1, 0.37, 0.8])
    r = fit_curve(g, tolerance=1e-5, fixed_params=u)
    assert np.allclose(r.fixed_points[1:-1], g(u), atol=0, rtol=0)
    assert r.fixed_error <= 1e-12 * 4
    q = g(np.array([0.6])) * 1.01                        # off the curve: projected onto it
    r2 = fit_curve(g, tolerance=1e-5, fixed_points=q)
    assert abs(np.linalg.norm(r2.fixed_points[1]) - 2.0) <= 1e-12
    assert np.allclose(r2.fixed_points[1], g(np.array([0.6]))[0], atol=1e-9)
    assert r2.fixed_error <= 1e-12 * 4


def test_fixed_params_outside_domain_named():
    with pytest.raises(UsageError, match=r"\[0.0, 1.0\]"):
        fit_curve(rational_circle(), tolerance=1e-3, fixed_params=[1.5])


# ------------------------------------------------------------------- deviation


@pytest.mark.parametrize("make", [rational_circle, rational_ellipse_arc, smooth_spline])
def test_deviation_within_tolerance_at_10x_denser_sampling(make):
    g = make()
    tol = 1e-6 * size(g)
    r = fit_curve(g, tolerance=tol)
    dense = deviation(r.curve, g, per_span=200, minimum=2000)
    assert r.within_tolerance
    assert dense <= tol
    assert abs(dense - r.max_deviation) <= 0.05 * tol      # the fit's own measure agrees
    # the measure is not blind: a shifted copy deviates by the shift
    moved = NurbsData.from_bspline(r.curve.with_control(r.curve.control + [0, 0, 1e-3]))
    assert deviation(moved, g) == pytest.approx(1e-3, rel=1e-3)


def test_exact_circle_radius_error_matches_deviation():
    """Independent check: distance to an exact circle is | |x - c| - r | in its plane."""
    g = rational_circle(5.0, center=(1, 2, 3))
    r = fit_curve(g, tolerance=1e-5)
    s = np.linspace(0, 1, 20001)
    x = r.curve(s) - [1, 2, 3]
    radial = np.abs(np.linalg.norm(x, axis=1) - 5.0)
    assert np.max(np.abs(x[:, 2])) <= 1e-13
    assert np.max(radial) <= 1e-5
    assert np.max(radial) == pytest.approx(r.max_deviation, rel=0.02)


def test_line_is_exact_with_collinear_control_points():
    line = NurbsData(1, [0, 0, 1, 1], np.array([[0, 0, 0], [3.0, 1.0, 2.0]]))
    r = fit_curve(line, tolerance=1e-9)
    assert r.n_control == 4 and r.curve.degree == 3
    d = r.curve.control - line.poles[0]
    e = (line.poles[1] - line.poles[0]) / np.linalg.norm(line.poles[1] - line.poles[0])
    assert np.max(np.linalg.norm(d - (d @ e)[:, None] * e, axis=1)) <= 1e-14
    assert r.max_deviation <= 1e-14
    speed = r.curve.speed(np.linspace(0, 1, 101))
    assert np.ptp(speed) <= 1e-12 * speed.mean()          # arc-length parametrisation


def test_circle_control_points_grow_like_tol_to_minus_quarter():
    g = rational_circle()
    tols = np.logspace(-3, -8, 11)
    n = np.array([fit_curve(g, tolerance=t).n_control for t in tols])
    slope = np.polyfit(np.log(tols), np.log(n - 3), 1)[0]
    assert -0.32 <= slope <= -0.18, (slope, n)


def test_convergence_order_of_cubic_at_least_3_5():
    """Analytic input (an elliptic arc, one rational span): O(h^4) for cubics. (A cubic
    interpolant as input has third-derivative jumps at its knots: only O(h^3).)"""
    g = rational_ellipse_arc()
    ns = np.array([23, 32, 45, 64, 90])
    dev = np.array([fit_curve(g, tolerance=1.0, n_control=int(n)).max_deviation for n in ns])
    order = -np.polyfit(np.log(ns - 3), np.log(dev), 1)[0]
    assert order >= 3.5, (order, dev)


def test_given_count_that_cannot_meet_tolerance_is_reported():
    g = rational_circle()
    r = fit_curve(g, tolerance=1e-9, n_control=6)
    assert r.n_control == 6 and not r.within_tolerance and r.max_deviation > 1e-9


# ------------------------------------------------------------------- tangents, knots


def test_end_tangent_directions_kept():
    g = rational_ellipse_arc()
    r = fit_curve(g, tolerance=1e-5)
    for end, s in ((0, 0.0), (1, 1.0)):
        t_in = g.end_tangents()[end]
        t_out = r.curve.tangent(np.array([s]))[0]
        ang = np.arctan2(np.linalg.norm(np.cross(t_in, t_out)), t_in @ t_out)
        assert ang <= 1e-10


def test_g1_join_of_two_inputs_stays_g1():
    g = rational_circle()
    a = NurbsData(g.degree, g.knots, g.poles, g.weights, (0.0, 0.3))
    b = NurbsData(g.degree, g.knots, g.poles, g.weights, (0.3, 1.0))
    ra, rb = fit_curve(a, tolerance=1e-6), fit_curve(b, tolerance=1e-6)
    ta, tb = ra.curve.tangent(np.array([1.0]))[0], rb.curve.tangent(np.array([0.0]))[0]
    # atan2: arccos of a dot one ulp below 1 is already 1.5e-8 rad
    assert np.arctan2(np.linalg.norm(np.cross(ta, tb)), ta @ tb) <= 1e-10
    assert np.linalg.norm(ra.curve(np.array([1.0])) - rb.curve(np.array([0.0]))) <= 1e-14


def test_keep_knots_polynomial_is_exact():
    rng = np.random.default_rng(7)
    g = NurbsData.from_bspline(BSplineCurve.clamped(rng.normal(size=(12, 3)), degree=5))
    r = fit_curve(g, tolerance=1e-9, keep_knots=True)
    assert r.kept_knots and r.curve.degree == 5
    assert np.array_equal(r.curve.knots, g.knots) and np.array_equal(r.curve.control, g.poles)
    assert r.max_deviation <= 1e-13


def test_clamp_trimmed_unclamped_input_is_the_same_curve():
    rng = np.random.default_rng(3)
    P = rng.normal(size=(8, 3))
    t = np.arange(12, dtype=float)                       # uniform, unclamped, degree 3
    g = NurbsData(3, t, P, None, (3.4, 7.6))
    c = clamp_to_domain(g)
    assert np.all(c.knots[:4] == 3.4) and np.all(c.knots[-4:] == 7.6)
    u = np.linspace(3.4, 7.6, 301)
    assert np.max(np.abs(c(u) - g(u))) <= 1e-13
    r = fit_curve(g, tolerance=1e-9, keep_knots=True)
    assert r.max_deviation <= 1e-12 and r.curve.domain == (3.4, 7.6)


def test_c0_kink_gets_a_knot_and_is_interpolated():
    """A polyline (degree 1) fits exactly: every vertex a kink, every piece straight."""
    P = np.array([[0, 0, 0], [1, 0, 0], [1, 2, 0], [3, 2, 1.0]])
    g = NurbsData(1, [0, 0, 1, 2, 3, 3], P)
    r = fit_curve(g, tolerance=1e-9)
    assert r.max_deviation <= 1e-13
    assert np.allclose(r.fixed_points, P, atol=1e-15)
    assert r.fixed_error <= 1e-14


def test_noisy_samples_fit_within_tolerance():
    rng = np.random.default_rng(11)
    th = np.linspace(0, np.pi, 200)
    pts = np.c_[np.cos(th), np.sin(th), 0.1 * th] + rng.normal(scale=1e-3, size=(200, 3))
    g = NurbsData.from_bspline(BSplineCurve.interpolate(pts))
    r = fit_curve(g, tolerance=5e-3)
    assert r.within_tolerance and r.n_control < 40
    assert deviation(r.curve, g, per_span=200, minimum=2000) <= 5e-3


# ------------------------------------------------------------------- speed, wireframe


def test_100_pole_input_fits_fast():
    g = smooth_spline(100)
    tol = 1e-4 * size(g)
    fit_curve(g, tolerance=tol)
    best = min(_timed(lambda: fit_curve(g, tolerance=tol)) for _ in range(5))
    assert best < 0.05, best


def _timed(f):
    """CPU time of this process (the suite shares 2 cores with other jobs)."""
    t0 = time.process_time()
    f()
    return time.process_time() - t0


def test_fit_wireframe_keeps_identity():
    recs = (CurveRecord("Kreis ä", 11, "circle", rational_circle(), (1.0, 0.0, 0.0), "L1", "p"),
            CurveRecord("", 12, "ellipse", rational_ellipse_arc(), None, None, None))
    wf = Wireframe(recs, unit="inch", unit_mm=25.4)
    out, fits = fit_wireframe(wf)
    tol = 1e-6 * wf.diagonal()
    assert [c.name for c in out.curves] == ["Kreis ä", ""]
    assert [c.kind for c in out.curves] == ["circle", "ellipse"]
    assert out.curves[0].color == (1.0, 0.0, 0.0) and out.curves[0].layer == "L1"
    assert out.unit == "inch" and out.curves[1].entity_id == 12
    for rec, f in zip(out.curves, fits):
        assert f.tolerance == pytest.approx(tol) and f.within_tolerance
        assert not rec.geometry.is_rational
    assert deviation(out.curves[0].geometry, wf.curves[0].geometry) <= tol


def _slow_end_bezier():
    """t4mec.stp's curve #982 (ProSTEP, METRE): a degree-13 Bezier whose last two poles
    are 1.8e-5 apart, so the speed at the end is 5e-4 of the mean and the end tangent
    turns by ~90 degrees within a few microns."""
    P = np.array([[0.971955238, 0.409670419, -0.58918382], [0.978070856, 0.391070328, -0.588377978],
                  [0.996776435, 0.333736219, -0.58589387], [1.00021789, 0.306283888, -0.584328964],
                  [1.00494088, 0.293872244, -0.583836265], [1.00347762, 0.271393867, -0.582260098],
                  [1.02996434, 0.224259474, -0.58102508], [1.01169632, 0.177132205, -0.576690177],
                  [1.03655885, 0.138953447, -0.575926737], [1.01647339, 0.12919813, -0.573897257],
                  [1.03046297, 0.118524504, -0.574182686], [1.02994332, 0.0776200472, -0.571512901],
                  [1.02500628, -3.63982386e-08, -0.566150859], [1.02501827, -3.64091226e-08, -0.566164455]])
    return NurbsData(13, np.r_[np.zeros(14), np.ones(14)], P, None, (0.0, 1.0))


def test_arc_length_inverse_holds_at_a_slow_end():
    """u_of_s inverts s_of_u to round-off everywhere, also in the last micron of a curve
    whose speed nearly vanishes there (the Hermite inverse alone overshot whole cells,
    which left fit spans without samples and made the fit singular)."""
    from wireframe_fair.curves.arclength import ArcLength

    arc = ArcLength(_slow_end_bezier())
    s = np.concatenate([np.linspace(0, 1, 2001), 1 - np.logspace(-12, -2, 200)]) * arc.length
    u = arc.u_of_s(s)
    assert np.all((u >= 0) & (u <= 1))
    assert np.max(np.abs(arc.s_of_u(u) - s)) <= 1e-12 * arc.length


def test_projected_feet_recover_parameters_and_are_orthogonal():
    """``distance.feet`` (the foot-point search of the fit's fixed points, the retouch's
    and the acceptance): points on a rational curve with one short span give back their
    parameters; points pushed off the curve along a normal come back to the same foot
    (the residual is orthogonal to the tangent there); points beyond an end get the end.
    A foot from the dense samples alone misses by up to a sample cell (1e-3 here)."""
    from wireframe_fair.curves.distance import feet

    P = np.array([[0, 0, 0], [1, 2, 0], [3, -1, 1], [4, 1, 0], [6, 0, 2.0], [7, 1, 1]])
    g = NurbsData(3, np.r_[0, 0, 0, 0, 0.01, 0.6, 1, 1, 1, 1.0], P, np.array([1, 0.8, 1.3, 1, 0.9, 1.0]),
                  (0.0, 1.0))
    u = np.r_[0.003, 0.007, np.linspace(0.02, 0.98, 23)]
    x, d1, d2 = g.derivatives(u, 2)
    assert np.max(np.abs(feet(x, g)[0] - u)) <= 1e-12
    normal = np.cross(d1, np.cross(d1, d2))
    off = x + 1e-3 * normal / np.linalg.norm(normal, axis=1)[:, None]
    assert np.max(np.abs(feet(off, g)[0] - u)) <= 1e-9
    assert np.allclose(feet([P[0] - [1, 0, 0], P[-1] + [1, 1, 0]], g)[0], [0.0, 1.0])


def test_arc_length_inverse_reaches_a_root_on_a_grid_node():
    """Where the root of ``s_of_u(u) = s`` lies on a node of the arc-length grid (``s`` a
    tabulated length, or a rounding below it), Newton's step lands on the bracket's end.
    Taking the open bracket then halved it 30 times and stopped 1e-11 of the length
    short; with the closed bracket the answer is exact to round-off."""
    from wireframe_fair.curves.arclength import ArcLength

    P = np.array([[0, 0, 0], [1, 2, 0], [3, -1, 1], [4, 1, 0], [6, 0, 2.0]])
    arc = ArcLength(NurbsData(3, np.r_[0, 0, 0, 0, 0.4, 1, 1, 1, 1.0], P, None, (0.0, 1.0)))
    nodes = arc.table[1:-1]
    s = np.concatenate([nodes, np.nextafter(nodes, 0), np.nextafter(nodes, np.inf)])
    u = arc.u_of_s(s)
    assert np.max(np.abs(arc.s_of_u(u) - s)) <= 1e-14 * arc.length


def test_slow_end_curve_fits_within_tolerance_quickly():
    """The curve that made convert of t4mec.stp run out of memory: fits to 2.3e-6 (1e-6
    of the part's diagonal) with ends and end tangents exact, in well under a second."""
    g = _slow_end_bezier()
    t0 = time.perf_counter()
    r = fit_curve(g, tolerance=2.29e-6)
    elapsed = time.perf_counter() - t0
    assert r.within_tolerance and r.max_deviation <= 2.29e-6
    assert deviation(r.curve, g, per_span=60) <= 2.29e-6 * 1.05
    assert r.fixed_error <= 1e-12 and r.n_control < 200
    assert elapsed < 5.0, elapsed  # it ran > 150 s and out of memory before the fix


def _with_micro_end_span(length: float, turn: float = 1e-3) -> tuple[NurbsData, NurbsData]:
    """A planar arc-like cubic and the same curve with a last span ``length`` long
    after a C0 knot, turned by ``turn`` rad (as CAD exports leave at trimmed ends)."""
    P = np.array([[0, 0, 0], [1, 0, 0], [2, 0.6, 0], [3, 1.5, 0]], float)
    body = NurbsData(3, np.r_[[0.0] * 4, [1.0] * 4], P, None)
    t = P[3] - P[2]
    t /= np.linalg.norm(t)
    c, s = np.cos(turn), np.sin(turn)
    d = np.array([c * t[0] - s * t[1], s * t[0] + c * t[1], 0.0])
    tail = P[3] + np.outer([1 / 3, 2 / 3, 1.0], d) * length
    knots = np.r_[[0.0] * 4, [1.0] * 3, [1.0 + length] * 4]
    return body, NurbsData(3, knots, np.vstack([P, tail]), None)


@pytest.mark.parametrize("degree", [3, 5])
def test_micro_end_span_is_the_end_not_a_break(degree):
    """A span at an end shorter than 1 % of the tolerance is the end itself: the fit's end
    curvature is the body's to the fit's accuracy (a break there made the last fitted
    span that short, and its end curvature round-off), the end knot is not repeated
    beyond ``degree + 1``, and the fit stays within the tolerance; a tail of half the
    tolerance is still a break."""
    from wireframe_fair.curves.evaluation import end_curvature_vectors

    tol = 1e-3
    body, micro = _with_micro_end_span(1e-7)
    r = fit_curve(micro, tolerance=tol, degree=degree)
    k_body = np.linalg.norm(end_curvature_vectors(body)[1])
    k_fit = np.linalg.norm(end_curvature_vectors(r.curve)[1])
    assert abs(k_fit - k_body) < 0.1 * k_body
    assert np.sum(r.curve.knots == r.curve.knots[-1]) == degree + 1
    assert r.max_deviation <= tol
    _, longer = _with_micro_end_span(0.5 * tol, turn=0.05)
    r = fit_curve(longer, tolerance=tol, degree=degree)
    assert np.sum(r.curve.knots == r.curve.knots[-1]) == degree + 1
    assert np.sum(np.isclose(r.curve.knots, r.curve.knots[-1], rtol=0, atol=tol)) > degree + 1


def test_newton_distances_stopped_within_enough_decide_as_the_full_ones():
    """Stopped once within ``enough``, the largest distance is an upper bound of the full
    result, within ``enough`` exactly when the full result is."""
    from wireframe_fair.curves.arclength import newton_distances

    rng = np.random.default_rng(5)
    th = np.linspace(0.0, 3.0, 40)
    g = NurbsData.from_bspline(BSplineCurve.clamped(np.c_[np.cos(th), np.sin(th), 0.2 * th]))
    u0 = np.linspace(*g.domain, 300)
    q = g(u0) + rng.normal(0.0, 0.01, (300, 3))
    u_start = np.clip(u0 + rng.normal(0.0, 0.02, 300), *g.domain)
    full = float(np.max(newton_distances(g, q, u_start, 5)))
    for enough in full * np.array([0.5, 0.99, 1.0, 1.01, 1.5, 3.0, 100.0]):
        early = float(np.max(newton_distances(g, q, u_start, 5, enough)))
        assert early >= full
        assert (early <= enough) == (full <= enough)


def test_screened_counts_decide_as_the_measured_ones():
    """Fitter.at(screen=True) gives each count the within/outside decision of the full
    measurement, and the same curve."""
    from wireframe_fair.fitting.fit import Fitter

    rng = np.random.default_rng(2)
    th = np.linspace(0.0, 4.0, 120)
    P = np.c_[np.cos(th), np.sin(th), 0.3 * th] + rng.normal(0.0, 0.002, (120, 3))
    g = NurbsData.from_bspline(BSplineCurve.clamped(P))
    f = Fitter(g, tolerance=0.01, degree=5)
    decisions = []
    for n in range(6, 20):
        a, b = f.at(n), f.at(n, screen=True)
        assert a.within_tolerance == b.within_tolerance, n
        assert np.array_equal(a.curve.control, b.curve.control)
        decisions.append(a.within_tolerance)
    assert any(decisions) and not all(decisions)


def test_curve_at_is_the_fit_of_at_and_of_fit_curve():
    """Fitter.curve_at(n) is the curve of at(n) and of fit_curve(..., n_control=n), after
    a search and other counts on the same Fitter, and raises as they do on a count that
    does not fit the breaks."""
    from wireframe_fair.fitting.fit import Fitter

    g = smooth_spline(60)
    f = Fitter(g, tolerance=0.05 * size(g), degree=3)
    f.search()
    for n in (12, 9, 17):
        c = f.curve_at(n)
        assert np.array_equal(c.control, f.at(n).curve.control)
        assert np.array_equal(c.knots, f.at(n).curve.knots)
        one = fit_curve(g, tolerance=0.05 * size(g), degree=3, n_control=n).curve
        assert np.array_equal(c.control, one.control)
    with pytest.raises(UsageError):
        f.curve_at(3)


def test_deciding_search_is_the_full_search():
    """Fitter.search(decide=True) returns the full search's fit and decision; its
    deviation is an upper bound of the full one within the tolerance, or the full one."""
    from wireframe_fair.fitting.fit import Fitter

    rng = np.random.default_rng(5)
    th = np.linspace(0.0, 4.0, 120)
    noisy = NurbsData.from_bspline(BSplineCurve.clamped(
        np.c_[np.cos(th), np.sin(th), 0.3 * th] + rng.normal(0.0, 0.002, (120, 3))))
    for g, rel in ((smooth_spline(60), 1e-3), (rational_circle(), 1e-5), (noisy, 1e-3), (noisy, 1e-5)):
        tol = rel * size(g)
        full = Fitter(g, tolerance=tol).search()
        fast = Fitter(g, tolerance=tol).search(decide=True)
        assert np.array_equal(full.curve.control, fast.curve.control)
        assert np.array_equal(full.curve.knots, fast.curve.knots)
        assert full.within_tolerance == fast.within_tolerance
        if full.within_tolerance:
            assert full.max_deviation <= fast.max_deviation <= tol
        else:
            assert fast.max_deviation == full.max_deviation


def test_pool_adds_samples_where_histogram_counts_are_short():
    """The pool's span counts (two searchsorted on its sorted samples) are np.histogram's:
    it adds ``per_span`` samples to exactly the spans histogram finds short, with knots
    between samples, on samples and at the ends; an unsorted pool counts by histogram."""
    from wireframe_fair.fitting.fit import Fitter

    th = np.linspace(0.0, 4.0, 60)
    g = NurbsData.from_bspline(BSplineCurve.clamped(np.c_[np.cos(th), np.sin(th), 0.3 * th]))
    f = Fitter(g, tolerance=0.01, degree=5)
    base = f.pool()
    rng = np.random.default_rng(3)
    for trial in range(20):
        inner = rng.choice(base.s[1:-1], 3) if trial % 2 else rng.uniform(0.0, 1.0, 3 + trial)
        knots = np.r_[np.zeros(6), np.sort(inner), np.ones(6)]
        for per_span in (6, 40, 400):
            short = np.count_nonzero(np.histogram(base.s, np.unique(knots))[0] < per_span)
            p = f.pool()
            p.ensure(knots, per_span)
            assert p.s.size == base.s.size + per_span * short
    counts = np.histogram(base.s, [0.0, 0.5, 1.0])[0]
    for per_span in (int(counts.min()), int(counts.max()) + 1):
        p = f.pool()
        p.s, p.X = p.s[::-1].copy(), p.X[::-1].copy()       # not sorted: histogram's counts
        p.ensure(np.r_[np.zeros(6), 0.5, np.ones(6)], per_span)
        assert p.s.size == base.s.size + per_span * np.count_nonzero(counts < per_span)


def test_fitter_at_another_tolerance_fits_as_a_new_one():
    """:meth:`.fit.Fitter.with_tolerance` gives the fits, searches and screened decisions
    of a new :class:`.fit.Fitter` at that tolerance, bit for bit: sharing the base samples
    where the input's breaks stay (a smooth input), made anew where the tolerance moves
    a break next to an end (a micro end span that one tolerance takes for the end; its
    kink then allows no count below the search's but the same errors)."""
    from wireframe_fair.fitting.fit import Fitter

    s = np.linspace(0.0, 1.0, 40)
    smooth = NurbsData.from_bspline(BSplineCurve.interpolate(
        np.stack([np.cos(3 * s), np.sin(3 * s), s * s], axis=1), degree=3))
    _, micro = _with_micro_end_span(1e-7)
    for g, (t1, t2), shared in ((smooth, (1e-3, 2e-4), True), (micro, (1e-3, 1e-6), False)):
        first = Fitter(g, tolerance=t1, degree=5, samples_per_span=8)
        first.search(screen=True)
        again, new = first.with_tolerance(t2), Fitter(g, tolerance=t2, degree=5, samples_per_span=8)
        assert (again._pool is first._pool) == shared
        def at(f, n):
            try:
                return f.at(n, screen=True)
            except UsageError as exc:   # a count the breaks do not allow: for both
                return exc.message

        pairs = [(again.search(screen=True), new.search(screen=True))]
        pairs += [(at(again, n), at(new, n)) for n in range(6, 40)]
        assert sum(not isinstance(a, str) for a, _ in pairs) > (3 if shared else 0)
        for a, b in pairs:
            if isinstance(a, str) or isinstance(b, str):
                assert a == b
                continue
            assert np.array_equal(a.curve.knots, b.curve.knots)
            assert np.array_equal(a.curve.control, b.curve.control)
            assert a.max_deviation == b.max_deviation and a.within_tolerance == b.within_tolerance


def test_a_fixed_point_between_dense_samples_is_on_its_curve():
    """A user fixed point that lies on a long curve between two of the dense samples is
    assigned to it even where the tolerance is below the samples' spacing (the exact
    distance decides, not the nearest sample's); one beyond the tolerance is refused
    with both distances named."""
    from wireframe_fair.pipeline.starting import FIX_SAMPLES, assign_fix_points

    P = np.array([[0, 0, 0], [300, 80, 0], [700, -80, 10], [1000, 0, 0.0]])
    g = NurbsData(3, np.r_[0, 0, 0, 0, 1, 1, 1, 1.0], P, None, (0.0, 1.0))
    wf = Wireframe([CurveRecord("long", 1, "bspline", g, None, None, None)])
    u = (FIX_SAMPLES // 2 + 0.5) / (FIX_SAMPLES - 1)   # halfway between two samples
    p = g(np.array([u]))[0]
    gap = float(np.min(np.linalg.norm(g.sample(FIX_SAMPLES) - p, axis=1)))
    tol = 0.01
    assert gap > 10 * tol            # the nearest sample alone would refuse it
    got = assign_fix_points(wf, [0], [p], tol)
    assert np.array_equal(got[0], [p])
    with pytest.raises(UsageError, match=r"fixed point \(500\.5.* is 1 from .* tolerance 0\.01"):
        assign_fix_points(wf, [0], [p + [0, 0, 1.0]], tol)
