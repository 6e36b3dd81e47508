"""Heterogeneous teams: agents with different observation and action sizes, for every algorithm.

The best-response heads, the critics and the buffers size themselves per agent: checked by their
widths and by feeding them inputs of each agent's sizes (a wrong width is a shape error)."""

from __future__ import annotations

import importlib

import numpy as np
import pytest
import torch as th
from team_helpers import TINY
from toy_team_env import ToyTeamEnv

from sb3_br import BRSAC, BRTD3, ISAC, ITD3, MADDPG, MASAC

pytestmark = pytest.mark.usefixtures("one_torch_thread")

OBS_DIMS, ACTION_DIMS = (5, 7), (2, 3)
JOINT_OBS, JOINT_ACTION = sum(OBS_DIMS), sum(ACTION_DIMS)
ALGOS = [
    pytest.param(BRTD3, {"br_mode": "dyadic"}, id="br_td3-dyadic"),
    pytest.param(BRTD3, {"br_mode": "nature"}, id="br_td3-nature"),
    pytest.param(BRSAC, {"br_mode": "dyadic"}, id="br_sac-dyadic"),
    pytest.param(BRSAC, {"br_mode": "nature"}, id="br_sac-nature"),
    pytest.param(MADDPG, {}, id="maddpg"),
    pytest.param(MASAC, {}, id="masac"),
    pytest.param(ITD3, {}, id="itd3"),
    pytest.param(ISAC, {}, id="isac"),
]


def hetero_env(**kwargs) -> ToyTeamEnv:
    return ToyTeamEnv(obs_dims=OBS_DIMS, action_dims=ACTION_DIMS, max_cycles=8, **kwargs)


def q_values(critic: th.nn.Module, obs_dim: int, action_dim: int) -> list[th.Tensor]:
    """The critic's outputs on a batch of 4 zero inputs of the given widths."""
    return list(critic(th.zeros(4, obs_dim), th.zeros(4, action_dim)))


def check_widths(model, name: str, i: int) -> None:
    """Buffer, critic and best-response widths of agent i, by family."""
    learner, own_obs, own_act = model.agents[name], OBS_DIMS[i], ACTION_DIMS[i]
    buf, policy = learner.replay_buffer, learner.policy
    assert buf.observations.shape[-1] == buf.next_observations.shape[-1] == own_obs
    with th.no_grad():
        assert policy._predict(th.zeros(4, own_obs), deterministic=True).shape == (4, own_act)
    if isinstance(model, (BRTD3, BRSAC)):
        assert buf.actions.shape[-1] == JOINT_ACTION and buf.rewards.shape[-1] == 2
        assert all(q.shape == (4, 1) for q in q_values(policy.critic, own_obs, JOINT_ACTION))  # task critic, joint a
        assert all(q.shape == (4, 1) for q in q_values(policy.native_critic, own_obs, own_act))  # native, own a_i
        assert policy.br(th.zeros(4, own_obs), th.zeros(4, own_act)).shape == (4, JOINT_ACTION - own_act)  # a_-i
        with pytest.raises(RuntimeError):
            q_values(policy.critic, own_obs, own_act)
    elif isinstance(model, (MADDPG, MASAC)):
        assert buf.actions.shape[-1] == own_act and buf.rewards.shape[-1] == 1
        assert all(q.shape == (4, 1) for q in q_values(policy.critic, JOINT_OBS, JOINT_ACTION))  # every s_j, joint a
        with pytest.raises(RuntimeError):
            q_values(policy.critic, own_obs, JOINT_ACTION)
    else:
        assert buf.actions.shape[-1] == own_act and buf.rewards.shape[-1] == 1
        assert all(q.shape == (4, 1) for q in q_values(policy.critic, own_obs, own_act))


@pytest.mark.parametrize(("team_cls", "kwargs"), ALGOS)
def test_every_algorithm_sizes_itself_per_agent(team_cls, kwargs, tmp_path):
    model = team_cls("MlpPolicy", hetero_env(), seed=0, **TINY, **kwargs)
    model.learn(80)
    for i, name in enumerate(model.agent_names):
        assert model.agents[name]._n_updates > 0, f"{name} never trained"
        check_widths(model, name, i)
    model.save(tmp_path / "team")
    loaded = team_cls.load(tmp_path / "team", env=hetero_env())
    obs, _ = hetero_env().reset(seed=3)
    actions, _ = model.predict(obs, deterministic=True)
    again, _ = loaded.predict(obs, deterministic=True)
    for i, name in enumerate(model.agent_names):
        assert actions[name].shape == (ACTION_DIMS[i],)
        np.testing.assert_array_equal(actions[name], again[name])
    batch = {name: np.stack([o, o]) for name, o in obs.items()}
    assert [a.shape for a in model.predict(batch)[0].values()] == [(2, 2), (2, 3)]
    loaded.learn(20)


@pytest.mark.parametrize("env_name", ["simple_adversary_v3", "simple_tag_v3"])
@pytest.mark.parametrize("team_cls", [BRTD3, BRSAC, MADDPG, MASAC, ITD3, ISAC])
def test_mpe2_teams_with_different_observation_sizes(team_cls, env_name):
    env = importlib.import_module(f"mpe2.{env_name}").parallel_env(continuous_actions=True, max_cycles=10)
    model = team_cls("MlpPolicy", env, seed=0, **TINY)
    model.learn(60)
    sizes = {name: learner.replay_buffer.observations.shape[-1] for name, learner in model.agents.items()}
    assert sizes == {name: env.observation_space(name).shape[0] for name in env.possible_agents}
    assert len(set(sizes.values())) == 2  # adversaries and good agents see different things
    assert all(learner._n_updates > 0 for learner in model.agents.values())
    obs, _ = env.reset(seed=1)
    for act in model.predict(obs, deterministic=True)[0].values():
        assert act.shape == (5,) and act.min() >= 0.0 and act.max() <= 1.0  # mpe2's [0, 1] bounds
