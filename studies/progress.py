"""What ``study run`` shows while it works: one progress reporter for every phase.

:class:`Reporter` draws a rich progress bar when its stream is a terminal and writes plain timestamped
lines otherwise (a new line every :data:`LINE_STEP` of the phase or every :data:`LINE_EVERY_S` seconds
with news, and one when the phase ends), so ``sightline study run ... > log.txt`` tells the same story
as it goes. Each phase is a :class:`Tracker` over its tasks (simulation chunks, folds, final fits,
cells), each task weighing what it counts in (runs, epochs, scorings): the bar and its ETA follow the
weights, the count says how many runs or tasks are done.

Tasks report partial progress (an epoch, a variant scored) with :func:`emit`, under the key
(:meth:`Tracker.key`) they were given. In the study's process the report goes straight to the
reporter (:func:`listening`); a local pool worker sends it through the queue its pool gave it
(:func:`install_queue`), which the executor drains while it waits for results (:func:`post`); a
Ray worker has no queue, and its tasks show up only when they finish. A report costs one queue put
per epoch or per variant scored, never per frame.
"""

from __future__ import annotations

import contextlib
import datetime as dt
import sys
import time
from collections.abc import Callable, Iterator, Sequence
from typing import Any, TextIO

LINE_STEP = 0.05
"""Without a terminal: a new line once the phase has moved on by this share of its work..."""
LINE_EVERY_S = 10.0
"""...or this many seconds have passed since the last line and something moved."""

Key = tuple[int, int]
"""A task's progress key: (the tracker's batch number, the task's index in it)."""
Event = tuple[Key, float, str]
"""What :func:`emit` sends: the key, the task's units done so far, a note (what it is doing)."""

_SINK: Callable[[Event], None] | None = None


def emit(key: Key | None, done: float, note: str = "") -> None:
    """Report, from inside a task, that task ``key`` has done ``done`` of its units (epochs, variants
    scored); a no-op where nobody listens (no key, a Ray worker, a study without progress)."""
    sink = _SINK
    if sink is not None and key is not None:
        sink((key, done, note))


def post(event: Event) -> None:
    """Hand ``event`` (drained from a pool's queue) to this process's listener, if any."""
    sink = _SINK
    if sink is not None:
        sink(event)


def install_queue(queue: Any) -> None:
    """A pool worker's side: send every :func:`emit` through ``queue`` (a ``multiprocessing`` queue of
    the pool's context; the study's process drains it). The worker never waits for the queue at exit."""
    global _SINK
    queue.cancel_join_thread()
    _SINK = queue.put


@contextlib.contextmanager
def listening(reporter: Reporter) -> Iterator[None]:
    """While the body runs, this process's :func:`emit` and :func:`post` reach ``reporter``."""
    global _SINK
    previous, _SINK = _SINK, reporter.receive
    try:
        yield
    finally:
        _SINK = previous


def duration(seconds: float | None) -> str:
    """``H:MM:SS`` (``-:--:--`` when unknown)."""
    if seconds is None or seconds != seconds or seconds == float("inf"):
        return "-:--:--"
    s = max(0, round(seconds))
    return f"{s // 3600}:{s % 3600 // 60:02d}:{s % 60:02d}"


class Tracker:
    """Progress of one phase: tasks ``0..n-1`` of ``weights`` units each (a chunk's runs, a fit's
    epochs); ``count="units"`` counts the units done (runs), ``"tasks"`` the tasks finished (folds).
    ``done_units`` of ``total_units`` were done before (a resumed study's stored runs)."""

    def __init__(
        self,
        reporter: Reporter,
        batch: int,
        name: str,
        unit: str,
        weights: Sequence[float],
        count: str,
        done_units: float,
        total_units: float | None,
    ) -> None:
        self.reporter = reporter
        self.batch = batch
        self.name = name
        self.unit = unit
        self.weights = [float(w) for w in weights]
        self.count = count
        self.done = [0.0] * len(self.weights)
        self.finished = [False] * len(self.weights)
        self.before = float(done_units)
        self.total = float(total_units) if total_units is not None else self.before + sum(self.weights)
        self.note_text = ""
        self.started = reporter.clock()
        self.last_line_at = self.started
        self.last_line_units = self.units

    def key(self, index: int) -> Key:
        """The key task ``index`` reports under (:func:`emit`)."""
        return (self.batch, index)

    @property
    def units(self) -> float:
        return self.before + sum(self.done)

    def count_text(self) -> str:
        if self.count == "units":
            return f"{self.units:.0f}/{self.total:.0f} {self.unit}"
        return f"{sum(self.finished)}/{len(self.weights)} {self.unit}"

    def eta_s(self) -> float | None:
        """Seconds left at the rate of this session's work so far (None before any)."""
        elapsed = self.reporter.clock() - self.started
        moved = self.units - self.before
        if moved <= 0 or elapsed <= 0:
            return None
        return max(0.0, (self.total - self.units) * elapsed / moved)

    def advance(self, index: int, done: float, note: str = "") -> None:
        """Task ``index`` has done ``done`` of its units (never more than its weight, never back)."""
        if not 0 <= index < len(self.weights) or self.finished[index]:
            return
        self.done[index] = max(self.done[index], min(float(done), self.weights[index]))
        if note:
            self.note_text = note
        self.reporter.update(self)

    def finish(self, index: int, note: str = "") -> None:
        """Task ``index`` is done: all its units count (a fit that stopped early included)."""
        if not 0 <= index < len(self.weights) or self.finished[index]:
            return
        self.done[index] = self.weights[index]
        self.finished[index] = True
        if note:
            self.note_text = note
        self.reporter.update(self)

    def note(self, text: str) -> None:
        self.note_text = text
        self.reporter.update(self)


