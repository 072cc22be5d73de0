"""Corpus fairing A/B: an older tree and this one, file by file, in one run.

Every readable corpus file (as ``bench_fair_vs_io.py`` selects them) is faired with the
default options by ``--base TREE`` (a worktree of an older commit) and then by this
checkout, each in a fresh interpreter, one after the other on the same machine. Both
written files are measured by THIS tree's :mod:`wireframe_fair.quality.acceptance` (one yardstick
for both), in a third and fourth interpreter. Reported per file: fair seconds and their
ratio, fair / (read + write) of this tree, steps and the largest fidelity stage, curves
less fair than their input, and any bound not met; then the median and maximum
fair / (read + write) over the files with faired curves, the speed-up of the largest
files, and every file whose acceptance is worse than the base's.

``--base-options`` / ``--options`` (JSON) compare options instead of, or as well as, trees.
``--rounds N`` fairs each file N times per tree, the trees alternating (the written
files are measured once: a run's result does not depend on the round), and reports the
median and pooled speed-up of the rounds: a short run on a shared machine moves by tens
of per cent from one run to the next, a long one by a few.
``--write`` replaces ``## Fairing A/B`` in ``docs/performance.md``.

    python benchmarks/bench_fair_ab.py --base /work/wt-base [--limit N] [--file occt/x.stp ...] [--rounds 3] [--write] [--json out.json]
    python benchmarks/bench_fair_ab.py --options '{"flow": "mv"}'     # two flows, this tree
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from _peers import CORPUS, ROOT, command_line, loadavg, md_table, update_section
from bench_fair_vs_io import corpus_rows, ratio

HEADING = "## Fairing A/B"
#: the three largest free-form files, whose speed-up issue 12 asks for
LARGEST = ("analysissitus/repatch-hpdc.stp", "occt/trj4_pm2-ec-214.stp",
           "gmsh/tough_second_order.step")

FAIR_CHILD = r"""
import json, os, sys

if __name__ == "__main__":  # (the STEP reader's forkserver re-imports this file)
    root, src, dst, rep_path, options = sys.argv[1:6]
    sys.path.insert(0, root)
    # each tree's own fair_file, chosen by its files (the venv's editable finder would
    # otherwise hand an older tree this checkout's modules)
    pkg = os.path.join(root, "wireframe_fair")
    if os.path.exists(os.path.join(pkg, "pipeline", "fair_file.py")):
        from wireframe_fair.pipeline.fair_file import fair_file
    elif os.path.exists(os.path.join(pkg, "pipeline.py")):
        from wireframe_fair.pipeline import fair_file
    else:
        from wireframe_fair.fairing import fair_file
    from wireframe_fair.errors import WireframeFairError
    try:
        rep = fair_file(src, dst, json.loads(options) or None)
    except WireframeFairError as exc:
        print(json.dumps({"error": f"{type(exc).__name__}: {exc}"}))
        sys.exit(0)
    with open(rep_path, "w", encoding="utf-8") as fh:
        json.dump(rep, fh, default=str)
    s, run = rep.get("summary", {}), rep.get("run", {})
    print(json.dumps({k: s.get(k) for k in ("read_seconds", "fair_seconds", "write_seconds",
                                             "curves", "faired_curves")}
                     | {"steps": run.get("steps"), "stage_steps": run.get("stage_steps"),
                        "message": run.get("message")}))
"""

MEASURE_CHILD = r"""
import json, sys

if __name__ == "__main__":
    root, src, dst, rep_path = sys.argv[1:5]
    sys.path.insert(0, root)
    from wireframe_fair.quality.acceptance import measure, violations
    with open(rep_path, encoding="utf-8") as fh:
        rep = json.load(fh)
    m = measure(src, dst, rep)
    print(json.dumps(dict(g1=m["max_g1_angle_deg"], g2=m.get("max_g2_jump"), dev=m["max_deviation"], tol=m["tolerance"],
                          less=m["less_fair"], less_g1=m["less_fair_at_imposed_g1"],
                          why=m["less_fair_reasons"], ratios=m["fairness_ratios"],
                          released=len(m["length_released"]),
                          bounds=[v for v in violations(m) if "less fair" not in v])))
