"""The on-policy baselines behind the team API: IPPO, MAPPO (centralized value) and SB3's PPO on SuperSuit copies."""

from __future__ import annotations

import pathlib
import re

import numpy as np
import pytest
import torch as th
from stable_baselines3 import PPO
from stable_baselines3.common.callbacks import CheckpointCallback
from stable_baselines3.common.vec_env import VecEnv
from team_helpers import PPO_TINY, assert_same_parameters, first_obs, make_env, parameters_of
from toy_team_env import ToyTeamEnv

import envs
from sb3_br import IPPO, MAPPO, SuperSuitPPO, TeamEvalCallback, evaluate_team, train_supersuit_ppo
from sb3_br.common.onpolicy import SHARED
from sb3_br.zoo.hyperparams_opt import PPO_NET_ARCHS

pytestmark = pytest.mark.usefixtures("one_torch_thread")

TEAMS = [
    pytest.param(IPPO, {}, id="ippo"),
    pytest.param(IPPO, {"share_parameters": True}, id="ippo-shared"),
    pytest.param(MAPPO, {}, id="mappo"),
    pytest.param(MAPPO, {"share_parameters": True, "value_agent_id": True}, id="mappo-shared-id"),
]


def collection(n_envs: int = 4, n_agents: int = 2, max_cycles: int = 10):
    return envs.make_vec("CooperativeCollection-v0", n_envs, n_agents=n_agents, max_cycles=max_cycles)


def collection_world(n_agents: int = 2, max_cycles: int = 10):
    return envs.make("CooperativeCollection-v0", n_agents=n_agents, max_cycles=max_cycles)


class OneAgentVecEnv(VecEnv):
    """A batch of one-agent particle worlds as a plain SB3 VecEnv: what SB3's own PPO trains on, with the
    team env's action mapping and SB3's ``terminal_observation`` / ``TimeLimit.truncated`` infos."""

    def __init__(self, batch) -> None:
        self.batch, self.agent = batch, batch.possible_agents[0]
        space = batch.action_space(self.agent)
        self._low, self._half = space.low.astype(np.float32), ((space.high - space.low) / 2).astype(np.float32)
        super().__init__(batch.num_envs, batch.observation_space(self.agent), space)

    def reset(self):
        obs, _ = self.batch.reset(seed=self._seeds[0] if self._seeds else None)
        self._reset_seeds()
        return obs[self.agent]

    def step_async(self, actions):
        self._actions = actions

    def step_wait(self):
        act = self._low + (self._actions.astype(np.float32) + 1.0) * self._half  # MultiAgentVecEnv's mapping
        obs, rew, term, trunc, info = self.batch.step({self.agent: act})
        t, tr = term[self.agent], trunc[self.agent]
        dones = t | tr
        infos = [{"terminal_observation": info[self.agent]["terminal_observation"][b],
                  "TimeLimit.truncated": bool(tr[b] and not t[b])} if dones[b] else {} for b in range(self.num_envs)]
        return obs[self.agent], rew[self.agent].astype(np.float32), dones, infos

    def close(self):
        pass

    def get_attr(self, attr_name, indices=None):
        return [None] * self.num_envs

    def set_attr(self, attr_name, value, indices=None):
        pass

    def env_method(self, method_name, *args, indices=None, **kwargs):
        return [None] * self.num_envs

    def env_is_wrapped(self, wrapper_class, indices=None):
        return [False] * self.num_envs


# --------------------------------------------------------------------------- construction and learning
@pytest.mark.parametrize(("team_cls", "kwargs"), TEAMS)
@pytest.mark.parametrize("env_kind", ["single", "batched", "mpe2"])
def test_one_liner_learns_on_every_kind_of_env(team_cls, kwargs, env_kind):
    if env_kind == "mpe2":
        pytest.importorskip("mpe2")
    model = team_cls("MlpPolicy", make_env(env_kind), seed=0, **PPO_TINY, **kwargs).learn(32)
    assert model.num_timesteps == 32
    actions, _ = model.predict(first_obs(make_env("single" if env_kind == "batched" else env_kind)), deterministic=True)
    for name, act in actions.items():
        space = model.env_action_spaces[name]
        assert act.shape == space.shape and np.all(act >= space.low) and np.all(act <= space.high)


