"""The paper's experiment (section IV-E): discrete vs continuous model on three random 20x20 maps.

Protocol (what :func:`reproduce` runs):

- **Environments.** ``environments`` (3) maps of ``size x size`` (20 x 20) from
  the threat ``generator`` (:data:`GENERATORS`), seeded ``seed_e = 1000 * seed + e``
  for ``e = 1, 2, 3``.  ``smooth`` (the default) is ``sraf.paper_environment``:
  8-14 smooth threats of range 2-6 cells, 17-35 % of the cells harm-free;
  ``sparse`` and ``dense`` are uniform random maps: each cell independently
  harmful with probability 0.2 or 0.8, its harm uniform on [0, 0.5).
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
  ``continuous`` model and both plans are judged by the same yardsticks
  (:data:`MEASURES`): the paper's sampled-exposure metric of
  :mod:`sraf.evaluate.exposure` (mean ``-ln s`` per sample, lower is better,
  which rewards longer paths), the total exposure (the same readings not divided
  by their number) and ``-ln`` of the team's survival under each model's reading
  for both plans: the continuous one (the exact swept squares) and the discrete
  one (each robot's survivability counted once per cell it enters, its start
  cell included).  Each model's plans are optimal under their own reading by
  construction; the two readings side by side show what each plan gives up
  under the other's.  Unless ``simulate=False`` the
  metric and the total exposure are also measured on the trajectories IR-SIM's
  robots drive (:mod:`sraf.evaluate.replay`).
- **Test.** A paired test per environment and measure on the per-run values,
  discrete vs continuous: ``ttest`` (``scipy.stats.ttest_rel``, the paper's) or
  ``wilcoxon`` (``scipy.stats.wilcoxon``, signed ranks); two-sided, and
  one-sided for "continuous is lower".  When the test is undefined (e.g. both
  models find the same paths) the p-value is ``null`` with the reason.
- **The paper's claim.** Section IV-E: continuous below discrete in the paper's
  metric with t-test p < 0.1 in environments 1 and 2 and p < 0.5 in environment 3
  (:data:`PAPER_CLAIM`, :data:`CLAIM_THRESHOLDS`).  Each environment's verdict
  (:class:`ClaimVerdict`): the claim holds when the continuous model's mean of the
  metric is lower and the two-sided p-value of the paired test is below the
  environment's threshold; environments past the third have no claim.
- **Robustness.** The plans-only experiment is repeated for every generator and
  for the seeds ``seed .. seed + extra_seeds``; report.md tabulates, for both
  tests, which model has the lower mean and the p-values.

Outputs in ``out``: ``summary.json`` (the same seed gives the same bytes),
``runs.csv`` (one row per run and model), ``paths_env<e>.png`` (Figs. 5-6:
the map with the team's paths under each model, for the first run),
``fig7_metric.png`` (Fig. 7: mean per environment and model of each measure,
red = discrete, blue = continuous; ``fig7_sim.png`` for the IR-SIM
trajectories) and ``report.md``.  Every argument is checked before anything is
computed or created; every file is written atomically.
"""

from __future__ import annotations

import csv
import io
import json
import math
import os
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..errors import SettingsError
from ..evaluate.exposure import (
    DEFAULT_N_POINTS,
    DEFAULT_N_TIME,
    MAX_READINGS,
    check_sampling,
    exact_exposure,
    plan_cells,
    sampled_exposure,
)
from ..files import atomic_write
from ..model.maps import ThreatMap, paper_environment
from ..model.survival import step_log_survival
from ..numbers import json_float
from ..search.planner import run_plan
from ..settings import PlanSettings

__all__ = ["RunRecord", "ModelComparison", "ClaimVerdict", "EnvironmentSummary", "Reproduction", "reproduce",
           "paired_test", "claim_verdict", "environment_seed", "uniform_environment", "results_markdown", "GENERATORS",
           "TESTS", "MEASURES", "PAPER_CLAIM", "CLAIM_THRESHOLDS"]

#: The two models the paper compares, in the order of its tables.
MODELS = ("discrete", "continuous")
FORMATION = "column"
ROBOTS = 3
#: The paper's team and criteria; each run sets its start, goal and model.
PROTOCOL = PlanSettings.build(FORMATION, robots=ROBOTS, team="tspr", path="pts", rotation_step=0, connectivity=8)
#: Largest map side: a reproduction plans 2 x runs x environments maps (the paper: 20).
MAX_SIZE = 500
#: Most plans one reproduction may make (main experiment and robustness table together).
MAX_PLANS = 200_000


def uniform_environment(seed: int, *, size: int = 20, density: float) -> ThreatMap:
    """A uniform random map: each cell harmful with probability ``density``, its harm uniform on [0, 0.5).

    Examples
    --------
    >>> m = uniform_environment(3, size=20, density=0.2)
    >>> m.shape, bool((m.harm == uniform_environment(3, size=20, density=0.2).harm).all())
    ((20, 20), True)
    """
    rng = np.random.default_rng(seed)
    harmful = rng.random((size, size)) < density
    harm = np.where(harmful, rng.uniform(0.0, 0.5, (size, size)), 0.0)
    return ThreatMap(harm, name=f"uniform-{density:g}-{seed}")


