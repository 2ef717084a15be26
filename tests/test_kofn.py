"""k_of_n and per_threat (docs/model.md section 6.3) against the independent reference (tests/reference_kofn.py)."""

from __future__ import annotations

import math

import numpy as np
import pytest

import reference_kofn as RK
import sraf
from sraf.errors import SettingsError
from sraf.model.maps import Threat
from sraf.search.pareto import run_pareto
from sraf.search.pipeline import Pipeline
from sraf.search.planner import plan_harm

SHAPES = {2: ["column", "line"], 3: ["column", "line", "wedge"]}


def _offsets(name, n):
    from reference import builtin_offsets

    return [list(o) for o in builtin_offsets(name, n)]


def _case(seed):
    """A random tiny case: map, formation, model, threats, harm model, k and existence."""
    rng = np.random.default_rng(seed)
    n = int(rng.choice([2, 2, 3]))
    h, w = int(rng.integers(3, 5)), int(rng.integers(3, 5))
    name = str(rng.choice(SHAPES[n]))
    model = str(rng.choice(["discrete", "continuous"]))
    rotation = int(rng.choice([0, 0, 90]))
    conn = int(rng.choice([4, 8, 8, 16]))
    bg = np.round(rng.choice([0.0, 0.1, 0.3, 0.6], size=(h, w), p=[0.4, 0.3, 0.2, 0.1]), 3)
    obstacles = rng.random((h, w)) < 0.1
    n_threats = int(rng.choice([0, 1, 2, 2, 3]))
    threats = [Threat((float(rng.integers(-1, h + 1)), float(rng.integers(-1, w + 1))), float(rng.uniform(1.0, 3.0)),
                      str(rng.choice(["step", "linear", "gaussian"])), p_exist=float(rng.choice([0.3, 0.5, 0.8, 1.0])),
                      p_harm=float(rng.choice([0.3, 0.6, 0.9])), line_of_sight=bool(rng.random() < 0.4))
               for _ in range(n_threats)]
    existence = "per_threat" if threats and rng.random() < 0.5 else "per_cell"
    team = "tspr" if existence == "per_threat" and rng.random() < 0.3 else "k_of_n"
    k = int(rng.integers(1, n + 1)) if team == "k_of_n" else None
    sigma = float(rng.choice([0.0, 0.5])) if model == "discrete" else 0.0
    v = [float(x) for x in rng.choice([0.5, 1.0, 2.0], size=n)] if rng.random() < 0.3 else None
    return dict(n=n, bg=bg, obstacles=obstacles, name=name, model=model, rotation=rotation, conn=conn,
                threats=threats, existence=existence, team=team, k=k, sigma=sigma, v=v)


def _plan(c, **more):
    args = dict(formation=_offsets(c["name"], c["n"]), start="bottom", goal="top", team=c["team"], k=c["k"],
                existence=c["existence"], model=c["model"], rotation_step=c["rotation"], connectivity=c["conn"],
                obstacles=c["obstacles"], threats=c["threats"] or None, shielding=c["sigma"], vulnerability=c["v"])
    args.update(more)
    return sraf.plan(c["bg"], **args)


def _problem(c):
    return RK.problem(c["bg"], c["obstacles"], c["threats"], _offsets(c["name"], c["n"]), start="bottom", goal="top",
                      k=c["k"] or c["n"], existence=c["existence"], model=c["model"], rotation_step=c["rotation"],
                      connectivity=c["conn"], sigma=c["sigma"], v=c["v"])


def _close(got, want, what):
    if want == -math.inf:
        assert got == -math.inf, what
    else:
        assert abs(got - want) <= 1e-9 * max(1.0, abs(want)), f"{what}: got {got!r}, want {want!r}"


def _cases(count, start=0):
    out, seed = [], start
    while len(out) < count:
        c = _case(seed)
        seed += 1
        try:
            pb = _problem(c)
        except ValueError:  # the formation does not fit its own rules
            continue
        ref = RK.optimum(pb, limit=20_000)
        if ref is None or ref[0] is None:
            continue
        out.append((seed - 1, c, pb, ref))
    return out


