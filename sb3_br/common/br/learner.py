"""What br-TD3 and br-SAC learners and teams share: the cost estimate, the joint buffer, the
best-response objective with teammates and opponents (§6.1), the shared predictions (§6.2), saving."""

from __future__ import annotations

import functools
import warnings
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np
import torch as th
from stable_baselines3.common.type_aliases import ReplayBufferSamples

from sb3_br.common.agent_view import add_transition
from sb3_br.common.br import consensus
from sb3_br.common.br.buffers import JointReplayBuffer
from sb3_br.common.br.teams import (
    TEAMMATE,
    AgentRoles,
    check_consensus,
    check_opponents,
    check_teams,
    column_scales,
    other_columns,
    scale_gradient,
)
from sb3_br.common.layout import AgentLayout
from sb3_br.common.team import TeamAlgorithm
from sb3_br.common.updates import LossLog
from sb3_br.common.utils import DEFAULT_NET_ARCH, with_defaults

COST_ESTIMATES = ("max", "paper_min")
Rows = tuple[np.ndarray, np.ndarray]


def cost_estimate(rewards: th.Tensor, agent_index: int, mode: str = "max", team: Sequence[int] | None = None) -> th.Tensor:
    """``GetCost`` of Eq. 14: agent i's cost from the joint reward, shape (batch, 1).

    ``mode="max"`` (default): ``max(mean_j r_j - r_i, 0)``, non-negative as the text requires.
    ``mode="paper_min"``: ``min(mean_j r_j - r_i, 0)``, Eq. 14 as printed.

    :param team: the agents the mean runs over (agent i's team, §6.1); ``None``: every agent, as printed
    """
    mean = rewards.mean(dim=1, keepdim=True) if team is None else rewards[:, list(team)].mean(dim=1, keepdim=True)
    gap = mean - rewards[:, agent_index : agent_index + 1]
    if mode == "max":
        return gap.clamp(min=0.0)
    if mode == "paper_min":
        return gap.clamp(max=0.0)
    raise ValueError(f"cost_estimate must be one of {COST_ESTIMATES}, got {mode!r}.")


