"""``wireframe-fair inspect FILE.step``: what a STEP file holds, as this tool reads it.

Lists every curve (name, kind, length, degree, control points, part), the file's unit
and schema, curve entities counted in the file against the curves read (and why they
differ), the problems found, the CAx-IF validation properties, and the joins between
curves (valence, tangent angle, smooth or corner) from :func:`wireframe_fair.model.graph.
build_graph`. Lengths are in the file's unit, which is named. ``--json`` prints the same
as one JSON document; ``--html FILE`` writes a page with the same lists and an
interactive 3-D view of the curves and their joins (angles on hover), to choose
``--angle`` and ``--tolerance`` before fairing.
"""

from __future__ import annotations

import json

import numpy as np

from ..errors import UsageError
from .fair_cmd import add_codepage_option, codepage_of


def add_parser(subparsers):
    p = subparsers.add_parser("inspect", help="list the curves, unit, schema and problems "
                              "of a STEP file", description=__doc__)
    p.add_argument("input", metavar="FILE.step")
    p.add_argument("--json", action="store_true", help="print a JSON document")
    p.add_argument("--html", metavar="FILE.html",
                   help="write a page with the curves, joins and their angles in a 3-D view")
    p.add_argument("--keep-going", action="store_true",
                   help="list what could be read when curves were lost or invalid")
    p.add_argument("--angle", type=float, default=None, metavar="DEG",
                   help="smooth-join threshold in degrees (default 3)")
    add_codepage_option(p)
    return p


def _curve_row(i, c) -> dict:
    g = c.geometry
    return {"index": i, "name": c.name, "entity_id": c.entity_id, "kind": c.kind,
            "length": g.length(), "degree": g.degree, "control_points": g.n_poles,
            "rational": g.is_rational, "part": c.part, "layer": c.layer,
            "color": None if c.color is None else list(c.color)}


def _joins(graph):
    """Joins of a graph.build_graph result: (summary, rows)."""
    valence = graph.valence
    rows = [{"vertex": j.vertex, "valence": int(valence[j.vertex]),
             "curves": [int(c) for c, _ in j.ends], "angle_deg": float(j.angle_deg),
             "type": "corner-set" if j.corner_set else ("smooth" if j.smooth else "corner")}
            for j in graph.joins]
    summary = {"vertices": graph.n_vertices, "joins": len(rows),
               "smooth": sum(r["type"] == "smooth" for r in rows),
               "corners": sum(r["type"] != "smooth" for r in rows),
               "free_ends": len(graph.free_ends), "merge_tol": graph.merge_tol}
    return summary, rows


def _document(wf, graph) -> dict:
    from ..quality.validation import properties
    props = properties(wf)
    summary, joins = _joins(graph)
    return {"file": wf.source, "unit": wf.unit, "unit_mm": wf.unit_mm, "schema": wf.schema,
            "curves": [_curve_row(i, c) for i, c in enumerate(wf.curves)],
            "entity_counts": wf.entity_counts, "problems": list(wf.problems),
            "properties": {"curves": props["curves"], "length": props["length"],
                           "centroid": props["centroid"].tolist(),
                           "bbox": props["bbox"].tolist()},
            "graph": summary, "joins": joins}


def _print_text(doc):
    u = doc["unit"]
    print(f"{doc['file']}: {len(doc['curves'])} curves, unit {u}, schema {doc['schema']}")
    print(f"{'#':>4} {'name':24} {'kind':9} {'length [' + u + ']':>16} {'deg':>3} {'ctrl':>5} "
          f"{'entity':>8}  part")
    for r in doc["curves"]:
        eid = "" if r["entity_id"] is None else f"#{r['entity_id']}"
        print(f"{r['index']:>4} {r['name'][:24]:24} {r['kind']:9} {r['length']:16.6g} "
              f"{r['degree']:>3} {r['control_points']:>5} {eid:>8}  {r['part'] or ''}")
    c = doc["entity_counts"]
    print(f"entities: {json.dumps(c.get('file', {}), sort_keys=True)}")
    for p in doc["problems"]:
        print(f"note: {p}")
    pr = doc["properties"]
    print(f"validation: length {pr['length']:.9g} {u}, centroid "
          f"({', '.join(f'{x:.6g}' for x in pr['centroid'])}) {u}, bbox "
          f"{np.round(pr['bbox'], 6).tolist()} {u}")
    g = doc["graph"]
    print(f"joins: {g['joins']} at {g['vertices']} vertices ({g['smooth']} smooth, "
          f"{g['corners']} corner), {g['free_ends']} free ends, merge tol {g['merge_tol']:.3g} {u}")
    for j in doc["joins"]:
        print(f"  vertex {j['vertex']:>5} valence {j['valence']} curves {j['curves']} "
              f"angle {j['angle_deg']:.3f} deg {j['type']}")


def run(args) -> int:
    from ..step import read_step
    if args.angle is not None and not (np.isfinite(args.angle) and 0 <= args.angle <= 180):
        raise UsageError(f"--angle must be in [0, 180] degrees, got {args.angle}")
    from ..model.graph import build_graph
    wf = read_step(args.input, keep_going=args.keep_going, codepage=codepage_of(args))
    graph = build_graph(wf, angle_deg=args.angle)
    doc = _document(wf, graph)
    if args.html:
        from ..report.html import write_inspect_html
        from ..report.scene import input_scene
        write_inspect_html(doc, input_scene(wf, graph), args.html)
    if args.json:
        print(json.dumps(doc, indent=1, default=lambda o: o.tolist() if hasattr(o, "tolist")
                         else str(o)))
    else:
        _print_text(doc)
    return 0
