"""Where each faired curve end goes at a vertex, so that no join opens.

The graph merges curve ends transitively (:mod:`.graph`), so one vertex may hold ends
spread over much more than any two of them are apart. Ends of curves that are not
faired (lines, circles, curves kept as their input) stay where they are; a faired end
moved to one of them, or to the mean, can end farther from a partner than OCCT's
confusion distance although it met it in the input (docs/fairing.md "A join never
opens").

:func:`end_targets` places every faired end of one vertex so that every pair of ends
there is at most as far apart as in the input (or :data:`SLACK` of the model's
diagonal, whichever is larger):

* no fixed end at the vertex: all faired ends at the vertex target (they coincide);
* otherwise each faired end goes to the fixed end nearest to it (its G1 partner's
  first) when that keeps it within its input distance of every other fixed end; else
  to the point nearest that fixed end inside all those bounds (alternating projections
  onto the balls, which hold its own input end); the faired ends of the vertex are then
  checked against each other, and if any pair would open, all of them stay at their
  own input ends (no pair can open then).
"""

from __future__ import annotations

import numpy as np

__all__ = ["end_targets", "SLACK"]

#: gaps below this fraction of the model's diagonal count as closed
SLACK = 1e-10
#: alternating projections tried for a point inside all distance bounds
PROJECTIONS = 60


def end_targets(ends_in: dict, fixed: set, vertex_target, diagonal: float,
                partner: dict | None = None) -> dict:
    """Targets ``{(curve, end): point}`` of the faired ends of one vertex.

    ends_in : ``{(curve, end): input end point}`` of every end at the vertex;
    fixed : the ends that stay where they are; vertex_target : where faired ends go
    when no end is fixed; partner : ``{(curve, end): (curve, end)}`` of G1 pairs."""
    eps = SLACK * max(diagonal, 1e-300)
    moved = [k for k in ends_in if k not in fixed]
    if not moved:
        return {}
    if not fixed:
        return {k: np.asarray(vertex_target, float).copy() for k in moved}
    fx = [np.asarray(ends_in[k], float) for k in fixed]
    keys = list(fixed)
    out = {}
    for k in moved:
        p = np.asarray(ends_in[k], float)
        bounds = [(f, max(float(np.linalg.norm(p - f)), eps)) for f in fx]
        order = sorted(range(len(fx)), key=lambda i: (keys[i] != (partner or {}).get(k),
                                                      float(np.linalg.norm(p - fx[i]))))
        out[k] = _inside(fx[order[0]], bounds, p)
    for a in moved:  # faired ends must not open between themselves either
        for b in moved:
            if a < b and np.linalg.norm(out[a] - out[b]) > max(
                    float(np.linalg.norm(np.asarray(ends_in[a]) - np.asarray(ends_in[b]))), eps):
                return {k: np.asarray(ends_in[k], float).copy() for k in moved}
    return out


def _inside(start, bounds, own):
    """``start`` if it lies in every ball ``(centre, radius)``, else a point of their
    intersection near it (alternating projections), else ``own`` (which is in all)."""
    x = np.asarray(start, float).copy()
    slack = 1e-6 * min(r for _, r in bounds)
    for _ in range(PROJECTIONS):
        outside = False
        for c, r in bounds:
            d = float(np.linalg.norm(x - c))
            if d > r + slack:
                outside = True
                x = c + (x - c) * (r / d)
        if not outside:
            return x
    if all(np.linalg.norm(x - c) <= r + slack for c, r in bounds):
        return x
    return np.asarray(own, float).copy()
