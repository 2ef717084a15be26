"""Replay a plan in the IR-SIM robot simulator and measure the exposure of what the robots drove.

One IR-SIM robot per formation member starts on its first planned cell; the
simulator's own ``dash`` controller (omnidirectional by default, or
differential drive) drives it to each next waypoint, the centre of its next
planned cell in world coordinates.  The team advances in *lockstep*: every
robot gets waypoint ``t + 1`` once every robot is within the goal threshold of
waypoint ``t`` (a formation keeps together; a robot that arrives early waits,
and a rotation's pivot simply stays).  Each robot's pose is recorded after
every simulator step, and the paper's sampled-exposure metric
(:func:`sraf.evaluate.exposure.sampled_exposure`) is evaluated on those recorded
trajectories.

**Coordinates.** Cell ``(r, c)`` of an ``H x W`` map with ``resolution`` metres
per cell and lower-left corner ``origin = (ox, oy)`` (as in ROS map_server) has
its centre at ``x = ox + (c + 1/2) res``, ``y = oy + (H - r - 1/2) res``
(:func:`sraf.formats.mapfiles.cell_to_world`).
Recorded trajectories are returned both in world coordinates (seconds, metres,
heading) and in cell coordinates ``(t, x = column, y = row)`` with time in
*nominal steps* (``resolution / speed`` seconds, the time an orthogonal move
takes at full speed).  That is the plan's own clock: the sampled exposure of a
plan drives every robot at one cell per time unit in lockstep, a step lasting
its longest move (:mod:`sraf.evaluate.exposure`), which is what IR-SIM's
``dash`` robots do here, so ``n_time`` means the same for both and a plan's
metric and its replay's differ only by how IR-SIM's controller drives.

**What IR-SIM does not model here.** Robots are drawn as squares of 0.8 cell but
collisions are ignored (``collision_mode: unobstructed``): neighbouring
formation members stand one cell apart, so their unit bodies touch by design.
The body read by the metric is always the axis-aligned unit square centred on
the robot (a differential-drive robot's heading is not used).  Threats are
not simulated by IR-SIM; the harm map is read by the metric, and drawn under
the robots in the GIF.
"""

from __future__ import annotations

import contextlib
import io
import math
import shutil
import tempfile
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import yaml

from ..errors import SettingsError
from ..files import atomic_write
from ..formats.mapfiles import cell_to_world
from ..model.harm import harm_of_plan
from ..model.maps import ThreatMap, as_threat_map
from ..model.timeline import MapStack
from ..notebook import render
from ..optional import require
from ..settings import settings_of
from .exposure import DEFAULT_N_POINTS, DEFAULT_N_TIME, SampledExposure, plan_cells, sampled_exposure

__all__ = ["Replay", "replay", "world_yaml", "KINEMATICS"]

KINEMATICS = ("omni", "diff")

@dataclass(frozen=True)
class Replay:
    """What the simulated robots drove, and its sampled exposure.

    Attributes
    ----------
    trajectories : tuple of ndarray
        Per robot, rows ``(t, x, y)`` in cell coordinates (``x`` = column, ``y`` =
        row; ``t`` in nominal steps), the input :func:`sraf.evaluate.exposure.sampled_exposure` takes.
    world_trajectories : tuple of ndarray
        Per robot, rows ``(seconds, x, y, heading)`` in world coordinates.
    exposure : SampledExposure
        The sampled-exposure metric of ``trajectories``.
    arrived : bool
        Every robot reached every waypoint (within ``goal_threshold``) before its time limit.
    sim_steps : int
        Simulator steps taken.
    sim_time : float
        Seconds of simulated time.
    kinematics : str
        ``omni`` or ``diff``.
    world : str
        The IR-SIM world file (YAML) the replay ran.
    gif : str or None
        Path of the saved animation.
    """

    trajectories: tuple[np.ndarray, ...]
    world_trajectories: tuple[np.ndarray, ...]
    exposure: SampledExposure
    arrived: bool
    sim_steps: int
    sim_time: float
    kinematics: str
    world: str
    gif: str | None = None

    def to_dict(self) -> dict:
        """JSON-ready summary (trajectories included, in world coordinates)."""
        return {
            "exposure": self.exposure.to_dict(), "arrived": self.arrived, "sim_steps": self.sim_steps,
            "sim_time": self.sim_time, "kinematics": self.kinematics, "gif": self.gif,
            "world_trajectories": [tr.tolist() for tr in self.world_trajectories],
        }