"""


def _child(code: str, tmp: str, name: str, args, timeout: float) -> dict:
    script = f"{tmp}/{name}.py"
    Path(script).write_text(code, encoding="utf-8")
    t0 = time.perf_counter()
    try:
        proc = subprocess.run([sys.executable, script, *map(str, args)], capture_output=True,
                              text=True, timeout=timeout, cwd=tmp)
    except subprocess.TimeoutExpired:
        return {"error": f"timeout after {timeout:.0f} s"}
    lines = [ln for ln in proc.stdout.splitlines() if ln.startswith("{")]
    if proc.returncode != 0 or not lines:
        tail = (proc.stderr.strip().splitlines() or ["no output"])[-1]
        return {"error": f"exit {proc.returncode}: {tail[:200]}"}
    out = json.loads(lines[-1])
    out["wall"] = time.perf_counter() - t0
    return out


def fair_and_measure(tree: Path, row, tmp: str, timeout: float, options: str = "{}",
                     measure: bool = True) -> dict:
    """Fair one corpus file with ``tree``'s code and ``options`` (JSON); measure the
    written file with this tree's (unless ``measure`` is false)."""
    src, dst, rep = CORPUS / row["file"], f"{tmp}/out.step", f"{tmp}/report.json"
    Path(dst).unlink(missing_ok=True)
    r = _child(FAIR_CHILD, tmp, "fair", [tree, src, dst, rep, options], timeout)
    if measure and "error" not in r and r.get("faired_curves"):
        r["acc"] = _child(MEASURE_CHILD, tmp, "measure", [ROOT, src, dst, rep], timeout)
    return r


def rounds_line(results) -> list[str]:
    """Per file fairing more than once: each round's seconds and speed-up, their median
    and the pooled one (all base seconds over all of this tree's)."""
    out = []
    for row, a, b in results:
        ta, tb = a.get("rounds") or [], b.get("rounds") or []
        if len(ta) < 2 or len(ta) != len(tb) or not all(ta + tb):
            continue
        each = [x / y for x, y in zip(ta, tb)]
        out.append(f"{row['file']}, {len(ta)} rounds: base " + " / ".join(f"{x:.1f}" for x in ta)
                   + " s, now " + " / ".join(f"{y:.1f}" for y in tb) + " s; speed-ups "
                   + " / ".join(f"{r:.1f}x" for r in each) + f", median **{np.median(each):.1f}x**, "
                   f"pooled **{sum(ta) / sum(tb):.1f}x**.")
    return ["", *out] if out else []


def worse(a: dict, b: dict) -> list[str]:
    """Ways in which result ``b``'s acceptance is worse than ``a``'s."""
    if "error" in b:
        return [] if "error" in a else [f"failed: {b['error']}"]
    if "error" in a or "acc" not in b or "error" in b["acc"]:
        return [] if "acc" not in b or "error" not in b["acc"] else [b["acc"]["error"]]
    x, y = a.get("acc") or {}, b["acc"]
    out = [v for v in y["bounds"] if v not in x.get("bounds", [])]
    if x and y["less"] > x["less"]:
        out.append(f"less fair {x['less']} -> {y['less']}")
    if "max_steps" in (b.get("message") or "") and "max_steps" not in (a.get("message") or ""):
        out.append("ends at max_steps")
    return out


def _s(r, key, fmt="{:.2f}"):
    v = r.get(key)
    return "--" if v is None or "error" in r else fmt.format(v)


