"""The registry of per-file jobs a batch can run.

A job is ``job(input_path, output_path, options: dict, *, report_path=None,
plots_dir=None) -> dict``: it reads one STEP file, writes one STEP file, and returns a
JSON-able report whose ``report["summary"]`` holds the metrics a batch records
(:data:`wireframe_fair.batching.records.METRIC_KEYS`). Failures raise
:class:`~wireframe_fair.errors.WireframeFairError` subclasses. Jobs run inside the
isolated worker process (:mod:`wireframe_fair.batching.worker`), so they may import the STEP layer
and may crash without harming the batch.

* ``fair`` -- :func:`wireframe_fair.pipeline.fair_file.fair_file` (the product);
* ``convert`` -- read, fit B-splines, write (no fairing): the batch plumbing without
  the flows, useful to re-export a folder and to test the batch itself;
* ``selftest-fault`` -- **test only**, refused unless ``WIREFRAME_FAIR_SELFTEST=1``:
  injects a real fault (``segv``: the worker process kills itself with SIGSEGV;
  ``abort``: SIGABRT; ``hang``: sleeps forever; ``memory``: allocates until the memory
  limit; ``exit``: ``os._exit(3)``; ``disk-full``: the worker may write files of at
  most 16 kB (``RLIMIT_FSIZE``, ``SIGXFSZ`` ignored, so a write fails with ``EFBIG`` as
  on a full disk) and then runs the ``then`` job; ``slow``: sleeps
  ``options.get("sleep", 3)`` seconds, then runs it) for inputs whose file name is a
  key of ``options["faults"]`` and runs ``options.get("then", "convert")`` (with
  ``options.get("options", {})``) on all others. Faults may also be given as JSON in
  the environment variable ``WIREFRAME_FAIR_FAULTS`` (outside the options hash).
"""

from __future__ import annotations

import json
import os
import signal
import time

from ..errors import UsageError

__all__ = ["JOBS", "get_job", "available_jobs", "fair_job", "convert_job",
           "selftest_fault_job", "join_metrics"]


def fair_job(input_path, output_path, options, *, report_path=None, plots_dir=None) -> dict:
    """Fair one file with :func:`wireframe_fair.pipeline.fair_file.fair_file`, in this
    process alone (the batch spreads files over the cores, and a batch worker may not
    start processes of its own)."""
    from ..pipeline.fair_file import fair_file

    report = fair_file(input_path, output_path, dict(options), report_path=report_path,
                       plots_dir=plots_dir, workers=1)
    _ensure_report(report, report_path)
    return report


def convert_job(input_path, output_path, options, *, report_path=None, plots_dir=None) -> dict:
    """Read, fit every curve as a B-spline, write; the report times each stage.

    ``options`` may hold ``tolerance`` (model units; default ``TOL.fit`` x diagonal),
    ``degree``, ``keep_knots``, ``n_control``, ``fixed_every``, ``strict``, passed to
    :func:`wireframe_fair.fitting.fit.fit_wireframe`, and ``keep_going`` for the reader;
    ``max_deviation`` is the largest measured fit deviation over all curves,
    ``curves_kept_exact`` the number of curves written exactly as read (no fit matched them).
    """
    from ..fitting.fit import fit_wireframe
    from ..step import read_step, write_step

    t0 = time.perf_counter()
    wire = read_step(input_path, keep_going=bool(options.get("keep_going", False)),
                     codepage=options.get("codepage"))
    t1 = time.perf_counter()
    fitted, fits = fit_wireframe(wire, **_fit_kwargs(options))
    deviation = max((float(f.max_deviation) for f in fits), default=None)
    t2 = time.perf_counter()
    write_step(fitted, output_path)
    t3 = time.perf_counter()
    summary = {"curves": len(fitted.curves), **join_metrics(fitted),
               "max_deviation": deviation, "curves_kept_exact": sum(f.kept_exact for f in fits),
               "kept_exact_curves": [{"curve": c.label, "reason": f.reason}
                                     for c, f in zip(wire.curves, fits) if f.kept_exact],
               "read_seconds": t1 - t0, "fair_seconds": t2 - t1,
               "write_seconds": t3 - t2}
    report = {"job": "convert", "input": str(input_path), "output": str(output_path),
              "options": dict(options), "summary": summary}
    _ensure_report(report, report_path)
    return report


