"""Per-file entries, content hashes, resume sidecars, and the batch summary files.

An *entry* is one plain dict per input file (the rows of ``summary.json["files"]`` and of
``summary.csv``); its keys are :data:`ENTRY_KEYS`. ``status`` is ``ok``, ``failed`` or
``skipped``; failures carry ``error`` (one line) and ``exit_code`` (the code the single-file
command would have returned); skipped files carry ``reason`` (``'up to date'`` or
``'interrupted'``).

Resume: after a file succeeds, its entry is written next to its output as
``<name>.batch.json`` (the *sidecar*). A later ``--resume`` run skips the file when the
output and sidecar exist and the sidecar's ``input_sha256`` and ``options_hash`` equal the
current ones; the skipped entry keeps the recorded metrics.
"""

from __future__ import annotations

import csv
import hashlib
import io
import json
import os

from .. import files

__all__ = ["ENTRY_KEYS", "METRIC_KEYS", "new_entry", "sha256_file", "options_hash",
           "sidecar_path", "write_sidecar", "up_to_date", "totals", "write_json_atomic",
           "write_text_atomic", "summary_csv", "format_table"]

#: Metrics copied from a job report's ``summary`` into the entry.
METRIC_KEYS = ("curves", "g1_joins", "joins", "max_g1_angle_deg", "max_deviation",
               "curves_kept_exact", "read_seconds", "fair_seconds", "write_seconds")

ENTRY_KEYS = ("index", "input", "relative", "status", "error", "reason", "exit_code",
              "output", "report", *METRIC_KEYS, "seconds", "peak_rss_mb", "peak_vm_mb",
              "input_sha256",
              "options_hash")


def new_entry(index: int, input_path: str, relative: str, **values) -> dict:
    """An entry with every key of :data:`ENTRY_KEYS` (``None`` where unknown)."""
    entry = dict.fromkeys(ENTRY_KEYS)
    entry.update(index=int(index), input=input_path, relative=relative)
    unknown = set(values) - set(ENTRY_KEYS)
    if unknown:
        raise KeyError(f"unknown entry keys {sorted(unknown)}")
    entry.update(values)
    return entry


def sha256_file(path: str, chunk: int = 1 << 20) -> str:
    """Hex SHA-256 of the file's bytes."""
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(chunk), b""):
            h.update(block)
    return h.hexdigest()


def options_hash(job: str, options: dict) -> str:
    """Hex SHA-256 of ``{"job": job, "options": options}`` as canonical JSON
    (sorted keys, no whitespace), so equal options give equal hashes on any machine."""
    text = json.dumps({"job": job, "options": options}, sort_keys=True,
                      separators=(",", ":"), default=str)
    return hashlib.sha256(text.encode("utf-8")).hexdigest()


def sidecar_path(output_path: str) -> str:
    root, _ = os.path.splitext(output_path)
    return root + ".batch.json"


def write_sidecar(entry: dict) -> None:
    write_json_atomic(sidecar_path(entry["output"]), entry)


def up_to_date(output_path: str, input_sha256: str, opts_hash: str) -> dict | None:
    """The recorded entry when ``output_path`` is up to date, else ``None``."""
    side = sidecar_path(output_path)
    if not (os.path.isfile(output_path) and os.path.isfile(side)):
        return None
    try:
        with open(side, encoding="utf-8") as fh:
            rec = json.load(fh)
    except (OSError, ValueError):
        return None
    same = rec.get("input_sha256") == input_sha256 and rec.get("options_hash") == opts_hash
    return rec if same and rec.get("status") == "ok" else None


def totals(entries: list[dict]) -> dict:
    """Counts by status, summed curves and worker seconds, the slowest file."""
    count = {s: sum(e["status"] == s for e in entries) for s in ("ok", "failed", "skipped")}
    secs = [e["seconds"] or 0.0 for e in entries if e["status"] != "skipped"]
    slow = max((e for e in entries if e["seconds"] is not None and e["status"] != "skipped"),
               key=lambda e: e["seconds"], default=None)
    return {"files": len(entries), **count,
            "curves": int(sum(e["curves"] or 0 for e in entries if e["status"] != "failed")),
            "worker_seconds": round(float(sum(secs)), 3),
            "slowest": None if slow is None else slow["relative"]}


# --------------------------------------------------------------------------- files


def write_text_atomic(path: str, text: str) -> None:
    """Write ``text`` (UTF-8) whole or not at all (:mod:`..files`), creating the folder."""
    os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
    files.write_bytes_atomic(text.encode("utf-8"), path)


def write_json_atomic(path: str, value) -> None:
    write_text_atomic(path, json.dumps(value, indent=2, sort_keys=False, default=str) + "\n")


def summary_csv(entries: list[dict]) -> str:
    """The entries as CSV text, one row per file, columns :data:`ENTRY_KEYS`."""
    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=list(ENTRY_KEYS), extrasaction="ignore",
                            lineterminator="\n")
    writer.writeheader()
    for e in entries:
        writer.writerow({k: ("" if e.get(k) is None else e[k]) for k in ENTRY_KEYS})
    return buf.getvalue()


# --------------------------------------------------------------------------- table

_COLUMNS = (("file", 36), ("status", 7), ("curves", 6), ("joins", 5), ("maxG1deg", 8),
            ("maxdev", 9), ("secs", 6))


def format_table(summary: dict, width: int = 36) -> str:
    """A fixed-width text table of every file, its reason when not ok, then the totals."""
    head = "  ".join(f"{n:<{w}}" if i == 0 else f"{n:>{w}}"
                     for i, (n, w) in enumerate(_COLUMNS))
    lines = [head, "-" * len(head)]
    for e in summary["files"]:
        lines.append(_row(e, width))
        note = e.get("error") or (e.get("reason") if e["status"] == "skipped" else None)
        if note:
            lines.append(f"    {note}")
    t = summary["totals"]
    lines.append("-" * len(head))
    lines.append(f"{t['files']} files: {t['ok']} ok, {t['failed']} failed, "
                 f"{t['skipped']} skipped; {t['curves']} curves; "
                 f"wall {summary['wall_seconds']:.1f} s")
    return "\n".join(lines)


def _row(e: dict, width: int) -> str:
    name = e["relative"] if len(e["relative"]) <= width else "..." + e["relative"][-width + 3:]
    joins = e["g1_joins"] if e["g1_joins"] is not None else e["joins"]
    cells = [f"{name:<{width}}", f"{e['status']:>7}", _num(e["curves"], 6, "d"),
             _num(joins, 5, "d"), _num(e["max_g1_angle_deg"], 8, ".3f"),
             _num(e["max_deviation"], 9, ".2e"), _num(e["seconds"], 6, ".1f")]
    return "  ".join(cells)


def _num(v, w: int, fmt: str) -> str:
    if v is None:
        return f"{'-':>{w}}"
    return f"{(int(v) if fmt == 'd' else float(v)):>{w}{fmt}}"
