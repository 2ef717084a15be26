"""A plan viewer in the browser: one self-contained HTML file (no network, everything inline).

The file shows the threat map (rendered once to a PNG image: one pixel per
cell, not one element per cell, so a 1000x1000 map stays responsive), each
robot's path in its own colour (:data:`sraf.plot.style.ROBOT_COLORS`), a step
slider with play/pause, the team's and each robot's survival so far at the
current step, the harm of the cell under the mouse, the rotation / reshape /
wait steps, threats with their ranges and lines of sight, the map of the
current step for a stack of maps, and for a front (``sraf front --json``) a
chart whose points open their plan.

The page's data is one JSON object inline; the harm values for the hover are
float32, deflated and base64-encoded (the browser inflates them with its own
``DecompressionStream``).  A Content-Security-Policy forbids every network
request.  Inputs are read defensively, as in :mod:`sraf.plot.style`: a
:class:`~sraf.search.planner.PlanResult`, the dict of its ``--json``, or a
front's ``{"points": [...]}``.
"""

from __future__ import annotations

import base64
import html
import io
import json
import math
import re
import zlib
from importlib import resources
from pathlib import Path

import numpy as np
from PIL import Image

from ..errors import SrafError
from ..files import atomic_write
from ..model.maps import Threat, ThreatMap
from ..model.sight import blocks
from ..model.survival import step_log_survival
from ..numbers import fmt_prob
from .style import ROBOT_COLORS, harm_stack, map_index, plan_threats, sight_bits, step_marks

__all__ = ["ViewerError", "plan_html", "front_html", "comparison_html", "viewer_html", "save_html", "check_html_path",
           "plan_payload", "inline_html"]

OBSTACLE_RGB = (140, 140, 140)


class ViewerError(SrafError):
    """The viewer cannot be made from what it was given (no plan in the JSON, a map of another shape, ...)."""


def check_html_path(path) -> Path:
    """``path`` as a Path if it ends in .html (or .htm) in an existing directory."""
    path = Path(path)
    if path.suffix.lower() not in (".html", ".htm"):
        raise ViewerError(f"{path}: a viewer is an .html file, not {path.suffix or '(no extension)'!r}")
    if not (path.parent if str(path.parent) else Path(".")).is_dir():
        raise ViewerError(f"{path}: directory {path.parent} does not exist")
    if path.is_dir():
        raise ViewerError(f"{path}: is a directory")
    return path


# --------------------------------------------------------------------------- the map

def _palette() -> list[int]:
    from .plans import HARM_CMAP

    # 255 harm levels (index = round(254 * harm)) and the obstacle grey at 255
    rgb = (np.asarray(HARM_CMAP(np.linspace(0.0, 1.0, 255)))[:, :3] * 255).round().astype(np.uint8)
    return rgb.ravel().tolist() + list(OBSTACLE_RGB)


def _map_png(harm: np.ndarray, obstacles: np.ndarray | None, palette: list[int]) -> str:
    index = np.rint(np.clip(harm, 0.0, 1.0) * 254).astype(np.uint8)
    if obstacles is not None:
        index[obstacles] = 255
    img = Image.fromarray(index, mode="P")
    img.putpalette(palette)
    buf = io.BytesIO()
    img.save(buf, format="PNG", optimize=False, compress_level=6)
    return "data:image/png;base64," + base64.b64encode(buf.getvalue()).decode("ascii")


def _blob(arr: np.ndarray) -> dict:
    raw = np.ascontiguousarray(arr).tobytes()
    packed = zlib.compress(raw, 6)
    if len(packed) < len(raw):
        return {"codec": "deflate", "data": base64.b64encode(packed).decode("ascii")}
    return {"codec": "raw", "data": base64.b64encode(raw).decode("ascii")}


