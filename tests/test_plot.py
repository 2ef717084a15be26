"""Pictures and animations of plans: colours at known cells, frame counts, survival so far, atomic files."""

from __future__ import annotations

import html
import io
import math
import sys
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

import sraf
from sraf.cli import main
from sraf.numbers import fmt_prob
from sraf.plot.plans import (
    HARM_CMAP,
    PlotError,
    animate_plan,
    plot_plans,
    save_plan_figure,
    step_log_survival,
    survival_so_far,
)
from sraf.plot.style import map_index, path_offsets, robot_color
from sraf.search.ranking import solve_scenario

ROOT = Path(__file__).resolve().parent.parent

LIGHT_BLUE = (173, 216, 230)  # matplotlib's "lightblue", the paper's harm-0 colour


def corridor_map():
    """7x5: a harm-free corridor in column 2, harm 0.5 elsewhere, a black cell, a light-blue cell, an obstacle."""
    harm = np.full((7, 5), 0.5)
    harm[:, 2] = 0.0
    harm[1, 4] = 1.0
    harm[5, 0] = 0.0
    obstacles = np.zeros((7, 5), dtype=bool)
    obstacles[3, 4] = True
    return sraf.ThreatMap(harm, obstacles, name="corridor")


@pytest.fixture(scope="module")
def corridor():
    tmap = corridor_map()
    return tmap, sraf.plan(tmap, "column", robots=2, start="bottom", goal="top")


def load(path) -> Image.Image:
    """An image read fully into memory (no file handle left open)."""
    with open(path, "rb") as fh:
        return Image.open(io.BytesIO(fh.read()))


def rgb_at(img: Image.Image, fig, ax, r: float, c: float) -> tuple[int, int, int]:
    """The pixel of the saved image at data point (x = c, y = r)."""
    scale = img.width / fig.bbox.width
    x, y = ax.transData.transform((c, r))
    return img.convert("RGB").getpixel((int(round(x * scale)), int(round(img.height - y * scale))))


def close(rgb, ref, tol=12):
    return all(abs(a - b) <= tol for a, b in zip(rgb, ref))


def test_colormap_runs_from_light_blue_to_black():
    lo = tuple(round(255 * v) for v in HARM_CMAP(0.0)[:3])
    hi = tuple(round(255 * v) for v in HARM_CMAP(1.0)[:3])
    assert close(lo, LIGHT_BLUE, 1) and hi == (0, 0, 0)
    # linear from light blue to black: half way is half the light blue (to the colormap's 256-entry resolution)
    assert HARM_CMAP(0.5)[:3] == pytest.approx([v / 255 / 2 for v in LIGHT_BLUE], abs=0.005)


def test_png_colours_at_known_cells(tmp_path, corridor):
    tmap, res = corridor
    assert [c for _, _, c in res.poses] == [2] * len(res.poses)  # the plan runs up the corridor
    out = tmp_path / "plan.png"
    fig = save_plan_figure(res, tmap, out)
    img = load(out)
    assert img.format == "PNG"
    ax = fig.axes[0]
    assert close(rgb_at(img, fig, ax, 5, 0), LIGHT_BLUE)  # harm 0, off the path
    assert max(rgb_at(img, fig, ax, 1, 4)) < 20  # harm 1: black
    half = rgb_at(img, fig, ax, 2, 0)  # harm 0.5: between, and bluish (not grey)
    assert 60 < half[2] < 150 and half[2] > half[0] + 15
    # row 3 is on both robots' paths; robot 1 is drawn after robot 0, so its colour is on top
    # each robot's line is drawn a little apart (path_offsets): both colours are on row 3, each on its own line
    off = path_offsets(2)
    assert close(rgb_at(img, fig, ax, 3 + off[1, 0], 2 + off[1, 1]), hex_rgb(robot_color(1)), 20)
    assert close(rgb_at(img, fig, ax, 3 + off[0, 0], 2 + off[0, 1]), hex_rgb(robot_color(0)), 20)
    # only robot 0 goes above row 1
    assert close(rgb_at(img, fig, ax, 0.5 + off[0, 0], 2 + off[0, 1]), hex_rgb(robot_color(0)), 20)
    # the obstacle is grey (neutral), sampled over its interior to average the hatching
    px = [rgb_at(img, fig, ax, 3 + dr, 4 + dc) for dr in (-0.3, 0, 0.3) for dc in (-0.3, 0, 0.3)]
    mean = np.mean(px, axis=0)
    assert mean.max() - mean.min() < 15 and 50 < mean.mean() < 170
    title = ax.get_title()
    assert "column" in title and "tspr" in title and "pts" in title and "discrete model" in title
    assert res.objective == 1.0 and "objective 1, team survival 1" in title  # the corridor is harm-free
    assert len(fig.axes) == 1 and len(ax.child_axes) == 1  # the map, its colorbar inset beside it


def hex_rgb(color: str) -> tuple[int, int, int]:
    return tuple(int(color[i:i + 2], 16) for i in (1, 3, 5))


def test_title_shows_the_objective_and_team_survival_and_its_log_where_it_underflows():
    from sraf.plot.plans import plot_plan
    harm = np.array([[0.1], [0.2], [0.3], [0.4]])
    res = sraf.plan(harm, "column", robots=2, start="bottom", goal="top", path="pmm")
    # poses' survivabilities: 0.7 * 0.6, 0.8 * 0.7, 0.9 * 0.8; pmm = the weakest 0.42, team = their product
    title = plot_plan(res, harm).get_title()
    assert title.splitlines()[1] == "discrete model: objective 0.42, team survival 0.169344"
    # 400 cells of harm 0.9: 0.1 ** 400 underflows to 0.0, its log is 400 * ln 0.1 = -921.03...
    long = sraf.plan(np.full((400, 1), 0.9), "column", robots=1, start="bottom", goal="top")
    assert long.objective == 0.0
    title = plot_plan(long, np.full((400, 1), 0.9)).get_title().replace("\n", " ")  # lines wrapped to the figure
    assert title.endswith("objective exp(-921), team survival exp(-921)")


