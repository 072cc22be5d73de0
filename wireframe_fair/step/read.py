"""``read_step``: a STEP file to a :class:`~wireframe_fair.model.wireframe.Wireframe`, safely.

Pipeline: :func:`~wireframe_fair.step.precheck.precheck` (cheap text checks, entity
counts) -> OCCT ``STEPCAFControl_Reader`` in a child process with time and memory
limits (:mod:`._child`, :mod:`._ocp_read`) -> plain data -> value types -> accounting:

* every ``EDGE_CURVE`` and every curve item of a ``GEOMETRIC_(CURVE_)SET`` in the file
  must come back as a curve (edges shared by faces are one curve; a part placed ``k``
  times gives ``k`` curves); other curve entities (pcurves, surface-defining curves,
  an edge's underlying curve) legitimately give no curve of their own;
* every curve must be finite, of length above ``TOL.zero`` x model diagonal, with
  coordinates below 1e15 (OCCT bounds an infinite line at +-2e100), and knots as
  written non-decreasing with consistent multiplicities;
* load and transfer check lists of OCCT are read; fails on curve entities count.

By default a lost or invalid curve raises :class:`InvalidInput` naming the count and the
entity ids; ``keep_going=True`` returns the curves that are valid and lists the losses in
``Wireframe.problems``. ``Wireframe.entity_counts`` holds the accounting (see
:func:`_accounting`): ``curves_read == distinct_entities + extra_instances + unmapped``.
"""

from __future__ import annotations

import os

import numpy as np

from ..curves.nurbs import NurbsData
from ..errors import InvalidInput, UnreadableInput
from ..model.wireframe import CurveRecord, Wireframe
from ..tolerances import TOL
from ._child import run_in_child
from .encoding import escape_step_text
from .precheck import CURVE_TYPES, PrecheckInfo, precheck

__all__ = ["read_step", "DEFAULT_TIMEOUT", "DEFAULT_MEMORY_MB", "HUGE_COORDINATE"]

DEFAULT_TIMEOUT = 300.0
DEFAULT_MEMORY_MB = 6144
#: Coordinates beyond this (any unit) are not a model: OCCT's "infinite" is 2e100.
HUGE_COORDINATE = 1e15
_EDGE_TYPES = ("EDGE_CURVE",)
_SET_ITEM_TYPES = set(CURVE_TYPES) - {"GEOMETRIC_CURVE_SET", "GEOMETRIC_SET", "ORIENTED_EDGE",
                                      "COMPOSITE_CURVE_SEGMENT", "PCURVE"}


def _ids_text(ids, limit=8) -> str:
    ids = sorted(i for i in ids if i is not None)
    text = ", ".join(f"#{i}" for i in ids[:limit])
    return text + (f" (+{len(ids) - limit} more)" if len(ids) > limit else "")


def run_reader(path, timeout, memory_mb, info: PrecheckInfo | None = None) -> dict:
    """The child's plain data. A file in a code page OCCT knows is read with that
    ``read.step.codepage``; one OCCT has no code page for is read from a copy whose
    strings are already in STEP escapes (same entities in the same order)."""
    enc = info.encoding if info is not None else None
    job = {"op": "read", "path": os.path.abspath(path), "memory_mb": memory_mb,
           "codepage": enc.occt if enc is not None and enc.occt is not None else "UTF8"}
    if enc is not None and enc.eight_bit and enc.occt is None:
        import tempfile
        with tempfile.TemporaryDirectory(prefix="wff-escaped-") as tmp:
            copy = os.path.join(tmp, "escaped.step")
            with open(copy, "w", encoding="ascii", newline="") as fh:
                fh.write(escape_step_text(info.text))
            res = run_in_child({**job, "path": copy, "codepage": "UTF8"}, timeout)
    else:
        res = run_in_child(job, timeout)
    if not res["ok"]:
        raise UnreadableInput(res["error"], path=path)
    plain = res["value"]
    if plain["status"] != "retdone":
        fails = [t for _, sev, t in plain.get("load_checks", []) if sev == "fail"][:2]
        raise UnreadableInput(f"OCCT could not read the file (status {plain['status']}"
                              + (f": {'; '.join(fails)}" if fails else "") + ")", path=path)
    return plain


def _dedupe(losses):
    """One loss per entity id (the first reason); id-less losses all kept."""
    seen, out = set(), []
    for eid, why in losses:
        if eid is None or eid not in seen:
            out.append((eid, why))
            seen.add(eid)
    return out


def _entity_id(info: PrecheckInfo, plain: dict, index):
    """STEP ``#id`` of an OCCT model index (the model numbers entities in file order)."""
    if index is None or plain.get("n_model_entities") != info.n_entities:
        return None
    return info.ids[index - 1]


def _record(info, plain, c) -> CurveRecord:
    geo = NurbsData(c["degree"], c["knots"], c["poles"], c["weights"], tuple(c["domain"]))
    color = None if c["color"] is None else tuple(float(x) for x in c["color"])
    return CurveRecord(c["name"], _entity_id(info, plain, c["model_index"]), c["kind"], geo,
                       color, c["layer"], c["part"])


