"""Retouching an already fair input in its own representation.

Industrial B-spline edges are usually fair already: their "smooth" joins are off G1 by
1e-5 to 0.2 degrees, often with gaps of 1e-6 of the diagonal, and many are exact arcs
written with 8-digit weights. The fairing driver re-fits every free-form curve as a cubic
before it flows; a cubic cannot be a circle, so for such a curve the fit alone raises
``int (dk/ds)^2 ds`` from round-off (1e-14) to 1e-3 and adds nine curvature extrema, and
no state of the flow is fairer than the input (``metrics.less_fair``).

:func:`retouch` instead moves the *input's own* poles (degree, knots and weights kept;
with weights fixed every point and derivative is linear in the poles): it minimises
``F(P) = int (dk/ds)^2 ds``, the very measure of "less fair", subject to the curve's
constraints in the driver's final state (end positions, end tangent directions that make
its joins G1, fixed points, its length), by constrained Gauss-Newton:

* residual ``r_q = sqrt(w_q |x'_q|) dk/ds (u_q)`` at Gauss points (``F = |r|^2``); its
  Jacobian is exact: ``dk/ds`` depends on the poles only through ``x', x'', x'''``,
  whose partial derivatives are taken in forward mode (:func:`dk_ds_gradient`; the
  jump terms at knots by complex step) and chained with the basis matrices;
* the step ``min |r + J d|^2 + lam s d^T K d`` subject to ``A d = b`` (``A`` the
  linear(ised) constraint rows, ``b`` their residuals: the first step makes them exact;
  ``K`` the smooth metric of the driver's final projection, ``int |x''|^2 du`` plus a
  mass term, so a correction spreads along the curve instead of kinking it at the end
  pole) is solved in the null space of ``A``; the length row is re-linearised and its
  residual removed by the smoothest correction after every step (Newton: exact to
  round-off);
* a step is accepted when ``F`` decreases, the curve stays in the tolerance tube
  (``TUBE`` x tolerance from the input) and its speed nowhere drops below
  ``SPEED_FLOOR`` of the input's (without it the minimiser of ``F`` can bunch poles
  until ``x'`` nearly vanishes and hide curvature jumps between the quadrature points),
  else ``lam`` grows; the iteration stops
  when ``F`` no longer drops by ``RTOL``; of its states the last one no less fair than
  the input (curvature variation and extrema, :func:`metrics.less_fair`) is taken;
* when none is, a second run accepts only steps that add no curvature extrema beyond
  the input's (a minimiser of ``F`` alone often turns a monotone curvature into one with
  a maximum; but that rule alone blocks other curves at their first step, so it is the
  second try, not the only one: docs/fairing.md "Already fair inputs").

A curve that is not fair enough in its own space with few poles gets a second try with
every span split into ``REFINE`` (exact knot insertion: the same curve, more poles).
What the retouch does on the corpus, and what is left at joins that had to be made G1
(why: :mod:`.fairness_bound`): docs/fairing.md "Already fair inputs".
"""

from __future__ import annotations

from collections import OrderedDict
from contextlib import nullcontext
from typing import NamedTuple

import numpy as np

from .. import jit
from ..curves.jet import sample_size_bound
from ..curves.nurbs import NurbsData, basis_matrices, insert_knots
from ..curves.quadrature import span_quadrature
from ..quality import metrics as M
from . import retouch_kernels as K
from .retouch_checks import Checks, Trail

__all__ = ["retouch", "retouch_forced", "retouchable", "dense_params", "MAX_POLES", "JUMP_HELD"]

