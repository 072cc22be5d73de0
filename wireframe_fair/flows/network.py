"""One coupled linear system for a whole curve network (the faired curves of a wireframe).

Unknowns are the control points of every faired curve, stacked curve after curve, each
in blocked order ``[P[:, 0], P[:, 1], P[:, 2]]`` followed by the flow's extra unknowns
(mixed forms, averaged-flow multipliers). Constraints are linear rows on that vector
(scikit-fem style: linear algebra on degrees of freedom, kept out of the weak forms):

* ``hold``: a control point held (join positions: clamped end control points);
* ``interpolate``: ``x_c(u_j) = p_j`` (interior fixed points);
* ``tangent_line``: an end's tangent ``P_nb - P_end`` parallel to a fixed direction ``d``
  (two rows on the plane normal to ``d``): G1 to a fixed curve, or a held tangent;
* ``g1_coupled``: two ends whose unit tangents have opposite components normal to the
  lagged common direction ``d``: a G1 join that may turn (linearised about ``d``);
* ``curvature_coupled`` / ``curvature_line``: two ends' curvature vectors equal, or one
  end's equal to a given vector, in the plane normal to the joint tangent (G2,
  linearised about the lagged state: :func:`end_curvature` gives the Jacobian);
* ``length``: the linearised length of a curve equal to its target (Gauss-Newton).

Every step solves ``[[S, C^T], [C, 0]]`` (Lagrange multipliers), so linear constraints
hold to round-off in every state.
"""

from __future__ import annotations

import math

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from ..curves.bspline import BSplineCurve, span_quadrature
from ..errors import ConstraintError
from .assembly import block_diag, quad_data

__all__ = ["Layout", "Rows", "perp_basis", "solve_network", "length_gradient", "length_rule",
           "singular_message", "end_curvature"]


def perp_basis(d):
    """Two unit vectors (tuples) orthogonal to ``d`` and to each other (scalar code: it
    runs for every join row of every step)."""
    x, y, z = float(d[0]), float(d[1]), float(d[2])
    n = math.sqrt(x * x + y * y + z * z)
    x, y, z = x / n, y / n, z / n
    if abs(x) < 0.9:  # a = (1, 0, 0)
        e = (1.0 - x * x, -x * y, -x * z)
    else:  # a = (0, 1, 0)
        e = (-y * x, 1.0 - y * y, -y * z)
    m = math.sqrt(e[0] * e[0] + e[1] * e[1] + e[2] * e[2])
    e = (e[0] / m, e[1] / m, e[2] / m)
    return e, (y * e[2] - z * e[1], z * e[0] - x * e[2], x * e[1] - y * e[0])


