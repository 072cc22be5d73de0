"""The network in pseudo-time: the steady mode's fidelity stages, each stepped to its
steady state in local pseudo-time (a curve whose step would leave the tube far or turn an
end over retries with its own smaller step), and the time mode's extrapolated steps.
A step is one stacked saddle-point solve where the flow allows (:mod:`.stack`), else
curve by curve."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..constraints import projection, rows as constraint_rows
from ..curves.bspline import control_size, control_sizes, end_indices
from ..errors import ConstraintError, FlowBlowUp
from ..flows import network as net
from ..flows import stack
from ..flows.assembly import basis_for, quad_data
from ..modes import Continuity, LengthMode
from ..quality.tube import Tube, deviation, sample_matrix
from . import polish

__all__ = ["run", "step", "stage", "pseudo_time_steps", "physical_time_steps", "NetworkStep",
           "FIDELITY_STAGES", "TAU0", "GROWTH", "TAU_MAX", "OVERSHOOT", "TAU_MIN",
           "MAX_FLIP_RETRIES"]

#: fidelity weights (1 / pseudo-time) of the steady-mode continuation, last = plain flow
FIDELITY_STAGES = (1e4, 1e3, 1e2, 1e1, 1.0, 1e-1, 1e-2, 0.0)
#: first pseudo-time step of a stage (units of each curve's own time scale) and its growth
#: per accepted step
TAU0, GROWTH = 1e-2, 8.0
#: the largest pseudo-time step (each curve's time scales): far past the slowest mode,
#: where the step of a flow like ``mv`` saturates
TAU_MAX = 1e6
#: a step taking a curve beyond OVERSHOOT x tolerance from its input is retried 4x
#: smaller, down to TAU_MIN (then the curve stops on the tube as usual)
OVERSHOOT, TAU_MIN = 1.5, 1e-8
#: smaller retries of a step that would form a cusp before the curve stops where it is
MAX_FLIP_RETRIES = 4


def stacked(state, active):
    """The :class:`.stack.Stack` of the ``active`` curves (their knots do not change
    during a run, so one per active set), or None where the flow or the curves'
    degrees do not allow one."""
    if state.flow.paper_id not in stack.BATCHED_FLOWS or state.flow.eps_relative:
        return None
    return state.caches.stack.get(tuple(active), lambda: _stacked(state, active))


def _stacked(state, active):
    curves = [state.plans[i].curve for i in active]
    if len({c.degree for c in curves}) != 1:
        return None
    bases, samples = [], []
    for i, c in zip(active, curves):
        ctx = state.plans[i].ctx
        b = ctx["basis"] = basis_for(c, ctx.get("basis"))
        bases.append(b)
        samples.append(sample_matrix(c))
    st = stack.stack(bases, [net.length_rule(c) for c in curves], samples)
    T = np.array([state.plans[i].T for i in active])
    if state.caches.tube is None:
        state.caches.tube = _whole_tube(state)
    pos, whole = state.caches.tube
    return st, T[st.row_curve], whole.subset([pos[i] for i in active])


def _whole_tube(state):
    """Every faired curve's tube (the active sets' are taken from it), and each
    curve's position in it."""
    tubed = [i for i, p in state.plans.items() if p.ref is not None]
    return {i: k for k, i in enumerate(tubed)}, Tube([state.plans[i].ref for i in tubed], state.compiled)


def step(state, active, tau, factors=None):
    """New control points of the ``active`` curves after one step of size ``tau``
    (each curve's own pseudo-time scale ``T`` applied, and its local ``factors``):
    stacked where the flow allows (:mod:`.stack`), else curve by curve; a stacked
    system that cannot be solved is redone curve by curve, which names the singular
    curve (:class:`.network.SingularStep`)."""
    f = np.ones(len(active)) if factors is None else np.asarray(factors, float)
    hit = stacked(state, active)
    if hit is not None:
        st, T_rows, _ = hit
        P = st.control([state.plans[i].curve for i in active])
        q = st.quad(P)
        anchor = np.vstack([state.plans[i].anchor for i in active]) if state.mu else None
        f_rows = f[st.row_curve]
        L, rhs = stack.step_system(state.flow, st, q, P, tau * T_rows * f_rows,
                                   tau * state.mu * f_rows, anchor)
        lengths = None if state.mode == LengthMode.FREE else (st.split(st.length_gradients(q)), st.lengths(P))
        rows = constraint_rows.rows(state, active, st.layout, exact=False, lengths=lengths)
        C, d = rows.matrix()
        try:
            return [x.copy() for x in st.split(stack.solve_kkt(L, rhs, C, d))]
        except ConstraintError:
            pass
    return step_curves(state, active, tau, f)


