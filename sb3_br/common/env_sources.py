"""Every source of worlds brought to one batched interface (:class:`BatchedParallelEnv`), as the team's
view (:class:`~sb3_br.common.vec_env.MultiAgentVecEnv`) reads it.

Three kinds of source are accepted:

* a batch of worlds from :func:`envs.make_vec` (already batched: dicts of arrays with a leading
  ``n_envs`` axis, auto-reset, terminal observations in infos), used as it is (:func:`is_batched`);
* a single PettingZoo :class:`~pettingzoo.ParallelEnv` with Box spaces (B = 1), reset here when the
  episode ends (:class:`SingleParallelBatch`);
* ``n_envs`` copies of a PettingZoo parallel env, run through SuperSuit
  (``pettingzoo_env_to_vec_env_v1`` + ``concat_vec_envs_v1``) rather than written again
  (:class:`SuperSuitBatch`, each copy in a :class:`FixedAgentSet`).
"""

from __future__ import annotations

from typing import Any, Protocol

import numpy as np
from gymnasium import spaces
from pettingzoo import ParallelEnv


class BatchedParallelEnv(Protocol):
    """The batched interface of :func:`envs.make_vec` that every source is brought to."""

    possible_agents: list[str]
    num_envs: int

    def observation_space(self, agent: str) -> spaces.Space: ...

    def action_space(self, agent: str) -> spaces.Space: ...

    def reset(self, seed: int | None = None, options: dict | None = None) -> tuple[dict, dict]: ...

    def step(self, actions: dict[str, np.ndarray]) -> tuple[dict, dict, dict, dict, dict]: ...


def is_batched(env: Any) -> bool:
    """Whether ``env`` is already a batch of worlds (an :func:`envs.make_vec` batch), not a ParallelEnv to wrap."""
    return hasattr(env, "num_envs") and hasattr(env, "possible_agents") and not isinstance(env, ParallelEnv)


class SingleParallelBatch:
    """A single PettingZoo ParallelEnv seen as a batch of one world that resets itself."""

    def __init__(self, env: ParallelEnv) -> None:
        self.env = env
        self.possible_agents = list(env.possible_agents)
        self.num_envs = 1
        self.metadata = getattr(env, "metadata", {})
        # What an agent out of the episode observes, made once (the team masks it out); read-only, as
        # every step hands out views of it.
        self._zeros = {a: np.zeros(env.observation_space(a).shape, dtype=np.float32) for a in self.possible_agents}
        for zeros in self._zeros.values():
            zeros.setflags(write=False)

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
        zeros = self._zeros
        next_obs = self._batch({a: obs.get(a, zeros[a]) for a in self.possible_agents})
        infos: dict[str, dict] = {}
        rewards, terms, truncs = {}, {}, {}
        for a in self.possible_agents:
            own = info.get(a)
            infos[a] = {k: np.asarray([v]) for k, v in own.items() if np.isscalar(v)} if own else {}
            infos[a]["terminal_observation"] = next_obs[a]
            rewards[a] = np.asarray([rew.get(a, 0.0)], dtype=np.float32)
            terms[a] = np.asarray([bool(term.get(a, False))])
            truncs[a] = np.asarray([bool(trunc.get(a, False))])
        if all(done.values()):  # the last agents are done: the world's episode ends
            next_obs, _ = self.reset()
        return next_obs, rewards, terms, truncs, infos

    def close(self) -> None:
        self.env.close()


class FixedAgentSet(ParallelEnv):
    """One copy of a parallel env with every possible agent in every step, as SuperSuit's vector
    wrapper needs it (``pettingzoo_env_to_vec_env_v1`` asserts that no agent ever leaves).

    An agent that left the episode gets a zero observation, reward 0 and a termination flag that
    stays set, so that SuperSuit ends the copy's episode (and resets it) when the last agent is
    done; :class:`~sb3_br.common.vec_env.MultiAgentVecEnv` masks the flags of agents already out. SuperSuit's own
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


class SuperSuitBatch:
    """``n_envs`` copies of a parallel env, run by SuperSuit's vector constructors.

    SuperSuit lays the copies out copy-major, agent-minor ((n_envs * N, ...)); this class reshapes
    that to one batch per agent. Known gaps handled here: it needs identical spaces for every
    agent (checked with a clear error before SuperSuit's bare assert), it puts the terminal
    observation in each slot's info only when the copy finished, its SB3 wrapper would fold
    truncation into ``done`` (the gymnasium base class used here keeps the two apart), and it
    refuses agents that leave the episode early (each copy is wrapped in :class:`FixedAgentSet`).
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
            ss.pettingzoo_env_to_vec_env_v1(FixedAgentSet(env)), n_envs, num_cpus=0, base_class="gymnasium"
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


def refuse_black_death(env: Any) -> None:
    """SuperSuit's ``black_death_v3`` hides when each agent finished (see :class:`FixedAgentSet`): refuse it."""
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
