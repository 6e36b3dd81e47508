"""The agent layout: checked once, derived sizes for unequal action sizes, one object per agent
shared by its learner, buffer and policy, and kept through pickling and save/load."""

from __future__ import annotations

import dataclasses
import pickle

import cloudpickle
import numpy as np
import pytest
from team_helpers import TINY, make_env

from sb3_br import BRSAC, BRTD3, ISAC, MADDPG, MASAC
from sb3_br.common.layout import AgentLayout

pytestmark = pytest.mark.usefixtures("one_torch_thread")


def test_derived_sizes_with_unequal_action_sizes():
    layout = AgentLayout((3, 1, 2), agent_index=1, obs_dims=(5, 4, 6))
    assert layout.n_agents == 3 and layout.joint_dim == 6 and layout.joint_obs_dim == 15
    assert layout.own_dim == 1 and layout.own_offset == 3 and layout.own_slice == slice(3, 4)
    assert layout.other_action_dims == (3, 2)
    joint = np.arange(6)
    assert joint[layout.own_slice].tolist() == [3]
    last = AgentLayout((3, 1, 2), agent_index=2)
    assert last.own_slice == slice(4, 6) and last.other_action_dims == (3, 1)


def test_for_team_tiles_the_joint_action():
    layouts = AgentLayout.for_team([3, 1, 2], [5, 4, 6])
    assert [lay.agent_index for lay in layouts] == [0, 1, 2]
    covered = [i for lay in layouts for i in range(lay.joint_dim)[lay.own_slice]]
    assert covered == list(range(6))  # every entry once, in agent order
    assert all(lay.obs_dims == (5, 4, 6) for lay in layouts)


def test_fields_are_normalised_to_plain_ints():
    layout = AgentLayout(np.array([2, 2]), np.int64(1), obs_dims=[np.int32(4), 4])
    assert layout == AgentLayout((2, 2), 1, (4, 4))
    assert type(layout.action_dims) is tuple and all(type(d) is int for d in layout.action_dims)
    assert type(layout.agent_index) is int and type(layout.obs_dims[0]) is int


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"action_dims": (), "agent_index": 0}, "action_dims must be a sequence of positive integers"),
        ({"action_dims": (2, 0), "agent_index": 0}, "action_dims must be a sequence of positive integers"),
        ({"action_dims": (2, True), "agent_index": 0}, "action_dims must be a sequence of positive integers"),
        ({"action_dims": 2, "agent_index": 0}, "action_dims must be a sequence of positive integers"),
        ({"action_dims": (2, 2.5), "agent_index": 0}, "action_dims must be a sequence of positive integers"),
        ({"action_dims": (2, 2), "agent_index": 2}, "agent_index 2 out of range for 2 agents"),
        ({"action_dims": (2, 2), "agent_index": -1}, "agent_index -1 out of range for 2 agents"),
        ({"action_dims": (2, 2), "agent_index": True}, "agent_index True out of range"),
        ({"action_dims": (2, 2), "agent_index": 0, "obs_dims": (4,)}, "obs_dims gives 1 agents but action_dims 2"),
        ({"action_dims": (2, 2), "agent_index": 0, "obs_dims": (4, -4)}, "obs_dims must be a sequence of positive"),
    ],
)
def test_bad_layouts_raise_one_line_errors(kwargs, message):
    with pytest.raises(ValueError, match=message) as info:
        AgentLayout(**kwargs)
    assert "\n" not in str(info.value)


def test_layout_is_frozen_and_pickles():
    layout = AgentLayout((2, 3), 1, (4, 5))
    with pytest.raises(dataclasses.FrozenInstanceError):
        layout.agent_index = 0  # type: ignore[misc]
    assert pickle.loads(pickle.dumps(layout)) == layout
    assert cloudpickle.loads(cloudpickle.dumps(layout)) == layout
    with pytest.raises(ValueError, match="no obs_dims"):
        _ = AgentLayout((2, 3), 1).joint_obs_dim


@pytest.mark.parametrize("team_cls", [BRTD3, BRSAC, MADDPG, MASAC])
def test_one_layout_per_agent_shared_by_learner_buffer_and_policy(team_cls, tmp_path):
    model = team_cls("MlpPolicy", make_env("single", n_agents=3), seed=0, **TINY)
    obs_dims = tuple(model.observation_spaces[name].shape[0] for name in model.agent_names)
    for i, name in enumerate(model.agent_names):
        learner = model.agents[name]
        layout = model.layouts[name]
        assert layout == AgentLayout((2, 2, 2), i, obs_dims)
        assert learner.layout is layout and learner.policy.layout is layout
        if team_cls in (BRTD3, BRSAC):
            assert learner.replay_buffer.layout is layout
    model.learn(40)
    model.save(tmp_path / "team")
    model.save_replay_buffer(tmp_path / "buffers.pkl")
    loaded = team_cls.load(tmp_path / "team", env=make_env("single", n_agents=3))
    loaded.load_replay_buffer(tmp_path / "buffers.pkl")
    for name in model.agent_names:
        learner = loaded.agents[name]
        assert learner.layout == model.layouts[name] and learner.policy.layout == model.layouts[name]
        if team_cls in (BRTD3, BRSAC):
            assert learner.replay_buffer.layout == model.layouts[name]


def test_learners_of_plain_sb3_teams_take_no_layout():
    model = ISAC("MlpPolicy", make_env("single"), seed=0, **TINY)
    assert model.layouts["agent_1"].own_slice == slice(2, 4)
    assert not hasattr(model.agents["agent_1"], "layout")
