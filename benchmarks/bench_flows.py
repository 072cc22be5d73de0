"""Flow engine: cost of one time step of the fourth-order flows 4.4 and 4.12 vs size.

Closed cubic curves with n = 16, 32, ..., 4096 control points interpolating a smooth
closed space curve ``r = 1 + 0.2 cos 3th, z = 0.15 sin 2th`` (non-constant curvature at
every size). Per size, interleaved in one run:

* ``euler`` -- one :func:`wireframe_fair.flows.stepping.euler_step` (assembly + sparse solve);
* ``step`` -- one accepted step of the default extrapolated scheme (the public
  :func:`~wireframe_fair.flows.stepping.steps` generator with a fixed ``dt``: one Euler step with
  ``tau``, two with ``tau / 2``, the error estimate, the Richardson combination and the
  speed-ratio check);
* ``splprep`` -- the yardstick: one scipy ``splprep`` smoothing of a 2000-point noisy
  closed curve (``sigma`` = 0.5 % of the diagonal, ``s = 3 N sigma^2``), timed next to
  every size so ratios share the machine's momentary load.

Round-robin over the sizes, medians of repeats and rounds; the log-log slope of time vs n is fitted over all sizes and over
n >= 256 (where fixed per-call overheads no longer dominate); target: slope <= 1.15. When a
slope misses the target, the largest size is profiled (cProfile) and the top functions
are printed (and written into the docs section).

    python benchmarks/bench_flows.py [--quick] [--write]
"""

from __future__ import annotations

import argparse
import cProfile
import io
import pstats
import sys

import numpy as np

from _peers import ROOT, command_line, loadavg, md_table, median_time, splprep_s, splprep_smooth, update_section

from wireframe_fair.curves.bspline import BSplineCurve
from wireframe_fair.flows import FLOWS
from wireframe_fair.flows.assembly import quad_data
from wireframe_fair.flows.stepping import solver, end_constraints, euler_step, steps, time_scale

HEADING = "## Flow engine"
FLOWS_TIMED = ("4.4", "4.12")
TARGET_SLOPE = 1.15


def test_curve(n: int) -> BSplineCurve:
    """Closed cubic interpolant with ``n`` control points of a smooth closed space curve."""
    th = 2 * np.pi * np.arange(n) / n
    r = 1.0 + 0.2 * np.cos(3 * th)
    pts = np.stack([r * np.cos(th), r * np.sin(th), 0.15 * np.sin(2 * th)], axis=1)
    return BSplineCurve.interpolate(pts, degree=3, closed=True)


def yardstick_points(seed: int = 0, n: int = 2000):
    th = 2 * np.pi * np.arange(n) / n
    r = 1.0 + 0.2 * np.cos(3 * th)
    pts = np.stack([r * np.cos(th), r * np.sin(th), 0.15 * np.sin(2 * th)], axis=1)
    sigma = 0.005 * float(np.linalg.norm(pts.max(0) - pts.min(0)))
    noisy = pts + np.random.default_rng(seed).normal(0.0, sigma, pts.shape)
    return noisy, splprep_s(n, sigma)


def _euler(fid, curve):
    flow = FLOWS[fid]
    ctx = flow.prepare(curve)
    cons = end_constraints(curve, flow.order)
    tau = 1e-6 * time_scale(curve, flow.order)
    euler_step(flow, curve, tau, cons, ctx)  # warm: basis cached in ctx, as in a run
    return lambda: euler_step(flow, curve, tau, cons, ctx)


def _full_step(fid, curve):
    flow = FLOWS[fid]
    gen = steps(curve, flow, dt=1e-6 * time_scale(curve, flow.order), scheme="extrapolated")
    next(gen)  # initial state; the first accepted step also builds the cached basis
    next(gen)
    return lambda: next(gen)


def measure(sizes, rounds, repeat):
    """Round-robin over sizes (``rounds`` times) so a load spike of the shared machine
    hits every size alike; per round the median of ``repeat`` calls, then the median over
    rounds."""
    noisy, s = yardstick_points()
    spl = lambda: splprep_smooth(noisy, s, closed=True)  # noqa: E731
    spl()
    fns = {}
    for n in sizes:
        curve = test_curve(n)
        fns[n] = {f"{kind} {fid}": (_euler if kind == "euler" else _full_step)(fid, curve)
                  for fid in FLOWS_TIMED for kind in ("euler", "step")}
    samples = {n: {} for n in sizes}
    for _ in range(rounds):
        for n in sizes:
            samples[n].setdefault("splprep", []).append(median_time(spl, repeat))
            for key, fn in fns[n].items():
                samples[n].setdefault(key, []).append(median_time(fn, repeat))
    rows = []
    for n in sizes:
        row = {"n": n, **{k: float(np.median(v)) for k, v in samples[n].items()}}
        rows.append(row)
        print(f"n={n:5d} " + " ".join(f"{k}={v * 1e3:.3f}ms" for k, v in row.items() if k != "n"),
              flush=True)
    return rows


def slopes(rows, key, n_min=0):
    n = np.array([r["n"] for r in rows if r["n"] >= n_min], float)
    t = np.array([r[key] for r in rows if r["n"] >= n_min], float)
    return float(np.polyfit(np.log(n), np.log(t), 1)[0]) if n.size >= 2 else float("nan")


