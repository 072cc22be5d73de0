"""Retouching an already fair input (wireframe_fair.pipeline.retouch) and the NURBS tools it uses.

Against mathematics: the basis matrices reproduce the quotient-rule derivatives, knot
insertion leaves the curve where it was, the jump term of the objective is the spread
jump of an exact two-radius arc; and against the case that motivated it: exact arcs
written with 8-digit weights (component4.stp) whose joins are 5e-5 deg off G1 come back
G1 to round-off and no less fair, where the re-fitted cubic was 1e10 times less fair.
"""

from __future__ import annotations

import numpy as np
import pytest

from wireframe_fair.curves import distance as D
from wireframe_fair.curves import evaluation
from wireframe_fair.curves.nurbs import NurbsData, basis_matrices, insert_knots
from wireframe_fair.model.wireframe import CurveRecord, Wireframe
from wireframe_fair.pipeline import retouch as R
from wireframe_fair.pipeline.fairing import fair
from wireframe_fair.quality import metrics as M
from wireframe_fair.quality.tube import distances, reference

W8 = 0.70710694  # cos 45 deg as an exporter wrote it: 8 digits (component4.stp)


def _half_circle(r, a0, w=W8, centre=(0.0, 0.0, 0.0)):
    """Two quarter arcs as one rational quadratic (5 poles, knots 0 0 0 .5 .5 1 1 1),
    from angle a0 to a0 + pi, in the plane z = centre z."""
    c = np.asarray(centre, float)
    ang = a0 + np.array([0.0, 0.25, 0.5, 0.75, 1.0]) * np.pi
    rad = np.array([r, r * np.sqrt(2.0), r, r * np.sqrt(2.0), r])
    P = c + np.stack([rad * np.cos(ang), rad * np.sin(ang), np.zeros(5)], axis=1)
    return NurbsData(2, np.r_[0, 0, 0, 0.5, 0.5, 1, 1, 1.0], P, np.array([1, w, 1, w, 1.0]))


def _random_nurbs(k, n, rational, seed):
    rng = np.random.default_rng(seed)
    t = np.r_[[0.0] * (k + 1), np.sort(rng.uniform(0, 1, n - k - 1)), [1.0] * (k + 1)]
    w = rng.uniform(0.5, 2.0, n) if rational else None
    return NurbsData(k, t, rng.normal(size=(n, 3)), w)


@pytest.mark.parametrize("k,n,rational", [(2, 5, True), (3, 9, False), (5, 12, True), (9, 10, True)])
def test_basis_matrices_reproduce_the_quotient_rule_derivatives(k, n, rational):
    c = _random_nurbs(k, n, rational, seed=k * 100 + n)
    u = np.linspace(0, 1, 301)
    R3 = basis_matrices(c, u, 3)
    D = evaluation.derivatives3(c, u)
    for j in range(4):
        assert np.abs(R3[j] @ c.poles - D[j]).max() <= 1e-13 * np.abs(D[j]).max()
    assert np.allclose(R3[0].sum(axis=1), 1.0, atol=1e-14)  # a partition of unity


@pytest.mark.parametrize("k,n,rational", [(2, 5, True), (3, 9, False), (5, 12, True)])
def test_the_sure_bounds_of_a_state_hold_at_every_dense_parameter(k, n, rational):
    """The minimiser skips the tube query and the speed check of a state whose bounds
    (``sum |R_i| |dP_i|`` for the point and the first derivative) already decide them:
    the bounds must hold, and be tight enough to decide small moves."""
    c = _random_nurbs(k, n, rational, seed=31 * k + n)
    F = R._Variation(c)
    u = R.dense_params(c)
    rng = np.random.default_rng(k + n)
    for scale in (1e-6, 1e-2, 1.0):
        P = c.poles + scale * rng.normal(size=c.poles.shape)
        moved = F.moved(P)
        s = R._with_poles(c, P)
        assert np.all(np.linalg.norm(s(u) - c(u), axis=1) <= moved[0] * (1 + 1e-12) + 1e-15)
        assert np.all(np.linalg.norm(s(u, 1) - c(u, 1), axis=1) <= moved[1] * (1 + 1e-12) + 1e-12)
        regular, inside = F.sure(P, moved[0] * (1 + 1e-12))
        assert inside and not F.sure(P, 0.99 * moved[0])[1]
        if regular:
            assert F.regular(s)
    assert F.sure(c.poles + 1e-9, 0.0)[0]  # a tiny move is decided without evaluating


