# Two Pioneers in seed_meeting (../shared/maps: the gmapping map of the building the
# original paper's 2-robot Stage runs used, 30 x 30 m at 0.05 m/cell), starting at the two
# ends of the building, each exploring alone (Algorithm 3) and mapping with its own SLAM at
# 0.025 m/cell, so a fully explored map is about 750 x 1070 cells. The merge study of
# scenarios/sweep_fig3.yaml takes both robots' SLAM maps at three stages of this run.
map: ../../shared/maps/seed_meeting.yaml   # ../shared from the repository root
duration: 420.0
dt: 0.1
seed: 3
robots:
  - {name: robot_0, team: blue, start: {x: 10.0, y: 22.1, theta: -0.8}}
  - {name: robot_1, team: blue, start: {x: 21.5, y: 6.6, theta: 2.3}}
lidar: {beams: 500, fov_deg: 180.0, max_range: 5.6, rate_hz: 10.0, range_std: 0.01}
odometry: {translation_std: 0.02, rotation_std: 0.02, heading_std: 0.01, scale_error: 0.01}
detection: {range_std: 0.02, bearing_std: 0.01}
controller: {type: explore}
slam: {enabled: true, params: {resolution: 0.025}}
