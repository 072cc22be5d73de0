"""Write the sample cases of ``wireframe-fair check`` (see docs/cases.md).

    python cases/make_cases.py [--out DIR] [-k NAME]

Each case is a folder ``<out>/<name>/`` with ``input.step`` (written through
``wireframe_fair.step.from_shapes`` + ``write_step``, so names, colours and layers are in
the file), ``case.toml`` (the ``FairOptions`` of the run) and ``expected.json`` (bounds on
the report, ``wireframe_fair.report.record.check_bounds``). Deterministic: all noise is drawn
from ``numpy.random.default_rng`` with a fixed seed per case; all geometry is built with
build123d (``Edge.make_spline`` interpolation with end tangents, ``Edge.make_bezier``,
a filleted solid).

Bounds: the acceptance bounds of every case are computed here (curve count exact, G1
angle <= 1e-6 deg, fixed points <= 1e-9 x model diagonal, length change <= 1e-9 when the
length is kept, deviation <= the case tolerance); the ``MEASURED`` bounds of each case
were set from measured runs with a margin (the measured values are in the comments).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import sys
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent

#: acceptance bound on the G1 join angle after fairing (degrees)
G1_ANGLE_MAX = 1e-6
#: acceptance bound on the curvature jump at G1 joins with ``continuity = "g2"`` (CATIA's
#: measure, report ``max_g2_jump_rel``; the tools designers use accept 2e-2)
G2_JUMP_MAX = 1e-6
#: acceptance bound on fixed points, x model diagonal
FIXED_REL = 1e-9
#: acceptance bound on the relative length change when ``length = "keep"``
LENGTH_KEEP_MAX = 1e-9
#: acceptance bound on the end-point gaps at joins after fairing, x model diagonal
POSITION_REL = 1e-9
#: acceptance bound on the change of a corner's angle (degrees): corners stay corners
CORNER_ANGLE_MAX = 1e-6


# --------------------------------------------------------------------------- geometry


def unit(v) -> np.ndarray:
    v = np.asarray(v, float)
    return v / np.linalg.norm(v)


def rotate(v, axis, deg: float) -> np.ndarray:
    """``v`` rotated by ``deg`` about ``axis`` (Rodrigues)."""
    v, k = np.asarray(v, float), unit(axis)
    a = math.radians(deg)
    return v * math.cos(a) + np.cross(k, v) * math.sin(a) + k * np.dot(k, v) * (1 - math.cos(a))


def kinked(t, deg: float) -> np.ndarray:
    """``t`` turned by ``deg`` about an axis normal to it (a small kink)."""
    t = np.asarray(t, float)
    helper = np.array([0.0, 0.0, 1.0]) if abs(unit(t)[2]) < 0.9 else np.array([1.0, 0.0, 0.0])
    return rotate(t, np.cross(t, helper), deg)


def spline(points, t0=None, t1=None):
    """build123d interpolating B-spline through ``points`` with optional end tangents."""
    from build123d import Edge
    pts = [tuple(map(float, p)) for p in points]
    if t0 is None:
        return Edge.make_spline(pts)
    return Edge.make_spline(pts, tangents=[tuple(map(float, unit(t0))),
                                           tuple(map(float, unit(t1)))])


def tangent(f, s: float, h: float = 1e-6) -> np.ndarray:
    """Unit tangent of a parametric function ``f(s) -> (3,)`` (central difference)."""
    return unit(np.asarray(f(s + h)) - np.asarray(f(s - h)))


def segment(f, s0, s1, n=7, noise=None, kink0=0.0, kink1=0.0):
    """A spline through ``n`` samples of ``f`` on ``[s0, s1]`` with the exact end points
    and end tangents of ``f`` (turned by ``kink0``/``kink1`` degrees); ``noise`` is
    ``(rng, sigma)`` added to the interior samples only (ends stay on the vertices)."""
    s = np.linspace(s0, s1, n)
    pts = np.array([f(x) for x in s], float)
    if noise is not None:
        rng, sigma = noise
        pts[1:-1] += rng.normal(scale=sigma, size=(n - 2, 3))
    t0, t1 = tangent(f, s0), tangent(f, s1)
    if kink0:
        t0 = kinked(t0, kink0)
    if kink1:
        t1 = kinked(t1, kink1)
    return spline(pts, t0, t1)


# --------------------------------------------------------------------------- cases


@dataclasses.dataclass
class Spec:
    """One case: edges with their names and attributes, options and extra bounds."""

    name: str
    edges: list
    names: list
    colors: list
    layers: list
    part: str
    options: dict
    about: str
    bounds: dict = dataclasses.field(default_factory=dict)
    #: write the edges' own geometry (lines/circles stay LINE/CIRCLE in the file)
    exact: bool = False
    #: the curve kinds the file must read back with (None: not checked)
    kinds: list | None = None


RED, BLUE, GREEN, GREY = (0.8, 0.1, 0.1), (0.1, 0.2, 0.8), (0.1, 0.6, 0.2), (0.4, 0.4, 0.4)


def car_body() -> Spec:
    """Belt and roof lines (left/right, front/rear segments G1-joined at the B station
    with 0.6-1.9 degree kinks), A/B/C sections (pillar-roof bow-pillar, corners at the
    feature lines) and two fender Beziers continuing the belt lines with 0.8/1.2 degree
    kinks."""
    L = 3600.0

    def belt(side):
        return lambda x: (x, side * (800 - 60 * ((x - 1800) / 1800) ** 2),
                          900 + 60 * math.sin(math.pi * x / L))

    def roof(side):
        return lambda x: (x, side * (600 - 80 * ((x - 1800) / 1800) ** 2),
                          1400 + 120 * (1 - ((x - 1800) / 1800) ** 2))

    edges, names, colors, layers = [], [], [], []

    def add(e, n, c, lay):
        edges.append(e), names.append(n), colors.append(c), layers.append(lay)

    kinks = {("belt", 1): 0.6, ("belt", -1): 1.1, ("roof", 1): 1.5, ("roof", -1): 1.9}
    for kind, fn in (("belt", belt), ("roof", roof)):
        for side, sname in ((1, "left"), (-1, "right")):
            f = fn(side)
            add(segment(f, 0, 1800, 6), f"{kind}_line_{sname}_front", RED, "Designlinien")
            add(segment(f, 1800, L, 6, kink0=kinks[kind, side]), f"{kind}_line_{sname}_rear",
                RED, "Designlinien")
    for x, st in ((0.0, "A"), (1800.0, "B"), (L, "C")):
        bl, br = np.array(belt(1)(x)), np.array(belt(-1)(x))
        rl, rr = np.array(roof(1)(x)), np.array(roof(-1)(x))
        bulge = np.array([0, 40, 0])
        add(spline([bl, 0.5 * (bl + rl) + bulge, rl]), f"{st}_pillar_left", BLUE, "Schnitte")
        add(spline([rl, 0.5 * (rl + rr) + [0, 0, 60], rr]), f"roof_bow_{st}", BLUE, "Schnitte")
        add(spline([rr, 0.5 * (rr + br) - bulge, br]), f"{st}_pillar_right", BLUE, "Schnitte")
    from build123d import Edge
    for side, sname, kink in ((1, "links", 1.2), (-1, "rechts", 0.8)):
        f = belt(side)
        p = np.array(f(0.0))
        t = kinked(tangent(f, 0.0), kink)
        start = p + [-900, -side * 30, -420]
        ctrl = [start, start + [150, 0, 330], p - 300 * t, p]
        add(Edge.make_bezier(*[tuple(map(float, c)) for c in ctrl]), f"Kotflügel_{sname}",
            GREEN, "Designlinien")
    return Spec("car_body", edges, names, colors, layers, "Karosserie",
                {"tolerance": 5.0, "length": "keep", "g1": "auto"},
                "car-body feature lines and sections: G1 joins with 0.6-1.9 degree kinks, "
                "corners where sections meet the feature lines")


def noisy_network() -> Spec:
    """A 3x3 grid of digitised curves on z = 20 sin(x/60) cos(y/80), 200 x 200 mm:
    each line in two segments meeting at the middle crossing, interior samples with
    Gaussian noise (sigma 0.1 mm), end tangents exact but turned 0.3-1.5 degrees."""
    rng = np.random.default_rng(20240611)

    def surf(x, y):
        return (x, y, 20 * math.sin(x / 60) * math.cos(y / 80))

    edges, names = [], []
    for c in (0.0, 100.0, 200.0):
        for dirname, f in (("u", lambda s, c=c: surf(c, s)), ("v", lambda s, c=c: surf(s, c))):
            for half, (a, b) in (("a", (0.0, 100.0)), ("b", (100.0, 200.0))):
                k0, k1 = rng.uniform(0.3, 1.5, size=2)
                edges.append(segment(f, a, b, 15, noise=(rng, 0.1), kink0=k0, kink1=k1))
                names.append(f"scan_{dirname}{int(c)}_{half}")
    n = len(edges)
    return Spec("noisy_network", edges, names, [GREY] * n, ["Digitalisat"] * n, "Scan",
                {"tolerance": 1.0, "length": "1%", "g1": "auto"},
                "digitised 3x3 curve grid with noise; fairing must lower curvature "
                "variation and extrema", )


def ship_lines() -> Spec:
    """Hull y = B/2 (1 - s^4)(1 - (1 - z/T)^2), s = 2x/L - 1 (L 6000, B 2000, T 800 mm):
    sections at x = 1500/3000/4500 and waterlines at z = 300/600, split at their
    crossings (valence-4 vertices, both pairs continuing with the surface's exact
    tangents); interior samples carry 1 mm lofting noise."""
    L, B, T = 6000.0, 2000.0, 800.0
    rng = np.random.default_rng(1889)

    def hull(x, z):
        s = 2 * x / L - 1
        return (x, B / 2 * (1 - s ** 4) * (1 - (1 - z / T) ** 2), z)

    stations, wls = (1500.0, 3000.0, 4500.0), (300.0, 600.0)
    edges, names, colors, layers = [], [], [], []
    for i, x in enumerate(stations, 1):
        zs = (0.0, *wls, T)
        for a, b in zip(zs[:-1], zs[1:]):
            edges.append(segment(lambda z, x=x: hull(x, z), a, b, 6, noise=(rng, 1.0)))
            names.append(f"section_{i}_z{int(a)}_{int(b)}")
            colors.append(BLUE), layers.append("Spanten")
    for wl in wls:
        xs = (0.0, *stations, L)
        for a, b in zip(xs[:-1], xs[1:]):
            edges.append(segment(lambda x, wl=wl: hull(x, wl), a, b, 7, noise=(rng, 1.0)))
            names.append(f"waterline_{int(wl)}_x{int(a)}_{int(b)}")
            colors.append(GREEN), layers.append("Wasserlinien")
    return Spec("ship_lines", edges, names, colors, layers, "Rumpf",
                {"tolerance": 10.0, "length": "keep", "g1": "auto"},
                "ship lines: sections and waterlines on a hull, valence-4 crossings")


def closed_loops() -> Spec:
    """A rounded rectangle |x/120|^4 + |y/70|^4 = 1 in 4 segments (one join kinked 1.3
    degrees), a 3-D three-lobed loop r = 50 (1 + 0.25 cos 3t), z = 8 sin 3t in 3
    segments (one join kinked 0.7 degrees), and one periodic spline (a single closed
    curve)."""
    a, b = 120.0, 70.0

    def superellipse(t):
        c, s = math.cos(t), math.sin(t)
        return (a * math.copysign(abs(c) ** 0.5, c), b * math.copysign(abs(s) ** 0.5, s), 0.0)

    def se_tangent(t):
        x, y, _ = superellipse(t)
        g = np.array([x ** 3 / a ** 4, y ** 3 / b ** 4, 0.0])
        return unit(np.cross([0, 0, 1.0], g))  # counter-clockwise

    edges, names = [], []
    quarters = [math.pi / 4 + k * math.pi / 2 for k in range(5)]
    for k in range(4):
        t = np.linspace(quarters[k], quarters[k + 1], 9)
        t0, t1 = se_tangent(t[0]), se_tangent(t[-1])
        if k == 1:
            t0 = kinked(t0, 1.3)
        edges.append(spline([superellipse(x) for x in t], t0, t1))
        names.append(f"window_loop_{['top', 'left', 'bottom', 'right'][k]}")

    def lobes(t):
        r = 50 * (1 + 0.25 * math.cos(3 * t))
        return (300 + r * math.cos(t), r * math.sin(t), 8 * math.sin(3 * t))

    thirds = [2 * math.pi * k / 3 for k in range(4)]
    for k in range(3):
        edges.append(segment(lobes, thirds[k], thirds[k + 1], 8, kink0=0.7 if k == 2 else 0.0))
        names.append(f"trefoil_lobe_{k + 1}")
    ring = [(150 + 60 * math.cos(t), 160 + 35 * math.sin(t), 5 * math.sin(2 * t))
            for t in np.linspace(0, 2 * math.pi, 10, endpoint=False)]
    from build123d import Edge
    edges.append(Edge.make_spline([tuple(map(float, p)) for p in ring], periodic=True))
    names.append("gasket_ring")
    n = len(edges)
    return Spec("closed_loops", edges, names, [RED] * 4 + [BLUE] * 3 + [GREEN], ["Loops"] * n,
                "Dichtung", {"tolerance": 2.0, "length": "keep", "g1": "auto"},
                "closed loops of G1-joined segments and one periodic curve")


def _edge_name(kind: str, z0: float, z1: float, counters: dict) -> str:
    level = "top" if min(z0, z1) > 14.9 else "bottom" if max(z0, z1) < 0.1 else "side"
    label = {"circle": "fillet_arc", "bspline": "spline"}.get(kind, kind)
    key = f"{level}_{label}"
    counters[key] = counters.get(key, 0) + 1
    return f"{key}_{counters[key]}"


def filleted_part() -> Spec:
    """A 120 x 60..80 x 15 mm plate with a B-spline side, vertical edges filleted
    (r 6 mm): its 24 edges (lines, circular fillet arcs, B-splines). Under the default
    ``only = "freeform"`` the lines and arcs are kept exactly."""
    from build123d import (Axis, BuildLine, BuildPart, BuildSketch, Line, Spline, extrude,
                           fillet, make_face)
    with BuildPart() as p:
        with BuildSketch():
            with BuildLine():
                Line((0, 0), (120, 0))
                Line((120, 0), (120, 60))
                Spline((120, 60), (60, 80), (0, 60))
                Line((0, 60), (0, 0))
            make_face()
        extrude(amount=15)
        fillet(p.edges().filter_by(Axis.Z), radius=6)
    from wireframe_fair.step import from_shapes
    wf = from_shapes(p.part)  # only to name the edges by kind and height
    counters, names = {}, []
    for c in wf.curves:
        (z0, z1) = c.geometry.end_points()[:, 2]
        names.append(_edge_name(c.kind, z0, z1, counters))
    colors = [{"line": GREY, "circle": BLUE}.get(c.kind, RED) for c in wf.curves]
    n = len(names)
    return Spec("filleted_part", [p.part], names, colors, ["Kanten"] * n, "Platte",
                {"tolerance": 0.05, "length": "keep", "g1": "auto", "only": "freeform"},
                "edges of a filleted plate: lines and arcs kept, B-splines faired",
                {"curves": {"faired": {"eq": False, "kind": "line"},
                            "length_change_rel": {"min": -1e-12, "max": 1e-12,
                                                  "kind": "circle"}}},
                exact=True, kinds=[c.kind for c in wf.curves])


def fixed_points() -> Spec:
    """A 3-D rail in two G1 segments (1 degree kink) and two guide curves, with noise,
    fixed interior points every 3 (``fix_every``) and two explicit points on the rail."""
    rng = np.random.default_rng(777)

    def rail(s):
        return (s, 30 * math.sin(s / 50), 10 * math.cos(s / 70))

    def guide(off):
        return lambda s: (s, off + 15 * math.sin(s / 40 + 1), 40 + 5 * math.sin(s / 30))

    edges = [segment(rail, 0, 150, 9, noise=(rng, 0.3)),
             segment(rail, 150, 300, 9, noise=(rng, 0.3), kink0=1.0),
             segment(guide(-60), 0, 300, 12, noise=(rng, 0.3)),
             segment(guide(60), 0, 300, 12, noise=(rng, 0.3))]
    names = ["handrail_lower", "handrail_upper", "guide_left", "guide_right"]
    # points on the input curves themselves (the noisy rail, mid-domain of each segment),
    # to 1e-9 mm as a designer would type them (the last digits of an evaluation are
    # round-off, which changes with the evaluator: case.toml must be reproducible)
    from wireframe_fair.step import from_shapes
    pins = [[round(float(v), 9) for v in c.geometry(np.array([np.mean(c.geometry.domain)]))[0]]
            for c in from_shapes(edges[:2]).curves]
    return Spec("fixed_points", edges, names, [RED, RED, GREEN, GREEN], ["Fixpunkte"] * 4,
                "Geländer", {"tolerance": 2.0, "length": "keep", "g1": "auto",
                             "fix_every": 3, "fix_points": pins},
                "curves with interior fixed points that must hold to 1e-9 x diagonal")


def car_body_g2() -> Spec:
    """:func:`car_body` with curvature-continuous joins: every smooth join made G2, the
    fender and rear belt ends taking each other's curvature vectors."""
    return dataclasses.replace(car_body(), name="car_body_g2",
                               options={**car_body().options, "continuity": "g2"},
                               about="car-body feature lines and sections with G2 joins "
                                     "(curvature vectors equal), corners where sections meet")


