"""Pictures and videos of maps, runs and bags, and runs exported as ROS bags.

- :mod:`~collabslam.render.draw`: the one drawing module (a world <-> pixel frame, maps as
  images, walls, robots, trails, beams, lines, paths, frontiers, legend and banner boxes,
  PNG encoding). Everything else that draws goes through it.
- :mod:`~collabslam.render.figures`: still pictures other commands write (``merge
  --overlay``, ``plan --png``).
- :mod:`~collabslam.render.raster`: a fast vectorised log-odds fill of laser scans into a
  grid (rebuilds maps from logged scans; not SLAM).
- :mod:`~collabslam.render.run`: a run log read into arrays (poses per tick, scans,
  detections, merge events, plans) with the maps found beside it.
- :mod:`~collabslam.render.sources`: laser records from bags (and, later, CARMEN logs) with
  automatic topic and frame choice; TUM trajectories.
- :mod:`~collabslam.render.scene`: frames of a run or of laser records at given times.
- :mod:`~collabslam.render.output`: PNG / GIF / MP4 writers with staged (temp + rename)
  outputs.
- :mod:`~collabslam.render.export`: a run as a ROS 2 bag (MCAP storage) or a ROS 1 bag.
"""
