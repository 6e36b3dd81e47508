# Ablation of br-TD3-d on the benchmark's 3-agent setting (zoo entry Collection3-v0), 5 seeds:
# as it is; without the native cost critic (use_native_critic: false); without the best response
# (use_best_response: false); and ITD3, independent learners with neither.
#
#   sb3-br study --config studies/ablation.yml --records docs/results/ablation --n-jobs 2
name: ablation
report: table
seeds: [0, 1, 2, 3, 4]
budget: 1.0
settings:
  - {name: collection3, env: Collection3-v0}
variants:
  - {name: br_td3-d, algo: br_td3-d}
  - {name: br_td3-d.no_native_critic, algo: br_td3-d, hyperparams: {use_native_critic: false}}
  - {name: br_td3-d.no_best_response, algo: br_td3-d, hyperparams: {use_best_response: false}}
  - {name: itd3, algo: itd3}
