"""Which part of a learner fails on the max-of-two-quadratics game, where the truth is known in closed form.

On ``DifferentialGame-v0`` (:mod:`envs.payoff`) every agent receives ``r(a) = max(f_0(a), f_1(a))``: a
wide hill around a local peak and a narrow one around the global peak. A team can miss the global
peak in four places, in this order:

1. **data**: agent i's critic values the local peak at least as high as the global one, and its
   buffer holds (almost) no joint action in the global basin (under :data:`MIN_DATA_SHARE`);
2. **critic**: the same misjudgement on enough data;
3. **head** (br-AC only): π_br's prediction at the leader's global action is not the global response;
4. **leader**: the actor's greedy action does not reach the global basin although 1-3 hold (for a
   learner without a best response: relative overgeneralization, the actor follows its own gradient).

:class:`GameDiagnostics` measures each after every evaluation of a run (a child of
:class:`~sb3_br.common.callbacks.TeamEvalCallback`) and hands the history to ``evaluations.npz``
(arrays ``game_*``, one row per evaluation, one column per agent); :func:`failure_stage` reads a
run's last row. What is measured per agent i (the constant observation of the game as ``s``):

- ``game_joint_action``: agent i's greedy action, in the game's units (``action_scale`` times it);
- ``game_data_global``: the share of agent i's buffer rows whose joint action lies in the global basin;
- ``game_q_global``, ``game_q_local``: agent i's critic at the global and at the local peak, against
  the true ``r`` there (``heights``): a br-AC or centralized critic at the joint peak
  (``Q(s, (c, ..., c))``), an independent one at its own action ``c`` (its value averages over the
  teammates' behaviour, which no closed form gives);
- ``game_head_global`` (br-AC only, else NaN): the true reward of π_br's response to the leader's own
  global action, ``r(c_global, π_br(s, c_global))`` (the global peak's height when the head finds it);
- ``game_head_error`` (br-AC only): mean distance, over a grid of leader actions, between π_br's
  prediction and the true best response (every other agent at the centre of the hill that pays more);
- ``game_leader_value``: the true Stackelberg value ``V(a_i) = max over a_-i of r`` at the argmax
  of the learner's own estimate of it on the grid (br-AC: ``Q(s, (a_i, π_br(s, a_i)))``; centralized:
  ``Q`` with the others at their greedy actions; independent: ``Q(s, a_i)``).

An on-policy team (IPPO, MAPPO, SB3's PPO) keeps no replay buffer and its value function reads no
action, so only ``game_joint_action`` is measured for it (``actions_only``): where it ends, not why.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np
import torch as th
from stable_baselines3.common.callbacks import BaseCallback

GRID = 81
# A critic that misses the global peak lacked the data when fewer rows than this share lie in the global
# basin. Uniform joint actions put about 3.9% there on the default game (a disc of radius √5 in [-10, 10]²):
# a quarter of that. (A critic can hold the peak on less: br-TD3's did on about 0.7%.)
MIN_DATA_SHARE = 0.01
STAGES = ("data", "critic", "head", "leader", "none")
KEYS = ("game_joint_action", "game_data_global", "game_q_global", "game_q_local", "game_head_global",
        "game_head_error", "game_leader_value")


def _kind(learner: Any) -> str:
    """``"br"``, ``"centralized"`` or ``"independent"``: what agent i's critic reads."""
    from sb3_br.common.br.learner import BRLearnerMixin
    from sb3_br.common.centralized.learner import CentralizedLearnerMixin

    if isinstance(learner, BRLearnerMixin):
        return "br" if learner.br is not None else "br_without_response"
    if isinstance(learner, CentralizedLearnerMixin):
        return "centralized"
    return "independent"


