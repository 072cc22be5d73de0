"""Acceptance of a fairing run measured from the files, not taken from the solver.

:func:`measure` reads the input STEP and the WRITTEN output STEP (each in the reader's
child process), pairs their curves in file order and measures, independently of the
fairing driver and of its report:

* every G1 join (a pair classified smooth on the input at the run's ``angle``): the
  tangent angle of the output curves' end tangents, in degrees, and whether the sense is
  kept (the curves continue rather than fold back);
* with ``continuity = "g2"``, every such G1 join: the curvature jump of the output ends
  (CATIA's measure, :func:`~wireframe_fair.quality.metrics.curvature_jumps`), and the
  joins that could not be made G2, by reason; where the bound is below what the ends'
  poles determine (a short curve far from the origin), the jump is held to that
  round-off instead;
* every join with a faired curve: the largest distance of a faired curve's end from its
  target (the exact end of a curve kept as it is at that vertex, else the other faired
  ends there); gaps between two curves that were not faired are the input's own; a
  vertex whose kept ends are themselves apart (``spread_vertices``) has no single
  target and is held to the next bound instead;
* every faired curve: the largest distance of its points from its input curve (what
  ``--tolerance`` bounds; :func:`~wireframe_fair.curves.distance.max_deviation` at ``per_span``
  samples per control point, each projected onto the input), its
  relative length change (the maximum leaves out curves whose length the run released
  and named, ``length_released``) and whether it is less fair than its input
  (:func:`~wireframe_fair.quality.metrics.less_fair`), and if so why
  (:func:`~wireframe_fair.quality.fairness_bound.why_less_fair`: e.g. every planar curve meeting
  its joins would be; under ``continuity = "g2"`` with the end curvatures at its G2 joins
  held as well);
* every curve that was not faired (lines, circles, conics, exact lines and arcs written
  as B-splines): the largest distance between input and output at the same parameters;
* every pair of curve ends the graph joins at one vertex: how much farther apart they
  are in the output than in the input (a join must never open: ``join_openings`` counts
  the pairs farther apart than in the input and than ``position_rel`` of the diagonal).

The result is plain data (``dict``) with per-item lists and maxima, in model units and
degrees; :func:`violations` compares it with the issue's acceptance bounds.
"""

from __future__ import annotations

import numpy as np

from ..curves import distance, evaluation
from ..model.graph import build_graph, pair_angle_deg
from . import metrics
from .fairness_bound import PLANE_FRACTION, REASONS, assess

__all__ = ["measure", "violations", "BOUNDS"]

#: acceptance bounds: G1 angle (degrees), join positions and untouched curves
#: (fraction of the model diagonal), relative length change under length = keep
BOUNDS = {"g1_angle_deg": 1e-6, "position_rel": 1e-9, "untouched_rel": 1e-9,
          "length_rel": 1e-9, "g2_jump": 1e-6}


#: growth of a gap between two ends (fraction of the diagonal) that is round-off of the
#: written coordinates (16 significant digits), not an opening
ROUND_OFF_REL = 1e-12


