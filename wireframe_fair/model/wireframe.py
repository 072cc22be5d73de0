"""The wireframe: curves with their identity and attributes, and file-level metadata.

Values are immutable; operations return new values. Coordinates are in the file's
length unit (``Wireframe.unit``) throughout; nothing is silently rescaled.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from ..curves.nurbs import NurbsData

__all__ = ["CurveRecord", "Wireframe", "CURVE_KINDS"]

#: Curve kinds kept from the input (``other`` covers offsets, composites' leftovers...).
CURVE_KINDS = ("line", "circle", "ellipse", "parabola", "hyperbola", "bspline", "other")


@dataclass(frozen=True, eq=False)
class CurveRecord:
    """One curve of a wireframe.

    name : the curve's name as written in the file ('' if none).
    entity_id : STEP entity number of the curve or edge (``#id``), ``None`` if not from STEP.
    kind : one of :data:`CURVE_KINDS`, of the *input* geometry.
    geometry : exact :class:`NurbsData` (lines and conics converted exactly by OCCT).
    color : ``(r, g, b)`` in [0, 1] or ``None``; layer : layer name or ``None``;
    part : name of the product/part that holds the curve (or ``None``).
    """

    name: str
    entity_id: int | None
    kind: str
    geometry: NurbsData
    color: tuple[float, float, float] | None = None
    layer: str | None = None
    part: str | None = None

    def with_geometry(self, geometry: NurbsData) -> "CurveRecord":
        return replace(self, geometry=geometry)

    @property
    def label(self) -> str:
        """A human label: the name, else ``#id``, for messages and reports."""
        return self.label_of(self.name, self.entity_id)

    @staticmethod
    def label_of(name: str, entity_id) -> str:
        """:attr:`label` of a curve with this name and STEP entity id."""
        if name:
            return name
        return f"#{entity_id}" if entity_id is not None else "<unnamed>"


@dataclass(frozen=True, eq=False)
class Wireframe:
    """Curves plus file metadata.

    unit : length unit name as in the file (``'mm'``, ``'inch'``, ``'m'``, ...);
    unit_mm : millimetres per model unit (``None`` when the file's unit is unknown);
    schema : the STEP schema as read (e.g. ``'AUTOMOTIVE_DESIGN'``);
    source : path the wireframe was read from (or ``None``);
    problems : human-readable notes about the input (losses under ``--keep-going``...).
    entity_counts : curve entities counted in the file, by entity type.
    """

    curves: tuple[CurveRecord, ...]
    unit: str = "mm"
    unit_mm: float | None = 1.0
    schema: str = "AUTOMOTIVE_DESIGN"
    source: str | None = None
    problems: tuple[str, ...] = ()
    entity_counts: dict = field(default_factory=dict)

    def __len__(self):
        return len(self.curves)

    def with_curves(self, curves) -> "Wireframe":
        return replace(self, curves=tuple(curves))

    def bounding_box(self, samples: int = 64) -> np.ndarray:
        """``(2, 3)`` box over dense samples of every curve."""
        if not self.curves:
            return np.zeros((2, 3))
        if samples == 64:
            boxes = np.array([c.geometry.sample_box for c in self.curves])
            return np.array([boxes[:, 0].min(axis=0), boxes[:, 1].max(axis=0)])
        pts = np.vstack([c.geometry.sample(samples) for c in self.curves])
        return np.array([pts.min(axis=0), pts.max(axis=0)])

    def diagonal(self) -> float:
        """Bounding-box diagonal (model units); the scale of relative tolerances."""
        lo, hi = self.bounding_box()
        return float(np.linalg.norm(hi - lo))
