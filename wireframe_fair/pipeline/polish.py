"""The steady state of a flow whose large step saturates (the minimal-variation flow):
its last stage's iteration, Anderson-accelerated.

A large step of ``mv`` is the quasi-Newton step ``P - A^-1 g`` (:mod:`.flows.laws`), whose
iteration contracts slowly in the curved, low-frequency modes where ``A`` exceeds the
energy's Hessian. Anderson acceleration (a secant method on the last few steps, GMRES
for a linear map) takes the combination of the last steps' results that cancels their
residuals best. A combination of step results meets the same linear rows (positions,
held tangents); the final projection makes the others exact, as after any step. A
combination is taken where it stays inside the tube and its discrete energy is no
higher than the plain step's, else the plain step; the polish ends where the plain step
converged or would leave the tube."""

from __future__ import annotations

import numpy as np

from ..curves.bspline import control_size
from ..flows import forms
from ..flows.assembly import quad_data

__all__ = ["polish", "SATURATING", "POLISH_STEPS", "MEMORY", "CONVERGED"]

#: flows whose steady mode ends with :func:`polish` (their energy: ``forms.variation_gradient``)
SATURATING = frozenset({"mv"})

#: most accelerated steps, and how many earlier steps each combines
POLISH_STEPS, MEMORY = 30, 5
#: largest pole change (relative to each curve's size) at which the polish has converged
CONVERGED = 1e-10


def polish(state, active, step, overshoots, flipped) -> int:
    """Accelerated saturated steps of the ``active`` curves that are not frozen
    (``step(state, curves)``: the new poles after one largest step; ``overshoots`` and
    ``flipped`` as in :mod:`.stages`); returns the steps taken."""
    act = [i for i in active if not state.plans[i].frozen]
    if not act:
        return 0
    shapes = [state.plans[i].curve.control.shape for i in act]
    sizes = np.concatenate([np.full(int(np.prod(s)), control_size(state.plans[i].curve))
                            for i, s in zip(act, shapes)])
    x = _flat(state, act)
    X, F = [], []
    for n in range(POLISH_STEPS):
        plain = np.concatenate([P.ravel() for P in step(state, act)])
        fx = plain - x
        if not np.all(np.isfinite(fx)) or float(np.max(np.abs(fx) / sizes)) < CONVERGED:
            return n
        if not _admissible(state, act, shapes, plain, overshoots, flipped):
            return n  # the flow itself would stop here: its last state stays
        X, F = (X + [x])[-MEMORY - 1:], (F + [fx])[-MEMORY - 1:]
        x = plain
        if len(F) > 1:
            dF = np.diff(np.array(F), axis=0).T
            dX = np.diff(np.array(X), axis=0).T
            cand = plain - (dX + dF) @ np.linalg.lstsq(dF, fx, rcond=None)[0]
            if (_admissible(state, act, shapes, cand, overshoots, flipped)
                    and _energy(state, act, _split(cand, shapes)) <= _energy(state, act, _split(plain, shapes))):
                x = cand
            else:  # the combination is no better than the step: start its history again
                X, F = [], []
        _set(state, act, shapes, x)
    return POLISH_STEPS


def _admissible(state, act, shapes, cand, overshoots, flipped) -> bool:
    new = _split(cand, shapes)
    if not all(np.all(np.isfinite(P)) for P in new) or flipped(state, act, new):
        return False
    return all(d <= 0.9 * state.tol for d in overshoots(state, act, new))


def _energy(state, act, controls=None) -> float:
    """The discrete energy ``E_h`` of the curves (with ``controls``, at those poles)."""
    total = 0.0
    for k, i in enumerate(act):
        p = state.plans[i]
        c = p.curve if controls is None else p.curve.with_control(controls[k])
        total += forms.variation_gradient(quad_data(c, p.ctx.get("basis")))[0]
    return total


def _flat(state, act) -> np.ndarray:
    return np.concatenate([state.plans[i].curve.control.ravel() for i in act])


def _split(x, shapes) -> list:
    out, o = [], 0
    for s in shapes:
        n = int(np.prod(s))
        out.append(x[o:o + n].reshape(s))
        o += n
    return out


def _set(state, act, shapes, x):
    for i, P in zip(act, _split(x, shapes)):
        state.plans[i].curve = state.plans[i].curve.with_control(P)
