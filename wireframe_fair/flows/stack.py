"""The faired curves of a network as one stacked discretisation, stepped all at once.

Every curve's Gauss points, basis values and sparsity pattern are concatenated into one
:class:`~.assembly.Basis` whose control indices are global (curve after curve), so the
unchanged weak forms (:mod:`.forms`) and flows (:mod:`.laws`) assemble the whole
network's block-diagonal matrices in one call each, and a step is one sparse
factorisation of the network's saddle-point system instead of a loop over curves.

Unknowns are coordinate-major over the network: ``z = [X, Y, Z]`` with ``X`` the x
coordinates of every control point of every curve (:class:`StackLayout`), so the step
matrix of a flow whose operator is the same for x, y and z is ``I_3 (x) L``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from ..errors import ConstraintError
from . import forms
from . import network as net
from .assembly import Basis, QuadData, block_diag, length_gradient_on, linear, quad_from_basis

__all__ = ["BATCHED_FLOWS", "Stack", "StackLayout", "ExactLengths", "stack", "stacked_basis", "curve_sums",
           "step_system", "saddle_matrix", "solve_kkt"]

#: flows whose step is ``(M + tau A) P = M P^m + tau F`` with ``A, F`` pointwise forms
#: (no per-curve integral, plane or multiplier), so their whole-network step is stacked
BATCHED_FLOWS = frozenset({"3.1", "4.4", "4.6", "4.12", "4.18", "mv"})


class StackLayout:
    """Column of control point ``i``, coordinate ``k`` of curve ``c``: ``start[c] + k N + i``
    (the same interface as :class:`.network.Layout`: ``base``, ``stride``, ``ns``)."""

    def __init__(self, ns):
        self.ns = tuple(int(n) for n in ns)
        self.starts = np.concatenate([[0], np.cumsum(self.ns)]).astype(np.int64)
        self.n = int(self.starts[-1])
        self.base = [int(s) for s in self.starts[:-1]]
        self.stride = [self.n] * len(self.ns)
        self.size = 3 * self.n


@dataclass(frozen=True, eq=False)
class Stack:
    """Stacked Gauss data of the curves of one step (in the order given to :func:`stack`).

    ``basis``: the stacked :class:`~.assembly.Basis` (global indices); ``point_curve (Q,)``
    the curve of each Gauss point; ``row_curve (N,)`` the curve of each control point;
    ``length_D (Q12, N)``, ``length_w``, ``length_curve``: the 12-point-per-span rule of
    :func:`.network.length_rule` stacked, for the lengths of every curve at once."""

    layout: StackLayout
    basis: Basis
    point_curve: np.ndarray
    row_curve: np.ndarray
    length_D: sp.csr_matrix
    length_w: np.ndarray
    length_curve: np.ndarray
    sample_B: sp.csr_matrix
    sample_curve: np.ndarray

    def control(self, curves) -> np.ndarray:
        """The curves' control points stacked ``(N, 3)``."""
        return np.vstack([c.control for c in curves])

    def split(self, P: np.ndarray) -> list:
        """``(N, 3)`` stacked control points back to one ``(n_c, 3)`` array per curve."""
        s = self.layout.starts
        return [P[s[c]: s[c + 1]] for c in range(len(self.layout.ns))]

    def quad(self, P: np.ndarray) -> QuadData:
        """Geometry of every curve at its Gauss points, stacked."""
        return quad_from_basis(self.basis, P)

    def lengths(self, P: np.ndarray) -> np.ndarray:
        """Length of every curve by its 12-point rule per span (``(C,)``)."""
        speed = np.linalg.norm(self.length_D @ P, axis=1)
        return np.bincount(self.length_curve, self.length_w * speed, minlength=len(self.layout.ns))

    def length_gradients(self, q: QuadData) -> np.ndarray:
        """``dL/dP_i = int N_i' . t du`` of every curve, stacked ``(N, 3)``."""
        return linear(q, q.t, q.dsN)


