"""The end of a run: no faired curve less fair than its input (kept as the input where
its joins allow, else an earlier state, else its input retouched in its own
representation), then each curve's outcome and the run's record."""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from ..constraints import projection
from ..curves.bspline import outgoing
from ..curves.distance import feet
from ..curves.nurbs import NurbsData
from ..modes import Continuity, LengthMode
from ..quality.fairness_bound import PLANE_FRACTION, assess, planar_frame
from ..quality.metrics import curve_metrics, less_fair
from ..quality.tube import distances
from . import retouch
from .progress import Phase
from .workers import map_jobs

__all__ = ["finish", "no_less_fair", "retouch_less_fair", "run_retouch", "RetouchJob", "CurveOutcome",
           "HISTORY_TRIED"]


@dataclass(frozen=True, eq=False)
class CurveOutcome:
    """What the run did with one input curve: ``faired`` (a free-form curve of the run),
    ``kept`` (written back as its input: already fairer, or boundary data), ``retouched``
    (its input's own poles moved), the geometry before and after, the largest distance
    of a fixed point from the result, ``frozen`` (stopped on the tolerance tube), the
    result's pole count, why it was kept exactly as read or held by the tube (None if
    not), and the in-loop tube deviation of a faired result (None if not faired)."""

    faired: bool
    kept: bool
    retouched: bool
    before: object
    after: object
    fixed_point_error: float
    frozen: bool
    control_points: int
    kept_exact: str | None = None
    held_by_tube: str | None = None
    deviation_solver: float | None = None


#: stage states a less-fair curve tries, newest first, before its starting state
HISTORY_TRIED = 4
#: retouches from which they run compiled: below it, loading the machine code in each
#: worker costs more than it saves (docs/performance.md)
COMPILED_JOBS = 48
#: curves of a run from which their fairness metrics run compiled (:mod:`..quality.metrics_kernels`,
#: the same values): below it, loading numba costs more than it saves (docs/performance.md)
COMPILED_METRICS = 200


def no_less_fair(state):
    """A faired curve must not be less fair than its input (more curvature variation
    ``int (dk/ds)^2 ds`` or more curvature extrema): such a curve is kept as the input
    itself when its ends and joins allow (:meth:`.RunState.can_keep_input`), else goes back to
    its last stage state that is no less fair; where there is none its joins force it to
    be less fair, and it takes the fairest of its states (its current one, the last stage
    states and its start, by ``int (dk/ds)^2 ds``); then the final projection restores
    the joins. Returns how many curves changed state or were kept as their input."""
    reverted, compiled = 0, _compiled_metrics(state)
    for i, p in state.plans.items():
        # a denoised curve is not reverted: its input is noise (the report still
        # compares them; the estimate drops both measures: tests/test_denoise.py)
        if p.kept or p.noise or not _less_fair(p.curve, p.metrics_in, compiled):
            continue
        reverted += 1
        if state.can_keep_input(i):  # already fairer than any result: written back unchanged
            continue
        if _g2_joined(state, i):  # its joins had to be made G2: the faired state it is
            continue              # (an earlier state or its start would not meet them)
        earlier = [c for c in reversed(p.history) if c is not p.curve][:HISTORY_TRIED]
        fair_enough = next((c for c in earlier if not _less_fair(c, p.metrics_in, compiled)), None)
        if fair_enough is None:  # its joins force it to be less fair than its input:
            # the yardstick is the fairest curve meeting them, so the fairest state
            cands = [p.curve, *earlier, p.curve.with_control(p.anchor)]
            fair_enough = min(cands, key=lambda c: _metrics(c, compiled).curvature_variation)
            if fair_enough is p.curve:  # kept as it is: nothing to project again
                reverted -= 1
        p.curve = fair_enough
    return reverted


def retouch_less_fair(state):
    """A curve still less fair than its input after all of the above: its input
    itself, retouched (:mod:`.retouch`: its own poles moved, degree, knots and
    weights kept) to meet what the final state meets -- the same end points, the
    same end directions (so its joins stay exactly as G1 as they are), its fixed
    points and its length -- with ``int (dk/ds)^2 ds`` minimised, inside the tube; a
    planar input (within ``PLANE_FRACTION`` of the tolerance) in its plane where that
    retouch is no less fair than the input, else free.
    Used when it is no less fair than the input; else (its joins force it to be less
    fair) its forced retouch (:func:`run_retouch`) where that exists, else the curve stays
    as it is; either is reported less fair, with its ratio to the bound. The curves'
    retouches are independent: with many of them they run in ``state.workers``
    processes (:mod:`.workers`), with the same results. With at least
    :data:`COMPILED_JOBS` of them their iterations run compiled (:mod:`.retouch_kernels`):
    the same arithmetic, equal to round-off, at the cost of loading numba's machine code
    once per process."""
    jobs = [job for i, p in state.plans.items() if (job := _retouch_job(state, i, p)) is not None]
    if len(jobs) >= COMPILED_JOBS:  # enough work to pay for loading the machine code
        jobs = [replace(job, compiled=True) for job in jobs]
    tick = lambda done, total: state.phase(Phase("finish", done, total))
    for job, out in zip(jobs, map_jobs(run_retouch, jobs, state.workers,
                                       cost=lambda job: job.curve.n_poles, tick=tick)):
        if out is not None:
            p = state.plans[job.index]
            p.retouched, p.fixed_in = out, list(job.fixed)


