"""A worker process's stderr, copied through to this process's and its last lines kept.

A ``spawn`` worker that dies before it answers (an import that fails in the fresh interpreter, a
script without ``if __name__ == "__main__":`` whose body starts another worker while the child
imports it) leaves only its exit status to the team: its traceback went to the terminal and the
error said "exit status 1". :class:`StderrTail` gives the worker a pipe as its stderr (file
descriptor 2, inherited when it starts), copies everything written there to this process's
stderr as before, and keeps the last lines, so the team's error can quote the worker's own.
"""

from __future__ import annotations

import contextlib
import os
import re
import sys
import threading
from collections import deque
from collections.abc import Iterator

# The line of a traceback that names the exception: ``RuntimeError: ...``, ``torch.OutOfMemoryError: ...``.
_EXCEPTION_LINE = re.compile(r"^[A-Za-z_][\w.]*(Error|Exception|Exit|Interrupt)\b:?")
MAX_LINE = 400  # characters of the quoted line (longer ones end in '...')


class StderrTail:
    """A pipe to hand a worker as its stderr: copied to this process's stderr, the last lines kept.

    :param keep: how many of the last lines to keep
    """

    def __init__(self, keep: int = 50) -> None:
        self.lines: deque[str] = deque(maxlen=keep)
        self._read, self._write = os.pipe()
        self._out = os.dup(2)  # where the worker's output goes on: this process's stderr, as it is now
        self._partial = b""
        self._thread = threading.Thread(target=self._pump, daemon=True, name="sb3-br-worker-stderr")
        self._thread.start()

    @contextlib.contextmanager
    def as_stderr(self) -> Iterator[None]:
        """While a worker starts inside this block, it inherits the pipe as its file descriptor 2.

        This process's own stderr writes of that moment go through the pipe too and are copied on.
        """
        sys.stderr.flush()
        saved = os.dup(2)
        os.dup2(self._write, 2)
        try:
            yield
        finally:
            sys.stderr.flush()
            os.dup2(saved, 2)
            os.close(saved)
            os.close(self._write)  # the worker holds the only write end now: its exit ends the copying

    def _pump(self) -> None:
        try:
            while chunk := os.read(self._read, 65536):
                with contextlib.suppress(OSError):
                    os.write(self._out, chunk)
                self._keep(chunk)
        except OSError:
            pass
        finally:
            self._keep(b"\n")
            os.close(self._read)
            os.close(self._out)

    def _keep(self, chunk: bytes) -> None:
        *done, self._partial = (self._partial + chunk).split(b"\n")
        self.lines.extend(line.decode(errors="replace").rstrip() for line in done)

    def last_error(self, timeout: float = 2.0) -> str | None:
        """The worker's last exception line (with its indented continuation), or its last non-empty line;
        ``None`` when it wrote nothing. Waits up to ``timeout`` s for the copying to finish (the worker's exit)."""
        self._thread.join(timeout)
        lines = [line for line in self.lines if line.strip()]
        if not lines:
            return None
        for i in range(len(lines) - 1, -1, -1):
            if _EXCEPTION_LINE.match(lines[i]):
                text = " ".join(part.strip() for part in [lines[i], *lines[i + 1:]] if part.startswith((" ", "\t"))
                                or part is lines[i])
                return _shorten(text)
        return _shorten(lines[-1].strip())


def _shorten(text: str) -> str:
    return text if len(text) <= MAX_LINE else text[: MAX_LINE - 3] + "..."
