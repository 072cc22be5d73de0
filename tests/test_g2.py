"""Curvature-continuous joins (``continuity = "g2"``): options, a faired curve between a
kept line and a kept arc, and a sample part measured on the written STEP file."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from wireframe_fair.curves import distance as D
from wireframe_fair.curves import evaluation
from wireframe_fair.curves.nurbs import NurbsData
from wireframe_fair.errors import UsageError
from wireframe_fair.model.wireframe import CurveRecord, Wireframe
from wireframe_fair.pipeline.options import FairOptions
from wireframe_fair.quality import metrics as M

CASES = Path(__file__).resolve().parents[1] / "cases"


def test_g2_takes_the_sixth_order_flow_and_refuses_lower_orders():
    assert FairOptions(continuity="g2").flow_id == "mv"
    assert FairOptions().flow_id == "4.12" and "continuity" not in FairOptions().to_dict()
    assert FairOptions.from_dict({"continuity": "g2"}, FairOptions()).flow_id == "mv"
    with pytest.raises(UsageError, match="sixth-order flow.*mv"):
        FairOptions(continuity="g2", flow="4.12")
    with pytest.raises(UsageError, match="continuity"):
        FairOptions(continuity="g3")


def _turn(v, deg):
    a = np.radians(deg)
    return np.array([np.cos(a) * v[0] - np.sin(a) * v[1], np.sin(a) * v[0] + np.cos(a) * v[1], 0.0])


def line_curve_arc():
    """A line along x into a free cubic, which runs into an exact arc of radius 8; both
    joins 1.5 degrees off tangent, so they are smooth and must be made G1 and G2."""
    line = NurbsData(1, [0, 0, 1, 1], np.array([[-10.0, 0, 0], [0, 0, 0]]), None)
    Q, t = np.array([20.0, 4.0, 0.0]), np.array([0.8, 0.6, 0.0])
    free = NurbsData(3, [0, 0, 0, 0, 1, 1, 1, 1],
                     np.array([[0, 0, 0], 5 * _turn([1.0, 0, 0], 1.5), Q - 6 * _turn(t, 1.5), Q]), None)
    r, sweep = 8.0, np.radians(60.0)
    n = _turn(t, 90.0)
    C = Q + r * n
    P2 = C - r * (np.cos(sweep) * n - np.sin(sweep) * t)
    P1 = Q + r * np.tan(sweep / 2) * t
    arc = NurbsData(2, [0, 0, 0, 1, 1, 1], np.array([Q, P1, P2]), [1.0, np.cos(sweep / 2), 1.0])
    kinds = ("line", "bspline", "circle")
    return Wireframe(tuple(CurveRecord(f"c{i}", None, k, g) for i, (k, g) in
                           enumerate(zip(kinds, (line, free, arc)))), unit="mm"), C


def test_a_faired_end_takes_a_kept_lines_zero_and_a_kept_arcs_curvature():
    from wireframe_fair import fair

    wf, centre = line_curve_arc()
    k = lambda g, u: evaluation.curvature_vectors(g, np.array([u]))[0]
    free_in = wf.curves[1].geometry
    assert np.linalg.norm(k(free_in, 0.0)) > 1e-3 and abs(np.linalg.norm(k(free_in, 1.0)) - 1 / 8) > 1e-3
    res = fair(wf, {"continuity": "g2", "tolerance": 0.5}, workers=1)
    out = res.wireframe.curves[1].geometry
    assert out.degree == 5 and out.n_poles >= 12     # mv starts from quintics
    a, b = out.domain
    assert np.linalg.norm(k(out, a)) <= 1e-9 / 8                       # the line's zero
    ka = k(out, b)
    assert np.linalg.norm(ka - k(wf.curves[2].geometry, 0.0)) <= 1e-6 / 8  # the arc's 1/r ...
    assert float(np.dot(ka, centre - out.end_points()[1])) > 0            # ... towards its centre
    for j in res.joins:
        if len(j.ends) == 2:
            assert j.kind == "g1" and j.angle_out_deg <= 1e-6 and j.g2_jump_out <= 1e-6
            assert j.g2_jump_in > 1e-2
    for i in (0, 2):  # the line and the arc are kept exactly
        assert np.array_equal(res.wireframe.curves[i].geometry.poles, wf.curves[i].geometry.poles)
    assert D.max_deviation(out, free_in) <= 0.5


def test_car_body_with_g2_is_measured_g2_on_the_written_file(tmp_path):
    from wireframe_fair.pipeline.fair_file import fair_file
    from wireframe_fair.quality.acceptance import measure, violations

    src, dst = CASES / "car_body" / "input.step", tmp_path / "g2.step"
    rep = fair_file(src, dst, {"continuity": "g2"}, workers=1)
    m = measure(src, dst, rep)
    assert m["continuity"] == "g2" and m["max_g2_jump"] is not None
    assert m["max_g2_jump"] <= 1e-6 and m["max_g1_angle_deg"] <= 1e-6
    assert [v for v in violations(m) if "less fair" not in v] == []
    jumps_in = [j["g2_jump_in"] for j in rep["joins"] if j["kind"] == "g1" and j["faired"]]
    assert min(jumps_in) > 0.1          # every smooth join had to be made G2
    assert rep["summary"]["max_g2_jump_rel"] <= 1e-6


def _signed_end_curvatures(curve):
    c = curve.to_bspline() if isinstance(curve, NurbsData) else curve
    _, d1, d2 = c.derivatives(np.array(c.domain), 2)
    return (d1[:, 0] * d2[:, 1] - d1[:, 1] * d2[:, 0]) / np.linalg.norm(d1, axis=1) ** 3


def _discrete_optimum(curve):
    """The least discrete energy ``E_h`` of ``curve``'s B-spline space (planar poles) with
    its end points, end tangent lines, signed end curvatures and length held: scipy's
    SLSQP from ``curve`` on the exact gradient, an optimiser independent of the flow."""
    from scipy.optimize import minimize

    from wireframe_fair.flows import forms
    from wireframe_fair.flows.assembly import basis_at_gauss, quad_data

    c0 = curve.to_bspline()
    P0, basis = c0.control.copy(), basis_at_gauss(c0)
    k0, L = _signed_end_curvatures(curve), M.length(curve)
    t0, t1 = P0[1] - P0[0], P0[-2] - P0[-1]

    def at(x):
        P = P0.copy()
        P[1:-1, :2] = x.reshape(-1, 2)
        return c0.with_control(P)

    def energy(x):
        e, g = forms.variation_gradient(quad_data(at(x), basis))
        return e, g[1:-1, :2].ravel()

    def rows(x):
        c = at(x)
        P = c.control
        return np.r_[np.cross(P[1] - P[0], t0)[2], np.cross(P[-2] - P[-1], t1)[2],
                     _signed_end_curvatures(c) - k0, c.length() / L - 1]

    x0 = P0[1:-1, :2].ravel()
    res = minimize(energy, x0, jac=True, constraints=[dict(type="eq", fun=rows)], method="SLSQP",
                   options=dict(ftol=1e-16, maxiter=300))
    assert np.abs(rows(res.x)).max() < 1e-9
    return res.fun, energy(x0)[0]


def test_the_g2_steady_state_is_the_discrete_optimum(monkeypatch):
    """The faired curve between a kept line and a kept arc against scipy's SLSQP on the
    same space and constraints: within 2e-5 of the least energy. Without the
    accelerated polish of the last stage the steady state stops 1e-4 or more above it
    (the stabilised step contracts slowly in the low-frequency modes)."""
    from wireframe_fair import fair
    from wireframe_fair.pipeline import polish

    wf, _ = line_curve_arc()
    gaps, n = {}, polish.POLISH_STEPS
    for steps in (n, 0):
        monkeypatch.setattr(polish, "POLISH_STEPS", steps)
        out = fair(wf, {"continuity": "g2", "tolerance": 0.5}, workers=1).wireframe.curves[1].geometry
        best, ours = _discrete_optimum(out)
        gaps[steps] = ours / best - 1
    assert abs(gaps[n]) < 2e-5 and gaps[0] > 1e-4, gaps
