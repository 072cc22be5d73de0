"""Read a STEP file with ``STEPCAFControl_Reader`` into plain data (runs in the child).

Never call this in a process that must survive: some inputs segfault OCCT. The parent
(:mod:`wireframe_fair.step.read`) runs it through :mod:`wireframe_fair.step._child`.

Result (all plain Python / numpy): ``status``, ``unit``/``unit_mm``/``unit_names``,
``n_model_entities``, ``load_checks``/``transfer_checks`` as ``(model_index, severity,
text)``, ``curves`` (dicts with NURBS arrays and ``kind``, ``name``, ``color``,
``layer``, ``part``, ``model_index``, ``source``), ``degenerated`` (count of
degenerated edges skipped), ``lost`` as ``(model_index, reason)``.
"""

from __future__ import annotations

import time

import numpy as np

from OCP.BRep import BRep_Tool
from OCP.BRepAdaptor import BRepAdaptor_Curve
from OCP.IFSelect import IFSelect_ReturnStatus
from OCP.Quantity import Quantity_Color
from OCP.StepData import StepData_Factors
from OCP.StepGeom import StepGeom_BoundedCurve, StepGeom_Curve
from OCP.StepShape import StepShape_EdgeCurve, StepShape_GeometricSet
from OCP.StepToGeom import StepToGeom
from OCP.STEPCAFControl import STEPCAFControl_Controller, STEPCAFControl_Reader
from OCP.TColStd import TColStd_SequenceOfAsciiString
from OCP.TCollection import TCollection_ExtendedString
from OCP.TDF import TDF_ChildIterator, TDF_Label, TDF_LabelSequence
from OCP.TDocStd import TDocStd_Document
from OCP.TopAbs import TopAbs_EDGE
from OCP.TopExp import TopExp
from OCP.TopLoc import TopLoc_Location
from OCP.TopoDS import TopoDS
from OCP.TopTools import TopTools_IndexedMapOfShape
from OCP.UnitsMethods import UnitsMethods_LengthUnit
from OCP.XCAFDoc import (XCAFDoc_ColorTool, XCAFDoc_ColorType, XCAFDoc_DocumentTool,
                          XCAFDoc_ShapeTool)

from ._ocp import (bspline_arrays, edge_kind, exact_bspline, label_name, nurbs_of_edge,
                   reversed_arrays, set_statics, unit_of_names)

__all__ = ["READ_STATICS", "read_plain"]

#: Every reader setting, set before each read (process-global in OCCT).
READ_STATICS = {
    "read.step.product.mode": 1, "read.step.product.context": 1,
    "read.step.shape.repr": 1, "read.step.assembly.level": 1,
    "read.step.shape.relationship": 1, "read.step.shape.aspect": 1,
    "read.step.constructivegeom.relationship": 0, "read.step.nonmanifold": 0,
    "read.step.ideas": 0, "read.step.all.shapes": 0,
    "read.stepcaf.subshapes.name": 1, "read.step.codepage": "UTF8",
    "read.precision.mode": 0, "read.maxprecision.mode": 0, "read.maxprecision.val": 1.0,
    "read.surfacecurve.mode": 0, "xstep.cascade.unit": "MM",
}

#: OCCT's Precision::Infinite() is 2e100: an edge range this large is an unbounded curve.
UNBOUNDED = 1e99

_COLOR_TYPES = (XCAFDoc_ColorType.XCAFDoc_ColorCurv, XCAFDoc_ColorType.XCAFDoc_ColorGen)


def _checks(iterator, severity_all=True) -> list:
    out = []
    iterator.Start()
    while iterator.More():
        ch, num = iterator.Value(), iterator.Number()
        for i in range(1, ch.NbFails() + 1):
            out.append((num, "fail", ch.CFail(i, True)))
        for i in range(1, ch.NbWarnings() + 1):
            out.append((num, "warning", ch.CWarning(i, True)))
        iterator.Next()
    return out


