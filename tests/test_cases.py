"""Sample cases: committed cases are valid and carry the acceptance bounds, the generator
is deterministic, and ``wireframe-fair check`` passes them and fails (exit 8) on a
tightened bound."""

from __future__ import annotations

import importlib.util
import json
import shutil
import sys

import numpy as np
import pytest

from conftest import ROOT
from wireframe_fair.cli import main
from wireframe_fair.errors import CheckFailed, InvalidInput, UnreadableInput, UsageError
from wireframe_fair.pipeline.cases import discover, load_case, select
from wireframe_fair.step import read_step

CASES = ROOT / "cases"




def _generator():
    spec = importlib.util.spec_from_file_location("make_cases", CASES / "make_cases.py")
    mod = importlib.util.module_from_spec(spec)
    sys.modules.setdefault("make_cases", mod)
    spec.loader.exec_module(mod)
    return mod


@pytest.fixture(scope="module")
def cases():
    return discover(CASES)


@pytest.fixture(scope="module")
def inputs(cases):
    return {c.name: read_step(c.input) for c in cases}


# --------------------------------------------------------------------------- validity


def test_discovery_finds_the_eight_cases(cases):
    names = {c.name for c in cases}
    assert {"car_body", "noisy_network", "ship_lines", "closed_loops", "filleted_part",
            "fixed_points", "car_body_g2", "ship_lines_g2"} <= names
    assert len(cases) >= 8
    for c in cases:
        assert c.input.is_file() and c.expected["summary"]


def test_cases_carry_the_acceptance_bounds(cases, inputs):
    for c in cases:
        s, wf = c.expected["summary"], inputs[c.name]
        assert s["curves"] == {"eq": len(wf.curves)}, c.name
        if s["g1_joins"]["eq"]:
            assert s["max_g1_angle_deg"]["max"] <= 1e-6, c.name
            if c.options.continuity == "g2":
                assert s["max_g2_jump_rel"]["max"] <= 1e-6, c.name
        assert s["max_position_error"]["max"] <= 1e-9 * wf.diagonal() * (1 + 1e-5), c.name
        assert c.options.tolerance is not None, c.name
        assert s["max_deviation"]["max"] <= c.options.tolerance, c.name
        if c.options.length_mode()[0] == "keep":
            assert s["max_length_change_rel"]["max"] <= 1e-9, c.name
        if c.options.fix_every or c.options.fix_points:
            assert s["max_fixed_point_error"]["max"] <= 1e-9 * wf.diagonal() * (1 + 1e-5)


def test_cases_are_small_named_and_varied(inputs):
    kinds = {c.kind for wf in inputs.values() for c in wf.curves}
    assert {"line", "circle", "bspline"} <= kinds
    names = [c.name for wf in inputs.values() for c in wf.curves]
    assert all(names) and any(not n.isascii() for n in names)
    assert all(len(wf.curves) <= 40 for wf in inputs.values())
    assert all(c.color is not None and c.layer for wf in inputs.values() for c in wf.curves)


def test_fixed_points_lie_on_the_input(cases, inputs):
    case = next(c for c in cases if c.name == "fixed_points")
    wf = inputs[case.name]
    for p in case.options.fix_points:
        d = min(_distance(c.geometry, np.array(p)) for c in wf.curves)
        assert d < 1e-9 * wf.diagonal(), (p, d)


def _distance(geometry, p) -> float:
    """Distance of ``p`` from a curve: nearest of dense samples, then a bounded search."""
    from scipy.optimize import minimize_scalar
    u = np.linspace(*geometry.domain, 2001)
    i = int(np.argmin(np.linalg.norm(geometry(u) - p, axis=1)))
    lo, hi = u[max(i - 1, 0)], u[min(i + 1, u.size - 1)]
    res = minimize_scalar(lambda t: np.sum((geometry(np.array([t]))[0] - p) ** 2),
                          bounds=(lo, hi), method="bounded", options={"xatol": 1e-14})
    return float(np.sqrt(res.fun))


