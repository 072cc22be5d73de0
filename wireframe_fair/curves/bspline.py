"""B-spline space curves: one immutable value type, vectorised evaluation, factories.

Conventions (fixed throughout the package):

* control points ``control`` are ``(n, 3) float64``;
* ``knots`` is the full knot vector used for evaluation (scipy's ``t``): clamped curves
  have end multiplicity ``degree + 1`` and ``len(knots) == n + degree + 1``; closed
  (periodic) curves store the periodically extended vector of length ``n + 2 degree + 1``
  whose breakpoints ``knots[degree : n + degree + 1]`` span one period, and their control
  points are used cyclically;
* parameters ``u`` come first on every array axis; indices are ``int64``.

The basis routines follow Piegl & Tiller, *The NURBS Book*, algorithms A2.1-A2.3, written
for many parameters at once.
"""

from __future__ import annotations

import functools

import numpy as np
import scipy.sparse as sp
from scipy.interpolate import BSpline as _BSpline
import scipy.sparse.linalg as spla

from .quadrature import gauss_rule

__all__ = ["BSplineCurve", "basis_functions", "find_spans", "uniform_clamped_knots",
           "end_indices", "control_size", "control_sizes", "outgoing", "cross", "row_norms", "interpolate_points",
           "least_squares_points", "KnotCache"]


# --------------------------------------------------------------------------- basis


def find_spans(t: np.ndarray, k: int, n_basis: int, x: np.ndarray) -> np.ndarray:
    """Knot span index ``i`` with ``t[i] <= x < t[i+1]`` (last span closed), ``k <= i < n``."""
    i = np.searchsorted(t, x, side="right") - 1
    return np.clip(i, k, n_basis - 1).astype(np.int64)


def basis_functions(t: np.ndarray, k: int, x: np.ndarray, spans: np.ndarray, nder: int):
    """Non-zero basis functions and derivatives at many parameters.

    Returns ``ders`` of shape ``(m, nder + 1, k + 1)``: ``ders[q, d, j]`` is the ``d``-th
    derivative of basis function ``spans[q] - k + j`` at ``x[q]`` (NURBS Book A2.3). The
    tables are held with the parameters last, so that every step of the recurrence
    works on contiguous rows.
    """
    x = np.asarray(x, dtype=float)
    m = x.shape[0]
    ndu = np.zeros((k + 1, k + 1, m))
    ndu[0, 0] = 1.0
    left = np.zeros((k + 1, m))
    right = np.zeros((k + 1, m))
    # every knot difference at once (one gather each side): left[j] = x - t[span + 1 - j],
    # right[j] = t[span + j] - x, the same differences as one j at a time
    left[1:] = x - t[spans[None, :] + (1 - np.arange(1, k + 1))[:, None]]
    right[1:] = t[spans[None, :] + np.arange(1, k + 1)[:, None]] - x
    _triangle(ndu, left, right, k, np.divide)
    lower = _lower(k)
    safe = bool(np.any(ndu[lower[0], lower[1]] == 0.0))   # a zero knot difference (rare):
    if safe:                                               # its quotients are 0, as A2.2's
        _triangle(ndu, left, right, k, _divided)
    ders = np.zeros((nder + 1, k + 1, m))
    ders[0] = ndu[:, k]
    if nder == 0:
        return np.ascontiguousarray(ders.transpose(2, 0, 1))
    if nder == 1:
        # A2.3 at d = 1 for every r at once (its a-table is e_0, no inner j loop):
        # r >= 1 adds ndu[r-1, k-1] / ndu[k, r-1], r <= k-1 adds -ndu[r, k-1] / ndu[k, r]
        ones = np.ones((k, m))
        div = _divided if safe else np.divide   # ndu[k, :k]: in the triangle checked above
        with np.errstate(divide="ignore", invalid="ignore"):
            up = div(ones, ndu[k, :k]) * ndu[:k, k - 1]
            down = div(-ones, ndu[k, :k]) * ndu[:k, k - 1]
        ders[1, 0] = np.zeros(m) + down[0]
        ders[1, 1:k] = up[:k - 1] + down[1:k]
        ders[1, k] = up[k - 1]
        ders[1] *= float(k)
        return np.ascontiguousarray(ders.transpose(2, 0, 1))
    a = np.zeros((2, k + 1, m))
    for r in range(k + 1):
        s1, s2 = 0, 1
        a[0] = 0.0
        a[0, 0] = 1.0
        for d in range(1, nder + 1):
            dd = np.zeros(m)
            rk, pk = r - d, k - d
            if r >= d:
                a[s2, 0] = _safe_div(a[s1, 0], ndu[pk + 1, rk])
                dd = a[s2, 0] * ndu[rk, pk]
            j1 = 1 if rk >= -1 else -rk
            j2 = d - 1 if r - 1 <= pk else k - r
            for j in range(j1, j2 + 1):
                a[s2, j] = _safe_div(a[s1, j] - a[s1, j - 1], ndu[pk + 1, rk + j])
                dd = dd + a[s2, j] * ndu[rk + j, pk]
            if r <= pk:
                a[s2, d] = _safe_div(-a[s1, d - 1], ndu[pk + 1, r])
                dd = dd + a[s2, d] * ndu[r, pk]
            ders[d, r] = dd
            s1, s2 = s2, s1
    fac = float(k)
    for d in range(1, nder + 1):
        ders[d] *= fac
        fac *= k - d
    return np.ascontiguousarray(ders.transpose(2, 0, 1))


