"""``wireframe-fair convert IN.step OUT.step``: fit every curve by a clamped B-spline
within a tolerance and write a verified STEP file.

Prints one line per curve (kind, control points, measured max deviation and the
tolerance, in the file's unit) and the geometric validation properties (CAx-IF style:
curve count, total length, centroid, bounding box) of input and output; ``--json``
prints the same as one JSON document. A curve no fit matches within the tolerance is
written exactly as read (its own degree, knots, poles and weights) and counted as
``kept_exact`` with the reason; ``--strict`` makes it an error (exit 6).
"""

from __future__ import annotations

import json

import numpy as np

from ..errors import UsageError
from .fair_cmd import add_codepage_option, codepage_of

SCHEMAS = {"as-read": None, "AP214": "AP214", "AP242": "AP242"}


def add_parser(subparsers):
    p = subparsers.add_parser("convert", help="fit curves by B-splines within a tolerance "
                              "and write verified STEP", description=__doc__)
    p.add_argument("input", metavar="IN.step")
    p.add_argument("output", metavar="OUT.step")
    p.add_argument("--tolerance", type=float, default=None, metavar="D",
                   help="max deviation in model units (default 1e-6 x bounding-box diagonal)")
    p.add_argument("--degree", type=int, default=3, help="degree of the fit (default 3)")
    p.add_argument("--keep-degree", action="store_true",
                   help="keep polynomial B-splines exactly (degree, knots, poles)")
    p.add_argument("--control", type=int, default=None, metavar="N",
                   help="number of control points of every fit (default: as few as meet "
                        "the tolerance)")
    p.add_argument("--fix-every", type=int, default=None, metavar="K",
                   help="also interpolate every K-th sample (uniform in arc length)")
    p.add_argument("--schema", choices=sorted(SCHEMAS), default="as-read")
    p.add_argument("--keep-going", action="store_true",
                   help="write what could be read when curves were lost")
    p.add_argument("--strict", action="store_true",
                   help="fail (exit 6) on a curve no fit matches, instead of keeping it "
                        "exactly as read")
    p.add_argument("--json", action="store_true", help="print a JSON document")
    add_codepage_option(p)
    return p


def _check_args(args):
    if args.tolerance is not None and not (np.isfinite(args.tolerance) and args.tolerance > 0):
        raise UsageError(f"--tolerance must be a positive number, got {args.tolerance}")
    if not 2 <= args.degree <= 11:
        raise UsageError(f"--degree must be in 2..11, got {args.degree}")
    if args.control is not None and args.control < max(4, args.degree + 1):
        raise UsageError(f"--control must be >= {max(4, args.degree + 1)} for degree "
                         f"{args.degree}, got {args.control}")
    if args.fix_every is not None and args.fix_every < 1:
        raise UsageError(f"--fix-every must be >= 1, got {args.fix_every}")


def properties(wireframe) -> dict:
    """Validation properties: ``wireframe_fair.quality.validation.properties`` when available,
    else curve count, total length, length-weighted centroid and bounding box."""
    try:
        from ..quality.validation import properties as props
    except ModuleNotFoundError as exc:
        if exc.name != "wireframe_fair.quality.validation":
            raise
        return _basic_properties(wireframe)
    return _jsonable(props(wireframe))


def _basic_properties(wireframe) -> dict:
    lengths, centroids = [], []
    for c in wireframe.curves:
        u, w = c.geometry.quadrature()
        sp = np.linalg.norm(c.geometry(u, 1), axis=1) * w
        lengths.append(sp.sum())
        centroids.append((c.geometry(u) * sp[:, None]).sum(0))
    total = float(np.sum(lengths))
    cen = (np.sum(centroids, axis=0) / total).tolist() if total > 0 else [0.0, 0.0, 0.0]
    return {"curves": len(wireframe.curves), "length": total, "centroid": cen,
            "bbox": wireframe.bounding_box().tolist()}


def _jsonable(x):
    if isinstance(x, dict):
        return {str(k): _jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    if isinstance(x, np.ndarray):
        return x.tolist()
    if isinstance(x, (np.floating, np.integer)):
        return x.item()
    if hasattr(x, "__dict__") and not isinstance(x, type):
        return _jsonable(vars(x))
    return x


def convert(args) -> dict:
    """Read, fit, write (verified); the summary as a dict (the command prints it)."""
    _check_args(args)
    from ..fitting.fit import fit_wireframe
    from ..step import read_step, write_step
    wf = read_step(args.input, keep_going=args.keep_going, codepage=codepage_of(args))
    out, fits = fit_wireframe(wf, tolerance=args.tolerance, degree=args.degree,
                              keep_knots=args.keep_degree, n_control=args.control,
                              fixed_every=args.fix_every, strict=getattr(args, "strict", False))
    write_step(out, args.output, schema=SCHEMAS[args.schema], verify=True)
    return _summary(args, wf, out, fits)


def _summary(args, wf, out, fits) -> dict:
    curves = [{"label": c.label, "kind": c.kind, "n_control": f.n_control,
               "max_deviation": f.max_deviation, "within_tolerance": f.within_tolerance,
               "kept_exact": f.kept_exact, "reason": f.reason}
              for c, f in zip(wf.curves, fits)]
    tol = fits[0].tolerance if fits else (args.tolerance or 0.0)
    return {"input": str(args.input), "output": str(args.output), "unit": wf.unit,
            "tolerance": tol, "curves": curves,
            "kept_exact": sum(f.kept_exact for f in fits),
            "max_deviation": max((f.max_deviation for f in fits), default=0.0),
            "properties": {"input": properties(wf), "output": properties(out)},
            "problems": list(wf.problems)}


def _print_text(s: dict):
    u = s["unit"]
    print(f"{s['input']} -> {s['output']}: {len(s['curves'])} curves, tolerance "
          f"{s['tolerance']:.3g} {u}")
    for c in s["curves"]:
        if c["kept_exact"]:
            print(f"  {c['label']}: {c['kind']}, kept exact ({c['n_control']} poles as read): "
                  f"{c['reason']}")
            continue
        flag = "" if c["within_tolerance"] else "  EXCEEDS TOLERANCE"
        print(f"  {c['label']}: {c['kind']}, {c['n_control']} control points, max deviation "
              f"{c['max_deviation']:.3g} {u} (tolerance {s['tolerance']:.3g} {u}){flag}")
    print(f"max deviation {s['max_deviation']:.3g} {u}; {s['kept_exact']} curve(s) kept exact")
    for side in ("input", "output"):
        print(f"properties {side}: {json.dumps(s['properties'][side], ensure_ascii=False)}")
    for p in s["problems"]:
        print(f"problem: {p}")


def run(args) -> int:
    summary = convert(args)
    if args.json:
        print(json.dumps(summary, ensure_ascii=False, indent=1))
    else:
        _print_text(summary)
    return 0
