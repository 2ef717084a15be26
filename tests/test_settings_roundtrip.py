"""Every planner setting round-trips through every entry point (issue 20: settings declared once).

The test walks ``dataclasses.fields(PlanSettings)``: for each field it takes a value other than the
default (``EXAMPLES``, which must name every field, so a new setting cannot be forgotten), and
checks that the value arrives unchanged in the settings of the plan made through
- the ``sraf.plan`` keyword, the result's ``settings`` and its ``--json`` dict;
- a scenario file (the field's TOML key) and the scenario's plan;
- the CLI flag (``sraf plan --json``);
- a sweep file (the field's sweep key), in the settings its run plans with;
- ``choose``'s and ``compare``'s candidates (every candidate keeps every setting it does not vary).
"""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest
import tomli_w

import sraf
from sraf.cli import main
from sraf.experiments import runs as runs_module
from sraf.experiments.config import load_config
from sraf.experiments.runs import execute_run
from sraf.formats.mapfiles import load_map
from sraf.formats.scenario import load_scenario
from sraf.model.formation import make_formation
from sraf.search.ranking import candidates, solve_scenario
from sraf.settings import PlanSettings, setting_specs

#: a value other than the default for every field, as the API takes it
EXAMPLES = {
    "formation": make_formation("wedge", robots=3),
    "team": "tsvi",
    "path": "pmm",
    "model": "continuous",
    "start": (9, 5),
    "goal": (1, 6),
    "connectivity": 4,
    "shielding": 0.5,
    "vulnerability": (1.0, 2.0, 0.5),
    "reshape": ("line",),
    "reshape_reach": 2,
    "reshape_cost": 0.25,
    "horizon": 30,
    "after": "cycle",
    "wait": True,
    "target_height": 1.5,
}

NAMES = [f.name for f in dataclasses.fields(PlanSettings)]


def test_every_field_has_an_example_and_a_spec():
    assert set(EXAMPLES) == set(NAMES), "a new PlanSettings field needs an example here"
    specs = setting_specs()
    assert list(specs) == NAMES
    for name, spec in specs.items():
        assert spec.doc and spec.flag.startswith("--") and spec.toml and spec.sweep, name
        assert EXAMPLES[name] != getattr(PlanSettings(), name), f"{name}: the example must differ from the default"


def _expected(name) -> PlanSettings:
    return PlanSettings().replace(**{name: EXAMPLES[name]})


def _same(got: PlanSettings, name: str, where: str) -> None:
    want = _expected(name)
    if got.wait is not None and want.wait is None:
        # a plan over time reports the waits it resolved (off on a 2-D map, on for a stack)
        want = want.replace(wait=got.wait)
    assert got.to_dict() == want.to_dict(), f"{name} through {where}"
    assert getattr(got, name) == getattr(want, name), f"{name} through {where}"


@pytest.fixture(scope="module")
def field_map(tmp_path_factory):
    d = tmp_path_factory.mktemp("roundtrip")
    harm = np.random.default_rng(7).uniform(0.0, 0.3, size=(12, 12)).round(3)
    np.savetxt(d / "m.csv", harm, delimiter=",", fmt="%.3f")
    return d, load_map(d / "m.csv")


def _cli_args(name: str) -> list[str]:
    v, flag = EXAMPLES[name], setting_specs()[name].flag
    if name == "formation":
        return [flag, v.name, "--robots", str(v.robots)]
    if isinstance(v, bool):
        return [flag]
    if isinstance(v, tuple):
        return [f"{flag}=" + ",".join(str(x) for x in v)]
    return [f"{flag}={v}"]


def _file_value(name: str):
    v = EXAMPLES[name]
    if name == "formation":
        return v.name
    return list(v) if isinstance(v, tuple) else v


def _nested(key: str, value) -> dict:
    out: dict = {}
    node = out
    *tables, last = key.split(".")
    for t in tables:
        node = node.setdefault(t, {})
    node[last] = value
    return out


@pytest.mark.parametrize("name", NAMES)
def test_plan_keyword_and_result(name, field_map):
    _, tmap = field_map
    res = sraf.plan(tmap, **{name: EXAMPLES[name]})
    _same(res.settings, name, "sraf.plan's result settings")
    _same(PlanSettings.from_dict(json.loads(json.dumps(res.to_dict()))["settings"]), name, "--json settings")


