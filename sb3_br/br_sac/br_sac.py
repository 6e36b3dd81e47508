"""br-SAC: best-response actor-critic on top of SB3's SAC (Eqs. 13-18; the update in ``docs/algorithms.md``)."""

from __future__ import annotations

from collections import defaultdict
from typing import Any, ClassVar

import torch as th
from stable_baselines3 import SAC
from stable_baselines3.common.policies import BasePolicy
from stable_baselines3.common.type_aliases import ReplayBufferSamples
from stable_baselines3.common.utils import polyak_update
from torch.nn import functional as F

from sb3_br.br_sac.policies import BRSACPolicy
from sb3_br.common.br.learner import BRLearnerMixin, BRTeam, cost_estimate


class BRSACLearner(BRLearnerMixin, SAC):
    """One agent's br-SAC learner: an SB3 ``SAC`` whose policy adds the native cost critic and
    the best-response networks, and whose buffer ``D_i`` holds ``(s_i, a, r, done, timeout, s_i')``.

    The entropy coefficient is learned from α0 = 0.2 (``ent_coef="auto_0.2"``, step 7 in ``docs/algorithms.md``)
    with target entropy ``-d``. Extra parameters: see
    :class:`~sb3_br.common.br.learner.BRLearnerMixin`; the others are SAC's.
    """

    policy_aliases: ClassVar[dict[str, type[BasePolicy]]] = {"MlpPolicy": BRSACPolicy}
    policy: BRSACPolicy
    default_kwargs: ClassVar[dict[str, Any]] = {**BRLearnerMixin.default_kwargs, "ent_coef": "auto_0.2"}

    def _entropy_step(self, log_prob: th.Tensor) -> th.Tensor:
        """SB3's entropy-coefficient update; returns α for this step (detached)."""
        if self.ent_coef_optimizer is None or self.log_ent_coef is None:
            return self.ent_coef_tensor
        ent_coef = th.exp(self.log_ent_coef.detach())
        ent_coef_loss = -(self.log_ent_coef * (log_prob + self.target_entropy).detach()).mean()
        self.ent_coef_optimizer.zero_grad()
        ent_coef_loss.backward()
        self.ent_coef_optimizer.step()
        self._last_ent_coef_loss = ent_coef_loss.item()
        return ent_coef

    @th.no_grad()
    def compute_targets(self, data: ReplayBufferSamples, ent_coef: th.Tensor) -> tuple[th.Tensor, th.Tensor, th.Tensor]:
        """Steps 2-5 of the br-AC update (``docs/algorithms.md``): targets ``(y_int, y_nat)`` of the task and native critics and the cost ``ĉ_i``, (batch, 1) each."""
        policy = self.policy
        i = self.layout.agent_index
        cost = cost_estimate(data.rewards, i, self.cost_estimate)  # 2. Eq. 14 (GetCost)
        reward = data.rewards[:, i : i + 1]
        next_obs, not_done = data.next_observations, 1 - data.dones
        # 3. Next own action sampled from the current policy; the others' from π_br†.
        next_own, next_log_prob = self.actor.action_log_prob(next_obs)
        next_others = self.br_target(next_obs, next_own)
        # 4. Native target, Eq. 15: max of the twins (pessimistic for a cost), no entropy term.
        next_cost = th.cat(self.native_critic_target(next_obs, next_own), dim=1).max(dim=1, keepdim=True)[0]
        y_nat = cost + not_done * self.gamma * next_cost
        # 5. Task target, Eq. 16, with the entropy term (br-SAC only).
        next_q = th.cat(self.critic_target(next_obs, policy.joint_action(next_own, next_others)), dim=1)
        soft_q = next_q.min(dim=1, keepdim=True)[0] - ent_coef * next_log_prob.reshape(-1, 1)
        y_int = reward + not_done * self.gamma * soft_q
        return y_int, y_nat, cost

    def train(self, gradient_steps: int, batch_size: int = 64) -> None:
        """br-SAC update, steps 1-7 of ``docs/algorithms.md`` (Eqs. 14-18), ``gradient_steps`` times."""
        policy = self.policy
        self.policy.set_training_mode(True)
        optimizers = [self.actor.optimizer, self.critic.optimizer, self.native_critic.optimizer, self.br.optimizer]
        if self.ent_coef_optimizer is not None:
            optimizers.append(self.ent_coef_optimizer)
        self._update_learning_rate(optimizers)
        losses: defaultdict[str, list[float]] = defaultdict(list)
        for gradient_step in range(gradient_steps):
            # 1. A batch of (s_i, a, r, d, s_i') from D_i: a and r are joint.
            data = self.replay_buffer.sample(batch_size, env=self._vec_normalize_env)  # type: ignore[union-attr]
            obs = data.observations
            own_action = policy.own_action(data.actions)
            # 7. Entropy coefficient (learned, target entropy -d), from the current policy's log-prob.
            act_pi, log_prob = self.actor.action_log_prob(obs)
            log_prob = log_prob.reshape(-1, 1)
            ent_coef = self._entropy_step(log_prob)
            losses["ent_coef"].append(ent_coef.item())
            if self.ent_coef_optimizer is not None:
                losses["ent_coef_loss"].append(self._last_ent_coef_loss)

            # 2.-5. Cost estimate (Eq. 14) and the two critics' targets (Eqs. 15, 16).
            y_int, y_nat, cost = self.compute_targets(data, ent_coef)

            # 4./5. Regress both twins of each critic (0.5 · MSE as SB3's SAC); task critic on the stored joint action.
            critic_loss = 0.5 * sum(F.mse_loss(q, y_int) for q in self.critic(obs, data.actions))
            native_loss = 0.5 * sum(F.mse_loss(q, y_nat) for q in self.native_critic(obs, own_action))
            for net, loss in ((self.critic, critic_loss), (self.native_critic, native_loss)):
                net.optimizer.zero_grad()
                loss.backward()  # type: ignore[union-attr]
                net.optimizer.step()
            losses["critic_loss"].append(critic_loss.item())  # type: ignore[union-attr]
            losses["native_critic_loss"].append(native_loss.item())  # type: ignore[union-attr]
            losses["cost_mean"].append(cost.mean().item())

            # 6. Leader: reparameterized ã_i, the others' anticipated response through π_br;
            # min of the task twins, max of the cost twins. Only the actor's optimizer steps.
            q_int = th.cat(self.critic(obs, policy.joint_action(act_pi, self.br(obs, act_pi))), dim=1)
            q_nat = th.cat(self.native_critic(obs, act_pi), dim=1)
            actor_loss = (
                ent_coef * log_prob - q_int.min(dim=1, keepdim=True)[0] + q_nat.max(dim=1, keepdim=True)[0]
            ).mean()
            self.actor.optimizer.zero_grad()
            actor_loss.backward()
            self.actor.optimizer.step()
            # Followers (cooperative): maximize Q_int,1 given the leader's (detached) action.
            act = act_pi.detach()
            br_loss = -self.critic.q1_forward(obs, policy.joint_action(act, self.br(obs, act))).mean()
            self.br.optimizer.zero_grad()
            br_loss.backward()
            self.br.optimizer.step()
            losses["actor_loss"].append(actor_loss.item())
            losses["br_loss"].append(br_loss.item())

            if gradient_step % self.target_update_interval == 0:
                for net, target in (
                    (self.critic, self.critic_target),
                    (self.native_critic, self.native_critic_target),
                    (self.br, self.br_target),
                ):
                    polyak_update(net.parameters(), target.parameters(), self.tau)

        self._n_updates += gradient_steps
        self._record_losses(losses)


class BRSAC(BRTeam):
    """br-SAC team: one :class:`BRSACLearner` per agent, trained decentralized in lockstep.

    >>> model = BRSAC("MlpPolicy", env, br_mode="nature", seed=0)
    >>> model.learn(100_000)

    :param br_mode: ``"dyadic"`` or ``"nature"``
    :param cost_estimate: ``"max"`` (default) or ``"paper_min"``
    Other arguments: see :class:`~sb3_br.common.team.TeamAlgorithm` and SB3's ``SAC``.
    """

    learner_class = BRSACLearner
