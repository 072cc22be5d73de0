"""Independent per-curve work spread over processes, with the results of one process.

Each job is a pure function of its arguments (one curve's retouch, say), so running the
jobs in worker processes gives the same results, bit for bit, as running them here;
only the wall time changes. Starting workers and sending them the jobs has a cost of
its own, so few jobs stay in this process.
"""

from __future__ import annotations

import multiprocessing
import os
import sys
import threading
from concurrent.futures import ProcessPoolExecutor

__all__ = ["default_workers", "map_jobs", "MIN_JOBS", "MAX_DEFAULT_WORKERS"]

#: fewer jobs than this run in this process
MIN_JOBS = 8
#: the default number of workers is the usable cores, at most this many
MAX_DEFAULT_WORKERS = 8

_LIMITS = []  # the worker's BLAS thread limit, kept alive for its lifetime


def default_workers() -> int:
    """The cores this process may use (at most :data:`MAX_DEFAULT_WORKERS`)."""
    n = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)
    return max(1, min(n, MAX_DEFAULT_WORKERS))


def _start_worker():
    """One BLAS thread per worker, as in a run (``fairing.BLAS_THREADS``): the workers
    share the cores, and the systems are tiny. numpy's and scipy's BLAS are loaded first,
    so that the limit reaches both."""
    import numpy  # noqa: F401
    import scipy.linalg  # noqa: F401
    from threadpoolctl import threadpool_limits

    _LIMITS.append(threadpool_limits(limits=1, user_api="blas"))


def map_jobs(fn, jobs, workers: int, cost=None, tick=None) -> list:
    """``[fn(job) for job in jobs]``, in up to ``workers`` processes when there are at
    least :data:`MIN_JOBS` jobs, the costliest first (``cost(job)``, a guess: the last
    job handed out should be a short one). ``fn`` and the jobs must be picklable (``fn``
    a module-level function). ``tick(done, total)`` is called as each result arrives."""
    jobs = list(jobs)
    workers = min(int(workers), len(jobs))
    tick = tick or (lambda done, total: None)
    out = [None] * len(jobs)
    if workers <= 1 or len(jobs) < MIN_JOBS:
        for k, job in enumerate(jobs):
            out[k] = fn(job)
            tick(k + 1, len(jobs))
        return out
    order = sorted(range(len(jobs)), key=lambda k: -cost(jobs[k])) if cost else list(range(len(jobs)))
    ctx = _context()
    # a fork inherits this process's BLAS thread limit; a fresh interpreter sets its own
    start = None if ctx.get_start_method() == "fork" else _start_worker
    with ProcessPoolExecutor(max_workers=workers, mp_context=ctx, initializer=start) as pool:
        for done, (k, value) in enumerate(zip(order, pool.map(fn, [jobs[k] for k in order])), 1):
            out[k] = value
            tick(done, len(jobs))
    return out


def _context():
    """A fork of this process where that is safe (Linux, no other Python thread that
    could hold a lock at the fork): it starts in milliseconds with everything imported.
    Else a fresh interpreter per worker, which imports numpy and scipy itself (macOS's
    system libraries do not survive a fork)."""
    methods = multiprocessing.get_all_start_methods()
    if sys.platform.startswith("linux") and "fork" in methods and threading.active_count() == 1:
        return multiprocessing.get_context("fork")
    return multiprocessing.get_context("forkserver" if "forkserver" in methods else "spawn")
