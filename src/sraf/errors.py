"""Typed errors: every one is a ``ValueError`` whose message says what to fix."""

from __future__ import annotations

__all__ = [
    "SrafError",
    "MapError",
    "FormationError",
    "SettingsError",
    "NoPathError",
    "ResourceError",
]


class SrafError(ValueError):
    """Base class of every error sraf raises for bad input."""


class MapError(SrafError):
    """The threat map (harm grid or obstacle mask) is invalid."""


class FormationError(SrafError):
    """The formation is invalid (colliding robots, disconnected control graph, ...)."""


class SettingsError(SrafError):
    """A planner setting (criterion, model, start, goal, rotation step, ...) is invalid."""


class NoPathError(SrafError):
    """No legal path joins the start and the goal."""


class ResourceError(SrafError):
    """The plan needs more memory (or work) than this machine can give it: refused before it starts."""
