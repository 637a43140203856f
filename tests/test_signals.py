"""Interrupts with real worker processes: SIGINT or SIGTERM stops ``simulate --workers 2`` within
seconds with every worker gone (exit 130, nothing written); after ``kill -9`` of the parent the
workers notice and exit on their own. Before: the workers simulated every queued run after a
SIGINT, a second SIGINT hung the command, and kill -9 left them alive for minutes."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

pytestmark = pytest.mark.sumo


def _children(pid: int) -> set[int]:
    """Processes whose parent is ``pid`` (from /proc)."""
    out = set()
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            fields = (entry / "stat").read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(fields[1]) == pid:
            out.add(int(entry.name))
    return out


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"


def _start(out: Path) -> tuple[subprocess.Popen[bytes], set[int]]:
    cmd = [sys.executable, "-m", "sightline.studies.cli", "simulate", "-n", "cross4", "--runs", "2000"]
    cmd += ["--workers", "2", "--no-sensors", "--out", str(out)]
    # the pool's scratch folder (its workers' SUMO state files) goes here, where the tests can see it
    env = {**os.environ, "TMPDIR": str(out.parent)}
    proc = subprocess.Popen(
        cmd, start_new_session=True, stdout=subprocess.PIPE, stderr=subprocess.PIPE, env=env
    )
    deadline = time.time() + 90
    workers: set[int] = set()
    while time.time() < deadline and len(workers) < 2:
        if proc.poll() is not None:
            pytest.fail(f"simulate ended early: {proc.stderr.read().decode() if proc.stderr else ''}")
        # spawn's resource tracker is a child too; the pool workers are the ones running Python code
        workers = {c for c in _children(proc.pid) if "spawn_main" in Path(f"/proc/{c}/cmdline").read_text()}
        time.sleep(0.2)
    assert len(workers) >= 2, "the pool never started"
    time.sleep(3.0)  # well inside the runs: they are simulating now
    return proc, workers


def _wait_gone(pids: set[int], seconds: float) -> set[int]:
    deadline = time.time() + seconds
    while time.time() < deadline:
        left = {p for p in pids if _alive(p)}
        if not left:
            return set()
        time.sleep(0.1)
    return {p for p in pids if _alive(p)}


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_interrupt_stops_simulate_and_its_workers(tmp_path: Path, sig: signal.Signals) -> None:
    out = tmp_path / "d"
    proc, workers = _start(out)
    t0 = time.time()
    proc.send_signal(sig)
    try:
        rc = proc.wait(timeout=15)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        pytest.fail("simulate did not stop within 15 s")
    assert rc == 130
    assert time.time() - t0 < 15
    assert _wait_gone(workers, 5) == set()
    assert not (out / "runs.parquet").exists()
    err = proc.stderr.read().decode() if proc.stderr else ""
    assert "error: interrupted" in err and "Traceback" not in err
    # regression: the killed workers' SUMO state files were left in the temporary folder
    assert sorted(p.name for p in out.parent.glob("sightline-*")) == []


def test_workers_exit_when_the_parent_is_killed(tmp_path: Path) -> None:
    proc, workers = _start(tmp_path / "d")
    proc.kill()
    proc.wait()
    left = _wait_gone(workers, 10)
    for pid in left:  # pragma: no cover - only on failure
        os.kill(pid, signal.SIGKILL)
    assert left == set()
