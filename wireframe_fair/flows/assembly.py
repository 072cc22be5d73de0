"""Galerkin (isogeometric) assembly on a B-spline curve.

The assembler is written once: :func:`quad_data` evaluates the current curve and its
basis at every Gauss point (scikit-fem's ``w``: the state of the current solution), and
:func:`bilinear` / :func:`linear` sum a pointwise integrand over all quadrature points at
once into sparse matrices or load vectors. Weak forms (in :mod:`wireframe_fair.flows.forms`)
are then one-line functions of the basis arrays stored here.

Notation (Xu & Yang 2014, section 2): ``ds = |x'| du``, ``d_s N = N' / |x'|``,
``lap_c N = (N'' |x'|^2 - N' (x'.x'')) / |x'|^4`` (eq. 2.5).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from ..curves.bspline import BSplineCurve, KnotCache

__all__ = ["Basis", "QuadData", "basis_at_gauss", "basis_for", "quad_data", "quad_from_basis", "bilinear", "linear",
           "length_gradient_on", "block_diag"]


@dataclass(frozen=True, eq=False)
class Basis:
    """Basis values at the Gauss points of a knot vector, and the fixed sparsity pattern
    of every matrix assembled on it. Depends only on knots and degree, so one run of a
    flow computes it once."""

    knots: np.ndarray
    n: int
    u: np.ndarray
    w: np.ndarray
    ders: np.ndarray
    index: np.ndarray
    slot: np.ndarray        # COO entry -> position in the CSR data array
    indices: np.ndarray
    indptr: np.ndarray
    nnz: int

    def matches(self, curve) -> bool:
        return self.n == curve.n_control and np.array_equal(self.knots, curve.knots)


def basis_at_gauss(curve: BSplineCurve, n_gauss: int | None = None) -> Basis:
    """Precompute :class:`Basis` for ``curve``'s knots (``degree + 2`` points per span),
    once per knot vector (every cubic fitted with as few poles as allowed has the same
    uniform knots)."""
    return _bases(curve, n_gauss)


def _basis_at_gauss(curve: BSplineCurve, n_gauss: int | None) -> Basis:
    k = curve.degree
    u, w = curve.quadrature(n_gauss or k + 2)
    _, ders, index = curve.local_basis(u, min(3, k))
    if ders.shape[1] < 4:
        ders = np.concatenate([ders, np.zeros((ders.shape[0], 4 - ders.shape[1], ders.shape[2]))], 1)
    n = curve.n_control
    rows = np.repeat(index, k + 1, axis=1).ravel()
    cols = np.tile(index, (1, k + 1)).ravel()
    key = rows * n + cols
    uniq, slot = np.unique(key, return_inverse=True)
    r, c = uniq // n, uniq % n
    indptr = np.concatenate([[0], np.cumsum(np.bincount(r, minlength=n))])
    return Basis(curve.knots, n, u, w, ders, index, slot.ravel(), c.astype(np.int32),
                 indptr.astype(np.int32), uniq.size)


_bases = KnotCache(_basis_at_gauss)


@dataclass(frozen=True, eq=False)
class QuadData:
    """Geometry of the current curve and its basis at all Gauss points ``q``.

    Shapes: ``index (Q, k+1)`` control-point indices of the non-zero basis functions;
    ``N, dsN, lapN (Q, k+1)``: basis values, arc-length derivatives and curve Laplacians;
    ``x, d1, d2, d3, t, kvec (Q, 3)``; ``speed, ds, k (Q,)``; ``n`` control points.
    """

    n: int
    index: np.ndarray
    N: np.ndarray
    dsN: np.ndarray
    lapN: np.ndarray
    x: np.ndarray
    d1: np.ndarray
    d2: np.ndarray
    d3: np.ndarray
    speed: np.ndarray
    ds: np.ndarray
    t: np.ndarray
    kvec: np.ndarray
    k: np.ndarray
    basis: Basis
    basis_control: np.ndarray = None

    @property
    def length(self) -> float:
        return float(self.ds.sum())


def basis_for(curve: BSplineCurve, basis: Basis | None = None) -> Basis:
    """``basis`` where it is ``curve``'s (its knots), else ``curve``'s own :func:`basis_at_gauss`."""
    return basis if basis is not None and basis.matches(curve) else basis_at_gauss(curve)


def quad_data(curve: BSplineCurve, basis: Basis | None = None) -> QuadData:
    """Evaluate ``curve`` and its basis at the Gauss points (``degree + 2`` per knot span).
    Pass the run's :class:`Basis` to skip recomputing the basis."""
    return quad_from_basis(basis_for(curve, basis), curve.control)


def quad_from_basis(basis: Basis, control: np.ndarray) -> QuadData:
    """:class:`QuadData` of the control points ``control (n, 3)`` on ``basis`` (one curve's,
    or a network's stacked one: :mod:`.stack`)."""
    ders, index, w = basis.ders, basis.index, basis.w
    cp = control[index]
    x, d1, d2, d3 = (np.einsum("qj,qjc->qc", ders[:, i], cp) for i in range(4))
    s2 = np.einsum("qc,qc->q", d1, d1)
    speed = np.sqrt(s2)
    dot = np.einsum("qc,qc->q", d1, d2)
    N, dN, d2N = ders[:, 0], ders[:, 1], ders[:, 2]
    dsN = dN / speed[:, None]
    lapN = d2N / s2[:, None] - dN * (dot / s2**2)[:, None]
    kvec = (d2 * s2[:, None] - d1 * dot[:, None]) / (s2**2)[:, None]
    return QuadData(n=basis.n, index=index, N=N, dsN=dsN, lapN=lapN, x=x, d1=d1, d2=d2, d3=d3,
                    speed=speed, ds=w * speed, t=d1 / speed[:, None], kvec=kvec,
                    k=np.linalg.norm(kvec, axis=1), basis=basis,
                    basis_control=control)


