"""Fused ensembles (``sb3_br.common.ensemble``) against SB3's separate networks: same init
distribution (same numbers from the same seed), same outputs, gradients and Adam steps, and a
drop-in for ``ContinuousCritic`` inside SB3's own TD3 / SAC."""

from __future__ import annotations

import io
import math

import gymnasium as gym
import numpy as np
import pytest
import torch as th
import torch.nn.functional as F
from gymnasium import spaces
from stable_baselines3 import SAC, TD3
from stable_baselines3.common.policies import ContinuousCritic
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor, FlattenExtractor
from stable_baselines3.common.utils import polyak_update
from stable_baselines3.sac.policies import SACPolicy
from stable_baselines3.td3.policies import TD3Policy
from torch import nn

from sb3_br.common.br.policies import BestResponse
from sb3_br.common.ensemble import (
    EnsembleBestResponse,
    EnsembleContinuousCritic,
    EnsembleLinear,
    EnsembleMLP,
    load_from_separate,
    load_into_separate,
)

pytestmark = pytest.mark.usefixtures("one_torch_thread")

OBS, ACT, BATCH = 7, 3, 64
OBS_SPACE = spaces.Box(-1.0, 1.0, (OBS,), np.float32)
ACT_SPACE = spaces.Box(-1.0, 1.0, (ACT,), np.float32)


def make_pair(
    net_arch: list[int] | None = None, n_critics: int = 2, seed: int = 0, **kwargs: object
) -> tuple[ContinuousCritic, EnsembleContinuousCritic]:
    """A ContinuousCritic and an EnsembleContinuousCritic holding its weights (the latter built
    from another seed, so equality comes from the copy)."""
    net_arch = [16, 16] if net_arch is None else net_arch
    th.manual_seed(seed)
    sep = ContinuousCritic(
        OBS_SPACE, ACT_SPACE, net_arch, FlattenExtractor(OBS_SPACE), OBS, n_critics=n_critics, **kwargs
    )
    th.manual_seed(seed + 1)
    ens = EnsembleContinuousCritic(
        OBS_SPACE, ACT_SPACE, net_arch, FlattenExtractor(OBS_SPACE), OBS, n_critics=n_critics, **kwargs
    )
    load_from_separate(ens, sep)
    return sep, ens


def batch(seed: int = 1) -> tuple[th.Tensor, th.Tensor, th.Tensor]:
    """Random observations, actions in [-1, 1] and regression targets."""
    gen = th.Generator().manual_seed(seed)
    return (
        th.randn(BATCH, OBS, generator=gen),
        th.rand(BATCH, ACT, generator=gen) * 2 - 1,
        th.randn(BATCH, 1, generator=gen),
    )


def twin_loss(qs: tuple[th.Tensor, ...], target: th.Tensor) -> th.Tensor:
    """TD3 / SAC critic loss: the sum of every twin's MSE to the target."""
    return sum(F.mse_loss(q, target) for q in qs)  # type: ignore[return-value]


def assert_critics_equal(sep: ContinuousCritic, ens: EnsembleContinuousCritic, atol: float = 1e-6) -> None:
    """Every parameter of ``ens``, copied into a fresh ContinuousCritic, equals ``sep``'s."""
    net_arch = [m.out_features for m in sep.q_networks[0] if isinstance(m, nn.Linear)][:-1]
    th.manual_seed(123)
    obs_space = sep.observation_space
    back = ContinuousCritic(
        obs_space, sep.action_space, net_arch, FlattenExtractor(obs_space), sep.features_extractor.features_dim, n_critics=sep.n_critics
    )
    load_into_separate(back, ens)
    for (name, a), b in zip(sep.named_parameters(), back.parameters()):
        th.testing.assert_close(b, a, atol=atol, rtol=0, msg=f"parameter {name}")


