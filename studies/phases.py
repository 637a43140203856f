"""Where a study's time goes: wall and CPU seconds per phase, recorded in the manifest.

:class:`PhaseClock` times nested phases exclusively (the time of a phase inside another counts for the
inner one only), so the phases add up to the study's wall time. CPU time is this process's own
(``getrusage``) plus what tasks on the study's executor report for themselves
(:meth:`PhaseClock.add_cpu`, and :meth:`PhaseClock.batch` for tasks that time their own phases): the
workers live until the study ends and may exit during a later phase, so their CPU is never read from
``RUSAGE_CHILDREN``, which would count a worker's whole life in the phase that waited for it.

The session's wall time runs from :attr:`PhaseClock.started` (the command's start); what no phase
covers (start-up, checks, the manifest) is the report's "other" row, so the rows add up to the wall
time the command prints. The report renders its time table while the report phase is still running:
:func:`live_session` lets it read the running clock (:func:`live_times`), and the numbers it showed
become the session's record, so report, manifest and command line agree to the digit.
"""

from __future__ import annotations

import contextlib
import os
import resource
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from typing import Any

PHASES = ("simulate", "consolidate", "cross-validate", "train", "score", "evaluate", "report")
"""The phases of ``study run``, in the order the report lists them. ``simulate`` includes the twins'
perception, which runs in the same worker tasks as the simulation."""


def cpu_seconds() -> float:
    """User + system CPU seconds of this process (its workers report theirs through the executor)."""
    own = resource.getrusage(resource.RUSAGE_SELF)
    return own.ru_utime + own.ru_stime


@dataclass
class _Open:
    """A phase that has not ended: its name, wall and CPU clocks at its start, and the wall and CPU
    seconds of the inner phases that ended inside it."""

    name: str
    wall0: float
    cpu0: float
    inner_wall: float = 0.0
    inner_cpu: float = 0.0


