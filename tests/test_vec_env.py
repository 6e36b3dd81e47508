"""The multi-agent vec env wrapper on the project's envs and on mpe2's simple_spread."""

from __future__ import annotations

import numpy as np
import pytest
from extras import need
from gymnasium import spaces
from pettingzoo.utils.env import ParallelEnv

import envs
from sb3_br.common.vec_env import MultiAgentVecEnv

simple_spread_v3 = need("mpe2.simple_spread_v3", "mpe")


def spread(max_cycles: int = 5) -> ParallelEnv:
    return simple_spread_v3.parallel_env(N=3, continuous_actions=True, max_cycles=max_cycles)


def zeros(team: MultiAgentVecEnv) -> dict[str, np.ndarray]:
    return {a: np.zeros((team.num_envs, *team.action_space(a).shape), np.float32) for a in team.agents}


@pytest.mark.parametrize(
    "make",
    [
        lambda: MultiAgentVecEnv(envs.cooperative_collection_v0.parallel_env(n_agents=3, max_cycles=5)),
        lambda: MultiAgentVecEnv(envs.make_vec("CooperativeCollection-v0", 4, n_agents=3, max_cycles=5)),
        lambda: MultiAgentVecEnv(spread()),
        lambda: MultiAgentVecEnv(spread, n_envs=3),  # copies through SuperSuit
    ],
    ids=["single", "make_vec", "mpe2", "mpe2-supersuit"],
)
def test_time_limit_is_truncation_with_terminal_observation(make):
    team = make()
    obs = team.reset(seed=0)
    assert all(o.shape == (team.num_envs, *team.observation_space(a).shape) for a, o in obs.items())
    for t in range(5):
        step = team.step(zeros(team))
        assert step.joint_reward.shape == (team.num_envs, 3)
        assert step.joint_action.shape == (team.num_envs, sum(team.action_dims))
        assert not step.terminated.any()
        assert step.truncated.all() == (t == 4)  # the 5th step hits max_cycles=5
        if t < 4:
            for a in team.agents:
                np.testing.assert_array_equal(step.next_observations[a], step.observations[a])
    # On the last step the worlds restarted: the returned obs is a new episode's, the terminal one is kept.
    for a in team.agents:
        assert not np.allclose(step.next_observations[a], step.observations[a])
    step = team.step(zeros(team))
    assert not step.truncated.any()


def test_mpe2_actions_are_mapped_from_minus_one_one_to_zero_one():
    team = MultiAgentVecEnv(spread())
    env_space = team.env_action_spaces["agent_0"]
    assert env_space.low.min() == 0.0 and env_space.high.max() == 1.0
    assert team.action_space("agent_0") == spaces.Box(-1.0, 1.0, env_space.shape, np.float32)
    np.testing.assert_allclose(team.unscale_action("agent_0", np.array([-1, -0.5, 0, 0.5, 1.0])),
                               [0.0, 0.25, 0.5, 0.75, 1.0])
    a = np.array([0.1, 0.9, 0.3, 0.0, 1.0], np.float32)
    np.testing.assert_allclose(team.unscale_action("agent_0", team.scale_action("agent_0", a)), a, atol=1e-6)
    # What reaches mpe2 is the unscaled action: normalized -1 on every agent is mpe2's 0 (no force).
    seen = {}
    original = team.source.env.step

    def spy(actions):
        seen.update(actions)
        return original(actions)

    team.source.env.step = spy
    team.reset(seed=0)
    team.step({a: -np.ones((1, 5), np.float32) for a in team.agents})
    assert all(np.allclose(v, 0.0) for v in seen.values())


def test_joint_action_and_reward_in_agent_order():
    vec = envs.make_vec("CooperativeCollection-v0", 2, n_agents=3)
    team = MultiAgentVecEnv(vec)
    team.reset(seed=1)
    actions = {a: np.full((2, 2), 0.1 * (i + 1), np.float32) for i, a in enumerate(team.agents)}
    step = team.step(actions)
    np.testing.assert_allclose(step.joint_action[0], [0.1, 0.1, 0.2, 0.2, 0.3, 0.3], atol=1e-7)


def test_bad_actions_name_the_agent_and_what_was_expected():
    team = MultiAgentVecEnv(envs.make_vec("CooperativeCollection-v0", 2, n_agents=2))
    team.reset(seed=0)
    good = zeros(team)
    with pytest.raises(ValueError, match=r"'agent_1' has shape \(2, 3\), expected \(2, 2\)"):
        team.step({**good, "agent_1": np.zeros((2, 3))})
    with pytest.raises(ValueError, match="'agent_0' contains NaN or inf"):
        team.step({**good, "agent_0": np.array([[np.nan, 0.0], [0.0, 0.0]])})
    with pytest.raises(ValueError, match=r"unknown \['robot'\]"):
        team.step({**good, "robot": np.zeros((2, 2))})
    with pytest.raises(ValueError, match=r"missing \['agent_1'\]"):
        team.step({"agent_0": good["agent_0"]})
    with pytest.raises(ValueError, match="leaves the normalized box"):
        team.step({**good, "agent_0": np.full((2, 2), 1.5)})


def test_discrete_actions_are_refused_clearly():
    env = simple_spread_v3.parallel_env(N=2, continuous_actions=False)
    with pytest.raises(ValueError, match="Only Box actions are supported"):
        MultiAgentVecEnv(env)


def test_supersuit_copies_need_identical_spaces_and_not_a_batch():
    from mpe2 import simple_adversary_v3

    with pytest.raises(ValueError, match="identical observation spaces"):
        MultiAgentVecEnv(lambda: simple_adversary_v3.parallel_env(continuous_actions=True), n_envs=2)
    with pytest.raises(ValueError, match="already a batch"):
        MultiAgentVecEnv(envs.make_vec("CooperativeCollection-v0", 2), n_envs=2)


def test_supersuit_copies_are_seeded_one_apart():
    team = MultiAgentVecEnv(spread, n_envs=2)
    obs = team.reset(seed=10)
    single = MultiAgentVecEnv(spread())
    np.testing.assert_allclose(single.reset(seed=11)["agent_0"][0], obs["agent_0"][1])
