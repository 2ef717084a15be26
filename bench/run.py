"""sraf benchmarks B1-B21 (with B1b, B1z, B1p, B1r, B7b, B9b, B9c), side by side; writes bench/RESULTS.md.

    python bench/run.py                 # every case, full sizes (about 10 minutes on 2 cores)
    python bench/run.py B1 B4           # some cases
    python bench/run.py --quick         # small sizes: checks the cases run and agree (seconds)

Each timed case is the median of ``--repeats`` (default 3) runs, the competitors interleaved in
the same process on the same data.  Memory cases (B5, B7, B7b) and start-up (B11) run in fresh
processes.  Timing lives here, not in the test suite; tests/test_bench.py runs the quick sizes
and checks that every case agrees with its competitor.
"""

from __future__ import annotations

import argparse
import datetime
import importlib.metadata
import json
import math
import os
import platform
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

import sraf

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
sys.path.insert(0, str(ROOT / "tests"))  # the networkx model the tests use

FULL = {"B1": 2000, "B2": 28, "B3": (250, 1000), "B4": 1000, "B5": 1000, "B7": (4000, 2000), "B7b": 4000, "B8": 500,
        "B9": (200, 50, 400), "B10": 500, "B11": True, "B12": True, "B9b": (16, 8, 40), "B9c": (200, 50, (200, 400, 800)),
        "B18": 1000, "B19": 500, "B14": 1000, "B13": 5000, "B15": 2000, "B21": (10_000, 1000)}
QUICK = {"B1": 200, "B2": 8, "B3": (20, 40), "B4": 60, "B5": 60, "B7": (200, 60), "B7b": 60, "B8": 40, "B9": (30, 6, 60),
         "B10": 40, "B11": False, "B12": False, "B9b": (8, 3, 16), "B9c": (30, 6, (30, 60)), "B18": 60, "B19": 40,
         "B14": 100, "B13": 60, "B15": 60, "B21": (300, 100)}
#: the time cases' team (docs/model.md section 5.2): a 3-robot wedge turning by quarter turns
TIME_SETTINGS = dict(formation="wedge", robots=3, rotation_step=90, start="bottom", goal="top")
B2_SETTINGS = dict(formation="wedge", robots=5, rotation_step=45, model="continuous", team="tspr", path="pts",
                   start="bottom", goal="top")


def random_harm(n: int, seed: int = 0) -> np.ndarray:
    """The benchmark maps: harm uniform in [0, 0.5), seeded."""
    return np.random.default_rng(seed).uniform(0.0, 0.5, (n, n))


def timed(fn):
    t = time.perf_counter()
    out = fn()
    return time.perf_counter() - t, out


def interleaved(fns: dict, repeats: int) -> tuple[dict, dict]:
    """Median wall time of each function, run alternately; returns (medians, last outputs)."""
    times = {k: [] for k in fns}
    outs = {}
    for _ in range(repeats):
        for k, fn in fns.items():
            t, outs[k] = timed(fn)
            times[k].append(t)
    return {k: statistics.median(v) for k, v in times.items()}, outs


def b1(n: int, repeats: int, zeros: int = 0, levels: int = 0) -> dict:
    """One robot, one layer, discrete, tspr + pts, 8-connected: sraf.plan vs scikit-image MCP.

    ``zeros`` harm-free cells (seeded) make moves free, so many paths are equally safe; ``levels``
    rounds the harms to multiples of ``1 / levels`` (256: a PNG's grey levels, 100: a ROS map's
    whole percents), so many sums are exactly equal.  The plain map is then timed too: the cost
    of the ties (sraf breaks them on every map, by :mod:`sraf.search.tierule`'s rule).
    """
    from skimage.graph import MCP

    harm = random_harm(n)
    plain = harm
    if zeros:
        harm = harm.copy()
        harm.flat[np.random.default_rng(1).choice(harm.size, zeros, replace=False)] = 0.0
    if levels:
        harm = np.round(harm * levels) / levels
    cost = -np.log1p(-harm)
    start, goal = (n - 1, 0), (0, n - 1)

    def run_sraf(h=harm):
        return sraf.plan(h, [(0, 0)], start=start, goal=goal, connectivity=8)

    def run_mcp():
        m = MCP(cost, fully_connected=True)
        costs, _ = m.find_costs([start], [goal])
        return costs[goal], m.traceback(goal)

    sraf.plan(harm[:8, :8], [(0, 0)])  # load the compiled kernel outside the timing
    sraf.plan(harm[:8, :8] * 0.0, [(0, 0)])  # and the tie-breaking one
    fns = {"sraf": run_sraf, "skimage MCP": run_mcp}
    if zeros or levels:
        fns["sraf plain"] = lambda: run_sraf(plain)
    med, outs = interleaved(fns, repeats)
    res, (mcp_cost, _) = outs["sraf"], outs["skimage MCP"]
    agree = bool(np.isclose(-res.log_objective, mcp_cost, rtol=1e-9))  # both count the start cell
    ratio = med["skimage MCP"] / med["sraf"]
    detail = f"-ln objective {-res.log_objective:.6f} vs MCP {mcp_cost:.6f}"
    if zeros:
        detail += (f"; {zeros} harm-free cells: tie-breaking search {med['sraf']:.3g} s vs {med['sraf plain']:.3g} s "
                   f"on the map without them ({med['sraf'] / med['sraf plain']:.2f}x)")
    if levels:
        detail += (f"; harm in {levels} levels ({np.unique(harm).size} distinct): {med['sraf']:.3g} s vs "
                   f"{med['sraf plain']:.3g} s on the map unrounded ({med['sraf'] / med['sraf plain']:.2f}x)")
    case = "B1z" if zeros else {0: "B1", 256: "B1p", 100: "B1r"}.get(levels, f"B1q{levels}")
    return dict(case=case,
                what=f"{n}x{n} 1 robot discrete vs skimage MCP" + (f", {zeros} harm-free cells" if zeros else "")
                + (f", harm rounded to 1/{levels}" if levels else ""),
                sraf_s=med["sraf"], other_s=med["skimage MCP"], ratio=ratio, target="sraf >= 4x faster",
                ok=agree and ratio >= 4, agree=agree, detail=detail)


def b1b(n: int, repeats: int) -> dict:
    """B1's grid against pyastar2d (goal-directed C++ A*), which needs every cost >= 1: harm in [0.64, 0.99).

    pyastar2d reads float32 weights and sums the cells it enters, the start excluded; sraf's
    discrete model counts the start pose too, so its ``-ln`` objective is pyastar2d's path cost
    plus the start cell's.  Both paths are re-evaluated here in float64 from their cells.
    """
    import pyastar2d

    harm = np.random.default_rng(0).uniform(0.64, 0.99, (n, n))
    cost = -np.log1p(-harm)
    weights = cost.astype(np.float32)
    start, goal = (n - 1, 0), (0, n - 1)

    def run_sraf():
        return sraf.plan(harm, [(0, 0)], start=start, goal=goal, connectivity=8)

    def run_astar():
        return pyastar2d.astar_path(weights, start, goal, allow_diagonal=True)

    sraf.plan(harm[:8, :8], [(0, 0)])
    run_astar()
    med, outs = interleaved({"sraf": run_sraf, "pyastar2d": run_astar}, repeats)
    res, path = outs["sraf"], outs["pyastar2d"]
    theirs = float(cost[path[:, 0], path[:, 1]].sum())  # float64, start cell included as sraf counts it
    # pyastar2d optimises float32 weights, so its path may differ from the float64 optimum by
    # their rounding (a few 1e-7 relative): sraf's may not be worse
    agree = bool(-res.log_objective <= theirs * (1 + 1e-9)) and bool(np.isclose(-res.log_objective, theirs, rtol=1e-5))
    ratio = med["pyastar2d"] / med["sraf"]
    return dict(case="B1b", what=f"{n}x{n} 1 robot discrete, costs -ln s in [1.02, 4.6], vs pyastar2d A*",
                sraf_s=med["sraf"], other_s=med["pyastar2d"], ratio=ratio, target="sraf faster, same optimum",
                ok=agree and ratio > 1, agree=agree,
                detail=f"-ln objective {-res.log_objective:.6f} vs pyastar2d's path {theirs:.6f}; "
                       f"sraf settled {res.stats['settled']:,} poses, search {res.stats['seconds_search']:.3g} s")


def b1z(n: int, repeats: int) -> dict:
    """B1 with 375 harm-free cells (0.01% of 2000x2000): the least-travel tie-break's cost."""
    return b1(n, repeats, zeros=max(1, round(375 * n * n / 2000**2)))


def b1p(n: int, repeats: int) -> dict:
    """B1's map in 256 levels (a PNG's): exact ties everywhere, broken by travel."""
    return b1(n, repeats, levels=256)


def b1r(n: int, repeats: int) -> dict:
    """B1's map in whole percents (a ROS occupancy map's): exact ties everywhere, broken by travel."""
    return b1(n, repeats, levels=100)


def b2(n: int, repeats: int) -> dict:
    """Wedge of 5, 45-degree rotations, continuous: sraf.plan vs the tests' networkx model."""
    import networkx as nx

    import reference as R

    harm = random_harm(n, seed=2)
    s = B2_SETTINGS
    offsets = R.builtin_offsets("wedge", 5)

    def run_nx():
        # the reference memoises lattices by map; a user's model computes its lattice every time,
        # as sraf.plan does, so every repeat starts cold on both sides
        R._LATTICE_CACHE.clear()
        t0 = time.perf_counter()
        G = R.networkx_model(harm, None, offsets, start=s["start"], goal=s["goal"], team=s["team"], model=s["model"],
                             rotation_step=s["rotation_step"], connectivity=8)
        t1 = time.perf_counter()
        d = nx.dijkstra_path_length(G, R.SRC, R.SNK, weight="weight")
        return -d, t1 - t0, time.perf_counter() - t1

    sraf.plan(harm, **s)
    med, outs = interleaved({"sraf": lambda: sraf.plan(harm, **s), "networkx": run_nx}, repeats)
    res = outs["sraf"]
    nx_value, build, solve = outs["networkx"]
    agree = bool(np.isclose(res.log_objective, nx_value, rtol=1e-9))
    ratio = med["networkx"] / med["sraf"]
    return dict(case="B2", what=f"{n}x{n} wedge-5 45deg continuous vs networkx", sraf_s=med["sraf"],
                other_s=med["networkx"], ratio=ratio, target=">= 100x faster", ok=agree and ratio >= 100, agree=agree,
                detail=f"networkx: lattice + graph {build:.2f} s, Dijkstra {solve:.3f} s "
                       f"(its Dijkstra alone is {solve / med['sraf']:.0f}x sraf's whole plan)")


