"""``write_step``: a wireframe to a STEP file, verified before it replaces the target.

1. every curve's exact NURBS is transferred by ``STEPCAFControl_Writer`` (XCAF
   document: names, colours, layers, one product per part) into a temporary file in the
   output directory;
2. the written text is checked (:func:`precheck`: finite reals -- the writer writes the
   text ``NAN``/``INF`` and still reports success);
3. the temporary file is re-read with :func:`read_step` (child process) and compared:
   same curve count, names, colours, layers and unit, geometry within
   ``TOL.verify`` x model diagonal at dense samples (reals are written with 16
   significant digits, ``_ocp_write.REAL_FORMAT``; docs/step-io.md);
4. only then ``os.replace`` onto the target. On any failure the temporary file is
   removed, an existing target is untouched, and :class:`WriteFailed` is raised.

Coordinates are written in ``unit`` (default: the wireframe's own unit; another unit
rescales by ``unit_mm`` ratios).
"""

from __future__ import annotations

import os
import time
from dataclasses import dataclass

import numpy as np

from ..errors import WireframeFairError, WriteFailed
from ..files import publish, temp_beside
from ..model.wireframe import Wireframe
from ..tolerances import TOL

__all__ = ["write_step", "VerifyReport", "schema_key"]

_UNIT_MM = {"mm": 1.0, "cm": 10.0, "m": 1000.0, "inch": 25.4, "foot": 304.8, "um": 1e-3,
            "km": 1e6, "mile": 1609344.0}
_SAMPLES = 33


@dataclass(frozen=True)
class VerifyReport:
    """What was written and how well it verified.

    curves : curves written and re-read; names_ok/attributes_ok : names, colours and
    layers equal after re-reading; max_difference : largest sample distance divided by
    the model diagonal; unit, schema : as written; seconds : write + verify time."""

    path: str
    curves: int
    verified: bool
    names_ok: bool
    attributes_ok: bool
    max_difference: float
    unit: str
    schema: str
    seconds: float
    #: the wireframe as re-read from the written file (``None`` without verification)
    reread: Wireframe | None = None


def schema_key(schema: str | None) -> str:
    """'AP203' | 'AP214' | 'AP242' for a schema name as read or requested."""
    s = (schema or "").upper()
    if "242" in s or "MANAGED_MODEL_BASED" in s:
        return "AP242"
    if "203" in s or "CONFIG_CONTROL" in s:
        return "AP203"
    return "AP214"


def _target_unit(wf: Wireframe, unit: str | None):
    """(unit name, mm per unit, coordinate scale factor)."""
    if unit is None or unit == wf.unit:
        name = wf.unit if wf.unit in _UNIT_MM else "mm"
        return name, _UNIT_MM[name], 1.0
    if unit not in _UNIT_MM:
        raise WriteFailed(f"unknown output unit {unit!r}; expected one of "
                          f"{', '.join(_UNIT_MM)}")
    if wf.unit_mm is None:
        raise WriteFailed(f"cannot convert to {unit!r}: the wireframe's unit is unknown")
    return unit, _UNIT_MM[unit], wf.unit_mm / _UNIT_MM[unit]


def _plain_parts(wf: Wireframe, scale: float) -> list:
    """[(part name, curve dicts)]: one product per run of consecutive curves of one part,
    so the re-read order is the wireframe's order (a part placed twice, as in an assembly
    read, becomes two products of that name)."""
    import itertools
    parts = []
    for name, run in itertools.groupby(wf.curves, key=lambda c: c.part or "wireframe"):
        parts.append((name, [{
            "name": c.name, "color": c.color, "layer": c.layer, "degree": c.geometry.degree,
            "knots": c.geometry.knots, "poles": c.geometry.poles * scale,
            "weights": c.geometry.weights, "domain": c.geometry.domain} for c in run]))
    return parts


def _ordered(wf: Wireframe) -> list:
    """Curves in the order they are written and read back: the wireframe's order."""
    return list(wf.curves)


