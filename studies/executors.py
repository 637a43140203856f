"""Where simulation tasks run: a local process pool (default) or Ray (local instance or cluster).

A :class:`SimTask` is one chunk of runs of one dataset (a cell or a training set) for one or more
perception variants. :func:`execute_task` is the same code on every executor: the process keeps ONE
libsumo session (libsumo allows one simulation per process), reopened only when the network or step
changes, and per-run results depend only on (seed, run id), never on the worker or the order.

Executors are registered in :data:`EXECUTORS`; an unknown name lists the valid ones.
"""

from __future__ import annotations

import atexit
import multiprocessing
import os
import pickle
import shutil
import sys
import tempfile
import time
import traceback
from collections.abc import Callable, Iterator, Mapping, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, wait
from dataclasses import dataclass
from pathlib import Path
from queue import Empty
from typing import Any, Protocol

from sightline.core.errors import ConfigError
from sightline.core.pool import Pool, pin_one_thread, process_pool, use_temp_dir
from sightline.core.tables import RowBatch
from sightline.studies import progress


@dataclass(frozen=True)
class SimTask:
    """Runs ``run_ids`` of dataset ``dataset`` for each perception variant of ``configs`` (variant ->
    its :class:`studies.schema.CellConfig`, ``main`` first; built once when the study was validated and
    passed as objects, never re-validated here)."""

    dataset: str
    chunk: int
    network: str
    configs: Mapping[str, Any]
    seed: int
    run_ids: tuple[int, ...]
    perception: str
    out_root: str | None = None
    """A study folder on a file system this task's process shares: the task writes its chunk there
    (:meth:`studies.storage.StudyDir.write_chunk`) and sends back nothing, so frame tables never
    travel between processes. None: the tables come back as the result (Ray on a cluster, whose
    nodes get the network as a value too, :func:`execute_task`)."""


class TaskResult(dict[str, RowBatch]):
    """variant -> its run and frame rows as Arrow tables (empty when the task wrote its chunk itself);
    :attr:`cpu_parts`: the task's CPU seconds by part (:data:`CPU_PARTS`)."""

    cpu_parts: dict[str, float]


CPU_PARTS = ("sumo", "sensing", "planning", "writing")
"""The parts of a simulation task whose CPU seconds it reports: SUMO (reset, insertion, speed commands,
steps), the sensor pipelines, planning the runs, and writing the chunk (or turning it into Arrow
tables to send back); the rest of the phase's CPU (rows, SSM measures, pickling, the executor) is
"other"."""


def execute_task(task: SimTask, network: Any = None) -> TaskResult:
    """Simulate (and perceive) one chunk with the task's registered perception
    (:data:`cosim.perception.PERCEPTIONS`) on this process's runtime (:data:`cosim.runner.RUNTIME`); a
    failing run is recorded in its ``status``, never raised. The parts' seconds are read on the wall
    clock (cheap enough per SUMO step) and scaled to the task's own CPU seconds. ``network``: the
    task's network as a :class:`cosim.networks.NetworkBundle` where this process cannot read its folder
    (written into a temporary folder once per process, :func:`cosim.networks.materialize_network`);
    None: the network is found by ``task.network``."""
    from sightline.cosim.networks import materialize_network
    from sightline.cosim.perception import PerceptionTask, perception
    from sightline.cosim.runner import RUNTIME, take_part_seconds

    cpu0, wall0 = time.process_time(), time.perf_counter()
    take_part_seconds()
    variants = {variant: cfg.simulate_config() for variant, cfg in task.configs.items()}
    src = task.network if network is None else materialize_network(network)
    simulator = RUNTIME.simulator(src, task.seed)
    result = perception(task.perception).perceive(
        PerceptionTask(variants, task.seed, task.run_ids, simulator)
    )
    written = time.perf_counter()
    out = TaskResult()
    if task.out_root is None:
        out.update({variant: RowBatch.from_rows(runs, frames) for variant, (runs, frames) in result.items()})
    else:
        from sightline.studies.storage import StudyDir

        store = StudyDir(Path(task.out_root))
        for variant, (runs, frames) in result.items():
            store.write_chunk(task.dataset, variant, task.chunk, runs, frames)
    wall1 = time.perf_counter()
    parts = {**take_part_seconds(), "writing": wall1 - written}
    scale = (time.process_time() - cpu0) / (wall1 - wall0) if wall1 > wall0 else 0.0
    out.cpu_parts = {name: round(parts.get(name, 0.0) * scale, 6) for name in CPU_PARTS}
    return out


