"""Faults in batch (issue 15): out of disk space while writing, an output folder that is
read-only, a worker killed by a signal, a file deleted while queued. Each file ends
``failed`` with its reason, no partial output is left, and a ``--resume`` run (same
options: the faults come from ``WIREFRAME_FAIR_FAULTS``, outside the options hash)
completes the rest and skips what finished.

Real faults: a file size limit (``RLIMIT_FSIZE``, works without root) and, as root, a
real full tmpfs and a tmpfs remounted read-only; a real SIGKILL sent to the worker
process from outside; a real ``os.unlink`` of a queued input.
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import threading
import time
from pathlib import Path

import pytest
from conftest import corpus_dir

from wireframe_fair.batching.api import batch
from wireframe_fair.batching.jobs import FAULTS_ENV

SMALL = ("pythonocc/splinecage.stp", "analysissitus/ubend2.stp")


def _inputs(tmp_path, names) -> Path:
    src = tmp_path / "in"
    src.mkdir()
    for name, corpus_name in zip(names, SMALL * len(names)):
        shutil.copy(corpus_dir() / corpus_name, src / name)
    return src


def _by_name(summary) -> dict:
    return {e["relative"]: e for e in summary["files"]}


def _nothing_partial(outdir: Path, failed) -> None:
    for name in failed:
        stem = Path(name).stem
        assert not list(outdir.glob(f"{stem}.*")), sorted(p.name for p in outdir.glob(f"{stem}.*"))
    assert not [p for p in outdir.rglob("*") if p.name.endswith(".tmp") or p.name == ".wf-staging"]


def _run(src, out, **kw):
    return batch([src], out, job="selftest-fault", options={"then": "convert"}, **kw)


@pytest.fixture
def faults(monkeypatch):
    monkeypatch.setenv("WIREFRAME_FAIR_SELFTEST", "1")

    def set_faults(mapping):
        if mapping:
            monkeypatch.setenv(FAULTS_ENV, json.dumps(mapping))
        else:
            monkeypatch.delenv(FAULTS_ENV, raising=False)
    return set_faults


def _resume_completes(src, out, names, done):
    s = _run(src, out, resume=True)
    e = _by_name(s)
    for n in names:
        assert e[n]["status"] == ("skipped" if n in done else "ok"), e[n]
        assert (out / (Path(n).stem + ".step")).is_file()
    assert s["totals"]["failed"] == 0


@pytest.mark.corpus
def test_disk_full_while_writing(tmp_path, faults):
    """The worker may write files of 16 kB only (the STEP output is larger): the write
    fails as on a full disk; that file fails with exit 5 and its reason, the other
    completes, nothing partial is left; the resume completes it."""
    src, out = _inputs(tmp_path, ("full.stp", "good.stp")), tmp_path / "out"
    faults({"full.stp": "disk-full"})
    e = _by_name(_run(src, out))
    assert e["good.stp"]["status"] == "ok"
    assert e["full.stp"]["status"] == "failed" and e["full.stp"]["exit_code"] == 5
    assert e["full.stp"]["error"].endswith("full.step: cannot write: File too large"), e["full.stp"]["error"]
    _nothing_partial(out, ["full.stp"])
    faults({})
    _resume_completes(src, out, ["full.stp", "good.stp"], done={"good.stp"})


def _mount_tmpfs(path: Path, size: str) -> bool:
    path.mkdir(parents=True, exist_ok=True)
    if os.geteuid() != 0:
        return False
    return subprocess.run(["mount", "-t", "tmpfs", "-o", f"size={size}", "tmpfs", str(path)],
                          capture_output=True).returncode == 0


def _umount(path: Path) -> None:
    for _ in range(40):  # a worker's reader child may hold the folder for a moment
        if subprocess.run(["umount", str(path)], capture_output=True).returncode == 0:
            return
        time.sleep(0.25)


@pytest.mark.corpus
def test_a_real_full_disk(tmp_path, faults):
    """As root: a 48 kB tmpfs as the output folder. Every file fails with "No space left
    on device" and leaves nothing behind."""
    mnt = tmp_path / "small"
    if not _mount_tmpfs(mnt, "48k"):
        pytest.skip("mounting a tmpfs needs root (the RLIMIT_FSIZE test covers the rest)")
    try:
        src = _inputs(tmp_path, ("a.stp", "b.stp"))
        s = _run(src, mnt / "out")
        for e in s["files"]:
            assert e["status"] == "failed" and e["exit_code"] == 5, e
            assert "No space left on device" in e["error"], e["error"]
        _nothing_partial(mnt / "out", ["a.stp", "b.stp"])
    finally:
        _umount(mnt)