@dataclass(frozen=True, eq=False)
class RetouchJob:
    """One less-fair curve's retouch (:func:`run_retouch`): its input, the end points,
    directions, fixed points and length the final state meets, its tube (reference
    polyline and tolerance), its input's metrics, the planes to try (``None``: free),
    the metrics of the run's state and, for a planar input, ``(point, normal, distance)``
    of its plane and how far a forced retouch may leave it."""

    index: int
    curve: NurbsData
    ends: np.ndarray
    dirs: tuple
    fixed: tuple
    length: float | None
    ref: tuple
    tol: float
    reference: object
    normals: tuple
    current: object
    plane: tuple | None
    compiled: bool = False


def run_retouch(job: RetouchJob):
    """The first retouch of ``job`` that is as fair as its input, plane by plane; else
    (its joins force it to be less fair) its forced retouch, no less fair than the run's
    state (:func:`.retouch.retouch_forced`; a planar input within ``PLANE_FRACTION`` of
    the tolerance of its plane; a free or released length free where the result is still
    forced at its own length, else held at the state's); else ``None``."""
    def distance(c, u, ref=job.ref):
        return distances(c, ref, u, job.compiled)
    for normal in job.normals:
        out = retouch.retouch(job.curve, job.ends, list(job.dirs), distance, job.tol,
                              length=job.length, fixed=list(job.fixed),
                              reference=job.reference, normal=normal, compiled=job.compiled)
        if out is not None:
            return out
    # a free or released length is first left free; where the bound at that result's
    # length is no longer above the input's measure (a fairer curve of that length
    # exists, which the minimiser missed) it is held at the state's instead. Where the
    # free try finds nothing, the held one (a special case of it) is not run.
    rejected = False
    for normal in job.normals:  # a planar input stays planar to within PLANE_FRACTION
        out = _forced(job, distance, job.length, normal)
        if out is not None and (job.length is not None or _still_forced(job, out)):
            return out
        rejected |= out is not None
    for normal in job.normals if rejected else ():
        out = _forced(job, distance, job.current.length, normal)
        if out is not None:
            return out
    return None


def _forced(job, distance, length, normal):
    return retouch.retouch_forced(job.curve, job.ends, list(job.dirs), distance, job.tol,
                                  job.current, length=length, fixed=list(job.fixed),
                                  normal=normal, plane=job.plane, compiled=job.compiled)


def _still_forced(job, out) -> bool:
    """A free-length forced result whose own bound is still above the input's measure."""
    v = assess(job.curve, out, job.reference, curve_metrics(out, compiled=job.compiled),
               PLANE_FRACTION * job.tol)
    return v.reason != "not forced"


def _g2_joined(state, i) -> bool:
    """Curve ``i`` has a smooth join that ``continuity = "g2"`` makes curvature continuous."""
    return state.opt.continuity == Continuity.G2 and any((i, e) in state.partner for e in (0, 1))


def _retouch_job(state, i, p) -> RetouchJob | None:
    compiled = _compiled_metrics(state)
    if p.kept or p.noise or not _less_fair(p.curve, p.metrics_in, compiled):
        return None
    g = state.wf.curves[i].geometry
    if not retouch.retouchable(g):
        return None
    if _g2_joined(state, i):
        return None  # the retouch holds tangents, not curvature: a G2 join stays as faired
    dirs = []
    for e in (0, 1):
        v = int(state.graph.curve_ends[i, e])
        mate = state.partner.get((i, e))
        if mate is not None and state.boundary(mate[0]):
            # the partner is exact boundary data: continue its tangent, not the
            # final state's (whose G1 row may not have closed at a micro-hooked edge)
            dirs.append(-state.fixed_outgoing(*mate))
            continue
        held = mate is not None or state.graph.valence[v] > 1
        dirs.append(outgoing(p.curve, e) if held else None)
    u = feet([x for _, x in p.fixed], g)[0] if p.fixed else []
    fixed = [(float(t), x) for t, (_, x) in zip(u, p.fixed)]
    hold = state.mode != LengthMode.FREE and i not in state.length_released  # a band: the input length
    frame = planar_frame(g, atol=PLANE_FRACTION * state.tol)
    # in its plane first; where that leaves no result as fair as the input, free
    normals = ([] if frame is None else [np.cross(frame[1], frame[2])]) + [None]
    plane = None if frame is None else (frame[0], normals[0], PLANE_FRACTION * state.tol)
    return RetouchJob(i, g, p.curve.control[[0, -1]], tuple(dirs), tuple(fixed),
                      p.length_in if hold else None, p.ref, state.tol, p.metrics_in,
                      tuple(normals), _metrics(p.curve, compiled), plane)


