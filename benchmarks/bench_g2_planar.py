"""G2 against OCCT's minimal variation: planar arc - free curve - arc chains.

Seeded cases (``--cases N``, seed 20261218) in the plane z = 0: a free curve from P1 to P2
(chord 100 mm) whose end tangents turn by 10 to 170 degrees in total (C- and S-shaped), an
exact circular arc (rational quadratic) ending at P1 with signed curvature k1 and one
starting at P2 with k2, ``|k| chord`` in [0.2, 5] and ``max(|k1|, |k2|) / min(...)`` up to 10.
The free INPUT curve is a cubic Bezier on P1, P2 whose end legs (chord / 3 +- 20 %) lie
along the arcs' tangents turned by 1-2 degrees, so both joins are smooth (below the 3-degree
``angle``) but neither G1 nor G2. Then, interleaved case by case in one run:

* ``wireframe_fair`` -- ``fair(wireframe, {"continuity": "g2", "tolerance": 10 % of the
  chord, "length": "keep"}, workers=1)`` (flow ``mv``; the arcs are kept, the free curve
  takes their tangents and curvature vectors at the joins);
* ``occt`` -- ``FairCurve_MinimalVariation`` (PhysicalRatio 0: jerk energy only, plus its
  tension term) with constraint order 2 at both ends, the arcs' angles and signed
  curvatures, NbIterations 1000, Tolerance 1e-6, imposed sliding. Its length is a soft
  penalty (tension ``H (|C'| - SlidingFactor x SlidingOfReference)^2``), so the sliding
  factor is searched (secant) until the length it reaches is the input's within 1e-9, for
  heights H = 0.03, 0.01, 0.003 x chord; the result kept is the one of least
  ``int (dk/ds)^2 ds`` among those with status Ok and the length matched (else the last).
  Its status is read from ``Dump`` (OCP's ``Compute`` does not hand back its code).

Per method: ``int (dk/ds)^2 ds`` (:func:`metrics.curvature_variation`), position error,
tangent angle error (degrees) and CATIA curvature jump against the arcs at both ends,
relative length error against the input, seconds per curve (ours: ``fair``; OCCT: the one
``Compute`` at the chosen height and factor, and the whole search). "Solved": ours G1 <=
1e-6 deg and jump <= 1e-6 at both joins; OCCT status Ok, angle <= 1e-3 deg, jump <= 1e-3,
length within 1e-4.

    python benchmarks/bench_g2_planar.py [--cases N] [--write] [--json FILE]
"""

from __future__ import annotations

import argparse
import io
import json
import sys
import time

import numpy as np

from _peers import ROOT, command_line, loadavg, md_table, update_section

from wireframe_fair.curves import distance as D
from wireframe_fair.curves import evaluation
from wireframe_fair.curves.nurbs import NurbsData
from wireframe_fair.model.wireframe import CurveRecord, Wireframe
from wireframe_fair.quality import metrics as M

HEADING = "## G2 against OCCT's minimal variation"
SEED, CHORD, TOL_REL = 20261218, 100.0, 0.10
HEIGHTS = (0.03, 0.01, 0.003)          # x chord
OCCT_ITER, OCCT_TOL, LENGTH_MATCH = 1000, 1e-6, 1e-9


# --------------------------------------------------------------------------- cases


def _rot(v, a):
    c, s = np.cos(a), np.sin(a)
    return np.array([c * v[0] - s * v[1], s * v[0] + c * v[1], 0.0])


def _arc(p, d, k, sweep, ending):
    """Exact arc of signed curvature ``k`` (left turn > 0) ending (``ending``) or starting at
    ``p`` with unit tangent ``d`` there."""
    h = np.tan(sweep / 2) / abs(k)
    if ending:
        mid = p - h * d
        poles = [mid - h * _rot(d, -np.sign(k) * sweep), mid, p]
    else:
        mid = p + h * d
        poles = [p, mid, mid + h * _rot(d, np.sign(k) * sweep)]
    return NurbsData(2, [0, 0, 0, 1, 1, 1], np.array(poles), [1.0, np.cos(sweep / 2), 1.0])


def _turning_deg(g, m=600):
    t = g(np.linspace(*g.domain, m), 1)
    t = t / np.linalg.norm(t, axis=1)[:, None]
    return float(np.degrees(np.sum(np.arccos(np.clip(np.einsum("ij,ij->i", t[1:], t[:-1]), -1, 1)))))


