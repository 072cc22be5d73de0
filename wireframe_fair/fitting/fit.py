"""Clamped B-splines that fit a curve within a tolerance and interpolate fixed points.

Given an input curve ``C(u)`` (:class:`NurbsData`, rational or not) the fit is a clamped
B-spline ``x(s) = sum_i N_i(s) P_i`` on ``s in [0, 1]``, ``s`` the input's normalised arc
length, minimising ``sum_q |x(s_q) - C(u_q)|^2`` over dense samples uniform in ``s``,
subject to the linear equality constraints

* ``P_0 = C(a)``, ``P_{n-1} = C(b)`` (end points),
* ``P_1 = P_0 + alpha t_0``, ``P_{n-2} = P_{n-1} - beta t_1`` (end tangent directions kept,
  ``alpha, beta > 0``), eliminated by the expander ``P = T y + g``,
* ``x(s_j) = p_j`` at interior fixed points, through the KKT system
  ``[[H, B^T], [B, 0]] [y, lambda] = [r, p - B g]`` (they hold to round-off).

Knots are uniform in ``s`` within pieces separated by the input's geometric breaks: a
tangent kink gets a knot of multiplicity ``degree`` and a fixed point, a curvature jump a
knot of multiplicity ``degree - 1`` (:mod:`.knots`). The number of control points grows (predicting
``n ~ err^(1/(degree+1))``) until the measured deviation (:func:`.arclength.deviation`) is within the
tolerance.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from ..curves.arclength import ArcLength, UnitSpeed, deviation, one_sided_deviation, span_samples
from ..curves.bspline import BSplineCurve, row_norms
from ..curves.distance import feet
from ..curves.nurbs import NurbsData
from ..errors import FairingFailed, UsageError
from ..model.wireframe import Wireframe
from ..tolerances import TOL
from . import lsq
from .knots import END_GAP, clamp_to_domain, fit_knots, input_breaks, split_knots

__all__ = ["FitResult", "fit_curve", "Fitter", "fit_wireframe", "kept_exact",
           "outside_tolerance", "clamp_to_domain"]

#: Least-squares samples: per input span, minimum, and per fitted span.
SAMPLES_PER_SPAN, MIN_SAMPLES, SAMPLES_PER_FIT_SPAN = 20, 200, 8
#: Largest number of fitted spans tried by the automatic search.
MAX_SPANS = 4000
#: Times the search tightens its working tolerance when the measured deviation exceeds
#: the tolerance although every span's sampled error is within it, and the cap on the
#: least-squares samples per span that each tightening doubles.
MAX_RETRIES, MAX_PER_SPAN = 6, 48
#: A break of the input closer to an end than this fraction of the fit tolerance (arc
#: length) is the end itself: the input beyond it lies that close to the end point, and
#: a fitted span that short has end derivatives (tangent, curvature) of round-off.
MICRO_END = 1e-2


@dataclass(frozen=True, eq=False)
class FitResult:
    """A fitted curve and its measured quality.

    curve : open clamped :class:`BSplineCurve`; max_deviation : measured by
    :func:`.arclength.deviation` (model units); tolerance : the requested bound;
    within_tolerance : ``max_deviation <= tolerance``; fixed_params : (F,) parameters on
    ``curve`` of every fixed point, ends included, increasing; fixed_points : (F, 3)
    their targets; fixed_error : ``max_j |curve(s_j) - p_j|``; n_control : control points;
    kept_knots : the input's own degree, knots and poles were returned; kept_exact :
    no fit met the tolerance (``reason`` says why) and :func:`fit_wireframe` kept the
    input exactly as read (``curve`` is then ``None``: the input may be rational).
    """

    curve: BSplineCurve | None
    max_deviation: float
    tolerance: float
    within_tolerance: bool
    fixed_params: np.ndarray
    fixed_points: np.ndarray
    fixed_error: float
    n_control: int
    kept_knots: bool = False
    kept_exact: bool = False
    reason: str | None = None


# --------------------------------------------------------------------------- evaluation


def _fit_deviation(curve: BSplineCurve, pb, above: float = np.inf, enough: float | None = None) -> float:
    """:func:`.arclength.deviation` of a fit against its input, reusing the input's arc length.
    When the fit's side alone (its own samples onto the input) exceeds ``above``, that
    side is returned: a lower bound, enough to say the fit is out of ``above``. With
    ``enough`` (a screen), a fit within it gets an upper bound that is within it too
    (:func:`.arclength.newton_distances`); one outside gets the measurement."""
    f = NurbsData.from_bspline(curve)
    u = UnitSpeed()
    fit_side = one_sided_deviation(f, pb.g, u, pb.arc, 20, 200, 5, enough)
    if fit_side > above:
        return fit_side
    return max(fit_side, one_sided_deviation(pb.g, f, pb.arc, u, 20, 200, 5, enough))


# --------------------------------------------------------------------------- the solve


@dataclass(frozen=True)
class _Problem:
    """Everything of one fit that does not depend on the number of control points."""

    g: NurbsData
    arc: ArcLength
    degree: int
    ends: np.ndarray        # (2, 3)
    tangents: np.ndarray    # (2, 3) in the curve's sense
    fixed_s: np.ndarray     # interior fixed parameters (normalised arc length)
    fixed_p: np.ndarray     # (F, 3)
    breaks: np.ndarray
    kinks: np.ndarray
    center: np.ndarray
    scale: float
    base_samples: int


def _expander(n: int, tangents, ends, center, scale):
    """``vec(P) = T y + g`` in scaled coordinates, ``vec`` coordinate-major (x, y, z
    blocks of n): y = (alpha, beta, interior control points P_2..P_{n-3})."""
    ni = n - 4
    rows, cols, vals = [], [], []
    for c in range(3):
        rows += [c * n + 1, c * n + n - 2]
        cols += [0, 1]
        vals += [tangents[0, c], -tangents[1, c]]
        rows += list(c * n + np.arange(2, n - 2))
        cols += list(2 + c * ni + np.arange(ni))
        vals += [1.0] * ni
    T = sp.csr_matrix((vals, (rows, cols)), shape=(3 * n, 2 + 3 * ni))
    e = (ends - center) / scale
    g = np.zeros((3, n))
    g[:, 0] = g[:, 1] = e[0]
    g[:, -1] = g[:, -2] = e[1]
    return T, g.ravel()


def _solve(pb: _Problem, knots: np.ndarray, s: np.ndarray, X: np.ndarray):
    """Constrained least squares on samples ``(s, X)`` (X scaled) for one knot vector:
    ``(control (n, 3) in model coordinates, alpha, beta)``, ``None`` when singular.
    The end rules alone: banded normal equations (:mod:`.lsq`); with interior fixed
    points, the KKT system of the legs' and interior unknowns and the fixed rows."""
    k = pb.degree
    n = knots.size - k - 1
    tmpl = BSplineCurve.construct_fast(knots, np.zeros((n, 3)), k, False)
    if pb.fixed_s.size == 0:
        out = lsq.end_legs(lsq.normal_equations(tmpl, s, X), (pb.ends - pb.center) / pb.scale,
                           pb.tangents)
        if out is None:
            return None
        P, alpha, beta = out
        y = np.concatenate([[alpha, beta], P[2:n - 2].T.ravel()])
        return _expand(pb, n, y), alpha, beta
    A = tmpl.basis_matrix(s)
    T, g0 = _expander(n, pb.tangents, pb.ends, pb.center, pb.scale)
    G0 = g0.reshape(3, n).T
    H = (T.T @ sp.kron(sp.identity(3), (A.T @ A).tocsr()) @ T).tocsc()
    Bf = tmpl.basis_matrix(pb.fixed_s)
    BT = sp.kron(sp.identity(3), Bf, format="csr") @ T
    d = (((pb.fixed_p - pb.center) / pb.scale) - Bf @ G0).T.ravel()
    rhs = np.concatenate([T.T @ (A.T @ (X - A @ G0)).T.ravel(), d])
    sol = _kkt(H, BT, rhs)
    if sol is None:
        return None
    y = sol[: T.shape[1]]
    if np.max(np.abs(BT @ y - d)) > 1e-9:
        return None
    return _expand(pb, n, y), y[0], y[1]


