"""The tube's refinement of nearest vertices to segments (:func:`.tube.refine_to_segments`)
as a loop over points, compiled by :func:`wireframe_fair.jit.compiled` for runs that
load numba anyway (it also runs as plain Python: the tests compare both).

numpy spends most of the refinement's time on a dozen passes over short ``(m, 3)``
arrays; the loop does the same arithmetic in one pass, in numpy's order, so the values
are the same: the dot products as ``(a0 b0 + a2 b2) + a1 b1`` (numpy's SIMD ``einsum``
loop on x86-64, as in :mod:`.metrics_kernels`), the norms left to right
(``curves.bspline.row_norms``), the parameter along a segment clipped to ``[0, 1]``, 0
on a segment of length 0.
"""

from __future__ import annotations

import math

__all__ = ["KERNELS", "LOOPS", "refine"]

KERNELS = ("refine",)
LOOPS: dict = {}


def refine(p, pts, i, best, lo, hi):
    """:func:`.tube.refine_to_segments`: ``(m,)`` distances of ``p (m, 3)`` to the
    polyline ``pts`` near vertices ``i``; ``lo``, ``hi`` (int64) one per point or one
    for all."""
    out = best.copy()
    one = lo.shape[0] == 1
    for q in range(p.shape[0]):
        v = i[q]
        first, last = (lo[0], hi[0]) if one else (lo[q], hi[q])
        d0, d1, d2 = p[q, 0] - pts[v, 0], p[q, 1] - pts[v, 1], p[q, 2] - pts[v, 2]
        b = out[q]
        for j in (max(v - 1, first), min(v + 1, last)):
            s0, s1, s2 = pts[j, 0] - pts[v, 0], pts[j, 1] - pts[v, 1], pts[j, 2] - pts[v, 2]
            ss = (s0 * s0 + s2 * s2) + s1 * s1
            s = 0.0 if ss == 0.0 else ((d0 * s0 + d2 * s2) + d1 * s1) / ss
            s = min(max(s, 0.0), 1.0)
            r0, r1, r2 = d0 - s * s0, d1 - s * s1, d2 - s * s2
            b = min(b, math.sqrt((r0 * r0 + r1 * r1) + r2 * r2))
        out[q] = b
    return out
