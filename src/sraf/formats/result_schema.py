"""The JSON of ``sraf plan``, ``compare`` and ``front --json``, read back and checked against a schema written in code.

``sraf view`` reads what a user may have edited by hand.  :func:`read_result`
parses strict JSON only (no ``Infinity`` or ``NaN`` literal, no key given twice
in one object, no nesting too deep for the parser) and checks every key the
viewer uses before any of it is used: a wrong value is one
:class:`ResultError` naming the file and the key, e.g.
``RESULT.json: poses[3]: expected [layer, row, col] of ints, got [0, 1]``.
Keys it does not know are left alone (later versions may add some).

>>> check_result({"poses": [[0, 1, 2]], "cells": [[[1, 2]]]}, "r.json")
'plan'
>>> check_result({"poses": [[0, 1]], "cells": [[[1, 2]]]}, "r.json")
Traceback (most recent call last):
...
sraf.formats.result_schema.ResultError: r.json: poses[0]: expected [layer, row, col] of ints, got [0, 1]
"""

from __future__ import annotations

import json
import math
import os
import sys

from ..errors import SrafError
from ..model.moves import MODELS, TEAM_CRITERIA
from ..model.timeline import AFTER
from .mapfiles import check_input_file

__all__ = ["ResultError", "read_result", "check_result"]

#: the largest layer, row, column, step or count a result may hold (any real map is far below)
MAX_INDEX = 2**31 - 1


class ResultError(SrafError):
    """A result file is not JSON of sraf plan / compare / front, or one of its keys is wrong (the message names it)."""


class _Fail(Exception):
    def __init__(self, path: tuple, what: str):
        super().__init__(what)
        self.path, self.what = path, what


class _NotJson:
    """What the parser read for a literal strict JSON has no value for (``Infinity``, ``-Infinity``, ``NaN``)."""

    def __init__(self, text: str, what: str):
        self.text, self.what = text, what


def _where(path: tuple) -> str:
    out = ""
    for key in path:
        out += f"[{key}]" if isinstance(key, int) else (f".{key}" if out else str(key))
    return out


def _shown(v) -> str:
    if isinstance(v, _NotJson):
        return v.text
    if isinstance(v, float) and not math.isfinite(v):
        return "a number beyond the range of floats"  # 1e400 reads as inf
    if isinstance(v, int) and not isinstance(v, bool) and abs(v) >= 10**15:
        return f"an integer of {len(str(abs(v)))} digits"
    try:
        s = json.dumps(v, allow_nan=False, default=str)
    except (ValueError, TypeError):
        s = repr(v)
    return s if len(s) <= 60 else s[:57] + "..."


def _fail(path: tuple, what: str, v):
    raise _Fail(path, f"expected {what}, got {_shown(v)}")


# ----------------------------------------------------------------------------- schema nodes


class _Node:
    """A check of one value: ``ok(v)`` says whether it passes (fast, no path), ``check(v, path)`` raises where it fails."""

    what = "a value"

    def ok(self, v) -> bool:
        raise NotImplementedError

    def check(self, v, path) -> None:
        if not self.ok(v):
            _fail(path, self.what, v)


class _Int(_Node):
    def __init__(self, lo: int = 0, hi: int = MAX_INDEX, what: str | None = None):
        self.lo, self.hi = lo, hi
        self.what = what or (f"an integer from {lo} to {hi}" if hi < MAX_INDEX else f"an integer >= {lo}")

    def ok(self, v) -> bool:
        return type(v) is int and self.lo <= v <= self.hi


class _Num(_Node):
    def __init__(self, lo: float = -math.inf, hi: float = math.inf, what: str | None = None):
        self.lo, self.hi = lo, hi
        self.what = what or ("a number" + (f" from {lo:g} to {hi:g}" if math.isfinite(lo) and math.isfinite(hi)
                                           else f" >= {lo:g}" if math.isfinite(lo) else ""))

    def ok(self, v) -> bool:
        if type(v) is float:
            return math.isfinite(v) and self.lo <= v <= self.hi  # 1e400 reads as inf
        return type(v) is int and abs(v) < 10**300 and self.lo <= v <= self.hi


class _Log(_Node):
    """A natural log of a probability: a number <= 0, or ``"-inf"`` (how sraf writes ln 0 in strict JSON)."""

    what = 'a log of a probability (a number <= 0, or "-inf")'

    def ok(self, v) -> bool:
        if type(v) is float:
            return -math.inf < v <= 0.0
        return v == "-inf" or (type(v) is int and -10**300 < v <= 0)


