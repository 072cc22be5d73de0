"""Files whose names are raw 8-bit bytes in a local code page (Windows-1251, Shift-JIS,
Latin-1, ...) are read with their names decoded, and written back in STEP escapes.

The files are made here, as such files are made in practice: a real OCCT write of named
curves (UTF-8 names), then every string literal re-encoded to the code page's raw bytes
(:func:`make_codepage_file`). Each is read by this tool (detected, and with
``--codepage``), written, and the written file is read back by OCCT directly and by this
tool with the same names.
"""

from __future__ import annotations

import hashlib
import os
import re
import subprocess
import sys

import numpy as np
import pytest

from wireframe_fair import CurveRecord, NurbsData, Wireframe
from wireframe_fair.errors import UnreadableInput, UsageError
from wireframe_fair.step import precheck, read_step, write_step
from wireframe_fair.step.encoding import decode_step_bytes, escape_step_text

#: code page -> (part name, curve names, layer): words of that language, the kind of
#: names CAD systems write (edges, sketches, curves)
FILES = {
    "cp1251": ("Деталь", ["Кривая_1", "Ребро №2", "Эскиз 3 (линия)"], "Слой_A"),
    "shift_jis": ("部品", ["カーブ表", "曲線ソ", "エッジ_2"], "レイヤ1"),
    "iso8859-1": ("Pièce", ["Fläche_côté", "Straße", "Arête n°3"], "Calque_é"),
    "gbk": ("零件", ["曲线1", "边缘", "草图 3"], "图层"),
    "euc_kr": ("부품", ["곡선1", "모서리", "스케치 3"], "레이어"),
}


def _wireframe(part, names, layer) -> Wireframe:
    k = np.array([0, 0, 0, 0, 1, 1, 1, 1.0])
    curves = []
    for i, n in enumerate(names):
        poles = np.array([[0, 0, 0], [1, 2, 0], [3, 2, 1], [4, 0, 1.0]]) + [0, 0, 3.0 * i]
        curves.append(CurveRecord(n, None, "bspline", NurbsData(3, k, poles), None,
                                  layer, part))
    return Wireframe(tuple(curves))


def make_codepage_file(tmp_path, codec: str) -> tuple[str, list]:
    """A real OCCT write of named curves, then its names re-encoded to ``codec`` bytes:
    (path, names). The OCCT file has the names in \\X2\\ escapes; they are decoded and
    every string literal (and the header's file name, set to the part name) is written
    in the code page."""
    part, names, layer = FILES[codec]
    utf8 = str(tmp_path / f"utf8_{codec}.step")
    write_step(_wireframe(part, names, layer), utf8)
    text, _ = decode_step_bytes(open(utf8, "rb").read())
    from wireframe_fair.step.precheck import decode_step_string

    def raw(m):
        return "'" + decode_step_string(m.group(0)[1:-1]).replace("'", "''") + "'"
    plain = re.sub(r"'(?:[^']|'')*'", raw, text)
    # the header's file name too, as the CAD systems that write such files do
    plain = re.sub(r"FILE_NAME\('[^']*'", f"FILE_NAME('{part}.stp'", plain, count=1)
    assert f"FILE_NAME('{part}.stp'" in plain
    out = tmp_path / f"raw_{codec}.step"
    out.write_bytes(plain.encode(codec))
    return str(out), names


def _occt_names(path) -> list:
    """Names of the curve sets as OCCT's own STEP reader gives them (UTF-8 code page)."""
    code = (
        "import sys\n"
        "from OCP.STEPControl import STEPControl_Reader\n"
        "from OCP.Interface import Interface_Static\n"
        "r = STEPControl_Reader()\n"
        "Interface_Static.SetCVal_s('read.step.codepage', 'UTF8')\n"
        "assert str(r.ReadFile(sys.argv[1])).endswith('RetDone')\n"
        "m = r.WS().Model()\n"
        "for i in range(1, m.NbEntities() + 1):\n"
        "    e = m.Value(i)\n"
        "    if e.DynamicType().Name() == 'StepShape_GeometricCurveSet':\n"
        "        sys.stdout.buffer.write(e.Name().ToCString().encode() + b'\\n')\n")
    res = subprocess.run([sys.executable, "-c", code, path], capture_output=True, timeout=120)
    assert res.returncode == 0, res.stderr.decode(errors="replace")
    return res.stdout.decode("utf-8").splitlines()


