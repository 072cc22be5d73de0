"""Write curves through ``STEPCAFControl_Writer`` from an XCAF document (in process).

One free shape (a compound of edges, one STEP product) per part; one edge per curve,
registered as a sub-shape label carrying its name (``TDataStd_Name``), curve colour
(``XCAFDoc_ColorCurv``) and layer (``XCAFDoc_LayerTool``). The document's length unit
and ``write.step.unit`` are both the output unit, so coordinates are written as given.
Non-ASCII names are written in ``\\X2\\``/``\\X4\\`` escapes: the file is pure ASCII.
"""

from __future__ import annotations

import io
import re

import numpy as np

from OCP.BRep import BRep_Builder
from OCP.BRepBuilderAPI import BRepBuilderAPI_MakeEdge
from OCP.Geom import Geom_BSplineCurve
from OCP.gp import gp_Pnt
from OCP.Quantity import Quantity_Color, Quantity_TypeOfColor
from OCP.STEPCAFControl import STEPCAFControl_Controller, STEPCAFControl_Writer
from OCP.STEPControl import STEPControl_StepModelType
from OCP.StepData import StepData_StepWriter
from OCP.TColgp import TColgp_Array1OfPnt
from OCP.TColStd import TColStd_Array1OfInteger, TColStd_Array1OfReal
from OCP.TCollection import TCollection_ExtendedString
from OCP.TDataStd import TDataStd_Name
from OCP.TDocStd import TDocStd_Document
from OCP.TopoDS import TopoDS_Compound
from OCP.UnitsMethods import UnitsMethods_LengthUnit
from OCP.XCAFDoc import XCAFDoc_ColorType, XCAFDoc_DocumentTool

from ._ocp import ext_string, set_statics
from .encoding import OCCT_MAX_STRING, escape_step_text

__all__ = ["write_plain", "STEP_UNIT", "STEP_SCHEMA", "WRITE_STATICS", "REAL_FORMAT",
           "unwrap_strings"]

#: printf format of every real in the written file: 16 significant digits. OCCT's own
#: writer keeps 12 decimals (13 significant digits; absolute 5e-13 for values in
#: [0.1, 1000)), which turns a G1 join carried by a control leg of length l at
#: coordinates |x| by up to ~5e-13 |x| / l rad (docs/step-io.md). "%.15E" is at most
#: 23 characters for any double (OCCT formats a real into a 24-byte buffer, so "%.16E"
#: with a three-digit exponent would overflow it), and zero suppression stays off (OCCT
#: scans only 16 characters for the exponent and cuts a longer number there).
REAL_FORMAT = "%.15E"

#: our unit name -> write.step.unit value
STEP_UNIT = {"mm": "MM", "cm": "CM", "m": "M", "inch": "INCH", "foot": "FT", "um": "UM",
             "km": "KM", "mile": "MI"}
#: schema request -> write.step.schema value
STEP_SCHEMA = {"AP214": "AP214IS", "AP242": "AP242DIS", "AP203": "AP203"}

WRITE_STATICS = {
    "write.step.assembly": 0, "write.step.nonmanifold": 0, "write.precision.mode": 0,
    "write.surfacecurve.mode": 1, "write.step.vertex.mode": 0,
    "write.stepcaf.subshapes.name": 1, "write.step.product.name": "wireframe",
    "write.step.codepage": "UTF8", "xstep.cascade.unit": "MM",
}


def _array_real(values) -> TColStd_Array1OfReal:
    arr = TColStd_Array1OfReal(1, len(values))
    for i, v in enumerate(values, start=1):
        arr.SetValue(i, float(v))
    return arr


def _bspline(c: dict) -> Geom_BSplineCurve:
    """Geom_BSplineCurve from flat knots (distinct knots + multiplicities)."""
    knots, mults = np.unique(np.asarray(c["knots"], float), return_counts=True)
    poles = TColgp_Array1OfPnt(1, len(c["poles"]))
    for i, p in enumerate(np.asarray(c["poles"], float), start=1):
        poles.SetValue(i, gp_Pnt(*map(float, p)))
    m = TColStd_Array1OfInteger(1, len(mults))
    for i, v in enumerate(mults, start=1):
        m.SetValue(i, int(v))
    if c["weights"] is None:
        return Geom_BSplineCurve(poles, _array_real(knots), m, int(c["degree"]), False)
    return Geom_BSplineCurve(poles, _array_real(c["weights"]), _array_real(knots), m,
                             int(c["degree"]), False)


def _edge(c: dict):
    curve = _bspline(c)
    u0, u1 = c["domain"]
    maker = BRepBuilderAPI_MakeEdge(curve, float(u0), float(u1))
    if not maker.IsDone():
        raise ValueError(f"curve {c['name'] or '#?'}: OCCT cannot make an edge "
                         f"({maker.Error()})")
    return maker.Edge()


