"""Output files of ``sraf plan`` (figures, animations, ROS 2 bags): one table of flags, checks and writers.

Each output is a row of :data:`OUTPUTS`: its flag, the check of its file name
(run while the command line is parsed, so a wrong extension, an existing bag
directory or a missing optional dependency is reported before any planning
work is done) and its writer (run by :func:`write_outputs` after a successful
plan, each file atomically).  A new kind of output file is one more row.

:func:`check_targets` is the one check, before any planning work, of every
output a command will write (these and the others: ``--save-scenario``,
``simulate --gif/--world``, ``experiment --db/--out``): none may name an input
file or another output, and each must be writable.
"""

from __future__ import annotations

import argparse
import os
import shutil
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from functools import partial
from pathlib import Path

from ..errors import SrafError
from ..progress import progress
from . import UsageError, wrote

__all__ = ["OUTPUTS", "OutputFlag", "Target", "add_output_arguments", "write_outputs", "write_all", "figure_path",
           "output_targets", "check_targets", "map_inputs", "check_map_outputs"]


def _as_type(check, what: str):
    """An argparse ``type=`` that turns a SrafError into argparse's one-line error."""
    def convert(value: str):
        try:
            return check(value)
        except SrafError as exc:
            raise argparse.ArgumentTypeError(str(exc)) from None
    convert.__name__ = what
    return convert


# The plotting and bag modules are imported only when their flag is used: matplotlib and
# rosbags cost a noticeable start-up time, and rosbags may not be installed at all.

def _check_figure(value: str) -> Path:
    from ..plot.plans import check_figure_path
    return check_figure_path(value)


def _check_animation(value: str) -> Path:
    from ..plot.plans import check_animation_path
    return check_animation_path(value)


def _check_html(value: str) -> Path:
    from ..plot.viewer import check_html_path
    return check_html_path(value)


def _check_bag(value: str) -> Path:
    from ..formats.rosbag import check_bag_path
    return check_bag_path(value)


def _write_figure(args, result, tmap) -> None:
    from ..plot.plans import save_plan_figure
    save_plan_figure(result, tmap, args.plot)


def _write_animation(args, result, tmap) -> None:
    from ..plot.plans import animate_plan
    n = getattr(args, "animate_frames", 40)
    with progress(min(n, len(result.poses)), "animation", not getattr(args, "quiet", False)) as bar:
        animate_plan(result, tmap, args.animate, max_frames=n, on_progress=lambda i, _total: bar.update(i - bar.n))


def _write_html(args, result, tmap) -> None:
    from ..plot.viewer import plan_html, save_html
    save_html(args.html, plan_html(result, tmap))


def _write_bag(args, result, tmap) -> None:
    from ..formats.rosbag import write_bag
    # a bag's /threat_map is one grid: over a map stack, the map of step 0
    write_bag(result, getattr(tmap, "first", tmap), args.bag)


def _check_geojson(value: str) -> Path:
    path = Path(value)
    if path.suffix.lower() not in (".geojson", ".json"):
        raise SrafError(f"{value!r} must end in .geojson (or .json)")
    return path


def _write_geojson(args, result, tmap) -> None:
    import json

    from ..files import atomic_write
    text = json.dumps(result.to_geojson(), allow_nan=False) + "\n"
    atomic_write(Path(args.geojson), lambda p: p.write_text(text, encoding="utf-8"))


def check_map_outputs(args, tmap) -> None:
    """Refuse, before planning, an output the map cannot give: GeoJSON (lon/lat) needs a map with a CRS."""
    if getattr(args, "geojson", None) is not None and getattr(getattr(tmap, "first", tmap), "crs", None) is None:
        raise UsageError(f"--geojson {args.geojson}: the map has no CRS, so its paths have no lon/lat; "
                         "plan on a georeferenced raster (a GeoTIFF, docs/geo.md)")


def _frames(value: str) -> int:
    try:
        n = int(value)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{value!r} is not a whole number of frames") from None
    if n < 2:
        raise argparse.ArgumentTypeError(f"an animation needs at least 2 frames, got {n}")
    return n