def ship_lines_g2() -> Spec:
    """:func:`ship_lines` with curvature-continuous joins: at every crossing both pairs
    of a section or waterline continue with equal curvature vectors, within the G1
    case's tolerance."""
    return dataclasses.replace(ship_lines(), name="ship_lines_g2",
                               options={**ship_lines().options, "continuity": "g2"},
                               about="ship lines with G2 joins: sections and waterlines "
                                     "curvature-continuous through their crossings")


CASES = {f.__name__: f for f in (car_body, noisy_network, ship_lines, closed_loops,
                                 filleted_part, fixed_points, car_body_g2, ship_lines_g2)}

#: Bounds set from measured runs (``wireframe-fair check cases/ --json``, flow 4.12,
#: fairing.py of 2025-12-13; measured values in the comments, margin about 1.5x on
#: deviations, 10x on curvature variation); merged over (and only tightening) the
#: acceptance bounds. The inputs are noted for the curvature bounds: the faired values
#: must stay far below them.
MEASURED: dict[str, dict] = {
    # max_deviation 4.50 (tolerance 5: the bound stays at the tolerance)
    "car_body": {},
    "noisy_network": {
        # max_deviation 0.543; max_length_change_rel 1.04e-3 (band 1%); less fair 0
        "summary": {"max_deviation": {"max": 0.8}, "curves_less_fair": {"eq": 0}},
        # variation out <= 5.5e-7 (in >= 4.9e-4), extrema out <= 1 (in >= 24)
        "curves": {"curvature_variation_out": {"max": 5e-6},
                   "curvature_extrema_out": {"max": 2}}},
    "ship_lines": {
        # max_deviation 9.00 (tolerance 10); less fair 0; extrema out <= 5 (in 5..10)
        "summary": {"max_deviation": {"max": 9.5}, "curves_less_fair": {"eq": 0}},
        "curves": {"curvature_extrema_out": {"max": 6}}},
    # max_deviation 1.80: the run stops at the tolerance tube (tolerance 2)
    "closed_loops": {},
    # max_deviation 0.367; max_fixed_point_error 5.7e-14
    "fixed_points": {"summary": {"max_deviation": {"max": 0.6}}},
    # not measured yet: fairing fails (FlowBlowUp on the straight degree-2 B-splines)
    "filleted_part": {},
}


