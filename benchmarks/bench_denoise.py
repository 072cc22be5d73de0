"""Denoising: wireframe_fair against OCCT variational smoothing and scipy splprep.

Clean open curves: free-form B-spline edges of real parts (one per file, picked by
:func:`pick_curve` from category-1 files of ``../shared/real-step``) and two analytic ones
(a two-turn helix, a planar S-curve). Each is sampled at N = 200 and 2000 points uniform
in arc length and perturbed with seeded Gaussian noise of sigma = 0.5 % and 2 % of the
curve's bounding-box diagonal (per coordinate); the two end samples stay at the clean end
points. Then, interleaved per case in one run:

* ``wireframe_fair`` -- the interpolating cubic B-spline through the noisy samples is
  written to STEP (``write_step``) and faired by ``fair_file`` with
  ``FairOptions(length="free", tolerance=3 sigma)`` (the CLI's
  ``fair IN.step -o OUT.step --length free --tolerance 3sigma``); the output is read back;
* ``occt`` -- ``GeomAPI_PointsToBSpline`` variational smoothing, weights (0.4, 0.2, 0.4),
  Tol3D = sigma, DegMax 5, C2;
* ``splprep`` -- scipy ``splprep``, s = 3 N sigma^2;
* ``input`` -- the noisy interpolant itself (what fairing starts from), for scale.

Per result (:func:`_peers.curve_errors`): rms and max distance to the clean curve in units
of sigma, relative length error, extra curvature extrema, end point and end tangent errors,
seconds per curve. Medians over cases; the table goes to ``docs/benchmarks.md`` under
``## Denoising`` with ``--write``.

    python benchmarks/bench_denoise.py [--quick] [--peers-only] [--write]
    python benchmarks/bench_denoise.py --holdout [--write]   (edges of other parts, N = 400)
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time

import numpy as np

from _peers import (CORPUS, ROOT, FairingMissing, PeerFailed, command_line, curve_errors, fair_through_step,
                    loadavg, md_table, occt_variational, splprep_s, splprep_smooth,
                    update_section)

from wireframe_fair.curves.bspline import BSplineCurve
from wireframe_fair.curves.nurbs import NurbsData
from wireframe_fair.quality import metrics as M

HEADING = "## Denoising"
HOLDOUT_HEADING = "## Denoising on curves it was not tuned on"
#: other parts than STEP_FILES, for the held-out set (``--holdout``): N = 400, noise 0.5 %
HOLDOUT_FILES = ("occt/ec_soapbox-A.stp", "gmsh/U_Joint_2.stp", "analysissitus/40mm_capot.stp",
                 "occt/bug27693_cornetta-step.stp")
HOLDOUT_PER_FILE, HOLDOUT_SEED, HOLDOUT_N, HOLDOUT_NOISE = 4, 20261217, 400, 0.005
STEP_FILES = ("gmsh/wing_fuselage.step", "occt/ec_turbine-A.stp", "occt/trj3_s1-ct-203.stp",
              "gmsh/submarine.stp", "analysissitus/ANC101-ill.stp")
METHODS = ("wireframe_fair", "occt", "splprep", "input")
NOISE = (0.005, 0.02)
SIZES = (200, 2000)


# --------------------------------------------------------------------------- clean curves


def _turning_deg(g, m=400) -> float:
    t = g(np.linspace(*g.domain, m), 1)
    t = t / np.linalg.norm(t, axis=1)[:, None]
    return float(np.degrees(np.sum(np.arccos(np.clip(np.einsum("ij,ij->i", t[1:], t[:-1]), -1, 1)))))


def pick_curve(wireframe):
    """The free-form edge to use from a part: polynomial B-spline, degree >= 2, at least 5 %
    of the part's diagonal long, open and curved (chord / length in [0.2, 0.96]), turning
    60-300 degrees with 1-40 curvature extrema; the one turning most (by more than 1e-6
    degrees: ties, e.g. two 180-degree arcs of ANC101-ill.stp, go to the first in the file,
    not to the round-off of the turning angle). ``None`` if none.
    (``occt/trj4_s1-tu-214.stp`` has none: its curved edges are rational arcs.)"""
    best, score = None, -1.0
    for c, turn in eligible(wireframe):
        if turn > score + 1e-6:
            best, score = c, turn
    return best


def eligible(wireframe, min_length: float = 0.05):
    """``[(curve, turning degrees)]``: the edges :func:`pick_curve` chooses from (at least
    ``min_length`` x the part's diagonal long), in file order."""
    diag = wireframe.diagonal()
    out = []
    for c in wireframe.curves:
        g = c.geometry
        if c.kind != "bspline" or g.is_rational or g.degree < 2:
            continue
        L = M.length(g)
        a, b = g.end_points()
        if L < min_length * diag or not 0.2 <= np.linalg.norm(b - a) / L <= 0.96:
            continue
        turn = _turning_deg(g)
        if 60 <= turn <= 300 and 1 <= M.curvature_extrema(g) <= 40:
            out.append((c, turn))
    return out


def _parts(files):
    """``(file, Wireframe)`` of each of ``files`` that reads."""
    from wireframe_fair.errors import WireframeFairError
    from wireframe_fair.step import read_step

    for f in files:
        try:
            yield f, read_step(CORPUS / f, keep_going=True)
        except WireframeFairError as exc:
            print(f"skip {f}: {exc}", file=sys.stderr)


def holdout_curves(files, per_file: int, seed: int):
    """Curves the method was not tuned on: ``per_file`` edges drawn (seeded) from the
    eligible ones of each of ``files`` (at least 2 % of the diagonal long)."""
    rng, out = np.random.default_rng(seed), []
    for f, wf in _parts(files):
        pool = eligible(wf, min_length=0.02)
        for k in sorted(rng.choice(len(pool), size=min(per_file, len(pool)), replace=False)):
            c = pool[int(k)][0]
            out.append((f"{f.split('/')[-1]} {c.label}", c.geometry))
    return out


def step_curves(files):
    out = []
    for f, wf in _parts(files):
        c = pick_curve(wf)
        if c is not None:
            out.append((f"{f.split('/')[-1]} {c.label}", c.geometry))
    return out


def _smooth(points, degree=3) -> NurbsData:
    return NurbsData.from_bspline(BSplineCurve.interpolate(points, degree=degree))


def analytic_curves():
    """Quintic interpolants of 1500 points: curvature exact to ~1e-9 relative, so the
    helix has no curvature extrema and the S-curve only its true ones."""
    t = np.linspace(0.0, 1.0, 1500)
    helix = np.stack([np.cos(4 * np.pi * t), np.sin(4 * np.pi * t), 1.2 * t], axis=1)
    s = np.linspace(-1.0, 1.0, 1500)
    scurve = np.stack([s, 0.45 * np.sin(np.pi * s), np.zeros_like(s)], axis=1)
    return [("helix (2 turns)", _smooth(helix, 5)), ("planar S-curve", _smooth(scurve, 5))]


# --------------------------------------------------------------------------- cases


def noisy_samples(clean, n, frac, seed):
    """``(points (n, 3), sigma)``: samples uniform in arc length, Gaussian noise of sigma
    = ``frac`` x bounding-box diagonal on the interior samples, exact ends."""
    p = clean.sample(2000)
    sigma = frac * float(np.linalg.norm(p.max(0) - p.min(0)))
    pts = clean(M.arc_length_params(clean, n)[0])
    noise = np.random.default_rng(seed).normal(0.0, sigma, pts.shape)
    noise[[0, -1]] = 0.0
    return pts + noise, sigma


def _timed(fn):
    t0 = time.perf_counter()
    out = fn()
    return out, time.perf_counter() - t0


def run_ours(interp, clean, sigma, tmp) -> dict:
    """Fair the noisy interpolant through STEP; a failure is a result (its message kept)."""
    from wireframe_fair.errors import WireframeFairError
    from wireframe_fair.pipeline.options import FairOptions

    opts = FairOptions(length="free", tolerance=3 * sigma)
    t0 = time.perf_counter()
    try:
        (ours,), report, wall = fair_through_step([interp], tmp, opts)
    except WireframeFairError as exc:
        return {"error": f"{type(exc).__name__}: {exc}", "seconds": time.perf_counter() - t0}
    fair_s = report.get("summary", {}).get("fair_seconds")
    return {**curve_errors(ours, clean, sigma), "wall": wall, "poles": ours.n_poles,
            "seconds": fair_s if fair_s is not None else float("nan")}


def run_case(clean, pts, sigma, tmp, peers_only):
    res = {}
    interp, t_in = _timed(lambda: _smooth(pts))
    res["input"] = {**curve_errors(interp, clean, sigma), "seconds": t_in}
    try:
        occ, t_occ = _timed(lambda: occt_variational(pts, sigma, degmax=5))
        res["occt"] = {**curve_errors(occ, clean, sigma), "seconds": t_occ, "poles": occ.n_poles}
    except PeerFailed as exc:
        res["occt"] = {"error": f"PeerFailed: {exc}", "seconds": float("nan")}
    spl, t_spl = _timed(lambda: splprep_smooth(pts, splprep_s(len(pts), sigma)))
    res["splprep"] = {**curve_errors(spl, clean, sigma), "seconds": t_spl, "poles": spl.n_poles}
    if not peers_only:
        res["wireframe_fair"] = run_ours(interp, clean, sigma, tmp)
    return res


def _warm_up():
    """Import OCP and scipy.interpolate (and run each once) outside the timings."""
    pts = np.stack([np.linspace(0, 1, 50), np.sin(np.linspace(0, 3, 50)), np.zeros(50)], 1)
    occt_variational(pts, 1e-3)
    splprep_smooth(pts, 1e-4)


def seeded_inputs(curves, sizes, noise):
    """Every case of a set as the benchmark draws it, ``(label, clean, N, noise fraction,
    points, sigma)``, seeded by its place in the set (the same samples in every run)."""
    for ci, (label, clean) in enumerate(curves):
        for n in sizes:
            for fi, frac in enumerate(noise):
                pts, sigma = noisy_samples(clean, n, frac, seed=1000 * ci + 10 * fi + n)
                yield label, clean, n, frac, pts, sigma


def run(curves, sizes, noise, peers_only):
    _warm_up()
    cases = []
    with tempfile.TemporaryDirectory(dir="/tmp") as tmp:
        for label, clean, n, frac, pts, sigma in seeded_inputs(curves, sizes, noise):
            res = run_case(clean, pts, sigma, tmp, peers_only)
            cases.append({"curve": label, "n": n, "noise": frac, "sigma": sigma, "results": res})
            print(f"{label:40} N={n:5d} {100 * frac:.1f}% " + "  ".join(
                _brief(m, r) for m, r in res.items()), flush=True)
    return cases


# --------------------------------------------------------------------------- tables


def _brief(m, r):
    if "error" in r:
        return f"{m} FAILED ({r['error'][:80]})"
    return f"{m} rms {r['rms']:.2f} ext {r['extrema']:+d} {r['seconds'] * 1e3:.0f}ms"


def _ok(cases, method, n=None):
    return [c["results"][method] for c in cases if method in c["results"]
            and "error" not in c["results"][method] and (n is None or c["n"] == n)]


def _med(cases, method, key, n=None, fn=lambda v: v):
    vals = [fn(r[key]) for r in _ok(cases, method, n)]
    return float(np.median(vals)) if vals else float("nan")


def summary_lines(cases, sizes):
    methods = [m for m in METHODS if any(m in c["results"] for c in cases)]
    rows = []
    for m in methods:
        times = " / ".join(f"{_med(cases, m, 'seconds', n) * 1e3:.1f}" for n in sizes)
        ok = _ok(cases, m)
        total = sum(m in c["results"] for c in cases)
        worst_end = max((r["end"] for r in ok), default=float("nan"))
        rows.append([m, f"{len(ok)}/{total}", f"{_med(cases, m, 'rms'):.2f}", f"{_med(cases, m, 'max'):.2f}",
                     f"{100 * _med(cases, m, 'length', fn=abs):.2f}",
                     f"{_med(cases, m, 'extrema'):+.1f}",
                     f"{worst_end:.1e}",
                     f"{_med(cases, m, 'tangent'):.2f}", times])
    head = ["method", "ok", "rms / sigma", "max / sigma", "abs length error %", "extra extrema",
            "worst end error / sigma", "end tangent error deg",
            "ms per curve at N = " + " / ".join(str(n) for n in sizes)]
    return md_table(head, rows)


def case_lines(cases):
    methods = [m for m in METHODS if any(m in c["results"] for c in cases)]
    head = ["curve", "N", "noise"] + [f"{m} rms / max / extra ext" for m in methods]
    rows = [[c["curve"], c["n"], f"{100 * c['noise']:.1f}%"]
            + [_cell(c["results"].get(m)) for m in methods] for c in cases]
    return md_table(head, rows)


def _cell(r):
    if r is None:
        return "--"
    if "error" in r:
        return "failed: " + r["error"].split(":")[0]
    return f"{r['rms']:.2f} / {r['max']:.2f} / {r['extrema']:+d}"


def failure_lines(cases):
    out = [f"- {c['curve']}, N = {c['n']}, noise {100 * c['noise']:.1f}%: {r['error']}"
           for c in cases for m, r in c["results"].items() if "error" in r]
    return ["Failures:", "", *out] if out else []


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="two curves, N = 200, both noise levels")
    ap.add_argument("--peers-only", action="store_true", help="skip wireframe_fair")
    ap.add_argument("--write", action="store_true", help="update docs/benchmarks.md")
    ap.add_argument("--json", help="also write all case results to this file")
    ap.add_argument("--holdout", action="store_true",
                    help="the held-out set instead: seeded edges of other parts, N = 400, noise 0.5 %%")
    args = ap.parse_args(argv)
    load0 = loadavg()
    if args.holdout:
        curves, sizes, noise = holdout_curves(HOLDOUT_FILES, HOLDOUT_PER_FILE, HOLDOUT_SEED), (HOLDOUT_N,), (HOLDOUT_NOISE,)
        about = (f"{HOLDOUT_PER_FILE} drawn (seed {HOLDOUT_SEED}) from the free-form edges of each "
                 f"of {', '.join(HOLDOUT_FILES)} (none of them a file of the tuning set above), "
                 f"N = {HOLDOUT_N}, noise {100 * HOLDOUT_NOISE:.1f} % of each curve's diagonal, "
                 "tolerance 3 sigma")
    else:
        curves = step_curves(STEP_FILES[:1] if args.quick else STEP_FILES) + analytic_curves()
        if args.quick:
            curves = curves[:1] + curves[-1:]
        sizes, noise = ((200,) if args.quick else SIZES), NOISE
        about = "curves: " + "; ".join(f"{lab}" for lab, _ in curves)
    try:
        cases = run(curves, sizes, noise, args.peers_only)
    except FairingMissing as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    lines = ["Medians over cases (max end error: worst case):", "", *summary_lines(cases, sizes),
             "", f"{len(cases)} cases; {about}. 1-minute load average at start / end: "
             f"{load0[0]} / {loadavg()[0]}.", "",
             "Per case (rms / sigma, max / sigma, extra curvature extrema):", "", *case_lines(cases)]
    fails = failure_lines(cases)
    lines += ["", *fails] if fails else []
    print("\n".join(lines))
    if args.json:
        with open(args.json, "w", encoding="utf-8") as fh:
            json.dump(cases, fh, indent=1)
    if args.write:
        update_section(ROOT / "docs" / "benchmarks.md", HOLDOUT_HEADING if args.holdout else HEADING,
                       lines, command_line("bench_denoise.py", argv))
    return 0


if __name__ == "__main__":
    sys.exit(main())
