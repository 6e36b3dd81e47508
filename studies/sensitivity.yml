# Sensitivity of br-TD3-d and MADDPG to one setting at a time: static goals, 3 seeds, everything
# else at the paper's protocol (zoo entry CooperativeCollectionStatic-v0; budget 1.0 = its
# 1,000,000 timesteps), 50 worlds per run (50 x 200-step episodes end together, so a
# run ends exactly the protocol's 5,000 episodes and 500 evaluations; 64 would end 4,992). The protocol's values: goal radius 0.02, 5 gradient
# steps per update round, force_scaling 'paper' (Eq. 29 as printed), cost_estimate 'max'
# (br-TD3 only; 'paper_min' is Eq. 14 as printed), Gaussian exploration noise 0.1.
#
#   sb3-br study --config studies/sensitivity.yml --records docs/results/sensitivity --n-jobs 2
# Rows of br_td3 that mean the paper's method name `br_anchor: 0, br_leader_gradient: true`, so that they
# stay the paper's whatever the zoo's entries default to (docs/results_studies.md, "Which best response
# the zoo trains"); a record leaves paper-valued options out of its settings.
name: sensitivity
description: >-
  Each variant changes one setting of the static-goal protocol; the first row of each algorithm is
  the protocol itself.
report: table
seeds: [0, 1, 2]
budget: 1.0
n_envs: 50
# The protocol rows (br_td3-d, maddpg) are exactly Table 1's static runs of the same seeds: their
# records are copied from there (settings compared key by key) instead of trained twice.
reuse: [../docs/results/table1]
# The report adds r(2), d_ev and d_ex per variant beside the paper's Table 1 (sensitivity_paper.png).
compare: table1
settings:
  - name: static
    env: CooperativeCollectionStatic-v0
variants:
  - {name: br_td3-d, algo: br_td3-d, hyperparams: {br_anchor: 0, br_leader_gradient: true}}
  - {name: br_td3-d.goal_radius=0.05, algo: br_td3-d, hyperparams: {br_anchor: 0, br_leader_gradient: true}, env_kwargs: {goal_radius: 0.05}}
  - {name: br_td3-d.goal_radius=0.1, algo: br_td3-d, hyperparams: {br_anchor: 0, br_leader_gradient: true}, env_kwargs: {goal_radius: 0.1}}
  - {name: br_td3-d.gradient_steps=25, algo: br_td3-d, hyperparams: {br_anchor: 0, br_leader_gradient: true, gradient_steps: 25}}
  - {name: br_td3-d.force_scaling=dt, algo: br_td3-d, hyperparams: {br_anchor: 0, br_leader_gradient: true}, env_kwargs: {force_scaling: dt}}
  - {name: br_td3-d.cost_estimate=paper_min, algo: br_td3-d, hyperparams: {br_anchor: 0, br_leader_gradient: true, cost_estimate: paper_min}}
  - {name: br_td3-d.noise_std=0.3, algo: br_td3-d, hyperparams: {br_anchor: 0, br_leader_gradient: true, noise_std: 0.3}}
  - {name: maddpg, algo: maddpg}
  - {name: maddpg.goal_radius=0.05, algo: maddpg, env_kwargs: {goal_radius: 0.05}}
  - {name: maddpg.goal_radius=0.1, algo: maddpg, env_kwargs: {goal_radius: 0.1}}
  - {name: maddpg.gradient_steps=25, algo: maddpg, hyperparams: {gradient_steps: 25}}
  - {name: maddpg.force_scaling=dt, algo: maddpg, env_kwargs: {force_scaling: dt}}
  - {name: maddpg.noise_std=0.3, algo: maddpg, hyperparams: {noise_std: 0.3}}
