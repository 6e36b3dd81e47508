"""Learning tests: each algorithm beats a random team measured in the same test, same seeds.

The configuration is :mod:`sb3_br.presets` (two agents, static goals, ζ = 0.15 m); the
budgets were chosen so each run takes about a minute on 2 cores. Seeds are fixed, so on CPU the
numbers are the same at every run.
"""

from __future__ import annotations

import pytest

import envs
from sb3_br import BRSAC, BRTD3, ITD3, MADDPG
from sb3_br.common.evaluation import RandomTeam, evaluate_team
from sb3_br.presets import EASY_ENV_ID, EASY_LEARNER, EASY_N_ENVS, EASY_WORLD, easy_noise

EVAL_EPISODES, EVAL_SEED = 50, 123


pytestmark = pytest.mark.usefixtures("one_torch_thread")


@pytest.mark.slow
@pytest.mark.parametrize(
    ("team_cls", "timesteps", "noise"),
    [(BRTD3, 20_000, True), (BRSAC, 12_000, False), (MADDPG, 20_000, True), (ITD3, 20_000, True)],
    ids=["br_td3", "br_sac", "maddpg", "itd3"],
)
def test_team_beats_random_team(team_cls, timesteps, noise):
    venv = envs.make_vec(EASY_ENV_ID, EASY_N_ENVS, **EASY_WORLD)
    extra = {"action_noise": easy_noise()} if noise else {}
    model = team_cls("MlpPolicy", venv, seed=0, **EASY_LEARNER, **extra)
    model.learn(timesteps)
    eval_env = envs.make_vec(EASY_ENV_ID, 10, **EASY_WORLD)
    trained = evaluate_team(model, eval_env, EVAL_EPISODES, seed=EVAL_SEED)
    random_team = evaluate_team(RandomTeam(venv, seed=0), eval_env, EVAL_EPISODES, seed=EVAL_SEED)
    print(f"{team_cls.__name__}: trained {trained.summary()} | random {random_team.summary()}")
    assert len(trained.successes) == len(random_team.successes) == EVAL_EPISODES
    assert trained.success_rate >= random_team.success_rate + 0.2
    assert trained.mean_reward > random_team.mean_reward
