"""Cheap checks of a STEP file before Open CASCADE sees it (pure Python, regex tokenizer).

OCCT crashes (segfault) on some inputs and silently drops or rewrites others
(../shared/docs/step-io.md). :func:`precheck` rejects what must never reach OCCT and
collects the facts the reader needs to account for every curve afterwards:

* envelope: ``ISO-10303-21;`` first (after BOM, whitespace and comments), a ``HEADER``
  and a ``DATA`` section (keywords case-insensitive), ``END-ISO-10303-21;`` last;
* text: no NUL or control bytes, not IGES; UTF-8 (ISO 10303-21 ed. 3), else strings in
  a code page given or detected (:mod:`.encoding`); well-formed ``\\X\\``,
  ``\\X2\\``/``\\X4\\`` string escapes;
* the instance graph of the DATA section: no dangling reference, no reference cycle
  (a self-referencing entity crashes the OCCT transfer), finite reals (``1.E400``),
  VECTOR magnitudes within OCCT's infinity;
* curve entities counted by type (complex instances by their leading curve type), and
  the knots of every ``B_SPLINE_CURVE_WITH_KNOTS`` parsed as written.

Every failure raises :class:`~wireframe_fair.errors.UnreadableInput` with a one-line
message naming the problem and the entity ids. Invalid B-spline curves (decreasing
knots, multiplicities not adding up) are not fatal here: they are returned in
:attr:`PrecheckInfo.invalid_curves` and the reader decides.
"""

from __future__ import annotations

import math
import os
import re
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np

from ..errors import UnreadableInput
from .encoding import (OCCT_MAX_STRING, TextEncoding, TextError, decode_step_bytes,
                       literal_bytes)

__all__ = ["PrecheckInfo", "precheck", "CURVE_TYPES", "decode_step_string"]

#: Curve-like entity types counted in the file (3-D and 2-D alike; the text cannot tell).
CURVE_TYPES = (
    "B_SPLINE_CURVE_WITH_KNOTS", "BEZIER_CURVE", "UNIFORM_CURVE", "QUASI_UNIFORM_CURVE",
    "RATIONAL_B_SPLINE_CURVE", "LINE", "CIRCLE", "ELLIPSE", "PARABOLA", "HYPERBOLA",
    "POLYLINE", "TRIMMED_CURVE", "COMPOSITE_CURVE", "COMPOSITE_CURVE_SEGMENT",
    "OFFSET_CURVE_3D", "SURFACE_CURVE", "SEAM_CURVE", "INTERSECTION_CURVE", "PCURVE",
    "EDGE_CURVE", "ORIENTED_EDGE", "GEOMETRIC_CURVE_SET", "GEOMETRIC_SET",
)
_BSPLINE_PARTS = ("B_SPLINE_CURVE_WITH_KNOTS", "BEZIER_CURVE", "UNIFORM_CURVE",
                  "QUASI_UNIFORM_CURVE")

_STRING_OR_COMMENT = re.compile(r"'(?:[^']|'')*'|/\*.*?\*/", re.S)
_ENTITY = re.compile(r"#(\d+)\s*=\s*(.*?);", re.S)
_REF = re.compile(r"#(\d+)")
_TYPE = re.compile(r"([A-Za-z_][A-Za-z0-9_]*)\s*\(")
_BIG_EXP = re.compile(r"[eE]\+?\d{3,}")
_REAL_BEFORE = re.compile(r"[-+]?[0-9.]*$")
_DIGITS_TO_0 = str.maketrans("123456789", "000000000")
_LONG_NUMBER = re.compile(r"[-+]?\d{300,}\.?\d*(?:[eE][-+]?\d+)?")
_VECTOR = re.compile(r"VECTOR\s*\(\s*''\s*,\s*#\d+\s*,\s*([-+0-9.eE]+)\s*\)", re.I)
#: OCCT's Precision::Infinite(): a VECTOR longer than this is no geometry, and on one in a
#: pcurve's line (a magnitude of 1e200) the OCCT reader never returns.
OCCT_INFINITE = 2e100
_NONFINITE = re.compile(r"(?<![A-Za-z0-9_.'])(?:NAN|INF|INFINITY)(?![A-Za-z0-9_(.])", re.I)
_NUMLIST = re.compile(r"\(\s*([-+0-9.eE][-+0-9.eE,\s]*)\)")
_BSPLINE_HEAD = re.compile(r"B_SPLINE_CURVE(?:_WITH_KNOTS)?\s*\(\s*(?:''\s*,\s*)?(\d+)\s*,"
                           r"\s*\(([^)]*)\)")
_ESCAPE = re.compile(r"\\(X2|X4)\\([0-9A-Fa-f]*)\\X0\\|\\X\\([0-9A-Fa-f]{2})|\\S\\(.)|\\P.\\",
                     re.S)


