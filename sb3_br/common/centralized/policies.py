"""Policies of the centralized family (MADDPG, MASAC): decentralized actors, centralized critics."""

from __future__ import annotations

from typing import Any

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.policies import ContinuousCritic
from stable_baselines3.common.torch_layers import FlattenExtractor

from sb3_br.common.ensemble import EnsembleContinuousCritic
from sb3_br.common.layout import AgentLayout
from sb3_br.common.updates import fused_adam_kwargs


class CentralizedCriticMixin:
    """Mixed into SB3's ``TD3Policy`` / ``SACPolicy``: the actor keeps the agent's own observation
    space, the critic (and its target) read ``[s_0, …, s_{N-1}, a_0, …, a_{N-1}]``.

    :param layout: the agent's place in the team with every agent's flat observation size
        (``obs_dims``; the learner fills it in)
    :param fused: the critic's twins as one batched matmul per layer
        (:class:`~sb3_br.common.ensemble.EnsembleContinuousCritic`, same function and same initial
        numbers per seed) and a fused Adam; ``False`` builds SB3's ``ContinuousCritic``. The
        learners' ``default_kwargs`` turn it on; ``False`` here is the layout of files saved
        before the fused critic existed.
    """

    critic_kwargs: dict[str, Any]
    device: th.device

    def __init__(
        self,
        *args: Any,
        layout: AgentLayout | None = None,
        fused: bool = False,
        **kwargs: Any,
    ) -> None:
        if layout is None or layout.obs_dims is None:
            raise ValueError(
                "A centralized critic needs layout=AgentLayout(...) with obs_dims: every agent's action and "
                f"flat observation size, got {layout}."
            )
        if kwargs.get("share_features_extractor"):
            raise ValueError("The critic reads every agent's observation, the actor only its own: they cannot share features.")
        self.layout = layout
        self.fused = bool(fused)
        if self.fused:
            kwargs["optimizer_kwargs"] = fused_adam_kwargs(
                kwargs.get("optimizer_class", th.optim.Adam), kwargs.get("optimizer_kwargs")
            )
        super().__init__(*args, **kwargs)  # type: ignore[call-arg]

    @property
    def joint_observation_space(self) -> spaces.Box:
        """Box over every agent's flat observation, concatenated (what the critic reads as "obs")."""
        return spaces.Box(-np.inf, np.inf, shape=(self.layout.joint_obs_dim,), dtype=np.float32)

    @property
    def joint_action_space(self) -> spaces.Box:
        """Box(-1, 1) over the joint action."""
        return spaces.Box(-1.0, 1.0, shape=(self.layout.joint_dim,), dtype=np.float32)

    def make_critic(self, features_extractor: Any = None) -> ContinuousCritic:
        """Centralized critic ``Q_i(s_0 … s_{N-1}, a)``: its own flatten extractor on the joint observation."""
        space = self.joint_observation_space
        kwargs = {
            **self.critic_kwargs,
            "observation_space": space,
            "action_space": self.joint_action_space,
            "features_extractor": FlattenExtractor(space),
            "features_dim": int(space.shape[0]),
        }
        critic_class = EnsembleContinuousCritic if self.fused else ContinuousCritic
        return critic_class(**kwargs).to(self.device)

    def with_own_action(self, joint_action: th.Tensor, own_action: th.Tensor) -> th.Tensor:
        """``joint_action`` with agent i's slice replaced by ``own_action`` (the others' stay)."""
        own = self.layout.own_slice
        return th.cat([joint_action[:, : own.start], own_action, joint_action[:, own.stop :]], dim=1)

    def _get_constructor_parameters(self) -> dict[str, Any]:
        data = super()._get_constructor_parameters()  # type: ignore[misc]
        data.update(layout=self.layout, fused=self.fused)
        return data
