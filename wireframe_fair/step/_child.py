"""Child-process side of the STEP layer: ``python -m wireframe_fair.step._child JOB``.

``JOB`` is a pickle file ``{"op": "read", "path": ..., "out": ..., "memory_mb": ...}``.
The child limits its address space (``RLIMIT_AS``), runs the OCCT operation and pickles
the plain-data result to ``out``. A segfault or kill is seen by the parent as a
negative return code; Python errors as return code 1 with the last stderr line.
OCCT's own console chatter goes to this process's stdout, which the parent discards.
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
    resource.setrlimit(resource.RLIMIT_AS, (limit, limit))


def _is_memory(exc) -> bool:
    text = f"{type(exc).__name__} {exc}"
    return isinstance(exc, MemoryError) or any(
        w in text for w in ("map segment", "bad_alloc", "OutOfMemory", "Cannot allocate"))


def _operation(job: dict):
    op = job["op"]
    if op == "read":
        from ._ocp_read import read_plain
        return read_plain(job["path"])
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


def run_in_child(job: dict, timeout: float) -> dict:
    """Run ``job`` in a fresh interpreter with a time limit.

    Returns the child's result dict, or ``{"ok": False, "error": ...}`` naming the signal,
    the time limit or the exit code when the child died."""
    import signal
    import subprocess
    import tempfile

    with tempfile.TemporaryDirectory(prefix="wff-child-") as tmp:
        job = {**job, "out": os.path.join(tmp, "result.pkl")}
        job_path = os.path.join(tmp, "job.pkl")
        with open(job_path, "wb") as fh:
            pickle.dump(job, fh)
        cmd = [sys.executable, "-m", "wireframe_fair.step._child", job_path]
        proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                                start_new_session=True)
        try:
            _, err = proc.communicate(timeout=timeout)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.communicate()
            return {"ok": False, "error": f"reader timed out after {timeout:g} s (killed)"}
        if proc.returncode < 0:
            name = signal.Signals(-proc.returncode).name
            return {"ok": False, "error": f"OCCT reader crashed ({name})"}
        if not os.path.exists(job["out"]):
            last = err.decode("utf-8", "replace").strip().splitlines()[-1:] or [""]
            return {"ok": False, "error": f"reader process failed (exit {proc.returncode}): "
                                          f"{last[0][:200]}"}
        with open(job["out"], "rb") as fh:
            return pickle.load(fh)


if __name__ == "__main__":
    sys.exit(main())
