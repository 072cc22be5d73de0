"""Steady-state convergence of a whole network: chains of short curves with G1 joins,
many of which stop on the tolerance tube (docs/fairing.md "Local pseudo-time")."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import corpus_dir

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


def test_time_mode_reaches_its_time_or_stops_at_max_steps():
    """``time=T``: the plain flow in physical time with error-controlled steps ends at T,
    holds the joins as the steady mode does (nearly tangent ones made G1), and with too
    few ``max_steps`` stops there and says so. (Before its start was projected onto the
    constraints, closing the G1 joins made every first step fail the error control.)"""
    wf = chain_network(1, 3, seed=1)
    opts = {"tolerance": 10.0, "denoise": "off", "time": 1e-6}
    res = fair(wf, opts)
    run = res.run
    assert run["message"] == "time reached" and run["steady"], run["message"]
    assert abs(run["time"] - 1e-6) <= 1e-12 * 1e-6 and 3 <= run["steps"] < 200, run
    g1 = [j for j in res.joins if j.kind == "g1"]
    assert len(g1) == 2 and max(j.angle_in_deg for j in g1) > 1e-3
    assert max(j.angle_out_deg for j in g1) <= 1e-6
    assert max(j.position_error for j in res.joins) <= 1e-12
    short = fair(wf, dict(opts, max_steps=2)).run
    assert short["steps"] == 2 and short["message"].startswith("stopped after max_steps=2")
    assert short["time"] < 1e-6


@pytest.mark.corpus
def test_a_curve_slowed_by_retries_catches_up_and_the_stage_ends():
    """occt/bug33398.step near its two shortest B-splines (#14094, #14122: 0.09 mm,
    nearly straight, between an arc and a free curve): in the plain-flow stage their
    steps turn an end over and are retried 4x smaller, a dozen times. When a slowed
    curve's factor never grew back, it crawled in its own tiny pseudo-time and the
    stage ran to ``max_steps`` (272 of 300 steps here; the whole file 2000)."""
    from wireframe_fair.step import read_step

    wf = read_step(corpus_dir() / "occt/bug33398.step")
    poles = np.vstack([c.geometry.poles for c in wf.curves])
    diagonal = float(np.linalg.norm(poles.max(0) - poles.min(0)))
    short = [c.geometry.poles for c in wf.curves if c.entity_id in (14094, 14122)]
    assert len(short) == 2
    near = [c for c in wf.curves
            if min(np.linalg.norm(c.geometry.poles[:, None] - s[None], axis=2).min()
                   for s in short) < 2.0]
    res = fair(Wireframe(tuple(near)), {"tolerance": 1e-3 * diagonal, "max_steps": 300})
    run = res.run
    assert run["steady"], run["message"]
    assert max(run["stage_steps"]) <= 10, run["stage_steps"]
