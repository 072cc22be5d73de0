"""Seeded mutation fuzzer of the STEP input path: ``inspect``, ``convert`` and ``fair``.

Mutants are made from small valid seed files (the bundled cases and small corpus files,
:data:`SEEDS`) by plain, seeded byte/token mutation (:data:`MUTATORS`): truncation at
every section boundary and inside entities, flipped, inserted and deleted bytes, swapped,
dangling and self references, dropped and duplicated entities, out-of-range numbers, huge
and negative counts, deep nesting, very long strings, 8-bit bytes in names, changed entity
types and spliced chunks of another seed. Mutant ``i`` of seed ``S`` is fully determined
by ``(S, i)``: ``--only i`` re-runs it, ``--keep DIR`` keeps the failing ones.

Every mutant goes through the three commands, called in-process through
:func:`wireframe_fair.cli.main` (no interpreter start per call; the reader still isolates
OCCT in its own child process) in one of ``--jobs`` worker processes, each with its own
``TMPDIR``. For every call it checks the contract of README "Exit codes":

* the exit code is a documented one (0, 2, 3, 4, 5, 6; 1 is an internal error);
* on failure exactly one line on stderr, on success none; no ``Traceback`` anywhere;
* no hang: a mutant's three calls end within ``--limit`` seconds (else the worker's
  process group is killed and the mutant counts as a hang);
* no output left behind: after a failure the output path does not exist, the work
  directory holds only the input and the successful outputs, the worker's ``TMPDIR``
  is empty;
* the input is unchanged (sha256).

    .venv/bin/python benchmarks/fuzz_step.py --count 10000 --seed 15 --jobs 2 [--write]

``--write`` replaces the section ``## Fuzzing`` of docs/step-io.md with the table and the
command. ``tests/test_fuzz_step.py`` runs a few hundred mutants in CI.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import random
import re
import shutil
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
CORPUS = Path(os.environ.get("WIREFRAME_FAIR_SHARED", ROOT.parent / "shared")) / "real-step"
#: small valid files (every command succeeds on each, in ~1 s in process)
SEEDS = ("cases/fixed_points/input.step", "corpus:gmsh/step_header_data.stp",
         "corpus:dodgy/Gn012.stp", "corpus:occt/bug31000_InSensitive.stp",
         "corpus:occt/tr9_exd-db.stp", "template")
DOCUMENTED = {0, 2, 3, 4, 5, 6}
COMMANDS = ("inspect", "convert", "fair")
HEADING = "## Fuzzing"

TEMPLATE = """ISO-10303-21;
HEADER;
FILE_DESCRIPTION(('wireframe_fair fuzz seed'),'2;1');
FILE_NAME('seed.stp','2026-01-01T00:00:00',('wireframe_fair'),(''),'','','');
FILE_SCHEMA(('AUTOMOTIVE_DESIGN { 1 0 10303 214 3 1 1 }'));
ENDSEC;
DATA;
#10=CARTESIAN_POINT('',(0.0,0.0,0.0));
#11=CARTESIAN_POINT('',(1.0,2.0,0.0));
#12=CARTESIAN_POINT('',(3.0,2.0,1.0));
#13=CARTESIAN_POINT('',(4.0,0.0,1.0));
#21=CARTESIAN_POINT('',(5.0,-2.0,1.0));
#22=CARTESIAN_POINT('',(7.0,-2.0,0.0));
#23=CARTESIAN_POINT('',(8.0,0.0,0.0));
#100=B_SPLINE_CURVE_WITH_KNOTS('first',3,(#10,#11,#12,#13),.UNSPECIFIED.,.F.,.F.,
  (4,4),(0.0,1.0),.UNSPECIFIED.);
#101=B_SPLINE_CURVE_WITH_KNOTS('second',3,(#13,#21,#22,#23),.UNSPECIFIED.,.F.,.F.,
  (4,4),(0.0,1.0),.UNSPECIFIED.);