#: curves with more poles are not retouched (dense Jacobian: 3 n columns)
MAX_POLES = 160
#: Gauss-Newton iterations, relative decrease of F that stops them
MAX_ITER, RTOL = 40, 1e-9
#: the dampings a step tries in turn, relative to the first
DAMPINGS = 8.0 ** np.arange(8)
DAMPINGS.setflags(write=False)
#: a step must keep the curve within TUBE x tolerance of its input
TUBE = 0.9
#: reach of the smooth metric (as the driver's projection) and the lowest speed, relative
#: to the input's, a state may have anywhere
SPREAD, SPEED_FLOOR = 2.0, 0.25
#: iterates checked (the last, then 1, 2, 4, ... before it, and the first) for one that
#: is no less fair than the input, where F's own quadrature of ``int (dk/ds)^2 ds`` is
#: not above the most allowed by more than SCREEN (relative; those are less fair)
PICKED, SCREEN = 7, 0.1
#: pieces per knot span of the quadrature of F (x ``degree + 3`` Gauss points each)
PIECES = 4
#: split of every span for the second try, and the most poles it may reach
REFINE, MAX_REFINED_POLES = 4, 64
#: the smallest eigenvalue of the fixed rows' Gram matrix, and the length row's Schur
#: complement, relative to the largest, for which their solve is reused (else lstsq)
WELL_POSED = 1e-10
#: weight of the jump terms when a forced curve is retouched: its curvature jumps at C1
#: knots are then held (as the fairness bound holds them), not traded for a lower F
JUMP_HELD = 100.0
#: round-offs of its poles to which an end leg's direction counts as met
LEG_ROUND_OFF = 16.0
#: Newton rounds that make a step's nonlinear rows (the length) exact again
RESTORE_ROUNDS = 3


def dense_params(curve: NurbsData) -> np.ndarray:
    """Parameters of the tube and speed checks: at least 200, 8 per pole."""
    return np.linspace(*curve.domain, max(200, 8 * curve.n_poles))


class _Space:
    """What :class:`_Variation` needs of a curve's own space, whatever the jump weight:
    the quadrature of ``F`` and its basis matrices, the jump sides, the smooth metric
    ``K``, the dense samples' speeds and basis bounds, the input's jumps and the supports.
    A retouch minimises in the same spaces several times (plain and extremum-free,
    in the plane and free, held and forced), so these are built once (:func:`_space`)."""

    def __init__(self, curve: NurbsData):
        g = max(6, curve.degree + 3)
        self.u, w = span_quadrature(curve, g, PIECES)
        self.w = np.ascontiguousarray(w)
        R = basis_matrices(curve, self.u, 3)  # (4, m, n)
        self.R1, self.R2, self.R3 = (np.ascontiguousarray(x) for x in R[1:])
        self.R123 = np.ascontiguousarray(R[1:].transpose(1, 0, 2))  # (m, 3, n)
        self.n = curve.n_poles
        k, t = curve.degree, curve.knots
        br = curve.breakpoints()
        inner = br[1:-1]
        mult = np.array([np.count_nonzero(t == x) for x in inner], dtype=int)
        uj = inner[mult >= k - 1]  # continuity below C2 in the parameter
        gap = 1e-9 * (br[-1] - br[0])
        RL = basis_matrices(curve, uj - gap, 2)  # left limits (d1, d2)
        RR = basis_matrices(curve, uj, 2)  # right limits (spans start at knots)
        self.sides = tuple(np.ascontiguousarray(x) for x in (RL[1], RL[2], RR[1], RR[2]))
        span = np.clip(np.searchsorted(br, self.u, side="right") - 1, 0, br.size - 2)
        speed = np.linalg.norm(self.R1 @ curve.poles, axis=1)
        arc = np.bincount(span, weights=self.w * speed, minlength=br.size - 1)  # span lengths
        pos = np.searchsorted(br, uj)
        self.h = 0.5 * (arc[pos - 1] + arc[pos]) if uj.size else np.zeros(0)
        # the smooth metric of the corrections (per coordinate): int |R''|^2 du plus the
        # mass at the reach H / (2 pi SPREAD), as the driver's final projection
        H = curve.domain[1] - curve.domain[0]
        wR0, wR2 = self.w[:, None] * R[0], self.w[:, None] * R[2]
        Km = R[2].T @ wR2 + (2 * np.pi * SPREAD / H) ** 4 * (R[0].T @ wR0)
        Km = 0.5 * (Km + Km.T)
        self.K = Km / max(float(np.abs(Km).max()), 1e-300)
        self.Kinv = np.linalg.pinv(self.K, hermitian=True)
        self.dense = dense = dense_params(curve)
        dense.setflags(write=False)
        self.speed0 = np.linalg.norm(curve(dense, 1), axis=1)
        self.floor = SPEED_FLOOR * self.speed0
        # |basis| and |its derivative| at the dense parameters, for the sure bounds below
        dense_abs = np.abs(basis_matrices(curve, dense, 1))
        self.P0, self.dense_abs = curve.poles.copy(), (dense_abs[0].copy(), dense_abs[1].copy())
        P0 = self.P0
        self.jumps0 = (K.jump_terms(*(x @ P0 for x in self.sides), self.h) if self.h.size
                       else np.zeros((0, 6)))
        self.support = _support(self.R123, self.sides)



