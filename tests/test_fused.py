"""The fused networks and the cheaper gradient step (docs/algorithms.md, "Cost of a gradient step")
compute the same maths: on fixed batches the fused and the separate paths give the same targets,
losses and updated parameters (float tolerance) for br-TD3 (dyadic / nature), br-SAC (dyadic /
nature), MADDPG and MASAC; br-TD3's one-backward actor/best-response step gives the parameters of
the two-pass step; and the ablation switches (use_native_critic, use_best_response) do what
docs/algorithms.md says."""

from __future__ import annotations

import copy

import numpy as np
import pytest
import torch as th
from br_helpers import capture_actor_gradient
from gymnasium import spaces
from stable_baselines3.common.logger import configure
from stable_baselines3.common.policies import ContinuousCritic
from stable_baselines3.common.type_aliases import ReplayBufferSamples
from stable_baselines3.common.utils import polyak_update
from team_helpers import TINY, make_env, save_load_round_trip
from torch.nn import functional as F

from sb3_br import BRSAC, BRTD3, ISAC, ITD3, MADDPG, MASAC
from sb3_br.br_sac import BRSACLearner
from sb3_br.br_td3 import BRTD3Learner
from sb3_br.common.agent_view import AgentSpaceEnv
from sb3_br.common.ensemble import EnsembleBestResponse, EnsembleContinuousCritic, load_into_separate
from sb3_br.common.layout import AgentLayout
from sb3_br.common.updates import LossLog, polyak_update_all, target_pairs
from sb3_br.zoo.schema import algo_parameters

pytestmark = pytest.mark.usefixtures("one_torch_thread")

OBS_DIM, BATCH = 6, 32
ACTION_DIMS = (2, 3, 2)  # agent 1 acts in 3 dimensions: the dyadic heads have different sizes
ATOL = 1e-5  # float summation order (batched matmul, fused Adam) is all that differs


def make_learner(cls: type, fused: bool, br_mode: str = "dyadic", **kwargs):
    """Agent 0 of a 3-agent team, with a silent logger (a team would give it one)."""
    obs_space = spaces.Box(-np.inf, np.inf, (OBS_DIM,), np.float32)
    env = AgentSpaceEnv(obs_space, spaces.Box(-1.0, 1.0, (ACTION_DIMS[0],), np.float32), 1, "agent_0")
    policy_kwargs = {"fused": fused, "net_arch": [16, 16]}
    learner = cls("MlpPolicy", env, layout=AgentLayout(ACTION_DIMS, 0), br_mode=br_mode, seed=0,
                  learning_starts=0, batch_size=BATCH, policy_kwargs=policy_kwargs, **kwargs)
    learner.set_logger(configure(None, []))
    return learner


def fixed_batch(seed: int = 1, n_agents: int = 3) -> ReplayBufferSamples:
    """A batch of (s_i, a, r, d, s_i'), the same for every learner it is fed to."""
    gen = th.Generator().manual_seed(seed)
    return ReplayBufferSamples(
        observations=th.randn(BATCH, OBS_DIM, generator=gen),
        actions=th.rand(BATCH, sum(ACTION_DIMS), generator=gen) * 2 - 1,
        next_observations=th.randn(BATCH, OBS_DIM, generator=gen),
        dones=(th.rand(BATCH, 1, generator=gen) < 0.2).float(),
        rewards=th.randn(BATCH, n_agents, generator=gen),
    )


def feed(learner, batches: list[ReplayBufferSamples]) -> None:
    """The learner's buffer hands out ``batches`` in turn instead of sampling."""
    queue = list(batches)
    learner.replay_buffer.sample = lambda batch_size, env=None: queue.pop(0)
    # Without their rows (None), stored next actions are unknown: the targets fall back (next_others).
    learner.replay_buffer.sample_indexed = lambda batch_size, env=None: (queue.pop(0), None)


def train_on(learner, batches: list[ReplayBufferSamples], seed: int = 7) -> dict[str, float]:
    """``len(batches)`` gradient steps, torch's global generator seeded first; the logged losses."""
    feed(learner, batches)
    th.manual_seed(seed)
    learner.train(gradient_steps=len(batches), batch_size=BATCH)
    return {k: v for k, v in learner.logger.name_to_value.items() if k != "train/n_updates"}


