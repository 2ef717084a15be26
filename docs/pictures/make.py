"""Make the pictures of docs/pictures.md: ``python docs/pictures/make.py`` (needs chromium + playwright, and ir-sim)."""

import json
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np
from PIL import Image

import sraf
from sraf.evaluate.replay import replay
from sraf.plot.plans import animate_plan, save_plan_figure
from sraf.plot.viewer import front_html, plan_html, save_html

HERE = Path(__file__).resolve().parent


def small(path: Path) -> None:
    """Quantise a PNG to 256 colours: a third of the bytes, the same picture to the eye."""
    with Image.open(path) as img:
        img.convert("RGB").quantize(256, method=Image.Quantize.MEDIANCUT).save(path, optimize=True)


def frame(gif: Path, n: int, out: Path) -> None:
    with Image.open(gif) as g:
        for i in range(min(n, g.n_frames - 1) + 1):
            g.seek(i)
        g.convert("RGB").save(out)
    small(out)


def screenshot(html: Path, out: Path, step=None, click=None) -> None:
    from playwright.sync_api import sync_playwright
    with sync_playwright() as p:
        b = p.chromium.launch(executable_path=shutil.which("chromium"), args=["--headless", "--no-sandbox",
                                                                              "--disable-gpu"])
        pg = b.new_page(viewport={"width": 1200, "height": 860})
        pg.goto(html.as_uri())
        pg.wait_for_selector("body[data-ready='1']")
        if click is not None:
            pg.locator("#front circle.front-point").nth(click).click()
        if step is not None:
            pg.fill("#slider", str(step))
            pg.dispatch_event("#slider", "input")
        box = pg.locator("#overlay").bounding_box()
        pg.mouse.move(box["x"] + box["width"] * 0.7, box["y"] + box["height"] * 0.3)
        pg.screenshot(path=str(out))
        b.close()
    small(out)


def main() -> int:
    tmap = sraf.paper_environment(1)
    res = sraf.plan(tmap, "wedge", robots=3, rotation_step=90)
    save_plan_figure(res, tmap, HERE / "plan.png")
    small(HERE / "plan.png")

    harm = np.zeros((16, 14))
    obstacles = np.zeros((16, 14), dtype=bool)
    obstacles[6:9, 4] = obstacles[3, 8:11] = True
    threats = [sraf.Threat((7, 1), 4.5, "linear", 1.0, 0.7), sraf.Threat((3, 11), 3.5, "linear", 1.0, 0.6)]
    field = sraf.threat_field(harm.shape, threats, obstacles=obstacles, name="two threats")
    res2 = sraf.plan(field, "line", robots=3, rotation_step=90, start=(14, 2), goal=(0, 11))
    marks = [{"position": [7, 1], "range": 4.5, "line_of_sight": True}, {"position": [3, 11], "range": 3.5}]
    save_plan_figure(res2, field, HERE / "threats.png", threats=marks)
    small(HERE / "threats.png")

    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        animate_plan(res, tmap, tmp / "a.gif", max_frames=20)
        frame(tmp / "a.gif", 9, HERE / "animation_frame.png")
        rep = replay(res, tmap, gif=tmp / "r.gif", frames_per_step=1)
        assert rep.gif
        frame(tmp / "r.gif", 12, HERE / "replay_frame.png")
        save_html(tmp / "v.html", plan_html(res, tmap))
        screenshot(tmp / "v.html", HERE / "viewer.png", step=10)
        # a hand-made two-point front (what sraf front --json holds): the shortest path (planned on a
        # harm-free copy of the map), then the safest, which takes longer
        near = sraf.paper_environment(2, size=14)
        ends = dict(start=(12, 2), goal=(0, 11))
        short = sraf.plan(np.zeros(near.shape), "column", robots=2, **ends)
        safe = sraf.plan(near, "column", robots=2, **ends)
        rows = sraf.model.moves.move_model("discrete").step_log_survival(near, np.asarray(short.cells))
        points = [(short, float(rows.sum())), (safe, safe.log_objective)]
        assert short.steps < safe.steps and points[0][1] < points[1][1]
        front = {"points": [{"steps": p.steps, "objective": float(np.exp(lo)), "log_objective": lo,
                             "poses": [list(x) for x in p.poses], "cells": [[list(c) for c in s] for s in p.cells],
                             "settings": {**p.settings, "map": near.name}} for p, lo in points]}
        save_html(tmp / "f.html", front_html(front, near))
        screenshot(tmp / "f.html", HERE / "viewer_front.png", click=0)
        db = tmp / "s.sqlite"
        root = HERE.parent.parent
        env = {"PYTHONPATH": str(root / "src")}
        subprocess.run([sys.executable, "-m", "sraf.cli", "experiment", str(root / "examples" / "sweep.toml"),
                        "--db", str(db), "--quiet"], check=True, env=env)
        subprocess.run([sys.executable, "-m", "sraf.cli", "experiment", "--report", str(db), "--out", str(tmp / "rep")],
                       check=True, env=env, capture_output=True)
        shutil.copy(tmp / "rep" / "summary.png", HERE / "sweep_summary.png")
        small(HERE / "sweep_summary.png")
        subprocess.run([sys.executable, "-m", "sraf.cli", "reproduce", "--out", str(tmp / "repro"), "--runs", "10",
                        "--no-sim", "--robustness-seeds", "1", "-q"], check=True, env=env, capture_output=True)
        for name in ("fig7_metric.png", "paths_env1.png"):
            shutil.copy(tmp / "repro" / name, HERE / name)
            small(HERE / name)
    print(json.dumps(sorted(p.name for p in HERE.glob("*.png"))))
    return 0


if __name__ == "__main__":
    sys.exit(main())
