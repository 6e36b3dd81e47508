# br-TD3 (Eqs. 13-18, docs/algorithms.md) on the paper's protocol (Gabler & Wollherr 2024, Tables A1-A3), rl-zoo format.
#
# Top keys are env ids; `default` serves any env id without its own entry. A key that is not a
# registered env id is a config *variant* and names the env it builds with `env_id`: the paper's
# static-goal setting is `CooperativeCollectionStatic-v0` (train with
# `sb3-br train --algo br_td3 --env CooperativeCollectionStatic-v0`), the random-goal one
# `CooperativeCollection-v0`. The variant reuses the protocol through a YAML anchor and only
# changes `env_kwargs`.
#
# Protocol: 3 agents, 5,000 exploration episodes of 200 steps (1,000,000 joint steps), updates
# every 5th episode with 5 gradient steps per agent and batches of 1,024, a replay buffer of 1,000
# episodes per agent, gamma 0.95, tau 0.01 (Table A3), learning rate 0.01 for every network,
# hidden layers (64, 64), and one greedy 100-step evaluation episode after every 10th
# exploration episode (`eval_every_episodes`, `eval_episodes`, `eval_env_kwargs`).
# `learning_starts: 1024` = one batch of random steps before the first update.
CooperativeCollection-v0: &protocol
  n_timesteps: 1000000
  policy: MlpPolicy
  n_envs: 1
  env_kwargs:
    n_agents: 3
    max_cycles: 200
    static_goals: false
  eval_env_kwargs:
    max_cycles: 100
  eval_every_episodes: 10
  eval_episodes: 1
  learning_starts: 1024
  buffer_size: 200000
  batch_size: 1024
  train_freq: [5, "episode"]
  gradient_steps: 5
  gamma: 0.95
  tau: 0.01
  learning_rate: 0.01
  policy_kwargs: "dict(net_arch=[64, 64])"
  # Gaussian exploration noise (the paper gives no scale; SB3/rl-zoo's usual 0.1).
  noise_type: normal
  noise_std: 0.1
  # "dyadic" (Eq. 18) or "nature" (Eq. 17): Table 1 runs both (br-*-d, br-*-n).
  br_mode: dyadic

CooperativeCollectionStatic-v0:
  <<: *protocol
  env_id: CooperativeCollection-v0
  env_kwargs:
    n_agents: 3
    max_cycles: 200
    static_goals: true

default:
  <<: *protocol

# ---------------------------------------------------------------------------------------------
# The benchmark's settings (studies/benchmark.yml; Collection3-v0 is also studies/ablation.yml's).
# Every algorithm's file holds the same learner settings for them (an update round every 8
# transitions summed over the worlds, i.e. one per joint step of 8 worlds, with 4 gradient steps:
# half a gradient step per transition, 100 times the protocol's rate); only each algorithm's own
# keys differ (exploration noise for deterministic actors, ent_coef for SAC-style ones, br_mode).
# br-TD3 trains the paper's best response here as everywhere (br_anchor: 0, br_leader_gradient: true,
# the Python defaults): the anchored one (docs/algorithms.md, "Anchored best response") did not meet
# the anchor studies' rule once their reference rows were trained again (docs/results_studies.md,
# "Which best response the zoo trains"); `-params br_anchor:100 br_leader_gradient:False` trains it.
# One greedy evaluation of 10 episodes on one world every `eval_every_episodes` episodes.

# The easy preset of sb3_br/presets.py (EASY_WORLD, EASY_N_ENVS, EASY_LEARNER): two agents, a fixed
# goal layout, goal radius 0.15 in a 0.5 arena, 50-step episodes; 20,000 timesteps, 20 evaluations;
# gamma 0.98 and learning rate 3e-3 (the benchmark's other two entries keep 0.95 and 1e-3).
EasyCollection-v0:
  env_id: CooperativeCollection-v0
  n_timesteps: 20000
  policy: MlpPolicy
  n_envs: 8
  env_kwargs:
    n_agents: 2
    static_goals: true
    goals: [[0.25, 0.3], [-0.3, -0.2]]
    goal_radius: 0.15
    arena_size: 0.5
    max_cycles: 50
  eval_every_episodes: 20
  eval_episodes: 10
  learning_starts: 1000
  batch_size: 128
  buffer_size: 50000
  train_freq: 8
  gradient_steps: 4
  gamma: 0.98
  tau: 0.01
  learning_rate: 0.003
  policy_kwargs: "dict(net_arch=[64, 64])"
  # Gaussian exploration noise on the normalized actions: 0.3, the preset's (easy_noise).
  noise_type: normal
  noise_std: 0.3
  # The column (br_td3-d / br_td3-n) sets br_mode; dyadic (Eq. 18) when trained by name.
  br_mode: dyadic

