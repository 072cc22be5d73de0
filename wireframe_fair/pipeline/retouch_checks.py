"""What a retouch's minimisation (:mod:`.retouch`) need not compute twice: the speed and
tube checks of its candidates, decided by sure bounds where those decide them
(:class:`Checks`), and the steps of a minimisation that the next one in the same space
takes again (:class:`Trail`). Both give the decisions and values that computing them
gives: only fewer tube queries, dense evaluations and steps run."""

from __future__ import annotations

import numpy as np

__all__ = ["Checks", "Trail", "SURE_MARGIN"]

#: relative margin of a sure bound from a measured state for the round-off of its values
SURE_MARGIN = 1e-9


class Checks:
    """A candidate's speed and tube checks (:meth:`admissible`). First the input's sure
    bounds (``F.sure`` with ``room``, the input's own rest of the tube); where they do not
    decide, the same bounds from the last candidate measured to pass each check (its own
    speeds, its own rest of the tube), which lies much nearer to the candidates after it
    than the input does; only then the measurement. The bounds from a measured state keep
    a relative ``SURE_MARGIN`` for the round-off of its values, so a decision is the one
    the measurement gives. ``F``: the minimisation's ``_Variation`` (its dense samples,
    bounds and speed floor); ``distance(curve, u)``: the distances to the tube's
    polyline; ``limit``: the tube's radius."""

    def __init__(self, F, room, distance, limit: float):
        self.F, self.room, self.distance, self.limit = F, room, distance, float(limit)
        self.speed_ref = self.tube_ref = None

    def admissible(self, cand) -> bool:
        """``cand`` (a state) keeps its speed above the floor and stays in the tube."""
        regular, inside = self.F.sure(cand.poles, self.room)
        return (regular or self.regular(cand)) and (inside or self.inside(cand))

    def regular(self, cand) -> bool:
        """The speed of ``cand`` at every dense sample is at least the floor."""
        F = self.F
        if self.speed_ref is not None and self._sure(cand, *self.speed_ref)[0]:
            return True
        sp = F.speeds(cand)
        ok = bool(np.all(sp >= F.floor))
        if ok:
            self.speed_ref = (cand.poles, sp * (1.0 - SURE_MARGIN), np.full(sp.shape, -np.inf))
        return ok

    def inside(self, cand) -> bool:
        """Every dense sample of ``cand`` is within the tube's radius of the input."""
        F = self.F
        if self.tube_ref is not None and self._sure(cand, *self.tube_ref)[1]:
            return True
        d = self.distance(cand, F.dense)
        ok = bool(np.max(d) <= self.limit)
        if ok:
            self.tube_ref = (cand.poles, np.full(d.shape, np.inf),
                             (self.limit - d) - SURE_MARGIN * self.limit)
        return ok

    def _sure(self, cand, P, speed, room):
        """``(regular, inside)`` by the bounds from the state ``P`` whose speeds less
        their margin are ``speed`` and whose rest of the tube less its margin is ``room``."""
        F = self.F
        regular, inside = F.k.surely(*F.dense_abs, cand.poles, P, speed, F.floor, room)
        return bool(regular), bool(inside)


class Trail:
    """The steps of the minimisations in one space with the same rows and jump weight
    (a retouch's plain run, then its extremum-free one): the second takes the first's
    steps until its cap first rejects a state the first accepted, and gets them here,
    with their candidates and the outcome of their checks, instead of computing them
    again (the same arithmetic: the same values). Also the runs' :class:`Checks`."""

    def __init__(self):
        self.kept, self.checks = {}, None

    def step(self, P, lam: float, make):
        """The candidates of the step from ``P`` with first damping ``lam`` (``make()``:
        :func:`.retouch._step`'s generator of ``(lam, poles, F, derivatives, residual)``,
        or ``None``), each as ``[lam, poles, F, derivatives, residual, outcomes]``
        (``outcomes``: a dict for the caller's checks of that candidate), or ``None``."""
        key = (P.tobytes(), float(lam))
        got = self.kept.get(key)
        if got is None:
            got = self.kept[key] = (make(), [])
        made, done = got
        return None if made is None else _walk(made, done)


def _walk(made, done):
    """The items of ``done``, then those of the generator ``made``, each appended to
    ``done`` as it comes (with an empty dict of outcomes)."""
    i = 0
    while True:
        if i == len(done):
            item = next(made, None)
            if item is None:
                return
            done.append([*item, {}])
        yield done[i]
        i += 1
