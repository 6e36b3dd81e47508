"""The multi-agent vec env: what the team runner sees of any PettingZoo world.

Three kinds of source are accepted and brought to one batched interface:

* a batch of worlds from :func:`envs.make_vec` (already batched: dicts of arrays with a leading
  ``n_envs`` axis, auto-reset, terminal observations in infos);
* a single PettingZoo :class:`~pettingzoo.ParallelEnv` with Box spaces (B = 1), reset here when the
  episode ends;
* ``n_envs`` copies of a PettingZoo parallel env, run through SuperSuit
  (``pettingzoo_env_to_vec_env_v1`` + ``concat_vec_envs_v1``) rather than written again.

On top of that, :class:`MultiAgentVecEnv` validates actions, maps each agent's action from the
normalized box [-1, 1]^d (what SB3 learners act and store in) to the env's own bounds, and hands
the runner a :class:`TeamStep`: per agent its own observation batch, the joint action and the joint
reward in agent order, termination and truncation kept apart, and the true next observation of
worlds that just finished (their terminal observation), ready for the replay buffers.

Agents may finish before the others, as the PettingZoo parallel API allows (an agent that
terminates or is truncated leaves ``env.agents``): the view tracks, per world, which agents are
still in the episode (:attr:`MultiAgentVecEnv.active`), hands each agent's own termination and
truncation flags over, and ends a world's episode when its last agent is done.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np
from gymnasium import spaces
from pettingzoo import ParallelEnv

# Actions may leave [-1, 1] by float round-off; anything beyond this is a caller's bug.
_ACTION_TOLERANCE = 1e-5


class BatchedParallelEnv(Protocol):
    """The batched interface of :func:`envs.make_vec` that every source is brought to."""

    possible_agents: list[str]
    num_envs: int

    def observation_space(self, agent: str) -> spaces.Space: ...

    def action_space(self, agent: str) -> spaces.Space: ...

    def reset(self, seed: int | None = None, options: dict | None = None) -> tuple[dict, dict]: ...

    def step(self, actions: dict[str, np.ndarray]) -> tuple[dict, dict, dict, dict, dict]: ...


@dataclass
class TeamStep:
    """One joint step of B worlds, as the team runner consumes it.

    :param observations: agent -> (B, obs_dim) observation to act on next; for worlds that finished
        this step, the first observation of their new episode; zeros for an agent that is out of
        its world's episode.
    :param next_observations: agent -> (B, obs_dim) observation reached by this step: equal to
        ``observations`` except where the agent's episode ended, where it is its terminal
        observation. This is the ``s_i'`` a replay buffer stores (zeros where the agent was out).
    :param joint_action: (B, sum_j d_j) normalized actions in [-1, 1], concatenated in agent order;
        zeros in the slot of an agent that was out of the episode.
    :param joint_reward: (B, N) rewards in agent order; 0 for an agent that was out of the episode.
    :param terminated: (B,) the world's episode ended this step and its last step was a terminal
        state for some agent (no bootstrap).
    :param truncated: (B,) the world's episode ended this step by a time limit only.
    :param success: (B,) the env's ``success`` info where it reports one, else False.
    :param active: (B, N) the agents that acted this step: in their world's episode before it.
    :param agent_terminated: (B, N) agent i reached a terminal state this step (no bootstrap for
        its transition).
    :param agent_truncated: (B, N) agent i was cut by a time limit this step (bootstrap through it).
    :param infos: the source env's infos, agent -> dict (arrays for batched sources).
    """

    observations: dict[str, np.ndarray]
    next_observations: dict[str, np.ndarray]
    joint_action: np.ndarray
    joint_reward: np.ndarray
    terminated: np.ndarray
    truncated: np.ndarray
    success: np.ndarray
    active: np.ndarray
    agent_terminated: np.ndarray
    agent_truncated: np.ndarray
    infos: dict[str, Any] = field(default_factory=dict)

    @property
    def dones(self) -> np.ndarray:
        """(B,) worlds whose episode ended this step, for whatever reason."""
        return self.terminated | self.truncated

    @property
    def agent_dones(self) -> np.ndarray:
        """(B, N) agents whose own episode ended this step (the world's may go on)."""
        return self.agent_terminated | self.agent_truncated


def _check_box(agent: str, space: spaces.Space, what: str) -> spaces.Box:
    if not isinstance(space, spaces.Box):
        kind = type(space).__name__
        extra = " Only Box actions are supported (continuous control)." if what == "action" else ""
        raise ValueError(f"Agent {agent!r}: {what} space must be a gymnasium Box, got {kind} {space}.{extra}")
    if what == "action" and not (np.all(np.isfinite(space.low)) and np.all(np.isfinite(space.high))):
        raise ValueError(f"Agent {agent!r}: action space {space} must have finite bounds to be normalized to [-1, 1].")
    if what == "action" and not np.all(space.low < space.high):
        # low == high would divide by a zero range when actions are scaled to [-1, 1].
        raise ValueError(f"Agent {agent!r}: action space {space} must have low < high in every dimension.")
    return space


def _check_seed(seed: Any) -> None:
    """A seed is ``None``, a non-negative integer or a sequence of them (one per world), else ``ValueError``."""
    if seed is None:
        return
    for s in seed if isinstance(seed, (list, tuple, np.ndarray)) else [seed]:
        if isinstance(s, (bool, np.bool_)) or not isinstance(s, (int, np.integer)) or s < 0:
            raise ValueError(
                f"seed must be None, a non-negative integer or a sequence of them (one per world), got {_brief(seed)}."
            )


def _worlds(rows: np.ndarray) -> str:
    """The indices where ``rows`` is True, at most ten of them."""
    worlds = np.flatnonzero(rows)
    return str(worlds[:10].tolist()) + (" ..." if worlds.size > 10 else "")


def _brief(value: Any) -> str:
    """A one-line repr of ``value`` for error messages, cut to 80 characters."""
    text = " ".join(repr(value).split())
    return text if len(text) <= 80 else text[:77] + "..."


class _SingleParallelBatch:
    """A single PettingZoo ParallelEnv seen as a batch of one world that resets itself."""

    def __init__(self, env: ParallelEnv) -> None:
        self.env = env
        self.possible_agents = list(env.possible_agents)
        self.num_envs = 1
        self.metadata = getattr(env, "metadata", {})

    def observation_space(self, agent: str) -> spaces.Space:
        return self.env.observation_space(agent)

    def action_space(self, agent: str) -> spaces.Space:
        return self.env.action_space(agent)

    def _batch(self, obs: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        return {a: np.asarray(obs[a], dtype=np.float32)[None] for a in self.possible_agents}

    def reset(self, seed: int | None = None, options: dict | None = None) -> tuple[dict, dict]:
        obs, infos = self.env.reset(seed=seed, options=options)
        return self._batch(obs), {a: {k: np.asarray([v]) for k, v in infos.get(a, {}).items()} for a in obs}

    def step(self, actions: dict[str, np.ndarray]) -> tuple[dict, dict, dict, dict, dict]:
        # Only the agents still in the episode act (PettingZoo removes the others from env.agents).
        live = list(self.env.agents)
        obs, rew, term, trunc, info = self.env.step({a: actions[a][0] for a in live})
        missing = [a for a in live if a not in obs]
        if missing:
            raise ValueError(f"Agents {missing} were in env.agents but the env's step returned no observation for them.")
        done = {a: bool(term[a] or trunc[a]) for a in live}
        unflagged = [a for a in live if not done[a] and a not in self.env.agents]
        if unflagged:
            raise ValueError(f"Agents {unflagged} left env.agents without a termination or truncation flag.")
        # An agent out of the episode: zero observation and reward, no flags (the team masks it out).
        zeros = {a: np.zeros(self.observation_space(a).shape, dtype=np.float32) for a in self.possible_agents}
        next_obs = self._batch({a: obs.get(a, zeros[a]) for a in self.possible_agents})
        infos: dict[str, dict] = {}
        for a in self.possible_agents:
            infos[a] = {k: np.asarray([v]) for k, v in info.get(a, {}).items() if np.isscalar(v)}
            infos[a]["terminal_observation"] = next_obs[a]
        if all(done.values()):  # the last agents are done: the world's episode ends
            next_obs, _ = self.reset()
        rewards = {a: np.asarray([rew.get(a, 0.0)], dtype=np.float32) for a in self.possible_agents}
        terms = {a: np.asarray([bool(term.get(a, False))]) for a in self.possible_agents}
        truncs = {a: np.asarray([bool(trunc.get(a, False))]) for a in self.possible_agents}
        return next_obs, rewards, terms, truncs, infos

    def close(self) -> None:
        self.env.close()


class _FixedAgentSet(ParallelEnv):
    """One copy of a parallel env with every possible agent in every step, as SuperSuit's vector
    wrapper needs it (``pettingzoo_env_to_vec_env_v1`` asserts that no agent ever leaves).

    An agent that left the episode gets a zero observation, reward 0 and a termination flag that
    stays set, so that SuperSuit ends the copy's episode (and resets it) when the last agent is
    done; :class:`MultiAgentVecEnv` masks the flags of agents already out. SuperSuit's own
    ``black_death_v3`` is not used: in SuperSuit 3.11 it reports one flag for all agents (an
    agent's own termination is lost), and it ends an episode only when every agent is both
    terminated and truncated, one step late with zero observations (fixed upstream in
    Farama-Foundation/SuperSuit#265, still without per-agent flags).
    """

    def __init__(self, env: ParallelEnv) -> None:
        self.env = env
        self.possible_agents = list(env.possible_agents)
        self.agents = list(self.possible_agents)
        self.metadata = getattr(env, "metadata", {})
        self.render_mode = getattr(env, "render_mode", None)

    def observation_space(self, agent: str) -> spaces.Space:
        return self.env.observation_space(agent)

    def action_space(self, agent: str) -> spaces.Space:
        return self.env.action_space(agent)

    def _fill(self, obs: dict[str, Any]) -> dict[str, Any]:
        return {a: obs[a] if a in obs else np.zeros(self.observation_space(a).shape, np.float32) for a in self.possible_agents}

    def reset(self, seed: int | None = None, options: dict | None = None) -> tuple[dict, dict]:
        obs, infos = self.env.reset(seed=seed, options=options)
        self.agents = list(self.possible_agents)
        return self._fill(obs), {a: infos.get(a, {}) for a in self.possible_agents}

    def step(self, actions: dict[str, Any]) -> tuple[dict, dict, dict, dict, dict]:
        live = list(self.env.agents)
        obs, rew, term, trunc, info = self.env.step({a: actions[a] for a in live})
        missing = [a for a in live if a not in obs]
        if missing:
            raise ValueError(f"Agents {missing} were in env.agents but the env's step returned no observation for them.")
        terms = {a: bool(term[a]) if a in live else True for a in self.possible_agents}
        truncs = {a: bool(trunc[a]) if a in live else False for a in self.possible_agents}
        rewards = {a: float(rew[a]) if a in live else 0.0 for a in self.possible_agents}
        infos = {a: dict(info.get(a, {})) if a in live else {} for a in self.possible_agents}
        return self._fill(obs), rewards, terms, truncs, infos

    def render(self) -> Any:
        return self.env.render()

    def close(self) -> None:
        self.env.close()


class _SuperSuitBatch:
    """``n_envs`` copies of a parallel env, run by SuperSuit's vector constructors.

    SuperSuit lays the copies out copy-major, agent-minor ((n_envs * N, ...)); this class reshapes
    that to one batch per agent. Known gaps handled here: it needs identical spaces for every
    agent (checked with a clear error before SuperSuit's bare assert), it puts the terminal
    observation in each slot's info only when the copy finished, its SB3 wrapper would fold
    truncation into ``done`` (the gymnasium base class used here keeps the two apart), and it
    refuses agents that leave the episode early (each copy is wrapped in :class:`_FixedAgentSet`).
    """

    def __init__(self, env: ParallelEnv, n_envs: int) -> None:
        import supersuit as ss

        self.possible_agents = list(env.possible_agents)
        first = self.possible_agents[0]
        for agent in self.possible_agents[1:]:
            for kind, get in (("observation", env.observation_space), ("action", env.action_space)):
                if get(agent) != get(first):
                    raise ValueError(
                        f"Several copies of an external env (n_envs={n_envs}) need identical {kind} spaces; "
                        f"agent {agent!r} has {get(agent)} but {first!r} has {get(first)}."
                    )
        self._obs_space = env.observation_space(first)
        self._act_space = env.action_space(first)
        self.metadata = getattr(env, "metadata", {})
        self.n_agents = len(self.possible_agents)
        self.num_envs = n_envs
        self.venv = ss.concat_vec_envs_v1(
            ss.pettingzoo_env_to_vec_env_v1(_FixedAgentSet(env)), n_envs, num_cpus=0, base_class="gymnasium"
        )

    def observation_space(self, agent: str) -> spaces.Space:
        return self._obs_space

    def action_space(self, agent: str) -> spaces.Space:
        return self._act_space

    def _split(self, flat: np.ndarray) -> dict[str, np.ndarray]:
        per_copy = np.asarray(flat).reshape(self.num_envs, self.n_agents, *np.shape(flat)[1:])
        return {a: per_copy[:, j] for j, a in enumerate(self.possible_agents)}

    def reset(self, seed: int | None = None, options: dict | None = None) -> tuple[dict, dict]:
        obs, _ = self.venv.reset(seed=seed, options=options)
        return {a: o.astype(np.float32) for a, o in self._split(obs).items()}, {a: {} for a in self.possible_agents}

    def step(self, actions: dict[str, np.ndarray]) -> tuple[dict, dict, dict, dict, dict]:
        flat = np.stack([actions[a] for a in self.possible_agents], axis=1).reshape(self.num_envs * self.n_agents, -1)
        obs, rew, term, trunc, info = self.venv.step(flat)
        next_obs = {a: o.astype(np.float32) for a, o in self._split(obs).items()}
        terminal = {a: o.copy() for a, o in next_obs.items()}
        for k, slot_info in enumerate(info):
            if "terminal_observation" in slot_info:
                b, j = divmod(k, self.n_agents)
                terminal[self.possible_agents[j]][b] = slot_info["terminal_observation"]
        infos = {a: {"terminal_observation": terminal[a]} for a in self.possible_agents}
        rewards = {a: r.astype(np.float32) for a, r in self._split(rew).items()}
        terms = {a: t.astype(bool) for a, t in self._split(term).items()}
        truncs = {a: t.astype(bool) for a, t in self._split(trunc).items()}
        return next_obs, rewards, terms, truncs, infos

    def close(self) -> None:
        self.venv.close()


def _is_batched(env: Any) -> bool:
    return hasattr(env, "num_envs") and hasattr(env, "possible_agents") and not isinstance(env, ParallelEnv)


class MultiAgentVecEnv:
    """Batched team view of a PettingZoo world, with actions normalized to [-1, 1].

    :param env: an :func:`envs.make_vec` batch, a PettingZoo ``ParallelEnv`` with Box spaces, or a
        callable returning a fresh ``ParallelEnv`` (needed for ``n_envs > 1`` copies).
    :param n_envs: number of copies of a parallel env to run through SuperSuit (1 for a batch).

    Every agent's action space, as learners see it, is ``Box(-1, 1, shape)``; :meth:`step` maps it
    to the env's own bounds (``low + (a + 1) / 2 * (high - low)``), so an env acting in [0, 1] (mpe2)
    and one acting in [-1, 1] look the same to the learners and to the replay buffers.

    Agents that finish early: an agent whose termination or truncation flag is set leaves its
    world's episode (:attr:`active` turns False for it) and comes back when the world's episode
    ends, i.e. when its last agent is done. While out, its observation is zeros, its slot of the
    joint action zeros (whatever action is passed for it) and its reward 0. A batched source must
    start a world's next episode exactly then (``envs.make_vec`` ends all agents together).
    """

    def __init__(self, env: ParallelEnv | BatchedParallelEnv | Callable[[], ParallelEnv], n_envs: int = 1) -> None:
        if isinstance(env, MultiAgentVecEnv):
            raise ValueError("env is already a MultiAgentVecEnv; pass it directly instead of wrapping it again.")
        if isinstance(n_envs, (bool, np.bool_)) or not isinstance(n_envs, (int, np.integer)) or n_envs < 1:
            raise ValueError(f"n_envs must be a positive integer, got {_brief(n_envs)}.")
        if _is_batched(env):
            if n_envs != 1:
                raise ValueError(f"env is already a batch of {env.num_envs} worlds; leave n_envs at 1, got {n_envs}.")
            self.source: Any = env
        else:
            if callable(env) and not isinstance(env, ParallelEnv):
                env = env()
            _refuse_black_death(env)
            if not isinstance(env, ParallelEnv):
                raise ValueError(
                    f"Expected a PettingZoo ParallelEnv, an envs.make_vec batch or a callable making a ParallelEnv, "
                    f"got {type(env).__name__}. Convert an AEC env with pettingzoo.utils.conversions.aec_to_parallel."
                )
            self.source = _SingleParallelBatch(env) if n_envs == 1 else _SuperSuitBatch(env, n_envs)
        self.agents: list[str] = list(self.source.possible_agents)
        if not self.agents:
            raise ValueError("The env has no agents.")
        self.num_envs: int = int(self.source.num_envs)
        self.metadata = getattr(self.source, "metadata", {})
        self.observation_spaces = {a: _check_box(a, self.source.observation_space(a), "observation") for a in self.agents}
        self.env_action_spaces = {a: _check_box(a, self.source.action_space(a), "action") for a in self.agents}
        self.action_spaces = {
            a: spaces.Box(-1.0, 1.0, shape=s.shape, dtype=np.float32) for a, s in self.env_action_spaces.items()
        }
        self.action_dims = [int(np.prod(self.action_spaces[a].shape)) for a in self.agents]
        self._low = {a: s.low.astype(np.float32) for a, s in self.env_action_spaces.items()}
        self._half_range = {a: ((s.high - s.low) / 2.0).astype(np.float32) for a, s in self.env_action_spaces.items()}
        self._active = np.ones((self.num_envs, self.n_agents), dtype=bool)

    @property
    def n_agents(self) -> int:
        """Number of agents N."""
        return len(self.agents)

    def observation_space(self, agent: str) -> spaces.Box:
        """Agent's observation space (the env's own)."""
        return self.observation_spaces[agent]

    def action_space(self, agent: str) -> spaces.Box:
        """Agent's normalized action space, ``Box(-1, 1, shape)``."""
        return self.action_spaces[agent]

    def unscale_action(self, agent: str, action: np.ndarray) -> np.ndarray:
        """Map a normalized action in [-1, 1] to the env's bounds for ``agent``."""
        return self._low[agent] + (np.asarray(action, dtype=np.float32) + 1.0) * self._half_range[agent]

    def scale_action(self, agent: str, action: np.ndarray) -> np.ndarray:
        """Map an action in the env's bounds for ``agent`` to [-1, 1] (inverse of :meth:`unscale_action`)."""
        return (np.asarray(action, dtype=np.float32) - self._low[agent]) / self._half_range[agent] - 1.0

    @property
    def active(self) -> np.ndarray:
        """(B, N) the agents in their world's episode, i.e. those that act at the next step."""
        return self._active.copy()

    def reset(self, seed: int | None = None) -> dict[str, np.ndarray]:
        """Reset every world; return agent -> (B, obs_dim) float32 observations."""
        _check_seed(seed)
        obs, _ = self.source.reset(seed=seed)
        self._active = np.ones((self.num_envs, self.n_agents), dtype=bool)
        return {a: np.asarray(obs[a], dtype=np.float32) for a in self.agents}

    def _check_actions(self, actions: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        """Fresh float32 copies of ``actions`` clipped to [-1, 1], after one-line ``ValueError``s naming the
        agent for a missing or unknown key, anything but ints and floats (numpy would parse ``"0.5"``,
        read ``True`` as 1 and drop an imaginary part), a wrong shape, NaN/inf, or a value more than
        :data:`_ACTION_TOLERANCE` outside [-1, 1] (within it, float32 rounding: clipped)."""
        if not isinstance(actions, Mapping):
            raise ValueError(f"actions must be a dict agent -> (n_envs, *action_shape) array, got {_brief(actions)}.")
        unknown = [k for k in actions if k not in self.action_spaces]
        missing = [a for a in self.agents if a not in actions]
        if unknown or missing:
            raise ValueError(f"Actions must have exactly the keys {self.agents}; unknown {unknown}, missing {missing}.")
        checked = {}
        for agent in self.agents:
            shape = (self.num_envs, *self.action_spaces[agent].shape)
            try:
                raw = np.asarray(actions[agent])
            except (TypeError, ValueError):  # ragged nested lists
                what = _brief(actions[agent])
                raise ValueError(f"Action of {agent!r} must be an array of one shape, got {what}.") from None
            if raw.dtype.kind not in "iuf":
                raise ValueError(f"Action of {agent!r} must hold ints or floats, got dtype {raw.dtype}: {_brief(raw)}.")
            if raw.shape != shape:
                raise ValueError(f"Action of {agent!r} has shape {raw.shape}, expected {shape} (n_envs, *action_shape)")
            bad = ~np.isfinite(raw).reshape(self.num_envs, -1).all(axis=1)
            if bad.any():
                raise ValueError(f"Action of {agent!r} contains NaN or inf in world(s) {_worlds(bad)}.")
            with np.errstate(over="ignore"):  # a float64 beyond float32 becomes inf: outside the box below
                act = raw.astype(np.float32, copy=False)
            size = np.abs(act).reshape(self.num_envs, -1).max(axis=1, initial=0.0)
            if np.any(size > 1.0 + _ACTION_TOLERANCE):
                raise ValueError(
                    f"Action of {agent!r} leaves the normalized box [-1, 1] in world(s) "
                    f"{_worlds(size > 1.0 + _ACTION_TOLERANCE)}: max |a| = {size.max():.6g}."
                )
            checked[agent] = np.clip(act, -1.0, 1.0)
        return checked

    def step(self, actions: dict[str, np.ndarray]) -> TeamStep:
        """Step every world with normalized actions (agent -> (B, d) in [-1, 1]).

        An agent out of its world's episode (:attr:`active` False) is not stepped: its action is
        replaced by zeros, in the joint action too.
        """
        actions = self._check_actions(actions)
        active = self._active
        for i, a in enumerate(self.agents):
            actions[a][~active[:, i]] = 0.0
        env_actions = {a: self.unscale_action(a, actions[a]) for a in self.agents}
        obs, rewards, terms, truncs, infos = self.source.step(env_actions)
        # Each agent's own flags, only where it acted; a time limit on a terminal step is a termination.
        term = np.stack([np.asarray(terms[a], dtype=bool).reshape(-1) for a in self.agents], axis=1) & active
        trunc = np.stack([np.asarray(truncs[a], dtype=bool).reshape(-1) for a in self.agents], axis=1) & active & ~term
        remaining = active & ~(term | trunc)
        world_done = ~remaining.any(axis=1)
        # A world's episode ends with its last agent; its last step says how it ended.
        terminated = world_done & term.any(axis=1)
        truncated = world_done & ~terminated
        self._active = remaining | world_done[:, None]
        observations, next_observations, joint_reward = {}, {}, []
        for i, a in enumerate(self.agents):
            o = np.asarray(obs[a], dtype=np.float32)
            nxt = np.asarray(infos.get(a, {}).get("terminal_observation", o), dtype=np.float32)
            observations[a], next_observations[a] = _zero_where_out(o, self._active[:, i]), _zero_where_out(nxt, active[:, i])
            joint_reward.append(np.where(active[:, i], np.asarray(rewards[a], dtype=np.float32).reshape(-1), 0.0))
        return TeamStep(
            observations=observations,
            next_observations=next_observations,
            joint_action=np.concatenate([actions[a].reshape(self.num_envs, -1) for a in self.agents], axis=1),
            joint_reward=np.stack(joint_reward, axis=1).astype(np.float32),
            terminated=terminated,
            truncated=truncated,
            success=self._success(infos),
            active=active.copy(),
            agent_terminated=term,
            agent_truncated=trunc,
            infos=infos,
        )

    def _success(self, infos: dict[str, Any]) -> np.ndarray:
        """(B,) the ``success`` info of the first agent that reports one (an agent out reports none)."""
        for a in self.agents:
            if "success" in infos.get(a, {}):
                return np.asarray(infos[a]["success"], dtype=bool).reshape(-1)
        return np.zeros(self.num_envs, dtype=bool)

    def render(self) -> Any:
        """Render the first world (the source env's ``render``)."""
        src = self.source
        if hasattr(src, "env"):
            return src.env.render()
        return src.render()

    def close(self) -> None:
        """Close the source env."""
        if hasattr(self.source, "close"):
            self.source.close()


def _zero_where_out(batch: np.ndarray, keep: np.ndarray) -> np.ndarray:
    """``batch`` (B, ...) with the rows of worlds where ``keep`` is False set to zero (copied only then)."""
    if keep.all():
        return batch
    return np.where(keep.reshape(-1, *([1] * (batch.ndim - 1))), batch, 0.0).astype(np.float32)


def _refuse_black_death(env: Any) -> None:
    """SuperSuit's ``black_death_v3`` hides when each agent finished (see :class:`_FixedAgentSet`): refuse it."""
    try:
        from supersuit.multiagent_wrappers.black_death import black_death_par
    except ImportError:  # without SuperSuit nobody wrapped it
        return
    inner = env
    for _ in range(64):  # wrappers chain through .env; a loop in that chain stops here
        if inner is None:
            return
        if isinstance(inner, black_death_par):
            raise ValueError(
                "The env is wrapped in supersuit.black_death_v3, which reports one done flag for all agents "
                "(each agent's own termination is lost); pass the env itself: MultiAgentVecEnv handles agents "
                "that leave the episode early."
            )
        inner = getattr(inner, "env", None)


def as_team_env(env: Any, n_envs: int = 1) -> MultiAgentVecEnv:
    """Return ``env`` as a :class:`MultiAgentVecEnv` (unchanged if it already is one)."""
    if isinstance(env, MultiAgentVecEnv):
        if n_envs != 1:
            raise ValueError("n_envs applies only when wrapping a ParallelEnv; the MultiAgentVecEnv is already built.")
        return env
    return MultiAgentVecEnv(env, n_envs=n_envs)
