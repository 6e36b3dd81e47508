# MAPPO (SB3 PPO per agent with a centralized value function over every agent's observation,
# docs/modules/mappo.md), rl-zoo format.
#
# Top keys are env ids; `default` serves any env id without its own entry (see zoo_configs/itd3.yml for
# config variants). Every entry has the interaction budget (`n_timesteps`), the worlds and the evaluation
# of the off-policy files' entry of the same name (zoo_configs/itd3.yml); the learner keys are SB3 PPO's,
# the same in ippo.yml, mappo.yml and ppo_supersuit.yml. The benchmark's six entries (EasyCollection-v0,
# Collection3-v0, SimpleSpread-v3 and the three VMAS ones) take the best trial of MAPPO's -optimize search
# of that setting (12 trials, seed 0; docs/modules/mappo.md, "Settings chosen by a search"), written by
# tools/ppo_search_entries.py from the journals in docs/results/tuning/. The other entries keep a
# starting point chosen by hand on the easy preset (sb3_br/presets.py, EASY_ONPOLICY): rollouts of 125
# steps per world on 8 worlds, minibatches of 250, 10 epochs, learning rate 1e-3, entropy coefficient
# 0.01 and (64, 64) layers.

# The paper's protocol (Tables A1-A3): 3 agents, 1,000,000 joint steps of 200-step episodes, one greedy
# 100-step evaluation episode after every 10th exploration episode. PPO on 8 worlds (an update every
# 2,000 transitions) rather than the off-policy teams' one world.
CooperativeCollection-v0: &protocol
  n_timesteps: 1000000
  policy: MlpPolicy
  n_envs: 8
  env_kwargs:
    n_agents: 3
    max_cycles: 200
    static_goals: false
  eval_env_kwargs:
    max_cycles: 100
  eval_every_episodes: 10
  eval_episodes: 1
  n_steps: 250
  batch_size: 500
  n_epochs: 10
  gamma: 0.95
  gae_lambda: 0.95
  learning_rate: 0.001
  clip_range: 0.2
  ent_coef: 0.01
  policy_kwargs: "dict(net_arch=[64, 64])"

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
# The benchmark's settings (studies/benchmark.yml): the envs, budgets and evaluations of itd3.yml's
# entries of the same names, on 8 worlds; the learner keys: MAPPO's search of each setting (header).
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
  # MAPPO's -optimize search, trial 10 (team reward -35.7), docs/results/tuning/mappo_easycollection.log
  n_steps: 16
  batch_size: 16
  n_epochs: 20
  gamma: 0.995
  gae_lambda: 0.8
  learning_rate: 0.0005347404705732034
  clip_range: 0.3
  ent_coef: 0.054348285782424066
  vf_coef: 0.8899259868187329
  max_grad_norm: 0.5
  policy_kwargs: "dict(net_arch=dict(pi=[64, 64], vf=[64, 64]), activation_fn=nn.ReLU)"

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
  # MAPPO's -optimize search, trial 1 (team reward -107), docs/results/tuning/mappo_collection3.log
  n_steps: 128
  batch_size: 32
  n_epochs: 20
  gamma: 0.995
  gae_lambda: 0.92
  learning_rate: 0.00025465581928924377
  clip_range: 0.2
  ent_coef: 0.06875869371688074
  vf_coef: 0.020107546187493552
  max_grad_norm: 0.5
  policy_kwargs: "dict(net_arch=dict(pi=[64, 64], vf=[64, 64]), activation_fn=nn.ReLU)"

SimpleSpread-v3:
  env_id: "mpe2:simple_spread_v3"
  n_timesteps: 25000
  policy: MlpPolicy
  n_envs: 8
  env_kwargs:
    max_cycles: 25
  eval_every_episodes: 40
  eval_episodes: 10
  # MAPPO's -optimize search, trial 9 (team reward -16.3), docs/results/tuning/mappo_simplespread.log
  n_steps: 256
  batch_size: 256
  n_epochs: 5
  gamma: 0.9
  gae_lambda: 0.9
  learning_rate: 0.0011127797551166716
  clip_range: 0.1
  ent_coef: 3.7441782229193666e-07
  vf_coef: 0.4256151865475445
  max_grad_norm: 0.7
  policy_kwargs: "dict(net_arch=dict(pi=[64, 64], vf=[64, 64]), activation_fn=nn.ReLU)"

