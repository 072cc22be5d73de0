"""Geometric fairness measures of one curve (numpy, and scipy's compiled B-spline evaluation).

A curve is a :class:`~wireframe_fair.curves.nurbs.NurbsData` or a
:class:`~wireframe_fair.curves.bspline.BSplineCurve`. All measures are geometric (independent of
the parametrisation) and in the curve's length unit: curvature ``k`` in 1/length, arc
length ``s`` in length.

Derivatives. Both types are evaluated (:mod:`wireframe_fair.curves.evaluation`) from
their knots and poles up to the **third** derivative (de Boor's algorithm on the
homogeneous poles, scipy's ``BSpline``; Piegl & Tiller A4.2 for the rational quotient rule
``C^(j) = (A^(j) - sum_{i=1..j} binom(j, i) w^(i) C^(j-i)) / w``), so ``dk/ds`` uses the
exact formula, with ``c = x' x x''`` and ``c' = x' x x'''``::

    k     = |c| / |x'|^3
    dk/du = (c . c') / (|c| |x'|^3) - 3 |c| (x' . x'') / |x'|^5
    dk/ds = (dk/du) / |x'|

Quadrature. Every integral ``int f ds = int f |x'| du`` is split at the knots inside the
domain (the integrand is smooth inside a span). With ``subdivide=n`` every span is cut
into ``n`` equal pieces with ``n_gauss`` Gauss-Legendre points each (a fixed rule, used
to measure convergence). By default the rule is *adaptive*: 8 points on every span (4
pieces per rational span); a piece ``h`` wide (of a domain ``H`` wide) is accepted when
the 8-point rule on its halves differs from the rule on the whole by at most
``RTOL (h / H) x total`` (``RTOL = 1e-9``; floors ``RTOL x (L, 1/L, 1/L^3)`` per
integral), else halved; all pieces are accepted once the summed differences are below
``RTOL x total``, after 16 halvings, or when the work budget (64 pieces per span + 1000)
is spent -- a pathological micro-span (real CAD files have spans 1e-7 long with
``k ~ 1e4``) then costs milliseconds, not minutes, and the value is the best estimate.
The integrands are not polynomial, and near an inflection of a space curve
(``|x' x x''|`` nearly 0) ``dk/ds`` turns over a short interval; the adaptive rule
resolves it. On the test curves the result is exact to ~1e-12 relative.

Machine code. ``compiled=True`` (:func:`integrals`, :func:`curve_metrics`,
:func:`curvature_extrema`) runs the quadrature and the extrema samples of a curve of
degree >= 3 as :mod:`.metrics_kernels` compiled by numba: the same operations in the
same order, so the same values; worth numba's load where a run measures many curves.

Jumps. A curve that is only C1 at a knot (degree 2, or a multiple knot) has a curvature
*jump* there; the jump is a Dirac term in ``dk/ds`` that no finite integral carries, so
``curvature_variation`` counts the smooth part inside the spans only (the jumps still
show in ``curvature_extrema``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .. import jit
from ..curves.bspline import BSplineCurve, cross, row_norms
from ..curves.evaluation import check_curve, curvature, derivatives3, is_rational, points_and_curvature
from ..curves.jet import Jet, cached_pieces, sample_size_bound
from ..curves.nurbs import basis_matrices
from ..curves.quadrature import gauss_legendre, span_pieces, span_quadrature
from ..model.graph import pair_angle_deg
from . import metrics_kernels

__all__ = [
    "CurveMetrics", "curve_metrics", "length", "bending_energy", "curvature_variation",
    "curvature_extrema", "count_extrema", "curvature_profile", "end_curvature_round_off",
    "POLE_PRECISION", "tangent_angle_deg", "is_closed", "CLOSED_RTOL", "arc_length_params",
    "quadrature", "curvature_jumps", "cumulative_length", "extrema_params", "integrals",
    "is_less_fair", "load_compiled",
]

#: Gauss points per quadrature piece.
N_GAUSS = 8
#: Initial pieces per knot span (adaptive quadrature): polynomial, rational.
SUBDIVIDE = (1, 4)
#: Adaptive quadrature: relative accuracy, maximum halvings of a piece, and the work
#: budget in pieces (per knot span, plus 1000).
RTOL = 1e-9
MAX_LEVEL = 16
MAX_PIECES_PER_SPAN = 64
#: Curvature samples per knot span for extrema counting (x 4 for rational spans).
EXTREMA_SAMPLES = 24


# --------------------------------------------------------------------------- local quantities


def quadrature(curve, n_gauss: int | None = None, subdivide: int | None = None):
    """Fixed rule: Gauss points ``u`` and weights ``w`` (in ``du``), ``subdivide`` pieces
    per knot span (default :data:`SUBDIVIDE`), ``n_gauss`` points per piece."""
    g = N_GAUSS if n_gauss is None else int(n_gauss)
    s = SUBDIVIDE[is_rational(curve)] if subdivide is None else int(subdivide)
    if g < 1 or s < 1:
        raise ValueError(f"n_gauss and subdivide must be >= 1, got {g} and {s}")
    return span_quadrature(curve, g, s)


@dataclass(frozen=True)
class _Local:
    """Differential quantities at parameters: speed, curvature, dk/ds."""

    speed: np.ndarray
    k: np.ndarray
    dk_ds: np.ndarray


def _local(curve, u, jet=None) -> _Local:
    """Speed, ``k`` and ``dk/ds`` (module formulas); NaN where ``x' = 0``. ``jet``: the
    curve's :class:`~wireframe_fair.curves.jet.Jet`, when the caller evaluates it many times."""
    _, d1, d2, d3 = (Jet(curve) if jet is None else jet)(u, 3)
    sp = row_norms(d1)
    c = cross(d1, d2)
    cn = row_norms(c)
    cdot = np.einsum("qc,qc->q", c, cross(d1, d3))
    d12 = np.einsum("qc,qc->q", d1, d2)
    with np.errstate(divide="ignore", invalid="ignore"):
        sp3 = sp**3
        first = np.divide(cdot, cn * sp3, out=np.zeros_like(cn), where=cn > 1e-300)
        dk_du = first - 3.0 * cn * d12 / sp**5
        bad = sp == 0
        k, dk_ds = cn / sp3, dk_du / sp
    k[bad], dk_ds[bad] = np.nan, np.nan
    return _Local(sp, k, dk_ds)