def test_ippo_with_one_agent_is_sb3_ppo_bit_for_bit():
    """One agent, four worlds, 10-step episodes (a time-limit bootstrap every 10 steps): SB3's PPO on the same
    worlds as a plain VecEnv ends with the same parameters and the same last rollout."""
    kwargs = {"n_steps": 16, "batch_size": 32, "n_epochs": 3, "seed": 3}
    sb3 = PPO("MlpPolicy", OneAgentVecEnv(collection(n_agents=1)), **kwargs).learn(640)
    team = IPPO("MlpPolicy", collection(n_agents=1), **kwargs).learn(640)
    learner = team.agents["agent_0"]
    assert_same_parameters({k: v.clone() for k, v in sb3.policy.state_dict().items()}, parameters_of(team, "agent_0"))
    for field in ("observations", "actions", "rewards", "values", "log_probs", "advantages", "returns"):
        np.testing.assert_array_equal(getattr(sb3.rollout_buffer, field), getattr(learner.rollout_buffer, field))


def test_time_limits_bootstrap_and_terminations_do_not():
    model = IPPO("MlpPolicy", collection(n_envs=2, n_agents=1, max_cycles=5), seed=0, n_steps=10, batch_size=20,
                 n_epochs=1, gamma=0.9)
    seen = []
    step = model.env.step
    model.env.step = lambda actions: seen.append(step(actions)) or seen[-1]
    model.train_agents = lambda agents=None: None  # keep the rollout as it was collected
    model.learn(20)
    buf, learner = model.agents["agent_0"].rollout_buffer, model.agents["agent_0"]
    for t in range(10):
        reward = seen[t].joint_reward[:, 0].copy()
        for b in np.flatnonzero(seen[t].agent_truncated[:, 0]):  # steps 4 and 9: r + gamma * V(terminal obs)
            terminal = learner.values(seen[t].next_observations["agent_0"][b : b + 1])[0]
            reward[b] += (0.9 * terminal).item()
        np.testing.assert_array_equal(buf.rewards[t], reward)
    assert seen[4].agent_truncated.all() and not seen[3].agent_truncated.any()
    assert buf.episode_starts[5].all() and not buf.episode_starts[4].any()  # GAE stops at the cut


# --------------------------------------------------------------------------- MAPPO's seam
def test_mappo_value_reads_every_observation_and_the_actor_only_its_own():
    model = MAPPO("MlpPolicy", collection(n_agents=3), seed=0, **PPO_TINY).learn(32)
    obs = model.env.reset(seed=1)
    rows = model.policy_inputs(obs)
    own = model.observation_spaces["agent_0"].shape[0]
    joint = np.concatenate([obs[n] for n in model.agent_names], axis=1)
    np.testing.assert_array_equal(rows["agent_0"], np.concatenate([obs["agent_0"], joint], axis=1))
    policy = model.agents["agent_0"].policy
    assert policy.mlp_extractor.policy_net[0].in_features == own  # decentralized actor
    assert policy.mlp_extractor.value_net[0].in_features == 3 * own  # centralized value
    assert model.agents["agent_0"].rollout_buffer.observations.shape[-1] == own + 3 * own
    changed = rows["agent_0"].copy()
    changed[:, own + 2 * own :] += 1.0  # agent 2's part of v_0
    actions = th.zeros(4, 2)
    with th.no_grad():
        values, log_prob, _ = policy.evaluate_actions(th.as_tensor(rows["agent_0"]), actions)
        other_values, other_log_prob, _ = policy.evaluate_actions(th.as_tensor(changed), actions)
        greedy = policy._predict(th.as_tensor(obs["agent_0"]), deterministic=True)
    assert not th.allclose(values, other_values)  # agent 2's observation moves V_0 ...
    th.testing.assert_close(log_prob, other_log_prob, rtol=0, atol=0)  # ... and not agent 0's policy
    th.testing.assert_close(greedy, policy.get_distribution(th.as_tensor(obs["agent_0"])).mode())


def test_value_agent_id_appends_each_agents_one_hot():
    model = MAPPO("MlpPolicy", collection(n_agents=3), seed=0, value_agent_id=True, share_parameters=True, **PPO_TINY)
    obs = model.env.reset(seed=0)
    rows = model.policy_inputs(obs)
    for i, name in enumerate(model.agent_names):
        np.testing.assert_array_equal(rows[name][:, -3:], np.eye(3, dtype=np.float32)[[i] * 4])
    assert model.agents["agent_0"].policy.value_dim == 3 * model.observation_spaces["agent_0"].shape[0] + 3


