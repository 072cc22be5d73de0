"""Size and time to open of report pages in headless Chromium, with screenshots.

``python benchmarks/report_page.py PAGE.html [PAGE.html ...] [--shots DIR]`` opens each
page (a fresh tab, the Debian chromium through playwright, the flags of
tests/test_viewer.py), and prints one Markdown row per page: size, curves, the time
until the 3-D view has drawn (``body[data-view-ready]``, i.e. plotly's first frame),
the time from a click on a curve's table row to the next frame drawn, and the part of
it in the page's script (highlight + curvature plot + table; the rest is drawing), how the
highlight was drawn (``overlay``: a 2-D canvas over the WebGL view), console
errors and network requests, and the CPU seconds the browser's processes spent to open
the page (all of them: renderer, software GL, ...; on a shared machine the wall times
grow with the load, the CPU time much less); "parsed" is when the page's script starts (HTML and
plotly.js parsed), "view drawn" when plotly's first frame is done, both from the
navigation start (``window.wfTimings``). ``--shots`` writes a PNG of the view (before/after) and
one with a curve selected, 900 pixels wide (docs/report.md).
Not run by ``make bench``: it needs the pages of a real run first.
"""

from __future__ import annotations

import argparse
import json
import os
import tempfile
import time
from io import BytesIO
from pathlib import Path

CHROMIUM = "/usr/bin/chromium"
FLAGS = ["--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
         "--disable-background-networking", "--disable-component-update", "--disable-sync"]


def _small_png(png: bytes, path: Path, width: int = 900) -> None:
    from PIL import Image

    im = Image.open(BytesIO(png)).convert("RGB")
    if im.width > width:
        im = im.resize((width, round(im.height * width / im.width)), Image.LANCZOS)
    # an octree palette keeps the few magenta (selected) pixels that median cut drops
    im.quantize(colors=128, method=Image.Quantize.FASTOCTREE).save(path, optimize=True)


def _browser_cpu() -> float:
    """CPU seconds used so far by the browser's processes (children of this one)."""
    import psutil

    total = 0.0
    for p in psutil.Process().children(recursive=True):
        try:
            t = p.cpu_times()
            total += t.user + t.system
        except psutil.Error:
            pass
    return total


_SELECT = """(i) => new Promise(done => {
  const t0 = performance.now();
  document.querySelector(`tr[data-curve='${i}']`).click();
  const t1 = performance.now();
  requestAnimationFrame(() => requestAnimationFrame(() =>
    done([(performance.now() - t0) / 1e3, (t1 - t0) / 1e3, window.wfTimings.highlightPath || ""])));
})"""


def measure(ctx, path: Path, shots: Path | None, select: int | None, show=()) -> dict:
    page = ctx.new_page()
    errors, requests = [], []
    page.on("console", lambda m: errors.append(m.text) if m.type == "error" else None)
    page.on("pageerror", lambda e: errors.append(str(e)))
    page.on("request", lambda r: requests.append(r.url))
    uri = path.resolve().as_uri()
    c0, t0 = _browser_cpu(), time.perf_counter()
    page.goto(uri, wait_until="commit", timeout=600_000)
    page.wait_for_selector("body[data-view-ready='1']", timeout=600_000)
    opened, cpu = time.perf_counter() - t0, _browser_cpu() - c0
    data = json.loads(page.evaluate("document.getElementById('wf-data').textContent"))
    n = len(data["curves"])
    timings = page.evaluate("window.wfTimings")
    segments = page.evaluate(
        "document.getElementById('wf-view').data.filter(t => t.mode === 'lines' && t.visible !== false)"
        ".reduce((n, t) => { for (let i = 1; i < t.x.length; i++) if (t.x[i] !== null && "
        "t.x[i - 1] !== null) n++; return n; }, 0)")
    for box in show:
        page.locator(f"input[data-show='{box}']").check()
    if shots:
        page.wait_for_timeout(1500)
        _small_png(page.locator("#wf-view-section").screenshot(), shots / f"{path.stem}.png")
    i = min(select or 0, n - 1)
    # a click on the curve's table row, timed in the page until the frame after it is drawn
    selected, select_js, path_ = page.evaluate(_SELECT, i)
    assert page.evaluate("document.body.dataset.selected") == str(i)
    if shots:
        page.wait_for_timeout(2000)
        _small_png(page.locator("#wf-view-section").screenshot(), shots / f"{path.stem}_selected.png")
    page.close()
    net = [u for u in requests if u != uri and not u.startswith(("data:", "blob:"))]
    return {"page": path.name, "MB": path.stat().st_size / 1e6, "curves": n, "open_s": opened,
            "select_s": selected, "errors": len(errors), "requests": len(net),
            "parsed_s": timings["start"] / 1e3, "drawn_s": timings["drawn"] / 1e3,
            "segments": segments, "cpu_s": cpu, "select_js_s": select_js, "highlight": path_}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("pages", nargs="+", type=Path)
    ap.add_argument("--shots", type=Path, help="write PNG screenshots into this folder")
    ap.add_argument("--select", type=int, help="curve index to select (default 0)")
    ap.add_argument("--show", action="append", default=[],
                    help="check this box before the shots (before, after, combsBefore, ...)")
    args = ap.parse_args(argv)
    from playwright.sync_api import sync_playwright

    if args.shots:
        args.shots.mkdir(parents=True, exist_ok=True)
    print(f"load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores; Chromium {CHROMIUM}")
    print("| page | size [MB] | curves | segments drawn | parsed [s] | view drawn [s] | "
          "open (driver) [s] | browser CPU to open [s] | select a curve [s] | of which script [s] | "
          "highlight | console errors | requests |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    with sync_playwright() as p:
        ctx = p.chromium.launch_persistent_context(
            tempfile.mkdtemp(prefix="wf-bench-"), executable_path=CHROMIUM,
            headless=True, args=FLAGS, viewport={"width": 1400, "height": 1000})
        for path in args.pages:
            r = measure(ctx, path, args.shots, args.select if args.select is not None else 0,
                        args.show)
            print(f"| {r['page']} | {r['MB']:.1f} | {r['curves']} | {r['segments']} | "
                  f"{r['parsed_s']:.1f} | {r['drawn_s']:.1f} | {r['open_s']:.1f} | {r['cpu_s']:.1f} | "
                  f"{r['select_s']:.2f} | {r['select_js_s']:.2f} | {r['highlight']} | {r['errors']} | "
                  f"{r['requests']} |",
                  flush=True)
        ctx.close()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
