"""Where each faired curve starts: its fit (or, for a noisy input, its denoised
estimate kept inside the tolerance tube), the user's fixed points on it, and the record
a run keeps of it (:class:`Plan`)."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..curves.bspline import BSplineCurve, row_norms
from ..curves.distance import feet
from ..curves.nurbs import NurbsData
from ..curves.pieces import SpanPolynomials
from ..errors import FairingFailed, UsageError
from ..fitting import denoise
from ..fitting.fit import Fitter, outside_tolerance
from ..model.wireframe import Wireframe
from ..modes import Denoise, LengthMode
from ..quality.metrics import curve_metrics, length
from ..quality.tube import distances_above, reference, sure_bounds
from .options import FairOptions

__all__ = ["Plan", "start_fit", "start_denoised", "refined_in_tube", "assign_fix_points",
           "StartJob", "Start", "start_curve", "start_degree", "length_within", "in_tube", "MIN_CONTROL", "DENOISE_TRIES", "TUBE_REWEIGHTS", "REFINE_MAX_GROWTH"]

#: fewest control points of a faired cubic (four more per degree above: the sixth-order
#: energy of a quintic needs the span count to reach its optimum, docs/theory.md; and
#: more where interior fixed points need them)
MIN_CONTROL = 8
#: smoothing weights a noisy curve's estimate tries (half a decade apart) to stay in the
#: tube, and the reweightings of its refinement that pull it back into the tube
DENOISE_TRIES, TUBE_REWEIGHTS = 12, 6
#: a refinement of a denoised curve that lengthens it by more than this (relative)
#: follows the noise, not the data's shape (measured: docs/benchmarks.md)
REFINE_MAX_GROWTH = 0.03
#: samples per curve that find the candidates for a user fixed point
FIX_SAMPLES = 2000


@dataclass(eq=False)
class Plan:
    """State of one faired curve during a run."""

    index: int
    curve: BSplineCurve
    input: NurbsData
    fixed: list                      # [(u on the fitted curve, target point)]
    length_in: float
    ref: tuple                       # (kdtree, dense input points)
    T: float = 1.0
    anchor: np.ndarray = None        # control points the fidelity term pulls towards
    frozen: bool = False
    kept: bool = False
    metrics_in: object = None        # curve_metrics of the input
    history: list = field(default_factory=list)  # stage-end states inside the tube
    spread: float = 2.0              # reach of the final projection's correction (projection.smooth_metric)
    noise: float = 0.0               # estimated noise sigma of a denoised input (:mod:`.denoise`)
    retouched: NurbsData = None      # the input itself, retouched (:mod:`.retouch`)
    fixed_in: list = None            # fixed points in the retouched input's parameter
    ctx: dict = field(default_factory=dict)


def length_within(mode: LengthMode, band: float, L: float, L_in: float) -> bool:
    """Whether length ``L`` meets the length option for input length ``L_in``
    (``keep``: to 1e-9, ``band``: within ``band`` relative, ``free``: always)."""
    band = band if mode == LengthMode.BAND else 1e-9
    return mode == LengthMode.FREE or abs(L - L_in) <= band * L_in


@dataclass(frozen=True, eq=False)
class StartJob:
    """What one faired curve's start needs (:func:`start_curve`): the input record, the
    options, the tolerance and the fit's, the user's fixed points on it, the length rule,
    whether the input's metrics run compiled (the same values)."""

    rec: object
    options: FairOptions
    tol: float
    fit_tol: float
    fix: np.ndarray
    mode: LengthMode
    band: float
    compiled: bool = False


@dataclass(frozen=True, eq=False)
class Start:
    """A faired curve's start: its tube reference, starting curve and fixed points, the
    noise of a denoised input (0 if not), the input's metrics and length, whether a
    noisy input's length is released, or (``failure``) why no fit matches it."""

    ref: tuple = None
    curve: BSplineCurve = None
    fixed: list = None
    sigma: float = 0.0
    metrics_in: object = None
    length_in: float = None
    length_released: bool = False
    failure: str = None


