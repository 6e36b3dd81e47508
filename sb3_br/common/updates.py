"""What the learners' gradient steps share, written to cost less per step than SB3's helpers
with the same numbers: every Polyak update of a step in two ``foreach`` ops, losses kept as
tensors until the end of a round, and the choice of a fused Adam for the fused networks.

Used by ``train()`` of br-TD3 / br-SAC and ``train_centralized`` of MADDPG / MASAC
(``docs/algorithms.md``, "Cost of a gradient step").
"""

from __future__ import annotations

import functools
from collections import defaultdict
from collections.abc import Iterable
from typing import Any

import numpy as np
import torch as th
from torch import nn


def target_pairs(*pairs: tuple[nn.Module, nn.Module | None]) -> tuple[list[th.Tensor], list[th.Tensor]]:
    """Every parameter of the networks and, in the same order, of their targets (pairs whose
    target is ``None`` are skipped), for :func:`polyak_update_all`.

    :param pairs: ``(network, target)`` pairs
    :return: the networks' parameters and the targets' parameters, two equally long lists
    """
    sources: list[th.Tensor] = []
    targets: list[th.Tensor] = []
    for net, target in pairs:
        if target is None:
            continue
        src, dst = list(net.parameters()), list(target.parameters())
        if len(src) != len(dst) or any(s.shape != d.shape for s, d in zip(src, dst)):
            raise ValueError(f"{type(net).__name__} and its target {type(target).__name__} have different parameters.")
        sources += src
        targets += dst
    return sources, targets


def polyak_update_all(sources: list[th.Tensor], targets: list[th.Tensor], tau: float) -> None:
    """SB3's ``polyak_update`` (``target = (1 - τ) target + τ source``) over many tensors in two ops.

    The same elementwise operations as SB3's loop (``mul_(1 - τ)``, then ``add`` with
    ``alpha=τ``), so the targets get the very same numbers.

    :param sources: the networks' parameters (:func:`target_pairs`)
    :param targets: their targets' parameters, same order and shapes, updated in place
    :param tau: the soft update coefficient
    """
    if not targets:
        return
    with th.no_grad():
        th._foreach_mul_(targets, 1 - tau)
        th._foreach_add_(targets, sources, alpha=tau)


class LossLog:
    """Losses of a round of gradient steps, kept as detached tensors and read once at the end,
    instead of one ``.item()`` (a device sync on a GPU) per loss and step."""

    def __init__(self) -> None:
        self._values: defaultdict[str, list[th.Tensor]] = defaultdict(list)

    def add(self, key: str, value: th.Tensor) -> None:
        """Keep ``value`` (a tensor of one number) under ``key``."""
        self._values[key].append(value.detach())

    def extend(self, values: dict[str, th.Tensor]) -> None:
        """Keep every ``key: value`` of one step."""
        for key, value in values.items():
            self.add(key, value)

    def means(self) -> dict[str, float]:
        """The mean of each key's values over the round (one read per key), as SB3's ``np.mean`` of ``.item()``s."""
        return {
            key: float(np.mean(th.cat([v.reshape(-1) for v in values]).tolist()))
            for key, values in self._values.items()
            if values
        }


def fused_adam_kwargs(optimizer_class: type[th.optim.Optimizer], optimizer_kwargs: dict[str, Any] | None) -> dict[str, Any]:
    """``optimizer_kwargs`` with ``fused=True`` when the optimizer is Adam (or AdamW), no
    implementation (``fused`` / ``foreach``) was chosen, and this torch has a fused CPU Adam (2.4+).

    The fused implementation updates every tensor of a network in one kernel call; on one CPU
    thread it measured 4-6x faster than the default for-loop on a twin critic. The maths is
    Adam's; only the float rounding of the update differs.

    :param optimizer_class: the policy's optimizer class
    :param optimizer_kwargs: the policy's optimizer keyword arguments (not modified)
    """
    kwargs = dict(optimizer_kwargs or {})
    chosen = {"fused", "foreach"} & set(kwargs)
    if optimizer_class in (th.optim.Adam, th.optim.AdamW) and not chosen and _fused_adam_on_cpu():
        kwargs["fused"] = True
    return kwargs


@functools.cache
def _fused_adam_on_cpu() -> bool:
    """Whether this torch has a fused Adam for CPU tensors (from 2.4 on; the networks are built
    on the CPU and moved to their device afterwards)."""
    try:
        th.optim.Adam([th.zeros(1, requires_grad=True)], fused=True)
    except (RuntimeError, TypeError, ValueError):
        return False
    return True


def parameters(modules: Iterable[nn.Module | None]) -> list[nn.Parameter]:
    """Every parameter of the given modules (``None`` skipped), for ``backward(inputs=...)``."""
    return [p for module in modules if module is not None for p in module.parameters()]
