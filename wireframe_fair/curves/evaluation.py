"""Points, derivatives and curvature of one curve value at parameters, and where it is
sampled: the evaluation every search and measure shares, for both curve types.

Both types are evaluated from their knots and poles up to the third derivative (de
Boor's algorithm on the homogeneous poles, with Piegl & Tiller A4.2's quotient rule for
a rational curve; docs/report.md "How the metrics are computed").
"""

from __future__ import annotations

import numpy as np

from .bspline import BSplineCurve, cross, row_norms
from .jet import Jet
from .nurbs import NurbsData
from .quadrature import span_breaks, span_pieces

__all__ = ["check_curve", "is_rational", "derivatives3", "curvature", "points_and_curvature",
           "curvature_vectors", "end_curvature_vectors", "span_params"]


def check_curve(curve):
    """A ``TypeError`` unless ``curve`` is a curve value of :mod:`wireframe_fair.curves`."""
    if not isinstance(curve, (NurbsData, BSplineCurve)):
        raise TypeError(f"expected NurbsData or BSplineCurve, got {type(curve).__name__}")


def is_rational(curve) -> bool:
    """A NurbsData with weights (a BSplineCurve is polynomial)."""
    return isinstance(curve, NurbsData) and curve.is_rational


def derivatives3(curve, u, nder: int = 3) -> np.ndarray:
    """``(nder + 1, m, 3)``: points and first ``nder`` (default three) derivatives at
    parameters ``u``.

    Derivatives above the degree are zero inside a span. NurbsData parameters are clipped
    to the domain; closed BSplineCurve parameters wrap (as their own evaluation does).
    """
    check_curve(curve)
    if isinstance(curve, BSplineCurve):
        nd = min(nder, curve.degree)
        d = curve.derivatives(u, nd)
        return np.concatenate([d, np.zeros((nder - nd,) + d.shape[1:])]) if nd < nder else d
    return curve.derivatives(u, nder)


def curvature(curve, u) -> np.ndarray:
    """Unsigned curvature ``k = |x' x x''| / |x'|^3`` at parameters ``u``: ``(m,)``;
    NaN where the parametrisation is singular (``x' = 0``, e.g. a double end pole).
    (The same values as the quadrature's ``k``, without the third derivative.)"""
    _, d1, d2 = derivatives3(curve, u, 2)
    return _curvature(d1, d2)


def points_and_curvature(curve, u) -> tuple[np.ndarray, np.ndarray]:
    """``(points (m, 3), curvature (m,))`` at parameters ``u`` from one evaluation: the
    same values as ``curve(u)`` and :func:`curvature`."""
    x, d1, d2 = Jet(curve)(u, 2)
    return x, _curvature(d1, d2)


def _curvature(d1, d2) -> np.ndarray:
    sp = row_norms(d1)
    with np.errstate(divide="ignore", invalid="ignore"):
        k = row_norms(cross(d1, d2)) / sp**3
    k[sp == 0] = np.nan
    return k


def curvature_vectors(curve, u) -> np.ndarray:
    """``(m, 3)`` curvature vectors ``k N = (x'' |x'|^2 - x' (x'.x'')) / |x'|^4``
    (NaN where ``x' = 0``)."""
    _, d1, d2, _ = derivatives3(curve, u)
    return _curvature_vectors(d1, d2)


def _curvature_vectors(d1, d2) -> np.ndarray:
    s2 = np.einsum("qc,qc->q", d1, d1)
    dot = np.einsum("qc,qc->q", d1, d2)
    with np.errstate(divide="ignore", invalid="ignore"):
        return (d2 * s2[:, None] - d1 * dot[:, None]) / (s2**2)[:, None]


def end_curvature_vectors(curve) -> np.ndarray:
    """``(2, 3)``: the curvature vectors at the start and the end of ``curve``."""
    if isinstance(curve, NurbsData):
        _, d1, d2, _ = curve.end_jet
        return _curvature_vectors(d1, d2)
    return curvature_vectors(curve, np.asarray(curve.domain, float))


def span_params(curve, count: int) -> np.ndarray:
    """At least ``count`` parameters (and >= 2 intervals a knot span) spread evenly over
    every knot span, knots and domain ends included, sorted."""
    nspan = span_breaks(curve.knots, curve.domain).size - 1
    return span_pieces(curve, max(2, -(-int(count) // nspan)))
