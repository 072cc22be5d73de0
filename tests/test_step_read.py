"""Reading real STEP files: every corpus file, curve accounting, units, attributes.

Real OCCT, real files. The corpus walk runs one reader child per file (``pytest -n 2``
spreads the files over both cores).
"""

from __future__ import annotations

import time

import numpy as np
import pytest

from conftest import corpus_dir, corpus_manifest
from wireframe_fair.errors import InvalidInput
from wireframe_fair.step import precheck, read_step
from wireframe_fair.step.precheck import CURVE_TYPES

ROWS = corpus_manifest()

#: Files the manifest says OCCT reads that give no usable curve, and why (the walk asserts
#: the InvalidInput message says so). The infinite LINE is a construction line, OCCT bounds
#: it at +-2e100.
NO_CURVES = {
    "occt/bug27333_simple.stp": "1 unbounded curves skipped",
    "occt/nist_ftc_08_asme1_ap242-2.stp": "no curves",
    "occt/tessellated_tetrahedron_ap242.step": "no curves",
    "occt/bug33100_window.step": "no curves",
    "dodgy/Gn024.stp": "#300",
    "dodgy/Gn010.stp": "no curves",
}

#: The manifest counted edges after a plain STEPControl_Reader transfer; here OCCT's shape
#: healing of the XCAF transfer splits 4 edges (the file's 4 'healed_edges') differently.
EDGE_COUNT_DIFF = {"occt/bug32596_abc_0_13.step": 4}

#: manifest unit column -> Wireframe.unit
UNITS = {"mm": "mm", "cm": "cm", "m": "m", "inch": "inch", "foot": "foot",
         "unknown": "unknown"}


def _ids(row):
    return row["file"]


@pytest.mark.corpus
def test_corpus_present_for_the_walk():
    corpus_dir()  # skips outside CI, fails in CI when absent
    assert len(ROWS) == 60


def _check_accounting(wf, row):
    c = wf.entity_counts
    # the explanation exists and is the first problem line
    assert any("curves read =" in p for p in wf.problems)
    # curves read add up
    assert c["curves_read"] == len(wf.curves)
    assert c["curves_read"] == c["distinct_entities"] + c["extra_instances"] + c["unmapped"]
    assert c["curves_read"] == c["from_edges"] + c["recovered"]
    # every EDGE_CURVE / curve-set item of the file is read or legitimately accounted for
    info = precheck(wf.source)
    read = {k.entity_id for k in wf.curves}
    expected = set(info.curve_ids.get("EDGE_CURVE", ()))
    explained = (read | set(c["healed_edges"]) | set(c["outside_transferred_shapes"])
                 | set(c["transferred_without_entity"]) | set(c["unbounded_skipped"]))
    assert expected <= explained, sorted(expected - explained)[:10]
    assert c["entities_not_read"] == [] and c["lost"] == 0
    # OCCT's own edge count (manifest, measured independently) = curves + skipped - added
    occt_edges = (c["from_edges"] + c["degenerated_edges_skipped"]
                  + sum(1 for _ in c["unbounded_skipped"]))
    assert occt_edges == int(row["edges"]) + EDGE_COUNT_DIFF.get(row["file"], 0), (
        occt_edges, row["edges"])
    # entity ids map to curve or edge entities of the file (OCCT model order = file order)
    for k in wf.curves:
        if k.entity_id is not None:
            assert info.type_of(k.entity_id) in CURVE_TYPES, (k.entity_id,
                                                              info.type_of(k.entity_id))


@pytest.mark.corpus
@pytest.mark.parametrize("row", [r for r in ROWS if r["reads_ok"] == "True"], ids=_ids)
def test_corpus_file_reads_with_accounting(row):
    path = corpus_dir() / row["file"]
    t0 = time.perf_counter()
    if row["file"] in NO_CURVES:
        with pytest.raises(InvalidInput) as exc:
            read_step(path)
        assert NO_CURVES[row["file"]] in str(exc.value)
        return
    wf = read_step(path)
    assert time.perf_counter() - t0 < 60
    assert len(wf.curves) > 0
    assert wf.unit == UNITS[row["units"]]
    assert all(c.geometry.is_finite() for c in wf.curves)
    _check_accounting(wf, row)


@pytest.mark.corpus
@pytest.mark.parametrize("row", [r for r in ROWS if r["reads_ok"] != "True"], ids=_ids)
def test_corpus_files_occt_cannot_read_give_invalid_input(row):
    with pytest.raises(InvalidInput) as exc:
        read_step(corpus_dir() / row["file"])
    assert NO_CURVES[row["file"]] in str(exc.value)
    assert "\n" not in exc.value.one_line()


def _occt_edge_box(path, unit_mm):
    """Bounding box of all edges by a direct in-process OCCT read (mm), in file units."""
    from OCP.Bnd import Bnd_Box
    from OCP.BRepBndLib import BRepBndLib
    from OCP.Interface import Interface_Static
    from OCP.STEPControl import STEPControl_Reader
    from OCP.TopAbs import TopAbs_EDGE
    from OCP.TopExp import TopExp
    from OCP.TopTools import TopTools_IndexedMapOfShape
    reader = STEPControl_Reader()
    Interface_Static.SetCVal_s("xstep.cascade.unit", "MM")
    assert str(reader.ReadFile(str(path))).endswith("RetDone")
    reader.TransferRoots()
    edges = TopTools_IndexedMapOfShape()
    TopExp.MapShapes_s(reader.OneShape(), TopAbs_EDGE, edges)
    box = Bnd_Box()
    for i in range(1, edges.Size() + 1):
        BRepBndLib.AddOptimal_s(edges.FindKey(i), box, False, False)
    return np.array(box.Get()).reshape(2, 3) / unit_mm


