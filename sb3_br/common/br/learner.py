"""What br-TD3 and br-SAC learners and teams share: the agent layout, the joint buffer, saving."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from sb3_br.common.agent_view import add_transition
from sb3_br.common.br.buffers import JointReplayBuffer
from sb3_br.common.br.policies import BR_MODES, COST_ESTIMATES
from sb3_br.common.team import TeamAlgorithm


class BRLearnerMixin:
    """Mixed into SB3's ``TD3``/``SAC``: agent i's layout in the team, its buffer ``D_i`` of
    ``(s_i, a, r, done, timeout, s_i')``, aliases and save lists of the extra networks.

    :param action_dims: action size of every agent, agent order
    :param agent_index: this agent's index i
    :param br_mode: ``"dyadic"`` (N-1 networks, Eq. 18) or ``"nature"`` (one network, Eq. 17)
    :param cost_estimate: ``"max"`` (``max(mean r - r_i, 0)``, default) or ``"paper_min"`` (Eq. 14 as printed)
    """

    def __init__(
        self,
        policy: Any,
        env: Any,
        *args: Any,
        action_dims: Sequence[int] = (),
        agent_index: int = 0,
        br_mode: str = "dyadic",
        cost_estimate: str = "max",
        _init_setup_model: bool = True,
        **kwargs: Any,
    ) -> None:
        if br_mode not in BR_MODES:
            raise ValueError(f"br_mode must be one of {BR_MODES}, got {br_mode!r}.")
        if cost_estimate not in COST_ESTIMATES:
            raise ValueError(f"cost_estimate must be one of {COST_ESTIMATES}, got {cost_estimate!r}.")
        if kwargs.get("n_steps", 1) != 1:
            raise ValueError("br-AC uses one-step targets (Eqs. 15-16); n_steps must be 1.")
        super().__init__(policy, env, *args, _init_setup_model=False, **kwargs)  # type: ignore[call-arg]
        self.action_dims = [int(d) for d in action_dims]
        self.agent_index = int(agent_index)
        self.br_mode = br_mode
        self.cost_estimate = cost_estimate
        if _init_setup_model:
            self._setup_model()

    def _setup_model(self) -> None:
        if len(self.action_dims) < 2:
            raise ValueError(f"br-AC needs a team of at least 2 agents, got action_dims={self.action_dims}.")
        layout = {"action_dims": self.action_dims, "agent_index": self.agent_index}
        self.replay_buffer_class = JointReplayBuffer
        self.replay_buffer_kwargs = {**self.replay_buffer_kwargs, **layout}
        self.policy_kwargs = {**self.policy_kwargs, **layout, "br_mode": self.br_mode}
        super()._setup_model()  # type: ignore[misc]

    def _create_aliases(self) -> None:
        super()._create_aliases()  # type: ignore[misc]
        self.native_critic = self.policy.native_critic
        self.native_critic_target = self.policy.native_critic_target
        self.br = self.policy.br
        self.br_target = self.policy.br_target

    def store_team_transition(
        self,
        obs: np.ndarray,
        next_obs: np.ndarray,
        joint_action: np.ndarray,
        joint_reward: np.ndarray,
        terminated: np.ndarray,
        truncated: np.ndarray,
    ) -> None:
        """Store ``(s_i, a, r, done, timeout, s_i')``: own observations, joint action and reward."""
        add_transition(self.replay_buffer, obs, next_obs, joint_action, joint_reward, terminated, truncated)  # type: ignore[attr-defined]

    def _record_losses(self, losses: Mapping[str, list[float]]) -> None:
        """Log the mean of every non-empty loss list as ``train/{key}`` (the team prefixes the agent)."""
        self.logger.record("train/n_updates", self._n_updates, exclude="tensorboard")  # type: ignore[attr-defined]
        for key, values in losses.items():
            if values:
                self.logger.record(f"train/{key}", float(np.mean(values)))  # type: ignore[attr-defined]

    def _excluded_save_params(self) -> list[str]:
        return [*super()._excluded_save_params(), "native_critic", "native_critic_target", "br", "br_target"]  # type: ignore[misc]

    def _get_torch_save_params(self) -> tuple[list[str], list[str]]:
        state_dicts, tensors = super()._get_torch_save_params()  # type: ignore[misc]
        return [*state_dicts, "native_critic.optimizer", "br.optimizer"], tensors


class BRTeam(TeamAlgorithm):
    """A team of br-AC learners (base of :class:`BRTD3` and :class:`BRSAC`).

    :param br_mode: ``"dyadic"`` or ``"nature"``, for every agent
    :param cost_estimate: ``"max"`` (default) or ``"paper_min"``
    Other arguments: see :class:`~sb3_br.common.team.TeamAlgorithm`.
    """

    def __init__(
        self, policy: str | type, env: Any, br_mode: str = "dyadic", cost_estimate: str = "max", **kwargs: Any
    ) -> None:
        if br_mode not in BR_MODES:
            raise ValueError(f"br_mode must be one of {BR_MODES}, got {br_mode!r}.")
        if cost_estimate not in COST_ESTIMATES:
            raise ValueError(f"cost_estimate must be one of {COST_ESTIMATES}, got {cost_estimate!r}.")
        self.br_mode = br_mode
        self.cost_estimate = cost_estimate
        super().__init__(policy, env, **kwargs)

    def _learner_specific_kwargs(self, agent_index: int) -> dict[str, Any]:
        return {
            "action_dims": self.action_dims,
            "agent_index": agent_index,
            "br_mode": self.br_mode,
            "cost_estimate": self.cost_estimate,
        }