# --------------------------------------------------------------------------- writing


def wireframe_of(spec: Spec):
    from wireframe_fair.step import from_shapes
    wf = from_shapes(spec.edges, spec.names)
    curves = [dataclasses.replace(c, color=col, layer=lay, part=spec.part)
              for c, col, lay in zip(wf.curves, spec.colors, spec.layers)]
    return wf.with_curves(curves)


def _merge(a: dict, b: dict) -> dict:
    """Bounds ``b`` over ``a``; a ``max``/``min`` of ``b`` may only tighten ``a``'s."""
    out = {k: {kk: dict(vv) for kk, vv in v.items()} for k, v in a.items()}
    for sec, bounds in b.items():
        for key, bound in bounds.items():
            old = out.setdefault(sec, {}).get(key, {})
            if "max" in old and "max" in bound and bound["max"] > old["max"]:
                raise ValueError(f"{sec}.{key}: max {bound['max']} loosens {old['max']}")
            if "min" in old and "min" in bound and bound["min"] < old["min"]:
                raise ValueError(f"{sec}.{key}: min {bound['min']} loosens {old['min']}")
            out[sec][key] = {**old, **bound}
    return out


def _count_joins(spec: Spec, wf) -> tuple[int, int]:
    """(G1 joins, corner joins) the driver must find: pairs of ``graph.build_graph``."""
    from wireframe_fair.model.graph import build_graph
    g = build_graph(wf, angle_deg=spec.options.get("angle"))
    return sum(j.smooth for j in g.joins), sum(not j.smooth for j in g.joins)