def _space(curve: NurbsData) -> _Space:
    return _SPACES.get(_curve_key(curve), lambda: _Space(curve))


def _curve_key(curve: NurbsData) -> tuple:
    w = curve.weights
    return (curve.degree, curve.domain, curve.knots.tobytes(), curve.poles.tobytes(),
            None if w is None else w.tobytes())


class _Recent:
    """The last few values built, by key (least recently used out): a retouch's
    minimisations share spaces and rows, and its jobs come one curve after another."""

    def __init__(self, size: int):
        self.size, self.kept = size, OrderedDict()

    def get(self, key, build):
        got = self.kept.get(key)
        if got is None:
            got = self.kept[key] = build()
            if len(self.kept) > self.size:
                self.kept.popitem(last=False)
        else:
            self.kept.move_to_end(key)
        return got


#: a retouch's spaces (its input's and the refined one) and rows (per plane and length)
_SPACES, _ROWS, _REFINED = _Recent(4), _Recent(8), _Recent(2)

class _Variation:
    """``F = int (dk/ds)^2 ds`` of a NURBS with fixed weights as ``|r(P)|^2``, plus the
    changes of the jumps at its knots that are less than C2 (:func:`.retouch_kernels.jump_terms`):
    the integral does not see a curvature jump (docs of :mod:`.metrics`), and its minimiser
    alone turns an arc with C1 knots into circles of different radii meeting there. The
    input's own jumps (two arcs of different radii meeting G1) are its design: they are
    the zero of the term, not something to remove. ``kernels``: :mod:`.retouch_kernels`
    or its compiled form."""

    def __init__(self, curve: NurbsData, jump_weight: float = 1.0, kernels=K):
        self.k, self.jump_weight = kernels, float(jump_weight)
        self._last = None
        self.__dict__.update(vars(_space(curve)))  # shared, read-only arrays
        self.args = (self.R1, self.R2, self.R3, self.w, *self.sides, self.h, self.jumps0,
                     self.jump_weight, *self.support[:2])

    def regular(self, curve) -> bool:
        """The parametrisation did not degenerate: the speed stays above ``SPEED_FLOOR``
        of the input's at every dense sample (a minimiser of ``F`` can otherwise hide
        curvature jumps where ``x'`` nearly vanishes, between the quadrature points)."""
        return bool(np.all(self.speeds(curve) >= self.floor))

    def speeds(self, curve) -> np.ndarray:
        """A state's speeds at the dense samples (what :meth:`regular` checks)."""
        return np.linalg.norm(curve(self.dense, 1), axis=1)

    def moved(self, P):
        """Upper bounds, at the dense parameters, of how far a state's point and first
        derivative are from the input's: ``sum_i |R_i| |P_i - P0_i|``."""
        return self.k.moved(*self.dense_abs, P, self.P0)

    def sure(self, P, room):
        """``(regular, inside)`` decided from :meth:`moved`'s bounds without evaluating
        the state: its speed is at least the input's less the bound on the change of
        ``x'`` (then :meth:`regular`), and its points moved less than ``room``."""
        regular, inside = self.k.surely(*self.dense_abs, P, self.P0, self.speed0, self.floor, room)
        return bool(regular), bool(inside)

    def keep(self, P, d, r):
        """Remember a state's derivatives and residual (its next step starts there)."""
        self._last = (P, d, r)

    def state(self, P):
        """``(P, derivatives at the Gauss points, residual)``, the last state kept."""
        if self._last is None or self._last[0] is not P:
            with _quiet(self.k):
                *d, r = self.k.state(P, self.args)
            self._last = (P, tuple(d), r)
        return self._last

    def residual(self, P) -> np.ndarray:
        return self.state(P)[2]

    def value(self, P) -> float:
        return float(self.k.value(self.residual(P)))

    def jacobian(self, P) -> np.ndarray:
        """``(rows, 3 n)``, columns ordered coordinate-major (``c * n + i``); exact: the
        residuals depend on the poles only through derivatives at points, whose
        partials are taken in forward mode (the jump terms' by complex step) and
        chained with the basis matrices."""
        d = self.state(P)[1]
        with _quiet(self.k):
            return self.k.jacobian(*d, self.w, self.R123, *self.sides, self.h, self.jump_weight, P)


