"""Interrupts with real worker processes: SIGINT or SIGTERM stops ``simulate --workers 2`` within
seconds with every worker gone (exit 130, nothing written); after ``kill -9`` of the parent the
workers notice and exit on their own. Before: the workers simulated every queued run after a
SIGINT, a second SIGINT hung the command, and kill -9 left them alive for minutes.

No test sleeps for a set time and none asserts a duration: the signal goes out once both workers
have started their SUMO sessions (their saved start states, complete, in the pool's scratch folder),
and every wait polls for its condition up to a generous deadline, far shorter than the 20000 queued
runs (minutes of work) a regression would simulate."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

pytestmark = pytest.mark.sumo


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


def test_workers_exit_when_the_parent_is_killed(tmp_path: Path) -> None:
    proc, workers = _start(tmp_path / "d")
    proc.kill()
    proc.wait()
    left = _wait_gone(workers, 60)  # the kernel kills them with it, or their watcher sees it go
    for pid in left:  # pragma: no cover - only on failure
        os.kill(pid, signal.SIGKILL)
    assert left == set()
