"""The machine-readable before/after report of a fairing run (numpy and json only).

:func:`make_report` turns the run's curves (geometry before and after), joins, run
description and timings into one plain, JSON-serialisable ``dict`` (schema
``wireframe_fair.report/1``, documented field by field in ``docs/report.md``);
:func:`write_report` writes it atomically, :func:`load_report` reads it back and
:func:`check_bounds` compares it with the bounds of a sample case (``expected.json``).

Lengths are in the file's unit (``run["unit"]``), angles in degrees, times in seconds.
Values that do not exist are ``null``, never NaN: a relative length change of a
zero-length curve, the maximum over an empty set (no G1 joins), a ratio with a zero
denominator.
"""

from __future__ import annotations

import dataclasses
import enum
import json
import math
import os
from pathlib import Path

import numpy as np

from .. import files
from ..errors import InvalidInput, UnreadableInput, WriteFailed
from ..quality import metrics
from ..quality.fairness_bound import PLANE_FRACTION, assess

__all__ = ["SCHEMA", "CURVE_KEYS", "JOIN_KEYS", "SUMMARY_KEYS", "RUN_KEYS", "make_report",
           "curve_entry", "join_entry", "summarise", "write_report", "load_report",
           "check_bounds", "to_json_value"]

SCHEMA = "wireframe_fair.report/1"

#: Keys of ``report["curves"][i]``.
CURVE_KEYS = ("name", "kind", "entity_id", "faired", "kept", "retouched", "length_in", "length_out",
              "length_change_rel", "max_deviation", "bending_energy_in", "bending_energy_out",
              "curvature_variation_in", "curvature_variation_out", "curvature_extrema_in",
              "curvature_extrema_out", "control_points", "fixed_point_error", "less_fair",
              "less_fair_reason", "fairness_ratio", "kept_exact", "held_by_tube")
#: Keys of ``report["joins"][i]``.
JOIN_KEYS = ("vertex", "curves", "kind", "faired", "hooked", "angle_in_deg", "angle_out_deg",
             "same_sense", "position_error", "g2_jump_in", "g2_jump_out", "radius_jump_in",
             "radius_jump_out")
#: Keys of ``report["summary"]``.
SUMMARY_KEYS = ("curves", "faired_curves", "joins", "g1_joins", "corner_joins",
                "max_g1_angle_deg", "max_g1_angle_unfaired_deg", "max_g2_jump_rel",
                "max_corner_angle_change_deg", "max_position_error", "max_fixed_point_error",
                "max_length_change_rel", "max_deviation", "curves_less_fair",
                "curves_kept_exact", "curves_held_by_tube", "read_seconds",
                "fair_seconds", "write_seconds", "total_seconds", "fair_to_io_ratio", "unit")
#: Keys of ``report["run"]`` (missing ones are null; extra ones are kept).
RUN_KEYS = ("flow", "flow_name", "options", "time", "steps", "steady", "message", "unit",
            "input", "output", "tolerance")

_IN_CURVE = ("name", "kind", "entity_id", "before", "after", "deviation", "fixed_point_error",
             "control_points", "faired")
_IN_JOIN = ("vertex", "curves", "kind", "angle_in_deg", "angle_out_deg", "position_error")
_TIMINGS = ("read_seconds", "fair_seconds", "write_seconds")
#: Relative growth of int (dk/ds)^2 ds above which a curve counts as less fair.
LESS_FAIR_RTOL = metrics.LESS_FAIR_RTOL


# --------------------------------------------------------------------------- JSON values


def to_json_value(x):
    """Plain JSON value: numpy scalars/arrays to Python, tuples to lists, paths to
    strings, enums to their values, dataclasses to dicts, non-finite floats to ``None``;
    dict keys become strings."""
    if isinstance(x, enum.Enum):
        return to_json_value(x.value)
    if dataclasses.is_dataclass(x) and not isinstance(x, type):
        return to_json_value(dataclasses.asdict(x))
    if isinstance(x, dict):
        return {str(k): to_json_value(v) for k, v in x.items()}
    if isinstance(x, (list, tuple, np.ndarray)):
        return [to_json_value(v) for v in x]
    if isinstance(x, (bool, np.bool_)):
        return bool(x)
    if isinstance(x, (int, np.integer)):
        return int(x)
    if isinstance(x, (float, np.floating)):
        return float(x) if math.isfinite(x) else None
    if x is None or isinstance(x, str):
        return x
    if isinstance(x, os.PathLike):
        return os.fspath(x)
    raise TypeError(f"cannot put a {type(x).__name__} into the report: {x!r}")


