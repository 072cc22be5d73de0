"""Noisy inputs (wireframe_fair/fitting/denoise.py): detection, the GCV smoothing estimate, and
fairing of a noisy two-curve network end to end through STEP."""

from __future__ import annotations

import json

import numpy as np
import pytest

from conftest import corpus_dir
from wireframe_fair.curves import distance as D
from wireframe_fair.curves.bspline import BSplineCurve
from wireframe_fair.curves.nurbs import NurbsData
from wireframe_fair.fitting import denoise
from wireframe_fair.model.wireframe import CurveRecord, Wireframe
from wireframe_fair.pipeline.fair_file import fair_file
from wireframe_fair.pipeline.options import FairOptions
from wireframe_fair.quality import metrics as M
from wireframe_fair.quality.acceptance import measure, violations
from wireframe_fair.step import read_step, write_step


def _helix(s):
    return np.stack([np.cos(2 * np.pi * s), np.sin(2 * np.pi * s), 0.6 * s], axis=1)


def _clean(a=0.0, b=1.0):
    return NurbsData.from_bspline(BSplineCurve.interpolate(_helix(np.linspace(a, b, 600)), degree=5))


def _noisy(clean, n, sigma, seed, taper=0.0):
    """Interpolant through ``n`` samples (uniform in arc length) with Gaussian noise;
    ends exact; with ``taper`` the noise fades to zero over that fraction at both ends."""
    u, s = M.arc_length_params(clean, n)
    w = np.ones(n) if not taper else np.clip(np.minimum(s, s[-1] - s) / (taper * s[-1]), 0, 1)
    w[[0, -1]] = 0.0
    pts = clean(u) + np.random.default_rng(seed).normal(0.0, sigma, (n, 3)) * w[:, None]
    return BSplineCurve.interpolate(pts, degree=3)


def _rms(curve, clean) -> float:
    pts = curve(M.arc_length_params(curve, 2000)[0])
    return float(np.sqrt(np.mean(D.project(pts, clean) ** 2)))


# --------------------------------------------------------------------------- detection


@pytest.mark.parametrize("n, frac", [(50, 0.0005), (200, 0.005), (1000, 0.005), (2000, 0.02)])
def test_noisy_interpolants_are_detected(n, frac):
    g = NurbsData.from_bspline(_noisy(_clean(), n, frac * 2.0, seed=n))
    assert denoise.is_noisy(g)


def test_clean_dense_interpolant_is_not_noisy():
    g = NurbsData.from_bspline(BSplineCurve.interpolate(_helix(np.linspace(0, 1, 300)), degree=3))
    assert g.n_poles >= denoise.MIN_POLES
    assert not denoise.is_noisy(g)


def test_no_free_form_curve_of_a_real_part_counts_as_noisy():
    """Industrial curves with many poles (wing_fuselage has 50-58-pole edges, their third
    differences look like white noise because of the knot layout) are not noisy."""
    for name in ("gmsh/wing_fuselage.step", "occt/trj4_s1-tu-214.stp", "occt/bug29241.stp",
                 "occt/trj6_k1-ec-214.stp", "gmsh/wrenchnut.stp"):
        wf = read_step(corpus_dir() / name, keep_going=True)
        many = [c for c in wf.curves if c.kind == "bspline" and c.geometry.n_poles >= denoise.MIN_POLES]
        assert many, name
        flagged = [c.label for c in many if denoise.is_noisy(c.geometry)]
        assert not flagged, (name, flagged)


# --------------------------------------------------------------------------- the estimate