def test_ensemble_linear_shapes_and_members() -> None:
    layer = EnsembleLinear(3, 5, 4)
    assert layer.weight.shape == (3, 5, 4) and layer.bias.shape == (3, 1, 4)
    x = th.randn(8, 5)
    y = layer(x)
    assert y.shape == (3, 8, 4)
    per_member = th.randn(3, 8, 5)
    y3 = layer(per_member)
    for k in range(3):
        expected = x @ layer.weight[k] + layer.bias[k]
        th.testing.assert_close(y[k], expected, atol=1e-6, rtol=0)
        th.testing.assert_close(layer.forward_member(x, k), expected, atol=1e-6, rtol=0)
        th.testing.assert_close(y3[k], per_member[k] @ layer.weight[k] + layer.bias[k], atol=1e-6, rtol=0)
    with pytest.raises(ValueError, match="input must be"):
        layer(th.randn(2, 8, 5))


def test_init_distribution_is_nn_linear() -> None:
    th.manual_seed(0)
    n, fan_in, fan_out = 3, 400, 300
    layer = EnsembleLinear(n, fan_in, fan_out)
    bound = 1.0 / math.sqrt(fan_in)
    for k in range(n):
        w = layer.weight[k].detach()
        assert w.abs().max() <= bound and w.abs().max() > 0.99 * bound
        # U(-b, b): mean 0, variance b^2 / 3; 120,000 draws put both well inside these bands.
        assert abs(w.mean().item()) < 0.01 * bound
        assert w.var().item() == pytest.approx(bound**2 / 3, rel=0.02)
        # Members are independent draws, not copies.
        assert not th.equal(w, layer.weight[(k + 1) % n])
    b = layer.bias.detach()
    assert b.abs().max() <= bound and b.var().item() == pytest.approx(bound**2 / 3, rel=0.15)


@pytest.mark.parametrize("net_arch", [[16, 16], []])
def test_same_seed_gives_the_numbers_of_continuous_critic(net_arch: list[int]) -> None:
    th.manual_seed(7)
    sep = ContinuousCritic(OBS_SPACE, ACT_SPACE, net_arch, FlattenExtractor(OBS_SPACE), OBS, n_critics=3)
    th.manual_seed(7)
    ens = EnsembleContinuousCritic(OBS_SPACE, ACT_SPACE, net_arch, FlattenExtractor(OBS_SPACE), OBS, n_critics=3)
    for k, q_net in enumerate(sep.q_networks):
        for lin, ens_lin in zip([m for m in q_net if isinstance(m, nn.Linear)], ens.qf.linears):
            assert th.equal(ens_lin.weight[k], lin.weight.T) and th.equal(ens_lin.bias[k, 0], lin.bias)


@pytest.mark.parametrize(("net_arch", "n_critics"), [([16, 16], 2), ([8], 3), ([], 1)])
def test_forward_and_q1_forward_equal_continuous_critic(net_arch: list[int], n_critics: int) -> None:
    sep, ens = make_pair(net_arch, n_critics)
    obs, actions, _ = batch()
    out_sep, out_ens = sep(obs, actions), ens(obs, actions)
    assert isinstance(out_ens, tuple) and len(out_ens) == n_critics
    for a, b in zip(out_sep, out_ens):
        assert b.shape == (BATCH, 1)
        th.testing.assert_close(b, a, atol=1e-6, rtol=0)
    th.testing.assert_close(ens.q1_forward(obs, actions), sep.q1_forward(obs, actions), atol=1e-6, rtol=0)


def test_q1_forward_computes_twin_0_only() -> None:
    _, ens = make_pair()
    with th.no_grad():
        for layer in ens.qf.linears:
            layer.weight[1] = float("nan")
    obs, actions, _ = batch()
    assert th.isfinite(ens.q1_forward(obs, actions)).all()
    q0, q1 = ens(obs, actions)
    assert th.isfinite(q0).all() and th.isnan(q1).all()