class _Context:
    """Reader, document tools and the model-entity index (pybind keeps one Python
    object per C++ pointer while the objects are alive, so ``id()`` identifies them;
    ``Interface_InterfaceModel.Number`` answers 0 through the bindings)."""

    def __init__(self, reader, doc):
        self.reader = reader
        ws = reader.Reader().WS()
        self.model = ws.Model()
        self.tr = ws.TransferReader()
        self.entities = [self.model.Value(i) for i in range(1, self.model.NbEntities() + 1)]
        self.index = {id(e): i + 1 for i, e in enumerate(self.entities)}
        self.shapes = XCAFDoc_DocumentTool.ShapeTool_s(doc.Main())
        self.colors = XCAFDoc_DocumentTool.ColorTool_s(doc.Main())
        self.layers = XCAFDoc_DocumentTool.LayerTool_s(doc.Main())
        self.curves, self.lost, self.mapped = [], [], set()
        self.degenerated = 0
        self.set_names = _single_item_set_names(self.entities)
        self.unbounded = []
        tp = self.tr.TransientProcess()
        self.bound = {}
        for k in range(1, tp.NbMapped() + 1):
            i = self.index.get(id(tp.Mapped(k)))
            if i is not None:
                self.bound[i] = bool(tp.MapItem(k).HasResult())

    def model_index(self, shape) -> int | None:
        ent = self.tr.EntityFromShapeResult(shape, 1)
        return None if ent is None else self.index.get(id(ent))

    def color(self, label):
        c = Quantity_Color()
        for t in _COLOR_TYPES:
            if XCAFDoc_ColorTool.GetColor_s(label, t, c):
                return (c.Red(), c.Green(), c.Blue())
        return None

    def layer(self, label):
        seq = self.layers.GetLayers(label)
        if seq is None or seq.Length() == 0:
            return None
        # blanks around a layer name are insignificant (the OCCT writer strips them)
        return seq.Value(1).ToExtString().strip() or None


def _own_name(ent) -> str:
    if ent is None or not hasattr(ent, "Name"):
        return ""
    name = ent.Name()
    text = "" if name is None else name.ToCString()
    return "" if text.upper() == "NONE" else text


def _entity_name(ent, set_names=None) -> str:
    """The entity's name; an edge's curve's name; else the name of a curve set holding
    only this item (OCCT writes per-curve names that way)."""
    text = _own_name(ent)
    if not text and isinstance(ent, StepShape_EdgeCurve):
        text = _own_name(ent.EdgeGeometry())
    if not text and set_names:
        text = set_names.get(id(ent), "")
    return text


def _single_item_set_names(entities) -> dict:
    out = {}
    for ent in entities:
        if isinstance(ent, StepShape_GeometricSet) and ent.Elements().Length() == 1:
            item = ent.Elements().Value(1).Value()
            if item is not None and _own_name(ent):
                out[id(item)] = _own_name(ent)
    return out


def _sub_labels(ctx, label, edges):
    """{edge map index: attributes} from the part's sub-shape labels (edges or groups)."""
    attrs = {}
    it = TDF_ChildIterator(label, False)
    while it.More():
        sub = it.Value()
        shape = ctx.shapes.GetShape_s(sub)
        if not shape.IsNull():
            info = {"name": label_name(sub), "color": ctx.color(sub), "layer": ctx.layer(sub)}
            sub_edges = TopTools_IndexedMapOfShape()
            TopExp.MapShapes_s(shape, TopAbs_EDGE, sub_edges)
            single = sub_edges.Size() == 1
            for k in range(1, sub_edges.Size() + 1):
                j = edges.FindIndex(sub_edges.FindKey(k))
                if j:
                    old = attrs.get(j, {})
                    attrs[j] = {key: old.get(key) or (v if (single or key != "name") else None)
                                for key, v in info.items()}
        it.Next()
    return attrs


def _edge_ends(edge) -> np.ndarray:
    """(2, 3) end points of an edge in its part's own coordinates (unplaced)."""
    a = BRepAdaptor_Curve(TopoDS.Edge_s(edge.Located(TopLoc_Location())))
    p, q = a.Value(a.FirstParameter()), a.Value(a.LastParameter())
    return np.array([[p.X(), p.Y(), p.Z()], [q.X(), q.Y(), q.Z()]])


def _vertex_xyz(vertex):
    try:
        pt = vertex.VertexGeometry()
        return [pt.CoordinatesValue(i) for i in range(1, pt.NbCoordinates() + 1)]
    except Exception:  # not a vertex_point with a cartesian point: cannot match it
        return None


