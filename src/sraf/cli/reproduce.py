"""``sraf reproduce``: the paper's experiment (section IV-E), discrete vs continuous model."""

from __future__ import annotations

__all__ = ["register", "run"]


def register(sub) -> None:
    p = sub.add_parser("reproduce", help="reproduce the paper's experiment (discrete vs continuous model)",
                       description=__doc__)
    p.set_defaults(func=run)


def run(args) -> int:
    from ..errors import SrafError

    raise SrafError("sraf reproduce is not ready yet")