#: relative precision of a pole coordinate: 16 significant digits as written, a few
#: float64 round-offs as computed
POLE_PRECISION = 1e-15


def end_curvature_round_off(curve) -> np.ndarray:
    """``(2,)``: how far the end curvature vectors of ``curve`` are determined by its
    poles, ``d = POLE_PRECISION`` of their largest coordinate: the curvature's first-order
    change when each pole moves by up to ``d`` per coordinate,
    ``|dk| <= sqrt(3) d (sum |R''_i| / |x'|^2 + (|x''| / |x'|^3 + 3 k / |x'|) sum |R'_i|)``.
    A short curve far from the origin has no end curvature below it: a tiny end leg
    divides the round-off of its poles by its square."""
    u = np.asarray(curve.domain, float)
    R = basis_matrices(curve, u, 2)
    P = np.asarray(curve.poles, float)
    out = np.empty(2)
    for e in (0, 1):
        used = np.nonzero(R[1, e] != 0.0)[0].tolist() + np.nonzero(R[2, e] != 0.0)[0].tolist()
        d = POLE_PRECISION * float(np.abs(P[sorted(set(used))]).max()) if used else 0.0
        d1, d2 = R[1, e] @ P, R[2, e] @ P
        s = float(np.linalg.norm(d1))
        k = float(np.linalg.norm(np.cross(d1, d2))) / s**3 if s > 0 else np.inf
        out[e] = np.sqrt(3.0) * d * (np.abs(R[2, e]).sum() / s**2 + (float(np.linalg.norm(d2)) / s**3
                                     + 3 * k / s) * np.abs(R[1, e]).sum()) if s > 0 else np.inf
    return out


