"""The paper's experiment (section IV-E): discrete vs continuous model on three random 20x20 maps.

Protocol (what :func:`reproduce` runs):

- **Environments.** ``environments`` (3) maps ``sraf.paper_environment(seed_e)``
  of ``size x size`` (20 x 20) random threats, ``seed_e = 1000 * seed + e`` for
  ``e = 1, 2, 3``.
- **Team.** The rigid column of 3 robots, team criterion ``tspr``, path
  criterion ``pts``, 8-connected moves.
- **Runs.** ``runs`` (10) per environment.  What varies between runs is the
  start and the goal: run ``n`` starts with the column's tail on the bottom
  edge in column ``c_start`` (robot 0 at row ``size - 3``) and ends with robot
  0 on the top edge in column ``c_goal``; the ``(c_start, c_goal)`` pairs are
  drawn without replacement from ``numpy.random.default_rng([seed, e])``.
  Fixed endpoints make every run cross the threats (with free edges, the
  planner would just pick the safest column of the map every time).
- **Models.** Each run is planned under the ``discrete`` and under the
  ``continuous`` model and both plans are judged by the same yardstick, the
  sampled-exposure metric of :mod:`sraf.evaluate.exposure` (lower is better), on the
  plan itself and, unless ``simulate=False``, on the trajectories IR-SIM's
  robots drive (:mod:`sraf.evaluate.replay`).
- **Test.** A paired two-sided t-test (``scipy.stats.ttest_rel``) per
  environment on the per-run metrics, discrete vs continuous; also the
  one-sided p-value for "continuous is lower".  When every paired difference
  is the same (e.g. both models find the same paths) the t statistic is
  undefined: the p-value is reported as ``null`` with the reason.

Outputs in ``out``: ``summary.json`` (the same seed gives the same bytes),
``runs.csv`` (one row per run and model), ``paths_env<e>.png`` (Figs. 5-6:
the map with the team's paths under each model, for the first run),
``fig7_metric.png`` (Fig. 7: mean metric per environment and model, red =
discrete, blue = continuous; ``fig7_sim.png`` for the IR-SIM trajectories) and
``report.md``.  Every file is written atomically.
"""

from __future__ import annotations

import csv
import io
import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..errors import SettingsError
from ..evaluate.exposure import DEFAULT_N_POINTS, DEFAULT_N_TIME, exact_exposure, sampled_exposure
from ..formats.files import atomic_write
from ..model.maps import paper_environment
from ..numbers import json_float
from ..search.planner import run_plan
from ..settings import PlanSettings

__all__ = ["RunRecord", "EnvironmentSummary", "Reproduction", "reproduce", "paired_test", "environment_seed"]

#: The two models the paper compares, in the order of its tables.
MODELS = ("discrete", "continuous")
FORMATION = "column"
ROBOTS = 3
#: The paper's team and criteria; each run sets its start, goal and model.
PROTOCOL = PlanSettings.build(FORMATION, robots=ROBOTS, team="tspr", path="pts", rotation_step=0, connectivity=8)


@dataclass(frozen=True)
class RunRecord:
    """One run under one model: the plan's endpoints, value and metrics."""

    environment: str
    map_seed: int
    run: int
    model: str
    start: tuple[int, int]
    goal: tuple[int, int]
    steps: int
    objective: float
    log_objective: float
    team_survival: float
    metric: float
    exact_metric: float
    sim_metric: float | None = None
    sim_arrived: bool | None = None


@dataclass(frozen=True)
class EnvironmentSummary:
    """Per-environment means and the paired t-test, discrete vs continuous."""

    name: str
    map_seed: int
    runs: int
    discrete_mean: float
    continuous_mean: float
    discrete_sd: float
    continuous_sd: float
    t_statistic: float | None
    p_value: float | None
    p_value_one_sided: float | None
    p_value_note: str | None
    continuous_lower: int
    sim_discrete_mean: float | None = None
    sim_continuous_mean: float | None = None
    sim_p_value: float | None = None
    sim_p_value_note: str | None = None

    def to_dict(self) -> dict:
        """JSON-ready dict (``null`` where a value is undefined)."""
        d = {
            "name": self.name, "map_seed": self.map_seed, "runs": self.runs,
            "discrete_mean": self.discrete_mean, "continuous_mean": self.continuous_mean,
            "discrete_sd": self.discrete_sd, "continuous_sd": self.continuous_sd,
            "t_statistic": self.t_statistic, "p_value": self.p_value,
            "p_value_one_sided": self.p_value_one_sided, "p_value_note": self.p_value_note,
            "continuous_lower": self.continuous_lower,
        }
        if self.sim_discrete_mean is not None:
            d.update(sim_discrete_mean=self.sim_discrete_mean, sim_continuous_mean=self.sim_continuous_mean,
                     sim_p_value=self.sim_p_value, sim_p_value_note=self.sim_p_value_note)
        return {k: json_float(v) for k, v in d.items()}


