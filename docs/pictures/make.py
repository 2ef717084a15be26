"""Make every picture in the repository: ``python docs/pictures/make.py [NAME ...]``.

Writes the README's pictures (``examples/*.png``), those of docs/pictures.md
(``docs/pictures/*.png``) and ``docs/pictures/manifest.json``: for each
picture, the command or call that makes it and what it shows (each plan's
poses and objective, or the numbers a chart plots).  ``tests/test_pictures.py``
computes what each picture shows again and compares it with the manifest, so
a picture that no longer shows what its command makes fails the suite: run
this script after a change to the planner that changes a plan, and commit the
pictures with the manifest.  With NAMEs (``corridor.png`` ...) only those are
made (their manifest entries replaced, the others kept).

Needs chromium and playwright (the viewer's screenshots) and ir-sim (the replay).
"""

from __future__ import annotations

import contextlib
import csv
import functools
import io
import json
import math
import re
import shutil
import sys
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import NamedTuple

import numpy as np
from PIL import Image

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent.parent
if str(ROOT / "src") not in sys.path:  # the repository's sraf, not an installed one
    sys.path.insert(0, str(ROOT / "src"))

import sraf  # noqa: E402
from sraf.cli import main as cli_main  # noqa: E402

MANIFEST = HERE / "manifest.json"
EXAMPLES = ROOT / "examples"


class Picture(NamedTuple):
    """A committed picture: where it is, what makes it, what it shows (``shows()``) and how it is drawn."""

    path: str  # relative to the repository
    made_by: str
    shows: Callable[[], dict]
    draw: Callable[[Path], None]


# --------------------------------------------------------------------------- helpers

def cli(*args: str) -> str:
    """Run ``sraf ARGS`` in this process (the repository's code) and return what it printed."""
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        code = cli_main([str(a) for a in args])
    if code:
        raise SystemExit(f"sraf {' '.join(map(str, args))}: exit {code}")
    return out.getvalue()


def _log(v) -> float | str:
    v = float(v)
    return "-inf" if v == -math.inf else v


def plan_record(plan) -> dict:
    """What the manifest keeps of a plan (a PlanResult, or the dict of ``--json``): poses, steps, ln objective."""
    d = plan if isinstance(plan, dict) else plan.to_dict()
    if "poses" not in d and isinstance(d.get("best"), dict):
        d = d["best"]
    return {"steps": int(d["steps"]), "log_objective": _log(d["log_objective"]),
            "poses": [[int(x) for x in p] for p in d["poses"]]}


def cli_plan(*args: str) -> dict:
    return plan_record(json.loads(cli("plan", *args, "--json", "--quiet")))


def small(path: Path) -> None:
    """Quantise a PNG to 256 colours: a third of the bytes, the same picture to the eye."""
    with Image.open(path) as img:
        img.convert("RGB").quantize(256, method=Image.Quantize.MEDIANCUT).save(path, optimize=True)


def frame(gif: Path, n: int, out: Path) -> None:
    """Frame ``n`` of a GIF as a PNG."""
    with Image.open(gif) as g:
        g.seek(min(n, g.n_frames - 1))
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


# --------------------------------------------------------------------------- the README's pictures (examples/)

def _cli_picture(name: str, args: tuple[str, ...], readme: str) -> Picture:
    def draw(out: Path) -> None:
        cli("plan", *args, "--plot", out, "--quiet")
        small(out)
    return Picture(f"examples/{name}", readme, lambda: {"plans": {"plan": cli_plan(*args)}}, draw)


SHIELD = str(EXAMPLES / "shield.toml")
CORRIDOR = str(EXAMPLES / "corridor.toml")
PATROL = str(EXAMPLES / "patrol.toml")
PATROL_FRAME = 7  # the frame the README shows: the guard passes the bunker's mouth


def _patrol_frame(out: Path) -> None:
    with tempfile.TemporaryDirectory() as tmp:
        gif = Path(tmp) / "patrol.gif"
        cli("plan", PATROL, "--animate", gif, "--quiet")
        frame(gif, PATROL_FRAME, out)


def _front_record() -> dict:
    front = json.loads(cli("front", PATROL, "--horizon", "24", "--json", "--quiet"))
    return {"horizon": front["horizon"], "plans": {f"{p['steps']} steps": plan_record(p) for p in front["points"]}}


