"""Benchmark V1: the browser viewer on a 1000 x 1000 map with a 2,000-step plan, in headless Chromium.

    python bench/viewer.py            # full size: 1000 x 1000, 2,000 steps, 3 robots
    python bench/viewer.py --quick    # 100 x 100, 200 steps

Measures the time to build the page (``sraf.plot.viewer.plan_html``), the file
size, the time from navigation until the page has drawn (its ``data-ready``
flag: PNG decoded, harm inflated, map and paths drawn), and the time of one
slider step (``show(t)``: the overlay redrawn, the survival so far updated),
median of ``--repeats`` runs.  Needs Debian's ``chromium`` and ``playwright``.
Prints a table; the lead folds the row into bench/RESULTS.md.
"""

from __future__ import annotations

import argparse
import shutil
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from sraf.plot.viewer import plan_html, save_html

ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking", "--disable-component-update",
        "--disable-sync", "--no-first-run"]


def synthetic_plan(n: int, steps: int, k: int = 3, seed: int = 0):
    """A map of uniform harm in [0, 0.5) and a column of ``k`` robots snaking over it for ``steps`` moves."""
    rng = np.random.default_rng(seed)
    harm = rng.uniform(0.0, 0.5, (n, n))
    anchor = []
    r, c, down = n - k, 0, False
    for _ in range(steps + 1):  # a boustrophedon: up a column, one step right, down the next, ...
        anchor.append((r, c))
        nr = r + (1 if down else -1)
        if 0 <= nr <= n - k:
            r = nr
        else:
            c, down = c + 1, not down
    anchor = np.array(anchor)
    cells = anchor[:, None, :] + np.array([[i, 0] for i in range(k)])[None]
    logs = np.log1p(-harm[cells[..., 0], cells[..., 1]])
    plan = {"poses": [[0, int(a), int(b)] for a, b in anchor], "cells": cells.tolist(),
            "settings": {"model": "discrete", "map": f"uniform {n}x{n}"}, "step_log_survival": logs.tolist()}
    return harm, plan


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args(argv)
    n, steps = (100, 200) if args.quick else (1000, 2000)
    harm, plan = synthetic_plan(n, steps)
    builds = []
    for _ in range(args.repeats):
        t = time.perf_counter()
        page = plan_html(plan, harm)
        builds.append(time.perf_counter() - t)
    chromium = shutil.which("chromium")
    if chromium is None:
        print("chromium is not installed (apt-get install chromium)", file=sys.stderr)
        return 1
    from playwright.sync_api import sync_playwright

    loads, slides = [], []
    with tempfile.TemporaryDirectory() as tmp, sync_playwright() as p:
        path = save_html(Path(tmp) / "v1.html", page)
        size = path.stat().st_size
        browser = p.chromium.launch(executable_path=chromium, args=ARGS)
        for _ in range(args.repeats):
            pg = browser.new_page(viewport={"width": 1280, "height": 900})
            t = time.perf_counter()
            pg.goto(path.as_uri())
            pg.wait_for_selector("body[data-ready='1']", timeout=120000)
            loads.append(time.perf_counter() - t)
            # 200 slider positions spread over the plan, timed inside the page
            ms = pg.evaluate(f"""() => {{ const t0 = performance.now();
                for (let i = 0; i < 200; i++) show(Math.floor(i * {steps} / 199));
                return (performance.now() - t0) / 200; }}""")
            slides.append(ms)
            pg.close()
        browser.close()
    row = {"case": "V1", "size": f"{n}x{n}, {steps} steps, 3 robots",
           "build_s": statistics.median(builds), "file_MB": size / 1e6,
           "load_s": statistics.median(loads), "slider_ms": statistics.median(slides)}
    print("| case | map and plan | build page (s) | file (MB) | load in Chromium (s) | one slider step (ms) |")
    print("|---|---|---|---|---|---|")
    print(f"| {row['case']} | {row['size']} | {row['build_s']:.2f} | {row['file_MB']:.2f} | {row['load_s']:.2f} | "
          f"{row['slider_ms']:.1f} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
