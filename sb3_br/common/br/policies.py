"""What br-TD3 and br-SAC policies add to SB3's: the joint task critic, the native cost critic,
the best-response networks (Eqs. 15-18; ``docs/algorithms.md``), on the agent's layout.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.policies import ContinuousCritic
from stable_baselines3.common.torch_layers import create_mlp
from stable_baselines3.common.type_aliases import Schedule
from torch import nn

from sb3_br.common.ensemble import EnsembleBestResponse, EnsembleContinuousCritic
from sb3_br.common.layout import AgentLayout
from sb3_br.common.updates import fused_adam_kwargs

BR_MODES = ("dyadic", "nature")


def best_response_heads(mode: str, other_action_dims: Sequence[int]) -> list[int]:
    """Output size of each best-response network: one of ``sum_j d_j`` (``nature``, Eq. 17) or
    ``d_j`` per other agent (``dyadic``, Eq. 18); the one place ``br_mode`` is checked."""
    if mode not in BR_MODES:
        raise ValueError(f"br_mode must be one of {BR_MODES}, got {mode!r}.")
    if not other_action_dims:
        raise ValueError("A best-response model needs at least one other agent (n_agents >= 2).")
    return [int(sum(other_action_dims))] if mode == "nature" else [int(d) for d in other_action_dims]


class BestResponse(nn.Module):
    """Agent i's model of the others, ``π_br : (s_i, a_i) -> a_-i`` (deterministic, tanh).

    ``mode="nature"`` (Eq. 17): one network whose output is the whole ``a_-i``.
    ``mode="dyadic"`` (Eq. 18): one network ``π_br^j : (s_i, a_i) -> a_j`` per other agent j,
    their outputs concatenated in agent order. :class:`~sb3_br.common.ensemble.EnsembleBestResponse`
    computes the same function with the heads fused (the policies' ``fused=True``).

    :param obs_dim: flat size of the agent's observation
    :param own_action_dim: size of ``a_i``
    :param other_action_dims: sizes of ``a_j`` for j != i, in agent order
    :param mode: ``"dyadic"`` or ``"nature"``
    :param net_arch: hidden layer sizes of each network
    :param activation_fn: hidden activation
    """

    def __init__(
        self,
        obs_dim: int,
        own_action_dim: int,
        other_action_dims: Sequence[int],
        mode: str,
        net_arch: Sequence[int],
        activation_fn: type[nn.Module] = nn.ReLU,
    ) -> None:
        super().__init__()
        out_dims = best_response_heads(mode, other_action_dims)
        self.mode = mode
        in_dim = obs_dim + own_action_dim
        self.heads = nn.ModuleList(
            nn.Sequential(*create_mlp(in_dim, d, list(net_arch), activation_fn, squash_output=True)) for d in out_dims
        )

    def forward(self, obs: th.Tensor, own_action: th.Tensor) -> th.Tensor:
        """Predicted ``a_-i``, shape (batch, sum_{j != i} d_j), agent order."""
        x = th.cat([obs.flatten(1), own_action], dim=1)
        return th.cat([head(x) for head in self.heads], dim=1)


class OpponentCritics(nn.ModuleList):
    """Agent i's critics ``Q_j^(i)(s_i, a)`` of its general-sum opponents' rewards (§6.1), one twin
    critic per opponent j, agent order (``docs/algorithms.md``, "Competitive and mixed teams")."""

    def set_training_mode(self, mode: bool) -> None:
        """Train/eval mode of every critic."""
        for critic in self:
            critic.set_training_mode(mode)  # type: ignore[operator]


def insert_own_action(own: th.Tensor, others: th.Tensor, own_offset: int) -> th.Tensor:
    """Joint action ``(a_0 … a_{N-1})`` from ``a_i`` and ``a_-i`` (both in agent order)."""
    return th.cat([others[:, :own_offset], own, others[:, own_offset:]], dim=1)


class BRPolicyMixin:
    """Extra networks of a br-AC policy, mixed into SB3's ``TD3Policy`` / ``SACPolicy``.

    The host's ``critic`` becomes the task critic ``Q_int`` over the joint action (``make_critic``
    is overridden); this mixin adds the native cost critic ``Q_nat`` over the own action, the
    best-response model, their targets and optimizers.

    :param layout: the agent's place in the team (the learner fills it in)
    :param br_mode: ``"dyadic"`` (Eq. 18) or ``"nature"`` (Eq. 17)
    :param br_net_arch: hidden layers of each best-response network (default: the critics')
    :param fused: twin critics and best-response heads as one batched matmul per layer
        (:mod:`sb3_br.common.ensemble`, same functions and same initial numbers per seed) and a
        fused Adam; ``False`` builds SB3's separate networks. The learners' ``default_kwargs``
        turn it on; ``False`` here is the layout of files saved before the fused networks existed.
    :param use_native_critic: build the native cost critic (the learner's ablation switch)
    :param use_best_response: build the best response (the learner's ablation switch)
    :param opponent_critics: number of general-sum opponents, one critic ``Q_j^(i)(s_i, a)`` of each
        one's reward (§6.1; the learner fills it in from its teams)
    """

    observation_space: spaces.Space
    action_space: spaces.Box
    critic_kwargs: dict[str, Any]
    optimizer_class: type[th.optim.Optimizer]
    optimizer_kwargs: dict[str, Any]
    device: th.device
    native_critic: ContinuousCritic | None
    native_critic_target: ContinuousCritic | None
    br: nn.Module | None
    br_target: nn.Module | None
    opponent_critic: OpponentCritics | None
    opponent_critic_target: OpponentCritics | None

    def __init__(
        self,
        *args: Any,
        layout: AgentLayout | None = None,
        br_mode: str = "dyadic",
        br_net_arch: Sequence[int] | None = None,
        fused: bool = False,
        use_native_critic: bool = True,
        use_best_response: bool = True,
        opponent_critics: int = 0,
        **kwargs: Any,
    ) -> None:
        # The layout is set before the host's __init__, which builds the networks and needs it.
        if layout is None:
            raise ValueError("A br-AC policy needs layout=AgentLayout(...): every agent's action size and its index.")
        self.layout = layout
        self.br_mode = br_mode
        self.br_net_arch = list(br_net_arch) if br_net_arch is not None else None
        self.fused = bool(fused)
        self.use_native_critic = bool(use_native_critic)
        self.use_best_response = bool(use_best_response)
        self.opponent_critics = int(opponent_critics)
        best_response_heads(br_mode, layout.other_action_dims)  # a bad br_mode fails before anything is built
        if self.fused:
            kwargs["optimizer_kwargs"] = fused_adam_kwargs(
                kwargs.get("optimizer_class", th.optim.Adam), kwargs.get("optimizer_kwargs")
            )
        super().__init__(*args, **kwargs)  # type: ignore[call-arg]

    def _build(self, lr_schedule: Schedule) -> None:
        super()._build(lr_schedule)  # type: ignore[misc]
        self._build_br(lr_schedule)

    def _get_constructor_parameters(self) -> dict[str, Any]:
        return {**super()._get_constructor_parameters(), **self._br_constructor_parameters()}  # type: ignore[misc]

    def set_training_mode(self, mode: bool) -> None:
        """Train/eval mode of every network that learns (targets stay in eval)."""
        super().set_training_mode(mode)  # type: ignore[misc]
        if self.native_critic is not None:
            self.native_critic.set_training_mode(mode)
        if self.br is not None:
            self.br.train(mode)
        if self.opponent_critic is not None:
            self.opponent_critic.set_training_mode(mode)

    @property
    def joint_action_space(self) -> spaces.Box:
        """Box(-1, 1) over the joint action (what the task critic reads)."""
        return spaces.Box(-1.0, 1.0, shape=(self.layout.joint_dim,), dtype=np.float32)

    def _critic(self, action_space: spaces.Box, features_extractor: Any) -> ContinuousCritic:
        """A twin critic over ``(s_i, action)``: fused or SB3's, as ``fused`` says."""
        kwargs = self._update_features_extractor(  # type: ignore[attr-defined]
            {**self.critic_kwargs, "action_space": action_space}, features_extractor
        )
        critic_class = EnsembleContinuousCritic if self.fused else ContinuousCritic
        return critic_class(**kwargs).to(self.device)

    def make_critic(self, features_extractor: Any = None) -> ContinuousCritic:
        """Task critic ``Q_int(s_i, a)`` over the joint action (Eq. 16), twin."""
        return self._critic(self.joint_action_space, features_extractor)

    def make_native_critic(self) -> ContinuousCritic:
        """Native cost critic ``Q_nat(s_i, a_i)`` over the own action (Eq. 15), twin."""
        return self._critic(self.action_space, None)

    def make_best_response(self) -> nn.Module:
        """The best-response model of the other agents (Eq. 17 or 18): fused heads or one
        network per head, as ``fused`` says (same function, same initial numbers)."""
        arch = self.br_net_arch if self.br_net_arch is not None else self.critic_kwargs["net_arch"]
        obs_dim, own_dim = int(np.prod(self.observation_space.shape)), self.layout.own_dim
        activation = self.critic_kwargs["activation_fn"]
        if self.fused:
            heads = best_response_heads(self.br_mode, self.layout.other_action_dims)
            return EnsembleBestResponse(obs_dim, own_dim, heads, arch, activation).to(self.device)
        return BestResponse(obs_dim, own_dim, self.layout.other_action_dims, self.br_mode, arch, activation).to(self.device)

    def make_opponent_critics(self) -> OpponentCritics:
        """The general-sum opponents' critics ``Q_j^(i)(s_i, a)`` over the joint action, twin each (§6.1)."""
        return OpponentCritics(self._critic(self.joint_action_space, None) for _ in range(self.opponent_critics))

    def _build_br(self, lr_schedule: Schedule) -> None:
        """Native critic, best response (each unless switched off), the opponents' critics (with
        general-sum opponents), their targets (equal at start) and optimizers."""
        self.native_critic = self.native_critic_target = None
        self.br = self.br_target = None
        self.opponent_critic = self.opponent_critic_target = None
        if self.use_native_critic:
            self.native_critic = self.make_native_critic()
            self.native_critic_target = self.make_native_critic()
            self.native_critic_target.load_state_dict(self.native_critic.state_dict())
            self.native_critic.optimizer = self.optimizer_class(
                self.native_critic.parameters(), lr=lr_schedule(1), **self.optimizer_kwargs
            )
            self.native_critic_target.set_training_mode(False)
        if self.use_best_response:
            self.br = self.make_best_response()
            self.br_target = self.make_best_response()
            self.br_target.load_state_dict(self.br.state_dict())
            self.br.optimizer = self.optimizer_class(self.br.parameters(), lr=lr_schedule(1), **self.optimizer_kwargs)
            self.br_target.train(False)
        # Built last: the other networks draw the very initial numbers they draw without opponents.
        if self.opponent_critics > 0:
            self.opponent_critic = self.make_opponent_critics()
            self.opponent_critic_target = self.make_opponent_critics()
            self.opponent_critic_target.load_state_dict(self.opponent_critic.state_dict())
            self.opponent_critic.optimizer = self.optimizer_class(  # type: ignore[assignment]
                self.opponent_critic.parameters(), lr=lr_schedule(1), **self.optimizer_kwargs
            )
            self.opponent_critic_target.set_training_mode(False)

    def joint_action(self, own: th.Tensor, others: th.Tensor) -> th.Tensor:
        """Joint action from this agent's action and the (predicted) others', agent order."""
        return insert_own_action(own, others, self.layout.own_offset)

    def own_action(self, joint: th.Tensor) -> th.Tensor:
        """This agent's slice ``a_i`` of a joint action."""
        return joint[:, self.layout.own_slice]

    def others_action(self, joint: th.Tensor) -> th.Tensor:
        """The others' part ``a_-i`` of a joint action, agent order."""
        own = self.layout.own_slice
        return th.cat([joint[:, : own.start], joint[:, own.stop :]], dim=1)

    def _br_constructor_parameters(self) -> dict[str, Any]:
        return {
            "layout": self.layout,
            "br_mode": self.br_mode,
            "br_net_arch": self.br_net_arch,
            "fused": self.fused,
            "use_native_critic": self.use_native_critic,
            "use_best_response": self.use_best_response,
            "opponent_critics": self.opponent_critics,
        }