def _robot_color(i: int) -> str:
    """Robot ``i``'s colour in the world file and the GIF: the plan pictures' (registered by :mod:`sraf.plot.notebook`)."""
    return render("replay", "color", i)


def _world_to_cell_coords(tmap: ThreatMap, x, y) -> tuple[np.ndarray, np.ndarray]:
    """Continuous cell coordinates ``(row, col)`` of world points (the inverse of :func:`sraf.formats.mapfiles.cell_to_world`).

    Not :func:`sraf.formats.mapfiles.world_to_cell`: that one names the cell a
    point lies in (integers, and an error off the map), while the metric needs
    where on the grid a robot is (fractions, and a robot that overshoots the
    edge is counted as ``outside``, not refused).
    """
    h, _ = tmap.shape
    res, (ox, oy) = tmap.resolution, tmap.origin
    return h - 0.5 - (np.asarray(y, dtype=float) - oy) / res, (np.asarray(x, dtype=float) - ox) / res - 0.5


def _import_irsim():
    """Import IR-SIM quietly: it prints its backend probing to stdout and switches matplotlib's backend."""
    import matplotlib

    before = matplotlib.get_backend()
    with contextlib.redirect_stdout(io.StringIO()):
        irsim = require("irsim", "sim", "the IR-SIM replay (sraf simulate)")
    if matplotlib.get_backend() != before:
        matplotlib.use(before)
    return irsim


def world_yaml(result_or_cells, tmap, *, kinematics: str = "omni", speed: float = 1.0, step_time: float = 0.1,
               goal_threshold: float | None = None) -> str:
    """The IR-SIM world file that replays a plan: one robot per formation member on its start cell."""
    if kinematics not in KINEMATICS:
        raise SettingsError(f"kinematics {kinematics!r} is unknown; choose one of {', '.join(KINEMATICS)}")
    if not (math.isfinite(speed) and speed > 0):
        raise SettingsError(f"speed must be a positive number of metres per second, got {speed!r}")
    if not (math.isfinite(step_time) and step_time > 0):
        raise SettingsError(f"step_time must be a positive number of seconds, got {step_time!r}")
    tmap = as_threat_map(tmap)
    cells = plan_cells(result_or_cells, tmap)
    h, w = tmap.shape
    res = tmap.resolution
    thr = _threshold(goal_threshold, speed, step_time)
    xs, ys = cell_to_world(tmap, cells[..., 0], cells[..., 1])
    robots = []
    for i in range(cells.shape[1]):
        heading = _heading(xs[:, i], ys[:, i])
        robot = {
            "name": f"robot_{i}",
            "kinematics": {"name": kinematics},
            "shape": {"name": "rectangle", "length": 0.8 * res, "width": 0.8 * res},
            "state": [float(xs[0, i]), float(ys[0, i]), heading],
            "goal": [float(xs[0, i]), float(ys[0, i]), heading],
            "goal_threshold": thr,
            "behavior": {"name": "dash"},
            # sraf's colour of robot i (as in its plan pictures) for the body and the driven trajectory
            "color": _robot_color(i),
            "plot": {"show_trajectory": True, "show_goal": False, "traj_color": _robot_color(i), "traj_width": 0.9},
        }
        if kinematics == "omni":
            robot["vel_max"] = [speed, speed]
            robot["vel_min"] = [-speed, -speed]
        else:
            # a quick turn keeps the drive's turning circle inside the goal threshold
            robot["vel_max"] = [speed, 8.0]
            robot["vel_min"] = [-speed, -8.0]
        robots.append(robot)
    world = {
        "world": {
            "height": float(h * res), "width": float(w * res), "step_time": float(step_time),
            "sample_time": float(step_time), "offset": [float(tmap.origin[0]), float(tmap.origin[1])],
            "collision_mode": "unobstructed",
        },
        "robot": robots,
    }
    return yaml.safe_dump(world, sort_keys=False)


