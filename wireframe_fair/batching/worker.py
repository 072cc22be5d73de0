"""The isolated per-file worker: one fresh process per input file, with limits.

Parent side, :func:`run_isolated` (runs in a batch thread or on a Dask worker):

1. writes the task spec to a private staging folder ``<outdir>/.staging/<index>-<pid>/``;
2. starts ``python -m wireframe_fair.batching.worker SPEC`` in its own session (so a terminal
   Ctrl-C reaches only the batch, which then kills the workers);
3. waits at most ``timeout`` seconds of wall-clock time, then kills the worker's process
   group (a hang fails that file: ``time limit of T s exceeded``);
4. a worker that dies from a signal fails its file (``worker crashed: SIGSEGV``; with a
   memory limit the reason says the limit may be the cause);
5. on success moves the staged outputs into place with ``os.replace`` (atomic on one file
   system), writes the resume sidecar, and removes the staging folder -- so an
   interrupted or failed file leaves nothing partial behind; a publication that fails
   (the disk filled up, the folder became read-only) removes what it moved and fails
   that file (``cannot publish the outputs: ...``, exit code 5).

Child side, :func:`main`: asks the kernel to kill it if its parent dies
(``PR_SET_PDEATHSIG``), caps its address space with ``RLIMIT_AS = memory_mb`` MiB, runs the
job, stops the processes the job left running, and writes a small result JSON (with the
worker's peak resident and address-space sizes). ``MemoryError`` becomes ``memory limit
of M MB exceeded``; a :class:`~wireframe_fair.errors.WireframeFairError` keeps its
one-line message and exit code; anything else is an internal error of that file.
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import threading
import time

__all__ = ["run_isolated", "ProcessRegistry", "main", "WORKER_ENV"]

#: Environment for workers: single-threaded numerics (parallelism is per file, and
#: results do not depend on thread counts), fixed hashing, no display.
WORKER_ENV = {"OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1",
              "PYTHONHASHSEED": "0", "MPLBACKEND": "Agg"}


class ProcessRegistry:
    """Running worker processes of one batch, so an interrupt can kill them all."""

    def __init__(self):
        self._lock = threading.Lock()
        self._procs: dict[int, subprocess.Popen] = {}
        self.cancelled = False

    def add(self, proc) -> bool:
        with self._lock:
            if self.cancelled:
                return False
            self._procs[proc.pid] = proc
            return True

    def remove(self, proc) -> None:
        with self._lock:
            self._procs.pop(proc.pid, None)

    def cancel(self) -> None:
        """Stop accepting work and kill every running worker's process group."""
        with self._lock:
            self.cancelled = True
            procs = list(self._procs.values())
        for proc in procs:
            _kill_group(proc)


# --------------------------------------------------------------------------- parent


def run_isolated(spec: dict, registry: ProcessRegistry | None = None) -> dict:
    """Run ``spec["job"]`` on one file in a fresh process; return the file's entry.

    ``spec`` keys: ``index, input, relative, output, report, plots, job, options, timeout,
    memory_mb, input_sha256, options_hash, staging_root``. Never raises for faults of
    the file; they are in the entry (``status='failed'``, ``error``).
    """
    from .records import new_entry, write_sidecar

    started = time.perf_counter()
    base = {k: spec[k] for k in ("input_sha256", "options_hash")}
    base.update(output=spec["output"], report=spec["report"])
    try:
        stage = _make_stage(spec)
    except OSError as exc:  # the output folder is read-only or full
        return new_entry(spec["index"], spec["input"], spec["relative"], status="failed",
                         exit_code=5, seconds=round(time.perf_counter() - started, 3),
                         error=f"{spec['output']}: cannot stage the outputs: "
                               f"{exc.strerror or exc}", **{k: spec[k] for k in
                                                            ("input_sha256", "options_hash")})
    try:
        outcome = _run_child(spec, stage, registry)
        secs = round(time.perf_counter() - started, 3)
        entry = new_entry(spec["index"], spec["input"], spec["relative"], seconds=secs,
                          **base, **outcome)
        if entry["status"] == "ok":
            try:
                _publish(spec, stage)
                write_sidecar(entry)
            except OSError as exc:  # the disk filled up or the folder became read-only
                _unpublish(spec)
                entry.update(status="failed", exit_code=5, output=None, report=None,
                             error=f"{spec['output']}: cannot publish the outputs: "
                                   f"{exc.strerror or exc}")
        else:
            entry.update(output=None, report=None, error=_unstage(entry["error"], spec, stage))
        return entry
    finally:
        shutil.rmtree(stage, ignore_errors=True)


def _unstage(text, spec: dict, stage: str):
    """Name the final output in messages instead of its staging copy."""
    if not text:
        return text
    return text.replace(os.path.join(stage, os.path.basename(spec["output"])), spec["output"])


