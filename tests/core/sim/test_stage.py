"""Stage .world reader: the paper's meeting.world against ../shared's seed_meeting bitmap,
and the parser's syntax (defines, includes, errors with line numbers)."""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from collabslam.errors import ScenarioError
from collabslam.geometry import Pose2D
from collabslam.sim import loop as sim
from collabslam.sim import stage, world
from collabslam.sim.scenario import OdometryNoise

SHARED_BITMAP = Path("../shared/maps/seed_meeting.pgm")

# The paper's world file (uob-ir-g10/collab-slam data/meeting.world), as the issue gives it.
MEETING_WORLD = """\
define block model
(
  size [0.5 0.5 0.5]
  gui_nose 0
)

define topurg ranger
(
  sensor (
    range [ 0 5.6 ]
    fov 180.0
    samples 500
  )
  # generic model properties
  color "black"
  size [ 0.05 0.05 0.1 ]
)

define pioneer position
(
  size [0.45 0.45 0.25]
  origin [-0.05 0 0 0]
  gui_nose 1
  drive "diff"
  topurg(pose [ 0.135 0 0.202 0 ])
)

define floorplan model
(
  color "gray30"
  boundary 1
  gui_nose 0
  gui_grid 0
  gui_outline 0
  gripper_return 0
  fiducial_return 0
  ranger_return 1
)

resolution 0.05
interval_sim 100  # simulation timestep in milliseconds

window
(
  size [ 1000.000 600.000 ]
  rotate [ 0.000 0.000 ]
  scale 20.0
)

floorplan
(
  name "meeting"
  bitmap "meeting.pgm"
  size [30.1 30.1 0.5]
  pose [ 0 0 0 0 ]
)

pioneer( pose [ 0 0 0 0 ] name "robot0" color "blue")
pioneer( pose [ 3 0 0 0 ] name "robot1" color "green")
#block( pose [ -24.269 48.001 0 180.000 ] color "red")
"""


@pytest.fixture
def meeting(tmp_path: Path) -> Path:
    if not SHARED_BITMAP.exists():
        pytest.skip("../shared/maps/seed_meeting.pgm is not available")
    (tmp_path / "meeting.pgm").symlink_to(SHARED_BITMAP.resolve())
    path = tmp_path / "meeting.world"
    path.write_text(MEETING_WORLD)
    return path


def test_meeting_world_reads_as_the_paper_set_it_up(meeting: Path) -> None:
    s = stage.load(meeting)
    assert [r.name for r in s.robots] == ["robot0", "robot1"]
    assert s.odometry == OdometryNoise()  # the world sets no odom_error: our defaults
    assert [(r.start.x, r.start.y, r.start.theta) for r in s.robots if r.start] == [
        (0.0, 0.0, 0.0),
        (3.0, 0.0, 0.0),
    ]
    assert all(r.size == 0.45 for r in s.robots)
    assert (s.lidar.beams, s.lidar.fov_deg, s.lidar.max_range) == (500, 180.0, 5.6)
    assert s.lidar.mount_x == 0.135
    assert s.dt == pytest.approx(0.1) and s.duration == stage.DEFAULT_DURATION_S
    grid = world.load_map(s).grid
    assert grid.resolution == pytest.approx(0.05)
    assert (grid.origin.x, grid.origin.y) == pytest.approx((-15.05, -15.05))


def test_meeting_world_runs(meeting: Path, tmp_path: Path) -> None:
    s = stage.load(meeting).with_overrides(duration=3.0)
    result = sim.run(s, tmp_path / "run")
    assert result.ticks == 30
    # robot1 is 3 m ahead of robot0 (behind a small obstacle at first): once robot0 turns
    # away from the obstacle, Algorithm 1 sees robot1.
    assert any(d.detector == "robot0" and d.target == "robot1" for d in result.detections)


def test_defines_inherit_and_instances_override(tmp_path: Path) -> None:
    text = """
    define base position ( size [0.3 0.3 0.2] laser ( range_max 4 fov 90 samples 91 )
                           odom_error [0.03 0.02 0 0.05] )
    define bot base ( name "x" )
    bot ( pose [1 2 0 90] name "y" )
    bot ( pose [3 2 45] )
    floorplan ( bitmap "b.pgm" size [1 1 1] )
    """
    root, defines = stage.parse_world(text, tmp_path / "t.world")
    first = stage.resolve(root.children[0], defines)
    assert first.type == "position" and first.props["name"] == "y"
    assert first.props["size"] == [0.3, 0.3, 0.2]
    assert [c.type for c in first.children] == ["laser"]
    (tmp_path / "t.world").write_text(text)
    s = stage.load(tmp_path / "t.world")
    assert [r.name for r in s.robots] == ["y", "x"]
    assert s.robots[0].start is not None and s.robots[0].start.theta == pytest.approx(math.pi / 2)
    assert s.robots[1].start == Pose2D(3.0, 2.0, math.pi / 4)  # Stage 3's [x y yaw]
    assert (s.lidar.beams, s.lidar.fov_deg, s.lidar.max_range) == (91, 90.0, 4.0)
    assert s.odometry.scale_error == 0.05


def test_gps_localization_means_perfect_odometry(tmp_path: Path) -> None:
    (tmp_path / "w.world").write_text(
        'position ( localization "gps" )\nmodel ( bitmap "b.png" size [2 2 1] )\n'
    )
    assert stage.load(tmp_path / "w.world").odometry == OdometryNoise(0.0, 0.0, 0.0, 0.0)


def test_include_is_inlined(tmp_path: Path) -> None:
    (tmp_path / "robots.inc").write_text("define bot position ( size [0.4 0.4 0.2] )\n")
    (tmp_path / "w.world").write_text(
        'include "robots.inc"\nbot ( pose [1 1 0 0] )\nmodel ( bitmap "b.png" size [2 2 1] )\n'
    )
    s = stage.load(tmp_path / "w.world")
    assert s.robots[0].size == 0.4 and s.map_path == tmp_path / "b.png"


@pytest.mark.parametrize(
    "text, message",
    [
        ('floorplan ( bitmap "b.pgm" size [1 1 1]\n\n', "not closed"),
        ('position ( pose [1 2] )\nmodel ( bitmap "b" size [1 1 1] )', "line 1: pose must"),
        ('position ( pose [1 2 0] )\nmodel ( bitmap "b" size [1] )', "line 2: size must"),
        ("position ( )", "no floorplan"),
        ('model ( bitmap "b.pgm" size [1 1 1] )', "no position models"),
        (") junk", "without a matching"),
        ('interval_sim 0\nposition ( )\nmodel ( bitmap "b" size [1 1 1] )', "interval_sim"),
        ('include "nope.inc"', r"nope\.inc: included world file .* not found"),
    ],
)
def test_bad_worlds_are_named_errors(tmp_path: Path, text: str, message: str) -> None:
    path = tmp_path / "bad.world"
    path.write_text(text)
    with pytest.raises(ScenarioError, match=message):
        stage.load(path)
