"""Noisy input curves: detect the noise and give such a curve a smooth start.

A digitised curve handed over as a B-spline through its noisy samples has a control
point per sample. Fitting it within a fraction of the tolerance reproduces the noise
(near-cusps every few samples), and the fourth-order flows cannot start from there: their
steps are unstable at near-cusps, and their steady states, run to the tolerance tube,
are the fairest curves in a tube around the *noise*, biased by up to the tolerance.

So a noisy curve starts from a statistical estimate instead (``docs/fairing.md``, "Noisy
inputs"):

1. :func:`is_noisy`: a curve is noisy when it has at least :data:`MIN_POLES` poles and
   at least :data:`WIGGLES_PER_POLE` curvature wiggles per pole (:func:`wiggles`:
   curvature extrema standing out by 1 % of the *median* curvature). Interpolants
   through noisy samples (the denoising benchmark's curves at 50, 200 and 2000 samples,
   noise 0.01-2 % of the diagonal, 60 inputs) give 0.82-1.96; the 339 free-form curves of
   ``../shared/real-step`` with at least 32 poles give at most 0.72 (99th percentile
   0.69), so no clean industrial curve of the corpus counts as noisy. (The report's
   extrema count, relative to the *largest* curvature, misses noise whose near-cusps set
   that scale; tests on the differences of the samples fail because the knot layout of
   industrial curves makes their third differences alternate like white noise.)
2. :func:`smooth_estimate` samples the input at its Greville abscissae (for an
   interpolant, about its data points) and fits a penalised spline (P-spline: cubic,
   uniform knots in the chord length of the samples, fourth-difference penalty, ends
   interpolated) whose weight minimises generalised cross-validation (exact trace through
   one symmetric eigendecomposition, so every trial weight costs O(n)); the noise
   ``sigma`` is estimated from its residual, ``RSS / (3 (N - trace))``;
3. :func:`reduce` refits the estimate with the fewest control points of degree
   :data:`DEGREE` that stay within :data:`REDUCE` x ``sigma`` of it (bisection on the
   count, :func:`.fit.fit_curve`, fixed points interpolated): model selection, since a
   coarse curve has no room for curvature ripples;
4. :func:`refine` then fits the samples themselves by least squares in that space (ends
   interpolated), with each sample's parameter at its foot point on the current curve
   (two rounds of parameter correction, i.e. orthogonal distance regression): the
   reduction chose the space, the data place the curve in it. Skipped when the curve has
   interior fixed points (the reduction interpolates them).

Measured on the denoising benchmark's 28 inputs (same run; docs/benchmarks.md has the
committed table), median rms error / extra curvature extrema: reduction within
0.5 / 1.0 / 1.5 / 2.0 sigma alone 0.23 / 0.32 / 0.44 / 0.50 sigma and +3 / +0.5 / +0.5 /
+1; with the refinement 0.18 / 0.18 / 0.19 / 0.22 sigma and +4.5 / +1 / +0.5 / +0.5;
OCCT's variational smoothing 0.24 and +0.5.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
import scipy.linalg as sla

from ..curves.bspline import BSplineCurve, row_norms, uniform_clamped_knots
from ..curves.feet import nearest, newton_step
from ..curves.nurbs import NurbsData
from ..curves.pieces import SpanPolynomials
from .lsq import held_ends, normal_equations

__all__ = ["is_noisy", "noise_samples", "NoiseSamples", "smooth_estimate", "Estimate", "samples", "wiggles", "MIN_POLES", "WIGGLES_PER_POLE", "DEGREE", "REDUCE", "REDUCE_SAMPLES", "reduce", "reducer", "refine",
           "sample_params", "foot_params", "NEWTON_STEPS", "POLY_SAMPLES"]

#: fewer poles than this: too few samples to tell noise from shape
MIN_POLES = 32
#: curvature extrema per pole from which a curve counts as noisy
WIGGLES_PER_POLE = 0.8
#: degree of the reduced estimate, and its bound in units of the estimated noise
DEGREE, REDUCE = 5, 1.5
#: least-squares samples per span of the estimate in the reduction's fits when no point
#: is fixed: the refinement then fits the data again in the space the reduction chose,
#: which needs the count, not the fit's last digits (docs/performance.md)
REDUCE_SAMPLES = 8
#: most Newton steps of a foot-point search (:func:`sample_params`), and the samples from
#: which the refinement evaluates its curve span by span (below, de Boor's per-point
#: evaluation costs less than the polynomials' set-up)
NEWTON_STEPS, POLY_SAMPLES = 8, 1000
#: penalty order (differences of control points) and log10 weights tried by GCV
PENALTY_ORDER = 4
LOG_WEIGHTS = np.arange(-6.0, 14.01, 0.125)


def _greville(g: NurbsData) -> np.ndarray:
    k, t, n = g.degree, np.asarray(g.knots, float), g.n_poles
    c = np.concatenate([[0.0], np.cumsum(t)])
    u = (c[k + 1:n + k + 1] - c[1:n + 1]) / k      # mean of t[i + 1 : i + k + 1]
    return np.clip(u, *g.domain)


def samples(g: NurbsData) -> np.ndarray:
    """The input at its Greville abscissae (for an interpolant: about its data points)."""
    return g(_greville(g))


class NoiseSamples(NamedTuple):
    """The noise test's samples of one curve (:func:`noise_samples`): parameters, points
    and curvature, and the :class:`.pieces.SpanPolynomials` that gave them (``None``
    for a rational curve, evaluated by its own quotient rule)."""

    u: np.ndarray
    points: np.ndarray
    curvature: np.ndarray
    poly: SpanPolynomials | None


def noise_samples(g: NurbsData) -> NoiseSamples:
    """:class:`NoiseSamples` of ``g`` where :func:`wiggles` counts (the curvature
    extrema's parameters, end to end): computed once, they also give a noisy input's
    tube polyline its arc length and points (:func:`.tube.reference`). A polynomial
    input is evaluated span by span (:class:`.pieces.SpanPolynomials`: a few array
    operations for its thousands of samples instead of de Boor at each; the same values
    to round-off, which neither the count nor the polyline resolves)."""
    from ..curves import evaluation
    from ..quality import metrics as M

    u = M.extrema_params(g)
    poly = None if g.is_rational else SpanPolynomials(g)
    if poly is None:
        pts, k = evaluation.points_and_curvature(g, u)
    else:   # u: the spans cut into EXTREMA_SAMPLES pieces, where the polynomials are fastest
        pts, k = poly.points_and_curvature(per_span=M.EXTREMA_SAMPLES)
        assert pts.shape[0] == u.size
    return NoiseSamples(u, pts, k, poly)


def wiggles(g: NurbsData, samples=None) -> float:
    """Curvature extrema per pole, an extremum counting when it stands out by 1 % of the
    median curvature (plus 1e-3 / length, so a straight line's round-off does not count);
    ``samples``: :func:`noise_samples` of ``g``, when already computed."""
    from ..quality import metrics as M

    s = noise_samples(g) if samples is None else samples
    pts, k = s.points, s.curvature
    k = k[np.isfinite(k)]
    if k.size < 3:
        return 0.0
    L = float(np.sum(row_norms(np.diff(pts, axis=0))))
    delta = 1e-2 * float(np.median(k)) + 1e-3 / max(L, 1e-300)
    return M.count_extrema(k, delta, cyclic=False) / g.n_poles


def is_noisy(g: NurbsData, samples=None) -> bool:
    """Whether curve ``g`` is noisy (step 1 of the module doc); ``samples`` as in
    :func:`wiggles`."""
    return g.n_poles >= MIN_POLES and wiggles(g, samples) >= WIGGLES_PER_POLE


@dataclass(frozen=True, eq=False)
class Estimate:
    """The P-splines of one curve's samples for every weight of :data:`LOG_WEIGHTS`.

    samples : the input's samples it fits (:func:`samples`); best : index of the weight
    generalised cross-validation picks; sigma : the noise
    estimated there (model units, per coordinate); trace : its effective degrees of
    freedom. :meth:`curve` gives the spline at any weight index (a smaller index smooths
    less: the fairing driver steps back when the estimate leaves the tolerance tube)."""

    template: BSplineCurve
    samples: np.ndarray
    ends: np.ndarray
    M: np.ndarray
    coef: np.ndarray
    best: int
    sigma: float
    trace: float

    def curve(self, k: int | None = None) -> BSplineCurve:
        P = np.empty((self.template.n_control, 3))
        P[0], P[-1] = self.ends
        P[1:-1] = self.M @ self.coef[self.best if k is None else int(k)]
        return self.template.with_control(P)


def smooth_estimate(g: NurbsData, n_control: int | None = None) -> Estimate:
    """Penalised cubic splines through the Greville samples of ``g``, ends interpolated,
    with the weight of generalised cross-validation and the noise estimated from its
    residual (step 2 of the module doc)."""
    X = samples(g)
    N = X.shape[0]
    n = n_control or int(min(N // 2, max(100, N // 10)))
    d = np.r_[0.0, np.cumsum(row_norms(np.diff(X, axis=0)))]
    u = d / d[-1]
    curve = BSplineCurve(uniform_clamped_knots(n, 3), np.zeros((n, 3)), 3, closed=False)
    _, ders, index = curve.local_basis(u, 0)
    first = np.where(index[:, 0] == 0, ders[:, 0, 0], 0.0)          # the end poles' columns
    last = np.where(index[:, -1] == n - 1, ders[:, 0, -1], 0.0)
    Y = X - first[:, None] * X[0] - last[:, None] * X[-1]
    D = np.diff(np.eye(n), n=PENALTY_ORDER, axis=0)
    Df = D[:, 1:-1]
    dY = -(np.outer(D[:, 0], X[0]) + np.outer(D[:, -1], X[-1]))
    # Bf^T Bf and Bf^T Y (Bf: the basis' columns of the free poles) from the banded
    # normal equations: each entry a sum over the samples in their order
    ne = normal_equations(curve, u, Y, basis=(ders, index))
    free = np.arange(1, n - 1)
    G = ne.dense_rows(free, free)
    BfY = ne.R[1:-1]
    G += 1e-12 * np.trace(G) / G.shape[0] * np.eye(G.shape[0])
    R = np.linalg.cholesky(G)
    Ri = sla.solve_triangular(R, np.eye(G.shape[0]), lower=True)
    S = Ri @ (Df.T @ Df) @ Ri.T
    s, U = np.linalg.eigh(0.5 * (S + S.T))
    s = np.maximum(s, 0.0)
    M = Ri.T @ U          # free control points M diag(f) (a + lam c), M^T G M = I
    a = U.T @ (Ri @ BfY)
    c = U.T @ (Ri @ (Df.T @ dY))
    yy = float(np.sum(Y * Y))
    lam = 10.0 ** LOG_WEIGHTS[:, None]
    f = 1.0 / (1.0 + lam * s[None, :])                       # (weights, modes)
    coef = np.multiply(lam[:, :, None], c[None])   # f (a + lam c), in place: no
    coef += a[None]                                # temporaries of this size
    coef *= f[:, :, None]
    # |Y - Bf M coef|^2 = |Y|^2 - 2 a.coef + |coef|^2 (M^T Bf^T Y = a, M^T G M = I)
    rss = yy - 2.0 * np.einsum("mc,wmc->w", a, coef) + np.einsum("wmc,wmc->w", coef, coef)
    rss = np.maximum(rss, 0.0)
    trace = f.sum(axis=1)
    rdof = np.maximum(N - trace, 1e-9)
    k = int(np.argmin(N * rss / rdof ** 2))
    return Estimate(curve, X, np.array([X[0], X[-1]]), M, coef, k,
                    float(np.sqrt(rss[k] / (3.0 * rdof[k]))), float(trace[k]))


def reducer(curve: BSplineCurve, sigma: float, *, fixed_every=None, fixed_points=None):
    """The :class:`.fit.Fitter` of :func:`reduce` (``curve`` within ``REDUCE * sigma``):
    without fixed points its fits take :data:`REDUCE_SAMPLES` samples per span of
    ``curve``, else the fit's own density (the result is then the start)."""
    from .fit import SAMPLES_PER_SPAN, Fitter

    free = fixed_every is None and fixed_points is None   # refined afterwards (module doc)
    return Fitter(NurbsData.from_bspline(curve), tolerance=REDUCE * sigma, degree=DEGREE,
                  fixed_every=fixed_every, fixed_points=fixed_points,
                  samples_per_span=REDUCE_SAMPLES if free else SAMPLES_PER_SPAN)


def reduce(curve: BSplineCurve, sigma: float, *, fixed_every=None, fixed_points=None, fits=None):
    """Step 3 of the module doc: the :class:`.fit.FitResult` with the fewest degree
    :data:`DEGREE` control points within ``REDUCE * sigma`` of ``curve`` (bisection on
    the count from the knot search's; a count is decided by :meth:`.fit.Fitter.at`'s
    screen where it can be, so ``max_deviation`` may be the screen's bound, not the
    measurement). ``fits``: :func:`reducer` of the same ``curve`` and fixed points at
    another ``sigma`` (its arc length and base samples serve again), else made here."""
    from ..errors import FairingFailed, UsageError

    if fits is None:
        fits = reducer(curve, sigma, fixed_every=fixed_every, fixed_points=fixed_points)
    else:
        fits = fits.with_tolerance(REDUCE * sigma)
    best = fits.search(screen=True)     # the knot search: within the bound, an upper count
    lo, hi = DEGREE + 1, best.n_control
    while lo < hi:
        mid = (lo + hi) // 2
        try:
            r = fits.at(mid, screen=True)
        except (UsageError, FairingFailed):  # too few for the fixed points or the breaks
            lo = mid + 1
            continue
        if r.within_tolerance:
            hi, best = mid, r
        else:
            lo = mid + 1
    return best


def refine(curve: BSplineCurve, X: np.ndarray, rounds: int = 2, weights=None,
           params: np.ndarray | None = None, basis=None) -> BSplineCurve:
    """Step 4 of the module doc: least squares of the samples ``X`` (optionally
    weighted) in the space of ``curve`` (its degree and knots), end control points held,
    parameters at the samples' foot points on the current curve (:func:`sample_params`),
    ``rounds`` times. ``params``: those of the first round, when already known (they do
    not depend on the weights: a caller reweighting the same start computes them once),
    and ``basis`` their ``curve.local_basis(params, 0)[1:]`` (likewise).
    A later round's Newton starts from the round before's feet: a curve one least-squares
    step away has its feet within Newton's reach of them (no nearest-point search)."""
    u = params
    for i in range(rounds):
        if i > 0 or u is None:
            u = sample_params(curve, X, start=u)
        ne = normal_equations(curve, u, X, weights, basis=basis if i == 0 and params is not None else None)
        P = held_ends(ne, curve.control[0], curve.control[-1])
        if P is None:
            return curve
        curve = curve.with_control(P)
    return curve


def sample_params(curve: BSplineCurve, X: np.ndarray, start: np.ndarray | None = None) -> np.ndarray:
    """Parameters of the foot points of the samples ``X`` on ``curve``: Newton
    (:func:`wireframe_fair.curves.feet.newton_step`) from ``start``, by default from the nearest of
    :func:`foot_params`. Below :data:`POLY_SAMPLES` samples: four steps of de Boor's
    evaluation from the nearest of four curve points per sample. From there (where
    de Boor per point and order dominated the refinement) the curve is evaluated span by
    span (:class:`.pieces.SpanPolynomials`, de Boor's values to round-off), the start is
    the nearest of one point per sample, and Newton takes four steps, more (up to
    :data:`NEWTON_STEPS`) while a step still moves a foot by more than 1e-12 of the
    domain."""
    a, b = curve.domain
    fast = X.shape[0] >= POLY_SAMPLES
    poly = SpanPolynomials(curve) if fast else None
    if start is None:
        u = foot_params(curve, X, poly, per_sample=1) if fast else foot_params(curve, X)
    else:
        u = np.asarray(start, float)
    for i in range(NEWTON_STEPS if fast else 4):
        x, d1, d2 = poly(u, 2) if fast else curve.derivatives(u, 2)
        new = newton_step(u, x - X, d1, d2, (a, b))
        step = float(np.max(np.abs(new - u))) if u.size else 0.0
        u = new
        if i >= 3 and step <= 1e-12 * (b - a):
            break
    return u


def foot_params(curve: BSplineCurve, X: np.ndarray, poly: SpanPolynomials | None = None,
                per_sample: int = 4) -> np.ndarray:
    """Parameters of the points of ``curve`` nearest to the samples ``X`` (among
    ``per_sample`` per sample, uniform in the parameter: within half their spacing of
    the foot on the smooth curves used here, a start for Newton); ``poly``: the curve's
    :class:`.pieces.SpanPolynomials` to evaluate them with, else de Boor's."""
    a, b = curve.domain
    dense = np.linspace(a, b, per_sample * X.shape[0] + 1)
    pts = curve(dense) if poly is None else poly.points(dense)
    return dense[nearest(X, pts)]