def test_gcv_weight_is_the_brute_force_minimum():
    """The O(n)-per-weight GCV score (eigenbasis) picks the weight that explicit hat
    matrices pick, and the estimate is that P-spline's solution."""
    clean = _clean()
    sigma = 0.01
    g = NurbsData.from_bspline(_noisy(clean, 60, sigma, seed=3))
    n = 20
    est = denoise.smooth_estimate(g, n_control=n).curve()
    X = denoise.samples(g)
    d = np.r_[0, np.cumsum(np.linalg.norm(np.diff(X, axis=0), axis=1))]
    B = est.basis_matrix(d / d[-1]).toarray()
    D = np.diff(np.eye(n), n=denoise.PENALTY_ORDER, axis=0)
    N = X.shape[0]
    best = None
    for le in denoise.LOG_WEIGHTS:
        lam = 10.0 ** le
        H = B.T @ B + lam * D.T @ D
        # ends interpolated: eliminate P_0 and P_{n-1}
        fr = slice(1, n - 1)
        rhs = B[:, fr].T @ (X - np.outer(B[:, 0], X[0]) - np.outer(B[:, -1], X[-1])) \
            - lam * D[:, fr].T @ (np.outer(D[:, 0], X[0]) + np.outer(D[:, -1], X[-1]))
        P = np.vstack([X[0], np.linalg.solve(H[fr, fr], rhs), X[-1]])
        hat = B[:, fr] @ np.linalg.solve(H[fr, fr], B[:, fr].T)
        rss = float(np.sum((B @ P - X) ** 2))
        score = N * rss / (N - np.trace(hat)) ** 2
        if best is None or score < best[0]:
            best = (score, P)
    assert np.abs(est.control - best[1]).max() <= 1e-8 * np.abs(X).max()


@pytest.mark.parametrize("n, bound", [(200, 0.6), (2000, 0.3)])
def test_estimate_recovers_the_clean_curve_and_the_noise(n, bound):
    """rms error about sigma sqrt(2 dof / N) (two normal directions, dof ~ 20 here)."""
    clean = _clean()
    sigma = 0.01  # 0.5 % of the bounding-box diagonal (about 2)
    g = NurbsData.from_bspline(_noisy(clean, n, sigma, seed=7))
    e = denoise.smooth_estimate(g)
    est, s_hat = e.curve(), e.sigma
    assert _rms(g, clean) > 1.0 * sigma          # the input is the noise
    assert _rms(est, clean) < bound * sigma       # the estimate is well inside it
    assert 0.8 * sigma < s_hat < 1.2 * sigma
    a, b = g.end_points()
    assert np.allclose(est.control[[0, -1]], [a, b], atol=1e-12)


# --------------------------------------------------------------------------- end to end


@pytest.fixture(scope="module")
def noisy_network(tmp_path_factory):
    """Two noisy halves of one helix meeting at a G1 join (the noise fades at the ends,
    the interpolants' end tangents are the clean ones), faired through STEP."""
    tmp = tmp_path_factory.mktemp("noisy")
    sigma = 0.01
    cleans, inputs = [_clean(0.0, 0.5), _clean(0.5, 1.0)], []
    for k, c in enumerate(cleans):
        b = _noisy(c, 200, sigma, seed=11 + k, taper=0.05)
        P = np.array(b.control)
        a0, a1 = c.domain
        t = c(np.array([a0, a1]), 1)
        t /= np.linalg.norm(t, axis=1)[:, None]
        P[1] = P[0] + t[0] * np.linalg.norm(P[1] - P[0])
        P[-2] = P[-1] - t[1] * np.linalg.norm(P[-1] - P[-2])
        inputs.append(NurbsData.from_bspline(b.with_control(P)))
    wf = Wireframe(tuple(CurveRecord(f"half{k}", None, "bspline", g) for k, g in enumerate(inputs)))
    src, dst, rep = tmp / "noisy.step", tmp / "faired.step", tmp / "report.json"
    write_step(wf, src)
    before = src.read_bytes()
    opts = FairOptions(length="free", tolerance=3 * sigma)
    report = fair_file(src, dst, opts, report_path=rep)
    assert src.read_bytes() == before
    out = {c.name: c.geometry for c in read_step(dst).curves}
    return dict(sigma=sigma, cleans=cleans, inputs=inputs, out=[out["half0"], out["half1"]],
                report=json.loads(rep.read_text()), src=src, dst=dst, returned=report)


def test_noisy_network_is_denoised_and_fairer(noisy_network):
    nw = noisy_network
    rep = nw["report"]
    assert sorted(rep["run"]["denoised"]) == ["half0", "half1"]
    assert "noisy curve(s)" in rep["run"]["message"]
    for g_in, g_out, clean, c in zip(nw["inputs"], nw["out"], nw["cleans"], rep["curves"]):
        assert _rms(g_in, clean) > nw["sigma"]
        assert _rms(g_out, clean) < 0.6 * nw["sigma"]  # the input: > 1 sigma
        assert c["curvature_variation_out"] < 1e-3 * c["curvature_variation_in"]
        assert c["curvature_extrema_out"] < c["curvature_extrema_in"] / 10
        assert not c["less_fair"]


