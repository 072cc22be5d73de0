"""Arc length along a NURBS curve and back (:class:`ArcLength`), and the two-sided
deviation between two curves (:func:`deviation`: each one's samples to the other by
Newton from their arc-length-matched parameters)."""

from __future__ import annotations

import numpy as np
from scipy.interpolate import PPoly

from ..errors import UsageError
from .bspline import BSplineCurve, basis_functions, find_spans, row_norms
from .feet import newton_step
from .nurbs import NurbsData
from .quadrature import gauss_legendre

__all__ = ["ArcLength", "UnitSpeed", "deviation", "one_sided_deviation", "newton_distances",
           "span_samples", "derivs_on_span", "as_nurbs"]


def derivs_on_span(g: NurbsData, u: np.ndarray, spans: np.ndarray, nder: int) -> np.ndarray:
    """Like ``NurbsData.derivatives`` but on given spans (left limits at knots)."""
    k = g.degree
    nd = min(nder, k)
    ders = basis_functions(g.knots, k, u, spans, nd)
    idx = spans[:, None] - k + np.arange(k + 1)[None, :]
    w = np.ones(g.n_poles) if g.weights is None else g.weights
    A = np.einsum("qdj,qjc->dqc", ders, np.concatenate([g.poles * w[:, None], w[:, None]], 1)[idx])
    if nd < nder:
        A = np.concatenate([A, np.zeros((nder - nd,) + A.shape[1:])])
    Aw, wt = A[..., :3], A[..., 3:]
    out = np.empty((nder + 1,) + Aw.shape[1:])
    out[0] = Aw[0] / wt[0]
    out[1] = (Aw[1] - wt[1] * out[0]) / wt[0]
    if nder >= 2:
        out[2] = (Aw[2] - 2 * wt[1] * out[1] - wt[2] * out[0]) / wt[0]
    return out


def _hermite(x, y, d0, d1) -> PPoly:
    """Piecewise cubic Hermite interpolant with values ``y`` at ``x`` and, per cell, the
    slope ``d0`` at its start and ``d1`` at its end (a slope may jump at a node)."""
    h = np.diff(x)
    dy = np.diff(y) / h
    c = np.empty((4, h.size))
    c[0] = (d0 + d1 - 2.0 * dy) / h ** 2
    c[1] = (3.0 * dy - 2.0 * d0 - d1) / h
    c[2], c[3] = d0, y[:-1]
    return PPoly.construct_fast(c, x, extrapolate=True)   # x increasing, c finite: as built


def _inverse(x, y, dydx) -> PPoly:
    """scipy's ``CubicHermiteSpline(x, y, dydx)`` (its coefficients, the same operations)
    without its input checks: ``x`` increasing and every value finite, as the table's."""
    dx = np.diff(x)
    slope = np.diff(y) / dx
    t = (dydx[:-1] + dydx[1:] - 2 * slope) / dx
    c = np.stack((t / dx, (slope - dydx[:-1]) / dx - t, dydx[:-1], y[:-1]))
    return PPoly.construct_fast(c, x, extrapolate=True)