def b3(sizes: tuple[int, int], repeats: int) -> dict:
    """Scaling: the B2 settings at 4x the side (16x the poses), the minimum of ``repeats`` runs on each side.

    Both sides are warmed first (compiling, page faults of a first large allocation), then run
    alternately; the minimum is the machine's best (a median lets one slow run of a shared
    machine decide).  Weights and search are reported apart, the search per settled pose.
    """
    small, large = sizes
    hs, hl = random_harm(small, 3), random_harm(large, 3)
    sraf.plan(hs, **B2_SETTINGS)
    sraf.plan(hl, **B2_SETTINGS)
    runs = {"small": [], "large": []}
    for _ in range(repeats):
        for side, h in (("small", hs), ("large", hl)):
            runs[side].append(timed(lambda h=h: sraf.plan(h, **B2_SETTINGS)))
    best = {k: min(v, key=lambda x: x[0]) for k, v in runs.items()}
    ratio = best["large"][0] / best["small"][0]

    def side(k):
        st = best[k][1].stats
        return (f"{st['poses']:,} poses, weights {st['seconds_weights']:.3g} s + search {st['seconds_search']:.3g} s, "
                f"{st['seconds_search'] / max(st['settled'], 1) * 1e9:.0f} ns per settled pose ({st['settled']:,})")

    agree = all(np.isclose(r[1].log_objective, v[0][1].log_objective, rtol=0, atol=0) for v in runs.values() for r in v)
    return dict(case="B3", what=f"B2 settings {large}x{large} vs {small}x{small} (min of {repeats})",
                sraf_s=best["large"][0], other_s=best["small"][0], ratio=ratio, target="time ratio <= 18", ok=ratio <= 18,
                agree=bool(agree), detail=f"{side('large')}; {small}x{small}: {side('small')}")


def b4(n: int, repeats: int) -> dict:
    """pmm with its pts tie-break vs pts on the same lattice."""
    harm = random_harm(n, 4)
    pts = dict(B2_SETTINGS)
    pmm = dict(B2_SETTINGS, path="pmm")
    sraf.plan(harm[:10, :10], **pmm)
    med, outs = interleaved({"pts": lambda: sraf.plan(harm, **pts), "pmm": lambda: sraf.plan(harm, **pmm)}, repeats)
    ratio = med["pmm"] / med["pts"]
    # the pmm plan's bottleneck can never be worse than the pts plan's
    pts_steps = outs["pts"].step_log_survival.sum(axis=1)  # ln TSC (tspr) of each move of the pts plan
    agree = outs["pmm"].log_objective >= (pts_steps.min() if len(pts_steps) else 0.0) - 1e-9
    return dict(case="B4", what=f"{n}x{n} pmm+tie-break vs pts", sraf_s=med["pmm"], other_s=med["pts"], ratio=ratio,
                target="<= 1.5x the time", ok=agree and ratio <= 1.5, agree=agree,
                detail=f"settled {outs['pmm'].stats['settled']:,} (pmm, both phases) vs {outs['pts'].stats['settled']:,}")


# Peak memory is the child's VmHWM: getrusage's ru_maxrss survives fork + exec on Linux, so a
# child of a large parent would report the parent's size.
CHILD = """
import json, sys, time
import numpy as np, sraf
n, kw = int(sys.argv[1]), json.loads(sys.argv[2])
harm = np.random.default_rng(7).uniform(0.0, 0.5, (n, n))
t = time.perf_counter(); res = sraf.plan(harm, **kw); t = time.perf_counter() - t
hwm = next(int(line.split()[1]) for line in open("/proc/self/status") if line.startswith("VmHWM"))
print(json.dumps({"seconds": t, "rss_mb": hwm / 1024,
                  "poses": res.stats["poses"], "objective_log": res.log_objective, "stats": res.stats}))
"""


def _child(n: int, kw: dict) -> dict:
    proc = subprocess.run([sys.executable, "-c", CHILD, str(n), json.dumps(kw)], capture_output=True, text=True,
                          check=True)
    return json.loads(proc.stdout.strip().splitlines()[-1])


def b5(n: int, repeats: int) -> dict:
    """Peak RSS of the n x n x 8-layer continuous plan in a fresh process."""
    out = _child(n, B2_SETTINGS)
    return dict(case="B5", what=f"peak RSS {n}x{n} x 8 layers continuous", sraf_s=out["seconds"], other_s=None,
                ratio=None, target="<= 1.0 GB", ok=out["rss_mb"] <= 1024, agree=np.isfinite(out["objective_log"]),
                detail=f"peak RSS {out['rss_mb']:.0f} MB, {out['poses']:,} poses, "
                       f"weights {out['stats']['weights_dtype']}")


def _wall(cmd: list, env: dict) -> tuple[float, subprocess.CompletedProcess]:
    t, proc = timed(lambda: subprocess.run(cmd, capture_output=True, text=True, env=env))
    if proc.returncode != 0:
        raise RuntimeError(proc.stderr)
    return t, proc


def b11(full, repeats: int) -> dict:
    """Start-up: the first `sraf demo` after install (empty numba cache), then warm `sraf plan` on a 20x20 map.

    The cold demo runs ``repeats`` times (at least 3), each with a cache of its own: its min, as the warm
    plan's, and its median.  It compiles its search loop in a second process (sraf.search.aside):
    the CPU reported is both processes'.

    Warm is the min of ``repeats`` (at least 3) fresh processes with this plan's kernels cached:
    start-up has no competitor, and the min is the run least disturbed by the rest of the machine.
    "After install" means every module compiled to bytecode, as pip does: sraf's package is
    compiled first (its ``__pycache__`` is ignored by git).  A checkout run with
    PYTHONDONTWRITEBYTECODE=1 (as here) recompiles sraf's sources in every process instead; the
    warm plan is also timed that way, before the bytecode exists.  ``full`` false (the quick
    sizes) only checks the warm plan, in this environment and with its numba cache.
    """
    sraf_cli = [sys.executable, "-m", "sraf.cli"]
    runs = max(3, repeats)
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        path = tmp / "map.csv"
        np.savetxt(path, sraf.paper_environment(1).harm, delimiter=",")
        plan_cmd = sraf_cli + ["plan", "--map", str(path), "--json"]
        # one numba cache for the warm plans, another (left empty) for the cold demo
        env = dict(os.environ, MPLBACKEND="Agg", **({"NUMBA_CACHE_DIR": str(tmp / "plan-cache")} if full else {}))
        _wall(plan_cmd, env)  # fills the cache with this plan's kernels
        as_env = min(_wall(plan_cmd, env)[0] for _ in range(runs))
        warm = cold = None
        if full:
            env.pop("PYTHONDONTWRITEBYTECODE", None)
            subprocess.run([sys.executable, "-m", "compileall", "-q", str(Path(sraf.__file__).parent)], env=env,
                           check=True, capture_output=True)
            colds = []  # (wall, CPU of the demo and its second process), each with an empty cache of its own
            for i in range(runs):
                before = resource.getrusage(resource.RUSAGE_CHILDREN)
                wall, demo = _wall(sraf_cli + ["demo", "--quiet"], dict(env, NUMBA_CACHE_DIR=str(tmp / f"demo-cache{i}")))
                after = resource.getrusage(resource.RUSAGE_CHILDREN)
                colds.append((wall, (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)))
            cold, cold_cpu = min(colds)
            cold_median = statistics.median(w for w, _ in colds)
            warm = min(_wall(plan_cmd, env)[0] for _ in range(runs))
            # where the time goes: numpy and numba, then sraf's CLI on top of them (in-process clocks)
            probe = "import time; t = time.perf_counter(); import {}; print(time.perf_counter() - t)"
            imports = {mod: min(float(_wall([sys.executable, "-c", probe.format(mod)], env)[1].stdout)
                                for _ in range(runs)) for mod in ("numpy, numba", "sraf.cli.plan")}
        _, proc = _wall(plan_cmd, env)
    result = json.loads(proc.stdout)
    expected = sraf.plan(sraf.paper_environment(1).harm)
    agree = (result["log_objective"] == expected.log_objective and (not full or "sraf demo:" in demo.stdout)
             and [tuple(p) for p in result["poses"]] == [tuple(int(v) for v in p) for p in expected.poses])
    detail = f"warm plan, this environment (bytecode {'not ' * bool(os.environ.get('PYTHONDONTWRITEBYTECODE'))}" \
             f"written): min of {runs} {as_env:.2f} s"
    if full:
        detail = (f"cold demo min of {runs} {cold:.2f} s ({cold_cpu:.2f} s CPU, both processes), median "
                  f"{cold_median:.2f} s; warm plan after install min of {runs} {warm:.2f} s, "
                  f"of which import "
                  f"numpy + numba {imports['numpy, numba']:.2f} s, import sraf.cli.plan (numpy, numba and sraf) "
                  f"{imports['sraf.cli.plan']:.2f} s, plan {result['stats']['seconds_total']:.2f} s (numba's first "
                  f"kernel load: its registries, included); {detail}")
    return dict(case="B11", what="start-up: first `sraf demo` (empty numba cache); warm `sraf plan`, 20x20 map",
                sraf_s=warm if full else as_env, other_s=cold, ratio=None,
                target="warm <= 1.0 s wall" + ("; cold demo <= 5 s wall" if full else ""),
                ok=agree and (warm if full else as_env) <= 1.0 and (not full or cold <= 5.0), agree=agree,
                detail=detail)


