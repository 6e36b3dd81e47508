# Teams and opponents (the paper's §6.1; docs/algorithms.md, "Competitive and mixed teams") on
# mpe2's competitive worlds with continuous actions (zoo entries SimpleAdversary-v3 and
# SimpleTag-v3: the same learner settings and budget for every algorithm), 5 seeds: br-TD3-d with
# teams (adversaries against good agents) whose opponents are zero-sum or general-sum, br-TD3-d
# treating every agent as one team (the cooperative br-AC, rewards averaged across opponents in
# Eq. 14), MADDPG and ITD3. The report: each team's final return, mean and 95% interval over seeds.
#
#   sb3-br study --config studies/competitive.yml --records docs/results/competitive --n-jobs 2
# Rows of br_td3 that mean the paper's method name `br_anchor: 0, br_leader_gradient: true`, so that they
# stay the paper's whatever the zoo's entries default to (docs/results_studies.md, "Which best response
# the zoo trains"); a record leaves paper-valued options out of its settings.
name: competitive
report: teams
seeds: [0, 1, 2, 3, 4]
budget: 1.0
settings:
  # One adversary against two good agents that share a reward.
  - {name: adversary, env: SimpleAdversary-v3}
  # Three predators (one shared reward) against one faster prey.
  - {name: tag, env: SimpleTag-v3}
variants:
  - {name: br_td3-d.zero_sum, algo: br_td3-d, hyperparams: {br_anchor: 0, br_leader_gradient: true, opponents: zero_sum}}
  - {name: br_td3-d.general_sum, algo: br_td3-d, hyperparams: {br_anchor: 0, br_leader_gradient: true, opponents: general_sum}}
  - {name: br_td3-d.one_team, algo: br_td3-d, hyperparams: {br_anchor: 0, br_leader_gradient: true, teams: null}}
  - {name: maddpg, algo: maddpg}
  - {name: itd3, algo: itd3}
