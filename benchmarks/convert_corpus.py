"""``wireframe-fair convert`` over every corpus file, as a user runs it (a fresh process each).

``python benchmarks/convert_corpus.py [--timeout S] [--only FILE ...] [--write]`` runs
``convert IN OUT --json --keep-going`` on each file of ../shared/real-step/MANIFEST.csv
and prints one Markdown row per file: exit code, curves, curves kept exactly as read
(no fit matched them within the tolerance) with their first reason, the largest fitted
deviation over the tolerance, and the wall time; then the count per exit code.
``--write`` puts the table under ``## Convert over the corpus`` in docs/step-io.md.
Exit 4 is "no curves" (tessellated or geometry-free files) and nothing else is allowed.
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import platform
import subprocess
import sys
import tempfile
import time
from collections import Counter
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
CORPUS = Path(os.environ.get("WIREFRAME_FAIR_SHARED", ROOT.parent / "shared")) / "real-step"
HEADING = "## Convert over the corpus"
CLI = [sys.executable, "-m", "wireframe_fair.cli"]


def convert_one(name: str, tmp: str, timeout: float) -> dict:
    src, dst = CORPUS / name, Path(tmp) / "out.step"
    t0 = time.perf_counter()
    try:
        proc = subprocess.run(CLI + ["convert", str(src), str(dst), "--json", "--keep-going"],
                              capture_output=True, text=True, timeout=timeout, cwd=tmp)
    except subprocess.TimeoutExpired:
        return dict(file=name, code="timeout", wall=time.perf_counter() - t0)
    row = dict(file=name, code=proc.returncode, wall=time.perf_counter() - t0,
               error=(proc.stderr.strip().splitlines() or [""])[-1][:160])
    if proc.returncode == 0:
        d = json.loads(proc.stdout)
        kept = [c for c in d["curves"] if c["kept_exact"]]
        row.update(curves=len(d["curves"]), kept=len(kept),
                   reason=kept[0]["reason"] if kept else "",
                   dev_tol=(d["max_deviation"] or 0.0) / d["tolerance"],
                   written=dst.exists())
    elif dst.exists():
        row["error"] += " (OUTPUT LEFT BEHIND)"
    return row


def table(rows) -> list[str]:
    out = ["| file | exit | curves | kept exact | first reason | max dev / tol | wall s |",
           "|---|---:|---:|---:|---|---:|---:|"]
    for r in rows:
        if r["code"] == 0:
            out.append(f"| {r['file']} | 0 | {r['curves']} | {r['kept']} | {r['reason'][:70]} "
                       f"| {r['dev_tol']:.3f} | {r['wall']:.1f} |")
        else:
            out.append(f"| {r['file']} | {r['code']} | | | {r['error'][:110]} | | {r['wall']:.1f} |")
    codes = Counter(str(r["code"]) for r in rows)
    out.append("")
    out.append("Exit codes: " + ", ".join(f"{k}: {v}" for k, v in sorted(codes.items()))
               + f"; curves kept exact: {sum(r.get('kept', 0) for r in rows)} of "
               f"{sum(r.get('curves', 0) for r in rows)}.")
    return out


def _write_doc(lines, command):
    doc = ROOT / "docs" / "step-io.md"
    text = doc.read_text(encoding="utf-8")
    head = text.split(HEADING)[0].rstrip() + "\n\n"
    tail = text.split(HEADING, 1)[1] if HEADING in text else ""
    rest = tail[tail.find("\n## "):] if "\n## " in tail else ""
    env = f"{platform.node()} ({os.cpu_count()} cores, Python {platform.python_version()})"
    body = [HEADING, "", f"Produced by `{command}` on {env}, {time.strftime('%Y-%m-%d')}.", ""]
    doc.write_text(head + "\n".join(body + lines) + "\n" + rest, encoding="utf-8")


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--timeout", type=float, default=1800.0)
    p.add_argument("--only", nargs="*")
    p.add_argument("--write", action="store_true")
    args = p.parse_args(argv)
    with open(CORPUS / "MANIFEST.csv", newline="", encoding="utf-8") as fh:
        names = [r["file"] for r in csv.DictReader(fh)]
    names = args.only or names
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for name in names:
            rows.append(convert_one(name, tmp, args.timeout))
            print(json.dumps(rows[-1]), file=sys.stderr, flush=True)
            (Path(tmp) / "out.step").unlink(missing_ok=True)
    lines = table(rows)
    print("\n".join(lines))
    if args.write:
        _write_doc(lines, "python benchmarks/convert_corpus.py --write")
    return 0 if all(r["code"] in (0, 4) for r in rows) else 1


if __name__ == "__main__":
    sys.exit(main())
