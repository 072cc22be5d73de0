"""The stacked network quantities are the per-curve ones to the last bit (flows/stack.py):
a refactor of the step into arrays over all curves must not change any result."""

from __future__ import annotations

import numpy as np

from wireframe_fair.curves.bspline import BSplineCurve, uniform_clamped_knots
from wireframe_fair.flows import network as net
from wireframe_fair.flows.assembly import basis_at_gauss, quad_data
from wireframe_fair.flows.stack import ExactLengths


def _curves():
    out = []
    for k, n in ((3, 8), (3, 14), (5, 12), (3, 30), (5, 7), (3, 300)):  # sums of 12 to 3564 terms
        a = np.linspace(0.0, 2.0, n) + 0.1 * k
        P = np.c_[10 * np.cos(a), 10 * np.sin(a), 3 * a]  # smooth: the first two rules agree
        out.append(BSplineCurve(uniform_clamped_knots(n, k), P, k, closed=False))
    rng = np.random.default_rng(12)
    # a micro-span end: the speed varies by orders within a span, so the first two
    # rules of precise_length disagree and the per-curve refinement is taken
    t = np.r_[np.zeros(4), 1e-6, np.linspace(0.1, 1, 6), np.ones(3)]
    P = np.cumsum(rng.normal(size=(len(t) - 4, 3)), axis=0)
    P[1] = P[0] + 1e-5 * (P[2] - P[0])
    out.append(BSplineCurve(t, P, 3, closed=False))
    return out


def test_exact_lengths_equal_the_per_curve_ones_bit_for_bit():
    curves = _curves()
    agree = [abs(net._rule_length(c, 12, 2) - net._rule_length(c, 12, 1)) <= 1e-13 * net._rule_length(c, 12, 2)
             for c in curves]
    assert any(agree) and not all(agree)  # both paths: the stacked sums and the refinement
    bases = [basis_at_gauss(c) for c in curves]
    grads, lengths = ExactLengths(curves, bases)(curves)
    for c, b, g, L in zip(curves, bases, grads, lengths):
        assert L == net.precise_length(c)
        assert np.array_equal(g, net.length_gradient(c, quad_data(c, b)))
    # and after the poles move (the same knots: the projection's Newton iterations)
    rng = np.random.default_rng(1)
    moved = [c.with_control(c.control + 1e-3 * rng.normal(size=c.control.shape)) for c in curves]
    grads, lengths = ExactLengths(curves, bases)(moved)
    assert all(L == net.precise_length(c) for c, L in zip(moved, lengths))
    assert all(np.array_equal(g, net.length_gradient(c, quad_data(c, b)))
               for c, b, g in zip(moved, bases, grads))
