# The anchored best response (docs/algorithms.md, "Anchored best response"), stage 1: br-TD3-d on the
# benchmark's 3-agent setting (zoo entry Collection3-v0), 10 seeds, with the br heads' loss
# -Q_int,1 + λ·mean‖π_br(s_i, a_i) − a_-i‖² for λ in {0 (the paper), 1, 10, 100} and "bc" (behaviour
# cloning alone); ITD3 and MADDPG as references. Every variant is compared with br_td3-d (λ = 0)
# seed by seed. Stage 1b: the best λ of stage 1 so far (100: the closest to br-TD3-d's interval
# excluding 0, 9 of 10 seeds ahead; "bc" trailed on its first seeds) with br_leader_gradient: false
# (the actor treats the predicted teammates as fixed) and with br_target: stored (the critic's target
# reads the teammates' stored next actions). Stage 2 (the best variants on the easy and spread
# settings and on br-SAC-d) is added once stage 1 decides.
#
#   sb3-br study --config studies/anchor.yml --records docs/results/anchor --n-jobs 2
# Rows of br_td3 that mean the paper's method name `br_anchor: 0, br_leader_gradient: true`, so that they
# stay the paper's whatever the zoo's entries default to (docs/results_studies.md, "Which best response
# the zoo trains"); a record leaves paper-valued options out of its settings.
name: anchor
report: table
seeds: [0, 1, 2, 3, 4, 5, 6, 7, 8, 9]
budget: 1.0
reference: br_td3-d
# The same evaluation as the ablation's: its br_td3-d and itd3 runs are these cells, copied.
eval_episodes: 50
eval_worlds: 50
final_eval_episodes: 200
reuse: [../docs/results/ablation]
settings:
  - {name: collection3, env: Collection3-v0}
variants:
  - {name: br_td3-d, algo: br_td3-d, hyperparams: {br_anchor: 0, br_leader_gradient: true}}
  - {name: br_td3-d.anchor=10, algo: br_td3-d, hyperparams: {br_anchor: 10, br_leader_gradient: true}}
  - {name: br_td3-d.anchor=1, algo: br_td3-d, hyperparams: {br_anchor: 1, br_leader_gradient: true}}
  - {name: br_td3-d.anchor=100, algo: br_td3-d, hyperparams: {br_anchor: 100, br_leader_gradient: true}}
  - {name: br_td3-d.anchor=bc, algo: br_td3-d, hyperparams: {br_anchor: bc, br_leader_gradient: true}}
  - {name: br_td3-d.anchor=100.leader=off, algo: br_td3-d, hyperparams: {br_anchor: 100, br_leader_gradient: false}}
  - {name: br_td3-d.anchor=100.target=stored, algo: br_td3-d, hyperparams: {br_anchor: 100, br_leader_gradient: true, br_target: stored}}
  - {name: itd3, algo: itd3}
  - {name: maddpg, algo: maddpg}
