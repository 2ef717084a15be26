"""``sraf view`` on hand-edited or hostile RESULT.json files (issue 24, item 12).

Each bad document is refused before anything is drawn: exit 2, one line
naming the file and the key, no output file, the input unchanged.  The
documents sraf itself writes (plan, compare, front, with reshaping and
threats) still pass the check.
"""

from __future__ import annotations

import copy
import json
import os
import subprocess
import sys

import numpy as np
import pytest

import sraf
from sraf.cli import main
from sraf.formats.result_schema import ResultError, check_result

SRC = os.path.join(os.path.dirname(__file__), "..", "src")


@pytest.fixture(scope="module")
def made(tmp_path_factory):
    """A map file, a plan's --json (with per-step logs and a threat) and a front's --json on it."""
    d = tmp_path_factory.mktemp("view")
    harm = np.random.default_rng(3).uniform(0.0, 0.4, (6, 5))
    m = d / "m.csv"
    np.savetxt(m, harm, delimiter=",")
    res = sraf.plan(harm, "column", robots=2)
    plan = res.to_dict()
    plan["threats"] = [{"position": [1.0, 2.0], "range": 2.0, "profile": "linear", "p_exist": 1.0, "p_harm": 0.5,
                        "line_of_sight": False}]
    front = sraf.front(harm, "column", robots=2, horizon=12).to_dict()
    return m, plan, front


def _edit(doc, path, value):
    doc = copy.deepcopy(doc)
    *head, last = path
    target = doc
    for key in head:
        target = target[key]
    target[last] = value
    return doc


#: (name, what to do to the plan's JSON, the key the message must name)
PLAN_CASES = [
    ("poses as pairs", lambda d: {**d, "poses": [p[1:] for p in d["poses"]]}, "poses[0]: expected [layer, row, col] of ints"),
    ("ragged poses", lambda d: _edit(d, ["poses", 1], [0, 1]), "poses[1]: expected [layer, row, col] of ints"),
    ("a huge int in a pose", lambda d: _edit(d, ["poses", 1, 1], 10**30), "poses[1]: expected [layer, row, col]"),
    ("a huge int in a cell", lambda d: _edit(d, ["cells", 1, 0, 0], 10**30), "cells[1][0]: expected [row, col] of ints"),
    ("numbers as text in a pose", lambda d: _edit(d, ["poses", 2], ["0", "1", "2"]), "poses[2]: expected [layer, row"),
    ("a bool in a cell", lambda d: _edit(d, ["cells", 0, 0], [True, 0]), "cells[0][0]: expected [row, col]"),
    ("objective as text", lambda d: _edit(d, ["objective"], "0.5"), "objective: expected a number from 0 to 1"),
    ("objective above 1", lambda d: _edit(d, ["objective"], 7), "objective: expected a number from 0 to 1"),
    ("a huge objective", lambda d: _edit(d, ["objective"], 10**400), "objective: expected a number from 0 to 1"),
    ("a log as text", lambda d: _edit(d, ["log_objective"], "abc"), "log_objective: expected a log of a probability"),
    ("settings as a string", lambda d: _edit(d, ["settings"], "discrete"), "settings: expected an object of settings"),
    ("settings as a list", lambda d: _edit(d, ["settings"], [1, 2]), "settings: expected an object of settings"),
    ("a map shape of one int", lambda d: _edit(d, ["settings", "map_shape"], [6]), "settings.map_shape: expected [rows, cols]"),
    ("a map shape as an int", lambda d: _edit(d, ["settings", "map_shape"], 6), "settings.map_shape: expected [rows, cols]"),
    ("a model as a list", lambda d: _edit(d, ["settings", "model"], ["discrete"]), "settings.model: expected one of"),
    ("shapes as an int", lambda d: _edit(d, ["shapes"], 3), "shapes: expected a list of shape indices"),
    ("shapes of another length", lambda d: _edit(d, ["shapes"], [0]), "shapes: expected one value per pose"),
    ("shapes as lists", lambda d: _edit(d, ["shapes"], [[0]] * len(d["poses"])), "shapes[0]: expected an integer >= 0"),
    ("a formation as a list", lambda d: _edit(d, ["formation"], [1]), "formation: expected a formation"),
    ("threats as a string", lambda d: _edit(d, ["threats"], "sniper"), "threats: expected a list of threats"),
    ("a threat position as text", lambda d: _edit(d, ["threats", 0, "position"], "1,2"), "threats[0].position: expected"),
    ("a ragged log table", lambda d: _edit(d, ["step_log_survival", 1], [-0.1]), "step_log_survival[1]: expected 2 logs"),
    ("a positive log", lambda d: _edit(d, ["step_log_survival", 1, 0], 0.5), "step_log_survival[1][0]: expected a log"),
    ("robots that differ by step", lambda d: _edit(d, ["cells", 2], d["cells"][2][:1]), "cells[2]: expected 2 robots"),
    ("one step fewer than poses", lambda d: {**d, "cells": d["cells"][:-1]}, "cells: expected one step per pose"),
    ("a list, not an object", lambda d: [d], "expected an object (the output of sraf plan"),
]


def _run_view(tmp_path, capsys, text: str, m, extra=()):
    src = tmp_path / "RESULT.json"
    src.write_text(text, encoding="utf-8")
    before = src.read_bytes(), m.read_bytes()
    out = tmp_path / "o.html"
    rc = main(["view", str(src), "--map", str(m), "-o", str(out), "-q", *extra])
    err = capsys.readouterr().err
    assert (src.read_bytes(), m.read_bytes()) == before  # inputs unchanged
    assert not out.exists() and not [p for p in tmp_path.iterdir() if p.name.startswith(".o.html")]
    return rc, err


