"""Circle laws of all nine flows (../shared/docs/flows.md), through the public names, and
observed orders of convergence in time and space."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import solve_ivp

import wireframe_fair as wf
from wireframe_fair.flows.stepping import steps

R0 = 1.0
MOVING = {  # flow id -> (exact radius r(t), time where r changed by >= 10 %)
    "3.1": (lambda t: np.sqrt(R0**2 - 2 * t), 0.0955),
    "4.4": (lambda t: (R0**4 - 4 * t) ** 0.25, 0.0861),
    "4.6": (lambda t: (R0**4 - 4 * t) ** 0.25, 0.0861),
    "4.12": (lambda t: (R0**4 + 4 * t) ** 0.25, 0.1161),
}
STATIONARY = ["3.4", "3.5", "3.6", "4.3"]
T_STATIONARY = 0.1


def radius_error(curve, r_exact):
    u = np.linspace(*curve.domain, 720, endpoint=False)
    r = np.linalg.norm(curve(u), axis=1)
    return float(np.max(np.abs(r - r_exact)) / r_exact)


def law_4_18(eps, t):
    """``dr/dt = eps / (r (1 + eps r))`` (weak form 4.19 on a circle), integrated."""
    sol = solve_ivp(lambda _, r: eps / (r * (1 + eps * r)), (0, t), [R0], rtol=1e-12, atol=1e-14)
    return float(sol.y[0, -1])


def test_registry_has_all_ten_flows_by_id_and_name():
    ids = ["3.1", "3.4", "3.5", "3.6", "4.3", "4.4", "4.6", "4.12", "4.18", "mv"]
    assert sorted(wf.FLOWS, key=lambda s: (s == "mv", s != "mv" and tuple(map(int, s.split("."))))) == ids
    for fid, flow in wf.FLOWS.items():
        assert flow.paper_id == fid
        assert wf.get_flow(flow.name) is flow
        assert "x_t" in flow.__doc__ and "x_t" in flow.equation
    with pytest.raises(ValueError, match="unknown flow"):
        wf.get_flow("9.9")


@pytest.mark.parametrize("fid", sorted(MOVING))
def test_moving_circle_laws(fid):
    law, t = MOVING[fid]
    assert abs(law(t) / R0 - 1) >= 0.10
    c = wf.BSplineCurve.circle(R0, 64)
    out = wf.evolve(c, wf.FLOWS[fid], t, rtol=1e-8)
    assert radius_error(out, law(t)) <= 1e-5


@pytest.mark.parametrize("fid", STATIONARY)
def test_stationary_circle_laws(fid):
    c = wf.BSplineCurve.circle(R0, 64)
    out = wf.evolve(c, wf.FLOWS[fid], T_STATIONARY, rtol=1e-8)
    assert radius_error(out, R0) <= 1e-5


@pytest.mark.parametrize("eps", [0.5, 0.1])
def test_minimal_curvature_flow_eps_drift_law(eps):
    c = wf.BSplineCurve.circle(R0, 64)
    flow = wf.FLOWS["4.18"].with_eps(eps)
    out = wf.evolve(c, flow, T_STATIONARY, rtol=1e-8)
    r = law_4_18(eps, T_STATIONARY)
    assert r > 1.005 * R0  # the eps drift is really measured
    assert radius_error(out, r) <= 1e-5


def shape_distance(a, b, m=400, dense=4000):
    """Max distance of ``m`` points of curve ``a`` to curve ``b``: nearest of dense samples
    of ``b``, then Newton steps to the foot point (accurate to round-off, so the smallest
    time errors of the order study are not hidden by the measure)."""
    from scipy.spatial import cKDTree

    pa = a(np.linspace(*a.domain, m, endpoint=False))
    ub = np.linspace(*b.domain, dense, endpoint=False)
    _, i = cKDTree(b(ub)).query(pa)
    u = ub[i]
    for _ in range(4):  # Newton on |b(u) - p|^2: the foot point to round-off
        x, d1, d2 = b.derivatives(u, 2)
        r = x - pa
        u = u - np.einsum("qc,qc->q", r, d1) / (np.einsum("qc,qc->q", d1, d1) + np.einsum("qc,qc->q", r, d2))
    return float(np.linalg.norm(b(u) - pa, axis=1).max())


def _fixed_step_error(curve, fid, t_end, dt, scheme, reference):
    state = None
    for state in steps(curve, fid, dt=dt, t_end=t_end, scheme=scheme, redistribute_ratio=0,
                       project=False):
        pass
    return shape_distance(state.curve, reference)


@pytest.mark.parametrize("scheme,order", [("euler", 1), ("extrapolated", 2)])
@pytest.mark.parametrize("fid", ["3.1", "3.4", "3.5", "3.6", "4.3", "4.4", "4.6", "4.12", "4.18"])
def test_time_convergence_order(fid, scheme, order):
    """Fixed steps on a non-circular plane curve against a fine-step reference (same
    space discretisation, so only the time error is measured). The error is geometric
    (distance between the curves): tangential motion of control points is not part of
    a flow's solution. The invariant projection (3.5, 3.6, 4.3) is off: this measures the
    order of the time scheme itself."""
    th = np.linspace(0, 2 * np.pi, 12, endpoint=False)
    r = 1 + 0.1 * np.cos(3 * th)
    c = wf.BSplineCurve.interpolate(np.c_[r * np.cos(th), r * np.sin(th), 0 * th], closed=True)
    t_end = 0.01 if fid.startswith("3") else 0.001
    # fourth-order flows reach the asymptotic range at smaller steps
    fine = np.array([16, 32, 64, 128]) * (2 if fid.startswith("4") else 1)
    ref = None
    for st in steps(c, fid, dt=t_end / (8 * fine[-1]), t_end=t_end, scheme="extrapolated",
                    redistribute_ratio=0, project=False):
        ref = st.curve
    dts = t_end / fine
    errs = [_fixed_step_error(c, fid, t_end, dt, scheme, ref) for dt in dts]
    slope = np.polyfit(np.log(dts), np.log(errs), 1)[0]
    assert slope >= order - 0.05, f"observed order {slope:.3f}, errors {errs}"


@pytest.mark.parametrize("fid", ["3.1", "4.4", "4.12"])
def test_space_convergence_order_cubic(fid):
    law, t = MOVING[fid]
    t = t / 2
    ns = np.array([8, 16, 32, 64])
    errs = []
    for n in ns:
        c = wf.BSplineCurve.circle(R0, int(n))
        out = wf.evolve(c, wf.FLOWS[fid], t, rtol=1e-10)
        errs.append(radius_error(out, law(t)))
    slope = -np.polyfit(np.log(ns), np.log(errs), 1)[0]
    assert slope >= 3.0, f"observed order {slope:.3f}, errors {errs}"
