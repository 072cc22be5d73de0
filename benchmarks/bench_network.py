"""A noisy curve network: joint fairing (wireframe_fair) vs fairing curve by curve (peers).

The clean network: three chains of three space curves (pieces of one smooth wave each,
so the two joins of a chain are exactly G1) and a valence-4 crossing (two smooth curves
cut at their crossing point: four curves at one vertex, two G1 pairs), 13 curves. Every
curve is sampled at N points uniform in arc length with seeded Gaussian noise of sigma
(0.5 % or 2 % of the network's diagonal); the noise tapers to zero over the last 5 % of
length at each end, so the samples meet exactly at the joins. The input curves of
wireframe_fair are the interpolating cubics through the samples with their end tangents
turned onto the clean ones (:func:`g1_input`): noisy curves that meet G1 (the peers,
which take points, get the same samples).

* ``wireframe_fair``: the 13 interpolating cubics written to one STEP file and faired
  together by ``fair_file`` with ``FairOptions(length="free", tolerance=3 sigma)``;
* ``occt`` / ``splprep``: each curve smoothed on its own from the same samples
  (``_peers.occt_variational``, Tol3D = sigma, DegMax 5; ``splprep``, s = 3 N sigma^2)
  and reassembled in the same places.

Reported side by side: the G1 join angles (deviation from a straight continuation) and
position gaps at every join after smoothing, and per-curve rms distance (units of sigma)
and extra curvature extrema against the clean curves. ``--write`` puts the tables into
``docs/benchmarks.md`` under ``## Curve network``.

    python benchmarks/bench_network.py [--quick] [--peers-only] [--write]
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time

import numpy as np

from _peers import (ROOT, FairingMissing, PeerFailed, command_line, curve_errors, fair_through_step, loadavg,
                    md_table, occt_variational, splprep_s, splprep_smooth, update_section)

from wireframe_fair.curves.bspline import BSplineCurve
from wireframe_fair.curves.nurbs import NurbsData
from wireframe_fair.quality import metrics as M

HEADING = "## Curve network"
METHODS = ("wireframe_fair", "occt", "splprep", "input")


# --------------------------------------------------------------------------- network


def _piece(f, a, b, m=800) -> NurbsData:
    """Quintic interpolant of ``f`` on ``[a, b]`` (curvature exact to ~1e-9)."""
    s = np.linspace(a, b, m)
    return NurbsData.from_bspline(BSplineCurve.interpolate(f(s), degree=5))


def _chain(i):
    def f(s):
        return np.stack([s, 1.2 * i + 0.3 * np.sin(2 * np.pi * s / 3 + i),
                         0.25 * np.cos(np.pi * s / 1.5 + 0.5 * i)], axis=1)
    return f


def _cross_a(s):
    return np.stack([1.5 + s, -1.5 + 0.25 * s ** 2, 0.1 * s ** 3], axis=1)


def _cross_b(s):
    return np.stack([1.5 + 0.2 * s ** 2, -1.5 + s, 0.15 * np.sin(np.pi * s)], axis=1)


def clean_network():
    """``(names, curves, joins)``; a join is ``((curve, end), (curve, end))`` with end 0 =
    start, 1 = end, meant to be G1 (same sense through the vertex)."""
    names, curves, joins = [], [], []
    for i in range(3):
        f = _chain(i)
        for j in range(3):
            names.append(f"chain{i}_{j}")
            curves.append(_piece(f, float(j), float(j + 1)))
        base = 3 * i
        joins += [((base, 1), (base + 1, 0)), ((base + 1, 1), (base + 2, 0))]
    for tag, f in (("a", _cross_a), ("b", _cross_b)):
        k = len(curves)
        names += [f"cross_{tag}_in", f"cross_{tag}_out"]
        curves += [_piece(f, -1.0, 0.0), _piece(f, 0.0, 1.0)]
        joins.append(((k, 1), (k + 1, 0)))
    return names, curves, joins


def noisy_samples(clean, n, sigma, rng, taper=0.05):
    u, s = M.arc_length_params(clean, n)
    L = s[-1]
    w = np.clip(np.minimum(s, L - s) / (taper * L), 0.0, 1.0)
    return clean(u) + rng.normal(0.0, sigma, (n, 3)) * w[:, None]


# --------------------------------------------------------------------------- joins


def _outgoing(curve, end):
    """Unit tangent at an end pointing away from the vertex into the curve."""
    a, b = curve.domain
    d = curve(np.array([b if end else a]), 1)[0]
    d = d / np.linalg.norm(d)
    return -d if end else d


def _point(curve, end):
    a, b = curve.domain
    return curve(np.array([b if end else a]))[0]


def join_errors(curves, joins):
    """Per join: ``(angle deg, gap)``; angle 0 = G1 (the two outgoing tangents opposite)."""
    out = []
    for (ca, ea), (cb, eb) in joins:
        if curves[ca] is None or curves[cb] is None:
            out.append((float("nan"), float("nan")))
            continue
        ang = M.tangent_angle_deg(_outgoing(curves[ca], ea), -_outgoing(curves[cb], eb))
        gap = float(np.linalg.norm(_point(curves[ca], ea) - _point(curves[cb], eb)))
        out.append((ang, gap))
    return out


# --------------------------------------------------------------------------- run


def g1_input(p, clean) -> NurbsData:
    """The noisy interpolant with its second and second-last control points turned onto
    the clean end tangents (lengths kept): the noisy curves meet G1 at the joins."""
    c = BSplineCurve.interpolate(p, degree=3)
    P = np.array(c.control)
    t0, t1 = _outgoing(clean, 0), -_outgoing(clean, 1)
    P[1] = P[0] + t0 * np.linalg.norm(P[1] - P[0])
    P[-2] = P[-1] - t1 * np.linalg.norm(P[-1] - P[-2])
    return NurbsData.from_bspline(c.with_control(P))


def _or_none(fn, notes):
    try:
        return fn()
    except PeerFailed as exc:
        notes.append(f"occt failed on one curve: {exc}")
        return None


def run(n, frac, seed, peers_only):
    from wireframe_fair.errors import WireframeFairError
    from wireframe_fair.pipeline.options import FairOptions

    names, clean, joins = clean_network()
    pts = np.vstack([c.sample(400) for c in clean])
    sigma = frac * float(np.linalg.norm(pts.max(0) - pts.min(0)))
    rng = np.random.default_rng(seed)
    samples = [noisy_samples(c, n, sigma, rng) for c in clean]
    out, seconds, notes = {}, {}, []
    t0 = time.perf_counter()
    out["input"] = [g1_input(p, c) for p, c in zip(samples, clean)]
    seconds["input"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    out["occt"] = [_or_none(lambda p=p: occt_variational(p, sigma, degmax=5), notes) for p in samples]
    seconds["occt"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    out["splprep"] = [splprep_smooth(p, splprep_s(n, sigma)) for p in samples]
    seconds["splprep"] = time.perf_counter() - t0
    if not peers_only:
        opts = FairOptions(length="free", tolerance=3 * sigma)
        with tempfile.TemporaryDirectory(dir="/tmp") as tmp:
            t0 = time.perf_counter()
            try:
                faired, report, _ = fair_through_step(out["input"], tmp, opts, names)
                out["wireframe_fair"] = faired
                summ = report.get("summary", {})
                seconds["wireframe_fair"] = summ.get("fair_seconds") or float("nan")
                notes.append(f"wireframe_fair report: max_g1_angle_deg = "
                             f"{summ.get('max_g1_angle_deg')}, g1_joins = {summ.get('g1_joins')}, "
                             f"corner_joins = {summ.get('corner_joins')}, max_deviation = "
                             f"{summ.get('max_deviation')} (tolerance {3 * sigma:.4g})")
            except WireframeFairError as exc:
                notes.append(f"wireframe_fair failed after {time.perf_counter() - t0:.1f} s: "
                             f"{type(exc).__name__}: {exc}")
    stats = {m: {"joins": join_errors(cs, joins),
                 "curves": [curve_errors(c, cl, sigma) for c, cl in zip(cs, clean) if c is not None]}
             for m, cs in out.items()}
    return {"n": n, "noise": frac, "sigma": sigma, "names": names, "joins": joins,
            "stats": stats, "seconds": seconds, "notes": notes}


# --------------------------------------------------------------------------- tables


def _methods(res):
    return [m for m in METHODS if m in res["stats"]]


def join_lines(res):
    ms = _methods(res)
    rows = []
    for k, ((ca, _), (cb, _)) in enumerate(res["joins"]):
        label = f"{res['names'][ca]} / {res['names'][cb]}"
        rows.append([label] + [f"{res['stats'][m]['joins'][k][0]:.2e}" for m in ms]
                    + [f"{res['stats'][m]['joins'][k][1] / res['sigma']:.1e}" for m in ms])
    worst = ["**max**"] + [f"**{np.nanmax([a for a, _ in res['stats'][m]['joins']]):.2e}**" for m in ms] \
        + [f"**{np.nanmax([g for _, g in res['stats'][m]['joins']]) / res['sigma']:.1e}**" for m in ms]
    head = ["G1 join"] + [f"{m} angle deg" for m in ms] + [f"{m} gap / sigma" for m in ms]
    return md_table(head, rows + [worst])


def curve_lines(res):
    ms = _methods(res)
    rows = []
    for m in ms:
        cs = res["stats"][m]["curves"]
        rows.append([m, f"{np.median([c['rms'] for c in cs]):.2f}",
                     f"{max(c['rms'] for c in cs):.2f}",
                     f"{np.median([c['max'] for c in cs]):.2f}",
                     f"{np.median([c['extrema'] for c in cs]):+.1f}",
                     f"{sum(c['extrema'] for c in cs):+d}",
                     f"{100 * np.median([abs(c['length']) for c in cs]):.2f}",
                     f"{res['seconds'][m]:.2f}", f"{len(cs)}/{len(res['names'])}"])
    head = ["method", "median rms / sigma", "worst rms / sigma", "median max / sigma",
            "median extra extrema", "total extra extrema", "median abs length error %",
            "seconds (13 curves)", "curves returned"]
    return md_table(head, rows)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="0.5 % noise only")
    ap.add_argument("--peers-only", action="store_true", help="skip wireframe_fair")
    ap.add_argument("--write", action="store_true", help="update docs/benchmarks.md")
    ap.add_argument("-n", type=int, default=200, help="samples per curve (default 200)")
    args = ap.parse_args(argv)
    load0 = loadavg()
    lines = []
    try:
        fair_ok = args.peers_only or __import__("_peers").fair_file_function()
    except FairingMissing as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    del fair_ok
    for k, frac in enumerate((0.005,) if args.quick else (0.005, 0.02)):
        res = run(args.n, frac, seed=7 + k, peers_only=args.peers_only)
        lines += [f"### Noise {100 * frac:.1f} % of the diagonal (sigma = {res['sigma']:.4g}), "
                  f"N = {res['n']} samples per curve", "",
                  "Joins after smoothing (angle: deviation from G1 in degrees; gap: distance "
                  "of the two end points):", "", *join_lines(res), "",
                  "Curves against the clean network:", "", *curve_lines(res), ""]
        lines += [f"- {note}" for note in res["notes"]] + ([""] if res["notes"] else [])
        print("\n".join(lines[-40:]), flush=True)
    lines.append(f"1-minute load average at start / end: {load0[0]} / {loadavg()[0]}.")
    print("\n".join(lines))
    if args.write:
        update_section(ROOT / "docs" / "benchmarks.md", HEADING, lines,
                       command_line("bench_network.py", argv))
    return 0


if __name__ == "__main__":
    sys.exit(main())
