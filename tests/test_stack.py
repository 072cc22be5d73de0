"""The stacked network quantities are the per-curve ones to the last bit (flows/stack.py):
a refactor of the step into arrays over all curves must not change any result."""

from __future__ import annotations

import numpy as np

from wireframe_fair.curves.bspline import BSplineCurve, uniform_clamped_knots
from wireframe_fair.constraints import linear
from wireframe_fair.flows import network as net
from wireframe_fair.flows.assembly import basis_at_gauss, quad_data
from wireframe_fair.flows.stack import ExactLengths


def _curves():
    out = []
    for k, n in ((3, 8), (3, 14), (5, 12), (3, 30), (5, 7), (3, 300)):  # sums of 12 to 3564 terms
        a = np.linspace(0.0, 2.0, n) + 0.1 * k
        P = np.c_[10 * np.cos(a), 10 * np.sin(a), 3 * a]  # smooth: the first two rules agree
        out.append(BSplineCurve(uniform_clamped_knots(n, k), P, k, closed=False))
    rng = np.random.default_rng(12)
    # a micro-span end: the speed varies by orders within a span, so the first two
    # rules of precise_length disagree and the per-curve refinement is taken
    t = np.r_[np.zeros(4), 1e-6, np.linspace(0.1, 1, 6), np.ones(3)]
    P = np.cumsum(rng.normal(size=(len(t) - 4, 3)), axis=0)
    P[1] = P[0] + 1e-5 * (P[2] - P[0])
    out.append(BSplineCurve(t, P, 3, closed=False))
    return out


def test_exact_lengths_equal_the_per_curve_ones_bit_for_bit():
    curves = _curves()
    agree = [abs(net.rule_length(c, 12, 2) - net.rule_length(c, 12, 1)) <= 1e-13 * net.rule_length(c, 12, 2)
             for c in curves]
    assert any(agree) and not all(agree)  # both paths: the stacked sums and the refinement
    bases = [basis_at_gauss(c) for c in curves]
    grads, lengths = ExactLengths(curves, bases)(curves)
    for c, b, g, L in zip(curves, bases, grads, lengths):
        assert L == net.precise_length(c)
        assert np.array_equal(g, net.length_gradient(c, quad_data(c, b)))
        assert np.array_equal(g, net.length_gradient(c))  # (from the first derivatives alone)
    # and after the poles move (the same knots: the projection's Newton iterations)
    rng = np.random.default_rng(1)
    moved = [c.with_control(c.control + 1e-3 * rng.normal(size=c.control.shape)) for c in curves]
    grads, lengths = ExactLengths(curves, bases)(moved)
    assert all(L == net.precise_length(c) for c, L in zip(moved, lengths))
    assert all(np.array_equal(g, net.length_gradient(c, quad_data(c, b)))
               for c, b, g in zip(moved, bases, grads))


def test_block_diag_is_scipys_entry_for_entry():
    import scipy.sparse as sp

    from wireframe_fair.flows.assembly import block_diag
    rng = np.random.default_rng(3)
    blocks = []
    for m, n in ((3, 4), (1, 1), (6, 2), (5, 5)):
        A = sp.random(m, n, density=0.5, random_state=rng, format="csr")
        A.data[::3] = 0.0  # stored zeros stay stored
        blocks += [A, rng.normal(size=(n, m)) * (rng.random((n, m)) > 0.3), A.tocoo()]
    want = sp.block_diag(blocks, format="csr")
    got = block_diag(blocks)
    assert got.shape == want.shape
    for a in ("indptr", "indices", "data"):
        assert np.array_equal(getattr(got, a), getattr(want, a)), a


