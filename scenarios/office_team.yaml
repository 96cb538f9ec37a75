# Collaborative exploration: two Pioneers of one team in the bundled office
# (maps/office.yaml, 20 x 15 m). They start at opposite ends of the east-west corridor; the
# team map service (docs/exploration.md) merges their SLAM maps during the run (every 5 s,
# and at once when one robot detects the other), both then plan on the one team map with a
# shared costmap, and frontier coordination keeps them off each other's frontiers. The run
# ends when no frontier is left (or at 300 s) and writes RUN_DIR/team_blue.yaml beside each
# robot's map; metrics.json has each team's coverage against time and the team map's
# agreement with the true map. Schema: docs/simulate.md.
map: ../maps/office.yaml
duration: 300.0
dt: 0.1
seed: 7
robots:
  - name: robot_0
    team: blue
    start: {x: 2.5, y: 7.1, theta: 0.0}
  - name: robot_1
    team: blue
    start: {x: 17.5, y: 7.1, theta: 3.14159}
odometry:
  scale_error: 0.01
controller:
  type: explore
slam:
  enabled: true
team_map:
  enabled: true
  interval: 5.0          # s between merge attempts and re-checks
  coordination: true     # teammates' goals lower the utility of frontiers near them
  comm_range: null       # metres; null = unlimited (the paper)
