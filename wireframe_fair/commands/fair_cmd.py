"""``wireframe-fair fair IN.step -o OUT.step [options]``: fair a wireframe."""

from __future__ import annotations

import argparse
import json
import sys
import time

from ..errors import UsageError
from ..modes import Continuity, Denoise, G1Mode, Only, Tangent
from ..pipeline.options import DEFAULT_FLOW, G2_FLOW, FairOptions, checked_codepage

FLOW_HELP = ("flow by paper id or name (3.1 curvature, 3.4, 3.5, 3.6, 4.3 curve-diffusion, "
             "4.4 quasi-curve-diffusion, 4.6, 4.12 minimal-squared-curvature, 4.18, "
             "mv minimal-variation); "
             f"default {DEFAULT_FLOW}, with --continuity g2 {G2_FLOW}")


def _point(text: str):
    try:
        xyz = tuple(float(v) for v in text.split(","))
    except ValueError:
        xyz = ()
    if len(xyz) != 3:
        raise argparse.ArgumentTypeError(f"expected X,Y,Z, got {text!r}")
    return xyz


def add_fair_options(p: argparse.ArgumentParser) -> None:
    """The fairing options (shared with ``batch``); defaults come from FairOptions or
    ``--config``, so every option is also a TOML key."""
    g = p.add_argument_group("fairing options (also TOML keys in --config)")
    g.add_argument("--config", metavar="case.toml", help="read options from a TOML file")
    g.add_argument("--flow", help=FLOW_HELP)
    t = g.add_mutually_exclusive_group()
    t.add_argument("--time", type=float, metavar="T", help="evolve to time T (physical)")
    t.add_argument("--steady", action="store_true", default=None, help="run to a steady state (default)")
    g.add_argument("--g1", choices=[m.value for m in G1Mode], help="make smooth joins G1 (default auto)")
    g.add_argument("--continuity", choices=[m.value for m in Continuity],
                   help="smooth joins (by --angle) made G1 (default) or G1 and G2: equal "
                        "curvature vectors (needs a sixth-order flow: mv)")
    g.add_argument("--tangent", choices=[m.value for m in Tangent],
                   help="a G1 join's shared tangent may turn (free, default) or is held")
    g.add_argument("--length", metavar="keep|free|P%", help="curve lengths kept (default), free, or within P%%")
    g.add_argument("--tolerance", type=float, metavar="D",
                   help="max distance of any faired point from its input curve, model units "
                        "(default 1e-3 x model diagonal)")
    g.add_argument("--fix-every", type=int, metavar="K", help="hold every K-th of the fit samples of each curve")
    g.add_argument("--fix-point", type=_point, action="append", metavar="X,Y,Z",
                   help="hold the point of the nearest curve closest to X,Y,Z (repeatable)")
    g.add_argument("--only", choices=[m.value for m in Only],
                   help="fair only free-form curves (default; lines, circles, conics stay exact) or all")
    g.add_argument("--denoise", choices=[m.value for m in Denoise],
                   help="curves detected as noisy start from a smoothing estimate (auto, default) "
                        "or are fitted like any other (off); docs/fairing.md 'Noisy inputs'")
    g.add_argument("--angle", type=float, metavar="DEG", help="joins below this tangent angle are smooth (default 3)")
    g.add_argument("--max-steps", type=int, metavar="N", help="step limit (default 2000)")
    g.add_argument("--keep-going", action="store_true", default=None,
                   help="fair what could be read when the input lost curves")
    g.add_argument("--strict", action="store_true", default=None,
                   help="fail (exit 6) on a curve no fit matches within the tolerance, "
                        "instead of keeping it exactly as read")
    add_codepage_option(g)


def add_codepage_option(p) -> None:
    """``--codepage NAME``, shared by every command that reads STEP."""
    p.add_argument("--codepage", metavar="NAME",
                   help="code page of names held as raw 8-bit bytes (cp1251, windows-1252, "
                        "latin-1, shift_jis, gbk, euc-kr, ...; default: UTF-8, else detected)")


def codepage_of(args) -> str | None:
    """The checked codec name of ``--codepage`` (None when not given; callers may build
    their own Namespace without it)."""
    name = getattr(args, "codepage", None)
    return checked_codepage(name) if name else None


def options_from_args(args) -> FairOptions:
    """FairOptions from ``--config`` overridden by explicit command-line options."""
    base = FairOptions.from_toml(args.config) if getattr(args, "config", None) else FairOptions()
    given = {}
    for name in ("flow", "continuity", "time", "g1", "tangent", "length", "tolerance", "fix_every", "only",
                 "denoise", "angle", "max_steps", "keep_going", "strict", "codepage"):
        v = getattr(args, name, None)
        if v is not None:
            given[name] = v
    if getattr(args, "fix_point", None):
        given["fix_points"] = tuple(args.fix_point)
    if getattr(args, "steady", None):
        given["steady"], given["time"] = True, None
    return FairOptions.from_dict(given, base)


