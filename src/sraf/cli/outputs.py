"""Output files of ``sraf plan`` (figures, animations, ROS 2 bags): flags and writers.

``add_output_arguments`` adds the flags; ``write_outputs`` writes what they ask
for after a successful plan, each file atomically.
"""

from __future__ import annotations

__all__ = ["add_output_arguments", "write_outputs"]


def add_output_arguments(p) -> None:
    """Add the output-file flags to a planning subcommand."""


def write_outputs(args, result, tmap, choice=None) -> None:
    """Write the files the output flags ask for."""
