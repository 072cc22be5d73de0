"""The arithmetic of the retouch's constrained Gauss-Newton iteration, as functions of arrays.

:mod:`.retouch` describes the method; these are its hot parts: the residual of
``F = int (dk/ds)^2 ds`` and its exact Jacobian, the constraint rows at a state, the
smoothest correction, the restore of the nonlinear rows, the reduced and damped step and
the sure bound on how far a state moved. They run as plain numpy, and they are written in
the part of numpy that numba compiles, so :func:`wireframe_fair.jit.compiled` can turn
the same functions into machine code for runs with many curves to retouch (a curve's
iteration is hundreds of operations on a few dozen numbers, where numpy's per-call cost
dominates).

Conventions: poles ``P`` are ``(n, 3)``; corrections and rows are coordinate-major
(``c * n + i``); ``R1, R2, R3`` are the basis matrices of the first three derivatives at
the Gauss points, ``R123`` the same stacked per point ``(m, 3, n)``; ``RL*``/``RR*`` the
first two derivatives' left and right limits at the knots below C2 (none: ``h`` empty).
Absent values are empty arrays: no length row (``g`` of size 0, target length NaN), no
reusable solve of the fixed rows (``G0inv`` of size 0).
"""

from __future__ import annotations

import numpy as np

from ..curves.bspline import cross

__all__ = ["KERNELS", "LOOPS", "BANDED_POLES", "derivatives", "residual", "jacobian",
           "jump_jacobian", "jump_chain", "rows_at", "smooth", "restore", "null_space", "normal_equations",
           "gram_loops", "candidate", "moved", "surely", "reduced_metric", "reflected", "jump_terms", "weigh",
           "metric", "value", "state", "step"]

#: poles from which the compiled step builds its Gauss-Newton matrix banded
BANDED_POLES = 32
#: step of the complex-step derivatives of the jump terms
COMPLEX_STEP = 1e-30
#: relative precision of the least-squares solves (numpy's ``rcond=None``)
EPS = float(np.finfo(np.float64).eps)


def dk_ds(d1, d2, d3):
    """``(dk/ds, |x'|)`` from the first three derivatives (complex-step safe: no abs)."""
    sp = np.sqrt(np.sum(d1 * d1, axis=1))
    c = cross(d1, d2)
    cn = np.sqrt(np.sum(c * c, axis=1))
    cdot = np.sum(c * cross(d1, d3), axis=1)
    d12 = np.sum(d1 * d2, axis=1)
    dk_du = cdot / (cn * sp**3) - 3.0 * cn * d12 / sp**5
    return dk_du / sp, sp


def dk_ds_gradient(d1, d2, d3, sw):
    """The residual ``r = sw sqrt(|x'|) dk/ds`` at each point and its partial derivatives
    with respect to the three derivative vectors (forward mode, exact): ``(r (m,),
    g (m, 3, 3))`` with ``g[:, j, c] = dr / d(d_{j+1})_c`` (``sw``: square roots of the
    quadrature weights). With ``c = d1 x d2``, ``e = d1 x d3``:
    ``dk/du = c.e / (|c| |d1|^3) - 3 |c| (d1.d2) / |d1|^5`` and ``dk/ds = (dk/du) / |d1|``."""
    m = d1.shape[0]
    sp = np.sqrt(np.sum(d1 * d1, axis=1))
    c = cross(d1, d2)
    cn = np.sqrt(np.sum(c * c, axis=1))
    e = cross(d1, d3)
    cdot = np.sum(c * e, axis=1)
    d12 = np.sum(d1 * d2, axis=1)
    # partials (m, 3) of c.e, |c| and d1.d2 by d1, d2, d3: with the rows e_k x v of
    # d(v x w)/dv, (e_k x v) . w = (v x w)_k
    zero = np.zeros((m, 3))
    d1e, d1c = cross(d1, e), cross(d1, c)
    dcdot = (cross(d2, e) + cross(d3, c), -d1e, -d1c)
    dcn = (cross(d2, c) / cn[:, None], -d1c / cn[:, None], zero)
    dd12 = (d2, d1, zero)
    dsp = (d1 / sp[:, None], zero, zero)
    sp3, sp5 = sp**3, sp**5
    dk_du = cdot / (cn * sp3) - 3.0 * cn * d12 / sp5
    a = (cdot / (cn * sp3))[:, None]
    g = np.empty((m, 3, 3))
    for j in range(3):
        ddk = (dcdot[j] / (cn * sp3)[:, None] - a * (dcn[j] / cn[:, None] + 3.0 * dsp[j] / sp[:, None])
               - 3.0 * (dcn[j] * d12[:, None] + cn[:, None] * dd12[j]) / sp5[:, None]
               + (15.0 * cn * d12 / sp**6)[:, None] * dsp[j])
        g[:, j, :] = sw[:, None] * (ddk / np.sqrt(sp)[:, None] - (0.5 * dk_du / sp**1.5)[:, None] * dsp[j])
    return sw * dk_du / np.sqrt(sp), g