def test_footprints_at_start_goal_and_between(corridor):
    from sraf.plot.plans import plot_plan
    tmap, res = corridor
    ax = plot_plan(res, tmap, footprints=2)
    squares = [p for p in ax.patches if type(p).__name__ == "Rectangle" and p.get_width() == 1]
    # squares: 2 robots x (start + goal + 2 en route); steps 0, 2, 3, 5 of the 6 poses (evenly spaced, rounded)
    assert len(squares) == 2 * 4
    drawn = {(round(p.get_y() + 0.5), round(p.get_x() + 0.5)) for p in squares}
    assert drawn == {tuple(res.cells[t][i]) for t in (0, 2, 3, 5) for i in range(2)}


@pytest.mark.parametrize("ext, magic", [(".svg", b"<?xml"), (".pdf", b"%PDF"), (".png", b"\x89PNG")])
def test_formats_by_extension_and_same_bytes(tmp_path, corridor, ext, magic):
    tmap, res = corridor
    a, b = tmp_path / f"a{ext}", tmp_path / f"b{ext}"
    save_plan_figure(res, tmap, a)
    save_plan_figure(res, tmap, b)
    assert a.read_bytes().startswith(magic)
    assert a.read_bytes() == b.read_bytes()


def test_unknown_extension_and_missing_directory_write_nothing(tmp_path, corridor):
    tmap, res = corridor
    with pytest.raises(PlotError, match=r"\.jpg"):
        save_plan_figure(res, tmap, tmp_path / "x.jpg")
    with pytest.raises(PlotError, match="does not exist"):
        save_plan_figure(res, tmap, tmp_path / "no" / "x.png")
    with pytest.raises(PlotError, match=r"\.gif"):
        animate_plan(res, tmap, tmp_path / "x.mp4")
    assert list(tmp_path.iterdir()) == []


def test_failed_write_leaves_no_file(tmp_path, corridor, monkeypatch):
    from matplotlib.figure import Figure
    tmap, res = corridor

    def broken(self, fname, **kw):
        with open(fname, "wb") as fh:
            fh.write(b"partial")
        raise OSError("disk full")

    monkeypatch.setattr(Figure, "savefig", broken)
    with pytest.raises(OSError):
        save_plan_figure(res, tmap, tmp_path / "x.png")
    assert list(tmp_path.iterdir()) == []


def test_survival_so_far_discrete_by_hand():
    harm = np.array([[0.1], [0.2], [0.3], [0.4]])
    res = sraf.plan(harm, "column", robots=2, start="bottom", goal="top")
    # poses: robots at rows (2,3), (1,2), (0,1); each pose multiplies both robots' survivabilities
    expected = [0.7 * 0.6, 0.7 * 0.6 * 0.8 * 0.7, 0.7 * 0.6 * 0.8 * 0.7 * 0.9 * 0.8]
    got = survival_so_far(res, harm)
    assert got == pytest.approx(expected, rel=1e-12)
    assert got[-1] == pytest.approx(res.team_survival, rel=1e-12)
    assert survival_so_far(res) == pytest.approx(expected, rel=1e-12)  # the planner's own numbers, no map
    # the same plan on another map: the robots' cells read there
    other = np.array([[0.5], [0.5], [0.0], [0.0]])
    assert survival_so_far(res, other) == pytest.approx([1.0, 0.5, 0.25 * 0.5], rel=1e-12)


def test_survival_so_far_continuous_by_hand():
    harm = np.array([[0.1], [0.2], [0.3], [0.4]])
    res = sraf.plan(harm, "column", robots=1, start="bottom", goal="top", model="continuous")
    # an orthogonal unit step is worth s1^0.5 * s2^0.5 (docs/model.md section 1)
    s = [0.9, 0.8, 0.7, 0.6]
    steps = [math.sqrt(s[3] * s[2]), math.sqrt(s[2] * s[1]), math.sqrt(s[1] * s[0])]
    expected = [1.0, steps[0], steps[0] * steps[1], steps[0] * steps[1] * steps[2]]
    assert survival_so_far(res, harm) == pytest.approx(expected, rel=1e-12)
    assert survival_so_far(res) == pytest.approx(expected, rel=1e-12)
    assert step_log_survival(res, harm).shape == (3, 1)


def test_survival_so_far_continuous_diagonal_by_hand():
    # a diagonal step sweeps its two side cells with weight sqrt(2)/6 each (docs/model.md section 1)
    harm = np.array([[0.5, 0.0], [0.0, 0.5]])
    res = sraf.plan(harm, "column", robots=1, start=(1, 0), goal=(0, 1), model="continuous")
    assert res.cells == (((1, 0),), ((0, 1),))
    expected = [1.0, 0.5 ** (math.sqrt(2) / 3)]
    assert survival_so_far(res) == pytest.approx(expected, rel=1e-12)
    assert survival_so_far(res, harm) == pytest.approx(expected, rel=1e-12)
    # on a map whose start and goal cells are the harmful ones: sqrt(2)/3 each
    flipped = np.array([[0.0, 0.5], [0.5, 0.0]])
    assert survival_so_far(res, flipped) == pytest.approx([1.0, 0.5 ** (2 * math.sqrt(2) / 3)], rel=1e-12)


def test_survival_so_far_matches_core_on_rotating_diagonal_plans():
    tmap = sraf.paper_environment(3, size=9)
    for model in ("discrete", "continuous"):
        res = sraf.plan(tmap, "wedge", robots=3, rotation_step=90, model=model)
        surv = survival_so_far(res, tmap)
        assert len(surv) == len(res.poses)
        assert surv[-1] == pytest.approx(res.team_survival, rel=1e-9)
        assert np.all(np.diff(surv) <= 1e-15)  # probabilities so far never grow
        per_robot = np.exp(step_log_survival(res, tmap).sum(axis=0))
        assert per_robot == pytest.approx(res.robot_survival, rel=1e-9)


def test_survival_so_far_zero_is_zero_not_nan():
    harm = np.array([[0.0], [1.0], [0.0]])
    res = sraf.plan(harm, "column", robots=1, start="bottom", goal="top")
    surv = survival_so_far(res, harm)
    assert surv.tolist() == [1.0, 0.0, 0.0]


