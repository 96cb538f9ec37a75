"""A run exported as ROS 2 MCAP and ROS 1 bags, read back with rosbags and checked."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from collabslam.geometry import Pose2D, compose, invert
from collabslam.render import export
from collabslam.render.raster import Lattice, ScanRaster
from collabslam.render.run import Run, read_run
from tests.helpers import runs

#: The MD5 sums ROS 1 computes for these types (roswtf / rosmsg md5 on Noetic).
ROS1_MD5 = {
    "tf2_msgs/msg/TFMessage": "94810edda583a504dfda3829e70d7eec",
    "sensor_msgs/msg/LaserScan": "90c7ef2dc6895d81024acba2ac42f369",
    "nav_msgs/msg/OccupancyGrid": "3381f2d731d4076ec5c71b0759edbe4e",
    "visualization_msgs/msg/MarkerArray": "d155b9ce5188fbaf89745847fd5882d7",
    "std_msgs/msg/Float32": "73fcbf46b49191e672908e50842a83d4",
}


@pytest.fixture(scope="module")
def collab_run(tmp_path_factory: pytest.TempPathFactory) -> Run:
    folder = tmp_path_factory.mktemp("run")
    return read_run(runs.write_run(folder, duration=3.0, collab=True, merge_t=2.0, odom_drift=0.02))


def read_back(path: Path) -> dict[str, list[tuple[int, Any, Any]]]:
    """topic -> [(log time ns, message, connection)] in file order."""
    from rosbags.highlevel import AnyReader

    out: dict[str, list[tuple[int, Any, Any]]] = {}
    with AnyReader([path]) as reader:
        for conn, t, data in reader.messages():
            out.setdefault(conn.topic, []).append((t, reader.deserialize(data, conn.msgtype), conn))
    return out


def yaw(q: Any) -> float:
    return math.atan2(2 * (q.w * q.z + q.x * q.y), 1 - 2 * (q.y * q.y + q.z * q.z))


def stamp(header: Any) -> float:
    return header.stamp.sec + 1e-9 * header.stamp.nanosec


@pytest.mark.parametrize("ros1", [False, True], ids=["mcap", "ros1"])
def test_exported_bag_reads_back(tmp_path: Path, collab_run: Run, ros1: bool) -> None:
    path = tmp_path / ("run.bag" if ros1 else "run.mcap")
    summary = export.export_run(collab_run, path, ros1=ros1,
                                options=export.ExportOptions(map_every_s=1.0))  # fmt: skip
    assert path.is_file() and [p.name for p in tmp_path.iterdir()] == [path.name]
    if not ros1:
        assert path.read_bytes()[:8] == b"\x89MCAP0\r\n"  # the MCAP magic, one file
    msgs = read_back(path)
    n_ticks = len(collab_run.times)
    expected = {
        "/tf_static": 1, "/tf": n_ticks, "/map": 1, "/a/scan": n_ticks, "/b/scan": n_ticks,
        "/a/map": 4, "/b/map": 4, "/team_blue/map": 2, "/detections": 3, "/merges": 1,
        "/shots": 1, "/a/health": 1, "/b/health": 2,
    }  # fmt: skip
    assert {k: len(v) for k, v in msgs.items()} == expected
    assert {k: n for k, (_, n) in summary.topics.items()} == expected

    # stamps are the simulated times, and the bag's log times equal them
    times = [stamp(m.header) for _, m, _ in msgs["/a/scan"]]
    assert times == pytest.approx(collab_run.times.tolist())
    assert [t for t, _, _ in msgs["/a/scan"]] == [round(x * 1e9) for x in collab_run.times]

    # a scan's ranges and beam geometry (no return stays +inf)
    _, scan, _ = msgs["/b/scan"][10]
    assert scan.header.frame_id == "b/laser"
    expected_r = runs.ranges_in_room(*runs.true_pose("b", 1.0))
    fin = np.isfinite(expected_r)
    assert np.array_equal(np.isinf(scan.ranges), ~fin)
    assert scan.ranges[fin] == pytest.approx(expected_r[fin], abs=6e-4)
    assert scan.angle_min == pytest.approx(-math.pi) and scan.range_max == pytest.approx(5.0)
    assert scan.angle_increment == pytest.approx(2 * math.pi / runs.BEAMS, rel=1e-6)

    # tf: map -> odom -> base_link per robot, ground truth in the world, statics latched
    _, statics, conn = msgs["/tf_static"][0]
    edges = {(tf.header.frame_id, tf.child_frame_id) for tf in statics.transforms}
    assert edges == {("world", "a/map"), ("world", "b/map"), ("a/base_link", "a/laser"),
                     ("b/base_link", "b/laser"), ("world", "team_blue/map")}  # fmt: skip
    if ros1:
        assert conn.ext.latching == 1
    else:
        assert conn.ext.offered_qos_profiles[0].durability.name == "TRANSIENT_LOCAL"
    b_map = next(tf for tf in statics.transforms if tf.child_frame_id == "b/map")
    assert (b_map.transform.translation.x, b_map.transform.translation.y) == (8.0, 3.0)
    assert yaw(b_map.transform.rotation) == pytest.approx(math.pi)
    _, tf, _ = msgs["/tf"][20]
    by_child = {t.child_frame_id: t for t in tf.transforms}
    b = collab_run.robots[1]
    odom, slam = Pose2D(*b.odom[20]), Pose2D(*b.slam[20])
    map_odom = compose(slam, invert(odom))
    got = by_child["b/odom"].transform
    assert by_child["b/odom"].header.frame_id == "b/map"
    assert (got.translation.x, got.translation.y) == pytest.approx((map_odom.x, map_odom.y))
    assert by_child["b/base_link"].transform.translation.x == pytest.approx(odom.x)
    truth = by_child["b/ground_truth"]
    assert truth.header.frame_id == "world" and truth.transform.translation.x == pytest.approx(
        runs.true_pose("b", 2.0)[0], abs=1e-6
    )

    # a robot's map: the scans rebuilt at its own poses in its own frame
    _, grid, _ = msgs["/a/map"][-1]
    assert grid.header.frame_id == "a/map" and stamp(grid.header) == pytest.approx(3.0)
    a = collab_run.robots[0]
    assert grid.info.resolution == pytest.approx(runs.RES)  # float32 on the wire
    ref = ScanRaster(Lattice(Pose2D(grid.info.origin.position.x, grid.info.origin.position.y),
                             runs.RES, (grid.info.height, grid.info.width)))  # fmt: skip
    for k in range(n_ticks):
        ref.add_scan(tuple(a.own[k]), collab_run.scans["a"].ranges[k], collab_run.lidar.angles,
                     max_range=collab_run.lidar.max_range)  # fmt: skip
    assert np.array_equal(np.asarray(grid.data).reshape(ref.lattice.shape), ref.grid().data)
    _, team, _ = msgs["/team_blue/map"][-1]
    assert team.header.frame_id == "team_blue/map" and (np.asarray(team.data) == 100).any()
    _, truth_map, _ = msgs["/map"][0]
    assert truth_map.header.frame_id == "world"
    assert np.array_equal(np.asarray(truth_map.data), runs.room_grid().data.reshape(-1))

    # a detection: an arrow in the detector's laser frame to the measured range and bearing
    _, arr, _ = msgs["/detections"][1]
    (marker,) = arr.markers
    d = collab_run.detections[1]
    assert marker.header.frame_id == "b/laser" and marker.type == 0
    tip = marker.points[1]
    assert (tip.x, tip.y) == pytest.approx((d.range * math.cos(d.bearing),
                                            d.range * math.sin(d.bearing)))  # fmt: skip
    assert marker.lifetime.sec == 1 and marker.text == "b -> a"
    _, merges, _ = msgs["/merges"][0]
    assert [m.type for m in merges.markers] == [5, 9] and "omega 0.97" in merges.markers[1].text

    # battle mode: the shot as a line shooter -> target at their true positions, health
    t_shot, shots, _ = msgs["/shots"][0]
    line, label = shots.markers
    assert t_shot == round(2.0 * 1e9) and line.type == 5 and line.header.frame_id == "world"
    ends = [c for q in line.points for c in (q.x, q.y)]
    want = [*runs.true_pose("a", 2.0)[:2], *runs.true_pose("b", 2.0)[:2]]
    assert ends == pytest.approx(want, abs=1e-4)
    assert label.text == "a -> b: hit" and line.lifetime.nanosec == 500_000_000
    assert [(t, h.data) for t, h, _ in msgs["/b/health"]] == [(0, 100.0), (round(2e9), 75.0)]

    if ros1:
        with_md5 = {c.msgtype: c.digest for _, _, c in (v[0] for v in msgs.values())}
        for msgtype, md5 in ROS1_MD5.items():
            assert with_md5[msgtype] == md5


def test_typestore_definitions() -> None:
    ts1 = export.typestore(ros1=True)
    for msgtype, md5 in ROS1_MD5.items():
        assert ts1.generate_msgdef(msgtype)[1] == md5
    ts2 = export.typestore(ros1=False)
    msgdef, _ = ts2.generate_msgdef("sensor_msgs/msg/LaserScan", ros_version=2)
    assert "float32[] ranges" in msgdef and "builtin_interfaces/Time stamp" in msgdef


def test_final_maps_are_published_at_the_end_without_scans(tmp_path: Path) -> None:
    from collabslam.io import mapio

    runs.write_run(tmp_path, duration=1.0, scans=False)
    mapio.write(tmp_path / "a.yaml", runs.room_grid())
    run = read_run(tmp_path / "log.jsonl")
    export.export_run(run, tmp_path / "x.mcap", ros1=False)
    msgs = read_back(tmp_path / "x.mcap")
    assert "/a/scan" not in msgs and len(msgs["/a/map"]) == 1
    _, grid, _ = msgs["/a/map"][0]
    assert stamp(grid.header) == pytest.approx(1.0) and grid.info.width == runs.room_grid().width
