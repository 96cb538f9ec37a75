"""collabslam: multi-robot collaborative exploration and mapping in 2D simulation.

The library behind the ``collabslam`` command. Modules:

- :mod:`collabslam.errors`   typed error family (the CLI turns these into one-line messages)
- :mod:`collabslam.geometry` SE(2) poses and transforms
- :mod:`collabslam.grid`     the :class:`~collabslam.grid.OccupancyGrid` type and its frames
- :mod:`collabslam.io.mapio`    ROS map_server YAML + PGM/PNG reading and writing
"""

from __future__ import annotations

__version__ = "0.1.0"