# Three agents, a static goal layout drawn from each run's seed, goal radius 0.1 in a 0.5 arena,
# 100-step episodes; 30,000 timesteps, 15 evaluations. When the setting was chosen (seed 0, the final
# model, 50 greedy episodes): MADDPG success 0.46, ITD3 0.08, random team 0.02. The benchmark's numbers
# (mean of the last 5 evaluations, 5 seeds) are in docs/benchmark/benchmark.md.
Collection3-v0:
  env_id: CooperativeCollection-v0
  n_timesteps: 30000
  policy: MlpPolicy
  n_envs: 8
  env_kwargs:
    n_agents: 3
    static_goals: true
    goal_radius: 0.1
    arena_size: 0.5
    max_cycles: 100
  eval_every_episodes: 20
  eval_episodes: 10
  learning_starts: 1000
  batch_size: 128
  buffer_size: 50000
  train_freq: 8
  gradient_steps: 4
  gamma: 0.95
  tau: 0.01
  learning_rate: 0.001
  policy_kwargs: "dict(net_arch=[64, 64])"
  # Gaussian exploration noise on the normalized actions, as in the protocol entries.
  noise_type: normal
  noise_std: 0.1
  # The column (br_td3-d / br_td3-n) sets br_mode; dyadic (Eq. 18) when trained by name.
  br_mode: dyadic

# mpe2's simple_spread_v3 (3 agents, 3 landmarks, 25-step episodes, local_ratio 0.5) with continuous
# actions; no success flag: the benchmark ranks it on the normalized return. 25,000 timesteps, 25 evaluations.
SimpleSpread-v3:
  env_id: "mpe2:simple_spread_v3"
  n_timesteps: 25000
  policy: MlpPolicy
  n_envs: 8
  env_kwargs:
    max_cycles: 25
  eval_every_episodes: 40
  eval_episodes: 10
  learning_starts: 1000
  batch_size: 128
  buffer_size: 50000
  train_freq: 8
  gradient_steps: 4
  gamma: 0.95
  tau: 0.01
  learning_rate: 0.001
  policy_kwargs: "dict(net_arch=[64, 64])"
  # Gaussian exploration noise on the normalized actions, as in the protocol entries.
  noise_type: normal
  noise_std: 0.1
  # The column (br_td3-d / br_td3-n) sets br_mode; dyadic (Eq. 18) when trained by name.
  br_mode: dyadic

# mpe2's competitive worlds with continuous actions (studies/competitive.yml), the same learner
# settings as SimpleSpread-v3 but on one world; no success flag. simple_adversary_v3 (N=2): one adversary
# (adversary_0) against two good agents (agent_0, agent_1) that share a reward; 25-step episodes.
SimpleAdversary-v3:
  env_id: "mpe2:simple_adversary_v3"
  n_timesteps: 25000
  policy: MlpPolicy
  # One world: SuperSuit copies an external env only when every agent's observation has one size.
  n_envs: 1
  env_kwargs:
    max_cycles: 25
  eval_every_episodes: 40
  eval_episodes: 10
  learning_starts: 1000
  batch_size: 128
  buffer_size: 50000
  train_freq: 8
  gradient_steps: 4
  gamma: 0.95
  tau: 0.01
  learning_rate: 0.001
  policy_kwargs: "dict(net_arch=[64, 64])"
  # Gaussian exploration noise on the normalized actions, as in the protocol entries.
  noise_type: normal
  noise_std: 0.1
  # Opponents need the dyadic best response (one head per other agent, Eq. 18).
  br_mode: dyadic
  # Teams (docs/algorithms.md, "Competitive and mixed teams"): agents of the other team are
  # opponents, whose best response minimizes the agent's task critic (opponents: zero_sum) or
  # maximizes its critic of their own reward (opponents: general_sum); teams: null is one team.
  teams: {adversary_0: adversaries, agent_0: good, agent_1: good}
  opponents: zero_sum

