# Two Pioneers in the bundled office (maps/office.yaml, 20 x 15 m at 0.05 m/cell).
# They start at opposite ends of the east-west corridor, facing each other, with the
# paper's LIDAR (180 degrees, 5.6 m, 500 beams at 10 Hz); each explores on its own with
# Algorithm 3 (local explorer + frontier/A* navigation on its own SLAM map) and builds its
# own SLAM map, which `collabslam merge` then merges. In 300 s their maps overlap enough to
# merge confidently. Schema: docs/simulate.md.
map: ../maps/office.yaml        # relative to this file
duration: 300.0                 # s
dt: 0.1                         # s
seed: 7
robots:
  - name: robot_0
    team: blue
    start: {x: 2.5, y: 7.1, theta: 0.0}
  - name: robot_1
    team: green
    start: {x: 17.5, y: 7.1, theta: 3.14159}
lidar:
  beams: 500
  fov_deg: 180.0
  max_range: 5.6
  rate_hz: 10.0
  range_std: 0.01
odometry:
  translation_std: 0.02
  rotation_std: 0.02
  heading_std: 0.01
  scale_error: 0.01
detection:
  range_std: 0.02
  bearing_std: 0.01
controller:                     # Algorithm 3 (docs/navigation.md); 'wander' is the simple driver
  type: explore
slam:                           # core/slam/mapper.py per robot; maps in RUN_DIR/<robot>.yaml
  enabled: true
  every: 30.0                   # s between intermediate map writes (0 = only at the end)
scans_every: 1
