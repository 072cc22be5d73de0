"""Fairness metrics against exact mathematics (circle, ellipse, helix) and invariants."""

from __future__ import annotations

import time

import numpy as np
import pytest
from scipy.integrate import quad

from wireframe_fair.curves import distance as D
from wireframe_fair.curves import evaluation
from wireframe_fair.curves.bspline import BSplineCurve
from wireframe_fair.curves.quadrature import span_breaks
from wireframe_fair.curves.nurbs import NurbsData
from wireframe_fair.quality import metrics as M


def ellipse(a, b, domain=None, z=0.0):
    """Exact rational quadratic ellipse x = a cos t, y = b sin t (4 quarter arcs, u in [0, 4];
    u = 0, 1, 2, 3 are t = 0, pi/2, pi, 3 pi/2: the curvature extrema)."""
    w = np.sqrt(0.5)
    P = np.array([[a, 0], [a, b], [0, b], [-a, b], [-a, 0], [-a, -b], [0, -b], [a, -b], [a, 0]], float)
    P = np.c_[P, np.full(9, z)]
    W = np.array([1, w, 1, w, 1, w, 1, w, 1])
    t = np.array([0, 0, 0, 1, 1, 2, 2, 3, 3, 4, 4, 4], float)
    return NurbsData(2, t, P, W, domain)


def exact_ellipse(a, b):
    D = lambda t: a**2 * np.sin(t) ** 2 + b**2 * np.cos(t) ** 2  # |x'(t)|^2
    k = lambda t: a * b / D(t) ** 1.5
    dk_ds = lambda t: -1.5 * a * b * D(t) ** -2.5 * 2 * (a**2 - b**2) * np.sin(t) * np.cos(t) / np.sqrt(D(t))
    return D, k, dk_ds


def integral(f):
    return quad(f, 0.0, 2 * np.pi, epsabs=0.0, epsrel=1e-13, limit=400)[0]


def helix(a, b, turns=2.0, n=801, degree=5):
    T = np.linspace(0.0, 2 * np.pi * turns, n)
    return BSplineCurve.interpolate(np.c_[a * np.cos(T), a * np.sin(T), b * T], degree=degree)


def random_curve(n=100, seed=0, noise=0.3):
    """A wandering clamped cubic: a spiral's control points plus seeded noise."""
    rng = np.random.default_rng(seed)
    th = np.linspace(0, 1.5 * np.pi, n)
    P = np.c_[5 * np.cos(th), 5 * np.sin(th), th] + rng.normal(scale=noise, size=(n, 3))
    return BSplineCurve.clamped(P)


# --------------------------------------------------------------------------- circle


@pytest.mark.parametrize("r", [0.25, 1.0, 40.0])
def test_circle_energy_variation_extrema(r):
    c = ellipse(r, r)
    m = M.curve_metrics(c)
    assert m.length == pytest.approx(2 * np.pi * r, rel=1e-12)
    assert m.bending_energy == pytest.approx(2 * np.pi / r, rel=1e-12)
    assert m.curvature_variation < 1e-20 / r**3
    assert m.curvature_extrema == 0
    assert np.allclose(evaluation.curvature(c, np.linspace(0, 4, 50)), 1 / r, rtol=1e-13)


def test_straight_line_has_zero_everything():
    line = NurbsData(1, [0, 0, 1, 1], [[0, 0, 0], [1, 2, 3]])
    m = M.curve_metrics(line)
    assert m.length == pytest.approx(np.sqrt(14), rel=1e-14)
    assert (m.bending_energy, m.curvature_variation, m.curvature_extrema) == (0.0, 0.0, 0)


# --------------------------------------------------------------------------- ellipse


@pytest.mark.parametrize("a,b", [(3.0, 1.0), (2.0, 1.5), (1.0, 5.0)])
def test_ellipse_integrals_match_quad_of_exact_formula(a, b):
    D, k, dk_ds = exact_ellipse(a, b)
    m = M.curve_metrics(ellipse(a, b))
    assert m.length == pytest.approx(integral(lambda t: np.sqrt(D(t))), rel=1e-10)
    assert m.bending_energy == pytest.approx(integral(lambda t: k(t) ** 2 * np.sqrt(D(t))), rel=1e-10)
    assert m.curvature_variation == pytest.approx(integral(lambda t: dk_ds(t) ** 2 * np.sqrt(D(t))),
                                                  rel=1e-10)
    assert m.curvature_extrema == 4