def _support(R123, sides):
    """The basis at the Gauss points on its support, ``(Rc (m, 3, kk), lo (m,), u)``:
    point ``q`` moves only the poles ``lo[q] .. lo[q] + kk - 1``, and ``u`` is the half
    band, in the interleaved order ``3 i + c``, of the Gauss-Newton matrix of the point
    and jump rows."""
    nz = np.any(R123 != 0.0, axis=1)
    lo = np.argmax(nz, axis=1)
    hi = nz.shape[1] - 1 - np.argmax(nz[:, ::-1], axis=1)
    kk = int(np.max(hi - lo)) + 1
    lo = np.minimum(lo, nz.shape[1] - kk)
    Rc = np.ascontiguousarray(np.take_along_axis(
        R123, (lo[:, None] + np.arange(kk))[:, None, :].repeat(3, axis=1), axis=2))
    u = 3 * kk - 1
    if sides[0].shape[0]:
        z = np.any(np.stack(sides) != 0.0, axis=0)
        width = (z.shape[1] - 1 - np.argmax(z[:, ::-1], axis=1)) - np.argmax(z, axis=1)
        u = max(u, 3 * int(width.max()) + 2)
    return Rc, lo.astype(np.int64), u


def _perp(d):
    d = d / np.linalg.norm(d)
    e1 = np.cross(d, np.eye(3)[int(np.argmin(np.abs(d)))])
    e1 /= np.linalg.norm(e1)
    return e1, np.cross(d, e1)


class _Rows:
    """Constraint rows ``A d = b`` on the poles (coordinate-major) at a state ``P``."""

    def __init__(self, curve: NurbsData, F: _Variation, ends, dirs, length, fixed, normal=None):
        n = curve.n_poles
        self.n = n
        rows, targets = [], []
        for i, x in zip((0, n - 1), ends):  # clamped: the end points are the end poles
            for c in range(3):
                rows.append(self._unit(i, c))
                targets.append(float(x[c]))
        for (a, b), d in zip(((0, 1), (n - 1, n - 2)), dirs):
            if d is None:
                continue
            for e in _perp(np.asarray(d, float)):  # the first leg stays on the line of d
                r = np.zeros(3 * n)
                for c in range(3):
                    r[c * n + b] += e[c]
                    r[c * n + a] -= e[c]
                rows.append(r)
                targets.append(0.0)
        for u, x in fixed:
            R0 = basis_matrices(curve, np.array([u]), 0)[0, 0]
            for c in range(3):
                r = np.zeros(3 * n)
                r[c * n:(c + 1) * n] = R0
                rows.append(r)
                targets.append(float(x[c]))
        if normal is not None:  # a planar input stays in its plane: the poles between
            for i in range(2, n - 2):  # the end legs move only within it
                r = np.zeros(3 * n)
                r[[c * n + i for c in range(3)]] = normal
                rows.append(r)
                targets.append(float(normal @ curve.poles[i]))
        self.A0 = np.array(rows).reshape(-1, 3 * n)
        self.targets = np.array(targets)
        # the fixed rows' part of every smoothest correction, once: only the length row
        # changes from state to state (a bordered solve then; lstsq where that is ill-posed)
        self.WA0 = np.ascontiguousarray(K.weigh(F.Kinv, self.A0))
        self.G0inv = _gram_inverse(self.A0 @ self.WA0)
        Q, _ = np.linalg.qr(self.A0.T, mode="complete")
        self.Z0 = np.ascontiguousarray(Q[:, np.linalg.matrix_rank(self.A0):])  # null space of the fixed rows
        self.KZ0 = self.Z0.T @ K.metric(F.K, self.Z0)
        self.args = (self.A0, self.targets, np.nan if length is None else float(length),
                     F.R1, F.w, *F.support[:2], self.WA0, self.G0inv, F.Kinv, WELL_POSED)

    def _unit(self, i, c):
        r = np.zeros(3 * self.n)
        r[c * self.n + i] = 1.0
        return r