# simple_tag_v3: three adversaries (predators, one shared reward) chase one faster good agent
# (agent_0) among two obstacles; 25-step episodes.
SimpleTag-v3:
  env_id: "mpe2:simple_tag_v3"
  n_timesteps: 25000
  policy: MlpPolicy
  # One world: SuperSuit copies an external env only when every agent's observation has one size.
  n_envs: 1
  env_kwargs:
    max_cycles: 25
  eval_every_episodes: 40
  eval_episodes: 10
  learning_starts: 1000
  batch_size: 128
  buffer_size: 50000
  train_freq: 8
  gradient_steps: 4
  gamma: 0.95
  tau: 0.01
  learning_rate: 0.001
  policy_kwargs: "dict(net_arch=[64, 64])"
  # Gaussian exploration noise on the normalized actions, as in the protocol entries.
  noise_type: normal
  noise_std: 0.1
  # Opponents need the dyadic best response (one head per other agent, Eq. 18).
  br_mode: dyadic
  # Teams (docs/algorithms.md, "Competitive and mixed teams"): agents of the other team are
  # opponents, whose best response minimizes the agent's task critic (opponents: zero_sum) or
  # maximizes its critic of their own reward (opponents: general_sum); teams: null is one team.
  teams: {adversary_0: adversaries, adversary_1: adversaries, adversary_2: adversaries, agent_0: good}
  opponents: zero_sum

# ---------------------------------------------------------------------------------------------
# VMAS scenarios (envs/vmas_env.py, docs/guides/vmas.md; extra [vmas]): 8 worlds stepped in one
# torch call on the CPU, continuous actions within VMAS's own bounds (u_range), 100-step episodes
# (max_cycles is VMAS's max_steps). Learner settings chosen once by MADDPG's `-optimize` search on
# VmasNavigation-v0 (its trial 5; journal docs/results/tuning/vmas_maddpg.log) and reused by every
# algorithm, as the benchmark does; docs/guides/vmas.md ("The zoo") says why that trial and what a
# run costs. 8,000 timesteps (1,000 joint steps of 8 worlds, 80 episodes), 4 evaluations of 10
# episodes on 10 worlds at once (one 100-step batch each). Success flags
# (envs.vmas_env.SUCCESS): navigation, every agent on its goal; transport, the package on its goal;
# balance, the package on its goal and not on the ground; give_way, both agents on their goals.
VmasNavigation-v0: &vmas
  env_id: "vmas:navigation"
  n_timesteps: 8000
  policy: MlpPolicy
  n_envs: 8
  env_kwargs:
    n_agents: 3
    max_cycles: 100
  eval_every_episodes: 20
  eval_episodes: 10
  eval_worlds: 10
  learning_starts: 1000
  batch_size: 1024
  buffer_size: 50000
  train_freq: 8
  gradient_steps: 4
  gamma: 0.95
  tau: 0.005
  learning_rate: 0.0038196055175965075
  policy_kwargs: "dict(net_arch=[64, 64])"
  # Gaussian exploration noise on the normalized actions, as in the protocol entries.
  noise_type: normal
  noise_std: 0.461382832770177
  br_mode: dyadic

# Three agents carry a package (mass 5) on a line to its goal; it must not fall.
VmasBalance-v0:
  <<: *vmas
  env_id: "vmas:balance"
  env_kwargs:
    n_agents: 3
    max_cycles: 100

# Four agents push one heavy package (mass 50) onto its goal.
VmasTransport-v0:
  <<: *vmas
  env_id: "vmas:transport"
  env_kwargs:
    n_agents: 4
    max_cycles: 100

# Two agents swap sides through a one-agent-wide passage: one must give way (the scenario has two agents).
VmasGiveWay-v0:
  <<: *vmas
  env_id: "vmas:give_way"
  env_kwargs:
    max_cycles: 100