class ArcLength:
    """Arc length ``S(u) = int_a^u |C'|`` of a NURBS curve, and an inverse.

    ``S`` is tabulated on a grid (``per_span`` cells per span, at least ``minimum``) by
    6-point Gauss-Legendre per cell and interpolated by the cubic Hermite spline with
    ``dS/du = |C'|`` at the nodes (error ``O(h^4)``, about 1e-12 relative here), so
    ``s_of_u`` is smooth. ``u_of_s`` inverts it (Newton from the Hermite spline of the
    inverse, safeguarded by bisection); the pairs ``(S(u), C(u))`` used by the fits come
    from ``s_of_u``.
    """

    def __init__(self, g: NurbsData, per_span: int = 8, minimum: int = 256):
        self.g = g
        self.grid = span_samples(g, per_span, minimum)
        xg, wg = gauss_legendre(6)
        h = np.diff(self.grid)
        uq = (self.grid[:-1, None] + h[:, None] * xg).ravel()
        cell = (row_norms(g(uq, 1)).reshape(h.size, -1) * wg).sum(axis=1) * h
        # one-sided speeds at the cell ends: at a knot of continuity <= C1 the speed may
        # jump (to 0 next to a zero-length span), and one value per node makes S(u)
        # wrong by whole cells next to it
        start, end = self._end_speeds(g)
        self.speed = np.append(start, end[-1])
        self.table = np.concatenate([[0.0], np.cumsum(cell)])
        self.length = float(self.table[-1])
        self._fwd = _hermite(self.grid, self.table, start, end)
        inc = np.all(np.diff(self.table) > 0) and np.all(self.speed > 1e-12 * self.length)
        inc = inc and np.all(np.isfinite(self.table)) and np.all(np.isfinite(self.grid))
        self._inv = _inverse(self.table, self.grid, 1.0 / self.speed) if inc else None

    def _end_speeds(self, g: NurbsData):
        """``|C'|`` at each cell's start (right limit) and end (left limit). A cell ends on
        the next one's start, on the same span unless that node is a knot: the left limits
        are evaluated there only."""
        a, b = self.grid[:-1], self.grid[1:]
        right = find_spans(g.knots, g.degree, g.n_poles, a)
        left = np.clip(np.searchsorted(g.knots, b, side="left") - 1, g.degree, g.n_poles - 1)
        own = np.append(left[:-1] != right[1:], True)   # b on a knot, or the last node
        # both limits in one evaluation (each point's own operations)
        speed = row_norms(derivs_on_span(g, np.concatenate([a, b[own]]),
                                         np.concatenate([right, left[own]]), 1)[1])
        start = speed[:a.size]
        end = np.append(start[1:], 0.0)
        end[own] = speed[a.size:]
        return start, end

    def s_of_u(self, u) -> np.ndarray:
        """Arc length from the start at parameters ``u``."""
        u = np.clip(np.atleast_1d(np.asarray(u, float)), self.grid[0], self.grid[-1])
        return self._fwd(u)

    def u_of_s(self, s, iterations: int = 30) -> np.ndarray:
        """Parameters ``u`` with ``s_of_u(u) = s`` (``s`` clipped to ``[0, length]``).

        Starts from the Hermite inverse and solves by Newton on ``s_of_u``, safeguarded
        by bisection inside the grid cell holding ``s``: near an end where the speed
        almost vanishes (a degree-13 end whose last poles nearly coincide) the inverse
        spline alone overshoots by whole cells."""
        s = np.clip(np.atleast_1d(np.asarray(s, float)), 0.0, self.length)
        grid, table = self.grid, self.table
        i = np.clip(np.searchsorted(table, s, side="right") - 1, 0, grid.size - 2)
        lo, hi = grid[i].copy(), grid[i + 1].copy()
        u = np.interp(s, table, grid) if self._inv is None else self._inv(s)
        u = np.where((u >= lo) & (u <= hi), u, 0.5 * (lo + hi))
        eps = 1e-15 * (grid[-1] - grid[0])
        done = 4.0 * np.finfo(float).eps * self.length  # s to round-off: converged
        for _ in range(iterations):
            f = self._fwd(u) - s
            if np.all(np.abs(f) <= done):
                break
            lo, hi = np.where(f < 0, u, lo), np.where(f > 0, u, hi)
            with np.errstate(all="ignore"):
                new = u - f / self._fwd(u, 1)
            # closed bracket: a root on a grid node is reached by Newton, not by halving
            new = np.where(np.isfinite(new) & (new >= lo) & (new <= hi), new, 0.5 * (lo + hi))
            step = np.max(np.abs(new - u)) if u.size else 0.0
            u = new
            if step <= eps:
                break
        return u


