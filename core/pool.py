"""The one process pool: spawned workers, each with one compute thread.

Spawned (not forked) so a worker never inherits a libsumo simulation or torch state, and pinned to one
thread so N workers use N cores instead of each spreading over all of them (numpy's BLAS, OpenCV and
torch would otherwise oversubscribe the machine and the pool would not scale). Results never depend on
the worker count: callers seed every run from its own id.
"""

from __future__ import annotations

import multiprocessing as mp
import os
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor
from typing import Any

THREAD_VARS = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMEXPR_NUM_THREADS")


def pin_one_thread() -> None:
    """One compute thread for this process: the BLAS/OpenMP variables (read when numpy, cv2 or torch
    load) and, for libraries already loaded (unpickling a task may import them first), threadpoolctl's
    limit on their BLAS/OpenMP pools and OpenCV's and torch's own thread counts."""
    for var in THREAD_VARS:
        os.environ[var] = "1"
    from threadpoolctl import threadpool_limits

    threadpool_limits(limits=1)
    try:
        import cv2

        cv2.setNumThreads(1)
    except ImportError:
        pass
    try:
        import torch

        torch.set_num_threads(1)
    except ImportError:
        pass


def _init(initializer: Callable[..., None] | None, initargs: tuple[Any, ...]) -> None:
    pin_one_thread()
    if initializer is not None:
        initializer(*initargs)


def process_pool(
    workers: int, initializer: Callable[..., None] | None = None, initargs: tuple[Any, ...] = ()
) -> ProcessPoolExecutor:
    """A pool of ``workers`` spawned processes; each runs :func:`pin_one_thread`, then ``initializer``."""
    return ProcessPoolExecutor(
        max_workers=workers,
        mp_context=mp.get_context("spawn"),
        initializer=_init,
        initargs=(initializer, initargs),
    )
