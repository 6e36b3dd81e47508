"""Per-agent random streams, so that one agent's draws never depend on another agent's.

SB3 draws from the global numpy and torch generators (buffer sampling, target-policy noise, SAC
sampling, action noise). With N learners in one process those draws would interleave, and agent
i's training would change when agent j is added or removed. Each learner therefore owns an
:class:`AgentRNG`; the team swaps it in around everything that agent does.
"""

from __future__ import annotations

import random
from types import TracebackType
from typing import Any

import numpy as np
import torch as th


class AgentRNG:
    """A saved numpy/torch/python generator state, swapped in as a context manager.

    :param seed: seed of this agent's stream (``None``: drawn from the OS).
    """

    def __init__(self, seed: int | None) -> None:
        seed = int(np.random.SeedSequence(seed).generate_state(1)[0]) if seed is None else int(seed)
        self.seed = seed
        self._np_state: Any = np.random.RandomState(seed).get_state()
        self._th_state: th.Tensor = th.Generator().manual_seed(seed).get_state()
        self._py_state: Any = random.Random(seed).getstate()
        self._cuda_state: th.Tensor | None = None
        self._saved: list[Any] = []

    def __enter__(self) -> AgentRNG:
        self._saved.append((np.random.get_state(), th.get_rng_state(), random.getstate(), self._get_cuda()))
        np.random.set_state(self._np_state)
        th.set_rng_state(self._th_state)
        random.setstate(self._py_state)
        if self._cuda_state is not None:
            th.cuda.set_rng_state(self._cuda_state)
        elif th.cuda.is_available():
            th.cuda.manual_seed(self.seed)
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        self._np_state = np.random.get_state()
        self._th_state = th.get_rng_state()
        self._py_state = random.getstate()
        self._cuda_state = self._get_cuda()
        np_state, th_state, py_state, cuda_state = self._saved.pop()
        np.random.set_state(np_state)
        th.set_rng_state(th_state)
        random.setstate(py_state)
        if cuda_state is not None:
            th.cuda.set_rng_state(cuda_state)

    @staticmethod
    def _get_cuda() -> th.Tensor | None:
        return th.cuda.get_rng_state() if th.cuda.is_available() else None

    def __getstate__(self) -> dict[str, Any]:
        state = self.__dict__.copy()
        state["_saved"] = []
        return state
