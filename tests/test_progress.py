"""The study's progress reporter (studies/progress.py): counts, ETA and when a line is written without a
terminal, the routing of task reports, and the local pool's channel from its workers."""

from __future__ import annotations

import datetime as dt
import io
import time
from typing import Any

import pytest

from sightline.studies import progress
from sightline.studies.progress import Reporter, choose_mode, duration


class _Clock:
    """Monotonic seconds that move only when the test says so."""

    def __init__(self) -> None:
        self.t = 1000.0

    def __call__(self) -> float:
        return self.t


def _lines_reporter() -> tuple[Reporter, _Clock, io.StringIO]:
    clock, out = _Clock(), io.StringIO()
    reporter = Reporter("lines", out, clock=clock, now=lambda: dt.datetime(2025, 1, 2, 3, 4, 5))
    return reporter, clock, out


def test_duration_is_hours_minutes_seconds() -> None:
    assert duration(0) == "0:00:00"
    assert duration(3725.4) == "1:02:05"
    assert duration(None) == duration(float("nan")) == "-:--:--"


def test_lines_give_counts_share_elapsed_and_eta() -> None:
    """20 chunks of 2 runs, one per second: every chunk is 5% of the work, so each writes a line (the
    last one the phase's end); after 3 chunks, 6 of 40 runs took 3 s, so 34 runs take 17 s more."""
    reporter, clock, out = _lines_reporter()
    with reporter.track("simulate", "runs", [2] * 20, "units") as bar:
        for i in range(20):
            clock.t += 1.0
            bar.finish(i, f"chunk {i}")
    lines = out.getvalue().splitlines()
    assert len(lines) == 20
    assert lines[2] == "03:04:05 simulate: 6/40 runs (15%), 0:00:03 elapsed, ETA 0:00:17 - chunk 2"
    assert lines[-1] == "03:04:05 simulate: 40/40 runs in 0:00:20"


def test_lines_come_every_five_percent_or_ten_seconds() -> None:
    """One fit of 100 epochs: at 1 s an epoch a line every 5 epochs (5%); at 3 s an epoch every 4
    epochs (10 s passed first); never a line when nothing moved."""
    reporter, clock, out = _lines_reporter()
    with reporter.track("train", "models", [100]) as bar:
        for epoch in range(1, 21):
            clock.t += 1.0
            bar.advance(0, epoch)
        fast = len(out.getvalue().splitlines())
        for epoch in range(21, 33):
            clock.t += 3.0
            bar.advance(0, epoch)
        clock.t += 60.0
        bar.advance(0, 32)  # no news: no line
    lines = out.getvalue().splitlines()
    assert fast == 4  # epochs 5, 10, 15, 20
    assert [line.split(": ")[1].split(" (")[0] for line in lines[fast:-1]] == ["0/1 models"] * 3
    assert [line.split("(")[1].split("%")[0] for line in lines[fast:-1]] == ["24", "28", "32"]


def test_a_task_counts_whole_when_it_finishes_and_reports_go_to_their_phase() -> None:
    """A fold stopped early (3 of 10 epochs) counts its 10 epochs when it finishes; a report of an
    earlier phase (another batch) or beyond a task's weight changes nothing."""
    reporter = Reporter("off")
    with reporter.track("cross-validate", "folds", [10, 10]) as first:
        reporter.receive((first.key(0), 3, "lstm fold 1/2 epoch 3/10"))
        assert first.units == 3 and first.note_text == "lstm fold 1/2 epoch 3/10"
        first.finish(0)
        assert first.units == 10 and first.count_text() == "1/2 folds"
    with reporter.track("train", "models", [4]) as second:
        reporter.receive((first.key(0), 2, "stale"))  # a late report of the finished phase
        reporter.receive((second.key(0), 99, "too far"))
        assert second.units == 4 and second.count_text() == "0/1 models"
        reporter.receive((second.key(0), 1, "back"))
        assert second.units == 4


def test_stored_runs_count_but_do_not_speed_up_the_eta() -> None:
    """A resumed study: 30 of 40 runs stored; 5 more in 10 s leave 5 runs, 10 s."""
    reporter, clock, _ = _lines_reporter()
    with reporter.track("simulate", "runs", [5, 5], "units", 30, 40) as bar:
        clock.t += 10.0
        bar.finish(0)
        assert bar.count_text() == "35/40 runs" and bar.eta_s() == pytest.approx(10.0)


def test_off_writes_nothing_and_rich_ends_with_the_phase_line() -> None:
    out = io.StringIO()
    quiet = Reporter("off", out)
    with quiet.track("simulate", "runs", [1], "units") as bar:
        quiet.message("[simulate] 1 run")
        bar.finish(0)
    assert out.getvalue() == ""
    rich = Reporter("rich", out)
    rich.message("[simulate] 2 runs in 1 chunk")
    with rich.track("simulate", "runs", [2], "units") as bar:
        bar.finish(0)
    rich.close()
    text = out.getvalue()
    assert "[simulate] 2 runs in 1 chunk" in text and "simulate: 2/2 runs in 0:00:0" in text


def test_the_mode_follows_the_stream() -> None:
    class Tty(io.StringIO):
        def isatty(self) -> bool:
            return True

    assert choose_mode(True, io.StringIO()) == "lines"
    assert choose_mode(True, Tty()) == "rich"
    assert choose_mode(False, Tty()) == "off"


def _epochs_task(key: progress.Key, epochs: int) -> int:
    """A task that reports each of its epochs, as a fit does."""
    for epoch in range(1, epochs + 1):
        progress.emit(key, epoch, f"epoch {epoch}/{epochs}")
        time.sleep(0.4)
    return epochs


class _Recorder(Reporter):
    def __init__(self) -> None:
        super().__init__("off")
        self.events: list[Any] = []

    def receive(self, event: Any) -> None:
        self.events.append(event)
        super().receive(event)


@pytest.mark.parametrize("workers", [1, 2])
def test_workers_report_epochs_to_the_study_process(workers: int) -> None:
    """``run_calls`` on the local executor: a task's epoch reports reach the study's reporter while it
    runs (from the pool's workers through its queue, or directly with one worker, which runs the
    calls here); ``on_done`` names every call as it finishes; results keep the calls' order."""
    from sightline.studies.executors import LocalExecutor

    reporter = _Recorder()
    pool = LocalExecutor(workers)
    finished: list[int] = []
    try:
        with progress.listening(reporter), reporter.track("train", "models", [3, 3]) as bar:
            calls = [(bar.key(0), 3), (bar.key(1), 3)]
            results = pool.run_calls(_epochs_task, calls, on_done=finished.append)
            assert bar.units == 6
    finally:
        pool.close()
    assert results == [3, 3] and sorted(finished) == [0, 1]
    for i in (0, 1):
        seen = [done for (key, done, _) in reporter.events if key == (bar.batch, i)]
        assert seen and set(seen) <= {1, 2, 3}, (i, reporter.events)
    assert progress._SINK is None  # listening ended
