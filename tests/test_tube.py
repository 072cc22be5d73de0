"""The tolerance is a bound, never a reason to fail (issue 15).

A file of digitised curves whose noise is 0.5 to 3 times the tolerance (interpolants
through noisy samples of a smooth surface grid, joined in a 2x2 network), faired with
``--length free --tolerance T``: exit 0, every curve of the WRITTEN file within T of its
input, and the report names the curves the tube held. It used to stop with exit 6
("a faired curve deviates 0.167 from its input, more than the tolerance 0.05"): the
tube and the acceptance measure sampled the input uniformly in its parameter, and a
digitised interpolant's speed varies 100-fold, so both measured its own fit 0.1-0.15
away where it lies within 0.01 (docs/fairing.md "The tolerance is a bound").
"""

from __future__ import annotations

import json
import math
import subprocess
import sys

import numpy as np
import pytest
from conftest import ROOT

TOL = 0.05
FACTORS = (0.5, 1.0, 1.5, 2.0, 2.5, 3.0, 3.0, 0.5)


def digitised_network():
    """Eight digitised curves on z = 20 sin(x/60) cos(y/80): the lines x = 0, 100 and
    y = 0, 100 in two halves each, 40 samples with Gaussian noise FACTORS x TOL."""
    sys.path.insert(0, str(ROOT / "cases"))
    from make_cases import Spec, segment, wireframe_of

    rng = np.random.default_rng(15)

    def surf(x, y):
        return (x, y, 20 * math.sin(x / 60) * math.cos(y / 80))

    edges, names = [], []
    for c in (0.0, 100.0):
        for dirname, f in (("u", lambda s, c=c: surf(c, s)), ("v", lambda s, c=c: surf(s, c))):
            for half, (a, b) in (("a", (0.0, 50.0)), ("b", (50.0, 100.0))):
                k = FACTORS[len(edges)]
                edges.append(segment(f, a, b, 40, noise=(rng, k * TOL)))
                names.append(f"scan_{dirname}{int(c)}_{half}_noise{k}")
    spec = Spec("digitised", edges, names, [(0.4, 0.4, 0.4)] * len(edges),
                ["Scan"] * len(edges), "Scan", {}, "")
    return wireframe_of(spec)


@pytest.mark.slow
def test_noise_beyond_the_tolerance_is_held_by_the_tube_not_fatal(tmp_path):
    from wireframe_fair.curves.distance import max_deviation
    from wireframe_fair.quality.acceptance import measure
    from wireframe_fair.step import read_step, write_step

    src, out, rep = tmp_path / "scan.step", tmp_path / "out.step", tmp_path / "r.json"
    write_step(digitised_network(), src)
    proc = subprocess.run([sys.executable, "-m", "wireframe_fair.cli", "fair", str(src), "-o", str(out),
                           "--length", "free", "--tolerance", str(TOL), "--report", str(rep), "-q"],
                          capture_output=True, text=True, timeout=1200)
    assert proc.returncode == 0, proc.stderr
    report = json.loads(rep.read_text())
    a, b = read_step(src), read_step(out)
    devs = [max_deviation(y.geometry, x.geometry, samples=4000) for x, y in zip(a.curves, b.curves)]
    assert max(devs) <= TOL * (1 + 1e-9), devs
    m = measure(src, out, report)
    assert m["max_deviation"] <= TOL * (1 + 1e-9)
    assert m["join_openings"] == 0
    held = [c["name"] for c in report["curves"] if c["held_by_tube"]]
    assert held and report["summary"]["curves_held_by_tube"] == len(held)
    assert all(c["held_by_tube"] is None or isinstance(c["held_by_tube"], str) for c in report["curves"])


# --------------------------------------------------------------------------- sure bounds


def test_a_recorded_tube_distance_bounds_every_moved_state():
    """:class:`TubeBounds`: a curve's computed tube deviation plus its farthest pole move
    bounds the moved curve's distance to the polyline (the convex-hull property), so a
    state it calls surely inside is inside when measured. Moves of every size, from far
    inside to far outside the limit."""
    from wireframe_fair.curves.bspline import BSplineCurve, uniform_clamped_knots
    from wireframe_fair.curves.nurbs import NurbsData
    from wireframe_fair.quality.tube import TubeBounds, deviation, reference, spacing

    rng = np.random.default_rng(3)
    n = 12
    P = np.c_[np.linspace(0, 100, n), 10 * np.sin(np.linspace(0, 3, n)), np.zeros(n)]
    curve = BSplineCurve(uniform_clamped_knots(n, 3), P, 3, closed=False)
    ref = reference(NurbsData.from_bspline(curve), 400)  # coarse: the spacing matters
    half = 0.5 * spacing(ref)
    known = TubeBounds()
    known.record(0, curve, deviation(curve, ref))
    limit, said_inside = 1.0, 0
    for size in np.geomspace(1e-3, 3.0, 40):
        moved = curve.with_control(P + size * rng.normal(size=P.shape))
        b = known.bound(0, moved)
        d = deviation(moved, ref)
        assert d <= b + half + 1e-12
        if known.inside(0, ref, b, limit):
            said_inside += 1
            assert d <= limit
    assert 0 < said_inside < 40
    # a state with other knots has no bound
    other = BSplineCurve(uniform_clamped_knots(n + 1, 3), np.vstack([P, P[-1] + 1]), 3, closed=False)
    assert known.bound(0, other) is None
    # all at once (a step's curves): the same bounds and decisions to the last bit,
    # none for a curve with no record or other knots
    states = [curve.with_control(P + s * rng.normal(size=P.shape)) for s in np.geomspace(1e-3, 3.0, 9)]
    for k in range(1, len(states)):
        known.record(k, curve if k % 2 else other, 0.1 * k)
    indices = list(range(len(states)))
    got = known.bounds(indices, states, [c.control for c in states])
    want = [known.bound(i, c) for i, c in zip(indices, states)]
    assert [None if np.isnan(g) else float(g) for g in got] == want
    assert any(w is None for w in want) and any(w is not None for w in want)
    sure = known.inside_all(indices, [ref] * len(states), got, limit)
    assert list(sure) == [known.inside(i, ref, w, limit) for i, w in zip(indices, want)]