@dataclass(frozen=True)
class OutputFlag:
    """One output file of a planning command: its flag, the check of its name, and its writer."""

    flag: str
    what: str
    metavar: str
    help: str
    #: ``check(value) -> Path`` at parse time; raises :class:`sraf.SrafError`
    check: Callable[[str], Path]
    #: ``write(args, result, tmap)`` after the plan
    write: Callable
    #: further flags that tune this output: ``(flag, argparse keywords)``
    options: tuple = field(default=())

    @property
    def dest(self) -> str:
        return self.flag.removeprefix("--").replace("-", "_")

    @property
    def type(self):
        return _as_type(self.check, self.what)


#: Every output file, in the order ``--help`` lists them.
OUTPUTS = (
    OutputFlag("--plot", "figure file", "FILE", "picture of the plan: .png, .svg or .pdf (by extension)",
               _check_figure, _write_figure),
    OutputFlag("--animate", "animation file", "FILE.gif",
               "GIF of the team moving along the plan, with its survival probability so far",
               _check_animation, _write_animation,
               options=(("--animate-frames", {"type": _frames, "default": 40, "metavar": "N",
                                              "help": "at most N frames in the animation; long paths are "
                                                      "subsampled (default 40)"}),)),
    OutputFlag("--html", "viewer file", "FILE.html",
               "a plan viewer for the browser: one self-contained HTML file (map, paths, step slider, survival so far)",
               _check_html, _write_html),
    OutputFlag("--bag", "bag directory", "DIR",
               "write a ROS 2 bag (MCAP) to the new directory DIR: /robot_<i>/plan paths and /threat_map",
               _check_bag, _write_bag),
    OutputFlag("--geojson", "GeoJSON file", "FILE.geojson",
               "each robot's path and the threats in lon/lat (RFC 7946), for QGIS; needs a map with a CRS",
               _check_geojson, _write_geojson),
)

#: argparse type of a figure file (``sraf compare --plot``)
figure_path = next(out for out in OUTPUTS if out.flag == "--plot").type


def _same_file(a, b) -> bool:
    """True when paths ``a`` and ``b`` name one file (through symlinks, ``..`` and hard links)."""
    if os.path.realpath(a) == os.path.realpath(b):
        return True
    try:
        return os.path.samefile(a, b)
    except OSError:  # one of them does not exist (yet)
        return False


def _both_name(first: str, second: str, path) -> str:
    return f"{first} and {second} both name {path}; give each output its own file"


class _OutputFile(argparse.Action):
    """Store an output path, refusing one that another output flag already names."""

    def __call__(self, parser, namespace, values, option_string=None):
        for out in OUTPUTS:
            prev = getattr(namespace, out.dest, None)
            if out.dest != self.dest and prev is not None and _same_file(prev, values):
                parser.error(_both_name(out.flag, option_string, values))
        setattr(namespace, self.dest, values)


@dataclass(frozen=True)
class Target:
    """One output a command will write: the flag that names it, the user's path, and what it is.

    ``kind`` is ``"file"`` (written atomically; its directory must exist),
    ``"new-dir"`` (a directory that must not exist yet, e.g. a ROS bag) or
    ``"dir"`` (created if missing; ``files`` are the names written into it).
    """

    flag: str
    path: str
    kind: str = "file"
    files: tuple[str, ...] = ()

    def written(self) -> tuple[str, ...]:
        """The paths this output writes (a directory's files, or the path itself)."""
        if self.kind == "dir":
            return tuple(os.path.join(self.path, f) for f in self.files)
        return (self.path,)


def output_targets(args) -> list[Target]:
    """The targets of the :data:`OUTPUTS` flags given (a bag is a new directory)."""
    return [Target(out.flag, str(getattr(args, out.dest)), "new-dir" if out.flag == "--bag" else "file")
            for out in OUTPUTS if getattr(args, out.dest, None) is not None]


def map_inputs(tmap, map_file=None) -> list[tuple[str, str]]:
    """The files a map was read from, as ``(what, path)``: the map file, a ROS map's image and harm layer."""
    found = [("the map", map_file)] if map_file is not None else []
    meta = getattr(tmap, "meta", None) or {}
    found += [(what, meta[key]) for key, what in (("image", "the map's image"), ("harm_layer", "the map's harm layer"),
                                                  ("obstacles_layer", "the obstacle raster"),
                                                  ("elevation_layer", "the elevation raster")) if meta.get(key)]
    return found


