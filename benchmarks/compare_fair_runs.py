"""Two checkouts' fairing of the same files, compared bit for bit.

    python benchmarks/compare_fair_runs.py dump FILE OUT.pkl      (under each checkout)
    python benchmarks/compare_fair_runs.py diff A.pkl B.pkl

``dump`` runs ``fair(read_step(FILE), {}, workers=1)`` and pickles every output curve's
degree, knots, poles, weights and domain, every curve outcome's flags, metrics and
deviations, and the run's steps and message; ``diff`` names every field that differs
(arrays compared exactly), or says the runs are identical.
"""

from __future__ import annotations

import dataclasses
import pickle
import sys
import time

import numpy as np


def dump(path, out) -> None:
    from wireframe_fair import fair
    from wireframe_fair.step import read_step

    wf = read_step(path)
    t0 = time.process_time()
    res = fair(wf, {}, workers=1)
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
    print(f"{path}: {len(curves)} curves, fair {cpu:.1f} s CPU -> {out}")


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


if __name__ == "__main__":  # (the STEP reader's forkserver re-imports this file)
    if sys.argv[1] == "dump":
        dump(sys.argv[2], sys.argv[3])
    else:
        sys.exit(diff(sys.argv[2], sys.argv[3]))
