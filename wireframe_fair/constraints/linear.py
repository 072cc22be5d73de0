"""Linear constraint rows on a network's unknowns (scikit-fem style: linear algebra on
degrees of freedom, kept out of the weak forms), each with a label:

* ``hold``: a control point held (join positions: clamped end control points);
* ``interpolate``: ``x_c(u_j) = p_j`` (interior fixed points);
* ``tangent_line``: an end's tangent ``P_nb - P_end`` parallel to a fixed direction ``d``
  (two rows on the plane normal to ``d``): G1 to a fixed curve, or a held tangent;
* ``g1_coupled`` / ``g1_legs``: two ends whose unit tangents have opposite components
  normal to the lagged common direction ``d``: a G1 join that may turn;
* ``curvature_coupled`` / ``curvature_line`` / ``curvature_knot``: curvature vectors
  equal, or given, in the plane normal to the tangent (G2, linearised about the lagged
  state: :func:`.network.end_curvature` gives the Jacobian);
* ``length`` / ``add_block``: the linearised length of a curve equal to its target.
"""

from __future__ import annotations

import copy
import math

import numpy as np
import scipy.sparse as sp

from ..curves.bspline import BSplineCurve, row_norms
from ..flows import network as net
from ..flows.assembly import quad_data
from ..flows.stack import curve_sums

__all__ = ["Rows", "perp_basis", "perp_bases", "resolved_legs", "leg_entries", "block_entries"]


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


