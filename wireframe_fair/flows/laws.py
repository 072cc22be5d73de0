"""The nine geometric flows of Xu & Yang (2014), and the minimal-variation flow, as
semi-implicit Galerkin steps.

Each flow builds the linear system of one semi-implicit (Dziuk-type) Euler step of size
``tau`` on the current curve ``x^m``: every geometric coefficient (``|x'|``, ``t``, ``k``,
averages ``k0``, ``k1``, ``kbar``, ``eps`` terms) is taken from ``x^m``, the highest-order
operator is implicit in ``x^{m+1}``, lower-order terms are explicit. Unknowns are the
control points in blocked order ``p = [P[:, 0], P[:, 1], P[:, 2]]`` (plus extra unknowns
for the averaged flows' multipliers). Time accuracy and step size control live in
:mod:`.stepping`.

Look flows up by paper id or readable name: ``FLOWS["4.4"]``, ``get_flow("curve-diffusion")``.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from types import MappingProxyType

import numpy as np
import scipy.sparse as sp

from ..errors import UsageError
from . import forms
from .assembly import QuadData, torsion

__all__ = ["StepSystem", "Flow", "FLOWS", "FLOW_NAMES", "get_flow", "plane_normal", "oriented_normal"]


def _kron3(A):
    return sp.block_diag([A, A, A], format="csr")


def _flat(P):
    return np.asarray(P, float).T.ravel()


def plane_normal(control: np.ndarray, rtol: float = 1e-9):
    """Unit normal of the plane holding ``control`` (None if the points are not planar)."""
    c = control - control.mean(axis=0)
    _, s, vt = np.linalg.svd(c, full_matrices=False)
    if s[0] == 0 or s[-1] > rtol * s[0]:
        return None
    return vt[-1]


def oriented_normal(q: QuadData, plane, eps: float):
    """Oriented normal ``N`` (Definition 2.1) and signed curvature ``k_s = kvec . N``.

    Plane curves: ``N`` is the tangent turned by +90 degrees about the plane normal.
    Space curves: ``N = kvec / (k + eps)`` normalised, with its sign carried along the
    curve so that it flips only where the curvature passes through zero.
    """
    if plane is not None:
        N = np.cross(plane[None, :], q.t)
        return N, np.einsum("qc,qc->q", q.kvec, N)
    n = q.kvec / (q.k + eps)[:, None]
    nn = n / np.maximum(np.linalg.norm(n, axis=1), 1e-300)[:, None]
    sign = np.ones(len(nn))
    for i in range(1, len(nn)):
        sign[i] = sign[i - 1] * (1.0 if nn[i] @ nn[i - 1] >= 0 else -1.0)
    N = nn * sign[:, None]
    return N, np.einsum("qc,qc->q", q.kvec, N)


@dataclass(frozen=True)
class Flow:
    """One flow. ``paper_id`` is the equation number in Xu & Yang (2014) (``"mv"`` for the
    minimal-variation flow), ``order`` 2, 4 or 6,
    ``eps`` the regularisation of ``n_eps = kvec / (k + eps)`` and ``1 / (k + eps)`` (in units
    of curvature, relative to ``1 / L`` when ``eps_relative``)."""

    paper_id: str
    name: str
    order: int
    equation: str
    eps: float = 0.0
    eps_relative: bool = False

    def with_eps(self, eps: float, relative: bool = False) -> "Flow":
        return replace(self, eps=float(eps), eps_relative=relative)

    def eps_value(self, length: float) -> float:
        return self.eps * (2 * np.pi / length if self.eps_relative else 1.0)

    def prepare(self, curve) -> dict:
        """Per-run context: the plane of a plane curve (for oriented normals)."""
        return {"plane": plane_normal(curve.control)}

    def invariant(self, q: QuadData, ctx: dict):
        """``(value, gradient (n, 3))`` of the quantity this flow preserves exactly in the
        continuum (3.6: length; 3.5 and 4.3 on plane curves: enclosed area), else ``None``. The
        stepper projects every step back onto its initial value (a standard projection
        method for ODE invariants), so the discrete flow keeps it to round-off."""
        if self.paper_id == "3.6":
            return q.length, forms.stiffness(q) @ q.basis_control
        if self.paper_id in ("3.5", "4.3") and ctx.get("plane") is not None:
            e = ctx["plane"]
            area = 0.5 * float(np.sum(q.ds * np.einsum("c,qc->q", e, np.cross(q.x, q.t))))
            return area, forms.normal_load(q, np.cross(q.t, e))
        return None

    def system(self, q: QuadData, P: np.ndarray, tau: float, ctx: dict):
        """``(lhs, rhs)`` of one semi-implicit Euler step; see the flow's docstring."""
        return _SYSTEMS[self.paper_id](self, q, P, tau, ctx)

    def __str__(self):
        return f"{self.paper_id} {self.name}: {self.equation}"


