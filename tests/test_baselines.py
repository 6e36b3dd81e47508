"""The baselines (docs/algorithms.md) behind the team API: MADDPG, MASAC (centralized critics), ITD3, ISAC."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import torch as th
from stable_baselines3 import SAC, TD3
from stable_baselines3.common.noise import NormalActionNoise
from team_helpers import TINY, assert_same_parameters, first_obs, make_env, parameters_of, save_load_round_trip

import envs
import sb3_br
from sb3_br import ISAC, ITD3, MADDPG, MASAC
from sb3_br.algos import get_algo
from sb3_br.common.ensemble import EnsembleContinuousCritic, member_sizes
from sb3_br.common.vec_env import TeamStep

BASELINES = [MADDPG, MASAC, ITD3, ISAC]
CENTRALIZED = [MADDPG, MASAC]
INDEPENDENT = [ITD3, ISAC]
COLLECT_ONLY = {**TINY, "learning_starts": 10_000}  # learn() only fills the buffers


def collect(team_cls: type, n_agents: int = 2, steps: int = 40, seed: int = 0, **kwargs):
    """A team on a small cooperative-collection world whose buffers hold ``steps`` transitions, untrained."""
    env = envs.cooperative_collection_v0.parallel_env(n_agents=n_agents, max_cycles=10)
    team = team_cls("MlpPolicy", env, seed=seed, **{**COLLECT_ONLY, **kwargs})
    team.learn(steps)
    return team


def record_steps(team, change=None) -> list[TeamStep]:
    """Record every TeamStep the team's env returns (optionally changed first by ``change``)."""
    steps: list[TeamStep] = []
    step = team.env.step

    def recording_step(actions):
        out = step(actions)
        if change is not None:
            change(out)
        steps.append(out)
        return out

    team.env.step = recording_step
    return steps


def shift_output(actor: th.nn.Module) -> None:
    """Move an actor's action output (TD3: the last linear layer before tanh; SAC: the mean head)."""
    head = actor.mu[-2] if isinstance(actor.mu, th.nn.Sequential) else actor.mu
    with th.no_grad():
        head.bias += 0.5


# --------------------------------------------------------------------------- the centralized critic
@pytest.mark.parametrize("fused", [True, False])
@pytest.mark.parametrize("n_agents", [2, 3])
@pytest.mark.parametrize("team_cls", CENTRALIZED)
def test_critic_input_is_every_observation_and_the_joint_action(team_cls, n_agents, fused):
    team = collect(team_cls, n_agents=n_agents, steps=20, policy_kwargs={"fused": fused})
    obs_dims = [team.observation_spaces[name].shape[0] for name in team.agent_names]
    assert len(set(obs_dims)) == 1 and obs_dims[0] == 4 + 2 * n_agents + 2 * (n_agents - 1)
    joint_in = sum(obs_dims) + 2 * n_agents
    for learner in team.agents.values():
        first_actor_layer = learner.actor.mu[0] if team_cls is MADDPG else learner.actor.latent_pi[0]
        assert first_actor_layer.in_features == obs_dims[0]  # decentralized execution: own s_i only
        for critic in (learner.critic, learner.critic_target):
            assert isinstance(critic, EnsembleContinuousCritic) == fused
            assert critic.observation_space.shape == (sum(obs_dims),)
            assert critic.action_space.shape == (2 * n_agents,)
            assert member_sizes(critic) == [(joint_in, 1)] * (1 if team_cls is MADDPG else 2)

    # The batch holds row (slot, world) of every agent's buffer, in agent order.
    slots, worlds = np.arange(10, 18), np.zeros(8, dtype=int)
    batch = team._centralized_batch(slots, worlds)
    buffers = [team.agents[name].replay_buffer for name in team.agent_names]
    for j, buf in enumerate(buffers):
        np.testing.assert_array_equal(batch.observations[j].numpy(), buf.observations[slots, 0])
        np.testing.assert_array_equal(batch.rewards[:, j].numpy(), buf.rewards[slots, 0])
    np.testing.assert_array_equal(batch.joint_actions.numpy(), np.concatenate([b.actions[slots, 0] for b in buffers], 1))
    assert batch.joint_observations.shape == (8, sum(obs_dims))
    # ...and the critic reads all of it: another agent's observation or action moves Q_0.
    critic = team.agents["agent_0"].critic
    q = critic.q1_forward(batch.joint_observations, batch.joint_actions)
    other_obs = batch.joint_observations.clone()
    other_obs[:, -1] += 1.0  # last number of the last agent's observation
    other_act = batch.joint_actions.clone()
    other_act[:, -1] = -other_act[:, -1]
    assert not th.allclose(q, critic.q1_forward(other_obs, batch.joint_actions))
    assert not th.allclose(q, critic.q1_forward(batch.joint_observations, other_act))


