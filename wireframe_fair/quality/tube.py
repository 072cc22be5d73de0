"""The tolerance tube of a faired curve: the dense polyline of its input it is measured
against, and the distances of a curve's samples to it (a KD-tree's nearest vertex,
refined to the two neighbouring segments)."""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from .. import jit
from ..curves.bspline import BSplineCurve, KnotCache, row_norms
from ..curves.nurbs import NurbsData
from . import tube_kernels

__all__ = ["reference", "deviation", "tube_params", "sample_matrix", "distances", "point_distances", "surely_within",
           "sure_bounds", "distances_above", "refine_to_segments", "Tube", "TubeBounds", "spacing",
           "REFERENCE_MAX"]

#: most points of the dense input polyline of the tolerance tube (:func:`reference`)
REFERENCE_MAX = 100000


def reference(geometry: NurbsData, m: int = 4000, tol: float | None = None, polygon=None,
              evaluate=None):
    """The dense input polyline the tube is measured against: at least ``m`` points
    uniform in arc length, at most ``tol / 8`` apart (up to :data:`REFERENCE_MAX`).
    Uniform in arc length, not in the parameter: where the parametric speed varies a lot
    (a digitised curve's interpolant), parameter-uniform chords cut corners by more than
    the tolerance (docs/fairing.md "The tolerance is a bound").

    ``polygon``: ``(u, points)`` of the input at increasing parameters from end to end,
    whose chords then stand for the arc length instead of the exact table
    (:class:`.arclength.ArcLength`: Gauss speeds and a Newton inverse). For a noisy input,
    whose table serves nothing else and whose polyline needs only to be dense and about
    uniform: the noise test's samples (:func:`.denoise.noise_samples`, 24 per span) put
    its points within a few per cent of uniform (docs/performance.md). ``evaluate``:
    ``geometry``'s points at parameters by another evaluation (the one that gave the
    polygon), else ``geometry`` itself."""
    if polygon is None:
        arc = geometry.arc_length
        length = arc.length
    else:
        u, x = polygon
        table = np.concatenate([[0.0], np.cumsum(row_norms(np.diff(x, axis=0)))])
        length = float(table[-1])
    if tol is not None and length > 0:
        m = int(min(max(m, np.ceil(8.0 * length / tol)), REFERENCE_MAX))
    s = np.linspace(0.0, length, m)
    pts = (geometry if evaluate is None else evaluate)(arc.u_of_s(s) if polygon is None else np.interp(s, table, u))
    if polygon is None:
        return cKDTree(pts), pts
    # a noisy input's tree, queried by a few checks only: built by sliding midpoints, in
    # about half the time, with the same nearest vertices (exact ties aside); a tree the
    # flow queries every step stays balanced (faster queries of points off the curve)
    return cKDTree(pts, balanced_tree=False, compact_nodes=False), pts


def deviation(curve: BSplineCurve, ref, m: int | None = None) -> float:
    """Max distance of ``curve`` samples to the input polyline (dense, refined to the
    two neighbouring segments): the in-loop measure of the tolerance tube."""
    u = tube_params(curve) if m is None else np.linspace(*curve.domain, m)
    return float(distances(curve, ref, u).max())


def surely_within(curve: BSplineCurve, ref, u, limit: float, stride: int = 8) -> bool:
    """True when every distance :func:`distances` gives at ``curve(u)`` is surely at most
    ``limit``, from the nearest vertices of every ``stride``-th point alone (False: not
    decided, measure). A computed distance is at most its point's distance to the
    nearest vertex, which is 1-Lipschitz: at most an anchor's plus the way to it (with a
    margin far above the round-off of both)."""
    _, bound = sure_bounds(curve, ref, u, stride)
    return bool(bound.size) and bool(bound.max() <= limit)


def sure_bounds(curve: BSplineCurve, ref, u, stride: int = 8, points=None):
    """``(curve(u), bounds)``: for each point an upper bound of its :func:`distances`
    value (:func:`surely_within`'s: an anchor's nearest-vertex distance plus the way to
    it, with a relative margin of 1e-9). ``points``: ``curve(u)`` when already
    evaluated (or evaluated otherwise, e.g. span by span: the bounds and distances are
    then those of these points)."""
    tree, _ = ref
    p = curve(u) if points is None else points
    if not len(p):
        return p, np.zeros(0)
    anchor = np.arange(len(p)) // stride
    d, _ = tree.query(p[::stride])
    return p, (d[anchor] + row_norms(p - p[anchor * stride])) * (1.0 + 1e-9)


