"""Monte Carlo survival: draw harm events along a plan and count who comes through.

The events are the planner's own steps: each row of the move model's
``step_log_survival`` (:mod:`sraf.model.moves`) is one independent event per
robot, harming it with probability ``1 - S``:

- ``discrete``: every pose the plan visits — the start pose included
  (``counts_start``) — harms each robot with the ``harm`` of the cell it stands
  on.  A robot that keeps its cell through a move (a rotation's pivot) meets
  that cell again at the next pose.
- ``continuous``: every move harms each robot with ``1 - S_i``, ``ln S_i =
  sum(coef * ln s)`` over the move's swept-square stencil; a robot that does not
  move has ``S_i = 1``.  A plan with no move has no event.

With threat sources (:mod:`sraf.model.harm`) every step is one event per robot
and per part of the harm: the background, and each threat (line of sight,
shields and vulnerability counted), drawn independently, as the model says
they harm.

Under ``existence="per_threat"`` (docs/model.md section 6.3) each threat source exists or not
once per trial, drawn with its ``p_exist``; only an existing threat's events (with ``p_harm *
profile * ...``, its ``p_exist`` taken out) can harm.  The background stays per cell.

A robot survives a trial when no event harms it; the team survives when every
robot does; with ``team="k_of_n"`` the trial counts when at least ``k`` robots do
(``SurvivalEstimate.k_of_n``).  Proportions come with Wilson score intervals (default 95 %).
Trials are drawn in chunks with ``numpy.random.default_rng(seed)``, so the same
seed and ``trials`` give the same result whatever the chunk size.
"""

from __future__ import annotations

import dataclasses
import itertools
import math
from dataclasses import dataclass
from statistics import NormalDist

import numpy as np

from ..errors import SettingsError
from ..model.criteria import team_criterion
from ..model.harm import Harm, harm_of_plan
from ..model.maps import ThreatMap
from ..model.moves import move_model
from ..model.survival import stack_step_log_survival, step_log_survival
from ..model.timeline import MapStack
from ..settings import PlanSettings, settings_of
from .exposure import plan_cells

__all__ = ["Proportion", "SurvivalEstimate", "montecarlo_survival", "event_probabilities", "wilson_interval"]

#: random numbers drawn per chunk (bounds memory; results do not depend on it)
_CHUNK_DRAWS = 4_000_000


@dataclass(frozen=True)
class Proportion:
    """A simulated probability with its confidence interval."""

    estimate: float
    low: float
    high: float
    successes: int
    trials: int

    def contains(self, p: float) -> bool:
        """Whether ``p`` lies inside ``[low, high]``."""
        return self.low <= p <= self.high


@dataclass(frozen=True)
class SurvivalEstimate:
    """Simulated team and per-robot survival of a plan.

    Attributes
    ----------
    team : Proportion
        Fraction of trials in which every robot came through.
    robots : tuple of Proportion
        Each robot's own fraction.
    expected_survivors : float
        Mean number of robots that came through per trial.
    model : str
        ``discrete`` or ``continuous`` event model.
    trials, seed : int
    confidence : float
        Level of the Wilson intervals.
    predicted_team, predicted_robots : float, tuple of float
        The exact probabilities the events imply (what the planner reports for
        the same model), for comparison.
    """

    team: Proportion
    robots: tuple[Proportion, ...]
    expected_survivors: float
    model: str
    trials: int
    seed: int
    confidence: float
    predicted_team: float
    predicted_robots: tuple[float, ...]
    #: with team k_of_n: the fraction of trials in which at least ``k`` robots came through, and its prediction
    k: int | None = None
    k_of_n: Proportion | None = None
    predicted_k_of_n: float | None = None
    existence: str = "per_cell"

    def to_dict(self) -> dict:
        """JSON-ready dict."""
        def prop(p: Proportion) -> dict:
            return {"estimate": p.estimate, "low": p.low, "high": p.high, "successes": p.successes, "trials": p.trials}

        return {
            "model": self.model, "trials": self.trials, "seed": self.seed, "confidence": self.confidence,
            "team": prop(self.team), "robots": [prop(p) for p in self.robots],
            "expected_survivors": self.expected_survivors,
            "predicted_team": self.predicted_team, "predicted_robots": list(self.predicted_robots),
        } | ({} if self.k is None else {"k": self.k, "k_of_n": prop(self.k_of_n),
                                         "predicted_k_of_n": self.predicted_k_of_n}) | (
            {} if self.existence == "per_cell" else {"existence": self.existence}) | {
        }


# the standard normal from the standard library: scipy.stats costs 0.4 s of import for one quantile
_NORMAL = NormalDist()


