"""Bad input: every kind of broken file gives the right exception with one line naming
the file -- through ``read_step`` and through the CLI in a subprocess -- and never a
crash of the caller; inputs are never modified. Also an unwritable output for
``write_step``.

The bad files are built by the tests in ``tmp_path`` from a small hand-written valid
STEP file (two cubic B-splines in a geometric curve set).
"""

from __future__ import annotations

import hashlib
import os
import subprocess
import sys

import numpy as np
import pytest

from conftest import ROOT, corpus_dir
from wireframe_fair import CurveRecord, NurbsData, Wireframe
from wireframe_fair.errors import InvalidInput, UnreadableInput, WriteFailed
from wireframe_fair.step import read_step, write_step
from wireframe_fair.step.read import run_reader

TEMPLATE = """ISO-10303-21;
HEADER;
FILE_DESCRIPTION(('wireframe_fair bad-input template'),'2;1');
FILE_NAME('template.stp','2026-01-01T00:00:00',('wireframe_fair'),(''),'','','');
FILE_SCHEMA(('AUTOMOTIVE_DESIGN { 1 0 10303 214 3 1 1 }'));
ENDSEC;
DATA;
#10=CARTESIAN_POINT('',(0.0,0.0,0.0));
#11=CARTESIAN_POINT('',(1.0,2.0,0.0));
#12=CARTESIAN_POINT('',(3.0,2.0,1.0));
#13=CARTESIAN_POINT('',(4.0,0.0,1.0));
#20=CARTESIAN_POINT('',(4.0,0.0,1.0));
#21=CARTESIAN_POINT('',(5.0,-2.0,1.0));
#22=CARTESIAN_POINT('',(7.0,-2.0,0.0));
#23=CARTESIAN_POINT('',(8.0,0.0,0.0));
#100=B_SPLINE_CURVE_WITH_KNOTS('first',3,(#10,#11,#12,#13),.UNSPECIFIED.,.F.,.F.,
  (4,4),(0.0,1.0),.UNSPECIFIED.);
#101=B_SPLINE_CURVE_WITH_KNOTS('second',3,(#20,#21,#22,#23),.UNSPECIFIED.,.F.,.F.,
  (4,4),(0.0,1.0),.UNSPECIFIED.);
#9990=APPLICATION_CONTEXT('automotive_design');
#9000=PRODUCT_CONTEXT('',#9990,'mechanical');
#9001=PRODUCT('part','part','',(#9000));
#9002=PRODUCT_DEFINITION_FORMATION('','',#9001);
#9003=PRODUCT_DEFINITION_CONTEXT('part definition',#9990,'design');
#9004=PRODUCT_DEFINITION('','',#9002,#9003);
#9005=PRODUCT_DEFINITION_SHAPE('','',#9004);
#9006=(LENGTH_UNIT()NAMED_UNIT(*)SI_UNIT(.MILLI.,.METRE.));
#9007=(NAMED_UNIT(*)PLANE_ANGLE_UNIT()SI_UNIT($,.RADIAN.));
#9008=(NAMED_UNIT(*)SI_UNIT($,.STERADIAN.)SOLID_ANGLE_UNIT());
#9009=UNCERTAINTY_MEASURE_WITH_UNIT(LENGTH_MEASURE(1.0E-7),#9006,'distance_accuracy_value','');
#9010=(GEOMETRIC_REPRESENTATION_CONTEXT(3)GLOBAL_UNCERTAINTY_ASSIGNED_CONTEXT((#9009))GLOBAL_UNIT_ASSIGNED_CONTEXT((#9006,#9007,#9008))REPRESENTATION_CONTEXT('','3D'));
#9020=GEOMETRIC_CURVE_SET('wire_set',(#100,#101));
#9021=GEOMETRICALLY_BOUNDED_WIREFRAME_SHAPE_REPRESENTATION('',(#9020),#9010);
#9022=SHAPE_DEFINITION_REPRESENTATION(#9005,#9021);
ENDSEC;
END-ISO-10303-21;
"""

IGES = ("                                                                        S      1\n"
        "1H,,1H;,4HPART,8Hpart.igs,                                              G      1\n"
        "     110       1       0       0       0       0       0       000000000D      1\n"
        "110,0.0,0.0,0.0,1.0,1.0,1.0;                                           1P      1\n"
        "S      1G      1D      2P      1                                        T      1\n")


