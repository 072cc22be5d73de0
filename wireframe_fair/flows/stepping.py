"""Time stepping of the flows: a generator of states, and ``evolve`` on top of it.

One step is the semi-implicit Euler step of :mod:`.laws` (first order). The default
scheme is *extrapolated*: each step is taken once with ``tau`` and twice with ``tau/2``;
their difference estimates the local error (step size control, ``rtol`` relative to the
curve's size) and ``2 fine - coarse`` (Richardson) makes the scheme second order. Fixed
steps (``dt=``) are available for convergence studies.

Linear constraints on the control points (held ends, fixed points, G1 joins, ...) are
``C p = d`` on the blocked vector ``p = [P[:, 0], P[:, 1], P[:, 2]]`` and are solved with
Lagrange multipliers, so they hold to round-off in every step.

The parametrisation is kept regular by an optional tangential redistribution after each
accepted step (see :func:`redistribute`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from ..curves.bspline import BSplineCurve
from ..errors import FlowBlowUp, UsageError
from ..tolerances import TOL
from .assembly import quad_data
from .laws import Flow, get_flow

__all__ = ["Constraints", "State", "steps", "evolve", "end_constraints", "euler_step"]


# --------------------------------------------------------------------------- constraints


@dataclass(frozen=True, eq=False)
class Constraints:
    """Linear equality constraints ``C p = d`` on the blocked control vector (length 3n)."""

    C: sp.csr_matrix
    d: np.ndarray
    #: when every constraint holds a control point: (indices, values (m, 3)), else None
    fixed: tuple | None = None

    @classmethod
    def none(cls, n: int) -> "Constraints":
        return cls(sp.csr_matrix((0, 3 * n)), np.zeros(0), (np.zeros(0, np.int64), np.zeros((0, 3))))

    @classmethod
    def fix_points(cls, n: int, indices, values) -> "Constraints":
        """Hold control points ``indices`` at ``values`` (``(len(indices), 3)``)."""
        idx = np.asarray(indices, dtype=np.int64)
        vals = np.asarray(values, float).reshape(len(idx), 3)
        cols = np.concatenate([c * n + idx for c in range(3)])
        rows = np.arange(cols.size)
        C = sp.csr_matrix((np.ones(cols.size), (rows, cols)), shape=(cols.size, 3 * n))
        return cls(C, vals.T.ravel(), (idx, vals))

    def __add__(self, other: "Constraints") -> "Constraints":
        fixed = None
        if self.fixed is not None and other.fixed is not None:
            fixed = (np.concatenate([self.fixed[0], other.fixed[0]]),
                     np.vstack([self.fixed[1], other.fixed[1]]))
        return Constraints(sp.vstack([self.C, other.C]).tocsr(), np.concatenate([self.d, other.d]), fixed)

    def homogeneous(self) -> "Constraints":
        fixed = None if self.fixed is None else (self.fixed[0], np.zeros_like(self.fixed[1]))
        return Constraints(self.C, np.zeros_like(self.d), fixed)

    @property
    def count(self) -> int:
        return self.C.shape[0]

    def residual(self, P: np.ndarray) -> float:
        if self.count == 0:
            return 0.0
        return float(np.max(np.abs(self.C @ P.T.ravel() - self.d)))


def end_constraints(curve: BSplineCurve, order: int) -> Constraints:
    """Open curves: ends held: position for second order flows, position and tangent for
    fourth order ones, and the curvature too for sixth order ones (the ``order / 2``
    outermost control points at each end)."""
    n = curve.n_control
    if curve.closed:
        return Constraints.none(n)
    h = order // 2
    idx = list(range(h)) + list(range(n - h, n))
    return Constraints.fix_points(n, idx, curve.control[idx])


# --------------------------------------------------------------------------- one step


def solver(lhs, cons: Constraints, n: int):
    """A function ``rhs -> (n, 3)`` solving ``lhs z = rhs`` with the constraints.

    Scalar systems (same operator for x, y, z) with held control points eliminate them;
    everything else uses Lagrange multipliers on the blocked system."""
    if lhs.shape[0] == n and cons.fixed is not None and cons.fixed[0].size == 0:
        lu0 = spla.splu(sp.csc_matrix(lhs))
        return lambda rhs, homogeneous=False: lu0.solve(rhs)
    if lhs.shape[0] == n and cons.fixed is not None:
        idx, vals = cons.fixed
        free = np.setdiff1d(np.arange(n), idx)
        A = sp.csr_matrix(lhs)
        lu = spla.splu(sp.csc_matrix(A[free][:, free]))
        Afc = A[free][:, idx]

        def solve_scalar(rhs, homogeneous=False):
            out = np.empty((n, 3))
            v = np.zeros_like(vals) if homogeneous else vals
            out[idx] = v
            out[free] = lu.solve(rhs[free] - Afc @ v) if idx.size else lu.solve(rhs[free])
            return out
        return solve_scalar
    if lhs.shape[0] == n:
        lhs = sp.block_diag([lhs] * 3, format="csr")
    m, extra = cons.count, lhs.shape[0] - 3 * n
    if m:
        scale = float(np.abs(lhs.diagonal()).max()) or 1.0
        Cz = (sp.hstack([cons.C, sp.csr_matrix((m, extra))]) if extra else cons.C) * scale
        lu = spla.splu(sp.bmat([[lhs, Cz.T], [Cz, None]], format="csc"))
    else:
        scale, lu = 1.0, spla.splu(sp.csc_matrix(lhs))

    def solve_full(rhs, homogeneous=False):
        r = rhs.T.ravel() if rhs.ndim == 2 else rhs
        if m:
            r = np.concatenate([r, np.zeros(m) if homogeneous else cons.d * scale])
        return lu.solve(r)[: 3 * n].reshape(3, n).T
    return solve_full


def euler_step(flow: Flow, curve: BSplineCurve, tau: float, cons: Constraints, ctx: dict):
    """One semi-implicit Euler step: new control points ``(n, 3)``."""
    basis = ctx.get("basis")
    q = quad_data(curve, basis)
    ctx["basis"] = q.basis
    system = flow.system(q, curve.control, tau, ctx)
    solve = solver(system.lhs, cons, curve.n_control)
    P = solve(system.rhs)
    if system.multiplier is not None:
        r1, g = system.multiplier
        P1 = solve(r1, homogeneous=True)
        g = g.T.ravel() if g.ndim == 2 else g
        den = g @ P1.T.ravel()
        lam = -(g @ (P - curve.control).T.ravel()) / den if den != 0 else 0.0
        P = P + lam * P1
    return P


# --------------------------------------------------------------------------- redistribution


def redistribute(curve: BSplineCurve, cons: Constraints, samples_per_control: int = 8):
    """Re-parametrise ``curve`` towards uniform speed ``|x'|`` without changing its shape
    beyond the spline approximation error.

    The curve is sampled at parameters equally spaced in *arc length* and refitted by
    least squares at equally spaced *parameters* (same knots), with the run's constraints
    imposed exactly; the new curve has near-constant speed. The shape changes only by the
    fitting error, ``O(h^(p+1))`` for degree ``p``.
    """
    a, b = curve.domain
    n = curve.n_control
    m = samples_per_control * n
    fine = np.linspace(a, b, 16 * m + 1)
    u, w = curve.quadrature()
    # cumulative arc length on the fine grid (trapezoid on the speed, refined grid)
    sp_ = curve.speed(fine)
    s = np.concatenate([[0.0], np.cumsum(0.5 * (sp_[1:] + sp_[:-1]) * np.diff(fine))])
    u_new = np.linspace(a, b, m, endpoint=not curve.closed)
    u_old = np.interp((u_new - a) / (b - a) * s[-1], s, fine)
    X = curve(u_old)
    A = curve.basis_matrix(u_new)
    solve = solver((A.T @ A).tocsr(), cons, n)
    return curve.with_control(solve(A.T @ X))


# --------------------------------------------------------------------------- stepping


@dataclass(frozen=True, eq=False)
class State:
    """A state of a run: time ``t``, the curve, the last step ``dt`` and counters."""

    t: float
    curve: BSplineCurve
    dt: float
    step: int
    rejected: int
    error: float
    velocity: float


def _scale(curve):
    c = curve.control
    return float(np.linalg.norm(c.max(axis=0) - c.min(axis=0))) or 1.0


def time_scale(curve: BSplineCurve, order: int) -> float:
    """``(L / 2 pi)^order``: the time in which a flow of that order changes a curve of
    length ``L`` by its own size."""
    return (curve.length() / (2 * np.pi)) ** order


def _check(P, size0, t, step, curve):
    if not np.all(np.isfinite(P)):
        raise FlowBlowUp(f"the flow produced non-finite control points at t={t:.6g} (step {step})")
    size = float(np.linalg.norm(P.max(axis=0) - P.min(axis=0)))
    if size > TOL.blowup_growth * size0:
        raise FlowBlowUp(f"the curve grew {size / size0:.3g} times its initial size by "
                         f"t={t:.6g} (step {step}): the flow blows up")
    sp_ = curve.with_control(P).speed(curve.quadrature()[0])
    if sp_.min() <= 1e-9 * sp_.max():
        raise FlowBlowUp(f"the parametrisation degenerated (min |x'| / max |x'| = "
                         f"{sp_.min() / sp_.max():.3g}) at t={t:.6g} (step {step})")


def steps(curve: BSplineCurve, flow, *, rtol: float | None = None, dt: float | None = None,
          dt0: float | None = None, t_end: float | None = None, constraints: Constraints | None = None,
          scheme: str = "extrapolated", redistribute_ratio: float | None = None, max_steps: int = 10**6,
          project: bool = True):
    """Yield :class:`State` after every accepted step (the initial state first).

    ``rtol`` sets adaptive steps (local error relative to the curve's size); ``dt`` fixed
    steps. ``t_end`` ends the run exactly there (the last step is shortened). Open curves
    keep their ends (:func:`end_constraints`) unless ``constraints`` are given.
    ``scheme``: ``"extrapolated"`` (order 2, default) or ``"euler"`` (order 1).
    ``redistribute_ratio``: re-parametrise (:func:`redistribute`) when ``max|x'|/min|x'|``
    exceeds it (default ``TOL.speed_ratio``, none for sixth-order flows; ``0`` disables). ``project``: keep the flow's
    exact invariant (:meth:`Flow.invariant`) by projection after each step.
    """
    flow = get_flow(flow)
    if scheme not in ("extrapolated", "euler"):
        raise UsageError(f"scheme must be 'extrapolated' or 'euler', got {scheme!r}")
    if dt is None and rtol is None:
        rtol = TOL.rtol
    cons = end_constraints(curve, flow.order) if constraints is None else constraints
    ratio = redistribute_ratio
    if ratio is None:  # a refit moves third derivatives by more than a sixth-order step does
        ratio = 0 if flow.order == 6 else TOL.speed_ratio
    ctx = flow.prepare(curve)
    inv = flow.invariant(quad_data(curve), ctx) if project else None
    invariant0 = None if inv is None else inv[0]
    size0 = _scale(curve)
    T = time_scale(curve, flow.order)
    tau = dt if dt is not None else (dt0 or 1e-3 * T * (rtol ** 0.5 if rtol else 1))
    t, k, rejected = 0.0, 0, 0
    yield State(t, curve, 0.0, 0, 0, 0.0, 0.0)
    while k < max_steps:
        if t_end is not None and t >= t_end * (1 - 1e-14):
            return
        if tau < 1e-14 * T:  # shrunk by rejections or by accepted steps alike
            raise FlowBlowUp(f"the step size collapsed to {tau:.3g} at t={t:.6g} (step {k}); "
                             "the flow is too stiff or blowing up")
        if t_end is not None:
            tau = min(tau, t_end - t)
        P_new, err = _advance(flow, curve, tau, cons, ctx, scheme, need_error=rtol is not None and dt is None)
        if dt is None and err > rtol:
            rejected += 1
            tau *= max(0.2, 0.9 * math.sqrt(rtol / err))
            continue
        _check(P_new, size0, t + tau, k + 1, curve)
        vel = float(np.abs(P_new - curve.control).max()) / tau
        new = curve.with_control(P_new)
        if ratio:
            sp_ = new.speed(new.quadrature()[0])
            if sp_.max() > ratio * sp_.min():
                new = redistribute(new, cons)
        if invariant0 is not None:
            new = project_invariant(flow, new, invariant0, cons, ctx)
        t += tau
        k += 1
        yield State(t, new, tau, k, rejected, err, vel)
        curve = new
        if dt is None:
            grow = 5.0 if err == 0 else min(5.0, max(0.2, 0.9 * math.sqrt(rtol / err)))
            tau *= grow
    raise FlowBlowUp(f"no end after {max_steps} steps (t={t:.6g})")


def project_invariant(flow, curve, target, cons: Constraints, ctx, iterations: int = 3):
    """Newton projection of the control points onto ``invariant == target`` along the
    invariant's gradient, restricted to displacements allowed by the constraints."""
    P = curve.control
    null = _constraint_filter(cons, curve.n_control)
    for _ in range(iterations):
        value, grad = flow.invariant(quad_data(curve.with_control(P), ctx.get("basis")), ctx)
        g = null(grad)
        gg = float(np.sum(g * g))
        if gg == 0 or abs(value - target) <= 1e-15 * abs(target):
            break
        P = P - (value - target) / gg * g
    return curve.with_control(P)


def _constraint_filter(cons: Constraints, n: int):
    """Projector of an ``(n, 3)`` field onto the null space of the constraint matrix."""
    if cons.count == 0:
        return lambda g: g
    if cons.fixed is not None:
        idx = cons.fixed[0]

        def held(g):
            g = g.copy()
            g[idx] = 0.0
            return g
        return held
    C = cons.C.toarray()
    Q, _ = np.linalg.qr(C.T)

    def proj(g):
        v = g.T.ravel()
        return (v - Q @ (Q.T @ v)).reshape(3, n).T
    return proj


def _advance(flow, curve, tau, cons, ctx, scheme, need_error):
    coarse = euler_step(flow, curve, tau, cons, ctx)
    if scheme == "euler" and not need_error:
        return coarse, 0.0
    half = curve.with_control(euler_step(flow, curve, tau / 2, cons, ctx))
    fine = euler_step(flow, half, tau / 2, cons, ctx)
    err = float(np.abs(fine - coarse).max()) / _scale(curve)
    if not np.isfinite(err):
        err = np.inf
    return (2 * fine - coarse if scheme == "extrapolated" else fine), err


def evolve(curve: BSplineCurve, flow, t_end: float | None = None, *, rtol: float | None = None,
           steady: bool = False, steady_tol: float = 1e-6, dt: float | None = None, **kwargs) -> BSplineCurve:
    """Evolve ``curve`` under ``flow`` (paper id, name or :class:`Flow`) to ``t_end``, or to a
    steady state (``steady=True``: the curve moves less than ``steady_tol`` of its size per
    characteristic time ``(L/2 pi)^order``). Open curves keep their ends.

    ``rtol`` is the local accuracy of adaptive time stepping (default ``TOL.rtol``).
    Raises :class:`~wireframe_fair.errors.FlowBlowUp` instead of returning non-finite curves.
    """
    if t_end is None and not steady:
        raise UsageError("give t_end or steady=True")
    if t_end is not None and t_end < 0:
        raise UsageError(f"t_end must be >= 0, got {t_end}")
    flow = get_flow(flow)
    T = time_scale(curve, flow.order)
    size = _scale(curve)
    state = None
    for state in steps(curve, flow, rtol=rtol, dt=dt, t_end=t_end, **kwargs):
        if steady and state.step and state.velocity * T / size < steady_tol:
            break
    return state.curve
