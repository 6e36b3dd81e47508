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