def bilinear(q: QuadData, a: np.ndarray, b: np.ndarray, weight=None) -> sp.csr_matrix:
    """``A_ij = int weight * a_i * b_j ds`` for basis arrays ``a, b`` of shape ``(Q, k+1)``."""
    wq = q.ds if weight is None else q.ds * weight
    data = (wq[:, None, None] * a[:, :, None] * b[:, None, :]).ravel()
    bs = q.basis
    summed = np.bincount(bs.slot, data, minlength=bs.nnz)
    return sp.csr_matrix((summed, bs.indices, bs.indptr), shape=(q.n, q.n))


def linear(q: QuadData, f: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``F_i = int f . b_i ds`` for a pointwise field ``f (Q, 3)`` (or ``(Q,)``)."""
    f2 = f[:, None] if f.ndim == 1 else f
    contrib = (q.ds[:, None, None] * b[:, :, None] * f2[:, None, :]).reshape(-1, f2.shape[1])
    idx = q.index.ravel()
    out = np.stack([np.bincount(idx, contrib[:, c], minlength=q.n) for c in range(f2.shape[1])], 1)
    return out[:, 0] if f.ndim == 1 else out


def length_gradient_on(basis: Basis, control: np.ndarray) -> np.ndarray:
    """``dL/dP_i = int N_i' . t du`` on ``basis`` (one curve's or a stack's) at
    ``control``: :func:`linear` ``(q, q.t, q.dsN)`` from the first derivatives alone,
    the same operations as through :func:`quad_from_basis`."""
    ders, index = basis.ders, basis.index
    d1 = np.einsum("qj,qjc->qc", ders[:, 1], control[index])
    speed = np.sqrt(np.einsum("qc,qc->q", d1, d1))
    contrib = ((basis.w * speed)[:, None, None] * (ders[:, 1] / speed[:, None])[:, :, None]
               * (d1 / speed[:, None])[:, None, :]).reshape(-1, 3)
    idx = index.ravel()
    return np.stack([np.bincount(idx, contrib[:, c], minlength=basis.n) for c in range(3)], 1)


def torsion(q: QuadData) -> np.ndarray:
    """Torsion ``(d1 x d2) . d3 / |d1 x d2|^2`` at the quadrature points (0 where k = 0)."""
    cr = np.cross(q.d1, q.d2)
    den = np.einsum("qc,qc->q", cr, cr)
    num = np.einsum("qc,qc->q", cr, q.d3)
    return np.divide(num, den, out=np.zeros_like(num), where=den > 1e-300)


def block_diag(blocks) -> sp.csr_matrix:
    """``scipy.sparse.block_diag(blocks, format="csr")``, the same matrix entry for entry
    (a sparse block keeps its stored entries, a dense one all of them): the blocks' CSR
    arrays joined, then sorted and summed as scipy's conversion from coordinates does.
    scipy converts and checks every block, which costs more than the solve it feeds when
    a network has hundreds of curves."""
    if blocks and not any(sp.issparse(b) for b in blocks):
        return _dense_block_diag([np.asarray(b, float) for b in blocks])
    indptr, cols, vals = [np.zeros(1, np.int64)], [np.zeros(0, np.int64)], [np.zeros(0)]
    r0 = c0 = nnz = 0
    for b in blocks:
        if sp.issparse(b):
            b = b if b.format == "csr" else sp.csr_matrix(b.tocoo())
            m, n = b.shape
            ptr, idx, data = b.indptr[1:], b.indices, b.data
        else:
            b = np.asarray(b, float)
            m, n = b.shape
            ptr, idx, data = n * np.arange(1, m + 1), np.tile(np.arange(n), m), b.ravel()
        indptr.append(np.asarray(ptr, np.int64) + nnz)
        cols.append(np.asarray(idx, np.int64) + c0)
        vals.append(data)
        r0, c0 = r0 + m, c0 + n
        nnz += data.size
    out = sp.csr_matrix((np.concatenate(vals).astype(float, copy=False), np.concatenate(cols),
                         np.concatenate(indptr)), shape=(r0, c0))
    out.sum_duplicates()
    return out


def _dense_block_diag(blocks) -> sp.csr_matrix:
    """:func:`block_diag` of dense blocks: every entry stored, rows in order, the
    columns of each row ascending (already scipy's sorted form)."""
    m = np.array([b.shape[0] for b in blocks], np.int64)
    n = np.array([b.shape[1] for b in blocks], np.int64)
    c0 = np.concatenate([[0], np.cumsum(n)[:-1]])
    row_block = np.repeat(np.arange(len(blocks)), m)
    width = n[row_block]
    indptr = np.concatenate([[0], np.cumsum(width)])
    indices = np.arange(indptr[-1]) - np.repeat(indptr[:-1] - c0[row_block], width)
    data = np.concatenate([b.ravel() for b in blocks])
    return sp.csr_matrix((data, indices, indptr), shape=(int(m.sum()), int(n.sum())))