def acceptance_bounds(spec: Spec, wf) -> dict:
    """The acceptance bounds every case carries (see the module docstring): counts
    exact, G1 angle, join positions, corner angles, fixed points, kept length,
    deviation within the tolerance."""
    diag = wf.diagonal()
    g1, corners = _count_joins(spec, wf)
    freeform = spec.options.get("only", "freeform") == "freeform"
    from wireframe_fair.model.graph import exact_shape
    # exact lines and arcs written as B-splines (fillet arcs) are kept like lines
    faired = (sum(c.kind == "bspline" and exact_shape(c.geometry) is None for c in wf.curves)
              if freeform else len(wf.curves))
    s = {"curves": {"eq": len(wf.curves)}, "faired_curves": {"eq": faired},
         "g1_joins": {"eq": g1}, "corner_joins": {"eq": corners},
         "max_deviation": {"max": float(spec.options["tolerance"])},
         "max_position_error": {"max": _sig(POSITION_REL * diag)}}
    if g1:
        s["max_g1_angle_deg"] = {"max": G1_ANGLE_MAX}
        if spec.options.get("continuity") == "g2":
            s["max_g2_jump_rel"] = {"max": G2_JUMP_MAX}
    if corners and spec.options.get("tangent") == "fixed":
        # corners keep their own tangents; with tangent = "free" a G1 pair through the
        # same vertex may turn, which changes the corner's angle to it
        s["max_corner_angle_change_deg"] = {"max": CORNER_ANGLE_MAX}
    if spec.options.get("fix_every") or spec.options.get("fix_points"):
        s["max_fixed_point_error"] = {"max": _sig(FIXED_REL * diag)}
    mode = str(spec.options.get("length", "keep"))
    if mode == "keep":
        s["max_length_change_rel"] = {"max": LENGTH_KEEP_MAX}
    elif mode.endswith("%"):
        s["max_length_change_rel"] = {"max": float(mode[:-1]) / 100}
    return {"summary": s}