def test_generator_is_deterministic(tmp_path, inputs):
    _generator().main(["--out", str(tmp_path)])
    for name, committed in inputs.items():
        fresh = read_step(tmp_path / name / "input.step")
        assert len(fresh.curves) == len(committed.curves), name
        for a, b in zip(committed.curves, fresh.curves):
            assert (a.name, a.kind, a.layer, a.color) == (b.name, b.kind, b.layer, b.color)
            ga, gb = a.geometry, b.geometry
            assert ga.degree == gb.degree and ga.poles.shape == gb.poles.shape
            scale = max(1.0, float(np.abs(ga.poles).max()))
            assert np.abs(ga.poles - gb.poles).max() <= 1e-12 * scale, (name, a.name)
            assert np.abs(ga.knots - gb.knots).max() <= 1e-12 * max(1.0, np.abs(ga.knots).max())
        for f in ("case.toml", "expected.json"):
            assert (tmp_path / name / f).read_text("utf-8") == (CASES / name / f).read_text(
                "utf-8"), (name, f)


# --------------------------------------------------------------------------- mechanics


def _copy_case(tmp_path, name="fixed_points"):
    root = tmp_path / "cases"
    shutil.copytree(CASES / name, root / name)
    return root, root / name


def test_discover_rejects_no_cases_and_bad_bounds(tmp_path):
    with pytest.raises(UsageError):
        discover(tmp_path)
    root, folder = _copy_case(tmp_path)
    (folder / "expected.json").write_text('{"summary": {"curves": {"equals": 4}}}', "utf-8")
    with pytest.raises(InvalidInput, match="unknown operator 'equals'"):
        load_case(folder)
    assert main(["check", str(root)]) == InvalidInput.exit_code
    with pytest.raises(UsageError, match="matches no case"):
        select(discover(CASES), "no_such_case")


def test_check_refuses_outputs_inside_the_cases(tmp_path, capsys):
    root, _ = _copy_case(tmp_path)
    assert main(["check", str(root), "--out", str(root / "out")]) == UsageError.exit_code
    assert main(["check", str(root), "-k", "nothing"]) == UsageError.exit_code
    assert not (root / "out").exists()


def test_unreadable_case_input_is_an_error_line_with_its_code(tmp_path, capsys):
    root, folder = _copy_case(tmp_path)
    (folder / "input.step").write_text("not a STEP file\n", "utf-8")
    assert main(["check", str(root)]) == UnreadableInput.exit_code
    assert "ERROR fixed_points" in capsys.readouterr().out


def test_tightened_bound_fails_with_exit_8(tmp_path, capsys):
    root, folder = _copy_case(tmp_path, "noisy_network")
    expected = json.loads((folder / "expected.json").read_text("utf-8"))
    expected["summary"]["max_deviation"] = {"max": 1e-300}
    (folder / "expected.json").write_text(json.dumps(expected), "utf-8")
    out = tmp_path / "out"
    assert main(["check", str(root), "--out", str(out)]) == CheckFailed.exit_code
    text = capsys.readouterr().out
    assert "FAIL  noisy_network" in text and "summary.max_deviation = " in text
    assert "exceeds max 1e-300" in text
    assert (out / "noisy_network" / "report.json").is_file()
    assert sorted(p.name for p in folder.iterdir()) == ["case.toml", "expected.json",
                                                         "input.step"]


def test_check_passes_on_all_committed_cases(tmp_path, capsys):
    code = main(["check", str(CASES), "--json", "--out", str(tmp_path)])
    doc = json.loads(capsys.readouterr().out)
    bad = [(r["name"], r.get("violations") or r.get("error")) for r in doc["cases"]
           if r["status"] != "PASS"]
    assert code == 0 and not bad, bad
    assert doc["total"] >= 6
