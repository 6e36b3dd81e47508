"""Measured output as a committed record: what a benchmark or the demo printed, kept in a file.

The README and the site's results pages quote command output (throughput tables, the demo's
summary, the learning runs). So that every such number comes from a committed file made by a
committed command, those commands take ``--record PATH``: they print as usual and also write
what they printed to ``PATH``, headed by the command line, the state of the machine (torch,
CPUs, the load average when the command started: timings on a loaded machine say so) and the
provenance every run record stores (:func:`~sb3_br.common.provenance.provenance`: the numerics
fingerprint, the commit, the CPU and its flags, the versions).
``tools/readme_records.py`` copies the records into the README and the pages, and
``tests/test_readme_records.py`` checks that they hold what they say.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import os
import pathlib
import shlex
import statistics
import sys
import time
from collections.abc import Callable, Iterator, Sequence

from sb3_br.common.provenance import provenance, provenance_line
from sb3_br.common.utils import atomic_write


def machine_line() -> str:
    """One line on where a measurement ran: torch and its threads, CPUs, the 1-minute load average."""
    import torch as th

    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    return (f"torch {th.__version__}, {th.get_num_threads()} torch thread(s), {os.cpu_count()} CPU(s), "
            f"load average {load:.2f} at the start")


def add_record_option(parser: argparse.ArgumentParser,
                      what: str = "the printed output") -> argparse.ArgumentParser:
    """Give a command the ``--record FILE`` option that :func:`record_stdout` reads."""
    parser.add_argument("--record", type=pathlib.Path, default=None,
                        help=f"also write {what} to this file (a committed record the README quotes)")
    return parser


class _Tee(io.TextIOBase):
    """A text stream that writes to the real stdout and keeps a copy."""

    def __init__(self, stream: io.TextIOBase) -> None:
        self.stream, self.kept = stream, io.StringIO()

    def write(self, text: str) -> int:
        self.kept.write(text)
        return self.stream.write(text)

    def flush(self) -> None:
        self.stream.flush()


@contextlib.contextmanager
def record_stdout(path: str | os.PathLike | None, argv: Sequence[str] | None = None) -> Iterator[None]:
    """Print as usual; with ``path``, also write everything printed inside the block to ``path``.

    The file is written once, atomically, when the block ends without an error (a failed or
    interrupted measurement leaves the previous record in place). Its first line is ``$ command``
    (``argv``, by default the running program's), its second :func:`machine_line`, its third
    ``# provenance:`` and :func:`~sb3_br.common.provenance.provenance_line` (taken when the block
    starts: the fingerprint's second or two is not in a timing). Without ``path`` this does nothing,
    so a command can always wrap its output in it.
    """
    if path is None:
        yield
        return
    command = "$ " + shlex.join(argv if argv is not None else _program_argv())
    header = (f"{command}\n# {time.strftime('%Y-%m-%d', time.gmtime())}, {machine_line()}\n"
              f"# provenance: {provenance_line(provenance())}\n")
    tee = _Tee(sys.stdout)
    with contextlib.redirect_stdout(tee):
        yield
    text = header + tee.kept.getvalue()
    atomic_write(path, lambda f: f.write(text.encode()))


def _program_argv() -> list[str]:
    """The command as a person would type it: ``python -m module`` or the script's path, relative."""
    main = sys.modules.get("__main__")
    spec = getattr(main, "__spec__", None)
    head = ["python", "-m", spec.name] if spec is not None and spec.name else ["python", os.path.relpath(sys.argv[0])]
    return head + sys.argv[1:]


def interleaved_rates(fns: dict[str, Callable[[], int]], repeats: int, warmup: bool = True) -> dict[str, float]:
    """Median units/s of each ``fn`` (which returns the units it did) over ``repeats``; every repeat runs
    each in turn, so that the machine's load hits every row alike (the benchmarks' side-by-side rule).

    :param warmup: run each ``fn`` once first, untimed (allocator, optimizer state, kernels)
    """
    if warmup:
        for fn in fns.values():
            fn()
    rates: dict[str, list[float]] = {name: [] for name in fns}
    for _ in range(repeats):
        for name, fn in fns.items():
            start = time.perf_counter()
            units = fn()
            rates[name].append(units / (time.perf_counter() - start))
    return {name: statistics.median(values) for name, values in rates.items()}