def distances_above(curve: BSplineCurve, ref, u, floor: float, known=None) -> np.ndarray:
    """:func:`distances` where they may exceed ``floor``; elsewhere a sure bound at most
    ``floor`` (:func:`sure_bounds`, or ``known``, its result for the same ``u``). A
    caller that compares the distances only with ``floor`` or more (their maximum, the
    points beyond) decides as with all of them measured, at a fraction of the queries."""
    p, bound = sure_bounds(curve, ref, u) if known is None else known
    out = bound.copy()
    far = np.nonzero(bound > floor)[0]
    if far.size:
        out[far] = point_distances(p[far], ref)
    return out


def tube_params(curve: BSplineCurve) -> np.ndarray:
    """Parameters where the flow checks a curve's tube: at least 200, 6 per control point."""
    return np.linspace(*curve.domain, max(200, 6 * curve.n_control))


def sample_matrix(curve: BSplineCurve):
    """``B`` with ``B @ control`` the curve's points at :func:`tube_params`, where the
    flow measures its tube (sparse: the stacked step measures every curve at once),
    once per knot vector."""
    return _samples(curve)


_samples = KnotCache(lambda curve: curve.basis_matrix(tube_params(curve)))


def distances(curve: BSplineCurve, ref, u, compiled: bool = False) -> np.ndarray:
    """Distance of ``curve(u)`` to the dense input polyline ``ref`` (``compiled``: as
    :func:`refine_to_segments`)."""
    return point_distances(curve(u), ref, compiled)


def point_distances(p: np.ndarray, ref, compiled: bool = False) -> np.ndarray:
    """Distance of points ``p (m, 3)`` to the dense input polyline ``ref``."""
    tree, pts = ref
    d, i = tree.query(p)
    return refine_to_segments(p, pts, i, d, 0, len(pts) - 1, compiled)


def refine_to_segments(p, pts, i, best, lo, hi, compiled: bool = False) -> np.ndarray:
    """Distances of points ``p`` to a polyline ``pts`` whose nearest vertex to each is
    ``pts[i]`` (at distance ``best``): the smaller of that and the distances to the two
    segments at ``pts[i]`` (vertex indices kept within ``[lo, hi]``, each point's own
    polyline). ``compiled``: by :mod:`.tube_kernels`' loop as machine code (the same
    values; for runs that load numba anyway)."""
    if compiled:
        return jit.compiled(tube_kernels).refine(p, pts, i, best, np.atleast_1d(lo).astype(np.int64),
                                                 np.atleast_1d(hi).astype(np.int64))
    vertex = pts[i]
    d = p - vertex
    for j in (np.maximum(i - 1, lo), np.minimum(i + 1, hi)):
        seg = pts[j] - vertex
        s = np.clip(_along(np.einsum("qc,qc->q", d, seg), np.einsum("qc,qc->q", seg, seg)), 0, 1)
        best = np.minimum(best, row_norms(d - s[:, None] * seg))
    return best


def _along(dot: np.ndarray, ss: np.ndarray) -> np.ndarray:
    """``dot / ss``, 0 where the segment is a point (``ss`` 0): the division unmasked
    (numpy's masked loop is the slower one), the zeros set after."""
    point = ss == 0
    if not point.any():
        return dot / ss
    with np.errstate(divide="ignore", invalid="ignore"):
        q = dot / ss
    q[point] = 0.0
    return q


class Tube:
    """The tolerance tubes of a stack's curves: distances of sample points to each
    curve's own dense input polyline (its KD-tree, refined to the two neighbouring
    segments), every curve at once but for the tree queries."""

    def __init__(self, refs, compiled: bool = False):
        """``refs``: per curve ``(cKDTree, points (m, 3))`` of its input; ``compiled``:
        the refinement as machine code (:func:`refine_to_segments`)."""
        self.compiled = compiled
        self.trees = [t for t, _ in refs]
        self.points = np.vstack([p for _, p in refs]) if refs else np.zeros((0, 3))
        offsets = np.concatenate([[0], np.cumsum([len(p) for _, p in refs])]).astype(np.int64)
        self.starts, self.ends = offsets[:-1], offsets[1:]

    def subset(self, curves) -> "Tube":
        """The tubes of ``curves`` (positions in this one), sharing its points: a run
        builds the tube of all its curves once and one for each active set from it."""
        out = Tube([], self.compiled)
        c = np.asarray(curves, np.int64)
        out.trees = [self.trees[k] for k in c]
        out.points, out.starts, out.ends = self.points, self.starts[c], self.ends[c]
        return out

    def distances(self, p: np.ndarray, point_curve: np.ndarray) -> np.ndarray:
        """Distance of each point ``p (m, 3)`` (of curve ``point_curve``) to its input."""
        best = np.empty(len(p))
        i = np.empty(len(p), np.int64)
        bounds = np.searchsorted(point_curve, np.arange(len(self.trees) + 1))
        for c, tree in enumerate(self.trees):
            a, b = bounds[c], bounds[c + 1]
            if b > a:
                best[a:b], i[a:b] = tree.query(p[a:b])
        lo, hi = self.starts[point_curve], self.ends[point_curve] - 1
        return refine_to_segments(p, self.points, i + lo, best, lo, hi, self.compiled)

    def deviations(self, st, P: np.ndarray, curves=None) -> np.ndarray:
        """Largest distance of each curve of the stack ``st`` (a :class:`.flows.stack.Stack`,
        control points ``P (N, 3)``) to its input, at its sample points: ``(C,)``; only
        for the stack's ``curves`` (positions) when given, the others left 0."""
        p, pc = st.sample_B @ P, st.sample_curve
        if curves is not None:
            keep = np.isin(pc, np.asarray(curves, np.int64))
            p, pc = p[keep], pc[keep]
        out = np.zeros(len(self.trees))
        np.maximum.at(out, pc, self.distances(p, pc))
        return out


