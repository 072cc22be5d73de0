"""Two checkouts' fairing of the same files, compared bit for bit.

    python benchmarks/compare_fair_runs.py dump FILE OUT.pkl      (under each checkout)
    python benchmarks/compare_fair_runs.py diff A.pkl B.pkl
    python benchmarks/compare_fair_runs.py corpus TREE_A TREE_B OUTDIR [FILE ...]

``dump`` runs ``fair(read_step(FILE), {}, workers=1)`` and pickles every output curve's
degree, knots, poles, weights and domain, every curve outcome's flags, metrics and
deviations, and the run's steps and message; ``diff`` names every field that differs
(arrays compared exactly), or says the runs are identical. ``corpus`` does both for
every file of ``../shared/real-step`` (its MANIFEST.csv, or the FILEs given, relative to
it): per file, each tree's ``dump`` in a fresh interpreter of its own code, the two at
once, then ``diff``; a file a tree refuses is dumped as its error, which must match too.
"""

from __future__ import annotations

import csv
import dataclasses
import os
import pickle
import subprocess
import sys
import time
from pathlib import Path

import numpy as np


def dump(path, out) -> None:
    import wireframe_fair
    from wireframe_fair import fair
    from wireframe_fair.errors import WireframeFairError
    from wireframe_fair.step import read_step

    try:
        wf = read_step(path)
        t0 = time.process_time()
        res = fair(wf, {}, workers=1)
    except WireframeFairError as exc:
        with open(out, "wb") as f:
            pickle.dump({"curves": [], "error": f"{type(exc).__name__}: {exc}"}, f)
        print(f"{path}: {type(exc).__name__} -> {out}")
        return
    cpu = time.process_time() - t0
    curves = []
    for c in res.wireframe.curves:
        g = c.geometry
        curves.append({f: getattr(g, f, None) for f in ("degree", "knots", "poles", "weights", "domain")})
    outcomes = []
    for o in res.curves:
        d = {}
        for f in dataclasses.fields(o):
            v = getattr(o, f.name)
            d[f.name] = dataclasses.asdict(v) if dataclasses.is_dataclass(v) and not hasattr(v, "poles") else (
                None if hasattr(v, "poles") else v)
        outcomes.append(d)
    run = {k: res.run.get(k) for k in ("stage_steps", "message", "steps")}
    with open(out, "wb") as f:
        pickle.dump({"curves": curves, "outcomes": outcomes, "run": run}, f)
    print(f"{path}: {len(curves)} curves, fair {cpu:.1f} s CPU by {Path(wireframe_fair.__file__).parent} -> {out}")


def _diff(a, b, where, out):
    if isinstance(a, dict):
        for k in sorted(set(a) | set(b), key=str):
            _diff(a.get(k), b.get(k), f"{where}.{k}", out)
    elif isinstance(a, (list, tuple)) and not isinstance(a, np.ndarray):
        if len(a) != len(b):
            out.append(f"{where}: length {len(a)} != {len(b)}")
        for i, (x, y) in enumerate(zip(a, b)):
            _diff(x, y, f"{where}[{i}]", out)
    elif isinstance(a, (np.ndarray, float, int)) or a is None:
        if (a is None) != (b is None) or (a is not None and not np.array_equal(
                np.asarray(a), np.asarray(b), equal_nan=True)):
            out.append(f"{where}: {a!r} != {b!r}"[:300])
    elif a != b:
        out.append(f"{where}: {a!r} != {b!r}"[:300])


def diff(pa, pb) -> int:
    with open(pa, "rb") as f:
        a = pickle.load(f)
    with open(pb, "rb") as f:
        b = pickle.load(f)
    out: list = []
    _diff(a, b, "", out)
    print(f"{pa} vs {pb}: {len(a['curves'])} curves, "
          + ("identical" if not out else f"{len(out)} differences"))
    for line in out[:20]:
        print("  ", line)
    return 1 if out else 0


def corpus(tree_a, tree_b, outdir, files=()) -> int:
    """``dump`` every corpus file under both trees (at once, fresh interpreters), then
    ``diff``: the number of files whose runs differ."""
    root = Path(os.environ.get("WIREFRAME_FAIR_SHARED", Path(__file__).resolve().parents[1].parent / "shared")) / "real-step"
    if not files:
        with open(root / "MANIFEST.csv", newline="") as f:
            files = [row["file"] for row in csv.DictReader(f)]
    out = Path(outdir)
    out.mkdir(parents=True, exist_ok=True)
    differ = 0
    for name in files:
        stem = name.replace("/", "_")
        jobs = []
        for tag, tree in (("a", tree_a), ("b", tree_b)):
            env = dict(os.environ, PYTHONPATH=str(Path(tree).resolve()), OMP_NUM_THREADS="1")
            with open(out / f"{stem}.{tag}.log", "w") as log:
                jobs.append(subprocess.Popen([sys.executable, __file__, "dump", str(root / name),
                                              str(out / f"{stem}.{tag}.pkl")],
                                             env=env, stdout=log, stderr=subprocess.STDOUT))
        if any([j.wait() for j in jobs]):
            print(f"{name}: a dump failed (logs in {out})")
            differ += 1
            continue
        differ += diff(out / f"{stem}.a.pkl", out / f"{stem}.b.pkl")
    print(f"{len(files) - differ} of {len(files)} files identical")
    return differ


if __name__ == "__main__":  # (the STEP reader's forkserver re-imports this file)
    if sys.argv[1] == "dump":
        dump(sys.argv[2], sys.argv[3])
    elif sys.argv[1] == "corpus":
        sys.exit(1 if corpus(sys.argv[2], sys.argv[3], sys.argv[4], sys.argv[5:]) else 0)
    else:
        sys.exit(diff(sys.argv[2], sys.argv[3]))