def step_curves(state, active, tau, factors):
    curves = [state.plans[i].curve for i in active]
    systems = []
    for i, f in zip(active, factors):
        p = state.plans[i]
        q = quad_data(p.curve, p.ctx.get("basis"))
        p.ctx["basis"] = q.basis
        s = state.flow.system(q, p.curve.control, tau * f * p.T, p.ctx)
        if state.mu:
            s = _with_fidelity(s, q, tau * f * state.mu, p.anchor)
        systems.append(s)
    layout = net.Layout(tuple(c.n_control for c in curves), net.extras_of(systems, curves))
    S, rhs = net.block_system(systems, curves, layout)
    rows = constraint_rows.rows(state, active, layout, exact=False)
    C, d = rows.matrix()
    return net.solve_network(S, rhs, C, d, layout, rows.labels,
                             [state.wf.curves[i].label for i in active])


def advance(state, active, tau):
    """Extrapolated step (as in :mod:`.stepping`): new controls and error estimate."""
    old = {i: state.plans[i].curve for i in active}
    coarse = step(state, active, tau)
    half = step(state, active, tau / 2)
    for k, i in enumerate(active):
        state.plans[i].curve = old[i].with_control(half[k])
    fine = step(state, active, tau / 2)
    for i in active:
        state.plans[i].curve = old[i]
    err = max(float(np.abs(f - c).max()) / control_size(old[i]) for i, f, c in zip(active, fine, coarse))
    new = [2 * f - c for f, c in zip(fine, coarse)]
    return new, err


def run(state, progress=None):
    """Steady mode: a continuation in the fidelity weight ``mu`` (pseudo-time units),
    each stage run to its steady state; a curve whose stage result would leave the
    tolerance tube keeps the previous stage's (fairest admissible) state. Time mode:
    the plain flow in physical time with error-controlled extrapolated steps."""
    if not state.faired:
        return (0, 0.0, True, "no free-form curves to fair")
    if not state.flowing():
        return (0, 0.0, True, "no curve to flow")
    if not state.opt.steady:
        return run_time(state, progress)
    if state.opt.continuity == Continuity.G2:
        # the start made G2 by the smoothest change first: the curvature rows, linearised
        # about a start far from them, would otherwise move a curve in one step by more
        # than any step size controls, and the tube would stop it there
        projection.project_once(state, projection.NEWTON_ITERATIONS)
    steps, t, tau = 0, 0.0, TAU0
    message = ""
    for mu in FIDELITY_STAGES if state.opt.fidelity else (0.0,):
        active = state.flowing()
        if not active:
            break
        saved = {i: state.plans[i].curve for i in active}
        state.mu = mu
        n, dt, tau, done = stage(state, active, tau, progress, steps)
        if done and mu == 0.0 and state.flow.paper_id in polish.SATURATING:
            n += polish.polish(state, active, lambda st, act: step(st, act, TAU_MAX),
                               overshoots, flipped_curves)
        state.stage_steps.append(n)
        steps, t = steps + n, t + dt
        if not done:
            message = f"stopped after max_steps={state.opt.max_steps} steps"
            break
        for i in active:
            p = state.plans[i]
            if not p.frozen and state.tube_bounds.exceeds(i, p.curve, p.ref, 0.9 * state.tol):
                p.curve, p.frozen = saved[i], True
            p.history.append(p.curve)  # inside the tube: a candidate to return to
        tau = max(TAU0, tau / 100)
    frozen = sum(p.frozen for p in state.plans.values())
    message = message or ("steady state reached" + (f"; {frozen} curve(s) stopped at the "
                                                      "tolerance" if frozen else ""))
    return (steps, t, not message.startswith("stopped"), message)


@dataclass(frozen=True)
class NetworkStep:
    """One accepted step of the network: its number and the time reached (in the stage,
    or in the run for the time mode), the step size taken and the next one, and the
    largest velocity (relative to each curve's size and own step)."""

    number: int
    t: float
    tau: float
    next_tau: float
    velocity: float