# --------------------------------------------------------------------------- steps


@dataclass(frozen=True, eq=False)
class StepSystem:
    """One linear step. ``lhs`` is ``(n, n)`` with ``rhs (n, 3)`` when the operator is the
    same for x, y and z, else ``(3n + e, 3n + e)`` on the blocked vector plus ``e`` extra
    unknowns. With ``multiplier = (r1, g)`` the solution is ``z0 + lam z1`` (``z1`` solving
    ``rhs = r1`` with homogeneous constraints) with ``lam`` such that ``g . (p - p^m) = 0``:
    a discrete Lagrange multiplier that keeps an invariant with gradient ``g``."""

    lhs: sp.spmatrix
    rhs: np.ndarray
    multiplier: tuple | None = None

    @property
    def scalar(self) -> bool:
        return self.rhs.ndim == 2


def _simple(q, P, tau, A, force=None):
    """``(M + tau A) P^{m+1} = M P^m + tau F`` for all three coordinates."""
    M = forms.mass(q)
    rhs = M @ P if force is None else M @ P + tau * force
    return StepSystem(M + tau * A, rhs)


def _curvature_flow(self, q, P, tau, ctx):
    """3.1 ``x_t = kvec``: ``(M + tau K) P^{m+1} = M P^m``."""
    return _simple(q, P, tau, forms.stiffness(q))


def regularised_normal(q: QuadData, plane, eps: float):
    """``n_eps = kvec / (k + eps)``. For plane curves it is evaluated as
    ``(k_s / (|k_s| + eps)) N`` with ``N`` the turned tangent: the same field, but its
    direction comes from first derivatives, which keeps the explicit term of 3.4 / 3.6
    from acting as a stiff anti-diffusion in a semi-implicit step."""
    if plane is None:
        return q.kvec / (q.k + eps)[:, None]
    N, ks = oriented_normal(q, plane, eps)
    return N * (ks / (np.abs(ks) + eps))[:, None]


def _averaged_curvature(self, q, P, tau, ctx):
    """3.4 ``x_t = (k - k0) n_eps = kvec - (k0 + eps) n_eps``,
    ``k0 = int k^2/(k+eps) ds / int k/(k+eps) ds``; ``kvec`` implicit, the rest explicit."""
    eps = self.eps_value(q.length)
    g = 1.0 / (q.k + eps)
    k0 = np.sum(q.ds * q.k**2 * g) / np.sum(q.ds * q.k * g)
    force = -(k0 + eps) * regularised_normal(q, ctx.get("plane"), eps)
    return _simple(q, P, tau, forms.stiffness(q), forms.normal_load(q, force))


def _length_preserving(self, q, P, tau, ctx):
    """3.6 ``x_t = (k - k1) n_eps = kvec - (k1 + eps) n_eps``,
    ``k1 = int k^3/(k+eps) ds / int k^2/(k+eps) ds`` is exactly the value that makes
    ``dL/dt = -int x_t . kvec ds`` vanish; discretely ``k1`` is that multiplier for the
    discrete length gradient ``K P^m`` (so the step keeps ``L`` to second order in tau)."""
    eps = self.eps_value(q.length)
    K = forms.stiffness(q)
    base = _simple(q, P, tau, K)
    G = forms.normal_load(q, regularised_normal(q, ctx.get("plane"), eps))
    return StepSystem(base.lhs, base.rhs, multiplier=(-tau * G, K @ P))


def _area_preserving(self, q, P, tau, ctx):
    """3.5 ``x_t = (k_s - kbar) N = kvec - kbar N``. ``kbar = (1/L) int k_s ds`` is the value
    making ``int x_t . N ds = 0`` (for plane curves ``dA/dt = 0``); discretely it is that
    multiplier for ``G = int N phi ds``, the discrete area gradient of a plane curve."""
    N, _ = oriented_normal(q, ctx.get("plane"), self.eps_value(q.length))
    base = _simple(q, P, tau, forms.stiffness(q))
    G = forms.normal_load(q, N)
    return StepSystem(base.lhs, base.rhs, multiplier=(-tau * G, G))


def _curve_diffusion(self, q, P, tau, ctx):
    """4.3 ``x_t = -(lap_c k_s) N`` in direct form: plane curves through the exact plane
    identity (:func:`_curve_diffusion_plane`), space curves with ``k > 0`` through the
    Frenet form with torsion terms (:func:`_curve_diffusion_space`). (A mixed form with
    ``kappa = k_s`` as a second unknown was tried first; its normal velocity was off by a
    factor ~4 against the exact ``-k_ss`` and it was unstable for large steps.)"""
    if ctx.get("plane") is not None:
        return _curve_diffusion_plane(q, P, tau)
    return _curve_diffusion_space(q, P, tau)