def dk_ds_loops(d1, d2, d3):
    """:func:`dk_ds` point by point (what the compiled kernels use: no temporaries)."""
    m = d1.shape[0]
    dk, sps = np.empty(m), np.empty(m)
    for q in range(m):
        x0, x1, x2, y0, y1, y2, z0, z1, z2 = _point(d1, d2, d3, q)
        sp, c0, c1, c2, e0, e1, e2, cn, cdot, d12 = _products(x0, x1, x2, y0, y1, y2, z0, z1, z2)
        dk[q] = (cdot / (cn * sp**3) - 3.0 * cn * d12 / sp**5) / sp
        sps[q] = sp
    return dk, sps


def dk_ds_gradient_loops(d1, d2, d3, sw):
    """:func:`dk_ds_gradient` point by point (the compiled kernels' form: the same
    partials without the dozens of temporary arrays of the vectorised one)."""
    m = d1.shape[0]
    r, g = np.empty(m), np.empty((m, 3, 3))
    dcdot, dcn, dd12, dsp = np.empty((3, 3)), np.zeros((3, 3)), np.zeros((3, 3)), np.zeros((3, 3))
    for q in range(m):
        x0, x1, x2, y0, y1, y2, z0, z1, z2 = _point(d1, d2, d3, q)
        sp, c0, c1, c2, e0, e1, e2, cn, cdot, d12 = _products(x0, x1, x2, y0, y1, y2, z0, z1, z2)
        # d1 x e, d1 x c, d2 x e + d3 x c, d2 x c (as in dk_ds_gradient)
        dcdot[0, 0] = (y1 * e2 - y2 * e1) + (z1 * c2 - z2 * c1)
        dcdot[0, 1] = (y2 * e0 - y0 * e2) + (z2 * c0 - z0 * c2)
        dcdot[0, 2] = (y0 * e1 - y1 * e0) + (z0 * c1 - z1 * c0)
        dcdot[1, 0], dcdot[1, 1], dcdot[1, 2] = -(x1 * e2 - x2 * e1), -(x2 * e0 - x0 * e2), -(x0 * e1 - x1 * e0)
        dcdot[2, 0], dcdot[2, 1], dcdot[2, 2] = -(x1 * c2 - x2 * c1), -(x2 * c0 - x0 * c2), -(x0 * c1 - x1 * c0)
        dcn[0, 0], dcn[0, 1], dcn[0, 2] = (y1 * c2 - y2 * c1) / cn, (y2 * c0 - y0 * c2) / cn, (y0 * c1 - y1 * c0) / cn
        dcn[1, 0], dcn[1, 1], dcn[1, 2] = dcdot[2, 0] / cn, dcdot[2, 1] / cn, dcdot[2, 2] / cn
        dd12[0, 0], dd12[0, 1], dd12[0, 2] = y0, y1, y2
        dd12[1, 0], dd12[1, 1], dd12[1, 2] = x0, x1, x2
        dsp[0, 0], dsp[0, 1], dsp[0, 2] = x0 / sp, x1 / sp, x2 / sp
        sp3, sp5 = sp**3, sp**5
        dk_du = cdot / (cn * sp3) - 3.0 * cn * d12 / sp5
        a = cdot / (cn * sp3)
        b = 15.0 * cn * d12 / sp**6
        f = 0.5 * dk_du / sp**1.5
        rs = np.sqrt(sp)
        for j in range(3):
            for c in range(3):
                ddk = (dcdot[j, c] / (cn * sp3) - a * (dcn[j, c] / cn + 3.0 * dsp[j, c] / sp)
                       - 3.0 * (dcn[j, c] * d12 + cn * dd12[j, c]) / sp5 + b * dsp[j, c])
                g[q, j, c] = sw[q] * (ddk / rs - f * dsp[j, c])
        r[q] = sw[q] * dk_du / rs
    return r, g


