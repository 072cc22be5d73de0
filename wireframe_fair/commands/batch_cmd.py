"""``wireframe-fair batch INPUT... -o OUTDIR``: fair (or convert) many STEP files.

Prints progress on stderr (a bar on a TTY, plain lines otherwise; none with ``--quiet``)
and the result table on stdout. Exit code 0 only when every file succeeded or was up to
date, 7 when any failed (:data:`~wireframe_fair.errors.EXIT_BATCH_FAILED`), 2 for usage
errors, 130 when interrupted (the summary then holds what finished).
"""

from __future__ import annotations

import importlib
import sys

from ..errors import EXIT_BATCH_FAILED, EXIT_INTERRUPTED, EXIT_OK, UsageError

DESCRIPTION = """Run the fairing (or another job) on every STEP file named by INPUT
(files, folders, globs), each in its own worker process with time and memory limits,
locally (--jobs N) or on a Dask cluster. Writes OUTDIR/<name>.step, <name>.report.json,
<name>.batch.json per file and OUTDIR/summary.json, summary.csv per batch."""


def _fair_cmd():
    """``wireframe_fair.commands.fair_cmd`` when it offers the shared fair options."""
    try:
        mod = importlib.import_module("wireframe_fair.commands.fair_cmd")
    except ImportError:
        return None
    ok = hasattr(mod, "add_fair_options") and hasattr(mod, "options_from_args")
    return mod if ok else None


def add_parser(subparsers):
    p = subparsers.add_parser("batch", help="fair many STEP files (isolated, parallel, "
                              "resumable)", description=DESCRIPTION)
    fair = _fair_cmd()
    if fair is not None:
        fair.add_fair_options(p)
    p.add_argument("inputs", nargs="+", metavar="INPUT", help="STEP files, folders or globs")
    _add(p, "-o", "--outdir", required=True, metavar="OUTDIR", help="output folder")
    _add(p, "--recursive", action="store_true", help="walk subfolders of folder inputs")
    _add(p, "--jobs", type=int, default=1, metavar="N", help="files in parallel (default 1)")
    _add(p, "--executor", choices=("local", "dask"), default="local",
         help="local worker processes (default) or a dask.distributed cluster")
    _add(p, "--scheduler", metavar="ADDRESS", default=None,
         help="Dask scheduler address (tcp://host:8786); without it --executor dask "
              "starts a LocalCluster with --jobs workers")
    _add(p, "--resume", action="store_true",
         help="skip files whose output is up to date (same input sha256 and options)")
    _add(p, "--timeout", type=float, default=600.0, metavar="S",
         help="wall-clock limit per file in seconds (default 600)")
    _add(p, "--memory", type=float, default=8192.0, metavar="MB",
         help="address-space limit per worker process in MiB (default 8192; 0 = none)")
    _add(p, "--plots", action="store_true", help="write plots per file (OUTDIR/<name>.plots/)")
    _add(p, "--job", choices=("fair", "convert"), default=None,
         help="per-file job: fair (default when available) or convert (read, fit, write)")
    _add(p, "--config", metavar="CASE.toml", default=None, help="fair options from a TOML file")
    g = p.add_mutually_exclusive_group()
    g.add_argument("--quiet", "-q", action="store_true", help="only the final table and errors")
    g.add_argument("--verbose", "-v", action="store_true", help="one detailed line per file")
    return p


def _add(parser, *flags, **kw):
    """Add an option unless the shared fair options already define it."""
    if not any(f in parser._option_string_actions for f in flags):
        parser.add_argument(*flags, **kw)


def run(args) -> int:
    from ..batching.api import BatchInterrupted, batch
    from ..batching.jobs import available_jobs
    from ..batching.records import format_table
    from ..pipeline.progress import make_renderer

    job = args.job or ("fair" if "fair" in available_jobs() else "convert")
    options = _options(args, job)
    progress = make_renderer(sys.stderr, quiet=args.quiet, verbose=args.verbose)
    try:
        summary = batch(args.inputs, args.outdir, options=options, job=job, jobs=args.jobs,
                        executor=args.executor, scheduler=args.scheduler, resume=args.resume,
                        recursive=args.recursive, timeout=args.timeout,
                        memory_mb=args.memory or None, plots=args.plots, progress=progress)
    except BatchInterrupted as exc:
        print(format_table(exc.summary))
        print("wireframe-fair: batch interrupted; finished files are kept "
              f"(summary: {args.outdir}/summary.json)", file=sys.stderr)
        return EXIT_INTERRUPTED
    print(format_table(summary))
    return EXIT_OK if summary["totals"]["failed"] == 0 else EXIT_BATCH_FAILED


def _options(args, job: str) -> dict:
    fair = _fair_cmd()
    if job == "fair" and fair is not None:
        return fair.options_from_args(args)
    if not args.config:
        options = {}
    elif job == "fair":
        from ..pipeline.options import FairOptions

        return FairOptions.from_toml(args.config).to_dict()
    else:
        options = _read_toml(args.config)
    from .fair_cmd import codepage_of

    codepage = codepage_of(args)  # the convert job reads with it too
    if codepage:
        options["codepage"] = codepage
    return options


def _read_toml(path: str) -> dict:
    import tomllib

    try:
        with open(path, "rb") as fh:
            return tomllib.load(fh)
    except OSError as exc:
        raise UsageError(f"cannot read config: {exc.strerror}", path=path) from exc
    except tomllib.TOMLDecodeError as exc:
        raise UsageError(f"config is not valid TOML: {exc}", path=path) from exc