def pseudo_time_steps(state, active, tau):
    """The accepted Euler steps (growing) of the current stage in local pseudo-time, as a
    generator of :class:`NetworkStep` that ends when every curve has stopped: a curve
    whose step would leave the tube far (beyond ``OVERSHOOT``) or turn an end tangent
    over at a G1 join (a cusp) retries with its own step smaller (its ``factor``) while
    the others go on. A curve whose overshoot does not shrink with its step (the jump
    comes from its constraints, e.g. a G1 partner just stopped on the tube) is taken as
    it is and stops on the tube; one that keeps flipping stops at its last state. A
    factor grows back (``GROWTH`` per accepted step, to 1): left small, a curve crawls
    in its own tiny pseudo-time and the stage never reaches its steady state. (With
    one global step, each such curve pulled the whole network's step down to
    ``TAU_MIN`` in turn: a cascade along G1 chains.)"""
    n, t = 0, 0.0
    factor, flips, far_dev = {}, {}, {}
    while True:
        active = [i for i in active if not state.plans[i].frozen]
        if not active:
            return
        f = np.array([factor.get(i, 1.0) for i in active])
        try:
            new = step(state, active, tau, f)
        except net.SingularStep as exc:  # spans lost below round-off at this step
            tau = _shrink(tau, 0.25, 1.0, exc)
            continue
        if not all(np.all(np.isfinite(P)) for P in new):
            tau = _shrink(tau, 0.25, 1.0)
            continue
        flipped = flipped_curves(state, active, new)
        if flipped:
            for i in flipped:
                flips[i] = flips.get(i, 0) + 1
                if flips[i] > MAX_FLIP_RETRIES:
                    state.plans[i].frozen = True  # stays at its last (admissible) state
                else:
                    factor[i] = factor.get(i, 1.0) * 0.25
            continue
        devs = overshoots(state, active, new)
        retry = [(i, d) for i, d, fi in zip(active, devs, f) if d > OVERSHOOT * state.tol
                 and fi * tau > TAU_MIN and d < 0.8 * far_dev.get(i, np.inf)]
        if retry:
            for i, d in retry:
                far_dev[i], factor[i] = d, factor.get(i, 1.0) * 0.25
            continue
        flips.clear()
        far_dev.clear()
        vel = accept(state, active, new, tau, devs, f)
        for i in factor:  # a curve slowed for a retry catches up again, as tau grows
            factor[i] = min(1.0, factor[i] * GROWTH)
        state.smallest_step = min(state.smallest_step, tau * float(f.min()))
        n, t = n + 1, t + tau
        nxt = min(GROWTH * tau, TAU_MAX)
        yield NetworkStep(n, t, tau, nxt, vel)
        tau = nxt


def stage(state, active, tau, progress, steps0):
    """The current stage's steps (:func:`pseudo_time_steps`) to its steady state (the
    largest velocity below 1e-5 after at least three steps) or to ``max_steps``:
    ``(steps, time, step size to go on with, steady)``."""
    steps, t = 0, 0.0
    if steps0 >= state.opt.max_steps:
        return steps, t, tau, False
    for s in pseudo_time_steps(state, active, tau):
        steps, t = s.number, s.t
        if progress is not None:
            progress(steps0 + steps, t, s.velocity)
        if s.velocity < 1e-5 and steps > 2:
            return steps, t, s.tau, True
        tau = s.next_tau
        if steps0 + steps >= state.opt.max_steps:
            return steps, t, tau, False
    return steps, t, tau, True


def physical_time_steps(state, active, tau, t_end):
    """The accepted extrapolated steps of the plain flow in physical time up to
    ``t_end``, error-controlled (``rtol``), as a generator of :class:`NetworkStep` that
    ends at ``t_end`` or when every curve has stopped on the tube."""
    opt = state.opt
    n, t = 0, 0.0
    while True:
        active = [i for i in active if not state.plans[i].frozen]
        if not active or t >= t_end * (1 - 1e-12):
            return
        tau = min(tau, t_end - t)
        try:
            new, err = advance(state, active, tau)
        except net.SingularStep as exc:
            tau = _shrink(tau, 0.25, t_end, exc)
            continue
        if flipped_curves(state, active, new):
            err = np.inf  # a cusp would form: a smaller step
        if not (err <= opt.rtol) or not all(np.all(np.isfinite(P)) for P in new):
            factor = 0.25 if not np.isfinite(err) else max(0.2, 0.9 * math.sqrt(opt.rtol / err))
            tau = _shrink(tau, factor, t_end)
            continue
        vel = accept(state, active, new, tau)
        n, t = n + 1, t + tau
        nxt = tau * min(4.0, max(0.3, 0.9 * math.sqrt(opt.rtol / max(err, 1e-300))))
        yield NetworkStep(n, t, tau, nxt, vel)
        tau = nxt


def run_time(state, progress):
    """The time mode (:func:`physical_time_steps` to ``time``, at most ``max_steps``):
    ``(steps, time, reached, message)``. The start is first projected onto the
    constraints: a join the run makes G1 would otherwise be closed by the first step
    whatever its size, an error no smaller step reduces."""
    opt = state.opt
    active = state.flowing()
    projection.project_once(state, projection.NEWTON_ITERATIONS)
    t_end = float(opt.time)
    steps, t, message = 0, 0.0, ""
    stopped = f"stopped after max_steps={opt.max_steps} steps"
    if opt.max_steps <= 0:
        message = stopped
    else:
        for s in physical_time_steps(state, active, opt.time / 100, t_end):
            steps, t = s.number, s.t
            if progress is not None:
                progress(steps, t, s.velocity)
            if steps >= opt.max_steps:
                message = stopped
                break
        else:
            if all(state.plans[i].frozen for i in active):
                message = "every curve reached the tolerance tube and was stopped"
    return (steps, t, t >= t_end * (1 - 1e-12), message or "time reached")