def _sig(x: float) -> float:
    """``x`` rounded to 6 significant digits (readable bounds)."""
    return float(f"{x:.6g}")


def toml_text(spec: Spec) -> str:
    lines = [f"# {spec.about}", "# written by cases/make_cases.py; see docs/cases.md"]
    for k, v in spec.options.items():
        lines.append(f"{k} = {json.dumps(v)}")
    return "\n".join(lines) + "\n"


def write_exact(spec: Spec, path: Path) -> None:
    """Write the edges of ``spec`` with their own OCCT geometry (LINE, CIRCLE,
    B_SPLINE_CURVE_WITH_KNOTS entities), names, colours and layers, through the same
    XCAF writer settings as ``write_step`` (which writes every curve as a B-spline)."""
    from OCP.BRep import BRep_Builder
    from OCP.IFSelect import IFSelect_ReturnStatus
    from OCP.Quantity import Quantity_Color, Quantity_TypeOfColor
    from OCP.STEPCAFControl import STEPCAFControl_Controller, STEPCAFControl_Writer
    from OCP.STEPControl import STEPControl_StepModelType
    from OCP.TDataStd import TDataStd_Name
    from OCP.TDocStd import TDocStd_Document
    from OCP.TopoDS import TopoDS_Compound
    from OCP.UnitsMethods import UnitsMethods_LengthUnit
    from OCP.XCAFDoc import XCAFDoc_ColorType, XCAFDoc_DocumentTool
    from wireframe_fair.step._ocp import ext_string, set_statics
    from wireframe_fair.step._ocp_write import STEP_SCHEMA, WRITE_STATICS
    from wireframe_fair.step.shapes import _edges, _topods
    STEPCAFControl_Controller.Init_s()
    set_statics({**WRITE_STATICS, "write.step.unit": "MM", "write.step.schema":
                 STEP_SCHEMA["AP214"]})
    doc = TDocStd_Document(ext_string("XmlXCAF"))
    XCAFDoc_DocumentTool.SetLengthUnit_s(doc, 1.0,
                                         UnitsMethods_LengthUnit.UnitsMethods_LengthUnit_Millimeter)
    shapes = XCAFDoc_DocumentTool.ShapeTool_s(doc.Main())
    colors = XCAFDoc_DocumentTool.ColorTool_s(doc.Main())
    layers = XCAFDoc_DocumentTool.LayerTool_s(doc.Main())
    edges = _edges(_topods(spec.edges))
    builder, compound = BRep_Builder(), TopoDS_Compound()
    builder.MakeCompound(compound)
    for e in edges:
        builder.Add(compound, e)
    label = shapes.AddShape(compound, False)
    TDataStd_Name.Set_s(label, ext_string(spec.part))
    for e, name, col, lay in zip(edges, spec.names, spec.colors, spec.layers):
        sub = shapes.AddSubShape(label, e)
        TDataStd_Name.Set_s(sub, ext_string(name))
        colors.SetColor(sub, Quantity_Color(*col, Quantity_TypeOfColor.Quantity_TOC_RGB),
                        XCAFDoc_ColorType.XCAFDoc_ColorCurv)
        layers.SetLayer(sub, ext_string(lay), False)
    writer = STEPCAFControl_Writer()
    for mode in ("SetColorMode", "SetNameMode", "SetLayerMode"):
        getattr(writer, mode)(True)
    if not writer.Transfer(doc, STEPControl_StepModelType.STEPControl_AsIs):
        raise RuntimeError("OCCT transfer to STEP failed")
    if writer.Write(str(path)) != IFSelect_ReturnStatus.IFSelect_RetDone:
        raise RuntimeError(f"OCCT writer failed on {path}")