def spacing(ref) -> float:
    """The longest segment of a reference polyline ``ref``: the tube's computed distance
    (the nearest vertex, refined to its two segments) is at most half of it above the
    distance to the polyline."""
    d = np.diff(ref[1], axis=0)
    return float(np.sqrt(np.max(np.einsum("ij,ij->i", d, d)))) if len(d) else 0.0


class TubeBounds:
    """Sure upper bounds of the faired curves' distances to their tubes, so that a step
    that surely stays inside needs no query. A B-spline's points are convex
    combinations of its poles, so moving each pole by at most ``D`` moves each point by
    at most ``D``, and its distance to the polyline (1-Lipschitz) by at most ``D``."""

    def __init__(self):
        self._known = {}  # curve index -> (curve, bound on its distance to the polyline)
        self._half = {}   # curve index -> half its polyline's longest segment
        self._measured = {}  # curve index -> (curve, its deviation), the last measured

    def record(self, i: int, curve, bound: float):
        """``curve`` (curve ``i``'s state) is at most ``bound`` from its polyline: a
        computed tube deviation, or a bound from :meth:`bound`."""
        self._known[i] = (curve, float(bound))

    def bound(self, i: int, curve) -> float | None:
        """An upper bound of the polyline distance of ``curve`` (a state of curve ``i``),
        or None when no state of it with the same knots is recorded."""
        b = self.bounds([i], [curve], [curve.control])[0]
        return None if np.isnan(b) else float(b)

    def bounds(self, indices, curves, controls) -> np.ndarray:
        """:meth:`bound` of new poles ``controls`` of the curves ``indices`` (states
        ``curves`` of the same knots), all at once: NaN where none is known."""
        out = np.full(len(indices), np.nan)
        recs = [self._known.get(i) for i in indices]
        ok = [k for k, (r, c) in enumerate(zip(recs, curves)) if r is not None
              and (r[0].knots is c.knots or np.array_equal(r[0].knots, c.knots))]
        if ok:
            d = np.vstack([controls[k] for k in ok]) - np.vstack([recs[k][0].control for k in ok])
            starts = np.concatenate([[0], np.cumsum([len(controls[k]) for k in ok])[:-1]])
            far = np.sqrt(np.maximum.reduceat(np.einsum("ij,ij->i", d, d), starts))
            out[ok] = np.array([recs[k][1] for k in ok]) + far
        return out

    def inside_all(self, indices, refs, bounds: np.ndarray, limit: float) -> np.ndarray:
        """:meth:`inside` of every curve ``indices`` (polylines ``refs``, :meth:`bounds`)."""
        for i, ref in zip(indices, refs):
            if i not in self._half:
                self._half[i] = 0.5 * spacing(ref)
        half = np.array([self._half[i] for i in indices])
        with np.errstate(invalid="ignore"):  # (NaN: no bound, not inside)
            return bounds + half <= limit * (1.0 - 1e-9)

    def inside(self, i: int, ref, bound: float | None, limit: float) -> bool:
        """Whether a state of curve ``i`` within ``bound`` of its polyline ``ref`` has a
        computed tube deviation surely at most ``limit`` (round-off aside)."""
        return bound is not None and bool(self.inside_all([i], [ref], np.array([bound]), limit)[0])

    def exceeds(self, i: int, curve, ref, limit: float) -> bool:
        """``deviation(curve, ref) > limit`` for a state of curve ``i``, without the query
        where the recorded bound says it surely does not."""
        return not self.inside(i, ref, self.bound(i, curve), limit) and self.deviation(i, curve, ref) > limit

    def deviation(self, i: int, curve, ref) -> float:
        """``deviation(curve, ref)`` for a state of curve ``i``, measured once per state
        (the last check of a run's final projection and its report measure the same)."""
        rec = self._measured.get(i)
        if rec is None or rec[0] is not curve:
            rec = self._measured[i] = (curve, deviation(curve, ref))
        return rec[1]
