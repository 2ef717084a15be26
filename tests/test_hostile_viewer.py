"""Hostile strings in the viewer's pages (issue 24, item 12): names and JSON strings stay text.

A map name, a map file's name or a string of a hand-edited RESULT.json holding
``</script>`` or ``<!--<script>`` used to end the page's embedded data early
(or make the parser swallow the page's own script).  Everything put into the
page is now escaped for its place: the JSON inside ``<script>`` has no ``<``,
``>`` or ``&``, the title is HTML-escaped.  The browser tests load each page
in headless Chromium and check that no element came from the input and that
the page still works.
"""

from __future__ import annotations

import dataclasses
import json
import re

import numpy as np
import pytest

import sraf
from sraf.cli import main
from sraf.model.formation import make_formation
from sraf.plot.viewer import comparison_html, plan_html, save_html
from test_viewer import Page, browser, number  # noqa: F401 - browser is a fixture

#: strings that end a <script> element, make the parser run past its end, or look like the page's placeholders
HOSTILE = [
    '</script><svg id="evil-1" onload="document.body.dataset.pwned=1"></svg>',
    "<!--<script>",
    '<!--<script></script><img id="evil-2" src="x" onerror="document.body.dataset.pwned=2">',
    "</SCRIPT\t><p id=evil-3>",
    "&lt;/script&gt; &amp; ]]> -->",
    "\u2028\u2029 line ends",
    "__DATA__ __TITLE__",
]
NAME = " | ".join(HOSTILE)
DATA_RE = re.compile(r'<script id="sraf-data" type="application/json">(.*?)</script>', re.S)


@pytest.fixture(scope="module")
def small():
    harm = np.random.default_rng(7).uniform(0.0, 0.4, (7, 6))
    return harm, sraf.plan(harm, "column", robots=2, model="discrete")


def hostile_plan(res, name: str = NAME) -> dict:
    d = res.to_dict()
    d["settings"]["map"] = name
    d["formation"]["name"] = name
    return d


def test_the_embedded_data_has_no_markup_characters_and_reads_back_the_same(small):
    harm, res = small
    page = plan_html(hostile_plan(res), harm, title=NAME)
    (block,) = DATA_RE.findall(page)  # exactly one data element, ended where the page ends it
    assert not set(block) & set("<>&\u2028\u2029")
    data = json.loads(block)
    assert NAME in data["plans"][0]["title"]  # the same string once parsed
    # the title is escaped text, and a title holding a placeholder is not filled with the data
    title = re.search(r"<title>(.*?)</title>", page, re.S)[1]
    assert "<" not in title and "__DATA__" in title and len(title) < 2 * len(NAME) + 200
    assert page.count("<script") == 2 and page.count("</script>") == 2


def _dom(page: Page) -> dict:
    return page.page.evaluate("""() => ({
        elements: document.querySelectorAll('*').length,
        scripts: document.scripts.length,
        tags: [...new Set([...document.querySelectorAll('*')].map(e => e.tagName))].sort(),
        evil: document.querySelectorAll('[id^="evil"]').length,
        pwned: document.body.dataset.pwned || null,
        title: document.getElementById('title').textContent,
        subtitle: document.getElementById('subtitle').textContent,
        doc_title: document.title,
    })""")


def _check_page_works(page: Page, steps: int, team_survival: float) -> None:
    page.slide(steps)
    assert page.text("#step-value") == str(steps)
    assert number(page.text("#team-value")) == pytest.approx(team_survival, rel=1e-5)
    page.slide(0)
    assert page.text("#step-value") == "0"


def test_hostile_names_make_no_element_in_chromium(browser, small, tmp_path):  # noqa: F811
    harm, res = small
    benign = Page(browser, save_html(tmp_path / "benign.html", plan_html(res, harm, title="plain")))
    expected = _dom(benign)
    benign.close()
    team = dataclasses.replace(make_formation("column", robots=2), name=NAME)  # its name goes in the table
    # each string alone (one may undo another: '-->' ends what '<!--' began), then all of them
    pages = [(f"plan-{i}", name, plan_html(hostile_plan(res, name), harm, title=name))
             for i, name in enumerate([*HOSTILE, NAME])]
    pages.append(("compare", NAME, comparison_html(sraf.compare(harm, [sraf.PlanSettings.build(team)]), harm)))
    for what, name, text in pages:
        page = Page(browser, save_html(tmp_path / f"{what}.html", text))
        dom = _dom(page)
        assert dom["evil"] == 0 and dom["pwned"] is None, (what, dom)
        assert dom["scripts"] == expected["scripts"] == 2
        if what != "compare":
            assert dom["tags"] == expected["tags"] and dom["elements"] == expected["elements"], dom
            assert name in dom["title"]  # the name is shown as it is, as text
            assert name.split()[0] in dom["doc_title"]
        else:
            assert HOSTILE[0] in page.text("table")
        _check_page_works(page, res.steps, res.team_survival)
        page.close()


def test_cli_hostile_scenario_name_map_file_and_result_json(browser, small, tmp_path, capsys):  # noqa: F811
    harm, _ = small
    # a file name may hold '<!--<script>' (not '/'): the map is named by it
    m = tmp_path / "<!--<script>&__DATA__.csv"
    np.savetxt(m, harm, delimiter=",")
    toml = tmp_path / "s.toml"
    toml.write_text(f"name = {json.dumps(NAME)}\n[map]\nfile = {json.dumps(m.name)}\n"
                    "[formation]\nname = \"column\"\nrobots = 2\n", encoding="utf-8")
    plan_html_file, map_html_file = tmp_path / "scenario.html", tmp_path / "mapfile.html"
    assert main(["plan", str(toml), "--html", str(plan_html_file), "--json", "-q"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert main(["plan", "--map", str(m), "--robots", "2", "--html", str(map_html_file), "-q"]) == 0
    capsys.readouterr()
    # a hand-edited result whose strings are hostile, viewed on the same map
    edited = dict(data, formation=dict(data["formation"], name=NAME), settings=dict(data["settings"], map=NAME))
    res_json = tmp_path / "edited.json"
    res_json.write_text(json.dumps(edited), encoding="utf-8")
    viewed = tmp_path / "viewed.html"
    assert main(["view", str(res_json), "--map", str(m), "-o", str(viewed), "-q"]) == 0
    for path in (plan_html_file, map_html_file, viewed):
        page = Page(browser, path)
        dom = _dom(page)
        assert dom["evil"] == 0 and dom["pwned"] is None and dom["scripts"] == 2, (path.name, dom)
        assert "<!--<script>" in dom["title"], dom["title"]  # shown as text
        _check_page_works(page, data["steps"], data["team_survival"])
        page.close()
