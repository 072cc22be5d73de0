"""pipeline/workers.py: per-curve work in worker processes gives the one-process result."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from wireframe_fair.pipeline import workers

CASES = Path(__file__).resolve().parents[1] / "cases"


def _poles(res):
    return [np.asarray(c.geometry.poles) for c in res.wireframe.curves]


def test_map_jobs_keeps_order_and_values(monkeypatch):
    monkeypatch.setattr(workers, "MIN_JOBS", 2)
    jobs = [np.arange(k, k + 5.0) for k in range(7)]
    want = [list(np.cumsum(j)) for j in jobs]
    assert [list(v) for v in workers.map_jobs(np.cumsum, jobs, 2)] == want
    # handed out costliest first, returned in the jobs' order
    assert [list(v) for v in workers.map_jobs(np.cumsum, jobs, 2, cost=lambda j: j[0] % 3)] == want


def test_map_jobs_ticks_once_per_result_in_order(monkeypatch):
    monkeypatch.setattr(workers, "MIN_JOBS", 2)
    jobs = [np.arange(k, k + 5.0) for k in range(7)]
    for n in (1, 2):
        ticks = []
        workers.map_jobs(np.cumsum, jobs, n, cost=lambda j: j[0] % 3,
                         tick=lambda done, total: ticks.append((done, total)))
        assert ticks == [(k, 7) for k in range(1, 8)]


def test_default_workers_is_a_usable_count():
    n = workers.default_workers()
    assert 1 <= n <= workers.MAX_DEFAULT_WORKERS


def test_starts_and_retouches_in_two_processes_are_bit_identical(monkeypatch):
    """car_body retouches curves whose input is fairer than any re-fit: with the
    curves' starts (fits, tube references) and their retouches in two worker processes
    every pole of the result is the same, bit for bit."""
    from wireframe_fair.pipeline.fairing import fair
    from wireframe_fair.pipeline.options import FairOptions
    from wireframe_fair.step import read_step

    wf = read_step(CASES / "car_body" / "input.step")
    opts = FairOptions.from_toml(CASES / "car_body" / "case.toml")
    one = fair(wf, opts, workers=1)
    assert one.run["retouched"] >= 1
    calls = []
    real = workers.map_jobs
    monkeypatch.setattr(workers, "MIN_JOBS", 1)
    for where in ("finishing", "run_state"):
        monkeypatch.setattr(f"wireframe_fair.pipeline.{where}.map_jobs",
                            lambda fn, jobs, n, cost=None, tick=None, where=where:
                            calls.append((where, len(jobs), n)) or real(fn, jobs, n, cost, tick))
    two = fair(wf, opts, workers=2)
    # at least two jobs in each phase, two workers: the pools ran
    assert sorted(c[0] for c in calls) == ["finishing", "run_state"]
    assert all(c[1] >= 2 and c[2] == 2 for c in calls), calls
    assert two.run["retouched"] == one.run["retouched"]
    for a, b in zip(_poles(one), _poles(two)):
        assert np.array_equal(a, b)
