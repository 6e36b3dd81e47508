"""Centralized training, decentralized execution (MADDPG, MASAC; ``docs/algorithms.md``): the one seam where an
agent's training reads the other agents' data.

Everything that crosses from one agent to another goes through :class:`CentralizedBatch`, which is
built in one place, :meth:`CentralizedTeam._centralized_batch`. Each learner's own buffer is a
plain SB3 ``ReplayBuffer`` of ``(s_i, a_i, r_i, done, s_i')`` (what an independent learner stores);
the buffers are filled in lockstep, so row ``(k, b)`` is the same joint transition in every one of
them, and the team reads that row from all of them to assemble the centralized batch. Acting stays
decentralized: each actor sees only its own observation.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np
import torch as th
from stable_baselines3.common.buffers import ReplayBuffer
from torch import nn

from sb3_br.common.layout import AgentLayout
from sb3_br.common.team import TeamAlgorithm
from sb3_br.common.updates import LossLog, target_pairs
from sb3_br.common.utils import DEFAULT_NET_ARCH, with_defaults

# Mixed into the team seed so the team's index stream never equals agent 0's stream (seed + 0).
_INDEX_STREAM_TAG = 0x5EA4


@dataclass
class CentralizedBatch:
    """One minibatch of joint transitions, as every agent of a centralized team sees it.

    Row k of every field is the same joint transition (same buffer slot, same world).

    :param observations: agent order, ``s_j`` of shape (batch, obs_dim_j)
    :param next_observations: agent order, ``s_j'`` of shape (batch, obs_dim_j)
    :param joint_actions: the stored joint action ``a = (a_0 … a_{N-1})``, normalized, (batch, sum_j d_j)
    :param rewards: joint reward ``(r_0 … r_{N-1})``, (batch, N)
    :param dones: 1 where the next state is terminal, (batch, 1); a time-limit cut is 0 (bootstrap)
    :param next_policies: agent order, the network agent j's next action comes from at ``s_j'``
        (MADDPG: its target actor; MASAC: its current actor)
    """

    observations: list[th.Tensor]
    next_observations: list[th.Tensor]
    joint_actions: th.Tensor
    rewards: th.Tensor
    dones: th.Tensor
    next_policies: list[nn.Module]

    # Computed once per batch, not once per agent that reads it.
    @functools.cached_property
    def joint_observations(self) -> th.Tensor:
        """``(s_0 … s_{N-1})`` concatenated in agent order: the critic's observation input."""
        return th.cat(self.observations, dim=1)

    @functools.cached_property
    def joint_next_observations(self) -> th.Tensor:
        """``(s_0' … s_{N-1}')`` concatenated in agent order."""
        return th.cat(self.next_observations, dim=1)