def _maps_payload(tmap) -> tuple[dict, np.ndarray, np.ndarray | None]:
    stack, obstacles = harm_stack(tmap)
    if stack.ndim != 3 or stack.size == 0 or not np.isfinite(stack).all():
        raise ViewerError(f"the map must be a finite grid (H, W) or a stack (T, H, W), got shape {stack.shape}")
    palette = _palette()
    maps = [{"png": _map_png(m, obstacles, palette), "harm": _blob(m.astype("<f4"))} for m in stack]
    data = {"shape": list(stack.shape[1:]), "maps": maps,
            "obstacles": _blob(obstacles.astype(np.uint8)) if obstacles is not None and obstacles.any() else None}
    return data, stack, obstacles


# --------------------------------------------------------------------------- a plan

def _as_dict(plan) -> dict:
    if isinstance(plan, dict):
        return plan
    d = plan.to_dict()
    for extra in ("shapes", "threats"):  # later models' fields, when the result has them
        v = getattr(plan, extra, None)
        if v is not None and extra not in d:
            d[extra] = list(v)
    return d


def _log(x) -> float:
    return float(x) if not isinstance(x, str) else float(x)  # "-inf" in strict JSON


def _so_far(plan: dict, cells: np.ndarray, stack: np.ndarray) -> tuple[np.ndarray | None, str]:
    """Each robot's cumulative ``ln`` survival per pose, and where the values come from."""
    rows = plan.get("step_log_survival")
    model = (plan.get("settings") or {}).get("model") or plan.get("model")
    note = ""
    if rows:
        try:
            rows = np.array(rows, dtype=object).astype(float).reshape(len(rows), -1)  # "-inf" strings too
        except (TypeError, ValueError):
            raise ViewerError("step_log_survival is not a table of numbers, one row per step") from None
        if np.isnan(rows).any() or (rows > 0).any():
            raise ViewerError("step_log_survival holds a NaN or a positive log (a survivability above 1)")
        note = "the planner's own per-step values"
    elif model is not None and len(stack) == 1:
        try:
            rows = step_log_survival(ThreatMap(stack[0]), cells, model)
        except SrafError:
            return None, ""
        note = "re-evaluated on this map"
    else:
        return None, ""
    if rows.shape[1] != cells.shape[1]:
        raise ViewerError(f"step_log_survival has {rows.shape[1]} robots per step, the cells {cells.shape[1]}")
    cum = np.cumsum(rows, axis=0)  # ln s <= 0: sums of -inf stay -inf, never NaN
    if len(cum) == len(cells) - 1:  # a row per move (continuous): nothing before the first move
        cum = np.concatenate([np.zeros((1, cum.shape[1])), cum])
    if len(cum) != len(cells):
        raise ViewerError(f"step_log_survival has {len(rows)} rows for {len(cells)} poses")
    return cum, f"{model} model, {note}" if model else note


def _jlog(v: float):
    return None if v == -math.inf else float(v)  # JSON has no -inf: null is survival 0


def _losses_payload(plan: dict, n_poses: int) -> dict | None:
    """What the page shows of ``losses`` (docs/model.md §6.3): each source's loss per step, its colour, its total."""
    from .plans import loss_colors

    lo = plan.get("losses")
    if not isinstance(lo, dict) or not lo.get("by_step") or not lo.get("sources"):
        return None
    names = [str(x) for x in lo["sources"]]
    try:
        rows = np.array(lo["by_step"], dtype=object).astype(float).reshape(len(lo["by_step"]), -1)  # "inf" too
    except (TypeError, ValueError):
        raise ViewerError("losses.by_step is not a table of numbers, one row per step") from None
    if rows.shape[1] != len(names) or len(rows) not in (n_poses, n_poses - 1) or np.isnan(rows).any() \
            or (rows < 0).any():
        raise ViewerError(f"losses.by_step must hold a loss >= 0 per source ({len(names)}) for each step")
    total = rows.sum(axis=0)
    shown = [s for s in range(len(names)) if total[s] > 0]
    team = ((plan.get("settings") or {}).get("team"))
    listed = plan.get("threats") or []

    def label(name: str) -> str:  # a threat with where it stands, as the PNG's legend
        kind, _, t = name.partition(" ")
        if kind != "threat" or not t.isdigit() or int(t) >= len(listed) or not isinstance(listed[int(t)], dict):
            return name
        th = listed[int(t)]
        try:
            r, c = (float(x) for x in th["position"])
        except (KeyError, TypeError, ValueError):
            return name
        return f"{name} at ({r:g}, {c:g})" + (", line of sight" if th.get("line_of_sight") else "")

    return {"sources": [names[s] for s in shown], "labels": [label(names[s]) for s in shown],
            "colors": [loss_colors(names)[s] for s in shown],
            "by_step": [[None if math.isinf(v) else float(v) for v in row[shown]] for row in rows],
            "offset": n_poses - len(rows),  # pose t shows row t - offset (continuous: the move into pose t)
            "whom": "each step's weakest robot" if team == "tsvi" else "the team"}


