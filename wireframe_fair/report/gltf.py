"""The 3-D scene of a run as a binary glTF file (``--glb FILE``), written through trimesh.

One node per curve and state (``before/0003 name``, ``after/0003 name``), a polyline
(GL_LINES) of the samples of :mod:`wireframe_fair.report.scene`; one node per comb
(``combs/before``, ``combs/after``: teeth and their tip line at the page's default
scale, teeth clipped as there) and one point set per join status (``joins/made G1``, ...). Any glTF viewer
opens it next to the part; names are stored as JSON strings, so nothing in them is
interpreted.

Precision: glTF positions are 32-bit floats (about 6e-8 relative). So that the file
still carries the curves to double precision, every curve node is translated to its
own centre (a float64 in the node's matrix), and the float32 rounding residual of every
vertex is stored in the application attribute ``_POSITION_LO`` (ignored by viewers):
``node translation + POSITION + _POSITION_LO`` is the sample to ~1e-15 of its size.
trimesh is imported here only.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np


__all__ = ["write_glb", "scene_to_trimesh", "LO_ATTRIBUTE", "node_name"]

#: Application attribute with the float32 residual of each vertex.
LO_ATTRIBUTE = "_POSITION_LO"
_COLORS = {"before": (150, 150, 150, 255), "after": (31, 119, 180, 255),
           "combs/before": (190, 190, 190, 255), "combs/after": (230, 120, 20, 255)}


def node_name(state: str, index: int, name: str) -> str:
    """The node of curve ``index`` in ``state`` ('before' / 'after')."""
    return f"{state}/{index:04d} {name}"


def _line_path(points: np.ndarray, metadata: dict, centre: np.ndarray):
    from trimesh.path import Path3D
    from trimesh.path.entities import Line

    local = points - centre
    hi = local.astype(np.float32)
    attrs = {LO_ATTRIBUTE: (local - hi.astype(np.float64)).astype(np.float32)}
    return Path3D(entities=[Line(np.arange(len(points)))], vertices=hi.astype(np.float64),
                  metadata=metadata, process=False, vertex_attributes=attrs)


def _segments_path(a: np.ndarray, b: np.ndarray, metadata: dict):
    from trimesh.path import Path3D
    from trimesh.path.entities import Line

    n = len(a)
    verts = np.empty((2 * n, 3))
    verts[0::2], verts[1::2] = a, b
    ents = [Line(np.array([2 * i, 2 * i + 1])) for i in range(n)]
    return Path3D(entities=ents, vertices=verts, metadata=metadata, process=False)


def _comb_segments(views, which: str, scale: float, cap: float):
    roots, tips = [], []
    for v in views:
        comb = v.comb_before if which == "before" else v.comb_after
        if comb is None or len(comb[0]) == 0:
            continue
        p, k = comb
        d = -scale * k  # the comb points away from the centre of curvature
        n = np.linalg.norm(d, axis=1, keepdims=True)
        t = p + np.where(n > cap, d * cap / np.maximum(n, 1e-300), d)
        roots += [p, t[:-1]]
        tips += [t, t[1:]]
    if not roots:
        return None
    return np.vstack(roots), np.vstack(tips)


def scene_to_trimesh(scene):
    """A ``trimesh.Scene`` of a :class:`wireframe_fair.report.scene.Scene` (see module doc)."""
    import trimesh

    out = trimesh.Scene()
    out.metadata.update({"generator": "wireframe_fair", "unit": scene.unit,
                         "curves": len(scene.curves), "comb_scale": scene.comb_scale})
    states = ("before", "after") if scene.has_after else ("before",)
    for state in states:
        for v in scene.curves:
            pts = v.before if state == "before" else v.after
            centre = 0.5 * (pts.min(axis=0) + pts.max(axis=0))
            T = np.eye(4)
            T[:3, 3] = centre
            name = node_name(state, v.index, v.name)
            meta = {"curve": v.index, "name": v.name, "state": state, "status": v.status}
            out.add_geometry(_line_path(pts, meta, centre), geom_name=name, node_name=name,
                             transform=T)
        segs = _comb_segments(scene.curves, state, scene.comb_scale, scene.comb_cap)
        if segs is not None:
            name = f"combs/{state}"
            out.add_geometry(_segments_path(*segs, {"comb": state, "scale": scene.comb_scale}),
                             geom_name=name, node_name=name)
    by_status: dict[str, list] = {}
    for j in scene.joins:
        by_status.setdefault(j.status, []).append(j.position)
    for status, pts in by_status.items():
        name = f"joins/{status}"
        out.add_geometry(trimesh.PointCloud(np.asarray(pts, float), metadata={"joins": status}),
                         geom_name=name, node_name=name)
    return out


def write_glb(scene, path) -> Path:
    """Write ``scene`` as binary glTF to ``path`` (temporary file + ``os.replace``)."""
    from .record import write_bytes_atomic

    return write_bytes_atomic(scene_to_trimesh(scene).export(file_type="glb"), Path(path))
