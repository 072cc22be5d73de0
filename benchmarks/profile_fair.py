"""Where one file's fairing run spends its time: cProfile around ``fair(read_step(FILE))``
with the default options (the read is outside the profile), CPU seconds, the steps of
each fidelity stage, and the cumulative table of the top entries.

    python benchmarks/profile_fair.py ../shared/real-step/analysissitus/repatch-hpdc.stp [--top 45] [--out run.prof]
"""

from __future__ import annotations

import argparse
import cProfile
import pstats
import sys
import time

import _peers  # noqa: F401  (this checkout first on sys.path)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("file")
    ap.add_argument("--top", type=int, default=45, help="entries of the cumulative table")
    ap.add_argument("--out", help="also write the profile (pstats) here")
    args = ap.parse_args(argv)
    from wireframe_fair import fair
    from wireframe_fair.step import read_step

    wf = read_step(args.file)
    prof = cProfile.Profile()
    t0 = time.process_time()
    prof.enable()
    res = fair(wf, {})
    prof.disable()
    cpu = time.process_time() - t0
    print(f"{args.file}: {cpu:.1f} s CPU under the profiler, stages {res.run['stage_steps']}, "
          f"{res.run['message']}")
    if args.out:
        prof.dump_stats(args.out)
    pstats.Stats(prof).sort_stats("cumulative").print_stats(args.top)
    return 0


if __name__ == "__main__":  # (the STEP reader's forkserver re-imports this file)
    sys.exit(main())