def _wave():
    """``(poles, curve, its tube polyline)``: a 30-pole planar cubic wave, 100 long."""
    from wireframe_fair.curves.bspline import BSplineCurve, uniform_clamped_knots
    from wireframe_fair.curves.nurbs import NurbsData
    from wireframe_fair.quality.tube import reference

    n = 30
    P = np.c_[np.linspace(0, 100, n), 10 * np.sin(np.linspace(0, 5, n)), np.zeros(n)]
    curve = BSplineCurve(uniform_clamped_knots(n, 3), P, 3, closed=False)
    return P, curve, reference(NurbsData.from_bspline(curve), 2000)


def test_surely_within_never_says_inside_what_the_distances_put_outside():
    """:func:`surely_within` decides from every ``stride``-th point: whenever it says
    inside, the distances of all points are within the limit; it does say so with room
    to spare (the largest distance, plus a reference spacing and ``stride`` steps
    between points), and never at a limit below the largest distance."""
    from wireframe_fair.quality.tube import distances, spacing, surely_within

    rng = np.random.default_rng(8)
    P, curve, ref = _wave()
    said = 0
    for size in np.geomspace(1e-3, 3.0, 30):
        moved = curve.with_control(P + size * rng.normal(size=P.shape))
        u = np.linspace(*moved.domain, 1600)
        d = distances(moved, ref, u).max()
        for limit in d * np.array([0.5, 0.999, 1.0, 1.5, 4.0, 50.0]):
            if surely_within(moved, ref, u, limit):
                said += 1
                assert d <= limit
        assert not surely_within(moved, ref, u, 0.999 * d)
        step = np.linalg.norm(np.diff(moved(u), axis=0), axis=1).max()
        assert surely_within(moved, ref, u, d + spacing(ref) + 8 * step)
    assert said > 30


def test_in_tube_is_the_deviation_decision():
    """:func:`.starting.in_tube` (a sure bound first) decides as the measured deviation."""
    from wireframe_fair.curves.bspline import BSplineCurve, uniform_clamped_knots
    from wireframe_fair.curves.nurbs import NurbsData
    from wireframe_fair.pipeline.starting import in_tube
    from wireframe_fair.quality.tube import deviation, reference

    rng = np.random.default_rng(9)
    n = 25
    P = np.c_[np.linspace(0, 50, n), 5 * np.cos(np.linspace(0, 4, n)), np.linspace(0, 3, n)]
    curve = BSplineCurve(uniform_clamped_knots(n, 3), P, 3, closed=False)
    ref = reference(NurbsData.from_bspline(curve), 3000)
    for size in (1e-3, 0.05, 0.5):
        moved = curve.with_control(P + size * rng.normal(size=P.shape))
        d = deviation(moved, ref, 800)
        for limit in d * np.array([0.9, 1.0, 1.1, 10.0]) + np.array([0, 0, 0, 1.0]):
            assert in_tube(moved, ref, 800, limit) == (d <= limit)


def test_distances_above_agree_with_the_distances_where_they_matter():
    """:func:`distances_above` measures exactly every point that may lie beyond
    ``floor`` and gives the others a bound at most ``floor`` above their distance: the
    points beyond ``floor`` and the maximum (when beyond it) are those of
    :func:`distances`, and it measures far fewer points when the curve is well inside."""
    from wireframe_fair.quality.tube import distances, distances_above, sure_bounds

    rng = np.random.default_rng(12)
    P, curve, ref = _wave()
    measured_fewer = 0
    for size in np.geomspace(1e-2, 3.0, 12):
        moved = curve.with_control(P + size * rng.normal(size=P.shape))
        u = np.linspace(*moved.domain, 1600)
        d = distances(moved, ref, u)
        for floor in np.quantile(d, [0.1, 0.5, 0.9, 1.0]) * 1.01:
            known = sure_bounds(moved, ref, u)
            got = distances_above(moved, ref, u, floor, known)
            beyond = d > floor
            assert np.array_equal(got > floor, beyond)
            assert np.array_equal(got[beyond], d[beyond])
            assert np.all(got >= d)                       # a bound elsewhere
            assert (got.max() <= floor) == (d.max() <= floor)
            measured_fewer += int(np.sum(known[1] > floor) < 0.5 * len(u))
    assert measured_fewer > 10


