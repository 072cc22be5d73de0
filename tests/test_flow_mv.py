"""The minimal-variation flow ``mv`` (docs/theory.md, "The minimal-variation flow"): its
energy and exact gradient, the stationary circle, monotone energy, held ends, orders in
time and space, and its steady state against the fairest planar curve."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp

import wireframe_fair as wf
from wireframe_fair.errors import UsageError
from wireframe_fair.flows import forms
from wireframe_fair.flows.assembly import quad_data, quad_from_basis
from wireframe_fair.flows.stepping import Constraints, euler_step, steps, time_scale
from wireframe_fair.quality import metrics as M
from wireframe_fair.quality.fairness_bound import fairest_planar


def energy(c):
    return forms.variation_gradient(quad_data(c))[0]


def wave(n=9, degree=5):
    """A planar open curve whose curvature varies: the interpolant of a spiral arc."""
    th = np.linspace(0, 0.8 * np.pi, n)
    return wf.BSplineCurve.interpolate(np.c_[np.cos(th) * (1 + 0.3 * th), np.sin(th) * (1 - 0.2 * th), 0 * th],
                                       degree=degree)


def test_the_energy_is_the_curvature_variation_on_plane_curves_and_k2_tau2_on_a_helix():
    th = np.linspace(0, 2.5, 12)
    c = wf.BSplineCurve.interpolate(np.c_[np.cos(th) * (1 + 0.2 * th), np.sin(th), 0 * th], degree=5)
    assert energy(c) == pytest.approx(M.curvature_variation(c), rel=1e-6)
    t = np.linspace(0, 4 * np.pi, 60)
    helix = wf.BSplineCurve.interpolate(np.c_[np.cos(t), np.sin(t), 0.2 * t], degree=5)
    k, tau, L = 1 / 1.04, 0.2 / 1.04, 4 * np.pi * np.sqrt(1.04)
    assert M.curvature_variation(helix) < 1e-4 * k * k * tau * tau * L   # dk/ds = 0 ...
    assert energy(helix) == pytest.approx(k * k * tau * tau * L, rel=1e-3)  # ... torsion counts


def test_the_gradient_is_the_exact_derivative_of_the_discrete_energy():
    rng = np.random.default_rng(7)
    c = wf.BSplineCurve.interpolate(np.c_[np.linspace(0, 3, 9), rng.normal(size=(9, 2))], degree=5)
    q = quad_data(c)
    _, g = forms.variation_gradient(q)
    h, fd = 1e-6, np.zeros_like(g)
    for i in range(c.n_control):
        for k in range(3):
            P1, P2 = c.control.copy(), c.control.copy()
            P1[i, k] += h
            P2[i, k] -= h
            fd[i, k] = (forms.variation_gradient(quad_from_basis(q.basis, P1))[0]
                        - forms.variation_gradient(quad_from_basis(q.basis, P2))[0]) / (2 * h)
    assert np.abs(g - fd).max() <= 1e-6 * np.abs(g).max()


def test_a_circle_is_stationary():
    c = wf.BSplineCurve.circle(1.0, 64, degree=5)
    out = wf.evolve(c, "mv", 0.1, rtol=1e-9)  # time error well below the bound
    u = np.linspace(*c.domain, 720, endpoint=False)
    assert np.abs(np.linalg.norm(out(u), axis=1) - np.linalg.norm(c(u), axis=1)).max() <= 1e-10


def random_space_curves(count=20, seed=20261218):
    rng = np.random.default_rng(seed)
    s = np.linspace(0, 1, 12)
    base = np.c_[np.cos(3 * s), np.sin(3 * s), 0.5 * s]
    return [wf.BSplineCurve.interpolate(base + 0.05 * rng.normal(size=base.shape), degree=5)
            for _ in range(count)]


def test_the_energy_decreases_monotonically_on_random_space_curves():
    for c in random_space_curves():
        es = []
        for st in steps(c, "mv", rtol=1e-5, t_end=time_scale(c, 6)):
            es.append(energy(st.curve))
            if st.step == 80:
                break
        assert np.all(np.diff(es) <= 1e-12 * es[0]), np.diff(es).max() / es[0]
        assert es[-1] < 0.99 * es[0]


def test_large_steps_stay_stable_on_smooth_curves():
    """Fixed steps of the curve's whole characteristic time: the implicit operator bounds
    the energy's Hessian, so the energy still falls at every step."""
    for c in random_space_curves(6, seed=3) + [wave(16)]:
        T = time_scale(c, 6)
        es = [energy(st.curve) for st in steps(c, "mv", dt=T, t_end=20 * T, scheme="euler")]
        assert np.all(np.diff(es) <= 1e-12 * es[0]) and es[-1] < 0.9 * es[0]


