"""Per-agent random streams, so that one agent's draws never depend on another agent's.

SB3 draws from the global numpy and torch generators (buffer sampling, target-policy noise, SAC
sampling, action noise). With N learners in one process those draws would interleave, and agent
i's training would change when agent j is added or removed. Each learner therefore owns an
:class:`AgentRNG`; the team swaps it in around everything that agent does.
"""

from __future__ import annotations

from types import TracebackType
from typing import Any

import numpy as np
import torch as th


class AgentRNG:
    """An agent's numpy/torch generators, swapped in as a context manager.

    ``np_random`` is the agent's numpy stream as a ``RandomState`` (the algorithm behind
    ``np.random.*``): the context manager swaps its state into the global generator for SB3 code
    that draws from ``np.random`` (buffer sampling), and code of ours can draw from it directly,
    with the same numbers and without the swap. Swapping numpy's state costs about 0.2 ms
    (torch's is 100x cheaper), so a hot path that draws from torch only can enter with
    ``with rng.scope(numpy=False):``. Python's ``random`` is not swapped: SB3 draws from it only
    when seeding.

    :param seed: seed of this agent's stream (``None``: drawn from the OS).
    """

    def __init__(self, seed: int | None) -> None:
        seed = int(np.random.SeedSequence(seed).generate_state(1)[0]) if seed is None else int(seed)
        self.seed = seed
        self.np_random = np.random.RandomState(seed)
        self._th_state: th.Tensor = th.Generator().manual_seed(seed).get_state()
        self._cuda_state: th.Tensor | None = None
        self._saved: list[Any] = []
        self._with_numpy: list[bool] = []

    def scope(self, numpy: bool = True) -> AgentRNG:
        """This stream as a context manager; ``numpy=False`` swaps torch's generators only."""
        self._next_numpy = numpy
        return self

    def __enter__(self) -> AgentRNG:
        numpy = getattr(self, "_next_numpy", True)
        self._next_numpy = True
        self._with_numpy.append(numpy)
        self._saved.append((np.random.get_state() if numpy else None, th.get_rng_state(), self._get_cuda()))
        if numpy:
            np.random.set_state(self.np_random.get_state())
        th.set_rng_state(self._th_state)
        if self._cuda_state is not None:
            th.cuda.set_rng_state(self._cuda_state)
        elif th.cuda.is_available():
            th.cuda.manual_seed(self.seed)
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        numpy = self._with_numpy.pop()
        if numpy:
            self.np_random.set_state(np.random.get_state())
        self._th_state = th.get_rng_state()
        self._cuda_state = self._get_cuda()
        np_state, th_state, cuda_state = self._saved.pop()
        if numpy:
            np.random.set_state(np_state)
        th.set_rng_state(th_state)
        if cuda_state is not None:
            th.cuda.set_rng_state(cuda_state)

    @staticmethod
    def _get_cuda() -> th.Tensor | None:
        return th.cuda.get_rng_state() if th.cuda.is_available() else None

    def __getstate__(self) -> dict[str, Any]:
        state = self.__dict__.copy()
        state["_saved"], state["_with_numpy"], state["_next_numpy"] = [], [], True
        return state