def test_gif_frames_subsampled_and_deterministic(tmp_path):
    harm = np.full((12, 3), 0.2)
    res = sraf.plan(harm, "column", robots=2, start="bottom", goal="top")
    assert len(res.poses) == 11
    a, b = tmp_path / "a.gif", tmp_path / "b.gif"
    calls = []
    assert animate_plan(res, harm, a, max_frames=5, fps=4, on_progress=lambda i, n: calls.append((i, n))) == 5
    assert calls == [(i, 5) for i in range(1, 6)]
    animate_plan(res, harm, b, max_frames=5, fps=4)
    assert a.read_bytes() == b.read_bytes()
    gif = load(a)
    assert gif.format == "GIF" and gif.n_frames == 5
    assert gif.info["duration"] == 250  # 4 frames per second
    frames = []
    for i in range(gif.n_frames):
        gif.seek(i)
        frames.append(np.asarray(gif.convert("RGB"), dtype=np.int16))
    assert all(np.abs(f - g).sum() > 0 for f, g in zip(frames[:-1], frames[1:]))  # the team moves
    # short paths get a frame per pose
    assert animate_plan(res, harm, tmp_path / "c.gif", max_frames=40) == 11


def test_gif_shows_the_robots_moving_up(tmp_path):
    """Robot 0's marker (its colour) is low in the first frame and high in the last one."""
    harm = np.zeros((10, 3))
    res = sraf.plan(harm, "column", robots=1, start=(9, 1), goal=(0, 1), connectivity=4)
    out = tmp_path / "a.gif"
    animate_plan(res, harm, out, max_frames=2)
    gif = load(out)
    ref = np.array(hex_rgb(robot_color(0)), dtype=np.int16)

    def coloured(i):
        gif.seek(i)
        px = np.asarray(gif.convert("RGB"), dtype=np.int16)
        return (np.abs(px - ref).max(axis=2) < 30)[:, : int(gif.width * 0.55)]  # the map, not the survival bars

    first, last = coloured(0), coloured(1)
    # the start and goal markers are in both frames; the travelled path, at full strength, only in the last
    middle = slice(int(gif.height * 0.3), int(gif.height * 0.6))
    assert not first[middle].any() and last[middle].any()
    assert first[int(gif.height * 0.6):].any()  # frame 0: robot 0 at the bottom


def test_plot_plans_side_by_side(tmp_path):
    tmap = sraf.paper_environment(2, size=8)
    plans = [sraf.plan(tmap, "column", robots=2, model=m) for m in ("discrete", "continuous")]
    out = tmp_path / "both.png"
    fig = plot_plans(plans, tmap, out, titles=["discrete", "continuous"])
    maps = [ax for ax in fig.axes if ax.get_title()]
    # a given title keeps the plan's survival, under its own model
    assert [ax.get_title().splitlines()[0] for ax in maps] == ["discrete", "continuous"]
    for ax, p in zip(maps, plans):
        assert ax.get_title().splitlines()[1] == (f"{p.settings.model} model: objective {fmt_prob(p.objective)}, "
                                                  f"team survival {fmt_prob(p.team_survival)}")
    assert len(fig.axes) == 3  # two maps and one shared colorbar
    img = load(out)
    assert img.width > 1.5 * img.height
    with pytest.raises(PlotError, match="titles"):
        plot_plans(plans, tmap, titles=["one"])
    with pytest.raises(PlotError):
        plot_plans([], tmap)


def test_cli_plot_and_animate(tmp_path, capsys):
    harm = np.full((6, 4), 0.3)
    harm[:, 1] = 0.05
    m = tmp_path / "m.csv"
    np.savetxt(m, harm, delimiter=",")
    png, gif = tmp_path / "p.png", tmp_path / "a.gif"
    assert main(["plan", "--map", str(m), "--robots", "2", "--plot", str(png), "--animate", str(gif),
                 "--animate-frames", "3", "--json"]) == 0
    assert capsys.readouterr().out.startswith("{")  # outputs do not pollute stdout
    assert load(png).format == "PNG"
    assert load(gif).n_frames == 3


@pytest.mark.parametrize("flags, needle", [
    (["--plot", "x.jpg"], ".jpg"),
    (["--plot", "nodir/x.png"], "does not exist"),
    (["--animate", "x.png"], ".gif"),
    (["--animate", "x.gif", "--animate-frames", "1"], "at least 2"),
])
def test_cli_bad_output_flags_fail_before_the_map_is_read(tmp_path, capsys, flags, needle):
    # the map does not exist: the flag's error must come first, before any work
    assert main(["plan", "--map", str(tmp_path / "missing.csv"), *flags]) == 2
    err = capsys.readouterr().err
    assert needle in err and "missing.csv" not in err and len(err.strip().splitlines()) == 1
    assert not any(tmp_path.iterdir())


def test_png_has_the_figure_size(corridor, tmp_path):
    """A figure saved as PNG has the size the figure says (no bbox cropping)."""
    tmap, res = corridor
    fig = save_plan_figure(res, tmap, tmp_path / "p.png", dpi=50)
    img = load(tmp_path / "p.png")
    w, h = fig.get_size_inches()
    assert abs(img.width - w * 50) <= 1 and abs(img.height - h * 50) <= 1


@pytest.mark.parametrize("first, second, name", [("--animate", "--bag", "same.gif"), ("--plot", "--bag", "same.png")])
def test_cli_two_outputs_naming_one_file_is_refused(tmp_path, capsys, first, second, name):
    target = tmp_path / name
    assert main(["plan", "--map", str(tmp_path / "missing.csv"), first, str(target),
                 second, str(tmp_path / "." / name)]) == 2
    err = capsys.readouterr().err
    assert f"{first} and {second} both name" in err and not target.exists()