@pytest.mark.parametrize("k,n,rational", [(2, 5, True), (3, 9, False), (10, 14, True)])
def test_knot_insertion_keeps_the_curve(k, n, rational):
    c = _random_nurbs(k, n, rational, seed=7 * k + n)
    spans = c.breakpoints().size - 1
    d = insert_knots(c, 4)
    assert d.n_poles == n + 3 * spans and d.domain == c.domain
    u = np.linspace(0, 1, 997)
    assert np.abs(d(u) - c(u)).max() <= 1e-13 * np.abs(c.poles).max()
    assert np.abs(evaluation.derivatives3(d, u)[2] - evaluation.derivatives3(c, u)[2]).max() <= 1e-9 * np.abs(evaluation.derivatives3(c, u)[2]).max()


def test_the_jump_term_is_the_spread_change_of_the_curvature_jump():
    """A quarter circle of radius 1 followed, G1, by a quarter of radius 2 (a C1 knot of
    the rational quadratic): no variation inside the spans, one curvature-vector jump of
    1 - 1/2 = 0.5. Measured from a half circle of radius 1 (no jump) the change of the
    jump, spread over the mean span length h, gives F = 0.25 / h; measured from itself
    (its jump is its design, two radii) F = 0, and so is the half circle from it minus
    the same jump the other way round."""
    s2 = np.sqrt(0.5)
    w, t = np.array([1, s2, 1, s2, 1.0]), np.r_[0, 0, 0, 0.5, 0.5, 1, 1, 1.0]
    P = np.array([[1, 0, 0], [1, 1, 0], [0, 1, 0], [-2, 1, 0], [-2, -1, 0.0]])
    c = NurbsData(2, t, P, w)
    half = NurbsData(2, t, np.array([[1, 0, 0], [1, 1, 0], [0, 1, 0], [-1, 1, 0], [-1, 0, 0.0]]), w)
    k = evaluation.curvature(c, np.array([0.1, 0.4, 0.6, 0.9]))
    assert np.allclose(k, [1, 1, 0.5, 0.5], rtol=1e-12)
    F, F_half = R._Variation(c), R._Variation(half)
    h, h_half = 0.5 * (np.pi / 2 * 1 + np.pi / 2 * 2), np.pi / 2
    assert F.h.size == 1 and F.h[0] == pytest.approx(h, rel=1e-12)
    assert F_half.h[0] == pytest.approx(h_half, rel=1e-12)
    assert F_half.value(c.poles) == pytest.approx(0.25 / h_half, rel=1e-9)
    assert F.value(half.poles) == pytest.approx(0.25 / h, rel=1e-9)
    assert F.value(c.poles) <= 1e-20 and F_half.value(half.poles) <= 1e-20
    J = F.jacobian(c.poles)  # exact (complex step) against central differences
    P0, eps = c.poles.copy(), 1e-6
    for col in (1, 7, 12):
        i, comp = col % 5, col // 5
        dp = np.zeros_like(P0)
        dp[i, comp] = eps
        fd = (F.residual(P0 + dp) - F.residual(P0 - dp)) / (2 * eps)
        assert np.abs(J[:, comp * 5 + i] - fd).max() <= 1e-6 * max(np.abs(fd).max(), 1.0)


def _targets(curve, angle_deg, gap):
    """End targets turned by ``angle_deg`` about z (the end directions) and moved by ``gap``."""
    a = np.radians(angle_deg)
    rot = np.array([[np.cos(a), -np.sin(a), 0], [np.sin(a), np.cos(a), 0], [0, 0, 1.0]])
    t = curve.end_tangents()
    ends = curve.end_points() + np.array([[gap, 0, 0], [0, gap, 0]])
    return ends, [rot @ t[0], rot.T @ -t[1]]


@pytest.mark.parametrize("compiled", [False, True])
def test_retouch_of_an_8_digit_arc_meets_its_targets_and_is_no_less_fair(compiled):
    arc = _half_circle(3.75, 0.0)
    m_in = M.curve_metrics(arc)
    assert m_in.curvature_extrema == 0 and m_in.curvature_variation < 1e-12  # fair, not exact
    ends, dirs = _targets(arc, 5e-5, 1.6e-6)
    tol, ref = 0.35, reference(arc)
    out = R.retouch(arc, ends, dirs, lambda c, u: distances(c, ref, u), tol,
                    length=m_in.length, reference=m_in, compiled=compiled)
    assert out is not None
    assert out.degree == 2 and np.array_equal(out.knots, arc.knots) and np.array_equal(out.weights, arc.weights)
    assert np.abs(out.end_points() - ends).max() <= 1e-13 * 3.75
    t = out.end_tangents()
    assert M.tangent_angle_deg(t[0], dirs[0]) <= 1e-10 and M.tangent_angle_deg(-t[1], dirs[1]) <= 1e-10
    m_out = M.curve_metrics(out)
    assert abs(m_out.length - m_in.length) <= 1e-11 * m_in.length
    assert not M.less_fair(m_out, m_in)
    assert D.max_deviation(out, arc) <= 1e-4 * tol