# --------------------------------------------------------------------------- parameter sharing
@pytest.mark.parametrize("team_cls", [IPPO, MAPPO])
def test_shared_parameters_are_one_ppo_over_every_agents_rows(team_cls):
    model = team_cls("MlpPolicy", collection(n_envs=4, n_agents=3), seed=0, share_parameters=True, **PPO_TINY)
    model.learn(32)
    learners = {id(learner) for learner in model.agents.values()}
    assert len(learners) == 1
    learner = model.agents["agent_0"]
    assert learner.n_envs == learner.rollout_buffer.n_envs == 12 and learner.rollout_buffer.buffer_size == 8
    assert any(key.startswith(f"train/{SHARED}/") for key in model.logger.name_to_value)


def test_sharing_refuses_other_spaces_and_per_agent_settings():
    with pytest.raises(ValueError, match="share_parameters=True needs identical spaces: agent 'agent_1' has observation"):
        IPPO("MlpPolicy", ToyTeamEnv(obs_dims=(5, 7), action_dims=(2, 2)), share_parameters=True, **PPO_TINY)
    with pytest.raises(ValueError, match=r"agent_kwargs for \['agent_0'\] cannot apply"):
        IPPO("MlpPolicy", collection(), share_parameters=True, agent_kwargs={"agent_0": {"gamma": 0.9}}, **PPO_TINY)


def test_heterogeneous_agents_each_get_their_own_sizes():
    env = ToyTeamEnv(obs_dims=(5, 7), action_dims=(2, 3), max_cycles=8)
    model = MAPPO("MlpPolicy", env, seed=0, **PPO_TINY).learn(24)
    for name, (obs_dim, act_dim) in zip(model.agent_names, [(5, 2), (7, 3)]):
        buf = model.agents[name].rollout_buffer
        assert buf.observations.shape[-1] == obs_dim + 12 and buf.actions.shape[-1] == act_dim
    actions, _ = model.predict(first_obs(env), deterministic=True)
    assert actions["agent_0"].shape == (2,) and actions["agent_1"].shape == (3,)


def test_an_agent_that_leaves_early_is_one_line():
    env = ToyTeamEnv(leave_at=(3, None), max_cycles=8)
    with pytest.raises(ValueError, match="Agent 'agent_0' left the episode before the others, but IPPO's rollout"):
        IPPO("MlpPolicy", env, seed=0, **PPO_TINY).learn(16)


# --------------------------------------------------------------------------- the team API
@pytest.mark.parametrize(("team_cls", "kwargs"), TEAMS)
def test_save_load_gives_the_same_team(team_cls, kwargs, tmp_path):
    model = team_cls("MlpPolicy", collection(), seed=0, **PPO_TINY, **kwargs).learn(64)
    obs = first_obs(collection_world(), seed=3)
    before, _ = model.predict(obs, deterministic=True)
    model.save(tmp_path / "team")
    loaded = team_cls.load(tmp_path / "team", env=collection())
    after, _ = loaded.predict(obs, deterministic=True)
    for name in before:
        np.testing.assert_array_equal(before[name], after[name])
        assert_same_parameters(parameters_of(model, name), parameters_of(loaded, name))
        state = loaded.agents[name].policy.optimizer.state_dict()["state"]
        assert state.keys() == model.agents[name].policy.optimizer.state_dict()["state"].keys() and state
    assert (len({id(a) for a in loaded.agents.values()}) == 1) == bool(kwargs.get("share_parameters"))
    loaded.learn(32)  # and trains on


@pytest.mark.parametrize(("team_cls", "kwargs"), TEAMS)
def test_same_seed_same_run(team_cls, kwargs):
    runs = [team_cls("MlpPolicy", collection(), seed=5, **PPO_TINY, **kwargs).learn(64) for _ in range(2)]
    for name in runs[0].agent_names:
        assert_same_parameters(parameters_of(runs[0], name), parameters_of(runs[1], name))
    other = team_cls("MlpPolicy", collection(), seed=6, **PPO_TINY, **kwargs).learn(64)
    assert not th.equal(parameters_of(other, "agent_0")["action_net.weight"],
                        parameters_of(runs[0], "agent_0")["action_net.weight"])


