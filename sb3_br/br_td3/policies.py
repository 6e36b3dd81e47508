"""Policies of br-TD3: SB3's TD3 policy plus the br-AC networks."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import torch as th
from gymnasium import spaces
from stable_baselines3.common.type_aliases import Schedule
from stable_baselines3.td3.policies import TD3Policy

from sb3_br.common.br_policy import DEFAULT_NET_ARCH, BRPolicyMixin


class BRTD3Policy(BRPolicyMixin, TD3Policy):
    """br-TD3 policy of agent i: deterministic actor ``π_i``, task critic ``Q_int`` over the joint
    action, native cost critic ``Q_nat`` over ``a_i``, best response ``π_br``, and all targets.

    :param observation_space: agent i's observation space
    :param action_space: agent i's (normalized) action space
    :param lr_schedule: learning rate schedule of every optimizer
    :param action_dims: action size of every agent, agent order
    :param agent_index: i
    :param br_mode: ``"dyadic"`` (Eq. 18) or ``"nature"`` (Eq. 17)
    :param br_net_arch: hidden layers of the best response (default: the critics')
    :param net_arch: hidden layers (default (64, 64), Table A3); other arguments as ``TD3Policy``
    """

    def __init__(
        self,
        observation_space: spaces.Space,
        action_space: spaces.Box,
        lr_schedule: Schedule,
        net_arch: list[int] | dict[str, list[int]] | None = None,
        *args: Any,
        action_dims: Sequence[int] | None = None,
        agent_index: int = 0,
        br_mode: str = "dyadic",
        br_net_arch: Sequence[int] | None = None,
        **kwargs: Any,
    ) -> None:
        self._init_br_layout(action_dims, agent_index, br_mode, br_net_arch)
        net_arch = list(DEFAULT_NET_ARCH) if net_arch is None else net_arch
        super().__init__(observation_space, action_space, lr_schedule, net_arch, *args, **kwargs)

    def _build(self, lr_schedule: Schedule) -> None:
        super()._build(lr_schedule)
        self._build_br(lr_schedule)

    def _get_constructor_parameters(self) -> dict[str, Any]:
        return {**super()._get_constructor_parameters(), **self._br_constructor_parameters()}

    def set_training_mode(self, mode: bool) -> None:
        """Train/eval mode of every network that learns (targets stay in eval)."""
        super().set_training_mode(mode)
        self._set_br_training_mode(mode)

    def predict_others(self, obs: th.Tensor, own_action: th.Tensor) -> th.Tensor:
        """What agent i expects the others to do: ``π_br(s_i, a_i)``."""
        return self.br(obs, own_action)


MlpPolicy = BRTD3Policy