#9990=APPLICATION_CONTEXT('automotive_design');
#9000=PRODUCT_CONTEXT('',#9990,'mechanical');
#9001=PRODUCT('part','part','',(#9000));
#9002=PRODUCT_DEFINITION_FORMATION('','',#9001);
#9003=PRODUCT_DEFINITION_CONTEXT('part definition',#9990,'design');
#9004=PRODUCT_DEFINITION('','',#9002,#9003);
#9005=PRODUCT_DEFINITION_SHAPE('','',#9004);
#9006=(LENGTH_UNIT()NAMED_UNIT(*)SI_UNIT(.MILLI.,.METRE.));
#9007=(NAMED_UNIT(*)PLANE_ANGLE_UNIT()SI_UNIT($,.RADIAN.));
#9008=(NAMED_UNIT(*)SI_UNIT($,.STERADIAN.)SOLID_ANGLE_UNIT());
#9009=UNCERTAINTY_MEASURE_WITH_UNIT(LENGTH_MEASURE(1.0E-7),#9006,'distance_accuracy_value','');
#9010=(GEOMETRIC_REPRESENTATION_CONTEXT(3)GLOBAL_UNCERTAINTY_ASSIGNED_CONTEXT((#9009))GLOBAL_UNIT_ASSIGNED_CONTEXT((#9006,#9007,#9008))REPRESENTATION_CONTEXT('','3D'));
#9020=GEOMETRIC_CURVE_SET('wire_set',(#100,#101));
#9021=GEOMETRICALLY_BOUNDED_WIREFRAME_SHAPE_REPRESENTATION('',(#9020),#9010);
#9022=SHAPE_DEFINITION_REPRESENTATION(#9005,#9021);
ENDSEC;
END-ISO-10303-21;
"""


# ----------------------------------------------------------------------------- seeds
def seed_files() -> dict:
    """{seed name: bytes} of the seeds present (corpus seeds need ../shared)."""
    out = {}
    for name in SEEDS:
        if name == "template":
            out[name] = TEMPLATE.encode()
        elif name.startswith("corpus:"):
            p = CORPUS / name[len("corpus:"):]
            if p.is_file():
                out[name] = p.read_bytes()
        else:
            out[name] = (ROOT / name).read_bytes()
    return out


_SECTIONS = re.compile(rb"ISO-10303-21;|HEADER;|ENDSEC;|DATA;|END-ISO-10303-21;")
_ENTITY = re.compile(rb"#(\d+)\s*=")
_REF = re.compile(rb"(?<=[(,])\s*#(\d+)")
_REAL = re.compile(rb"(?<=[(,])-?\d+\.\d*(?:E[-+]?\d+)?(?=[,)])")
_INT = re.compile(rb"(?<=[(,])\d+(?=[,)])")
_STRING = re.compile(rb"'(?:[^']|'')*'")
_TYPE = re.compile(rb"(?<==)\s*([A-Z_][A-Z0-9_]*)\s*\(")


def section_boundaries(data: bytes) -> list:
    """Offsets just before and just after every section keyword."""
    cuts = set()
    for m in _SECTIONS.finditer(data):
        cuts.update((m.start(), m.end()))
    return sorted(c for c in cuts if 0 < c < len(data))


# ----------------------------------------------------------------------------- mutators
def _pick(rng, pattern, data):
    found = list(pattern.finditer(data))
    return rng.choice(found) if found else None


def _replace(data, m, new: bytes, group=0):
    return data[:m.start(group)] + new + data[m.end(group):]


def m_truncate_entity(rng, data, seeds):
    m = _pick(rng, _ENTITY, data)
    cut = m.start() + rng.randrange(0, 40) if m else rng.randrange(len(data))
    return data[:cut]


def m_flip_bytes(rng, data, seeds):
    b = bytearray(data)
    for _ in range(rng.randint(1, 16)):
        b[rng.randrange(len(b))] ^= 1 << rng.randrange(8)
    return bytes(b)


def m_insert_bytes(rng, data, seeds):
    pos = rng.randrange(len(data))
    if rng.random() < 0.5:
        new = bytes(rng.randrange(256) for _ in range(rng.randint(1, 64)))
    else:
        new = b"".join(rng.choice([b"'", b"(", b")", b"#", b",", b";", b"$", b"*", b".",
                                   b"=", b"#1", b"\\", b"/*", b"*/", b"E", b"-"])
                       for _ in range(rng.randint(1, 12)))
    return data[:pos] + new + data[pos:]


def m_delete_span(rng, data, seeds):
    pos = rng.randrange(len(data))
    return data[:pos] + data[pos + rng.randint(1, 200):]


def m_swap_refs(rng, data, seeds):
    refs = list(_REF.finditer(data))
    if len(refs) < 2:
        return m_flip_bytes(rng, data, seeds)
    a, b = sorted(rng.sample(refs, 2), key=lambda m: m.start())
    ra, rb = data[a.start(1):a.end(1)], data[b.start(1):b.end(1)]
    return (data[:a.start(1)] + rb + data[a.end(1):b.start(1)] + ra + data[b.end(1):])


def m_dangling_ref(rng, data, seeds):
    m = _pick(rng, _REF, data)
    return _replace(data, m, rng.choice([b"999999999", b"0", b"4294967297"]), 1) if m else data


def m_self_ref(rng, data, seeds):
    ents = list(_ENTITY.finditer(data))
    if not ents:
        return data
    k = rng.randrange(len(ents))
    end = ents[k + 1].start() if k + 1 < len(ents) else len(data)
    refs = [r for r in _REF.finditer(data, ents[k].end(), end)]
    if not refs:
        return m_dangling_ref(rng, data, seeds)
    return _replace(data, rng.choice(refs), ents[k].group(1), 1)


def m_drop_entity(rng, data, seeds):
    ents = list(_ENTITY.finditer(data))
    if not ents:
        return data
    k = rng.randrange(len(ents))
    end = data.find(b";", ents[k].start())
    return data[:ents[k].start()] + data[end + 1:] if end > 0 else data


def m_duplicate_id(rng, data, seeds):
    ents = list(_ENTITY.finditer(data))
    if len(ents) < 2:
        return data
    a, b = rng.sample(ents, 2)
    if rng.random() < 0.5:  # a second, different definition of an existing id
        return _replace(data, b, b"#" + a.group(1) + b"=")
    end = data.find(b";", a.start())  # the same line twice
    return data[:end + 1] + b"\n" + data[a.start():end + 1] + data[end + 1:]


_BAD_REALS = [b"1.E308", b"-1.E308", b"1.E-320", b"1.E999", b"-1.E999", b"9" * 400 + b".",
              b"0.", b"-0.", b"1.E+2147483648", b"1.E-2147483649", b"4.9E-324",
              b"1.7976931348623157E308", b"123456789012345678901234567890."]
_BAD_INTS = [b"-1", b"0", b"2147483647", b"2147483648", b"-2147483649",
             b"99999999999999999999", b"1000000", b"30", b"64"]


def m_number_out_of_range(rng, data, seeds):
    m = _pick(rng, _REAL, data)
    return _replace(data, m, rng.choice(_BAD_REALS)) if m else data


def m_huge_count(rng, data, seeds):
    m = _pick(rng, _INT, data)
    return _replace(data, m, rng.choice(_BAD_INTS)) if m else data


def m_deep_nesting(rng, data, seeds):
    m = _pick(rng, _REAL, data) or _pick(rng, _REF, data)
    if m is None:
        return data
    depth = rng.choice([50, 500, 5000, 50000])
    return _replace(data, m, b"(" * depth + m.group(0).strip() + b")" * depth)


def m_long_string(rng, data, seeds):
    m = _pick(rng, _STRING, data)
    n = rng.choice([300, 10_000, 100_000, 1_000_000])
    body = rng.choice([b"A" * n, (b"\\X2\\" + b"0416" * (n // 4) + b"\\X0\\"), b"''" * (n // 2)])
    return _replace(data, m, b"'" + body + b"'") if m else data


def m_eight_bit_name(rng, data, seeds):
    m = _pick(rng, _STRING, data)
    if m is None:
        return data
    raw = bytes(rng.randrange(0x80, 0x100) for _ in range(rng.randint(1, 12)))
    return _replace(data, m, b"'" + m.group(0)[1:-1] + raw + b"'")


def m_change_type(rng, data, seeds):
    m = _pick(rng, _TYPE, data)
    types = [t.group(1) for t in _TYPE.finditer(data)] + [b"B_SPLINE_CURVE_WITH_KNOTS",
                                                           b"LINE", b"CIRCLE", b"NOT_A_TYPE"]
    return _replace(data, m, rng.choice(types), 1) if m else data


def m_splice(rng, data, seeds):
    other = seeds[rng.choice(sorted(seeds))]
    a = rng.randrange(len(other))
    chunk = other[a:a + rng.randint(10, 2000)]
    pos = rng.randrange(len(data))
    return data[:pos] + chunk + data[pos:]


MUTATORS = {f.__name__[2:]: f for f in (
    m_truncate_entity, m_flip_bytes, m_insert_bytes, m_delete_span, m_swap_refs,
    m_dangling_ref, m_self_ref, m_drop_entity, m_duplicate_id, m_number_out_of_range,
    m_huge_count, m_deep_nesting, m_long_string, m_eight_bit_name, m_change_type, m_splice)}


def plan(seeds: dict, count: int, seed: int) -> list:
    """[(index, seed name, mutator name, detail)]: first a truncation at every section
    boundary of every seed, then random mutants (1-3 mutations each)."""
    items = []
    for name in sorted(seeds):
        for cut in section_boundaries(seeds[name]):
            items.append((name, "truncate_section", cut))
    rng = random.Random(seed)
    while len(items) < count:
        items.append((rng.choice(sorted(seeds)), rng.choice(sorted(MUTATORS)), None))
    return [(i, *it) for i, it in enumerate(items[:count])]


def mutant(seeds: dict, item, seed: int) -> bytes:
    """The bytes of one planned mutant (deterministic in ``(seed, index)``)."""
    index, name, mut, detail = item
    data = seeds[name]
    if mut == "truncate_section":
        return data[:detail]
    rng = random.Random(f"{seed}:{index}")
    out = MUTATORS[mut](rng, data, seeds)
    for _ in range(rng.choice([0, 0, 0, 1, 2])):  # sometimes stack more mutations
        out = MUTATORS[rng.choice(sorted(MUTATORS))](rng, out or data, seeds)
    return out


# ----------------------------------------------------------------------------- worker
def _call(argv):
    """Run the CLI in process: (exit code, stdout, stderr, seconds). Both Python's
    ``sys.stdout``/``sys.stderr`` and the file descriptors 1 and 2 (C-level output of
    OCCT or numpy) are captured."""
    import contextlib
    import io
    from wireframe_fair.cli import main
    t0 = time.perf_counter()
    py_out, py_err = io.StringIO(), io.StringIO()
    with tempfile.TemporaryFile() as out, tempfile.TemporaryFile() as err:
        sys.stdout.flush()
        sys.stderr.flush()
        saved = os.dup(1), os.dup(2)
        os.dup2(out.fileno(), 1)
        os.dup2(err.fileno(), 2)
        try:
            try:
                with contextlib.redirect_stdout(py_out), contextlib.redirect_stderr(py_err):
                    code = main(argv)
            except SystemExit as exc:  # argparse
                code = exc.code if isinstance(exc.code, int) else 2
            except BaseException as exc:  # noqa: BLE001 - escaping main() is a finding
                import traceback
                py_err.write(traceback.format_exc())
                code = f"raised {type(exc).__name__}"
            sys.stdout.flush()
            sys.stderr.flush()
        finally:
            os.dup2(saved[0], 1)
            os.dup2(saved[1], 2)
            os.close(saved[0])
            os.close(saved[1])
        out.seek(0)
        err.seek(0)
        return (code, py_out.getvalue() + out.read().decode("utf-8", "replace"),
                py_err.getvalue() + err.read().decode("utf-8", "replace"),
                time.perf_counter() - t0)


def _sha(path) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def run_mutant(data: bytes, work: str) -> dict:
    """The three commands on one mutant in ``work`` (emptied first): per command the
    exit code, time, first stderr line, and the contract violations found."""
    shutil.rmtree(work, ignore_errors=True)
    os.makedirs(work)
    inp = os.path.join(work, "in.step")
    with open(inp, "wb") as fh:
        fh.write(data)
    sha = _sha(inp)
    outs = {"inspect": None, "convert": os.path.join(work, "convert.step"),
            "fair": os.path.join(work, "fair.step")}
    argvs = {"inspect": ["inspect", inp], "convert": ["convert", inp, outs["convert"]],
             "fair": ["fair", inp, "-o", outs["fair"], "-q"]}
    res, bad, kept = {}, [], {"in.step"}
    for cmd in COMMANDS:
        code, out, err, secs = _call(argvs[cmd])
        lines = err.strip().splitlines()
        res[cmd] = {"code": code, "seconds": round(secs, 3), "stderr": lines[0][:300] if lines else ""}
        if code not in DOCUMENTED:
            bad.append(f"{cmd}: undocumented exit {code}")
        if "Traceback" in err or "Traceback" in out:
            bad.append(f"{cmd}: traceback")
        if code == 0 and lines:
            bad.append(f"{cmd}: {len(lines)} stderr line(s) on success")
        if code != 0 and len(lines) != 1:
            bad.append(f"{cmd}: {len(lines)} stderr lines")
        if outs[cmd]:
            if code == 0:
                kept.add(os.path.basename(outs[cmd]))
                if not os.path.isfile(outs[cmd]):
                    bad.append(f"{cmd}: exit 0 without output")
            elif os.path.exists(outs[cmd]):
                bad.append(f"{cmd}: output left behind after exit {code}")
    extra = sorted(set(os.listdir(work)) - kept)
    if extra:
        bad.append(f"files left behind: {extra}")
    tmp = tempfile.gettempdir()
    # pymp-*: multiprocessing's own directory of the reader's forkserver (one per
    # process, removed at its exit), not a leftover of a command
    left = sorted(n for n in os.listdir(tmp) if not n.startswith("pymp-"))
    if left:
        bad.append(f"temporary files left behind: {left[:5]}")
        for name in left:
            p = os.path.join(tmp, name)
            shutil.rmtree(p, ignore_errors=True) if os.path.isdir(p) else os.unlink(p)
    if _sha(inp) != sha:
        bad.append("input changed")
    return {"commands": res, "violations": bad}


def worker(conn, base: str, seed: int, seeds: dict):
    """Worker loop: own process group and TMPDIR; runs mutants sent by index."""
    os.setsid()
    tmp = os.path.join(base, f"tmp-{os.getpid()}")
    os.makedirs(tmp, exist_ok=True)
    os.environ["TMPDIR"] = tmp
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    tempfile.tempdir = None
    work = os.path.join(base, f"work-{os.getpid()}")
    while True:
        item = conn.recv()
        if item is None:
            return
        data = mutant(seeds, item, seed)
        out = run_mutant(data, work)
        conn.send((item[0], out))


# ----------------------------------------------------------------------------- driver
class _Slot:
    """One worker process and what it is running."""

    def __init__(self, ctx, base, seed, seeds):
        import multiprocessing as mp
        self.conn, child = mp.Pipe()
        self.proc = ctx.Process(target=worker, args=(child, base, seed, seeds), daemon=False)
        self.proc.start()
        self.item, self.started = None, 0.0

    def send(self, item):
        self.item, self.started = item, time.monotonic()
        self.conn.send(item)

    def kill(self):
        import signal
        try:
            os.killpg(self.proc.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
        self.proc.join()


def run(count: int, seed: int, jobs: int, limit: float, only=None, keep=None, log=None,
        budget: float | None = None, progress=False) -> dict:
    """Run the plan in ``jobs`` workers; returns the summary (see :func:`summarize`).
    ``budget``: stop handing out mutants after this many seconds (what ran is counted)."""
    import multiprocessing as mp
    from multiprocessing.connection import wait
    seeds = seed_files()
    items = plan(seeds, count, seed)
    if only is not None:
        items = [items[i] for i in only]
    ctx = mp.get_context("spawn")
    base = tempfile.mkdtemp(prefix="wff-fuzz-")
    results, todo, t0 = {}, list(reversed(items)), time.monotonic()
    slots = [_Slot(ctx, base, seed, seeds) for _ in range(max(1, jobs))]
    logf = open(log, "a") if log else None
    try:
        while True:
            for s in slots:
                if s.item is None and todo and (budget is None or time.monotonic() - t0 < budget):
                    s.send(todo.pop())
            busy = [s for s in slots if s.item is not None]
            if not busy:
                break
            ready = wait([s.conn for s in busy], timeout=1.0)
            for s in busy:
                done = None
                if s.conn in ready:
                    try:
                        index, out = s.conn.recv()
                        done = (index, out)
                    except EOFError:
                        done = (s.item[0], {"commands": {}, "violations": ["worker died"]})
                elif time.monotonic() - s.started > limit:
                    done = (s.item[0], {"commands": {}, "violations": [f"hang: over {limit:g} s"]})
                if done is None:
                    continue
                item = s.item
                out = {**done[1], "index": item[0], "seed_file": item[1], "mutator": item[2]}
                results[item[0]] = out
                if logf:
                    logf.write(json.dumps(out) + "\n")
                    logf.flush()
                if out["violations"] and keep:
                    os.makedirs(keep, exist_ok=True)
                    Path(keep, f"mutant-{seed}-{item[0]}.step").write_bytes(mutant(seeds, item, seed))
                if progress and len(results) % 100 == 0:
                    print(f"{len(results)} mutants, {time.monotonic() - t0:.0f} s", file=sys.stderr)
                s.item = None
                if out["violations"] and ("hang" in out["violations"][0]
                                          or "worker died" in out["violations"][0]):
                    s.kill()
                    slots[slots.index(s)] = _Slot(ctx, base, seed, seeds)
    finally:
        for s in slots:
            if s.proc.is_alive():
                try:
                    s.conn.send(None)
                except (BrokenPipeError, OSError):
                    pass
                s.proc.join(timeout=10)
                if s.proc.is_alive():
                    s.kill()
        if logf:
            logf.close()
        shutil.rmtree(base, ignore_errors=True)
    return summarize(results, time.monotonic() - t0, count, seed, jobs)


def summarize(results: dict, seconds: float, planned: int, seed: int, jobs: int) -> dict:
    """Counts per exit code and command, violations by kind, mutators, time."""
    codes = {c: {} for c in COMMANDS}
    kinds, failing = {}, []
    for r in results.values():
        for c, v in r["commands"].items():
            codes[c][str(v["code"])] = codes[c].get(str(v["code"]), 0) + 1
        for v in r["violations"]:
            kind = re.sub(r"\d+", "N", v)[:60]
            kinds[kind] = kinds.get(kind, 0) + 1
        if r["violations"]:
            failing.append((r["index"], r["seed_file"], r["mutator"], r["violations"]))
    return {"mutants": len(results), "planned": planned, "seed": seed, "jobs": jobs,
            "seconds": round(seconds, 1), "codes": codes, "violations": kinds,
            "failing": sorted(failing)[:50]}


def table(summary: dict, command: str) -> str:
    codes = sorted({int(k) for c in summary["codes"].values() for k in c
                    if k.lstrip("-").isdigit()})
    head = "| command | " + " | ".join(f"exit {k}" for k in codes) + " |"
    rows = [head, "|---|" + "---|" * len(codes)]
    for c in COMMANDS:
        rows.append(f"| `{c}` | " + " | ".join(str(summary["codes"][c].get(str(k), 0))
                                               for k in codes) + " |")
    v = summary["violations"]
    count = lambda *words: sum(n for k, n in v.items() if any(w in k for w in words))  # noqa: E731
    took = f", {summary['seconds']:.0f} s wall clock" if summary["seconds"] else ""
    text = [f"`{command}`: {summary['mutants']} mutants (of {summary['planned']} planned), "
            f"seed {summary['seed']}, {summary['jobs']} workers{took}.", "", *rows, "",
            f"Tracebacks: {count('traceback')}; undocumented exit codes: "
            f"{count('undocumented')}; hangs: {count('hang', 'worker died')}; outputs or "
            f"files left behind: {count('left behind', 'without output')}; changed inputs: "
            f"{count('input changed')}; wrong number of stderr lines: {count('stderr')}."]
    return "\n".join(text)


def _write_doc(summary: dict, command: str):
    sys.path.insert(0, str(Path(__file__).parent))
    from _peers import replace_section
    doc = ROOT / "docs" / "step-io.md"
    intro = ("Measured by `benchmarks/fuzz_step.py` (module docstring: mutators, checks). "
             "Each mutant runs `inspect`, `convert` and `fair` in process (`cli.main`), "
             "two workers; exit codes as in README \"Exit codes\".")
    replace_section(doc, HEADING, f"{HEADING}\n\n{intro}\n\n{table(summary, command)}\n")


def _merge(args, argv) -> int:
    results = {}
    for log in args.merge:
        with open(log) as fh:
            for line in fh:
                r = json.loads(line)
                results[r["index"]] = r
    summary = summarize(results, 0.0, args.count, args.seed, args.jobs)
    print(json.dumps(summary, indent=1))
    if args.write:
        cmd = "python benchmarks/fuzz_step.py " + " ".join(
            a for a in (argv if argv is not None else sys.argv[1:]) if a != "--write")
        _write_doc(summary, cmd)
    return 0 if not summary["failing"] else 1


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--count", type=int, default=10000)
    p.add_argument("--seed", type=int, default=15)
    p.add_argument("--jobs", type=int, default=2)
    p.add_argument("--limit", type=float, default=600.0,
                   help="seconds for one mutant's three calls before it is a hang")
    p.add_argument("--budget", type=float, default=None,
                   help="stop handing out mutants after this many seconds")
    p.add_argument("--only", type=int, nargs="*", help="run only these mutant indices")
    p.add_argument("--start", type=int, default=0,
                   help="skip the first START mutants of the plan (continue a run)")
    p.add_argument("--keep", metavar="DIR", help="keep failing mutants here")
    p.add_argument("--log", metavar="FILE.jsonl", help="append one JSON line per mutant")
    p.add_argument("--write", action="store_true", help="update docs/step-io.md")
    p.add_argument("--merge", metavar="FILE.jsonl", nargs="+",
                   help="no run: summarize these --log files (a later line of a mutant "
                        "replaces an earlier one, e.g. a re-run after a fix)")
    args = p.parse_args(argv)
    if args.merge:
        return _merge(args, argv)
    only = args.only if args.only is not None else (
        range(args.start, args.count) if args.start else None)
    summary = run(args.count, args.seed, args.jobs, args.limit, only, args.keep,
                  args.log, args.budget, progress=True)
    print(json.dumps(summary, indent=1))
    if args.write:
        cmd = "python benchmarks/fuzz_step.py " + " ".join(argv if argv is not None else sys.argv[1:])
        _write_doc(summary, cmd.replace(" --write", ""))
    return 0 if not summary["failing"] else 1


if __name__ == "__main__":
    sys.exit(main())
