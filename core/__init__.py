"""collabslam: multi-robot collaborative exploration and mapping in 2D simulation.

The library behind the ``collabslam`` command, in layers (docs/architecture.md; checked by
import-linter, see pyproject.toml): each imports only from the layers below it.

- ground floor: :mod:`collabslam.errors` (the error family), :mod:`collabslam.geometry`
  (SE(2) poses and transforms), :mod:`collabslam.grid` (:class:`~collabslam.grid.OccupancyGrid`
  and its frames), :mod:`collabslam.raycast` (grid ray casting), :mod:`collabslam.robot`
  (the robot interface: observations, controller and SLAM protocols)
- :mod:`collabslam.io`: map files, text/YAML, the configuration reader, the run log,
  hints, ROS bags
- the parts, independent of each other: :mod:`collabslam.slam` (per-robot SLAM),
  :mod:`collabslam.merge` (map merging), :mod:`collabslam.nav` (costmap, A*, frontiers,
  controllers, Algorithm 3)
- :mod:`collabslam.sim`: scenarios, the world, sensors, detection, plug-ins, the loop
- :mod:`collabslam.cli`: the commands (the only layer that uses typer and rich)
"""

from __future__ import annotations

__version__ = "0.1.0"