#: The threat generators ``reproduce`` offers: name -> (function of (seed, size), one-line description).
GENERATORS: dict[str, tuple[Callable[[int, int], ThreatMap], str]] = {
    "smooth": (lambda seed, size: paper_environment(seed, size=size),
               "8-14 smooth random threats (sraf.paper_environment), 17-35 % of cells harm-free"),
    "sparse": (lambda seed, size: uniform_environment(seed, size=size, density=0.2),
               "uniform random: each cell harmful with probability 0.2, harm uniform on [0, 0.5)"),
    "dense": (lambda seed, size: uniform_environment(seed, size=size, density=0.8),
              "uniform random: each cell harmful with probability 0.8, harm uniform on [0, 0.5)"),
}
#: The paired tests: name -> description.
TESTS = {
    "ttest": "paired t-test (scipy.stats.ttest_rel)",
    "wilcoxon": "Wilcoxon signed-rank test (scipy.stats.wilcoxon)",
}
#: What every plan is judged by, the same for both models: key -> (label, description).
MEASURES = {
    "metric": ("paper metric", "the paper's sampled exposure: sum of -ln s over readings / readings "
                               "(lower is better; rewards longer paths)"),
    "total_exposure": ("total exposure", "the same readings summed over time, not divided by their number: "
                                         "sum_i int -ln s dt at constant speed (lower is better)"),
    "neg_log_survival": ("-ln team survival (continuous model)",
                         "-ln of the team's survival under the continuous model (exact swept squares), "
                         "the same model for both plans (lower is better)"),
    "neg_log_survival_discrete": ("-ln team survival (discrete model)",
                                  "-ln of the team's survival counted per cell entered, the discrete model's reading: "
                                  "each robot's survivability once per cell it enters (its start cell included), "
                                  "the same model for both plans (lower is better)"),
}
#: The paper's claim (section IV-E, quoted), tested on the paper's metric.
PAPER_CLAIM = ("In all three environments, continuous modeling is significantly more effective compared to discrete "
               "modeling (using t-test, p - value < 0.1 in Environment 1 and 2, and p - value < 0.5 in Environment 3).")
#: The claim's p-value threshold for environments 1, 2, 3 (the paper has no claim past the third).
CLAIM_THRESHOLDS = (0.1, 0.1, 0.5)
#: How a verdict is reached (summary.json's settings and report.md say it).
CLAIM_RULE = ("the claim holds in an environment when the continuous model's mean of the paper's metric is lower and "
              "the two-sided p-value of the paired test is below the environment's threshold")
#: What the IR-SIM trajectories are judged by.
SIM_MEASURES = {"sim_metric": "metric", "sim_total_exposure": "total_exposure"}


@dataclass(frozen=True)
class RunRecord:
    """One run under one model: the plan's endpoints, value and measures."""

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
    total_exposure: float = math.nan
    neg_log_survival: float = math.nan
    neg_log_survival_discrete: float = math.nan
    sim_metric: float | None = None
    sim_total_exposure: float | None = None
    sim_arrived: bool | None = None


@dataclass(frozen=True)
class ModelComparison:
    """One measure in one environment: each model's mean and the paired test, discrete vs continuous."""

    discrete_mean: float
    continuous_mean: float
    discrete_sd: float
    continuous_sd: float
    statistic: float | None
    p_value: float | None
    p_value_one_sided: float | None
    p_value_note: str | None
    continuous_lower: int

    @classmethod
    def of(cls, discrete, continuous, test: str) -> ModelComparison:
        """Compare the per-run values of the two models with the paired ``test``."""
        stat, p, p1, note = paired_test(discrete, continuous, test=test)
        return cls(float(np.mean(discrete)), float(np.mean(continuous)), _sd(discrete), _sd(continuous), stat, p,
                   p1, note, int(sum(c < d for d, c in zip(discrete, continuous))))

    def to_dict(self) -> dict:
        """JSON-ready dict (``null`` where a value is undefined)."""
        return {
            "discrete_mean": json_float(self.discrete_mean), "continuous_mean": json_float(self.continuous_mean),
            "discrete_sd": json_float(self.discrete_sd), "continuous_sd": json_float(self.continuous_sd),
            "statistic": json_float(self.statistic), "p_value": json_float(self.p_value),
            "p_value_one_sided": json_float(self.p_value_one_sided), "p_value_note": self.p_value_note,
            "continuous_lower": self.continuous_lower,
        }


@dataclass(frozen=True)
class ClaimVerdict:
    """The paper's claim in one environment: its threshold, the measured p-value and whether the claim holds.

    ``holds`` is true when the continuous model's mean of the paper's metric is lower and
    ``p_value`` (two-sided, the paired test of the run) is below ``threshold``; ``reason``
    says why not when it does not.
    """

    threshold: float
    p_value: float | None
    continuous_lower: bool
    holds: bool
    reason: str | None

    @property
    def verdict(self) -> str:
        """``"holds"`` or ``"does not hold"``."""
        return "holds" if self.holds else "does not hold"

    def to_dict(self) -> dict:
        """JSON-ready dict."""
        return {"measure": "metric", "threshold": self.threshold, "p_value": json_float(self.p_value),
                "continuous_lower": self.continuous_lower, "verdict": self.verdict, "reason": self.reason}


def claim_verdict(comparison: ModelComparison, e: int) -> ClaimVerdict | None:
    """The paper's claim in environment ``e`` (1-based) judged on ``comparison`` (the paper's metric there).

    ``None`` past the third environment: the paper makes no claim there.

    Examples
    --------
    >>> c = ModelComparison.of([1.0, 2.0, 3.5], [0.9, 1.5, 2.0], "ttest")
    >>> v = claim_verdict(c, 3)
    >>> v.threshold, round(v.p_value, 3), v.verdict
    (0.5, 0.235, 'holds')
    >>> claim_verdict(c, 1).verdict, claim_verdict(c, 4)
    ('does not hold', None)
    """
    if not 1 <= e <= len(CLAIM_THRESHOLDS):
        return None
    threshold = CLAIM_THRESHOLDS[e - 1]
    p = comparison.p_value
    lower = bool(comparison.continuous_mean < comparison.discrete_mean)
    if p is None:
        reason = f"the paired test is undefined: {comparison.p_value_note}"
    elif not lower:
        reason = "the continuous model's mean is not lower"
    elif not p < threshold:
        reason = f"p = {p:.3g} is not below {threshold:g}"
    else:
        reason = None
    return ClaimVerdict(threshold, p, lower, reason is None, reason)


