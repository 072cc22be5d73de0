"""The fairness metrics of one file's fairing run, recorded and replayed: base against
this checkout, interleaved in one process, every result compared bit for bit.

    python benchmarks/bench_metrics.py record ../shared/real-step/analysissitus/repatch-hpdc.stp calls.pkl
    python benchmarks/bench_metrics.py replay calls.pkl [--base 80837f7] [--rounds 5]

``record`` runs ``fair(read_step(FILE), {}, workers=1)`` and pickles every curve given to
``metrics._integrals`` (the adaptive quadrature of ``curve_metrics`` / ``integrals``)
and ``metrics.curvature_extrema`` with its arguments. ``replay`` loads the metrics module
of commit ``--base`` beside this checkout's and times both on the calls (CPU time of
this thread, alternating base and new per round), then asserts the results are equal
(``--compiled``: the new integrals by :mod:`wireframe_fair.quality.metrics_kernels` as
machine code).
"""

from __future__ import annotations

import argparse
import importlib.util
import pickle
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import _peers  # noqa: F401  (this checkout first on sys.path)

import numpy as np


def record(step_file, out_path) -> None:
    from wireframe_fair import fair
    from wireframe_fair.quality import metrics as M
    from wireframe_fair.step import read_step

    calls = []
    integ, extrema = M._integrals, M.curvature_extrema

    def rec_integrals(curve, n_gauss, subdivide, *a, **kw):
        calls.append(("integrals", curve, (n_gauss, subdivide) + a, kw))
        return integ(curve, n_gauss, subdivide, *a, **kw)

    def rec_extrema(curve, *a, **kw):
        calls.append(("extrema", curve, a, kw))
        return extrema(curve, *a, **kw)

    wf = read_step(step_file)
    M._integrals, M.curvature_extrema = rec_integrals, rec_extrema
    try:
        fair(wf, {}, workers=1)
    finally:
        M._integrals, M.curvature_extrema = integ, extrema
    with open(out_path, "wb") as f:
        pickle.dump(calls, f)
    kinds = {k: sum(1 for c in calls if c[0] == k) for k in ("integrals", "extrema")}
    print(f"{step_file}: {len(calls)} calls {kinds} -> {out_path}")


def base_module(rev: str):
    """The metrics module of commit ``rev``, importable beside this checkout's."""
    root = Path(_peers.ROOT)
    src = subprocess.run(["git", "show", f"{rev}:wireframe_fair/quality/metrics.py"], cwd=root,
                         capture_output=True, text=True, check=True).stdout
    path = Path(tempfile.mkdtemp()) / "metrics_base.py"
    path.write_text(src)
    spec = importlib.util.spec_from_file_location("wireframe_fair.quality.metrics_base", path)
    mod = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = mod
    spec.loader.exec_module(mod)
    return mod


def forget(calls) -> None:
    """Drop what the curves cached on themselves (NurbsData's end jet, sample box, ...):
    each round measures curves as new as the run's states are."""
    from functools import cached_property

    for _, curve, _, _ in calls:
        for name in [n for n in getattr(curve, "__dict__", ())
                     if isinstance(getattr(type(curve), n, None), cached_property)]:
            del curve.__dict__[name]


def run(mod, calls, compiled=False):
    forget(calls)
    out = []
    extra = {"compiled": True} if compiled else {}
    for kind, curve, a, kw in calls:
        out.append(mod._integrals(curve, *a, **kw, **extra) if kind == "integrals"
                   else mod.curvature_extrema(curve, *a, **kw, **extra))
    return out


def same(x, y) -> bool:
    if isinstance(x, tuple):
        return len(x) == len(y) and all(same(p, q) for p, q in zip(x, y))
    return np.array_equal(np.asarray(x), np.asarray(y), equal_nan=True)


def replay(path, rev, rounds, only=None, compiled=False) -> None:
    from wireframe_fair.quality import metrics as new

    with open(path, "rb") as f:
        calls = pickle.load(f)
    if only:
        calls = [c for c in calls if c[0] == only]
    base = base_module(rev)
    if compiled:
        run(new, calls[:200], compiled)  # (loads the machine code before the clock)
    times = {"base": [], "new": []}
    results = {}
    for r in range(rounds):
        for name, mod in (("base", base), ("new", new)) if r % 2 == 0 else (("new", new), ("base", base)):
            t0 = time.thread_time()
            results[name] = run(mod, calls, compiled and mod is new)
            times[name].append(time.thread_time() - t0)
    diff = [i for i, (x, y) in enumerate(zip(results["base"], results["new"])) if not same(x, y)]
    kinds = {k: sum(1 for c in calls if c[0] == k) for k in ("integrals", "extrema")}
    tb, tn = np.median(times["base"]), np.median(times["new"])
    print(f"{len(calls)} calls {kinds}; CPU median of {rounds}: base {rev} {tb:.3f} s, "
          f"new {tn:.3f} s ({tb / tn:.2f}x); results differing: {len(diff)}")
    for i in diff[:10]:
        print("  ", i, calls[i][0], results["base"][i], results["new"][i])
    if diff:
        sys.exit(1)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = ap.add_subparsers(dest="cmd", required=True)
    r = sub.add_parser("record")
    r.add_argument("file")
    r.add_argument("out")
    p = sub.add_parser("replay")
    p.add_argument("calls")
    p.add_argument("--base", default="80837f7")
    p.add_argument("--rounds", type=int, default=5)
    p.add_argument("--only", choices=("integrals", "extrema"))
    p.add_argument("--compiled", action="store_true", help="the new integrals as machine code")
    args = ap.parse_args(argv)
    if args.cmd == "record":
        record(args.file, args.out)
    else:
        replay(args.calls, args.base, args.rounds, args.only, args.compiled)
    return 0


if __name__ == "__main__":  # (the STEP reader's forkserver re-imports this file)
    sys.exit(main())