def test_a_planar_input_is_retouched_in_its_plane():
    """The half circle in z = 0 with end directions tilted 0.5 deg out of its plane (joins
    G1 to neighbours that leave it within the tolerance): unconstrained, the retouch
    spreads the tilt over its inner poles and the curve leaves its plane; given the
    plane's normal, the poles between the end legs stay in it exactly, and every row
    still holds."""
    arc = insert_knots(_half_circle(3.75, 0.0), 4)  # 11 poles: room for the plane's rows
    m_in = M.curve_metrics(arc)
    ends, dirs = _targets(arc, 1.0, 0.0)
    tilt = np.radians(0.5)
    dirs = [np.array([d[0] * np.cos(tilt), d[1] * np.cos(tilt), np.sin(tilt)]) for d in dirs]
    ref = reference(arc)
    dist = lambda c, u: distances(c, ref, u)  # noqa: E731
    kw = dict(length=m_in.length, reference=None)
    free = R.retouch(arc, ends, dirs, dist, 0.35, **kw)
    held = R.retouch(arc, ends, dirs, dist, 0.35, normal=np.array([0, 0, 1.0]), **kw)
    assert free is not None and held is not None
    n = held.n_poles
    assert np.abs(free.poles[2:n - 2, 2]).max() > 1e-4  # it left the plane
    assert np.abs(held.poles[2:n - 2, 2]).max() <= 1e-14
    assert np.abs(held.end_points() - ends).max() <= 1e-12 * 3.75
    t = held.end_tangents()
    assert M.tangent_angle_deg(t[0], dirs[0]) <= 1e-9 and M.tangent_angle_deg(-t[1], dirs[1]) <= 1e-9
    assert abs(M.length(held) - m_in.length) <= 1e-11 * m_in.length


def test_retouch_refuses_more_rows_than_the_poles_can_take():
    arc = _half_circle(3.75, 0.0)
    m_in = M.curve_metrics(arc)
    ends, dirs = _targets(arc, 5e-5, 0.0)
    fixed = [(u, arc(np.array([u]))[0]) for u in (0.2, 0.4, 0.6, 0.8)]  # 12 rows on 15 unknowns
    ref = reference(arc)
    assert R.retouch(arc, ends, dirs, lambda c, u: distances(c, ref, u), 0.35,
                     length=m_in.length, fixed=fixed) is None


def test_fairing_two_8_digit_arcs_retouches_them_g1_and_no_less_fair():
    """A closed loop of two half circles whose joins are 5e-5 deg off G1 (the second
    turned by that much about the loop's centre) and 1e-6 apart: both curves are
    retouched (they are not exact circles, so they are faired), the joins come out G1 to
    round-off and neither curve is less fair than its input. (The driver keeps the first
    as it is -- its partner is faired and continues its tangent -- and retouches the
    second; before retouching, that one was re-fitted as a cubic: int (dk/ds)^2 ds from
    5e-14 to 1e-3 and nine curvature extrema.)"""
    a = _half_circle(3.75, 0.0)
    turn = np.radians(5e-5)
    b = _half_circle(3.75, np.pi + turn)
    wf = Wireframe((CurveRecord("a", 1, "bspline", a), CurveRecord("b", 2, "bspline", b)))
    res = fair(wf, {"tolerance": 0.01})
    assert res.run["retouched"] >= 1 and res.run["retouched"] + res.run["kept_input"] == 2
    for c in res.curves:
        assert c.faired and (c.retouched or c.kept)
        assert not M.less_fair(M.curve_metrics(c.after), M.curve_metrics(c.before))
        assert abs(M.length(c.after) / M.length(c.before) - 1) <= 1e-9
    assert len(res.joins) == 2
    for j in res.joins:
        assert j.kind == "g1" and j.angle_in_deg > 1e-5 and j.angle_out_deg <= 1e-9
        assert j.position_error <= 1e-12 * wf.diagonal()