def _self_intersects(g, m=200):
    p = g(np.linspace(*g.domain, m))[:, :2]
    a, b = p[:-1], p[1:]
    d = b - a
    for i in range(len(a) - 2):
        q, e = a[i + 2:], d[i + 2:]
        den = d[i, 0] * e[:, 1] - d[i, 1] * e[:, 0]
        w = q - a[i]
        with np.errstate(divide="ignore", invalid="ignore"):
            s = (w[:, 0] * e[:, 1] - w[:, 1] * e[:, 0]) / den
            t = (w[:, 0] * d[i, 1] - w[:, 1] * d[i, 0]) / den
        if np.any((s > 0) & (s < 1) & (t > 0) & (t < 1)):
            return True
    return False


def make_case(rng):
    """One case (dict), redrawn until the free input curve turns <= 200 deg and does not
    cross itself."""
    while True:
        turn = np.radians(rng.uniform(10, 170)) * rng.choice([-1, 1])
        u = rng.uniform(0.1, 0.5)                    # S shapes: w outside [0, 1]
        w = rng.uniform(0.2, 0.8) if rng.random() < 0.75 else (1 + u if rng.random() < 0.5 else -u)
        alpha, beta = w * turn, -(1 - w) * turn      # end tangents from the chord (CCW); beta - alpha = -turn
        if max(abs(alpha), abs(beta)) > np.radians(120):
            continue
        k1c = np.exp(rng.uniform(np.log(0.2), np.log(5.0)))
        k2c = k1c / np.exp(rng.uniform(-np.log(10.0), np.log(10.0)))
        if not 0.2 <= k2c <= 5.0:
            continue
        bend = np.sign(beta - alpha)
        k1 = k1c / CHORD * bend * (1 if rng.random() < 0.7 else -1)
        k2 = k2c / CHORD * bend * (1 if rng.random() < 0.7 else -1)
        phi = rng.uniform(0, 2 * np.pi)
        P1 = np.array([rng.uniform(-50, 50), rng.uniform(-50, 50), 0.0])
        e = np.array([np.cos(phi), np.sin(phi), 0.0])
        P2 = P1 + CHORD * e
        d1, d2 = _rot(e, alpha), _rot(e, beta)
        off = np.radians(rng.uniform(1, 2, 2)) * rng.choice([-1, 1], 2)
        h = CHORD / 3 * rng.uniform(0.8, 1.2, 2)
        free = NurbsData(3, [0, 0, 0, 0, 1, 1, 1, 1],
                         np.array([P1, P1 + h[0] * _rot(d1, off[0]), P2 - h[1] * _rot(d2, off[1]), P2]), None)
        if _turning_deg(free) > 200 or _self_intersects(free):
            continue
        sweeps = [min(np.radians(120), max(np.radians(10), 0.5 * CHORD * abs(k))) for k in (k1, k2)]
        arcs = _arc(P1, d1, k1, sweeps[0], True), _arc(P2, d2, k2, sweeps[1], False)
        return {"turn_deg": float(np.degrees(abs(turn))), "alpha": float(alpha), "beta": float(beta),
                "k1": float(k1), "k2": float(k2), "ratio": float(max(k1c, k2c) / min(k1c, k2c)),
                "shape": "C" if alpha * beta <= 0 else "S", "P1": P1, "P2": P2,
                "free": free, "arcs": arcs, "length": M.length(free)}


def wireframe_of(case):
    geoms = (case["arcs"][0], case["free"], case["arcs"][1])
    return Wireframe(tuple(CurveRecord(f"c{i}", None, k, g) for i, (k, g) in
                           enumerate(zip(("circle", "bspline", "circle"), geoms))), unit="mm")


# --------------------------------------------------------------------------- measures


def _kvec(g, u):
    return evaluation.curvature_vectors(g, np.array([u]))[0]


def measure(curve, case) -> dict:
    """End conditions reached against the arcs, length error, ``int (dk/ds)^2 ds``."""
    a0, a2 = case["arcs"]
    (u0, u1), (s0, s1) = curve.domain, (a0.domain[1], a2.domain[0])
    ends = curve(np.array([u0, u1]))
    t = curve(np.array([u0, u1]), 1)
    ta, tb = a0(np.array([s0]), 1)[0], a2(np.array([s1]), 1)[0]
    return {"cv": M.curvature_variation(curve),
            "pos": float(max(np.linalg.norm(ends[0] - case["P1"]), np.linalg.norm(ends[1] - case["P2"]))),
            "ang": [M.tangent_angle_deg(ta, t[0]), M.tangent_angle_deg(t[1], tb)],
            "jump": [M.curvature_jumps(_kvec(a0, s0), _kvec(curve, u0))[0],
                     M.curvature_jumps(_kvec(curve, u1), _kvec(a2, s1))[0]],
            "length": M.length(curve) / case["length"] - 1.0, "poles": curve.n_poles, "degree": curve.degree,
            "dev": D.max_deviation(curve, case["free"])}