def _products(x0, x1, x2, y0, y1, y2, z0, z1, z2):
    """At one point (``x = d1``, ``y = d2``, ``z = d3``): ``|x|``, ``c = x X y``,
    ``e = x X z``, ``|c|``, ``c . e`` and ``x . y``, as :func:`dk_ds` forms them."""
    sp = np.sqrt(x0 * x0 + x1 * x1 + x2 * x2)
    c0, c1, c2 = x1 * y2 - x2 * y1, x2 * y0 - x0 * y2, x0 * y1 - x1 * y0
    e0, e1, e2 = x1 * z2 - x2 * z1, x2 * z0 - x0 * z2, x0 * z1 - x1 * z0
    cn = np.sqrt(c0 * c0 + c1 * c1 + c2 * c2)
    cdot = c0 * e0 + c1 * e1 + c2 * e2
    d12 = x0 * y0 + x1 * y1 + x2 * y2
    return sp, c0, c1, c2, e0, e1, e2, cn, cdot, d12


def _point(d1, d2, d3, q):
    """The three derivative vectors at point ``q`` as nine numbers."""
    return (d1[q, 0], d1[q, 1], d1[q, 2], d2[q, 0], d2[q, 1], d2[q, 2],
            d3[q, 0], d3[q, 1], d3[q, 2])

def _side(d1, d2):
    s2 = np.sum(d1 * d1, axis=1)
    sp = np.sqrt(s2)
    kv = (d2 * s2[:, None] - d1 * np.sum(d1 * d2, axis=1)[:, None]) / (s2**2)[:, None]
    return d1 / sp[:, None], kv


def jump_terms(L1, L2, R1, R2, h):
    """Residuals of a knot where the curve is less than C2 in its parameter: the jumps of
    the unit tangent and of the curvature vector (from the left and right limits of the
    first two derivatives), each weighted as if spread over the length ``h`` (a tangent
    jump ``a`` so spread has ``int (dk/ds)^2 ds ~ a^2 / h^3``, a curvature jump ``b``:
    ``b^2 / h``). (m, 6); complex-step safe."""
    tL, kL = _side(L1, L2)
    tR, kR = _side(R1, R2)
    return np.concatenate(((tR - tL) / h[:, None] ** 1.5, (kR - kL) / np.sqrt(h)[:, None]), axis=1)


def chain(g, R123):
    """``J[q, c n + i] = sum_j g[q, j, c] R[j + 1][q, i]``: one small product per point."""
    return np.matmul(g.transpose(0, 2, 1), R123).reshape(g.shape[0], 3 * R123.shape[2])


def chain_loops(g, R123):
    """:func:`chain` as loops (what the compiled kernels use: numba has no stacked matmul)."""
    m, n = g.shape[0], R123.shape[2]
    J = np.empty((m, 3 * n))
    for q in range(m):
        for c in range(3):
            for i in range(n):
                J[q, c * n + i] = g[q, 0, c] * R123[q, 0, i] + g[q, 1, c] * R123[q, 1, i] + g[q, 2, c] * R123[q, 2, i]
    return J


def derivatives(R1, R2, R3, Rc, lo, P):
    """The first three derivatives at the Gauss points."""
    return R1 @ P, R2 @ P, R3 @ P


def derivatives_loops(R1, R2, R3, Rc, lo, P):
    """:func:`derivatives` from each Gauss point's support (``Rc``, ``lo``: the basis
    of the three derivatives on the poles ``lo[q] ..``): ``O(m kk)`` operations instead
    of ``O(m n)``; with fewer than ``BANDED_POLES`` poles as :func:`derivatives`."""
    n = P.shape[0]
    if n < BANDED_POLES:
        return R1 @ P, R2 @ P, R3 @ P
    m, kk = Rc.shape[0], Rc.shape[2]
    d1, d2, d3 = np.zeros((m, 3)), np.zeros((m, 3)), np.zeros((m, 3))
    for q in range(m):
        for a in range(kk):
            i = lo[q] + a
            b1, b2, b3 = Rc[q, 0, a], Rc[q, 1, a], Rc[q, 2, a]
            for c in range(3):
                x = P[i, c]
                d1[q, c] += b1 * x
                d2[q, c] += b2 * x
                d3[q, c] += b3 * x
    return d1, d2, d3


