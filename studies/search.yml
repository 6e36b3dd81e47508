# Whether the searching best response and leader cost anything where independent learners already do
# well: br-TD3-d and br-SAC-d with br_search and leader_search (K = 32 each, as in studies/trap.yml,
# where br-TD3 with both reached the max-of-two-quadratics game's global peak and ITD3 did not) on the
# benchmark's six settings, 8 seeds, each paired with its independent twin trained here too (records
# pair only within one numerics fingerprint), beside the paper's br-TD3-d and br-SAC-d.
#
#   sb3-br study --config studies/search.yml --records docs/results/search -f docs/search --n-jobs 2
name: search
description: >-
  The searching best response and leader (br_search, leader_search) on the benchmark's six settings,
  each br variant paired with its independent twin.
report: table
seeds: [0, 1, 2, 3, 4, 5, 6, 7]
budget: 1.0
reference: itd3
# The benchmark's records of identical runs from this machine's numerics (ITD3 and br-TD3-d on three settings) are
# adopted instead of trained again.
reuse: [../docs/results/benchmark]
eval_episodes: 50
eval_worlds: 50
final_eval_episodes: 200
settings:
  - {name: easy, env: EasyCollection-v0}
  - {name: collection3, env: Collection3-v0}
  - {name: spread, env: SimpleSpread-v3}
  - {name: vmas_navigation, env: VmasNavigation-v0}
  - {name: vmas_balance, env: VmasBalance-v0}
  - {name: vmas_give_way, env: VmasGiveWay-v0}
variants:
  - {name: itd3, algo: itd3}
  - {name: isac, algo: isac}
  - {name: br_td3-d, algo: br_td3-d, hyperparams: {br_anchor: 0, br_leader_gradient: true}}
  - {name: br_td3-d.search+leader, algo: br_td3-d,
     hyperparams: {br_anchor: 0, br_leader_gradient: true, br_search: 32, leader_search: 32}}
  - {name: br_sac-d, algo: br_sac-d}
  - {name: br_sac-d.search+leader, algo: br_sac-d, hyperparams: {br_search: 32, leader_search: 32}}