def test_open_curves_keep_position_tangent_and_curvature_at_their_ends():
    c = random_space_curves(1, seed=11)[0]
    T = time_scale(c, 6)
    for st in steps(c, "mv", dt=0.01 * T, t_end=0.1 * T, scheme="euler"):
        out = st.curve
    assert np.abs(out.control - c.control).max() > 1e-3        # it moved ...
    for u in c.domain:                                          # ... but not at its ends
        a, b = c.derivatives(np.array([u]), 2), out.derivatives(np.array([u]), 2)
        assert np.abs(a - b).max() <= 1e-12 * np.abs(a).max()


def test_degree_two_is_a_usage_error():
    with pytest.raises(UsageError, match="degree >= 3"):
        wf.evolve(wave(degree=2), "mv", 1e-3)


def _shape_distance(a, b, m=400):
    from scipy.spatial import cKDTree

    pa = a(np.linspace(*a.domain, m, endpoint=False))
    ub = np.linspace(*b.domain, 8000, endpoint=False)
    _, i = cKDTree(b(ub)).query(pa)
    u = ub[i]
    for _ in range(4):
        x, d1, d2 = b.derivatives(u, 2)
        r = x - pa
        u = u - np.einsum("qc,qc->q", r, d1) / (np.einsum("qc,qc->q", d1, d1) + np.einsum("qc,qc->q", r, d2))
    return float(np.linalg.norm(b(u) - pa, axis=1).max())


def _closed(n, degree=5):
    th = np.linspace(0, 2 * np.pi, n, endpoint=False)
    r = 1 + 0.1 * np.cos(3 * th)
    return wf.BSplineCurve.interpolate(np.c_[r * np.cos(th), r * np.sin(th), 0.1 * np.sin(2 * th)],
                                       closed=True, degree=degree)


@pytest.mark.parametrize("scheme,order", [("euler", 1), ("extrapolated", 2)])
def test_time_convergence_order(scheme, order):
    """Fixed steps against a fine-step reference with the same space discretisation; a
    sixth-order flow reaches the asymptotic range at smaller steps than the others."""
    c, t_end = _closed(12), 2e-4
    fine = np.array([128, 256, 512, 1024])
    for st in steps(c, "mv", dt=t_end / (8 * fine[-1]), t_end=t_end, scheme="extrapolated"):
        ref = st.curve
    errs = []
    for dt in t_end / fine:
        for st in steps(c, "mv", dt=dt, t_end=t_end, scheme=scheme):
            pass
        errs.append(_shape_distance(st.curve, ref))
    slope = np.polyfit(np.log(t_end / fine), np.log(errs), 1)[0]
    assert slope >= order - 0.1, f"observed order {slope:.3f}, errors {errs}"


def test_space_convergence_order_quintic():
    """The same closed space curve at 12 to 48 control points, run to the same time with
    the same small fixed steps, against 192: the error falls as h^6 (quintic, an energy
    in third derivatives: min(p + 1, 2 (p - 2)))."""
    t = 2e-3

    def run(n):
        for st in steps(_closed(n), "mv", dt=t / 200, t_end=t, scheme="extrapolated"):
            pass
        return st.curve
    ref = run(192)
    ns = np.array([12, 24, 48])
    errs = [_shape_distance(run(int(n)), ref) for n in ns]
    slope = -np.polyfit(np.log(ns), np.log(errs), 1)[0]
    assert slope >= 5.5, f"observed order {slope:.3f}, errors {errs}"


def _held_ends_directions_length(c, L0, dirs):
    """Rows: end points held, end directions held (their size free), length linearised."""
    n, P = c.n_control, c.control
    rows, d = [], []

    def row(entries, value):
        r = np.zeros(3 * n)
        for i, k, v in entries:
            r[k * n + i] += v
        rows.append(r)
        d.append(value)
    for i in (0, n - 1):
        for k in range(3):
            row([(i, k, 1.0)], P[i, k])
    for (a, b), t in zip(((0, 1), (n - 1, n - 2)), dirs):
        e1 = np.cross(t, [0.0, 0.0, 1.0])
        e1 /= np.linalg.norm(e1)
        for e in (e1, np.cross(t, e1)):
            row([(b, k, e[k]) for k in range(3)] + [(a, k, -e[k]) for k in range(3)], 0.0)
    q = quad_data(c)
    G = np.zeros((n, 3))
    np.add.at(G, q.index, (q.dsN * q.ds[:, None])[:, :, None] * q.t[:, None, :])
    row([(i, k, G[i, k]) for i in range(n) for k in range(3)], L0 - q.length + np.sum(G * P))
    return Constraints(sp.csr_matrix(np.array(rows)), np.array(d))


