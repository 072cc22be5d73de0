"""CI part of the fuzzer (benchmarks/fuzz_step.py): a seeded few hundred mutants of small
valid STEP files through ``inspect``, ``convert`` and ``fair``; every call must end with a
documented exit code and one stderr line, no traceback, no hang, nothing left behind and
the input unchanged. The benchmark runs 10,000 (docs/step-io.md "Fuzzing")."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

from conftest import corpus_dir

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
import fuzz_step  # noqa: E402

COUNT = 240
BUDGET = 200.0  # seconds of handing out mutants; what ran is checked


def test_mutators_are_deterministic_and_change_the_file():
    seeds = {"template": fuzz_step.TEMPLATE.encode()}
    items = fuzz_step.plan(seeds, 60, 15)
    assert [it[2] for it in items[:len(fuzz_step.section_boundaries(seeds["template"]))]] \
        == ["truncate_section"] * len(fuzz_step.section_boundaries(seeds["template"]))
    changed = 0
    for item in items:
        a, b = fuzz_step.mutant(seeds, item, 15), fuzz_step.mutant(seeds, item, 15)
        assert a == b
        changed += a != seeds["template"]
    assert changed >= 55


def test_a_violation_is_seen(tmp_path, monkeypatch):
    """The checker is not blind: an unreadable input is one line with exit 3, a valid one
    exits 0 everywhere, and a stray file in the temporary directory is reported."""
    (tmp_path / "tmp").mkdir()
    monkeypatch.setattr(fuzz_step.tempfile, "tempdir", str(tmp_path / "tmp"))
    out = fuzz_step.run_mutant(b"ISO-10303-21;\n", str(tmp_path / "w"))
    assert {v["code"] for v in out["commands"].values()} == {3}
    assert out["violations"] == []
    work = tmp_path / "w2"
    (work).mkdir()
    data = fuzz_step.TEMPLATE.encode()
    res = fuzz_step.run_mutant(data, str(work))
    assert {v["code"] for v in res["commands"].values()} == {0} and res["violations"] == []
    stray = Path(fuzz_step.tempfile.gettempdir()) / "wff-stray-test"
    stray.mkdir(exist_ok=True)
    try:
        res = fuzz_step.run_mutant(b"", str(work))
        assert any("temporary files left behind" in v for v in res["violations"])
    finally:
        if stray.exists():
            stray.rmdir()


@pytest.mark.corpus
def test_fuzzed_inputs_end_cleanly():
    corpus_dir()
    summary = fuzz_step.run(COUNT, 15, 2, limit=300.0, budget=BUDGET)
    assert summary["mutants"] >= 50, summary
    assert summary["failing"] == [], summary["failing"][:5]
    for cmd in fuzz_step.COMMANDS:
        codes = summary["codes"][cmd]
        assert {"0", "3", "4"} <= set(codes), codes