def _kkt(H, BT, rhs):
    """Solve ``[[H, BT'], [BT, 0]] z = rhs`` (sparse LU) with one step of iterative
    refinement; ``None`` when singular or not finite."""
    K = sp.bmat([[H, BT.T], [BT, None]], format="csc")
    try:
        solve = spla.splu(K).solve
    except RuntimeError:
        return None
    try:
        with np.errstate(all="ignore"):
            sol = solve(rhs)
            sol = sol + solve(rhs - K @ sol)
    except RuntimeError:
        return None
    return sol if np.all(np.isfinite(sol)) else None


def _expand(pb: _Problem, n: int, y: np.ndarray) -> np.ndarray:
    """Control points in model coordinates; end points and tangent lines set exactly."""
    ni = n - 4
    P = np.empty((n, 3))
    P[0], P[-1] = pb.ends
    P[1] = pb.ends[0] + (y[0] * pb.scale) * pb.tangents[0]
    P[-2] = pb.ends[1] - (y[1] * pb.scale) * pb.tangents[1]
    if ni:
        P[2:-2] = y[2:].reshape(3, ni).T * pb.scale + pb.center
    return P


class _Pool:
    """Least-squares samples ``(s, X)`` (X scaled), densified where spans need them."""

    def __init__(self, pb: _Problem, s=None, X=None, model=None):
        self.pb = pb
        self.s, self.X = self._eval(np.linspace(0.0, 1.0, pb.base_samples)) if s is None else (s, X)
        self._model = model     # (X, X in model units), made once for the copies

    def copy(self) -> "_Pool":
        """The same samples (a fit at another count starts from the base samples, so
        that its result does not depend on the counts tried before)."""
        return _Pool(self.pb, self.s, self.X, self._in_model())

    def _in_model(self):
        if self._model is None or self._model[0] is not self.X:
            self._model = (self.X, self.X * self.pb.scale + self.pb.center)
        return self._model

    def _eval(self, s_target):
        """Samples near ``s_target``: input parameters by the approximate inverse, their
        exact pairs ``(S(u) / L, (C(u) - center) / scale)``."""
        pb = self.pb
        u = pb.arc.u_of_s(s_target * pb.arc.length)
        s = np.clip(pb.arc.s_of_u(u) / pb.arc.length, 0.0, 1.0)
        return s, (pb.g(u) - pb.center) / pb.scale

    def ensure(self, knots: np.ndarray, per_span: int):
        """Add uniform samples to every span holding fewer than ``per_span``."""
        br = np.unique(knots)
        s = self.s
        if s.size and np.all(s[1:] >= s[:-1]):   # sorted (as built): np.histogram's own counts
            count = np.diff(np.concatenate([s.searchsorted(br[:-1], "left"), s.searchsorted(br[-1:], "right")]))
        else:
            count = np.histogram(s, br)[0]
        need = np.nonzero(count < per_span)[0]
        if need.size:
            frac = (np.arange(per_span) + 0.5) / per_span
            new_s, new_X = self._eval((br[need, None] + np.diff(br)[need, None] * frac).ravel())
            s = np.concatenate([self.s, new_s])
            order = np.argsort(s, kind="stable")
            self.s, self.X = s[order], np.vstack([self.X, new_X])[order]

    def residuals(self, curve: BSplineCurve) -> np.ndarray:
        """Parameter-matched residual (model units) at every sample: an upper bound of
        its distance to ``curve``."""
        return row_norms(curve(self.s) - self._in_model()[1])

    def span_errors(self, knots: np.ndarray, curve: BSplineCurve) -> np.ndarray:
        """Max of :meth:`residuals` per span of ``knots``."""
        br = np.unique(knots)
        res = self.residuals(curve)
        idx = np.clip(np.searchsorted(br, self.s, side="right") - 1, 0, br.size - 2)
        err = np.zeros(br.size - 1)
        np.maximum.at(err, idx, res)
        return err


