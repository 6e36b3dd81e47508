"""
# Cooperative navigation (this project's sparse variant)

The paper names cooperative navigation (Appendix 1) but gives no reward for it. This is the
project's own variant: MPE's `simple_spread` task with the sparse reward and the world of
cooperative collection. It is not the paper's and not MPE's reward.

| Import               | `from envs import cooperative_navigation_v0`          |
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

Same point masses and dynamics as cooperative collection (Eq. 29). N landmarks; landmark k is
*covered* while some agent is within ζ = 0.02 m of it (inclusive); coverage is **not** sticky.
Every step each agent receives

    r_i = -(number of landmarks not covered now) - collision_cost · (agents it collided with this step)

The episode terminates (success) when every landmark is covered at the same time and is truncated
after `max_cycles` steps. `static_goals`, `goals=` and the observation are as in cooperative
collection; with `observe_visited=True` the flags are the current coverage. `n_visited` in the
infos counts the landmarks covered after this step.

### Arguments

``` python
cooperative_navigation_v0.parallel_env(n_agents=3, max_cycles=200, static_goals=False, goals=None,
    goal_radius=0.02, dt=0.02, damping=0.9, mass=1.0, max_speed=1.0, agent_diameter=0.05,
    collision_cost=1.0, arena_size=1.0, force_scaling="paper", observe_visited=False, render_mode=None)
```

The ranges of the settings and the rules for actions (clipped within 1e-5 of [-1, 1], refused
beyond it) are those of cooperative collection.

Rendering is that of cooperative collection: `render_mode="rgb_array"` or `"human"`; a landmark's
ring is filled while it is covered.
"""

from __future__ import annotations

from typing import Any, ClassVar

from envs._common import RENDER_FPS, RENDER_MODES
from envs.factories import make_env, make_raw_env, make_vec_env, parallel_wrapper_fn
from envs.particle_env import ParticleParallelEnv

ENV_ID = "CooperativeNavigation-v0"
NAME = "cooperative_navigation_v0"


class CooperativeNavigationEnv(ParticleParallelEnv):
    """Cooperative navigation (project variant) as a PettingZoo ``ParallelEnv``; see the module docstring."""

    task: ClassVar[str] = "navigation"
    metadata: ClassVar[dict[str, Any]] = {
        "name": NAME,
        "render_modes": list(RENDER_MODES),
        "is_parallelizable": True,
        "render_fps": RENDER_FPS,
    }


# The entry points, as an MPE2 module ends (see envs/factories.py).
raw_env = make_raw_env(CooperativeNavigationEnv)
env = make_env(raw_env)
parallel_env = parallel_wrapper_fn(env)
vec_env = make_vec_env(CooperativeNavigationEnv)
