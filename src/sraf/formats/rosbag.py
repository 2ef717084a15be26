"""A plan as a ROS 2 bag: one ``nav_msgs/msg/Path`` per robot and the harm map as an ``OccupancyGrid``.

The bag uses MCAP storage and is written with the pure-Python ``rosbags``
library, so no ROS installation is needed.  Coordinates are the map's world
frame (``frame_id`` ``"map"``): with resolution ``res`` metres per cell and
origin ``(ox, oy)`` (the world position of the map's lower-left corner, as in
ROS map_server), the centre of cell ``(r, c)`` of an ``H``-row map is at::

    x = ox + (c + 0.5) * res
    y = oy + (H - 1 - r + 0.5) * res

because row 0 is the *top* of an sraf map while ROS grids start at the bottom
(:func:`sraf.formats.mapfiles.cell_to_world`, the one place of this rule).
A map without resolution and origin has 1 m cells and origin ``(0, 0)``.

``rosbags`` is an optional dependency (``pip install 'sraf[ros]'``); without
it, :func:`check_bag_path` and :func:`write_bag` raise
:class:`sraf.optional.MissingDependencyError`.
"""

from __future__ import annotations

import math
import os
import shutil
import tempfile
from pathlib import Path

import numpy as np

from ..errors import SrafError
from ..model.maps import ThreatMap, as_threat_map
from ..optional import require
from ..results import PlanResult
from .mapfiles import cell_to_world

__all__ = [
    "BagError",
    "MAP_TOPIC",
    "FRAME_ID",
    "check_bag_path",
    "robot_topic",
    "robot_yaws",
    "occupancy_data",
    "write_bag",
]

#: Topic of the harm map.
MAP_TOPIC = "/threat_map"
#: The world frame every message is expressed in.
FRAME_ID = "map"
_PATH_TYPE = "nav_msgs/msg/Path"
_GRID_TYPE = "nav_msgs/msg/OccupancyGrid"


class BagError(SrafError):
    """The bag cannot be written where asked."""


def robot_topic(i: int) -> str:
    """The topic of robot ``i``'s plan: ``/robot_<i>/plan``."""
    return f"/robot_{i}/plan"


def robot_yaws(cells: list[tuple[int, int]]) -> list[float]:
    """Heading (radians, world frame, counter-clockwise from +x) of one robot at each step of its path.

    A robot faces along its next move that changes its cell; after its last
    move it keeps that move's heading; a robot that never moves faces
    "forward" (towards row 0, world +y, ``pi/2``).  Rows grow downwards, so a
    move of ``(dr, dc)`` cells has world direction ``(dc, -dr)``.

    Examples
    --------
    >>> [round(y, 4) for y in robot_yaws([(2, 0), (1, 0), (1, 1), (1, 1)])]
    [1.5708, 0.0, 0.0, 0.0]
    """
    n = len(cells)
    yaws: list[float | None] = [None] * n
    nxt = None
    for t in range(n - 2, -1, -1):  # look ahead: heading of the next real move
        (r0, c0), (r1, c1) = cells[t], cells[t + 1]
        if (r0, c0) != (r1, c1):
            nxt = math.atan2(-(r1 - r0), c1 - c0)
        yaws[t] = nxt
    last = None
    for t in range(n):  # after the last move (or never moved): keep the last heading / face forward
        if t > 0 and cells[t] != cells[t - 1]:
            (r0, c0), (r1, c1) = cells[t - 1], cells[t]
            last = math.atan2(-(r1 - r0), c1 - c0)
        if yaws[t] is None:
            yaws[t] = last if last is not None else math.pi / 2
    return [float(y) for y in yaws]  # type: ignore[arg-type]


def occupancy_data(tmap: ThreatMap) -> np.ndarray:
    """The harm map as ROS occupancy values: ``int8`` 0-100 (harm in percent, obstacles 100), bottom row first.

    Examples
    --------
    >>> from sraf import ThreatMap
    >>> occupancy_data(ThreatMap([[0.0, 1.0], [0.254, 0.5]])).tolist()
    [25, 50, 0, 100]
    """
    grid = np.rint(np.asarray(tmap.harm) * 100.0).astype(np.int8)
    if tmap.obstacles is not None:
        grid[tmap.obstacles] = 100
    # ROS grids are row-major from the lower-left corner; sraf's row 0 is the top
    return np.ascontiguousarray(grid[::-1]).ravel()