def stacked_basis(bases) -> tuple[StackLayout, Basis]:
    """Per-curve :class:`~.assembly.Basis` values of one degree as one, with global
    control indices (curve after curve)."""
    degrees = {b.ders.shape[2] for b in bases}
    if len(degrees) != 1:
        raise ValueError(f"a stack needs one degree, got {sorted(d - 1 for d in degrees)}")
    layout = StackLayout([b.n for b in bases])
    starts = layout.starts
    nnz = np.concatenate([[0], np.cumsum([b.nnz for b in bases])])
    indptr = [np.zeros(1, np.int64)] + [b.indptr[1:].astype(np.int64) + nnz[c] for c, b in enumerate(bases)]
    return layout, Basis(
        knots=None, n=layout.n,
        u=np.concatenate([b.u for b in bases]), w=np.concatenate([b.w for b in bases]),
        ders=np.concatenate([b.ders for b in bases]),
        index=np.concatenate([b.index + starts[c] for c, b in enumerate(bases)]),
        slot=np.concatenate([b.slot + nnz[c] for c, b in enumerate(bases)]),
        indices=np.concatenate([b.indices.astype(np.int64) + starts[c] for c, b in enumerate(bases)]),
        indptr=np.concatenate(indptr), nnz=int(nnz[-1]))


class ExactLengths:
    """The exact lengths (:func:`.network.precise_length`) and length gradients
    (:func:`.network.length_gradient`) of many curves at once, for the final
    projection's length rows: their per-curve rules stacked, with the same sums per
    curve, so each value is the per-curve one to the last bit. Curves whose two first
    rules disagree take the per-curve refinement."""

    def __init__(self, curves, bases):
        """``curves``: B-splines with fixed knots; ``bases``: their Gauss bases."""
        self.n = len(curves)
        self.rules = []
        for pieces in (1, 2):
            rules = [net.length_rule(c, 12, pieces) for c in curves]
            cuts = np.concatenate([[0], np.cumsum([w.size for _, w in rules])])
            self.rules.append((block_diag([D for D, _ in rules]),
                               np.concatenate([w for _, w in rules]), cuts))
        self.groups = []  # one stacked basis per degree
        for k in sorted({c.degree for c in curves}):
            idx = [j for j, c in enumerate(curves) if c.degree == k]
            self.groups.append((idx, *stacked_basis([bases[j] for j in idx])))

    def __call__(self, curves) -> tuple[list, np.ndarray]:
        """``(gradients (n_c, 3) per curve, lengths (C,))`` of ``curves`` (the same
        knots, new poles)."""
        P = np.vstack([c.control for c in curves])
        L = []
        for D, w, cuts in self.rules:
            s = w * np.linalg.norm(D @ P, axis=1)  # each curve's sum on its own: np.sum's order
            L.append(curve_sums(s, cuts))
        lengths = L[1].copy()
        for j in np.nonzero(~(np.abs(L[1] - L[0]) <= 1e-13 * np.abs(L[1])))[0]:
            lengths[j] = net.precise_length(curves[j])
        grads = [None] * self.n
        for idx, layout, basis in self.groups:
            g = length_gradient_on(basis, np.vstack([curves[j].control for j in idx]))
            for k, j in enumerate(idx):
                grads[j] = g[layout.starts[k]: layout.starts[k + 1]]
        return grads, lengths


def curve_sums(s: np.ndarray, cuts: np.ndarray) -> np.ndarray:
    """``np.sum(s[cuts[c]:cuts[c + 1]])`` of every curve ``c``, each to the last bit: the
    curves with as many terms summed as rows of one array (numpy sums each row as it
    sums one curve's terms alone)."""
    cuts = np.asarray(cuts, np.int64)
    sizes = np.diff(cuts)
    out = np.zeros(sizes.size)
    order = np.argsort(sizes, kind="stable")
    for group in np.split(order, np.flatnonzero(np.diff(sizes[order])) + 1):
        if group.size and sizes[group[0]]:
            out[group] = s[cuts[group][:, None] + np.arange(sizes[group[0]])].sum(axis=1)
    return out


