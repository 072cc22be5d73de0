"""One self-contained HTML page of a fairing report, for designers.

:func:`write_html` renders a report (:mod:`wireframe_fair.report`) with the run
description, a summary table coloured pass/fail against the run's tolerances, one row
per curve and per join, and the plots embedded as base64 PNG (the page needs no other
file). Every text from the model (curve names, paths, messages) is HTML-escaped.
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

from .report import write_text_atomic

__all__ = ["write_html", "render_html", "format_value", "summary_checks", "G1_ANGLE_TOL_DEG"]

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
    return f"<td{attr}>{escape(format_value(v))}</td>"


def _table(header, rows) -> str:
    head = "".join(f"<th>{escape(h)}</th>" for h in header)
    return f"<table><tr>{head}</tr>\n" + "\n".join(rows) + "\n</table>"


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
    return "<h2>Run</h2>\n" + "<table>\n" + "\n".join(rows) + "\n</table>"


def _summary_section(report: dict) -> str:
    rows = []
    for k, v, b, st in summary_checks(report):
        cls = "" if st == "info" else st
        bound = "" if b is None else escape(format_value(b))
        rows.append(f'<tr><td class="t">{escape(k)}</td>{_cell(v, cls)}<td>{bound}</td>'
                    f'{_cell(st, cls, text=True)}</tr>')
    return "<h2>Summary</h2>\n" + _table(["metric", "value", "bound", "status"], rows)


_CURVE_COLS = ["name", "kind", "entity_id", "faired", "length_in", "length_out",
               "length_change_rel", "max_deviation", "bending_energy_in", "bending_energy_out",
               "curvature_variation_in", "curvature_variation_out", "curvature_extrema_in",
               "curvature_extrema_out", "control_points", "fixed_point_error", "less_fair_reason"]


def _curve_row(c: dict, tol) -> str:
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
    return "<tr>" + "".join(cells) + "</tr>"


def _curves_section(report: dict) -> str:
    tol = report.get("run", {}).get("tolerance")
    rows = [_curve_row(c, tol) for c in report["curves"]]
    note = ("<p>Amber: curvature variation or number of curvature extrema grew; "
            "<code>less_fair_reason</code> says why (\"forced in the plane\": no curve in "
            "the input's plane with the same ends, end directions and length is as fair "
            "as the input).</p>")
    return "<h2>Curves</h2>\n" + note + _table(_CURVE_COLS, rows)


def _join_row(j: dict, g1_tol) -> str:
    angle_cls = ""
    if j["kind"] == "g1" and j["angle_out_deg"] is not None:
        angle_cls = "pass" if j["angle_out_deg"] <= g1_tol else "fail"
    sense_cls = "" if j["same_sense"] is None else ("pass" if j["same_sense"] else "fail")
    return ("<tr>" + _cell(" / ".join(j["curves"]), text=True) + _cell(j["kind"], text=True)
            + _cell(j["vertex"]) + _cell(j["angle_in_deg"]) + _cell(j["angle_out_deg"], angle_cls)
            + _cell(j["same_sense"], sense_cls) + _cell(j["position_error"]) + "</tr>")


def _joins_section(report: dict) -> str:
    g1_tol = report.get("run", {}).get("g1_angle_tol_deg", G1_ANGLE_TOL_DEG)
    rows = [_join_row(j, g1_tol) for j in report["joins"]]
    header = ["curves", "kind", "vertex", "angle_in_deg", "angle_out_deg", "same_sense",
              "position_error"]
    return "<h2>Joins</h2>\n" + _table(header, rows)


def _plots_section(plot_paths) -> str:
    parts = []
    for p in plot_paths:
        data = base64.b64encode(Path(p).read_bytes()).decode("ascii")
        parts.append(f'<figure><img alt="{escape(Path(p).name)}" '
                     f'src="data:image/png;base64,{data}"><figcaption>{escape(Path(p).name)}'
                     f"</figcaption></figure>")
    return "<h2>Plots</h2>\n" + "\n".join(parts) if parts else ""


def render_html(report: dict, plot_paths=()) -> str:
    """The page as a string (see module doc)."""
    run = report.get("run", {})
    title = f"wireframe_fair report: {Path(str(run.get('input') or 'run')).name}"
    unit = report["summary"].get("unit")
    body = [f"<h1>{escape(title)}</h1>",
            f"<p>Schema {escape(str(report.get('schema')))}; lengths in "
            f"{escape(str(unit or 'model units'))}, angles in degrees, times in seconds.</p>",
            _run_section(run), _summary_section(report), _joins_section(report),
            _curves_section(report), _plots_section(plot_paths)]
    return ("<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">"
            f"<title>{escape(title)}</title><style>{_CSS}</style></head><body>\n"
            + "\n".join(body) + "\n</body></html>\n")


def write_html(report: dict, plot_paths, path) -> Path:
    """Write the self-contained page to ``path`` atomically (temp file + os.replace)."""
    return write_text_atomic(render_html(report, list(plot_paths)), path)
