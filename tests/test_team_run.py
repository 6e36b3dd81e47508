"""SB3-style tests of the team façade: smoke matrix, save/load, buffers, seeds, independence."""

from __future__ import annotations

import os
import zipfile

import numpy as np
import pytest
import torch as th
from stable_baselines3.common.callbacks import BaseCallback, CheckpointCallback, StopTrainingOnMaxEpisodes
from stable_baselines3.common.noise import NormalActionNoise
from team_helpers import TINY, assert_same_parameters, first_obs, make_env, parameters_of, save_load_round_trip

import envs
from sb3_br import BRSAC, BRTD3
from sb3_br.common.br.buffers import JointReplayBuffer
from sb3_br.common.vec_env import MultiAgentVecEnv

BR_TEAMS = [BRTD3, BRSAC]


@pytest.mark.parametrize("env_kind", ["single", "batched", "mpe2"])
@pytest.mark.parametrize("br_mode", ["dyadic", "nature"])
@pytest.mark.parametrize("team_cls", BR_TEAMS)
def test_smoke_matrix(team_cls, br_mode, env_kind):
    env = make_env(env_kind)
    model = team_cls("MlpPolicy", env, br_mode=br_mode, seed=0, **TINY)
    model.learn(120)
    assert model.num_timesteps >= 120
    for name, learner in model.agents.items():
        assert learner._n_updates > 0, f"{name} never trained"
        assert isinstance(learner.replay_buffer, JointReplayBuffer)
    obs = first_obs(make_env(env_kind))
    actions, state = model.predict(obs, deterministic=True)
    assert state is None
    for name, act in actions.items():
        space = model.env_action_spaces[name]
        assert act.shape == np.asarray(obs[name]).shape[:-1] + space.shape
        assert np.all(act >= space.low - 1e-6) and np.all(act <= space.high + 1e-6)


def test_mpe2_actions_live_in_zero_one():
    env = make_env("mpe2")
    model = BRTD3("MlpPolicy", env, seed=0, **TINY)
    assert model.env_action_spaces["agent_0"].low.min() == 0.0
    obs = first_obs(env)
    actions, _ = model.predict(obs, deterministic=True)
    stacked = np.stack(list(actions.values()))
    assert stacked.min() >= 0.0 and stacked.max() <= 1.0
    # Normalized -1 maps to the low bound 0, +1 to the high bound 1, at the env boundary.
    team_env = MultiAgentVecEnv(env)
    assert np.allclose(team_env.unscale_action("agent_0", -np.ones(5)), 0.0)
    assert np.allclose(team_env.unscale_action("agent_0", np.ones(5)), 1.0)


@pytest.mark.parametrize("br_mode", ["dyadic", "nature"])
@pytest.mark.parametrize("team_cls", BR_TEAMS)
def test_save_load_gives_identical_deterministic_actions(team_cls, br_mode, tmp_path):
    model = team_cls("MlpPolicy", make_env("single"), br_mode=br_mode, seed=1, **TINY)
    model.learn(80)
    loaded = save_load_round_trip(model, tmp_path, optimizer_of="br")
    with zipfile.ZipFile(tmp_path / "team.zip") as zf:
        assert {"team.json", "team.pkl", "agents/agent_0.zip", "agents/agent_1.zip"} <= set(zf.namelist())
    assert loaded.br_mode == br_mode
    # The loaded team keeps learning.
    loaded.learn(40)


def test_load_without_env_predicts_in_env_bounds(tmp_path):
    env = make_env("mpe2")
    model = BRTD3("MlpPolicy", env, seed=0, **TINY)
    model.save(tmp_path / "m.zip")
    loaded = BRTD3.load(tmp_path / "m.zip")
    obs = first_obs(env)
    a, _ = model.predict(obs, deterministic=True)
    b, _ = loaded.predict(obs, deterministic=True)
    for name in a:
        np.testing.assert_array_equal(a[name], b[name])
    with pytest.raises(ValueError, match="no env"):
        loaded.learn(10)