def start_curve(job: StartJob) -> Start:
    """The start of one curve (independent of every other: run in worker processes for
    a big part)."""
    rec, options = job.rec, job.options
    g = rec.geometry
    test = options.denoise == Denoise.AUTO and g.n_poles >= denoise.MIN_POLES
    samples = denoise.noise_samples(g) if test else None
    is_noisy = test and denoise.is_noisy(g, samples)
    # a noisy input's polyline from the noise test's samples: its exact arc-length table
    # would serve nothing else
    ref = reference(g, max(4000, 8 * g.n_poles), job.tol, polygon=samples[:2] if is_noisy else None,
                    evaluate=samples.poly.points if is_noisy and samples.poly else None)
    noisy = start_denoised(rec, options, job.tol, job.fix, ref) if is_noisy else None
    try:
        curve, fixed, sigma = noisy or (*start_fit(rec, options, job.fit_tol, job.fix, job.tol), 0.0)
    except FairingFailed as exc:
        return Start(failure=exc.message)
    # the input's metrics (adaptive: the length the report measures); a denoised
    # curve is not compared with its noise (finishing.no_less_fair), so it needs them
    # only when its length is held: else the fixed 8-point rule per span (the exact
    # metrics of a noisy interpolant are costly: near-cusps in every span)
    m_in, L, released = None, None, False
    if sigma:
        L = length(rec.geometry, subdivide=1, jet=samples.poly)
        # the input's length is mostly noise: holding it would put the noise back
        released = job.mode != LengthMode.FREE and not length_within(job.mode, job.band, curve.length(), L)
    if not sigma or (job.mode != LengthMode.FREE and not released):
        m_in = curve_metrics(rec.geometry, compiled=job.compiled)
        L = m_in.length
    return Start(ref, curve, fixed, sigma, m_in, L, released)


def start_degree(options: FairOptions) -> int:
    """Degree of the starting fits: cubic for flows up to fourth order, quintic for the
    sixth-order one (its energy is in third derivatives: a cubic's are piecewise
    constant, and its steady states converge only at second order in the span)."""
    from ..flows import get_flow
    return 5 if get_flow(options.flow_id).order >= 6 else 3


def start_fit(rec, options: FairOptions, fit_tol: float, fix_points, tol: float = np.inf):
    """The starting fit of a curve: ``(curve, fixed)``; :class:`FairingFailed` naming the
    curve when no fit exists or the best one leaves the ``tol`` tube (the caller keeps
    the curve exactly as read unless ``strict``). A fit with too few control points is
    refitted at larger counts by the same :class:`.fit.Fitter` (the input's breaks and
    base samples are made once), its deviation unmeasured: the count is taken whatever it
    is, and the fixed points are the same at every count."""
    degree = start_degree(options)
    try:
        fitter = Fitter(rec.geometry, tolerance=fit_tol, degree=degree,
                        fixed_every=options.fix_every or None,
                        fixed_points=fix_points if len(fix_points) else None)
        r = fitter.search(decide=True)   # the deviation serves the decision alone
    except (FairingFailed, UsageError) as exc:
        raise FairingFailed(f"curve {rec.label}: {exc.message}") from exc
    if not r.max_deviation <= tol:
        raise FairingFailed(f"curve {rec.label}: {outside_tolerance(r, tol)}")
    curve = r.curve
    need = MIN_CONTROL + 4 * (degree - 3) + 3 * max(len(r.fixed_params) - 2, 0)
    for n in range(need, need + 8) if curve.n_control < need else ():
        try:  # the fit places knots at the input's kinks: not every count fits them
            curve = fitter.curve_at(n)
        except UsageError:
            continue
        break
    fixed = [(float(u), np.asarray(p, float)) for u, p in zip(r.fixed_params[1:-1], r.fixed_points[1:-1])]
    return curve, fixed


def start_denoised(rec, options: FairOptions, tol: float, fix_points, ref):
    """Start of a noisy curve (:mod:`.denoise`): ``(curve, fixed, sigma)``, or ``None``
    when no estimate fits the tolerance tube. The estimate of generalised
    cross-validation, reduced and refined first (:func:`refined_in_tube`); where that
    cannot stay in the tube, finer reductions, then weaker smoothing, half a decade at a
    time (at most :data:`DENOISE_TRIES`)."""
    try:
        est = denoise.smooth_estimate(rec.geometry)
    except np.linalg.LinAlgError:
        return None  # the ordinary fit takes it
    X = est.samples
    m = max(200, 8 * rec.geometry.n_poles)  # the distance to a zigzag input varies per span
    for k in range(est.best, -1, -4)[:DENOISE_TRIES]:
        smooth = est.curve(k)
        try:
            fits = denoise.reducer(smooth, max(est.sigma, 1e-9 * tol), fixed_every=options.fix_every or None,
                                   fixed_points=fix_points if len(fix_points) else None)
            r = denoise.reduce(smooth, max(est.sigma, 1e-9 * tol), fits=fits)
        except (FairingFailed, UsageError):
            return None
        fixed = [(float(u), np.asarray(p, float)) for u, p in zip(r.fixed_params[1:-1], r.fixed_points[1:-1])]
        if fixed:
            if in_tube(r.curve, ref, m, 0.9 * tol):
                return r.curve, fixed, max(est.sigma, 1e-300)
            continue
        # a coarser space cannot bend locally into the tube: finer reductions next
        for scale in (1.0, 0.5, 0.25):
            if scale < 1.0:   # the same estimate, no fixed points: its set-up serves again
                free = not options.fix_every and not len(fix_points)
                r = denoise.reduce(smooth, max(scale * est.sigma, 1e-9 * tol), fits=fits if free else None)
            curve = refined_in_tube(r.curve, X, m, ref, tol)
            if curve is not None:
                return curve, [], max(est.sigma, 1e-300)
    return None