@pytest.mark.parametrize("name, edit, needle", PLAN_CASES, ids=[c[0] for c in PLAN_CASES])
def test_a_hand_edited_plan_is_one_line_naming_the_key(made, tmp_path, capsys, name, edit, needle):
    m, plan, _ = made
    rc, err = _run_view(tmp_path, capsys, json.dumps(edit(plan)), m)
    assert rc == 2 and len(err.strip().splitlines()) == 1, err
    assert err.startswith("sraf: error: ") and f"RESULT.json: {needle}" in err, err


FRONT_CASES = [
    ("huge steps", lambda d: _edit(d, ["points", 0, "steps"], 10**400), "points[0].steps: expected an integer >= 0"),
    ("a point as a list", lambda d: _edit(d, ["points", 0], [1]), "points[0]: expected a point of a front"),
    ("an objective as text", lambda d: _edit(d, ["points", 0, "objective"], "x"), "points[0].objective: expected"),
    ("settings as a string", lambda d: _edit(d, ["settings"], "s"), "settings: expected an object of settings"),
    ("no points", lambda d: _edit(d, ["points"], []), "points: expected a non-empty list of points"),
    ("a point without cells", lambda d: _edit(d, ["points", 0], {"steps": 3, "poses": [[0, 0, 0]]}),
     "points[0]: has no 'poses' and 'cells'"),
]


@pytest.mark.parametrize("name, edit, needle", FRONT_CASES, ids=[c[0] for c in FRONT_CASES])
def test_a_hand_edited_front_is_one_line_naming_the_key(made, tmp_path, capsys, name, edit, needle):
    m, _, front = made
    rc, err = _run_view(tmp_path, capsys, json.dumps(edit(front)), m)
    assert rc == 2 and len(err.strip().splitlines()) == 1 and f"RESULT.json: {needle}" in err, err


def _text_cases(plan):
    text = json.dumps(plan)
    obj = f'"objective": {json.dumps(plan["objective"])}'
    assert obj in text
    return [
        ("Infinity", text.replace(obj, '"objective": Infinity', 1), "objective: Infinity is not a JSON number"),
        ("NaN in a log", text.replace('"step_log_survival": [[', '"step_log_survival": [[NaN, ', 1),
         "step_log_survival[0][0]: NaN is not a JSON number"),
        ("-Infinity in a new key", text[:-1] + ', "extra": {"x": [1, -Infinity]}}', "extra.x[1]: -Infinity is not a JSON"),
        ("1e400", text.replace(obj, '"objective": 1e400', 1), "objective: expected a number from 0 to 1, or null, "
                                                               "got a number beyond the range of floats"),
        ("a 5000-digit int", text.replace(obj, '"objective": ' + "9" * 5000, 1), "more than 4300 digits"),
        ("deep nesting", "[" * 100_000 + "]" * 100_000, "nested too deeply"),
        ("deep nesting in a key", text[:-1] + ', "x": ' + "[" * 100_000 + "]" * 100_000 + "}", "nested too deeply"),
        ("a key twice", text[:-1] + ', "poses": [[0, 0, 0]]}', "key 'poses' is given twice"),
        ("not JSON", text[:-5], "not JSON"),
        ("no plan", json.dumps({"sort": "objective"}), "no plan in it"),
    ]


@pytest.mark.parametrize("case", range(10))
def test_json_that_is_not_strict_or_too_deep_is_one_line(made, tmp_path, capsys, case):
    m, plan, _ = made
    name, text, needle = _text_cases(plan)[case]
    rc, err = _run_view(tmp_path, capsys, text, m)
    assert rc == 2 and len(err.strip().splitlines()) == 1 and needle in err, (name, err)
    assert "Traceback" not in err


def test_what_sraf_writes_passes_the_check(made, tmp_path, capsys):
    m, plan, front = made
    assert check_result(plan, "p") == "plan" and check_result(front, "f") == "front"
    harm = np.loadtxt(m, delimiter=",")
    reshaping = sraf.plan(harm, "line", robots=3, reshape=("column",), rotation_step=90).to_dict()
    assert check_result(reshaping, "r") == "plan"
    assert check_result({"best": reshaping, "table": [{"formation": "line", "error": None}], "sort": "objective"},
                        "c") == "compare"
    # the strings sraf writes for ln 0 are logs too
    zero = _edit(plan, ["step_log_survival", 0, 0], "-inf")
    assert check_result(zero, "z") == "plan"
    for doc in (plan, front, reshaping):
        src = tmp_path / "ok.json"
        src.write_text(json.dumps(doc), encoding="utf-8")
        assert main(["view", str(src), "--map", str(m), "-o", str(tmp_path / "ok.html"), "-q"]) == 0
    with pytest.raises(ResultError, match=r"^r\.json: poses\[0\]: expected \[layer, row, col\] of ints, got \[1\]$"):
        check_result(_edit(plan, ["poses", 0], [1]), "r.json")


@pytest.mark.skipif(not hasattr(os, "mkfifo"), reason="no named pipes here")
def test_a_fifo_is_refused_not_read(made, tmp_path):
    m, _, _ = made
    fifo = tmp_path / "RESULT.json"
    os.mkfifo(fifo)
    out = tmp_path / "o.html"
    # a subprocess: reading the pipe would block forever, and a hang must fail this test, not stop the suite
    env = {**os.environ, "PYTHONPATH": os.path.abspath(SRC)}
    r = subprocess.run([sys.executable, "-m", "sraf.cli", "view", str(fifo), "--map", str(m), "-o", str(out)],
                       capture_output=True, text=True, timeout=120, env=env)
    assert r.returncode == 2 and "named pipe (FIFO)" in r.stderr and len(r.stderr.strip().splitlines()) == 1, r.stderr
    assert not out.exists()
