"""Compiled kernels of the retouch's constrained Gauss-Newton iteration (numba, cached).

The retouch minimises ``F(P) = |r(P)|^2`` over the poles of one short curve (a median
of six poles on industrial parts), so each iteration is hundreds of tiny array
operations; here the residual, its exact Jacobian, the constraint rows, the smoothest
correction and the damped step are loops over points and poles instead. The arithmetic
is that of :mod:`.retouch`'s docstring; poles are ``(n, 3)``, corrections
coordinate-major (``c * n + i``), basis matrices dense ``(order, points, poles)``.
"""

from __future__ import annotations

import numpy as np
from numba import njit

__all__ = ["residual", "jacobian", "length", "rows_at", "smooth", "restore", "reduce_step",
           "damped_step"]

_JIT = dict(cache=True, error_model="numpy")


@njit(**_JIT)
def _cross(a0, a1, a2, b0, b1, b2):
    return a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0


@njit(**_JIT)
def _derivatives(R, P, j):
    """``R[j] @ P``: the curve's j-th derivative at the points."""
    return np.dot(R[j], P)


@njit(**_JIT)
def _quadrature_part(D1, D2, D3, sw, out, grad):
    """``r_q = sw_q sqrt(|x'|) dk/ds`` into ``out``; with ``grad`` (m, 3, 3) also its
    partials by the three derivative vectors (``grad[q, j, c] = dr_q / d(d_{j+1})_c``)."""
    for q in range(D1.shape[0]):
        x0, x1, x2 = D1[q, 0], D1[q, 1], D1[q, 2]
        y0, y1, y2 = D2[q, 0], D2[q, 1], D2[q, 2]
        z0, z1, z2 = D3[q, 0], D3[q, 1], D3[q, 2]
        sp = np.sqrt(x0 * x0 + x1 * x1 + x2 * x2)
        c0, c1, c2 = _cross(x0, x1, x2, y0, y1, y2)
        cn = np.sqrt(c0 * c0 + c1 * c1 + c2 * c2)
        e0, e1, e2 = _cross(x0, x1, x2, z0, z1, z2)
        cdot = c0 * e0 + c1 * e1 + c2 * e2
        d12 = x0 * y0 + x1 * y1 + x2 * y2
        sp3, sp5 = sp**3, sp**5
        dk_du = cdot / (cn * sp3) - 3.0 * cn * d12 / sp5
        out[q] = sw[q] * dk_du / np.sqrt(sp)
        if grad.shape[0] == 0:
            continue
        a = cdot / (cn * sp3)
        # partials of c.e and |c| by d1, d2, d3 (e_k x v rows: triple products)
        p0 = _cross(y0, y1, y2, e0, e1, e2)
        p1 = _cross(z0, z1, z2, c0, c1, c2)
        q1 = _cross(x0, x1, x2, e0, e1, e2)
        q2 = _cross(x0, x1, x2, c0, c1, c2)
        s0 = _cross(y0, y1, y2, c0, c1, c2)
        for k in range(3):
            xk, yk = (x0, x1, x2)[k], (y0, y1, y2)[k]
            dcdot = (p0[k] + p1[k], -q1[k], -q2[k])
            dcn = (s0[k] / cn, -q2[k] / cn, 0.0)
            dd12 = (yk, xk, 0.0)
            dsp = (xk / sp, 0.0, 0.0)
            for j in range(3):
                ddk = (dcdot[j] / (cn * sp3) - a * (dcn[j] / cn + 3.0 * dsp[j] / sp)
                       - 3.0 * (dcn[j] * d12 + cn * dd12[j]) / sp5
                       + (15.0 * cn * d12 / sp**6) * dsp[j])
                grad[q, j, k] = sw[q] * (ddk / np.sqrt(sp) - (0.5 * dk_du / sp**1.5) * dsp[j])


