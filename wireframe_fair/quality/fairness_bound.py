"""How fair a curve can be at all, given what its joins impose.

The acceptance asks that no faired curve be less fair than its input (``int (dk/ds)^2
ds`` does not grow). At a join that must be made G1 the end directions are imposed, and
a curve that is already as fair as it gets (a near-straight edge or a near-arc, with
``int (dk/ds)^2 ds`` at round-off) cannot meet new end directions for free. This module
measures the lower bound, so a report can tell a curve that *had to* get less fair
from one the driver could have done better on.

For a **planar** curve of length ``L`` with tangent angle ``phi(s)`` in its plane
(arc length ``s``), ``k = phi'`` and ``dk/ds = phi''``. Every curve of that plane with
the same end points, the same length and end directions ``phi(0) = alpha``,
``phi(L) = beta`` has

    int (dk/ds)^2 ds  >=  min  int_0^L phi''^2 ds
                          s.t. phi(0) = alpha, phi(L) = beta,
                               int_0^L (cos phi, sin phi) ds = end point - start point

(the length is fixed by the arc length parametrisation itself). :func:`fairest_planar`
solves this problem on ``m + 1`` nodes uniform in ``s``: second differences for
``phi''`` (one-sided at the ends), the trapezoidal rule for its square and for the
end-point conditions, with the *input's own* trapezoidal chord as the target, so that
the input with its own end directions is feasible and costs its own discretised
``int (dk/ds)^2 ds``; Newton on the Karush-Kuhn-Tucker system (two multipliers, sparse),
from the input's angle with the end changes blended in linearly (in :data:`HOMOTOPY`
stages when one step does not converge). The discretisation is second order
(``tests/test_fairness_bound.py`` checks the order on an exact ellipse, a zero bound on
an exact arc, and the quadratic growth of the bound with the turn of an end). The
minimiser found is the one nearest the input; for turns of a few degrees the problem is
close to its linearisation (a quadratic cost under linear conditions: convex, one
minimum).

The measure ``int (dk/ds)^2 ds`` leaves out the curvature jumps at knots, and with jumps
allowed anywhere, arcs joined with G1 (biarcs) would meet any ends and directions at
zero cost. The fairing makes no new curvature jumps (the retouch penalises any change of
the input's own and a forced retouch holds them, :mod:`wireframe_fair.pipeline.retouch`),
so the bound lets the curvature jump only where the faired output has knots that allow
it (``breaks``), and there only by the input's own jump: two arcs of different radii
stay two arcs, a curvature-continuous curve stays curvature-continuous.

Curves leaving their plane are not covered: with torsion, a curve of constant curvature
(``dk/ds = 0``) can meet any end directions, but it is no longer the planar edge the
designer drew.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np

from ..curves import evaluation
from ..curves.quadrature import span_pieces
from . import metrics as M

__all__ = ["planar_frame", "tangent_angles", "signed_end_curvatures", "fairest_planar", "why_less_fair", "assess", "Verdict",
           "REASONS", "NODES", "PLANAR_RTOL", "PLANE_FRACTION"]

#: nodes uniform in arc length (second order: 1.1e-3 relative at 256 on a 3:1 ellipse)
NODES = 256
#: a curve is planar when no sample is farther than this x its length from its plane
PLANAR_RTOL = 1e-8
#: stages in which the end directions are turned when Newton fails to turn them at once
HOMOTOPY = 16
#: with a deviation tolerance, a curve and its end directions within this fraction of it
#: from one plane count as planar (the designer cannot tell them from planar ones)
PLANE_FRACTION = 0.01


def planar_frame(curve, rtol: float = PLANAR_RTOL, samples: int = 401, atol: float = 0.0):
    """``(origin, e1, e2)`` of the plane of ``curve`` (least squares through ``samples``
    points uniform in the parameter), or ``None`` when a sample is farther than
    ``max(rtol x length, atol)`` from it or the curve is straight (no plane to speak of)."""
    p = curve(np.linspace(*curve.domain, samples))
    c = p.mean(axis=0)
    _, sv, vt = np.linalg.svd(p - c, full_matrices=False)
    L = float(np.sum(np.linalg.norm(np.diff(p, axis=0), axis=1)))
    if L <= 0 or sv[1] <= 1e-12 * L * np.sqrt(samples):
        return None
    if float(np.max(np.abs((p - c) @ vt[2]))) > max(rtol * L, atol):
        return None
    return c, vt[0], vt[1]


def tangent_angles(curve, frame, m: int = NODES):
    """``(phi, L)``: the unwrapped tangent angle at ``m + 1`` nodes uniform in arc length
    (in the basis ``frame[1], frame[2]``) and the length."""
    u, s = M.arc_length_params(curve, m + 1)
    d = evaluation.derivatives3(curve, u, 1)[1]
    _, e1, e2 = frame
    return np.unwrap(np.arctan2(d @ e2, d @ e1)), float(s[-1])


def signed_end_curvatures(curve, frame) -> np.ndarray:
    """``(2,)``: the curvature at the start and the end of ``curve``, signed about the
    normal ``e1 x e2`` of ``frame`` (positive turning from ``e1`` to ``e2``)."""
    n = np.cross(frame[1], frame[2])
    k = evaluation.end_curvature_vectors(curve)
    t = np.array([evaluation.derivatives3(curve, np.array([u]), 1)[1][0] for u in curve.domain])
    t /= np.linalg.norm(t, axis=1)[:, None]
    return np.einsum("ij,ij->i", k, np.cross(n, t))


def _angle_near(direction, frame, near: float) -> float:
    _, e1, e2 = frame
    a = float(np.arctan2(np.dot(direction, e2), np.dot(direction, e1)))
    return a + 2.0 * np.pi * np.round((near - a) / (2.0 * np.pi))


def _second_differences(m: int) -> np.ndarray:
    """``(m + 1, m + 1)``: ``h^2 phi''`` at every node, central inside and one-sided
    (second order) at the two ends."""
    D = np.zeros((m + 1, m + 1))
    i = np.arange(1, m)
    D[i, i - 1], D[i, i], D[i, i + 1] = 1.0, -2.0, 1.0
    D[0, :4] = D[-1, ::-1][:4] = (2.0, -5.0, 4.0, -1.0)
    return D


def _cost(phi, D, w, h, offset):
    """Trapezoidal ``int phi''^2 ds``, the second differences less ``offset`` (the
    input's own at its curvature jumps, zero elsewhere)."""
    return float(w @ (D @ phi - offset) ** 2 / h ** 4)


def fairest_planar(curve, start_dir, end_dir, m: int = NODES, frame=None, breaks=(),
                   length: float | None = None, ends=None, curvatures=(None, None)):
    """Lower bound of ``int (dk/ds)^2 ds`` over the curves in the plane of ``curve``
    with its end points (or ``ends`` (2, 3): a faired curve's, where the run closed a gap
    at a join; their components out of the plane are dropped), its length (or
    ``length``: a faired curve whose length the run released) and the directions
    ``start_dir`` at the start and
    ``end_dir`` at the end (unit 3-vectors along the curve; their components out of the
    plane are dropped), curvature-continuous except at the arc-length fractions
    ``breaks``, where the curvature jumps as the input's does (the second differences
    across them count less the input's own: the measure leaves the jumps at knots out,
    and the fairing keeps the input's jumps but makes no new ones): ``(bound, own)``
    where ``own`` is the same discretisation of the input itself, or ``None`` when the
    curve is not planar (:func:`planar_frame`) or Newton does not converge, even turning
    the ends in :data:`HOMOTOPY` stages. ``curvatures``: the signed curvature (about the
    frame's normal ``e1 x e2``) held at the start and the end (G2 joins), or None where
    it is free."""
    frame = planar_frame(curve) if frame is None else frame
    if frame is None:
        return None
    phi0, L = tangent_angles(curve, frame, m)
    h = 1.0 / m                                  # unit length: costs scale as 1 / L^3
    w = np.full(m + 1, h)
    w[[0, -1]] = 0.5 * h
    D = _second_differences(m)
    offset = np.zeros(m + 1)
    for f in breaks:  # rows whose stencil straddles a break: the input's own jump costs nothing
        rows = np.abs(np.arange(m + 1) * h - f) < h
        offset[rows] = (D @ phi0)[rows]
    a, b = _angle_near(start_dir, frame, phi0[0]), _angle_near(end_dir, frame, phi0[-1])
    Lb = L if length is None else float(length)
    # the chord in units of the length: the input's own (trapezoidal) one, so that the
    # input is feasible with its own directions, scaled to the length asked for, plus
    # the exact change of the chord where the ends moved
    target = np.array([w @ np.cos(phi0), w @ np.sin(phi0)]) * (L / Lb)
    if ends is not None:
        moved = np.diff(np.asarray(ends, float), axis=0)[0] - np.diff(curve.end_points(), axis=0)[0]
        target = target + np.array([moved @ frame[1], moved @ frame[2]]) / Lb
    rates = [None if k is None else float(k) * Lb for k in curvatures]  # d phi / d(s / L)
    for stages in (1, HOMOTOPY):
        phi = _newton(phi0, a, b, target, D, w, h, offset, stages, rates)
        if phi is not None:
            return _cost(phi, D, w, h, offset) / Lb ** 3, _cost(phi0, D, w, h, offset) / L ** 3
    return None


def _end_rates(h, m):
    """``(2, m - 1)`` rows on the free angles and ``(2, 2)`` on the end angles of the
    one-sided (second order) ``phi'`` at the start and the end."""
    C, E = np.zeros((2, m - 1)), np.zeros((2, 2))
    C[0, :2], E[0, 0] = np.array([4.0, -1.0]) / (2 * h), -3.0 / (2 * h)
    C[1, -2:], E[1, 1] = np.array([1.0, -4.0]) / (2 * h), 3.0 / (2 * h)
    return C, E


def _newton(phi0, a, b, target, D, w, h, offset, stages, rates=(None, None)):
    """The stationary point of the discrete problem, the end angles moved from the
    input's to ``a``, ``b`` in ``stages`` equal steps (each from the last solution);
    the chord moves to ``target`` in the first; the end rates ``phi'`` held in
    ``rates`` (None: free) move with the angles from the input's own."""
    import scipy.sparse as sp
    import scipy.sparse.linalg as spla

    m = phi0.size - 1
    t = np.linspace(0.0, 1.0, m + 1)
    Ds = sp.csr_matrix(D)
    Q = (2.0 / h ** 4) * (Ds.T @ sp.diags(w) @ Ds).tocsr()
    A, Ab = Q[1:-1, 1:-1], Q[1:-1][:, [0, -1]].toarray()  # Hessian in the free angles
    g_offset = ((2.0 / h ** 4) * (Ds.T @ (w * offset)))[1:-1]  # the offset's part of the gradient
    wi, n = w[1:-1], m - 1
    Cr, Er = _end_rates(h, m)
    held = [e for e in (0, 1) if rates[e] is not None]
    Cr, Er = Cr[held], Er[held]
    own = Cr @ phi0[1:-1] + Er @ phi0[[0, -1]]
    want = np.array([rates[e] for e in held], float)
    lam, mu = np.zeros(2), np.zeros(len(held))
    phi = phi0.copy()
    for k in range(1, stages + 1):
        ends = phi0[[0, -1]] + (k / stages) * (np.array([a, b]) - phi0[[0, -1]])
        phi = phi + (ends[0] - phi[0]) * (1.0 - t) + (ends[1] - phi[-1]) * t
        d = own + (k / stages) * (want - own) - Er @ phi[[0, -1]]
        for _ in range(40):
            x = phi[1:-1]
            c, s = np.cos(x), np.sin(x)
            g = np.r_[w @ np.cos(phi) - target[0], w @ np.sin(phi) - target[1], Cr @ x - d]
            J = np.vstack([-wi * s, wi * c, Cr])
            grad = A @ x + Ab @ phi[[0, -1]] - g_offset
            K = sp.bmat([[A + sp.diags(-lam[0] * wi * c - lam[1] * wi * s), sp.csr_matrix(J.T)],
                         [sp.csr_matrix(J), None]], format="csc")
            with np.errstate(all="ignore"), warnings.catch_warnings():
                warnings.simplefilter("ignore", spla.MatrixRankWarning)  # checked next
                step = spla.spsolve(K, -np.concatenate([grad + J.T @ np.r_[lam, mu], g]))
            if not np.all(np.isfinite(step)):
                return None
            phi[1:-1] += step[:n]
            lam += step[n:n + 2]
            mu += step[n + 2:]
            if np.max(np.abs(step[:n])) < 1e-9 and np.max(np.abs(g)) < 1e-13:
                break
        else:
            return None
    return phi


#: the classes of :func:`why_less_fair`
REASONS = ("extrema only", "tangent breaks", "not planar", "joins leave the plane",
           "no planar solution", "forced in the plane", "not forced")


def _breaks(curve, multiplicity: int):
    """Arc-length fractions of the interior knots of ``curve`` with at least
    ``multiplicity``."""
    k, t, n = curve.degree, np.asarray(curve.knots, float), curve.n_poles
    knots, counts = np.unique(t[k + 1:n], return_counts=True)
    knots = knots[counts >= multiplicity]
    if not knots.size:
        return np.zeros(0)
    grid = np.union1d(span_pieces(curve, 2), knots)
    S = M.cumulative_length(curve, grid)
    return S[np.searchsorted(grid, knots)] / S[-1]


@dataclass(frozen=True)
class Verdict:
    """Why a curve is less fair (one of :data:`REASONS`) and, where the planar bound was
    computed, ``ratio``: its ``int (dk/ds)^2 ds`` over the bound (1 = as fair as any
    curve meeting the same constraints in its plane)."""

    reason: str
    ratio: float | None = None


def why_less_fair(before, after, metrics_before, metrics_after, plane_tol: float = 0.0,
                  g2_ends=(False, False)) -> str:
    """The reason of :func:`assess` alone."""
    return assess(before, after, metrics_before, metrics_after, plane_tol, g2_ends).reason


def assess(before, after, metrics_before, metrics_after, plane_tol: float = 0.0,
           g2_ends=(False, False)) -> Verdict:
    """Why faired curve ``after`` is less fair than its input ``before`` (NurbsData or
    BSplineCurve each; :func:`.metrics.less_fair` true), and its ratio to the bound:

    * ``extrema only``: its ``int (dk/ds)^2 ds`` did not grow, its extrema count did;
    * ``tangent breaks``: the output has interior knots of full multiplicity (its
      tangent may jump there; the bound is over tangent-continuous curves);
    * ``not planar`` / ``joins leave the plane``: the input is farther from its plane
      than ``max(1e-8 x length, plane_tol)``, or the end directions ``after`` meets
      leave that plane by more than ``max(1e-8, plane_tol / length)`` rad (``plane_tol``:
      :data:`PLANE_FRACTION` of the deviation tolerance where the caller knows it);
    * ``forced in the plane``: :func:`fairest_planar` with ``after``'s end points and
      directions (projected into the plane) and length (its curvature jumping, by the
      input's own jump, only where ``after`` has knots of multiplicity >= degree - 1) is
      above what :func:`.metrics.less_fair` allows the input, so *every*
      such curve of the plane with those ends, directions and length is less fair; at
      the ends flagged in ``g2_ends`` (joins made curvature continuous) with ``after``'s
      end curvature as well;
    * ``not forced``: it is not, so a fairer planar curve exists (the driver fell short);
    * ``no planar solution``: the bound did not converge (a near-straight curve whose
      length leaves almost no room to turn an end).
    """
    from ..curves.nurbs import NurbsData

    before, after = (c if isinstance(c, NurbsData) else NurbsData.from_bspline(c)
                     for c in (before, after))

    allowed = M.allowed_curvature_variation(metrics_before)
    if metrics_after.curvature_variation <= allowed:
        return Verdict("extrema only")
    if _breaks(after, after.degree).size:
        return Verdict("tangent breaks")
    frame = planar_frame(before, atol=plane_tol)
    if frame is None:
        return Verdict("not planar")
    d = after.end_directions
    tilt = max(1e-8, plane_tol / max(metrics_after.length, 1e-300))
    if float(np.max(np.abs(d @ np.cross(frame[1], frame[2])))) > tilt:
        return Verdict("joins leave the plane")
    k = signed_end_curvatures(after, frame) if any(g2_ends) else (None, None)
    res = fairest_planar(before, d[0], d[1], frame=frame, length=metrics_after.length,
                         breaks=_breaks(after, max(after.degree - 1, 1)), ends=after.end_points(),
                         curvatures=tuple(k[e] if g2_ends[e] else None for e in (0, 1)))
    if res is None:
        return Verdict("no planar solution")
    ratio = metrics_after.curvature_variation / res[0] if res[0] > 0 else None
    return Verdict("forced in the plane" if res[0] > allowed else "not forced", ratio)