def _make_read_only(path: Path) -> bool:
    """chmod for an ordinary user; as root (who ignores modes) a tmpfs remounted ro."""
    if os.geteuid() != 0:
        for p in [path, *path.rglob("*")]:
            if p.is_dir():
                p.chmod(0o555)
        return True
    for _ in range(40):
        if subprocess.run(["mount", "-o", "remount,ro", str(path)], capture_output=True).returncode == 0:
            return True
        time.sleep(0.25)
    return False


def _make_writable(path: Path) -> None:
    if os.geteuid() != 0:
        for p in [path, *path.rglob("*")]:
            if p.is_dir():
                p.chmod(0o755)
    else:
        subprocess.run(["mount", "-o", "remount,rw", str(path)], check=True)


@pytest.mark.corpus
def test_output_folder_becomes_read_only(tmp_path, faults):
    """A first run writes a.stp; then the output folder becomes read-only: b.stp fails
    with its reason (exit 5), a.stp is still up to date; writable again, the resume
    completes b.stp."""
    out = tmp_path / "out"
    if os.geteuid() == 0 and not _mount_tmpfs(out, "64m"):
        pytest.skip("as root a read-only folder needs a tmpfs mount")
    try:
        src = _inputs(tmp_path, ("a.stp", "b.stp"))
        first = tmp_path / "first"
        first.mkdir()
        shutil.copy(src / "a.stp", first / "a.stp")
        assert _run(first, out)["files"][0]["status"] == "ok"
        if not _make_read_only(out):
            pytest.skip("could not remount the folder read-only")
        try:
            s = batch([src], out, job="selftest-fault", options={"then": "convert"}, resume=True)
        except Exception as exc:  # the summary cannot be written there: one clear error
            assert "cannot write the batch summary" in str(exc)
            s = None
        if s is not None:
            e = _by_name(s)
            assert e["a.stp"]["status"] == "skipped"
            assert e["b.stp"]["status"] == "failed" and e["b.stp"]["exit_code"] == 5
            assert any(w in e["b.stp"]["error"] for w in ("Read-only file system", "Permission denied"))
        assert not (out / "b.step").exists()
        _make_writable(out)
        _nothing_partial(out, ["b.stp"])
        _resume_completes(src, out, ["a.stp", "b.stp"], done={"a.stp"})
    finally:
        if os.geteuid() == 0:
            _umount(out)


def _when_worker_runs(action, timeout=120.0):
    """Call ``action(pid)`` once a batch worker process of this test runs."""
    import psutil

    def watch():
        t0 = time.monotonic()
        while time.monotonic() - t0 < timeout:
            for p in psutil.Process().children(recursive=True):
                try:
                    if "wireframe_fair.batching.worker" in " ".join(p.cmdline()):
                        time.sleep(0.5)
                        action(p.pid)
                        return
                except psutil.Error:
                    continue
            time.sleep(0.05)
    th = threading.Thread(target=watch, daemon=True)
    th.start()
    return th


@pytest.mark.corpus
def test_worker_killed_by_a_signal(tmp_path, faults):
    """SIGKILL from outside to the worker of a.stp (slowed down so it is still running):
    a.stp fails with "worker crashed: SIGKILL", b.stp completes; the resume completes
    a.stp."""
    src, out = _inputs(tmp_path, ("a.stp", "b.stp")), tmp_path / "out"
    faults({"a.stp": "slow"})
    th = _when_worker_runs(lambda pid: os.kill(pid, signal.SIGKILL))
    e = _by_name(_run(src, out, jobs=1))
    th.join(5)
    assert e["a.stp"]["status"] == "failed" and e["a.stp"]["error"].startswith("worker crashed: SIGKILL")
    assert e["b.stp"]["status"] == "ok"
    _nothing_partial(out, ["a.stp"])
    faults({})
    _resume_completes(src, out, ["a.stp", "b.stp"], done={"b.stp"})


@pytest.mark.corpus
def test_file_deleted_while_queued(tmp_path, faults):
    """b.stp is deleted while a.stp (slowed down) runs: b.stp fails as unreadable with
    its reason, a.stp completes; restored, the resume completes b.stp."""
    src, out = _inputs(tmp_path, ("a.stp", "b.stp")), tmp_path / "out"
    keep = tmp_path / "b.keep"
    shutil.copy(src / "b.stp", keep)
    faults({"a.stp": "slow"})
    th = _when_worker_runs(lambda pid: os.unlink(src / "b.stp"))
    e = _by_name(_run(src, out, jobs=1))
    th.join(5)
    assert e["a.stp"]["status"] == "ok"
    assert e["b.stp"]["status"] == "failed" and e["b.stp"]["exit_code"] == 3, e["b.stp"]
    assert "b.stp" in e["b.stp"]["error"]
    _nothing_partial(out, ["b.stp"])
    shutil.copy(keep, src / "b.stp")
    faults({})
    _resume_completes(src, out, ["a.stp", "b.stp"], done={"a.stp"})