class CentralizedLearnerMixin:
    """Mixed into SB3's ``TD3`` / ``SAC``: agent i of a centralized team.

    Its buffer is SB3's plain ``ReplayBuffer`` of ``(s_i, a_i, r_i, done, s_i')``; it never trains
    on it alone (``train()`` refuses): the team hands it a :class:`CentralizedBatch` instead, in
    two phases per gradient step, :meth:`compute_targets` for every agent and then
    :meth:`train_centralized` for every agent, so no agent's target sees another's fresh update.

    :param layout: the agent's place in the team, with every agent's flat observation size
        (``obs_dims``); the team makes it, handed on to the policy

    Defaults that differ from SB3's are :attr:`default_kwargs`: (64, 64) hidden layers and the
    fused critic (``policy_kwargs={"fused": True}``; ``False`` gives SB3's ``ContinuousCritic``,
    with the same numbers as before the fused one existed).
    """

    policy: Any
    replay_buffer: ReplayBuffer | None
    layout: AgentLayout
    # The algorithm's defaults where they differ from SB3's: the one place they are set (with_defaults).
    default_kwargs: ClassVar[dict[str, Any]] = {"policy_kwargs": {"net_arch": DEFAULT_NET_ARCH, "fused": True}}
    # Every (network, target) parameter pair Polyak-updated in a step, listed once per round.
    _polyak_pairs: tuple[list[th.Tensor], list[th.Tensor]]

    def __init__(
        self,
        policy: Any,
        env: Any,
        *args: Any,
        layout: AgentLayout | None = None,
        _init_setup_model: bool = True,
        **kwargs: Any,
    ) -> None:
        if kwargs.get("optimize_memory_usage", False):
            raise ValueError("Centralized learners read buffer rows directly; optimize_memory_usage must be False.")
        if kwargs.get("n_steps", 1) != 1:
            raise ValueError("Centralized learners use one-step targets; n_steps must be 1.")
        if kwargs.get("replay_buffer_class") not in (None, ReplayBuffer):
            raise ValueError("Centralized learners need SB3's plain ReplayBuffer (the team reads its rows).")
        kwargs = with_defaults(self.default_kwargs, kwargs, getattr(env, "action_space", None))
        super().__init__(policy, env, *args, _init_setup_model=False, **kwargs)  # type: ignore[call-arg]
        # SB3's load builds the learner without its arguments, then restores the saved attributes.
        self.layout = layout  # type: ignore[assignment]
        if _init_setup_model:
            self._setup_model()

    def _setup_model(self) -> None:
        self.policy_kwargs = {**self.policy_kwargs, "layout": self.layout}  # type: ignore[has-type]
        super()._setup_model()  # type: ignore[misc]

    def train(self, gradient_steps: int, batch_size: int = 100) -> None:
        """Refused: a centralized learner trains only on its team's batch (``team.train_agents``)."""
        raise RuntimeError(
            f"{type(self).__name__} trains on the team's centralized batch: call the team's train_agents(), "
            "not the learner's train()."
        )

    def next_policy(self) -> nn.Module:
        """The network the other agents' targets use for this agent's next action."""
        raise NotImplementedError

    def optimizers(self) -> list[th.optim.Optimizer]:
        """Every optimizer of this learner (for the learning-rate schedule)."""
        return [self.policy.actor.optimizer, self.policy.critic.optimizer]

    def polyak_networks(self) -> list[tuple[th.nn.Module, th.nn.Module]]:
        """The ``(network, target)`` pairs a step Polyak-updates."""
        raise NotImplementedError

    def compute_targets(self, batch: CentralizedBatch) -> th.Tensor:
        """Critic target ``y_i``, (batch, 1), from every agent's next action on its own next observation."""
        raise NotImplementedError

    def train_centralized(self, batch: CentralizedBatch, target: th.Tensor) -> dict[str, th.Tensor]:
        """One gradient step of agent i on ``batch`` towards ``target``; returns this step's losses
        (tensors, read once per round by :meth:`record_losses`)."""
        raise NotImplementedError

    def start_centralized_training(self) -> None:
        """Before a round of steps: training mode, the learning-rate schedule (SB3's ``train``
        preamble) and the list of the parameters the Polyak updates read and write."""
        self.policy.set_training_mode(True)
        self._update_learning_rate(self.optimizers())  # type: ignore[attr-defined]
        self._polyak_pairs = target_pairs(*self.polyak_networks())

    def record_losses(self, losses: LossLog) -> None:
        """Log the mean of each loss of a round of steps under ``train/`` (the team prefixes the agent)."""
        logger = self.logger  # type: ignore[attr-defined]
        logger.record("train/n_updates", self._n_updates, exclude="tensorboard")  # type: ignore[attr-defined]
        for key, value in losses.means().items():
            logger.record(f"train/{key}", value)


