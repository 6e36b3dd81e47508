"""The team's one-step acting path (sb3_br/common/acting.py) and the lean storing and stepping beside it
give SB3's numbers bit for bit: the same actions and random streams as ``sample_action``, the same
buffer cells as SB3's ``ReplayBuffer.add``, the same step as the checked path of ``MultiAgentVecEnv``."""

from __future__ import annotations

import copy

import numpy as np
import pytest
import torch as th
from stable_baselines3.common.noise import NormalActionNoise

import envs
from sb3_br.algos import get_algo
from sb3_br.common.acting import TeamActing, actor_plan
from sb3_br.common.agent_view import sample_action
from sb3_br.common.br.buffers import JointReplayBuffer
from sb3_br.common.vec_env import MultiAgentVecEnv


def _team(algo: str, n_envs: int, noise: bool) -> object:
    kwargs = {"action_noise": NormalActionNoise(np.zeros(2), 0.1 * np.ones(2))} if noise else {}
    env = envs.make_vec("CooperativeCollection-v0", n_envs, n_agents=3)
    team = get_algo(algo)("MlpPolicy", env, seed=3, learning_starts=0, buffer_size=500,
                          policy_kwargs={"net_arch": [16, 16]}, **kwargs)
    team.learn(2 * n_envs)  # noise per world, policies in eval mode, counters past learning_starts
    return team


@pytest.mark.parametrize("algo", ["br_td3", "maddpg", "itd3", "br_sac"])
@pytest.mark.parametrize("n_envs,noise", [(1, True), (4, True), (3, False)])
def test_team_acting_gives_sample_action_numbers_and_streams(algo, n_envs, noise):
    team = _team(algo, n_envs, noise)
    twin = copy.deepcopy(team.agents)  # the same learners, streams and noise: the reference path
    obs = {name: np.random.default_rng(0).normal(size=(n_envs, 14)).astype(np.float32) for name in team.agent_names}
    active = np.ones((n_envs, 3), dtype=bool)
    active[:, 1] = False  # an agent out of every world is not asked
    acting = TeamActing(team.agent_names, n_envs)
    for _ in range(3):
        got = acting.actions(team.agents, obs, active)
        expected = {name: sample_action(twin[name], obs[name], active[:, i]) for i, name in enumerate(team.agent_names)}
        for name in team.agent_names:
            assert got[name].dtype == np.float32 and np.array_equal(got[name], expected[name]), name
    for name in team.agent_names:  # every stream drew the same numbers, in numpy and torch
        a, b = team.agents[name].team_rng, twin[name].team_rng
        assert np.array_equal(a.np_random.get_state()[1], b.np_random.get_state()[1])
        assert th.equal(a._th_state, b._th_state)
    assert (actor_plan(team.agents["agent_0"]) is not None) == (algo != "br_sac")  # SAC samples: its own path


def test_team_acting_follows_training_and_a_replaced_policy():
    team = _team("br_td3", 2, noise=False)
    acting = TeamActing(team.agent_names, 2)
    obs = {name: np.full((2, 14), 0.3, np.float32) for name in team.agent_names}
    active = np.ones((2, 3), dtype=bool)
    before = acting.actions(team.agents, obs, active)["agent_0"]
    learner = team.agents["agent_0"]
    with th.no_grad():  # in place, as an optimizer step or load_state_dict writes
        learner.actor.mu[0].bias.add_(1.0)
    moved = acting.actions(team.agents, obs, active)["agent_0"]
    assert not np.array_equal(before, moved)
    assert np.array_equal(moved, sample_action(learner, obs["agent_0"], active[:, 0]))
    learner.policy = copy.deepcopy(learner.policy)  # a new policy object: the plan is built again
    with th.no_grad():
        learner.policy.actor.mu[0].bias.sub_(2.0)
    replaced = acting.actions(team.agents, obs, active)["agent_0"]
    assert not np.array_equal(replaced, moved)
    assert np.array_equal(replaced, sample_action(learner, obs["agent_0"], active[:, 0]))


