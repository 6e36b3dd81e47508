"""Agents that finish before the others (PettingZoo removes them from ``env.agents``): what the env
view reports, what each agent stores, and how episodes are counted, on one env and SuperSuit copies."""

from __future__ import annotations

import numpy as np
import pytest
import supersuit as ss
from stable_baselines3.common.logger import Logger
from team_helpers import TINY
from toy_team_env import ToyTeamEnv

from sb3_br import BRSAC, BRTD3, ISAC, ITD3, MADDPG, MASAC, TeamEvalCallback, evaluate_team
from sb3_br.common.episodes import record_rollout
from sb3_br.common.vec_env import MultiAgentVecEnv, TeamStep

pytestmark = pytest.mark.usefixtures("one_torch_thread")

LEAVE_AT, MAX_CYCLES = 3, 6  # agent_0 terminates after 3 steps; agent_1 is truncated after 6


def leaving_env(**kwargs) -> ToyTeamEnv:
    return ToyTeamEnv(leave_at=(LEAVE_AT, None), max_cycles=MAX_CYCLES, **kwargs)


def half(team: MultiAgentVecEnv) -> dict[str, np.ndarray]:
    return {a: np.full((team.num_envs, *team.action_space(a).shape), 0.5, np.float32) for a in team.agents}


def record_steps(team) -> list[tuple[dict[str, np.ndarray], TeamStep]]:
    """(observations acted on, TeamStep) of every step the team's env takes from now on."""
    recorded: list[tuple[dict[str, np.ndarray], TeamStep]] = []
    step, last = team.env.step, {}
    reset = team.env.reset

    def recording_reset(seed=None):
        last["obs"] = reset(seed=seed)
        return last["obs"]

    def recording_step(actions):
        out = step(actions)
        recorded.append((last["obs"], out))
        last["obs"] = out.observations
        return out

    team.env.step, team.env.reset = recording_step, recording_reset
    return recorded


# ------------------------------------------------------------------------------------ the env view
@pytest.mark.parametrize("n_envs", [1, 2], ids=["single", "supersuit"])
def test_the_env_view_tracks_who_is_in_each_world(n_envs):
    team = MultiAgentVecEnv(leaving_env()) if n_envs == 1 else MultiAgentVecEnv(leaving_env, n_envs=n_envs)
    team.reset(seed=0)
    for t in range(1, MAX_CYCLES + 2):
        before = team.active
        step = team.step(half(team))
        np.testing.assert_array_equal(step.active, before)
        assert step.active[:, 0].all() == (t <= LEAVE_AT or t > MAX_CYCLES) and step.active[:, 1].all()
        # Each agent's own flags: agent_0 terminates at its step, agent_1 is cut by the time limit.
        assert step.agent_terminated[:, 0].all() == (t == LEAVE_AT) and not step.agent_terminated[:, 1].any()
        assert step.agent_truncated[:, 1].all() == (t == MAX_CYCLES) and not step.agent_truncated[:, 0].any()
        assert step.dones.all() == (t == MAX_CYCLES) and step.truncated.all() == (t == MAX_CYCLES)
        assert not step.terminated.any()  # the world ended by the time limit on its last agent
        if t == LEAVE_AT:  # the true terminal observation of agent_0, then zeros to act on
            assert step.next_observations["agent_0"][:, 2] == pytest.approx(LEAVE_AT / MAX_CYCLES)
            assert not step.observations["agent_0"].any()
        if LEAVE_AT < t <= MAX_CYCLES:  # agent_0 is out: zeros in its slot, reward 0
            assert not step.joint_action[:, :2].any() and np.allclose(step.joint_action[:, 2:], 0.5)
            assert not step.joint_reward[:, 0].any() and step.joint_reward[:, 1].all()
            assert not team.active[:, 0].any() or t == MAX_CYCLES
    assert team.active.all()  # the next episode started with every agent


def test_supersuit_copies_give_the_single_env_numbers_world_by_world():
    single, copies = MultiAgentVecEnv(leaving_env()), MultiAgentVecEnv(leaving_env, n_envs=2)
    single.reset(seed=5)
    copies.reset(seed=4)  # SuperSuit seeds copy b with seed + b
    for _ in range(2 * MAX_CYCLES):
        a, b = single.step(half(single)), copies.step(half(copies))
        np.testing.assert_array_equal(a.active[0], b.active[1])
        np.testing.assert_array_equal(a.joint_reward[0], b.joint_reward[1])
        for name in single.agents:
            np.testing.assert_array_equal(a.next_observations[name][0], b.next_observations[name][1])