def test_batch_bootstraps_through_time_limits():
    team = collect(MADDPG, steps=20)  # max_cycles=10: slots 9 and 19 end an episode by truncation
    buf = team.agents["agent_0"].replay_buffer
    assert buf.dones[9, 0] == 1.0 and buf.timeouts[9, 0] == 1.0
    batch = team._centralized_batch(np.array([8, 9]), np.zeros(2, dtype=int))
    assert batch.dones.flatten().tolist() == [0.0, 0.0]


def test_maddpg_target_uses_every_agents_target_policy():
    team = collect(MADDPG, n_agents=3)
    slots, worlds = np.arange(16), np.zeros(16, dtype=int)
    batch = team._centralized_batch(slots, worlds)
    learner = team.agents["agent_1"]
    y = learner.compute_targets(batch)
    # By hand: r_1 + γ(1-d) Q_1†(s', (μ_0†(s_0'), μ_1†(s_1'), μ_2†(s_2'))), one critic.
    with th.no_grad():
        next_joint = th.cat([team.agents[n].actor_target(batch.next_observations[j])
                             for j, n in enumerate(team.agent_names)], dim=1)
        q = learner.critic_target(batch.joint_next_observations, next_joint)[0]
    expected = batch.rewards[:, 1:2] + (1 - batch.dones) * learner.gamma * q
    th.testing.assert_close(y, expected)
    # Another agent's reward does not enter agent 1's target; its own does.
    changed = dataclasses.replace(batch, rewards=batch.rewards + th.tensor([5.0, 0.0, 0.0]))
    th.testing.assert_close(learner.compute_targets(changed), y)
    changed = dataclasses.replace(batch, rewards=batch.rewards + th.tensor([0.0, 5.0, 0.0]))
    th.testing.assert_close(learner.compute_targets(changed), y + 5.0)
    # Agent 0's current actor does not enter; its target actor does.
    shift_output(team.agents["agent_0"].actor)
    th.testing.assert_close(learner.compute_targets(team._centralized_batch(slots, worlds)), y)
    shift_output(team.agents["agent_0"].actor_target)
    assert not th.allclose(learner.compute_targets(team._centralized_batch(slots, worlds)), y)


def test_masac_target_samples_every_agents_policy_with_own_entropy():
    team = collect(MASAC, n_agents=2)
    slots, worlds = np.arange(16), np.zeros(16, dtype=int)
    learner = team.agents["agent_1"]
    batch = team._centralized_batch(slots, worlds)
    th.manual_seed(0)
    y = learner.compute_targets(batch)
    with th.no_grad():  # by hand, same draws: agent 0's action first, then agent 1's
        th.manual_seed(0)
        a0, _ = team.agents["agent_0"].actor.action_log_prob(batch.next_observations[0])
        a1, log_p1 = team.agents["agent_1"].actor.action_log_prob(batch.next_observations[1])
        q = th.cat(learner.critic_target(batch.joint_next_observations, th.cat([a0, a1], 1)), 1).min(1, keepdim=True)[0]
    alpha = learner.current_ent_coef()
    assert alpha.item() == pytest.approx(0.2)  # α0 = 0.2
    expected = batch.rewards[:, 1:2] + (1 - batch.dones) * learner.gamma * (q - alpha * log_p1.reshape(-1, 1))
    th.testing.assert_close(y, expected)
    shift_output(team.agents["agent_0"].actor)
    th.manual_seed(0)
    assert not th.allclose(learner.compute_targets(team._centralized_batch(slots, worlds)), y)