@dataclass
class BRTargets:
    """Steps 2-5 of the br-AC update (``docs/algorithms.md``): the critics' targets and the cost, (batch, 1)
    each; ``y_nat`` is ``None`` without a native critic, ``y_opponents`` (one per general-sum
    opponent, agent order) empty without such opponents."""

    y_int: th.Tensor
    y_nat: th.Tensor | None
    cost: th.Tensor
    y_opponents: list[th.Tensor]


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
    :param agent_teams: the team name of every agent, agent order (``None``: one team, the paper's
        cooperative br-AC); the team fills it in from its ``teams`` mapping
    :param opponents: what the best response of an opponent (an agent of another team) maximizes
        (§6.1): ``"zero_sum"`` (default) the negative of agent i's task critic, ``"general_sum"``
        agent i's critic ``Q_j^(i)(s_i, a)`` of the opponent's own reward ``r_j``
    :param br_consensus: λ >= 0 of the shared best-response predictions (§6.2, Eq. 20): the br loss
        for agent j adds λ times the mean squared distance to the teammates' predictions of j
        (:mod:`sb3_br.common.br.consensus`); 0 (default) is off. Needs the team's seam (``learners="local"``)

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
        agent_teams: Sequence[str] | None = None,
        opponents: str = "zero_sum",
        br_consensus: float = 0.0,
        _init_setup_model: bool = True,
        **kwargs: Any,
    ) -> None:
        check_opponents(opponents)
        br_consensus = check_consensus(br_consensus)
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
        self.agent_teams = None if agent_teams is None else tuple(str(t) for t in agent_teams)
        self.opponents = opponents
        self.br_consensus = br_consensus
        # The team's seam of the shared predictions (BRTeam._shared_predictions for this agent): never saved.
        self.shared_predictions: Any = None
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
        if self.agent_teams is not None:  # SB3's load hands saved tuples back as lists
            self.agent_teams = tuple(str(t) for t in self.agent_teams)
        self.roles = AgentRoles.of(self.agent_teams, layout.agent_index, layout.n_agents, self.opponents)
        if not self.roles.one_team and self.br_mode == "nature" and self.use_best_response:
            raise ValueError(
                "br_mode='nature' models every other agent with one network, which cannot minimize for opponents "
                "and maximize for teammates: with several teams use br_mode='dyadic'."
            )
        if self.br_consensus > 0 and not self.use_best_response:
            raise ValueError("br_consensus shares best-response predictions; it needs use_best_response=True.")
        self.replay_buffer_class = JointReplayBuffer
        self.replay_buffer_kwargs = {**self.replay_buffer_kwargs, "layout": layout}
        self.policy_kwargs = {
            **self.policy_kwargs,
            "layout": layout,
            "br_mode": self.br_mode,
            "use_native_critic": self.use_native_critic,
            "use_best_response": self.use_best_response,
        }
        n_opponent_critics = len(self.roles.general_sum) if self.use_best_response else 0
        if n_opponent_critics:
            self.policy_kwargs["opponent_critics"] = n_opponent_critics
        super()._setup_model()  # type: ignore[misc]

    def _create_aliases(self) -> None:
        super()._create_aliases()  # type: ignore[misc]
        self.native_critic = self.policy.native_critic
        self.native_critic_target = self.policy.native_critic_target
        self.br = self.policy.br
        self.br_target = self.policy.br_target
        self.opponent_critic = self.policy.opponent_critic
        self.opponent_critic_target = self.policy.opponent_critic_target

    # ------------------------------------------------------------------ teams (§6.1) and shared predictions (§6.2)
    def next_others(self, data: ReplayBufferSamples, next_own: th.Tensor) -> th.Tensor:
        """Step 3's ``a_-i'``: ``π_br†(s_i', a_i')``, or without a best response the stored ``a_-i``
        (agent i stores no next actions of the others; docs/algorithms.md "Ablations")."""
        if self.br_target is not None:  # type: ignore[attr-defined]
            return self.br_target(data.next_observations, next_own)  # type: ignore[attr-defined]
        return self.policy.others_action(data.actions)  # type: ignore[attr-defined]

    def native_target(self, cost: th.Tensor, data: ReplayBufferSamples, next_own: th.Tensor) -> th.Tensor | None:
        """Eq. 15: ``ĉ_i + γ(1-d) max_k Q_nat,k†(s_i', a_i')`` (a cost is minimized, so the
        pessimistic twin is the max; no entropy term); ``None`` without a native critic."""
        if self.native_critic_target is None:  # type: ignore[attr-defined]
            return None
        next_cost = th.cat(self.native_critic_target(data.next_observations, next_own), dim=1)  # type: ignore[attr-defined]
        return cost + (1 - data.dones) * self.gamma * next_cost.max(dim=1, keepdim=True)[0]  # type: ignore[attr-defined]

    def agent_cost(self, rewards: th.Tensor) -> th.Tensor:
        """Step 2, Eq. 14 (``GetCost``): the mean over agent i's own team (every agent with one team)."""
        return cost_estimate(rewards, self.layout.agent_index, self.cost_estimate, self.roles.cost_team)

    def opponent_targets(self, data: ReplayBufferSamples, next_joint: th.Tensor) -> list[th.Tensor]:
        """Targets of the general-sum opponents' critics, ``y_j = r_j + γ(1-d) min_k Q_j,k^(i)†(s_i', a')``
        with the task target's next joint action ``a' = (a_i', π_br†(s_i', a_i'))``; no entropy term."""
        if self.opponent_critic_target is None:
            return []
        not_done = 1 - data.dones
        targets = []
        for j, critic in zip(self.roles.general_sum, self.opponent_critic_target):
            next_q = th.cat(critic(data.next_observations, next_joint), dim=1).min(dim=1, keepdim=True)[0]
            targets.append(data.rewards[:, j : j + 1] + not_done * self.gamma * next_q)  # type: ignore[attr-defined]
        return targets

    def opponent_critic_loss(self, obs: th.Tensor, actions: th.Tensor, targets: list[th.Tensor]) -> th.Tensor | None:
        """Sum over the general-sum opponents' critics and their twins of the MSE to ``y_j`` on the
        stored joint action (``None`` without such opponents)."""
        if self.opponent_critic is None:
            return None
        return sum(
            th.nn.functional.mse_loss(q, y) for critic, y in zip(self.opponent_critic, targets) for q in critic(obs, actions)
        )  # type: ignore[return-value]

    @property
    def br_single_backward(self) -> bool:
        """Whether br-TD3's actor and best response share one backward: every head's objective is
        ``±Q_int,1`` (teammates and zero-sum opponents) and no shared predictions enter."""
        return not self.roles.general_sum and self.br_consensus == 0

    def best_response_loss(self, obs: th.Tensor, act: th.Tensor, rows: Rows | None = None,
                           losses: LossLog | None = None) -> tuple[th.Tensor, th.Tensor]:
        """The followers' loss for the leader's (detached) action ``act``: ``(loss, value to log)``.

        A sum of one term per head, each reaching only its own head: a teammate maximizes
        ``Q_int,1(s_i, (a_i, â_-i))``, a zero-sum opponent minimizes it, a general-sum opponent j
        maximizes ``Q_j,1^(i)(s_i, (a_i, â_-i))``; with ``br_consensus=λ`` each head j with
        teammates to compare adds ``λ`` times the mean squared distance to their predictions of j
        (``rows``: the batch's rows, for the team's seam). The logged value is the mean of the
        heads' terms (with one team: ``-mean Q_int,1``, the cooperative loss).
        """
        policy, roles = self.policy, self.roles  # type: ignore[attr-defined]
        predicted = self.br(obs, act)
        if roles.one_team and self.br_consensus == 0:  # the paper's cooperative followers, as always computed
            loss = -self.critic.q1_forward(obs, policy.joint_action(act, predicted)).mean()  # type: ignore[attr-defined]
            return loss, loss
        signs = roles.task_critic_signs
        values: list[th.Tensor] = [th.zeros((), device=obs.device) for _ in signs]
        loss = th.zeros((), device=obs.device)
        if any(signs):
            task_input = predicted
            if any(s != 1.0 for s in signs):
                task_input = scale_gradient(predicted, column_scales(self.layout, signs, predicted.device))
            q_int = self.critic.q1_forward(obs, policy.joint_action(act, task_input)).mean()  # type: ignore[attr-defined]
            loss = loss - q_int
            values = [-s * q_int.detach() for s in signs]
        for j, critic in zip(roles.general_sum, self.opponent_critic or []):
            head = roles.others.index(j)
            only_j = [1.0 if k == head else 0.0 for k in range(len(signs))]
            q_j = critic.q1_forward(obs, policy.joint_action(act, scale_gradient(
                predicted, column_scales(self.layout, only_j, predicted.device)))).mean()
            loss = loss - q_j
            values[head] = -q_j.detach()
        if self.br_consensus > 0:
            shared = self._shared(rows)
            distances = []
            for j, peers in shared.predictions.items():
                distance = consensus.consensus_distance(predicted[:, other_columns(self.layout, j)], peers)
                loss = loss + self.br_consensus * distance
                head = roles.others.index(j)
                values[head] = values[head] + self.br_consensus * distance.detach()
                distances.append(distance.detach())
            if losses is not None and distances:
                losses.add("br_consensus_distance", th.stack(distances).mean())
        opponents = [value for value, role in zip(values, roles.roles) if role != TEAMMATE]
        if losses is not None and opponents:  # the heads' terms cancel in the mean when a zero-sum pair meets
            losses.add("br_opponent_loss", th.stack(opponents).mean())
        return loss, th.stack(values).mean()

    def _shared(self, rows: Rows | None) -> consensus.SharedPredictions:
        """The teammates' predictions at ``rows`` from the team's seam (``BRTeam._shared_predictions``)."""
        if self.shared_predictions is None or rows is None:
            raise RuntimeError(
                f"{type(self).__name__} has br_consensus={self.br_consensus} but no team hands it shared predictions: "
                "train it inside its BRTD3/BRSAC team (learners='local')."
            )
        return self.shared_predictions(*rows)

    def sample_batch(self, batch_size: int) -> tuple[ReplayBufferSamples, Rows | None]:
        """Step 1: a batch of ``D_i``, with its rows when shared predictions need them (the same draws either way)."""
        buffer = self.replay_buffer  # type: ignore[attr-defined]
        if self.br_consensus > 0:
            return buffer.sample_indexed(batch_size, env=self._vec_normalize_env)  # type: ignore[attr-defined]
        return buffer.sample(batch_size, env=self._vec_normalize_env), None  # type: ignore[attr-defined]

    @th.no_grad()
    def predictions_at(self, slots: np.ndarray, worlds: np.ndarray) -> dict[int, th.Tensor]:
        """This agent's prediction of every other agent's action at rows of its own buffer, other agent
        index -> ``(batch, d_j)``: ``π_br(s_k, π_k(s_k))`` from its stored ``s_k`` and its current actor
        (deterministic: nothing is drawn from its random stream). What the seam shares (§6.2)."""
        if self.br is None:
            raise ValueError(f"{type(self).__name__} has no best response (use_best_response=False) to share.")
        buffer = self.replay_buffer  # type: ignore[attr-defined]
        obs = buffer.to_torch(buffer._normalize_obs(buffer.observations[slots, worlds], None))
        predicted = self.br(obs, self.policy._predict(obs, deterministic=True))  # type: ignore[attr-defined]
        return {j: predicted[:, other_columns(self.layout, j)] for j in self.roles.others}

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
        return [*super()._excluded_save_params(), "native_critic", "native_critic_target", "br", "br_target",  # type: ignore[misc]
                "opponent_critic", "opponent_critic_target", "roles", "shared_predictions"]

    def _get_torch_save_params(self) -> tuple[list[str], list[str]]:
        state_dicts, tensors = super()._get_torch_save_params()  # type: ignore[misc]
        nets = ("native_critic", "br", "opponent_critic")
        extra = [f"{net}.optimizer" for net in nets if getattr(self.policy, net, None) is not None]  # type: ignore[attr-defined]
        return [*state_dicts, *extra], tensors


