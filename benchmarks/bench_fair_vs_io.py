"""Fairing time against STEP read + write time, file by file over the real-STEP corpus.

Every readable corpus file (``MANIFEST.csv`` ``reads_ok``; ``--category`` to restrict,
``--limit N`` smallest files first, ``--max-kb``) is faired with ``fair_file`` and the
default ``FairOptions()`` (the CLI's ``wireframe-fair fair IN.step -o OUT.step``) in its
own child process (``--timeout`` seconds each, default 600); the ratio is taken from the
report's own timing summary: ``fair_seconds / (read_seconds + write_seconds)`` (read
includes the safe child-process read, write includes verification). Target: median <= 1.
A file that fails or times out is listed with its reason, not dropped. For every file
with faired curves the child also measures acceptance from the written STEP
(:mod:`wireframe_fair.quality.acceptance`): largest G1 angle, deviation / tolerance, curves less
fair than their input (how many of them sit at joins that had to be made G1, and why
they are: :func:`wireframe_fair.quality.fairness_bound.why_less_fair`), released lengths, and
any bound not met.

``--write`` replaces ``## Fairing vs STEP I/O`` in ``docs/performance.md``.

    python benchmarks/bench_fair_vs_io.py [--quick] [--category 1] [--limit N] [--write]
"""

from __future__ import annotations

import argparse
import csv
import json
import subprocess
import sys
import tempfile
import time

import numpy as np

from _peers import CORPUS, ROOT, command_line, fair_file_function, loadavg, md_table, update_section

HEADING = "## Fairing vs STEP I/O"

CHILD = r"""
import json, sys, time
root, src, dst = sys.argv[1:4]
sys.path.insert(0, root)
from wireframe_fair.errors import WireframeFairError
import os
# the A/B runs this child in older trees too; chosen by file, not by ImportError (the
# venv's editable finder would hand an older tree this checkout's modules)
pkg = os.path.join(root, "wireframe_fair")
SUBPACKAGES = os.path.exists(os.path.join(pkg, "pipeline", "fair_file.py"))
if SUBPACKAGES:
    from wireframe_fair.pipeline.fair_file import fair_file
    from wireframe_fair.pipeline.options import FairOptions
elif os.path.exists(os.path.join(pkg, "pipeline.py")):
    from wireframe_fair.pipeline import fair_file
    from wireframe_fair.options import FairOptions
else:
    from wireframe_fair.fairing import fair_file
    from wireframe_fair.options import FairOptions
KEEP = ("read_seconds", "fair_seconds", "write_seconds", "curves", "faired_curves",
        "g1_joins", "max_g1_angle_deg", "max_deviation")

if __name__ == "__main__":
    t0 = time.perf_counter()
    try:
        rep = fair_file(src, dst, FairOptions())
        s = rep.get("summary", {})
        out = {k: s.get(k) for k in KEEP}
        if s.get("faired_curves"):
            if SUBPACKAGES:
                from wireframe_fair.quality.acceptance import measure, violations
            else:
                from wireframe_fair.acceptance import measure, violations
            m = measure(src, dst, rep)
            out.update(acc_g1=m["max_g1_angle_deg"], acc_dev=m["max_deviation"], acc_tol=m["tolerance"],
                       acc_pos=m["max_position_rel"], acc_len=m["max_length_change_rel"],
                       less=m["less_fair"], less_g1=m["less_fair_at_imposed_g1"],
                       why=m["less_fair_reasons"], forced_ratios=m.get("fairness_ratios"),
                       stage_steps=rep["run"].get("stage_steps"),
                       released=len(m["length_released"]),
                       bounds=[v for v in violations(m) if "less fair" not in v])
    except WireframeFairError as exc:
        out = {"error": f"{type(exc).__name__}: {exc}"}
    out["wall"] = time.perf_counter() - t0
    print(json.dumps(out))
"""


def corpus_rows(category=None, limit=None, max_kb=None):
    with open(CORPUS / "MANIFEST.csv", newline="", encoding="utf-8") as fh:
        rows = [r for r in csv.DictReader(fh) if r["reads_ok"] == "True"]
    if category:
        rows = [r for r in rows if r["category"] in category]
    if max_kb:
        rows = [r for r in rows if int(r["bytes"]) <= max_kb * 1024]
    rows.sort(key=lambda r: int(r["bytes"]))
    return rows[:limit] if limit else rows


def fair_one(row, tmp, timeout) -> dict:
    """Run ``fair_file`` on one corpus file in a fresh interpreter; its summary or why not."""
    src = str(CORPUS / row["file"])
    dst = f"{tmp}/out.step"
    script = f"{tmp}/child.py"
    with open(script, "w", encoding="utf-8") as fh:
        fh.write(CHILD)
    t0 = time.perf_counter()
    try:
        proc = subprocess.run([sys.executable, script, str(ROOT), src, dst], capture_output=True, text=True,
                              timeout=timeout, cwd=tmp)
    except subprocess.TimeoutExpired:
        return {"error": f"timeout after {timeout:.0f} s", "wall": time.perf_counter() - t0}
    lines = [ln for ln in proc.stdout.splitlines() if ln.startswith("{")]
    if proc.returncode != 0 or not lines:
        tail = (proc.stderr.strip().splitlines() or ["no output"])[-1]
        return {"error": f"exit {proc.returncode}: {tail[:200]}", "wall": time.perf_counter() - t0}
    return json.loads(lines[-1])


