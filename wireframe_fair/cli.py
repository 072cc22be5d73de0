"""Command line: ``wireframe-fair COMMAND ...``.

Every command lives in its own module under :mod:`wireframe_fair.commands` with
``add_parser(subparsers)`` and ``run(args) -> int``. Errors print as one line naming the
file, with the documented exit code (see :mod:`wireframe_fair.errors`); ``--debug``
shows the traceback instead.
"""

from __future__ import annotations

import argparse
import importlib
import sys
import warnings

from .errors import EXIT_INTERRUPTED, WireframeFairError

#: command name -> module in wireframe_fair.commands (imported only when used)
COMMANDS = {
    "inspect": "inspect_cmd",
    "convert": "convert_cmd",
    "fair": "fair_cmd",
    "check": "check_cmd",
    "batch": "batch_cmd",
    "evolve": "evolve_cmd",
}

EPILOG = """exit codes:
  0  success
  2  usage error (bad command line or option value)
  3  unreadable input (missing, not a file, empty, binary or IGES, not STEP, a string not
     in --codepage, parse failure, reader crash or limit)
  4  invalid input (curves lost or invalid; use --keep-going to write what was read)
  5  write failed (output not writable or did not verify; no output is left behind)
  6  fairing failed (flow blew up or constraints cannot be met)
  7  batch: at least one file failed
  8  check: a sample case is out of its bounds
  130 interrupted
"""


def _available():
    out = {}
    for name, mod in COMMANDS.items():
        try:
            out[name] = importlib.import_module(f"wireframe_fair.commands.{mod}")
        except ModuleNotFoundError as exc:  # command not built in this version
            if exc.name != f"wireframe_fair.commands.{mod}":
                raise
    return out


def build_parser():
    parser = argparse.ArgumentParser(
        prog="wireframe-fair",
        description="Fair B-spline wireframes from STEP files with geometric flows.",
        epilog=EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--debug", action="store_true", help="show tracebacks on errors")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name, module in _available().items():
        p = module.add_parser(sub)
        p.epilog = EPILOG
        p.formatter_class = argparse.RawDescriptionHelpFormatter
        p.add_argument("--debug", action="store_true", default=argparse.SUPPRESS,
                       help="show tracebacks on errors")
        p.set_defaults(_run=module.run)
    return parser


def _printable_output():
    """Names may be in any script: on a terminal or pipe that cannot show a character
    (``PYTHONIOENCODING=ascii``, a Latin-1 locale) it is printed as an escape rather than
    ending the command with an encoding error."""
    for stream in (sys.stdout, sys.stderr):
        if hasattr(stream, "reconfigure"):
            try:
                stream.reconfigure(errors="backslashreplace")
            except (ValueError, OSError):  # a detached or closed stream
                pass


def main(argv=None) -> int:
    _printable_output()
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "command", None):
        parser.print_help(sys.stderr)
        return 2
    debug = getattr(args, "debug", False)
    try:
        if debug:
            return int(args._run(args) or 0)
        # floating-point warnings of degenerate input (a zero-length leg, a knot at
        # 1e308) are not for the user: what went wrong is the one-line error below
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            return int(args._run(args) or 0)
    except WireframeFairError as exc:
        if debug:
            raise
        print(f"wireframe-fair: error: {exc.one_line()}", file=sys.stderr)
        return exc.exit_code
    except KeyboardInterrupt:
        print("wireframe-fair: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    except Exception as exc:  # an internal error still gets one clear line
        if debug:
            raise
        print(f"wireframe-fair: internal error: {type(exc).__name__}: {exc} "
              f"(run with --debug for the traceback)", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