def _initial_knots(pb: _Problem, spans: int) -> np.ndarray:
    t = fit_knots(spans, pb.breaks, pb.kinks, pb.degree)
    while t.size - pb.degree - 1 < max(4, pb.fixed_s.size + 4):
        spans += 1
        t = fit_knots(spans, pb.breaks, pb.kinks, pb.degree)
    return t


# --------------------------------------------------------------------------- public


def fit_curve(geometry: NurbsData, *, tolerance: float, degree: int = 3,
              n_control: int | None = None, keep_knots: bool = False,
              fixed_every: int | None = None, fixed_params=None, fixed_points=None) -> FitResult:
    """Fit ``geometry`` by an open clamped B-spline within ``tolerance`` (model units).

    Interpolates the end points exactly and keeps the end tangent directions (second
    and second-to-last control points on the input's end tangent lines). Interior fixed
    points: every ``fixed_every``-th of the base samples (uniform in arc length),
    ``fixed_params`` (input parameters) and ``fixed_points`` (3-D points, projected onto
    the input; the target is the projection). ``n_control`` fixes the number of control
    points (``within_tolerance`` then says whether it suffices). ``keep_knots`` with a
    polynomial input returns the input's degree, knots and poles (clamped to its domain).
    Several fits of one input (other counts): :class:`Fitter`.
    """
    g = _check(geometry, tolerance, degree, n_control, fixed_every)
    if keep_knots and not g.is_rational:
        return _keep(g, tolerance, fixed_every, fixed_params, fixed_points)
    f = Fitter(g, tolerance=tolerance, degree=degree, fixed_every=fixed_every,
               fixed_params=fixed_params, fixed_points=fixed_points)
    return f.search() if n_control is None else f.at(n_control)