def test_the_forward_mode_gradient_of_the_residual_is_the_complex_step_one():
    """``retouch_kernels.dk_ds_gradient`` (the Jacobian's pointwise part, in forward mode) against
    complex-step derivatives of ``dk_ds`` (exact to round-off) on random derivative
    vectors: the two agree to 1e-13 relative."""
    from wireframe_fair.pipeline.retouch_kernels import dk_ds, dk_ds_gradient

    rng = np.random.default_rng(7)
    m = 200
    d = [rng.normal(size=(m, 3)) for _ in range(3)]
    sw = np.sqrt(rng.uniform(0.1, 1.0, m))
    r, g = dk_ds_gradient(*d, sw)
    dk, sp = dk_ds(*d)
    assert np.allclose(r, sw * np.sqrt(sp) * dk, rtol=1e-14, atol=0)
    for j in range(3):
        for c in range(3):
            dd = [x.astype(complex) for x in d]
            dd[j][:, c] += 1e-30j
            dkc, spc = dk_ds(*dd)
            exact = (sw * np.sqrt(spc) * dkc).imag / 1e-30
            assert np.max(np.abs(g[:, j, c] - exact)) <= 1e-13 * np.max(np.abs(exact))


def test_the_compiled_pointwise_kernels_and_the_reduced_metric_are_the_numpy_ones():
    """The compiled kernels compute ``dk/ds`` and its partials point by point, and the
    metric of the length-reduced null space by the reflection from ``Z0^T K Z0``: on
    random derivative vectors and a random null space they equal the vectorised numpy
    forms to round-off (a wrong sign or index in any of the 27 partials, or in the
    reflection, would show as an O(1) difference)."""
    from wireframe_fair import jit
    from wireframe_fair.pipeline import retouch_kernels as RK

    KC = jit.compiled(RK)
    rng = np.random.default_rng(8)
    m = 200
    d = [rng.normal(size=(m, 3)) for _ in range(3)]
    sw = np.sqrt(rng.uniform(0.1, 1.0, m))
    for x, y in zip((*RK.dk_ds(*d), *RK.dk_ds_gradient(*d, sw)), (*KC.dk_ds(*d), *KC.dk_ds_gradient(*d, sw))):
        assert np.max(np.abs(x - y)) <= 1e-13 * np.max(np.abs(x))
    n = 12
    K = rng.normal(size=(n, n))
    K = K @ K.T + n * np.eye(n)
    Z0 = np.linalg.qr(rng.normal(size=(3 * n, 3 * n - 8)))[0]
    KZ0 = Z0.T @ RK.metric(K, Z0)
    g = rng.normal(size=3 * n)
    Z, reduced = RK.null_space(Z0, g, 1e-10)
    assert reduced and np.max(np.abs(Z.T @ g)) <= 1e-12 * np.linalg.norm(g)
    direct = Z.T @ RK.metric(K, Z)
    for kernels in (RK, KC):
        assert np.max(np.abs(kernels.reduced_metric(KZ0, Z0, g) - direct)) <= 1e-12 * np.max(np.abs(direct))


def _two_arcs():
    """A quarter circle of radius 1 and, G1 at a C1 knot, a quarter of radius 2 (its
    curvature jumps by -0.5 there: its design), every span split in four."""
    s2 = np.sqrt(0.5)
    w, t = np.array([1, s2, 1, s2, 1.0]), np.r_[0, 0, 0, 0.5, 0.5, 1, 1, 1.0]
    P = np.array([[1, 0, 0], [1, 1, 0], [0, 1, 0], [-2, 1, 0], [-2, -1, 0.0]])
    return insert_knots(NurbsData(2, t, P, w), 4)


def _knot_jump(curve, u=0.5, eps=1e-9):
    k = evaluation.curvature(curve, np.array([u - eps, u + eps]))
    return float(k[1] - k[0])


