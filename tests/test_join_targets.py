"""A join never opens (issue 15): every pair of curve ends that met in the input meets at
least as closely in the output, measured on the written STEP file.

The network is the issue's case made small: at one vertex four ends spread over 1.7e-4 mm
(the graph merges them: the merge distance is 0.001 mm), two exact lines written as
B-splines (not faired: they stay where they are) and two free-form curves, each meeting
one line within 1.5e-7 / 1e-7 mm at a G1 join 1.1 deg / 0 deg off. Before the per-end
targets the free-form curve that met L2 within 1.5e-7 mm was moved to L1's end (the
vertex's pinned target) and ended 1.7e-4 mm from L2.
"""

from __future__ import annotations

import numpy as np

from wireframe_fair.curves.nurbs import NurbsData
from wireframe_fair.model.join_targets import end_targets
from wireframe_fair.model.wireframe import CurveRecord, Wireframe


def _line(a, b):
    return NurbsData(1, [0, 0, 1, 1], np.array([a, b], float))


def _wiggly(p0, t0, far, bend):
    """A cubic leaving ``p0`` along ``t0`` towards ``far``, with ripples to fair."""
    t0 = np.asarray(t0, float) / np.linalg.norm(t0)
    p0, far, bend = (np.asarray(v, float) for v in (p0, far, bend))
    s = np.linspace(0, 1, 10)[2:-1]
    wig = np.sin(np.arange(s.size) * 2.1)[:, None] * 0.6
    mid = p0 + s[:, None] * (far - p0) + np.sin(np.pi * s)[:, None] * bend * 3 \
        + wig * bend / np.linalg.norm(bend)
    P = np.vstack([p0, p0 + 8 * t0, mid, far])
    t = np.concatenate([[0] * 4, np.linspace(0, 1, P.shape[0] - 2)[1:-1], [1] * 4])
    return NurbsData(3, t, P)


def spread_vertex_network() -> Wireframe:
    v1, v2 = np.zeros(3), np.array([1.7e-4, 0, 0])
    d1 = np.array([50.0, 30.0, 0.0]) / np.linalg.norm([50.0, 30.0, 0.0])
    curves = [("L2", _line([-60, 0, 0], v2)), ("L1", _line(-np.array([50.0, 30.0, 0.0]), v1)),
              ("B", _wiggly(v2 + [1.5e-7, 0, 0], [1, 0.02, 0], [80, 30, 10], [0, 4, 3])),
              ("C", _wiggly(v1 + 1e-7 * d1, d1, [30, 70, -10], [-3, 0, 5]))]
    return Wireframe(tuple(CurveRecord(n, None, "bspline", g) for n, g in curves), unit="mm")


def test_end_targets_keep_every_pair_as_close_as_in_the_input():
    f1, f2 = np.zeros(3), np.array([1.7e-4, 0, 0])
    ends = {(0, 1): f2, (1, 1): f1, (2, 0): f2 + [1.5e-7, 0, 0], (3, 0): f1 + [0, 1e-7, 0]}
    out = end_targets(ends, {(0, 1), (1, 1)}, f1, 100.0)
    assert np.array_equal(out[(2, 0)], f2)  # closed onto the line it met
    placed = {**{k: ends[k] for k in ((0, 1), (1, 1))}, **out}
    for a in ends:
        for b in ends:
            d_in = np.linalg.norm(ends[a] - ends[b])
            assert np.linalg.norm(placed[a] - placed[b]) <= max(d_in, 1e-10 * 100.0) * (1 + 1e-12)


def test_end_targets_without_fixed_ends_meet_at_the_vertex():
    ends = {(0, 0): np.zeros(3), (1, 1): np.array([1e-5, 0, 0])}
    out = end_targets(ends, set(), np.array([5e-6, 0, 0]), 1.0)
    assert np.array_equal(out[(0, 0)], out[(1, 1)])


def test_a_join_never_opens_on_the_written_file(tmp_path):
    from wireframe_fair.quality.acceptance import BOUNDS, measure
    from wireframe_fair.pipeline.fair_file import fair_file
    from wireframe_fair.step import read_step, write_step

    src, out = tmp_path / "spread.step", tmp_path / "out.step"
    write_step(spread_vertex_network(), src)
    report = fair_file(src, out, {})
    assert [c["faired"] and not c["kept"] for c in report["curves"]] == [False, False, True, True]
    m = measure(src, out, report)
    assert m["join_pairs"] == 6 and m["join_openings"] == 0, m["max_join_opening_rel"]
    a, b = read_step(src), read_step(out)
    ends = lambda wf: {c.name: c.geometry.end_points() for c in wf.curves}  # noqa: E731
    ea, eb = ends(a), ends(b)
    # B met L2 within 1.5e-7 mm: it meets it exactly now (it used to end 1.7e-4 away)
    assert np.linalg.norm(eb["B"][0] - eb["L2"][1]) <= 1e-12
    assert np.linalg.norm(eb["C"][0] - eb["L1"][1]) <= np.linalg.norm(ea["C"][0] - ea["L1"][1])
    assert m["max_g1_angle_deg"] <= BOUNDS["g1_angle_deg"]
    assert m["max_deviation"] <= m["tolerance"]