def b7(sizes: tuple[int, int], repeats: int) -> dict:
    """Scale: a one-layer map and an 8-layer continuous lattice, fresh processes."""
    one, eight = sizes
    a = _child(one, dict(formation=[(0, 0)], start="bottom", goal="top"))
    b = _child(eight, B2_SETTINGS)
    return dict(case="B7", what=f"{one}x{one} 1 layer; {eight}x{eight} x 8 layers continuous", sraf_s=a["seconds"],
                other_s=b["seconds"], ratio=None, target="completes on 24 GB", ok=True,
                agree=np.isfinite(a["objective_log"]) and np.isfinite(b["objective_log"]),
                detail=f"{a['poses']:,} poses: {a['seconds']:.1f} s, {a['rss_mb']:.0f} MB; "
                       f"{b['poses']:,} poses: {b['seconds']:.1f} s, {b['rss_mb']:.0f} MB")


def b7b(n: int, repeats: int) -> dict:
    """The n x n x 8-layer continuous lattice of B2's team in a fresh process: time and peak RSS.

    At the full size (128 M poses) the stored weights would be 9.2 GB: the search computes
    each move's weight when it relaxes it (StencilWeights), from 3.2 GB of ln S fields.
    """
    out = _child(n, B2_SETTINGS)
    est = sraf.budget.estimate((n, n), sraf.PlanSettings.build(**B2_SETTINGS))  # as the planner checks it: ties on every map
    return dict(case="B7b", what=f"{n}x{n} x 8 layers continuous (peak RSS)", sraf_s=out["seconds"], other_s=None,
                ratio=None, target="completes, <= 8 GB peak", ok=out["rss_mb"] <= 8192,
                agree=bool(np.isfinite(out["objective_log"])),
                detail=f"peak RSS {out['rss_mb']:.0f} MB (estimate {est.bytes / 2**20:.0f} MB, {est.weights}), "
                       f"{out['poses']:,} poses, weights {out['stats']['seconds_weights']:.1f} s + search "
                       f"{out['stats']['seconds_search']:.1f} s, {out['stats']['settled']:,} settled, "
                       f"ln objective {out['objective_log']:.12g}")


