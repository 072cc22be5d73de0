"""The knots of a fit: the input's geometric breaks (kinks and curvature jumps at its
knots of low continuity), clamped knot vectors uniform between them, and the splitting
of spans the adaptive search does (:mod:`.fit`). Clamping an input to its domain (Boehm
knot insertion) lives here too: it works on the input's knot vector alone."""

from __future__ import annotations

import numpy as np

from ..curves.arclength import ArcLength, derivs_on_span
from ..curves.bspline import find_spans
from ..curves.nurbs import NurbsData

__all__ = ["clamp_to_domain", "insert_knot", "input_breaks", "distinct_breaks", "fit_knots",
           "split_knots", "curvature_vector", "KINK_RAD", "CURVATURE_JUMP", "END_GAP"]

#: Tangent jump (rad) above which an input break is a kink (C0 knot + fixed point).
KINK_RAD = 1e-6
#: Curvature-vector jump x length above which an input break gets a C1 knot.
CURVATURE_JUMP = 1e-6
#: Breaks and fixed points closer than this (normalised arc length) to an end or to each
#: other are one.
END_GAP = 1e-9


def curvature_vector(d1, d2):
    """Curvature vectors ``k N`` from first and second derivatives (rows)."""
    s2 = np.einsum("qc,qc->q", d1, d1)
    dot = np.einsum("qc,qc->q", d1, d2)
    return (d2 * s2[:, None] - d1 * dot[:, None]) / (s2 ** 2)[:, None]


def clamp_to_domain(g: NurbsData) -> NurbsData:
    """The same curve with knots clamped at its domain ends (Boehm knot insertion,
    NURBS Book A5.1, in homogeneous coordinates) and the outside dropped."""
    k = g.degree
    a, b = g.domain
    t = g.knots
    if np.all(t[: k + 1] == a) and np.all(t[-k - 1:] == b):
        return g
    w = np.ones(g.n_poles) if g.weights is None else g.weights
    P = np.concatenate([g.poles * w[:, None], w[:, None]], axis=1)
    for x in (a, b):
        while np.count_nonzero(t == x) < k:
            t, P = insert_knot(t, P, k, x)
    last_a = int(np.searchsorted(t, a, side="right")) - 1   # curve(a) = P[last_a - k]
    first_b = int(np.searchsorted(t, b, side="left"))       # curve(b) = P[first_b - 1]
    t2 = np.concatenate([np.full(k + 1, a), t[last_a + 1: first_b], np.full(k + 1, b)])
    P2 = P[last_a - k: first_b]
    w2 = None if g.weights is None else P2[:, 3]
    return NurbsData(k, t2, P2[:, :3] / P2[:, 3:], w2, (a, b))


def insert_knot(t, P, k, x):
    """Insert ``x`` once (Boehm)."""
    span = int(np.clip(np.searchsorted(t, x, side="right") - 1, k, P.shape[0] - 1))
    Q = np.empty((P.shape[0] + 1, P.shape[1]))
    Q[: span - k + 1] = P[: span - k + 1]
    Q[span + 1:] = P[span:]
    for i in range(span - k + 1, span + 1):
        den = t[i + k] - t[i]
        al = (x - t[i]) / den if den > 0 else 0.0
        Q[i] = al * P[i] + (1 - al) * P[i - 1]
    return np.insert(t, span + 1, x), Q


def input_breaks(g: NurbsData, arc: ArcLength, end_gap: float = END_GAP) -> tuple[np.ndarray, np.ndarray]:
    """Interior geometric breaks of the input at knots of parametric continuity <= C1:
    ``(s (normalised arc length), is_kink, u)``; a kink is a tangent jump > KINK_RAD, a
    curvature jump |dk| x length > CURVATURE_JUMP; none within ``end_gap`` of an end."""
    k, t = g.degree, g.knots
    a, b = g.domain
    vals, mult = np.unique(t[(t > a) & (t < b)], return_counts=True)
    cand = vals[mult >= k - 1]
    if cand.size == 0:
        return np.zeros(0), np.zeros(0, bool), np.zeros(0)
    right = find_spans(t, k, g.n_poles, cand)
    left = np.searchsorted(t, cand, side="left") - 1
    _, r1, r2 = derivs_on_span(g, cand, right, 2)
    _, l1, l2 = derivs_on_span(g, cand, left, 2)
    with np.errstate(all="ignore"):  # a zero-length span: no tangent there (a kink)
        tl = l1 / np.linalg.norm(l1, axis=1)[:, None]
        tr = r1 / np.linalg.norm(r1, axis=1)[:, None]
        ang = np.arccos(np.clip(np.einsum("qc,qc->q", tl, tr), -1, 1))
        jump = np.linalg.norm(curvature_vector(l1, l2) - curvature_vector(r1, r2), axis=1)
    kink = ~(ang <= KINK_RAD)
    keep = kink | ~(jump * arc.length <= CURVATURE_JUMP)
    return distinct_breaks(arc.s_of_u(cand[keep]) / arc.length, kink[keep], cand[keep], end_gap)


def distinct_breaks(s, kink, u, end_gap: float = END_GAP):
    """Breaks at distinct arc lengths, away from the ends: input knots a zero-length span
    apart (its poles coincide, as at the seam of a closed curve assembled from pieces)
    are one break of the curve, a kink if either is; a break within
    ``end_gap`` of an end is the end itself. Two fitted breaks at one ``s`` would give
    a knot of multiplicity up to ``2 degree``, where no fit exists at any count."""
    inside = (s > end_gap) & (s < 1.0 - end_gap)
    s, kink, u = s[inside], kink[inside], u[inside]
    if s.size < 2:
        return s, kink, u
    group = np.concatenate([[0], np.cumsum(np.diff(s) > END_GAP)])
    first = np.concatenate([[True], group[1:] != group[:-1]])
    merged = np.zeros(int(group[-1]) + 1, bool)
    np.logical_or.at(merged, group, kink)
    return s[first], merged, u[first]


def fit_knots(n_spans: int, breaks: np.ndarray, kinks: np.ndarray, k: int) -> np.ndarray:
    """Clamped knots on [0, 1]: pieces between breaks, spans shared by length, uniform
    within a piece; breaks get multiplicity ``k`` (kink) or ``k - 1``."""
    edges = np.concatenate([[0.0], breaks, [1.0]])
    lens = np.diff(edges)
    per = np.maximum(1, np.round(n_spans * lens / lens.sum())).astype(int)
    inner = []
    for i, (lo, h, m) in enumerate(zip(edges[:-1], lens, per)):
        inner.append(lo + h * np.arange(1, m) / m)
        if i < breaks.size:
            inner.append(np.full(k if kinks[i] else max(k - 1, 1), edges[i + 1]))
    return np.concatenate([np.zeros(k + 1), *inner, np.ones(k + 1)])


def split_knots(knots: np.ndarray, bad: np.ndarray, pieces: np.ndarray) -> np.ndarray:
    """Insert simple knots splitting span ``bad[i]`` into ``pieces[i]`` equal parts."""
    br = np.unique(knots)
    new = [br[i] + (br[i + 1] - br[i]) * np.arange(1, p) / p for i, p in zip(bad, pieces)]
    return np.sort(np.concatenate([knots, *new]))