def _unread_edges(ctx) -> list:
    """EDGE_CURVE entities that gave no mapped edge, with their vertex points (file
    coordinates), so the parent can match them with edges rebuilt by shape healing."""
    out = []
    for i, ent in enumerate(ctx.entities, start=1):
        if isinstance(ent, StepShape_EdgeCurve) and i not in ctx.mapped:
            out.append((i, _vertex_xyz(ent.EdgeStart()), _vertex_xyz(ent.EdgeEnd())))
    return out


def _part_edges(ctx, label, loc: TopLoc_Location, part_attrs: dict):
    """Every edge of a simple shape label, placed by ``loc``."""
    shape = ctx.shapes.GetShape_s(label)
    edges = TopTools_IndexedMapOfShape()
    TopExp.MapShapes_s(shape, TopAbs_EDGE, edges)
    attrs = _sub_labels(ctx, label, edges)
    part = label_name(label)
    own = {"color": ctx.color(label), "layer": ctx.layer(label)}
    for j in range(1, edges.Size() + 1):
        edge = TopoDS.Edge_s(edges.FindKey(j))
        if BRep_Tool.Degenerated_s(edge):
            ctx.degenerated += 1
            continue
        idx = ctx.model_index(edge)
        ctx.mapped.add(idx)
        first, last = BRep_Tool.Range_s(edge)
        if max(abs(first), abs(last)) >= UNBOUNDED:
            ctx.unbounded.append(idx)
            continue
        try:
            geo = nurbs_of_edge(TopoDS.Edge_s(edge.Moved(loc)))
        except Exception as exc:  # OCCT conversion errors: this edge is lost, not the file
            ctx.lost.append((idx, f"edge curve not convertible to NURBS: {exc}"))
            continue
        if geo is None:
            ctx.lost.append((idx, "edge has no 3-D curve"))
            continue
        a = attrs.get(j, {})
        own_name = a.get("name") if (a.get("name") or "").upper() != "NONE" else None
        name = own_name or _entity_name(None if idx is None else ctx.entities[idx - 1],
                                             ctx.set_names)
        ctx.curves.append({
            **geo, "kind": edge_kind(edge), "name": name or "", "model_index": idx,
            "local_ends": _edge_ends(edge),
            "color": a.get("color") or own["color"] or part_attrs.get("color"),
            "layer": a.get("layer") or own["layer"] or part_attrs.get("layer"),
            "part": part, "source": "edge"})


def _walk(ctx, label, loc: TopLoc_Location, inherited: dict, depth=0):
    """Assembly tree: components carry locations, referred shapes are the parts."""
    if depth > 64:
        raise RuntimeError("assembly nesting deeper than 64 levels")
    if XCAFDoc_ShapeTool.IsReference_s(label):
        ref = TDF_Label()
        XCAFDoc_ShapeTool.GetReferredShape_s(label, ref)
        here = {"color": ctx.color(label) or inherited.get("color"),
                "layer": ctx.layer(label) or inherited.get("layer")}
        _walk(ctx, ref, loc.Multiplied(XCAFDoc_ShapeTool.GetLocation_s(label)), here, depth + 1)
    elif XCAFDoc_ShapeTool.IsAssembly_s(label):
        comps = TDF_LabelSequence()
        XCAFDoc_ShapeTool.GetComponents_s(label, comps, False)
        for i in range(1, comps.Length() + 1):
            _walk(ctx, comps.Value(i), loc, inherited, depth + 1)
    else:
        _part_edges(ctx, label, loc, inherited)


