"""The paper's invariants (Xu & Yang 2014, sections 3-4) on a non-convex plane curve and a
non-planar closed space curve; open curves with held ends; long runs."""

from __future__ import annotations

import numpy as np
import pytest

import wireframe_fair as wf
from wireframe_fair.flows.assembly import quad_data
from wireframe_fair.flows.stepping import steps, time_scale

TH = np.linspace(0, 2 * np.pi, 48, endpoint=False)


def plane_nonconvex():
    r = 1 + 0.3 * np.cos(3 * TH)  # curvature changes sign: non-convex
    return wf.BSplineCurve.interpolate(np.c_[r * np.cos(TH), r * np.sin(TH), 0 * TH], closed=True)


def plane_convex(n=96, a=0.08):
    th = np.linspace(0, 2 * np.pi, n, endpoint=False)
    r = 1 + a * np.cos(3 * th)
    return wf.BSplineCurve.interpolate(np.c_[r * np.cos(th), r * np.sin(th), 0 * th], closed=True)


def space_curve():
    """A saddle-shaped closed curve: non-planar, curvature bounded away from 0."""
    return wf.BSplineCurve.interpolate(np.c_[np.cos(TH), 1.3 * np.sin(TH), 0.3 * np.sin(2 * TH)],
                                       closed=True)


CURVES = {"plane": plane_nonconvex, "space": space_curve}


def area(c):
    q = quad_data(c)
    return 0.5 * float(np.sum(q.ds * np.cross(q.x, q.t)[:, 2]))


def bending(c):
    q = quad_data(c)
    return float(np.sum(q.ds * q.k**2))


def averaged_deviation(c, power):
    """``int (k - c)^2 ds`` with ``c = k0`` (power 1, eq. 3.4) or ``k1`` (power 2, 3.6)."""
    q = quad_data(c)
    eps = 1e-3 * 2 * np.pi / q.length
    g = 1 / (q.k + eps)
    avg = np.sum(q.ds * q.k ** (power + 1) * g) / np.sum(q.ds * q.k**power * g)
    return float(np.sum(q.ds * (q.k - avg) ** 2))


def run(curve, fid, t_rel, rtol=1e-6, **kw):
    T = time_scale(curve, wf.FLOWS[fid].order)
    return list(steps(curve, fid, rtol=rtol, t_end=t_rel * T, **kw))


@pytest.mark.parametrize("which", sorted(CURVES))
@pytest.mark.parametrize("fid", ["3.1", "3.4", "3.5", "4.3", "4.4", "4.6"])
def test_length_non_increasing(fid, which):
    states = run(CURVES[which](), fid, 0.05)
    L = np.array([s.curve.length() for s in states])
    assert len(L) > 5
    assert np.all(np.diff(L) <= 1e-9 * L[0]), f"largest increase {np.diff(L).max() / L[0]:.3g}"
    assert L[-1] < L[0] * (1 - 1e-6)  # it really moved


@pytest.mark.parametrize("which", sorted(CURVES))
def test_length_preserving_flow_keeps_length(which):
    c = CURVES[which]()
    states = run(c, "3.6", 0.2)
    L0 = c.length()
    worst = max(abs(s.curve.length() / L0 - 1) for s in states)
    moved = np.abs(states[-1].curve.control - c.control).max()
    assert worst <= 1e-6 and moved > 1e-3


@pytest.mark.parametrize("fid", ["3.5", "4.3"])
def test_plane_area_kept(fid):
    c = plane_nonconvex()
    states = run(c, fid, 0.05)
    A0 = area(c)
    worst = max(abs(area(s.curve) / A0 - 1) for s in states)
    assert worst <= 1e-6
    assert abs(states[-1].curve.length() / c.length() - 1) > 1e-3  # the curve did change


@pytest.mark.parametrize("which", sorted(CURVES))
def test_bending_energy_non_increasing_under_4_12(which):
    states = run(CURVES[which](), "4.12", 0.05)
    E = np.array([bending(s.curve) for s in states])
    assert np.all(np.diff(E) <= 1e-9 * E[0]) and E[-1] < E[0] * 0.99


def test_area_preserving_flow_makes_a_circle_of_radius_L_over_2pi():
    c = plane_nonconvex()
    out = wf.evolve(c, "3.5", steady=True, rtol=1e-6)
    p = out.sample(720)
    r = np.linalg.norm(p - p.mean(axis=0), axis=1)
    assert r.max() / r.min() - 1 <= 1e-3
    assert abs(r.mean() / (out.length() / (2 * np.pi)) - 1) <= 1e-3


