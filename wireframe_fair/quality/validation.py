"""CAx-IF style geometric validation properties of a wireframe (numpy only).

For curves CAx-IF compares, per curve set, the total length and the length-weighted
centroid, plus the bounding box (CAx-IF Recommended Practices for Geometric Validation
Properties, sec. 4.3):

    L = sum_i L_i,  L_i = int |C_i'(u)| du
    c = (1/L) sum_i int C_i(u) |C_i'(u)| du

both by Gauss quadrature over every knot span, each span cut into :data:`PIECES` pieces
(see :meth:`NurbsData.quadrature`). Used for input vs result vs re-read output.
"""

from __future__ import annotations

import numpy as np

from ..model.wireframe import Wireframe

__all__ = ["properties", "compare"]


#: Gauss points per piece and pieces per knot span. |C'| is not polynomial: with few
#: pieces a span whose speed varies strongly is integrated with errors up to 1e-3
#: relative (8 points, one piece); 16 pieces bring that below 1e-10.
N_GAUSS, PIECES = 8, 16


def _curve_moments(geometry) -> tuple[float, np.ndarray]:
    """(length, first moment int C |C'| du) of one curve."""
    u, w = geometry.quadrature(N_GAUSS, PIECES * (2 if geometry.is_rational else 1))
    d = geometry.derivatives(u, 1)
    speed = np.linalg.norm(d[1], axis=1)
    return float(np.sum(w * speed)), (w * speed) @ d[0]


def properties(wireframe: Wireframe) -> dict:
    """``{'curves', 'length', 'centroid' (3,), 'bbox' (2, 3), 'diagonal', 'unit'}``
    in the wireframe's unit; bbox over dense samples (exact for the extreme points up to
    the sampling, 256 per curve)."""
    if not wireframe.curves:
        raise ValueError("validation properties of an empty wireframe are undefined")
    lengths, moments = zip(*(_curve_moments(c.geometry) for c in wireframe.curves))
    total = float(sum(lengths))
    if not np.isfinite(total) or total <= 0:
        raise ValueError(f"total curve length is {total}, expected finite and > 0")
    bbox = wireframe.bounding_box(256)
    return {"curves": len(wireframe.curves), "length": total,
            "centroid": np.sum(moments, axis=0) / total, "bbox": bbox,
            "diagonal": float(np.linalg.norm(bbox[1] - bbox[0])), "unit": wireframe.unit}


def compare(a: dict, b: dict, rel_tol: float = 1e-6) -> dict:
    """Differences of two :func:`properties` results, relative to ``a``'s diagonal
    (length difference relative to ``a``'s length). ``ok`` when all are <= rel_tol and
    the curve counts and units agree."""
    if a["unit"] != b["unit"]:
        raise ValueError(f"properties in different units: {a['unit']!r} vs {b['unit']!r}")
    scale = max(a["diagonal"], 1e-300)
    out = {
        "curves": b["curves"] - a["curves"],
        "length": abs(b["length"] - a["length"]) / max(a["length"], 1e-300),
        "centroid": float(np.linalg.norm(b["centroid"] - a["centroid"])) / scale,
        "bbox": float(np.abs(b["bbox"] - a["bbox"]).max()) / scale,
    }
    out["ok"] = bool(out["curves"] == 0 and max(out["length"], out["centroid"], out["bbox"])
                     <= rel_tol)
    return out