def _check_written(spec: Spec, wf) -> None:
    """The written file reads back with the names and kinds given."""
    got = [c.name for c in wf.curves]
    if got != list(spec.names):
        raise RuntimeError(f"{spec.name}: names read back {got[:4]}..., wrote {spec.names[:4]}...")
    if spec.kinds is not None and [c.kind for c in wf.curves] != list(spec.kinds):
        raise RuntimeError(f"{spec.name}: curve kinds changed in the file")


def write_case(spec: Spec, out: Path) -> Path:
    from wireframe_fair.step import read_step, write_step
    from wireframe_fair.pipeline.options import FairOptions
    FairOptions.from_dict(spec.options)  # the options must be valid
    folder = out / spec.name
    folder.mkdir(parents=True, exist_ok=True)
    if spec.exact:
        write_exact(spec, folder / "input.step")
    else:
        write_step(wireframe_of(spec), folder / "input.step")
    wf = read_step(folder / "input.step")
    _check_written(spec, wf)
    expected = _merge(_merge(acceptance_bounds(spec, wf), spec.bounds),
                      MEASURED.get(spec.name, {}))
    (folder / "case.toml").write_text(toml_text(spec), encoding="utf-8")
    (folder / "expected.json").write_text(json.dumps(expected, indent=2, ensure_ascii=False)
                                          + "\n", encoding="utf-8")
    return folder


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--out", type=Path, default=HERE, help="folder of the cases (default: "
                    "the folder of this script)")
    ap.add_argument("-k", dest="only", default=None, help="only cases whose name contains this")
    args = ap.parse_args(argv)
    for name, make in CASES.items():
        if args.only and args.only not in name:
            continue
        folder = write_case(make(), args.out)
        print(f"wrote {folder}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
