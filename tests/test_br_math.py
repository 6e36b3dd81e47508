"""The maths of one br-AC gradient step (Eqs. 14-18, docs/algorithms.md), checked on hand-made numbers."""

from __future__ import annotations

import numpy as np
import pytest
import torch as th
from gymnasium import spaces
from stable_baselines3.common.logger import configure
from stable_baselines3.common.type_aliases import ReplayBufferSamples

from sb3_br.br_sac import BRSACLearner
from sb3_br.br_td3 import BRTD3Learner
from sb3_br.common.agent_view import AgentSpaceEnv
from sb3_br.common.br.learner import cost_estimate
from sb3_br.common.br.policies import BestResponse, insert_own_action
from sb3_br.common.ensemble import EnsembleBestResponse, EnsembleContinuousCritic, member_sizes
from sb3_br.common.layout import AgentLayout

OBS_DIM = 6


def make_learner(cls: type, n_agents: int = 3, agent_index: int = 1, br_mode: str = "dyadic", **kwargs):
    obs_space = spaces.Box(-np.inf, np.inf, (OBS_DIM,), np.float32)
    act_space = spaces.Box(-1.0, 1.0, (2,), np.float32)
    env = AgentSpaceEnv(obs_space, act_space, 1, f"agent_{agent_index}")
    learner = cls(
        "MlpPolicy", env, layout=AgentLayout((2,) * n_agents, agent_index), br_mode=br_mode,
        learning_starts=0, batch_size=8, seed=0, **kwargs,
    )
    learner.set_logger(configure(None, []))  # a team gives each learner its logger; here, a silent one
    return learner


def fill_buffer(learner, n: int = 64, seed: int = 0) -> None:
    rng = np.random.default_rng(seed)
    joint_dim = learner.layout.joint_dim
    n_agents = learner.layout.n_agents
    for _ in range(n):
        learner.replay_buffer.add(
            rng.normal(size=(1, OBS_DIM)).astype(np.float32),
            rng.normal(size=(1, OBS_DIM)).astype(np.float32),
            rng.uniform(-1, 1, size=(1, joint_dim)).astype(np.float32),
            rng.normal(size=(1, n_agents)).astype(np.float32),
            np.array([False]),
            [{"TimeLimit.truncated": False}],
        )


def batch(n_agents: int = 3, rewards: list[list[float]] | None = None, done: float = 0.0) -> ReplayBufferSamples:
    rewards_t = th.tensor(rewards if rewards is not None else [[-1.0, -2.0, -3.0]], dtype=th.float32)
    b = rewards_t.shape[0]
    return ReplayBufferSamples(
        observations=th.zeros(b, OBS_DIM),
        actions=th.zeros(b, 2 * n_agents),
        next_observations=th.ones(b, OBS_DIM),
        dones=th.full((b, 1), done),
        rewards=rewards_t,
    )


class ConstantTwins(th.nn.Module):
    """Stand-in critic returning fixed twin values, to see which twin a target takes."""

    def __init__(self, *values: float) -> None:
        super().__init__()
        self.values = values

    def forward(self, obs: th.Tensor, action: th.Tensor) -> tuple[th.Tensor, ...]:
        return tuple(th.full((obs.shape[0], 1), v) for v in self.values)


# --------------------------------------------------------------------------- Eq. 14
def test_cost_estimate_on_hand_made_rewards():
    # mean of (-1, -2, -3) is -2. Agent 0 does better than the mean: gap -2 - (-1) = -1.
    # Agent 2 does worse: gap -2 - (-3) = +1. Agent 1 sits on the mean: gap 0.
    r = th.tensor([[-1.0, -2.0, -3.0], [0.0, 0.0, -3.0]])
    assert cost_estimate(r, 0, "max").flatten().tolist() == [0.0, 0.0]  # max(-1, 0), max(-1, 0)
    assert cost_estimate(r, 2, "max").flatten().tolist() == [1.0, 2.0]  # max(1, 0), max(-1 - (-3), 0)
    assert cost_estimate(r, 1, "max").flatten().tolist() == [0.0, 0.0]  # max(0, 0), max(-1 - 0, 0)
    assert cost_estimate(r, 0, "paper_min").flatten().tolist() == [-1.0, -1.0]  # Eq. 14 as printed
    assert cost_estimate(r, 2, "paper_min").flatten().tolist() == [0.0, -0.0]
    with pytest.raises(ValueError, match="cost_estimate"):
        cost_estimate(r, 0, "median")


