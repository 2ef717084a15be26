"""The real MovingAI benchmark maps against an independent reference (issue 21, item 4).

The reference here shares no code with sraf: its own reading of a ``.map`` (HOG2's rules), a
plain Dijkstra over the 8-connected grid with octile costs (1 straight, sqrt(2) diagonal) and
sraf's rule that a robot never cuts an obstacle's corner (docs/model.md §1: no robot may stand
on an obstacle or sweep across one, and a unit square moving diagonally sweeps both cells beside
its diagonal, so a diagonal move needs both orthogonal neighbours free).  With harm 0 every path
is equally safe and sraf's tie-break picks the least travel (docs/model.md §1), so sraf's
one-robot plan must have exactly the reference's least octile length.

The ``.scen`` files the tests use are made by this reference (``write_scen`` below), seeded:
they are not the benchmark's official files (whose optimal lengths assume the rules of the
maps' own games, corner cutting on the ``octile-corner`` maps among them).  Run as a script to
write one:

    python tests/test_movingai_reference.py examples/movingai/den201d-small.map 20 0 > examples/movingai/den201d-small.map.scen
"""

from __future__ import annotations

import heapq
import math
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT / "examples" / "movingai"
MAPS = ("battleground.map", "bootybay.map", "den201d-small.map")
SQRT2 = math.sqrt(2.0)


# ----------------------------------------------------------------------------- the reference


def reference_free(path: Path) -> list[list[bool]]:
    """Passable cells of a MovingAI map as HOG2 reads it: ``.``, ``G``, ``S`` (any case) free, the rest not.

    ``type octile-corner``: H lines of corner heights, then H lines of cells; tile (r, c) is cell
    (r, c) for r < H - 1, c < W - 1.
    """
    lines = Path(path).read_text().splitlines()
    kind = lines[0].split()[1]
    h, w = int(lines[1].split()[1]), int(lines[2].split()[1])
    assert lines[3] == "map"
    cells = lines[4 + h: 4 + 2 * h] if kind == "octile-corner" else lines[4: 4 + h]
    if kind == "octile-corner":
        cells = [row[: w - 1] for row in cells[: h - 1]]
    return [[ch.upper() in ".GS" for ch in row] for row in cells]


def octile_distances(free: list[list[bool]], start: tuple[int, int]) -> dict[tuple[int, int], float]:
    """Least octile length from ``start`` to every reachable cell, never cutting a blocked corner."""
    h, w = len(free), len(free[0])
    dist = {start: 0.0}
    heap = [(0.0, start)]
    done = set()
    while heap:
        d, (r, c) = heapq.heappop(heap)
        if (r, c) in done:
            continue
        done.add((r, c))
        for dr in (-1, 0, 1):
            for dc in (-1, 0, 1):
                if dr == dc == 0:
                    continue
                nr, nc = r + dr, c + dc
                if not (0 <= nr < h and 0 <= nc < w and free[nr][nc]):
                    continue
                if dr and dc and not (free[r + dr][c] and free[r][c + dc]):
                    continue  # the corner rule
                nd = d + (SQRT2 if dr and dc else 1.0)
                if nd < dist.get((nr, nc), math.inf):
                    dist[nr, nc] = nd
                    heapq.heappush(heap, (nd, (nr, nc)))
    return dist


def seeded_pairs(free, n: int, seed: int) -> list[tuple[tuple[int, int], tuple[int, int], float]]:
    """``n`` (start, goal, least length) pairs: starts drawn among free cells, goals among those they reach."""
    rng = np.random.default_rng(seed)
    cells = [(r, c) for r, row in enumerate(free) for c, ok in enumerate(row) if ok]
    out = []
    while len(out) < n:
        start = cells[rng.integers(len(cells))]
        dist = octile_distances(free, start)
        reach = sorted(dist)
        if len(reach) < 2:
            continue
        goal = reach[rng.integers(len(reach))]
        if goal != start:
            out.append((start, goal, dist[goal]))
    return out


def scen_text(map_name: str, free, pairs) -> str:
    """A ``version 1`` .scen of ``pairs`` (x = column, y = row; bucket = floor(length / 4); 17 digits)."""
    h, w = len(free), len(free[0])
    rows = [f"{int(length // 4)}\t{map_name}\t{w}\t{h}\t{sc}\t{sr}\t{gc}\t{gr}\t{length!r}"
            for (sr, sc), (gr, gc), length in pairs]
    return "version 1\n" + "\n".join(rows) + "\n"