def test_cli_animation_progress_on_a_terminal(tmp_path, monkeypatch):
    class Terminal(io.StringIO):
        def isatty(self):
            return True

    harm = np.full((6, 3), 0.2)
    m = tmp_path / "m.csv"
    np.savetxt(m, harm, delimiter=",")
    term = Terminal()
    monkeypatch.setattr(sys, "stderr", term)
    assert main(["plan", "--map", str(m), "--robots", "1", "--animate", str(tmp_path / "a.gif"),
                 "--animate-frames", "3"]) == 0
    drawn = term.getvalue()
    assert "animation: 100% [" in drawn and " 3/3 " in drawn  # every frame counted once
    assert load(tmp_path / "a.gif").n_frames == 3


def test_obstacle_hatching_covers_exactly_the_obstacle_cells():
    from sraf.plot.plans import _obstacle_path
    rng = np.random.default_rng(3)
    mask = rng.random((9, 11)) < 0.35
    mask[:, 0] = mask[:, -1] = True  # runs touching both edges
    path = _obstacle_path(mask)
    rr, cc = np.mgrid[0:9, 0:11]
    centres = np.stack([cc.ravel(), rr.ravel()], axis=1).astype(float)  # (x, y) = (column, row)
    inside = np.zeros(len(centres), dtype=bool)
    for poly in path.to_polygons():  # each run is its own rectangle: test them one by one
        inside |= sraf_path_contains(poly, centres)
    assert (inside.reshape(mask.shape) == mask).all()
    assert _obstacle_path(np.zeros((3, 3), dtype=bool)) is None


def sraf_path_contains(poly, points):
    from matplotlib.path import Path as MplPath
    return MplPath(poly).contains_points(points)


# ----------------------------------------------------------------------------- robots, steps, marks, threats, stacks

def test_step_marks_by_hand():
    from sraf.plot.style import Mark, step_marks
    # a column of 2 (offsets (0,0), (1,0)); its quarter turn is (0,0), (0,-1).  Pivoting about robot 1
    # (on (6,1)) moves the anchor by off_1^0 - off_1^1 = (1,0) - (0,-1) = (1,1): pose (1, 6, 2).
    plan = {"poses": [[0, 5, 1], [1, 6, 2], [1, 6, 2], [0, 6, 2], [0, 5, 2]],
            "cells": [[[5, 1], [6, 1]], [[6, 2], [6, 1]], [[6, 2], [6, 1]], [[6, 2], [7, 2]], [[5, 2], [6, 2]]],
            "shapes": [0, 0, 0, 1, 1]}
    assert step_marks(plan) == [Mark(1, "rotation", 1, (6, 1)), Mark(2, "wait", 0, (6, 2)),
                                Mark(3, "reshape", 0, (6, 2))]
    # without shapes, the change of layer at step 3 is a rotation; its pivot (robot 0) keeps (6, 2)
    assert step_marks({k: v for k, v in plan.items() if k != "shapes"})[2] == Mark(3, "rotation", 0, (6, 2))


def test_rotation_marks_of_a_real_plan_pivot_on_an_unmoved_robot():
    from sraf.plot.style import step_marks
    tmap = sraf.paper_environment(1)
    res = sraf.plan(tmap, "wedge", robots=3, rotation_step=90)
    marks = step_marks(res)
    turns = [t for t in range(1, len(res.poses)) if res.poses[t][0] != res.poses[t - 1][0]]
    assert turns and [m.step for m in marks] == turns and {m.kind for m in marks} == {"rotation"}
    for m in marks:
        assert res.cells[m.step][m.robot] == res.cells[m.step - 1][m.robot] == m.cell


@pytest.mark.parametrize("steps, every", [(0, 1), (5, 1), (10, 1), (11, 2), (18, 2), (25, 5), (100, 10), (101, 20),
                                          (2000, 200)])
def test_label_interval_is_round_and_gives_at_most_ten_labels(steps, every):
    from sraf.plot.style import label_interval
    assert label_interval(steps) == every
    assert len(range(0, steps + 1, every)) <= 11


def test_step_labels_sit_at_robot_0s_cells(corridor):
    from matplotlib.text import Annotation

    from sraf.plot.plans import plot_plan
    from sraf.plot.style import label_steps
    tmap, res = corridor
    ax = plot_plan(res, tmap)
    labels = {a.get_gid(): a for a in ax.texts if isinstance(a, Annotation)}
    assert len(labels) == len(label_steps(res.cells)) >= 2
    for t in label_steps(res.cells):
        a = labels[f"step-label-{t}"]
        r, c = res.cells[t][0]
        assert a.get_text() == str(t) and a.xy == (c, r)
    # a wait repeats robot 0's cell: it is labelled once, at its first step
    waits = {"poses": [[0, 2, 0], [0, 2, 0], [0, 1, 0]], "cells": [[[2, 0]], [[2, 0]], [[1, 0]]]}
    assert label_steps(waits["cells"]) == [0, 2]


def test_each_robot_has_its_own_colour_matching_the_legend():
    from sraf.plot.plans import plot_plan
    from sraf.plot.style import ROBOT_COLORS
    tmap = sraf.paper_environment(2, size=12)
    res = sraf.plan(tmap, "line", robots=5)
    ax = plot_plan(res, tmap)
    lines = {ln.get_gid(): ln.get_color() for ln in ax.lines if (ln.get_gid() or "").startswith("robot-")}
    assert [lines[f"robot-{i}"] for i in range(5)] == list(ROBOT_COLORS[:5])
    assert len(set(lines.values())) == 5
    legend = {t.get_text(): h.get_color() for t, h in zip(ax.get_legend().get_texts(), ax.get_legend().legend_handles)
              if t.get_text().startswith("robot ")}
    assert legend == {f"robot {i}": ROBOT_COLORS[i] for i in range(5)}
    # the index of each robot is written at its start and its goal
    idx = [t for t in ax.texts if t.get_text().isdigit() and type(t).__name__ == "Text"]
    assert sorted(t.get_text() for t in idx) == sorted([str(i) for i in range(5)] * 2)


