"""Fairing real parts: default options (tolerance 1e-3 of the model diagonal) on the
free-form files of ``../shared/real-step`` (category 1 with B-spline edges, and the curve
networks of category 2), measured from the WRITTEN STEP by :mod:`wireframe_fair.quality.acceptance`
(independent of the solver and of its report).

Asserted per file: the run reaches its steady state (not ``max_steps``); every G1
join with a faired curve within 1e-6 deg after fairing and
in the same sense; every faired end within 1e-9 of the diagonal of its target; every
curve's length kept to 1e-9 (except curves the run released and named because their
joins make the length impossible); deviation from the
input within the tolerance at dense sampling; every curve that was not faired unchanged;
no pair of curve ends at one vertex farther apart than in the input (or than 1e-9 of the
diagonal): a join never opens.
A curve may be left less fair than its input only at a join that had to be made G1 (how
many, and why: docs/performance.md and docs/fairing.md, "Already fair inputs"), and
never "not forced" (a fairer planar curve with the same end points, directions and
length exists); the curves forced in the plane end with a median ratio to that bound
of at most ``FORCED_MEDIAN``.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
from conftest import corpus_dir, corpus_manifest

from wireframe_fair.quality.acceptance import BOUNDS, measure

#: the largest median ratio to the fairness bound of a file's forced curves
FORCED_MEDIAN = 1.2
#: the largest files (1800+ curves, minutes each) run in the benchmark, not here
SLOW = {"occt/trj4_pm2-ec-214.stp", "gmsh/tough_second_order.step"}


def _files():
    rows = corpus_manifest()
    return [r["file"] for r in rows
            if r["category"] in ("1", "2") and int(r["bspline_edges"] or 0) > 0
            and r["reads_ok"] == "True" and r["file"] not in SLOW]


@pytest.mark.corpus
@pytest.mark.parametrize("name", _files() or ["<corpus missing>"])
def test_fairing_a_real_part_meets_the_acceptance_bounds(name, tmp_path):
    from wireframe_fair.pipeline.fair_file import fair_file

    src, out = corpus_dir() / name, tmp_path / "out.step"
    before = src.read_bytes()
    report = fair_file(src, out, {"keep_going": True}, report_path=tmp_path / "r.json")
    assert src.read_bytes() == before
    assert json.loads((tmp_path / "r.json").read_text())["summary"]["curves"] == report["summary"]["curves"]
    assert "max_steps" not in report["run"]["message"], report["run"].get("stage_steps")
    m = measure(src, out, report)
    assert m["max_g1_angle_deg"] is None or m["max_g1_angle_deg"] <= BOUNDS["g1_angle_deg"], m["max_g1_angle_deg"]
    assert m["g1_sense_flips"] == 0
    assert m["max_position_rel"] is None or m["max_position_rel"] <= BOUNDS["position_rel"], m["max_position_rel"]
    assert m["max_deviation"] is None or m["max_deviation"] <= m["tolerance"] * (1 + 1e-9)
    assert m["max_untouched_rel"] <= BOUNDS["untouched_rel"], m["max_untouched_rel"]
    # a join never opens: no pair of ends at one vertex farther apart than in the input
    # (or than 1e-9 of the diagonal), measured on the written file
    assert m["join_openings"] == 0, (m["join_openings"], m["join_pairs"], m["max_join_opening_rel"])
    assert m["max_length_change_rel"] is None or m["max_length_change_rel"] <= BOUNDS["length_rel"]
    # a curve may end less fair only where a join had to be made G1 (its new end
    # directions cost curvature variation); elsewhere it can always stay as its input
    loose = [(c["name"] or c["index"], c["less_fair_reason"]) for c in m["curves"]
             if c.get("less_fair")]
    assert m["less_fair"] == m["less_fair_at_imposed_g1"], loose
    # and never where a fairer planar curve meets the same constraints (issue 12)
    assert "not forced" not in m["less_fair_reasons"], loose
    # a curve its joins force to be less fair ends near the fairest curve meeting them
    # (issue 13 asks a corpus median of 1.1; per file the median is held to 1.2)
    forced = [c["fairness_ratio"] for c in m["curves"]
              if c.get("less_fair_reason") == "forced in the plane"]
    assert not forced or float(np.median(forced)) <= FORCED_MEDIAN, sorted(forced)
    released = [c for c in m["curves"] if c.get("length_released")]
    assert len(released) == len(m["length_released"])  # each released curve is named
    if m["length_released"]:
        assert "could not be held" in report["run"]["message"]


@pytest.mark.corpus
@pytest.mark.parametrize("options", [{"g1": "none"}, {"tangent": "fixed"}])
def test_other_options_on_a_part_with_micro_hooked_edges(options, tmp_path):
    """t4mec.stp's degree-13 Beziers turn 91 deg within 4e-7 mm of their ends; their fits
    carry that on spans 1e-5 of the curve, whose step matrix is singular at large
    pseudo-time steps. Both runs used to stop with "a curve's step matrix is singular";
    the driver now retries such a step smaller. Measured from the written file."""
    from wireframe_fair.pipeline.fair_file import fair_file

    src, out = corpus_dir() / "occt/t4mec.stp", tmp_path / "out.step"
    report = fair_file(src, out, options)
    m = measure(src, out, report)
    assert m["max_deviation"] <= m["tolerance"] * (1 + 1e-9)
    assert m["max_position_rel"] is None or m["max_position_rel"] <= BOUNDS["position_rel"]
    assert m["max_length_change_rel"] is None or m["max_length_change_rel"] <= BOUNDS["length_rel"]
    if options.get("g1") != "none":
        assert m["max_g1_angle_deg"] is None or m["max_g1_angle_deg"] <= BOUNDS["g1_angle_deg"]
