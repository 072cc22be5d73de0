"""``convert``: every readable corpus file round-trips to a verified STEP within tolerance."""

from __future__ import annotations

import argparse
import importlib.util
import os
import re
import subprocess
import sys

import numpy as np
import pytest
from conftest import ROOT, corpus_dir, corpus_manifest

from wireframe_fair.curves.arclength import deviation

READABLE = [r["file"] for r in corpus_manifest()
            if r["reads_ok"] == "True" and int(r["edges"] or 0) > 0]
#: manifest-readable files whose only curve is unbounded (an infinite LINE that OCCT
#: bounds at +-2e100): reading refuses them with InvalidInput (docs/step-io.md)
UNBOUNDED_ONLY = {"occt/bug27333_simple.stp"}
CLI_FILES = ["pythonocc/splinecage.stp", "occt/tr9_asd-db.stp", "gmsh/SampleCrankshaft4A.stp"]


def _need_step():
    for mod in ("wireframe_fair.step.read", "wireframe_fair.step.write"):
        if importlib.util.find_spec(mod) is None:
            pytest.skip(f"{mod} not available yet")


def _args(inp, out, **kw):
    base = dict(input=str(inp), output=str(out), tolerance=None, degree=3, keep_degree=False,
                control=None, fix_every=None, schema="as-read", keep_going=False, json=False)
    base.update(kw)
    return argparse.Namespace(**base)


@pytest.mark.corpus
@pytest.mark.parametrize("name", READABLE or ["<corpus missing>"])
def test_convert_round_trip(name, tmp_path):
    root = corpus_dir()
    _need_step()
    from wireframe_fair.commands.convert_cmd import convert
    from wireframe_fair.step import read_step
    src, out = root / name, tmp_path / "out.step"
    if name in UNBOUNDED_ONLY:
        from wireframe_fair.errors import InvalidInput
        with pytest.raises(InvalidInput):
            convert(_args(src, out, keep_going=True))
        assert not out.exists()
        return
    # keep_going: a few "readable" files lose a curve in OCCT (e.g. a composite curve);
    # convert then writes what was read, and that is what must round-trip
    summary = convert(_args(src, out, keep_going=True))
    wf_in, wf_out = read_step(src, keep_going=True), read_step(out)
    tol = summary["tolerance"]
    assert tol == pytest.approx(1e-6 * wf_in.diagonal())
    assert len(wf_out.curves) == len(wf_in.curves) > 0
    # a file whose unit OCCT reports as unknown is written in mm (its coordinates as read,
    # which OCCT interprets as mm); every known unit is kept
    assert wf_out.unit == ("mm" if wf_in.unit == "unknown" else wf_in.unit)
    assert [c.name for c in wf_out.curves] == [c.name for c in wf_in.curves]
    assert [c.layer for c in wf_out.curves] == [c.layer for c in wf_in.curves]
    for a, b in zip(wf_in.curves, wf_out.curves):
        assert (a.color is None) == (b.color is None)
        if a.color is not None:
            assert np.allclose(a.color, b.color, atol=1e-6)
    worst = max(deviation(b.geometry, a.geometry, per_span=5, minimum=50)
                for a, b in zip(wf_in.curves, wf_out.curves))
    # re-read control points carry 16 significant digits (docs/step-io.md)
    assert worst <= tol * (1 + 1e-6) + 1e-12 * wf_in.diagonal()
    assert summary["max_deviation"] <= tol


@pytest.mark.corpus
@pytest.mark.parametrize("name", CLI_FILES)
def test_convert_cli_prints_deviations(name, tmp_path):
    root = corpus_dir()
    _need_step()
    out = tmp_path / "out.step"
    env = dict(os.environ, PYTHONIOENCODING="utf-8")
    p = subprocess.run([sys.executable, "-m", "wireframe_fair.cli", "convert", str(root / name),
                        str(out), "--tolerance", "1e-4"], capture_output=True, text=True,
                       env=env, cwd=ROOT, timeout=300)
    assert p.returncode == 0, p.stderr
    lines = [ln for ln in p.stdout.splitlines() if "max deviation" in ln and "control points" in ln]
    assert lines
    devs = [float(re.search(r"max deviation ([0-9.eE+-]+)", ln).group(1)) for ln in lines]
    assert max(devs) <= 1e-4 and all("tolerance 0.0001" in ln for ln in lines)
    assert out.is_file() and out.stat().st_size > 0


def test_convert_usage_errors_are_one_line(tmp_path):
    p = subprocess.run([sys.executable, "-m", "wireframe_fair.cli", "convert",
                        str(tmp_path / "a.step"), str(tmp_path / "b.step"), "--tolerance", "-1"],
                       capture_output=True, text=True, cwd=ROOT, timeout=120)
    assert p.returncode == 2
    assert p.stderr.count("\n") == 1 and "-1" in p.stderr
    assert not (tmp_path / "b.step").exists()