# --------------------------------------------------------------------------- integrals


@dataclass(frozen=True)
class CurveMetrics:
    """Fairness measures of one curve (length unit of the curve).

    length = int ds; bending_energy = int k^2 ds (1/length);
    curvature_variation = int (dk/ds)^2 ds (1/length^3); curvature_extrema = number of
    significant strict local extrema of k (see :func:`curvature_extrema`).
    """

    length: float
    bending_energy: float
    curvature_variation: float
    curvature_extrema: int


def _piece_integrals(jet, a, b, xg, wg):
    """``(pieces, 3)``: Gauss rule for ``int (1, k^2, (dk/ds)^2) |x'| du`` on ``[a, b]``
    (``jet``: the curve's :class:`~wireframe_fair.curves.jet.Jet`)."""
    h = b - a
    loc = _local(None, (a[:, None] + h[:, None] * xg).ravel(), jet)
    f = np.empty((loc.k.size, 3))  # (1, k^2, (dk/ds)^2) x speed, without np.stack
    f[:, 0] = loc.speed
    np.multiply(loc.k**2, loc.speed, out=f[:, 1])
    np.multiply(loc.dk_ds**2, loc.speed, out=f[:, 2])
    return np.einsum("pgc,g->pc", f.reshape(a.size, xg.size, 3), wg) * h[:, None]


def _adaptive(curve, g, s, rtol, max_level, compiled=False):
    """Adaptive Gauss-Legendre (see the module docstring for the criterion, the budget
    and ``compiled``)."""
    xg, wg = gauss_legendre(g)
    br = cached_pieces(curve, s)
    a, b = br[:-1], br[1:]
    width = br[-1] - br[0]
    budget = MAX_PIECES_PER_SPAN * (br.size - 1) + 1000
    jet = Jet(curve)
    if compiled and jet.kernel_args is not None:
        return jit.compiled(metrics_kernels).adaptive(*jet.kernel_args, br, xg, wg, rtol, max_level, budget)
    whole = _piece_integrals(jet, a, b, xg, wg)
    done, used = np.zeros(3), a.size
    for _ in range(max_level):
        mid = 0.5 * (a + b)
        both = _piece_integrals(jet, np.concatenate([a, mid]), np.concatenate([mid, b]), xg, wg)
        left, right = both[:a.size], both[a.size:]
        halves = left + right
        used += 2 * a.size
        est = done + halves.sum(axis=0)
        if not np.all(np.isfinite(est)):
            return est  # undefined somewhere (x' = 0 at a Gauss point): NaN, no refining
        L = max(est[0], 1e-300)
        tol = rtol * np.maximum(np.abs(est), [L, 1.0 / L, L**-3])
        err = np.abs(halves - whole)
        ok = np.all(err <= tol * ((b - a) / width)[:, None], axis=1) | ~np.all(np.isfinite(err), axis=1)
        if np.all(err[~ok].sum(axis=0) <= tol) or used + 4 * np.count_nonzero(~ok) > budget:
            ok[:] = True  # globally converged, or out of budget: accept the halves
        done += halves[ok].sum(axis=0)
        bad = ~ok
        a, b = np.concatenate([a[bad], mid[bad]]), np.concatenate([mid[bad], b[bad]])
        whole = np.concatenate([left[bad], right[bad]])
        if a.size == 0:
            break
    return done + whole.sum(axis=0)


def _integrals(curve, n_gauss, subdivide, rtol=RTOL, max_level=MAX_LEVEL, compiled=False):
    """``(length, int k^2 ds, int (dk/ds)^2 ds)``: fixed rule when ``subdivide`` is
    given, else adaptive from :data:`SUBDIVIDE` pieces per span."""
    g = N_GAUSS if n_gauss is None else int(n_gauss)
    if subdivide is not None:
        u, w = quadrature(curve, g, subdivide)
        loc = _local(curve, u)
        ds = w * loc.speed
        return (float(np.sum(ds)), float(np.sum(loc.k**2 * ds)), float(np.sum(loc.dk_ds**2 * ds)))
    out = _adaptive(curve, g, SUBDIVIDE[is_rational(curve)], rtol, max_level, compiled)
    return tuple(float(x) for x in out)