def separate_state(policy, like) -> dict[str, th.Tensor]:
    """``policy``'s numbers in the layout of the separate-network policy ``like`` (a state_dict)."""
    state = {}
    for name, module in policy.named_children():
        if isinstance(module, (EnsembleContinuousCritic, EnsembleBestResponse)):
            module_state = copy.deepcopy(getattr(like, name))
            load_into_separate(module_state, module)
            module = module_state
        state.update({f"{name}.{key}": value for key, value in module.state_dict().items()})
    return state


def assert_same_state(fused_policy, separate_policy, atol: float = ATOL) -> None:
    mapped, expected = separate_state(fused_policy, separate_policy), separate_policy.state_dict()
    assert mapped.keys() == expected.keys()
    for key in expected:
        th.testing.assert_close(mapped[key], expected[key], atol=atol, rtol=1e-5, msg=lambda m, k=key: f"{k}: {m}")


# --------------------------------------------------------------------------- fused == separate
@pytest.mark.parametrize("br_mode", ["dyadic", "nature"])
@pytest.mark.parametrize("cls", [BRTD3Learner, BRSACLearner])
def test_br_fused_and_separate_paths_agree(cls, br_mode):
    fused, separate = make_learner(cls, True, br_mode), make_learner(cls, False, br_mode)
    assert isinstance(fused.critic, EnsembleContinuousCritic) and isinstance(fused.br, EnsembleBestResponse)
    assert not isinstance(separate.critic, EnsembleContinuousCritic)
    assert fused.critic.optimizer.defaults["fused"] and not separate.critic.optimizer.defaults.get("fused")
    assert_same_state(fused.policy, separate.policy, atol=0)  # same seed: the very same initial numbers

    # Targets (Eqs. 14-16) on one batch, with the same target-noise / sampling draws.
    data = fixed_batch()
    extra = (th.tensor(0.2),) if cls is BRSACLearner else ()
    outputs = []
    for learner in (fused, separate):
        th.manual_seed(3)
        outputs.append(learner.compute_targets(data, *extra))
    for a, b in zip(*outputs):
        th.testing.assert_close(a, b, atol=ATOL, rtol=1e-5)

    # Three gradient steps (br-TD3: the second has the delayed actor/br/target updates).
    batches = [fixed_batch(seed) for seed in (1, 2, 3)]
    losses = [train_on(learner, copy.deepcopy(batches)) for learner in (fused, separate)]
    assert losses[0].keys() == losses[1].keys() >= {"train/critic_loss", "train/native_critic_loss",
                                                     "train/actor_loss", "train/br_loss", "train/cost_mean"}
    for key in losses[1]:
        assert losses[0][key] == pytest.approx(losses[1][key], rel=1e-5, abs=ATOL), key
    assert_same_state(fused.policy, separate.policy)
    # The step moved the parameters (the comparison above is not of two untouched copies).
    untouched = make_learner(cls, False, br_mode)
    assert not th.allclose(separate.policy.state_dict()["br.heads.0.0.weight"],
                           untouched.policy.state_dict()["br.heads.0.0.weight"])


@pytest.mark.parametrize("team_cls", [MADDPG, MASAC])
def test_centralized_fused_and_separate_paths_agree(team_cls):
    teams = []
    for fused in (True, False):
        env = make_env("single", n_agents=3)
        team = team_cls("MlpPolicy", env, seed=0, policy_kwargs={"fused": fused, "net_arch": [16, 16]},
                        **{**TINY, "learning_starts": 10_000})
        team.learn(60)  # collection only: the same buffers (same seed, same initial actors)
        teams.append(team)
    fused, separate = teams
    for name in fused.agent_names:
        assert isinstance(fused.agents[name].critic, EnsembleContinuousCritic)
        assert_same_state(fused.agents[name].policy, separate.agents[name].policy, atol=0)
        np.testing.assert_array_equal(fused.agents[name].replay_buffer.actions, separate.agents[name].replay_buffer.actions)
    # Targets on one batch, then three steps each (the same index and sampling streams).
    batch = [team._centralized_batch(np.arange(16), np.zeros(16, dtype=int)) for team in teams]
    for name in fused.agent_names:
        th.manual_seed(5)
        y_fused = fused.agents[name].compute_targets(batch[0])
        th.manual_seed(5)
        th.testing.assert_close(y_fused, separate.agents[name].compute_targets(batch[1]), atol=ATOL, rtol=1e-5)
    for team in teams:
        team.train_agents(3)
    for name in fused.agent_names:
        assert_same_state(fused.agents[name].policy, separate.agents[name].policy)
        logged = [team.agents[name].logger.name_to_value for team in teams]
        for key in ("train/critic_loss", "train/actor_loss"):
            assert logged[0][key] == pytest.approx(logged[1][key], rel=1e-5, abs=ATOL), (name, key)