def residual(d1, d2, d3, w, RL1, RL2, RR1, RR2, h, jumps0, jump_weight, P):
    """The residual of ``F`` at poles ``P`` (with ``d*`` its derivatives at the Gauss
    points): one per quadrature point, then 6 per knot below C2."""
    dk, sp = dk_ds(d1, d2, d3)
    r = np.sqrt(w * sp) * dk
    if h.shape[0] == 0:
        return r
    jumps = jump_terms(RL1 @ P, RL2 @ P, RR1 @ P, RR2 @ P, h) - jumps0
    return np.concatenate((r, jump_weight * jumps.ravel()))


def jacobian(d1, d2, d3, w, R123, RL1, RL2, RR1, RR2, h, jump_weight, P):
    """``(rows, 3 n)``: the exact Jacobian of :func:`residual`."""
    g = dk_ds_gradient(d1, d2, d3, np.sqrt(w))[1]
    J = chain(g, R123)
    if h.shape[0] == 0:
        return J
    return np.concatenate((J, jump_weight * jump_jacobian(RL1, RL2, RR1, RR2, h, P)))


def jump_jacobian(RL1, RL2, RR1, RR2, h, P):
    """``(6 m, 3 n)``: the partials of the jump terms of the ``m`` knots below C2, by
    complex step, all twelve (side, derivative, coordinate) in one row-wise evaluation,
    so each copy's rows see the arithmetic of a call of their own."""
    n = P.shape[0]
    m = h.shape[0]
    sides = (RL1 @ P, RL2 @ P, RR1 @ P, RR2 @ P)
    dd = np.empty((4, 12 * m, 3), np.complex128)
    for s in range(4):
        for k in range(12):
            dd[s, k * m:(k + 1) * m] = sides[s]
    for k in range(12):
        dd[k // 3, k * m:(k + 1) * m, k % 3] += 1j * COMPLEX_STEP
    hh = np.empty(12 * m)
    for k in range(12):
        hh[k * m:(k + 1) * m] = h
    gk = jump_terms(dd[0], dd[1], dd[2], dd[3], hh).imag / COMPLEX_STEP
    return jump_chain(gk, RL1, RL2, RR1, RR2).reshape(6 * m, 3 * n)


def jump_chain(gk, RL1, RL2, RR1, RR2):
    """``(m, 6, 3 n)``: the jump terms' partials ``gk`` by the twelve (side, derivative,
    coordinate) of their ``m`` knots, ``(12 m, 6)``, chained with the basis rows of the
    sides: the sum over them, in that order, of ``gk * R`` in the coordinate's block."""
    m, n = RL1.shape
    mats = (RL1, RL2, RR1, RR2)
    Jk = np.zeros((m, 6, 3 * n))
    for k in range(12):
        c = k % 3
        Jk[:, :, c * n:(c + 1) * n] += gk[k * m:(k + 1) * m][:, :, None] * mats[k // 3][:, None, :]
    return Jk


def jump_chain_loops(gk, RL1, RL2, RR1, RR2):
    """:func:`jump_chain` as loops (what the compiled kernels use: the same products
    summed in the same order, without a temporary array per term)."""
    m, n = RL1.shape
    mats = (RL1, RL2, RR1, RR2)
    Jk = np.zeros((m, 6, 3 * n))
    for k in range(12):
        c = k % 3
        R = mats[k // 3]
        for q in range(m):
            for t in range(6):
                gv = gk[k * m + q, t]
                for i in range(n):
                    Jk[q, t, c * n + i] += gv * R[q, i]
    return Jk


def _length(R1, Rc, lo, w, P):
    """The length ``L`` by the quadrature of ``F`` and its gradient in the poles
    (coordinate-major)."""
    return _dense_length(R1, w, P)


def _dense_length(R1, w, P):
    """:func:`_length` from the dense basis matrix ``R1``."""
    d1 = R1 @ P
    sp = np.sqrt(np.sum(d1 * d1, axis=1))
    g = np.ascontiguousarray((R1.T @ ((w / sp)[:, None] * d1)).T).ravel()
    return w @ sp, g


def _length_loops(R1, Rc, lo, w, P):
    """:func:`_length` from each Gauss point's support (as :func:`derivatives_loops`);
    with fewer than ``BANDED_POLES`` poles as :func:`_length`."""
    n = P.shape[0]
    if n < BANDED_POLES:
        return _dense_length(R1, w, P)
    m, kk = Rc.shape[0], Rc.shape[2]
    L, g = 0.0, np.zeros(3 * n)
    for q in range(m):
        d = np.zeros(3)
        for a in range(kk):
            for c in range(3):
                d[c] += Rc[q, 0, a] * P[lo[q] + a, c]
        sp = np.sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2])
        L += w[q] * sp
        f = w[q] / sp
        for a in range(kk):
            for c in range(3):
                g[c * n + lo[q] + a] += Rc[q, 0, a] * (f * d[c])
    return L, g


def rows_at(A0, targets, target_length, R1, w, Rc, lo, P):
    """``(g, b)`` at state ``P``: the length row (size 0 without a length) and the
    residuals of all rows, the fixed ones first."""
    b = targets - A0 @ np.ascontiguousarray(P.T).ravel()
    if np.isnan(target_length):
        return np.zeros(0), b
    L, g = _length(R1, Rc, lo, w, P)
    return g, np.append(b, target_length - L)


def weigh(Kinv, A):
    """``K^-1 A^T`` per coordinate block: the smoothest corrections of rows ``A``."""
    n = Kinv.shape[0]
    return np.concatenate((Kinv @ A[:, 0:n].T, Kinv @ A[:, n:2 * n].T, Kinv @ A[:, 2 * n:3 * n].T))


def metric(K, X):
    """``K X`` for coordinate-major ``X`` (3 n, ...): ``K`` on each coordinate block."""
    n = K.shape[0]
    return np.concatenate((K @ X[0:n], K @ X[n:2 * n], K @ X[2 * n:3 * n]))


def _lstsq_smooth(Kinv, A, b):
    WA = weigh(Kinv, A)
    S = A @ WA
    return WA @ np.linalg.lstsq(S, b, EPS * max(S.shape[0], S.shape[1]))[0]


def smooth(A0, WA0, G0inv, Kinv, well_posed, g, b):
    """The smoothest correction with residuals ``b`` of the fixed rows ``A0`` and length
    row ``g``: the fixed rows' solve ``G0inv`` reused, bordered by the length row (its
    Schur complement); least squares where either is ill-posed."""
    if G0inv.shape[0] and g.shape[0] == 0:
        return WA0 @ (G0inv @ b)
    if G0inv.shape[0]:
        Kg = weigh(Kinv, g.reshape(1, g.shape[0]))[:, 0]
        c = A0 @ Kg
        Gc = G0inv @ c
        gKg = g @ Kg
        schur = gKg - c @ Gc
        if schur > well_posed * gKg:
            y1 = (b[-1] - Gc @ b[:-1]) / schur
            return WA0 @ (G0inv @ b[:-1] - Gc * y1) + Kg * y1
    if g.shape[0] == 0:
        return _lstsq_smooth(Kinv, A0, b)
    A = np.empty((A0.shape[0] + 1, A0.shape[1]))
    A[:-1] = A0
    A[-1] = g
    return _lstsq_smooth(Kinv, A, b)


def restore(A0, targets, target_length, R1, w, Rc, lo, WA0, G0inv, Kinv, well_posed, P, rounds):
    """Smoothest corrections making the (nonlinear) rows exact again."""
    n = P.shape[0]
    for _ in range(rounds):
        g, b = rows_at(A0, targets, target_length, R1, w, Rc, lo, P)
        if not np.all(np.isfinite(b)) or np.max(np.abs(b)) == 0.0:
            break
        P = P + smooth(A0, WA0, G0inv, Kinv, well_posed, g, b).reshape(3, n).T
    return P


def null_space(Z0, g, well_posed):
    """An orthonormal basis of the null space of the rows: the fixed rows' one ``Z0``,
    less the direction of the length row ``g`` in it (a Householder reflection), and
    whether it is reduced so (not without a length row, or where ``g`` lies outside it)."""
    if g.shape[0] == 0:
        return Z0, False
    v = Z0.T @ g
    nv = np.sqrt(v @ v)
    if not nv > well_posed * np.sqrt(g @ g):
        return Z0, False
    u = _reflector(v, nv)
    return np.ascontiguousarray((Z0 - 2.0 * np.outer(Z0 @ u, u))[:, 1:]), True


def _reflector(v, nv):
    """The unit Householder vector ``u`` that maps ``v`` (norm ``nv``) onto the first axis."""
    u = v.copy()
    u[0] += np.copysign(nv, v[0])
    u /= np.sqrt(u @ u)
    return u


def reduced_metric(KZ0, Z0, g):
    """``Z^T K3 Z`` for the null space ``Z`` that :func:`null_space` reduces by the
    length row ``g`` (a reduced one): the reflection ``Q = I - 2 u u^T`` applied to
    ``KZ0 = Z0^T K3 Z0`` on both sides, its first row and column dropped (``O(p^2)``
    instead of the ``O(N p^2)`` of forming it from ``Z``)."""
    v = Z0.T @ g
    u = _reflector(v, np.sqrt(v @ v))
    Ku = KZ0 @ u
    return reflected(KZ0, u, Ku, u @ Ku)


def reflected(KZ0, u, Ku, uKu):
    """``Q KZ0 Q`` for the reflection ``Q = I - 2 u u^T`` (``Ku = KZ0 u``, ``uKu = u^T KZ0
    u``), its first row and column dropped."""
    QKQ = KZ0 - 2.0 * np.outer(u, Ku) - 2.0 * np.outer(Ku, u) + 4.0 * uKu * np.outer(u, u)
    return np.ascontiguousarray(QKQ[1:, 1:])


def reflected_loops(KZ0, u, Ku, uKu):
    """:func:`reflected` as loops (what the compiled kernels use: each entry by the same
    operations, only the kept ones, without the temporary outer products)."""
    p = u.shape[0]
    c = 4.0 * uKu
    out = np.empty((p - 1, p - 1))
    for i in range(1, p):
        for j in range(1, p):
            out[i - 1, j - 1] = ((KZ0[i, j] - 2.0 * (u[i] * Ku[j])) - 2.0 * (Ku[i] * u[j])
                                 + c * (u[i] * u[j]))
    return out


def normal_equations(d1, d2, d3, w, R123, Rc, lo, u, RL1, RL2, RR1, RR2, h, jump_weight, P,
                     r, d0, Z):
    """The Gauss-Newton matrix and gradient of the step in the rows' null space ``Z``
    from the particular correction ``d0``: ``(ok, (J Z)^T (J Z), (J Z)^T (r + J d0))``
    for the Jacobian ``J`` at ``P`` (``ok``: ``J`` finite). (:func:`normal_equations_loops`,
    compiled, takes ``J^T J`` banded from each Gauss point's support ``Rc``, ``lo``.)"""
    return _dense_normal_equations(d1, d2, d3, w, R123, RL1, RL2, RR1, RR2, h, jump_weight, P,
                                   r, d0, Z)


def _dense_normal_equations(d1, d2, d3, w, R123, RL1, RL2, RR1, RR2, h, jump_weight, P, r, d0, Z):
    """:func:`normal_equations` from the dense Jacobian: ``J Z``, then its products."""
    J = jacobian(d1, d2, d3, w, R123, RL1, RL2, RR1, RR2, h, jump_weight, P)
    JZ = J @ Z
    return np.all(np.isfinite(J)), JZ.T @ JZ, JZ.T @ (r + J @ d0)


def normal_equations_loops(d1, d2, d3, w, R123, Rc, lo, u, RL1, RL2, RR1, RR2, h, jump_weight,
                           P, r, d0, Z):
    """:func:`normal_equations` as ``Z^T (J^T J) Z`` and ``Z^T J^T (r + J d0)``, with
    ``J^T J`` in band form (:func:`gram_loops`): ``O(N u p + N p^2)`` operations instead
    of the ``O(M N p)`` of ``J Z`` (``M`` Gauss points, ``N = 3 n``, ``p`` free
    directions, half band ``u``); with fewer than ``BANDED_POLES`` poles as
    :func:`normal_equations` (there the dense products cost less than the loops)."""
    n = P.shape[0]
    if n < BANDED_POLES:
        return _dense_normal_equations(d1, d2, d3, w, R123, RL1, RL2, RR1, RR2, h, jump_weight,
                                       P, r, d0, Z)
    g = dk_ds_gradient(d1, d2, d3, np.sqrt(w))[1]
    if h.shape[0]:
        Jk = jump_weight * jump_jacobian(RL1, RL2, RR1, RR2, h, P)
    else:
        Jk = np.zeros((0, 3 * n))
    ok = np.all(np.isfinite(g)) and np.all(np.isfinite(Jk))
    B, JTr = gram_loops(g, Rc, lo, Jk, r, d0, u, n)
    Zi = _interleaved(Z)
    H = np.ascontiguousarray(Zi.T) @ _band_times(B, Zi)
    return ok, H, np.ascontiguousarray(Z.T) @ JTr


def gram_loops(g, Rc, lo, Jk, r, d0, u, n):
    """``(J^T J, J^T (r + J d0))`` from the rows' nonzeros: Gauss point ``q``'s row is
    nonzero only on the poles ``lo[q] .. lo[q] + kk - 1`` (``Rc``: the basis there,
    ``(m, 3, kk)``; ``g``: the residual's partials), each jump row of ``Jk`` on its own
    range, so ``J^T J`` is banded in the interleaved order ``3 i + c``: returned as its
    lower band ``B[d, j] = (J^T J)[j + d, j]``, ``d <= u``; ``J^T (r + J d0)``
    coordinate-major."""
    m, kk = Rc.shape[0], Rc.shape[2]
    N = 3 * n
    B = np.zeros((u + 1, N))
    JTr = np.zeros(N)
    row = np.empty(3 * kk)
    for q in range(m):
        for a in range(kk):
            for c in range(3):
                row[3 * a + c] = g[q, 0, c] * Rc[q, 0, a] + g[q, 1, c] * Rc[q, 1, a] + g[q, 2, c] * Rc[q, 2, a]
        base = 3 * lo[q]
        rq = r[q]
        for a in range(kk):
            for c in range(3):
                rq += row[3 * a + c] * d0[c * n + lo[q] + a]
        for x in range(3 * kk):
            JTr[(x % 3) * n + lo[q] + x // 3] += row[x] * rq
            for y in range(x + 1):
                B[x - y, base + y] += row[x] * row[y]
    for q in range(Jk.shape[0]):
        jr = Jk[q]
        first, last = N, -1
        for x in range(N):
            if jr[(x % 3) * n + x // 3] != 0.0:
                first = min(first, x)
                last = max(last, x)
        rq = r[m + q] + jr @ d0
        for x in range(first, last + 1):
            vx = jr[(x % 3) * n + x // 3]
            JTr[(x % 3) * n + x // 3] += vx * rq
            for y in range(first, x + 1):
                B[x - y, y] += vx * jr[(y % 3) * n + y // 3]
    return B, JTr


def _interleaved(X):
    """Rows of coordinate-major ``X`` (3 n, p) in the interleaved order ``3 i + c``."""
    N = X.shape[0]
    n = N // 3
    out = np.empty(X.shape)
    for j in range(N):
        out[j] = X[(j % 3) * n + j // 3]
    return out


def _band_times(B, X):
    """``M X`` for the symmetric ``M`` whose lower band is ``B`` (interleaved rows)."""
    u1, N = B.shape
    p = X.shape[1]
    Y = np.zeros((N, p))
    for j in range(N):
        b0 = B[0, j]
        for x in range(p):
            Y[j, x] += b0 * X[j, x]
        for d in range(1, min(u1, N - j)):
            b = B[d, j]
            if b != 0.0:
                for x in range(p):
                    Y[j + d, x] += b * X[j, x]
                    Y[j, x] += b * X[j + d, x]
    return Y


def state(P, var):
    """The derivatives at the Gauss points and the residual at poles ``P`` (``var`` as
    for :func:`candidate`)."""
    R1, R2, R3, w, RL1, RL2, RR1, RR2, h, jumps0, jump_weight, Rc, lo = var
    d1, d2, d3 = derivatives(R1, R2, R3, Rc, lo, P)
    return d1, d2, d3, residual(d1, d2, d3, w, RL1, RL2, RR1, RR2, h, jumps0, jump_weight, P)


def step(P, d1, d2, d3, r, R123, support, K, Z0, KZ0, rows, var):
    """One constrained Gauss-Newton step's problem at ``P`` (derivatives ``d*`` and
    residual ``r`` there) in the null space ``Z`` of the rows, from the particular
    correction ``d0`` that makes the linearised rows exact (smoothest): ``(ok, d0, Z,
    KZ, H, g, Kd0, scale)`` of ``min |r + J (d0 + Z y)|^2 + lam scale (d0 + Z y)^T K3
    (d0 + Z y)`` (``K3``: ``K`` per coordinate, ``KZ = Z^T K3 Z``, ``H`` and ``g`` by
    :func:`normal_equations`); ``ok`` is false where the Jacobian is not finite.
    ``support``: ``(Rc, lo, u)``, the basis at the Gauss points on its support and the
    half band of ``J^T J``."""
    A0, targets, target_length, Rr1, wr, Rr1c, lor, WA0, G0inv, Kinv, well_posed = rows
    w, RL1, RL2, RR1, RR2, h, jump_weight = var[3], var[4], var[5], var[6], var[7], var[8], var[10]
    Rc, lo, u = support
    gl, b = rows_at(A0, targets, target_length, Rr1, wr, Rr1c, lor, P)
    d0 = smooth(A0, WA0, G0inv, Kinv, well_posed, gl, b)
    Z, reduced = null_space(Z0, gl, well_posed)
    KZ = reduced_metric(KZ0, Z0, gl) if reduced else KZ0
    finite, H, g = normal_equations(d1, d2, d3, w, R123, Rc, lo, u, RL1, RL2, RR1, RR2, h,
                                    jump_weight, P, r, d0, Z)
    ok = np.all(np.isfinite(r)) and finite
    Kd0 = Z.T @ metric(K, d0)
    scale = max(np.trace(H) / max(np.trace(KZ), 1e-300), 1e-300)
    return ok, d0, Z, KZ, H, g, Kd0, scale


def moved(dense_abs0, dense_abs1, P, P0):
    """Upper bounds, at the dense parameters, of how far a state's point and first
    derivative are from the input's: ``sum_i |R_i| |P_i - P0_i|``."""
    dP = P - P0
    s = np.sqrt(np.sum(dP * dP, axis=1))
    return dense_abs0 @ s, dense_abs1 @ s


def surely(dense_abs0, dense_abs1, P, P0, speed0, floor, room):
    """From :func:`moved`'s bounds: the speed surely stays above ``floor`` and the
    points surely moved less than ``room``, at every dense parameter."""
    b0, b1 = moved(dense_abs0, dense_abs1, P, P0)
    return np.all(speed0 - b1 >= floor), np.all(b0 <= room)


def value(r):
    """``|r|^2``, or infinity where the residual is not finite."""
    return r @ r if np.all(np.isfinite(r)) else np.inf


def candidate(P, d0, Z, H, KZ, g, Kd0, lam_scale, rows, var, rounds):
    """The state after the damped step ``lam_scale`` from ``P``, its rows restored:
    ``(poles, derivatives at the Gauss points, residual, F)``. ``rows``: ``(A0,
    targets, target_length, R1, w, Rc, lo, WA0, G0inv, Kinv, well_posed)``; ``var``: ``(R1,
    R2, R3, w, RL1, RL2, RR1, RR2, h, jumps0, jump_weight, Rc, lo)`` (``Rc``, ``lo``: the
    basis at each Gauss point on its support, :func:`derivatives_loops`)."""
    n = P.shape[0]
    y = np.linalg.solve(H + lam_scale * KZ, -g - lam_scale * Kd0)
    Pn = P + (d0 + Z @ y).reshape(3, n).T
    A0, targets, target_length, Rr1, wr, Rr1c, lor, WA0, G0inv, Kinv, well_posed = rows
    Pn = restore(A0, targets, target_length, Rr1, wr, Rr1c, lor, WA0, G0inv, Kinv, well_posed, Pn,
                 rounds)
    d1, d2, d3, r = state(Pn, var)
    return Pn, d1, d2, d3, r, value(r)


#: the functions :func:`wireframe_fair.jit.compiled` compiles, callees first
KERNELS = ("cross", "_point", "_products", "dk_ds", "dk_ds_gradient", "_side", "jump_terms", "chain", "derivatives",
           "jump_chain", "jump_jacobian", "residual", "jacobian", "_dense_length", "_length", "rows_at", "weigh", "metric",
           "_lstsq_smooth", "smooth", "restore", "_reflector", "null_space", "reflected", "reduced_metric", "gram_loops", "_interleaved",
           "_band_times", "_dense_normal_equations", "normal_equations", "moved", "surely", "value", "state", "candidate", "step")
#: compiled in place of the named kernels
LOOPS = {"chain": "chain_loops", "normal_equations": "normal_equations_loops",
         "dk_ds": "dk_ds_loops", "dk_ds_gradient": "dk_ds_gradient_loops",
         "derivatives": "derivatives_loops", "_length": "_length_loops",
         "jump_chain": "jump_chain_loops", "reflected": "reflected_loops"}
