"""Mission sweeps (docs/mission.md): the ``sensing_radii`` / ``replans`` axes, stored runs and the report's figure."""

from __future__ import annotations

import json
import os
import sqlite3

import numpy as np
import pytest

import sraf
from sraf.cli import main
from sraf.experiments import parse_config, read_runs, report, run_sweep
from sraf.experiments.config import ConfigError
from sraf.experiments.runs import _generated_map
from sraf.plot.experiments import mission_points

CFG = {"name": "m", "formations": ["column"], "robots": 2, "models": ["discrete"], "start": "bottom", "goal": "top",
       "maps": [{"generator": "paper", "size": 12, "seeds": [0, 1]}], "sensing_radii": [0, 2, "inf"],
       "replans": ["on_change", "never"]}


def test_axes_expand_into_mission_runs():
    sweep = parse_config(CFG)
    assert len(sweep.runs) == 2 * 3 * 2
    got = {(r.settings["mission"]["sensing_radius"], r.settings["mission"]["replan"]) for r in sweep.runs}
    assert got == {(r, p) for r in (0.0, 2.0, "inf") for p in ("on_change", "never")}
    # a sweep without the axes has no mission in its settings (its keys are the keys it had)
    plain = parse_config({k: v for k, v in CFG.items() if k not in ("sensing_radii", "replans")})
    assert all("mission" not in r.settings for r in plain.runs)
    assert {r.key for r in plain.runs}.isdisjoint({r.key for r in sweep.runs})
    # the default policy is on_change
    only = parse_config({k: v for k, v in CFG.items() if k != "replans"})
    assert {r.settings["mission"]["replan"] for r in only.runs} == {"on_change"}


@pytest.mark.parametrize("change,msg", [
    ({"sensing_radii": [-1]}, "sensing_radii must be a number >= 0"),
    ({"sensing_radii": ["nan"]}, "sensing_radii must be a number >= 0"),
    ({"sensing_radii": []}, "sensing_radii: must not be empty"),
    ({"replans": ["often"]}, "replans: replan policy 'often' is unknown"),
])
def test_bad_axes_name_the_key(change, msg):
    with pytest.raises(ConfigError, match=msg):
        parse_config(CFG | change)


def test_replans_alone_is_refused():
    with pytest.raises(ConfigError, match="sensing_radii: a mission sweep"):
        parse_config({k: v for k, v in CFG.items() if k != "sensing_radii"})


@pytest.fixture(scope="module")
def db(tmp_path_factory):
    path = tmp_path_factory.mktemp("ms") / "m.sqlite"
    res = run_sweep(parse_config(CFG), path, workers=1, show_progress=False)
    assert res.computed == 12
    return path


def test_runs_are_the_library_missions(db):
    runs = read_runs(db)
    assert len(runs) == 12 and all(r["error"] is None for r in runs)
    for r in runs:
        s = json.loads(r["settings"])
        m = json.loads(r["mission"])
        truth = _generated_map(12, s["map"]["seed"], None)
        mine = sraf.mission(truth, "column", robots=2, start="bottom", goal="top",
                            sensing_radius=s["mission"]["sensing_radius"], replan=s["mission"]["replan"])
        assert r["team_survival"] == pytest.approx(mine.team_survival, rel=1e-12)
        assert m["omniscient_survival"] == pytest.approx(mine.omniscient_survival, rel=1e-12)
        assert m["first_plan_survival"] == pytest.approx(mine.first_plan_survival, rel=1e-12)
        assert json.loads(r["poses"]) == [list(p) for p in mine.poses]
        assert m["replans"] == mine.replans
        assert r["team_survival"] <= m["omniscient_survival"] * (1 + 1e-12)
        if s["mission"]["replan"] == "never":
            assert m["replans"] == 0 and r["team_survival"] == pytest.approx(m["first_plan_survival"], rel=1e-12)


def test_resume_computes_nothing_again(db):
    again = run_sweep(parse_config(CFG), db, workers=1, show_progress=False)
    assert again.computed == 0


def test_a_database_without_the_mission_column_is_read_and_extended(db, tmp_path):
    old = tmp_path / "old.sqlite"
    con = sqlite3.connect(old)
    src = sqlite3.connect(db)
    cols = [c[1] for c in src.execute("PRAGMA table_info(runs)") if c[1] != "mission"]
    con.execute(f"CREATE TABLE runs ({', '.join(cols)})")
    con.executemany(f"INSERT INTO runs VALUES ({', '.join('?' * len(cols))})",
                    src.execute(f"SELECT {', '.join(cols)} FROM runs").fetchall())
    con.commit()
    con.close()
    src.close()
    assert len(read_runs(old)) == 12  # read as it is
    plain = {k: v for k, v in CFG.items() if k not in ("sensing_radii", "replans")}
    run_sweep(parse_config(plain), old, workers=1, show_progress=False)  # opened to write: the column is added
    assert len(read_runs(old)) == 14


def test_report_plots_survival_against_the_radius(db, tmp_path):
    rep = report(db, tmp_path / "rep")
    assert str(tmp_path / "rep" / "missions.png") in rep.files
    assert (tmp_path / "rep" / "missions.png").stat().st_size > 1000
    points = mission_points(read_runs(db))
    assert set(points) == {"executed, replan on_change", "omniscient", "never replan"}
    # two maps per radius; the references counted once per mission, not once per policy
    assert all(len(v) == 2 for line in points.values() for v in line.values())
    assert sorted(points["omniscient"]) == [0.0, 2.0, float("inf")]
    # the omniscient plan does not depend on the radius
    assert len({tuple(v) for v in points["omniscient"].values()}) == 1
    labels = [r["formation"] for r in rep.rows]
    assert "column [mission r=inf, replan never]" in labels and len(labels) == 6


def test_cli_bad_axis_is_one_line_exit_2(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "s.toml").write_text('formations = ["column"]\nsensing_radii = [-2]\n'
                                     '[[maps]]\ngenerator = "paper"\nsize = 10\n')
    assert main(["experiment", "s.toml"]) == 2
    _, err = capsys.readouterr()
    assert "s.toml: sensing_radii must be a number >= 0" in err and err.count("\n") == 1
    assert os.listdir(tmp_path) == ["s.toml"]


def test_example_sweep_parses():
    from pathlib import Path

    from sraf.experiments import load_config

    sweep = load_config(Path(__file__).parents[1] / "examples" / "mission-sweep.toml")
    assert len(sweep.runs) == 24 and all("mission" in r.settings for r in sweep.runs)
    assert np.isfinite([r.settings["mission"]["sensing_radius"] for r in sweep.runs]).all()