def _invalid_reason(curve: CurveRecord, zero_length: float) -> str | None:
    g = curve.geometry
    if not g.is_finite():
        return "non-finite geometry"
    if np.abs(g.poles).max() > HUGE_COORDINATE:
        return f"coordinates up to {np.abs(g.poles).max():.3g} (unbounded curve?)"
    if np.any(np.diff(g.knots) < 0):
        return "decreasing knots"
    length = g.length()
    if not np.isfinite(length) or length <= zero_length:
        return f"degenerate length {length:.3g} (limit {zero_length:.3g})"
    return None


def _check_curves(curves, losses):
    """Split curves into valid ones and losses ``(entity_id, reason)``."""
    sane = [c for c in curves if c.geometry.is_finite()
            and np.abs(c.geometry.poles).max() <= HUGE_COORDINATE]
    diag = Wireframe(tuple(sane)).diagonal() if sane else 0.0
    zero = max(TOL.zero * diag, 1e-300)
    good = []
    for c in curves:
        why = _invalid_reason(c, zero)
        if why:
            who = f"#{c.entity_id}" if c.entity_id is not None else "curve"
            losses.append((c.entity_id, f"{who}{f' {c.name!r}' if c.name else ''}: {why}"))
        else:
            good.append(c)
    return good


def _model_losses(info: PrecheckInfo, plain: dict, losses, problems):
    for eid, why in info.invalid_curves.items():
        losses.append((eid, f"#{eid}: invalid B-spline as written: {why}"))
    for index, why in plain.get("lost", []):
        eid = _entity_id(info, plain, index)
        losses.append((eid, f"#{eid}: {why}"))
    for stage in ("load_checks", "transfer_checks"):
        fails = [(i, t) for i, sev, t in plain.get(stage, []) if sev == "fail"]
        for index, text in fails[:20]:
            eid = _entity_id(info, plain, index) if index else None
            where = f"#{eid} {info.type_of(eid)}" if eid else "file level"
            problems.append(f"OCCT {stage[:-7]} failure at {where}: {text}")
        if len(fails) > 20:
            problems.append(f"... {len(fails) - 20} more OCCT {stage[:-7]} failures")


def _expected_item(kind: str | None) -> bool:
    """A curve-set item that must give a curve: anything but points and surfaces."""
    if kind is None:
        return True
    return not any(w in kind for w in ("POINT", "SURFACE", "PLANE", "PLACEMENT"))


def _healed(plain: dict, unread: list, diagonal: float) -> set:
    """Indices of unread EDGE_CURVEs whose two vertices are end points of curves that
    carry no entity (OCCT shape healing rebuilt or split those edges)."""
    ends = [c["local_ends"] for c in plain.get("curves", [])
            if c["model_index"] is None and c.get("local_ends") is not None]
    if not ends:
        return set()
    pts = np.vstack(ends)
    tol = max(1e-5 * diagonal, 1e-9)
    out = set()
    for index, p, q in unread:
        if p is None or q is None or len(p) != 3 or len(q) != 3:
            continue
        near = [np.min(np.linalg.norm(pts - np.asarray(v), axis=1)) <= tol for v in (p, q)]
        if all(near):
            out.add(index)
    return out


def _container(kind: str | None) -> bool:
    return kind is not None and kind not in CURVE_TYPES and not any(
        w in kind for w in ("POINT", "VERTEX", "DIRECTION", "VECTOR", "PLACEMENT"))


def _not_read(info, plain, distinct, lost_ids, diag, n_unmapped) -> dict:
    """Expected curve entities (EDGE_CURVEs, curve-set items) without a curve, split into
    the legitimate cases and the missing ones."""
    eid = lambda i: _entity_id(info, plain, i)  # noqa: E731
    bound = {eid(i): r for i, r in plain.get("bound", {}).items()}
    seeds = [i for i in bound if _container(info.type_of(i))]
    in_transfer = info.reachable(seeds)
    edges = set(info.curve_ids.get("EDGE_CURVE", ()))
    items = {i for i in info.curve_set_items if _expected_item(info.type_of(i))}
    unbounded = {eid(i) for i in plain.get("unbounded", [])}
    healed = {eid(i) for i in _healed(plain, plain.get("unread_edges", []), diag)}
    rest = (edges | items) - distinct - lost_ids - unbounded - healed
    outside = {i for i in rest if i not in in_transfer}
    unmapped = {i for i in rest - outside if bound.get(i)}
    if len(unmapped) > n_unmapped:
        unmapped = set()
    return {"edge_curve_entities": len(edges), "curve_set_items": len(items),
            "unbounded_skipped": sorted(unbounded - {None}), "healed_edges": sorted(healed),
            "outside_transferred_shapes": sorted(outside),
            "transferred_without_entity": sorted(unmapped),
            "entities_not_read": sorted(rest - outside - unmapped)}