def test_load_without_env_of_a_model_trained_with_the_default_verbosity(tmp_path, capsys):
    model = BRTD3("MlpPolicy", make_env("single"), seed=0, verbose=1, **TINY)
    model.learn(30)
    model.save(tmp_path / "m.zip")
    loaded = BRTD3.load(tmp_path / "m.zip")  # what `sb3-br enjoy` and a deployment script do
    assert "BRTD3: 2 agents on no env" in capsys.readouterr().out
    obs = first_obs(make_env("single"))
    for name, act in loaded.predict(obs, deterministic=True)[0].items():
        np.testing.assert_array_equal(act, model.predict(obs, deterministic=True)[0][name])
    loaded.set_env(make_env("single"))
    loaded.learn(10)


def test_load_refuses_env_with_other_agents_or_spaces(tmp_path):
    model = BRTD3("MlpPolicy", make_env("single", n_agents=2), seed=0, **TINY)
    model.save(tmp_path / "m")
    with pytest.raises(ValueError, match="agents"):
        BRTD3.load(tmp_path / "m", env=make_env("single", n_agents=3))
    other_obs = envs.cooperative_collection_v0.parallel_env(n_agents=2, observe_visited=True)
    with pytest.raises(ValueError, match="'agent_0': the env's observation space"):
        BRTD3.load(tmp_path / "m", env=other_obs)
    with pytest.raises(ValueError, match=r"BRTD3 team; load it with BRTD3\.load"):
        BRSAC.load(tmp_path / "m")


def test_interrupted_save_leaves_previous_file_intact(tmp_path, monkeypatch):
    model = BRTD3("MlpPolicy", make_env("single"), seed=0, **TINY)
    path = tmp_path / "m.zip"
    model.save(path)
    good = path.read_bytes()

    def crash(*args, **kwargs):
        raise KeyboardInterrupt("power cut")

    monkeypatch.setattr(zipfile.ZipFile, "writestr", crash)
    with pytest.raises(KeyboardInterrupt):
        model.save(path)
    monkeypatch.undo()
    assert path.read_bytes() == good
    assert [p.name for p in tmp_path.iterdir()] == ["m.zip"]  # no temporary file left behind
    BRTD3.load(path)


@pytest.mark.parametrize("team_cls", BR_TEAMS)
def test_replay_buffer_round_trip(team_cls, tmp_path):
    model = team_cls("MlpPolicy", make_env("batched"), seed=0, **TINY)
    model.learn(60)
    model.save_replay_buffer(tmp_path / "buffers.pkl")
    fresh = team_cls("MlpPolicy", make_env("batched"), seed=5, **TINY)
    fresh.load_replay_buffer(tmp_path / "buffers.pkl")
    for name in model.agents:
        a, b = model.agents[name].replay_buffer, fresh.agents[name].replay_buffer
        assert a.pos == b.pos and a.full == b.full
        for field in ("observations", "next_observations", "actions", "rewards", "dones", "timeouts"):
            np.testing.assert_array_equal(getattr(a, field), getattr(b, field))
    other = team_cls("MlpPolicy", make_env("batched", n_agents=3), seed=0, **TINY)
    with pytest.raises(ValueError, match="agents"):
        other.load_replay_buffer(tmp_path / "buffers.pkl")


@pytest.mark.parametrize("env_kind", ["single", "batched"])
@pytest.mark.parametrize("team_cls", BR_TEAMS)
def test_same_seed_same_parameters(team_cls, env_kind):
    noise = {"action_noise": NormalActionNoise(np.zeros(2), 0.1 * np.ones(2))} if team_cls is BRTD3 else {}
    runs = []
    for _ in range(2):
        model = team_cls("MlpPolicy", make_env(env_kind), seed=7, **TINY, **noise)
        model.learn(100)
        runs.append(model)
    for name in runs[0].agents:
        assert_same_parameters(parameters_of(runs[0], name), parameters_of(runs[1], name))
    other = team_cls("MlpPolicy", make_env(env_kind), seed=8, **TINY, **noise)
    other.learn(100)
    p0, p8 = parameters_of(runs[0], "agent_0"), parameters_of(other, "agent_0")
    assert any(not np.array_equal(p0[k].numpy(), p8[k].numpy()) for k in p0)


