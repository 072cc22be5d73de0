"""Shared fixtures.

The real-STEP corpus lives in ``../shared/real-step`` (override with
``WIREFRAME_FAIR_SHARED``). Outside CI, tests that need it skip with a clear reason;
with ``WIREFRAME_FAIR_REQUIRE_CORPUS=1`` (set by ``.ci/run``) a missing corpus fails.
"""

from __future__ import annotations

import csv
import os
from pathlib import Path

import pytest

from wireframe_fair import TOL

ROOT = Path(__file__).resolve().parents[1]
SHARED = Path(os.environ.get("WIREFRAME_FAIR_SHARED", ROOT.parent / "shared"))
CORPUS = SHARED / "real-step"
REQUIRE = os.environ.get("WIREFRAME_FAIR_REQUIRE_CORPUS") == "1"


@pytest.fixture(autouse=True)
def _strict_tolerances():
    """The suite runs with expensive invariant checks on (trimesh-style strict mode)."""
    old = TOL.strict
    TOL.strict = True
    yield
    TOL.strict = old


def corpus_dir() -> Path:
    """The corpus folder, or skip/fail (in CI) when it is absent."""
    if not (CORPUS / "MANIFEST.csv").is_file():
        msg = f"real-STEP corpus not found at {CORPUS} (set WIREFRAME_FAIR_SHARED)"
        if REQUIRE:
            pytest.fail(msg + "; it is mandatory in CI")
        pytest.skip(msg)
    return CORPUS


def corpus_manifest() -> list[dict]:
    """Rows of MANIFEST.csv (empty when the corpus is absent; tests then skip/fail)."""
    path = CORPUS / "MANIFEST.csv"
    if not path.is_file():
        return []
    with open(path, newline="", encoding="utf-8") as fh:
        return list(csv.DictReader(fh))


@pytest.fixture
def corpus():
    return corpus_dir()
