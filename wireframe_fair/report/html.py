"""One self-contained HTML page of a fairing report, for designers.

:func:`write_html` renders a report (:mod:`wireframe_fair.report.record`) top-down the way a
designer checks work: the verdict (each bound pass / fail, :func:`verdict`) with the
summary table, the interactive 3-D view of a :class:`wireframe_fair.report.scene.Scene`
(:mod:`wireframe_fair.report.viewer`, when one is given), the joins and curves tables
(sortable; a row selects its curve in the view), the static plots embedded as base64
PNG, and the run options collapsed at the bottom. :func:`write_inspect_html` is the
same view of an input (``inspect --html``). The page needs no other file and no
network. Every text from the model (curve names, paths, messages) is HTML-escaped.
Numbers are shown with 6 significant digits (``format_value``); ``null`` shows as "n/a".

Bounds (from ``report["run"]``, all optional): ``g1_angle_tol_deg`` (default 1e-6 deg)
for ``max_g1_angle_deg``; ``tolerance`` (model units) for ``max_deviation`` and, unless
``fixed_point_tol`` is given, for ``max_fixed_point_error``; ``position_tol`` for
``max_position_error``. ``curves_less_fair > 0`` is a warning.
"""

from __future__ import annotations

import base64
from html import escape
from pathlib import Path

from .record import write_text_atomic

__all__ = ["write_html", "render_html", "format_value", "summary_checks", "verdict",
           "render_inspect_html", "write_inspect_html", "G1_ANGLE_TOL_DEG"]

#: Default bound on the G1 join angle after fairing (degrees).
G1_ANGLE_TOL_DEG = 1e-6

_CSS = """
body{font-family:system-ui,sans-serif;margin:1.5em;color:#222}
h1{font-size:1.4em}h2{font-size:1.15em;margin-top:1.6em}
table{border-collapse:collapse;font-size:.85em;margin:.4em 0}
th,td{border:1px solid #ccc;padding:.2em .5em;text-align:right}
th{background:#f0f0f0}td.t{text-align:left}
.pass{background:#d8f3d8}.fail{background:#f8d0d0}.warn{background:#fbecc0}
img{max-width:100%;border:1px solid #ddd;margin:.5em 0}
ul.verdict{list-style:none;padding:0}ul.verdict li{margin:.2em 0;padding:.25em .6em}
.overall{font-size:1.1em;font-weight:bold;padding:.4em .8em;display:inline-block}
details{margin:1em 0}summary{cursor:pointer;font-weight:bold}
table.wf-sortable th{cursor:pointer}th[data-sort=asc]::after{content:" \\25B2"}
th[data-sort=desc]::after{content:" \\25BC"}tr[data-curve],tr[data-join]{cursor:pointer}
tr.wf-sel td{outline:2px solid #ff00ff}.hint{color:#555;font-size:.85em}
#wf-main{display:flex;gap:1em;flex-wrap:wrap}#wf-view{flex:3 1 640px;height:620px;
border:1px solid #ddd}#wf-side{flex:1 1 300px;font-size:.85em}#wf-info h3{font-size:1em;
margin:.2em 0;word-break:break-all}#wf-controls label{margin-right:.8em}
"""


def format_value(v) -> str:
    """Display form: n/a, yes/no, integers as is, floats with 6 significant digits."""
    if v is None:
        return "n/a"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        return f"{v:.6g}"
    if isinstance(v, dict):
        return ", ".join(f"{k}={format_value(x)}" for k, x in v.items())
    if isinstance(v, list):
        return ", ".join(format_value(x) for x in v)
    return str(v)


def _cell(v, cls: str = "", text: bool = False) -> str:
    classes = " ".join(c for c in (cls, "t" if text else "") if c)
    attr = f' class="{classes}"' if classes else ""
    if isinstance(v, (int, float)) and not isinstance(v, bool):
        attr += f' data-v="{v!r}"'  # the exact value, for sorting
    return f"<td{attr}>{escape(format_value(v))}</td>"


def _table(header, rows, sortable: bool = False) -> str:
    head = "".join(f"<th>{escape(h)}</th>" for h in header)
    cls = ' class="wf-sortable"' if sortable else ""
    return f"<table{cls}><tr>{head}</tr>\n" + "\n".join(rows) + "\n</table>"


# --------------------------------------------------------------------------- checks


def _bounds(run: dict) -> dict:
    tol = run.get("tolerance")
    return {"max_g1_angle_deg": run.get("g1_angle_tol_deg", G1_ANGLE_TOL_DEG),
            "max_deviation": tol,
            "max_fixed_point_error": run.get("fixed_point_tol", tol),
            "max_position_error": run.get("position_tol")}