class _Loss(_Node):
    """A ``-ln`` of a probability: a number >= 0, or ``"inf"`` (how sraf writes ``-ln 0`` in strict JSON)."""

    what = 'a loss (a number >= 0, or "inf")'

    def ok(self, v) -> bool:
        if type(v) is float:
            return 0.0 <= v < math.inf
        return v == "inf" or (type(v) is int and 0 <= v < 10**300)


class _Str(_Node):
    def __init__(self, choices=None):
        self.choices = choices
        self.what = "a string" if choices is None else "one of " + ", ".join(map(str, choices))

    def ok(self, v) -> bool:
        return isinstance(v, str) and (self.choices is None or v in self.choices)


class _Bool(_Node):
    what = "true or false"

    def ok(self, v) -> bool:
        return isinstance(v, bool)


class _Opt(_Node):
    """``node`` or null."""

    def __init__(self, node):
        self.node, self.what = node, f"{node.what}, or null"

    def ok(self, v) -> bool:
        return v is None or self.node.ok(v)

    def check(self, v, path) -> None:
        if v is None:
            return
        try:
            self.node.check(v, path)
        except _Fail as exc:
            if exc.path == path:  # the value itself, not one of its items: say null would do too
                _fail(path, self.what, v)
            raise


class _Either(_Node):
    def __init__(self, *nodes, what: str):
        self.nodes, self.what = nodes, what

    def ok(self, v) -> bool:
        return any(node.ok(v) for node in self.nodes)


class _Ints(_Node):
    """A list of ``n`` integers in ``lo .. hi`` (a pose, a cell): one check of the whole list, named as such."""

    def __init__(self, n: int, what: str, lo: int = 0, hi: int = MAX_INDEX):
        self.n, self.what, self.lo, self.hi = n, what, lo, hi

    def ok(self, v) -> bool:
        if type(v) is not list or len(v) != self.n:
            return False
        lo, hi = self.lo, self.hi
        for x in v:
            if type(x) is not int or x < lo or x > hi:
                return False
        return True


class _List(_Node):
    def __init__(self, item: _Node, what: str, min_len: int = 0):
        self.item, self.what, self.min_len = item, what, min_len

    def ok(self, v) -> bool:
        return type(v) is list and len(v) >= self.min_len and all(map(self.item.ok, v))

    def check(self, v, path) -> None:
        if type(v) is not list or len(v) < self.min_len:
            _fail(path, self.what, v)
        ok = self.item.ok  # the fast test of each item; the path is made only for the one that fails
        for i, x in enumerate(v):
            if not ok(x):
                self.item.check(x, (*path, i))


class _Obj(_Node):
    def __init__(self, fields: dict, what: str, required: tuple = ()):
        self.fields, self.what, self.required = fields, what, required

    def ok(self, v) -> bool:
        try:
            self.check(v, ())
        except _Fail:
            return False
        return True

    def check(self, v, path) -> None:
        if type(v) is not dict:
            _fail(path, self.what, v)
        for key in self.required:
            if key not in v:
                raise _Fail(path, f"has no {key!r} ({self.what} needs {', '.join(map(repr, self.required))})")
        for key, node in self.fields.items():
            if key in v:
                node.check(v[key], (*path, key))


# ----------------------------------------------------------------------------- the documents

_PROB = _Num(0.0, 1.0)
_LOG = _Log()
_OBJECT = _Obj({}, "an object")
_POSES = _List(_Ints(3, "[layer, row, col] of ints"), "a non-empty list of poses [layer, row, col]", 1)
_CELLS = _List(_List(_Ints(2, "[row, col] of ints"), "a non-empty list of cells [row, col], one per robot", 1),
               "a non-empty list of steps, each a list of cells [row, col]", 1)