def add_parser(sub):
    p = sub.add_parser("fair", help="fair a STEP wireframe", description=__doc__)
    p.add_argument("input", metavar="IN.step")
    p.add_argument("-o", "--output", required=True, metavar="OUT.step")
    add_fair_options(p)
    out = p.add_argument_group("outputs")
    out.add_argument("--report", metavar="FILE.json", help="write the JSON report (docs/report.md)")
    out.add_argument("--plots", metavar="DIR", help="write curvature and comb plots (PNG)")
    out.add_argument("--html", metavar="FILE.html", help="write an HTML page with report and plots")
    out.add_argument("--glb", metavar="FILE.glb",
                     help="write the curves before and after, combs and joins as binary glTF "
                          "(also the TOML key glb)")
    out.add_argument("--json", action="store_true", help="print the report summary as JSON")
    out.add_argument("-q", "--quiet", action="store_true", help="print nothing on success")
    p.add_argument("--workers", type=_workers, metavar="N",
                   help="processes for independent per-curve work (default: the usable cores, "
                        "at most 8; 1: this process only); the result does not depend on it")
    return p


def _workers(text: str) -> int:
    try:
        n = int(text)
    except ValueError:
        n = 0
    if n < 1:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {text!r}")
    return n


def run(args) -> int:
    from pathlib import Path

    from ..pipeline.fair_file import fair_file

    opts = options_from_args(args)
    if Path(args.output).resolve() == Path(args.input).resolve():
        raise UsageError("the output must not be the input file (inputs are never modified)",
                         path=args.output)
    status = None if args.quiet or args.json or not sys.stderr.isatty() else _Status(sys.stderr)
    try:
        report = fair_file(args.input, args.output, opts, report_path=args.report,
                           plots_dir=args.plots, html_path=args.html, glb_path=args.glb,
                           progress=status and status.step, phase=status and status.phase,
                           workers=args.workers)
    finally:
        if status:
            status.close()
    if args.json:
        print(json.dumps(report["summary"], indent=2))
    elif not args.quiet:
        _print_summary(report, args)
    return 0


class _Status:
    """One line on a terminal, redrawn in place: where the run is (its phase, items done)
    and, while it flows, the step; cleared when the run ends."""

    INTERVAL = 0.1  # seconds between redraws of the same phase

    def __init__(self, stream):
        self.stream, self.width, self.name, self.last = stream, 0, None, 0.0

    def phase(self, phase) -> None:
        self._draw(phase.name, phase.text, final=phase.done == phase.total)

    def step(self, step: int, t: float, velocity: float) -> None:
        self._draw("flow", f"flowing: step {step}  t={t:.3g}  velocity {velocity:.2e}")

    def _draw(self, name: str, text: str, final: bool = False) -> None:
        now = time.monotonic()
        if name == self.name and not final and now - self.last < self.INTERVAL:
            return
        self.name, self.last = name, now
        line = f"  {text}"
        print("\r" + line.ljust(self.width), end="", file=self.stream, flush=True)
        self.width = len(line)

    def close(self) -> None:
        if self.width:
            print("\r" + " " * self.width + "\r", end="", file=self.stream, flush=True)


def _curve_counts(s: dict, r: dict) -> tuple[str, ...]:
    """What became of the curves, in parts that add up: the faired ones re-fitted,
    denoised, kept as their input or retouched; the rest left exactly as read."""
    faired, total = s.get("faired_curves") or 0, s["curves"]
    kept, touched = r.get("kept_input") or 0, r.get("retouched") or 0
    noisy = len(r.get("denoised") or ())
    parts = [f"{faired - kept - touched - noisy} re-fitted"]
    parts += [f"{n} {what}" for n, what in (
        (noisy, "denoised"), (kept, "kept as their input (already fairer than a re-fit)"),
        (touched, "retouched in their own representation")) if n]
    lines = [f"curves: {total} in all, {faired} faired: {', '.join(parts)}"]
    if total > faired:
        lines.append(f"        {total - faired} left as read: lines, conics, B-splines that "
                     "are exact lines or arcs, curves --only leaves out")
    return tuple(lines)


def _print_summary(report, args):
    s, r = report["summary"], report["run"]
    unit = s.get("unit") or ""
    print(f"{args.input} -> {args.output}")
    print(f"  flow {r['flow']} ({r['flow_name']}), {r['steps']} steps, "
          f"{'steady' if r['steady'] else 'not steady'}: {r['message']}")
    print(*(f"  {line}" for line in _curve_counts(s, r)), sep="\n")
    print(f"  joins: {s['g1_joins']} G1, {s.get('corner_joins')} corners")
    fmt = lambda v: "n/a" if v is None else f"{v:.3g}"
    print(f"  max G1 angle {fmt(s['max_g1_angle_deg'])} deg, max deviation {fmt(s['max_deviation'])} {unit} "
          f"(tolerance {fmt(r.get('tolerance'))}), max length change {fmt(s['max_length_change_rel'])}, "
          f"max fixed-point error {fmt(s['max_fixed_point_error'])} {unit}")
    if s.get("max_g2_jump_rel") is not None:
        print(f"  curvature jump at the G1 joins up to {fmt(s['max_g2_jump_rel'])} "
              "(|k1 - k2| / max |k|; 0 = G2)")
    if s.get("max_g1_angle_unfaired_deg") is not None:
        print(f"  G1 joins between curves kept exactly (lines, arcs): input angle up to "
              f"{fmt(s['max_g1_angle_unfaired_deg'])} deg, unchanged")
    print(f"  read {s['read_seconds']:.2f} s, fair {s['fair_seconds']:.2f} s, write {s['write_seconds']:.2f} s")
    if s.get("curves_less_fair"):
        print(f"  note: {s['curves_less_fair']} curve(s) have more curvature variation or extrema than "
              "their input")