def summary_checks(report: dict) -> list[tuple[str, object, object, str]]:
    """``(key, value, bound, status)`` for every summary field; status is ``pass`` /
    ``fail`` (value above its bound, or null while bounded), ``warn``
    (curves_less_fair > 0) or ``info`` (no bound)."""
    bounds = _bounds(report.get("run", {}))
    out = []
    for key, value in report["summary"].items():
        bound = bounds.get(key)
        if key == "curves_less_fair":
            out.append((key, value, 0, "warn" if value else "pass"))
        elif bound is None:
            out.append((key, value, None, "info"))
        elif key == "max_g1_angle_deg" and value is None:
            out.append((key, value, bound, "pass"))  # no G1 join to violate the bound
        else:
            ok = value is not None and value <= bound
            out.append((key, value, bound, "pass" if ok else "fail"))
    return out


# --------------------------------------------------------------------------- sections


def _run_section(run: dict) -> str:
    keys = ["flow", "flow_name", "time", "steps", "steady", "message", "unit", "input",
            "output", "tolerance"]
    rows = [f"<tr><th>{escape(k)}</th>{_cell(run.get(k), text=True)}</tr>" for k in keys]
    opts = run.get("options") or {}
    rows += [f"<tr><th>option {escape(str(k))}</th>{_cell(v, text=True)}</tr>"
             for k, v in opts.items()]
    extra = [k for k in run if k not in keys and k != "options"]
    rows += [f"<tr><th>{escape(k)}</th>{_cell(run[k], text=True)}</tr>" for k in extra]
    return ('<details id="wf-run"><summary>Run: options and how it ended</summary>\n<h2>Run</h2>\n'
            "<table>\n" + "\n".join(rows) + "\n</table></details>")


def _summary_section(report: dict) -> str:
    rows = []
    for k, v, b, st in summary_checks(report):
        cls = "" if st == "info" else st
        bound = "" if b is None else escape(format_value(b))
        rows.append(f'<tr><td class="t">{escape(k)}</td>{_cell(v, cls)}<td>{bound}</td>'
                    f'{_cell(st, cls, text=True)}</tr>')
    return ("<details><summary>All summary numbers</summary>\n<h2>Summary</h2>\n"
            + _table(["metric", "value", "bound", "status"], rows) + "</details>")


def _length_bound(run: dict):
    """The bound on ``abs(length_change_rel)`` the run asked for (``--length P%``)."""
    s = str((run.get("options") or {}).get("length", "")).strip()
    if s.endswith("%"):
        try:
            return float(s[:-1]) / 100.0
        except ValueError:
            return None
    return None


def verdict(report: dict) -> list[tuple[str, str, str]]:
    """``(check, sentence, status)`` for the numbers a designer looks at first: G1
    angle, deviation against tolerance, fixed points, length change, curves less fair
    and why, time; status ``pass`` / ``fail`` / ``warn`` / ``info`` as
    :func:`summary_checks`."""
    s, run = report["summary"], report.get("run", {})
    checks = {k: (v, b, st) for k, v, b, st in summary_checks(report)}
    unit = s.get("unit") or ""
    f = format_value
    out = []
    v, b, st = checks.get("max_g1_angle_deg", (None, None, "info"))
    out.append(("G1", f"{s.get('g1_joins')} G1 joins: largest angle after fairing {f(v)} deg "
                f"(bound {f(b)} deg)" + (f"; joins between exact curves keep their input angle "
                f"up to {f(s['max_g1_angle_unfaired_deg'])} deg"
                if s.get("max_g1_angle_unfaired_deg") is not None else ""), st))
    v, b, st = checks.get("max_deviation", (None, None, "info"))
    out.append(("deviation", f"largest distance from the input {f(v)} {unit} (tolerance {f(b)} {unit})", st))
    if s.get("max_fixed_point_error") and s.get("max_fixed_point_error") > 0:
        v, b, st = checks["max_fixed_point_error"]
        out.append(("fixed points", f"largest fixed-point error {f(v)} {unit} (bound {f(b)} {unit})", st))
    lb, lv = _length_bound(run), s.get("max_length_change_rel")
    lst = "info" if lb is None or lv is None else ("pass" if lv <= lb * (1 + 1e-9) else "fail")
    mode = (run.get("options") or {}).get("length", "keep")
    released = run.get("length_released") or []
    out.append(("length", f"largest relative length change {f(lv)} (--length {mode}"
                + (f", bound {f(lb)}" if lb is not None else "") + ")"
                + (f"; {len(released)} curve(s) released from the length" if released else ""), lst))
    n_less = s.get("curves_less_fair") or 0
    reasons: dict[str, int] = {}
    for c in report["curves"]:
        if c.get("less_fair"):
            reasons[c.get("less_fair_reason") or "unknown"] = reasons.get(c.get("less_fair_reason") or "unknown", 0) + 1
    why = ", ".join(f"{n} {r}" for r, n in sorted(reasons.items(), key=lambda x: -x[1]))
    out.append(("less fair", f"{n_less} of {s.get('curves')} curves less fair than their input"
                + (f": {why}" if why else ""), "warn" if n_less else "pass"))
    out.append(("time", f"total {f(s.get('total_seconds'))} s (read {f(s.get('read_seconds'))}, "
                f"fair {f(s.get('fair_seconds'))}, write {f(s.get('write_seconds'))})", "info"))
    return out


