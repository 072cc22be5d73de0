"""Progress: of one file's run (:class:`Phase`) and of a batch (:class:`ProgressEvent`,
with two renderers for the command).

A run calls its ``phase`` callback with a :class:`Phase` as it enters each part of the
work and as it finishes each item of a part that has items (the faired curves' starts,
the retouches), so a command can show where a long run is.

A batch:

The library emits :class:`ProgressEvent` values to a callback (``kind`` is ``'start'``,
``'file'`` -- one file finished, skipped or failed -- or ``'end'``); it never prints.
Renderers turn events into text on a stream:

* :class:`BarRenderer` -- a one-line bar redrawn in place (for a TTY):
  ``[#####-----] 12/60  ok 10  failed 2  skipped 0  0.82 files/s  ETA 58s``;
* :class:`LogRenderer` -- one plain line per finished file (for logs and CI);
  ``verbose`` adds the metrics and worker memory.

Rate and ETA count only files a worker finished (``worked``; not those skipped as up to
date nor missing inputs): ``rate = worked / elapsed``, ``eta = (total - done) / rate``.
"""

from __future__ import annotations

from dataclasses import dataclass

__all__ = ["Phase", "PHASES", "silent", "ProgressEvent", "BarRenderer", "LogRenderer",
           "make_renderer", "format_seconds"]

#: the parts of one file's run, in order, with what a command says of them
PHASES = {"read": "reading", "start": "fitting the faired curves", "flow": "flowing",
          "finish": "finishing: projection and retouches", "write": "writing",
          "measure": "measuring the written file", "report": "writing the reports"}


@dataclass(frozen=True)
class Phase:
    """Where one file's run is: ``name`` a key of :data:`PHASES`; ``done`` of ``total``
    items (0 of 0 for a part without items)."""

    name: str
    done: int = 0
    total: int = 0

    @property
    def text(self) -> str:
        items = f" {self.done}/{self.total}" if self.total else ""
        return PHASES.get(self.name, self.name) + items


def silent(phase: Phase) -> None:
    """The ``phase`` callback of a run nobody watches."""


@dataclass(frozen=True)
class ProgressEvent:
    kind: str
    total: int
    done: int
    ok: int
    failed: int
    skipped: int
    elapsed: float
    worked: int = 0
    entry: dict | None = None

    @property
    def rate(self) -> float | None:
        """Worked files per second, ``None`` before the first one."""
        return self.worked / self.elapsed if self.worked and self.elapsed > 0 else None

    @property
    def eta(self) -> float | None:
        """Seconds left at the current rate (``None`` while unknown)."""
        r = self.rate
        return (self.total - self.done) / r if r else None


def format_seconds(s: float | None) -> str:
    if s is None:
        return "?"
    s = int(round(s))
    if s < 60:
        return f"{s}s"
    m, s = divmod(s, 60)
    return f"{m}m{s:02d}s" if m < 60 else f"{m // 60}h{m % 60:02d}m"


def _counts(ev: ProgressEvent) -> str:
    rate = f"{ev.rate:.2f} files/s" if ev.rate else "- files/s"
    return (f"{ev.done}/{ev.total}  ok {ev.ok}  failed {ev.failed}  skipped {ev.skipped}  "
            f"{rate}  ETA {format_seconds(ev.eta)}")


class BarRenderer:
    """One line redrawn with ``\\r``; finished with a newline at ``'end'``."""

    def __init__(self, stream, width: int = 24):
        self.stream, self.width = stream, width

    def __call__(self, ev: ProgressEvent) -> None:
        filled = int(self.width * ev.done / ev.total) if ev.total else self.width
        bar = "#" * filled + "-" * (self.width - filled)
        self.stream.write(f"\r[{bar}] {_counts(ev)}\x1b[K")
        if ev.kind == "end":
            self.stream.write("\n")
        self.stream.flush()


class LogRenderer:
    """Plain lines: ``[3/60] ok      occt/screw.stp  1.4 s  (0.7 files/s, ETA 1m20s)``."""

    def __init__(self, stream, verbose: bool = False):
        self.stream, self.verbose = stream, verbose

    def __call__(self, ev: ProgressEvent) -> None:
        if ev.kind == "start":
            self.stream.write(f"batch: {ev.total} files\n")
        elif ev.kind == "file" and ev.entry is not None:
            self.stream.write(self._line(ev) + "\n")
        elif ev.kind == "end":
            self.stream.write(f"batch: done in {ev.elapsed:.1f} s: {_counts(ev)}\n")
        self.stream.flush()

    def _line(self, ev: ProgressEvent) -> str:
        e = ev.entry
        secs = f"{e['seconds']:.1f} s" if e.get("seconds") else ""
        text = f"[{ev.done}/{ev.total}] {e['status']:<7} {e['relative']}  {secs}"
        note = e.get("error") or e.get("reason")
        if note:
            text += f"  -- {note}"
        if self.verbose and e["status"] == "ok":
            text += (f"  curves={e.get('curves')} joins={e.get('g1_joins')}"
                     f" max_dev={e.get('max_deviation')} rss={e.get('peak_rss_mb')}MB")
        rate = f"{ev.rate:.2f} files/s" if ev.rate else "-"
        return text + f"  ({rate}, ETA {format_seconds(ev.eta)})"


def make_renderer(stream, *, quiet: bool = False, verbose: bool = False, tty=None):
    """The renderer the command uses: none when quiet, a bar on a TTY (unless verbose),
    plain lines otherwise."""
    if quiet:
        return None
    is_tty = stream.isatty() if tty is None else tty
    if is_tty and not verbose:
        return BarRenderer(stream)
    return LogRenderer(stream, verbose=verbose)
