"""Batch STEP-in/STEP-out: discovery, isolation, faults, resume, parallel and Dask runs.

Real corpus files through the real worker processes (OCCT via OCP); faults are real:
a time limit shorter than a large file's read, an address-space limit smaller than what
reading needs, a real SIGSEGV of the worker process (test-only job), Ctrl-C to the CLI.
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from conftest import corpus_dir, corpus_manifest

from wireframe_fair.batching.api import batch
from wireframe_fair.batching.discover import find_inputs
from wireframe_fair.batching.records import options_hash, up_to_date, write_sidecar
from wireframe_fair.errors import EXIT_BATCH_FAILED, EXIT_INTERRUPTED, UsageError
from wireframe_fair.pipeline.progress import ProgressEvent

#: Small corpus files (12-22 edges; each reads in < 0.02 s in OCCT itself).
SMALL = ("pythonocc/splinecage.stp", "analysissitus/ubend2.stp", "occt/screw.step")
BIG = "gmsh/tough_second_order.step"  # 5.4 MB, 2299 edges, reads in about 4 s
BAD = "dodgy/Gn010.stp"  # OCCT cannot read it (MANIFEST reads_ok=False)


#: the product's job, as the batch CLI runs it by default
JOB = "fair"


def _files(names) -> list[str]:
    root = corpus_dir()
    return [str(root / n) for n in names]


def _by_name(summary) -> dict:
    return {e["relative"]: e for e in summary["files"]}


def _poles(step_path) -> list[np.ndarray]:
    """Control points of every curve of a written STEP file, re-read through OCCT."""
    from wireframe_fair.step import read_step

    wire = read_step(step_path)
    return [np.asarray(c.geometry.poles) for c in wire.curves]


def _assert_same_geometry(out_a: Path, out_b: Path, summary_a: dict) -> int:
    compared = 0
    for e in summary_a["files"]:
        if e["status"] != "ok":
            continue
        rel = Path(e["output"]).relative_to(out_a)
        pa, pb = _poles(out_a / rel), _poles(out_b / rel)
        assert len(pa) == len(pb) == e["curves"], rel
        for a, b in zip(pa, pb):
            np.testing.assert_array_equal(a, b)
        compared += len(pa)
    return compared


def _leftovers(outdir: Path) -> list[str]:
    bad = [p for p in outdir.rglob("*") if p.name.endswith((".tmp", ".part"))]
    bad += [p for p in outdir.rglob(".wf-staging")]
    return [str(p) for p in bad]


# --------------------------------------------------------------------------- pure parts


def test_discovery_order_dedupe_recursive_glob(tmp_path):
    (tmp_path / "sub" / "deep").mkdir(parents=True)
    for rel in ("b.stp", "a.STEP", "sub/c.step", "sub/deep/d.stp", "notes.txt"):
        (tmp_path / rel).write_text("x")
    flat = find_inputs([tmp_path])
    assert [f.relative for f in flat] == ["a.STEP", "b.stp"]
    deep = find_inputs([tmp_path / "b.stp", tmp_path, str(tmp_path / "sub" / "..")],
                       recursive=True)
    assert [f.relative for f in deep] == ["b.stp", "a.STEP", "sub/c.step", "sub/deep/d.stp"]
    globbed = find_inputs([str(tmp_path / "**" / "*.stp")])
    assert [f.relative for f in globbed] == ["b.stp", "sub/deep/d.stp"]
    assert [f.stem for f in deep] == ["b", "a", "sub/c", "sub/deep/d"]
    missing = find_inputs([tmp_path / "nope.stp"])
    assert missing[0].exists is False
    (tmp_path / "b.step").write_text("x")
    with pytest.raises(UsageError, match="both be written as b.step"):
        find_inputs([tmp_path])
    with pytest.raises(UsageError, match="no STEP file"):
        find_inputs([str(tmp_path / "*.igs")])


def test_options_hash_and_sidecar(tmp_path):
    h1 = options_hash("fair", {"a": 1, "b": [1, 2]})
    assert h1 == options_hash("fair", {"b": [1, 2], "a": 1})
    assert h1 != options_hash("convert", {"a": 1, "b": [1, 2]})
    assert h1 != options_hash("fair", {"a": 2, "b": [1, 2]})
    out = tmp_path / "x.step"
    out.write_text("ISO-10303-21;")
    write_sidecar({"output": str(out), "status": "ok", "input_sha256": "s", "options_hash": h1})
    assert up_to_date(str(out), "s", h1)["status"] == "ok"
    assert up_to_date(str(out), "t", h1) is None
    assert up_to_date(str(out), "s", options_hash("fair", {})) is None
    out.unlink()
    assert up_to_date(str(out), "s", h1) is None


def test_progress_rate_and_eta():
    ev = ProgressEvent(kind="file", total=10, done=4, ok=3, failed=1, skipped=0,
                       elapsed=8.0, worked=4)
    assert ev.rate == pytest.approx(0.5) and ev.eta == pytest.approx(12.0)
    assert ProgressEvent("start", 10, 0, 0, 0, 0, 0.0).eta is None


def test_usage_errors(tmp_path):
    with pytest.raises(UsageError, match="jobs must be a positive integer, got 0"):
        batch([tmp_path], tmp_path / "o", jobs=0)
    with pytest.raises(UsageError, match="timeout must be > 0 seconds, got -1"):
        batch([tmp_path], tmp_path / "o", timeout=-1)
    with pytest.raises(UsageError, match="needs executor 'dask'"):
        batch([tmp_path], tmp_path / "o", scheduler="tcp://127.0.0.1:1")
    with pytest.raises(UsageError, match="no \\*.stp/\\*.step files"):
        batch([tmp_path], tmp_path / "o", job="convert")
    r = subprocess.run([sys.executable, "-m", "wireframe_fair.cli", "batch", str(tmp_path),
                        "-o", str(tmp_path / "o"), "--jobs", "0"], capture_output=True, text=True)
    assert r.returncode == 2, r.stderr
    assert "jobs must be a positive integer, got 0" in r.stderr


# --------------------------------------------------------------------------- real runs


@pytest.fixture(scope="module")
def local_run(tmp_path_factory):
    """The small files, one worker at a time: (outdir, summary, wall seconds)."""
    out = tmp_path_factory.mktemp("local1")
    events = []
    t0 = time.perf_counter()
    summary = batch(_files(SMALL), out, job=JOB, jobs=1, progress=events.append)
    return out, summary, time.perf_counter() - t0, events


@pytest.mark.corpus
def test_local_batch_outputs_and_summary(local_run):
    out, summary, _, events = local_run
    assert [e["relative"] for e in summary["files"]] == [Path(n).name for n in SMALL]
    assert summary["totals"] == {**summary["totals"], "files": 3, "ok": 3, "failed": 0}
    for e in summary["files"]:
        assert e["status"] == "ok" and e["error"] is None
        assert Path(e["output"]).is_file() and Path(e["report"]).is_file()
        assert e["curves"] > 0 and len(e["input_sha256"]) == 64
        assert e["read_seconds"] is not None and e["seconds"] > 0
        assert json.loads(Path(e["report"]).read_text())["summary"]["curves"] == e["curves"]
    csv_rows = (out / "summary.csv").read_text().strip().splitlines()
    assert len(csv_rows) == 1 + 3
    assert [ev.kind for ev in events] == ["start", "file", "file", "file", "end"]
    assert [ev.done for ev in events[1:4]] == [1, 2, 3]
    assert _leftovers(out) == []


@pytest.mark.corpus
def test_resume_does_no_work(local_run, tmp_path):
    out, first, first_wall, _ = local_run
    mtimes = {e["output"]: os.stat(e["output"]).st_mtime_ns for e in first["files"]}
    t0 = time.perf_counter()
    again = batch(_files(SMALL), out, job=JOB, resume=True)
    wall = time.perf_counter() - t0
    assert [e["status"] for e in again["files"]] == ["skipped"] * 3
    assert {e["reason"] for e in again["files"]} == {"up to date"}
    assert [e["curves"] for e in again["files"]] == [e["curves"] for e in first["files"]]
    assert {e["output"]: os.stat(e["output"]).st_mtime_ns for e in again["files"]} == mtimes
    assert wall < 0.2 * first_wall, (wall, first_wall)
    # a changed input is redone, the others stay skipped
    src = tmp_path / "in"
    src.mkdir()
    for name in ("pythonocc/splinecage.stp", "occt/screw.step"):
        shutil.copy(corpus_dir() / name, src)
    changed = batch([src], tmp_path / "o", job=JOB)
    assert changed["totals"]["ok"] == 2
    with open(src / "screw.step", "a") as fh:
        fh.write("\n")
    redo = batch([src], tmp_path / "o", job=JOB, resume=True)
    assert {e["relative"]: e["status"] for e in redo["files"]} == {
        "screw.step": "ok", "splinecage.stp": "skipped"}


@pytest.mark.corpus
def test_jobs2_gives_identical_geometry(local_run, tmp_path):
    out1, s1, _, _ = local_run
    s2 = batch(_files(SMALL), tmp_path, job=JOB, jobs=2)
    assert _strays(tmp_path) == []  # each worker stopped the reader's fork server it started
    assert [e["status"] for e in s2["files"]] == ["ok"] * 3
    assert _assert_same_geometry(out1, tmp_path, s1) == s1["totals"]["curves"] > 0


@pytest.mark.corpus
def test_dask_local_cluster_gives_identical_geometry(local_run, tmp_path):
    pytest.importorskip("distributed")
    out1, s1, _, _ = local_run
    sd = batch(_files(SMALL), tmp_path, job=JOB, jobs=2, executor="dask")
    assert sd["executor"] == "dask"
    assert [e["status"] for e in sd["files"]] == ["ok"] * 3
    assert _assert_same_geometry(out1, tmp_path, s1) == s1["totals"]["curves"]


# --------------------------------------------------------------------------- CLI, faults


def _cli(*args, **kw):
    return subprocess.run([sys.executable, "-m", "wireframe_fair.cli", "batch", *map(str, args)],
                          capture_output=True, text=True, timeout=600, **kw)


SELF_REFERENCE = """ISO-10303-21;
HEADER;
FILE_DESCRIPTION((''),'2;1');
FILE_NAME('selfref.stp','2024-01-01T00:00:00',(''),(''),'','','');
FILE_SCHEMA(('AUTOMOTIVE_DESIGN { 1 0 10303 214 1 1 1 1 }'));
ENDSEC;
DATA;
#1=CARTESIAN_POINT('',(0.,0.,0.));
#2=DIRECTION('',(1.,0.,0.));
#3=VECTOR('',#2,1.);
#5=LINE('',#5,#3);
ENDSEC;
END-ISO-10303-21;
"""


@pytest.mark.corpus
def test_cli_batch_with_bad_files_exits_7(tmp_path):
    bad = tmp_path / "bad"
    bad.mkdir()
    (bad / "garbage.stp").write_bytes(bytes(range(256)) * 8)
    (bad / "selfref.stp").write_text(SELF_REFERENCE)
    good = _files(SMALL[:2])
    out = tmp_path / "out"
    r = _cli(*good, _files([BAD])[0], bad, tmp_path / "missing.step", "-o", out, "--jobs", "2",
             "--job", JOB)
    assert r.returncode == EXIT_BATCH_FAILED, r.stderr
    summary = json.loads((out / "summary.json").read_text())
    status = {e["relative"]: e["status"] for e in summary["files"]}
    assert status == {"splinecage.stp": "ok", "ubend2.stp": "ok", "Gn010.stp": "failed",
                      "garbage.stp": "failed", "selfref.stp": "failed",
                      "missing.step": "failed"}
    for e in summary["files"]:
        if e["status"] == "failed":
            assert e["error"] and "\n" not in e["error"] and e["exit_code"] in (3, 4)
            assert e["output"] is None
            assert e["relative"] in r.stdout and e["error"][:40] in r.stdout
    assert not list(out.glob("garbage*")) and not list(out.glob("selfref*"))
    assert "6 files: 2 ok, 4 failed" in r.stdout
    assert len((out / "summary.csv").read_text().splitlines()) == 7
    assert _leftovers(out) == []


@pytest.mark.corpus
def test_faults_fail_alone(local_run, tmp_path, monkeypatch):
    """A real time limit (the large file reads and fits for far longer than a small file
    takes), and through the test-only job a real SIGSEGV and a real MemoryError under the
    worker's RLIMIT_AS; each fails alone with its reason, the good file completes."""
    monkeypatch.setenv("WIREFRAME_FAIR_SELFTEST", "1")
    src = tmp_path / "in"
    src.mkdir()
    for name in ("seg.stp", "hog.stp", "good.stp"):
        shutil.copy(corpus_dir() / SMALL[0], src / name)
    shutil.copy(corpus_dir() / BIG, src / "big.step")
    good_secs = max(e["seconds"] for e in local_run[1]["files"])
    timeout = round(max(12.0, 2.5 * good_secs), 1)
    faults = {"seg.stp": "segv", "hog.stp": "memory"}
    s = batch([src], tmp_path / "out", job="selftest-fault", jobs=2, timeout=timeout,
              memory_mb=3000, options={"faults": faults, "then": JOB})
    e = _by_name(s)
    assert e["good.stp"]["status"] == "ok" and e["good.stp"]["curves"] > 0
    assert e["seg.stp"]["error"].startswith("worker crashed: SIGSEGV")
    assert e["hog.stp"]["error"] == "memory limit of 3000 MB exceeded (MemoryError)"
    assert e["big.step"]["error"] == f"time limit of {timeout:g} s exceeded; worker killed"
    assert e["big.step"]["seconds"] == pytest.approx(timeout, abs=5.0)
    assert [x["exit_code"] for x in s["files"] if x["status"] == "failed"] == [3, 3, 3]
    assert sorted(p.name for p in (tmp_path / "out").glob("*.step")) == ["good.step"]
    assert _leftovers(tmp_path / "out") == []
    monkeypatch.delenv("WIREFRAME_FAIR_SELFTEST")
    refused = batch([src / "seg.stp"], tmp_path / "o2", job="selftest-fault",
                    options={"faults": faults})
    assert "for the test suite only" in refused["files"][0]["error"]