@pytest.mark.parametrize("n_envs", [1, 5])
def test_add_row_fills_the_cells_of_sb3s_add(n_envs):
    from gymnasium import spaces

    from sb3_br.common.layout import AgentLayout

    layout = AgentLayout((2, 3), 0)
    buffers = [JointReplayBuffer(7, spaces.Box(-1, 1, (4,)), spaces.Box(-1, 1, (2,)), "cpu", n_envs, layout=layout)
               for _ in range(2)]
    rng = np.random.default_rng(1)
    for _ in range(9):  # wraps around: full and pos too
        obs, nxt = rng.normal(size=(2, n_envs, 4)).astype(np.float32)
        action, reward = rng.normal(size=(n_envs, 5)).astype(np.float32), rng.normal(size=(n_envs, 2))
        term, trunc = rng.random(n_envs) < 0.3, rng.random(n_envs) < 0.3
        buffers[0].add(obs, nxt, action, reward, term | trunc, [{"TimeLimit.truncated": bool(t)} for t in trunc])
        buffers[1].add_row(obs, nxt, action, reward, term, trunc)
    for field in ("observations", "next_observations", "actions", "rewards", "dones", "timeouts"):
        a, b = getattr(buffers[0], field), getattr(buffers[1], field)
        assert a.dtype == b.dtype and np.array_equal(a, b), field
    assert (buffers[0].pos, buffers[0].full) == (buffers[1].pos, buffers[1].full)


def test_vec_env_joint_path_steps_as_the_checked_one():
    """The team's float32 actions take the joint path; any other input the checked one: the same step."""
    steps = []
    for cast in (np.float32, np.float64):  # float64: every action is checked one by one
        env = MultiAgentVecEnv(envs.make_vec("CooperativeCollection-v0", 3, n_agents=3))
        env.reset(seed=0)
        rng = np.random.default_rng(2)
        for t in range(30):
            acts = {a: rng.uniform(-1.0, 1.0 + 5e-6, size=(3, 2)).astype(cast) for a in env.agents}
            steps.append((cast, t, env.step(acts)))
    half = len(steps) // 2
    for (_, _, fast), (_, _, checked) in zip(steps[:half], steps[half:]):
        assert np.array_equal(fast.joint_action, checked.joint_action) and fast.joint_action.dtype == np.float32
        for name in fast.observations:
            assert np.array_equal(fast.observations[name], checked.observations[name])
            assert np.array_equal(fast.next_observations[name], checked.next_observations[name])
        assert np.array_equal(fast.joint_reward, checked.joint_reward)
    env = MultiAgentVecEnv(envs.make_vec("CooperativeCollection-v0", 2, n_agents=3))
    env.reset(seed=0)
    bad = {a: np.zeros((2, 2), np.float32) for a in env.agents}
    bad["agent_1"][1, 0] = np.nan
    with pytest.raises(ValueError, match=r"Action of 'agent_1' contains NaN or inf in world\(s\) \[1\]"):
        env.step(bad)
    bad["agent_1"][1, 0] = -np.inf  # the joint path's one reduction lets neither NaN nor inf through
    with pytest.raises(ValueError, match=r"Action of 'agent_1' contains NaN or inf in world\(s\) \[1\]"):
        env.step(bad)


def test_clip_unit_is_np_clip_in_place():
    """clip_unit gives np.clip(x, -1, 1)'s values bit for bit (NaN, infinities, signed zeros), in x itself."""
    from sb3_br.common.noise import clip_unit

    rng = np.random.default_rng(0)
    for dtype in (np.float32, np.float64):
        x = (rng.normal(size=(50, 3)) * 2).astype(dtype)
        x[0, :] = [np.nan, np.inf, -np.inf]
        x[1, :] = [-0.0, 0.0, 1.0]
        expected = np.clip(x, -1.0, 1.0)
        got = clip_unit(x)
        assert got is x and got.dtype == expected.dtype
        assert np.array_equal(got.view(np.uint8), expected.view(np.uint8))  # bits, so NaN and -0.0 count


@pytest.mark.parametrize("mu,sigma", [(np.zeros(2), 0.1 * np.ones(2)), (np.array([0.3, -0.7]), np.array([0.1, 0.37])),
                                      (np.full((2, 3), 0.2), 0.05 * np.ones((2, 3))),
                                      (np.zeros(1), np.array([0.1, 0.2, 0.3]))])  # shapes that broadcast