# --------------------------------------------------------------------------- ours


def run_ours(case) -> dict:
    from wireframe_fair import fair

    wf = wireframe_of(case)
    t0 = time.perf_counter()
    try:
        res = fair(wf, {"continuity": "g2", "tolerance": TOL_REL * CHORD, "length": "keep"}, workers=1)
    except Exception as exc:  # a failure is a result, reported verbatim
        return {"error": f"{type(exc).__name__}: {exc}", "seconds": time.perf_counter() - t0}
    sec = time.perf_counter() - t0
    out = measure(res.wireframe.curves[1].geometry, case)
    joins = [j for j in res.joins if len(j.ends) == 2]
    out.update(seconds=sec, message=str(res.run.get("message")),
               joins=[(j.kind, j.angle_out_deg, j.g2_jump_out) for j in joins])
    out["solved"] = (len(joins) == 2 and all(j.angle_out_deg <= 1e-6 and (j.g2_jump_out or 0) <= 1e-6 for j in joins)
                     and max(out["ang"]) <= 1e-6 and max(out["jump"]) <= 1e-6)
    return out


# --------------------------------------------------------------------------- OCCT


def _occt_curve(c) -> NurbsData:
    """A ``Geom2d_BSplineCurve`` as 3-D (z = 0) NurbsData."""
    n = c.NbPoles()
    poles = np.array([[c.Pole(i).X(), c.Pole(i).Y(), 0.0] for i in range(1, n + 1)])
    knots = np.repeat([c.Knot(i) for i in range(1, c.NbKnots() + 1)],
                      [c.Multiplicity(i) for i in range(1, c.NbKnots() + 1)])
    weights = np.array([c.Weight(i) for i in range(1, n + 1)]) if c.IsRational() else None
    return NurbsData(c.Degree(), knots, poles, weights, (c.FirstParameter(), c.LastParameter()))


def _occt_once(case, height, factor):
    """One ``Compute``: ``(curve, status from Dump, Compute's bool, seconds)``; sliding
    factor None: ``length / SlidingOfReference()``."""
    from OCP.FairCurve import FairCurve_MinimalVariation, FairCurve_OK
    from OCP.gp import gp_Pnt2d

    (x1, y1, _), (x2, y2, _) = case["P1"], case["P2"]
    mv = FairCurve_MinimalVariation(gp_Pnt2d(x1, y1), gp_Pnt2d(x2, y2), height * CHORD, 0.0, 0.0)
    mv.SetConstraintOrder1(2)
    mv.SetConstraintOrder2(2)
    mv.SetAngle1(case["alpha"])      # CCW from the chord to the start tangent
    mv.SetAngle2(-case["beta"])      # CW from the chord to the end tangent (OCCT's sign)
    mv.SetCurvature1(case["k1"])     # signed, > 0 turning left along P1 -> P2
    mv.SetCurvature2(case["k2"])
    mv.SetFreeSliding(False)
    if factor is None:
        factor = case["length"] / mv.SlidingOfReference()
    mv.SetSlidingFactor(factor)
    t0 = time.perf_counter()
    ok = mv.Compute(FairCurve_OK, OCCT_ITER, OCCT_TOL)
    sec = time.perf_counter() - t0
    buf = io.BytesIO()
    mv.Dump(buf)
    status = [ln for ln in buf.getvalue().decode().splitlines() if "AnalysisCode" in ln]
    status = status[-1].split(":", 1)[1].strip() if status else "no code in Dump"
    return _occt_curve(mv.Curve()), status, bool(ok), sec, factor


def _occt_height(case, height):
    """Secant search on the sliding factor until the length reached is the input's."""
    L, hist, total = case["length"], [], 0.0
    factor = None
    for _ in range(20):
        curve, status, ok, sec, factor = _occt_once(case, height, factor)
        total += sec
        length = M.length(curve)
        hist.append((factor, length))
        if abs(length / L - 1) <= LENGTH_MATCH or status != "Ok":
            break
        if len(hist) == 1:
            nxt = factor * L / length
        else:
            (f0, l0), (f1, l1) = hist[-2], hist[-1]
            nxt = f1 + (L - l1) * (f1 - f0) / (l1 - l0) if l1 != l0 else f1 * L / l1
        if not (np.isfinite(nxt) and 0.2 * factor < nxt < 5 * factor):
            break
        factor = nxt
    return {"curve": curve, "status": status, "ok": ok, "seconds": sec, "search_seconds": total,
            "computes": len(hist), "height": height, "factor": factor}


