"""Sample cases: discovery, loading and running (the ``check`` command's library side).

A case is a folder holding ``case.toml`` (the :class:`FairOptions` of the run, read with
:meth:`FairOptions.from_toml`), ``input.step`` and ``expected.json`` (bounds on the
report, the format of :func:`wireframe_fair.report.record.check_bounds`). :func:`discover`
finds the cases under a root (every folder with a ``case.toml``, sorted by name),
:func:`run_case` fairs one with :func:`wireframe_fair.pipeline.fair_file.fair_file` into an output
folder and compares the report with the bounds. Nothing here prints; see
``docs/cases.md``.
"""

from __future__ import annotations

import json
import time
from dataclasses import dataclass
from pathlib import Path

from ..errors import InvalidInput, UnreadableInput, UsageError
from .options import FairOptions

__all__ = ["Case", "CaseResult", "discover", "load_case", "select", "run_case",
           "CASE_FILE", "INPUT_FILE", "EXPECTED_FILE"]

CASE_FILE, INPUT_FILE, EXPECTED_FILE = "case.toml", "input.step", "expected.json"
_SECTIONS = ("summary", "curves", "joins")
_OPS = ("max", "min", "eq", "kind")


@dataclass(frozen=True)
class Case:
    """One sample case: ``name`` (its folder's name), ``folder``, ``input`` (the STEP
    file), ``options`` (from ``case.toml``) and ``expected`` (the bounds)."""

    name: str
    folder: Path
    input: Path
    options: FairOptions
    expected: dict


@dataclass(frozen=True)
class CaseResult:
    """The outcome of one case: the run's ``report`` (a ``wireframe_fair.report/1``
    dict), the bound ``violations`` (empty: pass) and the wall time in ``seconds``."""

    case: Case
    report: dict
    violations: list[str]
    seconds: float

    @property
    def passed(self) -> bool:
        return not self.violations


# --------------------------------------------------------------------------- loading


def _validate_bounds(expected, path: Path) -> dict:
    """The bounds of ``expected.json``: sections and operators known, values numbers."""
    if not isinstance(expected, dict):
        raise InvalidInput(f"bounds must be a JSON object, got {type(expected).__name__}",
                           path=path)
    for sec, bounds in expected.items():
        if sec not in _SECTIONS:
            raise InvalidInput(f"unknown section {sec!r}; known: {', '.join(_SECTIONS)}",
                               path=path)
        if not isinstance(bounds, dict):
            raise InvalidInput(f"section {sec!r} must be an object of bounds", path=path)
        for key, bound in bounds.items():
            _validate_bound(f"{sec}.{key}", bound, path)
    return expected


def _validate_bound(label: str, bound, path: Path) -> None:
    if not isinstance(bound, dict) or not bound:
        raise InvalidInput(f"bound {label} must be an object like {{\"max\": 1e-6}}, got "
                           f"{json.dumps(bound)}", path=path)
    for op, value in bound.items():
        if op not in _OPS:
            raise InvalidInput(f"bound {label}: unknown operator {op!r}; known: "
                               f"{', '.join(_OPS)}", path=path)
        if op in ("max", "min") and (isinstance(value, bool)
                                     or not isinstance(value, (int, float))):
            raise InvalidInput(f"bound {label}: {op} must be a number, got "
                               f"{json.dumps(value)}", path=path)


def load_expected(path) -> dict:
    """Bounds from an ``expected.json``; unreadable or malformed files raise
    :class:`UnreadableInput` / :class:`InvalidInput` naming the file."""
    path = Path(path)
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except OSError as exc:
        raise UnreadableInput(f"cannot read bounds: {exc.strerror or exc}", path=path) from exc
    except ValueError as exc:
        raise UnreadableInput(f"bounds are not valid JSON: {exc}", path=path) from exc
    return _validate_bounds(data, path)


def load_case(folder) -> Case:
    """The case in ``folder`` (which holds ``case.toml``, ``input.step``,
    ``expected.json``)."""
    folder = Path(folder)
    options = FairOptions.from_toml(folder / CASE_FILE)
    step = folder / INPUT_FILE
    if not step.is_file():
        raise UnreadableInput(f"case {folder.name!r} has no {INPUT_FILE}", path=step)
    expected = load_expected(folder / EXPECTED_FILE)
    return Case(folder.name, folder, step, options, expected)


def discover(root) -> list[Case]:
    """Every case under ``root`` (folders with a ``case.toml``, at any depth), sorted by
    name; ``root`` may itself be a case folder. No case at all is a usage error."""
    root = Path(root)
    if not root.is_dir():
        raise UsageError("cases folder not found", path=root)
    folders = sorted({p.parent for p in root.rglob(CASE_FILE)}, key=lambda p: (p.name, str(p)))
    if not folders:
        raise UsageError(f"no cases (folders with {CASE_FILE}) found", path=root)
    cases = [load_case(f) for f in folders]
    names = [c.name for c in cases]
    dup = sorted({n for n in names if names.count(n) > 1})
    if dup:
        raise UsageError(f"case names must be unique, repeated: {', '.join(dup)}", path=root)
    return cases


def select(cases, pattern: str | None) -> list[Case]:
    """Cases whose name contains ``pattern`` (all when ``None``); none is a usage error."""
    if not pattern:
        return list(cases)
    chosen = [c for c in cases if pattern in c.name]
    if not chosen:
        raise UsageError(f"-k {pattern!r} matches no case; cases: "
                         f"{', '.join(c.name for c in cases)}")
    return chosen


# --------------------------------------------------------------------------- running


def run_case(case: Case, outdir) -> CaseResult:
    """Fair ``case`` into ``outdir/<name>/`` (``output.step``, ``report.json``) and
    compare the report with the case's bounds. Fairing errors propagate (their exit
    codes are the caller's to report)."""
    from .fair_file import fair_file
    from ..report.record import check_bounds
    out = Path(outdir) / case.name
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    report = fair_file(case.input, out / "output.step", case.options,
                       report_path=out / "report.json")
    seconds = time.perf_counter() - t0
    return CaseResult(case, report, check_bounds(report, case.expected), seconds)
