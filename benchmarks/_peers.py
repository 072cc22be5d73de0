"""Peers of the benchmarks, and the small harness they share.

Peers (each returns a :class:`~wireframe_fair.curves.nurbs.NurbsData` of the smoothed curve):

* :func:`occt_variational` -- OCCT ``GeomAPI_PointsToBSpline(points, W1, W2, W3, DegMax,
  C2, Tol3D)`` (``AppDef_Variational``) through OCP, with OCCT's own default criterion
  weights ``(0.4, 0.2, 0.4)`` (``AppDef_Variational``'s ``myPercent``), ``DegMax = 5``
  (``../shared/docs/peers.md``: degree >= 5 is needed with C2);
* :func:`splprep_smooth` -- scipy ``splprep`` (FITPACK) with a residual bound ``s``;
  :func:`splprep_s` is the bound used throughout, ``s = 3 N sigma^2`` (the expected residual
  of 3-D Gaussian noise; the textbook ``N sigma^2`` interpolates the noise).

Harness: :func:`loadavg`, :func:`median_time`, :func:`md_table` and
:func:`update_section` (replace one ``## heading`` section of a docs file, stating the
command that produced it). OCP is imported lazily, inside the OCCT peer only.
"""

from __future__ import annotations

import os
import platform
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from wireframe_fair.curves.nurbs import NurbsData  # noqa: E402

__all__ = ["PeerFailed", "OCCT_WEIGHTS", "occt_variational", "splprep_smooth", "splprep_s", "loadavg",
           "median_time", "md_table", "update_section", "machine_line", "CORPUS"]

#: OCCT AppDef_Variational's default criterion weights (length, curvature, torsion).
OCCT_WEIGHTS = (0.4, 0.2, 0.4)
CORPUS = Path(os.environ.get("WIREFRAME_FAIR_SHARED", ROOT.parent / "shared")) / "real-step"


# --------------------------------------------------------------------------- peers


class PeerFailed(RuntimeError):
    """A peer returned no curve (recorded as a failure of that peer, not a crash)."""


def _occt_arrays(bs) -> NurbsData:
    """A polynomial ``Geom_BSplineCurve`` as flat :class:`NurbsData` (1-based OCP arrays
    handled here)."""
    n = bs.NbPoles()
    poles = np.array([[bs.Pole(i).X(), bs.Pole(i).Y(), bs.Pole(i).Z()] for i in range(1, n + 1)])
    knots = np.repeat([bs.Knot(i) for i in range(1, bs.NbKnots() + 1)],
                      [bs.Multiplicity(i) for i in range(1, bs.NbKnots() + 1)])
    weights = np.array([bs.Weight(i) for i in range(1, n + 1)]) if bs.IsRational() else None
    return NurbsData(bs.Degree(), knots, poles, weights,
                     (bs.FirstParameter(), bs.LastParameter()))


def occt_variational(points, tol3d: float, degmax: int = 5, weights=OCCT_WEIGHTS) -> NurbsData:
    """OCCT variational smoothing of ``points`` ``(m, 3)`` (open curve, C2)."""
    from OCP.GeomAbs import GeomAbs_C2
    from OCP.GeomAPI import GeomAPI_PointsToBSpline
    from OCP.gp import gp_Pnt
    from OCP.TColgp import TColgp_Array1OfPnt

    p = np.asarray(points, float)
    arr = TColgp_Array1OfPnt(1, p.shape[0])
    for i, (x, y, z) in enumerate(p, start=1):
        arr.SetValue(i, gp_Pnt(float(x), float(y), float(z)))
    api = GeomAPI_PointsToBSpline(arr, float(weights[0]), float(weights[1]), float(weights[2]),
                                  int(degmax), GeomAbs_C2, float(tol3d))
    if not api.IsDone():
        raise PeerFailed(f"GeomAPI_PointsToBSpline (W = {tuple(weights)}, DegMax {degmax}, "
                         f"Tol3D {tol3d:.3g}) failed on {p.shape[0]} points: IsDone() false")
    return _occt_arrays(api.Curve())


