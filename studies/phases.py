"""Where a study's time goes: wall and CPU seconds per phase, recorded in the manifest.

:class:`PhaseClock` times nested phases exclusively (the time of a phase inside another counts for the
inner one only), so the phases add up to the study's wall time. CPU time is this process's plus that of
its finished children (``getrusage``): the simulation pool's workers count when it shuts down at the
end of the simulate phase; training tasks report their own CPU seconds (:meth:`PhaseClock.add_cpu`),
because their pool lives on until the study ends.
"""

from __future__ import annotations

import contextlib
import resource
import sys
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field

PHASES = ("simulate", "consolidate", "cross-validate", "train", "score", "evaluate", "report")
"""The phases of ``study run``, in the order the report lists them. ``simulate`` includes the twins'
perception, which runs in the same worker tasks as the simulation."""


def cpu_seconds() -> float:
    """User + system CPU seconds of this process and its waited-for children."""
    own = resource.getrusage(resource.RUSAGE_SELF)
    kids = resource.getrusage(resource.RUSAGE_CHILDREN)
    return own.ru_utime + own.ru_stime + kids.ru_utime + kids.ru_stime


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