CASES = _cases(220)


@pytest.mark.parametrize("seed,c,pb,ref", CASES, ids=[f"seed{x[0]}" for x in CASES])
def test_optimum_equals_reference(seed, c, pb, ref):
    res = _plan(c)
    what = f"seed {seed}: {c['team']} k={c['k']} {c['existence']} {c['model']} rot {c['rotation']} conn {c['conn']}"
    _close(res.log_objective, ref[0], what)
    # the returned path, re-scored from its poses by the reference, has that value
    _close(RK.score(pb, res.poses), ref[0], what + " (its path re-scored)")


def test_cases_cover_the_model():
    assert len(CASES) >= 200
    kinds = {(c["team"], c["existence"], c["model"]) for _, c, _, _ in CASES}
    assert {("k_of_n", "per_cell", "discrete"), ("k_of_n", "per_cell", "continuous"),
            ("k_of_n", "per_threat", "discrete"), ("k_of_n", "per_threat", "continuous"),
            ("tspr", "per_threat", "discrete")} <= kinds
    assert any(c["sigma"] > 0 for _, c, _, _ in CASES) and any(c["v"] for _, c, _, _ in CASES)
    assert any(c["k"] == 1 for _, c, _, _ in CASES) and any(c["rotation"] for _, c, _, _ in CASES)
    assert any(c["conn"] == 16 for _, c, _, _ in CASES)
    assert any(t.line_of_sight for _, c, _, _ in CASES for t in c["threats"])


@pytest.mark.parametrize("seed,c,pb,ref", CASES[:60], ids=[f"seed{x[0]}" for x in CASES[:60]])
def test_k_equal_n_is_tspr(seed, c, pb, ref):
    """k = n: tspr's optimum, by the public plan (which runs tspr's search) and by the label engine itself."""
    c = dict(c, team="k_of_n", k=c["n"])
    tspr = _plan(c, team="tspr", k=None)
    assert _plan(c).log_objective == tspr.log_objective
    tmap, settings = plan_harm(c["bg"], _offsets(c["name"], c["n"]), obstacles=c["obstacles"],
                               threats=c["threats"] or None, start="bottom", goal="top", team="k_of_n", k=c["n"],
                               existence=c["existence"], model=c["model"], rotation_step=c["rotation"],
                               connectivity=c["conn"], shielding=c["sigma"], vulnerability=c["v"])
    engine = run_pareto(Pipeline(tmap, settings), tmap, settings, delegate=False)
    _close(engine.log_objective, tspr.log_objective, f"seed {seed}: the label engine with k = n")


@pytest.mark.parametrize("seed,c,pb,ref", CASES[:80], ids=[f"seed{x[0]}" for x in CASES[:80]])
def test_raising_k_never_raises_the_optimum(seed, c, pb, ref):
    vals = [_plan(dict(c, team="k_of_n", k=k)).log_objective for k in range(1, c["n"] + 1)]
    for lo, hi in zip(vals[1:], vals[:-1]):
        assert lo <= hi + 1e-12, f"seed {seed}: optimum by k {vals}"


@pytest.mark.parametrize("seed,c,pb,ref", [x for x in CASES if x[1]["threats"] and x[1]["model"] == "discrete"][:60])
def test_per_threat_at_least_per_cell_for_tspr(seed, c, pb, ref):
    """For the same path, tspr per threat >= tspr per cell (discrete model: whole exposures).

    Per cell, threat ``t`` harms every exposure ``x`` independently with ``p h_x``: ``prod_x (1 - p + p a_x)``
    (``a_x = 1 - h_x``); per threat: ``1 - p + p prod_x a_x``.  By induction over exposures,
    ``(1 - p + p A)(1 - p + p a) <= 1 - p + p A a`` (the difference is ``p (1 - p)(1 - A)(1 - a) >= 0``):
    one gamble on the threat's existence is never worse than a fresh gamble at every exposure.  Vulnerability
    keeps it (``min(1, v p h) >= p min(1, v h)``).  Not in the continuous model: a swept exposure of weight
    ``alpha < 1`` gives ``(1 - p h)^alpha >= 1 - p + p (1 - h)^alpha`` (Jensen, ``x^alpha`` concave), so a
    fraction of a cell is safer per cell.
    """
    cell = _plan(dict(c, team="tspr", k=None, existence="per_cell"))
    threat_pb = _problem(dict(c, existence="per_threat", k=c["n"]))
    cell_pb = _problem(dict(c, existence="per_cell", k=c["n"]))
    a, b = RK.score(threat_pb, cell.poses), RK.score(cell_pb, cell.poses)
    assert a >= b - 1e-12
    if any(0 < t.p_exist < 1 for t in c["threats"]) and b > -math.inf:
        per = _plan(dict(c, team="tspr", k=None, existence="per_threat"))
        assert per.log_objective >= cell.log_objective - 1e-12