#: relative growth of ``int (dk/ds)^2 ds`` that counts as less fair, and the absolute
#: floor ``CV_FLOOR / L^3`` below which two values are not told apart: the adaptive
#: quadrature's own absolute accuracy (``RTOL / L^3``, see the module docstring), i.e. a
#: curvature changing by 3e-5 / L over the length. Below it the comparison would be
#: decided by the quadrature's refinement path (docs/report.md, ``less_fair``).
LESS_FAIR_RTOL, CV_FLOOR = 1e-9, RTOL


def allowed_curvature_variation(before: CurveMetrics) -> float:
    """The most ``int (dk/ds)^2 ds`` a curve may have and still be no less fair than
    ``before``: ``LESS_FAIR_RTOL`` relative above it, plus the ``CV_FLOOR`` of round-off."""
    return (before.curvature_variation * (1 + LESS_FAIR_RTOL)
            + CV_FLOOR / max(before.length, 1e-300) ** 3)


def less_fair(after: CurveMetrics, before: CurveMetrics) -> bool:
    """``after`` is less fair than ``before``: more curvature variation (above
    :func:`allowed_curvature_variation`) or more curvature extrema. The report's
    ``less_fair`` and the fairing driver's revert use this."""
    return (after.curvature_variation > allowed_curvature_variation(before)
            or after.curvature_extrema > before.curvature_extrema)


def integrals(curve, compiled: bool = False) -> tuple:
    """``(length, int k^2 ds, int (dk/ds)^2 ds)`` by the adaptive rule: the integrals of
    :func:`curve_metrics`, without the extrema count (``compiled``: see the module
    docstring)."""
    check_curve(curve)
    return _integrals(curve, None, None, compiled=compiled)


def is_less_fair(curve, before: CurveMetrics, known: tuple | None = None,
                 compiled: bool = False) -> bool:
    """``less_fair(curve_metrics(curve), before)``, with the extrema counted only where
    the curvature variation does not decide it already; ``known``: the curve's
    :func:`integrals`, when they were computed (``compiled``: as there)."""
    L, _, v = integrals(curve, compiled) if known is None else known
    if v > allowed_curvature_variation(before):
        return True
    return curvature_extrema(curve, _length=L, compiled=compiled) > before.curvature_extrema


def load_compiled() -> None:
    """Load the machine code of ``compiled=True`` in this process now (numba's cache):
    worker processes forked after it share it instead of each loading it again."""
    jit.compiled(metrics_kernels)


def curve_metrics(curve, n_gauss: int | None = None, subdivide: int | None = None,
                  compiled: bool = False) -> CurveMetrics:
    """All measures of :class:`CurveMetrics` with one quadrature pass (``compiled``: as
    for :func:`integrals`)."""
    check_curve(curve)
    L, e, v = _integrals(curve, n_gauss, subdivide, compiled=compiled)
    return CurveMetrics(L, e, v, curvature_extrema(curve, _length=L, compiled=compiled))


def length(curve, n_gauss: int | None = None, subdivide: int | None = None, jet=None) -> float:
    """Arc length ``int |x'| du`` (quadrature of the module docstring); with a fixed rule
    (``subdivide`` given) from the first derivative alone, the same sum as
    :func:`curve_metrics`' length (``jet``: the derivative by another evaluation of
    ``curve``, as in :func:`points_and_curvature`; the sum then to its round-off)."""
    check_curve(curve)
    if subdivide is None:
        return _integrals(curve, n_gauss, subdivide)[0]
    u, w = quadrature(curve, N_GAUSS if n_gauss is None else int(n_gauss), subdivide)
    return float(np.sum(w * row_norms(curve(u, 1) if jet is None else jet(u, 1)[1])))