def test_join_rows_are_orthonormal_to_the_join_direction():
    """A tangent line's two rows are unit, orthogonal to each other and to ``d``, and
    vanish exactly when the leg is parallel to ``d``; coupled G1 rows vanish when both
    unit legs point along ``d`` and measure a kink normal to it; ``perp_bases`` is ``perp_basis``
    row by row, to the last bit."""
    rng = np.random.default_rng(5)
    layout = net.Layout((4, 6), (0, 0))
    rows = linear.Rows(layout)
    D = rng.normal(size=(40, 3))
    D[:5] = np.eye(3)[[0, 1, 2, 0, 1]] * [[1], [-2], [3], [-1e-9], [1e9]]  # axes: exact zeros
    for d in D:
        rows.tangent_line(1, 5, 4, d, "tangent")
        rows.g1_coupled((0, 0, 1), (1, 5, 4), d, 2.0, 0.5, "g1")
    rows.hold(0, 3, (1.0, -2.0, 3.0), "position")
    C, rhs = rows.matrix()
    assert C.shape == (4 * D.shape[0] + 3, layout.size) and rows.labels.count("g1") == 2 * D.shape[0]
    e1, e2 = linear.perp_bases(D)
    for k, d in enumerate(D):
        assert linear.perp_basis(d) == (tuple(e1[k]), tuple(e2[k]))
    u = D / np.linalg.norm(D, axis=1)[:, None]
    for k in range(D.shape[0]):
        line, pair = C[4 * k: 4 * k + 2].toarray(), C[4 * k + 2: 4 * k + 4].toarray()
        z = np.zeros(layout.size)
        z[layout.index(1, 4, np.arange(3))] = 7.0 * u[k]   # P_nb - P_end = 7 d
        assert np.allclose(line @ z, 0.0, atol=1e-12)
        assert np.allclose(line[:, layout.index(1, 4, np.arange(3))] @ u[k], 0.0, atol=1e-15)
        E = line[:, layout.index(1, 4, np.arange(3))]
        assert np.allclose(E @ E.T, np.eye(2), atol=1e-15)
        z2 = np.zeros(layout.size)  # curve 0 leg 2 u, curve 1 leg -0.5 u: opposite unit legs
        z2[layout.index(0, 1, np.arange(3))] = 2.0 * u[k]
        z2[layout.index(1, 4, np.arange(3))] = -0.5 * u[k]
        assert np.allclose(pair @ z2, 0.0, atol=1e-12)
        z2[layout.index(0, 1, np.arange(3))] += 0.2 * e1[k]  # a kink: its normal part seen
        assert np.allclose(pair @ z2, [0.1, 0.0], atol=1e-12)
    assert np.array_equal(rhs[-3:], [1.0, -2.0, 3.0])
    assert C[-1, layout.index(0, 3, 2)] == 1.0 and C[-3:].nnz == 3


def test_block_rows_sit_on_their_curves_columns():
    """Length rows (one value per control point and coordinate) of curves of different
    sizes, in both layouts: ``C z`` is each row's ``sum g * P`` of its own curve."""
    from wireframe_fair.flows.stack import StackLayout
    rng = np.random.default_rng(8)
    ns = (4, 7, 5)
    P = [rng.normal(size=(n, 3)) for n in ns]
    G = [rng.normal(size=(n, 3)) for n in ns]
    G[1][2] = 0.0  # a zero value stays a stored entry
    for layout, z in ((net.Layout(ns, (0, 0, 0)), np.concatenate([p.T.ravel() for p in P])),
                      (StackLayout(ns), np.vstack(P).T.ravel())):
        rows = linear.Rows(layout)
        rows.hold(1, 0, P[1][0], "position")
        for c in (2, 0, 1):
            rows.add_block(c, G[c], 1.5 * c, f"length:{c}")
        C, rhs = rows.matrix()
        assert C.shape == (6, layout.size) and np.array_equal(rhs[3:], [3.0, 0.0, 1.5])
        assert np.allclose(C @ z, np.r_[P[1][0], [np.sum(G[c] * P[c]) for c in (2, 0, 1)]], rtol=1e-14)
        assert C[3:].nnz == 3 * sum(ns) and rows.labels[3:] == ["length:2", "length:0", "length:1"]


def test_metric_blocks_are_the_per_curve_forms_bit_for_bit():
    """The projection's metric ``B + (s 2 pi / L)^4 M`` assembled on the stacked basis of
    curves of two degrees is each curve's own assembly, to the last bit."""
    from wireframe_fair.constraints.projection import metric_blocks
    from wireframe_fair.flows import forms
    curves = _curves()
    bases = [basis_at_gauss(c) for c in curves]
    spreads = [2.0 * (1 + k % 3) for k in range(len(curves))]
    assert len({c.degree for c in curves}) == 2
    for c, b, s, got in zip(curves, bases, spreads, metric_blocks(curves, bases, spreads)):
        q = quad_data(c, b)
        L = float(np.sum(q.ds))
        want = (forms.bilaplace(q) + forms.mass(q) * (s * 2 * np.pi / L) ** 4).toarray()
        assert got.length == L and np.array_equal(got.dense, want)