class Reporter:
    """Shows the progress of a study's phases on ``stream`` (default stdout): ``mode`` ``"rich"`` (a
    live bar), ``"lines"`` (timestamped lines) or ``"off"``; :func:`choose_mode` picks rich for a
    terminal. ``clock`` (monotonic seconds) and ``now`` (the wall clock of the lines) are there for
    tests."""

    def __init__(
        self,
        mode: str,
        stream: TextIO | None = None,
        clock: Callable[[], float] = time.monotonic,
        now: Callable[[], dt.datetime] = dt.datetime.now,
    ) -> None:
        if mode not in ("rich", "lines", "off"):
            raise ValueError(f"unknown progress mode {mode!r}")
        self.mode = mode
        self.stream = stream if stream is not None else sys.stdout
        self.clock = clock
        self.now = now
        self.active: Tracker | None = None
        self._batches = 0
        self._bar: Any = None
        self._task_id: Any = None

    def _line(self, text: str) -> None:
        print(f"{self.now():%H:%M:%S} {text}", file=self.stream, flush=True)

    def message(self, text: str) -> None:
        """One line of the story (a phase starting)."""
        if self.mode == "lines":
            self._line(text)
        elif self.mode == "rich":
            self._live().console.print(text, markup=False, highlight=False)

    def _live(self) -> Any:
        if self._bar is None:
            from rich.console import Console
            from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn

            self._bar = Progress(
                TextColumn("{task.description}", markup=False),
                BarColumn(),
                TextColumn("{task.fields[count]}", markup=False),
                TimeElapsedColumn(),
                TextColumn("ETA"),
                TimeRemainingColumn(),
                TextColumn("{task.fields[note]}", markup=False),
                console=Console(file=self.stream),
                redirect_stdout=False,
                redirect_stderr=False,
            )
            self._bar.start()
        return self._bar

    @contextlib.contextmanager
    def track(
        self,
        name: str,
        unit: str,
        weights: Sequence[float],
        count: str = "tasks",
        done_units: float = 0.0,
        total_units: float | None = None,
    ) -> Iterator[Tracker]:
        """A :class:`Tracker` for phase ``name`` while the body runs; its end is one line (how much
        was done, in how long)."""
        self._batches += 1
        tracker = Tracker(self, self._batches, name, unit, weights, count, done_units, total_units)
        self.active = tracker
        if self.mode == "rich":
            self._task_id = self._live().add_task(
                name, total=max(tracker.total, 1e-9), completed=tracker.units, count="", note=""
            )
        self.update(tracker)
        try:
            yield tracker
        finally:
            self.active = None
            took = duration(self.clock() - tracker.started)
            if self.mode == "rich" and self._task_id is not None:
                self._live().remove_task(self._task_id)
                self._task_id = None
                self._live().console.print(
                    f"{name}: {tracker.count_text()} in {took}", markup=False, highlight=False
                )
            elif self.mode == "lines":
                self._line(f"{name}: {tracker.count_text()} in {took}")

    def receive(self, event: Event) -> None:
        """A task's report (:func:`emit`): goes to the phase it belongs to, if that is still running."""
        (batch, index), done, note = event
        if self.active is not None and self.active.batch == batch:
            self.active.advance(index, done, note)

    def update(self, tracker: Tracker) -> None:
        if self.mode == "rich" and self._task_id is not None:
            self._live().update(
                self._task_id,
                completed=tracker.units,
                count=tracker.count_text(),
                note=tracker.note_text,
            )
        elif self.mode == "lines":
            now = self.clock()
            units = tracker.units
            moved = units - tracker.last_line_units
            due = moved >= LINE_STEP * tracker.total or (
                moved > 0 and now - tracker.last_line_at >= LINE_EVERY_S
            )
            if due and units < tracker.total:  # the phase's end has its own line
                share = units / tracker.total
                text = (
                    f"{tracker.name}: {tracker.count_text()} ({share:.0%}), "
                    f"{duration(now - tracker.started)} elapsed, ETA {duration(tracker.eta_s())}"
                )
                self._line(text + (f" - {tracker.note_text}" if tracker.note_text else ""))
                tracker.last_line_at, tracker.last_line_units = now, units

    def close(self) -> None:
        """Stop the live bar (the terminal keeps what it printed)."""
        if self._bar is not None:
            self._bar.stop()
            self._bar = None


def choose_mode(enabled: bool, stream: TextIO | None = None) -> str:
    """``"off"`` unless ``enabled``; ``"rich"`` when ``stream`` (default stdout) is a terminal, else
    ``"lines"``."""
    if not enabled:
        return "off"
    stream = stream if stream is not None else sys.stdout
    try:
        tty = stream.isatty()
    except (AttributeError, ValueError):
        tty = False
    return "rich" if tty else "lines"
