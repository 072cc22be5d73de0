"""The text encoding of a STEP file: UTF-8, a code page given by the user, or detected.

ISO 10303-21 ed. 3 files are UTF-8 (ASCII with ``\\X2\\...\\X0\\`` escapes in practice), but
many CAD systems write names as raw 8-bit bytes in their local code page (Windows-1250/
1251/1252, Shift-JIS, GB 2312/GBK, EUC-KR). :func:`decode_step_bytes` turns the file into
text:

* ``codepage`` given (``--codepage``): the strings are decoded with it (strict);
* else UTF-8 if the bytes are valid UTF-8;
* else every string holding 8-bit bytes is decoded with each candidate of
  :data:`DETECT_ORDER`; candidates that fail are out, the others are scored by how
  plausible their text is (letters of one script per word, sensible letter case, no
  control characters, few symbols; see :func:`plausibility`), and the best one is used.
  :class:`TextEncoding` says which, how sure (``certain``/``high``/``low``) and the
  runner-up, for the reader's problems list.

8-bit bytes are accepted only inside strings and comments (names, descriptions); what is
not text at all (NUL bytes, an IGES file, 8-bit bytes in the entity syntax) is refused with
its own message. :func:`escape_step_text` writes non-ASCII characters of string literals
back as STEP's own ``\\X2\\``/``\\X4\\`` escapes, so written files are pure ASCII.
"""

from __future__ import annotations

import bisect
import codecs
import re
import unicodedata
from dataclasses import dataclass

__all__ = ["TextEncoding", "decode_step_bytes", "escape_step_text", "normalize_codepage",
           "occt_codepage", "DETECT_ORDER", "plausibility", "TextError", "OCCT_MAX_STRING",
           "literal_bytes"]

#: candidates tried after UTF-8, in this order (the first wins a tie)
DETECT_ORDER = ("iso8859-1", "cp1252", "cp1250", "cp1251", "shift_jis", "cp932", "gbk",
                "euc_kr", "cp949")

#: Python codec name -> OCCT ``read.step.codepage`` value (``Resource_FormatType``; an int
#: where the 7.9 static has no name for it: GBK = 25). Code pages not here are read by
#: giving OCCT a copy whose strings are already in ``\\X2\\`` escapes.
_OCCT = {"utf-8": "UTF8", "shift_jis": "SJIS", "euc_jp": "EUC", "gb2312": "GB", "gbk": 25,
         "cp850": "CP850", **{f"cp125{i}": f"CP125{i}" for i in range(9)},
         **{f"iso8859-{i}": f"iso8859-{i}" for i in range(1, 10)}}

_TOKEN = re.compile(rb"'(?:[^']|'')*'|/\*.*?\*/", re.S)
_HIGH = re.compile(rb"[\x80-\xff]+")
_STR_OR_COMMENT = re.compile(r"'(?:[^']|'')*'|/\*.*?\*/", re.S)
_NON_ASCII = re.compile(r"[^\x00-\x7f]+")
_WORD = re.compile(r"[^\W\d_]+|[^\w\s]", re.U)
#: non-ASCII symbols common in engineering names: no penalty
_COMMON_SYMBOLS = set("°±×÷µ²³¹§·–—„“”‘’«»€№")


class TextError(ValueError):
    """Why the bytes are not STEP text (the precheck turns it into UnreadableInput)."""


@dataclass(frozen=True)
class TextEncoding:
    """How the file's text was decoded.

    name : Python codec ('ascii' if there is no 8-bit byte); source : 'ascii' | 'utf-8' |
    'option' | 'detected'; confidence : 'certain' | 'high' | 'low'; strings : string
    literals holding 8-bit bytes; runner_up : the next candidate and its score, if any;
    score : the winner's plausibility; occt : the ``read.step.codepage`` value (None when
    OCCT has no such code page and reads an escaped copy instead)."""

    name: str
    source: str
    confidence: str = "certain"
    strings: int = 0
    score: float = 0.0
    runner_up: tuple | None = None
    occt: str | int | None = "UTF8"

    @property
    def eight_bit(self) -> bool:
        """True when the file's strings hold raw 8-bit bytes in a non-UTF-8 code page."""
        return self.source in ("option", "detected") and self.strings > 0

    def note(self) -> str | None:
        """One line for the problems list, or None when nothing needs saying."""
        if not self.eight_bit:
            return None
        if self.source == "option":
            return (f"text encoding: {self.strings} string(s) with 8-bit bytes decoded as "
                    f"{self.name} (--codepage)")
        other = (f"; next best {self.runner_up[0]} scored {self.runner_up[1]:.1f}"
                 if self.runner_up else "; no other code page decodes them")
        return (f"text encoding: {self.strings} string(s) with 8-bit bytes, not UTF-8; "
                f"decoded as {self.name} (detected, confidence {self.confidence}: score "
                f"{self.score:.1f}{other}); give --codepage NAME to override")


