"""Where a study's time goes: wall and CPU seconds per phase, recorded in the manifest.

:class:`PhaseClock` times nested phases exclusively (the time of a phase inside another counts for the
inner one only), so the phases add up to the study's wall time. CPU time is this process's own
(``getrusage``) plus what tasks on the study's executor report for themselves
(:meth:`PhaseClock.add_cpu`, and :meth:`PhaseClock.batch` for tasks that time their own phases): the
workers live until the study ends and may exit during a later phase, so their CPU is never read from
``RUSAGE_CHILDREN``, which would count a worker's whole life in the phase that waited for it.
"""

from __future__ import annotations

import contextlib
import os
import resource
import sys
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field

PHASES = ("simulate", "consolidate", "cross-validate", "train", "score", "evaluate", "report")
"""The phases of ``study run``, in the order the report lists them. ``simulate`` includes the twins'
perception, which runs in the same worker tasks as the simulation."""


def cpu_seconds() -> float:
    """User + system CPU seconds of this process (its workers report theirs through the executor)."""
    own = resource.getrusage(resource.RUSAGE_SELF)
    return own.ru_utime + own.ru_stime


@dataclass
class PhaseClock:
    """Accumulates exclusive wall and CPU seconds per phase name; ``echo`` (if given) gets one line
    when a top-level phase starts."""

    echo: Callable[[str], None] | None = None
    totals: dict[str, list[float]] = field(default_factory=dict)
    _stack: list[list[float]] = field(default_factory=list)

    @contextlib.contextmanager
    def phase(self, name: str, detail: str = "") -> Iterator[None]:
        if name not in PHASES:
            raise ValueError(f"unknown phase {name!r}; valid: {', '.join(PHASES)}")
        if self.echo is not None and not self._stack:
            self.echo(f"[{name}] {detail}".rstrip())
        entry = [time.perf_counter(), cpu_seconds(), 0.0, 0.0]
        self._stack.append(entry)
        try:
            yield
        finally:
            self._stack.pop()
            wall = time.perf_counter() - entry[0]
            cpu = cpu_seconds() - entry[1]
            total = self.totals.setdefault(name, [0.0, 0.0])
            total[0] += wall - entry[2]
            total[1] += cpu - entry[3]
            if self._stack:
                self._stack[-1][2] += wall
                self._stack[-1][3] += cpu

    @contextlib.contextmanager
    def batch(self, name: str, detail: str = "") -> Iterator[list[tuple[dict[str, list[float]], int]]]:
        """Phase ``name`` around a batch of tasks that time themselves: the body appends each task's
        ``(totals, pid)`` (its own :class:`PhaseClock`'s :attr:`totals` and the pid it ran in). The
        batch's wall time is then shared among the phases the tasks timed, in proportion to their
        summed task wall times (parallel tasks overlap, so only the batch's wall is real), and their CPU
        seconds go to those phases: moved out of ``name`` for tasks that ran in this process (already
        counted there), added for tasks that ran elsewhere. Ignore the executor's own CPU count for the
        batch (it would count those seconds twice)."""
        parts: list[tuple[dict[str, list[float]], int]] = []
        before = self.totals.get(name, [0.0, 0.0])[0]
        with self.phase(name, detail):
            yield parts
        wall = self.totals[name][0] - before
        task_wall = {p: sum(t.get(p, [0.0, 0.0])[0] for t, _ in parts) for p in PHASES}
        total_wall = sum(task_wall.values())
        here = self.totals[name]
        for phase in PHASES:
            cpu = sum(t.get(phase, [0.0, 0.0])[1] for t, _ in parts)
            local = sum(t.get(phase, [0.0, 0.0])[1] for t, pid in parts if pid == os.getpid())
            if phase == name:
                here[1] += cpu - local
                continue
            if task_wall[phase] == 0.0 and cpu == 0.0:
                continue
            share = wall * task_wall[phase] / total_wall if total_wall > 0 else 0.0
            total = self.totals.setdefault(phase, [0.0, 0.0])
            total[0] += share
            total[1] += cpu
            here[0] -= share
            here[1] -= local

    def add_cpu(self, name: str, cpu_s: float) -> None:
        """Count ``cpu_s`` seconds that processes still alive spent for phase ``name`` (tasks on a pool
        that outlives the phase, whose CPU ``getrusage`` sees only when the pool shuts down)."""
        self.totals.setdefault(name, [0.0, 0.0])[1] += cpu_s

    def as_dict(self) -> dict[str, dict[str, float]]:
        """``{phase: {"wall_s", "cpu_s"}}`` in :data:`PHASES` order (phases that did not run left out)."""
        return {
            name: {"wall_s": round(self.totals[name][0], 3), "cpu_s": round(self.totals[name][1], 3)}
            for name in PHASES
            if name in self.totals
        }


def stderr_echo(line: str) -> None:
    print(line, file=sys.stderr, flush=True)
