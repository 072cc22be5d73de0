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

from .bspline import span_breaks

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
        # coef[j, :, i]: x^(j)(start_i) / j!, the span's Taylor coefficients at its start
        # (coordinates before spans: the Horner steps then run along contiguous rows)
        self.coef = np.ascontiguousarray(np.stack([spl(start, j).T / factorial(j) for j in range(k + 1)]))
        self.degree = k

    def __call__(self, u, nder: int = 0) -> list:
        if not 0 <= nder <= 2:
            raise ValueError(f"nder must be 0, 1 or 2, got {nder}")
        u = np.clip(np.atleast_1d(np.asarray(u, dtype=np.float64)), self.lo, self.hi)
        i = np.searchsorted(self.breaks, u, side="right") - 1
        np.clip(i, 0, self.breaks.size - 2, out=i)
        s = u - self.breaks[i]
        top = min(nder, self.degree)
        out = np.empty((top + 1, 3, u.size))
        for a in range(0, u.size, CHUNK):   # temporaries that stay in the cache
            b = min(a + CHUNK, u.size)
            self._horner(i[a:b], s[a:b], out[:, :, a:b])
        return [x.T for x in out] + [np.zeros((u.size, 3)) for _ in range(nder - top)]

    def points(self, u) -> np.ndarray:
        """``(m, 3)`` points at ``u`` (C-contiguous)."""
        return np.ascontiguousarray(self(u)[0])

    def _horner(self, i, s, out):
        k = self.degree
        c = np.take(self.coef, i, axis=2)   # (k + 1, 3, m): each point's span coefficients
        for d in range(out.shape[0]):
            # the d-th derivative's coefficients are j! / (j - d)! c_j, j = k .. d
            acc = out[d]
            np.multiply(c[k], float(factorial(k) // factorial(k - d)), out=acc)
            for j in range(k - 1, d - 1, -1):
                f = factorial(j) // factorial(j - d)
                acc *= s
                acc += c[j] if f == 1 else c[j] * float(f)