def test_per_threat_all_certain_is_per_cell_exactly():
    rng = np.random.default_rng(5)
    bg = rng.uniform(0, 0.3, (6, 6))
    threats = [Threat((2.0, 3.0), 2.5, "linear", p_exist=1.0, p_harm=0.7, line_of_sight=True),
               Threat((4.0, 0.0), 2.0, "step", p_exist=1.0, p_harm=0.4)]
    for team, k in (("tspr", None), ("k_of_n", 2)):
        a = sraf.plan(bg, "line", robots=3, threats=threats, team=team, k=k, existence="per_threat", shielding=0.5)
        b = sraf.plan(bg, "line", robots=3, threats=threats, team=team, k=k, shielding=0.5)
        assert a.log_objective == b.log_objective and a.poses == b.poses


def test_k_of_n_can_be_lower_per_threat():
    """Not every objective rises per threat: one threat existing hits every robot at once (robots become
    correlated), so "at least one survives" can fall.  A line of 2 side by side in one threat's step range."""
    bg = np.zeros((3, 3))
    t = [Threat((1.0, 1.0), 5.0, "step", p_exist=0.5, p_harm=0.5)]
    a = sraf.plan(bg, "line", robots=2, start=(2, 1), goal=(1, 1), threats=t, team="k_of_n", k=1,
                  existence="per_threat", connectivity=4)
    b = sraf.plan(bg, "line", robots=2, start=(2, 1), goal=(1, 1), threats=t, team="k_of_n", k=1,
                  connectivity=4)
    assert a.log_objective < b.log_objective


def test_hand_robots_split_risk():
    """k = 1 of 2: a path that spends all the risk on one robot beats one that shares it (tspr ties them)."""
    bg = np.zeros((3, 4))
    bg[1, 0] = bg[1, 1] = 0.5  # the left path: both robots of the line meet a 0.5 cell
    bg[0, 3] = 0.5
    bg[1, 3] = 0.5  # the right path: the right robot meets two of them (its partner none)
    c = dict(n=2, bg=bg, obstacles=np.zeros((3, 4), bool), name="line", model="discrete", rotation=0, conn=4,
             threats=[], existence="per_cell", team="k_of_n", k=1, sigma=0.0, v=None)
    pb = _problem(c)
    ref = RK.optimum(pb)
    res = _plan(c, start="bottom", goal="top")
    _close(res.log_objective, ref[0], "k = 1")
    tspr = _plan(dict(c, team="tspr", k=None))
    assert RK.score(pb, res.poses) > RK.score(pb, tspr.poses) or res.poses != tspr.poses


