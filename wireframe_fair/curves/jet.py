"""One curve's points and derivatives, evaluated many times at little cost per call.

The fairness metrics evaluate the same curve at a few dozen parameters many times over
(every level of the adaptive quadrature, the extrema samples). :class:`Jet` prepares
the curve's scipy spline data once and calls scipy's compiled de Boor evaluation
directly: the same function, arguments and values as ``BSplineCurve.derivatives`` /
``NurbsData.derivatives`` (bit for bit), without their per-call wrapping, stacking and
validation, which cost several times the evaluation on the short arrays used here.
"""

from __future__ import annotations

import numpy as np
from scipy.interpolate import BSpline as _BSpline

from .bspline import BSplineCurve
from .nurbs import NurbsData
from .quadrature import span_pieces

try:  # the routine behind BSpline.__call__ (scipy >= 1.15); else through BSpline
    from scipy.interpolate._dierckx import evaluate_spline as _evaluate_spline
except ImportError:  # pragma: no cover - older scipy
    _evaluate_spline = None

__all__ = ["Jet", "cached_pieces", "sample_size_bound", "scipy_evaluation"]


def scipy_evaluation(t, c, k, x, nu):
    """``BSpline.construct_fast(t, c, k, extrapolate=False)(x, nu)`` for contiguous
    ``t``, 2-D ``c`` and 1-D ``x`` (float64): the same compiled call, its values unchanged."""
    if _evaluate_spline is None:  # pragma: no cover
        return _BSpline.construct_fast(t, c, k, extrapolate=False)(x, nu)
    return _evaluate_spline(t, c, k, x, nu, False)


class Jet:
    """``jet(u, nder)``: ``[x, x', ..., x^(nder)]`` (``(m, 3)`` each) of one curve, the
    values of :func:`~wireframe_fair.curves.evaluation.derivatives3` (``nder <= 3``):
    BSplineCurve parameters wrap when closed and derivatives above the degree are zero;
    NurbsData parameters are clipped to the domain; rational curves use their own
    evaluation (the quotient rule)."""

    __slots__ = ("curve", "t", "c", "k", "lo", "hi", "closed", "pad", "rational")

    def __init__(self, curve):
        self.curve = curve
        self.rational = isinstance(curve, NurbsData) and curve.is_rational
        if isinstance(curve, BSplineCurve):
            n = curve.n_control
            nb = n + (curve.degree if curve.closed else 0)
            c = curve.control[np.arange(nb) % n] if curve.closed else curve.control
            self.closed, self.pad = curve.closed, True
        else:
            c, w = curve.poles, curve.weights
            if self.rational:  # homogeneous, as NurbsData.derivatives evaluates them
                c = np.concatenate([c * w[:, None], w[:, None]], axis=1)
            self.closed, self.pad = False, False
        self.t = np.ascontiguousarray(curve.knots, dtype=np.float64)
        self.c = np.ascontiguousarray(c, dtype=np.float64).reshape(c.shape[0], -1)
        self.k = int(curve.degree)
        self.lo, self.hi = (float(x) for x in curve.domain)

    @property
    def kernel_args(self):
        """``(t, c, k, lo, hi, mode)`` for :mod:`.metrics_kernels` (mode 1: wrapped; a
        rational ``c`` homogeneous), or ``None`` below degree 3."""
        if self.k < 3:
            return None
        return self.t, self.c, self.k, self.lo, self.hi, int(self.closed)

    def params(self, u) -> np.ndarray:
        """``u`` as the evaluation sees it: wrapped (closed BSplineCurve) or clipped
        (NurbsData) to the domain."""
        u = np.atleast_1d(np.asarray(u, dtype=np.float64))
        if self.closed:
            return self.lo + np.mod(u - self.lo, self.hi - self.lo)
        if not self.pad:
            return np.clip(u, self.lo, self.hi)
        return u

    def __call__(self, u, nder: int = 3) -> list:
        if self.rational:
            return list(self.curve.derivatives(u, nder))
        x = np.ascontiguousarray(self.params(u).ravel())
        top = min(nder, self.k) if self.pad else nder
        out = [scipy_evaluation(self.t, self.c, self.k, x, nu) for nu in range(top + 1)]
        return out + [np.zeros_like(out[0]) for _ in range(nder - top)]


_PIECES: dict = {}


def cached_pieces(curve, per_span: int) -> np.ndarray:
    """``span_pieces(curve, per_span)``, kept (read-only) per knot vector, domain and
    count: a curve's states share their knots, and finding the breaks costs more than a
    compiled quadrature of them."""
    key = (curve.knots.tobytes(), tuple(curve.domain), per_span)
    br = _PIECES.get(key)
    if br is None:
        if len(_PIECES) > 4096:
            _PIECES.clear()
        br = _PIECES[key] = span_pieces(curve, per_span)
        br.setflags(write=False)
    return br


def sample_size_bound(curve: NurbsData) -> float:
    """At least the size (box diagonal) of any set of ``curve``'s evaluated points: with
    positive weights a curve lies in its poles' box, its evaluated points to round-off,
    far below the margin here; ``inf`` for other weights (no such bound)."""
    P, w = curve.poles, curve.weights
    if w is not None and not np.all(w > 0):
        return np.inf
    return float(np.linalg.norm(P.max(axis=0) - P.min(axis=0)) + 1e-9 * np.abs(P).max())
