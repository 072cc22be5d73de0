"""The constraint rows of a network step or of the final projection, from a run's state:
join positions, G1 (coupled pairs, or a kept partner's tangent continued), G2 with
``continuity = "g2"`` (equal curvature vectors, or a kept partner's), corner and
free-end tangents, fixed points, lengths, and for sixth-order flows the curvature jumps
at C1 knots (:class:`.linear.Rows`)."""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from ..curves.bspline import end_indices, outgoing
from ..flows import network as net
from ..modes import Continuity, LengthMode, Tangent
from . import linear

__all__ = ["rows", "tangent_rows", "curvature_rows", "knot_jump_rows", "length_row"]


def rows(state, active, layout, exact: bool, lengths=None):
    """Constraint rows of the ``active`` curves; ``lengths``: their length gradients
    and current lengths when already computed for the whole network (a stacked step,
    a projection). Rows whose structure and fixed values are those of the last call
    (:class:`Template`) are that call's, moved to the new poles."""
    controls = [state.plans[i].curve.control for i in active]
    hit = state.caches.rows
    if hit is not None and hit.fits(state, active, layout, exact, lengths):
        return hit.rows.moved(controls, *(lengths or ()))
    rows = build(state, active, layout, exact, lengths, controls)
    movable = rows.movable and state.mode != LengthMode.BAND and \
        (lengths is not None or state.mode == LengthMode.FREE)
    state.caches.rows = Template.of(state, active, layout, exact, rows) if movable else None
    return rows


class Template(NamedTuple):
    """The rows of one call of :func:`rows`, to be moved to new poles while a call asks
    for the same: the same active curves, layout and kind, the same released lengths,
    and every partner outside the active set (whose tangent a G1 row continues) still
    the same curve. Targets, kept curves and fixed points change only with the active
    set (:meth:`.RunState.can_keep_input`)."""

    active: tuple
    layout: object
    exact: bool
    released: tuple
    outside: tuple  # (plan index, its curve) of every faired partner outside the set
    rows: linear.Rows

    @classmethod
    def of(cls, state, active, layout, exact, rows):
        return cls(tuple(active), layout, exact, _released(state), _outside(state, active), rows)

    def fits(self, state, active, layout, exact, lengths) -> bool:
        return (layout is self.layout and exact == self.exact and tuple(active) == self.active
                and (lengths is not None or state.mode == LengthMode.FREE)
                and _released(state) == self.released
                and all(state.plans[j].curve is c for j, c in self.outside))


def _released(state) -> tuple:
    return (frozenset(state.length_released), frozenset(state.noisy_length_released))


def _outside(state, active) -> tuple:
    inside = set(active)
    mates = {state.partner[(i, e)][0] for i in active for e in (0, 1) if (i, e) in state.partner}
    return tuple((j, state.plans[j].curve) for j in sorted(mates - inside) if not state.boundary(j))


def build(state, active, layout, exact: bool, lengths, controls):
    """The rows of :func:`rows`, built curve by curve."""
    rows = linear.Rows(layout, controls)
    pos = {i: k for k, i in enumerate(active)}
    done, done_g2 = set(), set()
    g2 = state.opt.continuity == Continuity.G2
    valence = state.graph.valence
    for i in active:
        p, c = state.plans[i], pos[i]
        if p.kept:
            continue
        for e, (end, nb) in enumerate(end_indices(p.curve.n_control)):
            rows.hold(c, end, state.end_target(i, e), f"position:{i}:{e}")
            if state.flow.order == 2:
                continue
            tangent_rows(state, rows, pos, i, e, end, nb, exact, done, valence)
            if g2:
                curvature_rows(state, rows, pos, i, e, done_g2)
        for u, target in p.fixed:
            rows.interpolate(p.curve, c, u, target, f"fixed point:{i}")
        if state.flow.order >= 6:
            knot_jump_rows(rows, c, p)
        length_row(state, rows, c, p, exact, None if lengths is None else
                         (lengths[0][c], float(lengths[1][c])))
    return rows