def _plan_threat_values(plan: dict) -> list:
    """The plan's own threats as Threat values (what decides whether a threat reaches a robot), where they read."""
    out = []
    for t in plan.get("threats") or ():
        if isinstance(t, Threat):
            out.append(t)
            continue
        try:
            out.append(Threat(tuple(t["position"]), float(t["range"]), t.get("profile", "linear"),
                              float(t.get("p_exist", 1.0)), float(t.get("p_harm", 1.0)),
                              bool(t.get("line_of_sight", False))))
        except (KeyError, TypeError, ValueError, SrafError):
            continue
    return out


def shield_bits(plan: dict, tracks, sight: list[str], cells: np.ndarray) -> list[list[int]]:
    """Per pose, for each line-of-sight threat and robot (the order of :func:`sraf.plot.style.sight_bits`), the
    teammate that shields that line (docs/model.md §5.1), or -1: what the PNG dashes in that teammate's colour.

    As :func:`sraf.model.harm.pose_exposure` counts shields: only with shielding above 0, for a robot the
    threat reaches (in its range with harm above 0, seen past the obstacles), the first teammate whose cell
    the segment from the threat to the robot crosses.
    """
    shielding = float((plan.get("settings") or {}).get("shielding") or 0.0)
    los = [t for t in tracks if t.line_of_sight]
    if shielding <= 0.0 or not los or not sight:
        return []
    known = {(float(t.position[0]), float(t.position[1]), float(t.range)): t for t in _plan_threat_values(plan)
             if t.line_of_sight}
    out = []
    for step, at in enumerate(cells.tolist()):
        row, s = [], 0
        for tr in los:
            pr, pc = (float(x) for x in tr.positions[min(step, len(tr.positions) - 1)])
            th = known.get((pr, pc, float(tr.range))) or Threat((pr, pc), float(tr.range), "step", 1.0, 1.0, True)
            for i, (r, c) in enumerate(at):
                by = -1
                if sight[step][s] != "1" and float(th.harm_at(np.float64(r), np.float64(c))) > 0.0:
                    by = next((j for j, (rj, cj) in enumerate(at) if j != i and blocks(pr, pc, float(r), float(c), rj, cj)),
                              -1)
                row.append(by)
                s += 1
        out.append(row)
    return out


