"""Where one file's fairing spends its time, phase by phase, for one or more trees in one
run: each tree fairs the file in a fresh interpreter (``fair(read_step(FILE), {})``, the
read outside), rounds interleaved, and the main process's CPU and wall seconds are
summed per phase (the run state's set-up, the flow stages, the finishing and within it
the final projection, the no-less-fair checks and the retouch; the constraint rows and
their assembly wherever they are built). With ``--workers 1`` every job runs in the
measured process, so the CPU column is the whole cost of a phase.

    python benchmarks/phase_times.py ../shared/real-step/analysissitus/repatch-hpdc.stp --tree /work/wt-base --tree . [--rounds 2] [--workers 1]
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
from pathlib import Path

CHILD = r"""
import json, os, sys, time

if __name__ == "__main__":  # (the STEP reader's forkserver re-imports this file)
    root, src, workers = sys.argv[1], sys.argv[2], sys.argv[3]
    sys.path.insert(0, root)
    import wireframe_fair
    assert wireframe_fair.__file__.startswith(os.path.abspath(root)), wireframe_fair.__file__
    from wireframe_fair.pipeline import fairing, finishing, stages
    from wireframe_fair.constraints import projection, rows
    from wireframe_fair.step import read_step
    try:
        from wireframe_fair.constraints.linear import Rows
    except ImportError:  # (older trees)
        from wireframe_fair.flows.network import Rows
    T = {}

    def timed(owner, name, key):
        fn = getattr(owner, name)

        def wrapper(*a, **k):
            c0, w0 = time.process_time(), time.perf_counter()
            try:
                return fn(*a, **k)
            finally:
                c, w = T.get(key, (0.0, 0.0))
                T[key] = (c + time.process_time() - c0, w + time.perf_counter() - w0)
        setattr(owner, name, wrapper)

    for owner, name, key in ((fairing, "RunState", "set-up"), (stages, "run", "stages"),
                             (finishing, "finish", "finish"), (projection, "project", "projection"),
                             (finishing, "no_less_fair", "no less fair"),
                             (finishing, "retouch_less_fair", "retouch"), (rows, "rows", "rows"),
                             (Rows, "matrix", "row matrices")):
        timed(owner, name, key)
    wf = read_step(src)
    c0, w0 = time.process_time(), time.perf_counter()
    res = fairing.fair(wf, {}, workers=None if workers == "default" else int(workers))
    T["fair"] = (time.process_time() - c0, time.perf_counter() - w0)
    print(json.dumps(dict(T=T, steps=res.run["stage_steps"])))
"""

PHASES = ("fair", "set-up", "stages", "finish", "projection", "no less fair", "retouch", "rows",
          "row matrices")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("file")
    ap.add_argument("--tree", action="append", help="a checkout (repeat; default: this one)")
    ap.add_argument("--rounds", type=int, default=2)
    ap.add_argument("--workers", default="1", help="'default' or a number (default 1)")
    args = ap.parse_args(argv)
    trees = [Path(t).resolve() for t in (args.tree or [Path(__file__).resolve().parents[1]])]
    tmp = tempfile.TemporaryDirectory()
    script = Path(tmp.name) / "phase_child.py"
    script.write_text(CHILD, encoding="utf-8")
    best = {}
    with tmp:
        for r in range(args.rounds):
            for tree in trees[r % len(trees):] + trees[: r % len(trees)]:  # order rotated
                proc = subprocess.run([sys.executable, str(script), str(tree), str(Path(args.file).resolve()), args.workers],
                                      capture_output=True, text=True, cwd=str(script.parent))
                line = [ln for ln in proc.stdout.splitlines() if ln.startswith("{")]
                if proc.returncode or not line:
                    print(f"{tree}: failed: {(proc.stderr.strip().splitlines() or ['?'])[-1]}")
                    return 1
                out = json.loads(line[-1])
                print(f"round {r + 1} {tree}: fair {out['T']['fair'][0]:.2f} s CPU, "
                      f"{out['T']['fair'][1]:.2f} s wall, steps {out['steps']}", flush=True)
                prev = best.get(tree)
                if prev is None or out["T"]["fair"][0] < prev["fair"][0]:
                    best[tree] = out["T"]
    print(f"\nthe round of least fair CPU per tree, CPU / wall seconds (workers {args.workers}):\n")
    print("| phase | " + " | ".join(t.name for t in trees) + " |")
    print("|---|" + "---:|" * len(trees))
    for ph in PHASES:
        cells = [("{:.2f} / {:.2f}".format(*best[t][ph]) if ph in best[t] else "--") for t in trees]
        print(f"| {ph} | " + " | ".join(cells) + " |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
