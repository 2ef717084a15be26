"""A scenario's threat map: the file, generator or empty grid, then its obstacles and threats on top."""

from __future__ import annotations

import numpy as np

from ...model.maps import Threat, ThreatMap, paper_environment, threat_field
from ..mapfiles import load_map
from .fields import ScenarioError

__all__ = ["base_map", "add_obstacles_and_threats"]


def base_map(source: str, *, map_file=None, generator=None, seed=None, size=None, shape=None,
             name: str | None = None) -> ThreatMap:
    """The map a scenario starts from (at most one of ``map_file``, ``generator``, ``shape`` is given)."""
    if map_file is not None:
        return load_map(map_file)
    if generator is not None:  # the one generator, "paper"; unset seed and size are the generator's defaults
        return paper_environment(**{k: v for k, v in (("seed", seed), ("size", size)) if v is not None})
    if shape is not None:
        return ThreatMap(np.zeros(shape), name=name or "scenario")
    raise ScenarioError(f"{source}: no map; give [map] file, generator or shape (or --map FILE)")


def add_obstacles_and_threats(base: ThreatMap, source: str, obstacles: tuple[tuple[int, ...], ...],
                              threats: tuple[Threat, ...], name: str) -> ThreatMap:
    """``base`` with obstacle cells/rectangles added and threats combined as independent harms.

    ``harm = 1 - (1 - harm_base) * prod(1 - harm_threat)``; an obstacle off the
    map is a :class:`ScenarioError` naming ``source`` and the obstacle.
    """
    if not threats and not obstacles:
        return base
    h, w = base.shape
    blocked = np.zeros((h, w), bool) if base.obstacles is None else np.array(base.obstacles)
    for i, o in enumerate(obstacles):
        r0, c0, r1, c1 = o if len(o) == 4 else (o[0], o[1], o[0], o[1])
        if r1 >= h or c1 >= w:
            raise ScenarioError(f"{source}: map.obstacles[{i}] {list(o)} is off the {h}x{w} map")
        blocked[r0:r1 + 1, c0:c1 + 1] = True
    harm = base.harm
    if threats:
        extra = threat_field((h, w), threats).harm
        harm = np.clip(1.0 - (1.0 - harm) * (1.0 - extra), 0.0, 1.0)
    return base.replace(harm=harm, obstacles=blocked if blocked.any() else None, name=name, meta=dict(base.meta))