def refined_in_tube(curve, X, m, ref, tol):
    """:func:`.denoise.refine` of a reduced estimate on the input's samples ``X``, kept
    inside 0.9 x the tolerance tube (distances at ``m`` points: as densely as the input's
    poles, since the distance to a zigzag input varies on the scale of its spans): where
    the refined curve leaves it (a run of same-sign noise: the clean curve itself is up to
    ~3 sigma from a noisy interpolant), the samples there weigh 4x more, up to
    :data:`TUBE_REWEIGHTS` times; a refinement longer than :data:`REFINE_MAX_GROWTH`
    is not used; else the unrefined curve if it is inside, else ``None``."""
    w = np.ones(X.shape[0])
    fast = X.shape[0] >= denoise.POLY_SAMPLES   # the refinement's own evaluation (its docs)
    L0 = curve.length()
    u0 = denoise.sample_params(curve, X)   # the first round's: the same for every weighting,
    basis = curve.local_basis(u0, 0)[1:]    # and so is their basis
    for _ in range(TUBE_REWEIGHTS + 1):
        c = denoise.refine(curve, X, weights=w, params=u0, basis=basis)
        if c.length() > (1.0 + REFINE_MAX_GROWTH) * L0:
            break  # the refinement follows the noise: keep the reduced estimate
        u = np.linspace(*c.domain, m)
        # a sure bound from every 8th point's nearest vertex (16th on a long input: its
        # points are close, and the bound only spares queries; decisions do not move)
        known = sure_bounds(c, ref, u, 16 if fast else 8, points=SpanPolynomials(c).points(u) if fast else None)
        if known[1].size and known[1].max() <= 0.9 * tol:
            return c
        d = distances_above(c, ref, u, 0.85 * tol, known)  # all it compares: with 0.85 tol and more
        if d.max() <= 0.9 * tol:
            return c
        out = u[d > 0.85 * tol]
        fu = denoise.foot_params(c, X)
        near = np.min(np.abs(fu[:, None] - out[None, :]), axis=1) <= 2.0 * (u[1] - u[0]) * (m / X.shape[0])
        w[near] *= 4.0
    return curve if in_tube(curve, ref, m, 0.9 * tol) else None


def in_tube(curve, ref, m: int, limit: float) -> bool:
    """Whether the distances of ``m`` points of ``curve`` (uniform in its parameter) to
    the tube's polyline ``ref`` are all within ``limit`` (:func:`.tube.deviation`'s
    decision; a sure bound first, the measurement only when that does not decide)."""
    u = np.linspace(*curve.domain, m)
    known = sure_bounds(curve, ref, u)
    if known[1].size and known[1].max() <= limit:
        return True
    return bool(distances_above(curve, ref, u, limit, known).max() <= limit)


def assign_fix_points(wf: Wireframe, faired: list, points, tol: float) -> dict:
    """Each user fixed point goes to the nearest faired curve, which must be within
    ``tol`` of it. Dense samples find the candidates (a curve is one where its nearest
    sample is within one sample spacing of the closest sample of any curve); their exact
    distances (:func:`.distance.feet`) decide, so that a point on a long curve between
    two samples is not turned away for the gap between them."""
    out = {i: [] for i in faired}
    samples = {i: wf.curves[i].geometry.sample(FIX_SAMPLES) for i in faired}
    spacing = {i: float(np.max(row_norms(np.diff(x, axis=0)))) for i, x in samples.items()}
    for p in points:
        p = np.asarray(p, float)
        near = {i: float(np.min(row_norms(x - p))) for i, x in samples.items()}
        closest = min(near.values(), default=np.inf)
        best, where = np.inf, None
        for i in (i for i in faired if near[i] - spacing[i] <= closest):
            d = float(feet(p[None], wf.curves[i].geometry)[1][0])
            if d < best:
                best, where = d, i
        if where is None or best > tol:
            at = ", ".join(f"{x:.9g}" for x in p)
            raise UsageError(f"fixed point ({at}) is {best:.3g} from the nearest free-form "
                             f"curve (more than the tolerance {tol:.3g})")
        out[where].append(p)
    return {i: np.array(v) for i, v in out.items() if v}
