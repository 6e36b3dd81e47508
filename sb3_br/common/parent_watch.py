"""A child process that ends with its parent, even when the parent is killed with ``kill -9``.

Used by every worker this project starts: the learner workers of ``learners="process"``
(:mod:`sb3_br.common.learner_server`) and the zoo's process pools (:mod:`sb3_br.zoo.workers`). A
worker calls :func:`watch_parent` first thing. On Linux the kernel sends it ``SIGTERM`` when the
parent dies (``prctl(PR_SET_PDEATHSIG)``); everywhere a daemon thread polls ``os.getppid()`` and
ends the worker once it no longer names the parent (an orphan is adopted by init or a subreaper),
which also covers a parent that died before ``prctl`` was called.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import os
import signal
import sys
import threading
import time

PR_SET_PDEATHSIG = 1  # <linux/prctl.h>
ORPHAN_EXIT_STATUS = 128 + signal.SIGTERM  # what the worker would report had the kernel's SIGTERM ended it
POLL_S = 0.5


def set_parent_death_signal(signum: int = signal.SIGTERM) -> bool:
    """Ask the kernel to send ``signum`` to this process when its parent dies (Linux only).

    :param signum: the signal to receive
    :return: whether the request was accepted (``False`` off Linux or without a C library)
    """
    if not sys.platform.startswith("linux"):
        return False
    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6", use_errno=True)
        return libc.prctl(PR_SET_PDEATHSIG, ctypes.c_ulong(signum), 0, 0, 0) == 0
    except (OSError, AttributeError):
        return False


def _watch_parent(parent_pid: int, poll_s: float) -> None:
    while os.getppid() == parent_pid:
        time.sleep(poll_s)
    # Nobody is left to read a result or a message: end at once, without waiting for the task.
    os._exit(ORPHAN_EXIT_STATUS)


def watch_parent(parent_pid: int, use_prctl: bool = True, poll_s: float = POLL_S) -> None:
    """End this worker when the process ``parent_pid`` (its parent) ends; a worker calls it first (a pool initializer).

    :param parent_pid: pid of the process that started the pool
    :param use_prctl: also ask Linux for ``SIGTERM`` on the parent's death (``False``: the polling
        thread alone, the portable path)
    :param poll_s: seconds between two looks at ``os.getppid()``
    """
    # A SIG_IGN survives exec: make sure the parent's SIGTERM (and the kernel's) ends this worker.
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    if use_prctl:
        set_parent_death_signal(signal.SIGTERM)
    if os.getppid() != parent_pid:  # the parent died before prctl took effect
        os._exit(ORPHAN_EXIT_STATUS)
    threading.Thread(target=_watch_parent, args=(parent_pid, poll_s), name="sb3-br-parent-watch", daemon=True).start()
