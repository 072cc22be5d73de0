"""The tolerance tube of a faired curve: the dense polyline of its input it is measured
against, and the distances of a curve's samples to it (a KD-tree's nearest vertex,
refined to the two neighbouring segments)."""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from ..curves.bspline import BSplineCurve
from ..curves.nurbs import NurbsData
from ..flows import stack

__all__ = ["reference", "deviation", "tube_params", "distances", "REFERENCE_MAX"]

#: most points of the dense input polyline of the tolerance tube (:func:`reference`)
REFERENCE_MAX = 100000


def reference(geometry: NurbsData, m: int = 4000, tol: float | None = None):
    """The dense input polyline the tube is measured against: at least ``m`` points
    uniform in arc length, at most ``tol / 8`` apart (up to :data:`REFERENCE_MAX`).
    Uniform in arc length, not in the parameter: where the parametric speed varies a lot
    (a digitised curve's interpolant), parameter-uniform chords cut corners by more than
    the tolerance (docs/fairing.md "The tolerance is a bound")."""
    arc = geometry.arc_length
    if tol is not None and arc.length > 0:
        m = int(min(max(m, np.ceil(8.0 * arc.length / tol)), REFERENCE_MAX))
    pts = geometry(arc.u_of_s(np.linspace(0.0, arc.length, m)))
    return cKDTree(pts), pts


def deviation(curve: BSplineCurve, ref, m: int | None = None) -> float:
    """Max distance of ``curve`` samples to the input polyline (dense, refined to the
    two neighbouring segments): the in-loop measure of the tolerance tube."""
    u = tube_params(curve) if m is None else np.linspace(*curve.domain, m)
    return float(distances(curve, ref, u).max())


def tube_params(curve: BSplineCurve) -> np.ndarray:
    """Parameters where the flow checks a curve's tube: at least 200, 6 per control point."""
    return np.linspace(*curve.domain, max(200, 6 * curve.n_control))


def distances(curve: BSplineCurve, ref, u) -> np.ndarray:
    """Distance of ``curve(u)`` to the dense input polyline ``ref``."""
    tree, pts = ref
    p = curve(u)
    d, i = tree.query(p)
    return stack.refine_to_segments(p, pts, i, d, 0, len(pts) - 1)
