"""The paper's experiment: outputs, determinism, the paired t-test, and the CLI."""

from __future__ import annotations

import csv
import json
import math
import os
from pathlib import Path

import numpy as np
import pytest
from scipy.stats import ttest_rel

import reference as R
import sraf
from sraf.cli import main
from sraf.evaluate.exposure import step_durations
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
        # (issue 9: "t_statistic" became "statistic", as --test wilcoxon gives W; the other measures were added)
        # (issue 24: the paper's claim and the survival counted per cell entered were added)
        assert set(e) == {"name", "map_seed", "runs", "discrete_mean", "continuous_mean", "discrete_sd",
                          "continuous_sd", "statistic", "p_value", "p_value_one_sided", "p_value_note",
                          "continuous_lower", "claim", "total_exposure", "neg_log_survival",
                          "neg_log_survival_discrete"}  # no sim_* keys without the simulation
        for key in ("total_exposure", "neg_log_survival", "neg_log_survival_discrete"):
            assert set(e[key]) == {"discrete_mean", "continuous_mean", "discrete_sd", "continuous_sd", "statistic",
                                   "p_value", "p_value_one_sided", "p_value_note", "continuous_lower"}
    settings = dict(summary["settings"])
    # issue 9 added the open choices and the measures to the settings
    added = {k: settings.pop(k) for k in ("generator", "generator_description", "paired_test", "motion", "measures",
                                          "shared_survival_model", "robustness_seeds", "claim", "claim_thresholds",
                                          "claim_rule")}
    assert settings == {
        "seed": 4, "runs": 2, "environments": 3, "size": 20, "formation": "column", "robots": 3, "team": "tspr",
        "path": "pts", "rotation_step": 0, "connectivity": 8, "n_time": 10, "n_points": 9, "simulate": False,
        "kinematics": None,
        "metric": "sampled exposure: sum of -ln s over readings / readings (lower is better)",
        "test": "paired t-test (scipy.stats.ttest_rel), two-sided; one-sided: continuous lower",
    }
    assert added["generator"] == "smooth" and added["paired_test"] == "ttest"
    assert added["shared_survival_model"] == "continuous" and added["robustness_seeds"] == [4, 5, 6, 7, 8]
    assert set(added["measures"]) == {"metric", "total_exposure", "neg_log_survival", "neg_log_survival_discrete"}
    assert added["claim_thresholds"] == [0.1, 0.1, 0.5] and "p - value < 0.5 in Environment 3" in added["claim"]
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
            # the shared model: -ln team survival of this plan under the continuous model, whichever made it
            cont = R.evaluate(tmap.harm, None, R.layers([(0, 0), (1, 0), (2, 0)], 0), res.poses, team="tspr",
                              path="pts", model="continuous", connectivity=8)
            assert float(r["neg_log_survival"]) == pytest.approx(-math.log(cont.team_survival), rel=1e-9)
            # issue 24: the discrete model's reading of this plan, whichever made it (each cell entered counted once)
            disc = R.evaluate(tmap.harm, None, R.layers([(0, 0), (1, 0), (2, 0)], 0), res.poses, team="tspr",
                              path="pts", model="discrete", connectivity=8)
            assert float(r["neg_log_survival_discrete"]) == pytest.approx(-disc.log_team, rel=1e-9)
            if r["model"] == "discrete":  # the plan's own model: its team survival
                assert float(r["neg_log_survival_discrete"]) == pytest.approx(-math.log(float(r["team_survival"])),
                                                                               rel=1e-9)
            # the total exposure: the metric's readings not divided by their number (mean reading x robot-time)
            duration = float(np.sum(step_durations(res)))
            assert float(r["total_exposure"]) == pytest.approx(m * 3 * duration, rel=1e-9)
        assert env["discrete_mean"] == pytest.approx(np.mean(metrics["discrete"]))
        assert env["continuous_mean"] == pytest.approx(np.mean(metrics["continuous"]))
        if env["p_value"] is None:
            assert env["p_value_note"]
        else:
            assert env["p_value"] == pytest.approx(ttest_rel(metrics["discrete"], metrics["continuous"]).pvalue)
    # runs differ in their endpoints
    ends = {(r["environment"], r["start_col"], r["goal_col"]) for r in rows}
    assert len(ends) == 3 * 2


