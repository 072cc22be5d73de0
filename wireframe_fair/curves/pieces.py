"""A polynomial B-spline's spans as polynomials: its points and first derivatives at
many parameters for a few array operations per degree.

De Boor's evaluation (scipy's compiled ``BSpline``) rebuilds the basis at every point and
for every derivative order; a curve evaluated at tens of thousands of points (a noisy
input's 24 curvature samples per span, its tube polyline, a fit's foot points) pays
that per point. :class:`SpanPolynomials` takes each span's Taylor coefficients at its
start once (de Boor at one point per span and order) and evaluates by Horner's rule.
The values are de Boor's to round-off, not bit for bit: for what compares them with
tolerances far above it (noise tests, tube decisions, Newton starts).
"""

from __future__ import annotations

from math import factorial

import numpy as np
from scipy.interpolate import BSpline as _BSpline

from .bspline import cross, row_norms
from .quadrature import span_breaks

__all__ = ["SpanPolynomials", "CHUNK"]

#: points evaluated at once (their temporaries stay in the cache)
CHUNK = 4096


class SpanPolynomials:
    """``poly(u, nder)``: ``[x, x', ..., x^(nder)]`` (``(m, 3)`` each, ``nder <= 2``) of an
    open polynomial curve (a :class:`.bspline.BSplineCurve` or a non-rational
    :class:`.nurbs.NurbsData`), parameters clipped to its domain, each span's values
    from its right (the spans of de Boor's evaluation)."""

    __slots__ = ("breaks", "coef", "degree", "lo", "hi")

    def __init__(self, curve):
        if getattr(curve, "closed", False) or getattr(curve, "weights", None) is not None:
            raise ValueError("SpanPolynomials takes open polynomial curves")
        k = int(curve.degree)
        t = np.ascontiguousarray(curve.knots, dtype=np.float64)
        c = getattr(curve, "control", None)
        c = np.ascontiguousarray(curve.poles if c is None else c, dtype=np.float64)
        self.lo, self.hi = (float(x) for x in curve.domain)
        self.breaks = span_breaks(t, (self.lo, self.hi))
        spl = _BSpline.construct_fast(t, c, k, extrapolate=False)
        start = self.breaks[:-1]
        # c[j, :, i]: x^(j)(start_i) / j!, the span's Taylor coefficients at its start
        # (coordinates before spans: the Horner steps then run along contiguous rows)
        c = np.stack([spl(start, j).T / factorial(j) for j in range(k + 1)])
        self.coef = np.ascontiguousarray(c)
        self.degree = k

    def __call__(self, u, nder: int = 0) -> list:
        if not 0 <= nder <= 2:
            raise ValueError(f"nder must be 0, 1 or 2, got {nder}")
        top = min(nder, self.degree)
        out = self._eval(u, range(top + 1))
        m = out.shape[2]
        return [x.T for x in out] + [np.zeros((m, 3)) for _ in range(nder - top)]

    def points(self, u) -> np.ndarray:
        """``(m, 3)`` points at ``u`` (C-contiguous)."""
        return np.ascontiguousarray(self._eval(u, (0,))[0].T)

    def derivative(self, u, d: int) -> np.ndarray:
        """``(m, 3)``: the ``d``-th derivative alone (``d <= 2``)."""
        if d > self.degree:
            return np.zeros((np.atleast_1d(u).size, 3))
        return self._eval(u, (d,))[0].T

    def points_and_curvature(self, u=None, per_span: int | None = None):
        """``(points (m, 3), curvature (m,))`` at ``u``: ``|x' x x''| / |x'|^3`` from the
        coordinate rows (NaN where ``x' = 0``). Or, with ``per_span`` instead, at every
        span cut into that many equal pieces, end to end (``split_spans(breaks,
        per_span)``): there each order is one product of the spans' scaled coefficients
        with the pieces' powers."""
        rows = self._eval(u, range(min(self.degree, 2) + 1)) if per_span is None else self._pieces(per_span)
        x, d1, d2 = rows if self.degree >= 2 else (*rows, None)
        if d2 is None:
            return x.T, np.where(np.any(d1 != 0, axis=0), 0.0, np.nan)
        sp = row_norms(d1.T)
        with np.errstate(divide="ignore", invalid="ignore"):
            k = row_norms(cross(d1.T, d2.T)) / (sp * sp * sp)
        k[sp == 0] = np.nan
        return x.T, k

    def _pieces(self, per_span: int) -> np.ndarray:
        """``(orders, 3, S per_span + 1)``: orders 0 .. min(degree, 2) at the pieces'
        ends, from the span starts: ``x^(d)(b + h f) = sum_j j! / (j - d)! c_j h^(j - d)
        f^(j - d)``, the last point the last span's end (``f = 1``)."""
        k, h = self.degree, np.diff(self.breaks)
        f = np.linspace(0.0, 1.0, per_span + 1)[:-1]
        orders = min(k, 2) + 1
        out = np.empty((orders, 3, h.size * per_span + 1))
        for d in range(orders):
            p = np.arange(k + 1 - d)                                   # powers of f
            fac = np.array([factorial(j) // factorial(j - d) for j in range(d, k + 1)], float)
            cs = self.coef[d:] * (fac[:, None] * h[None, :] ** p[:, None])[:, None, :]   # (p, 3, S)
            out[d, :, :-1] = np.tensordot(cs, f[None, :] ** p[:, None], axes=(0, 0)).reshape(3, -1)
            out[d, :, -1] = cs[:, :, -1].sum(axis=0)
        return out

    def spans(self, u) -> np.ndarray:
        """Index of the span holding each of ``u`` (clipped to the domain; a break
        belongs to the span on its right, the last break to the last span): for
        increasing ``u`` by counting, else by bisection."""
        n = self.breaks.size - 2
        if u.size > n and (u.size < 2 or bool(np.all(u[1:] >= u[:-1]))):
            # #breaks <= u, less one: the points below each break, counted
            below = np.searchsorted(u, self.breaks, side="left")
            i = np.cumsum(np.bincount(below, minlength=u.size + 1)[:u.size]) - 1
        else:
            i = np.searchsorted(self.breaks, u, side="right") - 1
        return np.clip(i, 0, n, out=i)

    def _eval(self, u, orders) -> np.ndarray:
        """``(len(orders), 3, m)``: the given derivative orders at ``u``."""
        u = np.clip(np.atleast_1d(np.asarray(u, dtype=np.float64)), self.lo, self.hi)
        i = self.spans(u)
        s = u - self.breaks[i]
        k = self.degree
        out = np.empty((len(orders), 3, u.size))
        for a in range(0, u.size, CHUNK):   # temporaries that stay in the cache
            b = min(a + CHUNK, u.size)
            c = np.take(self.coef, i[a:b], axis=2)   # (k + 1, 3, b - a)
            for row, d in enumerate(orders):
                # Horner on the d-th derivative's coefficients j! / (j - d)! c_j, j = k .. d
                acc = out[row, :, a:b]
                np.multiply(c[k], float(factorial(k) // factorial(k - d)), out=acc)
                for j in range(k - 1, d - 1, -1):
                    f = factorial(j) // factorial(j - d)
                    acc *= s[a:b]
                    acc += c[j] if f == 1 else c[j] * float(f)
        return out