def _threshold(goal_threshold, speed, step_time) -> float:
    # an omni robot moves speed*step_time per step: a threshold above half of that always stops it
    thr = 0.6 * speed * step_time if goal_threshold is None else float(goal_threshold)
    if not (math.isfinite(thr) and thr > 0):
        raise SettingsError(f"goal_threshold must be a positive number of metres, got {goal_threshold!r}")
    return thr


def _heading(xs: np.ndarray, ys: np.ndarray) -> float:
    """Direction of the first move (so a differential drive starts facing it), 0 if it never moves."""
    for x, y in zip(xs[1:], ys[1:]):
        if (x, y) != (xs[0], ys[0]):
            return float(math.atan2(y - ys[0], x - xs[0]))
    return 0.0


def replay(result_or_cells, tmap, *, kinematics: str = "omni", speed: float = 1.0, step_time: float = 0.1,
           goal_threshold: float | None = None, gif=None, frames_per_step: int = 3, max_seconds_per_step: float | None = None,
           n_time: int = DEFAULT_N_TIME, n_points: int = DEFAULT_N_POINTS, shielding: float | None = None,
           vulnerability=None) -> Replay:
    """Drive a plan in IR-SIM (headless, deterministic) and evaluate the trajectories the robots drove.

    Parameters
    ----------
    result_or_cells : PlanResult or cells ``(T + 1, k, 2)``
    tmap : ThreatMap or array_like
        Gives the world coordinates (``resolution``, ``origin``; 1 m cells at the
        origin for a bare array) and the harm the metric reads.
    kinematics : {"omni", "diff"}
        Omnidirectional or differential-drive robots.
    speed : float
        Top speed in metres per second.
    step_time : float
        Simulator time step in seconds.
    goal_threshold : float, optional
        Distance (metres) at which a waypoint counts as reached (default
        ``0.6 * speed * step_time``).
    gif : path, optional
        Save an animation there (written atomically).
    frames_per_step : int
        GIF frames per nominal step.
    max_seconds_per_step : float, optional
        Time limit per waypoint (default 10 nominal steps); a team that misses
        it moves on and the result has ``arrived=False``.
    n_time, n_points : int
        Sampling of the exposure metric (per nominal step, per body).
    shielding, vulnerability : optional
        The harm the metric reads, as :func:`sraf.plan` takes them (default: the plan's own);
        each robot reads its own field, with shielding its teammates where they drove.

    Returns
    -------
    Replay
    """
    stack = tmap if isinstance(tmap, MapStack) else None  # each plan step's map, read by the exposure below
    harm = harm_of_plan(result_or_cells, tmap if stack is None else stack.first, shielding=shielding,
                        vulnerability=vulnerability)
    tmap = as_threat_map(tmap) if stack is None else stack.first
    cells = plan_cells(result_or_cells, tmap)
    text = world_yaml(cells, tmap, kinematics=kinematics, speed=speed, step_time=step_time, goal_threshold=goal_threshold)
    thr = _threshold(goal_threshold, speed, step_time)
    nominal = tmap.resolution / speed  # seconds per orthogonal step at full speed
    limit = 10.0 * nominal if max_seconds_per_step is None else float(max_seconds_per_step)
    if not (math.isfinite(limit) and limit > 0):
        raise SettingsError(f"max_seconds_per_step must be positive, got {max_seconds_per_step!r}")
    max_sim = max(1, math.ceil(limit / step_time))
    frame_every = max(1, round(nominal / step_time / max(1, int(frames_per_step))))
    xs, ys = cell_to_world(tmap, cells[..., 0], cells[..., 1])
    k = cells.shape[1]

    irsim = _import_irsim()
    gif_path = Path(gif) if gif is not None else None
    with tempfile.TemporaryDirectory(prefix="sraf-irsim-") as tmp:
        world_file = Path(tmp) / "sraf_replay.yaml"
        world_file.write_text(text, encoding="utf-8")
        if gif_path is None:
            env = irsim.make(str(world_file), headless=True, log_level="ERROR", seed=0)
        else:
            env = irsim.make(str(world_file), display=False, save_ani=True, log_level="ERROR", seed=0)
        ended = False
        try:
            if gif_path is not None:
                env._path_manager.ani_buffer_path = str(Path(tmp) / "frames")
                env._path_manager.ani_path = str(Path(tmp) / "animation")
                caption = render("replay", "gif", (env, tmap, xs, ys, result_or_cells, stack))
            robots = env.robot_list
            if len(robots) != k:  # pragma: no cover - IR-SIM built another scene
                raise RuntimeError(f"IR-SIM created {len(robots)} robots for {k} formation members")
            rec = [[_state_row(0.0, r)] for r in robots]
            arrived, n_steps = True, 0
            step_ends = []  # when each plan step ended, in orthogonal-step times (what the exposure reads)
            if gif_path is not None:
                caption(0, rec)
                env.render(figure_kwargs={"dpi": 60})
            for s in range(1, cells.shape[0]):
                goals = [[float(xs[s, i]), float(ys[s, i]), 0.0] for i in range(k)]
                for r, g in zip(robots, goals):
                    r.set_goal(g)
                # a wait (every robot stays) lasts one orthogonal step's time, as the plan counts it
                hold = max(1, round(nominal / step_time)) if (cells[s] == cells[s - 1]).all() else 0
                for _ in range(max_sim):
                    if hold == 0 and all(r.check_arrive(g, thr) for r, g in zip(robots, goals)):
                        break
                    hold = max(0, hold - 1)
                    env.step()
                    n_steps += 1
                    for row, r in zip(rec, robots):
                        row.append(_state_row(n_steps * step_time, r))
                    if gif_path is not None and n_steps % frame_every == 0:
                        caption(s, rec)
                        env.render(figure_kwargs={"dpi": 60})
                else:
                    arrived = arrived and all(r.check_arrive(g, thr) for r, g in zip(robots, goals))
                step_ends.append(n_steps * step_time / nominal)
            if gif_path is None:
                env.end(0)
                ended = True
            else:
                caption(cells.shape[0] - 1, rec)
                env.render(figure_kwargs={"dpi": 60})
                with warnings.catch_warnings():
                    # IR-SIM 2.12 reads its frames with the deprecated imageio.imread
                    warnings.filterwarnings("ignore", category=DeprecationWarning, module="imageio")
                    warnings.filterwarnings("ignore", message=".*ImageIO v3.*", category=DeprecationWarning)
                    env.end(0, ani_name="replay", suffix=".gif")
                ended = True
                produced = Path(tmp) / "animation" / "replay.gif"
                if not produced.is_file():  # pragma: no cover - IR-SIM saved no frames
                    raise RuntimeError("IR-SIM saved no animation")
                gif_path.parent.mkdir(parents=True, exist_ok=True)
                atomic_write(gif_path, lambda p: shutil.copyfile(produced, p))
        finally:
            if not ended:
                # a replay that failed partway closes its figure and logger too, and saves no animation
                env.save_ani = False
                env.end(0)
    world_trajs = tuple(np.array(r, dtype=np.float64) for r in rec)
    cell_trajs = []
    for tr in world_trajs:
        rows, cols = _world_to_cell_coords(tmap, tr[:, 1], tr[:, 2])
        cell_trajs.append(np.column_stack([tr[:, 0] / nominal, cols, rows]))
    exposure = (sampled_exposure(cell_trajs, harm, n_time=n_time, n_points=n_points) if stack is None else
                sampled_exposure(cell_trajs, stack, n_time=n_time, n_points=n_points, step_ends=step_ends,
                                 after=settings_of(result_or_cells).after,
                                 shielding=harm.shielding, vulnerability=harm.vulnerability))
    return Replay(
        trajectories=tuple(cell_trajs),
        world_trajectories=world_trajs,
        exposure=exposure,
        arrived=bool(arrived),
        sim_steps=n_steps,
        sim_time=n_steps * step_time,
        kinematics=kinematics,
        world=text,
        gif=str(gif_path) if gif_path is not None else None,
    )


def _state_row(t: float, robot) -> list[float]:
    st = np.asarray(robot.state, dtype=float).ravel()
    return [t, float(st[0]), float(st[1]), float(st[2]) if st.size > 2 else 0.0]