def test_projection_returns_the_residual_of_its_final_state():
    """:func:`.projection.project_once` hands back the exact residual it ended on when
    it converged: bit for bit what :func:`.projection.exact_residual` gives again (with
    the same length rows where the length is held), so
    :func:`.projection.residual_curves` decides the same from it."""
    from wireframe_fair.constraints import projection
    from wireframe_fair.curves.nurbs import NurbsData
    from wireframe_fair.model.wireframe import CurveRecord, Wireframe
    from wireframe_fair.pipeline.options import FairOptions
    from wireframe_fair.pipeline.run_state import RunState

    s = np.linspace(0.0, 1.0, 12)
    a = np.c_[s, 0.2 * np.sin(3 * s), 0.0 * s]
    ta = np.array([1.0, 0.6 * np.cos(3.0), 0.0])
    ta /= np.linalg.norm(ta)
    tb = ta + np.array([0.0, 0.0, 0.03])                        # a 1.7-degree kink: a G1 join
    b = a[-1] + np.outer(s, tb) + np.outer(0.1 * s ** 2, [0.0, 1.0, 0.0])
    recs = tuple(CurveRecord(f"c{i}", None, "bspline", NurbsData.from_bspline(
        BSplineCurve(uniform_clamped_knots(12, 3), P, 3))) for i, P in enumerate((a, b)))
    for length in ("free", "keep"):
        state = RunState(Wireframe(recs), FairOptions(length=length, tolerance=0.05), {}, 1)
        before = [p.curve.control.copy() for p in state.plans.values()]
        done = projection.project_once(state, projection.NEWTON_ITERATIONS)
        assert done is not None
        assert any(not np.array_equal(p.curve.control, c) for p, c in zip(state.plans.values(), before))
        active = [i for i in state.plans if not state.plans[i].kept]
        again = projection.exact_residual(state, active, projection.exact_lengths(state, active))
        assert np.max(np.abs(again[4])) <= projection.CONVERGED * max(state.diag, 1.0)
        assert np.array_equal(done[4], again[4]) and (done[2] != again[2]).nnz == 0
        assert projection.residual_curves(state, done) == projection.residual_curves(state)


def _two_curve_state(length):
    """Two faired cubics meeting at a 1.7-degree kink (a G1 join the run closes)."""
    from wireframe_fair.curves.nurbs import NurbsData
    from wireframe_fair.model.wireframe import CurveRecord, Wireframe
    from wireframe_fair.pipeline.options import FairOptions
    from wireframe_fair.pipeline.run_state import RunState

    s = np.linspace(0.0, 1.0, 12)
    a = np.c_[s, 0.2 * np.sin(3 * s), 0.0 * s]
    ta = np.array([1.0, 0.6 * np.cos(3.0), 0.0])
    ta /= np.linalg.norm(ta)
    b = a[-1] + np.outer(s, ta + np.array([0.0, 0.0, 0.03])) + np.outer(0.1 * s ** 2, [0.0, 1.0, 0.0])
    recs = tuple(CurveRecord(f"c{i}", None, "bspline", NurbsData.from_bspline(
        BSplineCurve(uniform_clamped_knots(12, 3), P, 3))) for i, P in enumerate((a, b)))
    return RunState(Wireframe(recs), FairOptions(length=length, tolerance=0.05), {}, 1)