def test_gradients_equal() -> None:
    sep, ens = make_pair()
    obs, actions, target = batch()
    twin_loss(sep(obs, actions), target).backward()
    twin_loss(ens(obs, actions), target).backward()
    for k, q_net in enumerate(sep.q_networks):
        for lin, ens_lin in zip([m for m in q_net if isinstance(m, nn.Linear)], ens.qf.linears):
            th.testing.assert_close(ens_lin.weight.grad[k], lin.weight.grad.T, atol=1e-6, rtol=0)
            th.testing.assert_close(ens_lin.bias.grad[k, 0], lin.bias.grad, atol=1e-6, rtol=0)
    # TD3's actor loss: the gradient reaching the actions through twin 0.
    a_sep, a_ens = actions.clone().requires_grad_(), actions.clone().requires_grad_()
    sep.q1_forward(obs, a_sep).mean().backward()
    ens.q1_forward(obs, a_ens).mean().backward()
    th.testing.assert_close(a_ens.grad, a_sep.grad, atol=1e-7, rtol=0)


def test_adam_step_gives_the_same_parameters() -> None:
    sep, ens = make_pair()
    opt_sep, opt_ens = th.optim.Adam(sep.parameters(), lr=1e-3), th.optim.Adam(ens.parameters(), lr=1e-3)
    obs, actions, target = batch()
    for model, opt in ((sep, opt_sep), (ens, opt_ens)):
        for _ in range(3):
            loss = twin_loss(model(obs, actions), target)
            opt.zero_grad()
            loss.backward()
            opt.step()
    assert_critics_equal(sep, ens)
    # The step moved the weights: equality is not just the copy made before it.
    th.manual_seed(0)
    untrained = ContinuousCritic(OBS_SPACE, ACT_SPACE, [16, 16], FlattenExtractor(OBS_SPACE), OBS)
    assert not th.allclose(untrained.qf0[0].weight, sep.qf0[0].weight)


def test_state_dict_round_trip() -> None:
    _, ens = make_pair()
    buffer = io.BytesIO()
    th.save(ens.state_dict(), buffer)
    buffer.seek(0)
    th.manual_seed(99)
    other = EnsembleContinuousCritic(OBS_SPACE, ACT_SPACE, [16, 16], FlattenExtractor(OBS_SPACE), OBS)
    obs, actions, _ = batch()
    assert not th.allclose(other(obs, actions)[0], ens(obs, actions)[0])
    other.load_state_dict(th.load(buffer))
    for a, b in zip(ens(obs, actions), other(obs, actions)):
        assert th.equal(a, b)
    assert ens.state_dict()["qf.0.weight"].shape == (2, OBS + ACT, 16)


def test_polyak_update() -> None:
    _, ens = make_pair(seed=0)
    _, target = make_pair(seed=5)
    before = [p.detach().clone() for p in target.parameters()]
    polyak_update(ens.parameters(), target.parameters(), 0.25)
    for p, t, t0 in zip(ens.parameters(), target.parameters(), before):
        th.testing.assert_close(t, 0.25 * p + 0.75 * t0, atol=1e-7, rtol=0)


class LinearExtractor(BaseFeaturesExtractor):
    """A features extractor with weights, to see whether the critic loss trains it."""

    def __init__(self, observation_space: spaces.Box, features_dim: int = 5) -> None:
        super().__init__(observation_space, features_dim)
        self.linear = nn.Linear(int(observation_space.shape[0]), features_dim)

    def forward(self, observations: th.Tensor) -> th.Tensor:
        return th.tanh(self.linear(observations))


@pytest.mark.parametrize("share", [True, False])
def test_share_features_extractor_matches(share: bool) -> None:
    th.manual_seed(0)
    sep = ContinuousCritic(OBS_SPACE, ACT_SPACE, [16], LinearExtractor(OBS_SPACE), 5, share_features_extractor=share)
    ens = EnsembleContinuousCritic(
        OBS_SPACE, ACT_SPACE, [16], LinearExtractor(OBS_SPACE), 5, share_features_extractor=share
    )
    load_from_separate(ens, sep)
    assert th.equal(ens.features_extractor.linear.weight, sep.features_extractor.linear.weight)
    obs, actions, target = batch()
    for a, b in zip(sep(obs, actions), ens(obs, actions)):
        th.testing.assert_close(b, a, atol=1e-6, rtol=0)
    twin_loss(sep(obs, actions), target).backward()
    twin_loss(ens(obs, actions), target).backward()
    g_sep, g_ens = sep.features_extractor.linear.weight.grad, ens.features_extractor.linear.weight.grad
    if share:  # trained by the actor loss only
        assert g_sep is None and g_ens is None
    else:
        assert g_ens is not None and g_ens.abs().sum() > 0
        th.testing.assert_close(g_ens, g_sep, atol=1e-6, rtol=0)
    # q1_forward never trains the extractor.
    ens.features_extractor.zero_grad(set_to_none=True)
    ens.q1_forward(obs, actions).sum().backward()
    assert ens.features_extractor.linear.weight.grad is None


