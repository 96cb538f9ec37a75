# The battle tournament of issue 16 (docs/battle.md): scenarios/battle_2v2.yaml (2 vs 2 in
# maps/office.yaml) per seed and match-up. Every match-up is two cases with the sides
# swapped (blue's corridor start and random second start go to the other side), and the
# summary adds them up: the win rate of side A over both. Sides: tactics+maps is the
# tactics team with the team map service on for it (team_map.teams: [its team]),
# tactics the same controller without it (so without a team frame: each robot keeps its
# own enemy reports), baseline is wander_shoot.
#   collabslam sweep scenarios/sweep_battle.yaml -o runs/battle_sweep --workers 2
# Held-out seeds are 100-119 (tuning looked at 0-19): 20 seeds x 4 cases = 80 games, about
# 15 CPU minutes. The second battle map has its own starts: its own specification
# (simulate.scenario: battle_2v2_rooms.yaml).
name: battle
seed: 100        # seeds 100, 101, ..., 119 (seed + repeat), each played both ways
repeats: 20
simulate:
  scenario: battle_2v2.yaml
  duration: 600.0
  cases:
    maps-baseline:
      set:
        game.teams: {blue: {controller: {type: tactics}}, red: {controller: {type: wander_shoot}}}
        team_map: {teams: [blue]}
      sides: {blue: tactics+maps, red: baseline}
    baseline-maps:
      set:
        game.teams: {blue: {controller: {type: wander_shoot}}, red: {controller: {type: tactics}}}
        team_map: {teams: [red]}
      sides: {blue: baseline, red: tactics+maps}
    maps-tactics:
      set:
        game.teams: {blue: {controller: {type: tactics}}, red: {controller: {type: tactics}}}
        team_map: {teams: [blue]}
      sides: {blue: tactics+maps, red: tactics}
    tactics-maps:
      set:
        game.teams: {blue: {controller: {type: tactics}}, red: {controller: {type: tactics}}}
        team_map: {teams: [red]}
      sides: {blue: tactics, red: tactics+maps}