def test_noisy_network_meets_the_acceptance_bounds_on_the_written_file(noisy_network):
    nw = noisy_network
    m = measure(nw["src"], nw["dst"], nw["report"])
    assert len(m["g1"]) == 1 and m["less_fair"] == 0
    assert violations(m) == []
    assert m["max_g1_angle_deg"] <= 1e-6
    assert m["max_deviation"] <= 3 * nw["sigma"]


def test_denoise_off_keeps_the_ordinary_fit(tmp_path, noisy_network):
    rep = tmp_path / "r.json"
    fair_file(noisy_network["src"], tmp_path / "o.step",
              FairOptions(length="free", tolerance=3 * noisy_network["sigma"], denoise="off"),
              report_path=rep)
    assert json.loads(rep.read_text())["run"]["denoised"] == []


@pytest.mark.parametrize("length", ["keep", "5%"])
def test_noisy_length_is_released_by_name_not_held(length):
    """Holding a noisy curve's length would put the noise back (or break the tolerance
    tube): the length is released, named in the run, and the curve is still denoised."""
    from wireframe_fair.pipeline.fairing import fair

    clean = _clean()
    g = NurbsData.from_bspline(_noisy(clean, 300, 0.01, seed=1))
    res = fair(Wireframe((CurveRecord("scan", None, "bspline", g),)),
               FairOptions(tolerance=0.03, length=length))
    out = res.wireframe.curves[0].geometry
    assert res.run["length_released"] == ["scan"] and res.run["denoised"] == ["scan"]
    assert "length of 1 noisy curve(s) was not held (scan)" in res.run["message"]
    assert M.length(out) < 0.8 * M.length(g)
    assert _rms(out, clean) < 0.6 * 0.01 < _rms(g, clean)


def test_refine_from_given_first_round_params_is_the_same_refinement():
    """The first round's foot parameters do not depend on the weights: passing them
    (as the tube's reweighting does) gives the same curve bit for bit."""
    g = NurbsData.from_bspline(_noisy(_clean(), 200, 0.01, seed=3))
    est = denoise.smooth_estimate(g)
    start = denoise.reduce(est.curve(), est.sigma).curve
    X = denoise.samples(g)
    u0 = denoise.sample_params(start, X)
    x, d1 = start.derivatives(u0, 1)
    assert np.max(np.abs(np.einsum("ij,ij->i", x - X, d1))) < 1e-6 * np.max(np.einsum("ij,ij->i", d1, d1))
    w = np.ones(X.shape[0])
    w[50:80] = 4.0
    for weights in (None, w):
        a = denoise.refine(start, X, weights=weights)
        b = denoise.refine(start, X, weights=weights, params=u0)
        assert np.array_equal(a.control, b.control)


# --------------------------------------------------------------------------- reduction and refinement


def test_sure_distance_bounds_the_measurement_and_screens_the_same():
    """:meth:`.fit.Fitter.sure_distance` is a lower bound of the measured deviation at
    every count, decides the coarse counts on its own (it is above the tolerance
    there), and the screened decisions of the reduction are the measured ones."""
    from wireframe_fair.fitting.fit import Fitter

    g = NurbsData.from_bspline(_noisy(_clean(), 400, 0.01, seed=5))
    est = denoise.smooth_estimate(g)
    tol = denoise.REDUCE * est.sigma
    fits = Fitter(NurbsData.from_bspline(est.curve()), tolerance=tol, degree=denoise.DEGREE)
    decided = 0
    for n in range(6, 16):
        full = fits.at(n)
        sure = fits.sure_distance(full.curve)
        assert sure <= full.max_deviation
        decided += sure > tol
        assert fits.at(n, screen=True).within_tolerance == full.within_tolerance
    assert decided >= 2