def bending_energy(curve, n_gauss: int | None = None, subdivide: int | None = None) -> float:
    """``int k^2 ds``; a circle of radius r gives ``2 pi / r``."""
    check_curve(curve)
    return _integrals(curve, n_gauss, subdivide)[1]


def curvature_variation(curve, n_gauss: int | None = None, subdivide: int | None = None) -> float:
    """``int (dk/ds)^2 ds`` over the spans (curvature jumps at knots excluded)."""
    check_curve(curve)
    return _integrals(curve, n_gauss, subdivide)[2]


# --------------------------------------------------------------------------- extrema


#: the gap of its ends, relative to its size, within which a curve may be closed
CLOSED_RTOL = 1e-9


def is_closed(curve, rtol: float = CLOSED_RTOL, angle_deg: float = 1e-4) -> bool:
    """Closed: a periodic BSplineCurve, or a NurbsData whose ends meet (within
    ``rtol`` x its chord size) with tangents within ``angle_deg``."""
    check_curve(curve)
    if isinstance(curve, BSplineCurve):
        return curve.closed
    a, b = curve.end_points()
    gap = np.linalg.norm(b - a)
    if gap > rtol * sample_size_bound(curve):  # surely open: no samples needed
        return False
    box = curve.sample_box  # (the box of curve.sample(64), kept by the curve)
    size = float(np.linalg.norm(box[1] - box[0]))
    if size == 0.0 or gap > rtol * size:
        return False
    t0, t1 = curve.end_tangents()
    return tangent_angle_deg(t1, t0) <= angle_deg


def count_extrema(values, delta: float, cyclic: bool = False, compiled: bool = False) -> int:
    """Strict local extrema of a sampled function whose prominence exceeds ``delta``.

    Hysteresis (zig-zag) walk: a maximum is counted once the values fall more than
    ``delta`` below it, a minimum once they rise more than ``delta`` above it. On an
    open sequence the end samples are not extrema (a dip at an end smaller than
    ``delta`` is ignored). A cyclic sequence is rotated to start at its maximum, which
    counts as one extremum when any other is found (the count is then even).
    """
    v = np.asarray(values, float)
    if v.ndim != 1 or v.size < 3:
        return 0
    if cyclic:
        i = int(np.argmax(v))
        v = np.concatenate([v[i:], v[:i], v[i:i + 1]])
    if compiled:  # the walk over all samples as machine code: the same count
        count = jit.compiled(metrics_kernels).zigzag(np.ascontiguousarray(v), float(delta))
    else:
        count = _zigzag(v, float(delta))
    return count + 1 if cyclic and count else count


def _zigzag(v, delta):
    # the walk changes state only at turning points: keep the first and last samples
    # and those where the sequence turns (the same count, a fraction of the loop)
    dv = np.sign(np.diff(v))
    nz = np.nonzero(dv)[0]
    if nz.size > 1:
        turn = nz[1:][dv[nz[1:]] != dv[nz[:-1]]]
        v = v[np.concatenate([[0], turn, [v.size - 1]])]
    return metrics_kernels.zigzag(v.tolist(), delta)


def extrema_params(curve, per_span=None):
    """The parameters where curvature extrema are counted: ``per_span`` (default
    :data:`EXTREMA_SAMPLES`) equal pieces per span, four times as many when rational."""
    return _extrema_params(curve, per_span).copy()


def _extrema_params(curve, per_span=None):
    n = EXTREMA_SAMPLES if per_span is None else int(per_span)
    return cached_pieces(curve, n * (4 if is_rational(curve) else 1))


