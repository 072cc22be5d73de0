"""fairness_bound.py: the fairest planar curve with given ends, length and end
directions, against exact curves (circle, ellipse) and its discretisation order."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import quad

from wireframe_fair.curves.nurbs import NurbsData
from wireframe_fair.quality.fairness_bound import fairest_planar, planar_frame

W = np.sqrt(0.5)


def quarter_ellipse(a, b):
    """Exact rational quadratic x = a cos t, y = b sin t, t in [0, pi/2], in z = 0.5."""
    P = np.array([[a, 0, .5], [a, b, .5], [0, b, .5]])
    return NurbsData(2, np.array([0, 0, 0, 1, 1, 1.]), P, np.array([1, W, 1]))


def exact_curvature_variation(a, b):
    """int (dk/ds)^2 ds of the quarter ellipse, by quadrature in t."""
    D = lambda t: a**2 * np.sin(t) ** 2 + b**2 * np.cos(t) ** 2
    dk_ds = lambda t: -3.0 * a * b * (a**2 - b**2) * np.sin(t) * np.cos(t) / D(t) ** 3
    return quad(lambda t: dk_ds(t) ** 2 * np.sqrt(D(t)), 0, np.pi / 2, epsabs=0, epsrel=1e-13)[0]


def rotated(d, deg, axis=(0.0, 0.0, 1.0)):
    th, k = np.radians(deg), np.asarray(axis, float)
    return d * np.cos(th) + np.cross(k, d) * np.sin(th) + k * np.dot(k, d) * (1 - np.cos(th))


def test_a_circular_arc_is_the_fairest_curve_with_its_own_ends_and_directions():
    arc = quarter_ellipse(2.0, 2.0)
    d = arc.end_directions
    bound, own = fairest_planar(arc, d[0], d[1])
    # (dk/ds)^2 of radius 2 scales as 1 / 2^3: both zero to round-off
    assert 0 <= bound < 1e-12 and 0 <= own < 1e-12


def test_the_input_costs_its_own_curvature_variation_to_second_order():
    a, b = 3.0, 1.0
    g, exact = quarter_ellipse(a, b), exact_curvature_variation(a, b)
    d = g.end_directions
    errs = [abs(fairest_planar(g, d[0], d[1], m=m)[1] - exact) / exact for m in (128, 256)]
    assert errs[1] < 2e-3, errs
    assert errs[0] / errs[1] > 3.0, errs  # second order: 4x per halving
    bound, own = fairest_planar(g, d[0], d[1])
    assert 0 < bound < own  # an ellipse is not the fairest curve with its ends and directions


def test_turning_an_end_costs_quadratically_and_only_in_the_plane():
    arc = quarter_ellipse(2.0, 2.0)
    d = arc.end_directions
    cost = [fairest_planar(arc, rotated(d[0], deg), d[1])[0] for deg in (0.25, 0.5, 1.0)]
    assert cost[0] > 1e-9
    assert cost[1] / cost[0] == pytest.approx(4.0, rel=0.02)
    assert cost[2] / cost[1] == pytest.approx(4.0, rel=0.02)
    # a direction turned out of the plane is measured by its component in the plane only
    out_of_plane = rotated(d[0], 1.0, axis=np.cross(d[0], (0.0, 0.0, 1.0)))
    assert fairest_planar(arc, out_of_plane, d[1])[0] < 1e-6 * cost[2]


def test_moving_an_end_costs_quadratically_and_the_own_ends_cost_nothing():
    """Closing a gap at a join moves an end: with the length and the end directions held,
    an arc can no longer stay an arc, and a bound over the input's own end points would
    not see it."""
    arc = quarter_ellipse(2.0, 2.0)
    d, P = arc.end_directions, arc.end_points()
    assert fairest_planar(arc, d[0], d[1], ends=P)[0] < 1e-12
    along = (P[1] - P[0]) / np.linalg.norm(P[1] - P[0])
    cost = [fairest_planar(arc, d[0], d[1], ends=P + np.array([[0, 0, 0], delta * along]))[0]
            for delta in (1e-4, 2e-4, 4e-4)]
    assert cost[0] > 1e-9
    assert cost[1] / cost[0] == pytest.approx(4.0, rel=0.02)
    assert cost[2] / cost[1] == pytest.approx(4.0, rel=0.02)
    # a move out of the plane is dropped, as a direction's is
    up = P + np.array([[0, 0, 0], [0, 0, 4e-4]])
    assert fairest_planar(arc, d[0], d[1], ends=up)[0] < 1e-6 * cost[2]


def test_a_curve_out_of_its_plane_has_no_frame():
    t = np.linspace(0, 3 * np.pi, 60)
    from wireframe_fair.curves.bspline import BSplineCurve
    helix = NurbsData.from_bspline(BSplineCurve.interpolate(np.c_[np.cos(t), np.sin(t), 0.2 * t]))
    assert planar_frame(helix) is None
    assert fairest_planar(helix, *helix.end_directions) is None
    assert planar_frame(quarter_ellipse(3.0, 1.0)) is not None


def _bezier_with_directions(p0, d0, p1, d1, leg):
    P = np.array([p0, p0 + leg * d0, p1 - leg * d1, p1], float)
    return NurbsData(3, np.r_[[0.0] * 4, [1.0] * 4], P, None, (0.0, 1.0))


def test_why_a_curve_is_less_fair():
    from wireframe_fair.quality.fairness_bound import why_less_fair
    from wireframe_fair.quality.metrics import curve_metrics

    arc = quarter_ellipse(2.0, 2.0)
    (p0, p1), d = arc.end_points(), arc.end_directions
    mi = curve_metrics(arc)
    turned = _bezier_with_directions(p0, rotated(d[0], 2.0), p1, d[1], 1.1)
    assert why_less_fair(arc, turned, mi, curve_metrics(turned)) == "forced in the plane"
    tilted = _bezier_with_directions(p0, rotated(d[0], 2.0, axis=np.cross(d[0], (0, 0, 1.0))), p1, d[1], 1.1)
    assert why_less_fair(arc, tilted, mi, curve_metrics(tilted)) == "joins leave the plane"
    # the ellipse's own ends, directions and length: a fairer planar curve exists
    ell = quarter_ellipse(3.0, 1.0)
    me = curve_metrics(ell)
    worse = me.__class__(me.length, me.bending_energy, 10 * me.curvature_variation, me.curvature_extrema)
    assert why_less_fair(ell, ell, me, worse) == "not forced"
    assert why_less_fair(arc, arc, mi, mi) == "extrema only"
    t = np.linspace(0, 3 * np.pi, 60)
    from wireframe_fair.curves.bspline import BSplineCurve
    helix = NurbsData.from_bspline(BSplineCurve.interpolate(np.c_[np.cos(t), np.sin(t), 0.2 * t]))
    mh = curve_metrics(helix)
    worse = mh.__class__(mh.length, mh.bending_energy, 10 * mh.curvature_variation, mh.curvature_extrema)
    assert why_less_fair(helix, helix, mh, worse) == "not planar"


def test_planarity_is_judged_against_the_tolerance_and_the_ratio_is_to_the_bound():
    """An arc 1e-5 of its length out of its plane, with a turned end: not planar to
    round-off, but planar against a tolerance 1000x that (``plane_tol``); then it gets a
    bound, and its ratio to it is at least 1 (the bound is a lower bound) and equals
    its own curvature variation over the bound."""
    from wireframe_fair.quality.fairness_bound import assess
    from wireframe_fair.quality.metrics import curve_metrics

    arc = quarter_ellipse(2.0, 2.0)
    P = arc.poles.copy()
    P[1, 2] += 3e-5  # the middle pole out of the plane: the arc bows by ~1e-5 x its length
    bowed = NurbsData(2, arc.knots, P, arc.weights)
    (p0, p1), d = bowed.end_points(), bowed.end_directions
    turned = _bezier_with_directions(p0, rotated(d[0], 2.0), p1, d[1], 1.1)
    mi, mo = curve_metrics(bowed), curve_metrics(turned)
    assert assess(bowed, turned, mi, mo).reason in ("not planar", "joins leave the plane")
    v = assess(bowed, turned, mi, mo, plane_tol=1e-3)
    assert v.reason == "forced in the plane"
    bound = mo.curvature_variation / v.ratio
    assert v.ratio >= 1.0 and bound > 0
    planar = assess(arc, turned, curve_metrics(arc), mo, plane_tol=1e-3)
    assert planar.ratio == pytest.approx(v.ratio, rel=1e-2)  # the same bound, 1e-5 off plane


def _two_arcs(r1, r2):
    """A quarter circle of radius ``r1`` followed, G1, by one of radius ``r2``: a rational
    quadratic with a C1 knot at 0.5, in z = 0."""
    P = np.array([[r1, 0, 0], [r1, r1, 0], [0, r1, 0], [-r2, r1, 0], [-r2, r1 - r2, 0.0]])
    return NurbsData(2, np.r_[0, 0, 0, 0.5, 0.5, 1, 1, 1.0], P, np.array([1, W, 1, W, 1.0]))


def test_at_a_knot_the_bound_keeps_the_inputs_own_curvature_jump():
    """The curvature may jump at the output's C1 knots only as the input's does. Free to
    jump, two arcs of other radii would meet a turned end at no cost; held to the input's
    jump, the bound is the curvature-continuous one where the input has none, and two
    arcs of different radii with their own ends still cost nothing."""
    arc = _two_arcs(2.0, 2.0)
    br = (0.5,)  # the knot, as a fraction of the arc length
    d = arc.end_directions
    held = fairest_planar(arc, rotated(d[0], 1.0), d[1], breaks=br)[0]
    smooth = fairest_planar(arc, rotated(d[0], 1.0), d[1])[0]
    assert held > 1e-6 and held == pytest.approx(smooth, rel=0.05)
    two = _two_arcs(2.0, 1.0)
    d2 = two.end_directions
    assert fairest_planar(two, d2[0], d2[1], breaks=(2.0 / 3.0,))[0] < 1e-12


def test_held_end_curvatures_an_arc_costs_nothing_and_a_change_costs_quadratically():
    """With its own ends, directions and end curvatures an arc is still the fairest
    curve (zero); a change of one end curvature by ``dk`` costs ``dk^2`` to leading order
    (4x per doubling), and the input is feasible with its own curvatures."""
    from wireframe_fair.quality.fairness_bound import signed_end_curvatures

    arc = quarter_ellipse(2.0, 2.0)
    d, frame = arc.end_directions, planar_frame(quarter_ellipse(2.0, 2.0))
    k = signed_end_curvatures(arc, frame)
    assert np.allclose(np.abs(k), 0.5, rtol=1e-12)
    assert fairest_planar(arc, d[0], d[1], curvatures=k)[0] < 1e-12
    cost = [fairest_planar(arc, d[0], d[1], curvatures=(k[0] + dk, k[1]))[0] for dk in (0.01, 0.02, 0.04)]
    assert cost[0] > 1e-8
    assert cost[1] / cost[0] == pytest.approx(4.0, rel=0.03)
    assert cost[2] / cost[1] == pytest.approx(4.0, rel=0.03)


def test_held_end_curvatures_bound_between_the_g1_bound_and_the_input():
    """An ellipse with its own ends, directions and end curvatures (G2 to itself): the
    bound with the curvatures held is above the one with them free (more constraints)
    and not above the input's own cost (the input meets them)."""
    from wireframe_fair.quality.fairness_bound import signed_end_curvatures

    g = quarter_ellipse(3.0, 1.0)
    d, frame = g.end_directions, planar_frame(g)
    free, own = fairest_planar(g, d[0], d[1])
    held, own2 = fairest_planar(g, d[0], d[1], curvatures=signed_end_curvatures(g, frame))
    one, _ = fairest_planar(g, d[0], d[1], curvatures=(signed_end_curvatures(g, frame)[0], None))
    assert own2 == own
    assert free < one < held <= own * (1 + 1e-9), (free, one, held, own)