@dataclass(frozen=True)
class PrecheckInfo:
    """What the precheck found.

    schema : FILE_SCHEMA text ('' if empty); n_entities : instances in DATA;
    ids : entity ids in file order (OCCT's model numbering follows it: index ``i`` is
    ``ids[i - 1]``); types : leading type of each instance (file order);
    curve_counts : {type: count} over :data:`CURVE_TYPES`; curve_ids : {type: ids};
    curve_set_items : ids of entities referenced as items of GEOMETRIC_(CURVE_)SETs;
    invalid_curves : {id: reason} for B-spline curves invalid as written;
    seconds : time spent; refs : referenced ids of each instance (file order).
    """

    path: str
    schema: str
    n_entities: int
    ids: tuple[int, ...]
    types: tuple[str, ...]
    curve_counts: dict = field(default_factory=dict)
    curve_ids: dict = field(default_factory=dict)
    curve_set_items: tuple[int, ...] = ()
    invalid_curves: dict = field(default_factory=dict)
    seconds: float = 0.0
    refs: tuple = ()
    encoding: TextEncoding = TextEncoding("ascii", "ascii")
    #: the text as decoded (strings in Python str), for an escaped copy for OCCT
    text: str = field(default="", repr=False, compare=False)

    @cached_property
    def positions(self) -> dict:
        """``{entity id: its index in file order}`` (a lookup per curve, not a scan)."""
        return {i: k for k, i in enumerate(self.ids)}

    def reachable(self, seeds) -> set:
        """Ids reachable from ``seeds`` (included) along references."""
        pos = self.positions
        seen, stack = set(), [i for i in seeds if i in pos]
        while stack:
            i = stack.pop()
            if i in seen:
                continue
            seen.add(i)
            stack.extend(r for r in self.refs[pos[i]] if r not in seen)
        return seen

    def type_of(self, entity_id: int) -> str | None:
        k = self.positions.get(entity_id)
        return None if k is None else self.types[k]


def _fail(path, message):
    raise UnreadableInput(message, path=str(path))


def _ids_text(ids, limit=8) -> str:
    ids = sorted(ids)
    text = ", ".join(f"#{i}" for i in ids[:limit])
    return text + (f" (+{len(ids) - limit} more)" if len(ids) > limit else "")


def _read_text(path, codepage=None):
    """(text, TextEncoding) of the file: UTF-8, ``codepage``, or a detected code page for
    strings holding 8-bit bytes (:mod:`.encoding`); BOM dropped."""
    if not os.path.exists(path):
        _fail(path, "file not found")
    if os.path.isdir(path):
        _fail(path, "is a directory, not a STEP file")
    if not os.path.isfile(path):
        _fail(path, "not a regular file")
    try:
        with open(path, "rb") as fh:
            raw = fh.read()
    except OSError as exc:
        _fail(path, f"cannot be read: {exc.strerror}")
    if not raw.strip():
        _fail(path, f"empty file ({len(raw)} bytes)")
    try:
        return decode_step_bytes(raw, codepage)
    except TextError as exc:
        _fail(path, str(exc))


def _strip_comments(text: str) -> str:
    return re.sub(r"/\*.*?\*/", " ", text, flags=re.S)


def _envelope(path, text: str):
    """Split into (header, data) after checking the Part 21 envelope."""
    head = _strip_comments(text[:4096]).lstrip()
    if not head.upper().startswith("ISO-10303-21;"):
        first = head[:40].splitlines()[0] if head else ""
        _fail(path, f"not a STEP file: expected 'ISO-10303-21;' first, found {first!r}")
    tail = _strip_comments(text[-4096:]).rstrip()
    if not tail.upper().endswith("END-ISO-10303-21;"):
        _fail(path, "truncated or not a STEP file: 'END-ISO-10303-21;' trailer missing")
    upper = text.upper()
    m_head = re.search(r"\bHEADER\s*;", upper)
    m_data = re.search(r"\bDATA\s*(\([^)]*\))?\s*;", upper)
    if m_head is None or m_data is None:
        _fail(path, f"no {'HEADER' if m_head is None else 'DATA'} section")
    end = upper.rfind("ENDSEC")
    if end < m_data.end():
        _fail(path, "DATA section has no ENDSEC (truncated file)")
    return text[m_head.end():m_data.start()], text[m_data.end():end]


