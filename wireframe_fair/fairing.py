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

import math
import time as _time
from dataclasses import dataclass

import numpy as np
from threadpoolctl import threadpool_limits

from . import denoise, join_targets, retouch, stack
from . import network as net
from .assembly import basis_at_gauss, quad_data
from .bspline import BSplineCurve
from .errors import ConstraintError, FairingFailed, FlowBlowUp, UsageError
from .flows import get_flow
from .graph import build_graph, end_directions, exact_shape, pair_angle_deg
from .metrics import curve_metrics, length, less_fair
from .nurbs import NurbsData
from .options import FairOptions
from .joins import join_outcomes
from .starting import Plan, assign_fix_points, foot, start_denoised, start_fit
from .tube import deviation, distances, reference, tube_params
from .wireframe import Wireframe

__all__ = ["FairResult", "fair", "FREEFORM_KINDS"]

#: kinds faired under ``only="freeform"``; the others are kept exactly as they are
FREEFORM_KINDS = ("bspline", "other")
#: BLAS threads during a run: its dense systems are small (at most a few hundred
#: unknowns), where OpenBLAS's threads cost more than they give: on 2 cores the noisy
#: curve's P-spline estimate took 8 ms with two threads and 2.7 ms with one at 200
#: samples, 24 ms and 12 ms at 2000 (and spikes of 90-110 ms under load). Restored after.
BLAS_THREADS = 1


@dataclass(frozen=True, eq=False)
class FairResult:
    """The faired wireframe and what happened to each curve and join.

    ``curves[i]``: dict per INPUT curve (faired, before, after, fixed_point_error, frozen,
    control_points); ``joins``: dict per join (ends, kind, angle_in_deg, angle_out_deg,
    position_error, same_sense); ``run``: flow, time, steps, steady, message.
    """

    wireframe: Wireframe
    graph: object
    curves: tuple
    joins: tuple
    run: dict
    seconds: float


def _ends(plan: Plan):
    n = plan.curve.n_control
    return ((0, 1), (n - 1, n - 2))


def _outgoing(curve: BSplineCurve, end: int) -> np.ndarray:
    (i, nb) = ((0, 1), (curve.n_control - 1, curve.n_control - 2))[end]
    v = curve.control[nb] - curve.control[i]
    return v / np.linalg.norm(v)


# --------------------------------------------------------------------------- the run


