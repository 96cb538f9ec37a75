# Four Pioneers in the bundled office (maps/office.yaml) for a longer run: two start in
# the corridor, two at seeded random free places (start: random; the seed decides where).
# Only robot_0 and robot_2 run Algorithm 1; all four explore (Algorithm 3) and map with
# their own SLAM. Schema: docs/simulate.md.
map: ../maps/office.yaml
duration: 300.0
dt: 0.1
seed: 11
detectors: [robot_0, robot_2]
robots:
  - {name: robot_0, team: blue, start: {x: 2.5, y: 7.1, theta: 0.0}}
  - {name: robot_1, team: green, start: {x: 17.5, y: 7.1, theta: 3.14159}}
  - {name: robot_2, team: red, start: random}
  - {name: robot_3, team: yellow, start: random}
lidar: {beams: 500, fov_deg: 180.0, max_range: 5.6, rate_hz: 10.0, range_std: 0.01}
odometry: {translation_std: 0.02, rotation_std: 0.02, heading_std: 0.01, scale_error: 0.01}
detection: {range_std: 0.02, bearing_std: 0.01}
controller: {type: explore}
scans_every: 1
slam: {enabled: true, every: 60.0}   # per-robot SLAM maps in RUN_DIR/<robot>.yaml