class GameDiagnostics(BaseCallback):
    """Measure the four stages of the module docstring after every evaluation (as the
    ``callback_after_eval`` of a :class:`~sb3_br.common.callbacks.TeamEvalCallback`, which adds
    :meth:`evaluation_arrays` to its ``evaluations.npz``).

    :param payoff: the game's payoff (:class:`envs.payoff.TwoQuadratics`, the env's ``payoff``)
    :param action_scale: the game's ``action_scale`` (a normalized action times it is played)
    :param grid: points of the own-action grid of the head and leader stages
    :param actions_only: measure only ``game_joint_action``, from the team's ``predict_normalized`` (an
        on-policy team: no replay buffer, no action-value critic)
    """

    def __init__(self, payoff: Any, action_scale: float, grid: int = GRID, actions_only: bool = False,
                 verbose: int = 0) -> None:
        super().__init__(verbose=verbose)
        self.payoff = payoff
        self.scale = float(action_scale)
        self.grid = int(grid)
        self.actions_only = bool(actions_only)
        self.history: dict[str, list[np.ndarray]] = {key: [] for key in KEYS}

    @classmethod
    def for_env(cls, env: Any, actions_only: bool = False) -> GameDiagnostics | None:
        """The diagnostics of ``env``'s game when it is one (it has ``payoff`` and ``action_scale``), else ``None``."""
        seen = 0
        while env is not None and seen < 10:
            if hasattr(env, "payoff") and hasattr(env, "action_scale"):  # the game's envs, single and batched
                return cls(env.payoff, env.action_scale, actions_only=actions_only)
            env = getattr(env, "venv", None) or getattr(env, "env", None) or getattr(env, "unwrapped_env", None)
            seen += 1
        return None

    def _on_step(self) -> bool:
        row = self.greedy_actions() if self.actions_only else self.measure()
        for key, value in row.items():
            self.history[key].append(value)
        return True

    def evaluation_arrays(self) -> dict[str, np.ndarray]:
        """The history as arrays (evaluations, agents), for ``evaluations.npz``."""
        return {key: np.asarray(values, dtype=np.float64) for key, values in self.history.items() if values}

    # ------------------------------------------------------------------ the measures
    def true_reward(self, joint: np.ndarray) -> np.ndarray:
        """``r`` of joint actions in the game's units, shape (..., N) -> (...)."""
        return self.payoff.evaluate(joint, axes=(-1,))[2]

    def best_response(self, own: np.ndarray, n_others: int) -> np.ndarray:
        """The true best response to own actions ``own`` (game units, (G,)): every other agent at the
        centre of the hill whose value ``h_m − (a_i − c_m)²/w_m`` is the larger, (G, n_others)."""
        (h0, h1), (c0, c1), (w0, w1) = self.payoff.heights, self.payoff.centres, self.payoff.widths
        local, global_ = h0 - (own - c0) ** 2 / w0, h1 - (own - c1) ** 2 / w1
        return np.repeat(np.where(global_ > local, c1, c0)[:, None], n_others, axis=1)

    def greedy_actions(self) -> dict[str, np.ndarray]:
        """``game_joint_action`` alone, read through the team's ``predict_normalized`` (any team)."""
        team = self.model
        obs = {name: np.zeros((1, *team.observation_spaces[name].shape), dtype=np.float32) for name in team.agent_names}
        actions = team.predict_normalized(obs, deterministic=True)
        joint = [float(np.asarray(actions[name]).reshape(-1)[0]) * self.scale for name in team.agent_names]
        return {"game_joint_action": np.asarray(joint, dtype=np.float64)}

    def measure(self) -> dict[str, np.ndarray]:
        """One row of every key: an entry per agent."""
        team = self.model
        names = list(team.agent_names)
        learners = [team.agents[name] for name in names]
        n = len(names)
        obs = [th.zeros((1, *learner.observation_space.shape), device=learner.device) for learner in learners]
        with th.no_grad():
            greedy = [learner.policy._predict(o, deterministic=True).reshape(1, -1) for learner, o in zip(learners, obs)]
        joint_greedy = th.cat(greedy, dim=1)
        c_local, c_global = (c / self.scale for c in self.payoff.centres)
        row: dict[str, list[float]] = {key: [] for key in KEYS}
        for i, learner in enumerate(learners):
            kind = _kind(learner)
            row["game_joint_action"].append(float(greedy[i].reshape(-1)[0]) * self.scale)
            joint = self._buffer_joint_actions(learners, i)
            share = float("nan") if joint is None else float(self.payoff.in_global_basin(self.true_reward(joint)).mean())
            row["game_data_global"].append(share)
            value = self._value_fn(learner, kind, obs, i, joint_greedy)
            for key, centre in (("game_q_global", c_global), ("game_q_local", c_local)):
                row[key].append(value(th.full((1, n if kind != "independent" else 1), centre)))
            head_global, head_error = self._head(learner, kind, obs[i], n)
            row["game_head_global"].append(head_global)
            row["game_head_error"].append(head_error)
            row["game_leader_value"].append(self._leader(learner, kind, obs, i, joint_greedy, n))
        return {key: np.asarray(values, dtype=np.float64) for key, values in row.items()}

    def _buffer_joint_actions(self, learners: list[Any], i: int) -> np.ndarray | None:
        """The joint actions of the rows agent i's buffer holds (game units, (rows, N)): a br-AC
        buffer stores them; the independent and centralized learners' buffers are filled in
        lockstep, so their rows line up and the joint action is theirs side by side."""
        own = learners[i].replay_buffer
        size = own.buffer_size if own.full else own.pos
        if size == 0:
            return None
        if _kind(learners[i]).startswith("br"):
            joint = own.actions[:size]
        else:
            joint = np.concatenate([learner.replay_buffer.actions[:size] for learner in learners], axis=-1)
        return joint.reshape(-1, joint.shape[-1]).astype(np.float64) * self.scale

    def _value_fn(self, learner: Any, kind: str, obs: list[th.Tensor], i: int, joint_greedy: th.Tensor) -> Any:
        """Agent i's critic as a function of (rows, N) normalized joint actions (independent: (rows, 1)
        own actions) -> float of the first row."""
        critic = learner.critic

        def value(actions: th.Tensor) -> float:
            with th.no_grad():
                rows = actions.shape[0]
                if kind == "centralized":
                    s = th.cat(obs, dim=1).expand(rows, -1)
                else:
                    s = obs[i].expand(rows, -1)
                return float(critic.q1_forward(s, actions.float())[0, 0])

        return value

    def _head(self, learner: Any, kind: str, obs: th.Tensor, n: int) -> tuple[float, float]:
        """``(r(c_global, π_br(s, c_global)), mean |π_br − true best response| over the grid)``, NaN without a head."""
        if kind != "br":
            return float("nan"), float("nan")
        c_global = self.payoff.centres[1]
        own = np.linspace(-1.0, 1.0, self.grid)
        with th.no_grad():
            s = obs.expand(self.grid, -1)
            predicted = learner.br(s, th.as_tensor(own[:, None], dtype=th.float32)).numpy().astype(np.float64) * self.scale
            at_global = learner.br(obs, th.full((1, 1), c_global / self.scale)).numpy().astype(np.float64) * self.scale
        truth = self.best_response(own * self.scale, n - 1)
        joint = np.concatenate([[c_global], at_global[0]])
        return float(self.true_reward(joint)), float(np.abs(predicted - truth).mean())

    def _leader(self, learner: Any, kind: str, obs: list[th.Tensor], i: int, joint_greedy: th.Tensor, n: int) -> float:
        """The true Stackelberg value at the argmax of the learner's own estimate of it over the grid."""
        own = th.linspace(-1.0, 1.0, self.grid).reshape(-1, 1)
        with th.no_grad():
            if kind == "independent":
                estimate = learner.critic.q1_forward(obs[i].expand(self.grid, -1), own)
            else:
                if kind == "br":
                    others = learner.br(obs[i].expand(self.grid, -1), own)
                else:  # the others at their greedy actions
                    others = th.cat([joint_greedy[:, :i], joint_greedy[:, i + 1:]], dim=1).expand(self.grid, -1)
                joint = th.cat([others[:, :i], own, others[:, i:]], dim=1)
                s = th.cat(obs, dim=1) if kind == "centralized" else obs[i]
                estimate = learner.critic.q1_forward(s.expand(self.grid, -1), joint)
        best = float(own[int(estimate.argmax())]) * self.scale
        return float(self.true_reward(np.concatenate([[best], self.best_response(np.array([best]), n - 1)[0]])))