def _triangle(ndu, left, right, k: int, divide):
    """A2.2's table ``ndu`` (``(k + 1, k + 1, m)``, ``ndu[0, 0] = 1``) from the knot
    differences ``left``, ``right``, with ``divide`` for its quotients (numpy's, or
    :func:`_divided` where a knot difference is 0). The inner loop over r at once: its
    divisions do not depend on the running sum, which is then the products shifted by
    one (the same operations; the first row's sum 0 + R[0] temp[0] and the last one's
    L[j-1] temp[j-1]); the knot differences ``R + L`` fill the strict lower triangle."""
    with np.errstate(divide="ignore", invalid="ignore"):
        for j in range(1, k + 1):
            R, L = right[1:j + 1], left[j:0:-1]            # right[r + 1], left[j - r]
            ndu[j, :j] = R + L
            temp = divide(ndu[:j, j - 1], ndu[j, :j])
            Lt = L * temp
            Rt = R * temp
            ndu[0, j] = Rt[0] + 0.0
            ndu[1:j, j] = Lt[:j - 1] + Rt[1:]
            ndu[j, j] = Lt[j - 1]


@functools.lru_cache(maxsize=None)
def _lower(k: int):
    """The strict lower triangle of a ``(k + 1, k + 1)`` table (where A2.2 keeps its knot
    differences), read-only, once per degree."""
    out = np.tril_indices(k + 1, -1)
    for x in out:
        x.setflags(write=False)
    return out


def cross(a, b):
    """Row-wise cross product of ``(m, 3)`` arrays: ``np.cross``'s products and
    differences without its axis handling (complex-step safe, and compiled by
    :mod:`wireframe_fair.jit` where a kernel module calls it)."""
    a0, a1, a2 = a[:, 0], a[:, 1], a[:, 2]
    b0, b1, b2 = b[:, 0], b[:, 1], b[:, 2]
    c0, c1, c2 = a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0
    out = np.empty((c0.shape[0], 3), c0.dtype)
    out[:, 0], out[:, 1], out[:, 2] = c0, c1, c2
    return out


class KnotCache:
    """``make(curve, *extra)`` for values that depend on a curve's knot vector alone
    (with its degree, pole count, closedness and the ``extra`` arguments), computed
    once per knot vector: many curves of a part share one. Holds at most ``size``
    values, then starts afresh."""

    def __init__(self, make, size: int = 4096):
        self._make, self._size, self._values = make, int(size), {}

    def __call__(self, curve: "BSplineCurve", *extra):
        key = (curve.degree, curve.closed, curve.n_control, *extra, curve.knots.tobytes())
        value = self._values.get(key)
        if value is None:
            if len(self._values) > self._size:
                self._values.clear()
            value = self._values[key] = self._make(curve, *extra)
        return value


def row_norms(x: np.ndarray) -> np.ndarray:
    """Euclidean norms of the rows of an ``(m, c)`` array: the values of
    ``np.linalg.norm(x, axis=1)`` (the same sum of squares, left to right, and root),
    from column operations instead of a reduction over the short last axis."""
    x = np.asarray(x, float)
    acc = x[:, 0] * x[:, 0]
    for c in range(1, x.shape[1]):
        acc = acc + x[:, c] * x[:, c]
    return np.sqrt(acc)