def _make_stage(spec: dict) -> str:
    stage = os.path.join(spec["staging_root"], f"{spec['index']:05d}-{os.getpid()}-"
                                               f"{threading.get_ident() % 100000}")
    shutil.rmtree(stage, ignore_errors=True)
    os.makedirs(stage)
    return stage


def _staged(spec: dict, stage: str) -> dict:
    names = {"output": os.path.basename(spec["output"]),
             "report": os.path.basename(spec["report"])}
    out = {k: os.path.join(stage, v) for k, v in names.items()}
    out["plots"] = os.path.join(stage, "plots") if spec.get("plots") else None
    out["result"] = os.path.join(stage, "result.json")
    out["log"] = os.path.join(stage, "worker.log")
    return out


def _run_child(spec: dict, stage: str, registry) -> dict:
    paths = _staged(spec, stage)
    spec_path = os.path.join(stage, "spec.json")
    with open(spec_path, "w", encoding="utf-8") as fh:
        json.dump({**spec, "staged": paths}, fh)
    env = {**os.environ, **WORKER_ENV}
    with open(paths["log"], "wb") as log:
        proc = subprocess.Popen([sys.executable, "-m", "wireframe_fair.batching.worker", spec_path],
                                stdin=subprocess.DEVNULL, stdout=log, stderr=log, env=env,
                                start_new_session=True, cwd=stage)
    if registry is not None and not registry.add(proc):
        _kill_group(proc)
        return {"status": "skipped", "reason": "interrupted"}
    try:
        return _wait(proc, spec, paths, registry)
    finally:
        if registry is not None:
            registry.remove(proc)


def _wait(proc, spec: dict, paths: dict, registry) -> dict:
    timeout = spec.get("timeout")
    try:
        code = proc.wait(timeout=timeout)
    except subprocess.TimeoutExpired:
        _kill_group(proc)
        proc.wait()
        return _failed(f"time limit of {timeout:g} s exceeded; worker killed", 3)
    if registry is not None and registry.cancelled:
        return {"status": "skipped", "reason": "interrupted"}
    result = _read_result(paths["result"])
    if code < 0:
        return _failed(_crash_message(-code, spec, paths["log"]), 3)
    if result is None:
        return _failed(f"worker exited with code {code} without a result"
                       f"{_log_tail(paths['log'])}", 3)
    return result


def _failed(message: str, exit_code: int) -> dict:
    return {"status": "failed", "error": message, "exit_code": exit_code}


def _crash_message(signum: int, spec: dict, log_path: str) -> str:
    try:
        name = signal.Signals(signum).name
    except ValueError:
        name = f"signal {signum}"
    text = f"worker crashed: {name}"
    if spec.get("memory_mb"):
        text += f" (the memory limit of {spec['memory_mb']:g} MB may be the cause)" \
            if signum in (signal.SIGKILL, signal.SIGABRT) else ""
    return text + _log_tail(log_path)


def _log_tail(log_path: str) -> str:
    try:
        with open(log_path, "rb") as fh:
            fh.seek(0, os.SEEK_END)
            fh.seek(max(0, fh.tell() - 2000))
            lines = [ln.strip() for ln in fh.read().decode("utf-8", "replace").splitlines()]
    except OSError:
        return ""
    lines = [ln for ln in lines if ln]
    return f"; last output: {lines[-1][:200]}" if lines else ""


def _read_result(path: str):
    try:
        with open(path, encoding="utf-8") as fh:
            return json.load(fh)
    except (OSError, ValueError):
        return None


def _kill_group(proc, grace: float = 10.0) -> None:
    """SIGKILL the worker's process group and every descendant (the STEP layer may run
    OCCT in a grandchild with a session of its own), then wait until they are gone: a
    killed process with gigabytes mapped takes a while to exit, and a batch that returns
    from Ctrl-C must leave none of its processes behind."""
    victims = _processes(proc.pid)
    for pid in [p.pid for p in victims] or [proc.pid]:
        for kill in (os.killpg, os.kill):
            try:
                kill(pid, signal.SIGKILL)
            except (ProcessLookupError, PermissionError, OSError):
                pass
    _wait_gone(victims, grace)


def _processes(pid: int) -> list:
    """The descendants of process ``pid``, then the process (empty once it is gone)."""
    import psutil

    try:
        root = psutil.Process(pid)
        return [*root.children(recursive=True), root]
    except psutil.Error:
        return []


def _wait_gone(processes: list, grace: float) -> None:
    """Wait up to ``grace`` s until none of ``processes`` runs (a zombie has exited; only
    its parent's wait is left, which is not ours to do)."""
    import psutil

    end = time.monotonic() + grace
    for process in processes:
        try:
            while (process.is_running() and process.status() != psutil.STATUS_ZOMBIE
                   and time.monotonic() < end):
                time.sleep(0.02)
        except psutil.Error:  # gone
            continue


def _unpublish(spec: dict) -> None:
    """Remove what a failed publication may have moved into place (no partial output:
    a file is complete with its report and sidecar, or absent)."""
    from .records import sidecar_path

    for path in (spec["output"], spec["report"], sidecar_path(spec["output"])):
        try:
            os.unlink(path)
        except OSError:
            pass