def table(results) -> list[str]:
    rows, ff, bad = [], [], []
    for row, a, b in results:
        acc_a, acc_b = a.get("acc") or {}, b.get("acc") or {}
        sa, sb = a.get("fair_seconds"), b.get("fair_seconds")
        rows.append([row["file"], _s(a, "fair_seconds"), _s(b, "fair_seconds"),
                     f"{sa / sb:.1f}x" if sa and sb else "--",
                     "--" if "error" in b else f"{ratio(b):.2f}",
                     "/".join(str(sum(r["stage_steps"]) if r.get("stage_steps") else r.get("steps", "--"))
                              for r in (a, b)),
                     "/".join(str(max(r["stage_steps"])) if r.get("stage_steps") else "--" for r in (a, b)),
                     "/".join(str(x.get("less", "--")) for x in (acc_a, acc_b)),
                     "; ".join(worse(a, b)) or ("failed: " + b["error"] if "error" in b else "")])
        if "error" not in b and (b.get("faired_curves") or 0) > 0 and np.isfinite(ratio(b)):
            ff.append(ratio(b))
        if worse(a, b):
            bad.append(row["file"])
    lines = md_table(["file", "fair s base", "fair s now", "speed-up", "fair / (read + write) now",
                      "steps base/now", "largest stage base/now", "less fair base/now",
                      "worse than base"], rows)
    if ff:
        lines += ["", f"Over the {len(ff)} files with faired curves: fair / (read + write) median "
                      f"**{np.median(ff):.2f}**, max **{max(ff):.2f}** (targets 0.5 and 2)."]
    big = {row["file"]: (a, b) for row, a, b in results if row["file"] in LARGEST}
    if big:
        lines += ["", "Largest files, fair seconds base -> now: " + "; ".join(
            f"{f} {a.get('fair_seconds', float('nan')):.1f} -> {b.get('fair_seconds', float('nan')):.1f}"
            f" ({a.get('fair_seconds', 0) / max(b.get('fair_seconds') or 1e-300, 1e-300):.1f}x)"
            for f, (a, b) in big.items()) + " (target 10x)."]
    for label, k in (("base", 1), ("now", 2)):
        why = {}
        for r in results:
            for key, n in ((r[k].get("acc") or {}).get("why") or {}).items():
                why[key] = why.get(key, 0) + n
        if why:
            lines += ["", f"Less-fair reasons, {label} (both measured by this tree): "
                          + "; ".join(f"{key} {n}" for key, n in sorted(why.items())) + "."]
    for label, k in (("base", 1), ("now", 2)):
        ratios = sorted(x for r in results for x in (r[k].get("acc") or {}).get("ratios") or [])
        if ratios:
            q = np.percentile(ratios, [25, 50, 75])
            lines += ["", f"Curves forced in the plane, {label}: {len(ratios)}, their "
                          f"`fairness_ratio` quartiles {q[0]:.2f} / **{q[1]:.2f}** / {q[2]:.2f}."]
    lines += ["", f"Files whose acceptance is worse than the base's: {len(bad)}"
                  + (f" ({', '.join(bad)})." if bad else ".")]
    return lines


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--base", type=Path, default=ROOT, help="source tree of the older commit (default: this one)")
    ap.add_argument("--base-options", default="{}", help="fairing options of the base run, JSON (default: none)")
    ap.add_argument("--options", default="{}", help="fairing options of this tree's run, JSON, e.g. '{\"flow\": \"mv\"}'")
    ap.add_argument("--no-base", action="store_true", help="run this tree only (no A/B: the "
                    "acceptance of one set of options over the corpus)")
    ap.add_argument("--category", action="append", help="MANIFEST category (repeatable)")
    ap.add_argument("--limit", type=int, help="only the N smallest files")
    ap.add_argument("--max-kb", type=float, help="skip larger files")
    ap.add_argument("--file", action="append", help="only this corpus file (its path as in MANIFEST.csv; repeatable)")
    ap.add_argument("--timeout", type=float, default=900.0, help="seconds per file and tree")
    ap.add_argument("--rounds", type=int, default=1, help="fair each file this many times per tree, "
                    "alternating (default 1); the median and pooled speed-ups are reported")
    ap.add_argument("--write", action="store_true", help="update docs/performance.md")
    ap.add_argument("--json", type=Path, help="also write every file's results here")
    args = ap.parse_args(argv)
    base = subprocess.run(["git", "-C", str(args.base), "rev-parse", "--short", "HEAD"],
                          capture_output=True, text=True).stdout.strip() or str(args.base)
    rows = corpus_rows(args.category, args.limit, args.max_kb)
    if args.file:
        rows = [r for r in rows if r["file"] in args.file]
        missing = set(args.file) - {r["file"] for r in rows}
        if missing:
            ap.error(f"not in MANIFEST.csv: {', '.join(sorted(missing))}")
    load0, results = loadavg(), []
    with tempfile.TemporaryDirectory(dir="/tmp") as tmp:
        for row in rows:
            runs = []
            for k in range(max(args.rounds, 1)):
                a = {"error": "not run (--no-base)"} if args.no_base else \
                    fair_and_measure(args.base, row, tmp, args.timeout, args.base_options, k == 0)
                b = fair_and_measure(ROOT, row, tmp, args.timeout, args.options, k == 0)
                runs.append((a, b))
            a, b = runs[0]
            if len(runs) > 1:
                a["rounds"], b["rounds"] = ([r[j].get("fair_seconds") for r in runs] for j in (0, 1))
            results.append((row, a, b))
            print(f"{row['file']:48} base {_s(a, 'fair_seconds')} now {_s(b, 'fair_seconds')} "
                  f"{'; '.join(worse(a, b))}", flush=True)
    lines = table(results) + rounds_line(results) + ["", f"Base: {base} ({args.base}). Options: base {args.base_options}, now "
                                  f"{args.options}; each file and tree in a fresh interpreter, base first. 1-minute load "
                                  f"average at start / end: {load0[0]} / {loadavg()[0]}."]
    print("\n".join(lines))
    if args.json:
        args.json.write_text(json.dumps([dict(file=row["file"], base=a, now=b) for row, a, b in results],
                                        default=str), encoding="utf-8")
    if args.write:
        update_section(ROOT / "docs" / "performance.md", HEADING, lines,
                       command_line("bench_fair_ab.py", argv))
    return 0


if __name__ == "__main__":
    sys.exit(main())
