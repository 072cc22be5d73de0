"""Input discovery: files, folders (optionally recursive) and globs -> ordered STEP inputs.

Order is deterministic: inputs in the order given; inside a folder or glob, sorted by
relative path. A file named twice (by any spelling) is kept once, at its first place.
Each input gets a *relative name* (its path below the folder or glob base it was found
in; its bare name when given as a file) from which its output names are made.
"""

from __future__ import annotations

import glob
import os
from dataclasses import dataclass
from pathlib import Path, PurePosixPath

from ..errors import UsageError

__all__ = ["InputFile", "STEP_SUFFIXES", "find_inputs", "is_step_name"]

#: File name endings taken from folders and globs (case-insensitive).
STEP_SUFFIXES = (".stp", ".step")
_GLOB_CHARS = set("*?[")


@dataclass(frozen=True)
class InputFile:
    """One input: ``path`` (absolute, not resolved through links), ``relative`` (posix
    relative name with its suffix, e.g. ``'occt/screw.step'``), ``exists``."""

    path: str
    relative: str
    exists: bool = True

    @property
    def stem(self) -> str:
        """Relative name without the STEP suffix: ``'occt/screw'``."""
        p = PurePosixPath(self.relative)
        return str(p.with_suffix("")) if p.suffix.lower() in STEP_SUFFIXES else str(p)


def is_step_name(name: str) -> bool:
    return name.lower().endswith(STEP_SUFFIXES)


def find_inputs(inputs, recursive: bool = False) -> tuple[InputFile, ...]:
    """Expand ``inputs`` (paths or glob patterns) into ordered, de-duplicated inputs.

    A path that names nothing and is not a glob is kept with ``exists=False`` (the batch
    reports it as a failed file). Raises :class:`UsageError` when ``inputs`` is empty, a
    glob or folder yields no STEP file, or two inputs map to the same output name.
    """
    if isinstance(inputs, (str, os.PathLike)):
        inputs = [inputs]
    inputs = [str(i) for i in inputs]
    if not inputs:
        raise UsageError("no inputs given (expected STEP files, folders or globs)")
    found: list[InputFile] = []
    for item in inputs:
        found.extend(_expand(item, recursive))
    return _check_names(_dedupe(found))


def _expand(item: str, recursive: bool) -> list[InputFile]:
    path = Path(item)
    if path.is_dir():
        files = _folder_files(path, recursive)
        if not files:
            hint = "" if recursive else " (use --recursive for subfolders)"
            raise UsageError(f"folder {item} contains no *.stp/*.step files{hint}")
        return files
    if path.exists() or not (_GLOB_CHARS & set(item)):
        return [InputFile(os.path.abspath(item), path.name, path.is_file())]
    return _glob_files(item)


def _folder_files(folder: Path, recursive: bool) -> list[InputFile]:
    pattern = "**/*" if recursive else "*"
    hits = [p for p in folder.glob(pattern) if p.is_file() and is_step_name(p.name)]
    rel = sorted((p.relative_to(folder).as_posix(), p) for p in hits)
    return [InputFile(os.path.abspath(p), r) for r, p in rel]


def _glob_files(pattern: str) -> list[InputFile]:
    hits = [h for h in glob.glob(pattern, recursive=True) if os.path.isfile(h)]
    hits = [h for h in hits if is_step_name(h) or not _GLOB_CHARS & set(os.path.basename(pattern))]
    if not hits:
        raise UsageError(f"pattern {pattern!r} matches no STEP file")
    base = _glob_base(pattern)
    rel = sorted((Path(os.path.relpath(h, base)).as_posix(), h) for h in hits)
    return [InputFile(os.path.abspath(h), r) for r, h in rel]


def _glob_base(pattern: str) -> str:
    """The folder before the first component holding a wildcard."""
    parts = Path(pattern).parts
    fixed = []
    for part in parts[:-1]:
        if _GLOB_CHARS & set(part):
            break
        fixed.append(part)
    return os.path.join(*fixed) if fixed else "."


def _dedupe(found: list[InputFile]) -> list[InputFile]:
    seen, out = set(), []
    for f in found:
        key = os.path.realpath(f.path)
        if key not in seen:
            seen.add(key)
            out.append(f)
    return out


def _check_names(found: list[InputFile]) -> tuple[InputFile, ...]:
    owner: dict[str, str] = {}
    for f in found:
        key = f.stem.lower()
        if key in owner:
            raise UsageError(f"inputs {owner[key]} and {f.path} would both be written as "
                             f"{f.stem}.step; rename one or run them in separate batches")
        owner[key] = f.path
    return tuple(found)