def join_metrics(wire) -> dict:
    """``joins`` (paired curve ends at shared vertices), ``g1_joins`` (those below the
    smooth-angle threshold) and ``max_g1_angle_deg`` (largest tangent angle among them)
    of :func:`wireframe_fair.model.graph.build_graph`."""
    from ..model.graph import build_graph

    if not wire.curves:
        return {"joins": 0, "g1_joins": 0, "max_g1_angle_deg": None}
    pairs = [j for j in build_graph(wire).joins if j.is_pair]
    smooth = [j.angle_deg for j in pairs if j.smooth]
    return {"joins": len(pairs), "g1_joins": len(smooth),
            "max_g1_angle_deg": max(smooth) if smooth else None}


def _fit_kwargs(options) -> dict:
    keys = ("tolerance", "degree", "keep_knots", "n_control", "fixed_every", "strict")
    return {k: options[k] for k in keys if k in options}


def _ensure_report(report: dict, report_path) -> None:
    if report_path and not os.path.exists(report_path):
        with open(report_path, "w", encoding="utf-8") as fh:
            json.dump(report, fh, indent=2, default=str)


# --------------------------------------------------------------------------- test only

_FAULTS = ("segv", "abort", "hang", "memory", "exit")


def selftest_fault_job(input_path, output_path, options, *, report_path=None,
                       plots_dir=None) -> dict:
    """Test only: inject the fault named for this file, else run the ``then`` job."""
    if os.environ.get("WIREFRAME_FAIR_SELFTEST") != "1":
        raise UsageError("job 'selftest-fault' is for the test suite only "
                         "(set WIREFRAME_FAIR_SELFTEST=1)")
    faults = {**dict(options.get("faults", {})), **json.loads(os.environ.get(FAULTS_ENV) or "{}")}
    fault = faults.get(os.path.basename(str(input_path)))
    if fault in _BEFORE:
        _BEFORE[fault](options)
        fault = None
    if fault is None:
        job = get_job(options.get("then", "convert"))
        return job(input_path, output_path, dict(options.get("options", {})),
                   report_path=report_path, plots_dir=plots_dir)
    _inject(fault)
    raise UsageError(f"unknown fault {fault!r}; expected one of {_FAULTS + tuple(_BEFORE)}")


#: faults also named in this environment variable (JSON), outside the options, so a
#: ``--resume`` run without it has the same options hash and skips the files that finished
FAULTS_ENV = "WIREFRAME_FAIR_FAULTS"
#: the largest file a ``disk-full`` worker may write (bytes)
DISK_FULL_BYTES = 16384


def _disk_full(options) -> None:
    """Files of this process and its children are limited to DISK_FULL_BYTES; the
    signal that would kill the writer is ignored, so its write fails (EFBIG) as it
    would on a full disk (ENOSPC)."""
    import resource

    signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
    resource.setrlimit(resource.RLIMIT_FSIZE, (DISK_FULL_BYTES, resource.RLIM_INFINITY))


def _slow(options) -> None:
    time.sleep(float(options.get("sleep", 3.0)))


#: faults that change the worker, then run the ``then`` job
_BEFORE = {"disk-full": _disk_full, "slow": _slow}


def _inject(fault: str) -> None:
    if fault == "segv":
        os.kill(os.getpid(), signal.SIGSEGV)
    elif fault == "abort":
        os.abort()
    elif fault == "hang":
        while True:
            time.sleep(3600)
    elif fault == "memory":  # address space (what RLIMIT_AS caps), no pages touched
        import numpy as np

        hog = []
        while True:
            hog.append(np.empty(64 << 20, dtype=np.uint8))
    elif fault == "exit":
        os._exit(3)


#: job name -> callable run in the worker process (see the module docstring).
JOBS = {"fair": fair_job, "convert": convert_job, "selftest-fault": selftest_fault_job}


def get_job(name: str):
    if name not in JOBS:
        raise UsageError(f"unknown job {name!r}; expected one of {sorted(JOBS)}")
    return JOBS[name]


def available_jobs() -> tuple[str, ...]:
    """User-facing jobs whose modules are importable here (test-only jobs excluded)."""
    import importlib.util

    need = {"fair": "wireframe_fair.pipeline.fairing", "convert": "wireframe_fair.fitting.fit"}
    return tuple(n for n, mod in need.items() if importlib.util.find_spec(mod) is not None)