def _variants() -> dict:
    """name -> (file text or bytes, expected exception, text in the message)."""
    t = TEMPLATE
    rng = np.random.default_rng(20261213)
    zero = t
    for xyz in ("(1.0,2.0,0.0)", "(3.0,2.0,1.0)"):
        zero = zero.replace(xyz, "(0.0,0.0,0.0)")
    zero = zero.replace("#13=CARTESIAN_POINT('',(4.0,0.0,1.0))", "#13=CARTESIAN_POINT('',(0.0,0.0,0.0))")
    return {
        "empty": (b"", UnreadableInput, "empty file"),
        "random": (rng.integers(0, 256, 4096, dtype=np.uint8).tobytes(), UnreadableInput,
                   "not"),
        "truncated": (t[: len(t) // 2], UnreadableInput, "truncated"),
        "iges": (IGES, UnreadableInput, "not a STEP file"),
        "dangling": (t.replace("(#100,#101))", "(#100,#101,#102))"), UnreadableInput,
                     "dangling reference to undefined entity #102"),
        "selfref": (t.replace("(#100,#101))", "(#100,#101,#9020))"), UnreadableInput,
                    "self-referencing entity #9020"),
        "cycle": (t.replace("#9021=GEOMETRICALLY_BOUNDED_WIREFRAME_SHAPE_REPRESENTATION('',(#9020)",
                            "#9021=GEOMETRICALLY_BOUNDED_WIREFRAME_SHAPE_REPRESENTATION('',(#9020,#9022)"),
                  UnreadableInput, "reference cycle"),
        "overflow": (t.replace("(3.0,2.0,1.0)", "(3.0,1.E400,1.0)"), UnreadableInput,
                     "non-finite real '1.E400' in #12"),
        # a pcurve's line with this magnitude never returns from the OCCT reader
        "huge_vector": (t.replace("#9990=", "#30=DIRECTION('',(1.0,0.0));\n"
                                  "#31=VECTOR('',#30,-1.E200);\n#9990="), UnreadableInput,
                        "VECTOR magnitude -1.E200 in #31 is beyond OCCT's infinity"),
        "eight_bit_syntax": (t.encode().replace(b"#101=B_SPLINE", b"#101=B_\xd1PLINE"),
                             UnreadableInput, "byte 0xd1 at offset"),
        "long_mantissa": (t.replace("(3.0,2.0,1.0)", "(3.0," + "9" * 400 + ".,1.0)"),
                          UnreadableInput, "non-finite real '999999999999...(401 characters)' "
                                           "in #12"),
        "bad_escape": (t.replace("'first'", "'\\X2\\00E\\X0\\'"), UnreadableInput,
                       "bad STEP string encoding"),
        "zero_length": (zero, InvalidInput, "#100 'first': degenerate length"),
        "huge": (t.replace("(8.0,0.0,0.0)", "(8.0,1.E200,0.0)"), InvalidInput,
                 "#101 'second': coordinates up to 1e+200"),
        "decreasing_knots": (t.replace("(4,4),(0.0,1.0),.UNSPECIFIED.);\n#101",
                                       "(4,4),(1.0,0.0),.UNSPECIFIED.);\n#101"),
                             InvalidInput, "#100: invalid B-spline as written: knots not increasing"),
        "bad_multiplicities": (t.replace("(4,4),(0.0,1.0),.UNSPECIFIED.);\n#101",
                                         "(4,3),(0.0,1.0),.UNSPECIFIED.);\n#101"),
                               InvalidInput, "multiplicities sum to 7"),
        "unknown_entity": (t.replace("#101=B_SPLINE_CURVE_WITH_KNOTS(",
                                     "#101=B_SPLINE_CURVE_WITH_KNOTZ("),
                           InvalidInput, "#101 B_SPLINE_CURVE_WITH_KNOTZ: no curve obtained"),
    }


VARIANTS = _variants()


def _write(tmp_path, name, content) -> str:
    path = tmp_path / f"{name}.step"
    path.write_bytes(content if isinstance(content, bytes) else content.encode("utf-8"))
    return str(path)


def _sha(path) -> str:
    return hashlib.sha256(open(path, "rb").read()).hexdigest()


def _cli(*args):
    env = {**os.environ, "PYTHONIOENCODING": "utf-8"}
    return subprocess.run([sys.executable, "-m", "wireframe_fair.cli", *args],
                          capture_output=True, text=True, env=env, timeout=300)


def test_template_itself_reads(tmp_path):
    wf = read_step(_write(tmp_path, "ok", TEMPLATE))
    assert [c.name for c in wf.curves] == ["first", "second"]
    assert [c.entity_id for c in wf.curves] == [100, 101]
    assert np.allclose(wf.curves[1].geometry.end_points(), [[4, 0, 1], [8, 0, 0]])


@pytest.mark.parametrize("name", sorted(VARIANTS))
def test_bad_file_through_read_step(tmp_path, name):
    content, exc_type, text = VARIANTS[name]
    path = _write(tmp_path, name, content)
    before = _sha(path)
    with pytest.raises(exc_type) as info:
        read_step(path)
    line = info.value.one_line()
    assert "\n" not in line and line.startswith(path)
    assert text in line, line
    assert _sha(path) == before


@pytest.mark.parametrize("name", ["empty", "iges", "selfref", "overflow", "zero_length",
                                  "decreasing_knots", "unknown_entity"])
def test_bad_file_through_cli(tmp_path, name):
    content, exc_type, text = VARIANTS[name]
    path = _write(tmp_path, name, content)
    before = _sha(path)
    res = _cli("inspect", path)
    assert res.returncode == exc_type.exit_code, res.stderr
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in res.stderr, res.stderr
    assert path in lines[0] and text in lines[0]
    assert _sha(path) == before


def test_keep_going_returns_the_rest_with_the_losses(tmp_path):
    content, _, _ = VARIANTS["unknown_entity"]
    path = _write(tmp_path, "unknown", content)
    wf = read_step(path, keep_going=True)
    assert [c.name for c in wf.curves] == ["first"]
    assert any("#101" in p for p in wf.problems)
    assert wf.entity_counts["lost"] == 1
    res = _cli("inspect", "--keep-going", "--json", path)
    assert res.returncode == 0, res.stderr


def test_directory_and_missing_file(tmp_path):
    for path, text in ((str(tmp_path), "is a directory"),
                       (str(tmp_path / "missing.step"), "file not found")):
        with pytest.raises(UnreadableInput, match=text):
            read_step(path)
        res = _cli("inspect", path)
        assert res.returncode == 3 and len(res.stderr.strip().splitlines()) == 1
        assert text in res.stderr


def test_segfault_in_the_reader_child_is_an_error_of_the_file(tmp_path):
    """Skipping the precheck, OCCT really segfaults on a self-referencing curve set; the
    caller survives and gets UnreadableInput naming the signal."""
    path = _write(tmp_path, "selfref", VARIANTS["selfref"][0])
    with pytest.raises(UnreadableInput, match="crashed \\(SIGSEGV\\)"):
        run_reader(path, 120, 4096)
    assert read_step(_write(tmp_path, "ok", TEMPLATE)).curves  # this process is fine


@pytest.mark.corpus
def test_time_and_memory_limits_of_the_child():
    """A 5.4 MB part (about 4 s and several hundred MB to read) under limits it cannot
    meet: a tiny file can be read within any small limit by the pre-forked reader, so
    it would not test the limits."""
    from conftest import corpus_dir

    path = corpus_dir() / "gmsh" / "tough_second_order.step"
    with pytest.raises(UnreadableInput, match="timed out after 0.5 s"):
        read_step(path, timeout=0.5)
    with pytest.raises(UnreadableInput, match="memory limit of 64 MB exceeded"):
        read_step(path, memory_mb=64)


@pytest.mark.corpus
@pytest.mark.parametrize("name", ["occt/nist_ftc_08_asme1_ap242-2.stp",
                                  "occt/tessellated_tetrahedron_ap242.step",
                                  "occt/bug33100_window.step", "dodgy/Gn010.stp"])
def test_corpus_files_without_curves(name):
    path = str(corpus_dir() / name)
    before = _sha(path)
    with pytest.raises(InvalidInput, match="no curves"):
        read_step(path)
    res = _cli("inspect", path)
    assert res.returncode == 4 and len(res.stderr.strip().splitlines()) == 1
    assert "no curves" in res.stderr and "Traceback" not in res.stderr
    assert _sha(path) == before


def _wireframe():
    k = np.array([0, 0, 0, 0, 1, 1, 1, 1.0])
    poles = np.array([[0, 0, 0], [1, 2, 0], [3, 2, 1], [4, 0, 1.0]])
    return Wireframe((CurveRecord("c", None, "bspline", NurbsData(3, k, poles)),))


def test_unwritable_output_path(tmp_path):
    blocker = tmp_path / "a_file"
    blocker.write_text("not a directory")
    for target in (blocker / "out.step", tmp_path / "no_such_dir" / "out.step",
                   "/proc/wireframe_fair_out.step"):
        with pytest.raises(WriteFailed) as info:
            write_step(_wireframe(), target)
        assert "\n" not in info.value.one_line()
    assert sorted(os.listdir(tmp_path)) == ["a_file"]
    assert blocker.read_text() == "not a directory"


def test_an_8_bit_name_is_read_not_refused(tmp_path):
    """A Latin-1 byte in a name (not UTF-8) is decoded, and the problems say how."""
    path = _write(tmp_path, "latin1", TEMPLATE.encode().replace(b"'first'", b"'f\xe9rst'"))
    wf = read_step(path)
    assert wf.curves[0].name == "f\u00e9rst"
    assert any("decoded as iso8859-1 (detected" in p for p in wf.problems)


def test_x2_escaped_non_ascii_names_decode(tmp_path):
    text = TEMPLATE.replace("'first'", "'Kurve \\X2\\00E420AC\\X0\\'")
    wf = read_step(_write(tmp_path, "x2", text))
    assert wf.curves[0].name == "Kurve ä€"


def test_reader_from_a_daemonic_process_uses_a_subprocess(tmp_path):
    """Pool workers are daemonic and may not fork children: the reader falls back to
    ``python -m wireframe_fair.step._child`` and still isolates a segfault."""
    import multiprocessing as mp
    ok = _write(tmp_path, "ok", TEMPLATE)
    bad = _write(tmp_path, "selfref", VARIANTS["selfref"][0])
    with mp.get_context("spawn").Pool(1) as pool:
        names, crash = pool.apply(_read_in_daemon, (ok, bad))
    assert names == ["first", "second"]
    assert "crashed (SIGSEGV)" in crash


def _read_in_daemon(ok, bad):
    names = [c.name for c in read_step(ok).curves]
    try:
        run_reader(bad, 120, 4096)
    except UnreadableInput as exc:
        return names, str(exc)
    return names, "no error"


def test_reader_under_a_callers_address_space_cap(tmp_path):
    """A batch worker caps RLIMIT_AS itself: the reader child keeps within that cap
    instead of failing to raise it."""
    path = _write(tmp_path, "ok", TEMPLATE)
    code = ("import resource, sys\n"
            "resource.setrlimit(resource.RLIMIT_AS, (3 << 30, 3 << 30))\n"
            "from wireframe_fair.step import read_step\n"
            f"print(len(read_step({path!r}, memory_mb=8192).curves))\n")
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=300)
    assert res.returncode == 0 and res.stdout.strip() == "2", res.stderr


def test_a_crash_at_the_memory_limit_is_reported_as_the_limit():
    """OCCT may segfault instead of raising when an allocation fails under RLIMIT_AS
    (seen in CI on tough_second_order.step at 64 MB): a signal while the child's sampled
    address space was at its limit names the limit; the same signal far below it does not."""
    import signal

    from wireframe_fair.step._child import death_reason

    job = {"memory_mb": 64}
    at_limit = death_reason(-signal.SIGSEGV, job, peak_mb=850.0)["error"]
    assert at_limit.startswith("memory limit of 64 MB exceeded") and "SIGSEGV" in at_limit
    below = death_reason(-signal.SIGSEGV, {"memory_mb": 4096}, peak_mb=850.0)["error"]
    assert below == "OCCT reader crashed (SIGSEGV)"


def test_fair_on_a_knot_at_the_largest_double_says_one_line(tmp_path):
    """A knot at 1.8e308 (the fuzzer's mutant 8847) reads; fairing it either works or
    ends with one line and a documented exit code, never numpy's floating-point warnings,
    and leaves no output behind."""
    src = (ROOT / "cases/fixed_points/input.step").read_text(encoding="utf-8")
    t = src.replace("283.07406509929,310.59730474907)", "283.07406509929,1.7976931348623157E308)")
    assert t != src
    path = _write(tmp_path, "huge_knot", t)
    out = tmp_path / "out.step"
    res = _cli("fair", path, "-o", str(out))
    assert res.returncode in (0, 6), res.stderr
    lines = res.stderr.strip().splitlines()
    assert len(lines) == (0 if res.returncode == 0 else 1), res.stderr
    assert "Warning" not in res.stderr and "Traceback" not in res.stderr
    assert out.exists() == (res.returncode == 0)