def tangent_rows(state, rows, pos, i, e, end, nb, exact, done, valence):
    """The tangent rows of end ``e`` of active curve ``i`` (``end``, ``nb``: its end and
    neighbour poles): a corner keeps its direction, a G1 join to a fixed curve continues
    its tangent, a join of two faired curves turns about their current common direction
    (once per pair; with ``exact``, each end on that direction)."""
    c = pos[i]
    mate = state.partner.get((i, e))
    if mate is None:
        v = int(state.graph.curve_ends[i, e])
        if valence[v] > 1:  # a corner keeps its tangent (its angle)
            rows.tangent_line(c, end, nb, state.initial_out[(i, e)], f"tangent:{i}:{e}")
        return  # a free end keeps only its position (natural end condition)
    j, f = mate
    if j not in pos:  # fixed or frozen partner: continue its tangent exactly
        o = state.fixed_outgoing(j, f) if state.boundary(j) else outgoing(state.plans[j].curve, f)
        rows.tangent_line(c, end, nb, -o, f"g1:{i}:{e}")
        return
    if state.opt.tangent == Tangent.FIXED:
        rows.tangent_line(c, end, nb, state.initial_out[(i, e)] - state.initial_out[(j, f)], f"g1:{i}:{e}")
        return
    leg = (pos[j], *end_indices(state.plans[j].curve.n_control)[f])
    if exact:
        rows.g1_legs((c, end, nb), leg, False, f"g1:{i}:{e}")
        return
    key = (i, e, j, f) if (i, e) < (j, f) else (j, f, i, e)
    if key in done:
        return
    done.add(key)
    rows.g1_legs((c, end, nb), leg, True, f"g1:{i}:{e}")


def curvature_rows(state, rows, pos, i, e, done):
    """G2 at the smooth join of end ``e`` of curve ``i``: its curvature vector equal to its
    partner's (both faired: once per pair), or to a kept partner's end curvature."""
    mate = state.partner.get((i, e))
    if mate is None:
        return
    j, f = mate
    p = state.plans[i]
    d = outgoing(p.curve, e)
    if j not in pos:
        kv = state.fixed_curvature(j, f) if state.boundary(j) else \
            net.end_curvature(state.plans[j].curve, f)[0]
        rows.curvature_line(pos[i], p.curve, e, kv, d, f"g2:{i}:{e}")
        return
    key = tuple(sorted([(i, e), (j, f)]))
    if key in done:
        return
    done.add(key)
    rows.curvature_coupled((pos[i], p.curve, e), (pos[j], state.plans[j].curve, f), d, f"g2:{i}:{e}")


def knot_jump_rows(rows, c, p):
    """At each interior C1 knot of curve ``p`` (an input's curvature jump kept by the
    fit), the jump its start had, turned with the tangent there: a sixth-order energy
    does not see a jump at a knot, and would otherwise grow it freely."""
    jumps = p.ctx.get("knot_jumps")
    if jumps is None:  # the first rows of a run: the curve is its start
        jumps = p.ctx["knot_jumps"] = []
        for u in net.c1_knots(p.curve):
            basis = net.knot_basis(p.curve, u)
            jumps.append((basis, _tangent(p.curve, basis), net.knot_curvature(p.curve, u, 1, basis[1])[0]
                          - net.knot_curvature(p.curve, u, 0, basis[0])[0]))
    for basis, t0, jump in jumps:
        rows.curvature_knot(c, p.curve, basis, _turned(jump, t0, _tangent(p.curve, basis)),
                            f"knot curvature:{p.index}")


def _tangent(curve, basis):
    N1, _, idx = basis[1]
    return _unit(N1 @ curve.control[idx])


def _unit(v):
    return v / np.linalg.norm(v)


def _turned(v, a, b):
    """``v`` turned by the least rotation taking unit ``a`` to unit ``b``."""
    w, c = np.cross(a, b), float(a @ b)
    if c <= -1.0 + 1e-12:
        return -v
    return v + np.cross(w, v) + np.cross(w, np.cross(w, v)) / (1.0 + c)


def length_row(state, rows, c, p, exact: bool = False, known=None):
    if state.mode == LengthMode.FREE or p.index in state.length_released or p.index in state.noisy_length_released:
        return
    target = p.length_in
    if state.mode == LengthMode.BAND:
        L = p.curve.length()
        lo, hi = p.length_in * (1 - state.band), p.length_in * (1 + state.band)
        if lo <= L <= hi:
            return
        target = min(max(L, lo), hi)
    g, L = known if known is not None else (None, None)
    rows.length(c, p.curve, target, f"length:{p.index}", p.ctx.get("basis"), precise=exact,
                gradient=g, current=L)
