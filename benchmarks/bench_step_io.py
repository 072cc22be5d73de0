"""Benchmark the STEP layer over the real-STEP corpus.

For every file (smallest first, ``--limit N`` files, ``--min-kb/--max-kb`` size range):

* ``in-process`` -- :func:`wireframe_fair.step._ocp_read.read_plain` in this process
  (the OCCT work alone; only files OCCT reads without crashing);
* ``read_step`` -- the full safe read: precheck + child process + accounting;
* ``overhead`` -- read_step / in-process;
* ``write`` -- :func:`write_step` without and with verification (the verified write
  includes one more read_step of the written file).

Writes the table into ``docs/performance.md`` under ``## STEP read and write`` (only
that section is replaced) with the command that produced it.

    .venv/bin/python benchmarks/bench_step_io.py [--limit N] [--no-doc]
"""

from __future__ import annotations

import argparse
import csv
import os
import platform
import sys
import tempfile
import time
from pathlib import Path

from _peers import replace_section

ROOT = Path(__file__).resolve().parents[1]
CORPUS = Path(os.environ.get("WIREFRAME_FAIR_SHARED", ROOT.parent / "shared")) / "real-step"
HEADING = "## STEP read and write"


def _rows(args):
    with open(CORPUS / "MANIFEST.csv", newline="", encoding="utf-8") as fh:
        rows = [r for r in csv.DictReader(fh) if r["reads_ok"] == "True"]
    rows = [r for r in rows if args.min_kb * 1024 <= int(r["bytes"]) <= args.max_kb * 1024]
    rows.sort(key=lambda r: int(r["bytes"]))
    return rows[: args.limit] if args.limit else rows


def _time(fn):
    t0 = time.perf_counter()
    value = fn()
    return value, time.perf_counter() - t0


def _one(row, tmp):
    from wireframe_fair.errors import WireframeFairError
    from wireframe_fair.step import read_step, write_step
    from wireframe_fair.step._ocp_read import read_plain
    path = str(CORPUS / row["file"])
    _, t_in = _time(lambda: read_plain(path))
    try:
        wf, t_read = _time(lambda: read_step(path))
    except WireframeFairError as exc:
        return {"file": row["file"], "kb": int(row["bytes"]) / 1024, "curves": 0,
                "in": t_in, "read": float("nan"), "note": type(exc).__name__}
    out = os.path.join(tmp, "out.step")
    _, t_w = _time(lambda: write_step(wf, out, verify=False))
    rep, t_wv = _time(lambda: write_step(wf, out))
    return {"file": row["file"], "kb": int(row["bytes"]) / 1024, "curves": len(wf.curves),
            "in": t_in, "read": t_read, "write": t_w, "write_verified": t_wv,
            "diff": rep.max_difference, "note": ""}


def _table(results) -> list[str]:
    lines = ["| file | KB | curves | in-process read s | read_step s | overhead | "
             "write s | verified write s | max diff / diag |",
             "|---|---:|---:|---:|---:|---:|---:|---:|---:|"]
    for r in results:
        if r["note"]:
            lines.append(f"| {r['file']} | {r['kb']:.0f} | 0 | {r['in']:.3f} | -- | -- | -- "
                         f"| -- | {r['note']} |")
            continue
        lines.append(f"| {r['file']} | {r['kb']:.0f} | {r['curves']} | {r['in']:.3f} | "
                     f"{r['read']:.3f} | {r['read'] / r['in']:.1f}x | {r['write']:.3f} | "
                     f"{r['write_verified']:.3f} | {r['diff']:.1e} |")
    ok = [r for r in results if not r["note"]]
    tot = {k: sum(r[k] for r in ok) for k in ("in", "read", "write", "write_verified")}
    lines.append(f"| **total ({len(ok)} files)** | | {sum(r['curves'] for r in ok)} | "
                 f"{tot['in']:.2f} | {tot['read']:.2f} | {tot['read'] / tot['in']:.1f}x | "
                 f"{tot['write']:.2f} | {tot['write_verified']:.2f} | |")
    extra = sorted(r["read"] - r["in"] for r in ok[1:]) or [float("nan")]
    first = ok[0]["read"] - ok[0]["in"] if ok else float("nan")
    return lines + ["", f"Child-process overhead: median {extra[len(extra) // 2]:.3f} s per "
                        f"file (fork of a forkserver with OCP preloaded, precheck, pickling, "
                        f"accounting); the first read also starts the forkserver "
                        f"({first:.2f} s)."]


def _update_doc(lines, command):
    doc = ROOT / "docs" / "performance.md"
    section = "\n".join([HEADING, "", f"Produced by `{command}` on {platform.node()} "
                         f"({os.cpu_count()} cores, Python {platform.python_version()}), "
                         f"{time.strftime('%Y-%m-%d')}; load average at the end "
                         f"{os.getloadavg()[0]:.1f} (the machine is shared: wall times "
                         f"include waiting).", "", *lines, ""])
    replace_section(doc, HEADING, section)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--limit", type=int, default=None, help="only the N smallest files")
    ap.add_argument("--min-kb", type=float, default=0)
    ap.add_argument("--max-kb", type=float, default=1e9)
    ap.add_argument("--no-doc", action="store_true", help="do not update docs/performance.md")
    args = ap.parse_args(argv)
    results = []
    with tempfile.TemporaryDirectory() as tmp:
        for row in _rows(args):
            results.append(_one(row, tmp))
            r = results[-1]
            print(f"{r['file']:50} {r['curves']:5d} in {r['in']:.3f} read {r['read']:.3f}",
                  flush=True)
    lines = _table(results)
    print("\n".join(lines))
    if not args.no_doc:
        cmd = "python benchmarks/bench_step_io.py " + " ".join(argv if argv is not None
                                                              else sys.argv[1:])
        _update_doc(lines, cmd.strip())
    return 0


if __name__ == "__main__":
    sys.exit(main())
