"""Fair a whole wireframe: one coupled flow for every free-form curve of the network.

Each free-form curve becomes a clamped B-spline (:mod:`.fit`) that interpolates its end
points and any interior fixed points; its other control points move under a flow (default
4.12, the bending-energy flow) while, in one linear system per step (:mod:`.network`):

* join positions and fixed points hold exactly (rows on the control points);
* every smooth (G1) join keeps the two curves' tangents on one line, same sense; the line
  may turn (``tangent="free"``, linearised about the lagged direction) or is held;
* corners and free ends keep their tangent directions (fourth-order flows);
* lengths are held (``length="keep"``), kept in a band, or free;
* curves that are not faired (lines, circles, conics by default) are boundary data.

No faired point leaves the ``tolerance`` tube around its input curve: a curve whose next
state would leave it is stopped on the boundary (its state blended back along the last
step) and frozen. A final projection makes G1 directions, positions and lengths exact to
round-off. Time is pseudo-time per curve in steady mode (each curve's step is scaled by
its own time scale ``(L / 2 pi)^order``), physical time with ``time=T``.
"""

from __future__ import annotations

import functools
import time as _time
from dataclasses import dataclass

from threadpoolctl import ThreadpoolController

from ..model.wireframe import Wireframe
from . import finishing, stages
from .joins import join_outcomes
from .options import FairOptions
from .progress import Phase
from .run_state import RunState
from .workers import default_workers

__all__ = ["FairResult", "fair", "BLAS_THREADS"]

#: BLAS threads during a run: its dense systems are small (at most a few hundred
#: unknowns), where OpenBLAS's threads cost more than they give (docs/performance.md,
#: "one BLAS thread"). Restored after.
BLAS_THREADS = 1


@functools.cache
def _blas_controller() -> ThreadpoolController:
    """The process's thread-pool controller, made once (at the first run, numpy's and
    scipy's BLAS loaded): making one scans every loaded library, limiting through it does not."""
    return ThreadpoolController()


@dataclass(frozen=True, eq=False)
class FairResult:
    """The faired wireframe and what happened to each curve and join.

    ``curves[i]``: a :class:`.finishing.CurveOutcome` per INPUT curve; ``joins``: a
    :class:`.joins.JoinOutcome` per join; ``run``: flow, time, steps, steady, message
    and the run's counts (docs/report.md ``run``)."""

    wireframe: Wireframe
    graph: object
    curves: tuple
    joins: tuple
    run: dict
    seconds: float


def fair(wireframe, options: FairOptions | dict | None = None, *, progress=None, phase=None,
         held: dict | None = None, workers: int | None = None) -> FairResult:
    """Fair ``wireframe`` (a :class:`Wireframe`, or build123d / cadquery shapes).

    ``held``: curve index -> reason, curves kept as their input (their joins made exact
    to them), as :func:`fair_file` does with a curve whose faired state left the tube.
    ``workers``: processes for independent per-curve work (default: the usable cores,
    at most 8; 1 keeps everything in this process); the result does not depend on it.
    ``progress(step, t, velocity)`` is called after every flow step, ``phase`` with a
    :class:`~.progress.Phase` as the run starts its curves (one by one), flows and
    finishes (retouch by retouch). Returns a :class:`FairResult`; raises
    :class:`~wireframe_fair.errors.ConstraintError` (which constraint and why) or
    :class:`~wireframe_fair.errors.FlowBlowUp`."""
    if not isinstance(wireframe, Wireframe):
        from ..step import from_shapes

        wireframe = from_shapes(wireframe)
    opt = options if isinstance(options, FairOptions) else FairOptions.from_dict(options or {})
    t0 = _time.perf_counter()
    with _blas_controller().limit(limits=BLAS_THREADS, user_api="blas"):
        state = RunState(wireframe, opt, held, default_workers() if workers is None else workers,
                         phase=phase)
        state.phase(Phase("flow"))
        flowed = stages.run(state, progress)
        state.phase(Phase("finish"))
        out, curves, info = finishing.finish(state, *flowed)
    joins = join_outcomes(state.graph, wireframe, out, state.partner, state.targets, state.end_targets)
    info["options"] = opt.to_dict()
    return FairResult(out, state.graph, curves, tuple(joins), info, _time.perf_counter() - t0)