@pytest.mark.parametrize("team_cls", BR_TEAMS)
def test_agent_trains_the_same_without_the_other_learners(team_cls):
    """Decentralized by construction: agent 0's training reads only its own buffer and stream."""
    kwargs = {**TINY, "learning_starts": 10_000}  # collect only: no training during learn()
    teams = [team_cls("MlpPolicy", make_env("single", n_agents=3), seed=3, **kwargs) for _ in range(2)]
    for team in teams:
        team.learn(150)
    alone = teams[1]
    for name in ("agent_1", "agent_2"):
        del alone.agents[name]  # the other learners, their networks and buffers are gone
    teams[0].train_agents(30)  # every agent trains, interleaved with agent 0
    alone.train_agents(30)
    assert teams[0].agents["agent_0"]._n_updates == alone.agents["agent_0"]._n_updates == 30
    assert_same_parameters(parameters_of(teams[0], "agent_0"), parameters_of(alone, "agent_0"))


def test_buffer_holds_own_observation_with_joint_action_and_reward():
    env = make_env("single", n_agents=3)
    model = BRTD3("MlpPolicy", env, seed=0, **{**TINY, "learning_starts": 1000})
    model.learn(30)
    n = model.agents["agent_0"].replay_buffer.pos
    for i, name in enumerate(model.agent_names):
        buf = model.agents[name].replay_buffer
        assert buf.observations.shape[-1] == model.observation_spaces[name].shape[0]
        assert buf.actions.shape[-1] == 6 and buf.rewards.shape[-1] == 3
        # Own position (first two obs numbers) differs between agents: each stored its own s_i.
        if i:
            assert not np.array_equal(buf.observations[:n], model.agents["agent_0"].replay_buffer.observations[:n])
    # Every agent stored the same joint action and joint reward.
    ref = model.agents["agent_0"].replay_buffer
    for name in model.agent_names[1:]:
        np.testing.assert_array_equal(model.agents[name].replay_buffer.actions[:n], ref.actions[:n])
        np.testing.assert_array_equal(model.agents[name].replay_buffer.rewards[:n], ref.rewards[:n])


def test_truncation_is_stored_as_timeout_not_termination():
    env = envs.cooperative_collection_v0.parallel_env(n_agents=2, max_cycles=10)
    model = BRTD3("MlpPolicy", env, seed=0, **{**TINY, "learning_starts": 1000})
    model.learn(30)
    buf = model.agents["agent_0"].replay_buffer
    ends = np.flatnonzero(buf.dones[: buf.pos, 0])
    assert list(ends) == [9, 19, 29]  # every 10th step is the end of an episode
    assert np.all(buf.timeouts[ends, 0] == 1.0)  # ...cut by the time limit: bootstrap through it


def test_episodic_train_freq_with_batched_worlds_keeps_update_ratio():
    env = envs.make_vec("CooperativeCollection-v0", 4, n_agents=2, max_cycles=10)
    model = BRTD3("MlpPolicy", env, seed=0, learning_starts=0, batch_size=8, train_freq=(2, "episode"),
                  gradient_steps=3)
    model.learn(80)  # 20 joint steps of 4 worlds: 8 episodes -> 4 rounds of 3 gradient steps
    assert model._episode_num == 8
    assert model.agents["agent_0"]._n_updates == 12


def test_gradient_steps_minus_one_trains_once_per_transition_collected():
    env = envs.make_vec("CooperativeCollection-v0", 4, n_agents=2, max_cycles=10)
    model = BRTD3("MlpPolicy", env, seed=0, learning_starts=40, batch_size=8, train_freq=8, gradient_steps=-1)
    model.learn(120)  # rounds every 8 transitions; the 5 rounds before learning_starts train nothing
    assert model.agents["agent_0"]._n_updates == 120 - 40


class CountingCallback(BaseCallback):
    def __init__(self, stop_at: int | None = None) -> None:
        super().__init__()
        self.calls = {"training_start": 0, "step": 0, "rollout_end": 0, "training_end": 0}
        self.stop_at = stop_at

    def _on_training_start(self) -> None:
        self.calls["training_start"] += 1

    def _on_step(self) -> bool:
        self.calls["step"] += 1
        return self.stop_at is None or self.calls["step"] < self.stop_at

    def _on_rollout_end(self) -> None:
        self.calls["rollout_end"] += 1

    def _on_training_end(self) -> None:
        self.calls["training_end"] += 1


