"""Denoising time, two trees against OCCT in one run (interleaved A/B).

The cases of ``bench_denoise.py`` (the 28 of the tuning set and the 10 held-out ones),
built once by this tree. Every case is then timed, ``--rounds`` times, by OCCT's
variational smoothing in this process and by ``fair_file`` (through STEP, as the
benchmark runs it: ``summary.fair_seconds``) in one worker process per tree, the order
of the three rotated from case to case and round to round. Per case the minimum over the
rounds; per set the median over its cases, and the median of the per-case ratios base /
new. Also checks that both trees return the same number of poles for every case.

    python benchmarks/bench_denoise_ab.py --base /path/to/base/tree [--rounds 5]

Run single-threaded (``OMP_NUM_THREADS=1 OPENBLAS_NUM_THREADS=1``): the workers inherit
the environment. Times of one run only compare with each other.
"""

from __future__ import annotations

import argparse
import json
import os
import pickle
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from _peers import ROOT, loadavg, md_table, occt_variational

#: what a worker process runs: fair the cases it is told, report the fair seconds
WORKER = r"""
import json, pickle, sys, tempfile

if __name__ == "__main__":   # the STEP reader's process pool imports this file again
    root = sys.argv[1]
    sys.path[:0] = [root, root + "/benchmarks"]
    from _peers import fair_through_step
    from wireframe_fair.pipeline.options import FairOptions
    cases = pickle.load(open(sys.argv[2], "rb"))
    tmp = tempfile.mkdtemp(dir="/tmp")
    print("ready", flush=True)
    for line in sys.stdin:
        c = cases[int(line)]
        opts = FairOptions(length="free", tolerance=3 * c["sigma"])
        (out,), report, _ = fair_through_step([c["interp"]], tmp, opts)
        print(json.dumps({"seconds": report["summary"]["fair_seconds"], "poles": int(out.n_poles)}), flush=True)
"""


def cases():
    """The benchmark's cases: ``[{set, n, pts, sigma, interp}]`` (its seeds and curves)."""
    import bench_denoise as B
    from wireframe_fair.curves.bspline import BSplineCurve
    from wireframe_fair.curves.nurbs import NurbsData

    def interpolant(pts):   # the benchmark's input: the cubic through the noisy samples
        return NurbsData.from_bspline(BSplineCurve.interpolate(pts, degree=3))

    out = []
    tuning = B.step_curves(B.STEP_FILES) + B.analytic_curves()
    for _, _, n, _, pts, sigma in B.seeded_inputs(tuning, B.SIZES, B.NOISE):
        out.append(dict(set=f"N = {n}", pts=pts, sigma=sigma, interp=interpolant(pts)))
    held = B.holdout_curves(B.HOLDOUT_FILES, B.HOLDOUT_PER_FILE, B.HOLDOUT_SEED)
    for _, _, n, _, pts, sigma in B.seeded_inputs(held, (B.HOLDOUT_N,), (B.HOLDOUT_NOISE,)):
        out.append(dict(set=f"held-out, N = {n}", pts=pts, sigma=sigma, interp=interpolant(pts)))
    return out


class Worker:
    """One tree's worker process (its own ``wireframe_fair``)."""

    def __init__(self, root, case_file, script):
        env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
        self.p = subprocess.Popen([sys.executable, script, str(root), str(case_file)], stdin=subprocess.PIPE,
                                  stdout=subprocess.PIPE, text=True, env=env, cwd="/tmp")
        assert self.p.stdout.readline().strip() == "ready"

    def run(self, i) -> dict:
        self.p.stdin.write(f"{i}\n")
        self.p.stdin.flush()
        return json.loads(self.p.stdout.readline())

    def close(self):
        self.p.stdin.close()
        self.p.wait()


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--base", required=True, help="root of the base tree (a checkout or git archive)")
    ap.add_argument("--rounds", type=int, default=5)
    args = ap.parse_args(argv)
    todo = cases()
    load0 = loadavg()
    with tempfile.TemporaryDirectory(dir="/tmp") as tmp:
        case_file, script = Path(tmp) / "cases.pkl", Path(tmp) / "worker.py"
        case_file.write_bytes(pickle.dumps(todo))
        script.write_text(WORKER)
        workers = {"base": Worker(Path(args.base).resolve(), case_file, script), "new": Worker(ROOT, case_file, script)}
        occt_variational(todo[0]["pts"], todo[0]["sigma"], degmax=5)   # OCP loaded outside the timings
        poles = {k: [w.run(i)["poles"] for i in range(len(todo))] for k, w in workers.items()}  # warm-up
        times = {k: [[] for _ in todo] for k in ("occt", "base", "new")}
        for r in range(args.rounds):
            for i, c in enumerate(todo):
                order = ["occt", "base", "new"][(i + r) % 3:] + ["occt", "base", "new"][:(i + r) % 3]
                for k in order:
                    if k == "occt":
                        t0 = time.perf_counter()
                        occt_variational(c["pts"], c["sigma"], degmax=5)
                        times[k][i].append(time.perf_counter() - t0)
                    else:
                        times[k][i].append(workers[k].run(i)["seconds"])
        for w in workers.values():
            w.close()
    best = {k: np.array([min(v) for v in t]) for k, t in times.items()}
    rows = []
    for s in dict.fromkeys(c["set"] for c in todo):
        idx = [i for i, c in enumerate(todo) if c["set"] == s]
        o, b, n = (1e3 * float(np.median(best[k][idx])) for k in ("occt", "base", "new"))
        rows.append([s, len(idx), f"{o:.1f}", f"{b:.1f} ({b / o:.1f}x)", f"{n:.1f} ({n / o:.1f}x)",
                     f"{float(np.median(best['base'][idx] / best['new'][idx])):.2f}x"])
    print("\n".join(md_table(["set", "cases", "OCCT ms", "base ms (x OCCT)", "new ms (x OCCT)",
                              "speed-up (median of per-case ratios)"], rows)))
    same = sum(a == b for a, b in zip(poles["base"], poles["new"]))
    print(f"\n{args.rounds} rounds, minimum per case; poles equal in {same}/{len(todo)} cases; "
          f"1-minute load average at start / end: {load0[0]} / {loadavg()[0]}.")
    return 0


if __name__ == "__main__":
    sys.exit(main())
