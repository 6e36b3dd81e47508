"""MASAC (a baseline of the paper's §5, ``docs/algorithms.md``) on top of SB3's SAC: centralized twin
critics, decentralized SAC actors."""

from __future__ import annotations

from typing import Any, ClassVar

import torch as th
from stable_baselines3 import SAC
from stable_baselines3.common.policies import BasePolicy
from stable_baselines3.common.utils import polyak_update
from torch import nn
from torch.nn import functional as F

from sb3_br.common.centralized.learner import CentralizedBatch, CentralizedLearnerMixin, CentralizedTeam
from sb3_br.common.updates import parameters, polyak_update_all
from sb3_br.masac.policies import MASACPolicy


class MASACLearner(CentralizedLearnerMixin, SAC):
    """Agent i of MASAC: an SB3 ``SAC`` whose twin critics read every agent's observation and the joint action.

    The entropy coefficient is learned from α0 = 0.2 (``ent_coef="auto_0.2"``) with target
    entropy ``-d_i``, as in br-SAC. gSDE is not offered (``use_sde=False``): the other agents'
    actors are sampled inside this agent's target, and their noise matrices are theirs.

    Extra parameter ``layout``: see
    :class:`~sb3_br.common.centralized.learner.CentralizedLearnerMixin`; the others are SAC's.
    """

    policy_aliases: ClassVar[dict[str, type[BasePolicy]]] = {"MlpPolicy": MASACPolicy}
    policy: MASACPolicy
    default_kwargs: ClassVar[dict[str, Any]] = {**CentralizedLearnerMixin.default_kwargs, "ent_coef": "auto_0.2"}

    def __init__(self, policy: Any, env: Any, *args: Any, **kwargs: Any) -> None:
        if kwargs.get("use_sde", False):
            raise ValueError("MASAC does not support gSDE (use_sde=True).")
        super().__init__(policy, env, *args, **kwargs)

    def next_policy(self) -> nn.Module:
        """Agent i's current actor ``π_i``: every critic's target samples agent i's next action from it."""
        return self.actor

    def optimizers(self) -> list[th.optim.Optimizer]:
        """Actor, critic and (when learned) entropy-coefficient optimizers."""
        optimizers = super().optimizers()
        return optimizers if self.ent_coef_optimizer is None else [*optimizers, self.ent_coef_optimizer]

    def polyak_networks(self) -> list[tuple[nn.Module, nn.Module]]:
        """The critic and its target (SAC's actor has none)."""
        return [(self.critic, self.critic_target)]

    def current_ent_coef(self) -> th.Tensor:
        """α of this step, detached (SB3 takes it before the coefficient's own update)."""
        if self.ent_coef_optimizer is None or self.log_ent_coef is None:
            return self.ent_coef_tensor
        return th.exp(self.log_ent_coef.detach())

    @th.no_grad()
    def compute_targets(self, batch: CentralizedBatch) -> th.Tensor:
        """``y_i = r_i + γ(1-d) (min_k Q_i,k†(s', a') − α log π_i(a_i'|s_i'))`` with ``a_j' ~ π_j(·|s_j')``
        for every agent j, (batch, 1). Only agent i's log-prob enters the entropy term."""
        next_actions, own_log_prob = [], None
        for j, (actor, next_obs) in enumerate(zip(batch.next_policies, batch.next_observations)):
            action, log_prob = actor.action_log_prob(next_obs)
            next_actions.append(action)
            if j == self.layout.agent_index:
                own_log_prob = log_prob.reshape(-1, 1)
        assert own_log_prob is not None
        next_q = th.cat(self.critic_target(batch.joint_next_observations, th.cat(next_actions, dim=1)), dim=1)
        soft_q = next_q.min(dim=1, keepdim=True)[0] - self.current_ent_coef() * own_log_prob
        reward = batch.rewards[:, self.layout.agent_index : self.layout.agent_index + 1]
        return reward + (1 - batch.dones) * self.gamma * soft_q

    def train_centralized(self, batch: CentralizedBatch, target: th.Tensor) -> dict[str, th.Tensor]:
        """One MASAC step: entropy coefficient, twin critics on the stored joint action, then the actor
        through ``min_k Q_i,k(s, (a_-i from the buffer, ã_i))`` with ``ã_i`` reparameterized."""
        self._n_updates += 1
        own_obs, joint_obs = batch.observations[self.layout.agent_index], batch.joint_observations
        act_pi, log_prob = self.actor.action_log_prob(own_obs)
        log_prob = log_prob.reshape(-1, 1)
        ent_coef = self.current_ent_coef()
        losses = {"ent_coef": ent_coef}
        if self.ent_coef_optimizer is not None and self.log_ent_coef is not None:
            ent_coef_loss = -(self.log_ent_coef * (log_prob + self.target_entropy).detach()).mean()
            self.ent_coef_optimizer.zero_grad()
            ent_coef_loss.backward()
            self.ent_coef_optimizer.step()
            losses["ent_coef_loss"] = ent_coef_loss

        # 0.5 · MSE of both twins, as SB3's SAC.
        critic_loss = 0.5 * sum(F.mse_loss(q, target) for q in self.critic(joint_obs, batch.joint_actions))
        assert isinstance(critic_loss, th.Tensor)
        self.critic.optimizer.zero_grad()
        critic_loss.backward()
        self.critic.optimizer.step()
        losses["critic_loss"] = critic_loss

        q_pi = th.cat(self.critic(joint_obs, self.policy.with_own_action(batch.joint_actions, act_pi)), dim=1)
        actor_loss = (ent_coef * log_prob - q_pi.min(dim=1, keepdim=True)[0]).mean()
        self.actor.optimizer.zero_grad()
        actor_loss.backward(inputs=parameters([self.actor]))  # no gradient for the critic: it does not step
        self.actor.optimizer.step()
        losses["actor_loss"] = actor_loss

        # SB3 counts the interval within one train() call; here it counts this learner's updates.
        if (self._n_updates - 1) % self.target_update_interval == 0:
            polyak_update_all(*self._polyak_pairs, self.tau)
            polyak_update(self.batch_norm_stats, self.batch_norm_stats_target, 1.0)
        return losses


class MASAC(CentralizedTeam):
    """MASAC team: one :class:`MASACLearner` per agent; centralized training, decentralized execution.

    >>> model = MASAC("MlpPolicy", env, seed=0)
    >>> model.learn(100_000)

    Every agent must share ``buffer_size`` and ``batch_size``. Other arguments: see
    :class:`~sb3_br.common.team.TeamAlgorithm` and SB3's ``SAC``.
    """

    learner_class = MASACLearner
