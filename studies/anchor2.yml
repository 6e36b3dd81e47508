# The anchored best response, stage 2 (a best response that stays near what teammates do;
# stage 1 is studies/anchor.yml): the best br variants of stage 1 beside br-TD3-d as the paper
# defines it, the same anchors on br-SAC-d (each compared with br-SAC-d, 'paired_with'), and ITD3, ISAC,
# MADDPG and MASAC as references, on the easy, collection3 and spread settings, 8 seeds.
# The variants are stage 1's best two by its paired report (docs/anchor/anchor.md): lambda = 100 with
# br_leader_gradient off (final return +10.90 [+3.38, +18.06] over 10 seeds, the first interval to
# exclude 0) and lambda = 100 (final success +0.043 [+0.000, +0.077], 9 of 10 seeds ahead). Stage 1b's
# br_target stored (10 seeds) showed no measurable difference and did not change the order; lambda = 1
# was not run before stage 2 started.
# Cells that the benchmark or stage 1 already ran with exactly these settings are copied from their
# records ('reuse'), not trained again.
#
#   sb3-br study --config studies/anchor2.yml --records docs/results/anchor2 --n-jobs 2
# Rows of br_td3 that mean the paper's method name `br_anchor: 0, br_leader_gradient: true`, so that they
# stay the paper's whatever the zoo's entries default to (docs/results_studies.md, "Which best response
# the zoo trains"); a record leaves paper-valued options out of its settings.
name: anchor2
report: table
seeds: [0, 1, 2, 3, 4, 5, 6, 7]
budget: 1.0
reference: br_td3-d
eval_episodes: 50
eval_worlds: 50
final_eval_episodes: 200
reuse: [../docs/results/anchor, ../docs/results/benchmark]
settings:
  - {name: easy, env: EasyCollection-v0}
  - {name: collection3, env: Collection3-v0}
  - {name: spread, env: SimpleSpread-v3}
variants:
  - {name: br_td3-d, algo: br_td3-d, hyperparams: {br_anchor: 0, br_leader_gradient: true}}
  - {name: br_td3-d.anchor=100.leader=off, algo: br_td3-d, hyperparams: {br_anchor: 100, br_leader_gradient: false}}
  - {name: br_td3-d.anchor=100, algo: br_td3-d, hyperparams: {br_anchor: 100, br_leader_gradient: true}}
  - {name: br_sac-d, algo: br_sac-d}
  - {name: br_sac-d.anchor=100.leader=off, algo: br_sac-d, hyperparams: {br_anchor: 100, br_leader_gradient: false},
     paired_with: br_sac-d}
  - {name: br_sac-d.anchor=100, algo: br_sac-d, hyperparams: {br_anchor: 100}, paired_with: br_sac-d}
  - {name: itd3, algo: itd3}
  - {name: isac, algo: isac}
  - {name: maddpg, algo: maddpg}
  - {name: masac, algo: masac}