def _strays(out: Path) -> list:
    """Live processes whose command line names ``out`` (workers, the reader's fork server;
    zombies have no command line)."""
    import psutil

    return [p for p in psutil.process_iter(["cmdline"])
            if any(str(out) in a for a in (p.info["cmdline"] or []))]


def _default_sigint():
    """A child of a background shell inherits SIGINT ignored; Ctrl-C must reach it."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)


@pytest.mark.corpus
def test_ctrl_c_stops_cleanly(tmp_path):
    out = tmp_path / "out"
    files = _files(SMALL) + _files([BIG])
    proc = subprocess.Popen([sys.executable, "-m", "wireframe_fair.cli", "batch", *files, "-o",
                             str(out), "--job", JOB], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, preexec_fn=_default_sigint)
    first = out / "splinecage.step"
    deadline = time.monotonic() + 300
    while not first.exists() and proc.poll() is None and time.monotonic() < deadline:
        time.sleep(0.05)
    assert first.exists() and proc.poll() is None, "first file did not finish in time"
    proc.send_signal(signal.SIGINT)
    stdout, stderr = proc.communicate(timeout=60)
    assert proc.returncode == EXIT_INTERRUPTED, stderr
    summary = json.loads((out / "summary.json").read_text())
    assert summary["interrupted"] is True and len(summary["files"]) == 4
    by = _by_name(summary)
    assert by["splinecage.stp"]["status"] == "ok"
    assert by["tough_second_order.step"] == {**by["tough_second_order.step"],
                                             "status": "skipped", "reason": "interrupted"}
    for e in summary["files"]:
        if e["status"] == "ok":
            assert len(_poles(e["output"])) == e["curves"]
        else:
            assert e["status"] == "skipped" and not Path(out / (Path(e["relative"]).stem
                                                                + ".step")).exists()
    assert _leftovers(out) == []
    assert _strays(out) == []  # the moment the batch has returned
    assert "interrupted" in stdout


FULL = os.environ.get("WIREFRAME_FAIR_FULL_BATCH") == "1"
#: readable files in the corpus batch besides the unreadable ones (the smallest by size);
#: every readable file is converted one by one in tests/test_convert.py
BATCH_READABLE = 12


def _batch_tree(tmp_path) -> tuple[Path, dict]:
    """The corpus (``FULL``) or a tree of links to part of it in the corpus's own
    folders: every file OCCT cannot read, every file without a curve, and the
    ``BATCH_READABLE`` smallest others."""
    root = corpus_dir()
    rows = {r["file"]: r for r in corpus_manifest()}
    if FULL:
        return root, rows
    odd = {f for f, r in rows.items() if r["reads_ok"] != "True" or int(r["edges"] or 0) == 0}
    rest = sorted(set(rows) - odd, key=lambda f: int(rows[f]["bytes"]))[:BATCH_READABLE]
    tree = tmp_path / "corpus"
    for f in sorted(odd) + rest:
        (tree / f).parent.mkdir(parents=True, exist_ok=True)
        (tree / f).symlink_to(root / f)
    return tree, {f: rows[f] for f in sorted(odd) + rest}


@pytest.mark.corpus
@pytest.mark.slow
def test_corpus_batch_then_resume(tmp_path):
    """Corpus files in one ``convert`` batch over their folders (read, write, verify per
    file, each in its worker): every file in the summary, readable ones written,
    unreadable ones failed with their reason; then ``--resume`` does no work. The
    whole corpus with WIREFRAME_FAIR_FULL_BATCH=1. (The ``fair`` job is the same batch
    machinery, tested on SMALL above; fairing every corpus file is
    tests/test_fair_corpus.py and benchmarks/bench_fair_vs_io.py.)"""
    root, rows = _batch_tree(tmp_path)
    out = tmp_path / "out"
    t0 = time.perf_counter()
    keep = {"keep_knots": True}  # polynomial curves as read: the batch, not the fit, is tested
    s = batch([root], out, options=keep, recursive=True, job="convert", jobs=2, timeout=600)
    first = time.perf_counter() - t0
    assert sorted(e["relative"] for e in s["files"]) == sorted(rows)
    assert len(rows) == 60 or not FULL
    for e in s["files"]:
        assert e["status"] in ("ok", "failed")
        if e["status"] == "failed":
            assert e["error"] and e["exit_code"] in (3, 4, 5, 6), e
        else:
            assert Path(e["output"]).is_file() and e["curves"] > 0
        if rows[e["relative"]]["reads_ok"] == "False":
            assert e["status"] == "failed", e["relative"]
        if int(rows[e["relative"]]["edges"] or 0) == 0:
            assert e["status"] == "failed", e["relative"]  # nothing to write: refused
    ok_share = s["totals"]["ok"] / sum(int(r["edges"] or 0) > 0 for r in rows.values())
    assert ok_share >= 0.75, [(e["relative"], e["error"]) for e in s["files"] if e["error"]]
    t0 = time.perf_counter()
    again = batch([root], out, options=keep, recursive=True, job="convert", jobs=2, timeout=600,
                  resume=True)
    resumed = time.perf_counter() - t0
    for a, b in zip(s["files"], again["files"]):  # failures are retried, never skipped
        assert b["status"] in (("skipped",) if a["status"] == "ok" else ("ok", "failed")), b
    assert again["totals"]["skipped"] == s["totals"]["ok"]
    assert resumed < first