def test_steady_state_with_held_ends_directions_and_length_reaches_the_planar_bound():
    """The fairest planar curve with the same ends, end directions and length
    (:func:`fairest_planar`) bounds ``int (dk/ds)^2 ds`` from below; the flow's steady
    state approaches it as the curve is refined."""
    ratios = []
    flow = wf.get_flow("mv")
    for n in (16, 32, 64):
        c = wf.BSplineCurve.interpolate(wave()(np.linspace(0, 1, n)), degree=5)
        T, L0 = time_scale(c, 6), quad_data(c).length
        dirs = [c.control[1] - c.control[0], c.control[-2] - c.control[-1]]
        dirs = [v / np.linalg.norm(v) for v in dirs]
        tau, ctx, es = 1e-3 * T, {}, [energy(c)]
        for _ in range(200):
            c = c.with_control(euler_step(flow, c, tau, _held_ends_directions_length(c, L0, dirs), ctx))
            es.append(energy(c))
            tau = min(2 * tau, 100 * T)
        assert np.all(np.diff(es) <= 0) and M.length(c) == pytest.approx(L0, rel=1e-6)
        d0, d1 = c.control[1] - c.control[0], c.control[-1] - c.control[-2]
        bound, _ = fairest_planar(c, d0 / np.linalg.norm(d0), d1 / np.linalg.norm(d1), m=1024,
                                  length=M.length(c))
        ratios.append(M.curvature_variation(c) / bound)
    assert ratios[-1] <= 1.001 and ratios[-1] < ratios[0], ratios
    assert min(ratios) >= 1 - 1e-4, ratios


def test_a_c1_knot_keeps_its_curvature_jump(monkeypatch):
    """A quintic whose two pieces meet C1 at a knot (its curvature jumps there, as the
    fit keeps an input's jump) faired with ``mv``: the jump stays the start's, to the
    final projection's round-off. The energy does not see a jump at a knot; without the
    rows holding it (:func:`.rows.knot_jump_rows`) the flow grows it and hides the
    curvature variation there."""
    from wireframe_fair import fair
    from wireframe_fair.constraints import rows as R
    from wireframe_fair.curves.nurbs import NurbsData
    from wireframe_fair.flows import network as net
    from wireframe_fair.model.wireframe import CurveRecord, Wireframe
    from wireframe_fair.pipeline import starting
    from wireframe_fair.pipeline.options import FairOptions

    P = np.array([[0, 0], [10, 6], [20, 17], [30, 19], [40, 20], [50, 18.02], [60, 12], [70, 2],
                  [80, 1], [90, 0]], float)
    g = NurbsData(5, np.r_[[0.0] * 6, [0.5] * 4, [1.0] * 6], np.c_[P, np.zeros(10)], None)
    wf_ = Wireframe((CurveRecord("c", None, "bspline", g),), unit="mm")
    opts = {"flow": "mv", "tolerance": 5.0}

    def jumps(curve):  # (the written curve has the input's parameter range)
        c = curve.to_bspline() if isinstance(curve, NurbsData) else curve
        return [net.knot_curvature(c, u, 1)[0] - net.knot_curvature(c, u, 0)[0] for u in net.c1_knots(c)]

    start = jumps(starting.start_fit(wf_.curves[0], FairOptions(**opts), 1.0, np.zeros((0, 3)))[0])
    held = jumps(fair(wf_, opts, workers=1).wireframe.curves[0].geometry)
    monkeypatch.setattr(R, "knot_jump_rows", lambda rows, c, p: None)
    free = jumps(fair(wf_, opts, workers=1).wireframe.curves[0].geometry)
    assert len(start) == len(held) == len(free) == 1
    j0 = np.linalg.norm(start[0])  # the jump turns with the tangent: its size is held
    assert abs(np.linalg.norm(held[0]) - j0) <= 1e-9 * j0
    assert np.linalg.norm(free[0]) > 3 * j0
