"""The browser viewer: built from a plan or its JSON, then checked in a real headless Chromium.

The browser tests load the file (file:// URL), move the slider and check the
displayed step and survival so far against the plan's own numbers, hover a
cell and check its harm, play, take a screenshot that must not be blank, and
check that the page made no network request.  Without Chromium (Debian's
``chromium``) or Playwright they skip, unless ``CI`` is set: then they fail.
"""

from __future__ import annotations

import io
import json
import os
import re
import shutil
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

import sraf
from sraf.cli import main
from sraf.plot.plans import robot_survival_so_far, survival_so_far
from sraf.plot.style import ROBOT_COLORS, map_index
from sraf.plot.viewer import ViewerError, front_html, plan_html, save_html
from sraf.search.ranking import solve_scenario

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking", "--disable-component-update",
        "--disable-sync", "--no-first-run"]


def _need_browser(why: str):
    if os.environ.get("CI"):
        pytest.fail(f"CI is set and {why}: the browser tests must run (.ci/run installs chromium)")
    pytest.skip(why)


@pytest.fixture(scope="module")
def browser():
    try:
        from playwright.sync_api import sync_playwright
    except ImportError:
        _need_browser("playwright is not installed (pip install -e '.[test]')")
    if CHROMIUM is None:
        _need_browser("chromium is not installed (apt-get install chromium)")
    with sync_playwright() as p:
        b = p.chromium.launch(executable_path=CHROMIUM, args=ARGS)
        yield b
        b.close()


class Page:
    """A loaded viewer page, with the requests it made and the errors it raised."""

    def __init__(self, browser, path):
        self.page = browser.new_page(viewport={"width": 1280, "height": 900})
        self.requests: list[str] = []
        self.errors: list[str] = []
        self.page.on("request", lambda r: self.requests.append(r.url))
        self.page.on("pageerror", lambda e: self.errors.append(str(e)))
        self.page.on("console", lambda m: self.errors.append(m.text) if m.type == "error" else None)
        self.url = path.resolve().as_uri()
        self.page.goto(self.url)
        self.page.wait_for_selector("body[data-ready='1']", timeout=60000)

    def text(self, sel: str) -> str:
        return self.page.inner_text(sel)

    def slide(self, t: int) -> None:
        self.page.fill("#slider", str(t))
        self.page.dispatch_event("#slider", "input")

    def hover_cell(self, r: int, c: int) -> str:
        box = self.page.locator("#overlay").bounding_box()
        left, top, scale = self.page.evaluate("[PADL, PADT, scale]")
        self.page.mouse.move(box["x"] + left + (c + 0.5) * scale, box["y"] + top + (r + 0.5) * scale)
        return self.text("#hover")

    def close(self) -> None:
        assert not self.errors, self.errors
        # nothing but the file itself (data: images are decoded in the page, never fetched from a network)
        assert all(u == self.url or u.startswith("data:") for u in self.requests), self.requests
        self.page.close()


def number(text: str) -> float:
    m = re.fullmatch(r"exp\((-?[\d.e+-]+)\)", text.strip())
    return 0.0 if m else float(text)


@pytest.fixture(scope="module")
def rotating():
    tmap = sraf.paper_environment(1)
    return tmap, sraf.plan(tmap, "wedge", robots=3, rotation_step=90)


