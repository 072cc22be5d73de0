"""``from_shapes``: build123d / cadquery objects to a wireframe, in process.

Every edge of every given object (build123d ``Shape``/``Edge``/``Wire``/``Compound``,
cadquery ``Workplane``/``Shape``, or a raw ``TopoDS_Shape``) becomes one curve with the
exact NURBS of its 3-D curve over the edge's range and in the edge's direction; edges
shared by several faces are one curve (``TopTools_IndexedMapOfShape`` dedupes by
``IsSame``). Coordinates are taken as millimetres (both libraries model in mm).
"""

from __future__ import annotations

from OCP.BRep import BRep_Tool
from OCP.TopAbs import TopAbs_EDGE
from OCP.TopExp import TopExp
from OCP.TopoDS import TopoDS, TopoDS_Shape
from OCP.TopTools import TopTools_IndexedMapOfShape

from ..curves.nurbs import NurbsData
from ..errors import InvalidInput
from ..model.wireframe import CurveRecord, Wireframe
from ._ocp import edge_kind, nurbs_of_edge

__all__ = ["from_shapes"]


def _topods(obj) -> list:
    """The TopoDS shapes inside one build123d/cadquery/OCP object."""
    if isinstance(obj, TopoDS_Shape):
        return [obj]
    if hasattr(obj, "vals") and callable(obj.vals):  # cadquery Workplane
        return [s for v in obj.vals() for s in _topods(v)]
    wrapped = getattr(obj, "wrapped", None)
    if isinstance(wrapped, TopoDS_Shape):
        return [wrapped]
    if isinstance(obj, (list, tuple)):
        return [s for v in obj for s in _topods(v)]
    raise InvalidInput(f"from_shapes: cannot take edges of a {type(obj).__name__}")


def _edges(shapes) -> list:
    edges = TopTools_IndexedMapOfShape()
    for s in shapes:
        TopExp.MapShapes_s(s, TopAbs_EDGE, edges)
    return [TopoDS.Edge_s(edges.FindKey(i)) for i in range(1, edges.Size() + 1)]


def from_shapes(shapes, names=None) -> Wireframe:
    """A :class:`Wireframe` of every edge of ``shapes`` (one object or a sequence).

    names : optional sequence of curve names, one per edge in order; degenerated edges
    (no 3-D extent) are skipped."""
    objs = shapes if isinstance(shapes, (list, tuple)) else [shapes]
    edges = [e for e in _edges(_topods(list(objs))) if not BRep_Tool.Degenerated_s(e)]
    if names is not None and len(names) != len(edges):
        raise InvalidInput(f"from_shapes: {len(names)} names for {len(edges)} edges")
    curves = []
    for i, e in enumerate(edges):
        d = nurbs_of_edge(e)
        if d is None:
            raise InvalidInput(f"from_shapes: edge {i} has no 3-D curve")
        geo = NurbsData(d["degree"], d["knots"], d["poles"], d["weights"], tuple(d["domain"]))
        curves.append(CurveRecord(names[i] if names is not None else f"edge{i}", None,
                                  edge_kind(e), geo))
    if not curves:
        raise InvalidInput("from_shapes: no edges in the given shapes")
    return Wireframe(tuple(curves), "mm", 1.0, "AUTOMOTIVE_DESIGN", None, (), {})
