# Where modelling teammates should pay: the max-of-two-quadratics game (DifferentialGame-v0: one step,
# a wide hill around a local peak 0 at (-5, -5), a narrow one around the global peak 10 at (5, 5)) and
# the same payoff on two particles' positions (CoordinationTrap-v0, 25 steps), built so that
# independent gradient learners end at the local peak (relative overgeneralization). Every variant
# trains with the zoo entries' settings, the same for every algorithm (zoo_configs/*.yml,
# DifferentialGame-v0 / CoordinationTrap-v0): on the game 2,048 uniform warm-up transitions of 12,800
# (16%: br-TD3-d's critic then holds the global peak, Q_int 8.3 against the true 10, beside 0.1 at
# the local one, seed 0; a shorter warm-up lost it), one round of 16 gradient steps per 64 transitions.
#
#   sb3-br study --config studies/trap.yml --records docs/results/trap -f docs/trap --n-jobs 2
#
# The report (sb3_br/zoo/lab/trap_report.py) gives the seeds that end in the global basin with a Wilson
# interval, which part failed first on the game (data, critic, head, leader:
# sb3_br/common/game_diagnostics.py), each br variant paired with its independent twin, and the
# contour figure of the greedy joint actions over training.
name: trap
description: >-
  Where modelling teammates should pay: the max-of-two-quadratics game (DifferentialGame-v0) and its
  particle form (CoordinationTrap-v0), built so that independent gradient learners end at the local
  peak. Every algorithm trains with the same zoo settings; each br variant is paired with its
  independent twin (br-TD3 with ITD3, br-SAC with ISAC).
report: trap
seeds: [0, 1, 2, 3, 4, 5, 6, 7, 8, 9]
budget: 1.0
reference: itd3
final_eval_episodes: 50
settings:
  - {name: game, env: DifferentialGame-v0, seeds: [0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15, 16, 17, 18, 19]}
  - {name: trap, env: CoordinationTrap-v0}
variants:
  - {name: br_td3-d, algo: br_td3-d, hyperparams: {br_anchor: 0, br_leader_gradient: true}}
  - {name: br_td3-d.anchor=100.leader=off, algo: br_td3-d, hyperparams: {br_anchor: 100, br_leader_gradient: false}}
  - {name: br_td3-d.search, algo: br_td3-d, hyperparams: {br_anchor: 0, br_leader_gradient: true, br_search: 32}}
  - {name: br_td3-d.search+leader, algo: br_td3-d,
     hyperparams: {br_anchor: 0, br_leader_gradient: true, br_search: 32, leader_search: 32}}
  - {name: br_sac-d, algo: br_sac-d}
  - {name: br_sac-d.search, algo: br_sac-d, hyperparams: {br_search: 32}}
  - {name: br_sac-d.search+leader, algo: br_sac-d, hyperparams: {br_search: 32, leader_search: 32}}
  - {name: itd3, algo: itd3}
  - {name: isac, algo: isac}
  - {name: maddpg, algo: maddpg}
  - {name: masac, algo: masac}
  # The on-policy baselines users run instead (zoo_configs/{ippo,mappo,ppo_supersuit}.yml, the same budgets),
  # each paired with ITD3 (the reference), with the paper's br-TD3-d and with the best off-policy row on the
  # game (br-SAC-d with both searches: 10 of its first 10 seeds in the global basin).
  - {name: ippo, algo: ippo, also_paired_with: [br_td3-d, br_sac-d.search+leader]}
  - {name: mappo, algo: mappo, also_paired_with: [br_td3-d, br_sac-d.search+leader]}
  - {name: ppo_supersuit, algo: ppo_supersuit, also_paired_with: [br_td3-d, br_sac-d.search+leader]}
