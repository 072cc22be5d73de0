"""The wireframe graph: curve end points merged into shared vertices, joins classified.

trimesh style: the vertices are shared data and every curve indexes into them
(``curve_ends[c] = (start vertex, end vertex)``). Files written as
``geometric_curve_set`` carry no shared vertices (see ``docs/step-io.md``), so joins are
found by merging end points within a tolerance.

Directions at a curve end are *outgoing*: at the start ``o = +x'(a)/|x'(a)|``, at the end
``o = -x'(b)/|x'(b)|`` (pointing from the vertex into the curve). Two ends continue each
other smoothly when ``o_i = -o_j``; the tangent angle of a pair is
``angle(o_i, -o_j) = arccos(-o_i . o_j)``: 0 deg is a smooth continuation, 180 deg a cusp.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

from ..curves.bspline import cross
from ..curves.nurbs import NurbsData
from ..errors import UsageError
from ..tolerances import TOL
from .wireframe import Wireframe

__all__ = ["Join", "Chain", "WireframeGraph", "build_graph", "chains", "exact_shape",
           "default_merge_tol", "hooked_directions", "pair_angle_deg"]

#: Absolute merge distance in millimetres (CATIA's default merging distance).
MERGE_MM = 1e-3


@dataclass(frozen=True, eq=False)
class Join:
    """A join at a shared vertex.

    vertex : vertex index; ends : ``((ci, ei), (cj, ej))`` for a pair, or the set of
    remaining ends of a corner (G0) at a vertex of valence >= 3 (``ei`` 0 = start,
    1 = end); angle_deg : tangent angle of the pair (for a corner set: the smallest angle
    between one of its ends and any other end at the vertex, ``nan`` if there is none);
    smooth : the pair continues below the angle threshold (G1); corner_set : the
    leftover ends of a vertex of valence >= 3 (G0 to the vertex); hooked : one of its
    ends is a micro-hook (:func:`hooked_directions`), so ``angle_deg`` is the larger of
    the exact angle and the one past the hook.
    """

    vertex: int
    ends: tuple[tuple[int, int], ...]
    angle_deg: float
    smooth: bool

    corner_set: bool = False
    hooked: bool = False

    @property
    def is_pair(self) -> bool:
        """Two ends paired (smooth or not), as opposed to a corner set."""
        return not self.corner_set


@dataclass(frozen=True, eq=False)
class Chain:
    """Curves joined end to end by smooth joins, in order.

    curves : curve indices; reversed : per curve, traversed from end to start;
    closed : the last curve joins the first smoothly.
    """

    curves: tuple[int, ...]
    reversed: tuple[bool, ...]
    closed: bool


@dataclass(frozen=True, eq=False)
class WireframeGraph:
    """Shared vertices, curve ends and joins of a wireframe (immutable).

    vertices : (V, 3) float64; curve_ends : (C, 2) int64 vertex of each start/end;
    directions : (C, 2, 3) outgoing unit directions at each end; kinds : input curve
    kinds; joins : every join (pairs and corner sets); merge_tol : distance used;
    angle_deg : smooth-join threshold used; degenerate : curves shorter than
    ``merge_tol`` whose two ends merged into one vertex (slivers below the merge
    distance): each end gets a vertex of its own, so they take part in no join.
    """

    vertices: np.ndarray
    curve_ends: np.ndarray
    directions: np.ndarray
    kinds: tuple[str, ...]
    joins: tuple[Join, ...]
    merge_tol: float
    angle_deg: float
    degenerate: tuple[int, ...] = ()

    @property
    def n_vertices(self) -> int:
        return int(self.vertices.shape[0])

    @property
    def n_curves(self) -> int:
        return int(self.curve_ends.shape[0])

    @property
    def valence(self) -> np.ndarray:
        """(V,) int64: number of curve ends at each vertex (a closed curve counts 2)."""
        return np.bincount(self.curve_ends.ravel(), minlength=self.n_vertices).astype(np.int64)

    def incident(self, vertex: int) -> tuple[tuple[int, int], ...]:
        """The ``(curve, end)`` pairs at ``vertex``, in curve order."""
        c, e = np.nonzero(self.curve_ends == int(vertex))
        return tuple((int(a), int(b)) for a, b in zip(c, e))

    @property
    def free_ends(self) -> tuple[tuple[int, int], ...]:
        """Curve ends at valence-1 vertices."""
        free = np.nonzero(self.valence == 1)[0]
        return tuple(x for v in free for x in self.incident(v))

    def smooth_partner(self) -> dict:
        """``{(ci, ei): (cj, ej)}`` for both ends of every smooth pair."""
        out = {}
        for j in self.joins:
            if j.smooth:
                a, b = j.ends
                out[a], out[b] = b, a
        return out


# --------------------------------------------------------------------------- merging


def default_merge_tol(wireframe: Wireframe) -> float:
    """``max(TOL.merge x diagonal, 0.001 mm in model units)``; relative only when the
    unit is unknown (``unit_mm is None``)."""
    rel = TOL.merge * wireframe.diagonal()
    if wireframe.unit_mm is None or not wireframe.unit_mm > 0:
        return rel
    return max(rel, MERGE_MM / wireframe.unit_mm)


def merge_points(points: np.ndarray, tol: float) -> tuple[np.ndarray, np.ndarray]:
    """Transitive merge of points closer than ``tol`` (``<=``).

    Returns ``(vertices (V, 3), index (P,) int64)``: vertices are numbered by first
    occurrence and placed at the mean of their members (deterministic).
    """
    p = np.asarray(points, float)
    n = p.shape[0]
    pairs = cKDTree(p).query_pairs(r=tol, output_type="ndarray") if tol > 0 else np.empty((0, 2), int)
    label = _components(n, pairs)
    _, first = np.unique(label, return_index=True)
    order = np.argsort(first)           # components by first occurrence
    relabel = np.empty_like(order)
    relabel[order] = np.arange(order.size)
    index = relabel[label].astype(np.int64)
    counts = np.bincount(index)
    verts = np.zeros((counts.size, 3))
    np.add.at(verts, index, p)
    return verts / counts[:, None], index


#: most point pairs whose components :func:`_components` joins by a loop (scipy's graph
#: routine beyond: its set-up costs more than a few unions)
FEW_PAIRS = 64


def _components(n: int, pairs: np.ndarray) -> np.ndarray:
    """A component label per point of the graph of ``pairs``, ``0 .. C - 1`` (in any
    order: the caller numbers the components by first occurrence). Few pairs (a part of a few curves) by
    union-find, else scipy's ``connected_components``."""
    if len(pairs) > FEW_PAIRS:
        return connected_components(sp.coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])),
                                                  shape=(n, n)), directed=False)[1]
    root = list(range(n))

    def find(i):
        while root[i] != i:
            i = root[i]
        return i

    for i, j in pairs.tolist():
        a, b = find(i), find(j)
        if a != b:
            root[max(a, b)] = min(a, b)
    return np.unique(np.array([find(i) for i in range(n)], np.int64), return_inverse=True)[1]