@pytest.mark.parametrize("compiled", [False, True])
def test_a_forced_retouch_is_the_fairest_no_less_fair_than_the_state_and_holds_its_jumps(compiled):
    """The two arcs with both end directions turned 2 deg (joins made G1): no curve
    meeting that is as fair as two exact arcs, so :func:`retouch` finds nothing, and
    :func:`retouch_forced` returns the fairest result no less fair than the run's state
    (here the first iterate), with every row exact. Its curvature jump at the C1 knot
    stays the input's, as the fairness bound holds it; minimised with the jumps only
    penalised as in :func:`retouch`, the jump is traded for a lower integral."""
    arc, normal = _two_arcs(), np.array([0, 0, 1.0])
    m_in = M.curve_metrics(arc)
    ends, dirs = _targets(arc, 2.0, 0.0)
    ref = reference(arc)
    dist = lambda c, u: distances(c, ref, u)  # noqa: E731
    assert R.retouch(arc, ends, dirs, dist, 0.2, length=m_in.length, reference=m_in, normal=normal) is None
    held = R._minimise(arc, ends, dirs, m_in.length, [], dist, 0.2, None, normal, R.JUMP_HELD).states
    state = M.curve_metrics(held[0])
    out = R.retouch_forced(arc, ends, dirs, dist, 0.2, state, length=m_in.length, normal=normal,
                           compiled=compiled)
    assert out is not None and R._exact(out, ends, dirs, m_in.length, [])
    m_out = M.curve_metrics(out)
    assert not M.less_fair(m_out, state) and m_out.curvature_variation < 0.1 * state.curvature_variation
    assert M.less_fair(m_out, m_in)  # forced: the joins cost fairness
    assert np.abs(out.poles[:, 2]).max() <= 1e-14
    assert abs(_knot_jump(out) + 0.5) <= 0.01 * 0.5
    traded = R._minimise(arc, ends, dirs, m_in.length, [], dist, 0.2, None, normal, 1.0).states[-1]
    assert abs(_knot_jump(traded) + 0.5) > 0.02 * 0.5


def test_the_compiled_kernels_compute_what_the_numpy_ones_do():
    """The two arcs (a C1 knot: jump terms in the residual), a length row and a plane:
    every kernel of one Gauss-Newton step, compiled by numba and run as numpy, at a
    perturbed state. They agree to round-off (1e-10 relative to each array's size);
    a wrong index or sign in either would show as an O(1) difference."""
    from wireframe_fair import jit
    from wireframe_fair.pipeline import retouch_kernels

    arc, normal = _two_arcs(), np.array([0, 0, 1.0])
    ends, dirs = _targets(arc, 2.0, 1e-4)
    length = M.length(arc) * 1.001
    rng = np.random.default_rng(3)
    P = arc.poles + 1e-3 * rng.normal(size=arc.poles.shape) * [1, 1, 0]
    out = []
    for kernels in (retouch_kernels, jit.compiled(retouch_kernels)):
        F = R._Variation(arc, R.JUMP_HELD, kernels)
        rows = R._Rows(arc, F, ends, dirs, length, [], normal)
        assert F.h.size > 0
        r, J = F.residual(P), F.jacobian(P)
        g, b = kernels.rows_at(*rows.args[:7], P)
        ok, d0, Z, KZ, H, gs, Kd0, scale = kernels.step(P, *F.state(P)[1], r, F.R123, F.support, F.K,
                                                         rows.Z0, rows.KZ0, rows.args, F.args)
        assert ok
        Pn, *_, fn = kernels.candidate(P, d0, Z, H, KZ, gs, Kd0, 1e-2 * scale, rows.args, F.args, 3)
        out.append((r, J, g, b, d0, Z, H, gs, Pn, np.array([fn]), np.concatenate(F.moved(Pn))))
    for x, y in zip(*out):
        assert x.shape == y.shape
        assert np.max(np.abs(x - y)) <= 1e-10 * max(np.max(np.abs(x)), 1e-300)
    restored = retouch_kernels.rows_at(*rows.args[:7], out[0][8])[1]
    assert np.max(np.abs(restored)) <= 1e-12 * np.abs(arc.poles).max()


def test_the_banded_normal_equations_are_the_dense_ones():
    """From ``BANDED_POLES`` poles the compiled step builds ``(J Z)^T (J Z)`` and
    ``(J Z)^T (r + J d0)`` as ``Z^T (J^T J) Z``, with ``J^T J`` in band form from each
    Gauss point's support. On the two arcs refined to 34 poles (jump rows at the C1
    knot, a length row, a plane) both equal the dense products to round-off (1e-10
    relative); a wrong band index or support would show as an O(1) difference."""
    from wireframe_fair import jit
    from wireframe_fair.pipeline import retouch_kernels

    arc, normal = insert_knots(_two_arcs(), 4), np.array([0, 0, 1.0])
    assert arc.n_poles >= retouch_kernels.BANDED_POLES
    ends, dirs = _targets(arc, 2.0, 1e-4)
    rng = np.random.default_rng(5)
    P = arc.poles + 1e-3 * rng.normal(size=arc.poles.shape) * [1, 1, 0]
    out = []
    for kernels in (retouch_kernels, jit.compiled(retouch_kernels)):
        F = R._Variation(arc, R.JUMP_HELD, kernels)
        rows = R._Rows(arc, F, ends, dirs, M.length(arc) * 1.001, [], normal)
        _, d, r = F.state(P)
        got = kernels.step(P, *d, r, F.R123, F.support, F.K, rows.Z0, rows.KZ0, rows.args, F.args)
        assert got[0] and F.h.size > 0
        out.append(got[4:6])  # H, g
    for x, y in zip(*out):
        assert np.max(np.abs(x - y)) <= 1e-10 * np.max(np.abs(x))