def test_callbacks_evaluate_checkpoint_and_stop(tmp_path):
    model = MAPPO("MlpPolicy", collection(), seed=0, **PPO_TINY)
    evaluation = TeamEvalCallback(collection(n_envs=1), n_eval_episodes=2, eval_freq=4, log_path=tmp_path,
                                  best_model_save_path=tmp_path, verbose=0)
    checkpoints = CheckpointCallback(8, str(tmp_path), save_replay_buffer=True)
    model.learn(64, callback=[evaluation, checkpoints])
    with np.load(tmp_path / "evaluations.npz") as ev:
        assert ev["timesteps"].tolist() == [16, 32, 48, 64] and ev["results"].shape == (4, 2, 2)
    assert (tmp_path / "best_model.zip").is_file() and (tmp_path / "rl_model_32_steps.zip").is_file()
    assert model.replay_buffer is None
    stopped = IPPO("MlpPolicy", collection(), seed=0, **PPO_TINY).learn(400, callback=lambda locals_, globals_: False)
    assert stopped.num_timesteps == 4  # the first step's callback stopped it


def test_bad_arguments_are_one_line():
    env = collection()
    cases = [
        ({"learners": "process"}, "IPPO trains in the team's process"),
        ({"acting": "batched"}, "acting must be 'exact'"),
        ({"ent_coef": "auto"}, "PPO's 'ent_coef' must be a number"),
        ({"batch_size": 1}, "PPO's 'batch_size' must be at least 2"),
        ({"gamma": 2.0}, "'gamma' must be a number in [0, 1]"),
        ({"buffer_size": 10}, "unknown argument 'buffer_size'"),
        ({"agent_kwargs": {"agent_1": {"n_steps": 4}}}, "they need the same n_steps"),
    ]
    for kwargs, message in cases:
        with pytest.raises(ValueError, match=re.escape(message)):
            IPPO("MlpPolicy", env, **{**PPO_TINY, **kwargs})
    with pytest.raises(ValueError, match="is on-policy: it keeps no replay buffer"):
        IPPO("MlpPolicy", env, **PPO_TINY).save_replay_buffer("rb")


# --------------------------------------------------------------------------- SB3's PPO on SuperSuit copies
def test_supersuit_ppo_is_sb3_ppo_on_the_tutorials_vec_env(tmp_path):
    model = SuperSuitPPO("MlpPolicy", lambda: collection_world(n_agents=3), n_envs=2, seed=0, **PPO_TINY)
    assert type(model.ppo) is PPO and model.ppo.env.num_envs == 6  # one slot per agent and copy
    model.learn(32)
    assert model.num_timesteps == 32 and model.ppo.num_timesteps == 96  # SB3 counts agent rows
    result = evaluate_team(model, collection(n_envs=2, n_agents=3), n_eval_episodes=2, seed=0)
    assert result.episode_rewards.shape == (2, 3)
    obs = first_obs(collection_world(n_agents=3), seed=2)
    before, _ = model.predict(obs, deterministic=True)
    model.save(tmp_path / "ss")
    loaded = SuperSuitPPO.load(tmp_path / "ss", env=lambda: collection_world(n_agents=3))
    after, _ = loaded.predict(obs, deterministic=True)
    for name in before:
        np.testing.assert_array_equal(before[name], after[name])
    again = train_supersuit_ppo(lambda: collection_world(n_agents=3), 32, n_envs=2, seed=0, **PPO_TINY)
    assert_same_parameters(parameters_of(model, "agent_0"), parameters_of(again, "agent_0"))  # the seed repeats


def test_supersuit_ppo_pads_agents_of_other_sizes_and_counts_episodes():
    env = lambda: ToyTeamEnv(obs_dims=(5, 7), action_dims=(2, 3), max_cycles=4, success_radius=10.0)  # noqa: E731
    model = SuperSuitPPO("MlpPolicy", env, n_envs=2, seed=0, **PPO_TINY)
    assert model.ppo.observation_space.shape == (7,) and model.ppo.action_space.shape == (3,)
    evaluation = TeamEvalCallback(env(), n_eval_episodes=1, eval_every_episodes=2, verbose=0)
    model.learn(16, callback=evaluation)
    assert model.n_success_episodes == model._episode_num == 4 and evaluation.n_evaluations == 2
    actions, _ = model.predict(first_obs(env()), deterministic=True)
    assert actions["agent_0"].shape == (2,) and actions["agent_1"].shape == (3,)
    with pytest.raises(ValueError, match="needs a PettingZoo ParallelEnv or a callable making one"):
        SuperSuitPPO("MlpPolicy", collection(), **PPO_TINY)