# --------------------------------------------------------------------------- directions


#: an end is a micro-hook when its tangent turns by more than HOOK_DEG within the merge
#: distance of the end and by HOOK_RATIO times more there than over the next 9 merge
#: distances (an arc of any radius turns 9x more over the second stretch than the first)
HOOK_DEG, HOOK_RATIO = 1.0, 10.0
#: where the hook test looks: fractions of the domain from each end, 1e-13 to 1
HOOK_FRACTIONS = np.geomspace(1e-13, 1.0, 79)


def hooked_directions(geometry: NurbsData, reach: float) -> np.ndarray | None:
    """``(2, 3)`` unit tangents at start and end (the curve's sense) where the exact end
    tangent belongs to a micro-hook: the tangent where the curve leaves the ball of
    radius ``reach`` (the merge distance) around that end; the exact end tangent at an
    end without a hook. ``None`` when neither end has one.

    Fitted industrial edges can end in hooks far below any modelling resolution: a
    tangent that turns by tens of degrees within a millionth of the edge, next to a
    partner hooked the same way, so that the exact end tangents agree while the edges
    meet at a corner (docs/fairing.md "What happens", step 1)."""
    if not reach > 0:
        return None
    a, b = geometry.domain
    f = HOOK_FRACTIONS
    out, hooked, ends = geometry.end_directions.copy(), False, geometry.end_points()
    both = geometry.derivatives(np.concatenate([a + (b - a) * f, b - (b - a) * f]), 1)  # one call
    for e in (0, 1):
        x, d1 = both[:, e * f.size:(e + 1) * f.size]
        dist = np.linalg.norm(x - ends[e], axis=1)
        k1 = int(np.argmax(dist >= reach))
        k10 = int(np.argmax(dist >= 10 * reach))
        if dist[k1] < reach or dist[k10] < 10 * reach:
            continue  # the curve stays within reach: no tangent to resolve
        t = d1 / np.maximum(np.linalg.norm(d1, axis=1), 1e-300)[:, None] * (1.0 if e == 0 else -1.0)
        t0 = out[e] * (1.0 if e == 0 else -1.0)
        near = pair_angle_deg(t0, -t[k1])
        far = pair_angle_deg(t[k1], -t[k10])
        if near > HOOK_DEG and near > HOOK_RATIO * far:
            out[e] = t[k1] * (1.0 if e == 0 else -1.0)
            hooked = True
    return out if hooked else None


#: a B-spline whose points lie on a line or a circle to this fraction of its length is one
EXACT_SHAPE_RTOL = 1e-9