def _num(x):
    return None if x is None else to_json_value(float(x))


def _require(d: dict, keys, what: str):
    if not isinstance(d, dict):
        raise TypeError(f"{what} must be a dict, got {type(d).__name__}")
    missing = [k for k in keys if k not in d]
    if missing:
        raise ValueError(f"{what} lacks keys {missing}")


# --------------------------------------------------------------------------- entries


def curve_entry(c: dict, index: int = 0, tolerance: float | None = None) -> dict:
    """One ``report["curves"]`` entry from a caller's curve dict (see module doc);
    ``tolerance``: the run's deviation tolerance (planarity of a less-fair curve is
    judged against it: :func:`.fairness_bound.assess`)."""
    _require(c, _IN_CURVE, f"curve {index} ({c.get('name', '?')!r})" if isinstance(c, dict)
             else f"curve {index}")
    mi = metrics.curve_metrics(c["before"])
    mo = mi if c["after"] is c["before"] else metrics.curve_metrics(c["after"])
    rel = (mo.length - mi.length) / mi.length if mi.length > 0 else None
    # a curve the run wrote as read (not faired, or kept) is its input: on the written
    # file it differs by the last written digit, which on a micro-span moves
    # int (dk/ds)^2 ds by a factor (round-off of the measure, not of the curve)
    grew = bool(c["faired"]) and not c.get("kept", False) and metrics.less_fair(mo, mi)
    verdict = assess(c["before"], c["after"], mi, mo, PLANE_FRACTION * (tolerance or 0.0),
                     tuple(c.get("g2_ends", (False, False)))) if grew else None
    return to_json_value({
        "name": str(c["name"]), "kind": str(c["kind"]), "entity_id": c["entity_id"],
        "faired": bool(c["faired"]), "kept": bool(c.get("kept", False)),
        "retouched": bool(c.get("retouched", False)),
        "length_in": mi.length, "length_out": mo.length,
        "length_change_rel": rel, "max_deviation": _num(c["deviation"]),
        "bending_energy_in": mi.bending_energy, "bending_energy_out": mo.bending_energy,
        "curvature_variation_in": mi.curvature_variation,
        "curvature_variation_out": mo.curvature_variation,
        "curvature_extrema_in": mi.curvature_extrema, "curvature_extrema_out": mo.curvature_extrema,
        "control_points": int(c["control_points"]), "fixed_point_error": _num(c["fixed_point_error"]),
        "less_fair": bool(grew),
        "less_fair_reason": verdict.reason if verdict else None,
        "fairness_ratio": verdict.ratio if verdict else None,
        # why the curve is written exactly as read (no fit matched it), or was held by the
        # tolerance tube (stopped on it, or kept as its input): null when neither
        "kept_exact": c.get("kept_exact"), "held_by_tube": c.get("held_by_tube"),
    })


def _same_sense(a_in, a_out):
    """The join keeps its tangent sense: both angles on the same side of 90 degrees."""
    if a_in is None or a_out is None:
        return None
    return (a_in < 90.0) == (a_out < 90.0)


def join_entry(j: dict, index: int = 0) -> dict:
    """One ``report["joins"]`` entry; ``same_sense`` is computed unless given."""
    _require(j, _IN_JOIN, f"join {index}")
    if j["kind"] not in ("g1", "corner"):
        raise ValueError(f"join {index}: kind must be 'g1' or 'corner', got {j['kind']!r}")
    a_in, a_out = _num(j["angle_in_deg"]), _num(j["angle_out_deg"])
    same = j["same_sense"] if "same_sense" in j else _same_sense(a_in, a_out)
    vertex = [float(v) for v in np.asarray(j["vertex"], float).reshape(3)]
    return to_json_value({"vertex": vertex, "curves": [str(n) for n in j["curves"]],
                          "kind": j["kind"], "faired": bool(j.get("faired", True)),
                          "hooked": bool(j.get("hooked", False)), "angle_in_deg": a_in, "angle_out_deg": a_out,
                          "same_sense": same, "position_error": _num(j["position_error"]),
                          **{k: _num(j.get(k)) for k in ("g2_jump_in", "g2_jump_out",
                                                          "radius_jump_in", "radius_jump_out")}})


