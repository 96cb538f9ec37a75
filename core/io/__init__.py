"""collabslam.io: map files, text/YAML reading, the run log, hints, bags."""