class Rows:
    """Accumulates constraint rows ``sum_j C[r, j] z_j = d_r`` (with a label each).

    The rows of every join (held positions, tangent lines, coupled G1 pairs) and every
    length are recorded as numbers and assembled in :meth:`matrix` with array
    arithmetic: a network step has thousands of them, and one Python call per matrix
    entry cost more than the step's factorisation. The matrix is the same entry for
    entry; the row order is the order of the calls."""

    def __init__(self, layout, controls=None):
        """``layout``: a :class:`.network.Layout` or a :class:`.stack.StackLayout`; ``controls``: the
        curves' current control points, in layout order (for :meth:`g1_legs`)."""
        self.layout = layout
        self.controls = controls
        self._legs = []  # (first row, curve a, end, neighbour, curve b, end, neighbour, coupled)
        self.count = 0
        self._entries = ([], [], [])  # rows, columns, values of rows added one by one
        self._rhs = []  # (row, value) of those
        self._holds, self._lines, self._pairs, self._blocks = [], [], [], []
        self._labels = []  # (first row, rows, label)
        self._length_rows = []  # (index in _blocks, target) of the :meth:`length` rows
        #: no row's values depend on the poles other than through :meth:`moved`'s inputs
        self.movable = True
        self._static = None  # the entries that do not depend on the poles (:meth:`matrix`)

    def _reserve(self, n: int, label: str) -> int:
        r = self.count
        self.count += n
        self._labels.append((r, n, label))
        self._static = None  # (a row added: the fixed entries assembled again)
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

    def interpolate(self, curve: BSplineCurve, c: int, u: float, point, label: str):
        _, ders, index = curve.local_basis(np.array([u]), 0)
        for k in range(3):
            self.add([(c, int(i), k, float(v)) for i, v in zip(index[0], ders[0, 0])], point[k], label)

    def curvature_line(self, c: int, curve: BSplineCurve, end: int, target, d, label: str):
        """End ``end`` of curve ``c``: curvature vector ``target`` (its components normal to
        the tangent direction ``d``), linearised about the current poles."""
        self.movable = False
        kv, J, idx = net.end_curvature(curve, end)
        for e in perp_basis(np.asarray(d, float)):
            g = np.einsum("r,rkj->kj", np.asarray(e), J)
            self.add([(c, int(i), k, g[k, j]) for j, i in enumerate(idx) for k in range(3)],
                     float(np.dot(e, np.asarray(target, float) - kv)) + float(np.sum(g.T * curve.control[idx])),
                     label)

    def curvature_knot(self, c: int, curve: BSplineCurve, basis, jump, label: str):
        """The curvature vector of curve ``c`` jumps by ``jump`` (right less left) at an
        interior knot (``basis``: its :func:`knot_basis`), in the plane normal to its
        tangent there (linearised)."""
        self.movable = False
        kl, Jl, il = net.curvature_jacobian(curve, *basis[0])
        kr, Jr, ir = net.curvature_jacobian(curve, *basis[1])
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
        self.movable = False
        (ca, A, ea), (cb, B, eb) = a, b
        ka, Ja, ia = net.end_curvature(A, ea)
        kb, Jb, ib = net.end_curvature(B, eb)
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
        by :func:`.network.precise_length` (``precise``, the exact rows of a final projection) or by
        its first rule alone (a flow step: the linearisation is redone every step).
        ``gradient`` and ``current`` (the length) are given when already computed for the
        whole network (:class:`.stack.Stack`)."""
        g = net.length_gradient(curve, quad_data(curve, basis)) if gradient is None else gradient
        if current is not None:
            L = current
        else:
            L = net.precise_length(curve) if precise else net.rule_length(curve, 12, 1)
        self._length_rows.append((len(self._blocks), float(target)))
        self.add_block(c, g, float(np.sum(g * curve.control)) + (target - L), label)

    def moved(self, controls, gradients=None, lengths=None) -> "Rows":
        """These rows about new poles ``controls`` (the same curves, knots and rows; only
        where :attr:`movable`): the G1 legs' directions from ``controls`` and each length
        row linearised again with its curve's ``gradients[c]`` and current ``lengths[c]``,
        the values :meth:`length` would compute, without building the rows again."""
        if not self.movable:
            raise ValueError("rows linearised about their poles (curvature) cannot be moved")
        new = copy.copy(self)
        new.controls = controls
        if self._length_rows:
            new._blocks = list(self._blocks)
            ks, targets = zip(*self._length_rows)
            cs = [self._blocks[k][1] for k in ks]
            gs = [np.asarray(gradients[c], float) for c in cs]
            # each curve's sum of g * P as np.sum takes it, all curves at once
            products = (np.vstack(gs) * np.vstack([controls[c] for c in cs])).ravel()
            cuts = np.concatenate([[0], np.cumsum([3 * g.shape[0] for g in gs])])
            rhs = curve_sums(products, cuts) + (np.array(targets) - np.array([float(lengths[c]) for c in cs]))
            for k, c, g, value in zip(ks, cs, gs, rhs):
                new._blocks[k] = (self._blocks[k][0], c, g, float(value))
        return new

    def matrix(self) -> tuple[sp.csr_matrix, np.ndarray]:
        """``(C, d)``: the rows' matrix (CSR) and right-hand side. The entries that do not
        depend on the poles are assembled once for the rows and every :meth:`moved` copy
        of them; no two entries share a place, so the matrix does not depend on their
        order."""
        if self._static is None:
            self._static = self._fixed_entries()
        rows, cols, vals, rhs = self._static
        rows, cols, vals, rhs = [rows], [cols], [vals], rhs.copy()
        for r, c, v in leg_entries(self.layout, *resolved_legs(self._legs, self.controls, self.layout)):
            keep = v != 0.0
            rows.append(r[keep])
            cols.append(c[keep])
            vals.append(v[keep])
        if self._blocks:  # every block row at once (its zeros kept: its sparsity is the curve's)
            r, c, v = block_entries(self.layout, self._blocks)
            rows.append(r)
            cols.append(c)
            vals.append(v)
            r, _, _, value = zip(*self._blocks)
            rhs[list(r)] = value
        C = sp.csr_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
                          shape=(self.count, self.layout.size))
        return C, rhs

    def _fixed_entries(self):
        """``(rows, cols, values, rhs)`` of the rows added entry by entry, the held
        points and the tangent lines and coupled pairs given with their directions
        (zero entries left out), and the right-hand side of all but the length rows."""
        base = np.asarray(self.layout.base, np.int64)
        stride = np.asarray(self.layout.stride, np.int64)
        rows, cols, vals = ([np.asarray(x, t)] for x, t in zip(self._entries, (np.int64, np.int64, float)))
        rhs = np.zeros(self.count)
        if self._rhs:
            r, v = zip(*self._rhs)
            rhs[list(r)] = v
        if self._holds:
            h = np.array(self._holds)
            r, c, i = (h[:, j].astype(np.int64) for j in range(3))
            k3 = np.arange(3)
            rows.append((r[:, None] + k3).ravel())
            cols.append((base[c][:, None] + k3 * stride[c][:, None] + i[:, None]).ravel())
            vals.append(np.ones(3 * r.size))
            rhs[rows[-1]] = h[:, 3:].ravel()
        for r, c, v in leg_entries(self.layout, np.array(self._lines).reshape(-1, 7),
                                   np.array(self._pairs).reshape(-1, 12)):
            rows.append(r)
            cols.append(c)
            vals.append(v)
        rows, cols, vals = (np.concatenate(x) for x in (rows, cols, vals))
        keep = vals != 0.0
        return rows[keep], cols[keep], vals[keep], rhs


def resolved_legs(legs, controls, layout) -> tuple[np.ndarray, np.ndarray]:
    """:meth:`Rows.g1_legs` ``legs`` as rows of tangent lines ``(m, 7)`` and of coupled
    pairs ``(m, 12)`` (the layouts of ``Rows._lines`` and ``Rows._pairs``) about the poles
    ``controls``: the same operations as ``outgoing`` and ``np.linalg.norm`` per leg, for
    all legs at once."""
    if not legs:
        return np.zeros((0, 7)), np.zeros((0, 12))
    g = np.array(legs, dtype=np.int64)
    P = np.vstack(controls)
    start = np.concatenate([[0], np.cumsum(layout.ns)])
    units, lengths = [], []
    for c, end, nb in ((g[:, 1], g[:, 2], g[:, 3]), (g[:, 4], g[:, 5], g[:, 6])):
        v = P[start[c] + nb] - P[start[c] + end]
        n = row_norms(v)
        units.append(v / n[:, None])
        lengths.append(n[:, None])
    d, coupled = units[0] - units[1], g[:, 7] == 1
    pairs = np.hstack([g[:, :7], d, lengths[0], lengths[1]])[coupled]
    return np.hstack([g[:, :4], d])[~coupled], pairs


def leg_entries(layout, lines: np.ndarray, pairs: np.ndarray):
    """``(rows, cols, values)`` of tangent lines ``(m, 7)`` and coupled pairs ``(m, 12)``
    (the layouts of ``Rows._lines`` and ``Rows._pairs``): ``+ w`` at a leg's neighbour
    pole, ``- w`` at its end, ``w`` the two unit normals of the direction (over the leg's
    length for a pair)."""
    base = np.asarray(layout.base, np.int64)
    stride = np.asarray(layout.stride, np.int64)
    k3 = np.arange(3)
    legs = []  # (rows, curve, neighbour, end, weights (m, 3))
    if lines.size:
        r, c, end, nb = (lines[:, j].astype(np.int64) for j in range(4))
        for dr, e in enumerate(perp_bases(lines[:, 4:7])):
            legs.append((r + dr, c, nb, end, e))
    if pairs.size:
        r, ca, ea, na, cb, eb, nb = (pairs[:, j].astype(np.int64) for j in range(7))
        for dr, e in enumerate(perp_bases(pairs[:, 7:10])):
            legs.append((r + dr, ca, na, ea, e / pairs[:, 10:11]))
            legs.append((r + dr, cb, nb, eb, e / pairs[:, 11:12]))
    for r, c, nb, end, w in legs:
        col0 = base[c][:, None] + k3 * stride[c][:, None]
        for i, sign in ((nb, 1.0), (end, -1.0)):
            yield np.repeat(r, 3), (col0 + i[:, None]).ravel(), (sign * w).ravel()


def block_entries(layout, blocks):
    """``(rows, cols, values)`` of block rows ``(row, curve, values (n, 3), rhs)``: every
    value of each, coordinate-major (zeros kept)."""
    r, c, values, _ = zip(*blocks)
    r, c = np.array(r, np.int64), np.array(c, np.int64)
    base = np.asarray(layout.base, np.int64)
    stride = np.asarray(layout.stride, np.int64)
    n = np.array([v.shape[0] for v in values], np.int64)
    block = np.repeat(np.arange(r.size), 3 * n)
    local = np.arange(block.size) - np.repeat(np.cumsum(3 * n) - 3 * n, 3 * n)
    nb = n[block]
    return (r[block], base[c][block] + stride[c][block] * (local // nb) + local % nb,
            np.concatenate([v.T.ravel() for v in values]))