@pytest.mark.parametrize("domain,count", [((0.2, 1.8), 1), ((0.2, 2.5), 2), ((0.5, 0.9), 0),
                                          ((0.5, 3.5), 3), ((0.0, 3.9), 3), ((1.0, 3.0), 1)])
def test_open_ellipse_arc_counts_interior_extrema_only(domain, count):
    assert M.curvature_extrema(ellipse(3.0, 1.0, domain)) == count


def test_closed_ellipse_counted_cyclically_from_any_start():
    # a closed periodic B-spline ellipse (quintic interpolation: curvature ripples small
    # enough not to add extrema near the flat minima) has 4, wherever it starts
    for phase in (0.0, 0.3, np.pi / 4):
        T = phase + np.linspace(0, 2 * np.pi, 200, endpoint=False)
        c = BSplineCurve.interpolate(np.c_[3 * np.cos(T), np.sin(T), 0 * T], closed=True, degree=5)
        assert M.curvature_extrema(c) == 4


# --------------------------------------------------------------------------- helix


def test_helix_curvature_is_a_over_a2_plus_b2():
    a, b = 2.0, 0.5
    c = helix(a, b)
    kappa = a / (a * a + b * b)
    L = 2 * 2 * np.pi * np.hypot(a, b)
    s, k = M.curvature_profile(c, 300)
    assert np.max(np.abs(k / kappa - 1)) < 1e-6
    assert s[-1] == pytest.approx(L, rel=1e-9)
    m = M.curve_metrics(c)
    assert m.bending_energy == pytest.approx(kappa**2 * L, rel=1e-6)
    assert m.curvature_extrema == 0
    assert m.curvature_variation < 1e-9 * kappa**2 / L  # tiny compared with (k / L)^2 L


def test_helix_curvature_error_converges_with_interpolation_density():
    a, b = 1.0, 0.3
    kappa = a / (a * a + b * b)
    ns = np.array([101, 201, 401])
    err = [np.max(np.abs(M.curvature_profile(helix(a, b, n=n, degree=3), 200)[1] - kappa)) for n in ns]
    slope = np.polyfit(np.log(1.0 / ns), np.log(err), 1)[0]
    assert slope > 1.7  # second derivatives of cubic interpolation converge as h^2


# --------------------------------------------------------------------------- convergence


def test_curvature_variation_converges_with_quadrature_density():
    D, _, dk_ds = exact_ellipse(3.0, 1.0)
    ref = integral(lambda t: dk_ds(t) ** 2 * np.sqrt(D(t)))
    c = ellipse(3.0, 1.0)
    subs = np.array([4, 8, 16, 32])
    err = [abs(M.curvature_variation(c, n_gauss=2, subdivide=s) - ref) / ref for s in subs]
    slope = np.polyfit(np.log(1.0 / subs), np.log(err), 1)[0]
    assert slope > 3.5  # 2-point Gauss-Legendre: at least 4th order (measured 5.4 here)
    spiral = random_curve(30, seed=3, noise=0.0)
    ref = M.curvature_variation(spiral, n_gauss=12, subdivide=64)
    assert abs(M.curvature_variation(spiral) - ref) / ref < 1e-9  # the adaptive default is converged


def test_adaptive_quadrature_resolves_a_near_inflection():
    # noisy control points: k nearly vanishes somewhere and dk/ds turns sharply; a fixed
    # 8-point rule per span is off by ~1e-4 there, the adaptive rule is not
    c = random_curve(30, seed=3)
    ref = M.curvature_variation(c, n_gauss=12, subdivide=256)
    assert abs(M.curvature_variation(c, n_gauss=8, subdivide=1) - ref) / ref > 1e-3
    assert abs(M.curvature_variation(c) - ref) / ref < 1e-9


