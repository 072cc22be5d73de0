"""Per-curve work in worker processes: one file faired with ``workers=1`` and with more,
each in a fresh interpreter, interleaved, with the wall seconds of ``fair`` (and of its
start and retouch phases' share) and a check that every pole of the results is the same.

    python benchmarks/bench_workers.py ../shared/real-step/analysissitus/repatch-hpdc.stp [--workers 1 2] [--repeat 2]
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

from _peers import ROOT, loadavg

CHILD = r"""
import json, pickle, sys, time

if __name__ == "__main__":
    root, src, workers, out = sys.argv[1], sys.argv[2], int(sys.argv[3]), sys.argv[4]
    sys.path.insert(0, root)
    from wireframe_fair.pipeline import finishing, run_state
    from wireframe_fair.pipeline.fairing import fair
    from wireframe_fair.step import read_step

    spent = {"start": 0.0, "retouch": 0.0}
    def timed(name, real):
        def wrapper(*a, **k):
            t0 = time.perf_counter()
            try:
                return real(*a, **k)
            finally:
                spent[name] += time.perf_counter() - t0
        return wrapper
    run_state.map_jobs = timed("start", run_state.map_jobs)
    finishing.map_jobs = timed("retouch", finishing.map_jobs)
    wf = read_step(src)
    t0, c0 = time.perf_counter(), time.process_time()
    res = fair(wf, {}, workers=workers)
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    with open(out, "wb") as fh:
        pickle.dump([c.geometry.poles for c in res.wireframe.curves], fh)
    print(json.dumps(dict(wall=wall, cpu_parent=cpu, **spent, retouched=res.run["retouched"])))
"""


def run_one(src: str, workers: int, tmp: str) -> tuple[dict, list]:
    import pickle

    script, out = Path(tmp) / "child.py", Path(tmp) / f"poles{workers}.pkl"
    script.write_text(CHILD, encoding="utf-8")
    proc = subprocess.run([sys.executable, str(script), str(ROOT), src, str(workers), str(out)],
                          capture_output=True, text=True, cwd=tmp, check=True)
    rec = json.loads([ln for ln in proc.stdout.splitlines() if ln.startswith("{")][-1])
    return rec, pickle.loads(out.read_bytes())


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("file")
    ap.add_argument("--workers", type=int, nargs="+", default=[1, 2])
    ap.add_argument("--repeat", type=int, default=2)
    args = ap.parse_args(argv)
    load0, rows, poles = loadavg(), {w: [] for w in args.workers}, {}
    with tempfile.TemporaryDirectory(dir="/tmp") as tmp:
        for _ in range(args.repeat):
            for w in args.workers:
                rec, p = run_one(str(Path(args.file).resolve()), w, tmp)
                rows[w].append(rec)
                poles.setdefault(w, p)
                print(f"workers {w}: {json.dumps(rec)}", flush=True)
    base = poles[args.workers[0]]
    same = {w: all(np.array_equal(a, b) for a, b in zip(base, p)) and len(base) == len(p)
            for w, p in poles.items()}
    print(f"\n{args.file}, 1-minute load {load0[0]} -> {loadavg()[0]}; best of {args.repeat}:")
    print("| workers | fair wall s | starts s | retouches s | same poles as workers=1 |")
    print("|---:|---:|---:|---:|---|")
    for w in args.workers:
        best = min(rows[w], key=lambda r: r["wall"])
        print(f"| {w} | {best['wall']:.2f} | {best['start']:.2f} | {best['retouch']:.2f} | "
              f"{'yes' if same[w] else 'NO'} |")
    return 0 if all(same.values()) else 1


if __name__ == "__main__":
    sys.exit(main())