def _divided(a, b):
    """``a / b``, 0 where ``b`` is 0 (the division unmasked, then the zeros set: a
    ``where`` mask makes numpy run its slower masked loop), inside the caller's
    ``np.errstate`` (one context for a whole loop)."""
    q = a / b
    zero = b == 0
    if zero.any():
        q[zero] = 0.0
    return q


def _safe_div(a, b):
    """:func:`_divided` with its own ``np.errstate``."""
    with np.errstate(divide="ignore", invalid="ignore"):
        return _divided(a, b)


# --------------------------------------------------------------------------- curve


class BSplineCurve:
    """An immutable B-spline space curve ``x(u) = sum_i N_i(u) P_i``.

    Parameters
    ----------
    knots : (n + degree + 1,) array for open curves (clamped), or the periodically
        extended vector of length ``n + 2 degree + 1`` for closed curves.
    control : (n, 3) control points.
    degree : polynomial degree, ``>= 2`` for use with the flows (default 3).
    closed : periodic curve; control points are used cyclically.
    """

    __slots__ = ("_t", "_c", "_k", "_closed")

    def __init__(self, knots, control, degree: int = 3, closed: bool = False):
        t, c, k = _checked(knots, control, degree, closed)
        self._t, self._c, self._k, self._closed = t, c, k, bool(closed)

    @classmethod
    def construct_fast(cls, knots, control, degree, closed):
        """Skip validation (for internal results that are valid by construction)."""
        self = object.__new__(cls)
        t = np.asarray(knots, dtype=np.float64)
        c = np.asarray(control, dtype=np.float64)
        self._t, self._c, self._k, self._closed = t, c, int(degree), bool(closed)
        return self

    # ----------------------------------------------------------------- properties
    knots = property(lambda self: self._t, doc="full knot vector (see module docstring)")
    control = property(lambda self: self._c, doc="(n, 3) control points")
    degree = property(lambda self: self._k)
    closed = property(lambda self: self._closed)
    n_control = property(lambda self: self._c.shape[0])

    @property
    def domain(self) -> tuple[float, float]:
        """Parameter interval ``(a, b)``; for closed curves one period."""
        k, n = self._k, self.n_control
        hi = self._t[n + k] if self._closed else self._t[n]
        return float(self._t[k]), float(hi)

    @property
    def breakpoints(self) -> np.ndarray:
        """Distinct knots inside the domain (span boundaries), ends included."""
        a, b = self.domain
        t = self._t[(self._t >= a) & (self._t <= b)]
        return np.unique(t)

    def with_control(self, control) -> "BSplineCurve":
        """Same knots and degree, new control points (validated shape)."""
        c = np.asarray(control, dtype=np.float64)
        if c.shape != self._c.shape:
            raise ValueError(f"control points must have shape {self._c.shape}, got {c.shape}")
        return BSplineCurve.construct_fast(self._t, c, self._k, self._closed)

    def __repr__(self):
        kind = "closed" if self._closed else "open"
        return f"BSplineCurve({kind}, degree={self._k}, n_control={self.n_control})"

    # ----------------------------------------------------------------- evaluation
    def _wrap(self, u):
        u = np.atleast_1d(np.asarray(u, dtype=np.float64))
        if self._closed:
            a, b = self.domain
            u = a + np.mod(u - a, b - a)
        return u

    def _n_basis(self):
        return self.n_control + (self._k if self._closed else 0)

    def local_basis(self, u, nder: int = 0):
        """``(spans, ders, index)``: non-zero basis values and their control indices.

        ``index[q, j]`` is the control-point index multiplying ``ders[q, :, j]``
        (already reduced modulo ``n`` for closed curves).
        """
        u = self._wrap(u)
        spans = find_spans(self._t, self._k, self._n_basis(), u)
        ders = basis_functions(self._t, self._k, u, spans, nder)
        index = spans[:, None] - self._k + np.arange(self._k + 1)[None, :]
        if self._closed:
            index = index % self.n_control
        return spans, ders, index

    def derivatives(self, u, nder: int = 2) -> np.ndarray:
        """``(nder + 1, m, 3)``: the curve and its first ``nder`` derivatives at ``u``
        (de Boor's algorithm, scipy's compiled ``BSpline``: the same right-continuous
        spans as :meth:`local_basis`; closed curves on their cyclic control points)."""
        u, spl = self._wrap(u), self._scipy()
        return np.stack([spl(u, nu) for nu in range(nder + 1)])

    def _scipy(self) -> _BSpline:
        """scipy's ``BSpline`` of this curve (closed curves on their cyclic control points)."""
        c = self._c[np.arange(self._n_basis()) % self.n_control] if self._closed else self._c
        return _BSpline.construct_fast(self._t, c, self._k, extrapolate=False)

    def __call__(self, u, nu: int = 0) -> np.ndarray:
        """Points (``nu = 0``) or ``nu``-th derivatives at parameters ``u``: ``(m, 3)``
        (that derivative alone, as :meth:`derivatives` computes it)."""
        return self._scipy()(self._wrap(u), nu)

    def basis_matrix(self, u, nu: int = 0) -> sp.csr_matrix:
        """Sparse ``(m, n)`` matrix ``A`` with ``A @ control == curve(u, nu)``."""
        _, ders, index = self.local_basis(u, nu)
        m = ders.shape[0]
        rows = np.repeat(np.arange(m, dtype=np.int64), self._k + 1)
        return sp.csr_matrix((ders[:, nu, :].ravel(), (rows, index.ravel())),
                             shape=(m, self.n_control))

    def quadrature(self, n_gauss: int | None = None):
        """Gauss points ``u`` and weights ``w`` (in ``du``) over every knot span."""
        return gauss_rule(self.breakpoints, self._k + 1 if n_gauss is None else int(n_gauss))

    # ----------------------------------------------------------------- geometry
    def speed(self, u) -> np.ndarray:
        """``|x'(u)|``."""
        return row_norms(self(u, 1))

    def length(self, n_gauss: int | None = None) -> float:
        """Arc length by Gauss quadrature on every knot span."""
        u, w = self.quadrature(n_gauss or self._k + 3)
        return float(np.sum(w * self.speed(u)))

    def tangent(self, u) -> np.ndarray:
        """Unit tangent ``t = x' / |x'|``: ``(m, 3)``."""
        d1 = self(u, 1)
        return d1 / np.linalg.norm(d1, axis=1)[:, None]

    def curvature_vector(self, u) -> np.ndarray:
        """``kvec = lap_c x = (x'' |x'|^2 - x' (x'.x'')) / |x'|^4`` (Xu & Yang eq. 2.7)."""
        _, d1, d2 = self.derivatives(u, 2)
        s2 = np.einsum("qc,qc->q", d1, d1)
        dot = np.einsum("qc,qc->q", d1, d2)
        return (d2 * s2[:, None] - d1 * dot[:, None]) / (s2**2)[:, None]

    def curvature(self, u) -> np.ndarray:
        """Unsigned curvature ``k = |x' x x''| / |x'|^3``."""
        _, d1, d2 = self.derivatives(u, 2)
        return np.linalg.norm(np.cross(d1, d2), axis=1) / np.linalg.norm(d1, axis=1) ** 3

    def torsion(self, u) -> np.ndarray:
        """``tau = (x' x x'') . x''' / |x' x x''|^2`` (0 where the curvature vanishes)."""
        if self._k < 3:
            raise ValueError("torsion needs degree >= 3")
        _, d1, d2, d3 = self.derivatives(u, 3)
        cr = np.cross(d1, d2)
        den = np.einsum("qc,qc->q", cr, cr)
        num = np.einsum("qc,qc->q", cr, d3)
        return np.divide(num, den, out=np.zeros_like(num), where=den > 1e-300)

    def sample(self, m: int = 200) -> np.ndarray:
        """``m`` points at uniform parameters (closed curves do not repeat the start)."""
        a, b = self.domain
        u = np.linspace(a, b, m, endpoint=not self._closed)
        return self(u)

    def bounding_box(self, m: int = 400) -> np.ndarray:
        """``(2, 3)`` box of dense samples (tight to sampling)."""
        p = self.sample(m)
        return np.array([p.min(axis=0), p.max(axis=0)])

    # ----------------------------------------------------------------- factories
    @classmethod
    def circle(cls, radius: float = 1.0, n_control: int = 16, degree: int = 3,
               center=(0.0, 0.0, 0.0), normal=(0.0, 0.0, 1.0)) -> "BSplineCurve":
        """Closed uniform B-spline interpolating a circle at its ``n_control`` knots."""
        if radius <= 0:
            raise ValueError(f"radius must be positive, got {radius}")
        n = int(n_control)
        th = 2 * np.pi * np.arange(n) / n
        e1, e2, e3 = _frame(normal)
        pts = radius * (np.cos(th)[:, None] * e1 + np.sin(th)[:, None] * e2) + np.asarray(center, float)
        return cls.interpolate(pts, degree=degree, closed=True, params=th / (2 * np.pi))

    @classmethod
    def interpolate(cls, points, degree: int = 3, closed: bool = False, params=None,
                    parametrization: str = "chord") -> "BSplineCurve":
        """B-spline through ``points`` (:func:`interpolate_points`)."""
        return interpolate_points(points, degree, closed, params, parametrization)

    @classmethod
    def least_squares(cls, points, n_control: int, degree: int = 3, closed: bool = False,
                      params=None, parametrization: str = "chord", weights=None) -> "BSplineCurve":
        """Least-squares B-spline (:func:`least_squares_points`)."""
        return least_squares_points(points, n_control, degree, closed, params, parametrization, weights)

    @classmethod
    def clamped(cls, control, degree: int = 3, knots=None) -> "BSplineCurve":
        """Open clamped curve from control points with uniform (or given) knots on [0, 1]."""
        c = _as_points(control)
        t = uniform_clamped_knots(c.shape[0], degree) if knots is None else knots
        return cls(t, c, degree, closed=False)

    @classmethod
    def periodic(cls, control, degree: int = 3) -> "BSplineCurve":
        """Closed uniform curve from control points, parameter domain [0, 1]."""
        c = _as_points(control)
        return _periodic_template(np.linspace(0, 1, c.shape[0] + 1), degree, c.shape[0]).with_control(c)