@pytest.mark.parametrize("team_cls", CENTRALIZED)
def test_centralized_learner_trains_only_on_the_team_batch(team_cls):
    team = collect(team_cls)
    with pytest.raises(RuntimeError, match="centralized batch"):
        team.agents["agent_0"].train(1)
    before = parameters_of(team, "agent_0")
    team.train_agents(3)
    assert all(learner._n_updates == 3 for learner in team.agents.values())
    after = parameters_of(team, "agent_0")
    assert any(not th.equal(before[k], after[k]) for k in before if k.startswith("critic."))
    with pytest.raises(ValueError, match="same batch_size"):
        team_cls("MlpPolicy", make_env("single"), agent_kwargs={"agent_1": {"batch_size": 8}}, **TINY)


def test_maddpg_and_masac_defaults():
    maddpg = MADDPG("MlpPolicy", make_env("single"), seed=0, **TINY).agents["agent_0"]
    assert maddpg.policy_delay == 1 and maddpg.target_policy_noise == 0.0
    assert isinstance(maddpg.action_noise, NormalActionNoise)
    np.testing.assert_allclose(maddpg.action_noise._sigma, [0.1, 0.1])
    quiet = MADDPG("MlpPolicy", make_env("single"), action_noise=None, policy_kwargs={"n_critics": 2}, **TINY)
    assert quiet.agents["agent_0"].action_noise is None
    assert len(member_sizes(quiet.agents["agent_0"].critic)) == 2
    masac = MASAC("MlpPolicy", make_env("single"), seed=0, **TINY).agents["agent_0"]
    assert masac.log_ent_coef.exp().item() == pytest.approx(0.2) and masac.target_entropy == -2.0


# --------------------------------------------------------------------------- the independent learners
@pytest.mark.parametrize("team_cls", INDEPENDENT)
def test_independent_learner_reads_only_its_own_reward(team_cls):
    def bump_agent_1(step: TeamStep) -> None:
        step.joint_reward[:, 1] += 7.0

    teams, recorded = [], []
    for change in (None, bump_agent_1):
        env = envs.cooperative_collection_v0.parallel_env(n_agents=3, max_cycles=10)
        team = team_cls("MlpPolicy", env, seed=4, **COLLECT_ONLY)
        recorded.append(record_steps(team, change))
        team.learn(40)
        teams.append(team)
    plain, bumped = teams
    joint_reward = np.concatenate([s.joint_reward for s in recorded[0]])
    joint_action = np.concatenate([s.joint_action for s in recorded[0]])
    for i, name in enumerate(plain.agent_names):
        learner = plain.agents[name]
        assert type(learner) is (TD3 if team_cls is ITD3 else SAC)
        buf = learner.replay_buffer
        np.testing.assert_array_equal(buf.rewards[:40, 0], joint_reward[:, i])  # own column only
        np.testing.assert_array_equal(buf.actions[:40, 0], joint_action[:, 2 * i : 2 * i + 2])  # own action only
    for name in ("agent_0", "agent_2"):
        np.testing.assert_array_equal(plain.agents[name].replay_buffer.rewards, bumped.agents[name].replay_buffer.rewards)
    np.testing.assert_allclose(bumped.agents["agent_1"].replay_buffer.rewards[:40], plain.agents["agent_1"].replay_buffer.rewards[:40] + 7.0)
    # Training: agents 0 and 2 end up identical whatever agent 1 was paid; agent 1 does not.
    for team in teams:
        team.train_agents(10)
    for name in ("agent_0", "agent_2"):
        assert_same_parameters(parameters_of(plain, name), parameters_of(bumped, name))
    p, b = parameters_of(plain, "agent_1"), parameters_of(bumped, "agent_1")
    assert any(not th.equal(p[k], b[k]) for k in p)


