"""What happened at each join of a faired network: its kind (G1 or corner), the tangent
angle and the curvature jump before and after, whether the two ends keep their sense, and
how far the curve ends are from their targets (measured on the faired wireframe)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..model.graph import hooked_directions
from ..model.wireframe import Wireframe

__all__ = ["join_outcomes", "JoinOutcome"]


@dataclass(frozen=True)
class JoinOutcome:
    """One join after fairing: its vertex, the curve ends meeting there, ``kind``
    (``"g1"`` or ``"corner"``), whether a micro-hook sits there, the tangent angle
    before and after (degrees), the largest distance of an end from its target, and
    whether the ends keep their sense (angle below 90 degrees). ``g2_jump_in/out`` and
    ``radius_jump_in/out`` are :func:`.metrics.curvature_jumps` of a two-curve join, with
    curvatures below 1 / the model's diagonal counted as straight (None at other joins)."""

    vertex: tuple
    ends: tuple
    kind: str
    hooked: bool
    angle_in_deg: float
    angle_out_deg: float
    position_error: float
    same_sense: bool
    g2_jump_in: float | None = None
    g2_jump_out: float | None = None
    radius_jump_in: float | None = None
    radius_jump_out: float | None = None


def join_outcomes(graph, before: Wireframe, after: Wireframe, partner: dict, targets=None,
                  end_targets=None):
    """A :class:`JoinOutcome` per join of ``graph``: kind, tangent angle in and out
    (degrees, atan2-accurate), same sense, position error of the curve ends to their
    targets (``end_targets`` per end, else ``targets`` per vertex, else the vertex)."""
    from ..curves.evaluation import end_curvature_vectors
    from ..quality.metrics import curvature_jumps, tangent_angle_deg

    hooks, dirs = {}, {}  # (wireframe, curve) -> directions: a corner set asks per pair
    floor = 1.0 / max(before.diagonal(), 1e-300)  # curvature below 1 / diagonal: straight

    def outdir(wf, c, e, past_hook=False):
        g = wf.curves[c].geometry
        key = (id(wf), c)
        if past_hook:
            if key not in hooks:
                hooks[key] = hooked_directions(g, graph.merge_tol)
            h = hooks[key]
            if h is not None:
                return h[e] * (1.0 if e == 0 else -1.0)
        if key not in dirs:
            dirs[key] = g.end_directions
        return dirs[key][e] * (1.0 if e == 0 else -1.0)

    def pair_angle(wf, a, ea, b, eb, hooked):
        """A corner at a micro-hook shows the larger of its exact angle and the one past
        the hook (the one its classification saw); G1 is about the exact tangents."""
        ang = tangent_angle_deg(outdir(wf, a, ea), -outdir(wf, b, eb))
        if hooked:
            ang = max(ang, tangent_angle_deg(outdir(wf, a, ea, True), -outdir(wf, b, eb, True)))
        return ang

    def jumps(wf, a, ea, b, eb):
        ka = end_curvature_vectors(wf.curves[a].geometry)[ea]
        kb = end_curvature_vectors(wf.curves[b].geometry)[eb]
        return curvature_jumps(ka, kb, floor)

    def target(c, e, vertex):
        if end_targets and (c, e) in end_targets:
            return end_targets[(c, e)]
        return targets[vertex] if targets else graph.vertices[vertex]

    out = []
    for j in graph.joins:
        v = graph.vertices[j.vertex]
        ends = j.ends
        pos_err = max(float(np.linalg.norm(after.curves[c].geometry.end_points()[e]
                                           - target(c, e, j.vertex))) for c, e in ends)
        jin = jout = (None, None)
        if j.is_pair:
            (a, ea), (b, eb) = ends
            jin, jout = jumps(before, a, ea, b, eb), jumps(after, a, ea, b, eb)
            g1 = (a, ea) in partner
            kind = "g1" if g1 else "corner"
            hooked = j.hooked and not g1
            ang_in = pair_angle(before, a, ea, b, eb, hooked)
            ang_out = pair_angle(after, a, ea, b, eb, hooked)
        else:
            others = graph.incident(j.vertex)

            def corner_angle(wf):
                angs = [pair_angle(wf, c, e, d, g, j.hooked)
                        for c, e in ends for d, g in others if (d, g) != (c, e)]
                return min(angs) if angs else float("nan")
            ang_in, ang_out, kind = corner_angle(before), corner_angle(after), "corner"
        out.append(JoinOutcome(vertex=tuple(float(x) for x in v), ends=tuple(tuple(int(a) for a in x) for x in ends),
                               kind=kind, hooked=bool(j.hooked),
                               angle_in_deg=float(ang_in), angle_out_deg=float(ang_out),
                               position_error=pos_err,
                               same_sense=bool(not np.isfinite(ang_out) or ang_out < 90),
                               g2_jump_in=jin[0], g2_jump_out=jout[0],
                               radius_jump_in=jin[1], radius_jump_out=jout[1]))
    return out
