# A small sweep of both kinds (docs/sweep.md), under 2 minutes on 2 cores:
#   collabslam sweep scenarios/sweep_smoke.yaml -o runs/smoke
# merge study: the two robots' SLAM maps of office_2robots.yaml after 20 and 40 s, N 1..5,
# epsilon 0 and theta_r/2; simulation study: 1 and 2 robots of office_4robots.yaml, seeds
# 0 and 1, 20 s each.
name: smoke
repeats: 1
merge:
  pairs:
    - name: office
      scenario: office_2robots.yaml
      stages: [20, 40]
  grid:
    hypotheses: "1..5"
    epsilon: [0, "theta_r/2"]
    theta_res: [1.0]
simulate:
  scenario: office_4robots.yaml
  duration: 20.0
  grid:
    robots: [1, 2]
    seed: [0, 1]
