"""fitting/lsq.py: banded least squares in a B-spline space against dense least squares."""

from __future__ import annotations

import numpy as np
import pytest

from wireframe_fair import BSplineCurve
from wireframe_fair.curves.bspline import uniform_clamped_knots
from wireframe_fair.fitting import lsq


def _problem(rng, k, n, m=None):
    curve = BSplineCurve(uniform_clamped_knots(n, k), np.zeros((n, 3)), k, closed=False)
    u = np.sort(rng.random(m or 8 * n))
    X = np.c_[np.cos(3 * u), np.sin(2 * u), u ** 2] + 0.01 * rng.normal(size=(u.size, 3))
    return curve, u, X


def _unit(v):
    return np.asarray(v, float) / np.linalg.norm(v)


@pytest.mark.parametrize("k, n", [(3, 4), (3, 5), (3, 12), (5, 6), (5, 30), (2, 9), (7, 20)])
def test_end_legs_is_the_dense_least_squares_solution(k, n):
    """Unknowns (alpha, beta, interior poles): the dense design matrix of that
    parametrisation, solved by ``lstsq``, gives the same poles."""
    rng = np.random.default_rng(k * 100 + n)
    curve, u, X = _problem(rng, k, n)
    ends = np.array([X[0] + 0.01, X[-1] - 0.01])
    tangents = np.array([_unit(rng.normal(size=3)), _unit(rng.normal(size=3))])
    P, alpha, beta = lsq.end_legs(lsq.normal_equations(curve, u, X), ends, tangents)

    B = curve.basis_matrix(u).toarray()
    ni = n - 4
    cols, rhs = [], X - np.outer(B[:, 0] + B[:, 1], ends[0]) - np.outer(B[:, -1] + B[:, -2], ends[1])
    cols.append(np.outer(B[:, 1], tangents[0]).T.ravel())        # alpha
    cols.append(-np.outer(B[:, -2], tangents[1]).T.ravel())      # beta
    for c in range(3):                                           # interior, coordinate-major
        for i in range(2, 2 + ni):
            col = np.zeros((u.size, 3))
            col[:, c] = B[:, i]
            cols.append(col.T.ravel())
    y = np.linalg.lstsq(np.array(cols).T, rhs.T.ravel(), rcond=None)[0]
    Q = np.zeros((n, 3))
    Q[0], Q[-1] = ends
    Q[1], Q[-2] = ends[0] + y[0] * tangents[0], ends[1] - y[1] * tangents[1]
    Q[2:n - 2] = y[2:].reshape(3, ni).T
    assert abs(alpha - y[0]) <= 1e-9 * max(1.0, abs(y[0]))
    assert abs(beta - y[1]) <= 1e-9 * max(1.0, abs(y[1]))
    assert np.max(np.abs(P - Q)) <= 1e-9 * np.max(np.abs(Q))


def test_held_ends_is_the_weighted_dense_least_squares_solution():
    rng = np.random.default_rng(7)
    curve, u, X = _problem(rng, 5, 25)
    w = rng.uniform(0.5, 4.0, u.size)
    first, last = X[0], X[-1]
    P = lsq.held_ends(lsq.normal_equations(curve, u, X, w), first, last)
    B = curve.basis_matrix(u).toarray()
    sw = np.sqrt(w)[:, None]
    rhs = X - np.outer(B[:, 0], first) - np.outer(B[:, -1], last)
    inner = np.linalg.lstsq(sw * B[:, 1:-1], sw * rhs, rcond=None)[0]
    assert np.array_equal(P[[0, -1]], np.array([first, last]))
    assert np.max(np.abs(P[1:-1] - inner)) <= 1e-9 * np.max(np.abs(inner))


def test_normal_matrix_band_is_the_dense_normal_matrix():
    rng = np.random.default_rng(3)
    curve, u, X = _problem(rng, 4, 15)
    ne = lsq.normal_equations(curve, u, X)
    B = curve.basis_matrix(u).toarray()
    H = B.T @ B
    idx = np.arange(15)
    assert np.allclose(ne.dense_rows(idx, idx), H, rtol=0, atol=1e-12 * H.max())
    P = rng.normal(size=(15, 3))
    assert np.allclose(ne.times(P), H @ P, rtol=0, atol=1e-12 * np.abs(H @ P).max())
    assert np.allclose(ne.R, B.T @ X, rtol=0, atol=1e-12 * np.abs(B.T @ X).max())


def test_a_span_without_samples_is_singular_not_garbage():
    """No sample in the interior spans: the interior is undetermined, so ``None``."""
    curve = BSplineCurve(uniform_clamped_knots(10, 3), np.zeros((10, 3)), 3, closed=False)
    u = np.r_[np.linspace(0.0, 0.05, 20), np.linspace(0.95, 1.0, 20)]
    X = np.c_[u, u ** 2, 0 * u]
    assert lsq.held_ends(lsq.normal_equations(curve, u, X), X[0], X[-1]) is None
    assert lsq.end_legs(lsq.normal_equations(curve, u, X), X[[0, -1]],
                        np.array([[1.0, 0, 0], [1.0, 0, 0]])) is None
