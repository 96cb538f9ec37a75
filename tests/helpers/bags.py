"""Synthetic ROS 1 and ROS 2 bags written with rosbags (shared by the bag and slam tests)."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

BEAMS = 9


@dataclass
class BagSpec:
    """What a synthetic bag holds (times in seconds)."""

    scan_topics: Sequence[str] = ("/scan",)
    scan_times: Sequence[float] = (0.05, 0.15, 0.25)
    odom_times: Sequence[float] = (0.0, 0.1, 0.2, 0.3)
    odom_frame: str = "/odom"
    #: Child of the moving odometry transform; "base_footprint" adds a fixed link to base_link.
    odom_child: str = "/base_link"
    with_laser_tf: bool = True
    angle_increment: float = math.pi / 8
    time_increment: float = 0.0
    ranges: list[float] = field(default_factory=lambda: [1.0] * BEAMS)


def _typestore(ros1: bool) -> Any:
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    if not ros1:
        return get_typestore(Stores.ROS2_HUMBLE)
    store = get_typestore(Stores.ROS1_NOETIC)
    store.register(
        get_types_from_msg("geometry_msgs/TransformStamped[] transforms", "tf2_msgs/msg/TFMessage")
    )
    return store


def _header(ts: Any, t: float, frame: str) -> Any:
    header_t = ts.types["std_msgs/msg/Header"]
    stamp = ts.types["builtin_interfaces/msg/Time"](sec=int(t), nanosec=int(round((t % 1) * 1e9)))
    if "seq" in header_t.__dataclass_fields__:
        return header_t(seq=0, stamp=stamp, frame_id=frame)
    return header_t(stamp=stamp, frame_id=frame)


def _tf(ts: Any, t: float, parent: str, child: str, x: float, yaw: float) -> Any:
    g = "geometry_msgs/msg/"
    tr = ts.types[g + "Transform"](
        translation=ts.types[g + "Vector3"](x=x, y=0.0, z=0.0),
        rotation=ts.types[g + "Quaternion"](x=0.0, y=0.0, z=math.sin(yaw / 2), w=math.cos(yaw / 2)),
    )
    stamped = ts.types[g + "TransformStamped"](
        header=_header(ts, t, parent), child_frame_id=child, transform=tr
    )
    return ts.types["tf2_msgs/msg/TFMessage"](transforms=[stamped])


def _scan(ts: Any, t: float, spec: BagSpec) -> Any:
    return ts.types["sensor_msgs/msg/LaserScan"](
        header=_header(ts, t, "laser"),
        angle_min=-math.pi / 2,
        angle_max=math.pi / 2,
        angle_increment=spec.angle_increment,
        time_increment=spec.time_increment,
        scan_time=0.1,
        range_min=0.1,
        range_max=5.0,
        ranges=np.array(spec.ranges, np.float32),
        intensities=np.zeros(0, np.float32),
    )


def write_bag(path: Path, spec: BagSpec, *, ros1: bool) -> Path:
    """A bag with odometry moving 1 m/s along x and turning 1 rad/s, a static laser 0.2 m
    ahead of the base (via an intermediate frame), and the given scans."""
    ts = _typestore(ros1)
    messages: list[tuple[float, str, str, Any]] = []
    for t in spec.odom_times:
        messages.append((t, "/tf", "tf2_msgs/msg/TFMessage",
                         _tf(ts, t, spec.odom_frame, spec.odom_child, t, t)))  # fmt: skip
    if spec.odom_child.strip("/") != "base_link":
        messages.append((0.0, "/tf_static", "tf2_msgs/msg/TFMessage",
                         _tf(ts, 0.0, spec.odom_child, "base_link", 0.1, 0.0)))  # fmt: skip
    if spec.with_laser_tf:
        messages.append((0.0, "/tf_static", "tf2_msgs/msg/TFMessage",
                         _tf(ts, 0.0, "base_link", "mount", 0.15, 0.0)))  # fmt: skip
        messages.append((0.0, "/tf_static", "tf2_msgs/msg/TFMessage",
                         _tf(ts, 0.0, "mount", "laser", 0.05, 0.0)))  # fmt: skip
    for topic in spec.scan_topics:
        for t in spec.scan_times:
            messages.append((t, topic, "sensor_msgs/msg/LaserScan", _scan(ts, t, spec)))
    messages.sort(key=lambda m: m[0])
    if ros1:
        from rosbags.rosbag1 import Writer as Writer1

        out = path / "test.bag"
        with Writer1(out) as writer:
            conns = {}
            for _t, topic, msgtype, _m in messages:
                if topic not in conns:
                    conns[topic] = writer.add_connection(topic, msgtype, typestore=ts)
            for t, topic, msgtype, msg in messages:
                stamp = int((t + 1.0) * 1e9)
                writer.write(conns[topic], stamp, ts.serialize_ros1(msg, msgtype))
        return out
    from rosbags.rosbag2 import Writer as Writer2

    out = path / "test_ros2"
    with Writer2(out, version=8) as writer2:
        conns = {}
        for _t, topic, msgtype, _m in messages:
            if topic not in conns:
                conns[topic] = writer2.add_connection(topic, msgtype, typestore=ts)
        for t, topic, msgtype, msg in messages:
            writer2.write(conns[topic], int((t + 1.0) * 1e9), ts.serialize_cdr(msg, msgtype))
    return out