def _patrol_front(out: Path) -> None:
    cli("front", PATROL, "--horizon", "24", "--plot", out, "--quiet")
    small(out)


def _field_map(out: Path) -> None:
    from sraf.formats.mapfiles import load_map, save_map
    save_map(load_map(EXAMPLES / "field.csv"), out)


def _field_record() -> dict:
    from sraf.formats.mapfiles import load_map
    harm = load_map(EXAMPLES / "field.csv").harm
    return {"map": {"shape": list(harm.shape), "harm": np.round(harm, 6).tolist()}}


# --------------------------------------------------------------------------- docs/pictures.md's pictures

@functools.cache
def _env1_wedge():
    tmap = sraf.paper_environment(1)
    return tmap, sraf.plan(tmap, "wedge", robots=3, rotation_step=90)


def _plan_png(out: Path) -> None:
    from sraf.plot.plans import save_plan_figure
    tmap, res = _env1_wedge()
    save_plan_figure(res, tmap, out)
    small(out)


def _two_threats():
    harm = np.zeros((16, 14))
    obstacles = np.zeros((16, 14), dtype=bool)
    obstacles[6:9, 4] = obstacles[3, 8:11] = True
    threats = [sraf.Threat((7, 1), 4.5, "linear", 1.0, 0.7), sraf.Threat((3, 11), 3.5, "linear", 1.0, 0.6)]
    field = sraf.threat_field(harm.shape, threats, obstacles=obstacles, name="two threats")
    res = sraf.plan(field, "line", robots=3, rotation_step=90, start=(14, 2), goal=(0, 11))
    marks = [{"position": [7, 1], "range": 4.5, "line_of_sight": True}, {"position": [3, 11], "range": 3.5}]
    return field, res, marks


def _threats_png(out: Path) -> None:
    from sraf.plot.plans import save_plan_figure
    field, res, marks = _two_threats()
    save_plan_figure(res, field, out, threats=marks)
    small(out)


@functools.cache
def _shield_plan():
    from sraf.formats.scenario import load_scenario
    from sraf.search.ranking import solve_scenario
    sc = load_scenario(SHIELD)
    tmap = sc.threat_map()
    return tmap, solve_scenario(sc, tmap)[0]


def _losses_png(out: Path) -> None:
    from sraf.plot.plans import save_plan_figure
    tmap, res = _shield_plan()
    save_plan_figure(res, tmap, out, losses=True)
    small(out)


def _losses_record() -> dict:
    _, res = _shield_plan()
    lo = res.losses
    names = lo["sources"]  # what the bars show, as ln survival (<= 0) of each source
    return {"plans": {"plan": plan_record(res)},
            "values": {"total": {n: _log(-x) for n, x in zip(names, lo["total"])},
                       **{f"robot {i}": {n: _log(-x) for n, x in zip(names, row)}
                          for i, row in enumerate(lo["by_robot"])}}}


def _animation_frame(out: Path) -> None:
    from sraf.plot.plans import animate_plan
    tmap, res = _env1_wedge()
    with tempfile.TemporaryDirectory() as tmp:
        animate_plan(res, tmap, Path(tmp) / "a.gif", max_frames=20)
        frame(Path(tmp) / "a.gif", 9, out)


def _replay_frame(out: Path) -> None:
    from sraf.evaluate.replay import replay
    tmap, res = _env1_wedge()
    with tempfile.TemporaryDirectory() as tmp:
        rep = replay(res, tmap, gif=Path(tmp) / "r.gif", frames_per_step=1)
        assert rep.gif
        frame(Path(tmp) / "r.gif", 12, out)


def _viewer_png(out: Path) -> None:
    from sraf.plot.viewer import plan_html, save_html
    tmap, res = _env1_wedge()
    with tempfile.TemporaryDirectory() as tmp:
        save_html(Path(tmp) / "v.html", plan_html(res, tmap))
        screenshot(Path(tmp) / "v.html", out, step=10)