def _compare(expected: list, got: Wireframe, scale: float) -> tuple[float, bool, bool]:
    if len(got.curves) != len(expected):
        raise WriteFailed(f"verification: re-read {len(got.curves)} curves, wrote "
                          f"{len(expected)}")
    diag = max(got.diagonal(), 1e-300)
    worst, names, attrs = 0.0, True, True
    for a, b in zip(expected, got.curves):
        u = np.linspace(*a.geometry.domain, _SAMPLES)
        v = np.linspace(*b.geometry.domain, _SAMPLES)
        d = np.linalg.norm(a.geometry(u) * scale - b.geometry(v), axis=1).max() / diag
        worst = max(worst, float(d))
        names &= a.name == b.name
        same_color = (a.color is None) == (b.color is None) and (
            a.color is None or np.allclose(a.color, b.color, atol=1e-6))
        # the OCCT writer strips blanks around layer names ('  0' -> '0')
        attrs &= bool(same_color and (a.layer or "").strip() == (b.layer or "").strip())
    return worst, names, attrs


def _verify(tmp: str, wf: Wireframe, unit: str, scale: float):
    from .precheck import precheck
    from .read import read_step
    try:
        precheck(tmp)
        got = read_step(tmp)
    except WireframeFairError as exc:
        raise WriteFailed(f"verification of the written file failed: {exc.message}") from exc
    if got.unit != unit:
        raise WriteFailed(f"verification: re-read unit {got.unit!r}, wrote {unit!r}")
    worst, names, attrs = _compare(_ordered(wf), got, scale)
    if not names:
        raise WriteFailed("verification: curve names differ after re-reading")
    if not attrs:
        raise WriteFailed("verification: colours or layers differ after re-reading")
    if not worst <= TOL.verify:
        raise WriteFailed(f"verification: geometry differs by {worst:.3g} x diagonal "
                          f"(limit {TOL.verify:g})")
    return worst, got


def _text_only(tmp: str) -> float:
    """Without verification the written text is still checked (finite reals)."""
    from .precheck import precheck
    try:
        precheck(tmp)
    except WireframeFairError as exc:
        raise WriteFailed(f"the written file is not valid STEP: {exc.message}") from exc
    return float("nan")


def _temp_in(directory: str, path: str) -> str:
    if not os.path.isdir(directory):
        raise WriteFailed("output directory does not exist", path=path)
    try:
        fd, tmp = temp_beside(path)
    except OSError as exc:
        raise WriteFailed(f"output directory not writable: {exc.strerror}", path=path) from exc
    os.close(fd)
    return tmp


def write_step(wireframe: Wireframe, path, *, schema: str | None = None,
               unit: str | None = None, verify: bool = True) -> VerifyReport:
    """Write ``wireframe`` to ``path`` (see module doc); returns a :class:`VerifyReport`.

    schema : 'AP214' | 'AP242' | 'AP203' (default: as read); unit : output length unit
    (default: the wireframe's). Raises :class:`WriteFailed`."""
    from ._ocp_write import STEP_SCHEMA, write_plain
    t0 = time.perf_counter()
    path = os.fspath(path)
    if not wireframe.curves:
        raise WriteFailed("nothing to write: the wireframe has no curves", path=path)
    if os.path.isdir(path):
        raise WriteFailed("output path is a directory", path=path)
    key = schema_key(schema if schema is not None else wireframe.schema)
    unit_name, unit_mm, scale = _target_unit(wireframe, unit)
    tmp = _temp_in(os.path.dirname(os.path.abspath(path)), path)
    try:
        try:
            write_plain(_plain_parts(wireframe, scale), tmp, unit_name, unit_mm,
                        STEP_SCHEMA[key])
        except (RuntimeError, ValueError) as exc:
            raise WriteFailed(f"STEP writer failed: {exc}", path=path) from exc
        except OSError as exc:  # a full disk (ENOSPC), a file size limit (EFBIG), EROFS...
            raise WriteFailed(f"cannot write: {exc.strerror or exc}", path=path) from exc
        worst, reread = _verify(tmp, wireframe, unit_name, scale) if verify else (_text_only(tmp), None)
        publish(tmp, path)
    except WriteFailed as exc:
        exc.path = exc.path or path
        raise
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)
    return VerifyReport(path, len(wireframe.curves), verify, verify, verify, worst, unit_name,
                        key, time.perf_counter() - t0, reread)
