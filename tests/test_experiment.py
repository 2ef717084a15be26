"""Sweeps (``sraf experiment``): config validation, SQLite rows, resume after kill -9, parallel == serial, report."""

from __future__ import annotations

import csv
import hashlib
import json
import math
import signal
import sqlite3
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

import reference as R
import sraf
from sraf import memory
from sraf.cli import main
from sraf.experiments import (
    COLUMN_NAMES,
    TIMING_COLUMNS,
    ConfigError,
    SweepError,
    load_config,
    parse_config,
    read_runs,
    report,
    run_key,
    run_sweep,
)
from sraf.experiments.store import RESULTS_VERSION, canonical
from sraf.formats.mapfiles import save_map
from sraf.optional import MissingDependencyError
from sraf.plot.experiments import MODEL_COLORS
from test_evaluate import brute_sampled

# 2 maps x 3 formations x 2 models x 2 seeds... trimmed to 12 runs on 8x8 maps
TINY = {
    "name": "tiny",
    "maps": [{"generator": "paper", "size": 8, "n_threats": 2, "seeds": [1, 2]}],
    "formations": ["column", {"name": "L", "offsets": [[0, 0], [1, 0], [1, 1]]}, "line"],
    "robots": 2,
    "rotation_steps": [0, 90],
    "models": ["discrete"],
    "seeds": [0],
}


def _strip(rows):
    return [{k: v for k, v in r.items() if k not in TIMING_COLUMNS} for r in rows]


def _recheck(row, harm, offsets, *, sensing_range=1, n_time=10, n_points=9):
    """The row's values recomputed from its poses by the reference model and the metric's definition."""
    lay = R.layers(offsets, row["rotation_step"], sensing_range)
    poses = json.loads(row["poses"])
    ev = R.evaluate(harm, None, lay, poses, team=row["team"], path=row["path"], model=row["model"],
                    connectivity=row["connectivity"])
    assert row["log_objective"] == pytest.approx(ev.log_objective, rel=1e-9)
    assert row["log_team_survival"] == pytest.approx(ev.log_team, rel=1e-9)
    cells = [[(r + dr, c + dc) for dr, dc in lay[j]] for j, r, c in poses]
    assert row["metric"] == pytest.approx(brute_sampled(cells, harm, n_time, math.isqrt(n_points))[0], rel=1e-9)


# --------------------------------------------------------------------------- configuration


def _base(**over):
    cfg = {"maps": [{"generator": "paper", "size": 6}], "formations": ["column"]}
    cfg.update(over)
    return cfg


@pytest.mark.parametrize(
    "cfg, key",
    [
        (_base(colour="red"), "colour"),
        ({"formations": ["column"]}, "maps"),
        (_base(maps=[{"generator": "perlin"}]), "maps[0].generator"),
        (_base(maps=[{"generator": "paper", "size": 0}]), "maps[0].size"),
        (_base(maps=[{"generator": "paper", "seeds": ["a"]}]), "maps[0].seeds"),
        (_base(maps=[{"generator": "paper", "sise": 8}]), "maps[0].sise"),
        (_base(maps=[{"file": "nowhere.csv"}]), "maps[0].file"),
        (_base(maps=[{}]), "maps[0]"),
        (_base(formations=["hexagon"]), "formations[0].name"),
        (_base(formations="hexagon"), "formations[0].name"),
        (_base(formations=[]), "formations"),
        (_base(formations=[{"name": "x", "offsets": [[0, 0], [1]]}]), "formations[0].offsets"),
        (_base(formations=[{"name": "x", "offsets": [[0, 0], [5, 5]]}]), "formations[0]"),
        (_base(formations=[{"name": "diamond", "robots": 3}]), "formations[0]"),
        (_base(formations=[{"name": "column", "robots": 0}]), "formations[0].robots"),
        (_base(rotation_steps=[0, 7]), "rotation_steps"),
        (_base(rotation_steps=[]), "rotation_steps"),
        (_base(teams=["tspr", "best"]), "teams"),
        (_base(paths="ptz"), "paths"),
        (_base(models=["quantum"]), "models"),
        (_base(seeds=[0, 1.5]), "seeds"),
        (_base(seeds=[-1]), "seeds"),
        (_base(maps=[{"generator": "paper", "seeds": [-3]}]), "maps[0].seeds"),
        (_base(connectivity=6), "connectivity"),
        (_base(start="middle"), "start"),
        (_base(start=[-1, 2]), "start"),
        (_base(goal=[1, 2, 3]), "goal"),
        (_base(metric={"n_points": 5}), "metric.n_points"),
        (_base(metric={"n_time": 0}), "metric.n_time"),
        (_base(metric={"samples": 3}), "metric.samples"),
    ],
)
def test_config_errors_name_the_key(cfg, key, tmp_path):
    with pytest.raises(ConfigError) as err:
        parse_config(cfg, base=tmp_path)
    msg = str(err.value)
    assert msg.startswith(key + ":") or msg.startswith(key + " "), msg
    assert "\n" not in msg