class CentralizedTeam(TeamAlgorithm):
    """Team base of MADDPG and MASAC: lockstep buffers, one shared minibatch per gradient step.

    Every learner must use the same ``buffer_size`` and ``batch_size`` (the buffers are read row
    by row together). The minibatch indices are drawn from a team-level generator seeded from the
    team seed; whatever an agent samples itself (target noise, SAC actions) it draws in its own
    random stream, as in every other team.
    """

    learner_takes_layout: ClassVar[bool] = True

    def _setup_model(self) -> None:
        super()._setup_model()
        for field in ("buffer_size", "batch_size"):
            values = {name: getattr(learner, field) for name, learner in self.agents.items()}
            if len(set(values.values())) > 1:
                raise ValueError(f"Every agent of a {type(self).__name__} team needs the same {field}, got {values}.")
        seed = None if self.seed is None else [int(self.seed), _INDEX_STREAM_TAG]
        self._index_rng = np.random.default_rng(seed)

    def _sample_indices(self, batch_size: int) -> tuple[np.ndarray, np.ndarray]:
        """One set of (slot, world) indices for every buffer, as SB3's ``ReplayBuffer.sample`` draws them."""
        buffers = [learner.replay_buffer for learner in self.agents.values()]
        fill = {(buf.pos, buf.full) for buf in buffers}  # type: ignore[union-attr]
        if len(fill) != 1:
            raise RuntimeError(f"The agents' buffers are out of lockstep (pos, full): {fill}.")
        pos, full = fill.pop()
        upper = buffers[0].buffer_size if full else pos  # type: ignore[union-attr]
        if upper == 0:
            raise RuntimeError("The replay buffers are empty: nothing to train on yet.")
        slots = self._index_rng.integers(0, upper, size=batch_size)
        worlds = self._index_rng.integers(0, self.n_envs, size=batch_size)
        return slots, worlds

    def _centralized_batch(self, slots: np.ndarray, worlds: np.ndarray) -> CentralizedBatch:
        """THE seam: rows ``(slots, worlds)`` of every agent's buffer, and every agent's next-action
        network, assembled into the batch each learner's centralized critic trains on."""
        learners = [self.agents[name] for name in self.agent_names]
        buffers: list[ReplayBuffer] = [learner.replay_buffer for learner in learners]  # type: ignore[misc]
        n = len(slots)

        def rows(buf: ReplayBuffer, field: str) -> th.Tensor:
            return buf.to_torch(getattr(buf, field)[slots, worlds].reshape(n, -1))

        ref = buffers[0]
        # A time-limit cut is not a terminal state: bootstrap through it (as SB3's buffer does).
        dones = ref.dones[slots, worlds] * (1 - ref.timeouts[slots, worlds])
        return CentralizedBatch(
            observations=[rows(buf, "observations") for buf in buffers],
            next_observations=[rows(buf, "next_observations") for buf in buffers],
            joint_actions=th.cat([rows(buf, "actions") for buf in buffers], dim=1),
            rewards=th.cat([rows(buf, "rewards") for buf in buffers], dim=1),
            dones=ref.to_torch(dones.reshape(n, 1)),
            next_policies=[learner.next_policy() for learner in learners],  # type: ignore[attr-defined]
        )

    def train_agents(self, gradient_steps: dict[str, int] | int, agents: list[str] | None = None) -> None:
        """Centralized training: per gradient step one shared minibatch; first every due agent's
        target, then every due agent's update (so the result does not depend on the agent order).

        :param gradient_steps: agent -> number of steps, or one number for every agent
        :param agents: restrict to these agents (default: all, or the keys of ``gradient_steps``)
        """
        if isinstance(gradient_steps, int):
            gradient_steps = {name: gradient_steps for name in (agents or list(self.agents))}
        due = {name: steps for name, steps in gradient_steps.items() if agents is None or name in agents}
        if not due:
            return
        with self._round_scope():  # the team's threads and precision (nothing by default)
            learners = {name: self.agents[name] for name in due}
            losses = {name: LossLog() for name in due}
            for learner in learners.values():
                learner._update_current_progress_remaining(self.num_timesteps, max(self._total_timesteps, 1))
                learner.start_centralized_training()  # type: ignore[attr-defined]
            batch_size = next(iter(learners.values())).batch_size
            for k in range(max(due.values())):
                active = [name for name in due if due[name] > k]
                batch = self._centralized_batch(*self._sample_indices(batch_size))
                targets = {}
                # Targets and updates draw from torch only (the indices come from the team's generator).
                for name in active:
                    with learners[name].team_rng.scope(numpy=False):
                        targets[name] = learners[name].compute_targets(batch)  # type: ignore[attr-defined]
                for name in active:
                    with learners[name].team_rng.scope(numpy=False):
                        losses[name].extend(learners[name].train_centralized(batch, targets[name]))  # type: ignore[attr-defined]
            for name, learner in learners.items():
                learner.record_losses(losses[name])  # type: ignore[attr-defined]
                learner.policy.set_training_mode(False)  # acting calls the policy directly, in eval mode
