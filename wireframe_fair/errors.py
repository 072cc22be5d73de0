"""One small exception hierarchy; every error knows its command-line exit code.

=====  ==========================  ===============================================
code   exception                   meaning
=====  ==========================  ===============================================
0      --                          success
2      :class:`UsageError`         bad command line or option value
3      :class:`UnreadableInput`    file missing, not a file, empty, not STEP, parse
                                   failure, reader crash or time/memory limit
4      :class:`InvalidInput`       STEP read, but curves were lost or are invalid
5      :class:`WriteFailed`        output could not be written or did not verify
6      :class:`FairingFailed`      the flow blew up or constraints cannot be met
7      --                          batch: at least one file failed
8      :class:`CheckFailed`        ``check``: a sample case is out of its bounds
130    --                          interrupted (Ctrl-C)
=====  ==========================  ===============================================
"""

from __future__ import annotations

__all__ = [
    "WireframeFairError",
    "UsageError",
    "UnreadableInput",
    "InvalidInput",
    "WriteFailed",
    "FairingFailed",
    "FlowBlowUp",
    "ConstraintError",
    "CheckFailed",
    "EXIT_OK",
    "EXIT_BATCH_FAILED",
    "EXIT_INTERRUPTED",
]

EXIT_OK = 0
EXIT_BATCH_FAILED = 7
EXIT_INTERRUPTED = 130


class WireframeFairError(Exception):
    """Base class. ``path`` names the file concerned (if any)."""

    exit_code = 1

    def __init__(self, message: str, path: str | None = None):
        super().__init__(message)
        self.message = message
        self.path = None if path is None else str(path)

    def one_line(self) -> str:
        """The error as one line, naming the file first, as the CLI prints it."""
        text = " ".join(self.message.split())
        return f"{self.path}: {text}" if self.path else text


class UsageError(WireframeFairError, ValueError):
    exit_code = 2


class UnreadableInput(WireframeFairError):
    exit_code = 3


class InvalidInput(WireframeFairError):
    exit_code = 4


class WriteFailed(WireframeFairError):
    exit_code = 5


class FairingFailed(WireframeFairError):
    exit_code = 6


class FlowBlowUp(FairingFailed, FloatingPointError):
    """A flow produced non-finite or exploding geometry, or its step size collapsed."""


class ConstraintError(FairingFailed):
    """Constraints are inconsistent or cannot be met (says which and why)."""


class CheckFailed(WireframeFairError):
    exit_code = 8