class _Run:
    def __init__(self, wf: Wireframe, options: FairOptions, held: dict | None = None):
        """``held``: curve index -> why it is kept as its input (boundary data), for
        curves whose faired state left the tolerance tube in an earlier run."""
        self.wf, self.opt = wf, options
        self.held = dict(held or {})
        self.flow = get_flow(options.flow)
        self.graph = build_graph(wf, angle_deg=options.angle)
        self.diag = wf.diagonal()
        self.tol = options.tolerance if options.tolerance is not None else options.tolerance_rel * self.diag
        # the fit is the coarse representation the flow starts from: a fifth of the
        # tolerance keeps it close to the input without interpolating noise
        self.fit_tol = options.fit_tolerance or 0.2 * self.tol
        kinds = FREEFORM_KINDS if options.only == "freeform" else None
        # exact lines and arcs written as B-splines are kept like lines and circles
        # slivers below the merge distance (graph.degenerate) are written back as they are
        self.faired = [i for i, c in enumerate(wf.curves) if i not in self.graph.degenerate
                       and (kinds is None or (c.kind in kinds and exact_shape(c.geometry) is None))]
        if self.flow.order == 2 and options.g1 == "auto" and self._has_g1():
            raise UsageError(f"flow {self.flow.paper_id} ({self.flow.name}) is second order: it can "
                             "hold only positions at joins (G0); G1 joins need a fourth-order flow "
                             "(4.3, 4.4, 4.6, 4.12, 4.18) or --g1 none")
        self.partner = self.graph.smooth_partner() if options.g1 == "auto" else {}
        self.mode, self.band = options.length_mode()
        self.length_released = set()  # curves whose length could not be held (see _project)
        self.noisy_length_released = set()  # noisy curves whose smooth estimate is outside the band
        self._fixed_dirs = {}  # input end directions of curves kept as they are
        self._stack_cache = {}  # active curves -> their stack (:meth:`_stacked`)
        fixes = assign_fix_points(wf, self.faired, options.fix_points, self.tol) if options.fix_points else {}
        self.plans = {}
        #: curve index -> why no fit matched it: kept exactly as read, as boundary data
        self.kept_exact = {}
        for i in self.faired:
            if i in self.held:
                continue
            rec = wf.curves[i]
            fix = fixes.get(i, np.zeros((0, 3)))
            ref = reference(rec.geometry, max(4000, 8 * rec.geometry.n_poles), self.tol)
            noisy = None
            if options.denoise == "auto" and denoise.is_noisy(rec.geometry):
                noisy = start_denoised(rec, options, self.tol, fix, ref)
            try:
                curve, fixed, sigma = noisy or (*start_fit(rec, options, self.fit_tol, fix, self.tol), 0.0)
            except FairingFailed as exc:
                if options.strict:
                    raise FairingFailed(f"{exc.message} (--strict)") from exc
                self.kept_exact[i] = exc.message.split(": ", 1)[-1]
                continue
            # the input's metrics (adaptive: the length the report measures); a denoised
            # curve is not compared with its noise (_no_less_fair), so it needs them only
            # when its length is held: else the fixed 8-point rule per span (the exact
            # metrics of a 2000-pole noisy interpolant cost 0.1 s: near-cusps in every span)
            m_in, L = None, None
            if sigma:
                L = length(rec.geometry, subdivide=1)
                if self.mode != "free" and not self._length_allowed(curve.length(), L):
                    # the input's length is mostly noise: holding it would put the noise back
                    self.noisy_length_released.add(i)
            if not sigma or (self.mode != "free" and i not in self.noisy_length_released):
                m_in = curve_metrics(rec.geometry)
                L = m_in.length
            T = (L / (2 * np.pi)) ** self.flow.order if options.steady else 1.0
            p = Plan(i, curve, rec.geometry, fixed, L, ref, T, noise=sigma)
            p.metrics_in = m_in
            p.ctx = self.flow.prepare(curve)
            self.plans[i] = p
        self.faired = [i for i in self.faired if i not in self.kept_exact and i not in self.held]
        self._targets = self._vertex_targets()
        self._assign_end_targets()
        self._o0 = {(i, e): _outgoing(p.curve, e) for i, p in self.plans.items() for e in (0, 1)}
        self._snap_ends()

    def _flowing(self) -> list:
        """Curves the flow moves: not stopped on the tube, not denoised (a noisy curve's
        start is its estimate: the flow's steady states would bias it by O(tolerance),
        docs/fairing.md "Noisy inputs"; the final projection still makes its joins exact)."""
        return [i for i in self.faired if not self.plans[i].frozen and not self.plans[i].noise]

    def _has_g1(self):
        return any(j.smooth for j in self.graph.joins)

    def _vertex_targets(self):
        """Join position targets: an unfaired curve's exact end if one meets the vertex
        (such a vertex is pinned), else the merged vertex."""
        targets = {v: self.graph.vertices[v] for v in range(self.graph.n_vertices)}
        self._pinned = set()
        for c, rec in enumerate(self.wf.curves):
            if c in self.plans:
                continue
            ends = rec.geometry.end_points()
            for e in (0, 1):
                v = int(self.graph.curve_ends[c, e])
                targets[v] = ends[e]
                self._pinned.add(v)
        return targets

    def _assign_end_targets(self, vertices=None):
        """Per faired end at ``vertices`` (default all), where it goes
        (:func:`.join_targets.end_targets`): no pair of ends that met in the input is
        farther apart in the output."""
        if vertices is None:
            self._end_targets = {}
            self._ends_in = [c.geometry.end_points() for c in self.wf.curves]
            vertices = range(self.graph.n_vertices)
        for v in vertices:
            cs, es = np.nonzero(self.graph.curve_ends == v)
            ends = {(int(c), int(e)): self._ends_in[c][e] for c, e in zip(cs, es)}
            for k in ends:
                self._end_targets.pop(k, None)
            fixed = {k for k in ends if self._boundary(k[0])}
            self._end_targets.update(join_targets.end_targets(
                ends, fixed, self._targets[v], self.diag, self.partner))

    def _end_target(self, i, e):
        return self._end_targets.get((i, e), self._targets[int(self.graph.curve_ends[i, e])])

    mu = 0.0

    def _snap_ends(self):
        """Move each fitted curve's end control points onto the join targets (the fit
        interpolates the input's own end, within the merge distance of the vertex)."""
        for i, p in self.plans.items():
            P = p.curve.control.copy()
            for e, (end, nb) in enumerate(_ends(p)):
                shift = self._end_target(i, e) - P[end]
                P[end] += shift
                P[nb] += shift
            p.curve = p.curve.with_control(P)
            p.anchor = P

    # ----------------------------------------------------------------- constraints
    def _rows(self, active, layout, exact: bool, lengths=None):
        """Constraint rows of the ``active`` curves; ``lengths``: their length gradients
        and current lengths when already computed for the whole network (a stacked step)."""
        rows = net.Rows(layout)
        pos = {i: k for k, i in enumerate(active)}
        done = set()
        for i in active:
            p, c = self.plans[i], pos[i]
            if p.kept:
                continue
            for e, (end, nb) in enumerate(_ends(p)):
                rows.hold(c, end, self._end_target(i, e), f"position:{i}:{e}")
                if self.flow.order == 2:
                    continue
                self._tangent_rows(rows, pos, i, e, end, nb, exact, done)
            for u, target in p.fixed:
                rows.interpolate(p.curve, c, u, target, f"fixed point:{i}")
            self._length_row(rows, c, p, exact, None if lengths is None else
                             (lengths[0][c], float(lengths[1][c])))
        return rows

    def _tangent_rows(self, rows, pos, i, e, end, nb, exact, done):
        p = self.plans[i]
        c = pos[i]
        mate = self.partner.get((i, e))
        if mate is None:
            v = int(self.graph.curve_ends[i, e])
            if self.graph.valence[v] > 1:  # a corner keeps its tangent (its angle)
                rows.tangent_line(c, end, nb, self._o0[(i, e)], f"tangent:{i}:{e}")
            return  # a free end keeps only its position (natural end condition)
        j, f = mate
        if j not in pos:  # fixed or frozen partner: continue its tangent exactly
            o = self._fixed_outgoing(j, f) if self._boundary(j) else _outgoing(self.plans[j].curve, f)
            rows.tangent_line(c, end, nb, -o, f"g1:{i}:{e}")
            return
        if self.opt.tangent == "fixed" or exact:
            d = self._o0[(i, e)] - self._o0[(j, f)] if self.opt.tangent == "fixed" else \
                _outgoing(p.curve, e) - _outgoing(self.plans[j].curve, f)
            rows.tangent_line(c, end, nb, d, f"g1:{i}:{e}")
            return
        key = tuple(sorted([(i, e), (j, f)]))
        if key in done:
            return
        done.add(key)
        q = self.plans[j]
        (qe, qn) = _ends(q)[f]
        d = _outgoing(p.curve, e) - _outgoing(q.curve, f)
        sa = np.linalg.norm(p.curve.control[nb] - p.curve.control[end])
        sb = np.linalg.norm(q.curve.control[qn] - q.curve.control[qe])
        rows.g1_coupled((c, end, nb), (pos[j], qe, qn), d, sa, sb, f"g1:{i}:{e}")

    def _boundary(self, j) -> bool:
        """Curve ``j`` is exact boundary data: not faired, or kept as its input."""
        return j not in self.plans or self.plans[j].kept

    def _fixed_outgoing(self, j, f):
        """Outgoing unit direction of input curve ``j`` at end ``f`` (cached: inputs do
        not change, and every step's rows ask again)."""
        if j not in self._fixed_dirs:
            self._fixed_dirs[j] = end_directions(self.wf.curves[j].geometry) * np.array([[1.0], [-1.0]])
        return self._fixed_dirs[j][f]

    def _length_allowed(self, L, L_in) -> bool:
        """Whether length ``L`` meets the length option for a curve of input length ``L_in``
        (``keep``: to 1e-9)."""
        band = self.band if self.mode == "band" else 1e-9
        return self.mode == "free" or abs(L - L_in) <= band * L_in

    def _length_row(self, rows, c, p, exact: bool = False, known=None):
        if self.mode == "free" or p.index in self.length_released or p.index in self.noisy_length_released:
            return
        target = p.length_in
        if self.mode == "band":
            L = p.curve.length()
            lo, hi = p.length_in * (1 - self.band), p.length_in * (1 + self.band)
            if lo <= L <= hi:
                return
            target = min(max(L, lo), hi)
        g, L = known if known is not None else (None, None)
        rows.length(c, p.curve, target, f"length:{p.index}", p.ctx.get("basis"), precise=exact,
                    gradient=g, current=L)

    # ----------------------------------------------------------------- stepping
    def _stacked(self, active):
        """The :class:`.stack.Stack` of the ``active`` curves (their knots do not change
        during a run, so one per active set), or None where the flow or the curves'
        degrees do not allow one."""
        if self.flow.paper_id not in stack.BATCHED_FLOWS or self.flow.eps_relative:
            return None
        key = tuple(active)
        hit = self._stack_cache.get(key)
        if hit is None:
            curves = [self.plans[i].curve for i in active]
            if len({c.degree for c in curves}) != 1:
                return None
            bases = []
            for i, c in zip(active, curves):
                b = self.plans[i].ctx.get("basis")
                if b is None or not b.matches(c):
                    b = self.plans[i].ctx["basis"] = basis_at_gauss(c)
                bases.append(b)
            samples = [c.basis_matrix(tube_params(c)) for c in curves]
            st = stack.stack(bases, [net.length_rule(c) for c in curves], samples)
            T = np.array([self.plans[i].T for i in active])
            hit = (st, T[st.row_curve], stack.Tube([self.plans[i].ref for i in active]))
            self._stack_cache = {key: hit}  # the active set only shrinks
        return hit

    def _step(self, active, tau, factors=None):
        """New control points of the ``active`` curves after one step of size ``tau``
        (each curve's own pseudo-time scale ``T`` applied, and its local ``factors``):
        stacked where the flow allows (:mod:`.stack`), else curve by curve; a stacked
        system that cannot be solved is redone curve by curve, which names the singular
        curve (:class:`.network.SingularStep`)."""
        f = np.ones(len(active)) if factors is None else np.asarray(factors, float)
        hit = self._stacked(active)
        if hit is not None:
            st, T_rows, _ = hit
            P = st.control([self.plans[i].curve for i in active])
            q = st.quad(P)
            anchor = np.vstack([self.plans[i].anchor for i in active]) if self.mu else None
            f_rows = f[st.row_curve]
            L, rhs = stack.step_system(self.flow, st, q, P, tau * T_rows * f_rows,
                                       tau * self.mu * f_rows, anchor)
            lengths = None if self.mode == "free" else (st.split(st.length_gradients(q)), st.lengths(P))
            rows = self._rows(active, st.layout, exact=False, lengths=lengths)
            C, d = rows.matrix()
            try:
                return [x.copy() for x in st.split(stack.solve_kkt(L, rhs, C, d))]
            except ConstraintError:
                pass
        return self._step_curves(active, tau, f)

    def _step_curves(self, active, tau, factors):
        curves = [self.plans[i].curve for i in active]
        systems = []
        for i, f in zip(active, factors):
            p = self.plans[i]
            q = quad_data(p.curve, p.ctx.get("basis"))
            p.ctx["basis"] = q.basis
            s = self.flow.system(q, p.curve.control, tau * f * p.T, p.ctx)
            if self.mu:
                s = _with_fidelity(s, q, tau * f * self.mu, p.anchor)
            systems.append(s)
        layout = net.Layout(tuple(c.n_control for c in curves), net.extras_of(systems, curves))
        S, rhs = net.block_system(systems, curves, layout)
        rows = self._rows(active, layout, exact=False)
        C, d = rows.matrix()
        return net.solve_network(S, rhs, C, d, layout, rows.labels,
                                 [self.wf.curves[i].label for i in active])

    def _advance(self, active, tau):
        """Extrapolated step (as in :mod:`.stepping`): new controls and error estimate."""
        old = {i: self.plans[i].curve for i in active}
        coarse = self._step(active, tau)
        half = self._step(active, tau / 2)
        for k, i in enumerate(active):
            self.plans[i].curve = old[i].with_control(half[k])
        fine = self._step(active, tau / 2)
        for i in active:
            self.plans[i].curve = old[i]
        err = max(float(np.abs(f - c).max()) / _size(old[i]) for i, f, c in zip(active, fine, coarse))
        new = [2 * f - c for f, c in zip(fine, coarse)]
        return new, err

    def run(self, progress=None):
        """Steady mode: a continuation in the fidelity weight ``mu`` (pseudo-time units),
        each stage run to its steady state; a curve whose stage result would leave the
        tolerance tube keeps the previous stage's (fairest admissible) state. Time mode:
        the plain flow in physical time with error-controlled extrapolated steps."""
        if not self.faired:
            return self._finish(0, 0.0, True, "no free-form curves to fair")
        if not self._flowing():
            return self._finish(0, 0.0, True, "no curve to flow")
        if not self.opt.steady:
            return self._run_time(progress)
        steps, t, tau = 0, 0.0, TAU0
        message = ""
        self.stage_steps, self.smallest_step = [], np.inf
        for mu in FIDELITY_STAGES if self.opt.fidelity else (0.0,):
            active = self._flowing()
            if not active:
                break
            saved = {i: self.plans[i].curve for i in active}
            self.mu = mu
            n, dt, tau, done = self._stage(active, tau, progress, steps)
            self.stage_steps.append(n)
            steps, t = steps + n, t + dt
            if not done:
                message = f"stopped after max_steps={self.opt.max_steps} steps"
                break
            for i in active:
                p = self.plans[i]
                if not p.frozen and deviation(p.curve, p.ref) > 0.9 * self.tol:
                    p.curve, p.frozen = saved[i], True
                p.history.append(p.curve)  # inside the tube: a candidate to return to
            tau = max(TAU0, tau / 100)
        frozen = sum(p.frozen for p in self.plans.values())
        message = message or ("steady state reached" + (f"; {frozen} curve(s) stopped at the "
                                                          "tolerance" if frozen else ""))
        return self._finish(steps, t, not message.startswith("stopped"), message)

    def _stage(self, active, tau, progress, steps0):
        """Euler steps (growing) to the steady state of the current stage, in local
        pseudo-time: a curve whose step would leave the tube far (beyond ``OVERSHOOT``)
        or turn an end tangent over at a G1 join (a cusp) retries with its own step
        smaller (its ``factor``) while the others go on. A curve whose overshoot does not
        shrink with its step (the jump comes from its constraints, e.g. a G1 partner just
        stopped on the tube) is taken as it is and stops on the tube; one that keeps
        flipping stops at its last state. (With one global step, each such curve pulled
        the whole network's step down to ``TAU_MIN`` in turn: a cascade along G1 chains.)"""
        steps, t = 0, 0.0
        factor, flips, far_dev = {}, {}, {}
        while steps0 + steps < self.opt.max_steps:
            active = [i for i in active if not self.plans[i].frozen]
            if not active:
                return steps, t, tau, True
            f = np.array([factor.get(i, 1.0) for i in active])
            try:
                new = self._step(active, tau, f)
            except net.SingularStep as exc:  # spans lost below round-off at this step
                tau = _shrink(tau, 0.25, 1.0, exc)
                continue
            if not all(np.all(np.isfinite(P)) for P in new):
                tau = _shrink(tau, 0.25, 1.0)
                continue
            flipped = self._flipped(active, new)
            if flipped:
                for i in flipped:
                    flips[i] = flips.get(i, 0) + 1
                    if flips[i] > MAX_FLIP_RETRIES:
                        self.plans[i].frozen = True  # stays at its last (admissible) state
                    else:
                        factor[i] = factor.get(i, 1.0) * 0.25
                continue
            _, devs = self._overshoots(active, new)
            retry = [(i, d) for i, d, fi in zip(active, devs, f) if d > OVERSHOOT * self.tol
                     and fi * tau > TAU_MIN and d < 0.8 * far_dev.get(i, np.inf)]
            if retry:
                for i, d in retry:
                    far_dev[i], factor[i] = d, factor.get(i, 1.0) * 0.25
                continue
            flips.clear()
            far_dev.clear()
            vel = self._accept(active, new, tau, devs, f)
            self.smallest_step = min(self.smallest_step, tau * float(f.min()))
            steps, t = steps + 1, t + tau
            if progress is not None:
                progress(steps0 + steps, t, vel)
            if vel < 1e-5 and steps > 2:
                return steps, t, tau, True
            tau = min(GROWTH * tau, 1e6)
        return steps, t, tau, False

    def _run_time(self, progress):
        opt = self.opt
        active = self._flowing()
        t, tau, steps, t_end = 0.0, opt.time / 100, 0, float(opt.time)
        message = ""
        while steps < opt.max_steps:
            active = [i for i in active if not self.plans[i].frozen]
            if not active:
                message = "every curve reached the tolerance tube and was stopped"
                break
            if t >= t_end * (1 - 1e-12):
                break
            tau = min(tau, t_end - t)
            try:
                new, err = self._advance(active, tau)
            except net.SingularStep as exc:
                tau = _shrink(tau, 0.25, t_end, exc)
                continue
            if self._flipped(active, new):
                err = np.inf  # a cusp would form: a smaller step
            if not (err <= opt.rtol) or not all(np.all(np.isfinite(P)) for P in new):
                factor = 0.25 if not np.isfinite(err) else max(0.2, 0.9 * math.sqrt(opt.rtol / err))
                tau = _shrink(tau, factor, t_end)
                continue
            vel = self._accept(active, new, tau)
            steps, t = steps + 1, t + tau
            if progress is not None:
                progress(steps, t, vel)
            tau *= min(4.0, max(0.3, 0.9 * math.sqrt(opt.rtol / max(err, 1e-300))))
        else:
            message = f"stopped after max_steps={opt.max_steps} steps"
        return self._finish(steps, t, t >= t_end * (1 - 1e-12), message or "time reached")

    def _overshoots(self, active, new) -> tuple[bool, list]:
        """Deviation of each candidate; True when one leaves the tube far (beyond
        ``OVERSHOOT`` x tolerance): a step too large for the lagged linearisation (noisy
        input at the first steps), to be retried smaller rather than stopped on the tube."""
        hit = self._stacked(active)
        if hit is not None:
            devs = list(hit[2].deviations(hit[0], np.vstack(new)))
        else:
            devs = [deviation(self.plans[i].curve.with_control(P), self.plans[i].ref)
                    for i, P in zip(active, new)]
        return any(d > OVERSHOOT * self.tol for d in devs), devs

    def _accept(self, active, new, tau, devs=None, factors=None):
        """Take the step (a curve leaving the tube is blended back onto it and stops);
        the largest velocity, relative to each curve's size and own step."""
        vel = 0.0
        f = np.ones(len(active)) if factors is None else factors
        for k, (i, P) in enumerate(zip(active, new)):
            p = self.plans[i]
            old = p.curve
            cand = old.with_control(P)
            dev = devs[k] if devs is not None else deviation(cand, p.ref)
            if dev > 0.9 * self.tol:
                cand = self._blend_to_tube(p, old, cand)
                p.frozen = True
            vel = max(vel, float(np.abs(cand.control - old.control).max()) / (tau * f[k] * _size(old)))
            p.curve = cand
        return vel

    def _blend_to_tube(self, p, old, new):
        lo, hi = 0.0, 1.0
        for _ in range(8):
            mid = 0.5 * (lo + hi)
            c = old.with_control(old.control + mid * (new.control - old.control))
            if deviation(c, p.ref) <= 0.9 * self.tol:
                lo = mid
            else:
                hi = mid
        return old.with_control(old.control + lo * (new.control - old.control))

    def _flipped(self, active, new) -> list:
        """Curves whose end tangent at a G1 join would turn over (against its initial
        sense: a cusp) with control points ``new``."""
        out = []
        for i, P in zip(active, new):
            for e in (0, 1):
                if (i, e) not in self.partner:
                    continue
                (a, b) = ((0, 1), (len(P) - 1, len(P) - 2))[e]
                if (P[b] - P[a]) @ self._o0[(i, e)] <= 0:
                    out.append(i)
                    break
        return out

    # ----------------------------------------------------------------- final
    def _project(self, iterations: int = 8):
        """Make G1 directions, positions, fixed points and lengths exact (minimal change).

        When the rows cannot all hold (a nearly straight curve between G1 joins whose
        tangents do not line up cannot keep its length: bending it lengthens it), each
        curve left with a residual is kept as its input where its joins allow, else its
        length is released (``length_released``, named in the run's message), and the
        projection repeats, so joins and positions stay exact."""
        start = {i: p.curve for i, p in self.plans.items()}
        for attempt in range(5):
            self._project_once(iterations)
            bad = self._residual_curves()
            if bad and self.mode != "free":
                # the input itself holds its length: keep it where its joins allow
                for i in sorted(bad):
                    if self._can_keep_input(i):
                        self.plans[i].kept = True
                self.length_released |= {i for i in bad if not self.plans[i].kept}
                self._project_once(iterations)
            # the smooth correction must stay in the tolerance tube and keep each end's
            # first leg (it carries the tangent): a curve it breaks takes a more local
            # correction (its spread grows) and the projection repeats
            out = [i for i, p in self.plans.items() if not p.kept
                   and (deviation(p.curve, p.ref) > 0.95 * self.tol
                        or _leg_collapsed(start[i], p.curve))]
            if not out:
                return
            if attempt == 4:  # still broken: those curves keep their state from before the
                for i in out:  # projection (a join error is reported, never a cusp)
                    if _leg_collapsed(start[i], self.plans[i].curve):
                        self.plans[i].curve = start[i]
                return  # (one still outside the tube is caught by fair_file's check)
            for i, p in self.plans.items():
                p.curve = start[i]
            for i in out:
                self.plans[i].spread *= 8.0

    def _exact_residual(self, active):
        """The exact constraint rows of the ``active`` curves at their current state:
        ``(layout, rows, C, z, r)`` with ``r = d - C z``."""
        layout = net.Layout(tuple(self.plans[i].curve.n_control for i in active), (0,) * len(active))
        rows = self._rows(active, layout, exact=True)
        C, d = rows.matrix()
        z = np.concatenate([np.zeros(0)] + [self.plans[i].curve.control.T.ravel() for i in active])
        return layout, rows, C, z, d - C @ z

    def _residual_curves(self) -> set:
        active = [i for i in self.plans if not self.plans[i].kept]
        layout, _, C, _, r = self._exact_residual(active)
        if not r.size:
            return set()
        r = np.abs(r)
        out = set()
        for k in np.nonzero(r > 1e-12 * max(self.diag, 1.0))[0]:
            cols = C.indices[C.indptr[k]:C.indptr[k + 1]]
            out |= {active[int(np.searchsorted(layout.offsets, c, side="right")) - 1] for c in cols}
        return out - self.length_released

    def _smooth_metric(self, active):
        """Block-diagonal inverse ``W`` of the projection's metric: per curve
        ``B + (s 2 pi / L)^4 M`` (``B`` the bilaplacian form ``int lap N_i lap N_j ds``, ``M`` the
        mass, ``s`` the curve's ``spread``, 2 at first: the correction reaches about
        ``L / (2 pi s)`` from a join), so the correction that makes the joins exact is the
        smoothest one, spread along the curve, not piled on the control points next to the
        join (which bends the curve there and multiplies its curvature variation)."""
        import scipy.linalg as sla
        import scipy.sparse as sp

        from . import forms
        blocks = []
        for i in active:
            p = self.plans[i]
            q = quad_data(p.curve, p.ctx.get("basis"))
            L = max(float(np.sum(q.ds)), 1e-300)
            K = forms.bilaplace(q) + forms.mass(q) * (p.spread * 2 * np.pi / L) ** 4
            K = K.toarray() if hasattr(K, "toarray") else np.asarray(K)
            K = 0.5 * (K + K.T)
            try:
                Wi = sla.cho_solve(sla.cho_factor(K), np.eye(K.shape[0]))
            except np.linalg.LinAlgError:
                Wi = np.eye(K.shape[0]) * L ** 4
            Wi /= max(float(np.abs(Wi).max()), 1e-300)  # scale: only the shape matters
            blocks += [Wi] * 3
        return sp.block_diag(blocks, format="csr")

    def _project_once(self, iterations: int):
        active = [i for i in self.plans if not self.plans[i].kept]
        if not active:
            return
        W = None
        for _ in range(iterations):
            layout, rows, C, z, r = self._exact_residual(active)
            if not r.size or np.max(np.abs(r)) <= 1e-15 * max(self.diag, 1.0):
                break  # nothing to hold (free ends, length free) or already exact
            import scipy.sparse as sp
            import scipy.sparse.linalg as spla

            if W is None:
                W = self._smooth_metric(active)
            CW = (C @ W).tocsr()
            CC = (CW @ C.T).tocsc()
            # rows that are dependent up to round-off (a straight curve between joins that
            # are almost in line) must not blow the correction up: a ridge, with the
            # Newton iterations recovering the exactness of the consistent rows. The ridge
            # is relative to each row's own diagonal: a row whose poles the metric holds
            # stiffly (the first leg over a micro-span of a hooked fit) is still met
            dg = np.abs(CC.diagonal())
            s = 1.0 / np.sqrt(np.where(dg > 1e-300, dg, 1.0))
            S = sp.diags(s)
            try:
                y = s * spla.splu((S @ CC @ S + 1e-10 * sp.identity(CC.shape[0])).tocsc()
                                  ).solve(s * r)
            except RuntimeError as exc:
                raise ConstraintError(net.singular_message(C, rows.labels)) from exc
            z = z + CW.T @ y
            for k, i in enumerate(active):
                o, n = layout.offsets[k], layout.ns[k]
                self.plans[i].curve = self.plans[i].curve.with_control(z[o: o + 3 * n].reshape(3, n).T)

    def _no_less_fair(self):
        """A faired curve must not be less fair than its input (more curvature variation
        ``int (dk/ds)^2 ds`` or more curvature extrema): such a curve is kept as the input
        itself when its ends and joins allow (:meth:`_can_keep_input`), else goes back to
        its last stage state that is no less fair, else to its starting representation;
        then the final projection restores the joins."""
        reverted = 0
        for i, p in self.plans.items():
            # a denoised curve is not reverted: its input is noise (the report still
            # compares them; the estimate drops both measures: tests/test_denoise.py)
            if p.kept or p.noise or not _less_fair(p.curve, p.metrics_in):
                continue
            reverted += 1
            if self._can_keep_input(i):
                p.kept = True  # already fairer than any result: written back unchanged
                continue
            earlier = [c for c in reversed(p.history) if c is not p.curve][:HISTORY_TRIED]
            p.curve = next((c for c in earlier if not _less_fair(c, p.metrics_in)),
                           p.curve.with_control(p.anchor))
        return reverted

    def _can_keep_input(self, i) -> bool:
        """Whether the input curve itself can stay, unchanged, as boundary data: at each
        G1 join its partner is still faired (it will continue this curve's tangent) or
        the input join is already G1 (``KEEP_G1_DEG``); each end is its vertex's target
        or can become it: a vertex pinned by another curve kept as it is accepts this one
        within the input's own gap there (:meth:`_input_gap`, which the graph already counts as
        meeting: Zylkopf.stp's corners have gaps of 3e-9 to 7e-8 of the diagonal between
        circles and B-splines; the faired curves there still meet the pinned end
        exactly). On success the targets of unpinned vertices move to this curve's exact
        ends."""
        g = self.wf.curves[i].geometry
        ends, dirs = g.end_points(), [self._fixed_outgoing(i, e) for e in (0, 1)]
        for e in (0, 1):
            mate = self.partner.get((i, e))
            if mate is None:
                continue
            j, f = mate
            if not self._boundary(j):
                continue
            if pair_angle_deg(dirs[e], self._fixed_outgoing(j, f)) > KEEP_G1_DEG:
                return False
        verts = [int(self.graph.curve_ends[i, e]) for e in (0, 1)]
        for e, v in enumerate(verts):
            if v in self._pinned and np.linalg.norm(ends[e] - self._targets[v]) > self._input_gap(v):
                return False
        for e, v in enumerate(verts):
            if v not in self._pinned:
                self._targets[v], self._pinned = ends[e].copy(), self._pinned | {v}
        self.plans[i].kept = True  # boundary from here: the ends at its vertices follow it
        self._assign_end_targets(set(verts))
        return True

    def _input_gap(self, v) -> float:
        """The largest distance between two input ends the graph merged into vertex
        ``v`` (at least the merge distance): the merge is transitive, so wing_fuselage's
        #1242 ends 1.1e-6 from the curve that pins its vertex, with a third end
        in between, against a merge distance of 1e-6."""
        c, e = np.nonzero(self.graph.curve_ends == v)
        pts = np.array([self.wf.curves[a].geometry.end_points()[b] for a, b in zip(c, e)])
        spread = float(np.linalg.norm(pts[:, None] - pts[None], axis=2).max()) if len(pts) > 1 else 0.0
        return max(self.graph.merge_tol, spread)

    def _retouch_less_fair(self):
        """A curve still less fair than its input after all of the above: its input
        itself, retouched (:mod:`.retouch`: its own poles moved, degree, knots and
        weights kept) to meet what the final state meets -- the same end points, the
        same end directions (so its joins stay exactly as G1 as they are), its fixed
        points and its length -- with ``int (dk/ds)^2 ds`` minimised, inside the tube.
        Used when it is no less fair than the input; else the curve stays as it is (and
        is reported less fair)."""
        for i, p in self.plans.items():
            if p.kept or p.noise or not _less_fair(p.curve, p.metrics_in):
                continue
            g = self.wf.curves[i].geometry
            if not retouch.retouchable(g):
                continue
            dirs = []
            for e in (0, 1):
                v = int(self.graph.curve_ends[i, e])
                mate = self.partner.get((i, e))
                if mate is not None and self._boundary(mate[0]):
                    # the partner is exact boundary data: continue its tangent, not the
                    # final state's (whose G1 row may not have closed: trj4_pm2's #7891,
                    # a micro-hooked edge, ended 0.003 deg off a curve kept as its input)
                    dirs.append(-self._fixed_outgoing(*mate))
                    continue
                held = mate is not None or self.graph.valence[v] > 1
                dirs.append(_outgoing(p.curve, e) if held else None)
            fixed = [(foot(g, x), x) for _, x in p.fixed]
            hold = self.mode != "free" and i not in self.length_released  # a band: the input length
            out = retouch.retouch(g, p.curve.control[[0, -1]], dirs,
                                  lambda c, u, ref=p.ref: distances(c, ref, u), self.tol,
                                  length=p.length_in if hold else None, fixed=fixed,
                                  reference=p.metrics_in)
            if out is not None:
                p.retouched, p.fixed_in = out, fixed

    def _names(self, indices, shown: int = 5) -> str:
        """Labels of the first ``shown`` curves of ``indices`` and how many more."""
        names = ", ".join(self.wf.curves[i].label for i in sorted(indices)[:shown])
        more = len(indices) - shown
        return names + (f" and {more} more" if more > 0 else "")

    def _finish(self, steps, t, steady, message):
        self._project()
        self.reverted = 0
        for _ in range(3):  # a revert moves targets and tangents: project and look again
            n = self._no_less_fair()
            if not n:
                break
            self.reverted += n
            self._project()
        self._retouch_less_fair()
        curves = list(self.wf.curves)
        outcome = []
        for i, rec in enumerate(self.wf.curves):
            p = self.plans.get(i)
            if p is None or p.kept:  # not free-form, or already fairer than any result
                outcome.append(dict(faired=p is not None, kept=p is not None, retouched=False,
                                    before=rec.geometry,
                                    after=rec.geometry, fixed_point_error=0.0, frozen=False,
                                    control_points=rec.geometry.n_poles,
                                    kept_exact=self.kept_exact.get(i),
                                    held_by_tube=self.held.get(i)))
                continue
            if p.retouched is not None:
                after, fixed = p.retouched, p.fixed_in
                dev = float(distances(after, p.ref, retouch.dense_params(after)).max())
            else:
                after, fixed = NurbsData.from_bspline(p.curve), p.fixed
                dev = deviation(p.curve, p.ref)
            curves[i] = rec.with_geometry(after)
            err = max([float(np.linalg.norm(after(np.array([u]))[0] - x)) for u, x in fixed] + [0.0])
            outcome.append(dict(faired=True, before=rec.geometry, after=after,
                                fixed_point_error=err, frozen=p.frozen, control_points=after.n_poles,
                                kept=False, retouched=p.retouched is not None, deviation_solver=dev,
                                held_by_tube="stopped on the tube's boundary" if p.frozen else None))
        out = self.wf.with_curves(curves)
        noisy = [self.wf.curves[i].label for i, p in self.plans.items() if p.noise and not p.kept]
        if noisy:
            message += (f"; {len(noisy)} noisy curve(s) started from a smoothing estimate "
                        f"(noise up to {max(p.noise for p in self.plans.values()):.3g})")
        if self.noisy_length_released:
            message += (f"; the length of {len(self.noisy_length_released)} noisy curve(s) was not held "
                        f"({self._names(self.noisy_length_released)}): their input length is "
                        "mostly noise and a smooth curve within the tolerance is shorter "
                        "(--length free, or a band that allows it, says so explicitly)")
        if self.held:
            message += (f"; {len(self.held)} curve(s) held by the tube as their input: their "
                        f"faired state left the tolerance ({self._names(self.held)})")
        if self.kept_exact:
            message += (f"; {len(self.kept_exact)} curve(s) kept exactly as read, no fit within "
                        f"the tolerance ({self._names(self.kept_exact)})")
        if self.length_released:
            message += (f"; the length of {len(self.length_released)} curve(s) could not be held "
                        f"with their joins ({self._names(self.length_released)}): "
                        "tangents at both ends that do not line up bend a nearly straight curve")
        run = dict(flow=self.flow.paper_id, flow_name=self.flow.name, time=t, steps=steps,
                   stage_steps=list(getattr(self, "stage_steps", [])),
                   smallest_step=float(getattr(self, "smallest_step", np.inf)),
                   steady=bool(steady), message=message, tolerance=self.tol,
                   fit_tolerance=self.fit_tol, unit=self.wf.unit,
                   frozen=sum(1 for p in self.plans.values() if p.frozen),
                   reverted=getattr(self, "reverted", 0),
                   kept_input=sum(1 for p in self.plans.values() if p.kept),
                   retouched=sum(1 for p in self.plans.values() if p.retouched is not None),
                   length_released=sorted(self.wf.curves[i].label
                                          for i in self.length_released | self.noisy_length_released),
                   denoised=sorted(noisy),
                   kept_exact=[dict(curve=self.wf.curves[i].label, reason=r)
                               for i, r in sorted(self.kept_exact.items())],
                   held_by_tube=[dict(curve=self.wf.curves[i].label, reason=r)
                                 for i, r in sorted(self.held.items())])
        return out, tuple(outcome), run