def plan_payload(plan, stack: np.ndarray, obstacles: np.ndarray | None, *, threats=None, title: str | None = None,
                 tmap=None) -> dict:
    """What the page needs of one plan (cells, survival so far, marks, threats, sight lines, map per step).

    The threats are :func:`sraf.plot.style.plan_threats` of ``threats``, ``tmap`` and the plan: the ones the
    PNG figures draw; a patrolling threat has its position at each step (``track``).
    """
    plan = _as_dict(plan)
    try:
        cells = np.asarray(plan["cells"], dtype=np.int64)
        poses = [tuple(int(x) for x in p) for p in plan["poses"]]
    except (KeyError, TypeError, ValueError) as exc:
        raise ViewerError(f"not a plan: needs 'poses' and 'cells' ({exc})") from None
    if cells.ndim != 3 or cells.shape[2] != 2 or len(cells) != len(poses) or len(cells) == 0:
        raise ViewerError(f"not a plan: 'cells' must be steps x robots x 2 with one step per pose, got shape {cells.shape}")
    h, w = stack.shape[1:]
    if (cells < 0).any() or (cells[..., 0] >= h).any() or (cells[..., 1] >= w).any():
        raise ViewerError(f"the plan's cells leave the {h}x{w} map: is it the map the plan was made on?")
    settings = plan.get("settings") or {}
    cum, model_note = _so_far(plan, cells, stack)
    after = settings.get("after", "hold")
    tracks = plan_threats(threats, tmap, {**plan, "poses": poses})
    sight = sight_bits(tracks, obstacles, cells)
    form = plan.get("formation") or {}
    name = form.get("name", "plan") if isinstance(form, dict) else str(form)
    k = cells.shape[1]
    obj, log_obj = plan.get("objective"), plan.get("log_objective")
    head = [f"objective {fmt_prob(float(obj), _log(log_obj) if log_obj is not None else None)}"] if obj is not None else []
    if plan.get("team_survival") is not None:
        head.append(f"team survival {fmt_prob(float(plan['team_survival']), _log(plan.get('log_team_survival', 0.0)))}")
    crit = ", ".join(f"{key} {settings[key]}" for key in ("team", "path", "model") if settings.get(key))
    return {
        "title": title or (f"{name}, {k} robots, {len(cells) - 1} steps"
                           + (f" on {settings['map']}" if settings.get("map") else "")),
        "subtitle": "; ".join(x for x in (crit, ", ".join(head)) if x),
        "model_note": f"survival so far: {model_note}" if model_note else "",
        "cells": cells.tolist(),
        "team_log": None if cum is None else [_jlog(v) for v in cum.sum(axis=1)],
        "robot_log": None if cum is None else [[_jlog(v) for v in row] for row in cum],
        "marks": [{"step": m.step, "kind": m.kind, "robot": m.robot} for m in step_marks({**plan, "poses": poses})],
        "threats": [{"row": t.positions[0][0], "col": t.positions[0][1], "range": t.range,
                     "line_of_sight": t.line_of_sight, "track": [list(p) for p in t.positions] if t.moves else None}
                    for t in tracks],
        "sight": sight,
        "shield": shield_bits(plan, tracks, sight, cells),
        "losses": _losses_payload(plan, len(cells)),
        "map_index": [map_index(t, len(stack), after) for t in range(len(cells))],
    }


def viewer_html(plans, tmap, *, front=None, initial: int = 0, title: str = "sraf plan", threats=None) -> str:
    """The page for one or more plans on one map (``front``: the points of a front, one per plan)."""
    maps, stack, obstacles = _maps_payload(tmap)
    # threats given, else a plan's own (to_dict()["threats"]), else the map's (docs/model.md §5.1), when they have any
    plans = [plan_payload(p, stack, obstacles, threats=threats, tmap=tmap) for p in plans]
    if not plans:
        raise ViewerError("nothing to show: no plan")
    data = {**maps, "colors": list(ROBOT_COLORS), "plans": plans, "front": front, "initial": int(initial)}
    page = resources.files("sraf.plot").joinpath("viewer.html").read_text(encoding="utf-8")
    # one pass: a title holding "__DATA__" (a map file's name) stays text, and the data is never rescanned
    fill = {"__TITLE__": html.escape(title), "__DATA__": _script_json(data)}
    return re.sub("__TITLE__|__DATA__", lambda m: fill[m.group()], page)


def _script_json(data) -> str:
    """``data`` as JSON to put inside a ``<script>`` element: no character of it can end or change the element.

    ``</script>`` ends the element and ``<!--<script>`` makes the parser run past its end, so
    ``<``, ``>`` and ``&`` are written as JSON escapes (they occur only inside strings, where
    ``\\u003c`` is the same string); so are U+2028 and U+2029, line ends to older JavaScript parsers.
    """
    text = json.dumps(data, separators=(",", ":"), allow_nan=False)
    for ch, esc in (("<", "\\u003c"), (">", "\\u003e"), ("&", "\\u0026"), ("\u2028", "\\u2028"),
                    ("\u2029", "\\u2029")):
        text = text.replace(ch, esc)
    return text