# --------------------------------------------------------------------------- one backward == two passes
def two_pass_step(learner, data: ReplayBufferSamples) -> None:
    """The br-TD3 step as first written: each critic its own backward, then the actor's backward
    and step, then the best response's own forward, backward and step, then SB3's polyak_update."""
    policy = learner.policy
    obs, own = data.observations, policy.own_action(data.actions)
    y_int, y_nat, _ = learner.compute_targets(data)
    critic_loss = sum(F.mse_loss(q, y_int) for q in learner.critic(obs, data.actions))
    native_loss = sum(F.mse_loss(q, y_nat) for q in learner.native_critic(obs, own))
    for net, loss in ((learner.critic, critic_loss), (learner.native_critic, native_loss)):
        net.optimizer.zero_grad()
        loss.backward()
        net.optimizer.step()
    act = learner.actor(obs)
    q_int = learner.critic.q1_forward(obs, policy.joint_action(act, learner.br(obs, act)))
    actor_loss = -(q_int - learner.native_critic.q1_forward(obs, act)).mean()
    learner.actor.optimizer.zero_grad()
    actor_loss.backward()
    learner.actor.optimizer.step()
    act = act.detach()
    br_loss = -learner.critic.q1_forward(obs, policy.joint_action(act, learner.br(obs, act))).mean()
    learner.br.optimizer.zero_grad()
    br_loss.backward()
    learner.br.optimizer.step()
    for net, target in ((learner.critic, learner.critic_target), (learner.native_critic, learner.native_critic_target),
                        (learner.actor, learner.actor_target), (learner.br, learner.br_target)):
        polyak_update(net.parameters(), target.parameters(), learner.tau)


@pytest.mark.parametrize("fused", [True, False])
def test_one_backward_actor_and_br_step_equals_two_passes(fused):
    learner = make_learner(BRTD3Learner, fused, policy_delay=1)
    reference = copy.deepcopy(learner)
    batches = [fixed_batch(seed) for seed in (1, 2)]
    train_on(learner, copy.deepcopy(batches))
    th.manual_seed(7)
    for data in copy.deepcopy(batches):
        two_pass_step(reference, data)
    for key, value in reference.policy.state_dict().items():
        # The very same numbers: the br gradient of the actor loss is the br loss's, bit for bit.
        assert th.equal(learner.policy.state_dict()[key], value), key


def test_polyak_update_all_is_sb3s_polyak_update_bit_for_bit():
    gen = th.Generator().manual_seed(0)
    nets = [th.nn.Linear(5, 3), th.nn.Linear(3, 1)]
    targets = copy.deepcopy(nets)
    for p in (p for net in targets for p in net.parameters()):
        p.data.normal_(generator=gen)
    expected = copy.deepcopy(targets)
    for net, target in zip(nets, expected):
        polyak_update(net.parameters(), target.parameters(), 0.01)
    polyak_update_all(*target_pairs(*zip(nets, targets)), 0.01)
    for a, b in zip(targets, expected):
        for p, q in zip(a.parameters(), b.parameters()):
            assert th.equal(p, q)
    with pytest.raises(ValueError, match="different parameters"):
        target_pairs((nets[0], nets[1]))


def test_loss_log_means_match_sb3s_item_means():
    log = LossLog()
    values = [th.tensor(0.1), th.tensor([0.7]), th.tensor(2.5)]  # 0-dim and SAC's (1,)-shaped α alike
    for v in values:
        log.add("loss", v)
    assert log.means() == {"loss": float(np.mean([v.item() for v in values]))}


