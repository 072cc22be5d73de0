"""The retouch of less-fair curves, replayed: record the calls one file's fairing makes
to :func:`~wireframe_fair.pipeline.retouch.retouch` and ``retouch_forced`` (in one
process: ``workers=1``), then replay them with this tree's retouch (or another tree's)
and report CPU seconds, results and their fairness.

    python benchmarks/bench_retouch.py record ../shared/real-step/analysissitus/repatch-hpdc.stp /tmp/calls.pkl
    python benchmarks/bench_retouch.py replay /tmp/calls.pkl [--tree /path/to/other/checkout] [--json out.json]
    python benchmarks/bench_retouch.py compare a.json b.json

A replay prints, per run, the CPU seconds of all calls, how many returned a curve and how
many of those are less fair than their input; ``compare`` lines two replays up call by
call (``int (dk/ds)^2 ds`` of each result, relative to its input's).
"""

from __future__ import annotations

import argparse
import json
import pickle
import sys
import time

#: the retouch functions recorded and replayed
KINDS = ("retouch", "retouch_forced")


def record(step_file: str, out: str) -> int:
    import _peers  # noqa: F401  (this checkout first on sys.path)
    from wireframe_fair import fair
    from wireframe_fair.pipeline import retouch
    from wireframe_fair.step import read_step

    calls, originals = [], {name: getattr(retouch, name) for name in KINDS}

    def recorder(name):
        def recording(curve, ends, dirs, distance, tol, *args, **kw):
            ref = distance.__defaults__[0]  # finishing passes ``lambda c, u, ref=...``
            calls.append((name, curve, ends, dirs, ref, tol, args, kw))
            return originals[name](curve, ends, dirs, distance, tol, *args, **kw)
        return recording

    for name in KINDS:
        setattr(retouch, name, recorder(name))
    try:
        fair(read_step(step_file), {}, workers=1)
    finally:
        for name, f in originals.items():
            setattr(retouch, name, f)
    with open(out, "wb") as f:
        pickle.dump(calls, f)
    print(f"{step_file}: {len(calls)} retouch calls recorded in {out}")
    return 0


def replay(calls_file: str, tree: str | None, out: str | None) -> int:
    if tree:
        sys.path.insert(0, tree)
    else:
        import _peers  # noqa: F401
    from threadpoolctl import threadpool_limits

    from wireframe_fair.pipeline import retouch
    from wireframe_fair.quality import metrics as M
    from wireframe_fair.quality.tube import distances

    with open(calls_file, "rb") as f:
        calls = pickle.load(f)
    rows, cpu = [], 0.0
    # one BLAS thread, as in a run (``fairing.BLAS_THREADS``): unlimited threads on these
    # tiny systems doubled the replay's time on 2 cores
    with threadpool_limits(limits=1, user_api="blas"):
        for call in calls:
            rows.append(_replay_one(retouch, M, distances, *call))
            cpu += rows[-1]["cpu"]
    got = [r for r in rows if r["F"] is not None]
    print(f"{retouch.__file__}: {len(calls)} calls, {cpu:.2f} s CPU, {len(got)} retouched, "
          f"{sum(r['less_fair'] for r in got)} of them less fair than their input")
    for name in KINDS:
        mine = [r for r in rows if r["kind"] == name]
        print(f"  {name}: {len(mine)} calls, {sum(r['cpu'] for r in mine):.2f} s CPU, "
              f"{sum(r['F'] is not None for r in mine)} returned a curve")
    if out:
        with open(out, "w") as f:
            json.dump({"module": retouch.__file__, "cpu": cpu, "calls": rows}, f)
    return 0


def _replay_one(retouch, M, distances, name, curve, ends, dirs, ref, tol, args, kw) -> dict:
    """One recorded call: its CPU seconds, the result's ``int (dk/ds)^2 ds`` and the
    input's, and whether the result is less fair than its input."""
    t0 = time.process_time()
    out_curve = getattr(retouch, name)(curve, ends, dirs, lambda c, u, ref=ref: distances(c, ref, u),
                                       tol, *args, **kw)
    dt = time.process_time() - t0
    f_in = M.curve_metrics(curve).curvature_variation
    if out_curve is None:
        return {"kind": name, "cpu": dt, "F": None, "F_in": f_in, "less_fair": None}
    m = M.curve_metrics(out_curve)
    ref_m = kw.get("reference")
    return {"kind": name, "cpu": dt, "F": m.curvature_variation, "F_in": f_in,
            "less_fair": bool(ref_m is not None and M.less_fair(m, ref_m))}


def compare(a: str, b: str) -> int:
    A, B = (json.load(open(p)) for p in (a, b))
    both = lost = won = 0
    ratios = []
    for x, y in zip(A["calls"], B["calls"]):
        if x["F"] is None and y["F"] is None:
            continue
        if y["F"] is None:
            lost += 1
        elif x["F"] is None:
            won += 1
        else:
            both += 1
            ratios.append(y["F"] / max(x["F"], 1e-300))
    ratios.sort()
    q = (lambda p: ratios[min(len(ratios) - 1, int(p * len(ratios)))]) if ratios else (lambda p: float("nan"))
    print(f"CPU {A['cpu']:.2f} -> {B['cpu']:.2f} s ({A['cpu'] / max(B['cpu'], 1e-9):.2f}x); "
          f"retouched by both {both}, only by the first {lost}, only by the second {won}; "
          f"F second / first: min {q(0):.3g}, median {q(0.5):.3g}, max {q(1.0):.3g}")
    return 0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = ap.add_subparsers(dest="cmd", required=True)
    r = sub.add_parser("record")
    r.add_argument("step_file")
    r.add_argument("out")
    p = sub.add_parser("replay")
    p.add_argument("calls")
    p.add_argument("--tree", help="a checkout whose wireframe_fair replays the calls")
    p.add_argument("--json", help="write each call's result here")
    c = sub.add_parser("compare")
    c.add_argument("a")
    c.add_argument("b")
    args = ap.parse_args(argv)
    if args.cmd == "record":
        return record(args.step_file, args.out)
    if args.cmd == "replay":
        return replay(args.calls, args.tree, args.json)
    return compare(args.a, args.b)


if __name__ == "__main__":  # (the STEP reader's forkserver re-imports this file)
    sys.exit(main())