def test_rows_moved_to_new_poles_are_the_rows_built_again():
    """:func:`.constraints.rows.rows` asked again for the same curves hands back the
    last call's rows moved to the new poles: entry for entry the rows built afresh, for
    a G1 pair of faired curves and for a curve whose partner is outside the active set
    (a stopped curve: a change of its state must reach the rows)."""
    from wireframe_fair.constraints import rows as R

    rng = np.random.default_rng(5)
    for length, active in (("keep", [0, 1]), ("free", [0, 1]), ("keep", [0])):
        state = _two_curve_state(length)
        layout = net.Layout(tuple(state.plans[i].curve.n_control for i in active), (0,) * len(active))

        def lengths():
            if length == "free":
                return None
            curves = [state.plans[i].curve for i in active]
            return ExactLengths(curves, [basis_at_gauss(c) for c in curves])(curves)

        R.rows(state, active, layout, True, lengths())
        for step in range(3):
            for i in state.plans:  # every curve moves, the one outside the set too
                p = state.plans[i]
                p.curve = p.curve.with_control(p.curve.control + 1e-3 * rng.normal(size=p.curve.control.shape))
            known = lengths()
            template = state.caches.rows
            got = R.rows(state, active, layout, True, known)
            controls = [state.plans[i].curve.control for i in active]
            want = R.build(state, active, layout, True, known, controls)
            hit = template is not None and state.caches.rows is template
            assert hit == (active == [0, 1])  # the outside partner moved: built again
            (Cg, dg), (Cw, dw) = got.matrix(), want.matrix()
            assert np.array_equal(dg, dw) and (Cg != Cw).nnz == 0 and got.labels == want.labels


def test_control_sizes_of_stacked_curves_are_each_curves_own():
    from wireframe_fair.curves.bspline import control_size, control_sizes

    rng = np.random.default_rng(9)
    curves = [c.with_control(c.control * 10.0 ** rng.uniform(-6, 6)) for c in _curves()]
    point = curves[0].with_control(np.ones_like(curves[0].control))  # a point: size 1
    curves.append(point)
    P = np.vstack([c.control for c in curves])
    starts = np.concatenate([[0], np.cumsum([c.n_control for c in curves])[:-1]])
    sizes = control_sizes(P, starts)
    assert list(sizes) == [control_size(c) for c in curves] and sizes[-1] == 1.0
    for c, s in zip(curves[:-1], sizes):  # the bounding box's diagonal
        assert abs(s - np.linalg.norm(np.ptp(c.control, axis=0))) <= 1e-15 * s


def test_curve_sums_are_each_curves_own_sum_bit_for_bit():
    from wireframe_fair.flows.stack import curve_sums

    rng = np.random.default_rng(4)
    sizes = np.r_[0, 1, 7, 8, 9, 128, 129, 3564, 9000, rng.integers(0, 300, 60)]  # numpy's pairwise blocks
    cuts = np.concatenate([[0], np.cumsum(sizes)])
    s = rng.normal(size=cuts[-1]) * 10.0 ** rng.uniform(-8, 8, cuts[-1])
    got = curve_sums(s, cuts)
    assert [float(g) for g in got] == [float(np.sum(s[a:b])) for a, b in zip(cuts[:-1], cuts[1:])]
    assert not np.array_equal(got, np.add.reduceat(s, cuts[:-1]) * (sizes > 0))  # the order matters


def _saddle_problem(seed=2):
    """A stacked step's ``L`` (banded, symmetric positive definite, time scales of many
    orders) and rows ``C z = d`` holding two poles and coupling coordinates."""
    import scipy.sparse as sp

    rng = np.random.default_rng(seed)
    n = 60
    scale = 10.0 ** rng.uniform(-4, 4, n)
    L = sp.diags([np.full(n - 2, 1.0), np.full(n - 1, -4.0), np.full(n, 6.5), np.full(n - 1, -4.0),
                  np.full(n - 2, 1.0)], [-2, -1, 0, 1, 2]) + sp.diags(scale)
    C = sp.random(9, 3 * n, density=0.05, random_state=rng, format="csr")
    C = sp.vstack([C, sp.csr_matrix((np.ones(2), ([0, 1], [0, n + 5])), shape=(2, 3 * n))]).tocsr()
    return L.tocsr(), rng.normal(size=(n, 3)), C, rng.normal(size=C.shape[0])