class BRTeam(TeamAlgorithm):
    """A team of br-AC learners (base of :class:`BRTD3` and :class:`BRSAC`).

    ``br_mode`` (``"dyadic"`` or ``"nature"``), ``cost_estimate`` (``"max"`` or ``"paper_min"``),
    ``opponents`` (``"zero_sum"`` or ``"general_sum"``) and ``br_consensus`` (λ >= 0) are learner
    arguments (:class:`BRLearnerMixin`), given to the team for every agent or per agent in
    ``agent_kwargs``. Other arguments: see :class:`~sb3_br.common.team.TeamAlgorithm`.

    :param teams: agent -> team name, every agent of the env once (§6.1; ``docs/algorithms.md``,
        "Competitive and mixed teams"). ``None`` (default) or one name for all: one team, the
        paper's cooperative br-AC. Agents of other teams are opponents (``opponents``); they need
        ``br_mode="dyadic"``
    """

    learner_takes_layout: ClassVar[bool] = True

    def __init__(self, policy: str | type, env: Any, *, teams: Mapping[str, Any] | None = None, **kwargs: Any) -> None:
        if teams is not None and not isinstance(teams, Mapping):
            raise ValueError(f"teams must map every agent to a team name, got {teams!r}.")
        self.teams = None if teams is None else dict(teams)
        self._agent_teams: tuple[str, ...] | None = None
        super().__init__(policy, env, **kwargs)

    def _setup_model(self) -> None:
        # The env's agents are known now: check the mapping before any learner is built.
        self._agent_teams = check_teams(getattr(self, "teams", None), self.agent_names)
        super()._setup_model()

    def _learner_kwargs_for(self, agent: str) -> dict[str, Any]:
        kwargs = super()._learner_kwargs_for(agent)
        for key in ("teams", "agent_teams"):
            if key in kwargs:
                raise ValueError(f"{key!r} is a team-level argument; pass teams= to the team, not per agent ({agent!r}).")
        if self._agent_teams is not None:
            kwargs["agent_teams"] = self._agent_teams
        return kwargs

    def _start_learners(self) -> None:
        """The learners' handles; with ``br_consensus > 0`` each such learner gets the team's seam."""
        sharing = [name for name, learner in self.agents.items() if getattr(learner, "br_consensus", 0.0) > 0]
        if sharing and self.learners != "local":
            raise ValueError(
                f"br_consensus > 0 (agents {sharing}) needs learners='local': the shared predictions pass "
                f"through the team's process, got learners={self.learners!r}."
            )
        super()._start_learners()
        for name in sharing:
            self.agents[name].shared_predictions = functools.partial(self._shared_predictions, name)  # type: ignore[attr-defined]
        if sharing and not any(self._consensus_pairs(name) for name in sharing):
            warnings.warn(
                "br_consensus has no effect here: no agent has a teammate besides the agent it predicts "
                "(it needs teams of at least 3 agents).", stacklevel=3,
            )

    def _consensus_pairs(self, agent: str) -> list[tuple[int, tuple[int, ...]]]:
        """``(j, teammates that predict j)`` of ``agent``'s shared predictions, for each j with any."""
        learner = self.agents[agent]
        teams = learner.agent_teams or ("",) * self.n_agents  # type: ignore[attr-defined]
        i = self.agent_names.index(agent)
        pairs = [(j, consensus.consensus_peers(teams, i, j)) for j in learner.roles.others]  # type: ignore[attr-defined]
        return [(j, ks) for j, ks in pairs if ks]

    def _shared_predictions(self, agent: str, slots: np.ndarray, worlds: np.ndarray) -> consensus.SharedPredictions:
        """THE seam of ``br_consensus`` (§6.2): agent ``agent``'s teammates' best-response predictions at
        its batch rows ``(slots, worlds)``, each from the teammate's own buffer; nothing else crosses
        (:func:`sb3_br.common.br.consensus.shared_predictions`)."""
        return consensus.shared_predictions(self.agents, self.agent_names, agent, slots, worlds)

    @property
    def br_mode(self) -> str:
        """The best-response form of the team's learners (``"dyadic"`` or ``"nature"``)."""
        modes = {name: learner.br_mode for name, learner in self.agents.items()}  # type: ignore[attr-defined]
        if len(set(modes.values())) != 1:
            raise ValueError(f"The agents use different br_mode values: {modes}.")
        return next(iter(modes.values()))
