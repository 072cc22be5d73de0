"""Batch STEP-in/STEP-out: run one job (``fair`` by default) over many files.

``batch(inputs, outdir, ...)`` finds the STEP files named by ``inputs`` (files, folders,
globs), runs the job on each in its own worker process with time and memory limits
(:mod:`wireframe_fair.batching.worker`), locally or on Dask (:mod:`.batching.executors`), and
writes per file ``OUTDIR/<name>.step``, ``<name>.report.json`` and the resume sidecar
``<name>.batch.json``, and per batch ``summary.json`` and ``summary.csv``
(:mod:`.batching.records`). It returns the summary dict; it never prints -- progress
goes to the ``progress`` callback as :class:`wireframe_fair.pipeline.progress.ProgressEvent` values.

Determinism: every file is processed by a fresh process from the same inputs, with
single-threaded numerics and no state shared between files, so the geometry written does
not depend on ``jobs``, the executor or the order in which files finish; the summary lists
files in input order.

On ``KeyboardInterrupt`` running workers are killed, their staged outputs removed, the
summary written with what finished (the rest ``skipped`` with reason ``'interrupted'``),
and :class:`BatchInterrupted` (a ``KeyboardInterrupt`` carrying ``.summary``) is raised.
"""

from __future__ import annotations

import os
import shutil
import time
from datetime import datetime, timezone

from ..errors import UsageError, WriteFailed
from ..pipeline.progress import ProgressEvent
from . import records
from .discover import InputFile, find_inputs
from .executors import EXECUTORS, run_dask, run_local
from .jobs import JOBS

__all__ = ["batch", "BatchInterrupted", "DEFAULT_TIMEOUT_S", "DEFAULT_MEMORY_MB",
           "SUMMARY_SCHEMA", "normalize_options"]

#: Default wall-clock limit per file (seconds).
DEFAULT_TIMEOUT_S = 600.0
#: Default address-space limit per worker process (MiB); ``0``/``None`` = no limit.
DEFAULT_MEMORY_MB = 8192
SUMMARY_SCHEMA = "wireframe_fair.batch/1"
_STAGING = ".wf-staging"


class BatchInterrupted(KeyboardInterrupt):
    """Ctrl-C during a batch; ``summary`` is what was written to ``summary.json``."""

    def __init__(self, summary: dict):
        super().__init__("batch interrupted")
        self.summary = summary


def batch(inputs, outdir, *, options=None, job: str = "fair", jobs: int = 1,
          executor: str = "local", scheduler: str | None = None, resume: bool = False,
          recursive: bool = False, timeout: float | None = DEFAULT_TIMEOUT_S,
          memory_mb: float | None = DEFAULT_MEMORY_MB, plots: bool = False,
          progress=None) -> dict:
    """Run ``job`` on every STEP file of ``inputs``; write outputs and the summary.

    ``options`` is a dict or an object with ``to_dict()`` (``FairOptions``); ``timeout``
    is seconds of wall-clock time per file, ``memory_mb`` the worker's ``RLIMIT_AS`` in
    MiB (``None`` or ``0``: unlimited). Raises :class:`UsageError` for bad arguments or
    when no input is found. Returns the summary (see ``docs/batch.md``).
    """
    _validate(job, jobs, executor, scheduler, timeout, memory_mb)
    opts = normalize_options(job, options)
    outdir = os.path.abspath(os.fspath(outdir))
    files = find_inputs(inputs, recursive=recursive)
    ohash = records.options_hash(job, opts)
    head = _header(job, opts, ohash, outdir, jobs, executor, scheduler, timeout, memory_mb,
                   resume)
    entries, specs = _plan(files, outdir, job, opts, ohash, resume, plots, timeout, memory_mb)
    return _execute(head, entries, specs, jobs, executor, scheduler, progress)


def _validate(job, jobs, executor, scheduler, timeout, memory_mb) -> None:
    if job not in JOBS:
        raise UsageError(f"unknown job {job!r}; expected one of {sorted(JOBS)}")
    if int(jobs) != jobs or jobs < 1:
        raise UsageError(f"jobs must be a positive integer, got {jobs!r}")
    if executor not in EXECUTORS:
        raise UsageError(f"executor must be one of {EXECUTORS}, got {executor!r}")
    if scheduler is not None and executor != "dask":
        raise UsageError(f"a scheduler address ({scheduler}) needs executor 'dask'")
    if timeout is not None and not timeout > 0:
        raise UsageError(f"timeout must be > 0 seconds, got {timeout!r}")
    if memory_mb is not None and memory_mb < 0:
        raise UsageError(f"memory limit must be >= 0 MB, got {memory_mb!r}")


def normalize_options(job: str, options) -> dict:
    """Options as a plain dict; for ``fair`` canonicalised through ``FairOptions``
    (defaults filled in) when :mod:`wireframe_fair.pipeline.fairing` is available, so equal
    settings give equal option hashes however they were spelled."""
    if options is None:
        options = {}
    if hasattr(options, "to_dict"):
        return _no_glb(dict(options.to_dict()))
    if not isinstance(options, dict):
        raise UsageError(f"options must be a dict or FairOptions, got {type(options).__name__}")
    if job == "fair":
        try:
            from ..pipeline.options import FairOptions
        except ImportError:
            return _no_glb(dict(options))
        return _no_glb(dict(FairOptions.from_dict(dict(options)).to_dict()))
    return _no_glb(dict(options))


