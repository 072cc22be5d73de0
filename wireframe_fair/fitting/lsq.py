"""Least squares of samples in one B-spline space, on banded normal equations.

A B-spline of degree ``k`` has ``k + 1`` basis functions alive at a parameter, so the
normal matrix ``B^T W B`` is a band of half-width ``k``: it is assembled straight into
LAPACK's banded storage and factored by a banded Cholesky, ``O(n k^2)``, with no sparse
matrix objects. The same coefficients for the three coordinates share one factor.

Two ways of holding the ends are solved here: end poles held (:func:`held_ends`), and
end poles held with the second and second-to-last poles on given tangent lines
(:func:`end_legs`, the fit's rule); the lines couple the coordinates through their two
leg lengths, which a 2 x 2 Schur complement settles.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np
from scipy.linalg.lapack import dpbtrf, dpbtrs

from ..curves.bspline import BSplineCurve

__all__ = ["Normal", "normal_equations", "held_ends", "end_legs"]


@dataclass(frozen=True, eq=False)
class Normal:
    """``H = B^T W B`` in lower banded storage (``band[i - j, j] = H[i, j]``, shape
    ``(k + 1, n)``) and ``R = B^T W X`` ``(n, 3)``."""

    band: np.ndarray
    R: np.ndarray

    @property
    def n(self) -> int:
        return self.band.shape[1]

    def dense_rows(self, rows, cols) -> np.ndarray:
        """``H[rows][:, cols]`` (small index sets)."""
        rows, cols = np.asarray(rows), np.asarray(cols)
        i, j = np.maximum(rows[:, None], cols[None, :]), np.minimum(rows[:, None], cols[None, :])
        off = i - j
        inside = off < self.band.shape[0]
        out = np.zeros(off.shape)
        out[inside] = self.band[off[inside], j[inside]]
        return out

    def times(self, P: np.ndarray) -> np.ndarray:
        """``H @ P`` for ``P`` of shape ``(n, c)``."""
        b, n = self.band, self.n
        out = b[0][:, None] * P
        for d in range(1, b.shape[0]):
            out[d:] += b[d, :n - d, None] * P[:n - d]
            out[:n - d] += b[d, :n - d, None] * P[d:]
        return out


def normal_equations(curve: BSplineCurve, u: np.ndarray, X: np.ndarray, weights=None,
                     basis=None) -> Normal:
    """The normal equations of ``sum_q w_q |curve(u_q) - X_q|^2`` in the poles of
    ``curve`` (its knots and degree; open curves); ``basis``: ``(ders, index)`` of
    ``curve.local_basis(u, 0)``, when already computed."""
    ders, index = curve.local_basis(u, 0)[1:] if basis is None else basis
    N = ders[:, 0, :]                              # (m, k + 1)
    if weights is not None:
        WN = N * np.asarray(weights, float)[:, None]
    else:
        WN = N
    n, k1 = curve.n_control, N.shape[1]
    a, b, off = _pairs(k1)                         # pairs a >= b: offset a - b, column index[:, b]
    flat = (off * n + index[:, b]).ravel()
    band = np.bincount(flat, (WN[:, a] * N[:, b]).ravel(), minlength=k1 * n).reshape(k1, n)
    R = np.zeros((n, 3))
    at = index.ravel()
    for c in range(3):
        R[:, c] = np.bincount(at, (WN * X[:, c, None]).ravel(), minlength=n)
    return Normal(band, R)


@functools.lru_cache(maxsize=None)
def _pairs(k1: int):
    """``np.tril_indices(k1)`` and the offsets ``a - b`` as a row (read-only, made once
    per order: every normal equation of that degree asks again)."""
    a, b = np.tril_indices(k1)
    off = (a - b)[None, :]
    for x in (a, b, off):
        x.setflags(write=False)
    return a, b, off


def _factor(ne: Normal, lo: int, hi: int):
    """Banded Cholesky of ``H[lo:hi, lo:hi]``; ``None`` when not positive definite.
    LAPACK's ``pbtrf`` called as ``scipy.linalg.cholesky_banded`` calls it, without its
    wrappers (which cost more than the factorisation of a fit's few poles)."""
    sub = ne.band[:, lo:hi].copy()
    for d in range(1, sub.shape[0]):   # entries whose row falls outside the block
        sub[d, sub.shape[1] - d:] = 0.0
    cf, info = dpbtrf(sub, lower=1)
    return cf if info == 0 else None


def _solve(cf, rhs):
    """``scipy.linalg.cho_solve_banded((cf, True), rhs)``: LAPACK's ``pbtrs`` directly."""
    x, info = dpbtrs(cf, rhs, lower=1)
    if info != 0:
        raise ValueError(f"illegal value in {-info}th argument of internal pbtrs")
    return x


def held_ends(ne: Normal, first: np.ndarray, last: np.ndarray) -> np.ndarray | None:
    """Poles ``(n, 3)`` minimising the sum with the end poles held at ``first`` and
    ``last``; ``None`` when the interior is singular."""
    n = ne.n
    P = np.empty((n, 3))
    P[0], P[-1] = first, last
    if n == 2:
        return P
    cf = _factor(ne, 1, n - 1)
    if cf is None:
        return None
    E = np.zeros((n, 3))
    E[0], E[-1] = first, last
    rhs = ne.R[1:-1] - ne.times(E)[1:-1]
    P[1:-1] = _solve(cf, rhs)
    return P if np.all(np.isfinite(P)) else None


def end_legs(ne: Normal, ends: np.ndarray, tangents: np.ndarray):
    """Poles minimising the sum with ``P_0, P_{n-1}`` at ``ends`` and the legs on the
    tangent lines, ``P_1 = e_0 + alpha t_0`` and ``P_{n-2} = e_1 - beta t_1``:
    ``(P (n, 3), alpha, beta)``, or ``None`` when singular. ``n >= 4``."""
    n = ne.n
    G = np.zeros((n, 3))                            # the held part: ends and leg roots
    G[:2], G[n - 2:] = ends[0], ends[1]
    t0, t1 = tangents
    I = np.arange(2, n - 2)
    r = ne.R - ne.times(G)                          # residual rhs with alpha = beta = 0
    cols = np.array([1, n - 2])
    if I.size:
        cf = _factor(ne, 2, n - 2)
        if cf is None:
            return None
        HI = ne.dense_rows(I, cols)                 # (ni, 2): the legs' couplings
        sol = _solve(cf, np.hstack([r[I], HI]))
        z, w = sol[:, :3], sol[:, 3:]
        HL = np.ascontiguousarray(HI.T)             # (2, ni): H is symmetric
        c = r[cols] - HL @ z                        # the legs' rows at alpha = beta = 0
        S = ne.dense_rows(cols, cols) - HL @ w      # (2, 2) Schur complement
    else:
        c, S = r[cols], ne.dense_rows(cols, cols)
    # rows: t0 . (row 1) and t1 . (row n-2); unknowns alpha (on t0), -beta (on t1)
    M = np.array([[S[0, 0] * (t0 @ t0), -S[0, 1] * (t0 @ t1)],
                  [S[1, 0] * (t1 @ t0), -S[1, 1] * (t1 @ t1)]])
    try:
        alpha, beta = np.linalg.solve(M, np.array([t0 @ c[0], t1 @ c[1]]))
    except np.linalg.LinAlgError:
        return None
    P = G.copy()
    P[1] += alpha * t0
    P[n - 2] -= beta * t1
    if I.size:
        P[I] = z - np.outer(w[:, 0], alpha * t0) + np.outer(w[:, 1], beta * t1)
    if not (np.all(np.isfinite(P)) and np.isfinite(alpha) and np.isfinite(beta)):
        return None
    return P, float(alpha), float(beta)