def _gram_inverse(G0):
    """The inverse of the fixed rows' Gram matrix ``A0 K^-1 A0^T`` where it is well posed,
    else its pseudo-inverse with least squares' cut-off: rows that depend on each other
    (a planar input's plane rows with its legs and fixed points) make it singular, and
    the smoothest correction is then the same as least squares gives, by one solve
    reused at every state instead of one least-squares solve per correction."""
    G0 = 0.5 * (G0 + G0.T)
    ev, V = np.linalg.eigh(G0)  # the end points' six rows are always there
    if ev[0] > WELL_POSED * ev[-1]:
        return np.linalg.inv(G0)
    keep = ev > K.EPS * G0.shape[0] * ev[-1]
    return np.ascontiguousarray((V[:, keep] / ev[keep]) @ V[:, keep].T)


def _step(F, rows, P, lam):
    """The constrained, damped Gauss-Newton steps from ``P``, one per damping of ``lam``
    in turn, rows restored (a generator of ``(lam, poles, F, derivatives at the Gauss
    points, residual)``: the caller usually takes the first), or ``None`` if the
    residual is not finite."""
    k = F.k
    _, d, r = F.state(P)
    with _quiet(k):
        ok, d0, Z, KZ, H, g, Kd0, scale = k.step(P, *d, r, F.R123, F.support, F.K, rows.Z0,
                                                 rows.KZ0, rows.args, F.args)
    if not ok:
        return None

    def damped():
        for lam_k in lam:
            try:
                with _quiet(k):
                    Pn, d1, d2, d3, rn, fn = k.candidate(P, d0, Z, H, KZ, g, Kd0, lam_k * scale,
                                                         rows.args, F.args, RESTORE_ROUNDS)
            except np.linalg.LinAlgError:
                continue
            yield lam_k, Pn, float(fn), (d1, d2, d3), rn
    return damped()


def _quiet(kernels):
    """numpy's floating-point warnings silenced around the numpy kernels (the compiled
    ones raise none, and the context costs more than some of their calls)."""
    return np.errstate(all="ignore") if kernels is K else nullcontext()


class Path(NamedTuple):
    """A minimisation's accepted states in order, and each one's ``int (dk/ds)^2 ds`` by
    the quadrature of ``F`` (its jump terms left out)."""

    states: list
    variation: list


def _minimise(curve: NurbsData, ends, dirs, length, fixed, distance, tol,
              max_extrema: int | None = None, normal=None, jump_weight: float = 1.0,
              kernels=K, compiled: bool = False, trail: Trail | None = None) -> Path:
    """The accepted iterates (rows exact, inside the tube, ``F`` decreasing, at most
    ``max_extrema`` curvature extrema), in order, as a :class:`Path` (``compiled``: their
    extrema counted by machine code, the same counts). ``trail``: the steps of earlier
    minimisations from ``curve`` with the same rows and ``jump_weight``, reused."""
    F = _Variation(curve, jump_weight, kernels)
    key = (_curve_key(curve), np.asarray(ends, float).tobytes(),
           tuple(None if d is None else np.asarray(d, float).tobytes() for d in dirs), length,
           tuple((float(u), np.asarray(x, float).tobytes()) for u, x in fixed),
           None if normal is None else np.asarray(normal, float).tobytes())
    rows = _ROWS.get(key, lambda: _Rows(curve, F, ends, dirs, length, fixed, normal))
    trail = Trail() if trail is None else trail
    if trail.checks is None:
        # the input's own distance to the tube's polyline: a state whose points moved less
        # than the rest of the tube is inside it (triangle inequality), with no tube query
        room = TUBE * tol - distance(curve, F.dense)
        trail.checks = Checks(F, room, distance, TUBE * tol)
    closed = False if _surely_open(curve, ends, tol) else None
    P, f, states, spans = curve.poles.copy(), np.inf, [], []
    lam = 1e-3
    for _ in range(MAX_ITER):
        cands = trail.step(P, lam, lambda: _step(F, rows, P, lam * DAMPINGS))
        if cands is None:
            break
        f_old, moved = f, False
        for lam_k, Pn, fn, d, rn, seen in cands:
            F.keep(Pn, d, rn)
            if not fn < f:
                continue
            if "state" not in seen:
                seen["state"] = _with_poles(curve, Pn)
                seen["ok"] = trail.checks.admissible(seen["state"])
            cand = seen["state"]
            if seen["ok"] and (max_extrema is None or M.curvature_extrema(
                    cand, closed=closed, compiled=compiled) <= max_extrema):
                P, f, moved = Pn, fn, True
                states.append(cand)
                r = F.residual(Pn)[:F.w.size]  # the Gauss points' rows, not the jumps'
                spans.append(float(r @ r))
                lam = max(lam_k / 16.0, 1e-12)
                break
        if not moved or (np.isfinite(f_old) and f_old - f <= RTOL * f_old):
            break
    return Path(states, spans)