def splprep_s(n_points: int, sigma: float) -> float:
    """FITPACK residual bound ``3 N sigma^2`` (3-D noise of ``sigma`` per coordinate)."""
    return 3.0 * n_points * sigma ** 2


def splprep_smooth(points, s: float, closed: bool = False, k: int = 3) -> NurbsData:
    """scipy ``splprep`` smoothing spline through ``points`` ``(m, 3)`` (chord-length
    parameters, FITPACK's default), as flat NurbsData over its parameter domain."""
    from scipy.interpolate import splprep

    p = np.asarray(points, float)
    if closed:
        p = np.vstack([p, p[:1]])
    (t, c, k), _ = splprep(p.T, s=s, k=k, per=int(closed), quiet=2)
    t = np.asarray(t, float)
    n = t.size - k - 1
    poles = np.stack([np.asarray(ci, float)[:n] for ci in c], axis=1)
    return NurbsData(k, t, poles, None, (float(t[k]), float(t[n])))


# --------------------------------------------------------------------------- harness


def loadavg() -> tuple[float, float, float]:
    try:
        return tuple(round(x, 2) for x in os.getloadavg())
    except OSError:
        return (float("nan"),) * 3


def median_time(fn, repeat: int = 5, min_time: float = 0.0) -> float:
    """Median wall time of ``fn()`` over ``repeat`` calls (at least, and until
    ``min_time`` seconds are spent)."""
    times, spent = [], 0.0
    while len(times) < repeat or spent < min_time:
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
        spent += times[-1]
        if len(times) >= 1000:
            break
    return float(np.median(times))


def md_table(headers, rows) -> list[str]:
    """Markdown table lines; numbers are formatted by the caller."""
    out = ["| " + " | ".join(headers) + " |",
           "|" + "|".join("---" if i == 0 else "---:" for i in range(len(headers))) + "|"]
    out += ["| " + " | ".join(str(v) for v in r) + " |" for r in rows]
    return out


def code_state() -> str:
    """Commit of the checkout, and the package modules that differ from it (benchmarks
    may run while other engineers edit the tree)."""
    import subprocess

    def git(*a):
        try:
            return subprocess.run(["git", *a], cwd=ROOT, capture_output=True, text=True,
                                  timeout=20).stdout
        except (OSError, subprocess.SubprocessError):
            return ""
    head = git("rev-parse", "--short", "HEAD").strip() or "unknown"
    dirty = [ln[3:] for ln in git("status", "--porcelain", "--", "wireframe_fair").splitlines() if ln]
    return f"commit {head}" + (f" with uncommitted {', '.join(dirty)}" if dirty else "")


def machine_line() -> str:
    return (f"{platform.node()} ({os.cpu_count()} cores, {platform.machine()}, Python "
            f"{platform.python_version()}), {time.strftime('%Y-%m-%d')}, {code_state()}")


def update_section(doc: Path, heading: str, lines, command: str) -> None:
    """Replace the ``heading`` section of ``doc`` (up to the next ``## ``) by ``lines``,
    preceded by the command that produced them; append it when missing."""
    section = "\n".join([heading, "", f"Produced by `{command}` on {machine_line()}.", "",
                         *lines, ""])
    replace_section(doc, heading, section)


def replace_section(doc: Path, heading: str, section: str) -> None:
    """Put ``section`` in place of ``doc``'s ``heading`` section (up to the next
    ``## ``), or append it; other sections are left as they are."""
    text = doc.read_text(encoding="utf-8") if doc.exists() else f"# {doc.stem.title()}\n"
    if heading + "\n" in text:
        head, rest = text.split(heading + "\n", 1)
        nxt = rest.find("\n## ")
        tail = rest[nxt + 1:] if nxt >= 0 else ""
        text = head + section + ("\n" + tail if tail else "")
    else:
        text = text.rstrip("\n") + "\n\n" + section
    doc.write_text(text, encoding="utf-8")