def finish(state, steps, t, steady, message):
    projection.project(state)
    state.reverted = 0
    for _ in range(3):  # a revert moves targets and tangents: project and look again
        n = no_less_fair(state)
        if not n:
            break
        state.reverted += n
        projection.project(state)
    retouch_less_fair(state)
    curves = list(state.wf.curves)
    outcome = []
    for i, rec in enumerate(state.wf.curves):
        p = state.plans.get(i)
        if p is None or p.kept:  # not free-form, or already fairer than any result
            outcome.append(CurveOutcome(faired=p is not None, kept=p is not None, retouched=False,
                                        before=rec.geometry, after=rec.geometry,
                                        fixed_point_error=0.0, frozen=False,
                                        control_points=rec.geometry.n_poles,
                                        kept_exact=state.kept_exact.get(i),
                                        held_by_tube=state.held.get(i)))
            continue
        if p.retouched is not None:
            after, fixed = p.retouched, p.fixed_in
            dev = float(distances(after, p.ref, retouch.dense_params(after), state.compiled).max())
        else:
            after, fixed = NurbsData.from_bspline(p.curve), p.fixed
            dev = state.tube_bounds.deviation(i, p.curve, p.ref)
        curves[i] = rec.with_geometry(after)
        err = max([float(np.linalg.norm(after(np.array([u]))[0] - x)) for u, x in fixed] + [0.0])
        outcome.append(CurveOutcome(faired=True, kept=False, retouched=p.retouched is not None,
                                    before=rec.geometry, after=after, fixed_point_error=err,
                                    frozen=p.frozen, control_points=after.n_poles,
                                    held_by_tube="stopped on the tube's boundary" if p.frozen else None,
                                    deviation_solver=dev))
    out = state.wf.with_curves(curves)
    noisy = [state.wf.curves[i].label for i, p in state.plans.items() if p.noise and not p.kept]
    if noisy:
        message += (f"; {len(noisy)} noisy curve(s) started from a smoothing estimate "
                    f"(noise up to {max(p.noise for p in state.plans.values()):.3g})")
    if state.noisy_length_released:
        message += (f"; the length of {len(state.noisy_length_released)} noisy curve(s) was not held "
                    f"({state.names(state.noisy_length_released)}): their input length is "
                    "mostly noise and a smooth curve within the tolerance is shorter "
                    "(--length free, or a band that allows it, says so explicitly)")
    if state.held:
        message += (f"; {len(state.held)} curve(s) held by the tube as their input: their "
                    f"faired state left the tolerance ({state.names(state.held)})")
    if state.kept_exact:
        message += (f"; {len(state.kept_exact)} curve(s) kept exactly as read, no fit within "
                    f"the tolerance ({state.names(state.kept_exact)})")
    if state.length_released:
        message += (f"; the length of {len(state.length_released)} curve(s) could not be held "
                    f"with their joins ({state.names(state.length_released)}): "
                    "tangents at both ends that do not line up bend a nearly straight curve")
    run = dict(flow=state.flow.paper_id, flow_name=state.flow.name, time=t, steps=steps,
               stage_steps=list(state.stage_steps), smallest_step=float(state.smallest_step),
               steady=bool(steady), message=message, tolerance=state.tol,
               fit_tolerance=state.fit_tol, unit=state.wf.unit, workers=state.workers,
               frozen=sum(1 for p in state.plans.values() if p.frozen),
               reverted=state.reverted,
               kept_input=sum(1 for p in state.plans.values() if p.kept),
               retouched=sum(1 for p in state.plans.values() if p.retouched is not None),
               length_released=sorted(state.wf.curves[i].label
                                      for i in state.length_released | state.noisy_length_released),
               denoised=sorted(noisy),
               kept_exact=[dict(curve=state.wf.curves[i].label, reason=r)
                           for i, r in sorted(state.kept_exact.items())],
               held_by_tube=[dict(curve=state.wf.curves[i].label, reason=r)
                             for i, r in sorted(state.held.items())])
    return out, tuple(outcome), run


_METRICS: dict = {}


def _compiled_metrics(state) -> bool:
    return len(state.plans) >= COMPILED_METRICS


def _less_fair(curve, ref, compiled=False) -> bool:
    """More curvature variation ``int (dk/ds)^2 ds`` (1e-9 relative) or more curvature
    extrema than the input's metrics ``ref`` (the report's ``less_fair``). Metrics are
    cached per curve state (the rounds of the final check see the same states again);
    ``compiled``: measured by machine code (the same values)."""
    return less_fair(_metrics(curve, compiled), ref)


def _metrics(curve, compiled=False):
    key = (curve.knots.tobytes(), curve.control.tobytes())
    m = _METRICS.get(key)
    if m is None:
        if len(_METRICS) > 20000:
            _METRICS.clear()
        m = _METRICS[key] = curve_metrics(curve, compiled=compiled)
    return m