def test_draw_noise_gives_sb3s_normal_draws(mu, sigma):
    """draw_noise computes SB3's np.random.normal(μ, σ) from the standard normal stream: the same numbers."""
    from sb3_br.common.noise import draw_noise
    from sb3_br.common.rng import AgentRNG

    noise, rng, reference = NormalActionNoise(mu, sigma), AgentRNG(7), np.random.RandomState(7)
    for _ in range(2_000):
        expected = reference.normal(mu, sigma).astype(np.float32)
        got = draw_noise(noise, rng)
        assert got.dtype == expected.dtype and np.array_equal(got, expected)


@pytest.mark.parametrize("algo", ["br_td3", "maddpg", "itd3", "br_sac"])
@pytest.mark.parametrize("n_envs", [1, 4])
def test_batched_acting_gives_sample_action_numbers_to_float_rounding(algo, n_envs):
    """``batched=True``: one batched forward for the agents of one signature; the actions are SB3's to
    float rounding (not bit for bit), every random stream draws exactly the same numbers, and SAC
    (no plan) still acts through ``sample_action`` bit for bit."""
    team = _team(algo, n_envs, noise=True)
    twin = copy.deepcopy(team.agents)
    obs = {name: np.random.default_rng(1).normal(size=(n_envs, 14)).astype(np.float32) for name in team.agent_names}
    active = np.ones((n_envs, 3), dtype=bool)
    acting = TeamActing(team.agent_names, n_envs, batched=True)
    for _ in range(3):
        got = acting.actions(team.agents, obs, active)
        for i, name in enumerate(team.agent_names):
            expected = sample_action(twin[name], obs[name], active[:, i])
            assert got[name].dtype == np.float32 and got[name].shape == expected.shape, name
            if algo == "br_sac":
                assert np.array_equal(got[name], expected), name
            else:
                np.testing.assert_allclose(got[name], expected, rtol=0, atol=1e-6, err_msg=name)
    for name in team.agent_names:
        a, b = team.agents[name].team_rng, twin[name].team_rng
        assert np.array_equal(a.np_random.get_state()[1], b.np_random.get_state()[1])
        assert th.equal(a._th_state, b._th_state)
    stacked = acting._stacked.get(14)
    assert (stacked is not None and stacked[1] is not None) == (algo != "br_sac")  # one stack of the 3 actors


def test_batched_acting_follows_training_and_leaves_unlike_agents_to_the_exact_path():
    """The stack is written again after an in-place change of any parameter; agents whose layers differ
    act agent by agent, bit for bit."""
    team = _team("br_td3", 2, noise=False)
    acting = TeamActing(team.agent_names, 2, batched=True)
    obs = {name: np.full((2, 14), 0.3, np.float32) for name in team.agent_names}
    active = np.ones((2, 3), dtype=bool)
    before = acting.actions(team.agents, obs, active)["agent_2"]
    with th.no_grad():
        team.agents["agent_2"].actor.mu[-2].weight.mul_(-1.0)  # the last linear layer of one agent
    moved = acting.actions(team.agents, obs, active)["agent_2"]
    assert not np.allclose(before, moved)
    np.testing.assert_allclose(moved, sample_action(team.agents["agent_2"], obs["agent_2"], active[:, 2]), atol=1e-6)

    env = envs.make_vec("CooperativeCollection-v0", 2, n_agents=3)
    unlike = get_algo("br_td3")("MlpPolicy", env, seed=3, learning_starts=0, buffer_size=500,
                                policy_kwargs={"net_arch": [16, 16]},
                                agent_kwargs={"agent_1": {"policy_kwargs": {"net_arch": [8]}}})
    unlike.learn(4)
    acting = TeamActing(unlike.agent_names, 2, batched=True)
    twin = copy.deepcopy(unlike.agents)
    got = acting.actions(unlike.agents, obs, active)
    assert acting._stacked[14][1] is None  # two signatures: no stack
    for i, name in enumerate(unlike.agent_names):
        assert np.array_equal(got[name], sample_action(twin[name], obs[name], active[:, i])), name