def curvature_extrema(curve, rel: float = 1e-6, floor: float = 1e-3,
                      per_span: int | None = None, closed: bool | None = None,
                      _length: float | None = None, compiled: bool = False) -> int:
    """Number of strict local extrema of the curvature (curve "vertices").

    ``k`` is sampled at ``per_span`` points per knot span (default
    :data:`EXTREMA_SAMPLES`, x 4 on rational spans, knots included) and counted by
    :func:`count_extrema` with prominence threshold
    ``delta = rel (k_max - k_min) + floor max(k_max, 1 / L)`` (defaults 1e-6 and 1e-3:
    an extremum counts when it stands out by 0.1 % of the curvature scale, as on a
    curvature comb; round-off ripples of an exact line or circle, and the ripple of a
    cubic spline's curvature at its knots, count 0); ``L`` is the length
    (the polygon of the samples when not given). The ends of an open curve are not extrema; a closed
    curve (:func:`is_closed`, or ``closed=``) is counted cyclically (an ellipse has 4).
    Samples where ``k`` is undefined (``x' = 0``) are left out (``compiled``: see the
    module docstring).
    """
    check_curve(curve)
    u = _extrema_params(curve, per_span)
    args = Jet(curve).kernel_args if compiled else None
    if args is not None:
        x, k = jit.compiled(metrics_kernels).points_and_curvature(*args, u)
    else:
        x, k = points_and_curvature(curve, u)
    if not np.all(np.isfinite(k)):  # singular parametrisation at a sample: skip it
        x, k = x[np.isfinite(k)], k[np.isfinite(k)]
    if k.size < 3:
        return 0
    L = _length if _length is not None else float(np.sum(np.linalg.norm(np.diff(x, axis=0), axis=1)))
    kmax, kmin = float(k.max()), float(k.min())
    delta = rel * (kmax - kmin) + floor * max(kmax, 1.0 / L if L > 0 else 0.0)
    cyc = is_closed(curve) if closed is None else bool(closed)
    return count_extrema(k[:-1] if cyc else k, delta, cyclic=cyc, compiled=compiled)


# --------------------------------------------------------------------------- profile


def cumulative_length(curve, grid, n_gauss=N_GAUSS):
    """Arc length from the start to every node of ``grid`` (``n_gauss``-point Gauss per
    cell)."""
    xg, wg = gauss_legendre(n_gauss)
    h = np.diff(grid)
    u = (grid[:-1, None] + h[:, None] * xg).ravel()
    sp = np.linalg.norm(derivatives3(curve, u)[1], axis=1).reshape(h.size, n_gauss)
    return np.concatenate([[0.0], np.cumsum(h * (sp @ wg))])


def arc_length_params(curve, m: int, newton: int = 3,
                      per_span: int = 2) -> tuple[np.ndarray, np.ndarray]:
    """``(u, s)``: ``m`` parameters uniform in arc length and their arc lengths.

    ``s(u)`` is tabulated on a grid (``per_span`` pieces per span, x 4 when rational,
    8-point Gauss each), inverted by linear interpolation and refined by ``newton``
    steps ``u += (s* - s(u)) / |x'(u)|`` with ``s(u)`` integrated by Gauss from the
    nearest grid node (to ~1e-12 relative on smooth curves).
    """
    grid = span_pieces(curve, per_span * (4 if is_rational(curve) else 1))
    S = cumulative_length(curve, grid)
    target = np.linspace(0.0, S[-1], m)
    u = np.interp(target, S, grid)
    for _ in range(newton):
        s = _length_to(curve, grid, S, u)
        speed = np.linalg.norm(derivatives3(curve, u)[1], axis=1)
        step = np.divide(target - s, speed, out=np.zeros_like(s), where=speed > 0)
        u = np.clip(u + step, grid[0], grid[-1])
    return u, _length_to(curve, grid, S, u)


def _length_to(curve, grid, S, u):
    j = np.clip(np.searchsorted(grid, u, side="right") - 1, 0, grid.size - 2)
    xg, wg = gauss_legendre(N_GAUSS)
    h = u - grid[j]
    uq = grid[j][:, None] + h[:, None] * xg[None, :]
    sp = np.linalg.norm(derivatives3(curve, uq.ravel())[1], axis=1).reshape(uq.shape)
    return S[j] + h * (sp @ wg)


