"""Batched numpy core of the particle worlds (SPEC §4; paper Appendix 1, Eqs. 28-30, Table A2).

One :class:`ParticleWorld` simulates ``B`` independent worlds of ``N`` point masses at once. Every
array carries the world index first, so one step is a fixed number of numpy operations whatever
``B`` is; the only Python loops are over the (few) worlds that reset in a step, because each world
draws its start from its own generator (that is what makes world ``b`` of a batch seeded ``s``
replay a single world seeded ``s + b``). The single PettingZoo env is this core with ``B = 1``.

One step, in this order (the state is float64 so that hand-computed numbers match exactly):

1. ``p' = p + dt·v``: positions move with the **old** velocity (first rows of Eq. 29).
2. ``v' = damping·v + a/mass`` (``force_scaling="paper"``, Eq. 29 as printed) or
   ``v' = damping·v + dt·a/mass`` (``force_scaling="dt"``).
3. Speed limit: ``v'`` is rescaled to ``max_speed`` where ``‖v'‖ > max_speed``.
4. Collisions on the new positions: a pair whose centres are closer than ``agent_diameter``
   collides. Each agent is charged ``collision_cost`` per agent it collides with. If the pair is
   approaching, the normal velocity components are swapped (elastic collision of equal masses; a
   pair that already separates keeps its velocities, or the swap would pull it back together).
   Both are pushed apart along the normal, half the overlap each, so that the pair no longer
   overlaps. Several contacts in one world are resolved simultaneously (summed impulses), which is
   exact for isolated pairs. The speed limit is applied once more, so ``‖v‖ <= max_speed`` holds
   for every state the env reports.
5. Goals (``task="collection"``, Eq. 30): goal k is visited once any agent is within
   ``goal_radius`` of it (``<=``, compared on squared distances); visits are sticky.
   Landmarks (``task="navigation"``): landmark k is covered while an agent is within
   ``goal_radius``; not sticky.
6. ``r_i = -(goals not visited | landmarks not covered) - collision_cost · collisions_i``;
   terminated when all are visited/covered; truncated when the step count reaches ``max_cycles``
   and the episode did not terminate in the same step.
"""

from __future__ import annotations

import numbers
from dataclasses import dataclass, fields
from typing import Any

import numpy as np

TASKS: tuple[str, ...] = ("collection", "navigation")
FORCE_SCALINGS: tuple[str, ...] = ("paper", "dt")
# Spawn key of the generator that draws static goals: a stream apart from the per-world streams,
# so that agent starts of world b do not depend on whether goals are static.
_STATIC_GOALS_KEY = 0x60A15
# Pairs are pushed apart to this multiple of the diameter, so that rounding never leaves a
# resolved pair a hair's breadth inside the collision distance.
_SEPARATION_SLACK = 1.0 + 1e-9


def _positive_int(name: str, value: Any) -> int:
    if isinstance(value, bool) or not isinstance(value, numbers.Integral) or value < 1:
        raise ValueError(f"{name} must be a positive integer (>= 1), got {value!r}")
    return int(value)


def _real(name: str, value: Any, *, low: float, inclusive: bool, high: float = np.inf) -> float:
    """Check that ``value`` is a real number in ``[low, high]`` (``(low, high]`` when not inclusive)."""
    if isinstance(value, bool) or not isinstance(value, numbers.Real) or np.isnan(value):
        raise ValueError(f"{name} must be a real number, got {value!r}")
    ok = (value >= low if inclusive else value > low) and value <= high
    if not ok:
        bracket = "[" if inclusive else "("
        raise ValueError(f"{name} must be in {bracket}{low}, {high}], got {value!r}")
    return float(value)


