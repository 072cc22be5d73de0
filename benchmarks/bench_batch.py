"""Batch throughput: ``--jobs 2`` vs ``--jobs 1`` locally, and a Dask LocalCluster.

    .venv/bin/python benchmarks/bench_batch.py [--files N] [--job fair|convert]
                                               [--no-dask] [--write docs/performance.md]

Takes the first ``N`` corpus files (MANIFEST order) that OCCT reads, have edges, and read
in 0.05-0.7 s (medium parts, so process start-up does not dominate), runs the batch with
each configuration into a fresh temporary folder, and prints wall times and speed-ups.
With ``--write`` the results and the command replace the ``## Batch`` section of the
given Markdown file (created when missing; other sections are left as they are).
"""

from __future__ import annotations

import argparse
import csv
import os
import platform
import re
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
CORPUS = Path(os.environ.get("WIREFRAME_FAIR_SHARED", ROOT.parent / "shared")) / "real-step"


def pick_files(n: int) -> list[str]:
    with open(CORPUS / "MANIFEST.csv", newline="", encoding="utf-8") as fh:
        rows = list(csv.DictReader(fh))
    ok = [r for r in rows if r["reads_ok"] == "True" and int(r["edges"]) > 0
          and 0.05 <= float(r["read_seconds"]) <= 0.7]
    if len(ok) < n:
        raise SystemExit(f"only {len(ok)} corpus files fit the selection, asked for {n}")
    return [str(CORPUS / r["file"]) for r in ok[:n]]


def run(files, job, jobs, executor) -> dict:
    from wireframe_fair.batching.api import batch

    with tempfile.TemporaryDirectory(prefix="bench-batch-") as out:
        t0 = time.perf_counter()
        s = batch(files, out, job=job, jobs=jobs, executor=executor, timeout=600)
        wall = time.perf_counter() - t0
    t = s["totals"]
    return {"config": f"{executor} jobs={jobs}", "wall": wall, "ok": t["ok"],
            "failed": t["failed"], "worker_seconds": t["worker_seconds"]}


def table(results, base) -> str:
    lines = ["| configuration | wall (s) | speed-up vs local jobs=1 | ok | failed | "
             "sum of worker seconds |", "|---|---|---|---|---|---|"]
    for r in results:
        lines.append(f"| {r['config']} | {r['wall']:.1f} | {base / r['wall']:.2f}x | {r['ok']} | "
                     f"{r['failed']} | {r['worker_seconds']:.1f} |")
    return "\n".join(lines)


def write_section(path: Path, body: str) -> None:
    text = path.read_text(encoding="utf-8") if path.exists() else "# Performance\n"
    section = "## Batch\n\n" + body.strip() + "\n"
    pattern = re.compile(r"^## Batch\n.*?(?=^## |\Z)", re.S | re.M)
    if pattern.search(text):
        text = pattern.sub(lambda _: section + "\n", text).rstrip() + "\n"
    else:
        text = text.rstrip() + "\n\n" + section
    path.write_text(text, encoding="utf-8")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--files", type=int, default=12)
    ap.add_argument("--job", default=None, help="fair (default when available) or convert")
    ap.add_argument("--no-dask", action="store_true")
    ap.add_argument("--write", default=None, metavar="MD")
    args = ap.parse_args(argv)
    from wireframe_fair.batching.jobs import available_jobs

    job = args.job or ("fair" if "fair" in available_jobs() else "convert")
    files = pick_files(args.files)
    configs = [(1, "local"), (2, "local")] + ([] if args.no_dask else [(2, "dask")])
    results, load = [], os.getloadavg()[0]
    for jobs, executor in configs:
        results.append(run(files, job, jobs, executor))
        print(f"{results[-1]['config']}: {results[-1]['wall']:.1f} s", file=sys.stderr)
    out = table(results, results[0]["wall"])
    print(out)
    if args.write:
        cmd = "python benchmarks/bench_batch.py " + " ".join(argv or sys.argv[1:])
        body = (f"`{cmd.strip()}` on {os.cpu_count()} cores ({platform.machine()}, "
                f"Python {platform.python_version()}), job `{job}`, {len(files)} corpus files "
                f"(MANIFEST order, read time 0.05-0.7 s each):\n\n"
                + "\n".join(f"- `{Path(f).relative_to(CORPUS)}`" for f in files)
                + f"\n\n1-minute load average at the start: {load:.1f} (other work on the "
                f"machine competes for the cores).\n\n" + out + "\n\nEach file runs in its own worker process (interpreter "
                "start, imports, read in the STEP layer's child, job, write); the speed-up "
                "of jobs=2 over jobs=1 is bounded by the 2 cores and by anything else "
                "running on the machine at the time.\n")
        write_section(Path(args.write), body)
    return 0


if __name__ == "__main__":
    sys.exit(main())