# ---------------------------------------------------------------------------------------------
# The coordination games (envs/differential_game_v0.py, envs/coordination_trap_v0.py): the
# max-of-two-quadratics payoff, a wide hill (local peak 0) and a narrow one (global peak 10), that
# pulls independent learners to the wide hill (relative overgeneralization). Every algorithm's file
# holds the same learner settings for them; only each algorithm's own keys differ (exploration
# noise, br_mode, and here br_anchor: 0 and br_leader_gradient: true: the paper's best response,
# named so that the question these games ask stays with the paper's method).
#
# DifferentialGame-v0: one-step games on 64 batched worlds (64 episodes per joint step). 2,048
# uniform warm-up actions (32 joint steps) cover the action box, about 80 of them in the global
# basin; then an update round per joint step with 16 gradient steps (a quarter of a gradient step
# per transition), 12,800 timesteps in all (2,688 gradient steps), and a greedy evaluation of 10
# games on 10 worlds at once every 640 episodes (20 in a run). One run (`sb3-br train`, seed 0) took
# 23 s (MADDPG) to 56 s (br-SAC) of CPU, on 2 cores shared with other jobs; every algorithm ended
# at the local peak (-5, -5) but ISAC, at (-2.7, -2.7). gamma is 0: every episode ends by
# termination after its one step, so no target bootstraps and gamma never enters; 0 says so. A
# random team's mean return is -17.6, the local peak's 0, the global peak's 10.
DifferentialGame-v0:
  n_timesteps: 12800
  policy: MlpPolicy
  n_envs: 64
  env_kwargs:
    n_agents: 2
  eval_every_episodes: 640
  eval_episodes: 10
  eval_worlds: 10
  learning_starts: 2048
  batch_size: 128
  buffer_size: 50000
  train_freq: 64
  gradient_steps: 16
  gamma: 0.0
  tau: 0.01
  learning_rate: 0.001
  policy_kwargs: "dict(net_arch=[64, 64])"
  # Gaussian exploration noise on the normalized actions, as in the benchmark's entries (1 in the
  # game's units of [-10, 10]).
  noise_type: normal
  noise_std: 0.1
  # The column (br_td3-d / br_td3-n) sets br_mode; dyadic (Eq. 18) when trained by name.
  br_mode: dyadic
  # The paper's best response (Eq. 18 with the leader gradient, the Python defaults): on these games
  # the question is whether modelling the teammate finds the narrow peak.
  br_anchor: 0
  br_leader_gradient: true

# CoordinationTrap-v0: the same payoff on the positions of two particles (Eq. 29), 25-step episodes
# truncated by the time limit (gamma 0.95 bootstraps through it), the benchmark's learner settings
# on 8 worlds: an update round every joint step with 4 gradient steps, 25,000 timesteps (1,000
# episodes), a greedy evaluation of 10 episodes every 40 episodes. A team that runs straight to the
# global peak earns about +38 per episode, one that runs to the local peak -91, a random team -1,039.
# One run (seed 0) took 114 s (ITD3) and 157 s (br-TD3) of CPU; both ended by the local peak, no
# evaluation in the global basin (best evaluation return -104 and -141, final -205 and -250).
CoordinationTrap-v0:
  n_timesteps: 25000
  policy: MlpPolicy
  n_envs: 8
  env_kwargs:
    n_agents: 2
    max_cycles: 25
  eval_every_episodes: 40
  eval_episodes: 10
  learning_starts: 1000
  batch_size: 128
  buffer_size: 50000
  train_freq: 8
  gradient_steps: 4
  gamma: 0.95
  tau: 0.01
  learning_rate: 0.001
  policy_kwargs: "dict(net_arch=[64, 64])"
  # Gaussian exploration noise on the normalized actions, as in the benchmark's entries (0.1 N).
  noise_type: normal
  noise_std: 0.1
  # The column (br_td3-d / br_td3-n) sets br_mode; dyadic (Eq. 18) when trained by name.
  br_mode: dyadic
  # The paper's best response (Eq. 18 with the leader gradient, the Python defaults): on these games
  # the question is whether modelling the teammate finds the narrow peak.
  br_anchor: 0
  br_leader_gradient: true
