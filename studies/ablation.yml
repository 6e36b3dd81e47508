# Ablation of br-TD3-d on the benchmark's 3-agent setting (zoo entry Collection3-v0), 10 seeds:
# as it is; without the native cost critic (use_native_critic: false); without the best response
# (use_best_response: false); and ITD3, independent learners with neither. Every variant is compared
# with br_td3-d seed by seed (the report's paired section).
#
#   sb3-br study --config studies/ablation.yml --records docs/results/ablation --n-jobs 2
# Rows of br_td3 that mean the paper's method name `br_anchor: 0, br_leader_gradient: true`, so that they
# stay the paper's whatever the zoo's entries default to (docs/results_studies.md, "Which best response
# the zoo trains"); a record leaves paper-valued options out of its settings.
name: ablation
report: table
seeds: [0, 1, 2, 3, 4, 5, 6, 7, 8, 9]
budget: 1.0
reference: br_td3-d
# Evaluation sized to rank algorithms: 50 greedy
# episodes per evaluation point on 50 batched worlds, and the final model on 200 episodes of fresh worlds.
eval_episodes: 50
eval_worlds: 50
final_eval_episodes: 200
# Its br_td3-d and itd3 cells are the benchmark's Collection3 rows on seeds 0-7: an identical run made
# with today's numerics fingerprint is copied, not trained again.
reuse: [../docs/results/benchmark]
settings:
  - {name: collection3, env: Collection3-v0}
variants:
  - {name: br_td3-d, algo: br_td3-d, hyperparams: {br_anchor: 0, br_leader_gradient: true}}
  - {name: br_td3-d.no_native_critic, algo: br_td3-d, hyperparams: {br_anchor: 0, br_leader_gradient: true, use_native_critic: false}}
  - {name: br_td3-d.no_best_response, algo: br_td3-d, hyperparams: {br_anchor: 0, br_leader_gradient: true, use_best_response: false}}
  - {name: itd3, algo: itd3}
