"""The whole job on a file: read the STEP file, fair it, write it (verified by a re-read),
measure every curve on the written file, and report (JSON, plots, page, glTF scene).
A curve that the written file shows outside the tolerance is kept as its input and the
run repeats (:data:`HELD_ROUNDS`)."""

from __future__ import annotations

import time as _time

from ..errors import FairingFailed
from ..model.wireframe import Wireframe
from ..modes import Continuity
from .fairing import FairResult, fair
from .options import FairOptions
from .progress import Phase, silent

__all__ = ["fair_file", "HELD_ROUNDS"]


def _written_curves(wf: Wireframe, res: FairResult, vr, g2: bool = False) -> list:
    """Per input curve, the report's curve dict with its deviation measured on the curve
    as re-read from the WRITTEN file (and, with ``g2``, which of its ends are at joins
    made curvature continuous: the fairness bound holds their curvature)."""
    from ..curves.distance import max_deviation

    g2_ends = {end for j in res.joins if g2 and j.kind == "g1" and len(j.ends) == 2 for end in j.ends}

    written = vr.reread if vr.reread is not None else res.wireframe
    curves = []
    for i, (rec, oc) in enumerate(zip(wf.curves, res.curves)):
        after = written.curves[i].geometry
        dev = max_deviation(after, rec.geometry) if oc.faired else 0.0
        curves.append(dict(name=rec.name, kind=rec.kind, entity_id=rec.entity_id, before=rec.geometry,
                           after=after, deviation=dev, fixed_point_error=oc.fixed_point_error,
                           control_points=oc.control_points, faired=oc.faired, kept=oc.kept,
                           retouched=oc.retouched, kept_exact=oc.kept_exact,
                           held_by_tube=oc.held_by_tube, g2_ends=((i, 0) in g2_ends, (i, 1) in g2_ends)))
    return curves


#: runs of :func:`fair_file` that hold more curves as their input before it gives up
HELD_ROUNDS = 3


def fair_file(input_path, output_path, options: FairOptions | dict | None = None, *,
              report_path=None, plots_dir=None, html_path=None, glb_path=None,
              progress=None, phase=None, workers: int | None = None) -> dict:
    """Read, fair, write (verified) and report. Returns the report dict (docs/report.md).
    ``glb_path`` (default ``options.glb``) also writes the 3-D scene as binary glTF;
    ``progress``, ``phase`` and ``workers`` as in :func:`.fairing.fair` (``phase`` also
    hears of the read, the write, the measuring of the written file and the reports).

    The reported deviation of every curve is measured by dense sampling of the curve as
    re-read from the WRITTEN file against the input curve; a curve outside the tolerance
    is kept as its input and the run repeats with its joins made exact to it (the
    report's ``held_by_tube``); only when that does not converge in :data:`HELD_ROUNDS`
    runs is it an error, and no output is kept."""
    from ..report.record import make_report, write_report
    from ..step import read_step, write_step

    opt = options if isinstance(options, FairOptions) else FairOptions.from_dict(options or {})
    phase = phase or silent
    t0 = _time.perf_counter()
    phase(Phase("read"))
    wf = read_step(input_path, keep_going=opt.keep_going, codepage=opt.codepage)
    t1 = _time.perf_counter()
    held: dict = {}
    for _ in range(HELD_ROUNDS):
        res = fair(wf, opt, progress=progress, phase=phase, held=held, workers=workers)
        t2 = _time.perf_counter()
        phase(Phase("write"))
        vr = write_step(res.wireframe, output_path)
        t3 = _time.perf_counter()
        phase(Phase("measure"))
        curves = _written_curves(wf, res, vr, opt.continuity == Continuity.G2)
        tol = res.run["tolerance"]
        over = {i: c["deviation"] for i, c in enumerate(curves) if c["deviation"] > tol * (1 + 1e-6)}
        if not over:
            break
        # the tolerance is a bound, not a reason to fail: a curve whose faired state
        # left the tube (measured on the written file) is kept as its input, and the
        # run repeats with its joins made exact to it
        held.update({i: f"its faired state deviated {d:.3g} (tolerance {tol:.3g}): kept as "
                        "its input" for i, d in over.items()})
    else:
        import os

        os.unlink(output_path)
        worst = max(over.values())
        raise FairingFailed(f"a faired curve deviates {worst:.6g} from its input, more than the "
                            f"tolerance {tol:.6g}; no output written", path=input_path)
    faired = {i for i, oc in enumerate(res.curves) if oc.faired}
    joins = [dict(vertex=list(j.vertex), curves=[wf.curves[c].label for c, _ in j.ends], kind=j.kind,
                  faired=any(c in faired for c, _ in j.ends), hooked=j.hooked,
                  angle_in_deg=j.angle_in_deg, angle_out_deg=j.angle_out_deg,
                  position_error=j.position_error, same_sense=j.same_sense,
                  g2_jump_in=j.g2_jump_in, g2_jump_out=j.g2_jump_out,
                  radius_jump_in=j.radius_jump_in, radius_jump_out=j.radius_jump_out)
             for j in res.joins]
    run = dict(res.run, input=str(input_path), output=str(output_path), unit=wf.unit)
    phase(Phase("report"))
    report = make_report(curves, joins, run, dict(read_seconds=t1 - t0, fair_seconds=t2 - t1,
                                                  write_seconds=t3 - t2))
    if report_path is not None:
        write_report(report, report_path)
    paths = []
    if plots_dir is not None or html_path is not None:
        from pathlib import Path
        import tempfile

        from ..model.graph import chains
        from ..report.plots import plot_all

        pdir = Path(plots_dir) if plots_dir is not None else Path(tempfile.mkdtemp(prefix="wf-plots-"))
        pdir.mkdir(parents=True, exist_ok=True)
        data = [dict(name=c["name"], before=c["before"], after=c["after"]) for c in curves]
        paths = plot_all(data, chains(res.graph), pdir, unit=wf.unit)
    glb_path = glb_path if glb_path is not None else opt.glb
    scene = None
    if html_path is not None or glb_path is not None:
        from ..report.scene import fair_scene

        scene = fair_scene(curves, report)
    if glb_path is not None:
        from ..report.gltf import write_glb

        write_glb(scene, glb_path)
    if html_path is not None:
        from ..report.html import write_html

        write_html(report, paths, html_path, scene=scene)
    return report