def test_config_file_errors(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text("maps = [\n")
    with pytest.raises(ConfigError, match=r"bad.toml: invalid TOML \("):
        load_config(bad)
    with pytest.raises(ConfigError, match="no such config file"):
        load_config(tmp_path / "missing.toml")
    (tmp_path / "m.csv").write_text("0,0.5\n0.2\n")
    cfg = tmp_path / "c.toml"
    cfg.write_text('[[maps]]\nfile = "m.csv"\n')
    with pytest.raises(ConfigError, match=r"c.toml: maps\[0\].file: .*ragged"):
        load_config(cfg)
    assert main(["experiment", str(cfg), "--db", str(tmp_path / "x.sqlite")]) == 2
    assert not (tmp_path / "x.sqlite").exists()


def test_expansion_and_keys(tmp_path):
    sweep = parse_config(TINY)
    assert len(sweep.runs) == 2 * 3 * 2 == 12
    assert len({r.key for r in sweep.runs}) == 12
    assert [r.index for r in sweep.runs] == list(range(12))
    # the key is a function of the settings only: same settings in another sweep -> same key
    one = parse_config({**TINY, "name": "other", "maps": [{"generator": "paper", "size": 8, "n_threats": 2,
                                                           "seeds": [2]}], "formations": ["line"]})
    match = [r for r in sweep.runs if r.settings == one.runs[0].settings]
    assert len(match) == 1 and match[0].key == one.runs[0].key == run_key(one.runs[0].settings)
    # any setting changes the key
    assert parse_config({**TINY, "connectivity": 4}).runs[0].key != sweep.runs[0].key
    assert parse_config({**TINY, "metric": {"n_time": 3}}).runs[0].key != sweep.runs[0].key


def test_run_keys_are_the_settings_and_the_results_version():
    """The keys of a varied sweep: sraf 0.1.0's settings, plus the version of the results they give."""
    cfg = {
        "maps": [{"generator": "paper", "size": 8, "n_threats": 2, "seeds": [1, 2]}],
        "formations": [{"name": "column", "robots": 2}, {"name": "L", "offsets": [[0, 0], [1, 0], [1, 1]]}, "line",
                       "diamond", {"name": "wedge", "robots": 5, "spacing": 2},
                       {"name": "U", "offsets": [[1, 1], [2, 1]]}],
        "spacing": 1, "rotation_steps": [0, 90], "models": ["discrete", "continuous"], "teams": ["tsvi", "tspr"],
        "paths": ["pmm"], "seeds": [0, 7], "start": [3, 1], "goal": "Top", "connectivity": 4,
        "metric": {"n_time": 3, "n_points": 4},
    }
    runs = parse_config(cfg).runs
    assert len(runs) == 2 * 6 * 2 * 2 * 2 * 2
    # the settings hashed are byte for byte those of sraf 0.1.0 (results version 1) ...
    v1 = [hashlib.sha256(canonical(r.settings).encode()).hexdigest()[:32] for r in runs]
    assert hashlib.sha256("\n".join(v1).encode()).hexdigest() == \
        "e4bfe842b960d5824415b1505cff243486c0e6249a9815a27737b6654716955c"
    # ... and the keys add the results version, so rows computed before the metric or the plans changed
    # are recomputed, not served
    assert RESULTS_VERSION == 2 and not set(v1) & {r.key for r in runs}
    assert hashlib.sha256("\n".join(r.key for r in runs).encode()).hexdigest() == \
        "5c4791ff2d0586bae0f4852b49871371d67f6d63a8cce1f38dc54b1d15b5a1cc"
    assert parse_config(_base()).runs[0].settings == {
        "map": {"generator": "paper", "size": 6, "n_threats": None, "seed": 0},
        "formation": {"name": "column", "robots": 3, "offsets": None, "spacing": 1}, "rotation_step": 0,
        "team": "tspr", "path": "pts", "model": "discrete", "seed": 0, "start": "bottom", "goal": "top",
        "connectivity": 8, "metric": {"n_time": 10, "n_points": 9},
    }


def test_all_builtins():
    names = [(r.formation.name, r.formation.robots) for r in parse_config(_base(formations="all")).runs]
    assert names == [("column", 3), ("line", 3), ("wedge", 3)]
    names = [(r.formation.name, r.formation.robots) for r in parse_config(_base(formations="ALL", robots=4)).runs]
    assert names == [("column", 4), ("line", 4), ("wedge", 4), ("diamond", 4)]
    # a diamond alone keeps its own 4 robots; the top-level robots applies to every built-in
    assert parse_config(_base(formations=["diamond"])).runs[0].settings["formation"]["robots"] == 4


def test_formation_values(tmp_path):
    """Formation values sweep like the tables that describe them, and are planned as they are."""
    ell = [[0, 0], [1, 0], [1, 1]]
    given = parse_config(_base(formations=[sraf.make_formation(ell), sraf.make_formation("column", robots=3)]))
    tables = parse_config(_base(formations=[{"name": "custom", "offsets": ell}, "column"]))
    assert [r.key for r in given.runs] == [r.key for r in tables.runs]
    wide = sraf.make_formation("line", robots=3, spacing=2, sensing_range=3)
    cfg = {"maps": [{"generator": "paper", "size": 10, "n_threats": 3, "seeds": [4]}], "rotation_steps": [0, 90],
           "formations": [wide, {"name": "L", "offsets": ell, "spacing": 2}]}
    sweep = parse_config(cfg)
    assert sweep.runs[0].settings["formation"] == {"name": "line", "robots": 3, "offsets": None, "spacing": 2,
                                                   "sensing_range": 3.0}
    assert parse_config({**cfg, "formations": [{"name": "line", "spacing": 2}]}).runs[0].key != sweep.runs[0].key
    with pytest.raises(ConfigError, match=r"^formations\[0\]: offsets .* not multiples of the spacing 2"):
        parse_config(_base(formations=[sraf.Formation.from_dict({"offsets": [[0, 0], [1, 0]], "spacing": 2})]))
    db = tmp_path / "f.sqlite"
    assert run_sweep(sweep, db, workers=1, show_progress=False).computed == 4
    tmap = sraf.paper_environment(4, size=10, n_threats=3)
    rows = read_runs(db)
    for row, spec in zip(rows, sweep.runs):
        assert row["error"] is None and row["rotation_step"] == spec.settings["rotation_step"]
        offsets = json.loads(row["offsets"])
        if row["formation"] == "line":
            assert (row["robots"], row["spacing"], offsets) == (3, 2, [[0, 0], [0, -2], [0, 2]])
            _recheck(row, tmap.harm, offsets, sensing_range=3)
            # robots 3 apart at 90 degrees see each other only with the sensing range of 3
            assert row["objective"] == sraf.plan(tmap, wide, rotation_step=row["rotation_step"]).objective
        else:
            assert (row["robots"], row["spacing"], offsets) == (3, 2, [[0, 0], [2, 0], [2, 2]])
            _recheck(row, tmap.harm, offsets, sensing_range=2)


def test_seed_makes_the_map_when_no_map_seeds(tmp_path):
    sweep = parse_config(_base(seeds=[3, 4]))
    assert [r.settings["map"]["seed"] for r in sweep.runs] == [3, 4]
    fixed = parse_config(_base(maps=[{"generator": "paper", "size": 6, "seeds": [9]}], seeds=[3, 4]))
    assert [r.settings["map"]["seed"] for r in fixed.runs] == [9, 9]


def test_map_files_relative_to_config_and_hashed(tmp_path):
    (tmp_path / "maps").mkdir()
    harm = np.full((6, 5), 0.1)
    harm[:, 2] = 0.01
    save_map(sraf.ThreatMap(harm), tmp_path / "maps" / "a.csv")
    cfg = tmp_path / "sweep.toml"
    cfg.write_text('[[maps]]\nfile = "maps/a.csv"\n[[maps]]\nfiles = ["maps/a.csv"]\n')
    sweep = load_config(cfg)
    assert len(sweep.runs) == 1  # the same file twice is one run
    assert sweep.name == "sweep"
    key = sweep.runs[0].key
    db = tmp_path / "s.sqlite"
    assert run_sweep(sweep, db, workers=1, show_progress=False).computed == 1
    row = read_runs(db)[0]
    assert row["map"] == "maps/a.csv" and row["error"] is None
    ref = sraf.plan(harm, "column", robots=3)
    assert row["objective"] == ref.objective and row["steps"] == ref.steps
    harm[0, 0] = 0.2
    save_map(sraf.ThreatMap(harm), tmp_path / "maps" / "a.csv")
    assert load_config(cfg).runs[0].key != key  # a changed file is a new run


# --------------------------------------------------------------------------- runs and the database


def test_rows_match_the_library(tmp_path):
    cfg = {**TINY, "models": ["discrete", "continuous"], "rotation_steps": [90], "formations": ["column"],
           "teams": ["tspr", "tsvi"], "paths": ["pmm"], "start": "random", "goal": "random", "seeds": [5],
           "metric": {"n_time": 4, "n_points": 4}}
    db = tmp_path / "r.sqlite"
    out = run_sweep(parse_config(cfg), db, workers=1, show_progress=False)
    rows = read_runs(db)
    assert out.computed == len(rows) == 2 * 2 * 2
    con = sqlite3.connect(db)
    assert con.execute("PRAGMA journal_mode").fetchone()[0] == "wal"
    assert [r[1] for r in con.execute("PRAGMA table_info(runs)")] == list(COLUMN_NAMES)
    con.close()
    for row in rows:
        assert row["error"] is None
        tmap = sraf.paper_environment(row["map_seed"], size=8, n_threats=2)
        sr, sc = map(int, row["start_cell"].split(","))
        gr, gc = map(int, row["goal_cell"].split(","))
        # random endpoints put the formation's back on the bottom edge and its front on the top edge
        assert sr + 2 - 1 == 7 and gr == 0
        ref = sraf.plan(tmap, "column", robots=2, start=(sr, sc), goal=(gr, gc), team=row["team"], path="pmm",
                        model=row["model"], rotation_step=90)
        assert row["objective"] == ref.objective
        assert row["log_team_survival"] == ref.log_team_survival
        assert row["expected_survivors"] == pytest.approx(sum(ref.robot_survival))
        _recheck(row, tmap.harm, [[0, 0], [1, 0]], n_time=4, n_points=4)
        assert row["sraf_version"] == sraf.__version__
    # both models and maps share the seed's start column: the start only depends on the seed
    assert len({r["start_cell"] for r in rows}) == 1


def test_errors_are_recorded_once(tmp_path):
    harm = np.zeros((3, 3))
    save_map(sraf.ThreatMap(harm), tmp_path / "small.csv")
    cfg = tmp_path / "e.toml"
    cfg.write_text('formations = ["column", {name = "column", robots = 5}]\n[[maps]]\nfile = "small.csv"\n')
    db = tmp_path / "e.sqlite"
    first = run_sweep(load_config(cfg), db, workers=1, show_progress=False)
    assert (first.computed, first.errors) == (2, 1)
    bad = [r for r in read_runs(db) if r["robots"] == 5][0]
    assert bad["error"].startswith("SettingsError: start side") and bad["objective"] is None
    again = run_sweep(load_config(cfg), db, workers=1, show_progress=False)
    assert (again.skipped, again.computed) == (2, 0)  # not retried forever


def test_unexpected_failures_are_not_recorded_and_retried(tmp_path, monkeypatch):
    from sraf.experiments import runs

    real_plan = runs.run_plan

    def flaky(tmap, settings):
        if settings.formation.name == "line":
            raise RuntimeError("worker lost its disk")
        return real_plan(tmap, settings)

    sweep = parse_config(TINY)
    db = tmp_path / "u.sqlite"
    monkeypatch.setattr(runs, "run_plan", flaky)
    with pytest.raises(SweepError, match="4 run.*not recorded.*worker lost its disk"):
        run_sweep(sweep, db, workers=1, show_progress=False)
    assert len(read_runs(db)) == 8
    monkeypatch.setattr(runs, "run_plan", real_plan)
    out = run_sweep(sweep, db, workers=1, show_progress=False)
    assert (out.skipped, out.computed) == (8, 4)
    assert sorted(r["run_key"] for r in read_runs(db)) == sorted(r.key for r in sweep.runs)


@pytest.fixture(scope="module")
def tiny_serial(tmp_path_factory):
    """TINY run serially: the rows every other executor must reproduce."""
    db = tmp_path_factory.mktemp("serial") / "serial.sqlite"
    run_sweep(parse_config(TINY), db, workers=1, show_progress=False)
    rows = _strip(read_runs(db))
    assert len(rows) == 12 and all(r["error"] is None for r in rows)
    assert len({r["objective"] for r in rows}) > 3  # the settings really differ
    return rows


def test_serial_and_processes_agree(tmp_path, tiny_serial):
    run_sweep(parse_config(TINY), tmp_path / "procs.sqlite", workers=2, show_progress=False)
    assert _strip(read_runs(tmp_path / "procs.sqlite")) == tiny_serial


def test_serial_and_local_dask_agree(tmp_path, tiny_serial):
    pytest.importorskip("dask.distributed")
    run_sweep(parse_config(TINY), tmp_path / "dask.sqlite", workers=1, scheduler="local", show_progress=False)
    assert _strip(read_runs(tmp_path / "dask.sqlite")) == tiny_serial


def test_dask_missing_names_the_extra(tmp_path, monkeypatch, capsys):
    monkeypatch.setitem(sys.modules, "dask.distributed", None)  # what an install without the extra sees
    with pytest.raises(MissingDependencyError, match=r"^--scheduler \(sweeps on Dask\) needs .*'sraf\[dask\]'"):
        run_sweep(parse_config(_base()), tmp_path / "d.sqlite", scheduler="local", show_progress=False)
    (tmp_path / "c.toml").write_text('[[maps]]\ngenerator = "paper"\nsize = 6\n')
    assert main(["experiment", str(tmp_path / "c.toml"), "--scheduler", "local", "--quiet"]) == 2
    assert "pip install 'sraf[dask]'" in capsys.readouterr().err


def test_dask_scheduler_address(tmp_path):
    import logging

    LocalCluster = pytest.importorskip("dask.distributed").LocalCluster

    sweep = parse_config({**TINY, "formations": ["line"]})
    run_sweep(sweep, tmp_path / "serial.sqlite", workers=1, show_progress=False)
    with LocalCluster(n_workers=1, threads_per_worker=1, processes=True, dashboard_address=None,
                      silence_logs=logging.ERROR, scheduler_kwargs={"dashboard_address": ":0"}) as cluster:
        out = run_sweep(sweep, tmp_path / "remote.sqlite", scheduler=cluster.scheduler_address, show_progress=False)
    assert out.computed == 4
    assert _strip(read_runs(tmp_path / "remote.sqlite")) == _strip(read_runs(tmp_path / "serial.sqlite"))


def test_kill_9_and_resume(tmp_path):
    """A real ``sraf experiment`` process is killed mid-sweep; the restart finishes it, each run once."""
    cfg = {**TINY, "maps": [{"generator": "paper", "size": 12, "n_threats": 3}], "seeds": list(range(6)),
           "models": ["discrete", "continuous"], "paths": ["pts", "pmm"], "rotation_steps": [0, 45]}
    path = tmp_path / "k.toml"
    import tomli_w

    path.write_bytes(tomli_w.dumps(cfg).encode())
    sweep = load_config(path)
    total = len(sweep.runs)
    assert total == 6 * 3 * 2 * 2 * 2
    db = tmp_path / "k.sqlite"
    cmd = [sys.executable, "-m", "sraf.cli", "experiment", str(path), "--db", str(db), "--workers", "2", "--quiet"]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    deadline = time.monotonic() + 60
    n = 0
    try:
        while n < 1:
            assert proc.poll() is None, proc.stderr.read().decode()
            assert time.monotonic() < deadline, "no run committed within 60 s"
            time.sleep(0.005)
            if db.exists():
                try:
                    with sqlite3.connect(db, timeout=5) as con:
                        n = con.execute("SELECT count(*) FROM runs").fetchone()[0]
                except sqlite3.OperationalError:  # table not created yet
                    n = 0
        proc.send_signal(signal.SIGKILL)
    finally:
        proc.kill()
        proc.wait()
        proc.stderr.close()
    assert proc.returncode == -signal.SIGKILL
    with sqlite3.connect(db) as con:
        assert con.execute("PRAGMA integrity_check").fetchone()[0] == "ok"
        killed_at = con.execute("SELECT count(*) FROM runs").fetchone()[0]
    assert 1 <= killed_at < total, killed_at

    done = subprocess.run(cmd[:-1], capture_output=True, text=True, timeout=120)  # not --quiet: the summary
    assert done.returncode == 0, done.stderr
    # every run committed before the kill is skipped, every other one computed: nothing redone, nothing lost
    assert f"{total} run(s), {killed_at} already done, {total - killed_at} computed" in done.stderr
    rows = read_runs(db)
    keys = [r["run_key"] for r in rows]
    assert len(keys) == len(set(keys)) == total
    assert set(keys) == {r.key for r in sweep.runs}
    clean = tmp_path / "clean.sqlite"
    run_sweep(sweep, clean, workers=1, show_progress=False)
    assert _strip(rows) == _strip(read_runs(clean))
    # and once more: nothing left to do
    again = subprocess.run(cmd[:-1], capture_output=True, text=True, timeout=120)
    assert again.returncode == 0 and f"{total} already done, 0 computed" in again.stderr


# --------------------------------------------------------------------------- report


def test_report_tables_csv_and_png(tmp_path, capsys):
    cfg = {**TINY, "models": ["discrete", "continuous"], "rotation_steps": [0], "seeds": [0, 1],
           "maps": [{"generator": "paper", "size": 8, "n_threats": 2}]}
    db = tmp_path / "rep.sqlite"
    run_sweep(parse_config(cfg), db, workers=1, show_progress=False)
    runs = read_runs(db)
    out = tmp_path / "out"
    rep = report(db, out)
    assert len(rep.rows) == 3 * 2  # formations x models
    for g in rep.rows:
        mine = [r for r in runs if (r["formation"], r["model"]) == (g["formation"], g["model"])]
        assert g["runs"] == len(mine) == 2
        assert g["mean_objective"] == pytest.approx(sum(r["objective"] for r in mine) / 2)
        assert g["mean_metric"] == pytest.approx(sum(r["metric"] for r in mine) / 2)
    with open(out / "summary.csv", newline="") as fh:
        table = list(csv.DictReader(fh))
    assert len(table) == 6
    assert {(t["formation"], t["model"]) for t in table} == {(g["formation"], g["model"]) for g in rep.rows}
    for t, g in zip(table, rep.rows):
        assert math.isclose(float(t["mean_team_survival"]), g["mean_team_survival"])
    from PIL import Image

    with Image.open(out / "summary.png") as im:
        colours = {c for _, c in im.convert("RGB").getcolors(1 << 20)}
    for hexa in MODEL_COLORS.values():  # the bars are coloured by model
        assert tuple(int(hexa[i:i + 2], 16) for i in (1, 3, 5)) in colours
    png = (out / "summary.png").read_bytes()
    report(db, out)
    assert (out / "summary.png").read_bytes() == png  # the same database gives the same picture
    assert not [p for p in out.iterdir() if p.name.startswith(".")]  # atomic writes leave no temp files

    assert main(["experiment", "--report", str(db), "--out", str(tmp_path / "cli")]) == 0
    captured = capsys.readouterr()
    printed = captured.out
    assert "6 run(s)" not in printed and f"{len(runs)} run(s)" in printed
    assert "continuous" in printed and f"wrote {tmp_path / 'cli' / 'summary.png'}" in captured.err.splitlines()
    assert (tmp_path / "cli" / "summary.csv").read_text() == (out / "summary.csv").read_text()


def test_cli_usage_errors(tmp_path, capsys):
    assert main(["experiment"]) == 2
    assert "CONFIG.toml" in capsys.readouterr().err
    assert main(["experiment", "--report", str(tmp_path / "none.sqlite")]) == 2
    assert "no such database" in capsys.readouterr().err
    (tmp_path / "c.toml").write_text('[[maps]]\ngenerator = "paper"\nsize = 6\n')
    assert main(["experiment", str(tmp_path / "c.toml"), "--workers", "0"]) == 2
    assert "--workers" in capsys.readouterr().err
    junk = tmp_path / "junk.sqlite"
    junk.write_bytes(b"not a database at all" * 100)
    assert main(["experiment", str(tmp_path / "c.toml"), "--db", str(junk), "--quiet"]) == 2
    assert "junk.sqlite" in capsys.readouterr().err


def test_progress_bar_on_a_terminal(tmp_path, monkeypatch):
    import io

    class Tty(io.StringIO):
        def isatty(self):
            return True

    tty = Tty()
    monkeypatch.setattr(sys, "stderr", tty)
    cfg = {**TINY, "formations": ["column"], "rotation_steps": [0]}
    run_sweep(parse_config(cfg), tmp_path / "p.sqlite", workers=1, show_progress=True)
    assert "sweep tiny" in tty.getvalue() and "2/2" in tty.getvalue()
    quiet = Tty()
    monkeypatch.setattr(sys, "stderr", quiet)
    run_sweep(parse_config(cfg), tmp_path / "q.sqlite", workers=1, show_progress=False)
    assert quiet.getvalue() == ""


def test_docs_list_every_column_and_the_example_loads():
    root = Path(__file__).resolve().parents[1]
    doc = (root / "docs" / "experiments.md").read_text()
    for name in COLUMN_NAMES:
        assert f"| `{name}` |" in doc, name
    sweep = load_config(root / "examples" / "sweep.toml")
    assert len(sweep.runs) == 256  # the count its comment promises


# --------------------------------------------------------------------------- hostile configs and databases


def test_hostile_config_files_are_one_line_errors(tmp_path):
    from test_io import assert_deep_toml_refused, assert_special_files_refused

    assert_deep_toml_refused(tmp_path, load_config, ConfigError)
    assert_special_files_refused(tmp_path, load_config, ConfigError, "c.toml", "config file")


def test_sizes_that_cannot_fit_are_refused_up_front(tmp_path, monkeypatch):

    with pytest.raises(ConfigError, match=r"^maps\[0\].size: the harm grid of a 1000000x1000000 map alone needs "
                                          r"7.3 TiB, but .* of memory is available; use a smaller map$"):
        parse_config(_base(maps=[{"generator": "paper", "size": 1000000}]))
    monkeypatch.setattr(memory, "available_memory", lambda: 1 << 30)
    with pytest.raises(ConfigError, match=r"^metric: the samples of one robot over one plan step \(n_time = "
                                          r"100000000 x n_points = 9\) need 34.4 GiB, but 1.0 GiB of memory is "
                                          r"available; lower n_time or n_points$"):
        parse_config(_base(metric={"n_time": 100000000}))
    with pytest.raises(ConfigError, match=r"^metric: .*\(n_time = 10 x n_points = 100000000\) need 38.2 GiB"):
        parse_config(_base(metric={"n_points": 10000**2}))
    assert len(parse_config(_base(metric={"n_time": 1000, "n_points": 100})).runs) == 1


def test_seeds_are_checked_against_the_database_before_any_run(tmp_path, monkeypatch):
    from sraf.experiments import runs

    for seeds, where in (([10**20], "seeds"), ([2**63], "seeds")):
        with pytest.raises(ConfigError, match=rf"^{where} must be at most 2\*\*63 - 1 = 9223372036854775807, got"):
            parse_config(_base(seeds=seeds))
    with pytest.raises(ConfigError, match=r"^maps\[0\].seeds must be at most 2\*\*63 - 1"):
        parse_config(_base(maps=[{"generator": "paper", "size": 6, "seeds": [10**20]}]))
    # the largest seed is computed and stored exactly
    db = tmp_path / "s.sqlite"
    out = run_sweep(parse_config(_base(seeds=[2**63 - 1])), db, workers=1, show_progress=False)
    assert out.computed == 1 and read_runs(db)[0]["seed"] == 2**63 - 1 and read_runs(db)[0]["error"] is None
    assert runs  # (the module is imported for the monkeypatch fixture's sake in other tests)


def _fake_db(path, n=1440):
    from sraf.experiments.store import insert_run, open_db

    con = open_db(path)
    for i in range(n):
        row = dict.fromkeys(COLUMN_NAMES)
        row.update(run_key=f"{i:032x}", run_index=i, sweep="s", settings="x" * 400, poses="[[0, 1, 2]]" * 20)
        insert_run(con, row)
    con.close()
    return path


def _digest(path):
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def _siblings(path):
    return sorted(p.name for p in Path(path).parent.iterdir())


def test_a_corrupt_database_is_refused_and_left_as_it_was(tmp_path, capsys):
    db = _fake_db(tmp_path / "c.sqlite")
    data = bytearray(db.read_bytes())
    mid = len(data) // 2
    data[mid:mid + 8192] = np.random.default_rng(0).bytes(8192)  # 8 KiB overwritten mid-file
    db.write_bytes(bytes(data))
    before, files = _digest(db), _siblings(db)
    for call in (lambda: run_sweep(parse_config(_base()), db, workers=1, show_progress=False),
                 lambda: read_runs(db), lambda: report(db, tmp_path / "rep")):
        with pytest.raises(sraf.SrafError, match=r"^.*c.sqlite: the sweep database is corrupt \(SQLite: .*\); "
                                                 r"nothing was changed\. Move it aside") as exc:
            call()
        assert "\n" not in str(exc.value)
    assert _digest(db) == before and _siblings(db) == files  # no -wal, no -shm, no report
    cfg = tmp_path / "c.toml"
    cfg.write_text('[[maps]]\ngenerator = "paper"\nsize = 6\n')
    assert main(["experiment", str(cfg), "--db", str(db)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "corrupt" in err and "already done" not in err
    assert _digest(db) == before


def test_a_foreign_sqlite_file_is_refused_before_its_journal_mode_changes(tmp_path):
    db = tmp_path / "other.sqlite"
    con = sqlite3.connect(db)
    con.execute("CREATE TABLE customers (id INTEGER, name TEXT)")
    con.execute("INSERT INTO customers VALUES (1, 'ada')")
    con.commit()
    con.close()
    before, files = _digest(db), _siblings(db)
    with pytest.raises(sraf.SrafError, match=r"other.sqlite: not an sraf sweep database \(it has table 'customers' "
                                             r"and no 'runs'\); nothing was changed"):
        run_sweep(parse_config(_base()), db, workers=1, show_progress=False)
    assert _digest(db) == before and _siblings(db) == files
    con = sqlite3.connect(db)
    assert con.execute("PRAGMA journal_mode").fetchone()[0] == "delete"
    con.close()
    # a 'runs' table of another program: refused the same way
    con = sqlite3.connect(tmp_path / "runs.sqlite")
    con.execute("CREATE TABLE runs (id INTEGER)")
    con.close()
    before = _digest(tmp_path / "runs.sqlite")
    with pytest.raises(sraf.SrafError, match=r"table 'runs' lacks column 'run_key'.*nothing was changed"):
        run_sweep(parse_config(_base()), tmp_path / "runs.sqlite", workers=1, show_progress=False)
    assert _digest(tmp_path / "runs.sqlite") == before
    # a sound database is used as before, also while a writer holds runs in its WAL file
    from sraf.experiments.store import done_keys, insert_run, open_db

    good = _fake_db(tmp_path / "good.sqlite", n=3)
    assert len(read_runs(good)) == 3
    con = open_db(good)
    try:
        row = dict.fromkeys(COLUMN_NAMES)
        row.update(run_key="f" * 32, run_index=3, sweep="s")
        insert_run(con, row)
        assert (tmp_path / "good.sqlite-wal").exists()
        assert len(read_runs(good)) == 4 and "f" * 32 in done_keys(good)
    finally:
        con.close()


def test_an_unreachable_scheduler_leaves_no_database(tmp_path, monkeypatch):
    pytest.importorskip("dask.distributed")
    from sraf.experiments import executors

    monkeypatch.setattr(executors, "_CONNECT_TIMEOUT", 1, raising=False)
    db = tmp_path / "d.sqlite"
    with pytest.raises(sraf.SrafError, match=r"^--scheduler tcp://127.0.0.1:1: cannot connect"):
        run_sweep(parse_config(_base()), db, scheduler="tcp://127.0.0.1:1", show_progress=False)
    assert not db.exists() and _siblings(db) == []


def test_a_sweep_whose_plan_cannot_fit_is_refused_before_any_run(tmp_path, monkeypatch):
    cfg = {"maps": [{"generator": "paper", "size": 6}, {"generator": "paper", "size": 300}],
           "formations": [{"name": "wedge", "robots": 5}], "rotation_steps": [0, 45], "models": ["continuous"]}
    fits = parse_config(cfg)  # plenty of memory: every run is kept
    assert len(fits.runs) == 4
    # a 300x300 map x 8 layers of a 5-robot wedge needs far more than 50 MB; the 6x6 map and the rigid wedge do not
    monkeypatch.setattr(memory, "available_memory", lambda: 50 << 20)
    with pytest.raises(ConfigError, match=r"formation wedge at rotation step 45, continuous model, on the 300x300 map: "
                                          r"the plan needs .* but 50.0 MiB of memory is available"):
        parse_config(cfg)
    cfg["maps"] = cfg["maps"][:1]
    assert len(parse_config(cfg).runs) == 2