def _sha(path) -> str:
    return hashlib.sha256(open(path, "rb").read()).hexdigest()


@pytest.mark.parametrize("codec", ["cp1251", "shift_jis", "iso8859-1"])
def test_codepage_file_reads_writes_escapes_and_reads_back(tmp_path, codec):
    path, names = make_codepage_file(tmp_path, codec)
    raw = open(path, "rb").read()
    assert re.search(rb"[\x80-\xff]", raw)
    with pytest.raises(UnicodeDecodeError):
        raw.decode("utf-8")
    before = _sha(path)
    wf = read_step(path)
    assert [c.name for c in wf.curves] == names
    assert {c.layer for c in wf.curves} == {FILES[codec][2]}
    assert {c.part for c in wf.curves} == {FILES[codec][0]}
    note = [p for p in wf.problems if p.startswith("text encoding")]
    assert len(note) == 1 and f"decoded as {codec} (detected" in note[0], note
    assert _sha(path) == before
    out = tmp_path / "out.step"
    write_step(wf, out)
    written = out.read_bytes()
    assert written.isascii()
    assert b"\\X2\\" in written
    assert _occt_names(str(out)) == names
    again = read_step(out)
    assert [c.name for c in again.curves] == names
    assert not any(p.startswith("text encoding") for p in again.problems)


@pytest.mark.parametrize("codec", sorted(FILES))
def test_codepage_option_decodes_every_code_page(tmp_path, codec):
    """--codepage (read_step(codepage=...)): OCCT's own code page where it has one
    (CP1251, SJIS, iso8859-1, GBK), an escaped copy where it has none (EUC-KR)."""
    path, names = make_codepage_file(tmp_path, codec)
    wf = read_step(path, codepage=codec)
    assert [c.name for c in wf.curves] == names
    assert any("(--codepage)" in p for p in wf.problems)


@pytest.mark.parametrize("codec", ["gbk", "euc_kr"])
def test_east_asian_double_byte_files_are_detected(tmp_path, codec):
    path, names = make_codepage_file(tmp_path, codec)
    assert precheck(path).encoding.name == codec
    assert [c.name for c in read_step(path).curves] == names


def test_detection_reports_confidence(tmp_path):
    path, _ = make_codepage_file(tmp_path, "cp1251")
    enc = precheck(path).encoding
    assert (enc.source, enc.name, enc.confidence) == ("detected", "cp1251", "high")
    assert enc.strings >= 5 and enc.score > 0 and enc.runner_up[1] < enc.score
    assert enc.runner_up[0] != "cp1251"


def test_wrong_codepage_option_gives_other_names_not_a_crash(tmp_path):
    path, names = make_codepage_file(tmp_path, "cp1251")
    wf = read_step(path, codepage="cp1252")
    assert [c.name for c in wf.curves] != names
    assert wf.curves[0].name == names[0].encode("cp1251").decode("cp1252")


def test_a_codepage_that_does_not_decode_is_one_line(tmp_path):
    path, _ = make_codepage_file(tmp_path, "cp1251")
    with pytest.raises(UnreadableInput, match="not valid utf-8 text"):
        read_step(path, codepage="utf-8")


def test_unknown_codepage_is_a_usage_error():
    from wireframe_fair.pipeline.options import FairOptions
    with pytest.raises(UsageError, match="unknown code page"):
        FairOptions(codepage="klingon")
    with pytest.raises(UsageError, match="not ASCII-compatible"):
        FairOptions(codepage="cp037")
    assert FairOptions(codepage="Windows-1251").codepage == "cp1251"


