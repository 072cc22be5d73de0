"""Weak forms of Xu & Yang (2014), each a small function of the quadrature data.

Matrices act on one coordinate of the control points (they are the same for x, y, z);
loads are ``(n, 3)``. Test and trial functions are the B-spline basis (Galerkin).
"""

from __future__ import annotations

import numpy as np

from .assembly import QuadData, bilinear, linear

__all__ = ["mass", "stiffness", "bilaplace", "normal_load", "tangential_div_load", "linear",
           "variation_density", "variation_gradient", "trilaplace"]


def mass(q: QuadData, weight=None):
    """``M_ij = int w N_i N_j ds``."""
    return bilinear(q, q.N, q.N, weight)


def stiffness(q: QuadData, weight=None):
    """``K_ij = int w d_s N_i . d_s N_j ds`` (Green's formula 2.8 applied to ``lap_c``)."""
    return bilinear(q, q.dsN, q.dsN, weight)


def bilaplace(q: QuadData, weight=None):
    """``B_ij = int w lap_c N_i lap_c N_j ds`` (the fourth-order part of eq. 4.5)."""
    return bilinear(q, q.lapN, q.lapN, weight)


def normal_load(q: QuadData, field: np.ndarray):
    """``F_i = int field . N_i ds`` for a vector field at the quadrature points."""
    return linear(q, field, q.N)


def tangential_div_load(q: QuadData, coeff: np.ndarray):
    """``F_i = int coeff (kvec N_i + t d_s N_i) ds = int coeff d_s(t N_i) ds``.

    With ``coeff = k^2`` this is the weak form of ``-(k^2)_s t`` after Green's formula; it
    turns the quasi-curve diffusion flow (4.4) into the projective one (4.6), since
    ``t . lap_c kvec = -(3/2)(k^2)_s`` on any regular curve.
    """
    return linear(q, coeff[:, None] * q.kvec, q.N) + linear(q, coeff[:, None] * q.t, q.dsN)


def variation_density(q: QuadData):
    """``(F, dF/dd1, dF/dd2, dF/dd3)`` at the Gauss points (``d1, d2, d3`` the curve's
    first three parameter derivatives), where ``F du`` is the integrand of the
    curvature-variation energy ``int |d_s kvec - (d_s kvec . t) t|^2 ds``
    (``= int (k_s^2 + k^2 tau^2) ds``): ``F = |P w|^2 / |d1|^5`` with
    ``w = d3 - 3 (d1.d2 / |d1|^2) d2`` and ``P = I - t t^T``. Nothing is divided by the
    curvature, so straight pieces and inflections are regular points."""
    d1, d2, d3 = q.d1, q.d2, q.d3
    a = np.einsum("qc,qc->q", d1, d1)
    b = np.einsum("qc,qc->q", d1, d2)
    r = b / a
    w = d3 - 3.0 * r[:, None] * d2
    c = np.einsum("qc,qc->q", d1, w) / a
    v = w - c[:, None] * d1
    G = np.einsum("qc,qc->q", v, v)
    s5 = a ** -2.5
    gw = 2.0 * v                                   # dG/dw
    h = np.einsum("qc,qc->q", d2, gw)
    F3 = s5[:, None] * gw
    F2 = s5[:, None] * (-3.0 * r[:, None] * gw - 3.0 * (h / a)[:, None] * d1)
    F1 = (s5[:, None] * (-2.0 * c[:, None] * w + 2.0 * (c * c)[:, None] * d1
                         - 3.0 * h[:, None] * (d2 / a[:, None] - (2.0 * b / a**2)[:, None] * d1))
          - (5.0 * G * a ** -3.5)[:, None] * d1)
    return G * s5, F1, F2, F3


def variation_gradient(q: QuadData):
    """``(E, dE/dP (n, 3))``: the discrete curvature-variation energy of
    :func:`variation_density` and its exact gradient in the control points."""
    F, F1, F2, F3 = variation_density(q)
    ders, w = q.basis.ders, q.basis.w
    contrib = (ders[:, 1, :, None] * F1[:, None] + ders[:, 2, :, None] * F2[:, None]
               + ders[:, 3, :, None] * F3[:, None]) * w[:, None, None]
    idx = q.index.ravel()
    flat = contrib.reshape(-1, 3)
    g = np.stack([np.bincount(idx, flat[:, c], minlength=q.n) for c in range(3)], 1)
    return float(np.sum(w * F)), g


def trilaplace(q: QuadData):
    """``T_ij = int 2 d_s^3 N_i d_s^3 N_j ds``: the sixth-order part of the
    curvature-variation energy's Hessian (the same for x, y and z), with the exact third
    arc-length derivative ``d_s^3 N = (N3 - 3 r N2 + (3 r^2 - s2 / s) N1) / s^3`` (``Nj``
    the j-th parameter derivative, ``s = |x'|``, ``r = s1 / s``, ``sj`` its derivatives)."""
    ders = q.basis.ders
    a = q.speed**2
    r = np.einsum("qc,qc->q", q.d1, q.d2) / a
    s2 = a * q.k**2 + np.einsum("qc,qc->q", q.t, q.d3) / q.speed        # s2 / s
    d3s = (ders[:, 3] - 3.0 * r[:, None] * ders[:, 2]
           + (3.0 * r * r - s2)[:, None] * ders[:, 1]) / (a * q.speed)[:, None]
    return bilinear(q, d3s, d3s, 2.0)
