"""How far one curve is from another: nearest points on a reference curve (``feet``,
``project``) and the one-sided Hausdorff distance (``max_deviation``), which the
acceptance measures on the written file and the benchmarks use to compare curves."""

from __future__ import annotations

import numpy as np

from .evaluation import check_curve, derivatives3, span_params
from .feet import nearest, newton_step
from .quadrature import span_pieces

__all__ = ["project", "feet", "max_deviation", "SEEDS", "ARC_SEEDS", "MAX_SEEDS"]


#: uniform parameter samples added to the per-span seeds of :func:`project`
SEEDS = 2000
#: seeds of :func:`project` are at most 1/ARC_SEEDS of the curve's length apart (in
#: space), at most MAX_SEEDS in all
ARC_SEEDS, MAX_SEEDS = 20000, 400000


def _arc_dense(curve, u) -> np.ndarray:
    """``u`` with every cell whose chord is longer than ``1 / ARC_SEEDS`` of the polygon
    length cut evenly: seeds uniform in the parameter are sparse where the parametric
    speed is high, and a point there can be seeded on a wrong branch of a loop and
    measured far from a curve it lies on (docs/fairing.md "The tolerance is a bound")."""
    x = derivatives3(curve, u)[0]
    chord = np.linalg.norm(np.diff(x, axis=0), axis=1)
    total = float(chord.sum())
    if not total > 0:
        return u
    cuts = np.ceil(chord / (total / ARC_SEEDS)).astype(np.int64)
    if int(cuts.sum()) > MAX_SEEDS:
        cuts = np.ceil(cuts * (MAX_SEEDS / cuts.sum())).astype(np.int64)
    many = np.nonzero(cuts > 1)[0]
    if not many.size:
        return u
    k = cuts[many]
    cell = np.repeat(many, k - 1)
    first = np.repeat(np.cumsum(k - 1) - (k - 1), k - 1)
    frac = (np.arange(cell.size) - first + 1) / np.repeat(k, k - 1)
    return np.unique(np.concatenate([u, u[cell] + (u[cell + 1] - u[cell]) * frac]))


def project(points, reference, iterations: int = 12) -> np.ndarray:
    """Distances of ``points`` ``(m, 3)`` to the curve ``reference`` (:func:`feet`)."""
    return feet(points, reference, iterations)[1]


def feet(points, reference, iterations: int = 12) -> tuple[np.ndarray, np.ndarray]:
    """``(u, d)``: the parameters on the curve ``reference`` of the nearest points to
    ``points`` ``(m, 3)``, and their distances: the one foot-point search of the
    acceptance, the fit's fixed points and the retouch's.

    Seeds: nearest of dense reference samples (>= 8 per span, >= 400 in all, and
    ``SEEDS`` uniform in the parameter). Then Newton (:func:`wireframe_fair.curves.feet.newton_step`),
    steps limited to one seed cell and accepted only where the distance decreases.
    """
    check_curve(reference)
    p = np.asarray(points, float).reshape(-1, 3)
    ug = span_params(reference, 400)
    lo, hi = reference.domain
    # per-span samples starve long spans when a few spans are tiny (knots refined at one
    # place): uniform samples in the parameter as well
    ug = _arc_dense(reference, np.unique(np.concatenate([ug, span_pieces(reference, 8),
                                                         np.linspace(lo, hi, SEEDS)])))
    u = ug[nearest(p, derivatives3(reference, ug)[0])]
    cell = float(np.max(np.diff(ug)))
    d = _dist(reference, p, u)
    for _ in range(iterations):
        x, d1, d2, _ = derivatives3(reference, u)
        un = newton_step(u, x - p, d1, d2, (lo, hi), limit=cell)
        dn = _dist(reference, p, un)
        better = dn < d
        if not np.any(better):
            break
        u, d = np.where(better, un, u), np.where(better, dn, d)
    return u, d


def _dist(curve, p, u):
    return np.linalg.norm(derivatives3(curve, u)[0] - p, axis=1)


def max_deviation(curve, reference, samples: int = 400) -> float:
    """``max_u dist(curve(u), reference)``: one-sided Hausdorff distance.

    ``curve`` is sampled at >= ``samples`` parameters spread over its knot spans
    (knots and ends included); each point is projected onto ``reference`` by
    :func:`project`. Accurate to the projection (~1e-12 relative); the maximum is over
    the samples, so a deviation peak narrower than the sample spacing may be missed.
    """
    check_curve(curve)
    lo, hi = curve.domain
    u = np.unique(np.concatenate([span_params(curve, samples), np.linspace(lo, hi, samples)]))
    pts = derivatives3(curve, u)[0]
    return float(np.max(project(pts, reference)))