def test_supersuit_ppo_counts_the_successes_a_reset_info_would_overwrite():
    # A game whose every joint action lies in the global basin: each one-step episode succeeds, and the
    # env's reset info says success False, which SuperSuit merges over the finished episode's own info.
    def game():
        return envs.make("DifferentialGame-v0", centres=(-5.0, 0.0), widths=(1.0, 1000.0))

    assert game().reset(seed=0)[1]["agent_0"] == {"success": False}
    model = SuperSuitPPO("MlpPolicy", game, n_envs=2, seed=0, **PPO_TINY)
    model.learn(16)
    assert model._episode_num == 16 and model.n_success_episodes == 16


# --------------------------------------------------------------------------- the zoo
BENCHMARK_SETTINGS = ["EasyCollection-v0", "Collection3-v0", "SimpleSpread-v3", "VmasNavigation-v0", "VmasBalance-v0",
                      "VmasGiveWay-v0"]
TRAP_SETTINGS = ["DifferentialGame-v0", "CoordinationTrap-v0"]


@pytest.mark.parametrize("algo", ["ippo", "mappo", "ppo_supersuit"])
def test_every_benchmark_setting_has_an_entry_with_the_off_policy_budget(algo):
    from sb3_br.zoo.config import load_run_config
    from sb3_br.zoo.exp_manager import whole_rollouts
    from sb3_br.zoo.hyperparams_opt import ppo_n_steps_choices

    studies = pathlib.Path(__file__).resolve().parents[1] / "studies"
    listed = (studies / "benchmark.yml").read_text() + (studies / "trap.yml").read_text()
    for env_key in BENCHMARK_SETTINGS + TRAP_SETTINGS:
        assert f"env: {env_key}" in listed
        mine, theirs = load_run_config(algo, env_key), load_run_config("itd3", env_key)
        for key in ("n_timesteps", "env_kwargs", "eval_every_episodes", "eval_episodes", "eval_worlds"):
            assert mine.hyperparams.get(key) == theirs.hyperparams.get(key), (env_key, key)
        rollout = mine.hyperparams["n_steps"] * mine.n_envs
        trained = whole_rollouts(mine.n_timesteps, mine.hyperparams["n_steps"], mine.n_envs)
        assert mine.env_id == theirs.env_id
        assert mine.n_timesteps - rollout < trained <= mine.n_timesteps and trained % rollout == 0  # no step more
        assert mine.n_timesteps >= 4 * rollout and min(ppo_n_steps_choices(mine.hyperparams)) * mine.n_envs <= rollout
    served_by_default = "CooperativeNavigation-v0"  # an env id without an entry of its own
    assert load_run_config(algo, served_by_default).n_timesteps == load_run_config("itd3", served_by_default).n_timesteps


def test_the_zoo_trains_supersuit_copies_of_one_world_with_the_runs_static_goals(tmp_path, capsys, monkeypatch):
    from zoo_helpers import call_main

    from sb3_br.zoo.config import load_run_config, make_envs, model_env

    cfg = load_run_config("ppo_supersuit", "Collection3-v0")
    train_env, eval_env, _ = make_envs(cfg, seed=3)
    world = model_env(cfg, train_env)()  # what the copies are made of: one world, the run's goal layout
    world.reset(seed=0)
    np.testing.assert_array_equal(world.goals, train_env.goals)
    np.testing.assert_array_equal(eval_env.goals, train_env.goals)
    monkeypatch.chdir(tmp_path)
    code, _, err = call_main(["train", "--algo", "ppo_supersuit", "--env", "Collection3-v0", "-n", "128", "--seed", "3",
                              "--verbose", "0", "--env-kwargs", "max_cycles:8", "-params", "n_steps:4", "batch_size:32",
                              "n_epochs:1", "eval_every_episodes:8"], capsys)
    assert code == 0, err
    run = tmp_path / "logs" / "ppo_supersuit" / "Collection3-v0_1"
    assert SuperSuitPPO.load(run / "Collection3-v0.zip").num_timesteps == 128
    with np.load(run / "evaluations.npz") as ev:
        assert len(ev["timesteps"]) == 2  # 16 episodes of 8 worlds, one evaluation every 8
    code, _, err = call_main(["train", "--algo", "ippo", "--env", "Collection3-v0", "--save-replay-buffer"], capsys)
    assert code == 2 and "ippo is on-policy and keeps no replay buffer" in err