def measure(input_path, output_path, report: dict, *, per_span: int = 40) -> dict:
    """Measured acceptance quantities of a run (see the module docstring); ``report`` is
    the run's JSON report (which curves were faired, the options, the tolerance)."""
    from ..step import read_step

    run_opts = report["run"].get("options", {})
    wf_in = read_step(input_path, keep_going=bool(run_opts.get("keep_going")),
                      codepage=run_opts.get("codepage"))
    wf_out = read_step(output_path)
    if len(wf_in.curves) != len(wf_out.curves):
        raise ValueError(f"{output_path}: {len(wf_out.curves)} curves, input has {len(wf_in.curves)}")
    diag = wf_in.diagonal()
    opts = report["run"].get("options", {})
    graph = build_graph(wf_in, angle_deg=opts.get("angle"))
    faired = [bool(c["faired"]) and not c.get("kept") for c in report["curves"]]
    dirs = np.array([c.geometry.end_directions for c in wf_out.curves])  # (C, 2, 3) unit
    out_ends = np.array([c.geometry.end_points() for c in wf_out.curves])

    g1, g2_ends = [], set()
    g2 = str(opts.get("continuity", "g1")) == "g2"
    for j in graph.joins:
        if not (j.smooth and j.is_pair):
            continue
        (ci, ei), (cj, ej) = j.ends
        if g2:
            g2_ends |= {(ci, ei), (cj, ej)}
        # outgoing directions: the start tangent points away, the end tangent inwards
        oi = dirs[ci, ei] * (1.0 if ei == 0 else -1.0)
        oj = dirs[cj, ej] * (1.0 if ej == 0 else -1.0)
        angle = pair_angle_deg(oi, oj)
        ga, gb = wf_out.curves[ci].geometry, wf_out.curves[cj].geometry
        kv = (evaluation.end_curvature_vectors(ga)[ei], evaluation.end_curvature_vectors(gb)[ej])
        g1.append(dict(curves=(ci, cj), faired=faired[ci] or faired[cj], angle_in_deg=j.angle_deg,
                       angle_out_deg=angle, same_sense=bool(np.dot(oi, oj) < 0),
                       g2_jump_out=metrics.curvature_jumps(*kv, 1.0 / diag)[0],
                       g2_round_off=_jump_round_off(ga, ei, gb, ej, kv, diag)))
    positions, spread = [], 0
    for v in range(graph.n_vertices):
        ends = list(zip(*np.nonzero(graph.curve_ends == v)))
        moved = np.array([out_ends[c, e] for c, e in ends if faired[c]]).reshape(-1, 3)
        fixed = np.array([out_ends[c, e] for c, e in ends if not faired[c]]).reshape(-1, 3)
        if not moved.size or len(ends) < 2:
            continue
        if fixed.size and _spread(fixed) > BOUNDS["position_rel"] * diag:
            # ends of curves kept as they are, apart in the input: a faired end there
            # cannot meet all of them, and meeting one may open another pair; these
            # vertices are held to "a join never opens" (join_openings) instead
            spread += 1
            continue
        if fixed.size:  # a faired end's target: the exact end of a curve kept as it is
            d = np.linalg.norm(moved[:, None] - fixed[None], axis=2).min(axis=1)
        else:  # faired curves only: they must meet each other
            d = np.linalg.norm(moved[:, None] - moved[None], axis=2)
        positions.append(float(d.max()))
    openings = _join_openings(graph, np.array([c.geometry.end_points() for c in wf_in.curves]),
                              out_ends, BOUNDS["position_rel"] * diag, ROUND_OFF_REL * diag)
    curves = []
    for i, (a, b) in enumerate(zip(wf_in.curves, wf_out.curves)):
        entry = dict(index=i, name=a.name, kind=a.kind, faired=faired[i])
        if faired[i]:
            mi, mo = metrics.curve_metrics(a.geometry), metrics.curve_metrics(b.geometry)
            grew = metrics.less_fair(mo, mi)
            verdict = assess(a.geometry, b.geometry, mi, mo, PLANE_FRACTION * report["run"]["tolerance"],
                             ((i, 0) in g2_ends, (i, 1) in g2_ends)) if grew else None
            entry.update(deviation=distance.max_deviation(b.geometry, a.geometry,
                                                         samples=per_span * b.geometry.n_poles),
                         length_change_rel=abs(mo.length - mi.length) / mi.length,
                         less_fair=grew,
                         less_fair_reason=verdict.reason if verdict else None,
                         fairness_ratio=verdict.ratio if verdict else None,
                         curvature_variation=(mi.curvature_variation, mo.curvature_variation),
                         curvature_extrema=(mi.curvature_extrema, mo.curvature_extrema))
        else:
            u = np.linspace(*a.geometry.domain, 101)
            ub = np.linspace(*b.geometry.domain, 101)
            entry.update(untouched_error=float(np.max(np.linalg.norm(a.geometry(u) - b.geometry(ub), axis=1))))
        curves.append(entry)
    imposed = {c for j in g1 if j["faired"] and j["angle_in_deg"] > BOUNDS["g1_angle_deg"] for c in j["curves"]}

    def mx(values):
        values = [v for v in values if v is not None]
        return max(values) if values else None

    released = set(report["run"].get("length_released") or [])
    for c, r in zip(curves, report["curves"]):
        c["length_released"] = bool(released) and _label(r) in released
    fc = [c for c in curves if c["faired"]]
    return dict(
        diagonal=diag, tolerance=report["run"]["tolerance"],
        length_mode=str(opts.get("length", "keep")), curves=curves, g1=g1,
        length_released=list(report["run"].get("length_released") or []),
        max_g1_angle_deg=mx([j["angle_out_deg"] for j in g1 if j["faired"]]),
        continuity=str(opts.get("continuity", "g1")),
        max_g2_jump=mx([j["g2_jump_out"] for j in g1 if j["faired"]
                        and j["g2_round_off"] <= BOUNDS["g2_jump"]]),
        max_g2_jump_round_off=mx([j["g2_jump_out"] / j["g2_round_off"] for j in g1 if j["faired"]
                                  and j["g2_round_off"] > BOUNDS["g2_jump"]]),
        g2_not_made={r: n for r, n in (
            ("both curves kept as they are", sum(1 for j in g1 if not j["faired"])),
            ("the bound is below the poles' round-off", sum(
                1 for j in g1 if j["faired"] and j["g2_jump_out"] > BOUNDS["g2_jump"]
                and j["g2_round_off"] > BOUNDS["g2_jump"]))) if n},
        g1_sense_flips=sum(1 for j in g1 if not j["same_sense"]),
        max_position_rel=mx(positions) / diag if positions else None,
        max_deviation=mx([c["deviation"] for c in fc]),
        max_length_change_rel=mx([c["length_change_rel"] for c in fc if not c["length_released"]]),
        max_untouched_rel=(mx([c["untouched_error"] for c in curves if not c["faired"]]) or 0.0) / diag,
        spread_vertices=spread, join_pairs=openings[0], join_openings=openings[1], max_join_opening_rel=openings[2] / diag,
        faired=len(fc), less_fair=sum(c["less_fair"] for c in fc),
        less_fair_at_imposed_g1=sum(c["less_fair"] for c in fc if c["index"] in imposed),
        less_fair_reasons={r: n for r in REASONS
                           if (n := sum(c["less_fair_reason"] == r for c in fc))},
        fairness_ratios=sorted(c["fairness_ratio"] for c in fc
                               if c["less_fair_reason"] == "forced in the plane" and c["fairness_ratio"]),
    )