_STEP_LOGS = _Opt(_List(_List(_LOG, "a list of logs, one per robot"), "a list of rows of logs, one per step"))
_LOSS_ROWS = _List(_List(_Loss(), "a list of losses, one per source"), "a list of rows of losses")
_LOSSES = _Obj({
    "sources": _List(_Str(), "a non-empty list of source names", 1),
    "by_robot": _LOSS_ROWS,
    "by_step": _LOSS_ROWS,
    "total": _List(_Loss(), "a list of losses, one per source"),
}, "an object of losses (sources, by_robot, by_step, total)", ("sources", "by_robot", "by_step", "total"))
_SETTINGS = _Obj({
    "map": _Opt(_Str()),
    "map_shape": _Ints(2, "[rows, cols] of positive ints", lo=1),
    "team": _Str(TEAM_CRITERIA),
    "path": _Str(("pts", "pmm")),
    "model": _Str(MODELS),
    "after": _Str(AFTER),
    "formation": _Str(),
    "robots": _Int(1),
    "spacing": _Int(1),
    "connectivity": _Int(1, 64),
    "rotation_step": _Int(0, 360),
    "horizon": _Opt(_Int(0)),
    "maps": _Int(1),
    "wait": _Opt(_Bool()),
    "sensing_range": _Num(0.0),
}, "an object of settings")
_THREAT = _Obj({
    "position": _List(_Num(), "[row, col] numbers", 2),
    "row": _Num(), "col": _Num(),
    "range": _Num(0.0),
    "profile": _Str(),
    "p_exist": _PROB, "p_harm": _PROB,
    "line_of_sight": _Bool(),
}, "an object with position and range", ("range",))
_FORMATION = _Either(_Str(), _Obj({
    "name": _Str(),
    "offsets": _List(_Ints(2, "[dr, dc] of ints", lo=-MAX_INDEX), "a list of offsets [dr, dc]"),
    "spacing": _Int(1),
    "sensing_range": _Num(0.0),
    "rotation_step": _Int(0, 360),
}, "an object with a name and offsets"), what="a formation: its name, or an object with a name and offsets")
_PLAN_FIELDS = {
    "objective": _Opt(_PROB), "log_objective": _Opt(_LOG),
    "pts_value": _Opt(_PROB), "log_pts_value": _Opt(_LOG),
    "team_survival": _Opt(_PROB), "log_team_survival": _Opt(_LOG),
    "robot_survival": _Opt(_List(_PROB, "a list of probabilities, one per robot")),
    "expected_survivors": _Opt(_Num(0.0)),
    "steps": _Int(0),
    "poses": _POSES,
    "cells": _CELLS,
    "formation": _FORMATION,
    "layers": _OBJECT,
    "settings": _SETTINGS,
    "step_log_survival": _STEP_LOGS,
    "threats": _Opt(_List(_THREAT, "a list of threats")),
    "stats": _OBJECT,
    "shapes": _Opt(_List(_Int(0), "a list of shape indices, one per pose")),
    "reshape": _List(_OBJECT, "a list of formations"),
    "map_steps": _List(_Int(0), "a list of map indices, one per pose"),
    "losses": _LOSSES,
}
_PLAN = _Obj(_PLAN_FIELDS, "a plan (the output of sraf plan --json)", ("poses", "cells"))
_COMPARE = _Obj({"best": _PLAN, "table": _List(_OBJECT, "a list of rows"), "sort": _Str()},
                "a comparison (the output of sraf compare --json)", ("best",))
_POINT = _Obj({**_PLAN_FIELDS, "steps": _Int(0), "plan": _PLAN},
              "a point of a front (steps, objective, poses, cells)", ("steps",))
_FRONT = _Obj({"points": _List(_POINT, "a non-empty list of points", 1), "horizon": _Opt(_Int(0)),
               "settings": _SETTINGS, "stats": _OBJECT}, "a front (the output of sraf front --json)", ("points",))


def _check_plan(plan: dict, path: tuple) -> None:
    """What a schema of each key alone cannot say: the poses, cells, logs and shapes agree in length."""
    poses, cells = plan.get("poses"), plan.get("cells")
    if poses is None or cells is None:
        raise _Fail(path, "has no 'poses' and 'cells' (a plan needs both)")
    if len(cells) != len(poses):
        raise _Fail((*path, "cells"), f"expected one step per pose ({len(poses)}), got {len(cells)} steps")
    k = len(cells[0])
    for t, step in enumerate(cells):
        if len(step) != k:
            raise _Fail((*path, "cells", t), f"expected {k} robots as in step 0, got {len(step)}")
    rows = plan.get("step_log_survival")
    if rows:
        if len(rows) not in (len(poses), len(poses) - 1):
            raise _Fail((*path, "step_log_survival"), f"expected a row per pose ({len(poses)}) or per move "
                                                      f"({len(poses) - 1}), got {len(rows)} rows")
        for t, row in enumerate(rows):
            if len(row) != k:
                raise _Fail((*path, "step_log_survival", t), f"expected {k} logs (one per robot), got {len(row)}")
    for key in ("shapes", "map_steps"):
        if plan.get(key) is not None and len(plan[key]) != len(poses):
            raise _Fail((*path, key), f"expected one value per pose ({len(poses)}), got {len(plan[key])}")
    if plan.get("losses") is not None:
        _check_losses(plan["losses"], rows, len(poses), k, (*path, "losses"))