def test_slider_survival_hover_play_and_screenshot(browser, rotating, tmp_path):
    tmap, res = rotating
    out = save_html(tmp_path / "plan.html", plan_html(res, tmap))
    page = Page(browser, out)
    team, per = survival_so_far(res), robot_survival_so_far(res)
    assert page.text("#step-count") == str(res.steps)
    for t in (0, 1, res.steps // 2, res.steps):
        page.slide(t)
        assert page.text("#step-value") == str(t)
        assert number(page.text("#team-value")) == pytest.approx(team[t], rel=1e-5)
        for i in range(3):
            assert number(page.text(f"#robot-value-{i}")) == pytest.approx(per[t, i], rel=1e-5)
    # the last step's values are the plan's own
    assert number(page.text("#team-value")) == pytest.approx(res.team_survival, rel=1e-5)
    for r, c in [(0, 0), (5, 7), (19, 19), (12, 3)]:
        text = page.hover_cell(r, c)
        m = re.fullmatch(r"cell \((\d+), (\d+)\): harm (\S+)", text)
        assert m and (int(m[1]), int(m[2])) == (r, c), text
        assert float(m[3]) == pytest.approx(tmap.harm[r, c], rel=1e-5, abs=1e-7)
    # a rotation step names its pivot robot
    turn = next(t for t in range(1, len(res.poses)) if res.poses[t][0] != res.poses[t - 1][0])
    pivot = next(i for i in range(3) if res.cells[turn][i] == res.cells[turn - 1][i])
    page.slide(turn)
    assert page.text("#marks") == f"this step: rotation about robot {pivot}"
    # play runs the slider forward by itself
    page.slide(0)
    page.page.click("#play")
    for _ in range(100):  # polled from here: the page's CSP forbids the eval a wait_for_function needs
        if int(page.text("#step-value")) >= 3:
            break
        page.page.wait_for_timeout(100)
    assert int(page.text("#step-value")) >= 3
    page.page.click("#play")
    assert page.text("#play") == "play"
    png = page.page.screenshot()
    page.close()
    img = np.asarray(Image.open(io.BytesIO(png)).convert("RGB"), dtype=np.int16)
    assert img.std() > 20  # not blank
    for color in ROBOT_COLORS[:3]:  # each robot's colour is on the screen
        ref = np.array([int(color[i:i + 2], 16) for i in (1, 3, 5)])
        assert (np.abs(img - ref).max(axis=2) < 12).sum() > 30, color


def test_cli_plan_html_and_view_from_json(browser, tmp_path, capsys):
    harm = np.random.default_rng(4).uniform(0, 0.4, (9, 7))
    m = tmp_path / "m.csv"
    np.savetxt(m, harm, delimiter=",")
    direct = tmp_path / "direct.html"
    assert main(["plan", "--map", str(m), "--robots", "2", "--model", "continuous", "--html", str(direct),
                 "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    res_json = tmp_path / "res.json"
    res_json.write_text(json.dumps(data))
    viewed = tmp_path / "viewed.html"
    # the JSON names its map file (settings.map): no --map needed from the same directory
    assert main(["view", str(res_json), "-o", str(viewed), "-q"]) == 0
    for path in (direct, viewed):
        page = Page(browser, path)
        page.slide(data["steps"])
        assert number(page.text("#team-value")) == pytest.approx(data["team_survival"], rel=1e-5)
        page.slide(0)  # continuous: no move yet
        assert number(page.text("#team-value")) == 1.0
        assert "continuous model" in page.text("#model-note")
        page.close()


def test_front_chart_points_open_their_plans(browser, tmp_path, capsys):
    harm = np.random.default_rng(5).uniform(0, 0.5, (8, 8))
    m = tmp_path / "m.csv"
    np.savetxt(m, harm, delimiter=",")
    plans = [sraf.plan(harm, "column", robots=1, start=(7, 3), goal=(0, 3), connectivity=c) for c in (4, 8)]
    plans.sort(key=lambda p: p.steps)
    # a hand-made front in sraf front --json's layout (no per-step values: the viewer re-evaluates on the map)
    front = {"points": [{"steps": p.steps, "objective": p.objective, "log_objective": p.log_objective,
                         "poses": [list(x) for x in p.poses], "cells": [[list(c) for c in s] for s in p.cells],
                         "settings": p.to_dict()["settings"]} for p in plans]}
    src = tmp_path / "front.json"
    src.write_text(json.dumps(front))
    out = tmp_path / "front.html"
    assert main(["view", str(src), "--map", str(m), "-o", str(out), "-q"]) == 0
    page = Page(browser, out)
    points = page.page.locator("#front circle.front-point")
    assert points.count() == len(plans)
    for i, p in enumerate(plans):
        points.nth(i).click()
        assert page.text("#step-count") == str(p.steps)
        page.slide(p.steps)
        assert number(page.text("#team-value")) == pytest.approx(p.team_survival, rel=1e-5)
    page.close()


def test_stack_threats_and_reshape_from_hand_made_json(browser, tmp_path):
    # a fake stack of 3 maps (docs/model.md §5.2), a plan with a wait, a reshape (5.4) and a line-of-sight threat (5.1)
    stack = np.stack([np.full((6, 5), v) for v in (0.1, 0.2, 0.3)])
    stack[2, 0, 0] = 0.75
    plan = {"poses": [[0, 5, 2], [0, 5, 2], [0, 4, 2], [0, 3, 2]],
            "cells": [[[5, 2], [5, 1]], [[5, 2], [5, 1]], [[4, 2], [4, 1]], [[3, 2], [4, 2]]],
            "shapes": [0, 0, 0, 1], "settings": {"model": "discrete", "after": "hold"},
            "threats": [{"position": [0, 4], "range": 3.0, "line_of_sight": True}],
            "step_log_survival": [[-0.1, -0.2], [-0.1, "-inf"], [-0.3, -0.1], [-0.2, -0.2]]}
    out = save_html(tmp_path / "stack.html", plan_html(plan, stack))
    page = Page(browser, out)
    assert page.page.evaluate("[maps.length, plan.threats.length, plan.sight.length]") == [3, 1, 4]
    for t in range(4):
        page.slide(t)
        assert page.text("#hover") and page.hover_cell(0, 0).endswith(f"harm {stack[map_index(t, 3, 'hold'), 0, 0]:g}")
        assert f"map {map_index(t, 3, 'hold')} of 3" in page.text("#map-note")
    page.slide(1)
    assert page.text("#marks") == "this step: wait" and page.text("#robot-value-1") == "0"  # -inf: survival 0
    assert number(page.text("#robot-value-0")) == pytest.approx(np.exp(-0.2), rel=1e-6)
    page.slide(3)
    assert page.text("#marks") == "this step: reshape"
    assert number(page.text("#team-value")) == 0.0
    page.close()


def test_large_map_and_long_path_stay_one_image(browser, tmp_path):
    """1000 x 1000 map, 2,000 steps: the map is one PNG, the page loads and the slider reaches the end."""
    n, steps = 1000, 2000
    harm = np.random.default_rng(0).uniform(0.0, 0.5, (n, n))
    # up column 0 (999 moves), right along row 0 (999 moves), down 2: 2,000 moves
    rows = np.concatenate([np.arange(n - 1, -1, -1), np.zeros(n - 1, dtype=int), [1, 2]])
    cols = np.concatenate([np.zeros(n, dtype=int), np.arange(1, n), [n - 1, n - 1]])
    assert len(rows) == steps + 1
    cells = np.stack([rows, cols], axis=1)[:, None, :]
    logs = np.log1p(-harm[rows, cols])[:, None]
    plan = {"poses": [[0, int(r), int(c)] for r, c in zip(rows, cols)], "cells": cells.tolist(),
            "settings": {"model": "discrete"}, "step_log_survival": logs.tolist()}
    page_text = plan_html(plan, harm)
    assert page_text.count("data:image/png;base64,") == 1 and "<img" not in page_text.split("<script")[0]
    out = save_html(tmp_path / "big.html", page_text)
    page = Page(browser, out)
    assert page.page.evaluate("document.querySelectorAll('*').length") < 200  # no element per cell or step
    page.slide(steps)
    assert page.text("#step-value") == str(steps)
    assert number(page.text("#team-value")) == pytest.approx(np.exp(logs.sum()), rel=1e-5)
    # a cell is under one pixel here: the hover names the cell under the mouse, within a cell of the aim
    m = re.fullmatch(r"cell \((\d+), (\d+)\): harm (\S+)", page.hover_cell(500, 3))
    r, c = int(m[1]), int(m[2])
    assert abs(r - 500) <= 1 and abs(c - 3) <= 1 and float(m[3]) == pytest.approx(harm[r, c], rel=1e-5)
    # the wheel zooms about the cell under the mouse: it stays under the mouse, and cells grow to several pixels
    aim = page.text("#hover")
    for _ in range(12):
        page.page.mouse.wheel(0, -100)
    page.page.wait_for_timeout(200)
    zoom = page.page.evaluate("zoom")
    assert zoom > 10 and page.text("#zoom-note").startswith("zoom")
    box = page.page.locator("#overlay").bounding_box()
    left, top, scale = page.page.evaluate("[PADL, PADT, scale]")
    x, y = box["x"] + left + 3.5 * scale, box["y"] + top + 500.5 * scale
    page.page.mouse.move(x + 0.01, y)
    here = re.fullmatch(r"cell \((\d+), (\d+)\): harm (\S+)", page.text("#hover"))
    r0, c0 = int(here[1]), int(here[2])
    assert abs(r0 - r) <= 1 and abs(c0 - c) <= 1, (aim, page.text("#hover"))
    page.page.mouse.move(x + 0.01 + scale * zoom, y)  # one cell to the right
    right = re.fullmatch(r"cell \((\d+), (\d+)\): harm (\S+)", page.text("#hover"))
    assert (int(right[1]), int(right[2])) == (r0, c0 + 1)
    assert float(right[3]) == pytest.approx(harm[r0, c0 + 1], rel=1e-5)
    page.page.dblclick("#overlay")
    assert page.page.evaluate("zoom") == 1
    page.close()


# ----------------------------------------------------------------------------- without a browser

def test_page_is_self_contained_and_strict(rotating):
    tmap, res = rotating
    page = plan_html(res, tmap)
    assert "http://" not in page.replace("http://www.w3.org/2000/svg", "") and "https://" not in page
    assert "default-src 'none'" in page  # the browser itself refuses any request the page might try
    data = json.loads(re.search(r'<script id="sraf-data" type="application/json">(.*?)</script>', page, re.S)[1])
    plan = data["plans"][0]
    assert plan["cells"] == [[list(c) for c in s] for s in res.cells]
    assert np.exp(plan["team_log"]) == pytest.approx(survival_so_far(res), rel=1e-12)


@pytest.mark.parametrize("bad, needle", [
    ({"poses": [[0, 0, 0]]}, "needs 'poses' and 'cells'"),
    ({"poses": [[0, 0, 0]], "cells": [[[0, 9]]]}, "leave the 3x3 map"),
    ({"poses": [[0, 0, 0], [0, 1, 0]], "cells": [[[0, 0]]]}, "one step per pose"),
    ({"poses": [[0, 0, 0]], "cells": [[[0, 0]]], "step_log_survival": [["x"]]}, "not a table of numbers"),
    ({"poses": [[0, 0, 0]], "cells": [[[0, 0]]], "step_log_survival": [[0.5]]}, "positive log"),
    ({"poses": [[0, 0, 0]], "cells": [[[0, 0]]], "step_log_survival": [[-0.1], [-0.1], [-0.1]]}, "3 rows for 1 poses"),
])
def test_bad_plans_are_one_line_errors(bad, needle):
    with pytest.raises(ViewerError, match=re.escape(needle)):
        plan_html(bad, np.zeros((3, 3)))
    with pytest.raises(ViewerError, match="no points"):
        front_html({"points": []}, np.zeros((3, 3)))


def test_cli_view_errors_are_one_line_and_write_nothing(tmp_path, capsys):
    harm = np.full((4, 3), 0.1)
    m = tmp_path / "m.csv"
    np.savetxt(m, harm, delimiter=",")
    res = sraf.plan(harm, "column", robots=1)
    good = tmp_path / "r.json"
    good.write_text(json.dumps(res.to_dict()))  # its settings.map is "map": not a file
    (tmp_path / "junk.json").write_text("{not json")
    (tmp_path / "other.json").write_text(json.dumps({"sort": "objective"}))
    other_map = tmp_path / "big.csv"
    np.savetxt(other_map, np.zeros((6, 6)), delimiter=",")
    link = tmp_path / "link.html"
    link.symlink_to(m)
    cases = [
        (["view", str(good), "-o", str(tmp_path / "v.html")], "give --map FILE or --scenario"),
        (["view", str(good), "--map", str(m), "-o", str(tmp_path / "v.png")], ".html"),
        (["view", str(tmp_path / "junk.json"), "--map", str(m), "-o", str(tmp_path / "v.html")], "not JSON"),
        (["view", str(tmp_path / "other.json"), "--map", str(m), "-o", str(tmp_path / "v.html")], "no plan in it"),
        (["view", str(good), "--map", str(other_map), "-o", str(tmp_path / "v.html")], "4x3 map"),
        (["view", str(good), "--map", str(m), "-o", str(link)], "would overwrite the map"),
        (["view", str(tmp_path / "missing.json"), "--map", str(m), "-o", str(tmp_path / "v.html")], "no such file"),
        (["plan", "--map", str(m), "--html", str(tmp_path / "x.htm.png")], ".html"),
        (["plan", "--map", str(m), "--html", str(link)], "--html " + str(link) + " would overwrite the map"),
        (["plan", "--map", str(m), "--html", str(tmp_path / "no" / "x.html")], "does not exist"),
    ]
    for argv, needle in cases:
        assert main(argv) == 2, argv
        err = capsys.readouterr().err
        assert needle in err and len(err.strip().splitlines()) == 1, (argv, err)
    assert not (tmp_path / "v.html").exists() and not (tmp_path / "v.png").exists()
    assert main(["view", str(good), "--map", str(m), "-o", str(tmp_path / "v.html"), "-q"]) == 0
    assert (tmp_path / "v.html").read_text(encoding="utf-8").startswith("<!DOCTYPE html>")


def test_threats_come_from_the_argument_the_plan_or_the_map():
    harm = np.zeros((5, 5))
    res = sraf.plan(harm, "column", robots=1, start="bottom", goal="top")

    class MapWithThreats:  # what a map with threat sources (docs/model.md §5.1) looks like to the viewer
        def __init__(self):
            self.harm, self.obstacles = harm, None
            self.threats = [sraf.Threat((2, 2), 1.5, "linear", 1.0, 0.5)]

    def threats_of(page):
        data = json.loads(re.search(r'<script id="sraf-data" type="application/json">(.*?)</script>', page, re.S)[1])
        return [(t["row"], t["col"], t["range"], t["line_of_sight"]) for t in data["plans"][0]["threats"]]

    assert threats_of(plan_html(res, harm)) == []
    assert threats_of(plan_html(res, MapWithThreats())) == [(2.0, 2.0, 1.5, False)]
    given = [{"position": [1, 3], "range": 2.0, "line_of_sight": True}]
    assert threats_of(plan_html(res, MapWithThreats(), threats=given)) == [(1.0, 3.0, 2.0, True)]
    in_json = {**res.to_dict(), "threats": [{"position": [4, 0], "range": 1.0}]}
    assert threats_of(plan_html(in_json, harm)) == [(4.0, 0.0, 1.0, False)]


# --------------------------------------------------------------------------- pictures that read (issue 24, item 10)

EXAMPLES = Path(__file__).resolve().parent.parent / "examples"


def _scenario_plan(name: str):
    from sraf.formats.scenario import load_scenario
    sc = load_scenario(EXAMPLES / f"{name}.toml")
    tmap = sc.threat_map()
    return tmap, solve_scenario(sc, tmap)[0]


def _payload(page_text: str) -> dict:
    return json.loads(re.search(r'<script id="sraf-data" type="application/json">(.*?)</script>', page_text, re.S)[1])


def test_a_threat_off_the_map_is_drawn_inside_the_picture(browser, tmp_path):
    tmap, res = _scenario_plan("shield")  # the sniper stands at row -3, above the map
    out = save_html(tmp_path / "shield.html", plan_html(res, tmap))
    page = Page(browser, out)
    sniper = next(t for t in page.page.evaluate("plan.threats") if t["line_of_sight"])
    assert sniper["row"] < 0
    x, y, cw, ch = page.page.evaluate(f"[X({sniper['col']}), Y({sniper['row']}), CW, CH]")
    assert 8 <= x <= cw - 8 and 8 <= y <= ch - 8, (x, y, cw, ch)
    # and it is drawn there: the black cross of a threat centre on the overlay
    box = page.page.locator("#overlay").bounding_box()
    png = page.page.screenshot(clip={"x": box["x"] + x - 8, "y": box["y"] + y - 8, "width": 16, "height": 16})
    img = np.asarray(Image.open(io.BytesIO(png)).convert("RGB"), dtype=np.int16)
    assert (img.max(axis=2) < 40).sum() >= 12
    page.close()


def test_marks_have_their_own_glyphs_and_legend(browser, tmp_path):
    tmap, res = _scenario_plan("corridor")  # a column that reshapes (docs/model.md §5.4)
    out = save_html(tmp_path / "corridor.html", plan_html(res, tmap))
    page = Page(browser, out)
    key = page.text("#key")
    assert "rotation" in key and "+ reshape" in key and "wait" in key and "ring: start" in key
    shaped = res.reshape_steps[0]
    page.slide(shaped)
    assert page.text("#marks") == "this step: reshape"
    assert page.page.get_attribute("#overlay", "data-mark") == "reshape"
    page.slide(0)
    assert page.page.get_attribute("#overlay", "data-mark") is None
    page.close()


def test_the_front_chart_shows_survival_with_ticks(browser, tmp_path):
    stack, _ = _scenario_plan("patrol")
    front = sraf.front(stack, "column", robots=3, start=(11, 8), goal="top", horizon=20, after="cycle")
    out = save_html(tmp_path / "front.html", front_html(front, stack))
    page = Page(browser, out)
    ys = [float(t) for t in page.page.locator("#front text.y-tick").all_text_contents()]
    xs = [int(t) for t in page.page.locator("#front text.x-tick").all_text_contents()]
    assert ys[0] == 0 and ys[-1] == 1 and len(ys) >= 5  # survival, on a linear axis from 0 to 1
    steps = [p.steps for p in front]
    assert len(xs) >= 3 and xs[0] >= min(steps) and xs[-1] <= max(steps) and xs == sorted(xs)
    assert "survival" in page.page.locator("#front").text_content()
    # each point stands at its survival: its centre's height on the axis
    cys = [float(c.get_attribute("cy")) for c in page.page.locator("#front circle.front-point").all()]
    top, bottom = (float(page.page.locator("#front text.y-tick").nth(i).get_attribute("y")) - 4 for i in (-1, 0))
    for p, cy in zip(front, cys):
        assert (bottom - cy) / (bottom - top) == pytest.approx(p.objective, abs=1e-6)
    page.close()


def test_the_slider_keeps_its_width_as_the_step_changes(browser, rotating, tmp_path):
    tmap, res = rotating
    assert res.steps >= 10  # the step's text grows from one digit to two
    page = Page(browser, save_html(tmp_path / "plan.html", plan_html(res, tmap)))
    widths = []
    for t in (0, 5, 10, res.steps):
        page.slide(t)
        widths.append(page.page.locator("#slider").bounding_box()["width"])
    assert max(widths) - min(widths) < 0.5, widths
    page.close()


def test_the_png_and_the_viewer_draw_the_same_threats():
    """Both read sraf.plot.style.plan_threats: the argument, a stack's (patrols walking), the plan's, the map's."""
    from sraf.plot.plans import plot_plan

    def png_threats(res, tmap, t, threats=None):
        ax = plot_plan(res, tmap, threats=threats, sight_step=t, step=t)
        return sorted(tuple(np.round(ln.get_xydata()[0][::-1], 9)) for ln in ax.lines
                      if ln.get_marker() == "X" and (ln.get_gid() or "").startswith("threat-"))

    def page_threats(page, t):
        return sorted(tuple(np.round(th["track"][t] if th.get("track") else (th["row"], th["col"]), 9))
                      for th in _payload(page)["plans"][0]["threats"])

    harm = np.zeros((6, 6))
    res = sraf.plan(harm, "column", robots=2, start="bottom", goal="top")

    class MapWithThreats:
        def __init__(self):
            self.harm, self.obstacles = harm, None
            self.threats = [sraf.Threat((2, 2), 1.5, "linear", 1.0, 0.5)]

    # a plan with threats of its own, drawn on a map with others: the plan's, in both
    own = sraf.plan(harm, "column", robots=2, start="bottom", goal="top",
                    threats=[sraf.Threat((4, 0), 1.0, "linear", 1.0, 0.2)])
    cases = [(res, MapWithThreats(), None), (res, harm, [{"position": [1, 4], "range": 2.0}]),
             (own, MapWithThreats(), None)]
    for r, m, given in cases:
        assert png_threats(r, m, 0, given) == page_threats(plan_html(r, m, threats=given), 0)
    # a patrol: the guard where it stands at each step, in both
    stack, walk = _scenario_plan("patrol")
    page = plan_html(walk, stack)
    for t in (0, 3, 7, walk.steps):
        assert png_threats(walk, stack, t) == page_threats(page, t) != []


# --------------------------------------------------------------------------- shielded lines of sight, losses (issues 24, 22)

def _overlay_pixels(page, x0, y0, x1, y1, ts) -> np.ndarray:
    """The overlay canvas's RGBA around points ``t`` of the segment (CSS pixels): ``(len(ts), 9, 4)``, a 3x3 patch each.

    A line 1.3 pixels wide may fall between two pixel centres: a patch holds it wherever it is.
    """
    return np.array(page.page.evaluate(
        """([x0, y0, x1, y1, ts]) => { const ctx = over.getContext("2d"), d = window.devicePixelRatio || 1;
             return ts.map(t => { const x = Math.round((x0 + t * (x1 - x0)) * d), y = Math.round((y0 + t * (y1 - y0)) * d);
                                  const px = ctx.getImageData(x - 1, y - 1, 3, 3).data, out = [];
                                  for (let i = 0; i < 36; i += 4) out.push([px[i], px[i + 1], px[i + 2], px[i + 3]]);
                                  return out; }); }""",
        [x0, y0, x1, y1, list(ts)]), dtype=float)


def _rgb(hex_color: str) -> np.ndarray:
    return np.array([int(hex_color[i:i + 2], 16) for i in (1, 3, 5)], dtype=float)


def test_shielded_lines_of_sight_are_dashed_in_the_shielding_robots_colour(browser, tmp_path):
    """As the PNG (sraf.plot.plans._draw_threats): a line a teammate shields is dashed, in that teammate's colour."""
    from sraf.plot.plans import _shields_at, plot_plan

    tmap, res = _scenario_plan("shield")  # a column under a sniper, shielding 1: its rear robots are shielded
    step = 5
    png = {ln.get_gid(): ln for ln in plot_plan(res, tmap, sight_step=step).lines if (ln.get_gid() or "").startswith("sight-")}
    png_shielded = {int(g.split("-")[1]): int(g.rsplit("-", 1)[1]) for g in png if "shielded" in g}
    assert png_shielded and _shields_at(res, tmap, res.cells[step])  # the case under test
    page = Page(browser, save_html(tmp_path / "shield.html", plan_html(res, tmap)))
    page.slide(step)
    drawn = page.page.evaluate("drawnSight")
    assert {d["robot"]: d["by"] for d in drawn if d["by"] >= 0} == png_shielded
    for d in drawn:
        # the part of each line above the map (the sniper stands off it): nothing else is drawn there
        px = _overlay_pixels(page, d["x0"], d["y0"], d["x1"], d["y1"], np.linspace(0.02, 0.12, 60))
        rgb, alpha = px[..., :3], px[..., 3]
        def near(c, rgb=rgb, alpha=alpha):
            return ((np.abs(rgb - _rgb(c)).max(axis=2) < 40) & (alpha > 200)).any(axis=1)
        if d["by"] >= 0:
            own = near(ROBOT_COLORS[d["by"]])
            assert own.sum() >= 10, (d, own.sum())  # in the shielding robot's colour
            assert not near("#F0E442").any()  # not the clear line's yellow
            assert (~own).sum() >= 10  # with gaps: dashed
        elif not d["blocked"]:
            assert near("#F0E442").sum() >= 50  # a clear line: solid yellow
    page.close()


def test_the_viewer_shows_where_survival_was_lost_at_each_step(browser, tmp_path):
    tmap, res = _scenario_plan("shield")
    lo = res.losses
    page = Page(browser, save_html(tmp_path / "shield.html", plan_html(res, tmap)))
    assert page.page.is_visible("#losses-box")
    shown = [s for s in range(len(lo["sources"])) if lo["total"][s] > 0]
    names = page.page.locator("#losses tbody tr td:first-child").all_text_contents()
    assert [n.strip().split(" at ")[0] for n in names] == [lo["sources"][s] for s in shown]
    assert names[0].strip() == "threat 0 at (-3, 5), line of sight"  # the sniper, named as in the PNG's legend
    for t in (0, 3, 5, res.steps):
        page.slide(t)
        row = lo["by_step"][t]  # discrete: a row per pose
        assert float(page.text("#loss-step")) == pytest.approx(row[shown].sum(), rel=1e-3, abs=1e-9)
        assert float(page.text("#loss-sofar")) == pytest.approx(lo["by_step"][:t + 1, shown].sum(), rel=1e-3, abs=1e-9)
        for j, s in enumerate(shown):
            assert float(page.text(f"#loss-step-{j}")) == pytest.approx(row[s], rel=1e-3, abs=1e-9)
        spans = page.page.locator("#loss-bar-sofar span")
        assert spans.count() == len(shown)
    # at the goal the bar of losses so far is full: its parts in proportion to each source's total
    widths = [b["width"] for b in (page.page.locator("#loss-bar-sofar span").nth(j).bounding_box()
                                   for j in range(len(shown)))]
    total = lo["total"][shown]
    assert np.allclose(np.array(widths) / sum(widths), total / total.sum(), atol=0.02)
    page.close()
    # the continuous model: pose t shows the move into it, nothing at the start
    res2 = sraf.plan(tmap, "column", robots=3, model="continuous", start="bottom", goal="top")
    page = Page(browser, save_html(tmp_path / "cont.html", plan_html(res2.to_dict(), tmap)))
    page.slide(0)
    assert page.text("#loss-step").startswith("0")
    page.slide(1)
    assert float(page.text("#loss-step")) == pytest.approx(res2.losses["by_step"][0].sum(), rel=1e-3, abs=1e-9)
    page.close()
