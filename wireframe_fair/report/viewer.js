/* wireframe_fair report: the interactive 3-D view (plotly.js scatter3d, WebGL).
 * Data come from <script id="wf-data" type="application/json">; names are only ever
 * written with textContent. Tables with class "wf-sortable" sort on a header click;
 * rows with data-curve select that curve in the view and the other way round. */
(function () {
  "use strict";
  // the tables come after this script in the page: start once the document is parsed
  // (drawing while the tables are parsed makes the page ready later)
  if (document.readyState === "loading") document.addEventListener("DOMContentLoaded", main);
  else main();
  function main() {
  var T = window.wfTimings = {start: performance.now()};  // ms since navigation, for benchmarks
  var D = JSON.parse(document.getElementById("wf-data").textContent);
  var gd = document.getElementById("wf-view");
  var COLORS = {"less fair": "#e6550d", "denoised": "#17becf", "retouched": "#9467bd",
    "kept": "#2ca02c", "faired": "#1f77b4", "exact": "#444444", "input": "#1f77b4"};
  var JOIN_STYLE = {"made G1": ["#2ca02c", "circle"], "pinned to a kept curve": ["#9467bd", "diamond"],
    "corner": ["#d62728", "square"], "G1 in the input": ["#2ca02c", "circle"],
    "corner in the input": ["#d62728", "square"], "fixed point": ["#000000", "cross"]};
  var HIGHLIGHT = "#ff00ff";

  function bytes(b64) {
    var s = atob(b64), u = new Uint8Array(s.length);
    for (var i = 0; i < s.length; i++) u[i] = s.charCodeAt(i);
    return u.buffer;
  }
  function unpack(pair, dim) {  // -> array of Float32Array views, one per curve
    var counts = new Int32Array(bytes(pair[0])), vals = new Float32Array(bytes(pair[1]));
    var out = [], off = 0;
    for (var i = 0; i < counts.length; i++) {
      out.push(vals.subarray(off, off + counts[i] * dim));
      off += counts[i] * dim;
    }
    return out;
  }
  var states = D.hasAfter ? ["before", "after"] : ["before"];
  var G = {};
  states.forEach(function (s) {
    G[s] = {lines: unpack(D[s + "Lines"], 3), roots: unpack(D[s + "CombRoots"], 3),
      vecs: unpack(D[s + "CombVectors"], 3), prof: unpack(D[s + "Profiles"], 2)};
  });
  T.data = performance.now();

  function polylines(state, indices) {  // x, y, z with null breaks, owner per vertex
    var x = [], y = [], z = [], own = [];
    indices.forEach(function (i) {
      var p = G[state].lines[i];
      for (var j = 0; j < p.length; j += 3) { x.push(p[j]); y.push(p[j + 1]); z.push(p[j + 2]); own.push(i); }
      x.push(null); y.push(null); z.push(null); own.push(-1);
    });
    return {x: x, y: y, z: z, own: own};
  }
  function combs(state, factor) {  // teeth -k N, clipped at the cap (noisy inputs spike)
    var x = [], y = [], z = [], s = D.combScale * factor, cap = D.combCap * factor;
    G[state].roots.forEach(function (r, i) {
      var v = G[state].vecs[i], n = r.length / 3, tips = [];
      if (!n) return;
      for (var j = 0; j < n; j++) {
        var len = s * Math.hypot(v[3 * j], v[3 * j + 1], v[3 * j + 2]), c = len > cap ? s * cap / len : s;
        var t = [r[3 * j] - c * v[3 * j], r[3 * j + 1] - c * v[3 * j + 1], r[3 * j + 2] - c * v[3 * j + 2]];
        tips.push(t);
        x.push(r[3 * j], t[0], null); y.push(r[3 * j + 1], t[1], null); z.push(r[3 * j + 2], t[2], null);
      }
      tips.forEach(function (t) { x.push(t[0]); y.push(t[1]); z.push(t[2]); });
      x.push(null); y.push(null); z.push(null);
    });
    return {x: x, y: y, z: z};
  }

  var traces = [], owners = [], groups = {before: [], after: [], combsBefore: [], combsAfter: [], joins: []};
  function add(trace, group, own) {
    groups[group].push(traces.length); owners.push(own || null); traces.push(trace);
  }
  var all = D.curves.map(function (_, i) { return i; });
  var b = polylines("before", all);
  add({type: "scatter3d", mode: "lines", name: "before", x: b.x, y: b.y, z: b.z, connectgaps: false,
    line: {color: D.hasAfter ? "#aaaaaa" : "#1f77b4", width: D.hasAfter ? 2 : 3}, hoverinfo: "none"},
    "before", b.own);
  if (D.hasAfter) {
    var statuses = [];
    D.curves.forEach(function (c) { if (statuses.indexOf(c.status) < 0) statuses.push(c.status); });
    statuses.sort(function (a, b) { return Object.keys(COLORS).indexOf(a) - Object.keys(COLORS).indexOf(b); });
    statuses.forEach(function (st) {
      var idx = all.filter(function (i) { return D.curves[i].status === st; });
      var a = polylines("after", idx);
      add({type: "scatter3d", mode: "lines", name: "after: " + st, x: a.x, y: a.y, z: a.z,
        connectgaps: false, line: {color: COLORS[st] || "#1f77b4", width: 3}, hoverinfo: "none"}, "after", a.own);
    });
  }
  var combTrace = {};
  states.forEach(function (s) {
    var c = combs(s, 1), key = s === "before" ? "combsBefore" : "combsAfter";
    combTrace[s] = traces.length;
    add({type: "scatter3d", mode: "lines", name: "combs " + s, x: c.x, y: c.y, z: c.z, connectgaps: false,
      visible: s === "before" ? !D.hasAfter : true, hoverinfo: "skip",
      line: {color: s === "before" ? "#bbbbbb" : "#ff7f0e", width: 1}}, key);
  });
  var joinsByStatus = {};
  D.joins.forEach(function (j, k) { (joinsByStatus[j.status] = joinsByStatus[j.status] || []).push(k); });
  Object.keys(joinsByStatus).forEach(function (st) {
    var ks = joinsByStatus[st], sty = JOIN_STYLE[st] || ["#000", "circle"];
    add({type: "scatter3d", mode: "markers", name: "joins: " + st, hoverinfo: "none",
      x: ks.map(function (k) { return D.joins[k].p[0]; }), y: ks.map(function (k) { return D.joins[k].p[1]; }),
      z: ks.map(function (k) { return D.joins[k].p[2]; }),
      marker: {size: D.joins.length > 300 ? 2 : 3, color: sty[0], symbol: sty[1]}},
      "joins", ks.map(function (k) { return -2 - k; }));
  });
  var hl = traces.length, NONE = {x: [], y: [], z: [], own: []};  // restyled where no overlay
  traces.push({type: "scatter3d", mode: "lines", name: "selected", x: [], y: [], z: [], showlegend: false,
    hoverinfo: "none", line: {color: HIGHLIGHT, width: 7}});
  owners.push([]);

  var u = D.unit ? " [" + D.unit + "]" : "";
  var axis = function (t) { return {title: {text: t + u}, showspikes: false}; };
  var layout = {margin: {l: 0, r: 0, t: 0, b: 0}, showlegend: true, legend: {x: 0, y: 1},
    uirevision: "keep", scene: {aspectmode: "data", xaxis: axis("x"), yaxis: axis("y"), zaxis: axis("z")}};
  T.traces = performance.now();
  var ready = Plotly.newPlot(gd, traces, layout, {displaylogo: false, responsive: true});

  // ------------------------------------------------------------------ info and selection
  var info = document.getElementById("wf-info"), selected = -1;
  function fmt(v) { return v === null || v === undefined ? "n/a" : (Math.abs(v) >= 1e5 || (v !== 0 && Math.abs(v) < 1e-3) ? v.toExponential(3) : +v.toPrecision(6)); }
  function line(parent, label, value) {
    var p = document.createElement("div"); p.textContent = label + ": " + value; parent.appendChild(p);
  }
  function showCurve(i) {
    var c = D.curves[i];
    info.replaceChildren();
    var h = document.createElement("h3"); h.className = "wf-name"; h.textContent = c.name; info.appendChild(h);
    line(info, "curve", "#" + i + ", " + c.status);
    if (c.numbers) {
      Object.keys(c.numbers).forEach(function (k) { line(info, k, fmt(c.numbers[k])); });
      if (c.reason) line(info, "less_fair_reason", c.reason);
    }
  }
  function showJoin(k) {
    var j = D.joins[k];
    info.replaceChildren();
    var h = document.createElement("h3"); h.textContent = "join: " + j.status; info.appendChild(h);
    line(info, "curves", j.curves.map(function (i) { return i >= 0 ? D.curves[i].name : "?"; }).join(" / "));
    line(info, D.hasAfter ? "angle before [deg]" : "angle [deg]", fmt(j["in"]));
    if (D.hasAfter) line(info, "angle after [deg]", fmt(j.out));
  }
  function profile(i) {
    var t = [];
    states.forEach(function (s) {
      var p = G[s].prof[i], xs = [], ks = [];
      for (var j = 0; j < p.length; j += 2) { xs.push(p[j]); ks.push(p[j + 1]); }
      t.push({type: "scatter", mode: "lines", name: s, x: xs, y: ks, hoverinfo: "x+y",
        line: {color: s === "before" ? "#888888" : "#1f77b4", width: s === "before" ? 1.5 : 2}});
    });
    Plotly.react("wf-profile", t, {margin: {l: 55, r: 10, t: 30, b: 40}, height: 260,
      title: {text: "curvature along arc length", font: {size: 12}}, showlegend: true,
      legend: {orientation: "h", y: -0.35},
      xaxis: {title: {text: "s" + u}}, yaxis: {title: {text: "k" + (D.unit ? " [1/" + D.unit + "]" : "")}, rangemode: "tozero"}},
      {displaylogo: false, responsive: true});
  }
  // The selected curve is drawn on a 2-D canvas over the WebGL one, projected with the
  // scene's own camera each time it moves: restyling a trace makes plotly re-convert and
  // redraw every segment of the part. Plotly.restyle is the fallback where the scene's
  // camera is not exposed.
  var sel = NONE, overlay = null, overlayKey = "";
  function glScene() {
    var s = gd._fullLayout && gd._fullLayout.scene && gd._fullLayout.scene._scene;
    return s && s.glplot && s.glplot.cameraParams && s.dataScale && s.container ? s : null;
  }
  function highlight(p) {
    sel = p;
    if (glScene()) { T.highlightPath = "overlay"; overlayKey = ""; drawOverlay(); return; }
    owners[hl] = p.own;  // the restyled trace is drawn, so it is picked too
    Plotly.restyle(gd, {x: [p.x], y: [p.y], z: [p.z]}, [hl]);
    T.highlightPath = "restyle";
  }
  function drawOverlay() {
    var scene = glScene();
    if (!scene) return;
    var cp = scene.glplot.cameraParams, box = scene.container, w = box.clientWidth, h = box.clientHeight;
    var key = [w, h].concat(Array.from(cp.view), Array.from(cp.projection), Array.from(cp.model)).join();
    if (key === overlayKey) return;
    overlayKey = key;
    if (!overlay || overlay.parentNode !== box) {
      overlay = document.createElement("canvas");
      overlay.id = "wf-highlight";
      overlay.style.cssText = "position:absolute;left:0;top:0;pointer-events:none";
      box.appendChild(overlay);
    }
    var r = window.devicePixelRatio || 1;
    if (overlay.width !== Math.round(w * r) || overlay.height !== Math.round(h * r)) {
      overlay.width = Math.round(w * r); overlay.height = Math.round(h * r);
      overlay.style.width = w + "px"; overlay.style.height = h + "px";
    }
    var g = overlay.getContext("2d"), ds = scene.dataScale;
    g.setTransform(r, 0, 0, r, 0, 0);
    g.clearRect(0, 0, w, h);
    var m = mul(cp.projection, mul(cp.view, cp.model)), open = false;
    g.beginPath();
    for (var i = 0; i < sel.x.length; i++) {
      if (sel.x[i] === null) { open = false; continue; }
      var x = sel.x[i] * ds[0], y = sel.y[i] * ds[1], z = sel.z[i] * ds[2];
      var cw = m[3] * x + m[7] * y + m[11] * z + m[15];
      if (!(cw > 0)) { open = false; continue; }  // behind the eye
      var px = (1 + (m[0] * x + m[4] * y + m[8] * z + m[12]) / cw) * w / 2;
      var py = (1 - (m[1] * x + m[5] * y + m[9] * z + m[13]) / cw) * h / 2;
      if (open) g.lineTo(px, py); else g.moveTo(px, py);
      open = true;
    }
    g.lineWidth = 4; g.lineJoin = "round"; g.lineCap = "round"; g.strokeStyle = HIGHLIGHT;
    g.stroke();
  }
  function mul(a, b) {  // 4 x 4, column-major as WebGL takes them
    var c = new Float64Array(16);
    for (var i = 0; i < 4; i++) for (var j = 0; j < 4; j++) {
      var v = 0;
      for (var k = 0; k < 4; k++) v += a[k * 4 + i] * b[j * 4 + k];
      c[j * 4 + i] = v;
    }
    return c;
  }
  function rows(i) { return document.querySelectorAll('tr[data-curve="' + i + '"]'); }
  function select(i, fromTable) {
    document.querySelectorAll("tr.wf-sel").forEach(function (r) { r.classList.remove("wf-sel"); });
    selected = i;
    if (i < 0) {
      highlight(NONE);
      info.replaceChildren(); var none = document.createElement("p");
      none.textContent = "No curve selected."; info.appendChild(none);
      Plotly.purge("wf-profile");
      document.body.dataset.selected = "";
      return;
    }
    var t0 = performance.now();
    var p = polylines(D.hasAfter ? "after" : "before", [i]);
    highlight(p);
    T.highlight = performance.now() - t0;
    showCurve(i);
    profile(i);
    T.select = performance.now() - t0;
    rows(i).forEach(function (r, n) {
      r.classList.add("wf-sel");
      if (!fromTable && n === 0) r.scrollIntoView({block: "nearest"});
    });
    document.body.dataset.selected = String(i);
  }
  function picked(ev) {
    var pt = ev.points && ev.points[0];
    if (!pt) return null;
    var own = owners[pt.curveNumber];
    return own ? own[pt.pointNumber] : null;
  }
  function choose(o) {
    if (o <= -2) { var j = D.joins[-2 - o]; if (j.curves.length && j.curves[0] >= 0) select(j.curves[0]); showJoin(-2 - o); }
    else if (o !== selected) select(o);
  }
  ready.then(function () {
    // Plotly's 3-D click fires only if a WebGL frame renders while the button is down,
    // which a quick click on a slow machine misses; a click (press and release within a
    // few pixels) therefore selects what the hover shows, and plotly's click stays for touch.
    var hovered = null, down = null;
    gd.on("plotly_hover", function (ev) {
      var o = picked(ev);
      if (o === null || o === undefined || o === -1) return;
      hovered = o;
      if (o <= -2) showJoin(-2 - o); else showCurve(o);
    });
    gd.on("plotly_unhover", function () { hovered = null; if (selected >= 0) showCurve(selected); });
    gd.addEventListener("pointerdown", function (e) {
      down = e.target.tagName === "CANVAS" ? [e.clientX, e.clientY] : null;  // the view, not legend or modebar
    }, true);
    gd.addEventListener("pointerup", function (e) {
      var o = hovered, d = down; down = null;
      if (o === null || !d || Math.hypot(e.clientX - d[0], e.clientY - d[1]) >= 5) return;
      setTimeout(function () { choose(o); }, 0);
    }, true);
    gd.on("plotly_click", function (ev) {
      var o = picked(ev);
      if (o === null || o === undefined || o === -1) return;
      // restyling inside plotly's own click handler re-enters it: select afterwards
      setTimeout(function () { choose(o); }, 0);
    });
    (function follow() { drawOverlay(); requestAnimationFrame(follow); })();
    T.drawn = performance.now();
    document.body.dataset.viewReady = "1";
  });

  // ------------------------------------------------------------------ controls
  document.querySelectorAll("#wf-controls input[data-show]").forEach(function (box) {
    box.addEventListener("change", function () {
      Plotly.restyle(gd, {visible: box.checked}, groups[box.dataset.show]);
    });
  });
  var slider = document.getElementById("wf-comb-scale"), factorOut = document.getElementById("wf-comb-factor");
  slider.addEventListener("input", function () {
    var f = Math.pow(10, +slider.value);
    factorOut.textContent = +f.toPrecision(3);
    states.forEach(function (s) {
      var c = combs(s, f);
      Plotly.restyle(gd, {x: [c.x], y: [c.y], z: [c.z]}, [combTrace[s]]);
    });
  });
  document.getElementById("wf-clear").addEventListener("click", function () { select(-1); });
  document.addEventListener("keydown", function (e) { if (e.key === "Escape") select(-1); });

  // ------------------------------------------------------------------ tables
  document.querySelectorAll("tr[data-curve]").forEach(function (r) {
    r.addEventListener("click", function () { select(+r.dataset.curve, true); });
  });
  document.querySelectorAll("tr[data-join]").forEach(function (r) {
    r.addEventListener("click", function () {
      var k = +r.dataset.join, j = D.joins[k];
      if (j && j.curves.length && j.curves[0] >= 0) select(j.curves[0], true);
      if (j) showJoin(k);
    });
  });
  document.querySelectorAll("table.wf-sortable").forEach(function (table) {
    var head = table.querySelector("tr");
    Array.prototype.forEach.call(head.children, function (th, col) {
      th.addEventListener("click", function () {
        var asc = th.dataset.sort !== "asc";
        Array.prototype.forEach.call(head.children, function (h) { delete h.dataset.sort; });
        th.dataset.sort = asc ? "asc" : "desc";
        var body = Array.prototype.slice.call(table.querySelectorAll("tr")).slice(1);
        var key = function (r) {
          var td = r.children[col], v = td ? td.dataset.v : undefined;
          return v !== undefined && v !== "" ? +v : (td ? td.textContent : "");
        };
        body.sort(function (a, b) {
          var x = key(a), y = key(b), c;
          if (typeof x === "number" && typeof y === "number") c = x - y;
          else if (typeof x === "number") c = -1;
          else if (typeof y === "number") c = 1;
          else c = String(x).localeCompare(String(y));
          return asc ? c : -c;
        });
        var parent = body.length ? body[0].parentNode : table;
        body.forEach(function (r) { parent.appendChild(r); });
      });
    });
  });
  }
})();
