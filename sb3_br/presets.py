"""The easy configuration shared by the demo and the learning tests.

The paper's protocol (Tables A1-A3: three agents, ζ = 0.02 m, 5 gradient steps per 1,000 transitions)
shows little learning at small budgets. This one learns in a minute or two on 2 cores: two
agents, a static goal layout given explicitly (so training and evaluation worlds share it), a
goal radius of 0.15 m, a 1 m arena (``arena_size`` 0.5: [-0.5, 0.5]^2), 50-step episodes, and half a
gradient step per transition.

The learner settings differ from the protocol's gamma 0.95 (Table A3) and SB3's noise 0.1:
gamma 0.98, a horizon of about the episode's 50 steps (0.95's 20 steps at 0.02 m per step cover
0.4 m, while a goal may lie 1 m away), a learning rate of 3e-3 and Gaussian noise of 0.3. Chosen
by hand on the demo (``python -m sb3_br.demo``, seed 0, 20 greedy episodes): success 20% with
gamma 0.95, lr 1e-3 and noise 0.1, 45-50% with any one of the three changed, 95% with all three.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from stable_baselines3.common.noise import NormalActionNoise

EASY_ENV_ID = "CooperativeCollection-v0"
EASY_WORLD: dict[str, Any] = {
    "n_agents": 2,
    "static_goals": True,
    "goals": [[0.25, 0.3], [-0.3, -0.2]],
    "goal_radius": 0.15,
    "arena_size": 0.5,
    "max_cycles": 50,
}
EASY_N_ENVS = 8
EASY_LEARNER: dict[str, Any] = {
    "learning_starts": 1_000,
    "batch_size": 128,
    "buffer_size": 50_000,
    "train_freq": 8,  # transitions, summed over the 8 worlds: one round per joint step
    "gradient_steps": 4,
    "learning_rate": 3e-3,
    "gamma": 0.98,
    "tau": 0.01,
}


def easy_noise(std: float = 0.3) -> NormalActionNoise:
    """Gaussian exploration noise on the normalized 2-d force, for the deterministic actors."""
    return NormalActionNoise(np.zeros(2), std * np.ones(2))