# ----------------------------------------------------------------------------- sraf


def travel(cells) -> float:
    """Length of one robot's path through cell centres."""
    return sum(math.hypot(b[0][0] - a[0][0], b[0][1] - a[0][1]) for a, b in zip(cells, cells[1:]))


def test_reference_never_cuts_a_corner():
    # from (1, 0) to (0, 1): the diagonal passes the corner of the obstacle at (0, 0)
    free = [[False, True], [True, True]]
    assert octile_distances(free, (1, 0))[0, 1] == 2.0
    free = [[True, True], [True, True]]
    assert octile_distances(free, (1, 0))[0, 1] == SQRT2
    free = [[False, True], [True, False]]
    assert (0, 1) not in octile_distances(free, (1, 0))


def test_sraf_never_cuts_a_corner_either():
    import sraf

    obstacles = np.array([[True, False], [False, False]])
    res = sraf.plan(np.zeros((2, 2)), [(0, 0)], obstacles=obstacles, start=(1, 0), goal=(0, 1), connectivity=8)
    assert travel(res.cells) == 2.0
    with pytest.raises(sraf.NoPathError):
        sraf.plan(np.zeros((2, 2)), [(0, 0)], obstacles=np.array([[True, False], [False, True]]), start=(1, 0),
                  goal=(0, 1), connectivity=8)


@pytest.mark.parametrize("name", MAPS)
def test_sraf_reads_the_map_as_the_reference_does(name):
    from sraf.formats.mapfiles import load_map

    m = load_map(DATA / name)
    assert m.free.tolist() == reference_free(DATA / name)
    assert not m.harm.any()


@pytest.mark.parametrize("name", MAPS)
def test_least_travel_plan_has_the_reference_length_on_a_real_map(name, tmp_path):
    """20 seeded start/goal pairs a map: sraf's harm-0 plan is exactly the reference's least length.

    The pairs go through a .scen written by the reference and read by sraf's reader, so its
    lengths are what is compared.
    """
    import sraf
    from sraf.formats.mapfiles import load_map
    from sraf.formats.movingai import read_scen

    free = reference_free(DATA / name)
    pairs = seeded_pairs(free, 20, seed=21)
    scen = tmp_path / f"{name}.scen"
    scen.write_text(scen_text(name, free, pairs))
    tmap = load_map(DATA / name)
    read = read_scen(scen)
    assert [(p.start, p.goal) for p in read] == [(s, g) for s, g, _ in pairs]
    lengths = []
    for p in read:
        res = sraf.plan(tmap, [(0, 0)], start=p.start, goal=p.goal, connectivity=8)
        assert res.objective == 1.0
        assert res.cells[0][0] == p.start and res.cells[-1][0] == p.goal
        for (a,), (b,) in zip(res.cells, res.cells[1:]):  # each move a unit step on free cells, no corner cut
            dr, dc = b[0] - a[0], b[1] - a[1]
            assert max(abs(dr), abs(dc)) == 1 and tmap.free[b]
            assert not (dr and dc) or (tmap.free[a[0] + dr, a[1]] and tmap.free[a[0], a[1] + dc])
        lengths.append(travel(res.cells))
    # a + b sqrt(2) with a, b < 1000 differ by at least 3e-4 between distinct (a, b): 1e-9 tells them apart
    assert np.allclose(lengths, [p.optimal for p in read], rtol=0, atol=1e-9), \
        [(p.row, lengths[p.row], p.optimal) for p in read if abs(lengths[p.row] - p.optimal) > 1e-9]
    assert max(lengths) > 0.25 * max(len(free), len(free[0]))  # not only neighbouring cells


def test_example_scen_is_what_the_reference_writes():
    """examples/movingai/den201d-small.map.scen (the docs' sweep) is this reference's, seed 0, 20 pairs."""
    free = reference_free(DATA / "den201d-small.map")
    text = scen_text("den201d-small.map", free, seeded_pairs(free, 20, seed=0))
    assert (ROOT / "examples" / "movingai" / "den201d-small.map.scen").read_text() == text


if __name__ == "__main__":
    map_path, n, seed = Path(sys.argv[1]), int(sys.argv[2]), int(sys.argv[3])
    grid = reference_free(map_path)
    sys.stdout.write(scen_text(map_path.name, grid, seeded_pairs(grid, n, seed)))