def _verdict_section(report: dict) -> str:
    items = verdict(report)
    worst = ("fail" if any(st == "fail" for *_, st in items)
             else "warn" if any(st == "warn" for *_, st in items) else "pass")
    word = {"fail": "FAIL: a bound is not met", "warn": "PASS, with warnings",
            "pass": "PASS: every bound is met"}[worst]
    lis = "".join(f'<li class="{st if st != "info" else ""}" data-check="{escape(k)}"><b>'
                  f"{escape(k)}</b> ({escape(st)}): {escape(text)}</li>" for k, text, st in items)
    return (f'<section id="wf-verdict"><h2>Verdict</h2><p class="overall {worst}">{escape(word)}</p>'
            f'<ul class="verdict">{lis}</ul></section>')


_CURVE_COLS = ["name", "kind", "entity_id", "faired", "length_in", "length_out",
               "length_change_rel", "max_deviation", "bending_energy_in", "bending_energy_out",
               "curvature_variation_in", "curvature_variation_out", "curvature_extrema_in",
               "curvature_extrema_out", "control_points", "fixed_point_error", "less_fair_reason"]


def _curve_row(i: int, c: dict, tol) -> str:
    cells = []
    for k in _CURVE_COLS:
        cls = ""
        if k == "max_deviation" and tol is not None and c[k] is not None:
            cls = "pass" if c[k] <= tol else "fail"
        if k in ("curvature_variation_out", "curvature_extrema_out") and c.get("less_fair"):
            cls = "warn"
        if k == "less_fair_reason" and c.get(k):
            cls = "warn"
        cells.append(_cell(c.get(k), cls, text=k in ("name", "kind", "less_fair_reason")))
    return f'<tr data-curve="{i}">' + "".join(cells) + "</tr>"


def _curves_section(report: dict) -> str:
    tol = report.get("run", {}).get("tolerance")
    rows = [_curve_row(i, c, tol) for i, c in enumerate(report["curves"])]
    note = ("<p>Amber: curvature variation or number of curvature extrema grew; "
            "<code>less_fair_reason</code> says why (\"forced in the plane\": no curve in "
            "the input's plane with the same ends, end directions and length is as fair "
            "as the input). Click a header to sort, a row to show the curve.</p>")
    return ('<section id="wf-curves"><h2>Curves</h2>\n' + note
            + _table(_CURVE_COLS, rows, sortable=True) + "</section>")


def _join_row(k: int, j: dict, g1_tol) -> str:
    angle_cls = ""
    if j["kind"] == "g1" and j["angle_out_deg"] is not None:
        angle_cls = "pass" if j["angle_out_deg"] <= g1_tol else "fail"
    sense_cls = "" if j["same_sense"] is None else ("pass" if j["same_sense"] else "fail")
    return (f'<tr data-join="{k}">' + _cell(" / ".join(j["curves"]), text=True) + _cell(j["kind"], text=True)
            + _cell(j["vertex"]) + _cell(j["angle_in_deg"]) + _cell(j["angle_out_deg"], angle_cls)
            + _cell(j["same_sense"], sense_cls) + _cell(j["position_error"])
            + _cell(j.get("g2_jump_in")) + _cell(j.get("g2_jump_out")) + "</tr>")


def _joins_section(report: dict) -> str:
    g1_tol = report.get("run", {}).get("g1_angle_tol_deg", G1_ANGLE_TOL_DEG)
    rows = [_join_row(k, j, g1_tol) for k, j in enumerate(report["joins"])]
    header = ["curves", "kind", "vertex", "angle_in_deg", "angle_out_deg", "same_sense",
              "position_error", "g2_jump_in", "g2_jump_out"]
    return ('<section id="wf-joins"><h2>Joins</h2>\n' + _table(header, rows, sortable=True)
            + "</section>")