@pytest.mark.parametrize("fid,power", [("3.4", 1), ("3.6", 2)])
def test_averaged_flows_reach_arcs_of_constant_curvature(fid, power):
    c = plane_convex()
    d0 = averaged_deviation(c, power)
    out = wf.evolve(c, fid, steady=True, rtol=1e-6)
    assert averaged_deviation(out, power) <= 1e-6 * d0


# --------------------------------------------------------------------------- open curves


def open_curve():
    s = np.linspace(0, 1, 30)
    pts = np.c_[3 * s, np.sin(3 * s) * 0.6, 0.4 * s**2]
    return wf.BSplineCurve.interpolate(pts)


@pytest.mark.parametrize("fid", list(wf.FLOWS))
def test_open_curves_keep_ends_and_end_tangents(fid):
    c = open_curve()
    size = np.linalg.norm(np.ptp(c.control, axis=0))
    out = wf.evolve(c, fid, 0.02 * time_scale(c, wf.FLOWS[fid].order), rtol=1e-5)
    a, b = c.domain
    ends_in, ends_out = c(np.array([a, b])), out(np.array([a, b]))
    assert np.abs(ends_out - ends_in).max() <= 1e-12 * size
    assert np.abs(out.control - c.control).max() > 1e-4 * size  # interior moved
    if wf.FLOWS[fid].order >= 4:
        t_in, t_out = c.tangent(np.array([a, b])), out.tangent(np.array([a, b]))
        ang = np.arctan2(np.linalg.norm(np.cross(t_in, t_out), axis=1), np.sum(t_in * t_out, axis=1))
        assert ang.max() <= 1e-10


def test_straight_segment_is_stationary_under_every_flow():
    c = wf.BSplineCurve.clamped(np.c_[np.linspace(0, 1, 10), np.zeros(10), np.zeros(10)])
    for fid in wf.FLOWS:
        out = wf.evolve(c, fid, 0.1, rtol=1e-6)
        assert np.abs(out(np.linspace(0, 1, 50))[:, 1:]).max() <= 1e-12


# --------------------------------------------------------------------------- long runs


@pytest.mark.parametrize("fid", ["4.3", "4.12", "3.5"])
def test_long_runs_stay_regular_and_finite(fid):
    """To a steady state (3.5 and 4.3 keep the area and end as circles) or a long time for
    4.12 (whose circles grow): no NaN, and the parametrisation stays regular:
    max|x'| / min|x'| <= 10. (4.4 and 4.6 shrink a closed curve to a point in finite
    time, like 3.1: that end is a FlowBlowUp, tested below.)"""
    c = plane_nonconvex()
    T = time_scale(c, wf.FLOWS[fid].order)
    worst, n = 1.0, 0
    for st in steps(c, fid, rtol=1e-5, t_end=(3.0 if fid != "4.12" else 1.0) * T):
        P = st.curve.control
        assert np.all(np.isfinite(P))
        sp = st.curve.speed(np.linspace(*st.curve.domain, 400))
        worst = max(worst, sp.max() / sp.min())
        n = st.step
    assert worst <= 10, worst
    assert n > 20


def test_blow_up_is_an_error_not_a_nan_curve():
    c = wf.BSplineCurve.circle(1.0, 16)
    with pytest.raises(wf.FlowBlowUp):  # the curvature flow shrinks a circle to a point at t=1/2
        wf.evolve(c, "3.1", 0.6, rtol=1e-4)


def test_a_singular_step_block_names_its_curve():
    """network.solve_network: a curve whose own step matrix cannot be factored raises
    SingularStep (a ConstraintError) naming that curve; the others solve as usual."""
    import scipy.sparse as sp

    from wireframe_fair.errors import ConstraintError
    from wireframe_fair.flows.network import Layout, SingularStep, solve_network

    layout = Layout((4, 4), (0, 0))
    good = sp.identity(12, format="csr")
    bad = sp.csr_matrix((12, 12))  # all zero: exactly singular
    S = sp.block_diag([good, bad], format="csr")
    with pytest.raises(SingularStep, match="#42") as info:
        solve_network(S, np.ones(24), sp.csr_matrix((0, 24)), np.zeros(0), layout, names=["#7", "#42"])
    assert isinstance(info.value, ConstraintError) and info.value.curve == "#42"
    out = solve_network(sp.block_diag([good, good], format="csr"), np.ones(24), sp.csr_matrix((0, 24)),
                        np.zeros(0), layout, names=["#7", "#42"])
    assert all(np.allclose(P, 1.0) for P in out)
