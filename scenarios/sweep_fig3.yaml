# The paper's Fig. 3 / equation 5 study (docs/sweep.md): the acceptance index omega of the
# best hypothesis so far against N_iter = 1..21, for epsilon = 0, theta_r/2 and theta_r/3,
# on two robots' SLAM maps of seed_meeting at three stages of exploration (partly explored,
# almost fully, fully: 120, 240 and 420 s of sweep_meeting_2robots.yaml; maps of about
# 750 x 1070 cells), with the runtime per hypothesis over 3 repeats.
#   collabslam sweep scenarios/sweep_fig3.yaml -o runs/fig3
# The simulation runs once (its maps are kept in OUT/pairs/); reruns resume.
name: fig3
repeats: 3
merge:
  pairs:
    - name: meeting
      scenario: sweep_meeting_2robots.yaml
      stages: [120, 240, 420]          # simulated seconds
  grid:
    hypotheses: "1..21"                # N_iter
    epsilon: [0, "theta_r/2", "theta_r/3"]
    theta_res: [1.0]                   # theta_r, degrees