def test_paper_claim_and_verdict_per_environment(two_runs):
    """Issue 24: report.md and summary.json state the paper's claim, its thresholds and a verdict per environment.

    Each verdict is recomputed from runs.csv: the claim holds where the continuous model's mean of the paper's
    metric is lower and the two-sided paired t-test's p-value is below 0.1 (environments 1, 2) or 0.5 (3).
    """
    rows = read_rows(two_runs / "runs.csv")
    summary = json.loads((two_runs / "summary.json").read_text())
    report = (two_runs / "report.md").read_text()
    assert ("continuous modeling is significantly more effective compared to discrete modeling (using t-test, "
            "p - value < 0.1 in Environment 1 and 2, and p - value < 0.5 in Environment 3)") in report
    held = 0
    for e, env in enumerate(summary["environments"], start=1):
        d = [float(r["metric"]) for r in rows if r["environment"] == env["name"] and r["model"] == "discrete"]
        c = [float(r["metric"]) for r in rows if r["environment"] == env["name"] and r["model"] == "continuous"]
        threshold = (0.1, 0.1, 0.5)[e - 1]
        p = paired_test(d, c)[1]
        holds = p is not None and p < threshold and np.mean(c) < np.mean(d)
        held += holds
        claim = env["claim"]
        assert claim["threshold"] == threshold and claim["measure"] == "metric"
        assert claim["p_value"] == env["p_value"] and claim["continuous_lower"] == bool(np.mean(c) < np.mean(d))
        assert claim["verdict"] == ("holds" if holds else "does not hold")
        assert (claim["reason"] is None) == holds
        verdict = "holds" if holds else f"does not hold** ({claim['reason']})"
        assert (f"| {env['name']} | continuous lower, p < {threshold:g} | {'yes' if claim['continuous_lower'] else 'no'}"
                f" | {'n/a' if p is None else format(p, '.3g')} | **{verdict}") in report
    assert f"The claim holds in {held} of 3 environment(s)" in report


def test_claim_verdict_rules():
    """The verdict's rule on hand-made per-run values: direction, threshold, undefined test, no claim past 3."""
    from sraf.experiments.reproduce import ModelComparison, claim_verdict

    lower = ModelComparison.of([1.0, 2.0, 3.5], [0.9, 1.5, 2.0], "ttest")  # p = 0.235
    assert 0.1 < lower.p_value < 0.5
    assert claim_verdict(lower, 3).holds and claim_verdict(lower, 3).reason is None
    assert not claim_verdict(lower, 1).holds and "not below 0.1" in claim_verdict(lower, 2).reason
    strong = ModelComparison.of([1.0, 2.0, 3.0, 4.0], [0.5, 1.4, 2.6, 3.4], "ttest")
    assert strong.p_value < 0.1 and claim_verdict(strong, 1).verdict == "holds"
    higher = ModelComparison.of([0.5, 1.4, 2.6, 3.4], [1.0, 2.0, 3.0, 4.0], "ttest")  # the same p, other way round
    assert higher.p_value < 0.1 and claim_verdict(higher, 1).verdict == "does not hold"
    assert claim_verdict(higher, 1).reason == "the continuous model's mean is not lower"
    same = ModelComparison.of([1.0, 2.0], [1.0, 2.0], "ttest")
    assert not claim_verdict(same, 1).holds and "undefined" in claim_verdict(same, 1).reason
    assert claim_verdict(strong, 4) is None and claim_verdict(strong, 0) is None


def test_no_claim_past_the_third_environment(tmp_path):
    reproduce(tmp_path, seed=1, runs=2, simulate=False, environments=4, size=8, robustness_seeds=0)
    envs = json.loads((tmp_path / "summary.json").read_text())["environments"]
    assert [e["claim"] is None for e in envs] == [False, False, False, True]
    assert "| Environment 4 | none (the paper has 3 environments) |" in (tmp_path / "report.md").read_text()


