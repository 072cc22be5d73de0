"""Child-process side of the STEP layer.

Jobs run in forks of a multiprocessing forkserver that has OCP preloaded (or, by hand,
``python -m wireframe_fair.step._child JOB``). ``JOB`` is a pickle file ``{"op": "read", "path": ..., "out": ..., "memory_mb": ...}``.
The child limits its address space (``RLIMIT_AS``), runs the OCCT operation and pickles
the plain-data result to ``out``. A segfault or kill is seen by the parent as a
negative exit code; Python errors come back as data. OCCT's own console output goes to
/dev/null.
"""

from __future__ import annotations

import os
import pickle
import sys

__all__ = ["main", "run_in_child"]


def _limit_memory(memory_mb):
    if not memory_mb:
        return
    import resource
    limit = int(memory_mb) * 1024 * 1024
    soft, hard = resource.getrlimit(resource.RLIMIT_AS)
    if hard != resource.RLIM_INFINITY:  # a caller's cap (e.g. a batch worker) stays
        limit = min(limit, hard)
    resource.setrlimit(resource.RLIMIT_AS, (limit, hard))


def _is_memory(exc) -> bool:
    text = f"{type(exc).__name__} {exc}"
    return isinstance(exc, MemoryError) or any(
        w in text for w in ("map segment", "bad_alloc", "OutOfMemory", "Cannot allocate"))


def _operation(job: dict):
    op = job["op"]
    if op == "read":
        from ._ocp_read import read_plain
        return read_plain(job["path"], job.get("codepage", "UTF8"))
    raise ValueError(f"unknown child operation {op!r}")


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    with open(argv[0], "rb") as fh:
        job = pickle.load(fh)
    _limit_memory(job.get("memory_mb"))
    try:
        result = {"ok": True, "value": _operation(job)}
    except Exception as exc:  # reported to the parent as data, which raises its own type
        text = f"{type(exc).__name__}: {exc}"
        if job.get("memory_mb") and _is_memory(exc):
            text = f"memory limit of {job['memory_mb']} MB exceeded ({text[:120]})"
        result = {"ok": False, "error": text}
    tmp = job["out"] + ".part"
    with open(tmp, "wb") as fh:
        pickle.dump(result, fh, protocol=pickle.HIGHEST_PROTOCOL)
    os.replace(tmp, job["out"])
    return 0


_CONTEXT = None
#: exit code of a child that ran out of its address-space limit
MEMORY_EXIT = 99


def _forkserver():
    """A multiprocessing 'forkserver' context whose server has OCP imported once: each
    job is a fresh fork of that clean, single-threaded server (a crash kills only the
    fork), without paying the ~1.5 s OCP import per file."""
    global _CONTEXT
    if _CONTEXT is None:
        import multiprocessing as mp
        ctx = mp.get_context("forkserver")
        ctx.set_forkserver_preload(["wireframe_fair.step._ocp_read"])
        _CONTEXT = ctx
    return _CONTEXT


def _entry(job_path: str):
    """Forked child: OCCT's console output goes nowhere, the result to the job's file."""
    devnull = os.open(os.devnull, os.O_WRONLY)
    os.dup2(devnull, 1)
    try:
        code = main([job_path])
    except MemoryError:
        os._exit(MEMORY_EXIT)
    except BaseException:  # never a traceback from the library; the parent reports
        os._exit(1)
    os._exit(code)


#: a crash with the child's address space within this fraction of its limit is the limit's
MEMORY_MARGIN = 0.9


def death_reason(exitcode: int, job: dict, peak_mb: float) -> dict:
    """Why a child died without a result. OCCT does not always survive a failed
    allocation: under ``RLIMIT_AS`` it may segfault instead of raising, so a signal while
    the child's address space (sampled by the parent) was at its limit is reported as the
    memory limit, with the signal."""
    import signal
    limit = job.get("memory_mb")
    if exitcode < 0:
        name = signal.Signals(-exitcode).name
        if limit and peak_mb >= MEMORY_MARGIN * limit:
            return {"ok": False, "error": f"memory limit of {limit} MB exceeded (OCCT "
                                          f"crashed with {name} at {peak_mb:.0f} MB)"}
        hint = f" (memory limit {limit} MB)" if limit and name in ("SIGKILL", "SIGBUS") else ""
        return {"ok": False, "error": f"OCCT reader crashed ({name}){hint}"}
    if exitcode == MEMORY_EXIT:
        return {"ok": False, "error": f"memory limit of {job.get('memory_mb')} MB exceeded"}
    return {"ok": False, "error": f"reader process failed (exit {exitcode})"}


def _daemonic() -> bool:
    """Daemonic processes (e.g. pool workers) may not start multiprocessing children."""
    import multiprocessing as mp
    return bool(mp.current_process().daemon)


def _vm_mb(pid: int) -> float:
    """Address space (``VmSize``, what ``RLIMIT_AS`` limits) of a live process in MiB."""
    try:
        with open(f"/proc/{pid}/status") as fh:
            for line in fh:
                if line.startswith("VmSize:"):
                    return int(line.split()[1]) / 1024.0
    except (OSError, ValueError, IndexError):
        pass
    return 0.0


def _wait(pid: int, done, timeout: float, poll: float = 0.02):
    """Wait for ``done()`` up to ``timeout`` s, sampling the child's address space.
    Returns (finished, peak MiB)."""
    import time
    end, peak = time.monotonic() + timeout, 0.0
    while not done():
        peak = max(peak, _vm_mb(pid))
        if time.monotonic() >= end:
            return False, peak
        time.sleep(poll)
    return True, peak


def _run_fork(job_path: str, timeout: float):
    """(exit code, peak MiB) of a forkserver child; exit code None after killing it on
    timeout."""
    proc = _forkserver().Process(target=_entry, args=(job_path,), daemon=True)
    proc.start()
    finished, peak = _wait(proc.pid, lambda: not proc.is_alive(), timeout)
    if not finished:
        proc.kill()
        proc.join()
        return None, peak
    proc.join()
    return proc.exitcode, peak


def _run_subprocess(job_path: str, timeout: float):
    """(exit code, peak MiB) of ``python -m wireframe_fair.step._child JOB``; None on
    timeout."""
    import signal
    import subprocess
    cmd = [sys.executable, "-m", "wireframe_fair.step._child", job_path]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                            start_new_session=True)
    finished, peak = _wait(proc.pid, lambda: proc.poll() is not None, timeout)
    if not finished:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()
        return None, peak
    return proc.returncode, peak


def run_in_child(job: dict, timeout: float) -> dict:
    """Run ``job`` in a child process with a time limit (memory limit: in the child).

    Returns the child's result dict, or ``{"ok": False, "error": ...}`` naming the signal,
    the time limit or the exit code when the child died."""
    import tempfile

    with tempfile.TemporaryDirectory(prefix="wff-child-") as tmp:
        job = {**job, "out": os.path.join(tmp, "result.pkl")}
        job_path = os.path.join(tmp, "job.pkl")
        with open(job_path, "wb") as fh:
            pickle.dump(job, fh)
        exitcode, peak = (_run_subprocess if _daemonic() else _run_fork)(job_path, timeout)
        if exitcode is None:
            return {"ok": False, "error": f"reader timed out after {timeout:g} s (killed)"}
        if not os.path.exists(job["out"]):
            return death_reason(exitcode, job, peak)
        with open(job["out"], "rb") as fh:
            return pickle.load(fh)


if __name__ == "__main__":
    try:
        sys.exit(main())
    except MemoryError:
        os._exit(MEMORY_EXIT)