def test_palette_stays_distinct_for_colour_blind_viewers():
    """Every pair of the first six robot colours differs under simulated deuteranopia and protanopia."""
    from sraf.plot.style import ROBOT_COLORS
    # Machado, Oliveira & Fernandes (2009), severity 1.0, on linear RGB
    sims = {"deuteranopia": np.array([[0.367322, 0.860646, -0.227968], [0.280085, 0.672501, 0.047413],
                                      [-0.011820, 0.042940, 0.968881]]),
            "protanopia": np.array([[0.152286, 1.052583, -0.204868], [0.114503, 0.786281, 0.099216],
                                    [-0.003882, -0.048116, 1.051998]])}
    rgb = np.array([hex_rgb(c) for c in ROBOT_COLORS[:6]]) / 255
    lin = np.where(rgb <= 0.04045, rgb / 12.92, ((rgb + 0.055) / 1.055) ** 2.4)
    for name, m in sims.items():
        seen = np.clip(lin @ m.T, 0, 1)
        d = np.linalg.norm(seen[:, None] - seen[None], axis=2)
        assert d[np.triu_indices(6, 1)].min() > 0.05, name


def test_threats_ranges_and_lines_of_sight():
    from matplotlib.patches import Circle

    from sraf.plot.plans import plot_plan
    harm = np.zeros((8, 8))
    obstacles = np.zeros((8, 8), dtype=bool)
    obstacles[4, 2] = True
    tmap = sraf.ThreatMap(harm, obstacles)
    res = sraf.plan(tmap, "column", robots=2, start=(6, 5), goal=(0, 5), connectivity=4)
    threats = [{"position": [4, 0], "range": 3.0, "line_of_sight": True}, {"position": [1, 7], "range": 2.5}]
    ax = plot_plan(res, tmap, threats=threats, sight_step=0)
    rings = [p for p in ax.patches if isinstance(p, Circle)]
    assert sorted((p.center, p.radius) for p in rings) == [((0.0, 4.0), 3.0), ((7.0, 1.0), 2.5)]
    # one threat needs a line of sight: a line from (4, 0) to each robot at step 0, at (6, 5) and (7, 5), each
    # shifted sideways by the same amount at both ends (sight_offsets), so the two are parallel and apart
    from sraf.plot.style import sight_offsets
    shift = sight_offsets((4, 0), [(6, 5), (7, 5)])
    sight = {ln.get_gid(): ln for ln in ax.lines if (ln.get_gid() or "").startswith("sight-")}
    for i, (r, c) in enumerate([(6, 5), (7, 5)]):
        dr, dc = shift[i]
        assert np.allclose(sight[f"sight-{i}"].get_xydata(), [(0 + dc, 4 + dr), (c + dc, r + dr)])
    assert np.linalg.norm(shift[0] - shift[1]) == pytest.approx(0.35)
    labels = [t.get_text() for t in ax.get_legend().get_texts()]
    assert "threat centre" in labels and "line of sight, step 0" in labels


def test_sight_blocked_by_hand():
    from sraf.plot.style import sight_blocked
    obst = np.zeros((5, 5), dtype=bool)
    obst[2, 2] = True
    # along row 2 through the obstacle's centre: blocked; to (0, 4): crosses only (1, 2) and its neighbours
    assert sight_blocked(obst, (2, 0), [(2, 4), (0, 4), (4, 0)]).tolist() == [True, False, False]
    diag = np.zeros((3, 3), dtype=bool)
    diag[0, 1] = diag[1, 0] = True
    # (0,0) -> (2,2) only touches the corners of (0,1) and (1,0): not blocked; through (1,1): blocked
    assert sight_blocked(diag, (0, 0), [(2, 2)]).tolist() == [False]
    diag[1, 1] = True
    assert sight_blocked(diag, (0, 0), [(2, 2)]).tolist() == [True]
    # a threat standing on an obstacle cell is not blocked by it
    assert sight_blocked(obst, (2, 2), [(2, 4)]).tolist() == [False]


def test_a_stack_of_maps_draws_the_map_of_the_step():
    import dataclasses

    from sraf.plot.plans import plot_plan
    harm = np.zeros((6, 3))
    res = sraf.plan(harm, "column", robots=1, start="bottom", goal="top")
    stack = np.stack([np.full((6, 3), v) for v in (0.0, 0.25, 0.5)])  # a fake 3-map stack (docs/model.md §5.2)
    ax = plot_plan(res, stack, step=1)
    assert np.array_equal(ax.images[0].get_array(), stack[1]) and "map 1 of 3 (step 1)" in ax.get_title()
    assert np.array_equal(plot_plan(res, stack, step=5).images[0].get_array(), stack[2])  # hold the last map
    cyc = dataclasses.replace(res, settings=res.settings.replace(after="cycle"))
    assert np.array_equal(plot_plan(cyc, stack, step=4).images[0].get_array(), stack[1])  # 4 mod 3


def test_animation_of_a_stack_shows_each_steps_map(tmp_path):
    harm = np.zeros((6, 3))
    res = sraf.plan(harm, "column", robots=1, start="bottom", goal="top")
    stack = np.stack([np.zeros((6, 3)), np.ones((6, 3))])  # light blue at step 0, black from step 1 on
    out = tmp_path / "s.gif"
    animate_plan(res, stack, out, max_frames=3)
    gif = load(out)
    means = []
    for i in range(gif.n_frames):
        gif.seek(i)
        means.append(np.asarray(gif.convert("L"), dtype=float).mean())
    assert means[0] > means[1] + 20 and abs(means[1] - means[2]) < 5


def test_robot_survival_so_far_ends_at_each_robots_survival_and_zero_is_zero():
    from sraf.plot.plans import robot_survival_so_far
    harm = np.array([[0.0, 0.5], [1.0, 0.5], [0.0, 0.5]])
    # a line of 2 is robot 0 on column 1 and robot 1 on its left: the only way up the 3x2 map
    res = sraf.plan(harm, "line", robots=2, start=(2, 1), goal=(0, 1), connectivity=4)
    per = robot_survival_so_far(res)
    assert per.shape == (len(res.poses), 2) and not np.isnan(per).any()
    assert per[-1] == pytest.approx(res.robot_survival, rel=1e-12)
    # robot 1 crosses the harm-1 cell at step 1; robot 0 meets 0.5 at every pose
    assert per[:, 1].tolist() == [1.0, 0.0, 0.0]
    assert per[:, 0] == pytest.approx([0.5, 0.25, 0.125])
    cont = sraf.plan(harm, "line", robots=2, start=(2, 1), goal=(0, 1), connectivity=4, model="continuous")
    assert robot_survival_so_far(cont)[0].tolist() == [1.0, 1.0]  # no move yet


