"""The state of a whole-network run: which curves are faired and from where, the join
targets their ends go to, and the questions every part of the run asks of it (which
curves flow, which are boundary data, which input tangents a kept curve continues, whether
a curve can stay as its input)."""

from __future__ import annotations

import numpy as np

from ..curves.bspline import end_indices, outgoing
from ..curves.evaluation import end_curvature_vectors
from ..errors import FairingFailed, UsageError
from ..flows import get_flow
from ..model import join_targets
from ..model.graph import build_graph, exact_shape, pair_angle_deg
from ..model.wireframe import Wireframe
from ..modes import Continuity, G1Mode, Only
from ..quality.metrics import curvature_jumps, load_compiled
from ..quality.tube import TubeBounds
from .caches import RunCaches
from .finishing import COMPILED_METRICS
from .options import FairOptions
from .progress import Phase, silent
from .starting import Plan, StartJob, assign_fix_points, length_within, start_curve
from .workers import map_jobs

__all__ = ["RunState", "FREEFORM_KINDS", "KEEP_G1_DEG", "KEEP_G2_JUMP"]

#: kinds faired under ``only="freeform"``; the others are kept exactly as they are
FREEFORM_KINDS = ("bspline", "other")
#: a G1 join of the input this close to straight lets a curve be kept as it is: the
#: acceptance bound itself (:data:`.acceptance.BOUNDS`), since a kept curve is written
#: back to 16 digits and reads back at its input angle (docs/fairing.md)
KEEP_G1_DEG = 1e-6
#: and, with ``continuity = "g2"``, G2 when the curvature vectors differ by at most this
#: (CATIA's measure, :func:`.metrics.curvature_jumps`; the acceptance asks 1e-6)
KEEP_G2_JUMP = 1e-7