def curvature_profile(curve, m: int = 200, signed: bool = False, newton: int = 3):
    """``(s, k)``: ``m`` arc-length positions (uniform in s) and the curvature there.

    ``s`` is always the exact arc length of the sample; ``newton`` steps make the
    spacing uniform (:func:`arc_length_params`; ``newton=0``: only as uniform as the
    linear inversion of the tabulated ``s(u)``, a third of the cost, for plots).

    ``signed=True`` (plane curves only) gives ``k`` the sign of ``(x' x x'') . n`` with
    ``n`` the plane normal (from the SVD of samples, oriented so its largest component
    is positive); a space curve raises ValueError naming its out-of-plane extent.
    """
    check_curve(curve)
    if m < 2:
        raise ValueError(f"a curvature profile needs m >= 2 samples, got {m}")
    u, s = arc_length_params(curve, int(m), newton=int(newton))
    k = curvature(curve, u)
    if signed:
        k = k * _plane_sign(curve, u)
    return s, k


def _plane_sign(curve, u):
    p = derivatives3(curve, span_pieces(curve, 8))[0]
    q = p - p.mean(axis=0)
    _, sv, vt = np.linalg.svd(q, full_matrices=False)
    size = float(np.linalg.norm(p.max(axis=0) - p.min(axis=0)))
    out = float(np.abs(q @ vt[2]).max())
    if out > 1e-9 * max(size, 1e-300):
        raise ValueError(f"signed curvature needs a plane curve; points leave the best "
                         f"plane by {out:.3g} (size {size:.3g})")
    n = vt[2] * np.sign(vt[2][np.argmax(np.abs(vt[2]))])
    _, d1, d2, _ = derivatives3(curve, u)
    return np.sign(np.cross(d1, d2) @ n)


# --------------------------------------------------------------------------- angles


def tangent_angle_deg(a_end_tangent, b_start_tangent) -> float:
    """Angle in degrees between two tangent vectors: ``atan2(|a x b|, a . b)``.

    0 for a smooth (G1, same sense) continuation, 180 for a cusp. Accurate down to
    round-off (~1e-14 deg), unlike ``arccos``. Zero vectors raise ValueError.
    """
    a = np.asarray(a_end_tangent, float).reshape(3)
    b = np.asarray(b_start_tangent, float).reshape(3)
    na, nb = float(np.sqrt(a @ a)), float(np.sqrt(b @ b))
    if not (na > 0 and nb > 0):  # zero or NaN
        raise ValueError(f"tangent vectors must be non-zero, got norms {na} and {nb}")
    return pair_angle_deg(-a, b)


def curvature_jumps(ka, kb, floor: float = 0.0) -> tuple[float, float]:
    """The curvature jump between two curve ends with curvature vectors ``ka``, ``kb``,
    in the two measures designers know: CATIA's ``|ka - kb| / max(|ka|, |kb|)`` (the
    vectors) and Alias's ``||Ra| - |Rb|| / (|Ra| + |Rb|)`` (the radii, ``R = 1 / k``, i.e.
    ``| |ka| - |kb| | / (|ka| + |kb|)``). ``floor`` (a curvature, e.g. 1 / the model's
    diagonal) bounds both denominators from below, so that a straight end next to a
    nearly straight one does not count as a full jump. Both are 0 for two straight ends;
    the radius measure is at most 1, the vector measure at most 2 (opposite bends)."""
    ka, kb = np.asarray(ka, float), np.asarray(kb, float)
    na, nb = float(np.linalg.norm(ka)), float(np.linalg.norm(kb))
    if not (np.isfinite(na) and np.isfinite(nb)):
        return float("nan"), float("nan")
    if max(na, nb, floor) == 0.0:
        return 0.0, 0.0
    return float(np.linalg.norm(ka - kb)) / max(na, nb, floor), abs(na - nb) / max(na + nb, floor)