def test_independent_defaults_match_br_learners():
    itd3 = ITD3("MlpPolicy", make_env("single"), policy_kwargs={"n_critics": 1}, **TINY).agents["agent_0"]
    assert itd3.policy.net_arch == [64, 64] and len(itd3.critic.q_networks) == 1  # merged, not replaced
    isac = ISAC("MlpPolicy", make_env("single"), **TINY).agents["agent_0"]
    assert isac.policy.net_arch == [64, 64] and isac.log_ent_coef.exp().item() == pytest.approx(0.2)
    wide = ISAC("MlpPolicy", make_env("single"), policy_kwargs={"net_arch": [32]}, **TINY).agents["agent_0"]
    assert wide.policy.net_arch == [32]


# --------------------------------------------------------------------------- the SB3-style matrix
@pytest.mark.parametrize("env_kind", ["single", "batched", "mpe2"])
@pytest.mark.parametrize("team_cls", BASELINES)
def test_smoke_matrix(team_cls, env_kind):
    model = team_cls("MlpPolicy", make_env(env_kind), seed=0, **TINY)
    model.learn(120)
    assert model.num_timesteps >= 120
    for name, learner in model.agents.items():
        assert learner._n_updates > 0, f"{name} never trained"
    obs = first_obs(make_env(env_kind))
    for deterministic in (True, False):
        actions, _ = model.predict(obs, deterministic=deterministic)
        for name, act in actions.items():
            space = model.env_action_spaces[name]
            assert act.shape == np.asarray(obs[name]).shape[:-1] + space.shape
            assert np.all(act >= space.low) and np.all(act <= space.high)
            if env_kind == "mpe2":  # simple_spread's continuous actions live in [0, 1]
                assert space.low.min() == 0.0 and space.high.max() == 1.0


@pytest.mark.parametrize("team_cls", BASELINES)
def test_save_load_gives_identical_deterministic_actions(team_cls, tmp_path):
    model = team_cls("MlpPolicy", make_env("single"), seed=1, **TINY)
    model.learn(80)
    model.save_replay_buffer(tmp_path / "buffers.pkl")
    loaded = save_load_round_trip(model, tmp_path, optimizer_of="critic")
    # Training goes on exactly as it would have: networks, optimizers and random streams came back.
    loaded.load_replay_buffer(tmp_path / "buffers.pkl")
    model.train_agents(3)
    loaded.train_agents(3)
    for name in model.agents:
        assert_same_parameters(parameters_of(model, name), parameters_of(loaded, name))
    loaded.learn(40)


@pytest.mark.parametrize("env_kind", ["single", "batched"])
def test_maddpg_same_seed_same_parameters(env_kind):
    runs = []
    for seed in (7, 7, 8):
        model = MADDPG("MlpPolicy", make_env(env_kind), seed=seed, **TINY)  # default Gaussian exploration
        model.learn(100)
        runs.append(model)
    for name in runs[0].agents:
        assert_same_parameters(parameters_of(runs[0], name), parameters_of(runs[1], name))
    p7, p8 = parameters_of(runs[0], "agent_0"), parameters_of(runs[2], "agent_0")
    assert any(not th.equal(p7[k], p8[k]) for k in p7)


def test_registered_and_exported():
    for name, cls in (("maddpg", MADDPG), ("masac", MASAC), ("itd3", ITD3), ("isac", ISAC)):
        assert get_algo(name) is cls
        assert cls.__name__ in sb3_br.__all__


@pytest.mark.parametrize("team_cls", CENTRALIZED)
def test_centralized_update_does_not_depend_on_agent_order(team_cls):
    """Every agent's target is computed before any agent steps, so no one sees another's fresh update."""
    teams = [collect(team_cls, seed=2) for _ in range(2)]
    teams[0].train_agents({"agent_0": 4, "agent_1": 4})
    teams[1].train_agents({"agent_1": 4, "agent_0": 4})
    for name in teams[0].agents:
        assert_same_parameters(parameters_of(teams[0], name), parameters_of(teams[1], name))