class RunState:
    """One run's curves, joins and targets (see the module's docstring)."""

    def __init__(self, wf: Wireframe, options: FairOptions, held: dict | None = None,
                 workers: int = 1, phase=None):
        """``held``: curve index -> why it is kept as its input (boundary data), for
        curves whose faired state left the tolerance tube in an earlier run;
        ``workers``: processes for independent per-curve work (:mod:`.workers`);
        ``phase``: called with a :class:`~.progress.Phase` as the run goes on."""
        self.wf, self.opt, self.workers = wf, options, int(workers)
        self.phase = phase or silent
        self.phase(Phase("start"))
        self.held = dict(held or {})
        self.flow = get_flow(options.flow_id)
        self.graph = build_graph(wf, angle_deg=options.angle)
        self.diag = wf.diagonal()
        self.tol = options.tolerance if options.tolerance is not None else options.tolerance_rel * self.diag
        # the fit is the coarse representation the flow starts from: a fifth of the
        # tolerance keeps it close to the input without interpolating noise
        self.fit_tol = options.fit_tolerance or 0.2 * self.tol
        kinds = FREEFORM_KINDS if options.only == Only.FREEFORM else None
        # exact lines and arcs written as B-splines are kept like lines and circles
        # slivers below the merge distance (graph.degenerate) are written back as they are
        self.faired = [i for i, c in enumerate(wf.curves) if i not in self.graph.degenerate
                       and (kinds is None or (c.kind in kinds and exact_shape(c.geometry) is None))]
        if self.flow.order == 2 and options.g1 == G1Mode.AUTO and self.has_g1():
            raise UsageError(f"flow {self.flow.paper_id} ({self.flow.name}) is second order: it can "
                             "hold only positions at joins (G0); G1 joins need a fourth-order flow "
                             "(4.3, 4.4, 4.6, 4.12, 4.18) or --g1 none")
        self.partner = self.graph.smooth_partner() if options.g1 == G1Mode.AUTO else {}
        self.mode, self.band = options.length_mode()
        self.length_released = set()  # curves whose length could not be held (see projection.project)
        self.noisy_length_released = set()  # noisy curves whose smooth estimate is outside the band
        self.fixed_dirs = {}  # input end directions of curves kept as they are
        self.fixed_kvec = {}  # and their end curvature vectors (G2 joins)
        self.caches = RunCaches()  # stacks, exact lengths, tubes and rows kept between steps
        self.tube_bounds = TubeBounds()  # sure bounds of the curves' tube distances
        self.mu = 0.0  # the fidelity weight of the current stage
        self.stage_steps, self.smallest_step, self.reverted = [], np.inf, 0
        fixes = assign_fix_points(wf, self.faired, options.fix_points, self.tol) if options.fix_points else {}
        self.plans = {}
        #: curve index -> why no fit matched it: kept exactly as read, as boundary data
        self.kept_exact = {}
        starting = [i for i in self.faired if i not in self.held]
        # as many curves as the finishing measures compiled: their inputs' metrics and
        # the run's tube queries too (the same values), the machine code loaded before
        # the workers fork
        self.compiled = len(starting) >= COMPILED_METRICS
        if self.compiled:
            load_compiled()
        jobs = [StartJob(wf.curves[i], options, self.tol, self.fit_tol, fixes.get(i, np.zeros((0, 3))),
                         self.mode, self.band, self.compiled) for i in starting]
        tick = lambda done, total: self.phase(Phase("start", done, total))
        for i, st in zip(starting, map_jobs(start_curve, jobs, self.workers,
                                            cost=lambda job: job.rec.geometry.n_poles, tick=tick)):
            if st.failure is not None:
                if options.strict:
                    raise FairingFailed(f"{st.failure} (--strict)")
                self.kept_exact[i] = st.failure.split(": ", 1)[-1]
                continue
            if st.length_released:
                self.noisy_length_released.add(i)
            rec, curve, L = wf.curves[i], st.curve, st.length_in
            T = (L / (2 * np.pi)) ** self.flow.order if options.steady else 1.0
            p = Plan(i, curve, rec.geometry, st.fixed, L, st.ref, T, noise=st.sigma)
            p.metrics_in = st.metrics_in
            p.ctx = self.flow.prepare(curve)
            self.plans[i] = p
        self.faired = [i for i in self.faired if i not in self.kept_exact and i not in self.held]
        self.targets = self.vertex_targets()
        self.assign_end_targets()
        self.initial_out = {(i, e): outgoing(p.curve, e) for i, p in self.plans.items() for e in (0, 1)}
        self.snap_ends()

    def flowing(self) -> list:
        """Curves the flow moves: not stopped on the tube, not denoised (a noisy curve's
        start is its estimate: the flow's steady states would bias it by O(tolerance),
        docs/fairing.md "Noisy inputs"; the final projection still makes its joins exact)."""
        return [i for i in self.faired if not self.plans[i].frozen and not self.plans[i].noise]

    def has_g1(self):
        return any(j.smooth for j in self.graph.joins)

    def vertex_targets(self):
        """Join position targets: an unfaired curve's exact end if one meets the vertex
        (such a vertex is pinned), else the merged vertex."""
        targets = {v: self.graph.vertices[v] for v in range(self.graph.n_vertices)}
        self.pinned = set()
        for c, rec in enumerate(self.wf.curves):
            if c in self.plans:
                continue
            ends = rec.geometry.end_points()
            for e in (0, 1):
                v = int(self.graph.curve_ends[c, e])
                targets[v] = ends[e]
                self.pinned.add(v)
        return targets

    def assign_end_targets(self, vertices=None):
        """Per faired end at ``vertices`` (default all), where it goes
        (:func:`.join_targets.end_targets`): no pair of ends that met in the input is
        farther apart in the output."""
        if vertices is None:
            self.end_targets = {}
            self.ends_in = [c.geometry.end_points() for c in self.wf.curves]
            vertices = range(self.graph.n_vertices)
        for v in vertices:
            cs, es = np.nonzero(self.graph.curve_ends == v)
            ends = {(int(c), int(e)): self.ends_in[c][e] for c, e in zip(cs, es)}
            for k in ends:
                self.end_targets.pop(k, None)
            fixed = {k for k in ends if self.boundary(k[0])}
            self.end_targets.update(join_targets.end_targets(
                ends, fixed, self.targets[v], self.diag, self.partner))

    def end_target(self, i, e):
        return self.end_targets.get((i, e), self.targets[int(self.graph.curve_ends[i, e])])

    def snap_ends(self):
        """Move each fitted curve's end control points onto the join targets (the fit
        interpolates the input's own end, within the merge distance of the vertex)."""
        for i, p in self.plans.items():
            P = p.curve.control.copy()
            for e, (end, nb) in enumerate(end_indices(p.curve.n_control)):
                shift = self.end_target(i, e) - P[end]
                P[end] += shift
                P[nb] += shift
            p.curve = p.curve.with_control(P)
            p.anchor = P

    def boundary(self, j) -> bool:
        """Curve ``j`` is exact boundary data: not faired, or kept as its input."""
        return j not in self.plans or self.plans[j].kept

    def fixed_outgoing(self, j, f):
        """Outgoing unit direction of input curve ``j`` at end ``f`` (cached: inputs do
        not change, and every step's rows ask again)."""
        if j not in self.fixed_dirs:
            self.fixed_dirs[j] = self.wf.curves[j].geometry.end_directions * np.array([[1.0], [-1.0]])
        return self.fixed_dirs[j][f]

    def fixed_curvature(self, j, f):
        """Curvature vector of input curve ``j`` at end ``f`` (cached like the directions)."""
        if j not in self.fixed_kvec:
            self.fixed_kvec[j] = end_curvature_vectors(self.wf.curves[j].geometry)
        return self.fixed_kvec[j][f]

    def length_allowed(self, L, L_in) -> bool:
        """Whether length ``L`` meets the length option for a curve of input length ``L_in``
        (``keep``: to 1e-9)."""
        return length_within(self.mode, self.band, L, L_in)

    def names(self, indices, shown: int = 5) -> str:
        """Labels of the first ``shown`` curves of ``indices`` and how many more."""
        names = ", ".join(self.wf.curves[i].label for i in sorted(indices)[:shown])
        more = len(indices) - shown
        return names + (f" and {more} more" if more > 0 else "")

    def can_keep_input(self, i) -> bool:
        """Whether the input curve itself can stay, unchanged, as boundary data: at each
        G1 join its partner is still faired (it will continue this curve's tangent) or
        the input join is already G1 (``KEEP_G1_DEG``; with ``continuity = "g2"`` every
        smooth join must already be G2 within ``KEEP_G2_JUMP``); each end is its vertex's target
        or can become it: a vertex pinned by another curve kept as it is accepts this one
        within the input's own gap there (:meth:`input_gap`, which the graph already counts
        as meeting; the faired curves there still meet the pinned end exactly). On success
        the targets of unpinned vertices move to this curve's exact ends."""
        g = self.wf.curves[i].geometry
        ends, dirs = g.end_points(), [self.fixed_outgoing(i, e) for e in (0, 1)]
        for e in (0, 1):
            mate = self.partner.get((i, e))
            if mate is None:
                continue
            j, f = mate
            # G2: a faired partner would have to take this input's curvature as well as its
            # tangent, which the tolerance rarely leaves room for; keep only a G2 input join
            if self.opt.continuity == Continuity.G2 and \
                    curvature_jumps(self.fixed_curvature(i, e), self.fixed_curvature(j, f),
                                    1.0 / self.diag)[0] > KEEP_G2_JUMP:
                return False
            if not self.boundary(j):
                continue
            if pair_angle_deg(dirs[e], self.fixed_outgoing(j, f)) > KEEP_G1_DEG:
                return False
        verts = [int(self.graph.curve_ends[i, e]) for e in (0, 1)]
        for e, v in enumerate(verts):
            if v in self.pinned and np.linalg.norm(ends[e] - self.targets[v]) > self.input_gap(v):
                return False
        for e, v in enumerate(verts):
            if v not in self.pinned:
                self.targets[v], self.pinned = ends[e].copy(), self.pinned | {v}
        self.plans[i].kept = True  # boundary from here: the ends at its vertices follow it
        self.assign_end_targets(set(verts))
        return True

    def input_gap(self, v) -> float:
        """The largest distance between two input ends the graph merged into vertex
        ``v`` (at least the merge distance): the merge is transitive, so an end may lie
        farther than the merge distance from the curve that pins its vertex."""
        c, e = np.nonzero(self.graph.curve_ends == v)
        pts = np.array([self.wf.curves[a].geometry.end_points()[b] for a, b in zip(c, e)])
        spread = float(np.linalg.norm(pts[:, None] - pts[None], axis=2).max()) if len(pts) > 1 else 0.0
        return max(self.graph.merge_tol, spread)
