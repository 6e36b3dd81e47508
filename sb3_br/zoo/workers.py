"""Worker process pools that end with their parent (``reproduce --n-jobs``, ``-optimize --n-jobs``).

A ``ProcessPoolExecutor`` left alone outlives a parent that is killed: its workers finish their
task and then block forever on the call queue. :func:`worker_pool` closes both ways out:

- ``SIGTERM`` to the parent: its handler terminates the pool's processes and exits with status
  ``128 + SIGTERM`` (143), as a shell reports a process ended by that signal.
- ``kill -9`` of the parent (no handler can run): each worker watches its parent
  (:func:`~sb3_br.common.parent_watch.watch_parent`, shared with the learner workers).
"""

from __future__ import annotations

import contextlib
import multiprocessing
import os
import signal
import threading
import time
from collections.abc import Iterator
from concurrent.futures import ProcessPoolExecutor
from typing import Any

from sb3_br.common.parent_watch import watch_parent


def terminate_workers(pool: ProcessPoolExecutor, grace_s: float = 5.0) -> None:
    """Send ``SIGTERM`` to every live process of ``pool``, wait up to ``grace_s``, then ``SIGKILL`` the rest.

    :param pool: the pool (its processes are those ``ProcessPoolExecutor`` keeps in ``_processes``)
    :param grace_s: seconds the workers get to end after ``SIGTERM``
    """
    # No public API lists a pool's processes; ``_processes`` (pid -> Process) has been stable since 3.8.
    processes = list((getattr(pool, "_processes", None) or {}).values())
    for process in processes:
        if process.is_alive():
            process.terminate()
    deadline = time.monotonic() + grace_s
    for process in processes:
        process.join(max(deadline - time.monotonic(), 0.0))
        if process.is_alive():
            process.kill()
            process.join(1.0)


@contextlib.contextmanager
def worker_pool(max_workers: int, use_prctl: bool = True) -> Iterator[ProcessPoolExecutor]:
    """A ``spawn`` process pool whose workers end with this process, on ``SIGTERM`` or ``kill -9``.

    Inside the block, ``SIGTERM`` terminates the workers and raises ``SystemExit(143)`` in the main
    thread (``finally`` blocks run; the previous handler is restored on leaving). On leaving the
    block normally the pool is shut down as by ``with ProcessPoolExecutor(...)``; on an exception
    its workers are terminated first, so no task outlives the error.

    :param max_workers: number of worker processes
    :param use_prctl: see :func:`~sb3_br.common.parent_watch.watch_parent`
    :return: the pool, as a context manager
    """
    # Fresh interpreters: no forked torch state, and the workers' parent is this very process.
    context = multiprocessing.get_context("spawn")
    pool = ProcessPoolExecutor(max_workers=max_workers, mp_context=context, initializer=watch_parent,
                               initargs=(os.getpid(), use_prctl))
    previous: Any = None
    # Signal handlers can only be installed from the main thread; elsewhere the workers' watch remains.
    in_main_thread = threading.current_thread() is threading.main_thread()

    def on_sigterm(signum: int, frame: Any) -> None:
        terminate_workers(pool)
        raise SystemExit(128 + signum)

    if in_main_thread:
        previous = signal.signal(signal.SIGTERM, on_sigterm)
    try:
        yield pool
    except BaseException:
        terminate_workers(pool)
        pool.shutdown(wait=False, cancel_futures=True)
        raise
    else:
        pool.shutdown(wait=True)
    finally:
        if in_main_thread:
            signal.signal(signal.SIGTERM, previous if previous is not None else signal.SIG_DFL)
