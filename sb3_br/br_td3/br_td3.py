"""br-TD3: best-response actor-critic on top of SB3's TD3 (SPEC §2, Eqs. 13-18)."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, ClassVar

import numpy as np
import torch as th
from stable_baselines3 import TD3
from stable_baselines3.common.policies import BasePolicy
from stable_baselines3.common.utils import polyak_update
from torch.nn import functional as F

from sb3_br.br_td3.policies import BRTD3Policy
from sb3_br.common.br_policy import BR_MODES, COST_ESTIMATES, cost_estimate
from sb3_br.common.buffers import JointReplayBuffer
from sb3_br.common.learner import store_joint_transition
from sb3_br.common.team import TeamAlgorithm


class BRTD3Learner(TD3):
    """One agent's br-TD3 learner: an SB3 ``TD3`` whose policy adds the native cost critic and
    the best-response networks, and whose buffer ``D_i`` holds ``(s_i, a, r, done, timeout, s_i')``.

    :param action_dims: action size of every agent, agent order
    :param agent_index: this agent's index i
    :param br_mode: ``"dyadic"`` (N-1 networks, Eq. 18) or ``"nature"`` (one network, Eq. 17)
    :param cost_estimate: ``"max"`` (``max(mean r - r_i, 0)``, default) or ``"paper_min"`` (Eq. 14 as printed)
    Other parameters are TD3's.
    """

    policy_aliases: ClassVar[dict[str, type[BasePolicy]]] = {"MlpPolicy": BRTD3Policy}
    policy: BRTD3Policy

    def __init__(
        self,
        policy: str | type[BRTD3Policy],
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
            raise ValueError("br-TD3 uses one-step targets (Eqs. 15-16); n_steps must be 1.")
        super().__init__(policy, env, *args, _init_setup_model=False, **kwargs)
        self.action_dims = [int(d) for d in action_dims]
        self.agent_index = int(agent_index)
        self.br_mode = br_mode
        self.cost_estimate = cost_estimate
        if _init_setup_model:
            self._setup_model()

    def _setup_model(self) -> None:
        if len(self.action_dims) < 2:
            raise ValueError(f"br-TD3 needs a team of at least 2 agents, got action_dims={self.action_dims}.")
        layout = {"action_dims": self.action_dims, "agent_index": self.agent_index}
        self.replay_buffer_class = JointReplayBuffer
        self.replay_buffer_kwargs = {**self.replay_buffer_kwargs, **layout}
        self.policy_kwargs = {**self.policy_kwargs, **layout, "br_mode": self.br_mode}
        super()._setup_model()

    def _create_aliases(self) -> None:
        super()._create_aliases()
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
        store_joint_transition(self, obs, next_obs, joint_action, joint_reward, terminated, truncated)

    def train(self, gradient_steps: int, batch_size: int = 100) -> None:
        """br-TD3 update, SPEC §2 steps 1-6, ``gradient_steps`` times."""
        policy = self.policy
        i = self.agent_index
        self.policy.set_training_mode(True)
        self._update_learning_rate(
            [self.actor.optimizer, self.critic.optimizer, self.native_critic.optimizer, self.br.optimizer]
        )
        losses: dict[str, list[float]] = {"critic": [], "native_critic": [], "actor": [], "br": [], "cost": []}
        for _ in range(gradient_steps):
            self._n_updates += 1
            # 1. A batch of (s_i, a, r, d, s_i') from D_i: a and r are joint.
            data = self.replay_buffer.sample(batch_size, env=self._vec_normalize_env)  # type: ignore[union-attr]
            obs, next_obs, dones = data.observations, data.next_observations, data.dones
            own_action = policy.own_action(data.actions)
            # 2. Cost estimate, Eq. 14 (GetCost).
            cost = cost_estimate(data.rewards, i, self.cost_estimate)
            reward = data.rewards[:, i : i + 1]

            with th.no_grad():
                # 3. Next actions from the targets: own with clipped target-policy noise, others from π_br†.
                noise = own_action.clone().normal_(0, self.target_policy_noise)
                noise = noise.clamp(-self.target_noise_clip, self.target_noise_clip)
                next_own = (self.actor_target(next_obs) + noise).clamp(-1, 1)
                next_others = self.br_target(next_obs, next_own)
                # 4. Native target, Eq. 15: a cost is minimized, so the pessimistic twin is the max.
                next_cost = th.cat(self.native_critic_target(next_obs, next_own), dim=1).max(dim=1, keepdim=True)[0]
                y_nat = cost + (1 - dones) * self.gamma * next_cost
                # 5. Task target, Eq. 16: min of the twins on the anticipated joint action.
                next_joint = policy.joint_action(next_own, next_others)
                next_q = th.cat(self.critic_target(next_obs, next_joint), dim=1).min(dim=1, keepdim=True)[0]
                y_int = reward + (1 - dones) * self.gamma * next_q

            # 4./5. Regress both twins of each critic; the task critic on the stored joint action.
            critic_loss = sum(F.mse_loss(q, y_int) for q in self.critic(obs, data.actions))
            native_loss = sum(F.mse_loss(q, y_nat) for q in self.native_critic(obs, own_action))
            for net, loss in ((self.critic, critic_loss), (self.native_critic, native_loss)):
                net.optimizer.zero_grad()
                loss.backward()  # type: ignore[union-attr]
                net.optimizer.step()
            losses["critic"].append(critic_loss.item())
            losses["native_critic"].append(native_loss.item())
            losses["cost"].append(cost.mean().item())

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
                losses["actor"].append(actor_loss.item())
                losses["br"].append(br_loss.item())
                for net, target in (
                    (self.critic, self.critic_target),
                    (self.native_critic, self.native_critic_target),
                    (self.actor, self.actor_target),
                    (self.br, self.br_target),
                ):
                    polyak_update(net.parameters(), target.parameters(), self.tau)

        self.logger.record("train/n_updates", self._n_updates, exclude="tensorboard")
        for key, name in (("critic", "critic_loss"), ("native_critic", "native_critic_loss"), ("actor", "actor_loss"),
                          ("br", "br_loss"), ("cost", "cost_mean")):
            if losses[key]:
                self.logger.record(f"train/{name}", float(np.mean(losses[key])))

    def _excluded_save_params(self) -> list[str]:
        return [*super()._excluded_save_params(), "native_critic", "native_critic_target", "br", "br_target"]

    def _get_torch_save_params(self) -> tuple[list[str], list[str]]:
        state_dicts, tensors = super()._get_torch_save_params()
        return [*state_dicts, "native_critic.optimizer", "br.optimizer"], tensors


class BRTD3(TeamAlgorithm):
    """br-TD3 team: one :class:`BRTD3Learner` per agent, trained decentralized in lockstep.

    >>> model = BRTD3("MlpPolicy", env, br_mode="dyadic", seed=0)
    >>> model.learn(100_000)

    :param br_mode: ``"dyadic"`` or ``"nature"``
    :param cost_estimate: ``"max"`` (default) or ``"paper_min"``
    Other arguments: see :class:`~sb3_br.common.team.TeamAlgorithm` and SB3's ``TD3``.
    """

    learner_class = BRTD3Learner

    def __init__(
        self, policy: str | type, env: Any, br_mode: str = "dyadic", cost_estimate: str = "max", **kwargs: Any
    ) -> None:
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
