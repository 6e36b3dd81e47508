# Shared best-response predictions (the paper's §6.2, Eq. 20; docs/algorithms.md, "Shared
# best-response predictions") on the benchmark's 3-agent cooperative setting (zoo entry
# Collection3-v0, as studies/ablation.yml), 5 seeds: br-TD3-d as it is (br_consensus 0, fully
# decentralized) and with br_consensus 1 (the weight Eq. 20 gives its KL term). The report: the
# team's final return, mean and 95% interval over seeds.
#
#   sb3-br study --config studies/consensus.yml --records docs/results/consensus --n-jobs 2
name: consensus
report: teams
seeds: [0, 1, 2, 3, 4]
budget: 1.0
settings:
  - {name: collection3, env: Collection3-v0}
variants:
  - {name: br_td3-d, algo: br_td3-d}
  - {name: br_td3-d.consensus=1, algo: br_td3-d, hyperparams: {br_consensus: 1.0}}
