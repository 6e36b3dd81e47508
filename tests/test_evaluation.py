"""Evaluation plays normalized actions straight into the env, with the numbers of the old round trip
through the env's bounds (predict, then back to [-1, 1])."""

from __future__ import annotations

import numpy as np
import pytest
from team_helpers import TINY, make_env

from sb3_br import BRSAC, BRTD3, RandomTeam, evaluate_team
from sb3_br.common.evaluation import TeamEvaluation
from sb3_br.common.vec_env import as_team_env

pytestmark = pytest.mark.usefixtures("one_torch_thread")


def evaluate_through_env_bounds(model, env, n_episodes: int, seed: int) -> TeamEvaluation:
    """The reference: actions in the env's bounds from ``predict``, mapped back to [-1, 1] each step."""

    class ThroughBounds:
        def predict_normalized(self, obs, deterministic=False):
            actions, _ = model.predict(obs, deterministic=deterministic)
            return {name: np.clip(team_env.scale_action(name, a), -1.0, 1.0) for name, a in actions.items()}

    team_env = as_team_env(env)
    return evaluate_team(ThroughBounds(), team_env, n_episodes, seed=seed)


def assert_same(a: TeamEvaluation, b: TeamEvaluation) -> None:
    np.testing.assert_array_equal(a.episode_rewards, b.episode_rewards)
    np.testing.assert_array_equal(a.episode_lengths, b.episode_lengths)
    np.testing.assert_array_equal(a.successes, b.successes)


@pytest.mark.parametrize("team_cls", [BRTD3, BRSAC])
@pytest.mark.parametrize("env_kind", ["batched", "mpe2"])  # actions in [-1, 1] and in [0, 1]
def test_normalized_path_gives_the_round_trips_numbers(team_cls, env_kind):
    model = team_cls("MlpPolicy", make_env(env_kind), seed=0, **TINY)
    model.learn(60)
    direct = evaluate_team(model, make_env(env_kind), n_eval_episodes=2, seed=3)
    assert_same(direct, evaluate_through_env_bounds(model, make_env(env_kind), 2, seed=3))
    # predict is the normalized action mapped to the env's bounds, nothing else.
    obs, _ = make_env(env_kind).reset(seed=1)
    team_env = as_team_env(make_env(env_kind))
    bounded, _ = model.predict(obs, deterministic=True)
    for name, action in model.predict_normalized(obs, deterministic=True).items():
        assert action.min() >= -1.0 and action.max() <= 1.0
        np.testing.assert_allclose(team_env.unscale_action(name, action), bounded[name], atol=1e-6)


def test_random_team_keeps_its_numbers():
    env = make_env("mpe2")
    direct = evaluate_team(RandomTeam(env, seed=4), make_env("mpe2"), n_eval_episodes=2, seed=3)
    assert_same(direct, evaluate_through_env_bounds(RandomTeam(env, seed=4), make_env("mpe2"), 2, seed=3))


def test_evaluation_never_maps_to_the_env_bounds_and_back(monkeypatch):
    model = BRTD3("MlpPolicy", make_env("batched"), seed=0, **TINY)
    env = as_team_env(make_env("batched"))

    def refuse(*args, **kwargs):
        raise AssertionError("evaluation went through the env's bounds")

    monkeypatch.setattr(model, "predict", refuse)
    monkeypatch.setattr(env, "scale_action", refuse)
    result = evaluate_team(model, env, n_eval_episodes=2, seed=0)
    assert len(result.episode_lengths) == 2
