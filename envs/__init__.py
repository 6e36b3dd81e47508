"""The particle worlds of the paper as PettingZoo environments, single and batched.

```python
import envs
env = envs.cooperative_collection_v0.parallel_env(n_agents=3)    # pettingzoo.ParallelEnv
env = envs.make("CooperativeCollection-v0", static_goals=True)   # the same, by id
vec = envs.make_vec("CooperativeCollection-v0", n_envs=64)       # 64 worlds, auto-reset
```

``ENV_IDS`` maps every env id to its module (``parallel_env``, ``env``, ``raw_env``, ``vec_env``).
"""

from __future__ import annotations

from types import MappingProxyType, ModuleType
from typing import Any

from envs import cooperative_collection_v0, cooperative_navigation_v0
from envs.core import WorldConfig, obs_layout
from envs.particle_env import ParticleParallelEnv
from envs.vec_env import VecParticleEnv

ENV_IDS: MappingProxyType[str, ModuleType] = MappingProxyType(
    {
        cooperative_collection_v0.ENV_ID: cooperative_collection_v0,
        cooperative_navigation_v0.ENV_ID: cooperative_navigation_v0,
    }
)


def _module(env_id: str) -> ModuleType:
    try:
        return ENV_IDS[env_id]
    except (KeyError, TypeError):
        raise ValueError(f"unknown env id {env_id!r}; known ids: {sorted(ENV_IDS)}") from None


def make(env_id: str, **kwargs: Any) -> ParticleParallelEnv:
    """The PettingZoo parallel env of ``env_id`` (one of :data:`ENV_IDS`) built with ``kwargs``."""
    return _module(env_id).parallel_env(**kwargs)


def make_vec(env_id: str, n_envs: int, **kwargs: Any) -> VecParticleEnv:
    """``n_envs`` worlds of ``env_id`` stepped together (:class:`VecParticleEnv`) built with ``kwargs``."""
    return _module(env_id).vec_env(n_envs, **kwargs)


__all__ = [
    "ENV_IDS",
    "ParticleParallelEnv",
    "VecParticleEnv",
    "WorldConfig",
    "cooperative_collection_v0",
    "cooperative_navigation_v0",
    "make",
    "make_vec",
    "obs_layout",
]