class Fitter:
    """The fits of one input at any number of control points (:func:`fit_curve`'s
    arguments), sharing what does not depend on the count: the input's arc length, its
    breaks, the fixed points and the base least-squares samples. ``at(n)`` gives the
    same result as ``fit_curve(..., n_control=n)``, ``search()`` as ``fit_curve(...)``.
    ``samples_per_span``: base least-squares samples per input span (default
    :data:`SAMPLES_PER_SPAN`; the denoising reduction, which needs only the count, takes
    fewer)."""

    def __init__(self, geometry: NurbsData, *, tolerance: float, degree: int = 3,
                 fixed_every: int | None = None, fixed_params=None, fixed_points=None,
                 samples_per_span: int = SAMPLES_PER_SPAN):
        g = _check(geometry, tolerance, degree, None, fixed_every)
        self.tolerance = float(tolerance)
        self.pb = _problem(g, degree, fixed_every, fixed_params, fixed_points, self.tolerance,
                           samples_per_span)
        self._args = dict(degree=degree, fixed_every=fixed_every, fixed_params=fixed_params,
                          fixed_points=fixed_points, samples_per_span=samples_per_span)
        self._pool = None
        self._near = None   # (KD-tree of the base samples, half their widest gap)

    def with_tolerance(self, tolerance: float) -> "Fitter":
        """The fits of the same input at another ``tolerance``: the same as a new
        :class:`Fitter`, sharing this one's problem, base samples and their tree where the
        tolerance leaves the input's breaks as they are (it decides only which break is
        too near an end to count, :data:`MICRO_END`)."""
        if float(tolerance) == self.tolerance:
            return self
        pb = self.pb
        _check(pb.g, tolerance, pb.degree, None, self._args["fixed_every"])
        breaks, kinks, _ = input_breaks(pb.g, pb.arc, max(END_GAP, MICRO_END * tolerance / pb.arc.length))
        if not (np.array_equal(breaks, pb.breaks) and np.array_equal(kinks, pb.kinks)):
            return Fitter(pb.g, tolerance=tolerance, **self._args)
        out = copy.copy(self)
        out.tolerance = float(tolerance)
        if self._pool is None:      # made once for both
            self._pool = _Pool(pb)
        out._pool = self._pool
        return out

    def pool(self) -> _Pool:
        if self._pool is None:
            self._pool = _Pool(self.pb)
        return self._pool.copy()

    def search(self, screen: bool = False, decide: bool = False) -> FitResult:
        """The automatic count (:func:`_search`); ``screen`` as in :meth:`at` (a count
        within the tolerance may report an upper bound within it as ``max_deviation``).
        ``decide``: each measurement stops once it shows the fit within the tolerance
        (``max_deviation`` is then an upper bound within it, :func:`_fit_deviation`'s
        ``enough``) and a fit outside it is measured in full: the same fits, decisions
        and result as without, but for that bound."""
        return _search(self.pb, self.tolerance, self.pool(), screen, decide)

    def at(self, n_control: int, screen: bool = False) -> FitResult:
        """The fit with ``n_control`` control points (``within_tolerance`` says whether
        it suffices); :class:`UsageError` when the count does not fit the input's breaks,
        :class:`FairingFailed` when the fixed points cannot be met with it.

        ``screen``: a search over counts needs only the decision. When the
        parameter-matched residual at the least-squares samples is within the tolerance,
        that residual (an upper bound of the two-sided distance at those samples) is
        returned as ``max_deviation`` and the measurement skipped (on the denoising
        benchmark's 28 reductions no screened count had a measured deviation above the
        tolerance); else, when the fit's own samples are already farther than the
        tolerance from the input, that one-sided distance (a lower bound; first the sure
        one of :meth:`sure_distance`, without Newton) is returned, and
        a measurement that comes within the tolerance stops there (an upper bound within
        it: the same decision as the full measurement, :func:`_fit_deviation`)."""
        pb = self.pb
        t, P, pool = self._solved(n_control)
        if screen:
            curve = BSplineCurve.construct_fast(t, P, pb.degree, False)
            bound = float(pool.residuals(curve).max())   # the largest span error
            if bound > self.tolerance:
                low = self.sure_distance(curve)
                bound = low if low > self.tolerance else _fit_deviation(curve, pb, self.tolerance, self.tolerance)
            return _result(pb, t, P, self.tolerance, bound)
        return _result(pb, t, P, self.tolerance)

    def curve_at(self, n_control: int) -> BSplineCurve:
        """The curve of :meth:`at` alone, its deviation not measured: for a caller that
        takes the fit at a count whatever its deviation (the same errors as :meth:`at`)."""
        t, P, _ = self._solved(n_control)
        return BSplineCurve(t, P, self.pb.degree, closed=False)

    def _solved(self, n_control: int):
        """``(knots, control points, samples)`` of the fit with ``n_control`` control
        points (:meth:`at`'s errors)."""
        pb, degree = self.pb, self.pb.degree
        _check(pb.g, self.tolerance, degree, n_control, None)
        spans = int(n_control) - degree
        t = fit_knots(spans, pb.breaks, pb.kinks, degree)
        if t.size - degree - 1 != int(n_control):
            raise UsageError(f"n_control={n_control} does not fit {pb.breaks.size} breaks and "
                             f"degree {degree}; try {t.size - degree - 1}")
        pool = self.pool()
        pool.ensure(t, 6)
        sol = _solve(pb, t, pool.s, pool.X)
        if sol is None:
            raise FairingFailed(f"the {pb.fixed_s.size} fixed points cannot be met with "
                                f"n_control={n_control}")
        return t, sol[0], pool

    def sure_distance(self, curve: BSplineCurve) -> float:
        """A lower bound of :func:`_fit_deviation`'s fit side, from the samples it
        measures: each one's nearest base least-squares sample, less half the widest
        arc-length gap between those (every point of the input lies within it of one).
        The measurement projects the same samples (an upper bound of each distance), so
        a bound above the tolerance decides as it would, without its Newton iterations."""
        if self._near is None:
            from scipy.spatial import cKDTree

            base, pb = self.pool(), self.pb
            gap = float(np.max(np.diff(base.s))) * pb.arc.length
            # margins above the round-off of the arc lengths and of the unscaled samples
            slack = 1e-12 * (pb.scale + float(np.max(np.abs(pb.center))))
            self._near = (cKDTree(base.X * pb.scale + pb.center), 0.5 * gap * (1.0 + 1e-6) + slack)
        tree, half_gap = self._near
        f = NurbsData.from_bspline(curve)
        d, _ = tree.query(f(span_samples(f, 20, 200)))
        return float(np.max(d)) - half_gap