def interpolate_points(points, degree: int = 3, closed: bool = False, params=None,
                       parametrization: str = "chord") -> BSplineCurve:
    """B-spline through ``points`` (``(m, 3)``).

    Open curves: clamped, knots by averaging (NURBS Book eq. 9.8), ``m`` control points.
    Closed curves: periodic with breakpoints at the parameters, ``m`` control points
    (do not repeat the first point at the end).
    """
    pts = _as_points(points)
    u = _parameters(pts, closed, parametrization) if params is None else np.asarray(params, float)
    if closed:
        u = np.append(u, 1.0) if u.size == pts.shape[0] else u
        breaks = u if degree % 2 else _midpoints_periodic(u)
        curve = _periodic_template(breaks, degree, pts.shape[0])
    else:
        curve = _clamped_template(_averaged_knots(u, degree, pts.shape[0]), pts.shape[0], degree)
    A = curve.basis_matrix(u[: pts.shape[0]]).tocsc()
    ctrl = spla.splu(A).solve(pts)
    return curve.with_control(ctrl)


def least_squares_points(points, n_control: int, degree: int = 3, closed: bool = False,
                         params=None, parametrization: str = "chord",
                         weights=None) -> BSplineCurve:
    """Least-squares B-spline with ``n_control`` control points and uniform knots
    (in the chosen parametrisation) approximating ``points``."""
    pts = _as_points(points)
    n = int(n_control)
    u = _parameters(pts, closed, parametrization) if params is None else np.asarray(params, float)
    if closed:
        curve = _periodic_template(np.linspace(0.0, 1.0, n + 1), degree, n)
    else:
        curve = _clamped_template(uniform_clamped_knots(n, degree), n, degree)
    A = curve.basis_matrix(u[: pts.shape[0]])
    W = sp.diags(np.ones(pts.shape[0]) if weights is None else np.asarray(weights, float))
    lhs = (A.T @ W @ A).tocsc()
    ctrl = spla.splu(lhs).solve(A.T @ (W @ pts))
    return curve.with_control(ctrl)