def test_the_banded_derivatives_and_length_are_the_dense_ones():
    """From ``BANDED_POLES`` poles the compiled kernels take the derivatives at the Gauss
    points and the length row from each point's support: on the two arcs refined to 34
    poles they equal the dense products to round-off (a support off by one pole would
    show as an O(1) difference)."""
    from wireframe_fair import jit
    from wireframe_fair.pipeline import retouch_kernels

    arc = insert_knots(_two_arcs(), 4)
    assert arc.n_poles >= retouch_kernels.BANDED_POLES
    P = arc.poles + 1e-3 * np.random.default_rng(6).normal(size=arc.poles.shape)
    ends, dirs = _targets(arc, 2.0, 1e-4)
    out = []
    for kernels in (retouch_kernels, jit.compiled(retouch_kernels)):
        F = R._Variation(arc, R.JUMP_HELD, kernels)
        rows = R._Rows(arc, F, ends, dirs, M.length(arc) * 1.001, [], None)
        out.append((*kernels.state(P, F.args), *kernels.rows_at(*rows.args[:7], P)))
    for x, y in zip(*out):
        assert x.shape == y.shape
        assert np.max(np.abs(x - y)) <= 1e-12 * np.max(np.abs(x))


def test_the_quadrature_of_F_screens_what_the_pick_measures():
    """The pick skips a state whose ``int (dk/ds)^2 ds`` by F's own quadrature is above
    the allowed by more than ``SCREEN``: along a whole minimisation of the two arcs
    (jump terms held) that quadrature stays within a tenth of ``SCREEN`` of the
    adaptive measure the pick then takes, so no state it skips could pass."""
    arc, normal = _two_arcs(), np.array([0, 0, 1.0])
    ends, dirs = _targets(arc, 2.0, 0.0)
    ref = reference(arc)
    path = R._minimise(arc, ends, dirs, M.length(arc), [], lambda c, u: distances(c, ref, u), 0.2,
                       None, normal, R.JUMP_HELD)
    assert len(path.states) >= 5 and len(path.variation) == len(path.states)
    for state, v in zip(path.states, path.variation):
        exact = M.integrals(state)[2]
        assert abs(v - exact) <= 0.1 * R.SCREEN * exact


def test_the_compiled_jump_chain_is_the_numpy_one():
    """The compiled chain of the jump terms' partials with the sides' basis rows sums the
    same products in the same order as the numpy form: equal to the last bit."""
    from wireframe_fair import jit
    from wireframe_fair.pipeline import retouch_kernels as RK

    rng = np.random.default_rng(12)
    for m, n in ((1, 5), (3, 9), (12, 57)):
        gk = rng.normal(size=(12 * m, 6))
        sides = [np.ascontiguousarray(rng.normal(size=(m, n)) * (rng.uniform(size=(m, n)) < 0.5))
                 for _ in range(4)]
        want = RK.jump_chain(gk, *sides)
        assert want.shape == (m, 6, 3 * n)
        assert np.array_equal(jit.compiled(RK).jump_chain(gk, *sides), want)


def test_the_compiled_reflection_of_the_metric_is_the_numpy_one():
    """The compiled ``Q KZ0 Q`` of the length-reduced null space forms each kept entry
    by the same operations as the numpy form: equal to the last bit."""
    from wireframe_fair import jit
    from wireframe_fair.pipeline import retouch_kernels as RK

    rng = np.random.default_rng(13)
    for p in (2, 9, 120):
        KZ0 = rng.normal(size=(p, p))
        u = rng.normal(size=p)
        u /= np.linalg.norm(u)
        Ku = KZ0 @ u
        want = RK.reflected(KZ0, u, Ku, u @ Ku)
        assert want.shape == (p - 1, p - 1)
        assert np.array_equal(jit.compiled(RK).reflected(KZ0, u, Ku, u @ Ku), want)