# VMAS scenarios (docs/guides/vmas.md): 8,000 timesteps as itd3.yml's (1,000 joint steps of 8 worlds).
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
  # MAPPO's -optimize search, trial 4 (team reward 1.77), docs/results/tuning/mappo_vmasnavigation.log
  n_steps: 16
  batch_size: 16
  n_epochs: 5
  gamma: 0.99
  gae_lambda: 0.95
  learning_rate: 0.00040713424490648476
  clip_range: 0.1
  ent_coef: 0.01891032754393221
  vf_coef: 0.2074700754411094
  max_grad_norm: 0.3
  policy_kwargs: "dict(net_arch=dict(pi=[64, 64], vf=[64, 64]), activation_fn=nn.Tanh)"

VmasBalance-v0:
  <<: *vmas
  env_id: "vmas:balance"
  env_kwargs:
    n_agents: 3
    max_cycles: 100
  # MAPPO's -optimize search, trial 4 (team reward 0.0474), docs/results/tuning/mappo_vmasbalance.log
  n_steps: 16
  batch_size: 16
  n_epochs: 5
  gamma: 0.99
  gae_lambda: 0.95
  learning_rate: 0.00040713424490648476
  clip_range: 0.1
  ent_coef: 0.01891032754393221
  vf_coef: 0.2074700754411094
  max_grad_norm: 0.3
  policy_kwargs: "dict(net_arch=dict(pi=[64, 64], vf=[64, 64]), activation_fn=nn.Tanh)"

VmasTransport-v0:
  <<: *vmas
  env_id: "vmas:transport"
  env_kwargs:
    n_agents: 4
    max_cycles: 100

VmasGiveWay-v0:
  <<: *vmas
  env_id: "vmas:give_way"
  env_kwargs:
    max_cycles: 100
  # MAPPO's -optimize search, trial 0 (team reward 3.58), docs/results/tuning/mappo_vmasgiveway.log
  n_steps: 32
  batch_size: 32
  n_epochs: 5
  gamma: 0.995
  gae_lambda: 0.9
  learning_rate: 0.008626905220714904
  clip_range: 0.2
  ent_coef: 0.003927443531634931
  vf_coef: 0.2103825610738409
  max_grad_norm: 0.5
  policy_kwargs: "dict(net_arch=dict(pi=[64], vf=[64]), activation_fn=nn.Tanh)"

# ---------------------------------------------------------------------------------------------
# The coordination games (studies/trap.yml): the budgets, worlds and evaluations of itd3.yml's entries.
# DifferentialGame-v0: one-step games on 64 worlds, 12,800 timesteps (200 per world): rollouts of 25
# games per world (1,600 per update, 8 updates). gamma is 0: every episode ends after its one step.
DifferentialGame-v0:
  n_timesteps: 12800
  policy: MlpPolicy
  n_envs: 64
  env_kwargs:
    n_agents: 2
  eval_every_episodes: 640
  eval_episodes: 10
  eval_worlds: 10
  n_steps: 25
  batch_size: 400
  n_epochs: 10
  gamma: 0.0
  gae_lambda: 0.95
  learning_rate: 0.001
  clip_range: 0.2
  ent_coef: 0.01
  policy_kwargs: "dict(net_arch=[64, 64])"

# CoordinationTrap-v0: 25-step episodes on 8 worlds, 25,000 timesteps (25 rollouts of 125 steps per world).
CoordinationTrap-v0:
  n_timesteps: 25000
  policy: MlpPolicy
  n_envs: 8
  env_kwargs:
    n_agents: 2
    max_cycles: 25
  eval_every_episodes: 40
  eval_episodes: 10
  n_steps: 125
  batch_size: 250
  n_epochs: 10
  gamma: 0.95
  gae_lambda: 0.95
  learning_rate: 0.001
  clip_range: 0.2
  ent_coef: 0.01
  policy_kwargs: "dict(net_arch=[64, 64])"