def _checked(knots, control, degree, closed):
    """``(knots, control, degree)`` of a valid curve as read-only float arrays, or
    ValueError naming what is wrong."""
    t = np.array(knots, dtype=np.float64)
    c = np.array(control, dtype=np.float64)
    k = int(degree)
    if c.ndim != 2 or c.shape[1] != 3:
        raise ValueError(f"control points must have shape (n, 3), got {c.shape}")
    n = c.shape[0]
    if k < 1:
        raise ValueError(f"degree must be >= 1, got {k}")
    need = n + 2 * k + 1 if closed else n + k + 1
    if t.ndim != 1 or t.size != need:
        kind = "closed" if closed else "open"
        raise ValueError(f"an {kind} curve of degree {k} with {n} control points needs "
                         f"{need} knots, got {t.size}")
    if n < (k if closed else k + 1):
        raise ValueError(f"need at least {k + 1} control points for degree {k}, got {n}")
    if np.any(np.diff(t) < 0):
        raise ValueError("knots must be non-decreasing")
    if not (np.all(np.isfinite(t)) and np.all(np.isfinite(c))):
        raise ValueError("knots and control points must be finite")
    if t[n + (k if closed else 0)] <= t[k]:
        raise ValueError("the parameter domain is empty")
    t.setflags(write=False)
    c.setflags(write=False)
    return t, c, k


