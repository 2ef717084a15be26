"""The paper's experiment: outputs, determinism, the paired t-test, and the CLI."""

from __future__ import annotations

import csv
import json
import math

import numpy as np
import pytest
from scipy.stats import ttest_rel

import sraf
from sraf.cli import main
from sraf.evaluate.exposure import sampled_exposure
from sraf.experiments.reproduce import environment_seed, paired_test, reproduce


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
        assert {"discrete_mean", "continuous_mean", "p_value"} <= set(e)
    for f in ("fig7_metric.png", "paths_env1.png"):
        assert (two_runs / f).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    report = (two_runs / "report.md").read_text()
    assert "![Fig. 7](fig7_metric.png)" in report and "paths_env2.png" in report


def test_runs_csv_recomputes_summary(two_runs):
    """Each row is re-planned and re-evaluated independently; means and p-values follow from the rows."""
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
            m = sampled_exposure(res, tmap).metric
            assert float(r["metric"]) == pytest.approx(m, rel=1e-12)
            assert int(r["steps"]) == res.steps
            metrics[r["model"]].append(m)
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
    assert (tmp_path / "again" / "runs.csv").read_bytes() == (two_runs / "runs.csv").read_bytes()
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


def test_cli_errors(tmp_path, capsys):
    f = tmp_path / "file"
    f.write_text("x")
    assert main(["reproduce", "--out", str(f), "--no-sim"]) == 2
    assert "not a directory" in capsys.readouterr().err
    assert main(["reproduce", "--out", str(tmp_path / "d"), "--runs", "0", "--no-sim"]) == 2
