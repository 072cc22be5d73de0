"""Steady-state convergence of a whole network: chains of short curves with G1 joins,
many of which stop on the tolerance tube (docs/fairing.md "Local pseudo-time")."""

from __future__ import annotations

import numpy as np

from wireframe_fair import CurveRecord, NurbsData, Wireframe, fair

TOL = 0.02


def chain_network(chains: int, pieces: int, seed: int = 0) -> Wireframe:
    """``chains`` chains of ``pieces`` cubic curves (12 poles, 0.3-2 long) along a smooth
    space path, meeting nearly tangent (made G1), with interior poles perturbed by 1-20x
    the tolerance: most curves' fair states lie outside the tube."""
    rng = np.random.default_rng(seed)
    curves = []
    for c in range(chains):
        ph = rng.uniform(0, 2 * np.pi)
        ends = np.concatenate([[0], np.cumsum(np.exp(rng.uniform(np.log(0.3), np.log(2.0), pieces)))])
        for k in range(pieces):
            s = np.linspace(ends[k], ends[k + 1], 12)
            P = np.stack([s, np.sin(0.5 * s + ph) + 4 * c, 0.3 * np.cos(0.7 * s + ph)], -1)
            P[2:-2] += TOL * np.exp(rng.uniform(0.0, np.log(20.0))) * rng.normal(size=(8, 3))
            t = np.concatenate([[0] * 4, np.linspace(0, 1, 10)[1:-1], [1] * 4])
            curves.append(CurveRecord(f"c{c}_{k}", None, "bspline", NurbsData(3, t, P, None)))
    return Wireframe(tuple(curves))


def test_curves_stopping_on_the_tube_do_not_hold_the_network_back():
    """A curve whose step leaves the tube because of its constraints (a G1 partner just
    stopped on the tube) stops at once instead of shrinking everyone's step: with one
    global step this network's steps fell to 4e-8 and took 29 steps (24 at half the
    chain length); in local pseudo-time no step is below the first."""
    res = fair(chain_network(2, 12), {"tolerance": TOL, "denoise": "off"})
    run = res.run
    assert run["steady"] and run["frozen"] >= 12
    assert run["smallest_step"] >= 1e-3, run["smallest_step"]
    assert sum(run["stage_steps"]) == run["steps"] <= 20, run["stage_steps"]
    assert max(run["stage_steps"]) <= 8, run["stage_steps"]