# --------------------------------------------------------------------------- Eqs. 15, 16
@pytest.mark.parametrize("cls", [BRTD3Learner, BRSACLearner])
def test_native_target_takes_max_and_task_target_min(cls):
    learner = make_learner(cls, agent_index=2, gamma=0.5)
    learner.native_critic_target = ConstantTwins(1.0, 3.0)
    learner.critic_target = ConstantTwins(2.0, 5.0)
    data = batch(rewards=[[-1.0, -2.0, -3.0]])
    args = (data, th.tensor(0.0)) if cls is BRSACLearner else (data,)
    y_int, y_nat, cost = learner.compute_targets(*args)
    # Agent 2: cost max(-2 - (-3), 0) = 1; y_nat = 1 + 0.5 * max(1, 3) = 2.5
    assert cost.item() == pytest.approx(1.0)
    assert y_nat.item() == pytest.approx(2.5)
    # y_int = r_2 + 0.5 * min(2, 5) = -3 + 1 = -2 (no entropy with α = 0)
    assert y_int.item() == pytest.approx(-2.0)
    # A terminal transition does not bootstrap either critic.
    y_int_d, y_nat_d, _ = learner.compute_targets(batch(done=1.0), *args[1:])
    assert y_int_d.item() == pytest.approx(-3.0) and y_nat_d.item() == pytest.approx(1.0)


def test_entropy_term_only_in_br_sac_task_target():
    learner = make_learner(BRSACLearner, agent_index=0, gamma=0.5)
    learner.native_critic_target = ConstantTwins(1.0, 3.0)
    learner.critic_target = ConstantTwins(2.0, 5.0)
    log_prob = th.tensor([-0.7])
    learner.actor.action_log_prob = lambda obs: (th.zeros(obs.shape[0], 2), log_prob.expand(obs.shape[0]))
    data = batch()
    y_int0, y_nat0, _ = learner.compute_targets(data, th.tensor(0.0))
    y_int1, y_nat1, _ = learner.compute_targets(data, th.tensor(0.2))
    # Eq. 16: y_int gains -γ α log π = -0.5 * 0.2 * (-0.7) = +0.07; Eq. 15 has no entropy term.
    assert (y_int1 - y_int0).item() == pytest.approx(0.07, abs=1e-6)
    assert y_nat1.item() == pytest.approx(y_nat0.item())
    # br-TD3's target has no entropy argument at all.
    td3 = make_learner(BRTD3Learner, agent_index=0)
    with pytest.raises(TypeError):
        td3.compute_targets(data, th.tensor(0.2))


# --------------------------------------------------------------------------- who steps what
def _param_groups(learner) -> dict[str, list[th.Tensor]]:
    p = learner.policy
    return {
        "actor": list(p.actor.parameters()),
        "critic": list(p.critic.parameters()),
        "native_critic": list(p.native_critic.parameters()),
        "br": list(p.br.parameters()),
    }


@pytest.mark.parametrize("cls", [BRTD3Learner, BRSACLearner])
def test_each_optimizer_step_changes_only_its_network(cls):
    learner = make_learner(cls, policy_delay=1) if cls is BRTD3Learner else make_learner(cls)
    fill_buffer(learner)
    groups = _param_groups(learner)
    seen: list[str] = []

    def watch(name: str) -> None:
        optimizer = getattr(learner.policy, name).optimizer
        original_step = optimizer.step

        def step(*args, **kwargs):
            before = {g: [t.detach().clone() for t in ps] for g, ps in groups.items()}
            out = original_step(*args, **kwargs)
            for g, ps in groups.items():
                changed = any(not th.equal(a, b) for a, b in zip(before[g], ps))
                assert changed == (g == name), f"{name} step changed {g}: {changed}"
            seen.append(name)
            return out

        optimizer.step = step

    for name in groups:
        watch(name)
    learner.train(gradient_steps=2, batch_size=8)
    assert sorted(set(seen)) == sorted(groups)  # every network was stepped, each alone


def test_actor_gradient_flows_through_best_response_input():
    """The leader anticipates the response: ∂Q/∂a_i includes the path through π_br(s_i, a_i)."""
    learner = make_learner(BRTD3Learner, agent_index=0)
    policy = learner.policy
    obs = th.randn(4, OBS_DIM)
    act = policy.actor(obs)
    loss_with = policy.critic.q1_forward(obs, policy.joint_action(act, policy.br(obs, act))).sum()
    g_with = th.autograd.grad(loss_with, list(policy.actor.parameters()))
    act = policy.actor(obs)
    loss_without = policy.critic.q1_forward(obs, policy.joint_action(act, policy.br(obs, act.detach()))).sum()
    g_without = th.autograd.grad(loss_without, list(policy.actor.parameters()))
    assert any(not th.allclose(a, b) for a, b in zip(g_with, g_without))


