"""The one quadrature: every integral along a curve (lengths, forms, metrics, the
retouch's objective) is a Gauss-Legendre rule on the curve's knot spans, each cut into
equal pieces. A curve here is anything with ``knots`` and ``domain``."""

from __future__ import annotations

import functools

import numpy as np

__all__ = ["gauss_legendre", "span_breaks", "split_spans", "span_pieces", "gauss_rule",
           "span_quadrature"]


@functools.lru_cache(maxsize=None)
def gauss_legendre(n: int):
    """Gauss-Legendre nodes and weights on ``[0, 1]`` (read-only, made once per ``n``:
    numpy solves an eigenproblem for them, and every length, arc-length table and
    quadrature asks again)."""
    x, w = np.polynomial.legendre.leggauss(n)
    x, w = 0.5 * (x + 1.0), 0.5 * w
    x.setflags(write=False)
    w.setflags(write=False)
    return x, w


def span_breaks(knots, domain) -> np.ndarray:
    """The spans' breakpoints: the distinct knots inside ``domain`` and its two ends."""
    a, b = domain
    t = np.asarray(knots)
    return np.unique(np.concatenate([[a, b], t[(t > a) & (t < b)]]))


def split_spans(breaks, per_span: int) -> np.ndarray:
    """``breaks`` with every span cut into ``per_span`` equal pieces (sorted)."""
    br = np.asarray(breaks, float)
    f = np.linspace(0.0, 1.0, per_span + 1)[:-1]
    inner = (br[:-1, None] + np.diff(br)[:, None] * f[None, :]).ravel()
    return np.append(inner, br[-1])


def span_pieces(curve, per_span: int) -> np.ndarray:
    """The breakpoints of ``curve``'s spans (anything with ``knots`` and ``domain``), every
    span cut into ``per_span`` equal pieces."""
    return split_spans(span_breaks(curve.knots, curve.domain), per_span)


def gauss_rule(breaks, n_gauss: int):
    """``(u, w)``: ``n_gauss``-point Gauss-Legendre on every piece between ``breaks``
    (weights in ``du``)."""
    xg, wg = gauss_legendre(n_gauss)
    h = np.diff(breaks)
    return (breaks[:-1, None] + h[:, None] * xg[None, :]).ravel(), (h[:, None] * wg[None, :]).ravel()


def span_quadrature(curve, n_gauss: int, pieces: int = 1):
    """``n_gauss``-point Gauss on every span of ``curve`` (a :class:`BSplineCurve` or a
    NURBS value: anything with ``knots`` and ``domain``) cut into ``pieces``."""
    return gauss_rule(span_pieces(curve, pieces), n_gauss)