def _quaternion(types, yaw: float):
    return types["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=math.sin(yaw / 2.0), w=math.cos(yaw / 2.0))


def _stamp(types, ns: int):
    return types["builtin_interfaces/msg/Time"](sec=int(ns // 1_000_000_000), nanosec=int(ns % 1_000_000_000))


def _path_messages(result: PlanResult, tmap: ThreatMap, types, stamp_ns: int, step_ns: int) -> list:
    header_t, pose_t, point_t, posest_t = (types[n] for n in (
        "std_msgs/msg/Header", "geometry_msgs/msg/Pose", "geometry_msgs/msg/Point", "geometry_msgs/msg/PoseStamped"))
    msgs = []
    for i in range(result.formation.robots):
        cells = [step[i] for step in result.cells]
        poses = []
        for t, ((r, c), yaw) in enumerate(zip(cells, robot_yaws(cells))):
            x, y = cell_to_world(tmap, r, c)
            poses.append(posest_t(
                header=header_t(stamp=_stamp(types, stamp_ns + t * step_ns), frame_id=FRAME_ID),
                pose=pose_t(position=point_t(x=x, y=y, z=0.0), orientation=_quaternion(types, yaw)),
            ))
        msgs.append(types[_PATH_TYPE](header=header_t(stamp=_stamp(types, stamp_ns), frame_id=FRAME_ID), poses=poses))
    return msgs


def _grid_message(tmap: ThreatMap, types, stamp_ns: int):
    h, w = tmap.shape
    ox, oy = tmap.origin
    header = types["std_msgs/msg/Header"](stamp=_stamp(types, stamp_ns), frame_id=FRAME_ID)
    info = types["nav_msgs/msg/MapMetaData"](
        map_load_time=_stamp(types, stamp_ns),
        resolution=float(tmap.resolution),
        width=int(w),
        height=int(h),
        origin=types["geometry_msgs/msg/Pose"](
            position=types["geometry_msgs/msg/Point"](x=ox, y=oy, z=0.0), orientation=_quaternion(types, 0.0)),
    )
    return types[_GRID_TYPE](header=header, info=info, data=occupancy_data(tmap))


def _rosbags():
    """The ``rosbags`` modules the writer needs, or a one-line error naming the extra that installs them."""
    feature = "ROS 2 bags (--bag)"
    return require("rosbags.rosbag2", "ros", feature), require("rosbags.typesys", "ros", feature)


def check_bag_path(path) -> Path:
    """``path`` as a Path if a new bag can be written there: ``rosbags`` installed, ``path`` new, its parent existing."""
    _rosbags()
    path = Path(path)
    if path.exists() or path.is_symlink():
        raise BagError(f"{path}: already exists; a bag is a new directory (remove it or choose another name)")
    if not path.parent.is_dir():
        raise BagError(f"{path}: parent directory {path.parent} does not exist")
    if not path.name or path.name in (".", ".."):
        raise BagError(f"{path}: not a usable bag directory name")
    return path


def write_bag(result: PlanResult, tmap: ThreatMap, path, *, stamp_ns: int = 0, step_seconds: float = 1.0) -> Path:
    """Write ``result`` as a new ROS 2 bag directory (MCAP storage) and return its path.

    Topics: ``/robot_<i>/plan`` (``nav_msgs/msg/Path``, one message per robot)
    and ``/threat_map`` (``nav_msgs/msg/OccupancyGrid``), all in frame ``"map"``
    and all stamped ``stamp_ns``.  Pose ``t`` of a path is stamped
    ``stamp_ns + t * step_seconds`` (one step per ``step_seconds``), facing along
    the robot's travel (see :func:`robot_yaws`).

    The bag is written into a temporary directory beside ``path`` and renamed
    into place, so ``path`` either holds a complete bag or does not exist.

    Raises
    ------
    BagError
        ``path`` exists already or its parent directory does not.
    MissingDependencyError
        ``rosbags`` is not installed (``pip install 'sraf[ros]'``).
    """
    rosbag2, typesys = _rosbags()
    path = check_bag_path(path)
    tmap = as_threat_map(tmap)
    if not (math.isfinite(step_seconds) and step_seconds >= 0):
        raise BagError(f"step_seconds must be a non-negative number, got {step_seconds!r}")
    step_ns = int(round(step_seconds * 1e9))
    store = typesys.get_typestore(typesys.Stores.ROS2_HUMBLE)
    types = store.types
    paths = _path_messages(result, tmap, types, stamp_ns, step_ns)
    grid = _grid_message(tmap, types, stamp_ns)

    tmp = Path(tempfile.mkdtemp(prefix=f".{path.name}.", dir=path.parent))
    try:
        staged = tmp / path.name  # same basename, so the .mcap inside and metadata.yaml match the final name
        with rosbag2.Writer(staged, version=8, storage_plugin=rosbag2.StoragePlugin.MCAP) as writer:
            conn = writer.add_connection(MAP_TOPIC, _GRID_TYPE, typestore=store)
            writer.write(conn, stamp_ns, store.serialize_cdr(grid, _GRID_TYPE))
            for i, msg in enumerate(paths):
                conn = writer.add_connection(robot_topic(i), _PATH_TYPE, typestore=store)
                writer.write(conn, stamp_ns, store.serialize_cdr(msg, _PATH_TYPE))
        if path.exists():
            raise BagError(f"{path}: appeared while the bag was being written; not overwriting it")
        os.rename(staged, path)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return path
