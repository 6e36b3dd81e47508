"""br-TD3: best-response actor-critic on top of SB3's TD3 (Eqs. 13-18; the update in ``docs/algorithms.md``)."""

from __future__ import annotations

from collections import defaultdict
from typing import ClassVar

import torch as th
from stable_baselines3 import TD3
from stable_baselines3.common.policies import BasePolicy
from stable_baselines3.common.type_aliases import ReplayBufferSamples
from stable_baselines3.common.utils import polyak_update
from torch.nn import functional as F

from sb3_br.br_td3.policies import BRTD3Policy
from sb3_br.common.br.learner import BRLearnerMixin, BRTeam, cost_estimate


class BRTD3Learner(BRLearnerMixin, TD3):
    """One agent's br-TD3 learner: an SB3 ``TD3`` whose policy adds the native cost critic and
    the best-response networks, and whose buffer ``D_i`` holds ``(s_i, a, r, done, timeout, s_i')``.

    Extra parameters (``layout``, ``br_mode``, ``cost_estimate``): see
    :class:`~sb3_br.common.br.learner.BRLearnerMixin`; the others are TD3's.
    """

    policy_aliases: ClassVar[dict[str, type[BasePolicy]]] = {"MlpPolicy": BRTD3Policy}
    policy: BRTD3Policy

    @th.no_grad()
    def compute_targets(self, data: ReplayBufferSamples) -> tuple[th.Tensor, th.Tensor, th.Tensor]:
        """Steps 2-5 of the br-AC update (``docs/algorithms.md``): targets ``(y_int, y_nat)`` of the task and native critics and the cost ``ĉ_i``, (batch, 1) each."""
        policy = self.policy
        i = self.layout.agent_index
        cost = cost_estimate(data.rewards, i, self.cost_estimate)  # 2. Eq. 14 (GetCost)
        reward = data.rewards[:, i : i + 1]
        next_obs, not_done = data.next_observations, 1 - data.dones
        # 3. Next actions from the targets: own with clipped target-policy noise, others from π_br†.
        noise = th.randn_like(policy.own_action(data.actions)) * self.target_policy_noise
        noise = noise.clamp(-self.target_noise_clip, self.target_noise_clip)
        next_own = (self.actor_target(next_obs) + noise).clamp(-1, 1)
        next_others = self.br_target(next_obs, next_own)
        # 4. Native target, Eq. 15: a cost is minimized, so the pessimistic twin is the max.
        next_cost = th.cat(self.native_critic_target(next_obs, next_own), dim=1).max(dim=1, keepdim=True)[0]
        y_nat = cost + not_done * self.gamma * next_cost
        # 5. Task target, Eq. 16: min of the twins on the anticipated joint action.
        next_q = th.cat(self.critic_target(next_obs, policy.joint_action(next_own, next_others)), dim=1)
        y_int = reward + not_done * self.gamma * next_q.min(dim=1, keepdim=True)[0]
        return y_int, y_nat, cost

    def train(self, gradient_steps: int, batch_size: int = 100) -> None:
        """br-TD3 update, steps 1-6 of ``docs/algorithms.md`` (Eqs. 14-18), ``gradient_steps`` times."""
        policy = self.policy
        self.policy.set_training_mode(True)
        self._update_learning_rate(
            [self.actor.optimizer, self.critic.optimizer, self.native_critic.optimizer, self.br.optimizer]
        )
        losses: defaultdict[str, list[float]] = defaultdict(list)
        for _ in range(gradient_steps):
            self._n_updates += 1
            # 1. A batch of (s_i, a, r, d, s_i') from D_i: a and r are joint.
            data = self.replay_buffer.sample(batch_size, env=self._vec_normalize_env)  # type: ignore[union-attr]
            obs = data.observations
            own_action = policy.own_action(data.actions)
            # 2.-5. Cost estimate (Eq. 14) and the two critics' targets (Eqs. 15, 16).
            y_int, y_nat, cost = self.compute_targets(data)

            # 4./5. Regress both twins of each critic; the task critic on the stored joint action.
            critic_loss = sum(F.mse_loss(q, y_int) for q in self.critic(obs, data.actions))
            native_loss = sum(F.mse_loss(q, y_nat) for q in self.native_critic(obs, own_action))
            for net, loss in ((self.critic, critic_loss), (self.native_critic, native_loss)):
                net.optimizer.zero_grad()
                loss.backward()  # type: ignore[union-attr]
                net.optimizer.step()
            losses["critic_loss"].append(critic_loss.item())
            losses["native_critic_loss"].append(native_loss.item())
            losses["cost_mean"].append(cost.mean().item())

            # 6. Delayed policy updates.
            if self._n_updates % self.policy_delay == 0:
                # Leader: the gradient reaches ã_i also through π_br's input (it anticipates the
                # response); only the actor's optimizer steps.
                act = self.actor(obs)
                q_int = self.critic.q1_forward(obs, policy.joint_action(act, self.br(obs, act)))
                q_nat = self.native_critic.q1_forward(obs, act)
                actor_loss = -(q_int - q_nat).mean()
                self.actor.optimizer.zero_grad()
                actor_loss.backward()
                self.actor.optimizer.step()
                # Followers (cooperative): maximize Q_int given the leader's (detached) action.
                act = act.detach()
                br_loss = -self.critic.q1_forward(obs, policy.joint_action(act, self.br(obs, act))).mean()
                self.br.optimizer.zero_grad()
                br_loss.backward()
                self.br.optimizer.step()
                losses["actor_loss"].append(actor_loss.item())
                losses["br_loss"].append(br_loss.item())
                for net, target in (
                    (self.critic, self.critic_target),
                    (self.native_critic, self.native_critic_target),
                    (self.actor, self.actor_target),
                    (self.br, self.br_target),
                ):
                    polyak_update(net.parameters(), target.parameters(), self.tau)

        self._record_losses(losses)


class BRTD3(BRTeam):
    """br-TD3 team: one :class:`BRTD3Learner` per agent, trained decentralized in lockstep.

    >>> model = BRTD3("MlpPolicy", env, br_mode="dyadic", seed=0)
    >>> model.learn(100_000)

    :param br_mode: ``"dyadic"`` or ``"nature"``
    :param cost_estimate: ``"max"`` (default) or ``"paper_min"``
    Other arguments: see :class:`~sb3_br.common.team.TeamAlgorithm` and SB3's ``TD3``.
    """

    learner_class = BRTD3Learner
