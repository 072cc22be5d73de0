"""Weak forms of Xu & Yang (2014), each a small function of the quadrature data.

Matrices act on one coordinate of the control points (they are the same for x, y, z);
loads are ``(n, 3)``. Test and trial functions are the B-spline basis (Galerkin).
"""

from __future__ import annotations

import numpy as np

from .assembly import QuadData, bilinear, linear

__all__ = ["mass", "stiffness", "bilaplace", "normal_load", "tangential_div_load", "linear"]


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