def plan_html(result, tmap, *, threats=None, title: str | None = None) -> str:
    """One plan's viewer page (a PlanResult or its ``--json`` dict) on its map."""
    d = _as_dict(result)
    name = (d.get("settings") or {}).get("map")
    return viewer_html([d], tmap, title=title or f"sraf plan{f': {name}' if name else ''}", threats=threats)


def front_html(front, tmap, *, threats=None) -> str:
    """A front's page: the chart of (steps, objective), each point opening its plan (the last one first).

    ``front`` is ``sraf front --json``'s ``{"points": [...]}``, a list of points, or
    an object with ``points`` whose items have ``.steps``, ``.objective``,
    ``.log_objective`` and ``.plan``.
    """
    points = front.get("points") if isinstance(front, dict) else getattr(front, "points", front)
    points = list(points or [])
    if not points:
        raise ViewerError("the front has no points")
    plans, chart = [], []
    for n, p in enumerate(points):
        d = p if isinstance(p, dict) else None
        plan = d if d is not None else _as_dict(p.plan)
        if d is not None and "plan" in d and isinstance(d["plan"], dict):
            plan = d["plan"]
        get = (lambda key, p=p: p.get(key)) if isinstance(p, dict) else (lambda key, p=p: getattr(p, key, None))
        try:
            steps = int(get("steps"))
        except (TypeError, ValueError):
            raise ViewerError(f"front point {n} has no whole number of 'steps'") from None
        log_obj = get("log_objective")
        log_obj = math.log(float(get("objective"))) if log_obj is None and get("objective") else log_obj
        log_obj = None if log_obj is None else _log(log_obj)
        plans.append(plan)
        chart.append({"steps": steps, "log_objective": None if log_obj is None or log_obj == -math.inf else log_obj})
    return viewer_html(plans, tmap, front=chart, initial=len(plans) - 1, title="sraf front", threats=threats)


def comparison_html(comparison, tmap, *, threats=None) -> str:
    """A comparison's (or a formation choice's) page: its table, then the best plan's viewer."""
    rows = getattr(comparison, "rows", None) or getattr(comparison, "table", ())
    best = comparison.best
    table = "".join(
        f"<tr><td>{i}</td><td>{html.escape(str(r.formation))}</td><td>{r.rotation_step}</td>"
        f"<td>{html.escape(f'{r.team}/{r.path}/{r.model}')}</td>"
        f"<td>{html.escape(r.error) if r.error else fmt_prob(r.objective, r.log_objective)}</td>"
        f"<td>{'' if r.error else fmt_prob(r.team_survival, r.log_team_survival)}</td></tr>"
        for i, r in enumerate(rows, start=1))
    head = ("<table><tr><th>#</th><th>formation</th><th>rot</th><th>criteria</th><th>objective</th>"
            f"<th>team survival</th></tr>{table}</table>")
    page = plan_html(best, tmap, threats=threats, title="sraf compare: the best plan")
    return page.replace('<h1 id="title">', head + '<h1 id="title">', 1)


def inline_html(page: str, height: int = 860) -> str:
    """A viewer page as an ``<iframe srcdoc>``: how a notebook shows it (its ids and styles stay its own)."""
    return (f'<iframe srcdoc="{html.escape(page, quote=True)}" style="width:100%;height:{height}px;border:0" '
            'sandbox="allow-scripts"></iframe>')


def save_html(path, page: str) -> Path:
    """Write a viewer page atomically to ``path`` (.html)."""
    path = check_html_path(path)
    atomic_write(path, lambda p: Path(p).write_text(page, encoding="utf-8"))
    return path