def _curve_diffusion_plane(q, P, tau):
    """4.3 on a plane curve, in the direct form of the identity (plane curves, any k):
    ``-(k_s)_ss N = -lap_c kvec - k^2 kvec - (3/2)(k^2)_s t``, weak form
    ``(M + tau B) P^{m+1} = M P^m + tau [(3/2) int k^2 t . d_s phi + (1/2) int k^2 kvec . phi]``
    (Green's formula on the tangential term). The bi-Laplacian is implicit as in 4.4/4.6."""
    k2 = q.k**2
    force = 1.5 * forms.linear(q, k2[:, None] * q.t, q.dsN) + 0.5 * forms.normal_load(q, k2[:, None] * q.kvec)
    return _simple(q, P, tau, forms.bilaplace(q), force)


def _curve_diffusion_space(q, P, tau):
    """4.3 on a space curve with ``k > 0`` (``N = n``, ``k_s = k``), direct form: from
    Frenet, ``-k_ss n = -(I - t t^T) lap_c kvec - (k^3 + k tau^2) n + ((k^2 tau)_s / k) b``;
    after Green's formula on the last term (``k b = t x kvec``, ``b_s = -tau n``) the
    ``k tau^2`` parts cancel and one step is the plane step plus
    ``tau_t int tau [(k_s / k^2) (t x kvec) . phi - (t x kvec) . d_s phi] ds``
    (``tau`` the torsion, ``k_s = kvec . d_s kvec / k``)."""
    base = _curve_diffusion_plane(q, P, tau)
    tors = torsion(q)
    s2 = np.einsum("qc,qc->q", q.d1, q.d1)
    dot = np.einsum("qc,qc->q", q.d1, q.d2)
    dd = np.einsum("qc,qc->q", q.d2, q.d2) + np.einsum("qc,qc->q", q.d1, q.d3)
    num = q.d2 * s2[:, None] - q.d1 * dot[:, None]
    dnum = q.d3 * s2[:, None] + q.d2 * dot[:, None] - q.d1 * dd[:, None]
    dkvec = (dnum / (s2**2)[:, None] - num * (4 * dot / s2**3)[:, None]) / q.speed[:, None]
    k2 = np.maximum(q.k**2, 1e-300)
    ks_over_k2 = np.einsum("qc,qc->q", q.kvec, dkvec) / (k2 * np.maximum(q.k, 1e-300))
    tk = np.cross(q.t, q.kvec)
    extra = (forms.normal_load(q, (tors * ks_over_k2)[:, None] * tk)
             - forms.linear(q, tors[:, None] * tk, q.dsN))
    return StepSystem(base.lhs, base.rhs + tau * extra)


def _quasi_diffusion(self, q, P, tau, ctx):
    """4.4 ``x_t = -lap_c kvec``, weak form (4.5): ``(M + tau B) P^{m+1} = M P^m``."""
    return _simple(q, P, tau, forms.bilaplace(q))


def _projective(self, q, P, tau, ctx):
    """4.6 ``x_t = -(I - t t^T) lap_c kvec = -lap_c kvec - (3/2)(k^2)_s t``:
    ``(M + tau B) P^{m+1} = M P^m + tau (3/2) int k^2 d_s(t phi) ds``."""
    return _simple(q, P, tau, forms.bilaplace(q), 1.5 * forms.tangential_div_load(q, q.k**2))


def _elastic(self, q, P, tau, ctx):
    """4.12 ``x_t = -2 lap_c kvec - 3 k^2 kvec``, weak form (4.13):
    ``(M + 2 tau B) P^{m+1} = M P^m + 3 tau K_{k^2} P^m``."""
    force = 3.0 * (forms.stiffness(q, q.k**2) @ P)
    return _simple(q, P, tau, 2.0 * forms.bilaplace(q), force)


def _minimal_curvature(self, q, P, tau, ctx):
    """4.18 ``x_t = -(lap_c n + k kvec)``, weak form (4.19):
    ``(M + tau B_{1/(k+eps)}) P^{m+1} = M P^m + tau K_k P^m``."""
    eps = self.eps_value(q.length)
    force = forms.stiffness(q, q.k) @ P
    return _simple(q, P, tau, forms.bilaplace(q, 1.0 / (q.k + eps)), force)


