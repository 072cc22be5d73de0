"""Foot points on a curve: the two pieces every nearest-point search of the package shares.

A search starts each point at the nearest of dense samples of the curve (:func:`nearest`)
and then takes Newton steps on ``g(u) = (C(u) - p) . C'(u) = 0`` (:func:`newton_step`).
The searches differ in policy, not in arithmetic: the acceptance's
(:func:`wireframe_fair.curves.distance.feet`) takes a step only where it brings the point
closer and at most one seed cell long; the fit's deviation screen
(:func:`.arclength.newton_distances`) starts from arc-length-matched parameters and keeps
the smallest distance of its iterates; the denoising refinement
(:func:`wireframe_fair.fitting.denoise.sample_params`) iterates from the feet of its round
before until a step no longer moves them.
"""

from __future__ import annotations

import numpy as np

__all__ = ["nearest", "newton_step"]


def nearest(points: np.ndarray, samples: np.ndarray) -> np.ndarray:
    """Index of the sample nearest to each point (a k-d tree, exact: the expansion
    ``|s|^2 - 2 p . s`` loses the distance to cancellation when coordinates are large
    against it, and then picks a sample on the wrong branch of the curve)."""
    from scipy.spatial import cKDTree

    return cKDTree(samples).query(points)[1].astype(np.int64)


def newton_step(u: np.ndarray, r: np.ndarray, d1: np.ndarray, d2: np.ndarray, domain,
                limit: float | None = None) -> np.ndarray:
    """``u`` after one Newton step on ``g(u) = r . C'(u) = 0``, from ``r = C(u) - p`` and
    the first two derivatives ``d1``, ``d2`` at ``u``: ``g' = |C'|^2 + r . C''``, or
    Gauss-Newton's ``|C'|^2`` where that is not positive (a point beyond its centre of
    curvature), so the step goes downhill in distance; at most ``limit`` long when given;
    the result clipped to ``domain`` (open curves project onto their ends)."""
    f = np.einsum("qc,qc->q", r, d1)
    speed2 = np.einsum("qc,qc->q", d1, d1)
    fp = speed2 + np.einsum("qc,qc->q", r, d2)
    step = f / np.maximum(np.where(fp > 0, fp, speed2), 1e-300)
    if limit is not None:
        step = np.clip(step, -limit, limit)
    return np.clip(u - step, *domain)
