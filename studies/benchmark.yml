# The benchmark: the 8 off-policy algorithms and 3 on-policy baselines on six cooperative settings (three particle/mpe2 worlds, three VMAS), 8 seeds each, the same budget
# for every algorithm and the hyperparameters of the zoo configs (zoo_configs/{algo}.yml, entries
# EasyCollection-v0, Collection3-v0 and SimpleSpread-v3: the same learner settings in every file).
# The report is rliable's (interquartile mean with stratified-bootstrap intervals, performance
# profiles; sb3_br/zoo/lab/stats.py), normalized by a random team measured once per setting.
#
#   sb3-br study --config studies/benchmark.yml --records docs/results/benchmark --n-jobs 2
# Rows of br_td3 that mean the paper's method name `br_anchor: 0, br_leader_gradient: true`, so that they
# stay the paper's whatever the zoo's entries default to (docs/results_studies.md, "Which best response
# the zoo trains"); a record leaves paper-valued options out of its settings.
name: benchmark
report: benchmark
seeds: [0, 1, 2, 3, 4, 5, 6, 7]
budget: 1.0
reference: br_td3-d
# Cells another study already ran with the same settings are copied, not trained again: br_td3-d's and
# itd3's collection3 runs are the ablation's; the anchor studies' paper-method rows (br_td3-d, br_sac-d)
# and their references on easy, collection3 and spread are the benchmark's cells too.
reuse: [../docs/results/ablation, ../docs/results/anchor, ../docs/results/anchor2]
# Evaluation sized to rank algorithms: 50 greedy
# episodes per evaluation point on 50 batched worlds, and the final model on 200 episodes of fresh worlds.
eval_episodes: 50
eval_worlds: 50
final_eval_episodes: 200
settings:
  # The easy preset of sb3_br/presets.py: 2 agents, fixed goals, goal radius 0.15.
  - {name: easy, env: EasyCollection-v0}
  # 3 agents, static goals drawn from the seed, goal radius 0.1, 0.5 arena, 100-step episodes.
  - {name: collection3, env: Collection3-v0}
  # mpe2's simple_spread_v3 with continuous actions (no success flag: ranked on the normalized return).
  - {name: spread, env: SimpleSpread-v3}
  # VMAS (envs/vmas_env.py, docs/guides/vmas.md): 3 agents to their goals; 3 agents carrying a package on a
  # line to its goal; 2 agents swapping sides through a one-agent passage (one must give way). Success:
  # the adapter's flag from the scenario's state (docs/guides/vmas.md). Learner settings: the zoo's VMAS
  # entries, chosen once by MADDPG's -optimize search (docs/guides/vmas.md, "The zoo").
  - {name: vmas_navigation, env: VmasNavigation-v0}
  - {name: vmas_balance, env: VmasBalance-v0}
  - {name: vmas_give_way, env: VmasGiveWay-v0}
variants:
  - {name: br_td3-d, algo: br_td3-d, hyperparams: {br_anchor: 0, br_leader_gradient: true}}
  - {name: br_td3-n, algo: br_td3-n, hyperparams: {br_anchor: 0, br_leader_gradient: true}}
  - {name: br_sac-d, algo: br_sac-d}
  - {name: br_sac-n, algo: br_sac-n}
  - {name: maddpg, algo: maddpg}
  - {name: masac, algo: masac}
  - {name: itd3, algo: itd3}
  - {name: isac, algo: isac}
  # The on-policy baselines users run instead: one PPO per agent, MAPPO's centralized value, and SB3's own PPO
  # on SuperSuit copies with its parameters shared (zoo_configs/{ippo,mappo,ppo_supersuit}.yml: the learner
  # settings of MAPPO's -optimize search per setting, docs/modules/mappo.md). Each is paired with br-TD3-d
  # and with ISAC, the off-policy row ahead of br-TD3-d by the most over the six settings.
  - {name: ippo, algo: ippo, also_paired_with: isac}
  - {name: mappo, algo: mappo, also_paired_with: isac}
  - {name: ppo_supersuit, algo: ppo_supersuit, also_paired_with: isac}
