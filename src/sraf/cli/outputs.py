"""Output files of ``sraf plan`` (figures, animations, ROS 2 bags): one table of flags, checks and writers.

Each output is a row of :data:`OUTPUTS`: its flag, the check of its file name
(run while the command line is parsed, so a wrong extension, an existing bag
directory or a missing optional dependency is reported before any planning
work is done) and its writer (run by :func:`write_outputs` after a successful
plan, each file atomically).  A new kind of output file is one more row.
"""

from __future__ import annotations

import argparse
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

from ..errors import SrafError
from ..progress import progress

__all__ = ["OUTPUTS", "OutputFlag", "add_output_arguments", "write_outputs", "figure_path"]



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


def _write_bag(args, result, tmap) -> None:
    from ..formats.rosbag import write_bag
    write_bag(result, tmap, args.bag)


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
    OutputFlag("--bag", "bag directory", "DIR",
               "write a ROS 2 bag (MCAP) to the new directory DIR: /robot_<i>/plan paths and /threat_map",
               _check_bag, _write_bag),
)

#: argparse type of a figure file (``sraf compare --plot``)
figure_path = next(out for out in OUTPUTS if out.flag == "--plot").type


class _OutputFile(argparse.Action):
    """Store an output path, refusing one that another output flag already names."""

    def __call__(self, parser, namespace, values, option_string=None):
        for out in OUTPUTS:
            prev = getattr(namespace, out.dest, None)
            if out.dest != self.dest and prev is not None and Path(prev).resolve() == Path(values).resolve():
                parser.error(f"{out.flag} and {option_string} both name {values}; give each output its own file")
        setattr(namespace, self.dest, values)


def add_output_arguments(p) -> None:
    """Add the output-file flags of :data:`OUTPUTS` to a planning subcommand."""
    g = p.add_argument_group("output files")
    for out in OUTPUTS:
        g.add_argument(out.flag, type=out.type, action=_OutputFile, metavar=out.metavar, help=out.help)
        for flag, kwargs in out.options:
            g.add_argument(flag, **kwargs)


def write_outputs(args, result, tmap) -> None:
    """Write the files the output flags ask for (the best plan when several formations were compared)."""
    for out in OUTPUTS:
        if getattr(args, out.dest, None) is not None:
            out.write(args, result, tmap)