@dataclass(frozen=True)
class Reproduction:
    """Everything :func:`reproduce` computed and where it wrote it."""

    environments: tuple[EnvironmentSummary, ...]
    runs: tuple[RunRecord, ...]
    settings: dict = field(compare=False)
    files: tuple[str, ...] = ()

    def summary(self) -> dict:
        """The content of ``summary.json``."""
        return {"environments": [e.to_dict() for e in self.environments], "settings": dict(self.settings)}


def environment_seed(seed: int, e: int) -> int:
    """Seed of environment ``e`` (1-based) of the experiment with seed ``seed``."""
    return 1000 * int(seed) + int(e)


def paired_test(discrete, continuous) -> tuple[float | None, float | None, float | None, str | None]:
    """Paired t-test, discrete vs continuous: ``(t, p two-sided, p one-sided "continuous lower", note)``.

    The p-values are ``None`` with a note when the test is undefined: fewer than
    two runs, a non-finite metric, or every paired difference equal (zero
    variance: ``ttest_rel`` would return NaN or divide by zero).

    Examples
    --------
    >>> paired_test([1.0, 2.0], [1.0, 2.0])[1:]
    (None, None, 'all 2 paired differences are equal (0); the t statistic is undefined')
    """
    from scipy.stats import ttest_rel

    d = np.asarray(discrete, dtype=float)
    c = np.asarray(continuous, dtype=float)
    if d.size < 2:
        return None, None, None, f"{d.size} run(s): a paired t-test needs at least 2"
    if not (np.all(np.isfinite(d)) and np.all(np.isfinite(c))):
        return None, None, None, "a metric is infinite (a robot crossed a cell of survivability 0)"
    diff = d - c
    # exact equality, and near-equality that scipy would flag as catastrophic cancellation
    scale = max(float(np.max(np.abs(diff))), float(np.max(np.abs(d))), 1e-300)
    if float(np.ptp(diff)) <= 1e-12 * scale:
        return None, None, None, (f"all {d.size} paired differences are equal ({float(diff[0]):.6g}); "
                                  "the t statistic is undefined")
    two = ttest_rel(d, c)
    one = ttest_rel(c, d, alternative="less")
    return float(two.statistic), float(two.pvalue), float(one.pvalue), None