def _recover_curve(ctx, item_index: int, ent):
    """A curve-set item that transfer turned into nothing: rebuild it from the entity
    (StepToGeom, coordinates as written = file units)."""
    factors = StepData_Factors()
    sense = True
    if isinstance(ent, StepShape_EdgeCurve):
        sense = bool(ent.SameSense())
        ent = ent.EdgeGeometry()
    if not isinstance(ent, StepGeom_Curve):
        return
    if not isinstance(ent, StepGeom_BoundedCurve):
        ctx.unbounded.append(item_index)
        return
    try:
        curve = StepToGeom.MakeCurve_s(ent, factors)
    except Exception as exc:  # OCCT construction errors: this curve is lost, not the file
        ctx.lost.append((item_index, f"curve-set item not rebuildable: {exc}"))
        return
    if curve is None:
        ctx.lost.append((item_index, "curve-set item not transferred and not rebuildable"))
        return
    geo = bspline_arrays(exact_bspline(curve, curve.FirstParameter(), curve.LastParameter()))
    if not sense:
        geo = reversed_arrays(geo)
    kind = "bspline" if "BSpline" in ent.DynamicType().Name() else "other"
    ctx.curves.append({**geo, "kind": kind, "name": _entity_name(ent, ctx.set_names),
                       "local_ends": None,
                       "model_index": item_index, "color": None, "layer": None,
                       "part": None, "source": "recovered"})


def _recover_curve_sets(ctx):
    for set_index, ent in enumerate(ctx.entities, start=1):
        if not isinstance(ent, StepShape_GeometricSet):
            continue
        elements = ent.Elements()
        for i in range(1, elements.Length() + 1):
            item = elements.Value(i).Value()
            idx = ctx.index.get(id(item))
            if idx is None or idx in ctx.mapped or ctx.bound.get(idx):
                continue  # read, or transferred into a shape (e.g. a composite's wire)
            _recover_curve(ctx, idx, item)


def _file_units(reader) -> list:
    lengths, angles, solids = (TColStd_SequenceOfAsciiString() for _ in range(3))
    reader.Reader().FileUnits(lengths, angles, solids)
    return [lengths.Value(i).ToCString() for i in range(1, lengths.Length() + 1)]


def read_plain(path: str, codepage="UTF8") -> dict:
    """Read ``path`` (see module doc). Coordinates stay in the file's length unit:
    the XCAF document's length unit is set to the file's before transfer. ``codepage`` is
    ``read.step.codepage``: a name of the static's enumeration, or a ``Resource_FormatType``
    number where the 7.9 static has no name (GBK)."""
    t0 = time.perf_counter()
    STEPCAFControl_Controller.Init_s()
    reader = STEPCAFControl_Reader()  # creating it loads the static definitions
    statics = set_statics({**READ_STATICS, "read.step.codepage": codepage})
    if not statics["read.step.codepage"]:
        raise ValueError(f"OCCT does not accept read.step.codepage {codepage!r}")
    for mode in ("SetColorMode", "SetNameMode", "SetLayerMode"):
        getattr(reader, mode)(True)
    for mode in ("SetPropsMode", "SetGDTMode", "SetMatMode", "SetViewMode", "SetSHUOMode"):
        getattr(reader, mode)(False)
    status = reader.ReadFile(path)
    out = {"status": str(status).split("_")[-1].lower(), "statics": statics}
    ws = reader.Reader().WS()
    out["load_checks"] = _checks(ws.ModelCheckList())
    if status != IFSelect_ReturnStatus.IFSelect_RetDone:
        return out  # never transfer after a failed ReadFile: it segfaults
    names = _file_units(reader)
    unit, unit_mm = unit_of_names(names)
    out.update(unit=unit, unit_mm=unit_mm, unit_names=names,
               n_model_entities=ws.Model().NbEntities())
    doc = TDocStd_Document(TCollection_ExtendedString("XmlXCAF"))
    XCAFDoc_DocumentTool.SetLengthUnit_s(doc, unit_mm or 1.0,
                                         UnitsMethods_LengthUnit.UnitsMethods_LengthUnit_Millimeter)
    out["transferred"] = bool(reader.Transfer(doc))
    ctx = _Context(reader, doc)
    out["transfer_checks"] = _checks(ctx.tr.TransientProcess().CheckList(False))
    free = TDF_LabelSequence()
    ctx.shapes.GetFreeShapes(free)
    for i in range(1, free.Length() + 1):
        _walk(ctx, free.Value(i), TopLoc_Location(), {})
    _recover_curve_sets(ctx)
    out.update(curves=ctx.curves, lost=ctx.lost, unread_edges=_unread_edges(ctx),
               unbounded=ctx.unbounded, bound=ctx.bound, degenerated=ctx.degenerated,
               free_shapes=free.Length(), seconds=time.perf_counter() - t0)
    return out
