"""Output files: written whole or not at all, with the mode any new file would get.

Every output (STEP, report, page, glTF scene, batch records) is written to a temporary
file in the target's folder and moved over the target with ``os.replace``, so a reader
sees the old file or the complete new one, never a partial one. ``tempfile.mkstemp``
creates its file ``0600``; the finished file gets ``0666 & ~umask`` instead, as
``open(path, "w")`` would give it, so outputs are shared as a designer expects."""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

__all__ = ["temp_beside", "publish", "write_bytes_atomic"]


def _mode() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return 0o666 & ~mask


def temp_beside(path) -> tuple[int, str]:
    """``(fd, name)`` of a new temporary file in ``path``'s folder (``OSError`` if the
    folder is missing or not writable)."""
    path = Path(path)
    return tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)


def publish(tmp, path) -> None:
    """Give the finished temporary file ``tmp`` the usual mode and move it onto ``path``."""
    os.chmod(tmp, _mode())
    os.replace(tmp, path)


def write_bytes_atomic(data: bytes, path) -> Path:
    """Write ``data`` to ``path`` via :func:`temp_beside` and :func:`publish`. Raises
    ``OSError`` after removing the temporary file."""
    path = Path(path)
    fd, tmp = temp_beside(path)
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        publish(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
    return path