# --------------------------------------------------------------------------- shapes
@pytest.mark.parametrize("fused", [True, False])
@pytest.mark.parametrize("n_agents", [2, 3, 4])
@pytest.mark.parametrize("br_mode", ["dyadic", "nature"])
@pytest.mark.parametrize("cls", [BRTD3Learner, BRSACLearner])
def test_dyadic_and_nature_shapes(cls, br_mode, n_agents, fused):
    learner = make_learner(cls, n_agents=n_agents, agent_index=n_agents - 1, br_mode=br_mode, policy_kwargs={"fused": fused})
    policy = learner.policy
    assert isinstance(policy.br, EnsembleBestResponse) == fused
    assert isinstance(policy.critic, EnsembleContinuousCritic) == fused
    if br_mode == "dyadic":  # Eq. 18: N-1 networks (s_i, a_i) -> a_j
        assert member_sizes(policy.br) == [(OBS_DIM + 2, 2)] * (n_agents - 1)
    else:  # Eq. 17: one network (s_i, a_i) -> a_-i
        assert member_sizes(policy.br) == [(OBS_DIM + 2, 2 * (n_agents - 1))]
    out = policy.br(th.zeros(5, OBS_DIM), th.zeros(5, 2))
    assert out.shape == (5, 2 * (n_agents - 1))
    assert out.abs().max() <= 1.0  # deterministic tanh output
    # Task critic over (s_i, joint a), native critic over (s_i, a_i), twins each.
    assert member_sizes(policy.critic) == [(OBS_DIM + 2 * n_agents, 1)] * 2
    assert member_sizes(policy.native_critic) == [(OBS_DIM + 2, 1)] * 2


def test_best_response_heads_of_different_sizes():
    """Dyadic heads follow each other agent's action size, fused or not, with the same function."""
    obs_space = spaces.Box(-np.inf, np.inf, (OBS_DIM,), np.float32)
    learners = []
    for fused in (True, False):
        env = AgentSpaceEnv(obs_space, spaces.Box(-1.0, 1.0, (2,), np.float32), 1, "agent_1")
        learner = BRTD3Learner(
            "MlpPolicy", env, layout=AgentLayout((3, 2, 1), 1), seed=0, policy_kwargs={"fused": fused}
        )
        learners.append(learner)
        assert member_sizes(learner.policy.br) == [(OBS_DIM + 2, 3), (OBS_DIM + 2, 1)]
        assert member_sizes(learner.policy.critic) == [(OBS_DIM + 6, 1)] * 2
    obs, own = th.randn(7, OBS_DIM), th.rand(7, 2) * 2 - 1
    fused_out, separate_out = (learner.policy.br(obs, own) for learner in learners)
    assert fused_out.shape == (7, 4)
    th.testing.assert_close(fused_out, separate_out, atol=1e-6, rtol=0)  # same seed: same initial numbers


def test_joint_action_puts_own_action_in_agent_order():
    own = th.tensor([[10.0, 11.0]])
    others = th.tensor([[0.0, 1.0, 4.0, 5.0]])  # agents 0 and 2
    assert insert_own_action(own, others, 2).tolist() == [[0.0, 1.0, 10.0, 11.0, 4.0, 5.0]]
    learner = make_learner(BRTD3Learner, agent_index=1)
    joint = learner.policy.joint_action(own, others)
    assert th.equal(learner.policy.own_action(joint), own)


def test_bad_br_arguments_are_clear():
    with pytest.raises(ValueError, match="br_mode"):
        make_learner(BRTD3Learner, br_mode="triadic")
    with pytest.raises(ValueError, match="cost_estimate"):
        make_learner(BRTD3Learner, cost_estimate="avg")
    with pytest.raises(ValueError, match="at least 2 agents"):
        make_learner(BRSACLearner, n_agents=1, agent_index=0)
    with pytest.raises(ValueError, match="at least one other agent"):
        BestResponse(4, 2, [], "dyadic", [8])


def test_br_sac_entropy_starts_at_0_2_with_target_minus_d():
    learner = make_learner(BRSACLearner)
    assert th.exp(learner.log_ent_coef).item() == pytest.approx(0.2)
    assert learner.target_entropy == -2.0