def test_nurbs_and_bspline_paths_agree_and_third_derivative_is_exact():
    c = random_curve(40, seed=1)
    n = NurbsData.from_bspline(c)
    assert M.curve_metrics(n).curvature_variation == pytest.approx(M.curve_metrics(c).curvature_variation,
                                                                   rel=1e-12)
    # rational: third derivative against central differences of the exact second derivative
    e = ellipse(3.0, 1.0)
    u, h = np.array([0.3, 1.4, 2.7, 3.6]), 1e-5
    fd = (e(u + h, 2) - e(u - h, 2)) / (2 * h)
    assert np.allclose(evaluation.derivatives3(e, u)[3], fd, rtol=1e-7, atol=1e-7)
    assert np.allclose(evaluation.derivatives3(e, u)[:3], e.derivatives(u, 2), rtol=1e-13, atol=1e-13)


# --------------------------------------------------------------------------- extrema


def test_noisy_curve_has_many_extrema_its_least_squares_smoothing_few():
    rng = np.random.default_rng(7)
    T = np.linspace(0, np.pi, 300)
    pts = np.c_[np.cos(T) * 3, np.sin(T), 0.2 * T] + rng.normal(scale=0.01, size=(300, 3))
    noisy = BSplineCurve.interpolate(pts)
    smooth = BSplineCurve.least_squares(pts, n_control=8)
    n_noisy, n_smooth = M.curvature_extrema(noisy), M.curvature_extrema(smooth)
    assert n_noisy > 100
    assert n_smooth <= 5
    assert M.curvature_variation(noisy) > 1e4 * M.curvature_variation(smooth)


def test_count_extrema_prominence_and_cyclic():
    x = np.linspace(0, 2 * np.pi, 401)
    assert M.count_extrema(np.sin(3 * x), 1e-6) == 6  # ends are not extrema
    assert M.count_extrema(np.sin(3 * x)[:-1], 1e-6, cyclic=True) == 6
    ripple = 1.0 + 1e-9 * np.sin(50 * x)
    assert M.count_extrema(ripple, 1e-6) == 0
    assert M.count_extrema(ripple, 1e-12) == 100
    assert M.count_extrema(np.ones(10), 0.0) == 0


# --------------------------------------------------------------------------- profiles


def test_curvature_profile_is_uniform_in_arc_length():
    c = random_curve(20, seed=5)
    s, k = M.curvature_profile(c, 101)
    assert s[0] == 0.0 and s[-1] == pytest.approx(M.length(c), rel=1e-10)
    assert np.max(np.abs(np.diff(s) / (s[-1] / 100) - 1)) < 1e-6
    assert np.all(k >= 0)


def test_signed_curvature_of_plane_s_curve_changes_sign():
    x = np.linspace(-2, 2, 60)
    s_curve = BSplineCurve.interpolate(np.c_[x, np.tanh(2 * x), np.zeros_like(x)])
    s, k = M.curvature_profile(s_curve, 200, signed=True)
    assert k[:80].max() > 0.1 and k[120:].min() < -0.1 or k[:80].min() < -0.1 and k[120:].max() > 0.1
    with pytest.raises(ValueError, match="plane curve"):
        M.curvature_profile(helix(1.0, 0.3, n=101), 50, signed=True)


# --------------------------------------------------------------------------- deviation, angles


def test_max_deviation_of_concentric_and_shifted_curves():
    assert D.max_deviation(ellipse(2.1, 2.1), ellipse(2.0, 2.0)) == pytest.approx(0.1, rel=1e-10)
    assert D.max_deviation(ellipse(2.0, 2.0, z=0.03), ellipse(2.0, 2.0)) == pytest.approx(0.03, rel=1e-10)
    c = random_curve(100, seed=2)
    moved = c.with_control(c.control + [0.0, 0.0, 0.01])
    # the shifted copy is no farther than the shift, and as far where the tangent is horizontal
    d = D.max_deviation(moved, c)
    assert 0.0099 < d <= 0.01 * (1 + 1e-9)
    assert D.max_deviation(c, c) < 1e-12