def normalize_codepage(name: str) -> str:
    """The Python codec name of a code page given by the user ('windows-1251', 'latin-1',
    'sjis', 'cp1251' ...); raises ValueError for an unknown or non-ASCII-compatible one."""
    text = str(name).strip().lower()
    aliases = {"sjis": "shift_jis", "shift-jis": "shift_jis", "gb": "gb2312",
               "euc": "euc_jp", "utf8": "utf-8", "ansi": "cp1252"}
    text = aliases.get(text, text)
    if text.startswith("windows-"):
        text = "cp" + text[len("windows-"):]
    try:
        canonical = codecs.lookup(text).name
    except LookupError:
        raise ValueError(f"unknown code page {name!r} (e.g. cp1251, windows-1252, latin-1, "
                         f"shift_jis, gbk, euc-kr, utf-8)") from None
    probe = bytes(range(0x20, 0x7f))
    try:
        ok = probe.decode(canonical) == probe.decode("ascii")
    except (UnicodeDecodeError, LookupError, TypeError):
        ok = False
    if not ok:
        raise ValueError(f"code page {name!r} is not ASCII-compatible; STEP syntax is ASCII")
    return canonical


def occt_codepage(name: str):
    """OCCT's ``read.step.codepage`` value for a Python codec name, or None."""
    return _OCCT.get(name)


def _script(ch: str) -> str:
    if ch.isascii():
        return "LATIN"
    word = unicodedata.name(ch, "?").split(" ")[0]
    if word in ("CJK", "HIRAGANA", "KATAKANA", "KATAKANA-HIRAGANA", "IDEOGRAPHIC"):
        return "CJK"
    return word


def _word_score(word: str) -> float:
    non = [c for c in word if not c.isascii()]
    if not non:
        return 0.0
    if len(word) == 1 and not word.isalpha():
        cat = unicodedata.category(word)
        if cat[0] == "C":
            return -6.0  # C1 controls, unassigned, private use: not text
        return -0.2 if word in _COMMON_SYMBOLS else -2.0
    scripts = {_script(c) for c in word}
    if len(scripts) > 1:
        return -3.0 * len(non)  # one word, two scripts: a wrong code page
    script = scripts.pop()
    if script == "HALFWIDTH":
        return -1.0 * len(non)
    if script in ("CJK", "HANGUL"):
        return 2.0 * len(non)  # two bytes each
    if script == "LATIN" and len(word) >= 3 and len(non) > len(word) / 2:
        return -2.0 * len(non)  # Latin words are mostly ASCII letters
    cased = [c for c in word if c.isupper() or c.islower()]
    if len(cased) >= 2:
        tail = cased[1:]
        if not (all(c.islower() for c in tail) or all(c.isupper() for c in cased)):
            return -2.0 * len(non)  # 'ЗъПЯ': random case, bytes of another code page
    return 1.0 * len(non)


def plausibility(texts) -> float:
    """Sum over non-ASCII words of how much they look like real text (see module doc):
    about +1 per plausible byte, negative for mixed scripts, random case, controls."""
    return float(sum(_word_score(w) for t in texts for w in _WORD.findall(t)))


def _korean_bias(samples, codec: str, decoded) -> float:
    """GB 2312 and EUC-KR share their byte ranges: Korean text (Hangul rows 0xB0-0xC8)
    decodes as common Chinese characters. Chinese text has lead bytes above 0xC8 too, so
    a GB decoding that never has one, of text EUC-KR reads as all Hangul, is marked down."""
    if codec not in ("gbk", "gb2312"):
        return 0.0
    leads = [b for s in samples for b in _lead_bytes(s)]
    if len(leads) >= 4 and max(leads) <= 0xC8:
        return -0.5 * len(leads)
    return 0.0


#: supersets -> their common core: characters outside the core are rare (extension areas)
_CORE = {"gbk": "gb2312", "cp949": "euc_kr", "cp932": "shift_jis"}


