"""One coupled linear system for a whole curve network (the faired curves of a wireframe).

Unknowns are the control points of every faired curve, stacked curve after curve, each
in blocked order ``[P[:, 0], P[:, 1], P[:, 2]]`` followed by the flow's extra unknowns
(mixed forms, averaged-flow multipliers). Constraints are linear rows on that vector
(:mod:`wireframe_fair.constraints.linear`); this module has the geometry they are
linearised from (end and knot curvature vectors and their Jacobians, lengths and their
gradients) and the per-curve Schur solve.

Every step solves ``[[S, C^T], [C, 0]]`` (Lagrange multipliers), so linear constraints
hold to round-off in every state.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from ..curves.bspline import BSplineCurve, KnotCache
from ..curves.quadrature import span_quadrature
from ..errors import ConstraintError
from .assembly import basis_at_gauss, block_diag, length_gradient_on, linear

__all__ = ["Layout", "solve_network", "length_gradient", "length_rule", "rule_length", "precise_length",
           "singular_message", "end_curvature", "knot_curvature",
           "knot_basis", "c1_knots", "curvature_jacobian"]


def end_curvature(curve: BSplineCurve, end: int):
    """``(kvec, J, idx)``: the curvature vector at end ``end`` (0 or 1) of ``curve``, its
    Jacobian ``J[:, k, j] = d kvec / d P[idx[j], k]`` and the poles ``idx`` it depends on
    (``kvec = (I - t t^T) x'' / |x'|^2``)."""
    _, ders, index = curve.local_basis(np.array([curve.domain[end]]), 2)
    return curvature_jacobian(curve, ders[0, 1], ders[0, 2], index[0])


def knot_curvature(curve: BSplineCurve, u: float, side: int, basis=None):
    """As :func:`end_curvature`, at the interior knot ``u`` from the left (``side`` 0) or
    the right (1): the two limits differ where the knot leaves the curve only C1.
    ``basis``: that side's :func:`knot_basis` (it depends on the knots only)."""
    N1, N2, idx = knot_basis(curve, u)[side] if basis is None else basis
    return curvature_jacobian(curve, N1, N2, idx)


def knot_basis(curve: BSplineCurve, u: float) -> tuple:
    """``((N1, N2, idx) left, (N1, N2, idx) right)``: the first and second derivatives of
    the basis functions at the knot ``u`` from either side, and their poles."""
    from ..curves.bspline import basis_functions, find_spans

    t, k = curve.knots, curve.degree
    right = find_spans(t, k, curve.n_control, np.array([u]))
    left = np.array([int(np.searchsorted(t, u, side="left")) - 1])
    out = []
    for span in (left, right):
        ders = basis_functions(t, k, np.array([u]), span, 2)
        out.append((ders[0, 1], ders[0, 2], int(span[0]) - k + np.arange(k + 1)))
    return tuple(out)


def c1_knots(curve: BSplineCurve) -> np.ndarray:
    """The interior knots of open ``curve`` of multiplicity ``degree - 1`` (C1: its
    curvature may jump there)."""
    t, k = np.asarray(curve.knots), curve.degree
    if curve.closed or k < 3:
        return np.zeros(0)
    vals, mult = np.unique(t[k + 1:curve.n_control], return_counts=True)
    return vals[mult == k - 1]


def curvature_jacobian(curve, N1, N2, idx):
    """``(kvec, J, idx)`` of :func:`end_curvature` from the basis derivatives ``N1``, ``N2``
    of the poles ``idx`` at one parameter."""
    P = curve.control[idx]
    d1, d2 = N1 @ P, N2 @ P
    a, b = d1 @ d1, d1 @ d2   # numpy scalars: a diverging iterate gives inf, not OverflowError
    I = np.eye(3)
    kv = (d2 - d1 * (b / a)) / a
    dk2 = (I - np.outer(d1, d1) / a) / a
    dk1 = (-(b / a) * I - np.outer(d1, d2) / a + 2 * b * np.outer(d1, d1) / a**2) / a \
        - 2 * np.outer(kv, d1) / a
    J = dk1[:, :, None] * N1[None, None, :] + dk2[:, :, None] * N2[None, None, :]
    return kv, J, idx


class Layout:
    """Where each curve's unknowns sit in the global vector: curve after curve, each
    blocked ``[x, y, z, extras]``; column of control point ``i``, coordinate ``k`` of curve
    ``c`` is ``base[c] + k stride[c] + i``."""

    def __init__(self, ns, extras):
        self.ns, self.extras = tuple(ns), tuple(extras)
        sizes = np.array([3 * n + e for n, e in zip(self.ns, self.extras)], dtype=np.int64)
        self.offsets = np.concatenate([[0], np.cumsum(sizes)])
        self.size = int(self.offsets[-1])
        self.base = [int(o) for o in self.offsets[:-1]]
        self.stride = list(self.ns)

    def index(self, c: int, i, k):
        """Global index of control point ``i`` coordinate ``k`` of curve ``c``."""
        return self.offsets[c] + np.asarray(k) * self.ns[c] + np.asarray(i)


#: pieces per span of :func:`precise_length`'s rules, tried in turn until two agree
LENGTH_PIECES = (2, 8, 64)


def precise_length(curve: BSplineCurve, n_gauss: int = 12) -> float:
    """Arc length to ~1e-15 relative: ``n_gauss``-point Gauss on every span cut into 1
    and 2 pieces, and when those disagree beyond 1e-13, into 8 and 64 pieces in turn
    (the finest that agrees with the one before wins). One rule per span is not enough
    where the speed varies by orders within a span: a length row would then hold a
    curve of the wrong length (docs/fairing.md, ``--length keep``). Rules are cached per
    knot vector (a run evaluates the same knots thousands of times)."""
    prev = rule_length(curve, n_gauss, 1)
    for pieces in LENGTH_PIECES:
        L = rule_length(curve, n_gauss, pieces)
        if abs(L - prev) <= 1e-13 * abs(L):
            return L
        prev = L
    return prev


def length_rule(curve: BSplineCurve, n_gauss: int = 12, pieces: int = 1):
    """``(D, w)``: first-derivative basis matrix and weights of ``n_gauss``-point Gauss on
    every span cut into ``pieces``, so that the length is ``sum w |D P|`` (cached per knot
    vector: a run evaluates the same knots thousands of times)."""
    return _length_rules(curve, n_gauss, pieces)


def _length_rule(curve: BSplineCurve, n_gauss: int, pieces: int):
    u, w = span_quadrature(curve, n_gauss, pieces)
    return curve.basis_matrix(u, 1), w


_length_rules = KnotCache(_length_rule)


def rule_length(curve: BSplineCurve, n_gauss: int, pieces: int) -> float:
    D, w = length_rule(curve, n_gauss, pieces)
    return float(np.sum(w * np.linalg.norm(D @ curve.control, axis=1)))


def length_gradient(curve: BSplineCurve, q=None) -> np.ndarray:
    """``dL/dP_i = int N_i' . t du`` (= ``K P`` with ``K`` the stiffness form):
    ``(n, 3)``, summed directly at the Gauss points of ``q``."""
    return length_gradient_on(basis_at_gauss(curve), curve.control) if q is None else linear(q, q.t, q.dsN)


def block_system(systems, curves, layout: Layout):
    """Global block-diagonal ``S`` and right-hand side from per-curve step systems."""
    blocks, rhs = [], []
    for sysm, curve in zip(systems, curves):
        n = curve.n_control
        lhs = sysm.lhs if not sysm.scalar else sp.block_diag([sysm.lhs] * 3, format="csr")
        r = sysm.rhs.T.ravel() if sysm.scalar else sysm.rhs
        if sysm.multiplier is not None:
            r1, g = sysm.multiplier
            col = -(r1.T.ravel() if r1.ndim == 2 else r1)
            gr = g.T.ravel() if g.ndim == 2 else g
            col = np.concatenate([col, np.zeros(lhs.shape[0] - col.size)])
            gr = np.concatenate([gr, np.zeros(lhs.shape[0] - gr.size)])
            lhs = sp.bmat([[lhs, sp.csr_matrix(col[:, None])], [sp.csr_matrix(gr[None, :]), None]],
                          format="csr")
            r = np.concatenate([r, [gr[: 3 * n] @ curve.control.T.ravel()]])
        blocks.append(lhs)
        rhs.append(r)
    return block_diag(blocks), np.concatenate(rhs)


def extras_of(systems, curves) -> tuple[int, ...]:
    out = []
    for s, c in zip(systems, curves):
        size = 3 * c.n_control if s.scalar else s.lhs.shape[0]
        out.append(size - 3 * c.n_control + (1 if s.multiplier is not None else 0))
    return tuple(out)


class SingularStep(ConstraintError):
    """A curve's own step matrix is numerically singular (``curve``: its label): at a
    large pseudo-time step, spans far shorter than the curve (a fit carrying a
    micro-hook) lose the mass matrix below round-off of the stiffness. The driver retries
    smaller."""

    def __init__(self, message, curve=None):
        super().__init__(message)
        self.curve = curve


def solve_network(S, rhs, C, d, layout: Layout, labels=None, names=None):
    """Solve ``S z = rhs - C^T y``, ``C z = d`` by the Schur complement on the
    constraints: ``S`` is block diagonal (one banded block per curve), so each block is
    factored alone and only the small constraint system ``C S^{-1} C^T`` couples curves.
    Returns the list of ``(n, 3)`` control arrays; raises :class:`SingularStep` naming
    the curve (``names``: labels in layout order) whose block cannot be factored."""
    m = C.shape[0]
    off = layout.offsets
    S = sp.csr_matrix(S)
    C = sp.csc_matrix(C)
    w = np.empty(layout.size)
    parts = []
    schur = sp.lil_matrix((m, m)) if m else None
    for c in range(len(layout.ns)):
        a, b = off[c], off[c + 1]
        try:
            lu = spla.splu(sp.csc_matrix(S[a:b, a:b]))
        except RuntimeError as exc:
            name = names[c] if names else f"curve {c}"
            raise SingularStep(f"the step matrix of {name} is singular (degenerate curve, or "
                               "spans far shorter than the curve)", name) from exc
        w[a:b] = lu.solve(rhs[a:b])
        Cc = C[:, a:b].tocsr()
        rows = np.unique(Cc.nonzero()[0])
        if rows.size:
            Y = lu.solve(Cc[rows].T.toarray())
            parts.append((a, b, rows, Y))
            schur[np.ix_(rows, rows)] = schur[np.ix_(rows, rows)].toarray() + Cc[rows] @ Y
    if m:
        r = C @ w - d
        schur = sp.csc_matrix(schur)
        # a tiny ridge keeps consistent but redundant rows (e.g. a held control point that
        # a fixed-point row also pins) solvable; the rows still hold to ~1e-13 relative
        ridge = 1e-13 * max(float(np.abs(schur.diagonal()).max()), 1e-300)
        try:
            y = spla.splu(schur + ridge * sp.identity(m, format="csc")).solve(r)
        except RuntimeError as exc:
            raise ConstraintError(singular_message(C, labels)) from exc
        for a, b, rows, Y in parts:
            w[a:b] -= Y @ y[rows]
    if not np.all(np.isfinite(w)):
        raise ConstraintError(singular_message(C, labels))
    return [w[off[c]: off[c] + 3 * n].reshape(3, n).T.copy() for c, n in enumerate(layout.ns)]


def singular_message(C, labels) -> str:
    """Why a constraint system is singular, from its rows' labels."""
    if labels:
        counts = {}
        for lab in labels:
            key = lab.split(":")[0]
            counts[key] = counts.get(key, 0) + 1
        what = ", ".join(f"{v} {k}" for k, v in sorted(counts.items()))
        return ("the constraints cannot all be met: the system is singular "
                f"({what} rows); a curve has more fixed points and joins than control points "
                "can satisfy, or two constraints contradict each other")
    return "the constraints cannot all be met (singular system)"