@pytest.mark.parametrize("name", NAMES)
def test_scenario_file(name, field_map):
    d, _ = field_map
    doc = {"map": {"file": "m.csv"}} | _nested(setting_specs()[name].toml, _file_value(name))
    if name == "formation":
        doc["formation"]["robots"] = EXAMPLES[name].robots
    path = d / f"{name}.toml"
    path.write_text(tomli_w.dumps(doc))
    sc = load_scenario(path)
    _same(sc.plan_settings(), name, "a scenario file")
    res, _ = solve_scenario(sc)
    _same(res.settings, name, "a scenario file's plan")


@pytest.mark.parametrize("name", NAMES)
def test_cli_flag(name, field_map, capsys):
    d, _ = field_map
    assert main(["plan", "--map", str(d / "m.csv"), *_cli_args(name), "--json", "--quiet"]) == 0
    out = json.loads(capsys.readouterr().out)
    _same(PlanSettings.from_dict(out["settings"]), name, "the CLI flag")


@pytest.mark.parametrize("name", NAMES)
def test_sweep_key(name, field_map, monkeypatch):
    d, _ = field_map
    spec = setting_specs()[name]
    value = _file_value(name)
    single = spec.sweep in ("start", "goal", "connectivity", "reshape_reach", "reshape_cost")
    if name == "formation":
        doc = {"formations": [{"name": value, "robots": EXAMPLES[name].robots}]}
    elif name in ("start", "goal"):
        doc = {spec.sweep: f"{value[0]},{value[1]}"}
    elif single:
        doc = {spec.sweep: value}
    else:
        doc = {spec.sweep: [value]}
    if name == "reshape_reach" or name == "reshape_cost":
        doc["reshapes"] = [["line"]]  # a reach and a cost belong to a library
    doc |= {"maps": [{"file": "m.csv"}]}
    if "formations" not in doc:
        doc["formations"] = ["column"]
    path = d / f"sweep-{name}.toml"
    path.write_text(tomli_w.dumps(doc))
    sweep = load_config(path)
    seen = []
    real = runs_module.run_plan
    monkeypatch.setattr(runs_module, "run_plan", lambda tmap, s: seen.append(s) or real(tmap, s))
    row = execute_run(sweep.runs[-1])
    assert row["error"] is None, row["error"]
    got = seen[-1]
    if name in ("reshape_reach", "reshape_cost"):
        assert getattr(got, name) == EXAMPLES[name], f"{name} through a sweep"
        return
    _same(got, name, "a sweep")


@pytest.mark.parametrize("name", [n for n in NAMES if n != "formation"])
def test_candidates_keep_every_setting(name, field_map):
    """``compare``'s and ``choose``'s candidates vary formations, rotations and criteria, and keep the rest."""
    _, tmap = field_map
    base = _expected(name)
    varied = {"team", "path", "model"} - {name}
    cands = candidates(base, ["column", "line"], rotation_steps=[0, 90])
    assert len(cands) >= 4
    for c in cands:
        if name in ("reshape", "reshape_reach", "reshape_cost") and not c.reshape:
            continue  # a fixed candidate beside the library
        got, want = c.to_dict(), base.to_dict()
        for k in ("formation", "offsets", "rotation_step", "reshape", *varied):
            got.pop(k, None), want.pop(k, None)
        assert got == want, f"{name} lost by a candidate"
    if name in ("reshape", "reshape_reach", "reshape_cost"):
        # the library is one candidate beside the fixed formation: its plan carries the library's settings
        lib = base if base.reshape else base.replace(reshape=EXAMPLES["reshape"])  # a reach, a cost need a library
        cmp = sraf.compare(tmap, candidates(lib, ["column"]))
        libs = [r for r in cmp.results if r is not None and r.library]
        assert len(libs) == 1
        assert libs[0].settings.to_dict() == lib.to_dict(), f"{name} through compare"
        return
    choice = sraf.choose(tmap, ["column"], **{name: EXAMPLES[name]})
    _same(choice.best.settings, name, "sraf.choose")


def test_compare_over_time_plans_what_plan_plans():
    """The bug that made settings declared once: ``compare --horizon 14`` dropped the horizon."""
    sc = load_scenario("examples/patrol.toml").updated(horizon=14)
    res, _ = solve_scenario(sc)
    cmp = sraf.compare(sc.threat_map(), sc.candidate_settings())
    best = cmp.best
    assert best.steps <= 14 and best.log_objective == res.log_objective and best.poses == res.poses


def test_choose_plans_a_map_stack():
    stack = np.stack([np.full((6, 5), 0.1), np.full((6, 5), 0.2)])
    ch = sraf.choose(stack, ["column", "line"], robots=2)
    assert ch.best.map_steps and ch.best.log_objective == max(
        sraf.plan(stack, f, robots=2).log_objective for f in ("column", "line"))