@pytest.mark.parametrize("other_dims", [[2, 2], [2, 3, 1]])
def test_best_response_equals_dyadic_best_response(other_dims: list[int]) -> None:
    obs_dim, own = 6, 2
    th.manual_seed(3)
    sep = BestResponse(obs_dim, own, other_dims, "dyadic", [16, 16])
    th.manual_seed(3)
    ens = EnsembleBestResponse(obs_dim, own, other_dims, [16, 16])
    gen = th.Generator().manual_seed(4)
    obs, own_action = th.randn(BATCH, 2, 3, generator=gen), th.rand(BATCH, own, generator=gen) * 2 - 1
    # Same seed, same numbers: no copy needed.
    th.testing.assert_close(ens(obs, own_action), sep(obs, own_action), atol=1e-6, rtol=0)
    th.manual_seed(11)
    ens = EnsembleBestResponse(obs_dim, own, other_dims, [16, 16])
    load_from_separate(ens, sep)
    target = th.rand(BATCH, sum(other_dims), generator=gen) * 2 - 1
    a_sep, a_ens = own_action.clone().requires_grad_(), own_action.clone().requires_grad_()
    out_sep, out_ens = sep(obs, a_sep), ens(obs, a_ens)
    assert out_ens.shape == (BATCH, sum(other_dims))
    th.testing.assert_close(out_ens, out_sep, atol=1e-6, rtol=0)
    F.mse_loss(out_sep, target).backward()
    F.mse_loss(out_ens, target).backward()
    th.testing.assert_close(a_ens.grad, a_sep.grad, atol=1e-7, rtol=0)
    for k, head in enumerate(sep.heads):
        for lin, ens_lin in zip([m for m in head if isinstance(m, nn.Linear)], ens.heads.linears):
            width = lin.out_features
            th.testing.assert_close(ens_lin.weight.grad[k, :, :width], lin.weight.grad.T, atol=1e-6, rtol=0)
            th.testing.assert_close(ens_lin.bias.grad[k, 0, :width], lin.bias.grad, atol=1e-6, rtol=0)
            assert (ens_lin.weight.grad[k, :, width:] == 0).all()


def test_best_response_adam_steps_keep_padding_zero_and_round_trip() -> None:
    other_dims = [2, 3, 1]
    th.manual_seed(0)
    sep = BestResponse(5, 2, other_dims, "dyadic", [8])
    ens = EnsembleBestResponse(5, 2, other_dims, [8])
    load_from_separate(ens, sep)
    gen = th.Generator().manual_seed(1)
    obs, own, target = th.randn(32, 5, generator=gen), th.rand(32, 2, generator=gen), th.rand(32, 6, generator=gen)
    for model in (sep, ens):
        opt = th.optim.Adam(model.parameters(), lr=1e-2)
        for _ in range(3):
            opt.zero_grad()
            F.mse_loss(model(obs, own), target).backward()
            opt.step()
    last = ens.heads.linears[-1]
    assert (last.weight[0, :, 2:] == 0).all() and (last.weight[2, :, 1:] == 0).all() and (last.bias[0, 0, 2:] == 0).all()
    th.manual_seed(9)
    back = BestResponse(5, 2, other_dims, "dyadic", [8])
    load_into_separate(back, ens)
    for a, b in zip(sep.parameters(), back.parameters()):
        th.testing.assert_close(b, a, atol=1e-6, rtol=0)


