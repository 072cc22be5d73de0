"""The one boundary to Open CASCADE (OCP) shared by reading and writing.

Everything here returns plain Python/numpy data. OCCT settings are process-global
(``Interface_Static``) and other libraries change them, so every read and write sets
all of its settings explicitly first (../shared/docs/step-io.md).
"""

from __future__ import annotations

import numpy as np

from OCP.BRep import BRep_Tool
from OCP.BRepAdaptor import BRepAdaptor_Curve
from OCP.GeomAbs import GeomAbs_CurveType
from OCP.Geom import Geom_BSplineCurve, Geom_TrimmedCurve
from OCP.GeomConvert import GeomConvert
from OCP.Interface import Interface_Static
from OCP.TCollection import TCollection_ExtendedString
from OCP.TDataStd import TDataStd_Name
from OCP.TDF import TDF_Label
from OCP.TopAbs import TopAbs_REVERSED

def _silence_occt():
    """The library never prints: drop OCCT's console printers (the reader child's
    stdout is discarded anyway; the writer runs in the caller's process)."""
    from OCP.Message import Message
    messenger = Message.DefaultMessenger_s()
    printers = messenger.Printers()
    for p in [printers.Value(i) for i in range(1, printers.Length() + 1)] \
            if hasattr(printers, "Value") else list(printers):
        messenger.RemovePrinter(p)


_silence_occt()

__all__ = ["set_statics", "nurbs_of_edge", "edge_kind", "label_name", "ext_string",
           "UNIT_MM", "unit_of_names", "KIND_OF_TYPE", "bspline_arrays", "exact_bspline",
           "reversed_arrays"]

#: file unit name -> (our name, millimetres per unit)
UNIT_MM = {
    "MILLIMETRE": ("mm", 1.0), "MM": ("mm", 1.0), "CENTIMETRE": ("cm", 10.0),
    "METRE": ("m", 1000.0), "M": ("m", 1000.0), "INCH": ("inch", 25.4),
    "FOOT": ("foot", 304.8), "MICROMETRE": ("um", 1e-3), "KILOMETRE": ("km", 1e6),
    "MILE": ("mile", 1609344.0),
}

KIND_OF_TYPE = {
    GeomAbs_CurveType.GeomAbs_Line: "line", GeomAbs_CurveType.GeomAbs_Circle: "circle",
    GeomAbs_CurveType.GeomAbs_Ellipse: "ellipse",
    GeomAbs_CurveType.GeomAbs_Parabola: "parabola",
    GeomAbs_CurveType.GeomAbs_Hyperbola: "hyperbola",
    GeomAbs_CurveType.GeomAbs_BSplineCurve: "bspline",
    GeomAbs_CurveType.GeomAbs_BezierCurve: "bspline",
}


def unit_of_names(names) -> tuple[str, float | None]:
    """The file's length unit from ``STEPControl_Reader.FileUnits`` names."""
    for n in names:
        key = n.strip().upper().replace(" ", "")
        if key in UNIT_MM:
            return UNIT_MM[key]
    return "unknown", None


def set_statics(values: dict) -> dict:
    """Set every ``Interface_Static`` given; returns {name: accepted?}."""
    done = {}
    for name, value in values.items():
        if isinstance(value, int):
            done[name] = bool(Interface_Static.SetIVal_s(name, value))
        elif isinstance(value, float):
            done[name] = bool(Interface_Static.SetRVal_s(name, value))
        else:
            done[name] = bool(Interface_Static.SetCVal_s(name, str(value)))
    return done


def ext_string(text: str) -> TCollection_ExtendedString:
    """A Python str as an OCCT extended string (UTF-8 decoded, non-ASCII kept)."""
    return TCollection_ExtendedString(text, True)


def label_name(label: TDF_Label) -> str | None:
    """The TDataStd_Name of a label, or None (checks IsAttribute first: FindAttribute on
    a label without the attribute segfaults)."""
    if label.IsNull() or not label.IsAttribute(TDataStd_Name.GetID_s()):
        return None
    attr = TDataStd_Name()
    if not label.FindAttribute(TDataStd_Name.GetID_s(), attr):
        return None
    return attr.Get().ToExtString()


def edge_kind(edge) -> str:
    return KIND_OF_TYPE.get(BRepAdaptor_Curve(edge).GetType(), "other")


def _flat_knots(bs: Geom_BSplineCurve) -> np.ndarray:
    knots, mults = [], []
    for i in range(1, bs.NbKnots() + 1):
        knots.append(bs.Knot(i))
        mults.append(bs.Multiplicity(i))
    return np.repeat(np.asarray(knots, float), mults)


def bspline_arrays(bs: Geom_BSplineCurve) -> dict:
    """Plain arrays of a non-periodic Geom_BSplineCurve: degree, flat knots, poles,
    weights (None if polynomial), domain."""
    n = bs.NbPoles()
    poles = np.array([[bs.Pole(i).X(), bs.Pole(i).Y(), bs.Pole(i).Z()]
                      for i in range(1, n + 1)], float)
    weights = (np.array([bs.Weight(i) for i in range(1, n + 1)], float)
               if bs.IsRational() else None)
    return {"degree": int(bs.Degree()), "knots": _flat_knots(bs), "poles": poles,
            "weights": weights, "domain": (bs.FirstParameter(), bs.LastParameter())}


def exact_bspline(curve, first: float, last: float) -> Geom_BSplineCurve:
    """The exact B-spline of ``curve`` over [first, last], non-periodic.

    B-splines are segmented (knot insertion; periodic ones first, so a range across
    the seam works) and unperiodised; lines and conics go through GeomConvert, which is
    exact (rational for conics)."""
    while isinstance(curve, Geom_TrimmedCurve):
        curve = curve.BasisCurve()
    if isinstance(curve, Geom_BSplineCurve):
        bs = curve.Copy()  # the bindings return the most derived type
        tol = 1e-12 * max(1.0, abs(first), abs(last))
        if bs.IsPeriodic() or first > bs.FirstParameter() + tol or last < bs.LastParameter() - tol:
            bs.Segment(first, last)
        if bs.IsPeriodic():
            bs.SetNotPeriodic()
        return bs
    return GeomConvert.CurveToBSplineCurve_s(Geom_TrimmedCurve(curve, first, last))


def reversed_arrays(d: dict) -> dict:
    """The same curve traversed backwards: u -> a + b - u (a, b the domain)."""
    a, b = d["domain"]
    s = a + b
    w = None if d["weights"] is None else d["weights"][::-1].copy()
    return {**d, "knots": (s - d["knots"][::-1]).copy(), "poles": d["poles"][::-1].copy(),
            "weights": w, "domain": (s - b, s - a)}


def nurbs_of_edge(edge) -> dict | None:
    """Exact NURBS arrays of an edge's 3-D curve over the edge's range, in the edge's
    direction (orientation REVERSED flips it); None if the edge has no 3-D curve."""
    curve = BRep_Tool.Curve_s(edge, 0.0, 0.0)
    if curve is None:
        return None
    first, last = BRep_Tool.Range_s(edge)
    d = bspline_arrays(exact_bspline(curve, first, last))
    if edge.Orientation() == TopAbs_REVERSED:
        d = reversed_arrays(d)
    return d
