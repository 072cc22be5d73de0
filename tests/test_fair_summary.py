"""The fair command's printed summary: its curve counts add up and are the report's."""

from __future__ import annotations

import json
import re

import pytest

from conftest import ROOT
from wireframe_fair.cli import main


@pytest.mark.parametrize("case", ["filleted_part", "noisy_network"])
def test_printed_curve_counts_add_up_to_the_reports(case, tmp_path, capsys):
    out, rep = tmp_path / "out.step", tmp_path / "report.json"
    assert main(["fair", str(ROOT / "cases" / case / "input.step"), "-o", str(out),
                 "--report", str(rep)]) == 0
    text = capsys.readouterr().out
    report = json.loads(rep.read_text())
    s, r, curves = report["summary"], report["run"], report["curves"]
    m = re.search(r"curves: (\d+) in all, (\d+) faired: (.*)", text)
    total, faired = int(m[1]), int(m[2])
    parts = {what.split(" (")[0]: int(n) for n, what in re.findall(r"(\d+) ([^,]+)", m[3])}
    left = re.search(r"(\d+) left as read", text)
    assert total == s["curves"] == len(curves) and faired == s["faired_curves"]
    assert sum(parts.values()) == faired
    assert (int(left[1]) if left else 0) == total - faired
    assert parts.get("kept as their input", 0) == r["kept_input"] == sum(c["kept"] for c in curves)
    assert parts.get("retouched in their own representation", 0) == r["retouched"]
    assert parts.get("denoised", 0) == len(r["denoised"])


def test_phases_come_in_order_with_their_counts(tmp_path):
    """car_body: its curves started one by one, flowed, retouched one by one (some of
    its inputs are fairer than any re-fit), then written, measured and reported."""
    from wireframe_fair.pipeline.fair_file import fair_file
    from wireframe_fair.pipeline.progress import PHASES

    seen = []
    report = fair_file(ROOT / "cases" / "car_body" / "input.step", tmp_path / "out.step",
                       phase=seen.append, workers=1)
    names = [p.name for p in seen]
    order = [n for i, n in enumerate(names) if i == 0 or names[i - 1] != n]
    assert order == list(PHASES)
    starts = [(p.done, p.total) for p in seen if p.name == "start"]
    n = report["summary"]["faired_curves"]
    assert starts == [(0, 0)] + [(k, n) for k in range(1, n + 1)]
    retouches = [(p.done, p.total) for p in seen if p.name == "finish"][1:]
    assert report["run"]["retouched"] > 0 and retouches
    assert retouches == [(k, retouches[0][1]) for k in range(1, retouches[0][1] + 1)]


def test_the_status_line_is_redrawn_in_place_and_cleared():
    import io

    from wireframe_fair.commands.fair_cmd import _Status
    from wireframe_fair.pipeline.progress import Phase

    out = io.StringIO()
    status = _Status(out)
    status.phase(Phase("read"))
    status.phase(Phase("start", 1, 200))
    status.phase(Phase("start", 2, 200))  # within the redraw interval: skipped
    status.phase(Phase("start", 200, 200))  # the last item: drawn
    status.step(3, 0.5, 1e-3)
    status.close()
    frames = out.getvalue().split("\r")[1:]
    assert [f.strip() for f in frames] == ["reading", "fitting the faired curves 1/200",
                                           "fitting the faired curves 200/200",
                                           "flowing: step 3  t=0.5  velocity 1.00e-03", "", ""]
    # each frame covers the one before it, and the last leaves a blank line behind
    assert all(len(b) >= len(a.rstrip()) for a, b in zip(frames, frames[1:-1]))
    assert frames[-2].strip() == "" and len(frames[-2]) == len(frames[-3])