@njit(**_JIT)
def _side(d1, d2):
    """Unit tangent and curvature vector of one side of a knot, with their partials:
    ``t, kv (3,)``, ``dt[c] = dt/d(d1)_c``, ``dk1[c] = dkv/d(d1)_c``, ``dk2[c] = dkv/d(d2)_c``."""
    s2 = d1[0] * d1[0] + d1[1] * d1[1] + d1[2] * d1[2]
    sp = np.sqrt(s2)
    q = d1[0] * d2[0] + d1[1] * d2[1] + d1[2] * d2[2]
    t = d1 / sp
    kv = (d2 * s2 - d1 * q) / s2**2
    dt, dk1, dk2 = np.zeros((3, 3)), np.zeros((3, 3)), np.zeros((3, 3))
    for c in range(3):
        ec = np.zeros(3)
        ec[c] = 1.0
        dt[c] = (ec - t * t[c]) / sp
        dk1[c] = (2.0 * d1[c] * d2 - ec * q - d1 * d2[c]) / s2**2 - 4.0 * d1[c] * kv / s2
        dk2[c] = (ec * s2 - d1 * d1[c]) / s2**2
    return t, kv, dt, dk1, dk2


@njit(**_JIT)
def _jumps(RL, RR, h, P, jumps0, out, J):
    """The change of the jumps of unit tangent and curvature vector at the knots below
    C2 (``(tR - tL) / h^1.5``, ``(kR - kL) / sqrt(h)``, less the input's), into ``out``
    (6 per knot); with ``J`` (6 m, 3 n) also their exact partials by the poles."""
    n = P.shape[0]
    L1, L2 = np.dot(RL[0], P), np.dot(RL[1], P)
    R1, R2 = np.dot(RR[0], P), np.dot(RR[1], P)
    for i in range(h.shape[0]):
        tL, kL, dtL, dk1L, dk2L = _side(L1[i], L2[i])
        tR, kR, dtR, dk1R, dk2R = _side(R1[i], R2[i])
        ht, hk = h[i] ** 1.5, np.sqrt(h[i])
        for a in range(3):
            out[6 * i + a] = (tR[a] - tL[a]) / ht - jumps0[i, a]
            out[6 * i + 3 + a] = (kR[a] - kL[a]) / hk - jumps0[i, 3 + a]
        if J.shape[0] == 0:
            continue
        for c in range(3):
            for p in range(n):
                l1, l2, r1, r2 = RL[0, i, p], RL[1, i, p], RR[0, i, p], RR[1, i, p]
                for a in range(3):
                    J[6 * i + a, c * n + p] += (dtR[c, a] * r1 - dtL[c, a] * l1) / ht
                    J[6 * i + 3 + a, c * n + p] += (dk1R[c, a] * r1 + dk2R[c, a] * r2
                                                    - dk1L[c, a] * l1 - dk2L[c, a] * l2) / hk


@njit(**_JIT)
def residual(R, sw, RL, RR, h, jumps0, P):
    """The residual of ``F`` at the poles ``P``: quadrature points, then 6 per knot."""
    m = R.shape[1]
    out = np.empty(m + 6 * h.shape[0])
    _quadrature_part(_derivatives(R, P, 1), _derivatives(R, P, 2), _derivatives(R, P, 3),
                     sw, out[:m], np.zeros((0, 3, 3)))
    if h.shape[0]:
        _jumps(RL, RR, h, P, jumps0, out[m:], np.zeros((0, 0)))
    return out


@njit(**_JIT)
def jacobian(R, sw, RL, RR, h, jumps0, P):
    """``(r, J)``: the residual and its exact Jacobian ``(rows, 3 n)``."""
    m, n = R.shape[1], P.shape[0]
    r = np.empty(m + 6 * h.shape[0])
    J = np.zeros((r.shape[0], 3 * n))
    g = np.empty((m, 3, 3))
    _quadrature_part(_derivatives(R, P, 1), _derivatives(R, P, 2), _derivatives(R, P, 3),
                     sw, r[:m], g)
    for q in range(m):
        for c in range(3):
            for p in range(n):
                J[q, c * n + p] = g[q, 0, c] * R[1, q, p] + g[q, 1, c] * R[2, q, p] + g[q, 2, c] * R[3, q, p]
    if h.shape[0]:
        _jumps(RL, RR, h, P, jumps0, r[m:], J[m:])
    return r, J