def test_team_acting_batched_is_reproducible_saved_and_checked(tmp_path):
    """``acting="batched"`` trains: the same seed gives the same parameters; the
    option is saved, checked in one line and known to the zoo's schema."""
    from sb3_br.zoo.schema import validate_hyperparams
    from sb3_br.zoo.utils import ZooError

    def run(mode: str) -> object:
        env = envs.make_vec("CooperativeCollection-v0", 1, n_agents=3)
        team = get_algo("br_td3")("MlpPolicy", env, seed=5, learning_starts=20, buffer_size=500, batch_size=16,
                                  train_freq=10, gradient_steps=2, policy_kwargs={"net_arch": [16, 16]}, acting=mode)
        return team.learn(60)

    first, second = run("batched"), run("batched")
    for name in first.agent_names:
        for p, q in zip(first.agents[name].policy.parameters(), second.agents[name].policy.parameters()):
            assert th.equal(p, q), name
    assert first.acting == "batched"
    first.save(tmp_path / "team.zip")
    assert type(first).load(tmp_path / "team.zip").acting == "batched"
    with pytest.raises(ValueError, match=r"^acting must be one of \('exact', 'batched'\), got 'fast'\.$"):
        get_algo("br_td3")("MlpPolicy", envs.make_vec("CooperativeCollection-v0", 1, n_agents=3), acting="fast")
    validate_hyperparams({"acting": "batched"}, get_algo("br_td3"), "test")
    with pytest.raises(ZooError, match="'acting' must be one of"):
        validate_hyperparams({"acting": "fast"}, get_algo("br_td3"), "test")


@pytest.mark.parametrize("algo", ["br_td3", "maddpg", "itd3", "br_sac"])
def test_predict_gives_the_policys_numbers_bit_for_bit(algo):
    """``predict_normalized`` (what evaluation calls) runs TD3-style actors through their plan: the
    policy's own ``_predict`` numbers bit for bit, for one observation and for batches, with no draw
    from any stream; SAC still asks its policy."""
    team = _team(algo, 2, noise=False)
    rng = np.random.default_rng(4)
    for shape in [(14,), (1, 14), (50, 14)]:
        obs = {name: rng.normal(size=shape).astype(np.float32) for name in team.agent_names}
        for deterministic in (True, False):
            if algo == "br_sac" and not deterministic:
                continue  # sampled: the streams' draws are the team's business, compared elsewhere
            states = {name: team.agents[name].team_rng.np_random.get_state()[1].copy() for name in team.agent_names}
            got = team.predict_normalized(obs, deterministic=deterministic)
            for name in team.agent_names:
                learner = team.agents[name]
                with learner.team_rng.scope(numpy=False), th.no_grad():
                    want = learner.policy._predict(th.as_tensor(obs[name].reshape(-1, 14)), deterministic=deterministic)
                want = want.numpy().reshape(*shape[:-1], 2)
                assert got[name].shape == want.shape and got[name].dtype == want.dtype, name
                assert np.array_equal(got[name], want), (name, shape)
                assert np.array_equal(learner.team_rng.np_random.get_state()[1], states[name])
    if algo == "br_sac":
        return
    # The plan is what answers: the policy's own _predict is not called (but is, once the actor is
    # hooked or _predict overridden on the instance, which a plan would skip).
    obs = {name: rng.normal(size=(3, 14)).astype(np.float32) for name in team.agent_names}
    policy = team.agents["agent_0"].policy
    calls = []
    forward = policy.actor.forward
    policy.actor.forward = lambda o: calls.append(1) or forward(o)  # what the policy path would call
    team.predict_normalized(obs, deterministic=True)
    assert calls == []
    del policy.actor.forward
    handle = policy.actor.register_forward_hook(lambda module, args, out: out * 0.0)
    assert not team.predict_normalized(obs, deterministic=True)["agent_0"].any()  # the hook ran
    handle.remove()
    policy._predict = lambda o, deterministic=False: th.ones(len(o), 2)
    assert (team.predict_normalized(obs, deterministic=True)["agent_0"] == 1.0).all()


