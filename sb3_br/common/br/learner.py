"""What br-TD3 and br-SAC learners and teams share: the cost estimate, the joint buffer, saving."""

from __future__ import annotations

from typing import Any, ClassVar

import numpy as np
import torch as th

from sb3_br.common.agent_view import add_transition
from sb3_br.common.br.buffers import JointReplayBuffer
from sb3_br.common.layout import AgentLayout
from sb3_br.common.team import TeamAlgorithm
from sb3_br.common.updates import LossLog
from sb3_br.common.utils import DEFAULT_NET_ARCH, with_defaults

COST_ESTIMATES = ("max", "paper_min")


def cost_estimate(rewards: th.Tensor, agent_index: int, mode: str = "max") -> th.Tensor:
    """``GetCost`` of Eq. 14: agent i's cost from the joint reward, shape (batch, 1).

    ``mode="max"`` (default): ``max(mean_j r_j - r_i, 0)``, non-negative as the text requires.
    ``mode="paper_min"``: ``min(mean_j r_j - r_i, 0)``, Eq. 14 as printed.
    """
    gap = rewards.mean(dim=1, keepdim=True) - rewards[:, agent_index : agent_index + 1]
    if mode == "max":
        return gap.clamp(min=0.0)
    if mode == "paper_min":
        return gap.clamp(max=0.0)
    raise ValueError(f"cost_estimate must be one of {COST_ESTIMATES}, got {mode!r}.")


class BRLearnerMixin:
    """Mixed into SB3's ``TD3``/``SAC``: agent i's buffer ``D_i`` of ``(s_i, a, r, done, timeout,
    s_i')``, aliases and save lists of the extra networks.

    :param layout: the agent's place in the team (every agent's action size, its index); the
        team makes it, handed on to the buffer and the policy
    :param br_mode: ``"dyadic"`` (N-1 networks, Eq. 18) or ``"nature"`` (one network, Eq. 17)
    :param cost_estimate: ``"max"`` (``max(mean r - r_i, 0)``, default) or ``"paper_min"`` (Eq. 14 as printed)
    :param use_native_critic: ablation switch (default on). Off: no native cost critic is built or
        trained, and the actor maximizes ``Q_int`` alone (``docs/algorithms.md``, "Ablations")
    :param use_best_response: ablation switch (default on). Off: no best response is built; the
        task critic still reads the joint action, whose ``a_-i`` is the batch's stored one in the
        actor loss and in the critic target (``docs/algorithms.md``, "Ablations")

    Defaults that differ from SB3's are :attr:`default_kwargs`: (64, 64) hidden layers (Table A3)
    and the fused networks (``policy_kwargs={"fused": True}``; ``False`` gives SB3's separate
    networks, with the same numbers as before the fused ones existed).
    """

    layout: AgentLayout
    # The algorithm's defaults where they differ from SB3's: the one place they are set (with_defaults).
    default_kwargs: ClassVar[dict[str, Any]] = {"policy_kwargs": {"net_arch": DEFAULT_NET_ARCH, "fused": True}}

    def __init__(
        self,
        policy: Any,
        env: Any,
        *args: Any,
        layout: AgentLayout | None = None,
        br_mode: str = "dyadic",
        cost_estimate: str = "max",
        use_native_critic: bool = True,
        use_best_response: bool = True,
        _init_setup_model: bool = True,
        **kwargs: Any,
    ) -> None:
        if cost_estimate not in COST_ESTIMATES:
            raise ValueError(f"cost_estimate must be one of {COST_ESTIMATES}, got {cost_estimate!r}.")
        if kwargs.get("n_steps", 1) != 1:
            raise ValueError("br-AC uses one-step targets (Eqs. 15-16); n_steps must be 1.")
        kwargs = with_defaults(self.default_kwargs, kwargs, getattr(env, "action_space", None))
        super().__init__(policy, env, *args, _init_setup_model=False, **kwargs)  # type: ignore[call-arg]
        # SB3's load builds the learner without its arguments, then restores the saved attributes.
        self.layout = layout  # type: ignore[assignment]
        self.br_mode = br_mode
        self.cost_estimate = cost_estimate
        self.use_native_critic = bool(use_native_critic)
        self.use_best_response = bool(use_best_response)
        if _init_setup_model:
            self._setup_model()

    def _setup_model(self) -> None:
        layout = self.layout
        if layout is None:
            raise ValueError(f"{type(self).__name__} needs layout=AgentLayout(...): every agent's action size and its index.")
        if layout.n_agents < 2:
            raise ValueError(f"br-AC needs a team of at least 2 agents, got action_dims={layout.action_dims}.")
        own_dim = int(np.prod(self.action_space.shape))  # type: ignore[attr-defined]
        if own_dim != layout.own_dim:
            raise ValueError(
                f"The layout gives agent {layout.agent_index} an action of size {layout.own_dim}, "
                f"but its action space {self.action_space} has {own_dim}."  # type: ignore[attr-defined]
            )
        self.replay_buffer_class = JointReplayBuffer
        self.replay_buffer_kwargs = {**self.replay_buffer_kwargs, "layout": layout}
        self.policy_kwargs = {
            **self.policy_kwargs,
            "layout": layout,
            "br_mode": self.br_mode,
            "use_native_critic": self.use_native_critic,
            "use_best_response": self.use_best_response,
        }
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

    def _record_losses(self, losses: LossLog) -> None:
        """Log the mean of every loss of the round as ``train/{key}`` (the team prefixes the agent)."""
        self.logger.record("train/n_updates", self._n_updates, exclude="tensorboard")  # type: ignore[attr-defined]
        for key, value in losses.means().items():
            self.logger.record(f"train/{key}", value)  # type: ignore[attr-defined]

    def _excluded_save_params(self) -> list[str]:
        return [*super()._excluded_save_params(), "native_critic", "native_critic_target", "br", "br_target"]  # type: ignore[misc]

    def _get_torch_save_params(self) -> tuple[list[str], list[str]]:
        state_dicts, tensors = super()._get_torch_save_params()  # type: ignore[misc]
        extra = [f"{net}.optimizer" for net in ("native_critic", "br") if getattr(self.policy, net) is not None]  # type: ignore[attr-defined]
        return [*state_dicts, *extra], tensors


class BRTeam(TeamAlgorithm):
    """A team of br-AC learners (base of :class:`BRTD3` and :class:`BRSAC`).

    ``br_mode`` (``"dyadic"`` or ``"nature"``) and ``cost_estimate`` (``"max"`` or
    ``"paper_min"``) are learner arguments (:class:`BRLearnerMixin`), given to the team for every
    agent or per agent in ``agent_kwargs``. Other arguments: see
    :class:`~sb3_br.common.team.TeamAlgorithm`.
    """

    learner_takes_layout: ClassVar[bool] = True

    @property
    def br_mode(self) -> str:
        """The best-response form of the team's learners (``"dyadic"`` or ``"nature"``)."""
        modes = {name: learner.br_mode for name, learner in self.agents.items()}  # type: ignore[attr-defined]
        if len(set(modes.values())) != 1:
            raise ValueError(f"The agents use different br_mode values: {modes}.")
        return next(iter(modes.values()))