PROGRESS_POLL_S = 0.25
"""How often a local executor waiting for results passes on its workers' progress reports."""

Timed = tuple[Any, float, int]
"""What a task sends back: its result, the CPU seconds it took and the pid of the process it ran in."""


def _timed(fn: Callable[..., Any], *args: Any) -> Timed:
    cpu0 = time.process_time()
    result = fn(*args)
    return result, time.process_time() - cpu0, os.getpid()


def _ray_call(fn: Callable[..., Any], scratch_dir: str | None, *args: Any) -> Timed:
    """Ray entry point of every task: one compute thread (Ray already sets OMP_NUM_THREADS=1), the
    local Ray's scratch folder as the temporary folder (Ray kills its workers at shutdown, before they
    can remove their SUMO state files; the executor removes the folder), then ``fn(*args)``, timed.
    The arguments are the task's own, so Ray hands over the values of those that are object refs
    (:meth:`RayExecutor.share`)."""
    pin_one_thread()
    if scratch_dir is not None:
        use_temp_dir(scratch_dir)
    return _timed(fn, *args)


def _guarded(task: SimTask) -> Timed:
    try:
        return _timed(execute_task, task)
    except Exception:
        raise RuntimeError(traceback.format_exc()) from None


def _warm(pairs_pickle: bytes, events: Any = None) -> None:
    """Import what a simulation task needs (numpy, pandas, shapely, numba, the sensor kernels, the
    co-simulation loop) and take the network pairs the parent derived (:func:`cosim.runner.seed_pairs`):
    every worker does this once, as it starts, while the parent writes the manifest. ``events``: the
    pool's progress queue (:func:`studies.progress.install_queue`)."""
    if events is not None:
        progress.install_queue(events)
    import sightline.cosim.perception
    import sightline.sensors.pipeline  # noqa: F401
    from sightline.cosim import runner

    runner.seed_pairs(pickle.loads(pairs_pickle))
    if multiprocessing.parent_process() is not None:  # a pool's worker, never a main program
        atexit.register(_quick_exit)


def _quick_exit() -> None:
    """A local worker's last act (registered as it starts, so the handlers that libraries register
    later run before it): close its SUMO session, which removes the session's state file, flush, and
    leave with ``os._exit(0)``, skipping the interpreter's teardown of torch, scikit-learn and the
    rest (about 1 s of CPU per worker, while the study writes its report). A worker exits only after
    the pool's shutdown, and every task wrote and closed its files before it returned."""
    from sightline.cosim.runner import RUNTIME

    RUNTIME.close()
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(0)


def warm_models() -> None:
    """Import what a training, cross-validation or evaluation task needs (torch, scikit-learn, the
    models package): submitted after the last simulation chunk (:meth:`LocalExecutor.map`'s
    ``then``), so a worker does it while the others finish their chunks, not at the first fold."""
    import sklearn.model_selection  # noqa: F401
    import torch._dynamo  # noqa: F401  (imported by the first optimizer, 3 s)

    import sightline.models.artifact
    import sightline.models.evaluation
    import sightline.studies.evaluate  # noqa: F401