def test_later_refinement_rounds_start_newton_from_the_feet_before():
    """Newton from the previous round's feet lands on the feet of the nearest-point
    start (:func:`.denoise.sample_params` with and without ``start``) to round-off."""
    g = NurbsData.from_bspline(_noisy(_clean(), 400, 0.01, seed=6))
    est = denoise.smooth_estimate(g)
    r = denoise.reduce(est.curve(), est.sigma)
    X = denoise.samples(g)
    u0 = denoise.sample_params(r.curve, X)
    once = denoise.refine(r.curve, X, rounds=1, params=u0)
    searched = denoise.sample_params(once, X)
    assert np.max(np.abs(denoise.sample_params(once, X, start=u0) - searched)) < 1e-9
    assert np.max(np.abs(searched - u0)) > 1e-6      # the feet did move between rounds


def test_reduction_is_the_smallest_count_within_the_bound():
    """:func:`.denoise.reduce` (the knot search, then bisection below its answer) returns
    the fit at a count within the bound whose count below is not, counted out one by
    one, bit for bit, else the search's own fit; the smallest such where the counts
    within the bound are those from some count on. A fixed wiggly input (a 100-pole
    least-squares cubic of noisy samples) at four bounds: answers 6 and 12 below the
    search's, the search's own (15), and one where the counts are not monotone."""
    from wireframe_fair.curves.bspline import least_squares_points
    from wireframe_fair.fitting.fit import Fitter

    clean = _clean()
    u, _ = M.arc_length_params(clean, 400)
    curve = least_squares_points(clean(u) + np.random.default_rng(1).normal(0.0, 0.004, (400, 3)), 100, 3)
    seen = set()
    for bound in (0.3, 0.03, 0.015, 0.0015):    # REDUCE x sigma
        sigma = bound / denoise.REDUCE
        fits = Fitter(NurbsData.from_bspline(curve), tolerance=bound,
                      degree=denoise.DEGREE, samples_per_span=denoise.REDUCE_SAMPLES)
        search = fits.search(screen=True)
        passing = [n for n in range(denoise.DEGREE + 1, search.n_control)
                   if fits.at(n, screen=True).within_tolerance]
        r = denoise.reduce(curve, sigma)
        assert r.within_tolerance and r.n_control <= search.n_control
        if r.n_control < search.n_control:
            assert np.array_equal(r.curve.control, fits.at(r.n_control, screen=True).curve.control)
        else:
            assert np.array_equal(r.curve.control, search.curve.control)
        # a boundary: the count below is outside (or there is none)
        assert r.n_control == denoise.DEGREE + 1 or r.n_control - 1 not in passing
        monotone = not passing or passing == list(range(passing[0], search.n_control))
        if monotone:
            assert r.n_control == (passing[0] if passing else search.n_control)
        seen.add((r.n_control == search.n_control, monotone))
    assert seen == {(False, True), (True, True), (False, False)}


def test_screened_distances_decide_as_newton_distances():
    """With ``enough`` (:func:`.arclength.newton_distances`: settled points dropped, a
    polynomial curve's derivatives only where still iterated) Newton's distances give
    the full iteration's decision, and the distances above ``enough`` agree with it to
    round-off, for a polynomial and a rational curve."""
    from wireframe_fair.curves.arclength import newton_distances

    rng = np.random.default_rng(4)
    clean = _clean()
    rational = NurbsData(clean.degree, clean.knots, clean.poles,
                         rng.uniform(0.5, 2.0, clean.n_poles), clean.domain)
    for g in (clean, rational):
        u0 = np.sort(rng.uniform(*g.domain, 500))
        q = g(np.clip(u0 + rng.normal(0.0, 0.01, u0.size), *g.domain)) + rng.normal(0.0, 0.02, (500, 3))
        full = newton_distances(g, q, u0, 5)
        for enough in np.quantile(full, [0.5, 0.9, 0.99, 1.0]) * np.array([1.0, 1.0, 1.0, 1.0001]):
            b = newton_distances(g, q, u0, 5, enough)
            assert (np.max(b) <= enough) == (np.max(full) <= enough)
            assert np.all(b >= full - 1e-12)
            above = b > enough
            assert np.allclose(b[above], full[above], rtol=1e-9, atol=1e-12)
