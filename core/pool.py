"""The one process pool: spawned workers, each with one compute thread.

Spawned (not forked) so a worker never inherits a libsumo simulation or torch state, and pinned to one
thread so N workers use N cores instead of each spreading over all of them (numpy's BLAS, OpenCV and
torch would otherwise oversubscribe the machine and the pool would not scale). Results never depend on
the worker count: callers seed every run from its own id.

Each pool owns a scratch folder that its workers use as their temporary folder (``tempfile``, TMPDIR):
a worker killed on the spot (an interrupt, an error elsewhere, its parent gone) cannot remove what it
wrote there, such as its SUMO session's state file, so the pool removes the folder once its workers
are gone.

Interrupts: a worker is born with SIGINT blocked and ignores it from its initializer on (a Ctrl-C
reaches the whole process group; the parent alone decides), a worker's start is never cut in two by a
SIGINT or SIGTERM (they are handled once it is started), and :meth:`Pool.terminate` kills every worker
the pool ever started and then leaves nothing for the pool's own thread to wait on, so that the
process can exit (see :meth:`Pool.terminate` for the hang it prevents).
"""

from __future__ import annotations

import contextlib
import multiprocessing as mp
import os
import shutil
import signal
import sys
import tempfile
import threading
import time
import weakref
from collections.abc import Callable, Iterator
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
    # Ctrl-C reaches the whole process group: the parent alone decides, and stops the pool. Ignored
    # from now on (what this worker starts inherits that), no longer blocked as since its birth
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT})
    die_with_parent(parent_pid)
    use_temp_dir(scratch_dir)
    pin_one_thread()
    if initializer is not None:
        initializer(*initargs)


HELD_SIGNALS = (signal.SIGINT, signal.SIGTERM)
"""The signals :func:`held_signals` holds (the CLI turns both into KeyboardInterrupt)."""


@contextlib.contextmanager
def held_signals() -> Iterator[None]:
    """Run the block whole: SIGINT and SIGTERM that arrive meanwhile are handled as it ends, by the
    handlers they had. Only in the main thread (elsewhere Python's handlers cannot be swapped, and
    they run in the main thread anyway), and only for handlers set from Python."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    held: list[int] = []
    previous = {}
    try:  # swapped inside: an interrupt among the swaps still restores the handlers swapped so far
        for sig in HELD_SIGNALS:
            handler = signal.getsignal(sig)
            if handler is not None:
                previous[sig] = handler
                signal.signal(sig, lambda signum, frame: held.append(signum))
        yield
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)
        for signum in held:
            signal.raise_signal(signum)


class WorkerProcess(mp.context.SpawnProcess):
    """A spawned pool worker whose :meth:`start` an interrupt cannot cut short, and which starts with
    SIGINT blocked (until its initializer ignores it)."""

    def start(self) -> None:
        """Start the worker, SIGINT and SIGTERM held until it has started (:func:`held_signals`): a
        KeyboardInterrupt in the middle would leave a started process that nothing kills and that
        exit waits for, or one with half its start data, which dies with a traceback. SIGINT is also
        blocked in this thread for the start, so the worker inherits it blocked: a Ctrl-C during its
        imports cannot stop it with a traceback either."""
        with held_signals():
            mask = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
            try:
                super().start()
            finally:
                signal.pthread_sigmask(signal.SIG_SETMASK, mask)


class WorkerContext(mp.context.SpawnContext):
    """The spawn start method with :class:`WorkerProcess` workers, each recorded as it is made, so that
    :meth:`Pool.terminate` reaches a worker whose start an interrupt followed before the pool itself
    recorded it."""

    def __init__(self) -> None:
        super().__init__()
        self.workers: list[WorkerProcess] = []

    def Process(self, *args: Any, **kwargs: Any) -> WorkerProcess:  # type: ignore[override]  # noqa: N802
        """A new, unstarted worker (``multiprocessing.Process``'s arguments), recorded."""
        proc = WorkerProcess(*args, **kwargs)
        self.workers.append(proc)
        return proc


JOIN_S = 5.0
"""How long :meth:`Pool.terminate` waits for each killed worker and for the pool's thread."""


class Pool(ProcessPoolExecutor):
    """A :class:`ProcessPoolExecutor` of :class:`WorkerProcess` workers that, left through an exception
    (Ctrl-C, SIGTERM turned into ``KeyboardInterrupt`` by the CLI, an error) or interrupted while a
    shutdown waits, cancels what is queued and kills its workers at once (:meth:`terminate`) instead
    of letting them finish every queued task; its workers' temporary folder ``scratch_dir`` is removed
    once they are gone (a shutdown that waits for them, :meth:`terminate`, or this process exiting)."""

    def __init__(
        self,
        max_workers: int,
        *,
        scratch_dir: str,
        initializer: Callable[..., object],
        initargs: tuple[Any, ...] = (),
    ) -> None:
        self._remove_scratch = weakref.finalize(self, shutil.rmtree, scratch_dir, ignore_errors=True)
        self._context = WorkerContext()
        super().__init__(max_workers, self._context, initializer=initializer, initargs=initargs)

    def shutdown(self, wait: bool = True, *, cancel_futures: bool = False) -> None:
        """:meth:`ProcessPoolExecutor.shutdown`; one that waits and is interrupted (or fails) meanwhile
        terminates the pool before the exception goes on."""
        try:
            super().shutdown(wait=wait, cancel_futures=cancel_futures)
        except BaseException:
            self.terminate()
            raise
        if wait:
            self._remove_scratch()

    def terminate(self) -> None:
        """Cancel pending work and kill every worker the pool started, now (idempotent).

        Then the pool's own thread must not be left waiting, or this process hangs when it exits (it
        joins that thread): a result over 16 KiB goes down the result pipe as two writes, its length
        and then its bytes, and the thread, having read the length a killed worker wrote, waits for
        bytes that never come, until the pipe ends; which it never does while this process holds a
        write end of it. So that end is closed here: the thread reads the end of the pipe, marks the
        pool broken and stops."""
        results = self._result_queue
        thread: threading.Thread | None = self._executor_manager_thread  # type: ignore[assignment]
        self.shutdown(wait=False, cancel_futures=True)
        started = [proc for proc in self._context.workers if proc.pid is not None]
        for proc in started:
            if proc.is_alive():
                proc.kill()
        if results is not None:
            results._writer.close()  # type: ignore[attr-defined]
        for proc in started:
            proc.join(timeout=JOIN_S)
        if thread is not None and thread is not threading.current_thread():
            deadline = time.monotonic() + JOIN_S
            while thread.ident is None and time.monotonic() < deadline:  # interrupted inside start()
                time.sleep(0.01)
            if thread.ident is not None:
                thread.join(timeout=max(0.0, deadline - time.monotonic()))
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
    with held_signals():  # an interrupt meanwhile: no folder, or one the pool removes once collected
        scratch = tempfile.mkdtemp(prefix="sightline-pool-")
        return Pool(
            max_workers=workers,
            initializer=_init,
            initargs=(initializer, initargs, os.getpid(), scratch),
            scratch_dir=scratch,
        )
