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