def _search(pb: _Problem, tol: float, pool: _Pool, screen: bool = False,
            decide: bool = False) -> FitResult:
    """Adaptive refinement: fit, estimate the error per span, split the spans above the
    (working) tolerance into ``ceil((err/tol)^(1/(k+1)))`` parts, until the measured
    deviation is within ``tol``, or ``MAX_SPANS`` / ``MAX_RETRIES`` is reached (then the
    last fit, ``within_tolerance`` False)."""
    k = pb.degree
    knots = _initial_knots(pb, int(np.clip(pb.g.breakpoints().size - 1, 1, 8)))
    work, per, last, retries = tol, 6, None, 0
    while True:
        pool.ensure(knots, per)
        sol = _solve(pb, knots, pool.s, pool.X)
        nsp = np.unique(knots).size - 1
        if sol is None:
            if nsp >= MAX_SPANS:
                raise FairingFailed(f"the {pb.fixed_s.size} fixed points cannot be met "
                                    f"with up to {MAX_SPANS} spans")
            knots = split_knots(knots, np.arange(nsp), np.full(nsp, 2))
            continue
        P, alpha, beta = sol
        curve = BSplineCurve.construct_fast(knots, P, k, False)
        err = pool.span_errors(knots, curve)
        bad = err > work
        bad[0] |= not alpha > 0
        bad[-1] |= not beta > 0
        if not bad.any():
            if screen and work == tol:   # every span's sampled residual within tol
                return _result(pb, knots, P, tol, float(err.max()))
            last = _result(pb, knots, P, tol, enough=tol if screen or decide else None)
            if decide and not screen and not last.within_tolerance:
                last = _result(pb, knots, P, tol)
            if last.within_tolerance or retries >= MAX_RETRIES:
                return last
            # the measured deviation sees what the samples did not: tighten both, boundedly
            work, per, retries = 0.5 * work, min(2 * per, MAX_PER_SPAN), retries + 1
            continue
        if nsp >= MAX_SPANS:
            return last or _result(pb, knots, P, tol)
        idx = np.nonzero(bad)[0]
        pieces = np.clip(np.ceil((np.maximum(err[idx], work) / work) ** (1.0 / (k + 1)) * 1.1),
                         2, 8).astype(int)
        knots = split_knots(knots, idx, pieces)