#: fidelity weights (1 / pseudo-time) of the steady-mode continuation, last = plain flow
FIDELITY_STAGES = (1e4, 1e3, 1e2, 1e1, 1.0, 1e-1, 1e-2, 0.0)
#: first pseudo-time step of a stage (units of each curve's own time scale) and its growth
#: per accepted step
TAU0, GROWTH = 1e-2, 8.0
#: a step taking a curve beyond OVERSHOOT x tolerance from its input is retried 4x
#: smaller, down to TAU_MIN (then the curve stops on the tube as usual)
OVERSHOOT, TAU_MIN = 1.5, 1e-8
#: stage states a less-fair curve tries, newest first, before its starting state
HISTORY_TRIED = 4
#: a G1 join of the input this close to straight lets a curve be kept as it is: the
#: acceptance bound itself (:data:`.acceptance.BOUNDS`), since a kept curve is written
#: back to 16 digits and reads back at its input angle (ec_turbine-A's #7610 meets a kept
#: curve at 7.2e-7 deg: with 1e-7 here it was faired, 3000x the input's curvature variation)
KEEP_G1_DEG = 1e-6
#: smaller retries of a step that would form a cusp before the curve stops where it is
MAX_FLIP_RETRIES = 4


def _with_fidelity(system, q, weight, anchor):
    """Add ``weight int (x - x_anchor) . phi ds`` to a step: the flow plus a pull towards
    the input representation, ``x_t = V - mu (x - x_anchor)`` (a geometric smoothing
    spline at its steady state)."""
    import scipy.sparse as sp

    from . import forms
    from .flows import StepSystem

    M = forms.mass(q)
    if system.scalar:
        return StepSystem(system.lhs + weight * M, system.rhs + weight * (M @ anchor), system.multiplier)
    n = q.n
    extra = system.lhs.shape[0] - 3 * n
    Mk = sp.block_diag([M] * 3 + ([sp.csr_matrix((extra, extra))] if extra else []), format="csr")
    add = np.concatenate([(M @ anchor).T.ravel(), np.zeros(extra)])
    return StepSystem(system.lhs + weight * Mk, system.rhs + weight * add, system.multiplier)