def test_black_death_is_refused_with_the_reason():
    with pytest.raises(ValueError, match="black_death_v3, which reports one done flag for all agents"):
        MultiAgentVecEnv(ss.black_death_v3(leaving_env()))


def test_an_agent_that_vanishes_without_a_flag_is_named():
    env = leaving_env()
    original = env.step

    def drop_agent_1(actions):
        out = original(actions)
        env.agents = [a for a in env.agents if a != "agent_1"]
        return out

    env.step = drop_agent_1
    team = MultiAgentVecEnv(env)
    team.reset(seed=0)
    with pytest.raises(ValueError, match=r"\['agent_1'\] left env.agents without a termination or truncation flag"):
        team.step(half(team))


# ------------------------------------------------------------------------------------ what is stored
@pytest.mark.parametrize("team_cls", [BRTD3, ITD3])
def test_an_agent_that_left_stores_nothing_until_the_episode_ends(team_cls):
    model = team_cls("MlpPolicy", leaving_env(), seed=0, **{**TINY, "learning_starts": 1000})
    steps = record_steps(model)
    model.learn(2 * MAX_CYCLES)
    first, second = model.agents["agent_0"].replay_buffer, model.agents["agent_1"].replay_buffer
    assert first.pos == 2 * LEAVE_AT and second.pos == 2 * MAX_CYCLES
    # agent_0: its own transitions only, the last of each episode terminal with its terminal observation.
    acted = [(obs, s) for obs, s in steps if s.active[0, 0]]
    np.testing.assert_array_equal(first.observations[: first.pos, 0], [obs["agent_0"][0] for obs, _ in acted])
    np.testing.assert_array_equal(first.next_observations[: first.pos, 0], [s.next_observations["agent_0"][0] for _, s in acted])
    assert first.dones[: first.pos, 0].tolist() == [0, 0, 1] * 2 and not first.timeouts[: first.pos].any()
    # agent_1: every step, cut by the time limit; after agent_0 left its slot is zeros and its reward 0.
    assert second.dones[: second.pos, 0].tolist() == ([0] * (MAX_CYCLES - 1) + [1]) * 2
    assert second.timeouts[MAX_CYCLES - 1, 0] == 1.0
    out = [t % MAX_CYCLES >= LEAVE_AT for t in range(2 * MAX_CYCLES)]
    if team_cls is BRTD3:  # the joint action and reward
        assert not second.actions[: second.pos, 0, :2][out].any() and second.actions[: second.pos, 0, :2][~np.array(out)].any()
        assert not second.rewards[: second.pos, 0, 0][out].any()
    # The agent that left was not asked for an action (B = 1): its stream drew nothing meanwhile,
    # so its stored warm-up actions are consecutive draws of its own stream (seed + 0).
    stream = np.random.RandomState(0)
    drawn = [stream.uniform(-1.0, 1.0, size=(1, 2)).astype(np.float32)[0] for _ in range(first.pos)]
    np.testing.assert_array_equal(first.actions[: first.pos, 0, :2], drawn)


@pytest.mark.parametrize("team_cls", [BRSAC, ISAC])
def test_batched_worlds_store_exactly_the_transitions_of_worlds_where_the_agent_acted(team_cls):
    # Agents leave at different steps in the two copies (jitter), so agent_0's buffer rows fill up
    # with transitions from whichever worlds it acted in, in order, B at a time.
    model = team_cls("MlpPolicy", MultiAgentVecEnv(lambda: leaving_env(leave_jitter=2), n_envs=2), seed=1,
                     **{**TINY, "learning_starts": 1000})
    steps = record_steps(model)
    model.learn(2 * 5 * MAX_CYCLES)
    expected = [(obs["agent_0"][b], s.next_observations["agent_0"][b], s.agent_terminated[b, 0])
                for obs, s in steps for b in range(2) if s.active[b, 0]]
    buf = model.agents["agent_0"].replay_buffer
    stored = 2 * buf.pos
    assert len(expected) - stored == len(model._pending_rows["agent_0"]) < 2  # at most B - 1 wait
    assert stored < 2 * len(steps)  # agent_0 was out of some worlds' episodes
    np.testing.assert_array_equal(buf.observations[: buf.pos].reshape(stored, -1), [e[0] for e in expected[:stored]])
    np.testing.assert_array_equal(buf.next_observations[: buf.pos].reshape(stored, -1), [e[1] for e in expected[:stored]])
    np.testing.assert_array_equal(buf.dones[: buf.pos].reshape(-1), [float(e[2]) for e in expected[:stored]])
    model.learn(40, reset_num_timesteps=False)  # and it trains on them