def exact_shape(geometry: NurbsData, samples: int = 97) -> str | None:
    """``"line"`` or ``"circle"`` when a curve of any kind is exactly straight or a
    circular arc (to ``EXACT_SHAPE_RTOL`` of its length, at ``samples`` points and the
    control polygon's extent), else None. CAD exports often write lines and arcs as
    B-splines: fairing must keep them as they are."""
    p = geometry.sample(samples)
    chord = p[-1] - p[0]
    size = float(np.sum(np.linalg.norm(np.diff(p, axis=0), axis=1)))
    if not size > 0:
        return None
    tol = EXACT_SHAPE_RTOL * size
    c = np.linalg.norm(chord)
    if c > 0:
        t = chord / c
        r = p - p[0]
        off = r - np.outer(r @ t, t)
        if np.max(np.linalg.norm(off, axis=1)) <= tol:
            return "line"
    a, b, m = p[0], p[-1], p[samples // 2]
    u, v = m - a, b - a
    n = _cross(u, v)
    nn = float(n @ n)
    if nn <= (tol * size) ** 2:
        return None
    # circumcentre of a, m, b
    centre = a + ((u @ u) * _cross(v, n) + (v @ v) * _cross(n, u)) / (2 * nn)
    radius = np.linalg.norm(a - centre)
    nrm = n / np.sqrt(nn)
    if (np.max(np.abs(np.linalg.norm(p - centre, axis=1) - radius)) <= tol
            and np.max(np.abs((p - centre) @ nrm)) <= tol):
        return "circle"
    return None


def _cross(a, b):
    """``np.cross`` of two 3-vectors (the same products and differences,
    :func:`.bspline.cross`), without its axis handling."""
    return cross(a[None], b[None])[0]


def pair_angle_deg(o_i: np.ndarray, o_j: np.ndarray) -> float:
    """Tangent angle of two outgoing directions: 0 smooth continuation, 180 cusp.
    ``atan2(|a x b|, a . b)`` with ``a = -o_i``, ``b = o_j``: exact to round-off near 0,
    where arccos loses half the digits. Scalar arithmetic: it runs for every pair of
    curve ends at every vertex, where numpy's calls cost more than the sums."""
    ax, ay, az = np.asarray(o_i, float).reshape(3).tolist()
    bx, by, bz = np.asarray(o_j, float).reshape(3).tolist()
    cx, cy, cz = az * by - ay * bz, ax * bz - az * bx, ay * bx - ax * by  # (-o_i) x o_j
    ang = math.atan2(math.sqrt(cx * cx + cy * cy + cz * cz), -(ax * bx + ay * by + az * bz))
    return math.degrees(ang) if math.isfinite(ang) else float("nan")


# --------------------------------------------------------------------------- joins


def _vertex_joins(v: int, ends, dirs, angle_deg: float, hooks=None) -> list[Join]:
    """Joins at one vertex: one pair at valence 2; greedy smooth pairs, then a corner.
    ``hooks``: ``{curve: (2, 3) outgoing directions}`` past the micro-hooks of those
    curves (:func:`hooked_directions`); a pair's angle is the larger of the exact and the
    resolved one, so a hook can make a join a corner but never a smooth one."""
    if len(ends) < 2:
        return []
    out_dir = [dirs[c, e] for c, e in ends]
    res_dir = [hooks[c][e] if hooks and c in hooks else dirs[c, e] for c, e in ends]
    hook = [bool(np.any(r != o)) for r, o in zip(res_dir, out_dir)]

    def angle(i, j):
        return max(pair_angle_deg(out_dir[i], out_dir[j]), pair_angle_deg(res_dir[i], res_dir[j]))

    if len(ends) == 2:
        ang = angle(0, 1)
        return [Join(v, tuple(ends), ang, bool(ang < angle_deg), False, hook[0] or hook[1])]
    cand = sorted((angle(i, j), i, j) for i in range(len(ends)) for j in range(i + 1, len(ends)))
    used, joins = set(), []
    for ang, i, j in cand:
        if ang < angle_deg and i not in used and j not in used:
            used.update((i, j))
            joins.append(Join(v, (ends[i], ends[j]), ang, True, False, hook[i] or hook[j]))
    rest = [i for i in range(len(ends)) if i not in used]
    if rest:
        angs = [a for a, i, j in cand if (i in rest or j in rest) and np.isfinite(a)]
        joins.append(Join(v, tuple(ends[i] for i in rest),
                          min(angs) if angs else float("nan"), False, True, any(hook[i] for i in rest)))
    return joins


def build_graph(wireframe: Wireframe, *, angle_deg: float | None = None,
                merge_tol: float | None = None) -> WireframeGraph:
    """Merge curve end points into vertices and classify the joins.

    merge_tol : model units, default :func:`default_merge_tol`; angle_deg : smooth
    threshold, default ``TOL.smooth_angle_deg`` (3 deg, Rhino's 0.05 rad).
    """
    angle = TOL.smooth_angle_deg if angle_deg is None else float(angle_deg)
    if not 0 <= angle <= 180:
        raise UsageError(f"angle_deg must be in [0, 180], got {angle}")
    tol = default_merge_tol(wireframe) if merge_tol is None else float(merge_tol)
    if not (np.isfinite(tol) and tol >= 0):
        raise UsageError(f"merge_tol must be finite and >= 0, got {tol}")
    n = len(wireframe.curves)
    ends = np.array([c.geometry.end_points() for c in wireframe.curves]).reshape(2 * n, 3)
    dirs = np.array([c.geometry.end_directions * np.array([[1.0], [-1.0]])
                     for c in wireframe.curves]).reshape(n, 2, 3)
    verts, index = merge_points(ends, tol) if n else (np.zeros((0, 3)), np.zeros(0, np.int64))
    curve_ends = index.reshape(n, 2)
    verts, curve_ends, degenerate = _isolate_slivers(wireframe, ends, verts, curve_ends, tol)
    hooks = {}
    for i, rec in enumerate(wireframe.curves):
        if rec.geometry.degree < 2:
            continue  # a line's tangent does not turn
        h = hooked_directions(rec.geometry, tol)
        if h is not None:
            hooks[i] = h * np.array([[1.0], [-1.0]])
    joins = []
    for v in range(verts.shape[0]):
        c, e = np.nonzero(curve_ends == v)
        joins += _vertex_joins(v, [(int(a), int(b)) for a, b in zip(c, e)], dirs, angle, hooks)
    verts.setflags(write=False)
    curve_ends.setflags(write=False)
    dirs.setflags(write=False)
    return WireframeGraph(verts, curve_ends, dirs, tuple(c.kind for c in wireframe.curves),
                          tuple(joins), tol, angle, degenerate)


def _isolate_slivers(wireframe, ends, verts, curve_ends, tol):
    """Curves whose two ends merged into one vertex and whose length (polyline of 64
    samples, a lower bound) is within the merge distance are slivers, not loops
    (docs/fairing.md "What happens", step 1): forcing both their ends onto one point and
    pairing them at the vertex collapses them. Each of their ends gets a vertex of its
    own (valence 1); the other curves at the vertex join as if the sliver were not there.
    ``ends``: the ``(2 C, 3)`` end points the vertices were merged from."""
    out = []
    for c in np.nonzero(curve_ends[:, 0] == curve_ends[:, 1])[0]:
        pts = wireframe.curves[int(c)].geometry.sample(64)
        if float(np.sum(np.linalg.norm(np.diff(pts, axis=0), axis=1))) <= tol:
            out.append(int(c))
    if not out:
        return verts, curve_ends, ()
    curve_ends = curve_ends.copy()
    for k, c in enumerate(out):
        curve_ends[c] = verts.shape[0] + 2 * k + np.arange(2)
    used = np.unique(curve_ends)  # a vertex held only by slivers is dropped
    remap = -np.ones(verts.shape[0] + 2 * len(out), np.int64)
    remap[used] = np.arange(used.size)
    curve_ends = remap[curve_ends]
    # vertices at the mean of their remaining members (as merge_points places them)
    index = curve_ends.ravel()
    verts = np.zeros((used.size, 3))
    np.add.at(verts, index, ends)
    return verts / np.bincount(index, minlength=used.size)[:, None], curve_ends, tuple(out)


# --------------------------------------------------------------------------- chains


def _walk(start: int, start_end: int, partner: dict, seen: set):
    """Follow smooth joins from curve ``start`` entered at ``start_end``."""
    curves, rev = [], []
    c, entry = start, start_end
    while c not in seen:
        seen.add(c)
        curves.append(c)
        rev.append(entry == 1)
        nxt = partner.get((c, 1 - entry))
        if nxt is None:
            return curves, rev, False
        c, entry = nxt
    return curves, rev, (c == start and entry == start_end)


def chains(graph: WireframeGraph) -> tuple[Chain, ...]:
    """Maximal sequences of curves joined by smooth joins, open chains first (from a
    curve end without smooth partner, lowest curve first), then closed loops."""
    partner = graph.smooth_partner()
    seen: set = set()
    out = []
    for c in range(graph.n_curves):
        for e in (0, 1):
            if c not in seen and (c, e) not in partner:
                curves, rev, _ = _walk(c, e, partner, seen)
                out.append(Chain(tuple(curves), tuple(rev), False))
    for c in range(graph.n_curves):
        if c not in seen:
            curves, rev, closed = _walk(c, 0, partner, seen)
            out.append(Chain(tuple(curves), tuple(rev), closed))
    return tuple(out)
