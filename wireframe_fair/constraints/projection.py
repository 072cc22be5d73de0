"""The final projection: the smallest smooth change of the faired curves that makes
G1 directions, positions, fixed points and lengths exact to round-off (Newton on the exact
rows, in a metric that spreads the correction along each curve); a curve whose length
cannot be held with its joins is kept as its input or released."""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from ..curves.bspline import BSplineCurve, end_indices
from ..errors import ConstraintError
from ..flows import network as net
from ..flows import stack
from ..flows.assembly import basis_for, block_diag, quad_from_basis
from ..modes import LengthMode
from . import rows as constraint_rows

__all__ = ["project", "exact_residual", "residual_curves", "smooth_metric", "metric_blocks", "MetricBlock", "project_once",
           "NEWTON_ITERATIONS"]

#: Newton iterations of one projection onto the exact rows
NEWTON_ITERATIONS = 8
#: a largest residual within this fraction of the model's size (a hundredth of what
#: :func:`residual_curves` calls beyond round-off) is round-off: Newton has converged, and
#: iterating on would only move the poles by round-off
CONVERGED = 1e-14
#: growth of the largest residual from one Newton iterate to the next that counts as
#: diverging (the iterate before is kept); Newton from a far start may grow it a little
#: before it converges, so only a blow-up counts
DIVERGED = 1e6


def project(state, iterations: int = NEWTON_ITERATIONS):
    """Make G1 directions, positions, fixed points and lengths exact (minimal change).

    When the rows cannot all hold (a nearly straight curve between G1 joins whose
    tangents do not line up cannot keep its length: bending it lengthens it), each
    curve left with a residual is kept as its input where its joins allow, else its
    length is released (``length_released``, named in the run's message), and the
    projection repeats, so joins and positions stay exact."""
    start = {i: p.curve for i, p in state.plans.items()}
    for attempt in range(5):
        done = project_once(state, iterations)
        bad = residual_curves(state, done)
        if bad and state.mode != LengthMode.FREE:
            # the input itself holds its length: keep it where its joins allow
            for i in sorted(bad):
                state.can_keep_input(i)  # marks the curve kept where it can stay
            state.length_released |= {i for i in bad if not state.plans[i].kept}
            project_once(state, iterations)
        # the smooth correction must stay in the tolerance tube and keep each end's
        # first leg (it carries the tangent): a curve it breaks takes a more local
        # correction (its spread grows) and the projection repeats
        out = [i for i, p in state.plans.items() if not p.kept
               and (state.tube_bounds.exceeds(i, p.curve, p.ref, 0.95 * state.tol)
                    or leg_collapsed(start[i], p.curve))]
        if not out:
            return
        if attempt == 4:  # still broken: those curves keep their state from before the
            for i in out:  # projection (a join error is reported, never a cusp)
                if leg_collapsed(start[i], state.plans[i].curve):
                    state.plans[i].curve = start[i]
            return  # (one still outside the tube is caught by fair_file's check)
        for i, p in state.plans.items():
            p.curve = start[i]
        for i in out:
            state.plans[i].spread *= 8.0


def exact_residual(state, active, lengths=None, layout=None):
    """The exact constraint rows of the ``active`` curves at their current state:
    ``(layout, rows, C, z, r)`` with ``r = d - C z``; ``lengths``: their
    :class:`.stack.ExactLengths`, and ``layout`` the one returned before, when the rows
    are built again and again."""
    if layout is None:
        layout = net.Layout(tuple(state.plans[i].curve.n_control for i in active), (0,) * len(active))
    known = None if lengths is None else lengths([state.plans[i].curve for i in active])
    rows = constraint_rows.rows(state, active, layout, exact=True, lengths=known)
    C, d = rows.matrix()
    z = np.concatenate([np.zeros(0)] + [state.plans[i].curve.control.T.ravel() for i in active])
    return layout, rows, C, z, d - C @ z


def residual_curves(state, known=None) -> set:
    """The curves left with a residual of their exact rows (beyond round-off);
    ``known``: :func:`exact_residual` of the current state, as :func:`project_once`
    returns it when it has it (the same rows: computed once)."""
    active = [i for i in state.plans if not state.plans[i].kept]
    if known is None:
        known = exact_residual(state, active, exact_lengths(state, active))
    layout, _, C, _, r = known
    if not r.size:
        return set()
    r = np.abs(r)
    out = set()
    for k in np.nonzero(r > 1e-12 * max(state.diag, 1.0))[0]:
        cols = C.indices[C.indptr[k]:C.indptr[k + 1]]
        out |= {active[int(np.searchsorted(layout.offsets, c, side="right")) - 1] for c in cols}
    return out - state.length_released


def smooth_metric(state, active):
    """Block-diagonal inverse ``W`` of the projection's metric: per curve
    ``B + (s 2 pi / L)^4 M`` (``B`` the bilaplacian form ``int lap N_i lap N_j ds``, ``M`` the
    mass, ``s`` the curve's ``spread``, 2 at first: the correction reaches about
    ``L / (2 pi s)`` from a join), so the correction that makes the joins exact is the
    smoothest one, spread along the curve, not piled on the control points next to the
    join (which bends the curve there and multiplies its curvature variation)."""
    blocks = []
    curves = [state.plans[i].curve for i in active]
    bases = [basis_for(c, state.plans[i].ctx.get("basis")) for i, c in zip(active, curves)]
    for K in metric_blocks(curves, bases, [state.plans[i].spread for i in active]):
        L = K.length
        Wi = spd_inverse(0.5 * (K.dense + K.dense.T))
        if Wi is None:
            Wi = np.eye(K.dense.shape[0]) * L ** 4
        Wi /= max(float(np.abs(Wi).max()), 1e-300)  # scale: only the shape matters
        blocks += [Wi] * 3
    return block_diag(blocks)


