"""ROS 2 bag export, read back with rosbags' Reader: topics, frames, world poses, orientations, the grid."""

from __future__ import annotations

import math
import sys

import numpy as np
import pytest
import yaml
from rosbags.rosbag2 import Reader
from rosbags.typesys import Stores, get_typestore

import sraf
from sraf.cli import main
from sraf.formats.rosbag import BagError, robot_yaws, write_bag
from sraf.optional import MissingDependencyError

STORE = get_typestore(Stores.ROS2_HUMBLE)


def read_bag(path):
    """{topic: (msgtype, [messages])} of a bag directory, plus its storage identifier."""
    out = {}
    meta = yaml.safe_load((path / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    storage = meta["storage_identifier"]
    assert [p.suffix for p in path.iterdir() if p.name != "metadata.yaml"] == [".mcap"]
    with Reader(path) as reader:
        for conn, _, raw in reader.messages():
            out.setdefault(conn.topic, (conn.msgtype, []))[1].append(STORE.deserialize_cdr(raw, conn.msgtype))
    return out, storage


def yaw_of(q) -> float:
    """Yaw of a quaternion that rotates about z only."""
    assert q.x == 0.0 and q.y == 0.0
    assert q.z ** 2 + q.w ** 2 == pytest.approx(1.0)
    return math.atan2(2 * q.w * q.z, 1 - 2 * q.z ** 2)


def world(r, c, *, h, res, origin):
    # written out here, independently of the code under test: row 0 is the top, ROS y points up
    return (origin[0] + (c + 0.5) * res, origin[1] + (h - 1 - r + 0.5) * res)


@pytest.fixture(scope="module")
def scene():
    """5x4 map, 0.5 m cells, origin (10, -2); the cheap cells make a dog-leg so the robots turn."""
    harm = np.full((5, 4), 0.6)
    for r, c in [(4, 0), (3, 0), (2, 1), (1, 2), (0, 2), (0, 3), (1, 3)]:
        harm[r, c] = 0.01
    harm[2, 3] = 0.25
    obstacles = np.zeros((5, 4), dtype=bool)
    obstacles[4, 3] = True
    tmap = sraf.ThreatMap(harm, obstacles, resolution=0.5, origin=(10.0, -2.0), name="scene")
    res = sraf.plan(tmap, "column", robots=2, start="bottom", goal="top")
    return tmap, res


@pytest.fixture(scope="module")
def bag(scene, tmp_path_factory):
    tmap, res = scene
    path = tmp_path_factory.mktemp("bags") / "plan_bag"
    assert write_bag(res, tmap, path, stamp_ns=5_000_000_000, step_seconds=0.5) == path
    return read_bag(path)


def test_topics_types_and_storage(bag, scene):
    msgs, storage = bag
    assert storage == "mcap"
    assert sorted(msgs) == ["/robot_0/plan", "/robot_1/plan", "/threat_map"]
    assert msgs["/threat_map"][0] == "nav_msgs/msg/OccupancyGrid"
    assert all(msgs[f"/robot_{i}/plan"][0] == "nav_msgs/msg/Path" for i in range(2))
    assert all(len(m) == 1 for _, m in msgs.values())


def test_paths_in_world_frame(bag, scene):
    tmap, res = scene
    msgs, _ = bag
    assert len({c for step in res.cells for c in step[:1]}) == len(res.cells)  # robot 0 moves every step
    for i in range(2):
        path = msgs[f"/robot_{i}/plan"][1][0]
        assert path.header.frame_id == "map"
        assert (path.header.stamp.sec, path.header.stamp.nanosec) == (5, 0)
        assert len(path.poses) == len(res.cells)
        for t, ps in enumerate(path.poses):
            r, c = res.cells[t][i]
            x, y = world(r, c, h=5, res=0.5, origin=(10.0, -2.0))
            assert ps.header.frame_id == "map"
            assert (ps.pose.position.x, ps.pose.position.y, ps.pose.position.z) == pytest.approx((x, y, 0.0))
            ns = 5_000_000_000 + t * 500_000_000
            assert (ps.header.stamp.sec, ps.header.stamp.nanosec) == (ns // 10**9, ns % 10**9)


def test_orientation_along_travel(bag, scene):
    _, res = scene
    msgs, _ = bag
    turned = False
    for i in range(2):
        poses = msgs[f"/robot_{i}/plan"][1][0].poses
        xy = [(p.pose.position.x, p.pose.position.y) for p in poses]
        yaws = [yaw_of(p.pose.orientation) for p in poses]
        for t in range(len(xy) - 1):
            dx, dy = xy[t + 1][0] - xy[t][0], xy[t + 1][1] - xy[t][1]
            if (dx, dy) != (0.0, 0.0):
                assert yaws[t] == pytest.approx(math.atan2(dy, dx))
        assert yaws[-1] == pytest.approx(yaws[-2])  # the goal pose keeps the last heading
        turned |= len({round(y, 6) for y in yaws}) > 1
    assert turned  # the dog-leg made the team turn, so the test saw more than one heading
    # the first move goes up the map: world +y
    assert yaw_of(msgs["/robot_0/plan"][1][0].poses[0].pose.orientation) == pytest.approx(math.pi / 2)


def test_occupancy_grid(bag, scene):
    tmap, _ = scene
    grid = bag[0]["/threat_map"][1][0]
    assert grid.header.frame_id == "map"
    assert (grid.info.width, grid.info.height) == (4, 5)
    assert grid.info.resolution == pytest.approx(0.5)
    assert (grid.info.origin.position.x, grid.info.origin.position.y) == (10.0, -2.0)
    data = np.asarray(grid.data).reshape(5, 4)
    # row 0 of the ROS grid is the BOTTOM row of the map
    assert data[0].tolist() == [1, 60, 60, 100]  # harm 0.01, 0.6, 0.6 and the obstacle
    assert data[2, 3] == 25  # harm 0.25 at map row 2 (the middle row)
    assert data[4].tolist() == [60, 60, 1, 1]  # the map's top row
    # every cell, written out: harm in percent, the obstacle 100, bottom map row first
    assert data.tolist() == [[1, 60, 60, 100], [1, 60, 60, 60], [60, 1, 60, 25], [60, 60, 1, 1], [60, 60, 1, 1]]


def test_default_map_has_one_metre_cells_at_origin(tmp_path):
    harm = np.zeros((3, 2))
    res = sraf.plan(harm, "column", robots=1, start=(2, 0), goal=(0, 1))
    write_bag(res, harm, tmp_path / "b")  # a bare array: no resolution or origin
    msgs, _ = read_bag(tmp_path / "b")
    poses = msgs["/robot_0/plan"][1][0].poses
    assert (poses[0].pose.position.x, poses[0].pose.position.y) == (0.5, 0.5)
    assert (poses[-1].pose.position.x, poses[-1].pose.position.y) == (1.5, 2.5)
    info = msgs["/threat_map"][1][0].info
    assert info.resolution == 1.0 and info.origin.position.x == 0.0 and info.origin.position.y == 0.0


def test_robot_yaws_rules():
    # moves: up, (pause), right, then stays: the pause keeps the next heading, the end keeps the last
    cells = [(3, 0), (2, 0), (2, 0), (2, 1), (2, 1)]
    assert robot_yaws(cells) == pytest.approx([math.pi / 2, 0.0, 0.0, 0.0, 0.0])
    assert robot_yaws([(1, 1), (1, 1)]) == pytest.approx([math.pi / 2] * 2)  # never moves: faces forward
    assert robot_yaws([(0, 2), (1, 1)]) == pytest.approx([-3 * math.pi / 4] * 2)  # down-left


def test_existing_directory_is_refused_and_untouched(scene, tmp_path):
    tmap, res = scene
    target = tmp_path / "exists"
    target.mkdir()
    (target / "keep.txt").write_text("mine")
    with pytest.raises(BagError, match="already exists"):
        write_bag(res, tmap, target)
    assert [p.name for p in target.iterdir()] == ["keep.txt"]
    with pytest.raises(BagError, match="does not exist"):
        write_bag(res, tmap, tmp_path / "no" / "bag")


def test_failure_mid_write_leaves_nothing(scene, tmp_path, monkeypatch):
    from rosbags.rosbag2 import Writer
    tmap, res = scene
    calls = []

    def broken(self, conn, stamp, data):
        calls.append(conn.topic)
        if len(calls) == 2:
            raise OSError("disk full")
        return real(self, conn, stamp, data)

    real = Writer.write
    monkeypatch.setattr(Writer, "write", broken)
    with pytest.raises(OSError):
        write_bag(res, tmap, tmp_path / "bag")
    assert calls and list(tmp_path.iterdir()) == []


def test_cli_bag(tmp_path, capsys):
    harm = np.full((5, 3), 0.4)
    harm[:, 0] = 0.02
    m = tmp_path / "m.csv"
    np.savetxt(m, harm, delimiter=",")
    assert main(["plan", "--map", str(m), "--robots", "2", "--bag", str(tmp_path / "out")]) == 0
    msgs, _ = read_bag(tmp_path / "out")
    xs = {p.pose.position.x for i in range(2) for p in msgs[f"/robot_{i}/plan"][1][0].poses}
    assert xs == {0.5}  # both robots go up the cheap column 0
    # an existing directory is a one-line error before planning (the map is not even read)
    capsys.readouterr()
    assert main(["plan", "--map", str(tmp_path / "missing.csv"), "--bag", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert "already exists" in err and "missing.csv" not in err


def _without_rosbags(monkeypatch):
    # None in sys.modules makes every import of the name fail, as in an install without the extra
    for name in ("rosbags", "rosbags.rosbag2", "rosbags.typesys"):
        monkeypatch.setitem(sys.modules, name, None)


def test_without_rosbags_the_bag_is_a_one_line_error_naming_the_extra(scene, tmp_path, monkeypatch):
    tmap, res = scene
    _without_rosbags(monkeypatch)
    with pytest.raises(MissingDependencyError, match=r"pip install 'sraf\[ros\]'"):
        write_bag(res, tmap, tmp_path / "bag")
    assert list(tmp_path.iterdir()) == []


def test_cli_without_rosbags_fails_before_planning(tmp_path, capsys, monkeypatch):
    _without_rosbags(monkeypatch)
    # the map does not exist: the missing dependency must be reported first, before any work
    assert main(["plan", "--map", str(tmp_path / "missing.csv"), "--bag", str(tmp_path / "b")]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "pip install 'sraf[ros]'" in err and "missing.csv" not in err
    assert list(tmp_path.iterdir()) == []
