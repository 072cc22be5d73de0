"""How fast a noisy curve's fairing could be at most: the run around the denoising, timed.

The denoising benchmark's target compares a whole ``fair()`` of one noisy curve with one
call of OCCT's variational smoothing. This measures, on the benchmark's own inputs (the
tuning set at one N, ``bench_denoise.seeded_inputs``), in one process, per case the
minimum of ``--repeat`` runs, then the median over the cases:

* ``whole``: ``fair(wf, FairOptions(length="free", tolerance=3 sigma), workers=1)``;
* ``estimate only``: the same run with the noisy start cut to the P-spline estimate
  (``denoise.smooth_estimate``: no reduction, no refinement; a worse curve, so a floor);
* ``run only``: the same run with the noisy start handed the result ``whole`` started
  from (no denoising work at all: the noise test, the tube polyline, the graph, the
  finishing and the report's lengths);
* ``occt``: ``GeomAPI_PointsToBSpline`` on the samples (the benchmark's settings);

and, in fresh interpreters, what compiled kernels would add to a one-curve run: numba's
import and its first cached kernel (``--cold`` runs).

    python benchmarks/bench_denoise_floor.py [--n 200] [--repeat 7] [--cold 5]
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import time

import numpy as np

import bench_denoise as B
from _peers import ROOT, loadavg, occt_variational

from wireframe_fair import fair
from wireframe_fair.curves.bspline import BSplineCurve
from wireframe_fair.curves.nurbs import NurbsData
from wireframe_fair.model.wireframe import CurveRecord, Wireframe
from wireframe_fair.pipeline import starting
from wireframe_fair.pipeline.options import FairOptions

COLD = ("import numpy as np; from wireframe_fair import jit; "
        "from wireframe_fair.quality import metrics_kernels as K; "
        "import time; t0 = time.perf_counter(); import numba; t1 = time.perf_counter(); "
        "jit.compiled(K).zigzag(np.zeros(8), 0.1); t2 = time.perf_counter(); "
        "print(t1 - t0, t2 - t1)")


def _wireframe(interp):
    return Wireframe([CurveRecord("c", 1, "bspline", interp, None, None, None)])


def _min_time(fn, repeat):
    best = np.inf
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def case_times(pts, sigma, repeat):
    """``{scenario: seconds}`` of one case (minimum of ``repeat`` runs each)."""
    interp = NurbsData.from_bspline(BSplineCurve.interpolate(pts, degree=3))
    opts = FairOptions(length="free", tolerance=3 * sigma)
    real = starting.start_denoised
    kept = {}

    def record(*a, **k):
        kept["start"] = out = real(*a, **k)
        return out

    def estimate_only(rec, options, tol, fix_points, ref):
        est = starting.denoise.smooth_estimate(rec.geometry)
        return est.curve(), [], max(est.sigma, 1e-300)

    run = lambda: fair(_wireframe(interp), opts, workers=1)   # noqa: E731
    out = {}
    try:
        starting.start_denoised = record
        run()
        starting.start_denoised = real
        out["whole"] = _min_time(run, repeat)
        starting.start_denoised = estimate_only
        out["estimate only"] = _min_time(run, repeat)
        starting.start_denoised = lambda *a, **k: kept["start"]
        out["run only"] = _min_time(run, repeat)
    finally:
        starting.start_denoised = real
    out["occt"] = _min_time(lambda: occt_variational(pts, sigma, degmax=5), repeat)
    return out


def cold_start(runs):
    """Medians over ``runs`` fresh interpreters: numba's import, then its first cached kernel."""
    got = []
    for _ in range(runs):
        r = subprocess.run([sys.executable, "-c", COLD], capture_output=True, text=True, check=True,
                           cwd=ROOT, env={"PYTHONPATH": str(ROOT), "PATH": "/usr/bin:/bin"})
        got.append([float(v) for v in r.stdout.split()])
    return np.median(np.array(got), axis=0)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=200, help="samples per curve (a size of the benchmark)")
    ap.add_argument("--repeat", type=int, default=7)
    ap.add_argument("--cold", type=int, default=5, help="fresh interpreters for numba's cold start")
    a = ap.parse_args(argv)
    B._warm_up()
    curves = B.step_curves(B.STEP_FILES) + B.analytic_curves()
    rows = []
    print(f"load {loadavg()}", flush=True)
    for label, _, n, frac, pts, sigma in B.seeded_inputs(curves, (a.n,), B.NOISE):
        fair(_wireframe(NurbsData.from_bspline(BSplineCurve.interpolate(pts, degree=3))),
             FairOptions(length="free", tolerance=3 * sigma), workers=1)   # warm this size
        t = case_times(pts, sigma, a.repeat)
        rows.append(t)
        print(f"{label:40} N={n} {100 * frac:.1f}%  " + "  ".join(
            f"{k} {1e3 * v:.2f} ms" for k, v in t.items()), flush=True)
    occt = np.median([r["occt"] for r in rows])
    print(f"\n{len(rows)} cases at N = {a.n}, median of per-case minima (load {loadavg()}):")
    for k in ("whole", "estimate only", "run only", "occt"):
        v = np.median([r[k] for r in rows])
        ratio = np.median([r[k] / r["occt"] for r in rows])
        print(f"  {k:14} {1e3 * v:7.2f} ms   {ratio:5.2f}x OCCT (median of per-case ratios)")
    print(f"  3x OCCT        {3e3 * occt:7.2f} ms")
    if a.cold:
        imp, first = cold_start(a.cold)
        print(f"numba cold start (median of {a.cold} fresh interpreters): import {1e3 * imp:.0f} ms, "
              f"first cached kernel {1e3 * first:.0f} ms = {(imp + first) / occt:.0f}x OCCT's curve")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