def _publish(spec: dict, stage: str) -> None:
    """Move staged outputs to their final names (report first, STEP file last)."""
    paths = _staged(spec, stage)
    os.makedirs(os.path.dirname(spec["output"]), exist_ok=True)
    if os.path.exists(paths["report"]):
        os.replace(paths["report"], spec["report"])
    if paths["plots"] and os.path.isdir(paths["plots"]):
        target = spec["plots"]
        shutil.rmtree(target, ignore_errors=True)
        os.makedirs(os.path.dirname(target), exist_ok=True)
        os.replace(paths["plots"], target)
    os.replace(paths["output"], spec["output"])


# --------------------------------------------------------------------------- child


def main(argv=None) -> int:
    """Worker process entry: ``python -m wireframe_fair.batching.worker SPEC.json``."""
    argv = sys.argv[1:] if argv is None else argv
    with open(argv[0], encoding="utf-8") as fh:
        spec = json.load(fh)
    _die_with_parent()
    _limit_memory(spec.get("memory_mb"))
    result = _run_job(spec)
    _stop_children()
    result["peak_rss_mb"], result["peak_vm_mb"] = _peak_rss_mb(), _peak_vm_mb()
    tmp = spec["staged"]["result"] + ".tmp"
    with open(tmp, "w", encoding="utf-8") as fh:
        json.dump(result, fh, default=_json_default)
    os.replace(tmp, spec["staged"]["result"])
    return 0


def _run_job(spec: dict) -> dict:
    from .jobs import get_job
    from .records import METRIC_KEYS
    from ..errors import WireframeFairError

    staged = spec["staged"]
    try:
        job = get_job(spec["job"])
        report = job(spec["input"], staged["output"], spec["options"],
                     report_path=staged["report"], plots_dir=staged["plots"])
    except MemoryError:
        return _failed(f"memory limit of {spec.get('memory_mb')} MB exceeded (MemoryError)", 3)
    except WireframeFairError as exc:
        exc.path = exc.path or spec["input"]
        return _failed(exc.one_line(), exc.exit_code)
    except Exception as exc:  # a bug or an unexpected library error: fail this file only
        return _failed(f"internal error: {type(exc).__name__}: {exc}", 1)
    if not os.path.isfile(staged["output"]):
        return _failed(f"job {spec['job']!r} wrote no output file", 5)
    summary = dict(report.get("summary", {}))
    if summary.get("joins") is None and summary.get("g1_joins") is not None:
        summary["joins"] = summary["g1_joins"]
    return {"status": "ok", "exit_code": 0, **{k: summary.get(k) for k in METRIC_KEYS}}


def _json_default(value):
    try:
        return float(value)
    except (TypeError, ValueError):
        return str(value)


def _stop_children(grace: float = 10.0) -> None:
    """Kill what the job left running (the STEP reader's fork server and its resource
    tracker) and wait for it: left alone they outlive the worker while they shut down."""
    import psutil

    children = psutil.Process().children(recursive=True)
    for child in children:
        try:
            child.kill()
        except psutil.Error:
            pass
    _wait_gone(children, grace)  # a grandchild's zombie is not ours to reap
    for child in children:
        try:
            os.waitpid(child.pid, os.WNOHANG)
        except ChildProcessError:
            pass


def _die_with_parent() -> None:
    """Linux: SIGKILL this process when the thread that started it exits."""
    try:
        import ctypes

        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(1, int(signal.SIGKILL), 0, 0, 0)  # PR_SET_PDEATHSIG
    except (OSError, AttributeError):
        return
    if os.getppid() == 1:
        os._exit(1)


def _limit_memory(memory_mb) -> None:
    """Soft ``RLIMIT_AS`` of ``memory_mb`` MiB. The hard limit is left alone because the
    STEP reader's own child process sets its limit itself (``setrlimit`` cannot raise a
    soft limit above the hard one, so a lowered hard limit would make every read fail)."""
    if not memory_mb:
        return
    import resource

    limit = int(float(memory_mb) * 1024 * 1024)
    _, hard = resource.getrlimit(resource.RLIMIT_AS)
    if hard != resource.RLIM_INFINITY:
        limit = min(limit, hard)
    resource.setrlimit(resource.RLIMIT_AS, (limit, hard))


def _peak_rss_mb() -> float:
    import resource

    return round(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0, 1)


def _peak_vm_mb() -> float | None:
    """Peak address space (``VmPeak``, what ``RLIMIT_AS`` limits) in MiB."""
    try:
        with open("/proc/self/status", encoding="ascii") as fh:
            for line in fh:
                if line.startswith("VmPeak:"):
                    return round(int(line.split()[1]) / 1024.0, 1)
    except OSError:
        pass
    return None


if __name__ == "__main__":
    sys.exit(main())
