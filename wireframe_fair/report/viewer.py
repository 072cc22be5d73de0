"""The interactive 3-D view of a report page: plotly.js (offline) and the scene's data.

:func:`view_section` returns the HTML of the view (controls, plot, info box, curvature
plot) with plotly.js and ``viewer.js`` embedded, so the page opens without network.
Geometry travels as base64 float32 arrays relative to the scene centre (the page needs
display precision only; the glTF file keeps double precision); everything else in one
JSON document inside ``<script type="application/json">``.

Names from the file are untrusted: :func:`script_json` escapes ``<``, ``>``, ``&`` and
the JavaScript line separators, so no text can close the script element, and viewer.js
only ever puts names into the page with ``textContent``; plotly never sees a name (its
hover labels are off, the info box is ours). plotly is imported here only, lazily.
"""

from __future__ import annotations

import base64
import json
from importlib import resources

import numpy as np

__all__ = ["view_section", "script_json", "scene_data", "plotly_js", "VIEWER_JS"]

#: The file of the page's own script (package data).
VIEWER_JS = "viewer.js"
_ESCAPES = {"<": "\\u003c", ">": "\\u003e", "&": "\\u0026", "\u2028": "\\u2028",
            "\u2029": "\\u2029"}


def script_json(value) -> str:
    """JSON text safe inside a ``<script>`` element (no ``</script>``, no ``<!--``)."""
    text = json.dumps(value, ensure_ascii=False, allow_nan=False, separators=(",", ":"))
    for ch, esc in _ESCAPES.items():
        text = text.replace(ch, esc)
    return text


def plotly_js() -> str:
    """plotly.js (minified) as shipped by the plotly package, for embedding."""
    from plotly.offline import get_plotlyjs

    return get_plotlyjs()


def _b64(a, dtype) -> str:
    return base64.b64encode(np.ascontiguousarray(a, dtype=dtype).tobytes()).decode("ascii")


def _pack(arrays, centre=None):
    """``(counts base64 int32, values base64 float32)`` of a list of ``(n, d)`` arrays."""
    counts = np.array([len(a) for a in arrays], np.int32)
    nonempty = [np.asarray(a, float) for a in arrays if len(a)]
    flat = np.vstack(nonempty) if nonempty else np.zeros((0, 3))
    if centre is not None and flat.size:
        flat = flat - centre
    return _b64(counts, "<i4"), _b64(flat.ravel(), "<f4")


def _num(v):
    if v is None:
        return None
    v = float(v)
    return v if np.isfinite(v) else None


def scene_data(scene, entries=None) -> dict:
    """The JSON document of the view: ``entries`` are the report's curve entries (their
    numbers show in the info box), None for an input view."""
    pts = [v.before for v in scene.curves] + [v.after for v in scene.curves if v.after is not None]
    allp = np.vstack(pts) if pts else np.zeros((1, 3))
    centre = 0.5 * (allp.min(axis=0) + allp.max(axis=0))
    cols = ("length_in", "length_out", "length_change_rel", "max_deviation",
            "curvature_variation_in", "curvature_variation_out", "curvature_extrema_in",
            "curvature_extrema_out")
    curves = []
    for v in scene.curves:
        c = {"name": v.name, "status": v.status}
        if entries is not None:
            e = entries[v.index]
            c["numbers"] = {k: _num(e.get(k)) for k in cols}
            c["reason"] = e.get("less_fair_reason")
        curves.append(c)
    d = {"unit": scene.unit, "diagonal": scene.diagonal, "combScale": scene.comb_scale,
         "combCap": scene.comb_cap,
         "hasAfter": scene.has_after, "centre": [float(x) for x in centre], "curves": curves,
         "joins": [{"p": [float(x) for x in (j.position - centre)], "status": j.status,
                    "curves": [int(c) for c in j.curves], "in": _num(j.angle_in_deg),
                    "out": _num(j.angle_out_deg)} for j in scene.joins]}
    states = ("before", "after") if scene.has_after else ("before",)
    for state in states:
        views = scene.curves
        d[f"{state}Lines"] = _pack([getattr(v, state) for v in views], centre)
        combs = [getattr(v, f"comb_{state}") for v in views]
        d[f"{state}CombRoots"] = _pack([c[0] for c in combs], centre)
        d[f"{state}CombVectors"] = _pack([c[1] for c in combs])
        prof = [getattr(v, f"profile_{state}") for v in views]
        d[f"{state}Profiles"] = _pack([np.c_[s, k] for s, k in prof])
    return d


def view_section(scene, entries=None, title: str = "3-D view") -> str:
    """The view's HTML (heading, controls, plot, info, curvature plot, scripts)."""
    from html import escape

    js = resources.files(__package__).joinpath(VIEWER_JS).read_text(encoding="utf-8")
    after = scene.has_after
    boxes = [("before", "before", True), ("after", "after", after),
             ("combsBefore", "combs before", not after), ("combsAfter", "combs after", after),
             ("joins", "joins", True)]
    boxes = [b for b in boxes if after or b[0] in ("before", "combsBefore", "joins")]
    controls = "".join(
        f'<label><input type="checkbox" data-show="{k}"{" checked" if on else ""}> '
        f"{escape(label)}</label> " for k, label, on in boxes)
    return (f'<section id="wf-view-section"><h2>{escape(title)}</h2>\n'
            '<p class="hint">Drag to orbit, right-drag or shift-drag to pan, wheel to zoom. '
            'Hover a curve for its name and numbers; click it (or a table row) for its '
            'curvature along arc length; Esc clears the selection.</p>\n'
            f'<div id="wf-controls">{controls}<label>comb scale <input type="range" '
            'id="wf-comb-scale" min="-2" max="2" step="0.05" value="0"> '
            '<output id="wf-comb-factor">1</output>x</label> '
            '<button type="button" id="wf-clear">clear selection</button></div>\n'
            '<div id="wf-main"><div id="wf-view"></div><div id="wf-side">'
            '<div id="wf-info"><p>No curve selected.</p></div><div id="wf-profile"></div>'
            '</div></div>\n'
            f'<script type="application/json" id="wf-data">{script_json(scene_data(scene, entries))}'
            '</script>\n'
            f"<script>{plotly_js()}</script>\n<script>{js}</script></section>")