# --------------------------------------------------------------------------- summary


def _max(values):
    vals = [v for v in values if v is not None]
    return max(vals) if vals else None


def summarise(curves: list[dict], joins: list[dict], timings: dict, unit) -> dict:
    """``report["summary"]`` from the entries (maxima over curves and joins)."""
    g1 = [j for j in joins if j["kind"] == "g1"]
    corner = [j for j in joins if j["kind"] == "corner"]
    t = {k: _num(timings[k]) for k in _TIMINGS}
    known = None not in t.values()
    io = t["read_seconds"] + t["write_seconds"] if known else 0.0
    turn = [None if j["angle_in_deg"] is None or j["angle_out_deg"] is None
            else abs(j["angle_out_deg"] - j["angle_in_deg"]) for j in corner]
    return to_json_value({
        "curves": len(curves),
        "faired_curves": sum(1 for c in curves if c["faired"]),
        "joins": len(joins), "g1_joins": len(g1), "corner_joins": len(corner),
        "max_g1_angle_deg": _max(j["angle_out_deg"] for j in g1 if j.get("faired", True)),
        "max_g1_angle_unfaired_deg": _max(j["angle_out_deg"] for j in g1
                                          if not j.get("faired", True)),
        "max_g2_jump_rel": _max(j.get("g2_jump_out") for j in g1 if j.get("faired", True)),
        "max_corner_angle_change_deg": _max(turn),
        "max_position_error": _max(j["position_error"] for j in joins),
        "max_fixed_point_error": _max(c["fixed_point_error"] for c in curves),
        "max_length_change_rel": _max(None if c["length_change_rel"] is None
                                      else abs(c["length_change_rel"]) for c in curves),
        "max_deviation": _max(c["max_deviation"] for c in curves),
        "curves_less_fair": sum(1 for c in curves if c["less_fair"]),
        "curves_kept_exact": sum(1 for c in curves if c.get("kept_exact")),
        "curves_held_by_tube": sum(1 for c in curves if c.get("held_by_tube")),
        **t, "total_seconds": sum(t.values()) if known else None,
        "fair_to_io_ratio": t["fair_seconds"] / io if io > 0 else None,
        "unit": unit,
    })


def make_report(curves, joins, run: dict, timings: dict) -> dict:
    """The report ``dict`` (schema :data:`SCHEMA`, see ``docs/report.md``).

    curves : dicts with name, kind, entity_id, before, after (NurbsData or BSplineCurve),
        deviation (max distance after -> before, measured by the caller on the written
        file; None -> null), fixed_point_error, control_points (after), faired, kept
        (optional, default False), g2_ends (optional: its start and end at joins made
        curvature continuous, whose curvature the fairness bound holds).
    joins : dicts with vertex (3 floats), curves (names), kind ('g1' | 'corner'),
        angle_in_deg, angle_out_deg, position_error (optional same_sense; optional faired,
        default True: a free-form curve at the join was faired, kept or not).
    run : flow, flow_name, options, time, steps, steady, message, unit, input, output,
        tolerance (missing keys -> null, extra keys kept).
    timings : read_seconds, fair_seconds, write_seconds.
    """
    if not isinstance(run, dict):
        raise TypeError(f"run must be a dict, got {type(run).__name__}")
    _require(timings, _TIMINGS, "timings")
    tol = run.get("tolerance")
    ce = [curve_entry(c, i, tol) for i, c in enumerate(curves)]
    je = [join_entry(j, i) for i, j in enumerate(joins)]
    r = to_json_value({**{k: run.get(k) for k in RUN_KEYS}, **run})
    return {"schema": SCHEMA, "run": r, "curves": ce, "joins": je,
            "summary": summarise(ce, je, timings, r["unit"])}


# --------------------------------------------------------------------------- files