def phases(sizes, fid, rounds, repeat):
    """Where one Euler step's time goes, by phase and size: ``quad_data`` (curve and basis
    at the Gauss points), the flow's ``system`` (assembly), the factorisation
    (``solver``: SuperLU on the free-free block) and the triangular solves."""
    flow = FLOWS[fid]
    fns = {}
    for n in sizes:
        c = test_curve(n)
        ctx, cons = flow.prepare(c), end_constraints(c, flow.order)
        q = quad_data(c)
        system = flow.system(q, c.control, 1e-6, ctx)
        solve = solver(system.lhs, cons, n)
        fns[n] = {"quad_data": lambda c=c, b=q.basis: quad_data(c, b),
                  "system": lambda q=q, c=c, ctx=ctx: flow.system(q, c.control, 1e-6, ctx),
                  "factorise": lambda s=system, cons=cons, n=n: solver(s.lhs, cons, n),
                  "solve": lambda s=system, solve=solve: solve(s.rhs)}
    samples = {n: {k: [] for k in fns[n]} for n in sizes}
    for _ in range(rounds):
        for n in sizes:
            for key, fn in fns[n].items():
                samples[n][key].append(median_time(fn, repeat))
    return [{"n": n, **{k: float(np.median(v)) for k, v in samples[n].items()}} for n in sizes]


def phase_lines(rows, fid) -> list[str]:
    keys = [k for k in rows[0] if k != "n"]
    table = [[r["n"], *[f"{r[k] * 1e3:.3f}" for k in keys]] for r in rows]
    table.append(["slope", *[f"{slopes(rows, k):.2f}" for k in keys]])
    return [f"One Euler step of flow {fid} by phase (ms; slope fitted over these sizes):", "",
            *md_table(["n", *keys], table)]


def _stats(pr, sort, top, *restrict):
    out = io.StringIO()
    pstats.Stats(pr, stream=out).sort_stats(sort).print_stats(*restrict, top)
    body = [ln.replace(str(ROOT) + "/", "") for ln in out.getvalue().splitlines() if ln.strip()]
    start = next(i for i, ln in enumerate(body) if ln.lstrip().startswith("ncalls"))
    return body[start:start + top + 1]


def profile(fid, n, kind, top=10) -> list[str]:
    curve = test_curve(n)
    fn = _euler(fid, curve) if kind == "euler" else _full_step(fid, curve)
    pr = cProfile.Profile()
    pr.enable()
    for _ in range(5):
        fn()
    pr.disable()
    return [f"cProfile of 5 x `{kind}` of flow {fid} at n = {n}, by own time:", "", "```",
            *_stats(pr, "tottime", top), "```", "", "and by cumulative time (package only):",
            "", "```", *_stats(pr, "cumulative", top, "wireframe_fair"), "```"]


def report(rows, load0, load1, quick):
    keys = [f"{kind} {fid}" for fid in FLOWS_TIMED for kind in ("euler", "step")]
    yard = [r["splprep"] for r in rows]
    table = []
    for r, y in zip(rows, yard):
        cells = [r["n"]] + [f"{r[k] * 1e3:.3f}" for k in keys] + [f"{y * 1e3:.2f}"]
        cells += [f"{r[k] / y:.2f}" for k in keys]
        table.append(cells)
    headers = (["n"] + [f"{k} ms" for k in keys] + ["splprep ms"]
               + [f"{k} / splprep" for k in keys])
    lines = md_table(headers, table)
    fit_all = {k: slopes(rows, k) for k in keys}
    fit_big = {k: slopes(rows, k, 256) for k in keys}
    lines += ["", "Log-log slope of time vs n (target <= 1.15, i.e. linear growth):", ""]
    lines += md_table(["fit", *keys], [["all sizes", *[f"{fit_all[k]:.2f}" for k in keys]],
                                       ["n >= 256", *[f"{fit_big[k]:.2f}" for k in keys]]])
    lines += ["", f"Yardstick: one scipy `splprep` smoothing of a 2000-point noisy closed curve "
                  f"(s = 3 N sigma^2), median {np.median(yard) * 1e3:.2f} ms, timed in every "
                  f"round next to every size (the ratios use the value timed at that size). 1-minute load average at start / end: {load0[0]} / "
                  f"{load1[0]} (2 cores shared with other test runs: compare ratios, not "
                  f"absolute times)."]
    if quick:
        lines += ["", "(quick run: fewer sizes and repeats)"]
    bad = [k for k in keys if fit_big[k] > TARGET_SLOPE]
    return lines, bad


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="sizes up to 1024, fewer repeats")
    ap.add_argument("--write", action="store_true", help="update docs/performance.md")
    ap.add_argument("--max-n", type=int, default=4096)
    args = ap.parse_args(argv)
    top = 1024 if args.quick else args.max_n
    sizes = [16 * 2 ** i for i in range(20) if 16 * 2 ** i <= top]
    load0 = loadavg()
    rows = measure(sizes, 3 if args.quick else 7, 3 if args.quick else 5)
    lines, bad = report(rows, load0, loadavg(), args.quick)
    big = [n for n in sizes if n >= 256]
    lines += [""] + phase_lines(phases(big, "4.12", 3 if args.quick else 5, 5), "4.12")
    if bad:
        lines += ["", f"Slope above {TARGET_SLOPE} for: {', '.join(bad)}. Where the time goes:", ""]
        for key in bad:
            kind, fid = key.split()
            lines += profile(fid, sizes[-1], kind) + [""]
    else:
        lines += ["", f"All slopes for n >= 256 are within {TARGET_SLOPE}: the cost of a step "
                      "grows linearly with the number of control points."]
    print("\n".join(lines))
    if args.write:
        update_section(ROOT / "docs" / "performance.md", HEADING, lines,
                       command_line("bench_flows.py", argv))
    return 0


if __name__ == "__main__":
    sys.exit(main())