def test_survival_counted_per_cell_entered(two_runs):
    """Issue 24: the discrete model's reading for both plans; under it the discrete plans are optimal by construction,
    as the continuous plans are under the continuous reading (the report says so)."""
    rows = read_rows(two_runs / "runs.csv")
    summary = json.loads((two_runs / "summary.json").read_text())
    for env in summary["environments"]:
        mine = [r for r in rows if r["environment"] == env["name"]]
        disc = [r for r in mine if r["model"] == "discrete"]
        cont = [r for r in mine if r["model"] == "continuous"]
        for rd, rc in zip(disc, cont):
            assert (rd["run"], rd["start_col"], rd["goal_col"]) == (rc["run"], rc["start_col"], rc["goal_col"])
            x, y = float(rd["neg_log_survival_discrete"]), float(rc["neg_log_survival_discrete"])
            assert x <= y + 1e-9 * max(1.0, y)  # each model's plan is the safest under its own reading
            x, y = float(rc["neg_log_survival"]), float(rd["neg_log_survival"])
            assert x <= y + 1e-9 * max(1.0, y)
        m = env["neg_log_survival_discrete"]
        assert m["discrete_mean"] == pytest.approx(np.mean([float(r["neg_log_survival_discrete"]) for r in disc]))
        assert m["continuous_mean"] == pytest.approx(np.mean([float(r["neg_log_survival_discrete"]) for r in cont]))
    report = (two_runs / "report.md").read_text()
    assert "**Team survival under each model's reading, for both plans**" in report
    assert "| environment | continuous reading: discrete plans | continuous plans | p | per cell entered:" in report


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
    # (robustness_seeds=0 added in issue 9: the robustness table reports its own progress, tested below)
    reproduce(tmp_path / "lib", seed=2, runs=2, simulate=False, environments=2, size=8, on_progress=said.append,
              robustness_seeds=0)
    assert said == ["Environment 1: run 1/2 done", "Environment 1: run 2/2 done",
                    "Environment 2: run 1/2 done", "Environment 2: run 2/2 done"]
    assert main(["reproduce", "--out", str(tmp_path / "cli"), "--seed", "2", "--runs", "2", "--environments", "1",
                 "--size", "8", "--no-sim", "--robustness-seeds", "0"]) == 0
    err = capsys.readouterr().err.splitlines()
    assert [line for line in err if not line.startswith("wrote ")] == [
        "sraf reproduce: Environment 1: run 1/2 done", "sraf reproduce: Environment 1: run 2/2 done"]
    assert f"wrote {tmp_path / 'cli' / 'report.md'}" in err  # then each file written


def test_cli_errors(tmp_path, capsys):
    f = tmp_path / "file"
    f.write_text("x")
    assert main(["reproduce", "--out", str(f), "--no-sim"]) == 2
    assert "not a directory" in capsys.readouterr().err
    assert main(["reproduce", "--out", str(tmp_path / "d"), "--runs", "0", "--no-sim"]) == 2
    assert "runs must be a positive integer, got 0" in capsys.readouterr().err


@pytest.mark.parametrize("argv,message", [
    (["--seed", "-1"], "seed must be a non-negative integer, got -1"),
    (["--runs", "-3"], "runs must be a positive integer, got -3"),
    (["--n-points", "5"], "n_points must be a perfect square"),
    (["--n-time", "0"], "n_time must be a positive integer"),
    (["--size", "100000"], "size 100000 is too large: at most 500"),
    (["--robustness-seeds", "-1"], "robustness_seeds must be a non-negative integer"),
    (["--runs", "100000", "--environments", "1000"], "plans, more than 200000"),
    (["--n-time", "1000000000"], "readings per robot"),
])
def test_bad_argument_is_one_line_and_creates_nothing(tmp_path, capsys, argv, message):
    """Issue 9: `reproduce --seed -1` tracebacked and left an empty directory; every argument is checked first."""
    out = tmp_path / "new" / "dir"
    assert main(["reproduce", "--out", str(out), "--no-sim", *argv]) == 2
    err = capsys.readouterr().err
    assert message in err and err.count("\n") == 1 and "Traceback" not in err
    assert not (tmp_path / "new").exists()


