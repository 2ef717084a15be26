"""Output files of ``sraf plan`` (figures, animations, ROS 2 bags): flags and writers.

``add_output_arguments`` adds the flags and checks their file names while the
command line is parsed, so a wrong extension or an existing bag directory is
reported before any planning work is done; ``write_outputs`` writes what they
ask for after a successful plan, each file atomically.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from ..errors import SrafError

__all__ = ["add_output_arguments", "write_outputs", "figure_path", "animation_path", "bag_path", "progress_bar"]


def _as_type(check, what: str):
    """An argparse ``type=`` that turns a SrafError into argparse's one-line error."""
    def convert(value: str):
        try:
            return check(value)
        except SrafError as exc:
            raise argparse.ArgumentTypeError(str(exc)) from None
    convert.__name__ = what
    return convert


def _figure(value: str) -> Path:
    from ..plot.plans import check_figure_path
    return check_figure_path(value)


def _animation(value: str) -> Path:
    from ..plot.plans import check_animation_path
    return check_animation_path(value)


def _bag(value: str) -> Path:
    from ..formats.rosbag import check_bag_path
    return check_bag_path(value)


def _frames(value: str) -> int:
    try:
        n = int(value)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{value!r} is not a whole number of frames") from None
    if n < 2:
        raise argparse.ArgumentTypeError(f"an animation needs at least 2 frames, got {n}")
    return n


#: argparse types for output paths, checked at parse time (shared with ``sraf compare``)
figure_path = _as_type(_figure, "figure file")
animation_path = _as_type(_animation, "animation file")
bag_path = _as_type(_bag, "bag directory")


class _OutputFile(argparse.Action):
    """Store an output path, refusing one that another output flag already names."""

    def __call__(self, parser, namespace, values, option_string=None):
        for other, flag in _OUTPUT_FLAGS.items():
            prev = getattr(namespace, other, None)
            if other != self.dest and prev is not None and Path(prev).resolve() == Path(values).resolve():
                parser.error(f"{flag} and {option_string} both name {values}; give each output its own file")
        setattr(namespace, self.dest, values)


_OUTPUT_FLAGS = {"plot": "--plot", "animate": "--animate", "bag": "--bag"}


def add_output_arguments(p) -> None:
    """Add the output-file flags to a planning subcommand."""
    g = p.add_argument_group("output files")
    g.add_argument("--plot", type=figure_path, action=_OutputFile, metavar="FILE",
                   help="picture of the plan: .png, .svg or .pdf (by extension)")
    g.add_argument("--animate", type=animation_path, action=_OutputFile, metavar="FILE.gif",
                   help="GIF of the team moving along the plan, with its survival probability so far")
    g.add_argument("--animate-frames", type=_frames, default=40, metavar="N",
                   help="at most N frames in the animation; long paths are subsampled (default 40)")
    g.add_argument("--bag", type=bag_path, action=_OutputFile, metavar="DIR",
                   help="write a ROS 2 bag (MCAP) to the new directory DIR: /robot_<i>/plan paths and /threat_map")


def progress_bar(total: int, desc: str, enabled: bool):
    """A progress bar on stderr when it is a terminal and ``enabled`` (see :mod:`sraf.progress`)."""
    from ..progress import progress
    return progress(total, desc, enabled)


def write_outputs(args, result, tmap, choice=None) -> None:
    """Write the files the output flags ask for (the best plan when several formations were compared)."""
    if getattr(args, "plot", None) is not None:
        from ..plot.plans import save_plan_figure
        save_plan_figure(result, tmap, args.plot)
    if getattr(args, "animate", None) is not None:
        from ..plot.plans import animate_plan
        n = getattr(args, "animate_frames", 40)
        frames = min(n, len(result.poses))
        enabled = not getattr(args, "quiet", False)
        with progress_bar(frames, "animation", enabled) as bar:
            done = [0]

            def tick(i: int, total: int) -> None:
                bar.update(i - done[0])
                done[0] = i

            animate_plan(result, tmap, args.animate, max_frames=n, progress=tick)
    if getattr(args, "bag", None) is not None:
        from ..formats.rosbag import write_bag
        write_bag(result, tmap, args.bag)
