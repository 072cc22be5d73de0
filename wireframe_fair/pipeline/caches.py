"""What a run derives from its curves and keeps while that does not change: the stack of
the active curves and their exact lengths (one per active set: their knots do not
change, and the active set only shrinks, so an older one does not come back), the
tube of every faired curve, and the last constraint rows (moved to new poles while
their structure holds, :class:`.constraints.rows.Template`). Held apart from the run's
state, which they are computed from."""

from __future__ import annotations

from dataclasses import dataclass, field

__all__ = ["LastOf", "RunCaches"]


_NOTHING = object()  # the key before the first one asked


class LastOf:
    """The value made for the last key asked: ``get(key, make)`` calls ``make()`` only
    when ``key`` differs from the last one."""

    __slots__ = ("key", "value")

    def __init__(self):
        self.key, self.value = _NOTHING, None

    def get(self, key, make):
        if self.key != key:  # (never equal to _NOTHING)
            self.key, self.value = key, make()
        return self.value


@dataclass(eq=False)
class RunCaches:
    """A run's caches (see the module's docstring)."""

    stack: LastOf = field(default_factory=LastOf)     # active curves -> (stack, T per row, tube)
    lengths: LastOf = field(default_factory=LastOf)   # active curves -> their ExactLengths
    tube: tuple = None                                # (plan indices, the tube of all of them)
    rows: object = None                               # the last rows' Template, or None