def command_line(script: str, argv) -> str:
    args = sys.argv[1:] if argv is None else list(argv)
    return " ".join(["python", f"benchmarks/{script}", *args])


# --------------------------------------------------------------------------- errors


def curve_errors(result, clean, sigma: float, samples: int = 2000) -> dict:
    """Errors of a smoothed curve ``result`` against the ``clean`` one (both open):

    ``rms`` / ``max``: distances of ``samples`` points of ``result`` (uniform in arc
    length) projected onto ``clean``, in units of ``sigma``; ``max`` is two-sided (also the
    clean curve's points onto the result, so a shortened result shows); ``length``:
    relative length error; ``extrema``: curvature extrema of result minus clean;
    ``end``: worst end-point distance / sigma; ``tangent``: worst end-tangent angle (deg).
    """
    from wireframe_fair.curves import distance as D
    from wireframe_fair.quality import metrics as M

    pr = result(M.arc_length_params(result, samples)[0])
    pc = clean(M.arc_length_params(clean, samples)[0])
    d = D.project(pr, clean)
    back = D.project(pc, result)
    ends = [_ends(result), _ends(clean)]
    return {"rms": float(np.sqrt(np.mean(d ** 2))) / sigma,
            "max": max(float(d.max()), float(back.max())) / sigma,
            "length": M.length(result) / M.length(clean) - 1.0,
            "extrema": M.curvature_extrema(result) - M.curvature_extrema(clean),
            "end": float(np.max(np.linalg.norm(ends[0][0] - ends[1][0], axis=1))) / sigma,
            "tangent": max(M.tangent_angle_deg(a, b) for a, b in zip(ends[0][1], ends[1][1]))}


def _ends(curve):
    a, b = curve.domain
    u = np.array([a, b])
    d1 = curve(u, 1)
    return curve(u), d1 / np.linalg.norm(d1, axis=1)[:, None]


# --------------------------------------------------------------------------- ours


class FairingMissing(RuntimeError):
    """``wireframe_fair.pipeline.fair_file.fair_file`` is not in this checkout yet."""


def fair_file_function():
    """The tool's ``fair_file`` (raises :class:`FairingMissing` with a clear message)."""
    try:
        from wireframe_fair.pipeline.fair_file import fair_file
    except ImportError as exc:
        raise FairingMissing(
            f"wireframe_fair.pipeline.fair_file.fair_file is not available ({exc}); the "
            "benchmark needs the pipeline module (fair_file(input, output, options, "
            "report_path=...) -> report dict). Run with --peers-only to measure the peers "
            "alone.") from None
    return fair_file


def fair_through_step(curves, tmpdir, options, names=None):
    """Write ``curves`` (NurbsData) to a STEP file, fair it with ``fair_file`` and read the
    result back: ``(faired curves in input order, report dict, wall seconds of fair_file)``."""
    from wireframe_fair.step import read_step, write_step
    from wireframe_fair.model.wireframe import CurveRecord, Wireframe

    fair_file = fair_file_function()
    names = names or [f"c{i}" for i in range(len(curves))]
    wf = Wireframe(tuple(CurveRecord(nm, None, "bspline", g) for nm, g in zip(names, curves)))
    src, dst = Path(tmpdir) / "noisy.step", Path(tmpdir) / "faired.step"
    write_step(wf, src, verify=False)
    t0 = time.perf_counter()
    report = fair_file(str(src), str(dst), options, report_path=str(Path(tmpdir) / "report.json"))
    wall = time.perf_counter() - t0
    out = read_step(dst)
    by_name = {c.name: c.geometry for c in out.curves}
    if all(nm in by_name for nm in names):
        faired = [by_name[nm] for nm in names]
    else:
        faired = [c.geometry for c in out.curves]
    return faired, report, wall
