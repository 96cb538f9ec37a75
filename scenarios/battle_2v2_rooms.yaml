# Battle mode, 2 vs 2 on the second battle map (maps/battle_rooms.yaml, 20 x 20 m, drawn by
# maps/make_battle_map.py from the floor-plan generator; nothing was tuned on it): the
# same teams and rules as battle_2v2.yaml, each team's first robot at one end of the
# east-west corridor, the second at a seeded random free start. Rules: docs/battle.md.
map: ../maps/battle_rooms.yaml
duration: 600.0
dt: 0.1
seed: 1
robots:
  - {name: blue_0, team: blue, start: {x: 1.5, y: 10.3, theta: 0.0}}
  - {name: blue_1, team: blue, start: random}
  - {name: red_0, team: red, start: {x: 18.5, y: 10.3, theta: 3.14159}}
  - {name: red_1, team: red, start: random}
lidar: {beams: 180, fov_deg: 180.0, max_range: 5.6, rate_hz: 10.0, range_std: 0.01}
odometry: {translation_std: 0.02, rotation_std: 0.02, heading_std: 0.01, scale_error: 0.01}
detection: {range_std: 0.02, bearing_std: 0.01}
controller: {type: explore}
slam: {enabled: true}
# blue's robots merge their maps during the run (collaborative exploration): the team map
# gives them the team frame in which they share enemy reports and positions
team_map: {teams: [blue]}
game:
  health: 100.0
  damage: 25.0
  cooldown: 5.0          # s between shots (the paper's code)
  range: 5.0             # m
  fov_deg: 60.0          # the gun's view, centred on the heading
  hit_near: 0.9          # hit probability at 0 m, falling linearly to ...
  hit_far: 0.3           # ... this at 5 m
  report_ttl: 10.0       # s an enemy report stays valid
  teams:
    blue: {controller: {type: tactics}, share_reports: true}
    red: {controller: {type: wander_shoot}}