def test_callbacks_follow_sb3_protocol(tmp_path):
    cb = CountingCallback()
    ckpt = CheckpointCallback(save_freq=20, save_path=str(tmp_path), name_prefix="team", save_replay_buffer=True)
    model = BRTD3("MlpPolicy", make_env("single"), seed=0, **TINY)
    model.learn(60, callback=[cb, ckpt], progress_bar=True)
    assert cb.calls["training_start"] == 1 and cb.calls["training_end"] == 1
    assert cb.calls["step"] == 60 and cb.calls["rollout_end"] > 1
    assert cb.model is model and cb.num_timesteps == 60
    saved = sorted(os.listdir(tmp_path))
    assert "team_60_steps.zip" in saved and "team_replay_buffer_60_steps.pkl" in saved
    BRTD3.load(tmp_path / "team_60_steps.zip")
    stopper = CountingCallback(stop_at=5)
    model.learn(1000, callback=stopper)
    assert model.num_timesteps == 5
    # SB3's own callbacks that read collect_rollouts' locals work too. StopTrainingOnMaxEpisodes
    # counts max_episodes per world (SB3: x num_envs): 2 x 4 episodes of 25 steps in 4 worlds.
    batched = BRTD3("MlpPolicy", make_env("batched"), seed=0, **TINY)
    batched.learn(10_000, callback=StopTrainingOnMaxEpisodes(max_episodes=2))
    assert batched.num_timesteps == 2 * 25 * 4


def test_logs_every_loss_per_agent_under_train(tmp_path):
    from stable_baselines3.common.logger import configure

    model = BRSAC("MlpPolicy", make_env("single"), seed=0, **TINY)
    model.learn(40)
    logger = configure(str(tmp_path), ["csv"])
    model.set_logger(logger)
    model.train_agents(2)
    keys = set(logger.name_to_value)
    for name in ("agent_0", "agent_1"):
        for loss in ("critic_loss", "native_critic_loss", "actor_loss", "br_loss", "cost_mean", "ent_coef"):
            assert f"train/{name}/{loss}" in keys


def test_tensorboard_log(tmp_path):
    model = BRTD3("MlpPolicy", make_env("single"), seed=0, verbose=1, tensorboard_log=str(tmp_path), **TINY)
    model.learn(60, log_interval=1, tb_log_name="run")
    run_dir = tmp_path / "run_1"
    assert any(f.startswith("events.out.tfevents") for f in os.listdir(run_dir))


def test_per_agent_overrides_and_bad_arguments():
    model = BRTD3("MlpPolicy", make_env("single"), seed=0, agent_kwargs={"agent_1": {"learning_rate": 0.5}}, **TINY)
    assert model.agents["agent_0"].learning_rate == 1e-3 and model.agents["agent_1"].learning_rate == 0.5
    with pytest.raises(ValueError, match=r"unknown agents \['robot_9'\]"):
        BRTD3("MlpPolicy", make_env("single"), agent_kwargs={"robot_9": {"learning_rate": 0.5}})
    with pytest.raises(ValueError, match="br_mode"):
        BRTD3("MlpPolicy", make_env("single"), br_mode="triadic")
    model.learn(5)
    with pytest.raises(ValueError, match="missing"):
        model.predict({"agent_0": np.zeros(8, np.float32)})
    with pytest.raises(RuntimeError, match="driven by its team"):
        model.agents["agent_0"].learn(10)


@pytest.mark.parametrize("team_cls", BR_TEAMS)
def test_two_agents_dyadic_and_nature_are_the_same_learner(team_cls):
    """With one other agent, the dyadic best response (one per other agent) and the game against
    nature (one for all others) model the same single agent: same seed, same parameters. The
    benchmark's 2-agent settings (easy, VMAS give_way) record identical br-TD3-d/-n and br-SAC-d/-n
    runs for it; with three agents the forms differ."""
    noise = {"action_noise": NormalActionNoise(np.zeros(2), 0.1 * np.ones(2))} if team_cls is BRTD3 else {}
    for n_agents, same in ((2, True), (3, False)):
        runs = []
        for mode in ("dyadic", "nature"):
            model = team_cls("MlpPolicy", make_env("single", n_agents=n_agents), br_mode=mode, seed=5, **TINY, **noise)
            model.learn(100)
            runs.append(parameters_of(model, "agent_0"))
        if same:
            assert_same_parameters(*runs)
        else:
            assert runs[0].keys() != runs[1].keys() or any(not th.equal(runs[0][k], runs[1][k]) for k in runs[0])