@njit(**_JIT)
def length(R1, w, P):
    """``(L, dL/dP)`` (coordinate-major) by the quadrature ``w`` with ``R1`` the first
    derivative's basis."""
    n = P.shape[0]
    d1 = np.dot(R1, P)
    g = np.zeros(3 * n)
    L = 0.0
    for q in range(d1.shape[0]):
        sp = np.sqrt(d1[q, 0] ** 2 + d1[q, 1] ** 2 + d1[q, 2] ** 2)
        L += w[q] * sp
        for c in range(3):
            f = w[q] * d1[q, c] / sp
            for p in range(n):
                g[c * n + p] += R1[q, p] * f
    return L, g


@njit(**_JIT)
def rows_at(A0, targets, target_length, R1, w, P):
    """The constraint rows ``A d = b`` at ``P``: the linear ones, and the length row
    linearised there when ``target_length`` is not NaN."""
    n = P.shape[0]
    z = np.empty(3 * n)
    for c in range(3):
        z[c * n:(c + 1) * n] = P[:, c]
    b0 = targets - np.dot(A0, z)
    if np.isnan(target_length):
        return A0.copy(), b0
    L, g = length(R1, w, P)
    A = np.empty((A0.shape[0] + 1, 3 * n))
    A[:-1] = A0
    A[-1] = g
    b = np.empty(b0.shape[0] + 1)
    b[:-1] = b0
    b[-1] = target_length - L
    return A, b


@njit(**_JIT)
def smooth(Kinv, A, b):
    """The smoothest correction ``d`` (coordinate-major) with ``A d = b``: ``d = W A^T y``
    with ``W`` the inverse of the smooth metric per coordinate, ``y`` by least squares."""
    n = Kinv.shape[0]
    WA = np.empty((3 * n, A.shape[0]))
    for c in range(3):
        WA[c * n:(c + 1) * n] = np.dot(Kinv, np.ascontiguousarray(A[:, c * n:(c + 1) * n].T))
    S = np.dot(A, WA)
    rcond = np.finfo(np.float64).eps * max(S.shape[0], S.shape[1])
    y = np.linalg.lstsq(S, b, rcond)[0]
    return np.dot(WA, y)


@njit(**_JIT)
def _add(P, d):
    n = P.shape[0]
    out = P.copy()
    for c in range(3):
        out[:, c] += d[c * n:(c + 1) * n]
    return out


@njit(**_JIT)
def restore(A0, targets, target_length, R1, w, Kinv, P, rounds):
    """Smoothest corrections making the (nonlinear) rows exact again."""
    for _ in range(rounds):
        A, b = rows_at(A0, targets, target_length, R1, w, P)
        if not np.all(np.isfinite(b)) or np.max(np.abs(b)) == 0.0:
            break
        P = _add(P, smooth(Kinv, A, b))
    return P


@njit(**_JIT)
def reduce_step(r, J, d0, Z, K):
    """The step's problem in the null space ``Z`` of the rows, from the particular
    correction ``d0``: ``(H, g, KZ, Kd0, scale)`` of ``min |r + J (d0 + Z y)|^2 + lam
    scale (d0 + Z y)^T K3 (d0 + Z y)`` (``K3``: the smooth metric ``K`` per coordinate)."""
    n = K.shape[0]
    JZ = np.dot(J, Z)
    H = np.dot(JZ.T, JZ)
    g = np.dot(JZ.T, r + np.dot(J, d0))
    KfZ = np.empty_like(Z)
    Kd = np.empty_like(d0)
    for c in range(3):
        KfZ[c * n:(c + 1) * n] = np.dot(K, np.ascontiguousarray(Z[c * n:(c + 1) * n]))
        Kd[c * n:(c + 1) * n] = np.dot(K, np.ascontiguousarray(d0[c * n:(c + 1) * n]))
    KZ = np.dot(Z.T, KfZ)
    Kd0 = np.dot(Z.T, Kd)
    scale = max(np.trace(H) / max(np.trace(KZ), 1e-300), 1e-300)
    return H, g, KZ, Kd0, scale


@njit(**_JIT)
def damped_step(P, d0, Z, H, g, KZ, Kd0, lam):
    """The poles after the damped step ``lam`` (already scaled): ``P + d0 + Z y``."""
    y = np.linalg.solve(H + lam * KZ, -g - lam * Kd0)
    return _add(P, d0 + np.dot(Z, y))