def stack(bases, length_rules, samples) -> Stack:
    """Stack per-curve :class:`~.assembly.Basis` values (one degree), length rules
    ``(D, w)`` and sample matrices (``B @ P``: points where the tube is measured) into
    one :class:`Stack`."""
    layout, basis = stacked_basis(bases)
    point_curve = np.repeat(np.arange(len(bases)), [b.u.size for b in bases])
    row_curve = np.repeat(np.arange(len(bases)), layout.ns)
    D = block_diag([d for d, _ in length_rules])
    w = np.concatenate([w for _, w in length_rules])
    lc = np.repeat(np.arange(len(bases)), [w_.size for _, w_ in length_rules])
    B = block_diag(samples)
    sc = np.repeat(np.arange(len(bases)), [b.shape[0] for b in samples])
    return Stack(layout, basis, point_curve, row_curve, D, w, lc, B, sc)


def step_system(flow, st: Stack, q: QuadData, P: np.ndarray, tau_rows: np.ndarray,
                fidelity=0.0, anchor: np.ndarray | None = None):
    """Scalar step matrix ``L (N, N)`` and right-hand side ``(N, 3)`` of ``flow`` on the
    stack: each curve's ``(M + tau_c A) P = M P^m + tau_c F`` (``tau_rows``: its step on
    every one of its control points), plus ``fidelity (x - x_anchor)`` (a number, or one
    per control point) as a pull towards ``anchor`` (the steady mode's continuation)."""
    M = forms.mass(q)
    one = flow.system(q, P, 1.0, {})
    MP = M @ P
    A = (one.lhs - M).tocsr()
    F = one.rhs - MP
    D = sp.diags(tau_rows)
    L = M + D @ A
    rhs = MP + tau_rows[:, None] * F
    if np.any(fidelity):
        w = np.broadcast_to(np.asarray(fidelity, float), tau_rows.shape)
        L = L + sp.diags(w) @ M
        rhs = rhs + w[:, None] * (M @ anchor)
    return L.tocsr(), rhs


#: the saddle-point matrix is structurally symmetric: a minimum-degree ordering of
#: ``K + K^T`` keeps its factors much sparser than the default column ordering, and
#: threshold pivoting (a diagonal pivot down to 1 % of its column's largest entry, as
#: the symmetric indefinite solvers do) keeps that ordering where the diagonal allows
KKT_PIVOTING = dict(permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.01)
#: a solve whose residual exceeds this fraction of the right-hand side is redone with
#: partial pivoting (far above the round-off of a well-posed step)
KKT_RESIDUAL = 1e-6


def accurate(K, z: np.ndarray, r: np.ndarray) -> bool:
    """``K z = r`` to :data:`KKT_RESIDUAL` of ``r``'s largest entry (and finite)."""
    res = float(np.max(np.abs(K @ z - r))) if r.size else 0.0
    return res <= KKT_RESIDUAL * max(float(np.max(np.abs(r))) if r.size else 0.0, 1e-300)