def test_nature_best_response_is_the_one_head_ensemble() -> None:
    th.manual_seed(2)
    sep = BestResponse(4, 1, [2, 3], "nature", [8])
    th.manual_seed(2)
    ens = EnsembleBestResponse(4, 1, [5], [8])
    obs, own = th.randn(10, 4), th.rand(10, 1)
    th.testing.assert_close(ens(obs, own), sep(obs, own), atol=1e-6, rtol=0)


def test_bad_input_raises() -> None:
    sep, _ = make_pair([16, 16])
    wrong_arch = EnsembleContinuousCritic(OBS_SPACE, ACT_SPACE, [16, 8], FlattenExtractor(OBS_SPACE), OBS)
    with pytest.raises(ValueError, match="Member 0, layer 1"):
        load_from_separate(wrong_arch, sep)
    three = EnsembleContinuousCritic(OBS_SPACE, ACT_SPACE, [16, 16], FlattenExtractor(OBS_SPACE), OBS, n_critics=3)
    with pytest.raises(ValueError, match="Expected 3 separate networks"):
        load_from_separate(three, sep)
    with pytest.raises(ValueError, match="Cannot pair"):
        load_from_separate(EnsembleBestResponse(OBS, ACT, [2, 2], [16, 16]), sep)
    with pytest.raises(ValueError, match="has parameters"):
        EnsembleMLP(2, 4, 1, [8], nn.PReLU)
    with pytest.raises(ValueError, match="2 output sizes"):
        EnsembleMLP(2, 4, [1, 2, 3], [8])
    with pytest.raises(ValueError, match="at least one other agent"):
        EnsembleBestResponse(4, 1, [], [8])


class FusedTD3Policy(TD3Policy):
    """TD3's policy with the fused critic: exactly the swap a ``fused=True`` policy makes."""

    def make_critic(self, features_extractor: BaseFeaturesExtractor | None = None) -> EnsembleContinuousCritic:  # type: ignore[override]
        kwargs = self._update_features_extractor(self.critic_kwargs, features_extractor)
        return EnsembleContinuousCritic(**kwargs).to(self.device)


class FusedSACPolicy(SACPolicy):
    """SAC's policy with the fused critic."""

    def make_critic(self, features_extractor: BaseFeaturesExtractor | None = None) -> EnsembleContinuousCritic:  # type: ignore[override]
        kwargs = self._update_features_extractor(self.critic_kwargs, features_extractor)
        return EnsembleContinuousCritic(**kwargs).to(self.device)


@pytest.mark.parametrize(
    ("algo", "separate", "fused"), [(TD3, TD3Policy, FusedTD3Policy), (SAC, SACPolicy, FusedSACPolicy)]
)
def test_sb3_trains_the_fused_critic_like_the_separate_one(
    algo: type[TD3] | type[SAC], separate: type[TD3Policy], fused: type[TD3Policy]
) -> None:
    """Same seed: same initial networks, same data, and after SB3's own training loop (critic,
    actor, polyak target updates) the same parameters, up to float error."""
    models = []
    for policy in (separate, fused):
        env = gym.make("Pendulum-v1")
        model = algo(
            policy,
            env,
            learning_starts=40,
            batch_size=32,
            train_freq=1,
            gradient_steps=1,
            seed=0,
            policy_kwargs={"net_arch": [16, 16]},
            device="cpu",
        )
        model.learn(60)
        models.append(model)
    sep_model, fused_model = models
    assert isinstance(fused_model.critic, EnsembleContinuousCritic)
    assert fused_model.critic.optimizer is not None and fused_model._n_updates == sep_model._n_updates == 20
    pairs = ((sep_model.critic, fused_model.critic), (sep_model.critic_target, fused_model.critic_target))
    for sep_critic, ens_critic in pairs:
        assert_critics_equal(sep_critic, ens_critic)
    for a, b in zip(sep_model.actor.parameters(), fused_model.actor.parameters()):
        th.testing.assert_close(b, a, atol=1e-6, rtol=0)