@pytest.mark.corpus
@pytest.mark.parametrize("name,unit,unit_mm", [
    ("gmsh/U_Joint_2.stp", "inch", 25.4), ("occt/t4mec.stp", "m", 1000.0),
    ("occt/trj3_s1-id-203.stp", "cm", 10.0), ("occt/trj3_s1-ac-214.stp", "foot", 304.8),
    ("gmsh/Kurbelwelle.stp", "mm", 1.0)])
def test_units_keep_file_coordinates(name, unit, unit_mm):
    path = corpus_dir() / name
    wf = read_step(path)
    assert (wf.unit, wf.unit_mm) == (unit, unit_mm)
    box = wf.bounding_box(400)
    ref = _occt_edge_box(path, unit_mm)
    diag = np.linalg.norm(ref[1] - ref[0])
    # samples lie inside the exact edge box; the box is reached to sampling accuracy
    assert np.abs(box - ref).max() < 2e-3 * diag, (box, ref)
    # and a wrong unit would be off by the unit factor
    if unit_mm != 1.0:
        assert np.abs(box * unit_mm - ref).max() > 0.1 * diag


@pytest.mark.corpus
def test_names_colours_layers_parts():
    root = corpus_dir()
    bracket = read_step(root / "occt/bug3883_xr2-ct-214_l-bracket.stp")
    names = {c.name for c in bracket.curves}
    assert {"Line", "BSpline Curve", "generated circle"} <= names
    assert {c.layer for c in bracket.curves} == {"256"}
    wires = read_step(root / "occt/tr9_asd-db.stp")  # pure wireframe, coloured green
    assert len(wires) == 12
    assert all(c.color == (0.0, 1.0, 0.0) and c.part == "test" for c in wires.curves)
    assert {c.layer for c in wires.curves} == {"0"}  # written '  0': blanks dropped
    cage = read_step(root / "pythonocc/splinecage.stp")
    named = [c for c in cage.curves if c.name == "3d BsCrv"]
    assert len(named) == 6 and all(c.color == (0.0, 0.0, 0.0) for c in named)
    valve = read_step(root / "occt/bug33398.step")  # Cyrillic part name survives
    assert {c.part for c in valve.curves} == {"Вентиль 3_4 М-М"}
    assert all(c.name == "" for c in valve.curves)  # 'NONE' placeholders dropped


@pytest.mark.corpus
def test_assembly_instances_are_placed_and_counted():
    wf = read_step(corpus_dir() / "analysissitus/as1-oc-214.stp")
    c = wf.entity_counts
    assert c["extra_instances"] > 0
    by_id = {}
    for k in wf.curves:
        by_id.setdefault(k.entity_id, []).append(k.geometry.end_points())
    multi = [v for v in by_id.values() if len(v) > 1]
    assert multi
    # the instances of one entity are placed apart: different positions
    for v in multi[:20]:
        assert np.linalg.norm(v[0] - v[1]) > 1e-6 * wf.diagonal()
    assert {"nut", "bolt", "l-bracket"} <= {k.part for k in wf.curves}


@pytest.mark.corpus
def test_precheck_is_fast_on_the_largest_file():
    path = corpus_dir() / "gmsh/tough_second_order.step"
    assert path.stat().st_size > 5e6
    t0 = time.process_time()  # CPU time: robust when the machine is shared
    info = precheck(path)
    # a guard against a quadratic pass over 5 MB (that took minutes), not the measurement:
    # about 0.6 s CPU on an idle machine (docs/step-io.md), more under a shared one's load
    assert time.process_time() - t0 < 5.0
    assert info.curve_counts["EDGE_CURVE"] == 2273
    assert len(info.ids) == info.n_entities == len(info.types)


@pytest.mark.corpus
def test_precheck_accepts_odd_headers():
    root = corpus_dir()
    assert precheck(root / "occt/bug31000_InSensitive.stp").n_entities > 0  # 'Header;'
    assert precheck(root / "gmsh/step_header_data.stp").schema == ""        # empty schema
    assert precheck(root / "dodgy/Gn012.stp").n_entities == 23               # comment first


@pytest.mark.corpus
def test_inspect_command_lists_curves_units_and_joins():
    import json
    import subprocess
    import sys
    path = corpus_dir() / "gmsh/U_Joint_2.stp"
    res = subprocess.run([sys.executable, "-m", "wireframe_fair.cli", "inspect", "--json",
                          str(path)], capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stderr
    doc = json.loads(res.stdout)
    wf = read_step(path)
    assert doc["unit"] == "inch" and len(doc["curves"]) == len(wf.curves)
    lengths = [c.geometry.length() for c in wf.curves]
    assert np.allclose([c["length"] for c in doc["curves"]], lengths, rtol=1e-12)
    assert doc["entity_counts"]["curves_read"] == len(wf.curves)
    assert doc["graph"]["joins"] == len(doc["joins"]) > 0
    assert {j["type"] for j in doc["joins"]} <= {"smooth", "corner", "corner-set"}
    text = subprocess.run([sys.executable, "-m", "wireframe_fair.cli", "inspect", str(path),
                           "--angle", "5"], capture_output=True, text=True, timeout=300)
    assert text.returncode == 0 and "length [inch]" in text.stdout and "joins:" in text.stdout