def _writable_dir(flag: str, path, directory: Path) -> None:
    if not directory.is_dir():
        raise UsageError(f"{flag} {path}: directory {str(directory)!r} does not exist")
    if not os.access(directory, os.W_OK | os.X_OK):
        raise UsageError(f"{flag} {path}: directory {str(directory)!r} is not writable")


def _nearest_existing(path: Path) -> Path:
    path = path.absolute()
    while not path.exists() and path != path.parent:
        path = path.parent
    return path


def check_targets(targets: Iterable[Target], inputs: Iterable[tuple[str, str | os.PathLike]] = ()) -> None:
    """Refuse, before any work is done, outputs that would overwrite an input or each other, or cannot be written.

    ``inputs`` are ``(what, path)`` pairs (``("the map", "m.png")``).  Each
    message is one line naming the user's paths, never a temporary file.
    """
    targets = list(targets)
    inputs = [(what, str(path)) for what, path in inputs if path is not None]
    seen: list[tuple[str, str]] = []
    for t in targets:
        for written in t.written():
            for what, path in inputs:
                if _same_file(written, path):
                    raise UsageError(f"{t.flag} {t.path} would overwrite {what} {path}; choose another output file")
            for flag, prev in seen:
                if _same_file(written, prev):
                    raise UsageError(_both_name(flag, t.flag, t.path))
            seen.append((t.flag, written))
        path = Path(t.path)
        parent = path.parent if str(path.parent) else Path(".")
        if t.kind == "new-dir":
            if path.exists() or path.is_symlink():
                raise UsageError(f"{t.flag} {t.path}: already exists; give a new directory name")
            _writable_dir(t.flag, t.path, parent)
        elif t.kind == "dir":
            if path.exists() and not path.is_dir():
                raise UsageError(f"{t.flag} {t.path}: exists and is not a directory")
            base = _nearest_existing(path)
            if not base.is_dir():
                raise UsageError(f"{t.flag} {t.path}: {str(base)!r} is not a directory")
            _writable_dir(t.flag, t.path, base)
        else:
            if path.is_dir():
                raise UsageError(f"{t.flag} {t.path}: is a directory; give a file name")
            _writable_dir(t.flag, t.path, parent)


def add_output_arguments(p) -> None:
    """Add the output-file flags of :data:`OUTPUTS` to a planning subcommand."""
    g = p.add_argument_group("output files")
    for out in OUTPUTS:
        g.add_argument(out.flag, type=out.type, action=_OutputFile, metavar=out.metavar, help=out.help)
        for flag, kwargs in out.options:
            g.add_argument(flag, **kwargs)


def write_all(writes: Iterable[tuple[str | os.PathLike, Callable[[], object]]]) -> None:
    """Run each ``(path, write)`` in order, all or none.

    Each writer writes its file atomically (:func:`~sraf.files.atomic_write`:
    never a partial file); when one fails or the run is interrupted (Ctrl-C,
    SIGTERM), the files of this call that did not exist before, and what the
    failing one left (a bag directory is not written atomically), are removed.
    Every check a command makes runs before it calls this.
    """
    written: list[Path] = []
    done: list = []
    try:
        for path, write in writes:
            path = Path(path)
            if not path.exists() and not path.is_symlink():  # new: removed again if this or a later one fails
                written.append(path)
            write()
            done.append(path)
    except BaseException:
        for path in written:
            if path.is_dir() and not path.is_symlink():
                shutil.rmtree(path, ignore_errors=True)
            else:
                path.unlink(missing_ok=True)
        raise
    for path in done:  # once all are in place: a failed run wrote none
        wrote(path)


def write_outputs(args, result, tmap, extra: Iterable[tuple[str | os.PathLike, Callable[[], object]]] = ()) -> None:
    """Write the files the output flags ask for (the best plan when several formations were compared), then ``extra``.

    All or none (:func:`write_all`): ``extra`` are further ``(path, write)`` outputs of the command
    (``--save-scenario``), removed with the others if any fails; each is announced (``wrote FILE``
    on stderr) once all are written.
    """
    write_all([*((getattr(args, out.dest), partial(out.write, args, result, tmap)) for out in OUTPUTS
                 if getattr(args, out.dest, None) is not None), *extra])