@dataclass
class PhaseClock:
    """Accumulates exclusive wall and CPU seconds per phase name; ``echo`` (if given) gets one line
    when a top-level phase starts. ``started``: when the session began (``time.perf_counter``), the
    origin of :meth:`wall_s`."""

    echo: Callable[[str], None] | None = None
    totals: dict[str, list[float]] = field(default_factory=dict)
    started: float = field(default_factory=lambda: time.perf_counter())
    _stack: list[_Open] = field(default_factory=list)
    work: dict[str, tuple[str, int]] = field(default_factory=dict)
    """Phase -> (unit, how many of it the phase did): runs simulated, folds, models, cells."""
    drives: dict[str, int] = field(default_factory=dict)
    """Phase -> SUMO drives behind its runs (simulate: a run's twins share its drive)."""
    parts: dict[str, dict[str, float]] = field(default_factory=dict)
    """Phase -> CPU seconds by part, as its tasks reported them (:meth:`add_work`)."""

    def add_work(
        self,
        name: str,
        count: int,
        unit: str,
        cpu_parts: dict[str, float] | None = None,
        drives: int | None = None,
    ) -> None:
        """Count ``count`` ``unit`` done by phase ``name`` and, from its tasks, CPU seconds by part
        (``cpu_parts``; for the simulate phase :data:`studies.executors.CPU_PARTS`). ``drives``: the
        SUMO drives behind ``count`` runs when they are fewer (twins sensed from their main run's drive)."""
        done = self.work.get(name, (unit, 0))[1]
        self.work[name] = (unit, done + count)
        if drives is not None:
            self.drives[name] = self.drives.get(name, 0) + drives
        mine = self.parts.setdefault(name, {})
        for part, cpu_s in (cpu_parts or {}).items():
            mine[part] = mine.get(part, 0.0) + cpu_s

    @contextlib.contextmanager
    def phase(self, name: str, detail: str = "") -> Iterator[None]:
        if name not in PHASES:
            raise ValueError(f"unknown phase {name!r}; valid: {', '.join(PHASES)}")
        if self.echo is not None and not self._stack:
            self.echo(f"[{name}] {detail}".rstrip())
        entry = _Open(name, time.perf_counter(), cpu_seconds())
        self._stack.append(entry)
        try:
            yield
        finally:
            self._stack.pop()
            wall = time.perf_counter() - entry.wall0
            cpu = cpu_seconds() - entry.cpu0
            total = self.totals.setdefault(name, [0.0, 0.0])
            total[0] += wall - entry.inner_wall
            total[1] += cpu - entry.inner_cpu
            if self._stack:
                self._stack[-1].inner_wall += wall
                self._stack[-1].inner_cpu += cpu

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

    def as_dict(self, totals: dict[str, list[float]] | None = None) -> dict[str, dict[str, Any]]:
        """``{phase: {"wall_s", "cpu_s"}}`` in :data:`PHASES` order (phases that did not run left out)
        of :attr:`totals` (or of ``totals``); where the phase counted its work (:meth:`add_work`) also
        ``unit``, ``count``, ``per_s`` (count per wall second), ``cpu_ms_per`` (CPU ms per unit) and
        ``drives`` where given (:meth:`add_work`),
        and where its tasks reported CPU by part, ``cpu_shares``: each part's share of the phase's CPU
        seconds, and ``other`` for the rest (the parent's scheduling, rows, pickling)."""
        totals = self.totals if totals is None else totals
        out: dict[str, dict[str, Any]] = {}
        for name in PHASES:
            if name not in totals:
                continue
            wall, cpu = totals[name]
            entry: dict[str, Any] = {"wall_s": round(wall, 3), "cpu_s": round(cpu, 3)}
            if name in self.work:
                unit, count = self.work[name]
                entry.update(
                    {
                        "unit": unit,
                        "count": count,
                        "per_s": round(count / wall, 3) if wall > 0 else None,
                        "cpu_ms_per": round(1e3 * cpu / count, 3) if count else None,
                    }
                )
                if name in self.drives:
                    entry["drives"] = self.drives[name]
            parts = self.parts.get(name)
            if parts and cpu > 0:
                shares = {part: round(min(1.0, cpu_s / cpu), 4) for part, cpu_s in parts.items()}
                shares["other"] = round(max(0.0, 1.0 - sum(parts.values()) / cpu), 4)
                entry["cpu_shares"] = shares
            out[name] = entry
        return out

    def wall_s(self) -> float:
        """Wall seconds since :attr:`started`."""
        return time.perf_counter() - self.started

    def snapshot(self, pending_cpu: dict[str, float] | None = None) -> dict[str, Any]:
        """The session so far, as the manifest records it: ``phases_last_session`` (:meth:`as_dict`,
        the phases still open counted up to now, exclusively; ``pending_cpu``: CPU seconds of tasks
        not yet added with :meth:`add_cpu`, by phase) and ``wall_s_last_session``."""
        now, cpu_now = time.perf_counter(), cpu_seconds()
        totals = {name: list(v) for name, v in self.totals.items()}
        inner_wall = inner_cpu = 0.0
        for entry in reversed(self._stack):
            wall, cpu = now - entry.wall0, cpu_now - entry.cpu0
            total = totals.setdefault(entry.name, [0.0, 0.0])
            total[0] += wall - entry.inner_wall - inner_wall
            total[1] += cpu - entry.inner_cpu - inner_cpu
            inner_wall, inner_cpu = wall, cpu
        for name, cpu_s in (pending_cpu or {}).items():
            totals.setdefault(name, [0.0, 0.0])[1] += cpu_s
        return {
            "phases_last_session": self.as_dict(totals),
            "wall_s_last_session": round(now - self.started, 3),
        }


_LIVE: dict[str, Callable[[], dict[str, Any]]] = {}


@contextlib.contextmanager
def live_session(session_id: str, snapshot: Callable[[], dict[str, Any]]) -> Iterator[Callable[[], Any]]:
    """While the body runs, :func:`live_times` of ``session_id`` (a manifest's ``session_id``) gives
    ``snapshot()``, taken at the first call and the same at every later one. Yields a function that
    returns that snapshot, or None if nobody asked."""
    taken: list[dict[str, Any]] = []

    def take() -> dict[str, Any]:
        if not taken:
            taken.append(snapshot())
        return taken[0]

    _LIVE[session_id] = take
    try:
        yield lambda: taken[0] if taken else None
    finally:
        _LIVE.pop(session_id, None)


def live_times(session_id: Any) -> dict[str, Any] | None:
    """``phases_last_session`` and ``wall_s_last_session`` of the session ``session_id`` if this process
    is running it (:func:`live_session`), else None (the manifest's own are final)."""
    take = _LIVE.get(session_id) if isinstance(session_id, str) else None
    return take() if take is not None else None