# --------------------------------------------------------------------------- ablations
@pytest.mark.parametrize("fused", [True, False])
def test_without_native_critic_the_actor_maximizes_q_int_alone(fused):
    learner = make_learner(BRTD3Learner, fused, use_native_critic=False, policy_delay=1)
    policy = learner.policy
    assert policy.native_critic is None and policy.native_critic_target is None
    assert learner.native_critic is None
    records = capture_actor_gradient(learner)
    data = fixed_batch()
    losses = train_on(learner, [copy.deepcopy(data)])
    assert "train/native_critic_loss" not in losses and "train/actor_loss" in losses
    at_step = records[0]["policy"]  # the networks as the actor's gradient saw them
    act = at_step.actor(data.observations)
    q_int = at_step.critic.q1_forward(data.observations, at_step.joint_action(act, at_step.br(data.observations, act)))
    expected = th.autograd.grad(-q_int.mean(), list(at_step.actor.parameters()))
    for got, want in zip(records[0]["grads"], expected):
        th.testing.assert_close(got, want, atol=1e-6, rtol=1e-5)
    assert losses["train/actor_loss"] == pytest.approx(-q_int.mean().item(), rel=1e-5)


@pytest.mark.parametrize("fused", [True, False])
def test_without_best_response_the_joint_action_takes_the_batchs_a_minus_i(fused):
    learner = make_learner(BRTD3Learner, fused, use_best_response=False, policy_delay=1, target_policy_noise=0.0)
    policy = learner.policy
    assert policy.br is None and policy.br_target is None and learner.br is None
    data = fixed_batch()
    stored_others = data.actions[:, ACTION_DIMS[0]:]  # agent 0: a_-i is everything after its slice
    # Critic target: a_-i' is the stored a_-i (docs/algorithms.md, "Ablations").
    y_int, _, _ = learner.compute_targets(data)
    with th.no_grad():
        next_own = learner.actor_target(data.next_observations)
        next_q = th.cat(learner.critic_target(data.next_observations, th.cat([next_own, stored_others], 1)), 1)
        expected_y = data.rewards[:, :1] + (1 - data.dones) * learner.gamma * next_q.min(1, keepdim=True)[0]
    th.testing.assert_close(y_int, expected_y)
    # Actor loss: -(Q_int(s, (ã_i, stored a_-i)) - Q_nat(s, ã_i)), and its gradient.
    records = capture_actor_gradient(learner)
    losses = train_on(learner, [copy.deepcopy(data)])
    assert "train/br_loss" not in losses
    at_step = records[0]["policy"]
    obs = data.observations
    act = at_step.actor(obs)
    q_int = at_step.critic.q1_forward(obs, th.cat([act, stored_others], 1))
    loss = -(q_int - at_step.native_critic.q1_forward(obs, act)).mean()
    for got, want in zip(records[0]["grads"], th.autograd.grad(loss, list(at_step.actor.parameters()))):
        th.testing.assert_close(got, want, atol=1e-6, rtol=1e-5)
    assert losses["train/actor_loss"] == pytest.approx(loss.item(), rel=1e-5)
    # The stored a_-i matters: other stored actions give another loss.
    other = data._replace(actions=th.cat([data.actions[:, :2], -stored_others], 1))
    assert train_on(copy.deepcopy(learner), [other])["train/actor_loss"] != pytest.approx(losses["train/actor_loss"])


@pytest.mark.parametrize("team_cls", [BRTD3, BRSAC])
def test_ablated_teams_learn_save_and_load(team_cls, tmp_path):
    team = team_cls("MlpPolicy", make_env("single"), seed=0, use_native_critic=False, use_best_response=False, **TINY)
    team.learn(60)
    for learner in team.agents.values():
        assert learner.native_critic is None and learner.br is None and learner._n_updates > 0
    loaded = save_load_round_trip(team, tmp_path, "actor")
    assert all(learner.br is None and learner.native_critic is None for learner in loaded.agents.values())


def test_zoo_schema_takes_the_ablation_switches():
    for algo in (BRTD3, BRSAC):
        checks = algo_parameters(algo)
        for key in ("use_native_critic", "use_best_response"):
            assert checks[key](False) is None and checks[key]("no") is not None


def test_fused_is_the_default_of_the_br_and_centralized_teams_only():
    for team_cls in (BRTD3, BRSAC, MADDPG, MASAC):
        learner = team_cls("MlpPolicy", make_env("single"), seed=0, **TINY).agents["agent_0"]
        assert learner.policy.fused and isinstance(learner.critic, EnsembleContinuousCritic), team_cls.__name__
    for team_cls in (ITD3, ISAC):  # the unmodified SB3 baselines
        learner = team_cls("MlpPolicy", make_env("single"), seed=0, **TINY).agents["agent_0"]
        assert type(learner.critic) is ContinuousCritic and not learner.critic.optimizer.defaults.get("fused")