def _check_losses(losses: dict, rows, poses: int, k: int, path: tuple) -> None:
    """The losses agree with the plan: a row per robot, a row per row of step_log_survival, an entry per source."""
    n = len(losses["sources"])
    by_robot, by_step = losses["by_robot"], losses["by_step"]
    if len(by_robot) != k:
        raise _Fail((*path, "by_robot"), f"expected {k} rows (one per robot), got {len(by_robot)}")
    want = (len(rows),) if rows else (poses, poses - 1)
    if len(by_step) not in want:
        raise _Fail((*path, "by_step"), f"expected a row per row of step_log_survival ({want[0]}), "
                                        f"got {len(by_step)} rows")
    for key, table in (("by_robot", by_robot), ("by_step", by_step)):
        for t, row in enumerate(table):
            if len(row) != n:
                raise _Fail((*path, key, t), f"expected one entry per source ({n}), got {len(row)}")
    if len(losses["total"]) != n:
        raise _Fail((*path, "total"), f"expected one entry per source ({n}), got {len(losses['total'])}")


def check_result(data, label: str) -> str:
    """``"plan"``, ``"compare"`` or ``"front"``: which document ``data`` is, once every key the viewer reads is checked.

    Raises :class:`ResultError` (``label: key: expected ..., got ...``) on the first wrong key.
    """
    try:
        if not isinstance(data, dict):
            _fail((), "an object (the output of sraf plan, compare or front --json)", data)
        if "points" in data:
            kind = "front"
            _FRONT.check(data, ())
            for n, point in enumerate(data["points"]):
                if "plan" in point:
                    _check_plan(point["plan"], ("points", n, "plan"))
                else:
                    _check_plan(point, ("points", n))
        elif "best" in data:
            kind = "compare"
            _COMPARE.check(data, ())
            _check_plan(data["best"], ("best",))
        elif "poses" in data or "cells" in data:
            kind = "plan"
            _PLAN.check(data, ())
            _check_plan(data, ())
        else:
            raise ResultError(f"{label}: no plan in it: expected the output of sraf plan --json (poses, cells), "
                              "compare --json (best) or front --json (points)")
    except _Fail as exc:
        where = _where(exc.path)
        raise ResultError(f"{label}: {where + ': ' if where else ''}{exc.what}") from None
    return kind


def _strict(text: str, label: str):
    """``json.loads`` of strict JSON, every departure from it one :class:`ResultError` (naming the key where it can)."""
    found: list[_NotJson] = []

    def constant(text: str) -> _NotJson:
        found.append(_NotJson(text, f'{text} is not a JSON number (sraf writes ln 0 as "-inf")'))
        return found[-1]

    def pairs(items):
        out = {}
        for k, v in items:
            if k in out:
                raise ResultError(f"{label}: key {k!r} is given twice in one object")
            out[k] = v
        return out

    try:
        data = json.loads(text, parse_constant=constant, object_pairs_hook=pairs)
    except ResultError:
        raise
    except json.JSONDecodeError as exc:
        raise ResultError(f"{label}: not JSON ({exc.msg} at line {exc.lineno} column {exc.colno})") from None
    except RecursionError:
        raise ResultError(f"{label}: not a result of sraf: lists or objects nested too deeply to read") from None
    except ValueError:  # Python's own limit on the digits of an integer
        raise ResultError(f"{label}: not a result of sraf: an integer of more than {sys.get_int_max_str_digits()} "
                          "digits") from None
    if found:
        path = _find(data, found[0])
        raise ResultError(f"{label}: {_where(path) + ': ' if path else ''}{found[0].what}")
    return data


def _find(data, target) -> tuple:
    """The path to ``target`` in ``data`` (iteratively: the document may be deep)."""
    stack = [((), data)]
    while stack:
        path, v = stack.pop()
        if v is target:
            return path
        if isinstance(v, dict):
            stack.extend(((*path, k), x) for k, x in v.items())
        elif isinstance(v, list):
            stack.extend(((*path, i), x) for i, x in enumerate(v))
    return ()


def read_result(path) -> tuple[str, dict]:
    """``(kind, document)`` of a result file (``kind`` as :func:`check_result`), checked before any of it is used.

    The path must be a regular file (a named pipe would block the reader
    forever); every failure is a :class:`ResultError` naming the file.
    """
    if not os.path.lexists(path):
        raise ResultError(f"{path}: no such file")
    path = check_input_file(path, "result file", ResultError)
    try:
        text = path.read_bytes().decode("utf-8")
    except UnicodeDecodeError:
        raise ResultError(f"{path}: not a text file (not UTF-8); expected the JSON of sraf plan/compare/front") from None
    except OSError as exc:
        raise ResultError(f"{path}: cannot read ({exc.strerror or exc})") from None
    data = _strict(text, str(path))
    return check_result(data, str(path)), data