def test_unwritable_output_is_refused_before_computing(tmp_path, capsys, monkeypatch):
    import sraf.experiments.reproduce as rp

    ran = []
    monkeypatch.setattr(rp, "_experiment", lambda *a, **k: ran.append(1))
    locked = tmp_path / "locked"
    locked.mkdir()
    locked.chmod(0o500)
    try:
        if not __import__("os").access(locked, __import__("os").W_OK):  # root can write anywhere
            assert main(["reproduce", "--out", str(locked / "r"), "--no-sim"]) == 2
            assert "permission denied" in capsys.readouterr().err and not ran
    finally:
        locked.chmod(0o700)
    f = tmp_path / "file"
    f.write_text("x")
    assert main(["reproduce", "--out", str(f / "sub"), "--no-sim"]) == 2
    assert f"{f} is not a directory" in capsys.readouterr().err and not ran


def test_quiet_short_flag(tmp_path, capsys):
    assert main(["reproduce", "--out", str(tmp_path), "--runs", "2", "--environments", "1", "--size", "8",
                 "--no-sim", "-q"]) == 0
    assert capsys.readouterr().err == ""


def test_generators():
    sparse, dense = (rp_gen(name)(7, 20) for name in ("sparse", "dense"))
    for m, density in ((sparse, 0.2), (dense, 0.8)):
        harmful = (m.harm > 0).mean()
        assert abs(harmful - density) < 0.08 and m.harm.max() < 0.5
    assert (rp_gen("smooth")(7, 20).harm == sraf.paper_environment(7).harm).all()
    assert (rp_gen("sparse")(7, 20).harm == sparse.harm).all()  # seeded


def rp_gen(name):
    from sraf.experiments.reproduce import GENERATORS

    return GENERATORS[name][0]


def test_wilcoxon_and_generator_choice(tmp_path):
    """--generator and --test change the maps and the test, and report.md says which were chosen."""
    from sraf.experiments.reproduce import uniform_environment

    res = reproduce(tmp_path, seed=3, runs=6, simulate=False, environments=1, size=10, generator="dense",
                    test="wilcoxon", robustness_seeds=0)
    rows = read_rows(tmp_path / "runs.csv")
    tmap = uniform_environment(environment_seed(3, 1), size=10, density=0.8)
    r0 = rows[0]
    plan = sraf.plan(tmap, "column", robots=3, start=(int(r0["start_row"]), int(r0["start_col"])),
                     goal=(int(r0["goal_row"]), int(r0["goal_col"])), model=r0["model"])
    assert float(r0["log_objective"]) == pytest.approx(plan.log_objective, rel=1e-12)
    d = [float(r["metric"]) for r in rows if r["model"] == "discrete"]
    c = [float(r["metric"]) for r in rows if r["model"] == "continuous"]
    assert res.environments[0].p_value == paired_test(d, c, test="wilcoxon")[1]
    report = (tmp_path / "report.md").read_text()
    assert "`dense`: uniform random" in report and "Wilcoxon signed-rank test" in report
    assert "Generator `dense`, seed 3, 6 runs per environment, paired Wilcoxon" in report
    assert json.loads((tmp_path / "summary.json").read_text())["settings"]["paired_test"] == "wilcoxon"


def test_paired_wilcoxon():
    d, c = [1.0, 2.0, 3.5, 4.0, 5.0], [0.9, 1.5, 2.0, 4.2, 3.0]
    from scipy.stats import wilcoxon

    stat, p, p1, note = paired_test(d, c, test="wilcoxon")
    assert note is None and p == pytest.approx(wilcoxon(d, c).pvalue)
    assert p1 == pytest.approx(wilcoxon(d, c, alternative="greater").pvalue)
    assert "are 0" in paired_test([1.0, 2.0], [1.0, 2.0], test="wilcoxon")[3]
    # a constant non-zero difference is undefined for the t-test, not for the signed-rank test
    assert paired_test([1.0, 2.0, 3.0], [0.5, 1.5, 2.5], test="wilcoxon")[1] is not None
    with pytest.raises(sraf.SettingsError, match="test 'sign' is unknown"):
        paired_test(d, c, test="sign")