def run_occt(case) -> dict:
    tries = []
    for h in HEIGHTS:
        r = _occt_height(case, h)
        r.update(measure(r["curve"], case))
        r["matched"] = abs(r["length"]) <= 1e-4
        tries.append(r)
    good = [r for r in tries if r["status"] == "Ok" and r["matched"]]
    best = dict(min(good, key=lambda r: r["cv"]) if good else tries[-1])
    best["search_seconds"] = sum(r["search_seconds"] for r in tries)
    best["tries"] = [(r["height"], r["status"], r["length"], r["cv"]) for r in tries]
    best["solved"] = (best["status"] == "Ok" and max(best["ang"]) <= 1e-3 and max(best["jump"]) <= 1e-3
                      and abs(best["length"]) <= 1e-4)
    del best["curve"]
    return best


# --------------------------------------------------------------------------- report


def _e(v):
    return f"{v:.0e}" if v else "0"


def case_row(i, c, o, x):
    if "error" in o:
        ours = ["failed"] * 2
    else:
        ours = [f"{o['cv']:.4g}", f"{_e(max(o['ang']))} / {_e(max(o['jump']))} / {_e(abs(o['length']))}"]
    ratio = f"{o['cv'] / x['cv']:.4g}" if "error" not in o else "--"
    tr = f"{o['seconds'] / x['seconds']:.2f}" if "error" not in o else "--"
    return [i, f"{c['turn_deg']:.0f} {c['shape']}", f"{c['ratio']:.1f}",
            f"{c['k1'] * CHORD:+.2f} / {c['k2'] * CHORD:+.2f}", ours[0], f"{x['cv']:.4g}", ratio,
            ours[1], f"{_e(max(x['ang']))} / {_e(max(x['jump']))} / {_e(abs(x['length']))}",
            f"{x['status']} (H {x['height']:g})", f"{o['seconds'] * 1e3:.0f}",
            f"{x['seconds'] * 1e3:.1f} / {x['search_seconds'] * 1e3:.0f}", tr]