def _endpoints(seed: int, e: int, runs: int, size: int) -> list[tuple[tuple[int, int], tuple[int, int]]]:
    rng = np.random.default_rng([int(seed), int(e)])
    pairs = rng.choice(size * size, size=runs, replace=runs > size * size)
    return [((size - ROBOTS, int(p // size)), (0, int(p % size))) for p in pairs]


def reproduce(out, *, seed: int = 0, runs: int = 10, simulate: bool = True, environments: int = 3, size: int = 20,
              n_time: int = DEFAULT_N_TIME, n_points: int = DEFAULT_N_POINTS, kinematics: str = "omni",
              on_progress=None) -> Reproduction:
    """Run the paper's experiment and write its summary, table, figures and report into ``out``.

    Parameters
    ----------
    out : path
        Output directory (created if missing).
    seed : int
        Seeds the maps and the runs' endpoints; the same seed gives the same ``summary.json``.
    runs : int
        Runs per environment (the paper: 10).
    simulate : bool
        Also replay every plan in IR-SIM and evaluate the driven trajectories.
    environments, size : int
        Number and side of the random maps (the paper: 3 maps of 20 x 20).
    n_time, n_points : int
        Sampling of the exposure metric.
    kinematics : {"omni", "diff"}
        IR-SIM robots.
    on_progress : callable, optional
        Called with a one-line message after each run (``sraf reproduce`` prints it).

    Returns
    -------
    Reproduction
    """
    if int(runs) != runs or runs < 1:
        raise SettingsError(f"runs must be a positive integer, got {runs!r}")
    if int(environments) != environments or environments < 1:
        raise SettingsError(f"environments must be a positive integer, got {environments!r}")
    if int(size) != size or size < ROBOTS:
        raise SettingsError(f"size must be an integer of at least {ROBOTS}, got {size!r}")
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise SettingsError(f"{out}: exists and is not a directory")
    out.mkdir(parents=True, exist_ok=True)
    if simulate:
        from ..evaluate.replay import replay
    records: list[RunRecord] = []
    summaries: list[EnvironmentSummary] = []
    first_plans = []
    for e in range(1, environments + 1):
        mseed = environment_seed(seed, e)
        tmap = paper_environment(mseed, size=size)
        name = f"Environment {e}"
        env_records = {m: [] for m in MODELS}
        for n, (start, goal) in enumerate(_endpoints(seed, e, runs, size), start=1):
            run_plans = {}
            for model in MODELS:
                res = run_plan(tmap, PROTOCOL.replace(start=start, goal=goal, model=model))
                run_plans[model] = res
                metric = sampled_exposure(res, tmap, n_time=n_time, n_points=n_points).metric
                exact = exact_exposure(res, tmap).metric
                sim_metric = sim_arrived = None
                if simulate:
                    rep = replay(res, tmap, kinematics=kinematics, n_time=n_time, n_points=n_points)
                    sim_metric, sim_arrived = rep.exposure.metric, rep.arrived
                rec = RunRecord(name, mseed, n, model, start, goal, res.steps, res.objective, res.log_objective,
                                res.team_survival, metric, exact, sim_metric, sim_arrived)
                records.append(rec)
                env_records[model].append(rec)
            if n == 1:
                first_plans.append((e, tmap, run_plans))
            if on_progress is not None:
                on_progress(f"{name}: run {n}/{runs} done")
        dm = [r.metric for r in env_records["discrete"]]
        cm = [r.metric for r in env_records["continuous"]]
        t, p, p1, note = paired_test(dm, cm)
        sim = {}
        if simulate:
            sd = [r.sim_metric for r in env_records["discrete"]]
            sc = [r.sim_metric for r in env_records["continuous"]]
            _, sp, _, snote = paired_test(sd, sc)
            sim = dict(sim_discrete_mean=float(np.mean(sd)), sim_continuous_mean=float(np.mean(sc)),
                       sim_p_value=sp, sim_p_value_note=snote)
        summaries.append(EnvironmentSummary(
            name=name, map_seed=mseed, runs=int(runs), discrete_mean=float(np.mean(dm)),
            continuous_mean=float(np.mean(cm)), discrete_sd=_sd(dm), continuous_sd=_sd(cm), t_statistic=t,
            p_value=p, p_value_one_sided=p1, p_value_note=note,
            continuous_lower=int(sum(c < d for d, c in zip(dm, cm))), **sim,
        ))
    settings = {
        "seed": int(seed), "runs": int(runs), "environments": int(environments), "size": int(size),
        "formation": PROTOCOL.formation.name, "robots": PROTOCOL.formation.robots, "team": PROTOCOL.team,
        "path": PROTOCOL.path, "rotation_step": PROTOCOL.formation.rotation_step,
        "connectivity": PROTOCOL.connectivity, "n_time": int(n_time), "n_points": int(n_points), "simulate": bool(simulate),
        "kinematics": kinematics if simulate else None,
        "metric": "sampled exposure: sum of -ln s over readings / readings (lower is better)",
        "test": "paired t-test (scipy.stats.ttest_rel), two-sided; one-sided: continuous lower",
    }
    result = Reproduction(tuple(summaries), tuple(records), settings)
    files = _write_outputs(out, result, first_plans)
    return Reproduction(result.environments, result.runs, settings, tuple(files))


def _sd(x) -> float:
    return float(np.std(x, ddof=1)) if len(x) > 1 else 0.0


# ---------------------------------------------------------------------------
# outputs
# ---------------------------------------------------------------------------


CSV_FIELDS = ("environment", "map_seed", "run", "model", "start_row", "start_col", "goal_row", "goal_col", "steps",
              "objective", "log_objective", "team_survival", "metric", "exact_metric", "sim_metric", "sim_arrived")


def _write_outputs(out: Path, result: Reproduction, first_plans) -> list[str]:
    files = []
    text = json.dumps(result.summary(), indent=2, allow_nan=False) + "\n"
    atomic_write(out / "summary.json", lambda p: p.write_text(text, encoding="utf-8"))
    files.append("summary.json")

    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(CSV_FIELDS)
    for r in result.runs:
        w.writerow([r.environment, r.map_seed, r.run, r.model, r.start[0], r.start[1], r.goal[0], r.goal[1], r.steps,
                    repr(r.objective), repr(r.log_objective), repr(r.team_survival), repr(r.metric),
                    repr(r.exact_metric), "" if r.sim_metric is None else repr(r.sim_metric),
                    "" if r.sim_arrived is None else str(r.sim_arrived).lower()])
    csv_text = buf.getvalue()
    atomic_write(out / "runs.csv", lambda p: p.write_text(csv_text, encoding="utf-8"))
    files.append("runs.csv")

    # matplotlib loads only when the figures are written, not whenever the CLI starts
    from ..plot.experiments import save_model_bars, save_paths_figure

    for e, tmap, plans in first_plans:
        name = f"paths_env{e}.png"
        recs = {r.model: r for r in result.runs if r.run == 1 and r.environment == f"Environment {e}"}
        save_paths_figure(out / name, tmap, [plans[m] for m in MODELS],
                          [f"Environment {e}, run 1: {m}\nmetric {recs[m].metric:.4g}, "
                           f"team survival {recs[m].team_survival:.3g}" for m in MODELS])
        files.append(name)
    envs = result.environments
    charts = [("fig7_metric.png", "plans", "")]
    if result.settings["simulate"]:
        charts.append(("fig7_sim.png", "IR-SIM trajectories", "sim_"))
    for name, what, prefix in charts:
        save_model_bars(out / name, [env.name for env in envs],
                        {m: [getattr(env, f"{prefix}{m}_mean") for env in envs] for m in MODELS},
                        [getattr(env, f"{prefix}p_value") for env in envs],
                        ylabel="sampled exposure (mean -ln s per sample)",
                        title=f"Mean exposure per environment and model\n({what}; paired t-test p-values; "
                              "lower is better)")
        files.append(name)
    report = _report(result, files)
    atomic_write(out / "report.md", lambda p: p.write_text(report, encoding="utf-8"))
    files.append("report.md")
    return files


def _fmt(v, digits=4) -> str:
    if v is None:
        return "n/a"
    return f"{v:.{digits}g}"


def _report(result: Reproduction, files) -> str:
    s = result.settings
    lines = [
        "# Discrete vs continuous model: the paper's experiment (section IV-E)",
        "",
        f"Seed {s['seed']}; {s['environments']} random {s['size']}x{s['size']} environments; column formation of "
        f"{s['robots']} robots, tspr + pts, rigid, 8-connected; {s['runs']} runs per environment (start and goal "
        "columns drawn from the seed); each run planned under both models and judged by the sampled-exposure "
        f"metric ({s['n_time']} time samples per step, {s['n_points']} points per robot; lower is better).",
        "",
        "| environment | runs | discrete mean | continuous mean | continuous lower | t | p (two-sided) | p (one-sided) |"
        + (" IR-SIM discrete | IR-SIM continuous | IR-SIM p |" if s["simulate"] else ""),
        "|---|---|---|---|---|---|---|---|" + ("---|---|---|" if s["simulate"] else ""),
    ]
    notes = []
    for e in result.environments:
        row = (f"| {e.name} | {e.runs} | {_fmt(e.discrete_mean)} | {_fmt(e.continuous_mean)} | "
               f"{e.continuous_lower}/{e.runs} | {_fmt(e.t_statistic, 3)} | {_fmt(e.p_value, 3)} | "
               f"{_fmt(e.p_value_one_sided, 3)} |")
        if s["simulate"]:
            row += f" {_fmt(e.sim_discrete_mean)} | {_fmt(e.sim_continuous_mean)} | {_fmt(e.sim_p_value, 3)} |"
        lines.append(row)
        if e.p_value_note:
            notes.append(f"- {e.name}: p-value not reported: {e.p_value_note}.")
        if e.sim_p_value_note:
            notes.append(f"- {e.name} (IR-SIM): p-value not reported: {e.sim_p_value_note}.")
    lines += [""] + notes + ([""] if notes else [])
    lines += ["## Fig. 7: mean metric per environment and model", "", "![Fig. 7](fig7_metric.png)", ""]
    if s["simulate"]:
        lines += ["Measured on the trajectories the IR-SIM robots drove:", "", "![Fig. 7, IR-SIM](fig7_sim.png)", ""]
    lines += ["## Figs. 5-6: the team's paths under each model (run 1)", ""]
    for f in files:
        if f.startswith("paths_env"):
            lines += [f"![{f}]({f})", ""]
    lines += ["Per-run values: [runs.csv](runs.csv); summary: [summary.json](summary.json).", ""]
    return "\n".join(lines)
