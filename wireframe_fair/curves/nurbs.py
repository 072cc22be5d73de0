"""Exact curve geometry as read from or written to STEP: a (rational) B-spline value.

:class:`NurbsData` is the interchange value between the STEP layer (which converts every
OCCT curve, lines and conics included, to its exact NURBS form) and the numerical layers.
Evaluation: de Boor on the homogeneous poles (scipy's compiled ``BSpline``). Periodic
OCCT curves are stored unperiodised (flat, clamped or not), so ``knots`` is always the
full flat knot vector of length ``n + degree + 1``.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property
from math import comb

import numpy as np
from scipy.interpolate import BSpline as _BSpline

from .bspline import BSplineCurve, basis_functions, find_spans
from .quadrature import span_breaks, span_quadrature

__all__ = ["NurbsData", "basis_matrices", "insert_knots"]


@dataclass(frozen=True, eq=False)
class NurbsData:
    """A NURBS curve: ``C(u) = sum N_i w_i P_i / sum N_i w_i``.

    degree : int; knots : (n + degree + 1,) flat; poles : (n, 3);
    weights : (n,) or None (polynomial); domain : (u0, u1) trimmed parameter range.
    """

    degree: int
    knots: np.ndarray
    poles: np.ndarray
    weights: np.ndarray | None = None
    domain: tuple[float, float] | None = None

    def __post_init__(self):
        t = np.asarray(self.knots, float)
        p = np.asarray(self.poles, float)
        object.__setattr__(self, "knots", t)
        object.__setattr__(self, "poles", p)
        if self.weights is not None:
            w = np.asarray(self.weights, float)
            object.__setattr__(self, "weights", None if np.allclose(w, w[0], rtol=0, atol=0) and w[0] == 1 else w)
        if self.domain is None:
            k, n = self.degree, p.shape[0]
            object.__setattr__(self, "domain", (float(t[k]), float(t[n])))

    # --------------------------------------------------------------- conversion
    @classmethod
    def from_bspline(cls, curve: BSplineCurve) -> "NurbsData":
        """Exact flat (unperiodised) form of a :class:`BSplineCurve`."""
        if not curve.closed:
            return cls(curve.degree, curve.knots, curve.control, None, curve.domain)
        k = curve.degree
        poles = np.vstack([curve.control, curve.control[:k]])
        return cls(k, curve.knots, poles, None, curve.domain)

    def to_bspline(self) -> BSplineCurve:
        """Polynomial curves only: the same curve as an open :class:`BSplineCurve`
        (knots clamped to the domain first)."""
        if self.is_rational:
            raise ValueError("a rational curve has no exact polynomial B-spline form")
        return BSplineCurve(self.knots, self.poles, self.degree, closed=False)

    @property
    def is_rational(self) -> bool:
        return self.weights is not None

    @property
    def n_poles(self) -> int:
        return self.poles.shape[0]

    # --------------------------------------------------------------- evaluation
    def derivatives(self, u, nder: int = 1) -> np.ndarray:
        """``(nder + 1, m, 3)`` points and derivatives, ``nder <= 3``. De Boor's algorithm
        on the homogeneous poles (scipy's compiled ``BSpline``), then the quotient rule
        (Piegl & Tiller A4.2); parameters are clipped to the domain."""
        if nder > 3:
            raise ValueError("NurbsData evaluates up to third derivatives")
        u = self._clip(u)
        w = self.weights
        if w is None:
            spl = self._polynomial()
            return np.stack([spl(u, nu) for nu in range(nder + 1)])
        hom = np.concatenate([self.poles * w[:, None], w[:, None]], axis=1)
        spl = _BSpline.construct_fast(self.knots, hom, self.degree, extrapolate=False)
        A = np.stack([spl(u, nu) for nu in range(nder + 1)])
        return _quotient(A[..., :3], A[..., 3:])

    def __call__(self, u, nu: int = 0) -> np.ndarray:
        """Points or the ``nu``-th derivative at ``u``: ``(m, 3)``; a polynomial curve
        evaluates that derivative alone (the quotient rule of a rational one needs all)."""
        if self.weights is not None or nu > 3:
            return self.derivatives(u, nu)[nu]
        return self._polynomial()(self._clip(u), nu)

    def _clip(self, u) -> np.ndarray:
        return np.clip(np.atleast_1d(np.asarray(u, float)), *self.domain)

    def _polynomial(self) -> _BSpline:
        """scipy's ``BSpline`` of the poles (the curve itself when it is polynomial)."""
        return _BSpline.construct_fast(self.knots, self.poles, self.degree, extrapolate=False)

    def breakpoints(self) -> np.ndarray:
        return span_breaks(self.knots, self.domain)

    def quadrature(self, n_gauss: int | None = None, subdivide: int | None = None):
        """Gauss points and weights over every span; rational spans are subdivided
        (their integrands are not polynomial)."""
        return span_quadrature(self, self.degree + 3 if n_gauss is None else n_gauss,
                               subdivide or (16 if self.is_rational else 1))

    def length(self) -> float:
        u, w = self.quadrature()
        return float(np.sum(w * np.linalg.norm(self(u, 1), axis=1)))

    def sample(self, m: int = 200) -> np.ndarray:
        a, b = self.domain
        return self(np.linspace(a, b, m))

    @cached_property
    def end_jet(self) -> np.ndarray:
        """``(4, 2, 3)`` read-only: points and first three derivatives at the start and
        the end (:meth:`derivatives` at the domain's ends). The value is immutable and
        the graph, the joins and the reports ask for its ends many times."""
        jet = self.derivatives(np.array(self.domain, float), 3)
        jet.setflags(write=False)
        return jet

    @cached_property
    def end_directions(self) -> np.ndarray:
        """``(2, 3)`` read-only unit tangents at start and end, in the curve's sense.

        Robust to a vanishing first derivative (repeated end poles): falls back to the
        second derivative, then to the secant to a point 1e-6 of the domain inside.
        """
        a, b = self.domain
        _, d1, d2, _ = self.end_jet
        scale = max(float(np.linalg.norm(np.ptp(self.poles, axis=0))), 1e-300) / max(b - a, 1e-300)
        out = np.empty((2, 3))
        for i, sign in ((0, 1.0), (1, -1.0)):
            v = d1[i]
            if np.linalg.norm(v) <= 1e-12 * scale:
                v = sign * d2[i]
            if np.linalg.norm(v) <= 1e-12 * scale / max(b - a, 1e-300):
                h = 1e-6 * (b - a)
                p = self(np.array([a, a + h] if i == 0 else [b - h, b]))
                v = p[1] - p[0]
            nv = np.linalg.norm(v)
            out[i] = v / nv if nv > 0 else np.nan
        out.setflags(write=False)
        return out

    @cached_property
    def arc_length(self):
        """The curve's :class:`~.arclength.ArcLength` (default grid): the fit and the
        tolerance tube of one curve both measure along it."""
        from .arclength import ArcLength  # (arclength evaluates NurbsData)

        return ArcLength(self)

    @cached_property
    def sample_box(self) -> np.ndarray:
        """``(2, 3)`` read-only: the box of :meth:`sample` at its default 64 points, the
        wireframe's bounding box per curve."""
        p = self.sample(64)
        box = np.array([p.min(axis=0), p.max(axis=0)])
        box.setflags(write=False)
        return box

    def end_points(self) -> np.ndarray:
        """``(2, 3)``: start and end point."""
        return self.end_jet[0].copy()

    def end_tangents(self) -> np.ndarray:
        """``(2, 3)`` unit tangents at start and end, in the curve's direction."""
        d = self.end_jet[1]
        return d / np.linalg.norm(d, axis=1)[:, None]

    def is_finite(self) -> bool:
        ok = np.all(np.isfinite(self.poles)) and np.all(np.isfinite(self.knots))
        return bool(ok and (self.weights is None or np.all(np.isfinite(self.weights))))


def basis_matrices(curve: NurbsData, u, nder: int) -> np.ndarray:
    """``(nder + 1, m, n)`` dense matrices ``R[j]`` with ``curve(u, j) == R[j] @ poles``.

    With the weights fixed a NURBS is linear in its poles: ``R_i = N_i w_i / W`` and its
    derivatives by the quotient rule (any order; zero above the degree inside a span)."""
    k, n = curve.degree, curve.n_poles
    u = np.clip(np.atleast_1d(np.asarray(u, float)), *curve.domain)
    m = u.size
    spans = find_spans(curve.knots, k, n, u)
    nd = min(nder, k)
    ders = basis_functions(curve.knots, k, u, spans, nd)
    idx = spans[:, None] - k + np.arange(k + 1)[None, :]
    w = np.ones(n) if curve.weights is None else curve.weights
    A = np.zeros((nder + 1, m, n))
    rows = np.repeat(np.arange(m), k + 1)
    for j in range(nd + 1):
        np.add.at(A[j], (rows, idx.ravel()), (ders[:, j, :] * w[idx]).ravel())
    return A if curve.weights is None else _quotient(A, A.sum(axis=2, keepdims=True))


def _quotient(A: np.ndarray, W: np.ndarray) -> np.ndarray:
    """Derivatives of ``A / W`` from those of ``A`` and ``W`` (leading axis: order, ``W``
    broadcasting against ``A``): ``C^(j) = (A^(j) - sum_i binom(j, i) W^(i) C^(j-i)) / W``."""
    out = np.empty(np.broadcast_shapes(A.shape, W.shape))
    for j in range(A.shape[0]):
        acc = A[j].copy()
        for i in range(1, j + 1):
            acc -= comb(j, i) * W[i] * out[j - i]
        out[j] = acc / W[0]
    return out


def insert_knots(curve: NurbsData, per_span: int) -> NurbsData:
    """The same curve with every knot span split into ``per_span`` equal parts (Boehm's
    insertion in homogeneous coordinates: exact, the parametrisation unchanged)."""
    k = curve.degree
    t = np.asarray(curve.knots, float)
    w = np.ones(curve.n_poles) if curve.weights is None else curve.weights
    Pw = np.concatenate([curve.poles * w[:, None], w[:, None]], axis=1)
    br = curve.breakpoints()
    f = np.arange(1, per_span) / per_span
    for x in (br[:-1, None] + np.diff(br)[:, None] * f[None, :]).ravel():
        s = int(np.searchsorted(t, x, side="right")) - 1
        i = np.arange(s - k + 1, s + 1)
        a = ((x - t[i]) / (t[i + k] - t[i]))[:, None]
        Pw = np.concatenate([Pw[:s - k + 1], a * Pw[i] + (1 - a) * Pw[i - 1], Pw[s:]])
        t = np.insert(t, s + 1, x)
    ww = Pw[:, 3]
    return NurbsData(k, t, Pw[:, :3] / ww[:, None], None if curve.weights is None else ww,
                     curve.domain)