def _leg_collapsed(before: BSplineCurve, after: BSplineCurve) -> bool:
    """An end's first control-polygon leg (which carries the end tangent) shrank below
    1e-3 of what it was (the tangent of the result would be round-off) or turned by
    more than 90 degrees (a G1 join folded into a cusp: seen on ec_turbine-A.stp)."""
    for a, b in ((0, 1), (-1, -2)):
        va = before.control[b] - before.control[a]
        vb = after.control[b] - after.control[a]
        if np.linalg.norm(vb) < 1e-3 * np.linalg.norm(va) or float(va @ vb) <= 0.0:
            return True
    return False


_METRICS: dict = {}


def _less_fair(curve, ref) -> bool:
    """More curvature variation ``int (dk/ds)^2 ds`` (1e-9 relative) or more curvature
    extrema than the input's metrics ``ref`` (the report's ``less_fair``). Metrics are
    cached per curve state (the rounds of the final check see the same states again)."""
    key = (curve.knots.tobytes(), curve.control.tobytes())
    m = _METRICS.get(key)
    if m is None:
        if len(_METRICS) > 20000:
            _METRICS.clear()
        m = _METRICS[key] = curve_metrics(curve)
    return less_fair(m, ref)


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


def _size(curve):
    c = curve.control
    return float(np.linalg.norm(c.max(axis=0) - c.min(axis=0))) or 1.0


# --------------------------------------------------------------------------- public API


def fair(wireframe, options: FairOptions | dict | None = None, *, progress=None,
         held: dict | None = None) -> FairResult:
    """Fair ``wireframe`` (a :class:`Wireframe`, or build123d / cadquery shapes).

    ``held``: curve index -> reason, curves kept as their input (their joins made exact
    to them), as :func:`fair_file` does with a curve whose faired state left the tube.
    Returns a :class:`FairResult`; raises :class:`~wireframe_fair.errors.ConstraintError`
    (which constraint and why) or :class:`~wireframe_fair.errors.FlowBlowUp`."""
    if not isinstance(wireframe, Wireframe):
        from .step import from_shapes

        wireframe = from_shapes(wireframe)
    opt = options if isinstance(options, FairOptions) else FairOptions.from_dict(options or {})
    t0 = _time.perf_counter()
    with threadpool_limits(limits=BLAS_THREADS, user_api="blas"):
        run = _Run(wireframe, opt, held)
        out, curves, info = run.run(progress)
    joins = join_outcomes(run.graph, wireframe, out, run.partner, run._targets, run._end_targets)
    info["options"] = opt.to_dict()
    return FairResult(out, run.graph, curves, tuple(joins), info, _time.perf_counter() - t0)