class _CpuCount:
    """CPU seconds that finished tasks spent in processes other than this one: the study's
    :class:`~studies.phases.PhaseClock` sees them only through this count, because the workers live
    until the study ends (``getrusage`` counts a child's CPU once it has been waited for)."""

    def __init__(self) -> None:
        self._cpu_s = 0.0

    def _unwrap(self, timed: Timed) -> Any:
        result, cpu_s, pid = timed
        if pid != os.getpid():
            self._cpu_s += cpu_s
        return result

    def take_cpu_s(self) -> float:
        """The count since the last call, and reset it."""
        out, self._cpu_s = self._cpu_s, 0.0
        return out

    def peek_cpu_s(self) -> float:
        """The count since the last :meth:`take_cpu_s`, kept."""
        return self._cpu_s


class Executor(Protocol):
    """Runs tasks and yields ``(task, result)`` in completion order."""

    def map(
        self, tasks: Sequence[SimTask], then: Callable[[], None] | None = None
    ) -> Iterator[tuple[SimTask, TaskResult]]: ...

    def close(self, abort: bool = False) -> None: ...

    def run_calls(
        self,
        fn: Callable[..., Any],
        calls: Sequence[tuple[Any, ...]],
        on_done: Callable[[int], None] | None = None,
        on_result: Callable[[int, Any], None] | None = None,
    ) -> list[Any]: ...

    def share(self, value: Any) -> Any:
        """``value`` as the tasks get it: an argument of :meth:`run_calls` that every call may name
        without sending it again (Ray: an object ref, put once)."""
        ...

    def take_cpu_s(self) -> float: ...

    def peek_cpu_s(self) -> float: ...

    def warm(self, pairs: dict[Any, Any]) -> None: ...

    @property
    def shares_files(self) -> bool:
        """Whether tasks run where this process's files are (then they write their own outputs)."""
        ...


