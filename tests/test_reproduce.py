"""The paper's experiment: outputs, determinism, the paired t-test, and the CLI."""

from __future__ import annotations

import csv
import json
import math

import numpy as np
import pytest
from scipy.stats import ttest_rel

import reference as R
import sraf
from sraf.cli import main
from sraf.experiments.reproduce import environment_seed, paired_test, reproduce
from test_evaluate import brute_sampled


@pytest.fixture(scope="module")
def two_runs(tmp_path_factory):
    out = tmp_path_factory.mktemp("rep")
    assert main(["reproduce", "--out", str(out), "--seed", "4", "--runs", "2", "--no-sim", "--quiet"]) == 0
    return out


def read_rows(path):
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def test_files_and_summary(two_runs):
    names = {p.name for p in two_runs.iterdir()}
    assert names == {"summary.json", "runs.csv", "report.md", "fig7_metric.png",
                     "paths_env1.png", "paths_env2.png", "paths_env3.png"}
    summary = json.loads((two_runs / "summary.json").read_text())
    envs = summary["environments"]
    assert [e["name"] for e in envs] == ["Environment 1", "Environment 2", "Environment 3"]
    for e in envs:
        assert e["runs"] == 2
        assert set(e) == {"name", "map_seed", "runs", "discrete_mean", "continuous_mean", "discrete_sd",
                          "continuous_sd", "t_statistic", "p_value", "p_value_one_sided", "p_value_note",
                          "continuous_lower"}  # no sim_* keys without the simulation
    assert summary["settings"] == {
        "seed": 4, "runs": 2, "environments": 3, "size": 20, "formation": "column", "robots": 3, "team": "tspr",
        "path": "pts", "rotation_step": 0, "connectivity": 8, "n_time": 10, "n_points": 9, "simulate": False,
        "kinematics": None,
        "metric": "sampled exposure: sum of -ln s over readings / readings (lower is better)",
        "test": "paired t-test (scipy.stats.ttest_rel), two-sided; one-sided: continuous lower",
    }
    from PIL import Image

    with Image.open(two_runs / "paths_env1.png") as im:
        colours = {c for _, c in im.convert("RGB").getcolors(1 << 20)}
    assert (0xAD, 0xD8, 0xE6) in colours  # harm 0 in sraf.plot.plans.HARM_CMAP's light blue
    report = (two_runs / "report.md").read_text()
    assert "![Fig. 7](fig7_metric.png)" in report and "paths_env2.png" in report


def test_runs_csv_recomputes_summary(two_runs):
    """Each row's plan is re-evaluated by the reference model and the metric's definition; the summary follows."""
    rows = read_rows(two_runs / "runs.csv")
    assert len(rows) == 3 * 2 * 2
    summary = json.loads((two_runs / "summary.json").read_text())["environments"]
    for e, env in enumerate(summary, start=1):
        mine = [r for r in rows if r["environment"] == env["name"]]
        tmap = sraf.paper_environment(environment_seed(4, e))
        assert {int(r["map_seed"]) for r in mine} == {environment_seed(4, e)}
        metrics = {"discrete": [], "continuous": []}
        for r in mine:
            start, goal = (int(r["start_row"]), int(r["start_col"])), (int(r["goal_row"]), int(r["goal_col"]))
            assert start[0] == 17 and goal[0] == 0  # tail of the column on the bottom edge, head on the top edge
            res = sraf.plan(tmap, "column", robots=3, start=start, goal=goal, model=r["model"])
            assert int(r["steps"]) == res.steps and res.poses[0][1:] == start and res.poses[-1][1:] == goal
            ev = R.evaluate(tmap.harm, None, R.layers([(0, 0), (1, 0), (2, 0)], 0), res.poses, team="tspr",
                            path="pts", model=r["model"], connectivity=8)
            assert float(r["log_objective"]) == pytest.approx(ev.log_objective, rel=1e-9)
            assert float(r["team_survival"]) == pytest.approx(ev.team_survival, rel=1e-9)
            m, _ = brute_sampled(res.cells, tmap.harm, 10, 3)
            assert float(r["metric"]) == pytest.approx(m, rel=1e-9)
            metrics[r["model"]].append(float(r["metric"]))
        assert env["discrete_mean"] == pytest.approx(np.mean(metrics["discrete"]))
        assert env["continuous_mean"] == pytest.approx(np.mean(metrics["continuous"]))
        if env["p_value"] is None:
            assert env["p_value_note"]
        else:
            assert env["p_value"] == pytest.approx(ttest_rel(metrics["discrete"], metrics["continuous"]).pvalue)
    # runs differ in their endpoints
    ends = {(r["environment"], r["start_col"], r["goal_col"]) for r in rows}
    assert len(ends) == 3 * 2