def _surely_open(curve: NurbsData, ends, tol) -> bool:
    """Every state of a minimisation from ``curve`` is open by :func:`metrics.is_closed`
    (so its extrema are counted without that check): its end points are ``ends`` to
    round-off, and its points stay in the tube, so its size is below the input's bound
    plus the tube's width; the ends' gap is a thousand times that size's closing margin."""
    gap = float(np.linalg.norm(np.asarray(ends[1], float) - np.asarray(ends[0], float)))
    return gap > 1e3 * M.CLOSED_RTOL * (sample_size_bound(curve) + 4.0 * tol)


def _pick(path: Path, reference, compiled: bool = False):
    """The fairest state (the last) that is no less fair than ``reference``, else the
    latest of states ever further back (1, 2, 4, ... before the last, and the first):
    the minimum of ``F`` alone can add a curvature extremum that an earlier state
    does not have. A state whose variation by ``F``'s quadrature is above the allowed
    by more than ``SCREEN`` is less fair without the adaptive measure. ``(state, its
    metrics.integrals or None)``, or ``(None, None)`` (``compiled``: measured by machine
    code, the same values)."""
    states = path.states
    if not states or reference is None:
        return (states[-1] if states else None), None
    n = len(states)
    most = (1.0 + SCREEN) * M.allowed_curvature_variation(reference)
    for i in sorted({n - 2 ** j for j in range(PICKED) if 2 ** j <= n} | {0}, reverse=True):
        if path.variation[i] > most:
            continue
        known = M.integrals(states[i], compiled)
        if not M.is_less_fair(states[i], reference, known, compiled):
            return states[i], known
    return None, None


def _with_poles(curve: NurbsData, poles) -> NurbsData:
    return NurbsData(curve.degree, curve.knots, np.asarray(poles, float), curve.weights,
                     curve.domain)


def retouchable(curve: NurbsData) -> bool:
    """Clamped at both ends over its whole knot range (the end points are the end poles,
    the end tangents the first legs), with few enough poles."""
    k, t, n = curve.degree, curve.knots, curve.n_poles
    return (n <= MAX_POLES and n >= k + 1 and curve.domain == (float(t[k]), float(t[n]))
            and np.all(t[:k + 1] == t[0]) and np.all(t[n:] == t[-1]))


def retouch(curve: NurbsData, ends, dirs, distance, tol: float, *, length=None, fixed=(),
            reference=None, normal=None, compiled: bool = False):
    """``curve`` moved to meet ``ends`` (2, 3), ``dirs`` (outgoing unit directions at the
    two ends, ``None`` for a free end), ``length`` (``None``: free) and ``fixed``
    (``[(u, point)]`` in ``curve``'s parameter) exactly, as fair as its space allows and
    within ``TUBE * tol`` of the input (``distance(curve, u)`` -> distances), or ``None``.

    ``reference``: input metrics (:class:`metrics.CurveMetrics`); when given, a result
    that is less fair than them (``metrics.less_fair``) is not returned, and a curve with
    few poles gets a second try with every span split into ``REFINE`` (exact).

    ``normal``: the unit normal of a planar input's plane; the poles between the two end
    legs then move only within it, so the result is as planar as the input (its end legs
    follow ``dirs``). ``compiled``: run the iteration's kernels as machine code (numba;
    the same arithmetic, equal to round-off), and measure its states' fairness so (the
    same values)."""
    kernels = _kernels(compiled)
    for c in _spaces(curve, dirs, fixed, length, normal, reference is not None):
        # first the plain minimisation, then one whose steps may not add curvature
        # extrema (each finds cases the other misses: the extremum-free trajectory can
        # be blocked at its first step, the plain one can end with an extremum too many)
        caps = (None,) if reference is None else (None, reference.curvature_extrema)
        trail = Trail()
        for cap in caps:
            out, known = _pick(_minimise(c, ends, dirs, length, fixed, distance, tol, cap, normal,
                                         kernels=kernels, compiled=compiled, trail=trail),
                               reference, compiled)
            if out is not None and _exact(out, ends, dirs, length, fixed, known):
                return out
    return None