class LocalExecutor(_CpuCount):
    """``workers`` spawned processes, each with one compute thread (:func:`core.pool.process_pool`).
    The pool starts on first use and serves every later task until :meth:`close`: a study pays the
    workers' start-up (imports, compiled kernels, SUMO) once for all its phases."""

    def __init__(self, workers: int, address: str | None = None, retries: int = 0) -> None:
        if address is not None:
            raise ConfigError("--address is only used with --executor ray")
        super().__init__()
        self.workers = workers
        self.pool: Pool | None = None
        self.events: Any = multiprocessing.get_context("spawn").Queue()
        """The workers' progress reports (:mod:`studies.progress`), drained while results are awaited."""

    @property
    def shares_files(self) -> bool:
        """Always: the workers are processes on this machine."""
        return True

    def warm(self, pairs: dict[Any, Any]) -> None:
        """Start the workers now, each importing what a simulation task needs and taking ``pairs``
        (:func:`_warm`, the pool's initializer), without waiting for them."""
        if self.pool is None:
            # as bytes: a worker reads them before it imports anything, so the parent never waits
            self.pool = process_pool(
                self.workers, initializer=_warm, initargs=(pickle.dumps(pairs), self.events)
            )
            for _ in range(self.workers):  # a spawning pool starts a worker per task it cannot place
                self.pool.submit(os.getpid)

    def map(
        self, tasks: Sequence[SimTask], then: Callable[[], None] | None = None
    ) -> Iterator[tuple[SimTask, TaskResult]]:
        """Run ``tasks`` (at most two queued per worker), yielding ``(task, result)`` as they finish.
        ``then`` (a warm-up for what :meth:`run_calls` runs next) goes to all workers but one once the
        last task is queued: workers that run out of chunks do it while the others finish theirs, and
        one stays free for the first call after the chunks (consolidating a training set), importing
        what it needs when it needs it."""
        pool = self._pool()
        pending: dict[Future[Timed], SimTask] = {}
        queue = list(tasks)
        while queue or pending:
            while queue and len(pending) < 2 * self.workers:
                task = queue.pop(0)
                pending[pool.submit(_guarded, task)] = task
                if not queue and then is not None and self.workers > 1:  # one worker: calls run here
                    for _ in range(self.workers - 1):
                        pool.submit(then)
            done, _ = wait(pending, return_when=FIRST_COMPLETED)
            for fut in done:
                yield pending.pop(fut), self._unwrap(fut.result())

    def _pool(self) -> Pool:
        if self.pool is None:  # not warmed: no pairs to hand over, the progress queue still
            self.pool = process_pool(
                self.workers, initializer=progress.install_queue, initargs=(self.events,)
            )
        return self.pool

    def run_calls(
        self,
        fn: Callable[..., Any],
        calls: Sequence[tuple[Any, ...]],
        on_done: Callable[[int], None] | None = None,
        on_result: Callable[[int, Any], None] | None = None,
    ) -> list[Any]:
        """``[fn(*args) for args in calls]`` on the pool (in order of ``calls``); one worker: here.
        ``on_result(i, result)`` then ``on_done(i)`` as call ``i`` finishes; meanwhile the workers'
        progress reports are passed on (:func:`studies.progress.post`)."""
        if self.workers <= 1:
            out = []
            for i, args in enumerate(calls):
                out.append(fn(*args))
                if on_result is not None:
                    on_result(i, out[-1])
                if on_done is not None:
                    on_done(i)
            return out
        pool = self._pool()
        futures = {pool.submit(_timed, fn, *args): i for i, args in enumerate(calls)}
        results: list[Any] = [None] * len(calls)
        pending = set(futures)
        while pending:
            done, pending = wait(pending, timeout=PROGRESS_POLL_S, return_when=FIRST_COMPLETED)
            self.drain_events()
            for fut in done:
                results[futures[fut]] = self._unwrap(fut.result())
                if on_result is not None:
                    on_result(futures[fut], results[futures[fut]])
                if on_done is not None:
                    on_done(futures[fut])
        return results

    def share(self, value: Any) -> Any:
        """``value`` itself (each task gets its own copy)."""
        return value

    def drain_events(self) -> None:
        """Pass on every progress report the workers sent so far (:func:`studies.progress.post`)."""
        while True:
            try:
                event = self.events.get_nowait()
            except (Empty, OSError, ValueError):
                return
            progress.post(event)

    def close(self, abort: bool = False) -> None:
        """Shut the pool down; with ``abort`` (an interrupt or an error) kill its workers at once."""
        if self.pool is not None:
            if abort:
                self.pool.terminate()
            else:
                self.pool.shutdown(cancel_futures=True)
            self.pool = None