def failure_stage(arrays: Mapping[str, np.ndarray], payoff: Any) -> str:
    """The first stage of the module docstring that fails at a run's last evaluation (the team's
    view: a stage fails when it fails for any agent), or ``"none"`` when the team's greedy joint
    action lies in the global basin.

    :param arrays: a run's ``game_*`` arrays (``evaluations.npz``)
    :param payoff: the game's payoff (:class:`envs.payoff.TwoQuadratics`)
    """
    last = {key: np.asarray(arrays[key], dtype=np.float64)[-1] for key in KEYS if key in arrays}
    if len(last) != len(KEYS):
        raise ValueError(f"these arrays lack the game diagnostics {sorted(set(KEYS) - set(last))}")
    if bool(payoff.in_global_basin(payoff.evaluate(last["game_joint_action"], axes=(-1,))[2])):
        return "none"
    if bool((last["game_q_global"] <= last["game_q_local"]).any()):
        # A critic that misses the peak on scarce data lacked the data; on enough data, it failed itself.
        return "data" if bool((last["game_data_global"] < MIN_DATA_SHARE).any()) else "critic"
    head = last["game_head_global"]
    if not np.isnan(head).all() and bool((np.nan_to_num(head, nan=np.inf) <= payoff.threshold).any()):
        return "head"
    return "leader"