def report_lines(cases, rows, load0):
    both = [(o, x) for o, x in rows if "error" not in o and o["solved"] and x["solved"]]
    ratios = [o["cv"] / x["cv"] for o, x in both]
    ok_ours = sum("error" not in o and o["solved"] for o, _ in rows)
    short = [(i, x) for i, (_, x) in enumerate(rows) if not x["solved"]]
    times = [o["seconds"] / x["seconds"] for o, x in rows if "error" not in o]
    times_s = [o["seconds"] / x["search_seconds"] for o, x in rows if "error" not in o]
    n = len(rows)
    statuses = [t[1] for _, x in rows for t in x["tries"]]
    shapes = lambda who: ", ".join(sorted({f"degree {r['degree']} / {r['poles']} poles" for r in who if "poles" in r}))
    devs = [o["dev"] for o, _ in rows if "dev" in o]
    lines = [
        f"{n} seeded cases (seed {SEED}) of planar arc - free curve - arc chains, chord "
        f"{CHORD:g} mm: end tangents turning 10-170 deg (C and S shapes), |k| chord in "
        "[0.2, 5], curvature ratios up to 10; the free input curve is a cubic Bezier 1-2 deg "
        "off the arcs' tangents and not curvature continuous. Ours: `fair(..., {\"continuity\": "
        f"\"g2\", \"tolerance\": {TOL_REL * CHORD:g}, \"length\": \"keep\"}}, workers=1)` -- the "
        "tolerance (10 % of the chord) is deliberately generous so the tube does not stop the "
        "flow. OCCT: `FairCurve_MinimalVariation`, PhysicalRatio 0, constraint order 2 at "
        f"both ends, NbIterations {OCCT_ITER}, Tolerance {OCCT_TOL:g}, imposed sliding with the "
        f"factor searched (secant) to reach the input's length within {LENGTH_MATCH:g}, best "
        f"(least `int (dk/ds)^2 ds`) of heights {', '.join(f'{h:g}' for h in HEIGHTS)} x "
        "chord; status read from `Dump`.",
        "",
        f"- both solved: {len(both)} / {n} (ours G2 on {ok_ours} / {n}, OCCT on {n - len(short)} / {n});",
        f"- `int (dk/ds)^2 ds` ours / OCCT where both solved: median {np.median(ratios):.3f}, "
        f"range {min(ratios):.3g} - {max(ratios):.3g}; ours <= OCCT's on "
        f"{sum(r <= 1 for r in ratios)} / {len(both)};" if ratios else "- no case solved by both",
        f"- time per curve ours / OCCT (same run, interleaved): median {np.median(times):.2f} against "
        f"its one final `Compute`, {np.median(times_s):.2f} against its whole length search;"
        if times else "- no times",
        f"- curves: ours {shapes([o for o, _ in rows])}; OCCT {shapes([x for _, x in rows])};",
        f"- largest distance from the input curve: ours {max(devs):.2f} mm, OCCT "
        f"{max(x['dev'] for _, x in rows):.2f} mm (our tolerance {TOL_REL * CHORD:g} mm);" if devs else "",
        f"- OCCT statuses over all {len(statuses)} height searches: "
        + ", ".join(f"{s} {statuses.count(s)}" for s in sorted(set(statuses))) + ";",
    ]
    for i, (o, _) in enumerate(rows):
        if o.get("message", "steady state reached") != "steady state reached":
            lines.append(f"- our run message on case {i}: \"{o['message']}\"")
    for i, x in short:
        miss = [f"status {x['status']}"] if x["status"] != "Ok" else []
        miss += [f"angle {max(x['ang']):.2g} deg"] if max(x["ang"]) > 1e-3 else []
        miss += [f"curvature jump {max(x['jump']):.2g}"] if max(x["jump"]) > 1e-3 else []
        miss += [f"length {x['length']:+.2g}"] if abs(x["length"]) > 1e-4 else []
        lines.append(f"- OCCT stopped short on case {i}: {', '.join(miss)}; ours there: "
                     + ("G2" if rows[i][0].get("solved") else "not G2"))
    for i, (o, _) in enumerate(rows):
        if "error" in o or not o["solved"]:
            c = cases[i]
            lines.append(f"- ours failed on case {i} (turn {c['turn_deg']:.1f} deg, k1 {c['k1']:.4g}, "
                         f"k2 {c['k2']:.4g}): {o.get('error') or o.get('joins')}")
    lines += ["", f"1-minute load average at start / end: {load0[0]} / {loadavg()[0]}.", "",
              "Per case (errors: worst end; angle deg / CATIA curvature jump / relative length; "
              "OCCT ms: final Compute / whole search):", ""]
    head = ["case", "turn deg", "k ratio", "k1 / k2 x chord", "ours int k'^2", "OCCT int k'^2",
            "ours / OCCT", "ours errors", "OCCT errors", "OCCT status", "ours ms", "OCCT ms",
            "time ours / OCCT"]
    return lines + md_table(head, [case_row(i, c, o, x) for i, (c, (o, x)) in enumerate(zip(cases, rows))])


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cases", type=int, default=20)
    ap.add_argument("--write", action="store_true", help="update docs/benchmarks.md")
    ap.add_argument("--json", help="also write the per-case results to this file")
    args = ap.parse_args(argv)
    load0 = loadavg()
    rng = np.random.default_rng(SEED)
    cases = [make_case(rng) for _ in range(args.cases)]
    run_ours(cases[0]), run_occt(cases[0])  # warm-up: imports and first calls not timed
    rows = []
    for i, c in enumerate(cases):
        o, x = run_ours(c), run_occt(c)
        rows.append((o, x))
        print(f"{i:2d} turn {c['turn_deg']:5.1f} {c['shape']} ratio {c['ratio']:4.1f} ours "
              + (o["error"] if "error" in o else f"{o['cv']:.4g} G2 {o['solved']} {o['seconds']:.2f}s")
              + f" | occt {x['cv']:.4g} {x['status']} H {x['height']} {x['seconds'] * 1e3:.1f}ms", flush=True)
    lines = report_lines(cases, rows, load0)
    print("\n".join(lines))
    if args.json:
        keep = ("turn_deg", "alpha", "beta", "k1", "k2", "ratio", "shape", "length")
        with open(args.json, "w", encoding="utf-8") as fh:
            json.dump([{"case": {k: c[k] for k in keep}, "ours": o, "occt": x}
                       for c, (o, x) in zip(cases, rows)], fh, indent=1, default=str)
    if args.write:
        update_section(ROOT / "docs" / "benchmarks.md", HEADING, lines,
                       command_line("bench_g2_planar.py", argv))
    return 0


if __name__ == "__main__":
    sys.exit(main())
