"""Interrupts with real worker processes: SIGINT or SIGTERM stops ``simulate --workers 2`` within
seconds with every worker gone (exit 130, nothing written); after ``kill -9`` of the parent the
workers notice and exit on their own. Before: the workers simulated every queued run after a
SIGINT, a second SIGINT hung the command, and kill -9 left them alive for minutes.

The signal goes out at a step the program under test reached, never after a set time: both workers
have started their SUMO sessions (their saved start states, complete, in the pool's scratch folder),
the pool's scratch folder appeared, the output folder appeared, or :mod:`tests.interrupt_driver`
marked a step (a worker in its initializer, in a task, sending a result; the pool's shutdown).
Some points add a few milliseconds after their step, to land inside it. Every wait polls for its
condition up to a deadline; the bounds asserted (:data:`EXIT_S`) are far above what a working stop
takes (under 1.5 s) and far below what a regression takes (minutes of queued runs, or forever)."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path

import pytest

EXIT_S = 5.0
"""How long after the signal the interrupted program must have exited."""
GONE_S = 5.0
"""How long after it exited every process of its process group must be gone."""


def _pool_workers(pid: int) -> set[int]:
    """The pool workers among the children of ``pid`` (from /proc): spawn's resource tracker is a
    child too; the workers are the ones running ``spawn_main``. A process that ends while it is read
    is left out."""
    out = set()
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            fields = (entry / "stat").read_text().rsplit(")", 1)[1].split()
            if int(fields[1]) == pid and "spawn_main" in (entry / "cmdline").read_text():
                out.add(int(entry.name))
        except OSError:
            continue
    return out


def _group(pgid: int) -> set[int]:
    """The live (not zombie) processes of process group ``pgid``, from /proc."""
    out = set()
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            fields = (entry / "stat").read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(fields[2]) == pgid and fields[0] != "Z":
            out.add(int(entry.name))
    return out


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"


def _started_sessions(tmp: Path) -> int:
    """SUMO sessions of the pool's workers that are up: their start states saved, complete (SUMO
    writes the closing tag last), in the pool's scratch folder under ``tmp``. A worker saves its state
    at the end of its initializer and then takes queued runs."""
    done = 0
    for state in tmp.glob("sightline-pool-*/sightline-state-*.xml"):
        try:
            done += state.read_bytes().rstrip().endswith(b"</snapshot>")
        except OSError:  # removed meanwhile
            continue
    return done


def _start(out: Path) -> tuple[subprocess.Popen[bytes], set[int]]:
    cmd = [sys.executable, "-m", "sightline.studies.cli", "simulate", "-n", "cross4", "--runs", "20000"]
    cmd += ["--workers", "2", "--no-sensors", "--out", str(out)]
    # the pool's scratch folder (its workers' SUMO state files) goes here, where the tests can see it
    env = {**os.environ, "TMPDIR": str(out.parent)}
    proc = subprocess.Popen(
        cmd, start_new_session=True, stdout=subprocess.PIPE, stderr=subprocess.PIPE, env=env
    )
    deadline = time.monotonic() + 180
    while _started_sessions(out.parent) < 2:
        if proc.poll() is not None:
            pytest.fail(f"simulate ended early: {proc.stderr.read().decode() if proc.stderr else ''}")
        if time.monotonic() > deadline:
            os.killpg(proc.pid, signal.SIGKILL)
            pytest.fail("the pool's workers never started their SUMO sessions")
        time.sleep(0.05)
    # both workers are past their initializer, so both are alive and the queued runs are theirs
    workers = _pool_workers(proc.pid)
    assert len(workers) == 2, workers
    return proc, workers


def _wait_gone(pids: set[int], seconds: float) -> set[int]:
    """Poll until none of ``pids`` is alive or ``seconds`` have passed; the ones still alive."""
    deadline = time.monotonic() + seconds
    while True:
        left = {p for p in pids if _alive(p)}
        if not left or time.monotonic() > deadline:
            return left
        time.sleep(0.05)


@pytest.mark.sumo
@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_interrupt_stops_simulate_and_its_workers(tmp_path: Path, sig: signal.Signals) -> None:
    out = tmp_path / "d"
    proc, workers = _start(out)
    proc.send_signal(sig)
    try:
        rc = proc.wait(timeout=60)  # all 20000 runs would take minutes
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        pytest.fail("simulate did not stop within 60 s")
    assert rc == 130
    assert _wait_gone(workers, 30) == set()
    assert not (out / "runs.parquet").exists()
    err = proc.stderr.read().decode() if proc.stderr else ""
    assert "error: interrupted" in err and "Traceback" not in err
    # regression: the killed workers' SUMO state files were left in the temporary folder
    assert sorted(p.name for p in out.parent.glob("sightline-*")) == []


@pytest.mark.sumo
def test_workers_exit_when_the_parent_is_killed(tmp_path: Path) -> None:
    proc, workers = _start(tmp_path / "d")
    proc.kill()
    proc.wait()
    left = _wait_gone(workers, 60)  # the kernel kills them with it, or their watcher sees it go
    for pid in left:  # pragma: no cover - only on failure
        os.kill(pid, signal.SIGKILL)
    assert left == set()


def _stop(proc: subprocess.Popen[bytes], sig: signal.Signals, group: bool) -> tuple[int, str]:
    """Send ``sig`` to ``proc`` (``group``: to its whole process group, as a Ctrl-C in a terminal does)
    and wait :data:`EXIT_S` for it to exit and :data:`GONE_S` more for every process of its group
    (workers, the resource tracker) to be gone; returns its exit code and its stderr. A program that
    does not stop is killed, group and all, and the test fails."""
    if group:
        os.killpg(proc.pid, sig)
    else:
        proc.send_signal(sig)
    try:
        rc = proc.wait(timeout=EXIT_S)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()
        pytest.fail(f"not stopped {EXIT_S} s after {sig.name}")
    left = _wait_gone(_group(proc.pid), GONE_S)
    for pid in left:  # pragma: no cover - only on failure
        os.kill(pid, signal.SIGKILL)
    assert left == set(), f"alive {GONE_S} s after the exit: {left}"
    return rc, proc.stderr.read().decode() if proc.stderr else ""


def _wait_for(proc: subprocess.Popen[bytes], found: Callable[[], bool], what: str) -> None:
    """Poll ``found`` until true; fail if ``proc`` ends or 120 s pass first."""
    deadline = time.monotonic() + 120
    while not found():
        if proc.poll() is not None:
            pytest.fail(f"ended before {what}: {proc.stderr.read().decode() if proc.stderr else ''}")
        if time.monotonic() > deadline:
            os.killpg(proc.pid, signal.SIGKILL)
            pytest.fail(f"never reached {what}")
        time.sleep(0.001)


# (step marked by tests/interrupt_driver.py, a glob, or "worker": a worker process is there, still
# importing; seconds after it; signal; to the whole group)
POOL_POINTS = [
    ("ready", 0.0, signal.SIGINT, False),  # before the pool
    ("ready", 0.0, signal.SIGTERM, True),
    ("pool", 0.0, signal.SIGINT, False),  # the workers being spawned
    ("pool", 0.002, signal.SIGINT, True),
    ("pool", 0.01, signal.SIGTERM, False),
    ("pool", 0.03, signal.SIGINT, True),
    ("worker", 0.0, signal.SIGINT, True),  # a worker starting, not yet in its initializer
    ("worker", 0.2, signal.SIGINT, True),
    ("worker", 0.1, signal.SIGTERM, False),
    ("init-*", 0.0, signal.SIGINT, False),  # a worker in its initializer
    ("init-*", 0.0, signal.SIGINT, True),
    ("task-*", 0.0, signal.SIGINT, False),  # mid-task
    ("task-*", 0.02, signal.SIGTERM, False),
    ("task-*-2", 0.0, signal.SIGTERM, True),
    ("send-*", 0.0, signal.SIGINT, False),  # a result in the pipe
    ("send-*", 0.005, signal.SIGINT, False),
    ("send-*", 0.02, signal.SIGTERM, False),
    ("send-*-1", 0.0, signal.SIGINT, True),
    ("shutdown", 0.0, signal.SIGINT, False),  # the pool's shutdown waiting for running tasks
    ("shutdown", 0.1, signal.SIGTERM, False),
]


@pytest.mark.parametrize(
    ("step", "after_s", "sig", "group"),
    POOL_POINTS,
    ids=[f"{s}+{a * 1000:g}ms-{g.name}{'-group' if grp else ''}" for s, a, g, grp in POOL_POINTS],
)
def test_interrupt_at_every_step_of_a_pool(
    tmp_path: Path, step: str, after_s: float, sig: signal.Signals, group: bool
) -> None:
    """Wherever the signal lands, the program exits 130 within :data:`EXIT_S` with one error line and
    no traceback (none from a worker either), its workers and every other process it started are
    gone, and so is the pool's scratch folder. Before: an interrupt while a worker sent a result over
    16 KiB hung the program at exit for good (the pool's thread waited for the rest of the result),
    one while the pool's shutdown waited for running tasks waited for them, and a Ctrl-C while a
    worker imported printed that worker's traceback."""
    events, tmp = tmp_path / "events", tmp_path / "tmp"
    events.mkdir()
    tmp.mkdir()
    proc = subprocess.Popen(
        [sys.executable, "-m", "tests.interrupt_driver", str(events)],
        start_new_session=True,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        env={**os.environ, "TMPDIR": str(tmp)},
        cwd=Path(__file__).resolve().parents[1],
    )
    if step == "worker":
        _wait_for(proc, lambda: bool(_pool_workers(proc.pid)), "a worker process")
    else:
        _wait_for(proc, lambda: any(events.glob(step)), f"step {step}")
    if after_s:
        time.sleep(after_s)
    workers = {int(p.name.split("-")[1]) for p in events.glob("init-*")}
    rc, err = _stop(proc, sig, group)
    assert rc == 130, err
    assert err.splitlines() == ["error: interrupted"], err
    assert {p for p in workers if _alive(p)} == set()
    assert list(tmp.iterdir()) == []


# (step of `simulate --workers 2`; signal; to the whole group)
SIMULATE_POINTS = [
    ("pool", signal.SIGINT, True),  # the pool's scratch folder made: a Ctrl-C as the workers spawn
    ("worker", signal.SIGINT, True),  # a worker importing the simulator, its SUMO session not up
    ("worker", signal.SIGTERM, False),
]


@pytest.mark.sumo
@pytest.mark.parametrize(
    ("step", "sig", "group"),
    SIMULATE_POINTS,
    ids=[f"{s}-{g.name}{'-group' if grp else ''}" for s, g, grp in SIMULATE_POINTS],
)
def test_interrupt_while_simulate_starts_its_workers(
    tmp_path: Path, step: str, sig: signal.Signals, group: bool
) -> None:
    """``sightline simulate`` interrupted as its workers start (their imports take seconds) exits 130
    within :data:`EXIT_S` with one error line: no worker prints a traceback, none is left, no output
    and no scratch folder stays. Before: a Ctrl-C then gave a KeyboardInterrupt traceback from each
    worker still importing."""
    out, tmp = tmp_path / "d", tmp_path / "tmp"
    tmp.mkdir()
    cmd = [sys.executable, "-m", "sightline.studies.cli", "simulate", "-n", "cross4", "--runs", "20000"]
    cmd += ["--workers", "2", "--out", str(out)]
    env = {**os.environ, "TMPDIR": str(tmp)}
    proc = subprocess.Popen(
        cmd, start_new_session=True, stdout=subprocess.PIPE, stderr=subprocess.PIPE, env=env
    )
    if step == "pool":
        _wait_for(proc, lambda: any(tmp.glob("sightline-pool-*")), "the pool's scratch folder")
    else:
        _wait_for(proc, lambda: bool(_pool_workers(proc.pid)), "a worker process")
    assert _started_sessions(tmp) == 0  # no session up yet: the workers are starting
    rc, err = _stop(proc, sig, group)
    assert rc == 130, err
    assert err.splitlines() == ["error: interrupted"], err
    assert not out.exists()
    assert list(tmp.iterdir()) == []


def test_an_interrupted_rewrite_leaves_no_folder_that_reads_as_complete(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """``simulate --force`` over a data folder, interrupted between its tables: the folder has no
    ``meta.json`` left, so it reads as incomplete rather than as a complete folder with old frames
    beside new runs. Before: the old ``meta.json`` stayed."""
    import pandas as pd

    from sightline.core.errors import DataError
    from sightline.core.tables import read_meta
    from sightline.cosim import storage

    folder = tmp_path / "d"
    folder.mkdir()
    (folder / "meta.json").write_text("{}")
    written = []

    def interrupted(df: pd.DataFrame, path: Path) -> None:
        written.append(path.name)
        if len(written) == 2:
            raise KeyboardInterrupt

    monkeypatch.setattr(storage, "write_parquet", interrupted)
    with pytest.raises(KeyboardInterrupt):
        storage.write_data_folder(folder, pd.DataFrame(), pd.DataFrame(), None)  # type: ignore[arg-type]
    assert written == ["runs.parquet", "frames.parquet"]
    assert not (folder / "meta.json").exists()
    with pytest.raises(DataError, match=r"meta\.json"):
        read_meta(folder)


def test_terminate_while_the_pool_thread_has_not_started() -> None:
    """Regression (a SIGINT inside the first ``submit``, while ``Thread.start`` waited for the pool's
    manager thread): terminate joined a thread that had not started and raised RuntimeError instead of
    the interrupt."""
    import threading

    from sightline.core.pool import process_pool

    pool = process_pool(1)
    pool._executor_manager_thread = threading.Thread(target=lambda: None)  # type: ignore[attr-defined]
    pool.terminate()
    assert not pool._context.workers or all(not p.is_alive() for p in pool._context.workers)
