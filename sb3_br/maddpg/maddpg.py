"""MADDPG (Lowe et al., 2017; a baseline of the paper's §5, ``docs/algorithms.md``) on top of SB3's TD3:
centralized critics, decentralized actors."""

from __future__ import annotations

from typing import Any, ClassVar

import torch as th
from stable_baselines3 import TD3
from stable_baselines3.common.policies import BasePolicy
from stable_baselines3.common.utils import polyak_update
from torch import nn
from torch.nn import functional as F

from sb3_br.common.centralized.learner import CentralizedBatch, CentralizedLearnerMixin, CentralizedTeam
from sb3_br.common.noise import GaussianNoise
from sb3_br.common.updates import parameters, polyak_update_all
from sb3_br.maddpg.policies import MADDPGPolicy

DEFAULT_NOISE_STD = 0.1  # exploration N(0, 0.1²) on each normalized action dimension (Gaussian exploration, §5)


class MADDPGLearner(CentralizedLearnerMixin, TD3):
    """Agent i of MADDPG: an SB3 ``TD3`` whose critic reads every agent's observation and the joint action.

    MADDPG as published, expressed in TD3's knobs (:attr:`default_kwargs`): one critic
    (``policy_kwargs={"n_critics": 1}``), actor and targets updated every step (``policy_delay=1``),
    no target policy smoothing (``target_policy_noise=0``), Gaussian exploration noise of
    std 0.1 on the normalized action, (64, 64) hidden layers. Set the first three to TD3's values
    (2, 2, 0.2) for a MATD3.

    Extra parameter ``layout``: see
    :class:`~sb3_br.common.centralized.learner.CentralizedLearnerMixin`; the others are TD3's.
    """

    policy_aliases: ClassVar[dict[str, type[BasePolicy]]] = {"MlpPolicy": MADDPGPolicy}
    policy: MADDPGPolicy
    default_kwargs: ClassVar[dict[str, Any]] = {
        "policy_delay": 1,
        "target_policy_noise": 0.0,
        # Gaussian exploration on each normalized action dimension (§5); action_noise=None for none.
        "action_noise": GaussianNoise(DEFAULT_NOISE_STD),
        "policy_kwargs": {**CentralizedLearnerMixin.default_kwargs["policy_kwargs"], "n_critics": 1},
    }

    def next_policy(self) -> nn.Module:
        """Agent i's target actor ``μ_i†``: every critic's target takes agent i's next action from it."""
        return self.actor_target

    def polyak_networks(self) -> list[tuple[nn.Module, nn.Module]]:
        """The critic and the actor, with their targets."""
        return [(self.critic, self.critic_target), (self.actor, self.actor_target)]

    @th.no_grad()
    def compute_targets(self, batch: CentralizedBatch) -> th.Tensor:
        """``y_i = r_i + γ(1-d) min_k Q_i,k†(s', (μ_0†(s_0') … μ_{N-1}†(s_{N-1}')))``, (batch, 1)."""
        next_actions = []
        # Every agent's target actor on that agent's own next observation.
        for target_actor, next_obs in zip(batch.next_policies, batch.next_observations):
            action = target_actor(next_obs)
            if self.target_policy_noise > 0:  # TD3-style smoothing, off for MADDPG
                noise = (th.randn_like(action) * self.target_policy_noise).clamp(
                    -self.target_noise_clip, self.target_noise_clip
                )
                action = (action + noise).clamp(-1, 1)
            next_actions.append(action)
        next_q = th.cat(self.critic_target(batch.joint_next_observations, th.cat(next_actions, dim=1)), dim=1)
        reward = batch.rewards[:, self.layout.agent_index : self.layout.agent_index + 1]
        return reward + (1 - batch.dones) * self.gamma * next_q.min(dim=1, keepdim=True)[0]

    def train_centralized(self, batch: CentralizedBatch, target: th.Tensor) -> dict[str, th.Tensor]:
        """One MADDPG step: critic on the stored joint action, then (every ``policy_delay``) the actor
        through ``Q_i(s, (a_-i from the buffer, μ_i(s_i)))`` and Polyak updates of both targets."""
        self._n_updates += 1
        joint_obs = batch.joint_observations
        critic_loss = sum(F.mse_loss(q, target) for q in self.critic(joint_obs, batch.joint_actions))
        assert isinstance(critic_loss, th.Tensor)
        self.critic.optimizer.zero_grad()
        critic_loss.backward()
        self.critic.optimizer.step()
        losses = {"critic_loss": critic_loss}

        if self._n_updates % self.policy_delay == 0:
            # Decentralized actor: own observation in, own slice of the joint action out; the
            # others' actions stay as stored (Lowe et al., Eq. 5).
            own_action = self.actor(batch.observations[self.layout.agent_index])
            joint = self.policy.with_own_action(batch.joint_actions, own_action)
            actor_loss = -self.critic.q1_forward(joint_obs, joint).mean()
            self.actor.optimizer.zero_grad()
            actor_loss.backward(inputs=parameters([self.actor]))  # no gradient for the critic: it does not step
            self.actor.optimizer.step()
            losses["actor_loss"] = actor_loss
            polyak_update_all(*self._polyak_pairs, self.tau)
            polyak_update(self.critic_batch_norm_stats, self.critic_batch_norm_stats_target, 1.0)
            polyak_update(self.actor_batch_norm_stats, self.actor_batch_norm_stats_target, 1.0)
        return losses


class MADDPG(CentralizedTeam):
    """MADDPG team: one :class:`MADDPGLearner` per agent; centralized training, decentralized execution.

    >>> model = MADDPG("MlpPolicy", env, seed=0)
    >>> model.learn(100_000)

    Exploration: unless ``action_noise`` is given, each agent adds its own
    ``NormalActionNoise(0, 0.1)`` to its normalized action (pass ``action_noise=None`` for none).
    Every agent must share ``buffer_size`` and ``batch_size``. Other arguments: see
    :class:`~sb3_br.common.team.TeamAlgorithm` and SB3's ``TD3``.
    """

    learner_class = MADDPGLearner
