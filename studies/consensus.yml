# Shared best-response predictions (the paper's §6.2, Eq. 20; docs/algorithms.md, "Shared
# best-response predictions") on the benchmark's 3-agent cooperative setting (zoo entry
# Collection3-v0, as studies/ablation.yml), 10 seeds: br-TD3-d as it is (br_consensus 0, fully
# decentralized) and with br_consensus 1 (the weight Eq. 20 gives its KL term). The report: the
# team's final return, mean and 95% interval over seeds.
#
#   sb3-br study --config studies/consensus.yml --records docs/results/consensus --n-jobs 2
# Rows of br_td3 that mean the paper's method name `br_anchor: 0, br_leader_gradient: true`, so that they
# stay the paper's whatever the zoo's entries default to (docs/results_studies.md, "Which best response
# the zoo trains"); a record leaves paper-valued options out of its settings.
name: consensus
report: teams
seeds: [0, 1, 2, 3, 4, 5, 6, 7, 8, 9]
budget: 1.0
reference: br_td3-d
# br_td3-d's runs are the ablation's (the same cells): copied, not trained again.
reuse: [../docs/results/ablation]
# Evaluation sized to rank algorithms: 50 greedy
# episodes per evaluation point on 50 batched worlds, and the final model on 200 episodes of fresh worlds.
eval_episodes: 50
eval_worlds: 50
final_eval_episodes: 200
settings:
  - {name: collection3, env: Collection3-v0}
variants:
  - {name: br_td3-d, algo: br_td3-d, hyperparams: {br_anchor: 0, br_leader_gradient: true}}
  - {name: br_td3-d.consensus=1, algo: br_td3-d, hyperparams: {br_anchor: 0, br_leader_gradient: true, br_consensus: 1.0}}