def test_hand_column_safer_than_line_when_threats_exist_once():
    """Two threats side by side cover rows 2-3 of a 4-wide map (each a 2 x 2 block); p_exist 0.5.

    Every plan makes 6 exposures (3 robots x 2 rows), so per cell the column and the line tie.  The
    column puts all 6 on one threat (one gamble on its existence); the line's wing meets the other
    threat (two gambles): per threat the column is strictly safer.
    """
    bg = np.zeros((7, 4))
    threats = [Threat((2.5, 0.5), 1.2, "step", p_exist=0.5, p_harm=0.5),
               Threat((2.5, 2.5), 1.2, "step", p_exist=0.5, p_harm=0.5)]
    kw = dict(start="bottom", goal="top", threats=threats, connectivity=4)
    col = {e: sraf.plan(bg, "column", robots=3, existence=e, **kw) for e in ("per_cell", "per_threat")}
    line = {e: sraf.plan(bg, "line", robots=3, existence=e, **kw) for e in ("per_cell", "per_threat")}
    assert abs(col["per_cell"].log_objective - line["per_cell"].log_objective) < 1e-12
    want_col = math.log(0.5 + 0.5 * 0.5 ** 6)
    want_line = math.log(0.5 + 0.5 * 0.5 ** 4) + math.log(0.5 + 0.5 * 0.5 ** 2)
    _close(col["per_threat"].log_objective, want_col, "the column per threat")
    _close(line["per_threat"].log_objective, want_line, "the line per threat")
    assert want_col > want_line


def test_tolerance_guarantee():
    """tolerance eps: log objective >= log optimum - eps, and never more labels than exact."""
    rng = np.random.default_rng(11)
    bg = rng.uniform(0, 0.2, (14, 14))
    kw = dict(formation="wedge", robots=3, team="k_of_n", k=2, rotation_step=90, start="bottom", goal="top")
    exact = sraf.plan(bg, **kw)
    for eps in (0.001, 0.01, 0.1):
        loose = sraf.plan(bg, tolerance=eps, **kw)
        assert loose.log_objective >= exact.log_objective - eps
        assert loose.stats["labels_made"] <= exact.stats["labels_made"]


@pytest.mark.parametrize("kw,msg", [
    (dict(team="k_of_n", k=0), "k must be in 1..3"),
    (dict(team="k_of_n", k=4), "k must be in 1..3"),
    (dict(team="k_of_n"), "needs k"),
    (dict(team="tspr", k=2), "only for team k_of_n"),
    (dict(team="k_of_n", k=2, path="pmm"), "pts only"),
    (dict(team="tsvi", existence="per_threat"), "cannot be used with team tsvi"),
    (dict(tolerance=-1.0), "tolerance"),
    (dict(tolerance=float("nan")), "tolerance"),
    (dict(existence="sometimes"), "existence"),
])
def test_bad_settings(kw, msg):
    with pytest.raises(SettingsError, match=msg):
        sraf.plan(np.zeros((5, 5)), "line", robots=3, **kw)


def test_per_threat_without_threats_refused():
    with pytest.raises(SettingsError, match="needs threat sources"):
        sraf.plan(np.zeros((5, 5)), "line", robots=3, existence="per_threat")


def test_labels_that_cannot_fit_refused(monkeypatch):
    from sraf import budget
    from sraf.errors import ResourceError

    monkeypatch.setattr(budget, "available_memory", lambda: 1000)
    with pytest.raises(ResourceError, match="Pareto search needs"):
        sraf.plan(np.zeros((8, 8)), "line", robots=3, team="k_of_n", k=2)


def test_label_cap_outgrown_refused(monkeypatch):
    from sraf.errors import ResourceError
    from sraf.search import pareto

    monkeypatch.setattr(pareto, "MAX_LABELS_PER_POSE", 0)
    rng = np.random.default_rng(3)
    with pytest.raises(ResourceError, match="outgrew their cap"):
        sraf.plan(rng.uniform(0, 0.5, (30, 30)), "wedge", robots=3, team="k_of_n", k=2, rotation_step=90)


def test_too_many_threat_coordinates_refused():
    from sraf.errors import ResourceError

    threats = [Threat((0.0, float(i)), 1.0, p_exist=0.5) for i in range(12)]
    with pytest.raises(ResourceError, match="sets of threats"):
        sraf.plan(np.zeros((5, 12)), "line", robots=3, team="k_of_n", k=2, existence="per_threat", threats=threats)