def _rare_penalty(codec: str, decoded) -> float:
    """Characters a superset adds to its core (GBK's extension rows, ...) are rare in
    names; text made of them is more likely another code page's bytes."""
    core = _CORE.get(codec)
    if core is None:
        return 0.0
    rare = 0
    for t in decoded:
        for c in t:
            if not c.isascii():
                try:
                    rare += len(c.encode(core)) > 2  # EUC-KR spells rare Hangul in 8 bytes
                except UnicodeEncodeError:
                    rare += 1
    return -1.5 * rare


def _lead_bytes(sample: bytes):
    i, out = 0, []
    while i < len(sample):
        if sample[i] >= 0x81:
            out.append(sample[i])
            i += 2
        else:
            i += 1
    return out


def _line(raw: bytes, offset: int) -> int:
    return raw.count(b"\n", 0, offset) + 1


def _looks_like_iges(raw: bytes) -> bool:
    first = raw.lstrip(b"\r\n").split(b"\n", 1)[0].rstrip(b"\r")
    return len(first) == 80 and first[72:73] == b"S" and first[73:].strip().isdigit()


_TEXT_BYTES = bytes(range(0x20, 0x7f)) + b"\t\n\r\x0b\x0c"
_HIGH_BYTES = bytes(range(0x80, 0x100))


def check_not_binary(raw: bytes):
    """Raise TextError for what is not text at all: NUL bytes, C0 control bytes, IGES."""
    if _looks_like_iges(raw):
        raise TextError("an IGES file (80-column S/G/D/P/T records), not a STEP file")
    odd = raw.translate(None, _TEXT_BYTES)  # fast: usually empty or 8-bit bytes only
    if not odd.translate(None, _HIGH_BYTES):
        return
    nul = raw.find(b"\x00")
    if nul >= 0:
        raise TextError(f"binary data, not STEP text: NUL byte at offset {nul} "
                        f"(line {_line(raw, nul)})")
    ctl = re.search(rb"[\x01-\x08\x0e-\x1f\x7f]", raw[:-1] if raw.endswith(b"\x1a") else raw)
    if ctl:
        raise TextError(f"binary data, not STEP text: control byte 0x{raw[ctl.start()]:02x} "
                        f"at offset {ctl.start()} (line {_line(raw, ctl.start())})")


def _string_spans(raw: bytes):
    """(string spans, comment spans) of the raw file; 8-bit bytes elsewhere are an error."""
    strings, comments, starts = [], [], []
    for m in _TOKEN.finditer(raw):
        (strings if raw[m.start()] == 0x27 else comments).append((m.start(), m.end()))
    spans = sorted(strings + comments)
    starts = [s for s, _ in spans]
    for m in _HIGH.finditer(raw):
        k = bisect.bisect_right(starts, m.start()) - 1
        if k < 0 or not (spans[k][0] <= m.start() and m.end() <= spans[k][1]):
            raise TextError(f"byte 0x{raw[m.start()]:02x} at offset {m.start()} (line "
                            f"{_line(raw, m.start())}) is outside any string: not valid "
                            f"STEP text, or corrupted")
    return strings, comments


def _assemble(raw: bytes, strings, comments, codec: str) -> str:
    """The file as text: strings decoded with ``codec`` (strict), 8-bit bytes of comments
    replaced, everything else ASCII."""
    out, pos = [], 0
    for s, e in sorted(strings + comments):
        out.append(raw[pos:s].decode("ascii"))
        chunk = raw[s:e]
        if raw[s] == 0x27:
            out.append(chunk.decode(codec) if _HIGH.search(chunk) else chunk.decode("ascii"))
        else:
            out.append(chunk.decode("ascii", errors="replace"))
        pos = e
    out.append(raw[pos:].decode("ascii"))
    return "".join(out)


def _detect(samples):
    """[(score, codec, decoded)] of the candidates that decode every sample, best first;
    candidates giving the same text as an earlier one are merged into it."""
    results, seen = [], set()
    for order, codec in enumerate(DETECT_ORDER):
        try:
            decoded = tuple(s.decode(codec) for s in samples)
        except UnicodeDecodeError:
            continue
        if decoded in seen:
            continue
        seen.add(decoded)
        score = (plausibility(decoded) + _korean_bias(samples, codec, decoded)
                 + _rare_penalty(codec, decoded))
        results.append((score, -order, codec))
    results.sort(reverse=True)
    return [(score, codec) for score, _, codec in results]