def test_reference_from_a_polygon_is_dense_and_about_uniform():
    """A noisy interpolant's polyline from the chords of its noise-test samples
    (``polygon``): as many points, end to end, and no segment more than 10 % longer
    than the longest of the exact arc-length table's (whose points are uniform; chords
    of 4 pieces per span would give 1.4 times it)."""
    from wireframe_fair.curves.bspline import BSplineCurve
    from wireframe_fair.curves.nurbs import NurbsData
    from wireframe_fair.fitting import denoise
    from wireframe_fair.quality.tube import reference

    s = np.linspace(0, 1, 400)
    pts = np.c_[np.cos(3 * s), np.sin(3 * s), 0.5 * s] + np.random.default_rng(3).normal(0, 0.004, (400, 3))
    g = NurbsData.from_bspline(BSplineCurve.interpolate(pts, degree=3))
    assert denoise.is_noisy(g)
    u, x, _, _ = denoise.noise_samples(g)
    _, ref = reference(g, 8 * g.n_poles, 0.01, polygon=(u, x))
    _, exact = reference(g, 8 * g.n_poles, 0.01)
    assert len(ref) >= 8 * g.n_poles and abs(len(ref) - len(exact)) <= 1e-3 * len(exact) + 1
    assert np.array_equal(ref[[0, -1]], exact[[0, -1]])          # end to end
    step, step_exact = (np.linalg.norm(np.diff(r, axis=0), axis=1) for r in (ref, exact))
    assert step.max() <= 1.1 * step_exact.max()
    assert abs(step.sum() / step_exact.sum() - 1) < 1e-3


def test_tube_bounds_measure_each_state_once():
    """:meth:`TubeBounds.deviation` is :func:`deviation` of the state asked about: kept
    for that state (the same object), measured again for any other."""
    from wireframe_fair.curves.bspline import BSplineCurve, uniform_clamped_knots
    from wireframe_fair.curves.nurbs import NurbsData
    from wireframe_fair.quality import tube as T

    n = 10
    P = np.c_[np.linspace(0, 9, n), np.sin(np.linspace(0, 3, n)), np.zeros(n)]
    curve = BSplineCurve(uniform_clamped_knots(n, 3), P, 3, closed=False)
    ref = T.reference(NurbsData.from_bspline(curve), 2000)
    moved = curve.with_control(P + 0.01 * np.random.default_rng(2).normal(size=P.shape))
    known, calls = T.TubeBounds(), []
    real = T.deviation
    T.deviation = lambda c, r, m=None: calls.append(c) or real(c, r, m)
    try:
        assert known.deviation(0, moved, ref) == real(moved, ref)
        assert known.exceeds(0, moved, ref, 0.5 * real(moved, ref))
        assert known.deviation(0, curve, ref) == real(curve, ref)
        assert known.deviation(0, curve, ref) == real(curve, ref)
    finally:
        T.deviation = real
    assert [c is moved for c in calls] == [True, False]


def test_refinement_loop_plain_and_compiled_is_the_numpy_one():
    """tube_kernels.refine, as plain Python and compiled, gives refine_to_segments' numpy
    distances bit for bit: points on, near and far from a helix polyline with a
    zero-length segment, its ends, one polyline or many (Tube's per-point bounds)."""
    from scipy.spatial import cKDTree

    from wireframe_fair import jit
    from wireframe_fair.quality import tube, tube_kernels

    rng = np.random.default_rng(23)
    th = np.linspace(0.0, 9.0, 3000)
    pts = np.c_[np.cos(th), np.sin(th), 0.2 * th]
    pts[700] = pts[701]
    tree = cKDTree(pts)
    compiled = jit.compiled(tube_kernels)
    for scale in (0.0, 1e-7, 1e-3, 0.3):
        t = rng.uniform(0.0, 9.0, 500)
        p = np.vstack([np.c_[np.cos(t), np.sin(t), 0.2 * t] + rng.normal(0.0, scale, (500, 3)),
                       pts[695:706], pts[:3], pts[-3:]])
        d, i = tree.query(p)
        want = tube.refine_to_segments(p, pts, i, d, 0, len(pts) - 1)
        assert np.array_equal(tube.refine_to_segments(p, pts, i, d, 0, len(pts) - 1, True), want)
        lo, hi = np.array([0]), np.array([len(pts) - 1])
        assert np.array_equal(tube_kernels.refine(p, pts, i, d, lo, hi), want)
        # per point bounds: the polyline cut in two at vertex 1500
        lo = np.where(i < 1500, 0, 1500).astype(np.int64)
        hi = np.where(i < 1500, 1499, len(pts) - 1).astype(np.int64)
        want = tube.refine_to_segments(p, pts, i, d, lo, hi)
        assert np.array_equal(compiled.refine(p, pts, i, d, lo, hi), want)
        assert np.array_equal(tube.refine_to_segments(p, pts, i, d, lo, hi, True), want)