def _accounting(info: PrecheckInfo, plain: dict, curves, losses) -> dict:
    """Curve entities in the file vs curves read, with the legitimate differences."""
    read_ids = [c.entity_id for c in curves]
    distinct = {i for i in read_ids if i is not None}
    n_unmapped = sum(1 for i in read_ids if i is None)
    counts = {
        "file": dict(info.curve_counts),
        "curve_entities": sum(v for k, v in info.curve_counts.items() if k in _SET_ITEM_TYPES),
        "curves_read": len(curves),
        "from_edges": sum(1 for c in plain.get("curves", []) if c["source"] == "edge"),
        "recovered": sum(1 for c in plain.get("curves", []) if c["source"] == "recovered"),
        "distinct_entities": len(distinct),
        "extra_instances": len(read_ids) - n_unmapped - len(distinct),
        "unmapped": n_unmapped,
        "degenerated_edges_skipped": plain.get("degenerated", 0),
    }
    if plain.get("n_model_entities") == info.n_entities:
        diag = Wireframe(tuple(curves)).diagonal() if curves else 0.0
        counts.update(_not_read(info, plain, distinct, {i for i, _ in losses}, diag,
                                n_unmapped))
    else:
        counts.update(edge_curve_entities=len(info.curve_ids.get("EDGE_CURVE", ())),
                      curve_set_items=0, unbounded_skipped=[], healed_edges=[],
                      outside_transferred_shapes=[], transferred_without_entity=[],
                      entities_not_read=[])
    counts["lost"] = len(losses) + len(counts["entities_not_read"])
    counts["other_curve_entities"] = counts["curve_entities"] - len(
        distinct & {i for t in _SET_ITEM_TYPES for i in info.curve_ids.get(t, ())})
    return counts


def _explain(counts: dict) -> str:
    return (f"{counts['curve_entities']} curve entities and {counts['edge_curve_entities']} "
            f"EDGE_CURVEs in the file, {counts['curve_set_items']} curve-set items; "
            f"{counts['curves_read']} curves read = {counts['distinct_entities']} distinct "
            f"entities + {counts['extra_instances']} extra placed instances + "
            f"{counts['unmapped']} without entity ({counts['recovered']} recovered from "
            f"curve sets); {counts['other_curve_entities']} other curve entities are "
            f"pcurves, surface or edge-underlying curves; "
            f"{counts['degenerated_edges_skipped']} degenerated edges skipped; "
            f"{len(counts['healed_edges'])} EDGE_CURVEs rebuilt by OCCT shape healing and "
            f"{len(counts['transferred_without_entity'])} curve entities transferred into "
            f"curves without entity; {len(counts['unbounded_skipped'])} unbounded curves "
            f"(construction lines) skipped; {len(counts['outside_transferred_shapes'])} "
            f"EDGE_CURVEs/items outside every transferred shape (e.g. construction history)")


def read_step(path, *, keep_going: bool = False, timeout: float = DEFAULT_TIMEOUT,
              memory_mb: int | None = DEFAULT_MEMORY_MB,
              codepage: str | None = None) -> Wireframe:
    """Read every curve of a STEP file (see module doc); coordinates in the file's unit.
    ``codepage`` decodes names held as raw 8-bit bytes (default: UTF-8, else detected;
    the problems say which code page was used and how sure the detection is).

    Raises UnreadableInput (not a readable STEP file, reader crash, time or memory
    limit) or InvalidInput (curves lost or invalid, or no curves at all)."""
    path = os.fspath(path)
    info = precheck(path, codepage)
    plain = run_reader(path, timeout, memory_mb, info)
    losses, problems = [], []
    note = info.encoding.note()
    if note:
        problems.append(note)
    _model_losses(info, plain, losses, problems)
    curves = _check_curves([_record(info, plain, c) for c in plain.get("curves", [])], losses)
    if plain.get("n_model_entities") != info.n_entities:
        problems.append(f"OCCT model has {plain.get('n_model_entities')} entities, the file "
                        f"{info.n_entities}: entity ids not mapped")
    counts = _accounting(info, plain, curves, losses)
    for eid in counts["entities_not_read"]:
        losses.append((eid, f"#{eid} {info.type_of(eid)}: no curve obtained"))
    losses = _dedupe(losses)
    counts["lost"] = len(losses)
    problems.insert(1 if note else 0, _explain(counts))
    problems.extend(why for _, why in losses)
    lost_text = (f"{len(losses)} curve(s) lost or invalid: "
                 f"{_ids_text({i for i, _ in losses}) or 'no entity ids'}; "
                 f"first: {losses[0][1]}") if losses else ""
    if not curves:
        raise InvalidInput(f"no curves: the file has {counts['edge_curve_entities']} edges and "
                           f"{counts['curve_set_items']} curve-set items, "
                           f"{len(counts['unbounded_skipped'])} unbounded curves skipped"
                           + (f"; {lost_text}" if losses else
                              " (tessellated-only or geometry-free model?)"), path=path)
    if losses and not keep_going:
        raise InvalidInput(f"{lost_text} (use --keep-going to read the rest)", path=path)
    return Wireframe(tuple(curves), plain["unit"], plain["unit_mm"], info.schema or "",
                     path, tuple(problems), counts)