# --------------------------------------------------------------------------- helpers


def _as_points(points) -> np.ndarray:
    p = np.asarray(points, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] != 3:
        raise ValueError(f"points must have shape (m, 3), got {p.shape}")
    if not np.all(np.isfinite(p)):
        raise ValueError("points must be finite")
    return p


def _frame(normal):
    e3 = np.asarray(normal, float)
    e3 = e3 / np.linalg.norm(e3)
    a = np.array([1.0, 0, 0]) if abs(e3[0]) < 0.9 else np.array([0, 1.0, 0])
    e1 = a - e3 * (a @ e3)
    e1 /= np.linalg.norm(e1)
    return e1, np.cross(e3, e1), e3


def _parameters(pts, closed, method):
    """Normalised parameters in [0, 1) (closed) or [0, 1] (open)."""
    q = np.vstack([pts, pts[:1]]) if closed else pts
    d = np.linalg.norm(np.diff(q, axis=0), axis=1)
    if method == "centripetal":
        d = np.sqrt(d)
    elif method == "uniform":
        d = np.ones_like(d)
    if np.any(d <= 0):
        raise ValueError("consecutive points coincide; cannot parametrise")
    u = np.concatenate([[0.0], np.cumsum(d)])
    u /= u[-1]
    return u[:-1] if closed else u


def _midpoints_periodic(u):
    """Breakpoints halfway between periodic parameters (even degrees interpolate there)."""
    mid = 0.5 * (u[:-1] + u[1:])
    return np.concatenate([[mid[-1] - (u[-1] - u[0])], mid])


def uniform_clamped_knots(n: int, k: int) -> np.ndarray:
    """Clamped knots of ``n`` control points of degree ``k``, uniform on [0, 1]."""
    inner = np.linspace(0.0, 1.0, n - k + 1)
    return np.concatenate([np.zeros(k), inner, np.ones(k)])


# --------------------------------------------------------------------------- end legs


def end_indices(n: int):
    """``((end, neighbour), (end, neighbour))``: of ``n`` control points, the ones that
    carry each end's position and tangent."""
    return ((0, 1), (n - 1, n - 2))


def control_size(curve: BSplineCurve) -> float:
    """The diagonal of the control points' bounding box (1 for a point): the scale of a
    curve's pole changes."""
    return float(control_sizes(curve.control, np.zeros(1, np.int64))[0])


def control_sizes(P: np.ndarray, starts: np.ndarray) -> np.ndarray:
    """:func:`control_size` of every curve of stacked control points ``P (N, 3)``, curve
    ``c`` from row ``starts[c]``."""
    out = row_norms(np.maximum.reduceat(P, starts) - np.minimum.reduceat(P, starts))
    out[out == 0.0] = 1.0
    return out


def outgoing(curve: BSplineCurve, end: int) -> np.ndarray:
    """Unit direction of the first control-polygon leg at ``end``, pointing into the curve."""
    (i, nb) = end_indices(curve.n_control)[end]
    v = curve.control[nb] - curve.control[i]
    return v / np.linalg.norm(v)


def _averaged_knots(u, k, n):
    inner = [np.mean(u[j: j + k]) for j in range(1, n - k)]
    return np.concatenate([np.zeros(k + 1), inner, np.ones(k + 1)])


def _clamped_template(t, n, k):
    return BSplineCurve(t, np.zeros((n, 3)), k, closed=False)


def _periodic_template(breaks, k, n):
    """Closed curve template with breakpoints ``breaks`` (length ``n + 1``)."""
    b = np.asarray(breaks, float)
    if b.size != n + 1:
        raise ValueError(f"a closed curve with {n} control points needs {n + 1} breakpoints")
    period = b[-1] - b[0]
    h = np.diff(b)
    left = b[0] - np.cumsum(h[::-1][:k])[::-1]
    right = b[-1] + np.cumsum(h[:k])
    t = np.concatenate([left, b, right])
    return BSplineCurve(t, np.zeros((n, 3)), k, closed=True) if period > 0 else None