def decode_step_string(s: str) -> str:
    """Decode a STEP string literal body (without quotes): ``''``, ``\\X\\hh`` (ISO 8859-1),
    ``\\X2\\hhhh...\\X0\\`` (UCS-2), ``\\X4\\hhhhhhhh...\\X0\\`` (UCS-4), ``\\S\\c``.
    Raises ValueError on a malformed escape."""
    def one(m):
        if m.group(1):
            width = 4 if m.group(1) == "X2" else 8
            hexs = m.group(2)
            if len(hexs) % width:
                raise ValueError(f"\\{m.group(1)}\\ escape with {len(hexs)} hex digits, "
                                 f"not a multiple of {width}")
            return "".join(chr(int(hexs[i:i + width], 16)) for i in range(0, len(hexs), width))
        if m.group(3):
            return chr(int(m.group(3), 16))
        if m.group(4):
            return chr(ord(m.group(4)) + 128)
        return ""
    out = _ESCAPE.sub(one, s.replace("''", "'"))
    if re.search(r"\\X[24]\\", out):
        raise ValueError("unterminated \\X2\\/\\X4\\ escape (missing \\X0\\)")
    return out


def _check_strings(path, strings, encoding):
    for s in strings:
        if len(s) > OCCT_MAX_STRING // 4 and literal_bytes(s, encoding) > OCCT_MAX_STRING:
            _fail(path, f"a string of {literal_bytes(s, encoding)} bytes ({s[:24]!r}...): "
                        f"OCCT's STEP reader takes at most {OCCT_MAX_STRING}")
        if "\\X" not in s:
            continue
        try:
            decode_step_string(s[1:-1])
        except ValueError as exc:
            _fail(path, f"bad STEP string encoding in {s[:40]!r}: {exc}")


def _mask(text: str):
    """Replace strings by ``''`` and drop comments; return (clean text, strings)."""
    strings = []

    def repl(m):
        tok = m.group(0)
        if tok[0] == "'":
            strings.append(tok)
            return "''"
        return " "
    return _STRING_OR_COMMENT.sub(repl, text), strings


def _entities(path, data: str):
    ids, bodies, starts = [], [], []
    for m in _ENTITY.finditer(data):
        ids.append(int(m.group(1)))
        bodies.append(m.group(2))
        starts.append(m.start())
    if not ids:
        _fail(path, "DATA section has no entity instances")
    if len(set(ids)) != len(ids):
        seen, dup = set(), set()
        for i in ids:
            (dup if i in seen else seen).add(i)
        _fail(path, f"entity id defined twice: {_ids_text(dup)}")
    return ids, bodies, starts


def _leading_type(body: str) -> str:
    b = body.lstrip()
    if b.startswith("("):  # complex instance: pick a curve part if there is one
        parts = [t.upper() for t in _TYPE.findall(b)]
        for t in _BSPLINE_PARTS:
            if t in parts:
                return "B_SPLINE_CURVE_WITH_KNOTS" if t == "B_SPLINE_CURVE_WITH_KNOTS" else t
        return parts[0] if parts else "?"
    m = _TYPE.match(b)
    return m.group(1).upper() if m else "?"


def _check_reals(path, data, ids, starts):
    """Reals that overflow (exponents of 3+ digits and mantissas of 300+ digits are
    parsed: OCCT turns them into inf and may never return), NAN/INF words, and VECTOR
    magnitudes beyond OCCT's infinity."""
    import bisect

    def owner(pos):  # the id of the entity whose text holds position ``pos``
        return ids[max(0, bisect.bisect_right(starts, pos) - 1)]

    bad = []
    for m in _BIG_EXP.finditer(data):
        mant = _REAL_BEFORE.search(data, max(0, m.start() - 40), m.start()).group(0)
        tok = mant + m.group(0)
        try:
            finite = math.isfinite(float(tok))
        except ValueError:
            continue
        if not finite:
            bad.append((owner(m.start()), tok))
    long_runs = "0" * 300 in data.translate(_DIGITS_TO_0)  # fast test before the regex
    for m in (_LONG_NUMBER.finditer(data) if long_runs else ()):  # 1e309 in digits: inf
        try:
            finite = math.isfinite(float(m.group(0)))
        except ValueError:
            continue
        if not finite:
            bad.append((owner(m.start()),
                        m.group(0)[:12] + f"...({len(m.group(0))} characters)"))
    for m in _NONFINITE.finditer(data):
        bad.append((owner(m.start()), m.group(0)))
    if bad:
        _fail(path, f"non-finite real {bad[0][1]!r} in {_ids_text([i for i, _ in bad])}")
    for m in _VECTOR.finditer(data):
        try:
            magnitude = abs(float(m.group(1)))
        except ValueError:
            continue
        if magnitude > OCCT_INFINITE:
            bad.append((owner(m.start()), m.group(1)))
    if bad:
        _fail(path, f"VECTOR magnitude {bad[0][1]} in {_ids_text([i for i, _ in bad])} is "
                    f"beyond OCCT's infinity ({OCCT_INFINITE:g})")


