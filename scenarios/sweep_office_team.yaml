# Four Pioneers of one team (blue) in the bundled office, for the sweeps' simulation
# studies (scenarios/sweep_collab.yaml takes its first 1, 2 or 4 robots). Like
# office_4robots.yaml, but every robot is in the same team and detects the others.
map: ../maps/office.yaml
duration: 300.0
dt: 0.1
seed: 0
robots:
  - {name: robot_0, team: blue, start: {x: 2.5, y: 7.1, theta: 0.0}}
  - {name: robot_1, team: blue, start: {x: 17.5, y: 7.1, theta: 3.14159}}
  - {name: robot_2, team: blue, start: random}
  - {name: robot_3, team: blue, start: random}
lidar: {beams: 500, fov_deg: 180.0, max_range: 5.6, rate_hz: 10.0, range_std: 0.01}
odometry: {translation_std: 0.02, rotation_std: 0.02, heading_std: 0.01, scale_error: 0.01}
detection: {range_std: 0.02, bearing_std: 0.01}
controller: {type: explore}
slam: {enabled: true}