@dataclass(frozen=True)
class EnvironmentSummary:
    """Per-environment comparison of the models under every measure (``measures[key]``, keys of :data:`MEASURES`,
    and of :data:`SIM_MEASURES` with the simulation).  The paper's metric is also reachable directly
    (``discrete_mean``, ``p_value``, ...; ``sim_*`` for the IR-SIM trajectories)."""

    name: str
    map_seed: int
    runs: int
    measures: dict = field(default_factory=dict)
    #: the paper's claim here (:func:`claim_verdict`), ``None`` past the third environment
    claim: ClaimVerdict | None = None

    def _get(self, key, attr):
        m = self.measures.get(key)
        return None if m is None else getattr(m, attr)

    discrete_mean = property(lambda self: self._get("metric", "discrete_mean"))
    continuous_mean = property(lambda self: self._get("metric", "continuous_mean"))
    discrete_sd = property(lambda self: self._get("metric", "discrete_sd"))
    continuous_sd = property(lambda self: self._get("metric", "continuous_sd"))
    statistic = property(lambda self: self._get("metric", "statistic"))
    p_value = property(lambda self: self._get("metric", "p_value"))
    p_value_one_sided = property(lambda self: self._get("metric", "p_value_one_sided"))
    p_value_note = property(lambda self: self._get("metric", "p_value_note"))
    continuous_lower = property(lambda self: self._get("metric", "continuous_lower"))
    sim_discrete_mean = property(lambda self: self._get("sim_metric", "discrete_mean"))
    sim_continuous_mean = property(lambda self: self._get("sim_metric", "continuous_mean"))
    sim_p_value = property(lambda self: self._get("sim_metric", "p_value"))
    sim_p_value_note = property(lambda self: self._get("sim_metric", "p_value_note"))

    def to_dict(self) -> dict:
        """JSON-ready dict: the paper's metric at the top level (as before), every other measure by its key."""
        d = {"name": self.name, "map_seed": self.map_seed, "runs": self.runs, **self.measures["metric"].to_dict()}
        d["claim"] = None if self.claim is None else self.claim.to_dict()
        for key in MEASURES:
            if key != "metric":
                d[key] = self.measures[key].to_dict()
        if "sim_metric" in self.measures:
            sim = self.measures["sim_metric"].to_dict()
            d.update(sim_discrete_mean=sim["discrete_mean"], sim_continuous_mean=sim["continuous_mean"],
                     sim_p_value=sim["p_value"], sim_p_value_note=sim["p_value_note"],
                     sim_total_exposure=self.measures["sim_total_exposure"].to_dict())
        return d


@dataclass(frozen=True)
class Reproduction:
    """Everything :func:`reproduce` computed and where it wrote it.

    ``robustness`` holds one dict per (generator, seed, environment, measure) of the plans-only
    repetitions: the two models' means and the p-value of each test.
    """

    environments: tuple[EnvironmentSummary, ...]
    runs: tuple[RunRecord, ...]
    settings: dict = field(compare=False)
    files: tuple[str, ...] = ()
    robustness: tuple[dict, ...] = ()

    def summary(self) -> dict:
        """The content of ``summary.json``."""
        return {"environments": [e.to_dict() for e in self.environments], "settings": dict(self.settings),
                "robustness": [dict(r) for r in self.robustness]}


def environment_seed(seed: int, e: int) -> int:
    """Seed of environment ``e`` (1-based) of the experiment with seed ``seed``."""
    return 1000 * int(seed) + int(e)


def paired_test(discrete, continuous, *, test: str = "ttest") -> tuple[float | None, float | None, float | None,
                                                                       str | None]:
    """Paired test, discrete vs continuous: ``(statistic, p two-sided, p one-sided "continuous lower", note)``.

    ``test`` is ``"ttest"`` (``scipy.stats.ttest_rel``) or ``"wilcoxon"``
    (``scipy.stats.wilcoxon``: zero differences dropped; the exact distribution,
    or the normal approximation when differences are zero or tied).  The p-values are
    ``None`` with a note when the test is undefined: fewer than two runs, a
    non-finite value, every paired difference zero, or (t-test) every paired
    difference equal (zero variance: ``ttest_rel`` would return NaN or divide by zero).

    Examples
    --------
    >>> paired_test([1.0, 2.0], [1.0, 2.0])[1:]
    (None, None, 'all 2 paired differences are equal (0); the t statistic is undefined')
    >>> paired_test([1.0, 2.0, 3.0], [0.5, 1.4, 2.0], test="wilcoxon")
    (0.0, 0.25, 0.125, None)
    """
    if test not in TESTS:
        raise SettingsError(f"test {test!r} is unknown; choose one of {', '.join(TESTS)}")
    d = np.asarray(discrete, dtype=float)
    c = np.asarray(continuous, dtype=float)
    if d.size < 2:
        return None, None, None, f"{d.size} run(s): a paired test needs at least 2"
    if not (np.all(np.isfinite(d)) and np.all(np.isfinite(c))):
        return None, None, None, "a value is infinite (a robot crossed a cell of survivability 0)"
    diff = d - c
    # exact equality, and near-equality that scipy would flag as catastrophic cancellation
    scale = max(float(np.max(np.abs(diff))), float(np.max(np.abs(d))), 1e-300)
    tiny = 1e-12 * scale
    if test == "wilcoxon":
        if float(np.max(np.abs(diff))) <= tiny:
            return None, None, None, f"all {d.size} paired differences are 0; the signed-rank test is undefined"
        from scipy.stats import wilcoxon

        diff = np.where(np.abs(diff) <= tiny, 0.0, diff)  # rounding noise is no difference
        mags = np.abs(diff[diff != 0.0])
        # the exact null distribution when it applies; with zeros or tied ranks the normal approximation
        # (scipy would otherwise run a permutation test, 0.3 s each)
        method = "exact" if mags.size == diff.size and np.unique(mags).size == mags.size else "approx"
        two = wilcoxon(diff, method=method)
        one = wilcoxon(diff, alternative="greater", method=method)
        return float(two.statistic), float(two.pvalue), float(one.pvalue), None
    if float(np.ptp(diff)) <= tiny:
        return None, None, None, (f"all {d.size} paired differences are equal ({float(diff[0]):.6g}); "
                                  "the t statistic is undefined")
    from scipy.stats import ttest_rel

    two = ttest_rel(d, c)
    one = ttest_rel(c, d, alternative="less")
    return float(two.statistic), float(two.pvalue), float(one.pvalue), None