def wilson_interval(successes: int, trials: int, confidence: float = 0.95) -> tuple[float, float]:
    """Wilson score interval for a binomial proportion.

    Examples
    --------
    >>> lo, hi = wilson_interval(50, 100)
    >>> round(lo, 4), round(hi, 4)
    (0.4038, 0.5962)
    >>> wilson_interval(0, 10)[0], wilson_interval(10, 10)[1]
    (0.0, 1.0)
    """
    if trials <= 0:
        raise SettingsError(f"trials must be positive, got {trials}")
    if not 0.0 < confidence < 1.0:
        raise SettingsError(f"confidence must be in (0, 1), got {confidence}")
    z = _NORMAL.inv_cdf(0.5 + confidence / 2.0)
    n, p = float(trials), successes / trials
    denom = 1.0 + z * z / n
    centre = (p + z * z / (2.0 * n)) / denom
    half = z * math.sqrt(p * (1.0 - p) / n + z * z / (4.0 * n * n)) / denom
    # clamp the rounding noise at the ends (0 or all successes)
    lo = 0.0 if successes == 0 else max(0.0, centre - half)
    hi = 1.0 if successes == trials else min(1.0, centre + half)
    return lo, hi


def event_probabilities(result_or_cells, tmap, model: str = PlanSettings.model, **harm) -> np.ndarray:
    """Harm probability of every event, shape ``(events, robots)`` (see the module docs).

    Examples
    --------
    >>> event_probabilities([[(1, 0)], [(0, 0)]], [[0.5], [0.0]], "discrete").tolist()
    [[0.0], [0.5]]
    >>> [round(float(p), 6) for p in event_probabilities([[(1, 0)], [(0, 0)]], [[0.75], [0.0]], "continuous")[:, 0]]
    [0.5]
    """
    return _harm(_step_log_survival(result_or_cells, tmap, model, **harm))


def _step_log_survival(result_or_cells, tmap, model: str, *, shielding=None, vulnerability=None) -> np.ndarray:
    """Each event's ``ln S`` per robot, read from ``tmap`` (which may not be the map the plan was made on).

    One block of rows per part of the harm (the background, then each threat source); over a
    map stack, one row per step under the map of that step (docs/model.md section 5.2), waits included.
    """
    if isinstance(tmap, MapStack):
        settings = settings_of(result_or_cells)
        after = settings.after
        shielding = settings.shielding if shielding is None else shielding
        vulnerability = settings.vulnerability if vulnerability is None else vulnerability
        return stack_step_log_survival(tmap, after, plan_cells(result_or_cells, tmap.first), model,
                                       shielding=shielding or 0.0, vulnerability=vulnerability,
                                       target_height=settings.target_height)
    mm = move_model(model)
    hm = harm_of_plan(result_or_cells, tmap, shielding=shielding, vulnerability=vulnerability)
    cells = plan_cells(result_or_cells, hm.tmap)
    return np.concatenate([step_log_survival(part, cells, mm.name) for part in hm.components()])


def _threat_blocks(result_or_cells, tmap, model: str, *, shielding=None, vulnerability=None):
    """Per threat: ``[(ln S rows, p_exist or None)]``, the background first (always there), then each threat
    source given that it exists (its ``p_exist`` taken out), with the probability that it does."""
    if isinstance(tmap, MapStack):
        raise SettingsError("Monte Carlo with existence per_threat runs on a 2-D map (map stacks are not supported)")
    hm = harm_of_plan(result_or_cells, tmap, shielding=shielding, vulnerability=vulnerability)
    cells = plan_cells(result_or_cells, hm.tmap)
    parts = hm.components()
    out = [(step_log_survival(parts[0], cells, model), None)]
    m = hm.tmap
    zero = np.zeros(m.shape)
    for t in hm.threats:
        part = Harm(ThreatMap(zero, m.obstacles, m.resolution, m.origin, m.name,
                              threats=(dataclasses.replace(t, p_exist=1.0),)), hm.shielding, hm.vulnerability)
        out.append((step_log_survival(part, cells, model), float(t.p_exist)))
    return out


def _predicted(blocks, k: int | None):
    """``(ln team, ln robots, ln k of n)`` the blocks imply (threats with a ``p_exist`` summed over existing or not)."""
    from ..search._paretokernel import log_at_least

    sure = sum(b.sum(axis=0) for b, p in blocks if p is None)
    maybe = [(b.sum(axis=0), p) for b, p in blocks if p is not None]
    n = len(sure)

    with np.errstate(divide="ignore"):
        robots = sure + sum((np.logaddexp(np.log1p(-p), np.log(p) + s) for s, p in maybe), np.zeros(n))
        team = float(sure.sum() + sum(np.logaddexp(math.log1p(-p) if p < 1 else -math.inf,
                                                   (math.log(p) if p > 0 else -math.inf) + s.sum()) for s, p in maybe))
        if k is None:
            return team, robots, None
        tot = -math.inf
        for exists in itertools.product((0, 1), repeat=len(maybe)):
            w, ls = 0.0, sure.astype(np.float64).copy()
            for e, (s, p) in zip(exists, maybe):
                w += (math.log(p) if p > 0 else -math.inf) if e else (math.log1p(-p) if p < 1 else -math.inf)
                if e:
                    ls = ls + s
            if w > -math.inf:
                tot = float(np.logaddexp(tot, w + log_at_least(np.ascontiguousarray(ls), k, np.empty(n + 1))))
    return team, robots, tot


