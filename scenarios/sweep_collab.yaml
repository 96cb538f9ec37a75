# The collaboration study of issue 13 (docs/sweep.md): 1, 2 and 4 robots of one team on
# office_4robots.yaml's floor, with team map sharing on and off and frontier coordination
# on and off, 3 seeds each, 300 s per run; the table gets coverage.<team>.t90_s / t95_s,
# the team maps' omega and the adopted transforms' errors from each run's metrics.json.
#   collabslam sweep scenarios/sweep_collab.yaml -o runs/collab
# It needs the scenario section team_map {enabled, interval, coordination} (issue 13):
# until the simulator has it, the sweep stops before running anything, naming the key.
name: collab
simulate:
  scenario: sweep_office_team.yaml
  duration: 300.0
  grid:
    robots: [1, 2, 4]
    team_map.enabled: [true, false]
    team_map.coordination: [true, false]
    seed: [0, 1, 2]
