"""Helpers every family may import: the default network size, learner defaults, atomic file writes."""

from __future__ import annotations

import copy
import os
import pathlib
import tempfile
from collections.abc import Callable, Mapping
from typing import IO, Any

from gymnasium import spaces

from sb3_br.common.noise import GaussianNoise

DEFAULT_NET_ARCH = [64, 64]  # Table A3: (64, 64) hidden layers for every network


def with_defaults(
    defaults: Mapping[str, Any], kwargs: Mapping[str, Any], action_space: spaces.Box | None = None
) -> dict[str, Any]:
    """A learner's keyword arguments: ``kwargs`` over an algorithm's ``defaults``.

    ``policy_kwargs`` are merged key by key, so ``policy_kwargs={"n_critics": 1}`` keeps the
    default ``net_arch``. A :class:`GaussianNoise` default is built for ``action_space`` (dropped
    without one: SB3's ``load`` restores the saved noise); any given ``action_noise``, ``None``
    included, wins over it.
    """
    own = copy.deepcopy(dict(defaults))  # the class attribute stays untouched
    merged = {**own, **kwargs}
    if "policy_kwargs" in own:
        merged["policy_kwargs"] = {**own["policy_kwargs"], **(kwargs.get("policy_kwargs") or {})}
    noise = merged.get("action_noise")
    if isinstance(noise, GaussianNoise):
        if action_space is None:
            del merged["action_noise"]
        else:
            merged["action_noise"] = noise.build(action_space)
    return merged


def atomic_write(path: str | os.PathLike, write: Callable[[IO[bytes]], None]) -> pathlib.Path:
    """Call ``write(file)`` on a temporary file, then move it over ``path`` in one step.

    An interrupted write leaves the previous file intact, so a crash mid-run never breaks a
    checkpoint, a log or a figure.
    """
    path = pathlib.Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as f:
            write(f)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        pathlib.Path(tmp).unlink(missing_ok=True)
        raise
    return path
