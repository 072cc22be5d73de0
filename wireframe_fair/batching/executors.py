"""Executors: run :func:`wireframe_fair.batching.worker.run_isolated` over task specs.

Both yield ``(spec, entry)`` as files finish (completion order; the batch re-orders by
index). Each file always gets its own worker process with its limits:

* ``local`` -- ``jobs`` threads in this process, each starting and supervising one worker
  process at a time (the threads only wait; the work is in the processes);
* ``dask`` -- the same call submitted as a task to a ``dask.distributed`` cluster (an
  existing scheduler address, or a ``LocalCluster`` with ``n_workers=jobs``,
  ``processes=True``, ``threads_per_worker=1`` and no dashboard, closed at the end). The
  output folder must be visible to the Dask workers under the same path.

On ``KeyboardInterrupt`` both kill every running worker process, drop queued work, and
re-raise; the caller marks unfinished files as interrupted. A file that finished (its
outputs published) but was not yet yielded when the interrupt came is put in
``finished`` (index -> entry), so the caller can still record it as done.
"""

from __future__ import annotations

import concurrent.futures as cf

from ..errors import UsageError
from .worker import ProcessRegistry, run_isolated

__all__ = ["EXECUTORS", "run_local", "run_dask"]

EXECUTORS = ("local", "dask")


def run_local(specs, jobs: int, finished: dict | None = None):
    """Yield ``(spec, entry)`` running ``jobs`` isolated workers at a time."""
    registry = ProcessRegistry()
    finished = {} if finished is None else finished

    def work(spec):
        entry = run_isolated(spec, registry)
        if entry["status"] == "ok":  # published: survives an interrupt from here on
            finished[spec["index"]] = entry
        return entry

    pool = cf.ThreadPoolExecutor(max_workers=jobs, thread_name_prefix="wf-batch")
    futures = {pool.submit(work, s): s for s in specs}
    pending = set(futures)
    try:
        while pending:
            done, pending = cf.wait(pending, timeout=0.25, return_when=cf.FIRST_COMPLETED)
            for fut in sorted(done, key=lambda f: futures[f]["index"]):
                yield futures[fut], _entry_of(fut, futures[fut])
    except BaseException:
        registry.cancel()
        for fut in pending:
            fut.cancel()
        raise
    finally:
        pool.shutdown(wait=True, cancel_futures=True)


def run_dask(specs, jobs: int, scheduler: str | None = None, finished: dict | None = None):
    """Yield ``(spec, entry)`` from a Dask cluster (see the module docstring)."""
    try:
        from distributed import Client, LocalCluster, as_completed
    except ImportError as exc:  # pragma: no cover - dask is an optional extra
        raise UsageError("--executor dask needs dask.distributed "
                         "(pip install 'wireframe_fair[dask]')") from exc
    cluster = None
    if scheduler is None:
        cluster = LocalCluster(n_workers=jobs, processes=True, threads_per_worker=1,
                               dashboard_address=None)
    try:
        client = _connect(Client, scheduler or cluster)
        try:
            yield from _dask_results(client, as_completed, specs,
                                     {} if finished is None else finished)
        finally:
            client.close()
    finally:
        if cluster is not None:
            cluster.close()


def _connect(client_cls, address):
    try:
        return client_cls(address, timeout="30s")
    except (OSError, TimeoutError) as exc:
        raise UsageError(f"cannot reach the Dask scheduler at {address}: {exc}") from exc


def _dask_results(client, as_completed, specs, finished: dict):
    futures = {}
    for s in specs:
        fut = client.submit(run_isolated, s, pure=False, retries=0,
                            key=f"wireframe-fair-{s['options_hash'][:8]}-{s['index']:05d}-"
                                f"{s['input_sha256'][:8]}")
        futures[fut.key] = (fut, s)
    try:
        for fut in as_completed([f for f, _ in futures.values()]):
            spec = futures[fut.key][1]
            yield spec, _entry_of(fut, spec)
    except BaseException:
        for fut, spec in futures.values():
            if fut.status == "finished":
                entry = _entry_of(fut, spec)
                if entry["status"] == "ok":
                    finished[spec["index"]] = entry
        client.cancel([f for f, _ in futures.values()], force=True)
        raise


def _entry_of(fut, spec) -> dict:
    """The finished future's entry; an executor-level failure fails that file only."""
    from .records import new_entry

    try:
        return fut.result()
    except Exception as exc:  # e.g. a Dask worker lost while running the task
        return new_entry(spec["index"], spec["input"], spec["relative"], status="failed",
                         error=f"executor error: {type(exc).__name__}: {exc}", exit_code=1,
                         input_sha256=spec["input_sha256"], options_hash=spec["options_hash"])
