"""Sweep axes of docs/model.md section 5.1: shielding, vulnerabilities and named threat sets."""

from __future__ import annotations

import json

import pytest

import sraf
from sraf.experiments import ConfigError, parse_config
from sraf.experiments.runs import execute_run

BASE = {"maps": [{"generator": "paper", "size": 8, "seeds": [3]}], "formations": [{"name": "column", "robots": 3}]}
SNIPER = [{"position": [-1.0, 4.0], "range": 12.0, "profile": "step", "p_harm": 0.3, "line_of_sight": True}]


def test_axes_expand_and_runs_plan_what_they_say():
    sweep = parse_config(BASE | {"shieldings": [0.0, 1.0], "vulnerabilities": [[1, 1, 1], [1, 2, 1]],
                                 "threat_sets": {"sniper": SNIPER}})
    assert len(sweep.runs) == 4
    rows = {(r.settings.get("shielding", 0.0), tuple(r.settings["vulnerability"])): execute_run(r) for r in sweep.runs}
    tmap = sraf.paper_environment(3, size=8)
    for (sigma, v), row in rows.items():
        assert row["error"] is None
        want = sraf.plan(tmap, "column", robots=3, threats=[sraf.Threat(**(SNIPER[0] | {"position": (-1.0, 4.0)}))],
                         shielding=sigma, vulnerability=list(v))
        assert row["objective"] == pytest.approx(want.objective, rel=1e-12)
        assert json.loads(row["settings"])["threat_set"] == "sniper"
    # shielding helps the column, a more vulnerable robot hurts it
    assert rows[(1.0, (1, 1, 1))]["objective"] > rows[(0.0, (1, 1, 1))]["objective"]
    assert rows[(0.0, (1, 2, 1))]["objective"] < rows[(0.0, (1, 1, 1))]["objective"]


def test_no_axes_keep_the_run_keys():
    plain = parse_config(BASE)
    same = parse_config(BASE | {"shieldings": [0.0], "vulnerabilities": [None]})
    assert [r.key for r in plain.runs] == [r.key for r in same.runs]
    assert "shielding" not in plain.runs[0].settings and "threats" not in plain.runs[0].settings


def test_continuous_with_shielding_is_a_run_error_not_a_refused_sweep():
    sweep = parse_config(BASE | {"models": ["continuous"], "shieldings": [0.5], "threat_sets": {"s": SNIPER}})
    row = execute_run(sweep.runs[0])
    assert "shielding 0.5 with the continuous model" in row["error"]


@pytest.mark.parametrize("extra, msg", [
    ({"shieldings": [2]}, "shieldings must be in [0, 1]"),
    ({"vulnerabilities": [[1, 1]]}, "vulnerabilities: [1.0, 1.0] has 2 values for the 3 robots"),
    ({"vulnerabilities": [[1, -1, 1]]}, "vulnerabilities[0] must be finite numbers >= 0"),
    ({"threat_sets": {"bad": [{"position": [1, 1], "range": -1}]}}, "threat range must be a positive number"),
    ({"threat_sets": []}, "threat_sets: expected a table"),
])
def test_bad_axes(extra, msg):
    with pytest.raises(ConfigError) as err:
        parse_config(BASE | extra)
    assert msg in str(err.value)


def test_report_tells_the_harm_axes_apart(tmp_path):
    from sraf.experiments import report, run_sweep

    sweep = parse_config(BASE | {"shieldings": [0.0, 1.0], "threat_sets": {"sniper": SNIPER}})
    db = tmp_path / "s.sqlite"
    run_sweep(sweep, db, workers=1, show_progress=False)
    rows = report(db).rows
    assert sorted(r["formation"] for r in rows) == ["column [threats sniper; shielding 1]",
                                                    "column [threats sniper]"]
    by = {r["formation"]: r["mean_objective"] for r in rows}
    assert by["column [threats sniper; shielding 1]"] > by["column [threats sniper]"]


def test_example_sweep_expands():
    from pathlib import Path

    from sraf.experiments import load_config

    sweep = load_config(Path(__file__).resolve().parent.parent / "examples" / "shield-sweep.toml")
    assert len(sweep.runs) == 3 * 3 * 3 * 2 * 2
    assert {r.settings["threat_set"] for r in sweep.runs} == {"sniper", "crossfire"}
    assert all(len(r.settings["threats"]) == (1 if r.settings["threat_set"] == "sniper" else 2) for r in sweep.runs)