#: weights of the implicit lower-order terms of the minimal-variation step (see there)
MV_STABILISE = (40.0, 80.0)
#: factor on the minimal-variation step's implicit operator: a large step is the
#: quasi-Newton step ``-A^-1 g``, whose iteration converges at the rate
#: ``max |1 - lambda(A^-1 H)|``; with the operator at ~2x the Hessian it does not
#: oscillate (docs/theory.md)
MV_DAMPING = 3.0


def _minimal_variation(self, q, P, tau, ctx):
    """mv ``x_t = -grad E``, ``E = int |(d_s kvec)^perp|^2 ds = int (k_s^2 + k^2 tau^2) ds``
    (minimum-variation curves; on plane curves ``int (dk/ds)^2 ds``). The exact gradient
    ``g`` of the discrete energy is explicit; an operator ``A`` that bounds its Hessian
    is implicit: ``(M + tau A) P^{m+1} = M P^m + tau (A P^m - g)``, so a steady state is a
    stationary point of the discrete energy. ``A`` is the sixth-order part
    (:func:`.forms.trilaplace`) plus ``a int k^2 lap_c N lap_c N + b int k^4 d_s N d_s N``
    (:data:`MV_STABILISE`): the curvature-weighted lower orders of the Hessian, so that
    large steps stay stable, all times :data:`MV_DAMPING`, so that they do not
    overshoot (docs/theory.md). Needs degree >= 3 (third derivatives)."""
    if q.N.shape[1] < 4:
        raise UsageError(f"the minimal-variation flow needs curves of degree >= 3 (third "
                         f"derivatives), got degree {q.N.shape[1] - 1}")
    a, b = MV_STABILISE
    k2 = q.k**2
    A = MV_DAMPING * (forms.trilaplace(q) + a * forms.bilaplace(q, k2) + b * forms.stiffness(q, k2 * k2))
    g = forms.variation_gradient(q)[1]
    return _simple(q, P, tau, A, A @ P - g)


_SYSTEMS = {
    "3.1": _curvature_flow,
    "3.4": _averaged_curvature,
    "3.5": _area_preserving,
    "3.6": _length_preserving,
    "4.3": _curve_diffusion,
    "4.4": _quasi_diffusion,
    "4.6": _projective,
    "4.12": _elastic,
    "4.18": _minimal_curvature,
    "mv": _minimal_variation,
}

_DEFS = [
    Flow("3.1", "curvature", 2, "x_t = kvec"),
    Flow("3.4", "averaged-curvature", 2, "x_t = (k - k0) n_eps, k0 = int k^2/(k+eps) ds / int k/(k+eps) ds",
         eps=1e-3, eps_relative=True),
    Flow("3.5", "area-preserving", 2, "x_t = (k_s - kbar) N, kbar = (1/L) int k_s ds", eps=1e-3,
         eps_relative=True),
    Flow("3.6", "length-preserving", 2, "x_t = (k - k1) n_eps, k1 = int k^3/(k+eps) ds / int k^2/(k+eps) ds",
         eps=1e-3, eps_relative=True),
    Flow("4.3", "curve-diffusion", 4, "x_t = -(lap_c k_s) N", eps=1e-3, eps_relative=True),
    Flow("4.4", "quasi-curve-diffusion", 4, "x_t = -lap_c kvec = -lap_c^2 x"),
    Flow("4.6", "projective-quasi-diffusion", 4, "x_t = -(I - t t^T) lap_c kvec"),
    Flow("4.12", "minimal-squared-curvature", 4, "x_t = -2 lap_c kvec - 3 k^2 kvec"),
    Flow("4.18", "minimal-curvature", 4, "x_t = -(lap_c n + k kvec), n ~ kvec/(k+eps)", eps=0.1),
    Flow("mv", "minimal-variation", 6, "x_t = -grad int (k_s^2 + k^2 tau^2) ds"),
]

for _f in _DEFS:
    object.__setattr__(_f, "__doc__", _SYSTEMS[_f.paper_id].__doc__)

#: paper id -> flow (default parameters)
FLOWS = MappingProxyType({f.paper_id: f for f in _DEFS})
#: readable name -> flow
FLOW_NAMES = MappingProxyType({f.name: f for f in _DEFS})


def get_flow(key) -> Flow:
    """A flow by paper id (``"4.4"``), readable name (``"curve-diffusion"``), or a Flow."""
    if isinstance(key, Flow):
        return key
    s = str(key).strip().lower().replace("_", "-").replace(" ", "-")
    if s in FLOWS:
        return FLOWS[s]
    for name, f in FLOW_NAMES.items():
        if s in (name, name + "-flow"):
            return f
    known = ", ".join(f"{f.paper_id} ({f.name})" for f in _DEFS)
    raise ValueError(f"unknown flow {key!r}; known flows: {known}")