def test_max_deviation_projects_onto_the_ends_of_open_curves():
    short = NurbsData(1, [0, 0, 1, 1], [[0, 0, 0], [1, 0, 0]])
    longer = NurbsData(1, [0, 0, 1, 1], [[-1, 0, 0], [3, 0, 0]])
    assert D.max_deviation(longer, short) == pytest.approx(2.0, rel=1e-12)
    assert D.max_deviation(short, longer) < 1e-14


@pytest.mark.parametrize("theta", [1e-12, 1e-9, 1e-3, 1.0, np.pi / 2, np.pi - 1e-9])
def test_tangent_angle_is_accurate_at_all_angles(theta):
    from wireframe_fair.model.graph import pair_angle_deg

    a = np.array([2.0, 0, 0])
    b = np.array([np.cos(theta), np.sin(theta), 0.0]) * 0.5
    assert M.tangent_angle_deg(a, b) == pytest.approx(np.degrees(theta), rel=1e-9)
    # in any orientation, and as the angle of two outgoing directions at a vertex
    Q = np.linalg.qr(np.random.default_rng(3).normal(size=(3, 3)))[0]
    assert M.tangent_angle_deg(Q @ a, Q @ b) == pytest.approx(np.degrees(theta), rel=1e-6)
    assert pair_angle_deg(-(Q @ a), Q @ b) == pytest.approx(np.degrees(theta), rel=1e-6)
    assert np.isnan(pair_angle_deg([np.nan, 0, 0], b))


def test_bad_inputs_raise_with_messages():
    with pytest.raises(ValueError, match="non-zero"):
        M.tangent_angle_deg([0, 0, 0], [1, 0, 0])
    with pytest.raises(ValueError, match="non-zero"):
        M.tangent_angle_deg([np.nan, 0, 0], [1, 0, 0])
    with pytest.raises(TypeError, match="ndarray"):
        M.length(np.zeros((3, 3)))
    with pytest.raises(ValueError, match="m >= 2"):
        M.curvature_profile(ellipse(1, 1), 1)


def test_metrics_of_a_100_pole_curve_take_milliseconds():
    c = random_curve(100, seed=4)
    other = c.with_control(c.control * 1.001)
    M.curve_metrics(c)
    times = []
    for _ in range(5):  # CPU time: the suite runs in parallel on a shared machine
        t0 = time.process_time()
        M.curve_metrics(c)
        D.max_deviation(other, c)
        times.append(time.process_time() - t0)
    assert min(times) < 0.15  # measured ~15 ms CPU


# --------------------------------------------------------------------------- real STEP curves


def _occt_bspline_edges(path, limit):
    """B-spline edges of a real STEP file, read with OCCT directly: ``(Geom_BSplineCurve,
    NurbsData)`` pairs, both over the whole curve (no trimming involved)."""
    from OCP.GeomAbs import GeomAbs_BSplineCurve
    from OCP.BRepAdaptor import BRepAdaptor_Curve
    from OCP.IFSelect import IFSelect_RetDone
    from OCP.STEPControl import STEPControl_Reader
    from OCP.TopAbs import TopAbs_EDGE
    from OCP.TopExp import TopExp_Explorer
    from OCP.TopoDS import TopoDS

    reader = STEPControl_Reader()
    assert reader.ReadFile(str(path)) == IFSelect_RetDone
    reader.TransferRoots()
    shape = reader.OneShape()
    out, seen = [], set()
    exp = TopExp_Explorer(shape, TopAbs_EDGE)
    while exp.More() and len(out) < limit:
        edge = TopoDS.Edge_s(exp.Current())
        exp.Next()
        if BRepAdaptor_Curve(edge).GetType() != GeomAbs_BSplineCurve:
            continue
        bs = BRepAdaptor_Curve(edge).BSpline()
        key = (bs.Degree(), bs.NbPoles(), round(bs.Pole(1).X(), 9), round(bs.Pole(1).Y(), 9))
        if bs.IsPeriodic() or bs.Degree() < 2 or key in seen:  # faces share their edges
            continue
        seen.add(key)
        knots = np.repeat([bs.Knot(i) for i in range(1, bs.NbKnots() + 1)],
                          [bs.Multiplicity(i) for i in range(1, bs.NbKnots() + 1)])
        poles = [[bs.Pole(i).X(), bs.Pole(i).Y(), bs.Pole(i).Z()] for i in range(1, bs.NbPoles() + 1)]
        w = [bs.Weight(i) for i in range(1, bs.NbPoles() + 1)] if bs.IsRational() else None
        out.append((bs, NurbsData(bs.Degree(), knots, poles, w)))
    return out


