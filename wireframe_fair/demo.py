"""``python -m wireframe_fair.demo [OUTDIR]`` (``make demo``): fair the bundled sample
wireframe ``cases/noisy_network`` and write the faired STEP, the JSON report, the plots,
the HTML page and the glTF scene into OUTDIR (default ``demo-out``)."""

from __future__ import annotations

import sys
from pathlib import Path

from .errors import WireframeFairError
from .pipeline.cases import load_case
from .pipeline.fair_file import fair_file

SAMPLE = Path(__file__).resolve().parents[1] / "cases" / "noisy_network"


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    out = Path(argv[0] if argv else "demo-out")
    out.mkdir(parents=True, exist_ok=True)
    case = load_case(SAMPLE)
    try:
        report = fair_file(case.input, out / "faired.step", case.options,
                           report_path=out / "report.json", plots_dir=out / "plots",
                           html_path=out / "report.html", glb_path=out / "faired.glb")
    except WireframeFairError as exc:
        print(f"demo: error: {exc.one_line()}", file=sys.stderr)
        return exc.exit_code
    s = report["summary"]
    print(f"faired {s['curves']} curves of {case.input.name}: {s['g1_joins']} G1 joins "
          f"(max angle {s['max_g1_angle_deg']:.2g} deg), max deviation {s['max_deviation']:.3g} "
          f"{s['unit']}, fair {s['fair_seconds']:.2f} s")
    for name in ("faired.step", "report.json", "report.html", "faired.glb", "plots"):
        print(f"  {out / name}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