def span_samples(g: NurbsData, per_span: int, minimum: int) -> np.ndarray:
    """Parameters cutting every span of ``g`` into the same number of equal cells,
    ``per_span`` or more, at least ``minimum`` cells in all (ends included)."""
    br = g.breakpoints()
    cells = max(per_span, -(-minimum // (br.size - 1)))
    frac = np.linspace(0.0, 1.0, cells + 1)[:-1]
    return np.append((br[:-1, None] + np.diff(br)[:, None] * frac).ravel(), br[-1])


def newton_distances(g: NurbsData, q: np.ndarray, u0: np.ndarray, iterations: int,
                     enough: float | None = None) -> np.ndarray:
    """Distances from points ``q`` to ``g`` by Newton on ``(C(u) - q) . C'(u) = 0``
    from ``u0``; the smallest distance over all iterates (an upper bound). With
    ``enough``, the iterations stop once every distance is within it: the largest is then
    above the full result but says the same (within ``enough`` or not): :func:`_screened`."""
    if enough is not None:
        return _screened(g, q, u0, iterations, enough)
    a, b = g.domain
    u = u0.copy()
    best = np.full(q.shape[0], np.inf)
    for it in range(iterations + 1):
        c, d1, d2 = g.derivatives(u, 2)
        r = c - q
        best = np.minimum(best, row_norms(r))
        if it == iterations:
            break
        u_new = newton_step(u, r, d1, d2, (a, b))
        if np.max(np.abs(u_new - u)) <= 1e-13 * (b - a):
            return np.minimum(best, row_norms(g(u_new) - q))
        u = u_new
    return best


def _screened(g: NurbsData, q: np.ndarray, u0: np.ndarray, iterations: int,
              enough: float) -> np.ndarray:
    """:func:`newton_distances` with ``enough``, for the decision alone: a point within
    ``enough`` is not iterated further (Newton goes point by point, so the others take
    the same steps), and a polynomial curve's derivatives are evaluated only at the
    points still iterated. The same decision; the distances above ``enough`` are the
    same to round-off (the convergence test sees only the points still iterated)."""
    a, b = g.domain
    live = np.arange(q.shape[0])
    u, ql = u0.copy(), q
    best = np.full(q.shape[0], np.inf)
    for it in range(iterations + 1):
        if g.is_rational:
            c, d1, d2 = g.derivatives(u, 2)
        else:
            c = g(u)
        r = c - ql
        best[live] = np.minimum(best[live], row_norms(r))
        if it == iterations or np.max(best) <= enough:
            break
        keep = best[live] > enough
        live, u, ql, r = live[keep], u[keep], ql[keep], r[keep]
        if g.is_rational:
            d1, d2 = d1[keep], d2[keep]
        else:
            d1, d2 = g(u, 1), g(u, 2)
        u_new = newton_step(u, r, d1, d2, (a, b))
        if np.max(np.abs(u_new - u)) <= 1e-13 * (b - a):
            best[live] = np.minimum(best[live], row_norms(g(u_new) - ql))
            return best
        u = u_new
    return best


def one_sided_deviation(a: NurbsData, b: NurbsData, la: ArcLength, lb: ArcLength,
               per_span: int, minimum: int, iterations: int, enough: float | None = None) -> float:
    """Largest distance of samples of ``a`` to ``b`` (see :func:`deviation`); ``enough``
    as in :func:`newton_distances`."""
    u = span_samples(a, per_span, minimum)
    frac = la.s_of_u(u) / max(la.length, 1e-300)
    u0 = lb.u_of_s(frac * lb.length)  # the Hermite inverse: a start that slow ends need
    return float(np.max(newton_distances(b, a(u), u0, iterations, enough)))


def deviation(a, b, *, per_span: int = 20, minimum: int = 200, iterations: int = 5) -> float:
    """Two-sided maximum distance between curves ``a`` and ``b``.

    Each curve (:class:`NurbsData` or open :class:`BSplineCurve`) is sampled with
    ``per_span`` points per knot span (at least ``minimum``); every sample is projected
    onto the other curve by Newton iterations started at the parameter of equal
    normalised arc length, keeping the smallest distance seen (a point of the curve, so
    never an under-estimate of the distance to that point's foot). The result is the
    maximum over both directions: a sampled Hausdorff distance.
    """
    ga, gb = as_nurbs(a), as_nurbs(b)
    la, lb = ArcLength(ga), ArcLength(gb)
    return max(one_sided_deviation(ga, gb, la, lb, per_span, minimum, iterations),
               one_sided_deviation(gb, ga, lb, la, per_span, minimum, iterations))


class UnitSpeed:
    """Arc-length stand-in for a curve parametrised by normalised arc length on [0, 1]."""

    grid = table = np.array([0.0, 1.0])
    length = 1.0

    @staticmethod
    def s_of_u(u):
        return np.asarray(u, float)

    @staticmethod
    def u_of_s(s):
        return np.clip(np.asarray(s, float), 0.0, 1.0)


def as_nurbs(c) -> NurbsData:
    if isinstance(c, NurbsData):
        return c
    if isinstance(c, BSplineCurve):
        return NurbsData.from_bspline(c)
    raise UsageError(f"expected NurbsData or BSplineCurve, got {type(c).__name__}")
