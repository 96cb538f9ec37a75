"""collabslam.slam.mapper: per-robot SLAM."""