@pytest.mark.corpus
def test_length_and_curvature_agree_with_occt_on_real_step_curves():
    from conftest import corpus_dir
    from OCP.GCPnts import GCPnts_AbscissaPoint
    from OCP.GeomAdaptor import GeomAdaptor_Curve
    from OCP.GeomLProp import GeomLProp_CLProps

    path = corpus_dir() / "occt" / "trj4_s1-tu-214.stp"  # CAx-IF s1 shell, rational, <= 148 poles
    edges = _occt_bspline_edges(path, limit=60)
    assert len(edges) >= 30
    rational = 0
    for bs, nd in edges:
        rational += nd.is_rational
        L = GCPnts_AbscissaPoint.Length_s(GeomAdaptor_Curve(bs), 1e-12)
        m = M.curve_metrics(nd)
        assert m.length == pytest.approx(L, rel=1e-8), f"{nd.n_poles} poles, degree {nd.degree}"
        assert np.isfinite(m.bending_energy) and np.isfinite(m.curvature_variation)
        assert m.curvature_extrema >= 0
        u = np.linspace(*nd.domain, 7)[1:-1]
        props = GeomLProp_CLProps(bs, 2, 1e-12)
        occ = []
        for x in u:
            props.SetParameter(float(x))
            occ.append(props.Curvature())
        k = evaluation.curvature(nd, u)
        assert np.allclose(k, occ, rtol=1e-8, atol=1e-10 / L)
        assert D.max_deviation(nd, nd) < 1e-9 * L
    assert rational > 0


def test_singular_end_parametrisation_is_tolerated():
    # a double end pole makes x'(0) = 0: k is undefined there, the integrals are not
    P = np.array([[0, 0, 0], [0, 0, 0], [1, 1, 0], [2, 0, 0], [3, 1, 0], [4, 0, 0.5]], float)
    c = BSplineCurve.clamped(P)
    assert np.isnan(evaluation.curvature(c, [0.0]))[0]
    with np.errstate(all="raise"):
        m = M.curve_metrics(c)
        s, k = M.curvature_profile(c, 50)
    assert all(np.isfinite([m.length, m.bending_energy, m.curvature_variation]))
    assert m.length == pytest.approx(M.length(NurbsData.from_bspline(c)), rel=1e-12)
    regular = BSplineCurve.clamped(P[1:])
    assert 0 < m.curvature_extrema < 20 and M.curvature_extrema(regular) < 20
    assert np.isnan(k[0]) and np.all(np.isfinite(k[1:]))


@pytest.mark.corpus
def test_micro_spans_of_real_cad_curves_cost_milliseconds():
    """CAx-IF rotor assembly: degree-11 rational B-splines with a first span 1.6e-7 long
    where derivatives are round-off noise. Adaptive refinement can never converge there;
    the work budget must stop it (before the budget, one curve took 73 s)."""
    from conftest import corpus_dir

    edges = _occt_bspline_edges(corpus_dir() / "occt" / "trj4_pm2-ec-214.stp", limit=5000)
    micro = [nd for _, nd in edges if np.min(np.diff(span_breaks(nd.knots, nd.domain))) < 1e-6 * np.ptp(nd.domain)]
    assert len(micro) >= 4
    for nd in micro[:6]:
        t0 = time.process_time()
        m = M.curve_metrics(nd)
        assert time.process_time() - t0 < 1.0  # measured <= 0.08 s
        assert np.isfinite([m.length, m.bending_energy, m.curvature_variation]).all()
        assert m.length == pytest.approx(nd.length(), rel=1e-9)