def overshoots(state, active, new) -> list:
    """Deviation of each candidate from its input; one beyond ``OVERSHOOT`` x tolerance
    took a step too large for the lagged linearisation (noisy input at the first
    steps), to be retried smaller rather than stopped on the tube."""
    known = state.tube_bounds
    plans = [state.plans[i] for i in active]
    bounds = known.bounds(active, [p.curve for p in plans], new)
    sure = known.inside_all(active, [p.ref for p in plans], bounds, 0.9 * state.tol)
    # a step that surely stays inside needs no query
    devs = [float(b) if ok else None for b, ok in zip(bounds, sure)]
    todo = [k for k, d in enumerate(devs) if d is None]
    if not todo:
        return devs
    hit = stacked(state, active)
    if hit is not None:
        exact = hit[2].deviations(hit[0], np.vstack(new), todo)
        for k in todo:
            devs[k] = float(exact[k])
    else:
        for k in todo:
            p = state.plans[active[k]]
            devs[k] = deviation(p.curve.with_control(new[k]), p.ref)
    return devs


def accept(state, active, new, tau, devs=None, factors=None):
    """Take the step (a curve leaving the tube is blended back onto it and stops);
    the largest velocity, relative to each curve's size and own step."""
    vel = 0.0
    f = np.ones(len(active)) if factors is None else factors
    before = [state.plans[i].curve for i in active]
    P0 = np.vstack([c.control for c in before])
    starts = np.concatenate([[0], np.cumsum([c.n_control for c in before])[:-1]])
    moved = np.maximum.reduceat(np.abs(np.vstack(new) - P0), starts).max(axis=1)
    sizes = control_sizes(P0, starts)
    for k, (i, P) in enumerate(zip(active, new)):
        p, old = state.plans[i], before[k]
        cand = old.with_control(P)
        dev = devs[k] if devs is not None else deviation(cand, p.ref)
        if dev > 0.9 * state.tol:
            cand = blend_to_tube(state, p, old, cand)
            p.frozen = True
            moved[k] = np.abs(cand.control - old.control).max()
        else:
            state.tube_bounds.record(i, cand, dev)
        vel = max(vel, float(moved[k]) / (tau * f[k] * float(sizes[k])))
        p.curve = cand
    return vel


def blend_to_tube(state, p, old, new):
    lo, hi = 0.0, 1.0
    for _ in range(8):
        mid = 0.5 * (lo + hi)
        c = old.with_control(old.control + mid * (new.control - old.control))
        if deviation(c, p.ref) <= 0.9 * state.tol:
            lo = mid
        else:
            hi = mid
    return old.with_control(old.control + lo * (new.control - old.control))


def flipped_curves(state, active, new) -> list:
    """Curves whose end tangent at a G1 join would turn over (against its initial
    sense: a cusp) with control points ``new``."""
    out = []
    for i, P in zip(active, new):
        for e in (0, 1):
            if (i, e) not in state.partner:
                continue
            (a, b) = end_indices(len(P))[e]
            if (P[b] - P[a]) @ state.initial_out[(i, e)] <= 0:
                out.append(i)
                break
    return out


def _with_fidelity(system, q, weight, anchor):
    """Add ``weight int (x - x_anchor) . phi ds`` to a step: the flow plus a pull towards
    the input representation, ``x_t = V - mu (x - x_anchor)`` (a geometric smoothing
    spline at its steady state)."""
    import scipy.sparse as sp

    from ..flows import forms
    from ..flows import StepSystem

    M = forms.mass(q)
    if system.scalar:
        return StepSystem(system.lhs + weight * M, system.rhs + weight * (M @ anchor), system.multiplier)
    n = q.n
    extra = system.lhs.shape[0] - 3 * n
    Mk = sp.block_diag([M] * 3 + ([sp.csr_matrix((extra, extra))] if extra else []), format="csr")
    add = np.concatenate([(M @ anchor).T.ravel(), np.zeros(extra)])
    return StepSystem(system.lhs + weight * Mk, system.rhs + weight * add, system.multiplier)


def _shrink(tau, factor, scale, cause=None):
    """A rejected step: the smaller step; when it collapses, ``cause`` (the error that
    made every step fail, e.g. a :class:`.network.SingularStep` naming its curve) or
    FlowBlowUp."""
    tau *= factor
    if tau < 1e-14 * scale:
        if cause is not None:
            raise cause
        raise FlowBlowUp("the step size collapsed; the flow cannot proceed from this network "
                         "(check for degenerate curves)")
    return tau