def retouch_forced(curve: NurbsData, ends, dirs, distance, tol: float, current, *,
                   length=None, fixed=(), normal=None, plane=None, compiled: bool = False):
    """For a curve whose joins force it to be less fair than its input (:func:`retouch`
    found nothing as fair as the input): the fairest result, in the input's own spaces,
    that is no less fair than ``current`` (the metrics of the run's state), or ``None``.
    Its curvature jumps at knots below C2 are held (``JUMP_HELD``), as the fairness bound
    it is measured against holds them. ``plane``: ``(point, unit normal, distance)`` for
    a planar input, whose result must stay within that distance of its plane (as close
    as the acceptance calls a curve planar). ``compiled``: as for :func:`retouch`."""
    kernels = _kernels(compiled)
    best, best_f = None, np.inf
    for c in _spaces(curve, dirs, fixed, length, normal, True):
        trail = Trail()
        for cap in (None, current.curvature_extrema):
            path = _minimise(c, ends, dirs, length, fixed, distance, tol, cap, normal, JUMP_HELD,
                             kernels, compiled, trail)
            out, known = _pick(path, current, compiled)
            if out is not None and _exact(out, ends, dirs, length, fixed, known) and _near(out, plane):
                f = known[2]
                if f < best_f:
                    best, best_f = out, f
    return best


def _kernels(compiled: bool):
    return jit.compiled(K) if compiled else K


def _near(curve: NurbsData, plane) -> bool:
    """Every dense sample of ``curve`` within ``plane``'s distance of it (``None``: any)."""
    if plane is None:
        return True
    x0, n, dist = plane
    return bool(np.max(np.abs((curve(dense_params(curve)) - x0) @ n)) <= dist)


def _spaces(curve: NurbsData, dirs, fixed, length, normal, refine: bool) -> list:
    """The input's own space and, for few poles and ``refine``, every span split into
    ``REFINE`` (knot insertion keeps the parametrisation: ``fixed`` holds for both); only
    spaces with freedom left beyond the rows."""
    if not retouchable(curve):
        return []
    tries = [curve]
    spans = curve.breakpoints().size - 1
    if refine and curve.n_poles + (REFINE - 1) * spans <= MAX_REFINED_POLES:
        tries.append(_REFINED.get(_curve_key(curve), lambda: insert_knots(curve, REFINE)))
    out = []
    for c in tries:
        rows = 6 + 2 * sum(d is not None for d in dirs) + 3 * len(fixed) + (length is not None)
        rows += 0 if normal is None else max(c.n_poles - 4, 0)
        if rows < 3 * c.n_poles - 3:  # else (almost) no freedom left: nothing to minimise
            out.append(c)
    return out


def _exact(curve: NurbsData, ends, dirs, length, fixed, known=None) -> bool:
    """Every row holds to round-off on the result (a safeguard: rows that contradict each
    other leave least-squares residuals): positions and fixed points to 1e-12 of the
    curve's size, directions to 1e-9 degrees or the ``LEG_ROUND_OFF`` that an end leg's
    direction has (a leg of length ``l`` between poles of size ``x`` holds its direction
    only to ``eps x / l``), the length to 1e-11 (adaptive measure; ``known``: the
    result's :func:`metrics.integrals`, when computed)."""
    P = curve.poles
    reach = float(np.abs(P).max())
    size = max(float(np.ptp(P, axis=0).max()), reach, 1e-300)
    if np.max(np.linalg.norm(curve.end_points() - np.asarray(ends), axis=1)) > 1e-12 * size:
        return False
    t = curve.end_tangents()
    for out, d, leg in ((t[0], dirs[0], P[1] - P[0]), (-t[1], dirs[1], P[-1] - P[-2])):
        if d is None:
            continue
        held = np.degrees(LEG_ROUND_OFF * np.finfo(float).eps * reach / max(np.linalg.norm(leg), 1e-300))
        if M.tangent_angle_deg(out, d) > max(1e-9, held):
            return False
    for u, x in fixed:
        if np.linalg.norm(curve(np.array([u]))[0] - x) > 1e-11 * size:
            return False
    if length is None:
        return True
    return abs((M.length(curve) if known is None else known[0]) - length) <= 1e-11 * length
