"""The adaptive quadrature and curvature samples of :mod:`.metrics`, as loops over numbers.

``metrics._adaptive`` evaluates a curve of a few spans a few hundred times over numpy
arrays of a few dozen numbers, where numpy's per-call cost is most of the time. These
functions do the same arithmetic point by point, in the part of numpy and Python that
numba compiles (:func:`wireframe_fair.jit.compiled`); they also run as plain Python (the
tests do, on small curves).

Same operations, same order, so that the compiled result equals the numpy one (the
tests compare them): the B-spline values are scipy's de Boor recursion and linear
combination (``_deBoor_D`` and ``evaluate_spline`` of scipy's ``__fitpack.cc``: the
derivative of order ``nu`` from its own recursion, the poles summed from 0 in order);
sums of three terms in the order numpy sums them (``row_norms`` left to right; the
``einsum`` dot products as ``(a0 b0 + a2 b2) + a1 b1``, the order of numpy's SIMD loop
on x86-64); powers by ``math.pow`` (the C library's, as numpy's ``**``); sums over pieces
row by row in their order, as numpy reduces an ``(n, 3)`` array over its first axis.

Inputs: knots ``t``; poles ``c``, ``(n, 3)`` or homogeneous ``(n, 4)`` (rational); degree
``k`` (>= 3: derivatives up to the third from their own recursion); the domain
``lo, hi`` and ``mode`` (0: parameters clipped to it, 1: wrapped, a closed curve); Gauss
nodes ``xg`` and weights ``wg`` on [0, 1].
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["KERNELS", "LOOPS", "find_interval", "deboor", "quotient", "combine", "local", "piece_integrals",
           "adaptive", "points_and_curvature", "zigzag"]

KERNELS = ("find_interval", "deboor", "quotient", "combine", "local", "_mod", "_param", "piece_integrals", "_row_sum",
           "_joined", "_joined_rows", "adaptive", "points_and_curvature", "zigzag")
LOOPS: dict = {}


def find_interval(t, k, x):
    """``l`` with ``t[l] <= x < t[l + 1]`` (``k <= l < n``, the last span closed), -1
    outside ``[t[k], t[n]]`` or for NaN (scipy's ``_find_interval`` without extrapolation)."""
    n = t.shape[0] - k - 1
    if x != x or x < t[k] or x > t[n]:
        return -1
    l = k + 1
    while x >= t[l] and l != n:
        l += 1
    return l - 1


def deboor(t, x, k, ell, m, h):
    """The ``k + 1`` non-zero ``m``-th derivatives of the basis functions at ``x`` into
    ``h[:k + 1]`` (scipy's ``_deBoor_D``: ``k - m`` value steps, then ``m`` derivative steps)."""
    h[0] = 1.0
    for j in range(1, k - m + 1):
        saved = 0.0
        for n in range(1, j + 1):
            xb = t[ell + n]
            xa = t[ell + n - j]
            if xb == xa:
                h[n - 1] = saved
                saved = 0.0
                continue
            w = h[n - 1] / (xb - xa)
            h[n - 1] = saved + w * (xb - x)
            saved = w * (x - xa)
        h[j] = saved
    for j in range(k - m + 1, k + 1):
        saved = 0.0
        for n in range(1, j + 1):
            xb = t[ell + n]
            xa = t[ell + n - j]
            if xb == xa:
                h[n - 1] = saved
                saved = 0.0
                continue
            w = float(j) * h[n - 1] / (xb - xa)
            h[n - 1] = saved - w
            saved = w
        h[j] = saved


def combine(t, c, k, x, nder, h, d):
    """Points and derivatives up to ``nder`` at one parameter into ``d[:nder + 1, :3]``
    (scipy's ``evaluate_spline``: each order from its own recursion, the poles summed
    from 0 in order; NaN outside the knots' range); ``h`` (``2k + 2``) is scratch. Four
    columns of ``c``: homogeneous poles ``(w P, w)`` of a rational curve, whose
    derivatives follow by the quotient rule as ``NurbsData.derivatives`` applies it."""
    ell = find_interval(t, k, x)
    nc = c.shape[1]
    for nu in range(nder + 1):
        if ell < 0:
            for j in range(nc):
                d[nu, j] = np.nan
            continue
        deboor(t, x, k, ell, nu, h)
        for j in range(nc):
            s = 0.0
            for a in range(k + 1):
                s += c[ell + a - k, j] * h[a]
            d[nu, j] = s
    if nc == 4:
        quotient(d, nder)


def quotient(d, nder):
    """In place: ``C^(j) = (A^(j) - sum_i binom(j, i) w^(i) C^(j-i)) / w`` from the
    homogeneous ``d[j] = (A^(j), w^(j))``, in the order of ``nurbs._quotient``."""
    for j in range(nder + 1):
        for col in range(3):
            acc = d[j, col]
            for i in range(1, j + 1):
                binom = 1.0 if i == j else float(j)  # j <= 3: binom(j, i) is 1 or j
                acc -= binom * d[i, 3] * d[j - i, col]
            d[j, col] = acc / d[0, 3]


def local(t, c, k, x, h, d):
    """``(speed, k, dk/ds)`` at one parameter ``x`` (already clipped or wrapped), the
    formulas of ``metrics._local``; ``h`` (``2k + 2``) and ``d`` (``4, 3``) are scratch."""
    combine(t, c, k, x, 3, h, d)
    a0, a1, a2 = d[1, 0], d[1, 1], d[1, 2]
    b0, b1, b2 = d[2, 0], d[2, 1], d[2, 2]
    e0, e1, e2 = d[3, 0], d[3, 1], d[3, 2]
    sp = math.sqrt(a0 * a0 + a1 * a1 + a2 * a2)
    c0, c1, c2 = a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0
    f0, f1, f2 = a1 * e2 - a2 * e1, a2 * e0 - a0 * e2, a0 * e1 - a1 * e0
    cn = math.sqrt(c0 * c0 + c1 * c1 + c2 * c2)
    cdot = (c0 * f0 + c2 * f2) + c1 * f1
    d12 = (a0 * b0 + a2 * b2) + a1 * b1
    if sp == 0.0 or sp != sp:
        return sp, np.nan, np.nan
    sp3 = math.pow(sp, 3.0)
    first = cdot / (cn * sp3) if cn > 1e-300 else 0.0
    dk_du = first - 3.0 * cn * d12 / math.pow(sp, 5.0)
    return sp, cn / sp3, dk_du / sp


def piece_integrals(t, c, k, lo, hi, mode, a, b, xg, wg):
    """``(pieces, 3)``: the Gauss rule for ``int (1, k^2, (dk/ds)^2) |x'| du`` on every
    ``[a[i], b[i]]`` (``metrics._piece_integrals``)."""
    out = np.empty((a.shape[0], 3))
    h = np.empty(2 * k + 2)
    d = np.empty((4, c.shape[1]))
    for i in range(a.shape[0]):
        w = b[i] - a[i]
        s0, s1, s2 = 0.0, 0.0, 0.0
        for g in range(xg.shape[0]):
            sp, kk, dk = local(t, c, k, _param(a[i] + w * xg[g], lo, hi, mode), h, d)
            s0 += sp * wg[g]
            s1 += kk * kk * sp * wg[g]
            s2 += dk * dk * sp * wg[g]
        out[i, 0], out[i, 1], out[i, 2] = s0 * w, s1 * w, s2 * w
    return out


def _param(x, lo, hi, mode):
    """``x`` clipped to ``[lo, hi]`` (mode 0) or wrapped into it (mode 1, a closed curve),
    as the curve's own evaluation does."""
    if mode == 1:
        return lo + _mod(x - lo, hi - lo)
    return min(max(x, lo), hi)


def _mod(x, p):
    """``np.mod(x, p)`` for ``p > 0`` (C's ``fmod``, moved to the sign of ``p``)."""
    r = np.fmod(x, p)
    if r != 0.0:
        if (r < 0.0) != (p < 0.0):
            r += p
    else:
        r = math.copysign(0.0, p)
    return r


def adaptive(t, c, k, lo, hi, mode, br, xg, wg, rtol, max_level, budget):
    """``(3,)``: ``metrics._adaptive`` on the pieces between ``br``: the same halvings,
    acceptance and budget, the pieces kept in the same order."""
    a, b = br[:-1].copy(), br[1:].copy()
    width = br[-1] - br[0]
    whole = piece_integrals(t, c, k, lo, hi, mode, a, b, xg, wg)
    done = np.zeros(3)
    used = a.shape[0]
    for _ in range(max_level):
        n = a.shape[0]
        mid = 0.5 * (a + b)
        left = piece_integrals(t, c, k, lo, hi, mode, a, mid, xg, wg)
        right = piece_integrals(t, c, k, lo, hi, mode, mid, b, xg, wg)
        halves = left + right
        used += 2 * n
        est = done + _row_sum(halves, np.ones(n, np.bool_))
        if not (math.isfinite(est[0]) and math.isfinite(est[1]) and math.isfinite(est[2])):
            return est
        L = est[0] if not 1e-300 > est[0] else 1e-300
        floor = np.array([L, 1.0 / L, math.pow(L, -3.0)])
        tol = np.empty(3)
        for j in range(3):
            tol[j] = rtol * max(abs(est[j]), floor[j])
        err = np.abs(halves - whole)
        ok = np.empty(n, np.bool_)
        for i in range(n):
            frac = (b[i] - a[i]) / width
            fine, finite = True, True
            for j in range(3):
                if not err[i, j] <= tol[j] * frac:
                    fine = False
                if not math.isfinite(err[i, j]):
                    finite = False
            ok[i] = fine or not finite
        nbad = n - int(np.sum(ok))
        left_over = _row_sum(err, ~ok)
        if (left_over[0] <= tol[0] and left_over[1] <= tol[1] and left_over[2] <= tol[2]) \
                or used + 4 * nbad > budget:
            ok[:] = True
            nbad = 0
        done = done + _row_sum(halves, ok)
        bad = ~ok
        a, b = _joined(a, mid, bad), _joined(mid, b, bad)
        whole = _joined_rows(left, right, bad)
        if a.shape[0] == 0:
            break
    return done + _row_sum(whole, np.ones(whole.shape[0], np.bool_))


def _row_sum(x, rows):
    """``x[rows].sum(axis=0)`` of an ``(n, 3)`` array: the first row, then the others
    added in order (zeros when no row is selected)."""
    out = np.zeros(3)
    first = True
    for i in range(x.shape[0]):
        if rows[i]:
            if first:
                out[0], out[1], out[2] = x[i, 0], x[i, 1], x[i, 2]
                first = False
            else:
                out[0], out[1], out[2] = out[0] + x[i, 0], out[1] + x[i, 1], out[2] + x[i, 2]
    return out


def _joined(x, y, rows):
    """``np.concatenate([x[rows], y[rows]])``."""
    m = int(np.sum(rows))
    out = np.empty(2 * m)
    j = 0
    for i in range(x.shape[0]):
        if rows[i]:
            out[j], out[m + j] = x[i], y[i]
            j += 1
    return out


def _joined_rows(x, y, rows):
    """``np.concatenate([x[rows], y[rows]])`` of ``(n, 3)`` arrays."""
    m = int(np.sum(rows))
    out = np.empty((2 * m, 3))
    j = 0
    for i in range(x.shape[0]):
        if rows[i]:
            for c in range(3):
                out[j, c], out[m + j, c] = x[i, c], y[i, c]
            j += 1
    return out


def points_and_curvature(t, c, k, lo, hi, mode, u):
    """``(points (m, 3), curvature (m,))`` at parameters ``u``: ``metrics``'
    ``points_and_curvature``, ``|x' x x''| / |x'|^3`` (NaN where ``x' = 0``)."""
    m = u.shape[0]
    x = np.empty((m, 3))
    kappa = np.empty(m)
    h = np.empty(2 * k + 2)
    d = np.empty((3, c.shape[1]))
    for q in range(m):
        combine(t, c, k, _param(u[q], lo, hi, mode), 2, h, d)
        x[q, 0], x[q, 1], x[q, 2] = d[0, 0], d[0, 1], d[0, 2]
        a0, a1, a2 = d[1, 0], d[1, 1], d[1, 2]
        b0, b1, b2 = d[2, 0], d[2, 1], d[2, 2]
        sp = math.sqrt(a0 * a0 + a1 * a1 + a2 * a2)
        c0, c1, c2 = a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0
        kappa[q] = math.sqrt(c0 * c0 + c1 * c1 + c2 * c2) / math.pow(sp, 3.0) if sp != 0.0 else np.nan
    return x, kappa


def zigzag(v, delta):
    """The hysteresis walk of ``metrics.count_extrema`` over all of ``v``: a maximum
    counts once the values fall more than ``delta`` below it, a minimum once they rise
    more than ``delta`` above it (numpy's version walks the turning points only: the
    walk changes state nowhere else, and walks them as a list of Python floats: the
    same comparisons, without a numpy scalar per step)."""
    trend, ext, count = 0, v[0], 0
    for i in range(1, len(v)):
        x = v[i]
        if trend == 0:
            if abs(x - v[0]) > delta:
                trend = 1 if x > v[0] else -1
                ext = x
        elif trend * (x - ext) > 0:
            ext = x
        elif trend * (ext - x) > delta:
            count += 1
            trend, ext = -trend, x
    return count
