"""The one process pool: spawned workers, each with one compute thread.

Spawned (not forked) so a worker never inherits a libsumo simulation or torch state, and pinned to one
thread so N workers use N cores instead of each spreading over all of them (numpy's BLAS, OpenCV and
torch would otherwise oversubscribe the machine and the pool would not scale). Results never depend on
the worker count: callers seed every run from its own id.

Each pool owns a scratch folder that its workers use as their temporary folder (``tempfile``, TMPDIR):
a worker killed on the spot (an interrupt, an error elsewhere, its parent gone) cannot remove what it
wrote there, such as its SUMO session's state file, so the pool removes the folder once its workers
are gone.
"""

from __future__ import annotations

import multiprocessing as mp
import os
import shutil
import signal
import sys
import tempfile
import threading
import time
import weakref
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor
from typing import Any

THREAD_VARS = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMEXPR_NUM_THREADS")


def pin_one_thread() -> None:
    """One compute thread for this process: the BLAS/OpenMP variables (read when numpy, cv2 or torch
    load) and, for libraries already loaded (unpickling a task may import them first), threadpoolctl's
    limit on their BLAS/OpenMP pools and OpenCV's and torch's own thread counts. torch is not imported
    here (about 2 s per worker); a training task sets its threads itself (``models.training.seeded``)."""
    for var in THREAD_VARS:
        os.environ[var] = "1"
    from threadpoolctl import threadpool_limits

    threadpool_limits(limits=1)
    try:
        import cv2

        cv2.setNumThreads(1)
    except ImportError:
        pass
    torch = sys.modules.get("torch")  # not imported for it: a simulation worker never needs torch,
    if torch is not None:  # and one imported later starts with OMP_NUM_THREADS=1
        torch.set_num_threads(1)


PARENT_CHECK_S = 0.5
"""How often a worker checks that the process that started it is still there."""


def die_with_parent(parent_pid: int) -> None:
    """Exit this worker as soon as ``parent_pid`` is gone, however it went (``kill -9`` included): the
    kernel's parent-death signal where Linux offers it, and a daemon thread that polls the parent pid
    everywhere (a worker re-parented to init sees another ``getppid()``)."""
    if sys.platform.startswith("linux"):
        try:
            import ctypes

            libc = ctypes.CDLL(None, use_errno=True)
            libc.prctl(1, signal.SIGKILL)  # PR_SET_PDEATHSIG
        except (OSError, AttributeError):
            pass
    if os.getppid() != parent_pid:
        os._exit(1)

    def watch() -> None:
        while True:
            time.sleep(PARENT_CHECK_S)
            if os.getppid() != parent_pid:
                os._exit(1)

    threading.Thread(target=watch, name="parent-watch", daemon=True).start()


def use_temp_dir(path: str) -> None:
    """Make ``path`` this process's temporary folder: ``tempfile``'s (SUMO state files) and, through
    TMPDIR, that of anything it starts."""
    os.environ["TMPDIR"] = path
    tempfile.tempdir = path


def _init(
    initializer: Callable[..., None] | None, initargs: tuple[Any, ...], parent_pid: int, scratch_dir: str
) -> None:
    # Ctrl-C reaches the whole process group: the parent alone decides, and stops the pool
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    die_with_parent(parent_pid)
    use_temp_dir(scratch_dir)
    pin_one_thread()
    if initializer is not None:
        initializer(*initargs)


class Pool(ProcessPoolExecutor):
    """A :class:`ProcessPoolExecutor` that, left through an exception (Ctrl-C, SIGTERM turned into
    ``KeyboardInterrupt`` by the CLI, an error), cancels what is queued and kills its workers at once
    instead of letting them finish every queued task; its workers' temporary folder ``scratch_dir`` is
    removed once they are gone (a shutdown that waits for them, :meth:`terminate`, or this process
    exiting)."""

    def __init__(self, *args: Any, scratch_dir: str, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self._remove_scratch = weakref.finalize(self, shutil.rmtree, scratch_dir, ignore_errors=True)

    def shutdown(self, wait: bool = True, *, cancel_futures: bool = False) -> None:
        super().shutdown(wait=wait, cancel_futures=cancel_futures)
        if wait:
            self._remove_scratch()

    def terminate(self) -> None:
        """Cancel pending work and kill the workers now (idempotent)."""
        processes = list((getattr(self, "_processes", None) or {}).values())
        self.shutdown(wait=False, cancel_futures=True)
        for proc in processes:
            if proc.is_alive():
                proc.kill()
        for proc in processes:
            proc.join(timeout=5)
        self._remove_scratch()

    def __exit__(self, exc_type: Any, exc: Any, tb: Any) -> bool | None:
        if exc_type is not None:
            self.terminate()
            return False
        return super().__exit__(exc_type, exc, tb)


def process_pool(
    workers: int, initializer: Callable[..., None] | None = None, initargs: tuple[Any, ...] = ()
) -> Pool:
    """A pool of ``workers`` spawned processes; each ignores SIGINT, exits with its parent, takes the
    pool's scratch folder as its temporary folder, runs :func:`pin_one_thread`, then ``initializer``."""
    scratch = tempfile.mkdtemp(prefix="sightline-pool-")
    return Pool(
        max_workers=workers,
        mp_context=mp.get_context("spawn"),
        initializer=_init,
        initargs=(initializer, initargs, os.getpid(), scratch),
        scratch_dir=scratch,
    )