@dataclass(frozen=True, eq=False)
class WorldConfig:
    """Validated constants of a particle world; defaults are the paper's (Table A2, SPEC §4).

    Every field is also a keyword argument of the envs. Construction raises ``ValueError`` naming
    the offending field and the accepted range.
    """

    n_agents: int = 3
    max_cycles: int = 200
    static_goals: bool = False
    goals: np.ndarray | None = None
    goal_radius: float = 0.02
    dt: float = 0.02
    damping: float = 0.9
    mass: float = 1.0
    max_speed: float = 1.0
    agent_diameter: float = 0.05
    collision_cost: float = 1.0
    arena_size: float = 1.0
    force_scaling: str = "paper"
    observe_visited: bool = False

    def __post_init__(self) -> None:
        """Validate and normalise every field (ints to int, reals to float, goals to (N, 2) float64)."""
        set_ = object.__setattr__  # frozen dataclass: normalise in place once, here
        set_(self, "n_agents", _positive_int("n_agents", self.n_agents))
        set_(self, "max_cycles", _positive_int("max_cycles", self.max_cycles))
        for name in ("static_goals", "observe_visited"):
            if not isinstance(getattr(self, name), (bool, np.bool_)):
                raise ValueError(f"{name} must be a bool, got {getattr(self, name)!r}")
            set_(self, name, bool(getattr(self, name)))
        set_(self, "goal_radius", _real("goal_radius", self.goal_radius, low=0.0, inclusive=False))
        set_(self, "dt", _real("dt", self.dt, low=0.0, inclusive=False))
        set_(self, "damping", _real("damping", self.damping, low=0.0, inclusive=True, high=1.0))
        set_(self, "mass", _real("mass", self.mass, low=0.0, inclusive=False))
        set_(self, "max_speed", _real("max_speed", self.max_speed, low=0.0, inclusive=False))
        set_(self, "agent_diameter", _real("agent_diameter", self.agent_diameter, low=0.0, inclusive=True))
        set_(self, "collision_cost", _real("collision_cost", self.collision_cost, low=0.0, inclusive=True))
        set_(self, "arena_size", _real("arena_size", self.arena_size, low=0.0, inclusive=False))
        if self.force_scaling not in FORCE_SCALINGS:
            raise ValueError(f"force_scaling must be one of {FORCE_SCALINGS}, got {self.force_scaling!r}")
        if self.goals is not None:
            if not self.static_goals:
                raise ValueError("goals= fixes the goal layout, which needs static_goals=True (got False)")
            set_(self, "goals", check_points("goals", self.goals, (self.n_agents, 2)))

    def replace(self, **changes: Any) -> WorldConfig:
        """A copy with some fields changed, validated again."""
        values = {f.name: getattr(self, f.name) for f in fields(self)}
        values.update(changes)
        return WorldConfig(**values)


def check_points(name: str, value: Any, shape: tuple[int, ...]) -> np.ndarray:
    """``value`` as a float64 array of exactly ``shape`` with finite entries, else ``ValueError``."""
    try:
        arr = np.array(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name} must be a numeric array of shape {shape}, got {value!r}") from exc
    if arr.shape != shape:
        raise ValueError(f"{name} must have shape {shape}, got shape {arr.shape}")
    if not np.isfinite(arr).all():
        raise ValueError(f"{name} must be finite, got {arr.tolist()}")
    return arr


def obs_layout(n_agents: int, observe_visited: bool) -> dict[str, slice]:
    """Slices of the flat observation (Eq. 21): internal ``x``, environment ``y_e``, other agents ``y_-i``.

    ``x = [p_i, v_i]``; ``y_e = [g_k - p_i for every goal k] (+ N visited flags)``;
    ``y_-i = [p_j - p_i for j != i, in agent order]``.
    """
    end_e = 4 + 2 * n_agents + (n_agents if observe_visited else 0)
    return {"x": slice(0, 4), "y_e": slice(4, end_e), "y_-i": slice(end_e, end_e + 2 * (n_agents - 1))}