def saddle_matrix(L, C, dl):
    """``(K, rn)``: the equilibrated saddle-point matrix of :func:`solve_kkt` in CSC
    (unknowns scaled by ``dl`` per control point, rows of ``C`` to unit norm ``rn``,
    entries that are zero left out), assembled column by column from ``L``'s and
    ``C``'s own columns, each in row order: the matrix a coordinate list would give
    (scipy's conversion of one costs more than the factorisation's ordering)."""
    n, m = L.shape[0], C.shape[0]
    inv = 1.0 / dl
    Lc = L.tocsc()
    Lc.sort_indices()
    lcol = np.repeat(np.arange(n), np.diff(Lc.indptr))
    lv = inv[Lc.indices] * Lc.data * inv[lcol]
    keep = lv != 0
    lrow, lcol, lv = Lc.indices[keep], lcol[keep], lv[keep]
    Cc = C.tocsc()
    Cc.sort_indices()
    ccol = np.repeat(np.arange(3 * n), np.diff(Cc.indptr))
    cv = Cc.data * (1.0 / np.tile(dl, 3))[ccol]
    keep = cv != 0
    crow, ccol, cv = Cc.indices[keep], ccol[keep], cv[keep]
    Cr = sp.csr_matrix((cv, (crow, ccol)), shape=C.shape)  # its rows: the last columns
    rrow = np.repeat(np.arange(m), np.diff(Cr.indptr))
    rn = np.sqrt(np.asarray(sp.csr_matrix((Cr.data * Cr.data, Cr.indices, Cr.indptr),
                                          shape=C.shape).sum(axis=1)).ravel())
    rn[rn == 0] = 1.0
    cv = (1.0 / rn)[crow] * cv
    Cr.data = (1.0 / rn)[rrow] * Cr.data
    # a column below 3 n: its L column (in coordinate block c), then its C column; a
    # column 3 n + r: row r of C, then the ridge on the diagonal
    lcount, ccount = np.bincount(lcol, minlength=n), np.bincount(ccol, minlength=3 * n)
    lead = np.tile(lcount, 3)
    indptr = np.concatenate([[0], np.cumsum(np.concatenate([lead + ccount, np.diff(Cr.indptr) + 1]))])
    indices, data = np.empty(indptr[-1], np.int64), np.empty(indptr[-1])
    within = np.arange(lrow.size) - np.concatenate([[0], np.cumsum(lcount)])[lcol]
    for c in range(3):
        pos = indptr[c * n + lcol] + within
        indices[pos], data[pos] = lrow + c * n, lv
    pos = indptr[ccol] + lead[ccol] + np.arange(crow.size) - np.concatenate([[0], np.cumsum(ccount)])[ccol]
    indices[pos], data[pos] = 3 * n + crow, cv
    pos = indptr[3 * n + rrow] + np.arange(Cr.indices.size) - Cr.indptr[rrow]
    indices[pos], data[pos] = Cr.indices, Cr.data
    indices[indptr[3 * n + 1:] - 1], data[indptr[3 * n + 1:] - 1] = 3 * n + np.arange(m), -1e-13
    K = sp.csc_matrix((data, indices.astype(np.int32), indptr.astype(np.int32)), shape=(3 * n + m,) * 2)
    return K, rn


def solve_kkt(L, rhs, C, d):
    """Solve ``(I_3 (x) L) z + C^T y = rhs``, ``C z = d`` in one sparse factorisation.

    The system is equilibrated first: unknowns by ``sqrt |diag L|`` (a network's curves
    differ in their own time scales by many orders), then each constraint row to unit
    norm; a ridge ``-1e-13`` on the multipliers keeps consistent but redundant rows (a
    held control point that a fixed-point row also pins) solvable, as the per-curve Schur
    solve does. Returns ``(N, 3)``; raises :class:`ConstraintError` when singular."""
    n = L.shape[0]
    dl = np.sqrt(np.abs(L.diagonal()))
    if not np.all(dl > 0):
        raise ConstraintError("the network's step matrix has a zero diagonal")
    K, rn = saddle_matrix(L, C, dl)
    dz = np.tile(dl, 3)
    r = np.concatenate([rhs.T.ravel() / dz, d / rn])
    try:
        z = spla.splu(K, **KKT_PIVOTING).solve(r)
        if not accurate(K, z, r):  # a pivot the threshold let through: partial pivoting
            z = spla.splu(K).solve(r)
    except RuntimeError as exc:
        raise ConstraintError("the network's step system is singular") from exc
    if not np.all(np.isfinite(z)):
        raise ConstraintError("the network's step system is singular")
    return (z[: 3 * n] / dz).reshape(3, n).T.copy()