@pytest.mark.parametrize("team_cls", [MADDPG, MASAC])
def test_centralized_teams_refuse_agents_that_leave(team_cls):
    model = team_cls("MlpPolicy", leaving_env(), seed=0, **TINY)
    with pytest.raises(ValueError, match=r"Agent 'agent_0' left the episode before the others, but .* centralized critics"):
        model.learn(2 * MAX_CYCLES)


def test_optimize_memory_usage_is_refused_when_rows_mix_worlds():
    model = ITD3("MlpPolicy", MultiAgentVecEnv(leaving_env, n_envs=2), seed=0,
                 **{**TINY, "optimize_memory_usage": True, "replay_buffer_kwargs": {"handle_timeout_termination": False}})
    with pytest.raises(ValueError, match="agent 'agent_0''s buffer uses optimize_memory_usage=True"):
        model.learn(2 * MAX_CYCLES)


# ------------------------------------------------------------------------------------ episodes counted
@pytest.mark.parametrize("n_envs", [1, 2], ids=["single", "supersuit"])
def test_every_agent_counts_its_own_episode_length_and_return(n_envs, tmp_path):
    env = leaving_env() if n_envs == 1 else MultiAgentVecEnv(leaving_env, n_envs=n_envs)
    model = BRTD3("MlpPolicy", env, seed=0, verbose=1, **TINY)
    steps = record_steps(model)
    eval_env = MultiAgentVecEnv(leaving_env()) if n_envs == 1 else MultiAgentVecEnv(leaving_env, n_envs=n_envs)
    callback = TeamEvalCallback(eval_env, n_eval_episodes=2, eval_freq=MAX_CYCLES, log_path=tmp_path, verbose=0)
    model.learn(2 * MAX_CYCLES * n_envs, callback=callback, log_interval=1)
    assert len(model.ep_info_buffer) == 2 * n_envs
    returns = np.sum([s.joint_reward for _, s in steps], axis=0, dtype=np.float64)  # (B, N), both episodes
    for info in model.ep_info_buffer:
        assert info["l"] == MAX_CYCLES and info["l_agents"].tolist() == [LEAVE_AT, MAX_CYCLES]
    np.testing.assert_allclose(np.sum([e["r_agents"] for e in model.ep_info_buffer], axis=0), returns.sum(axis=0))
    logger = Logger(None, [])
    record_rollout(logger, model.ep_info_buffer, model.agent_names)
    assert logger.name_to_value["rollout/agent_0/ep_len_mean"] == LEAVE_AT
    assert logger.name_to_value["rollout/agent_1/ep_len_mean"] == logger.name_to_value["rollout/ep_len_mean"] == MAX_CYCLES
    result = evaluate_team(model, eval_env, n_eval_episodes=2, seed=3)
    assert result.episode_lengths.tolist() == [MAX_CYCLES] * 2
    assert result.agent_lengths.tolist() == [[LEAVE_AT, MAX_CYCLES]] * 2
    np.testing.assert_allclose(result.reward_per_step, result.episode_rewards.sum(axis=0) / [2 * LEAVE_AT, 2 * MAX_CYCLES])
    with np.load(tmp_path / "evaluations.npz") as ev:
        assert ev["agent_ep_lengths"].shape == (2, 2, 2)
        assert ev["agent_ep_lengths"][..., 0].max() == LEAVE_AT and ev["ep_lengths"].min() == MAX_CYCLES


@pytest.mark.parametrize("team_cls", [BRTD3, BRSAC, ITD3, ISAC])
def test_teams_learn_save_and_predict_through_supersuit_copies(team_cls, tmp_path):
    env = MultiAgentVecEnv(lambda: leaving_env(leave_jitter=2), n_envs=3)
    model = team_cls("MlpPolicy", env, seed=0, **TINY)
    model.learn(120)
    assert all(learner._n_updates > 0 for learner in model.agents.values())
    model.save(tmp_path / "team")
    loaded = team_cls.load(tmp_path / "team", env=MultiAgentVecEnv(lambda: leaving_env(leave_jitter=2), n_envs=3))
    obs = env.reset(seed=2)
    for name, act in model.predict(obs, deterministic=True)[0].items():
        np.testing.assert_array_equal(act, loaded.predict(obs, deterministic=True)[0][name])
    loaded.learn(30)
