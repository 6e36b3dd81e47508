"""
# Cooperative collection

The paper's benchmark (Gabler & Wollherr 2024, Appendix 1, Eq. 30).

| Import               | `from envs import cooperative_collection_v0`          |
|----------------------|-------------------------------------------------------|
| Actions              | Continuous                                            |
| Parallel API         | Yes                                                   |
| Manual Control       | No                                                    |
| Agents               | `agents= [agent_0, agent_1, agent_2]`                 |
| Agent Count          | `n_agents` (default 3)                                |
| Action Shape         | (2,)                                                  |
| Action Values        | Box(-1.0, 1.0, (2,), float32): planar force           |
| Observation Shape    | (4 + 2N + 2(N-1),) = (14,) for N = 3; + N flags       |
| Observation Values   | (-inf, inf), float32                                  |

N point masses (mass 1 kg, diameter 0.05 m) move in the plane under a force each (Eq. 29:
`p' = p + dt·v`, `v' = 0.9·v + a/m`, speed clipped to 1 m/s, dt = 0.02 s). N goals lie in the arena
[-1, 1]^2. Goal k becomes *visited* as soon as some agent is within ζ = 0.02 m of it (inclusive) and
stays visited until the episode ends. Every step each agent receives

    r_i = -(number of goals not yet visited) - collision_cost · (agents it collided with this step)

The episode terminates (success) when every goal is visited and is truncated after `max_cycles`
steps. With `static_goals=True` the goal layout is the same at every reset: drawn once, at the
first seeded reset, from the seed (or given as `goals=`, an (N, 2) array). Agents always start
anew, uniformly in the arena, at rest. See `envs/core.py` for the exact order of one step.

Agent observation (`env.obs_layout` gives the slices):
`[p_i, v_i | g_k - p_i for every goal k (| visited flags) | p_j - p_i for every j != i]`.

Rendering: `render_mode="rgb_array"` (`render()` returns a 480x480 frame: header with step, team
reward, return and goals visited; goals as rings of radius ζ, filled once visited; agents to scale
with a fading trail; the arena box) or `"human"` (the same frame in a pygame window, extra
`[render]`).

Infos per agent: `success` (all goals visited), `n_visited`, `collisions` (this agent, this step).

### Arguments

``` python
cooperative_collection_v0.parallel_env(n_agents=3, max_cycles=200, static_goals=False, goals=None,
    goal_radius=0.02, dt=0.02, damping=0.9, mass=1.0, max_speed=1.0, agent_diameter=0.05,
    collision_cost=1.0, arena_size=1.0, force_scaling="paper", observe_visited=False, render_mode=None)
```

`force_scaling="dt"` uses `v' = damping·v + dt·a/m` instead of Eq. 29 as printed. The real settings
lie in [1e-6, 1e6] (`agent_diameter` and `collision_cost` may be 0, `max_speed` may be `inf`,
`damping` lies in [0, 1]); anything else is a `ValueError` naming the setting.

Actions: a dict with exactly one entry per agent, each ints or floats of shape (2,). An action at
most `envs._common.ACTION_TOLERANCE` (1e-5) outside [-1, 1] is float32 rounding and is clipped
(the step is exactly that of the clipped action); anything further out, NaN/inf, another shape or
dtype (strings, bools, complex), a missing or an unknown agent raise a one-line `ValueError`
naming the agent, and nothing moves.
"""

from __future__ import annotations

from typing import Any, ClassVar

from envs._common import RENDER_FPS, RENDER_MODES
from envs.factories import make_env, make_raw_env, make_vec_env, parallel_wrapper_fn
from envs.particle_env import ParticleParallelEnv

ENV_ID = "CooperativeCollection-v0"
NAME = "cooperative_collection_v0"


class CooperativeCollectionEnv(ParticleParallelEnv):
    """Cooperative collection (Eq. 30) as a PettingZoo ``ParallelEnv``; see the module docstring."""

    task: ClassVar[str] = "collection"
    metadata: ClassVar[dict[str, Any]] = {
        "name": NAME,
        "render_modes": list(RENDER_MODES),
        "is_parallelizable": True,
        "render_fps": RENDER_FPS,
    }


# The entry points, as an MPE2 module ends (see envs/factories.py).
raw_env = make_raw_env(CooperativeCollectionEnv)
env = make_env(raw_env)
parallel_env = parallel_wrapper_fn(env)
vec_env = make_vec_env(CooperativeCollectionEnv)