@pytest.mark.parametrize("bootstrap", [False, True])
def test_supersuit_time_limits_are_terminations_unless_marked(bootstrap):
    model = SuperSuitPPO("MlpPolicy", lambda: collection_world(max_cycles=3), n_envs=2, bootstrap_time_limits=bootstrap,
                         **PPO_TINY)
    venv = model.vec_env
    venv.venv.reset(seed=0)  # the copies under SB3's wrapper (its own reset takes no seed)
    for _ in range(3):
        venv.step_async(np.zeros((4, 2), np.float32))
        _, _, dones, infos = venv.step_wait()
    assert dones.all() and all("terminal_observation" in info for info in infos)
    assert [info.get("TimeLimit.truncated") for info in infos] == ([True] * 4 if bootstrap else [None] * 4)


@pytest.mark.parametrize(("team_cls", "kwargs"), TEAMS)
def test_sb3s_protocol_answers_per_agent(team_cls, kwargs):
    model = team_cls("MlpPolicy", collection(), seed=0, **PPO_TINY, **kwargs)
    params = model.get_parameters()
    assert sorted(params) == model.agent_names and model.policy["agent_0"] is model.agents["agent_0"].policy
    other = team_cls("MlpPolicy", collection(), seed=1, **PPO_TINY, **kwargs)
    other.set_parameters(params)
    for name in model.agent_names:
        assert_same_parameters(parameters_of(model, name), parameters_of(other, name))
    for team in (model, other):  # the same parameters and the same seed: the same run from here
        team.set_random_seed(7)
    # Agent i's stream from 7 + i; one shared learner's from 7 itself, as at construction.
    assert [model.agents[n].team_rng.seed for n in model.agent_names] == ([7, 7] if kwargs else [7, 8])
    model.learn(32)
    other.learn(32)
    for name in model.agent_names:
        assert_same_parameters(parameters_of(model, name), parameters_of(other, name))


@pytest.mark.parametrize("team_cls", [IPPO, MAPPO])
@pytest.mark.parametrize("arch", sorted(PPO_NET_ARCHS))
def test_every_network_the_ppo_sampler_draws_builds_the_team(team_cls, arch):
    # The sampler writes PPO's dict(pi=..., vf=...): the team's checks take SB3's PPO key, not TD3's qf.
    net_arch = eval(PPO_NET_ARCHS[arch], {"dict": dict})
    team = team_cls("MlpPolicy", collection(n_envs=2), n_steps=8, batch_size=8, seed=0,
                    policy_kwargs={"net_arch": net_arch})
    team.learn(16)
    widths = [m.out_features for m in team.policy["agent_0"].mlp_extractor.value_net
              if isinstance(m, th.nn.Linear)]
    assert widths == net_arch["vf"]


def test_an_off_policy_team_refuses_ppos_value_key_naming_its_own():
    from sb3_br import ITD3

    with pytest.raises(ValueError, match=r"dict\(pi=\[\.\.\.\], qf=\[\.\.\.\]\) \(actor, critics\)"):
        ITD3("MlpPolicy", collection(n_envs=2), policy_kwargs={"net_arch": {"pi": [32], "vf": [32]}})
    with pytest.raises(ValueError, match=r"IPPO, agent 'agent_0'.*dict\(pi=\[\.\.\.\], vf=\[\.\.\.\]\) \(actor, value"):
        IPPO("MlpPolicy", collection(n_envs=2), policy_kwargs={"net_arch": {"pi": [32], "qf": [32]}})


def test_the_zoo_trains_on_policy_teams_in_whole_rollouts_within_the_budget(tmp_path, capsys):
    """30,000 timesteps in rollouts of 512 steps on 8 worlds: 7 rollouts (28,672), not SB3's 8 (32,768)."""
    from sb3_br.zoo.exp_manager import whole_rollouts

    assert whole_rollouts(30000, 512, 8) == 28672 and whole_rollouts(8000, 125, 8) == 8000
    assert whole_rollouts(100, 512, 8) == 4096  # at least one rollout
    from sb3_br.zoo.cli import main

    main(["train", "--algo", "ippo", "--env", "EasyCollection-v0", "-n", "300", "-f", str(tmp_path), "--seed", "0",
          "-params", "n_steps:16", "n_envs:2", "batch_size:16", "--eval-freq", "-1"])
    out = capsys.readouterr().out
    assert "ippo trains 288 of the 300 timesteps: whole rollouts only" in out
