"""The foot-point pieces every nearest-point search shares (curves.feet), on a circle,
whose feet are known exactly."""

import numpy as np
import pytest

from wireframe_fair.curves.feet import nearest, newton_step


def _circle(u, R=2.0):
    """Point, first and second derivative of a circle of radius R at angles u."""
    c, s, z = np.cos(u), np.sin(u), np.zeros_like(u)
    return (np.stack([R * c, R * s, z], 1), np.stack([-R * s, R * c, z], 1),
            np.stack([-R * c, -R * s, z], 1))


def test_newton_converges_quadratically_to_the_exact_foot():
    rng = np.random.default_rng(3)
    foot = rng.uniform(0.5, 2.5, 50)
    p = _circle(foot)[0] * rng.uniform(0.6, 1.6, 50)[:, None]   # on the normal line at foot
    u, errors = foot + 0.05, []
    for _ in range(4):
        x, d1, d2 = _circle(u)
        u = newton_step(u, x - p, d1, d2, (0.0, np.pi))
        errors.append(np.max(np.abs(u - foot)))
    assert errors[-1] < 1e-14
    assert errors[1] < 10 * errors[0] ** 2 and errors[2] < max(10 * errors[1] ** 2, 1e-15)


def test_a_point_beyond_the_centre_of_curvature_still_goes_downhill():
    # near the centre, Newton's slope |C'|^2 + (C - p).C'' is negative: the step must not
    # climb (Gauss-Newton's slope instead), and the limit bounds it
    u = np.array([1.0])
    x, d1, d2 = _circle(u)
    p = -0.15 * x + 0.05 * d1          # past the centre, a little off the normal line
    assert np.einsum("qc,qc->q", d1, d1) + np.einsum("qc,qc->q", x - p, d2) < 0
    un = newton_step(u, x - p, d1, d2, (0.0, np.pi))
    g, speed2 = np.einsum("qc,qc->q", x - p, d1), np.einsum("qc,qc->q", d1, d1)
    assert un == pytest.approx(u - g / speed2, rel=1e-14)
    assert np.linalg.norm(_circle(un)[0] - p) < np.linalg.norm(x - p)
    short = newton_step(u, x - p, d1, d2, (0.0, np.pi), limit=1e-3)
    assert abs(short[0] - u[0]) == pytest.approx(1e-3, rel=1e-12) and abs(un[0] - u[0]) > 2e-3


def test_steps_stay_in_the_domain():
    x, d1, d2 = _circle(np.array([0.1]))
    p = _circle(np.array([-0.5]))[0]          # its foot lies before the domain's start
    assert newton_step(np.array([0.1]), x - p, d1, d2, (0.0, np.pi))[0] == 0.0


def test_nearest_is_exact_far_from_the_origin():
    # a part 1 km from its origin, samples 1e-4 apart: the expansion |s|^2 - 2 p.s
    # cancels there; the tree does not
    rng = np.random.default_rng(5)
    s = 1e6 + np.cumsum(np.full((2000, 3), 1e-4 / np.sqrt(3)), axis=0)
    p = s[rng.integers(0, 2000, 300)] + rng.normal(0, 1e-6, (300, 3))
    brute = np.argmin(np.linalg.norm(p[:, None, :] - s[None, :, :], axis=2), axis=1)
    assert np.array_equal(nearest(p, s), brute)