def _harm(log_s: np.ndarray) -> np.ndarray:
    # 1 - S, accurate for small harms; S = 0 gives 1; 0.0 - x avoids -0.0 where S = 1
    return 0.0 - np.expm1(log_s)


def montecarlo_survival(result_or_cells, tmap, *, model: str | None = None, trials: int = 100_000, seed: int = 0,
                        confidence: float = 0.95, shielding: float | None = None,
                        vulnerability=None, existence: str | None = None, k: int | None = None) -> SurvivalEstimate:
    """Team and per-robot survival of a plan from simulated harm events, with Wilson intervals.

    Parameters
    ----------
    result_or_cells : PlanResult or cells ``(T + 1, k, 2)``
    tmap : ThreatMap or array_like
        The harm the events are drawn from.
    model : {"discrete", "continuous"}, optional
        Event model; default the plan's own ``settings["model"]`` (``discrete``
        for bare cells).
    trials : int
        Independent repetitions of the traverse.
    seed : int
        Seed of ``numpy.random.default_rng``.
    confidence : float
        Level of the intervals.
    shielding, vulnerability : optional
        As :func:`sraf.plan`; default the plan's own (``0`` and every robot 1 for bare cells).
        A plan's threat sources are used when ``tmap`` has none.
    existence, k : optional
        ``"per_cell"`` or ``"per_threat"``, and ``k`` of ``k_of_n``; default the plan's own.

    Returns
    -------
    SurvivalEstimate

    Examples
    --------
    >>> est = montecarlo_survival([[(1, 0)], [(0, 0)]], [[0.5], [0.0]], trials=2000, seed=1)
    >>> est.team.contains(0.5), est.predicted_team
    (True, 0.5)
    """
    if model is None:
        model = settings_of(result_or_cells).model
    if int(trials) != trials or trials < 1:
        raise SettingsError(f"trials must be a positive integer, got {trials!r}")
    trials = int(trials)
    plan_settings = settings_of(result_or_cells)
    existence = plan_settings.existence if existence is None else existence
    if k is None and team_criterion(plan_settings.team).takes_k:
        k = plan_settings.k
    if existence == "per_threat":
        blocks = _threat_blocks(result_or_cells, tmap, model, shielding=shielding, vulnerability=vulnerability)
    else:
        blocks = [(_step_log_survival(result_or_cells, tmap, model, shielding=shielding, vulnerability=vulnerability),
                   None)]
    probs = [(_harm(b), p) for b, p in blocks]
    n_events = sum(len(b) for b, _ in blocks)
    k_robots = blocks[0][0].shape[1]
    rng = np.random.default_rng(seed)
    alive_count = np.zeros(k_robots, dtype=np.int64)
    team_count = 0
    k_count = 0
    survivors_sum = 0
    per_chunk = max(1, _CHUNK_DRAWS // max(1, n_events * k_robots))
    done = 0
    while done < trials:
        n = min(per_chunk, trials - done)
        alive = np.ones((n, k_robots), dtype=bool)
        for pr, p_exist in probs:
            u = rng.random((n, len(pr), k_robots))
            hit = (u < pr[None]).any(axis=1)  # (n, k): some event harmed the robot
            if p_exist is not None:  # the threat exists in this trial or not, for every robot at once
                hit &= (rng.random(n) < p_exist)[:, None]
            alive &= ~hit
        alive_count += alive.sum(axis=0)
        team_count += int(alive.all(axis=1).sum())
        if k is not None:
            k_count += int((alive.sum(axis=1) >= k).sum())
        survivors_sum += int(alive.sum())
        done += n
    # summed as the planner sums them, so the predictions are the planner's own numbers
    if existence == "per_threat":
        log_team, log_surv, log_k = _predicted(blocks, k)
    else:
        log_s = blocks[0][0]
        log_team, log_surv = float(log_s.sum()), log_s.sum(axis=0)
        log_k = None if k is None else _predicted(blocks, k)[2]
    pred_robots = tuple(float(math.exp(x)) for x in log_surv)

    def prop(s: int) -> Proportion:
        lo, hi = wilson_interval(s, trials, confidence)
        return Proportion(s / trials, lo, hi, int(s), trials)

    return SurvivalEstimate(
        team=prop(team_count),
        robots=tuple(prop(int(s)) for s in alive_count),
        expected_survivors=survivors_sum / trials,
        model=model,
        trials=trials,
        seed=int(seed),
        confidence=float(confidence),
        predicted_team=float(math.exp(log_team)),
        predicted_robots=pred_robots,
        k=k,
        k_of_n=None if k is None else prop(k_count),
        predicted_k_of_n=None if log_k is None else float(math.exp(log_k)),
        existence=existence,
    )
