"""curves/bspline.basis_functions (NURBS Book A2.3) against scipy's B-splines and against
the recurrence in its textbook layout (parameters first), bit for bit."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.interpolate import BSpline

from wireframe_fair.curves.bspline import basis_functions, find_spans


def _textbook(t, k, x, spans, nder):
    """A2.3 with the parameters as the leading axis (the layout the routine had)."""
    m = x.shape[0]
    ndu = np.zeros((m, k + 1, k + 1))
    ndu[:, 0, 0] = 1.0
    left, right = np.zeros((m, k + 1)), np.zeros((m, k + 1))
    div = lambda a, b: np.divide(a, b, out=np.zeros_like(a), where=b != 0)
    for j in range(1, k + 1):
        left[:, j] = x - t[spans + 1 - j]
        right[:, j] = t[spans + j] - x
        saved = np.zeros(m)
        for r in range(j):
            ndu[:, j, r] = right[:, r + 1] + left[:, j - r]
            temp = div(ndu[:, r, j - 1], ndu[:, j, r])
            ndu[:, r, j] = saved + right[:, r + 1] * temp
            saved = left[:, j - r] * temp
        ndu[:, j, j] = saved
    ders = np.zeros((m, nder + 1, k + 1))
    ders[:, 0, :] = ndu[:, :, k]
    a = np.zeros((m, 2, k + 1))
    for r in range(k + 1):
        s1, s2 = 0, 1
        a[:, 0, :] = 0.0
        a[:, 0, 0] = 1.0
        for d in range(1, nder + 1):
            dd = np.zeros(m)
            rk, pk = r - d, k - d
            if r >= d:
                a[:, s2, 0] = div(a[:, s1, 0], ndu[:, pk + 1, rk])
                dd = a[:, s2, 0] * ndu[:, rk, pk]
            j1 = 1 if rk >= -1 else -rk
            j2 = d - 1 if r - 1 <= pk else k - r
            for j in range(j1, j2 + 1):
                a[:, s2, j] = div(a[:, s1, j] - a[:, s1, j - 1], ndu[:, pk + 1, rk + j])
                dd = dd + a[:, s2, j] * ndu[:, rk + j, pk]
            if r <= pk:
                a[:, s2, d] = div(-a[:, s1, d - 1], ndu[:, pk + 1, r])
                dd = dd + a[:, s2, d] * ndu[:, r, pk]
            ders[:, d, r] = dd
            s1, s2 = s2, s1
    fac = float(k)
    for d in range(1, nder + 1):
        ders[:, d, :] *= fac
        fac *= k - d
    return ders


def _case(k, n, m, seed):
    rng = np.random.default_rng(seed)
    inner = np.sort(rng.random(n - k - 1))
    inner[2] = inner[3]                          # a double knot
    t = np.concatenate([np.zeros(k + 1), inner, np.ones(k + 1)])
    x = np.concatenate([rng.random(m), inner, [0.0, 1.0]])
    return t, x, find_spans(t, k, n, x)


@pytest.mark.parametrize("k, n, nder", [(1, 6, 1), (2, 9, 2), (3, 40, 1), (3, 40, 3), (5, 30, 0),
                                        (5, 30, 2), (7, 20, 3)])
def test_basis_functions_are_the_textbook_recurrence_and_scipys_basis(k, n, nder):
    t, x, spans = _case(k, n, 500, seed=10 * k + nder)
    ders = basis_functions(t, k, x, spans, nder)
    assert ders.shape == (x.size, nder + 1, k + 1) and ders.flags["C_CONTIGUOUS"]
    assert np.array_equal(ders, _textbook(t, k, x, spans, nder))
    idx = spans[:, None] - k + np.arange(k + 1)[None, :]
    for d in range(nder + 1):
        full = BSpline(t, np.eye(n), k, extrapolate=False)(x, d)     # (m, n): every basis function
        mine = np.zeros_like(full)
        np.put_along_axis(mine, idx, ders[:, d, :], axis=1)
        scale = max(1.0, np.abs(full).max())
        assert np.abs(mine - full).max() <= 1e-9 * scale, d


def test_row_norms_are_numpys_norms_bit_for_bit():
    from wireframe_fair.curves.bspline import row_norms

    rng = np.random.default_rng(4)
    for c in (1, 2, 3, 4):
        x = rng.normal(size=(20000, c)) * np.exp(rng.normal(0.0, 20.0, size=(20000, c)))
        x[5, 0], x[6, -1], x[7], x[8, 0] = np.nan, np.inf, 0.0, -0.0
        assert np.array_equal(row_norms(x), np.linalg.norm(x, axis=1), equal_nan=True)
    assert row_norms(np.zeros((0, 3))).shape == (0,)


def test_gauss_legendre_is_made_once_read_only_and_exact():
    from wireframe_fair.curves.quadrature import gauss_legendre

    for n in (1, 6, 8, 13):
        x, w = gauss_legendre(n)
        X, W = np.polynomial.legendre.leggauss(n)
        assert np.array_equal(x, 0.5 * (X + 1.0)) and np.array_equal(w, 0.5 * W)
        assert gauss_legendre(n)[0] is x and not x.flags.writeable and not w.flags.writeable
        assert abs(np.sum(w * x ** (2 * n - 1)) - 1.0 / (2 * n)) < 1e-14   # exact to degree 2n - 1