def test_stacked_kkt_solve_meets_rows_and_stationarity(monkeypatch):
    """:func:`.stack.solve_kkt` solves the equilibrated saddle-point system: its rows
    hold and the step is stationary (``L z - rhs`` in the rows' span), with the sparse
    ordering and threshold pivoting, and with partial pivoting where a solve is not
    :func:`.stack.accurate` (here: forced)."""
    import scipy.sparse as sp
    import scipy.sparse.linalg as spla

    from wireframe_fair.flows import stack

    L, rhs, C, d = _saddle_problem()
    Lz = sp.block_diag([L] * 3).tocsr()
    calls, splu = [], spla.splu

    def recorded(K, **kw):
        calls.append(kw)
        return splu(K, **kw)

    monkeypatch.setattr(stack.spla, "splu", recorded)
    for forced in (False, True):
        if forced:
            monkeypatch.setattr(stack, "accurate", lambda K, z, r: False)
        calls.clear()
        z = stack.solve_kkt(L, rhs, C, d).T.ravel()
        assert calls == [stack.KKT_PIVOTING] + ([{}] if forced else [])
        assert np.max(np.abs(C @ z - d)) <= 1e-9 * np.max(np.abs(d))
        g = Lz @ z - rhs.T.ravel()
        y, *_ = np.linalg.lstsq(C.toarray().T, g, rcond=None)  # g = C^T y exactly
        assert np.max(np.abs(C.T @ y - g)) <= 1e-8 * np.max(np.abs(rhs))
    monkeypatch.undo()
    K = sp.random(5, 5, density=1.0, random_state=1, format="csc") + sp.identity(5)
    assert stack.accurate(K, np.linalg.solve(K.toarray(), np.ones(5)), np.ones(5))
    assert not stack.accurate(K, np.ones(5), np.ones(5))
    assert not stack.accurate(K, np.full(5, np.nan), np.ones(5))


def test_saddle_matrix_is_the_coordinate_lists_matrix():
    """:func:`.stack.saddle_matrix` assembles, column by column, exactly the CSC matrix
    of the equilibrated saddle-point system's coordinate list (the same entries, order
    and values; an explicitly stored zero of the rows left out)."""
    import scipy.sparse as sp

    from wireframe_fair.flows import stack

    L, _, C, _ = _saddle_problem()
    C = C.tolil()
    C[3, 7] = 0.0
    C = sp.csr_matrix((np.r_[C.tocsr().data, 0.0], np.r_[C.tocsr().indices, 11],
                       np.r_[C.tocsr().indptr[:-1], C.tocsr().indptr[-1] + 1]), shape=C.shape)
    n, m = L.shape[0], C.shape[0]
    dl = np.sqrt(np.abs(L.diagonal()))
    K, rn = stack.saddle_matrix(L, C, dl)
    Lc, Cc, dz = L.tocoo(), C.tocoo(), np.tile(dl, 3)
    lv = (1 / dl)[Lc.row] * Lc.data * (1 / dl)[Lc.col]
    cv = Cc.data * (1.0 / dz)[Cc.col]
    keep = cv != 0
    cr, cc, cv = Cc.row[keep], Cc.col[keep], cv[keep]
    want_rn = np.sqrt(np.bincount(cr, cv * cv, minlength=m))
    cv = (1.0 / rn)[cr] * cv
    rows = np.concatenate([Lc.row + c * n for c in range(3)] + [cc, 3 * n + cr, 3 * n + np.arange(m)])
    cols = np.concatenate([Lc.col + c * n for c in range(3)] + [3 * n + cr, cc, 3 * n + np.arange(m)])
    vals = np.concatenate([lv] * 3 + [cv, cv, np.full(m, -1e-13)])
    want = sp.coo_matrix((vals, (rows, cols)), shape=(3 * n + m,) * 2).tocsc()
    assert np.allclose(rn, want_rn, rtol=1e-15, atol=0)
    assert K.nnz == want.nnz and np.array_equal(K.indptr, want.indptr)
    assert np.array_equal(K.indices, want.indices) and np.array_equal(K.data, want.data)


def test_a_run_cache_makes_its_value_once_per_key():
    """``LastOf`` keeps the value made for the last key: the same key (an active set)
    does not make it again, even when the value is None (a mixed-degree set has no
    stack); a new key does, and the old one is then made again if it comes back."""
    from wireframe_fair.pipeline.caches import LastOf

    made = []

    def make(v):
        return lambda: made.append(v) or v

    c = LastOf()
    assert c.get((0, 1), make(None)) is None and c.get((0, 1), make("again")) is None
    assert c.get((0,), make("b")) == "b" and c.get((0,), make("again")) == "b"
    assert c.get((0, 1), make("a")) == "a"
    assert made == [None, "b", "a"]