def _hand_front():
    """A hand-made two-point front (what sraf front --json holds): the shortest path, then the safest.

    The shortest is planned on a harm-free copy of the map, the safest on the map; it takes longer.
    """
    near = sraf.paper_environment(2, size=14)
    ends = dict(start=(12, 2), goal=(0, 11))
    short = sraf.plan(np.zeros(near.shape), "column", robots=2, **ends)
    safe = sraf.plan(near, "column", robots=2, **ends)
    rows = sraf.model.moves.move_model("discrete").step_log_survival(near, np.asarray(short.cells))
    points = [(short, float(rows.sum())), (safe, safe.log_objective)]
    assert short.steps < safe.steps and points[0][1] < points[1][1]
    front = {"points": [{"steps": p.steps, "objective": float(np.exp(lo)), "log_objective": lo,
                         "poses": [list(x) for x in p.poses], "cells": [[list(c) for c in s] for s in p.cells],
                         "settings": {**p.to_dict()["settings"], "map": near.name}} for p, lo in points]}
    return near, front


def _viewer_front(out: Path) -> None:
    from sraf.plot.viewer import front_html, save_html
    near, front = _hand_front()
    with tempfile.TemporaryDirectory() as tmp:
        save_html(Path(tmp) / "f.html", front_html(front, near))
        screenshot(Path(tmp) / "f.html", out, click=0)


def _sweep(tmp: Path) -> Path:
    """``sraf experiment examples/sweep.toml`` then its report, in ``tmp``: the report's directory."""
    db = tmp / "s.sqlite"
    cli("experiment", EXAMPLES / "sweep.toml", "--db", db, "--quiet")
    cli("experiment", "--report", db, "--out", tmp / "rep")
    return tmp / "rep"


def _sweep_record() -> dict:
    with tempfile.TemporaryDirectory() as tmp:
        with open(_sweep(Path(tmp)) / "summary.csv", newline="", encoding="utf-8") as fh:
            rows = list(csv.DictReader(fh))
    keys = ("formation", "rotation_step", "model", "team", "path")
    def number(v: str):
        return None if v in ("", None) else _log(v)
    return {"values": {"/".join(r[k] for k in keys): {m: number(r[m]) for m in ("mean_log_team_survival", "mean_metric")
                                                      if m in r} for r in rows}}


def _sweep_summary(out: Path) -> None:
    with tempfile.TemporaryDirectory() as tmp:
        shutil.copy(_sweep(Path(tmp)) / "summary.png", out)
    small(out)


REPRODUCE = ("reproduce", "--runs", "10", "--no-sim", "--robustness-seeds", "1", "-q")


def _reproduce(tmp: Path) -> Path:
    cli(*REPRODUCE, "--out", tmp / "repro")
    return tmp / "repro"


@functools.cache
def _reproduce_record() -> dict:
    from sraf.experiments import reproduce as rp
    with tempfile.TemporaryDirectory() as tmp:
        summary = json.loads((_reproduce(Path(tmp)) / "summary.json").read_text(encoding="utf-8"))
    values = {}
    means = ("discrete_mean", "continuous_mean", "p_value")
    for env in summary["environments"]:  # the metric at the top, each other measure under its key
        measures = {"metric": env, **{k: v for k, v in env.items() if isinstance(v, dict) and "discrete_mean" in v}}
        for key, m in measures.items():
            values[f"{env['name']}/{key}"] = {k: m.get(k) for k in means}
    # Figs. 5-6's plans: environment 1, run 1, each model (as sraf reproduce plans them)
    tmap = rp.GENERATORS["smooth"][0](rp.environment_seed(0, 1), 20)
    start, goal = rp._endpoints(0, 1, 10, 20)[0]
    plans = {m: plan_record(rp.run_plan(tmap, rp.PROTOCOL.replace(start=start, goal=goal, model=m)))
             for m in rp.MODELS}
    return {"values": values, "plans": plans}


def _reproduce_picture(name: str) -> Callable[[Path], None]:
    def draw(out: Path) -> None:
        with tempfile.TemporaryDirectory() as tmp:
            shutil.copy(_reproduce(Path(tmp)) / name, out)
        small(out)
    return draw


def _env1_record() -> dict:
    _, res = _env1_wedge()
    return {"plans": {"plan": plan_record(res)}}


def _threats_record() -> dict:
    _, res, _ = _two_threats()
    return {"plans": {"plan": plan_record(res)}}


def _front_hand_record() -> dict:
    _, front = _hand_front()
    return {"plans": {f"{p['steps']} steps": plan_record(p) for p in front["points"]}}