def test_a_deep_copy_of_a_team_acts_and_predicts_with_its_own_weights():
    """A plan reads the parameters of the actor it was built from: a deep copy of the team (its cached
    plans copied with it) must not act or predict with the original's weights."""
    for batched in (False, True):
        team = _team("br_td3", 2, noise=False)
        obs = {name: np.full((2, 14), 0.2, np.float32) for name in team.agent_names}
        active = np.ones((2, 3), dtype=bool)
        team.predict_normalized(obs, deterministic=True)
        team._acting = TeamActing(team.agent_names, 2, batched=batched)
        team._acting.actions(team.agents, obs, active)
        twin = copy.deepcopy(team)
        with th.no_grad():
            for p in twin.agents["agent_0"].actor.parameters():
                p.mul_(-1.0)
        want = sample_action(twin.agents["agent_0"], obs["agent_0"], active[:, 0])
        np.testing.assert_allclose(twin._acting.actions(twin.agents, obs, active)["agent_0"], want, atol=1e-6)
        assert np.array_equal(twin.predict_normalized(obs, deterministic=True)["agent_0"], want)
        assert not np.allclose(team.predict_normalized(obs, deterministic=True)["agent_0"], want)


def test_batched_stack_follows_loads_replacements_and_new_shapes():
    """The stack is written again after load_state_dict and after a parameter is replaced by a new one
    or given new storage; a layer of another shape is acted agent by agent, then stacked anew."""
    team = _team("br_td3", 2, noise=False)
    acting = TeamActing(team.agent_names, 2, batched=True)
    obs = {name: np.random.default_rng(5).normal(size=(2, 14)).astype(np.float32) for name in team.agent_names}
    active = np.ones((2, 3), dtype=bool)
    learner = team.agents["agent_1"]

    def check() -> None:
        got = acting.actions(team.agents, obs, active)
        for i, name in enumerate(team.agent_names):
            want = sample_action(team.agents[name], obs[name], active[:, i])
            np.testing.assert_allclose(got[name], want, rtol=0, atol=1e-6, err_msg=name)

    check()
    learner.actor.load_state_dict({k: v * 0.5 for k, v in learner.actor.state_dict().items()})
    check()
    first = learner.actor.mu[0]
    first.weight = th.nn.Parameter(first.weight.detach() * -1.0)  # a new Parameter object
    check()
    first.bias.data = first.bias.detach() + 1.0  # new storage under the same Parameter
    check()
    for name in team.agent_names:  # every agent's first layer widened: one signature again, another stack
        layer = team.agents[name].actor.mu[0]
        layer.weight = th.nn.Parameter(th.randn(24, 14) * 0.1)
        layer.bias = th.nn.Parameter(th.zeros(24))
        team.agents[name].actor.mu[2].weight = th.nn.Parameter(th.randn(16, 24) * 0.1)
    check()  # this step agent by agent (the stack no longer fits)
    check()  # then the new stack
    assert acting._stacked[14][1] is not None and acting._stacked[14][1].weights[0].shape == (3, 24, 14)


@pytest.mark.parametrize(("k", "n", "width"), [(2, 3, 14), (3, 1, 5), (1, 7, 9)])
def test_every_agents_input_row_starts_on_its_own_boundary(k, n, width):
    """The step's input rows start on 64-byte boundaries, as arrays of their own do: on some CPUs a
    matrix product's last bits depend on where its input lies (test above, 3 worlds of 14 numbers)."""
    from sb3_br.common.acting import ALIGNMENT, _aligned_rows

    rows = _aligned_rows(k, n, width)
    assert rows.shape == (k, n, width) and rows.dtype == np.float32 and not rows.any()
    tensor = th.from_numpy(rows)
    for i in range(k):
        assert rows[i].flags["C_CONTIGUOUS"] and rows[i].ctypes.data % ALIGNMENT == 0
        assert tensor[i].is_contiguous() and tensor[i].data_ptr() % ALIGNMENT == 0
    rows[0] = 1.0
    assert not rows[1:].any()  # padding keeps the rows apart