@pytest.mark.parametrize("content, text", [
    (b"ISO-10303-21;\nHEADER;\x00\x00ENDSEC;", "NUL byte at offset 21"),
    (b"ISO-10303-21;\nHEADER;\x03ENDSEC;", "control byte 0x03"),
    (("S" * 72 + "S      1\n").encode() * 3, "an IGES file"),
    (b"ISO-10303-21;\nHEADER;ENDSEC;DATA;#1=CART\xd1SIAN_POINT('',(0.,0.,0.));"
     b"ENDSEC;END-ISO-10303-21;\n", "outside any string"),
])
def test_what_is_not_text_is_still_refused(tmp_path, content, text):
    path = tmp_path / "bad.step"
    path.write_bytes(content)
    with pytest.raises(UnreadableInput, match=re.escape(text)) as info:
        precheck(path)
    assert "\n" not in info.value.one_line()


def test_escape_step_text_is_ascii_and_decodes_back():
    from wireframe_fair.step.precheck import decode_step_string
    names = ["Кривая", "カーブ表", "a'b é", "𝒞urve"]
    for n in names:
        lit = "'" + n.replace("'", "''") + "'"
        out = escape_step_text(f"#1=X({lit}); /* é */")
        assert out.isascii()
        body = re.search(r"'(?:[^']|'')*'", out).group(0)[1:-1]
        assert decode_step_string(body) == n


def test_cli_codepage_option(tmp_path):
    path, names = make_codepage_file(tmp_path, "cp1251")
    env = {**os.environ, "PYTHONIOENCODING": "utf-8"}
    res = subprocess.run([sys.executable, "-m", "wireframe_fair.cli", "inspect", "--json",
                          "--codepage", "windows-1251", path], capture_output=True,
                         text=True, env=env, timeout=300)
    assert res.returncode == 0, res.stderr
    import json
    doc = json.loads(res.stdout)
    assert [c["name"] for c in doc["curves"]] == names


@pytest.mark.parametrize("name", ["'" * 1001, "Ж" * 1000, "é'" * 700, "Ж" * 5000],
                         ids=["quotes", "cyrillic", "mixed", "too-long-to-escape"])
def test_long_names_round_trip(tmp_path, name):
    """Found by the fuzzer: OCCT's writer breaks long string literals at byte positions
    (inside a UTF-8 character, between the quotes of ''), so re-reading gave other names
    and the write failed. A literal whose escapes would pass OCCT's 16382-byte lexer limit
    stays UTF-8."""
    wf = _wireframe("part", [name], "layer")
    out = tmp_path / "long.step"
    write_step(wf, out)
    assert [c.name for c in read_step(out).curves] == [name]
    assert out.read_bytes().isascii() == (name != "Ж" * 5000)


def test_a_string_longer_than_occt_reads_is_one_clear_line(tmp_path):
    from wireframe_fair.step.encoding import OCCT_MAX_STRING
    text = open(os.path.join(os.path.dirname(__file__), "..", "cases", "fixed_points",
                             "input.step"), encoding="utf-8").read()
    first = re.compile(r"'[^']*'").search(text, text.index("DATA;"))
    path = tmp_path / "long.step"
    path.write_text(text[:first.start()] + "'" + "A" * (OCCT_MAX_STRING - 1) + "'"
                    + text[first.end():], encoding="utf-8")
    with pytest.raises(UnreadableInput, match=f"a string of {OCCT_MAX_STRING + 1} bytes"):
        precheck(path)


def test_names_print_on_an_ascii_terminal(tmp_path):
    """Found while testing: ``inspect`` of a Cyrillic file with an ASCII stdout ended in
    an internal error (UnicodeEncodeError, exit 1); names now print as escapes."""
    path, names = make_codepage_file(tmp_path, "cp1251")
    env = {**os.environ, "PYTHONIOENCODING": "ascii"}
    res = subprocess.run([sys.executable, "-m", "wireframe_fair.cli", "inspect", path],
                         capture_output=True, env=env, timeout=300)
    assert res.returncode == 0, res.stderr
    assert names[0].encode("ascii", "backslashreplace") in res.stdout