def _result(pb: _Problem, t, P, tol, dev=None, enough=None) -> FitResult:
    curve = BSplineCurve(t, P, pb.degree, closed=False)
    dev = _fit_deviation(curve, pb, enough=enough) if dev is None else dev
    fs = np.concatenate([[0.0], pb.fixed_s, [1.0]])
    fp = np.vstack([pb.ends[:1], pb.fixed_p, pb.ends[1:]])
    order = np.argsort(fs, kind="stable")
    fs, fp = fs[order], fp[order]
    err = float(np.max(np.linalg.norm(curve(fs) - fp, axis=1)))
    return FitResult(curve, dev, float(tol), bool(dev <= tol), fs, fp, err, curve.n_control)


def _check(geometry, tolerance, degree, n_control, fixed_every) -> NurbsData:
    if not isinstance(geometry, NurbsData):
        raise UsageError(f"geometry must be NurbsData, got {type(geometry).__name__}")
    if not geometry.is_finite():
        raise UsageError("geometry has non-finite knots, poles or weights")
    if not (np.isfinite(tolerance) and tolerance > 0):
        raise UsageError(f"tolerance must be finite and > 0, got {tolerance}")
    if not 2 <= int(degree) <= 11:
        raise UsageError(f"degree must be in 2..11, got {degree}")
    if n_control is not None and int(n_control) < int(degree) + 1:
        raise UsageError(f"n_control must be >= degree + 1 = {int(degree) + 1}, got {n_control}")
    if n_control is not None and int(n_control) < 4:
        raise UsageError(f"n_control must be >= 4 (ends and end tangents), got {n_control}")
    if fixed_every is not None and int(fixed_every) < 1:
        raise UsageError(f"fixed_every must be >= 1, got {fixed_every}")
    return geometry


def _problem(g, degree, fixed_every, fixed_params, fixed_points, tolerance,
             per_span: int = SAMPLES_PER_SPAN) -> _Problem:
    arc = g.arc_length
    if not arc.length > 0:
        raise UsageError(f"cannot fit a curve of length {arc.length}")
    ends = g.end_points()
    base = max(MIN_SAMPLES, int(per_span) * (g.breakpoints().size - 1))
    breaks, kinks, ub = input_breaks(g, arc, max(END_GAP, MICRO_END * tolerance / arc.length))
    fu = np.concatenate([_fixed_input_params(g, arc, base, fixed_every, fixed_params,
                                             fixed_points), ub[kinks]])
    fs = arc.s_of_u(fu) / arc.length
    fp = g(fu) if fu.size else np.zeros((0, 3))
    keep = (fs > END_GAP) & (fs < 1 - END_GAP)
    fs, idx = np.unique(fs[keep], return_index=True)
    lo, hi = g.sample_box
    center = 0.5 * (lo + hi)
    scale = max(float(np.linalg.norm(hi - lo)), arc.length * 1e-3)
    return _Problem(g, arc, int(degree), ends, g.end_directions, fs, fp[keep][idx],
                    breaks, kinks, center, scale, base)