def _endpoints(seed: int, e: int, runs: int, size: int) -> list[tuple[tuple[int, int], tuple[int, int]]]:
    rng = np.random.default_rng([int(seed), int(e)])
    pairs = rng.choice(size * size, size=runs, replace=runs > size * size)
    return [((size - ROBOTS, int(p // size)), (0, int(p % size))) for p in pairs]


def _check_count(name: str, value, low: int, high: int | None = None, why: str = "") -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < low:
        kind = {0: "a non-negative integer", 1: "a positive integer"}.get(low, f"an integer of at least {low}")
        raise SettingsError(f"{name} must be {kind}, got {value!r}")
    if high is not None and value > high:
        raise SettingsError(f"{name} {value} is too large: at most {high}{why}")
    return int(value)


def _check_out(out) -> Path:
    """The output directory, checked (not created): not a file, and creatable or writable."""
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise SettingsError(f"{out}: exists and is not a directory")
    parent = out
    while not parent.exists():
        parent = parent.parent
    if not parent.is_dir():
        raise SettingsError(f"{out}: cannot be created, {parent} is not a directory")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise SettingsError(f"{out}: cannot write in {parent} (permission denied)")
    return out


def _experiment(generator: str, seed: int, runs: int, environments: int, size: int, n_time: int, n_points: int,
                simulate: bool, kinematics: str, on_progress=None):
    """The runs of one experiment: ``(records, [(e, map, {model: plan}) of each environment's run 1])``."""
    if simulate:
        from ..evaluate.replay import replay
    make_map = GENERATORS[generator][0]
    records: list[RunRecord] = []
    first_plans = []
    for e in range(1, environments + 1):
        mseed = environment_seed(seed, e)
        tmap = make_map(mseed, size)
        name = f"Environment {e}"
        for n, (start, goal) in enumerate(_endpoints(seed, e, runs, size), start=1):
            run_plans = {}
            for model in MODELS:
                res = run_plan(tmap, PROTOCOL.replace(start=start, goal=goal, model=model))
                run_plans[model] = res
                sampled = sampled_exposure(res, tmap, n_time=n_time, n_points=n_points)
                exact = exact_exposure(res, tmap)
                # the discrete model's reading, the same code for both plans: each cell entered counted once
                per_cell = step_log_survival(tmap, plan_cells(res, tmap), "discrete")
                sim = {}
                if simulate:
                    rep = replay(res, tmap, kinematics=kinematics, n_time=n_time, n_points=n_points)
                    sim = dict(sim_metric=rep.exposure.metric, sim_total_exposure=rep.exposure.time_integral,
                               sim_arrived=rep.arrived)
                records.append(RunRecord(
                    name, mseed, n, model, start, goal, res.steps, res.objective, res.log_objective,
                    res.team_survival, sampled.metric, exact.metric, total_exposure=sampled.time_integral,
                    # the exact swept-square path integral is -ln team survival under the continuous model
                    neg_log_survival=exact.path_integral, neg_log_survival_discrete=0.0 - float(per_cell.sum()),
                    **sim))
            if n == 1:
                first_plans.append((e, tmap, run_plans))
            if on_progress is not None:
                on_progress(f"{name}: run {n}/{runs} done")
    return records, first_plans


def _values(records, env: str, model: str, key: str) -> list[float]:
    return [getattr(r, key) for r in records if r.environment == env and r.model == model]


def _summaries(records, environments: int, runs: int, test: str, simulate: bool) -> list[EnvironmentSummary]:
    keys = list(MEASURES) + (list(SIM_MEASURES) if simulate else [])
    out = []
    for e in range(1, environments + 1):
        name = f"Environment {e}"
        measures = {k: ModelComparison.of(_values(records, name, "discrete", k), _values(records, name, "continuous", k),
                                          test) for k in keys}
        mseed = next(r.map_seed for r in records if r.environment == name)
        out.append(EnvironmentSummary(name=name, map_seed=mseed, runs=runs, measures=measures,
                                      claim=claim_verdict(measures["metric"], e)))
    return out


#: The measures of the robustness table (the survival under each model is left out: there each model's plans are
#: optimal by construction, see report.md).
ROBUSTNESS_MEASURES = ("metric", "total_exposure")


def _robustness_rows(generator: str, seed: int, records, environments: int) -> list[dict]:
    rows = []
    for e in range(1, environments + 1):
        name = f"Environment {e}"
        for key in ROBUSTNESS_MEASURES:
            d, c = _values(records, name, "discrete", key), _values(records, name, "continuous", key)
            row = {"generator": generator, "seed": seed, "environment": name, "measure": key,
                   "discrete_mean": json_float(float(np.mean(d))), "continuous_mean": json_float(float(np.mean(c)))}
            for test in TESTS:
                row[f"p_{test}"] = json_float(paired_test(d, c, test=test)[1])
            rows.append(row)
    return rows


def reproduce(out, *, seed: int = 0, runs: int = 10, simulate: bool = True, environments: int = 3, size: int = 20,
              n_time: int = DEFAULT_N_TIME, n_points: int = DEFAULT_N_POINTS, kinematics: str = "omni",
              generator: str = "smooth", test: str = "ttest", robustness_seeds: int = 5,
              on_progress=None) -> Reproduction:
    """Run the paper's experiment and write its summary, table, figures and report into ``out``.

    Every argument, and ``out``, is checked before anything is computed or
    created: a bad one is a :class:`sraf.SettingsError` and leaves no directory.

    Parameters
    ----------
    out : path
        Output directory (created if missing, after the experiment has run).
    seed : int
        Non-negative; seeds the maps and the runs' endpoints; the same seed gives the same ``summary.json``.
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
    generator : {"smooth", "sparse", "dense"}
        The threat maps (:data:`GENERATORS`).
    test : {"ttest", "wilcoxon"}
        The paired test of the main table and the figures (the robustness table shows both).
    robustness_seeds : int
        The robustness table repeats the plans-only experiment for every generator and
        the seeds ``seed .. seed + robustness_seeds - 1`` (0: no table).
    on_progress : callable, optional
        Called with a one-line message after each run of the main experiment and after
        each repetition of the robustness table (``sraf reproduce`` prints them).

    Returns
    -------
    Reproduction
    """
    from ..evaluate.replay import KINEMATICS

    seed = _check_count("seed", seed, 0)
    runs = _check_count("runs", runs, 1, 100_000)
    environments = _check_count("environments", environments, 1, 1000)
    size = _check_count("size", size, ROBOTS, MAX_SIZE, " (a reproduction plans many maps of size x size cells; "
                                                         "the paper's are 20x20)")
    robustness_seeds = _check_count("robustness_seeds", robustness_seeds, 0, 1000)
    n_time, n_points = check_sampling(n_time, n_points)
    if n_time * n_points * (size - ROBOTS + 1) > MAX_READINGS:
        # every run crosses the map, so each robot's trajectory lasts at least size - 2 time units
        raise SettingsError(f"n_time {n_time} x n_points {n_points} over paths of at least {size - ROBOTS + 1} steps "
                            f"is more than {MAX_READINGS:.0e} readings per robot (about 2.4 GB); "
                            "lower --n-time or --n-points")
    if generator not in GENERATORS:
        raise SettingsError(f"generator {generator!r} is unknown; choose one of {', '.join(GENERATORS)}")
    if test not in TESTS:
        raise SettingsError(f"test {test!r} is unknown; choose one of {', '.join(TESTS)}")
    if simulate and kinematics not in KINEMATICS:
        raise SettingsError(f"kinematics {kinematics!r} is unknown; choose one of {', '.join(KINEMATICS)}")
    repeats = max(0, len(GENERATORS) * robustness_seeds - 1)  # the main experiment is one cell of the table
    plans = 2 * runs * environments * (1 + repeats)
    if plans > MAX_PLANS:
        raise SettingsError(f"{runs} runs x {environments} environments x 2 models x {1 + repeats} experiments is "
                            f"{plans} plans, more than {MAX_PLANS}; lower --runs, --environments or --robustness-seeds")
    out = _check_out(out)

    records, first_plans = _experiment(generator, seed, runs, environments, size, n_time, n_points, simulate,
                                       kinematics, on_progress)
    summaries = _summaries(records, environments, runs, test, simulate)
    robustness = []
    cells = [(g, s) for g in GENERATORS for s in range(seed, seed + robustness_seeds)]
    for n, (g, s) in enumerate(cells, start=1):
        if (g, s) == (generator, seed):
            recs = records  # plans do not depend on the simulation: reuse the main experiment's
        else:
            recs, _ = _experiment(g, s, runs, environments, size, n_time, n_points, False, kinematics)
            if on_progress is not None:
                on_progress(f"robustness: generator {g}, seed {s} done ({n}/{len(cells)})")
        robustness += _robustness_rows(g, s, recs, environments)
    settings = {
        "seed": seed, "runs": runs, "environments": environments, "size": size,
        "formation": PROTOCOL.formation.name, "robots": PROTOCOL.formation.robots, "team": PROTOCOL.team,
        "path": PROTOCOL.path, "rotation_step": PROTOCOL.formation.rotation_step,
        "connectivity": PROTOCOL.connectivity, "n_time": n_time, "n_points": n_points, "simulate": bool(simulate),
        "kinematics": kinematics if simulate else None,
        "metric": "sampled exposure: sum of -ln s over readings / readings (lower is better)",
        "test": f"{TESTS[test]}, two-sided; one-sided: continuous lower",
        "generator": generator,
        "generator_description": GENERATORS[generator][1],
        "paired_test": test,
        "motion": "constant speed, one cell per time unit; a step lasts its longest move (sraf.evaluate.exposure)",
        "measures": {k: v[1] for k, v in MEASURES.items()},
        "shared_survival_model": "continuous",
        "claim": PAPER_CLAIM,
        "claim_thresholds": list(CLAIM_THRESHOLDS),
        "claim_rule": CLAIM_RULE,
        "robustness_seeds": list(range(seed, seed + robustness_seeds)),
    }
    result = Reproduction(tuple(summaries), tuple(records), settings, robustness=tuple(robustness))
    out.mkdir(parents=True, exist_ok=True)
    files = _write_outputs(out, result, first_plans)
    return Reproduction(result.environments, result.runs, settings, tuple(files), result.robustness)


def _sd(x) -> float:
    return float(np.std(x, ddof=1)) if len(x) > 1 else 0.0


# ---------------------------------------------------------------------------
# outputs
# ---------------------------------------------------------------------------


CSV_FIELDS = ("environment", "map_seed", "run", "model", "start_row", "start_col", "goal_row", "goal_col", "steps",
              "objective", "log_objective", "team_survival", "metric", "exact_metric", "total_exposure",
              "neg_log_survival", "neg_log_survival_discrete", "sim_metric", "sim_total_exposure", "sim_arrived")


def _csv_value(v) -> str:
    if v is None:
        return ""
    if isinstance(v, bool):
        return str(v).lower()
    return repr(v) if isinstance(v, float) else str(v)


def _write_outputs(out: Path, result: Reproduction, first_plans) -> list[str]:
    files = []
    text = json.dumps(result.summary(), indent=2, allow_nan=False) + "\n"
    atomic_write(out / "summary.json", lambda p: p.write_text(text, encoding="utf-8"))
    files.append("summary.json")

    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(CSV_FIELDS)
    for r in result.runs:
        row = dict(start_row=r.start[0], start_col=r.start[1], goal_row=r.goal[0], goal_col=r.goal[1])
        w.writerow([_csv_value(row[f] if f in row else getattr(r, f)) for f in CSV_FIELDS])
    csv_text = buf.getvalue()
    atomic_write(out / "runs.csv", lambda p: p.write_text(csv_text, encoding="utf-8"))
    files.append("runs.csv")

    # matplotlib loads only when the figures are written, not whenever the CLI starts
    from ..plot.experiments import save_model_bars, save_paths_figure

    for e, tmap, plans in first_plans:
        name = f"paths_env{e}.png"
        recs = {r.model: r for r in result.runs if r.run == 1 and r.environment == f"Environment {e}"}
        # both titles give survival under the one shared (continuous) model, never each plan's own
        save_paths_figure(out / name, tmap, [plans[m] for m in MODELS],
                          [f"Environment {e}, run 1: {m} model\nmetric {recs[m].metric:.4g}, total exposure "
                           f"{recs[m].total_exposure:.4g},\nteam survival (continuous model) "
                           f"{math.exp(-recs[m].neg_log_survival):.3g}" for m in MODELS])
        files.append(name)
    envs = result.environments
    s = result.settings
    charts = [("fig7_metric.png", "plans", list(MEASURES))]
    if s["simulate"]:
        charts.append(("fig7_sim.png", "IR-SIM trajectories", list(SIM_MEASURES)))
    for name, what, keys in charts:
        panels = []
        for key in keys:
            label = MEASURES[SIM_MEASURES.get(key, key)][0]
            panels.append(({m: [getattr(env.measures[key], f"{m}_mean") for env in envs] for m in MODELS},
                           [env.measures[key].p_value for env in envs], label,
                           {m: [getattr(env.measures[key], f"{m}_sd") for env in envs] for m in MODELS}))
        save_model_bars(out / name, [env.name for env in envs], panels,
                        title=f"Mean per environment and model ({what}, {s['generator']} maps, seed {s['seed']})\n"
                              f"paired {_TEST_SHORT[s['paired_test']]} p-values; lower is better")
        files.append(name)
    report = _report(result, files)
    atomic_write(out / "report.md", lambda p: p.write_text(report, encoding="utf-8"))
    files.append("report.md")
    return files


_TEST_SHORT = {"ttest": "t-test", "wilcoxon": "Wilcoxon"}


def _fmt(v, digits=4) -> str:
    if v is None:
        return "n/a"
    return f"{v:.{digits}g}"


def _winner(d: float, c: float) -> str:
    return "C" if c < d else ("D" if d < c else "=")


def results_markdown(result: Reproduction) -> str:
    """The result tables of ``report.md`` as Markdown: per environment and measure, then the robustness table.

    docs/reproduce.md's "Results for seed 0" is this text for ``reproduce(..., seed=0, simulate=False)``
    (``tests/test_reproduce.py`` fails when the two differ).
    """
    s = result.settings
    test = _TEST_SHORT[s["paired_test"]]
    sim = s["simulate"]
    lines = [
        f"Generator `{s['generator']}`, seed {s['seed']}, {s['runs']} runs per environment, paired {test}"
        + (", with IR-SIM." if sim else ", plans only."),
        "",
        *_claim_markdown(result),
        "**The paper's metric** (mean `-ln s` per sample; lower is better):",
        "",
        "| environment | discrete mean | continuous mean | continuous lower | statistic | p (two-sided) | p (one-sided) |"
        + (" IR-SIM discrete | IR-SIM continuous | IR-SIM p |" if sim else ""),
        "|---|---|---|---|---|---|---|" + ("---|---|---|" if sim else ""),
    ]
    notes = []
    for e in result.environments:
        m = e.measures["metric"]
        row = (f"| {e.name} | {_fmt(m.discrete_mean)} | {_fmt(m.continuous_mean)} | {m.continuous_lower}/{e.runs} | "
               f"{_fmt(m.statistic, 3)} | {_fmt(m.p_value, 3)} | {_fmt(m.p_value_one_sided, 3)} |")
        if sim:
            sm = e.measures["sim_metric"]
            row += f" {_fmt(sm.discrete_mean)} | {_fmt(sm.continuous_mean)} | {_fmt(sm.p_value, 3)} |"
        lines.append(row)
        for key, c in e.measures.items():
            if c.p_value_note:
                label = MEASURES[key][0] if key in MEASURES else f"IR-SIM {MEASURES[SIM_MEASURES[key]][0]}"
                notes.append(f"- {e.name}, {label}: p-value not reported: {c.p_value_note}.")
    lines += [
        "",
        "**Total exposure** (lower is better): the metric's readings summed over time instead of averaged, so a "
        "longer path is not rewarded:",
        "",
        "| environment | discrete mean | continuous mean | p |"
        + (" IR-SIM discrete | IR-SIM continuous | IR-SIM p |" if sim else ""),
        "|---|---|---|---|" + ("---|---|---|" if sim else ""),
    ]
    for e in result.environments:
        t = e.measures["total_exposure"]
        row = f"| {e.name} | {_fmt(t.discrete_mean)} | {_fmt(t.continuous_mean)} | {_fmt(t.p_value, 3)} |"
        if sim:
            st = e.measures["sim_total_exposure"]
            row += f" {_fmt(st.discrete_mean)} | {_fmt(st.continuous_mean)} | {_fmt(st.p_value, 3)} |"
        lines.append(row)
    lines += [
        "",
        "**Team survival under each model's reading, for both plans** (`-ln`, lower is better): the continuous "
        "reading (each robot's square swept along its moves) and the discrete one (survival counted once per cell "
        "each robot enters, its start cell included). Each model's plans are optimal under their own reading by "
        "construction, so each reading shows what the other model's plans give up under it; the two together "
        "favour neither model:",
        "",
        "| environment | continuous reading: discrete plans | continuous plans | p "
        "| per cell entered: discrete plans | continuous plans | p |",
        "|---|---|---|---|---|---|---|",
    ]
    for e in result.environments:
        n, q = e.measures["neg_log_survival"], e.measures["neg_log_survival_discrete"]
        lines.append(f"| {e.name} | {_fmt(n.discrete_mean)} | {_fmt(n.continuous_mean)} | {_fmt(n.p_value, 3)} | "
                     f"{_fmt(q.discrete_mean)} | {_fmt(q.continuous_mean)} | {_fmt(q.p_value, 3)} |")
    lines += [""] + notes + ([""] if notes else [])
    lines += _verdict(result)
    if result.robustness:
        lines += [""] + _robustness_markdown(result)
    return "\n".join(lines) + "\n"


def _verdict(result: Reproduction) -> list[str]:
    envs = result.environments
    k = len(envs)
    out = []
    for key in MEASURES:
        cs = [e.measures[key] for e in envs]
        lower = sum(c.continuous_mean < c.discrete_mean for c in cs)
        sig = sum(c.p_value is not None and c.p_value < 0.05 for c in cs)
        out.append(f"- {MEASURES[key][0]}: the continuous model's mean is lower in {lower} of {k} environment(s); "
                   f"p < 0.05 in {sig} of {k}.")
    out.append("- Under the continuous survival model each continuous plan is optimal by construction (it is the "
               "safest path for its endpoints under that model), and under the per-cell count each discrete plan is: "
               "each of those columns measures how much the other model's plans lose, not which planner is better. "
               "The total exposure converges to the continuous reading (for this rigid, translating column nobody "
               "waits), so it too favours the continuous plans; the paper's metric is the one measure that neither "
               "model optimises (it rewards longer paths instead).")
    return out


def _claim_markdown(result: Reproduction) -> list[str]:
    """The paper's claim, its thresholds and the verdict in each environment."""
    s = result.settings
    test = _TEST_SHORT[s["paired_test"]]
    judged = [e for e in result.environments if e.claim is not None]
    lines = [
        f"**The paper's claim** (section IV-E): \"{PAPER_CLAIM}\" Verdict per environment: {CLAIM_RULE} "
        f"(here the paired {test}" + (", the paper's test" if s["paired_test"] == "ttest" else
                                       "; the paper used the t-test") + ").",
        "",
        "| environment | claim | continuous mean lower | p (two-sided) | verdict |",
        "|---|---|---|---|---|",
    ]
    for e in result.environments:
        v = e.claim
        if v is None:
            lines.append(f"| {e.name} | none (the paper has 3 environments) | | | |")
            continue
        why = "" if v.reason is None else f" ({v.reason})"
        lines.append(f"| {e.name} | continuous lower, p < {v.threshold:g} | {'yes' if v.continuous_lower else 'no'} | "
                     f"{_fmt(v.p_value, 3)} | **{v.verdict}**{why} |")
    held = sum(e.claim.holds for e in judged)
    lines += ["", f"The claim holds in {held} of {len(judged)} environment(s)"
              + (" (all: reproduced)." if judged and held == len(judged) else "."), ""]
    return lines


def _claim_holds(row: dict, p_key: str, threshold: float) -> bool:
    """The claim's rule (:data:`CLAIM_RULE`) on one robustness row."""
    p = row[p_key]
    return p is not None and p < threshold and row["continuous_mean"] < row["discrete_mean"]


def _robustness_markdown(result: Reproduction) -> list[str]:
    rows = result.robustness
    seeds = list(dict.fromkeys(r["seed"] for r in rows))
    gens = list(dict.fromkeys(r["generator"] for r in rows))
    envs = list(dict.fromkeys(r["environment"] for r in rows))
    by = {(r["generator"], r["seed"], r["environment"], r["measure"]): r for r in rows}
    s = result.settings
    lines = [
        "**How the conclusion depends on the choices the paper leaves open** (plans only, the same runs, "
        f"environments and sampling; seeds {seeds[0]}-{seeds[-1]}). Each cell lists the environments in order: "
        "the model with the lower mean (C = continuous, D = discrete, = tied) and the two-sided p-value of the "
        "test.",
        "",
    ]
    for key in ROBUSTNESS_MEASURES:
        lines += [f"*{MEASURES[key][0]}*:", "",
                  "| generator | test | " + " | ".join(f"seed {sd}" for sd in seeds) + " |",
                  "|---|---|" + "---|" * len(seeds)]
        for g in gens:
            for test in TESTS:
                cells = []
                for sd in seeds:
                    parts = []
                    for e in envs:
                        r = by[(g, sd, e, key)]
                        dm, cm = r["discrete_mean"], r["continuous_mean"]
                        parts.append(f"{_winner(dm, cm)} {_fmt(r[f'p_{test}'], 2)}")
                    cells.append(", ".join(parts))
                lines.append(f"| {g} | {_TEST_SHORT[test]} | " + " | ".join(cells) + " |")
        lines.append("")
    for key in ROBUSTNESS_MEASURES:
        mine = [r for r in rows if r["measure"] == key]
        wins = sum(r["continuous_mean"] < r["discrete_mean"] for r in mine)
        sig = {t: sum(r[f"p_{t}"] is not None and r[f"p_{t}"] < 0.05 and r["continuous_mean"] < r["discrete_mean"]
                      for r in mine) for t in TESTS}
        against = {t: sum(r[f"p_{t}"] is not None and r[f"p_{t}"] < 0.05 and r["continuous_mean"] > r["discrete_mean"]
                          for r in mine) for t in TESTS}
        per_gen = ", ".join(f"{g} {sum(r['continuous_mean'] < r['discrete_mean'] for r in mine if r['generator'] == g)}"
                            f"/{sum(r['generator'] == g for r in mine)}" for g in gens)
        lines.append(f"- {MEASURES[key][0]}: continuous lower in {wins} of {len(mine)} (generator, seed, environment) "
                     f"cases ({per_gen}); significantly lower (p < 0.05) in "
                     + ", ".join(f"{sig[t]} ({_TEST_SHORT[t]})" for t in TESTS)
                     + "; significantly higher in " + ", ".join(f"{against[t]} ({_TEST_SHORT[t]})" for t in TESTS)
                     + ".")
    claimed = envs[:len(CLAIM_THRESHOLDS)]
    if "metric" in ROBUSTNESS_MEASURES and claimed:
        held = {t: sum(all(_claim_holds(by[(g, sd, e, "metric")], f"p_{t}", CLAIM_THRESHOLDS[n])
                           for n, e in enumerate(claimed)) for g in gens for sd in seeds) for t in TESTS}
        lines.append(f"- The paper's claim (continuous lower on its metric, two-sided p below "
                     f"{', '.join(f'{x:g}' for x in CLAIM_THRESHOLDS[:len(claimed)])} in environment(s) "
                     f"{', '.join(str(n) for n in range(1, len(claimed) + 1))}) holds in every one of them in "
                     + ", ".join(f"{held[t]} ({_TEST_SHORT[t]})" for t in TESTS)
                     + f" of the {len(gens) * len(seeds)} (generator, seed) experiments.")
    lines.append(f"- This run's choice: generator `{s['generator']}`, {_TEST_SHORT[s['paired_test']]}, seed {s['seed']}.")
    return lines


_CHOICES = [
    ("threat generator", lambda s: f"`{s['generator']}`: {s['generator_description']}",
     "`--generator " + "\\|".join(GENERATORS) + "`"),
    ("start and goal", lambda s: "drawn per run from the seed: the column's tail on the bottom edge, robot 0 on the "
                                 "top edge, distinct (start column, goal column) pairs", "fixed by the protocol"),
    ("paired test", lambda s: s["test"], "`--test " + "\\|".join(TESTS) + "`"),
    ("motion of the metric", lambda s: s["motion"], "fixed (docs/model.md section 2)"),
    ("sampling", lambda s: f"{s['n_time']} time samples per time unit, {s['n_points']} points per robot",
     "`--n-time`, `--n-points`"),
    ("seeds", lambda s: f"{s['seed']} (robustness table: {len(s['robustness_seeds'])} seeds)",
     "`--seed`, `--robustness-seeds`"),
]


def _report(result: Reproduction, files) -> str:
    s = result.settings
    lines = [
        "# Discrete vs continuous model: the paper's experiment (section IV-E)",
        "",
        f"Seed {s['seed']}; {s['environments']} random {s['size']}x{s['size']} environments; column formation of "
        f"{s['robots']} robots, tspr + pts, rigid, 8-connected; {s['runs']} runs per environment; each run planned "
        "under both models and judged by the same yardsticks: the paper's sampled-exposure metric, the total "
        "exposure, and the team's survival under each model's reading"
        + (", on the plans and on what IR-SIM's robots drove." if s["simulate"] else ", on the plans."),
        "",
        "## The choices the paper leaves open",
        "",
        "| choice | this run | options |",
        "|---|---|---|",
    ]
    lines += [f"| {name} | {value(s)} | {options} |" for name, value, options in _CHOICES]
    lines += ["", "## Results", "", results_markdown(result)]
    lines += ["## Fig. 7: mean per environment and model", "", "![Fig. 7](fig7_metric.png)", ""]
    if s["simulate"]:
        lines += ["Measured on the trajectories the IR-SIM robots drove:", "", "![Fig. 7, IR-SIM](fig7_sim.png)", ""]
    lines += ["## Figs. 5-6: the team's paths under each model (run 1)", ""]
    for f in files:
        if f.startswith("paths_env"):
            lines += [f"![{f}]({f})", ""]
    lines += ["Per-run values: [runs.csv](runs.csv); summary: [summary.json](summary.json).", ""]
    return "\n".join(lines)