def write_bytes_atomic(data: bytes, path) -> Path:
    """Write ``data`` to ``path`` whole or not at all (:mod:`.files`); a failure is a
    :class:`WriteFailed` naming the file."""
    try:
        return files.write_bytes_atomic(data, path)
    except OSError as exc:
        raise WriteFailed(f"cannot write: {exc.strerror or exc}", path=Path(path)) from exc


def write_text_atomic(text: str, path) -> Path:
    """:func:`write_bytes_atomic` of ``text`` in UTF-8."""
    return write_bytes_atomic(text.encode("utf-8"), path)


def write_report(report: dict, path) -> Path:
    """Write the report as indented UTF-8 JSON, atomically; NaN is refused."""
    try:
        text = json.dumps(report, indent=2, ensure_ascii=False, allow_nan=False)
    except ValueError as exc:
        raise WriteFailed(f"report is not valid JSON: {exc}", path=path) from exc
    return write_text_atomic(text + "\n", path)


def load_report(path) -> dict:
    """Read a report; missing or non-JSON files raise UnreadableInput, a wrong schema
    InvalidInput."""
    try:
        with open(path, encoding="utf-8") as fh:
            data = json.load(fh)
    except OSError as exc:
        raise UnreadableInput(f"cannot read report: {exc.strerror or exc}", path=path) from exc
    except ValueError as exc:
        raise UnreadableInput(f"not a JSON report: {exc}", path=path) from exc
    if not isinstance(data, dict) or data.get("schema") != SCHEMA:
        got = data.get("schema") if isinstance(data, dict) else type(data).__name__
        raise InvalidInput(f"report schema must be {SCHEMA!r}, got {got!r}", path=path)
    return data


# --------------------------------------------------------------------------- bounds

_OPS = {"max": (lambda v, b: v <= b, "exceeds max"), "min": (lambda v, b: v >= b, "is below min"),
        "eq": (lambda v, b: v == b, "differs from eq")}


def _check_value(label: str, value, bound: dict) -> list[str]:
    out = []
    for op, b in bound.items():
        if op == "kind":
            continue
        if op not in _OPS:
            raise ValueError(f"{label}: unknown bound {op!r} (use {sorted(_OPS)})")
        test, words = _OPS[op]
        if value is None or isinstance(value, (dict, list)):
            out.append(f"{label} is {json.dumps(value)}, cannot meet {op} {b!r}")
        elif not test(value, b):
            out.append(f"{label} = {value!r} {words} {b!r}")
    return out


def _entry_label(section: str, i: int, e: dict) -> str:
    if section == "curves":
        eid = f" (#{e['entity_id']})" if e.get("entity_id") is not None else ""
        return f"curve {i} {e.get('name', '')!r}{eid}"
    return f"join {i} {'/'.join(e.get('curves', []))} ({e.get('kind')})"


def check_bounds(report: dict, expected: dict) -> list[str]:
    """Violations of ``expected`` bounds, as readable sentences (empty list = pass).

    ``expected = {"summary": {key: bound}, "curves": {key: bound}, "joins": {key: bound}}``
    where a bound is a dict of ``max`` (value <= max), ``min`` (value >= min), ``eq``
    (value == eq); ``curves``/``joins`` bounds apply to every entry, optionally only to
    entries of one ``kind`` (``{"max": 1e-6, "kind": "g1"}``). A key the report lacks,
    or a null value, is a violation (a typo in a bound must not pass silently).
    """
    out = []
    for key, bound in expected.get("summary", {}).items():
        s = report.get("summary", {})
        if key not in s:
            out.append(f"summary has no field {key!r} (bound {bound})")
        else:
            out += _check_value(f"summary.{key}", s[key], bound)
    for section in ("curves", "joins"):
        for key, bound in expected.get(section, {}).items():
            out += _check_entries(report, section, key, bound)
    unknown = set(expected) - {"summary", "curves", "joins"}
    out += [f"expected has an unknown section {k!r}" for k in sorted(unknown)]
    return out


def _check_entries(report, section, key, bound):
    out = []
    for i, e in enumerate(report.get(section, [])):
        if "kind" in bound and e.get("kind") != bound["kind"]:
            continue
        label = _entry_label(section, i, e)
        if key not in e:
            out.append(f"{label} has no field {key!r}")
        else:
            out += _check_value(f"{label} {key}", e[key], bound)
    return out