def test_every_move_has_its_inverse():
    """The backward bounds of the discrete model read each pose's moves as its incoming ones: check the symmetry."""
    from sraf.model.lattice import build_lattice
    from sraf.model.maps import ThreatMap
    from sraf.search.pareto import _graph
    from sraf.settings import PlanSettings

    rng = np.random.default_rng(0)
    for it in range(8):
        tm = ThreatMap(np.zeros((10, 10)), rng.random((10, 10)) < 0.15)
        s = PlanSettings.build(str(rng.choice(["column", "line", "wedge"])), robots=3,
                               rotation_step=int(rng.choice([0, 90, 45])), connectivity=int(rng.choice([4, 8, 16])),
                               reshape=["line", "wedge"] if it % 2 else ())
        lat = build_lattice(tm, s.formation, s.connectivity, s.reshape, s.reshape_reach, s.reshape_cost)
        g = _graph(lat)
        src = np.repeat(np.arange(lat.n_poses), np.diff(g.indptr))
        assert set(zip(src.tolist(), g.dst.tolist())) == set(zip(g.dst.tolist(), src.tolist()))


@pytest.mark.parametrize("flags,msg", [
    (["--team", "k_of_n", "--k", "0"], "--k must be at least 1"),
    (["--team", "k_of_n", "--k", "4"], "k must be in 1..3"),
    (["--team", "tsvi", "--k", "2"], "only for team k_of_n"),
    (["--existence", "per_threat", "--team", "tsvi", "--threat", "1,1,2,p_exist=0.5"], "cannot be used with team tsvi"),
    (["--existence", "per_threat"], "needs threat sources"),
    (["--tolerance", "-0.5"], "--tolerance"),
    (["--tolerance", "nan"], "--tolerance"),
    (["--team", "k_of_n", "--k", "2", "--path", "pmm"], "pts only"),
])
def test_cli_bad_input_one_line_exit_2(tmp_path, capsys, flags, msg):
    from sraf.cli import main

    np.savetxt(tmp_path / "m.csv", np.full((6, 5), 0.1), delimiter=",")
    out = tmp_path / "plan.json"
    code = main(["plan", "--map", str(tmp_path / "m.csv"), "--formation", "line", "--robots", "3", "--json", "-q",
                 "--save-scenario", str(tmp_path / "s.toml"), *flags])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and msg in err[0], err
    assert not out.exists() and not (tmp_path / "s.toml").exists()


def test_cli_k_of_n_json(tmp_path, capsys):
    import json

    from sraf.cli import main

    rng = np.random.default_rng(4)
    np.savetxt(tmp_path / "m.csv", rng.uniform(0, 0.3, (6, 5)), delimiter=",")
    assert main(["plan", "--map", str(tmp_path / "m.csv"), "--formation", "line", "--robots", "3", "--team",
                 "k_of_n", "--k", "2", "--json", "-q"]) == 0
    got = json.loads(capsys.readouterr().out)
    res = sraf.plan(np.loadtxt(tmp_path / "m.csv", delimiter=","), "line", robots=3, team="k_of_n", k=2)
    assert got["settings"]["k"] == 2 and got["settings"]["team"] == "k_of_n"
    assert got["log_objective"] == res.log_objective


@pytest.mark.parametrize("k", [1, 2])
def test_seeded_search_equals_the_unseeded(monkeypatch, k):
    """Past a few labels a pose the search restarts with tspr's path as the incumbent: the same optimum."""
    from sraf.search import pareto

    rng = np.random.default_rng(21)
    harm = rng.uniform(0, 0.05, (14, 14))
    kw = dict(formation="wedge", robots=3, rotation_step=90, team="k_of_n", k=k)
    monkeypatch.setattr(pareto, "SEEDLESS_LABELS_PER_POSE", 10**6)  # never seeded
    plain = sraf.plan(harm, **kw)
    assert not plain.stats["seeded"]
    monkeypatch.setattr(pareto, "SEEDLESS_LABELS_PER_POSE", 0)
    seeded = sraf.plan(harm, **kw)
    assert seeded.stats["seeded"]
    _close(seeded.log_objective, plain.log_objective, f"k={k} seeded")
    assert seeded.stats["labels_made"] <= plain.stats["labels_made"]
