"""``sraf mission --html``: the mission viewer in headless Chromium (as tests/test_viewer.py runs the plan viewer)."""

from __future__ import annotations

import os

import numpy as np
import pytest

import sraf
from sraf.cli import main
from sraf.model.maps import ThreatMap
from sraf.plot.mission import mission_html
from sraf.plot.viewer import save_html
from test_viewer import Page, browser  # noqa: F401  (the module's Chromium, or a skip)


def _mission():
    obstacles = np.zeros((12, 16), dtype=bool)
    obstacles[3:, 7] = True
    threats = (sraf.Threat((8, 11), 2.0, "step", p_harm=0.8), sraf.Threat((2, 3), 2.0, "linear", p_harm=0.9))
    truth = ThreatMap(np.zeros((12, 16)), obstacles, threats=threats)
    return sraf.mission(truth, "column", robots=2, start=(9, 2), goal=(9, 13), sensing_radius=4), truth


@pytest.fixture(scope="module")
def page_file(tmp_path_factory):
    m, truth = _mission()
    path = tmp_path_factory.mktemp("mv") / "m.html"
    save_html(path, mission_html(m, truth))
    return m, path


def _pixels(page, canvas: str) -> list:
    return page.page.evaluate(f"""() => {{ const c = document.getElementById("{canvas}");
        return Array.from(c.getContext("2d").getImageData(0, 0, c.width, c.height).data.filter((_, i) => i % 97 == 0)); }}""")


def test_slider_changes_the_plan_at_a_replan(browser, page_file):  # noqa: F811
    m, path = page_file
    replan = next(p.step for p in m.plans if p.step > 0)
    page = Page(browser, path)
    page.slide(replan - 1)
    before = page.text("#plan-info")
    plan_before = page.page.evaluate("document.body.dataset.plan")
    belief_before = _pixels(page, "belief")
    truth_before = _pixels(page, "truth")
    page.slide(replan)
    after = page.text("#plan-info")
    assert f"replanned at step {replan}" in after and "replanned" not in before
    assert int(page.page.evaluate("document.body.dataset.plan")) == int(plan_before) + 1
    assert _pixels(page, "belief") != belief_before  # the team moved, the plan and (here) the belief changed
    assert _pixels(page, "truth") != truth_before
    # the threat sensed at the replan step joins the belief
    joined = next(t for t, s in enumerate(m.sensed) if s.threats)
    page.slide(joined - 1)
    n_before = page.text("#threat-info")
    page.slide(joined)
    assert n_before.split(" of ")[0] != page.text("#threat-info").split(" of ")[0]
    page.close()  # no console errors, no request but the file itself


def test_page_ends_at_the_goal(browser, page_file):  # noqa: F811
    m, path = page_file
    page = Page(browser, path)
    assert page.page.evaluate("Number(document.getElementById('slider').max)") == len(m.poses) - 1
    page.slide(len(m.poses) - 1)
    assert page.text("#step-value") == str(len(m.poses) - 1)
    assert f"{m.team_survival:.4g}" in page.text("#survival")
    page.close()


def test_cli_writes_the_viewer_and_refuses_a_bad_name(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    np.savetxt("truth.csv", np.zeros((6, 6)), delimiter=",")
    args = ["mission", "--map", "truth.csv", "--start", "5,0", "--goal", "0,5", "--robots", "1",
            "--threat", "2,3,1.5,step,p_harm=0.8", "--sensing-radius", "2"]
    for bad, msg in (("m.txt", "m.txt"), ("no/m.html", "does not exist")):
        assert main([*args, "--html", bad]) == 2
        _, err = capsys.readouterr()
        assert err.count("\n") == 1 and msg in err and "Traceback" not in err
    assert sorted(os.listdir(tmp_path)) == ["truth.csv"]
    assert main([*args, "--html", "m.html"]) == 0
    _, err = capsys.readouterr()
    assert "wrote m.html" in err.splitlines()
    text = (tmp_path / "m.html").read_text()
    assert "__DATA__" not in text and "http://" not in text and "https://" not in text