def _spread(points: np.ndarray) -> float:
    """Largest distance between two of ``points`` ``(m, 3)``."""
    return float(np.linalg.norm(points[:, None] - points[None], axis=2).max()) if len(points) > 1 else 0.0


def _join_openings(graph, ends_in: np.ndarray, ends_out: np.ndarray, slack: float,
                   round_off: float):
    """``(pairs, opened, largest growth)`` over every pair of ends at one vertex:
    opened when farther apart in the output than in the input (by more than
    ``round_off``: coordinates are written with 16 digits) and than ``slack``."""
    pairs = opened = 0
    grew = 0.0
    for v in range(graph.n_vertices):
        c, e = np.nonzero(graph.curve_ends == v)
        if c.size < 2:
            continue
        a, b = np.triu_indices(c.size, 1)
        d_in = np.linalg.norm(ends_in[c[a], e[a]] - ends_in[c[b], e[b]], axis=1)
        d_out = np.linalg.norm(ends_out[c[a], e[a]] - ends_out[c[b], e[b]], axis=1)
        pairs += int(a.size)
        opened += int(np.count_nonzero(d_out > np.maximum(d_in + round_off, slack)))
        grew = max(grew, float(np.max(d_out - d_in)))
    return pairs, opened, grew


def _label(entry: dict) -> str:
    """The label the driver uses for a curve (``CurveRecord.label``): its name, else
    ``#entity``."""
    from ..model.wireframe import CurveRecord
    return CurveRecord.label_of(entry.get("name") or "", entry.get("entity_id"))


def _jump_round_off(ga, ea, gb, eb, kv, diag) -> float:
    """The curvature jump at a join (CATIA's measure, floored at ``1 / diag``) that the
    two ends' poles determine: their curvatures' round-off
    (:func:`~wireframe_fair.quality.metrics.end_curvature_round_off`) over the measure's
    denominator. Above the bound, the join is G2 only to that round-off."""
    floor = metrics.end_curvature_round_off(ga)[ea] + metrics.end_curvature_round_off(gb)[eb]
    return float(floor / max(float(np.linalg.norm(kv[0])), float(np.linalg.norm(kv[1])), 1.0 / diag))


def violations(m: dict) -> list[str]:
    """The acceptance bounds ``m`` (from :func:`measure`) does not meet, one line each."""
    out = []
    if m["max_g1_angle_deg"] is not None and m["max_g1_angle_deg"] > BOUNDS["g1_angle_deg"]:
        out.append(f"G1 angle {m['max_g1_angle_deg']:.3g} deg > {BOUNDS['g1_angle_deg']:g}")
    if (m.get("continuity") == "g2" and m["max_g2_jump"] is not None
            and m["max_g2_jump"] > BOUNDS["g2_jump"]):
        out.append(f"curvature jump {m['max_g2_jump']:.3g} at a G2 join > {BOUNDS['g2_jump']:g}")
    if (m.get("continuity") == "g2" and m.get("max_g2_jump_round_off") is not None
            and m["max_g2_jump_round_off"] > 1.0):
        out.append(f"curvature jump {m['max_g2_jump_round_off']:.3g} x its poles' round-off "
                   "at a G2 join of a short curve")
    if m["g1_sense_flips"]:
        out.append(f"{m['g1_sense_flips']} G1 join(s) folded back")
    if m["max_position_rel"] is not None and m["max_position_rel"] > BOUNDS["position_rel"]:
        out.append(f"join position {m['max_position_rel']:.3g} of the diagonal > {BOUNDS['position_rel']:g}")
    if m["max_deviation"] is not None and m["max_deviation"] > m["tolerance"] * (1 + 1e-9):
        out.append(f"deviation {m['max_deviation']:.6g} > tolerance {m['tolerance']:.6g}")
    if (m["length_mode"] == "keep" and m["max_length_change_rel"] is not None
            and m["max_length_change_rel"] > BOUNDS["length_rel"]):
        out.append(f"length change {m['max_length_change_rel']:.3g} > {BOUNDS['length_rel']:g}")
    if m.get("join_openings"):
        out.append(f"{m['join_openings']} pair(s) of joined ends farther apart than in the input "
                   f"(up to {m['max_join_opening_rel']:.3g} of the diagonal more)")
    if m["max_untouched_rel"] > BOUNDS["untouched_rel"]:
        out.append(f"a curve that is not faired moved by {m['max_untouched_rel']:.3g} of the diagonal")
    if m["less_fair"]:
        out.append(f"{m['less_fair']} of {m['faired']} faired curve(s) less fair than the input "
                   f"({m['less_fair_at_imposed_g1']} at joins made G1)")
    return out