def test_same_seed_same_bytes_other_seed_differs(two_runs, tmp_path):
    reproduce(tmp_path / "again", seed=4, runs=2, simulate=False)
    assert (tmp_path / "again" / "summary.json").read_bytes() == (two_runs / "summary.json").read_bytes()
    for f in ("runs.csv", "report.md", "fig7_metric.png", "paths_env1.png", "paths_env3.png"):
        assert (tmp_path / "again" / f).read_bytes() == (two_runs / f).read_bytes(), f
    reproduce(tmp_path / "other", seed=5, runs=2, simulate=False, environments=1, size=10)
    assert (tmp_path / "other" / "summary.json").read_bytes() != (two_runs / "summary.json").read_bytes()


def test_paired_test_undefined_cases():
    t, p, p1, note = paired_test([0.0, 0.0, 0.0], [0.0, 0.0, 0.0])
    assert (t, p, p1) == (None, None, None) and "equal" in note
    assert paired_test([1.0, 2.0, 3.0], [0.5, 1.5, 2.5])[1] is None  # constant difference
    assert "at least 2" in paired_test([1.0], [2.0])[3]
    assert "infinite" in paired_test([math.inf, 1.0], [1.0, 2.0])[3]
    t, p, p1, note = paired_test([1.0, 2.0, 3.5], [0.9, 1.5, 2.0])
    ref = ttest_rel([1.0, 2.0, 3.5], [0.9, 1.5, 2.0])
    assert note is None and p == pytest.approx(ref.pvalue) and t == pytest.approx(ref.statistic)
    assert p1 == pytest.approx(ref.pvalue / 2)  # t > 0: continuous lower, one-sided p is half


def test_zero_variance_environment_reports_null(tmp_path, monkeypatch):
    """A map where both models find equally safe paths: every difference is 0, p-value null with a reason."""
    import sraf.experiments.reproduce as rp

    monkeypatch.setattr(rp, "paper_environment", lambda seed, size=20: sraf.ThreatMap(np.zeros((size, size))))
    res = rp.reproduce(tmp_path, seed=0, runs=2, simulate=False, environments=1, size=6)
    summary = json.loads((tmp_path / "summary.json").read_text())["environments"][0]
    assert summary["p_value"] is None and "equal" in summary["p_value_note"]
    assert summary["discrete_mean"] == 0.0 == summary["continuous_mean"]
    assert "p-value not reported" in (tmp_path / "report.md").read_text()
    assert res.environments[0].p_value is None


def test_with_simulation(tmp_path):
    res = reproduce(tmp_path, seed=1, runs=2, simulate=True, environments=1, size=8)
    rows = read_rows(tmp_path / "runs.csv")
    assert all(r["sim_metric"] and r["sim_arrived"] == "true" for r in rows)
    env = json.loads((tmp_path / "summary.json").read_text())["environments"][0]
    assert env["sim_discrete_mean"] == pytest.approx(np.mean([float(r["sim_metric"]) for r in rows
                                                              if r["model"] == "discrete"]))
    assert (tmp_path / "fig7_sim.png").is_file() and "fig7_sim.png" in res.files


def test_progress_messages(tmp_path, capsys):
    said = []
    reproduce(tmp_path / "lib", seed=2, runs=2, simulate=False, environments=2, size=8, on_progress=said.append)
    assert said == ["Environment 1: run 1/2 done", "Environment 1: run 2/2 done",
                    "Environment 2: run 1/2 done", "Environment 2: run 2/2 done"]
    assert main(["reproduce", "--out", str(tmp_path / "cli"), "--seed", "2", "--runs", "2", "--environments", "1",
                 "--size", "8", "--no-sim"]) == 0
    err = capsys.readouterr().err
    assert err == "sraf reproduce: Environment 1: run 1/2 done\nsraf reproduce: Environment 1: run 2/2 done\n"


def test_cli_errors(tmp_path, capsys):
    f = tmp_path / "file"
    f.write_text("x")
    assert main(["reproduce", "--out", str(f), "--no-sim"]) == 2
    assert "not a directory" in capsys.readouterr().err
    assert main(["reproduce", "--out", str(tmp_path / "d"), "--runs", "0", "--no-sim"]) == 2
    assert "runs must be a positive integer, got 0" in capsys.readouterr().err