def test_robustness_table(two_runs):
    """Every generator x seed x environment x measure has both tests; the main run is one of the cells."""
    summary = json.loads((two_runs / "summary.json").read_text())
    rows = summary["robustness"]
    assert len(rows) == 3 * 5 * 3 * 2
    assert {r["generator"] for r in rows} == {"smooth", "sparse", "dense"}
    assert {r["seed"] for r in rows} == {4, 5, 6, 7, 8}
    mine = {r["environment"]: r for r in rows if (r["generator"], r["seed"], r["measure"]) == ("smooth", 4, "metric")}
    for env in summary["environments"]:
        assert mine[env["name"]]["discrete_mean"] == env["discrete_mean"]
        assert mine[env["name"]]["p_ttest"] == env["p_value"]
    report = (two_runs / "report.md").read_text()
    assert "How the conclusion depends on the choices the paper leaves open" in report
    assert "| smooth | Wilcoxon |" in report and "| dense | t-test |" in report and "seed 8" in report
    # issue 24: the paper's claim counted over the (generator, seed) experiments, from the rows themselves
    held = {t: sum(all(r[f"p_{t}"] is not None and r[f"p_{t}"] < thr and r["continuous_mean"] < r["discrete_mean"]
                       for r, thr in zip([x for x in rows if (x["generator"], x["seed"], x["measure"]) == (g, sd, "metric")],
                                         (0.1, 0.1, 0.5)))
                   for g in ("smooth", "sparse", "dense") for sd in range(4, 9)) for t in ("ttest", "wilcoxon")}
    assert (f"in environment(s) 1, 2, 3) holds in every one of them in {held['ttest']} (t-test), {held['wilcoxon']} "
            "(Wilcoxon) of the 15 (generator, seed) experiments.") in report


def test_robustness_progress(tmp_path):
    said = []
    reproduce(tmp_path, seed=2, runs=2, simulate=False, environments=1, size=8, on_progress=said.append,
              robustness_seeds=2)
    assert said[2:] == [f"robustness: generator {g}, seed {s} done ({n}/6)"
                        for n, (g, s) in enumerate([(g, s) for g in ("smooth", "sparse", "dense") for s in (2, 3)],
                                                   start=1) if (g, s) != ("smooth", 2)]


def test_figure_titles_share_one_survival_model(tmp_path, monkeypatch):
    """Issue 9: the paths figures compared each plan's survival under its own model; now both the continuous one."""
    import sraf.plot.experiments as pe

    titles = []
    real = pe.save_paths_figure
    monkeypatch.setattr(pe, "save_paths_figure", lambda path, tmap, plans, t: titles.append(t) or real(path, tmap,
                                                                                                         plans, t))
    res = reproduce(tmp_path, seed=1, runs=2, simulate=False, environments=1, size=8, robustness_seeds=0)
    (disc, cont), = titles
    for title, model in ((disc, "discrete"), (cont, "continuous")):
        rec = next(r for r in res.runs if r.run == 1 and r.model == model)
        assert "team survival (continuous model)" in title and f"{math.exp(-rec.neg_log_survival):.3g}" in title
    assert res.runs[0].team_survival != math.exp(-res.runs[0].neg_log_survival)  # the discrete plan's own differs


DOCS = Path(__file__).resolve().parents[1] / "docs" / "reproduce.md"
BEGIN = "<!-- results: begin"
END = "<!-- results: end -->"


def test_docs_results_are_what_the_code_gives(tmp_path):
    """docs/reproduce.md's "Results for seed 0" is results_markdown of the seed-0 plans-only reproduction.

    Regenerate it with SRAF_REGENERATE_DOCS=1 (this test then rewrites the block and passes).
    """
    from sraf.experiments.reproduce import results_markdown

    res = reproduce(tmp_path, seed=0, simulate=False)
    want = results_markdown(res)
    assert want in (tmp_path / "report.md").read_text()  # the same text as the report's
    text = DOCS.read_text(encoding="utf-8")
    head, rest = text.split(BEGIN, 1)
    marker, rest = rest.split("-->", 1)
    old, tail = rest.split(END, 1)
    new = f"{head}{BEGIN}{marker}-->\n\n{want}\n{END}{tail}"
    if os.environ.get("SRAF_REGENERATE_DOCS") and new != text:
        DOCS.write_text(new, encoding="utf-8")
        text = new
    assert new == text, ("docs/reproduce.md's 'Results for seed 0' differ from what the code gives; regenerate "
                         "them with: SRAF_REGENERATE_DOCS=1 pytest tests/test_reproduce.py -k docs_results")
