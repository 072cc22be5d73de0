"""The starting fits alone: ``fit_curve`` on every B-spline curve of a file, with the
run's fit tolerance (a fifth of the default tolerance), in this tree and optionally
another one, each in a fresh interpreter, interleaved, one BLAS thread; best CPU seconds
of ``--repeat`` rounds and whether both trees give the same pole counts.

    python benchmarks/bench_fits.py ../shared/real-step/gmsh/Zylkopf.stp [--base /path/to/other/tree] [--repeat 3]
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
from pathlib import Path

from _peers import ROOT

CHILD = r"""
import json, sys, time

if __name__ == "__main__":
    root, src = sys.argv[1], sys.argv[2]
    sys.path.insert(0, root)
    from threadpoolctl import threadpool_limits
    from wireframe_fair.errors import WireframeFairError
    from wireframe_fair.fitting.fit import fit_curve
    from wireframe_fair.pipeline.options import FairOptions
    from wireframe_fair.step import read_step

    wf = read_step(src)
    tol = 0.2 * FairOptions().tolerance_rel * wf.diagonal()
    curves = [c.geometry for c in wf.curves if c.kind == "bspline"]
    counts = []
    with threadpool_limits(limits=1, user_api="blas"):
        t0 = time.process_time()
        for g in curves:
            try:
                counts.append(fit_curve(g, tolerance=tol).n_control)
            except WireframeFairError:
                counts.append(None)
        cpu = time.process_time() - t0
    print(json.dumps({"cpu": cpu, "curves": len(curves), "counts": counts}))
"""


def run(tree: Path, src: str, tmp: str) -> dict:
    script = Path(tmp) / "child.py"
    script.write_text(CHILD, encoding="utf-8")
    out = subprocess.run([sys.executable, str(script), str(tree), src], capture_output=True,
                         text=True, cwd=tmp, check=True).stdout
    return json.loads([ln for ln in out.splitlines() if ln.startswith("{")][-1])


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("files", nargs="+")
    ap.add_argument("--base", help="another checkout to time next to this one")
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args(argv)
    trees = ([Path(args.base).resolve()] if args.base else []) + [ROOT]
    print("| file | curves | " + " | ".join(f"CPU s, {t.name}" for t in trees) + " | same counts |")
    print("|---|---:|" + "---:|" * len(trees) + "---|")
    with tempfile.TemporaryDirectory(dir="/tmp") as tmp:
        for f in args.files:
            src = str(Path(f).resolve())
            res = {t: [run(t, src, tmp) for _ in range(1)] for t in trees}
            for _ in range(args.repeat - 1):
                for t in trees:
                    res[t].append(run(t, src, tmp))
            best = [min(r["cpu"] for r in res[t]) for t in trees]
            same = len({tuple(res[t][0]["counts"]) for t in trees}) == 1
            print(f"| {f} | {res[ROOT][0]['curves']} | " + " | ".join(f"{b:.2f}" for b in best)
                  + f" | {'yes' if same else 'no'} |", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