def _check_graph(path, ids, bodies):
    """Dangling references and cycles (strongly connected components, scipy)."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    index = {i: k for k, i in enumerate(ids)}
    rows, cols, dangling, refs = [], [], set(), []
    for k, b in enumerate(bodies):
        mine = tuple(int(r) for r in _REF.findall(b))
        refs.append(mine)
        for r in mine:
            j = index.get(r)
            if j is None:
                dangling.add((ids[k], r))
            else:
                rows.append(k)
                cols.append(j)
    if dangling:
        refs = sorted({r for _, r in dangling})
        owners = sorted({o for o, _ in dangling})
        _fail(path, f"dangling reference to undefined entity {_ids_text(refs)} "
                    f"(from {_ids_text(owners)})")
    rows, cols = np.asarray(rows, np.int64), np.asarray(cols, np.int64)
    selfref = rows[rows == cols]
    if selfref.size:
        _fail(path, f"self-referencing entity {_ids_text({ids[k] for k in selfref})}")
    n = len(ids)
    g = coo_matrix((np.ones(rows.size), (rows, cols)), shape=(n, n)).tocsr()
    ncomp, labels = connected_components(g, directed=True, connection="strong")
    if ncomp < n:
        sizes = np.bincount(labels)
        members = np.flatnonzero(sizes[labels] > 1)
        _fail(path, f"reference cycle among entities {_ids_text({ids[k] for k in members})}")
    return tuple(refs)


def _bspline_problem(body: str) -> str | None:
    """Why a B_SPLINE_CURVE_WITH_KNOTS body is invalid as written, or None."""
    head = _BSPLINE_HEAD.search(body)
    at = body.upper().find("B_SPLINE_CURVE_WITH_KNOTS")
    if head is None or at < 0:
        return None  # not parseable here; OCCT's checks will speak
    degree, n_poles = int(head.group(1)), len(_REF.findall(head.group(2)))
    rest = body[at:] if body.lstrip().startswith("(") else body[head.end():]
    lists = _NUMLIST.findall(rest)
    if len(lists) < 2:
        return "knot lists not found"
    try:
        mults = [int(float(x)) for x in lists[0].split(",")]
        knots = np.array([float(x) for x in lists[1].split(",")])
    except ValueError:
        return "knot lists not numeric"
    if len(mults) != len(knots):
        return f"{len(mults)} multiplicities for {len(knots)} knots"
    if np.any(np.diff(knots) <= 0):
        k = int(np.flatnonzero(np.diff(knots) <= 0)[0])
        return f"knots not increasing: knot[{k}]={knots[k]:g} >= knot[{k + 1}]={knots[k + 1]:g}"
    if min(mults) < 1 or max(mults) > degree + 1:
        return f"knot multiplicity outside 1..{degree + 1}: {mults}"
    if sum(mults) != n_poles + degree + 1:
        return (f"multiplicities sum to {sum(mults)}, expected poles + degree + 1 = "
                f"{n_poles} + {degree} + 1 = {n_poles + degree + 1}")
    return None


def _curve_facts(ids, types, bodies):
    counts, by_type, items, invalid = {}, {}, [], {}
    wanted = set(CURVE_TYPES)
    for i, t, b in zip(ids, types, bodies):
        if t not in wanted:
            continue
        counts[t] = counts.get(t, 0) + 1
        by_type.setdefault(t, []).append(i)
        if t == "B_SPLINE_CURVE_WITH_KNOTS":
            why = _bspline_problem(b)
            if why:
                invalid[i] = why
        elif t in ("GEOMETRIC_CURVE_SET", "GEOMETRIC_SET"):
            items.extend(int(r) for r in _REF.findall(b))
    return counts, {t: tuple(v) for t, v in by_type.items()}, tuple(items), invalid


def _schema(header: str) -> str:
    m = re.search(r"FILE_SCHEMA\s*\(\s*\(\s*'((?:[^']|'')*)'", header, re.I)
    return " ".join(m.group(1).split()) if m else ""


def precheck(path, codepage: str | None = None) -> PrecheckInfo:
    """Check ``path`` cheaply and return what was found (see module doc); ``codepage``
    decodes strings with 8-bit bytes (default: UTF-8, else detected, :mod:`.encoding`).

    Raises :class:`UnreadableInput` naming the problem and the entity ids."""
    import time
    t0 = time.perf_counter()
    path = os.fspath(path)
    full, encoding = _read_text(path, codepage)
    text = full.lstrip("\ufeff")
    header, data = _envelope(path, text)
    data, strings = _mask(data)
    _check_strings(path, strings, encoding)
    ids, bodies, starts = _entities(path, data)
    _check_reals(path, data, ids, starts)
    refs = _check_graph(path, ids, bodies)
    types = [_leading_type(b) for b in bodies]
    counts, by_type, items, invalid = _curve_facts(ids, types, bodies)
    return PrecheckInfo(path, _schema(header), len(ids), tuple(ids), tuple(types), counts,
                        by_type, items, invalid, time.perf_counter() - t0, refs, encoding,
                        text if encoding.eight_bit else "")