def b8_map(n: int, n_threats: int = 20, seed: int = 8):
    """The B8 map: background harm in [0, 0.1), n / 10 short walls, line-of-sight threats of range 5-15 % of n."""
    rng = np.random.default_rng(seed)
    harm = rng.uniform(0.0, 0.1, (n, n))
    obs = np.zeros((n, n), bool)
    for _ in range(max(1, n // 10)):
        r, c = rng.integers(0, n, 2)
        length = int(rng.integers(3, max(4, n // 20)))
        if rng.random() < 0.5:
            obs[r, c:c + length] = True
        else:
            obs[r:r + length, c] = True
    threats = [sraf.Threat((float(rng.uniform(0, n)), float(rng.uniform(0, n))), float(rng.uniform(0.05, 0.15) * n),
                           "linear", 1.0, float(rng.uniform(0.3, 0.9)), line_of_sight=True) for _ in range(n_threats)]
    return harm, obs, threats


B8_SETTINGS = dict(formation="wedge", robots=5, rotation_step=45, shielding=1.0, team="tspr", path="pts")


def _numpy_pose_cost(hm, offsets, r, c, fixed, sources, pos, sigma) -> float:
    """-ln TSC of one pose with numpy: the per-pose shield counting a user would write (the fields shared)."""
    cells = np.array([(r + a, c + b) for a, b in offsets], dtype=np.float64)
    total = 0.0
    for i, (ri, ci) in enumerate(cells.astype(np.int64)):
        s = fixed[ri, ci]
        for t, (box, h) in sources:
            (r0, r1, c0, c1) = box
            if not (r0 <= ri < r1 and c0 <= ci < c1) or h[ri - r0, ci - c0] <= 0:
                continue
            p = pos[t]
            others = np.delete(cells, i, axis=0)
            lo, hi = others - 0.5, others + 0.5
            inside_p = np.all((lo <= p) & (p <= hi), axis=1)
            q = cells[i]
            box_sep = np.any((np.maximum(p, q) <= lo) | (np.minimum(p, q) >= hi), axis=1)
            d = q - p
            corners = np.stack([np.stack([lo[:, 0], lo[:, 1]], 1), np.stack([lo[:, 0], hi[:, 1]], 1),
                                np.stack([hi[:, 0], lo[:, 1]], 1), np.stack([hi[:, 0], hi[:, 1]], 1)], 1)
            side = d[0] * (corners[..., 1] - p[1]) - d[1] * (corners[..., 0] - p[0])
            line_sep = np.all(side >= 0, axis=1) | np.all(side <= 0, axis=1)
            m = int(np.sum(~inside_p & ~box_sep & ~line_sep))
            x = min(1.0, h[ri - r0, ci - c0] * (1.0 - sigma) ** m)
            s += np.log1p(-x) if x < 1 else -np.inf
        total += s
    return -total


def b8(n: int, repeats: int) -> dict:
    """Line-of-sight threats with full shielding, discrete: sraf's compiled per-pose weights vs numpy per pose."""
    from sraf.model.harm import Harm
    from sraf.model.lattice import build_lattice
    from sraf.model.moves import move_model

    harm, obs, threats = b8_map(n)
    kw = dict(B8_SETTINGS, obstacles=obs, threats=threats)
    sraf.plan(harm[:20, :20], **dict(kw, obstacles=obs[:20, :20]))  # compile outside the timing
    med, outs = interleaved({"sraf": lambda: sraf.plan(harm, **kw)}, repeats)
    res = outs["sraf"]
    # the competitor: the same node costs, one pose at a time with numpy, timed on a sample and scaled to every pose
    settings = sraf.PlanSettings.build("wedge", robots=5, rotation_step=45, shielding=1.0)
    tmap = sraf.ThreatMap(harm, obs, threats=tuple(threats))
    hm = Harm.of(tmap, settings)
    lat = build_lattice(tmap, settings.formation)
    cost = move_model("discrete").weights(lat, hm, "tspr").node_cost.reshape((lat.n_layers,) + lat.shape)
    fixed = hm.fields(5, shieldable=False)[0]
    sources = [(t, hm._threat_harm(t)) for t in range(len(threats))]
    pos = np.array([t.position for t in threats])
    rng = np.random.default_rng(0)
    valid = np.argwhere(lat.valid)
    sample = valid[rng.choice(len(valid), size=min(len(valid), 2000), replace=False)]
    t0 = time.perf_counter()
    got = [_numpy_pose_cost(hm, lat.offsets[l], r, c, fixed, sources, pos, 1.0) for l, r, c in sample]
    per_pose = (time.perf_counter() - t0) / len(sample)
    agree = bool(np.allclose(got, [cost[l, r, c] for l, r, c in sample], rtol=1e-9, atol=1e-12))
    numpy_s = per_pose * len(valid)
    ratio = numpy_s / res.stats["seconds_weights"]
    return dict(case="B8", what=f"{n}x{n} {len(threats)} line-of-sight threats, wedge-5 45deg, shielding 1, discrete",
                sraf_s=med["sraf"], other_s=numpy_s, ratio=ratio, target="plans in seconds; weights >= 50x numpy",
                ok=agree and ratio >= 50 and med["sraf"] <= 10, agree=agree,
                detail=f"{res.stats['poses']:,} poses; weights {res.stats['seconds_weights']:.2f} s + search "
                       f"{res.stats['seconds_search']:.2f} s; numpy per pose {per_pose * 1e6:.0f} us x "
                       f"{len(valid):,} valid poses (timed on {len(sample)})")


def b10(n: int, repeats: int) -> dict:
    """A library of 3 shapes x 8 rotations for 5 robots vs one shape with 8 rotations, same map and settings."""
    import warnings

    harm = random_harm(n, 10)
    one = dict(formation="wedge", robots=5, rotation_step=45, start="bottom", goal="top")
    lib = dict(one, reshape=["line", "column"])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # layers dropped at 45 degrees
        sraf.plan(harm[:12, :12], **lib)
        sraf.plan(harm[:12, :12], **one)
        costed = dict(lib, reshape_cost=0.3)  # reshape moves with a cost of their own: the labelled node search
        sraf.plan(harm[:12, :12], **costed)
        med, outs = interleaved({"library": lambda: sraf.plan(harm, **lib), "one": lambda: sraf.plan(harm, **one),
                                 "costed": lambda: sraf.plan(harm, **costed)}, repeats)
    ratio = med["library"] / med["one"]
    a, b = outs["library"], outs["one"]
    agree = a.log_objective >= b.log_objective - 1e-9 * abs(b.log_objective)  # a library is never worse
    return dict(case="B10", what=f"{n}x{n} 5 robots, library of 3 shapes x 8 rotations vs 1 shape, discrete",
                sraf_s=med["library"], other_s=med["one"], ratio=ratio, target="<= 4x one shape", ok=agree and ratio <= 4,
                agree=agree, detail=f"{a.stats['poses']:,} vs {b.stats['poses']:,} poses, {a.stats['moves_per_pose']} vs "
                                    f"{b.stats['moves_per_pose']} moves a pose, {len(a.reshape_steps)} reshape moves; "
                                    f"ln objective {a.log_objective:.4f} vs {b.log_objective:.4f}; with "
                                    f"reshape_cost 0.3 {med['costed']:.2f} s ({med['costed'] / med['one']:.1f}x)")




def random_stack(n: int, t: int, seed: int = 9) -> np.ndarray:
    """The time cases' stacks: ``t`` maps of harm uniform in [0, 0.5), seeded."""
    return np.random.default_rng(seed).uniform(0.0, 0.5, (t, n, n))


def b9(sizes: tuple[int, int, int], repeats: int) -> dict:
    """A stack of maps with waits and a horizon: plan and front (docs/model.md §5.2, 5.3)."""
    n, t, horizon = sizes
    stack = random_stack(n, t)
    kw = dict(TIME_SETTINGS, horizon=horizon)
    sraf.plan(stack[:, :8, :8], **kw)
    sraf.front(stack[:, :8, :8], **kw)
    med, outs = interleaved({"plan": lambda: sraf.plan(stack, **kw), "front": lambda: sraf.front(stack, **kw)},
                            repeats)
    res, front = outs["plan"], outs["front"]
    agree = bool(np.isclose(front.best.log_objective, res.log_objective, rtol=1e-12)) and front.best.steps <= horizon
    ratio = med["front"] / med["plan"]
    return dict(case="B9", what=f"{n}x{n} stack of {t} maps, wedge-3 90deg, horizon {horizon}: plan, front",
                sraf_s=med["plan"], other_s=med["front"], ratio=ratio, target="seconds; front <= 1.5x plan",
                ok=agree and med["plan"] < 10 and ratio <= 1.5, agree=agree,
                detail=f"plan {res.steps} steps ({sum(a == b for a, b in zip(res.poses, res.poses[1:]))} waits), "
                       f"front {len(front)} points from {front[0].steps} to {front.best.steps} steps, "
                       f"{front.stats['settled']:,} labels")


def _nx_time_expanded(stack: np.ndarray, horizon: int, kw: dict):
    """The time-expanded model of the tests' reference in networkx: nodes (step, pose), n <= horizon."""
    import networkx as nx

    import reference as R
    import reference_time as RT

    offs = R.builtin_offsets(kw["formation"], kw["robots"])
    lats = RT.lattices(list(stack), None, offs, model="discrete", rotation_step=kw["rotation_step"], connectivity=8)
    lat0 = lats[0]
    t = len(stack)
    goals = set(lat0.goal_poses(kw["goal"]))
    g = nx.DiGraph()
    for p in lat0.start_poses(kw["start"]):
        g.add_edge("S", (0, p), weight=-RT.start_value(lats, "tspr")(p))
    for n in range(horizon):
        for p in lat0.poses:
            if p in goals:
                continue
            for q in RT.successors(lat0, p, True):
                g.add_edge((n, p), (n + 1, q), weight=-RT.step_value(lats, t, "hold", n, p, q, "tspr"))
    for n in range(horizon + 1):
        for p in goals:
            if (n, p) in g:
                g.add_edge((n, p), "G", weight=0.0)
    return -nx.dijkstra_path_length(g, "S", "G", weight="weight")


def b9b(sizes: tuple[int, int, int], repeats: int) -> dict:
    """The time-expanded plan against networkx on the explicit (step, pose) graph (built from the tests' reference)."""
    import reference as R

    n, t, horizon = sizes
    stack = random_stack(n, t, seed=10)
    kw = dict(TIME_SETTINGS, horizon=horizon)
    sraf.plan(stack[:, :8, :8], **kw)

    def run_nx():
        R._LATTICE_CACHE.clear()  # every repeat starts cold on both sides
        return _nx_time_expanded(stack, horizon, TIME_SETTINGS)

    med, outs = interleaved({"sraf": lambda: sraf.plan(stack, **kw), "networkx": run_nx}, repeats)
    agree = bool(np.isclose(outs["sraf"].log_objective, outs["networkx"], rtol=1e-9))
    ratio = med["networkx"] / med["sraf"]
    return dict(case="B9b", what=f"{n}x{n} stack of {t} maps, horizon {horizon}, wedge-3 90deg vs networkx",
                sraf_s=med["sraf"], other_s=med["networkx"], ratio=ratio, target=">= 100x faster",
                ok=agree and ratio >= 100, agree=agree,
                detail=f"{(horizon + 1) * 4 * n * n:,} (step, pose) nodes in networkx")


def b9c(sizes: tuple[int, int, tuple], repeats: int) -> dict:
    """Growth with the horizon: the front over the B9 stack at each horizon (the plan does not depend on it)."""
    n, t, horizons = sizes
    stack = random_stack(n, t)
    sraf.front(stack[:, :8, :8], **dict(TIME_SETTINGS, horizon=horizons[0]))
    times = {h: interleaved({"front": lambda h=h: sraf.front(stack, **dict(TIME_SETTINGS, horizon=h))}, repeats)
             for h in horizons}
    secs = {h: med["front"] for h, (med, _) in times.items()}
    best = {h: out["front"].best.log_objective for h, (_, out) in times.items()}
    # a longer horizon can only keep or improve the best point
    agree = all(best[b] >= best[a] - 1e-9 * abs(best[a]) for a, b in zip(horizons, horizons[1:]))
    ratio = secs[horizons[-1]] / secs[horizons[0]]
    return dict(case="B9c", what=f"front over the B9 stack, horizon {horizons[0]} -> {horizons[-1]}",
                sraf_s=secs[horizons[-1]], other_s=secs[horizons[0]], ratio=ratio,
                target=f"time ratio <= {horizons[-1] / horizons[0]:g} (linear)", ok=agree and
                ratio <= horizons[-1] / horizons[0], agree=agree,
                detail=", ".join(f"N={h}: {secs[h]:.2f} s" for h in horizons))


def _refusal_seconds(argv: list) -> tuple[float, int, str]:
    """Seconds of ``sraf argv`` in this process, its exit code and its one line."""
    import contextlib
    import io

    from sraf.cli import main as cli_main

    err = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        t, code = timed(lambda: cli_main(argv))
    return t, code, err.getvalue().strip()


def _ctrl_c_seconds(n: int, delay: float) -> float:
    """Seconds from SIGINT to exit of ``sraf plan`` on an n x n map (9 robots, 8 layers, continuous)."""
    import signal

    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "map.npy"
        np.save(path, random_harm(n))
        proc = subprocess.Popen([sys.executable, "-m", "sraf.cli", "plan", "--map", str(path), "--formation", "column",
                                 "--robots", "9", "--rotation-step", "45", "--model", "continuous", "--quiet"],
                                stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                                preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
        time.sleep(delay)
        t = time.perf_counter()
        proc.send_signal(signal.SIGINT)
        proc.wait()
        return time.perf_counter() - t


def b12(full, repeats: int) -> dict:
    """Hostile inputs (issue 24, item 12): seconds to refuse each, and from Ctrl-C to exit (the tests count work instead)."""
    import warnings

    from sraf.experiments.config import ConfigError, parse_config
    from sraf.model.formation import MAX_ROBOTS, _connected, make_formation

    ex = ROOT / "examples"
    patrol = (ex / "patrol.toml").read_text()
    times, ok = {}, True
    with tempfile.TemporaryDirectory() as tmp:
        slow = Path(tmp) / "slow.toml"
        slow.write_text(patrol.replace("speed = 1.0", "speed = 1e-6"))
        stack = Path(tmp) / "stack.npy"
        np.save(stack, np.full((10**6, 1, 1), 0.1))
        for name, argv in {"patrol speed 1e-6": ["plan", str(slow)],
                           "stack of 10^6 maps": ["plan", "--map", str(stack), "--robots", "1"],
                           "reshape reach 100": ["plan", str(ex / "corridor.toml"), "--reshape-reach", "100"],
                           "line of sight at 1e308": ["plan", "--map", str(ex / "field.csv"), "--threat=1e308,5,3,los"]
                           }.items():
            t, code, _ = _refusal_seconds(argv)
            times[name], ok = t, ok and code == 2
    cfg = {"maps": [{"generator": "paper", "size": 6}], "formations": ["column", "line", "wedge", "diamond"],
           "models": ["discrete", "continuous"], "teams": ["tspr", "tsvi"], "paths": ["pts", "pmm"],
           "rotation_steps": [0, 45, 90, 180], "seeds": list(range(62_500)), "shieldings": [0, 0.25, 0.5, 0.75, 1]}
    t0 = time.perf_counter()
    try:
        parse_config(cfg)
        ok = False
    except ConfigError:
        times["sweep of 4e7 runs"] = time.perf_counter() - t0
    t, code, _ = _refusal_seconds(["plan", str(ex / "patrol.toml"), "--horizon", "1000000000000"])
    times["horizon 1e12 (planned)"], ok = t, ok and code == 0
    t, _ = timed(lambda: sraf.budget.estimate((5000, 5000), sraf.PlanSettings.build(
        "column", robots=9, rotation_step=45, model="continuous")))
    times["estimate 5000^2"] = t
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        offsets = make_formation("wedge", robots=3000, rotation_step=45).layers[1]
        times["connected 3000 robots"], _ = timed(lambda: _connected(offsets, 1))
        times[f"{MAX_ROBOTS} robots x 8 layers"], _ = timed(lambda: make_formation("wedge", robots=MAX_ROBOTS,
                                                                                    rotation_step=45))
    worst = max(v for k, v in times.items() if k not in ("horizon 1e12 (planned)", f"{MAX_ROBOTS} robots x 8 layers"))
    detail = "; ".join(f"{k} {v:.3f} s" for k, v in times.items())
    ctrl_c = None
    if full:
        ctrl_c = _ctrl_c_seconds(1500, 8.0)
        detail += f"; Ctrl-C to exit at 1500^2 continuous 8 layers, during the weights {ctrl_c:.2f} s"
    ok = ok and worst < 1.0 and (ctrl_c is None or ctrl_c < 2.0)
    return dict(case="B12", what="hostile inputs: seconds to refuse (or plan), Ctrl-C to exit",
                sraf_s=worst, other_s=ctrl_c, ratio=None, target="each refusal < 1 s, Ctrl-C < 2 s", ok=ok,
                agree=ok, detail=detail)


#: B19's team and mission: a 3-robot wedge turning by quarter turns, sensing 10 cells, replanning on change
B19_SETTINGS = dict(formation="wedge", robots=3, rotation_step=90, goal="top")


def b19_truth(n: int, n_threats: int = 30, seed: int = 19):
    """B19's world: a known background (harm uniform in [0, 0.2)) and ``n_threats`` hidden threat sources.

    The threats stand in the band of columns the team crosses (within n/8 of the middle, where it
    starts), so that it meets them: each one sensed is a replan.
    """
    rng = np.random.default_rng(seed)
    background = rng.uniform(0.0, 0.2, (n, n))
    threats = [sraf.Threat((float(rng.uniform(0, n - 1)), float(n / 2 + rng.uniform(-n / 8, n / 8))),
                           float(rng.uniform(0.01, 0.025) * n), str(rng.choice(["step", "linear", "gaussian"])),
                           p_harm=float(rng.uniform(0.5, 0.9))) for _ in range(n_threats)]
    return background, threats


def b19(n: int, repeats: int) -> dict:
    """A whole mission (docs/model.md section 6.4): every plan's time summed, against one fresh plan on the truth."""
    background, threats = b19_truth(n)
    small, small_threats = b19_truth(20, 3)
    sraf.mission(small, **B19_SETTINGS, start=(17, 10), threats=small_threats, prior=small,
                 sensing_radius=3)  # kernels loaded
    truth = sraf.ThreatMap(background, threats=tuple(threats))
    start = (n - 2, n // 2)
    t0 = time.perf_counter()
    m = sraf.mission(truth, **B19_SETTINGS, start=start, prior=background, sensing_radius=10, replan="on_change")
    wall = time.perf_counter() - t0
    # the same mission with every replan a fresh search, and replanning at every step
    f = sraf.mission(truth, **B19_SETTINGS, start=start, prior=background, sensing_radius=10, reuse=False)
    e = sraf.mission(truth, **B19_SETTINGS, start=start, prior=background, sensing_radius=10, replan="every_step")
    med, outs = interleaved({"fresh": lambda: sraf.plan(truth, **B19_SETTINGS, start=start)}, repeats)
    planning = m.stats["seconds_planning"]
    ratio = planning / med["fresh"]
    agree = m.log_objective <= m.omniscient.log_objective + 1e-9 * abs(m.omniscient.log_objective)
    seen = sum(len(s.threats) for s in m.sensed)
    searched = [p.seconds for p in m.plans if not p.kept]
    return dict(case="B19", what=f"{n}x{n} mission, {len(threats)} hidden threats, wedge 3 at 90 deg, sensing 10, "
                                 "replan on change",
                sraf_s=planning, other_s=med["fresh"], ratio=ratio, target="<= 3x one fresh plan",
                ok=agree and ratio <= 3, agree=agree,
                detail=f"{len(m.plans)} plans ({m.replans} replans, {sum(p.kept for p in m.plans)} kept; {seen} "
                       f"threats sensed) over {m.steps} steps, searches {min(searched):.2f}-{max(searched):.2f} s; "
                       f"every replan searched: {f.stats['seconds_planning']:.2f} s; replanning every step: "
                       f"{e.stats['seconds_planning']:.2f} s ({len(e.plans)} plans, "
                       f"{sum(p.kept for p in e.plans)} kept); mission wall {wall:.1f} s; survival executed "
                       f"{m.team_survival:.3g}, omniscient {m.omniscient_survival:.3g}, first plan "
                       f"{m.first_plan_survival:.3g}")


#: B18's team: a 5-robot wedge turning by eighth turns, continuous model (B2's), from a pose near the bottom
B18_SETTINGS = dict(formation="wedge", robots=5, rotation_step=45, model="continuous", team="tspr", path="pts",
                    goal="top")


def b18(n: int, repeats: int) -> dict:
    """Replanning when a threat is revealed 20 cells ahead of the team: the backward search repaired vs a fresh plan.

    The team follows its plan; 20 times (every ``n / 25`` steps) a threat source (radius ``n / 100``, linear,
    p 0.9) is revealed at robot 0's cell 20 poses ahead on the current plan and the team replans from
    where it is: :class:`sraf.search.incremental.BackwardSearch` repaired (its update and the lookup, timed)
    against ``run_plan`` on the same belief.  The revealed threats stay in the belief.
    """
    from sraf.model.harm import Harm
    from sraf.search.incremental import BackwardSearch
    from sraf.search.pipeline import Pipeline
    from sraf.search.planner import plan_harm, run_plan

    sraf.plan(random_harm(20), **B18_SETTINGS, start=(17, 10))  # kernels loaded
    base = random_harm(n, seed=18)
    start = (n - 4, n // 2)
    tmap, s = plan_harm(base, **B18_SETTINGS, start=start)
    pipe = Pipeline(tmap, s)
    lat = pipe.lattice
    layer = {lat.rotation[l]: l for l in range(lat.n_layers)}
    bs = BackwardSearch(lat, s, pipe.ends()[1])
    t0 = time.perf_counter()
    poses, _, first = bs.plan(Harm.of(tmap, s), (0,) + start)
    t_first = time.perf_counter() - t0
    t0 = time.perf_counter()
    fresh0 = run_plan(tmap, s)
    t_fresh0 = time.perf_counter() - t0
    agree = math.isclose(first, fresh0.log_objective, rel_tol=1e-12)
    threats, rows, here = [], [], poses[0]
    for _ in range(20):
        ahead = poses[min(20, len(poses) - 1)]
        cell = lat.cells([(layer[ahead[0]], ahead[1], ahead[2])])[0][0]
        threats.append(sraf.Threat((float(cell[0]), float(cell[1])), max(2.0, n / 100), "linear", p_harm=0.9))
        belief = sraf.ThreatMap(base, threats=tuple(threats))
        pose = (layer[here[0]], here[1], here[2])
        t0 = time.perf_counter()
        found = bs.plan(Harm.of(belief, s), pose)
        t_rep = time.perf_counter() - t0
        t0 = time.perf_counter()
        res = run_plan(belief, s.replace(start=here))
        t_fresh = time.perf_counter() - t0
        exact = math.isclose(found[2], res.log_objective, rel_tol=1e-12)
        agree &= exact
        rows.append((t_rep, t_fresh, len(found[0]), exact))
        poses = found[0]
        step = max(1, n // 25)
        here = poses[min(step, len(poses) - 1)]
        poses = poses[min(step, len(poses) - 1):]
    rep = statistics.median(r[0] for r in rows)
    fr = statistics.median(r[1] for r in rows)
    ratio = fr / rep
    slow = [f"{k} ({r[2]} poses to go: {r[1] / r[0]:.1f}x)" for k, r in enumerate(rows) if r[1] / r[0] < 10]
    c = bs.counts
    return dict(case="B18", what=f"{n}x{n}, wedge 5 at 45 deg, continuous: a threat revealed 20 cells ahead, "
                                 "replan repaired vs fresh (median of 20 reveals)",
                sraf_s=rep, other_s=fr, ratio=ratio, target=">= 10x faster, exact", ok=agree and ratio >= 10,
                agree=agree,
                detail=f"first plan: backward {t_first:.2f} s vs fresh {t_fresh0:.2f} s; searches {c['fresh']} fresh, "
                       f"{c['repaired']} repaired ({c['reset']:,} poses reset, {c['popped']:,} popped in all); "
                       f"under 10x: {', '.join(slow) or 'none'}; kept search {bs.nbytes / 2**20:.0f} MiB "
                       f"({lat.n_poses:,} poses)")


def b20(name: str, repeats: int) -> dict:
    """A real benchmark map (issue 21): one robot, harm 0, sraf's least-travel plan vs networkx and skimage MCP.

    The map is a MovingAI ``.map`` of ``examples/movingai/`` (FULL: the largest, battleground, 160 x 160).
    networkx: ``dijkstra_path`` over the 8-connected grid of free cells with octile weights (1, sqrt 2) and
    sraf's corner rule (a diagonal needs both orthogonal neighbours free), the graph built outside the
    timing; its length must be sraf's exactly.  scikit-image ``MCP_Geometric`` (costs 1, obstacles inf) has
    no corner rule: it may cut a corner, so its length is at most sraf's.  The pair: the free cell first in
    row order of the largest component, and the cell farthest from it.
    """
    import math

    import networkx as nx
    from skimage.graph import MCP_Geometric

    from sraf.formats.mapfiles import load_map

    tmap = load_map(ROOT / "examples" / "movingai" / name)
    free = tmap.free
    h, w = free.shape
    t_graph = time.perf_counter()
    g = nx.Graph()
    for r, c in zip(*np.nonzero(free)):
        for dr, dc in ((0, 1), (1, 0), (1, 1), (1, -1)):
            nr, nc = r + dr, c + dc
            if 0 <= nr < h and 0 <= nc < w and free[nr, nc] and (not (dr and dc) or (free[nr, c] and free[r, nc])):
                g.add_edge((int(r), int(c)), (int(nr), int(nc)), weight=math.sqrt(2.0) if dr and dc else 1.0)
    t_graph = time.perf_counter() - t_graph
    start = min(max(nx.connected_components(g), key=len))
    far = nx.single_source_dijkstra_path_length(g, start)
    goal = max(far, key=lambda v: (far[v], v))
    cost = np.where(free, 1.0, np.inf)

    def travel(cells):
        return sum(math.dist(a, b) for a, b in zip(cells, cells[1:]))

    def run_sraf():
        return sraf.plan(tmap, [(0, 0)], start=start, goal=goal, connectivity=8)

    def run_nx():
        return nx.dijkstra_path(g, start, goal)

    def run_mcp():
        m = MCP_Geometric(cost, fully_connected=True)
        costs, _ = m.find_costs([start], [goal])
        return costs[goal], m.traceback(goal)

    sraf.plan(np.zeros((8, 8)), [(0, 0)])  # the compiled tie-breaking kernel, outside the timing
    med, outs = interleaved({"sraf": run_sraf, "networkx": run_nx, "skimage MCP": run_mcp}, repeats)
    res = outs["sraf"]
    ours, theirs = travel([c[0] for c in res.cells]), travel(outs["networkx"])
    mcp_len = float(outs["skimage MCP"][0])
    agree = abs(ours - theirs) < 1e-9 and res.objective == 1.0 and mcp_len <= ours + 1e-9
    return dict(case="B20", what=f"MovingAI {name} ({h}x{w}, {int(free.sum()):,} free): 1 robot, harm 0, vs networkx "
                                 "dijkstra and skimage MCP",
                sraf_s=med["sraf"], other_s=med["networkx"], ratio=med["networkx"] / med["sraf"],
                target="networkx's least length; times side by side", ok=agree, agree=agree,
                detail=f"{start} -> {goal}: sraf {ours:.6f} ({res.steps} moves; weights "
                       f"{res.stats['seconds_weights']:.3g} s, search {res.stats['seconds_search']:.3g} s), networkx "
                       f"{theirs:.6f} in {med['networkx']:.3g} s (graph built in {t_graph:.3g} s, not timed), "
                       f"skimage MCP_Geometric {mcp_len:.6f} in {med['skimage MCP']:.3g} s (cuts corners: "
                       f"{ours - mcp_len:.3f} shorter; {med['skimage MCP'] / med['sraf']:.2f}x sraf's time)")


def _b14_dems(n: int) -> list[tuple[str, np.ndarray, tuple[int, int]]]:
    """B14's DEMs: matplotlib's real one (jacksboro fault, USGS, 3 arc-seconds) and an n x n synthetic one."""
    from matplotlib import cbook

    dem = cbook.get_sample_data("jacksboro_fault_dem.npz")  # an NpzFile already (matplotlib >= 3.8)
    real = np.asarray(dem["elevation"], dtype=np.float64)
    y, x = np.mgrid[0:n, 0:n] / n
    rng = np.random.default_rng(14)
    synthetic = 200 * np.sin(6 * x) * np.cos(5 * y) + 50 * np.sin(23 * x + 3 * y) + rng.normal(0, 1, (n, n))
    return [(f"jacksboro {real.shape[0]}x{real.shape[1]}", real, (real.shape[0] // 2, real.shape[1] // 2)),
            (f"synthetic {n}x{n}", synthetic, (n // 2, n // 2))]


def b14(n: int, repeats: int) -> dict:
    """Terrain visibility of one threat (eye 2 m, target 0.5 m): sraf.visibility vs xarray-spatial's viewshed.

    The two answer different questions on the same grid: sraf's terrain is columns (each cell flat at
    its height over its whole square, docs/model.md section 6.2), exact; xarray-spatial's (after GRASS
    r.viewshed) is the cell centres' heights, a cell in the way counted at the elevation of the
    centre-to-centre line's crossing.  A column hides more than its centre point does: the cells where
    they disagree are counted both ways, and where sraf hides a cell xarray-spatial sees, the column
    that blocks is found (the margin: how far its top stands above the segment, in metres).
    """
    import xarray as xr
    from xrspatial import viewshed

    from sraf.model.terrain import eye_elevation

    rows, total_s, total_o, agree = [], 0.0, 0.0, True
    for name, E, (r, c) in _b14_dems(n):
        t = sraf.Threat((float(r), float(c)), 1e9, line_of_sight=True)
        raster = xr.DataArray(E, dims=["y", "x"], coords={"y": np.arange(E.shape[0], dtype=float),
                                                          "x": np.arange(E.shape[1], dtype=float)})
        sraf.visibility(E[:20, :20], sraf.Threat((5.0, 5.0), 1.0))  # compiled before timing
        small = xr.DataArray(E[:20, :20], dims=["y", "x"], coords={"y": np.arange(20.0), "x": np.arange(20.0)})
        viewshed(small, x=5.0, y=5.0, observer_elev=2.0, target_elev=0.5)
        med, outs = interleaved({"sraf": lambda E=E, t=t: sraf.visibility(E, t, 0.5),
                                 "xrspatial": lambda raster=raster, r=r, c=c: np.asarray(
                                     viewshed(raster, x=float(c), y=float(r), observer_elev=2.0, target_elev=0.5))},
                                repeats)
        ours, theirs = outs["sraf"], outs["xrspatial"] != -1  # INVISIBLE is -1
        only_theirs, only_ours = int((theirs & ~ours).sum()), int((ours & ~theirs).sum())
        z0 = eye_elevation(t, E)
        agree &= bool(ours[r, c]) and bool(theirs[r, c])
        rows.append(f"{name}: sraf {med['sraf'] * 1e3:.0f} ms, xarray-spatial {med['xrspatial'] * 1e3:.0f} ms; "
                    f"seen {int(ours.sum()):,} vs {int(theirs.sum()):,} of {E.size:,}; disagree on "
                    f"{only_theirs + only_ours:,} ({(only_theirs + only_ours) / E.size:.1%}): {only_theirs:,} seen only "
                    f"by xarray-spatial, {only_ours:,} only by sraf{_b14_margins(E, ours, theirs, r, c, z0)}")
        total_s += med["sraf"]
        total_o += med["xrspatial"]
    return dict(case="B14", what="terrain visibility, one threat (eye 2 m, target 0.5 m): sraf.visibility "
                                 "(exact columns) vs xarray-spatial viewshed (cell-centre heights)",
                sraf_s=total_s, other_s=total_o, ratio=total_o / total_s,
                target=f"sraf <= 50 ms on the {n}x{n} DEM; disagreements explained by the rules",
                ok=agree and med["sraf"] <= 0.05, agree=agree, detail="; ".join(rows))


def _b14_margins(E, ours, theirs, r, c, z0) -> str:
    """For cells sraf hides and xarray-spatial sees (a sample): the margin of sraf's first blocking column."""
    from sraf.model.terrain import column_blocks

    hidden = np.argwhere(theirs & ~ours)
    if not len(hidden):
        return ""
    rng = np.random.default_rng(0)
    margins = []
    for tr, tc in hidden[rng.choice(len(hidden), size=min(len(hidden), 200), replace=False)].tolist():
        z1 = E[tr, tc] + 0.5
        best = None
        for q in _cells_between(r, c, tr, tc, E.shape):
            if q != (tr, tc) and column_blocks(float(r), float(c), z0, float(tr), float(tc), z1, q[0], q[1], E[q]):
                # how far the column's top stands above the segment at the column's centre line
                f = _param(r, c, tr, tc, q)
                excess = E[q] - (z0 + f * (z1 - z0))
                best = excess if best is None else max(best, excess)
        if best is not None:
            margins.append(best)
    if not margins:
        return ""
    m = np.array(margins)
    return (f" (of {len(m)} sampled, the blocking column's top stands a median {np.median(m):.2f} m, at most "
            f"{m.max():.2f} m above the centre-to-centre line: a column's square, not its centre)")


def _cells_between(r0, c0, r1, c1, shape):
    """Cells within one of the segment's straight line (a superset of the cells it crosses)."""
    n = int(max(abs(r1 - r0), abs(c1 - c0))) * 2 + 2
    out = set()
    for k in range(n + 1):
        rr, cc = r0 + (r1 - r0) * k / n, c0 + (c1 - c0) * k / n
        for dr in (-1, 0, 1):
            for dc in (-1, 0, 1):
                q = (int(round(rr)) + dr, int(round(cc)) + dc)
                if 0 <= q[0] < shape[0] and 0 <= q[1] < shape[1]:
                    out.add(q)
    return out


def _param(r0, c0, r1, c1, q) -> float:
    """The segment's parameter nearest the centre of cell ``q``."""
    d = np.array([r1 - r0, c1 - c0], float)
    return float(np.clip(np.dot(np.array(q, float) - (r0, c0), d) / np.dot(d, d), 0.0, 1.0))


def _hwm_mb() -> float:
    return next(int(line.split()[1]) for line in open("/proc/self/status") if line.startswith("VmHWM")) / 1024


def b16(n: int, repeats: int) -> dict:
    """k_of_n (k = 2 of 3) against tspr: wedge, rotation 90, a paper-like n x n map with 5 threat sources."""
    harm = sraf.paper_environment(16, size=n, n_threats=5).harm
    kw = dict(formation="wedge", robots=3, rotation_step=90, start="bottom", goal="top")
    for team, k in (("tspr", None), ("k_of_n", 2)):
        sraf.plan(harm[:20, :20], team=team, k=k, **kw)  # compiled first
    med, outs = interleaved({"tspr": lambda: sraf.plan(harm, **kw),
                             "k_of_n": lambda: sraf.plan(harm, team="k_of_n", k=2, **kw),
                             "k_of_n eps 0.01": lambda: sraf.plan(harm, team="k_of_n", k=2, tolerance=0.01, **kw)},
                            repeats)
    exact, loose = med["k_of_n"] / med["tspr"], med["k_of_n eps 0.01"] / med["tspr"]
    st, sl = outs["k_of_n"].stats, outs["k_of_n eps 0.01"].stats
    agree = (outs["k_of_n"].log_objective >= outs["tspr"].log_objective - 1e-9
             and sl and outs["k_of_n eps 0.01"].log_objective >= outs["k_of_n"].log_objective - 0.01)
    return dict(case="B16", what=f"{n}x{n} k_of_n k=2 of 3 vs tspr, wedge rot 90", sraf_s=med["k_of_n"],
                other_s=med["tspr"], ratio=exact, target="<= 20x exact, <= 5x with tolerance 0.01",
                ok=bool(agree and exact <= 20 and loose <= 5), agree=bool(agree),
                detail=(f"exact {exact:.2f}x ({st['labels_per_pose']} labels kept a pose, {st['labels_made']:,} made, "
                        f"bounds {st['seconds_bounds']:.2f} s + search {st['seconds_search']:.2f} s); tolerance 0.01 "
                        f"{loose:.2f}x ({med['k_of_n eps 0.01']:.2f} s, {sl['labels_per_pose']} a pose); "
                        f"objective k_of_n {outs['k_of_n'].objective:.4g} vs tspr {outs['tspr'].objective:.4g}; "
                        f"peak RSS {_hwm_mb():.0f} MB"))


def b17(n: int, repeats: int) -> dict:
    """per_threat with 8 threat sources against per_cell: tspr, discrete, n x n."""
    from sraf.model.maps import Threat

    rng = np.random.default_rng(17)
    harm = rng.uniform(0.0, 0.02, (n, n))
    threats = [Threat((float(rng.uniform(0, n)), float(rng.uniform(0, n))), float(rng.uniform(n / 12, n / 5)),
                      str(rng.choice(["linear", "gaussian"])), p_exist=float(rng.uniform(0.3, 0.9)),
                      p_harm=float(rng.uniform(0.3, 0.9))) for _ in range(8)]
    kw = dict(formation="column", robots=3, start="bottom", goal="top", threats=threats)
    for e in ("per_cell", "per_threat"):
        sraf.plan(harm[:20, :20], existence=e, **dict(kw, threats=threats[:2]))
    med, outs = interleaved({"per_cell": lambda: sraf.plan(harm, **kw),
                             "per_threat": lambda: sraf.plan(harm, existence="per_threat", **kw)}, repeats)
    ratio = med["per_threat"] / med["per_cell"]
    st = outs["per_threat"].stats
    agree = outs["per_threat"].log_objective >= outs["per_cell"].log_objective - 1e-9
    return dict(case="B17", what=f"{n}x{n} per_threat 8 threats vs per_cell, tspr discrete", sraf_s=med["per_threat"],
                other_s=med["per_cell"], ratio=ratio, target="<= 10x", ok=bool(agree and ratio <= 10),
                agree=bool(agree),
                detail=(f"{st['coordinates']} coordinates, {st['labels_per_pose']} labels kept a pose "
                        f"({st['labels_made']:,} made), bounds {st['seconds_bounds']:.2f} s + search "
                        f"{st['seconds_search']:.2f} s; objective {outs['per_threat'].objective:.4g} per threat vs "
                        f"{outs['per_cell'].objective:.4g} per cell; peak RSS {_hwm_mb():.0f} MB"))


def write_harm_tif(path: Path, n: int, seed: int = 21, block: int = 512) -> None:
    """A seeded n x n harm GeoTIFF (float32, uniform in [0, 0.5), tiled 512 x 512, deflate), written band by band.

    North-up 10 m cells in UTM 33N: the pixels are made and written one band of ``block`` rows at a
    time, so the bench never holds the whole raster to write it.
    """
    import rasterio
    from rasterio.transform import Affine

    rng = np.random.default_rng(seed)
    with rasterio.open(path, "w", driver="GTiff", height=n, width=n, count=1, dtype="float32", crs="EPSG:32633",
                       transform=Affine(10.0, 0.0, 500000.0, 0.0, -10.0, 5000000.0 + 10.0 * n), tiled=True,
                       blockxsize=block, blockysize=block, compress="deflate") as dst:
        for r0 in range(0, n, block):
            rows = min(block, n - r0)
            dst.write(rng.uniform(0.0, 0.5, (rows, n)).astype(np.float32), 1, window=((r0, r0 + rows), (0, n)))


#: B21's child: read a harm GeoTIFF and plan one robot on it (discrete), bottom to top; its time and peak RSS
B21_CHILD = """
import json, resource, sys, time
import numpy as np
import sraf
from sraf.budget import estimate
from sraf.formats.raster import read_raster_map
sraf.plan(np.full((8, 8), 0.1), "column", robots=1, start="bottom", goal="top")  # kernels loaded before timing
import pyproj, rasterio  # their libraries mapped before the address space is measured
base = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
vm = next(int(x.split()[1]) for x in open("/proc/self/status") if x.startswith("VmSize:"))  # kB
t = time.perf_counter()
m = read_raster_map(sys.argv[1])
t_read = time.perf_counter() - t
rss_read = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
res = sraf.plan(m, "column", robots=1, start="bottom", goal="top")
total = time.perf_counter() - t
est = estimate(m.shape, sraf.PlanSettings.build("column", robots=1))  # ties ranked on every map (Pipeline.ties)
print(json.dumps({"seconds": total, "read": t_read, "rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
                  "rss_read_mb": rss_read / 1024, "base_mb": base / 1024, "vm_mb": vm / 1024, "estimate_mb": est.bytes / 2**20,
                  "log_objective": res.log_objective, "weights": res.stats["seconds_weights"],
                  "search": res.stats["seconds_search"]}))
"""


def _b21_child(path: Path) -> dict:
    proc = subprocess.run([sys.executable, "-c", B21_CHILD, str(path)], capture_output=True, text=True)
    if proc.returncode != 0:
        raise RuntimeError(proc.stderr)
    return json.loads(proc.stdout.strip().splitlines()[-1])


def _b21_refusal(path: Path, limit: int) -> tuple[float, int, str]:
    """``sraf plan --map path`` (one robot) under an address-space limit of ``limit`` bytes: seconds, exit code, line."""
    def cap():
        resource.setrlimit(resource.RLIMIT_AS, (limit, limit))

    argv = [sys.executable, "-m", "sraf.cli", "plan", "--map", str(path), "--formation", "column", "--robots", "1",
            "--quiet"]
    t, proc = timed(lambda: subprocess.run(argv, capture_output=True, text=True, preexec_fn=cap))
    return t, proc.returncode, (proc.stderr.strip().splitlines() or [""])[-1]


def b21(sizes: tuple[int, int], repeats: int) -> dict:
    """Scale (issue 21, item 7; the issue calls it B12): one robot, discrete, on an n x n harm GeoTIFF, read included.

    Each size runs in a fresh process (peak RSS: ``ru_maxrss``), its raster written by the bench
    into a temporary directory (:func:`write_harm_tif`, seeded).  The large plan's time per cell
    against the small one's (linear growth: <= 1.5x), its peak (<= 4 GiB) against
    :func:`sraf.budget.estimate`, and the same command refused up front under an address-space
    limit the budget says no to (``RLIMIT_AS``: the refusal's seconds and its one line).
    """
    big, small = sizes
    with tempfile.TemporaryDirectory() as tmp:
        paths = {n: Path(tmp) / f"harm{n}.tif" for n in (big, small)}
        for n, path in paths.items():
            write_harm_tif(path, n)
        _b21_child(paths[small])  # the kernels compiled and cached before timing
        runs = {n: _b21_child(paths[n]) for n in (small, big)}
        # the process's own address space (interpreter, numpy, numba's kernels) plus half the plan's estimate;
        # only where the plan dwarfs the interpreter: at a quick size (a few MiB) the limit is the command's own
        # imports, which die before sraf can refuse anything (tests/test_geo.py refuses 10^9 cells under a limit)
        limit = int((runs[big]["vm_mb"] + runs[big]["estimate_mb"] / 2) * 2**20)
        tried = runs[big]["estimate_mb"] >= 1024
        t_ref, code, line = _b21_refusal(paths[big], limit) if tried else (0.0, None, "not tried (estimate < 1 GiB)")
    per = {n: runs[n]["seconds"] / n ** 2 for n in runs}
    growth = per[big] / per[small]
    peak = runs[big]["rss_mb"]
    refused = not tried or (code == 2 and "memory is available" in line)
    agree = all(np.isfinite(r["log_objective"]) for r in runs.values()) and refused
    ok = agree and growth <= 1.5 and (big < 10_000 or peak <= 4096)
    b, s = runs[big], runs[small]
    return dict(case="B21", what=f"scale: 1 robot, discrete, {big}x{big} harm GeoTIFF ({big * big:,} cells, tiled, "
                                 f"deflate) vs {small}x{small}, read included",
                sraf_s=b["seconds"], other_s=s["seconds"], ratio=growth,
                target="peak <= 4 GiB; time per cell <= 1.5x the small raster's; refused up front when it cannot fit",
                ok=ok, agree=agree,
                detail=f"{big}^2: {b['seconds']:.1f} s (read {b['read']:.1f} s, weights {b['weights']:.1f} s, "
                       f"search {b['search']:.1f} s), {per[big] * 1e9:.0f} ns per cell, peak RSS {peak:.0f} MiB "
                       f"(read {b['rss_read_mb']:.0f} MiB, process before {b['base_mb']:.0f} MiB; budget estimate "
                       f"{b['estimate_mb']:.0f} MiB); {small}^2: {s['seconds']:.2f} s, {per[small] * 1e9:.0f} ns per "
                       f"cell, peak {s['rss_mb']:.0f} MiB; time per cell {growth:.2f}x; under RLIMIT_AS "
                       f"{limit / 2**30:.1f} GiB refused in {t_ref:.2f} s, exit {code}: {line[:200]}")


def b13_world(n: int, n_threats: int = 10, seed: int = 13):
    """B13's world: an n x n DEM (hills of 200 m and 50 m, noise of 1 m), harm uniform in [0, 0.05), and
    ``n_threats`` terrain line-of-sight threats (eye 2 m above the ground, range n / 5, weight 0.5), seeded."""
    rng = np.random.default_rng(seed)
    y, x = np.mgrid[0:n, 0:n] / n
    dem = 200 * np.sin(6 * x) * np.cos(5 * y) + 50 * np.sin(23 * x + 3 * y) + rng.normal(0, 1, (n, n))
    del x, y
    harm = rng.uniform(0.0, 0.05, (n, n))
    threats = [sraf.Threat((float(r), float(c)), n / 5, p_harm=0.5, line_of_sight=True)
               for r, c in rng.integers(n // 10, n - n // 10, (n_threats, 2)).tolist()]
    return harm, dem, threats


#: B13's team: a 3-robot wedge turning by 45 degrees (8 layers), discrete
B13_SETTINGS = dict(formation="wedge", robots=3, rotation_step=45, start="bottom", goal="top")

B13_CHILD = """
import json, resource, sys, time
import numpy as np
import sraf
sys.path.insert(0, sys.argv[2])
from run import B13_SETTINGS, b13_world
n = int(sys.argv[1])
h, e, th = b13_world(20, 2)
sraf.plan(h, **B13_SETTINGS, threats=th, elevation=e)  # kernels loaded before timing
harm, dem, threats = b13_world(n)
t = time.perf_counter()
res = sraf.plan(harm, **B13_SETTINGS, threats=threats, elevation=dem)
total = time.perf_counter() - t
st = res.stats
est = sraf.budget.estimate((n, n), sraf.PlanSettings.build("wedge", robots=3, rotation_step=45), threats=threats)
print(json.dumps({"seconds": total, "rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
                  "estimate_mb": est.bytes / 2**20,
                  "weights": st["seconds_weights"], "search": st["seconds_search"], "poses": st["poses"],
                  "log_objective": res.log_objective, "steps": res.steps,
                  "phases": {k: v for k, v in st.items() if k.startswith("seconds_")}}))
"""


def b13(n: int, repeats: int) -> dict:
    """A 3-robot wedge at 45 degrees on an n x n DEM with 10 terrain line-of-sight threats: time and peak RSS, apart.

    One fresh process (peak RSS: ``ru_maxrss``); the weights' time includes every threat's exact
    terrain visibility (docs/model.md section 6.2), the search's the 8-layer lattice's Dijkstra.
    """
    proc = subprocess.run([sys.executable, "-c", B13_CHILD, str(n), str(HERE)], capture_output=True, text=True)
    if proc.returncode != 0:
        raise RuntimeError(proc.stderr)
    out = json.loads(proc.stdout.strip().splitlines()[-1])
    agree = bool(np.isfinite(out["log_objective"]))
    phases = ", ".join(f"{k[8:]} {v:.3g} s" for k, v in out["phases"].items() if v)
    return dict(case="B13", what=f"wedge 3 at 45 deg, discrete, {n}x{n} DEM, 10 terrain line-of-sight threats",
                sraf_s=out["seconds"], other_s=None, ratio=None, target="report time and memory, weights and search apart",
                ok=agree, agree=agree,
                detail=f"{out['poses']:,} poses: weights (with the visibility) {out['weights']:.1f} s, search "
                       f"{out['search']:.1f} s, total {out['seconds']:.1f} s; peak RSS {out['rss_mb']:.0f} MiB (budget estimate "
                       f"{out['estimate_mb']:.0f} MiB); "
                       f"{out['steps']} moves, ln TSC {out['log_objective']:.4f} (phases: {phases})")


def b15(n: int, repeats: int) -> dict:
    """One robot on an n x n harm raster: sraf's plan vs xarray-spatial's ``cost_distance`` and skimage ``MCP_Geometric``.

    The same raster and the same cost, ``-ln(1 - harm)`` per cell, side by side in one run, from
    the bottom row's middle cell to the top row's.  The models differ: sraf's discrete plan sums
    the cost of every cell entered (the start's too, docs/model.md section 5.2); ``MCP_Geometric``
    and ``cost_distance`` weight each edge by its length times the mean of its two cells' costs.
    Each competitor computes the whole accumulated-cost surface (``cost_distance`` has no goal)
    and ``MCP_Geometric`` traces the path; sraf stops at the goal.  Agreement: the competitors'
    path, scored by sraf's rule, is never safer than sraf's optimum.
    """
    import xarray as xr
    from skimage.graph import MCP_Geometric
    from xrspatial import cost_distance

    harm = random_harm(n, seed=15)
    cost = -np.log1p(-harm)
    start, goal = (n - 1, n // 2), (0, n // 2)
    coords = {"y": np.arange(n, dtype=float), "x": np.arange(n, dtype=float)}
    source = np.zeros((n, n))
    source[start] = 1.0
    src_da, fric_da = xr.DataArray(source, dims=["y", "x"], coords=coords), xr.DataArray(cost, dims=["y", "x"],
                                                                                           coords=coords)
    small = xr.DataArray(np.ones((8, 8)), dims=["y", "x"], coords={"y": np.arange(8.0), "x": np.arange(8.0)})
    cost_distance(small, small)  # compiled before timing
    sraf.plan(harm[:8, :8], "column", robots=1, start=(7, 4), goal=(0, 4))

    def run_mcp():
        m = MCP_Geometric(cost, fully_connected=True)
        m.find_costs([start], [goal])
        return m.traceback(goal)

    med, outs = interleaved({
        "sraf": lambda: sraf.plan(harm, "column", robots=1, start=start, goal=goal),
        "cost_distance": lambda: np.asarray(cost_distance(src_da, fric_da)),
        "MCP_Geometric": run_mcp}, repeats)
    res = outs["sraf"]
    ours = -res.log_objective
    mcp_path = outs["MCP_Geometric"]
    theirs = float(sum(cost[r, c] for r, c in mcp_path))
    agree = bool(np.isfinite(ours) and ours <= theirs + 1e-9 * max(1.0, theirs)
                 and np.isfinite(outs["cost_distance"][goal]))
    r_cd, r_mcp = med["cost_distance"] / med["sraf"], med["MCP_Geometric"] / med["sraf"]
    return dict(case="B15", what=f"1 robot, {n}x{n} harm raster, cost -ln(1-harm): sraf vs xarray-spatial "
                                 "cost_distance and skimage MCP_Geometric",
                sraf_s=med["sraf"], other_s=min(med["cost_distance"], med["MCP_Geometric"]),
                ratio=min(r_cd, r_mcp), target="sraf faster than both", ok=agree and min(r_cd, r_mcp) > 1.0,
                agree=agree,
                detail=f"sraf {med['sraf']:.3g} s (its last run: weights {res.stats['seconds_weights']:.3g} s, search "
                       f"{res.stats['seconds_search']:.3g} s), cost_distance {med['cost_distance']:.3g} s "
                       f"({r_cd:.2f}x sraf), MCP_Geometric {med['MCP_Geometric']:.3g} s ({r_mcp:.2f}x sraf); "
                       f"sraf's path costs {ours:.4f}, MCP_Geometric's path scored by sraf's rule {theirs:.4f}")


CASES = {"B1": b1, "B1b": b1b, "B1z": b1z, "B1p": b1p, "B1r": b1r,
         "B2": b2, "B3": b3, "B4": b4, "B5": b5, "B7": b7, "B7b": b7b, "B8": b8,
         "B9": b9, "B9b": b9b,
         "B9c": b9c, "B10": b10, "B11": b11, "B12": b12, "B16": b16, "B17": b17, "B14": b14, "B18": b18, "B19": b19,
         "B20": b20, "B13": b13, "B15": b15, "B21": b21}
# B1 with a few harm-free cells: B1's sizes
FULL["B16"], QUICK["B16"], FULL["B17"], QUICK["B17"] = 200, 40, 500, 60
FULL["B1z"], QUICK["B1z"] = FULL["B1"], QUICK["B1"]
FULL["B1b"], QUICK["B1b"] = FULL["B1"], QUICK["B1"]
FULL["B1p"], QUICK["B1p"] = FULL["B1"], QUICK["B1"]
FULL["B1r"], QUICK["B1r"] = FULL["B1"], QUICK["B1"]
FULL["B20"], QUICK["B20"] = "battleground.map", "den201d-small.map"


def machine() -> dict:
    import numba

    cpu = next((line.split(":", 1)[1].strip() for line in Path("/proc/cpuinfo").read_text().splitlines()
                if line.startswith("model name")), platform.processor()) if Path("/proc/cpuinfo").exists() else ""
    versions = {"python": platform.python_version(), "sraf": sraf.__version__, "numpy": np.__version__,
                "numba": numba.__version__}
    for mod, dist in (("skimage", "scikit-image"), ("networkx", "networkx"), ("pyastar2d", "pyastar2d")):
        try:
            versions[mod] = importlib.metadata.version(dist)
        except importlib.metadata.PackageNotFoundError:
            pass
    return {"date": datetime.date.today().isoformat(), "cpu": cpu, "cores": os.cpu_count(),
            "memory_gb": round(os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES") / 2**30, 1), **versions}


def fmt(x) -> str:
    return "" if x is None else f"{x:.3g}"


def table(rows: list[dict]) -> str:
    head = "| case | what | sraf (s) | other (s) | ratio | target | met | detail |\n|---|---|---|---|---|---|---|---|\n"
    return head + "".join(
        f"| {r['case']} | {r['what']} | {fmt(r['sraf_s'])} | {fmt(r['other_s'])} | {fmt(r['ratio'])} | {r['target']} | "
        f"{'yes' if r['ok'] else 'NO'} | {r['detail']} |\n" for r in rows)


#: the hand-written part of RESULTS.md, kept when the table is rewritten: what each optimisation bought
LOG_HEADING = "## Optimisation log"


def _kept_log(path: Path) -> str:
    """The optimisation log of an existing RESULTS.md (from its heading on), or nothing."""
    text = path.read_text() if path.exists() else ""
    at = text.find("\n" + LOG_HEADING)
    return "" if at < 0 else "\n" + text[at:].lstrip("\n")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("cases", nargs="*", default=list(CASES), help="B1 ... B11 (default all)")
    ap.add_argument("--quick", action="store_true", help="small sizes, no RESULTS.md")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--out", type=Path, default=HERE / "RESULTS.md")
    args = ap.parse_args(argv)
    sizes = QUICK if args.quick else FULL
    rows = []
    for name in args.cases:
        row = CASES[name](sizes.get(name), args.repeats)
        rows.append(row)
        print(f"{row['case']}: {row['detail']} -> {'met' if row['ok'] else 'MISSED'} ({row['target']})", flush=True)
    text = table(rows)
    print(text)
    if not args.quick:
        info = machine()
        head = ("# Benchmark results\n\nMeasured by `python bench/run.py` (median of "
                f"{args.repeats}, competitors interleaved in one process); the targets are issue 14's.\n\n"
                + "\n".join(f"- {k}: {v}" for k, v in info.items()) + "\n\n")
        args.out.write_text(head + text + _kept_log(args.out))
    return 0 if all(r["agree"] for r in rows) else 1


if __name__ == "__main__":
    sys.exit(main())