class ParticleWorld:
    """``num_worlds`` particle worlds of one task, stepped together with numpy broadcasting.

    State arrays (float64, world index first): ``pos`` and ``vel`` (B, N, 2), ``goals`` (B, N, 2),
    ``visited`` (B, N) bool, ``steps`` (B,) int. ``task`` is ``"collection"`` or ``"navigation"``.
    """

    def __init__(self, config: WorldConfig, task: str, num_worlds: int = 1) -> None:
        if task not in TASKS:
            raise ValueError(f"task must be one of {TASKS}, got {task!r}")
        self.config = config
        self.task = task
        self.num_worlds = _positive_int("num_worlds", num_worlds)
        b, n = self.num_worlds, config.n_agents
        self.pos = np.zeros((b, n, 2))
        self.vel = np.zeros((b, n, 2))
        self.goals = np.zeros((b, n, 2))
        self.visited = np.zeros((b, n), dtype=bool)
        self.steps = np.zeros(b, dtype=np.int64)
        self.layout = obs_layout(n, config.observe_visited)
        self.obs_dim = self.layout["y_-i"].stop
        self._rngs: list[np.random.Generator] = []
        self._static_goals: np.ndarray | None = None if config.goals is None else config.goals.copy()
        # Explicit goals count as seeded: a seeded reset never replaces them.
        self._static_goals_seeded = config.goals is not None
        # others[i] = agents j != i in agent order, the rows of y_-i.
        self._others = np.array([[j for j in range(n) if j != i] for i in range(n)], dtype=np.intp).reshape(n, n - 1)
        self._rows = np.arange(n)[:, None]
        self._eye = np.eye(n, dtype=bool)
        # Normal used for exactly coincident centres: +x from lower to higher index (antisymmetric).
        self._tie_sign = np.where(np.arange(n)[None, :] > np.arange(n)[:, None], 1.0, -1.0)
        self._force_gain = (config.dt if config.force_scaling == "dt" else 1.0) / config.mass

    # ------------------------------------------------------------------ seeding and resets
    @property
    def seeded(self) -> bool:
        """Whether the per-world generators exist (after the first :meth:`seed` or reset)."""
        return bool(self._rngs)

    @property
    def static_goals(self) -> np.ndarray | None:
        """The fixed goal layout (N, 2) when ``static_goals`` and already drawn or given, else ``None``."""
        return None if self._static_goals is None else self._static_goals.copy()

    def seed(self, seed: int | None) -> None:
        """New generators: world b gets ``default_rng(seed + b)``; ``None`` draws OS entropy.

        With static goals not yet fixed by a seeded call, the goal layout is drawn here, from a
        stream of ``seed`` apart from the worlds' streams, and kept for the life of the world.
        """
        if seed is None:
            self._rngs = [np.random.default_rng(s) for s in np.random.SeedSequence().spawn(self.num_worlds)]
            if self.config.static_goals and self._static_goals is None:
                self._static_goals = self._draw_goal_layout(np.random.SeedSequence())
            return
        if isinstance(seed, bool) or not isinstance(seed, numbers.Integral) or seed < 0:
            raise ValueError(f"seed must be a non-negative integer or None, got {seed!r}")
        seed = int(seed)
        self._rngs = [np.random.default_rng(seed + b) for b in range(self.num_worlds)]
        if self.config.static_goals and not self._static_goals_seeded:
            self._static_goals = self._draw_goal_layout(np.random.SeedSequence(seed, spawn_key=(_STATIC_GOALS_KEY,)))
            self._static_goals_seeded = True

    def _draw_goal_layout(self, seed_seq: np.random.SeedSequence) -> np.ndarray:
        a = self.config.arena_size
        return np.random.default_rng(seed_seq).uniform(-a, a, size=(self.config.n_agents, 2))

    def reset_worlds(self, idx: np.ndarray | None = None) -> None:
        """Start new episodes in worlds ``idx`` (all when ``None``), each from its own generator.

        Per world the draws are: agent positions (N, 2), then goals (N, 2) unless static.
        """
        if not self._rngs:
            self.seed(None)
        idx = np.arange(self.num_worlds) if idx is None else np.asarray(idx, dtype=np.intp)
        a, n = self.config.arena_size, self.config.n_agents
        static = self._static_goals
        for b in idx.tolist():
            rng = self._rngs[b]
            self.pos[b] = rng.uniform(-a, a, size=(n, 2))
            if static is None:
                self.goals[b] = rng.uniform(-a, a, size=(n, 2))
        if static is not None:
            self.goals[idx] = static
        self.vel[idx] = 0.0
        self.visited[idx] = False
        self.steps[idx] = 0

    def set_state(
        self,
        positions: Any,
        velocities: Any = None,
        goals: Any = None,
        visited: Any = None,
        steps: Any = None,
    ) -> None:
        """Test hook: overwrite the state of every world. Arrays carry the world index first.

        ``velocities`` default to zero, ``visited`` to all False, ``steps`` to 0; ``goals`` default
        to the current ones. Only the current episodes change: the static goal layout does not.
        """
        b, n = self.num_worlds, self.config.n_agents
        self.pos[:] = check_points("positions", positions, (b, n, 2))
        self.vel[:] = 0.0 if velocities is None else check_points("velocities", velocities, (b, n, 2))
        if goals is not None:
            self.goals[:] = check_points("goals", goals, (b, n, 2))
        if visited is None:
            self.visited[:] = False
        else:
            flags = np.asarray(visited)
            if flags.shape != (b, n) or flags.dtype != bool:
                raise ValueError(f"visited must be a bool array of shape {(b, n)}, got {flags.dtype} {flags.shape}")
            self.visited[:] = flags
        if steps is None:
            self.steps[:] = 0
        else:
            count = np.asarray(steps)
            if count.shape != (b,) or not np.issubdtype(count.dtype, np.integer) or (count < 0).any():
                raise ValueError(f"steps must be non-negative integers of shape {(b,)}, got {count!r}")
            self.steps[:] = count

    # ------------------------------------------------------------------ dynamics
    def step(self, actions: np.ndarray) -> dict[str, np.ndarray]:
        """Advance every world by one step with forces ``actions`` (B, N, 2), already validated.

        Returns ``rewards`` (B, N) float32, ``terminated`` and ``truncated`` (B,) bool,
        ``success`` (B,) bool, ``n_visited`` (B,) int64, ``collisions`` (B, N) int64.
        Finished worlds are not reset here; the caller decides when.
        """
        cfg = self.config
        pos, vel = self.pos, self.vel
        pos += cfg.dt * vel  # old velocity: p' = p + dt·v
        vel *= cfg.damping
        vel += self._force_gain * actions
        self._limit_speed(vel)

        # Collisions on the new positions. diff[b, i, j] = p_j - p_i.
        diff = pos[:, None, :, :] - pos[:, :, None, :]
        dist2 = np.einsum("bijk,bijk->bij", diff, diff)
        hits = dist2 < cfg.agent_diameter**2
        hits[:, self._eye] = False
        collisions = hits.sum(axis=2)
        hit_worlds = np.flatnonzero(collisions.any(axis=1))
        if hit_worlds.size:  # rare: only the touched worlds pay for the response
            self._resolve_collisions(hit_worlds, diff[hit_worlds], dist2[hit_worlds], hits[hit_worlds])

        # Goals / landmarks on the final positions; squared distances make "<= ζ" exact.
        gdiff = self.goals[:, None, :, :] - pos[:, :, None, :]  # (B, agent, goal, 2) = g_k - p_i
        near = np.einsum("bikc,bikc->bik", gdiff, gdiff) <= cfg.goal_radius**2
        covered = near.any(axis=1)
        if self.task == "collection":
            self.visited |= covered
        else:
            self.visited[:] = covered
        n_visited = self.visited.sum(axis=1)
        self.steps += 1
        terminated = n_visited == cfg.n_agents
        truncated = (self.steps >= cfg.max_cycles) & ~terminated
        rewards = (n_visited - cfg.n_agents)[:, None] - cfg.collision_cost * collisions
        return {
            "rewards": rewards.astype(np.float32),
            "terminated": terminated,
            "truncated": truncated,
            "success": terminated.copy(),
            "n_visited": n_visited,
            "collisions": collisions,
        }

    def _limit_speed(self, vel: np.ndarray) -> None:
        """Rescale in place every velocity faster than ``max_speed`` to exactly ``max_speed``."""
        speed2 = np.einsum("...k,...k->...", vel, vel)
        vmax = self.config.max_speed
        fast = speed2 > vmax * vmax
        if fast.any():
            vel[fast] *= (vmax / np.sqrt(speed2[fast]))[:, None]

    def _resolve_collisions(self, w: np.ndarray, diff: np.ndarray, dist2: np.ndarray, hits: np.ndarray) -> None:
        """Elastic response and separation for the colliding pairs of worlds ``w`` (see module doc)."""
        dist = np.sqrt(dist2)
        safe = np.where(dist > 0.0, dist, 1.0)
        normal = diff / safe[..., None]  # unit vector from i to j
        tie = hits & (dist == 0.0)
        if tie.any():
            normal[tie] = 0.0
            normal[..., 0] = np.where(tie, self._tie_sign, normal[..., 0])
        vel = self.vel[w]
        # closing[b, i, j] = (v_j - v_i)·n_ij < 0 when the pair approaches; symmetric in i, j.
        closing = np.einsum("bijk,bijk->bij", vel[:, None, :, :] - vel[:, :, None, :], normal)
        exchange = np.where(hits & (closing < 0.0), closing, 0.0)
        # v_i += ((v_j - v_i)·n) n swaps the normal components of an isolated pair.
        vel += np.einsum("bij,bijk->bik", exchange, normal)
        self._limit_speed(vel)
        overlap = np.where(hits, self.config.agent_diameter * _SEPARATION_SLACK - dist, 0.0)
        self.pos[w] -= 0.5 * np.einsum("bij,bijk->bik", overlap, normal)
        self.vel[w] = vel

    # ------------------------------------------------------------------ observations
    def observe(self, idx: np.ndarray | None = None) -> np.ndarray:
        """Observations of worlds ``idx`` (all when ``None``) as a new float32 array (N, len(idx), obs_dim).

        Agent-major, so that ``obs[i]`` is agent i's contiguous (B, obs_dim) batch.
        """
        pos, vel, goals, visited = self.pos, self.vel, self.goals, self.visited
        if idx is not None:
            pos, vel, goals, visited = pos[idx], vel[idx], goals[idx], visited[idx]
        n, b = self.config.n_agents, pos.shape[0]
        out = np.empty((n, b, self.obs_dim), dtype=np.float32)
        pos_t = pos.transpose(1, 0, 2)  # (N, B, 2)
        out[:, :, 0:2] = pos_t
        out[:, :, 2:4] = vel.transpose(1, 0, 2)
        # g_k - p_i for every goal k: (N, B, K, 2) flattened to (N, B, 2K).
        end_g = 4 + 2 * n
        out[:, :, 4:end_g] = (goals[None, :, :, :] - pos_t[:, :, None, :]).reshape(n, b, 2 * n)
        if self.config.observe_visited:
            out[:, :, end_g : end_g + n] = visited[None, :, :]
        if n > 1:
            # p_j - p_i for j != i: rel[i, b, j] = p_j - p_i, then keep the other agents in order.
            rel = pos[None, :, :, :] - pos_t[:, :, None, :]
            others = rel[self._rows, :, self._others]  # (N, N-1, B, 2)
            out[:, :, self.layout["y_-i"]] = others.transpose(0, 2, 1, 3).reshape(n, b, 2 * (n - 1))
        return out
