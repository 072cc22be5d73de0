"""Where one network step's time goes: the stacked step against the per-curve one, by
phase, next to the sparse factorisation alone (the floor), on real corpus parts.

For each file the run is set up as ``fair`` does (graph, fit, plans), then one steady
step of the first fidelity stage is timed ``--repeat`` times (median) in each engine:

* stacked (:mod:`wireframe_fair.flows.stack`): quadrature data of every curve at once, the
  flow's forms, the constraint rows, the factorisation and solve of the saddle-point
  system, and the tube check of every curve;
* per curve (:func:`wireframe_fair.flows.network.solve_network`): the same step as it was
  before the stacked engine (a system, a block and a factorisation per curve);
* the floor: ``splu`` of the stacked saddle-point matrix alone.

``--write`` replaces ``## Network step`` in ``docs/performance.md``.

    python benchmarks/bench_network_step.py [--files a.stp b.stp] [--repeat 5] [--write]
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import scipy.sparse.linalg as spla

from _peers import CORPUS, ROOT, command_line, loadavg, machine_line, md_table, update_section

HEADING = "## Network step"
FILES = ("gmsh/Zylkopf.stp", "analysissitus/repatch-hpdc.stp", "gmsh/tough_second_order.step")


def _median(fn, repeat):
    out = []
    for _ in range(repeat):
        t = time.process_time()  # CPU time: the machine may be shared
        fn()
        out.append(time.process_time() - t)
    return float(np.median(out))


def measure(path, repeat: int) -> dict:
    from wireframe_fair.flows import stack
    from wireframe_fair.constraints import rows as constraint_rows
    from wireframe_fair.pipeline import stages
    from wireframe_fair.pipeline.run_state import RunState
    from wireframe_fair.pipeline.options import FairOptions
    from wireframe_fair.step import read_step

    run = RunState(read_step(path), FairOptions())
    active = run.flowing()
    run.mu, tau = 1e4, 1e-2
    st, T_rows, tube = stages.stacked(run, active)
    f = np.ones(len(active))
    P = st.control([run.plans[i].curve for i in active])
    q = st.quad(P)
    anchor = np.vstack([run.plans[i].anchor for i in active])
    L, rhs = stack.step_system(run.flow, st, q, P, tau * T_rows, tau * run.mu, anchor)
    lengths = (st.split(st.length_gradients(q)), st.lengths(P))
    rows = constraint_rows.rows(run, active, st.layout, exact=False, lengths=lengths)
    C, d = rows.matrix()
    new = st.split(stack.solve_kkt(L, rhs, C, d))
    import scipy.sparse as sp
    K = sp.bmat([[sp.block_diag([L, L, L]), C.T], [C, -1e-13 * sp.identity(C.shape[0])]], format="csc")
    phases = {
        "quadrature": _median(lambda: st.quad(P), repeat),
        "forms": _median(lambda: stack.step_system(run.flow, st, q, P, tau * T_rows, tau * run.mu, anchor),
                         repeat),
        "rows": _median(lambda: constraint_rows.rows(run, active, st.layout, exact=False, lengths=lengths).matrix(), repeat),
        "solve": _median(lambda: stack.solve_kkt(L, rhs, C, d), repeat),
        "tube": _median(lambda: tube.deviations(st, np.vstack(new)), repeat),
    }
    stacked = _median(lambda: (stages.step(run, active, tau, f), stages.overshoots(run, active, new)), repeat)
    per_curve = _median(lambda: stages.step_curves(run, active, tau, f), max(1, repeat // 2))
    floor = _median(lambda: spla.splu(K), repeat)
    return dict(curves=len(active), unknowns=3 * st.layout.n, constraints=C.shape[0], stacked=stacked,
                per_curve=per_curve, floor=floor, **phases)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--files", nargs="*", default=list(FILES), help="corpus files (relative to real-step)")
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--write", action="store_true")
    args = ap.parse_args(argv)
    load0, rows = loadavg(), []
    for name in args.files:
        m = measure(CORPUS / name, args.repeat)
        print(name, m, flush=True)
        rows.append([name, m["curves"], m["unknowns"], m["constraints"]]
                    + [f"{1e3 * m[k]:.1f}" for k in ("quadrature", "forms", "rows", "solve", "tube")]
                    + [f"{1e3 * m['stacked']:.1f}", f"{1e3 * m['per_curve']:.1f}",
                       f"{m['per_curve'] / m['stacked']:.1f}x", f"{1e3 * m['floor']:.1f}"])
    lines = [f"On {machine_line()}; 1-minute load average at start / end: "
             f"{load0[0]:.2f} / {loadavg()[0]:.2f}. One steady step (first stage, all curves active); "
             "median CPU time of the repeats, ms.", ""]
    lines += md_table(["file", "curves", "unknowns", "constraint rows", "quadrature", "forms", "rows",
                       "solve", "tube", "stacked step + tube", "per-curve step", "per-curve / stacked",
                       "floor: splu alone"], rows)
    if args.write:
        update_section(ROOT / "docs" / "performance.md", HEADING, lines,
                       command_line("benchmarks/bench_network_step.py", argv))
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