def ratio(r):
    try:
        return r["fair_seconds"] / (r["read_seconds"] + r["write_seconds"])
    except (KeyError, TypeError, ZeroDivisionError):
        return float("nan")


def _g(x):
    return "--" if x is None else f"{x:.2g}"


def table(results) -> list[str]:
    rows = []
    for row, r in results:
        kb = int(row["bytes"]) / 1024
        if "error" in r:
            rows.append([row["file"], f"{kb:.0f}", row["edges"], "--", "--", "--", "--", "--",
                         f"failed: {r['error']}"])
            continue
        acc = ""
        if "less" in r:
            acc = (f"G1 {_g(r['acc_g1'])} deg, dev/tol {_g(r['acc_dev'] / r['acc_tol'] if r['acc_dev'] else 0)}, "
                   f"less fair {r['less']} ({r['less_g1']} at joins made G1), released {r['released']}"
                   + (f"; OUT OF BOUNDS: {'; '.join(r['bounds'])}" if r["bounds"] else ""))
        rows.append([row["file"], f"{kb:.0f}", r.get("curves"), r.get("faired_curves"),
                     f"{r['read_seconds']:.2f}", f"{r['fair_seconds']:.2f}",
                     f"{r['write_seconds']:.2f}", f"{ratio(r):.2f}", acc])
    ok = [ratio(r) for _, r in results if "error" not in r]
    ok = [x for x in ok if np.isfinite(x)]
    lines = md_table(["file", "KB", "curves", "faired", "read s", "fair s", "write s",
                      "fair / (read + write)", "acceptance, measured on the written file"], rows)
    if ok:
        lines += ["", f"Median fair / (read + write) over {len(ok)} faired files: "
                      f"**{np.median(ok):.2f}** (target <= 1; min {min(ok):.2f}, max "
                      f"{max(ok):.2f}); {len(results) - len(ok)} of {len(results)} files "
                      f"failed or timed out."]
        ff = [ratio(r) for _, r in results if "error" not in r and (r.get("faired_curves") or 0) > 0]
        ff = [x for x in ff if np.isfinite(x)]
        if ff:
            lines += ["", f"Over the {len(ff)} files with at least one faired (free-form) curve "
                          f"alone: median **{np.median(ff):.2f}** (min {min(ff):.2f}, max "
                          f"{max(ff):.2f}); files with only lines and circles fair in no time."]
    else:
        lines += ["", f"No file was faired ({len(results)} tried): no ratio to report."]
    why = {}
    for _, r in results:
        for k, n in (r.get("why") or {}).items():
            why[k] = why.get(k, 0) + n
    if why:
        from wireframe_fair.quality.fairness_bound import REASONS
        total = sum(why.values())
        lines += ["", f"Why the {total} curves left less fair are (`fairness_bound.assess`, "
                      "docs/fairing.md \"Already fair inputs\"): "
                      + "; ".join(f"{k} {why[k]}" for k in REASONS if k in why) + "."]
    forced = sorted(x for _, r in results for x in (r.get("forced_ratios") or []))
    if forced:
        q = np.percentile(forced, [25, 50, 75])
        lines += ["", f"The {len(forced)} curves forced in the plane end at their planar bound times "
                      f"{q[0]:.2f} / **{q[1]:.2f}** / {q[2]:.2f} (quartiles of `fairness_ratio`)."]
    stages = [r["stage_steps"] for _, r in results if r.get("stage_steps")]
    if stages:
        lines += ["", f"Steps per file: median {np.median([sum(s) for s in stages]):.0f}, max "
                      f"{max(sum(s) for s in stages)}; largest fidelity stage {max(max(s) for s in stages)} "
                      "steps (no file ends at max_steps unless listed as out of bounds)."]
    return lines


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="the 3 smallest category-1 files")
    ap.add_argument("--category", action="append", help="MANIFEST category (repeatable)")
    ap.add_argument("--limit", type=int, help="only the N smallest files")
    ap.add_argument("--max-kb", type=float, help="skip larger files")
    ap.add_argument("--timeout", type=float, default=600.0, help="seconds per file")
    ap.add_argument("--write", action="store_true", help="update docs/performance.md")
    args = ap.parse_args(argv)
    try:
        fair_file_function()
    except Exception as exc:  # FairingMissing: say so clearly, measure nothing
        print(f"error: {exc}", file=sys.stderr)
        return 2
    cat = ["1"] if args.quick else args.category
    rows = corpus_rows(cat, 3 if args.quick else args.limit, args.max_kb)
    load0, results = loadavg(), []
    with tempfile.TemporaryDirectory(dir="/tmp") as tmp:
        for row in rows:
            r = fair_one(row, tmp, args.timeout)
            results.append((row, r))
            print(f"{row['file']:48} " + (f"FAILED {r['error'][:100]}" if "error" in r else
                  f"read {r['read_seconds']:.2f} fair {r['fair_seconds']:.2f} write "
                  f"{r['write_seconds']:.2f} ratio {ratio(r):.2f}"), flush=True)
    lines = table(results) + ["", f"Default `FairOptions()`, one fresh interpreter per file "
                                  f"(timeout {args.timeout:.0f} s). 1-minute load average at "
                                  f"start / end: {load0[0]} / {loadavg()[0]}."]
    print("\n".join(lines))
    if args.write:
        update_section(ROOT / "docs" / "performance.md", HEADING, lines,
                       command_line("bench_fair_vs_io.py", argv))
    return 0


if __name__ == "__main__":
    sys.exit(main())