def test_figure_reads_at_100_percent_on_a_laptop(tmp_path):
    from matplotlib.text import Text
    tmap = sraf.paper_environment(1)
    res = sraf.plan(tmap, "wedge", robots=3, rotation_step=90)
    fig = save_plan_figure(res, tmap, tmp_path / "p.png")
    img = load(tmp_path / "p.png")
    assert img.width <= 1366 and img.height <= 800  # fits a 1366x768 laptop screen at 100 % (with scrolling room)
    sizes = [t.get_fontsize() for t in fig.findobj(Text) if t.get_text() and t.get_visible()]
    assert min(sizes) >= 7  # no text smaller than 7 pt
    ax = fig.axes[0]
    x0, x1 = ax.get_xlim()
    assert x0 < -0.5 and x1 > tmap.shape[1] - 0.5  # room around the map: an edge path is not cut off


def test_jupyter_shows_a_plan_and_the_core_does_not_import_matplotlib(tmp_path):
    import subprocess
    code = ("import sys, sraf.search.planner, sraf.search.ranking, sraf; "
            "print('matplotlib' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"
    harm = np.full((5, 4), 0.1)
    res = sraf.plan(harm, "column", robots=2)
    png = res._repr_png_()
    assert png.startswith(b"\x89PNG") and Image.open(io.BytesIO(png)).width > 200
    page = res._repr_html_()
    assert page.startswith("<iframe srcdoc=") and "sraf-data" in page
    ch = sraf.choose(harm, robots=2)
    assert ch._repr_png_().startswith(b"\x89PNG") and "<th>formation</th>" in html.unescape(ch._repr_html_())


def test_jupyter_shows_a_front_its_chart_and_its_points_plans():
    import json
    from pathlib import Path

    from sraf.formats.scenario import load_scenario
    from sraf.search.timed import run_front
    sc = load_scenario(Path(__file__).resolve().parent.parent / "examples" / "patrol.toml")
    fr = run_front(sc.threat_map(), sc.plan_settings().replace(horizon=24))
    assert len(fr) >= 3
    png = fr._repr_png_()
    assert png.startswith(b"\x89PNG") and Image.open(io.BytesIO(png)).width > 300
    page = html.unescape(fr._repr_html_())
    data = json.loads(page.split('id="sraf-data" type="application/json">', 1)[1].split("</script>", 1)[0])
    # the chart has every point of the front, and each point its own plan to open
    assert data["front"] == [{"steps": p.steps, "log_objective": p.log_objective} for p in fr]
    assert len(data["plans"]) == len(fr)


# ----------------------------------------------------------------------------- experiment figures

def test_sweep_figure_is_faceted_points_with_intervals(tmp_path):
    from sraf.plot.experiments import save_sweep_figure
    rows, runs = [], []
    for f in ("column", "line"):
        for model in ("discrete", "continuous"):
            for team, path in (("tspr", "pts"), ("tspr", "pmm")):
                vals = [-1.0, -2.0, -3.0] if model == "discrete" else [-2.0, -2.0, -2.0]
                runs += [dict(formation=f, rotation_step=0, model=model, team=team, path=path, error=None,
                              log_team_survival=v, metric=0.1) for v in vals]
                rows.append(dict(formation=f, rotation_step=0, model=model, team=team, path=path,
                                 mean_log_team_survival=float(np.mean(vals)), mean_metric=0.1))
    fig = save_sweep_figure(tmp_path / "s.png", rows, "sweep", runs=runs)
    img = load(tmp_path / "s.png")
    assert img.width <= 1366 and img.height <= 800
    panels = [ax for ax in fig.axes if ax.get_title() or ax.get_ylabel()]
    assert len(fig.axes) == 4 and {ax.get_title() for ax in fig.axes} >= {"team tspr, path pts", "team tspr, path pmm"}
    ax = fig.axes[0]
    assert not ax.patches  # no bars
    # discrete values -1, -2, -3: mean -2, sd 1, 95 % half-width 1.96 / sqrt(3); continuous: all -2, no spread
    caps = [c for c in ax.containers if type(c).__name__ == "ErrorbarContainer"]
    spans = sorted({round(float(seg[1, 1] - seg[0, 1]), 6) for c in caps for seg in c.lines[2][0].get_segments()})
    assert spans == [0.0, round(2 * 1.96 / math.sqrt(3), 6)]
    assert panels


def test_model_figure_points_with_sd_and_inf_on_the_edge(tmp_path):
    from sraf.plot.experiments import save_model_bars
    means = {"discrete": [1.0, math.inf], "continuous": [2.0, 3.0]}
    sds = {"discrete": [0.5, 0.0], "continuous": [0.25, 0.0]}
    fig = save_model_bars(tmp_path / "m.png", ["Environment 1", "Environment 2"], [(means, [0.01, None], "metric", sds)],
                          title="t")
    ax = fig.axes[0]
    assert not ax.patches
    assert [t.get_text() for t in ax.texts if t.get_text().startswith("p")] == ["p = 0.01", "p n/a"]
    assert any(t.get_text() == "inf" for t in ax.texts)  # the infinite mean is marked, not drawn as a bar
    lo, hi = ax.get_ylim()
    assert lo < 0.5 and hi > 3.0


def test_replay_gif_in_the_plan_pictures_style(tmp_path):
    pytest.importorskip("irsim")
    import yaml

    from sraf.evaluate.replay import replay, world_yaml
    tmap = sraf.paper_environment(1, size=8)
    res = sraf.plan(tmap, "line", robots=3)
    world = yaml.safe_load(world_yaml(res, tmap))
    assert [r["color"] for r in world["robot"]] == [robot_color(i) for i in range(3)]
    out = tmp_path / "r.gif"
    replay(res, tmap, gif=out, frames_per_step=1)
    gif = load(out)
    for n in range(gif.n_frames):  # frame by frame: a GIF's frames build on each other
        gif.seek(n)
        px = np.asarray(gif.convert("RGB"), dtype=np.int16)
    for i in range(3):  # each robot's body and paths in its own colour
        assert (np.abs(px - np.array(hex_rgb(robot_color(i)))).max(axis=2) < 25).sum() > 50, i
    # the harm colorbar's light blue (harm 0) and black (harm 1) ends are there
    assert (np.abs(px - np.array(LIGHT_BLUE)).max(axis=2) < 10).any() and (px.max(axis=2) <= 20).any()


def test_shielded_lines_of_sight_drawn_in_the_shielding_robots_colour():
    """A column heading at a line-of-sight threat with full shielding: robot 0 covers 1 and 2 (docs/model.md §5.1)."""
    from sraf.model.maps import Threat
    from sraf.plot.plans import plan_figure
    from sraf.plot.style import robot_color

    sniper = Threat((-2.0, 1.0), 20.0, "step", 1.0, 0.5, line_of_sight=True)
    res = sraf.plan(np.zeros((5, 3)), "column", robots=3, start=(2, 1), goal=(0, 1), threats=[sniper], shielding=1.0)
    fig = plan_figure(res, np.zeros((5, 3)))
    lines = {ln.get_gid(): ln for ln in fig.axes[0].lines if (ln.get_gid() or "").startswith("sight-")}
    # the front robot is seen; each robot behind it is shielded, first by robot 0 (the nearest the threat)
    assert set(lines) == {"sight-0", "sight-1-shielded-by-0", "sight-2-shielded-by-0"}
    assert lines["sight-1-shielded-by-0"].get_color() == robot_color(0)
    assert lines["sight-0"].get_linestyle() == "-"


# --------------------------------------------------------------------------- pictures that read (issue 24, item 10)

def _drawn(fig):
    fig.canvas.draw()
    return fig.canvas.get_renderer()


def _robot_lines(ax) -> dict:
    return {ln.get_gid(): ln for ln in ax.lines if (ln.get_gid() or "").startswith("robot-")}


def test_robots_filing_through_one_column_are_drawn_as_separate_lines():
    from sraf.plot.plans import plot_plan
    harm = np.full((9, 5), 0.6)
    harm[:, 2] = 0.0
    res = sraf.plan(harm, "column", robots=3, start="bottom", goal="top")
    assert {c for _, _, c in res.poses} == {2}  # every robot walks column 2, through the same cells
    lines = _robot_lines(plot_plan(res, harm))
    xy = [lines[f"robot-{i}"].get_xydata() for i in range(3)]
    for i in range(3):
        for j in range(i + 1, 3):
            # the lines are apart everywhere: no point of one lies on the other (a column is 3 lines, not one)
            d = np.linalg.norm(xy[i][:, None] - xy[j][None], axis=2)
            assert d.min() > 0.1, (i, j)
    for i, line in enumerate(xy):  # and each stays inside its robot's cells (within 0.4 of their centres)
        cells = np.asarray(res.cells)[:, i, ::-1]
        assert np.abs(line - cells).max() < 0.4


def test_step_labels_do_not_sit_on_footprints_or_robots(corridor):
    from matplotlib.patches import Rectangle
    from matplotlib.text import Annotation

    from sraf.plot.plans import plot_plan
    tmap, res = corridor
    ax = plot_plan(res, tmap)
    renderer = _drawn(ax.figure)
    labels = [a for a in ax.texts if isinstance(a, Annotation) and (a.get_gid() or "").startswith("step-label-")]
    prints = [p.get_window_extent(renderer) for p in ax.patches
              if isinstance(p, Rectangle) and p.get_width() == 1 and p.get_height() == 1]
    assert labels and prints
    for a in labels:
        box = a.get_bbox_patch().get_window_extent(renderer)
        t = int(a.get_gid().rsplit("-", 1)[1])
        robots = [ax.transData.transform((c, r)) for r, c in res.cells[t]]
        for p in prints:
            overlap = min(box.x1, p.x1) - max(box.x0, p.x0), min(box.y1, p.y1) - max(box.y0, p.y0)
            assert min(overlap) <= 1.0, (a.get_text(), box, p)
        assert not any(box.contains(x, y) for x, y in robots), a.get_text()
        r, c = res.cells[t][0]
        assert a.xy == (c, r)  # its leader points at robot 0's cell


def test_a_long_title_is_wrapped_inside_the_figure():
    from sraf.formats.scenario import load_scenario
    from sraf.plot.plans import _title, plan_figure
    sc = load_scenario(ROOT / "examples" / "corridor.toml")
    tmap = sc.threat_map()
    res, _ = solve_scenario(sc, tmap)
    fig = plan_figure(res, tmap)
    renderer = _drawn(fig)
    title = fig.axes[0].title
    box, page = title.get_window_extent(renderer), fig.bbox
    assert page.x0 <= box.x0 and box.x1 <= page.x1 and box.y1 <= page.y1, (box, page)
    assert "reshaping into" in title.get_text() and "team survival" in title.get_text()
    # a wrapped line keeps every word its own: "...(2x);team tspr" lost the separator's space once
    words = title.get_text().replace("\n", " ").split()
    assert words == _title(res).replace("\n", " ").split(), title.get_text()


def test_start_is_a_ring_and_the_goal_a_filled_square_in_the_robots_colour(corridor):
    from matplotlib.colors import to_hex

    from sraf.plot.plans import plot_plan
    tmap, res = corridor
    ax = plot_plan(res, tmap)
    k = len(res.cells[0])
    for i in range(k):
        r, c = res.cells[0][i]
        start = [ln for ln in ax.lines if ln.get_marker() == "o" and tuple(ln.get_xydata()[0]) == (c, r)]
        assert start and to_hex(start[0].get_markerfacecolor()) == "#ffffff", i
        assert to_hex(start[0].get_markeredgecolor()) == robot_color(i).lower()
        r, c = res.cells[-1][i]
        goal = [ln for ln in ax.lines if ln.get_marker() == "s" and tuple(ln.get_xydata()[0]) == (c, r)]
        assert goal and to_hex(goal[0].get_markerfacecolor()) == robot_color(i).lower()


def _animation_figure(monkeypatch, res, tmap, tmp_path, **kwargs):
    """The figure animate_plan draws (kept when its GIF is written) and the frames it wrote."""
    import sraf.plot.plans as plans
    seen = {}
    finish = plans._CanvasGifWriter.finish

    def keep(self):
        seen["fig"] = self.fig
        finish(self)
    monkeypatch.setattr(plans._CanvasGifWriter, "finish", keep)
    n = plans.animate_plan(res, tmap, tmp_path / "a.gif", **kwargs)
    return seen["fig"], n


def test_animation_bars_sit_beside_the_map_in_readable_text(monkeypatch, tmp_path):
    from matplotlib.colors import to_hex
    tmap = sraf.paper_environment(1, size=12)
    res = sraf.plan(tmap, "wedge", robots=3)
    fig, _ = _animation_figure(monkeypatch, res, tmap, tmp_path, max_frames=4)
    renderer = fig.canvas.get_renderer()
    side = next(a for a in fig.axes if a.get_xlabel() == "survival so far")
    ax = next(a for a in fig.axes if a.images)
    bar, plan = side.get_window_extent(renderer), ax.get_window_extent(renderer)
    bar_box = ax.get_tightbbox(renderer)  # the map with its colourbar and its label
    assert abs(bar.y1 - plan.y1) <= 2  # level with the map's top
    assert 0 <= bar.x0 - bar_box.x1 <= 1.3 * fig.dpi  # just right of the colourbar (its robots' names between)
    texts = [*side.get_yticklabels(), *side.get_xticklabels(), side.xaxis.label, *side.texts]
    assert min(t.get_fontsize() for t in texts) >= 9
    # the robots now are filled discs with a heavy black edge; the start's rings are white inside
    discs = next(c for c in ax.collections if len(c.get_offsets()) == 3 and c.get_linewidths()[0] > 1)
    assert [to_hex(c) for c in discs.get_facecolors()] == [robot_color(i).lower() for i in range(3)]


def test_a_patrolling_guard_is_drawn_where_it_walks(monkeypatch, tmp_path):
    from sraf.formats.scenario import load_scenario
    from sraf.plot.plans import plot_plan
    sc = load_scenario(ROOT / "examples" / "patrol.toml")
    stack = sc.threat_map()
    res, _ = solve_scenario(sc, stack)
    guard = stack.patrols[0]
    for t in (0, 7):
        ax = plot_plan(res, stack, step=t)
        centres = [ln for ln in ax.lines if (ln.get_gid() or "").startswith("threat-") and ln.get_marker() == "X"]
        where = [tuple(ln.get_xydata()[0]) for ln in centres]
        r, c = guard.position(map_index(t, stack.steps, res.settings.after))
        assert (c, r) in where, (t, where)
        walk = [ln for ln in ax.lines if (ln.get_gid() or "").startswith("threat-walk-")]
        assert walk and "patrol's walk" in [x.get_text() for x in ax.get_legend().get_texts()]
    # the animation moves it: the marker stands where the guard is at the last frame drawn
    fig, n = _animation_figure(monkeypatch, res, stack, tmp_path, max_frames=len(res.poses))
    ax = next(a for a in fig.axes if a.images)
    centre = next(ln for ln in ax.lines if ln.get_gid() == "threat-0")
    r, c = guard.position(map_index(len(res.poses) - 1, stack.steps, res.settings.after))
    assert tuple(centre.get_xydata()[0]) == pytest.approx((c, r))


def test_plot_plans_draws_each_panels_threats_and_one_legend():
    from matplotlib.patches import Circle
    harm = np.zeros((8, 8))
    sniper = sraf.Threat((-1.0, 4.0), 6.0, "linear", 1.0, 0.4, line_of_sight=True)
    plans = [sraf.plan(harm, f, robots=3, threats=[sniper]) for f in ("column", "line", "wedge", "column")]
    fig = plot_plans(plans, harm, ncols=2)
    maps = [ax for ax in fig.axes if ax.images]
    assert len(maps) == 4
    for ax in maps:
        assert [(p.center, p.radius) for p in ax.patches if isinstance(p, Circle)] == [((4.0, -1.0), 6.0)]
        assert any((ln.get_gid() or "").startswith("sight-") for ln in ax.lines)
        assert ax.get_legend() is None
    assert len(fig.legends) == 1
    labels = [t.get_text() for t in fig.legends[0].get_texts()]
    assert len(labels) == len(set(labels)) and "threat centre" in labels and "line of sight" in labels
    # threats given to plot_plans are drawn on every panel
    fig = plot_plans(plans[:2], harm, threats=[{"position": [3, 3], "range": 2.0}])
    for ax in (a for a in fig.axes if a.images):
        assert [(p.center, p.radius) for p in ax.patches if isinstance(p, Circle)] == [((3.0, 3.0), 2.0)]


def test_lines_of_sight_from_one_threat_are_drawn_apart():
    """The shield example: a column heads straight at the sniper; its three lines of sight must not merge."""
    from sraf.formats.scenario import load_scenario
    from sraf.plot.plans import plan_figure
    sc = load_scenario(ROOT / "examples" / "shield.toml")
    tmap = sc.threat_map()
    res, _ = solve_scenario(sc, tmap)
    ax = plan_figure(res, tmap).axes[0]
    sight = [ln.get_xydata() for ln in ax.lines if (ln.get_gid() or "").startswith("sight-")]
    assert len(sight) == 3
    for i in range(3):
        for j in range(i + 1, 3):
            # apart by at least 0.3 cells at the threat's end and half way along
            a, b = sight[i], sight[j]
            assert np.linalg.norm(a[0] - b[0]) >= 0.3
            assert np.linalg.norm(a.mean(axis=0) - b.mean(axis=0)) >= 0.3
