"""The retouch's checks by sure bounds and its kept steps (wireframe_fair.pipeline.retouch_checks):
a check decided by a bound is the one the measurement gives, and bounds from a measured
state decide moves near it; a trail yields a step's candidates once computed, then the
rest of its generator, without computing them again."""

from __future__ import annotations

import numpy as np
import pytest

from wireframe_fair.curves.nurbs import NurbsData
from wireframe_fair.pipeline import retouch as R
from wireframe_fair.pipeline.retouch_checks import Checks, Trail
from wireframe_fair.quality.tube import distances, reference


def _random_nurbs(k, n, seed):
    rng = np.random.default_rng(seed)
    t = np.r_[[0.0] * (k + 1), np.sort(rng.uniform(0, 1, n - k - 1)), [1.0] * (k + 1)]
    return NurbsData(k, t, rng.normal(size=(n, 3)), rng.uniform(0.5, 2.0, n))


class _Counting:
    """A tube distance that counts its queries."""

    def __init__(self, ref):
        self.ref, self.calls = ref, 0

    def __call__(self, c, u):
        self.calls += 1
        return distances(c, self.ref, u)


@pytest.mark.parametrize("k,n", [(2, 6), (3, 9)])
def test_a_check_decided_by_a_bound_is_the_measured_one(k, n):
    c = _random_nurbs(k, n, 5 * k + n)
    F = R._Variation(c)
    dist = _Counting(reference(c))
    rng = np.random.default_rng(n)
    base = c.poles + 0.02 * rng.normal(size=c.poles.shape)  # measured first, far from the input
    limit = 1.2 * float(np.max(distances(R._with_poles(c, base), dist.ref, F.dense)))
    checks = Checks(F, limit - dist(c, F.dense), dist, limit)
    away = rng.normal(size=c.poles.shape)
    shrunk = base.mean(axis=0) - base  # towards it the speeds drop to zero
    walks = [base + t * away for t in [0.0] + list(np.geomspace(1e-6, 3.0, 40))]
    walks += [base + t * shrunk for t in np.linspace(0.0, 0.95, 40)]
    seen = set()
    for P in walks:  # ever further from the measured state
        s = R._with_poles(c, P)
        want = (F.regular(s), bool(np.max(distances(s, dist.ref, F.dense)) <= limit))
        assert (checks.regular(s), checks.inside(s)) == want
        seen.add(want)
    assert {(True, True), (True, False), (False, False)} <= seen
    # the states nearest the measured ones are decided without a query
    queries = dist.calls
    assert checks.inside(R._with_poles(c, checks.tube_ref[0] + 1e-9))
    assert checks.regular(R._with_poles(c, checks.speed_ref[0] + 1e-9))
    assert dist.calls == queries


def test_a_trail_computes_a_step_once_and_continues_its_generator():
    made = []

    def make():
        made.append(1)
        return ((lam, lam) for lam in (1.0, 2.0, 3.0))

    trail = Trail()
    P = np.zeros((3, 3))
    first = trail.step(P, 1.0, make)
    assert [x[:2] for x in (next(first), next(first))] == [[1.0, 1.0], [2.0, 2.0]]
    again = list(trail.step(P.copy(), 1.0, make))
    assert [x[:2] for x in again] == [[1.0, 1.0], [2.0, 2.0], [3.0, 3.0]] and len(made) == 1
    assert trail.step(P, 2.0, lambda: None) is None and len(made) == 1