def _confidence(ranked, n_bytes: int) -> str:
    best = ranked[0][0]
    if best <= 0:
        return "low"
    if len(ranked) == 1:
        return "certain"
    margin = (best - ranked[1][0]) / max(1, n_bytes)
    return "high" if margin >= 0.5 else "low"


def decode_step_bytes(raw: bytes, codepage: str | None = None) -> tuple[str, TextEncoding]:
    """The text of a STEP file's bytes (BOM dropped) and how it was decoded.

    Raises TextError when the bytes are not text, 8-bit bytes lie outside strings and
    comments, or no code page (the given one, or any candidate) decodes the strings."""
    check_not_binary(raw)
    if raw.startswith(codecs.BOM_UTF8):
        raw = raw[len(codecs.BOM_UTF8):]
    if raw.isascii():
        return raw.decode("ascii"), TextEncoding("ascii", "ascii")
    if codepage is None:
        try:
            return raw.decode("utf-8"), TextEncoding("utf-8", "utf-8")
        except UnicodeDecodeError:
            pass
    strings, comments = _string_spans(raw)
    eight = [raw[s:e] for s, e in strings if _HIGH.search(raw, s, e)]
    if codepage is not None:
        codec = normalize_codepage(codepage)
        try:
            text = _assemble(raw, strings, comments, codec)
        except UnicodeDecodeError as exc:
            raise TextError(f"a string is not valid {codec} text ({exc.reason} at byte "
                            f"0x{exc.object[exc.start]:02x}); check --codepage") from None
        return text, TextEncoding(codec, "option", "certain", len(eight), 0.0, None,
                                  occt_codepage(codec))
    ranked = _detect(eight)
    if not ranked:
        raise TextError(f"not valid UTF-8 and no known code page ({', '.join(DETECT_ORDER)}) "
                        f"decodes its {len(eight)} string(s) with 8-bit bytes; not a STEP "
                        f"file, or corrupted (give --codepage NAME)")
    n_bytes = sum(len(m.group(0)) for s in eight for m in _HIGH.finditer(s))
    score, codec = ranked[0]
    text = _assemble(raw, strings, comments, codec)
    return text, TextEncoding(codec, "detected", _confidence(ranked, n_bytes), len(eight),
                              score, ranked[1][::-1] if len(ranked) > 1 else None,
                              occt_codepage(codec))


def literal_bytes(literal: str, encoding: TextEncoding) -> int:
    """Bytes of a decoded string literal as OCCT's lexer will see it: in the file's own
    code page, or escaped when OCCT reads an escaped copy."""
    if literal.isascii():
        return len(literal)
    if encoding.eight_bit and encoding.occt is None:
        return len(escape_step_text(literal))
    codec = encoding.name if encoding.eight_bit else "utf-8"
    return len(literal.encode(codec, errors="replace"))


def _escape_run(run: str) -> str:
    if all(ord(c) <= 0xFFFF for c in run):
        return "\\X2\\" + "".join(f"{ord(c):04X}" for c in run) + "\\X0\\"
    return "\\X4\\" + "".join(f"{ord(c):08X}" for c in run) + "\\X0\\"


#: the longest string literal (quotes included, bytes as in the file) OCCT 7.9's STEP
#: lexer reads; one byte more and ReadFile fails with "DATA NOT AVAILABLE FOR CHECK"
OCCT_MAX_STRING = 16382


def escape_step_text(text: str, max_bytes: int | None = None) -> str:
    """``text`` with every non-ASCII run inside a string literal written as STEP's
    ``\\X2\\hhhh..\\X0\\`` (``\\X4\\`` beyond the BMP) and non-ASCII characters of comments
    replaced by '?': pure ASCII, valid ISO 10303-21 for any reader. A literal whose
    escaped form would be longer than ``max_bytes`` while its UTF-8 form is not stays
    UTF-8 (escapes take 2-4 times the bytes; OCCT cannot read a longer literal back)."""
    def token(m):
        tok = m.group(0)
        if tok.isascii():
            return tok
        if tok[0] == "'":
            out = _NON_ASCII.sub(lambda r: _escape_run(r.group(0)), tok)
            if max_bytes is not None and len(out) > max_bytes >= len(tok.encode("utf-8")):
                return tok
            return out
        return _NON_ASCII.sub(lambda r: "?" * len(r.group(0)), tok)
    out = _STR_OR_COMMENT.sub(token, text)
    if max_bytes is not None or out.isascii():
        return out
    return _NON_ASCII.sub(lambda r: "?" * len(r.group(0)), out)
