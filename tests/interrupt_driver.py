"""A program for ``tests/test_signals.py`` to interrupt: ``python -m tests.interrupt_driver EVENTS``
runs tasks on a :func:`core.pool.process_pool` of two workers as ``sightline simulate`` does (SIGTERM
turned into KeyboardInterrupt, exit code 130 on an interrupt) and marks each step it reaches with an
empty file in the folder EVENTS, so the test can send its signal at that step:

``ready`` (nothing started), ``pool`` (pool made, the tasks about to go in and the workers to be
spawned for them), ``init-PID`` (worker PID in its initializer), ``task-PID-I`` (worker PID computing
task I), ``send-PID-I`` (worker PID writing its I-th result, 16 MiB, into the result pipe),
``shutdown`` (every result in; the pool's shutdown waits for the slow tasks still running)."""

from __future__ import annotations

import itertools
import os
import signal
import sys
import time
from multiprocessing.connection import Connection
from pathlib import Path
from typing import Any

from sightline.core.pool import process_pool

RESULT_BYTES = 16 * 2**20
TASKS = 6
SLOW_TASK_S = 30.0


def mark(events: Path, name: str) -> None:
    """Create ``events/name`` (by a rename, so a test never sees a file that is not there yet)."""
    tmp = events / f".{name}.tmp"
    tmp.touch()
    tmp.rename(events / name)


def _mark_big_writes(events: Path) -> None:
    """Make this worker mark ``send-PID-I`` as it starts writing a result's body into the result pipe
    (the write after the 4-byte length): :class:`multiprocessing.connection.Connection` sends a message
    over 16 KiB as two writes, and a worker killed between them leaves the reader a length and not
    the bytes it announced."""
    send = Connection._send
    count = itertools.count()

    def marked(self: Connection, buf: Any, write: Any = os.write) -> None:
        if len(buf) >= RESULT_BYTES:
            mark(events, f"send-{os.getpid()}-{next(count)}")
        send(self, buf, write)

    Connection._send = marked  # type: ignore[method-assign]


def init(events: str) -> None:
    """A worker's initializer: marks ``init-PID``, then takes a while, as a SUMO session's start does."""
    _mark_big_writes(Path(events))
    mark(Path(events), f"init-{os.getpid()}")
    time.sleep(0.2)


def task(events: str, index: int) -> bytes:
    """Marks ``task-PID-I``, computes for a moment and returns :data:`RESULT_BYTES`."""
    mark(Path(events), f"task-{os.getpid()}-{index}")
    deadline = time.monotonic() + 0.05
    while time.monotonic() < deadline:
        pass
    return b"x" * RESULT_BYTES


def slow(seconds: float) -> None:
    """A task still running when the results are in: the pool's shutdown waits for it."""
    time.sleep(seconds)


def _interrupt(signum: int, frame: object) -> None:
    raise KeyboardInterrupt


def main(events: Path) -> int:
    signal.signal(signal.SIGTERM, _interrupt)
    try:
        mark(events, "ready")
        with process_pool(2, init, (str(events),)) as pool:
            mark(events, "pool")
            futures = [pool.submit(task, str(events), i) for i in range(TASKS)]
            sizes = [len(f.result()) for f in futures]
            for _ in range(2):
                pool.submit(slow, SLOW_TASK_S)
            mark(events, "shutdown")
        print(sum(sizes))
        return 0
    except KeyboardInterrupt:
        print("error: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    raise SystemExit(main(Path(sys.argv[1])))