def _no_glb(options: dict) -> dict:
    """``glb`` names one output file: every job of a batch would overwrite it."""
    if options.get("glb") is not None:
        raise UsageError("glb (a glTF output file) applies to one 'fair' run, not to a batch")
    return options


def _header(job, opts, ohash, outdir, jobs, executor, scheduler, timeout, memory_mb,
            resume) -> dict:
    from .. import __version__

    return {"schema": SUMMARY_SCHEMA, "version": __version__, "job": job, "options": opts,
            "options_hash": ohash, "outdir": outdir, "executor": executor,
            "scheduler": scheduler, "jobs": int(jobs), "timeout_s": timeout,
            "memory_mb": memory_mb or None, "resume": bool(resume),
            "started": datetime.now(timezone.utc).isoformat(timespec="seconds")}


# --------------------------------------------------------------------------- planning


def _plan(files, outdir, job, opts, ohash, resume, plots, timeout, memory_mb):
    """Entries known before running (missing, up to date) and specs for the rest."""
    staging = os.path.join(outdir, _STAGING, str(os.getpid()))
    entries, specs = {}, []
    for index, f in enumerate(files):
        out = _outputs(outdir, f, plots)
        if not f.exists:
            entries[index] = records.new_entry(
                index, f.path, f.relative, status="failed", exit_code=3, options_hash=ohash,
                error=f"{f.path}: no such file")
            continue
        sha = records.sha256_file(f.path)
        recorded = records.up_to_date(out["output"], sha, ohash) if resume else None
        if recorded is not None:
            entries[index] = _skipped(recorded, index, f)
            continue
        specs.append({"index": index, "input": f.path, "relative": f.relative, "job": job,
                      "options": opts, "timeout": timeout, "memory_mb": memory_mb or None,
                      "input_sha256": sha, "options_hash": ohash, "staging_root": staging,
                      **out})
    return entries, specs


def _outputs(outdir: str, f: InputFile, plots: bool) -> dict:
    root = os.path.join(outdir, *f.stem.split("/"))
    return {"output": root + ".step", "report": root + ".report.json",
            "plots": root + ".plots" if plots else None}


def _skipped(recorded: dict, index: int, f: InputFile) -> dict:
    keep = {k: recorded.get(k) for k in records.ENTRY_KEYS
            if k not in ("index", "input", "relative", "status", "error", "reason")}
    keep["seconds"] = 0.0
    return records.new_entry(index, f.path, f.relative, status="skipped",
                             reason="up to date", **keep)


# --------------------------------------------------------------------------- running


def _execute(head, entries, specs, jobs, executor, scheduler, progress) -> dict:
    clock = _Clock(len(entries) + len(specs), progress)
    known, entries = entries, {}
    clock.emit("start", None, entries)
    for index in sorted(known):
        entries[index] = known[index]
        clock.emit("file", known[index], entries, worked=False)
    finished: dict = {}  # files published before an interrupt, yielded or not
    runner = (run_local(specs, jobs, finished) if executor == "local"
              else run_dask(specs, jobs, scheduler, finished))
    try:
        for spec, entry in runner:
            entries[spec["index"]] = entry
            clock.emit("file", entry, entries)
    except KeyboardInterrupt:
        runner.close()  # kills workers, waits for threads still publishing
        for index, entry in finished.items():
            entries.setdefault(index, entry)
        summary = _finish(head, entries, specs, clock, interrupted=True)
        raise BatchInterrupted(summary) from None
    summary = _finish(head, entries, specs, clock, interrupted=False)
    clock.emit("end", None, entries)
    return summary


def _finish(head, entries, specs, clock, interrupted: bool) -> dict:
    for s in specs:
        if s["index"] not in entries:
            entries[s["index"]] = records.new_entry(
                s["index"], s["input"], s["relative"], status="skipped", reason="interrupted",
                input_sha256=s["input_sha256"], options_hash=s["options_hash"])
    files = [entries[i] for i in sorted(entries)]
    summary = {**head, "interrupted": interrupted, "wall_seconds": round(clock.elapsed(), 3),
               "totals": records.totals(files), "files": files}
    outdir = head["outdir"]
    _clean_staging(outdir, specs)
    try:
        records.write_json_atomic(os.path.join(outdir, "summary.json"), summary)
        records.write_text_atomic(os.path.join(outdir, "summary.csv"), records.summary_csv(files))
    except OSError as exc:  # each finished file has its outputs and sidecar already
        raise WriteFailed(f"cannot write the batch summary: {exc.strerror or exc} "
                          "(--resume skips the files that finished)", path=outdir) from exc
    return summary


def _clean_staging(outdir: str, specs) -> None:
    if specs:
        shutil.rmtree(specs[0]["staging_root"], ignore_errors=True)
    try:
        os.rmdir(os.path.join(outdir, _STAGING))
    except OSError:
        pass


class _Clock:
    """Counts and timing for progress events."""

    def __init__(self, total: int, progress):
        self.total, self.progress, self.t0 = total, progress, time.perf_counter()
        self.worked = 0

    def elapsed(self) -> float:
        return time.perf_counter() - self.t0

    def emit(self, kind: str, entry, entries: dict, worked: bool = True) -> None:
        self.worked += int(kind == "file" and worked)
        if self.progress is None:
            return
        count = {s: sum(e["status"] == s for e in entries.values())
                 for s in ("ok", "failed", "skipped")}
        self.progress(ProgressEvent(kind=kind, total=self.total, done=len(entries),
                                    elapsed=self.elapsed(), worked=self.worked, entry=entry,
                                    **count))
