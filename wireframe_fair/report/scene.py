"""What the 3-D views show: decimated polylines, curvature combs and profiles (numpy only).

:func:`fair_scene` and :func:`input_scene` turn curves (NurbsData / BSplineCurve before
and after) and joins into one immutable :class:`Scene`, the common source of the
interactive page (:mod:`wireframe_fair.report.viewer`) and of the glTF file
(:mod:`wireframe_fair.report.gltf`), so both show the same samples.

Decimation follows the geometry, not a fixed count: a polyline gets one point per
:data:`TURN_DEG` of tangent turning plus one per :data:`LENGTH_SHARE` of the model
diagonal (a straight line is 2 points, a full circle 120 or more), placed where the curve
turns; combs get :data:`TEETH_PER_SPAN` teeth per knot span between :data:`MIN_TEETH`
and :data:`MAX_TEETH` (none on straight curves); curvature profiles the same count,
uniform in arc length. Every point lies on the exact curve (it is an evaluation, not a
fit), which the glTF test checks.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..curves import evaluation
from ..model.wireframe import CurveRecord
from ..quality import metrics

__all__ = ["CurveView", "JoinView", "Scene", "fair_scene", "input_scene", "polyline_params",
           "curve_status", "CURVE_STATUSES", "JOIN_STATUSES", "TURN_DEG", "LENGTH_SHARE"]

#: Degrees of tangent turning per polyline segment at most.
TURN_DEG = 3.0
#: Share of the model diagonal per polyline segment at most (straight stretches).
LENGTH_SHARE = 0.05
#: Points per curve at most in a polyline.
MAX_POINTS = 600
#: Comb teeth (and curvature-profile samples) per knot span, and the limits per curve.
TEETH_PER_SPAN = 4
MIN_TEETH = 24
MAX_TEETH = 160
#: Dense samples per knot span (x 4 when rational) from which polyline points are chosen.
DENSE_PER_SPAN = 24

#: What happened to a curve, in the order a designer looks for them.
CURVE_STATUSES = ("less fair", "denoised", "retouched", "kept", "faired", "exact", "input")
#: How a join is shown.
JOIN_STATUSES = ("made G1", "pinned to a kept curve", "corner", "G1 in the input",
                 "corner in the input", "fixed point")


@dataclass(frozen=True)
class CurveView:
    """One curve as drawn: polylines, combs (roots and curvature vectors ``k N``) and
    curvature profiles ``(s, k)``, each for ``before`` and ``after`` (None when the view
    has no 'after', as for ``inspect``)."""

    index: int
    name: str
    status: str
    before: np.ndarray
    after: np.ndarray | None
    comb_before: tuple[np.ndarray, np.ndarray]
    comb_after: tuple[np.ndarray, np.ndarray] | None
    profile_before: tuple[np.ndarray, np.ndarray]
    profile_after: tuple[np.ndarray, np.ndarray] | None


@dataclass(frozen=True)
class JoinView:
    """One join: position, status (:data:`JOIN_STATUSES`), curve indices and angles."""

    position: np.ndarray
    status: str
    curves: tuple
    angle_in_deg: float | None
    angle_out_deg: float | None


@dataclass(frozen=True)
class Scene:
    """Everything the views draw; ``diagonal`` is the bounding-box diagonal of the
    points, ``comb_scale`` the default comb length per unit curvature (model units^2),
    ``comb_cap`` the longest tooth at that scale (model units; the cap scales with it)."""

    curves: tuple
    joins: tuple
    unit: str
    diagonal: float
    comb_scale: float
    comb_cap: float
    has_after: bool


# --------------------------------------------------------------------------- sampling


def _spans(curve) -> int:
    bp = curve.breakpoints  # a property of BSplineCurve, a method of NurbsData
    return max(len(bp() if callable(bp) else bp) - 1, 1)


def _dense(curve, per_span: int = DENSE_PER_SPAN):
    rational = bool(getattr(curve, "is_rational", False))  # a rational span turns more
    u = evaluation.span_params(curve, per_span * (4 if rational else 1) * _spans(curve))
    return u, evaluation.derivatives3(curve, u, 1)


def polyline_params(curve, diagonal: float, turn_deg: float = TURN_DEG,
                    length_share: float = LENGTH_SHARE, max_points: int = MAX_POINTS) -> np.ndarray:
    """Parameters of the decimated polyline of ``curve`` (ends included, sorted): the
    dense samples are weighted by their tangent turning (per ``turn_deg``) and chord
    length (per ``length_share`` of ``diagonal``), and points are placed evenly in that
    measure, so points gather where the curve bends; a straight curve is its two ends."""
    u, (p, d1) = _dense(curve)
    t = d1 / np.maximum(np.linalg.norm(d1, axis=1, keepdims=True), 1e-300)
    dots = np.clip(np.einsum("ij,ij->i", t[:-1], t[1:]), -1.0, 1.0)
    turn = np.degrees(np.arccos(dots))
    if float(turn.sum()) <= 1e-6:  # straight: its ends are the polyline
        return u[[0, -1]]
    chord = np.linalg.norm(np.diff(p, axis=0), axis=1)
    w = turn / turn_deg + chord / max(length_share * diagonal, 1e-300)
    total = float(w.sum())
    n = int(min(max_points, max(2, np.ceil(total) + 1)))
    if n >= u.size:
        return u
    cum = np.concatenate([[0.0], np.cumsum(w)])
    idx = np.searchsorted(cum, np.linspace(0.0, total, n)[1:-1])
    return np.unique(np.concatenate([[u[0]], u[np.clip(idx, 1, u.size - 2)], [u[-1]]]))


def _teeth(curve) -> int:
    return int(min(MAX_TEETH, max(MIN_TEETH, TEETH_PER_SPAN * _spans(curve))))


def _straight(curve, diagonal) -> float | None:
    """The length of a straight curve (its points within 1e-9 of the diagonal from the
    chord), else None: straight curves get no comb and a flat profile."""
    u, (p, _) = _dense(curve, 4)
    a, b = p[0], p[-1]
    ab = b - a
    L = float(np.linalg.norm(ab))
    if L == 0:
        return None
    off = np.linalg.norm(np.cross(p - a, ab / L), axis=1)
    if float(off.max()) > 1e-9 * max(diagonal, L):
        return None
    return float(np.linalg.norm(np.diff(p, axis=0), axis=1).sum())


def _comb(curve, teeth, straight):
    if straight is not None:
        return np.zeros((0, 3)), np.zeros((0, 3))
    u = evaluation.span_params(curve, teeth)
    kvec = np.nan_to_num(evaluation.curvature_vectors(curve, u), nan=0.0, posinf=0.0, neginf=0.0)
    return evaluation.derivatives3(curve, u, 0)[0], kvec


def _profile(curve, m, straight):
    if straight is not None:
        return np.array([0.0, straight]), np.zeros(2)
    s, k = metrics.curvature_profile(curve, m, newton=0)
    return s, np.nan_to_num(k, nan=0.0)


def _points(curve, diagonal):
    return evaluation.derivatives3(curve, polyline_params(curve, diagonal), 0)[0]


def _diagonal(curves) -> float:
    pts = np.vstack([evaluation.derivatives3(c, evaluation.span_params(c, 8), 0)[0] for c in curves]) \
        if curves else np.zeros((1, 3))
    return float(np.linalg.norm(pts.max(axis=0) - pts.min(axis=0))) or 1.0


def _default_scale(combs, diagonal, n_curves) -> tuple[float, float]:
    """``(scale, cap)``: comb length per unit curvature, so that the 95th percentile of
    ``k`` draws ``0.08 min(1, sqrt(20 / curves))`` of the diagonal (as the static comb
    plot), and the longest tooth drawn at that scale, twice that (spikes of a noisy
    input would otherwise hide the model)."""
    k = [np.linalg.norm(v, axis=1) for _, v in combs if len(v)]
    k = np.concatenate(k) if k else np.zeros(0)
    k = k[k > 0]
    ref = float(np.percentile(k, 95)) if k.size else 0.0
    frac = 0.08 * min(1.0, float(np.sqrt(20.0 / max(n_curves, 1))))
    return (frac * diagonal / ref if ref > 0 else 0.0), 2.0 * frac * diagonal


# --------------------------------------------------------------------------- statuses


def curve_status(entry: dict, denoised: bool = False) -> str:
    """The :data:`CURVE_STATUSES` word for a report curve entry (first that applies)."""
    if entry.get("less_fair"):
        return "less fair"
    if denoised:
        return "denoised"
    if entry.get("retouched"):
        return "retouched"
    if entry.get("kept"):
        return "kept"
    return "faired" if entry.get("faired") else "exact"


def _join_status(j: dict, unchanged: set) -> str:
    touches_kept = any(n in unchanged for n in j["curves"])
    if j["kind"] == "g1":
        return "pinned to a kept curve" if touches_kept and j.get("faired", True) else (
            "made G1" if j.get("faired", True) else "G1 in the input")
    return "corner"


# --------------------------------------------------------------------------- scenes


def _view(i, name, status, before, after, diagonal):
    straight_b = _straight(before, diagonal)
    nb = _teeth(before)
    cb, pb = _comb(before, nb, straight_b), _profile(before, nb, straight_b)
    points = _points(before, diagonal)
    if after is None:
        return CurveView(i, name, status, points, None, cb, None, pb, None)
    if after is before:
        return CurveView(i, name, status, points, points, cb, cb, pb, pb)
    straight_a = _straight(after, diagonal)
    na = _teeth(after)
    return CurveView(i, name, status, points, _points(after, diagonal), cb,
                     _comb(after, na, straight_a), pb, _profile(after, na, straight_a))


def fair_scene(curves, report: dict) -> Scene:
    """The scene of a fairing run: ``curves`` are the dicts given to
    :func:`wireframe_fair.report.record.make_report` (``before``, ``after``), ``report`` its
    result (statuses, joins, fixed points from ``run.options.fix_points``)."""
    run = report.get("run", {})
    entries = report["curves"]
    if len(curves) != len(entries):
        raise ValueError(f"{len(curves)} curves but {len(entries)} report entries")
    diagonal = _diagonal([c["before"] for c in curves] + [c["after"] for c in curves])
    denoised = {str(n) for n in (run.get("denoised") or [])}
    labels = [CurveRecord.label_of(e["name"], e.get("entity_id")) for e in entries]
    views = []
    for i, (c, e) in enumerate(zip(curves, entries)):
        status = curve_status(e, denoised=labels[i] in denoised)
        views.append(_view(i, labels[i], status, c["before"], c["after"], diagonal))
    unchanged = {lab for lab, e in zip(labels, entries) if e.get("kept") or not e.get("faired")}
    index = {}
    for i, lab in enumerate(labels):
        index.setdefault(lab, i)
    joins = [JoinView(np.asarray(j["vertex"], float), _join_status(j, unchanged),
                      tuple(index.get(n, -1) for n in j["curves"]), j.get("angle_in_deg"),
                      j.get("angle_out_deg")) for j in report["joins"]]
    for p in ((run.get("options") or {}).get("fix_points") or []):
        joins.append(JoinView(np.asarray(p, float).reshape(3), "fixed point", (), None, None))
    scale = _default_scale([v.comb_after for v in views], diagonal, len(views))
    if scale[0] == 0:  # every faired curve straight: scale by the input
        scale = _default_scale([v.comb_before for v in views], diagonal, len(views))
    return Scene(tuple(views), tuple(joins), str(run.get("unit") or ""), diagonal, *scale, True)


def input_scene(wireframe, graph) -> Scene:
    """The scene of an input (``inspect --html``): the curves as read and the joins of
    :func:`wireframe_fair.model.graph.build_graph` with their angles."""
    geoms = [c.geometry for c in wireframe.curves]
    diagonal = _diagonal(geoms)
    views = tuple(_view(i, c.label, "input", c.geometry, None, diagonal)
                  for i, c in enumerate(wireframe.curves))
    joins = []
    for j in graph.joins:
        smooth = j.smooth and not j.corner_set
        joins.append(JoinView(np.asarray(graph.vertices[j.vertex], float),
                              "G1 in the input" if smooth else "corner in the input",
                              tuple(int(c) for c, _ in j.ends),
                              float(j.angle_deg) if np.isfinite(j.angle_deg) else None, None))
    return Scene(views, tuple(joins), str(wireframe.unit or ""), diagonal,
                 *_default_scale([v.comb_before for v in views], diagonal, len(views)), False)