def spd_inverse(K: np.ndarray) -> np.ndarray | None:
    """``cho_solve(cho_factor(K), I)`` by the same two LAPACK calls without scipy's
    checks and wrappers (which cost more than the factorisation of a curve's block);
    None where ``K`` is not positive definite."""
    from scipy.linalg import lapack

    K = np.asarray_chkfinite(K)
    c, info = lapack.dpotrf(K, lower=0, clean=0)
    if info > 0:
        return None
    Wi, info = lapack.dpotrs(c, np.eye(K.shape[0]), lower=0)
    if info != 0:
        raise ValueError(f"illegal value in {-info}th argument of internal potrs")
    return Wi


class MetricBlock(NamedTuple):
    """One curve's ``B + (s 2 pi / L)^4 M`` (dense) and its length ``L``."""

    dense: np.ndarray
    length: float


def metric_blocks(curves, bases, spreads) -> list:
    """The :class:`MetricBlock` of each curve (``bases``: their Gauss bases, ``spreads``:
    their ``s``): the forms of all curves of one degree assembled at once on their
    stacked basis (the per-curve forms to the last bit), ``L`` the sum of each curve's
    Gauss weights times speed."""
    from ..flows import forms
    out = [None] * len(curves)
    for k in sorted({c.degree for c in curves}):
        idx = [j for j, c in enumerate(curves) if c.degree == k]
        layout, basis = stack.stacked_basis([bases[j] for j in idx])
        q = quad_from_basis(basis, np.vstack([curves[j].control for j in idx]))
        B, M = forms.bilaplace(q), forms.mass(q)  # one sparsity pattern: the basis's
        points = np.concatenate([[0], np.cumsum([bases[j].u.size for j in idx])])
        lengths = stack.curve_sums(q.ds, points)
        for m, j in enumerate(idx):
            L = max(float(lengths[m]), 1e-300)
            f = (spreads[j] * 2 * np.pi / L) ** 4
            a, b = layout.starts[m], layout.starts[m + 1]
            seg = slice(B.indptr[a], B.indptr[b])
            K = np.zeros((b - a, b - a))
            K[np.repeat(np.arange(b - a), np.diff(B.indptr[a: b + 1])), B.indices[seg] - a] = \
                B.data[seg] + M.data[seg] * f
            out[j] = MetricBlock(K, L)
    return out


def project_once(state, iterations: int):
    """Newton on the exact rows (smoothest correction, :func:`smooth_metric`), at most
    ``iterations`` times. Returns :func:`exact_residual` of the final state when it
    converged (the residual :func:`residual_curves` would compute again, with the same
    length rows), else ``None``."""
    active = [i for i in state.plans if not state.plans[i].kept]
    if not active:
        return None
    W, last, r_last, layout = None, None, np.inf, None
    lengths = exact_lengths(state, active)
    for _ in range(iterations):
        with np.errstate(invalid="ignore", divide="ignore", over="ignore"):  # checked next
            layout, rows, C, z, r = exact_residual(state, active, lengths, layout)
        r_max = float(np.max(np.abs(r))) if r.size else 0.0
        if last is not None and not (r_max <= DIVERGED * r_last):
            # an iterate collapsed a leg to a point (no tangent left, non-finite rows) or
            # Newton diverged (far from linear rows: G2): keep the iterate before it;
            for i, c in last.items():  # :func:`project` sees what is left and spreads
                state.plans[i].curve = c  # the correction or releases the length
            return
        r_last = r_max
        if r_max <= CONVERGED * max(state.diag, 1.0):
            # nothing to hold (free ends, length free) or exact to round-off
            return layout, rows, C, z, r
        last = {i: state.plans[i].curve for i in active}
        import scipy.sparse as sp
        import scipy.sparse.linalg as spla

        if W is None:
            W = smooth_metric(state, active)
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
            state.plans[i].curve = state.plans[i].curve.with_control(z[o: o + 3 * n].reshape(3, n).T)


def exact_lengths(state, active):
    """The :class:`.stack.ExactLengths` of the ``active`` curves (on the Gauss bases
    their length rows use), or None where the run holds no length; one per active set
    (their knots do not change)."""
    if state.mode == LengthMode.FREE or not active:
        return None
    def make():
        curves = [state.plans[i].curve for i in active]
        return stack.ExactLengths(curves, [basis_for(c, state.plans[i].ctx.get("basis"))
                                           for i, c in zip(active, curves)])
    return state.caches.lengths.get(tuple(active), make)


def leg_collapsed(before: BSplineCurve, after: BSplineCurve) -> bool:
    """An end's first control-polygon leg (which carries the end tangent) shrank below
    1e-3 of what it was (the tangent of the result would be round-off) or turned by
    more than 90 degrees (a G1 join folded into a cusp)."""
    for a, b in end_indices(before.n_control):
        va = before.control[b] - before.control[a]
        vb = after.control[b] - after.control[a]
        if np.linalg.norm(vb) < 1e-3 * np.linalg.norm(va) or float(va @ vb) <= 0.0:
            return True
    return False