class RayExecutor(_CpuCount):
    """Ray tasks (``max_retries=retries``): a local Ray with ``workers`` CPUs when ``address`` is None,
    else the cluster at ``address`` (``auto`` or ``HOST:PORT``)."""

    def __init__(self, workers: int, address: str | None = None, retries: int = 2) -> None:
        try:
            import ray
        except ImportError:
            raise ConfigError("--executor ray needs the 'ray' package (pip install 'ray[default]')") from None
        super().__init__()
        self.ray = ray
        self.address = address
        self.started = False
        self.scratch_dir: str | None = None
        """The temporary folder of the local Ray's workers (only of one this executor starts)."""
        if not ray.is_initialized():
            kwargs: dict[str, Any] = {"include_dashboard": False, "log_to_driver": False}
            if address is None:
                kwargs["num_cpus"] = workers
            else:
                kwargs["address"] = address
            try:
                ray.init(**kwargs)
            except ConnectionError as exc:
                raise ConfigError(f"--address {address}: cannot connect to a Ray cluster ({exc})") from None
            self.started = True
            if address is None:
                self.scratch_dir = tempfile.mkdtemp(prefix="sightline-ray-")
        self.retries = retries
        self.remote = ray.remote(num_cpus=1, max_retries=retries, retry_exceptions=False)(_ray_call)
        self._networks: dict[str, Any] = {}

    def _network(self, name: str) -> Any:
        """The network ``name`` (:func:`cosim.networks.resolve_network`) as a shared
        :class:`cosim.networks.NetworkBundle`, put once per study."""
        if name not in self._networks:
            from sightline.cosim.networks import network_bundle, resolve_network

            self._networks[name] = self.share(network_bundle(resolve_network(name)))
        return self._networks[name]

    def map(
        self, tasks: Sequence[SimTask], then: Callable[[], None] | None = None
    ) -> Iterator[tuple[SimTask, TaskResult]]:
        """Ray tasks for ``tasks``, yielded as they finish (``then`` is not used: Ray places each
        task on any worker, so a warm-up cannot be aimed). On a cluster each task gets its network
        as a value (:meth:`_network`), so no node needs the network's folder."""
        refs = {
            self.remote.remote(execute_task, self.scratch_dir, t, *self._task_network(t)): t for t in tasks
        }
        remaining = list(refs)
        while remaining:
            done, remaining = self.ray.wait(remaining, num_returns=1)
            for ref in done:
                yield refs[ref], self._unwrap(self.ray.get(ref))

    def _task_network(self, task: SimTask) -> tuple[Any, ...]:
        return () if self.shares_files else (self._network(task.network),)

    def run_calls(
        self,
        fn: Callable[..., Any],
        calls: Sequence[tuple[Any, ...]],
        on_done: Callable[[int], None] | None = None,
        on_result: Callable[[int, Any], None] | None = None,
    ) -> list[Any]:
        """``[fn(*args) for args in calls]`` as Ray tasks (one CPU each), in order of ``calls``;
        ``on_result(i, result)`` then ``on_done(i)`` as call ``i`` finishes (Ray workers send no
        progress before that)."""
        refs = [self.remote.remote(fn, self.scratch_dir, *args) for args in calls]
        index = {ref: i for i, ref in enumerate(refs)}
        results: list[Any] = [None] * len(refs)
        remaining = list(refs)
        while remaining:
            done, remaining = self.ray.wait(remaining, num_returns=1)
            for ref in done:
                results[index[ref]] = self._unwrap(self.ray.get(ref))
                if on_result is not None:
                    on_result(index[ref], results[index[ref]])
                if on_done is not None:
                    on_done(index[ref])
        return results

    def share(self, value: Any) -> Any:
        """``value`` in Ray's object store (put once; a task given the ref gets the value)."""
        return self.ray.put(value)

    @property
    def shares_files(self) -> bool:
        """Only for the local Ray this executor starts; a cluster's nodes may not see this folder."""
        return self.address is None

    def warm(self, pairs: dict[Any, Any]) -> None:
        """Nothing: Ray starts its workers itself, and each derives the pairs (a cluster's nodes may
        hold the networks at other paths)."""

    def close(self, abort: bool = False) -> None:
        """Shut down the Ray this executor started (``abort`` changes nothing: Ray cancels its own),
        then remove the local workers' scratch folder."""
        if self.started:
            self.ray.shutdown()
        if self.scratch_dir is not None:
            shutil.rmtree(self.scratch_dir, ignore_errors=True)
            self.scratch_dir = None


EXECUTORS: dict[str, Callable[..., Executor]] = {"local": LocalExecutor, "ray": RayExecutor}
"""Executor name -> factory(workers, address, retries)."""


def executor_factory(name: str) -> Callable[..., Executor]:
    """The registered executor factory of ``name``; an unknown name is a :class:`ConfigError` listing
    the valid ones."""
    factory = EXECUTORS.get(name)
    if factory is None:
        raise ConfigError(f"--executor {name!r}: unknown executor; valid: {', '.join(sorted(EXECUTORS))}")
    return factory


def make_executor(name: str, workers: int, address: str | None, retries: int) -> Executor:
    """Build a registered executor (:func:`executor_factory`)."""
    return executor_factory(name)(workers, address, retries)