def _fixed_input_params(g, arc, base, fixed_every, fixed_params, fixed_points) -> np.ndarray:
    """Input parameters of all requested interior fixed points."""
    out = []
    if fixed_every:
        i = np.arange(int(fixed_every), base - 1, int(fixed_every))
        out.append(arc.u_of_s(i / (base - 1) * arc.length))
    if fixed_params is not None:
        u = np.atleast_1d(np.asarray(fixed_params, float))
        a, b = g.domain
        if np.any(~np.isfinite(u)) or np.any((u < a) | (u > b)):
            raise UsageError(f"fixed_params must lie in the domain [{a}, {b}], got "
                             f"[{u.min()}, {u.max()}]")
        out.append(u)
    if fixed_points is not None:
        out.append(feet(fixed_points, g)[0])
    return np.concatenate(out) if out else np.zeros(0)


def _keep(g: NurbsData, tol, fixed_every, fixed_params, fixed_points) -> FitResult:
    """The input itself (clamped to its domain); fixed points lie on it."""
    c = clamp_to_domain(g)
    curve = BSplineCurve(c.knots, c.poles, c.degree, closed=False)
    arc = g.arc_length
    base = max(MIN_SAMPLES, SAMPLES_PER_SPAN * (g.breakpoints().size - 1))
    u = np.sort(np.concatenate([[g.domain[0]], _fixed_input_params(
        g, arc, base, fixed_every, fixed_params, fixed_points), [g.domain[1]]]))
    p = g(u)
    err = float(np.max(np.linalg.norm(curve(u) - p, axis=1)))
    dev = deviation(curve, g)
    return FitResult(curve, dev, float(tol), bool(dev <= tol), u, p, err, curve.n_control, True)


def fit_wireframe(wireframe: Wireframe, *, tolerance: float | None = None, degree: int = 3,
                  keep_knots: bool = False, n_control: int | None = None,
                  fixed_every: int | None = None, fixed_params: dict | None = None,
                  fixed_points: dict | None = None,
                  strict: bool = False) -> tuple[Wireframe, list[FitResult]]:
    """Fit every curve (see :func:`fit_curve`); identity and attributes of the input kept.

    tolerance : model units, default ``TOL.fit x diagonal``; fixed_params /
    fixed_points : ``{curve index: params or (F, 3) points}``. A curve no fit matches
    (the fit fails, or without ``n_control`` its best fit is outside the tolerance) is
    kept exactly as read (its own degree, knots, poles and weights; ``kept_exact`` and
    ``reason`` in its result), unless ``strict``: then that is a :class:`FairingFailed`
    (exit 6) naming the curve.
    """
    tol = TOL.fit * wireframe.diagonal() if tolerance is None else float(tolerance)
    results, curves = [], []
    for i, rec in enumerate(wireframe.curves):
        reason = None
        try:
            r = fit_curve(rec.geometry, tolerance=tol, degree=degree, n_control=n_control,
                          keep_knots=keep_knots, fixed_every=fixed_every,
                          fixed_params=(fixed_params or {}).get(i),
                          fixed_points=(fixed_points or {}).get(i))
            if n_control is None and not r.within_tolerance:
                reason = outside_tolerance(r, tol)
        except (UsageError, FairingFailed) as exc:
            reason = exc.message
        if reason is not None:
            if strict:
                raise FairingFailed(f"curve {rec.label}: {reason} (--strict)", wireframe.source)
            results.append(kept_exact(rec.geometry, tol, reason))
            curves.append(rec)
            continue
        results.append(r)
        curves.append(rec.with_geometry(NurbsData.from_bspline(r.curve)))
    return wireframe.with_curves(curves), results


def outside_tolerance(result: FitResult, tol: float) -> str:
    """Why ``result``, the best fit found, is not used: it deviates more than ``tol``."""
    return (f"no fit within the tolerance {tol:.3g} (the best, with {result.n_control} "
            f"control points, deviates {result.max_deviation:.3g})")


def kept_exact(g: NurbsData, tol: float, reason: str) -> FitResult:
    """The result of a curve kept exactly as read (no fit; deviation 0)."""
    return FitResult(None, 0.0, float(tol), True, np.array(g.domain, float), g.end_points(),
                     0.0, g.n_poles, kept_exact=True, reason=reason)