def _add_part(doc, name: str, curves: list):
    shapes = XCAFDoc_DocumentTool.ShapeTool_s(doc.Main())
    colors = XCAFDoc_DocumentTool.ColorTool_s(doc.Main())
    layers = XCAFDoc_DocumentTool.LayerTool_s(doc.Main())
    builder, compound = BRep_Builder(), TopoDS_Compound()
    builder.MakeCompound(compound)
    edges = [_edge(c) for c in curves]
    for e in edges:
        builder.Add(compound, e)
    label = shapes.AddShape(compound, False)
    TDataStd_Name.Set_s(label, ext_string(name))
    for c, e in zip(curves, edges):
        sub = shapes.AddSubShape(label, e)
        if sub.IsNull():
            raise ValueError(f"curve {c['name']!r}: sub-shape label not created")
        if c["name"]:
            TDataStd_Name.Set_s(sub, ext_string(c["name"]))
        if c["color"] is not None:
            colors.SetColor(sub, Quantity_Color(*map(float, c["color"]),
                                                Quantity_TypeOfColor.Quantity_TOC_RGB),
                            XCAFDoc_ColorType.XCAFDoc_ColorCurv)
        if c["layer"]:
            layers.SetLayer(sub, ext_string(c["layer"]), False)


_WRAPPED_STRING = re.compile(rb"'(?:[^']|'[\r\n]+'|'')*'")


def unwrap_strings(raw: bytes) -> bytes:
    """OCCT's writer breaks string literals longer than a line with a bare line break,
    counting bytes: the break may fall inside a multi-byte UTF-8 character or between
    the two quotes of an escaped ``''``. Line breaks are not part of a STEP string, so
    they are removed from every string literal (a quote, line breaks and a quote is a
    broken ``''``: two string literals are never adjacent in STEP syntax)."""
    if b"\n'" not in raw and b"'\r" not in raw and b"'\n" not in raw:
        return raw
    return _WRAPPED_STRING.sub(lambda m: m.group(0).replace(b"\r", b"").replace(b"\n", b""),
                               raw)


def write_plain(parts: list, path: str, unit: str, unit_mm: float, schema: str) -> None:
    """Write ``parts`` = [(part name, [curve dicts])] to ``path``; raises RuntimeError
    with OCCT's status when the writer does not report RetDone."""
    STEPCAFControl_Controller.Init_s()
    writer = STEPCAFControl_Writer()
    set_statics({**WRITE_STATICS, "write.step.unit": STEP_UNIT.get(unit, "MM"),
                 "write.step.schema": schema})
    doc = TDocStd_Document(TCollection_ExtendedString("XmlXCAF"))
    XCAFDoc_DocumentTool.SetLengthUnit_s(doc, unit_mm,
                                         UnitsMethods_LengthUnit.UnitsMethods_LengthUnit_Millimeter)
    for name, curves in parts:
        _add_part(doc, name, curves)
    for mode in ("SetColorMode", "SetNameMode", "SetLayerMode"):
        getattr(writer, mode)(True)
    for mode in ("SetPropsMode", "SetSHUOMode", "SetDimTolMode", "SetMaterialMode"):
        if hasattr(writer, mode):
            getattr(writer, mode)(False)
    if not writer.Transfer(doc, STEPControl_StepModelType.STEPControl_AsIs):
        raise RuntimeError("OCCT transfer to STEP failed")
    # the model is written by a StepData_StepWriter of our own (what writer.Write does
    # inside, with OCCT's default real format): the same file but for REAL_FORMAT
    session = writer.ChangeWriter()
    model = session.Model()
    if model is None:
        raise RuntimeError("OCCT transfer to STEP produced no model")
    out = StepData_StepWriter(model)
    out.FloatWriter().SetFormat(REAL_FORMAT)
    out.SendModel(session.WS().Protocol())
    buf = io.BytesIO()
    if not out.Print(buf):
        raise RuntimeError("OCCT STEP writer could not print the model")
    # OCCT writes non-ASCII names as raw UTF-8, and wraps long strings at byte positions
    # (inside a UTF-8 character, between the quotes of a '' pair): join them, then write
    # STEP's own escapes (ISO 10303-21 \X2\...\X0\), so the file is pure ASCII
    try:
        text = unwrap_strings(buf.getvalue()).decode("utf-8")
    except UnicodeDecodeError as exc:
        raise RuntimeError(f"OCCT wrote a string that is not UTF-8 ({exc.reason})") from None
    text = escape_step_text(text, max_bytes=OCCT_MAX_STRING)
    with open(path, "wb") as fh:
        fh.write(text.encode("utf-8"))  # ASCII but for literals escapes make too long
