"""``wireframe-fair check CASES/``: re-run the sample cases and compare with their bounds.

Every case folder (``case.toml``, ``input.step``, ``expected.json``; see docs/cases.md)
is faired with its options; the report is compared with ``expected.json``. One line a
case: ``PASS name (seconds)``, ``FAIL name: <violated bounds with values>`` or
``ERROR name: <error>``. Outputs (``<case>/output.step``, ``<case>/report.json``) go to
a temporary folder that is removed afterwards, or to ``--out DIR`` (kept), never into
the cases folder.

Exit codes: 0 all cases pass; 8 some case is out of its bounds (and none failed with
an error); otherwise the code of the first case error (3 unreadable input, 4 invalid
input or malformed bounds, 5 write failed, 6 fairing failed); 2 for a bad command line
(no cases found, ``-k`` matches nothing, ``--out`` inside the cases folder).
"""

from __future__ import annotations

import json
import sys
import tempfile
from pathlib import Path

from ..errors import EXIT_OK, CheckFailed, UsageError, WireframeFairError


def add_parser(subparsers):
    p = subparsers.add_parser("check", help="re-run the sample cases and compare them with "
                              "their bounds", description=__doc__)
    p.add_argument("cases", metavar="CASES_DIR", help="folder of case folders (e.g. cases/)")
    p.add_argument("--out", metavar="DIR", default=None,
                   help="keep outputs here (default: a temporary folder, removed)")
    p.add_argument("--json", action="store_true", help="print one JSON document")
    p.add_argument("-k", dest="pattern", metavar="NAME", default=None,
                   help="only cases whose name contains NAME")
    return p


def _outside(out: Path, root: Path) -> Path:
    o, r = out.resolve(), root.resolve()
    if o == r or r in o.parents:
        raise UsageError("--out must not be inside the cases folder", path=out)
    return out


def _one(case, outdir) -> dict:
    from ..pipeline.cases import run_case
    try:
        res = run_case(case, outdir)
    except WireframeFairError as exc:
        return {"name": case.name, "status": "ERROR", "error": exc.one_line(),
                "exit_code": exc.exit_code, "violations": [], "seconds": None}
    status = "PASS" if res.passed else "FAIL"
    return {"name": case.name, "status": status, "violations": list(res.violations),
            "seconds": round(res.seconds, 3), "summary": res.report.get("summary")}


def _line(r: dict) -> str:
    if r["status"] == "PASS":
        return f"PASS  {r['name']} ({r['seconds']:.1f} s)"
    if r["status"] == "ERROR":
        return f"ERROR {r['name']}: {r['error']}"
    return f"FAIL  {r['name']}: " + "; ".join(r["violations"])


def exit_code(results: list[dict]) -> int:
    """0 all pass; the first error's code; else 8 when a case is out of bounds."""
    for r in results:
        if r["status"] == "ERROR":
            return int(r["exit_code"])
    if any(r["status"] == "FAIL" for r in results):
        return CheckFailed.exit_code
    return EXIT_OK


def _run_all(cases, outdir, echo) -> list[dict]:
    results = []
    for case in cases:
        r = _one(case, outdir)
        results.append(r)
        if echo:
            print(_line(r), flush=True)
    return results


def run(args) -> int:
    from ..pipeline.cases import discover, select
    root = Path(args.cases)
    cases = select(discover(root), args.pattern)
    echo = not args.json
    if args.out is not None:
        out = _outside(Path(args.out), root)
        out.mkdir(parents=True, exist_ok=True)
        results = _run_all(cases, out, echo)
    else:
        with tempfile.TemporaryDirectory(prefix="wireframe-fair-check-") as tmp:
            results = _run_all(cases, tmp, echo)
    code = exit_code(results)
    passed = sum(r["status"] == "PASS" for r in results)
    if args.json:
        print(json.dumps({"cases": results, "passed": passed, "total": len(results),
                          "exit_code": code}, indent=1, ensure_ascii=False))
    else:
        print(f"{passed}/{len(results)} cases pass")
        if code != EXIT_OK:
            print(f"wireframe-fair check: {len(results) - passed} case(s) did not pass",
                  file=sys.stderr)
    return code