def test_less_fair_ignores_round_off_of_a_straight_line_but_not_a_bend():
    """A straight line's curvature variation is 0 in and round-off (1e-28) out: not less
    fair; a real bend, or one more curvature extremum, is."""
    from wireframe_fair.quality.metrics import CurveMetrics, less_fair

    line = CurveMetrics(10.0, 0.0, 0.0, 0)
    assert not less_fair(CurveMetrics(10.0, 1e-30, 1e-28, 0), line)
    assert less_fair(CurveMetrics(10.0, 1e-6, 1e-9, 0), line)
    curve = CurveMetrics(10.0, 0.5, 2e-3, 3)
    assert not less_fair(CurveMetrics(10.0, 0.4, 2e-3 * (1 + 1e-10), 3), curve)
    assert less_fair(CurveMetrics(10.0, 0.4, 2e-3 * (1 + 1e-8), 3), curve)
    assert less_fair(CurveMetrics(10.0, 0.4, 1e-3, 4), curve)


@pytest.mark.parametrize("offset, size", [(0.0, 1.0), (60.0, 1e-2), (1e3, 1e-3)])
def test_end_curvature_round_off_bounds_the_change_from_pole_round_off(offset, size):
    """``end_curvature_round_off`` bounds the end curvature's change when every pole
    coordinate moves by ``POLE_PRECISION`` of the largest (first order: a relative
    change of 1e-3 of that size), and is not loose (the worst of 400 random moves
    reaches a tenth of it); it grows as a short curve moves away from the origin."""
    rng = np.random.default_rng(7)
    base = np.array([[0, 0, 0], [1, 0, 0], [2, 0.4, 0.1], [3, 1.2, 0.3], [3.5, 2.0, 0.2],
                     [3.8, 3.0, 0.0]], float)
    P = offset + size * base
    curve = NurbsData(5, np.r_[[0.0] * 6, [1.0] * 6], P, None)
    floor = M.end_curvature_round_off(curve)
    k0 = np.linalg.norm(evaluation.end_curvature_vectors(curve), axis=1)
    d = 1e-3 * float(np.abs(P).max())
    worst = np.zeros(2)
    for _ in range(400):
        moved = NurbsData(5, curve.knots, P + d * rng.choice([-1.0, 1.0], P.shape), None)
        worst = np.maximum(worst, np.abs(np.linalg.norm(evaluation.end_curvature_vectors(moved), axis=1) - k0))
    scaled = floor * 1e-3 / M.POLE_PRECISION
    assert np.all(worst <= scaled * 1.05) and np.all(worst >= 0.1 * scaled)
    if offset:
        ref = M.end_curvature_round_off(NurbsData(5, curve.knots, size * base, None))
        assert np.all(floor > ref)


@pytest.mark.parametrize("curve", [random_curve(60, seed=3), NurbsData.from_bspline(random_curve(40, seed=4)),
                                   ellipse(2.0, 1.0)])
def test_fixed_rule_length_is_the_sum_of_weighted_speeds_of_the_full_local_pass(curve):
    """``length(subdivide=s)`` (first derivatives only) is, bit for bit, the length sum of
    the pass that also computes curvature and dk/ds (what it computed before)."""
    for n_gauss, sub in ((None, 1), (8, 3)):
        u, w = M.quadrature(curve, M.N_GAUSS if n_gauss is None else n_gauss, sub)
        speed = np.linalg.norm(evaluation.derivatives3(curve, u)[1], axis=1)
        assert M.length(curve, n_gauss, sub) == float(np.sum(w * speed))
        assert M.length(curve, n_gauss, sub) == pytest.approx(M.length(curve), rel=1e-3)


@pytest.mark.parametrize("curve", [random_curve(60, seed=5), ellipse(3.0, 1.0)])
def test_points_and_curvature_are_the_curve_and_its_curvature(curve):
    u = M.extrema_params(curve)
    x, k = evaluation.points_and_curvature(curve, u)
    assert np.array_equal(x, curve(u))
    assert np.array_equal(k, evaluation.curvature(curve, u), equal_nan=True)