REPRODUCE_CMD = "sraf " + " ".join(REPRODUCE) + " --out DIR"
PICTURES = [
    _cli_picture("shield.png", (SHIELD,), "sraf plan examples/shield.toml --plot shield.png"),
    _cli_picture("shield-unshielded.png", (SHIELD, "--shielding", "0"),
                 "sraf plan examples/shield.toml --shielding 0 --plot shield-unshielded.png"),
    _cli_picture("corridor.png", (CORRIDOR,), "sraf plan examples/corridor.toml --plot corridor.png"),
    Picture("examples/patrol-frame.png", f"frame {PATROL_FRAME} of sraf plan examples/patrol.toml --animate patrol.gif",
            lambda: {"plans": {"plan": cli_plan(PATROL)}}, _patrol_frame),
    Picture("examples/patrol-front.png", "sraf front examples/patrol.toml --horizon 24 --plot front.png",
            _front_record, _patrol_front),
    Picture("examples/field.png", "examples/field.csv saved as a 16-bit PNG (sraf.formats.mapfiles.save_map)",
            _field_record, _field_map),
    Picture("docs/pictures/plan.png", "save_plan_figure(plan(paper_environment(1), 'wedge', robots=3, rotation_step=90))",
            _env1_record, _plan_png),
    Picture("docs/pictures/threats.png", "save_plan_figure of a line of 3 between two threats (make.py: _two_threats)",
            _threats_record, _threats_png),
    Picture("docs/pictures/losses.png", "save_plan_figure(examples/shield.toml's plan, losses=True)",
            _losses_record, _losses_png),
    Picture("docs/pictures/animation_frame.png", "frame 9 of animate_plan(paper environment 1's wedge, max_frames=20)",
            _env1_record, _animation_frame),
    Picture("docs/pictures/replay_frame.png", "frame 12 of replay(paper environment 1's wedge, gif=..., frames_per_step=1)",
            _env1_record, _replay_frame),
    Picture("docs/pictures/viewer.png", "plan_html(paper environment 1's wedge), step 10, in headless Chromium",
            _env1_record, _viewer_png),
    Picture("docs/pictures/viewer_front.png", "front_html(a hand-made two-point front, make.py: _hand_front), point 0",
            _front_hand_record, _viewer_front),
    Picture("docs/pictures/sweep_summary.png", "sraf experiment examples/sweep.toml; sraf experiment --report: summary.png",
            _sweep_record, _sweep_summary),
    Picture("docs/pictures/fig7_metric.png", REPRODUCE_CMD + ": fig7_metric.png", _reproduce_record,
            _reproduce_picture("fig7_metric.png")),
    Picture("docs/pictures/paths_env1.png", REPRODUCE_CMD + ": paths_env1.png", _reproduce_record,
            _reproduce_picture("paths_env1.png")),
]


def manifest_text(manifest: dict) -> str:
    """The manifest as JSON, one line per list of numbers (a pose, a row of the map)."""
    text = json.dumps(manifest, indent=1, allow_nan=False)
    return re.sub(r"\[\s*(-?[\d.e+-]+(?:,\s*-?[\d.e+-]+)*)\s*\]",
                  lambda m: "[" + ", ".join(x.strip() for x in m[1].split(",")) + "]", text) + "\n"


def main(argv=None) -> int:
    names = set(sys.argv[1:] if argv is None else argv)
    known = {Path(p.path).name for p in PICTURES}
    if names - known:
        print(f"make.py: unknown picture {sorted(names - known)[0]!r}; choose from {', '.join(sorted(known))}",
              file=sys.stderr)
        return 2
    manifest = json.loads(MANIFEST.read_text(encoding="utf-8")) if MANIFEST.exists() and names else {}
    for pic in PICTURES:
        if names and Path(pic.path).name not in names:
            continue
        print(f"{pic.path}: {pic.made_by}", file=sys.stderr)
        pic.draw(ROOT / pic.path)
        manifest[pic.path] = {"made_by": pic.made_by, **pic.shows()}
    manifest = {p.path: manifest[p.path] for p in PICTURES if p.path in manifest}
    MANIFEST.write_text(manifest_text(manifest), encoding="utf-8")
    print(json.dumps(sorted(manifest)))
    return 0


if __name__ == "__main__":
    sys.exit(main())