def _plots_section(plot_paths) -> str:
    parts = []
    for p in plot_paths:
        data = base64.b64encode(Path(p).read_bytes()).decode("ascii")
        parts.append(f'<figure><img alt="{escape(Path(p).name)}" '
                     f'src="data:image/png;base64,{data}"><figcaption>{escape(Path(p).name)}'
                     f"</figcaption></figure>")
    return "<h2>Plots</h2>\n" + "\n".join(parts) if parts else ""


def _page(title: str, body: list[str]) -> str:
    return ("<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">"
            f"<title>{escape(title)}</title><style>{_CSS}</style></head><body>\n"
            + "\n".join(b for b in body if b) + "\n</body></html>\n")


def render_html(report: dict, plot_paths=(), scene=None) -> str:
    """The page as a string (see module doc); ``scene`` adds the 3-D view."""
    run = report.get("run", {})
    title = f"wireframe_fair report: {Path(str(run.get('input') or 'run')).name}"
    unit = report["summary"].get("unit")
    view = ""
    if scene is not None:
        from .viewer import view_section

        view = view_section(scene, report["curves"], "3-D view: before and after")
    body = [f"<h1>{escape(title)}</h1>",
            f"<p>Schema {escape(str(report.get('schema')))}; lengths in "
            f"{escape(str(unit or 'model units'))}, angles in degrees, times in seconds.</p>",
            _verdict_section(report), _summary_section(report), view, _joins_section(report),
            _curves_section(report), _plots_section(plot_paths), _run_section(run)]
    return _page(title, body)


def write_html(report: dict, plot_paths, path, scene=None) -> Path:
    """Write the self-contained page to ``path`` atomically (temp file + os.replace)."""
    return write_text_atomic(render_html(report, list(plot_paths), scene), path)


# --------------------------------------------------------------------------- inspect


def render_inspect_html(doc: dict, scene) -> str:
    """The page of ``inspect --html``: the input's curves and joins with their angles
    (``doc`` is the inspect command's JSON document) and the 3-D view of ``scene``."""
    from .viewer import view_section

    title = f"wireframe_fair inspect: {Path(str(doc.get('file') or 'input')).name}"
    g, u = doc["graph"], doc.get("unit") or ""
    facts = (f"<p>{len(doc['curves'])} curves, unit {escape(str(u))}, schema "
             f"{escape(str(doc.get('schema')))}; {g['joins']} joins at {g['vertices']} vertices "
             f"({g['smooth']} smooth, {g['corners']} corner), {g['free_ends']} free ends, merge "
             f"tolerance {escape(format_value(g['merge_tol']))} {escape(str(u))}.</p>")
    problems = "".join(f"<li>{escape(str(p))}</li>" for p in doc.get("problems") or [])
    names = [c["name"] or (f"#{c['entity_id']}" if c.get("entity_id") is not None else "")
             for c in doc["curves"]]
    jrows = [f'<tr data-join="{k}">' + _cell(" / ".join(names[c] for c in j["curves"]), text=True)
             + _cell(j["type"], text=True) + _cell(j["valence"]) + _cell(j["angle_deg"]) + "</tr>"
             for k, j in enumerate(doc["joins"])]
    ccols = ["index", "name", "kind", "length", "degree", "control_points", "rational", "part",
             "layer", "entity_id"]
    crows = [f'<tr data-curve="{c["index"]}">' + "".join(
        _cell(c.get(k), text=k in ("name", "kind", "part", "layer")) for k in ccols) + "</tr>"
        for c in doc["curves"]]
    body = [f"<h1>{escape(title)}</h1>", facts,
            f"<ul>{problems}</ul>" if problems else "",
            view_section(scene, None, "3-D view of the input, joins by their angle"),
            '<section id="wf-joins"><h2>Joins</h2>\n<p>Angles between the end tangents; below --angle a join is smooth '
            "(made G1 by fairing), above it a corner.</p>"
            + _table(["curves", "type", "valence", "angle_deg"], jrows, sortable=True) + "</section>",
            '<section id="wf-curves"><h2>Curves</h2>\n' + _table(ccols, crows, sortable=True)
            + "</section>"]
    return _page(title, body)


def write_inspect_html(doc: dict, scene, path) -> Path:
    """Write the inspect page to ``path`` atomically."""
    return write_text_atomic(render_inspect_html(doc, scene), path)
