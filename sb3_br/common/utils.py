"""Helpers every family may import: the default network size, learner defaults, atomic file writes."""

from __future__ import annotations

import copy
import os
import pathlib
import re
import secrets
import socket
import time
from collections.abc import Callable, Mapping
from contextlib import suppress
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


# A writer's temporary file: ``.{target}.{host}-{pid}-{token}.tmp``, so that a later save can tell
# whether its writer still runs. The host (dots dropped) keeps two machines on a shared disk apart.
_HOST = re.sub(r"[^A-Za-z0-9-]", "", socket.gethostname())[:32] or "host"
# A temporary file whose writer cannot be checked (another host; an older sb3-br's mkstemp name)
# is left alone unless it is this old: no save takes a day.
STALE_TMP_AGE_S = 24 * 3600


def atomic_write(path: str | os.PathLike, write: Callable[[IO[bytes]], None]) -> pathlib.Path:
    """Call ``write(file)`` on a temporary file, then move it over ``path`` in one step.

    An interrupted write leaves the previous file intact, so a crash mid-run never breaks a
    checkpoint, a log or a figure. The file gets the permissions ``open(path, "wb")`` would give
    (``0o666`` less the umask: 0644 by default, as SB3's saves), not a temporary file's 0600.
    Temporary files left behind in ``path``'s folder by a killed writer (one whose process is gone,
    on this host), of any target (a checkpoint killed mid-save leaves ``.rl_model_100_steps.zip...tmp``,
    the next checkpoint has another name), are removed first; those of a writer still running are
    never touched.
    """
    path = pathlib.Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    _remove_stale_tmps(path)
    flags = os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, "O_BINARY", 0)
    while True:
        tmp = path.with_name(f".{path.name}.{_HOST}-{os.getpid()}-{secrets.token_hex(4)}.tmp")
        try:
            fd = os.open(tmp, flags, 0o666)  # the kernel applies the umask, as for open(path, "wb")
            break
        except FileExistsError:  # a token drawn twice: draw another
            continue
    try:
        with os.fdopen(fd, "wb") as f:
            write(f)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    return path


# A temporary file of atomic_write, of any target: ``.{target}.{host}-{pid}-{token}.tmp``.
_TMP_NAME = re.compile(r"\..+\.(?P<host>[A-Za-z0-9-]+)-(?P<pid>\d+)-[0-9a-f]{8}\.tmp")


def _remove_stale_tmps(path: pathlib.Path) -> None:
    """Delete the temporary files in ``path``'s folder whose writer is gone (see :func:`atomic_write`):
    of any target when the writer was a process of this host, of ``path`` only otherwise (by age)."""
    ours = re.compile(rf"\.{re.escape(path.name)}\.(?P<host>[A-Za-z0-9-]+)-(?P<pid>\d+)-[0-9a-f]{{8}}\.tmp")
    legacy = re.compile(rf"\.{re.escape(path.name)}\.[a-z0-9_]{{8}}\.tmp")  # tempfile.mkstemp's names
    try:
        candidates = [p for p in path.parent.iterdir() if p.name.startswith(".") and p.suffix == ".tmp"]
    except OSError:
        return
    for tmp in candidates:
        match = _TMP_NAME.fullmatch(tmp.name)
        if match and match["host"] == _HOST and os.name == "posix":
            stale = not _pid_alive(int(match["pid"]))
        elif ours.fullmatch(tmp.name) or legacy.fullmatch(tmp.name):
            try:
                stale = time.time() - tmp.stat().st_mtime > STALE_TMP_AGE_S
            except OSError:
                continue
        else:
            continue  # not a temporary file of ours
        if stale:
            with suppress(OSError):  # another save may have removed it meanwhile
                tmp.unlink()


def _pid_alive(pid: int) -> bool:
    """Whether process ``pid`` exists (POSIX: signal 0 checks without sending anything)."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # exists, another user's
        return True
    except OSError:
        return True  # cannot tell: keep its file
    return True