def perp_bases(d: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """:func:`perp_basis` of every row of ``d (m, 3)`` (the same operations, so the same
    numbers): two ``(m, 3)`` arrays."""
    x, y, z = d[:, 0], d[:, 1], d[:, 2]
    n = np.sqrt(x * x + y * y + z * z)
    x, y, z = x / n, y / n, z / n
    a = np.abs(x) < 0.9
    e = np.where(a[:, None], np.stack([1.0 - x * x, -x * y, -x * z], axis=1),
                 np.stack([-y * x, 1.0 - y * y, -y * z], axis=1))
    m = np.sqrt(e[:, 0] * e[:, 0] + e[:, 1] * e[:, 1] + e[:, 2] * e[:, 2])
    e = e / m[:, None]
    f = np.stack([y * e[:, 2] - z * e[:, 1], z * e[:, 0] - x * e[:, 2], x * e[:, 1] - y * e[:, 0]], axis=1)
    return e, f


def end_curvature(curve: BSplineCurve, end: int):
    """``(kvec, J, idx)``: the curvature vector at end ``end`` (0 or 1) of ``curve``, its
    Jacobian ``J[:, k, j] = d kvec / d P[idx[j], k]`` and the poles ``idx`` it depends on
    (``kvec = (I - t t^T) x'' / |x'|^2``)."""
    _, ders, index = curve.local_basis(np.array([curve.domain[end]]), 2)
    return _curvature(curve, ders[0, 1], ders[0, 2], index[0])


def knot_curvature(curve: BSplineCurve, u: float, side: int, basis=None):
    """As :func:`end_curvature`, at the interior knot ``u`` from the left (``side`` 0) or
    the right (1): the two limits differ where the knot leaves the curve only C1.
    ``basis``: that side's :func:`knot_basis` (it depends on the knots only)."""
    N1, N2, idx = knot_basis(curve, u)[side] if basis is None else basis
    return _curvature(curve, N1, N2, idx)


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


def _curvature(curve, N1, N2, idx):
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


class Rows:
    """Accumulates constraint rows ``sum_j C[r, j] z_j = d_r`` (with a label each).

    The rows of every join (held positions, tangent lines, coupled G1 pairs) and every
    length are recorded as numbers and assembled in :meth:`matrix` with array
    arithmetic: a network step has thousands of them, and one Python call per matrix
    entry cost more than the step's factorisation. The matrix is the same entry for
    entry; the row order is the order of the calls."""

    def __init__(self, layout, controls=None):
        """``layout``: a :class:`Layout` or a :class:`.stack.StackLayout`; ``controls``: the
        curves' current control points, in layout order (for :meth:`g1_legs`)."""
        self.layout = layout
        self.controls = controls
        self._legs = []  # (first row, curve a, end, neighbour, curve b, end, neighbour, coupled)
        self.count = 0
        self._entries = ([], [], [])  # rows, columns, values of rows added one by one
        self._rhs = []  # (row, value) of those
        self._holds, self._lines, self._pairs, self._blocks = [], [], [], []
        self._labels = []  # (first row, rows, label)

    def _reserve(self, n: int, label: str) -> int:
        r = self.count
        self.count += n
        self._labels.append((r, n, label))
        return r

    @property
    def labels(self) -> list:
        """The label of every row, in row order."""
        out = [""] * self.count
        for r, n, label in self._labels:
            out[r: r + n] = [label] * n
        return out

    def add(self, entries, rhs: float, label: str):
        """``entries``: iterable of ``(curve, control index, coord, value)``."""
        r = self._reserve(1, label)
        base, stride = self.layout.base, self.layout.stride
        rows, cols, vals = self._entries
        for c, i, k, v in entries:
            if v != 0.0:
                rows.append(r)
                cols.append(base[c] + k * stride[c] + int(i))
                vals.append(float(v))
        self._rhs.append((r, float(rhs)))

    def add_block(self, c: int, values: np.ndarray, rhs: float, label: str):
        """One row with ``values (n, 3)`` on all control points of curve ``c``."""
        self._blocks.append((self._reserve(1, label), c, np.asarray(values, float), float(rhs)))

    def hold(self, c: int, i: int, value, label: str):
        """Control point ``i`` of curve ``c`` at ``value`` (three rows)."""
        v = value
        self._holds.append((self._reserve(3, label), c, int(i), float(v[0]), float(v[1]), float(v[2])))

    def tangent_line(self, c: int, end: int, nb: int, d, label: str):
        """The leg ``P_nb - P_end`` of curve ``c`` parallel to ``d`` (two rows)."""
        self._lines.append((self._reserve(2, label), c, int(end), int(nb),
                            float(d[0]), float(d[1]), float(d[2])))

    def g1_coupled(self, a: tuple, b: tuple, d, scale_a: float, scale_b: float, label: str):
        """``a``, ``b``: ``(curve, end index, neighbour index)``; unit tangents
        ``(P_nb - P_end) / scale`` get opposite components normal to ``d`` (two rows)."""
        (ca, ea, na), (cb, eb, nb) = a, b
        self._pairs.append((self._reserve(2, label), ca, int(ea), int(na), cb, int(eb), int(nb),
                            float(d[0]), float(d[1]), float(d[2]), float(scale_a), float(scale_b)))

    def g1_legs(self, a: tuple, b: tuple, coupled: bool, label: str):
        """G1 between end legs ``a`` and ``b`` (``(curve, end index, neighbour index)``) of
        the current ``controls``, about their current common direction ``d = u_a - u_b``
        (``u`` the unit legs): :meth:`g1_coupled` with the legs' lengths as scales
        (``coupled``), or :meth:`tangent_line` of ``a`` along ``d`` (the exact rows)."""
        (ca, ea, na), (cb, eb, nb) = a, b
        self._legs.append((self._reserve(2, label), ca, int(ea), int(na), cb, int(eb), int(nb), coupled))

    def _resolved_legs(self) -> tuple[np.ndarray, np.ndarray]:
        """The :meth:`g1_legs` as rows of tangent lines ``(m, 7)`` and of coupled pairs
        ``(m, 12)`` (the layouts of ``_lines`` and ``_pairs``): the same operations as
        ``outgoing`` and ``np.linalg.norm`` per leg, for all legs at once."""
        if not self._legs:
            return np.zeros((0, 7)), np.zeros((0, 12))
        g = np.array(self._legs, dtype=np.int64)
        P = np.vstack(self.controls)
        start = np.concatenate([[0], np.cumsum(self.layout.ns)])
        units, lengths = [], []
        for c, end, nb in ((g[:, 1], g[:, 2], g[:, 3]), (g[:, 4], g[:, 5], g[:, 6])):
            v = P[start[c] + nb] - P[start[c] + end]
            n = np.sqrt(v[:, 0] * v[:, 0] + v[:, 1] * v[:, 1] + v[:, 2] * v[:, 2])
            units.append(v / n[:, None])
            lengths.append(n[:, None])
        d, coupled = units[0] - units[1], g[:, 7] == 1
        pairs = np.hstack([g[:, :7], d, lengths[0], lengths[1]])[coupled]
        return np.hstack([g[:, :4], d])[~coupled], pairs

    def interpolate(self, curve: BSplineCurve, c: int, u: float, point, label: str):
        _, ders, index = curve.local_basis(np.array([u]), 0)
        for k in range(3):
            self.add([(c, int(i), k, float(v)) for i, v in zip(index[0], ders[0, 0])], point[k], label)

    def curvature_line(self, c: int, curve: BSplineCurve, end: int, target, d, label: str):
        """End ``end`` of curve ``c``: curvature vector ``target`` (its components normal to
        the tangent direction ``d``), linearised about the current poles."""
        kv, J, idx = end_curvature(curve, end)
        for e in perp_basis(np.asarray(d, float)):
            g = np.einsum("r,rkj->kj", np.asarray(e), J)
            self.add([(c, int(i), k, g[k, j]) for j, i in enumerate(idx) for k in range(3)],
                     float(np.dot(e, np.asarray(target, float) - kv)) + float(np.sum(g.T * curve.control[idx])),
                     label)

    def curvature_knot(self, c: int, curve: BSplineCurve, basis, jump, label: str):
        """The curvature vector of curve ``c`` jumps by ``jump`` (right less left) at an
        interior knot (``basis``: its :func:`knot_basis`), in the plane normal to its
        tangent there (linearised)."""
        kl, Jl, il = _curvature(curve, *basis[0])
        kr, Jr, ir = _curvature(curve, *basis[1])
        d = basis[1][0] @ curve.control[ir]
        for e in perp_basis(d):
            gl, gr = np.einsum("r,rkj->kj", np.asarray(e), Jl), np.einsum("r,rkj->kj", np.asarray(e), Jr)
            ent = [(c, int(i), k, gr[k, j]) for j, i in enumerate(ir) for k in range(3)]
            ent += [(c, int(i), k, -gl[k, j]) for j, i in enumerate(il) for k in range(3)]
            rhs = (float(np.dot(e, np.asarray(jump, float))) - float(np.dot(e, kr - kl))
                   + float(np.sum(gr.T * curve.control[ir])) - float(np.sum(gl.T * curve.control[il])))
            self.add(ent, rhs, label)

    def curvature_coupled(self, a: tuple, b: tuple, d, label: str):
        """``a``, ``b``: ``(row curve, curve, end)``; their end curvature vectors equal in
        the plane normal to ``d`` (linearised about both curves' current poles)."""
        (ca, A, ea), (cb, B, eb) = a, b
        ka, Ja, ia = end_curvature(A, ea)
        kb, Jb, ib = end_curvature(B, eb)
        for e in perp_basis(np.asarray(d, float)):
            ga, gb = np.einsum("r,rkj->kj", np.asarray(e), Ja), np.einsum("r,rkj->kj", np.asarray(e), Jb)
            ent = [(ca, int(i), k, ga[k, j]) for j, i in enumerate(ia) for k in range(3)]
            ent += [(cb, int(i), k, -gb[k, j]) for j, i in enumerate(ib) for k in range(3)]
            rhs = (float(np.sum(ga.T * A.control[ia])) - float(np.dot(e, ka))
                   - float(np.sum(gb.T * B.control[ib])) + float(np.dot(e, kb)))
            self.add(ent, rhs, label)

    def length(self, c: int, curve: BSplineCurve, target: float, label: str, basis=None,
               precise: bool = True, gradient=None, current=None):
        """Linearised ``L(P) = target``: ``g . P = g . P^m + (target - L(P^m))``; the length
        by :func:`precise_length` (``precise``, the exact rows of a final projection) or by
        its first rule alone (a flow step: the linearisation is redone every step).
        ``gradient`` and ``current`` (the length) are given when already computed for the
        whole network (:class:`.stack.Stack`)."""
        g = length_gradient(curve, quad_data(curve, basis)) if gradient is None else gradient
        if current is not None:
            L = current
        else:
            L = precise_length(curve) if precise else _rule_length(curve, 12, 1)
        self.add_block(c, g, float(np.sum(g * curve.control)) + (target - L), label)

    def matrix(self) -> tuple[sp.csr_matrix, np.ndarray]:
        base = np.asarray(self.layout.base, np.int64)
        stride = np.asarray(self.layout.stride, np.int64)
        rows, cols, vals = ([np.asarray(x, t)] for x, t in zip(self._entries, (np.int64, np.int64, float)))
        rhs = np.zeros(self.count)
        if self._rhs:
            r, v = zip(*self._rhs)
            rhs[list(r)] = v
        k3 = np.arange(3)
        lines, pairs = self._resolved_legs()
        if self._holds:
            h = np.array(self._holds)
            r, c, i = (h[:, j].astype(np.int64) for j in range(3))
            rows.append((r[:, None] + k3).ravel())
            cols.append((base[c][:, None] + k3 * stride[c][:, None] + i[:, None]).ravel())
            vals.append(np.ones(3 * r.size))
            rhs[rows[-1]] = h[:, 3:].ravel()
        legs = []  # (rows, curve, neighbour, end, weights (m, 3)): + w at P_nb, - w at P_end
        if self._lines or lines.size:
            g = np.vstack([np.array(self._lines).reshape(-1, 7), lines])
            r, c, end, nb = (g[:, j].astype(np.int64) for j in range(4))
            for dr, e in enumerate(perp_bases(g[:, 4:7])):
                legs.append((r + dr, c, nb, end, e))
        if self._pairs or pairs.size:
            g = np.vstack([np.array(self._pairs).reshape(-1, 12), pairs])
            r, ca, ea, na, cb, eb, nb = (g[:, j].astype(np.int64) for j in range(7))
            for dr, e in enumerate(perp_bases(g[:, 7:10])):
                legs.append((r + dr, ca, na, ea, e / g[:, 10:11]))
                legs.append((r + dr, cb, nb, eb, e / g[:, 11:12]))
        for r, c, nb, end, w in legs:
            col0 = base[c][:, None] + k3 * stride[c][:, None]
            for i, sign in ((nb, 1.0), (end, -1.0)):
                rows.append(np.repeat(r, 3))
                cols.append((col0 + i[:, None]).ravel())
                vals.append((sign * w).ravel())
        rows, cols, vals = (np.concatenate(x) for x in (rows, cols, vals))
        keep = vals != 0.0  # a block row keeps its zeros: its sparsity is the curve's
        rows, cols, vals = [rows[keep]], [cols[keep]], [vals[keep]]
        if self._blocks:  # every block row at once: its values coordinate-major
            r, c, values, value = zip(*self._blocks)
            r, c = np.array(r, np.int64), np.array(c, np.int64)
            n = np.array([v.shape[0] for v in values], np.int64)
            block = np.repeat(np.arange(r.size), 3 * n)
            local = np.arange(block.size) - np.repeat(np.cumsum(3 * n) - 3 * n, 3 * n)
            nb = n[block]
            rows.append(r[block])
            cols.append(base[c][block] + stride[c][block] * (local // nb) + local % nb)
            vals.append(np.concatenate([v.T.ravel() for v in values]))
            rhs[r] = value
        C = sp.csr_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
                          shape=(self.count, self.layout.size))
        return C, rhs


_LENGTH_RULES: dict = {}


#: pieces per span of :func:`precise_length`'s rules, tried in turn until two agree
LENGTH_PIECES = (2, 8, 64)


def precise_length(curve: BSplineCurve, n_gauss: int = 12) -> float:
    """Arc length to ~1e-15 relative: ``n_gauss``-point Gauss on every span cut into 1
    and 2 pieces, and when those disagree beyond 1e-13, into 8 and 64 pieces in turn
    (the finest that agrees with the one before wins). One rule per span is not enough
    where the speed varies by orders within a span: a cubic faired from a micro-hooked
    degree-11 edge of trj4_pm2 (end leg 0.003 mm of 42 mm) measured 1e-7 short, so its
    length row "held" a curve 1e-7 too long. Rules are cached per knot vector (a run
    evaluates the same knots thousands of times)."""
    prev = _rule_length(curve, n_gauss, 1)
    for pieces in LENGTH_PIECES:
        L = _rule_length(curve, n_gauss, pieces)
        if abs(L - prev) <= 1e-13 * abs(L):
            return L
        prev = L
    return prev


def length_rule(curve: BSplineCurve, n_gauss: int = 12, pieces: int = 1):
    """``(D, w)``: first-derivative basis matrix and weights of ``n_gauss``-point Gauss on
    every span cut into ``pieces``, so that the length is ``sum w |D P|`` (cached per knot
    vector: a run evaluates the same knots thousands of times)."""
    key = (curve.degree, curve.closed, curve.n_control, n_gauss, pieces, curve.knots.tobytes())
    rule = _LENGTH_RULES.get(key)
    if rule is None:
        if len(_LENGTH_RULES) > 4096:
            _LENGTH_RULES.clear()
        u, w = span_quadrature(curve, n_gauss, pieces)
        rule = _LENGTH_RULES[key] = (curve.basis_matrix(u, 1), w)
    return rule


def _rule_length(curve: BSplineCurve, n_gauss: int, pieces: int) -> float:
    D, w = length_rule(curve, n_gauss, pieces)
    return float(np.sum(w * np.linalg.norm(D @ curve.control, axis=1)))


def length_gradient(curve: BSplineCurve, q=None) -> np.ndarray:
    """``dL/dP_i = int N_i' . t du`` (= ``K P`` with ``K`` the stiffness form):
    ``(n, 3)``, summed directly at the Gauss points of ``q``."""
    q = quad_data(curve) if q is None else q
    g = np.zeros((curve.n_control, 3))
    np.add.at(g, q.index, (q.dsN * q.ds[:, None])[:, :, None] * q.t[:, None, :])
    return g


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
